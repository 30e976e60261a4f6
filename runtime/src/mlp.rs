//! The MLP evaluator over the parameter layout of FORMAT.md §7, and the whole observation → action
//! map of a policy (normalise, MLP, scale). The trainer's rollouts call exactly these functions.

use nalgebra::{SVector, SVectorView};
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
///
/// Each block of [`BLOCK`] output rows is stored input-major (FORMAT.md §7), so the kernel keeps the
/// block's eight sums in registers and loads each input once per block. Sums run over the inputs in
/// order, bias last, identically on every target.
fn dense(params: &[f32], n: usize, k: usize, x: &[f32], y: &mut [f32]) {
    let x = &x[..n];
    let (weights, bias) = params.split_at(n * k);
    let full = k / BLOCK;
    for ((w, b), out) in weights.chunks_exact(BLOCK * n).zip(bias.chunks_exact(BLOCK)).zip(y.chunks_exact_mut(BLOCK)) {
        kernel(BLOCK, w, x, b, out);
    }
    let start = full * BLOCK;
    if start < k {
        kernel(k - start, &weights[start * n..], x, &bias[start..k], &mut y[start..k]);
    }
}

// The kernel of `dense`: the assembly one on Arm cores with a VFP unit (same numbers, bit for bit; see
// `kernel_arm`), the portable one elsewhere.
#[cfg(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"))]
use crate::kernel_arm::block as kernel;
#[cfg(not(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf")))]
use portable_block as kernel;

/// `out = W·x + b` for one block of `rows` (1 to [`BLOCK`]) rows, with the portable kernel of that
/// width: each gets its width as a constant, so a partial last block is as tight as the full ones.
#[cfg_attr(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"), allow(dead_code))]
#[inline(always)]
fn portable_block(rows: usize, w: &[f32], x: &[f32], b: &[f32], out: &mut [f32]) {
    match rows {
        1 => block::<1>(w, x, b, out),
        2 => block::<2>(w, x, b, out),
        3 => block::<3>(w, x, b, out),
        4 => block::<4>(w, x, b, out),
        5 => block::<5>(w, x, b, out),
        6 => block::<6>(w, x, b, out),
        7 => block::<7>(w, x, b, out),
        _ => block::<BLOCK>(w, x, b, out),
    }
}

/// `out = W·x + b` for one block of `R` rows: `w` is `n` columns of `R` weights, one per input
/// (an R × n column-major matrix), accumulated column by column with nalgebra's `axpy` into `R`
/// sums that stay in registers.
#[cfg_attr(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"), allow(dead_code))]
#[inline(always)]
fn block<const R: usize>(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    let mut acc = SVector::<f32, R>::zeros();
    // Two inputs per iteration halves the loop overhead; the sum order is unchanged.
    let mut pairs = w.chunks_exact(2 * R);
    for (w2, x2) in (&mut pairs).zip(x.chunks_exact(2)) {
        acc.axpy(x2[0], &SVectorView::<f32, R>::from_slice(&w2[..R]), 1.0);
        acc.axpy(x2[1], &SVectorView::<f32, R>::from_slice(&w2[R..]), 1.0);
    }
    if let ([.., last], true) = (x, x.len() % 2 == 1) {
        acc.axpy(*last, &SVectorView::<f32, R>::from_slice(pairs.remainder()), 1.0);
    }
    for ((o, a), b) in out.iter_mut().zip(acc.iter()).zip(bias) {
        *o = a + b;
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
    output.copy_from_slice(run(arch, params, coords, input, bufs, term));
    Ok(())
}

/// The forward pass proper, on checked inputs; the outputs are left in one of `bufs`.
fn run<'b, const W: usize>(
    arch: &Architecture,
    params: &[&[f32]],
    coords: &[f32],
    input: &[f32],
    bufs: &'b mut [[f32; W]; 2],
    term: &mut [f32; W],
) -> &'b mut [f32] {
    let [a, b] = bufs;
    let (mut x, mut y): (&mut [f32; W], &mut [f32; W]) = (a, b);
    let mut offset = 0;
    for (l, ((n, k), layer)) in arch.shapes().zip(arch.layers()).enumerate() {
        let len = n * k + k;
        let src: &[f32] = if l == 0 { input } else { &x[..n] };
        dense(&params[0][offset..offset + len], n, k, src, &mut y[..k]);
        if coords[0] != 1.0 || params.len() > 1 {
            y[..k].iter_mut().for_each(|v| *v *= coords[0]);
            for (p, &c) in params[1..].iter().zip(&coords[1..]) {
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
    &mut x[..arch.output()]
}

fn check_len(got: usize, expected: usize, err: fn(usize, usize) -> Error) -> Result<(), Error> {
    if got == expected { Ok(()) } else { Err(err(expected, got)) }
}

/// `Σ coords[k] · records[k][i]`, always summed in this order, so the cached buffer and the streamed
/// evaluation compute identical normalisation statistics.
#[inline]
pub(crate) fn blend_value(records: &[&[f32]], coords: &[f32], i: usize) -> f32 {
    // Indexed rather than `zip(..).skip(1)`: on thumbv7em the iterator version calls `Zip::nth`
    // out of line for every element.
    let mut v = coords[0] * records[0][i];
    for k in 1..records.len().min(coords.len()) {
        v += coords[k] * records[k][i];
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
    // Record by record, so each pass is a tight loop; per element the sum is formed in the same
    // order as `blend_value`, so both modes see identical values.
    for (o, &r) in out.iter_mut().zip(records[0]) {
        *o = coords[0] * r;
    }
    for (record, &c) in records[1..].iter().zip(&coords[1..]) {
        for (o, &r) in out.iter_mut().zip(*record) {
            *o += c * r;
        }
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
    let Scratch { input, bufs, term } = scratch;
    let input = &mut input[..obs_dim];
    if let ([record], [c]) = (records, coords)
        && *c == 1.0
    {
        // One record at full weight (cached mode, or an anchor): its statistics as they are, which is
        // what `blend_value` gives bit for bit (1·v = v). Decided once, outside the loop: a test per
        // element costs the cached Ant `act` 300 instructions on the Cortex-M4F.
        normalise(obs, input, shape.obs_clip, |i| (record[i], record[obs_dim + i]))?;
    } else {
        normalise(obs, input, shape.obs_clip, |i| {
            (blend_value(records, coords, i), blend_value(records, coords, obs_dim + i))
        })?;
    }
    let mut params: [&[f32]; pgmorl_format::MAX_OBJECTIVES] = [&[]; pgmorl_format::MAX_OBJECTIVES];
    for (p, r) in params.iter_mut().zip(records) {
        *p = &r[2 * obs_dim..];
    }
    let out = run(arch, &params[..records.len()], coords, input, bufs, term);
    scale_action(shape, out);
    // Parameters that overflow for this observation give inf or NaN; such an action never reaches
    // the caller (FORMAT.md §10), whose buffer keeps its previous (safe) values.
    if let Some(index) = out.iter().position(|a| !a.is_finite()) {
        return Err(Error::NonFiniteAction { index });
    }
    action.copy_from_slice(out);
    Ok(())
}

/// `input = clamp((obs − mean) · inv_std, ±clip)` with `stats(i) = (mean, inv_std)` of observation `i`;
/// a non-finite observation is an error before anything is computed from it (`input` is scratch).
#[inline(always)]
fn normalise(obs: &[f32], input: &mut [f32], clip: f32, stats: impl Fn(usize) -> (f32, f32)) -> Result<(), Error> {
    for (i, (x, &o)) in input.iter_mut().zip(obs).enumerate() {
        if !o.is_finite() {
            return Err(Error::NonFiniteObservation { index: i });
        }
        let (mean, inv_std) = stats(i);
        // NaN only as ∞·0: `o − mean` overflowed where the feature is ignored (σ⁻¹ = 0), or a
        // blended σ⁻¹ overflowed where `o = mean`; either way the feature contributes 0.
        let v = (o - mean) * inv_std;
        *x = if v.is_nan() { 0.0 } else { v.clamp(-clip, clip) };
    }
    Ok(())
}

/// Maps MLP outputs in (about) `[-1, 1]` to `[low, high]`: `mid + y·half` with
/// `mid = 0.5·lo + 0.5·hi` and `half = 0.5·hi − 0.5·lo` (halved first, so that no finite bounds
/// overflow; the same values as `(lo + hi)/2` and `(hi − lo)/2` otherwise), exact for the usual
/// `[-1, 1]` bounds.
fn scale_action(shape: &PolicyShape<'_>, action: &mut [f32]) {
    for ((a, &lo), &hi) in action.iter_mut().zip(shape.action_low).zip(shape.action_high) {
        let y = if shape.action_clip { a.clamp(-1.0, 1.0) } else { *a };
        *a = (0.5 * lo + 0.5 * hi) + y * (0.5 * hi - 0.5 * lo);
    }
}
