//! Trained policies as a family file (FORMAT.md). Each anchor is one policy with its evaluated
//! objectives F(π) and training weight ω, carrying the record the rollouts ran; the runtime loads the
//! file and acts exactly as the trainer's own evaluation did.
//!
//! [`family_file`] writes one policy (one family of one anchor). [`families_file`] writes policies
//! grouped into families: within a family the anchors are ordered by their first objective and
//! consecutive ones joined by an edge, the runtime's interpolation segments (PGMORL interpolates
//! between neighbouring policies of a family, Section 4.3 of the paper).

use std::path::Path;

use pgmorl_format::{AnchorData, FamilyData, FileSpec, encode};

use crate::{Policy, TrainerError, Weight};

/// One trained policy as an anchor: the policy, its evaluated objectives F(π) and its weight ω.
#[derive(Debug, Clone, Copy)]
pub struct Anchor<'a> {
    /// The policy.
    pub policy: &'a Policy,
    /// Its evaluated objectives.
    pub objectives: &'a [f64],
    /// The weight it was trained for.
    pub weight: &'a Weight,
    /// The record to store (observation mean, σ⁻¹, packed parameters: FORMAT.md §6) when it is
    /// not `policy`'s own: a blend of a family's anchors, a policy the runtime itself would run,
    /// for which `policy` (one of the blended ones) stands in for the shape. `None`: `policy`'s.
    pub record: Option<&'a [f32]>,
}

/// Encodes `policy` as a one-anchor family file for environment `env` with `objective_names`, the
/// objectives `objectives` (its evaluated F) and training weight `weight`.
pub fn family_file(
    policy: &Policy,
    env: &str,
    objective_names: &[&str],
    objectives: &[f64],
    weight: &Weight,
) -> Result<Vec<u8>, TrainerError> {
    families_file(env, objective_names, &[vec![Anchor { policy, objectives, weight, record: None }]])
}

/// Encodes families of trained policies (each family a non-empty list of anchors) as one family file.
/// All policies must share the architecture, observation clip and action bounds (they are one file's
/// [`FileSpec`]); anchors within a family are joined into a chain of edges in the order of their first
/// objective. The reference point is [`reference_point`]'s.
pub fn families_file(
    env: &str,
    objective_names: &[&str],
    families: &[Vec<Anchor<'_>>],
) -> Result<Vec<u8>, TrainerError> {
    let chained: Vec<ExportFamily<'_>> = families
        .iter()
        .map(|family| {
            let mut anchors = family.clone();
            anchors.sort_by(|a, b| a.objectives[0].total_cmp(&b.objectives[0]));
            let simplices = (1..anchors.len()).map(|i| vec![(i - 1) as u16, i as u16]).collect();
            ExportFamily { anchors, simplices }
        })
        .collect();
    encode_families(env, objective_names, &chained)
}

/// One family to encode: its anchors in the order they go into the file, and its simplices
/// (family-local anchor indices, FORMAT.md §5.3).
#[derive(Debug, Clone)]
pub struct ExportFamily<'a> {
    /// The anchors.
    pub anchors: Vec<Anchor<'a>>,
    /// The simplices over them.
    pub simplices: Vec<Vec<u16>>,
}

/// The reference point of an exported file, **strictly below every anchor**: per objective, the
/// anchors' minimum less 1 % of their range (of |minimum|, or of 1 if that is 0, when all anchors
/// agree). Strictly below, so no anchor sits on the reference point's axes, where a preference ray
/// cannot tell it from the reference point itself.
pub fn reference_point(objectives: &[&[f64]]) -> Vec<f32> {
    let m = objectives.first().map_or(0, |o| o.len());
    (0..m)
        .map(|j| {
            let (lo, hi) =
                objectives.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), o| (lo.min(o[j]), hi.max(o[j])));
            let range = if hi > lo {
                hi - lo
            } else if lo != 0.0 {
                lo.abs()
            } else {
                1.0
            };
            let r = (lo - 0.01 * range) as f32;
            // In f32 the margin can round away for huge objectives: one step below the minimum then.
            if r < lo as f32 { r } else { (lo as f32).next_down() }
        })
        .collect()
}

/// Encodes families with their simplices as one family file, reference point by
/// [`reference_point`] over all anchors, objective scale the anchors' range.
pub fn encode_families(
    env: &str,
    objective_names: &[&str],
    families: &[ExportFamily<'_>],
) -> Result<Vec<u8>, TrainerError> {
    let Some(first) = families.iter().flat_map(|f| &f.anchors).next() else {
        return Err(TrainerError::Export { reason: "no policies to export".into() });
    };
    let m = first.policy.num_objectives();
    let reference = first.policy.shape(true);
    let mut data = Vec::with_capacity(families.len());
    for (f, family) in families.iter().enumerate() {
        if family.anchors.is_empty() {
            return Err(TrainerError::Export { reason: format!("family {f} has no policies") });
        }
        let mut anchors = Vec::with_capacity(family.anchors.len());
        for (a, anchor) in family.anchors.iter().enumerate() {
            for (what, got) in [
                ("objective names", objective_names.len()),
                ("objectives", anchor.objectives.len()),
                ("weight components", anchor.weight.len()),
                ("objectives of every policy", anchor.policy.num_objectives()),
            ] {
                if got != m {
                    return Err(TrainerError::Mismatch { what, policy: m, env: got });
                }
            }
            let shape = anchor.policy.shape(true);
            if anchor.policy.architecture() != first.policy.architecture()
                || shape.obs_clip != reference.obs_clip
                || shape.action_low != reference.action_low
                || shape.action_high != reference.action_high
            {
                return Err(TrainerError::Export {
                    reason: format!(
                        "policy {a} of family {f} differs from the first policy in architecture, \
                         observation clip or action bounds; one file holds one policy shape"
                    ),
                });
            }
            if let Some(bad) = anchor.objectives.iter().position(|v| !v.is_finite()) {
                return Err(TrainerError::Export {
                    reason: format!("policy {a} of family {f}: objective {bad} is not finite"),
                });
            }
            let d = anchor.policy.obs_dim();
            let record = match anchor.record {
                Some(r) if r.len() == 2 * d + anchor.policy.architecture().param_count() => r.to_vec(),
                Some(r) => {
                    return Err(TrainerError::Export {
                        reason: format!(
                            "policy {a} of family {f}: a record of {} values, the policy's shape has {}",
                            r.len(),
                            2 * d + anchor.policy.architecture().param_count()
                        ),
                    });
                }
                None => anchor.policy.record()?,
            };
            anchors.push(AnchorData {
                objectives: anchor.objectives.iter().map(|&v| v as f32).collect(),
                weight: anchor.weight.as_slice().to_vec(),
                obs_mean: record[..d].to_vec(),
                obs_inv_std: record[d..2 * d].to_vec(),
                params: record[2 * d..].to_vec(),
            });
        }
        data.push(FamilyData { anchors, simplices: family.simplices.clone() });
    }
    // The file carries the exact observation → action map the rollouts used (clip, action bounds).
    let mut spec = FileSpec::new(env, objective_names, first.policy.architecture());
    spec.obs_clip = reference.obs_clip;
    spec.action_low = reference.action_low.to_vec();
    spec.action_high = reference.action_high.to_vec();
    spec.action_clip = reference.action_clip;
    // The f32 objectives as the file stores them, so the reference is below them after rounding too.
    let stored: Vec<Vec<f64>> =
        data.iter().flat_map(|f| &f.anchors).map(|a| a.objectives.iter().map(|&v| f64::from(v)).collect()).collect();
    let stored: Vec<&[f64]> = stored.iter().map(Vec::as_slice).collect();
    spec.reference_point = Some(reference_point(&stored));
    Ok(encode(&spec, &data)?)
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a crash never leaves half a file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), TrainerError> {
    crate::run_dir::write_atomically(path, bytes)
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
    write_atomically(path, &family_file(policy, env, objective_names, objectives, weight)?)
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

    #[test]
    fn families_are_chains_ordered_by_the_first_objective_and_act_like_their_policies() {
        let policies: Vec<Policy> = (0..3).map(|k| Policy::new(4, 2, 2, &[8], &[8], 10 + k).unwrap()).collect();
        let weights: Vec<Weight> =
            [[0.2, 0.8], [0.8, 0.2], [0.5, 0.5]].iter().map(|w| Weight::new(w).unwrap()).collect();
        let objs = [[1.0, 9.0], [9.0, 1.0], [3.0, 3.0]];
        let anchor =
            |k: usize| Anchor { policy: &policies[k], objectives: &objs[k], weight: &weights[k], record: None };
        // Family 0 given out of order: policy 1 (F₀ = 9) before policy 0 (F₀ = 1).
        let bytes = families_file("point-mass", &["x", "y"], &[vec![anchor(1), anchor(0)], vec![anchor(2)]]).unwrap();
        let aligned = AlignedBytes::new(&bytes);
        let file = FamilyFile::parse(aligned.as_bytes()).unwrap();
        assert_eq!((file.num_families(), file.num_anchors()), (2, 3));
        assert_eq!(file.family(0).unwrap().num_anchors(), 2);
        assert_eq!(file.anchor(0).unwrap().objectives, &[1.0, 9.0]);
        assert_eq!(file.anchor(1).unwrap().objectives, &[9.0, 1.0]);
        // At each anchor's objectives the runtime runs exactly that policy.
        let mut rt = pgmorl_runtime::Runtime::<{ crate::policy::MAX_WIDTH }>::streamed(file).unwrap();
        let obs = [0.3, -1.0, 0.5, 2.0];
        for (k, o) in objs.iter().enumerate() {
            rt.set_target(&[o[0] as f32, o[1] as f32]).unwrap();
            let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
            rt.act(&obs, &mut a).unwrap();
            let record = policies[k].record().unwrap();
            pgmorl_runtime::mlp::act(&policies[k].shape(true), &record, &obs, &mut b, &mut Scratch::new()).unwrap();
            assert_eq!(a, b, "anchor of policy {k}");
        }
    }

    #[test]
    fn export_rejects_mixed_shapes_and_empty_families() {
        let small = Policy::new(4, 2, 2, &[8], &[8], 1).unwrap();
        let wide = Policy::new(4, 2, 2, &[16], &[8], 2).unwrap();
        let w = Weight::new(&[0.5, 0.5]).unwrap();
        let a = Anchor { policy: &small, objectives: &[1.0, 2.0], weight: &w, record: None };
        let b = Anchor { policy: &wide, objectives: &[2.0, 1.0], weight: &w, record: None };
        let err = families_file("point-mass", &["x", "y"], &[vec![a, b]]).unwrap_err();
        assert!(matches!(err, TrainerError::Export { .. }), "{err}");
        let err = families_file("point-mass", &["x", "y"], &[vec![a], vec![]]).unwrap_err();
        assert!(err.to_string().contains("family 1 has no policies"), "{err}");
        assert!(families_file("point-mass", &["x", "y"], &[]).is_err());
        let nan = Anchor { policy: &small, objectives: &[f64::NAN, 2.0], weight: &w, record: None };
        assert!(families_file("point-mass", &["x", "y"], &[vec![nan]]).is_err());
    }

    #[test]
    fn a_blended_record_is_stored_as_given_and_checked_against_the_shape() {
        let a = Policy::new(4, 2, 2, &[8], &[8], 1).unwrap();
        let b = Policy::new(4, 2, 2, &[8], &[8], 2).unwrap();
        let (ra, rb) = (a.record().unwrap(), b.record().unwrap());
        let half: Vec<f32> = ra.iter().zip(&rb).map(|(x, y)| 0.5 * x + 0.5 * y).collect();
        let w = Weight::new(&[0.5, 0.5]).unwrap();
        let blend = Anchor { policy: &a, objectives: &[1.5, 1.5], weight: &w, record: Some(&half) };
        let ends = [
            Anchor { policy: &a, objectives: &[1.0, 2.0], weight: &w, record: None },
            Anchor { policy: &b, objectives: &[2.0, 1.0], weight: &w, record: None },
        ];
        let family = ExportFamily { anchors: vec![ends[0], blend, ends[1]], simplices: vec![vec![0, 1], vec![1, 2]] };
        let bytes = encode_families("point-mass", &["x", "y"], &[family]).unwrap();
        let aligned = AlignedBytes::new(&bytes);
        let file = FamilyFile::parse(aligned.as_bytes()).unwrap();
        assert_eq!(file.anchor(0).unwrap().record, ra.as_slice());
        assert_eq!(file.anchor(1).unwrap().record, half.as_slice());
        assert_eq!(file.anchor(2).unwrap().record, rb.as_slice());
        // The runtime at the blend's objectives runs the stored record.
        let mut rt = pgmorl_runtime::Runtime::<{ crate::policy::MAX_WIDTH }>::streamed(file).unwrap();
        rt.set_target(&[1.5, 1.5]).unwrap();
        let obs = [0.3, -1.0, 0.5, 2.0];
        let (mut got, mut want) = ([0.0; 2], [0.0; 2]);
        rt.act(&obs, &mut got).unwrap();
        pgmorl_runtime::mlp::act(&a.shape(true), &half, &obs, &mut want, &mut Scratch::new()).unwrap();
        assert_eq!(got, want);
        // A record of another length is a typed error, not a corrupt file.
        let short = &half[..half.len() - 1];
        let bad = Anchor { policy: &a, objectives: &[1.5, 1.5], weight: &w, record: Some(short) };
        let err = encode_families("point-mass", &["x", "y"], &[ExportFamily { anchors: vec![bad], simplices: vec![] }])
            .unwrap_err();
        assert!(err.to_string().contains("record of"), "{err}");
    }
}
