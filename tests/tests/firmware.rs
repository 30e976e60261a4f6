//! The firmware example under QEMU against the host runtime: every action equal within 1e-6 relative,
//! and a corrupted embedded file reported as a typed error with a non-zero exit.
//!
//! Needs `qemu-system-arm` (Debian: `apt-get install qemu-system-arm`; `scripts/test` installs it) and
//! the `thumbv7em-none-eabihf` target (`rustup target add thumbv7em-none-eabihf`).

use pgmorl_format::{AlignedBytes, FamilyFile};
use pgmorl_runtime::Runtime;
use pgmorl_tests::firmware;

#[allow(dead_code)] // the benchmark files are the firmware bench's business
mod family {
    include!("../../firmware-example/family.rs");
}
mod schedule {
    include!("../../firmware-example/schedule.rs");
}
#[allow(dead_code)] // MAX_PARAMS sizes the firmware's buffer
mod kernels {
    include!("../../firmware-example/kernels.rs");
}

fn parse_bits(words: &[&str]) -> Vec<f32> {
    words.iter().map(|w| f32::from_bits(u32::from_str_radix(w, 16).expect("hex f32"))).collect()
}

/// The host runtime's lines for the same file, trace and schedule, in the firmware's format.
fn host_lines(file_bytes: &[u8], trace: &[Vec<f32>]) -> Vec<String> {
    let file = FamilyFile::parse(file_bytes).unwrap();
    let m = file.num_objectives();
    let mut cache = vec![0.0; file.record_len()];
    let mut streamed = Runtime::<64>::streamed(file).unwrap();
    let mut cached = Runtime::<64>::cached(file, &mut cache).unwrap();
    let mut action = vec![0.0; file.act_dim()];
    let hex = |v: &[f32]| v.iter().map(|x| format!("{:08x}", x.to_bits())).collect::<Vec<_>>().join(" ");
    let mut lines = Vec::new();
    for segment in 0..schedule::SEGMENTS {
        for (step, obs) in trace.iter().enumerate() {
            let sel = match schedule::query(&file, segment, step, trace.len()) {
                Some(schedule::Query::Preference(w)) => {
                    cached.set_preference(&w[..m]).unwrap();
                    Some(streamed.set_preference(&w[..m]).unwrap().clone())
                }
                Some(schedule::Query::Target(t)) => {
                    cached.set_target(&t[..m]).unwrap();
                    Some(streamed.set_target(&t[..m]).unwrap().clone())
                }
                None => None,
            };
            if let Some(sel) = sel {
                let simplex = sel.simplex.map_or("-".to_string(), |s| s.to_string());
                lines.push(format!("select {segment} {} {simplex} {}", sel.family, hex(&sel.coords)));
            }
            streamed.act(obs, &mut action).unwrap();
            lines.push(format!("act {segment} {step} streamed {}", hex(&action)));
            cached.act(obs, &mut action).unwrap();
            lines.push(format!("act {segment} {step} cached {}", hex(&action)));
        }
    }
    lines
}

#[test]
fn firmware_actions_match_the_host_runtime() {
    let elf = firmware::build("controller", "qemu", &[]);
    let out = firmware::qemu(&elf, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "firmware failed ({:?}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );

    let dir = firmware::dir();
    let (trained, trained_trace) = family::trained(&dir);
    let files = [
        ("trained", trained, family::read_trace(&trained_trace)),
        ("synthetic", family::synthetic_file(), family::read_trace(&dir.join(family::SYNTHETIC_TRACE))),
    ];
    let mut lines = stdout.lines();
    let (mut worst, mut identical, mut values) = (0.0f64, 0, 0);
    for (label, bytes, trace) in &files {
        let aligned = AlignedBytes::new(bytes);
        let expected = host_lines(aligned.as_bytes(), trace);
        let header = lines.next().expect("file line");
        let crc = format!("{:08x}", u32::from_le_bytes(bytes[20..24].try_into().unwrap()));
        assert!(
            header.starts_with(&format!("file {label} ")) && header.contains(&crc),
            "firmware embeds a different {label} file: {header}"
        );
        let got: Vec<&str> = lines.by_ref().take(expected.len()).collect();
        assert_eq!(got.len(), expected.len(), "{label}: line count differs:\n{stdout}");
        for (g, e) in got.iter().zip(&expected) {
            let (gw, ew): (Vec<&str>, Vec<&str>) = (g.split(' ').collect(), e.split(' ').collect());
            // `act <segment> <step> <mode>` and `select <segment> <family> <simplex>`, then f32 bits.
            let fixed = 4;
            assert_eq!(gw[..fixed], ew[..fixed], "{label}: firmware `{g}` vs host `{e}`");
            let (gv, ev) = (parse_bits(&gw[fixed..]), parse_bits(&ew[fixed..]));
            assert_eq!(gv.len(), ev.len(), "{label}: firmware `{g}` vs host `{e}`");
            for (a, b) in gv.iter().zip(&ev) {
                let rel = (*a as f64 - *b as f64).abs() / (*b as f64).abs().max(1e-30);
                assert!(rel <= 1e-6 || a == b, "{label}: firmware `{g}` vs host `{e}`: relative difference {rel}");
                worst = worst.max(if a == b { 0.0 } else { rel });
                identical += usize::from(a.to_bits() == b.to_bits());
                values += 1;
            }
        }
    }
    assert_eq!(lines.next(), Some("done"), "firmware output does not end after the two files:\n{stdout}");
    println!("{values} values compared, {identical} bit-identical, worst relative difference {worst:e}");
    // Stronger than the 1e-6 the issue asks: the Arm assembly kernel and the host's portable one
    // compute the same roundings in the same order (runtime/src/kernel_arm.rs).
    assert_eq!(identical, values, "the target's results are no longer bit-identical to the host's");
}

#[test]
fn every_kernel_shape_matches_the_host_bit_for_bit() {
    let elf = firmware::build("kernels", "qemu", &[]);
    let out = firmware::qemu(&elf, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "kernels firmware failed ({:?}):\n{stdout}", out.status);
    let mut lines = stdout.lines();
    let mut scratch = pgmorl_runtime::mlp::Scratch::<64>::new();
    for (c, &(n, k)) in kernels::CASES.iter().enumerate() {
        let arch = kernels::architecture(n, k);
        let params: Vec<f32> = (0..arch.param_count()).map(|i| kernels::value(2 * c as u32, i as u32)).collect();
        let input: Vec<f32> = (0..n as u32).map(|i| 4.0 * kernels::value(2 * c as u32 + 1, i)).collect();
        let mut output = vec![0.0; k as usize];
        pgmorl_runtime::mlp::forward(&arch, &params, &input, &mut output, &mut scratch).unwrap();
        let bits: Vec<String> = output.iter().map(|v| format!("{:08x}", v.to_bits())).collect();
        let expected = format!("kernel {n} {k} {}", bits.join(" "));
        assert_eq!(lines.next(), Some(expected.as_str()), "case {n} → {k}");
    }
    assert_eq!(lines.next(), Some("done"));
}

#[test]
fn a_corrupted_file_is_reported_and_exits_non_zero() {
    let elf = firmware::build("controller", "qemu-corrupt", &["corrupt-file"]);
    let out = firmware::qemu(&elf, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "expected exit 1 (124 = hang), got {:?}:\n{stdout}", out.status);
    assert!(stdout.contains("error: File(ChecksumMismatch"), "no typed error reported:\n{stdout}");
}
