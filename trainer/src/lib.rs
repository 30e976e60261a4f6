//! The PGMORL trainer (Xu et al., ICML 2020): multi-objective policy gradient (MOPG, Algorithm 2),
//! i.e. PPO with a vector value function, trained with `tch` and rolled out with the runtime crate's
//! MLP — the code that runs on the robot — so that what is trained is what is deployed (DESIGN.md).
//!
//! * [`policy`]: the Gaussian [`Policy`] with its vector critic, normalisers and Adam state;
//! * [`mopg`]: one task's PPO iterations for a [`Weight`] ([`mopg::run`]) and the objective
//!   evaluation F(π) ([`mopg::evaluate`]);
//! * [`export`]: a trained policy as a family file the runtime loads.
//!
//! The pieces of the evolutionary loop around MOPG, pure computations on objective vectors:
//! * [`metrics`]: hypervolume and sparsity of a Pareto set (Eq. 1, 2);
//! * [`archive`]: the external Pareto archive EP;
//! * [`population`]: the population as performance buffers;
//! * [`predict`]: the hyperbolic improvement-prediction model (Eq. 4), fitted to the RL history;
//! * [`select`]: prediction-guided greedy task selection (Algorithm 3);
//! * [`history`]: the RL history record R the predictions are fitted to.
//!
//! The loop itself (Algorithm 1) and the paper's baselines: [`evolution`] ([`evolution::Trainer`]),
//! its tasks run through an [`executor::Executor`], its state in a run directory ([`run_dir`]).
//! After it, the Pareto analysis (§3.5): [`analysis`] finds the archive's policy families (t-SNE of
//! the parameters, k-means) and the simplices each is interpolated on.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod analysis;
pub mod archive;
mod error;
pub mod evolution;
pub mod executor;
pub mod export;
pub mod history;
pub mod metrics;
pub mod mopg;
pub mod normalise;
pub mod policy;
pub mod population;
pub mod predict;
mod rng;
pub mod run_dir;
pub mod select;
pub mod testing;
mod weight;

pub use error::{ConfigError, TrainerError};
pub use mopg::{MopgConfig, Report, Task};
pub use policy::Policy;
pub use rng::Rng;
pub use weight::Weight;

/// Builds one environment of a problem; the trainer calls it once per rollout environment and once
/// for evaluation.
pub type EnvMaker<'a> = dyn Fn() -> Result<Box<dyn pgmorl_envs::MoEnv>, pgmorl_envs::EnvError> + Sync + 'a;
