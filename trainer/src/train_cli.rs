//! `pgmorl train`: the PGMORL loop (or a baseline) on one problem, with a progress bar, Ctrl-C and
//! `--resume`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use pgmorl_trainer::evolution::{Algo, Control, Event, RunEnd, TrainConfig, Trainer};
use pgmorl_trainer::executor::slurm::Slurm;
use pgmorl_trainer::executor::{Executor, Threads};

use crate::{make_env, usage};

/// The command line of `pgmorl train`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment name (see `pgmorl_envs::NAMES`; the planar robots and the Ant simulate MuJoCo's soft contacts and limits, `pgmorl_envs::RAPIER_CONTACT_NAMES` rapier's, e.g. hopper-rapier-contacts; `point-mass` for the test problem).
    #[arg(long, required_unless_present_any = ["resume", "from_warmup"])]
    pub env: Option<String>,
    /// Task selection: pgmorl, ra, pfa (2 objectives), moead or random.
    #[arg(long, default_value = "pgmorl")]
    pub algo: String,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run directory to create (layout: trainer/README.md).
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Training env steps of all tasks together (default: the reference code's real count).
    #[arg(long)]
    pub budget: Option<String>,
    /// TOML file overriding any of the loop's settings (`[mopg]` for the PPO ones). With
    /// --from-warmup, only what the warm-up did not use: sparsity_weight, tie_break,
    /// weight_candidates.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the run in this directory from its last checkpoint.
    #[arg(long, conflicts_with_all = ["env", "out", "budget", "config", "seed", "algo"])]
    pub resume: Option<PathBuf>,
    /// Start --out from the warm-up of this run (paused with --max-generations 1) and go on
    /// with --algo: the run --algo would make with that run's seed and settings, without
    /// repeating the warm-up (paired comparisons of algorithms, or with --config of selection
    /// settings).
    #[arg(long, conflicts_with_all = ["env", "budget", "seed", "resume"], requires = "out")]
    pub from_warmup: Option<PathBuf>,
    /// Worker threads for the tasks (0: one per core), with --executor threads.
    #[arg(long, default_value_t = 0)]
    pub workers: usize,
    /// Where a generation's tasks run: `threads` (this machine) or `slurm` (one job array per
    /// generation, `sbatch --array`; the run directory must be on storage the nodes share).
    #[arg(long, default_value = "threads")]
    pub executor: String,
    /// An option for every `sbatch` of --executor slurm, e.g. --slurm-arg=--partition=cpu
    /// --slurm-arg=--cpus-per-task=4 --slurm-arg=--time=1:00:00 (repeatable).
    #[arg(long = "slurm-arg", allow_hyphen_values = true)]
    pub slurm_args: Vec<String>,
    /// Where the PPO updates run: cpu, cuda or cuda:N (default: the config's `[mopg] device`,
    /// cpu). With --resume it moves the rest of the run.
    #[arg(long)]
    pub device: Option<String>,
    /// With --executor slurm: submissions of a task before its generation goes on without it.
    #[arg(long, default_value_t = 3)]
    pub slurm_attempts: usize,
    /// Stop (resumably) after the first generation that ends past this many minutes.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Stop (resumably) once this many generations are done in total (warm-up = generation 0).
    #[arg(long)]
    pub max_generations: Option<u64>,
}

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNALS: AtomicU32 = AtomicU32::new(0);

/// Parses an env-step count such as `4.8e7` or `300000`.
fn parse_budget(text: &str) -> Result<u64> {
    let bad = || usage(format!("--budget {text:?}: expected a whole number of env steps, e.g. 300000 or 4.8e7"));
    let v: f64 = text.trim().replace('_', "").parse().map_err(|_| bad())?;
    if !(v.is_finite() && v >= 1.0 && v.fract() == 0.0 && v < 1e18) {
        return Err(bad());
    }
    Ok(v as u64)
}

pub fn run(args: Args) -> Result<ExitCode> {
    if let Some(t) = args.time_limit
        && !(t.is_finite() && t > 0.0)
    {
        return Err(usage(format!("--time-limit {t}: expected a positive number of minutes")));
    }
    // The environment name decides the maker; on --resume it comes from the checkpoint.
    let source = match (&args.resume, &args.from_warmup) {
        (Some(dir), _) => Some(("--resume", dir)),
        (None, Some(dir)) => Some(("--from-warmup", dir)),
        (None, None) => None,
    };
    let env_name = match (source, &args.env) {
        (Some((flag, dir)), _) => {
            let path = dir.join("checkpoint.json");
            let text = std::fs::read_to_string(&path).map_err(|e| {
                usage(format!("{flag} {}: {e} (not a run directory of `pgmorl train`?)", dir.display()))
            })?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| usage(format!("{flag} {}: checkpoint.json: {e}", dir.display())))?;
            let env =
                v["env"].as_str().ok_or_else(|| usage(format!("{flag} {}: checkpoint without env", dir.display())))?;
            // A run made before MuJoCo's contacts became the default keeps rapier's.
            let format = v["format"].as_str().unwrap_or_default();
            let env = pgmorl_trainer::evolution::env_of_checkpoint(format, env);
            if let Some(change) = pgmorl_trainer::evolution::physics_change(format, &env) {
                eprintln!("warning: {flag} {}: {change}", dir.display());
            }
            env
        }
        (None, Some(env)) => env.clone(),
        (None, None) => return Err(usage("--env is required (or --resume DIR)")),
    };
    make_env(&env_name).map_err(|e| usage(format!("--env {env_name}: {e}")))?;
    match args.executor.as_str() {
        "threads" if !args.slurm_args.is_empty() => return Err(usage("--slurm-arg needs --executor slurm")),
        "threads" | "slurm" => {}
        other => return Err(usage(format!("--executor {other:?}: expected threads or slurm"))),
    }
    if args.slurm_attempts == 0 {
        return Err(usage("--slurm-attempts 0: a task needs at least one submission"));
    }
    let task_env = env_name.clone();
    let maker = move || make_env(&env_name);
    let mut trainer = match (&args.resume, &args.from_warmup) {
        (Some(dir), _) => {
            Trainer::resume(dir, &maker).map_err(|e| usage(format!("--resume {}: {e}", dir.display())))?
        }
        (None, Some(source)) => {
            let algo: Algo = args.algo.parse().map_err(|e: String| usage(format!("--algo: {e}")))?;
            let out = args.out.clone().ok_or_else(|| usage("--out is required"))?;
            let selection = match &args.config {
                Some(path) => Some(
                    std::fs::read_to_string(path).map_err(|e| usage(format!("--config {}: {e}", path.display())))?,
                ),
                None => None,
            };
            Trainer::from_warmup(source, &out, algo, selection.as_deref(), &maker).map_err(|e| match e {
                pgmorl_trainer::TrainerError::Io { .. } => {
                    anyhow::Error::new(e).context(format!("--out {}", out.display()))
                }
                e => usage(format!("--from-warmup {}: {e}", source.display())),
            })?
        }
        (None, None) => {
            let env = args.env.clone().unwrap_or_default();
            let algo: Algo = args.algo.parse().map_err(|e: String| usage(format!("--algo: {e}")))?;
            let mut config = TrainConfig::for_env(&env);
            if let Some(path) = &args.config {
                let text =
                    std::fs::read_to_string(path).map_err(|e| usage(format!("--config {}: {e}", path.display())))?;
                config = config.with_toml(&text).map_err(|e| usage(format!("--config {}: {e}", path.display())))?;
            }
            if let Some(b) = &args.budget {
                config.budget = parse_budget(b)?;
            }
            if let Some(d) = &args.device {
                config.mopg.device = d.clone();
            }
            let out = args.out.clone().ok_or_else(|| usage("--out is required"))?;
            Trainer::create(&out, &env, algo, args.seed, config, &maker).map_err(|e| match e {
                pgmorl_trainer::TrainerError::Io { .. } => {
                    anyhow::Error::new(e).context(format!("--out {}", out.display()))
                }
                e => usage(e.to_string()),
            })?
        }
    };
    if let Some(d) = &args.device
        && (args.resume.is_some() || args.from_warmup.is_some())
    {
        trainer.set_device(d).map_err(|e| usage(format!("--device: {e}")))?;
    }
    let state = trainer.state();
    let c = &state.config;
    let m = maker().context("building the environment")?.spec().num_objectives;
    println!("{} on {} (seed {}), run directory {}", state.algo.name(), state.env, state.seed, trainer.dir().display());
    println!(
        "budget {} training env steps, all tasks together (= the reference code's --num-env-steps {} with {} tasks); evaluation steps are counted beside it",
        c.budget,
        c.reference_num_env_steps(),
        c.num_tasks
    );
    println!(
        "warm-up: {} tasks × {} iterations × {} steps = {} steps; then generations of {} tasks × {} iterations ({} steps each); learning-rate schedule over {} iterations",
        c.warmup_weights(m).len(),
        c.warmup_iterations,
        c.steps_per_iteration(),
        c.warmup_steps(m),
        c.num_tasks,
        c.task_iterations,
        c.num_tasks as u64 * c.task_iterations as u64 * c.steps_per_iteration(),
        c.mopg.total_iterations.unwrap_or(0)
    );
    if state.finished {
        println!("the run has already finished: {} generations", state.generation);
        return Ok(ExitCode::SUCCESS);
    }
    if state.generation > 0 {
        println!("resuming after generation {} ({} env steps done)", state.generation - 1, state.train_steps);
    }

    let _ = ctrlc::set_handler(|| {
        if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
            STOP.store(true, Ordering::SeqCst);
            eprintln!(
                "\ninterrupt: stopping at the next PPO iteration; the last completed generation is saved (Ctrl-C again to quit now)"
            );
        } else {
            std::process::exit(130);
        }
    });
    let bar = ProgressBar::new(c.budget);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:24}] {pos}/{len} env steps, {per_sec}, ETA {eta} | {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_position(state.train_steps.min(c.budget));
    bar.set_message(format!("generation {}", state.generation));
    let on_iteration = {
        let bar = bar.clone();
        move |train: u64, _eval: u64| bar.inc(train)
    };
    let executor: Box<dyn Executor> = if args.executor == "slurm" {
        // Array elements run this very binary on the run directory.
        let program = std::env::current_exe().context("the path of this pgmorl binary")?;
        Box::new(
            Slurm::new(trainer.dir().join("slurm"), task_env, program)
                .sbatch_args(args.slurm_args.clone())
                .attempts(args.slurm_attempts),
        )
    } else {
        Box::new(Threads::new(args.workers))
    };
    // Without a terminal the bar is hidden; its lines then go to standard output as they are.
    let say = |line: String| if bar.is_hidden() { println!("{line}") } else { bar.println(line) };
    let mut last_hv = String::new();
    let mut on_event = |e: Event<'_>| match e {
        Event::GenerationStart { generation, tasks, iterations } => {
            bar.set_message(format!("generation {generation}: {tasks} tasks × {iterations} iterations{last_hv}"));
        }
        Event::Generation(g) => {
            last_hv = format!(" | HV {:.4e}, SP {:.4e}, EP {}", g.hypervolume, g.sparsity, g.archive);
            say(format!(
                "generation {:>3} done: {:>10} env steps (+{} evaluation), {:>7.1} s | HV {:.4e} | SP {:.4e} | EP {} | population {}{}",
                g.generation,
                g.train_steps,
                g.eval_steps,
                g.seconds,
                g.hypervolume,
                g.sparsity,
                g.archive,
                g.population,
                if g.dropped > 0 { format!(" | {} task(s) dropped", g.dropped) } else { String::new() }
            ));
        }
        Event::Warning(w) => say(format!("warning: {w}")),
    };
    let mut control = Control {
        stop: &STOP,
        max_generations: args.max_generations,
        time_limit: args.time_limit.map(|t| Duration::from_secs_f64(t * 60.0)),
        on_iteration: &on_iteration,
        on_event: &mut on_event,
    };
    let end = trainer.run(executor.as_ref(), &mut control)?;
    bar.finish_and_clear();
    let s = trainer.state();
    let dir = trainer.dir().display();
    if let Some(g) = s.metrics.last() {
        println!(
            "after {} generations: {} training env steps, {} evaluation steps, {:.1} s ({:.0} training env steps/s)",
            s.generation,
            s.train_steps,
            s.eval_steps,
            s.seconds,
            s.train_steps as f64 / s.seconds.max(1e-9)
        );
        println!(
            "Pareto archive: {} policies, hypervolume {:.4e}, sparsity {:.4e} (reference {:?})",
            g.archive,
            g.hypervolume,
            g.sparsity,
            s.config.reference(m)
        );
    }
    match end {
        RunEnd::Finished => {
            println!("finished: {dir}/objectives.csv lists the archive, {dir}/policies/ID/ holds its policies");
            Ok(ExitCode::SUCCESS)
        }
        RunEnd::Paused => {
            println!("paused at the limit; continue with: pgmorl train --resume {dir}");
            Ok(ExitCode::SUCCESS)
        }
        RunEnd::Interrupted => {
            println!(
                "interrupted; saved after generation {}; continue with: pgmorl train --resume {dir}",
                s.generation.saturating_sub(1)
            );
            Ok(ExitCode::from(130))
        }
    }
}
