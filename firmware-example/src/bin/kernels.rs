//! Every dense-kernel shape on the target: one identity layer per case of `kernels.rs`, printed as
//! `kernel <n> <k> <outputs…>` (f32 bits in hex), then `done`. The host test compares each output with
//! the host's portable kernel, bit for bit.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use pgmorl_firmware_example::{Bits, exit};
use pgmorl_runtime::mlp::{Scratch, forward};

mod kernels {
    include!("../../kernels.rs");
}

#[entry]
fn main() -> ! {
    let mut params = [0.0f32; kernels::MAX_PARAMS];
    let mut input = [0.0f32; 64];
    let mut output = [0.0f32; 64];
    let mut scratch = Scratch::<64>::new();
    for (c, &(n, k)) in kernels::CASES.iter().enumerate() {
        let arch = kernels::architecture(n, k);
        let params = &mut params[..arch.param_count()];
        for (i, p) in params.iter_mut().enumerate() {
            *p = kernels::value(2 * c as u32, i as u32);
        }
        let input = &mut input[..n as usize];
        for (i, x) in input.iter_mut().enumerate() {
            *x = 4.0 * kernels::value(2 * c as u32 + 1, i as u32);
        }
        let output = &mut output[..k as usize];
        if let Err(e) = forward(&arch, params, input, output, &mut scratch) {
            hprintln!("error: {:?}", e);
            exit(false)
        }
        hprintln!("kernel {} {} {}", n, k, Bits(output));
    }
    hprintln!("done");
    exit(true)
}
