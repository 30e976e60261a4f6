//! `pgmorl`: the trainer's command line.
//!
//! * `pgmorl mopg --env hopper --weight 0.5,0.5 --iterations N --seed S --out DIR [--export FILE]`
//!   trains one policy with MOPG, saves it into DIR and optionally exports a one-anchor family file;
//! * `pgmorl export --env hopper --family DIR,DIR --family DIR --out FILE [--pareto]` writes saved
//!   policies, grouped into families, as one family file (with `--pareto`, only the non-dominated
//!   ones), and prints the set's hypervolume and sparsity;
//! * `pgmorl eval FILE --env NAME --episodes K` runs a family file through the runtime in the
//!   environment and prints the objectives achieved next to the ones the file predicts
//!   (`--record-obs CSV` also writes the observations, a trace for the firmware example).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use pgmorl_envs::{EnvError, MoEnv};
use pgmorl_format::{AlignedBytes, FamilyFile};
use pgmorl_trainer::mopg::{self, MopgConfig};
use pgmorl_trainer::policy::MAX_WIDTH;
use pgmorl_trainer::testing::PointMass;
use pgmorl_trainer::{Policy, Weight, export, metrics};

mod analysis_cli;
mod export_cli;
mod plot_cli;
mod render_cli;
mod train_cli;
mod verify_cli;

/// `pgmorl metrics`: HV and SP of the points of a CSV file.
fn metrics_of_file(path: &std::path::Path, reference: Option<&str>, columns: Option<&str>) -> Result<()> {
    let text = if path.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).context("reading standard input")?
    } else {
        std::fs::read_to_string(path).map_err(|e| usage(format!("reading {}: {e}", path.display())))?
    };
    let parse_list = |s: &str, what: &str| -> Result<Vec<f64>> {
        s.split(',')
            .map(|v| v.trim().parse::<f64>().map_err(|_| usage(format!("{what}: {v:?} is not a number"))))
            .collect()
    };
    let columns: Option<Vec<usize>> = columns
        .map(|c| {
            c.split(',')
                .map(|v| {
                    v.trim().parse::<usize>().map_err(|_| usage(format!("--columns: {v:?} is not a column index")))
                })
                .collect::<Result<Vec<_>>>()
        })
        .transpose()?;
    let mut points: Vec<Vec<f64>> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Ok(row) = parse_list(line, "") else {
            if points.is_empty() {
                continue; // a header line
            }
            return Err(usage(format!("{} line {}: not a row of numbers: {line:?}", path.display(), i + 1)));
        };
        let row = match &columns {
            Some(c) => c
                .iter()
                .map(|&k| {
                    row.get(k).copied().ok_or_else(|| {
                        usage(format!("{} line {}: no column {k} (the row has {})", path.display(), i + 1, row.len()))
                    })
                })
                .collect::<Result<Vec<_>>>()?,
            None => row,
        };
        points.push(row);
    }
    let Some(first) = points.first() else {
        return Err(usage(format!("{}: no points", path.display())));
    };
    let m = first.len();
    let reference = match reference {
        Some(r) => parse_list(r, "--ref")?,
        None => vec![0.0; m],
    };
    let hv = metrics::hypervolume(&points, &reference).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    let front: Vec<&Vec<f64>> = metrics::nondominated(&points).into_iter().map(|i| &points[i]).collect();
    let sp = metrics::sparsity(&front).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    println!("points        {}", points.len());
    println!("non-dominated {}", front.len());
    println!("objectives    {m}");
    println!("reference     {reference:?}");
    println!("hypervolume   {hv:.6e}");
    println!("sparsity      {sp:.6e}  (of the non-dominated points)");
    Ok(())
}

#[derive(Parser)]
#[command(name = "pgmorl", version, about = "PGMORL: prediction-guided multi-objective RL for robots")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Find a Pareto set with PGMORL (or a baseline): warm-up, then generations of tasks chosen by
    /// prediction-guided selection, until the budget of env steps is spent. Saves the run into
    /// --out after every generation; Ctrl-C stops it, `--resume` continues it.
    Train(train_cli::Args),
    /// The Pareto analysis of a run (paper §3.5): embed the archive's policy parameters with
    /// t-SNE, cluster them into families with k-means, order each family along the front and cut
    /// it into interpolation simplices; writes RUN/analysis.json for `export`.
    Analyze(analysis_cli::Args),
    /// Hypervolume and sparsity of a point set (CSV: one point per line, one column per objective;
    /// a header line and `#` comments are skipped; objectives are maximised).
    Metrics {
        /// The CSV file (`-` for standard input).
        points: PathBuf,
        /// Reference point, comma-separated (default: the origin).
        #[arg(long = "ref", allow_hyphen_values = true)]
        reference: Option<String>,
        /// Use only these columns, comma-separated 0-based indices (default: every column).
        #[arg(long)]
        columns: Option<String>,
    },
    /// Train one policy for one weight with MOPG (multi-objective PPO).
    Mopg {
        /// Environment name (see `pgmorl_envs::NAMES`; the planar robots and the Ant simulate MuJoCo's soft contacts and limits, `pgmorl_envs::RAPIER_CONTACT_NAMES` rapier's, e.g. hopper-rapier-contacts; `point-mass` for the test problem).
        #[arg(long)]
        env: String,
        /// Weight ω, comma-separated, one component per objective (normalised to sum 1).
        #[arg(long)]
        weight: String,
        /// PPO iterations (each `num_steps × num_envs` env steps).
        #[arg(long)]
        iterations: usize,
        /// Seed of every random choice.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Directory to save the policy (and report.json) into.
        #[arg(long)]
        out: PathBuf,
        /// Also write the policy as a one-anchor family file here.
        #[arg(long)]
        export: Option<PathBuf>,
        /// TOML file of MOPG hyperparameters (any subset of the fields of `MopgConfig`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Continue training the policy saved in this directory instead of a new one.
        #[arg(long)]
        resume: Option<PathBuf>,
        /// Override `num_steps` (steps per environment per iteration).
        #[arg(long)]
        num_steps: Option<usize>,
        /// Override `num_envs`.
        #[arg(long)]
        num_envs: Option<usize>,
        /// Override `eval_episodes`.
        #[arg(long)]
        eval_episodes: Option<usize>,
    },
    /// Write a family file: from a run's Pareto analysis (`pgmorl export RUN --out FILE`, after
    /// `pgmorl analyze RUN`: anchors re-measured over --episodes, dominated ones dropped), or from
    /// saved policies grouped by hand (`--env ENV --family DIR,DIR … --out FILE`).
    Export {
        /// A run directory of `pgmorl train` holding an analysis.json.
        #[arg(conflicts_with_all = ["env", "families", "pareto"])]
        run: Option<PathBuf>,
        /// Environment the policies were trained on (with --family).
        #[arg(long, required_unless_present = "run")]
        env: Option<String>,
        /// One family: its policy directories, comma-separated. Repeat for each family.
        #[arg(long = "family", required_unless_present = "run")]
        families: Vec<String>,
        /// The family file to write (with RUN, also FILE.json: how each anchor was measured).
        #[arg(long)]
        out: PathBuf,
        /// Keep only the Pareto set: drop every policy another given policy dominates (and families
        /// left empty). Always on with RUN.
        #[arg(long)]
        pareto: bool,
        /// With RUN: evaluation episodes whose mean is each anchor's predicted objectives.
        #[arg(long, default_value_t = 10, conflicts_with = "families")]
        episodes: usize,
        /// With RUN: seed of those episodes (default: the run's evaluation seed, so the first
        /// episodes are the ones its archive measured).
        #[arg(long, conflicts_with = "families")]
        seed: Option<u64>,
        /// With RUN: evaluate from PGMORL's deterministic reset (no initial-state noise; planar
        /// robots), for comparisons with the paper. Default: the reset the run evaluated from.
        #[arg(long, conflicts_with = "families")]
        deterministic_reset: bool,
        /// With RUN: evaluate from the noisy reset (the robot's situation) although the run
        /// evaluated from the deterministic one.
        #[arg(long, conflicts_with_all = ["families", "deterministic_reset"])]
        noisy_reset: bool,
        /// With RUN: a simplex whose blends (its centre, and halfway from it to each vertex) miss
        /// the promised objectives by more than this relative error, in per cent, is split at its
        /// edges' measured midpoints (up to --refine-depth times), or left out (its anchors stay
        /// points of the front).
        #[arg(long, default_value_t = 2.0, conflicts_with = "families")]
        simplex_tolerance: f64,
        /// With RUN: how many times a simplex that misses may be split at its edges' midpoints
        /// (0: never; each split measures a blend per edge as a point of the front).
        #[arg(long, default_value_t = 2, conflicts_with = "families")]
        refine_depth: usize,
        /// With RUN: drop every anchor (and measured blend) whose episodes spread more than this,
        /// in per cent: ‖standard deviation‖ / ‖mean‖ of its objectives over --episodes. A policy
        /// that now and then falls keeps a mean no single episode delivers; a robot wants points
        /// whose promise holds episode by episode. Default: no limit.
        #[arg(long, conflicts_with = "families")]
        max_spread: Option<f64>,
    },
    /// Check a family file's promise: run the runtime's blended policy at points sampled along
    /// the continuous front, at the anchors (the noise floor) and across families, and report the
    /// relative errors between achieved and predicted objectives.
    Verify(verify_cli::Args),
    /// Pictures (SVG and PNG) of a run — its Pareto front with families and their curves, the
    /// t-SNE embedding, HV and SP against env steps — or of an experiment's learning curves.
    Plot(plot_cli::Args),
    /// An animated GIF of a planar robot driven by a family file at a preference.
    Render(render_cli::Args),
    /// The work of one array element of `pgmorl train --executor slurm` (run by Slurm, not by hand).
    #[command(subcommand)]
    Task(TaskCommand),
    /// Run a family file through the runtime in an environment.
    Eval {
        /// The family file.
        file: PathBuf,
        /// Environment name.
        #[arg(long)]
        env: String,
        /// Episodes to average over.
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        /// Preference ω that selects the policy on the front (default: equal weights).
        #[arg(long)]
        weight: Option<String>,
        /// Seed of the episodes' initial states (the training seed repeats the trainer's evaluation).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Also write every observation given to the policy to this CSV file (one per line), e.g. as
        /// a trace for the firmware example.
        #[arg(long)]
        record_obs: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum TaskCommand {
    /// Run task --index of a generation directory (RUN/slurm/gen-G) and write its outcome there.
    Run {
        /// The generation directory the controller wrote.
        dir: PathBuf,
        /// The task (default: $SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: Option<usize>,
    },
}

fn make_env(name: &str) -> Result<Box<dyn MoEnv>, EnvError> {
    match name {
        "point-mass" => PointMass::boxed(),
        "point-mass-3obj" => PointMass::boxed_three_objectives(),
        _ => pgmorl_envs::make(name),
    }
}

/// An error in what the user asked for (exit status 2), as opposed to one while working (1).
#[derive(Debug)]
struct Usage(String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

fn usage(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(Usage(msg.into()))
}

fn main() -> std::process::ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // One line, as for every other usage error: clap's message without its usage block.
            let text = e.render().to_string();
            let lines: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("{} (see --help)", lines.join(" "));
            return std::process::ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            // One line: the context chain, outermost first.
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            let is_usage = e.chain().any(|c| c.downcast_ref::<Usage>().is_some());
            std::process::ExitCode::from(if is_usage { 2 } else { 1 })
        }
    }
}

fn run(cli: Cli) -> Result<std::process::ExitCode> {
    match cli.command {
        Command::Train(args) => return train_cli::run(args),
        Command::Verify(args) => verify_cli::run(args)?,
        Command::Plot(args) => plot_cli::run(args)?,
        Command::Render(args) => render_cli::run(args)?,
        Command::Task(TaskCommand::Run { dir, index }) => {
            let index = match index {
                Some(i) => i,
                None => std::env::var("SLURM_ARRAY_TASK_ID")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| usage("--index is required outside a Slurm array (no SLURM_ARRAY_TASK_ID)"))?,
            };
            let end = pgmorl_trainer::executor::slurm::run_task_in(&dir, index, &make_env)
                .with_context(|| format!("task {index} of {}", dir.display()))?;
            match end {
                pgmorl_trainer::executor::TaskEnd::Dropped(why) => println!("task {index}: dropped: {why}"),
                _ => println!("task {index}: done"),
            }
        }
        Command::Analyze(args) => return analysis_cli::run(args),
        Command::Metrics { points, reference, columns } => {
            metrics_of_file(&points, reference.as_deref(), columns.as_deref())?
        }
        Command::Mopg {
            env,
            weight,
            iterations,
            seed,
            out,
            export,
            config,
            resume,
            num_steps,
            num_envs,
            eval_episodes,
        } => {
            let mut cfg = match &config {
                Some(path) => {
                    let text = std::fs::read_to_string(path)
                        .with_context(|| format!("reading --config {}", path.display()))?;
                    MopgConfig::from_toml(&text).with_context(|| format!("in --config {}", path.display()))?
                }
                None => MopgConfig::default(),
            };
            cfg.num_steps = num_steps.unwrap_or(cfg.num_steps);
            cfg.num_envs = num_envs.unwrap_or(cfg.num_envs);
            cfg.eval_episodes = eval_episodes.unwrap_or(cfg.eval_episodes);
            cfg.validate().context("after the command-line overrides")?;
            let probe = make_env(&env).with_context(|| format!("--env {env}"))?;
            let spec = probe.spec().clone();
            let weight = Weight::parse(&weight).with_context(|| format!("--weight {weight}"))?;
            if weight.len() != spec.num_objectives {
                bail!(
                    "--weight has {} components, but {} has {} objectives ({})",
                    weight.len(),
                    env,
                    spec.num_objectives,
                    spec.objective_names.join(", ")
                );
            }
            let mut policy = match &resume {
                Some(dir) => Policy::load(dir).with_context(|| format!("--resume {}", dir.display()))?,
                None => cfg.new_policy(&spec, seed)?,
            };
            let bar = ProgressBar::new(iterations as u64);
            bar.set_style(
                ProgressStyle::with_template("{elapsed_precise} [{bar:30}] iter {pos}/{len} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            let names = spec.objective_names;
            let maker = || make_env(&env);
            let report = mopg::run_with_progress(&mut policy, &weight, iterations, &cfg, seed, &maker, &mut |s, _| {
                let objs = match &s.episode_objectives {
                    Some(f) => names.iter().zip(f).map(|(n, v)| format!("{n} {v:.1}")).collect::<Vec<_>>().join(", "),
                    None => "no episode ended".into(),
                };
                bar.set_message(format!("| episodes: {objs} | {:.0} env steps/s", s.steps_per_second));
                bar.inc(1);
            })?;
            bar.finish();
            policy.save(&out).with_context(|| format!("saving the policy into --out {}", out.display()))?;
            let report_path = out.join("report.json");
            std::fs::write(&report_path, serde_json::to_string_pretty(&report)?)
                .with_context(|| format!("writing {}", report_path.display()))?;
            println!("objective      before      after");
            for (k, n) in names.iter().enumerate() {
                println!("{n:<12} {:>9.2} {:>10.2}", report.objectives_before[k], report.objectives_after[k]);
            }
            println!("policy saved to {}", out.display());
            if let Some(path) = export {
                export::write_family_file(&path, &policy, &env, names, &report.objectives_after, &weight)
                    .with_context(|| format!("--export {}", path.display()))?;
                println!("family file written to {}", path.display());
            }
        }
        Command::Export {
            run: Some(run),
            out,
            episodes,
            seed,
            deterministic_reset,
            noisy_reset,
            simplex_tolerance,
            refine_depth,
            max_spread,
            ..
        } => {
            if !(simplex_tolerance.is_finite() && simplex_tolerance >= 0.0) {
                return Err(usage(format!("--simplex-tolerance {simplex_tolerance}: expected a percentage ≥ 0")));
            }
            if let Some(p) = max_spread
                && !(p.is_finite() && p > 0.0)
            {
                return Err(usage(format!("--max-spread {p}: expected a percentage > 0")));
            }
            let simplex_tolerance = simplex_tolerance / 100.0;
            export_cli::from_run(export_cli::FromRun {
                run: &run,
                out: &out,
                episodes,
                seed,
                deterministic_reset: match (deterministic_reset, noisy_reset) {
                    (true, _) => Some(true),
                    (_, true) => Some(false),
                    _ => None,
                },
                simplex_tolerance,
                refine_depth,
                max_spread: max_spread.map(|p| p / 100.0),
            })?
        }
        Command::Export { env, families, out, pareto, .. } => {
            let env = env.ok_or_else(|| usage("--env is required with --family"))?;
            let spec = make_env(&env).with_context(|| format!("--env {env}"))?.spec().clone();
            let mut loaded: Vec<Vec<(PathBuf, Policy, mopg::Report, Weight)>> = Vec::new();
            for family in &families {
                let mut members = Vec::new();
                for dir in family.split(',').map(str::trim).filter(|d| !d.is_empty()) {
                    let dir = PathBuf::from(dir);
                    let policy = Policy::load(&dir).with_context(|| format!("--family: loading {}", dir.display()))?;
                    let path = dir.join("report.json");
                    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
                    let report: mopg::Report =
                        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
                    let weight =
                        Weight::new(&report.weight).with_context(|| format!("weight in {}", path.display()))?;
                    if policy.obs_dim() != spec.obs_dim || policy.act_dim() != spec.act_dim {
                        bail!(
                            "{} was not trained on --env {env} (observation or action dimension differs)",
                            dir.display()
                        );
                    }
                    members.push((dir, policy, report, weight));
                }
                if members.is_empty() {
                    bail!("--family {family:?} names no policy directory");
                }
                loaded.push(members);
            }
            let all: Vec<&[f64]> = loaded.iter().flatten().map(|(_, _, r, _)| r.objectives_after.as_slice()).collect();
            let mut anchors: Vec<Vec<export::Anchor<'_>>> = Vec::new();
            for family in &loaded {
                let mut kept = Vec::new();
                for (dir, policy, report, weight) in family {
                    let objectives = report.objectives_after.as_slice();
                    if pareto && all.iter().any(|o| metrics::dominates(o, objectives)) {
                        println!("dropped {}: dominated (objectives {objectives:?})", dir.display());
                    } else {
                        kept.push(export::Anchor { policy, objectives, weight, record: None });
                    }
                }
                if !kept.is_empty() {
                    anchors.push(kept);
                }
            }
            let kept: Vec<&[f64]> = anchors.iter().flatten().map(|a| a.objectives).collect();
            let origin = vec![0.0; spec.num_objectives];
            println!(
                "set of {} policies: hypervolume {:.4e} (reference point 0), sparsity {:.4e}",
                kept.len(),
                metrics::hypervolume(&kept, &origin)?,
                metrics::sparsity(&kept)?
            );
            let bytes = export::families_file(&env, spec.objective_names, &anchors)?;
            export::write_atomically(&out, &bytes).with_context(|| format!("--out {}", out.display()))?;
            println!(
                "family file written to {}: {} families, {} anchors, {} bytes",
                out.display(),
                anchors.len(),
                anchors.iter().map(Vec::len).sum::<usize>(),
                bytes.len()
            );
        }
        Command::Eval { file, env, episodes, weight, seed, record_obs } => {
            let bytes = AlignedBytes::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let parsed = FamilyFile::parse(bytes.as_bytes())
                .map_err(|e| anyhow::anyhow!("{}: not a valid family file: {e:?}", file.display()))?;
            let mut rt = pgmorl_runtime::Runtime::<MAX_WIDTH>::streamed(parsed)
                .map_err(|e| anyhow::anyhow!("{}: the runtime rejects it: {e:?}", file.display()))?;
            let mut envi = make_env(&env).with_context(|| format!("--env {env}"))?;
            let spec = envi.spec().clone();
            let m = rt.file().num_objectives();
            if m != spec.num_objectives
                || rt.file().architecture().input() != spec.obs_dim
                || rt.file().architecture().output() != spec.act_dim
            {
                bail!(
                    "{} does not fit --env {env} (objectives, observation or action dimension differ)",
                    file.display()
                );
            }
            verify_cli::warn_other_env(&file, rt.file().env(), &env);
            if let Some(w) = &weight {
                let w = Weight::parse(w).with_context(|| format!("--weight {w}"))?;
                rt.set_preference(w.as_slice()).map_err(|e| anyhow::anyhow!("--weight: {e:?}"))?;
            }
            let predicted: Vec<f32> = rt.selection().objectives.to_vec();
            let mut achieved = vec![0.0f64; m];
            let mut action = vec![0.0; spec.act_dim];
            let mut trace = String::new();
            for ep in 0..episodes.max(1) {
                let mut obs = envi.reset(mopg::eval_seed(seed, ep));
                for _ in 0..spec.horizon {
                    if record_obs.is_some() {
                        // `{}` prints the shortest decimal that parses back to the same f32.
                        let line: Vec<String> = obs.iter().map(|v| v.to_string()).collect();
                        trace.push_str(&line.join(","));
                        trace.push('\n');
                    }
                    rt.act(&obs, &mut action).map_err(|e| anyhow::anyhow!("runtime act: {e:?}"))?;
                    let step = envi.step(&action)?;
                    for (a, r) in achieved.iter_mut().zip(&step.rewards) {
                        *a += f64::from(*r);
                    }
                    obs = step.obs;
                    if step.terminated || step.truncated {
                        break;
                    }
                }
            }
            if let Some(path) = &record_obs {
                let header = format!(
                    "# {env}: observations given to the policy of {} (pgmorl eval --episodes {} --seed {seed}{})\n",
                    file.display(),
                    episodes.max(1),
                    weight.as_deref().map(|w| format!(" --weight {w}")).unwrap_or_default()
                );
                std::fs::write(path, header + &trace).with_context(|| format!("--record-obs {}", path.display()))?;
                println!("observations written to {}", path.display());
            }
            println!("objective    predicted   achieved (mean of {} episodes)", episodes.max(1));
            for (k, n) in spec.objective_names.iter().enumerate() {
                println!("{n:<12} {:>9.2} {:>10.2}", predicted[k], achieved[k] / episodes.max(1) as f64);
            }
        }
    }
    Ok(std::process::ExitCode::SUCCESS)
}
