//! Proves that parse, runtime construction, `set_preference`, `set_target` and `act` never touch the
//! heap, in both modes, with a counting global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use pgmorl_format::synthetic::Synthetic;
use pgmorl_format::{AlignedBytes, Architecture, FamilyFile};
use pgmorl_runtime::Runtime;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn run(m: usize) -> usize {
    let s = Synthetic {
        env: "alloc",
        num_objectives: m,
        architecture: Architecture::tanh_mlp(27, &[64, 64], 8).unwrap(),
        families: 3,
        anchors_per_family: 4,
        seed: 3,
    };
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let mut cache = vec![0.0f32; 2 * 27 + s.architecture.param_count()];
    let obs: Vec<f32> = (0..27).map(|i| i as f32 * 0.1).collect();
    let prefs: Vec<Vec<f32>> = (0..20).map(|i| (0..m).map(|j| ((i + j) % 5) as f32 + 0.5).collect()).collect();
    let mut action = [0.0f32; 8];

    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut streamed = Runtime::<64>::streamed(file).unwrap();
    let mut cached = Runtime::<64>::cached(file, &mut cache).unwrap();
    for p in &prefs {
        streamed.set_preference(p).unwrap();
        cached.set_preference(p).unwrap();
        for _ in 0..3 {
            streamed.act(&obs, &mut action).unwrap();
            cached.act(&obs, &mut action).unwrap();
        }
        let target = streamed.selection().objectives.clone();
        cached.set_target(&target).unwrap();
        cached.act(&obs, &mut action).unwrap();
        let _ = streamed.set_preference(&[-1.0; 8][..m]);
    }
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

fn main() {
    // The counter must see a real allocation, or a zero below would prove nothing.
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > before, "counting allocator not active");
    drop(probe);
    for m in [2, 3] {
        let n = run(m);
        if n != 0 {
            eprintln!("test no_alloc (m = {m}) ... FAILED: {n} allocations");
            std::process::exit(1);
        }
        println!("test no_alloc (m = {m}) ... ok");
    }
}
