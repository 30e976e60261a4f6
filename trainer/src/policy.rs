//! The policy π of a task: a Gaussian actor (MLP mean, state-independent log-std), a vector critic
//! with one output per objective, the running normalisers and the Adam state (DESIGN.md decision 4:
//! a policy carries its own state, and children inherit it).
//!
//! The networks live in `tch` tensors (f32) for the gradient update. Rollouts never call tch: they
//! evaluate [`Policy::record`] — the actor in the family file's layout — with the runtime's MLP.

use std::path::{Path, PathBuf};

use pgmorl_format::layout::pack_layer;
use pgmorl_format::{Architecture, PolicyShape};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::normalise::RunningMeanStd;
use crate::{Rng, TrainerError};

/// Widest observation or hidden layer the trainer's runtime scratch holds.
pub const MAX_WIDTH: usize = 512;

/// The runtime scratch the trainer evaluates policies with.
pub type Scratch = pgmorl_runtime::Scratch<MAX_WIDTH>;

/// Normalised observations are clipped to ±10 (reference §3.2, and the family file's `obs_clip`).
pub const OBS_CLIP: f32 = 10.0;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Where one parameter tensor lives inside the flat parameter vector.
#[derive(Debug, Clone)]
struct Slot {
    name: String,
    offset: usize,
    shape: Vec<i64>,
}

impl Slot {
    fn len(&self) -> usize {
        self.shape.iter().product::<i64>() as usize
    }
}

/// A `rows × cols` matrix (row-major) with orthonormal rows or columns, times `gain`: PyTorch's
/// `orthogonal_` (QR of a Gaussian matrix, sign-corrected), computed here by modified Gram–Schmidt
/// from the trainer's own generator so the initialisation depends on the seed alone.
fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut Rng) -> Vec<f32> {
    let (tall, short) = (rows.max(cols), rows.min(cols));
    // `a[c]` is column c of the tall matrix (length `tall`).
    let mut a: Vec<Vec<f64>> = (0..short).map(|_| (0..tall).map(|_| rng.normal()).collect()).collect();
    for c in 0..short {
        for p in 0..c {
            let dot: f64 = a[c].iter().zip(&a[p]).map(|(x, y)| x * y).sum();
            let (head, tail) = a.split_at_mut(c);
            tail[0].iter_mut().zip(&head[p]).for_each(|(x, y)| *x -= dot * y);
        }
        let norm = a[c].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
        a[c].iter_mut().for_each(|x| *x /= norm);
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Tall case (rows ≥ cols): column c of Q is column c of W; else W = Qᵀ.
            let v = if rows >= cols { a[c][r] } else { a[r][c] };
            out[r * cols + c] = (gain * v) as f32;
        }
    }
    out
}

/// Adam moments over the flat parameter vector, and the step count.
#[derive(Debug)]
struct Adam {
    m: Tensor,
    v: Tensor,
    step: u64,
}

/// Adam's β₁, β₂ (PyTorch defaults, as the reference code uses).
const BETAS: (f64, f64) = (0.9, 0.999);

/// What describes a policy besides its tensors: saved as `policy.json` beside `policy.safetensors`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// Format tag of the saved policy.
    pub format: String,
    /// Observation dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// Number of objectives m.
    pub num_objectives: usize,
    /// Actor hidden widths.
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths.
    pub critic_hidden: Vec<usize>,
    /// Observation normaliser.
    pub obs_rms: RunningMeanStd,
    /// Per-objective return normaliser.
    pub ret_rms: RunningMeanStd,
    /// Adam steps taken.
    pub adam_step: u64,
    /// PPO iterations this policy has been trained for (the global iteration index of the next).
    pub iteration: u64,
    /// The last evaluated objectives F(π), if any.
    pub objectives: Option<Vec<f64>>,
}

const FORMAT_TAG: &str = "pgmorl-policy-1";

/// A Gaussian policy with a vector critic, its normalisers and its optimiser state.
///
/// Every trainable parameter lives in one flat tch leaf tensor, and each layer is a view of it: the
/// optimiser and the gradient clip then cost a handful of tensor operations instead of a handful per
/// layer, which dominates the update's time at these network sizes.
#[derive(Debug)]
pub struct Policy {
    flat: Tensor,
    slots: Vec<Slot>,
    adam: Adam,
    meta: PolicyMeta,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
}

impl Policy {
    /// A freshly initialised policy: orthogonal weights (gain √2 for hidden layers and the critic
    /// head, 1 for the policy head), zero biases, log-std 0, fresh normalisers and Adam state.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        num_objectives: usize,
        actor_hidden: &[usize],
        critic_hidden: &[usize],
        seed: u64,
    ) -> Result<Self, TrainerError> {
        let mut rng = Rng::derive(seed, 0x1417, 0);
        let meta = PolicyMeta {
            format: FORMAT_TAG.into(),
            obs_dim,
            act_dim,
            num_objectives,
            actor_hidden: actor_hidden.to_vec(),
            critic_hidden: critic_hidden.to_vec(),
            obs_rms: RunningMeanStd::new(obs_dim),
            ret_rms: RunningMeanStd::new(num_objectives),
            adam_step: 0,
            iteration: 0,
            objectives: None,
        };
        check_shape(&meta)?;
        let sqrt2 = std::f64::consts::SQRT_2;
        let (mut slots, mut values) = (Vec::new(), Vec::new());
        add_mlp(&mut slots, &mut values, "actor", obs_dim, actor_hidden, act_dim, 1.0, &mut rng);
        add_slot(&mut slots, &mut values, "log_std".into(), vec![act_dim as i64], vec![0.0; act_dim]);
        add_mlp(&mut slots, &mut values, "critic", obs_dim, critic_hidden, num_objectives, sqrt2, &mut rng);
        Ok(Self::from_parts(meta, slots, &values, None))
    }

    /// Assembles a policy from its flat parameters (and Adam moments, zero when absent).
    fn from_parts(meta: PolicyMeta, slots: Vec<Slot>, values: &[f32], adam: Option<(&[f32], &[f32])>) -> Self {
        let flat = Tensor::from_slice(values).set_requires_grad(true);
        let (m, v) = match adam {
            Some((m, v)) => (Tensor::from_slice(m), Tensor::from_slice(v)),
            None => (flat.detach().zeros_like(), flat.detach().zeros_like()),
        };
        let act = meta.act_dim;
        let step = meta.adam_step;
        Self { flat, slots, adam: Adam { m, v, step }, meta, action_low: vec![-1.0; act], action_high: vec![1.0; act] }
    }

    /// A policy with the default 64-64 actor and critic for an environment spec.
    pub fn for_env(spec: &pgmorl_envs::EnvSpec, seed: u64) -> Result<Self, TrainerError> {
        Self::new(spec.obs_dim, spec.act_dim, spec.num_objectives, &[64, 64], &[64, 64], seed)
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.meta.obs_dim
    }
    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.meta.act_dim
    }
    /// Number of objectives.
    pub fn num_objectives(&self) -> usize {
        self.meta.num_objectives
    }
    /// Metadata and normalisers.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }
    /// Mutable normalisers and counters (the trainer updates them during rollouts).
    pub fn meta_mut(&mut self) -> &mut PolicyMeta {
        &mut self.meta
    }

    /// The actor as a family-file architecture: `obs → hidden (tanh)… → act (identity)`.
    pub fn architecture(&self) -> Architecture {
        let hidden: Vec<u16> = self.meta.actor_hidden.iter().map(|&w| w as u16).collect();
        // Widths were checked against MAX_WIDTH (≤ the format's 4096) at construction.
        Architecture::tanh_mlp(self.meta.obs_dim as u16, &hidden, self.meta.act_dim as u16)
            .unwrap_or_else(|_| unreachable!("shape checked in Policy::new"))
    }

    /// The observation → action map of the runtime for this policy: observation clip 10, actions in
    /// `[-1, 1]`. `action_clip` clips the mean to the bounds as the deployed file does; rollouts turn
    /// it off to sample around the unclipped mean (the environment clips the sampled action).
    pub fn shape(&self, action_clip: bool) -> PolicyShape<'_> {
        PolicyShape {
            architecture: self.architecture(),
            obs_clip: OBS_CLIP,
            action_low: &self.action_low,
            action_high: &self.action_high,
            action_clip,
        }
    }

    /// The view of parameter slot `i`.
    fn param(&self, i: usize) -> Tensor {
        let s = &self.slots[i];
        self.flat.narrow(0, s.offset as i64, s.len() as i64).view(s.shape.as_slice())
    }

    /// Slot indices: actor layers (weight, bias)…, log-std, critic layers (weight, bias)….
    fn actor_slots(&self) -> std::ops::Range<usize> {
        0..2 * (self.meta.actor_hidden.len() + 1)
    }
    fn log_std_slot(&self) -> usize {
        self.actor_slots().end
    }
    fn critic_slots(&self) -> std::ops::Range<usize> {
        self.log_std_slot() + 1..self.slots.len()
    }

    fn mlp(&self, slots: std::ops::Range<usize>, x: &Tensor) -> Tensor {
        let layers = slots.len() / 2;
        let mut h = x.shallow_clone();
        for l in 0..layers {
            let (w, b) = (self.param(slots.start + 2 * l), self.param(slots.start + 2 * l + 1));
            h = h.linear(&w, Some(&b));
            if l + 1 < layers {
                h = h.tanh();
            }
        }
        h
    }

    /// The actor's mean action for a batch of normalised observations `[B, obs_dim]` (tch).
    pub fn mean_action(&self, obs: &Tensor) -> Tensor {
        self.mlp(self.actor_slots(), obs)
    }

    /// The critic's value vector for normalised observations: `[B, m]` (tch).
    pub fn values(&self, obs: &Tensor) -> Tensor {
        self.mlp(self.critic_slots(), obs)
    }

    /// log π(a|s) of the diagonal Gaussian, summed over action components: `[B]` (tch).
    pub fn log_prob(&self, obs: &Tensor, actions: &Tensor) -> Tensor {
        let mean = self.mean_action(obs);
        let log_std = self.param(self.log_std_slot());
        let z = (actions - mean) / log_std.exp();
        (z.square() * -0.5 - &log_std - 0.5 * LN_2PI).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }

    /// Entropy of the Gaussian (state independent): Σ (½ ln 2πe + log σ) (tch scalar).
    pub fn entropy(&self) -> Tensor {
        (self.param(self.log_std_slot()) + 0.5 * (1.0 + LN_2PI)).sum(Kind::Float)
    }

    /// The action standard deviations exp(log σ), copied out of tch.
    pub fn std(&self) -> Result<Vec<f32>, TrainerError> {
        Ok(Vec::<f32>::try_from(&self.param(self.log_std_slot()).detach().exp())?)
    }

    /// The actor's parameters in the family file's layout (FORMAT.md §7).
    pub fn packed_params(&self) -> Result<Vec<f32>, TrainerError> {
        let arch = self.architecture();
        let flat = self.flat_params()?;
        let mut out = vec![0.0; arch.param_count()];
        for (l, (n, k)) in arch.shapes().enumerate() {
            let off = arch.layer_offset(l);
            let (w, b) = (&self.slots[2 * l], &self.slots[2 * l + 1]);
            let (w, b) = (&flat[w.offset..w.offset + w.len()], &flat[b.offset..b.offset + b.len()]);
            pack_layer(n, k, w, b, &mut out[off..off + n * k + k]);
        }
        Ok(out)
    }

    /// The policy's record in the family file's layout (FORMAT.md §6): observation mean, inverse
    /// standard deviation `1/sqrt(var + 1e-8)`, packed actor parameters.
    pub fn record(&self) -> Result<Vec<f32>, TrainerError> {
        let mut r = self.meta.obs_rms.mean_f32();
        r.extend(self.meta.obs_rms.inv_std_f32());
        r.extend(self.packed_params()?);
        Ok(r)
    }

    /// Every trainable parameter, flattened and concatenated (for comparisons and tests).
    pub fn flat_params(&self) -> Result<Vec<f32>, TrainerError> {
        Ok(Vec::<f32>::try_from(&self.flat.detach())?)
    }

    /// The critic's parameters only, flattened (to check that a weight change keeps the critic).
    pub fn flat_critic(&self) -> Result<Vec<f32>, TrainerError> {
        let start = self.slots[self.critic_slots().start].offset;
        Ok(self.flat_params()?[start..].to_vec())
    }

    /// Moves parameters and Adam moments to `device` (the PPO update's; everything else reads
    /// them on the CPU).
    pub fn to_device(&mut self, device: tch::Device) {
        if self.flat.device() == device {
            return;
        }
        self.flat = self.flat.detach().to_device(device).set_requires_grad(true);
        self.adam.m = self.adam.m.to_device(device);
        self.adam.v = self.adam.v.to_device(device);
    }

    /// Clears the gradient.
    pub fn zero_grad(&self) {
        self.flat.shallow_clone().zero_grad();
    }

    /// Global L2 norm of the gradient, and, when it exceeds `max_norm`, scales it down to it
    /// (PyTorch's `clip_grad_norm_`). Returns the norm before clipping.
    pub fn clip_grad_norm(&self, max_norm: f64) -> f64 {
        tch::no_grad(|| {
            let g = self.flat.grad();
            if !g.defined() {
                return 0.0;
            }
            let total = g.square().sum(Kind::Double).double_value(&[]).sqrt();
            let coef = max_norm / (total + 1e-6);
            if coef < 1.0 {
                let _ = g.shallow_clone().g_mul_scalar_(coef);
            }
            total
        })
    }

    /// One Adam step (PyTorch's update rule, bias-corrected) with learning rate `lr` and `eps`.
    pub fn adam_step(&mut self, lr: f64, eps: f64) {
        let (b1, b2) = BETAS;
        let g = self.flat.grad();
        if !g.defined() {
            return;
        }
        self.adam.step += 1;
        self.meta.adam_step = self.adam.step;
        let t = self.adam.step as i32;
        let (bc1, bc2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        tch::no_grad(|| {
            let _ = self.adam.m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
            let _ = self.adam.v.g_mul_scalar_(b2).g_add_(&(g.square() * (1.0 - b2)));
            let denom = self.adam.v.sqrt() / bc2.sqrt() + eps;
            let update = &self.adam.m / denom * (lr / bc1);
            let _ = self.flat.shallow_clone().g_sub_(&update);
        });
    }

    /// Saves the policy into `dir` (created if needed): `policy.safetensors` (every parameter tensor
    /// by name, and its Adam moments as `adam.m.NAME` and `adam.v.NAME`, exact f32) and `policy.json`
    /// (shapes, normalisers, counters, last objectives).
    pub fn save(&self, dir: &Path) -> Result<(), TrainerError> {
        std::fs::create_dir_all(dir).map_err(|e| TrainerError::io(dir, e))?;
        let mut tensors: Vec<(String, Tensor)> = Vec::new();
        for (prefix, whole) in [("", &self.flat.detach()), ("adam.m.", &self.adam.m), ("adam.v.", &self.adam.v)] {
            for s in &self.slots {
                let t = whole.narrow(0, s.offset as i64, s.len() as i64).view(s.shape.as_slice()).copy();
                tensors.push((format!("{prefix}{}", s.name), t));
            }
        }
        // Write to temporary names and rename, so a killed save never leaves a half-written policy.
        let (st, js) = (dir.join("policy.safetensors"), dir.join("policy.json"));
        let (st_tmp, js_tmp) = (dir.join("policy.safetensors.tmp"), dir.join("policy.json.tmp"));
        Tensor::write_safetensors(&tensors, &st_tmp)?;
        let json = serde_json::to_string_pretty(&self.meta)
            .map_err(|e| TrainerError::BadSave { path: js.clone(), reason: e.to_string() })?;
        std::fs::write(&js_tmp, json).map_err(|e| TrainerError::io(&js_tmp, e))?;
        std::fs::rename(&st_tmp, &st).map_err(|e| TrainerError::io(&st, e))?;
        std::fs::rename(&js_tmp, &js).map_err(|e| TrainerError::io(&js, e))?;
        Ok(())
    }

    /// Loads a policy saved by [`Policy::save`].
    pub fn load(dir: &Path) -> Result<Self, TrainerError> {
        let js = dir.join("policy.json");
        let text = std::fs::read_to_string(&js).map_err(|e| TrainerError::io(&js, e))?;
        let meta: PolicyMeta = serde_json::from_str(&text)
            .map_err(|e| TrainerError::BadSave { path: js.clone(), reason: e.to_string() })?;
        let bad = |path: &Path, reason: String| TrainerError::BadSave { path: path.to_path_buf(), reason };
        if meta.format != FORMAT_TAG {
            return Err(bad(&js, format!("format {:?}, expected {FORMAT_TAG:?}", meta.format)));
        }
        if meta.obs_rms.dim() != meta.obs_dim || meta.ret_rms.dim() != meta.num_objectives {
            return Err(bad(&js, "normaliser dimensions do not match the policy".into()));
        }
        // A fresh policy of the saved shape gives the slots; its values are then overwritten.
        let fresh =
            Self::new(meta.obs_dim, meta.act_dim, meta.num_objectives, &meta.actor_hidden, &meta.critic_hidden, 0)?;
        let st = dir.join("policy.safetensors");
        let mut stored: std::collections::HashMap<String, Tensor> =
            Tensor::read_safetensors(&st)?.into_iter().collect();
        let total = fresh.slots.last().map_or(0, |s| s.offset + s.len());
        let mut parts = [vec![0.0f32; total], vec![0.0f32; total], vec![0.0f32; total]];
        for (prefix, out) in ["", "adam.m.", "adam.v."].iter().zip(parts.iter_mut()) {
            for s in &fresh.slots {
                let name = format!("{prefix}{}", s.name);
                let t = stored.remove(&name).ok_or_else(|| bad(&st, format!("tensor {name} is missing")))?;
                if t.size() != s.shape || t.kind() != Kind::Float {
                    return Err(bad(&st, format!("tensor {name} has shape {:?}, expected {:?}", t.size(), s.shape)));
                }
                t.flatten(0, -1).f_copy_data(&mut out[s.offset..s.offset + s.len()], s.len())?;
            }
        }
        if parts.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad(&st, "non-finite parameter or Adam moment".into()));
        }
        let [values, m, v] = parts;
        Ok(Self::from_parts(meta, fresh.slots, &values, Some((&m, &v))))
    }

    /// The directory files a saved policy consists of.
    pub fn saved_files(dir: &Path) -> [PathBuf; 2] {
        [dir.join("policy.safetensors"), dir.join("policy.json")]
    }
}

/// Policies of one architecture stacked along a leading task axis, for a PPO update of several
/// tasks together (issue 10 item 8): the parameters are one `[K, n]` leaf tensor, each layer a
/// `[K, …]` view, and every matrix product a batched one. At these network sizes much of an update
/// is libtorch's cost per operation, and a stack pays it once for K tasks.
///
/// Every computation is per task (batched products slice by slice, reductions per row, the clip
/// and Adam per row), so a task's update does not depend on which other tasks share its stack:
/// `mopg`'s tests compare a stack of three with stacks of one, bit for bit. Against [`Policy`]'s
/// own methods the batched products sum in another order: equal to rounding (also tested).
#[derive(Debug)]
pub(crate) struct PolicyStack {
    flat: Tensor,
    m: Tensor,
    v: Tensor,
    steps: Vec<u64>,
    slots: Vec<Slot>,
    actor_layers: usize,
}

impl PolicyStack {
    /// Stacks `policies` (one architecture) on `device`.
    pub(crate) fn new(policies: &[&Policy], device: tch::Device) -> Result<Self, TrainerError> {
        let first = policies.first().ok_or(TrainerError::Mismatch { what: "policies to stack", policy: 0, env: 1 })?;
        for p in policies {
            let same = p.slots.len() == first.slots.len()
                && p.slots.iter().zip(&first.slots).all(|(a, b)| a.offset == b.offset && a.shape == b.shape);
            if !same {
                return Err(TrainerError::Mismatch {
                    what: "parameters of policies updated together (one architecture)",
                    policy: p.flat.numel(),
                    env: first.flat.numel(),
                });
            }
        }
        let stack = |f: &dyn Fn(&Policy) -> Tensor| {
            let rows: Vec<Tensor> = policies.iter().map(|p| f(p)).collect();
            Tensor::stack(&rows, 0).to_device(device)
        };
        Ok(Self {
            flat: stack(&|p| p.flat.detach()).set_requires_grad(true),
            m: stack(&|p| p.adam.m.shallow_clone()),
            v: stack(&|p| p.adam.v.shallow_clone()),
            steps: policies.iter().map(|p| p.adam.step).collect(),
            slots: first.slots.clone(),
            actor_layers: first.meta.actor_hidden.len() + 1,
        })
    }

    /// Number of policies K.
    pub(crate) fn len(&self) -> usize {
        self.steps.len()
    }

    /// Slot `i` as a `[K, shape…]` view; a bias as `[K, 1, out]`, to broadcast over a batch.
    fn param(&self, i: usize) -> Tensor {
        let s = &self.slots[i];
        let k = self.len() as i64;
        let mut shape = vec![k];
        if s.shape.len() == 1 {
            shape.push(1);
        }
        shape.extend(&s.shape);
        self.flat.narrow(1, s.offset as i64, s.len() as i64).view(shape.as_slice())
    }

    fn mlp(&self, first_slot: usize, layers: usize, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for l in 0..layers {
            let (w, b) = (self.param(first_slot + 2 * l), self.param(first_slot + 2 * l + 1));
            h = b.baddbmm(&h, &w.transpose(1, 2), 1.0, 1.0);
            if l + 1 < layers {
                h = h.tanh();
            }
        }
        h
    }

    fn log_std(&self) -> Tensor {
        self.param(2 * self.actor_layers)
    }

    /// Critic values `[K, B, m]` of normalised observations `[K, B, obs_dim]`.
    pub(crate) fn values(&self, obs: &Tensor) -> Tensor {
        let critic = 2 * self.actor_layers + 1;
        self.mlp(critic, (self.slots.len() - critic) / 2, obs)
    }

    /// log π(a|s) `[K, B]`, as [`Policy::log_prob`] per task.
    pub(crate) fn log_prob(&self, obs: &Tensor, actions: &Tensor) -> Tensor {
        let mean = self.mlp(0, self.actor_layers, obs);
        let log_std = self.log_std();
        let z = (actions - mean) / log_std.exp();
        (z.square() * -0.5 - &log_std - 0.5 * LN_2PI).sum_dim_intlist([2i64].as_slice(), false, Kind::Float)
    }

    /// The Gaussians' entropies `[K]`, as [`Policy::entropy`] per task.
    pub(crate) fn entropy(&self) -> Tensor {
        (self.log_std() + 0.5 * (1.0 + LN_2PI)).sum_dim_intlist([1i64, 2].as_slice(), false, Kind::Float)
    }

    /// Clears the gradient.
    pub(crate) fn zero_grad(&self) {
        self.flat.shallow_clone().zero_grad();
    }

    /// [`Policy::clip_grad_norm`] for each task: returns each task's norm before clipping.
    pub(crate) fn clip_grad_norm(&self, max_norm: f64) -> Result<Vec<f64>, tch::TchError> {
        tch::no_grad(|| {
            let g = self.flat.grad();
            if !g.defined() {
                return Ok(vec![0.0; self.len()]);
            }
            let sums = g.square().f_sum_dim_intlist([1i64].as_slice(), false, Kind::Double)?;
            let norms: Vec<f64> =
                Vec::<f64>::try_from(&sums.to_device(tch::Device::Cpu))?.iter().map(|s| s.sqrt()).collect();
            let coefs: Vec<f32> = norms.iter().map(|n| (max_norm / (n + 1e-6)).min(1.0) as f32).collect();
            if coefs.iter().any(|&c| c < 1.0) {
                // Rows that need no clip are multiplied by exactly 1.
                let column = Tensor::from_slice(&coefs).view([-1, 1]).to_device(g.device());
                let _ = g.shallow_clone().g_mul_(&column);
            }
            Ok(norms)
        })
    }

    /// [`Policy::adam_step`] for each task, task `k` with learning rate `lrs[k]`.
    pub(crate) fn adam_step(&mut self, lrs: &[f64], eps: f64) {
        let (b1, b2) = BETAS;
        let g = self.flat.grad();
        if !g.defined() {
            return;
        }
        let k = self.len() as i64;
        let device = self.flat.device();
        // Per-task scalars (each task's own step count and learning rate) as [K, 1] columns.
        let (mut inv_sqrt_bc2, mut step_size) = (Vec::with_capacity(lrs.len()), Vec::with_capacity(lrs.len()));
        for (step, lr) in self.steps.iter_mut().zip(lrs) {
            *step += 1;
            let t = *step as i32;
            let (bc1, bc2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
            inv_sqrt_bc2.push(1.0f32 / bc2.sqrt() as f32);
            step_size.push((lr / bc1) as f32);
        }
        let column = |v: &[f32]| Tensor::from_slice(v).view([k, 1]).to_device(device);
        let (inv_sqrt_bc2, step_size) = (column(&inv_sqrt_bc2), column(&step_size));
        tch::no_grad(|| {
            let _ = self.m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
            let _ = self.v.g_mul_scalar_(b2).g_add_(&(g.square() * (1.0 - b2)));
            let denom = self.v.sqrt() * inv_sqrt_bc2 + eps;
            let update = &self.m / denom * step_size;
            let _ = self.flat.shallow_clone().g_sub_(&update);
        });
    }

    /// Writes task `k`'s parameters, Adam moments and step count back into `policy` (on the CPU).
    pub(crate) fn write_back(&self, k: usize, policy: &mut Policy) {
        let row = |t: &Tensor| t.detach().select(0, k as i64).to_device(tch::Device::Cpu).copy();
        policy.flat = row(&self.flat).set_requires_grad(true);
        policy.adam = Adam { m: row(&self.m), v: row(&self.v), step: self.steps[k] };
        policy.meta.adam_step = self.steps[k];
    }
}

impl Clone for Policy {
    /// A deep copy: parameters, Adam state and normalisers are duplicated, nothing is shared.
    fn clone(&self) -> Self {
        Self {
            flat: self.flat.detach().copy().set_requires_grad(true),
            slots: self.slots.clone(),
            adam: Adam { m: self.adam.m.copy(), v: self.adam.v.copy(), step: self.adam.step },
            meta: self.meta.clone(),
            action_low: self.action_low.clone(),
            action_high: self.action_high.clone(),
        }
    }
}

fn add_slot(slots: &mut Vec<Slot>, values: &mut Vec<f32>, name: String, shape: Vec<i64>, data: Vec<f32>) {
    slots.push(Slot { name, offset: values.len(), shape });
    values.extend(data);
}

/// Appends a tanh MLP's layers (orthogonal weights, gain √2 except `head_gain` for the last; zero
/// biases) as slots `PREFIX.i.weight`, `PREFIX.i.bias`.
#[allow(clippy::too_many_arguments)]
fn add_mlp(
    slots: &mut Vec<Slot>,
    values: &mut Vec<f32>,
    prefix: &str,
    input: usize,
    hidden: &[usize],
    out: usize,
    head_gain: f64,
    rng: &mut Rng,
) {
    let mut n = input;
    for (i, &k) in hidden.iter().chain([&out]).enumerate() {
        let gain = if i == hidden.len() { head_gain } else { std::f64::consts::SQRT_2 };
        add_slot(slots, values, format!("{prefix}.{i}.weight"), vec![k as i64, n as i64], orthogonal(k, n, gain, rng));
        add_slot(slots, values, format!("{prefix}.{i}.bias"), vec![k as i64], vec![0.0; k]);
        n = k;
    }
}

fn check_shape(meta: &PolicyMeta) -> Result<(), TrainerError> {
    let too_wide = |what, got| TrainerError::Mismatch { what, policy: got, env: MAX_WIDTH };
    let max_layers = pgmorl_format::layout::MAX_LAYERS;
    if meta.obs_dim == 0 || meta.obs_dim > MAX_WIDTH {
        return Err(too_wide("observation dimension (1 to the trainer's maximum width)", meta.obs_dim));
    }
    if meta.act_dim == 0 || meta.act_dim > MAX_WIDTH {
        return Err(too_wide("action dimension (1 to the trainer's maximum width)", meta.act_dim));
    }
    for &w in meta.actor_hidden.iter().chain(&meta.critic_hidden) {
        if w == 0 || w > MAX_WIDTH {
            return Err(too_wide("hidden width (1 to the trainer's maximum width)", w));
        }
    }
    if meta.actor_hidden.len() + 1 > max_layers {
        return Err(TrainerError::Mismatch {
            what: "actor layers (at most the format's maximum)",
            policy: meta.actor_hidden.len() + 1,
            env: max_layers,
        });
    }
    if !(pgmorl_format::MIN_OBJECTIVES..=pgmorl_format::MAX_OBJECTIVES).contains(&meta.num_objectives) {
        return Err(TrainerError::Mismatch {
            what: "number of objectives (2 to 8)",
            policy: meta.num_objectives,
            env: pgmorl_format::MAX_OBJECTIVES,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::normalise::normalise_obs;

    fn policy() -> Policy {
        let mut p = Policy::new(5, 3, 2, &[16, 9], &[8], 7).unwrap();
        // Non-trivial normaliser, so the record's statistics matter.
        p.meta.obs_rms.update(&[vec![1.0, -2.0, 0.5, 3.0, 0.0], vec![2.0, 0.0, -0.5, 1.0, 4.0]]);
        p
    }

    #[test]
    fn orthogonal_rows_or_columns_are_orthonormal() {
        let mut rng = Rng::new(3);
        for (r, c) in [(4, 7), (7, 4), (5, 5)] {
            let w = orthogonal(r, c, 1.0, &mut rng);
            let (tall, short) = (r.max(c), r.min(c));
            for i in 0..short {
                for j in 0..short {
                    let dot: f64 = (0..tall)
                        .map(|t| {
                            let at = |s: usize| if r >= c { w[t * c + s] } else { w[s * c + t] };
                            f64::from(at(i)) * f64::from(at(j))
                        })
                        .sum();
                    let expect = if i == j { 1.0 } else { 0.0 };
                    assert!((dot - expect).abs() < 1e-5, "{r}x{c} ({i},{j}) {dot}");
                }
            }
        }
    }

    #[test]
    fn runtime_mlp_on_the_record_equals_the_tch_forward() {
        let p = policy();
        let record = p.record().unwrap();
        let (mean, inv_std) = (p.meta.obs_rms.mean_f32(), p.meta.obs_rms.inv_std_f32());
        let mut scratch = Scratch::new();
        let mut rng = Rng::new(11);
        for _ in 0..50 {
            let obs: Vec<f32> = (0..5).map(|_| (3.0 * rng.normal()) as f32).collect();
            let mut x = vec![0.0; 5];
            normalise_obs(&obs, &mean, &inv_std, OBS_CLIP, &mut x);
            let t = p.mean_action(&Tensor::from_slice(&x).view([1, 5]));
            let tch_mean = Vec::<f32>::try_from(&t.detach().flatten(0, -1)).unwrap();
            for clip in [false, true] {
                let mut a = vec![0.0; 3];
                pgmorl_runtime::mlp::act(&p.shape(clip), &record, &obs, &mut a, &mut scratch).unwrap();
                for (r, t) in a.iter().zip(&tch_mean) {
                    let t = if clip { t.clamp(-1.0, 1.0) } else { *t };
                    assert!((r - t).abs() < 1e-5, "runtime {r} vs tch {t}");
                }
            }
        }
    }

    #[test]
    fn save_load_round_trips_exactly() {
        let mut p = policy();
        // Take an Adam step so the moments are non-zero.
        let x = Tensor::from_slice(&[0.1f32, 0.2, 0.3, 0.4, 0.5]).view([1, 5]);
        let loss = p.values(&x).sum(Kind::Float) + p.mean_action(&x).sum(Kind::Float);
        loss.backward();
        p.adam_step(1e-3, 1e-5);
        p.meta.objectives = Some(vec![1.5, 0.25]);
        let dir = std::env::temp_dir().join(format!("pgmorl-policy-test-{}", std::process::id()));
        p.save(&dir).unwrap();
        let q = Policy::load(&dir).unwrap();
        assert_eq!(p.flat_params().unwrap(), q.flat_params().unwrap());
        assert_eq!(p.meta, q.meta);
        for (a, b) in [(&p.adam.m, &q.adam.m), (&p.adam.v, &q.adam.v)] {
            assert_eq!(Vec::<f32>::try_from(a).unwrap(), Vec::<f32>::try_from(b).unwrap());
            assert!(Vec::<f32>::try_from(a).unwrap().iter().any(|&x| x != 0.0));
        }
        assert_eq!(q.adam.step, 1);
        assert_eq!(p.record().unwrap(), q.record().unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn clone_is_deep() {
        let p = policy();
        let mut q = p.clone();
        let x = Tensor::from_slice(&[0.1f32, 0.2, 0.3, 0.4, 0.5]).view([1, 5]);
        q.mean_action(&x).sum(Kind::Float).backward();
        q.adam_step(1e-2, 1e-5);
        assert_ne!(p.flat_params().unwrap(), q.flat_params().unwrap());
    }
}
