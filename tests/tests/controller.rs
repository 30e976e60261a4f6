//! Host-simulated controllers: a family file, loaded by the runtime, drives a simulated robot.
//!
//! Synthetic files (random policies of the right shape) check the plumbing a deployed controller
//! relies on for every robot — shapes, bounds, preference switches in the middle of an episode,
//! determinism; the trained Hopper file the firmware embeds checks that the robot achieves what the
//! file predicts.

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

/// Mean returns of `k` full episodes of `rt` at its current point (reset seeds `seed + e`).
fn mean_returns(env: &mut dyn MoEnv, rt: &mut Runtime<'_, '_, 376>, k: u64, seed: u64) -> Vec<f64> {
    let spec = env.spec().clone();
    let mut total = vec![0.0f64; spec.num_objectives];
    let mut action = vec![0.0f32; spec.act_dim];
    for e in 0..k {
        let mut obs = env.reset(seed + e);
        for _ in 0..spec.horizon {
            rt.act(&obs, &mut action).unwrap();
            let step = env.step(&action).unwrap();
            for (t, r) in total.iter_mut().zip(&step.rewards) {
                *t += f64::from(*r);
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    total.iter().map(|t| t / k as f64).collect()
}

fn relative_error(achieved: &[f64], predicted: &[f32]) -> f64 {
    let diff: f64 = achieved.iter().zip(predicted).map(|(a, &p)| (a - f64::from(p)).powi(2)).sum();
    let norm: f64 = predicted.iter().map(|&p| f64::from(p).powi(2)).sum();
    (diff / norm).sqrt()
}

/// The trained file the firmware embeds (`firmware-example/families/hopper.pgmf`, made by
/// `scripts/firmware-family`: `pgmorl train` on Hopper, `pgmorl analyze`, `pgmorl export RUN`, every
/// anchor's objectives the mean of 30 evaluation episodes) keeps its promise on the simulated Hopper:
/// at the ray through each anchor and through the midpoint of each segment, the objectives achieved
/// over 5 episodes (other seeds than the export's) are within 5 % (Euclidean, relative) of what the
/// file predicts there (measured with the committed file, trained with MuJoCo's contacts and
/// exported with `--max-spread 3`, session 14's physics: 0.01–1.46 % over its 37 preferences, 20
/// anchors and 17 segments (session 12's file: 0.39–1.80 % over 7);
/// with every anchor kept, one that falls now and then missed by 7.7 %; `pgmorl
/// verify` prints the same kind of table for any file). A preference switch in the
/// middle of an episode moves the controller to the other end of the front without a fault.
#[test]
fn a_trained_file_keeps_its_promise_on_the_simulated_hopper() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware-example/families/hopper.pgmf");
    let bytes = AlignedBytes::read(path).unwrap();
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut env = pgmorl_envs::make("hopper").unwrap();
    assert_eq!((file.obs_dim(), file.act_dim()), (env.spec().obs_dim, env.spec().act_dim));
    let mut rt = Runtime::<376>::streamed(file).unwrap();
    let scaled = |f: &[f32]| -> Vec<f32> {
        f.iter().zip(file.reference_point()).zip(file.objective_scale()).map(|((f, r), s)| (f - r) / s).collect()
    };
    // Preferences: the ray through every anchor, and through the midpoint of every segment.
    let mut preferences: Vec<Vec<f32>> =
        (0..file.num_anchors()).map(|a| scaled(file.anchor(a).unwrap().objectives)).collect();
    for family in file.families() {
        for s in 0..family.num_simplices() {
            let v = family.simplex(s).unwrap();
            let (a, b) =
                (family.anchor(v.vertices()[0] as usize).unwrap(), family.anchor(v.vertices()[1] as usize).unwrap());
            let mid: Vec<f32> = a.objectives.iter().zip(b.objectives).map(|(x, y)| 0.5 * (x + y)).collect();
            preferences.push(scaled(&mid));
        }
    }
    assert!(preferences.len() >= 4, "the trained file should have several anchors and segments");
    for w in &preferences {
        let predicted = rt.set_preference(w).unwrap().objectives.to_vec();
        let achieved = mean_returns(env.as_mut(), &mut rt, 5, 1000);
        let error = relative_error(&achieved, &predicted);
        eprintln!("preference {w:?}: {:.2} % off the prediction", 100.0 * error);
        assert!(
            error < 0.05,
            "preference {w:?}: achieved {achieved:?}, predicted {predicted:?} ({:.2} %)",
            100.0 * error
        );
    }
    // A switch from the speed end to the height end of the front halfway through an episode.
    let speed = scaled(file.anchor(file.num_anchors() - 1).unwrap().objectives);
    let height = scaled(file.anchor(0).unwrap().objectives);
    let first = rt.set_preference(&speed).unwrap().clone();
    let mut obs = env.reset(7);
    let mut action = vec![0.0f32; env.spec().act_dim];
    for t in 0..env.spec().horizon {
        if t == env.spec().horizon / 2 {
            let second = rt.set_preference(&height).unwrap();
            assert_ne!(second.anchors, first.anchors, "the switch must move the controller");
        }
        rt.act(&obs, &mut action).unwrap();
        assert!(action.iter().all(|a| a.is_finite() && (-1.0..=1.0).contains(a)), "{action:?}");
        let step = env.step(&action).unwrap();
        obs = step.obs;
        if step.terminated || step.truncated {
            break;
        }
    }
}
