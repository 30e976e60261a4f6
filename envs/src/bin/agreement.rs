//! Runs one open-loop action program on one environment from PGMORL's deterministic reset and prints
//! the episode as JSON lines, for `scripts/agreement.py` (the agreement suite against MuJoCo, issue 12).
//!
//! ```text
//! agreement --env NAME [--horizon N] [--reset-noise P --seed S] [--through] [--rapier-contacts] < actions
//! ```
//!
//! `actions`: one control step per line, the action's components (normalised, in `[-1, 1]`; clipped
//! like every action) separated by spaces or commas. The episode ends at the environment's termination,
//! at its horizon (or `--horizon N`, if smaller) or at the end of the input. Each step prints
//! `{"t":1,"r":[...],"term":false,"pos":[...],"e":[...],"obs":[...]}`: the objectives of the step,
//! whether the termination rule fired, the energy (`MoEnv::energy`: kinetic, potential, motor work
//! since the reset), the observation after the step, and the torso position: MuJoCo's `qpos` for a planar robot (root x, root z, pitch,
//! hinges), the torso origin `[x, y, z]` for the Ant (x and y recovered from the speed objectives,
//! `x += (r_x − 1 + 0.5·Σa²)·dt`, z from the observation), `[x_COM, z]` for the Humanoid (the centre
//! of mass's x from its speed objective, `x += (r_0 − 3)/1.25·dt`, the torso height from the
//! observation). `--reset-noise P`
//! starts from `qpos` perturbed by U(±P) instead (the Ant and the Humanoid: root position and hinge
//! angles, not the root's quaternion; `MoEnv::set_position_noise`), drawn from `--seed S` (default
//! 0), for our own sensitivity. `--through` keeps stepping past the termination rule (the state of a flipped
//! HalfCheetah, for instance). `--rapier-contacts` simulates the contacts with
//! rapier's own model instead of MuJoCo's soft one, the default (`PlanarEnv::set_mujoco_contacts`; the Ant and the Humanoid: `ant-rapier-contacts`, `humanoid-rapier-contacts`). Bad arguments or input: one error line on stderr and exit status 2.

use std::io::{BufRead, Write};
use std::process::ExitCode;

use pgmorl_envs::{MoEnv, PlanarEnv, make};

const USAGE: &str = "usage: agreement --env NAME [--horizon N] [--reset-noise P --seed S] [--through] [--rapier-contacts] < actions (one step per line, components separated by spaces)";

struct Args {
    env: String,
    horizon: Option<usize>,
    noise: f32,
    seed: u64,
    through: bool,
    rapier_contacts: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut env = None;
    let mut horizon = None;
    let mut noise = 0.0f32;
    let mut seed = 0u64;
    let mut through = false;
    let mut rapier_contacts = false;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--env" => env = Some(it.next().ok_or("--env needs a value")?),
            "--horizon" => {
                let v = it.next().ok_or("--horizon needs a value")?;
                horizon = Some(v.parse::<usize>().map_err(|_| format!("--horizon: not a step count: {v:?}"))?);
            }
            "--reset-noise" => {
                let v = it.next().ok_or("--reset-noise needs a value")?;
                noise = v
                    .parse::<f32>()
                    .ok()
                    .filter(|p| p.is_finite() && *p >= 0.0)
                    .ok_or_else(|| format!("--reset-noise: not a non-negative number: {v:?}"))?;
            }
            "--seed" => {
                let v = it.next().ok_or("--seed needs a value")?;
                seed = v.parse::<u64>().map_err(|_| format!("--seed: not an integer: {v:?}"))?;
            }
            "--through" => through = true,
            "--rapier-contacts" => rapier_contacts = true,
            other => return Err(format!("unknown argument {other:?}; {USAGE}")),
        }
    }
    Ok(Args {
        env: env.ok_or_else(|| format!("--env is required; {USAGE}"))?,
        horizon,
        noise,
        seed,
        through,
        rapier_contacts,
    })
}

/// The environment being driven: planar robots expose `qpos`, the Ant and the Humanoid are read
/// through their objectives.
enum Driven {
    Planar(Box<PlanarEnv>),
    Other { env: Box<dyn MoEnv>, xy: [f64; 2], humanoid: bool },
}

fn json_floats(v: impl IntoIterator<Item = f64>) -> String {
    let items: Vec<String> =
        v.into_iter().map(|x| if x.is_finite() { format!("{x}") } else { "null".to_owned() }).collect();
    format!("[{}]", items.join(","))
}

fn run(args: &Args) -> Result<(), String> {
    let mut driven = match PlanarEnv::new(&args.env) {
        Ok(mut e) => {
            e.set_reset_noise(args.noise, 0.0);
            if args.rapier_contacts {
                e.set_mujoco_contacts(false);
            }
            e.reset(args.seed);
            Driven::Planar(Box::new(e))
        }
        Err(_) => {
            let robot = args.env.strip_suffix("-rapier-contacts").unwrap_or(&args.env);
            if robot != "ant" && robot != "humanoid" {
                return Err(format!("environment {:?} is not supported here (planar robots, ant, humanoid)", args.env));
            }
            let name = if args.rapier_contacts { format!("{robot}-rapier-contacts") } else { args.env.clone() };
            let mut env = make(&name).map_err(|e| e.to_string())?;
            // PGMORL's Ant resets deterministically, its Humanoid from qpos0 plus noise: both start
            // from qpos0 here, as the MuJoCo side does (the seed only draws `--reset-noise`).
            env.set_deterministic_reset();
            if args.noise != 0.0 && !env.set_position_noise(args.noise) {
                return Err(format!(
                    "--reset-noise is not supported by {name} (planar robots, the Ant and the Humanoid)"
                ));
            }
            env.reset(args.seed);
            Driven::Other { env, xy: [0.0, 0.0], humanoid: robot == "humanoid" }
        }
    };
    let spec = match &driven {
        Driven::Planar(e) => e.spec().clone(),
        Driven::Other { env, .. } => env.spec().clone(),
    };
    let horizon = args.horizon.map_or(spec.horizon, |h| h.min(spec.horizon));
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for (t, line) in stdin.lock().lines().enumerate() {
        if t >= horizon {
            break;
        }
        let line = line.map_err(|e| format!("reading actions: {e}"))?;
        let action: Vec<f32> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<f32>().map_err(|_| format!("line {}: not a number: {s:?}", t + 1)))
            .collect::<Result<_, _>>()?;
        if action.len() != spec.act_dim {
            return Err(format!("line {}: {} components, {} expects {}", t + 1, action.len(), spec.name, spec.act_dim));
        }
        let (step, pos) = match &mut driven {
            Driven::Planar(e) => {
                let s = e.step(&action).map_err(|e| format!("line {}: {e}", t + 1))?;
                let q: Vec<f64> = e.qpos().iter().map(|&v| f64::from(v)).collect();
                (s, q)
            }
            Driven::Other { env, xy, humanoid } => {
                let s = env.step(&action).map_err(|e| format!("line {}: {e}", t + 1))?;
                let dt = f64::from(spec.control_dt);
                let z = s.obs.first().map_or(f64::NAN, |&z| f64::from(z));
                if *humanoid {
                    // Speed objective `1.25·vx_COM + 3`: recover the COM's x.
                    xy[0] += (f64::from(s.rewards[0]) - 3.0) / 1.25 * dt;
                    (s, vec![xy[0], z])
                } else {
                    // Objectives `v + 1 − 0.5·Σa²` (a clipped): recover the displacement.
                    let other: f64 =
                        1.0 - 0.5 * action.iter().map(|a| f64::from(a.clamp(-1.0, 1.0)).powi(2)).sum::<f64>();
                    xy[0] += (f64::from(s.rewards[0]) - other) * dt;
                    xy[1] += (f64::from(s.rewards[1]) - other) * dt;
                    (s, vec![xy[0], xy[1], z])
                }
            }
        };
        let energy = match &driven {
            Driven::Planar(e) => e.energy(),
            Driven::Other { env, .. } => env.energy(),
        };
        let energy = energy.map_or(vec![f64::NAN; 3], |e| vec![e.kinetic, e.potential, e.actuator_work]);
        writeln!(
            out,
            "{{\"t\":{},\"r\":{},\"term\":{},\"pos\":{},\"e\":{},\"obs\":{}}}",
            t + 1,
            json_floats(step.rewards.iter().map(|&r| f64::from(r))),
            step.terminated,
            json_floats(pos),
            json_floats(energy),
            json_floats(step.obs.iter().map(|&o| f64::from(o)))
        )
        .map_err(|e| format!("writing: {e}"))?;
        if step.terminated && !args.through {
            break;
        }
    }
    out.flush().map_err(|e| format!("writing: {e}"))
}

fn main() -> ExitCode {
    if std::env::args().skip(1).any(|a| a == "-h" || a == "--help") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("agreement: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agreement: {e}");
            ExitCode::from(2)
        }
    }
}
