//! `pgmorl analyze RUN`: the Pareto analysis (paper §3.5) of a run's archive, written to
//! `RUN/analysis.json` for `pgmorl export`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use pgmorl_trainer::analysis::{self, AnalysisConfig, ChosenBy, PolicyOrigin, SplitBy, TsneConfig};
use pgmorl_trainer::run_dir::{RunDir, write_atomically};
use pgmorl_trainer::{Policy, TrainerError};

use crate::usage;

/// The command line of `pgmorl analyze`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory of `pgmorl train`.
    pub run: PathBuf,
    /// Number of families (default: the k in 2..=--k-max with the best silhouette, or 1).
    #[arg(long)]
    pub k: Option<usize>,
    /// The largest number of families tried when --k is not given.
    #[arg(long, default_value_t = 8)]
    pub k_max: usize,
    /// t-SNE perplexity (clamped to (policies − 1)/3).
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    pub perplexity: f64,
    /// t-SNE gradient-descent iterations.
    #[arg(long, default_value_t = 1000)]
    pub iterations: usize,
    /// t-SNE learning rate (step size of gradient descent).
    #[arg(long, default_value_t = 50.0, allow_hyphen_values = true)]
    pub learning_rate: f64,
    /// Seed of t-SNE's initial positions and of k-means.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Split each k-means cluster by ancestry: one family per lineage (warm-up start; the
    /// parameters of independently initialised policies do not blend into policies between them),
    /// per task (the checkpoints of one PPO run), or not at all.
    #[arg(long, value_enum, default_value_t = SplitBy::Lineage)]
    pub split: SplitBy,
}

/// The archive as `objectives.csv` lists it.
struct Archive {
    /// The objectives' names.
    names: Vec<String>,
    /// (policy id, objectives), in file order.
    members: Vec<(u64, Vec<f64>)>,
}

/// Reads `RUN/objectives.csv`.
fn read_archive(run: &Path) -> Result<Archive> {
    let path = run.join("objectives.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    let bad = |line: usize, what: &str| usage(format!("{} line {line}: {what}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    // policy,generation,<m names>,weight_<m names>
    let m = header.len().saturating_sub(2) / 2;
    if header.len() != 2 + 2 * m || m == 0 || header[..2] != ["policy", "generation"] {
        return Err(bad(1, "not the header policy,generation,<objectives…>,weight_<objective>…"));
    }
    let names: Vec<String> = header[2..2 + m].iter().map(|s| (*s).to_owned()).collect();
    let mut members = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(bad(i + 2, &format!("{} columns, the header has {}", cells.len(), header.len())));
        }
        let id = cells[0].trim().parse::<u64>().map_err(|_| bad(i + 2, "the policy id is not a number"))?;
        let objectives = cells[2..2 + m]
            .iter()
            .map(|c| c.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad(i + 2, "an objective is not a finite number"))?;
        members.push((id, objectives));
    }
    Ok(Archive { names, members })
}

/// Each policy's actor parameters: its record without the observation normaliser (`record[2d..]`).
fn actor_parameters(dir: &RunDir, ids: &[u64]) -> Result<Vec<Vec<f64>>> {
    ids.iter()
        .map(|&id| {
            let path = dir.policy(id);
            let policy = Policy::load(&path).with_context(|| format!("policy {id} of the archive"))?;
            let record = policy.record().with_context(|| format!("policy {id} of the archive"))?;
            let d = policy.obs_dim();
            Ok(record.get(2 * d..).unwrap_or_default().iter().map(|&v| f64::from(v)).collect())
        })
        .collect()
}

/// Runs `pgmorl analyze`.
pub fn run(args: Args) -> Result<ExitCode> {
    let dir = RunDir::open(&args.run).map_err(|e| usage(e.to_string()))?;
    let state = dir.read_checkpoint().map_err(|e| usage(e.to_string()))?;
    let Archive { names, members } = read_archive(dir.path())?;
    if members.is_empty() {
        return Err(usage(format!("{}: the archive (objectives.csv) is empty", args.run.display())));
    }
    let config = AnalysisConfig {
        tsne: TsneConfig {
            perplexity: args.perplexity,
            iterations: args.iterations,
            learning_rate: args.learning_rate,
            seed: args.seed,
            ..TsneConfig::default()
        },
        k: args.k,
        k_max: args.k_max,
        split: args.split,
    };
    let n = members.len();
    match args.k {
        Some(0) => return Err(usage("--k: at least 1 family")),
        Some(k) if k > n => {
            return Err(usage(format!("--k {k}: the archive of {} has only {n} policies", args.run.display())));
        }
        _ if args.k_max == 0 => return Err(usage("--k-max: at least 1")),
        _ => {}
    }
    analysis::check_config(&config, n).map_err(|e| {
        usage(match e {
            TrainerError::Config(c) => format!("--{}: {} ({})", c.field.replace('_', "-"), c.value, c.reason),
            e => e.to_string(),
        })
    })?;
    let ids: Vec<u64> = members.iter().map(|m| m.0).collect();
    let params = actor_parameters(&dir, &ids)?;
    // Ancestry as the checkpoint's archive records it (runs of older versions: unknown).
    let origin_of: std::collections::BTreeMap<u64, PolicyOrigin> = state
        .archive
        .iter()
        .map(|m| {
            // Warm-up task i starts lineage i, so a warm-up policy's task is known from its lineage.
            let task = m.task.or(m.lineage.filter(|_| m.generation == 0));
            (m.policy, PolicyOrigin { lineage: m.lineage, task: task.map(|t| (m.generation, t)) })
        })
        .collect();
    let origins: Vec<PolicyOrigin> = ids.iter().map(|id| origin_of.get(id).copied().unwrap_or_default()).collect();
    let result = analysis::analyse(&state.env, &names, &members, &params, &origins, &config)?;
    let path = dir.path().join("analysis.json");
    let json = serde_json::to_string_pretty(&result).context("encoding analysis.json")?;
    write_atomically(&path, json.as_bytes())?;

    println!(
        "{} policies of {} ({}), {} actor parameters each",
        n,
        state.env,
        names.join(", "),
        params.first().map_or(0, Vec::len)
    );
    let t = &result.tsne;
    let clamped = if t.perplexity < args.perplexity {
        format!(" (--perplexity {} clamped to (policies − 1)/3)", args.perplexity)
    } else {
        String::new()
    };
    if n > 3 {
        println!(
            "t-SNE: perplexity {:.2}{clamped}, {} iterations, KL divergence {:.4}",
            t.perplexity, t.iterations, t.kl_divergence
        );
    } else {
        println!("t-SNE: {n} policies laid out on a line at their parameter distances (too few to embed)");
    }
    let k = &result.kmeans;
    let tried = k.silhouettes.iter().map(|(k, s)| format!("k={k}: {s:.3}")).collect::<Vec<_>>().join(", ");
    match k.chosen_by {
        ChosenBy::Given => println!(
            "k = {} given by --k{}",
            k.k,
            if tried.is_empty() { tried } else { format!(" (silhouette {tried})") }
        ),
        ChosenBy::Silhouette if k.k == 1 && n < 3 => println!("k = 1: fewer than 3 policies"),
        ChosenBy::Silhouette if k.k == 1 => println!(
            "k = 1: no silhouette above {} ({})",
            analysis::MIN_SILHOUETTE,
            if tried.is_empty() { "none tried".into() } else { tried }
        ),
        ChosenBy::Silhouette => println!("k = {} by the largest silhouette ({tried})", k.k),
    }
    let (what, known) = match args.split {
        SplitBy::None => ("", n),
        SplitBy::Lineage => ("lineage", origins.iter().filter(|o| o.lineage.is_some()).count()),
        SplitBy::Task => ("task", origins.iter().filter(|o| o.task.is_some()).count()),
    };
    if known < n {
        println!("{what} unknown for {} of {n} policies (run made before it was recorded): kept together", n - known);
    }
    if k.split_families > 0 {
        println!("{} clusters split by {what}: {} families", k.k, result.families.len());
    }
    for (f, family) in result.families.iter().enumerate() {
        let shown: Vec<String> = family.anchors.iter().take(12).map(u64::to_string).collect();
        let more = if family.anchors.len() > 12 { ", …" } else { "" };
        let ranges: Vec<String> = names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                let values = result.policies.iter().filter(|p| p.family == f).map(|p| p.objectives[j]);
                let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
                format!("{name} {lo:.2}..{hi:.2}")
            })
            .collect();
        let pieces = match family.simplices.first().map(Vec::len) {
            Some(3) => format!("{} triangles", family.simplices.len()),
            Some(_) => format!("{} segments", family.simplices.len()),
            None => "no simplex".into(),
        };
        let first = result.policies.iter().find(|p| p.family == f);
        let origin = match (args.split, first.and_then(|p| p.lineage), first.and_then(|p| p.task)) {
            (SplitBy::Lineage, Some(l), _) => format!(" (lineage {l})"),
            (SplitBy::Task, Some(l), Some((g, t))) => format!(" (lineage {l}, generation {g} task {t})"),
            _ => String::new(),
        };
        println!(
            "family {f}{origin}: {} anchors [{}{more}], {}, {pieces}",
            family.anchors.len(),
            shown.join(", "),
            ranges.join(", ")
        );
    }
    println!("analysis written to {}", path.display());
    Ok(ExitCode::SUCCESS)
}
