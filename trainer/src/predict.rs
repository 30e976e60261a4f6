//! The policy improvement prediction model (paper §3.3, Eq. 4): per objective, a bounded monotonic
//! hyperbolic function of the optimisation weight, fitted to the RL history near the policy.
//!
//! `Δ(ω) = A · (e^{a(ω−b)} − 1) / (e^{a(ω−b)} + 1) + c = A · tanh(a(ω−b)/2) + c`, fitted as the reference
//! code does (`pgmorl.md` §2.7): robust `soft_l1` loss with scale 20, start (1, 1, 1, 1), bounds
//! `A ∈ [0, clip(max Δ − min Δ, 1, 500)]`, `a ∈ [0.1, 20]`, `b ∈ [−5, 5]`, `c ∈ [−500, 500]`, residuals
//! weighted by a Gaussian of the relative distance of each data point's policy to this one.

/// One entry of the RL history R: a policy's objectives before and after MOPG with a weight.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// F(π) before the task.
    pub before: Vec<f64>,
    /// F(π′) after it.
    pub after: Vec<f64>,
    /// The weight ω the task optimised.
    pub weight: Vec<f64>,
}

/// Eq. 4 for one objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hyperbolic {
    /// A: half the range of improvement.
    pub scale: f64,
    /// a: steepness.
    pub steepness: f64,
    /// b: the weight of the midpoint.
    pub midpoint: f64,
    /// c: the improvement at the midpoint.
    pub shift: f64,
}

const F_SCALE: f64 = 20.0;

impl Hyperbolic {
    /// Δ at weight component `w`.
    pub fn eval(&self, w: f64) -> f64 {
        self.scale * (self.steepness * (w - self.midpoint) / 2.0).tanh() + self.shift
    }

    /// Fits the model to weight components `x`, improvements `y` and residual weights `r` by a
    /// bounded Levenberg–Marquardt on iteratively reweighted `soft_l1` residuals. Deterministic.
    pub fn fit(x: &[f64], y: &[f64], r: &[f64]) -> Self {
        let (lo_y, hi_y) = y.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        let a_ub = if y.is_empty() { 1.0 } else { (hi_y - lo_y).clamp(1.0, 500.0) };
        let lo = [0.0, 0.1, -5.0, -500.0];
        let hi = [a_ub, 20.0, 5.0, 500.0];
        let clamp = |p: [f64; 4]| core::array::from_fn(|i| p[i].clamp(lo[i], hi[i]));
        let model = |p: &[f64; 4]| Hyperbolic { scale: p[0], steepness: p[1], midpoint: p[2], shift: p[3] };
        // Robust cost: Σ F²·ρ((r_i/F)²), ρ(z) = 2(√(1+z) − 1).
        let cost = |p: &[f64; 4]| -> f64 {
            let m = model(p);
            x.iter()
                .zip(y)
                .zip(r)
                .map(|((&xi, &yi), &wi)| {
                    let z = (wi * (m.eval(xi) - yi) / F_SCALE).powi(2);
                    2.0 * F_SCALE * F_SCALE * ((1.0 + z).sqrt() - 1.0)
                })
                .sum()
        };
        // The model is linear in (A, c) once (a, b) are fixed: start from the best point of a grid over
        // (a, b), each with its weighted least-squares (A, c), and the reference code's (1, 1, 1, 1).
        // Local steps from (1, 1, 1, 1) alone can run into the flat region a ≫ 1, b at a bound.
        let mut p = clamp([1.0; 4]);
        let mut c = cost(&p);
        for a in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0] {
            for b in [-0.5, 0.0, 0.25, 0.5, 0.75, 1.0, 1.5] {
                let g: Vec<f64> = x.iter().map(|&xi| (a * (xi - b) / 2.0).tanh()).collect();
                let (ac, cc) = linear_fit(&g, y, r);
                let candidate = clamp([ac, a, b, cc]);
                let cost_c = cost(&candidate);
                if cost_c < c {
                    p = candidate;
                    c = cost_c;
                }
            }
        }
        let mut lambda = 1e-3;
        for _ in 0..200 {
            // Normal equations of the reweighted Gauss–Newton step.
            let (mut jtj, mut jtr) = ([[0.0f64; 4]; 4], [0.0f64; 4]);
            for ((&xi, &yi), &wi) in x.iter().zip(y).zip(r) {
                let g = (p[1] * (xi - p[2]) / 2.0).tanh();
                let d = 1.0 - g * g;
                let jac = [g, p[0] * (xi - p[2]) / 2.0 * d, -p[0] * p[1] / 2.0 * d, 1.0].map(|v| v * wi);
                let res = wi * (p[0] * g + p[3] - yi);
                let irls = 1.0 / (1.0 + (res / F_SCALE).powi(2)).sqrt();
                for i in 0..4 {
                    jtr[i] += irls * jac[i] * res;
                    for j in 0..4 {
                        jtj[i][j] += irls * jac[i] * jac[j];
                    }
                }
            }
            let mut improved = false;
            for _ in 0..10 {
                let mut a = jtj;
                for (i, row) in a.iter_mut().enumerate() {
                    row[i] += lambda * (jtj[i][i] + 1e-9);
                }
                let Some(mut step) = solve4(a, jtr.map(|v| -v)) else {
                    break;
                };
                // Limit how far a and b move per step, a trust region in the nonlinear parameters.
                let shrink = (2.0 / step[1].abs()).min(0.25 / step[2].abs()).min(1.0);
                step.iter_mut().for_each(|v| *v *= shrink);
                let candidate = clamp(core::array::from_fn(|i| p[i] + step[i]));
                let cc = cost(&candidate);
                if cc < c {
                    let done = (c - cc) <= 1e-12 * c.max(1e-300);
                    p = candidate;
                    c = cc;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = !done;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        model(&p)
    }
}

/// Weighted least squares of `y ≈ A·g + c` (weights `r²`): `(A, c)`.
fn linear_fit(g: &[f64], y: &[f64], r: &[f64]) -> (f64, f64) {
    let (mut s, mut sg, mut sy, mut sgg, mut sgy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&gi, &yi), &ri) in g.iter().zip(y).zip(r) {
        let w = ri * ri;
        s += w;
        sg += w * gi;
        sy += w * yi;
        sgg += w * gi * gi;
        sgy += w * gi * yi;
    }
    let det = s * sgg - sg * sg;
    if det.abs() < 1e-12 * (s * sgg).max(1e-300) {
        return (0.0, if s > 0.0 { sy / s } else { 0.0 });
    }
    ((s * sgy - sg * sy) / det, (sgg * sy - sg * sgy) / det)
}

/// Solves a 4 × 4 system by Gaussian elimination with partial pivoting.
#[allow(clippy::needless_range_loop)] // row operations read clearer with indices
fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let piv = (col..4).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..4 {
            let f = a[row][col] / a[col][col];
            for k in col..4 {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 4];
    for i in (0..4).rev() {
        let s: f64 = (i + 1..4).map(|k| a[i][k] * x[k]).sum();
        x[i] = (b[i] - s) / a[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The fitted improvement model of one policy: `F(π) + [Δ_j(ω_j)]_j`.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    /// F(π) of the policy the models belong to.
    pub base: Vec<f64>,
    /// One model per objective.
    pub models: Vec<Hyperbolic>,
}

impl Predictor {
    /// Fits the models of the policy with objectives `objectives` from the history: the records whose
    /// policy lies within a relative neighbourhood of it (starting at 10 %, doubled together with the
    /// Gaussian width σ = 0.03 until more than three distinct weights are found or every record is
    /// in). `None` without any record.
    pub fn fit(objectives: &[f64], history: &[Record]) -> Option<Self> {
        let m = objectives.len();
        let (mut threshold, mut sigma) = (0.1, 0.03);
        let near = |rec: &Record, t: f64| {
            rec.before.iter().zip(objectives).all(|(b, o)| (b - o).abs() < t * o.abs().max(1e-12))
        };
        let data = loop {
            let data: Vec<&Record> = history.iter().filter(|r| near(r, threshold)).collect();
            let mut distinct: Vec<Vec<f64>> = Vec::new();
            for r in &data {
                let w = normalised(&r.weight);
                if !distinct.iter().any(|d| d.iter().zip(&w).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt() < 1e-5) {
                    distinct.push(w);
                }
            }
            if distinct.len() > 3 || data.len() == history.len() {
                break data;
            }
            threshold *= 2.0;
            sigma *= 2.0;
        };
        if data.is_empty() {
            return None;
        }
        let residual_weight = |r: &Record| {
            let d2: f64 = r.before.iter().zip(objectives).map(|(b, o)| ((b - o) / o.abs().max(1e-12)).powi(2)).sum();
            (-0.5 * d2 / (sigma * sigma)).exp()
        };
        let rw: Vec<f64> = data.iter().map(|r| residual_weight(r)).collect();
        let models = (0..m)
            .map(|j| {
                let x: Vec<f64> = data.iter().map(|r| normalised(&r.weight)[j]).collect();
                let y: Vec<f64> = data.iter().map(|r| r.after[j] - r.before[j]).collect();
                Hyperbolic::fit(&x, &y, &rw)
            })
            .collect();
        Some(Self { base: objectives.to_vec(), models })
    }

    /// Predicted objectives after optimising with `weight` (sum-normalised here).
    pub fn predict(&self, weight: &[f64]) -> Vec<f64> {
        let w = normalised(weight);
        self.base.iter().zip(&self.models).zip(&w).map(|((b, m), &wj)| b + m.eval(wj)).collect()
    }
}

fn normalised(w: &[f64]) -> Vec<f64> {
    let s: f64 = w.iter().sum();
    if s > 0.0 { w.iter().map(|v| v / s).collect() } else { w.to_vec() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_model_from_noisy_data() {
        let truth = Hyperbolic { scale: 120.0, steepness: 6.0, midpoint: 0.4, shift: 30.0 };
        let mut s = 3u64;
        let mut noise = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4.0
        };
        let x: Vec<f64> = (0..40).map(|i| i as f64 / 39.0).collect();
        let y: Vec<f64> = x.iter().map(|&v| truth.eval(v) + noise()).collect();
        let fit = Hyperbolic::fit(&x, &y, &vec![1.0; x.len()]);
        for &v in &[0.0, 0.25, 0.5, 0.75, 1.0] {
            assert!((fit.eval(v) - truth.eval(v)).abs() < 3.0, "at {v}: {} vs {}", fit.eval(v), truth.eval(v));
        }
    }

    #[test]
    fn a_single_outlier_does_not_drag_the_robust_fit() {
        let truth = Hyperbolic { scale: 50.0, steepness: 8.0, midpoint: 0.5, shift: 0.0 };
        let x: Vec<f64> = (0..21).map(|i| i as f64 / 20.0).collect();
        let mut y: Vec<f64> = x.iter().map(|&v| truth.eval(v)).collect();
        y[10] += 400.0;
        let fit = Hyperbolic::fit(&x, &y, &vec![1.0; x.len()]);
        assert!((fit.eval(0.9) - truth.eval(0.9)).abs() < 10.0, "{fit:?}");
    }

    #[test]
    fn parameters_stay_in_bounds_and_the_model_is_monotonic() {
        let x = [0.0, 0.3, 0.6, 1.0];
        let y = [-1000.0, 0.0, 10.0, 5000.0];
        let f = Hyperbolic::fit(&x, &y, &[1.0; 4]);
        assert!((0.0..=500.0).contains(&f.scale) && (0.1..=20.0).contains(&f.steepness));
        assert!((-5.0..=5.0).contains(&f.midpoint) && (-500.0..=500.0).contains(&f.shift));
        assert!((0..100).all(|i| f.eval(i as f64 / 100.0) <= f.eval((i + 1) as f64 / 100.0)));
    }

    #[test]
    fn predictor_uses_the_neighbourhood_and_favours_the_weighted_objective() {
        // History around a policy at (100, 100): more weight on an objective improves it more.
        let mut history = Vec::new();
        for k in 0..=6 {
            let w0 = k as f64 / 6.0;
            for jitter in [-2.0, 0.0, 2.0] {
                let before = vec![100.0 + jitter, 100.0 - jitter];
                let after = vec![before[0] + 60.0 * w0 - 10.0, before[1] + 60.0 * (1.0 - w0) - 10.0];
                history.push(Record { before, after, weight: vec![w0, 1.0 - w0] });
            }
        }
        // A far-away record that must not matter.
        history.push(Record { before: vec![1000.0, 5.0], after: vec![0.0, 0.0], weight: vec![0.5, 0.5] });
        let p = Predictor::fit(&[100.0, 100.0], &history).unwrap();
        let speed = p.predict(&[0.9, 0.1]);
        let other = p.predict(&[0.1, 0.9]);
        assert!(speed[0] > other[0] + 30.0 && other[1] > speed[1] + 30.0, "{speed:?} {other:?}");
        assert!(Predictor::fit(&[1.0, 1.0], &[]).is_none());
    }
}
