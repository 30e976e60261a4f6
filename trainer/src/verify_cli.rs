//! `pgmorl verify FILE --env NAME`: does the continuous front of a family file do what it promises?
//! Samples points along every family's simplices, moves the runtime there (`set_target` at the
//! point's predicted objectives, the robot's own query path), runs its blended policy for K episodes
//! and reports the relative error `|F_achieved − F_predicted| / |F_predicted|` (Euclidean norms) per
//! point: median, 90th percentile and maximum. The same for the anchors alone (the noise floor of K
//! episodes) and for halfway blends across families (large errors there are the paper's evidence
//! that families are disjoint in parameter space, §4.3.2).

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use pgmorl_envs::MoEnv;
use pgmorl_format::{AlignedBytes, FamilyFile, PolicyShape};
use pgmorl_runtime::{Runtime, Scratch, mlp};
use pgmorl_trainer::mopg;
use pgmorl_trainer::policy::MAX_WIDTH;

use crate::{make_env, usage};

/// The command line of `pgmorl verify`.
#[derive(clap::Args)]
pub struct Args {
    /// The family file.
    pub file: PathBuf,
    /// Environment name.
    #[arg(long)]
    pub env: String,
    /// Points sampled on the continuous front (spread over the simplices by their size).
    #[arg(long, default_value_t = 20)]
    pub points: usize,
    /// Evaluation episodes per point.
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Seed of the sampled points and of the episodes' initial states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evaluate from PGMORL's deterministic reset (planar robots).
    #[arg(long)]
    pub deterministic_reset: bool,
}

/// One verified point: what the file predicts there and what the robot achieved.
struct Checked {
    label: String,
    predicted: Vec<f64>,
    achieved: Vec<f64>,
}

impl Checked {
    fn error(&self) -> f64 {
        relative_error(&self.predicted, &self.achieved)
    }
}

/// ‖achieved − predicted‖ / ‖predicted‖ (Euclidean): the error `verify` and `export` report.
pub(crate) fn relative_error(predicted: &[f64], achieved: &[f64]) -> f64 {
    let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
    let diff = norm(&mut predicted.iter().zip(achieved).map(|(p, a)| a - p));
    diff / norm(&mut predicted.iter().copied()).max(f64::MIN_POSITIVE)
}

/// The objectives of each of `k` episodes of the blend of `records` with barycentric `coords` (the
/// runtime's MLP, as on the robot), episode `e` reset with `mopg::eval_seed(seed, e)`.
pub(crate) fn blend_each(
    shape: &PolicyShape<'_>,
    records: &[&[f32]],
    coords: &[f32],
    env: &mut dyn MoEnv,
    k: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>> {
    let mut scratch = Scratch::<MAX_WIDTH>::new();
    let mut act = |obs: &[f32], action: &mut [f32]| {
        mlp::act_blend(shape, records, coords, obs, action, &mut scratch).map_err(|e| anyhow!("act: {e}"))
    };
    episodes_each(env, &mut act, k, seed)
}

pub fn run(args: Args) -> Result<()> {
    if args.episodes == 0 {
        return Err(usage("--episodes must be at least 1"));
    }
    let bytes = AlignedBytes::read(&args.file).map_err(|e| usage(format!("{}: {e}", args.file.display())))?;
    let file = FamilyFile::parse(bytes.as_bytes())
        .map_err(|e| usage(format!("{}: not a valid family file: {e:?}", args.file.display())))?;
    let spec = make_env(&args.env).map_err(|e| usage(format!("--env {}: {e}", args.env)))?.spec().clone();
    if file.num_objectives() != spec.num_objectives
        || file.architecture().input() != spec.obs_dim
        || file.architecture().output() != spec.act_dim
    {
        return Err(usage(format!(
            "{} does not fit --env {} (objectives, observation or action dimension differ)",
            args.file.display(),
            args.env
        )));
    }
    warn_other_env(&args.file, file.env(), &args.env);
    let deterministic = args.deterministic_reset;
    let maker = crate::export_cli::env_maker(&args.env, deterministic)?;
    let mut env = maker()?;
    let m = file.num_objectives();
    let run = |records: &[&[f32]], coords: &[f32], env: &mut Box<dyn MoEnv>| -> Result<Vec<f64>> {
        Ok(mean(&blend_each(&file.shape(), records, coords, env.as_mut(), args.episodes, args.seed)?, m))
    };
    let k = args.episodes;
    println!(
        "verifying {} ({} families, {} anchors) on {}: {k} episodes per point{}",
        args.file.display(),
        file.num_families(),
        file.num_anchors(),
        args.env,
        if deterministic { ", deterministic reset" } else { "" }
    );

    // The anchors alone: the noise floor.
    let mut anchors = Vec::new();
    for a in 0..file.num_anchors() {
        let anchor = file.anchor(a).context("anchor")?;
        let achieved = run(&[anchor.record], &[1.0], &mut env)?;
        anchors.push(Checked {
            label: format!("anchor {a}"),
            predicted: anchor.objectives.iter().map(|&v| f64::from(v)).collect(),
            achieved,
        });
    }

    // Points on the front, through the runtime's own query (set_target) and act.
    let simplices = all_simplices(&file);
    let mut front = Vec::new();
    if simplices.is_empty() {
        println!("the file has no simplices: its front is its anchors");
    } else {
        let mut rng = pgmorl_trainer::Rng::new(args.seed);
        let sizes: Vec<f64> = simplices.iter().map(|s| size(&file, s)).collect();
        let total: f64 = sizes.iter().sum();
        let mut rt = Runtime::<MAX_WIDTH>::streamed(file).map_err(|e| anyhow!("the runtime rejects the file: {e}"))?;
        for p in 0..args.points {
            // A simplex by size (uniform on the front), a uniform point inside it, away from vertices.
            let mut pick = rng.uniform() * total;
            let mut s = 0;
            while s + 1 < simplices.len() && pick >= sizes[s] {
                pick -= sizes[s];
                s += 1;
            }
            let vertices = &simplices[s].1;
            let mut lambda: Vec<f64> = vertices.iter().map(|_| -rng.uniform().max(1e-12).ln()).collect();
            let sum: f64 = lambda.iter().sum();
            lambda.iter_mut().for_each(|l| *l = 0.1 / vertices.len() as f64 + 0.9 * *l / sum);
            let target: Vec<f32> = (0..m)
                .map(|j| {
                    vertices
                        .iter()
                        .zip(&lambda)
                        .map(|(&v, l)| l * f64::from(file.anchor(v).map_or(0.0, |a| a.objectives[j])))
                        .sum::<f64>() as f32
                })
                .collect();
            let sel = rt.set_target(&target).map_err(|e| anyhow!("set_target: {e}"))?.clone();
            let predicted: Vec<f64> = sel.objectives.iter().map(|&v| f64::from(v)).collect();
            let mut act = |obs: &[f32], action: &mut [f32]| rt.act(obs, action).map_err(|e| anyhow!("act: {e}"));
            let achieved = episodes(env.as_mut(), &mut act, k, args.seed)?;
            let coords: Vec<String> = sel.coords.iter().map(|c| format!("{c:.2}")).collect();
            front.push(Checked {
                label: format!("point {p}: family {} simplex {:?} λ ({})", sel.family, sel.simplex, coords.join(", ")),
                predicted,
                achieved,
            });
        }
    }

    // Halfway blends across families: each pair's nearest anchors (scaled objective space).
    let mut across = Vec::new();
    for f in 0..file.num_families() {
        for g in f + 1..file.num_families() {
            let (a, b) = nearest_pair(&file, f, g);
            let (fa, fb) = (file.anchor(a).context("anchor")?, file.anchor(b).context("anchor")?);
            let achieved = run(&[fa.record, fb.record], &[0.5, 0.5], &mut env)?;
            let predicted =
                (0..m).map(|j| 0.5 * f64::from(fa.objectives[j]) + 0.5 * f64::from(fb.objectives[j])).collect();
            across.push(Checked { label: format!("families {f}-{g}: anchors {a} and {b}"), predicted, achieved });
        }
    }

    for (title, group) in [
        ("anchors alone (the noise floor)", &anchors),
        ("points on the continuous front", &front),
        ("halfway blends across families", &across),
    ] {
        if group.is_empty() {
            continue;
        }
        println!("\n{title}:");
        for c in group.iter() {
            let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:.1}")).collect::<Vec<_>>().join(", ");
            println!(
                "  {:<48} predicted {:<24} achieved {:<24} error {:.2} %",
                c.label,
                fmt(&c.predicted),
                fmt(&c.achieved),
                100.0 * c.error()
            );
        }
        let mut e: Vec<f64> = group.iter().map(Checked::error).collect();
        e.sort_by(f64::total_cmp);
        let q = |p: f64| e[((p * (e.len() - 1) as f64).round() as usize).min(e.len() - 1)];
        println!(
            "  relative error over {} points: median {:.2} %, 90th percentile {:.2} %, max {:.2} %",
            e.len(),
            100.0 * q(0.5),
            100.0 * q(0.9),
            100.0 * e[e.len() - 1]
        );
    }
    Ok(())
}

/// A policy step: observation → action.
type Act<'a> = dyn FnMut(&[f32], &mut [f32]) -> Result<()> + 'a;

/// Says on stderr when a family file is run on another environment than the one it was exported
/// from (for instance `hopper` and `hopper-rapier-contacts`: the same robot, other contact physics).
/// That is allowed (a policy's transfer is worth measuring) but its predictions are the other's. The
/// former `-mujoco-contacts` names are the default robots' (`pgmorl_envs::MUJOCO_CONTACTS_SUFFIX`).
pub(crate) fn warn_other_env(path: &std::path::Path, file_env: &str, env: &str) {
    let canonical = |n: &'_ str| n.strip_suffix(pgmorl_envs::MUJOCO_CONTACTS_SUFFIX).unwrap_or(n).to_owned();
    if canonical(file_env) != canonical(env) {
        eprintln!(
            "warning: {} was exported from a run on {file_env}; --env {env} is another environment, so \
             the file's predictions are {file_env}'s",
            path.display()
        );
    }
}

/// Mean returns of `k` episodes of `act` in `env`, episode `e` reset with `mopg::eval_seed(seed, e)`.
fn episodes(env: &mut dyn MoEnv, act: &mut Act<'_>, k: usize, seed: u64) -> Result<Vec<f64>> {
    let each = episodes_each(env, act, k, seed)?;
    Ok(mean(&each, env.spec().num_objectives))
}

/// The mean over episodes of each of `m` objectives (zeros for no episodes).
pub(crate) fn mean(each: &[Vec<f64>], m: usize) -> Vec<f64> {
    let k = each.len().max(1) as f64;
    (0..m).map(|j| each.iter().map(|e| e[j]).sum::<f64>() / k).collect()
}

/// The returns of each of `k` episodes of `act` in `env`, episode `e` reset with `mopg::eval_seed(seed, e)`.
fn episodes_each(env: &mut dyn MoEnv, act: &mut Act<'_>, k: usize, seed: u64) -> Result<Vec<Vec<f64>>> {
    let spec = env.spec().clone();
    let mut all = Vec::with_capacity(k);
    let mut action = vec![0.0f32; spec.act_dim];
    for e in 0..k {
        let mut total = vec![0.0f64; spec.num_objectives];
        let mut obs = env.reset(mopg::eval_seed(seed, e));
        for _ in 0..spec.horizon.max(1) {
            act(&obs, &mut action)?;
            let step = env.step(&action)?;
            for (t, r) in total.iter_mut().zip(&step.rewards) {
                *t += f64::from(*r);
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        all.push(total);
    }
    Ok(all)
}

/// Every simplex of the file: (family, global anchor indices).
fn all_simplices(file: &FamilyFile<'_>) -> Vec<(usize, Vec<usize>)> {
    let mut out = Vec::new();
    for family in file.families() {
        for s in 0..family.num_simplices() {
            if let Some(simplex) = family.simplex(s) {
                out.push((
                    family.index(),
                    simplex.vertices().iter().map(|&v| family.first_anchor() + v as usize).collect(),
                ));
            }
        }
    }
    out
}

fn scaled(file: &FamilyFile<'_>, a: usize) -> Vec<f64> {
    let (r, s) = (file.reference_point(), file.objective_scale());
    file.anchor(a).map_or_else(Vec::new, |x| {
        x.objectives.iter().enumerate().map(|(j, &f)| f64::from((f - r[j]) / s[j])).collect()
    })
}

/// Length (segment) or area (triangle, and larger simplices by their first triangle) in scaled space.
fn size(file: &FamilyFile<'_>, (_, vertices): &(usize, Vec<usize>)) -> f64 {
    let z: Vec<Vec<f64>> = vertices.iter().map(|&v| scaled(file, v)).collect();
    let d = |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x - y).collect() };
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let u = d(&z[1], &z[0]);
    if z.len() == 2 {
        return dot(&u, &u).sqrt().max(1e-12);
    }
    let v = d(&z[2], &z[0]);
    (0.5 * (dot(&u, &u) * dot(&v, &v) - dot(&u, &v).powi(2)).max(0.0).sqrt()).max(1e-12)
}

/// The anchors of families `f` and `g` nearest to each other in scaled objective space.
fn nearest_pair(file: &FamilyFile<'_>, f: usize, g: usize) -> (usize, usize) {
    let range = |i: usize| file.family(i).map_or(0..0, |x| x.first_anchor()..x.first_anchor() + x.num_anchors());
    let mut best = (f64::INFINITY, 0, 0);
    for a in range(f) {
        for b in range(g) {
            let d: f64 = scaled(file, a).iter().zip(scaled(file, b)).map(|(x, y)| (x - y).powi(2)).sum();
            if d < best.0 {
                best = (d, a, b);
            }
        }
    }
    (best.1, best.2)
}
