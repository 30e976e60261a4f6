//! The `pgmorl` command as a user runs it: `train` end to end on Hopper (tiny settings), resume,
//! `metrics`, and one clear line with exit status 2 for bad arguments.

use std::path::PathBuf;
use std::process::{Command, Output};

fn pgmorl(args: &[&str]) -> Output {
    // No LD_LIBRARY_PATH: the binary finds libtorch through its rpath.
    Command::new(env!("CARGO_BIN_EXE_pgmorl")).args(args).env_remove("LD_LIBRARY_PATH").output().unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgmorl-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Tiny Hopper settings: 2 × 64 steps per iteration, 2 warm-up iterations per weight.
const TINY: &str = "warmup_iterations = 2\ntask_iterations = 1\nnum_tasks = 3\n\
                    [mopg]\nnum_steps = 64\nnum_envs = 2\nminibatches = 2\nepochs = 2\n";

#[test]
fn train_on_hopper_then_resume_and_export() {
    let dir = scratch("hopper");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let run = dir.join("run");
    let (run_s, config_s) = (run.to_str().unwrap(), config.to_str().unwrap());
    // Warm-up (6 weights × 2 iterations × 128 steps) and two generations of 3 tasks, pausing after
    // the warm-up.
    let budget = (6 * 2 * 128 + 2 * 3 * 128).to_string();
    let o = pgmorl(&[
        "train",
        "--env",
        "hopper",
        "--seed",
        "4",
        "--out",
        run_s,
        "--budget",
        &budget,
        "--config",
        config_s,
        "--max-generations",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("paused"), "{}", text(&o));
    assert!(text(&o).contains("--num-env-steps"), "the budget in the reference code's terms: {}", text(&o));
    // MOEA/D from the same warm-up: the warm-up's metrics line is shared, the budget kept.
    let fork = dir.join("fork");
    let fork_s = fork.to_str().unwrap();
    let o = pgmorl(&["train", "--from-warmup", run_s, "--algo", "moead", "--out", fork_s]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("moead on hopper") && text(&o).contains("finished"), "{}", text(&o));
    let o = pgmorl(&["train", "--resume", run_s]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("finished"), "{}", text(&o));
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + 3, "{metrics}");
    let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
    assert_eq!(last[5], budget, "every training step of the budget, no more");
    let forked = std::fs::read_to_string(fork.join("metrics.csv")).unwrap();
    assert_eq!(forked.lines().nth(1), metrics.lines().nth(1));
    assert_eq!(forked.lines().last().unwrap().split(',').nth(5), Some(budget.as_str()));
    // A finished run is no warm-up to fork.
    let o = pgmorl(&["train", "--from-warmup", run_s, "--algo", "ra", "--out", dir.join("late").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("right after the warm-up"), "{}", text(&o));
    // The archive's policies are exportable as they are.
    let csv = std::fs::read_to_string(run.join("objectives.csv")).unwrap();
    let ids: Vec<String> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().to_owned()).collect();
    assert!(!ids.is_empty());
    let family: Vec<String> = ids.iter().map(|id| run.join("policies").join(id).display().to_string()).collect();
    let file = dir.join("set.pgmf");
    let o = pgmorl(&["export", "--env", "hopper", "--family", &family.join(","), "--out", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    // A second train into the same directory is refused with one line and status 2.
    let o = pgmorl(&["train", "--env", "hopper", "--out", run_s, "--config", config_s]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_give_one_line_and_status_2() {
    let dir = scratch("bad");
    let out = dir.join("run");
    let out = out.to_str().unwrap();
    for args in [
        vec!["train", "--env", "hoppr", "--out", out],
        vec!["train", "--env", "hopper", "--out", out, "--algo", "nsga"],
        vec!["train", "--env", "hopper", "--out", out, "--budget", "lots"],
        vec!["train", "--env", "hopper", "--out", out, "--budget", "1000"],
        vec!["train", "--env", "hopper-3obj", "--out", out, "--algo", "pfa"],
        vec!["train", "--env", "hopper", "--out", out, "--config", "/nonexistent.toml"],
        vec!["train", "--resume", "/nonexistent-run"],
        vec!["train", "--from-warmup", "/nonexistent-run", "--out", out],
        vec!["train", "--from-warmup", "/nonexistent-run", "--out", out, "--budget", "5"],
        vec!["metrics", "/nonexistent.csv"],
    ] {
        let o = pgmorl(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new(out).join("checkpoint.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn metrics_of_a_point_file() {
    let dir = scratch("metrics");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("front.csv");
    std::fs::write(&path, "speed,height\n# a comment\n1,3\n2,2\n3,1\n1.5,1.5\n").unwrap();
    let o = pgmorl(&["metrics", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("hypervolume   6.000000e0"), "{out}");
    assert!(out.contains("non-dominated 3"), "{out}");
    // Sparsity of the three non-dominated points: (1 + 1 + 1 + 1) / 2.
    assert!(out.contains("sparsity      2.000000e0"), "{out}");
    let o = pgmorl(&["metrics", path.to_str().unwrap(), "--ref", "1,1"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("hypervolume   1.000000e0"), "{}", text(&o));
    // A ragged file and a reference of the wrong length are errors.
    std::fs::write(&path, "1,3\n2\n").unwrap();
    assert_eq!(pgmorl(&["metrics", path.to_str().unwrap()]).status.code(), Some(2));
    std::fs::write(&path, "1,3\n2,2\n").unwrap();
    assert_eq!(pgmorl(&["metrics", path.to_str().unwrap(), "--ref", "0,0,0"]).status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
