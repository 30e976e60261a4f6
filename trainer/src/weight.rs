//! The weight vector ω of a task: a preference over the objectives.

use crate::TrainerError;

/// A weight ω ∈ Δ^m: finite, non-negative components, normalised to sum 1 (as the reference code's
/// weighted-sum scalarisation does).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Weight(Vec<f32>);

impl Weight {
    /// Validates and sum-normalises `w`; at least 2 components, none negative or non-finite, not all
    /// zero.
    pub fn new(w: &[f32]) -> Result<Self, TrainerError> {
        let bad = |reason| Err(TrainerError::Weight { weight: format!("{w:?}"), reason });
        if w.len() < pgmorl_format::MIN_OBJECTIVES || w.len() > pgmorl_format::MAX_OBJECTIVES {
            return bad("a weight has 2 to 8 components, one per objective");
        }
        if w.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return bad("every component must be finite and non-negative");
        }
        let sum: f32 = w.iter().sum();
        if sum <= 0.0 {
            return bad("at least one component must be positive");
        }
        Ok(Self(w.iter().map(|v| v / sum).collect()))
    }

    /// Parses `"0.5,0.5"`.
    pub fn parse(text: &str) -> Result<Self, TrainerError> {
        let values: Result<Vec<f32>, _> = text.split(',').map(|s| s.trim().parse::<f32>()).collect();
        match values {
            Ok(v) => Self::new(&v),
            Err(_) => Err(TrainerError::Weight {
                weight: format!("{text:?}"),
                reason: "expected comma-separated numbers, e.g. 0.5,0.5",
            }),
        }
    }

    /// The components (summing to 1).
    pub fn as_slice(&self) -> &[f32] {
        &self.0
    }

    /// Number of objectives.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Never true for a constructed weight.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}
