//! The dense-layer kernel for Arm cores with a VFP unit (Cortex-M4F, M7, M33, …), in inline
//! assembly.
//!
//! Why assembly: one block of eight output rows is `n` columns of eight weights. The portable kernel
//! (`mlp::block`) compiles to one `VLDR` and one `VMLA` per multiply-add, because LLVM does not merge
//! loads into multi-register `VLDM`s; here each column is one `VLDM` of eight weights and eight `VMLA`s,
//! and each run of eight inputs is one `VLDM` too: 1.36 instructions per multiply-add for the Ant's
//! 27→64→64→8 products, per-block set-up included, instead of 2.73 (BENCHMARKS.md, issue 3).
//!
//! Same numbers as the portable kernel, bit for bit: `VMLA.F32` rounds the product, then the sum
//! (it is not fused), the sums start at +0 and run over the inputs in order, and the bias is added
//! last — exactly `acc = x·w + acc` then `acc + b` in Rust. The firmware test (tests/firmware.rs)
//! checks every action of QEMU's Cortex-M4F against the host's portable kernel.
#![allow(unsafe_code)]

use pgmorl_format::layout::BLOCK;

// One column: load its weights (register list `$wlist`), then accumulator `$acc` += weight `$w` × the
// input in register `$x`, for each row.
macro_rules! column {
    ($wlist:literal, $x:literal, $($acc:literal $w:literal),+) => {
        concat!(
            "vldmia {w}!, {{", $wlist, "}}\n",
            $("vmla.f32 ", $acc, ", ", $w, ", ", $x, "\n",)+
        )
    };
}

// `out = W·x + b` for one block of `$rows` rows stored input-major (`w` = `x.len()` columns of
// `$rows` weights): accumulators s0.., weights s8.., inputs s16..s23.
macro_rules! block_kernel {
    ($(#[$doc:meta])* $name:ident, $rows:literal, $wlist:literal, $acclist:literal, $($acc:literal $w:literal),+) => {
        $(#[$doc])*
        ///
        /// # Panics
        /// If the slice lengths disagree; `mlp::dense` only calls it with matching ones.
        #[inline]
        pub(crate) fn $name(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
            let n = x.len();
            // The only requirements of the assembly below: it reads exactly rows·n floats from `w`,
            // n from `x` and `rows` from `bias`, and writes `rows` to `out`. Checked here, per block.
            assert!(w.len() == $rows * n && bias.len() == $rows && out.len() == $rows);
            let (chunks, rest) = (n / 8, n % 8);
            // SAFETY: the pointers come from slices whose lengths were checked above against exactly
            // what the code reads and writes (`w`: rows·(8·chunks + rest) = rows·n floats, `x`:
            // 8·chunks + rest = n, `bias` and `out`: rows); f32 slices are 4-byte aligned, as
            // VLDM/VSTM need. `out` is a unique borrow, so it cannot alias the inputs. Every register
            // the code changes is declared clobbered (the compiler saves the callee-saved s16..s23);
            // it uses no stack (`nostack`).
            unsafe {
                core::arch::asm!(
                    // Sums start at +0, as in the portable kernel.
                    $(concat!("vmov ", $acc, ", {zero}"),)+
                    "cmp {chunks}, #0",
                    "beq 2f",
                    // Eight inputs at a time: one VLDM of the inputs, then eight columns.
                    "1:",
                    "vldmia {x}!, {{s16-s23}}",
                    column!($wlist, "s16", $($acc $w),+),
                    column!($wlist, "s17", $($acc $w),+),
                    column!($wlist, "s18", $($acc $w),+),
                    column!($wlist, "s19", $($acc $w),+),
                    column!($wlist, "s20", $($acc $w),+),
                    column!($wlist, "s21", $($acc $w),+),
                    column!($wlist, "s22", $($acc $w),+),
                    column!($wlist, "s23", $($acc $w),+),
                    "subs {chunks}, {chunks}, #1",
                    "bne 1b",
                    // The remaining inputs one at a time.
                    "2:",
                    "cmp {rest}, #0",
                    "beq 4f",
                    "3:",
                    "vldmia {x}!, {{s16}}",
                    column!($wlist, "s16", $($acc $w),+),
                    "subs {rest}, {rest}, #1",
                    "bne 3b",
                    // Bias last (into the weight registers).
                    "4:",
                    concat!("vldmia {bias}, {{", $wlist, "}}"),
                    $(concat!("vadd.f32 ", $acc, ", ", $acc, ", ", $w),)+
                    concat!("vstmia {out}, {{", $acclist, "}}"),
                    w = inout(reg) w.as_ptr() => _,
                    x = inout(reg) x.as_ptr() => _,
                    chunks = inout(reg) chunks => _,
                    rest = inout(reg) rest => _,
                    bias = in(reg) bias.as_ptr(),
                    out = in(reg) out.as_mut_ptr(),
                    zero = in(reg) 0u32,
                    out("s0") _, out("s1") _, out("s2") _, out("s3") _,
                    out("s4") _, out("s5") _, out("s6") _, out("s7") _,
                    out("s8") _, out("s9") _, out("s10") _, out("s11") _,
                    out("s12") _, out("s13") _, out("s14") _, out("s15") _,
                    out("s16") _, out("s17") _, out("s18") _, out("s19") _,
                    out("s20") _, out("s21") _, out("s22") _, out("s23") _,
                    options(nostack),
                );
            }
        }
    };
}

block_kernel!(
    /// A full block of [`BLOCK`] rows.
    block8, 8, "s8-s15", "s0-s7",
    "s0" "s8", "s1" "s9", "s2" "s10", "s3" "s11", "s4" "s12", "s5" "s13", "s6" "s14", "s7" "s15"
);
block_kernel!(
    /// A last block of 7 rows.
    block7, 7, "s8-s14", "s0-s6",
    "s0" "s8", "s1" "s9", "s2" "s10", "s3" "s11", "s4" "s12", "s5" "s13", "s6" "s14"
);
block_kernel!(
    /// A last block of 6 rows.
    block6, 6, "s8-s13", "s0-s5",
    "s0" "s8", "s1" "s9", "s2" "s10", "s3" "s11", "s4" "s12", "s5" "s13"
);
block_kernel!(
    /// A last block of 5 rows.
    block5, 5, "s8-s12", "s0-s4",
    "s0" "s8", "s1" "s9", "s2" "s10", "s3" "s11", "s4" "s12"
);
block_kernel!(
    /// A last block of 4 rows.
    block4, 4, "s8-s11", "s0-s3",
    "s0" "s8", "s1" "s9", "s2" "s10", "s3" "s11"
);
block_kernel!(
    /// A last block of 3 rows.
    block3, 3, "s8-s10", "s0-s2",
    "s0" "s8", "s1" "s9", "s2" "s10"
);
block_kernel!(
    /// A last block of 2 rows.
    block2, 2, "s8-s9", "s0-s1",
    "s0" "s8", "s1" "s9"
);
block_kernel!(
    /// A last block of 1 row.
    block1, 1, "s8", "s0",
    "s0" "s8"
);

/// `out = W·x + b` for one block of `rows` (1 to [`BLOCK`]) rows: the kernel of that width.
#[inline(always)]
pub(crate) fn block(rows: usize, w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    match rows {
        1 => block1(w, x, bias, out),
        2 => block2(w, x, bias, out),
        3 => block3(w, x, bias, out),
        4 => block4(w, x, bias, out),
        5 => block5(w, x, bias, out),
        6 => block6(w, x, bias, out),
        7 => block7(w, x, bias, out),
        _ => block8(w, x, bias, out),
    }
}

const _: () = assert!(BLOCK == 8, "the kernels' register allocation assumes blocks of at most 8 rows");
