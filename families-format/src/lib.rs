//! The PGMORL family file: the one format that joins the trainer and the policy runtime.
//!
//! A family file holds the continuous Pareto representation of a trained policy set (Xu et al., ICML
//! 2020, §3.5): policy *families*, each an ordered list of *anchors* (policies with their objective
//! vector, training weight, observation normaliser and MLP parameters) joined by *simplices* on the
//! front. The byte-level specification is `FORMAT.md` beside this crate; each decoding step names the
//! section it implements.
//!
//! Decoding is `no_std`, zero-copy and total: [`FamilyFile::parse`] returns a validated view that
//! borrows the input, or a [`FormatError`]; it never panics and its work is linear in the input length.
//! The encoder ([`encode`]) needs the `std` feature.
//!
//! ```
//! # #[cfg(feature = "std")] {
//! use pgmorl_format::{encode, AlignedBytes, AnchorData, Architecture, FamilyData, FamilyFile, FileSpec};
//! let arch = Architecture::tanh_mlp(3, &[4], 2).unwrap();
//! let anchor = |o: [f32; 2]| AnchorData {
//!     objectives: o.to_vec(),
//!     weight: vec![0.5, 0.5],
//!     obs_mean: vec![0.0; 3],
//!     obs_inv_std: vec![1.0; 3],
//!     params: vec![0.1; arch.param_count()],
//! };
//! let spec = FileSpec::new("demo", &["speed", "energy"], arch);
//! let family = FamilyData { anchors: vec![anchor([1.0, 0.0]), anchor([0.0, 1.0])], simplices: vec![vec![0, 1]] };
//! let bytes = AlignedBytes::new(&encode(&spec, &[family]).unwrap());
//! let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
//! assert_eq!(file.num_anchors(), 2);
//! assert_eq!(file.family(0).unwrap().simplex(0).unwrap().vertices(), &[0, 1]);
//! # }
//! ```
#![no_std]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
#[macro_use]
extern crate std;

mod crc;
#[cfg(feature = "std")]
mod encode;
mod error;
mod file;
pub mod layout;
#[cfg(feature = "std")]
pub mod synthetic;

pub use crc::{Crc32, crc32};
#[cfg(feature = "std")]
pub use encode::{AlignedBytes, AnchorData, EncodeError, FamilyData, FileSpec, encode};
pub use error::{Field, FormatError};
pub use file::{Anchor, BLOB_ALIGN, CRC_FIELD, Family, FamilyFile, HEADER_LEN, MAGIC, NO_VERTEX, Simplex, seal};
pub use layout::{Activation, Architecture, ArchitectureError, Layer};

/// Major format version this crate reads and writes (FORMAT.md §3).
pub const VERSION_MAJOR: u16 = 1;
/// Minor format version this crate writes (FORMAT.md §3).
pub const VERSION_MINOR: u16 = 0;
/// Fewest objectives a file may declare.
pub const MIN_OBJECTIVES: usize = 2;
/// Most objectives a file may declare.
pub const MAX_OBJECTIVES: usize = 8;

/// Everything besides the parameters that turns an observation into an action: observation clip,
/// MLP architecture and action scaling (FORMAT.md §10). Shared by every policy of a file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyShape<'a> {
    /// The MLP.
    pub architecture: Architecture,
    /// Normalised observations are clipped to `[-obs_clip, obs_clip]`.
    pub obs_clip: f32,
    /// Action lower bounds (act_dim values).
    pub action_low: &'a [f32],
    /// Action upper bounds (act_dim values).
    pub action_high: &'a [f32],
    /// Clip the MLP output to `[-1, 1]` before scaling it to `[low, high]`.
    pub action_clip: bool,
}
