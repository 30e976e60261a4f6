//! Stepping a batch of environments in parallel on rayon threads.
//!
//! Every environment owns its world and its seeds, so a batch's trajectories are bit-identical whatever
//! the number of threads (or whether it runs on a pool at all).

use rayon::prelude::*;

use crate::{EnvError, EnvSpec, MoEnv, Step, check_action, make};

/// One environment's result of [`BatchEnv::step_autoreset`].
#[derive(Debug, Clone, PartialEq)]
pub struct AutoStep {
    /// The step as the environment returned it (its `obs` is the last one of the finished episode).
    pub step: Step,
    /// When the episode ended (terminated or truncated): the first observation of the next episode,
    /// which has already been started.
    pub reset_obs: Option<Vec<f32>>,
}

/// N environments of the same kind, stepped together.
pub struct BatchEnv {
    envs: Vec<Box<dyn MoEnv>>,
    spec: EnvSpec,
    /// Base seed of the last [`BatchEnv::reset`].
    seed: u64,
    /// Episodes started per environment since that reset (for auto-reset seeds).
    episodes: Vec<u64>,
}

impl std::fmt::Debug for BatchEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchEnv").field("env", &self.spec.name).field("len", &self.envs.len()).finish()
    }
}

/// The seed of episode `episode` of environment `index` in a batch reset with `seed` (SplitMix64
/// finaliser over the three, so neighbouring environments get unrelated streams).
pub fn episode_seed(seed: u64, index: usize, episode: u64) -> u64 {
    let mut z = seed
        .wrapping_add((index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(episode.wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl BatchEnv {
    /// `n` environments built with [`make`]`(name)`, reset with seed 0.
    pub fn new(name: &str, n: usize) -> Result<Self, EnvError> {
        let envs = (0..n).map(|_| make(name)).collect::<Result<Vec<_>, _>>()?;
        Self::from_envs(envs).ok_or_else(|| EnvError::UnknownEnv { name: name.to_owned() })
    }

    /// A batch of already built environments; `None` when `envs` is empty or mixes kinds.
    pub fn from_envs(envs: Vec<Box<dyn MoEnv>>) -> Option<Self> {
        let spec = envs.first()?.spec().clone();
        if envs.iter().any(|e| e.spec() != &spec) {
            return None;
        }
        let n = envs.len();
        let mut batch = Self { envs, spec, seed: 0, episodes: vec![0; n] };
        batch.reset(0);
        Some(batch)
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never true for a constructed batch).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The common spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Resets every environment: environment `i` gets seed [`episode_seed`]`(seed, i, 0)`.
    pub fn reset(&mut self, seed: u64) -> Vec<Vec<f32>> {
        self.seed = seed;
        self.episodes.iter_mut().for_each(|e| *e = 0);
        self.envs.par_iter_mut().enumerate().map(|(i, e)| e.reset(episode_seed(seed, i, 0))).collect()
    }

    /// Validates a flat action batch (`len() × act_dim`, row per environment) before anything steps, so
    /// that an error leaves every environment untouched.
    fn check(&self, actions: &[f32]) -> Result<(), EnvError> {
        let act = self.spec.act_dim;
        if actions.len() != act * self.envs.len() {
            return Err(EnvError::ActionDim {
                env: self.spec.name,
                expected: act * self.envs.len(),
                got: actions.len(),
            });
        }
        for row in actions.chunks(act.max(1)) {
            check_action(&self.spec, row)?;
        }
        Ok(())
    }

    /// Steps every environment with its row of `actions` (flat, `len() × act_dim`), in parallel on the
    /// current rayon pool. Finished episodes are not reset.
    pub fn step(&mut self, actions: &[f32]) -> Result<Vec<Step>, EnvError> {
        self.check(actions)?;
        let act = self.spec.act_dim;
        self.envs.par_iter_mut().enumerate().map(|(i, e)| e.step(&actions[i * act..(i + 1) * act])).collect()
    }

    /// Like [`BatchEnv::step`], and starts a new episode in every environment whose episode ended; the
    /// new episode's seed is [`episode_seed`]`(seed, i, k)` for its k-th episode since the last reset.
    pub fn step_autoreset(&mut self, actions: &[f32]) -> Result<Vec<AutoStep>, EnvError> {
        self.check(actions)?;
        let act = self.spec.act_dim;
        let seed = self.seed;
        self.envs
            .par_iter_mut()
            .zip(self.episodes.par_iter_mut())
            .enumerate()
            .map(|(i, (e, episode))| {
                let step = e.step(&actions[i * act..(i + 1) * act])?;
                let reset_obs = (step.terminated || step.truncated).then(|| {
                    *episode += 1;
                    e.reset(episode_seed(seed, i, *episode))
                });
                Ok(AutoStep { step, reset_obs })
            })
            .collect()
    }
}
