// Dense layers of every block shape the runtime's kernels distinguish, shared by the firmware binary
// `kernels` and the host test that compares its outputs (`include!`d by both, no_std).
//
// One identity layer `n → k` per case, so the outputs are the kernel's sums themselves: `k` covers
// full blocks of 8 rows and every partial width 1..7, `n` covers runs of 8 inputs with every remainder.

/// `(inputs, outputs)` of each case.
pub const CASES: [(u16, u16); 12] =
    [(1, 1), (3, 2), (7, 3), (8, 4), (9, 5), (11, 6), (16, 7), (17, 8), (23, 9), (27, 24), (64, 17), (40, 15)];

/// Most parameters of a case (`n·k + k`).
pub const MAX_PARAMS: usize = 64 * 17 + 17;

/// Value `i` of stream `seed` in [-1, 1): an integer hash, then an exact conversion, so host and
/// target produce the same bits.
pub fn value(seed: u32, i: u32) -> f32 {
    let mut h = seed.wrapping_mul(0x9E37_79B9) ^ i.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h >> 8) as f32 / 8_388_608.0 - 1.0
}

/// The architecture of case `(n, k)`.
pub fn architecture(n: u16, k: u16) -> pgmorl_format::Architecture {
    let layer = pgmorl_format::Layer { width: k, activation: pgmorl_format::Activation::Identity };
    match pgmorl_format::Architecture::new(n, &[layer]) {
        Ok(a) => a,
        Err(_) => panic!("invalid kernel case"),
    }
}
