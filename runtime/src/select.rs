//! Where a preference or a target lands on the continuous front (FORMAT.md §9).
//!
//! Objective space is scaled: `z = (F − reference) / scale`. A *candidate* is a simplex of a family, or
//! a lone anchor of a family without simplices; its points are `p = Σ λ_k z_k` (barycentric `λ ≥ 0`,
//! `Σ λ = 1`). Everything is f32: the Cortex-M4F's FPU does it in hardware.
//!
//! * Preference ω (§9.2), a **Tchebycheff rule**: with `u = ω/|ω|`, the chosen point maximises
//!   `g(p) = min_{j: u_j > 0} p_j / u_j` over the whole front, and among the points whose `g` ties
//!   with the best (to a relative [`TIE`]) the one with the largest `Σ_j p_j`. On the ray
//!   `p = t·u` this is `t`, so where the ray meets the front the farthest point wins; across a gap
//!   between families it is the better compromise; a point that another dominates never wins (the
//!   other has `g` at least as large and a larger sum), and the ray through an anchor that nothing
//!   dominates returns that anchor with `λ = 1`. `g` is piecewise linear and concave on a simplex,
//!   so its maximum is a basic solution of a small linear program: [`basic_points`] visits every
//!   face of the simplex with every set of as many tight objectives, one small linear system each.
//! * Target F* (§9.3): the candidate point nearest to `z*` (Euclidean), found face by face by least
//!   squares ([`closest_point`]).
//!
//! Ties keep the earlier candidate (families in order, simplices in order) and, inside a candidate,
//! the earlier face (fewer vertices first), so a query that lands on an anchor gets exactly that anchor.
//! Non-finite values (scaled objectives that overflow f32) are never compared: such points are
//! skipped, and a file with no finite point gives [`Error::NoFinitePoint`].

// Small dense linear algebra over fixed arrays reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

use heapless::Vec;
use pgmorl_format::{FamilyFile, MAX_OBJECTIVES};

use crate::Error;

/// Relative tolerance of the preference rule's ties: a point whose `g` is within `TIE·g*` of the
/// best `g*` ties with it, and among ties a later point replaces the best only with a sum larger by
/// more than `TIE·Σ` (f32 rounding of these sums is about 1e-6 relative).
pub const TIE: f32 = 1e-5;

/// A larger face replaces the nearest point so far only if it is nearer by more than this (scaled
/// units; target queries, §9.3).
pub const FACE_IMPROVEMENT: f32 = 1e-6;

/// Pivots at most this times the largest entry (in magnitude) of a system make it singular.
const SINGULAR: f32 = 1e-6;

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
    /// Distance in scaled objective space from the query: from the preference ray (0 where the ray
    /// meets the front), or from the target point.
    pub distance: f32,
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
    let length = libm::sqrtf(weight.iter().map(|&w| (w / max) * (w / max)).sum::<f32>());
    let mut u = [0.0; M];
    for (u, &w) in u.iter_mut().zip(weight) {
        *u = (w / max) / length;
    }
    // Pass 1: the best value g* over the front. Pass 2: the first point, in visiting order, of the
    // largest sum among those whose g ties with g*.
    let mut g_star = f32::NEG_INFINITY;
    visit(file, &u, |_, _, _, g, _| {
        if g > g_star {
            g_star = g;
        }
    });
    if g_star == f32::NEG_INFINITY {
        return Err(Error::NoFinitePoint);
    }
    let floor = g_star - TIE * g_star;
    let mut best: Option<(Candidate, [f32; M], [f32; M], f32)> = None;
    visit(file, &u, |cand, lambda, p, g, sum| {
        let better = match &best {
            _ if g < floor => false,
            None => true,
            Some((.., s)) => sum > *s + TIE * *s,
        };
        if better {
            best = Some((*cand, *lambda, *p, sum));
        }
    });
    let (cand, lambda, p, _) = best.ok_or(Error::NoFinitePoint)?;
    // Distance from the ray: the norm of the scaled point's component orthogonal to u.
    let t = dot(m, &p, &u);
    let mut v = [0.0f32; M];
    for j in 0..m {
        v[j] = p[j] - t * u[j];
    }
    Ok(selection(file, &cand, &lambda, norm(&v[..m])))
}

/// The Euclidean norm, scaled by the largest magnitude first so that finite vectors never overflow.
fn norm(v: &[f32]) -> f32 {
    let max = v.iter().fold(0.0f32, |a, x| a.max(x.abs()));
    if max == 0.0 || !max.is_finite() {
        return max;
    }
    max * libm::sqrtf(v.iter().map(|x| (x / max) * (x / max)).sum::<f32>())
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
    let mut y = [0.0; M];
    for (j, y) in y.iter_mut().enumerate().take(m) {
        *y = scaled(file, j, target[j]);
        if !y.is_finite() {
            return Err(Error::BadPreference { index: j });
        }
    }
    let mut best: Option<(Candidate, [f32; M], f32)> = None;
    for cand in candidates(file) {
        let Some(z) = vertices(file, &cand) else { continue };
        let Some((lambda, dist)) = closest_point(m, cand.len, &z, &y) else { continue };
        if best.as_ref().is_none_or(|b| dist < b.2) {
            best = Some((cand, lambda, dist));
        }
    }
    let (cand, lambda, dist) = best.ok_or(Error::NoFinitePoint)?;
    Ok(selection(file, &cand, &lambda, dist))
}

/// A candidate: its family, simplex and global vertex indices.
#[derive(Clone, Copy)]
struct Candidate {
    family: usize,
    simplex: Option<usize>,
    vertices: [u16; M],
    len: usize,
}

/// Every candidate of the file, in file order: family by family, its simplices in order, then its
/// anchors that no simplex of the family uses (all of them in a family without simplices).
fn candidates<'f>(file: &FamilyFile<'f>) -> impl Iterator<Item = Candidate> + use<'f> {
    file.families().flat_map(|family| {
        let simplices = family.num_simplices();
        (0..simplices + family.num_anchors()).filter_map(move |c| {
            let mut cand = Candidate { family: family.index(), simplex: None, vertices: [0; M], len: 0 };
            if c < simplices {
                let s = family.simplex(c)?;
                for (slot, &v) in cand.vertices.iter_mut().zip(s.vertices()) {
                    // A valid file has fewer than 2^16 anchors.
                    *slot = (family.first_anchor() + v as usize) as u16;
                }
                cand.len = s.vertices().len();
                cand.simplex = Some(c);
            } else {
                let local = c - simplices;
                let used = (0..simplices)
                    .any(|k| family.simplex(k).is_some_and(|s| s.vertices().iter().any(|&v| v as usize == local)));
                if used {
                    return None;
                }
                cand.vertices[0] = (family.first_anchor() + local) as u16;
                cand.len = 1;
            }
            Some(cand)
        })
    })
}

/// The scaled objectives of a candidate's vertices; `None` if one is not finite.
fn vertices(file: &FamilyFile<'_>, cand: &Candidate) -> Option<[[f32; M]; M]> {
    let m = file.num_objectives();
    let mut z = [[0.0f32; M]; M];
    for k in 0..cand.len {
        let anchor = file.anchor(cand.vertices[k] as usize)?;
        for j in 0..m {
            z[k][j] = scaled(file, j, anchor.objectives[j]);
            if !z[k][j].is_finite() {
                return None;
            }
        }
    }
    Some(z)
}

/// Calls `f(candidate, λ, p, g, Σp)` for every basic point of every candidate (FORMAT.md §9.2), in
/// visiting order, skipping points whose `g` or sum is not finite.
fn visit(file: &FamilyFile<'_>, u: &[f32; M], mut f: impl FnMut(&Candidate, &[f32; M], &[f32; M], f32, f32)) {
    let m = file.num_objectives();
    let positive = (0..m).filter(|&j| u[j] > 0.0).fold(0u32, |mask, j| mask | (1 << j));
    for cand in candidates(file) {
        let Some(z) = vertices(file, &cand) else { continue };
        basic_points(m, cand.len, &z, u, positive, |lambda| {
            let mut p = [0.0f32; M];
            for j in 0..m {
                p[j] = (0..cand.len).map(|k| lambda[k] * z[k][j]).sum();
            }
            let g = (0..m).filter(|&j| positive & (1 << j) != 0).map(|j| p[j] / u[j]).fold(f32::INFINITY, f32::min);
            let sum: f32 = p[..m].iter().sum();
            if g.is_finite() && sum.is_finite() {
                f(&cand, lambda, &p, g, sum);
            }
        });
    }
}
fn scaled(file: &FamilyFile<'_>, j: usize, f: f32) -> f32 {
    (f - file.reference_point()[j]) / file.objective_scale()[j]
}

/// The selection for candidate `cand` at coordinates `lambda`.
fn selection(file: &FamilyFile<'_>, cand: &Candidate, lambda: &[f32; M], distance: f32) -> Selection {
    let m = file.num_objectives();
    let mut sel = Selection {
        family: cand.family,
        simplex: cand.simplex,
        anchors: Vec::new(),
        coords: Vec::new(),
        objectives: Vec::new(),
        distance,
    };
    for k in 0..cand.len {
        // At most M = MAX_OBJECTIVES entries each: the pushes cannot fail.
        let _ = sel.anchors.push(cand.vertices[k]);
        let _ = sel.coords.push(lambda[k]);
    }
    for j in 0..m {
        let mut f = 0.0f32;
        for k in 0..cand.len {
            if let Some(anchor) = file.anchor(cand.vertices[k] as usize) {
                f += lambda[k] * anchor.objectives[j];
            }
        }
        let _ = sel.objectives.push(f);
    }
    sel
}

/// The faces of an `s`-vertex simplex as vertex masks (bit k = vertex k): by increasing size, and
/// within a size by increasing mask.
fn faces(s: usize) -> impl Iterator<Item = u32> {
    (1..=s as u32).flat_map(move |size| (1u32..(1 << s)).filter(move |f| f.count_ones() == size))
}

/// The coordinates of the vertex `k` alone.
fn unit(k: usize) -> [f32; M] {
    let mut l = [0.0f32; M];
    l[k] = 1.0;
    l
}

/// The basic points of the preference rule's linear program on one candidate (FORMAT.md §9.2):
/// every vertex, and for every face of `q ≥ 2` vertices and every set `J` of `q` objectives with
/// `u_j > 0` (increasing bit mask over objectives), the point of the face where the `q` ratios
/// `p_j / u_j, j ∈ J` are equal, if it is unique and inside the face. `g`'s maximum over the
/// candidate, and the largest sum among its maximisers, are attained at such points.
fn basic_points(m: usize, s: usize, z: &[[f32; M]; M], u: &[f32; M], positive: u32, mut f: impl FnMut(&[f32; M])) {
    let objectives = positive.count_ones() as usize;
    for face in faces(s) {
        let q = face.count_ones() as usize;
        if q == 1 {
            f(&unit(face.trailing_zeros() as usize));
            continue;
        }
        if q > objectives {
            continue;
        }
        for tight in (1u32..(1 << m)).filter(|t| t.count_ones() as usize == q && t & !positive == 0) {
            if let Some(l) = solve_tight(z, u, face, tight) {
                f(&l);
            }
        }
    }
}

/// The indices of the set bits of `mask`, in increasing order, and their count.
fn bits(mask: u32) -> ([usize; M], usize) {
    let mut idx = [0usize; M];
    let mut q = 0;
    for k in 0..M {
        if mask & (1 << k) != 0 {
            idx[q] = k;
            q += 1;
        }
    }
    (idx, q)
}

/// The point of face `face` where the ratios `p_j / u_j` of the objectives `tight` (as many as the
/// face has vertices) are equal: with the face's vertices `v_0 … v_{q−1}` and objectives
/// `j_0 < … < j_{q−1}`, the `q × q` system `Σ_c λ_c (z_{v_c, j_i}/u_{j_i} − z_{v_c, j_0}/u_{j_0}) = 0`
/// for `i = 1 … q−1` and `Σ_c λ_c = 1`.
fn solve_tight(z: &[[f32; M]; M], u: &[f32; M], face: u32, tight: u32) -> Option<[f32; M]> {
    let (idx, q) = bits(face);
    let (jdx, _) = bits(tight);
    let mut g = [[0.0f32; M + 1]; M];
    for i in 0..q - 1 {
        let (j, j0) = (jdx[i + 1], jdx[0]);
        for c in 0..q {
            g[i][c] = z[idx[c]][j] / u[j] - z[idx[c]][j0] / u[j0];
        }
    }
    for c in 0..q {
        g[q - 1][c] = 1.0;
    }
    g[q - 1][q] = 1.0;
    let scale = (0..q).flat_map(|i| g[i][..q].iter()).fold(0.0f32, |a, v| a.max(v.abs()));
    let mu = eliminate(&mut g, q, scale)?;
    let mut out = [0.0f32; M];
    for c in 0..q {
        out[idx[c]] = mu[c];
    }
    snap(out, &idx[..q])
}

/// Solves the `n × n` system in the augmented matrix `g` (right-hand side in column `n`) by
/// Gauss–Jordan elimination with partial pivoting: for each column in order, the pivot is the first
/// row at or below it of largest magnitude in that column; the system is singular (`None`) if that
/// magnitude is at most [`SINGULAR`] × `scale`, or not finite. Returns `x_i = g[i][n] / g[i][i]`.
fn eliminate(g: &mut [[f32; M + 1]; M], n: usize, scale: f32) -> Option<[f32; M]> {
    for col in 0..n {
        let mut pivot = col;
        for row in col + 1..n {
            if g[row][col].abs() > g[pivot][col].abs() {
                pivot = row;
            }
        }
        let p = g[pivot][col].abs();
        if !p.is_finite() || p <= SINGULAR * scale {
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
    let mut x = [0.0f32; M];
    for i in 0..n {
        x[i] = g[i][n] / g[i][i];
    }
    Some(x)
}

/// Coordinates inside the face up to rounding: `None` if one (of `face`) is not finite or below
/// −1e-5; those below 1e-6 become 0 (so a query on an anchor yields exactly that anchor), then all
/// are divided by their sum (in face order), which must be positive.
fn snap(mut out: [f32; M], face: &[usize]) -> Option<[f32; M]> {
    let mut sum = 0.0f32;
    for &k in face {
        if !out[k].is_finite() || out[k] < -1e-5 {
            return None;
        }
        if out[k] < 1e-6 {
            out[k] = 0.0;
        }
        sum += out[k];
    }
    if sum.is_nan() || sum <= 0.0 {
        return None;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
    Some(out)
}

/// The point of one candidate nearest to `y` (FORMAT.md §9.1): `(λ, distance)`, faces by increasing
/// size; a face replaces the best so far only when nearer by more than [`FACE_IMPROVEMENT`], so
/// ties go to fewer vertices (an exact anchor stays exact). `None` if no distance is finite.
fn closest_point(m: usize, s: usize, z: &[[f32; M]; M], y: &[f32; M]) -> Option<([f32; M], f32)> {
    let mut best: Option<([f32; M], f32)> = None;
    for face in faces(s) {
        let l = if face.count_ones() == 1 {
            unit(face.trailing_zeros() as usize)
        } else {
            let Some(l) = solve_face(m, z, y, face) else { continue };
            l
        };
        let d = distance(m, s, z, &l, y);
        if d.is_finite() && best.as_ref().is_none_or(|b| d < b.1 - FACE_IMPROVEMENT) {
            best = Some((l, d));
        }
    }
    best
}

fn dot(m: usize, a: &[f32; M], b: &[f32; M]) -> f32 {
    (0..m).map(|j| a[j] * b[j]).sum()
}

/// Distance from `y` to the point `Σ λ_k z_k`, measured directly (no cancellation).
fn distance(m: usize, s: usize, z: &[[f32; M]; M], lambda: &[f32; M], y: &[f32; M]) -> f32 {
    let mut v = [0.0f32; M];
    for j in 0..m {
        v[j] = (0..s).map(|k| lambda[k] * z[k][j]).sum::<f32>() - y[j];
    }
    norm(&v[..m])
}

/// Nearest point to `y` on the affine hull of the face `mask` (at least two vertices), if it is
/// unique and inside the face: with the face's first vertex `a` and edges `d_i = z_i − a`, solve the
/// normal equations `(DᵀD) μ = Dᵀ(y − a)` ([`eliminate`], scale: the largest diagonal entry of
/// `DᵀD`); `λ_a = 1 − μ_1 − μ_2 − …` (subtracted in order), `λ_i = μ_i`; then [`snap`].
fn solve_face(m: usize, z: &[[f32; M]; M], y: &[f32; M], mask: u32) -> Option<[f32; M]> {
    let (idx, q) = bits(mask);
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
        r[j] = y[j] - a[j];
    }
    let mut g = [[0.0f32; M + 1]; M]; // the augmented system [DᵀD | Dᵀr], n ≤ 7 rows
    for i in 0..n {
        for k in 0..n {
            g[i][k] = dot(m, &d[i], &d[k]);
        }
        g[i][n] = dot(m, &d[i], &r);
    }
    let scale = (0..n).fold(0.0f32, |s, i| s.max(g[i][i]));
    let mu = eliminate(&mut g, n, scale)?;
    let mut out = [0.0f32; M];
    let mut first = 1.0f32;
    for i in 0..n {
        out[idx[i + 1]] = mu[i];
        first -= mu[i];
    }
    out[idx[0]] = first;
    snap(out, &idx[..q])
}
