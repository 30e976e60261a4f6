//! Where a preference or a target lands on the continuous front (FORMAT.md §9).
//!
//! Objective space is scaled: `z = (F − reference) / scale`. A *candidate* is a simplex of a family, or
//! a lone anchor of a family without simplices. For each candidate the point `p = Σ λ_k z_k`
//! (barycentric `λ ≥ 0`, `Σ λ = 1`) closest to the query is found exactly, by solving the quadratic
//! programme on every face of the simplex (at most 2^m − 1 small linear systems).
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
pub const MEET_TOLERANCE: f64 = 1e-5;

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
    Ray([f64; M]),
    Point([f64; M]),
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
    let norm = libm::sqrt(weight.iter().map(|&w| w as f64 * w as f64).sum::<f64>());
    if norm == 0.0 {
        return Err(Error::ZeroPreference);
    }
    let mut u = [0.0; M];
    for (u, &w) in u.iter_mut().zip(weight) {
        *u = w as f64 / norm;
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

fn scaled(file: &FamilyFile<'_>, j: usize, f: f32) -> f64 {
    (f as f64 - file.reference_point()[j] as f64) / file.objective_scale()[j] as f64
}

struct Best {
    sel: Selection,
    dist: f64,
    along: f64,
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
                    let _ = coords.push(l as f32);
                }
                for j in 0..m {
                    let mut f = 0.0f64;
                    for (k, &a) in vertices.iter().enumerate() {
                        if let Some(anchor) = file.anchor(a as usize) {
                            f += lambda[k] * anchor.objectives[j] as f64;
                        }
                    }
                    let _ = objectives.push(f as f32);
                }
                let sel = Selection {
                    family: family.index(),
                    simplex,
                    anchors: vertices,
                    coords,
                    objectives,
                    distance: dist as f32,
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
#[inline(never)] // keeps the f64 (soft-float on Cortex-M4F) code from being duplicated into callers
fn evaluate(file: &FamilyFile<'_>, m: usize, vertices: &[u16], query: Query) -> Option<([f64; M], f64, f64)> {
    let s = vertices.len();
    // Scaled vertices; for a ray, their components orthogonal to it (t: their positions along it).
    let mut z = [[0.0f64; M]; M];
    let mut t = [0.0f64; M];
    for (k, &a) in vertices.iter().enumerate() {
        let anchor = file.anchor(a as usize)?;
        for j in 0..m {
            z[k][j] = scaled(file, j, anchor.objectives[j]);
        }
    }
    let dot = |a: &[f64; M], b: &[f64; M]| (0..m).map(|j| a[j] * b[j]).sum::<f64>();
    // Quadratic programme min λᵀHλ − 2cᵀλ over the simplex: the squared distance up to a constant.
    let mut c = [0.0f64; M];
    match query {
        Query::Ray(u) => {
            for k in 0..s {
                t[k] = dot(&z[k], &u);
                for j in 0..m {
                    z[k][j] -= t[k] * u[j];
                }
            }
        }
        Query::Point(p) => {
            for k in 0..s {
                c[k] = dot(&z[k], &p);
            }
        }
    }
    let mut h = [[0.0f64; M]; M];
    for k in 0..s {
        for l in 0..s {
            h[k][l] = dot(&z[k], &z[l]);
        }
    }
    let (lambda, _) = solve_on_simplex(&h, &c, s);
    // The distance is measured from the point itself, not from the quadratic's value, which would
    // lose digits to cancellation where the front crosses the ray.
    let mut d2 = 0.0;
    for j in 0..m {
        let mut v: f64 = (0..s).map(|k| lambda[k] * z[k][j]).sum();
        if let Query::Point(p) = query {
            v -= p[j];
        }
        d2 += v * v;
    }
    let along = (0..s).map(|k| lambda[k] * t[k]).sum();
    Some((lambda, libm::sqrt(d2), along))
}

/// Minimises `λᵀHλ − 2cᵀλ` over the standard simplex of dimension `s − 1` by visiting every face
/// (vertices first) and solving its equality-constrained problem; returns `(λ, value)`.
#[inline(never)]
fn solve_on_simplex(h: &[[f64; M]; M], c: &[f64; M], s: usize) -> ([f64; M], f64) {
    let value = |l: &[f64; M]| {
        let mut v = 0.0;
        for k in 0..s {
            v -= 2.0 * c[k] * l[k];
            for j in 0..s {
                v += l[k] * h[k][j] * l[j];
            }
        }
        v
    };
    let mut best = [0.0; M];
    best[0] = 1.0;
    let mut best_value = value(&best);
    for size in 1..=s {
        for mask in 1u32..(1 << s) {
            if mask.count_ones() as usize != size {
                continue;
            }
            let Some(l) = solve_face(h, c, s, mask) else { continue };
            let v = value(&l);
            // A higher-dimensional face must be clearly better, so rounding noise never turns an
            // exact anchor hit into a two-anchor blend.
            if v < best_value - 1e-12 * (1.0 + best_value.abs()) {
                best = l;
                best_value = v;
            }
        }
    }
    (best, best_value)
}

/// Stationary point of the problem restricted to the face `mask`, if it is unique and inside the face.
#[inline(never)]
fn solve_face(h: &[[f64; M]; M], c: &[f64; M], s: usize, mask: u32) -> Option<[f64; M]> {
    let mut idx = [0usize; M];
    let mut q = 0;
    for (k, slot) in (0..s).filter(|k| mask & (1 << k) != 0).zip(0..) {
        idx[slot] = k;
        q += 1;
    }
    let mut out = [0.0; M];
    if q == 1 {
        out[idx[0]] = 1.0;
        return Some(out);
    }
    // KKT system [2H 1; 1ᵀ 0][λ; μ] = [2c; 1], at most 9 × 9, Gaussian elimination with partial pivoting.
    const N: usize = M + 1;
    let n = q + 1;
    let mut a = [[0.0f64; N + 1]; N];
    for i in 0..q {
        for j in 0..q {
            a[i][j] = 2.0 * h[idx[i]][idx[j]];
        }
        a[i][q] = 1.0;
        a[q][i] = 1.0;
        a[i][n] = 2.0 * c[idx[i]];
    }
    a[q][n] = 1.0;
    let scale = a.iter().take(n).flat_map(|r| r[..n].iter()).fold(0.0f64, |s, v| s.max(v.abs()));
    for col in 0..n {
        let pivot = (col..n).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[pivot][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, pivot);
        for row in 0..n {
            if row != col {
                let f = a[row][col] / a[col][col];
                for k in col..=n {
                    a[row][k] -= f * a[col][k];
                }
            }
        }
    }
    let mut sum = 0.0;
    for i in 0..q {
        let l = a[i][n] / a[i][i];
        if l.is_nan() || l < -1e-9 {
            return None;
        }
        // Snap coordinates that are zero up to rounding, for the same reason.
        out[idx[i]] = if l < 1e-9 { 0.0 } else { l };
        sum += out[idx[i]];
    }
    if sum <= 0.0 {
        return None;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
    Some(out)
}
