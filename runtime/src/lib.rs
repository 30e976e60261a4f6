//! Allocation-free policy runtime for PGMORL family files.
//!
//! A [`Runtime`] borrows a parsed [`FamilyFile`], maps a preference over the objectives (or target
//! objectives) to a point of the continuous Pareto front — a family, a simplex and barycentric
//! coordinates — and evaluates the policy there: normalise the observation, run the MLP with the
//! anchors' parameters blended by those coordinates, scale the action. No heap, no
//! `std`; every buffer is sized by the const generic `W` (the widest layer) and checked at load. No
//! `unsafe` either, except the dense-layer kernel for Arm VFP cores (feature `arm-asm`, on by
//! default; inline assembly with its safety argument), which computes the portable kernel's results
//! bit for bit.
//!
//! Two modes:
//! * **streamed** ([`Runtime::streamed`]): blends the anchors while reading them from the file, with
//!   O(`W`) scratch whatever the network size;
//! * **cached** ([`Runtime::cached`]): writes the blended record into a caller buffer once per
//!   preference change, for the fastest `act`.
//!
//! ```
//! # use pgmorl_format::{encode, AlignedBytes, AnchorData, Architecture, FamilyData, FileSpec};
//! # let arch = Architecture::tanh_mlp(3, &[8], 2).unwrap();
//! # let anchor = |o: [f32; 2], p: f32| AnchorData { objectives: o.to_vec(), weight: vec![0.5; 2],
//! #     obs_mean: vec![0.0; 3], obs_inv_std: vec![1.0; 3], params: vec![p; arch.param_count()] };
//! # let fam = FamilyData { anchors: vec![anchor([1.0, 0.0], 0.1), anchor([0.0, 1.0], -0.1)], simplices: vec![vec![0, 1]] };
//! # let file_bytes = AlignedBytes::new(&encode(&FileSpec::new("demo", &["a", "b"], arch), &[fam]).unwrap());
//! use pgmorl_format::FamilyFile;
//! use pgmorl_runtime::Runtime;
//!
//! let file = FamilyFile::parse(file_bytes.as_bytes())?;
//! let mut rt = Runtime::<64>::streamed(file)?;
//! let point = rt.set_preference(&[0.7, 0.3])?;
//! assert_eq!(point.family, 0);
//! let mut action = [0.0; 2];
//! rt.act(&[0.1, 0.2, 0.3], &mut action)?;
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![deny(missing_docs)]
// One audited exception: the Arm VFP kernel (`kernel_arm`, its reason and safety argument there).
#![deny(unsafe_code)]

pub mod activation;
#[cfg(all(feature = "arm-asm", target_arch = "arm", target_abi = "eabihf"))]
mod kernel_arm;
pub mod mlp;
pub mod select;

use core::fmt;

pub use mlp::Scratch;
pub use pgmorl_format::{FamilyFile, FormatError};
pub use select::Selection;

/// Errors of the runtime. Each leaves the runtime's state as it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// The file's widest layer (or observation) exceeds the capacity `W` chosen at compile time.
    Capacity {
        /// Width the file needs.
        needed: usize,
        /// The const generic `W`.
        capacity: usize,
    },
    /// The cached-mode buffer has the wrong length (it must be [`FamilyFile::record_len`]).
    CacheLen {
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The observation (or MLP input) has the wrong length.
    InputDim(usize, usize),
    /// The action (or MLP output) buffer has the wrong length.
    OutputDim(usize, usize),
    /// A parameter slice or record has the wrong length for the architecture.
    ParamCount(usize, usize),
    /// `params` and `coords` of a blend differ in length, are empty or exceed 8.
    BlendArity,
    /// The observation has a NaN or infinity at this index.
    NonFiniteObservation {
        /// Index of the first bad component.
        index: usize,
    },
    /// The preference or target has the wrong number of components.
    PreferenceDim {
        /// The file's number of objectives.
        expected: usize,
        /// Components given.
        got: usize,
    },
    /// A preference component is negative or not finite, or a target component not finite.
    BadPreference {
        /// Index of the first bad component.
        index: usize,
    },
    /// Every preference component is zero.
    ZeroPreference,
    /// No point of the front has finite scaled objectives `(F − r)/s` (they overflow f32).
    NoFinitePoint,
    /// The policy's action has a NaN or infinity at this index (its parameters overflow for this
    /// observation); the action buffer is left as it was, so the controller can keep its safe action.
    NonFiniteAction {
        /// Index of the first bad component.
        index: usize,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Capacity { needed, capacity } => {
                write!(f, "network needs width {needed}, runtime capacity W is {capacity}")
            }
            Self::CacheLen { expected, got } => write!(f, "cache buffer has {got} floats, needs {expected}"),
            Self::InputDim(e, g) => write!(f, "observation has {g} values, expected {e}"),
            Self::OutputDim(e, g) => write!(f, "action buffer has {g} values, expected {e}"),
            Self::ParamCount(e, g) => write!(f, "parameter slice has {g} values, expected {e}"),
            Self::BlendArity => write!(f, "blend needs 1 to 8 parameter slices, one coordinate each"),
            Self::NonFiniteObservation { index } => write!(f, "observation component {index} is not finite"),
            Self::PreferenceDim { expected, got } => write!(f, "got {got} objective values, file has {expected}"),
            Self::BadPreference { index } => write!(f, "preference component {index} is negative or not finite"),
            Self::ZeroPreference => write!(f, "preference is all zeros"),
            Self::NoFinitePoint => write!(f, "no point of the front has finite scaled objectives"),
            Self::NonFiniteAction { index } => write!(f, "action component {index} is not finite"),
        }
    }
}

impl core::error::Error for Error {}

/// A policy runtime over one family file. `W` bounds the observation dimension and every layer width.
#[derive(Debug)]
pub struct Runtime<'f, 'c, const W: usize> {
    file: FamilyFile<'f>,
    selection: Selection,
    cache: Option<&'c mut [f32]>,
    scratch: Scratch<W>,
}

impl<'f, 'c, const W: usize> Runtime<'f, 'c, W> {
    /// A streamed-mode runtime, starting at the equal-weight preference.
    pub fn streamed(file: FamilyFile<'f>) -> Result<Self, Error> {
        Self::with_cache(file, None)
    }

    /// A cached-mode runtime writing blended records into `cache`, of length
    /// [`FamilyFile::record_len`]; starts at the equal-weight preference.
    pub fn cached(file: FamilyFile<'f>, cache: &'c mut [f32]) -> Result<Self, Error> {
        if cache.len() != file.record_len() {
            return Err(Error::CacheLen { expected: file.record_len(), got: cache.len() });
        }
        Self::with_cache(file, Some(cache))
    }

    fn with_cache(file: FamilyFile<'f>, cache: Option<&'c mut [f32]>) -> Result<Self, Error> {
        let needed = file.architecture().max_width();
        if needed > W {
            return Err(Error::Capacity { needed, capacity: W });
        }
        let equal = [1.0f32; pgmorl_format::MAX_OBJECTIVES];
        let selection = select::preference_point(&file, &equal[..file.num_objectives()])?;
        let mut rt = Self { file, selection, cache, scratch: Scratch::new() };
        rt.refresh_cache();
        Ok(rt)
    }

    /// The file this runtime evaluates.
    pub fn file(&self) -> &FamilyFile<'f> {
        &self.file
    }

    /// The current point of the front.
    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    /// Moves to the point of the continuous front that preference `weight` selects: the best
    /// Tchebycheff compromise, on the preference ray where the ray meets the front (FORMAT.md §9.2).
    pub fn set_preference(&mut self, weight: &[f32]) -> Result<&Selection, Error> {
        let sel = select::preference_point(&self.file, weight)?;
        Ok(self.select(sel))
    }

    /// Moves to the point of the continuous front closest to target objectives (FORMAT.md §9.3).
    pub fn set_target(&mut self, objectives: &[f32]) -> Result<&Selection, Error> {
        let sel = select::target_point(&self.file, objectives)?;
        Ok(self.select(sel))
    }

    fn select(&mut self, selection: Selection) -> &Selection {
        self.selection = selection;
        self.refresh_cache();
        &self.selection
    }

    /// The records and coordinates of the current point, zero coordinates dropped.
    fn blend_parts(&self) -> ([&'f [f32]; pgmorl_format::MAX_OBJECTIVES], [f32; pgmorl_format::MAX_OBJECTIVES], usize) {
        let mut records: [&'f [f32]; pgmorl_format::MAX_OBJECTIVES] = [&[]; pgmorl_format::MAX_OBJECTIVES];
        let mut coords = [0.0; pgmorl_format::MAX_OBJECTIVES];
        let mut k = 0;
        for (&a, &c) in self.selection.anchors.iter().zip(&self.selection.coords) {
            if let (true, Some(anchor)) = (c != 0.0, self.file.anchor(a as usize)) {
                records[k] = anchor.record;
                coords[k] = c;
                k += 1;
            }
        }
        (records, coords, k)
    }

    fn refresh_cache(&mut self) {
        let (records, coords, k) = self.blend_parts();
        if let (Some(cache), true) = (self.cache.as_deref_mut(), k > 0) {
            mlp::blend_into(&records[..k], &coords[..k], cache);
        }
    }

    /// The blended record of the current point (cached mode), or `None` in streamed mode.
    pub fn cached_record(&self) -> Option<&[f32]> {
        self.cache.as_deref()
    }

    /// Computes the action for `obs` at the current point of the front.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), Error> {
        let shape = self.file.shape();
        match self.cache.as_deref() {
            Some(cache) => mlp::act(&shape, cache, obs, action, &mut self.scratch),
            None => {
                let (records, coords, k) = self.blend_parts();
                mlp::act_blend(&shape, &records[..k], &coords[..k], obs, action, &mut self.scratch)
            }
        }
    }
}
