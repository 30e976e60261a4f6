//! The PGMORL loop end to end on the point-mass problem: the archive it finds, the budget it keeps,
//! resuming bit for bit, dropping a diverging task, the baselines, and the `pgmorl train` command.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use pgmorl_trainer::evolution::{Algo, Control, Event, RunEnd, RunState, TrainConfig, Trainer};
use pgmorl_trainer::executor::{Executor, TaskContext, TaskOutcome, TaskSpec, Threads};
use pgmorl_trainer::metrics::dominates;
use pgmorl_trainer::mopg;
use pgmorl_trainer::testing::{PointMass, comparable, policy_bytes};
use pgmorl_trainer::{EnvMaker, Policy, evolution};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgmorl-train-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Runs (or continues) a trainer to its end or `max_generations`, collecting warnings.
fn drive(trainer: &mut Trainer<'_>, executor: &dyn Executor, max_generations: Option<u64>) -> (RunEnd, Vec<String>) {
    let stop = AtomicBool::new(false);
    let mut warnings = Vec::new();
    let mut on_event = |e: Event<'_>| {
        if let Event::Warning(w) = e {
            warnings.push(w.to_owned());
        }
    };
    let mut control =
        Control { stop: &stop, max_generations, time_limit: None, on_iteration: &|_, _| {}, on_event: &mut on_event };
    let end = trainer.run(executor, &mut control).unwrap();
    (end, warnings)
}

fn train(dir: &Path, algo: Algo, seed: u64, config: TrainConfig) -> RunState {
    let maker: &EnvMaker = &PointMass::boxed;
    let mut t = Trainer::create(dir, "point-mass", algo, seed, config, maker).unwrap();
    let (end, _) = drive(&mut t, &Threads::new(2), None);
    assert_eq!(end, RunEnd::Finished);
    t.state().clone()
}

#[test]
fn pgmorl_finds_a_nondominated_archive_within_the_budget() {
    let dir = scratch("archive");
    let config = TrainConfig::for_env("point-mass");
    let budget = config.budget;
    let s = train(&dir, Algo::Pgmorl, 3, config);
    // The budget is never exceeded, and the last generation used what was left.
    assert!(s.train_steps <= budget && s.train_steps + s.metrics.last().unwrap().tasks as u64 * 200 > budget);
    assert_eq!(s.metrics.len() as u64, s.generation);
    assert!(s.generation >= 3, "warm-up and at least two generations: {}", s.generation);
    assert!(s.eval_steps > 0);
    // EP: non-empty, non-dominated, above the reference, and better than the warm-up's.
    assert!(s.archive.len() >= 3, "archive of {}", s.archive.len());
    for a in &s.archive {
        assert!(!s.archive.iter().any(|b| dominates(&b.objectives, &a.objectives)), "{a:?} is dominated");
        assert!(a.objectives.iter().all(|v| v.is_finite() && *v >= -60.0));
    }
    let hv: Vec<f64> = s.metrics.iter().map(|m| m.hypervolume).collect();
    assert!(hv.windows(2).all(|w| w[1] >= w[0]), "EP's hypervolume never falls: {hv:?}");
    assert!(hv.last() > hv.first(), "the evolutionary stage improved on the warm-up: {hv:?}");
    // Every archived policy loads and evaluates to exactly its recorded objectives.
    for a in &s.archive {
        let p = Policy::load(&evolution::policy_dir(&dir, a.policy)).unwrap();
        assert_eq!(p.meta().objectives.as_ref(), Some(&a.objectives));
    }
    // The run directory's files.
    for f in ["config.toml", "checkpoint.json", "objectives.csv", "population.csv", "metrics.csv", "history.jsonl"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("objectives.csv")).unwrap();
    assert_eq!(csv.lines().count(), s.archive.len() + 1);
    let history = std::fs::read_to_string(dir.join("history.jsonl")).unwrap();
    assert_eq!(history.lines().count(), s.history.len());
    // Policies no longer in the archive or population were removed.
    let on_disk = std::fs::read_dir(dir.join("policies")).unwrap().count();
    let kept: std::collections::BTreeSet<u64> = s.archive.iter().chain(&s.population).map(|m| m.policy).collect();
    assert_eq!(on_disk, kept.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn archived_objectives_are_the_policies_evaluation() {
    // F(π) of an archived policy, re-evaluated with the run's evaluation episodes, is what the
    // run recorded: the archive holds measured points, not estimates.
    let dir = scratch("reevaluate");
    let s = train(&dir, Algo::Pgmorl, 5, TrainConfig::for_env("point-mass"));
    let maker: &EnvMaker = &PointMass::boxed;
    let reevaluated: Vec<Vec<f64>> = s
        .archive
        .iter()
        .map(|a| {
            let p = Policy::load(&evolution::policy_dir(&dir, a.policy)).unwrap();
            mopg::evaluate(&p, maker, s.config.mopg.eval_episodes, evolution::eval_seed(s.seed)).unwrap()
        })
        .collect();
    let recorded: Vec<Vec<f64>> = s.archive.iter().map(|a| a.objectives.clone()).collect();
    assert_eq!(reevaluated, recorded);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_continues_bit_for_bit() {
    let (a, b) = (scratch("whole"), scratch("resumed"));
    let config = TrainConfig::for_env("point-mass");
    let whole = train(&a, Algo::Pgmorl, 7, config.clone());
    let maker: &EnvMaker = &PointMass::boxed;
    {
        let mut t = Trainer::create(&b, "point-mass", Algo::Pgmorl, 7, config, maker).unwrap();
        assert_eq!(drive(&mut t, &Threads::new(1), Some(2)).0, RunEnd::Paused);
        assert_eq!(t.state().generation, 2);
    }
    // A new process would start here: only the directory carries over.
    let mut t = Trainer::resume(&b, maker).unwrap();
    assert_eq!(t.state().generation, 2);
    assert_eq!(drive(&mut t, &Threads::new(2), None).0, RunEnd::Finished);
    assert_eq!(comparable(t.state()), comparable(&whole));
    assert_eq!(policy_bytes(&b, t.state()), policy_bytes(&a, &whole));
    // Creating a run over an existing one is refused.
    assert!(Trainer::create(&b, "point-mass", Algo::Pgmorl, 7, TrainConfig::for_env("point-mass"), maker).is_err());
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn a_run_forked_from_the_warmup_is_the_run_from_scratch() {
    let config = TrainConfig::for_env("point-mass");
    let maker: &EnvMaker = &PointMass::boxed;
    // One warm-up (made under RANDOM) serves every algorithm.
    let src = scratch("fork-warmup");
    {
        let mut t = Trainer::create(&src, "point-mass", Algo::Random, 11, config.clone(), maker).unwrap();
        assert_eq!(drive(&mut t, &Threads::new(2), Some(1)).0, RunEnd::Paused);
    }
    for (algo, name) in [(Algo::Ra, "ra"), (Algo::Pgmorl, "pgmorl"), (Algo::Pfa, "pfa")] {
        let (a, b) = (scratch(&format!("fork-whole-{name}")), scratch(&format!("fork-{name}")));
        let whole = train(&a, algo, 11, config.clone());
        let mut t = Trainer::from_warmup(&src, &b, algo, None, maker).unwrap();
        assert_eq!((t.state().generation, t.state().algo), (1, algo));
        assert_eq!(drive(&mut t, &Threads::new(1), None).0, RunEnd::Finished);
        assert_eq!(comparable(t.state()), comparable(&whole), "{name}");
        assert_eq!(policy_bytes(&b, t.state()), policy_bytes(&a, &whole), "{name}");
        // A run past its warm-up is no source; the output must be a new directory.
        let Err(err) = Trainer::from_warmup(&a, &scratch("fork-late"), algo, None, maker) else {
            panic!("{name}: forked a finished run")
        };
        let err = err.to_string();
        assert!(err.contains("right after the warm-up"), "{err}");
        assert!(Trainer::from_warmup(&src, &b, algo, None, maker).is_err());
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }
    // Selection settings may change on a fork: it is the run made with them from scratch.
    let selection = "tie_break = \"nearest\"\nsparsity_weight = 0.5\nweight_candidates = 5\n";
    let (a, b) = (scratch("fork-whole-selection"), scratch("fork-selection"));
    let whole = train(&a, Algo::Pgmorl, 11, config.with_toml(selection).unwrap());
    let mut t = Trainer::from_warmup(&src, &b, Algo::Pgmorl, Some(selection), maker).unwrap();
    assert_eq!(t.state().config.tie_break, pgmorl_trainer::select::TieBreak::Nearest);
    assert_eq!(drive(&mut t, &Threads::new(2), None).0, RunEnd::Finished);
    assert_eq!(comparable(t.state()), comparable(&whole));
    assert_eq!(policy_bytes(&b, t.state()), policy_bytes(&a, &whole));
    // What shaped the warm-up may not: the error names it, and no directory is made.
    for (toml, field) in [("budget = 5000", "budget"), ("[mopg]\nlr = 0.01", "mopg")] {
        let c = scratch("fork-refused");
        let Err(err) = Trainer::from_warmup(&src, &c, Algo::Pgmorl, Some(toml), maker) else {
            panic!("{toml}: forked with a changed warm-up setting")
        };
        let err = err.to_string();
        assert!(err.contains(field) && err.contains("tie_break"), "{err}");
        assert!(!c.exists());
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
    // The source is left as it was.
    assert_eq!(Trainer::resume(&src, maker).unwrap().state().generation, 1);
    let _ = std::fs::remove_dir_all(&src);
}

/// Poisons one task of every generation after the warm-up: its return normaliser's variance is
/// NaN, so its normalised rewards, returns and losses are NaN.
struct Poison {
    inner: Threads,
    task: usize,
    /// Poison the warm-up instead of the later generations.
    warmup: bool,
}

impl Executor for Poison {
    fn execute(
        &self,
        mut tasks: Vec<TaskSpec>,
        ctx: &TaskContext<'_>,
    ) -> Result<Vec<TaskOutcome>, pgmorl_trainer::TrainerError> {
        if (tasks[0].schedule_start == 0) == self.warmup
            && let Some(t) = tasks.get_mut(self.task)
        {
            let m = t.policy.num_objectives();
            t.policy.meta_mut().ret_rms.var = vec![f64::NAN; m];
        }
        self.inner.execute(tasks, ctx)
    }
}

#[test]
fn a_diverging_task_is_dropped_and_never_reaches_the_archive() {
    let dir = scratch("poison");
    let maker: &EnvMaker = &PointMass::boxed;
    let mut t =
        Trainer::create(&dir, "point-mass", Algo::Pgmorl, 11, TrainConfig::for_env("point-mass"), maker).unwrap();
    let (end, warnings) = drive(&mut t, &Poison { inner: Threads::new(2), task: 1, warmup: false }, None);
    assert_eq!(end, RunEnd::Finished);
    let s = t.state();
    let generations = s.generation as usize - 1;
    assert_eq!(warnings.len(), generations, "{warnings:?}");
    assert!(warnings.iter().all(|w| w.contains("task 1 dropped") && w.contains("not finite")), "{warnings:?}");
    assert_eq!(s.warnings, warnings);
    assert!(s.metrics[1..].iter().all(|m| m.dropped == 1));
    let dropped: Vec<_> = s.tasks.iter().filter(|r| r.dropped.is_some()).collect();
    assert_eq!(dropped.len(), generations);
    assert!(dropped.iter().all(|r| r.task == 1 && r.achieved.is_none() && r.archived == 0), "{dropped:?}");
    // Its steps were spent and are counted: the poisoned task's first rollout (200 steps), the
    // other three tasks' whole tasks.
    assert!(s.train_steps <= s.config.budget);
    let g1 = &s.metrics[1];
    assert_eq!(g1.train_steps - s.metrics[0].train_steps, (g1.tasks as u64 - 1) * g1.iterations as u64 * 200 + 200);
    for a in &s.archive {
        let p = Policy::load(&evolution::policy_dir(&dir, a.policy)).unwrap();
        assert!(p.flat_params().unwrap().iter().all(|v| v.is_finite()));
        assert!(p.meta().ret_rms.var.iter().all(|v| v.is_finite()), "a poisoned policy reached the archive");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_task_is_recorded_with_its_prediction_and_what_it_reached() {
    let dir = scratch("tasks");
    let maker: &EnvMaker = &PointMass::boxed;
    let config = TrainConfig::for_env("point-mass");
    let mut t = Trainer::create(&dir, "point-mass", Algo::Pgmorl, 13, config, maker).unwrap();
    let mut generation = 0;
    loop {
        let previous = t.state().clone();
        let end = drive(&mut t, &Threads::new(2), Some(generation + 1)).0;
        let s = t.state();
        let new = &s.tasks[previous.tasks.len()..];
        assert_eq!(new.len(), s.metrics[generation as usize].tasks, "one record per task");
        for (i, r) in new.iter().enumerate() {
            assert_eq!((r.generation, r.task), (generation, i));
            assert!(r.dropped.is_none() && r.achieved.is_some());
            let achieved = r.achieved.as_ref().unwrap();
            // What it reached is the objectives of its last offspring in the history.
            assert!(s.history.nodes().iter().any(|n| n.generation == generation && &n.objectives == achieved), "{r:?}");
            if generation == 0 {
                assert!(r.parent.is_none() && r.predicted.is_none() && !r.model_fitted && r.gain.is_none());
            } else {
                // It continued a member of the population it was chosen from, for a prediction.
                let parent = previous.population.iter().find(|m| Some(m.policy) == r.parent).expect("a member");
                assert_eq!(r.before.as_ref(), Some(&parent.objectives));
                assert_eq!(r.predicted.as_ref().map(Vec::len), Some(2));
                assert!(r.gain.is_some_and(f64::is_finite), "{r:?}");
                if !r.model_fitted {
                    assert_eq!(r.predicted.as_ref(), Some(&parent.objectives), "no model: predicted to stay");
                }
            }
        }
        // Its count of archived policies is what EP holds of its generation.
        let archived = s.archive.iter().filter(|m| m.generation == generation).count();
        assert_eq!(new.iter().map(|r| r.archived).sum::<usize>(), archived);
        generation += 1;
        if end == RunEnd::Finished {
            break;
        }
    }
    assert!(t.state().tasks.iter().any(|r| r.model_fitted), "the model was fitted at least once");
    let lines = std::fs::read_to_string(dir.join("tasks.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), t.state().tasks.len());
    let last: evolution::TaskRecord = serde_json::from_str(lines.lines().last().unwrap()).unwrap();
    assert_eq!(&last, t.state().tasks.last().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_same_seed_gives_the_same_run_whatever_the_threads() {
    let (a, b) = (scratch("seed-a"), scratch("seed-b"));
    let config = TrainConfig { budget: 3 * 6 * 200 + 4 * 3 * 200, ..TrainConfig::for_env("point-mass") };
    let x = train(&a, Algo::Pgmorl, 21, config.clone());
    let maker: &EnvMaker = &PointMass::boxed;
    let mut t = Trainer::create(&b, "point-mass", Algo::Pgmorl, 21, config, maker).unwrap();
    drive(&mut t, &Threads::new(1), None);
    assert_eq!(comparable(t.state()), comparable(&x));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn baselines_run_in_the_same_framework() {
    for algo in [Algo::Ra, Algo::Pfa, Algo::Moead, Algo::Random] {
        let dir = scratch(algo.name());
        let s = train(&dir, algo, 2, TrainConfig::for_env("point-mass"));
        assert!(!s.archive.is_empty(), "{algo:?}");
        assert!(s.train_steps <= s.config.budget && s.generation >= 3, "{algo:?}");
        let nodes = s.history.nodes();
        match algo {
            Algo::Ra | Algo::Pfa => {
                // Each task continues its own lineage: one chain per warm-up weight.
                assert_eq!(s.lineages.iter().flatten().count(), 3, "{algo:?}");
                let roots = nodes.iter().filter(|n| n.parent.is_none()).count();
                assert_eq!(roots, 3);
                for n in nodes {
                    let children = nodes.iter().filter(|c| c.parent == Some(n.id)).count();
                    assert!(children <= 1, "{algo:?}: node {} has {children} children", n.id);
                }
                if algo == Algo::Ra {
                    // RA keeps the warm-up weights.
                    assert!(nodes.iter().all(|n| [0.0, 0.5, 1.0].iter().any(|w| (n.weight[0] - w).abs() < 1e-6)));
                } else {
                    // PFA's weights move away from the grid.
                    assert!(nodes.iter().any(|n| ![0.0, 0.5, 1.0].iter().any(|w| (n.weight[0] - w).abs() < 1e-6)));
                }
            }
            _ => assert!(s.lineages.is_empty()),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    // A lineage whose warm-up task diverged is not continued; the others keep their weights.
    let dir = scratch("ra-dropped");
    let maker: &EnvMaker = &PointMass::boxed;
    let mut t = Trainer::create(&dir, "point-mass", Algo::Ra, 2, TrainConfig::for_env("point-mass"), maker).unwrap();
    let (_, warnings) = drive(&mut t, &Poison { inner: Threads::new(2), task: 1, warmup: true }, None);
    let s = t.state();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(s.lineages[1].is_none() && s.lineages[0].is_some() && s.lineages[2].is_some());
    let later: Vec<f64> = s.history.nodes().iter().filter(|n| n.generation > 0).map(|n| n.weight[0]).collect();
    assert!(!later.is_empty() && later.iter().all(|&w| w == 0.0 || w == 1.0), "{later:?}");
    let _ = std::fs::remove_dir_all(&dir);
    // PFA is a 2-objective method.
    let err = TrainConfig::for_env("hopper-3obj").validate(3, Algo::Pfa).unwrap_err();
    assert!(err.to_string().contains("2 objectives"), "{err}");
}

#[test]
fn budget_and_configuration_errors_are_clear() {
    let c = TrainConfig::for_env("point-mass");
    let small = TrainConfig { budget: 100, ..c.clone() };
    let err = small.validate(2, Algo::Pgmorl).unwrap_err().to_string();
    assert!(err.contains("warm-up") && err.contains("100"), "{err}");
    let t = c.with_toml("num_tasks = 9\n[mopg]\nnum_steps = 50\n").unwrap();
    assert_eq!((t.num_tasks, t.mopg.num_steps, t.mopg.num_envs), (9, 50, 2));
    assert!(c.with_toml("num_taskz = 9").is_err());
    assert!(c.with_toml("[mopg]\ngamma = 2.0").unwrap().validate(2, Algo::Pgmorl).is_err());
    // The reference's settings and real budgets (reference §3.1).
    let h = TrainConfig::for_env("hopper");
    assert_eq!((h.num_tasks, h.warmup_iterations, h.task_iterations, h.buffers), (6, 200, 40, 100));
    assert_eq!(h.budget, 6 * 976 * 8192);
    assert_eq!(h.reference_num_env_steps(), 976 * 8192);
    assert_eq!(h.schedule_length(2), 976);
    let h3 = TrainConfig::for_env("hopper-3obj");
    assert_eq!((h3.num_tasks, h3.warmup_weights(3).len(), h3.sparsity_weight), (15, 15, 1e6));
    assert_eq!(TrainConfig::for_env("swimmer").budget, 6 * 244 * 8192);
    assert_eq!(TrainConfig::for_env("humanoid").budget, 6 * 1220 * 16384);
    // A robot with rapier's contacts, or under the former name of MuJoCo's, has its robot's settings.
    for name in ["hopper-3obj-rapier-contacts", "hopper-3obj-mujoco-contacts"] {
        let other = TrainConfig::for_env(name);
        assert_eq!(
            (other.num_tasks, other.sparsity_weight, other.budget),
            (h3.num_tasks, h3.sparsity_weight, h3.budget)
        );
    }
    let cheetah = TrainConfig::for_env("halfcheetah");
    for name in ["halfcheetah-rapier-contacts", "halfcheetah-mujoco-contacts"] {
        let other = TrainConfig::for_env(name);
        assert_eq!((other.warmup_iterations, other.budget), (cheetah.warmup_iterations, cheetah.budget));
    }
}

#[test]
fn three_objectives_through_the_same_loop() {
    let dir = scratch("3obj");
    let maker: &EnvMaker = &PointMass::boxed_three_objectives;
    let config = TrainConfig::for_env("point-mass-3obj");
    assert_eq!(config.warmup_weights(3).len(), 6);
    let mut t = Trainer::create(&dir, "point-mass-3obj", Algo::Pgmorl, 1, config, maker).unwrap();
    assert_eq!(drive(&mut t, &Threads::new(2), None).0, RunEnd::Finished);
    let s = t.state();
    assert!(s.generation >= 3 && !s.archive.is_empty());
    for a in &s.archive {
        assert_eq!(a.objectives.len(), 3);
        assert!(!s.archive.iter().any(|b| dominates(&b.objectives, &a.objectives)));
    }
    // Later generations trained with weights off the warm-up grid (the 3-objective candidates).
    let grid = |w: f64| [0.0, 0.5, 1.0].iter().any(|g| (w - g).abs() < 1e-6);
    assert!(
        s.history
            .nodes()
            .iter()
            .filter(|n| n.generation > 0)
            .all(|n| (n.weight.iter().sum::<f64>() - 1.0).abs() < 1e-6)
    );
    assert!(s.history.nodes().iter().any(|n| n.generation > 0 && !n.weight.iter().all(|&w| grid(w))));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn predictions_from_recorded_histories_terminate_finite_and_bounded() {
    use pgmorl_trainer::predict::Predictor;
    use pgmorl_trainer::select::candidate_weights;
    for (name, maker) in
        [("point-mass", &PointMass::boxed as &EnvMaker), ("point-mass-3obj", &PointMass::boxed_three_objectives)]
    {
        let dir = scratch(&format!("history-{name}"));
        let mut t = Trainer::create(&dir, name, Algo::Pgmorl, 9, TrainConfig::for_env(name), maker).unwrap();
        drive(&mut t, &Threads::new(2), None);
        // Read back the recorded history as a user would, from history.jsonl.
        let text = std::fs::read_to_string(dir.join("history.jsonl")).unwrap();
        let nodes: Vec<pgmorl_trainer::history::Node> =
            text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(&nodes, t.state().history.nodes());
        let records = t.state().history.records();
        assert!(!records.is_empty());
        for n in &nodes {
            let p = Predictor::fit(&n.objectives, &records).expect("a model whenever the history has records");
            for w in candidate_weights(&n.weight, &[], 7, 0.25, 1) {
                let f = p.predict(&w);
                // |Δ| ≤ A + |c| ≤ 500 + 500 by the fit's bounds.
                assert!(f.iter().zip(&n.objectives).all(|(f, o)| f.is_finite() && (f - o).abs() <= 1000.0));
            }
        }
        // Short data: one record still gives a model; none gives none (the loop then predicts no
        // change and counts the member in `prediction_fallbacks`).
        assert!(Predictor::fit(&nodes[0].objectives, &records[..1]).is_some());
        assert!(Predictor::fit(&nodes[0].objectives, &[]).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The point mass without a deterministic reset (the trait's default), like the 3D robots.
struct NoisyOnly(PointMass);

impl pgmorl_envs::MoEnv for NoisyOnly {
    fn spec(&self) -> &pgmorl_envs::EnvSpec {
        self.0.spec()
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.0.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<pgmorl_envs::Step, pgmorl_envs::EnvError> {
        self.0.step(action)
    }
}

#[test]
fn evaluation_from_the_deterministic_reset_is_the_same_for_every_seed() {
    let dir = scratch("deterministic-eval");
    let mut config = TrainConfig::for_env("point-mass");
    config.mopg.eval_deterministic_reset = true;
    let s = train(&dir, Algo::Pgmorl, 4, config.clone());
    assert!(!s.archive.is_empty());
    let maker: &EnvMaker = &PointMass::boxed;
    for a in &s.archive {
        let p = Policy::load(&evolution::policy_dir(&dir, a.policy)).unwrap();
        for seed in [evolution::eval_seed(s.seed), 1, 99] {
            let (f, _) = mopg::evaluate_counted(&p, maker, 1, seed, true).unwrap();
            assert_eq!(f, a.objectives, "policy {}: F from the deterministic reset depends on no seed", a.policy);
        }
    }
    // The noisy reset gives other values for other seeds.
    let p = Policy::load(&evolution::policy_dir(&dir, s.archive[0].policy)).unwrap();
    assert_ne!(mopg::evaluate(&p, maker, 1, 1).unwrap(), mopg::evaluate(&p, maker, 1, 99).unwrap());
    // An environment without one is refused when the run is created, not task by task.
    let noisy: &EnvMaker = &|| Ok(Box::new(NoisyOnly(PointMass::new())) as Box<dyn pgmorl_envs::MoEnv>);
    let Err(e) = Trainer::create(&scratch("no-deterministic"), "point-mass", Algo::Pgmorl, 4, config, noisy) else {
        panic!("created a run that cannot evaluate")
    };
    assert!(e.to_string().contains("eval_deterministic_reset"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint of the first format was made before MuJoCo's soft contacts became the planar
/// robots' default, one of the first two before they became the Ant's, one of the first three
/// before they became the Humanoid's: reading it names its robot's
/// `-rapier-contacts` environment, the physics it ran with, so that resuming or exporting it keeps
/// them; newer checkpoints and robots without contacts keep their names.
#[test]
fn a_run_made_with_rapier_contacts_keeps_them() {
    use pgmorl_trainer::evolution::env_of_checkpoint;
    for (format, env, want) in [
        ("pgmorl-run-1", "hopper", "hopper-rapier-contacts"),
        ("pgmorl-run-1", "hopper-3obj", "hopper-3obj-rapier-contacts"),
        ("pgmorl-run-1", "walker2d", "walker2d-rapier-contacts"),
        ("pgmorl-run-1", "halfcheetah", "halfcheetah-rapier-contacts"),
        ("pgmorl-run-1", "swimmer", "swimmer"),
        ("pgmorl-run-1", "ant", "ant-rapier-contacts"),
        ("pgmorl-run-1", "point-mass", "point-mass"),
        ("pgmorl-run-2", "hopper", "hopper"),
        ("pgmorl-run-2", "ant", "ant-rapier-contacts"),
        ("pgmorl-run-2", "swimmer", "swimmer"),
        ("pgmorl-run-1", "humanoid", "humanoid-rapier-contacts"),
        ("pgmorl-run-2", "humanoid", "humanoid-rapier-contacts"),
        ("pgmorl-run-3", "ant", "ant"),
        ("pgmorl-run-3", "hopper", "hopper"),
        ("pgmorl-run-3", "humanoid", "humanoid-rapier-contacts"),
        ("pgmorl-run-4", "humanoid", "humanoid"),
        ("pgmorl-run-4", "ant", "ant"),
    ] {
        assert_eq!(env_of_checkpoint(format, env), want, "{format} {env}");
    }
    let dir = scratch("run-1");
    let s = train(&dir, Algo::Pgmorl, 3, TrainConfig::for_env("point-mass"));
    assert_eq!(s.format, "pgmorl-run-4");
    let path = dir.join("checkpoint.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for (format, env, want) in [
        ("pgmorl-run-1", "hopper", "hopper-rapier-contacts"),
        ("pgmorl-run-1", "swimmer", "swimmer"),
        ("pgmorl-run-2", "ant", "ant-rapier-contacts"),
        ("pgmorl-run-2", "hopper", "hopper"),
        ("pgmorl-run-2", "walker2d", "walker2d"),
        ("pgmorl-run-3", "humanoid", "humanoid-rapier-contacts"),
        ("pgmorl-run-3", "walker2d", "walker2d"),
    ] {
        v["format"] = format.into();
        v["env"] = env.into();
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        let state = pgmorl_trainer::run_dir::RunDir::open(&dir).unwrap().read_checkpoint().unwrap();
        assert_eq!((state.format.as_str(), state.env.as_str()), ("pgmorl-run-4", want));
        // A run-2 Walker2d had MuJoCo's contacts with hard limits, a run-2 Hopper a smaller margin,
        // which no name keeps: a warning.
        let warned = state.warnings.iter().find(|w| w.contains("its default now"));
        match (format, env) {
            ("pgmorl-run-2", "walker2d") => assert!(warned.is_some_and(|w| w.contains("hard joint limits"))),
            ("pgmorl-run-2", "hopper") => assert!(warned.is_some_and(|w| w.contains("0.001 m contact margin"))),
            _ => assert!(warned.is_none(), "{format} {env}: {warned:?}"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
