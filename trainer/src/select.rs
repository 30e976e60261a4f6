//! Prediction-guided task selection (paper §3.4, Algorithm 3): greedily pick the (policy, weight)
//! tasks whose predicted offspring most improve `H(EP*) + α·S(EP*)` of the virtual archive EP*
//! (α < 0 here means sparsity is penalised: we maximise `HV − sparsity_weight · S`, as the reference
//! code does with `--sparsity`).

use crate::metrics::{hypervolume, nondominated, sparsity};
use crate::population::simplex_grid;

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

/// The selection objective of a virtual archive: `HV(ND⁺) − sparsity_weight · S(ND⁺)` with ND⁺ the
/// non-dominated points whose objectives are all ≥ the reference point.
pub fn quality(points: &[Vec<f64>], reference: &[f64], sparsity_weight: f64) -> f64 {
    let admissible: Vec<&Vec<f64>> = points.iter().filter(|p| p.iter().zip(reference).all(|(x, r)| x >= r)).collect();
    let front: Vec<&Vec<f64>> = nondominated(&admissible).into_iter().map(|i| admissible[i]).collect();
    hypervolume(&front, reference) - sparsity_weight * sparsity(&front)
}

/// Algorithm 3: picks up to `n` candidates greedily, each maximising the quality of the virtual
/// archive after its predicted offspring is added. Returns indices into `candidates`, in pick order;
/// fewer than `n` when candidates run out. Ties keep the earlier candidate.
pub fn greedy(
    n: usize,
    candidates: &[Candidate],
    archive: &[Vec<f64>],
    reference: &[f64],
    sparsity_weight: f64,
) -> Vec<usize> {
    let mut virtual_archive: Vec<Vec<f64>> = archive.to_vec();
    let mut taken = vec![false; candidates.len()];
    let mut picks = Vec::new();
    for _ in 0..n {
        let mut best: Option<(usize, f64)> = None;
        for (i, c) in candidates.iter().enumerate() {
            if taken[i] {
                continue;
            }
            virtual_archive.push(c.predicted.clone());
            let q = quality(&virtual_archive, reference, sparsity_weight);
            virtual_archive.pop();
            if best.is_none_or(|(_, b)| q > b) {
                best = Some((i, q));
            }
        }
        let Some((i, _)) = best else { break };
        taken[i] = true;
        picks.push(i);
        virtual_archive.push(candidates[i].predicted.clone());
        let keep = nondominated(&virtual_archive);
        virtual_archive = keep.into_iter().map(|k| virtual_archive[k].clone()).collect();
    }
    picks
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn greedy_fills_the_gap_of_the_front_first() {
        // The archive has the two ends of a front; a candidate predicted in the middle adds most.
        let archive = vec![vec![10.0, 1.0], vec![1.0, 10.0]];
        let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
        let candidates = vec![c(10.5, 1.0), c(7.0, 7.0), c(1.0, 10.2), c(6.9, 6.9)];
        let picks = greedy(2, &candidates, &archive, &[0.0, 0.0], 0.0);
        assert_eq!(picks[0], 1);
        assert_eq!(picks.len(), 2);
        assert!(!picks.contains(&3) || picks[1] == 3);
        // With nothing left to pick the selection stops early.
        assert_eq!(greedy(9, &candidates, &archive, &[0.0, 0.0], 0.0).len(), 4);
    }

    #[test]
    fn the_sparsity_term_prefers_even_spacing() {
        let archive = vec![vec![10.0, 0.0], vec![0.0, 10.0]];
        let c = |p: f64, q: f64| Candidate { policy: 0, weight: vec![0.5, 0.5], predicted: vec![p, q] };
        // Equal hypervolume gains, different spacing: with α > 0 the evenly spaced one wins.
        let candidates = vec![c(9.0, 10.0 / 9.0 * 1.0), c(5.0, 2.0)];
        let hv = |p: &Vec<f64>| quality(&[archive[0].clone(), archive[1].clone(), p.clone()], &[0.0, 0.0], 0.0);
        assert!((hv(&candidates[0].predicted) - hv(&candidates[1].predicted)).abs() < 1e-9);
        assert_eq!(greedy(1, &candidates, &archive, &[0.0, 0.0], 1.0), vec![1]);
    }
}
