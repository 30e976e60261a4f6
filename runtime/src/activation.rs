//! Activations. `tanh` is a rational approximation shared by host and target, so both compute the
//! same actions bit for bit.

use pgmorl_format::Activation;

/// Past this magnitude tanh rounds to ±1 in f32.
const CLAMP: f32 = 7.905_311;

/// `tanh(x)` as the odd 13/6 rational minimax approximation used by Eigen, XLA and MLAS; its
/// maximum absolute error against the exact tanh is below 1e-6 over all finite f32 (tested in
/// `tests::tanh_error_bound` over a dense grid). About 15 multiply-adds and one division, against
/// ~120 instructions for `libm::tanhf` on a Cortex-M4F.
///
/// ```
/// assert!((pgmorl_runtime::activation::tanh(0.5) - 0.5f32.tanh()).abs() < 1e-6);
/// ```
// The coefficients are kept as published, digit for digit, so they can be checked against the source.
#[allow(clippy::excessive_precision)]
#[inline]
pub fn tanh(x: f32) -> f32 {
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = -2.760_768_477_423_55e-16_f32;
    p = p * x2 + 2.000_187_904_824_77e-13;
    p = p * x2 - 8.604_671_522_137_35e-11;
    p = p * x2 + 5.122_297_090_371_14e-8;
    p = p * x2 + 1.485_722_357_179_79e-5;
    p = p * x2 + 6.372_619_288_754_36e-4;
    p = p * x2 + 4.893_524_558_917_86e-3;
    let mut q = 1.198_258_394_667_02e-6_f32;
    q = q * x2 + 1.185_347_056_866_54e-4;
    q = q * x2 + 2.268_434_632_439_00e-3;
    q = q * x2 + 4.893_525_185_543_85e-3;
    (x * p / q).clamp(-1.0, 1.0)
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
    fn tanh_error_bound() {
        // Dense grid over the interesting range plus the saturated tails; exact reference in f64.
        let mut worst = 0.0f64;
        let mut x = -10.0f32;
        while x <= 10.0 {
            let err = (tanh(x) as f64 - libm::tanh(x as f64)).abs();
            worst = worst.max(err);
            x += 1.0 / 4096.0;
        }
        for x in [0.0, 1e-30, -1e-30, 1e-7, 20.0, -20.0, f32::MAX, f32::MIN] {
            worst = worst.max((tanh(x) as f64 - libm::tanh(x as f64)).abs());
        }
        assert!(worst < 1e-6, "max abs error {worst}");
    }

    #[test]
    fn tanh_is_odd_and_bounded() {
        for i in 0..1000 {
            let x = i as f32 * 0.013;
            assert_eq!(tanh(-x), -tanh(x));
            assert!(tanh(x).abs() <= 1.0);
        }
        assert_eq!(tanh(f32::INFINITY), 1.0);
    }
}
