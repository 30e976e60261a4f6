//! Like `decode`, but the input's length field and CRC are repaired first, so mutations get past the
//! checksum and exercise every later check of the decoder and the runtime behind it. Seed it with
//! `../families-format/tests/data` (a valid file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use pgmorl_format::{AlignedBytes, FamilyFile, seal};
use pgmorl_runtime::Runtime;

fuzz_target!(|data: &[u8]| {
    let mut bytes = AlignedBytes::new(data);
    if let Ok(len) = u32::try_from(data.len())
        && data.len() >= 32
    {
        bytes.as_bytes_mut()[12..16].copy_from_slice(&len.to_le_bytes());
    }
    seal(bytes.as_bytes_mut());
    let Ok(file) = FamilyFile::parse(bytes.as_bytes()) else { return };
    let Ok(mut rt) = Runtime::<512>::streamed(file) else { return };
    let m = file.num_objectives();
    let pref: Vec<f32> = (0..m).map(|j| data[j % data.len()] as f32).collect();
    let _ = rt.set_preference(&pref);
    let _ = rt.set_target(&pref);
    let obs: Vec<f32> = (0..file.obs_dim()).map(|i| data[(i * 7) % data.len()] as f32 - 128.0).collect();
    let mut action = vec![0.0; file.act_dim()];
    let _ = rt.act(&obs, &mut action);
});
