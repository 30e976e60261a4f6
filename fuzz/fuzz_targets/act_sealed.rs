//! Sealed (checksum-valid) files with extreme but finite values: the input's length and CRC are
//! repaired, then every 4-byte blob value selected by the input is replaced with one of ±f32::MAX,
//! ±1e30, a subnormal, 0 or ±3.4e38 (and re-sealed). Whatever the file, every selection is finite and
//! `act` gives a finite action or `NonFiniteAction` with the action buffer unchanged, in both modes, for
//! ordinary and extreme observations (FORMAT.md §9–§10). Seed it with `../families-format/tests/data`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pgmorl_format::{AlignedBytes, FamilyFile, seal};
use pgmorl_runtime::{Error, Runtime, Selection};

const EXTREME: [f32; 8] = [f32::MAX, -f32::MAX, 1e30, -1e30, 1e-40, 0.0, 3.4e38, -3.4e38];

fn finite(sel: &Selection) -> bool {
    sel.coords.iter().chain(&sel.objectives).all(|v| v.is_finite()) && sel.distance.is_finite()
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 32 {
        return;
    }
    let mut bytes = AlignedBytes::new(data);
    if let Ok(len) = u32::try_from(data.len()) {
        bytes.as_bytes_mut()[12..16].copy_from_slice(&len.to_le_bytes());
    }
    seal(bytes.as_bytes_mut());
    let Ok(file) = FamilyFile::parse(bytes.as_bytes()) else { return };
    // Rewrite blob values chosen by the input's first bytes: (index, palette entry) pairs.
    let b = bytes.as_bytes();
    let blob_start = file.len() - u32::from_le_bytes([b[24], b[25], b[26], b[27]]) as usize;
    let values = (file.len() - blob_start) / 4;
    let mut mutated = bytes.as_bytes()[..file.len()].to_vec();
    for pair in data.chunks_exact(3).take(16) {
        let index = u16::from_le_bytes([pair[0], pair[1]]) as usize % values.max(1);
        let v = EXTREME[pair[2] as usize % EXTREME.len()];
        mutated[blob_start + 4 * index..blob_start + 4 * index + 4].copy_from_slice(&v.to_le_bytes());
    }
    seal(&mut mutated);
    let bytes = AlignedBytes::new(&mutated);
    // Some rewrites break a value rule (e.g. an objective below the reference point): rejected, fine.
    let Ok(file) = FamilyFile::parse(bytes.as_bytes()) else { return };
    let mut cache = vec![0.0; file.record_len()];
    let Ok(mut streamed) = Runtime::<512>::streamed(file) else { return };
    let Ok(mut cached) = Runtime::<512>::cached(file, &mut cache) else { return };
    let m = file.num_objectives();
    let pref: Vec<f32> = (0..m).map(|j| data[(j * 5) % data.len()] as f32).collect();
    for rt in [&mut streamed, &mut cached] {
        if let Ok(sel) = rt.set_preference(&pref) {
            assert!(finite(sel), "non-finite selection {sel:?}");
        }
        if let Ok(sel) = rt.set_target(&pref) {
            assert!(finite(sel), "non-finite selection {sel:?}");
        }
        assert!(finite(rt.selection()));
    }
    let ordinary: Vec<f32> = (0..file.obs_dim()).map(|i| data[(i * 7) % data.len()] as f32 / 32.0 - 4.0).collect();
    let extreme: Vec<f32> = (0..file.obs_dim()).map(|i| EXTREME[data[(i * 3) % data.len()] as usize % 8]).collect();
    for obs in [&ordinary, &extreme] {
        for rt in [&mut streamed, &mut cached] {
            let mut action = vec![7.0f32; file.act_dim()];
            match rt.act(obs, &mut action) {
                Ok(()) => assert!(action.iter().all(|a| a.is_finite()), "non-finite action {action:?}"),
                Err(Error::NonFiniteAction { .. }) => assert!(action.iter().all(|&a| a == 7.0), "buffer changed"),
                Err(e) => panic!("unexpected error {e:?}"),
            }
        }
    }
});
