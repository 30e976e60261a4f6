//! Any byte string: the decoder returns a value or an error, never panics; a file it accepts can be
//! driven through the runtime without panicking either.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pgmorl_format::{AlignedBytes, FamilyFile};
use pgmorl_runtime::Runtime;

fuzz_target!(|data: &[u8]| {
    let _ = FamilyFile::parse(data);
    let aligned = AlignedBytes::new(data);
    let Ok(file) = FamilyFile::parse(aligned.as_bytes()) else { return };
    let Ok(mut rt) = Runtime::<512>::streamed(file) else { return };
    let m = file.num_objectives();
    // Derive a preference and an observation from the tail of the input.
    let tail = &data[data.len().saturating_sub(m)..];
    let pref: Vec<f32> = (0..m).map(|j| tail.get(j).copied().unwrap_or(1) as f32).collect();
    let _ = rt.set_preference(&pref);
    let _ = rt.set_target(&pref);
    let obs: Vec<f32> = (0..file.obs_dim()).map(|i| data[i % data.len()] as f32 - 128.0).collect();
    let mut action = vec![0.0; file.act_dim()];
    let _ = rt.act(&obs, &mut action);
});
