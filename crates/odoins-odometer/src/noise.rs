//! [`SensorNoise`]: the one sensor specification every estimator reads, in SI,
//! with nothing optional; [`Datasheet`] is the same in the units of a data sheet.

use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H, arw_rad_per_sqrt_s};
use serde::{Deserialize, Serialize};

/// White-noise densities, bias priors and bias random walks of the IMU, and the
/// odometer and non-holonomic-constraint noise, in SI. Units are in the names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Gyro angle random walk (rad/√s).
    pub gyro_arw_rad_per_sqrt_s: f64,
    /// Accelerometer velocity random walk (m/s/√s).
    pub accel_vrw_mps_per_sqrt_s: f64,
    /// Odometer speed white noise per IMU sample, 1σ (m/s).
    pub odo_speed_sigma_mps: f64,
    /// Non-holonomic-constraint violation (lateral and vertical speed of the
    /// odometer point), 1σ per update (m/s): a property of the vehicle and road.
    pub nhc_sigma_mps: f64,
    /// Gyro bias prior, 1σ per axis (rad/s); also the bound the observability
    /// analysis allows for an unmodelled rate.
    pub gyro_bias_sigma_radps: f64,
    /// Accelerometer bias prior, 1σ per axis (m/s²).
    pub accel_bias_sigma_mps2: f64,
    /// Gyro bias random walk (rad/s/√s); 0 for a constant bias (eq. 8).
    pub gyro_bias_rw_radps_per_sqrt_s: f64,
    /// Accelerometer bias random walk (m/s²/√s); 0 for a constant bias (eq. 8).
    pub accel_bias_rw_mps2_per_sqrt_s: f64,
}

/// A [`SensorNoise`] in data-sheet units; convert with [`SensorNoise::from`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Datasheet {
    /// Gyro angle random walk (°/√h).
    pub gyro_arw_deg_per_sqrt_h: f64,
    /// Accelerometer velocity random walk (µg/√Hz).
    pub accel_vrw_ug_per_sqrt_hz: f64,
    /// Gyro bias prior, 1σ (°/h).
    pub gyro_bias_sigma_deg_per_h: f64,
    /// Accelerometer bias prior, 1σ (µg).
    pub accel_bias_sigma_ug: f64,
    /// Odometer speed white noise per sample, 1σ (m/s).
    pub odo_speed_sigma_mps: f64,
    /// Non-holonomic-constraint violation, 1σ (m/s).
    pub nhc_sigma_mps: f64,
}

impl From<Datasheet> for SensorNoise {
    /// Constant biases (no random walk): the paper's eq. (8).
    fn from(d: Datasheet) -> Self {
        Self {
            gyro_arw_rad_per_sqrt_s: arw_rad_per_sqrt_s(d.gyro_arw_deg_per_sqrt_h),
            accel_vrw_mps_per_sqrt_s: d.accel_vrw_ug_per_sqrt_hz * MPS2_PER_UG,
            odo_speed_sigma_mps: d.odo_speed_sigma_mps,
            nhc_sigma_mps: d.nhc_sigma_mps,
            gyro_bias_sigma_radps: d.gyro_bias_sigma_deg_per_h * RADPS_PER_DEG_PER_H,
            accel_bias_sigma_mps2: d.accel_bias_sigma_ug * MPS2_PER_UG,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datasheet_units_convert_to_si() {
        let n = SensorNoise::from(Datasheet {
            gyro_arw_deg_per_sqrt_h: 0.001,
            accel_vrw_ug_per_sqrt_hz: 10.0,
            gyro_bias_sigma_deg_per_h: 0.05,
            accel_bias_sigma_ug: 250.0,
            odo_speed_sigma_mps: 0.01,
            nhc_sigma_mps: 0.02,
        });
        // 0.001 °/√h = 0.001 · (π/180) rad / 60 √s.
        assert!((n.gyro_arw_rad_per_sqrt_s - 2.908_882e-7).abs() < 1e-12);
        assert!((n.accel_vrw_mps_per_sqrt_s - 9.806_65e-5).abs() < 1e-15);
        assert!((n.gyro_bias_sigma_radps - 2.424_068e-7).abs() < 1e-12);
        assert!((n.accel_bias_sigma_mps2 - 2.451_662_5e-3).abs() < 1e-12);
        assert_eq!(n.gyro_bias_rw_radps_per_sqrt_s, 0.0);
    }
}
