//! `--executor slurm`: a generation's tasks as one job array. Here the Slurm commands are
//! stand-ins (shell scripts that run each array element as a process on this machine, and can
//! lose elements on purpose), so every promise is tested wherever the tests run; `slurm_cluster.rs`
//! runs the same training on a real one-node cluster where one is up.
//!
//! The promises: the same seed gives the same archive as with threads; an element that ends
//! without a result is submitted again, and a task that never gives one is dropped with a message
//! while the generation goes on; a half-written outcome is never read; a controller killed
//! mid-generation is continued with `--resume`, keeping what its array had finished.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use pgmorl_trainer::EnvMaker;
use pgmorl_trainer::evolution::{Algo, Control, Event, RunEnd, RunState, TrainConfig, Trainer};
use pgmorl_trainer::executor::slurm::{Commands, Slurm};
use pgmorl_trainer::executor::{Executor, Threads};
use pgmorl_trainer::testing::{PointMass, comparable, policy_bytes};

const PGMORL: &str = env!("CARGO_BIN_EXE_pgmorl");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgmorl-slurm-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Stand-ins for `sbatch`, `squeue` and `scancel` in `dir/bin`, keeping their state in
/// `dir/state`. `sbatch` starts each array element as a background process; an element whose
/// `state/fail-I` holds a count > 0 is "lost" instead (its count goes down): it leaves a log line
/// and a half-written outcome directory, as a node that died mid-write would; `state/delay-I`
/// holds seconds element I waits before it starts.
struct FakeSlurm {
    bin: PathBuf,
    state: PathBuf,
}

impl FakeSlurm {
    fn new(dir: &Path) -> Self {
        let (bin, state) = (dir.join("bin"), dir.join("state"));
        std::fs::create_dir_all(&bin).unwrap();
        std::fs::create_dir_all(state.join("jobs")).unwrap();
        let s = state.display();
        let sbatch = format!(
            r#"#!/bin/bash
set -eu
state='{s}'
array= output= script=
for a in "$@"; do
  case "$a" in
    --array=*) array=${{a#--array=}} ;;
    --output=*) output=${{a#--output=}} ;;
    --parsable|--job-name=*) ;;
    --*) echo "$a" >> "$state/extra-args" ;;
    *) script=$a ;;
  esac
done
id=$(cat "$state/next" 2>/dev/null || echo 100)
echo $((id + 1)) > "$state/next"
echo "$array" >> "$state/submissions"
mkdir -p "$state/jobs/$id"
IFS=, read -ra idx <<< "$array"
for i in "${{idx[@]}}"; do
  out=${{output//%A/$id}}
  out=${{out//%a/$i}}
  n=$(cat "$state/fail-$i" 2>/dev/null || echo 0)
  if [ "$n" -gt 0 ]; then
    echo $((n - 1)) > "$state/fail-$i"
    echo "slurmstepd: error: *** JOB ${{id}}_$i ON node0 CANCELLED DUE TO NODE FAILURE ***" > "$out"
    mkdir -p "$(dirname "$out")/outcome.partial-999"
    echo '{{"format": "pgmorl-slurm/1", "ind' > "$(dirname "$out")/outcome.partial-999/outcome.json"
    continue
  fi
  d=$(cat "$state/delay-$i" 2>/dev/null || echo 0)
  SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_JOB_ID=$id setsid sh -c 'sleep "$1"; exec sh "$2"' sh "$d" "$script" > "$out" 2>&1 < /dev/null &
  echo $! > "$state/jobs/$id/$i"
done
echo "$id"
"#
        );
        // A process counts while it exists and is no zombie (nobody may reap it here).
        let squeue = format!(
            r#"#!/bin/bash
state='{s}'
id=$3
for f in "$state/jobs/$id"/*; do
  [ -e "$f" ] || continue
  pid=$(cat "$f")
  st=$(awk '{{print $3}}' "/proc/$pid/stat" 2>/dev/null || true)
  if [ -n "$st" ] && [ "$st" != Z ]; then echo "${{id}}_$(basename "$f")"; fi
done
"#
        );
        let scancel = format!(
            r#"#!/bin/bash
state='{s}'
for f in "$state/jobs/$1"/*; do
  [ -e "$f" ] || continue
  kill -KILL -- "-$(cat "$f")" 2>/dev/null || true
done
echo "$1" >> "$state/cancelled"
"#
        );
        for (name, text) in [("sbatch", sbatch), ("squeue", squeue), ("scancel", scancel)] {
            let path = bin.join(name);
            std::fs::write(&path, text).unwrap();
            Command::new("chmod").arg("+x").arg(&path).status().unwrap();
        }
        Self { bin, state }
    }

    fn commands(&self) -> Commands {
        Commands { sbatch: self.bin.join("sbatch"), squeue: self.bin.join("squeue"), scancel: self.bin.join("scancel") }
    }

    /// Delays element `index` by `seconds` before it starts (0: no delay).
    fn delay(&self, index: usize, seconds: u64) {
        std::fs::write(self.state.join(format!("delay-{index}")), seconds.to_string()).unwrap();
    }

    /// Loses the next `times` submissions of element `index`.
    fn lose(&self, index: usize, times: usize) {
        std::fs::write(self.state.join(format!("fail-{index}")), times.to_string()).unwrap();
    }

    fn read(&self, name: &str) -> String {
        std::fs::read_to_string(self.state.join(name)).unwrap_or_default()
    }
}

fn drive(trainer: &mut Trainer<'_>, executor: &dyn Executor) -> (RunEnd, Vec<String>) {
    let stop = AtomicBool::new(false);
    let mut warnings = Vec::new();
    let mut on_event = |e: Event<'_>| {
        if let Event::Warning(w) = e {
            warnings.push(w.to_owned());
        }
    };
    let mut control = Control {
        stop: &stop,
        max_generations: None,
        time_limit: None,
        on_iteration: &|_, _| {},
        on_event: &mut on_event,
    };
    (trainer.run(executor, &mut control).unwrap(), warnings)
}

fn train_with(dir: &Path, executor: &dyn Executor, seed: u64) -> (RunState, Vec<String>) {
    let maker: &EnvMaker = &PointMass::boxed;
    let mut t =
        Trainer::create(dir, "point-mass", Algo::Pgmorl, seed, TrainConfig::for_env("point-mass"), maker).unwrap();
    let (end, warnings) = drive(&mut t, executor);
    assert_eq!(end, RunEnd::Finished);
    (t.state().clone(), warnings)
}

fn slurm_for(run: &Path, fake: &FakeSlurm) -> Slurm {
    Slurm::new(run.join("slurm"), "point-mass", PGMORL).commands(fake.commands()).poll(Duration::from_millis(50))
}

#[test]
fn the_same_seed_gives_the_same_archive_through_slurm_as_with_threads() {
    let root = scratch("same");
    let fake = FakeSlurm::new(&root);
    let (threads, slurm) = (root.join("threads"), root.join("slurm-run"));
    let (a, _) = train_with(&threads, &Threads::new(2), 21);
    let executor = slurm_for(&slurm, &fake).sbatch_args(vec!["--partition=debug".into(), "--cpus-per-task=1".into()]);
    let (b, warnings) = train_with(&slurm, &executor, 21);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(comparable(&a), comparable(&b));
    assert_eq!(policy_bytes(&threads, &a), policy_bytes(&slurm, &b));
    // One array per generation, every task in it; the user's options reached sbatch.
    let submissions = fake.read("submissions");
    assert_eq!(submissions.lines().count() as u64, b.generation, "{submissions}");
    for (line, m) in submissions.lines().zip(&b.metrics) {
        assert_eq!(line, (0..m.tasks).map(|i| i.to_string()).collect::<Vec<_>>().join(","));
    }
    assert!(fake.read("extra-args").contains("--partition=debug"));
    // Only the last generation's directory is left.
    let gens: Vec<_> = std::fs::read_dir(slurm.join("slurm")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(gens, [std::ffi::OsString::from(format!("gen-{}", b.generation - 1))]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_lost_element_is_submitted_again_and_a_hopeless_one_is_dropped() {
    let root = scratch("lost");
    let fake = FakeSlurm::new(&root);
    let (threads, slurm) = (root.join("threads"), root.join("slurm-run"));
    // Element 2 is lost once (in the warm-up): resubmitted, the run is the threads run.
    fake.lose(2, 1);
    let (a, _) = train_with(&threads, &Threads::new(2), 5);
    let (b, warnings) = train_with(&slurm, &slurm_for(&slurm, &fake), 5);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(comparable(&a), comparable(&b));
    assert_eq!(fake.read("submissions").lines().nth(1), Some("2"));

    // Element 3 (of the generations after the warm-up, which has 3 tasks) never comes back:
    // dropped after 2 submissions, with the log's last line in the warning; nothing of it reaches
    // the archive, the run goes on.
    let root2 = scratch("hopeless");
    let fake = FakeSlurm::new(&root2);
    fake.lose(3, 1000);
    let dir = root2.join("run");
    let (c, warnings) = train_with(&dir, &slurm_for(&dir, &fake).attempts(2), 5);
    assert!(c.generation >= 3);
    let drops: Vec<&String> =
        warnings.iter().filter(|w| w.contains("task 3 dropped: no result from Slurm after 2 submission(s)")).collect();
    assert_eq!(drops.len() as u64, c.generation - 1, "{warnings:?}");
    assert!(drops[0].contains("NODE FAILURE"), "{}", drops[0]);
    assert!(c.metrics.iter().skip(1).all(|m| m.dropped == 1), "{:?}", c.metrics);
    let submissions = fake.read("submissions");
    assert_eq!(submissions.lines().filter(|l| *l == "3").count() as u64, c.generation - 1, "{submissions}");
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_dir_all(&root2);
}

fn pgmorl(args: &[&str], path: &Path) -> std::process::Output {
    let path = format!("{}:{}", path.display(), std::env::var("PATH").unwrap_or_default());
    Command::new(PGMORL).args(args).env("PATH", path).env_remove("LD_LIBRARY_PATH").output().unwrap()
}

#[test]
fn a_controller_killed_mid_generation_resumes_to_the_same_archive() {
    let root = scratch("killed");
    let fake = FakeSlurm::new(&root);
    let (threads, slurm) = (root.join("threads"), root.join("slurm-run"));
    let (t, s) = (threads.to_str().unwrap(), slurm.to_str().unwrap());
    let common = ["train", "--env", "point-mass", "--seed", "9"];
    let out = pgmorl(&[&common[..], &["--out", t]].concat(), &fake.bin);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // The controller, killed (SIGKILL: no chance to save) once generation 2's array is submitted.
    let path = format!("{}:{}", fake.bin.display(), std::env::var("PATH").unwrap_or_default());
    let mut child = Command::new(PGMORL)
        .args([&common[..], &["--out", s, "--executor", "slurm"]].concat())
        .env("PATH", path)
        .env_remove("LD_LIBRARY_PATH")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let jobs = slurm.join("slurm/gen-2/jobs.txt");
    let start = Instant::now();
    while !jobs.exists() {
        assert!(start.elapsed() < Duration::from_secs(120), "generation 2 was never submitted");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before generation 2");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let out = pgmorl(&["train", "--resume", s, "--executor", "slurm"], &fake.bin);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The killed controller's array was cancelled, generation 2 planned and submitted again.
    assert!(!fake.read("cancelled").is_empty());
    for f in ["objectives.csv", "population.csv", "history.jsonl"] {
        let (x, y) = (std::fs::read(threads.join(f)).unwrap(), std::fs::read(slurm.join(f)).unwrap());
        assert!(x == y, "{f} differs from the threads run");
    }
    let read =
        |d: &Path| serde_json::from_str::<RunState>(&std::fs::read_to_string(d.join("checkpoint.json")).unwrap());
    assert_eq!(comparable(&read(&threads).unwrap()), comparable(&read(&slurm).unwrap()));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_executor_arguments_give_one_line_and_exit_2() {
    let root = scratch("args");
    let out = root.join("run");
    let o = out.to_str().unwrap();
    for args in [
        vec!["train", "--env", "point-mass", "--out", o, "--executor", "cloud"],
        vec!["train", "--env", "point-mass", "--out", o, "--slurm-arg=--partition=x"],
        vec!["train", "--env", "point-mass", "--out", o, "--executor", "slurm", "--slurm-attempts", "0"],
    ] {
        let r = pgmorl(&args, Path::new("/nonexistent"));
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    // Slurm missing: a clear error naming sbatch, not a hang.
    let empty = root.join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let r = Command::new(PGMORL)
        .args(["train", "--env", "point-mass", "--out", o, "--executor", "slurm"])
        .env("PATH", &empty)
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("sbatch") && err.contains("Slurm"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_interrupted_generation_keeps_its_finished_outcomes() {
    // Ctrl-C while the array runs: its elements are cancelled and the run stops resumably; the
    // resumed run keeps the outcome that was finished, runs the rest, and is the uninterrupted run.
    let root = scratch("interrupt");
    let fake = FakeSlurm::new(&root);
    let (threads, slurm) = (root.join("threads"), root.join("slurm-run"));
    let (a, _) = train_with(&threads, &Threads::new(2), 13);
    let maker: &EnvMaker = &PointMass::boxed;
    let executor = slurm_for(&slurm, &fake);
    let config = TrainConfig::for_env("point-mass");
    let mut t = Trainer::create(&slurm, "point-mass", Algo::Pgmorl, 13, config, maker).unwrap();
    let stop = AtomicBool::new(false);
    let mut on_event = |_: Event<'_>| {};
    let mut control = Control {
        stop: &stop,
        max_generations: Some(1),
        time_limit: None,
        on_iteration: &|_, _| {},
        on_event: &mut on_event,
    };
    assert_eq!(t.run(&executor, &mut control).unwrap(), RunEnd::Paused);
    // Generation 1: task 0 runs at once, the others wait; Ctrl-C once task 0's outcome is there.
    (1..4).for_each(|i| fake.delay(i, 30));
    let done = slurm.join("slurm/gen-1/task-0/outcome/outcome.json");
    let end = std::thread::scope(|scope| {
        scope.spawn(|| {
            let start = Instant::now();
            while !done.exists() && start.elapsed() < Duration::from_secs(60) {
                std::thread::sleep(Duration::from_millis(10));
            }
            stop.store(true, Ordering::Relaxed);
        });
        let mut control = Control {
            stop: &stop,
            max_generations: None,
            time_limit: None,
            on_iteration: &|_, _| {},
            on_event: &mut on_event,
        };
        t.run(&executor, &mut control).unwrap()
    });
    assert_eq!(end, RunEnd::Interrupted);
    assert!(done.exists());
    assert_eq!(fake.read("cancelled").lines().count(), 1);
    drop(t);
    (1..4).for_each(|i| fake.delay(i, 0));
    let mut t = Trainer::resume(&slurm, maker).unwrap();
    assert_eq!(drive(&mut t, &executor).0, RunEnd::Finished);
    assert_eq!(comparable(&a), comparable(t.state()));
    assert_eq!(policy_bytes(&threads, &a), policy_bytes(&slurm, t.state()));
    // Generation 1 again: only the tasks without an outcome.
    assert_eq!(fake.read("submissions").lines().nth(2), Some("1,2,3"));
    let _ = std::fs::remove_dir_all(&root);
}
