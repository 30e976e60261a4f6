//! Where a preference or a target lands on the continuous front (FORMAT.md §9).
//!
//! Objective space is scaled: `z = (F − reference) / scale`. A *candidate* is a simplex of a family, or
//! a lone anchor of a family without simplices. For each candidate the point `p = Σ λ_k z_k`
//! (barycentric `λ ≥ 0`, `Σ λ = 1`) closest to the query is found by solving the least-squares problem
//! of every face of the simplex (at most 2^m − 1 small linear systems, relative to the face's first
//! vertex so they stay well conditioned in f32) and measuring each candidate point's distance directly.
//! Everything is f32: the Cortex-M4F's FPU does it in hardware.
//!
//! * Preference ω: the query is the ray `t·ω/|ω|, t ≥ 0`. Candidates within [`MEET_TOLERANCE`] of the
//!   ray *meet* it; among those the one farthest along the ray wins, otherwise the nearest one.
//! * Target F*: the query is the point `z*`; the nearest candidate wins.
//!
//! Ties keep the earlier candidate (families in order, simplices in order), and lower-dimensional
//! faces win ties inside a candidate, so a query that lands on an anchor gets exactly that anchor.

// Small dense linear algebra over fixed arrays reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

use heapless::Vec;
use pgmorl_format::{FamilyFile, MAX_OBJECTIVES};

use crate::Error;

/// Distance (scaled objective units) within which a candidate counts as meeting the preference ray.
pub const MEET_TOLERANCE: f32 = 1e-5;

/// A larger face replaces the best point so far only if it is nearer by more than this (scaled units).
pub const FACE_IMPROVEMENT: f32 = 1e-6;

const M: usize = MAX_OBJECTIVES;

/// A point of the continuous front: a family, a simplex of it and barycentric coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Family index.
    pub family: usize,
    /// Simplex index within the family; `None` for a lone anchor of a family without simplices.
    pub simplex: Option<usize>,
    /// Global anchor indices of the simplex's vertices.
    pub anchors: Vec<u16, M>,
    /// Barycentric coordinates, one per vertex, summing to 1.
    pub coords: Vec<f32, M>,
    /// The objectives predicted at this point, `Σ λ_k F_k`.
    pub objectives: Vec<f32, M>,
    /// Distance from the query (ray or target) in scaled objective space.
    pub distance: f32,
}

#[derive(Clone, Copy)]
enum Query {
    Ray([f32; M]),
    Point([f32; M]),
}

/// The point of the front that preference `weight` selects (FORMAT.md §9.2).
pub fn preference_point(file: &FamilyFile<'_>, weight: &[f32]) -> Result<Selection, Error> {
    let m = file.num_objectives();
    if weight.len() != m {
        return Err(Error::PreferenceDim { expected: m, got: weight.len() });
    }
    if let Some(index) = weight.iter().position(|w| !w.is_finite() || *w < 0.0) {
        return Err(Error::BadPreference { index });
    }
    // Scale by the largest component first, so the norm neither overflows nor underflows.
    let max = weight.iter().fold(0.0f32, |a, &w| a.max(w));
    if max == 0.0 {
        return Err(Error::ZeroPreference);
    }
    let norm = libm::sqrtf(weight.iter().map(|&w| (w / max) * (w / max)).sum::<f32>());
    let mut u = [0.0; M];
    for (u, &w) in u.iter_mut().zip(weight) {
        *u = (w / max) / norm;
    }
    Ok(search(file, Query::Ray(u)))
}

/// The point of the front closest to target objectives (FORMAT.md §9.3).
pub fn target_point(file: &FamilyFile<'_>, target: &[f32]) -> Result<Selection, Error> {
    let m = file.num_objectives();
    if target.len() != m {
        return Err(Error::PreferenceDim { expected: m, got: target.len() });
    }
    if let Some(index) = target.iter().position(|t| !t.is_finite()) {
        return Err(Error::BadPreference { index });
    }
    let mut z = [0.0; M];
    for (j, z) in z.iter_mut().enumerate().take(m) {
        *z = scaled(file, j, target[j]);
    }
    Ok(search(file, Query::Point(z)))
}

fn scaled(file: &FamilyFile<'_>, j: usize, f: f32) -> f32 {
    (f - file.reference_point()[j]) / file.objective_scale()[j]
}

struct Best {
    sel: Selection,
    dist: f32,
    along: f32,
    meets: bool,
}

fn search(file: &FamilyFile<'_>, query: Query) -> Selection {
    let m = file.num_objectives();
    let mut best: Option<Best> = None;
    for family in file.families() {
        let candidates = if family.num_simplices() == 0 { family.num_anchors() } else { family.num_simplices() };
        for c in 0..candidates {
            let mut vertices: Vec<u16, M> = Vec::new();
            let simplex = if family.num_simplices() == 0 {
                // A valid file has fewer than 2^16 anchors per family, and M ≥ 1.
                let _ = vertices.push((family.first_anchor() + c) as u16);
                None
            } else {
                let Some(s) = family.simplex(c) else { continue };
                for &v in s.vertices() {
                    let _ = vertices.push((family.first_anchor() + v as usize) as u16);
                }
                Some(c)
            };
            let Some(cand) = evaluate(file, m, &vertices, query) else { continue };
            let (lambda, dist, along) = cand;
            let meets = matches!(query, Query::Ray(_)) && dist <= MEET_TOLERANCE;
            let better = match &best {
                None => true,
                Some(b) if meets && b.meets => along > b.along,
                Some(b) => !b.meets && (meets || dist < b.dist),
            };
            if better {
                let mut coords: Vec<f32, M> = Vec::new();
                let mut objectives: Vec<f32, M> = Vec::new();
                for &l in &lambda[..vertices.len()] {
                    let _ = coords.push(l);
                }
                for j in 0..m {
                    let mut f = 0.0f32;
                    for (k, &a) in vertices.iter().enumerate() {
                        if let Some(anchor) = file.anchor(a as usize) {
                            f += lambda[k] * anchor.objectives[j];
                        }
                    }
                    let _ = objectives.push(f);
                }
                let sel = Selection {
                    family: family.index(),
                    simplex,
                    anchors: vertices,
                    coords,
                    objectives,
                    distance: dist,
                };
                best = Some(Best { sel, dist, along, meets });
            }
        }
    }
    match best {
        Some(b) => b.sel,
        // Unreachable for a valid file (it has at least one anchor); an empty selection is still total.
        None => Selection {
            family: 0,
            simplex: None,
            anchors: Vec::new(),
            coords: Vec::new(),
            objectives: Vec::new(),
            distance: f32::INFINITY,
        },
    }
}

/// Closest point of one candidate to the query: `(λ, distance, position along the ray)`.
fn evaluate(file: &FamilyFile<'_>, m: usize, vertices: &[u16], query: Query) -> Option<([f32; M], f32, f32)> {
    let s = vertices.len();
    // Scaled vertices; for a ray, their components orthogonal to it (t: their positions along it), so
    // the ray becomes the origin and every query is "nearest point to `target`".
    let mut z = [[0.0f32; M]; M];
    let mut t = [0.0f32; M];
    for (k, &a) in vertices.iter().enumerate() {
        let anchor = file.anchor(a as usize)?;
        for j in 0..m {
            z[k][j] = scaled(file, j, anchor.objectives[j]);
        }
    }
    let target = match query {
        Query::Ray(u) => {
            for k in 0..s {
                t[k] = dot(m, &z[k], &u);
                for j in 0..m {
                    z[k][j] -= t[k] * u[j];
                }
            }
            [0.0; M]
        }
        Query::Point(p) => p,
    };
    // Faces by increasing size, vertices first; a face must be nearer by more than FACE_IMPROVEMENT
    // to replace the best so far, so ties go to fewer vertices (an exact anchor stays exact).
    let mut best = [0.0f32; M];
    best[0] = 1.0;
    let mut best_dist = distance(m, s, &z, &best, &target);
    for size in 1..=s {
        for mask in 1u32..(1 << s) {
            if mask.count_ones() as usize != size {
                continue;
            }
            let l = if size == 1 {
                let mut l = [0.0f32; M];
                l[mask.trailing_zeros() as usize] = 1.0;
                l
            } else {
                let Some(l) = solve_face(m, s, &z, &target, mask) else { continue };
                l
            };
            let d = distance(m, s, &z, &l, &target);
            if d < best_dist - FACE_IMPROVEMENT {
                best = l;
                best_dist = d;
            }
        }
    }
    let along = (0..s).map(|k| best[k] * t[k]).sum();
    Some((best, best_dist, along))
}

fn dot(m: usize, a: &[f32; M], b: &[f32; M]) -> f32 {
    (0..m).map(|j| a[j] * b[j]).sum()
}

/// Distance from `target` to the point `Σ λ_k z_k`, measured directly (no cancellation).
fn distance(m: usize, s: usize, z: &[[f32; M]; M], lambda: &[f32; M], target: &[f32; M]) -> f32 {
    let mut d2 = 0.0;
    for j in 0..m {
        let v = (0..s).map(|k| lambda[k] * z[k][j]).sum::<f32>() - target[j];
        d2 += v * v;
    }
    libm::sqrtf(d2)
}

/// Nearest point to `target` on the affine hull of the face `mask` (at least two vertices), if it is
/// unique and inside the face: with the face's first vertex `a` and edges `d_i = z_i − a`, solve the
/// normal equations `(DᵀD) μ = Dᵀ(target − a)` by Gaussian elimination with partial pivoting;
/// `λ_a = 1 − Σ μ`, `λ_i = μ_i`.
fn solve_face(m: usize, s: usize, z: &[[f32; M]; M], target: &[f32; M], mask: u32) -> Option<[f32; M]> {
    let mut idx = [0usize; M];
    let mut q = 0;
    for k in (0..s).filter(|k| mask & (1 << k) != 0) {
        idx[q] = k;
        q += 1;
    }
    let n = q - 1;
    let a = &z[idx[0]];
    let mut d = [[0.0f32; M]; M];
    let mut r = [0.0f32; M];
    for i in 0..n {
        for j in 0..m {
            d[i][j] = z[idx[i + 1]][j] - a[j];
        }
    }
    for j in 0..m {
        r[j] = target[j] - a[j];
    }
    let mut g = [[0.0f32; M]; M]; // the augmented system [DᵀD | Dᵀr], n ≤ 7 rows
    for i in 0..n {
        for k in 0..n {
            g[i][k] = dot(m, &d[i], &d[k]);
        }
        g[i][n] = dot(m, &d[i], &r);
    }
    let scale = (0..n).fold(0.0f32, |s, i| s.max(g[i][i]));
    for col in 0..n {
        let pivot = (col..n).max_by(|&x, &y| g[x][col].abs().total_cmp(&g[y][col].abs()))?;
        if g[pivot][col].abs() <= 1e-6 * scale {
            return None;
        }
        g.swap(col, pivot);
        for row in 0..n {
            if row != col {
                let f = g[row][col] / g[col][col];
                for k in col..=n {
                    g[row][k] -= f * g[col][k];
                }
            }
        }
    }
    let mut out = [0.0f32; M];
    let mut first = 1.0f32;
    for i in 0..n {
        let mu = g[i][n] / g[i][i];
        out[idx[i + 1]] = mu;
        first -= mu;
    }
    out[idx[0]] = first;
    // Inside the face up to rounding; coordinates that are zero up to rounding snap to 0, so a query on
    // an anchor yields exactly that anchor.
    let mut sum = 0.0;
    for &k in &idx[..q] {
        if out[k].is_nan() || out[k] < -1e-5 {
            return None;
        }
        if out[k] < 1e-6 {
            out[k] = 0.0;
        }
        sum += out[k];
    }
    if sum <= 0.0 {
        return None;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
    Some(out)
}
