//! Public-API tests of the 3D robots (Ant, Humanoid): dimensions, determinism, action handling,
//! termination and the objectives' offsets. The long random/bang-bang runs, pushes and body-level
//! checks need the rapier bodies and live in `src/spatial/sanity.rs`.

use pgmorl_envs::{EnvError, MoEnv, make};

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
    match make(name) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    }
}

/// Bits of every observation, reward and flag of a rollout of `steps` seeded random actions.
fn rollout(env: &mut dyn MoEnv, seed: u64, steps: usize) -> Vec<u32> {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut trace: Vec<u32> = env.reset(seed).iter().map(|x| x.to_bits()).collect();
    for _ in 0..steps {
        let a: Vec<f32> = (0..env.spec().act_dim).map(|_| rng.next()).collect();
        let s = match env.step(&a) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        trace.extend(s.obs.iter().chain(&s.rewards).map(|x| x.to_bits()));
        trace.push(u32::from(s.terminated) | u32::from(s.truncated) << 1);
        if s.terminated || s.truncated {
            trace.extend(env.reset(seed + 1).iter().map(|x| x.to_bits()));
        }
    }
    trace
}

#[test]
fn dimensions_match_the_paper() {
    let ant = env("ant");
    let s = ant.spec();
    assert_eq!((s.obs_dim, s.act_dim, s.num_objectives, s.horizon), (27, 8, 2, 500));
    assert_eq!(s.objective_names, ["x_speed", "y_speed"]);
    assert!((s.control_dt - 0.05).abs() < 1e-6);
    let h = env("humanoid");
    let s = h.spec();
    assert_eq!((s.obs_dim, s.act_dim, s.num_objectives, s.horizon), (376, 17, 2, 1000));
    assert_eq!(s.objective_names, ["speed", "energy"]);
    assert!((s.control_dt - 0.015).abs() < 1e-6);
    for mut e in [ant, h] {
        let n = e.spec().obs_dim;
        assert_eq!(e.reset(0).len(), n);
        let step = e.step(&vec![0.0; e.spec().act_dim]);
        assert!(step.is_ok_and(|st| st.obs.len() == n && st.rewards.len() == 2));
    }
}

#[test]
fn same_seed_and_actions_give_bit_identical_trajectories() {
    for (name, steps) in [("ant", 300), ("humanoid", 150)] {
        let a = rollout(env(name).as_mut(), 5, steps);
        let b = rollout(env(name).as_mut(), 5, steps);
        assert_eq!(a, b, "{name}: two fresh environments");
        // And again on an environment that has already run (reset must rebuild the whole state).
        let mut reused = env(name);
        let _ = rollout(reused.as_mut(), 9, 50);
        assert_eq!(rollout(reused.as_mut(), 5, steps), a, "{name}: reused environment");
    }
}

#[test]
fn humanoid_reset_noise_comes_from_the_seed_and_ant_reset_is_deterministic() {
    let mut h = env("humanoid");
    let (o1, o2, o1b) = (h.reset(1), h.reset(2), h.reset(1));
    assert_eq!(o1, o1b);
    assert_ne!(o1, o2);
    // PGMORL's Ant resets to the same state whatever the seed.
    let mut ant = env("ant");
    assert_eq!(ant.reset(1), ant.reset(2));
}

/// `MoEnv::set_position_noise` (the agreement suite's perturbed resets): the Ant's and the
/// Humanoid's torso position and hinge angles move by at most the noise, the quaternion and the
/// velocities not at all; the same seed gives the same state, scale 0 gives `qpos0` back.
#[test]
fn position_noise_perturbs_positions_alone_from_the_seed() {
    let eps = 1e-3;
    for (name, hinges) in [("ant", 8), ("humanoid", 17)] {
        let mut e = env(name);
        e.set_deterministic_reset();
        let rest = e.reset(0);
        assert!(e.set_position_noise(eps), "{name}");
        let (a, b, a2) = (e.reset(1), e.reset(2), e.reset(1));
        assert_eq!(a, a2, "{name}: same seed, same state");
        assert_ne!(a, b, "{name}");
        // Observation: z, quaternion (4), hinge angles, then velocities; the Humanoid appends more.
        let moved = |o: &[f32], i: usize| (o[i] - rest[i]).abs();
        assert!(moved(&a, 0) <= eps * 1.01 && moved(&a, 0) > 0.0, "{name}: torso z {}", moved(&a, 0));
        assert!((1..5).all(|i| moved(&a, i) < 1e-6), "{name}: quaternion {:?}", &a[1..5]);
        let angles: Vec<f32> = (5..5 + hinges).map(|i| moved(&a, i)).collect();
        assert!(angles.iter().all(|&d| d <= eps * 1.01), "{name}: hinges {angles:?}");
        assert!(angles.iter().filter(|&&d| d > 1e-5).count() >= hinges / 2, "{name}: hinges {angles:?}");
        let vel = 5 + hinges..5 + hinges + 6 + hinges;
        assert!(a[vel.clone()].iter().all(|v| v.abs() < 1e-6), "{name}: velocities {:?}", &a[vel]);
        assert!(e.set_position_noise(0.0));
        assert_eq!(e.reset(3), rest, "{name}: scale 0 restores the deterministic reset");
    }
    // The planar robots perturb through `PlanarEnv::set_reset_noise` instead.
    assert!(!env("hopper").set_position_noise(eps));
}

#[test]
fn actions_are_checked_and_clipped() {
    for name in ["ant", "humanoid"] {
        let mut e = env(name);
        let n = e.spec().act_dim;
        e.reset(0);
        assert!(matches!(e.step(&vec![0.0; n + 1]), Err(EnvError::ActionDim { .. })));
        let mut bad = vec![0.0; n];
        bad[2] = f32::NAN;
        assert!(matches!(e.step(&bad), Err(EnvError::NonFiniteAction { index: 2, .. })));
        // An action beyond the bounds acts exactly as the bound.
        let run = |scale: f32| {
            let mut e = env(name);
            e.reset(0);
            let a: Vec<f32> = (0..n).map(|i| if i % 2 == 0 { scale } else { -scale }).collect();
            (0..5).map(|_| e.step(&a).map(|s| s.obs)).collect::<Result<Vec<_>, _>>()
        };
        assert_eq!(run(1.0), run(7.5), "{name}");
    }
}

#[test]
fn ant_truncates_at_its_horizon_and_stands_still_without_torque() {
    let mut ant = env("ant");
    ant.reset(0);
    let zero = [0.0; 8];
    let mut late = [0.0f32; 2];
    for t in 1..=500 {
        let s = match ant.step(&zero) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        assert!(!s.terminated);
        assert_eq!(s.truncated, t == 500, "step {t}");
        if t > 100 {
            late[0] += s.rewards[0] / 400.0;
            late[1] += s.rewards[1] / 400.0;
        }
    }
    // Standing still: speed 0, no control cost, alive bonus 1.
    assert!((late[0] - 1.0).abs() < 0.02 && (late[1] - 1.0).abs() < 0.02, "{late:?}");
}

#[test]
fn humanoid_without_torque_has_no_energy_cost_and_falls() {
    let mut h = env("humanoid");
    h.reset(0);
    let mut ended = None;
    for t in 1..=300 {
        let s = match h.step(&[0.0; 17]) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(s.rewards[1], 6.0, "energy objective = 3 + 3 − 4·Σctrl² with ctrl = 0");
        if s.terminated {
            ended = Some((t, s.obs[0]));
            break;
        }
    }
    // The passive humanoid collapses; the episode ends once the torso is below 1 m.
    let Some((t, z)) = ended else { panic!("no termination in 300 steps") };
    assert!(z < 1.0 && t > 5, "terminated at step {t} with torso height {z}");
    // Full actuation costs energy: 6 − 4·17 = −62 at |ctrl| = 1.
    h.reset(0);
    let s = h.step(&[1.0; 17]);
    assert!(s.is_ok_and(|s| (s.rewards[1] + 62.0).abs() < 1e-3));
}

#[test]
fn unknown_names_are_rejected() {
    assert!(matches!(make("ant-3d"), Err(EnvError::UnknownEnv { .. })));
}

/// The torso height (m) of the Ant `name` after 500 steps of the constant action `u` on every actuator.
fn ant_rest_height(name: &str, u: f32) -> f32 {
    let mut ant = env(name);
    ant.reset(0);
    let mut last = Vec::new();
    for _ in 0..500 {
        last = match ant.step(&[u; 8]) {
            Ok(s) => s.obs,
            Err(e) => panic!("{e}"),
        };
    }
    last[0]
}

/// With MuJoCo's soft contacts (their 0.02 m summed margin, the pyramid's edges) and soft limits, the
/// default, the Ant comes to rest at MuJoCo's own heights (PGMORL's XML, MuJoCo 4.1, the agreement
/// suite's deterministic reset: 0.3825 m without action, 0.5221 / 0.5220 m under constant ±0.5 / ±1,
/// where the limits hold every joint); `ant-rapier-contacts`, rapier's contacts and limits, about 2 cm
/// lower (0.3627, 0.5024 m), the physics of the results committed before.
#[test]
fn ant_rests_at_mujocos_heights() {
    for (u, mujoco) in [(0.0, 0.3825), (0.5, 0.5221), (1.0, 0.5220), (-1.0, 0.5220)] {
        let ours = ant_rest_height("ant", u);
        assert!((ours - mujoco).abs() < 1e-3, "action {u}: rests at {ours} m, MuJoCo's Ant at {mujoco} m");
        let rigid = ant_rest_height("ant-rapier-contacts", u);
        assert!((rigid - (mujoco - 0.02)).abs() < 2e-3, "action {u}: ant-rapier-contacts rests at {rigid} m");
    }
    let rigid = env("ant-rapier-contacts");
    assert_eq!(rigid.spec().name, "ant-rapier-contacts");
    assert_eq!((rigid.spec().obs_dim, rigid.spec().act_dim), (27, 8));
}

/// The Humanoid's rows of `scripts/agreement.py` (MuJoCo 4.1.0 on PGMORL's `humanoid.xml`, from
/// `qpos0` without reset noise): every case is non-chaotic, and each must keep its episode length
/// within 10 % and its objective sums within 10 % (or 0.01 per step) of MuJoCo's, the suite's rule.
/// (MuJoCo's contacts with rapier's own multibody integration passed 3 of these 5: `half` fell at
/// step 42 against 47.)
#[test]
fn humanoid_agrees_with_the_mujoco_agreement_suite() {
    let cases: [(&str, usize, [f32; 2]); 5] = [
        ("still", 40, [126.14, 240.0]),
        ("sine", 15, [45.0, -238.25]),
        ("half", 47, [169.48, -517.0]),
        ("low", 52, [189.81, 170.56]),
        ("-limit", 12, [36.0, -744.0]),
    ];
    for (program, want_len, want) in cases {
        let mut h = env("humanoid");
        assert!(h.set_deterministic_reset());
        h.reset(0);
        // The suite's control dt is MuJoCo's exact `timestep·frame_skip`.
        let dt = 0.015f64;
        let action = |k: usize| -> Vec<f32> {
            match program {
                "still" => vec![0.0; 17],
                "half" => vec![0.5; 17],
                "low" => vec![0.2; 17],
                "-limit" => vec![-1.0; 17],
                // 0.8·sin(2π·2 Hz·t + jπ/2) on actuator j.
                _ => (0..17)
                    .map(|j| {
                        let phase = 2.0 * std::f64::consts::PI * 2.0 * k as f64 * dt;
                        (0.8 * (phase + j as f64 * std::f64::consts::FRAC_PI_2).sin()) as f32
                    })
                    .collect(),
            }
        };
        let (mut sums, mut n) = ([0.0f32; 2], 0usize);
        for k in 0..500 {
            let s = match h.step(&action(k)) {
                Ok(s) => s,
                Err(e) => panic!("{e}"),
            };
            sums[0] += s.rewards[0];
            sums[1] += s.rewards[1];
            n += 1;
            if s.terminated {
                break;
            }
        }
        assert!(
            (n as f32 - want_len as f32).abs() <= 0.1 * want_len as f32,
            "humanoid {program}: {n} steps, MuJoCo {want_len}"
        );
        for i in 0..2 {
            let tol = (0.1 * want[i].abs()).max(0.01 * want_len as f32);
            assert!(
                (sums[i] - want[i]).abs() <= tol,
                "humanoid {program}: objective {i} sums to {}, MuJoCo {}",
                sums[i],
                want[i]
            );
        }
    }
}

/// `humanoid-rapier-contacts` is the former physics: same spec but its name, another trajectory.
#[test]
fn humanoid_rapier_contacts_is_the_former_physics() {
    let (mut a, mut b) = (env("humanoid"), env("humanoid-rapier-contacts"));
    assert_eq!(b.spec().name, "humanoid-rapier-contacts");
    assert_eq!((a.spec().obs_dim, a.spec().act_dim), (b.spec().obs_dim, b.spec().act_dim));
    assert_ne!(rollout(a.as_mut(), 3, 60), rollout(b.as_mut(), 3, 60));
    // Each is deterministic.
    assert_eq!(rollout(b.as_mut(), 3, 60), rollout(env("humanoid-rapier-contacts").as_mut(), 3, 60));
}
