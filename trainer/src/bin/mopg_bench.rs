//! Benchmark: env steps per second of whole MOPG iterations (rollout + update) per problem, and of
//! sample collection alone with the runtime MLP against single-observation tch forwards.
//!
//! Then, for the first problem, the PPO update of K tasks stacked together (`mopg::iterate_group`,
//! as a generation's tasks run on one worker): seconds of update per task and iteration.
//!
//! `cargo run --release -p pgmorl-trainer --bin mopg-bench [-- PROBLEM… [--iterations N] [--together 1,3,6]]`

use std::time::Instant;

use pgmorl_envs::{EnvError, MoEnv};
use pgmorl_trainer::mopg::{self, MeanBackend, MopgConfig};
use pgmorl_trainer::testing::PointMass;
use pgmorl_trainer::{TrainerError, Weight};

fn make_env(name: &str) -> Result<Box<dyn MoEnv>, EnvError> {
    if name == "point-mass" { PointMass::boxed() } else { pgmorl_envs::make(name) }
}

fn main() -> Result<(), TrainerError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut iterations = 2usize;
    let mut problems = Vec::new();
    let mut together = vec![1usize, 3, 6];
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--together" {
            together = it.next().map(|v| v.split(',').filter_map(|k| k.parse().ok()).collect()).unwrap_or(together);
        } else if a == "--iterations" {
            iterations = it.next().and_then(|v| v.parse().ok()).unwrap_or(iterations);
        } else {
            problems.push(a.clone());
        }
    }
    if problems.is_empty() {
        problems = vec!["point-mass".into(), "hopper".into()];
    }
    let config = MopgConfig::default();
    println!(
        "MOPG, {} steps × {} envs = {} transitions per iteration, {} epochs × {} minibatches, {iterations} iterations",
        config.num_steps,
        config.num_envs,
        config.num_steps * config.num_envs,
        config.epochs,
        config.minibatches
    );
    println!(
        "{:<14} {:>12} {:>12} {:>12} {:>14} {:>14} {:>8}",
        "problem", "iter st/s", "rollout s", "update s", "rollout rt st/s", "rollout tch st/s", "saving"
    );
    for name in &problems {
        let maker = || make_env(name);
        let spec = match make_env(name) {
            Ok(e) => e.spec().clone(),
            Err(e) => {
                println!("{name:<14} skipped: {e}");
                continue;
            }
        };
        let mut policy = config.new_policy(&spec, 1)?;
        let weight = Weight::new(&vec![1.0; spec.num_objectives])?;
        let t0 = Instant::now();
        let report = mopg::run(&mut policy, &weight, iterations, &config, 1, &maker)?;
        let _total = t0.elapsed();
        let n = report.iterations.len() as f64;
        let steps: f64 = report.iterations.iter().map(|s| s.env_steps as f64).sum();
        let roll: f64 = report.iterations.iter().map(|s| s.rollout_seconds).sum();
        let upd: f64 = report.iterations.iter().map(|s| s.update_seconds).sum();
        let rt = mopg::rollout_speed(&mut policy.clone(), &config, &maker, MeanBackend::Runtime, 2)?;
        let tch = mopg::rollout_speed(&mut policy.clone(), &config, &maker, MeanBackend::Tch, 2)?;
        println!(
            "{name:<14} {:>12.0} {:>12.3} {:>12.3} {:>14.0} {:>14.0} {:>7.1}%",
            steps / (roll + upd),
            roll / n,
            upd / n,
            rt,
            tch,
            100.0 * (1.0 - tch / rt)
        );
    }
    if let Some(name) = problems.iter().find(|p| p.as_str() != "point-mass").or(problems.first()) {
        println!("\nPPO update of K {name} tasks stacked together, one thread ({iterations} iterations)");
        println!("{:>4} {:>18} {:>18} {:>16}", "K", "update s / task", "rollout s / task", "iter st/s");
        let maker = || make_env(name);
        let spec = make_env(name).map_err(TrainerError::from)?.spec().clone();
        let weight = Weight::new(&vec![1.0 / spec.num_objectives as f32; spec.num_objectives])?;
        for &k in &together {
            let mut policies: Vec<_> =
                (0..k).map(|i| config.new_policy(&spec, 1 + i as u64)).collect::<Result<_, _>>()?;
            let mut tasks: Vec<mopg::GroupTask<'_>> = policies
                .iter_mut()
                .enumerate()
                .map(|(i, p)| mopg::GroupTask {
                    policy: p,
                    weight: &weight,
                    iterations,
                    seed: 1 + i as u64,
                    schedule_start: None,
                })
                .collect();
            let results = mopg::iterate_group(&mut tasks, &config, &maker, &mut |_, _, _| Ok(true))?;
            let stats: Vec<_> = results.into_iter().collect::<Result<Vec<_>, _>>()?.into_iter().flatten().collect();
            let n = stats.len().max(1) as f64;
            let upd = stats.iter().map(|s| s.update_seconds).sum::<f64>() / n;
            let roll = stats.iter().map(|s| s.rollout_seconds).sum::<f64>() / n;
            let steps = stats.iter().map(|s| s.env_steps as f64).sum::<f64>() / n;
            println!("{k:>4} {upd:>18.3} {roll:>18.3} {:>16.0}", steps / (upd + roll));
        }
    }
    Ok(())
}
