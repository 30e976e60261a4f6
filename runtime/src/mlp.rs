//! The MLP evaluator over the parameter layout of FORMAT.md §7, and the whole observation → action
//! map of a policy (normalise, MLP, scale). The trainer's rollouts call exactly these functions.

use nalgebra::{Const, DVectorView, Dyn, MatrixView, SVector};
use pgmorl_format::layout::BLOCK;
use pgmorl_format::{Architecture, PolicyShape};

use crate::Error;
use crate::activation;

/// Working memory of a forward pass: four buffers of `W` floats. `W` must be at least the
/// observation dimension and every layer width ([`Architecture::max_width`]).
#[derive(Debug, Clone)]
pub struct Scratch<const W: usize> {
    input: [f32; W],
    bufs: [[f32; W]; 2],
    term: [f32; W],
}

impl<const W: usize> Scratch<W> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self { input: [0.0; W], bufs: [[0.0; W]; 2], term: [0.0; W] }
    }
    /// Bytes of RAM this scratch takes.
    pub const BYTES: usize = 4 * 4 * W;

    fn check(arch: &Architecture) -> Result<(), Error> {
        let needed = arch.max_width();
        if needed > W { Err(Error::Capacity { needed, capacity: W }) } else { Ok(()) }
    }
}

impl<const W: usize> Default for Scratch<W> {
    fn default() -> Self {
        Self::new()
    }
}

/// Pre-activation of one layer, `y = W·x + b`, for `params` = that layer's `n·k + k` values.
/// Each block of [`BLOCK`] output rows is an 8 × n column-major matrix (FORMAT.md §7), so nalgebra's
/// gemv runs over it in place: eight accumulators share each input load.
fn dense(params: &[f32], n: usize, k: usize, x: &[f32], y: &mut [f32]) {
    let x = DVectorView::from_slice(&x[..n], n);
    let (weights, bias) = params.split_at(n * k);
    let full = k / BLOCK;
    for (b, (block, out)) in weights.chunks_exact(BLOCK * n).zip(y.chunks_exact_mut(BLOCK)).enumerate() {
        let w = MatrixView::<f32, Const<BLOCK>, Dyn>::from_slice_generic(block, Const::<BLOCK>, Dyn(n));
        let mut acc = SVector::<f32, BLOCK>::zeros();
        acc.gemv(1.0, &w, &x, 0.0);
        for (j, o) in out.iter_mut().enumerate() {
            *o = acc[j] + bias[b * BLOCK + j];
        }
    }
    let r = k - full * BLOCK;
    if r > 0 {
        let start = full * BLOCK;
        let w = MatrixView::<f32, Dyn, Dyn>::from_slice_generic(&weights[start * n..], Dyn(r), Dyn(n));
        let out = &mut y[start..k];
        let mut acc = nalgebra::DVectorViewMut::from_slice(out, r);
        acc.gemv(1.0, &w, &x, 0.0);
        for (j, o) in out.iter_mut().enumerate() {
            *o += bias[start + j];
        }
    }
}

/// Evaluates the MLP: `output = f(params, input)`.
///
/// `params` holds `arch.param_count()` values in the layout of FORMAT.md §7; `input` and `output`
/// have the architecture's input and output widths.
///
/// ```
/// use pgmorl_format::Architecture;
/// use pgmorl_runtime::mlp::{forward, Scratch};
/// let arch = Architecture::tanh_mlp(2, &[3], 1).unwrap();
/// let params = vec![0.0; arch.param_count()];
/// let mut out = [1.0];
/// forward(&arch, &params, &[0.5, -0.5], &mut out, &mut Scratch::<8>::new()).unwrap();
/// assert_eq!(out, [0.0]);
/// ```
pub fn forward<const W: usize>(
    arch: &Architecture,
    params: &[f32],
    input: &[f32],
    output: &mut [f32],
    scratch: &mut Scratch<W>,
) -> Result<(), Error> {
    forward_blend(arch, &[params], &[1.0], input, output, scratch)
}

/// Evaluates the MLP whose parameters are `Σ coords[k] · params[k]` without forming them: each layer
/// is linear, so the blended layer's pre-activation is the same combination of every anchor layer's
/// pre-activation on the shared input. Each anchor's weights are read once, in place.
///
/// With a single anchor this is [`forward`]. `params` and `coords` have equal lengths (1 to 8).
pub fn forward_blend<const W: usize>(
    arch: &Architecture,
    params: &[&[f32]],
    coords: &[f32],
    input: &[f32],
    output: &mut [f32],
    scratch: &mut Scratch<W>,
) -> Result<(), Error> {
    Scratch::<W>::check(arch)?;
    check_len(input.len(), arch.input(), Error::InputDim)?;
    check_len(output.len(), arch.output(), Error::OutputDim)?;
    if params.is_empty() || params.len() != coords.len() {
        return Err(Error::BlendArity);
    }
    for p in params {
        check_len(p.len(), arch.param_count(), Error::ParamCount)?;
    }
    let Scratch { input: _, bufs, term } = scratch;
    run(arch, params, coords, input, output, bufs, term);
    Ok(())
}

/// The forward pass proper, on checked inputs.
fn run<const W: usize>(
    arch: &Architecture,
    params: &[&[f32]],
    coords: &[f32],
    input: &[f32],
    output: &mut [f32],
    bufs: &mut [[f32; W]; 2],
    term: &mut [f32; W],
) {
    let [a, b] = bufs;
    let (mut x, mut y): (&mut [f32; W], &mut [f32; W]) = (a, b);
    let mut offset = 0;
    for (l, ((n, k), layer)) in arch.shapes().zip(arch.layers()).enumerate() {
        let len = n * k + k;
        let src: &[f32] = if l == 0 { input } else { &x[..n] };
        dense(&params[0][offset..offset + len], n, k, src, &mut y[..k]);
        if coords[0] != 1.0 || params.len() > 1 {
            y[..k].iter_mut().for_each(|v| *v *= coords[0]);
            for (p, &c) in params.iter().zip(coords).skip(1) {
                dense(&p[offset..offset + len], n, k, src, &mut term[..k]);
                for (v, t) in y[..k].iter_mut().zip(&term[..k]) {
                    *v += c * *t;
                }
            }
        }
        activation::apply(layer.activation, &mut y[..k]);
        core::mem::swap(&mut x, &mut y);
        offset += len;
    }
    output.copy_from_slice(&x[..arch.output()]);
}

fn check_len(got: usize, expected: usize, err: fn(usize, usize) -> Error) -> Result<(), Error> {
    if got == expected { Ok(()) } else { Err(err(expected, got)) }
}

/// `Σ coords[k] · records[k][i]`, always summed in this order, so the cached buffer and the streamed
/// evaluation compute identical normalisation statistics.
#[inline]
pub(crate) fn blend_value(records: &[&[f32]], coords: &[f32], i: usize) -> f32 {
    let mut v = coords[0] * records[0][i];
    for (r, &c) in records.iter().zip(coords).skip(1) {
        v += c * r[i];
    }
    v
}

/// Blends whole records into `out` (cached mode).
pub(crate) fn blend_into(records: &[&[f32]], coords: &[f32], out: &mut [f32]) {
    if let ([record], [c]) = (records, coords)
        && *c == 1.0
    {
        // At an anchor the blended parameters are that anchor's, bit for bit.
        out.copy_from_slice(record);
        return;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = blend_value(records, coords, i);
    }
}

/// One policy step: normalise `obs` with the record's statistics, evaluate the MLP, scale to the
/// action bounds (FORMAT.md §10). `record` is an anchor's record (mean, inverse std, parameters).
///
/// ```
/// use pgmorl_format::{Architecture, PolicyShape};
/// use pgmorl_runtime::mlp::{act, Scratch};
/// let arch = Architecture::tanh_mlp(2, &[4], 1).unwrap();
/// let shape = PolicyShape { architecture: arch, obs_clip: 5.0, action_low: &[-2.0], action_high: &[2.0], action_clip: true };
/// let mut record = vec![0.0, 0.0, 1.0, 1.0]; // mean, inverse std
/// record.extend(vec![0.0; arch.param_count()]);
/// let mut action = [9.0];
/// act(&shape, &record, &[1.0, 2.0], &mut action, &mut Scratch::<8>::new()).unwrap();
/// assert_eq!(action, [0.0]);
/// ```
pub fn act<const W: usize>(
    shape: &PolicyShape<'_>,
    record: &[f32],
    obs: &[f32],
    action: &mut [f32],
    scratch: &mut Scratch<W>,
) -> Result<(), Error> {
    act_blend(shape, &[record], &[1.0], obs, action, scratch)
}

/// [`act`] for the policy whose record is `Σ coords[k] · records[k]` (streamed mode).
pub fn act_blend<const W: usize>(
    shape: &PolicyShape<'_>,
    records: &[&[f32]],
    coords: &[f32],
    obs: &[f32],
    action: &mut [f32],
    scratch: &mut Scratch<W>,
) -> Result<(), Error> {
    let arch = &shape.architecture;
    let obs_dim = arch.input();
    Scratch::<W>::check(arch)?;
    check_len(obs.len(), obs_dim, Error::InputDim)?;
    check_len(action.len(), arch.output(), Error::OutputDim)?;
    if records.is_empty() || records.len() != coords.len() || records.len() > pgmorl_format::MAX_OBJECTIVES {
        return Err(Error::BlendArity);
    }
    let record_len = 2 * obs_dim + arch.param_count();
    for r in records {
        check_len(r.len(), record_len, Error::ParamCount)?;
    }
    if let Some(index) = obs.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFiniteObservation { index });
    }
    let clip = shape.obs_clip;
    let Scratch { input, bufs, term } = scratch;
    for (i, (x, &o)) in input[..obs_dim].iter_mut().zip(obs).enumerate() {
        let mean = blend_value(records, coords, i);
        let inv_std = blend_value(records, coords, obs_dim + i);
        *x = ((o - mean) * inv_std).clamp(-clip, clip);
    }
    let mut params: [&[f32]; pgmorl_format::MAX_OBJECTIVES] = [&[]; pgmorl_format::MAX_OBJECTIVES];
    for (p, r) in params.iter_mut().zip(records) {
        *p = &r[2 * obs_dim..];
    }
    run(arch, &params[..records.len()], coords, &input[..obs_dim], action, bufs, term);
    scale_action(shape, action);
    Ok(())
}

/// Maps MLP outputs in (about) `[-1, 1]` to `[low, high]`: `mid + y·half`, exact for the usual
/// `[-1, 1]` bounds.
fn scale_action(shape: &PolicyShape<'_>, action: &mut [f32]) {
    for ((a, &lo), &hi) in action.iter_mut().zip(shape.action_low).zip(shape.action_high) {
        let y = if shape.action_clip { a.clamp(-1.0, 1.0) } else { *a };
        *a = 0.5 * (lo + hi) + y * (0.5 * (hi - lo));
    }
}
