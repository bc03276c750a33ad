//! What the alignment is told besides the data: the start mode, the odometer
//! priors and the filter's own choices ([`AlignConfig`]), checked once by
//! `validate`. The sensor specification is `odoins_odometer::SensorNoise`.

use odoins_attitude::Dcm;
use odoins_attitude::frame::{B, N};
use odoins_odometer::SensorNoise;
use odoins_strapdown::Geodetic;
use serde::{Deserialize, Serialize};

use crate::consider::ImuErrorPrior;
use crate::error::FilterError;

/// How the EKF gets its initial attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StartMode {
    /// Self-contained: inertial-frame coarse alignment over the first
    /// `coarse_end_index` samples (`None`: the first [`COARSE_WINDOW_S`], or
    /// all of a shorter drive) gives the initial attitude.
    SelfContained {
        /// Use data up to this increment index (exclusive).
        coarse_end_index: Option<usize>,
        /// Prior 1σ of the coarse level attitude (rad).
        sigma_level_rad: f64,
        /// Prior 1σ of the coarse heading (rad).
        sigma_heading_rad: f64,
    },
    /// Given initial attitude (the paper's experiment passes the truth perturbed by [1 1 10]°).
    GivenAttitude {
        /// Initial `C_b^n`.
        c_b_n: Dcm<B, N>,
        /// Prior 1σ of the level attitude (rad).
        sigma_level_rad: f64,
        /// Prior 1σ of the heading (rad).
        sigma_heading_rad: f64,
        /// Heading held as a consider state for this long (s); see [`crate::FineStart::heading_hold_s`].
        heading_hold_s: f64,
    },
}

/// Priors of the odometer parameters (centred on the pre-calibration for `k`, `αx`, `αz`;
/// their σ as [`AlignConfig::calibration_prior`] says).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometerPrior {
    /// Lever arm prior (m), body frame.
    pub lever_arm_b_m: [f64; 3],
    /// Lever arm prior 1σ per axis (m).
    pub lever_arm_sigma_m: f64,
    /// 1σ of the pre-calibrated `k` with [`CalibrationPrior::Fixed`] (a
    /// calibration known from elsewhere); unused with
    /// [`CalibrationPrior::FromPreCalibration`].
    pub k_sigma: f64,
    /// 1σ of the pre-calibrated `αx`, `αz` (rad), as `k_sigma`.
    pub alpha_sigma_rad: f64,
    /// `αy` (unobservable; taken as known, rad).
    pub alpha_y_rad: f64,
    /// 1σ of the initial velocity (m/s).
    pub velocity_sigma_mps: f64,
}

/// Configuration of [`crate::align()`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignConfig {
    /// Known location at the start (latitude and height matter).
    pub location: Geodetic,
    /// Sensor noise parameters.
    pub noise: SensorNoise,
    /// Odometer priors.
    pub odometer: OdometerPrior,
    /// Start mode.
    pub start: StartMode,
    /// Covariance propagation and measurement update every this many samples.
    pub update_every_samples: usize,
    /// History row every this many samples (and one at t = 0); 0 = no
    /// history at all (what a streaming caller that keeps no histories wants:
    /// then [`crate::AlignResult::history`] is empty and nothing is held per row).
    pub history_every_samples: usize,
    /// NIS gate (χ²(3) quantile); `f64::INFINITY` switches gating off.
    pub nis_gate: f64,
    /// After this many consecutive rejected updates the filter recovers (a
    /// slip is short; a long run means the filter, not the wheel, is off): the
    /// covariance of attitude and velocity is inflated until the update passes
    /// the gate, and the recovery is reported ([`crate::fine::Recovery`]).
    pub max_consecutive_rejections: usize,
    /// Where the EKF's prior σ of `k`, `αx`, `αz` come from.
    pub calibration_prior: CalibrationPrior,
    /// IMU scale factors and misalignments carried as consider parameters
    /// ([`crate::consider`]); [`ImuErrorPrior::OFF`] (the default) = none.
    pub imu_errors: ImuErrorPrior,
    /// Bound (rad/s) on the error of the horizontal Earth rate the
    /// mechanization uses, when the start heading is arbitrary (a gyro that
    /// cannot gyrocompass and nothing else to tell heading by): `2 Ω cos L`
    /// for a heading that may be anywhere. 0 (the default): the heading is
    /// known to the small-angle σ of the start. See
    /// [`crate::fine::azimuth_misprojection_noise`].
    pub azimuth_misprojection_radps: f64,
    /// How the samples' odometer speeds were made from the readings, for
    /// the pre-calibration's errors-in-variables correction
    /// ([`crate::precal::SpeedNoise`]; default white, one reading per sample).
    pub odo_speed_noise: crate::precal::SpeedNoise,
}

/// Where the EKF's prior σ of the pre-calibrated `k`, `αx`, `αz` come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationPrior {
    /// The pre-calibration's own formal σ, inflated: by
    /// [`PRECAL_SIGMA_INFLATION`] (its residual is not white and the EKF reads
    /// the same data again) and by its residual where that exceeds the
    /// odometer noise ([`crate::precal::PreCalibration::prior_sigmas`]).
    FromPreCalibration,
    /// [`OdometerPrior::k_sigma`] and [`OdometerPrior::alpha_sigma_rad`] as
    /// given (a calibration known from elsewhere).
    Fixed,
}

/// Factor on the pre-calibration's formal σ for the EKF prior
/// ([`CalibrationPrior::FromPreCalibration`]). Two reasons, both measured on
/// the default drive (`tests/it/filter.rs::precalibration_formal_sigma_covers_its_errors`):
/// the fit treats its residual as white while the accelerometer part is a
/// random walk (the formal σ is optimistic: mean (error / formal σ)² of 6.6,
/// 0.7 and 2.8 for k, αx, αz over seeds 1–8), and the EKF uses the TYPE1 data
/// a second time, so a prior as tight as the fit would count it twice (with
/// 10× the prior carries 1 % of the information).
pub const PRECAL_SIGMA_INFLATION: f64 = 10.0;

/// χ²(3) 99.9 % quantile: the default NIS gate.
pub const CHI2_3_999: f64 = 16.266;

impl AlignConfig {
    /// A configuration with the algorithm's own choices — 10 Hz updates,
    /// 1 Hz histories, 99.9 % NIS gate, recovery after 50 rejected updates,
    /// calibration priors from the pre-calibration — and the given sensor
    /// data, priors and start.
    pub fn new(
        location: Geodetic,
        noise: SensorNoise,
        odometer: OdometerPrior,
        start: StartMode,
    ) -> Self {
        Self {
            location,
            noise,
            odometer,
            start,
            update_every_samples: 10,
            history_every_samples: 100,
            nis_gate: CHI2_3_999,
            max_consecutive_rejections: 50,
            calibration_prior: CalibrationPrior::FromPreCalibration,
            imu_errors: ImuErrorPrior::OFF,
            azimuth_misprojection_radps: 0.0,
            odo_speed_noise: crate::precal::SpeedNoise::White,
        }
    }
}

/// The self-contained coarse alignment uses at most the first this many
/// seconds. Its solve (eqs. 26–29) keeps a summary per 10 samples until the
/// end of its window, so an unbounded window would make a streaming
/// alignment's memory grow with the drive; ten minutes of inertial-frame
/// gyrocompassing is far more than the EKF's start needs (and is the whole
/// of the paper's drive, whose results are unchanged by the cap).
pub const COARSE_WINDOW_S: f64 = 600.0;

fn positive(field: &'static str, value: f64) -> Result<(), FilterError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(FilterError::InvalidConfig { field, value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), FilterError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(FilterError::InvalidConfig { field, value })
    }
}

pub(crate) fn validate(cfg: &AlignConfig) -> Result<(), FilterError> {
    let n = &cfg.noise;
    non_negative("gyro_arw_rad_per_sqrt_s", n.gyro_arw_rad_per_sqrt_s)?;
    non_negative("accel_vrw_mps_per_sqrt_s", n.accel_vrw_mps_per_sqrt_s)?;
    positive("odo_speed_sigma_mps", n.odo_speed_sigma_mps)?;
    positive("nhc_sigma_mps", n.nhc_sigma_mps)?;
    positive("gyro_bias_sigma_radps", n.gyro_bias_sigma_radps)?;
    positive("accel_bias_sigma_mps2", n.accel_bias_sigma_mps2)?;
    non_negative(
        "gyro_bias_rw_radps_per_sqrt_s",
        n.gyro_bias_rw_radps_per_sqrt_s,
    )?;
    non_negative(
        "accel_bias_rw_mps2_per_sqrt_s",
        n.accel_bias_rw_mps2_per_sqrt_s,
    )?;
    let o = &cfg.odometer;
    positive("lever_arm_sigma_m", o.lever_arm_sigma_m)?;
    positive("k_sigma", o.k_sigma)?;
    positive("alpha_sigma_rad", o.alpha_sigma_rad)?;
    positive("velocity_sigma_mps", o.velocity_sigma_mps)?;
    for (field, v) in cfg.imu_errors.fields() {
        non_negative(field, v)?;
    }
    non_negative(
        "azimuth_misprojection_radps",
        cfg.azimuth_misprojection_radps,
    )?;
    // An infinite gate (no gating) is allowed.
    if cfg.nis_gate.is_nan() || cfg.nis_gate <= 0.0 {
        return Err(FilterError::InvalidConfig {
            field: "nis_gate",
            value: cfg.nis_gate,
        });
    }
    if cfg.update_every_samples == 0 {
        return Err(FilterError::InvalidConfig {
            field: "update_every_samples",
            value: 0.0,
        });
    }
    Ok(())
}
