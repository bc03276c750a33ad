//! Errors of this crate.

/// What can go wrong in the odometer model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OdometerError {
    /// Remark 2's prior (`k > 0`, `|αx|, |αz| < π/2`) does not single out one
    /// member of the indistinguishable set.
    #[error(
        "small-angle prior matches {matching} members of the indistinguishable set, need exactly 1"
    )]
    PriorNotUnique {
        /// How many members satisfy the prior.
        matching: usize,
    },
    /// A sample with a NaN or infinite component.
    #[error("non-finite sample (NaN or infinity in the IMU increment or odometer speed)")]
    NonFiniteSample,
}
