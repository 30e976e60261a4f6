//! Physical invariants (issue 12): a robot held by constant actions comes to rest, the zero-action Ant
//! does not move, and no robot gains energy from its contacts or joint limits.
//!
//! The bounds are set from the measured values (in the comments) with a wide margin. The code before
//! the fix (upstream rapier's joint-limit rule, one friction sweep per step) fails each test by orders
//! of magnitude: under a constant half action the Ant slid 2.6 m and turned 46° over steps 100–500,
//! without torque it drifted 2.7 cm and turned 7.4° over steps 20–500, and held against its limits it
//! gained up to 1.5 J that no motor supplied.

use pgmorl_envs::{Energy, MoEnv, PlanarEnv, Step, make};

/// A tiny xorshift generator so the tests need no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

fn env(name: &str) -> Box<dyn MoEnv> {
    let mut e = match make(name) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    };
    e.set_deterministic_reset();
    e
}

fn step(env: &mut dyn MoEnv, a: &[f32]) -> Step {
    match env.step(a) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

fn energy(env: &dyn MoEnv) -> Energy {
    match env.energy() {
        Some(e) => e,
        None => panic!("{} does not report its energy", env.spec().name),
    }
}

/// The Ant's torso state from the public API: x, y (COM, integrated from the speed objectives, whose
/// control cost is known), yaw (from the quaternion) and the 8 hinge angles.
struct AntTrack {
    x: f64,
    y: f64,
}

impl AntTrack {
    fn advance(&mut self, s: &Step, a: &[f32], dt: f32) {
        let other = 1.0 - 0.5 * a.iter().map(|u| u * u).sum::<f32>();
        self.x += f64::from((s.rewards[0] - other) * dt);
        self.y += f64::from((s.rewards[1] - other) * dt);
    }
}

/// Yaw (rad) of the torso's x axis from the observation's quaternion `obs[1..5]` (w, x, y, z).
fn yaw(obs: &[f32]) -> f64 {
    let (w, x, y, z) = (f64::from(obs[1]), f64::from(obs[2]), f64::from(obs[3]), f64::from(obs[4]));
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Runs the Ant under the constant action `a` for 500 steps and returns, over steps `from..=500`, the
/// torso's horizontal COM drift (m), its yaw change (rad), the largest hinge-angle change (rad) and the
/// largest kinetic energy (J), and the torso height at step 500 (m).
fn ant_hold(a: &[f32; 8], from: usize) -> (f64, f64, f64, f64, f32) {
    let mut ant = env("ant");
    let dt = ant.spec().control_dt;
    ant.reset(0);
    let mut track = AntTrack { x: 0.0, y: 0.0 };
    let mut start = None;
    let mut ke = 0.0f64;
    let mut last = Vec::new();
    for t in 1..=500 {
        let s = step(ant.as_mut(), a);
        track.advance(&s, a, dt);
        if t == from {
            start = Some((track.x, track.y, yaw(&s.obs), s.obs[5..13].to_vec()));
        }
        if t >= from {
            ke = ke.max(energy(ant.as_ref()).kinetic);
        }
        last = s.obs;
    }
    let Some((x0, y0, yaw0, q0)) = start else { panic!("from {from} > 500") };
    let drift = (track.x - x0).hypot(track.y - y0);
    let turn = (yaw(&last) - yaw0).abs();
    let hinge = q0.iter().zip(&last[5..13]).map(|(a, b)| f64::from((a - b).abs())).fold(0.0, f64::max);
    (drift, turn, hinge, ke, last[0])
}

#[test]
fn zero_action_ant_does_not_move() {
    // MuJoCo's Ant (PGMORL's XML, MuJoCo 4.1) does not move horizontally: its torso stays at x = y = 0
    // (within 1e-4 m for 1e-6 reset perturbations) while it sinks from 0.565 m at step 20 to its rest
    // at 0.3825 m by step 300, the feet slipping outwards under MuJoCo's soft friction as the ankles
    // give way from 55° to their 30° limits. Ours, measured: drift 7.3e-4 m and turn 5e-5° over steps
    // 20–500, at rest at 0.3825 m from step 250 (hinges still to 2e-7 rad, kinetic energy ≤ 1e-11 J):
    // with its rows solved exactly (session 15) the feet slide out faster and a 0.1° hip mode breaks
    // the symmetry on the way down, then stops (with Euler rows: drift 1.4e-6 m, at rest from step 440).
    // Before MuJoCo's contacts and limits: a 7° wobble (before the friction fix), then at rest from
    // step 10 at 0.363 m. With 4 PGS iterations instead of 64 the soft contacts' rocking mode
    // converges too slowly and the sinking Ant drifted 0.15 m sideways.
    let (drift, turn, ..) = ant_hold(&[0.0; 8], 20);
    println!("zero action, steps 20-500: drift {drift:.2e} m, turn {:.2e}°", turn.to_degrees());
    assert!(drift < 1e-3, "torso drifted {drift} m");
    assert!(turn < 0.5f64.to_radians(), "torso turned {}°", turn.to_degrees());
    let (_, _, hinge, ke, height) = ant_hold(&[0.0; 8], 460);
    println!("zero action, steps 460-500: hinges {hinge:.2e} rad, KE {ke:.2e} J, height {height:.4} m");
    assert!(hinge < 5e-3, "a hinge moved {hinge} rad");
    assert!(ke < 1e-6, "kinetic energy {ke} J");
    assert!((height - 0.3825).abs() < 2e-3, "rests at {height} m, MuJoCo's Ant at 0.3825 m");
}

#[test]
fn constant_action_ant_comes_to_rest() {
    // Constant actions press every joint against a limit (or balance it against the floor); the Ant must
    // then stand still. Measured with MuJoCo's soft contacts and limits, steps 100–500, over these
    // actions: drift ≤ 3e-5 m, turn ≤ 8e-5°, kinetic energy ≤ 7.5e-11 J (with rapier's: ≤ 1e-5 m,
    // 8e-4°, 2.1e-11 J). Before the limit fix (a = 0.5, the first action): 2.6 m, 46°, 0.49 J (the
    // joints chattered at their limits).
    let mut rng = Rng(0x5EED);
    let mut actions: Vec<[f32; 8]> = [0.5, -0.5, 1.0, -1.0, 0.25].iter().map(|&u| [u; 8]).collect();
    for _ in 0..3 {
        let mut a = [0.0; 8];
        a.iter_mut().for_each(|u| *u = rng.next());
        actions.push(a);
    }
    for a in &actions {
        let (drift, turn, _, ke, _) = ant_hold(a, 100);
        println!("action {a:?}, steps 100-500: drift {drift:.2e} m, turn {:.2e}°, KE {ke:.2e} J", turn.to_degrees());
        assert!(drift < 1e-3, "{a:?}: torso drifted {drift} m after step 100");
        assert!(turn < 0.5f64.to_radians(), "{a:?}: torso turned {}° after step 100", turn.to_degrees());
        assert!(ke < 1e-6, "{a:?}: kinetic energy {ke} J after step 100");
    }
}

/// Runs `steps` control steps of seeded uniform random actions, resetting on termination or truncation,
/// and returns the largest energy gain not paid for by the motors: over every stretch `s..t` of an
/// episode (from its step `skip` on), `ΔE − ΔW` where `E` is the mechanical energy and `W` the motor work.
fn unpaid_energy(name: &str, steps: usize, skip: usize, seed: u64) -> f64 {
    unpaid_energy_of(env(name), steps, skip, seed)
}

/// [`unpaid_energy`] of a given environment.
fn unpaid_energy_of(mut e: Box<dyn MoEnv>, steps: usize, skip: usize, seed: u64) -> f64 {
    let n = e.spec().act_dim;
    let mut rng = Rng(seed);
    e.reset(0);
    let (mut t_ep, mut worst) = (0, 0.0f64);
    // min over the stretch's start s of E_s − W_s (the best start for the gain so far).
    let mut floor = f64::INFINITY;
    for k in 0..steps {
        // Bursts of random actions, each followed by a passive phase in which the motors do no work:
        // the robot lands, bounces, slides and hits its limits from ever new configurations.
        let a: Vec<f32> = (0..n).map(|_| if k % 50 < 10 { rng.next() } else { 0.0 }).collect();
        let s = step(e.as_mut(), &a);
        t_ep += 1;
        let en = energy(e.as_ref());
        let balance = en.mechanical() - en.actuator_work;
        if t_ep >= skip {
            floor = floor.min(balance);
            worst = worst.max(balance - floor);
        }
        if s.terminated || s.truncated {
            e.reset(0);
            t_ep = 0;
            floor = f64::INFINITY;
        }
    }
    worst
}

/// The largest `ΔE − ΔW` over the stretches of steps `from..=500` of the Ant held by a constant action.
fn ant_hold_unpaid(a: &[f32; 8], from: usize) -> f64 {
    let mut ant = env("ant");
    ant.reset(0);
    let (mut floor, mut worst) = (f64::INFINITY, 0.0f64);
    for t in 1..=500 {
        step(ant.as_mut(), a);
        if t >= from {
            let en = energy(ant.as_ref());
            let balance = en.mechanical() - en.actuator_work;
            floor = floor.min(balance);
            worst = worst.max(balance - floor);
        }
    }
    worst
}

#[test]
fn no_energy_from_contacts_or_limits() {
    // Damping, friction and contacts only dissipate, so `E − W` (mechanical energy minus motor work)
    // can only fall; the bounds leave room for rapier's contact position correction, which lifts a
    // penetrating body back out. (1) The Ant pressed against its limits by constant actions, from step
    // 20 on: measured after the fix ≤ 3.4e-5 J; before it 0.14–1.5 J (the limits released and re-caught
    // the joints every other step). (2) Long runs of random-action bursts (10 steps) each followed by 40
    // passive steps: the Ant with MuJoCo's soft contacts and limits solved exactly (session 15) 0.36 J
    // on this seed, 2.77 J on `scripts/agreement.py --energy`'s, where MuJoCo's own Ant gains 2.67 J
    // (its soft contacts and limits store and return elastic energy; with Euler rows ours gained
    // 3.9e-3 and 0.015 J, with rapier's contacts 2.3e-3 J there); the Humanoid
    // with MuJoCo's soft contacts and limits 0.77 J on this seed, 0.62 J on `agreement.py --energy`'s,
    // where MuJoCo's own gains 0.66 J (ours with rapier's contacts 0 J). (Until session 13 the 3D
    // robots' kinetic energy was read from rapier's one-step-stale body velocities: the Ant 8.6e-2
    // and 0.15 J.)
    // Walker2d 4.3e-4 J, HalfCheetah 2.7e-4 J with rapier's contacts here (on the 10 km box floor
    // until session 14, whose late contacts let a body sink and be pushed out: up to 0.25 and 0.65 J
    // over seven seeds); their default, MuJoCo's soft contacts, is checked in
    // `mujoco_contacts_gain_no_energy`.
    for a in [0.5f32, -1.0, 0.25] {
        let worst = ant_hold_unpaid(&[a; 8], 20);
        println!("ant held by {a}: largest unpaid energy gain {worst:.2e} J");
        assert!(worst < 1e-3, "ant held by {a}: gained {worst} J not done by the motors");
    }
    for (name, skip, bound) in [
        ("ant", 20, 0.5),
        ("humanoid", 0, 1.5),
        ("walker2d-rapier-contacts", 0, 0.01),
        ("halfcheetah-rapier-contacts", 0, 0.01),
    ] {
        let worst = unpaid_energy(name, 5_000, skip, 0x9E37_79B9_7F4A_7C15);
        println!("{name}: largest unpaid energy gain {worst:.2e} J over 5000 steps");
        assert!(worst < bound, "{name}: gained {worst} J not done by the motors");
    }
}

/// A planar robot with MuJoCo's soft contact model (`PlanarEnv::set_mujoco_contacts`, the default),
/// reset deterministically.
fn mujoco_contacts(name: &str) -> PlanarEnv {
    let mut e = match PlanarEnv::new(name) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    };
    e.set_reset_noise(0.0, 0.0);
    e.set_mujoco_contacts(true);
    e.reset(0);
    e
}

#[test]
fn mujoco_contacts_gain_no_energy() {
    // A soft contact is a spring: a landing foot stores elastic energy in its penetration, which
    // `MoEnv::energy` does not count, and gives it back as it rises, so `E − W` rises by up to that
    // energy. MuJoCo does the same: `scripts/agreement.py --energy` (this test's programme, numpy's
    // random actions) measures 1.75 J (Hopper), 2.21 J (Walker2d), 2.5e-5 J (HalfCheetah) for MuJoCo
    // and 1.66, 2.03, 7.2e-5 J for ours. Measured here (other random actions): 1.19, 2.07, 1.0e-4 J.
    // On the 10 km box floor (until session 14) ours gained 3.43, 2.04, 0.68 J there (3.43, 2.79,
    // 0.32 J here): its late contacts let bodies sink and be pushed out. The bounds (about twice
    // MuJoCo's) catch a contact that pumps energy, which grows without bound.
    for (name, bound) in [("hopper", 4.0), ("walker2d", 5.0), ("halfcheetah", 0.01)] {
        let worst = unpaid_energy_of(Box::new(mujoco_contacts(name)), 5_000, 0, 0x9E37_79B9_7F4A_7C15);
        println!("{name}, MuJoCo contacts: largest unpaid energy gain {worst:.2e} J over 5000 steps");
        assert!(worst < bound, "{name} (MuJoCo contacts): gained {worst} J not done by the motors");
    }
}

#[test]
fn mujoco_contacts_halfcheetah_comes_to_rest() {
    // Zero action: MuJoCo's HalfCheetah settles on its soft contacts and stays (x −0.01 m at step 500,
    // the agreement suite's `still`); so must ours: measured 0 m and 2.3e-11 J over steps 200–500, and
    // 1.3e-5 m, 8.1e-9 J under a constant 0.25. Under larger constant actions MuJoCo's soft friction
    // yields in proportion to its load and the robot creeps, in MuJoCo as here (suite: `half` 0.52 m
    // and `limit` −0.12 m in 500 steps in MuJoCo, 0.66 and −0.22 m here; those rows of the suite are
    // checked in `tests/planar.rs`), so they are not at rest and not tested here.
    for a in [0.0f32, 0.25] {
        let mut e = mujoco_contacts("halfcheetah");
        let n = e.spec().act_dim;
        let (mut x0, mut ke) = (None, 0.0f64);
        let mut x = 0.0f64;
        for t in 1..=500 {
            step(&mut e, &vec![a; n]);
            if t >= 200 {
                let q = e.qpos();
                x = f64::from(q[0]);
                x0.get_or_insert(x);
                ke = ke.max(energy(&e).kinetic);
            }
        }
        let drift = (x - x0.unwrap_or(x)).abs();
        println!(
            "halfcheetah, MuJoCo contacts, action {a}: steps 200–500 drift {drift:.2e} m, kinetic energy ≤ {ke:.2e} J"
        );
        assert!(drift < 1e-3, "action {a}: drifted {drift} m over steps 200–500");
        assert!(ke < 1e-6, "action {a}: kinetic energy {ke} J after step 200");
    }
}
