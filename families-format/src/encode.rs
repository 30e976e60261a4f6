//! Writing family files (std only). The encoder checks its output with the decoder, so it never
//! writes a file the runtime would reject.

use std::string::String;
use std::vec::Vec;
use std::{fmt, format};

use crate::file::{BLOB_ALIGN, CRC_FIELD, HEADER_LEN, MAGIC, MetaWire, NO_VERTEX, file_crc};
use crate::{Architecture, FamilyFile, FormatError, MAX_OBJECTIVES, VERSION_MAJOR, VERSION_MINOR};

/// What every policy of a file shares: the problem, the network shape, normalisation and scaling.
#[derive(Debug, Clone, PartialEq)]
pub struct FileSpec {
    /// Environment name.
    pub env: String,
    /// One name per objective (no commas).
    pub objective_names: Vec<String>,
    /// The MLP; its input is the observation, its output the action.
    pub architecture: Architecture,
    /// Clip of normalised observations (> 0).
    pub obs_clip: f32,
    /// Action lower bounds.
    pub action_low: Vec<f32>,
    /// Action upper bounds.
    pub action_high: Vec<f32>,
    /// Clip the MLP output to `[-1, 1]` before scaling.
    pub action_clip: bool,
    /// Reference point of preference rays; `None`: the component-wise minimum over all anchors.
    pub reference_point: Option<Vec<f32>>,
    /// Objective scale; `None`: the anchors' range per objective (1 where the range is 0).
    pub objective_scale: Option<Vec<f32>>,
}

impl FileSpec {
    /// A spec with the usual defaults: observation clip 10, actions in `[-1, 1]` with clipping,
    /// reference point and scale derived from the anchors.
    pub fn new(env: &str, objective_names: &[&str], architecture: Architecture) -> Self {
        let act = architecture.output();
        Self {
            env: env.into(),
            objective_names: objective_names.iter().map(|s| String::from(*s)).collect(),
            architecture,
            obs_clip: 10.0,
            action_low: std::vec![-1.0; act],
            action_high: std::vec![1.0; act],
            action_clip: true,
            reference_point: None,
            objective_scale: None,
        }
    }
}

/// One anchor policy, as the trainer hands it over.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorData {
    /// Objective vector F(π).
    pub objectives: Vec<f32>,
    /// The weight it was last trained with.
    pub weight: Vec<f32>,
    /// Observation normaliser mean.
    pub obs_mean: Vec<f32>,
    /// Observation normaliser inverse standard deviation.
    pub obs_inv_std: Vec<f32>,
    /// MLP parameters in the layout of FORMAT.md §7 (see [`crate::layout::pack_layer`]).
    pub params: Vec<f32>,
}

/// One family: its anchors, and simplices over family-local anchor indices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FamilyData {
    /// Anchors in order along the front.
    pub anchors: Vec<AnchorData>,
    /// Each simplex lists 2 to m distinct anchor indices.
    pub simplices: Vec<Vec<u16>>,
}

/// Why a family file could not be written.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum EncodeError {
    /// A vector has the wrong length or a count is out of range; the message names it.
    Shape(String),
    /// The file would not decode; the decoder's reason.
    Invalid(FormatError),
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Shape(what) => write!(f, "cannot encode family file: {what}"),
            Self::Invalid(e) => write!(f, "encoded family file would be invalid: {e}"),
        }
    }
}

impl std::error::Error for EncodeError {}

fn check_len(what: &str, got: usize, expected: usize) -> Result<(), EncodeError> {
    if got == expected {
        Ok(())
    } else {
        Err(EncodeError::Shape(format!("{what} has {got} values, expected {expected}")))
    }
}

/// Writes a family file (FORMAT.md §2–§6) and checks it decodes.
pub fn encode(spec: &FileSpec, families: &[FamilyData]) -> Result<Vec<u8>, EncodeError> {
    let arch = &spec.architecture;
    let (obs, act, p) = (arch.input(), arch.output(), arch.param_count());
    let m = spec.objective_names.len();
    if !(crate::MIN_OBJECTIVES..=MAX_OBJECTIVES).contains(&m) {
        return Err(EncodeError::Shape(format!("{m} objectives; a file holds 2 to {MAX_OBJECTIVES}")));
    }
    if spec.objective_names.iter().any(|n| n.is_empty() || n.contains(',')) {
        return Err(EncodeError::Shape("objective names must be non-empty and free of commas".into()));
    }
    check_len("action_low", spec.action_low.len(), act)?;
    check_len("action_high", spec.action_high.len(), act)?;
    if families.is_empty() || families.len() > u16::MAX as usize {
        return Err(EncodeError::Shape(format!("{} families; a file holds 1 to 65535", families.len())));
    }
    let anchors = || families.iter().flat_map(|f| &f.anchors);
    for (i, a) in anchors().enumerate() {
        check_len(&format!("anchor {i} objectives"), a.objectives.len(), m)?;
        check_len(&format!("anchor {i} weight"), a.weight.len(), m)?;
        check_len(&format!("anchor {i} obs_mean"), a.obs_mean.len(), obs)?;
        check_len(&format!("anchor {i} obs_inv_std"), a.obs_inv_std.len(), obs)?;
        check_len(&format!("anchor {i} params"), a.params.len(), p)?;
    }
    let reference = match &spec.reference_point {
        Some(r) => r.clone(),
        None => (0..m).map(|j| anchors().map(|a| a.objectives[j]).fold(f32::INFINITY, f32::min)).collect(),
    };
    check_len("reference_point", reference.len(), m)?;
    let scale = match &spec.objective_scale {
        Some(s) => s.clone(),
        None => (0..m)
            .map(|j| {
                let hi = anchors().map(|a| a.objectives[j]).fold(f32::NEG_INFINITY, f32::max);
                let range = hi - reference[j];
                if range.is_finite() && range > 0.0 { range } else { 1.0 }
            })
            .collect(),
    };
    check_len("objective_scale", scale.len(), m)?;

    // Tables of the metadata record (§5).
    let mut layers = Vec::new();
    for l in arch.layers() {
        layers.extend_from_slice(&l.width.to_le_bytes());
        layers.push(l.activation.code());
    }
    let mut family_table = Vec::new();
    let mut simplex_table = Vec::new();
    for (f, fam) in families.iter().enumerate() {
        let (n, s) = (fam.anchors.len(), fam.simplices.len());
        if n > u16::MAX as usize - 1 || s > u16::MAX as usize {
            return Err(EncodeError::Shape(format!("family {f}: too many anchors or simplices")));
        }
        family_table.extend_from_slice(&(n as u16).to_le_bytes());
        family_table.extend_from_slice(&(s as u16).to_le_bytes());
        for (k, simplex) in fam.simplices.iter().enumerate() {
            if simplex.len() > m {
                return Err(EncodeError::Shape(format!("family {f} simplex {k}: more than m vertices")));
            }
            for slot in 0..m {
                let v = simplex.get(slot).copied().unwrap_or(NO_VERTEX);
                simplex_table.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let names = spec.objective_names.join(",");
    let meta = MetaWire {
        env: &spec.env,
        objective_names: &names,
        num_objectives: m as u8,
        obs_dim: obs as u32,
        act_dim: act as u32,
        obs_clip: spec.obs_clip,
        action_clip: spec.action_clip,
        layers: &layers,
        families: &family_table,
        simplices: &simplex_table,
    };
    let meta_bytes = postcard::to_stdvec(&meta).map_err(|e| EncodeError::Shape(format!("metadata: {e}")))?;

    // The blob (§6).
    let mut blob: Vec<f32> = Vec::new();
    blob.extend_from_slice(&reference);
    blob.extend_from_slice(&scale);
    blob.extend_from_slice(&spec.action_low);
    blob.extend_from_slice(&spec.action_high);
    for a in anchors() {
        for part in [&a.objectives, &a.weight, &a.obs_mean, &a.obs_inv_std, &a.params] {
            blob.extend_from_slice(part);
        }
    }

    let meta_end = HEADER_LEN + meta_bytes.len();
    let blob_start = meta_end.div_ceil(BLOB_ALIGN) * BLOB_ALIGN;
    let total = blob_start + 4 * blob.len();
    let too_big = |_| EncodeError::Shape(format!("file of {total} bytes exceeds 4 GiB"));
    let field = |v: usize| u32::try_from(v).map(u32::to_le_bytes).map_err(too_big);
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
    out.extend_from_slice(&VERSION_MINOR.to_le_bytes());
    out.extend_from_slice(&field(HEADER_LEN)?);
    out.extend_from_slice(&field(total)?);
    out.extend_from_slice(&field(meta_bytes.len())?);
    out.extend_from_slice(&[0; 4]); // CRC, filled in below
    out.extend_from_slice(&field(4 * blob.len())?);
    out.extend_from_slice(&[0; 4]); // reserved
    out.extend_from_slice(&meta_bytes);
    out.resize(blob_start, 0);
    for v in &blob {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let crc = file_crc(&out);
    out[CRC_FIELD].copy_from_slice(&crc.to_le_bytes());

    FamilyFile::parse(AlignedBytes::new(&out).as_bytes()).map_err(EncodeError::Invalid)?;
    Ok(out)
}

/// A byte buffer whose start is 16-byte aligned, so a family file read from disk can be parsed
/// (the decoder views the blob as `&[f32]` and needs alignment; a `Vec<u8>` does not promise it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AlignedBytes {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBytes {
    /// Copies `bytes` into aligned storage.
    pub fn new(bytes: &[u8]) -> Self {
        let mut words = std::vec![0u128; bytes.len().div_ceil(16)];
        bytemuck::cast_slice_mut::<u128, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        Self { words, len: bytes.len() }
    }
    /// Reads a file into aligned storage.
    pub fn read(path: impl AsRef<std::path::Path>) -> std::io::Result<Self> {
        std::fs::read(path).map(|b| Self::new(&b))
    }
    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &bytemuck::cast_slice::<u128, u8>(&self.words)[..self.len]
    }
    /// The bytes, mutably (for tests that corrupt a file).
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        &mut bytemuck::cast_slice_mut::<u128, u8>(&mut self.words)[..self.len]
    }
}
