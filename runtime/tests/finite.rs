//! Never a non-finite action (FORMAT.md §10): for any valid file — all values finite, however large
//! — and any finite observation, however extreme, `act` gives a finite action or
//! `Error::NonFiniteAction`, leaving the caller's buffer as it was, in both modes.

use pgmorl_format::synthetic::SplitMix64;
use pgmorl_format::*;
use pgmorl_runtime::{Error, Runtime};
use proptest::prelude::*;

fn layer(width: u16, activation: Activation) -> Layer {
    Layer { width, activation }
}

/// A value from a palette of ordinary and extreme finite floats.
fn value(rng: &mut SplitMix64, ordinary: f32) -> f32 {
    match rng.next_u64() % 10 {
        0 => f32::MAX,
        1 => -f32::MAX,
        2 => 1e30,
        3 => -1e19,
        4 => 1e-40, // subnormal
        5 => 0.0,
        _ => ordinary,
    }
}

fn extreme_file(seed: u64, activation: Activation) -> AlignedBytes {
    let mut rng = SplitMix64::new(seed);
    let arch = Architecture::new(3, &[layer(5, activation), layer(2, Activation::Identity)]).unwrap();
    let mut anchors = Vec::new();
    for k in 0..3 {
        let ordinary = rng.uniform(-1.0, 1.0);
        let extreme = !seed.is_multiple_of(4); // a quarter of the files keep ordinary parameters
        anchors.push(AnchorData {
            objectives: vec![k as f32, 2.0 - k as f32],
            weight: vec![0.5, 0.5],
            obs_mean: (0..3).map(|_| if extreme { value(&mut rng, 0.1) } else { 0.1 }).collect(),
            obs_inv_std: (0..3).map(|_| if extreme { value(&mut rng, 1.0).abs() } else { 1.0 }).collect(),
            params: (0..arch.param_count())
                .map(|_| {
                    let o = rng.uniform(-1.0, 1.0);
                    if extreme { value(&mut rng, o) } else { ordinary * o }
                })
                .collect(),
        });
    }
    let mut spec = FileSpec::new("extreme", &["a", "b"], arch);
    spec.action_clip = rng.next_u64().is_multiple_of(2);
    let (lo, hi) = [(-1.0, 1.0), (-f32::MAX, f32::MAX), (-3e38, 1e38), (5.0, 5.0)][(rng.next_u64() % 4) as usize];
    spec.action_low = vec![lo; 2];
    spec.action_high = vec![hi; 2];
    AlignedBytes::new(&encode(&spec, &[FamilyData { anchors, simplices: vec![vec![0, 1], vec![1, 2]] }]).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn act_never_returns_a_non_finite_action(seed in any::<u64>(), relu in any::<bool>(), w in 0u8..=10) {
        let bytes = extreme_file(seed, if relu { Activation::Relu } else { Activation::Tanh });
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let mut cache = vec![0.0; file.record_len()];
        let mut streamed = Runtime::<8>::streamed(file).unwrap();
        let mut cached = Runtime::<8>::cached(file, &mut cache).unwrap();
        let pref = [w as f32 / 10.0, 1.0 - w as f32 / 10.0];
        streamed.set_preference(&pref).unwrap();
        cached.set_preference(&pref).unwrap();
        let observations = [
            [0.3f32, -0.2, 1.0],
            [f32::MAX, -f32::MAX, 0.0], // a glitching sensor
            [3.4e38, 3.4e38, -3.4e38],
            [1e-40, -1e20, 1e20],
        ];
        for obs in observations {
            for rt in [&mut streamed, &mut cached] {
                let mut action = [7.0f32, -7.0];
                match rt.act(&obs, &mut action) {
                    Ok(()) => prop_assert!(action.iter().all(|a| a.is_finite()), "{obs:?}: {action:?}"),
                    Err(Error::NonFiniteAction { index }) => {
                        prop_assert!(index < 2);
                        prop_assert_eq!(action, [7.0, -7.0], "the buffer must keep the safe action");
                    }
                    Err(e) => prop_assert!(false, "unexpected error {e:?}"),
                }
            }
        }
    }
}

/// Parameters that overflow for an ordinary observation: the error, not an infinite torque.
#[test]
fn an_overflowing_policy_is_an_error_and_keeps_the_safe_action() {
    let arch = Architecture::new(2, &[layer(2, Activation::Identity), layer(1, Activation::Identity)]).unwrap();
    let anchor = |p: f32| AnchorData {
        objectives: vec![1.0, 1.0],
        weight: vec![0.5, 0.5],
        obs_mean: vec![0.0; 2],
        obs_inv_std: vec![1.0; 2],
        params: vec![p; arch.param_count()],
    };
    let mut spec = FileSpec::new("overflow", &["a", "b"], arch);
    spec.action_clip = false;
    let bytes =
        AlignedBytes::new(&encode(&spec, &[FamilyData { anchors: vec![anchor(3e38)], simplices: vec![] }]).unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut cache = vec![0.0; file.record_len()];
    let mut streamed = Runtime::<8>::streamed(file).unwrap();
    let mut cached = Runtime::<8>::cached(file, &mut cache).unwrap();
    for rt in [&mut streamed, &mut cached] {
        let mut action = [0.25];
        assert_eq!(rt.act(&[1.0, 1.0], &mut action), Err(Error::NonFiniteAction { index: 0 }));
        assert_eq!(action, [0.25]);
        // Zero input: W·0 + b = 3e38 (finite) then 3e38·0 + 3e38·... overflows in the second layer.
        assert!(rt.act(&[0.0, 0.0], &mut action).is_err());
        assert_eq!(action, [0.25]);
    }
    // A feature the policy ignores (σ⁻¹ = 0) with an observation that overflows `o − μ` contributes 0.
    let mut quiet = anchor(0.5);
    quiet.obs_mean = vec![-3e38, 0.0];
    quiet.obs_inv_std = vec![0.0, 1.0];
    let bytes = AlignedBytes::new(&encode(&spec, &[FamilyData { anchors: vec![quiet], simplices: vec![] }]).unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<8>::streamed(file).unwrap();
    let (mut a, mut b) = ([0.0], [0.0]);
    rt.act(&[3e38, 1.0], &mut a).unwrap();
    rt.act(&[0.0, 1.0], &mut b).unwrap();
    assert_eq!(a, b);
}
