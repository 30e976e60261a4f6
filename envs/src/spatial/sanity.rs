//! Long-run physical sanity of the 3D robots (needs the rapier bodies, so it lives inside the crate):
//! random and bang-bang actions must never produce NaN, push a body through the floor, or drive any
//! body or joint faster than the bounds below. Also pushes and zero-torque checks of the objectives.
//!
//! The default suite runs short versions; the 100k-control-step runs are `#[ignore]`d because they
//! take minutes in the test profile:
//! `cargo test -p pgmorl-envs --release --lib spatial::sanity -- --ignored --nocapture`.

use super::ant::Ant;
use super::humanoid::Humanoid;
use super::rig::{Link, Rig};
use crate::MoEnv;
use crate::rng::SplitMix64;
use rapier3d::prelude::*;
use std::ops::Range;

/// Test access to a robot's internals.
pub(crate) trait Probe: MoEnv {
    fn rig(&self) -> &Rig;
    fn rig_mut(&mut self) -> &mut Rig;
    fn links(&self) -> &[Link];
    fn steps(&self) -> usize;
}

/// Implements [`Probe`] for a robot with fields `rig`, `links` and `steps`; invoked in the robot's own
/// module, where those private fields are visible.
macro_rules! impl_probe {
    ($robot:ty) => {
        impl $crate::spatial::sanity::Probe for $robot {
            fn rig(&self) -> &Rig {
                &self.rig
            }
            fn rig_mut(&mut self) -> &mut Rig {
                &mut self.rig
            }
            fn links(&self) -> &[Link] {
                &self.links
            }
            fn steps(&self) -> usize {
                self.steps
            }
        }
    };
}
pub(crate) use impl_probe;

/// Bounds every run must respect.
struct Bounds {
    /// Deepest allowed floor penetration of any collider (m, negative).
    lowest: f32,
    /// Largest centre-of-mass speed of any body (m/s).
    speed: f32,
    /// Largest angular speed of any body (rad/s).
    spin: f32,
    /// Largest generalized velocity in the observation (m/s or rad/s).
    qvel: f32,
    /// Largest joint-limit overshoot (rad), counted from the 20th step of an episode (the Ant starts
    /// with its ankles outside their range, as in MuJoCo).
    limit: f32,
}

/// The Ant's floor bound is twice MuJoCo's own deepest penetration under the same programmes (its
/// soft contacts, which ours follow, on PGMORL's XML, MuJoCo 4.1): 0.031 m random, 0.050 m bang-bang
/// over 10k control steps; 0.057 m random, 0.080–0.086 m bang-bang over 100k (two seeds). Ours,
/// with the rows solved exactly (session 15), over 100k: 0.056 m random, 0.111 m bang-bang (a foot
/// landing at 10 m/s sinks as far as the continuous critically damped row lets it, `v/(ω·e)`,
/// where Euler rows stopped it in one step: 0.059 and 0.076 m).
const ANT_BOUNDS: Bounds = Bounds { lowest: -0.17, speed: 20.0, spin: 60.0, qvel: 60.0, limit: 0.2 };
/// The Humanoid's floor and limit bounds are twice MuJoCo's own deepest penetration and largest limit
/// overshoot under the same programmes (its soft contacts and limits, which ours follow: 0.038 m and
/// 9.5° random, 0.050 m and 14.3° bang-bang over 2,500 control steps with PGMORL's noisy resets on
/// PGMORL's XML, MuJoCo 4.1; ours 0.029 m and 10.6°, 0.043 m and 16.4°).
const HUMANOID_BOUNDS: Bounds = Bounds { lowest: -0.1, speed: 20.0, spin: 100.0, qvel: 100.0, limit: 0.5 };

/// Runs `steps` control steps of uniform random (or ±1 bang-bang) actions, resetting on termination
/// or truncation, and checks every bound after every step.
fn run<E: Probe>(env: &mut E, steps: usize, bang_bang: bool, qvel: Range<usize>, b: &Bounds) {
    let mut rng = SplitMix64::new(if bang_bang { 11 } else { 7 });
    let n = env.spec().act_dim;
    let mut episode = 0;
    env.reset(episode);
    let (mut low, mut v, mut w, mut qv, mut lim) = (f32::INFINITY, 0f32, 0f32, 0f32, 0f32);
    for t in 0..steps {
        let a: Vec<f32> = (0..n)
            .map(|_| if bang_bang { if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 } } else { rng.symmetric(1.0) })
            .collect();
        let s = match env.step(&a) {
            Ok(s) => s,
            Err(e) => panic!("step {t}: {e}"),
        };
        assert!(s.obs.iter().chain(&s.rewards).all(|x| x.is_finite()), "non-finite state at step {t}");
        assert!(!s.terminated || env.spec().name == "humanoid", "ant terminated (non-finite) at step {t}");
        let (sv, sw) = env.rig().max_speeds();
        low = low.min(env.rig().lowest_point());
        v = v.max(sv);
        w = w.max(sw);
        qv = s.obs[qvel.clone()].iter().fold(qv, |m, x| m.max(x.abs()));
        if env.steps() >= 20 {
            lim = lim.max(env.rig().limit_violation(env.links()));
        }
        assert!(low > b.lowest, "collider {low} m below the floor at step {t}");
        assert!(v < b.speed && w < b.spin && qv < b.qvel, "speeds {v} m/s, {w} rad/s, qvel {qv} at step {t}");
        assert!(lim < b.limit, "joint limit overshoot {lim} rad at step {t}");
        if s.terminated || s.truncated {
            episode += 1;
            env.reset(episode);
        }
    }
    println!(
        "{} {} {steps} steps, {episode} resets: lowest {low:.4} m, max speed {v:.2} m/s, spin {w:.2} rad/s, \
         |qvel| {qv:.2}, limit overshoot {:.2}°",
        env.spec().name,
        if bang_bang { "bang-bang" } else { "random" },
        lim.to_degrees()
    );
}

const ANT_QVEL: Range<usize> = 13..27;
const HUMANOID_QVEL: Range<usize> = 22..45;

#[test]
fn ant_random_short() {
    run(&mut Ant::new(), 10_000, false, ANT_QVEL, &ANT_BOUNDS);
}

#[test]
fn ant_bang_bang_short() {
    run(&mut Ant::new(), 10_000, true, ANT_QVEL, &ANT_BOUNDS);
}

#[test]
fn humanoid_random_short() {
    run(&mut Humanoid::new(), 2_500, false, HUMANOID_QVEL, &HUMANOID_BOUNDS);
}

#[test]
fn humanoid_bang_bang_short() {
    run(&mut Humanoid::new(), 2_500, true, HUMANOID_QVEL, &HUMANOID_BOUNDS);
}

#[test]
#[ignore = "100k control steps take minutes; run with --release -- --ignored"]
fn ant_random_100k() {
    run(&mut Ant::new(), 100_000, false, ANT_QVEL, &ANT_BOUNDS);
}

#[test]
#[ignore = "100k control steps take minutes; run with --release -- --ignored"]
fn ant_bang_bang_100k() {
    run(&mut Ant::new(), 100_000, true, ANT_QVEL, &ANT_BOUNDS);
}

#[test]
#[ignore = "100k control steps take minutes; run with --release -- --ignored"]
fn humanoid_random_100k() {
    run(&mut Humanoid::new(), 100_000, false, HUMANOID_QVEL, &HUMANOID_BOUNDS);
}

#[test]
#[ignore = "100k control steps take minutes; run with --release -- --ignored"]
fn humanoid_bang_bang_100k() {
    run(&mut Humanoid::new(), 100_000, true, HUMANOID_QVEL, &HUMANOID_BOUNDS);
}

#[test]
fn humanoid_collides_with_itself_except_parent_bodies() {
    // MuJoCo parent/child body pairs (link indices of `humanoid::model`), which must never touch.
    let parent_child =
        [(0, 2), (2, 3), (3, 6), (6, 7), (7, 8), (3, 11), (11, 12), (12, 13), (0, 15), (15, 16), (0, 18), (18, 19)];
    let mut h = Humanoid::new();
    let mut rng = SplitMix64::new(5);
    let mut touching = std::collections::BTreeSet::new();
    h.reset(0);
    for t in 0..1500 {
        let a: Vec<f32> = (0..17).map(|_| if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 }).collect();
        let s = match h.step(&a) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        for pair in h.rig().self_contacts() {
            assert!(!parent_child.contains(&pair), "parent/child contact {pair:?} at step {t}");
            touching.insert(pair);
        }
        if s.terminated || s.truncated {
            h.reset(t);
        }
    }
    assert!(!touching.is_empty(), "no self-contact at all in 1500 bang-bang steps");
    println!("self-contact pairs seen: {touching:?}");
}

/// Each actuator alone turns its own hinge in the direction of its sign (positive control, positive
/// MuJoCo angle), through massless links too. Hinges at their upper limit are driven negative.
fn actuators_drive_their_hinges<E: Probe>(env: &mut E, actuator_hinge: &[usize], steps: usize) {
    let n = env.spec().act_dim;
    let mut ranges = Vec::new();
    for l in env.links() {
        if let super::rig::Attach::Hinge(h) = l.attach {
            ranges.push(h.range);
        }
    }
    for (k, &hinge) in actuator_hinge.iter().enumerate() {
        env.reset(0);
        let q0 = env.rig().hinge_angle(hinge);
        let sign = if ranges[hinge][1] - q0.max(ranges[hinge][0]) > 0.05 { 1.0 } else { -1.0 };
        let mut a = vec![0.0; n];
        a[k] = sign;
        for _ in 0..steps {
            if let Err(e) = env.step(&a) {
                panic!("{e}");
            }
        }
        let dq = env.rig().hinge_angle(hinge) - q0.clamp(ranges[hinge][0], ranges[hinge][1]);
        assert!(sign * dq > 0.02, "{} actuator {k} (hinge {hinge}): sign {sign}, moved {dq}", env.spec().name);
    }
}

#[test]
fn every_actuator_drives_its_own_hinge() {
    actuators_drive_their_hinges(&mut Ant::new(), &super::ant::ACTUATOR_HINGE, 2);
    let humanoid: Vec<usize> = super::humanoid::ACTUATORS.iter().map(|&(h, _)| h).collect();
    actuators_drive_their_hinges(&mut Humanoid::new(), &humanoid, 3);
}

/// Mean of each objective over the first `steps` zero-action steps after a push of the root.
fn pushed<E: Probe>(env: &mut E, push: Vector, steps: usize) -> Vec<f32> {
    env.reset(0);
    env.rig_mut().push(push);
    let mut sum = vec![0.0; env.spec().num_objectives];
    for _ in 0..steps {
        let s = match env.step(&vec![0.0; env.spec().act_dim]) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        for (acc, r) in sum.iter_mut().zip(&s.rewards) {
            *acc += r / steps as f32;
        }
    }
    sum
}

#[test]
fn ant_push_in_x_gives_x_speed_and_push_in_y_gives_y_speed() {
    // The Ant starts in the air, so a push carries it until it lands; the alive bonus is 1.
    let mut ant = Ant::new();
    let still = pushed(&mut ant, Vector::ZERO, 3);
    let x = pushed(&mut ant, Vector::new(1.0, 0.0, 0.0), 3);
    let y = pushed(&mut ant, Vector::new(0.0, 1.0, 0.0), 3);
    assert!((still[0] - 1.0).abs() < 0.05 && (still[1] - 1.0).abs() < 0.05, "{still:?}");
    assert!(x[0] > 1.8 && (x[1] - 1.0).abs() < 0.1, "{x:?}");
    assert!(y[1] > 1.8 && (y[0] - 1.0).abs() < 0.1, "{y:?}");
    let back = pushed(&mut ant, Vector::new(-1.0, -1.0, 0.0), 3);
    assert!(back[0] < 0.2 && back[1] < 0.2, "{back:?}");
}

#[test]
fn humanoid_push_forward_gives_speed() {
    let mut h = Humanoid::new();
    let still = pushed(&mut h, Vector::ZERO, 3);
    let fwd = pushed(&mut h, Vector::new(1.0, 0.0, 0.0), 3);
    // speed = 1.25·vx + 3: about 4.25 for a 1 m/s push, about 3 standing.
    assert!((still[0] - 3.0).abs() < 0.2, "{still:?}");
    assert!(fwd[0] > 4.0, "{fwd:?}");
    // Zero torque: zero energy cost, so the energy objective is exactly its offset 6.
    assert_eq!(fwd[1], 6.0);
}

#[test]
fn ant_zero_torque_has_no_ctrl_cost() {
    // With a zero action both objectives are speed + 1 exactly: their difference is vx − vy and their
    // sum minus 2 is vx + vy, with no control-cost term.
    let mut ant = Ant::new();
    ant.reset(0);
    ant.rig_mut().push(Vector::new(0.6, 0.2, 0.0));
    let before = ant.rig().body(0).map(|rb| rb.center_of_mass());
    let s = ant.step(&[0.0; 8]).map_err(|e| e.to_string());
    let after = ant.rig().body(0).map(|rb| rb.center_of_mass());
    let (Some(b), Some(a), Ok(s)) = (before, after, s) else { panic!("step failed") };
    let dt = ant.spec().control_dt;
    assert!((s.rewards[0] - ((a.x - b.x) / dt + 1.0)).abs() < 1e-5);
    assert!((s.rewards[1] - ((a.y - b.y) / dt + 1.0)).abs() < 1e-5);
}

/// CPU seconds this thread has used (Linux `/proc/thread-self/stat`, 10 ms ticks); the wall clock
/// is misleading on a shared machine.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Single-thread control steps per second (random actions, resets included).
fn time_env<E: Probe>(env: &mut E, steps: usize, frame_skip: usize) {
    let mut rng = SplitMix64::new(3);
    let n = env.spec().act_dim;
    let actions: Vec<Vec<f32>> = (0..steps).map(|_| (0..n).map(|_| rng.symmetric(1.0)).collect()).collect();
    env.reset(0);
    let (wall, cpu) = (std::time::Instant::now(), thread_cpu_seconds());
    for (i, a) in actions.iter().enumerate() {
        match env.step(a) {
            Ok(s) if s.terminated || s.truncated => {
                env.reset(i as u64);
            }
            Ok(_) => {}
            Err(e) => panic!("{e}"),
        }
    }
    let wall = wall.elapsed().as_secs_f64();
    let cpu = cpu.zip(thread_cpu_seconds()).map(|(a, b)| b - a);
    let per_cpu = cpu.map_or(String::from("n/a"), |c| format!("{:.0}", steps as f64 / c));
    println!(
        "{}: {steps} control steps, {:.0} steps/s wall, {per_cpu} steps per CPU-second ({} physics steps each)",
        env.spec().name,
        steps as f64 / wall,
        frame_skip
    );
}

#[test]
#[ignore = "timing; run with --release -- --ignored --nocapture spatial::sanity::timing"]
fn timing() {
    time_env(&mut Ant::new(), 20_000, 5);
    time_env(&mut Humanoid::new(), 5_000, 5);
}

/// Numbers to set beside a MuJoCo run of the same models (see README-3d.md): the Ant's zero-action
/// heights and an open-loop gait's mean speed and height, the Humanoid's masses and zero-action fall.
#[test]
#[ignore = "prints numbers for a comparison with MuJoCo"]
fn compare_with_mujoco() {
    let gait = |t: usize, n: usize| -> Vec<f32> {
        (0..n)
            .map(|i| {
                let phase = 0.5 * std::f32::consts::PI * (i / 2) as f32
                    + if i % 2 == 1 { std::f32::consts::FRAC_PI_2 } else { 0.0 };
                (2.0 * std::f32::consts::PI * t as f32 / 20.0 + phase).sin()
            })
            .collect()
    };
    for gaited in [false, true] {
        let mut ant = Ant::new();
        ant.reset(0);
        let (mut zs, mut vx, mut vy) = (Vec::new(), 0.0, 0.0);
        for t in 0..500 {
            let a = if gaited { gait(t, 8) } else { vec![0.0; 8] };
            let s = match ant.step(&a) {
                Ok(s) => s,
                Err(e) => panic!("{e}"),
            };
            let cost = super::ant::ctrl_cost(&a);
            vx += (s.rewards[0] - 1.0 + cost) / 500.0;
            vy += (s.rewards[1] - 1.0 + cost) / 500.0;
            zs.push(s.obs[0]);
            if !gaited && [0, 1, 2, 5, 10, 20, 50, 100, 499].contains(&t) {
                println!("  ant zero t={t} z={:.4} ankles {:?}", s.obs[0], [s.obs[6], s.obs[8], s.obs[10], s.obs[12]]);
            }
        }
        let mean = zs.iter().sum::<f32>() / zs.len() as f32;
        let (lo, hi) = zs.iter().fold((f32::MAX, f32::MIN), |(l, h), &z| (l.min(z), h.max(z)));
        println!("ant gait={gaited}: mean vx {vx:.3} vy {vy:.3} mean z {mean:.3} min z {lo:.3} max z {hi:.3}");
    }
    let h = Humanoid::new();
    let masses: Vec<f32> =
        super::humanoid::BODIES.iter().filter_map(|&i| h.rig().body(i)).map(|rb| rb.mass()).collect();
    println!("humanoid mass {} per body {masses:?}", masses.iter().sum::<f32>());
    let mut lens = Vec::new();
    for seed in 0..10 {
        let mut h = Humanoid::new();
        h.reset(seed);
        let len = (1..=300).find(|_| h.step(&[0.0; 17]).is_ok_and(|s| s.terminated));
        lens.push(len);
    }
    println!("humanoid zero-action episode lengths {lens:?}");
}

/// Torso origin x, y (m), yaw (rad) of the torso's x axis, and the hinge angles.
fn ant_pose(ant: &Ant) -> (f32, f32, f32, Vec<f32>) {
    let rb = ant.rig().body(0).unwrap_or_else(|| panic!("no torso"));
    let p = rb.translation();
    let ex = *rb.rotation() * Vector::X;
    let q = (0..ant.rig().num_hinges()).map(|k| ant.rig().hinge_angle(k)).collect();
    (p.x, p.y, ex.y.atan2(ex.x), q)
}

/// Issue 12's open-loop check: the Ant (deterministic reset) under the constant action `a` for 500
/// steps; prints the torso's x/y drift, yaw change and hip-angle changes over steps 10→500 and 100→500,
/// the kinetic energy (armature included) at steps 10, 100, 500 and its maximum over steps 400–500.
fn ant_creep(label: &str, a: &[f32; 8]) {
    let mut ant = Ant::new();
    ant.reset(0);
    let (mut at, mut ke, mut ke_late) = (Vec::new(), Vec::new(), 0f64);
    for t in 1..=500 {
        if let Err(e) = ant.step(a) {
            panic!("{e}");
        }
        let k = ant.rig().energy(ant.links()).kinetic;
        if t > 400 {
            ke_late = ke_late.max(k);
        }
        if [10, 100, 500].contains(&t) {
            at.push(ant_pose(&ant));
            ke.push(k);
        }
    }
    let d = |a: usize, b: usize| {
        let (p, q) = (&at[a], &at[b]);
        let hips: Vec<f32> = (0..4).map(|l| q.3[2 * l] - p.3[2 * l]).collect();
        format!("dx {:+.5} dy {:+.5} dyaw {:+.3}° dhips {hips:+.4?}", q.0 - p.0, q.1 - p.1, (q.2 - p.2).to_degrees())
    };
    println!("{label} 10→500: {} | KE at 10/100/500 {:.1e} {:.1e} {:.1e} J", d(0, 2), ke[0], ke[1], ke[2]);
    println!("{label} 100→500: {} | max KE over 400–500 {ke_late:.1e} J", d(1, 2));
}

#[test]
#[ignore = "prints the creep figures of issue 12"]
fn ant_creep_report() {
    for u in [0.0, 0.5, -0.5, 1.0, -1.0, 0.25] {
        ant_creep(&format!("a={u}"), &[u; 8]);
    }
    let mut rng = SplitMix64::new(1);
    for k in 0..4 {
        let mut a = [0.0; 8];
        a.iter_mut().for_each(|x| *x = rng.symmetric(1.0));
        ant_creep(&format!("random constant #{k}"), &a);
    }
}
