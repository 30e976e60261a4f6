//! MO-Ant (PGMORL's `environments/ant.py` with its `ant.xml`): objectives x speed and y speed.
//!
//! Model: Gymnasium's Ant geometry with PGMORL's motor gear 100; density 5, capsule radius 0.08, hinges
//! with armature 1 and damping 1, the robot touching only the floor (`conaffinity = 0`). Control: 5 ×
//! 0.01 s physics steps per action. Observation (27): `qpos[2:]` (torso height, torso quaternion
//! w x y z, 8 hinge angles) and `qvel` (torso linear velocity in world axes, torso angular velocity in
//! torso axes, 8 hinge rates), hinges in MuJoCo's order hip_1, ankle_1, …, hip_4, ankle_4.

use super::finite;
use super::rig::{Attach, Hinge, Link, Physics, Rig, Shape};
use crate::rng::SplitMix64;
use crate::{EnvError, EnvSpec, MoEnv, Step, check_action};
use rapier3d::prelude::*;

/// Motor gear of every hinge (PGMORL's `ant.xml`; Gymnasium uses 150).
pub(crate) const GEAR: f32 = 100.0;
/// Weight of the control cost `Σa²` in both objectives.
pub(crate) const CTRL_COST_WEIGHT: f32 = 0.5;
/// Alive bonus added to both objectives every step.
pub(crate) const SURVIVE_REWARD: f32 = 1.0;
/// Physics steps per control step (MuJoCo `frame_skip`).
const FRAME_SKIP: usize = 5;
/// MuJoCo `timestep`.
const DT: f32 = 0.01;
/// Torso height at reset (`<body name="torso" pos="0 0 0.75">`).
const TORSO_Z: f32 = 0.75;
/// Hinge index driven by each action component: the `<actuator>` order of `ant.xml` is hip_4, ankle_4,
/// hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3, while hinges are numbered in `qpos` order.
pub(crate) const ACTUATOR_HINGE: [usize; 8] = [6, 7, 0, 1, 2, 3, 4, 5];

static SPEC: EnvSpec = EnvSpec {
    name: "ant",
    obs_dim: 27,
    act_dim: 8,
    num_objectives: 2,
    objective_names: &["x_speed", "y_speed"],
    horizon: 500,
    control_dt: DT * FRAME_SKIP as f32,
};

/// The Ant with rapier's contacts instead of MuJoCo's (the physics of every Ant result committed
/// before MuJoCo's contacts became its default).
static SPEC_RAPIER_CONTACTS: EnvSpec = EnvSpec { name: "ant-rapier-contacts", ..SPEC };

/// MuJoCo's contact parameters of PGMORL's `ant.xml` (its defaults `solref` 0.02 1, `solimp` 0.9
/// 0.95 0.001; every geom, the floor's too, has `margin` 0.01, and MuJoCo 4 adds the two geoms'
/// margins: contacts act within 0.02 m, measured from its `contact.includemargin`). `invweight`:
/// the shins' `body_invweight0`, for a body without its own.
const MUJOCO_CONTACTS: MujocoContacts =
    MujocoContacts { margin: 0.02, invweight: 3.9844, ..MujocoContacts::MUJOCO_DEFAULTS };

/// MuJoCo's soft joint limits of PGMORL's `ant.xml` (its defaults `solreflimit` 0.02 1,
/// `solimplimit` 0.9 0.95 0.001, joint `margin` 0); `invweight`: the hips' `dof_invweight0`.
const MUJOCO_LIMITS: MujocoContacts = MujocoContacts { margin: 0.0, invweight: 0.98264, ..MUJOCO_CONTACTS };

/// MuJoCo's `dof_invweight0` of each hinge in model order (hip_1, ankle_1, …, hip_4, ankle_4;
/// read from MuJoCo on PGMORL's XML).
const DOF_INVWEIGHT: [f32; 8] = [0.98264, 0.9951, 0.98264, 0.9951, 0.98264, 0.9951, 0.98264, 0.9951];

/// MuJoCo's `body_invweight0[0]` of each link (read from MuJoCo on PGMORL's XML): the torso (its
/// welded aux bodies have 1.1805), then per leg the thigh (MuJoCo's `aux_i`) and the shin.
const BODY_INVWEIGHT: [f32; 9] = [1.1014, 1.8088, 3.9844, 1.8088, 3.9844, 1.8088, 3.9844, 1.8088, 3.9844];

/// Physics settings: MuJoCo's soft contacts and limits, each row advanced by the exact solution of
/// its own dynamics (`mujoco_exact_rows`: PGMORL's XML integrates with RK4 at dt 0.01 s, where
/// `dt·b` = 1.05 and an Euler step throws the reset's ankles, 30° past their limits, out at 13 rad/s
/// instead of RK4's 9.6; issue 12, envs/README.md); the MuJoCo timestep with 1 rapier substep, 64 PGS
/// iterations (with 4, 16 or 32 the four feet's rocking mode stayed unconverged and the zero-action
/// Ant drifted 0.1–0.16 m sideways in 300 steps; with 64 it stays symmetric to 1e-6 m before its
/// exact rows' 0.1° hip mode) and 2 relax sweeps, density 5, floor friction 1. `ant-rapier-contacts`
/// keeps rapier's contacts and limits with 4 PGS iterations.
const PHYSICS: Physics = Physics {
    dt: DT,
    solver_iterations: 1,
    pgs_iterations: 64,
    stabilization_iterations: 2,
    density: 5.0,
    floor_friction: 1.0,
    prediction_distance: 0.1,
    self_collision: false,
    mujoco_contacts: Some(MUJOCO_CONTACTS),
    body_invweight: &BODY_INVWEIGHT,
    mujoco_limits: Some(MUJOCO_LIMITS),
    dof_invweight: &DOF_INVWEIGHT,
    mujoco_euler: false,
    mujoco_exact_rows: true,
};

/// The control cost `0.5·Σa²` of PGMORL's Ant.
pub(crate) fn ctrl_cost(action: &[f32]) -> f32 {
    CTRL_COST_WEIGHT * action.iter().map(|a| a * a).sum::<f32>()
}

/// Both objectives from the torso's planar velocity and the (clipped) action:
/// `[vx + 1 − 0.5·Σa², vy + 1 − 0.5·Σa²]`.
pub(crate) fn objectives(vx: f32, vy: f32, action: &[f32]) -> [f32; 2] {
    let other = SURVIVE_REWARD - ctrl_cost(action);
    [vx + other, vy + other]
}

/// The Ant's bodies, in MuJoCo's body order: torso, then per leg thigh (hip hinge about z) and shin
/// (ankle hinge about a horizontal diagonal).
pub(crate) fn model() -> Vec<Link> {
    let deg = std::f32::consts::PI / 180.0;
    let r = 0.08;
    let torso = Vector::new(0.0, 0.0, TORSO_Z);
    let legs: [(f32, f32, Vector, [f32; 2]); 4] = [
        (1.0, 1.0, Vector::new(-1.0, 1.0, 0.0), [30.0, 70.0]),
        (-1.0, 1.0, Vector::new(1.0, 1.0, 0.0), [-70.0, -30.0]),
        (-1.0, -1.0, Vector::new(-1.0, 1.0, 0.0), [-70.0, -30.0]),
        (1.0, -1.0, Vector::new(1.0, 1.0, 0.0), [30.0, 70.0]),
    ];
    let mut torso_shapes = vec![Shape::Sphere { center: torso, radius: 0.25 }];
    for &(sx, sy, ..) in &legs {
        // The welded `front_left_leg` etc. bodies carry these aux capsules; they are merged into the torso.
        torso_shapes.push(Shape::Capsule { a: torso, b: torso + Vector::new(0.2 * sx, 0.2 * sy, 0.0), radius: r });
    }
    let mut links = vec![Link { parent: None, origin: torso, attach: Attach::Free, shapes: torso_shapes }];
    for &(sx, sy, ankle_axis, range) in &legs {
        let hip = torso + Vector::new(0.2 * sx, 0.2 * sy, 0.0);
        let knee = hip + Vector::new(0.2 * sx, 0.2 * sy, 0.0);
        let foot = knee + Vector::new(0.4 * sx, 0.4 * sy, 0.0);
        links.push(Link {
            parent: Some(0),
            origin: hip,
            attach: Attach::Hinge(Hinge {
                axis: Vector::Z,
                anchor: hip,
                range: [-30.0 * deg, 30.0 * deg],
                armature: 1.0,
                damping: 1.0,
                stiffness: 0.0,
            }),
            shapes: vec![Shape::Capsule { a: hip, b: knee, radius: r }],
        });
        links.push(Link {
            parent: Some(links.len() - 1),
            origin: knee,
            attach: Attach::Hinge(Hinge {
                axis: ankle_axis,
                anchor: knee,
                range: [range[0] * deg, range[1] * deg],
                armature: 1.0,
                damping: 1.0,
                stiffness: 0.0,
            }),
            shapes: vec![Shape::Capsule { a: knee, b: foot, radius: r }],
        });
    }
    links
}

/// The MO-Ant environment.
pub struct Ant {
    links: Vec<Link>,
    physics: Physics,
    rig: Rig,
    spec: &'static EnvSpec,
    steps: usize,
    /// Optional Gymnasium-style healthy range of the torso height; PGMORL's Ant has none (`None`).
    height_termination: Option<(f32, f32)>,
    /// Half-width of the uniform noise on the reset's torso position and hinge angles
    /// ([`MoEnv::set_position_noise`]); PGMORL's reset has none (0).
    position_noise: f32,
}

impl Ant {
    /// PGMORL's Ant, with MuJoCo's soft contacts: terminates only on a non-finite state.
    pub(crate) fn new() -> Self {
        let links = model();
        let rig = build(&links, PHYSICS);
        Self { links, physics: PHYSICS, rig, spec: &SPEC, steps: 0, height_termination: None, position_noise: 0.0 }
    }

    /// PGMORL's Ant with rapier's contacts (`"ant-rapier-contacts"`).
    pub(crate) fn with_rapier_contacts() -> Self {
        let physics = Physics { pgs_iterations: 4, mujoco_contacts: None, mujoco_limits: None, ..PHYSICS };
        let links = model();
        let rig = build(&links, physics);
        Self {
            links,
            physics,
            rig,
            spec: &SPEC_RAPIER_CONTACTS,
            steps: 0,
            height_termination: None,
            position_noise: 0.0,
        }
    }

    /// Also terminates when the torso height leaves `[lo, hi]` (Gymnasium's Ant uses `[0.2, 1.0]`).
    #[cfg(test)]
    pub(crate) fn with_height_termination(lo: f32, hi: f32) -> Self {
        let mut ant = Self::new();
        ant.height_termination = Some((lo, hi));
        ant
    }

    fn observe(&self) -> Vec<f32> {
        let mut obs = Vec::with_capacity(SPEC.obs_dim);
        let Some((qpos, qvel)) = self.rig.root_state(0) else { return vec![f32::NAN; SPEC.obs_dim] };
        obs.extend_from_slice(&qpos[2..]);
        obs.extend((0..self.rig.num_hinges()).map(|k| self.rig.hinge_angle(k)));
        obs.extend_from_slice(&qvel);
        obs.extend((0..self.rig.num_hinges()).map(|k| self.rig.hinge_rate(k)));
        obs
    }

    fn torso_xy(&self) -> (f32, f32) {
        self.rig.body(0).map_or((f32::NAN, f32::NAN), |rb| {
            let c = rb.center_of_mass();
            (c.x, c.y)
        })
    }
}

fn build(links: &[Link], physics: Physics) -> Rig {
    build_at(links, physics, Pose::from_translation(Vector::new(0.0, 0.0, TORSO_Z)))
}

fn build_at(links: &[Link], physics: Physics, root: Pose) -> Rig {
    match Rig::build(links, physics, root) {
        Ok(rig) => rig,
        // The model is a compile-time constant; a failure here is a bug in `model()`.
        Err(e) => unreachable!("invalid ant model: {e:?}"),
    }
}

impl MoEnv for Ant {
    fn spec(&self) -> &EnvSpec {
        self.spec
    }

    /// PGMORL resets the Ant deterministically to `qpos0`, so the seed is not used: torso at 0.75 m,
    /// every hinge at 0 (the ankles outside their range, which the limits correct in the first step).
    /// With [`MoEnv::set_position_noise`] the torso position and the hinge angles are perturbed,
    /// from `seed`.
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let c = self.position_noise;
        if c == 0.0 {
            self.rig = build(&self.links, self.physics);
        } else {
            let mut rng = SplitMix64::new(seed);
            let torso = Vector::new(rng.symmetric(c), rng.symmetric(c), TORSO_Z + rng.symmetric(c));
            let hinges: Vec<f32> = (0..self.rig.num_hinges()).map(|_| rng.symmetric(c)).collect();
            self.rig = build_at(&self.links, self.physics, Pose::from_translation(torso));
            self.rig.set_state(&hinges, &[0.0; 6]);
        }
        self.steps = 0;
        self.observe()
    }

    fn set_position_noise(&mut self, scale: f32) -> bool {
        self.position_noise = super::noise_half_width(scale);
        true
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let a = check_action(self.spec, action)?;
        let mut torques = [0.0; 8];
        for (&h, &u) in ACTUATOR_HINGE.iter().zip(&a) {
            torques[h] = GEAR * u;
        }
        let (x0, y0) = self.torso_xy();
        for _ in 0..FRAME_SKIP {
            self.rig.step_with_torques(&self.links, &torques);
        }
        let (x1, y1) = self.torso_xy();
        let dt = SPEC.control_dt;
        let rewards = objectives((x1 - x0) / dt, (y1 - y0) / dt, &a).to_vec();
        let obs = self.observe();
        self.steps += 1;
        // `state_vector()` is qpos and qvel, i.e. the observation plus the torso's x and y.
        let mut terminated = !(finite(&obs) && x1.is_finite() && y1.is_finite());
        if let Some((lo, hi)) = self.height_termination {
            terminated |= !(lo..=hi).contains(&obs[0]);
        }
        Ok(Step { obs, rewards, terminated, truncated: self.steps >= SPEC.horizon })
    }

    fn energy(&self) -> Option<crate::Energy> {
        Some(self.rig.energy(&self.links))
    }
}

#[cfg(test)]
super::sanity::impl_probe!(Ant);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ctrl_cost_is_half_sum_of_squares() {
        assert_eq!(ctrl_cost(&[0.0; 8]), 0.0);
        assert!((ctrl_cost(&[1.0; 8]) - 4.0).abs() < 1e-6);
        assert!((ctrl_cost(&[0.5, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]) - 0.25).abs() < 1e-6);
    }

    #[test]
    fn objectives_add_speed_alive_bonus_and_ctrl_cost() {
        assert_eq!(objectives(0.0, 0.0, &[0.0; 8]), [1.0, 1.0]);
        assert_eq!(objectives(2.0, -1.0, &[0.0; 8]), [3.0, 0.0]);
        let [x, y] = objectives(0.0, 0.0, &[1.0; 8]);
        assert!((x + 3.0).abs() < 1e-6 && (y + 3.0).abs() < 1e-6);
    }

    #[test]
    fn model_mass_matches_mujoco() {
        let ant = Ant::new();
        let total: f32 = (0..ant.links.len()).filter_map(|i| ant.rig.body(i)).map(|rb| rb.mass()).sum();
        // MuJoCo: 0.911 kg with density 5 (spheres and capsules from geometry).
        assert!((total - 0.911).abs() < 0.005, "total mass {total}");
    }

    #[test]
    fn actuator_order_maps_every_hinge_once() {
        let mut seen = [false; 8];
        for &h in &ACTUATOR_HINGE {
            seen[h] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn height_rule_terminates_a_low_torso() {
        // The Ant settles with its torso well below 0.7 m, so this healthy range must end the episode.
        let mut ant = Ant::with_height_termination(0.7, 1.0);
        ant.reset(0);
        let ended = (0..100).any(|_| ant.step(&[0.0; 8]).is_ok_and(|s| s.terminated));
        assert!(ended);
    }

    #[test]
    fn flipped_ant_does_not_terminate_under_pgmorl_rules() {
        // PGMORL's Ant ends an episode only on a non-finite state: an upside-down Ant keeps going.
        let links = model();
        let flipped = Pose::from_parts(Vector::new(0.0, 0.0, 0.5), Rotation::from_rotation_x(std::f32::consts::PI));
        let rig = match Rig::build(&links, PHYSICS, flipped) {
            Ok(r) => r,
            Err(e) => panic!("{e:?}"),
        };
        let mut ant =
            Ant { links, physics: PHYSICS, rig, spec: &SPEC, steps: 0, height_termination: None, position_noise: 0.0 };
        for _ in 0..100 {
            let s = ant.step(&[0.0; 8]).map_err(|e| e.to_string());
            assert!(s.is_ok_and(|s| !s.terminated));
        }
        // It is really upside down: the torso's z axis points down.
        let up = ant.rig.body(0).map(|rb| (*rb.rotation() * Vector::Z).z);
        assert!(up.is_some_and(|u| u < -0.5), "{up:?}");
    }
}
