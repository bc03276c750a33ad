//! Configuration of an analysis: sensor noise levels, the engineer's nominal
//! installation, and the documented detection rule.

use odoins_odometer::{OdometerModel, SensorNoise};
use odoins_strapdown::Geodetic;
use serde::{Deserialize, Serialize};

use crate::error::ObserveError;

/// Prior uncertainty (1σ) of each state group, used only to scale the columns
/// of the local observability matrix so that its SVD compares like with like.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatePrior {
    /// Level attitude error (deg).
    pub tilt_deg: f64,
    /// Heading error (deg).
    pub heading_deg: f64,
    /// Velocity error (m/s).
    pub velocity_mps: f64,
    /// Gyro bias (°/h).
    pub gyro_bias_deg_per_h: f64,
    /// Accelerometer bias (µg).
    pub accel_bias_ug: f64,
    /// Lever-arm error per axis (m).
    pub lever_arm_m: f64,
    /// Scale-factor error (dimensionless, e.g. 0.002).
    pub scale_factor: f64,
    /// Mounting-angle error (arcmin).
    pub mounting_arcmin: f64,
}

impl StatePrior {
    /// The magnitudes of the paper's Table 1: initial attitude error [1 1 10]°,
    /// gyro drift 0.02 °/h, accelerometer bias 100 µg, scale factor 0.002,
    /// mounting angles up to 30′; the lever arm (|l^b| ≈ 5 m there) is taken as
    /// known to 1 m and the initial velocity to 1 m/s (project choices).
    pub fn paper_table1() -> Self {
        Self {
            tilt_deg: 1.0,
            heading_deg: 10.0,
            velocity_mps: 1.0,
            gyro_bias_deg_per_h: 0.02,
            accel_bias_ug: 100.0,
            lever_arm_m: 1.0,
            scale_factor: 0.002,
            mounting_arcmin: 30.0,
        }
    }
}

/// Everything [`crate::analyse()`] needs besides the sensor data.
///
/// **Detection rule.** Every detector compares a moving average over
/// `smoothing_window_s` (or the centred difference of two adjacent such
/// averages, for rates of change) with `n_sigma` times the standard deviation
/// that white sensor noise alone gives that statistic, plus the deterministic
/// floor of the quantity (Earth rate and gyro bias bound for the rotation
/// detector). See [`crate::detect`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserveConfig {
    /// Where the drive happens (latitude sets the Earth rate).
    pub position: Geodetic,
    /// The sensor specification. The analysis reads the white-noise
    /// densities, the odometer and NHC noise, and takes the gyro bias 1σ as
    /// the bound of an unmodelled rate (rotation detector, eq. 29's floor).
    pub noise: SensorNoise,
    /// The engineer's nominal installation (drawing values): `k`, mounting
    /// angles and lever arm. Used to form `α = k C_m^b ẏ − f^b` and as the
    /// linearisation point of the local cross-check, never as a result.
    pub nominal: OdometerModel,
    /// Prior uncertainty for the local cross-check's scaling.
    pub prior: StatePrior,
    /// Moving-average window (s).
    pub smoothing_window_s: f64,
    /// Detection threshold in noise standard deviations.
    pub n_sigma: f64,
    /// Gaps shorter than this inside one manoeuvre are bridged (s); the jerk
    /// of a smooth acceleration passes through zero at peak acceleration.
    pub merge_gap_s: f64,
    /// Shortest constant-attitude segment kept (s).
    pub min_steady_s: f64,
    /// A state whose metric is below this fraction of the strongest state of
    /// its group is called weakly observable.
    pub weak_ratio: f64,
    /// Piece length of the piece-wise constant local cross-check (s).
    pub pwcs_piece_s: f64,
}

impl ObserveConfig {
    /// A configuration with the rule constants used throughout the project:
    /// 0.5 s window, 6σ, 1 s gap bridging, 2 s minimum steady segment,
    /// weak below 0.3 of the group's best, 1 s PWCS pieces.
    pub fn new(
        position: Geodetic,
        noise: SensorNoise,
        nominal: OdometerModel,
        prior: StatePrior,
    ) -> Self {
        Self {
            position,
            noise,
            nominal,
            prior,
            smoothing_window_s: 0.5,
            n_sigma: 6.0,
            merge_gap_s: 1.0,
            min_steady_s: 2.0,
            weak_ratio: 0.3,
            pwcs_piece_s: 1.0,
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ObserveError> {
        let pos = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ObserveError::InvalidConfig { field, value })
            }
        };
        let nonneg = |field: &'static str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(ObserveError::InvalidConfig { field, value })
            }
        };
        nonneg(
            "noise.gyro_arw_rad_per_sqrt_s",
            self.noise.gyro_arw_rad_per_sqrt_s,
        )?;
        nonneg(
            "noise.accel_vrw_mps_per_sqrt_s",
            self.noise.accel_vrw_mps_per_sqrt_s,
        )?;
        nonneg(
            "noise.gyro_bias_sigma_radps",
            self.noise.gyro_bias_sigma_radps,
        )?;
        pos("noise.odo_speed_sigma_mps", self.noise.odo_speed_sigma_mps)?;
        pos("noise.nhc_sigma_mps", self.noise.nhc_sigma_mps)?;
        pos("smoothing_window_s", self.smoothing_window_s)?;
        pos("n_sigma", self.n_sigma)?;
        nonneg("merge_gap_s", self.merge_gap_s)?;
        nonneg("min_steady_s", self.min_steady_s)?;
        pos("weak_ratio", self.weak_ratio)?;
        pos("pwcs_piece_s", self.pwcs_piece_s)?;
        pos("nominal.k", self.nominal.k.abs())?;
        for (field, v) in [
            ("prior.tilt_deg", self.prior.tilt_deg),
            ("prior.heading_deg", self.prior.heading_deg),
            ("prior.velocity_mps", self.prior.velocity_mps),
            ("prior.gyro_bias_deg_per_h", self.prior.gyro_bias_deg_per_h),
            ("prior.accel_bias_ug", self.prior.accel_bias_ug),
            ("prior.lever_arm_m", self.prior.lever_arm_m),
            ("prior.scale_factor", self.prior.scale_factor),
            ("prior.mounting_arcmin", self.prior.mounting_arcmin),
        ] {
            pos(field, v)?;
        }
        if !self.position.lat_rad.is_finite() || self.position.lat_rad.abs() > 1.5 {
            return Err(ObserveError::InvalidConfig {
                field: "position.lat_rad",
                value: self.position.lat_rad,
            });
        }
        Ok(())
    }
}
