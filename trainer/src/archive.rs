//! The external Pareto archive EP (paper §3.1): every non-dominated policy found so far.
//!
//! As in the reference code (`pgmorl.md` §2.5): a point is admitted only if every objective is ≥ the
//! archive's floor (0 by default: the objectives carry offsets that make good policies positive), and
//! only while nothing in the archive dominates it; admitting it evicts what it dominates. Exact
//! duplicates are kept.

use crate::metrics::dominates;

/// A Pareto archive of items `T` (policies, or their ids) keyed by objective vectors.
#[derive(Debug, Clone)]
pub struct Archive<T> {
    floor: f64,
    /// Per-objective floors, when given (they replace `floor`).
    floors: Option<Vec<f64>>,
    entries: Vec<(Vec<f64>, T)>,
}

impl<T> Archive<T> {
    /// An empty archive admitting points whose objectives are all ≥ `floor`.
    pub fn new(floor: f64) -> Self {
        Self { floor, floors: None, entries: Vec::new() }
    }

    /// An empty archive admitting points whose objective j is ≥ `floors[j]` (a reference point).
    pub fn with_floors(floors: Vec<f64>) -> Self {
        Self { floor: f64::NEG_INFINITY, floors: Some(floors), entries: Vec::new() }
    }

    /// Offers a point; returns whether it was admitted.
    pub fn insert(&mut self, objectives: Vec<f64>, item: T) -> bool {
        let floor = |j: usize| self.floors.as_ref().map_or(self.floor, |f| f.get(j).copied().unwrap_or(f64::INFINITY));
        if objectives.iter().enumerate().any(|(j, &f)| !f.is_finite() || f < floor(j)) {
            return false;
        }
        if self.entries.iter().any(|(o, _)| dominates(o, &objectives)) {
            return false;
        }
        self.entries.retain(|(o, _)| !dominates(&objectives, o));
        self.entries.push((objectives, item));
        true
    }

    /// The archived points and items, in insertion order.
    pub fn entries(&self) -> &[(Vec<f64>, T)] {
        &self.entries
    }

    /// The archived objective vectors.
    pub fn objectives(&self) -> Vec<&[f64]> {
        self.entries.iter().map(|(o, _)| o.as_slice()).collect()
    }

    /// Number of archived points.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the archive is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::nondominated;

    #[test]
    fn keeps_exactly_the_nondominated_admissible_points() {
        let mut ep = Archive::new(0.0);
        assert!(ep.insert(vec![1.0, 1.0], "a"));
        assert!(!ep.insert(vec![0.5, 0.5], "dominated"));
        assert!(!ep.insert(vec![3.0, -0.1], "negative"));
        assert!(ep.insert(vec![2.0, 0.5], "b"));
        assert!(ep.insert(vec![1.0, 1.0], "duplicate"));
        assert!(ep.insert(vec![2.0, 2.0], "dominates all"));
        assert_eq!(ep.entries().iter().map(|e| e.1).collect::<Vec<_>>(), vec!["dominates all"]);
        assert!(!ep.insert(vec![f64::NAN, 5.0], "nan"));
        let mut ep = Archive::with_floors(vec![-1.0, 2.0]);
        assert!(!ep.insert(vec![0.0, 1.0], "below the second floor"));
        assert!(ep.insert(vec![-0.5, 2.0], "on the floors"));
        assert!(!ep.insert(vec![0.0, 3.0, 1.0], "too many objectives"));
    }

    #[test]
    fn agrees_with_a_batch_filter() {
        let mut s = 7u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 40) as f64 / (1u64 << 24) as f64
        };
        let pts: Vec<Vec<f64>> = (0..300).map(|_| vec![next(), next(), next()]).collect();
        let mut ep = Archive::new(0.0);
        for (i, p) in pts.iter().enumerate() {
            ep.insert(p.clone(), i);
        }
        let mut batch = nondominated(&pts);
        let mut online: Vec<usize> = ep.entries().iter().map(|e| e.1).collect();
        batch.sort();
        online.sort();
        assert_eq!(online, batch);
    }
}
