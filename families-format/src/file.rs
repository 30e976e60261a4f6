//! Decoding a family file (FORMAT.md §2–§6): header, checksum, postcard metadata, aligned f32 blob.

use serde::{Deserialize, Serialize};

use crate::crc::Crc32;
use crate::error::{Field, FormatError};
use crate::layout::{Activation, Architecture, Layer, MAX_LAYERS, MAX_WIDTH};
use crate::{MAX_OBJECTIVES, MIN_OBJECTIVES, PolicyShape, VERSION_MAJOR, VERSION_MINOR};

/// The four magic bytes a family file starts with (§2).
pub const MAGIC: [u8; 4] = *b"PGMF";
/// Length of the fixed header this version writes (§2).
pub const HEADER_LEN: usize = 32;
/// The blob starts at a multiple of this many bytes from the start of the file (§2).
pub const BLOB_ALIGN: usize = 16;
/// Byte range of the CRC field within the header; the checksum covers every other byte (§4).
pub const CRC_FIELD: core::ops::Range<usize> = 20..24;
/// Marks an unused vertex slot of a simplex (§5.3).
pub const NO_VERTEX: u16 = u16::MAX;

/// The postcard metadata record, field for field in FORMAT.md §5 order.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub(crate) struct MetaWire<'a> {
    pub env: &'a str,
    pub objective_names: &'a str,
    pub num_objectives: u8,
    pub obs_dim: u32,
    pub act_dim: u32,
    pub obs_clip: f32,
    pub action_clip: bool,
    pub layers: &'a [u8],
    pub families: &'a [u8],
    pub simplices: &'a [u8],
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// CRC-32 of a file's first `total_len` bytes with the CRC field skipped (§4).
pub(crate) fn file_crc(bytes: &[u8]) -> u32 {
    let mut crc = Crc32::new();
    crc.update(&bytes[..CRC_FIELD.start]);
    crc.update(&bytes[CRC_FIELD.end..]);
    crc.finish()
}

/// Recomputes and stores the CRC of a file whose header was edited (§4). Does nothing to inputs
/// shorter than the header or than the total length they declare.
pub fn seal(bytes: &mut [u8]) {
    if bytes.len() < HEADER_LEN {
        return;
    }
    let total = u32_at(bytes, 12) as usize;
    if total < HEADER_LEN || total > bytes.len() {
        return;
    }
    let crc = file_crc(&bytes[..total]);
    bytes[CRC_FIELD].copy_from_slice(&crc.to_le_bytes());
}

/// A decoded, validated family file. Borrows the input; nothing is copied but a few small numbers.
///
/// Every anchor, family and simplex accessor is in range for every index below the counts it reports;
/// validation at [`FamilyFile::parse`] guarantees the tables and the blob agree.
#[derive(Debug, Clone, Copy)]
pub struct FamilyFile<'a> {
    version: (u16, u16),
    len: usize,
    env: &'a str,
    objective_names: &'a str,
    m: usize,
    arch: Architecture,
    obs_clip: f32,
    action_clip: bool,
    families: &'a [u8],
    simplices: &'a [u8],
    blob: &'a [f32],
    num_anchors: usize,
}

impl<'a> FamilyFile<'a> {
    /// Decodes and validates a family file (the checks and their order are FORMAT.md §8).
    ///
    /// Bytes after the declared total length are ignored, so a fixed-size flash region can be passed
    /// whole. The blob must be 4-byte aligned in memory: start the input at a 16-byte boundary.
    pub fn parse(input: &'a [u8]) -> Result<Self, FormatError> {
        if input.len() < HEADER_LEN {
            return Err(FormatError::Truncated { needed: HEADER_LEN, got: input.len() });
        }
        if input[..4] != MAGIC {
            return Err(FormatError::BadMagic);
        }
        let (major, minor) = (u16_at(input, 4), u16_at(input, 6));
        if major != VERSION_MAJOR {
            return Err(FormatError::UnsupportedVersion { major, minor });
        }
        // A newer minor version may grow the header and the metadata record; we skip what we don't know.
        let newer = minor > VERSION_MINOR;
        let header_len = u32_at(input, 8) as u64;
        let total_len = u32_at(input, 12) as u64;
        let meta_len = u32_at(input, 16) as u64;
        let blob_len = u32_at(input, 24) as u64;
        if header_len < HEADER_LEN as u64 || (!newer && header_len != HEADER_LEN as u64) {
            return Err(FormatError::BadLength);
        }
        if total_len > input.len() as u64 {
            return Err(FormatError::Truncated { needed: total_len as usize, got: input.len() });
        }
        let meta_end = header_len + meta_len;
        let blob_start = meta_end.div_ceil(BLOB_ALIGN as u64) * BLOB_ALIGN as u64;
        if blob_start + blob_len != total_len || !blob_len.is_multiple_of(4) {
            return Err(FormatError::BadLength);
        }
        let (header_len, meta_end, blob_start, len) =
            (header_len as usize, meta_end as usize, blob_start as usize, total_len as usize);
        let bytes = &input[..len];

        let stored = u32_at(bytes, CRC_FIELD.start);
        let computed = file_crc(bytes);
        if stored != computed {
            return Err(FormatError::ChecksumMismatch { stored, computed });
        }
        if (!newer && bytes[28..32] != [0; 4]) || bytes[meta_end..blob_start].iter().any(|&b| b != 0) {
            return Err(FormatError::NonZeroPadding);
        }

        let (meta, rest) = postcard::take_from_bytes::<MetaWire<'a>>(&bytes[header_len..meta_end])
            .map_err(|_| FormatError::Metadata)?;
        if !rest.is_empty() && !newer {
            return Err(FormatError::TrailingMetadata);
        }
        let blob = cast_blob(&bytes[blob_start..])?;
        Self::validate(meta, blob, (major, minor), len)
    }

    fn validate(meta: MetaWire<'a>, blob: &'a [f32], version: (u16, u16), len: usize) -> Result<Self, FormatError> {
        let m = meta.num_objectives as usize;
        if !(MIN_OBJECTIVES..=MAX_OBJECTIVES).contains(&m) {
            return Err(FormatError::BadDimension { field: Field::NumObjectives });
        }
        let names = meta.objective_names;
        if names.split(',').count() != m || names.split(',').any(str::is_empty) {
            return Err(FormatError::ObjectiveNames);
        }
        let dim = |v: u32, field| {
            if v == 0 || v as usize > MAX_WIDTH { Err(FormatError::BadDimension { field }) } else { Ok(v as u16) }
        };
        let obs_dim = dim(meta.obs_dim, Field::ObsDim)?;
        let act_dim = dim(meta.act_dim, Field::ActDim)?;
        if !(meta.obs_clip.is_finite() && meta.obs_clip > 0.0) {
            return Err(FormatError::BadDimension { field: Field::ObsClip });
        }
        let arch = decode_layers(meta.layers, obs_dim)?;
        if arch.output() != act_dim as usize {
            return Err(FormatError::OutputWidthMismatch);
        }

        // Families and simplices (§5.3).
        if meta.families.is_empty() || !meta.families.len().is_multiple_of(4) {
            return Err(FormatError::BadDimension { field: Field::NumFamilies });
        }
        let mut num_anchors = 0usize;
        let mut num_simplices = 0usize;
        for (f, entry) in meta.families.chunks_exact(4).enumerate() {
            let anchors = u16_at(entry, 0) as usize;
            if anchors == 0 {
                return Err(FormatError::EmptyFamily { family: f });
            }
            // Checked: on a 32-bit target a hostile family table could overflow the sums.
            num_anchors = num_anchors.checked_add(anchors).ok_or(FormatError::BadLength)?;
            num_simplices = num_simplices.checked_add(u16_at(entry, 2) as usize).ok_or(FormatError::BadLength)?;
        }
        if num_simplices.checked_mul(2 * m) != Some(meta.simplices.len()) {
            return Err(FormatError::BadDimension { field: Field::TableLength });
        }
        let mut first = 0;
        for (f, entry) in meta.families.chunks_exact(4).enumerate() {
            let anchors = u16_at(entry, 0);
            let count = u16_at(entry, 2) as usize;
            for s in 0..count {
                let at = (first + s) * 2 * m;
                if decode_simplex(&meta.simplices[at..at + 2 * m], anchors).is_none() {
                    return Err(FormatError::BadSimplex { family: f, simplex: s });
                }
            }
            first += count;
        }

        // The blob (§6).
        let obs = obs_dim as usize;
        let act = act_dim as usize;
        let stride = 2 * m + 2 * obs + arch.param_count();
        let expected = num_anchors.checked_mul(stride).and_then(|a| a.checked_add(2 * m + 2 * act));
        if expected != Some(blob.len()) {
            let expected = expected.unwrap_or(usize::MAX);
            return Err(FormatError::ParameterCount { expected, got: blob.len() });
        }
        if let Some(index) = blob.iter().position(|v| !v.is_finite()) {
            return Err(FormatError::NonFinite { index });
        }
        let file = Self {
            version,
            len,
            env: meta.env,
            objective_names: names,
            m,
            arch,
            obs_clip: meta.obs_clip,
            action_clip: meta.action_clip,
            families: meta.families,
            simplices: meta.simplices,
            blob,
            num_anchors,
        };
        file.validate_values()?;
        Ok(file)
    }

    fn validate_values(&self) -> Result<(), FormatError> {
        let (m, act) = (self.m, self.act_dim());
        let bad = |field, index| Err(FormatError::BadValue { field, index });
        if let Some(j) = self.objective_scale().iter().position(|&s| s <= 0.0) {
            return bad(Field::ObjectiveScale, m + j);
        }
        let (low, high) = (self.action_low(), self.action_high());
        if let Some(j) = (0..act).find(|&j| low[j] > high[j]) {
            return bad(Field::ActionBounds, 2 * m + j);
        }
        let reference = self.reference_point();
        for a in 0..self.num_anchors {
            let base = self.anchor_offset(a);
            let anchor = self.anchor_at(a);
            if let Some(j) = (0..m).find(|&j| anchor.objectives[j] < reference[j]) {
                return bad(Field::AnchorObjectives, base + j);
            }
            if let Some(j) = anchor.weight.iter().position(|&w| w < 0.0) {
                return bad(Field::AnchorWeight, base + m + j);
            }
            if let Some(j) = anchor.obs_inv_std.iter().position(|&v| v < 0.0) {
                return bad(Field::ObsInvStd, base + 2 * m + self.obs_dim() + j);
            }
        }
        Ok(())
    }

    /// Format version `(major, minor)` of the file.
    pub fn version(&self) -> (u16, u16) {
        self.version
    }
    /// Length of the file in bytes (the header's total length).
    pub fn len(&self) -> usize {
        self.len
    }
    /// Always false: a valid file holds at least one anchor.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Name of the environment the policies were trained on.
    pub fn env(&self) -> &'a str {
        self.env
    }
    /// The objective names, in objective order.
    pub fn objective_names(&self) -> impl Iterator<Item = &'a str> + use<'a> {
        self.objective_names.split(',')
    }
    /// Number of objectives m.
    pub fn num_objectives(&self) -> usize {
        self.m
    }
    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.arch.input()
    }
    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.arch.output()
    }
    /// The MLP architecture.
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }
    /// The normalisation, MLP and action scaling of every policy in the file.
    pub fn shape(&self) -> PolicyShape<'a> {
        PolicyShape {
            architecture: self.arch,
            obs_clip: self.obs_clip,
            action_low: self.action_low(),
            action_high: self.action_high(),
            action_clip: self.action_clip,
        }
    }
    /// The reference point of preference rays, in objective units (§6, §9).
    pub fn reference_point(&self) -> &'a [f32] {
        &self.blob[..self.m]
    }
    /// Per-objective scale of objective space for preference rays (§9); every entry is > 0.
    pub fn objective_scale(&self) -> &'a [f32] {
        &self.blob[self.m..2 * self.m]
    }
    /// Lower action bounds.
    pub fn action_low(&self) -> &'a [f32] {
        let at = 2 * self.m;
        &self.blob[at..at + self.act_dim()]
    }
    /// Upper action bounds.
    pub fn action_high(&self) -> &'a [f32] {
        let at = 2 * self.m + self.act_dim();
        &self.blob[at..at + self.act_dim()]
    }
    /// Number of families.
    pub fn num_families(&self) -> usize {
        self.families.len() / 4
    }
    /// Total number of anchors over all families.
    pub fn num_anchors(&self) -> usize {
        self.num_anchors
    }
    /// Length of an anchor's *record* (observation mean, inverse std, MLP parameters): what the
    /// runtime blends, and the length of the cached-mode buffer.
    pub fn record_len(&self) -> usize {
        2 * self.obs_dim() + self.arch.param_count()
    }

    /// The family with this index.
    pub fn family(&self, index: usize) -> Option<Family<'a>> {
        if index >= self.num_families() {
            return None;
        }
        let (mut first_anchor, mut first_simplex) = (0, 0);
        for entry in self.families.chunks_exact(4).take(index) {
            first_anchor += u16_at(entry, 0) as usize;
            first_simplex += u16_at(entry, 2) as usize;
        }
        Some(self.family_from(index, first_anchor, first_simplex))
    }

    fn family_from(&self, index: usize, first_anchor: usize, first_simplex: usize) -> Family<'a> {
        let entry = &self.families[4 * index..4 * index + 4];
        let row = 2 * self.m;
        let num_simplices = u16_at(entry, 2) as usize;
        Family {
            index,
            first_anchor,
            num_anchors: u16_at(entry, 0) as usize,
            simplices: &self.simplices[first_simplex * row..(first_simplex + num_simplices) * row],
            file: *self,
        }
    }

    /// The families in order.
    pub fn families(&self) -> impl Iterator<Item = Family<'a>> + use<'a> {
        let file = *self;
        let (mut first_anchor, mut first_simplex) = (0, 0);
        (0..self.num_families()).map(move |i| {
            let f = file.family_from(i, first_anchor, first_simplex);
            first_anchor += f.num_anchors;
            first_simplex += f.num_simplices();
            f
        })
    }

    /// The anchor with this global index (families' anchors in order).
    pub fn anchor(&self, index: usize) -> Option<Anchor<'a>> {
        (index < self.num_anchors).then(|| self.anchor_at(index))
    }

    fn anchor_offset(&self, index: usize) -> usize {
        let stride = 2 * self.m + self.record_len();
        2 * self.m + 2 * self.act_dim() + index * stride
    }

    fn anchor_at(&self, index: usize) -> Anchor<'a> {
        let (m, obs) = (self.m, self.obs_dim());
        let base = self.anchor_offset(index);
        let rec = &self.blob[base + 2 * m..base + 2 * m + self.record_len()];
        Anchor {
            objectives: &self.blob[base..base + m],
            weight: &self.blob[base + m..base + 2 * m],
            record: rec,
            obs_mean: &rec[..obs],
            obs_inv_std: &rec[obs..2 * obs],
            params: &rec[2 * obs..],
        }
    }
}

fn cast_blob(bytes: &[u8]) -> Result<&[f32], FormatError> {
    if cfg!(target_endian = "big") {
        return Err(FormatError::Misaligned);
    }
    bytemuck::try_cast_slice(bytes).map_err(|_| FormatError::Misaligned)
}

fn decode_layers(table: &[u8], input: u16) -> Result<Architecture, FormatError> {
    if table.is_empty() || !table.len().is_multiple_of(3) || table.len() / 3 > MAX_LAYERS {
        return Err(FormatError::BadDimension { field: Field::NumLayers });
    }
    let mut layers = [Layer { width: 1, activation: Activation::Identity }; MAX_LAYERS];
    let n = table.len() / 3;
    for (i, (entry, layer)) in table.chunks_exact(3).zip(layers.iter_mut()).enumerate() {
        let width = u16_at(entry, 0);
        if width == 0 || width as usize > MAX_WIDTH {
            return Err(FormatError::BadDimension { field: Field::LayerWidth });
        }
        let activation = Activation::from_code(entry[2]).ok_or(FormatError::BadActivation { layer: i })?;
        *layer = Layer { width, activation };
    }
    Architecture::new(input, &layers[..n]).map_err(|_| FormatError::BadDimension { field: Field::LayerWidth })
}

/// Decodes one simplex row (§5.3): `m` u16 slots, the used ones first. `None` when invalid.
fn decode_simplex(row: &[u8], num_anchors: u16) -> Option<Simplex> {
    let mut s = Simplex { vertices: [NO_VERTEX; MAX_OBJECTIVES], arity: 0 };
    let mut ended = false;
    for (slot, pair) in row.chunks_exact(2).enumerate() {
        let v = u16_at(pair, 0);
        if v == NO_VERTEX {
            ended = true;
            continue;
        }
        if ended || v >= num_anchors || s.vertices[..slot].contains(&v) {
            return None;
        }
        s.vertices[slot] = v;
        s.arity += 1;
    }
    (s.arity >= 2).then_some(s)
}

/// A family: a group of anchors whose simplices form one continuous segment of the front (§5.3).
#[derive(Debug, Clone, Copy)]
pub struct Family<'a> {
    index: usize,
    first_anchor: usize,
    num_anchors: usize,
    simplices: &'a [u8],
    file: FamilyFile<'a>,
}

impl<'a> Family<'a> {
    /// Index of the family in the file.
    pub fn index(&self) -> usize {
        self.index
    }
    /// Number of anchors (at least 1).
    pub fn num_anchors(&self) -> usize {
        self.num_anchors
    }
    /// Global index of the family's first anchor.
    pub fn first_anchor(&self) -> usize {
        self.first_anchor
    }
    /// The anchor with this family-local index.
    pub fn anchor(&self, local: usize) -> Option<Anchor<'a>> {
        (local < self.num_anchors).then(|| self.file.anchor_at(self.first_anchor + local))
    }
    /// Number of simplices (0 for a family whose anchors stand alone).
    pub fn num_simplices(&self) -> usize {
        self.simplices.len() / (2 * self.file.m)
    }
    /// The simplex with this family-local index; its vertices are family-local anchor indices.
    pub fn simplex(&self, index: usize) -> Option<Simplex> {
        let row = 2 * self.file.m;
        let bytes = self.simplices.get(index * row..(index + 1) * row)?;
        decode_simplex(bytes, self.num_anchors as u16)
    }
}

/// One policy of the Pareto set: where it sits in objective space and what it computes.
#[derive(Debug, Clone, Copy)]
pub struct Anchor<'a> {
    /// Its objective vector F(π) (m values).
    pub objectives: &'a [f32],
    /// The weight ω it was last trained with (m values).
    pub weight: &'a [f32],
    /// Observation mean, inverse std and MLP parameters, contiguous: the part the runtime blends.
    pub record: &'a [f32],
    /// Observation normaliser mean (obs_dim values).
    pub obs_mean: &'a [f32],
    /// Observation normaliser inverse standard deviation (obs_dim values).
    pub obs_inv_std: &'a [f32],
    /// MLP parameters in the layout of FORMAT.md §7.
    pub params: &'a [f32],
}

/// A simplex of a family: 2 to m anchors (a segment for 2, a triangle for 3, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simplex {
    vertices: [u16; MAX_OBJECTIVES],
    arity: u8,
}

impl Simplex {
    /// The family-local anchor indices of its vertices.
    pub fn vertices(&self) -> &[u16] {
        &self.vertices[..self.arity as usize]
    }
}
