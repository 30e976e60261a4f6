//! Pareto-set quality: hypervolume and sparsity (paper Eq. 1 and 2; definitions as in the reference
//! code, `../shared/reference/pgmorl.md` §6). All objectives are maximised.

/// Whether `a` dominates `b`: at least as good everywhere, better somewhere.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y) && a.iter().zip(b).any(|(x, y)| x > y)
}

/// Indices of the points no other point dominates, in input order. Exact duplicates are all kept.
pub fn nondominated<P: AsRef<[f64]>>(points: &[P]) -> Vec<usize> {
    (0..points.len()).filter(|&i| !points.iter().any(|q| dominates(q.as_ref(), points[i].as_ref()))).collect()
}

/// The hypervolume dominated by `points` and bounded below by `reference`: the Lebesgue measure of
/// `{y : reference ≤ y ≤ p for some p}`. Points that do not strictly dominate the reference in every
/// objective add nothing. Exact for any number of objectives (slicing along the last one), fast
/// enough for the archive sizes of PGMORL (hundreds of points, 2 or 3 objectives).
///
/// ```
/// use pgmorl_trainer::metrics::hypervolume;
/// let hv = hypervolume(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], &[0.0, 0.0]);
/// assert_eq!(hv, 6.0);
/// ```
pub fn hypervolume<P: AsRef<[f64]>>(points: &[P], reference: &[f64]) -> f64 {
    let m = reference.len();
    let mut pts: Vec<Vec<f64>> = points
        .iter()
        .map(|p| p.as_ref())
        .filter(|p| p.len() == m && p.iter().zip(reference).all(|(x, r)| x > r && x.is_finite()))
        .map(|p| p.iter().zip(reference).map(|(x, r)| x - r).collect())
        .collect();
    let keep = nondominated(&pts);
    pts = keep.into_iter().map(|i| pts[i].clone()).collect();
    volume(&mut pts, m)
}

/// Hypervolume of points relative to the origin, all coordinates > 0, first `m` objectives.
fn volume(pts: &mut [Vec<f64>], m: usize) -> f64 {
    match (m, pts.len()) {
        (_, 0) => 0.0,
        (1, _) => pts.iter().map(|p| p[0]).fold(0.0, f64::max),
        (2, _) => {
            // Sweep by the first objective, descending: each point adds the strip its second
            // objective rises above everything to its right.
            pts.sort_by(|a, b| b[0].total_cmp(&a[0]));
            let (mut hv, mut top) = (0.0, 0.0f64);
            for p in pts.iter() {
                if p[1] > top {
                    hv += p[0] * (p[1] - top);
                    top = p[1];
                }
            }
            hv
        }
        _ => {
            // Slice along the last objective: between consecutive levels, the covered set is the
            // (m−1)-dimensional volume of the points that reach at least the upper level.
            let last = m - 1;
            pts.sort_by(|a, b| b[last].total_cmp(&a[last]));
            let mut hv = 0.0;
            for i in 0..pts.len() {
                let upper = pts[i][last];
                let lower = pts.get(i + 1).map_or(0.0, |p| p[last]);
                if upper > lower {
                    let mut slice: Vec<Vec<f64>> = pts[..=i].to_vec();
                    hv += volume(&mut slice, last) * (upper - lower);
                }
            }
            hv
        }
    }
}

/// Sparsity (lower is better): `1/(|P|−1) · Σ_j Σ_i (P̃_j(i+1) − P̃_j(i))²` with `P̃_j` the sorted
/// values of objective j; 0 for fewer than two points.
///
/// ```
/// use pgmorl_trainer::metrics::sparsity;
/// assert_eq!(sparsity(&[[0.0, 2.0], [1.0, 1.0], [2.0, 0.0]]), (1.0 + 1.0 + 1.0 + 1.0) / 2.0);
/// ```
pub fn sparsity<P: AsRef<[f64]>>(points: &[P]) -> f64 {
    let n = points.len();
    if n < 2 {
        return 0.0;
    }
    let m = points[0].as_ref().len();
    let mut total = 0.0;
    let mut column = Vec::with_capacity(n);
    for j in 0..m {
        column.clear();
        column.extend(points.iter().map(|p| p.as_ref()[j]));
        column.sort_by(f64::total_cmp);
        total += column.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>();
    }
    total / (n - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_objective_staircase() {
        let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [1.5, 1.5]];
        assert_eq!(hypervolume(&pts, &[0.0, 0.0]), 3.0 + 2.0 + 1.0);
        assert_eq!(hypervolume(&pts, &[1.0, 1.0]), 1.0); // only (2, 2) has width and height above it
        // Points that do not dominate the reference add nothing.
        assert_eq!(hypervolume(&[[-1.0, 5.0]], &[0.0, 0.0]), 0.0);
    }

    #[test]
    fn three_objectives_unit_cubes() {
        // Three unit-volume boxes overlapping in known ways.
        let pts = [[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]];
        assert!((hypervolume(&pts, &[0.0; 3]) - 4.0).abs() < 1e-12);
        assert!((hypervolume(&[[1.0, 2.0, 3.0]], &[0.0; 3]) - 6.0).abs() < 1e-12);
    }

    #[test]
    fn matches_monte_carlo_in_three_dimensions() {
        // A fixed pseudo-random set against a grid count: exact vs. counted volume.
        let mut s = 12345u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 3]> = (0..12).map(|_| [next(), next(), next()]).collect();
        let exact = hypervolume(&pts, &[0.0; 3]);
        let n = 60;
        let mut inside = 0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let c = [(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64, (k as f64 + 0.5) / n as f64];
                    if pts.iter().any(|p| p.iter().zip(&c).all(|(a, b)| a >= b)) {
                        inside += 1;
                    }
                }
            }
        }
        let counted = inside as f64 / (n * n * n) as f64;
        assert!((exact - counted).abs() < 0.02, "exact {exact}, counted {counted}");
    }

    #[test]
    fn nondominated_keeps_duplicates_and_drops_dominated() {
        let pts = [[1.0, 1.0], [1.0, 1.0], [0.5, 0.5], [2.0, 0.0]];
        assert_eq!(nondominated(&pts), vec![0, 1, 3]);
    }

    #[test]
    fn sparsity_of_small_sets() {
        assert_eq!(sparsity::<[f64; 2]>(&[]), 0.0);
        assert_eq!(sparsity(&[[1.0, 1.0]]), 0.0);
        assert_eq!(sparsity(&[[0.0, 0.0], [3.0, 4.0]]), 25.0);
    }
}
