//! A cheap two-objective problem for tests and benchmarks: a point mass on a plane whose objective 0
//! rewards +x velocity and objective 1 rewards +y velocity. The force is limited to the unit disc, so
//! the objectives conflict (the Pareto front is a quarter circle): a policy must learn which way to
//! push for its weight, which a random policy does not.

use pgmorl_envs::{EnvError, EnvSpec, MoEnv, Step, check_action};

use crate::Rng;

/// The point-mass environment: observation (x, y, vx, vy), action (force x, force y) in `[-1, 1]`.
#[derive(Debug, Clone)]
pub struct PointMass {
    spec: EnvSpec,
    state: [f32; 4],
    t: usize,
    /// Start every episode at rest at the origin (no reset noise).
    deterministic: bool,
}

/// Velocity decay per step: the velocity follows the force with a lag of about 5 steps.
const DAMPING: f32 = 0.8;

impl PointMass {
    /// A point mass with a 50-step horizon.
    pub fn new() -> Self {
        Self {
            spec: EnvSpec {
                name: "point-mass",
                obs_dim: 4,
                act_dim: 2,
                num_objectives: 2,
                objective_names: &["x-speed", "y-speed"],
                horizon: 50,
                control_dt: 0.1,
            },
            state: [0.0; 4],
            t: 0,
            deterministic: false,
        }
    }

    /// A boxed environment, as [`crate::EnvMaker`] returns.
    pub fn boxed() -> Result<Box<dyn MoEnv>, EnvError> {
        Ok(Box::new(Self::new()))
    }

    /// The 3-objective variant (`point-mass-3obj`): objective 2 rewards saving force,
    /// `1 − |a|²` per step, so speed in either direction costs it.
    pub fn three_objectives() -> Self {
        let mut p = Self::new();
        p.spec.name = "point-mass-3obj";
        p.spec.num_objectives = 3;
        p.spec.objective_names = &["x-speed", "y-speed", "energy"];
        p
    }

    /// [`PointMass::three_objectives`], boxed.
    pub fn boxed_three_objectives() -> Result<Box<dyn MoEnv>, EnvError> {
        Ok(Box::new(Self::three_objectives()))
    }
}

impl Default for PointMass {
    fn default() -> Self {
        Self::new()
    }
}

impl MoEnv for PointMass {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        let noise = if self.deterministic { 0.0 } else { 0.1 };
        self.state = std::array::from_fn(|_| (noise * rng.normal()) as f32);
        self.t = 0;
        self.state.to_vec()
    }

    fn set_deterministic_reset(&mut self) -> bool {
        self.deterministic = true;
        true
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let mut a = check_action(&self.spec, action)?;
        // Force budget: the unit disc, so more +x force means less +y force.
        let norm = (a[0] * a[0] + a[1] * a[1]).sqrt();
        if norm > 1.0 {
            a.iter_mut().for_each(|v| *v /= norm);
        }
        let [x, y, vx, vy] = self.state;
        let (vx, vy) = (DAMPING * vx + (1.0 - DAMPING) * a[0], DAMPING * vy + (1.0 - DAMPING) * a[1]);
        self.state = [x + vx * self.spec.control_dt, y + vy * self.spec.control_dt, vx, vy];
        self.t += 1;
        let mut rewards = vec![vx, vy];
        if self.spec.num_objectives == 3 {
            rewards.push(1.0 - (a[0] * a[0] + a[1] * a[1]));
        }
        Ok(Step { obs: self.state.to_vec(), rewards, terminated: false, truncated: self.t >= self.spec.horizon })
    }
}

/// Everything of a run's state that the run determines, as one string (wall-clock seconds, which
/// it does not, are zeroed): two runs are the same run when these are equal.
pub fn comparable(state: &crate::evolution::RunState) -> String {
    let mut s = state.clone();
    s.seconds = 0.0;
    s.metrics.iter_mut().for_each(|m| m.seconds = 0.0);
    serde_json::to_string(&s).unwrap_or_default()
}

/// The saved parameter bytes (`policy.safetensors`) of every archive and population member of a
/// run in `dir`, by policy id (a missing file reads as empty).
pub fn policy_bytes(dir: &std::path::Path, state: &crate::evolution::RunState) -> Vec<(u64, Vec<u8>)> {
    state
        .archive
        .iter()
        .chain(&state.population)
        .map(|m| {
            let file = crate::run_dir::policy_path(dir, m.policy).join("policy.safetensors");
            (m.policy, std::fs::read(file).unwrap_or_default())
        })
        .collect()
}
