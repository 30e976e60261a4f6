//! Embedded figures for BENCHMARKS.md: instructions per `act` (cached, streamed), per `set_preference`
//! and per parse for the paper's network sizes on QEMU's Cortex-M4F, counted exactly by the project's
//! own TCG plugin (`firmware-example/tools/insncount.c`, built here with gcc); stack high-water mark of
//! each call (painted stack); section sizes and the runtime's code size.
//!
//! `cargo run -p pgmorl-tests --bin firmware-bench --release [-- --portable]`

use std::collections::BTreeMap;
use std::process::Command;

use pgmorl_tests::firmware;

fn main() {
    let plugin = firmware::dir().join("target/libinsncount.so");
    std::fs::create_dir_all(firmware::dir().join("target")).expect("target dir");
    let status = Command::new("gcc")
        .args(["-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-o"])
        .arg(&plugin)
        .arg(firmware::dir().join("tools/insncount.c"))
        .status()
        .expect("gcc");
    assert!(status.success(), "building the QEMU plugin failed");

    // `--portable`: the runtime without its Arm assembly kernel (feature `arm-asm` off).
    let portable = std::env::args().any(|a| a == "--portable");
    let elf = if portable {
        firmware::build("bench", "bench-portable", &["--no-default-features"])
    } else {
        firmware::build("bench", "bench", &[])
    };
    let start = firmware::symbol(&elf, "pgmorl_bench_start").expect("marker pgmorl_bench_start");
    let end = firmware::symbol(&elf, "pgmorl_bench_end").expect("marker pgmorl_bench_end");
    let arg = format!("{},start={start:#x},end={end:#x}", plugin.display());
    let out = firmware::qemu(&elf, &["-plugin", &arg, "-d", "plugin"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench firmware failed:\n{stdout}\n{stderr}");

    let counts: Vec<u64> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("insncount: region ")?.split(": ").nth(1)?.strip_suffix(" insns")?.parse().ok())
        .collect();
    let regions: Vec<(&str, u64)> = stdout
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("region ")?;
            let (label, stack) = rest.split_once(" stack ")?;
            Some((label, stack.parse().ok()?))
        })
        .collect();
    assert_eq!(counts.len(), regions.len(), "plugin regions and firmware labels differ");
    let macs: BTreeMap<&str, u64> = stdout
        .lines()
        .filter_map(|l| {
            let mut f = l.strip_prefix("macs ")?.split(' ');
            Some((f.next()?, f.next()?.parse().ok()?))
        })
        .collect();

    // The empty region measures the markers' own cost; the stack depth of each region is counted from
    // the empty region's depth (the benchmark's frames).
    let (_, base_stack) = regions[0];
    let overhead = counts[0];
    let figure = |label: &str| {
        regions.iter().zip(&counts).find(|((l, _), _)| *l == label).map(|((_, s), c)| (c - overhead, s - base_stack))
    };
    println!(
        "QEMU 7.2 mps2-an386 (Cortex-M4F), thumbv7em-none-eabihf, runtime at opt-level 3, {} dense kernel; marker overhead {overhead} instructions subtracted.",
        if portable { "portable (safe Rust)" } else { "assembly (`arm-asm`)" }
    );
    println!();
    println!(
        "| network | params | act cached | per param | act streamed | streamed/cached | set_preference cached | set_preference streamed | parse | stack (max of calls) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, dims) in
        [("hopper", "11-64-64-3"), ("walker2d", "17-64-64-6"), ("ant", "27-64-64-8"), ("humanoid", "376-64-64-17")]
    {
        let get = |what: &str| figure(&format!("{what}/{name}")).unwrap_or((0, 0));
        let (ac, sc) = get("act_cached");
        let (as_, ss) = get("act_streamed");
        let (pc, spc) = get("set_preference_cached");
        let (ps, sps) = get("set_preference_streamed");
        let (parse, spa) = get("parse");
        let p = macs.get(name).copied().unwrap_or(1);
        let stack = [sc, ss, spc, sps, spa].into_iter().max().unwrap_or(0);
        println!(
            "| {name} {dims} | {p} | {ac} | {:.2} | {as_} | {:.2}x | {pc} | {ps} | {parse} | {stack} B |",
            ac as f64 / p as f64,
            as_ as f64 / ac.max(1) as f64
        );
    }
    println!();
    let forward: Vec<String> = ["hopper", "walker2d", "ant", "humanoid"]
        .iter()
        .filter_map(|n| figure(&format!("forward/{n}")).map(|(c, _)| format!("{n} {c}")))
        .collect();
    println!("MLP alone (`mlp::forward`, no normalisation or scaling): {}", forward.join(", "));
    if let Some((c, _)) = figure("tanh64") {
        println!("64 tanh (`activation::apply`): {c} instructions, {:.1} per tanh", c as f64 / 64.0);
    }
    println!();
    let sections = firmware::sections(&elf);
    let size = |n: &str| sections.iter().find(|(s, _)| s == n).map_or(0, |(_, v)| *v);
    println!(
        "bench ELF: .text {} B, .rodata {} B (the four embedded family files), .bss {} B (cache buffer and scratch)",
        size(".text"),
        size(".rodata"),
        size(".bss")
    );
    println!(
        "code of pgmorl_runtime + pgmorl_format + nalgebra + libm functions: {} B",
        firmware::code_size(&elf, &["pgmorl_runtime", "pgmorl_format", "nalgebra", "4libm"])
    );
    let controller = firmware::build("controller", "qemu", &[]);
    let sections = firmware::sections(&controller);
    let size = |n: &str| sections.iter().find(|(s, _)| s == n).map_or(0, |(_, v)| *v);
    println!("controller ELF: .text {} B, .rodata {} B, .bss {} B", size(".text"), size(".rodata"), size(".bss"));
}
