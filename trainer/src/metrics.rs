//! Pareto-set quality: hypervolume and sparsity (paper Eq. 1 and 2; definitions as in the reference
//! code, `../shared/reference/pgmorl.md` §6). All objectives are maximised.
//!
//! Hypervolume is computed by a sort and sweep in 2-D (O(n log n)), by a dimension sweep over a 2-D
//! staircase in 3-D (O(n log n) comparisons) and by slicing along the last objective otherwise.

/// Invalid input to a metric: the message names the offending point.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// The reference point has no objectives.
    #[error("the reference point has no objectives")]
    NoObjectives,
    /// The reference point has a NaN or infinite objective.
    #[error("the reference point has a non-finite objective")]
    NonFiniteReference,
    /// A point has a different number of objectives than the reference point (or, for
    /// [`sparsity`], than the first point).
    #[error("point {index} has {len} objectives, expected {expected}")]
    Ragged {
        /// The point's index in the input.
        index: usize,
        /// Its number of objectives.
        len: usize,
        /// The number expected.
        expected: usize,
    },
    /// A point has a NaN or infinite objective.
    #[error("point {index} has a non-finite objective")]
    NonFinite {
        /// The point's index in the input.
        index: usize,
    },
}

/// Whether `a` dominates `b`: at least as good everywhere, better somewhere.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y) && a.iter().zip(b).any(|(x, y)| x > y)
}

/// Indices of the points no other point dominates, in input order. Exact duplicates are all kept.
pub fn nondominated<P: AsRef<[f64]>>(points: &[P]) -> Vec<usize> {
    (0..points.len()).filter(|&i| !points.iter().any(|q| dominates(q.as_ref(), points[i].as_ref()))).collect()
}

/// Checks a reference point: at least one objective, all finite.
pub(crate) fn check_reference(reference: &[f64]) -> Result<(), MetricsError> {
    if reference.is_empty() {
        return Err(MetricsError::NoObjectives);
    }
    if !reference.iter().all(|r| r.is_finite()) {
        return Err(MetricsError::NonFiniteReference);
    }
    Ok(())
}

/// Checks point `index`: `expected` objectives, all finite.
pub(crate) fn check_point(index: usize, point: &[f64], expected: usize) -> Result<(), MetricsError> {
    if point.len() != expected {
        return Err(MetricsError::Ragged { index, len: point.len(), expected });
    }
    if !point.iter().all(|x| x.is_finite()) {
        return Err(MetricsError::NonFinite { index });
    }
    Ok(())
}

/// The hypervolume dominated by `points` and bounded below by `reference`: the Lebesgue measure of
/// `{y : reference ≤ y ≤ p for some p}`. Points that do not strictly dominate the reference in every
/// objective add nothing; dominated points and duplicates are allowed. Exact for any number of
/// objectives; O(n log n) comparisons for 2 and 3 objectives.
///
/// # Errors
/// [`MetricsError::NoObjectives`] or [`MetricsError::NonFiniteReference`] for an unusable reference,
/// [`MetricsError::Ragged`] for a point whose length differs from the reference's and
/// [`MetricsError::NonFinite`] for a point with a NaN or infinite objective.
///
/// ```
/// use pgmorl_trainer::metrics::hypervolume;
/// let hv = hypervolume(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], &[0.0, 0.0])?;
/// assert_eq!(hv, 6.0);
/// assert_eq!(hypervolume(&[[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]], &[0.0; 3])?, 6.0 + 6.0 - 2.0);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn hypervolume<P: AsRef<[f64]>>(points: &[P], reference: &[f64]) -> Result<f64, MetricsError> {
    check_reference(reference)?;
    for (i, p) in points.iter().enumerate() {
        check_point(i, p.as_ref(), reference.len())?;
    }
    Ok(hypervolume_unchecked(points.iter().map(|p| p.as_ref()), reference, false))
}

/// [`hypervolume`] of checked points; `nondominated_input` skips the pre-filter of the slicing method
/// (m ≥ 4) when the caller already has a non-dominated set. The 2- and 3-D sweeps need no filter.
pub(crate) fn hypervolume_unchecked<'a>(
    points: impl Iterator<Item = &'a [f64]>,
    reference: &[f64],
    nondominated_input: bool,
) -> f64 {
    let above = points.filter(|p| p.iter().zip(reference).all(|(x, r)| x > r));
    match reference.len() {
        2 => {
            let mut pts: Vec<[f64; 2]> = above.map(|p| [p[0] - reference[0], p[1] - reference[1]]).collect();
            area2(&mut pts)
        }
        3 => {
            let mut pts: Vec<[f64; 3]> =
                above.map(|p| [p[0] - reference[0], p[1] - reference[1], p[2] - reference[2]]).collect();
            volume3(&mut pts)
        }
        m => {
            let mut pts: Vec<Vec<f64>> = above.map(|p| p.iter().zip(reference).map(|(x, r)| x - r).collect()).collect();
            if !nondominated_input {
                let keep = nondominated(&pts);
                pts = keep.into_iter().map(|i| pts[i].clone()).collect();
            }
            volume(&mut pts, m)
        }
    }
}

/// The ordering of both sweeps: descending and lexicographic, starting from the sweep coordinate, so
/// that a point comes after every point that dominates it and the result does not depend on the
/// input order.
fn descending2(a: &[f64; 2], b: &[f64; 2]) -> std::cmp::Ordering {
    b[0].total_cmp(&a[0]).then_with(|| b[1].total_cmp(&a[1]))
}

/// [`descending2`] for 3-D points swept along the third objective.
fn descending3(a: &[f64; 3], b: &[f64; 3]) -> std::cmp::Ordering {
    b[2].total_cmp(&a[2]).then_with(|| b[0].total_cmp(&a[0])).then_with(|| b[1].total_cmp(&a[1]))
}

/// Area dominated by 2-D points relative to the origin, all coordinates > 0.
pub(crate) fn area2(pts: &mut [[f64; 2]]) -> f64 {
    // Sweep by the first objective, descending: each point adds the strip its second objective rises
    // above everything to its right; dominated points and duplicates add nothing.
    pts.sort_unstable_by(descending2);
    let (mut hv, mut top) = (0.0, 0.0f64);
    for p in pts.iter() {
        if p[1] > top {
            hv += p[0] * (p[1] - top);
            top = p[1];
        }
    }
    hv
}

/// Volume dominated by 3-D points relative to the origin, all coordinates > 0.
pub(crate) fn volume3(pts: &mut [[f64; 3]]) -> f64 {
    // Sweep by the third objective, descending: between consecutive levels the covered set is a
    // prism over the staircase of the points seen so far.
    pts.sort_unstable_by(descending3);
    let mut stair = Staircase::with_capacity(pts.len());
    let mut hv = 0.0;
    for (i, p) in pts.iter().enumerate() {
        stair.insert(p[0], p[1]);
        let lower = pts.get(i + 1).map_or(0.0, |q| q[2]);
        if p[2] > lower {
            hv += stair.area * (p[2] - lower);
        }
    }
    hv
}

/// The union of the rectangles `[0, x] × [0, y]` of a set of 2-D points, as the corners of its
/// staircase (x strictly ascending, so y strictly descending), with its area kept up to date.
#[derive(Debug, Default, Clone)]
pub(crate) struct Staircase {
    corners: Vec<[f64; 2]>,
    /// Area of the union.
    pub(crate) area: f64,
}

impl Staircase {
    pub(crate) fn with_capacity(n: usize) -> Self {
        Staircase { corners: Vec::with_capacity(n), area: 0.0 }
    }

    pub(crate) fn clear(&mut self) {
        self.corners.clear();
        self.area = 0.0;
    }

    /// Where `(x, y)` would go: the corners it dominates (`start..end`) and the area it adds; `None`
    /// when a corner weakly dominates it.
    fn locate(&self, x: f64, y: f64) -> Option<(usize, usize, f64)> {
        let c = &self.corners;
        let i = c.partition_point(|q| q[0] < x);
        if c.get(i).is_some_and(|q| q[1] >= y) {
            return None;
        }
        // Corners have distinct x: at most one shares ours, and it lies below us.
        let end = if c.get(i).is_some_and(|q| q[0] == x) { i + 1 } else { i };
        let start = c[..i].partition_point(|q| q[1] > y);
        // Below the right neighbour's height and left of the left neighbour's x is covered already;
        // of the rest, the dominated corners cover their steps.
        let h = c.get(end).map_or(0.0, |q| q[1]);
        let left = if start > 0 { c[start - 1][0] } else { 0.0 };
        let (mut covered, mut prev) = (0.0, left);
        for q in &c[start..end] {
            covered += (q[0] - prev) * (q[1] - h);
            prev = q[0];
        }
        Some((start, end, (x - left) * (y - h) - covered))
    }

    /// The area `(x, y)` would add.
    pub(crate) fn gain(&self, x: f64, y: f64) -> f64 {
        self.locate(x, y).map_or(0.0, |(_, _, g)| g)
    }

    /// Adds `(x, y)`, dropping the corners it dominates.
    pub(crate) fn insert(&mut self, x: f64, y: f64) {
        if let Some((start, end, gain)) = self.locate(x, y) {
            self.area += gain;
            self.corners.splice(start..end, [[x, y]]);
        }
    }
}

/// The exclusive volume of the box `[0, p]` with respect to 3-D points `sorted` (relative to the
/// origin, coordinates > 0, sorted by the third objective descending): how much adding `p` adds to
/// their hypervolume. `stair` is scratch space.
pub(crate) fn contribution3(sorted: &[[f64; 3]], p: [f64; 3], stair: &mut Staircase) -> f64 {
    // Sweep down from p's top, clipping every point to p's box: at each level, what p adds is its
    // face minus the staircase of the clipped points above.
    stair.clear();
    let face = p[0] * p[1];
    let (mut level, mut added) = (p[2], 0.0);
    for q in sorted {
        let z = q[2].min(p[2]);
        if z < level {
            added += (face - stair.area) * (level - z);
            level = z;
        }
        let (x, y) = (q[0].min(p[0]), q[1].min(p[1]));
        if x == p[0] && y == p[1] {
            // The face is covered from this level down.
            return added;
        }
        stair.insert(x, y);
    }
    added + (face - stair.area) * level
}

/// Hypervolume of points relative to the origin, all coordinates > 0, first `m` objectives: slicing
/// along the last one. Exact for any `m`, O(n^(m−1)) — the method for m ≥ 4.
fn volume(pts: &mut [Vec<f64>], m: usize) -> f64 {
    match (m, pts.len()) {
        (_, 0) => 0.0,
        (1, _) => pts.iter().map(|p| p[0]).fold(0.0, f64::max),
        (2, _) => {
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
            // Between consecutive levels, the covered set is the (m−1)-dimensional volume of the
            // points that reach at least the upper level.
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

/// The former implementation (non-dominated filter, then slicing in every dimension), kept as the
/// reference of the tests and of `select-bench`. Silently ignores ragged and non-finite points.
#[doc(hidden)]
pub fn hypervolume_by_slicing<P: AsRef<[f64]>>(points: &[P], reference: &[f64]) -> f64 {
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

/// Sparsity (lower is better): `1/(|P|−1) · Σ_j Σ_i (P̃_j(i+1) − P̃_j(i))²` with `P̃_j` the sorted
/// values of objective j; 0 for fewer than two points.
///
/// # Errors
/// [`MetricsError::Ragged`] for a point whose length differs from the first point's,
/// [`MetricsError::NonFinite`] for a point with a NaN or infinite objective.
///
/// ```
/// use pgmorl_trainer::metrics::sparsity;
/// assert_eq!(sparsity(&[[0.0, 2.0], [1.0, 1.0], [2.0, 0.0]])?, (1.0 + 1.0 + 1.0 + 1.0) / 2.0);
/// # Ok::<(), pgmorl_trainer::metrics::MetricsError>(())
/// ```
pub fn sparsity<P: AsRef<[f64]>>(points: &[P]) -> Result<f64, MetricsError> {
    let m = points.first().map_or(0, |p| p.as_ref().len());
    for (i, p) in points.iter().enumerate() {
        check_point(i, p.as_ref(), m)?;
    }
    Ok(sparsity_unchecked(points.iter().map(|p| p.as_ref()), m))
}

/// [`sparsity`] of checked points with `m` objectives.
pub(crate) fn sparsity_unchecked<'a>(points: impl Iterator<Item = &'a [f64]> + Clone, m: usize) -> f64 {
    let n = points.clone().count();
    if n < 2 {
        return 0.0;
    }
    let mut total = 0.0;
    let mut column = Vec::with_capacity(n);
    for j in 0..m {
        column.clear();
        column.extend(points.clone().map(|p| p[j]));
        column.sort_by(f64::total_cmp);
        total += squared_gaps(column.iter().copied());
    }
    total / (n - 1) as f64
}

/// `Σ (v(i+1) − v(i))²` over sorted values, summed in order: the fast selection in [`crate::select`]
/// sums its columns the same way, so that both give the same bits.
pub(crate) fn squared_gaps(sorted: impl Iterator<Item = f64>) -> f64 {
    let mut gaps = GapSum::default();
    sorted.for_each(|v| gaps.push(v));
    gaps.sum
}

/// The running sum of [`squared_gaps`].
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct GapSum {
    prev: Option<f64>,
    /// The sum so far.
    pub(crate) sum: f64,
}

impl GapSum {
    /// Adds the next sorted value.
    pub(crate) fn push(&mut self, v: f64) {
        if let Some(u) = self.prev {
            let d = v - u;
            self.sum += d * d;
        }
        self.prev = Some(v);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// SplitMix64 in [0, 1): the tests' fixed pseudo-random stream.
    pub(crate) struct Stream(pub(crate) u64);

    impl Stream {
        pub(crate) fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }

        pub(crate) fn below(&mut self, n: usize) -> usize {
            ((self.next() * n as f64) as usize).min(n - 1)
        }

        /// A random set with the awkward cases: dominated points, duplicates, points on and below
        /// the reference, coordinates on a coarse grid (ties) or continuous.
        pub(crate) fn awkward_set(&mut self, m: usize, n: usize, reference: &[f64]) -> Vec<Vec<f64>> {
            let grid = self.next() < 0.5;
            let mut pts: Vec<Vec<f64>> = Vec::new();
            for _ in 0..n {
                let p: Vec<f64> = match self.below(8) {
                    0 if !pts.is_empty() => pts[self.below(pts.len())].clone(),
                    1 if !pts.is_empty() => {
                        // Dominated by (or equal to) an earlier point.
                        let q = pts[self.below(pts.len())].clone();
                        q.iter().map(|v| if self.next() < 0.5 { *v } else { v - 3.0 * self.next() }).collect()
                    }
                    2 => (0..m)
                        .map(|j| if self.next() < 0.3 { reference[j] } else { reference[j] + 10.0 * self.next() })
                        .collect(),
                    3 => (0..m).map(|j| reference[j] + 12.0 * self.next() - 2.0).collect(),
                    _ => {
                        // Near a front, so that few points are dominated.
                        let dir: Vec<f64> = (0..m).map(|_| self.next() + 0.05).collect();
                        let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
                        let r = 8.0 + self.next();
                        dir.iter().zip(reference).map(|(v, o)| o + r * v / norm).collect()
                    }
                };
                let p = if grid { p.iter().map(|v| v.round()).collect() } else { p };
                pts.push(p);
            }
            pts
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()) + 1e-12
    }

    #[test]
    fn two_objective_staircase() -> Result<(), MetricsError> {
        let pts = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [1.5, 1.5]];
        assert_eq!(hypervolume(&pts, &[0.0, 0.0])?, 3.0 + 2.0 + 1.0);
        assert_eq!(hypervolume(&pts, &[1.0, 1.0])?, 1.0); // only (2, 2) has width and height above it
        // Points that do not dominate the reference add nothing.
        assert_eq!(hypervolume(&[[-1.0, 5.0]], &[0.0, 0.0])?, 0.0);
        assert_eq!(hypervolume::<[f64; 2]>(&[], &[0.0, 0.0])?, 0.0);
        Ok(())
    }

    #[test]
    fn three_objectives_unit_cubes() -> Result<(), MetricsError> {
        // Three unit-volume boxes overlapping in known ways.
        let pts = [[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]];
        assert!((hypervolume(&pts, &[0.0; 3])? - 4.0).abs() < 1e-12);
        assert!((hypervolume(&[[1.0, 2.0, 3.0]], &[0.0; 3])? - 6.0).abs() < 1e-12);
        Ok(())
    }

    #[test]
    fn matches_monte_carlo_in_three_dimensions() -> Result<(), MetricsError> {
        // A fixed pseudo-random set against a grid count: exact vs. counted volume.
        let mut s = 12345u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 3]> = (0..12).map(|_| [next(), next(), next()]).collect();
        let exact = hypervolume(&pts, &[0.0; 3])?;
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
        Ok(())
    }

    #[test]
    fn sweeps_agree_with_slicing_on_random_sets() -> Result<(), MetricsError> {
        let mut s = Stream(7);
        for case in 0..1500 {
            let m = [1, 2, 3, 4][case % 4];
            let n = [0, 1, 2, 5, 20, 60][s.below(6)] + if m == 4 { 0 } else { s.below(60) };
            let reference: Vec<f64> = (0..m).map(|_| if s.next() < 0.5 { 0.0 } else { 5.0 * s.next() - 2.0 }).collect();
            let reference: Vec<f64> = reference.iter().map(|v| v.round()).collect();
            let pts = s.awkward_set(m, n, &reference);
            let (fast, slow) = (hypervolume(&pts, &reference)?, hypervolume_by_slicing(&pts, &reference));
            assert!(close(fast, slow), "case {case}: m {m}, n {n}: {fast} vs {slow}");
            // The order of the input does not change a bit.
            let mut reversed = pts.clone();
            reversed.reverse();
            assert_eq!(hypervolume(&reversed, &reference)?.to_bits(), fast.to_bits(), "case {case}");
        }
        Ok(())
    }

    #[test]
    fn three_dimensional_contribution_is_the_hypervolume_difference() {
        let mut s = Stream(11);
        for case in 0..500 {
            let size = s.below(40);
            let mut pts: Vec<[f64; 3]> = s
                .awkward_set(3, size, &[0.0; 3])
                .into_iter()
                .filter(|p| p.iter().all(|&v| v > 0.0))
                .map(|p| [p[0], p[1], p[2]])
                .collect();
            let p = [10.0 * s.next() + 0.01, 10.0 * s.next() + 0.01, 10.0 * s.next() + 0.01];
            let before = volume3(&mut pts.clone());
            pts.sort_unstable_by(|a, b| b[2].total_cmp(&a[2]));
            let added = contribution3(&pts, p, &mut Staircase::default());
            pts.push(p);
            let after = volume3(&mut pts);
            assert!(close(before + added, after), "case {case}: {before} + {added} vs {after}");
        }
    }

    #[test]
    fn hypervolume_rejects_bad_input() {
        let ok = [[1.0, 2.0]];
        assert_eq!(hypervolume(&ok, &[]), Err(MetricsError::NoObjectives));
        assert_eq!(hypervolume(&ok, &[0.0, f64::NAN]), Err(MetricsError::NonFiniteReference));
        assert_eq!(hypervolume(&ok, &[f64::NEG_INFINITY, 0.0]), Err(MetricsError::NonFiniteReference));
        let ragged = [vec![1.0, 2.0], vec![1.0, 2.0, 3.0]];
        assert_eq!(hypervolume(&ragged, &[0.0, 0.0]), Err(MetricsError::Ragged { index: 1, len: 3, expected: 2 }));
        // Non-finite coordinates are errors even where the point would not count.
        assert_eq!(hypervolume(&[[1.0, 1.0], [f64::NAN, 1.0]], &[0.0, 0.0]), Err(MetricsError::NonFinite { index: 1 }));
        assert_eq!(hypervolume(&[[f64::INFINITY, 1.0]], &[0.0, 0.0]), Err(MetricsError::NonFinite { index: 0 }));
        assert_eq!(hypervolume(&[[-1.0, f64::NEG_INFINITY]], &[0.0, 0.0]), Err(MetricsError::NonFinite { index: 0 }));
    }

    #[test]
    fn sparsity_rejects_bad_input() {
        let ragged = [vec![1.0, 2.0], vec![1.0]];
        assert_eq!(sparsity(&ragged), Err(MetricsError::Ragged { index: 1, len: 1, expected: 2 }));
        assert_eq!(sparsity(&[[1.0, 2.0], [0.0, f64::NAN]]), Err(MetricsError::NonFinite { index: 1 }));
        assert_eq!(sparsity(&[[f64::INFINITY]]), Err(MetricsError::NonFinite { index: 0 }));
        // The messages name the point.
        let e = MetricsError::Ragged { index: 4, len: 1, expected: 2 };
        assert_eq!(e.to_string(), "point 4 has 1 objectives, expected 2");
    }

    #[test]
    fn nondominated_keeps_duplicates_and_drops_dominated() {
        let pts = [[1.0, 1.0], [1.0, 1.0], [0.5, 0.5], [2.0, 0.0]];
        assert_eq!(nondominated(&pts), vec![0, 1, 3]);
    }

    #[test]
    fn sparsity_of_small_sets() -> Result<(), MetricsError> {
        assert_eq!(sparsity::<[f64; 2]>(&[])?, 0.0);
        assert_eq!(sparsity(&[[1.0, 1.0]])?, 0.0);
        assert_eq!(sparsity(&[[0.0, 0.0], [3.0, 4.0]])?, 25.0);
        Ok(())
    }
}
