//! MOPG (Xu et al. 2020, §3.2 and Algorithm 2): PPO with a vector value function. One task — a
//! policy and a weight ω — runs PPO iterations on the scalarised advantage A_ω = ωᵀ(R⊙σ) − ωᵀ(V⊙σ)
//! while the critic keeps learning every objective's value, so a child task with another weight
//! starts from a critic that is still right.
//!
//! Rollouts evaluate the policy mean with `pgmorl_runtime::mlp::act` on the policy's record (the
//! deployed code); tch only computes values, log-probabilities and gradients in batches.

use std::time::Instant;

use pgmorl_envs::{BatchEnv, MoEnv};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::normalise::{ReturnScaler, normalise_obs};
use crate::policy::{OBS_CLIP, PolicyStack, Scratch};
use crate::rng::mix;
use crate::{ConfigError, EnvMaker, Policy, Rng, TrainerError, Weight};

/// MOPG / PPO hyperparameters; the defaults are the reference code's (reference §3.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MopgConfig {
    /// Steps per environment per iteration (2048).
    pub num_steps: usize,
    /// Environments stepped together (4; Humanoid 8).
    pub num_envs: usize,
    /// Discount γ (0.995; Humanoid 0.99).
    pub gamma: f64,
    /// GAE λ (0.95).
    pub gae_lambda: f64,
    /// PPO ratio clip, also used for the clipped value loss (0.2).
    pub clip: f64,
    /// Weight of the value loss (0.5).
    pub value_loss_coef: f64,
    /// Weight of the entropy bonus (0).
    pub entropy_coef: f64,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f64,
    /// Adam learning rate (3e-4).
    pub lr: f64,
    /// Adam ε (1e-5).
    pub adam_eps: f64,
    /// Linear learning-rate decay to 0 (on).
    pub lr_decay: bool,
    /// Iterations the decay spans, indexed by the policy's global iteration (the reference's
    /// `total_num_updates`); absent: the decay spans this run's iterations.
    pub total_iterations: Option<u64>,
    /// PPO epochs per iteration (10).
    pub epochs: usize,
    /// Minibatches per epoch (32); the last partial one is dropped.
    pub minibatches: usize,
    /// Clip of normalised rewards (10).
    pub reward_clip: f64,
    /// Deterministic episodes per objective evaluation F(π) (1; Humanoid 6).
    pub eval_episodes: usize,
    /// Evaluate from the environment's deterministic reset (no initial-state noise), as the
    /// reference code's environments reset (false: the environment's noisy reset, each evaluation
    /// episode on its own seed). Only environments that have one accept it (the planar robots).
    pub eval_deterministic_reset: bool,
    /// Actor hidden widths for new policies (64, 64).
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths for new policies (64, 64).
    pub critic_hidden: Vec<usize>,
    /// Where the PPO update runs: `cpu`, `cuda` or `cuda:N` (`pgmorl train --device`). Rollouts
    /// and evaluations always run on the CPU, with the runtime's MLP. CUDA's reductions are not
    /// bit-reproducible: a run on a GPU repeats itself only within floating-point tolerance.
    pub device: String,
}

impl Default for MopgConfig {
    fn default() -> Self {
        Self {
            num_steps: 2048,
            num_envs: 4,
            gamma: 0.995,
            gae_lambda: 0.95,
            clip: 0.2,
            value_loss_coef: 0.5,
            entropy_coef: 0.0,
            max_grad_norm: 0.5,
            lr: 3e-4,
            adam_eps: 1e-5,
            lr_decay: true,
            total_iterations: None,
            epochs: 10,
            minibatches: 32,
            reward_clip: 10.0,
            eval_episodes: 1,
            eval_deterministic_reset: false,
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            device: "cpu".into(),
        }
    }
}

impl MopgConfig {
    /// Parses a TOML document (every field optional; unknown fields are errors) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, TrainerError> {
        let config: Self = toml::from_str(text).map_err(|e| TrainerError::ConfigFile { reason: e.to_string() })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value once, so training never meets a bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn check(
            ok: bool,
            field: &'static str,
            value: impl std::fmt::Display,
            reason: &'static str,
        ) -> Result<(), ConfigError> {
            if ok { Ok(()) } else { Err(ConfigError { field, value: value.to_string(), reason }) }
        }
        let pos = |v: f64| v.is_finite() && v > 0.0;
        check(self.num_steps >= 1, "num_steps", self.num_steps, "at least 1")?;
        check((1..=256).contains(&self.num_envs), "num_envs", self.num_envs, "1 to 256")?;
        check(self.gamma > 0.0 && self.gamma <= 1.0, "gamma", self.gamma, "in (0, 1]")?;
        check((0.0..=1.0).contains(&self.gae_lambda), "gae_lambda", self.gae_lambda, "in [0, 1]")?;
        check(pos(self.clip) && self.clip < 1.0, "clip", self.clip, "in (0, 1)")?;
        check(
            self.value_loss_coef.is_finite() && self.value_loss_coef >= 0.0,
            "value_loss_coef",
            self.value_loss_coef,
            "finite and ≥ 0",
        )?;
        check(self.entropy_coef.is_finite(), "entropy_coef", self.entropy_coef, "finite")?;
        check(pos(self.max_grad_norm), "max_grad_norm", self.max_grad_norm, "finite and > 0")?;
        check(pos(self.lr), "lr", self.lr, "finite and > 0")?;
        check(pos(self.adam_eps), "adam_eps", self.adam_eps, "finite and > 0")?;
        check(self.total_iterations != Some(0), "total_iterations", 0, "at least 1 when given")?;
        check(self.epochs >= 1, "epochs", self.epochs, "at least 1")?;
        let batch = self.num_steps * self.num_envs;
        check(
            self.minibatches >= 1 && self.minibatches <= batch,
            "minibatches",
            self.minibatches,
            "1 to num_steps × num_envs (each minibatch needs a sample)",
        )?;
        check(pos(self.reward_clip), "reward_clip", self.reward_clip, "finite and > 0")?;
        check(self.eval_episodes >= 1, "eval_episodes", self.eval_episodes, "at least 1")?;
        let widths_ok = |h: &[usize]| {
            h.len() < pgmorl_format::layout::MAX_LAYERS
                && h.iter().all(|&w| (1..=crate::policy::MAX_WIDTH).contains(&w))
        };
        for (field, hidden) in [("actor_hidden", &self.actor_hidden), ("critic_hidden", &self.critic_hidden)] {
            check(widths_ok(hidden), field, format!("{hidden:?}"), "up to 7 layers of 1 to 512")?;
        }
        check(parse_device(&self.device).is_some(), "device", &self.device, "cpu, cuda or cuda:N")?;
        Ok(())
    }

    /// The device of the PPO update, checked against what libtorch sees: a clear error where CUDA
    /// is asked for and there is none.
    pub fn torch_device(&self) -> Result<tch::Device, TrainerError> {
        let bad = |reason: String| TrainerError::Device { device: self.device.clone(), reason };
        let device = parse_device(&self.device).ok_or_else(|| bad("expected cpu, cuda or cuda:N".into()))?;
        if let tch::Device::Cuda(i) = device {
            let count = tch::Cuda::device_count();
            if !tch::Cuda::is_available() || count == 0 {
                return Err(bad(
                    "libtorch sees no CUDA device (a CPU-only PyTorch, no GPU, or CUDA_VISIBLE_DEVICES hides it); use --device cpu".into(),
                ));
            }
            if i as i64 >= count {
                return Err(bad(format!("libtorch sees {count} CUDA device(s), numbered from 0")));
            }
        }
        Ok(device)
    }

    /// A new policy for an environment with this configuration's network sizes.
    pub fn new_policy(&self, spec: &pgmorl_envs::EnvSpec, seed: u64) -> Result<Policy, TrainerError> {
        Policy::new(spec.obs_dim, spec.act_dim, spec.num_objectives, &self.actor_hidden, &self.critic_hidden, seed)
    }
}

/// A task (π, ω) of the paper: a policy to improve for a weight.
#[derive(Debug, Clone)]
pub struct Task {
    /// The policy; it carries its optimiser and normaliser state along.
    pub policy: Policy,
    /// The weight ω of the scalarisation ωᵀF.
    pub weight: Weight,
}

impl Task {
    /// Runs [`run`] on this task.
    pub fn run(
        &mut self,
        iterations: usize,
        config: &MopgConfig,
        seed: u64,
        make_env: &EnvMaker,
    ) -> Result<Report, TrainerError> {
        run(&mut self.policy, &self.weight, iterations, config, seed, make_env)
    }
}

/// What one PPO iteration did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationStats {
    /// Global iteration index (the policy's count before this iteration).
    pub iteration: u64,
    /// Learning rate used.
    pub lr: f64,
    /// Environment steps of the rollout.
    pub env_steps: usize,
    /// Seconds of sample collection.
    pub rollout_seconds: f64,
    /// Seconds of the PPO update (values, GAE and every epoch).
    pub update_seconds: f64,
    /// Env steps per second of the whole iteration (rollout + update).
    pub steps_per_second: f64,
    /// Mean raw objectives of the training episodes that ended during the rollout (stochastic
    /// actions), if any ended.
    pub episode_objectives: Option<Vec<f64>>,
    /// Mean value loss over the minibatches.
    pub value_loss: f64,
    /// Mean clipped-surrogate loss over the minibatches.
    pub action_loss: f64,
    /// Mean gradient norm before clipping.
    pub grad_norm: f64,
}

/// The outcome of [`run`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The weight trained for.
    pub weight: Vec<f32>,
    /// F(π) before the first iteration.
    pub objectives_before: Vec<f64>,
    /// F(π) after the last iteration.
    pub objectives_after: Vec<f64>,
    /// One entry per iteration.
    pub iterations: Vec<IterationStats>,
}

// Sub-streams of the user's seed.
const STREAM_ENV: u64 = 1;
const STREAM_ACTION: u64 = 2;
const STREAM_MINIBATCH: u64 = 3;
const STREAM_EVAL: u64 = 4;
const STREAM_TORCH: u64 = 5;

/// How rollouts compute the policy mean. Only the benchmark uses [`MeanBackend::Tch`], to measure
/// what the runtime MLP saves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeanBackend {
    /// `pgmorl_runtime::mlp::act` on the policy's record (the deployed code).
    Runtime,
    /// A single-observation tch forward per step.
    Tch,
}

/// Improves `policy` for `weight` with `iterations` MOPG iterations and reports F before and after.
///
/// Every random choice comes from `seed` and the policy's global iteration index, so the same seed
/// and the same starting policy give the same trained policy.
pub fn run(
    policy: &mut Policy,
    weight: &Weight,
    iterations: usize,
    config: &MopgConfig,
    seed: u64,
    make_env: &EnvMaker,
) -> Result<Report, TrainerError> {
    run_with_progress(policy, weight, iterations, config, seed, make_env, &mut |_, _| {})
}

/// [`run`], calling `progress(stats, i)` after the `i`-th iteration of this run.
pub fn run_with_progress(
    policy: &mut Policy,
    weight: &Weight,
    iterations: usize,
    config: &MopgConfig,
    seed: u64,
    make_env: &EnvMaker,
    progress: &mut dyn FnMut(&IterationStats, usize),
) -> Result<Report, TrainerError> {
    config.validate()?;
    check_dims(policy, weight, make_env()?.spec())?;
    // F before, with the normaliser as handed in (the rollout's first observations update it).
    let objectives_before =
        evaluate_counted(policy, make_env, config.eval_episodes, seed, config.eval_deterministic_reset)?.0;
    let mut i = 0;
    let stats = iterate(policy, weight, iterations, config, seed, None, make_env, &mut |s, _| {
        progress(s, i);
        i += 1;
        Ok(true)
    })?;
    let objectives_after = if stats.is_empty() {
        objectives_before.clone()
    } else {
        evaluate_counted(policy, make_env, config.eval_episodes, seed, config.eval_deterministic_reset)?.0
    };
    policy.meta_mut().objectives = Some(objectives_after.clone());
    Ok(Report { weight: weight.as_slice().to_vec(), objectives_before, objectives_after, iterations: stats })
}

/// The MOPG iterations of one task without any evaluation: `iterations` PPO iterations of `policy`
/// for `weight`, calling `after_iteration(stats, policy)` after each; the hook returns `Ok(false)`
/// to stop early (e.g. on Ctrl-C) or an error to abort.
///
/// The learning rate decays with the *schedule index* of each iteration: `schedule_start + i` when
/// given (PGMORL's global iteration, shared by every task of a generation), else the policy's own
/// iteration count. Every random choice comes from `seed` and the policy's iteration count.
#[allow(clippy::too_many_arguments)]
pub fn iterate(
    policy: &mut Policy,
    weight: &Weight,
    iterations: usize,
    config: &MopgConfig,
    seed: u64,
    schedule_start: Option<u64>,
    make_env: &EnvMaker,
    after_iteration: &mut dyn FnMut(&IterationStats, &Policy) -> Result<bool, TrainerError>,
) -> Result<Vec<IterationStats>, TrainerError> {
    let mut task = [GroupTask { policy, weight, iterations, seed, schedule_start }];
    let mut results = iterate_group(&mut task, config, make_env, &mut |_, s, p| after_iteration(s, p))?;
    results.pop().unwrap_or(Ok(Vec::new()))
}

/// One task of [`iterate_group`]: what [`iterate`] takes for one.
pub struct GroupTask<'a> {
    /// The policy to improve.
    pub policy: &'a mut Policy,
    /// Its weight ω.
    pub weight: &'a Weight,
    /// PPO iterations to run.
    pub iterations: usize,
    /// Seed of its random choices.
    pub seed: u64,
    /// Its learning-rate schedule index of the first iteration (see [`iterate`]).
    pub schedule_start: Option<u64>,
}

/// [`iterate`] for several tasks in lockstep on this thread: every iteration rolls each task out
/// in turn, then updates all of them in one stacked PPO update (one libtorch call per operation for
/// all of them). Each task's result is the one [`iterate`] gives it alone, bit for bit; a task
/// that fails, diverges or is stopped by the hook (`after_iteration(task, stats, policy)`) leaves
/// the group and the others go on. The outer error is the configuration's (every task's).
pub fn iterate_group(
    tasks: &mut [GroupTask<'_>],
    config: &MopgConfig,
    make_env: &EnvMaker,
    after_iteration: &mut dyn FnMut(usize, &IterationStats, &Policy) -> Result<bool, TrainerError>,
) -> Result<Vec<Result<Vec<IterationStats>, TrainerError>>, TrainerError> {
    config.validate()?;
    let device = config.torch_device()?;
    // One intra-op thread: determinism, and parallelism comes from running groups side by side.
    tch::set_num_threads(1);
    let n = tasks.len();
    let mut results: Vec<Option<Result<Vec<IterationStats>, TrainerError>>> = (0..n).map(|_| None).collect();
    let mut samplers: Vec<Option<Sampler>> = (0..n).map(|_| None).collect();
    let mut starts = vec![0u64; n];
    for (i, t) in tasks.iter_mut().enumerate() {
        if t.iterations == 0 {
            results[i] = Some(Ok(Vec::new()));
            continue;
        }
        let sampler = (|| {
            let envs = (0..config.num_envs).map(|_| make_env()).collect::<Result<Vec<_>, _>>()?;
            check_dims(t.policy, t.weight, envs[0].spec())?;
            Sampler::new(t.policy, envs, config, mix(t.seed, STREAM_ENV, t.policy.meta().iteration))
        })();
        match sampler {
            Ok(s) => samplers[i] = Some(s),
            Err(e) => results[i] = Some(Err(e)),
        }
        starts[i] = t.policy.meta().iteration;
    }
    let mut stats: Vec<Vec<IterationStats>> = (0..n).map(|_| Vec::new()).collect();
    loop {
        let mut rollouts = Vec::new();
        for (i, t) in tasks.iter_mut().enumerate() {
            let Some(sampler) = samplers[i].as_mut().filter(|_| results[i].is_none()) else { continue };
            let done = stats[i].len();
            let j = t.policy.meta().iteration;
            let lr = if !config.lr_decay {
                config.lr
            } else if let Some(total) = config.total_iterations {
                let k = t.schedule_start.map_or(j, |s| s + done as u64);
                config.lr * (1.0 - (k as f64 / total as f64).min(1.0))
            } else {
                config.lr * (1.0 - (j - starts[i]) as f64 / t.iterations as f64)
            };
            // Nothing here draws from torch's generator (every draw is the trainer's own `Rng`);
            // seeding it per iteration as the reference does keeps any future torch draw
            // reproducible too.
            tch::manual_seed(mix(t.seed, STREAM_TORCH, j) as i64);
            let t0 = Instant::now();
            let mut rng = Rng::derive(t.seed, STREAM_ACTION, j);
            match sampler.collect(t.policy, &mut rng, MeanBackend::Runtime) {
                Ok((batch, episode_objectives)) => rollouts.push(Rollout {
                    task: i,
                    iteration: j,
                    lr,
                    batch,
                    episode_objectives,
                    seconds: t0.elapsed().as_secs_f64(),
                }),
                Err(e) => results[i] = Some(Err(e)),
            }
        }
        if rollouts.is_empty() {
            break;
        }
        let t1 = Instant::now();
        let losses = {
            let mut members = Vec::with_capacity(rollouts.len());
            let mut rest = tasks.iter_mut().enumerate();
            for r in &rollouts {
                if let Some((_, t)) = rest.by_ref().find(|(i, _)| *i == r.task) {
                    members.push(UpdateMember {
                        policy: &mut *t.policy,
                        weight: t.weight,
                        batch: &r.batch,
                        lr: r.lr,
                        rng: Rng::derive(t.seed, STREAM_MINIBATCH, r.iteration),
                        iteration: r.iteration,
                    });
                }
            }
            update_together(&mut members, config, device)
        };
        // The stack's time, shared out evenly among its tasks.
        let update_seconds = t1.elapsed().as_secs_f64() / rollouts.len() as f64;
        for (r, result) in rollouts.into_iter().zip(losses) {
            let (i, t) = (r.task, &mut tasks[r.task]);
            let losses = match result {
                Ok(l) => l,
                Err(e) => {
                    results[i] = Some(Err(e));
                    continue;
                }
            };
            t.policy.meta_mut().iteration += 1;
            let env_steps = config.num_steps * config.num_envs;
            let s = IterationStats {
                iteration: r.iteration,
                lr: r.lr,
                env_steps,
                rollout_seconds: r.seconds,
                update_seconds,
                steps_per_second: env_steps as f64 / (r.seconds + update_seconds).max(1e-9),
                episode_objectives: r.episode_objectives,
                value_loss: losses.value_loss,
                action_loss: losses.action_loss,
                grad_norm: losses.grad_norm,
            };
            match after_iteration(i, &s, t.policy) {
                Ok(go_on) => {
                    stats[i].push(s);
                    if !go_on || stats[i].len() == t.iterations {
                        results[i] = Some(Ok(std::mem::take(&mut stats[i])));
                    }
                }
                Err(e) => results[i] = Some(Err(e)),
            }
        }
    }
    Ok(results.into_iter().map(|r| r.unwrap_or(Ok(Vec::new()))).collect())
}

/// One task's rollout of an iteration of [`iterate_group`], waiting for the stacked update.
struct Rollout {
    task: usize,
    iteration: u64,
    lr: f64,
    batch: Batch,
    episode_objectives: Option<Vec<f64>>,
    seconds: f64,
}

/// Runs every task for `iterations` iterations side by side, one thread each (tch at one intra-op
/// thread), task `i` with seed `seeds[i]`. The results equal running the tasks one after the other.
pub fn run_parallel(
    tasks: &mut [Task],
    iterations: usize,
    config: &MopgConfig,
    seeds: &[u64],
    make_env: &EnvMaker,
) -> Vec<Result<Report, TrainerError>> {
    if seeds.len() != tasks.len() {
        let err = || TrainerError::Mismatch { what: "seeds for the tasks", policy: tasks.len(), env: seeds.len() };
        return tasks.iter().map(|_| Err(err())).collect();
    }
    std::thread::scope(|scope| {
        let handles: Vec<_> = tasks
            .iter_mut()
            .zip(seeds)
            .map(|(task, &seed)| scope.spawn(move || task.run(iterations, config, seed, make_env)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|payload| std::panic::resume_unwind(payload))).collect()
    })
}

fn check_dims(policy: &Policy, weight: &Weight, spec: &pgmorl_envs::EnvSpec) -> Result<(), TrainerError> {
    let pairs = [
        ("observation dimension", policy.obs_dim(), spec.obs_dim),
        ("action dimension", policy.act_dim(), spec.act_dim),
        ("number of objectives", policy.num_objectives(), spec.num_objectives),
        ("weight components", weight.len(), spec.num_objectives),
    ];
    for (what, p, e) in pairs {
        if p != e {
            return Err(TrainerError::Mismatch { what, policy: p, env: e });
        }
    }
    Ok(())
}

/// F(π): the mean over `episodes` deterministic episodes (action = mean, via the runtime MLP with
/// the frozen observation normaliser) of the undiscounted sum of raw rewards. Episode seeds come
/// from `seed` alone, so F before and after a run are measured on the same episodes.
pub fn evaluate(policy: &Policy, make_env: &EnvMaker, episodes: usize, seed: u64) -> Result<Vec<f64>, TrainerError> {
    Ok(evaluate_counted(policy, make_env, episodes, seed, false)?.0)
}

/// [`evaluate`], also returning the number of environment steps the episodes took.
/// With `deterministic`, from the environment's deterministic reset (an error if it has none).
pub fn evaluate_counted(
    policy: &Policy,
    make_env: &EnvMaker,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<(Vec<f64>, u64), TrainerError> {
    let mut total: Vec<f64> = Vec::new();
    // One running sum over every step of every episode (the order every archived F(π) was made in).
    let steps = run_episodes(policy, make_env, episodes, seed, deterministic, |_, rewards| {
        total.resize(rewards.len(), 0.0);
        for (t, r) in total.iter_mut().zip(rewards) {
            *t += f64::from(*r);
        }
    })?;
    total.resize(policy.num_objectives(), 0.0);
    Ok((total.into_iter().map(|t| t / episodes.max(1) as f64).collect(), steps))
}

/// The returns of each of the `episodes` evaluation episodes of [`evaluate`] (same episodes, same
/// seeds), one vector of objectives per episode.
pub fn evaluate_each(
    policy: &Policy,
    make_env: &EnvMaker,
    episodes: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>, TrainerError> {
    let mut each = vec![vec![0.0f64; policy.num_objectives()]; episodes.max(1)];
    run_episodes(policy, make_env, episodes, seed, false, |ep, rewards| {
        for (t, r) in each[ep].iter_mut().zip(rewards) {
            *t += f64::from(*r);
        }
    })?;
    Ok(each)
}

/// Runs the deterministic evaluation episodes (policy mean through the runtime MLP, episode `ep`
/// reset with `eval_seed(seed, ep)`), handing every step's rewards to `on_step(ep, rewards)`;
/// returns the number of steps.
fn run_episodes(
    policy: &Policy,
    make_env: &EnvMaker,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    mut on_step: impl FnMut(usize, &[f32]),
) -> Result<u64, TrainerError> {
    let mut env = make_env()?;
    if deterministic && !env.set_deterministic_reset() {
        return Err(TrainerError::Config(crate::ConfigError {
            field: "eval_deterministic_reset",
            value: "true".into(),
            reason: "false: this environment has no deterministic reset (the planar robots have)",
        }));
    }
    let mut steps = 0u64;
    let spec = env.spec().clone();
    let record = policy.record()?;
    let shape = policy.shape(true);
    let mut scratch = Scratch::new();
    let mut action = vec![0.0; spec.act_dim];
    for ep in 0..episodes.max(1) {
        let mut obs = env.reset(eval_seed(seed, ep));
        // The horizon bounds the loop even for an environment that never reports the end.
        for _ in 0..spec.horizon.max(1) {
            pgmorl_runtime::mlp::act(&shape, &record, &obs, &mut action, &mut scratch)?;
            let step = env.step(&action)?;
            steps += 1;
            on_step(ep, &step.rewards);
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    Ok(steps)
}

/// The initial-state seed of evaluation episode `episode` for a run seeded with `seed`.
pub fn eval_seed(seed: u64, episode: usize) -> u64 {
    mix(seed, STREAM_EVAL, episode as u64)
}

/// One iteration's samples, flat, index `t · num_envs + e`.
struct Batch {
    steps: usize,
    envs: usize,
    /// Normalised observations, `(steps + 1) · envs` rows.
    obs: Vec<f32>,
    /// Sampled (unclipped) actions, `steps · envs` rows.
    actions: Vec<f32>,
    /// Normalised rewards, `steps · envs` rows of m.
    rewards: Vec<f32>,
    /// `masks[(t+1)·envs + e]` = 0 when the episode ended at step t.
    masks: Vec<f32>,
    /// `bad_masks[(t+1)·envs + e]` = 0 when it ended by truncation (time limit).
    bad_masks: Vec<f32>,
}

/// The environments of a run and what persists across its iterations (the reference keeps its
/// vectorised environments for a whole task).
struct Sampler {
    batch_env: BatchEnv,
    obs: Vec<Vec<f32>>,
    scaler: ReturnScaler,
    episode_sums: Vec<Vec<f64>>,
    num_steps: usize,
    m: usize,
}

impl Sampler {
    fn new(
        policy: &mut Policy,
        envs: Vec<Box<dyn MoEnv>>,
        config: &MopgConfig,
        seed: u64,
    ) -> Result<Self, TrainerError> {
        let n = envs.len();
        let m = policy.num_objectives();
        let mut batch_env = BatchEnv::from_envs(envs).ok_or(TrainerError::Mismatch {
            what: "environments of one batch must share a spec",
            policy: 1,
            env: 0,
        })?;
        let obs = batch_env.reset(seed);
        policy.meta_mut().obs_rms.update(&obs);
        Ok(Self {
            batch_env,
            obs,
            scaler: ReturnScaler::new(n, m, config.gamma, config.reward_clip),
            episode_sums: vec![vec![0.0; m]; n],
            num_steps: config.num_steps,
            m,
        })
    }

    /// Rolls out `num_steps` vector steps, updating the observation and return normalisers as it
    /// goes. Returns the batch and the mean raw objectives of the episodes that ended.
    fn collect(
        &mut self,
        policy: &mut Policy,
        rng: &mut Rng,
        backend: MeanBackend,
    ) -> Result<(Batch, Option<Vec<f64>>), TrainerError> {
        let (n, d, a, m, steps) = (self.obs.len(), policy.obs_dim(), policy.act_dim(), self.m, self.num_steps);
        let mut record = policy.record()?;
        let std = policy.std()?;
        let mut b = Batch {
            steps,
            envs: n,
            obs: Vec::with_capacity((steps + 1) * n * d),
            actions: Vec::with_capacity(steps * n * a),
            rewards: Vec::with_capacity(steps * n * m),
            masks: vec![1.0; (steps + 1) * n],
            bad_masks: vec![1.0; (steps + 1) * n],
        };
        let mut scratch = Scratch::new();
        let mut x = vec![0.0; d];
        let push_obs = |b: &mut Batch, record: &[f32], obs: &[Vec<f32>], x: &mut Vec<f32>| {
            for o in obs {
                normalise_obs(o, &record[..d], &record[d..2 * d], OBS_CLIP, x);
                b.obs.extend_from_slice(x);
            }
        };
        push_obs(&mut b, &record, &self.obs, &mut x);
        let mut actions = vec![0.0; n * a];
        let mut finished: Vec<Vec<f64>> = Vec::new();
        for t in 0..steps {
            {
                let shape = policy.shape(false);
                for (e, o) in self.obs.iter().enumerate() {
                    let out = &mut actions[e * a..(e + 1) * a];
                    match backend {
                        MeanBackend::Runtime => pgmorl_runtime::mlp::act(&shape, &record, o, out, &mut scratch)?,
                        MeanBackend::Tch => {
                            let xs = &b.obs[(t * n + e) * d..(t * n + e + 1) * d];
                            let mean = tch::no_grad(|| policy.mean_action(&Tensor::from_slice(xs).view([1, d as i64])));
                            mean.f_copy_data(out, a)?;
                        }
                    }
                    for (v, s) in out.iter_mut().zip(&std) {
                        *v += s * rng.normal() as f32;
                    }
                }
            }
            b.actions.extend_from_slice(&actions);
            let results = self.batch_env.step_autoreset(&actions)?;
            let mut rewards: Vec<Vec<f32>> = Vec::with_capacity(n);
            let mut done = vec![false; n];
            for (e, r) in results.into_iter().enumerate() {
                for (s, &v) in self.episode_sums[e].iter_mut().zip(&r.step.rewards) {
                    *s += f64::from(v);
                }
                done[e] = r.step.terminated || r.step.truncated;
                if done[e] {
                    b.masks[(t + 1) * n + e] = 0.0;
                    finished.push(std::mem::replace(&mut self.episode_sums[e], vec![0.0; m]));
                }
                if r.step.truncated {
                    b.bad_masks[(t + 1) * n + e] = 0.0;
                }
                rewards.push(r.step.rewards);
                self.obs[e] = r.reset_obs.unwrap_or(r.step.obs);
            }
            let meta = policy.meta_mut();
            self.scaler.step(&mut meta.ret_rms, &mut rewards, &done);
            for r in &rewards {
                b.rewards.extend_from_slice(r);
            }
            meta.obs_rms.update(&self.obs);
            // The record's statistics follow the normaliser; the parameters stay until the update.
            record[..d].copy_from_slice(&meta.obs_rms.mean_f32());
            record[d..2 * d].copy_from_slice(&meta.obs_rms.inv_std_f32());
            push_obs(&mut b, &record, &self.obs, &mut x);
        }
        let mean = (!finished.is_empty())
            .then(|| (0..m).map(|k| finished.iter().map(|f| f[k]).sum::<f64>() / finished.len() as f64).collect());
        Ok((b, mean))
    }
}

/// Means over the minibatches of one update.
#[derive(Debug, Default)]
struct Losses {
    value_loss: f64,
    action_loss: f64,
    grad_norm: f64,
}

/// Per-objective GAE with proper time limits (reference §3.2): at a truncation the accumulator is
/// zeroed, so the return there equals V(s). `values` has `(steps + 1) · envs` rows of m.
fn gae(b: &Batch, values: &[f32], m: usize, gamma: f64, lambda: f64) -> Vec<f32> {
    let (n, steps) = (b.envs, b.steps);
    let mut returns = vec![0.0f32; steps * n * m];
    for e in 0..n {
        for k in 0..m {
            let mut acc = 0.0f64;
            for t in (0..steps).rev() {
                let (i, next) = (t * n + e, (t + 1) * n + e);
                let mask = f64::from(b.masks[next]);
                let v = f64::from(values[i * m + k]);
                let delta = f64::from(b.rewards[i * m + k]) + gamma * f64::from(values[next * m + k]) * mask - v;
                acc = delta + gamma * lambda * mask * acc;
                acc *= f64::from(b.bad_masks[next]);
                returns[i * m + k] = (acc + v) as f32;
            }
        }
    }
    returns
}

/// `cpu`, `cuda` or `cuda:N`.
fn parse_device(text: &str) -> Option<tch::Device> {
    match text {
        "cpu" => Some(tch::Device::Cpu),
        "cuda" => Some(tch::Device::Cuda(0)),
        _ => text.strip_prefix("cuda:")?.parse::<usize>().ok().map(tch::Device::Cuda),
    }
}

/// One task's part in a PPO update of several tasks together ([`update_together`]).
struct UpdateMember<'a> {
    policy: &'a mut Policy,
    weight: &'a Weight,
    batch: &'a Batch,
    lr: f64,
    rng: Rng,
    iteration: u64,
}

/// The PPO update on one batch, on `device`; the policy is back on the CPU after it (rollouts read
/// its parameters there), whether the update succeeded or not.
#[allow(clippy::too_many_arguments)]
fn update(
    policy: &mut Policy,
    weight: &Weight,
    b: &Batch,
    config: &MopgConfig,
    lr: f64,
    rng: Rng,
    iteration: u64,
    device: tch::Device,
) -> Result<Losses, TrainerError> {
    let mut member = [UpdateMember { policy, weight, batch: b, lr, rng, iteration }];
    let mut results = update_together(&mut member, config, device);
    results.pop().unwrap_or(Err(TrainerError::Mismatch { what: "updates of one policy", policy: 1, env: 0 }))
}

/// The PPO update of every member's policy on its own batch, all of them in one [`PolicyStack`]:
/// each member's result is the one [`update`] gives it alone, bit for bit (the stack computes
/// every task's numbers with the same kernels), at a fraction of the cost per task. A member whose
/// loss or gradient turns non-finite gets its error; the others go on.
fn update_together(
    members: &mut [UpdateMember<'_>],
    config: &MopgConfig,
    device: tch::Device,
) -> Vec<Result<Losses, TrainerError>> {
    // Both moves are no-ops on the CPU (`Policy::to_device` returns when nothing moves).
    members.iter_mut().for_each(|m| m.policy.to_device(device));
    let results = update_together_on(members, config, device);
    members.iter_mut().for_each(|m| m.policy.to_device(tch::Device::Cpu));
    results
}

/// One member's samples as tensors, with its returns and advantages (computed alone: GAE and the
/// advantage normalisation are per task).
struct Prepared {
    obs: Tensor,
    actions: Tensor,
    returns: Tensor,
    old_values: Tensor,
    advantages: Tensor,
    old_log_probs: Tensor,
}

fn prepare(
    policy: &Policy,
    weight: &Weight,
    b: &Batch,
    config: &MopgConfig,
    device: tch::Device,
) -> Result<Prepared, TrainerError> {
    let (d, a, m) = (policy.obs_dim() as i64, policy.act_dim() as i64, policy.num_objectives());
    let total = b.steps * b.envs;
    let on = |t: Tensor| if device == tch::Device::Cpu { t } else { t.to_device(device) };
    let all_obs = on(Tensor::from_slice(&b.obs).view([-1, d]));
    let actions = on(Tensor::from_slice(&b.actions).view([-1, a]));
    let (values, old_log_probs) = tch::no_grad(|| {
        let v = policy.values(&all_obs);
        let obs = all_obs.narrow(0, 0, total as i64);
        let lp = policy.log_prob(&obs, &actions);
        (v, lp)
    });
    let values_flat = Vec::<f32>::try_from(&values.flatten(0, -1).to_device(tch::Device::Cpu))?;
    let returns = gae(b, &values_flat, m, config.gamma, config.gae_lambda);
    // A_ω = ωᵀ(R⊙σ) − ωᵀ(V⊙σ): back to raw scale per objective before scalarising (reference §0.2).
    let sigma = policy.meta().ret_rms.std();
    let w = weight.as_slice();
    let mut adv: Vec<f64> = (0..total)
        .map(|i| {
            (0..m).map(|k| f64::from(w[k]) * sigma[k] * f64::from(returns[i * m + k] - values_flat[i * m + k])).sum()
        })
        .collect();
    let mean = adv.iter().sum::<f64>() / total as f64;
    let var = adv.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (total.max(2) - 1) as f64;
    let std = var.sqrt();
    adv.iter_mut().for_each(|x| *x = (*x - mean) / (std + 1e-5));
    let adv_f32: Vec<f32> = adv.iter().map(|&x| x as f32).collect();
    Ok(Prepared {
        obs: all_obs.narrow(0, 0, total as i64),
        actions,
        returns: on(Tensor::from_slice(&returns).view([-1, m as i64])),
        old_values: values.narrow(0, 0, total as i64),
        advantages: on(Tensor::from_slice(&adv_f32)),
        old_log_probs,
    })
}

fn update_together_on(
    members: &mut [UpdateMember<'_>],
    config: &MopgConfig,
    device: tch::Device,
) -> Vec<Result<Losses, TrainerError>> {
    let total = members.first().map_or(0, |m| m.batch.steps * m.batch.envs);
    if let Some(m) = members.iter().find(|m| m.batch.steps * m.batch.envs != total) {
        let reason = format!("their batches differ ({} and {} samples)", total, m.batch.steps * m.batch.envs);
        let tasks = members.len();
        return members.iter().map(|_| Err(TrainerError::StackedUpdate { tasks, reason: reason.clone() })).collect();
    }
    let mut errors: Vec<Option<TrainerError>> = members.iter().map(|_| None).collect();
    let mut prepared = Vec::with_capacity(members.len());
    for (i, m) in members.iter().enumerate() {
        match prepare(m.policy, m.weight, m.batch, config, device) {
            Ok(p) => prepared.push((i, p)),
            Err(e) => errors[i] = Some(e),
        }
    }
    let mut losses: Vec<Losses> = members.iter().map(|_| Losses::default()).collect();
    if !prepared.is_empty() {
        let active: Vec<usize> = prepared.iter().map(|(i, _)| *i).collect();
        let stacked = {
            let policies: Vec<&Policy> = active.iter().map(|&i| &*members[i].policy).collect();
            PolicyStack::new(&policies, device)
        };
        let outcome = stacked.and_then(|mut stack| {
            epochs(&mut stack, members, &active, &prepared, config, total, &mut losses, &mut errors)?;
            for (k, &i) in active.iter().enumerate() {
                stack.write_back(k, members[i].policy);
            }
            Ok(())
        });
        if let Err(e) = outcome {
            // Not any one task's failure: every member of the stack gets it.
            let reason = e.to_string();
            for &i in &active {
                errors[i]
                    .get_or_insert_with(|| TrainerError::StackedUpdate { tasks: active.len(), reason: reason.clone() });
            }
        }
    }
    errors
        .into_iter()
        .zip(losses)
        .map(|(e, l)| match e {
            Some(e) => Err(e),
            None => Ok(l),
        })
        .collect()
}

/// The epochs of minibatches of a stacked update. Member `active[k]` is row `k` of the stack; each
/// shuffles its own samples with its own generator, exactly as it would alone.
#[allow(clippy::too_many_arguments)]
fn epochs(
    stack: &mut PolicyStack,
    members: &mut [UpdateMember<'_>],
    active: &[usize],
    prepared: &[(usize, Prepared)],
    config: &MopgConfig,
    total: usize,
    losses: &mut [Losses],
    errors: &mut [Option<TrainerError>],
) -> Result<(), TrainerError> {
    let k = active.len() as i64;
    // Every sample's columns side by side (observation, action, returns, old values, advantage, old
    // log-probability), so a minibatch is one gather however many tasks the stack holds.
    let columns: Vec<Tensor> = prepared
        .iter()
        .map(|(_, p)| {
            let (adv, logp) = (p.advantages.view([-1, 1]), p.old_log_probs.view([-1, 1]));
            Tensor::cat(&[&p.obs, &p.actions, &p.returns, &p.old_values, &adv, &logp], 1)
        })
        .collect();
    let samples = Tensor::cat(&columns, 0);
    let widths = [prepared[0].1.obs.size()[1], prepared[0].1.actions.size()[1], prepared[0].1.returns.size()[1]];
    let (d, a, m) = (widths[0], widths[1], widths[2]);
    let mb = total / config.minibatches;
    let clip = config.clip;
    let lrs: Vec<f64> = active.iter().map(|&i| members[i].lr).collect();
    let mut perms: Vec<Vec<i64>> = active.iter().map(|_| (0..total as i64).collect()).collect();
    let mut counts = vec![0usize; active.len()];
    let mut index = Vec::with_capacity(active.len() * mb);
    let device = samples.device();
    for _ in 0..config.epochs {
        for (perm, &i) in perms.iter_mut().zip(active) {
            members[i].rng.shuffle(perm);
        }
        for c in 0..total / mb.max(1) {
            index.clear();
            for (row, perm) in perms.iter().enumerate() {
                let offset = (row * total) as i64;
                index.extend(perm[c * mb..(c + 1) * mb].iter().map(|j| j + offset));
            }
            let idx = Tensor::from_slice(&index).to_device(device);
            let mbi = mb as i64;
            let batch = samples.index_select(0, &idx).view([k, mbi, -1]);
            let o = batch.narrow(2, 0, d);
            let act = batch.narrow(2, d, a);
            let ret = batch.narrow(2, d + a, m);
            let vo = batch.narrow(2, d + a + m, m);
            let ad = batch.select(2, d + a + 2 * m);
            let lpo = batch.select(2, d + a + 2 * m + 1);
            let ratio = (stack.log_prob(&o, &act) - lpo).exp();
            let surr1 = &ratio * &ad;
            let surr2 = ratio.clamp(1.0 - clip, 1.0 + clip) * &ad;
            let action_loss = -surr1.minimum(&surr2).mean_dim([1i64].as_slice(), false, Kind::Float);
            let v = stack.values(&o);
            let v_clipped = &vo + (&v - &vo).clamp(-clip, clip);
            let value_loss = (&v - &ret).square().maximum(&(v_clipped - &ret).square()).mean_dim(
                [1i64, 2].as_slice(),
                false,
                Kind::Float,
            ) * 0.5;
            let base = &value_loss * config.value_loss_coef + &action_loss;
            // Without a bonus the entropy term adds exact zeros (the reference's default).
            let loss = if config.entropy_coef == 0.0 { base } else { base - stack.entropy() * config.entropy_coef };
            let lv = Vec::<f32>::try_from(&value_loss.detach().to_device(tch::Device::Cpu))?;
            let la = Vec::<f32>::try_from(&action_loss.detach().to_device(tch::Device::Cpu))?;
            stack.zero_grad();
            // The sum's gradient is each task's own: no task's loss reaches another's parameters.
            loss.sum(Kind::Float).backward();
            let norms = stack.clip_grad_norm(config.max_grad_norm)?;
            stack.adam_step(&lrs, config.adam_eps);
            for (row, &i) in active.iter().enumerate() {
                if errors[i].is_some() {
                    continue;
                }
                let (lv, la, g) = (f64::from(lv[row]), f64::from(la[row]), norms[row]);
                let iteration = members[i].iteration;
                if !lv.is_finite() || !la.is_finite() {
                    errors[i] = Some(TrainerError::Diverged { iteration, what: "loss" });
                } else if !g.is_finite() {
                    errors[i] = Some(TrainerError::Diverged { iteration, what: "gradient norm" });
                } else {
                    losses[i].value_loss += lv;
                    losses[i].action_loss += la;
                    losses[i].grad_norm += g;
                    counts[row] += 1;
                }
            }
        }
    }
    stack.zero_grad();
    for (row, &i) in active.iter().enumerate() {
        let c = counts[row].max(1) as f64;
        let l = &mut losses[i];
        (l.value_loss, l.action_loss, l.grad_norm) = (l.value_loss / c, l.action_loss / c, l.grad_norm / c);
    }
    Ok(())
}

/// Env steps per second of sample collection alone with either way of computing the mean (for the
/// benchmark). Collects `config.num_steps × config.num_envs` steps from a fresh batch of
/// environments; the policy's normalisers move as in training.
pub fn rollout_speed(
    policy: &mut Policy,
    config: &MopgConfig,
    make_env: &EnvMaker,
    backend: MeanBackend,
    seed: u64,
) -> Result<f64, TrainerError> {
    config.validate()?;
    tch::set_num_threads(1);
    let envs = (0..config.num_envs).map(|_| make_env()).collect::<Result<Vec<_>, _>>()?;
    let mut sampler = Sampler::new(policy, envs, config, seed)?;
    let mut rng = Rng::new(seed);
    let t0 = Instant::now();
    sampler.collect(policy, &mut rng, backend)?;
    Ok((config.num_steps * config.num_envs) as f64 / t0.elapsed().as_secs_f64().max(1e-9))
}

/// The gradient of one PPO loss on a small batch from `make_env`, for tests: returns the global
/// gradient norm before clipping (finite when everything is healthy).
pub fn gradient_norm_of_one_update(
    policy: &mut Policy,
    weight: &Weight,
    config: &MopgConfig,
    make_env: &EnvMaker,
    seed: u64,
) -> Result<f64, TrainerError> {
    config.validate()?;
    let envs = (0..config.num_envs).map(|_| make_env()).collect::<Result<Vec<_>, _>>()?;
    check_dims(policy, weight, envs[0].spec())?;
    let mut sampler = Sampler::new(policy, envs, config, seed)?;
    let mut rng = Rng::new(seed);
    let (batch, _) = sampler.collect(policy, &mut rng, MeanBackend::Runtime)?;
    let one_epoch = MopgConfig { epochs: 1, ..config.clone() };
    let losses = update(policy, weight, &batch, &one_epoch, config.lr, rng, 0, config.torch_device()?)?;
    Ok(losses.grad_norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::PointMass;

    #[test]
    fn defaults_are_the_reference_table() {
        let c = MopgConfig::default();
        c.validate().unwrap();
        assert_eq!((c.num_steps, c.num_envs, c.epochs, c.minibatches), (2048, 4, 10, 32));
        assert_eq!(
            (c.gamma, c.gae_lambda, c.clip, c.lr, c.adam_eps, c.max_grad_norm),
            (0.995, 0.95, 0.2, 3e-4, 1e-5, 0.5)
        );
    }

    #[test]
    fn toml_overrides_and_bad_values_are_typed_errors() {
        let c = MopgConfig::from_toml("num_steps = 128\nlr = 1e-3\n").unwrap();
        assert_eq!((c.num_steps, c.lr, c.num_envs), (128, 1e-3, 4));
        match MopgConfig::from_toml("gamma = 1.5") {
            Err(TrainerError::Config(e)) => assert_eq!(e.field, "gamma"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(MopgConfig::from_toml("num_stepz = 3"), Err(TrainerError::ConfigFile { .. })));
        assert!(matches!(MopgConfig::from_toml("minibatches = 0"), Err(TrainerError::Config(_))));
    }

    #[test]
    fn gae_zeroes_at_truncation_and_cuts_at_termination() {
        // One env, 3 steps, m = 1; V = 1 everywhere, reward 1.
        let mut b = Batch {
            steps: 3,
            envs: 1,
            obs: vec![],
            actions: vec![],
            rewards: vec![1.0; 3],
            masks: vec![1.0; 4],
            bad_masks: vec![1.0; 4],
        };
        let values = vec![1.0f32; 4];
        // Truncated after step 1: return at step 1 equals V(s_1).
        b.masks[2] = 0.0;
        b.bad_masks[2] = 0.0;
        let r = gae(&b, &values, 1, 0.5, 1.0);
        assert_eq!(r[1], 1.0);
        // Terminated (not truncated) after step 1: return = reward only.
        b.bad_masks[2] = 1.0;
        let r = gae(&b, &values, 1, 0.5, 1.0);
        assert_eq!(r[1], 1.0);
        assert!((r[2] - 1.5).abs() < 1e-6); // 1 + 0.5·V(s_3)
        assert!((r[0] - (1.0 + 0.5 * 1.0)).abs() < 1e-6); // δ_0 + γλ δ_1 with δ_1 = 0
    }

    /// The PPO update of one policy written plainly with [`Policy`]'s own methods (the code before
    /// stacks): what a stack must reproduce for each of its tasks.
    #[allow(clippy::too_many_arguments)]
    fn reference_update(
        policy: &mut Policy,
        weight: &Weight,
        b: &Batch,
        config: &MopgConfig,
        lr: f64,
        rng: &mut Rng,
        iteration: u64,
        device: tch::Device,
    ) -> Result<Losses, TrainerError> {
        // Returns and advantages are per task in either code; the minibatch loop is what differs.
        let total = b.steps * b.envs;
        let on = |t: Tensor| if device == tch::Device::Cpu { t } else { t.to_device(device) };
        let Prepared {
            obs: obs_t,
            actions: act_t,
            returns: ret_t,
            old_values: v_old,
            advantages: adv_t,
            old_log_probs: old_logp,
        } = prepare(policy, weight, b, config, device)?;
        let mb = total / config.minibatches;
        let clip = config.clip;
        let mut perm: Vec<i64> = (0..total as i64).collect();
        let (mut sum_v, mut sum_a, mut sum_g, mut count) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..config.epochs {
            rng.shuffle(&mut perm);
            for chunk in perm.chunks_exact(mb) {
                let idx = on(Tensor::from_slice(chunk));
                let (o, act) = (obs_t.index_select(0, &idx), act_t.index_select(0, &idx));
                let (ret, vo, ad, lpo) = (
                    ret_t.index_select(0, &idx),
                    v_old.index_select(0, &idx),
                    adv_t.index_select(0, &idx),
                    old_logp.index_select(0, &idx),
                );
                let ratio = (policy.log_prob(&o, &act) - lpo).exp();
                let surr1 = &ratio * &ad;
                let surr2 = ratio.clamp(1.0 - clip, 1.0 + clip) * &ad;
                let action_loss = -surr1.minimum(&surr2).mean(Kind::Float);
                let v = policy.values(&o);
                let v_clipped = &vo + (&v - &vo).clamp(-clip, clip);
                let value_loss = (&v - &ret).square().maximum(&(v_clipped - &ret).square()).mean(Kind::Float) * 0.5;
                let loss = &value_loss * config.value_loss_coef + &action_loss - policy.entropy() * config.entropy_coef;
                let (lv, la) = (value_loss.double_value(&[]), action_loss.double_value(&[]));
                if !lv.is_finite() || !la.is_finite() {
                    return Err(TrainerError::Diverged { iteration, what: "loss" });
                }
                policy.zero_grad();
                loss.backward();
                let g = policy.clip_grad_norm(config.max_grad_norm);
                if !g.is_finite() {
                    return Err(TrainerError::Diverged { iteration, what: "gradient norm" });
                }
                policy.adam_step(lr, config.adam_eps);
                sum_v += lv;
                sum_a += la;
                sum_g += g;
                count += 1;
            }
        }
        policy.zero_grad();
        let c = count.max(1) as f64;
        Ok(Losses { value_loss: sum_v / c, action_loss: sum_a / c, grad_norm: sum_g / c })
    }

    fn samples(policy: &mut Policy, config: &MopgConfig, seed: u64) -> Batch {
        let envs = (0..config.num_envs).map(|_| PointMass::boxed()).collect::<Result<Vec<_>, _>>().unwrap();
        let mut sampler = Sampler::new(policy, envs, config, seed).unwrap();
        sampler.collect(policy, &mut Rng::new(seed), MeanBackend::Runtime).unwrap().0
    }

    fn bits(t: &[f32]) -> Vec<u32> {
        t.iter().map(|v| v.to_bits()).collect()
    }

    /// Three policies at different points of training (different Adam step counts, weights and
    /// learning rates) and their samples.
    fn three_tasks(config: &MopgConfig) -> (Vec<Policy>, [Weight; 3], [f64; 3], Vec<Batch>) {
        let spec = PointMass::boxed().unwrap().spec().clone();
        let mut policies: Vec<Policy> = (0..3).map(|i| config.new_policy(&spec, 10 + i).unwrap()).collect();
        // Give two of them some history, so their Adam moments and step counts differ.
        for (i, p) in policies.iter_mut().enumerate().skip(1) {
            let b = samples(p, config, 50 + i as u64);
            let w = Weight::new(&[0.5, 0.5]).unwrap();
            reference_update(p, &w, &b, config, 3e-4, &mut Rng::new(i as u64), 0, tch::Device::Cpu).unwrap();
        }
        let weights = [[1.0, 0.0], [0.3, 0.7], [0.5, 0.5]].map(|w| Weight::new(&w).unwrap());
        let batches = policies.iter_mut().enumerate().map(|(i, p)| samples(p, config, 7 + i as u64)).collect();
        (policies, weights, [3e-4, 2e-4, 1e-4], batches)
    }

    fn stacked(
        policies: &mut [Policy],
        weights: &[Weight],
        lrs: &[f64],
        batches: &[Batch],
        rows: std::ops::Range<usize>,
        config: &MopgConfig,
    ) -> Vec<Losses> {
        let mut members: Vec<UpdateMember<'_>> = policies[rows.clone()]
            .iter_mut()
            .zip(rows)
            .map(|(p, i)| UpdateMember {
                policy: p,
                weight: &weights[i],
                batch: &batches[i],
                lr: lrs[i],
                rng: Rng::new(100 + i as u64),
                iteration: 5,
            })
            .collect();
        update_together(&mut members, config, tch::Device::Cpu).into_iter().map(Result::unwrap).collect()
    }

    /// A task's update does not depend on the tasks that share its stack: three together give each
    /// exactly what a stack of one gives it (parameters, Adam state, losses).
    #[test]
    fn a_tasks_stacked_update_does_not_depend_on_its_neighbours() {
        let config = MopgConfig { num_steps: 64, num_envs: 2, minibatches: 4, epochs: 3, ..MopgConfig::default() };
        let (policies, weights, lrs, batches) = three_tasks(&config);
        let (mut alone, mut together) = (policies.clone(), policies);
        let expected: Vec<Losses> =
            (0..3).flat_map(|i| stacked(&mut alone, &weights, &lrs, &batches, i..i + 1, &config)).collect();
        let got = stacked(&mut together, &weights, &lrs, &batches, 0..3, &config);
        for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
            assert_eq!(
                (g.value_loss, g.action_loss, g.grad_norm),
                (e.value_loss, e.action_loss, e.grad_norm),
                "task {i}"
            );
            assert_eq!(bits(&together[i].flat_params().unwrap()), bits(&alone[i].flat_params().unwrap()), "task {i}");
            assert_eq!(together[i].meta().adam_step, alone[i].meta().adam_step);
        }
        // The Adam moments too: one more step from each gives the same parameters.
        let (mut t, mut a) = (together, alone);
        stacked(&mut t, &weights, &lrs, &batches, 0..3, &config);
        for i in 0..3 {
            stacked(&mut a, &weights, &lrs, &batches, i..i + 1, &config);
            assert_eq!(bits(&t[i].flat_params().unwrap()), bits(&a[i].flat_params().unwrap()), "task {i}, next step");
        }
    }

    /// The stacked update is the plain PPO update: batched products sum in another order, so the
    /// two agree to rounding, not bit for bit.
    #[test]
    fn a_stacked_update_is_the_plain_ppo_update() {
        let config = MopgConfig { num_steps: 64, num_envs: 2, minibatches: 4, epochs: 3, ..MopgConfig::default() };
        let (policies, weights, lrs, batches) = three_tasks(&config);
        let (mut plain, mut together) = (policies.clone(), policies);
        let got = stacked(&mut together, &weights, &lrs, &batches, 0..3, &config);
        for i in 0..3 {
            let mut rng = Rng::new(100 + i as u64);
            let e = reference_update(
                &mut plain[i],
                &weights[i],
                &batches[i],
                &config,
                lrs[i],
                &mut rng,
                5,
                tch::Device::Cpu,
            )
            .unwrap();
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 * (1.0 + b.abs());
            let g = &got[i];
            assert!(close(g.value_loss, e.value_loss) && close(g.action_loss, e.action_loss), "task {i}");
            assert!(close(g.grad_norm, e.grad_norm), "task {i}: {} against {}", g.grad_norm, e.grad_norm);
            let (p, q) = (together[i].flat_params().unwrap(), plain[i].flat_params().unwrap());
            let before = policies_before(i, &config);
            let moved: f32 = q.iter().zip(&before).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            let apart: f32 = p.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(moved > 1e-4, "task {i}: the update moved the parameters by {moved} only");
            assert!(apart <= 1e-3 * moved, "task {i}: stacked and plain differ by {apart}, the update moved {moved}");
            assert_eq!(together[i].meta().adam_step, plain[i].meta().adam_step);
        }
    }

    fn policies_before(i: usize, config: &MopgConfig) -> Vec<f32> {
        three_tasks(config).0[i].flat_params().unwrap()
    }

    /// A task that diverges inside a group leaves it with its error, and its NaNs reach no other
    /// task: the others end exactly as they would alone.
    #[test]
    fn a_diverging_task_leaves_its_group_and_the_others_are_untouched() {
        let config = MopgConfig { num_steps: 32, num_envs: 2, minibatches: 2, epochs: 2, ..MopgConfig::default() };
        let spec = PointMass::boxed().unwrap().spec().clone();
        let weight = Weight::new(&[0.6, 0.4]).unwrap();
        let mut policies: Vec<Policy> = (0..3).map(|i| config.new_policy(&spec, 30 + i).unwrap()).collect();
        // Task 1's return normaliser is poisoned: its rewards, returns and losses are NaN.
        policies[1].meta_mut().ret_rms.var = vec![f64::NAN; 2];
        let maker: &EnvMaker = &PointMass::boxed;
        let mut alone = policies.clone();
        let expected: Vec<_> = alone
            .iter_mut()
            .enumerate()
            .map(|(i, p)| iterate(p, &weight, 2, &config, 5 + i as u64, None, maker, &mut |_, _| Ok(true)))
            .collect();
        let mut tasks: Vec<GroupTask<'_>> = policies
            .iter_mut()
            .enumerate()
            .map(|(i, p)| GroupTask {
                policy: p,
                weight: &weight,
                iterations: 2,
                seed: 5 + i as u64,
                schedule_start: None,
            })
            .collect();
        let got = iterate_group(&mut tasks, &config, maker, &mut |_, _, _| Ok(true)).unwrap();
        drop(tasks);
        assert!(matches!(got[1], Err(TrainerError::Diverged { .. })), "{:?}", got[1]);
        assert!(matches!(expected[1], Err(TrainerError::Diverged { .. })));
        for i in [0, 2] {
            let (g, e) = (got[i].as_ref().unwrap(), expected[i].as_ref().unwrap());
            assert_eq!(g.len(), 2);
            let losses =
                |s: &[IterationStats]| s.iter().map(|s| (s.value_loss, s.action_loss, s.grad_norm)).collect::<Vec<_>>();
            assert_eq!(losses(g), losses(e), "task {i}");
            assert_eq!(bits(&policies[i].flat_params().unwrap()), bits(&alone[i].flat_params().unwrap()), "task {i}");
        }
    }
}
