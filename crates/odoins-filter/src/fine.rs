//! The EKF fine alignment from a given start ([`FineAligner`]): the strapdown
//! mechanization per sample, and every `update_every_samples` a covariance
//! prediction and the eq. (34) measurement update with feedback, with histories.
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
//! calibration and lever-arm columns (the lever-arm and k columns with the
//! rate through [`crate::ekf::lever_arm_regressor_rate`]'s deadband, while
//! `ŷ` keeps the measured rate: errors in variables) and from the interval
//! means of `C_n^b` and `C_n^b [v^n×]` for the attitude and velocity columns, plus
//! [`crate::lag`]'s term for the error state's motion within the interval
//! (the update refers to the state at the interval's end).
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
use odoins_attitude::{NavAttitude, Vec3, skew};
use odoins_odometer::{OdometerModel, Sample};
use odoins_strapdown::{
    Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval, Strapdown,
};
use serde::{Deserialize, Serialize};

use crate::bridge::BridgeNoise;
use crate::config::{AlignConfig, validate};
use crate::consider::ConsiderStates;
use crate::ekf::{
    Covariance, ErrorStateKf, LEVER_ARM_CONFIRMING_DEADBANDS, LEVER_ARM_STANDSTILL_SPEED_MPS,
    LinearisationPoint, NX, Params, apply_feedback, idx, initial_covariance,
    lever_arm_deadband_radps, lever_arm_rate_noise_covariance, lever_arm_regressor_rate_within,
    mean_rate_noise_radps, measurement_matrix, measurement_variances, process_noise,
    rate_noise_update_bias, tilt_second_order_spread_mps2, tilt_second_order_vertical_mps,
};
use crate::error::FilterError;
use crate::monitor::{InnovationMonitor, MonitorSummary};

/// Below this ratio of the rate noise's variance in the predicted lever-arm
/// velocity, `σ_ω² (|l̂|² + tr P_l)`, to the smallest measurement variance,
/// the errors-in-variables correction (`rate_noise_update_bias`) is skipped:
/// it scales with that ratio, and there it moves no estimate by more than
/// 1e-4 of its update. A navigation-grade gyro (0.001 °/√h, a 5 m lever arm)
/// sits at 6e-5 from the first update on (the default drive's figures moved
/// by 1e-9 with the correction); a MEMS gyro (0.2 °/√h) at 0.8, the phone
/// of comma2k19 above 10. Skipping it halves the EKF stage's time on such a
/// drive (the correction's six evaluations of `H` per update).
pub const RATE_NOISE_NEGLIGIBLE_RATIO: f64 = 1e-4;

/// Length of the windows of the innovation monitor (s): long enough that a
/// window mean of 10 Hz updates is steady, short enough to isolate a bad stretch.
pub const MONITOR_WINDOW_S: f64 = 60.0;
use crate::lag::IntervalLag;
use crate::reset::carry_over_velocity_feedback;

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
    /// Position of the IMU.
    pub pos: Geodetic,
    /// The latest measurement update and the running statistics (time
    /// histories); `None` before the first update.
    pub update: Option<UpdateTrace>,
}

/// The latest measurement update at or before a history row, and the running
/// statistics of the health checks up to it: what a time history shows of the
/// innovations without keeping every update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UpdateTrace {
    /// Time of that update (s).
    pub t_s: f64,
    /// Its innovation `ŷ − y` per component (lateral, odometer, vertical; m/s);
    /// NaN for the odometer row of an interval whose reading was excluded.
    pub innovation_mps: [f64; 3],
    /// The diagonal of its innovation covariance `S` (m²/s²).
    pub innovation_var_m2ps2: [f64; 3],
    /// Its NIS `νᵀ S⁻¹ ν` (χ²(3) when consistent).
    pub nis: f64,
    /// Whether the gate let it through.
    pub accepted: bool,
    /// Updates so far.
    pub updates: u64,
    /// Updates rejected so far.
    pub rejected: u64,
    /// Mean NIS (3 components) of the accepted updates so far (0 with none).
    pub mean_nis: f64,
    /// Per component, mean NIS of the accepted updates so far.
    pub mean_nis_per_component: [Option<f64>; 3],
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
    /// Recoveries from long runs of rejections ([`Recovery`]).
    #[serde(default)]
    pub recoveries: usize,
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
    /// Sum of `ω_ib^b` (for the consider parameters' `F_c`).
    omega_ib_b: Vector3<f64>,
    f_n: Vector3<f64>,
    y: f64,
    /// Samples of the interval whose odometer reading was excluded.
    odo_missing: usize,
    lag: IntervalLag,
}

impl IntervalMeans {
    fn zero() -> Self {
        Self {
            n: 0,
            v_b: Vector3::zeros(),
            c_n_b: Matrix3::zeros(),
            c_n_b_vx: Matrix3::zeros(),
            omega_nb_b: Vector3::zeros(),
            omega_ib_b: Vector3::zeros(),
            f_n: Vector3::zeros(),
            y: 0.0,
            odo_missing: 0,
            lag: IntervalLag::default(),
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

fn history_row(
    t_s: f64,
    s: &NavState,
    p: &Params,
    kf: &ErrorStateKf,
    update: Option<UpdateTrace>,
) -> HistoryRow {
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
        pos: s.pos,
        update,
    }
}

/// A recovery from a long run of rejected updates: after
/// [`AlignConfig::max_consecutive_rejections`] the filter's own attitude and
/// velocity, not the wheel, are the likely culprits (a slip is short), so
/// their covariance is inflated by the smallest power of 4 (at most
/// [`MAX_RECOVERY_INFLATION`]; an attitude σ at most to
/// [`MAX_RECOVERY_ATTITUDE_SIGMA_RAD`]) with which the update passes the
/// gate, and the update is applied with it: the σ then says how little the
/// filter knows. This replaces accepting an update whatever its NIS, which
/// absorbed a wrong innovation with the covariance of a filter that was right.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    /// Time of the update (s).
    pub t_s: f64,
    /// Consecutive rejections before it.
    pub rejected_run: usize,
    /// Factor on the attitude and velocity variances (their σ × √factor).
    pub inflation: f64,
    /// NIS of the update before the inflation.
    pub nis_before: f64,
    /// Whether the inflated update passed the gate and was applied (false:
    /// even [`MAX_RECOVERY_INFLATION`] did not reconcile it; the covariance is
    /// left inflated and the rejections go on).
    pub applied: bool,
}

/// Largest inflation of the attitude and velocity variances in a
/// [`Recovery`]: 4⁷ (σ × 128).
pub const MAX_RECOVERY_INFLATION: f64 = 16_384.0;

/// An attitude σ a [`Recovery`] does not inflate beyond (rad, 10°): the
/// EKF's small-angle error model is linear to about 1 % there (see
/// [`FineStart::heading_hold_s`]); beyond, a larger σ would mean nothing.
pub const MAX_RECOVERY_ATTITUDE_SIGMA_RAD: f64 = 10.0 * core::f64::consts::PI / 180.0;

/// Recoveries kept in [`FineResult::recoveries`]; later ones are only counted
/// ([`UpdateStats::recoveries`]).
pub const MAX_RECOVERIES_KEPT: usize = 64;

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
    /// Innovation statistics per measurement component (health checks).
    pub monitor: MonitorSummary,
    /// The first [`MAX_RECOVERIES_KEPT`] recoveries.
    pub recoveries: Vec<Recovery>,
    /// The GNSS updates' statistics, when aided ([`FineAligner::with_gnss`]).
    pub gnss: Option<crate::gnss::GnssStats>,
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
    monitor: InnovationMonitor,
    consecutive_rejections: usize,
    /// Per body axis, the sign of the previous update's rate beyond the
    /// lever-arm deadband (0: within it; see `lever_arm_regressor_rate`).
    rate_beyond_deadband: [i8; 3],
    /// The variance (m²/s⁴) of the tilt's second-order vertical term about
    /// its mean at the previous update (NaN before the first; see
    /// `tilt_second_order_spread_mps2`).
    tilt_spread_var: f64,
    /// Horizontal speed (m/s) at the previous update: the azimuth
    /// misprojection's Coriolis term changes with it
    /// ([`azimuth_misprojection_noise`]).
    prev_speed_mps: f64,
    heading_hold_samples: usize,
    samples: usize,
    history: Vec<HistoryRow>,
    /// Smoother hook: a record per update while recording ([`FineAligner::record_epochs`]).
    epochs: Option<Vec<crate::smooth::EpochRecord>>,
    trace: Option<UpdateTrace>,
    recoveries: Vec<Recovery>,
    /// GNSS velocity aiding ([`crate::gnss`]), if any.
    gnss: Option<Box<crate::gnss::GnssAiding>>,
    /// IMU scale factors and misalignments as consider parameters
    /// ([`crate::consider`]), when [`AlignConfig::imu_errors`] is on.
    consider: Option<Box<ConsiderStates>>,
    /// Bridged IMU gaps: their noise, and no updates in their intervals ([`crate::bridge`]).
    bridge: BridgeNoise,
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
            history.push(history_row(0.0, nav.state(), &p, &kf, None));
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
            monitor: InnovationMonitor::new(MONITOR_WINDOW_S),
            consecutive_rejections: 0,
            rate_beyond_deadband: [0; 3],
            tilt_spread_var: f64::NAN,
            // From rest, so that a drive that starts moving gets its
            // Coriolis misprojection at the first interval
            // (`azimuth_misprojection_noise`).
            prev_speed_mps: 0.0,
            heading_hold_samples: (start.heading_hold_s / h).round().max(0.0) as usize,
            samples: 0,
            history,
            epochs: None,
            trace: None,
            recoveries: Vec::new(),
            gnss: None,
            consider: ConsiderStates::new(&cfg.imu_errors).map(Box::new),
            bridge: BridgeNoise::new(&cfg.noise, h),
        })
    }

    /// GNSS velocity aiding from now on ([`crate::gnss`]): each fix is
    /// applied at the first update epoch after it. (The smoother's epoch
    /// records do not carry these updates.)
    pub fn with_gnss(mut self, gnss: crate::gnss::GnssAiding) -> Self {
        self.gnss = Some(Box::new(gnss));
        self
    }

    /// Smoother hook: from now on keep an [`crate::smooth::EpochRecord`] per
    /// update (and one for the current epoch), to be taken with
    /// [`FineAligner::drain_epochs`] for [`crate::smooth::smooth`].
    pub fn record_epochs(&mut self) {
        self.epochs = Some(vec![crate::smooth::EpochRecord {
            state: history_row(
                self.dt.time_of(self.samples as u64),
                self.nav.state(),
                &self.p,
                &self.kf,
                None,
            ),
            lin: None,
            interval_s: 0.0,
            dx: crate::ekf::StateVector::zeros(),
            p: self.kf.p,
        }]);
    }

    /// The epoch records kept since the last call (none unless recording).
    pub fn drain_epochs(&mut self) -> impl Iterator<Item = crate::smooth::EpochRecord> + '_ {
        self.epochs.iter_mut().flat_map(|v| v.drain(..))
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

    /// The next sample (IMU increment and the odometer's mean speed over its interval):
    /// mechanization, and every `update_every_samples` a covariance
    /// prediction and a measurement update with feedback.
    pub fn push(&mut self, sample: &Sample) -> Result<(), FilterError> {
        let i = self.samples;
        let inc = sample.imu();
        self.samples += 1;
        self.bridge.push(sample);
        let h = self.dt.seconds();
        let cfg = &self.cfg;
        let (nav, p, kf, acc) = (&mut self.nav, &mut self.p, &mut self.kf, &mut self.acc);
        let corrected = ImuIncrement {
            dtheta_b: Vec3::from_vector(inc.dtheta_b.as_vector() - p.b_g * h),
            dv_b: Vec3::from_vector(inc.dv_b.as_vector() - p.b_a * h),
        };
        nav.step(&corrected);
        if let Some(g) = &mut self.gnss {
            let t = self.dt.time_of((i + 1) as u64);
            g.at_epoch(t, h, nav.state(), nav.omega_nb_b().as_vector());
        }
        let cur = epoch_terms(nav.state());
        let prev = &self.prev;
        acc.n += 1;
        // Twice the trapezoid sums (halved when used: exact, a power of two).
        acc.v_b += prev.v_b + cur.v_b;
        acc.c_n_b += prev.c_n_b + cur.c_n_b;
        acc.c_n_b_vx += prev.c_n_b_vx + cur.c_n_b_vx;
        acc.omega_nb_b += nav.omega_nb_b().as_vector();
        acc.omega_ib_b += nav.omega_ib_b().as_vector();
        let f_n = nav.state().c_b_n.as_matrix() * nav.f_b().as_vector();
        acc.f_n += f_n;
        acc.lag.push(h, &prev.c_n_b, &cur.c_n_b, &f_n);
        match sample.odometer() {
            Some(y) => acc.y += y,
            None => acc.odo_missing += 1,
        }
        self.prev = cur;

        // The tilt's second-order loss of vertical specific force, in the mean
        // (see `tilt_second_order_vertical_mps`), before the interval's prediction.
        if acc.n == cfg.update_every_samples {
            let t_int = acc.n as f64 * h;
            let f_up = acc.f_n.z / acc.n as f64;
            let dv_up = tilt_second_order_vertical_mps(&kf.p, f_up, t_int);
            let st = nav.state_mut();
            st.v_n = Vec3::from_vector(st.v_n.as_vector() + Vector3::new(0.0, 0.0, dv_up));
            self.prev = epoch_terms(nav.state());
            // Its spread about that mean, as the tilt σ shrinks, is handed to
            // the accelerometer bias along the vertical (see
            // `tilt_second_order_spread_mps2`).
            let var = tilt_second_order_spread_mps2(&kf.p, f_up).powi(2);
            if var < self.tilt_spread_var {
                let up_b = nav.state().c_b_n.transpose().as_matrix() * Vector3::z();
                let b = idx::BA.start;
                let mut blk = kf.p.fixed_view_mut::<3, 3>(b, b);
                blk += (up_b * up_b.transpose()) * (self.tilt_spread_var - var);
            }
            self.tilt_spread_var = var;
        }
        // An interval with a bridged IMU gap: the prediction, no update (its
        // mechanized state is off by a transient the update would make lasting).
        if acc.n == cfg.update_every_samples && self.bridge.interval_bridged() {
            let (s, t_int) = (*nav.state(), acc.n as f64 * h);
            let azimuth = (cfg.azimuth_misprojection_radps, &mut self.prev_speed_mps);
            let lin = predict_interval(
                kf,
                &mut self.consider,
                &mut self.bridge,
                azimuth,
                acc,
                &s,
                t_int,
            );
            if let Some(e) = &mut self.epochs {
                e.push(crate::smooth::EpochRecord {
                    state: history_row(self.dt.time_of((i + 1) as u64), &s, p, kf, None),
                    lin: Some(lin),
                    interval_s: t_int,
                    dx: crate::ekf::StateVector::zeros(),
                    p: kf.p,
                });
            }
            *acc = IntervalMeans::zero();
        }
        if acc.n == cfg.update_every_samples {
            let inv_n = 1.0 / acc.n as f64;
            let s = *nav.state();
            let t_int = acc.n as f64 * h;
            // Covariance propagation over the interval (and a bridged gap's noise).
            let azimuth = (cfg.azimuth_misprojection_radps, &mut self.prev_speed_mps);
            let lin = predict_interval(
                kf,
                &mut self.consider,
                &mut self.bridge,
                azimuth,
                acc,
                &s,
                t_int,
            );

            // Measurement: predicted mean output vs [0, ȳ, 0].
            let odo = p.odometer();
            let v_b_mean = (acc.v_b * 0.5) * inv_n;
            let measured = acc.omega_nb_b * inv_n;
            let omega_mean = Vec3::<B>::from_vector(measured);
            let v_n_equiv: Vec3<N> = s.c_b_n * Vec3::<B>::from_vector(v_b_mean);
            let y_hat = odo.predict_y_m(&s.c_b_n, &v_n_equiv, &omega_mean);
            let sigma_w = mean_rate_noise_radps(&cfg.noise, acc.n, h);
            // The prediction keeps the measured rate; the lever-arm columns
            // of H take it through a deadband (errors in variables: see
            // `lever_arm_regressor_rate`).
            // In the odometer (vehicle) frame m, not the body frame: a land
            // vehicle turns about its own axes, and the mounting angles spread
            // one such rotation over the body axes, below the deadband on two
            // of them (see `LEVER_ARM_DEADBAND_FRAME`).
            let c_bm = *odo.mounting.c_b_m().as_matrix();
            let p_bg_b =
                kf.p.fixed_view::<3, 3>(idx::BG.start, idx::BG.start)
                    .into_owned();
            let measured = c_bm * measured;
            let p_bg_m = c_bm * p_bg_b * c_bm.transpose();
            let p_bg = Vector3::from_fn(|a, _| p_bg_m[(a, a)]);
            let dead = lever_arm_deadband_radps(sigma_w, &p_bg);
            let mut reg = lever_arm_regressor_rate_within(&measured, &dead);
            // At a standstill a car does not turn: a measured rate there is
            // gyro bias, no evidence for the lever arm
            // (`LEVER_ARM_STANDSTILL_SPEED_MPS`).
            let standstill =
                acc.odo_missing == 0 && (acc.y * inv_n).abs() < LEVER_ARM_STANDSTILL_SPEED_MPS;
            if standstill {
                reg = Vector3::zeros();
            }
            // A rate that leaves the deadband weakly counts from its second
            // interval on (`LEVER_ARM_CONFIRMING_DEADBANDS`).
            for a in 0..3 {
                let side = if reg[a] == 0.0 {
                    0
                } else {
                    reg[a].signum() as i8
                };
                let weak = measured[a].abs() < LEVER_ARM_CONFIRMING_DEADBANDS * dead[a];
                if side != self.rate_beyond_deadband[a] && weak {
                    reg[a] = 0.0;
                }
                self.rate_beyond_deadband[a] = side;
            }
            let reg_b = Vec3::<B>::from_vector(c_bm.transpose() * reg);
            let mean_c_n_b = (acc.c_n_b * 0.5) * inv_n;
            let mean_c_n_b_vx = (acc.c_n_b_vx * 0.5) * inv_n;
            let lag = acc.lag.correction(&odo);
            // `H` and `ŷ` at a body rate `om`, a lever-arm regressor `rb` and
            // the velocity `v_k` the k and mounting-angle columns are formed
            // at: the update's own `H`, and the errors-in-variables
            // correction's perturbed ones (`rate_noise_update_bias`).
            let h_at = |om: &Vec3<B>, rb: &Vec3<B>, v_k: &Vec3<N>| {
                let mut j = odo.jacobians(&s.c_b_n, &v_n_equiv, om);
                // The lever-arm columns at the regressor rate, and the k
                // column, which holds the rate through the odometer point's
                // velocity (`lever_arm_regressor_rate`, "The scale factor's
                // column").
                j.d_lever_arm_b = odo.jacobians(&s.c_b_n, &v_n_equiv, rb).d_lever_arm_b;
                j.d_k = odo.jacobians(&s.c_b_n, v_k, rb).d_k;
                if *v_k != v_n_equiv {
                    let ja = odo.jacobians(&s.c_b_n, v_k, om);
                    j.d_alpha_x = ja.d_alpha_x;
                    j.d_alpha_z = ja.d_alpha_z;
                }
                // Nor does a standstill say anything about k and the mounting
                // angles, whose columns are the predicted speed: there that is
                // the INS velocity's own error, which the innovation carries
                // too, and every update read their product as k
                // (`LEVER_ARM_STANDSTILL_SPEED_MPS`).
                if standstill {
                    j.d_k = Vector3::zeros();
                    j.d_alpha_x = Vector3::zeros();
                    j.d_alpha_z = Vector3::zeros();
                }
                let hj = measurement_matrix(&odo, &j, &mean_c_n_b, &mean_c_n_b_vx) + lag;
                let yj = *odo.predict_y_m(&s.c_b_n, &v_n_equiv, om).as_vector();
                (hj, yj)
            };
            let mut hm = h_at(&omega_mean, &reg_b, &v_n_equiv).0;
            let mut z = y_hat.as_vector() - Vector3::new(0.0, acc.y * inv_n, 0.0);
            // The rate noise's covariance, whole: one rate error moves all
            // three rows (`lever_arm_rate_noise_covariance`).
            let mut r_full = Matrix3::from_diagonal(&measurement_variances(&cfg.noise, acc.n))
                + lever_arm_rate_noise_covariance(
                    &odo,
                    sigma_w,
                    &kf.p
                        .fixed_view::<3, 3>(idx::LEVER.start, idx::LEVER.start)
                        .into_owned(),
                );
            let mut r = r_full.diagonal();
            // An interval with an excluded reading keeps only the two
            // non-holonomic pseudo-measurements: the odometer row carries no
            // information (a variance of 1e12 m²/s² is none for any vehicle).
            let odo_used = acc.odo_missing == 0;
            if !odo_used {
                z[1] = 0.0;
                r[1] = 1e12;
                r_full.row_mut(1).fill(0.0);
                r_full.column_mut(1).fill(0.0);
                r_full[(1, 1)] = 1e12;
            }
            // The k and mounting-angle columns at the velocity the update
            // itself expects, not the predicted one (`posterior_speed_correction`).
            let mut v_k_alpha = v_n_equiv;
            if !standstill && let Some(corr) = posterior_speed_correction(&kf.p, &hm, &r, &z) {
                // The velocity whose prediction is ŷ − corr: the odometer
                // point's, moved in the body frame by k C_m^b corr.
                // The odometer row's part only: the non-holonomic rows' is
                // the vehicle's own sideslip on a real car (comma2k19 without
                // GNSS: with all three rows k read 6.9σ low).
                let corr = Vector3::new(0.0, corr[1], 0.0);
                let dv_b = c_bm.transpose() * corr * odo.k;
                let v_post: Vec3<N> =
                    Vec3::from_vector(v_n_equiv.as_vector() - s.c_b_n.as_matrix() * dv_b);
                hm = h_at(&omega_mean, &reg_b, &v_post).0;
                v_k_alpha = v_post;
            }
            let t_s = self.dt.time_of((i + 1) as u64);
            // After a run of rejections the filter, not the wheel, is the likely
            // culprit: say so in its covariance (see `Recovery`).
            if self.consecutive_rejections >= cfg.max_consecutive_rejections {
                let before: [f64; NX] = core::array::from_fn(|i| kf.p[(i, i)]);
                let rec = kf.recover(&z, &hm, &r, cfg.nis_gate, t_s, self.consecutive_rejections);
                if let Some(c) = &mut self.consider {
                    c.rescale(&before, &kf.p);
                }
                self.stats.recoveries += 1;
                if self.recoveries.len() < MAX_RECOVERIES_KEPT {
                    self.recoveries.push(rec);
                }
                self.consecutive_rejections = 0;
            }
            let mut consider = [false; NX];
            consider[idx::ATT.start + 2] = i < self.heading_hold_samples;
            // The covariance the update uses (after any recovery), for the
            // correction below.
            let p_prior = kf.p;
            let (mut dx, outcome, gain) =
                kf.update_with_covariance(&z, &hm, &r_full, cfg.nis_gate, &consider);
            // The part of the update the rate's noise makes through `H` and
            // `z` at once (errors in variables, `rate_noise_update_bias`).
            let p_lever = p_prior.fixed_view::<3, 3>(idx::LEVER.start, idx::LEVER.start);
            let lever_m2 = odo.lever_arm_b.as_vector().norm_squared() + p_lever.trace();
            let rate_noise_matters = sigma_w * sigma_w * lever_m2
                >= RATE_NOISE_NEGLIGIBLE_RATIO * r_full.diagonal().min();
            if outcome.accepted
                && rate_noise_matters
                && let Some(s_inv) = (hm * p_prior * hm.transpose() + r_full).try_inverse()
            {
                let at_m = |meas_m: &Vector3<f64>, reg_m: &Vector3<f64>| {
                    let om = Vec3::<B>::from_vector(c_bm.transpose() * meas_m);
                    let rb = Vec3::<B>::from_vector(c_bm.transpose() * reg_m);
                    h_at(&om, &rb, &v_k_alpha)
                };
                let rate = rate_sensitivity(&measured, &reg, &dead, sigma_w, at_m);
                dx -= rate_noise_update_bias(&p_prior, &hm, &s_inv, &gain, &rate, &consider);
            }
            let innovation = [z[0], if odo_used { z[1] } else { f64::NAN }, z[2]];
            self.monitor
                .record(t_s, &innovation, &outcome.s_diag, outcome.accepted);
            self.trace = Some(UpdateTrace {
                t_s,
                innovation_mps: innovation,
                innovation_var_m2ps2: outcome.s_diag,
                nis: outcome.nis,
                accepted: outcome.accepted,
                updates: 0,
                rejected: 0,
                mean_nis: 0.0,
                mean_nis_per_component: [None; 3],
            });
            if outcome.accepted {
                self.consecutive_rejections = 0;
                self.stats.accepted += 1;
                self.nis_sum += outcome.nis;
                apply_feedback(nav, p, &dx);
                let dv = dx.fixed_rows::<3>(idx::VEL.start).into_owned();
                carry_over_velocity_feedback(&mut kf.p, &dv);
                if let Some(c) = &mut self.consider {
                    c.update(&gain, &hm);
                    c.carry_over_velocity_feedback(&dv);
                }
                self.prev = epoch_terms(nav.state());
            } else {
                self.stats.rejected += 1;
                self.consecutive_rejections += 1;
            }
            if let Some(e) = &mut self.epochs {
                e.push(crate::smooth::EpochRecord {
                    state: history_row(t_s, nav.state(), p, kf, None),
                    lin: Some(lin),
                    interval_s: t_int,
                    dx,
                    p: kf.p,
                });
            }
            // GNSS after the odometer update, with its velocity feedback.
            if let Some(g) = &mut self.gnss {
                let fed = if outcome.accepted {
                    dx.fixed_rows::<3>(idx::VEL.start).into_owned()
                } else {
                    Vector3::zeros()
                };
                if g.update(kf, nav, p, &fed) {
                    self.prev = epoch_terms(nav.state());
                }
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
            let trace = self.trace.map(|mut t| {
                t.updates = (self.stats.accepted + self.stats.rejected) as u64;
                t.rejected = self.stats.rejected as u64;
                t.mean_nis = if self.stats.accepted > 0 {
                    self.nis_sum / self.stats.accepted as f64
                } else {
                    0.0
                };
                t.mean_nis_per_component = self.monitor.summary().mean_nis;
                t
            });
            self.history.push(history_row(
                self.dt.time_of((i + 1) as u64),
                self.nav.state(),
                &self.p,
                &self.kf,
                trace,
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
            monitor: self.monitor.summary(),
            recoveries: self.recoveries,
            gnss: self.gnss.map(|g| g.stats()),
        }
    }
}

/// `E[ŷ − y_true | z]`, the part of the innovation `z` the prior says is the
/// prediction's own error: `H P Hᵀ S⁻¹ z` (`None` if `S` is singular).
///
/// Why the k and mounting-angle columns of `H` are formed at `ŷ` minus this
/// (one step of an iterated EKF, for those columns only): they are the
/// odometer point's speed, `∂y/∂k = −ŷ/k`. The predicted speed `ŷ` carries
/// the INS velocity's error, and so does the innovation, so a column formed
/// at `ŷ` correlates with `z` (`E[(ŷ − y) z] = H P Hᵀ`) and each update
/// moves k by that product, always the same way; formed at the measured
/// speed it correlates through the odometer's noise instead (`−R`), the
/// other way. The estimate `ŷ − H P Hᵀ S⁻¹ z` is the one whose error is
/// uncorrelated with `z` (the orthogonality of the linear update). Only the
/// odometer row's part moves the velocity: the non-holonomic rows' is, on a
/// real car, its sideslip, and on comma2k19 without GNSS taking all three
/// rows read k 6.9σ low (k 0.953 ± 0.008). Measured on
/// `scenarios/mems_gnss.toml`, 100 runs from seed 0, truths drawn: k's mean
/// NEES without GNSS (start heading 0) 1.86 → 1.28 (mean error/σ +0.88 → +0.46; all three rows
/// −0.35; at the measured speed −1.91, halfway −0.52), αz 1.42 → 1.36; with
/// GNSS k 1.20 → 1.18 (+0.15 → +0.07), the rest within 0.01. (The
/// standstill's zero columns, `LEVER_ARM_STANDSTILL_SPEED_MPS`, are the same
/// error where the true speed is zero.)
/// [`crate::ekf::RateSensitivity`] by central differences of `h_at` (`H`
/// and `ŷ` at a given measured rate and regressor, odometer frame) about the
/// update's measured rate `measured_m`: per axis the regressor moves as
/// [`crate::ekf::lever_arm_regressor_rate`] does (`1 + d²/ω̃²` beyond the
/// deadband `d`), not at all where the update zeroed it.
fn rate_sensitivity(
    measured_m: &Vector3<f64>,
    reg_m: &Vector3<f64>,
    dead: &Vector3<f64>,
    sigma_radps: f64,
    h_at: impl Fn(&Vector3<f64>, &Vector3<f64>) -> (crate::ekf::MeasurementMatrix, Vector3<f64>),
) -> crate::ekf::RateSensitivity {
    // Small against any deadband (3σ of a navigation-grade gyro's mean rate
    // over 0.1 s is 3e-7 rad/s), large against rounding of rates near 1 rad/s.
    let eps = (0.01 * sigma_radps).max(1e-9);
    let mut out = crate::ekf::RateSensitivity {
        d_h: [crate::ekf::MeasurementMatrix::zeros(); 3],
        d_y: [Vector3::zeros(); 3],
        sigma_radps,
    };
    for j in 0..3 {
        let (mut mp, mut mn) = (*measured_m, *measured_m);
        mp[j] += eps;
        mn[j] -= eps;
        let (mut rp, mut rn) = (*reg_m, *reg_m);
        if reg_m[j] != 0.0 {
            let shrunk = |w: f64| w - dead[j] * dead[j] / w;
            rp[j] = shrunk(mp[j]);
            rn[j] = shrunk(mn[j]);
        }
        let (hp, yp) = h_at(&mp, &rp);
        let (hn, yn) = h_at(&mn, &rn);
        out.d_h[j] = (hp - hn) / (2.0 * eps);
        out.d_y[j] = (yp - yn) / (2.0 * eps);
    }
    out
}

fn posterior_speed_correction(
    p: &Covariance,
    hm: &crate::ekf::MeasurementMatrix,
    r: &Vector3<f64>,
    z: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let hph = hm * p * hm.transpose();
    let s = hph + Matrix3::from_diagonal(r);
    s.try_inverse().map(|si| hph * si * z)
}

/// The noise an arbitrary start heading's Earth-rate error adds over one
/// update interval (`bound_radps` = [`AlignConfig::azimuth_misprojection_radps`],
/// 0: none); returns the horizontal speed at the interval's end for the next
/// call.
///
/// With the heading unknown the mechanization resolves the horizontal Earth
/// rate along the wrong axes: it is off by a constant `δΩ` in the navigation
/// frame, `|δΩ| ≤ bound`, in an unknown direction. Two effects, both
/// unmodelled by the 18 states:
/// - the gyros see `b_g + C_n^b δΩ`: a constant the bias states absorb (their
///   prior is widened by the bound in the pipeline), until the vehicle turns.
///   A turn by `Δψ` moves that body-frame vector by `2 |δΩ| sin(Δψ/2)`; for a
///   random direction of `δΩ` its per-axis variance over a 90° turn is
///   `|δΩ|²`. Here it is a random walk in the turned angle, `2 bound² |Δψ| / π`
///   per horizontal body axis, exact for one 90° turn and conservative for
///   turns that undo each other (a closed loop returns to the start, the walk
///   does not).
/// - the Coriolis term `2 δΩ × v` is vertical for a horizontal `v`, up to
///   `2 bound v` (208 µg at 10 m/s and 45.75°): it reads as a vertical
///   accelerometer bias that moves with speed and course, as a random walk
///   of `(2 bound)² ((2/π) v² |Δψ| + v |Δv|)` along the body's up axis, on
///   the same basis as the gyro's (the variance of the change for a random
///   direction of `δΩ`): a 90° turn at speed v gives `(2 bound v)²`, a start
///   from rest to `V` `(2 bound V)²/2`. The walk starts from rest whatever
///   the start speed, so a drive that starts moving gets its Coriolis error
///   at the first interval.
///
/// Measured (issue 13, the MEMS drive without GNSS, 20 runs, truths drawn):
/// `tests/it/mems.rs::without_gnss_the_sigma_hold_at_any_start_heading` (from a true
/// heading of 137°: mean NEES up to 15 000 without this noise, at most 2.1 with it).
pub fn azimuth_misprojection_noise(
    p: &mut Covariance,
    bound_radps: f64,
    s: &NavState,
    omega_nb_b_mean: &Vector3<f64>,
    prev_speed_mps: f64,
    t_int_s: f64,
) -> f64 {
    let speed = s.v_n.as_vector().xy().norm();
    if bound_radps <= 0.0 {
        return speed;
    }
    let c_b_n = s.c_b_n.as_matrix();
    let dpsi = (c_b_n * omega_nb_b_mean).z.abs() * t_int_s;
    let dv = (speed - prev_speed_mps).abs();
    let up_b = c_b_n.transpose() * Vector3::z();
    let horizontal = Matrix3::identity() - up_b * up_b.transpose();
    let two_over_pi = 2.0 / core::f64::consts::PI;
    let q_g = bound_radps.powi(2) * two_over_pi * dpsi;
    let q_a = (2.0 * bound_radps).powi(2) * (two_over_pi * speed * speed * dpsi + speed * dv);
    let g = idx::BG.start;
    let mut blk = p.fixed_view_mut::<3, 3>(g, g);
    blk += horizontal * q_g;
    let a = idx::BA.start;
    let mut blk = p.fixed_view_mut::<3, 3>(a, a);
    blk += (up_b * up_b.transpose()) * q_a;
    speed
}

/// The covariance prediction over an update interval of `t_int` ending at `s`
/// (with the consider parameters' terms), then the noise of a bridged IMU gap
/// that ended in it ([`crate::bridge`]) and of an arbitrary start heading's
/// Earth-rate error (`azimuth`: its bound and the previous interval's speed,
/// [`azimuth_misprojection_noise`]).
fn predict_interval(
    kf: &mut ErrorStateKf,
    consider: &mut Option<Box<ConsiderStates>>,
    bridge: &mut BridgeNoise,
    (bound_radps, prev_speed_mps): (f64, &mut f64),
    acc: &IntervalMeans,
    s: &NavState,
    t_int: f64,
) -> LinearisationPoint {
    let inv_n = 1.0 / acc.n as f64;
    let lin = LinearisationPoint {
        nav: *s,
        f_b: s.c_b_n.transpose() * Vec3::<N>::from_vector(acc.f_n * inv_n),
    };
    kf.predict(&lin, t_int);
    if let Some(c) = consider {
        c.predict(kf, &lin, &(acc.omega_ib_b * inv_n), t_int);
    }
    if let Some(q) = bridge.take(s.c_b_n.as_matrix()) {
        kf.add_nav_noise(&q);
    }
    *prev_speed_mps = azimuth_misprojection_noise(
        &mut kf.p,
        bound_radps,
        s,
        &(acc.omega_nb_b * inv_n),
        *prev_speed_mps,
        t_int,
    );
    lin
}

/// The EKF fine alignment alone, from a given start (usable on its own: e.g. with
/// a known calibration, or to re-run with other settings): [`FineAligner`]
/// over the slices.
pub fn fine_align(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &AlignConfig,
    start: &FineStart,
) -> Result<FineResult, FilterError> {
    let mut f = FineAligner::new(dt, cfg, start)?;
    for s in samples {
        f.push(s)?;
    }
    Ok(f.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::Dcm;

    fn level_state(heading_rad: f64, speed_mps: f64) -> NavState {
        // Level, heading ψ (clockwise from north): body forward = (sin ψ, cos ψ, 0).
        let (s, c) = heading_rad.sin_cos();
        let c_b_n = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        NavState {
            c_b_n: Dcm::from_matrix_unchecked(c_b_n),
            v_n: Vec3::from_vector(c_b_n * Vector3::new(0.0, speed_mps, 0.0)),
            pos: odoins_strapdown::Geodetic::from_degrees(45.0, 0.0, 0.0),
        }
    }

    /// The corrected prediction's error is uncorrelated with the innovation
    /// (the orthogonality the k column relies on), while the plain
    /// prediction's correlates by `H P Hᵀ`: a Monte Carlo over a fixed
    /// linear-Gaussian update, so a misprinted gain (a transposed or missing
    /// factor, the wrong sign) fails.
    #[test]
    fn the_posterior_speed_error_is_orthogonal_to_the_innovation() {
        // A covariance with correlations, an H touching several states.
        let a = Covariance::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.01);
        let p = a * a.transpose() + Covariance::identity() * 1e-3;
        let hm =
            crate::ekf::MeasurementMatrix::from_fn(|r, c| ((r + 2 * c) % 4) as f64 * 0.3 - 0.4);
        let r = Vector3::<f64>::new(2e-3, 1e-3, 3e-3);
        let l = p.cholesky().expect("positive definite").l();
        let (mut plain, mut post) = (Matrix3::<f64>::zeros(), Matrix3::<f64>::zeros());
        let mut normal = crate::test_normals(0x2545_f491_4f6c_dd1du64);
        let trials = 20_000;
        for _ in 0..trials {
            let dx = l * crate::ekf::StateVector::from_fn(|_, _| normal());
            let n = Vector3::<f64>::from_fn(|i, _| r[i].sqrt() * normal());
            let pred_err = hm * dx;
            let z = pred_err - n;
            let corr = posterior_speed_correction(&p, &hm, &r, &z).expect("S invertible");
            plain += pred_err * z.transpose();
            post += (pred_err - corr) * z.transpose();
        }
        let (plain, post) = (plain / trials as f64, post / trials as f64);
        let hph = hm * p * hm.transpose();
        let scale = hph.abs().max();
        assert!((plain - hph).abs().max() < 0.05 * scale, "{plain} vs {hph}");
        assert!(post.abs().max() < 0.03 * scale, "{post}");
    }

    /// A 90° turn at 10 m/s adds `bound²` to each horizontal gyro-bias axis
    /// and `(2 bound v)²` to the vertical accelerometer bias, nothing else
    /// (pitched, the gyro part stays normal to the body's up); a start from
    /// rest to V adds `(2 bound V)²/2` along up; a straight at constant speed
    /// adds nothing, nor does a zero bound.
    #[test]
    fn the_azimuth_misprojection_walks_with_the_turned_angle() {
        let bound = 1e-4;
        let (n, t_int) = (120, 0.1);
        let rate = core::f64::consts::FRAC_PI_2 / (n as f64 * t_int);
        let mut p = Covariance::zeros();
        let mut speed = 10.0;
        for i in 0..n {
            let s = level_state(rate * t_int * (i + 1) as f64, 10.0);
            speed = azimuth_misprojection_noise(
                &mut p,
                bound,
                &s,
                &Vector3::new(0.0, 0.0, -rate),
                speed,
                t_int,
            );
        }
        let (g, a) = (idx::BG.start, idx::BA.start);
        for axis in 0..2 {
            let v = p[(g + axis, g + axis)];
            assert!((v - bound * bound).abs() < 1e-9 * bound * bound, "{v}");
        }
        assert!(p[(g + 2, g + 2)].abs() < 1e-24);
        let want = (2.0 * bound * 10.0).powi(2);
        assert!((p[(a + 2, a + 2)] - want).abs() < 1e-9 * want);
        assert!(p[(a, a)].abs() < 1e-24 && p[(a + 1, a + 1)].abs() < 1e-24);
        let trace: f64 = (0..NX).map(|i| p[(i, i)]).sum();
        assert!((trace - 2.0 * bound * bound - want).abs() < 1e-9 * want);

        // Pitched 10° nose-up, the same turn about the navigation vertical:
        // the gyro part lies in the plane normal to the body's view of up.
        let pitch = 10f64.to_radians();
        let (sp, cp) = pitch.sin_cos();
        let c_pitch = Matrix3::new(1.0, 0.0, 0.0, 0.0, cp, -sp, 0.0, sp, cp);
        let mut pp = Covariance::zeros();
        for i in 0..n {
            let mut s = level_state(rate * t_int * (i + 1) as f64, 10.0);
            let c_b_n = s.c_b_n.as_matrix() * c_pitch;
            s.c_b_n = Dcm::from_matrix_unchecked(c_b_n);
            let omega_b = c_b_n.transpose() * Vector3::new(0.0, 0.0, -rate);
            azimuth_misprojection_noise(&mut pp, bound, &s, &omega_b, 10.0, t_int);
        }
        let up_b = c_pitch.transpose() * Vector3::z();
        let blk = pp.fixed_view::<3, 3>(g, g).into_owned();
        assert!((blk * up_b).norm() < 1e-9 * bound * bound);
        assert!((blk.trace() - 2.0 * bound * bound).abs() < 1e-9 * bound * bound);

        // From rest to 10 m/s on a straight: (2 bound V)²/2 along up, to the
        // discretisation's V·ΔV/2.
        let mut pv = Covariance::zeros();
        let mut prev = 0.0;
        let steps = 200;
        for i in 1..=steps {
            let v = 10.0 * i as f64 / steps as f64;
            prev = azimuth_misprojection_noise(
                &mut pv,
                bound,
                &level_state(0.0, v),
                &Vector3::zeros(),
                prev,
                t_int,
            );
        }
        let want = (2.0 * bound * 10.0).powi(2) / 2.0;
        let got = pv[(a + 2, a + 2)];
        assert!((got / want - 1.0).abs() < 0.01, "{got} vs {want}");
        assert!(pv.fixed_view::<3, 3>(g, g).norm() == 0.0);

        let mut straight = Covariance::zeros();
        let s = level_state(0.3, 10.0);
        azimuth_misprojection_noise(&mut straight, bound, &s, &Vector3::zeros(), 10.0, t_int);
        assert_eq!(straight, Covariance::zeros());
        let mut off = Covariance::zeros();
        azimuth_misprojection_noise(&mut off, 0.0, &s, &Vector3::new(0.0, 0.0, 0.2), 0.0, t_int);
        assert_eq!(off, Covariance::zeros());
    }
}
