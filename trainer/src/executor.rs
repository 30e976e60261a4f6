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
pub fn run_task(spec: TaskSpec, ctx: &TaskContext<'_>) -> TaskOutcome {
    let index = spec.index;
    run_group(vec![spec], ctx).pop().unwrap_or_else(|| TaskOutcome::dropped(index, "no outcome".into()))
}

/// Runs several tasks in lockstep on this thread ([`mopg::iterate_group`]: one stacked PPO
/// update per iteration for all of them), each exactly as [`run_task`] would run it alone. The
/// outcomes are in the order of `specs`.
pub fn run_group(mut specs: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Vec<TaskOutcome> {
    let (episodes, deterministic) = (ctx.mopg.eval_episodes, ctx.mopg.eval_deterministic_reset);
    let mut outcomes: Vec<TaskOutcome> = specs
        .iter()
        .map(|spec| TaskOutcome {
            index: spec.index,
            before: Vec::new(),
            snapshots: Vec::new(),
            train_steps: 0,
            eval_steps: 0,
            stats: Vec::new(),
            end: TaskEnd::Completed,
        })
        .collect();
    let mut failed: Vec<Option<TrainerError>> = specs.iter().map(|_| None).collect();
    let mut interrupted = vec![false; specs.len()];
    // F before: the parent's, or measured here for a fresh policy.
    for (i, spec) in specs.iter().enumerate() {
        match spec.policy.meta().objectives.clone() {
            Some(f) => outcomes[i].before = f,
            None => match mopg::evaluate_counted(&spec.policy, ctx.make_env, episodes, ctx.eval_seed, deterministic) {
                Ok((f, steps)) => {
                    outcomes[i].eval_steps += steps;
                    outcomes[i].before = f;
                }
                Err(e) => failed[i] = Some(e),
            },
        }
    }
    let runnable: Vec<usize> = (0..specs.len()).filter(|&i| failed[i].is_none()).collect();
    let shape: Vec<(usize, usize)> = specs.iter().map(|s| (s.iterations, s.offspring_every)).collect();
    let mut tasks: Vec<mopg::GroupTask<'_>> = specs
        .iter_mut()
        .enumerate()
        .filter(|(i, _)| failed[*i].is_none())
        .map(|(_, s)| mopg::GroupTask {
            policy: &mut s.policy,
            weight: &s.weight,
            iterations: s.iterations,
            seed: s.seed,
            schedule_start: Some(s.schedule_start),
        })
        .collect();
    let results = mopg::iterate_group(&mut tasks, ctx.mopg, ctx.make_env, &mut |row, s, policy| {
        let i = runnable[row];
        let outcome = &mut outcomes[i];
        let (iterations, offspring_every) = shape[i];
        // The rollout's steps are spent whatever happens next.
        outcome.train_steps += s.env_steps as u64;
        let done = outcome.stats.len() + 1;
        outcome.stats.push(s.clone());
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
        let offspring = done.is_multiple_of(offspring_every.max(1)) || done == iterations;
        let mut snapshot = policy.clone();
        snapshot.meta_mut().objectives = Some(f.clone());
        outcome.snapshots.push(Snapshot { iteration: done, objectives: f, offspring, policy: snapshot });
        if ctx.stop.load(Ordering::Relaxed) && done < iterations {
            interrupted[i] = true;
            return Ok(false);
        }
        Ok(true)
    });
    drop(tasks);
    match results {
        Ok(results) => {
            for (row, result) in results.into_iter().enumerate() {
                let i = runnable[row];
                match result {
                    Ok(stats) => outcomes[i].stats = stats,
                    Err(e) => {
                        outcomes[i].stats.clear();
                        failed[i] = Some(e);
                    }
                }
            }
        }
        Err(e) => {
            let reason = e.to_string();
            for &i in &runnable {
                failed[i] = Some(TrainerError::Executor { reason: reason.clone() });
            }
        }
    }
    for (i, outcome) in outcomes.iter_mut().enumerate() {
        if let Some(e) = failed[i].take() {
            // A loss or gradient diverges inside an iteration's update, after its rollout: those
            // steps were spent too (the hook, which counts an iteration's steps, was not reached).
            if matches!(e, TrainerError::Diverged { what: "loss" | "gradient norm", .. }) {
                outcome.train_steps += (ctx.mopg.num_steps * ctx.mopg.num_envs) as u64;
            }
            outcome.snapshots.clear();
            outcome.end = TaskEnd::Dropped(e.to_string());
        } else if interrupted[i] {
            outcome.snapshots.clear();
            outcome.end = TaskEnd::Interrupted;
        } else {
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
    }
    outcomes
}

/// Runs a generation's tasks.
pub trait Executor: Sync {
    /// Runs every task and returns their outcomes in task order. A task's outcome depends on its
    /// spec and the context only, never on where or when it ran. An error means the executor
    /// itself cannot go on (a task that fails is an outcome, [`TaskEnd::Dropped`]).
    fn execute(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<Vec<TaskOutcome>, TrainerError>;
}

/// The tasks on this machine: the generation's tasks are split into groups (as many as there are
/// workers, each of at most [`MAX_GROUP`] tasks), and `workers` threads take groups from a queue.
/// A group runs in lockstep ([`run_group`]): its tasks' rollouts one after another on its
/// worker's share of the cores (a rayon pool of its own), then one stacked PPO update for all of
/// them. A task's outcome is the same in any group, so the split changes the speed only.
#[derive(Debug, Clone)]
pub struct Threads {
    workers: usize,
    cores: usize,
}

/// The most tasks one stacked update takes: beyond this the saving per task is small (the update's
/// arithmetic, not libtorch's per-operation cost, dominates) and a group's samples only use memory.
pub const MAX_GROUP: usize = 8;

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

    /// How `n` tasks are split into groups: consecutive runs of task indices, as even as can be.
    pub fn groups(&self, n: usize) -> Vec<std::ops::Range<usize>> {
        let count = self.workers.max(n.div_ceil(MAX_GROUP)).min(n).max(1);
        (0..count).map(|g| g * n / count..(g + 1) * n / count).filter(|r| !r.is_empty()).collect()
    }
}

impl Executor for Threads {
    fn execute(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<Vec<TaskOutcome>, TrainerError> {
        let n = tasks.len();
        let groups = self.groups(n);
        let workers = self.workers.min(groups.len()).max(1);
        let threads_per_task = (self.cores / workers).max(1);
        let mut tasks = tasks.into_iter();
        let queue: Vec<Mutex<Option<Vec<TaskSpec>>>> =
            groups.iter().map(|r| Mutex::new(Some(tasks.by_ref().take(r.len()).collect()))).collect();
        let results: Vec<Mutex<Option<Vec<TaskOutcome>>>> = groups.iter().map(|_| Mutex::new(None)).collect();
        let next = AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for _ in 0..workers {
                scope.spawn(|| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads_per_task).build().ok();
                    loop {
                        let g = next.fetch_add(1, Ordering::Relaxed);
                        if g >= queue.len() {
                            break;
                        }
                        let Some(specs) = queue[g].lock().unwrap_or_else(|p| p.into_inner()).take() else {
                            continue;
                        };
                        // A panic inside libtorch or an environment ends this group's tasks, not the run.
                        let run = || {
                            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_group(specs, ctx)))
                                .unwrap_or_else(|payload| {
                                    groups[g].clone().map(|i| panicked(i, payload.as_ref())).collect()
                                })
                        };
                        let outcomes = match &pool {
                            Some(pool) => pool.install(run),
                            None => run(),
                        };
                        *results[g].lock().unwrap_or_else(|p| p.into_inner()) = Some(outcomes);
                    }
                });
            }
        });
        let mut outcomes = Vec::with_capacity(n);
        for (g, r) in results.into_iter().enumerate() {
            let got = r.into_inner().unwrap_or_else(|p| p.into_inner());
            match got {
                Some(o) => outcomes.extend(o),
                None => {
                    outcomes.extend(groups[g].clone().map(|i| panicked(i, &"the task's worker thread ended early")))
                }
            }
        }
        Ok(outcomes)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_cover_every_task_once_in_order_and_keep_every_worker_busy() {
        for workers in 1..=5 {
            let threads = Threads { workers, cores: workers };
            for n in 0..=40 {
                let groups = threads.groups(n);
                let flat: Vec<usize> = groups.iter().flat_map(|r| r.clone()).collect();
                assert_eq!(flat, (0..n).collect::<Vec<_>>(), "workers {workers}, {n} tasks");
                assert!(groups.iter().all(|r| r.len() <= MAX_GROUP), "{groups:?}");
                assert_eq!(groups.len(), workers.max(n.div_ceil(MAX_GROUP)).min(n), "workers {workers}, {n} tasks");
                let (short, long) = (groups.iter().map(|r| r.len()).min(), groups.iter().map(|r| r.len()).max());
                assert!(long.zip(short).is_none_or(|(l, s)| l - s <= 1), "uneven {groups:?}");
            }
        }
    }
}
