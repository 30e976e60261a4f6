//! The activation's stated properties, over every f32 it can see: after the clamp the input lies in
//! `[-7.905311, 7.905311]`, and the function is exactly odd (negating the input negates every
//! intermediate exactly), so `[0, 7.905311]` covers all inputs. Every one of its ~126 million floats
//! from 2⁻¹² up is checked; below, where tanh(x) ≈ x and the error is about 1e-6·x < 3e-10, every
//! 61st float (and the smallest ones) is, to keep the test a few seconds long.

use pgmorl_runtime::activation::tanh;

/// Largest input the clamp lets through (see `activation::CLAMP`).
const CLAMP: f32 = 7.905_311;

#[derive(Debug, Default, Clone, Copy)]
struct Worst {
    error: f64,
    at: f32,
    above_one: u64,
    negative: u64,
}

fn scan(bits: core::ops::Range<u32>, stride: usize) -> Worst {
    let mut w = Worst::default();
    for b in bits.step_by(stride) {
        let x = f32::from_bits(b);
        let y = tanh(x);
        // glibc's f64 tanh (within an ulp of f64, ~1e-16) is the reference: fast enough for 1e9 calls.
        let err = (f64::from(y) - f64::from(x).tanh()).abs();
        if err > w.error {
            w.error = err;
            w.at = x;
        }
        w.above_one += u64::from(y > 1.0);
        w.negative += u64::from(y < 0.0);
    }
    w
}

#[test]
fn every_float_in_range_is_within_1e6_and_bounded_by_one() {
    let dense_from = (1.0f32 / 4096.0).to_bits();
    let end = CLAMP.to_bits() + 1;
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()) as u32;
    let step = (end - dense_from).div_ceil(threads);
    let parts: Vec<Worst> = std::thread::scope(|s| {
        let mut handles: Vec<_> = (0..threads)
            .map(|t| s.spawn(move || scan(dense_from + t * step..(dense_from + (t + 1) * step).min(end), 1)))
            .collect();
        handles.push(s.spawn(move || scan(0..dense_from, 61)));
        handles.push(s.spawn(move || scan(0..1 << 16, 1)));
        handles.into_iter().map(|h| h.join().expect("scan thread")).collect()
    });
    let worst = parts.iter().fold(Worst::default(), |a, p| Worst {
        error: a.error.max(p.error),
        at: if p.error > a.error { p.at } else { a.at },
        above_one: a.above_one + p.above_one,
        negative: a.negative + p.negative,
    });
    assert!(worst.error < 1e-6, "max abs error {} at x = {}", worst.error, worst.at);
    assert_eq!(worst.above_one, 0, "values above 1");
    assert_eq!(worst.negative, 0, "negative values for non-negative inputs");
    // The documented figure (activation.rs) is this maximum, rounded.
    assert!(worst.error > 5.0e-7 && worst.error < 5.5e-7, "documented maximum error is stale: {}", worst.error);
}

#[test]
fn odd_exactly() {
    let mut x = 0.0f32;
    while x < 9.0 {
        assert_eq!(tanh(-x).to_bits(), (-tanh(x)).to_bits(), "x = {x}");
        x += 0.000_37;
    }
}
