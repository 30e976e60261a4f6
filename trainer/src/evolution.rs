//! The PGMORL loop (paper §3.1, Algorithm 1) and the baselines of §4.2 in the same framework:
//! a warm-up stage of n tasks (random policies, evenly spread weights, m_w iterations), then
//! generations of n tasks of m_t iterations chosen from the performance-buffer population — by
//! prediction-guided selection (Algorithm 3) for PGMORL, by fixed rules for RA, PFA, MOEA/D and
//! RANDOM — until the budget of real environment steps is spent. Every evaluated policy is offered
//! to the external Pareto archive EP.
//!
//! A [`Trainer`] owns a run directory ([`crate::run_dir`]): after every generation it writes the
//! archive, the population, the history and a checkpoint atomically, so a killed run loses at
//! most the generation in progress and [`Trainer::resume`] continues exactly where the checkpoint
//! stands — bit for bit as the uninterrupted run: every random choice is derived from the user's
//! seed, the generation and the task, never from a generator's running state.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::archive::Archive;
use crate::executor::{Executor, TaskContext, TaskEnd, TaskOutcome, TaskSpec};
use crate::history::History;
use crate::metrics;
use crate::mopg::{MopgConfig, Report};
use crate::population::{Buffers, simplex_grid};
use crate::predict::Predictor;
use crate::rng::mix;
use crate::run_dir::{self, RunDir};
use crate::select::{self, Candidate};
use crate::{ConfigError, EnvMaker, Policy, Rng, TrainerError, Weight};

/// How the tasks of a generation are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Prediction-guided selection (Algorithm 3): PGMORL.
    Pgmorl,
    /// Radial algorithm: each warm-up weight keeps training its own policy.
    Ra,
    /// Pareto following: each task continues its own policy with a weight that shifts
    /// progressively by up to δ over the run (2 objectives only).
    Pfa,
    /// MOEA/D: for each warm-up weight, the population member best for it.
    Moead,
    /// A random population member with a uniformly random weight.
    Random,
}

impl Algo {
    /// Every algorithm, by its command-line name.
    pub const ALL: [(&'static str, Algo); 5] = [
        ("pgmorl", Algo::Pgmorl),
        ("ra", Algo::Ra),
        ("pfa", Algo::Pfa),
        ("moead", Algo::Moead),
        ("random", Algo::Random),
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, a)| *a == self).map_or("?", |(n, _)| n)
    }
}

impl std::str::FromStr for Algo {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .iter()
            .find(|(n, _)| *n == s)
            .map(|(_, a)| *a)
            .ok_or_else(|| format!("unknown algorithm {s:?}; valid: {}", Self::ALL.map(|(n, _)| n).join(", ")))
    }
}

/// The loop's settings; defaults per problem from the paper's (reference §3.1). A TOML file can
/// override any subset ([`TrainConfig::with_toml`]); `[mopg]` holds the PPO settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Tasks per generation n (6; Hopper-3obj 15).
    pub num_tasks: usize,
    /// PPO iterations of each warm-up task m_w.
    pub warmup_iterations: usize,
    /// PPO iterations of each later task m_t (also the spacing of warm-up offspring).
    pub task_iterations: usize,
    /// Step δ of the warm-up weight grid (0.2 → 6 weights for 2 objectives; 0.25 → 15 for 3).
    pub warmup_delta: f64,
    /// Performance buffers (2 objectives: angular sectors, 100; 3: grid steps, 20 → 210 buffers).
    pub buffers: usize,
    /// Policies kept per buffer (2).
    pub per_buffer: usize,
    /// α: the selection maximises HV − α·S (1; Hopper-3obj 1e6).
    pub sparsity_weight: f64,
    /// Candidate weights per population member K (7).
    pub weight_candidates: usize,
    /// Real environment steps of training, all tasks together (evaluation is counted apart).
    pub budget: u64,
    /// Reference point: the HV reference, the archive's floor and the population's origin
    /// (empty: the origin, as for PGMORL's problems whose objectives carry positive offsets).
    pub reference_point: Vec<f64>,
    /// MOPG (PPO) settings of every task.
    pub mopg: MopgConfig,
    /// How PGMORL's selection (Algorithm 3) breaks exact ties: `nearest` (every problem's default:
    /// the prediction that falls least short of the archive's front; a departure from the
    /// reference, measured in EXPERIMENTS.md) or `first` (the reference code's: the earliest
    /// candidate). Checkpoints without the field were made with `first`, and keep it.
    #[serde(default)]
    pub tie_break: select::TieBreak,
}

/// PPO iterations per task of the reference code's run (`total_num_updates`), warm-up included.
fn reference_iterations(num_env_steps: u64, mopg: &MopgConfig) -> u64 {
    num_env_steps / (mopg.num_steps * mopg.num_envs) as u64
}

impl TrainConfig {
    /// The paper's settings for a problem (reference §3.1), with the budget of the reference
    /// code's real interaction count: `num_tasks × total_num_updates × steps per iteration`.
    /// Unknown names get the 2-objective defaults.
    pub fn for_env(env: &str) -> Self {
        let mut c = Self {
            num_tasks: 6,
            warmup_iterations: 200,
            task_iterations: 40,
            warmup_delta: 0.2,
            buffers: 100,
            per_buffer: 2,
            sparsity_weight: 1.0,
            weight_candidates: 7,
            budget: 0,
            reference_point: Vec::new(),
            mopg: MopgConfig::default(),
            // Not the reference's `first`: when every prediction is dominated, `first` spends the
            // generation's remaining tasks on the population's earliest members, wherever they
            // stand (EXPERIMENTS.md, "Why PGMORL's selection concentrates").
            tie_break: select::TieBreak::Nearest,
        };
        // `num-env-steps` of the reference scripts (per task); a robot with rapier's contacts
        // (`hopper-rapier-contacts`, …, or the former `hopper-mujoco-contacts`) gets its robot's settings.
        let robot = [pgmorl_envs::RAPIER_CONTACTS_SUFFIX, pgmorl_envs::MUJOCO_CONTACTS_SUFFIX]
            .iter()
            .find_map(|suffix| env.strip_suffix(suffix))
            .unwrap_or(env);
        let per_task: u64 = match robot {
            "halfcheetah" | "walker2d" => {
                (c.warmup_iterations, c.task_iterations) = (80, 20);
                5_000_000
            }
            "swimmer" => {
                (c.warmup_iterations, c.task_iterations) = (40, 10);
                2_000_000
            }
            "humanoid" => {
                c.mopg.num_envs = 8;
                c.mopg.gamma = 0.99;
                c.mopg.eval_episodes = 6;
                20_000_000
            }
            "hopper-3obj" => {
                c.num_tasks = 15;
                c.warmup_delta = 0.25;
                c.buffers = 20;
                c.sparsity_weight = 1e6;
                8_000_000
            }
            "point-mass" | "point-mass-3obj" => {
                // The trainer's test problem: seconds, not hours.
                c.mopg = MopgConfig {
                    num_steps: 100,
                    num_envs: 2,
                    epochs: 4,
                    minibatches: 4,
                    lr: 3e-3,
                    actor_hidden: vec![16, 16],
                    critic_hidden: vec![16, 16],
                    ..MopgConfig::default()
                };
                (c.warmup_iterations, c.task_iterations) = (6, 3);
                c.reference_point = vec![-60.0, -60.0];
                c.num_tasks = 4;
                c.warmup_delta = 0.5;
                c.budget = 3 * 6 * 200 + 3 * 4 * 3 * 200;
                if env == "point-mass-3obj" {
                    // 6 warm-up weights; 3-objective buffers and sparsity weight as for Hopper-3obj.
                    c.reference_point = vec![-60.0, -60.0, -60.0];
                    c.buffers = 5;
                    c.sparsity_weight = 1e2;
                    c.budget = 6 * 6 * 200 + 3 * 4 * 3 * 200;
                }
                return c;
            }
            _ => 8_000_000,
        };
        c.budget = c.num_tasks as u64 * reference_iterations(per_task, &c.mopg) * c.steps_per_iteration();
        c
    }

    /// These settings with a TOML document's fields laid over them (unknown fields are errors).
    pub fn with_toml(&self, text: &str) -> Result<Self, TrainerError> {
        let bad = |e: String| TrainerError::ConfigFile { reason: e };
        let overrides: toml::Table = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut base = toml::Table::try_from(self).map_err(|e| bad(e.to_string()))?;
        merge(&mut base, overrides);
        let config: Self = base.try_into().map_err(|e: toml::de::Error| bad(e.to_string()))?;
        Ok(config)
    }

    /// Training env steps of one PPO iteration of one task.
    pub fn steps_per_iteration(&self) -> u64 {
        (self.mopg.num_steps * self.mopg.num_envs) as u64
    }

    /// The warm-up weights: the simplex grid of step δ.
    pub fn warmup_weights(&self, m: usize) -> Vec<Vec<f64>> {
        simplex_grid(m, (1.0 / self.warmup_delta).round().max(1.0) as usize)
    }

    /// Training env steps of the warm-up.
    pub fn warmup_steps(&self, m: usize) -> u64 {
        self.warmup_weights(m).len() as u64 * self.warmup_iterations as u64 * self.steps_per_iteration()
    }

    /// PPO iterations per task over the whole run (the learning-rate schedule's length, the
    /// reference's `total_num_updates`): the warm-up's plus those the rest of the budget gives
    /// every task.
    pub fn schedule_length(&self, m: usize) -> u64 {
        let rest = self.budget.saturating_sub(self.warmup_steps(m));
        self.warmup_iterations as u64 + rest / (self.num_tasks as u64 * self.steps_per_iteration()).max(1)
    }

    /// What the budget is in the reference code's terms: its `--num-env-steps` (per task) that
    /// gives the same real interaction count with the same number of tasks.
    pub fn reference_num_env_steps(&self) -> u64 {
        self.budget / self.num_tasks.max(1) as u64
    }

    /// The reference point for `m` objectives.
    pub fn reference(&self, m: usize) -> Vec<f64> {
        if self.reference_point.is_empty() { vec![0.0; m] } else { self.reference_point.clone() }
    }

    /// Checks every value for a problem with `m` objectives and algorithm `algo`.
    pub fn validate(&self, m: usize, algo: Algo) -> Result<(), TrainerError> {
        fn check(
            ok: bool,
            field: &'static str,
            value: impl std::fmt::Display,
            reason: &'static str,
        ) -> Result<(), ConfigError> {
            if ok { Ok(()) } else { Err(ConfigError { field, value: value.to_string(), reason }) }
        }
        self.mopg.validate()?;
        check((1..=1024).contains(&self.num_tasks), "num_tasks", self.num_tasks, "1 to 1024")?;
        check(self.warmup_iterations >= 1, "warmup_iterations", self.warmup_iterations, "at least 1")?;
        check(self.task_iterations >= 1, "task_iterations", self.task_iterations, "at least 1")?;
        check(
            self.warmup_delta > 0.0 && self.warmup_delta <= 1.0 && (1.0 / self.warmup_delta).round() <= 100.0,
            "warmup_delta",
            self.warmup_delta,
            "in (0, 1], at least 0.01",
        )?;
        check(self.buffers >= 1 && self.buffers <= 10_000, "buffers", self.buffers, "1 to 10000")?;
        check(self.per_buffer >= 1, "per_buffer", self.per_buffer, "at least 1")?;
        check(
            self.sparsity_weight.is_finite() && self.sparsity_weight >= 0.0,
            "sparsity_weight",
            self.sparsity_weight,
            "finite and ≥ 0",
        )?;
        check(self.weight_candidates >= 1, "weight_candidates", self.weight_candidates, "at least 1")?;
        check(
            self.reference_point.is_empty()
                || (self.reference_point.len() == m && self.reference_point.iter().all(|v| v.is_finite())),
            "reference_point",
            format!("{:?}", self.reference_point),
            "empty (the origin) or one finite value per objective",
        )?;
        check(algo != Algo::Pfa || m == 2, "algo", "pfa", "PFA is defined for 2 objectives only")?;
        let warmup = self.warmup_steps(m);
        if self.budget < warmup {
            return Err(TrainerError::Budget { budget: self.budget, warmup });
        }
        Ok(())
    }
}

/// Lays `over` onto `base`, table by table.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A policy the run keeps (in the archive, the population or a lineage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// Its directory under `policies/`.
    pub policy: u64,
    /// F(π).
    pub objectives: Vec<f64>,
    /// Its node in the history (offspring only).
    pub node: Option<usize>,
    /// The warm-up task whose fresh policy it descends from (its index in the warm-up's weight
    /// order). Policies of one lineage share their initial parameters, which is what makes blends
    /// of their parameters meaningful (`pgmorl analyze` keeps a family within one lineage). `None`
    /// in runs made before it was recorded.
    #[serde(default)]
    pub lineage: Option<usize>,
    /// The task of `generation` that trained it (its index in the generation): with `generation`,
    /// the PPO run it is a checkpoint of. `None` in runs made before it was recorded.
    #[serde(default)]
    pub task: Option<usize>,
    /// The weight it was trained with last.
    pub weight: Vec<f64>,
    /// The generation that produced it.
    pub generation: u64,
}

/// What one generation did (a line of `metrics.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerationMetrics {
    /// Generation index (0: the warm-up).
    pub generation: u64,
    /// PPO iterations of each of its tasks.
    pub iterations: usize,
    /// Tasks run.
    pub tasks: usize,
    /// Tasks dropped (diverged).
    pub dropped: usize,
    /// Population members without history data near them, predicted to stay where they are.
    pub prediction_fallbacks: usize,
    /// Training env steps so far (all tasks).
    pub train_steps: u64,
    /// Evaluation env steps so far.
    pub eval_steps: u64,
    /// Wall-clock seconds so far.
    pub seconds: f64,
    /// Hypervolume of the archive.
    pub hypervolume: f64,
    /// Sparsity of the archive.
    pub sparsity: f64,
    /// Archive size.
    pub archive: usize,
    /// Population size.
    pub population: usize,
}

/// One task of a generation as it was chosen and as it ended (a line of `tasks.jsonl`): what
/// Algorithm 3 predicted for it beside what it reached, so that the prediction model and the
/// selection can be judged on real runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRecord {
    /// The generation (0: the warm-up).
    pub generation: u64,
    /// Its index in the generation.
    pub task: usize,
    /// The policy it continued (`None`: a fresh warm-up policy).
    pub parent: Option<u64>,
    /// Its lineage ([`Member::lineage`]).
    pub lineage: Option<usize>,
    /// The weight it optimised.
    pub weight: Vec<f64>,
    /// F of the policy it started from (as measured at its start; `None` when it was dropped
    /// before).
    pub before: Option<Vec<f64>>,
    /// PGMORL: the F(π′) Algorithm 3 expected when it chose the task; `None` for the other
    /// algorithms and the warm-up.
    pub predicted: Option<Vec<f64>>,
    /// Whether `predicted` came from a fitted model; `false` where the member had too little
    /// history near it and was predicted to stay where it is.
    pub model_fitted: bool,
    /// PGMORL: what the pick added to `HV − α·S` of Algorithm 3's virtual archive when it was
    /// made (0: a tie among candidates that change nothing, broken by `tie_break`).
    pub gain: Option<f64>,
    /// F of its last policy; `None` when it was dropped.
    pub achieved: Option<Vec<f64>>,
    /// How many of its policies are in EP right after its generation.
    pub archived: usize,
    /// Why it was dropped, if it was.
    pub dropped: Option<String>,
}

/// Everything a run needs to go on: written atomically as `checkpoint.json` after every generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Format tag.
    pub format: String,
    /// Environment name.
    pub env: String,
    /// Algorithm.
    pub algo: Algo,
    /// The user's seed.
    pub seed: u64,
    /// Settings (the learning-rate schedule's length filled in).
    pub config: TrainConfig,
    /// Generations completed (0: not even the warm-up).
    pub generation: u64,
    /// The global iteration index: PPO iterations per task so far.
    pub iterations: u64,
    /// Training env steps so far.
    pub train_steps: u64,
    /// Evaluation env steps so far.
    pub eval_steps: u64,
    /// Wall-clock seconds of the completed generations.
    pub seconds: f64,
    /// The next policy id.
    pub next_policy: u64,
    /// The external Pareto archive EP.
    pub archive: Vec<Member>,
    /// The population (performance buffers, flattened).
    pub population: Vec<Member>,
    /// RA and PFA: the last policy of each warm-up weight's lineage, by the weight's index in the
    /// warm-up grid (`None` where its warm-up task was dropped).
    pub lineages: Vec<Option<Member>>,
    /// The RL history record R.
    pub history: History,
    /// One entry per completed generation.
    pub metrics: Vec<GenerationMetrics>,
    /// Every task of the completed generations, in order (empty in runs made before it was
    /// recorded).
    #[serde(default)]
    pub tasks: Vec<TaskRecord>,
    /// Warnings so far (dropped tasks, early ends of the selection).
    pub warnings: Vec<String>,
    /// Whether the run has ended (budget spent or no task left to run).
    pub finished: bool,
}

/// `pgmorl-run-4` since the Humanoid simulates MuJoCo's soft contacts and limits, `pgmorl-run-3`
/// since the Ant did, `pgmorl-run-2` since the planar robots did; a checkpoint of an earlier format
/// ran with rapier's contacts on those robots ([`env_of_checkpoint`]).
const STATE_FORMAT: &str = "pgmorl-run-4";

/// The robots whose plain name simulated rapier's contacts in a checkpoint of `format`.
fn rapier_contact_robots(format: &str) -> &'static [&'static str] {
    match format {
        "pgmorl-run-1" => &["hopper", "hopper-3obj", "halfcheetah", "walker2d", "ant", "humanoid"],
        "pgmorl-run-2" => &["ant", "humanoid"],
        "pgmorl-run-3" => &["humanoid"],
        _ => &[],
    }
}

/// The environment a checkpoint's run is on, from its `format` and `env` fields: a run of format
/// `pgmorl-run-1` (before MuJoCo's soft contacts became the planar robots' default) on `hopper`,
/// `hopper-3obj`, `halfcheetah` or `walker2d`, of `pgmorl-run-1` or `pgmorl-run-2` on `ant`
/// (before they became the Ant's), or of any of the first three on `humanoid`, ran with rapier's
/// contacts, registered now as `hopper-rapier-contacts` and so on, so resuming, forking or
/// exporting it keeps its physics.
pub fn env_of_checkpoint(format: &str, env: &str) -> String {
    let rigid = format!("{env}{}", pgmorl_envs::RAPIER_CONTACTS_SUFFIX);
    if rapier_contact_robots(format).contains(&env) && pgmorl_envs::RAPIER_CONTACT_NAMES.contains(&rigid.as_str()) {
        rigid
    } else {
        env.to_owned()
    }
}

/// What of the physics a run of checkpoint `format` on `env` (as [`env_of_checkpoint`] names it)
/// ran with and no registry name keeps: `pgmorl-run-2`'s planar robots had MuJoCo's contacts with
/// rapier's hard joint limits (Walker2d, HalfCheetah) and the Hopper a 0.001 m contact margin.
pub fn physics_change(format: &str, env: &str) -> Option<String> {
    let what = match env {
        "walker2d" | "halfcheetah" => "rapier's hard joint limits; it goes on with MuJoCo's soft limits",
        "hopper" | "hopper-3obj" => "a 0.001 m contact margin; it goes on with MuJoCo's summed 0.002 m",
        _ => return None,
    };
    (format == "pgmorl-run-2").then(|| format!("checkpoint format {format}: {env} ran with {what}, its default now"))
}

impl RunState {
    /// Brings a checkpoint of an earlier format to this one (see [`env_of_checkpoint`]).
    pub(crate) fn upgrade(&mut self) {
        if matches!(self.format.as_str(), "pgmorl-run-1" | "pgmorl-run-2" | "pgmorl-run-3") {
            let env = env_of_checkpoint(&self.format, &self.env);
            if let Some(change) = physics_change(&self.format, &env) {
                self.warnings.push(change);
            }
            self.env = env;
            self.format = STATE_FORMAT.into();
        }
    }
}

/// The settings of [`TrainConfig`] the warm-up does not use, which a run forked from a warm-up
/// ([`Trainer::from_warmup`]) may change.
pub const FORK_SETTINGS: [&str; 3] = ["sparsity_weight", "tie_break", "weight_candidates"];

// Sub-streams of the user's seed.
const STREAM_INIT: u64 = 11;
const STREAM_TASK: u64 = 12;
const STREAM_CANDIDATES: u64 = 13;
const STREAM_RANDOM: u64 = 14;
const STREAM_EVAL: u64 = 15;

/// How [`Trainer::run`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// The budget is spent (or no task was left to run).
    Finished,
    /// Stopped by the caller's flag; the last completed generation is saved.
    Interrupted,
    /// The generation or time limit of [`Control`] was reached; the run can be resumed.
    Paused,
}

/// The caller's handles on a running loop.
pub struct Control<'a> {
    /// Set (e.g. by Ctrl-C) to stop at the next PPO iteration; the generation in progress is
    /// discarded, everything before it is saved.
    pub stop: &'a AtomicBool,
    /// Pause after this many completed generations in total.
    pub max_generations: Option<u64>,
    /// Pause after the first generation that ends later than this.
    pub time_limit: Option<Duration>,
    /// Called after every PPO iteration of any task with its training and evaluation env steps.
    pub on_iteration: &'a (dyn Fn(u64, u64) + Sync),
    /// Called with every warning and after every generation.
    pub on_event: &'a mut dyn FnMut(Event<'_>),
}

/// What [`Control::on_event`] is told.
#[derive(Debug)]
pub enum Event<'a> {
    /// A generation starts: its index, tasks and iterations per task.
    GenerationStart {
        /// Generation index.
        generation: u64,
        /// Tasks.
        tasks: usize,
        /// Iterations per task.
        iterations: usize,
    },
    /// A generation is done and saved.
    Generation(&'a GenerationMetrics),
    /// Something the user should know.
    Warning(&'a str),
}

/// The PGMORL loop over one run directory.
///
/// ```
/// use std::sync::atomic::AtomicBool;
/// use pgmorl_trainer::evolution::{Algo, Control, RunEnd, TrainConfig, Trainer};
/// use pgmorl_trainer::executor::Threads;
/// use pgmorl_trainer::testing::PointMass;
///
/// let dir = std::env::temp_dir().join(format!("pgmorl-doc-{}", std::process::id()));
/// let config = TrainConfig::for_env("point-mass"); // the test problem's small settings
/// let mut trainer = Trainer::create(&dir, "point-mass", Algo::Pgmorl, 0, config, &PointMass::boxed)?;
/// let stop = AtomicBool::new(false); // Ctrl-C would set it
/// let mut on_event = |_: pgmorl_trainer::evolution::Event<'_>| {};
/// let mut control =
///     Control { stop: &stop, max_generations: None, time_limit: None, on_iteration: &|_, _| {}, on_event: &mut on_event };
/// assert_eq!(trainer.run(&Threads::new(0), &mut control)?, RunEnd::Finished);
/// let state = trainer.state();
/// assert!(!state.archive.is_empty() && state.train_steps <= state.config.budget);
/// # std::fs::remove_dir_all(&dir).ok();
/// # Ok::<(), pgmorl_trainer::TrainerError>(())
/// ```
pub struct Trainer<'a> {
    dir: RunDir,
    state: RunState,
    /// Policies of the population and the lineages, by id.
    policies: BTreeMap<u64, Policy>,
    make_env: &'a EnvMaker<'a>,
    spec: pgmorl_envs::EnvSpec,
}

/// A policy a generation produced, before the run decides whether to keep it.
struct Pending {
    policy: Policy,
    objectives: Vec<f64>,
    weight: Vec<f64>,
    node: Option<usize>,
    lineage: Option<usize>,
    task: usize,
    offspring: bool,
}

/// What Algorithm 3 expected of a task it chose.
#[derive(Debug, Clone)]
struct Prediction {
    objectives: Vec<f64>,
    /// Whether a model was fitted (else: predicted to stay where it is).
    model_fitted: bool,
    /// The increase of `HV − α·S` of the virtual archive when it was picked.
    gain: f64,
}

/// A chosen task: the population member (or lineage) to continue, the weight, and (PGMORL) the
/// prediction it was chosen for.
type Choice = (Member, Vec<f64>, Option<Prediction>);

/// A task of a generation with where it came from.
struct Planned {
    spec: TaskSpec,
    origin: Origin,
    prediction: Option<Prediction>,
}

/// Where a task's policy comes from.
#[derive(Debug, Clone, Copy)]
struct Origin {
    /// The history node it continues (`None`: a fresh warm-up policy, a new root).
    node: Option<usize>,
    /// Its lineage ([`Member::lineage`]).
    lineage: Option<usize>,
    /// The policy it continues (`None`: a fresh warm-up policy).
    parent: Option<u64>,
}

impl<'a> Trainer<'a> {
    /// Starts a new run in `dir` (created; it must not hold a run already).
    pub fn create(
        dir: &Path,
        env: &str,
        algo: Algo,
        seed: u64,
        mut config: TrainConfig,
        make_env: &'a EnvMaker<'a>,
    ) -> Result<Self, TrainerError> {
        let spec = make_env()?.spec().clone();
        let m = spec.num_objectives;
        config.validate(m, algo)?;
        config.mopg.torch_device()?;
        if config.mopg.eval_deterministic_reset && !make_env()?.set_deterministic_reset() {
            return Err(TrainerError::Config(crate::ConfigError {
                field: "mopg.eval_deterministic_reset",
                value: "true".into(),
                reason: "false: this environment has no deterministic reset (the planar robots have)",
            }));
        }
        if config.mopg.total_iterations.is_none() {
            config.mopg.total_iterations = Some(config.schedule_length(m));
        }
        let dir = RunDir::create(dir)?;
        let state = RunState {
            format: STATE_FORMAT.into(),
            env: env.into(),
            algo,
            seed,
            config,
            generation: 0,
            iterations: 0,
            train_steps: 0,
            eval_steps: 0,
            seconds: 0.0,
            next_policy: 0,
            archive: Vec::new(),
            population: Vec::new(),
            lineages: Vec::new(),
            history: History::new(),
            metrics: Vec::new(),
            tasks: Vec::new(),
            warnings: Vec::new(),
            finished: false,
        };
        let trainer = Self { dir, state, policies: BTreeMap::new(), make_env, spec };
        trainer.dir.write_config(&trainer.state)?;
        trainer.save()?;
        Ok(trainer)
    }

    /// Opens the run in `dir` where its checkpoint stands. `make_env` must build the run's
    /// environment.
    pub fn resume(dir: &Path, make_env: &'a EnvMaker<'a>) -> Result<Self, TrainerError> {
        let dir = RunDir::open(dir)?;
        let state: RunState = dir.read_checkpoint()?;
        if state.format != STATE_FORMAT {
            return Err(dir.bad(format!("checkpoint format {:?}, expected {STATE_FORMAT:?}", state.format)));
        }
        let spec = make_env()?.spec().clone();
        if spec.name != state.env {
            return Err(dir.bad(format!("the run is on {}, not {}", state.env, spec.name)));
        }
        state.config.mopg.torch_device()?;
        let mut policies = BTreeMap::new();
        for member in state.population.iter().chain(state.lineages.iter().flatten()) {
            if let std::collections::btree_map::Entry::Vacant(e) = policies.entry(member.policy) {
                e.insert(Policy::load(&dir.policy(member.policy))?);
            }
        }
        Ok(Self { dir, state, policies, make_env, spec })
    }

    /// Starts a new run in `dir` from the warm-up of the run in `source`, with algorithm `algo`:
    /// the state right after the warm-up (generation 1: population, archive, history, lineages
    /// and their policies) is copied and the evolutionary stage runs with `algo`. As the warm-up
    /// depends on the seed and settings only, the result is the run `create` would give with
    /// `algo` and the source's seed and settings, for the cost of one warm-up per seed (paired
    /// comparisons of algorithms). `source` must stand right after its warm-up (a run paused
    /// with `max_generations: Some(1)`).
    ///
    /// `selection`, a TOML document like `--config`'s, may change the settings the warm-up did not
    /// use ([`FORK_SETTINGS`]: α, the tie rule, K), for paired comparisons of selection rules; any
    /// other field that differs from the source's is an error.
    pub fn from_warmup(
        source: &Path,
        dir: &Path,
        algo: Algo,
        selection: Option<&str>,
        make_env: &'a EnvMaker<'a>,
    ) -> Result<Self, TrainerError> {
        let src = RunDir::open(source)?;
        let mut state: RunState = src.read_checkpoint()?;
        if state.format != STATE_FORMAT {
            return Err(src.bad(format!("checkpoint format {:?}, expected {STATE_FORMAT:?}", state.format)));
        }
        let spec = make_env()?.spec().clone();
        if spec.name != state.env {
            return Err(src.bad(format!("the run is on {}, not {}", state.env, spec.name)));
        }
        if state.generation != 1 {
            return Err(src.bad(format!(
                "its checkpoint stands after generation {} (warm-up = 0); a fork needs it right after the warm-up (pause a run with --max-generations 1)",
                state.generation.saturating_sub(1)
            )));
        }
        if state.lineages.len() != state.config.warmup_weights(spec.num_objectives).len() {
            return Err(src.bad("its warm-up recorded no lineages (made by an older pgmorl)".into()));
        }
        if let Some(text) = selection {
            let changed = state.config.with_toml(text)?;
            let table = |c: &TrainConfig| {
                toml::Table::try_from(c).map_err(|e| TrainerError::ConfigFile { reason: e.to_string() })
            };
            let (before, after) = (table(&state.config)?, table(&changed)?);
            let fixed: Vec<&str> = after
                .iter()
                .filter(|(k, v)| !FORK_SETTINGS.contains(&k.as_str()) && before.get(*k) != Some(*v))
                .map(|(k, _)| k.as_str())
                .collect();
            if !fixed.is_empty() {
                return Err(TrainerError::ConfigFile {
                    reason: format!(
                        "{} shaped the warm-up this run is forked from; a fork may change only {}",
                        fixed.join(", "),
                        FORK_SETTINGS.join(", ")
                    ),
                });
            }
            state.config = changed;
        }
        state.config.validate(spec.num_objectives, algo)?;
        state.algo = algo;
        state.finished = state.train_steps >= state.config.budget;
        let dest = RunDir::create(dir)?;
        let ids: BTreeSet<u64> = state
            .archive
            .iter()
            .chain(&state.population)
            .chain(state.lineages.iter().flatten())
            .map(|m| m.policy)
            .collect();
        for id in ids {
            let (from, to) = (src.policy(id), dest.policy(id));
            std::fs::create_dir_all(&to).map_err(|e| TrainerError::io(&to, e))?;
            let entries = std::fs::read_dir(&from).map_err(|e| TrainerError::io(&from, e))?;
            for entry in entries {
                let entry = entry.map_err(|e| TrainerError::io(&from, e))?;
                let target = to.join(entry.file_name());
                std::fs::copy(entry.path(), &target).map_err(|e| TrainerError::io(&target, e))?;
            }
        }
        let trainer = Self { dir: dest, state, policies: BTreeMap::new(), make_env, spec };
        trainer.dir.write_config(&trainer.state)?;
        trainer.save()?;
        Self::resume(dir, make_env)
    }

    /// Moves the run's PPO updates to `device` (`cpu`, `cuda`, `cuda:N`) from the next generation
    /// on, e.g. to continue on a machine with a GPU; recorded in the next checkpoint.
    pub fn set_device(&mut self, device: &str) -> Result<(), TrainerError> {
        let mut mopg = self.state.config.mopg.clone();
        mopg.device = device.to_owned();
        mopg.validate()?;
        mopg.torch_device()?;
        self.state.config.mopg = mopg;
        self.dir.write_config(&self.state)
    }

    /// The run's state (as of the last completed generation, or after [`Trainer::run`]).
    pub fn state(&self) -> &RunState {
        &self.state
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// Runs generations until the budget is spent, the caller stops it, or a limit of `control`
    /// is reached. Each completed generation is saved before the next starts.
    pub fn run(&mut self, executor: &dyn Executor, control: &mut Control<'_>) -> Result<RunEnd, TrainerError> {
        let started = Instant::now();
        while !self.state.finished {
            if control.max_generations.is_some_and(|g| self.state.generation >= g)
                || control.time_limit.is_some_and(|t| started.elapsed() >= t)
            {
                return Ok(RunEnd::Paused);
            }
            if control.stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Ok(RunEnd::Interrupted);
            }
            let t0 = Instant::now();
            let (planned, fallbacks) = self.plan(control)?;
            if planned.is_empty() {
                let (c, s) = (&self.state.config, &self.state);
                let left = c.budget.saturating_sub(s.train_steps);
                if left >= c.num_tasks as u64 * c.steps_per_iteration() {
                    let msg = format!(
                        "generation {}: no task to run (population of {}); the run ends after {} of its {} training env steps",
                        s.generation,
                        s.population.len(),
                        s.train_steps,
                        c.budget
                    );
                    (control.on_event)(Event::Warning(&msg));
                    self.state.warnings.push(msg);
                }
                self.state.finished = true;
                self.save()?;
                break;
            }
            let iterations = planned[0].spec.iterations;
            (control.on_event)(Event::GenerationStart {
                generation: self.state.generation,
                tasks: planned.len(),
                iterations,
            });
            let archive: Vec<Vec<f64>> = self.state.archive.iter().map(|m| m.objectives.clone()).collect();
            let ctx = TaskContext {
                generation: self.state.generation,
                make_env: self.make_env,
                mopg: &self.state.config.mopg,
                eval_seed: eval_seed(self.state.seed),
                archive: &archive,
                stop: control.stop,
                on_iteration: control.on_iteration,
            };
            let mut predictions = Vec::with_capacity(planned.len());
            let (specs, origins): (Vec<TaskSpec>, Vec<Origin>) = planned
                .into_iter()
                .map(|p| {
                    predictions.push(p.prediction);
                    (p.spec, p.origin)
                })
                .unzip();
            let weights: Vec<Vec<f64>> = specs.iter().map(|s| to_f64(s.weight.as_slice())).collect();
            let outcomes = executor.execute(specs, &ctx)?;
            if outcomes.iter().any(|o| o.end == TaskEnd::Interrupted) {
                return Ok(RunEnd::Interrupted);
            }
            self.absorb(outcomes, &origins, predictions, &weights, iterations, fallbacks, t0, control)?;
            if let Some(last) = self.state.metrics.last() {
                (control.on_event)(Event::Generation(last));
            }
        }
        Ok(RunEnd::Finished)
    }

    /// The tasks of the next generation, and how many population members had no prediction.
    fn plan(&self, control: &mut Control<'_>) -> Result<(Vec<Planned>, usize), TrainerError> {
        let s = &self.state;
        let c = &s.config;
        let m = self.spec.num_objectives;
        let g = s.generation;
        let spi = c.steps_per_iteration();
        let task_seed = |i: usize| mix(s.seed, STREAM_TASK, (g << 20) | i as u64);
        if g == 0 {
            let mut planned = Vec::new();
            for (i, w) in c.warmup_weights(m).into_iter().enumerate() {
                let policy = c.mopg.new_policy(&self.spec, mix(s.seed, STREAM_INIT, i as u64))?;
                let origin = Origin { node: None, lineage: Some(i), parent: None };
                planned.push(self.planned(i, policy, &w, c.warmup_iterations, task_seed(i), origin, None)?);
            }
            return Ok((planned, 0));
        }
        let remaining = c.budget.saturating_sub(s.train_steps);
        let (choices, fallbacks): (Vec<Choice>, usize) = match s.algo {
            Algo::Pgmorl => self.select_by_prediction(control)?,
            Algo::Ra => (lineage_choices(&s.lineages, c.warmup_weights(m)), 0),
            Algo::Pfa => {
                // The reference's delta ratio: how far through the evolutionary stage this
                // generation's end is, 0 → 1; weight i moves from i·δ towards (i + 1)·δ.
                let total = c.mopg.total_iterations.unwrap_or(1).saturating_sub(c.warmup_iterations as u64).max(1);
                let ratio = ((s.iterations + c.task_iterations as u64).saturating_sub(c.warmup_iterations as u64)
                    as f64
                    / total as f64)
                    .clamp(0.0, 1.0);
                let w: Vec<Vec<f64>> = c
                    .warmup_weights(2)
                    .iter()
                    .map(|w| {
                        let x = (w[0] + ratio * c.warmup_delta).clamp(0.0, 1.0);
                        vec![x, 1.0 - x]
                    })
                    .collect();
                (lineage_choices(&s.lineages, w), 0)
            }
            Algo::Moead => {
                let picks = c
                    .warmup_weights(m)
                    .into_iter()
                    .filter_map(|w| {
                        let value = |p: &Member| p.objectives.iter().zip(&w).map(|(f, w)| f * w).sum::<f64>();
                        // The first best member, as the reference's strict `>`.
                        let best = s.population.iter().fold(None::<&Member>, |best, p| match best {
                            Some(b) if value(p) <= value(b) => Some(b),
                            _ => Some(p),
                        })?;
                        Some((best.clone(), w, None))
                    })
                    .collect();
                (picks, 0)
            }
            Algo::Random => {
                let mut rng = Rng::derive(s.seed, STREAM_RANDOM, g);
                let picks = if s.population.is_empty() {
                    Vec::new()
                } else {
                    (0..c.num_tasks)
                        .map(|_| {
                            let p = s.population[rng.below(s.population.len())].clone();
                            let w: Vec<f64> = (0..m).map(|_| rng.uniform()).collect();
                            let sum: f64 = w.iter().sum::<f64>().max(1e-12);
                            (p, w.into_iter().map(|v| v / sum).collect(), None)
                        })
                        .collect()
                };
                (picks, 0)
            }
        };
        let n = choices.len() as u64;
        let iterations = if n == 0 { 0 } else { (remaining / (n * spi)).min(c.task_iterations as u64) as usize };
        if iterations == 0 {
            return Ok((Vec::new(), fallbacks));
        }
        let mut planned = Vec::with_capacity(choices.len());
        for (i, (member, w, prediction)) in choices.into_iter().enumerate() {
            let policy = self
                .policies
                .get(&member.policy)
                .cloned()
                .ok_or_else(|| self.dir.bad(format!("policy {} of the population is not loaded", member.policy)))?;
            let origin = Origin { node: member.node, lineage: member.lineage, parent: Some(member.policy) };
            planned.push(self.planned(i, policy, &w, iterations, task_seed(i), origin, prediction)?);
        }
        Ok((planned, fallbacks))
    }

    #[allow(clippy::too_many_arguments)]
    fn planned(
        &self,
        index: usize,
        policy: Policy,
        weight: &[f64],
        iterations: usize,
        seed: u64,
        origin: Origin,
        prediction: Option<Prediction>,
    ) -> Result<Planned, TrainerError> {
        let w: Vec<f32> = weight.iter().map(|&v| v as f32).collect();
        Ok(Planned {
            spec: TaskSpec {
                index,
                policy,
                weight: Weight::new(&w)?,
                iterations,
                offspring_every: self.state.config.task_iterations,
                seed,
                schedule_start: self.state.iterations,
            },
            origin,
            prediction,
        })
    }

    /// Algorithm 3 over the population: K candidate weights per member, the improvement predicted
    /// by its model fitted to the history, greedy picks maximising HV − α·S of the virtual archive.
    fn select_by_prediction(&self, control: &mut Control<'_>) -> Result<(Vec<Choice>, usize), TrainerError> {
        let s = &self.state;
        let c = &s.config;
        let m = self.spec.num_objectives;
        let records = s.history.records();
        let mut candidates = Vec::new();
        let mut fitted = Vec::new();
        let mut fallbacks = 0;
        for (k, member) in s.population.iter().enumerate() {
            let Some(node) = member.node.and_then(|id| s.history.node(id)) else { continue };
            let used = s.history.child_weights(node.id);
            let seed = mix(s.seed, STREAM_CANDIDATES, (s.generation << 20) | k as u64);
            let weights =
                select::candidate_weights(&node.weight, &used, c.weight_candidates, c.warmup_delta / 2.0, seed);
            let predictor = Predictor::fit(&member.objectives, &records);
            if predictor.is_none() {
                fallbacks += 1;
            }
            for w in weights {
                let predicted = predictor.as_ref().map_or_else(|| member.objectives.clone(), |p| p.predict(&w));
                candidates.push(Candidate { policy: k, weight: w, predicted });
                fitted.push(predictor.is_some());
            }
        }
        let archive: Vec<Vec<f64>> = s.archive.iter().map(|m| m.objectives.clone()).collect();
        let picks =
            select::greedy_gains(c.num_tasks, &candidates, &archive, &c.reference(m), c.sparsity_weight, c.tie_break)?;
        if picks.len() < c.num_tasks {
            let msg = format!(
                "generation {}: only {} candidate tasks for {} tasks (too few candidates)",
                s.generation,
                picks.len(),
                c.num_tasks
            );
            (control.on_event)(Event::Warning(&msg));
        }
        Ok((
            picks
                .into_iter()
                .map(|(i, gain)| {
                    let c = &candidates[i];
                    let prediction = Prediction { objectives: c.predicted.clone(), model_fitted: fitted[i], gain };
                    (s.population[c.policy].clone(), c.weight.clone(), Some(prediction))
                })
                .collect(),
            fallbacks,
        ))
    }

    /// Takes a generation's outcomes into the history, the archive, the population and the
    /// lineages, then saves the run.
    #[allow(clippy::too_many_arguments)]
    fn absorb(
        &mut self,
        outcomes: Vec<TaskOutcome>,
        origins: &[Origin],
        predictions: Vec<Option<Prediction>>,
        weights: &[Vec<f64>],
        iterations: usize,
        fallbacks: usize,
        t0: Instant,
        control: &mut Control<'_>,
    ) -> Result<(), TrainerError> {
        let g = self.state.generation;
        let mut pending: Vec<Pending> = Vec::new();
        let mut last_of_task: Vec<Option<usize>> = vec![None; outcomes.len()];
        let mut dropped = 0;
        let mut records: Vec<TaskRecord> = origins
            .iter()
            .zip(predictions)
            .enumerate()
            .map(|(i, (origin, prediction))| TaskRecord {
                generation: g,
                task: i,
                parent: origin.parent,
                lineage: origin.lineage,
                weight: weights[i].clone(),
                before: None,
                model_fitted: prediction.as_ref().is_some_and(|p| p.model_fitted),
                gain: prediction.as_ref().map(|p| p.gain),
                predicted: prediction.map(|p| p.objectives),
                achieved: None,
                archived: 0,
                dropped: None,
            })
            .collect();
        for o in outcomes {
            self.state.train_steps += o.train_steps;
            self.state.eval_steps += o.eval_steps;
            let record = &mut records[o.index];
            record.before = (!o.before.is_empty()).then(|| o.before.clone());
            record.achieved = o.snapshots.last().map(|s| s.objectives.clone());
            if let TaskEnd::Dropped(why) = &o.end {
                record.dropped = Some(why.clone());
                record.achieved = None;
                dropped += 1;
                let msg = format!("generation {g}: task {} dropped: {why}", o.index);
                (control.on_event)(Event::Warning(&msg));
                self.state.warnings.push(msg);
                continue;
            }
            let w = &weights[o.index];
            let mut prev = match origins[o.index].node {
                Some(p) => Some(p),
                // A warm-up start is a root of the history.
                None => Some(self.state.history.insert(None, w.clone(), o.before.clone(), g, 0)),
            };
            let first = pending.len();
            for snap in o.snapshots {
                let node = if snap.offspring {
                    let id = self.state.history.insert(
                        prev,
                        w.clone(),
                        snap.objectives.clone(),
                        g,
                        snap.policy.meta().iteration,
                    );
                    prev = Some(id);
                    Some(id)
                } else {
                    None
                };
                pending.push(Pending {
                    policy: snap.policy,
                    objectives: snap.objectives,
                    weight: w.clone(),
                    node,
                    lineage: origins[o.index].lineage,
                    task: o.index,
                    offspring: snap.offspring,
                });
            }
            last_of_task[o.index] = (pending.len() > first).then(|| pending.len() - 1);
        }
        let m = self.spec.num_objectives;
        let reference = self.state.config.reference(m);

        // EP: the old archive, then every new policy, in order.
        #[derive(Clone, Copy)]
        enum Item {
            Old(usize),
            New(usize),
        }
        let mut ep = Archive::with_floors(reference.clone());
        for (i, member) in self.state.archive.iter().enumerate() {
            ep.insert(member.objectives.clone(), Item::Old(i));
        }
        for (k, p) in pending.iter().enumerate() {
            ep.insert(p.objectives.clone(), Item::New(k));
        }
        // Population: old members first, then the offspring.
        let offspring: Vec<usize> = (0..pending.len()).filter(|&k| pending[k].offspring).collect();
        let mut candidates: Vec<Vec<f64>> = self.state.population.iter().map(|m| m.objectives.clone()).collect();
        candidates.extend(offspring.iter().map(|&k| pending[k].objectives.clone()));
        let buffers = Buffers::new(m, self.state.config.buffers, self.state.config.per_buffer, reference.clone());
        let kept = buffers.select(&candidates);

        // Ids for the new policies that stay anywhere, in a fixed order.
        let mut ids: BTreeMap<usize, u64> = BTreeMap::new();
        let mut id_of = |k: usize, state: &mut RunState| {
            *ids.entry(k).or_insert_with(|| {
                state.next_policy += 1;
                state.next_policy - 1
            })
        };
        let member_of = |id: u64, p: &Pending| Member {
            policy: id,
            objectives: p.objectives.clone(),
            node: p.node,
            lineage: p.lineage,
            task: Some(p.task),
            weight: p.weight.clone(),
            generation: g,
        };
        let mut archive = Vec::with_capacity(ep.len());
        for (_, item) in ep.entries() {
            archive.push(match *item {
                Item::Old(i) => self.state.archive[i].clone(),
                Item::New(k) => {
                    records[pending[k].task].archived += 1;
                    member_of(id_of(k, &mut self.state), &pending[k])
                }
            });
        }
        let old = self.state.population.len();
        let mut population = Vec::with_capacity(kept.len());
        for i in kept {
            population.push(if i < old {
                self.state.population[i].clone()
            } else {
                let k = offspring[i - old];
                member_of(id_of(k, &mut self.state), &pending[k])
            });
        }
        // The warm-up records a lineage per task whatever the algorithm, so that a run forked from
        // the warm-up ([`Trainer::from_warmup`]) can be RA or PFA; only they continue lineages.
        if g == 0 {
            // A dropped warm-up task has no lineage and is not continued.
            self.state.lineages = vec![None; last_of_task.len()];
        } else if !matches!(self.state.algo, Algo::Ra | Algo::Pfa) {
            self.state.lineages.clear();
        }
        if g == 0 || matches!(self.state.algo, Algo::Ra | Algo::Pfa) {
            // Task i of a later generation continued the i-th lineage that exists.
            let alive: Vec<usize> =
                (0..self.state.lineages.len()).filter(|&l| g == 0 || self.state.lineages[l].is_some()).collect();
            for (i, k) in last_of_task.iter().enumerate() {
                if let (Some(k), Some(&l)) = (k, alive.get(i)) {
                    self.state.lineages[l] = Some(member_of(id_of(*k, &mut self.state), &pending[*k]));
                }
            }
        }
        // Save every new policy that stays, then keep in memory those that train again.
        for (&k, &id) in &ids {
            let p = &pending[k];
            let report = Report {
                weight: p.weight.iter().map(|&v| v as f32).collect(),
                objectives_before: p.objectives.clone(),
                objectives_after: p.objectives.clone(),
                iterations: Vec::new(),
            };
            self.dir.save_policy(id, &p.policy, &report)?;
        }
        let training: BTreeSet<u64> =
            population.iter().chain(self.state.lineages.iter().flatten()).map(|m| m.policy).collect();
        for (&k, &id) in &ids {
            if training.contains(&id) {
                self.policies.insert(id, pending[k].policy.clone());
            }
        }
        self.policies.retain(|id, _| training.contains(id));
        self.state.archive = archive;
        self.state.population = population;
        self.state.iterations += iterations as u64;
        self.state.generation += 1;
        self.state.seconds += t0.elapsed().as_secs_f64();
        let points: Vec<&[f64]> = self.state.archive.iter().map(|m| m.objectives.as_slice()).collect();
        let metrics = GenerationMetrics {
            generation: g,
            iterations,
            tasks: origins.len(),
            dropped,
            prediction_fallbacks: fallbacks,
            train_steps: self.state.train_steps,
            eval_steps: self.state.eval_steps,
            seconds: self.state.seconds,
            hypervolume: metrics::hypervolume(&points, &reference)?,
            sparsity: metrics::sparsity(&points)?,
            archive: self.state.archive.len(),
            population: self.state.population.len(),
        };
        self.state.metrics.push(metrics);
        self.state.tasks.extend(records);
        if self.state.train_steps >= self.state.config.budget {
            self.state.finished = true;
        }
        self.save()
    }

    /// Writes the run's files and, last, the checkpoint; then removes policies nothing refers to.
    fn save(&self) -> Result<(), TrainerError> {
        self.dir.write_outputs(&self.state, self.spec.objective_names)?;
        self.dir.write_checkpoint(&self.state)?;
        let keep: BTreeSet<u64> = self
            .state
            .archive
            .iter()
            .chain(&self.state.population)
            .chain(self.state.lineages.iter().flatten())
            .map(|m| m.policy)
            .collect();
        self.dir.remove_policies_except(&keep)
    }
}

/// The seed of the evaluation episodes of every policy of a run seeded with `seed`: F(π) of an
/// archived policy is `mopg::evaluate(π, …, eval_episodes, eval_seed(seed))`.
pub fn eval_seed(seed: u64) -> u64 {
    mix(seed, STREAM_EVAL, 0)
}

/// RA and PFA: each existing lineage with its grid weight (after the warm-up's weight order).
fn lineage_choices(lineages: &[Option<Member>], weights: Vec<Vec<f64>>) -> Vec<Choice> {
    lineages.iter().zip(weights).filter_map(|(l, w)| Some((l.clone()?, w, None))).collect()
}

fn to_f64(w: &[f32]) -> Vec<f64> {
    w.iter().map(|&v| f64::from(v)).collect()
}

/// The path of policy `id` in run directory `dir` (for callers that read a run).
pub fn policy_dir(dir: &Path, id: u64) -> PathBuf {
    run_dir::policy_path(dir, id)
}
