//! `pgmorl train --executor slurm` on a real Slurm cluster: `scripts/slurm-cluster start` brings
//! up a one-node cluster (Debian's slurm-wlm and munge; root only), `scripts/test` and CI start it.
//! Where no cluster answers, the test says so and passes without running: it cannot start one.

use std::path::Path;
use std::process::Command;

const PGMORL: &str = env!("CARGO_BIN_EXE_pgmorl");

fn cluster_is_up() -> Result<(), String> {
    match Command::new("sinfo").args(["-h", "-o", "%T"]).output() {
        Err(e) => Err(format!("no sinfo ({e})")),
        Ok(o) if !o.status.success() => Err(format!("sinfo failed: {}", String::from_utf8_lossy(&o.stderr).trim())),
        Ok(o) => {
            let states = String::from_utf8_lossy(&o.stdout).to_string();
            if states.lines().any(|s| s.starts_with("idle") || s.starts_with("mix") || s.starts_with("alloc")) {
                Ok(())
            } else {
                Err(format!("no node is up (sinfo: {:?})", states.trim()))
            }
        }
    }
}

#[test]
fn a_tiny_training_through_a_real_cluster_is_the_threads_training() {
    if let Err(why) = cluster_is_up() {
        eprintln!("SKIPPED: no Slurm cluster here: {why}; as root, `scripts/slurm-cluster start` starts one");
        return;
    }
    let root = std::env::temp_dir().join(format!("pgmorl-slurm-cluster-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (threads, slurm) = (root.join("threads"), root.join("slurm"));
    let run = |out: &Path, extra: &[&str]| {
        let o = Command::new(PGMORL)
            .args(["train", "--env", "point-mass", "--seed", "4", "--out", out.to_str().unwrap()])
            .args(extra)
            .env_remove("LD_LIBRARY_PATH")
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "{text}");
        text
    };
    run(&threads, &[]);
    let text = run(&slurm, &["--executor", "slurm", "--slurm-arg=--cpus-per-task=1", "--slurm-arg=--time=10"]);
    assert!(!text.contains("dropped"), "{text}");
    for f in ["objectives.csv", "population.csv", "history.jsonl"] {
        let (a, b) = (std::fs::read(threads.join(f)).unwrap(), std::fs::read(slurm.join(f)).unwrap());
        assert!(a == b, "{f} differs between the executors:\n{text}");
    }
    // The elements really ran under Slurm: their logs carry Slurm's job ids.
    let generation = std::fs::read_dir(slurm.join("slurm")).unwrap().next().unwrap().unwrap().path();
    let jobs = std::fs::read_to_string(generation.join("jobs.txt")).unwrap();
    assert!(!jobs.trim().is_empty());
    let _ = std::fs::remove_dir_all(&root);
}
