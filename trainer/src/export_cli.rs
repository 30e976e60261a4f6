//! `pgmorl export RUN --out FILE`: the family file of a run's Pareto analysis (`analysis.json`, written
//! by `pgmorl analyze RUN`). Every anchor's objectives are re-measured as the mean of K stated
//! evaluation episodes, dominated anchors are dropped, the reference point is strictly below every
//! anchor (`export::reference_point`), and a sidecar `FILE.json` records how the predictions were
//! made (for `pgmorl verify`, and for anyone reading the file later).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use pgmorl_envs::{EnvError, MoEnv, PlanarEnv};
use pgmorl_trainer::export::{self, Anchor, ExportFamily};
use pgmorl_trainer::run_dir::RunDir;
use pgmorl_trainer::{Policy, Weight, evolution, metrics, mopg};
use serde::{Deserialize, Serialize};

use crate::{make_env, usage};

/// The part of `analysis.json` (format `pgmorl-analysis/1`) the exporter reads.
#[derive(Deserialize)]
struct AnalysisFile {
    format: String,
    families: Vec<AnalysisFamily>,
}

#[derive(Deserialize)]
struct AnalysisFamily {
    /// Policy ids in front order.
    anchors: Vec<u64>,
    /// Family-local indices.
    simplices: Vec<Vec<u16>>,
}

/// The sidecar `FILE.json`: how each anchor's predicted objectives were measured.
#[derive(Serialize)]
struct Sidecar<'a> {
    format: &'static str,
    run: String,
    env: &'a str,
    objective_names: &'a [&'a str],
    episodes: usize,
    seed: u64,
    deterministic_reset: bool,
    reference_point: Vec<f32>,
    reference_rule: &'static str,
    anchors: Vec<SidecarAnchor>,
    dropped: Vec<SidecarAnchor>,
    /// A simplex is kept when its blends (centre, and halfway to each vertex) achieve the
    /// objectives it promises within this relative error.
    simplex_tolerance: f64,
    simplices: Vec<SidecarSimplex>,
}

/// A simplex of the file checked at its centre and halfway from it to each vertex.
#[derive(Serialize, Clone)]
struct SidecarSimplex {
    family: usize,
    /// Policy ids of its anchors.
    policies: Vec<u64>,
    /// The blends tried.
    points: Vec<SidecarProbe>,
    /// The largest of their errors.
    error: f64,
    /// Kept in the file (error within the tolerance); otherwise its anchors stay as points.
    kept: bool,
}

/// One blend of a simplex's anchors.
#[derive(Serialize, Clone)]
struct SidecarProbe {
    /// Barycentric coordinates.
    coords: Vec<f64>,
    /// What the file promises there: the same combination of the anchors' objectives.
    predicted: Vec<f64>,
    /// The blend's objectives over the export's episodes.
    achieved: Vec<f64>,
    /// ‖achieved − predicted‖ / ‖predicted‖.
    error: f64,
}

#[derive(Serialize, Clone)]
struct SidecarAnchor {
    family: usize,
    policy: u64,
    /// Mean over the episodes: the objectives the file promises.
    objectives: Vec<f64>,
    /// Standard deviation over the episodes (0 for one episode).
    sd: Vec<f64>,
    /// F(π) as the run archived it (its own evaluation episodes).
    archived: Vec<f64>,
}

/// The settings of `pgmorl export RUN`.
pub struct FromRun<'a> {
    pub run: &'a Path,
    pub out: &'a Path,
    pub episodes: usize,
    pub seed: Option<u64>,
    pub deterministic_reset: bool,
    /// Relative error (a fraction) above which a simplex is left out.
    pub simplex_tolerance: f64,
}

pub fn from_run(args: FromRun<'_>) -> Result<()> {
    let run = args.run;
    let dir = RunDir::open(run).map_err(|e| usage(e.to_string()))?;
    let state = dir.read_checkpoint().map_err(|e| usage(e.to_string()))?;
    let path = run.join("analysis.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| usage(format!("{}: {e} (run `pgmorl analyze {}` first)", path.display(), run.display())))?;
    let analysis: AnalysisFile = serde_json::from_str(&text).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    if analysis.format != "pgmorl-analysis/1" {
        return Err(usage(format!("{}: format {:?}, expected \"pgmorl-analysis/1\"", path.display(), analysis.format)));
    }
    if args.episodes == 0 {
        return Err(usage("--episodes must be at least 1"));
    }
    let env = state.env.clone();
    let spec = make_env(&env).map_err(|e| usage(format!("the run's env {env}: {e}")))?.spec().clone();
    // A run evaluated from the deterministic reset is exported the same way.
    let deterministic = args.deterministic_reset || state.config.mopg.eval_deterministic_reset;
    let maker = env_maker(&env, deterministic)?;
    // Default: the run's own evaluation seed, so the first episodes are those the archive measured.
    let seed = args.seed.unwrap_or_else(|| evolution::eval_seed(state.seed));
    let m = spec.num_objectives;

    // Load and re-measure every anchor.
    struct Measured {
        family: usize,
        policy_id: u64,
        policy: Policy,
        weight: Weight,
        row: SidecarAnchor,
    }
    let total: usize = analysis.families.iter().map(|f| f.anchors.len()).sum();
    println!(
        "measuring {total} anchors of {} families: mean of {} evaluation episodes each (episode seeds from {seed}{})",
        analysis.families.len(),
        args.episodes,
        if deterministic { ", deterministic reset" } else { "" }
    );
    let mut measured: Vec<Vec<Measured>> = Vec::new();
    for (f, family) in analysis.families.iter().enumerate() {
        let mut members = Vec::new();
        for &id in &family.anchors {
            let archived =
                state.archive.iter().find(|a| a.policy == id).ok_or_else(|| {
                    usage(format!("analysis.json names policy {id}, which is not in the run's archive"))
                })?;
            let pdir = dir.policy(id);
            let policy = Policy::load(&pdir).with_context(|| format!("loading {}", pdir.display()))?;
            let weight = Weight::new(&archived.weight.iter().map(|&w| w as f32).collect::<Vec<_>>())
                .with_context(|| format!("weight of policy {id}"))?;
            let each = mopg::evaluate_each(&policy, &maker, args.episodes, seed)?;
            let k = each.len() as f64;
            let mean: Vec<f64> = (0..m).map(|j| each.iter().map(|e| e[j]).sum::<f64>() / k).collect();
            let sd: Vec<f64> = (0..m)
                .map(|j| {
                    if each.len() < 2 {
                        return 0.0;
                    }
                    (each.iter().map(|e| (e[j] - mean[j]).powi(2)).sum::<f64>() / (k - 1.0)).sqrt()
                })
                .collect();
            println!(
                "  family {f} policy {id}: {} (archived {})",
                fmt_pm(&mean, &sd),
                archived.objectives.iter().map(|v| format!("{v:.1}")).collect::<Vec<_>>().join(", ")
            );
            let row =
                SidecarAnchor { family: f, policy: id, objectives: mean, sd, archived: archived.objectives.clone() };
            members.push(Measured { family: f, policy_id: id, policy, weight, row });
        }
        measured.push(members);
    }

    // Only non-dominated anchors, by the measured objectives over the whole file.
    let all: Vec<Vec<f64>> = measured.iter().flatten().map(|a| a.row.objectives.clone()).collect();
    let mut dropped = Vec::new();
    let mut families: Vec<ExportFamily<'_>> = Vec::new();
    let mut kept_rows = Vec::new();
    for (members, family) in measured.iter().zip(&analysis.families) {
        let keep: Vec<bool> =
            members.iter().map(|a| !all.iter().any(|o| metrics::dominates(o, &a.row.objectives))).collect();
        let mut anchors = Vec::new();
        let mut local = vec![None; members.len()];
        for (i, a) in members.iter().enumerate() {
            if keep[i] {
                local[i] = Some(anchors.len() as u16);
                anchors.push(Anchor { policy: &a.policy, objectives: &a.row.objectives, weight: &a.weight });
                kept_rows.push(a.row.clone());
            } else {
                println!(
                    "  dropped family {} policy {}: dominated (measured {})",
                    a.family,
                    a.policy_id,
                    fmt_pm(&a.row.objectives, &a.row.sd)
                );
                dropped.push(a.row.clone());
            }
        }
        if anchors.is_empty() {
            continue;
        }
        let simplices = if m == 2 {
            // A chain along the measured front: sort by the first objective, join neighbours.
            let mut order: Vec<usize> = (0..anchors.len()).collect();
            order.sort_by(|&a, &b| anchors[a].objectives[0].total_cmp(&anchors[b].objectives[0]));
            anchors = order.iter().map(|&i| anchors[i]).collect();
            (1..anchors.len()).map(|i| vec![(i - 1) as u16, i as u16]).collect()
        } else {
            // The analysis's triangulation, less the simplices that lost a vertex (an anchor left
            // without one is a lone point of the front, FORMAT.md §9).
            family
                .simplices
                .iter()
                .filter_map(|s| {
                    s.iter().map(|&v| local.get(v as usize).copied().flatten()).collect::<Option<Vec<u16>>>()
                })
                .collect()
        };
        families.push(ExportFamily { anchors, simplices });
    }
    let mut bytes = export::encode_families(&env, spec.objective_names, &families)?;

    // The promise between the anchors, measured: blends of each simplex's anchors (the runtime's
    // MLP) at its centre and halfway to each vertex, over the same episodes. Parameters of policies from different lineages need
    // not interpolate (paper §3.5: only a family's do); a simplex whose blend misses what it
    // promises by more than the tolerance is left out, and its anchors stay points of the front.
    let mut checked = Vec::new();
    {
        let aligned = pgmorl_format::AlignedBytes::new(&bytes);
        let file = pgmorl_format::FamilyFile::parse(aligned.as_bytes())
            .map_err(|e| anyhow::anyhow!("the encoded file does not parse: {e:?}"))?;
        let mut env_for_blends = maker()?;
        let ids: Vec<Vec<u64>> = families
            .iter()
            .map(|f| {
                f.anchors
                    .iter()
                    .map(|a| {
                        measured.iter().flatten().find(|m| std::ptr::eq(&m.policy, a.policy)).map_or(0, |m| m.policy_id)
                    })
                    .collect()
            })
            .collect();
        for (f, family) in families.iter().enumerate() {
            let first = file.family(f).map(|x| x.first_anchor()).context("family")?;
            for simplex in &family.simplices {
                let global: Vec<usize> = simplex.iter().map(|&v| first + v as usize).collect();
                let anchors: Vec<_> =
                    global.iter().map(|&a| file.anchor(a)).collect::<Option<Vec<_>>>().context("anchor")?;
                let records: Vec<&[f32]> = anchors.iter().map(|a| a.record).collect();
                let k = records.len();
                // The centre, and halfway from the centre to each vertex (a segment: λ = ¼, ½, ¾).
                let centre = vec![1.0 / k as f64; k];
                let mut probes = vec![centre.clone()];
                for v in 0..k {
                    probes.push((0..k).map(|u| 0.5 * centre[u] + if u == v { 0.5 } else { 0.0 }).collect());
                }
                let mut points = Vec::new();
                for lambda in probes {
                    let coords: Vec<f32> = lambda.iter().map(|&l| l as f32).collect();
                    let achieved = crate::verify_cli::blend_episodes(
                        &file,
                        &records,
                        &coords,
                        env_for_blends.as_mut(),
                        args.episodes,
                        seed,
                    )?;
                    let predicted: Vec<f64> = (0..m)
                        .map(|j| anchors.iter().zip(&lambda).map(|(a, l)| l * f64::from(a.objectives[j])).sum())
                        .collect();
                    let error = crate::verify_cli::relative_error(&predicted, &achieved);
                    points.push(SidecarProbe { coords: lambda, predicted, achieved, error });
                }
                let error = points.iter().map(|p| p.error).fold(0.0, f64::max);
                let kept = error <= args.simplex_tolerance;
                let policies: Vec<u64> = simplex.iter().map(|&v| ids[f][v as usize]).collect();
                let errors: Vec<String> = points.iter().map(|p| format!("{:.2}", 100.0 * p.error)).collect();
                println!(
                    "  family {f} simplex of policies {policies:?}: blends at {} points miss by {} %{}",
                    points.len(),
                    errors.join(", "),
                    if kept { "" } else { ": left out" }
                );
                checked.push(SidecarSimplex { family: f, policies, points, error, kept });
            }
        }
    }
    let mut verdicts = checked.iter().map(|c| c.kept);
    let left_out = checked.iter().filter(|c| !c.kept).count();
    if left_out > 0 {
        for family in families.iter_mut() {
            family.simplices.retain(|_| verdicts.next().unwrap_or(true));
        }
        bytes = export::encode_families(&env, spec.objective_names, &families)?;
    }
    let points: Vec<&[f64]> = families.iter().flat_map(|f| f.anchors.iter().map(|a| a.objectives)).collect();
    let reference = export::reference_point(&points);
    export::write_atomically(args.out, &bytes).with_context(|| format!("--out {}", args.out.display()))?;
    let sidecar = Sidecar {
        format: "pgmorl-export/1",
        run: run.display().to_string(),
        env: &env,
        objective_names: spec.objective_names,
        episodes: args.episodes,
        seed,
        deterministic_reset: deterministic,
        reference_point: reference,
        reference_rule: "per objective: the anchors' minimum less 1% of their range",
        anchors: kept_rows,
        dropped,
        simplex_tolerance: args.simplex_tolerance,
        simplices: checked,
    };
    let side = sidecar_path(args.out);
    let json = serde_json::to_string_pretty(&sidecar)?;
    export::write_atomically(&side, json.as_bytes()).with_context(|| format!("writing {}", side.display()))?;
    let origin = vec![0.0; m];
    println!(
        "family file written to {}: {} families, {} anchors ({} dropped as dominated), {} simplices ({left_out} left out: blend error above {:.1} %), {} bytes; hypervolume {:.4e} (reference point 0), sparsity {:.4e}",
        args.out.display(),
        families.len(),
        points.len(),
        sidecar.dropped.len(),
        families.iter().map(|f| f.simplices.len()).sum::<usize>(),
        100.0 * args.simplex_tolerance,
        bytes.len(),
        metrics::hypervolume(&points, &origin)?,
        metrics::sparsity(&points)?
    );
    println!("how each anchor was measured: {}", side.display());
    Ok(())
}

/// The environment maker of an evaluation: `env` as registered, or with PGMORL's deterministic reset
/// (no initial-state noise; only the planar robots have it, a usage error otherwise).
pub fn env_maker(env: &str, deterministic: bool) -> Result<impl Fn() -> Result<Box<dyn MoEnv>, EnvError> + use<>> {
    if deterministic && PlanarEnv::new(env).is_err() {
        return Err(usage(format!("--deterministic-reset: {env} has no deterministic reset (the planar robots have)")));
    }
    let env = env.to_owned();
    Ok(move || -> Result<Box<dyn MoEnv>, EnvError> {
        if deterministic {
            let mut e = PlanarEnv::new(&env)?;
            e.set_reset_noise(0.0, 0.0);
            Ok(Box::new(e))
        } else {
            make_env(&env)
        }
    })
}

/// `FILE.json` beside `FILE`.
pub fn sidecar_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

fn fmt_pm(mean: &[f64], sd: &[f64]) -> String {
    mean.iter().zip(sd).map(|(m, s)| format!("{m:.1} ± {s:.1}")).collect::<Vec<_>>().join(", ")
}
