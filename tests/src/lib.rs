//! Helpers of the host-simulated controller tests: building the firmware example and running it in
//! QEMU. The tests themselves are in `tests/`; the embedded benchmark harness is `src/bin/firmware-bench.rs`.

pub mod firmware {
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output};

    /// The firmware example's directory.
    pub fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware-example")
    }

    /// Builds firmware binary `bin` into its own target directory `variant` (so variants with other
    /// features don't rebuild each other) and returns the ELF's path. Panics with cargo's output on
    /// failure: these are test helpers.
    pub fn build(bin: &str, variant: &str, features: &[&str]) -> PathBuf {
        let target = dir().join("target").join(variant);
        let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
        cmd.current_dir(dir()).args(["build", "--release", "--bin", bin, "--target-dir"]).arg(&target);
        for f in features {
            // A cargo flag (e.g. `--no-default-features`) passes through; anything else is a feature.
            if f.starts_with("--") {
                cmd.arg(f)
            } else {
                cmd.args(["--features", f])
            };
        }
        // Variables of the outer host build must not leak into the MCU build.
        for var in ["RUSTFLAGS", "CARGO_ENCODED_RUSTFLAGS", "CARGO_BUILD_TARGET", "CARGO_TARGET_DIR"] {
            cmd.env_remove(var);
        }
        let out = cmd.output().expect("cannot run cargo");
        assert!(out.status.success(), "firmware build failed:\n{}", String::from_utf8_lossy(&out.stderr));
        target.join("thumbv7em-none-eabihf/release").join(bin)
    }

    /// Runs an ELF on QEMU's mps2-an386 (Cortex-M4F) with semihosting, killed after 60 s so firmware
    /// that faults and loops cannot hang a test. `extra` goes before `-kernel`.
    pub fn qemu(elf: &Path, extra: &[&str]) -> Output {
        Command::new("timeout")
            .args(["60", "qemu-system-arm", "-machine", "mps2-an386", "-nographic"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .args(extra)
            .arg("-kernel")
            .arg(elf)
            .output()
            .expect("cannot run `timeout qemu-system-arm`: apt-get install qemu-system-arm (scripts/test does)")
    }

    /// Address of a symbol in an ELF, from `readelf -s` (present wherever binutils is).
    pub fn symbol(elf: &Path, name: &str) -> Option<u64> {
        let out = Command::new("readelf").arg("-sW").arg(elf).output().ok()?;
        String::from_utf8_lossy(&out.stdout).lines().find_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f.len() >= 8 && f[7] == name).then(|| u64::from_str_radix(f[1], 16).ok()).flatten()
        })
    }

    /// `(name, size)` of each allocated section, from `readelf -S`.
    pub fn sections(elf: &Path) -> Vec<(String, u64)> {
        let Ok(out) = Command::new("readelf").arg("-SW").arg(elf).output() else { return Vec::new() };
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| {
                let l = l.split_once(']')?.1;
                let f: Vec<&str> = l.split_whitespace().collect();
                (f.len() >= 5 && f[0].starts_with('.'))
                    .then(|| Some((f[0].to_string(), u64::from_str_radix(f[4], 16).ok()?)))?
            })
            .collect()
    }

    /// Total size of the FUNC symbols whose (mangled) name contains any of `crates`.
    pub fn code_size(elf: &Path, crates: &[&str]) -> u64 {
        let Ok(out) = Command::new("readelf").arg("-sW").arg(elf).output() else { return 0 };
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                (f.len() >= 8 && f[3] == "FUNC" && crates.iter().any(|c| f[7].contains(c)))
                    .then(|| f[2].parse::<u64>().ok())
                    .flatten()
            })
            .sum()
    }
}
