//! Benchmark: hypervolume (2-D and 3-D sweeps against the former slicing method) and whole greedy
//! task selections (Algorithm 3) at the sizes of PGMORL runs, on seeded random non-dominated sets.
//!
//! `cargo run --release -p pgmorl-trainer --bin select-bench`

use std::time::Instant;

use pgmorl_trainer::metrics::{self, MetricsError};
use pgmorl_trainer::select::{self, Candidate};

/// SplitMix64 in [0, 1): the same sets on every run.
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` points on the positive orthant of a sphere (so mutually non-dominated), objectives scaled to
/// the thousands as in the MuJoCo problems.
fn front(s: &mut Stream, m: usize, n: usize) -> Vec<Vec<f64>> {
    let scale = [3000.0, 2500.0, 4000.0];
    (0..n)
        .map(|_| {
            let d: Vec<f64> = (0..m).map(|_| s.next() + 1e-3).collect();
            let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            d.iter().enumerate().map(|(j, v)| scale[j % 3] * v / norm).collect()
        })
        .collect()
}

/// Median and minimum of `runs` timings of `f`, in µs per call of `calls` calls each.
fn time(
    runs: usize,
    calls: usize,
    mut f: impl FnMut() -> Result<f64, MetricsError>,
) -> Result<(f64, f64), MetricsError> {
    let mut t = Vec::with_capacity(runs);
    let mut sink = 0.0;
    for _ in 0..runs {
        let start = Instant::now();
        for _ in 0..calls {
            sink += f()?;
        }
        t.push(start.elapsed().as_secs_f64() * 1e6 / calls as f64);
    }
    t.sort_by(f64::total_cmp);
    // Keeps the calls from being optimised away.
    std::hint::black_box(sink);
    Ok((t[runs / 2], t[0]))
}

/// Candidates as the loop makes them: `members` population members (archive points), each with
/// `weights` predictions a step away in random directions, some of them dominated.
fn candidates(s: &mut Stream, archive: &[Vec<f64>], members: usize, weights: usize) -> Vec<Candidate> {
    let mut out = Vec::with_capacity(members * weights);
    for i in 0..members {
        let base = &archive[(i * 7919) % archive.len()];
        for _ in 0..weights {
            let predicted = base.iter().map(|v| v + 150.0 * s.next() - 40.0).collect();
            out.push(Candidate { policy: i, weight: vec![1.0 / base.len() as f64; base.len()], predicted });
        }
    }
    out
}

fn main() -> Result<(), MetricsError> {
    let mut s = Stream(2020);
    println!("hypervolume, µs per call (median / min)");
    for (m, n, runs, calls) in [(2, 500, 31, 200), (3, 200, 31, 50), (3, 500, 31, 20)] {
        let pts = front(&mut s, m, n);
        let reference = vec![0.0; m];
        let (med, min) = time(runs, calls, || metrics::hypervolume(&pts, &reference))?;
        let slicing_runs = if m == 3 { 3 } else { runs };
        let slicing_calls = if m == 3 { 1 } else { calls / 10 };
        let (smed, smin) = time(slicing_runs, slicing_calls, || Ok(metrics::hypervolume_by_slicing(&pts, &reference)))?;
        let (fast, slow) = (metrics::hypervolume(&pts, &reference)?, metrics::hypervolume_by_slicing(&pts, &reference));
        println!(
            "  {m}-D, {n} points: sweep {med:.1} / {min:.1}, slicing {smed:.1} / {smin:.1} ({:.0}x); relative difference {:.1e}",
            smed / med,
            ((fast - slow) / slow).abs()
        );
    }
    println!("greedy selection, ms per whole selection (median / min)");
    for (name, m, archive_size, members, picks, weight) in
        [("hopper-3obj", 3, 500, 400, 15, 0.0), ("hopper-3obj", 3, 500, 400, 15, 1.0), ("2-D", 2, 300, 200, 6, 1.0)]
    {
        let archive = front(&mut s, m, archive_size);
        let cands = candidates(&mut s, &archive, members, 7);
        let reference = vec![0.0; m];
        let (med, min) = time(5, 1, || {
            let chosen = select::greedy(picks, &cands, &archive, &reference, weight)?;
            Ok(chosen.len() as f64)
        })?;
        println!(
            "  {name}: {picks} of {} candidates, archive {archive_size}, sparsity weight {weight}: {:.1} / {:.1}",
            cands.len(),
            med / 1e3,
            min / 1e3
        );
    }
    Ok(())
}
