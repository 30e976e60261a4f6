//! The run directory of `pgmorl train` (DESIGN.md decision 6), a documented, durable format:
//!
//! ```text
//! RUN/
//!   config.toml        the settings the run uses (environment, algorithm, seed, every field)
//!   checkpoint.json    everything needed to go on (written last, atomically, after each generation)
//!   objectives.csv     the external Pareto archive EP: policy id, generation, objectives, weight
//!   population.csv     the population, same columns
//!   metrics.csv        one line per generation: steps, seconds, HV, sparsity, sizes
//!   history.jsonl      the RL history R, one node per line (id, parent, weight, objectives, …)
//!   tasks.jsonl        every task, one per line: parent, weight, F before, PGMORL's prediction,
//!                      F reached, how many of its policies EP holds (evolution::TaskRecord)
//!   policies/ID/       every policy of EP, the population and the lineages:
//!                      policy.safetensors, policy.json (Policy::save) and report.json
//! ```
//!
//! Every file is written to a temporary name and renamed, so a reader (or a killed run) never
//! sees half a file; the checkpoint is renamed last, so it refers only to complete files.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::evolution::{Member, RunState};
use crate::mopg::Report;
use crate::{Policy, TrainerError};

/// A run directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

const CHECKPOINT: &str = "checkpoint.json";

/// The directory of policy `id` in the run directory `root`.
pub fn policy_path(root: &Path, id: u64) -> PathBuf {
    root.join("policies").join(id.to_string())
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), TrainerError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(|e| TrainerError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| TrainerError::io(path, e))
}

impl RunDir {
    /// Creates `root` for a new run; refuses a directory that already holds one.
    pub fn create(root: &Path) -> Result<Self, TrainerError> {
        if root.join(CHECKPOINT).exists() {
            return Err(TrainerError::RunExists { path: root.to_path_buf() });
        }
        let policies = root.join("policies");
        std::fs::create_dir_all(&policies).map_err(|e| TrainerError::io(&policies, e))?;
        Ok(Self { root: root.to_path_buf() })
    }

    /// Opens an existing run.
    pub fn open(root: &Path) -> Result<Self, TrainerError> {
        let checkpoint = root.join(CHECKPOINT);
        if !checkpoint.is_file() {
            return Err(TrainerError::BadRun {
                path: root.to_path_buf(),
                reason: "no checkpoint.json: not a run directory of `pgmorl train`".into(),
            });
        }
        Ok(Self { root: root.to_path_buf() })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The directory of policy `id`.
    pub fn policy(&self, id: u64) -> PathBuf {
        policy_path(&self.root, id)
    }

    /// An error about this run.
    pub fn bad(&self, reason: String) -> TrainerError {
        TrainerError::BadRun { path: self.root.clone(), reason }
    }

    /// Reads the checkpoint, brought to the current format (a run made with rapier's contacts
    /// names its robot's `-rapier-contacts` environment: `evolution::env_of_checkpoint`).
    pub fn read_checkpoint(&self) -> Result<RunState, TrainerError> {
        let path = self.root.join(CHECKPOINT);
        let text = std::fs::read_to_string(&path).map_err(|e| TrainerError::io(&path, e))?;
        let mut state: RunState = serde_json::from_str(&text).map_err(|e| self.bad(format!("{CHECKPOINT}: {e}")))?;
        state.upgrade();
        Ok(state)
    }

    /// Writes the checkpoint (atomically).
    pub fn write_checkpoint(&self, state: &RunState) -> Result<(), TrainerError> {
        let json = serde_json::to_string(state).map_err(|e| self.bad(format!("{CHECKPOINT}: {e}")))?;
        write_atomically(&self.root.join(CHECKPOINT), json.as_bytes())
    }

    /// Writes `config.toml`: what the run was started with.
    pub fn write_config(&self, state: &RunState) -> Result<(), TrainerError> {
        #[derive(serde::Serialize)]
        struct Settings<'a> {
            env: &'a str,
            algo: crate::evolution::Algo,
            seed: u64,
            config: &'a crate::evolution::TrainConfig,
        }
        let settings = Settings { env: &state.env, algo: state.algo, seed: state.seed, config: &state.config };
        let text = toml::to_string(&settings).map_err(|e| self.bad(format!("config.toml: {e}")))?;
        let header = "# The settings of this run (`pgmorl train`); [config] can be given to --config as it is.\n";
        write_atomically(&self.root.join("config.toml"), format!("{header}{text}").as_bytes())
    }

    /// Saves a policy with a `report.json` (objectives and weight, as `pgmorl export` reads it).
    pub fn save_policy(&self, id: u64, policy: &Policy, report: &Report) -> Result<(), TrainerError> {
        let dir = self.policy(id);
        policy.save(&dir)?;
        let json = serde_json::to_string_pretty(report).map_err(|e| self.bad(format!("report of policy {id}: {e}")))?;
        write_atomically(&dir.join("report.json"), json.as_bytes())
    }

    /// Removes the policy directories whose ids are not in `keep`.
    pub fn remove_policies_except(&self, keep: &BTreeSet<u64>) -> Result<(), TrainerError> {
        let policies = self.root.join("policies");
        let entries = std::fs::read_dir(&policies).map_err(|e| TrainerError::io(&policies, e))?;
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(id) = name.to_str().and_then(|s| s.parse::<u64>().ok()) else { continue };
            if !keep.contains(&id) {
                let path = entry.path();
                std::fs::remove_dir_all(&path).map_err(|e| TrainerError::io(&path, e))?;
            }
        }
        Ok(())
    }

    /// Writes the human-readable outputs: the archive and population (CSV), the metrics (CSV), the
    /// history and the tasks (JSON lines).
    pub fn write_outputs(&self, state: &RunState, objective_names: &[&str]) -> Result<(), TrainerError> {
        let members = |list: &[Member]| {
            let mut out = String::from("policy,generation");
            for n in objective_names {
                out.push_str(&format!(",{n}"));
            }
            for n in objective_names {
                out.push_str(&format!(",weight_{n}"));
            }
            out.push('\n');
            for m in list {
                out.push_str(&format!("{},{}", m.policy, m.generation));
                for v in m.objectives.iter().chain(&m.weight) {
                    out.push_str(&format!(",{v}"));
                }
                out.push('\n');
            }
            out
        };
        write_atomically(&self.root.join("objectives.csv"), members(&state.archive).as_bytes())?;
        write_atomically(&self.root.join("population.csv"), members(&state.population).as_bytes())?;
        let mut metrics = String::from(
            "generation,iterations,tasks,dropped,prediction_fallbacks,train_steps,eval_steps,seconds,hypervolume,sparsity,archive,population\n",
        );
        for g in &state.metrics {
            metrics.push_str(&format!(
                "{},{},{},{},{},{},{},{:.3},{},{},{},{}\n",
                g.generation,
                g.iterations,
                g.tasks,
                g.dropped,
                g.prediction_fallbacks,
                g.train_steps,
                g.eval_steps,
                g.seconds,
                g.hypervolume,
                g.sparsity,
                g.archive,
                g.population
            ));
        }
        write_atomically(&self.root.join("metrics.csv"), metrics.as_bytes())?;
        self.write_json_lines("history.jsonl", state.history.nodes())?;
        self.write_json_lines("tasks.jsonl", &state.tasks)
    }

    /// Writes `items` as the file `name`, one JSON value per line.
    fn write_json_lines<T: serde::Serialize>(&self, name: &str, items: &[T]) -> Result<(), TrainerError> {
        let mut text = String::new();
        for item in items {
            let line = serde_json::to_string(item).map_err(|e| self.bad(format!("{name}: {e}")))?;
            text.push_str(&line);
            text.push('\n');
        }
        write_atomically(&self.root.join(name), text.as_bytes())
    }
}
