//! The IMU noise ([`odoins_observe::noise`]) and the odometer's time offset
//! ([`odoins_observe::timing`]) measured in the data, and what the pipeline does
//! with them.
//!
//! - No white-noise densities declared (no sensors file, or one without
//!   `gyro_arw_deg_per_sqrt_h` / `accel_vrw_ug_per_sqrt_hz`): the estimators and
//!   the segment thresholds use the measured ones, floored at
//!   [`MIN_GYRO_ARW_DEG_PER_SQRT_H`] / [`MIN_ACCEL_VRW_UG_PER_SQRT_HZ`] (a
//!   noise-free simulation must not make the filter's process noise zero).
//! - Declared: the estimators keep what was declared (the user's statement of
//!   the sensor wins), the `noise_matches_sensors` health check compares the two
//!   ([`MAX_NOISE_RATIO`]), and where the data are noisier than that limit the
//!   segment thresholds follow the data, so vibration is not read as manoeuvres.
//!
//! The report carries the measurement in data-sheet units as `input.noise_estimated`,
//! and the odometer offset as `input.odo_offset_estimated`; the `odometer_timing`
//! health check fails when the offset exceeds [`MAX_ODO_OFFSET_S`] and 3σ. An offset
//! beyond both is removed from the odometer stream ([`crate::latency`]), and the check
//! then judges the shifted stream's.

/// Odometer offset (s) left after any declared delay that always passes
/// `odometer_timing`: 10 ms moves `k` by ~0.1 % only at the default drive's
/// accelerations.
pub const MAX_ODO_OFFSET_S: f64 = 0.01;

use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_observe::noise::{NoiseEstimate, NoiseSource};
use odoins_odometer::SensorNoise;
use serde::{Deserialize, Serialize};

use crate::settings::Settings;

/// Ratio between declared and measured white noise (either direction) above
/// which `noise_matches_sensors` fails and the thresholds follow the data.
pub const MAX_NOISE_RATIO: f64 = 2.0;
/// Floor of a measured gyro white noise the estimators use (°/√h).
pub const MIN_GYRO_ARW_DEG_PER_SQRT_H: f64 = 1e-4;
/// Floor of a measured accelerometer white noise the estimators use (µg/√Hz).
pub const MIN_ACCEL_VRW_UG_PER_SQRT_HZ: f64 = 1.0;

/// What one pass over the raw samples measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// The IMU noise.
    pub noise: NoiseEstimate,
    /// The odometer's time offset against the IMU, where the drive accelerates enough.
    pub odo_offset: Option<odoins_observe::timing::TimeOffset>,
}

/// What the measured noise was used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseUse {
    /// Nothing was declared: estimators and thresholds use the measurement.
    Estimators,
    /// Declared, and the data are noisier beyond [`MAX_NOISE_RATIO`]: the
    /// segment thresholds follow the data; the estimators keep the declaration.
    Thresholds,
    /// Declared and consistent (or nothing measured): reported only.
    ReportOnly,
}

/// The settings for the estimators, the noise for the segment thresholds, and
/// what the measurement was used for.
///
/// `imu_resampled`: the increments were interpolated onto the grid, which
/// smooths white noise, so the measurement is a lower bound; undeclared noise is
/// then the larger of it and the shipped default.
pub fn resolve(
    settings: &Settings,
    est: &NoiseEstimate,
    imu_resampled: bool,
) -> (Settings, SensorNoise, NoiseUse) {
    let floored = |n: SensorNoise| SensorNoise {
        gyro_arw_rad_per_sqrt_s: n
            .gyro_arw_rad_per_sqrt_s
            .max(MIN_GYRO_ARW_DEG_PER_SQRT_H * RADPS_PER_DEG_PER_H * 60.0),
        accel_vrw_mps_per_sqrt_s: n
            .accel_vrw_mps_per_sqrt_s
            .max(MIN_ACCEL_VRW_UG_PER_SQRT_HZ * MPS2_PER_UG),
        ..n
    };
    let Some(measured) = est.applied_to(&settings.noise).map(floored) else {
        return (*settings, settings.noise, NoiseUse::ReportOnly);
    };
    if !settings.white_noise_declared {
        let d = &settings.noise;
        let noise = if imu_resampled {
            SensorNoise {
                gyro_arw_rad_per_sqrt_s: measured
                    .gyro_arw_rad_per_sqrt_s
                    .max(d.gyro_arw_rad_per_sqrt_s),
                accel_vrw_mps_per_sqrt_s: measured
                    .accel_vrw_mps_per_sqrt_s
                    .max(d.accel_vrw_mps_per_sqrt_s),
                ..measured
            }
        } else {
            measured
        };
        let s = Settings { noise, ..*settings };
        return (s, noise, NoiseUse::Estimators);
    }
    let d = &settings.noise;
    let noisier = measured.gyro_arw_rad_per_sqrt_s > MAX_NOISE_RATIO * d.gyro_arw_rad_per_sqrt_s
        || measured.accel_vrw_mps_per_sqrt_s > MAX_NOISE_RATIO * d.accel_vrw_mps_per_sqrt_s;
    if noisier {
        let thresholds = SensorNoise {
            gyro_arw_rad_per_sqrt_s: d
                .gyro_arw_rad_per_sqrt_s
                .max(measured.gyro_arw_rad_per_sqrt_s),
            accel_vrw_mps_per_sqrt_s: d
                .accel_vrw_mps_per_sqrt_s
                .max(measured.accel_vrw_mps_per_sqrt_s),
            ..*d
        };
        (*settings, thresholds, NoiseUse::Thresholds)
    } else {
        (*settings, *d, NoiseUse::ReportOnly)
    }
}

/// One Allan deviation point in data-sheet units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AllanRow {
    /// Cluster time (s).
    pub tau_s: f64,
    /// Cluster differences averaged.
    pub differences: u64,
    /// Gyro Allan deviation per axis (°/h).
    pub gyro_deg_per_h: [f64; 3],
    /// Accelerometer Allan deviation per axis (µg).
    pub accel_ug: [f64; 3],
}

/// `input.noise_estimated`: the measurement, per IMU axis, in data-sheet units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseReport {
    /// `standstill` (sensor noise plus idle vibration), `driving` (plus the
    /// vibration of driving: an upper bound) or `none` (too little data).
    pub source: NoiseSource,
    /// What the pipeline did with it.
    pub used_for: NoiseUse,
    /// Standstill used (s).
    pub standstill_s: f64,
    /// Driving used (s).
    pub driving_s: f64,
    /// Gyro white noise (°/√h).
    pub gyro_arw_deg_per_sqrt_h: [f64; 3],
    /// Accelerometer white noise (µg/√Hz).
    pub accel_vrw_ug_per_sqrt_hz: [f64; 3],
    /// The same while driving (°/√h).
    pub gyro_driving_deg_per_sqrt_h: Option<[f64; 3]>,
    /// The same while driving (µg/√Hz).
    pub accel_driving_ug_per_sqrt_hz: Option<[f64; 3]>,
    /// Standstill rate scatter about its mean, per sample (°/s).
    pub gyro_vibration_deg_per_s: Option<[f64; 3]>,
    /// Standstill specific-force scatter about its mean, per sample (m/s²).
    pub accel_vibration_mps2: Option<[f64; 3]>,
    /// Gyro bias instability (°/h): a measurement when `bias_instability_resolved`,
    /// else an upper bound.
    pub gyro_bias_instability_deg_per_h: Option<[f64; 3]>,
    /// See `gyro_bias_instability_deg_per_h`.
    pub bias_instability_resolved: bool,
    /// Whether the increments were resampled onto the grid: the white-noise
    /// figures are then lower bounds (interpolation smooths white noise).
    pub imu_resampled: bool,
    /// Declared / measured white noise ratio (≥ 1, gyro and accelerometer) when declared.
    pub declared_ratio: Option<[f64; 2]>,
    /// Allan deviation of the standstill stretches.
    pub allan: Vec<AllanRow>,
}

impl NoiseReport {
    /// The report of `est`, used as `used_for`, against the declared noise if any.
    pub fn new(
        est: &NoiseEstimate,
        used_for: NoiseUse,
        declared: Option<&SensorNoise>,
        imu_resampled: bool,
    ) -> Self {
        let arw = |v: [f64; 3]| v.map(|x| x / (RADPS_PER_DEG_PER_H * 60.0));
        let vrw = |v: [f64; 3]| v.map(|x| x / MPS2_PER_UG);
        Self {
            source: est.source,
            used_for,
            standstill_s: est.standstill_s,
            driving_s: est.driving_s,
            gyro_arw_deg_per_sqrt_h: arw(est.gyro_arw_rad_per_sqrt_s),
            accel_vrw_ug_per_sqrt_hz: vrw(est.accel_vrw_mps_per_sqrt_s),
            gyro_driving_deg_per_sqrt_h: est.gyro_driving_rad_per_sqrt_s.map(arw),
            accel_driving_ug_per_sqrt_hz: est.accel_driving_mps_per_sqrt_s.map(vrw),
            gyro_vibration_deg_per_s: est.gyro_vibration_radps.map(|v| v.map(f64::to_degrees)),
            accel_vibration_mps2: est.accel_vibration_mps2,
            gyro_bias_instability_deg_per_h: est
                .gyro_bias_instability_radps
                .map(|v| v.map(|x| x / RADPS_PER_DEG_PER_H)),
            bias_instability_resolved: est.bias_instability_resolved,
            imu_resampled,
            declared_ratio: declared
                .and_then(|d| est.disagreement(d, imu_resampled))
                .map(|(g, a)| [g, a]),
            allan: est
                .allan
                .iter()
                .map(|p| AllanRow {
                    tau_s: p.tau_s,
                    differences: p.differences,
                    gyro_deg_per_h: p.gyro_radps.map(|x| x / RADPS_PER_DEG_PER_H),
                    accel_ug: p.accel_mps2.map(|x| x / MPS2_PER_UG),
                })
                .collect(),
        }
    }
}

/// Largest heading 1σ (rad, 30°) a self-contained alignment may start from:
/// beyond it the EKF's small-angle linearisation does not hold (the same limit
/// as `--initial-heading-sigma-deg`).
pub const MAX_GYROCOMPASS_SIGMA_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// The heading 1σ (rad) gyrocompassing can reach over `duration_s`: the
/// horizontal Earth rate `Ω cos L` read through a gyro with white noise `N`
/// (`N/√T` after `T` s) and a bias of the prior's 1σ, `σ_ψ ≈ √(b² + N²/T) / (Ω cos L)`.
/// A bound on what the data can give, not the filter's final figure (turns
/// later separate part of the bias).
pub fn gyrocompass_heading_sigma_rad(noise: &SensorNoise, lat_rad: f64, duration_s: f64) -> f64 {
    let horizontal = odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * lat_rad.cos().abs();
    let b = noise.gyro_bias_sigma_radps;
    let n = noise.gyro_arw_rad_per_sqrt_s;
    (b * b + n * n / duration_s.max(1.0)).sqrt() / horizontal.max(1e-12)
}

/// Why a self-contained alignment cannot find north with this gyro, or `None`
/// when it can ([`MAX_GYROCOMPASS_SIGMA_RAD`]).
pub fn gyrocompass_refusal(noise: &SensorNoise, lat_rad: f64, duration_s: f64) -> Option<String> {
    let sigma = gyrocompass_heading_sigma_rad(noise, lat_rad, duration_s);
    (sigma > MAX_GYROCOMPASS_SIGMA_RAD).then(|| {
        let per_h = RADPS_PER_DEG_PER_H;
        let horizontal = odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * lat_rad.cos().abs();
        format!(
            "the heading is not observable from this gyro: Earth rate's horizontal component \
             here is {:.2} °/h, against a gyro bias of {:.3} °/h (prior 1σ) and white noise of \
             {:.3e} °/√h over {:.0} s, so gyrocompassing gives a heading σ of about {:.0}° \
             (limit {:.0}°). What would fix it: give the initial heading \
             (--initial-heading-deg with --initial-heading-sigma-deg, e.g. from a GNSS course \
             over ground or a surveyed line), or a gyro with a bias below {:.2} °/h",
            horizontal / per_h,
            noise.gyro_bias_sigma_radps / per_h,
            noise.gyro_arw_rad_per_sqrt_s / (per_h * 60.0),
            duration_s,
            sigma.to_degrees().min(1e6),
            MAX_GYROCOMPASS_SIGMA_RAD.to_degrees(),
            MAX_GYROCOMPASS_SIGMA_RAD * horizontal / per_h,
        )
    })
}

/// One line for the tables: what was measured, from what, and what it was used for.
pub fn summary(n: &NoiseReport) -> String {
    let max = |v: &[f64; 3]| v[0].max(v[1]).max(v[2]);
    let from = match n.source {
        NoiseSource::Standstill => format!("{:.0} s standstill", n.standstill_s),
        NoiseSource::Driving => format!("{:.0} s driving, an upper bound", n.driving_s),
        NoiseSource::None => return "IMU noise: too little data to measure".to_owned(),
    };
    let used = match n.used_for {
        NoiseUse::Estimators => "used by the estimators (none declared)",
        NoiseUse::Thresholds => "segment thresholds follow it (declared noise is lower)",
        NoiseUse::ReportOnly => "reported only",
    };
    let ratio = n
        .declared_ratio
        .map(|[g, a]| {
            format!("; declared/measured ratio gyro {g:.2}, accel {a:.2} (limit {MAX_NOISE_RATIO})")
        })
        .unwrap_or_default();
    format!(
        "IMU noise measured ({from}): gyro {:.3e} °/√h, accel {:.3e} µg/√Hz (largest axis){ratio}; {used}",
        max(&n.gyro_arw_deg_per_sqrt_h),
        max(&n.accel_vrw_ug_per_sqrt_hz),
    )
}

#[cfg(test)]
mod tests {
    use odoins_observe::noise::NoiseEstimate;

    use super::*;
    use crate::settings::DEFAULT_NOISE;

    fn estimate(gyro_factor: f64, source: NoiseSource) -> NoiseEstimate {
        let d = SensorNoise::from(DEFAULT_NOISE);
        NoiseEstimate {
            source,
            standstill_s: 60.0,
            driving_s: 500.0,
            gyro_arw_rad_per_sqrt_s: [gyro_factor * d.gyro_arw_rad_per_sqrt_s; 3],
            accel_vrw_mps_per_sqrt_s: [d.accel_vrw_mps_per_sqrt_s; 3],
            gyro_driving_rad_per_sqrt_s: None,
            accel_driving_mps_per_sqrt_s: None,
            gyro_vibration_radps: None,
            accel_vibration_mps2: None,
            allan: Vec::new(),
            gyro_bias_instability_radps: None,
            bias_instability_resolved: false,
        }
    }

    fn settings(declared: bool) -> Settings {
        let mut s = Settings::from_sensors(&crate::io::SensorsFile::default());
        s.white_noise_declared = declared;
        s
    }

    #[test]
    fn undeclared_noise_is_taken_from_the_data_and_declared_noise_wins() {
        let est = estimate(4.0, NoiseSource::Standstill);
        let (s, thr, used) = resolve(&settings(false), &est, false);
        assert_eq!(used, NoiseUse::Estimators);
        assert_eq!(
            s.noise.gyro_arw_rad_per_sqrt_s,
            est.gyro_arw_rad_per_sqrt_s[0]
        );
        assert_eq!(thr, s.noise);
        // Declared, 4× quieter than the data: estimators keep it, thresholds follow the data.
        let decl = settings(true);
        let (s, thr, used) = resolve(&decl, &est, false);
        assert_eq!(used, NoiseUse::Thresholds);
        assert_eq!(s.noise, decl.noise);
        assert_eq!(thr.gyro_arw_rad_per_sqrt_s, est.gyro_arw_rad_per_sqrt_s[0]);
        // Declared and consistent: report only.
        let (_, thr, used) = resolve(&decl, &estimate(1.5, NoiseSource::Standstill), false);
        assert_eq!((used, thr), (NoiseUse::ReportOnly, decl.noise));
        // Resampled increments (a lower bound) 4× quieter than the default: the default stays.
        let (s, _, used) = resolve(
            &settings(false),
            &estimate(0.25, NoiseSource::Standstill),
            true,
        );
        assert_eq!(used, NoiseUse::Estimators);
        assert_eq!(
            s.noise.gyro_arw_rad_per_sqrt_s,
            decl.noise.gyro_arw_rad_per_sqrt_s
        );
        // Nothing measured: nothing changes.
        let (s, _, used) = resolve(&settings(false), &estimate(1.0, NoiseSource::None), false);
        assert_eq!(
            (used, s.noise),
            (NoiseUse::ReportOnly, settings(false).noise)
        );
    }

    #[test]
    fn a_mems_gyro_is_refused_a_gyrocompass_heading_and_a_laser_gyro_is_not() {
        let lat = 45.75f64.to_radians();
        let laser = SensorNoise::from(DEFAULT_NOISE);
        assert!(gyrocompass_refusal(&laser, lat, 600.0).is_none());
        // 0.05 °/h against 10.5 °/h of horizontal Earth rate: ~0.27°.
        let s = gyrocompass_heading_sigma_rad(&laser, lat, 600.0).to_degrees();
        assert!((s - 0.273).abs() < 0.01, "{s}");
        let mems = SensorNoise::from(odoins_odometer::Datasheet {
            gyro_bias_sigma_deg_per_h: 50.0,
            gyro_arw_deg_per_sqrt_h: 0.5,
            ..DEFAULT_NOISE
        });
        let why = gyrocompass_refusal(&mems, lat, 600.0).expect("refused");
        assert!(why.contains("--initial-heading-deg"), "{why}");
        // At the pole there is no horizontal Earth rate at all.
        assert!(gyrocompass_refusal(&laser, 89.99f64.to_radians(), 600.0).is_some());
    }

    #[test]
    fn a_noise_free_measurement_is_floored() {
        let (s, _, _) = resolve(
            &settings(false),
            &estimate(0.0, NoiseSource::Standstill),
            false,
        );
        let floor = MIN_GYRO_ARW_DEG_PER_SQRT_H * RADPS_PER_DEG_PER_H * 60.0;
        assert!((s.noise.gyro_arw_rad_per_sqrt_s / floor - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_report_is_in_data_sheet_units() {
        let est = estimate(1.0, NoiseSource::Standstill);
        let r = NoiseReport::new(
            &est,
            NoiseUse::ReportOnly,
            Some(&settings(true).noise),
            false,
        );
        let want = DEFAULT_NOISE.gyro_arw_deg_per_sqrt_h;
        assert!((r.gyro_arw_deg_per_sqrt_h[0] / want - 1.0).abs() < 1e-12);
        let [g, a] = r.declared_ratio.expect("declared");
        assert!((g - 1.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12);
    }
}
