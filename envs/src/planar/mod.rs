//! Planar robots on `rapier2d`: Hopper (2 and 3 objectives), HalfCheetah, Walker2d, Swimmer.
//!
//! Models, objectives, terminations and horizons follow the PGMORL reference environments
//! (mit-gfx/PGMORL `environments/`); see `envs/README.md` for every deviation from MuJoCo.

mod model;
mod rewards;
mod sim;

use crate::rng::SplitMix64;
use crate::{EnvError, EnvSpec, MoEnv, Step, check_action};
use sim::Sim;

/// Which planar robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanarKind {
    /// MO-Hopper-v2: speed and jumping height.
    Hopper,
    /// MO-Hopper-v3: speed, jumping height and energy.
    Hopper3,
    /// MO-HalfCheetah-v2: speed and energy efficiency.
    HalfCheetah,
    /// MO-Walker2d-v2: speed and energy efficiency.
    Walker2d,
    /// MO-Swimmer-v2: speed and energy efficiency.
    Swimmer,
}

/// The suffix of the registry names whose robots use rapier's own contact and limit models instead of
/// MuJoCo's soft ones ([`PlanarEnv::set_mujoco_contacts`]): `hopper-rapier-contacts` and so on (see
/// [`crate::RAPIER_CONTACT_NAMES`]), the physics of every result committed before MuJoCo's contacts
/// became the default.
pub const RAPIER_CONTACTS_SUFFIX: &str = "-rapier-contacts";

/// The suffix of the names that, before MuJoCo's soft contacts became the default, chose them
/// (`hopper-mujoco-contacts`, …). They are still accepted, for the runs and files that recorded
/// them, and build the default robot (whose `spec().name` is the plain name).
pub const MUJOCO_CONTACTS_SUFFIX: &str = "-mujoco-contacts";

impl PlanarKind {
    /// The kind registered under `name`, if it is a planar robot.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "hopper" => Self::Hopper,
            "hopper-3obj" => Self::Hopper3,
            "halfcheetah" => Self::HalfCheetah,
            "walker2d" => Self::Walker2d,
            "swimmer" => Self::Swimmer,
            _ => return None,
        })
    }

    fn model(self) -> model::Model {
        match self {
            Self::Hopper | Self::Hopper3 => model::hopper(),
            Self::HalfCheetah => model::halfcheetah(),
            Self::Walker2d => model::walker2d(),
            Self::Swimmer => model::swimmer(),
        }
    }

    /// Gymnasium v5's reset noise: (qpos half-width, qvel scale, qvel is normal rather than uniform).
    fn default_noise(self) -> (f32, f32, bool) {
        match self {
            Self::Hopper | Self::Hopper3 | Self::Walker2d => (5e-3, 5e-3, false),
            Self::HalfCheetah => (0.1, 0.1, true),
            Self::Swimmer => (0.1, 0.1, false),
        }
    }

    /// The registry name of this robot with rapier's contacts, if it has contacts.
    fn rapier_contacts_name(self) -> Option<&'static str> {
        match self {
            Self::Hopper => Some("hopper-rapier-contacts"),
            Self::Hopper3 => Some("hopper-3obj-rapier-contacts"),
            Self::HalfCheetah => Some("halfcheetah-rapier-contacts"),
            Self::Walker2d => Some("walker2d-rapier-contacts"),
            Self::Swimmer => None,
        }
    }

    fn spec(self, m: &model::Model) -> EnvSpec {
        let (name, obs_dim, objective_names): (&'static str, usize, &'static [&'static str]) = match self {
            Self::Hopper => ("hopper", 11, &["speed", "height"]),
            Self::Hopper3 => ("hopper-3obj", 11, &["speed", "height", "energy"]),
            Self::HalfCheetah => ("halfcheetah", 17, &["speed", "energy"]),
            Self::Walker2d => ("walker2d", 17, &["speed", "energy"]),
            Self::Swimmer => ("swimmer", 8, &["speed", "energy"]),
        };
        EnvSpec {
            name,
            obs_dim,
            act_dim: m.num_hinges(),
            num_objectives: objective_names.len(),
            objective_names,
            // PGMORL registers every planar env with max_episode_steps = 500.
            horizon: 500,
            control_dt: m.dt * m.frame_skip as f32,
        }
    }
}

/// A world-space capsule of a robot's geometry, for rendering and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// First endpoint (x forward, y up), metres.
    pub a: [f32; 2],
    /// Second endpoint.
    pub b: [f32; 2],
    /// Radius.
    pub radius: f32,
}

/// One of the planar PGMORL environments. Build it with [`PlanarEnv::new`] or through [`crate::make`].
pub struct PlanarEnv {
    kind: PlanarKind,
    spec: EnvSpec,
    model: model::Model,
    sim: Sim,
    /// `ctrl = ctrl_scale ⊙ action`.
    ctrl_scale: Vec<f32>,
    noise: (f32, f32, bool),
    /// `init_qpos[1]` of the reference code (rest height), for the jumping objective.
    z0: f32,
    t: usize,
}

impl std::fmt::Debug for PlanarEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanarEnv").field("kind", &self.kind).field("t", &self.t).finish_non_exhaustive()
    }
}

impl PlanarEnv {
    /// Builds a planar environment by registry name (`"hopper"`, `"hopper-3obj"`, `"halfcheetah"`,
    /// `"walker2d"`, `"swimmer"`, or one of them but the Swimmer with [`RAPIER_CONTACTS_SUFFIX`] for
    /// rapier's contacts instead of MuJoCo's, or with the former [`MUJOCO_CONTACTS_SUFFIX`]), reset
    /// with seed 0.
    pub fn new(name: &str) -> Result<Self, EnvError> {
        let unknown = || EnvError::UnknownEnv { name: name.to_owned() };
        let with_contacts =
            |base: &str| PlanarKind::from_name(base).filter(|k| k.rapier_contacts_name().is_some()).ok_or_else(unknown);
        if let Some(base) = name.strip_suffix(RAPIER_CONTACTS_SUFFIX) {
            let kind = with_contacts(base)?;
            let mut model = kind.model();
            model.mujoco_contacts = false;
            let mut env = Self::with_model(kind, model);
            env.set_mujoco_contacts(false); // names the physics
            Ok(env)
        } else if let Some(base) = name.strip_suffix(MUJOCO_CONTACTS_SUFFIX) {
            Ok(Self::from_kind(with_contacts(base)?))
        } else {
            Ok(Self::from_kind(PlanarKind::from_name(name).ok_or_else(unknown)?))
        }
    }

    /// Builds the environment of `kind`, reset with seed 0.
    pub fn from_kind(kind: PlanarKind) -> Self {
        Self::with_model(kind, kind.model())
    }

    fn with_model(kind: PlanarKind, model: model::Model) -> Self {
        let spec = kind.spec(&model);
        let ctrl_scale = model.bodies.iter().filter_map(|b| b.hinge).map(|h| h.ctrl_scale).collect();
        let noise = kind.default_noise();
        let mut rng = SplitMix64::new(0);
        let sim = Sim::new(&model, &mut rng, 0.0, 0.0, false);
        let z0 = sim.qpos()[1];
        let mut env = Self { kind, spec, model, sim, ctrl_scale, noise, z0, t: 0 };
        env.reset(0);
        env
    }

    /// Which robot this is.
    pub fn kind(&self) -> PlanarKind {
        self.kind
    }

    /// Sets the reset noise: `qpos` uniform in `±pos`, `qvel` uniform in `±vel` (normal with standard
    /// deviation `vel` for HalfCheetah, as in Gymnasium). `(0, 0)` gives the PGMORL reference code's
    /// deterministic reset. Takes effect at the next [`MoEnv::reset`].
    pub fn set_reset_noise(&mut self, pos: f32, vel: f32) {
        self.noise.0 = pos.abs();
        self.noise.1 = vel.abs();
    }

    /// Whether the robot–floor contacts follow MuJoCo's soft contact model (the XML's `solref`,
    /// `solimp`, `margin`, `condim 3` pyramidal friction; the vendored rapier's
    /// `IntegrationParameters::mujoco_contacts`) and the joint limits MuJoCo's soft limits
    /// (`solreflimit`, `solimplimit`; `IntegrationParameters::mujoco_limits`), the default, or
    /// rapier's own contacts and limits (`false`): with MuJoCo's the agreement suite's rows match
    /// MuJoCo far more closely (`envs/README.md`). The
    /// registry names with [`RAPIER_CONTACTS_SUFFIX`] build robots with rapier's; `spec().name`
    /// follows the setting, so a run records which physics it used. Takes effect at the next
    /// [`MoEnv::reset`]; no effect on the Swimmer (no contacts).
    pub fn set_mujoco_contacts(&mut self, on: bool) {
        if let Some(rigid) = self.kind.rapier_contacts_name() {
            self.model.mujoco_contacts = on;
            let base = self.kind.spec(&self.model).name;
            self.spec.name = if on { base } else { rigid };
        }
    }

    /// Whether the contacts follow MuJoCo's soft model ([`PlanarEnv::set_mujoco_contacts`]).
    pub fn mujoco_contacts(&self) -> bool {
        self.model.mujoco_contacts
    }

    /// MuJoCo-style generalized positions (`qpos`): root x, root z, root pitch, hinge angles.
    pub fn qpos(&self) -> Vec<f32> {
        self.sim.qpos()
    }

    /// MuJoCo-style generalized velocities (`qvel`), unclipped.
    pub fn qvel(&self) -> Vec<f32> {
        self.sim.qvel()
    }

    /// The robot's capsules in world coordinates (x forward, y up; Swimmer: the horizontal plane).
    pub fn capsules(&self) -> Vec<Capsule> {
        self.sim.capsules().into_iter().map(|(a, b, radius)| Capsule { a, b, radius }).collect()
    }

    /// Whether the robot stands on a floor at height 0 (every robot but Swimmer).
    pub fn has_floor(&self) -> bool {
        self.model.floor_friction.is_some()
    }

    /// Largest linear (m/s) and angular (rad/s) speed of any body.
    pub fn max_body_speeds(&self) -> (f32, f32) {
        self.sim.max_speeds()
    }

    /// Whether the whole physical state is finite.
    pub fn is_finite(&self) -> bool {
        self.sim.is_finite()
    }

    fn observe(&self) -> Vec<f32> {
        let qpos = self.sim.qpos();
        let qvel = self.sim.qvel();
        let (skip, clip) = match self.kind {
            PlanarKind::Hopper | PlanarKind::Hopper3 | PlanarKind::Walker2d => (1, true),
            PlanarKind::HalfCheetah => (1, false),
            PlanarKind::Swimmer => (2, false),
        };
        let mut obs = Vec::with_capacity(self.spec.obs_dim);
        obs.extend_from_slice(&qpos[skip..]);
        obs.extend(qvel.iter().map(|&v| if clip { v.clamp(-10.0, 10.0) } else { v }));
        obs
    }
}

impl MoEnv for PlanarEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = SplitMix64::new(seed);
        let (p, v, normal) = self.noise;
        self.sim = Sim::new(&self.model, &mut rng, p, v, normal);
        self.t = 0;
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let action = check_action(&self.spec, action)?;
        let ctrl: Vec<f32> = action.iter().zip(&self.ctrl_scale).map(|(a, s)| a * s).collect();
        let x_before = self.sim.root_x();
        self.sim.step(&ctrl);
        let vx = (self.sim.root_x() - x_before) / self.spec.control_dt;
        let qpos = self.sim.qpos();
        let (rewards, terminated) = match self.kind {
            PlanarKind::Hopper => (
                vec![rewards::hopper_run(vx, &ctrl), rewards::hopper_jump(qpos[1], self.z0, &ctrl)],
                rewards::hopper_done(&qpos),
            ),
            PlanarKind::Hopper3 => (
                vec![rewards::hopper3_run(vx), rewards::hopper3_jump(qpos[1], self.z0), rewards::energy(&ctrl)],
                rewards::hopper_done(&qpos),
            ),
            PlanarKind::HalfCheetah => {
                (vec![rewards::cheetah_run(vx), rewards::energy(&ctrl)], rewards::cheetah_done(&qpos))
            }
            PlanarKind::Walker2d => {
                (vec![rewards::walker_speed(vx), rewards::energy(&ctrl)], rewards::walker_done(&qpos))
            }
            PlanarKind::Swimmer => (vec![rewards::swimmer_forward(vx), rewards::swimmer_energy(&ctrl)], false),
        };
        // A diverged simulation ends the episode instead of feeding NaN to the learner.
        let terminated = terminated || !self.sim.is_finite();
        self.t += 1;
        Ok(Step { obs: self.observe(), rewards, terminated, truncated: self.t >= self.spec.horizon })
    }

    fn set_deterministic_reset(&mut self) -> bool {
        self.set_reset_noise(0.0, 0.0);
        true
    }

    fn energy(&self) -> Option<crate::Energy> {
        Some(self.sim.energy())
    }
}

/// Builds a planar environment by registry name, or `None` when the name is not a planar robot.
pub(crate) fn make(name: &str) -> Option<Box<dyn MoEnv>> {
    PlanarEnv::new(name).ok().map(|e| Box::new(e) as Box<dyn MoEnv>)
}
