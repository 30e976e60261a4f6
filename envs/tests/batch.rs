//! The batch stepper gives the same trajectories whatever the thread count.

use pgmorl_envs::{BatchEnv, EnvError, make};

fn actions(t: usize, n: usize, act: usize) -> Vec<f32> {
    (0..n * act).map(|k| ((t * 31 + k * 7) as f32 * 0.37).sin()).collect()
}

fn trace(name: &str, n: usize, threads: usize, steps: usize) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| {
        let mut b = BatchEnv::new(name, n).unwrap_or_else(|e| panic!("{e}"));
        let act = b.spec().act_dim;
        let mut out: Vec<u32> = b.reset(11).concat().iter().map(|v| v.to_bits()).collect();
        for t in 0..steps {
            for s in b.step_autoreset(&actions(t, n, act)).unwrap_or_else(|e| panic!("{e}")) {
                out.extend(s.step.obs.iter().chain(&s.step.rewards).map(|v| v.to_bits()));
                if let Some(o) = s.reset_obs {
                    out.extend(o.iter().map(|v| v.to_bits()));
                }
            }
        }
        out
    })
}

#[test]
fn batch_is_independent_of_thread_count() {
    for name in ["hopper", "swimmer"] {
        let one = trace(name, 5, 1, 150);
        assert_eq!(one, trace(name, 5, 2, 150), "{name}");
        assert_eq!(one, trace(name, 5, 3, 150), "{name}");
    }
}

#[test]
fn batch_matches_single_envs_and_rejects_bad_actions() {
    let mut b = BatchEnv::new("walker2d", 3).unwrap_or_else(|e| panic!("{e}"));
    let obs = b.reset(4);
    let act = b.spec().act_dim;
    let a = actions(0, 3, act);
    let steps = b.step(&a).unwrap_or_else(|e| panic!("{e}"));
    for i in 0..3 {
        let mut e = make("walker2d").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(e.reset(pgmorl_envs::episode_seed(4, i, 0)), obs[i]);
        assert_eq!(e.step(&a[i * act..(i + 1) * act]).unwrap_or_else(|e| panic!("{e}")), steps[i]);
    }
    assert!(matches!(b.step(&a[1..]), Err(EnvError::ActionDim { .. })));
    let mut bad = a.clone();
    bad[act + 1] = f32::INFINITY;
    assert!(matches!(b.step(&bad), Err(EnvError::NonFiniteAction { .. })));
    assert!(BatchEnv::new("no-such-env", 2).is_err());
}
