//! The Pareto analysis stage (paper §3.5): policy families in the archive and a continuous
//! representation of each.
//!
//! The archived policies' actor parameters are embedded in 2-D with t-SNE ([`tsne`]), the embedding
//! is clustered with k-means ([`kmeans`], k chosen by the silhouette in [`choose_k`]), and each
//! cluster — a family — is ordered along its front segment ([`front_order`]) and cut into the
//! simplices the runtime interpolates on ([`simplices`]). [`analyse`] runs the whole stage and
//! gives an [`Analysis`], the content of `RUN/analysis.json` that `pgmorl analyze` writes.
//!
//! Everything here is a pure, deterministic computation on numbers: the same input and seed give
//! the same result bit for bit (every random choice comes from [`Rng`], every sum runs in a fixed
//! order), so an analysis can be reproduced from the archive and the seed alone.

use serde::{Deserialize, Serialize};

use crate::{ConfigError, Rng, TrainerError};

/// The `format` tag of `analysis.json`.
pub const FORMAT: &str = "pgmorl-analysis/1";

/// The silhouette a clustering must exceed for [`choose_k`] to prefer it to one family: at or below
/// 0.25 the clusters are no substantial structure (Kaufman & Rousseeuw's rule of thumb).
pub const MIN_SILHOUETTE: f64 = 0.25;

fn analysis_error(reason: impl Into<String>) -> TrainerError {
    TrainerError::Analysis { reason: reason.into() }
}

// ---------------------------------------------------------------------------------------------
// t-SNE

/// Settings of [`tsne`]; the defaults are van der Maaten & Hinton's except the learning rate: 50,
/// scikit-learn's "auto" rate max(n/48, 50) for every archive below ~2,400 policies. The classic 200
/// is unstable at archive sizes (3 blobs of 15 points: a blob split for 4 of 8 seeds at 500
/// iterations, the KL divergence swinging at 1000; at 50 every seed recovered them, here and in
/// scikit-learn 1.9.1's exact t-SNE).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TsneConfig {
    /// The effective number of neighbours of each point (clamped to at most (n − 1)/3).
    pub perplexity: f64,
    /// Gradient-descent iterations.
    pub iterations: usize,
    /// Step size of gradient descent.
    pub learning_rate: f64,
    /// Factor on the affinities during the first 250 iterations, so that clusters form first.
    pub early_exaggeration: f64,
    /// Seed of the initial positions.
    pub seed: u64,
}

impl Default for TsneConfig {
    fn default() -> Self {
        Self { perplexity: 30.0, iterations: 1000, learning_rate: 50.0, early_exaggeration: 12.0, seed: 0 }
    }
}

impl TsneConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, value: String, reason| Err(ConfigError { field, value, reason });
        if !(self.perplexity.is_finite() && self.perplexity >= 1.0) {
            return bad("perplexity", self.perplexity.to_string(), "a number of neighbours, at least 1");
        }
        if self.iterations == 0 {
            return bad("iterations", "0".into(), "at least 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate", self.learning_rate.to_string(), "a positive number");
        }
        if !(self.early_exaggeration.is_finite() && self.early_exaggeration >= 1.0) {
            return bad("early_exaggeration", self.early_exaggeration.to_string(), "a number of at least 1");
        }
        Ok(())
    }
}

/// A 2-D embedding made by [`tsne`].
#[derive(Debug, Clone, PartialEq)]
pub struct Embedding {
    /// One position per input point, in input order.
    pub points: Vec<[f64; 2]>,
    /// KL(P‖Q) of the final positions (0 where t-SNE was not run, see `optimised`).
    pub kl_divergence: f64,
    /// The perplexity used: the requested one, clamped to at most (n − 1)/3.
    pub perplexity: f64,
    /// Whether the requested perplexity was lowered to (n − 1)/3.
    pub perplexity_clamped: bool,
    /// False for n ≤ 3 points, which are laid out on a line instead (t-SNE has nothing to learn
    /// from one or two neighbours).
    pub optimised: bool,
}

/// Iterations with early exaggeration and the low momentum (the reference's 250).
const EXAGGERATION_ITERATIONS: usize = 250;
const INITIAL_MOMENTUM: f64 = 0.5;
const FINAL_MOMENTUM: f64 = 0.8;
const MIN_GAIN: f64 = 0.01;
/// Standard deviation of the initial positions.
const INITIAL_SIGMA: f64 = 1e-4;
/// Tolerance on each point's entropy (nats) in the perplexity search, and its step cap.
const ENTROPY_TOLERANCE: f64 = 1e-5;
const SEARCH_STEPS: usize = 200;

/// Squared Euclidean distances of every pair, row-major `n × n`, after checking the input.
fn pairwise_sq_distances(points: &[Vec<f64>]) -> Result<Vec<f64>, TrainerError> {
    use rayon::prelude::*;
    let Some(first) = points.first() else {
        return Err(analysis_error("no points to embed"));
    };
    let dim = first.len();
    for (i, p) in points.iter().enumerate() {
        if p.len() != dim {
            return Err(analysis_error(format!("point {i} has {} coordinates, point 0 has {dim}", p.len())));
        }
        if let Some(j) = p.iter().position(|v| !v.is_finite()) {
            return Err(analysis_error(format!("point {i}: coordinate {j} is not finite ({})", p[j])));
        }
    }
    let n = points.len();
    // Rows in parallel, each entry summed in order: the result does not depend on the threads.
    let upper: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|i| {
            points[i + 1..]
                .iter()
                .map(|q| points[i].iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
                .collect()
        })
        .collect();
    let mut d = vec![0.0; n * n];
    for (i, row) in upper.iter().enumerate() {
        for (off, &v) in row.iter().enumerate() {
            let j = i + 1 + off;
            d[i * n + j] = v;
            d[j * n + i] = v;
        }
    }
    if d.iter().any(|v| !v.is_finite()) {
        return Err(analysis_error("a squared distance overflows (coordinates too large)"));
    }
    Ok(d)
}

/// Conditional affinities `p_{j|i}` of row `i` with the bandwidth whose perplexity is `perplexity`.
fn conditional_row(d: &[f64], i: usize, n: usize, perplexity: f64, out: &mut [f64]) {
    let row = &d[i * n..(i + 1) * n];
    // Distances relative to the nearest neighbour: the same affinities, without underflow.
    let nearest = (0..n).filter(|&j| j != i).map(|j| row[j]).fold(f64::INFINITY, f64::min);
    let target = perplexity.ln();
    let (mut beta, mut lo, mut hi) = (1.0f64, 0.0f64, f64::INFINITY);
    for _ in 0..SEARCH_STEPS {
        let (mut sum, mut weighted) = (0.0, 0.0);
        for j in 0..n {
            out[j] = if j == i { 0.0 } else { (-(row[j] - nearest) * beta).exp() };
            sum += out[j];
            weighted += out[j] * (row[j] - nearest);
        }
        // sum ≥ 1: the nearest neighbour's term is exp(0).
        let entropy = sum.ln() + beta * weighted / sum;
        let diff = entropy - target;
        if diff.abs() <= ENTROPY_TOLERANCE {
            break;
        }
        if diff > 0.0 {
            lo = beta;
            beta = if hi.is_finite() { (beta + hi) / 2.0 } else { beta * 2.0 };
        } else {
            hi = beta;
            beta = (beta + lo) / 2.0;
        }
    }
    let sum: f64 = out.iter().sum();
    out.iter_mut().for_each(|v| *v /= sum);
}

/// Symmetrised joint affinities `p_ij = (p_{j|i} + p_{i|j}) / 2n`, row-major `n × n`.
fn joint_probabilities(d: &[f64], n: usize, perplexity: f64) -> Vec<f64> {
    let mut cond = vec![0.0; n * n];
    for (i, row) in cond.chunks_mut(n).enumerate() {
        conditional_row(d, i, n, perplexity, row);
    }
    let mut p = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            p[i * n + j] = (cond[i * n + j] + cond[j * n + i]) / (2.0 * n as f64);
        }
    }
    p
}

/// Student-t kernel `w_ij = 1 / (1 + |y_i − y_j|²)` into `w` (diagonal 0) and its sum over i ≠ j.
fn student_t(y: &[[f64; 2]], w: &mut [f64]) -> f64 {
    let n = y.len();
    let mut sum = 0.0;
    for i in 0..n {
        w[i * n + i] = 0.0;
        for j in i + 1..n {
            let (dx, dy) = (y[i][0] - y[j][0], y[i][1] - y[j][1]);
            let v = 1.0 / (1.0 + dx * dx + dy * dy);
            w[i * n + j] = v;
            w[j * n + i] = v;
            sum += 2.0 * v;
        }
    }
    sum
}

/// KL(P‖Q) with `q_ij = w_ij / sum`, over the pairs with `p_ij > 0`.
fn kl_divergence(p: &[f64], w: &[f64], sum: f64) -> f64 {
    p.iter().zip(w).filter(|(p, _)| **p > 0.0).map(|(p, w)| p * (p / (w / sum).max(f64::MIN_POSITIVE)).ln()).sum()
}

/// One to three points on a line, at their true distances (1-D metric MDS): what t-SNE would aim
/// for, without an optimisation that has no neighbourhoods to preserve.
fn line_layout(d: &[f64], n: usize) -> Vec<[f64; 2]> {
    let dist = |i: usize, j: usize| d[i * n + j].sqrt();
    let x: Vec<f64> = match n {
        1 => vec![0.0],
        2 => vec![0.0, dist(0, 1)],
        _ => {
            // The farthest pair spans the line; the third point goes to its projection on it.
            let (a, b, c) = [(0, 1, 2), (0, 2, 1), (1, 2, 0)]
                .into_iter()
                .fold((0, 1, 2), |best, t| if dist(t.0, t.1) > dist(best.0, best.1) { t } else { best });
            let ab = dist(a, b);
            let mut x = vec![0.0; 3];
            if ab > 0.0 {
                x[b] = ab;
                x[c] = (d[a * n + c] + d[a * n + b] - d[b * n + c]) / (2.0 * ab);
            }
            x
        }
    };
    let mean = x.iter().sum::<f64>() / n as f64;
    x.iter().map(|v| [v - mean, 0.0]).collect()
}

/// Exact t-SNE (van der Maaten & Hinton 2008) of `points` into 2-D.
///
/// Gaussian affinities with a per-point binary search for the perplexity, symmetrised; Student-t
/// similarities in the embedding; gradient descent on KL(P‖Q) with momentum 0.5 (0.8 after 250
/// iterations), early exaggeration for the first 250 iterations and the reference implementation's
/// per-coordinate gains (+0.2 while the gradient keeps its direction, ×0.8 when it flips, at least
/// 0.01). Initial positions are normal with σ = 1e-4 from [`Rng`] seeded with `config.seed`. The
/// perplexity is clamped to at most (n − 1)/3 (the result says so): a point cannot have more
/// effective neighbours than a third of the others and keep them distinguishable. No PCA
/// pre-reduction: pairwise distances are computed once, exactly, in f64. O(n²) memory and time per
/// iteration — meant for archives of hundreds of policies.
///
/// One, two or three points are laid out on a line at their true distances instead. Duplicate
/// points are fine (they end up next to each other).
///
/// # Errors
/// [`TrainerError::Config`] for an invalid `config`, [`TrainerError::Analysis`] for no points,
/// points of different lengths, non-finite coordinates, or (never seen) a non-finite result.
pub fn tsne(points: &[Vec<f64>], config: &TsneConfig) -> Result<Embedding, TrainerError> {
    config.validate()?;
    let d = pairwise_sq_distances(points)?;
    let n = points.len();
    let max_perplexity = (n - 1) as f64 / 3.0;
    let perplexity = config.perplexity.min(max_perplexity);
    let perplexity_clamped = perplexity < config.perplexity;
    if n <= 3 {
        return Ok(Embedding {
            points: line_layout(&d, n),
            kl_divergence: 0.0,
            perplexity,
            perplexity_clamped,
            optimised: false,
        });
    }
    let p = joint_probabilities(&d, n, perplexity);
    drop(d);

    let mut rng = Rng::new(config.seed);
    let mut y: Vec<[f64; 2]> = (0..n).map(|_| [rng.normal() * INITIAL_SIGMA, rng.normal() * INITIAL_SIGMA]).collect();
    let mut update = vec![[0.0f64; 2]; n];
    let mut gains = vec![[1.0f64; 2]; n];
    let mut w = vec![0.0; n * n];
    let mut grad = vec![[0.0f64; 2]; n];
    for it in 0..config.iterations {
        let (exaggeration, momentum) = if it < EXAGGERATION_ITERATIONS {
            (config.early_exaggeration, INITIAL_MOMENTUM)
        } else {
            (1.0, FINAL_MOMENTUM)
        };
        let sum = student_t(&y, &mut w);
        // dC/dy_i = 4 Σ_j (p_ij − q_ij) w_ij (y_i − y_j).
        for (i, g) in grad.iter_mut().enumerate() {
            let (mut gx, mut gy) = (0.0, 0.0);
            for j in 0..n {
                let wij = w[i * n + j];
                let f = (exaggeration * p[i * n + j] - wij / sum) * wij;
                gx += f * (y[i][0] - y[j][0]);
                gy += f * (y[i][1] - y[j][1]);
            }
            *g = [4.0 * gx, 4.0 * gy];
        }
        for i in 0..n {
            for c in 0..2 {
                let (g, u, gain) = (grad[i][c], &mut update[i][c], &mut gains[i][c]);
                *gain = if g * *u < 0.0 { *gain + 0.2 } else { *gain * 0.8 }.max(MIN_GAIN);
                *u = momentum * *u - config.learning_rate * *gain * g;
                y[i][c] += *u;
            }
        }
        // Keep the embedding centred (KL is invariant to translations; the numbers stay small).
        let (mx, my) = y.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
        let (mx, my) = (mx / n as f64, my / n as f64);
        y.iter_mut().for_each(|p| *p = [p[0] - mx, p[1] - my]);
    }
    let sum = student_t(&y, &mut w);
    let kl_divergence = kl_divergence(&p, &w, sum);
    if !kl_divergence.is_finite() || y.iter().flatten().any(|v| !v.is_finite()) {
        return Err(analysis_error("t-SNE diverged (a non-finite position); lower the learning rate"));
    }
    Ok(Embedding { points: y, kl_divergence, perplexity, perplexity_clamped, optimised: true })
}

// ---------------------------------------------------------------------------------------------
// k-means

/// A partition of 2-D points made by [`kmeans`].
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// Each point's cluster, `0..k`, numbered in order of first appearance.
    pub labels: Vec<usize>,
    /// Each cluster's mean.
    pub centroids: Vec<[f64; 2]>,
    /// Sum of squared distances of the points to their centroids.
    pub inertia: f64,
}

/// k-means restarts (scikit-learn's `n_init`) and the cap on Lloyd iterations per restart.
const RESTARTS: u64 = 10;
const MAX_LLOYD_ITERATIONS: usize = 300;
/// Sub-stream of the seed for the restarts.
const STREAM_KMEANS: u64 = 31;

fn sq_dist(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// k-means++ seeding: each next centre drawn with probability proportional to the squared
/// distance to the nearest centre so far.
fn plus_plus(points: &[[f64; 2]], k: usize, rng: &mut Rng) -> Vec<[f64; 2]> {
    let n = points.len();
    let mut centres = vec![points[rng.below(n)]];
    let mut nearest: Vec<f64> = points.iter().map(|p| sq_dist(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        let pick = if total > 0.0 {
            let r = rng.uniform() * total;
            let mut acc = 0.0;
            // The last point with weight, should rounding leave `r` past the end.
            let mut pick = nearest.iter().rposition(|&v| v > 0.0).unwrap_or(0);
            for (i, &v) in nearest.iter().enumerate() {
                acc += v;
                if v > 0.0 && acc > r {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            rng.below(n) // all points coincide with a centre: any is as good
        };
        let c = points[pick];
        nearest.iter_mut().zip(points).for_each(|(v, p)| *v = v.min(sq_dist(p, &c)));
        centres.push(c);
    }
    centres
}

/// Lloyd iterations from `centres` until no label changes (or the cap); no cluster is left empty.
fn lloyd(points: &[[f64; 2]], mut centres: Vec<[f64; 2]>) -> Clustering {
    let (n, k) = (points.len(), centres.len());
    let mut labels = vec![usize::MAX; n];
    for _ in 0..MAX_LLOYD_ITERATIONS {
        let mut changed = false;
        for (p, label) in points.iter().zip(labels.iter_mut()) {
            // Ties keep the current cluster, so that equidistant points cannot cycle.
            let mut best = *label;
            let mut best_d = if best < k { sq_dist(p, &centres[best]) } else { f64::INFINITY };
            for (c, centre) in centres.iter().enumerate() {
                let d = sq_dist(p, centre);
                if d < best_d {
                    (best, best_d) = (c, d);
                }
            }
            changed |= best != *label;
            *label = best;
        }
        // An empty cluster takes the point farthest from its centre among clusters of two or more.
        let mut counts = vec![0usize; k];
        labels.iter().for_each(|&l| counts[l] += 1);
        for c in 0..k {
            if counts[c] > 0 {
                continue;
            }
            let far = (0..n)
                .filter(|&i| counts[labels[i]] > 1)
                .map(|i| (i, sq_dist(&points[i], &centres[labels[i]])))
                .fold(None, |best: Option<(usize, f64)>, (i, d)| match best {
                    Some((_, bd)) if bd >= d => best,
                    _ => Some((i, d)),
                });
            if let Some((i, _)) = far {
                counts[labels[i]] -= 1;
                labels[i] = c;
                counts[c] = 1;
                centres[c] = points[i];
                changed = true;
            }
        }
        let mut sums = vec![[0.0f64; 2]; k];
        for (p, &l) in points.iter().zip(&labels) {
            sums[l][0] += p[0];
            sums[l][1] += p[1];
        }
        for c in 0..k {
            if counts[c] > 0 {
                centres[c] = [sums[c][0] / counts[c] as f64, sums[c][1] / counts[c] as f64];
            }
        }
        if !changed {
            break;
        }
    }
    let inertia = points.iter().zip(&labels).map(|(p, &l)| sq_dist(p, &centres[l])).sum();
    Clustering { labels, centroids: centres, inertia }
}

/// k-means of 2-D points: k-means++ seeding, Lloyd iterations to convergence (at most 300), the
/// best of 10 restarts (lowest inertia; the first on ties), each restart seeded from `seed`, so the
/// result is deterministic. `k` is clamped to `1..=n`; every cluster has at least one point (an
/// empty one takes the point farthest from its centre), though with duplicate points two clusters
/// may share a position. Labels are renumbered in order of first appearance. Points should be
/// finite; no points give an empty clustering.
pub fn kmeans(points: &[[f64; 2]], k: usize, seed: u64) -> Clustering {
    let n = points.len();
    if n == 0 {
        return Clustering { labels: Vec::new(), centroids: Vec::new(), inertia: 0.0 };
    }
    let k = k.clamp(1, n);
    let restart = |r: u64| lloyd(points, plus_plus(points, k, &mut Rng::derive(seed, STREAM_KMEANS, r)));
    let mut best = restart(0);
    for r in 1..RESTARTS {
        let c = restart(r);
        if c.inertia < best.inertia {
            best = c;
        }
    }
    // Canonical numbering: the cluster of point 0 is 0, the next new one 1, …
    let mut map = vec![usize::MAX; k];
    let mut next = 0;
    for &l in &best.labels {
        if map[l] == usize::MAX {
            map[l] = next;
            next += 1;
        }
    }
    let mut centroids = vec![[0.0; 2]; next];
    for (old, &new) in map.iter().enumerate() {
        if new != usize::MAX {
            centroids[new] = best.centroids[old];
        }
    }
    Clustering { labels: best.labels.iter().map(|&l| map[l]).collect(), centroids, inertia: best.inertia }
}

/// The mean silhouette coefficient of a labelling: for each point, (b − a) / max(a, b) with `a` its
/// mean distance to the rest of its cluster and `b` the smallest mean distance to another cluster;
/// 0 for a point alone in its cluster and where a = b = 0 (as scikit-learn defines it). 0 when
/// there are fewer than two clusters or points. Only the first `min(points, labels)` entries count.
pub fn silhouette(points: &[[f64; 2]], labels: &[usize]) -> f64 {
    let n = points.len().min(labels.len());
    let k = labels[..n].iter().max().map_or(0, |&m| m + 1);
    let mut counts = vec![0usize; k];
    labels[..n].iter().for_each(|&l| counts[l] += 1);
    if n < 2 || counts.iter().filter(|&&c| c > 0).count() < 2 {
        return 0.0;
    }
    let mut total = 0.0;
    let mut sums = vec![0.0; k];
    for i in 0..n {
        let own = labels[i];
        if counts[own] < 2 {
            continue; // s = 0
        }
        sums.iter_mut().for_each(|s| *s = 0.0);
        for j in 0..n {
            if j != i {
                sums[labels[j]] += sq_dist(&points[i], &points[j]).sqrt();
            }
        }
        let a = sums[own] / (counts[own] - 1) as f64;
        let b = (0..k)
            .filter(|&c| c != own && counts[c] > 0)
            .map(|c| sums[c] / counts[c] as f64)
            .fold(f64::INFINITY, f64::min);
        let m = a.max(b);
        if m > 0.0 {
            total += (b - a) / m;
        }
    }
    total / n as f64
}

/// The number of families: k in 2..=min(k_max, n − 1) with the largest mean [`silhouette`] of its
/// [`kmeans`] clustering (the smaller k on ties), unless that silhouette is at most
/// [`MIN_SILHOUETTE`] (0.25: no substantial cluster structure) — then k = 1. k = 1 too for fewer
/// than 3 points or `k_max < 2`. Returns k, its clustering and the silhouette of every k tried.
pub fn choose_k(points: &[[f64; 2]], k_max: usize, seed: u64) -> (usize, Clustering, Vec<(usize, f64)>) {
    let upper = k_max.min(points.len().saturating_sub(1));
    let mut tried = Vec::new();
    let mut best: Option<(usize, Clustering, f64)> = None;
    if points.len() >= 3 {
        for k in 2..=upper {
            let c = kmeans(points, k, seed);
            let s = silhouette(points, &c.labels);
            tried.push((k, s));
            if best.as_ref().is_none_or(|b| s > b.2) {
                best = Some((k, c, s));
            }
        }
    }
    match best {
        Some((k, c, s)) if s > MIN_SILHOUETTE => (k, c, tried),
        _ => (1, kmeans(points, 1, seed), tried),
    }
}

// ---------------------------------------------------------------------------------------------
// Families on the front

/// The order of a family's anchors along its front segment: lexicographic in the objectives — for
/// two objectives by increasing first objective, ties by the second, so consecutive anchors are
/// neighbours on a 2-D front; for three the same order gives the triangulation's vertex list.
/// Ties of whole vectors keep the input order.
pub fn front_order(objectives: &[Vec<f64>]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..objectives.len()).collect();
    order.sort_by(|&a, &b| {
        objectives[a].iter().zip(&objectives[b]).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or_else(
            || objectives[a].len().cmp(&objectives[b].len()), // same prefix: the shorter first
        )
    });
    order
}

/// Segments `[i, i + 1]` of consecutive anchors (those whose index fits a `u16`).
fn segments(n: usize) -> Vec<Vec<u16>> {
    (1..n).filter_map(|i| Some(vec![u16::try_from(i - 1).ok()?, u16::try_from(i).ok()?])).collect()
}

/// The simplices of one family, as family-local indices into `objectives` (its anchors, already in
/// [`front_order`]): the pieces the runtime interpolates policies on.
///
/// * Two objectives (and any count but three): segments `[i, i + 1]` of consecutive anchors.
/// * Three objectives: a Delaunay triangulation of the anchors projected onto the plane orthogonal
///   to (1, 1, 1) after dividing each objective by `scale` (the whole archive's range, so the
///   objectives weigh alike; a zero or non-finite scale counts as 1). Mutually non-dominated points
///   project to distinct points, since two points differing by t·(1, 1, 1) dominate one another.
///   Each triangle lists its vertices in increasing order, the list is sorted; triangles never
///   repeat a vertex and have positive area (exact predicates). Where the family's points are
///   collinear (no triangle) or fewer than three, segments of consecutive anchors instead. Anchors
///   projecting onto the same point as an earlier one (equal objectives) are left out of the
///   triangles.
///
/// One anchor (or none) has no simplex. Indices past `u16::MAX` (the family file's limit) are left
/// out.
pub fn simplices(objectives: &[Vec<f64>], scale: &[f64]) -> Vec<Vec<u16>> {
    let n = objectives.len();
    if n < 2 {
        return Vec::new();
    }
    if n >= 3
        && objectives.iter().all(|o| o.len() == 3)
        && let Some(triangles) = delaunay(objectives, scale)
    {
        return triangles;
    }
    segments(n)
}

/// The projected Delaunay triangulation of [`simplices`]; `None` where it has no triangle.
fn delaunay(objectives: &[Vec<f64>], scale: &[f64]) -> Option<Vec<Vec<u16>>> {
    use spade::{DelaunayTriangulation, Point2, Triangulation};
    let s = |k: usize| scale.get(k).copied().filter(|v| v.is_finite() && *v > 0.0).unwrap_or(1.0);
    let (r2, r6) = (std::f64::consts::SQRT_2, 6f64.sqrt());
    let mut t: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    let mut anchor_of: Vec<Option<usize>> = Vec::new();
    for (i, o) in objectives.iter().enumerate() {
        let (a, b, c) = (o[0] / s(0), o[1] / s(1), o[2] / s(2));
        // Coordinates in the plane ⟂ (1, 1, 1): bases (1, −1, 0)/√2 and (1, 1, −2)/√6.
        let p = Point2::new((a - b) / r2, (a + b - 2.0 * c) / r6);
        let handle = t.insert(p).ok()?; // non-finite or out of spade's range: no triangulation
        let h = handle.index();
        if anchor_of.len() <= h {
            anchor_of.resize(h + 1, None);
        }
        anchor_of[h].get_or_insert(i);
    }
    let mut triangles: Vec<Vec<u16>> = Vec::new();
    for face in t.inner_faces() {
        let mut tri = Vec::with_capacity(3);
        for v in face.vertices() {
            let i = anchor_of.get(v.fix().index()).copied().flatten()?;
            tri.push(u16::try_from(i).ok()?);
        }
        tri.sort_unstable();
        triangles.push(tri);
    }
    triangles.sort();
    (!triangles.is_empty()).then_some(triangles)
}

// ---------------------------------------------------------------------------------------------
// The whole stage and analysis.json

/// How [`analyse`] works: t-SNE's settings and the number of families.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalysisConfig {
    /// The embedding's settings.
    pub tsne: TsneConfig,
    /// The number of k-means clusters; `None`: chosen by the silhouette ([`choose_k`]).
    pub k: Option<usize>,
    /// The largest k [`choose_k`] tries.
    pub k_max: usize,
    /// How each cluster is split by ancestry ([`SplitBy`]).
    pub split: SplitBy,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self { tsne: TsneConfig::default(), k: None, k_max: 8, split: SplitBy::Lineage }
    }
}

/// Which policies a family may hold, by their ancestry ([`PolicyOrigin`]): every k-means cluster
/// is split into one family per lineage or per task. Policies whose origin was not recorded stay
/// together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SplitBy {
    /// Clusters are families as they are.
    None,
    /// One family per lineage (policies descending from one warm-up policy). Policies of different
    /// lineages started from independent random parameters, and a blend of their parameters is in
    /// general no policy between them (hidden units need not correspond).
    #[default]
    Lineage,
    /// One family per task (the checkpoints of one PPO run of one generation): its consecutive
    /// policies differ by one PPO iteration, where siblings trained under different weights may
    /// already have diverged.
    Task,
}

/// Where an archived policy comes from, as the run recorded it ([`crate::evolution::Member`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PolicyOrigin {
    /// The warm-up task it descends from.
    pub lineage: Option<usize>,
    /// (generation, task index) of the task that trained it.
    pub task: Option<(u64, usize)>,
}

/// `analysis.json`: the families of a run's archive (written by `pgmorl analyze`, read by
/// `pgmorl export`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    /// [`FORMAT`].
    pub format: String,
    /// The run's environment.
    pub env: String,
    /// The objectives' names, in the order of every objective vector here.
    pub objective_names: Vec<String>,
    /// Every archived policy, in `objectives.csv` order.
    pub policies: Vec<AnalysedPolicy>,
    /// How the embedding was made.
    pub tsne: TsneRecord,
    /// How the families were found.
    pub kmeans: KmeansRecord,
    /// The families, ordered along the front by their first anchor.
    pub families: Vec<Family>,
}

/// One archived policy in [`Analysis`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnalysedPolicy {
    /// Its id (directory `policies/ID/` of the run).
    pub policy: u64,
    /// F(π) as archived.
    pub objectives: Vec<f64>,
    /// Its t-SNE position.
    pub embedding: [f64; 2],
    /// Its index in [`Analysis::families`].
    pub family: usize,
    /// Its lineage (the warm-up task it descends from), where the run recorded it.
    #[serde(default)]
    pub lineage: Option<usize>,
    /// (generation, task index) of the task that trained it, where the run recorded it.
    #[serde(default)]
    pub task: Option<(u64, usize)>,
}

/// The t-SNE settings of an [`Analysis`] and its result's KL divergence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TsneRecord {
    /// The perplexity used (after clamping to (n − 1)/3).
    pub perplexity: f64,
    /// Gradient-descent iterations.
    pub iterations: usize,
    /// Step size.
    pub learning_rate: f64,
    /// Seed of the initial positions (and of k-means).
    pub seed: u64,
    /// KL(P‖Q) of the embedding (0 for three policies or fewer, laid out on a line).
    pub kl_divergence: f64,
}

/// How k was settled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChosenBy {
    /// By [`choose_k`].
    Silhouette,
    /// By the user (`--k`).
    Given,
}

/// The clustering of an [`Analysis`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KmeansRecord {
    /// The number of (non-empty) k-means clusters.
    pub k: usize,
    /// Whether k was chosen or given.
    pub chosen_by: ChosenBy,
    /// `[k, mean silhouette]` of every k tried (for a given k ≥ 2, just that one).
    pub silhouettes: Vec<(usize, f64)>,
    /// How clusters were split by ancestry.
    #[serde(default)]
    pub split_by: SplitBy,
    /// Families added by that split ([`analyse`]): the families number `k + split_families`.
    #[serde(default)]
    pub split_families: usize,
}

/// One policy family: a continuous piece of the front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Family {
    /// Its policies' ids, in [`front_order`].
    pub anchors: Vec<u64>,
    /// Its [`simplices`]: indices into `anchors`.
    pub simplices: Vec<Vec<u16>>,
}

impl Analysis {
    /// Checks what a reader relies on: the format tag, objective vectors as long as the names, a
    /// valid family index for every policy, families that partition the policies and list each
    /// policy under its own family, simplices of distinct in-range indices.
    pub fn check(&self) -> Result<(), TrainerError> {
        if self.format != FORMAT {
            return Err(analysis_error(format!("format {:?}, expected {FORMAT:?}", self.format)));
        }
        let m = self.objective_names.len();
        let mut family_of = std::collections::BTreeMap::new();
        for p in &self.policies {
            if p.objectives.len() != m {
                return Err(analysis_error(format!(
                    "policy {}: {} objectives, expected {m}",
                    p.policy,
                    p.objectives.len()
                )));
            }
            if p.family >= self.families.len() {
                return Err(analysis_error(format!("policy {}: no family {}", p.policy, p.family)));
            }
            if family_of.insert(p.policy, p.family).is_some() {
                return Err(analysis_error(format!("policy {} is listed twice", p.policy)));
            }
        }
        let mut seen = 0;
        for (f, family) in self.families.iter().enumerate() {
            if family.anchors.is_empty() {
                return Err(analysis_error(format!("family {f} has no anchor")));
            }
            for id in &family.anchors {
                if family_of.get(id) != Some(&f) {
                    return Err(analysis_error(format!("family {f}: anchor {id} is not a policy of family {f}")));
                }
            }
            seen += family.anchors.len();
            for s in &family.simplices {
                let distinct: std::collections::BTreeSet<_> = s.iter().collect();
                if s.len() < 2 || distinct.len() != s.len() || s.iter().any(|&i| usize::from(i) >= family.anchors.len())
                {
                    return Err(analysis_error(format!("family {f}: bad simplex {s:?}")));
                }
            }
        }
        if seen != self.policies.len() {
            return Err(analysis_error("the families do not partition the policies"));
        }
        Ok(())
    }
}

/// Checks the settings of [`analyse`] against an archive of `n` policies.
pub fn check_config(config: &AnalysisConfig, n: usize) -> Result<(), TrainerError> {
    config.tsne.validate()?;
    match config.k {
        Some(0) => Err(analysis_error("k must be at least 1")),
        Some(k) if k > n => Err(analysis_error(format!("k = {k} families, but the archive has {n} policies"))),
        _ if config.k_max == 0 => Err(analysis_error("k_max must be at least 1")),
        _ => Ok(()),
    }
}

/// The Pareto analysis of an archive: `members` are the archived policies' ids and objective vectors
/// (in `objectives.csv` order), `params` each one's actor parameter vector (the part of the record
/// a family file blends), `origins` each one's ancestry (an empty slice where the run did not
/// record it). Embeds the parameters with [`tsne`], clusters the embedding with [`kmeans`] (k from
/// `config`, or by [`choose_k`]; k-means uses the t-SNE seed), splits each cluster by ancestry
/// (`config.split`; policies of unknown origin stay together), orders each family with [`front_order`] and builds its [`simplices`]
/// with the archive's objective ranges as scales. Families are ordered along the front: by their
/// first anchor's objectives.
///
/// # Errors
/// [`TrainerError::Config`] or [`TrainerError::Analysis`] for invalid settings ([`check_config`]),
/// an empty archive, mismatched lengths, repeated ids, non-finite objectives, and whatever
/// [`tsne`] rejects.
pub fn analyse(
    env: &str,
    objective_names: &[String],
    members: &[(u64, Vec<f64>)],
    params: &[Vec<f64>],
    origins: &[PolicyOrigin],
    config: &AnalysisConfig,
) -> Result<Analysis, TrainerError> {
    let n = members.len();
    if n == 0 {
        return Err(analysis_error("the archive is empty"));
    }
    check_config(config, n)?;
    if params.len() != n {
        return Err(analysis_error(format!("{n} policies but {} parameter vectors", params.len())));
    }
    if !origins.is_empty() && origins.len() != n {
        return Err(analysis_error(format!("{n} policies but {} origins", origins.len())));
    }
    let origin = |i: usize| origins.get(i).copied().unwrap_or_default();
    // The key a family shares: policies with different keys never share one.
    let key = |i: usize| {
        let o = origin(i);
        match config.split {
            SplitBy::None => (None, None),
            SplitBy::Lineage => (o.lineage, None),
            SplitBy::Task => (o.lineage, o.task),
        }
    };
    let m = objective_names.len();
    let mut ids = std::collections::BTreeSet::new();
    for (id, o) in members {
        if o.len() != m || o.iter().any(|v| !v.is_finite()) {
            return Err(analysis_error(format!("policy {id}: objectives {o:?} are not {m} finite numbers")));
        }
        if !ids.insert(*id) {
            return Err(analysis_error(format!("policy {id} is listed twice")));
        }
    }
    let embedding = tsne(params, &config.tsne)?;
    let seed = config.tsne.seed;
    let (clustering, silhouettes, chosen_by) = match config.k {
        Some(k) => {
            let c = kmeans(&embedding.points, k, seed);
            let s = if k >= 2 { vec![(k, silhouette(&embedding.points, &c.labels))] } else { Vec::new() };
            (c, s, ChosenBy::Given)
        }
        None => {
            let (_, c, s) = choose_k(&embedding.points, config.k_max, seed);
            (c, s, ChosenBy::Silhouette)
        }
    };
    let scale: Vec<f64> = (0..m)
        .map(|j| {
            let (lo, hi) = members
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, o)| (lo.min(o[j]), hi.max(o[j])));
            hi - lo
        })
        .collect();
    // Members of each cluster, in front order.
    let mut clusters: Vec<Vec<usize>> = vec![Vec::new(); clustering.centroids.len()];
    for (i, &l) in clustering.labels.iter().enumerate() {
        clusters[l].push(i);
    }
    clusters.retain(|c| !c.is_empty());
    let k = clusters.len();
    // One family per (cluster, key), in order of first appearance: deterministic.
    clusters = clusters
        .into_iter()
        .flat_map(|c| {
            let mut parts: Vec<(_, Vec<usize>)> = Vec::new();
            for i in c {
                let key_i = key(i);
                match parts.iter_mut().find(|(k, _)| *k == key_i) {
                    Some((_, part)) => part.push(i),
                    None => parts.push((key_i, vec![i])),
                }
            }
            parts.into_iter().map(|(_, part)| part)
        })
        .collect();
    let split_families = clusters.len() - k;
    for c in &mut clusters {
        let objs: Vec<Vec<f64>> = c.iter().map(|&i| members[i].1.clone()).collect();
        *c = front_order(&objs).into_iter().map(|j| c[j]).collect();
    }
    let firsts: Vec<Vec<f64>> = clusters.iter().map(|c| members[c[0]].1.clone()).collect();
    let clusters: Vec<Vec<usize>> = front_order(&firsts).into_iter().map(|f| clusters[f].clone()).collect();
    let mut family_of = vec![0; n];
    let families: Vec<Family> = clusters
        .iter()
        .enumerate()
        .map(|(f, c)| {
            c.iter().for_each(|&i| family_of[i] = f);
            let objs: Vec<Vec<f64>> = c.iter().map(|&i| members[i].1.clone()).collect();
            Family { anchors: c.iter().map(|&i| members[i].0).collect(), simplices: simplices(&objs, &scale) }
        })
        .collect();
    let policies = members
        .iter()
        .zip(&embedding.points)
        .zip(&family_of)
        .enumerate()
        .map(|(i, (((id, o), e), &family))| AnalysedPolicy {
            policy: *id,
            objectives: o.clone(),
            embedding: *e,
            family,
            lineage: origin(i).lineage,
            task: origin(i).task,
        })
        .collect();
    Ok(Analysis {
        format: FORMAT.into(),
        env: env.into(),
        objective_names: objective_names.to_vec(),
        policies,
        tsne: TsneRecord {
            perplexity: embedding.perplexity,
            iterations: config.tsne.iterations,
            learning_rate: config.tsne.learning_rate,
            seed,
            kl_divergence: embedding.kl_divergence,
        },
        kmeans: KmeansRecord { k, chosen_by, silhouettes, split_by: config.split, split_families },
        families,
    })
}
