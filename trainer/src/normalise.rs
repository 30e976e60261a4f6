//! Running statistics that travel with a policy: the observation normaliser and the per-objective
//! return normaliser (baselines' `RunningMeanStd` and `VecNormalize`, reference §3.2).

use serde::{Deserialize, Serialize};

/// Variance floor added before the square root, as in the reference code.
pub const EPS: f64 = 1e-8;

/// Running mean and variance over vectors, merged batch by batch with the parallel-variance formula.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Per-component mean.
    pub mean: Vec<f64>,
    /// Per-component (population) variance.
    pub var: Vec<f64>,
    /// Number of samples seen; starts at 1e-4 so the first batch dominates.
    pub count: f64,
}

impl RunningMeanStd {
    /// Mean 0, variance 1, count 1e-4.
    pub fn new(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4 }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of rows (each of length `dim`).
    pub fn update<R: AsRef<[f32]>>(&mut self, rows: &[R]) {
        self.merge(rows.len(), |k, i| f64::from(rows[k].as_ref()[i]));
    }

    /// Merges `n` rows whose component `i` of row `k` is `value(k, i)` (parallel-variance formula).
    fn merge(&mut self, n: usize, value: impl Fn(usize, usize) -> f64) {
        if n == 0 {
            return;
        }
        let bc = n as f64;
        let tot = self.count + bc;
        for i in 0..self.dim() {
            let bm = (0..n).map(|k| value(k, i)).sum::<f64>() / bc;
            let bv = (0..n).map(|k| (value(k, i) - bm).powi(2)).sum::<f64>() / bc;
            let delta = bm - self.mean[i];
            let m2 = self.var[i] * self.count + bv * bc + delta * delta * self.count * bc / tot;
            self.mean[i] += delta * bc / tot;
            self.var[i] = m2 / tot;
        }
        self.count = tot;
    }

    /// `sqrt(var + 1e-8)` per component.
    pub fn std(&self) -> Vec<f64> {
        self.var.iter().map(|v| (v + EPS).sqrt()).collect()
    }

    /// The mean as f32 (what the family file stores).
    pub fn mean_f32(&self) -> Vec<f32> {
        self.mean.iter().map(|&m| m as f32).collect()
    }

    /// `1 / sqrt(var + 1e-8)` as f32 (what the family file stores).
    pub fn inv_std_f32(&self) -> Vec<f32> {
        self.var.iter().map(|v| (1.0 / (v + EPS).sqrt()) as f32).collect()
    }
}

/// Normalises an observation exactly as the runtime does (FORMAT.md §10 step 1), in f32:
/// `clamp((o − μ)·σ⁻¹, −clip, clip)`.
pub fn normalise_obs(obs: &[f32], mean: &[f32], inv_std: &[f32], clip: f32, out: &mut [f32]) {
    for (((x, &o), &m), &s) in out.iter_mut().zip(obs).zip(mean).zip(inv_std) {
        *x = ((o - m) * s).clamp(-clip, clip);
    }
}

/// Per-objective reward scaling: tracks each environment's discounted running return and divides
/// rewards by the running standard deviation of those returns (baselines' `VecNormalize`).
#[derive(Debug, Clone, PartialEq)]
pub struct ReturnScaler {
    /// Discounted return so far, per environment and objective.
    returns: Vec<Vec<f64>>,
    gamma: f64,
    clip: f64,
}

impl ReturnScaler {
    /// For `num_envs` environments of `m` objectives; all returns start at 0.
    pub fn new(num_envs: usize, m: usize, gamma: f64, clip: f64) -> Self {
        Self { returns: vec![vec![0.0; m]; num_envs], gamma, clip }
    }

    /// One vector step: updates `rms` with the new returns, scales `rewards` (row per environment) in
    /// place and resets the returns of environments whose episode ended.
    pub fn step(&mut self, rms: &mut RunningMeanStd, rewards: &mut [Vec<f32>], done: &[bool]) {
        for (ret, r) in self.returns.iter_mut().zip(rewards.iter()) {
            for (g, &ri) in ret.iter_mut().zip(r) {
                *g = *g * self.gamma + f64::from(ri);
            }
        }
        rms.merge(self.returns.len(), |k, i| self.returns[k][i]);
        let std = rms.std();
        for r in rewards.iter_mut() {
            for (ri, s) in r.iter_mut().zip(&std) {
                *ri = (f64::from(*ri) / s).clamp(-self.clip, self.clip) as f32;
            }
        }
        for (ret, &d) in self.returns.iter_mut().zip(done) {
            if d {
                ret.iter_mut().for_each(|g| *g = 0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_match_batch_stats() {
        let data: Vec<Vec<f32>> = (0..100).map(|i| vec![i as f32, (i * i) as f32 * 0.01]).collect();
        let mut rms = RunningMeanStd::new(2);
        for chunk in data.chunks(7) {
            rms.update(chunk);
        }
        let mean0 = data.iter().map(|r| f64::from(r[0])).sum::<f64>() / 100.0;
        let var0 = data.iter().map(|r| (f64::from(r[0]) - mean0).powi(2)).sum::<f64>() / 100.0;
        assert!((rms.mean[0] - mean0).abs() < 1e-3, "{} vs {mean0}", rms.mean[0]);
        assert!((rms.var[0] - var0).abs() / var0 < 1e-3, "{} vs {var0}", rms.var[0]);
    }

    #[test]
    fn return_scaler_resets_at_done() {
        let mut rms = RunningMeanStd::new(2);
        let mut s = ReturnScaler::new(1, 2, 0.9, 10.0);
        let mut r = vec![vec![1.0, 2.0]];
        s.step(&mut rms, &mut r, &[true]);
        assert_eq!(s.returns[0], vec![0.0, 0.0]);
        assert!(r[0].iter().all(|v| v.is_finite()));
    }
}
