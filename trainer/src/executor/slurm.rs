//! A generation's tasks as one Slurm job array (`sbatch --array`), on storage the controller and
//! the cluster's nodes share.
//!
//! The controller (`pgmorl train --executor slurm`) writes each task's [`TaskSpec`] and what the
//! generation shares into a generation directory, submits one array whose element `i` runs
//! `pgmorl task run GEN_DIR --index i` ([`run_task_in`]), and collects the outcomes. An element
//! writes its outcome into a private directory and renames it into place, so the controller sees a
//! whole outcome or none: nothing half-written can enter the archive. An element that ends without
//! an outcome (failed, cancelled, preempted, node lost) is submitted again, up to
//! [`Slurm::attempts`] submissions in all; then the generation goes on without it, as a dropped task
//! whose message says so. A task's outcome depends on its spec and the generation's context only
//! ([`Executor`]), so the archive is the one [`super::Threads`] finds with the same seed.
//!
//! ```text
//! RUN/slurm/gen-G/
//!   generation.json      environment, MOPG settings, evaluation seed, the archive's F, task count
//!   job.sh               what an array element runs
//!   jobs.txt             the ids of the arrays submitted for this generation
//!   task-I/spec.json     the task: weight, iterations, seed, schedule start
//!   task-I/policy/       the policy it starts from (Policy::save)
//!   task-I/progress      training and evaluation env steps done so far (for the progress bar)
//!   task-I/slurm-J_I.out the element's standard output and error
//!   task-I/outcome/      outcome.json and snapshot-K/ policies; appears whole (a rename)
//! ```
//!
//! A controller killed mid-generation is continued with `pgmorl train --resume`: the loop plans the
//! same generation again, finds the same specs in `gen-G`, cancels the arrays it had submitted,
//! keeps the outcomes that are there and submits only the rest. The directory of a generation is
//! removed when the next one starts.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::{Executor, Snapshot, TaskContext, TaskEnd, TaskOutcome, TaskSpec, run_task};
use crate::mopg::{IterationStats, MopgConfig};
use crate::run_dir::write_atomically;
use crate::{Policy, TrainerError, Weight};

const FORMAT: &str = "pgmorl-slurm/1";

/// The Slurm commands the executor runs (their paths; by default found on `PATH`).
#[derive(Debug, Clone)]
pub struct Commands {
    /// Submits a batch script (`sbatch`).
    pub sbatch: PathBuf,
    /// Lists a job's pending and running elements (`squeue`).
    pub squeue: PathBuf,
    /// Cancels a job (`scancel`).
    pub scancel: PathBuf,
}

impl Default for Commands {
    fn default() -> Self {
        Self { sbatch: "sbatch".into(), squeue: "squeue".into(), scancel: "scancel".into() }
    }
}

/// Runs each generation's tasks as one Slurm job array.
///
/// ```no_run
/// use pgmorl_trainer::executor::slurm::Slurm;
/// let slurm = Slurm::new("runs/hopper-0/slurm", "hopper", "/shared/bin/pgmorl")
///     .sbatch_args(vec!["--partition=cpu".into(), "--cpus-per-task=4".into(), "--time=2:00:00".into()])
///     .attempts(3);
/// # let _ = slurm;
/// ```
#[derive(Debug, Clone)]
pub struct Slurm {
    dir: PathBuf,
    env: String,
    program: PathBuf,
    sbatch_args: Vec<String>,
    attempts: usize,
    poll: Duration,
    commands: Commands,
}

/// What a generation's tasks share, as the elements read it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct GenerationFile {
    format: String,
    env: String,
    generation: u64,
    tasks: usize,
    eval_seed: u64,
    mopg: MopgConfig,
    archive: Vec<Vec<f64>>,
}

/// A task, less its policy (saved beside it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SpecFile {
    index: usize,
    weight: Weight,
    iterations: usize,
    offspring_every: usize,
    seed: u64,
    schedule_start: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct SnapshotFile {
    iteration: usize,
    objectives: Vec<f64>,
    offspring: bool,
}

/// A task's outcome, less its snapshots' policies (saved beside it as `snapshot-K/`).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct OutcomeFile {
    format: String,
    index: usize,
    before: Vec<f64>,
    train_steps: u64,
    eval_steps: u64,
    stats: Vec<IterationStats>,
    end: TaskEnd,
    snapshots: Vec<SnapshotFile>,
}

fn executor_error(reason: impl Into<String>) -> TrainerError {
    TrainerError::Executor { reason: reason.into() }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, TrainerError> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainerError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| executor_error(format!("{}: {e}", path.display())))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainerError> {
    let json = serde_json::to_string_pretty(value).map_err(|e| executor_error(format!("{}: {e}", path.display())))?;
    write_atomically(path, json.as_bytes())
}

fn task_dir(gen_dir: &Path, index: usize) -> PathBuf {
    gen_dir.join(format!("task-{index}"))
}

/// Quotes `s` for a POSIX shell.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Whether two files hold the same bytes (both missing counts as different).
fn same_file(a: &Path, b: &Path) -> bool {
    matches!((std::fs::read(a), std::fs::read(b)), (Ok(x), Ok(y)) if x == y)
}

/// Reads a task's outcome from `task-I/outcome/`, if it is there (whole, by construction).
fn load_outcome(gen_dir: &Path, index: usize) -> Result<Option<TaskOutcome>, TrainerError> {
    let dir = task_dir(gen_dir, index).join("outcome");
    let file = dir.join("outcome.json");
    if !file.is_file() {
        return Ok(None);
    }
    let o: OutcomeFile = read_json(&file)?;
    if o.format != FORMAT || o.index != index {
        return Err(executor_error(format!("{}: not the outcome of task {index} ({FORMAT})", file.display())));
    }
    let mut snapshots = Vec::with_capacity(o.snapshots.len());
    for (k, s) in o.snapshots.into_iter().enumerate() {
        let policy = Policy::load(&dir.join(format!("snapshot-{k}")))?;
        snapshots.push(Snapshot { iteration: s.iteration, objectives: s.objectives, offspring: s.offspring, policy });
    }
    Ok(Some(TaskOutcome {
        index,
        before: o.before,
        snapshots,
        train_steps: o.train_steps,
        eval_steps: o.eval_steps,
        stats: o.stats,
        end: o.end,
    }))
}

/// Reads `task-I/progress`: training and evaluation env steps done so far.
fn read_progress(gen_dir: &Path, index: usize) -> (u64, u64) {
    let text = std::fs::read_to_string(task_dir(gen_dir, index).join("progress")).unwrap_or_default();
    let mut it = text.split_whitespace().map(|v| v.parse::<u64>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

/// The last non-empty line of an element's Slurm log, for the message of a task given up on.
fn last_log_line(gen_dir: &Path, index: usize) -> Option<String> {
    let dir = task_dir(gen_dir, index);
    let mut logs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "out"))
        .collect();
    logs.sort_by_key(|p| std::fs::metadata(p).and_then(|m| m.modified()).ok());
    let last = logs.pop()?;
    let text = std::fs::read_to_string(&last).ok()?;
    let line = text.lines().rev().find(|l| !l.trim().is_empty())?.trim().to_owned();
    Some(format!("{}: {line}", last.display()))
}

impl Slurm {
    /// Generation directories go under `dir` (on storage every node sees); elements build
    /// environment `env` and run `program` (a `pgmorl` binary every node can execute).
    pub fn new(dir: impl Into<PathBuf>, env: impl Into<String>, program: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            env: env.into(),
            program: program.into(),
            sbatch_args: Vec::new(),
            attempts: 3,
            poll: Duration::from_millis(500),
            commands: Commands::default(),
        }
    }

    /// Options given to every `sbatch` (partition, account, time, CPUs per task, …).
    pub fn sbatch_args(mut self, args: Vec<String>) -> Self {
        self.sbatch_args = args;
        self
    }

    /// Submissions of a task before the generation goes on without it (at least 1; default 3).
    pub fn attempts(mut self, attempts: usize) -> Self {
        self.attempts = attempts.max(1);
        self
    }

    /// How often the controller looks at the array (default 0.5 s).
    pub fn poll(mut self, poll: Duration) -> Self {
        self.poll = poll;
        self
    }

    /// The Slurm commands to run (tests give stand-ins).
    pub fn commands(mut self, commands: Commands) -> Self {
        self.commands = commands;
        self
    }

    fn gen_dir(&self, generation: u64) -> PathBuf {
        self.dir.join(format!("gen-{generation}"))
    }

    /// Writes the generation directory, or keeps the one a killed controller left if it holds
    /// exactly these tasks (then its outcomes stand and its arrays are cancelled).
    fn prepare(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<PathBuf, TrainerError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainerError::io(&self.dir, e))?;
        // What an earlier generation left is done with: its outcomes are in the checkpoint.
        let entries = std::fs::read_dir(&self.dir).map_err(|e| TrainerError::io(&self.dir, e))?;
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let old = name
                .strip_prefix("gen-")
                .and_then(|g| g.split('.').next())
                .and_then(|g| g.parse::<u64>().ok())
                .is_some_and(|g| g != ctx.generation);
            if old || name.ends_with(".staging") {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let gen_dir = self.gen_dir(ctx.generation);
        let staging = self.dir.join(format!("gen-{}.staging", ctx.generation));
        std::fs::create_dir_all(&staging).map_err(|e| TrainerError::io(&staging, e))?;
        let generation = GenerationFile {
            format: FORMAT.into(),
            env: self.env.clone(),
            generation: ctx.generation,
            tasks: tasks.len(),
            eval_seed: ctx.eval_seed,
            mopg: ctx.mopg.clone(),
            archive: ctx.archive.to_vec(),
        };
        write_json(&staging.join("generation.json"), &generation)?;
        for (i, t) in tasks.iter().enumerate() {
            if t.index != i {
                return Err(executor_error(format!("task {i} of the generation has index {}", t.index)));
            }
            let dir = task_dir(&staging, i);
            let spec = SpecFile {
                index: i,
                weight: t.weight.clone(),
                iterations: t.iterations,
                offspring_every: t.offspring_every,
                seed: t.seed,
                schedule_start: t.schedule_start,
            };
            std::fs::create_dir_all(&dir).map_err(|e| TrainerError::io(&dir, e))?;
            write_json(&dir.join("spec.json"), &spec)?;
            t.policy.save(&dir.join("policy"))?;
        }
        let same = gen_dir.is_dir()
            && same_file(&gen_dir.join("generation.json"), &staging.join("generation.json"))
            && (0..tasks.len()).all(|i| {
                let (a, b) = (task_dir(&gen_dir, i), task_dir(&staging, i));
                same_file(&a.join("spec.json"), &b.join("spec.json"))
                    && Policy::saved_files(&a.join("policy"))
                        .iter()
                        .zip(Policy::saved_files(&b.join("policy")).iter())
                        .all(|(x, y)| same_file(x, y))
            });
        if same {
            std::fs::remove_dir_all(&staging).map_err(|e| TrainerError::io(&staging, e))?;
            // Arrays a killed controller submitted may still run: their outcomes would be the same,
            // but nobody would wait for them; cancel them and submit what is missing afresh.
            let jobs = std::fs::read_to_string(gen_dir.join("jobs.txt")).unwrap_or_default();
            for job in jobs.split_whitespace() {
                let _ = Command::new(&self.commands.scancel).arg(job).output();
            }
        } else {
            if gen_dir.exists() {
                std::fs::remove_dir_all(&gen_dir).map_err(|e| TrainerError::io(&gen_dir, e))?;
            }
            std::fs::rename(&staging, &gen_dir).map_err(|e| TrainerError::io(&gen_dir, e))?;
        }
        let abs = std::path::absolute(&gen_dir).map_err(|e| TrainerError::io(&gen_dir, e))?;
        let program = std::path::absolute(&self.program).map_err(|e| TrainerError::io(&self.program, e))?;
        let script = format!(
            "#!/bin/sh\n# One task of generation {} of a `pgmorl train --executor slurm` run.\nexec {} task run {} --index \"$SLURM_ARRAY_TASK_ID\"\n",
            ctx.generation,
            shell_quote(&program.to_string_lossy()),
            shell_quote(&abs.to_string_lossy()),
        );
        write_atomically(&gen_dir.join("job.sh"), script.as_bytes())?;
        Ok(abs)
    }

    /// Submits the elements `indices` as one array; returns the job id.
    fn submit(&self, gen_dir: &Path, generation: u64, indices: &[usize]) -> Result<String, TrainerError> {
        let list = indices.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
        let output = gen_dir.join("task-%a").join("slurm-%A_%a.out");
        let out = Command::new(&self.commands.sbatch)
            .arg("--parsable")
            .arg(format!("--array={list}"))
            .arg(format!("--job-name=pgmorl-gen-{generation}"))
            .arg(format!("--output={}", output.display()))
            .args(&self.sbatch_args)
            .arg(gen_dir.join("job.sh"))
            .output()
            .map_err(|e| {
                executor_error(format!("running {}: {e} (is Slurm installed here?)", self.commands.sbatch.display()))
            })?;
        if !out.status.success() {
            return Err(executor_error(format!(
                "sbatch failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        // `--parsable` prints "ID" or "ID;CLUSTER".
        let stdout = String::from_utf8_lossy(&out.stdout);
        let job = stdout.trim().split(';').next().unwrap_or("").to_owned();
        if job.is_empty() || !job.bytes().all(|b| b.is_ascii_digit()) {
            return Err(executor_error(format!("sbatch printed {:?}, expected a job id", stdout.trim())));
        }
        let jobs = gen_dir.join("jobs.txt");
        let mut text = std::fs::read_to_string(&jobs).unwrap_or_default();
        text.push_str(&job);
        text.push('\n');
        write_atomically(&jobs, text.as_bytes())?;
        Ok(job)
    }

    /// Whether any element of `job` is still pending or running. An error of `squeue` (the
    /// controller daemon busy or restarting) counts as "yes"; many in a row end the run.
    fn active(&self, job: &str, failures: &mut usize) -> Result<bool, TrainerError> {
        let out = Command::new(&self.commands.squeue).args(["-h", "-j", job, "-o", "%i"]).output();
        match out {
            Ok(o) if o.status.success() => {
                *failures = 0;
                Ok(!String::from_utf8_lossy(&o.stdout).trim().is_empty())
            }
            // Slurm forgets finished jobs after MinJobAge: an unknown id has ended.
            Ok(o) if String::from_utf8_lossy(&o.stderr).contains("Invalid job id") => Ok(false),
            other => {
                *failures += 1;
                if *failures >= 120 {
                    let why = match other {
                        Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_owned(),
                        Err(e) => e.to_string(),
                    };
                    return Err(executor_error(format!("squeue keeps failing: {why}")));
                }
                Ok(true)
            }
        }
    }
}

impl Executor for Slurm {
    fn execute(&self, tasks: Vec<TaskSpec>, ctx: &TaskContext<'_>) -> Result<Vec<TaskOutcome>, TrainerError> {
        let n = tasks.len();
        if n == 0 {
            return Ok(Vec::new());
        }
        let gen_dir = self.prepare(tasks, ctx)?;
        let mut outcomes: Vec<Option<TaskOutcome>> = (0..n).map(|_| None).collect();
        let mut reported = vec![(0u64, 0u64); n];
        let mut submissions = vec![0usize; n];
        let report = |i: usize, (train, eval): (u64, u64), reported: &mut [(u64, u64)]| {
            let (t, e) = (train.saturating_sub(reported[i].0), eval.saturating_sub(reported[i].1));
            if t > 0 || e > 0 {
                (ctx.on_iteration)(t, e);
                reported[i] = (reported[i].0.max(train), reported[i].1.max(eval));
            }
        };
        for (i, slot) in outcomes.iter_mut().enumerate() {
            *slot = load_outcome(&gen_dir, i)?;
            if let Some(o) = slot {
                report(i, (o.train_steps, o.eval_steps), &mut reported);
            }
        }
        loop {
            let missing: Vec<usize> = (0..n).filter(|&i| outcomes[i].is_none()).collect();
            let due: Vec<usize> = missing.iter().copied().filter(|&i| submissions[i] < self.attempts).collect();
            if due.is_empty() {
                break;
            }
            if due.iter().any(|&i| submissions[i] > 0) {
                eprintln!(
                    "slurm: generation {}: task(s) {due:?} ended without a result; submitting again",
                    ctx.generation
                );
            }
            let job = self.submit(&gen_dir, ctx.generation, &due)?;
            due.iter().for_each(|&i| submissions[i] += 1);
            let mut failures = 0;
            loop {
                if ctx.stop.load(Ordering::Relaxed) {
                    let _ = Command::new(&self.commands.scancel).arg(&job).output();
                    return Ok((0..n).map(|i| interrupted(i, outcomes[i].take())).collect());
                }
                std::thread::sleep(self.poll);
                // Look at the job before the outcomes: an outcome renamed into place after
                // this look is found by the next; none can be missed between the two.
                let active = self.active(&job, &mut failures)?;
                for &i in &due {
                    if outcomes[i].is_none() {
                        outcomes[i] = load_outcome(&gen_dir, i)?;
                        match &outcomes[i] {
                            Some(o) => report(i, (o.train_steps, o.eval_steps), &mut reported),
                            None => report(i, read_progress(&gen_dir, i), &mut reported),
                        }
                    }
                }
                if !active || due.iter().all(|&i| outcomes[i].is_some()) {
                    break;
                }
            }
        }
        Ok(outcomes
            .into_iter()
            .enumerate()
            .map(|(i, o)| {
                o.unwrap_or_else(|| {
                    let log = last_log_line(&gen_dir, i).map_or(String::new(), |l| format!("; last log line {l}"));
                    TaskOutcome::dropped(
                        i,
                        format!(
                            "no result from Slurm after {} submission(s) of its array element{log}",
                            submissions[i]
                        ),
                    )
                })
            })
            .collect())
    }
}

fn interrupted(index: usize, done: Option<TaskOutcome>) -> TaskOutcome {
    let mut o = done.unwrap_or_else(|| TaskOutcome::dropped(index, String::new()));
    o.snapshots.clear();
    o.end = TaskEnd::Interrupted;
    o
}

/// Builds an environment by its name (`pgmorl_envs::make`, plus the trainer's test problems).
pub type EnvByName = dyn Fn(&str) -> Result<Box<dyn pgmorl_envs::MoEnv>, pgmorl_envs::EnvError> + Sync;

/// Runs task `index` of the generation directory `gen_dir` and writes its outcome (the array
/// element's work, `pgmorl task run`). `make_env` builds an environment by name. A task whose
/// outcome is already there is not run again. Returns how the task ended.
pub fn run_task_in(gen_dir: &Path, index: usize, make_env: &EnvByName) -> Result<TaskEnd, TrainerError> {
    let generation: GenerationFile = read_json(&gen_dir.join("generation.json"))?;
    if generation.format != FORMAT {
        return Err(executor_error(format!(
            "{}: format {:?}, expected {FORMAT:?}",
            gen_dir.display(),
            generation.format
        )));
    }
    if index >= generation.tasks {
        return Err(executor_error(format!("task {index} of a generation of {} tasks", generation.tasks)));
    }
    let dir = task_dir(gen_dir, index);
    if let Some(done) = load_outcome(gen_dir, index)? {
        return Ok(done.end);
    }
    let spec: SpecFile = read_json(&dir.join("spec.json"))?;
    let policy = Policy::load(&dir.join("policy"))?;
    make_env(&generation.env)?;
    let env = generation.env.clone();
    let maker = move || make_env(&env);
    let stop = AtomicBool::new(false);
    let progress = std::sync::Mutex::new((0u64, 0u64));
    let progress_file = dir.join("progress");
    let on_iteration = |train: u64, eval: u64| {
        let mut p = progress.lock().unwrap_or_else(|p| p.into_inner());
        *p = (p.0 + train, p.1 + eval);
        // Only the progress bar reads it; a failed write costs nothing.
        let _ = write_atomically(&progress_file, format!("{} {}\n", p.0, p.1).as_bytes());
    };
    let ctx = TaskContext {
        generation: generation.generation,
        make_env: &maker,
        mopg: &generation.mopg,
        eval_seed: generation.eval_seed,
        archive: &generation.archive,
        stop: &stop,
        on_iteration: &on_iteration,
    };
    let task = TaskSpec {
        index,
        policy,
        weight: spec.weight,
        iterations: spec.iterations,
        offspring_every: spec.offspring_every,
        seed: spec.seed,
        schedule_start: spec.schedule_start,
    };
    // The element's share of the node, as Slurm allocated it (CPUs per task, else the job's CPUs
    // on this node, e.g. "2" or "2(x3)"); Slurm without task confinement shows every core.
    let cpus = |var: &str| {
        let v = std::env::var(var).ok()?;
        v.split(|c: char| !c.is_ascii_digit()).next()?.parse::<usize>().ok().filter(|&n| n > 0)
    };
    let threads = cpus("SLURM_CPUS_PER_TASK").or_else(|| cpus("SLURM_JOB_CPUS_PER_NODE")).unwrap_or(0);
    let outcome = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(|| run_task(task, &ctx)),
        Err(_) => run_task(task, &ctx),
    };
    // Written whole into a private directory, then renamed into place: the controller reads an
    // outcome only under its final name. A second element of the same task (a resubmission that
    // raced a slow first one) finds the name taken and leaves the first one's outcome.
    let partial = dir.join(format!("outcome.partial-{}", std::process::id()));
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| TrainerError::io(&partial, e))?;
    }
    std::fs::create_dir_all(&partial).map_err(|e| TrainerError::io(&partial, e))?;
    for (k, s) in outcome.snapshots.iter().enumerate() {
        s.policy.save(&partial.join(format!("snapshot-{k}")))?;
    }
    let file = OutcomeFile {
        format: FORMAT.into(),
        index,
        before: outcome.before.clone(),
        train_steps: outcome.train_steps,
        eval_steps: outcome.eval_steps,
        stats: outcome.stats.clone(),
        end: outcome.end.clone(),
        snapshots: outcome
            .snapshots
            .iter()
            .map(|s| SnapshotFile { iteration: s.iteration, objectives: s.objectives.clone(), offspring: s.offspring })
            .collect(),
    };
    write_json(&partial.join("outcome.json"), &file)?;
    let target = dir.join("outcome");
    if let Err(e) = std::fs::rename(&partial, &target) {
        let _ = std::fs::remove_dir_all(&partial);
        if !target.join("outcome.json").is_file() {
            return Err(TrainerError::io(&target, e));
        }
    }
    Ok(outcome.end)
}
