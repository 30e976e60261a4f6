//! Embedded benchmark: instructions per `act` (cached, streamed), per `set_preference` and per parse,
//! for each of the paper's network sizes, between two marker functions that QEMU's `insncount` plugin
//! (tools/insncount.c) watches; and the stack high-water mark of each region (painted stack).
//!
//! Output: `region <label> stack <bytes>` lines on stdout, in the order the plugin reports regions.
//! Run through the host harness: `cargo run -p pgmorl-tests --bin firmware-bench --release`.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use pgmorl_firmware_example::{embed, exit, sizes, stack};
use pgmorl_runtime::{FamilyFile, Runtime};

const W: usize = 376;

static mut CACHE: [f32; sizes::BENCH_RECORD_LEN] = [0.0; sizes::BENCH_RECORD_LEN];
static STARTS: AtomicU32 = AtomicU32::new(0);
static ENDS: AtomicU32 = AtomicU32::new(0);

/// Start of a measured region (the plugin snapshots its counter here). Distinct bodies (other
/// static, other constant) keep the two markers from being merged into one function.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn pgmorl_bench_start() {
    STARTS.fetch_add(1, Ordering::Relaxed);
}

/// End of a measured region.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn pgmorl_bench_end() {
    ENDS.fetch_add(3, Ordering::Relaxed);
}

/// Keeps both markers as real, named functions through LTO.
#[used]
static MARKERS: [extern "C" fn(); 2] = [pgmorl_bench_start, pgmorl_bench_end];

fn region<R>(label: &str, name: &str, f: impl FnOnce() -> R) -> R {
    stack::paint();
    // Called through opaque pointers so they stay out-of-line calls at the addresses the plugin watches.
    black_box(MARKERS[0])();
    let r = black_box(f());
    black_box(MARKERS[1])();
    hprintln!("region {}{} stack {}", label, name, stack::high_water());
    r
}

#[entry]
fn main() -> ! {
    // SAFETY: `main` runs once and is the only code that ever references CACHE.
    let cache: &'static mut [f32] = unsafe { &mut *core::ptr::addr_of_mut!(CACHE) };
    region("empty", "", || ());
    // The activation alone: 64 tanh, as in one hidden layer.
    let mut hidden = [0.0f32; 64];
    for (i, h) in hidden.iter_mut().enumerate() {
        *h = i as f32 * 0.1 - 3.2;
    }
    region("tanh64", "", || pgmorl_runtime::activation::apply(pgmorl_format::Activation::Tanh, black_box(&mut hidden)));
    let files: [(&str, &'static [u8]); 4] = [
        ("hopper", embed!("bench_hopper.pgmf")),
        ("walker2d", embed!("bench_walker2d.pgmf")),
        ("ant", embed!("bench_ant.pgmf")),
        ("humanoid", embed!("bench_humanoid.pgmf")),
    ];
    let mut obs = [0.0f32; 376];
    for (i, o) in obs.iter_mut().enumerate() {
        *o = (i % 13) as f32 * 0.25 - 1.5;
    }
    let mut action = [0.0f32; 32];
    for (name, bytes) in files {
        let Ok(file) = region("parse/", name, || FamilyFile::parse(black_box(bytes))) else {
            hprintln!("error: {} does not parse", name);
            exit(false)
        };
        let (d, a) = (file.obs_dim(), file.act_dim());
        let n = file.record_len();
        // The ray through the midpoint of the segment: a real two-anchor blend.
        let (Some(a0), Some(a1)) = (file.anchor(0), file.anchor(1)) else { exit(false) };
        let s = file.objective_scale();
        let pref = [(a0.objectives[0] + a1.objectives[0]) / s[0], (a0.objectives[1] + a1.objectives[1]) / s[1]];
        let (Ok(mut cached), Ok(mut streamed)) =
            (Runtime::<W>::cached(file, &mut cache[..n]), Runtime::<W>::streamed(file))
        else {
            exit(false)
        };
        let _ = region("set_preference_cached/", name, || cached.set_preference(black_box(&pref)).is_ok());
        let _ = region("act_cached/", name, || cached.act(black_box(&obs[..d]), &mut action[..a]).is_ok());
        let _ = region("set_preference_streamed/", name, || streamed.set_preference(black_box(&pref)).is_ok());
        let _ = region("act_streamed/", name, || streamed.act(black_box(&obs[..d]), &mut action[..a]).is_ok());
        // The MLP alone on the anchor's parameters (no normalisation, no action scaling).
        let mut scratch = pgmorl_runtime::Scratch::<W>::new();
        let arch = *file.architecture();
        let _ = region("forward/", name, || {
            pgmorl_runtime::mlp::forward(&arch, a0.params, black_box(&obs[..d]), &mut action[..a], &mut scratch).is_ok()
        });
        hprintln!("macs {} {}", name, file.architecture().param_count());
    }
    hprintln!("done");
    exit(true)
}
