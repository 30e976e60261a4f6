//! Prints what a family file holds and what a runtime needs to load it.
//!
//! `cargo run -p pgmorl-format --features std --example inspect -- FILE`

use std::process::ExitCode;

use pgmorl_format::{AlignedBytes, FamilyFile};

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: inspect FILE");
        return ExitCode::from(2);
    };
    let bytes = match AlignedBytes::read(&path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("{}: {e}", path.to_string_lossy());
            return ExitCode::FAILURE;
        }
    };
    let file = match FamilyFile::parse(bytes.as_bytes()) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("{}: not a valid family file: {e}", path.to_string_lossy());
            return ExitCode::FAILURE;
        }
    };
    let (major, minor) = file.version();
    let arch = file.architecture();
    let widths: Vec<String> =
        arch.layers().iter().map(|l| format!("{} {:?}", l.width, l.activation).to_lowercase()).collect();
    println!("format {major}.{minor}, {} bytes, env {}", file.len(), file.env());
    println!("objectives ({}): {}", file.num_objectives(), file.objective_names().collect::<Vec<_>>().join(", "));
    println!("policy: obs {} -> {} ({} parameters)", arch.input(), widths.join(" -> "), arch.param_count());
    println!("reference point {:?}, scale {:?}", file.reference_point(), file.objective_scale());
    println!(
        "runtime needs: capacity W >= {}; cached mode a buffer of {} floats ({} bytes)",
        arch.max_width(),
        file.record_len(),
        4 * file.record_len()
    );
    for family in file.families() {
        println!("family {}: {} anchors, {} simplices", family.index(), family.num_anchors(), family.num_simplices());
        for k in 0..family.num_anchors() {
            if let Some(a) = family.anchor(k) {
                println!("  anchor {k}: objectives {:?}, weight {:?}", a.objectives, a.weight);
            }
        }
    }
    ExitCode::SUCCESS
}
