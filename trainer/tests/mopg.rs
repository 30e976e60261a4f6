//! MOPG end to end on the cheap point-mass problem and on Hopper.

use pgmorl_envs::MoEnv;
use pgmorl_trainer::mopg::{self, MopgConfig};
use pgmorl_trainer::testing::PointMass;
use pgmorl_trainer::{Policy, Weight};

/// A small, fast configuration: 2 × 100 steps per iteration (4 episodes of 50 steps), the loop's
/// own settings for the point-mass problem.
fn small() -> MopgConfig {
    pgmorl_trainer::evolution::TrainConfig::for_env("point-mass").mopg
}

fn point_mass_policy(config: &MopgConfig, seed: u64) -> Policy {
    config.new_policy(PointMass::new().spec(), seed).unwrap()
}

#[test]
fn gradients_are_finite_and_non_zero() {
    let config = small();
    let mut policy = point_mass_policy(&config, 1);
    let w = Weight::new(&[0.5, 0.5]).unwrap();
    let g = mopg::gradient_norm_of_one_update(&mut policy, &w, &config, &PointMass::boxed, 3).unwrap();
    assert!(g.is_finite() && g > 0.0, "gradient norm {g}");
    assert!(policy.flat_params().unwrap().iter().all(|v| v.is_finite()));
}

#[test]
fn weight_one_zero_learns_objective_zero_then_zero_one_moves_to_objective_one() {
    let config = small();
    let mut policy = point_mass_policy(&config, 2);
    let random = mopg::evaluate(&policy, &PointMass::boxed, 1, 9).unwrap();
    let report = mopg::run(&mut policy, &Weight::new(&[1.0, 0.0]).unwrap(), 30, &config, 9, &PointMass::boxed).unwrap();
    assert_eq!(report.objectives_before, random);
    let after_x = report.objectives_after.clone();
    // A policy pushing +x at full force earns about 45 over 50 steps.
    assert!(after_x[0] > random[0] + 15.0 && after_x[0] > 30.0, "x-speed {random:?} → {after_x:?}");

    // The second task continues from the same policy, critic and normalisers.
    let critic = policy.flat_critic().unwrap();
    let iteration = policy.meta().iteration;
    let mut task = mopg::Task { policy, weight: Weight::new(&[0.0, 1.0]).unwrap() };
    assert_eq!(task.policy.flat_critic().unwrap(), critic);
    let report = task.run(30, &config, 10, &PointMass::boxed).unwrap();
    eprintln!("ω = (1, 0): {random:?} → {after_x:?}; ω = (0, 1): → {:?}", report.objectives_after);
    assert_eq!(report.iterations[0].iteration, iteration, "the global iteration index continues");
    let (before, after) = (&report.objectives_before, &report.objectives_after);
    assert!(after[1] > before[1] + 10.0 && after[1] > after[0], "y-speed {before:?} → {after:?}");
    assert!(after[0] < before[0] - 10.0, "the force budget moves from x to y: {before:?} → {after:?}");
}

#[test]
fn the_same_seed_gives_the_same_policy() {
    let config = MopgConfig { num_steps: 50, epochs: 2, ..small() };
    let w = Weight::new(&[0.7, 0.3]).unwrap();
    let train = |seed| {
        let mut p = point_mass_policy(&config, seed);
        let r = mopg::run(&mut p, &w, 2, &config, seed, &PointMass::boxed).unwrap();
        (p.flat_params().unwrap(), p.record().unwrap(), r.objectives_after)
    };
    let (a, b, c) = (train(4), train(4), train(5));
    assert_eq!(a, b);
    assert_ne!(a.0, c.0);
}

#[test]
fn parallel_tasks_equal_sequential_tasks() {
    let config = MopgConfig { num_steps: 50, epochs: 2, ..small() };
    let tasks = || -> Vec<mopg::Task> {
        [[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]]
            .iter()
            .enumerate()
            .map(|(i, w)| mopg::Task { policy: point_mass_policy(&config, i as u64), weight: Weight::new(w).unwrap() })
            .collect()
    };
    let seeds = [11, 12, 13];
    let mut parallel = tasks();
    let reports = mopg::run_parallel(&mut parallel, 2, &config, &seeds, &PointMass::boxed);
    let mut sequential = tasks();
    for ((task, seed), report) in sequential.iter_mut().zip(seeds).zip(reports) {
        let expected = task.run(2, &config, seed, &PointMass::boxed).unwrap();
        assert_eq!(report.unwrap().objectives_after, expected.objectives_after);
    }
    for (p, s) in parallel.iter().zip(&sequential) {
        assert_eq!(p.policy.flat_params().unwrap(), s.policy.flat_params().unwrap());
    }
}

#[test]
fn a_trained_policy_round_trips_through_save_and_load() {
    let config = MopgConfig { num_steps: 50, epochs: 1, ..small() };
    let mut p = point_mass_policy(&config, 6);
    mopg::run(&mut p, &Weight::new(&[0.5, 0.5]).unwrap(), 1, &config, 6, &PointMass::boxed).unwrap();
    let dir = std::env::temp_dir().join(format!("pgmorl-trainer-it-{}", std::process::id()));
    p.save(&dir).unwrap();
    let q = Policy::load(&dir).unwrap();
    assert_eq!(p.flat_params().unwrap(), q.flat_params().unwrap());
    assert_eq!(p.meta(), q.meta());
    assert_eq!(p.record().unwrap(), q.record().unwrap());
    // A loaded policy keeps training identically to the original.
    let (mut p2, mut q2) = (p.clone(), q);
    let w = Weight::new(&[0.2, 0.8]).unwrap();
    mopg::run(&mut p2, &w, 1, &config, 7, &PointMass::boxed).unwrap();
    mopg::run(&mut q2, &w, 1, &config, 7, &PointMass::boxed).unwrap();
    assert_eq!(p2.flat_params().unwrap(), q2.flat_params().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn zero_iterations_change_nothing() {
    let config = small();
    let mut p = point_mass_policy(&config, 8);
    let (params, record) = (p.flat_params().unwrap(), p.record().unwrap());
    let r = mopg::run(&mut p, &Weight::new(&[0.5, 0.5]).unwrap(), 0, &config, 8, &PointMass::boxed).unwrap();
    assert_eq!(r.objectives_before, r.objectives_after);
    assert_eq!((p.flat_params().unwrap(), p.record().unwrap()), (params, record));
}

#[test]
fn mismatched_weight_is_a_typed_error() {
    let config = small();
    let mut p = point_mass_policy(&config, 1);
    let w = Weight::new(&[0.2, 0.3, 0.5]).unwrap();
    let err = mopg::run(&mut p, &w, 1, &config, 1, &PointMass::boxed).unwrap_err();
    assert!(matches!(err, pgmorl_trainer::TrainerError::Mismatch { .. }), "{err}");
    assert!(Weight::parse("0.5,x").is_err());
    assert!(Weight::new(&[0.0, 0.0]).is_err());
    assert!(Weight::new(&[-1.0, 2.0]).is_err());
}

/// Issue 5: on Hopper, a short run with ω = (1, 0) raises the speed objective well above the random
/// policy's (about 7 s in the test profile).
#[test]
fn hopper_speed_weight_raises_speed() {
    let make = || pgmorl_envs::make("hopper");
    let config = MopgConfig { num_steps: 512, ..MopgConfig::default() };
    let env = make().unwrap();
    let mut p = config.new_policy(env.spec(), 1).unwrap();
    let r = mopg::run(&mut p, &Weight::new(&[1.0, 0.0]).unwrap(), 20, &config, 1, &make).unwrap();
    let (before, after) = (&r.objectives_before, &r.objectives_after);
    eprintln!("hopper ω = (1, 0): {before:?} → {after:?}");
    assert!(after[0] > 2.0 * before[0] && after[0] > before[0] + 50.0, "speed {before:?} → {after:?}");
}
