//! A trained policy as a family file (FORMAT.md): one family of one anchor, whose objectives are the
//! policy's evaluated F and whose weight is ω, with the record the rollouts ran. The runtime loads it
//! and acts exactly as the trainer's own evaluation did.

use std::path::Path;

use pgmorl_format::{AnchorData, FamilyData, FileSpec, encode};

use crate::{Policy, TrainerError, Weight};

/// Encodes `policy` as a one-anchor family file for environment `env` with `objective_names`, the
/// objectives `objectives` (its evaluated F) and training weight `weight`.
pub fn family_file(
    policy: &Policy,
    env: &str,
    objective_names: &[&str],
    objectives: &[f64],
    weight: &Weight,
) -> Result<Vec<u8>, TrainerError> {
    let m = policy.num_objectives();
    for (what, got) in [
        ("objective names", objective_names.len()),
        ("objectives", objectives.len()),
        ("weight components", weight.len()),
    ] {
        if got != m {
            return Err(TrainerError::Mismatch { what, policy: m, env: got });
        }
    }
    let d = policy.obs_dim();
    let record = policy.record()?;
    let anchor = AnchorData {
        objectives: objectives.iter().map(|&f| f as f32).collect(),
        weight: weight.as_slice().to_vec(),
        obs_mean: record[..d].to_vec(),
        obs_inv_std: record[d..2 * d].to_vec(),
        params: record[2 * d..].to_vec(),
    };
    // The file carries the exact observation → action map the rollouts used (clip, action bounds).
    let shape = policy.shape(true);
    let mut spec = FileSpec::new(env, objective_names, policy.architecture());
    spec.obs_clip = shape.obs_clip;
    spec.action_low = shape.action_low.to_vec();
    spec.action_high = shape.action_high.to_vec();
    spec.action_clip = shape.action_clip;
    Ok(encode(&spec, &[FamilyData { anchors: vec![anchor], simplices: vec![] }])?)
}

/// [`family_file`], written to `path` (through a temporary file and a rename).
pub fn write_family_file(
    path: &Path,
    policy: &Policy,
    env: &str,
    objective_names: &[&str],
    objectives: &[f64],
    weight: &Weight,
) -> Result<(), TrainerError> {
    let bytes = family_file(policy, env, objective_names, objectives, weight)?;
    let tmp = path.with_extension("pgmf.tmp");
    std::fs::write(&tmp, bytes).map_err(|e| TrainerError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| TrainerError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Scratch;
    use pgmorl_format::{AlignedBytes, FamilyFile};

    #[test]
    fn runtime_loads_the_export_and_acts_like_the_policy() {
        let mut policy = Policy::new(4, 2, 2, &[64, 64], &[64, 64], 5).unwrap();
        policy.meta_mut().obs_rms.update(&[vec![0.5, 1.0, -1.0, 2.0], vec![-0.5, 3.0, 0.0, 1.0]]);
        let w = Weight::new(&[0.3, 0.7]).unwrap();
        let bytes = family_file(&policy, "point-mass", &["x", "y"], &[12.5, 3.0], &w).unwrap();
        let aligned = AlignedBytes::new(&bytes);
        let file = FamilyFile::parse(aligned.as_bytes()).unwrap();
        assert_eq!(file.num_anchors(), 1);
        let mut rt = pgmorl_runtime::Runtime::<{ crate::policy::MAX_WIDTH }>::streamed(file).unwrap();
        let sel = rt.set_preference(&[0.3, 0.7]).unwrap();
        assert_eq!(sel.objectives.as_slice(), &[12.5, 3.0]);
        let record = policy.record().unwrap();
        let shape = policy.shape(true);
        let mut scratch = Scratch::new();
        let mut rng = crate::Rng::new(1);
        for _ in 0..20 {
            let obs: Vec<f32> = (0..4).map(|_| (2.0 * rng.normal()) as f32).collect();
            let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
            rt.act(&obs, &mut a).unwrap();
            pgmorl_runtime::mlp::act(&shape, &record, &obs, &mut b, &mut scratch).unwrap();
            assert_eq!(a, b);
        }
    }
}
