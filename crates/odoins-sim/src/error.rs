//! The simulator's error type.

/// What can go wrong reading a scenario or simulating it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The TOML did not parse or did not match the schema; toml's message
    /// names the offending key and line.
    #[error("scenario TOML: {message}")]
    Toml {
        /// toml's diagnostic (includes the field name and position).
        message: String,
    },
    /// A scalar field of the scenario is out of its valid range.
    #[error("scenario field `{field}` = {value}: {reason}")]
    InvalidField {
        /// Dotted TOML path of the field, e.g. `imu.gyro_arw_deg_per_sqrt_h`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// A field of one trajectory segment is out of its valid range.
    #[error("segments[{index}].{field} = {value}: {reason}")]
    InvalidSegment {
        /// Zero-based index into `segments`.
        index: usize,
        /// Field name inside the segment.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// The trajectory has no segments.
    #[error("the scenario has no trajectory segments")]
    NoSegments,
    /// The drive does not last a whole number of IMU samples.
    #[error("drive duration {duration_s} s is not a whole number of samples at {rate_hz} Hz")]
    DurationNotWholeSamples {
        /// Sum of the segment durations (s).
        duration_s: f64,
        /// IMU rate (Hz).
        rate_hz: f64,
    },
}
