//! Errors of this crate.

/// What can go wrong in an observability analysis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ObserveError {
    /// Too few samples for the smoothing window.
    #[error("{samples} samples is too short: need at least {needed}")]
    TooShort {
        /// Samples given.
        samples: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A configuration value is out of range.
    #[error("configuration field `{field}` = {value} is out of range")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The local cross-check needs one constant-attitude segment to start its
    /// linearisation (coarse attitude) and the drive has none.
    #[error("no constant-attitude segment to start the linearisation from ({samples} samples)")]
    NoConstantAttitudeSegment {
        /// Samples given.
        samples: usize,
    },
    /// A singular value decomposition did not converge.
    #[error("SVD of the {what} matrix did not converge")]
    Svd {
        /// Which matrix.
        what: &'static str,
    },
}
