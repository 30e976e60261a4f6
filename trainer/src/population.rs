//! The population: performance buffers (paper §3.1, after Schulz et al. 2018; reference code as in
//! `pgmorl.md` §2.6). Objective space around an origin is split into directions; each buffer keeps the
//! few points farthest from the origin in its direction, so the population stays both good and spread.

/// Performance-buffer parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Buffers {
    layout: Layout,
    per_buffer: usize,
    origin: Vec<f64>,
}

/// How objective space is divided among the buffers.
#[derive(Debug, Clone, PartialEq)]
enum Layout {
    /// m = 2: equal angular sectors of the first quadrant.
    Sectors(usize),
    /// m ≥ 3: unit directions; a point belongs to the one with the largest dot product.
    Directions(Vec<Vec<f64>>),
}

impl Buffers {
    /// For m = 2: `count` angular sectors of the first quadrant (reference: 100). For m ≥ 3: the
    /// L2-normalised simplex grid of step `1/(count−1)` (reference: 20, giving 210 buffers for m = 3).
    /// Each buffer keeps `per_buffer` points (reference: 2).
    pub fn new(num_objectives: usize, count: usize, per_buffer: usize, origin: Vec<f64>) -> Self {
        let layout = if num_objectives == 2 {
            Layout::Sectors(count)
        } else {
            let unit = |w: Vec<f64>| {
                let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
                w.into_iter().map(|x| x / n).collect()
            };
            Layout::Directions(
                simplex_grid(num_objectives, count.saturating_sub(1).max(1)).into_iter().map(unit).collect(),
            )
        };
        Self { layout, per_buffer, origin }
    }

    /// Number of buffers.
    pub fn len(&self) -> usize {
        match &self.layout {
            Layout::Sectors(n) => *n,
            Layout::Directions(d) => d.len(),
        }
    }

    /// Whether there are no buffers.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn buffer_of(&self, f: &[f64]) -> Option<usize> {
        match &self.layout {
            Layout::Sectors(n) => {
                // Angle from the second objective's axis, as the reference code measures it.
                let norm = (f[0] * f[0] + f[1] * f[1]).sqrt();
                let theta = (f[1] / norm).clamp(-1.0, 1.0).acos();
                let id = (theta / (std::f64::consts::FRAC_PI_2 / *n as f64)).floor();
                (id >= 0.0 && (id as usize) < *n).then_some(id as usize)
            }
            Layout::Directions(dirs) => {
                let dot = |d: &Vec<f64>| d.iter().zip(f).map(|(a, b)| a * b).sum::<f64>();
                (0..dirs.len()).max_by(|&a, &b| dot(&dirs[a]).total_cmp(&dot(&dirs[b])))
            }
        }
    }

    /// Rebuilds the population from `candidates` (old population first, then offspring): returns the
    /// indices of the kept candidates, buffer by buffer, farthest first.
    pub fn select<P: AsRef<[f64]>>(&self, candidates: &[P]) -> Vec<usize> {
        let mut buffers: Vec<Vec<(f64, usize)>> = vec![Vec::new(); self.len()];
        for (i, c) in candidates.iter().enumerate() {
            let f: Vec<f64> = c.as_ref().iter().zip(&self.origin).map(|(x, o)| x - o).collect();
            if f.iter().any(|&v| v.is_nan() || v < 1e-7) {
                continue; // at or behind the origin in some objective: no direction to speak of
            }
            let Some(b) = self.buffer_of(&f) else {
                continue;
            };
            let norm = f.iter().map(|v| v * v).sum::<f64>().sqrt();
            let buf = &mut buffers[b];
            let at = buf.iter().position(|&(n, _)| n < norm).unwrap_or(buf.len());
            if at < self.per_buffer {
                buf.insert(at, (norm, i));
                buf.truncate(self.per_buffer);
            }
        }
        buffers.into_iter().flatten().map(|(_, i)| i).collect()
    }
}

/// All weight vectors with m non-negative components that are multiples of `1/steps` and sum to 1.
pub fn simplex_grid(m: usize, steps: usize) -> Vec<Vec<f64>> {
    fn rec(m: usize, left: usize, steps: usize, prefix: &mut Vec<f64>, out: &mut Vec<Vec<f64>>) {
        if m == 1 {
            prefix.push(left as f64 / steps as f64);
            out.push(prefix.clone());
            prefix.pop();
            return;
        }
        for k in 0..=left {
            prefix.push(k as f64 / steps as f64);
            rec(m - 1, left - k, steps, prefix, out);
            prefix.pop();
        }
    }
    let mut out = Vec::new();
    rec(m, steps, steps, &mut Vec::new(), &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_sizes() {
        assert_eq!(Buffers::new(2, 100, 2, vec![0.0; 2]).len(), 100);
        assert_eq!(Buffers::new(3, 20, 2, vec![0.0; 3]).len(), 210);
        assert_eq!(simplex_grid(3, 4).len(), 15);
        assert!(simplex_grid(3, 4).iter().all(|w| (w.iter().sum::<f64>() - 1.0).abs() < 1e-12));
    }

    #[test]
    fn each_buffer_keeps_its_farthest_points() {
        let b = Buffers::new(2, 4, 2, vec![0.0, 0.0]);
        // Four points along one direction (45°) and one elsewhere, plus one behind the origin.
        let c = [[1.0, 1.0], [3.0, 3.0], [2.0, 2.0], [0.5, 0.5], [5.0, 0.1], [-1.0, 2.0]];
        let kept = b.select(&c);
        assert!(kept.contains(&1) && kept.contains(&2) && kept.contains(&4));
        assert!(!kept.contains(&0) && !kept.contains(&3) && !kept.contains(&5));
        assert_eq!(kept.len(), 3);
    }

    #[test]
    fn three_objective_points_go_to_the_nearest_direction() {
        let b = Buffers::new(3, 3, 1, vec![0.0; 3]);
        let kept = b.select(&[[1.0, 0.01, 0.01], [2.0, 0.02, 0.02], [0.01, 0.01, 1.0]]);
        assert_eq!(kept.len(), 2);
        assert!(kept.contains(&1) && kept.contains(&2));
    }
}
