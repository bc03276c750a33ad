//! TYPE1/2/3 segment detection from sensor data only (Theorem 1's conditions).
//!
//! # Rule
//! With `x̄` a centred moving average over `W` = [`crate::ObserveConfig::smoothing_window_s`]
//! and `σ(·)` the standard deviation that white sensor noise alone gives it:
//!
//! - **rotating** (`ω_nb^b ≠ 0`): `‖ω̄_ib^b‖ > ω_ie + |ȳ|·1.05/(R cos L) + b_g,max + n·σ(ω̄)`,
//!   with `b_g,max` = [`GYRO_BIAS_NORM_BOUND_SIGMAS`] σ of the per-axis bias prior.
//!   The gyro senses `ω_ie^b + ω_en^b + ω_nb^b + b_g` with `‖ω_en‖ ≤ v/(R cos L)` (the
//!   transport rate; 1.05 covers the scale factor and the ellipsoid), so a rate
//!   above that floor can only be an attitude change; `σ(ω̄) = ARW/√W`.
//! - **jerk** (`ḟ^b ≠ 0`): `‖ḟ̄^b‖ > n·σ(ḟ̄) + g·|ȳ|·1.05/(R cos L) + 2.1·ω_ie·|ẏ|`,
//!   `ḟ̄` the difference of adjacent averages, `σ(ḟ̄) = √2·VRW/√W / W`; the
//!   deterministic terms are the transport rate turning gravity in the body
//!   frame and the Coriolis force changing with speed, plus
//!   [`NUMERICAL_JERK_FLOOR_MPS3`] (they matter only for noise-free data).
//! - Samples within one window of a rotating sample are neither rotating nor
//!   steady (the averages straddle the edge).
//!
//! Segments: runs of rotating samples are **TYPE3**; runs of non-rotating
//! samples with jerk (gaps < [`crate::ObserveConfig::merge_gap_s`] bridged, because
//! the jerk of a smooth speed change passes through zero at peak
//! acceleration) are **TYPE1**; the remaining non-rotating runs of at least
//! [`crate::ObserveConfig::min_steady_s`] are **TYPE2** candidates — constant-attitude
//! segments each contributing one `α = k C_m^b ẏ − f^b` vector; Theorem 1's
//! TYPE2 condition (two non-collinear `α`) is a property of a *pair* and is
//! judged by the metrics ([`crate::metrics`]).
//!
//! Excitation: TYPE3 the peak `‖ω̄‖` (rad/s), TYPE1 the peak `‖ḟ̄‖` (m/s³),
//! TYPE2 the angle (rad) between the segment's `α` and the duration-weighted
//! mean `α` of all TYPE2 segments (the tilt difference that TYPE2
//! pairs need).

use serde::{Deserialize, Serialize};

/// The gyro-bias norm bound of the rotation test, in σ of the per-axis bias
/// prior: `√χ²₃(0.999) = 4.03`, the norm a bias drawn from that prior stays
/// below in 99.9 % of drives.
///
/// Why not 1σ (before, issue 13): a MEMS bias prior of 50 °/h per axis puts
/// the norm above 50 °/h in 80 % of drives, and (with Earth rate) above the
/// whole floor — ≈ 170 °/h on `scenarios/mems_gnss.toml`: Earth rate 15, the
/// 1σ 50 and 6σ of the 0.5 s mean's white noise 100 — in a few per cent
/// (2 of the 100 Monte Carlo runs from seed 1000): every sample then read as rotating, the TYPE1 windows of the drive's
/// acceleration shrank to 0.6–0.8 s, and the pre-calibration failed with
/// k = 0.27 and 0.67 (Monte Carlo seeds 1026 and 1038, biases of 159 and
/// 152 °/h). For a navigation-grade gyro (0.01 °/h) the bound is 0.04 °/h
/// against Earth rate's 15 °/h: the same detections.
pub const GYRO_BIAS_NORM_BOUND_SIGMAS: f64 = 4.03;

/// The rotation threshold at standstill (rad/s) before the transport-rate
/// term: Earth rate, the gyro-bias norm bound
/// ([`GYRO_BIAS_NORM_BOUND_SIGMAS`]) and `n_sigma` σ of the averaged white
/// noise (`sigma_mean_radps`).
pub fn rotation_floor_radps(
    gyro_bias_sigma_radps: f64,
    n_sigma: f64,
    sigma_mean_radps: f64,
) -> f64 {
    odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS
        + GYRO_BIAS_NORM_BOUND_SIGMAS * gyro_bias_sigma_radps
        + n_sigma * sigma_mean_radps
}

/// Jerk below this is float round-off of `Δv/dt` differences, not motion
/// (m/s³): far below a vehicle's jerk (≳ 1e-2) and below the noise term of any
/// real accelerometer (≈ 1e-4 for 1 µg/√Hz); it only matters for noise-free data.
pub const NUMERICAL_JERK_FLOOR_MPS3: f64 = 1e-8;

/// Which of Theorem 1's trajectory types a segment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// Constant attitude with changing specific force (`ω_nb^b = 0`, `ḟ^b ≠ 0`):
    /// acceleration or deceleration. Supplies `k, αx, αz` (eqs. 22–23).
    Type1,
    /// Constant attitude, steady specific force: one `α` vector for the TYPE2
    /// condition (eq. 25) and the gravity direction for eq. (29).
    Type2,
    /// Attitude manoeuvre (`ω_nb^b ≠ 0`): angular accelerations for `l^b` (eq. 30).
    Type3,
}

/// One detected segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Trajectory type.
    pub kind: SegmentKind,
    /// Start (s, from the start of the first IMU interval).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
    /// Excitation magnitude; unit by kind (see the module documentation).
    pub excitation: f64,
    /// Mean `f^b` over the segment (m/s²).
    pub mean_specific_force_b_mps2: [f64; 3],
    /// Mean `ω_ib^b` over the segment (rad/s).
    pub mean_angular_rate_b_radps: [f64; 3],
    /// Mean `α = k C_m^b ẏ − f^b` (nominal `k`, `C_m^b`), constant-attitude
    /// segments only (m/s²).
    pub alpha_b_mps2: Option<[f64; 3]>,
    /// First sample index.
    pub first_sample: usize,
    /// One past the last sample index.
    pub end_sample: usize,
}

impl Segment {
    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// The per-sample thresholds actually used, for the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Rotation threshold on `‖ω̄_ib^b‖` at standstill (rad/s); the transport
    /// rate bound `|ȳ|·1.05/(R cos L)` is added per sample.
    pub rotation_radps: f64,
    /// Jerk threshold on `‖ḟ̄^b‖` from noise (m/s³); the deterministic floor
    /// (module documentation) is added per sample.
    pub jerk_mps3: f64,
    /// Averaging time actually used (s).
    pub window_s: f64,
}
