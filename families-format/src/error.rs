//! Decoding errors. Each variant names the FORMAT.md section whose rule the input broke.

use core::fmt;

/// Why a byte string is not a valid family file.
///
/// Decoding is total: every input yields either a [`crate::FamilyFile`] or one of these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FormatError {
    /// Shorter than the fixed header or than the total length it declares (§2).
    Truncated {
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        got: usize,
    },
    /// The first four bytes are not `PGMF` (§2).
    BadMagic,
    /// A major version this reader does not implement (§3).
    UnsupportedVersion {
        /// Major version in the file.
        major: u16,
        /// Minor version in the file.
        minor: u16,
    },
    /// The lengths in the header do not add up (§2).
    BadLength,
    /// The CRC-32 over the file does not match the stored one (§4).
    ChecksumMismatch {
        /// CRC stored in the header.
        stored: u32,
        /// CRC computed over the input.
        computed: u32,
    },
    /// The parameter blob does not start at a 4-byte aligned address in memory, or the target is
    /// big-endian (§6). Load the file into an aligned buffer (the firmware's `include_bytes!` wrapper,
    /// `AlignedBytes` on std).
    Misaligned,
    /// The postcard metadata record does not decode (§5).
    Metadata,
    /// Bytes left over after the metadata record of a file of a version this reader fully knows (§3, §5).
    TrailingMetadata,
    /// A padding byte is not zero (§2).
    NonZeroPadding,
    /// A dimension or count is outside its documented range (§5).
    BadDimension {
        /// Which field.
        field: Field,
    },
    /// An activation code other than 0, 1, 2 (§5.2).
    BadActivation {
        /// Layer index.
        layer: usize,
    },
    /// The last layer's width differs from the action dimension (§5.2).
    OutputWidthMismatch,
    /// The blob length does not match what the dimensions, architecture and anchor count imply (§6).
    ParameterCount {
        /// f32 values expected.
        expected: usize,
        /// f32 values present.
        got: usize,
    },
    /// A NaN or infinity in the blob (§6), at this f32 index.
    NonFinite {
        /// Index into the blob, in f32 units.
        index: usize,
    },
    /// A value out of its documented range (§6), e.g. a zero objective scale.
    BadValue {
        /// Which field.
        field: Field,
        /// Index into the blob, in f32 units.
        index: usize,
    },
    /// A family without anchors (§5.3).
    EmptyFamily {
        /// Family index.
        family: usize,
    },
    /// A simplex with a vertex index out of range, a repeated vertex or a bad arity (§5.3).
    BadSimplex {
        /// Family index.
        family: usize,
        /// Simplex index within the family.
        simplex: usize,
    },
    /// The objective name list does not have one name per objective (§5.1).
    ObjectiveNames,
}

/// The field an error refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Field {
    /// Number of objectives m.
    NumObjectives,
    /// Observation dimension.
    ObsDim,
    /// Action dimension.
    ActDim,
    /// Number of layers.
    NumLayers,
    /// A layer width.
    LayerWidth,
    /// Observation clip.
    ObsClip,
    /// Number of families.
    NumFamilies,
    /// A table's byte length.
    TableLength,
    /// Objective scale (must be > 0).
    ObjectiveScale,
    /// Action bounds (low ≤ high).
    ActionBounds,
    /// Anchor objectives (must weakly dominate the reference point).
    AnchorObjectives,
    /// Anchor weight (must be ≥ 0).
    AnchorWeight,
    /// Observation inverse std (must be ≥ 0).
    ObsInvStd,
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated { needed, got } => write!(f, "truncated: need {needed} bytes, got {got}"),
            Self::BadMagic => write!(f, "not a family file (bad magic)"),
            Self::UnsupportedVersion { major, minor } => {
                write!(f, "unsupported format version {major}.{minor} (this reader: {}.x)", crate::VERSION_MAJOR)
            }
            Self::BadLength => write!(f, "header lengths are inconsistent"),
            Self::ChecksumMismatch { stored, computed } => {
                write!(f, "checksum mismatch: stored {stored:#010x}, computed {computed:#010x}")
            }
            Self::Misaligned => write!(f, "parameter blob is not 4-byte aligned in memory (or big-endian target)"),
            Self::Metadata => write!(f, "metadata record does not decode"),
            Self::TrailingMetadata => write!(f, "trailing bytes after the metadata record"),
            Self::NonZeroPadding => write!(f, "non-zero padding byte"),
            Self::BadDimension { field } => write!(f, "{field:?} out of range"),
            Self::BadActivation { layer } => write!(f, "layer {layer}: unknown activation"),
            Self::OutputWidthMismatch => write!(f, "last layer width differs from the action dimension"),
            Self::ParameterCount { expected, got } => {
                write!(f, "parameter blob holds {got} f32 values, the header implies {expected}")
            }
            Self::NonFinite { index } => write!(f, "non-finite number at blob index {index}"),
            Self::BadValue { field, index } => write!(f, "{field:?} out of range at blob index {index}"),
            Self::EmptyFamily { family } => write!(f, "family {family} has no anchors"),
            Self::BadSimplex { family, simplex } => write!(f, "family {family}: simplex {simplex} is invalid"),
            Self::ObjectiveNames => write!(f, "objective names do not match the number of objectives"),
        }
    }
}

impl core::error::Error for FormatError {}
