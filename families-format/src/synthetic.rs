//! Synthetic family files for tests, benchmarks and the firmware example, until trained ones exist.
//!
//! Anchors lie on the concave front `|F| = 1` (the positive part of the unit sphere, scaled by
//! objective), families split it into contiguous pieces; for 2 objectives each family is a chain of
//! segments, for 3 a triangulated patch. Parameters and normaliser statistics are pseudo-random from
//! the seed (SplitMix64), so the same seed always gives the same bytes.

// Grid and matrix code reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

use std::vec::Vec;

use crate::{AnchorData, Architecture, EncodeError, FamilyData, FileSpec, encode};

/// Deterministic 64-bit generator (SplitMix64); tiny, no dependency.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
}

/// What synthetic file to build.
#[derive(Debug, Clone)]
pub struct Synthetic {
    /// Environment name written into the file.
    pub env: &'static str,
    /// Number of objectives: 2 (chains of segments) or 3 (triangulated patches).
    pub num_objectives: usize,
    /// The MLP.
    pub architecture: Architecture,
    /// Number of families.
    pub families: usize,
    /// For m = 2: anchors per family. For m = 3: the patch's grid resolution (anchors per side).
    pub anchors_per_family: usize,
    /// Seed of every random value.
    pub seed: u64,
}

impl Synthetic {
    /// The family data (before encoding).
    pub fn families(&self) -> Vec<FamilyData> {
        let mut rng = SplitMix64::new(self.seed);
        let arch = self.architecture;
        let anchor = |objectives: Vec<f32>, rng: &mut SplitMix64| {
            let total: f32 = objectives.iter().sum();
            let fan_in = (arch.input() as f32).sqrt();
            AnchorData {
                weight: objectives.iter().map(|o| o / total.max(1e-6)).collect(),
                objectives,
                obs_mean: (0..arch.input()).map(|_| rng.uniform(-0.5, 0.5)).collect(),
                obs_inv_std: (0..arch.input()).map(|_| rng.uniform(0.5, 2.0)).collect(),
                params: (0..arch.param_count()).map(|_| rng.uniform(-1.0, 1.0) / fan_in).collect(),
            }
        };
        let scale = [100.0f32, 10.0, 1.0];
        let n = self.anchors_per_family.max(1);
        let mut out = Vec::new();
        for f in 0..self.families {
            let mut fam = FamilyData::default();
            if self.num_objectives == 2 {
                // Family f covers the angles [f, f+1) / families of the quarter circle, with a small gap.
                let span = core::f32::consts::FRAC_PI_2 / self.families as f32;
                for k in 0..n {
                    let t = if n == 1 { 0.5 } else { k as f32 / (n - 1) as f32 };
                    let angle = span * (f as f32 + 0.05 + 0.9 * t);
                    fam.anchors.push(anchor(vec![scale[0] * angle.cos(), scale[1] * angle.sin()], &mut rng));
                }
                fam.simplices = (1..n as u16).map(|k| vec![k - 1, k]).collect();
            } else {
                // A triangular grid of resolution n over one sector of the octant of the sphere.
                let span = core::f32::consts::FRAC_PI_2 / self.families as f32;
                let mut index = vec![vec![0u16; n]; n];
                for i in 0..n {
                    for j in 0..n - i {
                        let (a, b) =
                            if n == 1 { (0.5, 0.5) } else { (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32) };
                        let azimuth = span * (f as f32 + 0.05 + 0.9 * a);
                        let polar = core::f32::consts::FRAC_PI_2 * (0.1 + 0.8 * b);
                        let dir = [polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos()];
                        index[i][j] = fam.anchors.len() as u16;
                        fam.anchors.push(anchor(dir.iter().zip(scale).map(|(d, s)| d * s).collect(), &mut rng));
                    }
                }
                for i in 0..n.saturating_sub(1) {
                    for j in 0..n - 1 - i {
                        fam.simplices.push(vec![index[i][j], index[i + 1][j], index[i][j + 1]]);
                        if j + 1 < n - 1 - i {
                            fam.simplices.push(vec![index[i + 1][j], index[i + 1][j + 1], index[i][j + 1]]);
                        }
                    }
                }
            }
            out.push(fam);
        }
        out
    }

    /// The file spec (names `f0`, `f1`, ...; actions in `[-1, 1]`; derived reference point and scale).
    pub fn spec(&self) -> FileSpec {
        let names: Vec<std::string::String> = (0..self.num_objectives).map(|j| std::format!("f{j}")).collect();
        let names: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let mut spec = FileSpec::new(self.env, &names, self.architecture);
        spec.reference_point = Some(std::vec![0.0; self.num_objectives]);
        spec
    }

    /// The encoded file.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        encode(&self.spec(), &self.families())
    }
}
