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
    /// How many times a simplex that misses is split at its edges' midpoints, at most.
    refine_depth: usize,
    /// Points whose episodes spread more than this (‖sd‖/‖mean‖) were dropped; `null`: no limit.
    max_spread: Option<f64>,
    /// Midpoints measured and admitted to the front (the file holds those a kept simplex uses).
    blends_measured: usize,
    simplices: Vec<SidecarSimplex>,
}

/// A simplex checked at its centre and halfway from it to each vertex.
#[derive(Serialize, Clone)]
struct SidecarSimplex {
    /// The file's family.
    family: usize,
    /// 0 for a simplex of the analysis, d for a part of one split d times.
    depth: usize,
    /// Each vertex as archived policies with barycentric coordinates (one `[id, 1.0]` for an
    /// anchor; a midpoint's two halves, and so on).
    vertices: Vec<Vec<(u64, f64)>>,
    /// The blends tried.
    points: Vec<SidecarProbe>,
    /// The largest of their errors.
    error: f64,
    /// In the file (error within the tolerance).
    kept: bool,
    /// `"kept"`, `"split"` (its parts follow, one depth deeper) or `"left out"` (its vertices
    /// stay points of the front).
    outcome: &'static str,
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
    /// The analysis's family.
    family: usize,
    /// The archived policy; `null` for a measured blend.
    policy: Option<u64>,
    /// The archived policies it is made of, with barycentric coordinates (`[[policy, 1.0]]` for
    /// a policy).
    blend_of: Vec<(u64, f64)>,
    /// Mean over the episodes: the objectives the file promises.
    objectives: Vec<f64>,
    /// Standard deviation over the episodes (0 for one episode).
    sd: Vec<f64>,
    /// F(π) as the run archived it (its own evaluation episodes); `null` for a blend.
    archived: Option<Vec<f64>>,
}

/// A point of the exported front: a kept anchor, or a measured blend of two of a family's nodes.
struct Node<'p> {
    /// The policy that gives it its shape (itself, or one of those it blends).
    policy: &'p Policy,
    /// Observation mean, σ⁻¹ and parameters, as the runtime runs it.
    record: Vec<f32>,
    weight: Weight,
    row: SidecarAnchor,
}

/// The edges of a simplex in the order its split names the midpoints: ab (segment); ab, bc, ca.
fn edges(simplex: &[usize]) -> Vec<(usize, usize)> {
    match *simplex {
        [a, b] => vec![(a, b)],
        [a, b, c] => vec![(a, b), (b, c), (c, a)],
        _ => Vec::new(),
    }
}

/// Measures the halfway blend of family `f`'s nodes `u` and `v` and adds it as a node where it
/// may join the front (see the refinement in [`from_run`]); its index, or `None`.
#[allow(clippy::too_many_arguments)]
fn midpoint(
    nodes: &mut [Vec<Node<'_>>],
    f: usize,
    (u, v): (usize, usize),
    m: usize,
    shape: &pgmorl_format::PolicyShape<'_>,
    env: &mut dyn MoEnv,
    episodes: usize,
    seed: u64,
    max_spread: Option<f64>,
) -> Result<Option<usize>> {
    let (a, b) = (&nodes[f][u], &nodes[f][v]);
    let record: Vec<f32> = a.record.iter().zip(&b.record).map(|(x, y)| 0.5 * x + 0.5 * y).collect();
    let each = crate::verify_cli::blend_each(shape, &[&record], &[1.0], env, episodes, seed)?;
    let objectives = crate::verify_cli::mean(&each, m);
    let sd = sd_of(&each, &objectives);
    let between = m != 2 || {
        let (lo, hi) = (a.row.objectives[0].min(b.row.objectives[0]), a.row.objectives[0].max(b.row.objectives[0]));
        lo < objectives[0] && objectives[0] < hi
    };
    let clash = nodes.iter().flatten().any(|n| {
        metrics::dominates(&n.row.objectives, &objectives) || metrics::dominates(&objectives, &n.row.objectives)
    });
    let scattered = too_spread(max_spread, &objectives, &sd);
    println!(
        "    midpoint of {} and {}: {}{}",
        fmt_vertex(&a.row.blend_of),
        fmt_vertex(&b.row.blend_of),
        fmt_pm(&objectives, &sd),
        if scattered {
            ": its episodes spread more than --max-spread"
        } else if clash {
            ": not on the front (dominated, or dominating a point of it)"
        } else if !between {
            ": not between its ends"
        } else {
            ""
        }
    );
    if scattered || clash || !between {
        return Ok(None);
    }
    let mut blend_of: Vec<(u64, f64)> = Vec::new();
    for &(p, c) in a.row.blend_of.iter().chain(&b.row.blend_of) {
        match blend_of.iter_mut().find(|(q, _)| *q == p) {
            Some((_, total)) => *total += 0.5 * c,
            None => blend_of.push((p, 0.5 * c)),
        }
    }
    blend_of.sort_by_key(|&(p, _)| p);
    let w: Vec<f32> = a.weight.as_slice().iter().zip(b.weight.as_slice()).map(|(x, y)| 0.5 * x + 0.5 * y).collect();
    let node = Node {
        policy: a.policy,
        record,
        weight: Weight::new(&w)?,
        row: SidecarAnchor { family: a.row.family, policy: None, blend_of, objectives, sd, archived: None },
    };
    nodes[f].push(node);
    Ok(Some(nodes[f].len() - 1))
}

/// Sample standard deviation per objective (0 for fewer than two episodes).
fn sd_of(each: &[Vec<f64>], mean: &[f64]) -> Vec<f64> {
    let k = each.len() as f64;
    (0..mean.len())
        .map(|j| {
            if each.len() < 2 {
                return 0.0;
            }
            (each.iter().map(|e| (e[j] - mean[j]).powi(2)).sum::<f64>() / (k - 1.0)).sqrt()
        })
        .collect()
}

/// `12` for a policy, `(0.75·12 + 0.25·31)` for a blend.
fn fmt_vertex(blend_of: &[(u64, f64)]) -> String {
    match blend_of {
        [(p, _)] => p.to_string(),
        parts => format!("({})", parts.iter().map(|(p, c)| format!("{c:.3}·{p}")).collect::<Vec<_>>().join(" + ")),
    }
}

/// The settings of `pgmorl export RUN`.
pub struct FromRun<'a> {
    pub run: &'a Path,
    pub out: &'a Path,
    pub episodes: usize,
    pub seed: Option<u64>,
    /// Evaluate from the deterministic reset (`Some(true)`), the noisy one (`Some(false)`), or
    /// the one the run evaluated from (`None`).
    pub deterministic_reset: Option<bool>,
    /// Relative error (a fraction) above which a simplex is split, or left out.
    pub simplex_tolerance: f64,
    /// How many times a simplex that misses is split at its edges' midpoints, at most.
    pub refine_depth: usize,
    /// Largest relative spread ‖sd‖/‖mean‖ (a fraction) of a point's episodes; `None`: no limit.
    pub max_spread: Option<f64>,
}

/// ‖sd‖ / ‖mean‖ of a point's objectives over its episodes.
fn spread(mean: &[f64], sd: &[f64]) -> f64 {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    norm(sd) / norm(mean).max(f64::MIN_POSITIVE)
}

/// Whether a point's episodes spread more than `--max-spread` allows.
fn too_spread(max_spread: Option<f64>, mean: &[f64], sd: &[f64]) -> bool {
    max_spread.is_some_and(|limit| spread(mean, sd) > limit)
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
    // By default a run is exported from the reset it was evaluated from.
    let deterministic = args.deterministic_reset.unwrap_or(state.config.mopg.eval_deterministic_reset);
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
            let mean = crate::verify_cli::mean(&each, m);
            let sd = sd_of(&each, &mean);
            println!(
                "  family {f} policy {id}: {} (archived {})",
                fmt_pm(&mean, &sd),
                archived.objectives.iter().map(|v| format!("{v:.1}")).collect::<Vec<_>>().join(", ")
            );
            let row = SidecarAnchor {
                family: f,
                policy: Some(id),
                blend_of: vec![(id, 1.0)],
                objectives: mean,
                sd,
                archived: Some(archived.objectives.clone()),
            };
            members.push(Measured { family: f, policy_id: id, policy, weight, row });
        }
        measured.push(members);
    }

    // Only reliable (`--max-spread`) and non-dominated anchors, by the measured objectives over
    // the whole file; an unreliable anchor's mean dominates nothing.
    let unreliable = |row: &SidecarAnchor| too_spread(args.max_spread, &row.objectives, &row.sd);
    let all: Vec<Vec<f64>> =
        measured.iter().flatten().filter(|a| !unreliable(&a.row)).map(|a| a.row.objectives.clone()).collect();
    let mut dropped = Vec::new();
    // The file's families as nodes (the kept anchors, later also measured blends) and simplices
    // over them (family-local node indices).
    let mut nodes: Vec<Vec<Node>> = Vec::new();
    let mut analysed: Vec<Vec<Vec<usize>>> = Vec::new();
    for (members, family) in measured.iter().zip(&analysis.families) {
        let mut local = vec![None; members.len()];
        let mut kept = Vec::new();
        for (i, a) in members.iter().enumerate() {
            if unreliable(&a.row) {
                println!(
                    "  dropped family {} policy {}: its episodes spread {:.1} % (--max-spread; measured {})",
                    a.family,
                    a.policy_id,
                    100.0 * spread(&a.row.objectives, &a.row.sd),
                    fmt_pm(&a.row.objectives, &a.row.sd)
                );
                dropped.push(a.row.clone());
                continue;
            }
            if all.iter().any(|o| metrics::dominates(o, &a.row.objectives)) {
                println!(
                    "  dropped family {} policy {}: dominated (measured {})",
                    a.family,
                    a.policy_id,
                    fmt_pm(&a.row.objectives, &a.row.sd)
                );
                dropped.push(a.row.clone());
                continue;
            }
            local[i] = Some(kept.len());
            kept.push(Node {
                policy: &a.policy,
                record: a.policy.record()?,
                weight: a.weight.clone(),
                row: a.row.clone(),
            });
        }
        if kept.is_empty() {
            continue;
        }
        let simplices = if m == 2 {
            // A chain along the measured front: sort by the first objective, join neighbours.
            kept.sort_by(|a, b| a.row.objectives[0].total_cmp(&b.row.objectives[0]));
            (1..kept.len()).map(|i| vec![i - 1, i]).collect()
        } else {
            // The analysis's triangulation, less the simplices that lost a vertex (an anchor left
            // without one is a lone point of the front, FORMAT.md §9).
            family
                .simplices
                .iter()
                .filter_map(|s| s.iter().map(|&v| local.get(v as usize).copied().flatten()).collect())
                .collect()
        };
        nodes.push(kept);
        analysed.push(simplices);
    }
    let Some(first) = nodes.iter().flatten().next() else {
        return Err(usage("every anchor of the analysis was dropped; nothing to export"));
    };

    // The promise between the anchors, measured: blends of each simplex's anchors (the runtime's
    // MLP) at its centre and halfway to each vertex, over the same episodes. Parameters need not
    // interpolate (paper §3.5: only a family's do, and siblings trained under different weights
    // drift apart): a simplex whose blends miss what it promises by more than the tolerance is
    // split at the midpoints of its edges, blends measured as points of the front of their own,
    // and its parts are checked in turn, `refine_depth` times at most. A midpoint joins the front
    // only where no node dominates it and it dominates none (for 2 objectives, also only between
    // its edge's ends, so the chain stays a chain); a simplex that cannot be split, or whose parts
    // still miss at the last depth, is left out, and its vertices stay points of the front.
    let mut checked = Vec::new();
    let mut kept_simplices: Vec<Vec<Vec<usize>>> = vec![Vec::new(); nodes.len()];
    let mut env_for_blends = maker()?;
    let shape = first.policy.shape(true);
    for f in 0..nodes.len() {
        let mut midpoints: std::collections::BTreeMap<(usize, usize), Option<usize>> = Default::default();
        let mut todo: Vec<(Vec<usize>, usize)> = analysed[f].iter().rev().map(|s| (s.clone(), 0)).collect();
        while let Some((simplex, depth)) = todo.pop() {
            let k = simplex.len();
            // The centre, and halfway from the centre to each vertex (a segment: λ = ¼, ½, ¾).
            let centre = vec![1.0 / k as f64; k];
            let mut probes = vec![centre.clone()];
            for v in 0..k {
                probes.push((0..k).map(|u| 0.5 * centre[u] + if u == v { 0.5 } else { 0.0 }).collect());
            }
            let records: Vec<&[f32]> = simplex.iter().map(|&v| nodes[f][v].record.as_slice()).collect();
            let mut points = Vec::new();
            for lambda in probes {
                let coords: Vec<f32> = lambda.iter().map(|&l| l as f32).collect();
                let each = crate::verify_cli::blend_each(
                    &shape,
                    &records,
                    &coords,
                    env_for_blends.as_mut(),
                    args.episodes,
                    seed,
                )?;
                let achieved = crate::verify_cli::mean(&each, m);
                let predicted: Vec<f64> = (0..m)
                    .map(|j| simplex.iter().zip(&lambda).map(|(&v, l)| l * nodes[f][v].row.objectives[j]).sum())
                    .collect();
                let error = crate::verify_cli::relative_error(&predicted, &achieved);
                points.push(SidecarProbe { coords: lambda, predicted, achieved, error });
            }
            let error = points.iter().map(|p| p.error).fold(0.0, f64::max);
            let kept = error <= args.simplex_tolerance;
            let vertices: Vec<Vec<(u64, f64)>> = simplex.iter().map(|&v| nodes[f][v].row.blend_of.clone()).collect();
            let mut outcome = if kept { "kept" } else { "left out" };
            if kept {
                kept_simplices[f].push(simplex.clone());
            } else if depth < args.refine_depth {
                // Split at the midpoint of every edge (measured once per edge).
                let mut mids = Vec::new();
                for (u, v) in edges(&simplex) {
                    let key = (u.min(v), u.max(v));
                    let mid = match midpoints.get(&key) {
                        Some(&mid) => mid,
                        None => {
                            let mid = midpoint(
                                &mut nodes,
                                f,
                                key,
                                m,
                                &shape,
                                env_for_blends.as_mut(),
                                args.episodes,
                                seed,
                                args.max_spread,
                            )?;
                            midpoints.insert(key, mid);
                            mid
                        }
                    };
                    mids.push(mid);
                }
                if let Some(mids) = mids.into_iter().collect::<Option<Vec<usize>>>() {
                    outcome = "split";
                    let parts: Vec<Vec<usize>> = match (simplex.as_slice(), mids.as_slice()) {
                        (&[a, b], &[ab]) => vec![vec![a, ab], vec![ab, b]],
                        // Edges ab, bc, ca: three corner triangles and the middle one.
                        (&[a, b, c], &[ab, bc, ca]) => {
                            vec![vec![a, ab, ca], vec![ab, b, bc], vec![ca, bc, c], vec![ab, bc, ca]]
                        }
                        _ => Vec::new(),
                    };
                    todo.extend(parts.into_iter().rev().map(|p| (p, depth + 1)));
                }
            }
            let errors: Vec<String> = points.iter().map(|p| format!("{:.2}", 100.0 * p.error)).collect();
            println!(
                "  family {f} simplex {}: blends at {} points miss by {} %{}",
                vertices.iter().map(|v| fmt_vertex(v)).collect::<Vec<_>>().join(" – "),
                points.len(),
                errors.join(", "),
                match outcome {
                    "kept" => "",
                    "split" => ": split at its midpoints",
                    _ => ": left out",
                }
            );
            checked.push(SidecarSimplex { family: f, depth, vertices, points, error, kept, outcome });
        }
    }
    let left_out = checked.iter().filter(|c| c.outcome == "left out").count();

    // The file: every family's anchors and the blends its kept simplices use (a 2-objective chain
    // in the order of the first objective again), with the kept simplices.
    let mut kept_rows = Vec::new();
    let mut order: Vec<Vec<usize>> = Vec::new();
    for (f, family) in nodes.iter().enumerate() {
        let mut keep: Vec<usize> = (0..family.len())
            .filter(|&i| family[i].row.policy.is_some() || kept_simplices[f].iter().any(|s| s.contains(&i)))
            .collect();
        if m == 2 {
            keep.sort_by(|&a, &b| family[a].row.objectives[0].total_cmp(&family[b].row.objectives[0]));
        }
        kept_rows.extend(keep.iter().map(|&i| family[i].row.clone()));
        order.push(keep);
    }
    let families: Vec<ExportFamily<'_>> = nodes
        .iter()
        .zip(&order)
        .zip(&kept_simplices)
        .map(|((family, keep), simplices)| {
            let position = |i: usize| keep.iter().position(|&k| k == i).unwrap_or(0) as u16;
            ExportFamily {
                anchors: keep
                    .iter()
                    .map(|&i| {
                        let n = &family[i];
                        Anchor {
                            policy: n.policy,
                            objectives: &n.row.objectives,
                            weight: &n.weight,
                            record: n.row.policy.is_none().then_some(n.record.as_slice()),
                        }
                    })
                    .collect(),
                simplices: simplices.iter().map(|s| s.iter().map(|&v| position(v)).collect()).collect(),
            }
        })
        .collect();
    let bytes = export::encode_families(&env, spec.objective_names, &families)?;
    let points: Vec<&[f64]> = families.iter().flat_map(|f| f.anchors.iter().map(|a| a.objectives)).collect();
    let reference = export::reference_point(&points);
    export::write_atomically(args.out, &bytes).with_context(|| format!("--out {}", args.out.display()))?;
    let sidecar = Sidecar {
        format: "pgmorl-export/2",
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
        refine_depth: args.refine_depth,
        max_spread: args.max_spread,
        blends_measured: nodes.iter().flatten().filter(|n| n.row.policy.is_none()).count(),
        simplices: checked,
    };
    let side = sidecar_path(args.out);
    let json = serde_json::to_string_pretty(&sidecar)?;
    export::write_atomically(&side, json.as_bytes()).with_context(|| format!("writing {}", side.display()))?;
    let origin = vec![0.0; m];
    println!(
        "family file written to {}: {} families, {} anchors ({} of them measured blends; {} dropped as dominated{}), {} simplices ({left_out} left out: blend error above {:.1} %), {} bytes; hypervolume {:.4e} (reference point 0), sparsity {:.4e}",
        args.out.display(),
        families.len(),
        points.len(),
        sidecar.anchors.iter().filter(|a| a.policy.is_none()).count(),
        sidecar.dropped.len(),
        if args.max_spread.is_some() { " or spread" } else { "" },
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
