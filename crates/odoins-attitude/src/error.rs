//! Errors of this crate.

/// What can go wrong when solving for an attitude.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AttitudeError {
    /// The reference vectors are (nearly) collinear or zero, so they do not fix a rotation (Lemma 1 needs two independent ones).
    #[error("reference vectors are collinear or zero: attitude is not determined")]
    CollinearVectors,
    /// Wahba's problem needs at least two vector pairs.
    #[error("need at least 2 vector pairs, got {got}")]
    TooFewPairs {
        /// How many pairs were given.
        got: usize,
    },
    /// A vector or weight was NaN/infinite (or a weight negative).
    #[error("vector pair {index} has a non-finite component or an invalid weight")]
    NonFinite {
        /// Index of the offending pair.
        index: usize,
    },
}
