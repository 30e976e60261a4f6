//! What the next prediction-guided selection of a run sees: for the run directory's checkpoint,
//! the population members' candidate tasks (Algorithm 3's input) and how many of them are predicted
//! to improve the archive's quality HV − α·S at all; the rest tie at the current quality.
//!
//! `cargo run --release -p pgmorl-trainer --example selection -- RUN_DIR`

use pgmorl_trainer::evolution::RunState;
use pgmorl_trainer::predict::Predictor;
use pgmorl_trainer::select::{Candidate, candidate_weights, quality};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: selection RUN_DIR")?;
    let text = std::fs::read_to_string(std::path::Path::new(&dir).join("checkpoint.json"))?;
    let s: RunState = serde_json::from_str(&text)?;
    let c = &s.config;
    let m = s.archive.first().map_or(2, |a| a.objectives.len());
    let reference = c.reference(m);
    let records = s.history.records();
    let archive: Vec<Vec<f64>> = s.archive.iter().map(|a| a.objectives.clone()).collect();
    let base = quality(&archive, &reference, c.sparsity_weight)?;
    let mut candidates = Vec::new();
    for (k, member) in s.population.iter().enumerate() {
        let Some(node) = member.node.and_then(|id| s.history.node(id)) else { continue };
        let used = s.history.child_weights(node.id);
        let predictor = Predictor::fit(&member.objectives, &records);
        // The loop seeds the 3-objective shuffle per member; any seed shows the same picture.
        for w in candidate_weights(&node.weight, &used, c.weight_candidates, c.warmup_delta / 2.0, k as u64) {
            let predicted = predictor.as_ref().map_or_else(|| member.objectives.clone(), |p| p.predict(&w));
            candidates.push(Candidate { policy: k, weight: w, predicted });
        }
    }
    let mut improving = 0;
    let mut largest_gain = f64::NEG_INFINITY;
    for cand in &candidates {
        let mut with = archive.clone();
        with.push(cand.predicted.clone());
        if quality(&with, &reference, c.sparsity_weight)? > base {
            improving += 1;
        }
        let before = &s.population[cand.policy].objectives;
        for (p, b) in cand.predicted.iter().zip(before) {
            largest_gain = largest_gain.max(p - b);
        }
    }
    println!(
        "after generation {}: population {}, archive {}, {} candidate tasks, {} predicted to improve HV − {}·S; largest predicted gain of an objective {:.1}",
        s.generation.saturating_sub(1),
        s.population.len(),
        archive.len(),
        candidates.len(),
        improving,
        c.sparsity_weight,
        largest_gain
    );
    Ok(())
}
