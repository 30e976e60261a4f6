//! Prediction-guided task selection (paper §3.4, Algorithm 3): greedily pick the (policy, weight)
//! tasks whose predicted offspring most improve `H(EP*) + α·S(EP*)` of the virtual archive EP*
//! (α < 0 here means sparsity is penalised: we maximise `HV − sparsity_weight · S`, as the reference
//! code does with `--sparsity`).

use crate::metrics::{
    self, GapSum, MetricsError, Staircase, check_point, check_reference, contribution3, hypervolume_unchecked,
    nondominated, sparsity_unchecked,
};
use crate::population::simplex_grid;

/// How Algorithm 3 chooses among candidates of exactly equal quality. Ties arise when no
/// prediction changes the virtual archive (every predicted point is dominated by it): all
/// candidates then leave `HV − α·S` as it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TieBreak {
    /// The earliest candidate (population order, then weight order), as the reference code's
    /// `argmax`/strict `>` does. The `Default` (what a run checkpointed before the field existed
    /// used); `TrainConfig::for_env` chooses `Nearest`.
    #[default]
    First,
    /// The candidate whose prediction falls least short of the virtual archive's front: the
    /// smallest amount ε (per objective, scaled by the front's extent above the reference point)
    /// that would have to be added to every objective of the prediction so that no point of the
    /// front dominates it; the earliest on equal ε. A departure from the reference code
    /// (EXPERIMENTS.md): when a dominant policy's own predictions fall just short of it, it is
    /// continued instead of the first, far-behind member.
    Nearest,
}

/// A candidate task: a population member, a weight, and the objectives predicted after MOPG.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Index of the policy in the population.
    pub policy: usize,
    /// The optimisation weight (sum-normalised).
    pub weight: Vec<f64>,
    /// Predicted F(π′) (from [`crate::predict::Predictor::predict`]).
    pub predicted: Vec<f64>,
}

/// The K candidate weights of a population member (reference: K = 7), from the weight `last` that
/// produced it, leaving out weights its children were already trained with (`used`).
///
/// * m = 2: K angles evenly over ±45° around `last`'s direction, first quadrant only.
/// * m ≥ 3: `last` itself, then simplex-grid weights of step `grid_step` within 45° of it, in an order
///   shuffled by `seed`, until K are collected.
///
/// Every returned weight is sum-normalised.
pub fn candidate_weights(last: &[f64], used: &[Vec<f64>], k: usize, grid_step: f64, seed: u64) -> Vec<Vec<f64>> {
    let norm = |w: &[f64]| w.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sum_normalised = |w: Vec<f64>| {
        let s: f64 = w.iter().sum();
        w.into_iter().map(|v| v / s).collect::<Vec<f64>>()
    };
    let is_used = |w: &[f64], tol: f64| {
        used.iter().any(|u| {
            let u = sum_normalised(u.clone());
            u.iter().zip(w).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt() < tol
        })
    };
    let mut out = Vec::new();
    if last.len() == 2 {
        let centre = last[1].atan2(last[0]);
        for i in 0..k {
            let t = if k == 1 { 0.0 } else { i as f64 / (k - 1) as f64 };
            let angle = centre - std::f64::consts::FRAC_PI_4 + t * std::f64::consts::FRAC_PI_2;
            let w = [angle.cos(), angle.sin()];
            if w.iter().all(|&v| v >= -1e-7) {
                let w = sum_normalised(w.iter().map(|v| v.max(0.0)).collect());
                if !is_used(&w, 1e-3) {
                    out.push(w);
                }
            }
        }
        return out;
    }
    let centre = sum_normalised(last.to_vec());
    if !is_used(&centre, 1e-5) {
        out.push(centre.clone());
    }
    let steps = (1.0 / grid_step).round().max(1.0) as usize;
    let mut grid = simplex_grid(last.len(), steps);
    // Fisher–Yates with SplitMix64, so the same seed gives the same candidates.
    let mut state = seed;
    for i in (1..grid.len()).rev() {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        grid.swap(i, ((z ^ (z >> 31)) % (i as u64 + 1)) as usize);
    }
    for w in grid {
        if out.len() >= k {
            break;
        }
        let cos = w.iter().zip(&centre).map(|(a, b)| a * b).sum::<f64>() / (norm(&w) * norm(&centre));
        let close = cos.clamp(-1.0, 1.0).acos() < std::f64::consts::FRAC_PI_4;
        if close && !is_used(&w, 1e-5) && !out.iter().any(|o: &Vec<f64>| o == &w) {
            out.push(w);
        }
    }
    out
}

/// Whether every objective of `p` is at least the reference's: the points the selection counts.
fn admissible(p: &[f64], reference: &[f64]) -> bool {
    p.iter().zip(reference).all(|(x, r)| x >= r)
}

/// The selection objective of a virtual archive: `HV(ND⁺) − sparsity_weight · S(ND⁺)` with ND⁺ the
/// non-dominated points whose objectives are all ≥ the reference point (exact duplicates kept).
///
/// # Errors
/// As [`hypervolume`](crate::metrics::hypervolume): an unusable reference point, a point of another
/// length, a point with a non-finite objective.
///
/// ```
/// use pgmorl_trainer::select::quality;
/// let archive = [vec![2.0, 1.0], vec![1.0, 2.0], vec![0.5, 0.5]];
/// // Hypervolume 3, sparsity (1 + 1) / 1 of the two non-dominated points.
/// assert_eq!(quality(&archive, &[0.0, 0.0], 0.5)?, 3.0 - 0.5 * 2.0);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn quality<P: AsRef<[f64]>>(points: &[P], reference: &[f64], sparsity_weight: f64) -> Result<f64, MetricsError> {
    check_reference(reference)?;
    for (i, p) in points.iter().enumerate() {
        check_point(i, p.as_ref(), reference.len())?;
    }
    let admitted: Vec<&[f64]> = points.iter().map(AsRef::as_ref).filter(|p| admissible(p, reference)).collect();
    let front: Vec<&[f64]> = nondominated(&admitted).into_iter().map(|i| admitted[i]).collect();
    Ok(front_quality(front.iter().copied(), reference, sparsity_weight).1)
}

/// `(HV, HV − sparsity_weight · S)` of a checked ND⁺ set.
fn front_quality<'a>(
    front: impl Iterator<Item = &'a [f64]> + Clone,
    reference: &[f64],
    sparsity_weight: f64,
) -> (f64, f64) {
    let hv = hypervolume_unchecked(front.clone(), reference, true);
    (hv, hv - sparsity_weight * sparsity_unchecked(front, reference.len()))
}

/// Algorithm 3: picks up to `n` candidates greedily, each maximising the [`quality`] of the virtual
/// archive (initially `archive`) after its predicted offspring is added; the pick's prediction then
/// joins the virtual archive, which keeps its non-dominated points. Returns indices into
/// `candidates`, in pick order; fewer than `n` when candidates run out. Ties keep the earlier
/// candidate; candidates with a non-finite prediction are never picked.
///
/// For 2 and 3 objectives each candidate costs one O(n log n) sweep (its exclusive hypervolume) and
/// an O(m n) pass (dominance and sparsity) over the virtual archive's n points. The picks are those of
/// re-evaluating [`quality`] of the archive plus each candidate (tested); the values can differ from
/// it in the last bits only, as `HV(S) + contribution` instead of `HV(S ∪ {p})`.
///
/// # Errors
/// An unusable reference point; [`MetricsError::Ragged`] for an archive point or prediction of
/// another length, [`MetricsError::NonFinite`] for an archive point with a non-finite objective.
/// Indices count the archive first, then the candidates: candidate `i` is point `archive.len() + i`.
///
/// ```
/// use pgmorl_trainer::select::{greedy, Candidate};
/// let archive = vec![vec![10.0, 1.0], vec![1.0, 10.0]];
/// let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
/// let candidates = [c(10.5, 1.0), c(7.0, 7.0), c(f64::NAN, 9.0)];
/// assert_eq!(greedy(3, &candidates, &archive, &[0.0, 0.0], 0.0)?, vec![1, 0]);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn greedy(
    n: usize,
    candidates: &[Candidate],
    archive: &[Vec<f64>],
    reference: &[f64],
    sparsity_weight: f64,
) -> Result<Vec<usize>, MetricsError> {
    greedy_with(n, candidates, archive, reference, sparsity_weight, TieBreak::First)
}

/// How far `p` falls short of `front` (flat, `m` per point): the largest, over front points q, of
/// `min_j (q_j − p_j) / scale_j`; ≥ 0 exactly when some q weakly dominates `p`.
fn shortfall(p: &[f64], front: &[f64], scale: &[f64]) -> f64 {
    front
        .chunks_exact(p.len())
        .map(|q| q.iter().zip(p).zip(scale).map(|((q, p), s)| (q - p) / s).fold(f64::INFINITY, f64::min))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// [`greedy`] with the rule `tie_break` for candidates of exactly equal quality (the picks differ
/// from [`greedy`]'s only at steps where several open candidates tie for the best).
///
/// ```
/// use pgmorl_trainer::select::{greedy_with, Candidate, TieBreak};
/// // One dominant policy; no prediction reaches beyond it, so every candidate ties.
/// let archive = vec![vec![10.0, 10.0]];
/// let c = |policy, p: f64| Candidate { policy, weight: vec![0.5, 0.5], predicted: vec![p, p] };
/// let candidates = [c(1, 4.0), c(0, 9.8)];
/// let (reference, n) = ([0.0, 0.0], 1);
/// assert_eq!(greedy_with(n, &candidates, &archive, &reference, 0.0, TieBreak::First)?, vec![0]);
/// assert_eq!(greedy_with(n, &candidates, &archive, &reference, 0.0, TieBreak::Nearest)?, vec![1]);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn greedy_with(
    n: usize,
    candidates: &[Candidate],
    archive: &[Vec<f64>],
    reference: &[f64],
    sparsity_weight: f64,
    tie_break: TieBreak,
) -> Result<Vec<usize>, MetricsError> {
    Ok(greedy_gains(n, candidates, archive, reference, sparsity_weight, tie_break)?.into_iter().map(|p| p.0).collect())
}

/// [`greedy_with`] with what each pick was worth when it was made: the increase of `HV − α·S` of
/// the virtual archive (0 for a pick that only broke a tie among candidates that change nothing).
///
/// ```
/// use pgmorl_trainer::select::{greedy_gains, Candidate, TieBreak};
/// let archive = vec![vec![10.0, 1.0]];
/// let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
/// // The second prediction adds a 1 × 9 box; after it, the first (dominated) adds nothing.
/// let picks = greedy_gains(2, &[c(5.0, 1.0), c(1.0, 10.0)], &archive, &[0.0, 0.0], 0.0, TieBreak::First)?;
/// assert_eq!(picks, vec![(1, 9.0), (0, 0.0)]);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn greedy_gains(
    n: usize,
    candidates: &[Candidate],
    archive: &[Vec<f64>],
    reference: &[f64],
    sparsity_weight: f64,
    tie_break: TieBreak,
) -> Result<Vec<(usize, f64)>, MetricsError> {
    check_reference(reference)?;
    let m = reference.len();
    for (i, p) in archive.iter().enumerate() {
        check_point(i, p, m)?;
    }
    for (i, c) in candidates.iter().enumerate() {
        if c.predicted.len() != m {
            return Err(MetricsError::Ragged { index: archive.len() + i, len: c.predicted.len(), expected: m });
        }
    }
    let mut open: Vec<bool> = candidates.iter().map(|c| c.predicted.iter().all(|v| v.is_finite())).collect();
    // Only ND⁺ of the virtual archive matters, in the order the virtual archive has it.
    let admitted: Vec<&[f64]> = archive.iter().map(Vec::as_slice).filter(|p| admissible(p, reference)).collect();
    let mut front: Vec<f64> = nondominated(&admitted).into_iter().flat_map(|i| admitted[i].iter().copied()).collect();
    let mut picks = Vec::new();
    let mut qualities = vec![f64::NAN; candidates.len()];
    for _ in 0..n {
        let base = Front::new(&front, reference, sparsity_weight);
        evaluate(&base, candidates, &open, &mut qualities);
        let mut best: Option<(usize, f64)> = None;
        for (i, &q) in qualities.iter().enumerate() {
            if open[i] && best.is_none_or(|(_, b)| q > b) {
                best = Some((i, q));
            }
        }
        let Some((mut i, best_q)) = best else { break };
        if tie_break == TieBreak::Nearest {
            let scale: Vec<f64> = (0..m)
                .map(|j| {
                    let top = front.chunks_exact(m).map(|q| q[j] - reference[j]).fold(0.0, f64::max);
                    if top > 0.0 { top } else { 1.0 }
                })
                .collect();
            let mut nearest = f64::INFINITY;
            for (k, &q) in qualities.iter().enumerate() {
                if open[k] && q == best_q {
                    let e = shortfall(&candidates[k].predicted, &front, &scale);
                    if e < nearest {
                        (i, nearest) = (k, e);
                    }
                }
            }
        }
        open[i] = false;
        picks.push((i, best_q - base.quality));
        let p = &candidates[i].predicted;
        if admissible(p, reference) && !front.chunks_exact(m).any(|q| metrics::dominates(q, p)) {
            front = front.chunks_exact(m).filter(|q| !metrics::dominates(p, q)).flatten().copied().collect();
            front.extend_from_slice(p);
        }
    }
    Ok(picks)
}

/// The qualities of the open candidates, on up to two threads (each candidate's value is a pure
/// function of the front, so the result does not depend on how they are shared out).
fn evaluate(front: &Front<'_>, candidates: &[Candidate], open: &[bool], qualities: &mut [f64]) {
    let run = |range: std::ops::Range<usize>, out: &mut [f64]| {
        let mut scratch = Scratch::default();
        for (i, q) in range.zip(out) {
            if open[i] {
                *q = front.quality(&candidates[i].predicted, &mut scratch);
            }
        }
    };
    let threads = if candidates.len() >= 256 { 2 } else { 1 };
    if threads == 1 {
        run(0..candidates.len(), qualities);
        return;
    }
    let half = candidates.len().div_ceil(2);
    let (first, second) = qualities.split_at_mut(half);
    std::thread::scope(|s| {
        s.spawn(|| run(half..candidates.len(), second));
        run(0..half, first);
    });
}

/// A virtual archive's ND⁺ set with what every candidate's quality needs precomputed.
struct Front<'a> {
    /// The points, flat, `m` per point.
    points: &'a [f64],
    reference: &'a [f64],
    sparsity_weight: f64,
    hv: f64,
    /// The quality of the set itself.
    quality: f64,
    /// Per objective, the values with their point's index, sorted.
    columns: Vec<Vec<(f64, usize)>>,
    /// m = 2: the staircase of the points, relative to the reference.
    stair: Staircase,
    /// m = 3: the points relative to the reference, sorted by the third objective descending.
    sorted: Vec<[f64; 3]>,
}

/// Per-thread scratch space of [`Front::quality`].
#[derive(Default)]
struct Scratch {
    /// Indices of the points the candidate dominates, and the same as a mask.
    dominated: Vec<usize>,
    mask: Vec<bool>,
    stair: Staircase,
}

impl<'a> Front<'a> {
    fn new(points: &'a [f64], reference: &'a [f64], sparsity_weight: f64) -> Self {
        let m = reference.len();
        let (hv, quality) = front_quality(points.chunks_exact(m), reference, sparsity_weight);
        let mut front = Front {
            points,
            reference,
            sparsity_weight,
            hv,
            quality,
            columns: Vec::new(),
            stair: Staircase::default(),
            sorted: Vec::new(),
        };
        if m == 2 || m == 3 {
            front.columns = (0..m)
                .map(|j| {
                    let mut c: Vec<(f64, usize)> = points.chunks_exact(m).enumerate().map(|(k, q)| (q[j], k)).collect();
                    c.sort_by(|a, b| a.0.total_cmp(&b.0));
                    c
                })
                .collect();
            let r = reference;
            let above = points.chunks_exact(m).filter(|q| q.iter().zip(r).all(|(x, r)| x > r));
            if m == 2 {
                for q in above {
                    front.stair.insert(q[0] - r[0], q[1] - r[1]);
                }
            } else {
                front.sorted = above.map(|q| [q[0] - r[0], q[1] - r[1], q[2] - r[2]]).collect();
                front.sorted.sort_unstable_by(|a, b| b[2].total_cmp(&a[2]));
            }
        }
        front
    }

    /// The quality of the set plus `p` (finite, `m` objectives).
    fn quality(&self, p: &[f64], scratch: &mut Scratch) -> f64 {
        let (m, r) = (self.reference.len(), self.reference);
        if !admissible(p, r) {
            return self.quality;
        }
        let mut duplicate = false;
        scratch.dominated.clear();
        for (k, q) in self.points.chunks_exact(m).enumerate() {
            let (ge, le) = q.iter().zip(p).fold((true, true), |(ge, le), (a, b)| (ge && a >= b, le && a <= b));
            match (ge, le) {
                (true, true) => duplicate = true,
                (true, false) => return self.quality,
                (false, true) => scratch.dominated.push(k),
                (false, false) => {}
            }
        }
        if m != 2 && m != 3 {
            // The general method, on the same set in the same order as the straightforward way.
            let dominated = &scratch.dominated;
            let mut d = dominated.iter().peekable();
            let kept = self.points.chunks_exact(m).enumerate().filter(|(k, _)| {
                let drop = d.peek() == Some(&k);
                if drop {
                    d.next();
                }
                !drop
            });
            let front: Vec<&[f64]> = kept.map(|(_, q)| q).chain([p]).collect();
            return front_quality(front.iter().copied(), r, self.sparsity_weight).1;
        }
        // What p adds to the hypervolume: nothing when it is weakly dominated or on the reference.
        let added = if duplicate || p.iter().zip(r).any(|(x, r)| x <= r) {
            0.0
        } else if m == 2 {
            self.stair.gain(p[0] - r[0], p[1] - r[1])
        } else {
            contribution3(&self.sorted, [p[0] - r[0], p[1] - r[1], p[2] - r[2]], &mut scratch.stair)
        };
        let n = self.points.len() / m - scratch.dominated.len() + 1;
        let sparsity = if n < 2 {
            0.0
        } else {
            // The columns of the new set, walked in order and summed as `sparsity` does.
            scratch.mask.clear();
            scratch.mask.resize(self.points.len() / m, false);
            for &k in &scratch.dominated {
                scratch.mask[k] = true;
            }
            let mut total = 0.0;
            for (column, &v) in self.columns.iter().zip(p) {
                let mut gaps = GapSum::default();
                let mut placed = false;
                for &(u, k) in column {
                    if scratch.mask[k] {
                        continue;
                    }
                    if !placed && u >= v {
                        gaps.push(v);
                        placed = true;
                    }
                    gaps.push(u);
                }
                if !placed {
                    gaps.push(v);
                }
                total += gaps.sum;
            }
            total / (n - 1) as f64
        };
        (self.hv + added) - self.sparsity_weight * sparsity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::tests::Stream;

    #[test]
    fn two_objective_candidates_fan_around_the_last_weight() {
        let w = candidate_weights(&[0.5, 0.5], &[], 7, 0.0, 0);
        assert_eq!(w.len(), 7);
        assert!(w.iter().all(|v| (v.iter().sum::<f64>() - 1.0).abs() < 1e-12 && v.iter().all(|&x| x >= 0.0)));
        assert!((w[3][0] - 0.5).abs() < 1e-12, "the middle one is the last weight itself");
        // At the edge of the quadrant half the fan falls outside; used weights are left out.
        let edge = candidate_weights(&[1.0, 0.0], &[vec![1.0, 0.0]], 7, 0.0, 0);
        assert_eq!(edge.len(), 3);
    }

    #[test]
    fn three_objective_candidates_are_near_and_reproducible() {
        let a = candidate_weights(&[0.2, 0.3, 0.5], &[], 7, 0.125, 42);
        let b = candidate_weights(&[0.2, 0.3, 0.5], &[], 7, 0.125, 42);
        assert_eq!(a, b);
        assert_eq!(a.len(), 7);
        assert_eq!(a[0], vec![0.2, 0.3, 0.5]);
    }

    #[test]
    fn greedy_fills_the_gap_of_the_front_first() -> Result<(), MetricsError> {
        // The archive has the two ends of a front; a candidate predicted in the middle adds most.
        let archive = vec![vec![10.0, 1.0], vec![1.0, 10.0]];
        let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
        let candidates = vec![c(10.5, 1.0), c(7.0, 7.0), c(1.0, 10.2), c(6.9, 6.9)];
        let picks = greedy(2, &candidates, &archive, &[0.0, 0.0], 0.0)?;
        assert_eq!(picks[0], 1);
        assert_eq!(picks.len(), 2);
        assert!(!picks.contains(&3) || picks[1] == 3);
        // With nothing left to pick the selection stops early.
        assert_eq!(greedy(9, &candidates, &archive, &[0.0, 0.0], 0.0)?.len(), 4);
        Ok(())
    }

    #[test]
    fn the_sparsity_term_prefers_even_spacing() -> Result<(), MetricsError> {
        let archive = vec![vec![10.0, 0.0], vec![0.0, 10.0]];
        let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
        // Equal hypervolume gains, different spacing: with α > 0 the evenly spaced one wins.
        let candidates = vec![c(9.0, 10.0 / 9.0 * 1.0), c(5.0, 2.0)];
        let hv = |p: &Vec<f64>| quality(&[archive[0].clone(), archive[1].clone(), p.clone()], &[0.0, 0.0], 0.0);
        assert!((hv(&candidates[0].predicted)? - hv(&candidates[1].predicted)?).abs() < 1e-9);
        assert_eq!(greedy(1, &candidates, &archive, &[0.0, 0.0], 1.0)?, vec![1]);
        Ok(())
    }

    /// Algorithm 3 the straightforward way: the full quality of the virtual archive plus each candidate.
    fn greedy_reference(
        n: usize,
        candidates: &[Candidate],
        archive: &[Vec<f64>],
        reference: &[f64],
        sparsity_weight: f64,
    ) -> Result<Vec<(usize, f64)>, MetricsError> {
        let mut virtual_archive: Vec<Vec<f64>> = archive.to_vec();
        let mut taken = vec![false; candidates.len()];
        let mut picks = Vec::new();
        for _ in 0..n {
            let before = quality(&virtual_archive, reference, sparsity_weight)?;
            let mut best: Option<(usize, f64)> = None;
            for (i, c) in candidates.iter().enumerate() {
                if taken[i] || !c.predicted.iter().all(|v| v.is_finite()) {
                    continue;
                }
                virtual_archive.push(c.predicted.clone());
                let q = quality(&virtual_archive, reference, sparsity_weight)?;
                virtual_archive.pop();
                if best.is_none_or(|(_, b)| q > b) {
                    best = Some((i, q));
                }
            }
            let Some((i, q)) = best else { break };
            taken[i] = true;
            picks.push((i, q - before));
            virtual_archive.push(candidates[i].predicted.clone());
            let keep = nondominated(&virtual_archive);
            virtual_archive = keep.into_iter().map(|k| virtual_archive[k].clone()).collect();
        }
        Ok(picks)
    }

    #[test]
    fn nearest_departs_from_first_only_among_ties_and_towards_the_front() -> Result<(), MetricsError> {
        // Random fronts with dominated predictions (ties) mixed in: the two rules pick the same
        // until a step where several candidates tie; there Nearest's pick has First's quality and
        // falls no further short of the front.
        let mut s = Stream(11);
        let mut departures = 0;
        for case in 0..600 {
            let m = [2, 3][case % 2];
            let reference = vec![0.0; m];
            let size = 1 + s.below(30);
            let archive = s.awkward_set(m, size, &reference);
            let size = 2 + s.below(20);
            let mut predicted = s.awkward_set(m, size, &reference);
            for p in predicted.iter_mut() {
                if s.next() < 0.6 {
                    // Dominated by an archive point (a prediction that falls short).
                    let q = &archive[s.below(archive.len())];
                    *p = q.iter().map(|v| v - s.next() * v.abs().max(1.0)).collect();
                }
            }
            let candidates: Vec<Candidate> = predicted
                .into_iter()
                .map(|p| Candidate { policy: 0, weight: vec![1.0 / m as f64; m], predicted: p })
                .collect();
            let weight = [0.0, 1.0][s.below(2)];
            let n = 1 + s.below(candidates.len());
            let first = greedy_with(n, &candidates, &archive, &reference, weight, TieBreak::First)?;
            let nearest = greedy_with(n, &candidates, &archive, &reference, weight, TieBreak::Nearest)?;
            assert_eq!(first.len(), nearest.len());
            let Some(k) = (0..first.len()).find(|&k| first[k] != nearest[k]) else { continue };
            departures += 1;
            // The virtual archive's front before step k, as Algorithm 3 keeps it.
            let admitted: Vec<Vec<f64>> = archive.iter().filter(|p| admissible(p, &reference)).cloned().collect();
            let mut virtual_archive: Vec<Vec<f64>> =
                nondominated(&admitted).into_iter().map(|j| admitted[j].clone()).collect();
            for &i in &first[..k] {
                let p = &candidates[i].predicted;
                if admissible(p, &reference) && !virtual_archive.iter().any(|q| metrics::dominates(q, p)) {
                    virtual_archive.retain(|q| !metrics::dominates(p, q));
                    virtual_archive.push(p.clone());
                }
            }
            let with = |i: usize| {
                let mut v = virtual_archive.clone();
                v.push(candidates[i].predicted.clone());
                quality(&v, &reference, weight)
            };
            let (qf, qn) = (with(first[k])?, with(nearest[k])?);
            assert!((qf - qn).abs() <= 1e-9 * qf.abs().max(1.0), "case {case}: step {k} is no tie: {qf} vs {qn}");
            let front: Vec<f64> = virtual_archive.iter().flatten().copied().collect();
            let scale: Vec<f64> = (0..m)
                .map(|j| {
                    let top = virtual_archive.iter().map(|q| q[j]).fold(0.0, f64::max);
                    if top > 0.0 { top } else { 1.0 }
                })
                .collect();
            let (ef, en) = (
                shortfall(&candidates[first[k]].predicted, &front, &scale),
                shortfall(&candidates[nearest[k]].predicted, &front, &scale),
            );
            assert!(en <= ef, "case {case}: Nearest picked a prediction further short: {en} > {ef}");
        }
        assert!(departures > 50, "the cases exercise ties: {departures}");
        Ok(())
    }

    #[test]
    fn fast_greedy_picks_what_the_straightforward_one_picks() -> Result<(), MetricsError> {
        let mut s = Stream(3);
        for case in 0..1200 {
            let m = [2, 3, 2, 3, 1, 4][case % 6];
            let reference: Vec<f64> =
                (0..m).map(|_| if s.next() < 0.5 { 0.0 } else { (4.0 * s.next() - 2.0).round() }).collect();
            let size = s.below(if m == 4 { 12 } else { 40 });
            let archive = s.awkward_set(m, size, &reference);
            let size = 1 + s.below(30);
            let mut predicted = s.awkward_set(m, size, &reference);
            for p in predicted.iter_mut() {
                match s.below(6) {
                    // A copy of an archive point, or one that dominates it.
                    0 if !archive.is_empty() => *p = archive[s.below(archive.len())].clone(),
                    1 if !archive.is_empty() => {
                        let q = &archive[s.below(archive.len())];
                        let grid = q.iter().all(|v| v.fract() == 0.0);
                        *p = q
                            .iter()
                            .map(|v| if s.next() < 0.5 { *v } else { v + if grid { 1.0 } else { s.next() } })
                            .collect();
                    }
                    _ => {}
                }
            }
            if s.next() < 0.2 {
                predicted[0][m - 1] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][s.below(3)];
            }
            let candidates: Vec<Candidate> = predicted
                .into_iter()
                .map(|p| Candidate { policy: 0, weight: vec![1.0 / m as f64; m], predicted: p })
                .collect();
            let weight = [0.0, 1.0, 1e6][s.below(3)];
            let picks = 1 + s.below(candidates.len() + 1);
            let fast = greedy(picks, &candidates, &archive, &reference, weight)?;
            let slow = greedy_reference(picks, &candidates, &archive, &reference, weight)?;
            assert_eq!(fast, slow.iter().map(|p| p.0).collect::<Vec<_>>(), "case {case}: m {m}, α {weight}");
            // Each pick's gain is what it added to the quality of the virtual archive.
            let gains = greedy_gains(picks, &candidates, &archive, &reference, weight, TieBreak::First)?;
            for ((i, g), (j, h)) in gains.iter().zip(&slow) {
                let scale = archive.iter().chain(candidates.iter().map(|c| &c.predicted)).flatten();
                let scale = scale.filter(|v| v.is_finite()).fold(1.0f64, |a, v| a.max(v.abs()));
                let tolerance = 1e-9 * scale.powi(m as i32) * weight.max(1.0);
                assert!(i == j && (g - h).abs() <= tolerance, "case {case}: gain {g} against {h}");
            }
        }
        Ok(())
    }

    #[test]
    fn greedy_on_a_larger_three_objective_front() -> Result<(), MetricsError> {
        // Continuous values near one front, as in training: the picks agree over many rounds.
        let mut s = Stream(5);
        let archive = s.awkward_set(3, 150, &[0.0; 3]);
        let candidates: Vec<Candidate> = (0..300)
            .map(|_| {
                let q = &archive[s.below(archive.len())];
                let predicted = q.iter().map(|v| v + 0.6 * s.next() - 0.2).collect();
                Candidate { policy: 0, weight: vec![1.0 / 3.0; 3], predicted }
            })
            .collect();
        for weight in [0.0, 1.0, 1e6] {
            let fast = greedy(15, &candidates, &archive, &[0.0; 3], weight)?;
            assert_eq!(
                fast,
                greedy_reference(15, &candidates, &archive, &[0.0; 3], weight)?
                    .into_iter()
                    .map(|p| p.0)
                    .collect::<Vec<_>>(),
                "α {weight}"
            );
        }
        Ok(())
    }

    #[test]
    fn selection_rejects_bad_input() {
        let c = |p: Vec<f64>| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: p };
        let archive = vec![vec![1.0, 2.0], vec![2.0, 1.0]];
        let good = [c(vec![1.5, 1.5])];
        assert_eq!(greedy(1, &good, &archive, &[], 0.0), Err(MetricsError::NoObjectives));
        assert_eq!(greedy(1, &good, &archive, &[0.0, f64::NAN], 0.0), Err(MetricsError::NonFiniteReference));
        let ragged = [vec![1.0, 2.0], vec![2.0]];
        assert_eq!(
            greedy(1, &good, &ragged, &[0.0, 0.0], 0.0),
            Err(MetricsError::Ragged { index: 1, len: 1, expected: 2 })
        );
        let bad = [c(vec![1.0, 1.0]), c(vec![1.0, 1.0, 1.0])];
        assert_eq!(
            greedy(1, &bad, &archive, &[0.0, 0.0], 0.0),
            Err(MetricsError::Ragged { index: 3, len: 3, expected: 2 })
        );
        let infinite = [vec![1.0, 2.0], vec![f64::INFINITY, 1.0]];
        assert_eq!(greedy(1, &good, &infinite, &[0.0, 0.0], 0.0), Err(MetricsError::NonFinite { index: 1 }));
        // A non-finite prediction is skipped, not an error, even when it would be the only pick.
        let nan = [c(vec![f64::NAN, 5.0]), c(vec![0.5, 0.5])];
        assert_eq!(greedy(2, &nan, &archive, &[0.0, 0.0], 0.0), Ok(vec![1]));
        assert_eq!(greedy(2, &nan[..1], &archive, &[0.0, 0.0], 0.0), Ok(vec![]));
        assert_eq!(quality(&[vec![1.0, 2.0]], &[], 0.0), Err(MetricsError::NoObjectives));
        assert_eq!(quality(&[vec![1.0, 2.0]], &[f64::INFINITY, 0.0], 0.0), Err(MetricsError::NonFiniteReference));
        assert_eq!(quality(&ragged, &[0.0, 0.0], 0.0), Err(MetricsError::Ragged { index: 1, len: 1, expected: 2 }));
        assert_eq!(quality(&infinite, &[0.0, 0.0], 0.0), Err(MetricsError::NonFinite { index: 1 }));
    }

    #[test]
    fn quality_counts_points_on_the_reference_in_the_sparsity_only() -> Result<(), MetricsError> {
        // (0, 3) is admissible (≥ the reference) but adds no hypervolume; (−1, 9) is not admissible.
        let pts = [vec![2.0, 1.0], vec![0.0, 3.0], vec![-1.0, 9.0], vec![1.0, 0.5]];
        assert_eq!(quality(&pts, &[0.0, 0.0], 0.0)?, 2.0);
        assert_eq!(quality(&pts, &[0.0, 0.0], 1.0)?, 2.0 - (4.0 + 4.0));
        Ok(())
    }
}
