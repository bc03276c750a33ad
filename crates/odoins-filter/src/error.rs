//! The crate's error type.

use odoins_attitude::AttitudeError;

/// Everything that can go wrong in calibration and alignment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FilterError {
    /// Too few samples for the requested operation.
    #[error("need at least {needed} samples, got {got}")]
    TooFewSamples {
        /// Minimum needed.
        needed: usize,
        /// Supplied.
        got: usize,
    },
    /// A calibration window does not lie inside the data.
    #[error("calibration window {window} = [{start}, {end}) invalid for {len} samples")]
    WindowOutOfRange {
        /// Window number.
        window: usize,
        /// Start index (inclusive).
        start: usize,
        /// End index (exclusive).
        end: usize,
        /// Data length.
        len: usize,
    },
    /// The pre-calibration's scale factor is outside [`crate::align::PLAUSIBLE_K`].
    #[error(
        "the pre-calibration gives an odometer scale factor k = {k:.4} (y = v/k) from \
         {windows} TYPE1 window(s), {window_s:.1} s in all, outside 0.7–1.3: is the speed in \
         km/h (k ≈ 0.28) or in other units, the accelerometer in g (k ≈ 0.1), an IMU axis \
         mis-declared, the odometer sampled too coarsely (about 1 Hz) for the speed changes it \
         must follow, or (windows of a few seconds) too little constant-attitude acceleration \
         found, e.g. with a gyro bias beyond its declared prior?"
    )]
    ImplausibleScaleFactor {
        /// The pre-calibrated k.
        k: f64,
        /// TYPE1 windows the pre-calibration used.
        windows: usize,
        /// Their total length (s).
        window_s: f64,
    },
    /// No usable constant-attitude (TYPE1) window was supplied.
    #[error("no usable TYPE1 window (need ≥ {min_len} samples with varying acceleration)")]
    NoCalibrationWindows {
        /// Minimum window length in samples.
        min_len: usize,
    },
    /// The windows carry no excitation: the odometer speed is (nearly) linear
    /// in time, so `k C_m^b e₂` is confounded with gravity (eq. 21 needs ḟ ≠ 0).
    #[error("pre-calibration degenerate: detrended speed energy {energy_m2ps2:e} (m/s)²")]
    DegenerateCalibration {
        /// Σ of the squared detrended speed over all windows, noise removed ((m/s)²).
        energy_m2ps2: f64,
    },
    /// The odometer's forward axis points backwards in the IMU frame: no member
    /// of the indistinguishable set has both `k > 0` and small mounting angles
    /// (remark 2), so the sign convention of the data is wrong.
    #[error(
        "odometer forward axis points backwards in the IMU frame (w_y = {w_y_mps:.4}): \
         the speed sign or the IMU axes (--imu-axes) are wrong"
    )]
    ReversedOdometer {
        /// Forward component of the identified `w = k C_m^b e₂`.
        w_y_mps: f64,
    },
    /// Coarse alignment could not solve Wahba's problem.
    #[error("coarse alignment failed at {epochs} epochs: {source}")]
    CoarseAlignment {
        /// Number of vector pairs tried.
        epochs: usize,
        /// The attitude solver's error.
        source: AttitudeError,
    },
    /// A configuration value is out of range.
    #[error("invalid configuration: {field} = {value}")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// Rejected value.
        value: f64,
    },
    /// The covariance lost positive definiteness (a diagonal element ≤ 0 or NaN).
    #[error("covariance not positive definite at sample {sample}, state {state}: {value:e}")]
    NotPositiveDefinite {
        /// Sample index.
        sample: usize,
        /// State index.
        state: usize,
        /// Offending diagonal value.
        value: f64,
    },
    /// A self-contained start was asked for without its coarse alignment
    /// (see [`crate::Aligner::with_coarse`]).
    #[error("a self-contained start needs its coarse alignment (Aligner::with_coarse)")]
    NeedsCoarseAlignment,
    /// The levelling window of a known-heading start is unusable.
    #[error("{reason}")]
    Levelling {
        /// Why.
        reason: &'static str,
    },
    /// A streaming object was used after it had returned an error.
    #[error("used after an earlier error; start a new one")]
    Spent,
    /// The GNSS aiding's input is unusable ([`crate::gnss::GnssAiding::new`]).
    #[error("GNSS aiding: {reason}")]
    Gnss {
        /// Why.
        reason: &'static str,
    },
}
