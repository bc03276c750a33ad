//! The whole job: simulate (or read) → detect segments and judge observability →
//! analytic pre-calibration → coarse alignment → EKF, and the report.
//!
//! The estimators see only a [`DriveSource`] (IMU increments and odometer speeds on one
//! grid, read in passes) and [`Settings`] (location, sensor noise, priors): the same
//! code path serves `run` (a simulated [`Drive`] in memory) and `align` (a
//! [`StreamedDrive`] read from its files), which is what makes `simulate` → `align`
//! reproduce `run` bit for bit. Truth enters only [`Report::truth`] and
//! [`Report::errors`], after the estimate is final.
//!
//! # Passes
//! Each estimator streams, so a recorded drive is never held in memory: pass 1, the
//! observability analysis (its TYPE1 segments are the pre-calibration's windows);
//! pass 2, the analytic pre-calibration (eqs. 31–33); pass 3 (self-contained start
//! only), the inertial-frame coarse alignment (eqs. 26–29) over at most the first
//! [`odoins_filter::COARSE_WINDOW_S`], which needs `k` and the mounting angles; pass 4,
//! the EKF (eqs. 8–11, 34) from t = 0. A file-backed drive
//! re-reads its files for each pass (a few tens of ms per pass for 600 s at 100 Hz)
//! in exchange for memory that does not grow with the drive.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Matrix3, SMatrix};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, NavAttitude, RAD_PER_ARCMIN, skew};
use odoins_filter::{
    AlignConfig, AlignResult, FilterError, OdometerPrior, SensorNoise, StartMode, idx,
};
use odoins_observe::{ObservabilityReport, StreamingAnalyser};
use odoins_sim::{AlignmentMode, Scenario, SimError, SimOutput};
use odoins_strapdown::{Geodetic, ImuIncrement};

use crate::io::{Drive, IoError, LocationToml, NoiseToml, SensorsFile};
pub use crate::io::{DriveInfo, DriveSource, StreamedDrive};
use crate::report::{
    ALPHA_Y_REASON, Attitude, Axes3, Estimates, FilterStats, InputInfo, Mounting, PreCal, Report,
    SCHEMA, Segment, Timings, Triple, Verdict,
};

/// Standard gravity (m/s²) for µg conversions (CGPM 1901).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;
const RADPS_PER_DEG_PER_H: f64 = core::f64::consts::PI / 180.0 / 3600.0;
const MPS2_PER_UG: f64 = STANDARD_GRAVITY_MPS2 * 1e-6;

/// A failure of the pipeline (not of the input files).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The scenario is invalid or could not be simulated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The observability analysis failed.
    #[error("observability analysis: {0}")]
    Observe(#[from] odoins_observe::ObserveError),
    /// The alignment failed (e.g. no TYPE1 window for the pre-calibration).
    #[error("alignment: {0}")]
    Filter(#[from] FilterError),
    /// The levelling window of a given-heading start is unusable.
    #[error("cannot level from the first {seconds} s: {reason}")]
    Levelling {
        /// Window length (s).
        seconds: f64,
        /// Why.
        reason: &'static str,
    },
    /// Perturbed-truth start asked for on recorded data.
    #[error("alignment mode `perturbed_truth` needs the truth; recorded data has none")]
    NeedsTruth,
    /// A file-backed drive could not be read again in a later pass.
    #[error(transparent)]
    Input(#[from] IoError),
}

/// Priors of the paper-class laser-gyro SINS where a sensors file does not give them.
/// PROJECT ASSUMPTIONS (the paper gives no filter tuning): bias priors 2.5× the
/// Table 1 magnitudes (0.02 °/h, 100 µg), lever arm unknown within 5 m, `k` and the
/// mounting angles as the pre-calibration's result within 1e-3 and 5′.
pub const DEFAULT_NOISE: NoiseToml = NoiseToml {
    gyro_arw_deg_per_sqrt_h: Some(0.001),
    accel_vrw_ug_per_sqrt_hz: Some(10.0),
    gyro_bias_sigma_deg_per_h: Some(0.05),
    accel_bias_sigma_ug: Some(250.0),
    odo_speed_sigma_mps: Some(0.01),
};

/// 1σ of the non-holonomic constraint (eq. 5): the vehicle neither slides nor jumps,
/// up to road roughness (project assumption).
pub const NHC_SIGMA_MPS: f64 = 0.02;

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

/// What the estimators are told besides the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Where the drive starts.
    pub location: Geodetic,
    /// Noise and priors, all present.
    pub noise: NoiseToml,
}

impl Settings {
    /// From a sensors file; absent noise fields take [`DEFAULT_NOISE`], an absent
    /// location is the paper's (Harbin, 45.75° N, 126.63° E, 150 m).
    pub fn from_sensors(s: &SensorsFile) -> Self {
        let loc = s.location.unwrap_or(LocationToml {
            lat_deg: 45.75,
            lon_deg: 126.63,
            height_m: 150.0,
        });
        let d = DEFAULT_NOISE;
        let n = s.noise;
        Self {
            location: Geodetic::from_degrees(loc.lat_deg, loc.lon_deg, loc.height_m),
            noise: NoiseToml {
                gyro_arw_deg_per_sqrt_h: n.gyro_arw_deg_per_sqrt_h.or(d.gyro_arw_deg_per_sqrt_h),
                accel_vrw_ug_per_sqrt_hz: n.accel_vrw_ug_per_sqrt_hz.or(d.accel_vrw_ug_per_sqrt_hz),
                gyro_bias_sigma_deg_per_h: n
                    .gyro_bias_sigma_deg_per_h
                    .or(d.gyro_bias_sigma_deg_per_h),
                accel_bias_sigma_ug: n.accel_bias_sigma_ug.or(d.accel_bias_sigma_ug),
                odo_speed_sigma_mps: n.odo_speed_sigma_mps.or(d.odo_speed_sigma_mps),
            },
        }
    }

    /// The filter configuration.
    pub fn align_config(&self, start: Start) -> AlignConfig {
        let n = &self.noise;
        let get = |v: Option<f64>| v.expect("Settings::from_sensors fills every field");
        let noise = SensorNoise {
            gyro_arw_rad_per_sqrt_s: get(n.gyro_arw_deg_per_sqrt_h).to_radians() / 60.0,
            accel_vrw_mps_per_sqrt_s: get(n.accel_vrw_ug_per_sqrt_hz) * MPS2_PER_UG,
            odo_speed_sigma_mps: get(n.odo_speed_sigma_mps),
            nhc_sigma_mps: NHC_SIGMA_MPS,
            gyro_bias_sigma_radps: get(n.gyro_bias_sigma_deg_per_h) * RADPS_PER_DEG_PER_H,
            accel_bias_sigma_mps2: get(n.accel_bias_sigma_ug) * MPS2_PER_UG,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        };
        let odometer = OdometerPrior {
            lever_arm_b_m: [0.0; 3],
            lever_arm_sigma_m: 5.0,
            k_sigma: 1e-3,
            alpha_sigma_rad: 5.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 0.0,
            velocity_sigma_mps: 0.1,
        };
        let start = match start {
            Start::SelfContained => StartMode::SelfContained {
                coarse_end_index: None,
                sigma_level_rad: 1f64.to_radians(),
                sigma_heading_rad: 10f64.to_radians(),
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
        AlignConfig::new(self.location, noise, odometer, start)
    }
}

/// The data sheet of a scenario's simulated sensors (what `odoins simulate` writes as
/// `sensors.toml`): location and noise densities; bias priors stay [`DEFAULT_NOISE`]'s.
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
            gyro_bias_sigma_deg_per_h: DEFAULT_NOISE.gyro_bias_sigma_deg_per_h,
            accel_bias_sigma_ug: DEFAULT_NOISE.accel_bias_sigma_ug,
            // The filter needs a positive measurement noise even for a noise-free drive.
            odo_speed_sigma_mps: Some(positive_or(sc.odometer.speed_noise_mps, 1e-3)),
        },
    }
}

/// The simulated drive as the estimators see it.
pub fn drive_from_sim(out: &SimOutput) -> Drive {
    Drive {
        rate_hz: out.rate_hz,
        t0_s: 0.0,
        imu: out
            .imu
            .iter()
            .map(|s| ImuIncrement {
                dtheta_b: s.dtheta_b,
                dv_b: s.dv_b,
            })
            .collect(),
        odo_speed_mps: out.odo.iter().map(|o| o.speed_mps).collect(),
        imu_resampled: false,
        odo_resampled: false,
    }
}

/// The observability analysis in report form, plus the TYPE1 windows for the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The analysis as `odoins-observe` returns it.
    pub analysis: ObservabilityReport,
    /// Segments (s from the start of the drive).
    pub segments: Vec<Segment>,
    /// Verdict per state.
    pub observability: BTreeMap<String, Verdict>,
    /// The `[k αz αx]` triples no drive distinguishes (around the nominal installation).
    pub indistinguishable_set: Vec<Triple>,
    /// TYPE1 windows `[start, end)` in sample indices.
    pub type1_windows: Vec<(usize, usize)>,
}

/// Segment detection and observability analysis: one pass.
pub fn observe(drive: &dyn DriveSource, settings: &Settings) -> Result<Observed, PipelineError> {
    let cfg = crate::observe_map::observe_config(settings);
    let mut analyser = StreamingAnalyser::new(drive.info().interval, &cfg)?;
    drive.pass(usize::MAX, &mut |s| {
        Ok(analyser.push(s.imu(), s.odo_speed_mps())?)
    })?;
    Ok(crate::observe_map::map(analyser.finish()?))
}

/// The pre-calibration, coarse alignment (self-contained start) and EKF passes
/// ([`odoins_filter::align_in_passes`], the batch `align`'s own code path).
fn estimate(
    drive: &dyn DriveSource,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
) -> Result<AlignResult, PipelineError> {
    odoins_filter::align_in_passes(drive.info().interval, cfg, windows, |take, sink| {
        drive.pass(take, &mut |s| Ok(sink(s.imu(), s.odo_speed_mps())?))
    })
}

/// Everything one pipeline pass produces.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The report.
    pub report: Report,
    /// The filter's full result (histories for the figures).
    pub align: AlignResult,
    /// The observability analysis.
    pub observed: Observed,
}

/// Whether the EKF keeps its 1 Hz history (for the figures); without it nothing the
/// alignment holds grows with the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    /// Keep one row per second in [`AlignResult::history`].
    Keep,
    /// Keep none.
    Drop,
}

/// Runs observe → pre-calibrate → coarse → EKF on a drive, in passes (see the module
/// doc). `source` and `command` only label the report.
pub fn process(
    drive: &dyn DriveSource,
    settings: &Settings,
    start: Start,
    history: History,
    command: &str,
    source: &str,
) -> Result<Outcome, PipelineError> {
    let info = drive.info();
    let t0 = Instant::now();
    let observed = observe(drive, settings)?;
    let t1 = Instant::now();
    let mut cfg = settings.align_config(start);
    if history == History::Drop {
        cfg.history_every_samples = 0;
    }
    let align = estimate(drive, &cfg, &observed.type1_windows)?;
    let t2 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let report = Report {
        schema: SCHEMA.to_owned(),
        command: command.to_owned(),
        input: InputInfo {
            source: source.to_owned(),
            rate_hz: info.rate_hz,
            samples: info.samples,
            duration_s: info.samples as f64 / info.rate_hz,
            imu_resampled: info.imu_resampled,
            odo_resampled: info.odo_resampled,
            start_mode: match start {
                Start::SelfContained => "self_contained".to_owned(),
                Start::Given { .. } => "given_attitude".to_owned(),
            },
        },
        estimates: estimates_of(&align),
        pre_calibration: PreCal {
            odometer_scale_k: align.precal.k,
            sigma_odometer_scale_k: align.precal.formal_sigma_k,
            alpha_x_arcmin: align.precal.mounting.alpha_x_rad / RAD_PER_ARCMIN,
            sigma_alpha_x_arcmin: align.precal.formal_sigma_alpha_x_rad / RAD_PER_ARCMIN,
            alpha_z_arcmin: align.precal.mounting.alpha_z_rad / RAD_PER_ARCMIN,
            sigma_alpha_z_arcmin: align.precal.formal_sigma_alpha_z_rad / RAD_PER_ARCMIN,
            windows_used: align.precal.windows_used,
            rms_residual_mps: align.precal.rms_residual_mps,
        },
        segments: observed.segments.clone(),
        observability: observed.observability.clone(),
        // Theorem 1's set around what was estimated: the triples this drive
        // cannot tell from the estimate (the observe-only command, which has
        // no estimate, reports it around the nominal installation).
        indistinguishable_set: odoins_odometer::indistinguishable_set(
            align.estimate.odometer.k,
            &align.estimate.odometer.mounting,
        )
        .iter()
        .map(|t| Triple {
            k: t.k,
            alpha_z_arcmin: t.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_x_arcmin: t.alpha_x_rad / RAD_PER_ARCMIN,
        })
        .collect(),
        filter: FilterStats {
            accepted_updates: align.stats.accepted,
            rejected_updates: align.stats.rejected,
            mean_nis: align.stats.mean_nis,
        },
        timings: Timings {
            observe_ms: ms(t0, t1),
            align_ms: ms(t1, t2),
            total_ms: ms(t0, t2),
            ..Timings::default()
        },
        truth: None,
        errors: None,
    };
    Ok(Outcome {
        report,
        align,
        observed,
    })
}

/// Pitch, roll, heading (rad) as a function of the attitude error φ (ENU) with
/// `C̃ = (I − [φ×]) C`, differentiated numerically, for propagating the filter's
/// φ covariance into Euler-angle σ.
fn euler_jacobian(c_b_n: &Dcm<B, N>) -> Matrix3<f64> {
    let base = NavAttitude::from_dcm(c_b_n);
    let h = 1e-7;
    let mut j = Matrix3::zeros();
    for i in 0..3 {
        let mut phi = nalgebra::Vector3::zeros();
        phi[i] = h;
        let m = (Matrix3::identity() - skew(&phi)) * c_b_n.as_matrix();
        let a = NavAttitude::from_dcm(&Dcm::from_matrix_unchecked(m));
        let mut dh = a.heading_rad - base.heading_rad;
        dh = (dh + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI)
            - core::f64::consts::PI;
        j[(0, i)] = (a.pitch_rad - base.pitch_rad) / h;
        j[(1, i)] = (a.roll_rad - base.roll_rad) / h;
        j[(2, i)] = dh / h;
    }
    j
}

/// The report's `estimates` from a filter result.
pub fn estimates_of(r: &AlignResult) -> Estimates {
    let s = r.sigma();
    let e = &r.estimate;
    let p: SMatrix<f64, 3, 3> = r
        .covariance
        .fixed_view::<3, 3>(idx::ATT.start, idx::ATT.start)
        .into_owned();
    let j = euler_jacobian(&e.nav.c_b_n);
    let pe = j * p * j.transpose();
    let sd = |i: usize| pe[(i, i)].max(0.0).sqrt().to_degrees();
    let r3 = |range: std::ops::Range<usize>, scale: f64| {
        [
            s[range.start] * scale,
            s[range.start + 1] * scale,
            s[range.start + 2] * scale,
        ]
    };
    let to_deg_h = 1.0 / RADPS_PER_DEG_PER_H;
    let to_ug = 1.0 / MPS2_PER_UG;
    let bg = e.gyro_bias_b.to_array().map(|v| v * to_deg_h);
    let ba = e.accel_bias_b.to_array().map(|v| v * to_ug);
    Estimates {
        odometer_scale_k: e.odometer.k,
        sigma_odometer_scale_k: Some(s[idx::K]),
        mounting_arcmin: Mounting {
            alpha_x: e.odometer.mounting.alpha_x_rad / RAD_PER_ARCMIN,
            alpha_z: e.odometer.mounting.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_y: None,
            alpha_y_reason: ALPHA_Y_REASON.to_owned(),
            sigma_alpha_x: Some(s[idx::AX] / RAD_PER_ARCMIN),
            sigma_alpha_z: Some(s[idx::AZ] / RAD_PER_ARCMIN),
        },
        lever_arm_m: Axes3::with_sigma(e.odometer.lever_arm_b.to_array(), r3(idx::LEVER, 1.0)),
        gyro_bias_deg_per_h: Axes3::with_sigma(bg, r3(idx::BG, to_deg_h)),
        accel_bias_ug: Axes3::with_sigma(ba, r3(idx::BA, to_ug)),
        attitude_deg: Attitude {
            pitch: e.attitude.pitch_rad.to_degrees(),
            roll: e.attitude.roll_rad.to_degrees(),
            heading: e.attitude.heading_deg_0_360(),
            sigma_pitch: Some(sd(0)),
            sigma_roll: Some(sd(1)),
            sigma_heading: Some(sd(2)),
        },
    }
}

/// The truth of a simulation in the report's shape (attitude at the last epoch).
pub fn truth_of(out: &SimOutput) -> Estimates {
    let t = &out.truth_params;
    let last = out
        .truth
        .last()
        .expect("a simulation has at least the t = 0 truth sample");
    Estimates {
        odometer_scale_k: t.odometer_k,
        sigma_odometer_scale_k: None,
        mounting_arcmin: Mounting {
            alpha_x: t.mounting.alpha_x_rad / RAD_PER_ARCMIN,
            alpha_z: t.mounting.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_y: None,
            alpha_y_reason: ALPHA_Y_REASON.to_owned(),
            sigma_alpha_x: None,
            sigma_alpha_z: None,
        },
        lever_arm_m: Axes3::new(t.lever_arm_b_m.to_array()),
        gyro_bias_deg_per_h: Axes3::new(
            t.gyro_bias_b_radps
                .to_array()
                .map(|v| v / RADPS_PER_DEG_PER_H),
        ),
        accel_bias_ug: Axes3::new(t.accel_bias_b_mps2.to_array().map(|v| v / MPS2_PER_UG)),
        attitude_deg: Attitude {
            pitch: last.attitude.pitch_rad.to_degrees(),
            roll: last.attitude.roll_rad.to_degrees(),
            heading: last.attitude.heading_deg_0_360(),
            sigma_pitch: None,
            sigma_roll: None,
            sigma_heading: None,
        },
    }
}

/// The start of the fine alignment a scenario asks for. `perturbed_truth` (the paper's
/// set-up) perturbs the true t = 0 attitude by `initial_attitude_error_deg` and uses
/// those errors as the prior σ; the estimator still never sees the truth itself.
pub fn start_for(sc: &Scenario, out: &SimOutput) -> Start {
    match sc.alignment.mode {
        AlignmentMode::SelfContained => Start::SelfContained,
        AlignmentMode::PerturbedTruth => {
            let [dp, dr, dh] = sc.alignment.initial_attitude_error_deg.map(f64::to_radians);
            let a = out.truth[0].attitude;
            let c_b_n = NavAttitude {
                pitch_rad: a.pitch_rad + dp,
                roll_rad: a.roll_rad + dr,
                heading_rad: a.heading_rad + dh,
            }
            .to_dcm();
            Start::Given {
                c_b_n,
                sigma_level_rad: dp.abs().max(dr.abs()).max(0.1f64.to_radians()),
                sigma_heading_rad: dh.abs().max(1f64.to_radians()),
            }
        }
    }
}

/// Length of the levelling window of [`levelled_start`] (s).
pub const LEVELLING_WINDOW_S: f64 = 2.0;

/// A start from a known heading (deg, clockwise from north; e.g. a GNSS course) with
/// pitch and roll from the mean specific force of the first [`LEVELLING_WINDOW_S`]:
/// `f^b = a^b + g C_n^b u`, with the vehicle's acceleration `a^b` taken along the body
/// forward axis from the odometer's speed change (mounting angles and `k` ≈ 1 neglected,
/// a 1e-4 rad effect for 30′ at 0.2 m/s²). Then `u^b = C_n^b e_up ∝ f̄^b − ā^b`,
/// pitch = asin u_y, roll = atan2(−u_x, u_z) (rows of `C_b^n = R_z(−H) R_x(θ) R_y(γ)`).
/// Level 1σ 1°; the heading σ is the caller's.
pub fn levelled_start(
    drive: &dyn DriveSource,
    heading_deg: f64,
    heading_sigma_deg: f64,
) -> Result<Start, PipelineError> {
    let info = drive.info();
    let n = ((LEVELLING_WINDOW_S * info.rate_hz).round() as usize).min(info.samples);
    let bad = |reason| PipelineError::Levelling {
        seconds: LEVELLING_WINDOW_S,
        reason,
    };
    if n < 2
        || !(heading_deg.is_finite() && heading_sigma_deg.is_finite() && heading_sigma_deg > 0.0)
    {
        return Err(bad("too few samples or a non-finite heading"));
    }
    let dt = 1.0 / info.rate_hz;
    let (mut dv, mut y_first, mut y_last) = (nalgebra::Vector3::zeros(), None, 0.0);
    drive.pass(n, &mut |s| {
        let y = s.odo_speed_mps();
        dv += s.imu().dv_b.as_vector();
        y_first.get_or_insert(y);
        y_last = y;
        Ok(())
    })?;
    let f_mean = dv / (n as f64 * dt);
    let accel_fwd = (y_last - y_first.unwrap_or(y_last)) / ((n - 1) as f64 * dt);
    let up = f_mean - nalgebra::Vector3::new(0.0, accel_fwd, 0.0);
    let norm = up.norm();
    if !(norm > 5.0 && norm < 15.0) {
        return Err(bad("mean specific force is not near 1 g"));
    }
    let u = up / norm;
    let pitch = u.y.clamp(-1.0, 1.0).asin();
    let roll = (-u.x).atan2(u.z);
    Ok(Start::Given {
        c_b_n: NavAttitude {
            pitch_rad: pitch,
            roll_rad: roll,
            heading_rad: heading_deg.to_radians(),
        }
        .to_dcm(),
        sigma_level_rad: 1f64.to_radians(),
        sigma_heading_rad: heading_sigma_deg.to_radians(),
    })
}

/// `odoins run`: simulate the scenario with `seed` and process it, with truth and errors.
pub fn run_scenario(sc: &Scenario, seed: u64) -> Result<(Outcome, SimOutput), PipelineError> {
    let t0 = Instant::now();
    let out = odoins_sim::simulate(sc, seed)?;
    let t1 = Instant::now();
    let drive = drive_from_sim(&out);
    let settings = Settings::from_sensors(&sensors_for_scenario(sc));
    let mut outcome = process(
        &drive,
        &settings,
        start_for(sc, &out),
        History::Keep,
        "run",
        &format!("simulated `{}`, seed {seed}", sc.name),
    )?;
    let truth = truth_of(&out);
    outcome.report.errors = Some(outcome.report.estimates.minus(&truth));
    outcome.report.truth = Some(truth);
    let sim_ms = (t1 - t0).as_secs_f64() * 1e3;
    outcome.report.timings.simulate_ms = sim_ms;
    outcome.report.timings.total_ms += sim_ms;
    Ok((outcome, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::Vec3;

    #[test]
    fn levelled_start_recovers_pitch_and_roll_of_a_still_imu() {
        let att = NavAttitude {
            pitch_rad: 0.03,
            roll_rad: -0.02,
            heading_rad: 1.0,
        };
        let c_n_b = att.to_dcm().transpose();
        let g = 9.8;
        // At rest f^b = C_n^b (0, 0, g): the accelerometer reads "up".
        let f_b = c_n_b * Vec3::<N>::new(0.0, 0.0, g);
        let dt = 0.01;
        let inc = ImuIncrement {
            dtheta_b: Vec3::zeros(),
            dv_b: f_b * dt,
        };
        let drive = Drive {
            rate_hz: 100.0,
            t0_s: 0.0,
            imu: vec![inc; 300],
            odo_speed_mps: vec![0.0; 300],
            imu_resampled: false,
            odo_resampled: false,
        };
        let Start::Given { c_b_n, .. } = levelled_start(&drive, 57.0, 2.0).expect("levels") else {
            panic!("a given-attitude start");
        };
        let got = NavAttitude::from_dcm(&c_b_n);
        assert!((got.pitch_rad - att.pitch_rad).abs() < 1e-12, "{got:?}");
        assert!((got.roll_rad - att.roll_rad).abs() < 1e-12, "{got:?}");
        assert!((got.heading_rad - 57f64.to_radians()).abs() < 1e-12);
        assert!(levelled_start(&drive, f64::NAN, 2.0).is_err());
    }

    #[test]
    fn euler_sigma_at_level_attitude_is_the_phi_sigma() {
        // Level, any heading: tilt errors rotate between pitch and roll, and
        // (I − [φ×]) R_z(−H) ≈ R_z(−(H + φ_U)) makes the heading error +φ_U, so J Jᵀ = I.
        for h in [0.0f64, 0.7, 2.5] {
            let j = euler_jacobian(
                &NavAttitude {
                    pitch_rad: 0.0,
                    roll_rad: 0.0,
                    heading_rad: h,
                }
                .to_dcm(),
            );
            let jjt = j * j.transpose();
            assert!((jjt - Matrix3::identity()).abs().max() < 1e-6, "{jjt}");
            assert!((j[(2, 2)] - 1.0).abs() < 1e-6, "heading = +φ_U: {j}");
        }
    }
}
