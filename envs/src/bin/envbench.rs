//! Environment throughput: single-thread control steps per second for every environment `make` can
//! build, and the batch throughput on a rayon pool.
//!
//! ```text
//! envbench [--seconds S] [--steps N] [--threads N] [--batch N] [--only NAME] [--rapier-contacts] [--json]
//! ```
//! Actions are uniform random in [-1, 1]; episodes reset on termination or truncation (the reset is
//! timed too). `--steps N` runs exactly N single-thread control steps instead of a time budget (for
//! `perf` and CPU-time comparisons of two builds); `--batch 0` skips the batch measurement.
//! `--rapier-contacts` runs the planar robots with rapier's own contacts instead of MuJoCo's soft
//! contact model, the default (their `-rapier-contacts` names, `pgmorl_envs::RAPIER_CONTACT_NAMES`).

use std::time::Instant;

use pgmorl_envs::{BatchEnv, EnvError, MoEnv, NAMES, RAPIER_CONTACT_NAMES, RAPIER_CONTACTS_SUFFIX, make};

struct Args {
    seconds: f64,
    steps: Option<u64>,
    threads: usize,
    batch: usize,
    only: Option<String>,
    json: bool,
    rapier_contacts: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a =
        Args { seconds: 2.0, steps: None, threads: 2, batch: 8, only: None, json: false, rapier_contacts: false };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match flag.as_str() {
            "--seconds" => a.seconds = value("--seconds")?.parse().map_err(|e| format!("--seconds: {e}"))?,
            "--steps" => a.steps = Some(value("--steps")?.parse().map_err(|e| format!("--steps: {e}"))?),
            "--threads" => a.threads = value("--threads")?.parse().map_err(|e| format!("--threads: {e}"))?,
            "--batch" => a.batch = value("--batch")?.parse().map_err(|e| format!("--batch: {e}"))?,
            "--only" => a.only = Some(value("--only")?),
            "--json" => a.json = true,
            "--rapier-contacts" => a.rapier_contacts = true,
            "-h" | "--help" => {
                return Err(
                    "usage: envbench [--seconds S] [--steps N] [--threads N] [--batch N] [--only NAME] [--rapier-contacts] [--json]"
                        .into(),
                );
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(a)
}

/// xorshift64: cheap reproducible actions.
struct Xs(u64);
impl Xs {
    fn fill(&mut self, out: &mut [f32]) {
        for v in out {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            *v = (self.0 >> 40) as f32 / (1u64 << 23) as f32 - 1.0;
        }
    }
}

/// Control steps per second of one environment on this thread, over `seconds` or exactly `steps` steps.
fn single(env: &mut dyn MoEnv, seconds: f64, steps_wanted: Option<u64>) -> Result<f64, EnvError> {
    let mut xs = Xs(0x9E37_79B9_7F4A_7C15);
    let mut a = vec![0.0; env.spec().act_dim];
    let mut episode = 0;
    env.reset(episode);
    // Warm-up, then timed chunks until the budget is spent.
    for _ in 0..200 {
        xs.fill(&mut a);
        env.step(&a)?;
    }
    let start = Instant::now();
    let mut steps = 0u64;
    let more = |steps: u64| match steps_wanted {
        Some(n) => steps < n,
        None => start.elapsed().as_secs_f64() < seconds,
    };
    while more(steps) {
        let chunk = steps_wanted.map_or(256, |n| (n - steps).min(256));
        for _ in 0..chunk {
            xs.fill(&mut a);
            let s = env.step(&a)?;
            if s.terminated || s.truncated {
                episode += 1;
                env.reset(episode);
            }
        }
        steps += chunk;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Total control steps per second of a batch on a pool of `threads`.
fn batched(name: &str, n: usize, threads: usize, seconds: f64) -> Result<f64, String> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| e.to_string())?;
    pool.install(|| {
        let mut b = BatchEnv::new(name, n).map_err(|e| e.to_string())?;
        let mut xs = Xs(7);
        let mut a = vec![0.0; n * b.spec().act_dim];
        let start = Instant::now();
        let mut steps = 0u64;
        while start.elapsed().as_secs_f64() < seconds {
            for _ in 0..32 {
                xs.fill(&mut a);
                b.step_autoreset(&a).map_err(|e| e.to_string())?;
            }
            steps += 32 * n as u64;
        }
        Ok(steps as f64 / start.elapsed().as_secs_f64())
    })
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let mut rows = Vec::new();
    if !args.json {
        println!("# envbench: {}s per measurement, batch of {} on {} threads", args.seconds, args.batch, args.threads);
        println!("{:<13} {:>14} {:>11} {:>18}", "env", "steps/s (1 thr)", "sim s / s", "batch steps/s");
    }
    for &name in NAMES {
        if args.only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        // The robot with rapier's contacts is registered under its own name; the table keeps the
        // robot's plain name.
        let rigid = format!("{name}{RAPIER_CONTACTS_SUFFIX}");
        let build = if args.rapier_contacts && RAPIER_CONTACT_NAMES.contains(&rigid.as_str()) { &rigid } else { name };
        let made = make(build);
        let mut env = match made {
            Ok(e) => e,
            Err(EnvError::UnknownEnv { .. }) => {
                if !args.json {
                    println!("{name:<13} skipped: not built yet (make returns UnknownEnv)");
                }
                rows.push(format!(r#"{{"env":"{name}","available":false}}"#));
                continue;
            }
            Err(e) => {
                eprintln!("{name}: {e}");
                std::process::exit(1);
            }
        };
        let dt = env.spec().control_dt;
        let one = match single(env.as_mut(), args.seconds, args.steps) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{name}: {e}");
                std::process::exit(1);
            }
        };
        // `--batch 0` skips the batch measurement.
        let many = match (args.batch > 0).then(|| batched(build, args.batch, args.threads, args.seconds)) {
            None => 0.0,
            Some(Ok(v)) => v,
            Some(Err(e)) => {
                eprintln!("{name}: {e}");
                std::process::exit(1);
            }
        };
        if !args.json {
            println!("{name:<13} {one:>14.0} {:>11.1} {many:>18.0}", one * f64::from(dt));
        }
        rows.push(format!(
            r#"{{"env":"{name}","available":true,"control_dt":{dt},"steps_per_s":{one:.1},"batch_steps_per_s":{many:.1},"batch":{},"threads":{}}}"#,
            args.batch, args.threads
        ));
    }
    if args.json {
        println!("[{}]", rows.join(","));
    }
}
