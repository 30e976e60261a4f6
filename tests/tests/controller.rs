//! Host-simulated controllers: a family file, loaded by the runtime, drives a simulated robot.
//!
//! Until the trainer exists the files are synthetic (random policies of the right shape), so these
//! tests check the plumbing a deployed controller relies on — shapes, bounds, preference switches in
//! the middle of an episode, determinism — not how well the robot walks.

use pgmorl_envs::MoEnv;
use pgmorl_format::synthetic::Synthetic;
use pgmorl_format::{AlignedBytes, Architecture, FamilyFile};
use pgmorl_runtime::Runtime;

/// A synthetic policy set shaped for `env`: its observation and action sizes, its objectives.
fn file_for(env: &dyn MoEnv) -> AlignedBytes {
    let spec = env.spec();
    let s = Synthetic {
        env: spec.name,
        num_objectives: spec.num_objectives.min(3),
        architecture: Architecture::tanh_mlp(spec.obs_dim as u16, &[64, 64], spec.act_dim as u16).unwrap(),
        families: 2,
        anchors_per_family: 3,
        seed: 9,
    };
    AlignedBytes::new(&s.encode().unwrap())
}

/// Runs one episode of at most `steps` control steps with `rt` in control, switching preference
/// halfway; `shadow` (if any) sees the same observations and must propose the same actions. Returns
/// the summed reward vector and the number of steps taken.
fn episode(
    env: &mut dyn MoEnv,
    rt: &mut Runtime<'_, '_, 376>,
    mut shadow: Option<&mut Runtime<'_, '_, 376>>,
    seed: u64,
    steps: usize,
) -> (Vec<f64>, usize) {
    let spec = env.spec().clone();
    let m = rt.file().num_objectives();
    let mut obs = env.reset(seed);
    let mut action = vec![0.0f32; spec.act_dim];
    let mut other = vec![0.0f32; spec.act_dim];
    let mut total = vec![0.0f64; spec.num_objectives];
    let mut w = vec![1.0f32; m];
    w[0] = 4.0;
    for t in 0..steps {
        if t == 0 || t == steps / 2 {
            if t > 0 {
                w.reverse();
            }
            rt.set_preference(&w).unwrap();
            if let Some(s) = shadow.as_deref_mut() {
                s.set_preference(&w).unwrap();
            }
        }
        rt.act(&obs, &mut action).unwrap();
        assert!(action.iter().all(|a| a.is_finite() && (-1.0..=1.0).contains(a)), "action out of bounds: {action:?}");
        if let Some(s) = shadow.as_deref_mut() {
            s.act(&obs, &mut other).unwrap();
            for (a, b) in action.iter().zip(&other) {
                assert!((a - b).abs() <= 1e-5, "{}: modes disagree at step {t}: {action:?} vs {other:?}", spec.name);
            }
        }
        let step = env.step(&action).unwrap();
        assert!(step.obs.iter().all(|o| o.is_finite()), "non-finite observation at step {t}");
        for (s, r) in total.iter_mut().zip(&step.rewards) {
            *s += *r as f64;
        }
        obs = step.obs;
        if step.terminated || step.truncated {
            return (total, t + 1);
        }
    }
    (total, steps)
}

#[test]
fn the_runtime_drives_every_environment_from_a_family_file() {
    for name in pgmorl_envs::NAMES {
        let Ok(mut env) = pgmorl_envs::make(name) else { panic!("environment {name} does not build") };
        let bytes = file_for(env.as_ref());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        assert_eq!((file.obs_dim(), file.act_dim()), (env.spec().obs_dim, env.spec().act_dim));
        let mut cache = vec![0.0; file.record_len()];
        let mut streamed = Runtime::<376>::streamed(file).unwrap();
        let mut cached = Runtime::<376>::cached(file, &mut cache).unwrap();
        // The streamed controller drives; the cached one shadows it on the same observations.
        let (_, n) = episode(env.as_mut(), &mut streamed, Some(&mut cached), 1, 200);
        assert!(n > 0, "{name}: no step taken");
    }
}

#[test]
fn a_controlled_episode_is_deterministic() {
    let mut env = pgmorl_envs::make("hopper").unwrap();
    let bytes = file_for(env.as_ref());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<376>::streamed(file).unwrap();
    let first = episode(env.as_mut(), &mut rt, None, 5, 300);
    let second = episode(env.as_mut(), &mut rt, None, 5, 300);
    assert_eq!(first, second);
}
