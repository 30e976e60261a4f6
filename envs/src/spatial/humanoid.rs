//! MO-Humanoid (PGMORL's `environments/humanoid.py` with its `environments/assets/humanoid.xml`, gym's
//! v2 model with a larger floor): objectives speed of the centre of mass and energy efficiency.
//!
//! Observation (376, MuJoCo's layout): `qpos[2:]` (22: torso height, torso quaternion w x y z, 17 hinge
//! angles), `qvel` (23: torso origin velocity in world axes, torso angular velocity in torso axes, 17
//! hinge rates), `cinert` (14 bodies × 10), `cvel` (14 × 6), `qfrc_actuator` (23) and `cfrc_ext`
//! (14 × 6). Body 0 is MuJoCo's world body (all zeros). `cfrc_ext` is all zeros, which is what PGMORL's
//! MuJoCo 2.0 produced (it no longer ran `mj_rnePostConstraint`; openai/gym#1541).
//!
//! A MuJoCo body with several hinges (abdomen z/y, hips x/z/y, shoulders 1/2) becomes a chain of
//! massless rapier links, one hinge each at the same anchor, which is how MuJoCo composes them. The
//! robot collides with itself as in MuJoCo (every geom has `contype = conaffinity = 1`), frictionless
//! (`condim 1`), except between a body and its parent body.
//!
//! Physics (`humanoid`): MuJoCo's soft contacts and limits with the XML's parameters and MuJoCo's Euler
//! integration of the multibody (`Physics::mujoco_euler`); `humanoid-rapier-contacts` keeps rapier's
//! contacts, limits and integration, the physics of every Humanoid result before session 13.

use super::finite;
use super::rig::{Attach, Hinge, Link, Physics, Rig, Shape, world_inertia};
use crate::rng::SplitMix64;
use crate::{EnvError, EnvSpec, MoEnv, Step, check_action};
use rapier3d::prelude::*;

/// Physics steps per control step (MuJoCo `frame_skip`).
const FRAME_SKIP: usize = 5;
/// MuJoCo `timestep`.
const DT: f32 = 0.003;
/// Torso height at reset.
const TORSO_Z: f32 = 1.4;
/// Alive bonus added to both objectives.
pub(crate) const ALIVE_BONUS: f32 = 3.0;
/// Scale of the COM speed in the speed objective.
pub(crate) const SPEED_WEIGHT: f32 = 1.25;
/// Weight of `Σctrl²` in the energy objective.
pub(crate) const ENERGY_WEIGHT: f32 = 4.0;
/// MuJoCo's motor `ctrlrange` default of this model: the physics clamps the control to ±0.4.
pub(crate) const CTRL_LIMIT: f32 = 0.4;
/// Reset noise: uniform in ±0.01 on every `qpos` and `qvel` entry.
const RESET_NOISE: f32 = 0.01;
/// Healthy range of the torso height; outside it the episode terminates.
const HEALTHY_Z: (f32, f32) = (1.0, 2.0);
/// MuJoCo bodies in model order (the world body excluded), as indices into [`model`].
pub(crate) const BODIES: [usize; 13] = [0, 2, 3, 6, 7, 8, 11, 12, 13, 15, 16, 18, 19];
/// Hinge index (qpos order) and gear of each actuator, in `<actuator>` order.
pub(crate) const ACTUATORS: [(usize, f32); 17] = [
    (1, 100.0),  // abdomen_y
    (0, 100.0),  // abdomen_z
    (2, 100.0),  // abdomen_x
    (3, 100.0),  // right_hip_x
    (4, 100.0),  // right_hip_z
    (5, 300.0),  // right_hip_y
    (6, 200.0),  // right_knee
    (7, 100.0),  // left_hip_x
    (8, 100.0),  // left_hip_z
    (9, 300.0),  // left_hip_y
    (10, 200.0), // left_knee
    (11, 25.0),  // right_shoulder1
    (12, 25.0),  // right_shoulder2
    (13, 25.0),  // right_elbow
    (14, 25.0),  // left_shoulder1
    (15, 25.0),  // left_shoulder2
    (16, 25.0),  // left_elbow
];

static SPEC: EnvSpec = EnvSpec {
    name: "humanoid",
    obs_dim: 376,
    act_dim: 17,
    num_objectives: 2,
    objective_names: &["speed", "energy"],
    horizon: 1000,
    control_dt: DT * FRAME_SKIP as f32,
};

/// The Humanoid with rapier's contacts and limits instead of MuJoCo's (the physics of every
/// Humanoid result committed before MuJoCo's became its default).
static SPEC_RAPIER_CONTACTS: EnvSpec = EnvSpec { name: "humanoid-rapier-contacts", ..SPEC };

/// MuJoCo's contact parameters of PGMORL's `humanoid.xml` (its defaults `solref` 0.02 1, `solimp`
/// 0.9 0.95 0.001; every geom, the floor's too, has `margin` 0.001, and MuJoCo 4 adds the two geoms'
/// margins: contacts act within 0.002 m, its `contact.includemargin`). Floor contacts are `condim 3`
/// with friction 1, contacts between two robot geoms `condim 1` (frictionless: the robot's friction
/// is 0 under the `Max` rule, and a pyramid with `μ = 0` is MuJoCo's single normal row); MuJoCo's
/// `R` of a contact between two bodies has the sum of their `body_invweight0`. `invweight`: the
/// feet's, for a body without its own.
const MUJOCO_CONTACTS: MujocoContacts =
    MujocoContacts { margin: 0.002, invweight: 0.238, ..MujocoContacts::MUJOCO_DEFAULTS };

/// MuJoCo's soft joint limits of PGMORL's `humanoid.xml` (defaults `solreflimit` 0.02 1,
/// `solimplimit` 0.9 0.95 0.001, joint `margin` 0); each hinge has its own `dof_invweight0`.
const MUJOCO_LIMITS: MujocoContacts = MujocoContacts { margin: 0.0, invweight: 10.0, ..MUJOCO_CONTACTS };

/// MuJoCo's `dof_invweight0` of each hinge in model order (abdomen z, y, x; right hip x, z, y, knee;
/// left hip x, z, y, knee; right shoulder 1, 2, elbow; left shoulder 1, 2, elbow), read from MuJoCo
/// 4.1 on PGMORL's XML.
const DOF_INVWEIGHT: [f32; 17] = [
    11.7845, 10.57089, 5.20196, 4.1089, 42.03592, 9.90118, 16.73881, 4.1089, 42.02998, 9.77813, 16.60128, 11.96563,
    15.9322, 23.60915, 11.96362, 15.93611, 23.61016,
];

/// MuJoCo's `body_invweight0[0]` of each link (read from MuJoCo 4.1 on PGMORL's XML); a massless
/// link (no geoms, so no contacts) repeats the body it belongs to.
const BODY_INVWEIGHT: [f32; 20] = [
    0.058651, // torso
    0.067125, 0.067125, // abdomen_z link, lwaist
    0.055446, // pelvis
    0.072438, 0.072438, 0.072438, 0.123131, 0.237999, // right hip links, thigh, shin, foot
    0.072470, 0.072470, 0.072470, 0.122942, 0.237989, // left
    0.161170, 0.161170, 0.545246, // right shoulder link, upper arm, lower arm
    0.161179, 0.161179, 0.545243, // left
];

/// Physics settings: MuJoCo's timestep with 1 rapier substep, MuJoCo's soft contacts and limits,
/// 50 PGS iterations (MuJoCo's `iterations` of this model), density 1000, floor friction 1.
const PHYSICS: Physics = Physics {
    dt: DT,
    solver_iterations: 1,
    pgs_iterations: 50,
    stabilization_iterations: 1,
    density: 1000.0,
    floor_friction: 1.0,
    prediction_distance: 0.1,
    self_collision: true,
    mujoco_contacts: Some(MUJOCO_CONTACTS),
    body_invweight: &BODY_INVWEIGHT,
    mujoco_limits: Some(MUJOCO_LIMITS),
    dof_invweight: &DOF_INVWEIGHT,
    mujoco_euler: true,
    mujoco_exact_rows: false,
};

/// Rapier's contacts and limits (`humanoid-rapier-contacts`): 1 substep and 4 PGS iterations (in the
/// 2,500-step random and bang-bang runs: limit overshoot 2.4°, deepest contact 0.8 cm; with 2 substeps
/// 1.9° and 0.5 cm, at half the speed).
const PHYSICS_RAPIER_CONTACTS: Physics = Physics {
    pgs_iterations: 4,
    mujoco_contacts: None,
    body_invweight: &[],
    mujoco_limits: None,
    dof_invweight: &[],
    mujoco_euler: false,
    ..PHYSICS
};

/// The speed objective `1.25·vx_COM + 3`.
pub(crate) fn speed_objective(vx_com: f32) -> f32 {
    SPEED_WEIGHT * vx_com + ALIVE_BONUS
}

/// The energy objective `3 − 4·Σctrl² + 3`, on the control as given (PGMORL uses the raw `data.ctrl`,
/// before MuJoCo's ±0.4 clamp).
pub(crate) fn energy_objective(ctrl: &[f32]) -> f32 {
    3.0 - ENERGY_WEIGHT * ctrl.iter().map(|c| c * c).sum::<f32>() + ALIVE_BONUS
}

/// Motor torques per hinge (qpos order): `gear · clamp(ctrl, ±0.4)`.
pub(crate) fn hinge_torques(ctrl: &[f32]) -> [f32; 17] {
    let mut t = [0.0; 17];
    for (&(h, gear), &c) in ACTUATORS.iter().zip(ctrl) {
        t[h] = gear * c.clamp(-CTRL_LIMIT, CTRL_LIMIT);
    }
    t
}

fn hinge(axis: [f32; 3], anchor: Vector, range: [f32; 2], armature: f32, damping: f32, stiffness: f32) -> Attach {
    let deg = std::f32::consts::PI / 180.0;
    Attach::Hinge(Hinge {
        axis: Vector::from(axis),
        anchor,
        range: [range[0] * deg, range[1] * deg],
        armature,
        damping,
        stiffness,
    })
}

fn capsule(o: Vector, a: [f32; 3], b: [f32; 3], radius: f32) -> Shape {
    Shape::Capsule { a: o + Vector::from(a), b: o + Vector::from(b), radius }
}

fn sphere(o: Vector, c: [f32; 3], radius: f32) -> Shape {
    Shape::Sphere { center: o + Vector::from(c), radius }
}

/// The Humanoid's links. Positions follow the `<body pos>` chain of `humanoid.xml`; the two
/// `quat="1 0 -0.002 0"` tilts of lwaist and pelvis (0.23°) are dropped.
pub(crate) fn model() -> Vec<Link> {
    let v = Vector::new;
    let torso = v(0.0, 0.0, TORSO_Z);
    let lwaist = torso + v(-0.01, 0.0, -0.26);
    let abdomen = lwaist + v(0.0, 0.0, 0.065);
    let pelvis = lwaist + v(0.0, 0.0, -0.165);
    let mut links = vec![
        // 0 torso
        Link {
            parent: None,
            origin: torso,
            attach: Attach::Free,
            shapes: vec![
                capsule(torso, [0.0, -0.07, 0.0], [0.0, 0.07, 0.0], 0.07),
                sphere(torso, [0.0, 0.0, 0.19], 0.09),
                capsule(torso, [-0.01, -0.06, -0.12], [-0.01, 0.06, -0.12], 0.06),
            ],
        },
        // 1 abdomen_z (massless)
        Link {
            parent: Some(0),
            origin: abdomen,
            attach: hinge([0.0, 0.0, 1.0], abdomen, [-45.0, 45.0], 0.02, 5.0, 20.0),
            shapes: vec![],
        },
        // 2 lwaist, abdomen_y
        Link {
            parent: Some(1),
            origin: lwaist,
            attach: hinge([0.0, 1.0, 0.0], abdomen, [-75.0, 30.0], 0.02, 5.0, 10.0),
            shapes: vec![capsule(lwaist, [0.0, -0.06, 0.0], [0.0, 0.06, 0.0], 0.06)],
        },
        // 3 pelvis, abdomen_x
        Link {
            parent: Some(2),
            origin: pelvis,
            attach: hinge([1.0, 0.0, 0.0], pelvis + v(0.0, 0.0, 0.1), [-35.0, 35.0], 0.02, 5.0, 10.0),
            shapes: vec![capsule(pelvis, [-0.02, -0.07, 0.0], [-0.02, 0.07, 0.0], 0.09)],
        },
    ];
    // Legs: side s = -1 (right, links 4..=8) and +1 (left, 9..=13).
    for s in [-1.0f32, 1.0] {
        let thigh = pelvis + v(0.0, 0.1 * s, -0.04);
        let shin = thigh + v(0.0, -0.01 * s, -0.403);
        let foot = shin + v(0.0, 0.0, -0.45);
        let base = links.len();
        // Left hip axes are mirrored (-x, -z); the left hip_y armature is 0.01 against the right's 0.008.
        let hip_y_armature = if s < 0.0 { 0.008 } else { 0.01 };
        let knee_stiffness = if s < 0.0 { 0.0 } else { 1.0 };
        links.push(Link {
            parent: Some(3),
            origin: thigh,
            attach: hinge([-s, 0.0, 0.0], thigh, [-25.0, 5.0], 0.01, 5.0, 10.0),
            shapes: vec![],
        });
        links.push(Link {
            parent: Some(base),
            origin: thigh,
            attach: hinge([0.0, 0.0, -s], thigh, [-60.0, 35.0], 0.01, 5.0, 10.0),
            shapes: vec![],
        });
        links.push(Link {
            parent: Some(base + 1),
            origin: thigh,
            attach: hinge([0.0, 1.0, 0.0], thigh, [-110.0, 20.0], hip_y_armature, 5.0, 20.0),
            shapes: vec![capsule(thigh, [0.0, 0.0, 0.0], [0.0, -0.01 * s, -0.34], 0.06)],
        });
        links.push(Link {
            parent: Some(base + 2),
            origin: shin,
            attach: hinge([0.0, -1.0, 0.0], shin + v(0.0, 0.0, 0.02), [-160.0, -2.0], 0.006, 1.0, knee_stiffness),
            shapes: vec![capsule(shin, [0.0, 0.0, 0.0], [0.0, 0.0, -0.3], 0.049)],
        });
        links.push(Link {
            parent: Some(base + 3),
            origin: foot,
            attach: Attach::Weld,
            shapes: vec![sphere(foot, [0.0, 0.0, 0.1], 0.075)],
        });
    }
    // Arms: right (links 14..=16) then left (17..=19).
    for s in [-1.0f32, 1.0] {
        let upper = torso + v(0.0, 0.17 * s, 0.06);
        let lower = upper + v(0.18, 0.18 * s, -0.18);
        let base = links.len();
        let (range, elbow_axis) =
            if s < 0.0 { ([-85.0, 60.0], [0.0, -1.0, 1.0]) } else { ([-60.0, 85.0], [0.0, -1.0, -1.0]) };
        links.push(Link {
            parent: Some(0),
            origin: upper,
            attach: hinge([2.0, -s, 1.0], upper, range, 0.0068, 1.0, 1.0),
            shapes: vec![],
        });
        links.push(Link {
            parent: Some(base),
            origin: upper,
            attach: hinge([0.0, s, 1.0], upper, range, 0.0051, 1.0, 1.0),
            shapes: vec![capsule(upper, [0.0, 0.0, 0.0], [0.16, 0.16 * s, -0.16], 0.04)],
        });
        links.push(Link {
            parent: Some(base + 1),
            origin: lower,
            attach: hinge(elbow_axis, lower, [-90.0, 50.0], 0.0028, 1.0, 0.0),
            shapes: vec![
                capsule(lower, [0.01, -0.01 * s, 0.01], [0.17, -0.17 * s, 0.17], 0.031),
                sphere(lower, [0.18, -0.18 * s, 0.18], 0.04),
            ],
        });
    }
    links
}

/// The MO-Humanoid environment.
pub struct Humanoid {
    links: Vec<Link>,
    physics: Physics,
    spec: &'static EnvSpec,
    rig: Rig,
    steps: usize,
    /// Half-width of the uniform reset noise on every `qpos` and `qvel` entry (0: PGMORL's `qpos0`).
    reset_noise: f32,
    /// Half-width of the uniform noise on the root position and hinge angles alone
    /// ([`MoEnv::set_position_noise`]; 0: none); when set it replaces `reset_noise`.
    position_noise: f32,
    /// The last (clipped) control, for `qfrc_actuator`.
    ctrl: [f32; 17],
}

impl Humanoid {
    /// A Humanoid, reset with seed 0.
    pub(crate) fn new() -> Self {
        Self::with_physics(PHYSICS, &SPEC)
    }

    /// The Humanoid with rapier's contacts and limits instead of MuJoCo's (the physics of every
    /// Humanoid result committed before MuJoCo's became its default).
    pub(crate) fn with_rapier_contacts() -> Self {
        Self::with_physics(PHYSICS_RAPIER_CONTACTS, &SPEC_RAPIER_CONTACTS)
    }

    fn with_physics(physics: Physics, spec: &'static EnvSpec) -> Self {
        let links = model();
        let rig = build(&links, physics, Pose::from_translation(Vector::new(0.0, 0.0, TORSO_Z)));
        let mut h = Self {
            links,
            physics,
            spec,
            rig,
            steps: 0,
            reset_noise: RESET_NOISE,
            position_noise: 0.0,
            ctrl: [0.0; 17],
        };
        h.reset(0);
        h
    }

    /// Whole-robot centre of mass (MuJoCo's mass-weighted mean of `xipos`, i.e. `subtree_com` of the root).
    fn com(&self) -> Vector {
        let (mut m, mut mc) = (0.0, Vector::ZERO);
        for &i in &BODIES {
            if let Some(rb) = self.rig.body(i) {
                m += rb.mass();
                mc += rb.mass() * rb.center_of_mass();
            }
        }
        mc / m
    }

    fn observe(&self) -> Vec<f32> {
        let mut obs = Vec::with_capacity(SPEC.obs_dim);
        let Some((qpos, qvel)) = self.rig.root_state(0) else { return vec![f32::NAN; SPEC.obs_dim] };
        let n = self.rig.num_hinges();
        obs.extend_from_slice(&qpos[2..]);
        obs.extend((0..n).map(|k| self.rig.hinge_angle(k)));
        obs.extend_from_slice(&qvel);
        obs.extend((0..n).map(|k| self.rig.hinge_rate(k)));
        let p = self.com();
        // cinert: world body first, all zeros.
        obs.extend_from_slice(&[0.0; 10]);
        for &i in &BODIES {
            let Some(rb) = self.rig.body(i) else { return vec![f32::NAN; SPEC.obs_dim] };
            obs.extend_from_slice(&com_inertia(rb, p));
        }
        // cvel: angular then linear velocity of the body at the point `p`.
        obs.extend_from_slice(&[0.0; 6]);
        for &i in &BODIES {
            let Some(rb) = self.rig.body(i) else { return vec![f32::NAN; SPEC.obs_dim] };
            let (linvel, w) = self.rig.body_velocity(i);
            let v = linvel + w.cross(p - rb.center_of_mass());
            obs.extend_from_slice(&[w.x, w.y, w.z, v.x, v.y, v.z]);
        }
        // qfrc_actuator: nothing on the free root's 6 DoFs.
        obs.extend_from_slice(&[0.0; 6]);
        obs.extend_from_slice(&hinge_torques(&self.ctrl));
        // cfrc_ext: zeros, as in PGMORL's MuJoCo 2.0.
        obs.extend_from_slice(&[0.0; 14 * 6]);
        obs
    }
}

/// MuJoCo's `cinert` entry of a body: inertia about `p` in world axes (xx, yy, zz, xy, xz, yz), then
/// `mass·(com − p)` and the mass.
fn com_inertia(rb: &RigidBody, p: Vector) -> [f32; 10] {
    let m = rb.mass();
    let i = world_inertia(rb);
    let d = rb.center_of_mass() - p;
    let c = |row: usize, col: usize| i.col(col)[row];
    [
        c(0, 0) + m * (d.y * d.y + d.z * d.z),
        c(1, 1) + m * (d.x * d.x + d.z * d.z),
        c(2, 2) + m * (d.x * d.x + d.y * d.y),
        c(0, 1) - m * d.x * d.y,
        c(0, 2) - m * d.x * d.z,
        c(1, 2) - m * d.y * d.z,
        m * d.x,
        m * d.y,
        m * d.z,
        m,
    ]
}

fn build(links: &[Link], physics: Physics, root: Pose) -> Rig {
    match Rig::build(links, physics, root) {
        Ok(rig) => rig,
        // The model is a compile-time constant; a failure here is a bug in `model()`.
        Err(e) => unreachable!("invalid humanoid model: {e:?}"),
    }
}

impl MoEnv for Humanoid {
    fn spec(&self) -> &EnvSpec {
        self.spec
    }

    /// `qpos0` and zero velocity plus uniform noise in ±0.01 on every `qpos` (root position,
    /// quaternion components, then renormalised, hinge angles) and `qvel` entry, drawn from `seed`
    /// (none after [`MoEnv::set_deterministic_reset`]; with [`MoEnv::set_position_noise`], noise on
    /// the root position and the hinge angles alone).
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = SplitMix64::new(seed);
        // Noise on the positions, the quaternion and the velocities.
        let (c, c_quat, c_vel) = if self.position_noise > 0.0 {
            (self.position_noise, 0.0, 0.0)
        } else {
            (self.reset_noise, self.reset_noise, self.reset_noise)
        };
        let pos = Vector::new(rng.symmetric(c), rng.symmetric(c), TORSO_Z + rng.symmetric(c));
        let (w, x, y, z) =
            (1.0 + rng.symmetric(c_quat), rng.symmetric(c_quat), rng.symmetric(c_quat), rng.symmetric(c_quat));
        let quat = Rotation::from_xyzw(x, y, z, w).normalize();
        let q: Vec<f32> = (0..17).map(|_| rng.symmetric(c)).collect();
        let mut qvel: Vec<f32> = (0..23).map(|_| rng.symmetric(c_vel)).collect();
        // MuJoCo's free-joint angular velocity is in body axes; rapier's generalized one in world axes.
        let w_world = quat * Vector::new(qvel[3], qvel[4], qvel[5]);
        qvel[3..6].copy_from_slice(&[w_world.x, w_world.y, w_world.z]);
        self.rig = build(&self.links, self.physics, Pose::from_parts(pos, quat));
        self.rig.set_state(&q, &qvel);
        self.steps = 0;
        self.ctrl = [0.0; 17];
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let a = check_action(self.spec, action)?;
        self.ctrl.copy_from_slice(&a);
        let torques = hinge_torques(&a);
        let x0 = self.com().x;
        for _ in 0..FRAME_SKIP {
            self.rig.step_with_torques(&self.links, &torques);
        }
        let x1 = self.com().x;
        let rewards = vec![speed_objective((x1 - x0) / SPEC.control_dt), energy_objective(&a)];
        let obs = self.observe();
        self.steps += 1;
        let z = obs[0];
        let terminated = !(finite(&obs) && x1.is_finite()) || z < HEALTHY_Z.0 || z > HEALTHY_Z.1;
        Ok(Step { obs, rewards, terminated, truncated: self.steps >= SPEC.horizon })
    }

    /// PGMORL's Humanoid adds reset noise; without it the episode starts at `qpos0` at rest.
    fn set_deterministic_reset(&mut self) -> bool {
        self.reset_noise = 0.0;
        true
    }

    fn set_position_noise(&mut self, scale: f32) -> bool {
        self.position_noise = super::noise_half_width(scale);
        true
    }

    fn energy(&self) -> Option<crate::Energy> {
        Some(self.rig.energy(&self.links))
    }
}

#[cfg(test)]
super::sanity::impl_probe!(Humanoid);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_objective_scales_com_speed_and_adds_alive_bonus() {
        assert_eq!(speed_objective(0.0), 3.0);
        assert_eq!(speed_objective(2.0), 5.5);
        assert_eq!(speed_objective(-2.4), 0.0);
    }

    #[test]
    fn energy_objective_is_six_minus_four_sum_of_squares() {
        assert_eq!(energy_objective(&[0.0; 17]), 6.0);
        assert!((energy_objective(&[0.5; 17]) - (6.0 - 17.0)).abs() < 1e-5);
    }

    #[test]
    fn torques_clamp_control_to_ctrlrange_and_apply_gear() {
        let mut ctrl = [0.0; 17];
        ctrl[5] = 1.0; // right_hip_y, gear 300, clamped to 0.4
        ctrl[0] = -0.1; // abdomen_y → hinge 1, gear 100
        let t = hinge_torques(&ctrl);
        assert!((t[5] - 120.0).abs() < 1e-4);
        assert!((t[1] + 10.0).abs() < 1e-4);
        assert_eq!(t.iter().filter(|&&x| x != 0.0).count(), 2);
        assert_eq!(hinge_torques(&[0.0; 17]), [0.0; 17]);
    }

    /// In free fall only gravity acts on the robot, so its centre of mass keeps its horizontal
    /// position whatever the motors do; integrators only approximate that. Under `half`, in the
    /// 9 control steps before the feet land, MuJoCo's moves 0.015 mm (RK4, this model's
    /// integrator) or 4.309 mm (its Euler), ours 4.307 mm. Rapier's own integration (rotating
    /// the torso about its origin, linearly implicit Coriolis forces) moved it 24.6 mm, either
    /// fix alone 19.7 mm.
    #[test]
    fn free_fall_keeps_the_centre_of_mass_over_its_start() {
        let mut h = Humanoid::new();
        h.set_deterministic_reset();
        h.reset(0);
        let start = h.com();
        let mut drift: f32 = 0.0;
        for _ in 0..9 {
            h.step(&[0.5; 17]).unwrap();
            let com = h.com();
            drift = drift.max(Vector::new(com.x - start.x, com.y - start.y, 0.0).length());
        }
        assert!(drift < 0.006, "the centre of mass moved {drift} m horizontally in free fall");
    }

    /// The observed torso velocity is the velocity the step ended with: with MuJoCo's Euler
    /// integration the torso's centre of mass moved by exactly `v·dt` in a physics step, `v` its
    /// velocity at the end of it. Rapier's `RigidBody::linvel` of a multibody link is the step's
    /// start velocity instead (here 23 % off: the robot is falling onto its feet).
    #[test]
    fn body_velocity_is_the_end_of_step_velocity() {
        let mut h = Humanoid::new();
        h.set_deterministic_reset();
        h.reset(0);
        let torques = hinge_torques(&[0.5; 17]);
        for _ in 0..3 {
            h.rig.step_with_torques(&h.links, &torques);
        }
        let c0 = h.rig.body(0).unwrap().center_of_mass();
        h.rig.step_with_torques(&h.links, &torques);
        let c1 = h.rig.body(0).unwrap().center_of_mass();
        let moved = (c1 - c0) / DT;
        let (v, _) = h.rig.body_velocity(0);
        let stale = h.rig.body(0).unwrap().linvel();
        let err = (moved - v).length() / v.length();
        println!("displacement/dt {moved:?}, body_velocity {v:?} ({err:.2e}), RigidBody::linvel {stale:?}");
        assert!(err < 1e-3, "torso COM moved at {moved:?} m/s, body_velocity says {v:?}");
    }

    #[test]
    fn masses_match_mujoco() {
        let h = Humanoid::new();
        let mass: Vec<f32> = BODIES.iter().filter_map(|&i| h.rig.body(i)).map(|rb| rb.mass()).collect();
        // MuJoCo 4.0.1's `body_mass` for this model (density 1000, masses from the geoms).
        let mujoco = [8.907, 2.262, 6.616, 4.752, 2.756, 1.767, 4.752, 2.756, 1.767, 1.661, 1.230, 1.661, 1.230];
        assert_eq!(mass.len(), mujoco.len());
        for (m, want) in mass.iter().zip(mujoco) {
            assert!((m - want).abs() < 2e-3, "{mass:?}");
        }
    }

    #[test]
    fn observation_layout() {
        let mut h = Humanoid::new();
        let obs = h.reset(3);
        assert_eq!(obs.len(), 376);
        // cinert of the world body is zero, and the masses sit at every 10th entry after it.
        let cinert = &obs[45..185];
        assert!(cinert[..10].iter().all(|&x| x == 0.0));
        let total: f32 = (1..14).map(|b| cinert[10 * b + 9]).sum();
        assert!(total > 30.0);
        // Σ m·(com − p) over the bodies is zero because p is the whole-robot COM.
        for k in 6..9 {
            let s: f32 = (1..14).map(|b| cinert[10 * b + k]).sum();
            assert!(s.abs() < 1e-3, "{s}");
        }
        // Reset noise: the torso height is within ±0.01 of 1.4 and differs between seeds.
        assert!((obs[0] - 1.4).abs() <= 0.01);
        assert_ne!(h.reset(4)[0], obs[0]);
        assert!(obs[obs.len() - 84..].iter().all(|&x| x == 0.0));
    }

    #[test]
    fn reset_noise_bounds_every_qpos_and_qvel_entry() {
        let mut h = Humanoid::new();
        for seed in 0..5 {
            let obs = h.reset(seed);
            // Quaternion: noise then normalisation keeps it within about ±0.01 of (1, 0, 0, 0).
            assert!((obs[1] - 1.0).abs() < 0.02 && obs[2..5].iter().all(|q| q.abs() < 0.011));
            // Hinge angles, and every qvel entry (root linear velocity in world axes and angular
            // velocity in torso axes as MuJoCo reports them), are the ±0.01 noise itself.
            assert!(obs[5..22].iter().all(|q| q.abs() <= 0.0101), "{:?}", &obs[5..22]);
            assert!(obs[22..45].iter().all(|v| v.abs() <= 0.0101), "{:?}", &obs[22..45]);
            assert!(obs[22..45].iter().any(|v| v.abs() > 0.001));
        }
    }
}
