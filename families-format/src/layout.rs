//! The one parameter layout of an MLP policy (FORMAT.md §7). The trainer writes it, the runtime reads it.
//!
//! A layer with `n` inputs and `k` outputs stores its weights in *blocks of [`BLOCK`] output rows*: block
//! `b` covers rows `BLOCK·b .. min(BLOCK·b + BLOCK, k)`, of width `r`, and holds `W[row][i]` for
//! `i in 0..n`, then for each row of the block: `block[i·r + j] = W[BLOCK·b + j][i]`. The `k` biases follow
//! the layer's weights. Layers follow each other. Eight rows share each load of an input, which is what
//! makes the Cortex-M4F kernel fast (see `../shared/reference/embedded.md` §1.5).

/// Output rows per weight block.
pub const BLOCK: usize = 8;

/// Most layers (hidden + output) a file may declare.
pub const MAX_LAYERS: usize = 8;

/// Largest observation dimension, action dimension or layer width.
pub const MAX_WIDTH: usize = 4096;

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Activation {
    /// `y = x`.
    Identity = 0,
    /// `y = tanh(x)`.
    Tanh = 1,
    /// `y = max(x, 0)`.
    Relu = 2,
}

impl Activation {
    /// Decodes the one-byte code of FORMAT.md §5.2.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Identity),
            1 => Some(Self::Tanh),
            2 => Some(Self::Relu),
            _ => None,
        }
    }
    /// The one-byte code of FORMAT.md §5.2.
    pub const fn code(self) -> u8 {
        self as u8
    }
}

/// One dense layer: its output width and activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Layer {
    /// Number of outputs.
    pub width: u16,
    /// Activation applied to the outputs.
    pub activation: Activation,
}

/// The MLP architecture: input width and up to [`MAX_LAYERS`] layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Architecture {
    input: u16,
    layers: [Layer; MAX_LAYERS],
    num_layers: u8,
}

/// Why an [`Architecture`] cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ArchitectureError {
    /// No layers, or more than [`MAX_LAYERS`].
    NumLayers,
    /// A width of 0 or above [`MAX_WIDTH`].
    Width,
}

impl Architecture {
    /// An architecture with `input` inputs and the given layers.
    ///
    /// ```
    /// use pgmorl_format::{Activation::*, Architecture, Layer};
    /// let l = |width, activation| Layer { width, activation };
    /// let arch = Architecture::new(27, &[l(64, Tanh), l(64, Tanh), l(8, Identity)]).unwrap();
    /// assert_eq!(arch.param_count(), 27 * 64 + 64 + 64 * 64 + 64 + 64 * 8 + 8);
    /// ```
    pub fn new(input: u16, layers: &[Layer]) -> Result<Self, ArchitectureError> {
        if layers.is_empty() || layers.len() > MAX_LAYERS {
            return Err(ArchitectureError::NumLayers);
        }
        let bad = |w: u16| w == 0 || w as usize > MAX_WIDTH;
        if bad(input) || layers.iter().any(|l| bad(l.width)) {
            return Err(ArchitectureError::Width);
        }
        let mut all = [Layer { width: 1, activation: Activation::Identity }; MAX_LAYERS];
        all[..layers.len()].copy_from_slice(layers);
        Ok(Self { input, layers: all, num_layers: layers.len() as u8 })
    }

    /// The common policy shape: `input → hidden… (tanh) → output (identity)`.
    pub fn tanh_mlp(input: u16, hidden: &[u16], output: u16) -> Result<Self, ArchitectureError> {
        let mut layers = [Layer { width: 1, activation: Activation::Identity }; MAX_LAYERS];
        if hidden.len() + 1 > MAX_LAYERS {
            return Err(ArchitectureError::NumLayers);
        }
        for (l, &w) in layers.iter_mut().zip(hidden) {
            *l = Layer { width: w, activation: Activation::Tanh };
        }
        layers[hidden.len()] = Layer { width: output, activation: Activation::Identity };
        Self::new(input, &layers[..hidden.len() + 1])
    }

    /// Input width.
    pub const fn input(&self) -> usize {
        self.input as usize
    }

    /// Output width (the last layer's).
    pub fn output(&self) -> usize {
        self.layers()[self.layers().len() - 1].width as usize
    }

    /// The layers, first to last.
    pub fn layers(&self) -> &[Layer] {
        &self.layers[..self.num_layers as usize]
    }

    /// The widest of the input and every layer: the scratch a forward pass needs per buffer.
    pub fn max_width(&self) -> usize {
        self.layers().iter().map(|l| l.width as usize).fold(self.input(), usize::max)
    }

    /// `(inputs, outputs)` of each layer.
    pub fn shapes(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let mut n = self.input();
        self.layers().iter().map(move |l| {
            let shape = (n, l.width as usize);
            n = l.width as usize;
            shape
        })
    }

    /// Number of f32 parameters (weights and biases of every layer).
    pub fn param_count(&self) -> usize {
        self.shapes().map(|(n, k)| n * k + k).sum()
    }

    /// Offset of each layer's parameters within the parameter vector, in f32 units.
    pub fn layer_offset(&self, layer: usize) -> usize {
        self.shapes().take(layer).map(|(n, k)| n * k + k).sum()
    }
}

/// Index of `W[row][col]` within one layer's parameters (`n` inputs, `k` outputs), FORMAT.md §7.
///
/// ```
/// use pgmorl_format::layout::weight_index;
/// // Rows 0..8 form the first block: W[1][0] sits right after W[0][0].
/// assert_eq!(weight_index(3, 10, 0, 0), 0);
/// assert_eq!(weight_index(3, 10, 1, 0), 1);
/// assert_eq!(weight_index(3, 10, 0, 1), 8);
/// // Rows 8..10 form a block of width 2 after the first block's 3·8 weights.
/// assert_eq!(weight_index(3, 10, 9, 2), 24 + 2 * 2 + 1);
/// ```
pub const fn weight_index(n: usize, k: usize, row: usize, col: usize) -> usize {
    let block = row / BLOCK;
    let start = block * BLOCK;
    let r = if k - start < BLOCK { k - start } else { BLOCK };
    start * n + col * r + (row - start)
}

/// Index of bias `row` within one layer's parameters.
pub const fn bias_index(n: usize, k: usize, row: usize) -> usize {
    n * k + row
}

/// Writes one layer given as a row-major `k × n` weight matrix and `k` biases into `out`
/// (length `n·k + k`) in the layout of FORMAT.md §7.
///
/// # Panics
/// When the slice lengths do not match `n` and `k` (a programming error in the caller).
pub fn pack_layer(n: usize, k: usize, weights_row_major: &[f32], bias: &[f32], out: &mut [f32]) {
    assert_eq!(weights_row_major.len(), n * k, "weights must be k × n");
    assert_eq!(bias.len(), k, "one bias per output");
    assert_eq!(out.len(), n * k + k, "output must hold the layer");
    for row in 0..k {
        for col in 0..n {
            out[weight_index(n, k, row, col)] = weights_row_major[row * n + col];
        }
        out[bias_index(n, k, row)] = bias[row];
    }
}

/// The inverse of [`pack_layer`]: reads one layer back into a row-major matrix and a bias vector.
///
/// # Panics
/// When the slice lengths do not match `n` and `k`.
pub fn unpack_layer(n: usize, k: usize, packed: &[f32], weights_row_major: &mut [f32], bias: &mut [f32]) {
    assert_eq!(weights_row_major.len(), n * k, "weights must be k × n");
    assert_eq!(bias.len(), k, "one bias per output");
    assert_eq!(packed.len(), n * k + k, "input must hold the layer");
    for row in 0..k {
        for col in 0..n {
            weights_row_major[row * n + col] = packed[weight_index(n, k, row, col)];
        }
        bias[row] = packed[bias_index(n, k, row)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_index_is_a_bijection_onto_the_weight_part() {
        for (n, k) in [(1, 1), (3, 8), (5, 9), (11, 64), (64, 3), (17, 6), (2, 17)] {
            let mut seen = [false; 2048];
            for row in 0..k {
                for col in 0..n {
                    let i = weight_index(n, k, row, col);
                    assert!(i < n * k && !seen[i], "n={n} k={k} row={row} col={col}");
                    seen[i] = true;
                }
            }
        }
    }

    #[test]
    fn pack_then_unpack_is_identity() {
        let (n, k) = (5, 11);
        let w: [f32; 55] = core::array::from_fn(|i| i as f32);
        let b: [f32; 11] = core::array::from_fn(|i| -(i as f32));
        let mut packed = [0.0; 66];
        pack_layer(n, k, &w, &b, &mut packed);
        let (mut w2, mut b2) = ([0.0; 55], [0.0; 11]);
        unpack_layer(n, k, &packed, &mut w2, &mut b2);
        assert_eq!(w, w2);
        assert_eq!(b, b2);
    }

    #[test]
    fn architecture_rejects_bad_shapes() {
        let l = Layer { width: 4, activation: Activation::Tanh };
        assert_eq!(Architecture::new(3, &[]), Err(ArchitectureError::NumLayers));
        assert_eq!(Architecture::new(3, &[l; 9]), Err(ArchitectureError::NumLayers));
        assert_eq!(Architecture::new(0, &[l]), Err(ArchitectureError::Width));
        let a = Architecture::tanh_mlp(11, &[64, 64], 3).unwrap();
        assert_eq!(a.param_count(), 11 * 64 + 64 + 64 * 64 + 64 + 64 * 3 + 3);
        assert_eq!(a.layer_offset(2), 11 * 64 + 64 + 64 * 64 + 64);
        assert_eq!(a.max_width(), 64);
    }
}
