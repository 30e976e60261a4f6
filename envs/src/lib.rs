//! Multi-objective robot locomotion environments: the seven problems of PGMORL (Xu et al., ICML 2020)
//! on Rapier.
//!
//! Every environment implements [`MoEnv`]: a gym-like interface whose reward is a vector with one entry
//! per objective. Build one by name with [`make`]:
//!
//! ```no_run
//! let mut env = pgmorl_envs::make("hopper").unwrap();
//! let obs = env.reset(7);
//! assert_eq!(obs.len(), env.spec().obs_dim);
//! let step = env.step(&vec![0.0; env.spec().act_dim]).unwrap();
//! assert_eq!(step.rewards.len(), env.spec().num_objectives);
//! ```

mod batch;
mod planar;
mod render;
mod rng;
mod spatial;

/// Static description of an environment: its dimensions and objectives.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Registry name, e.g. `"hopper-3obj"`.
    pub name: &'static str,
    /// Length of an observation vector.
    pub obs_dim: usize,
    /// Length of an action vector. Every action component is clipped to `[-1, 1]`.
    pub act_dim: usize,
    /// Number of objectives m (length of the reward vector).
    pub num_objectives: usize,
    /// One short name per objective, in reward order (e.g. `["speed", "height"]`).
    pub objective_names: &'static [&'static str],
    /// Episode length in control steps after which an episode is truncated.
    pub horizon: usize,
    /// Seconds of simulated time per control step (physics dt × sub-steps).
    pub control_dt: f32,
}

/// What one control step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Vec<f32>,
    /// One reward per objective, in [`EnvSpec::objective_names`] order.
    pub rewards: Vec<f32>,
    /// The episode ended by the environment's termination rule (e.g. a fallen hopper).
    pub terminated: bool,
    /// The episode reached [`EnvSpec::horizon`].
    pub truncated: bool,
}

/// Errors of the environment API.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// No environment has this name.
    #[error(
        "unknown environment {name:?}; valid names are: {}, and with rapier's contacts instead of MuJoCo's: {}",
        NAMES.join(", "),
        RAPIER_CONTACT_NAMES.join(", ")
    )]
    UnknownEnv {
        /// The name that was asked for.
        name: String,
    },
    /// The action has the wrong number of components.
    #[error("action has {got} components, environment {env} expects {expected}")]
    ActionDim {
        /// Environment name.
        env: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The action contains NaN or an infinity.
    #[error("action component {index} is not finite ({value})")]
    NonFiniteAction {
        /// Index of the first bad component.
        index: usize,
        /// Its value.
        value: f32,
    },
}

/// A multi-objective environment.
///
/// The same seed followed by the same actions gives a bit-identical trajectory.
pub trait MoEnv: Send {
    /// Dimensions and objectives of this environment.
    fn spec(&self) -> &EnvSpec;
    /// Starts a new episode; the initial-state noise is drawn from `seed`. Returns the first observation.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Applies `action` (clipped to `[-1, 1]`) for one control step.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError>;
    /// Switches to a deterministic reset (no initial-state noise, as PGMORL's reference code), from
    /// the next [`MoEnv::reset`] on, if the environment has one; returns whether it has.
    fn set_deterministic_reset(&mut self) -> bool {
        false
    }
    /// Perturbs the reset state, from the next [`MoEnv::reset`] on: every position coordinate of
    /// the reset pose except a free root's orientation gets uniform noise of half-width `scale`,
    /// drawn from the reset's seed (velocities stay zero), if the environment supports it; returns
    /// whether it does. For sensitivity studies (the agreement suite's chaotic cases, issue 12) on
    /// environments that reset deterministically; `scale` 0 restores the unperturbed reset.
    fn set_position_noise(&mut self, scale: f32) -> bool {
        let _ = scale;
        false
    }
    /// The robot's mechanical energy and the motors' work since the last reset, for physics checks
    /// (energy bounds in the tests); `None` if the environment does not track them.
    fn energy(&self) -> Option<Energy> {
        None
    }
}

/// Mechanical energy bookkeeping of a simulated robot ([`MoEnv::energy`]), in joules.
///
/// Without motors, damping, friction and contacts can only remove energy, so over any stretch of an
/// episode `kinetic + potential` may grow by at most the `actuator_work` done in it (plus the
/// integrator's own error); energy gained beyond that comes from contacts or joint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// Kinetic energy of every body (`½·m·|v|² + ½·ωᵀ·I·ω`) plus that of the joints' armature
    /// (`½·armature·q̇²` per hinge).
    pub kinetic: f64,
    /// Gravitational potential energy of the bodies (`m·g·h` of each centre of mass, 0 at the floor)
    /// plus the joint springs' `½·k·q²`.
    pub potential: f64,
    /// Work done by the motors since the last reset: `Σ torque·Δangle` over every physics step (the
    /// torque is constant within a control step, so this is exact for the simulated motion).
    pub actuator_work: f64,
}

impl Energy {
    /// `kinetic + potential`.
    pub fn mechanical(&self) -> f64 {
        self.kinetic + self.potential
    }
}

/// Names accepted by [`make`].
pub const NAMES: &[&str] = &["hopper", "hopper-3obj", "halfcheetah", "walker2d", "swimmer", "ant", "humanoid"];

/// The robots with contacts (the planar ones and the Ant), simulated with rapier's own contact and
/// joint-limit models instead of MuJoCo's soft contacts and limits (`PlanarEnv::set_mujoco_contacts`;
/// `envs/README.md`, "Validation against MuJoCo"): the physics of every result committed before
/// MuJoCo's became the default, kept so that those results can be reproduced. [`make`] builds them
/// too; they are not in [`NAMES`].
pub const RAPIER_CONTACT_NAMES: &[&str] = &[
    "hopper-rapier-contacts",
    "hopper-3obj-rapier-contacts",
    "halfcheetah-rapier-contacts",
    "walker2d-rapier-contacts",
    "ant-rapier-contacts",
    "humanoid-rapier-contacts",
];

/// Builds an environment from its registry name (see [`NAMES`]).
pub fn make(name: &str) -> Result<Box<dyn MoEnv>, EnvError> {
    planar::make(name).or_else(|| spatial::make(name)).ok_or_else(|| EnvError::UnknownEnv { name: name.to_owned() })
}

/// Checks an action's length and finiteness and returns it clipped to `[-1, 1]`; every environment
/// calls this first so the rules are the same everywhere.
pub fn check_action(spec: &EnvSpec, action: &[f32]) -> Result<Vec<f32>, EnvError> {
    if action.len() != spec.act_dim {
        return Err(EnvError::ActionDim { env: spec.name, expected: spec.act_dim, got: action.len() });
    }
    action
        .iter()
        .enumerate()
        .map(|(index, &value)| {
            if value.is_finite() { Ok(value.clamp(-1.0, 1.0)) } else { Err(EnvError::NonFiniteAction { index, value }) }
        })
        .collect()
}

pub use batch::{AutoStep, BatchEnv, episode_seed};
pub use planar::{Capsule, MUJOCO_CONTACTS_SUFFIX, PlanarEnv, PlanarKind, RAPIER_CONTACTS_SUFFIX};
pub use render::{Frame, Image, RenderOptions, render, trajectory_svg, write_png_frames};
