//! Build script of the firmware example:
//! 1. puts `memory.x` on the linker path (a member crate's `memory.x` is not found otherwise);
//! 2. writes the family files the firmware embeds (the committed trained one, or `PGMORL_FAMILY_FILE`,
//!    and a synthetic one), the trained one corrupted on purpose with the `corrupt-file` feature;
//! 3. converts the observation traces to little-endian f32 bytes;
//! 4. writes `sizes.rs` with the buffer sizes the firmware needs, as constants.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::{env, fs};

include!("family.rs");

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap());
    let dir = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").unwrap());
    fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    for path in ["memory.x", "family.rs", "build.rs", TRAINED_FILE, TRAINED_TRACE, SYNTHETIC_TRACE] {
        println!("cargo:rerun-if-changed={path}");
    }
    println!("cargo:rerun-if-env-changed=PGMORL_FAMILY_FILE");
    println!("cargo:rerun-if-env-changed=PGMORL_TRACE");

    let (trained_bytes, trained_trace) = trained(&dir);
    println!("cargo:rerun-if-changed={}", trained_trace.display());
    let mut sizes = String::new();
    let mut record = 0;
    let mut obs_dim = 0;
    for (name, bytes, trace) in [
        ("trained", trained_bytes, trained_trace.as_path()),
        ("synthetic", synthetic_file(), Path::new(SYNTHETIC_TRACE)),
    ] {
        let (record_len, dim) = check(&bytes);
        let trace = read_trace(trace);
        assert!(trace.iter().all(|o| o.len() == dim), "the {name} trace does not have {dim} values per line");
        record = record.max(record_len);
        obs_dim = obs_dim.max(dim);
        let upper = name.to_uppercase();
        writeln!(sizes, "pub const {upper}_STEPS: usize = {};", trace.len()).unwrap();
        let bytes_of_trace: Vec<u8> = trace.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        fs::write(out.join(format!("trace_{name}.bin")), bytes_of_trace).unwrap();
        fs::write(out.join(format!("{name}.pgmf")), &bytes).unwrap();
    }
    if env::var_os("CARGO_FEATURE_CORRUPT_FILE").is_some() {
        // One flipped bit in the middle of the trained file's parameters: only the checksum can catch it.
        let path = out.join("trained.pgmf");
        let mut bytes = fs::read(&path).unwrap();
        let at = bytes.len() / 2;
        bytes[at] ^= 0x04;
        fs::write(path, bytes).unwrap();
    }
    writeln!(sizes, "pub const CONTROLLER_RECORD_LEN: usize = {record};").unwrap();
    writeln!(sizes, "pub const MAX_OBS_DIM: usize = {obs_dim};").unwrap();

    let mut largest = 0;
    for (name, bytes) in bench_files() {
        largest = largest.max(check(&bytes).0);
        fs::write(out.join(format!("bench_{name}.pgmf")), bytes).unwrap();
    }
    writeln!(sizes, "pub const BENCH_RECORD_LEN: usize = {largest};").unwrap();
    fs::write(out.join("sizes.rs"), sizes).unwrap();

    println!("cargo:rustc-link-arg-bins=-Tlink.x");
}

/// Record length and observation dimension of a file to embed (which must be valid).
fn check(bytes: &[u8]) -> (usize, usize) {
    let aligned = pgmorl_format::AlignedBytes::new(bytes);
    match pgmorl_format::FamilyFile::parse(aligned.as_bytes()) {
        Ok(f) => (f.record_len(), f.obs_dim()),
        Err(e) => panic!("a family file to embed is invalid: {e}"),
    }
}
