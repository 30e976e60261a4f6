//! Activations. `tanh` is a rational approximation shared by host and target, so both compute the
//! same actions bit for bit.

use pgmorl_format::Activation;

/// Inputs are clamped to ±CLAMP, where the approximation has reached tanh within its error bound.
const CLAMP: f32 = 7.905_311;

/// `tanh(x)` as an odd rational minimax approximation, `x·P(x²)/Q(x²)` with `P` of degree 4 and a
/// monic `Q` of degree 3, on inputs clamped to ±7.905311. Its maximum absolute error against the exact
/// tanh is 5.4e-7 (< 1e-6), and its value never exceeds 1 in magnitude, both checked over every f32
/// in `[2⁻¹², 7.905311]` and a sample below (`runtime/tests/tanh.rs`; the function is exactly odd,
/// and constant past the clamp). One clamp, 11 multiply-adds and one division: 28 instructions per
/// value on a Cortex-M4F, against ~120 for `libm::tanhf` and 42 for the 13/6 approximation of Eigen.
///
/// The coefficients were fitted by a linearised (Loeb–Lawson) minimax iteration in f64, scaled so
/// that `Q` is monic, rounded to f32 (`runtime/tools/fit_tanh.py` reproduces them);
/// `runtime/tests/tanh.rs` checks the rounded ones.
///
/// ```
/// assert!((pgmorl_runtime::activation::tanh(0.5) - 0.5f32.tanh()).abs() < 1e-6);
/// ```
#[inline]
pub fn tanh(x: f32) -> f32 {
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = -3.123_152_4e-5_f32;
    p = p * x2 + 3.639_199_2e-2;
    p = p * x2 + 1.371_253_6e1;
    p = p * x2 + 6.470_813e2;
    p = p * x2 + 5.091_821e3;
    let mut q = x2 + 1.162_664_26e2;
    q = q * x2 + 2.344_340_6e3;
    q = q * x2 + 5.091_825e3;
    x * p / q
}

/// Applies an activation in place.
#[inline]
pub fn apply(activation: Activation, values: &mut [f32]) {
    match activation {
        Activation::Identity => {}
        Activation::Tanh => values.iter_mut().for_each(|v| *v = tanh(*v)),
        Activation::Relu => values.iter_mut().for_each(|v| *v = v.max(0.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_error_bound_outside_the_clamp() {
        // Every f32 inside the clamp is checked in tests/tanh.rs; past it the value is tanh(CLAMP).
        for x in [CLAMP, 8.0, 20.0, 1e30, f32::MAX, f32::INFINITY] {
            for x in [x, -x] {
                let err = (tanh(x) as f64 - libm::tanh(x as f64)).abs();
                assert!(err < 1e-6, "tanh({x}) = {}, error {err}", tanh(x));
            }
        }
        assert!(tanh(f32::NAN).is_nan());
    }

    #[test]
    fn tanh_is_odd_and_bounded() {
        for i in 0..1000 {
            let x = i as f32 * 0.013;
            assert_eq!(tanh(-x), -tanh(x));
            assert!(tanh(x).abs() <= 1.0);
        }
    }
}
