//! Running a generation's tasks (Algorithm 2, MOPG over a task set). The tasks of a generation are
//! independent (DESIGN.md decision 7): [`run_task`] runs one from its [`TaskSpec`] alone, and an
//! [`Executor`] decides where the tasks run — [`Threads`] on this machine; a cluster engine plugs in
//! behind the same trait without touching the algorithm.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use crate::metrics::dominates;
use crate::mopg::{self, IterationStats, MopgConfig};
use crate::{EnvMaker, Policy, TrainerError, Weight};

pub mod slurm;

/// One task (π, ω) of a generation, with everything needed to run it.
#[derive(Debug, Clone)]
pub struct TaskSpec {
    /// Position of the task in its generation.
    pub index: usize,
    /// The policy to improve (a copy of the parent, with its optimiser and normaliser state).
    pub policy: Policy,
    /// The weight ω.
    pub weight: Weight,
    /// PPO iterations to run.
    pub iterations: usize,
    /// Every `offspring_every`-th iteration's policy (and the last) is an offspring: it joins the
    /// history and is offered to the population (the reference's `update_iter`).
    pub offspring_every: usize,
    /// Seed of the task's random choices.
    pub seed: u64,
    /// The global iteration index of the first iteration (the learning-rate schedule's index).
    pub schedule_start: u64,
}

/// What every task of a generation shares.
pub struct TaskContext<'a> {
    /// The generation the tasks belong to (0: the warm-up).
    pub generation: u64,
    /// Builds the environments.
    pub make_env: &'a EnvMaker<'a>,
    /// MOPG hyperparameters.
    pub mopg: &'a MopgConfig,
    /// Seed of the evaluation episodes: every policy of a run is evaluated on the same episodes.
    pub eval_seed: u64,
    /// F of the external archive when the generation started. A policy one of them dominates can
    /// never enter the archive, so a task keeps only its offspring and the intermediate policies
    /// no point here (nor of the same task) dominates.
    pub archive: &'a [Vec<f64>],
    /// Set to stop every task at its next iteration boundary (Ctrl-C).
    pub stop: &'a AtomicBool,
    /// Called after every PPO iteration with its training and evaluation env steps (progress).
    pub on_iteration: &'a (dyn Fn(u64, u64) + Sync),
}

/// A policy a task produced after one of its iterations, with its evaluated objectives.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Iterations of the task done when it was taken (1-based).
    pub iteration: usize,
    /// F(π) (also in `policy.meta().objectives`).
    pub objectives: Vec<f64>,
    /// Whether it is an offspring (history and population) or only an archive candidate.
    pub offspring: bool,
    /// The policy.
    pub policy: Policy,
}

/// How a task ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TaskEnd {
    /// Every iteration ran.
    Completed,
    /// Training diverged or failed; the task's policies are dropped. The message says why.
    Dropped(String),
    /// Stopped by [`TaskContext::stop`]; nothing of it is kept.
    Interrupted,
}

/// The outcome of [`run_task`].
#[derive(Debug, Clone)]
pub struct TaskOutcome {
    /// [`TaskSpec::index`].
    pub index: usize,
    /// F of the policy the task started from.
    pub before: Vec<f64>,
    /// The kept snapshots, in iteration order (the last one is always an offspring).
    pub snapshots: Vec<Snapshot>,
    /// Training env steps (rollouts).
    pub train_steps: u64,
    /// Evaluation env steps.
    pub eval_steps: u64,
    /// Per-iteration statistics.
    pub stats: Vec<IterationStats>,
    /// How it ended.
    pub end: TaskEnd,
}

/// Runs one task: `iterations` MOPG iterations, evaluating F after each (deterministic episodes,
/// the policy's frozen normaliser) as the reference does. Never panics on a diverging task: a
/// non-finite loss, gradient, parameter or objective ends it as [`TaskEnd::Dropped`].
pub fn run_task(mut spec: TaskSpec, ctx: &TaskContext<'_>) -> TaskOutcome {
    let mut outcome = TaskOutcome {
        index: spec.index,
        before: Vec::new(),
        snapshots: Vec::new(),
        train_steps: 0,
        eval_steps: 0,
        stats: Vec::new(),
        end: TaskEnd::Completed,
    };
    let (episodes, deterministic) = (ctx.mopg.eval_episodes, ctx.mopg.eval_deterministic_reset);
    let result = (|| -> Result<bool, TrainerError> {
        outcome.before = match spec.policy.meta().objectives.clone() {
            Some(f) => f,
            None => {
                let (f, steps) =
                    mopg::evaluate_counted(&spec.policy, ctx.make_env, episodes, ctx.eval_seed, deterministic)?;
                outcome.eval_steps += steps;
                f
            }
        };
        let mut done = 0usize;
        let mut interrupted = false;
        let stats = mopg::iterate(
            &mut spec.policy,
            &spec.weight,
            spec.iterations,
            ctx.mopg,
            spec.seed,
            Some(spec.schedule_start),
            ctx.make_env,
            &mut |s, policy| {
                done += 1;
                // The rollout's steps are spent whatever happens next.
                outcome.train_steps += s.env_steps as u64;
                if policy.flat_params()?.iter().any(|v| !v.is_finite()) {
                    (ctx.on_iteration)(s.env_steps as u64, 0);
                    return Err(TrainerError::Diverged { iteration: s.iteration, what: "parameter" });
                }
                let (f, steps) = mopg::evaluate_counted(policy, ctx.make_env, episodes, ctx.eval_seed, deterministic)?;
                outcome.eval_steps += steps;
                (ctx.on_iteration)(s.env_steps as u64, steps);
                if f.iter().any(|v| !v.is_finite()) {
                    return Err(TrainerError::Diverged { iteration: s.iteration, what: "objective" });
                }
                let offspring = done.is_multiple_of(spec.offspring_every.max(1)) || done == spec.iterations;
                let mut snapshot = policy.clone();
                snapshot.meta_mut().objectives = Some(f.clone());
                outcome.snapshots.push(Snapshot { iteration: done, objectives: f, offspring, policy: snapshot });
                if ctx.stop.load(Ordering::Relaxed) && done < spec.iterations {
                    interrupted = true;
                    return Ok(false);
                }
                Ok(true)
            },
        )?;
        outcome.stats = stats;
        Ok(!interrupted)
    })();
    match result {
        Ok(true) => {
            // Keep what can matter: offspring, and candidates for the archive that neither the
            // archive nor another policy of this task dominates (exact: such a policy is rejected
            // or evicted by the archive whatever else happens).
            let all: Vec<Vec<f64>> = outcome.snapshots.iter().map(|s| s.objectives.clone()).collect();
            outcome.snapshots.retain(|s| {
                s.offspring
                    || !(ctx.archive.iter().any(|a| dominates(a, &s.objectives))
                        || all.iter().any(|o| dominates(o, &s.objectives)))
            });
        }
        Ok(false) => {
            outcome.snapshots.clear();
            outcome.end = TaskEnd::Interrupted;
        }
        Err(e) => {
            // A loss or gradient diverges inside an iteration's update, after its rollout: those
            // steps were spent too (the hook, which counts an iteration's steps, was not reached).
            if matches!(e, TrainerError::Diverged { what: "loss" | "gradient norm", .. }) {
                outcome.train_steps += (ctx.mopg.num_steps * ctx.mopg.num_envs) as u64;
            }
            outcome.snapshots.clear();
            outcome.end = TaskEnd::Dropped(e.to_string());
        }
    }
    outcome
}

/// Runs a generation's tasks.
pub trait Executor: Sync {
    /// Runs every task and returns their outcomes in task order. A task's outcome depends on its
    /// spec and the context only, never on where or when it ran. An error means the executor
    /// itself cannot go on (a task that fails is an outcome, [`TaskEnd::Dropped`]).
    fn execute(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<Vec<TaskOutcome>, TrainerError>;
}

/// The tasks on this machine: `workers` threads take tasks from a queue; each task's environment
/// batch steps on its worker's share of the cores (a rayon pool of its own), so a generation keeps
/// every core busy whether it has few tasks or many.
#[derive(Debug, Clone)]
pub struct Threads {
    workers: usize,
    cores: usize,
}

impl Threads {
    /// `workers` threads (0: one per available core).
    pub fn new(workers: usize) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Self { workers: if workers == 0 { cores } else { workers }, cores }
    }

    /// Number of worker threads.
    pub fn workers(&self) -> usize {
        self.workers
    }
}

impl Executor for Threads {
    fn execute(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<Vec<TaskOutcome>, TrainerError> {
        let n = tasks.len();
        let workers = self.workers.min(n).max(1);
        let threads_per_task = (self.cores / workers).max(1);
        let queue: Vec<Mutex<Option<TaskSpec>>> = tasks.into_iter().map(|t| Mutex::new(Some(t))).collect();
        let results: Vec<Mutex<Option<TaskOutcome>>> = (0..n).map(|_| Mutex::new(None)).collect();
        let next = AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for _ in 0..workers {
                scope.spawn(|| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads_per_task).build().ok();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break;
                        }
                        let Some(spec) = queue[i].lock().unwrap_or_else(|p| p.into_inner()).take() else {
                            continue;
                        };
                        // A panic inside libtorch or an environment ends this task, not the run.
                        let run = || {
                            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_task(spec, ctx)))
                                .unwrap_or_else(|payload| panicked(i, payload.as_ref()))
                        };
                        let outcome = match &pool {
                            Some(pool) => pool.install(run),
                            None => run(),
                        };
                        *results[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(outcome);
                    }
                });
            }
        });
        Ok(results
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                r.into_inner()
                    .unwrap_or_else(|p| p.into_inner())
                    .unwrap_or_else(|| panicked(i, &"the task's worker thread ended early"))
            })
            .collect())
    }
}

/// The outcome of a task that panicked: dropped, with the panic's message.
fn panicked(index: usize, payload: &(dyn std::any::Any + Send)) -> TaskOutcome {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    TaskOutcome::dropped(index, format!("panicked: {message}"))
}

impl TaskOutcome {
    /// The outcome of a task that produced nothing: dropped, for the reason `why`.
    pub fn dropped(index: usize, why: String) -> Self {
        Self {
            index,
            before: Vec::new(),
            snapshots: Vec::new(),
            train_steps: 0,
            eval_steps: 0,
            stats: Vec::new(),
            end: TaskEnd::Dropped(why),
        }
    }
}
