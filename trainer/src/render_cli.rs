//! `pgmorl render FILE --env NAME --weight W --out gait.gif`: what a preference does, as an animated
//! GIF of the robot driven by the runtime (the code the robot runs) from the family file, drawn by
//! the environments' renderer (planar robots).

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use pgmorl_envs::{Frame, MoEnv, PlanarEnv, RenderOptions, render};
use pgmorl_format::{AlignedBytes, FamilyFile};
use pgmorl_runtime::Runtime;
use pgmorl_trainer::policy::MAX_WIDTH;
use pgmorl_trainer::{Weight, mopg};

use crate::usage;

/// The command line of `pgmorl render`.
#[derive(clap::Args)]
pub struct Args {
    /// The family file.
    pub file: PathBuf,
    /// Environment name (a planar robot: hopper, hopper-3obj, halfcheetah, walker2d, swimmer).
    #[arg(long)]
    pub env: String,
    /// The preference, comma-separated (default: equal weights).
    #[arg(long)]
    pub weight: Option<String>,
    /// The GIF to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Control steps to run at most (the episode may end earlier).
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// Draw every this many control steps.
    #[arg(long, default_value_t = 2)]
    pub every: usize,
    /// Seed of the episode's initial state (`mopg::eval_seed(seed, 0)`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(args: Args) -> Result<()> {
    if args.every == 0 || args.steps == 0 {
        return Err(usage("--steps and --every must be at least 1"));
    }
    let bytes = AlignedBytes::read(&args.file).map_err(|e| usage(format!("{}: {e}", args.file.display())))?;
    let file = FamilyFile::parse(bytes.as_bytes())
        .map_err(|e| usage(format!("{}: not a valid family file: {e:?}", args.file.display())))?;
    let mut env = PlanarEnv::new(&args.env)
        .map_err(|e| usage(format!("--env {}: {e} (rendering draws the planar robots)", args.env)))?;
    let spec = env.spec().clone();
    if file.num_objectives() != spec.num_objectives
        || file.architecture().input() != spec.obs_dim
        || file.architecture().output() != spec.act_dim
    {
        return Err(usage(format!("{} does not fit --env {}", args.file.display(), args.env)));
    }
    let mut rt = Runtime::<MAX_WIDTH>::streamed(file).map_err(|e| anyhow!("the runtime rejects the file: {e}"))?;
    if let Some(w) = &args.weight {
        let w = Weight::parse(w).map_err(|e| usage(format!("--weight {w}: {e}")))?;
        rt.set_preference(w.as_slice()).map_err(|e| usage(format!("--weight: {e}")))?;
    }
    let sel = rt.selection().clone();
    let opts = RenderOptions::default();
    let mut obs = env.reset(mopg::eval_seed(args.seed, 0));
    let mut frames = vec![Frame::of(&env)];
    let mut action = vec![0.0f32; spec.act_dim];
    let mut total = vec![0.0f64; spec.num_objectives];
    let mut steps = 0;
    for t in 0..args.steps.min(spec.horizon) {
        rt.act(&obs, &mut action).map_err(|e| anyhow!("act: {e}"))?;
        let step = env.step(&action)?;
        steps += 1;
        for (a, r) in total.iter_mut().zip(&step.rewards) {
            *a += f64::from(*r);
        }
        obs = step.obs;
        if (t + 1) % args.every == 0 {
            frames.push(Frame::of(&env));
        }
        if step.terminated || step.truncated {
            break;
        }
    }
    // One frame per `every` control steps, played at the simulated speed.
    let delay = ((spec.control_dt * args.every as f32) * 100.0).round().max(2.0) as u16;
    let gif = encode_gif(&frames, &opts, delay)?;
    pgmorl_trainer::run_dir::write_atomically(&args.out, &gif)
        .with_context(|| format!("--out {}", args.out.display()))?;
    let fmt = |v: &[f32]| v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(", ");
    println!(
        "family {} simplex {:?} λ ({}), predicted objectives ({}); this episode: {} steps, returns ({})",
        sel.family,
        sel.simplex,
        fmt(&sel.coords),
        fmt(&sel.objectives),
        steps,
        total.iter().map(|x| format!("{x:.1}")).collect::<Vec<_>>().join(", ")
    );
    println!("wrote {} ({} frames)", args.out.display(), frames.len());
    Ok(())
}

/// An animated GIF (looping) of `frames`, `delay` hundredths of a second each.
fn encode_gif(frames: &[Frame], opts: &RenderOptions, delay: u16) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let (w, h) = (u16::try_from(opts.width)?, u16::try_from(opts.height)?);
    {
        let mut encoder = gif::Encoder::new(&mut out, w, h, &[]).map_err(|e| anyhow!("gif: {e}"))?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| anyhow!("gif: {e}"))?;
        for frame in frames {
            let image = render(frame, opts);
            // NeuQuant to 256 colours; speed 10 is plenty for flat-shaded capsules.
            let mut f = gif::Frame::from_rgb_speed(w, h, &image.rgb, 10);
            f.delay = delay;
            encoder.write_frame(&f).map_err(|e| anyhow!("gif: {e}"))?;
        }
    }
    Ok(out)
}
