//! Behavioural tests of the planar environments: determinism, long random and bang-bang runs, and
//! objectives that behave as named.

use pgmorl_envs::{EnvError, MoEnv, PlanarEnv, make};

const PLANAR: &[&str] = &["hopper", "hopper-3obj", "halfcheetah", "walker2d", "swimmer"];

/// Steps of each long run; `PLANAR_STRESS_STEPS` overrides it (e.g. for a quick local run).
fn stress_steps() -> usize {
    std::env::var("PLANAR_STRESS_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(100_000)
}

/// xorshift64*: a reproducible action source for the tests.
struct Xs(u64);
impl Xs {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((r >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

fn env(name: &str) -> PlanarEnv {
    match PlanarEnv::new(name) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn make_builds_every_planar_env_with_its_dimensions() {
    let dims = [(11, 3, 2), (11, 3, 3), (17, 6, 2), (17, 6, 2), (8, 2, 2)];
    for (name, (obs, act, m)) in PLANAR.iter().zip(dims) {
        let mut e = make(name).unwrap_or_else(|e| panic!("{e}"));
        let s = e.spec().clone();
        assert_eq!((s.obs_dim, s.act_dim, s.num_objectives, s.objective_names.len()), (obs, act, m, m), "{name}");
        assert_eq!(s.horizon, 500);
        assert_eq!(e.reset(3).len(), obs);
        let step = e.step(&vec![0.0; act]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((step.obs.len(), step.rewards.len()), (obs, m));
    }
    assert!(matches!(PlanarEnv::new("nope"), Err(EnvError::UnknownEnv { .. })));
    let mut h = env("hopper");
    assert!(matches!(h.step(&[0.0; 2]), Err(EnvError::ActionDim { .. })));
    assert!(matches!(h.step(&[0.0, f32::NAN, 0.0]), Err(EnvError::NonFiniteAction { index: 1, .. })));
}

#[test]
fn same_seed_and_actions_give_bit_identical_trajectories() {
    for name in PLANAR {
        let run = || {
            let mut e = env(name);
            let mut xs = Xs(99);
            let mut trace: Vec<u32> = e.reset(17).iter().map(|v| v.to_bits()).collect();
            for _ in 0..300 {
                let a: Vec<f32> = (0..e.spec().act_dim).map(|_| xs.next()).collect();
                let s = e.step(&a).unwrap_or_else(|e| panic!("{e}"));
                trace.extend(s.obs.iter().chain(&s.rewards).map(|v| v.to_bits()));
                trace.push(u32::from(s.terminated));
                if s.terminated {
                    trace.extend(e.reset(5).iter().map(|v| v.to_bits()));
                }
            }
            trace
        };
        assert_eq!(run(), run(), "{name} is not deterministic");
        // The seed drives the initial-state noise.
        let mut e = env(name);
        assert_ne!(e.reset(1), e.reset(2), "{name}: the seed changes nothing");
        assert_eq!(e.reset(1), e.reset(1));
    }
}

/// Health bounds: finite state, no capsule deeper than this below the floor (MuJoCo's own soft contacts
/// let the HalfCheetah's feet sink about 3 cm at rest), no body faster than these.
const MAX_PENETRATION: f32 = 0.15;
/// The HalfCheetah's fast-swinging feet under bang-bang actions dip deeper for a step: the maximum over
/// 100k steps is 0.13–0.20 m depending on the action seed (both with upstream rapier and with the
/// patched multibody code), so the share of deep steps is what is bounded tightly.
const MAX_PENETRATION_HALFCHEETAH: f32 = 0.25;
/// At most this share of the steps may have a capsule deeper than `DEEP`: twice MuJoCo's own share
/// under the same programme (PGMORL's XMLs, MuJoCo 4.1.0, 100k control steps from Gymnasium's reset,
/// numpy's random actions; MuJoCo's soft contacts let a hard landing sink several centimetres), at
/// least 1 %. MuJoCo measured: Hopper 0.69 % (random) and 2.38 % (bang-bang), HalfCheetah 0.10 % and
/// 0.69 %, Walker2d 0 % and 0.004 %; ours with MuJoCo's contacts on the half-space floor (session
/// 14): Hopper 0.54 % and 2.23 %, HalfCheetah 0.11 % and 0.65 %, Walker2d 0 % and 0.005 % (the
/// deepest within 1 cm of MuJoCo's; on the former 10 km box: 1.0 % / 3.3 %, 0.3 % / 1.0 %, 0 % / 0.1 %).
fn max_deep_share(name: &str, bang_bang: bool) -> f32 {
    let mujoco: f32 = match (name, bang_bang) {
        ("hopper" | "hopper-3obj", false) => 0.0069,
        ("hopper" | "hopper-3obj", true) => 0.0238,
        ("halfcheetah", true) => 0.0069,
        _ => 0.0,
    };
    (2.0 * mujoco).max(0.01)
}
const DEEP: f32 = 0.04;
const MAX_LINEAR_SPEED: f32 = 25.0;
const MAX_ANGULAR_SPEED: f32 = 80.0;

fn stress(name: &str, bang_bang: bool) {
    let mut e = env(name);
    let act = e.spec().act_dim;
    let mut xs = Xs(0x5eed ^ name.len() as u64 ^ u64::from(bang_bang));
    let mut seed = 0;
    e.reset(seed);
    let (mut worst_depth, mut worst_lin, mut worst_ang) = (0.0f32, 0.0f32, 0.0f32);
    let mut deep_steps = 0usize;
    for t in 0..stress_steps() {
        let a: Vec<f32> = (0..act)
            .map(|_| {
                let u = xs.next();
                if bang_bang { u.signum() } else { u }
            })
            .collect();
        let s = e.step(&a).unwrap_or_else(|e| panic!("{e}"));
        assert!(e.is_finite() && s.obs.iter().chain(&s.rewards).all(|v| v.is_finite()), "{name}: NaN at step {t}");
        if e.has_floor() {
            let depth = e.capsules().iter().map(|c| c.radius - c.a[1].min(c.b[1])).fold(0.0f32, f32::max);
            worst_depth = worst_depth.max(depth);
            deep_steps += usize::from(depth > DEEP);
        }
        let (lin, ang) = e.max_body_speeds();
        worst_lin = worst_lin.max(lin);
        worst_ang = worst_ang.max(ang);
        if s.terminated || s.truncated {
            seed += 1;
            e.reset(seed);
        }
    }
    eprintln!(
        "{name} {}: {} episodes, max penetration {worst_depth:.3} m ({deep_steps} steps deeper than {DEEP} m), max speed {worst_lin:.1} m/s, {worst_ang:.1} rad/s",
        if bang_bang { "bang-bang" } else { "random" },
        seed
    );
    let max_depth = if name == "halfcheetah" { MAX_PENETRATION_HALFCHEETAH } else { MAX_PENETRATION };
    assert!(worst_depth < max_depth, "{name}: a body went {worst_depth} m into the floor");
    let share = deep_steps as f32 / stress_steps() as f32;
    assert!(share < max_deep_share(name, bang_bang), "{name}: {deep_steps} steps with a body deeper than {DEEP} m");
    assert!(worst_lin < MAX_LINEAR_SPEED, "{name}: linear speed {worst_lin}");
    assert!(worst_ang < MAX_ANGULAR_SPEED, "{name}: angular speed {worst_ang}");
}

#[test]
fn stress_hopper_random() {
    stress("hopper", false);
}
#[test]
fn stress_hopper_bang_bang() {
    stress("hopper", true);
}
#[test]
fn stress_hopper3_random() {
    stress("hopper-3obj", false);
}
#[test]
fn stress_hopper3_bang_bang() {
    stress("hopper-3obj", true);
}
#[test]
fn stress_halfcheetah_random() {
    stress("halfcheetah", false);
}
#[test]
fn stress_halfcheetah_bang_bang() {
    stress("halfcheetah", true);
}
#[test]
fn stress_walker2d_random() {
    stress("walker2d", false);
}
#[test]
fn stress_walker2d_bang_bang() {
    stress("walker2d", true);
}
#[test]
fn stress_swimmer_random() {
    stress("swimmer", false);
}
#[test]
fn stress_swimmer_bang_bang() {
    stress("swimmer", true);
}

/// Runs an open-loop gait from the deterministic rest state; returns (steps survived, Σ rewards, x travelled,
/// max torso height).
fn gait(name: &str, steps: usize, f: impl Fn(usize) -> Vec<f32>) -> (usize, Vec<f32>, f32, f32) {
    gait_from(name, 0.0, steps, f)
}

/// `gait` from the rest state perturbed by U(±noise) on every qpos entry (seed 1).
fn gait_from(name: &str, noise: f32, steps: usize, f: impl Fn(usize) -> Vec<f32>) -> (usize, Vec<f32>, f32, f32) {
    let mut e = env(name);
    e.set_reset_noise(noise, 0.0);
    e.reset(1);
    let mut sums = vec![0.0; e.spec().num_objectives];
    let mut max_z = f32::MIN;
    let mut n = 0;
    for t in 0..steps {
        let s = e.step(&f(t)).unwrap_or_else(|e| panic!("{e}"));
        for (a, r) in sums.iter_mut().zip(&s.rewards) {
            *a += r;
        }
        max_z = max_z.max(e.qpos()[1]);
        n += 1;
        if s.terminated {
            break;
        }
    }
    (n, sums, e.qpos()[0], max_z)
}

/// Walker2d's scripted gait: legs in anti-phase, knees bending on the swing, saturated (×1.5, clipped).
/// A weaker version (×1) only rocks the walker on its feet, an unstable balance that tips it forwards in
/// MuJoCo and either way in rapier depending on 1e-6 differences; this one walks forwards in both, from
/// every tiny reset perturbation tried (MuJoCo 0.41–0.46 m, rapier 0.22–0.37 m in 200 steps).
fn walker_gait(t: usize) -> Vec<f32> {
    let s = (t as f32 * 0.5).sin();
    [0.6 * s, s.max(0.0), -0.5 * s, -0.6 * s, (-s).max(0.0), 0.5 * s]
        .iter()
        .map(|v| (1.5 * v).clamp(-1.0, 1.0))
        .collect()
}

fn wave(t: usize, w: f32, phase: f32, dim: usize) -> Vec<f32> {
    (0..dim).map(|k| (t as f32 * w + phase * k as f32).sin()).collect()
}

#[test]
fn scripted_gaits_move_forward_and_speed_objectives_see_it() {
    // Alive bonus per step, subtracted to isolate the speed term. The HalfCheetah's gait is at amplitude
    // 0.7: at full amplitude MuJoCo (4.1.0, PGMORL's XML) flips it over in 5 of 6 runs from 1e-6 reset
    // perturbations; at 0.7 it runs 6.70–6.72 m in 200 steps in every one (ours: 8.86 m).
    for (name, steps, bonus, amp, w, phase) in [
        ("halfcheetah", 200, 1.0, 0.7, 0.5, -1.3),
        ("swimmer", 200, 0.0, 1.0, 0.25, -1.3),
        ("hopper", 200, 1.0, 1.0, 0.5, 0.7),
    ] {
        let dim = env(name).spec().act_dim;
        let (n, sums, x, _) = gait(name, steps, |t| wave(t, w, phase, dim).iter().map(|u| amp * u).collect());
        assert!(x > 0.5, "{name}: the gait moved {x} m");
        assert!(sums[0] - bonus * n as f32 > 0.0, "{name}: speed objective {} over {n} steps", sums[0]);
    }
    // Walker: legs in anti-phase, knees bending on the swing (see `walker_gait`).
    for noise in [0.0, 1e-5, 2e-5] {
        let (n, sums, x, _) = gait_from("walker2d", noise, 200, walker_gait);
        assert!(x > 0.15 && sums[0] - n as f32 > 0.0, "walker2d moved {x} m in {n} steps (reset noise {noise})");
    }
    // The swimmer's speed objective is exactly Δx/dt: its sum times dt is the distance.
    let (_, sums, x, _) = gait("swimmer", 200, |t| wave(t, 0.25, -1.3, 2));
    let dt = env("swimmer").spec().control_dt;
    assert!((sums[0] * dt - x).abs() < 1e-3 * x.abs().max(1.0), "{} vs {x}", sums[0] * dt);
}

#[test]
fn zero_torque_costs_no_energy() {
    for (name, idx, full) in
        [("hopper-3obj", 2, 5.0), ("halfcheetah", 1, 5.0), ("walker2d", 1, 5.0), ("swimmer", 1, 0.3)]
    {
        let mut e = env(name);
        e.reset(4);
        for _ in 0..50 {
            let s = e.step(&vec![0.0; e.spec().act_dim]).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.rewards[idx], full, "{name}");
            if s.terminated {
                break;
            }
        }
        // Full torque costs energy.
        let s = e.step(&vec![1.0; e.spec().act_dim]).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.rewards[idx] < full, "{name}");
    }
    // Hopper-v2 has no energy objective, but its control cost is in both objectives.
    let mut e = env("hopper");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    let z = e.step(&[0.0; 3]).unwrap_or_else(|e| panic!("{e}"));
    e.reset(0);
    let f = e.step(&[1.0; 3]).unwrap_or_else(|e| panic!("{e}"));
    assert!(f.rewards[1] != z.rewards[1]);
}

#[test]
fn a_fallen_hopper_terminates_and_a_jump_raises_the_height_objective() {
    // Pushing the foot backwards tips the hopper over.
    let (n, _, _, _) = gait("hopper", 500, |_| vec![0.0, 0.0, -1.0]);
    assert!(n < 100, "hopper did not fall ({n} steps)");
    let mut e = env("hopper");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    let mut ended = false;
    for _ in 0..100 {
        let s = e.step(&[0.0, 0.0, -1.0]).unwrap_or_else(|e| panic!("{e}"));
        if s.terminated {
            let q = e.qpos();
            assert!(q[1] <= 0.4 || q[2..6].iter().any(|a| a.abs() >= std::f32::consts::FRAC_PI_2), "{q:?}");
            ended = true;
            break;
        }
    }
    assert!(ended);
    // Kicking the foot down lifts the torso above its rest height: the height objective exceeds the bonus.
    let (_, _, _, max_z) = gait("hopper", 9, |_| vec![0.0, 0.0, -1.0]);
    assert!(max_z > 1.3, "max torso height {max_z}");
    let mut e = env("hopper-3obj");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    let best =
        (0..9).map(|_| e.step(&[0.0, 0.0, -1.0]).map(|s| s.rewards[1]).unwrap_or(f32::MIN)).fold(f32::MIN, f32::max);
    assert!(best > 1.0, "height objective {best}");
    // Walker2d falls too, and its termination fires.
    let (n, _, _, _) = gait("walker2d", 500, |_| vec![0.0; 6]);
    assert!(n < 500);
}

#[test]
fn truncation_at_the_horizon() {
    let mut e = env("swimmer");
    e.reset(0);
    for t in 1..=500 {
        let s = e.step(&[0.0, 0.0]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.truncated, t == 500);
        assert!(!s.terminated);
    }
}

/// Reference rollouts from MuJoCo 4.0.1 on the PGMORL models (hopper.xml, walker2d.xml converted from
/// global to local coordinates; half_cheetah.xml = Gymnasium's), deterministic reset, same open-loop
/// controls. Gaits away from unstable equilibria agree closely; passive falls (unstable) do not and are
/// not compared.
#[test]
fn agrees_with_mujoco_on_scripted_rollouts() {
    let close = |got: f32, want: f32, tol: f32, what: &str| {
        assert!((got - want).abs() <= tol, "{what}: rapier {got}, MuJoCo {want}");
    };
    // Hopper kicking its foot down (ctrl −4): MuJoCo terminates after 9 steps at
    // qpos [-0.152, 1.395, -0.170, 0.052, 0.187, -1.648].
    let mut e = env("hopper");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    let mut n = 0;
    while n < 50 {
        n += 1;
        if e.step(&[0.0, 0.0, -1.0]).unwrap_or_else(|e| panic!("{e}")).terminated {
            break;
        }
    }
    assert!((8..=10).contains(&n), "hopper kick ended after {n} steps (MuJoCo: 9)");
    for (k, want) in [-0.152f32, 1.395, -0.170, 0.052, 0.187, -1.648].into_iter().enumerate() {
        close(e.qpos()[k], want, 0.05, &format!("hopper kick qpos[{k}]"));
    }
    // Walker2d alternating gait for 200 steps: MuJoCo survives and ends at x = 0.41 (0.41–0.47 from reset
    // perturbations of 1e-6 to 2e-5); checked from three resets so that the comparison cannot rest on
    // one lucky trajectory. With MuJoCo's contacts and soft limits, the default, ours ends at 0.245–0.252 m
    // here, never falling; with rapier's contacts and limits at 0.64–0.66 m (session 14, on the
    // half-space floor: until then 0.20–0.36 m and 0.25–0.31 m on a 10 km box whose contacts parry
    // found late). (MuJoCo's contacts with hard limits, session 11: 0.83–0.85 m, falling at steps
    // 184–193.)
    for (name, tol) in [("walker2d", 0.25), ("walker2d-rapier-contacts", 0.25)] {
        for noise in [0.0, 1e-5, 2e-5] {
            let (n, _, x, _) = gait_from(name, noise, 200, walker_gait);
            assert_eq!(n, 200, "{name} fell (reset noise {noise})");
            close(x, 0.43, tol, &format!("{name} gait x"));
        }
    }
    // HalfCheetah, u_k = sin(0.5 t + k) for 100 steps (no termination in Gymnasium; PGMORL's 50° rule is
    // bypassed by reading the state from a fresh env stepped without stopping): MuJoCo flips onto its
    // back, pitch −2.981, z −0.577.
    let mut e = env("halfcheetah");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    for t in 0..100 {
        let a: Vec<f32> = (0..6).map(|k| (t as f32 * 0.5 + k as f32).sin()).collect();
        e.step(&a).unwrap_or_else(|e| panic!("{e}"));
    }
    close(e.qpos()[2], -2.981, 0.1, "halfcheetah pitch");
    close(e.qpos()[1], -0.577, 0.05, "halfcheetah z");
}

/// The agreement suite's non-chaotic planar cases that agree with MuJoCo (`scripts/agreement.py`,
/// MuJoCo 4.1.0 on PGMORL's XMLs, deterministic reset; envs/README.md "Validation against MuJoCo"):
/// the same open-loop programs must keep the episode length within 10 % of MuJoCo's and every objective
/// sum within 10 % of MuJoCo's (or 0.01 per step, whichever is larger), as the suite judges them.
#[test]
fn agrees_with_the_mujoco_agreement_suite() {
    // (env, program, MuJoCo's episode length, MuJoCo's objective sums)
    let cases = [
        ("hopper", "-half", 16, [-31.56, 25.99]),
        ("walker2d", "sine", 50, [-2.54, 154.0]),
        ("walker2d", "-half", 13, [-4.5, 45.5]),
        ("halfcheetah", "still", 500, [499.75, 2500.0]),
        ("halfcheetah", "half", 500, [510.49, 1750.0]),
        ("halfcheetah", "limit", 500, [497.67, -500.0]),
        ("swimmer", "half", 500, [15.03, 112.5]),
        ("swimmer", "limit", 500, [-18.91, 0.0]),
    ];
    check_agreement(&cases, false);
}

/// The same with MuJoCo's soft contact model (`PlanarEnv::set_mujoco_contacts`, the default): every
/// non-chaotic case of the robots with contacts in `scripts/agreement.py` (all 12 pass, against 6
/// with rapier's contacts; `envs/README.md`), and the HalfCheetah's gait.
#[test]
fn agrees_with_the_mujoco_agreement_suite_with_mujoco_contacts() {
    let cases = [
        ("hopper", "still", 365, [192.49, -106.0]),
        ("hopper", "sine", 15, [8.83, 10.34]),
        ("hopper", "half", 15, [49.2, 14.71]),
        ("hopper", "kick", 9, [-13.86, 15.21]),
        ("hopper", "-half", 16, [-31.56, 25.99]),
        ("walker2d", "still", 229, [206.69, 1145.0]),
        ("walker2d", "sine", 50, [-2.54, 154.0]),
        ("walker2d", "half", 168, [290.54, 588.0]),
        ("walker2d", "-half", 13, [-4.5, 45.5]),
        ("halfcheetah", "still", 500, [499.75, 2500.0]),
        ("halfcheetah", "half", 500, [510.49, 1750.0]),
        ("halfcheetah", "limit", 500, [497.67, -500.0]),
        // Chaotic from step 37 in MuJoCo, but its speed sum spreads only 846.8–848.1 and ours is 830
        // with 4 solver sweeps and explicit Coriolis forces (857 with 8, 763 with 2, 632 with 1; 667
        // with the 1 sweep and implicit term of sessions 6–13): the guard on the HalfCheetah's sweeps.
        ("halfcheetah", "gait", 500, [848.1, 1765.2]),
    ];
    check_agreement(&cases, true);
}

/// Runs each (env, program, MuJoCo's episode length, MuJoCo's objective sums) case from the
/// deterministic reset and checks it by the suite's rule for non-chaotic cases.
fn check_agreement(cases: &[(&str, &str, usize, [f32; 2])], mujoco_contacts: bool) {
    for &(name, program, want_len, want) in cases {
        let mut e = env(name);
        e.set_reset_noise(0.0, 0.0);
        e.set_mujoco_contacts(mujoco_contacts);
        e.reset(0);
        // The suite's control dt is MuJoCo's exact `timestep·frame_skip` (0.008, not the f32 0.008 widened).
        let dt = (f64::from(e.spec().control_dt) * 1e6).round() / 1e6;
        let n_act = e.spec().act_dim;
        let action = |k: usize| -> Vec<f32> {
            match program {
                "still" => vec![0.0; n_act],
                "half" => vec![0.5; n_act],
                "-half" => vec![-0.5; n_act],
                // The suite's sine: 0.8·sin(2π·2 Hz·t + jπ/2) on actuator j.
                "sine" => (0..n_act)
                    .map(|j| {
                        let phase = 2.0 * std::f64::consts::PI * 2.0 * k as f64 * dt;
                        (0.8 * (phase + j as f64 * std::f64::consts::FRAC_PI_2).sin()) as f32
                    })
                    .collect(),
                "kick" => vec![0.0, 0.0, -1.0],
                // The HalfCheetah's forward gait: 0.7·sin(0.5k − 1.3j).
                "gait" => (0..n_act).map(|j| 0.7 * (0.5 * k as f32 - 1.3 * j as f32).sin()).collect(),
                "limit" if name == "halfcheetah" => vec![-1.0; n_act],
                "limit" => vec![1.0, -1.0],
                _ => unreachable!("no program {program}"),
            }
        };
        let mut sums = [0.0f32; 2];
        let mut n = 0;
        for k in 0..500 {
            let s = e.step(&action(k)).unwrap_or_else(|e| panic!("{e}"));
            sums[0] += s.rewards[0];
            sums[1] += s.rewards[1];
            n += 1;
            if s.terminated {
                break;
            }
        }
        let len_tol = 0.1 * want_len as f32;
        assert!(
            (n as f32 - want_len as f32).abs() <= len_tol,
            "{name} {program} (MuJoCo contacts: {mujoco_contacts}): {n} steps, MuJoCo {want_len}"
        );
        for i in 0..2 {
            let tol = (0.1 * want[i].abs()).max(0.01 * want_len as f32);
            assert!(
                (sums[i] - want[i]).abs() <= tol,
                "{name} {program} (MuJoCo contacts: {mujoco_contacts}): objective {i} sums to {}, MuJoCo {}",
                sums[i],
                want[i]
            );
        }
    }
}

/// MuJoCo's soft contacts are the default of the planar robots with contacts; the
/// `-rapier-contacts` registry names build them with rapier's contacts instead: the same dimensions
/// and objectives, the name in the spec, the trajectory of `set_mujoco_contacts(false)` and not that
/// of the default. The former `-mujoco-contacts` names build the default robot. The Swimmer (no
/// contacts) has no such names.
#[test]
fn rapier_contact_names_build_the_rigid_contact_robots() {
    for (&rigid, base) in
        pgmorl_envs::RAPIER_CONTACT_NAMES.iter().zip(["hopper", "hopper-3obj", "halfcheetah", "walker2d"])
    {
        let Ok(mut a) = make(rigid) else { panic!("{rigid} does not build") };
        assert_eq!(a.spec().name, rigid);
        let mut b = env(base);
        assert!(b.mujoco_contacts(), "{base}: MuJoCo's contacts are the default");
        b.set_mujoco_contacts(false);
        assert_eq!(b.spec().name, rigid, "set_mujoco_contacts names the physics");
        let mut c = env(base);
        let Ok(mut d) = make(&format!("{base}-mujoco-contacts")) else {
            panic!("{base}-mujoco-contacts does not build")
        };
        assert_eq!(d.spec().name, base, "the former name builds the default robot");
        assert_eq!((a.spec().obs_dim, a.spec().act_dim), (c.spec().obs_dim, c.spec().act_dim));
        assert_eq!(a.spec().objective_names, c.spec().objective_names);
        let (mut same, mut alias, mut differs) = (true, true, false);
        a.reset(3);
        b.reset(3);
        c.reset(3);
        d.reset(3);
        let n = a.spec().act_dim;
        for k in 0..60 {
            let u: Vec<f32> = (0..n).map(|j| (0.3 * k as f32 + j as f32).sin()).collect();
            let (sa, sb, sc, sd) = (a.step(&u).unwrap(), b.step(&u).unwrap(), c.step(&u).unwrap(), d.step(&u).unwrap());
            same &= sa.obs == sb.obs && sa.rewards == sb.rewards;
            alias &= sc.obs == sd.obs && sc.rewards == sd.rewards;
            differs |= sa.obs != sc.obs;
            if sa.terminated || sb.terminated || sc.terminated || sd.terminated {
                break;
            }
        }
        assert!(same, "{rigid}: not the trajectory of {base} with set_mujoco_contacts(false)");
        assert!(alias, "{base}-mujoco-contacts: not the trajectory of {base}");
        assert!(differs, "{rigid}: the same trajectory as {base} with MuJoCo's contacts");
        b.set_mujoco_contacts(true);
        assert_eq!(b.spec().name, base);
    }
    for name in ["swimmer-rapier-contacts", "swimmer-mujoco-contacts"] {
        let Err(e) = make(name) else { panic!("the Swimmer has no contacts") };
        assert!(e.to_string().contains("hopper-rapier-contacts"), "{e}");
    }
}

/// The HalfCheetah under the agreement suite's `sine` program (0.8·sin(2π·2 Hz·t + jπ/2) on actuator
/// j) from PGMORL's deterministic reset, against MuJoCo 4.1.0 on PGMORL's XML: its x at steps 10,
/// 20, 30 and 40, and every coordinate at step 30, after 27 steps of sliding feet. With rapier's
/// damped mass matrix in the contacts and limits, one unbiased sweep after the positions and
/// edge-by-edge sweeps of the friction pyramids, ours was 20 mm behind at step 30 (58 mm at step
/// 40) with its front thigh 0.026 rad off; MuJoCo's Euler damping and exact pyramids put it
/// within 2 mm and 2e-4 rad (issue 12).
#[test]
fn the_halfcheetah_backs_up_as_mujocos() {
    const X: [(usize, f32); 4] = [(10, -0.01077), (20, -0.0089), (30, -0.05946), (40, -0.20037)];
    // rootx, rootz, rooty, bthigh, bshin, bfoot, fthigh, fshin, ffoot at step 30.
    const QPOS_30: [f32; 9] = [-0.05946, -0.02970, 0.20209, -0.38022, 0.20480, 0.19928, -0.33735, -0.19945, 0.36722];
    let mut e = env("halfcheetah");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    for k in 1..=40 {
        let t = (k - 1) as f64 * 0.05;
        let a: Vec<f32> = (0..6)
            .map(|j| {
                (0.8 * (2.0 * std::f64::consts::PI * 2.0 * t + f64::from(j) * std::f64::consts::FRAC_PI_2).sin()) as f32
            })
            .collect();
        e.step(&a).unwrap_or_else(|e| panic!("{e}"));
        let q = e.qpos();
        if let Some(&(_, want)) = X.iter().find(|(step, _)| *step == k) {
            assert!((q[0] - want).abs() < 4e-3, "step {k}: x {} m, MuJoCo {want} m", q[0]);
        }
        if k == 30 {
            for (i, (got, want)) in q.iter().zip(QPOS_30).enumerate().skip(1) {
                assert!((got - want).abs() < 1e-3, "step 30: qpos[{i}] {got}, MuJoCo {want}");
            }
        }
    }
}

/// The Hopper's first landing from PGMORL's deterministic reset under zero action: MuJoCo 4.1.0 on
/// PGMORL's XML dips to 1.1995 m at control step 11 and rests at 1.2075 m. On a 10 km box floor,
/// parry's f32 GJK found the flat foot's contact only 2 cm deep, and ours dipped to 1.1855 m
/// (issue 12); the floor is a half-space now (1.1999 m).
#[test]
fn the_hopper_lands_as_deep_as_mujocos() {
    let mut e = env("hopper");
    e.set_reset_noise(0.0, 0.0);
    e.reset(0);
    let mut lowest = f32::INFINITY;
    for _ in 0..40 {
        e.step(&[0.0; 3]).unwrap_or_else(|e| panic!("{e}"));
        lowest = lowest.min(e.qpos()[1]);
    }
    let rest = e.qpos()[1];
    assert!((lowest - 1.1995).abs() < 1e-3, "first landing dipped to {lowest} m (MuJoCo 1.1995 m)");
    assert!((rest - 1.2075).abs() < 5e-4, "rests at {rest} m (MuJoCo 1.2075 m)");
}
