//! Typed errors of the trainer.

use std::path::PathBuf;

/// A configuration value out of its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid configuration: {field} = {value}: {reason}")]
pub struct ConfigError {
    /// The field's name, as in the TOML file.
    pub field: &'static str,
    /// The offending value, printed.
    pub value: String,
    /// What a valid value looks like.
    pub reason: &'static str,
}

/// Errors of training, saving, loading and exporting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainerError {
    /// A hyperparameter is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A configuration file does not parse; the TOML parser's message names the line.
    #[error("configuration file: {reason}")]
    ConfigFile {
        /// The parser's message.
        reason: String,
    },
    /// The weight vector is unusable; the message says why.
    #[error("invalid weight {weight}: {reason}")]
    Weight {
        /// The weight as given.
        weight: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// Policy and environment (or weight) disagree on a dimension.
    #[error("{what}: policy has {policy}, environment has {env}")]
    Mismatch {
        /// Which dimension.
        what: &'static str,
        /// The policy's value.
        policy: usize,
        /// The environment's value.
        env: usize,
    },
    /// The environment failed.
    #[error("environment: {0}")]
    Env(#[from] pgmorl_envs::EnvError),
    /// The runtime MLP rejected the policy's record (a bug or a non-finite observation).
    #[error("runtime MLP: {0:?}")]
    Runtime(pgmorl_runtime::Error),
    /// The family file could not be encoded.
    #[error("family file: {0}")]
    Encode(#[from] pgmorl_format::EncodeError),
    /// The family file could not be parsed.
    #[error("family file {path}: {error:?}")]
    Format {
        /// The file.
        path: PathBuf,
        /// The decoder's reason.
        error: pgmorl_format::FormatError,
    },
    /// The policies cannot be exported together; the message says why.
    #[error("export: {reason}")]
    Export {
        /// Why.
        reason: String,
    },
    /// A libtorch operation failed.
    #[error("libtorch: {0}")]
    Tch(#[from] tch::TchError),
    /// Reading or writing a file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        error: std::io::Error,
    },
    /// A saved policy is malformed; the message names the part.
    #[error("saved policy {path}: {reason}")]
    BadSave {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A point set is malformed for a Pareto metric.
    #[error(transparent)]
    Metrics(#[from] crate::metrics::MetricsError),
    /// The budget does not cover the warm-up.
    #[error(
        "budget of {budget} env steps is less than the warm-up's {warmup} (warm-up weights × warmup_iterations × num_steps × num_envs); raise --budget or shrink the warm-up"
    )]
    Budget {
        /// The budget.
        budget: u64,
        /// What the warm-up needs.
        warmup: u64,
    },
    /// The run directory already holds a run.
    #[error("{path} already holds a run (checkpoint.json); continue it with --resume {path}, or choose another --out", path = path.display())]
    RunExists {
        /// The directory.
        path: PathBuf,
    },
    /// A run directory is unusable; the message says why.
    #[error("run {path}: {reason}", path = path.display())]
    BadRun {
        /// The directory.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The Pareto analysis cannot run on its input; the message says why.
    #[error("analysis: {reason}")]
    Analysis {
        /// Why.
        reason: String,
    },
    /// The PPO update's device is unusable.
    #[error("device {device}: {reason}")]
    Device {
        /// The device asked for.
        device: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// The executor cannot run a generation's tasks (a cluster command failed); the message says why.
    #[error("executor: {reason}")]
    Executor {
        /// Why.
        reason: String,
    },
    /// Training diverged (a non-finite loss or parameter).
    #[error("training diverged at iteration {iteration}: {what} is not finite")]
    Diverged {
        /// Global iteration index.
        iteration: u64,
        /// What became non-finite.
        what: &'static str,
    },
    /// A PPO update of several tasks together (one stack) failed for every task in it.
    #[error("PPO update of {tasks} tasks together: {reason}")]
    StackedUpdate {
        /// Tasks in the stack.
        tasks: usize,
        /// What failed.
        reason: String,
    },
}

impl From<pgmorl_runtime::Error> for TrainerError {
    fn from(e: pgmorl_runtime::Error) -> Self {
        Self::Runtime(e)
    }
}

impl TrainerError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io { path: path.into(), error }
    }
}
