//! Build script of the firmware example:
//! 1. puts `memory.x` on the linker path (a member crate's `memory.x` is not found otherwise);
//! 2. writes the family files the firmware embeds (synthetic, or `PGMORL_FAMILY_FILE`), corrupted
//!    on purpose with the `corrupt-file` feature;
//! 3. converts the committed observation trace to little-endian f32 bytes;
//! 4. writes `sizes.rs` with the buffer sizes the firmware needs, as constants.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::{env, fs};

include!("family.rs");

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap());
    fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    for path in ["memory.x", "family.rs", "traces/ant-obs.csv", "build.rs"] {
        println!("cargo:rerun-if-changed={path}");
    }
    println!("cargo:rerun-if-env-changed=PGMORL_FAMILY_FILE");

    let mut controller = match env::var_os("PGMORL_FAMILY_FILE") {
        Some(path) => fs::read(&path).unwrap_or_else(|e| panic!("PGMORL_FAMILY_FILE {path:?}: {e}")),
        None => controller_file(),
    };
    let controller_record_len = record_len(&controller);
    if env::var_os("CARGO_FEATURE_CORRUPT_FILE").is_some() {
        // One flipped bit in the middle of the parameters: only the checksum can catch it.
        let at = controller.len() / 2;
        controller[at] ^= 0x04;
    }
    fs::write(out.join("controller.pgmf"), &controller).unwrap();

    let trace = parse_trace(&fs::read_to_string("traces/ant-obs.csv").unwrap());
    let bytes: Vec<u8> = trace.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    fs::write(out.join("trace.bin"), bytes).unwrap();

    let mut sizes = String::new();
    writeln!(sizes, "pub const CONTROLLER_RECORD_LEN: usize = {controller_record_len};").unwrap();
    writeln!(sizes, "pub const TRACE_STEPS: usize = {};", trace.len()).unwrap();
    writeln!(sizes, "pub const TRACE_OBS_DIM: usize = {};", trace[0].len()).unwrap();
    let mut largest = 0;
    for (name, bytes) in bench_files() {
        largest = largest.max(record_len(&bytes));
        fs::write(out.join(format!("bench_{name}.pgmf")), bytes).unwrap();
    }
    writeln!(sizes, "pub const BENCH_RECORD_LEN: usize = {largest};").unwrap();
    fs::write(out.join("sizes.rs"), sizes).unwrap();

    println!("cargo:rustc-link-arg-bins=-Tlink.x");
}

fn record_len(bytes: &[u8]) -> usize {
    let aligned = pgmorl_format::AlignedBytes::new(bytes);
    match pgmorl_format::FamilyFile::parse(aligned.as_bytes()) {
        Ok(f) => f.record_len(),
        Err(e) => panic!("the family file to embed is invalid: {e}"),
    }
}
