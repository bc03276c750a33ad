//! What the estimators are told besides the data: the location and the one
//! sensor specification ([`Settings`], resolved once from a sensors file), and
//! how the fine alignment starts ([`Start`]).

use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, RAD_PER_ARCMIN};
use odoins_filter::{AlignConfig, ImuErrorPrior, OdometerPrior, StartMode};
use odoins_odometer::{Datasheet, SensorNoise};
use odoins_sim::Scenario;
use odoins_strapdown::Geodetic;

use crate::io::{ImuErrorsToml, LocationToml, NoiseToml, SensorsFile};

/// 1σ of the non-holonomic constraint (eq. 5) per 10 Hz update: the vehicle
/// neither slides nor jumps. PROJECT ASSUMPTION, the one value the CLI and the
/// tests use. The simulator's vehicle obeys the constraint exactly, so no σ is
/// "right" against it: the mean NIS of the lateral and vertical rows falls
/// with σ (measured on the default drive, seeds 1–4: 0.016 at 1 mm/s, 0.12 at
/// 0.12 mm/s, 0.65–0.95 at 0.015 mm/s, where the odometer row's NIS rises to
/// 1.1–1.6 and health degrades), i.e. the NHC rows' σ is pessimistic here, which
/// the health check accepts. A real vehicle slips sideways by centimetres per
/// second in turns; on recorded data the `mean_nis_nhc_*` checks say when this
/// is too small.
pub const NHC_SIGMA_MPS: f64 = 0.001;

/// Prior 1σ of each lever-arm component (m), about 0: where the IMU sits
/// relative to the front axle is not known beforehand (a car's wheelbase is
/// under 5 m). `odoins montecarlo` draws the true lever arm from it.
pub const LEVER_ARM_PRIOR_SIGMA_M: f64 = 5.0;

/// The data sheet of the paper-class laser-gyro SINS, taken where a sensors file does
/// not give a value. PROJECT ASSUMPTIONS (the paper gives no filter tuning): bias
/// priors 2.5× the Table 1 magnitudes (0.02 °/h, 100 µg).
pub const DEFAULT_NOISE: Datasheet = Datasheet {
    gyro_arw_deg_per_sqrt_h: 0.001,
    accel_vrw_ug_per_sqrt_hz: 10.0,
    gyro_bias_sigma_deg_per_h: 0.05,
    accel_bias_sigma_ug: 250.0,
    odo_speed_sigma_mps: 0.01,
    nhc_sigma_mps: NHC_SIGMA_MPS,
};

/// Where a sensors file gives no location: the paper's (Harbin, 45.75° N, 126.63° E, 150 m).
pub const DEFAULT_LOCATION: LocationToml = LocationToml {
    lat_deg: 45.75,
    lon_deg: 126.63,
    height_m: 150.0,
};

/// How the fine alignment starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// From the data alone (inertial-frame coarse alignment).
    SelfContained,
    /// From a given attitude at t = 0 with 1σ (level, heading) in rad.
    Given {
        /// `C_b^n` at t = 0.
        c_b_n: Dcm<B, N>,
        /// 1σ level (rad).
        sigma_level_rad: f64,
        /// 1σ heading (rad).
        sigma_heading_rad: f64,
    },
}

/// What the estimators are told besides the data, resolved: nothing optional.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Where the drive starts.
    pub location: Geodetic,
    /// The sensor specification (SI).
    pub noise: SensorNoise,
    /// Whether the noise and location were given (a sensors file, or the
    /// simulator's own sensors) rather than assumed; the `sensors_file_given`
    /// health check.
    pub sensors_file_given: bool,
    /// Whether the gyro and accelerometer white-noise densities were declared
    /// (in a sensors file, or by the simulator); else the pipeline uses the ones
    /// it measures in the data (`crate::measured`).
    pub white_noise_declared: bool,
    /// Whether a significant odometer latency measured in the data is
    /// compensated (`crate::latency`); `--no-odo-offset-compensation` clears it.
    pub compensate_odo_offset: bool,
    /// IMU scale factors and misalignments the filter carries as consider
    /// parameters (`[imu_errors]`; off unless given).
    pub imu_errors: ImuErrorPrior,
}

impl Settings {
    /// From a sensors file (marked as given; the CLI clears
    /// [`Settings::sensors_file_given`] when there was none); absent noise fields take [`DEFAULT_NOISE`]'s, an absent
    /// location is [`DEFAULT_LOCATION`]. The one place `NoiseToml` becomes a
    /// [`SensorNoise`].
    pub fn from_sensors(s: &SensorsFile) -> Self {
        let loc = s.location.unwrap_or(DEFAULT_LOCATION);
        Self {
            location: Geodetic::from_degrees(loc.lat_deg, loc.lon_deg, loc.height_m),
            noise: SensorNoise::from(resolve(&s.noise)),
            sensors_file_given: true,
            white_noise_declared: s.noise.gyro_arw_deg_per_sqrt_h.is_some()
                && s.noise.accel_vrw_ug_per_sqrt_hz.is_some(),
            compensate_odo_offset: true,
            imu_errors: imu_error_prior(&s.imu_errors),
        }
    }

    /// The filter configuration.
    pub fn align_config(&self, start: Start) -> AlignConfig {
        // k, αx, αz: the priors come from the pre-calibration's own σ
        // (`CalibrationPrior::FromPreCalibration`, the filter's default); the
        // fixed values below are only used with `CalibrationPrior::Fixed`.
        let odometer = OdometerPrior {
            lever_arm_b_m: [0.0; 3],
            lever_arm_sigma_m: LEVER_ARM_PRIOR_SIGMA_M,
            k_sigma: 1e-3,
            alpha_sigma_rad: 5.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 0.0,
            velocity_sigma_mps: 0.1,
        };
        let start = match start {
            Start::SelfContained => StartMode::SelfContained {
                coarse_end_index: None,
                sigma_level_rad: 1f64.to_radians(),
                sigma_heading_rad: self.coarse_heading_sigma_rad(),
            },
            Start::Given {
                c_b_n,
                sigma_level_rad,
                sigma_heading_rad,
            } => StartMode::GivenAttitude {
                c_b_n,
                sigma_level_rad,
                sigma_heading_rad,
                // Hold a large heading error as a consider state while the tilt settles
                // (see `odoins_filter::FineStart::heading_hold_s`); 10 s as in its tests.
                heading_hold_s: if sigma_heading_rad > 2f64.to_radians() {
                    10.0
                } else {
                    0.0
                },
            },
        };
        AlignConfig {
            imu_errors: self.imu_errors,
            ..AlignConfig::new(self.location, self.noise, odometer, start)
        }
    }
}

/// Bounds of the EKF's heading prior after the self-contained coarse
/// alignment ([`Settings::coarse_heading_sigma_rad`]), rad: 2° and 10°.
pub const COARSE_HEADING_SIGMA_RANGE_RAD: (f64, f64) = (
    2.0 * core::f64::consts::PI / 180.0,
    10.0 * core::f64::consts::PI / 180.0,
);

/// Factor on the coarse alignment's gyrocompassing floor for the EKF's heading prior.
pub const COARSE_HEADING_FLOOR_FACTOR: f64 = 3.0;

impl Settings {
    /// 1σ of the heading the EKF starts from after the self-contained coarse
    /// alignment: [`COARSE_HEADING_FLOOR_FACTOR`] × its gyrocompassing floor
    /// `σ_bg / (ω_ie cos L)` (the coarse solve's own accuracy, see
    /// `odoins_filter::coarse`: 16′ for the shipped 0.05 °/h prior at 45.75° N),
    /// kept within [`COARSE_HEADING_SIGMA_RANGE_RAD`].
    ///
    /// Why not looser: the EKF is linearised about its own heading. With a 10°
    /// prior the first standstill updates move the heading estimate by up to ~2°
    /// (default drive, seed 3: −112′ at 20 s from a coarse error of 1.7′; that
    /// is 1σ of the prior, so the filter is right to do it), and while the
    /// horizontal accelerometer bias is still at its prior the term the EKF
    /// neglects, `ψ × C_b^n δb_a` (≈ 0.03 rad × 250 µg ≈ 8 µg), is read as
    /// tilt and bias and carried through the turns. Measured with `odoins
    /// montecarlo --runs 100 --first-seed 0`: at 10° the gyro bias x/y, accel
    /// bias x/y, pitch and roll had mean NEES 1.61/1.65, 1.54/1.56, 1.30/1.36
    /// (band [0.74, 1.30]); from the true attitude with 1° they were 1.01/1.04,
    /// 1.29/1.25, 1.06/1.26. Why not tighter: the coarse heading error comes
    /// from the same gyro bias the EKF estimates, a correlation an
    /// uncorrelated prior ignores; at 0.3° gyro bias x read 1.34 with a mean
    /// error of −0.33σ. 2° is the lower bound because both were inside the
    /// band there (see `README.md`, "Consistency").
    pub fn coarse_heading_sigma_rad(&self) -> f64 {
        let omega_n = odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * self.location.lat_rad.cos();
        let floor = self.noise.gyro_bias_sigma_radps / omega_n.max(f64::MIN_POSITIVE);
        let (lo, hi) = COARSE_HEADING_SIGMA_RANGE_RAD;
        (COARSE_HEADING_FLOOR_FACTOR * floor).clamp(lo, hi)
    }
}

/// A sensors file's `[imu_errors]` in SI (absent = 0 = not carried).
fn imu_error_prior(e: &ImuErrorsToml) -> ImuErrorPrior {
    use odoins_attitude::RAD_PER_ARCSEC;
    ImuErrorPrior {
        gyro_scale_sigma: e.gyro_scale_ppm.unwrap_or(0.0) * 1e-6,
        accel_scale_sigma: e.accel_scale_ppm.unwrap_or(0.0) * 1e-6,
        gyro_misalignment_sigma_rad: e.gyro_misalignment_arcsec.unwrap_or(0.0) * RAD_PER_ARCSEC,
        accel_misalignment_sigma_rad: e.accel_misalignment_arcsec.unwrap_or(0.0) * RAD_PER_ARCSEC,
    }
}

/// A sensors file's `[noise]` with every absent field taken from [`DEFAULT_NOISE`].
fn resolve(n: &NoiseToml) -> Datasheet {
    let d = DEFAULT_NOISE;
    Datasheet {
        gyro_arw_deg_per_sqrt_h: n
            .gyro_arw_deg_per_sqrt_h
            .unwrap_or(d.gyro_arw_deg_per_sqrt_h),
        accel_vrw_ug_per_sqrt_hz: n
            .accel_vrw_ug_per_sqrt_hz
            .unwrap_or(d.accel_vrw_ug_per_sqrt_hz),
        gyro_bias_sigma_deg_per_h: n
            .gyro_bias_sigma_deg_per_h
            .unwrap_or(d.gyro_bias_sigma_deg_per_h),
        accel_bias_sigma_ug: n.accel_bias_sigma_ug.unwrap_or(d.accel_bias_sigma_ug),
        odo_speed_sigma_mps: n.odo_speed_sigma_mps.unwrap_or(d.odo_speed_sigma_mps),
        nhc_sigma_mps: d.nhc_sigma_mps,
    }
}

/// The data sheet of a scenario's simulated sensors (what `odoins simulate` writes as
/// `sensors.toml`): location, noise densities, the GNSS receiver's σ and lever
/// arm; bias priors are the scenario's `[alignment]` ones, else [`DEFAULT_NOISE`]'s.
pub fn sensors_for_scenario(sc: &Scenario) -> SensorsFile {
    let positive_or = |v: f64, floor: f64| if v > 0.0 { v } else { floor };
    SensorsFile {
        location: Some(LocationToml {
            lat_deg: sc.location.lat_deg,
            lon_deg: sc.location.lon_deg,
            height_m: sc.location.height_m,
        }),
        noise: NoiseToml {
            gyro_arw_deg_per_sqrt_h: Some(positive_or(sc.imu.gyro_arw_deg_per_sqrt_h, 1e-4)),
            accel_vrw_ug_per_sqrt_hz: Some(positive_or(sc.imu.accel_vrw_ug_per_sqrt_hz, 1.0)),
            gyro_bias_sigma_deg_per_h: Some(gyro_bias_prior_deg_per_h(sc)),
            accel_bias_sigma_ug: Some(accel_bias_prior_ug(sc)),
            // The filter needs a positive measurement noise even for a noise-free drive.
            odo_speed_sigma_mps: Some(positive_or(sc.odometer.speed_noise_mps, 1e-3)),
        },
        gnss: gnss_for_scenario(sc),
        imu_errors: imu_errors_for_scenario(sc),
    }
}

/// The gyro bias prior 1σ (°/h) a scenario declares for the estimator
/// (`[alignment] gyro_bias_prior_deg_per_h`), else [`DEFAULT_NOISE`]'s.
pub fn gyro_bias_prior_deg_per_h(sc: &Scenario) -> f64 {
    sc.alignment
        .gyro_bias_prior_deg_per_h
        .unwrap_or(DEFAULT_NOISE.gyro_bias_sigma_deg_per_h)
}

/// The accelerometer bias prior 1σ (µg) a scenario declares
/// (`[alignment] accel_bias_prior_ug`), else [`DEFAULT_NOISE`]'s.
pub fn accel_bias_prior_ug(sc: &Scenario) -> f64 {
    sc.alignment
        .accel_bias_prior_ug
        .unwrap_or(DEFAULT_NOISE.accel_bias_sigma_ug)
}

/// A scenario's simulated GNSS receiver as `[gnss]`: the simulator's own σ
/// (as it declares its noise densities), floored where zero (the filter needs
/// a positive measurement noise), and correlation time 0 — the simulated
/// errors are white, so every fix is an independent measurement. Empty (all
/// defaults) without `[gnss]`, so other drives' sensors files are unchanged.
fn gnss_for_scenario(sc: &Scenario) -> crate::io::GnssToml {
    let Some(g) = &sc.gnss else {
        return crate::io::GnssToml::default();
    };
    let positive_or = |v: f64, floor: f64| if v > 0.0 { v } else { floor };
    crate::io::GnssToml {
        position_sigma_m: Some(positive_or(g.position_sigma_m, 1e-3)),
        speed_sigma_mps: Some(positive_or(g.speed_sigma_mps, 1e-3)),
        course_sigma_deg: Some(positive_or(g.course_sigma_deg, 1e-3)),
        vertical_speed_sigma_mps: Some(positive_or(g.vertical_speed_sigma_mps, 1e-3)),
        // White position errors: a difference over the window has √2 σ.
        position_velocity_sigma_mps: Some(positive_or(
            core::f64::consts::SQRT_2 * g.position_sigma_m
                / crate::pipeline::GNSS_HORIZONTAL_WINDOW_S,
            1e-3,
        )),
        lever_arm_m: Some(g.lever_arm_m),
        delay_s: None,
        correlation_time_s: Some(0.0),
    }
}

/// The simulator's scale-factor and misalignment errors as `[imu_errors]`
/// σ (the RMS over the axes of each kind, as the simulator declares its
/// noise densities); all absent when the scenario has none (the default),
/// so a default drive's filter is unchanged.
fn imu_errors_for_scenario(sc: &Scenario) -> ImuErrorsToml {
    fn rms(v: &[f64]) -> Option<f64> {
        let r = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        (r > 0.0).then_some(r)
    }
    ImuErrorsToml {
        gyro_scale_ppm: rms(&sc.imu.gyro_scale_factor_ppm),
        accel_scale_ppm: rms(&sc.imu.accel_scale_factor_ppm),
        gyro_misalignment_arcsec: rms(&sc.imu.gyro_misalignment_arcsec),
        accel_misalignment_arcsec: rms(&sc.imu.accel_misalignment_arcsec),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absent_fields_take_the_defaults_and_given_ones_win() {
        let mut file = SensorsFile::default();
        file.noise.accel_bias_sigma_ug = Some(40.0);
        let s = Settings::from_sensors(&file);
        let expected = SensorNoise::from(Datasheet {
            accel_bias_sigma_ug: 40.0,
            ..DEFAULT_NOISE
        });
        assert_eq!(s.noise, expected);
        assert_eq!(
            s.noise.accel_bias_sigma_mps2,
            40.0 * odoins_attitude::units::MPS2_PER_UG
        );
        assert_eq!(s.noise.nhc_sigma_mps, NHC_SIGMA_MPS);
        assert_eq!(s.location, Geodetic::from_degrees(45.75, 126.63, 150.0));
    }
}
