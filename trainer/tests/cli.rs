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
    // A fork may change selection settings only: a budget is refused with one line.
    let selection = dir.join("selection.toml");
    std::fs::write(&selection, "tie_break = \"nearest\"\nbudget = 5\n").unwrap();
    let refused = dir.join("refused");
    let o = pgmorl(&[
        "train",
        "--from-warmup",
        run_s,
        "--algo",
        "pgmorl",
        "--out",
        refused.to_str().unwrap(),
        "--config",
        selection.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(err.trim().lines().count() == 1 && err.contains("budget shaped the warm-up"), "{err}");
    assert!(!refused.exists());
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

#[test]
fn export_of_an_analysed_run_keeps_its_promises() {
    let dir = scratch("export-run");
    let run = dir.join("run");
    let run_s = run.to_str().unwrap();
    let o = pgmorl(&["train", "--env", "point-mass", "--seed", "3", "--out", run_s]);
    assert!(o.status.success(), "{}", text(&o));
    let file = dir.join("set.pgmf");
    let file_s = file.to_str().unwrap();
    // No analysis yet: one line that says what to run.
    let o = pgmorl(&["export", run_s, "--out", file_s]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("pgmorl analyze"), "{}", text(&o));
    // An analysis by hand (`pgmorl analyze` has its own tests): the archive split in two families.
    let checkpoint: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).unwrap()).unwrap();
    let mut archive: Vec<(u64, Vec<f64>)> = checkpoint["archive"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let objectives = a["objectives"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            (a["policy"].as_u64().unwrap(), objectives)
        })
        .collect();
    assert!(archive.len() >= 2, "the tiny run should archive several policies");
    archive.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    let half = archive.len() / 2;
    let family = |part: &[(u64, Vec<f64>)]| {
        let ids: Vec<u64> = part.iter().map(|a| a.0).collect();
        let simplices: Vec<[u16; 2]> = (1..ids.len() as u16).map(|i| [i - 1, i]).collect();
        serde_json::json!({ "anchors": ids, "simplices": simplices })
    };
    let analysis = serde_json::json!({
        "format": "pgmorl-analysis/1",
        "families": [family(&archive[..half]), family(&archive[half..])],
    });
    std::fs::write(run.join("analysis.json"), analysis.to_string()).unwrap();
    // With the run's own number of evaluation episodes and seed, the measured objectives are the
    // archived ones: the file promises what the run measured.
    let episodes = checkpoint["config"]["mopg"]["eval_episodes"].as_u64().unwrap().to_string();
    let o = pgmorl(&["export", run_s, "--out", file_s, "--episodes", &episodes]);
    assert!(o.status.success(), "{}", text(&o));
    let bytes = pgmorl_format::AlignedBytes::new(&std::fs::read(&file).unwrap());
    let parsed = pgmorl_format::FamilyFile::parse(bytes.as_bytes()).unwrap();
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("set.pgmf.json")).unwrap()).unwrap();
    assert_eq!(sidecar["episodes"].as_u64().unwrap().to_string(), episodes);
    let rows = sidecar["anchors"].as_array().unwrap();
    assert_eq!(rows.len(), parsed.num_anchors());
    let r = parsed.reference_point();
    for a in 0..parsed.num_anchors() {
        let f = parsed.anchor(a).unwrap().objectives;
        // Strictly below every anchor, and no anchor dominated by another.
        assert!(f.iter().zip(r).all(|(f, r)| f > r), "anchor {a}: {f:?} against reference {r:?}");
        for b in 0..parsed.num_anchors() {
            let g = parsed.anchor(b).unwrap().objectives;
            assert!(!(g.iter().zip(f).all(|(g, f)| g >= f) && g != f), "anchor {b} dominates anchor {a}");
        }
    }
    for row in rows.iter().filter(|r| !r["policy"].is_null()) {
        let measured: Vec<f64> = row["objectives"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let archived: Vec<f64> = row["archived"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        for (m, a) in measured.iter().zip(&archived) {
            assert!(
                (m - a).abs() <= 1e-9 * a.abs().max(1.0),
                "the run's own episodes give the archived F(π): {measured:?} {archived:?}"
            );
        }
    }
    // Every simplex tried was probed at its centre and halfway to each vertex; the file holds
    // exactly those whose worst blend is within the tolerance (2 %), and each one that missed was
    // split (its two parts follow, one depth deeper) or left out.
    let simplex_count = |f: &pgmorl_format::FamilyFile<'_>| f.families().map(|x| x.num_simplices()).sum::<usize>();
    let checks = sidecar["simplices"].as_array().unwrap();
    assert!(parsed.num_families() >= 1);
    for c in checks {
        let points = c["points"].as_array().unwrap();
        assert_eq!(points.len(), 3, "{c}");
        let worst = points.iter().map(|p| p["error"].as_f64().unwrap()).fold(0.0, f64::max);
        assert_eq!(c["error"].as_f64().unwrap(), worst);
        assert_eq!(c["kept"].as_bool().unwrap(), worst <= 0.02, "{c}");
        assert_eq!(c["kept"].as_bool().unwrap(), c["outcome"] == "kept", "{c}");
        assert!(c["depth"].as_u64().unwrap() <= 2, "{c}");
    }
    let count = |outcome: &str, depth: u64| {
        checks.iter().filter(|c| c["outcome"] == outcome && c["depth"].as_u64() == Some(depth)).count()
    };
    for depth in 0..2 {
        let parts = checks.iter().filter(|c| c["depth"].as_u64() == Some(depth + 1)).count();
        assert_eq!(parts, 2 * count("split", depth), "a split segment has two parts");
    }
    assert_eq!(count("split", 2), 0, "--refine-depth 2: no split at the last depth");
    let kept = checks.iter().filter(|c| c["kept"].as_bool().unwrap()).count();
    assert_eq!(simplex_count(&parsed), kept);
    // A measured blend is, in the file, the blend of the archived policies it names.
    let record = |a: usize| {
        let x = parsed.anchor(a).unwrap();
        x.record.to_vec()
    };
    for (a, row) in rows.iter().enumerate().filter(|(_, r)| r["policy"].is_null()) {
        let parts = row["blend_of"].as_array().unwrap();
        assert!(parts.len() >= 2, "{row}");
        let mut expected = vec![0.0f64; record(a).len()];
        for part in parts {
            let (id, c) = (part[0].as_u64().unwrap(), part[1].as_f64().unwrap());
            let b = rows.iter().position(|r| r["policy"].as_u64() == Some(id)).expect("its policies are anchors");
            for (e, v) in expected.iter_mut().zip(record(b)) {
                *e += c * f64::from(v);
            }
        }
        for (e, v) in expected.iter().zip(record(a)) {
            assert!((e - f64::from(v)).abs() <= 1e-5 * e.abs().max(1.0), "blend {a}: {e} against {v}");
        }
    }
    let policies = rows.iter().filter(|r| !r["policy"].is_null()).count();
    // With no tolerance at all, only exact blends would stay: none do, the anchors remain.
    let strict = dir.join("strict.pgmf");
    let o = pgmorl(&[
        "export",
        run_s,
        "--out",
        strict.to_str().unwrap(),
        "--episodes",
        &episodes,
        "--simplex-tolerance",
        "0",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let strict_bytes = pgmorl_format::AlignedBytes::new(&std::fs::read(&strict).unwrap());
    let strict_file = pgmorl_format::FamilyFile::parse(strict_bytes.as_bytes()).unwrap();
    assert_eq!((simplex_count(&strict_file), strict_file.num_anchors()), (0, policies));
    for bad in ["-1", "nan"] {
        let o = pgmorl(&["export", run_s, "--out", file_s, "--simplex-tolerance", bad]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    }
    // `--max-spread`: an anchor whose episodes spread more (‖sd‖/‖mean‖) is dropped, and dominates
    // nothing; the others stay. Five episodes each, the limit halfway between the extremes.
    let spread_of = |row: &serde_json::Value| {
        let norm = |k: &str| row[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
        norm("sd") / norm("objectives")
    };
    let wide = dir.join("wide.pgmf");
    let o = pgmorl(&["export", run_s, "--out", wide.to_str().unwrap(), "--episodes", "5", "--simplex-tolerance", "0"]);
    assert!(o.status.success(), "{}", text(&o));
    let wide_side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("wide.pgmf.json")).unwrap()).unwrap();
    assert!(wide_side["max_spread"].is_null());
    let spreads: Vec<(u64, f64)> = wide_side["anchors"]
        .as_array()
        .unwrap()
        .iter()
        .chain(wide_side["dropped"].as_array().unwrap())
        .map(|r| (r["policy"].as_u64().unwrap(), spread_of(r)))
        .collect();
    let (lo, hi) = spreads.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &(_, s)| (lo.min(s), hi.max(s)));
    assert!(hi > lo, "five noisy episodes spread: {spreads:?}");
    let limit = 0.5 * (lo + hi);
    let tight = dir.join("tight.pgmf");
    let o = pgmorl(&[
        "export",
        run_s,
        "--out",
        tight.to_str().unwrap(),
        "--episodes",
        "5",
        "--simplex-tolerance",
        "0",
        "--max-spread",
        &(100.0 * limit).to_string(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let tight_side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tight.pgmf.json")).unwrap()).unwrap();
    assert!((tight_side["max_spread"].as_f64().unwrap() - limit).abs() < 1e-12);
    let kept: Vec<u64> =
        tight_side["anchors"].as_array().unwrap().iter().map(|r| r["policy"].as_u64().unwrap()).collect();
    assert!(!kept.is_empty());
    for &(id, s) in &spreads {
        if s > limit {
            assert!(!kept.contains(&id), "policy {id} spreads {s} > {limit} and is kept");
        }
    }
    for row in tight_side["anchors"].as_array().unwrap() {
        assert!(spread_of(row) <= limit, "{row}");
    }
    for bad in ["0", "-1", "nan"] {
        let o = pgmorl(&["export", run_s, "--out", file_s, "--max-spread", bad]);
        assert_eq!(o.status.code(), Some(2), "--max-spread {bad}: {}", text(&o));
    }
    let o = pgmorl(&["export", run_s, "--out", file_s, "--deterministic-reset", "--noisy-reset"]);
    assert_eq!(o.status.code(), Some(2), "one reset or the other: {}", text(&o));
    // The point mass has no deterministic reset: its run is exported from the noisy one either way.
    let o = pgmorl(&["export", run_s, "--out", strict.to_str().unwrap(), "--episodes", &episodes, "--noisy-reset"]);
    assert!(o.status.success(), "{}", text(&o));
    let noisy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("strict.pgmf.json")).unwrap()).unwrap();
    assert_eq!(noisy["deterministic_reset"], false);
    assert!(noisy["anchors"].as_array().unwrap().len() >= policies);
    // `verify` runs the runtime at the anchors and at points along the file's front.
    let o = pgmorl(&["verify", file_s, "--env", "point-mass", "--points", "6", "--episodes", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("anchors alone") && out.contains("relative error over"), "{out}");
    if parsed.family(0).unwrap().num_simplices() + parsed.family(1).map_or(0, |f| f.num_simplices()) > 0 {
        assert!(out.contains("relative error over 6 points"), "{out}");
    }
    for args in [
        vec!["verify", file_s, "--env", "hopper"],
        vec!["verify", "/nonexistent.pgmf", "--env", "point-mass"],
        vec!["verify", file_s, "--env", "point-mass", "--episodes", "0"],
    ] {
        let o = pgmorl(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert_eq!(String::from_utf8_lossy(&o.stderr).trim().lines().count(), 1, "{args:?}: {}", text(&o));
    }
    // A policy the archive does not hold, and a deterministic reset the test problem lacks.
    let mut bad = analysis.clone();
    bad["families"][0]["anchors"][0] = serde_json::json!(999_999);
    std::fs::write(run.join("analysis.json"), bad.to_string()).unwrap();
    let o = pgmorl(&["export", run_s, "--out", file_s]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    std::fs::write(run.join("analysis.json"), analysis.to_string()).unwrap();
    let o = pgmorl(&["export", run_s, "--out", file_s, "--deterministic-reset"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(String::from_utf8_lossy(&o.stderr).trim().lines().count(), 1, "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_a_run_and_learning_curves() {
    let dir = scratch("plot");
    let run = dir.join("run");
    let run_s = run.to_str().unwrap();
    assert!(pgmorl(&["train", "--env", "point-mass", "--seed", "2", "--out", run_s]).status.success());
    let o = pgmorl(&["plot", run_s]);
    assert!(o.status.success(), "{}", text(&o));
    for stem in ["front", "hypervolume", "sparsity"] {
        for ext in ["svg", "png"] {
            let path = run.join("plots").join(format!("{stem}.{ext}"));
            let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(bytes.len() > 1000, "{} is nearly empty", path.display());
            if ext == "png" {
                assert_eq!(&bytes[..4], b"\x89PNG");
            }
        }
    }
    // With the analysis: the embedding too.
    assert!(pgmorl(&["analyze", run_s]).status.success());
    let o = pgmorl(&["plot", run_s, "--out", dir.join("p").to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(dir.join("p/embedding.png").is_file() && dir.join("p/front.svg").is_file());
    // Learning curves of an experiment, and a malformed file.
    let curves = dir.join("curves.csv");
    std::fs::write(
        &curves,
        "problem,algo,seed,generation,train_steps,hypervolume,sparsity\n\
         hopper,pgmorl,1,0,100,5.0,1.0\nhopper,pgmorl,1,1,200,6.0,1.0\nhopper,ra,1,0,100,5.0,2.0\nhopper,ra,1,1,200,5.5,2.0\n",
    )
    .unwrap();
    let o = pgmorl(&["plot", "--curves", curves.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(dir.join("hv-hopper.png").is_file() && dir.join("hv-hopper.svg").is_file());
    std::fs::write(&curves, "problem,algo\nhopper,pgmorl\n").unwrap();
    let o = pgmorl(&["plot", "--curves", curves.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = pgmorl(&["plot", "/nonexistent-run"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    // A gait: the trained Hopper file the firmware embeds, at a speed-heavy preference.
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware-example/families/hopper.pgmf");
    let gif = dir.join("gait.gif");
    let gif_s = gif.to_str().unwrap();
    let o = pgmorl(&["render", file, "--env", "hopper", "--weight", "0.8,0.2", "--out", gif_s, "--steps", "40"]);
    assert!(o.status.success(), "{}", text(&o));
    let bytes = std::fs::read(&gif).unwrap();
    assert!(bytes.starts_with(b"GIF89a") && bytes.len() > 10_000, "{} bytes", bytes.len());
    for args in [
        vec!["render", file, "--env", "ant", "--out", gif_s],
        vec!["render", file, "--env", "walker2d", "--out", gif_s],
        vec!["render", file, "--env", "hopper", "--weight", "0,0", "--out", gif_s],
    ] {
        let o = pgmorl(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
    }
    // The file was exported from a Hopper run (MuJoCo's soft contacts, the default): evaluating it
    // with rapier's contacts is allowed, and says so; on its own environment (also under the former
    // name of MuJoCo's contacts), nothing is said.
    for (env, warned) in [("hopper-rapier-contacts", true), ("hopper", false), ("hopper-mujoco-contacts", false)] {
        let o = pgmorl(&["eval", file, "--env", env, "--weight", "0.8,0.2", "--episodes", "1"]);
        assert!(o.status.success(), "{env}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.contains("warning: ") && err.contains("exported from a run on hopper;"), warned, "{env}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
