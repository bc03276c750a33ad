//! The whole in-motion alignment: pre-calibration, (optional) coarse alignment,
//! then the EKF fine alignment over the drive, with histories.
//!
//! ## Measurement (eq. 34), averaged over the update interval
//! Every `update_every_samples` IMU samples the filter compares the mean
//! odometer speed over the interval (distance / time) with the mean of the
//! predicted output `ŷ = (1/k̂) C_b^m(α̂) (C̃_n^b ṽ^n + ω̃_nb^b × l̂^b)` over the same
//! interval. The body velocity `C̃_n^b ṽ^n` is averaged with the trapezoid rule
//! over the sample epochs, so it matches the odometer's interval mean to
//! `O(T² v̈)` (averaging end-of-interval values instead would lag by half a
//! sample: ½ · 0.01 s · 1 m/s² = 5 mm/s, more than the odometer noise of the mean).
//! The measurement is the 3-vector `[0, ȳ, 0]`: the odometer (forward) and the
//! two non-holonomic pseudo-measurements (lateral and vertical speed of Q zero).
//! `H` comes from [`odoins_odometer::OdometerModel::jacobians`] for the
//! calibration and lever-arm columns and from the interval means of
//! `C_n^b` and `C_n^b [v^n×]` for the attitude and velocity columns.
//!
//! ## Noise (derived from the sensor parameters)
//! - Process: `Q_φ = ARW²`, `Q_v = VRW²` (isotropic), bias random walks as configured.
//! - Odometer: white per sample with σ_y, so the mean over `N` samples has
//!   variance `σ_y²/N`; NHC: `σ_nhc²` per update (a property of the vehicle,
//!   not averaged away).
//! - Gate: NIS against the χ²(3) quantile given in the configuration
//!   (16.27 = 99.9 %): an update whose innovation is inconsistent with its own
//!   covariance (wheel slip, skid) is skipped, not absorbed.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, MountingAngles, NavAttitude, Vec3, skew};
use odoins_odometer::{MeasurementJacobians, OdometerModel};
use odoins_strapdown::{
    Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval, Strapdown,
};
use serde::{Deserialize, Serialize};

use crate::coarse::{CoarseAligner, CoarseAlignment, CoarseConfig};
use crate::ekf::{
    Covariance, ErrorStateKf, LinearisationPoint, MeasurementMatrix, NX, ProcessNoise, StateVector,
    idx,
};
use crate::error::FilterError;
use crate::precal::{PreCalibration, PreCalibrator, check_windows, validate_inputs};

/// Sensor noise and bias priors (the sensor's data sheet or the scenario's
/// assumption). Units are in the names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Gyro angle random walk (rad/√s).
    pub gyro_arw_rad_per_sqrt_s: f64,
    /// Accelerometer velocity random walk (m/s/√s).
    pub accel_vrw_mps_per_sqrt_s: f64,
    /// Odometer speed white noise per IMU sample, 1σ (m/s).
    pub odo_speed_sigma_mps: f64,
    /// Non-holonomic-constraint violation, 1σ per update (m/s).
    pub nhc_sigma_mps: f64,
    /// Gyro bias prior, 1σ per axis (rad/s).
    pub gyro_bias_sigma_radps: f64,
    /// Accelerometer bias prior, 1σ per axis (m/s²).
    pub accel_bias_sigma_mps2: f64,
    /// Gyro bias random walk (rad/s/√s); 0 for a constant bias (eq. 8).
    pub gyro_bias_rw_radps_per_sqrt_s: f64,
    /// Accelerometer bias random walk (m/s²/√s); 0 for a constant bias (eq. 8).
    pub accel_bias_rw_mps2_per_sqrt_s: f64,
}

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
        /// Heading held as a consider state for this long (s); see [`FineStart::heading_hold_s`].
        heading_hold_s: f64,
    },
}

/// Priors of the odometer parameters (centred on the pre-calibration for `k`, `αx`, `αz`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometerPrior {
    /// Lever arm prior (m), body frame.
    pub lever_arm_b_m: [f64; 3],
    /// Lever arm prior 1σ per axis (m).
    pub lever_arm_sigma_m: f64,
    /// 1σ of the pre-calibrated `k` (its formal σ is optimistic; give a margin).
    pub k_sigma: f64,
    /// 1σ of the pre-calibrated `αx`, `αz` (rad).
    pub alpha_sigma_rad: f64,
    /// `αy` (unobservable; taken as known, rad).
    pub alpha_y_rad: f64,
    /// 1σ of the initial velocity (m/s).
    pub velocity_sigma_mps: f64,
}

/// Configuration of [`align`].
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
    /// then [`AlignResult::history`] is empty and nothing is held per row).
    pub history_every_samples: usize,
    /// NIS gate (χ²(3) quantile); `f64::INFINITY` switches gating off.
    pub nis_gate: f64,
    /// After this many consecutive rejected updates the next one is accepted
    /// whatever its NIS (a slip is short; a long run means the filter is off).
    pub max_consecutive_rejections: usize,
}

/// χ²(3) 99.9 % quantile: the default NIS gate.
pub const CHI2_3_999: f64 = 16.266;

impl AlignConfig {
    /// A configuration with the algorithm's own choices — 10 Hz updates,
    /// 1 Hz histories, 99.9 % NIS gate — and the given sensor data, priors and start.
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
        }
    }
}

/// One row of the estimate history (for the paper's Figs. 5–10).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HistoryRow {
    /// Time (s).
    pub t_s: f64,
    /// Attitude of the IMU body.
    pub attitude: NavAttitude,
    /// Velocity ENU (m/s).
    pub v_n_mps: [f64; 3],
    /// Gyro bias (rad/s).
    pub gyro_bias_b_radps: [f64; 3],
    /// Accelerometer bias (m/s²).
    pub accel_bias_b_mps2: [f64; 3],
    /// Lever arm (m).
    pub lever_arm_b_m: [f64; 3],
    /// Scale factor.
    pub k: f64,
    /// αx (rad).
    pub alpha_x_rad: f64,
    /// αz (rad).
    pub alpha_z_rad: f64,
    /// 1σ of every error state, in the order of [`idx::NAMES`].
    pub sigma: [f64; NX],
}

/// Final estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Navigation state (attitude `C_b^n`, velocity, position).
    pub nav: NavState,
    /// Attitude as angles.
    pub attitude: NavAttitude,
    /// Gyro bias (rad/s).
    pub gyro_bias_b: Vec3<B>,
    /// Accelerometer bias (m/s²).
    pub accel_bias_b: Vec3<B>,
    /// Odometer model: `k`, mounting (αy as configured), lever arm.
    pub odometer: OdometerModel,
}

/// Update statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Updates applied.
    pub accepted: usize,
    /// Updates rejected by the NIS gate.
    pub rejected: usize,
    /// Mean NIS of the accepted updates (≈ 3 when consistent).
    pub mean_nis: f64,
}

/// The result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignResult {
    /// Analytic pre-calibration.
    pub precal: PreCalibration,
    /// Coarse alignment (self-contained mode only).
    pub coarse: Option<CoarseAlignment>,
    /// Final estimates.
    pub estimate: Estimate,
    /// Final error covariance (layout [`idx`]).
    pub covariance: Covariance,
    /// History (1 Hz by default), starting at t = 0.
    pub history: Vec<HistoryRow>,
    /// Update statistics.
    pub stats: UpdateStats,
}

impl AlignResult {
    /// Final 1σ of every error state.
    pub fn sigma(&self) -> [f64; NX] {
        core::array::from_fn(|i| self.covariance[(i, i)].max(0.0).sqrt())
    }
}

/// Running sums over one update interval (`v_b`, `c_n_b`, `c_n_b_vx`: twice
/// the trapezoid sums).
#[derive(Debug, Clone, Copy)]
struct IntervalMeans {
    n: usize,
    v_b: Vector3<f64>,
    c_n_b: Matrix3<f64>,
    c_n_b_vx: Matrix3<f64>,
    omega_nb_b: Vector3<f64>,
    f_n: Vector3<f64>,
    y: f64,
}

impl IntervalMeans {
    fn zero() -> Self {
        Self {
            n: 0,
            v_b: Vector3::zeros(),
            c_n_b: Matrix3::zeros(),
            c_n_b_vx: Matrix3::zeros(),
            omega_nb_b: Vector3::zeros(),
            f_n: Vector3::zeros(),
            y: 0.0,
        }
    }
}

/// Epoch quantities of the body velocity used by the trapezoid means.
#[derive(Debug, Clone, Copy)]
struct EpochTerms {
    v_b: Vector3<f64>,
    c_n_b: Matrix3<f64>,
    c_n_b_vx: Matrix3<f64>,
}

fn epoch_terms(s: &NavState) -> EpochTerms {
    let c_n_b = s.c_b_n.as_matrix().transpose();
    let v = *s.v_n.as_vector();
    EpochTerms {
        v_b: c_n_b * v,
        c_n_b,
        c_n_b_vx: c_n_b * skew(&v),
    }
}

/// The filter's non-error (total) estimates besides the navigation state.
#[derive(Debug, Clone, Copy)]
struct Params {
    b_g: Vector3<f64>,
    b_a: Vector3<f64>,
    l_b: Vector3<f64>,
    k: f64,
    alpha_x: f64,
    alpha_z: f64,
    alpha_y: f64,
}

impl Params {
    fn odometer(&self) -> OdometerModel {
        OdometerModel {
            k: self.k,
            mounting: MountingAngles {
                alpha_x_rad: self.alpha_x,
                alpha_y_rad: self.alpha_y,
                alpha_z_rad: self.alpha_z,
            },
            lever_arm_b: Vec3::from_vector(self.l_b),
        }
    }
}

fn history_row(t_s: f64, s: &NavState, p: &Params, kf: &ErrorStateKf) -> HistoryRow {
    HistoryRow {
        t_s,
        attitude: NavAttitude::from_dcm(&s.c_b_n),
        v_n_mps: s.v_n.to_array(),
        gyro_bias_b_radps: p.b_g.into(),
        accel_bias_b_mps2: p.b_a.into(),
        lever_arm_b_m: p.l_b.into(),
        k: p.k,
        alpha_x_rad: p.alpha_x,
        alpha_z_rad: p.alpha_z,
        sigma: kf.sigma(),
    }
}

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

fn validate(cfg: &AlignConfig) -> Result<(), FilterError> {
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

/// Initial state and covariance of the fine alignment.
#[derive(Debug, Clone, Copy)]
pub struct FineStart {
    /// Initial navigation state.
    pub nav: NavState,
    /// Pre-calibrated (or otherwise known) odometer model: `k`, mounting, lever-arm prior.
    pub odometer: OdometerModel,
    /// Initial level and heading 1σ (rad).
    pub sigma_level_rad: f64,
    /// Initial heading 1σ (rad).
    pub sigma_heading_rad: f64,
    /// For this long (s) the heading is a *consider* state (no corrections):
    /// with a large initial heading error the first levelling updates are
    /// nonlinear (the tilt-induced velocity error is rotated by ≈ ψ/2, 5° for
    /// ψ = 10°) and the linear filter would read the residual as a tilt *rate*,
    /// i.e. as a heading error of the wrong size. Once level, gyrocompassing
    /// from 10° is linear to 1 %. 0 = off.
    pub heading_hold_s: f64,
}

/// Output of [`fine_align`].
#[derive(Debug, Clone, PartialEq)]
pub struct FineResult {
    /// Final estimates.
    pub estimate: Estimate,
    /// Final covariance.
    pub covariance: Covariance,
    /// History.
    pub history: Vec<HistoryRow>,
    /// Statistics.
    pub stats: UpdateStats,
}

/// The streaming EKF fine alignment from a given start: push the samples one
/// at a time ([`FineAligner::push`]), take the history rows as they fall due
/// ([`FineAligner::drain_history`]) or leave them for the result, then
/// [`FineAligner::finish`]. It holds no samples: its memory is constant apart
/// from the history rows not yet taken.
#[derive(Debug, Clone)]
pub struct FineAligner {
    dt: SampleInterval,
    cfg: AlignConfig,
    kf: ErrorStateKf,
    p: Params,
    nav: Strapdown,
    acc: IntervalMeans,
    prev: EpochTerms,
    stats: UpdateStats,
    nis_sum: f64,
    consecutive_rejections: usize,
    heading_hold_samples: usize,
    samples: usize,
    history: Vec<HistoryRow>,
}

impl FineAligner {
    /// The filter at `start` (t = 0, before increment 0). With histories on,
    /// the t = 0 row is the first one due.
    pub fn new(
        dt: SampleInterval,
        cfg: &AlignConfig,
        start: &FineStart,
    ) -> Result<Self, FilterError> {
        validate(cfg)?;
        let h = dt.seconds();
        let kf = ErrorStateKf::new(
            initial_covariance(cfg, start.sigma_level_rad, start.sigma_heading_rad),
            process_noise(&cfg.noise),
        );
        let p = Params {
            b_g: Vector3::zeros(),
            b_a: Vector3::zeros(),
            l_b: *start.odometer.lever_arm_b.as_vector(),
            k: start.odometer.k,
            alpha_x: start.odometer.mounting.alpha_x_rad,
            alpha_z: start.odometer.mounting.alpha_z_rad,
            alpha_y: start.odometer.mounting.alpha_y_rad,
        };
        let nav = Strapdown::new(start.nav, dt, MechanizationConfig::full());
        let mut history = Vec::new();
        if cfg.history_every_samples > 0 {
            history.push(history_row(0.0, nav.state(), &p, &kf));
        }
        let prev = epoch_terms(nav.state());
        Ok(Self {
            dt,
            cfg: *cfg,
            kf,
            p,
            nav,
            acc: IntervalMeans::zero(),
            prev,
            stats: UpdateStats::default(),
            nis_sum: 0.0,
            consecutive_rejections: 0,
            heading_hold_samples: (start.heading_hold_s / h).round().max(0.0) as usize,
            samples: 0,
            history,
        })
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The history rows due since the last call, oldest first (at most two
    /// between two pushes). Rows never taken end up in [`FineResult::history`].
    pub fn drain_history(&mut self) -> std::vec::Drain<'_, HistoryRow> {
        self.history.drain(..)
    }

    /// History rows held (due but not taken).
    pub fn buffered_history_rows(&self) -> usize {
        self.history.len()
    }

    /// One IMU increment and the odometer's mean speed over the same interval:
    /// mechanization, and every `update_every_samples` a covariance
    /// prediction and a measurement update with feedback.
    pub fn push(&mut self, inc: &ImuIncrement, odo_speed_mps: f64) -> Result<(), FilterError> {
        let i = self.samples;
        if !(inc.dtheta_b.is_finite() && inc.dv_b.is_finite() && odo_speed_mps.is_finite()) {
            return Err(FilterError::NonFiniteInput { index: i });
        }
        self.samples += 1;
        let h = self.dt.seconds();
        let cfg = &self.cfg;
        let (nav, p, kf, acc) = (&mut self.nav, &mut self.p, &mut self.kf, &mut self.acc);
        let corrected = ImuIncrement {
            dtheta_b: Vec3::from_vector(inc.dtheta_b.as_vector() - p.b_g * h),
            dv_b: Vec3::from_vector(inc.dv_b.as_vector() - p.b_a * h),
        };
        nav.step(&corrected);
        let cur = epoch_terms(nav.state());
        let prev = &self.prev;
        acc.n += 1;
        // Twice the trapezoid sums (halved when used: exact, a power of two).
        acc.v_b += prev.v_b + cur.v_b;
        acc.c_n_b += prev.c_n_b + cur.c_n_b;
        acc.c_n_b_vx += prev.c_n_b_vx + cur.c_n_b_vx;
        acc.omega_nb_b += nav.omega_nb_b().as_vector();
        acc.f_n += nav.state().c_b_n.as_matrix() * nav.f_b().as_vector();
        acc.y += odo_speed_mps;
        self.prev = cur;

        if acc.n == cfg.update_every_samples {
            let inv_n = 1.0 / acc.n as f64;
            let s = *nav.state();
            let t_int = acc.n as f64 * h;
            // Covariance propagation over the interval.
            let lin = LinearisationPoint {
                nav: s,
                f_b: s.c_b_n.transpose() * Vec3::<N>::from_vector(acc.f_n * inv_n),
            };
            kf.predict(&lin, t_int);

            // Measurement: predicted mean output vs [0, ȳ, 0].
            let odo = p.odometer();
            let v_b_mean = (acc.v_b * 0.5) * inv_n;
            let omega_mean = Vec3::<B>::from_vector(acc.omega_nb_b * inv_n);
            let v_n_equiv: Vec3<N> = s.c_b_n * Vec3::<B>::from_vector(v_b_mean);
            let y_hat = odo.predict_y_m(&s.c_b_n, &v_n_equiv, &omega_mean);
            let jac = odo.jacobians(&s.c_b_n, &v_n_equiv, &omega_mean);
            let hm = measurement_matrix(
                &odo,
                &jac,
                &((acc.c_n_b * 0.5) * inv_n),
                &((acc.c_n_b_vx * 0.5) * inv_n),
            );
            let z = y_hat.as_vector() - Vector3::new(0.0, acc.y * inv_n, 0.0);
            let r = measurement_variances(&cfg.noise, acc.n);
            // After a run of rejections the filter, not the wheel, is the likely
            // culprit: accept the next update rather than freeze for good.
            let gate = if self.consecutive_rejections >= cfg.max_consecutive_rejections {
                f64::INFINITY
            } else {
                cfg.nis_gate
            };
            let mut consider = [false; NX];
            consider[idx::ATT.start + 2] = i < self.heading_hold_samples;
            let (dx, outcome) = kf.update_considering(&z, &hm, &r, gate, &consider);
            if outcome.accepted {
                self.consecutive_rejections = 0;
                self.stats.accepted += 1;
                self.nis_sum += outcome.nis;
                apply_feedback(nav, p, &dx);
                self.prev = epoch_terms(nav.state());
            } else {
                self.stats.rejected += 1;
                self.consecutive_rejections += 1;
            }
            if let Some((state, value)) = kf.first_non_positive() {
                return Err(FilterError::NotPositiveDefinite {
                    sample: i,
                    state,
                    value,
                });
            }
            *acc = IntervalMeans::zero();
        }
        let every = cfg.history_every_samples;
        if every > 0 && (i + 1) % every == 0 {
            self.history.push(history_row(
                self.dt.time_of((i + 1) as u64),
                self.nav.state(),
                &self.p,
                &self.kf,
            ));
        }
        Ok(())
    }

    /// The final estimates, covariance, statistics and the history rows not taken.
    pub fn finish(self) -> FineResult {
        let mut stats = self.stats;
        stats.mean_nis = if stats.accepted > 0 {
            self.nis_sum / stats.accepted as f64
        } else {
            0.0
        };
        let s = *self.nav.state();
        FineResult {
            estimate: Estimate {
                nav: s,
                attitude: NavAttitude::from_dcm(&s.c_b_n),
                gyro_bias_b: Vec3::from_vector(self.p.b_g),
                accel_bias_b: Vec3::from_vector(self.p.b_a),
                odometer: self.p.odometer(),
            },
            covariance: self.kf.p,
            history: self.history,
            stats,
        }
    }
}

/// The EKF fine alignment alone, from a given start (usable on its own: e.g. with
/// a known calibration, or to re-run with other settings): [`FineAligner`]
/// over the slices.
pub fn fine_align(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    cfg: &AlignConfig,
    start: &FineStart,
) -> Result<FineResult, FilterError> {
    validate_inputs(imu, odo_speed_mps)?;
    let mut f = FineAligner::new(dt, cfg, start)?;
    for (inc, &y) in imu.iter().zip(odo_speed_mps) {
        f.push(inc, y)?;
    }
    Ok(f.finish())
}

/// The initial error covariance: attitude from the start mode's σ (level on
/// the East/North axes, heading on Up), velocity, biases and odometer
/// parameters from the configuration's priors; uncorrelated.
pub fn initial_covariance(
    cfg: &AlignConfig,
    sigma_level_rad: f64,
    sigma_heading_rad: f64,
) -> Covariance {
    let nz = &cfg.noise;
    let o = &cfg.odometer;
    let mut p0 = Covariance::zeros();
    let sl2 = sigma_level_rad.powi(2);
    p0[(0, 0)] = sl2;
    p0[(1, 1)] = sl2;
    p0[(2, 2)] = sigma_heading_rad.powi(2);
    for i in idx::VEL {
        p0[(i, i)] = o.velocity_sigma_mps.powi(2);
    }
    for i in idx::BG {
        p0[(i, i)] = nz.gyro_bias_sigma_radps.powi(2);
    }
    for i in idx::BA {
        p0[(i, i)] = nz.accel_bias_sigma_mps2.powi(2);
    }
    for i in idx::LEVER {
        p0[(i, i)] = o.lever_arm_sigma_m.powi(2);
    }
    p0[(idx::K, idx::K)] = o.k_sigma.powi(2);
    p0[(idx::AX, idx::AX)] = o.alpha_sigma_rad.powi(2);
    p0[(idx::AZ, idx::AZ)] = o.alpha_sigma_rad.powi(2);
    p0
}

/// Continuous process noise from the sensor parameters: `ARW²`, `VRW²`, bias random walks².
pub fn process_noise(n: &SensorNoise) -> ProcessNoise {
    ProcessNoise {
        att: n.gyro_arw_rad_per_sqrt_s.powi(2),
        vel: n.accel_vrw_mps_per_sqrt_s.powi(2),
        gyro_bias: n.gyro_bias_rw_radps_per_sqrt_s.powi(2),
        accel_bias: n.accel_bias_rw_mps2_per_sqrt_s.powi(2),
    }
}

/// Measurement variances of one update averaging `samples` odometer samples:
/// `[σ_nhc², σ_y²/samples, σ_nhc²]`.
pub fn measurement_variances(n: &SensorNoise, samples: usize) -> Vector3<f64> {
    Vector3::new(
        n.nhc_sigma_mps.powi(2),
        n.odo_speed_sigma_mps.powi(2) / samples.max(1) as f64,
        n.nhc_sigma_mps.powi(2),
    )
}

/// `H = ∂ŷ/∂δx` of the interval-mean measurement: attitude and velocity
/// columns from the interval means of `C_n^b` and `C_n^b [v^n×]` (the
/// interval-mean forms of `MeasurementJacobians::d_phi_n`, `d_v_n`), the
/// others from `odoins-odometer`'s Jacobians at the interval-mean motion.
/// With `δb_g = b̂_g − b_g` the estimated `ω_nb^b` is short by `δb_g`, hence
/// `∂ŷ/∂δb_g = MeasurementJacobians::d_gyro_bias`.
pub fn measurement_matrix(
    odo: &OdometerModel,
    jac: &MeasurementJacobians,
    mean_c_n_b: &Matrix3<f64>,
    mean_c_n_b_vx: &Matrix3<f64>,
) -> MeasurementMatrix {
    let c_b_m = *odo.mounting.c_b_m().as_matrix();
    let inv_k = 1.0 / odo.k;
    let mut hm = MeasurementMatrix::zeros();
    hm.fixed_view_mut::<3, 3>(0, idx::ATT.start)
        .copy_from(&(-inv_k * c_b_m * mean_c_n_b_vx));
    hm.fixed_view_mut::<3, 3>(0, idx::VEL.start)
        .copy_from(&(inv_k * c_b_m * mean_c_n_b));
    hm.fixed_view_mut::<3, 3>(0, idx::BG.start)
        .copy_from(&jac.d_gyro_bias());
    hm.fixed_view_mut::<3, 3>(0, idx::LEVER.start)
        .copy_from(&jac.d_lever_arm_b);
    hm.fixed_view_mut::<3, 1>(0, idx::K).copy_from(&jac.d_k);
    hm.fixed_view_mut::<3, 1>(0, idx::AX)
        .copy_from(&jac.d_alpha_x);
    hm.fixed_view_mut::<3, 1>(0, idx::AZ)
        .copy_from(&jac.d_alpha_z);
    hm
}

/// Closed-loop feedback: every estimate minus its estimated error.
fn apply_feedback(nav: &mut Strapdown, p: &mut Params, dx: &StateVector) {
    let phi = Vec3::<N>::new(dx[0], dx[1], dx[2]);
    let dv = Vector3::new(dx[3], dx[4], dx[5]);
    {
        let s = nav.state_mut();
        s.c_b_n = s.c_b_n.corrected_by_phi(&phi);
        s.v_n = Vec3::from_vector(s.v_n.as_vector() - dv);
    }
    if dv.norm() > 0.05 {
        nav.reset_velocity_history();
    }
    p.b_g -= dx.fixed_rows::<3>(idx::BG.start);
    p.b_a -= dx.fixed_rows::<3>(idx::BA.start);
    p.l_b -= dx.fixed_rows::<3>(idx::LEVER.start);
    p.k -= dx[idx::K];
    p.alpha_x -= dx[idx::AX];
    p.alpha_z -= dx[idx::AZ];
}

/// Where the streaming [`Aligner`] is.
#[derive(Debug, Clone)]
enum Phase {
    /// Given attitude, before the first sample (its odometer speed gives the
    /// initial velocity).
    Start,
    /// Self-contained: the coarse alignment runs over the prefix, which is
    /// kept for the EKF to replay from t = 0.
    Coarse {
        coarse: Box<CoarseAligner>,
        prefix: Vec<(ImuIncrement, f64)>,
    },
    /// The EKF runs per sample.
    Fine(Box<FineAligner>),
    /// An error was returned; the aligner is spent.
    Failed,
}

/// The streaming alignment after the pre-calibration: (self-contained mode)
/// coarse alignment over the prefix `[0, coarse_end_index)`, then the EKF
/// from t = 0 over everything pushed.
///
/// Memory: in [`StartMode::GivenAttitude`] nothing grows with the drive. In
/// [`StartMode::SelfContained`] the prefix samples are kept until the coarse
/// alignment is solved (once sample `coarse_end_index` — the coarse
/// alignment's one-sample look-ahead — has been pushed), replayed through the
/// EKF and dropped: at most `coarse_end_index + 1` samples
/// ([`Aligner::buffered_samples`]) plus the coarse alignment's block summaries
/// (a tenth of that, [`CoarseAligner`]). With `coarse_end_index: None` the
/// prefix is the whole drive, so everything is held until
/// [`Aligner::finish`]: bounded memory needs an index (or a separate
/// [`CoarseAligner`] pass over the data and [`Aligner::with_coarse`]).
/// History rows are held until taken with [`Aligner::drain_history`]; with
/// `history_every_samples = 0` there are none.
///
/// After an error the aligner is spent: every later call returns an error.
#[derive(Debug, Clone)]
pub struct Aligner {
    dt: SampleInterval,
    cfg: AlignConfig,
    precal: PreCalibration,
    mounting: MountingAngles,
    coarse: Option<CoarseAlignment>,
    phase: Phase,
    samples: usize,
}

impl Aligner {
    /// An alignment with the pre-calibration `precal` (from [`crate::PreCalibrator`]
    /// over the same data) and the start mode of `cfg`.
    pub fn new(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
    ) -> Result<Self, FilterError> {
        validate(cfg)?;
        let mounting = mounting_of(cfg, precal);
        let phase = match cfg.start {
            StartMode::SelfContained { .. } => Phase::Coarse {
                coarse: Box::new(coarse_aligner(dt, cfg, precal, &mounting)?),
                prefix: Vec::new(),
            },
            StartMode::GivenAttitude { .. } => Phase::Start,
        };
        Ok(Self {
            dt,
            cfg: *cfg,
            precal: *precal,
            mounting,
            coarse: None,
            phase,
            samples: 0,
        })
    }

    /// A self-contained alignment whose coarse alignment was solved
    /// elsewhere (e.g. a [`CoarseAligner`] pass over a file before this one):
    /// the EKF starts at `coarse.c_b_n0` with the σ of `cfg`'s
    /// [`StartMode::SelfContained`] and holds no samples. (With a
    /// [`StartMode::GivenAttitude`] configuration `coarse` is not used.)
    pub fn with_coarse(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
        coarse: &CoarseAlignment,
    ) -> Result<Self, FilterError> {
        let mut a = Self::new(dt, cfg, precal)?;
        if matches!(cfg.start, StartMode::SelfContained { .. }) {
            a.coarse = Some(*coarse);
            a.phase = Phase::Start;
        }
        Ok(a)
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Samples held for the EKF's replay of the coarse-alignment prefix (see
    /// the type's doc for the bound); 0 once the EKF runs.
    pub fn buffered_samples(&self) -> usize {
        match &self.phase {
            Phase::Coarse { prefix, .. } => prefix.len(),
            _ => 0,
        }
    }

    /// History rows due but not yet taken.
    pub fn buffered_history_rows(&self) -> usize {
        match &self.phase {
            Phase::Fine(f) => f.buffered_history_rows(),
            _ => 0,
        }
    }

    /// The history rows due since the last call, oldest first. Usually at
    /// most two per push; when the coarse alignment completes, the rows of
    /// the replayed prefix all fall due at once. Rows never taken end up in
    /// [`AlignResult::history`].
    pub fn drain_history(&mut self) -> impl Iterator<Item = HistoryRow> + '_ {
        match &mut self.phase {
            Phase::Fine(f) => Some(f.drain_history()),
            _ => None,
        }
        .into_iter()
        .flatten()
    }

    fn start_fine(&mut self, first_odo_speed_mps: f64) -> Result<FineAligner, FilterError> {
        let u_b = self.mounting.forward_axis_b();
        let (c_b_n0, sigma_level_rad, sigma_heading_rad, heading_hold_s) = match self.cfg.start {
            StartMode::SelfContained {
                sigma_level_rad,
                sigma_heading_rad,
                ..
            } => {
                let c = self
                    .coarse
                    .expect("the coarse alignment is solved before the EKF starts");
                (c.c_b_n0, sigma_level_rad, sigma_heading_rad, 0.0)
            }
            StartMode::GivenAttitude {
                c_b_n,
                sigma_level_rad,
                sigma_heading_rad,
                heading_hold_s,
            } => (c_b_n, sigma_level_rad, sigma_heading_rad, heading_hold_s),
        };
        let v_b0 = u_b * (self.precal.k * first_odo_speed_mps);
        let start = FineStart {
            nav: NavState {
                c_b_n: c_b_n0,
                v_n: c_b_n0 * v_b0,
                pos: self.cfg.location,
            },
            odometer: OdometerModel {
                k: self.precal.k,
                mounting: self.mounting,
                lever_arm_b: Vec3::from_array(self.cfg.odometer.lever_arm_b_m),
            },
            sigma_level_rad,
            sigma_heading_rad,
            heading_hold_s,
        };
        FineAligner::new(self.dt, &self.cfg, &start)
    }

    /// Solves the coarse alignment and replays the prefix through a new EKF.
    fn coarse_then_replay(
        &mut self,
        coarse: Box<CoarseAligner>,
        prefix: Vec<(ImuIncrement, f64)>,
    ) -> Result<(), FilterError> {
        self.coarse = Some(coarse.finish()?);
        let first = prefix.first().map_or(0.0, |s| s.1);
        let mut fine = self.start_fine(first)?;
        for (inc, y) in &prefix {
            fine.push(inc, *y)?;
        }
        self.phase = Phase::Fine(Box::new(fine));
        Ok(())
    }

    /// The next IMU increment and the odometer's mean speed over its interval.
    pub fn push(&mut self, inc: &ImuIncrement, odo_speed_mps: f64) -> Result<(), FilterError> {
        let r = self.push_inner(inc, odo_speed_mps);
        if r.is_err() {
            self.phase = Phase::Failed;
        }
        r
    }

    fn push_inner(&mut self, inc: &ImuIncrement, odo_speed_mps: f64) -> Result<(), FilterError> {
        let index = self.samples;
        if !(inc.dtheta_b.is_finite() && inc.dv_b.is_finite() && odo_speed_mps.is_finite()) {
            return Err(FilterError::NonFiniteInput { index });
        }
        self.samples += 1;
        match core::mem::replace(&mut self.phase, Phase::Failed) {
            Phase::Start => {
                let mut fine = self.start_fine(odo_speed_mps)?;
                fine.push(inc, odo_speed_mps)?;
                self.phase = Phase::Fine(Box::new(fine));
            }
            Phase::Coarse {
                mut coarse,
                mut prefix,
            } => {
                prefix.push((*inc, odo_speed_mps));
                coarse.push(inc, odo_speed_mps)?;
                if coarse.is_complete() {
                    self.coarse_then_replay(coarse, prefix)?;
                } else {
                    self.phase = Phase::Coarse { coarse, prefix };
                }
            }
            Phase::Fine(mut fine) => {
                fine.push(inc, odo_speed_mps)?;
                self.phase = Phase::Fine(fine);
            }
            Phase::Failed => return Err(spent()),
        }
        Ok(())
    }

    /// The result: estimates, covariance, statistics, and the history rows
    /// not taken.
    pub fn finish(mut self) -> Result<AlignResult, FilterError> {
        if self.samples < self.cfg.update_every_samples {
            return Err(FilterError::TooFewSamples {
                needed: self.cfg.update_every_samples,
                got: self.samples,
            });
        }
        match core::mem::replace(&mut self.phase, Phase::Failed) {
            Phase::Coarse { coarse, prefix } => self.coarse_then_replay(coarse, prefix)?,
            Phase::Failed => return Err(spent()),
            other => self.phase = other,
        }
        // Samples were pushed (at least `update_every_samples` ≥ 1), so the EKF runs.
        let Phase::Fine(fine) = self.phase else {
            return Err(FilterError::TooFewSamples {
                needed: 1,
                got: self.samples,
            });
        };
        let fine = fine.finish();
        Ok(AlignResult {
            precal: self.precal,
            coarse: self.coarse,
            estimate: fine.estimate,
            covariance: fine.covariance,
            history: fine.history,
            stats: fine.stats,
        })
    }
}

/// The mounting the alignment uses: the pre-calibrated `αx, αz`, the configured `αy`.
fn mounting_of(cfg: &AlignConfig, precal: &PreCalibration) -> MountingAngles {
    MountingAngles {
        alpha_x_rad: precal.mounting.alpha_x_rad,
        alpha_y_rad: cfg.odometer.alpha_y_rad,
        alpha_z_rad: precal.mounting.alpha_z_rad,
    }
}

impl CoarseAligner {
    /// The coarse alignment an [`Aligner`] with `cfg` runs in its self-contained
    /// start (1 s epochs from 10 s on, up to `coarse_end_index` and at most
    /// [`COARSE_WINDOW_S`], with the
    /// pre-calibrated `k` and mounting): for a separate pass over the data before
    /// [`Aligner::with_coarse`], which then holds no samples.
    pub fn for_alignment(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
    ) -> Result<Self, FilterError> {
        coarse_aligner(dt, cfg, precal, &mounting_of(cfg, precal))
    }
}

/// [`CoarseAligner::for_alignment`] with the mounting already built.
fn coarse_aligner(
    dt: SampleInterval,
    cfg: &AlignConfig,
    precal: &PreCalibration,
    mounting: &MountingAngles,
) -> Result<CoarseAligner, FilterError> {
    let window = (COARSE_WINDOW_S / dt.seconds()).round() as usize;
    let end_index = match cfg.start {
        StartMode::SelfContained {
            coarse_end_index, ..
        } => Some(coarse_end_index.map_or(window, |e| e.min(window))),
        StartMode::GivenAttitude { .. } => None,
    };
    let cc = CoarseConfig {
        location: cfg.location,
        end_index,
        epoch_every_samples: (1.0 / dt.seconds()).round().max(1.0) as usize,
        min_epoch_time_s: 10.0,
    };
    CoarseAligner::new(dt, precal.k, &mounting.forward_axis_b(), &cc)
}

fn spent() -> FilterError {
    FilterError::Spent
}

/// The self-contained coarse alignment uses at most the first this many
/// seconds. Its solve (eqs. 26–29) keeps a summary per 10 samples until the
/// end of its window, so an unbounded window would make a streaming
/// alignment's memory grow with the drive; ten minutes of inertial-frame
/// gyrocompassing is far more than the EKF's start needs (and is the whole
/// of the paper's drive, whose results are unchanged by the cap).
pub const COARSE_WINDOW_S: f64 = 600.0;

/// One pass over the data from its first sample: the closure given to
/// [`align_in_passes`]' reader, fed with increments and mean odometer speeds.
pub type Sink<'a> = dyn FnMut(&ImuIncrement, f64) -> Result<(), FilterError> + 'a;

/// The whole alignment over data that can be read more than once, in order:
/// a [`crate::PreCalibrator`] pass over the TYPE1 `windows` (`[start, end)`
/// increment indices, e.g. from `odoins-observe`), in self-contained mode a
/// [`CoarseAligner`] pass over the first [`COARSE_WINDOW_S`] (or
/// `coarse_end_index`) samples, then an [`Aligner`] pass with the EKF over
/// everything. `pass(take, sink)` must feed `sink` the first `take` samples
/// (`usize::MAX`: all) and may fail with the caller's own error (a file that
/// cannot be read again, say). Nothing here holds the data: memory is that of
/// the three objects.
pub fn align_in_passes<E: From<FilterError>>(
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
    mut pass: impl FnMut(usize, &mut Sink<'_>) -> Result<(), E>,
) -> Result<AlignResult, E> {
    validate(cfg)?;
    let mut pre = PreCalibrator::new(dt, windows)?;
    pass(usize::MAX, &mut |inc, y| pre.push(inc, y))?;
    let precal = pre.finish()?;
    let mut a = match cfg.start {
        StartMode::SelfContained { .. } => {
            let mut c = CoarseAligner::for_alignment(dt, cfg, &precal)?;
            pass(c.samples_needed(), &mut |inc, y| c.push(inc, y))?;
            Aligner::with_coarse(dt, cfg, &precal, &c.finish()?)?
        }
        StartMode::GivenAttitude { .. } => Aligner::new(dt, cfg, &precal)?,
    };
    pass(usize::MAX, &mut |inc, y| a.push(inc, y))?;
    Ok(a.finish()?)
}

/// [`align_in_passes`] over data in memory.
pub fn align(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
) -> Result<AlignResult, FilterError> {
    validate_inputs(imu, odo_speed_mps)?;
    validate(cfg)?;
    if imu.len() < cfg.update_every_samples {
        return Err(FilterError::TooFewSamples {
            needed: cfg.update_every_samples,
            got: imu.len(),
        });
    }
    check_windows(windows, imu.len())?;
    align_in_passes(dt, cfg, windows, |take, sink| {
        for (inc, &y) in imu.iter().zip(odo_speed_mps).take(take) {
            sink(inc, y)?;
        }
        Ok::<(), FilterError>(())
    })
}
