//! The covariance of the EKF linearised about a nominal drive: the posterior
//! Cramér–Rao bound for the filter's own model (eqs. 8–11 and 34), computed
//! before any data exist.
//!
//! [`CovarianceBound`] runs the fine alignment's covariance recursion — the same
//! prediction ([`ErrorStateKf::predict`], `F` from [`crate::ekf::f_matrix`]), the
//! same interval-mean measurement matrix ([`measurement_matrix`] plus
//! [`IntervalLag::correction`]), the same process and measurement noise
//! ([`process_noise`], [`measurement_variances`]) and the same initial covariance
//! ([`initial_covariance`]) from the same [`AlignConfig`] — but with every
//! Jacobian evaluated at a *nominal* trajectory instead of the filter's running
//! estimate. No measurement value enters a Kalman covariance, so the result needs
//! no random numbers: it is what the information in that drive allows a filter of
//! this model with these priors and noise, and the shipped EKF, linearised about
//! its own estimate, sits at it within a few per cent where its estimate is close
//! (`tests/it/filter.rs::heading_floor_from_truth_linearised_filter`).
//!
//! The nominal trajectory is the caller's ([`NominalEpoch`]): the planner of
//! `odoins plan` passes a noise-free simulation of a scenario; this crate never
//! names the simulator. Unlike the EKF the recursion may be fed at a lower rate
//! than the sensors': with `decimation = d` every pushed interval stands for `d`
//! sensor samples (the update every `update_every_samples / d` intervals, the
//! odometer noise of the mean still that of `update_every_samples` samples). The
//! interval means are then trapezoid rules over fewer epochs; on the default
//! drive 20 Hz and 100 Hz agree to 1 % in every σ (heading 0.5 %) (`tests/it/plan.rs`).
//!
//! With [`AlignConfig::imu_errors`] on, a second recursion carries the 18 IMU
//! scale factors and misalignments of [`crate::consider`] as *estimated*
//! states with that prior (the augmented `[x c]` filter, `ċ = 0`, the
//! measurements independent of `c`): their posterior σ
//! ([`CovarianceBound::imu_error_sigma`]) says what the drive can tell about
//! them. The first recursion, whose σ are reported, is unchanged by it.
//!
//! Gating and feedback have no counterpart here: the nominal innovation is zero
//! (every update is accepted) and there is no estimate to correct.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, Vec3, euler_jacobian, skew};
use odoins_odometer::OdometerModel;
use odoins_strapdown::{Geodetic, NavState, SampleInterval};

use odoins_strapdown::earth::earth_rate_n;

use crate::config::{AlignConfig, StartMode, validate};
use crate::consider::{CrossCovariance, NC};
use crate::ekf::{
    Covariance, ErrorStateKf, LinearisationPoint, MeasurementMatrix, NX, idx, initial_covariance,
    measurement_matrix, measurement_variances, process_noise,
};
use crate::error::FilterError;
use crate::lag::IntervalLag;

/// One epoch of the nominal drive the bound is linearised about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalEpoch {
    /// Attitude of the IMU body, `C_b^n`.
    pub c_b_n: Dcm<B, N>,
    /// Velocity of the IMU over the Earth, ENU (m/s).
    pub v_n: Vec3<N>,
    /// Position.
    pub pos: Geodetic,
    /// Body rate over the navigation frame `ω_nb^b` (rad/s).
    pub omega_nb_b: Vec3<B>,
}

/// One row of the bound's history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundRow {
    /// Time (s) from the start of the drive.
    pub t_s: f64,
    /// 1σ of every error state ([`idx::NAMES`] order).
    pub sigma: [f64; NX],
    /// 1σ of pitch, roll, heading (rad), through the Euler Jacobian at the
    /// nominal attitude (what the report's `attitude_deg` σ are).
    pub sigma_euler_rad: [f64; 3],
}

/// Result of [`CovarianceBound::finish`].
#[derive(Debug, Clone, PartialEq)]
pub struct BoundResult {
    /// Final covariance.
    pub covariance: Covariance,
    /// Final 1σ of pitch, roll, heading (rad).
    pub sigma_euler_rad: [f64; 3],
    /// One row at t = 0, then one per `history_every_samples` sensor samples
    /// (rounded to the update blocks), and the last block.
    pub history: Vec<BoundRow>,
    /// Updates applied.
    pub updates: usize,
}

impl BoundResult {
    /// Final 1σ of every error state.
    pub fn sigma(&self) -> [f64; NX] {
        core::array::from_fn(|i| self.covariance[(i, i)].max(0.0).sqrt())
    }
}

/// Interval sums of one update block (twice the trapezoid sums where noted), as
/// the fine alignment keeps them.
#[derive(Debug, Clone, Copy)]
struct Block {
    n: usize,
    /// Twice the trapezoid sum of `C_n^b v^n`.
    v_b: Vector3<f64>,
    /// Twice the trapezoid sum of `C_n^b`.
    c_n_b: Matrix3<f64>,
    /// Twice the trapezoid sum of `C_n^b [v^n×]`.
    c_n_b_vx: Matrix3<f64>,
    /// Twice the trapezoid sum of `ω_nb^b`.
    omega_nb_b: Vector3<f64>,
    /// Sum of the intervals' mean `f^n`.
    f_n: Vector3<f64>,
    lag: IntervalLag,
}

impl Block {
    fn zero() -> Self {
        Self {
            n: 0,
            v_b: Vector3::zeros(),
            c_n_b: Matrix3::zeros(),
            c_n_b_vx: Matrix3::zeros(),
            omega_nb_b: Vector3::zeros(),
            f_n: Vector3::zeros(),
            lag: IntervalLag::default(),
        }
    }
}

/// The truth-linearised covariance recursion (see the module doc): push the
/// nominal drive interval by interval, then [`CovarianceBound::finish`].
#[derive(Debug, Clone)]
pub struct CovarianceBound {
    cfg: AlignConfig,
    odometer: OdometerModel,
    kf: ErrorStateKf,
    /// Length of one pushed interval (s).
    h_s: f64,
    /// Pushed intervals per update.
    per_update: usize,
    /// Sensor samples per pushed interval.
    decimation: usize,
    /// Pushed intervals during which the heading is a consider state.
    heading_hold: usize,
    prev: NominalEpoch,
    block: Block,
    pushed: usize,
    updates: usize,
    /// History every this many pushed intervals (0: none).
    history_every: usize,
    history: Vec<BoundRow>,
    /// The IMU errors of `cfg.imu_errors` as *estimated* states (see
    /// [`CovarianceBound::imu_error_sigma`]); `None` when the prior is off.
    imu: Option<Box<EstimatedImuErrors>>,
}

/// The covariance of the filter states and the 18 IMU-error parameters of
/// [`crate::consider`] when those are estimated (not merely considered): the
/// augmented recursion `[x c]` with `ċ = 0`. `x` has its own covariance here
/// (`kf`), since estimating `c` changes it.
#[derive(Debug, Clone)]
struct EstimatedImuErrors {
    kf: ErrorStateKf,
    p_xc: CrossCovariance,
    p_cc: SMatrix<f64, NC, NC>,
    prior_sigma: [f64; NC],
}

impl EstimatedImuErrors {
    fn predict(&mut self, lin: &LinearisationPoint, omega_ib_b: &Vector3<f64>, t_s: f64) {
        self.kf.predict(lin, t_s);
        let (phi, gamma) = crate::consider::transition(lin, omega_ib_b, t_s);
        let gamma_pcc: CrossCovariance = gamma * self.p_cc;
        crate::consider::add_cross_terms(&mut self.kf.p, &mut self.p_xc, &phi, &gamma, &gamma_pcc);
    }

    /// The augmented update: the measurement does not depend on `c`, so
    /// `K_c = P_cx Hᵀ S⁻¹`, `P_cc ← P_cc − P_cx Hᵀ S⁻¹ H P_xc` and
    /// `P_xc ← P_xc − K_x H P_xc` with the filter states' own gain `K_x`.
    fn update(&mut self, hm: &MeasurementMatrix, r: &Vector3<f64>, consider: &[bool; NX]) {
        let mut s: Matrix3<f64> = hm * self.kf.p * hm.transpose();
        for i in 0..3 {
            s[(i, i)] += r[i];
        }
        let Some(chol) = ((s + s.transpose()) * 0.5).cholesky() else {
            return;
        };
        let hp: SMatrix<f64, 3, NC> = hm * self.p_xc;
        let s_inv_hp: SMatrix<f64, 3, NC> = chol.solve(&hp);
        let (_, _, k) = self
            .kf
            .update_with_gain(&Vector3::zeros(), hm, r, f64::INFINITY, consider);
        let pcc = self.p_cc - hp.transpose() * s_inv_hp;
        self.p_cc = (pcc + pcc.transpose()) * 0.5;
        self.p_xc -= k * hp;
    }
}

impl CovarianceBound {
    /// The recursion for a drive sampled at `dt` (the sensors' interval), fed
    /// every `decimation` samples, linearised about the installation `odometer`
    /// (`k`, mounting, lever arm of the nominal drive) from the epoch `first`
    /// (t = 0). The initial covariance and the heading hold follow `cfg.start`.
    ///
    /// Errors: an invalid `cfg`, a `decimation` of 0 or one that does not
    /// divide `cfg.update_every_samples` ([`FilterError::InvalidConfig`]).
    pub fn new(
        cfg: &AlignConfig,
        odometer: &OdometerModel,
        dt: SampleInterval,
        decimation: usize,
        first: &NominalEpoch,
    ) -> Result<Self, FilterError> {
        validate(cfg)?;
        if decimation == 0 || !cfg.update_every_samples.is_multiple_of(decimation) {
            return Err(FilterError::InvalidConfig {
                field: "decimation",
                value: decimation as f64,
            });
        }
        let (sigma_level_rad, sigma_heading_rad, hold_s) = match cfg.start {
            StartMode::SelfContained {
                sigma_level_rad,
                sigma_heading_rad,
                ..
            } => (sigma_level_rad, sigma_heading_rad, 0.0),
            StartMode::GivenAttitude {
                sigma_level_rad,
                sigma_heading_rad,
                heading_hold_s,
                ..
            } => (sigma_level_rad, sigma_heading_rad, heading_hold_s),
        };
        let h_s = dt.seconds() * decimation as f64;
        let kf_imu = ErrorStateKf::new(
            initial_covariance(cfg, sigma_level_rad, sigma_heading_rad),
            process_noise(&cfg.noise),
        );
        let kf = ErrorStateKf::new(
            initial_covariance(cfg, sigma_level_rad, sigma_heading_rad),
            process_noise(&cfg.noise),
        );
        let history_every = if cfg.history_every_samples == 0 {
            0
        } else {
            (cfg.history_every_samples / decimation).max(1)
        };
        let mut s = Self {
            cfg: *cfg,
            odometer: *odometer,
            kf,
            h_s,
            per_update: cfg.update_every_samples / decimation,
            decimation,
            heading_hold: (hold_s / h_s).round().max(0.0) as usize,
            prev: *first,
            block: Block::zero(),
            pushed: 0,
            updates: 0,
            history_every,
            history: Vec::new(),
            imu: (!cfg.imu_errors.is_off()).then(|| {
                let var = cfg.imu_errors.variances();
                Box::new(EstimatedImuErrors {
                    kf: kf_imu,
                    p_xc: CrossCovariance::zeros(),
                    p_cc: SMatrix::<f64, NC, NC>::from_diagonal(&SVector::from(var)),
                    prior_sigma: var.map(f64::sqrt),
                })
            }),
        };
        if history_every > 0 {
            let row = s.row(0.0, &first.c_b_n);
            s.history.push(row);
        }
        Ok(s)
    }

    /// The next interval of the drive: its end epoch and its mean specific
    /// force in the navigation frame (m/s²), `C_b^n` at the end times the mean
    /// `f^b`, as the EKF forms it.
    pub fn push(&mut self, end: &NominalEpoch, f_n_mps2: &Vector3<f64>) -> Result<(), FilterError> {
        let (c0, c1) = (
            self.prev.c_b_n.as_matrix().transpose(),
            end.c_b_n.as_matrix().transpose(),
        );
        let (v0, v1) = (*self.prev.v_n.as_vector(), *end.v_n.as_vector());
        let b = &mut self.block;
        b.n += 1;
        b.v_b += c0 * v0 + c1 * v1;
        b.c_n_b += c0 + c1;
        b.c_n_b_vx += c0 * skew(&v0) + c1 * skew(&v1);
        b.omega_nb_b += self.prev.omega_nb_b.as_vector() + end.omega_nb_b.as_vector();
        b.f_n += f_n_mps2;
        b.lag.push(self.h_s, &c0, &c1, f_n_mps2);
        let i = self.pushed;
        self.pushed += 1;
        self.prev = *end;
        if b.n == self.per_update {
            self.update(end, i)?;
        }
        if self.history_every > 0 && self.pushed.is_multiple_of(self.history_every) {
            let t = self.pushed as f64 * self.h_s;
            let row = self.row(t, &end.c_b_n);
            self.history.push(row);
        }
        Ok(())
    }

    fn update(&mut self, end: &NominalEpoch, i: usize) -> Result<(), FilterError> {
        let b = self.block;
        let inv_n = 1.0 / b.n as f64;
        let nav = NavState {
            c_b_n: end.c_b_n,
            v_n: end.v_n,
            pos: end.pos,
        };
        let t_block = b.n as f64 * self.h_s;
        let lin = LinearisationPoint {
            nav,
            f_b: end.c_b_n.transpose() * Vec3::<N>::from_vector(b.f_n * inv_n),
        };
        self.kf.predict(&lin, t_block);
        let half = 0.5 * inv_n;
        let v_n_equiv = end.c_b_n * Vec3::<B>::from_vector(b.v_b * half);
        let omega = Vec3::<B>::from_vector(b.omega_nb_b * half);
        if let Some(imu) = self.imu.as_mut() {
            // ω_ib^b = ω_nb^b + C_n^b ω_ie^n (the transport rate, < 1e-5 of
            // Earth rate's effect here, is left out).
            let omega_ib = omega.as_vector()
                + end.c_b_n.as_matrix().transpose() * earth_rate_n(end.pos.lat_rad).as_vector();
            imu.predict(&lin, &omega_ib, t_block);
        }
        let odo = &self.odometer;
        let jac = odo.jacobians(&end.c_b_n, &v_n_equiv, &omega);
        let hm = measurement_matrix(odo, &jac, &(b.c_n_b * half), &(b.c_n_b_vx * half))
            + b.lag.correction(odo);
        let r = measurement_variances(&self.cfg.noise, b.n * self.decimation);
        let mut consider = [false; NX];
        consider[idx::ATT.start + 2] = i < self.heading_hold;
        let (_, outcome) =
            self.kf
                .update_considering(&Vector3::zeros(), &hm, &r, f64::INFINITY, &consider);
        if let Some(imu) = self.imu.as_mut() {
            imu.update(&hm, &r, &consider);
        }
        if outcome.accepted {
            self.updates += 1;
        }
        if let Some((state, value)) = self.kf.first_non_positive() {
            return Err(FilterError::NotPositiveDefinite {
                sample: (i + 1) * self.decimation,
                state,
                value,
            });
        }
        self.block = Block::zero();
        Ok(())
    }

    fn row(&self, t_s: f64, c_b_n: &Dcm<B, N>) -> BoundRow {
        BoundRow {
            t_s,
            sigma: self.kf.sigma(),
            sigma_euler_rad: euler_sigma(&self.kf.p, c_b_n),
        }
    }

    /// 1σ of every error state now.
    pub fn sigma(&self) -> [f64; NX] {
        self.kf.sigma()
    }

    /// With `cfg.imu_errors` on, the posterior and prior 1σ of the 18 IMU
    /// errors of [`crate::consider`] ([`NC`], in its order) when they are
    /// *estimated* states with that prior (the augmented recursion: unlike the
    /// shipped filter, which only considers them); `None` when the prior is off.
    pub fn imu_error_sigma(&self) -> Option<([f64; NC], [f64; NC])> {
        self.imu.as_ref().map(|imu| {
            (
                core::array::from_fn(|k| imu.p_cc[(k, k)].max(0.0).sqrt()),
                imu.prior_sigma,
            )
        })
    }

    /// Intervals pushed so far.
    pub fn pushed(&self) -> usize {
        self.pushed
    }

    /// The final covariance and the history. A last history row is added at
    /// the end of the drive unless one falls there already.
    pub fn finish(mut self) -> BoundResult {
        let c_b_n = self.prev.c_b_n;
        let t = self.pushed as f64 * self.h_s;
        if self.history_every > 0 && self.history.last().is_none_or(|r| r.t_s < t) {
            let row = self.row(t, &c_b_n);
            self.history.push(row);
        }
        BoundResult {
            covariance: self.kf.p,
            sigma_euler_rad: euler_sigma(&self.kf.p, &c_b_n),
            history: self.history,
            updates: self.updates,
        }
    }
}

/// 1σ of pitch, roll, heading from the attitude block of `p` at `c_b_n`.
fn euler_sigma(p: &Covariance, c_b_n: &Dcm<B, N>) -> [f64; 3] {
    let pa: Matrix3<f64> = p
        .fixed_view::<3, 3>(idx::ATT.start, idx::ATT.start)
        .into_owned();
    let j = euler_jacobian(c_b_n);
    let pe = j * pa * j.transpose();
    core::array::from_fn(|i| pe[(i, i)].max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::{MountingAngles, NavAttitude};

    use crate::config::{OdometerPrior, StartMode};
    use odoins_odometer::SensorNoise;

    fn cfg() -> AlignConfig {
        let noise = SensorNoise {
            gyro_arw_rad_per_sqrt_s: 3e-7,
            accel_vrw_mps_per_sqrt_s: 1e-4,
            odo_speed_sigma_mps: 0.01,
            nhc_sigma_mps: 1e-3,
            gyro_bias_sigma_radps: 1e-7,
            accel_bias_sigma_mps2: 1e-3,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        };
        let prior = OdometerPrior {
            lever_arm_b_m: [0.0; 3],
            lever_arm_sigma_m: 1.0,
            k_sigma: 1e-3,
            alpha_sigma_rad: 1e-3,
            alpha_y_rad: 0.0,
            velocity_sigma_mps: 0.1,
        };
        AlignConfig::new(
            Geodetic::from_degrees(45.75, 126.63, 150.0),
            noise,
            prior,
            StartMode::SelfContained {
                coarse_end_index: None,
                sigma_level_rad: 1e-3,
                sigma_heading_rad: 1e-2,
            },
        )
    }

    fn still() -> NominalEpoch {
        NominalEpoch {
            c_b_n: NavAttitude::level_with_heading(0.3).to_dcm(),
            v_n: Vec3::zeros(),
            pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
            omega_nb_b: Vec3::zeros(),
        }
    }

    fn odo() -> OdometerModel {
        OdometerModel {
            k: 1.0,
            mounting: MountingAngles::ZERO,
            lever_arm_b: Vec3::zeros(),
        }
    }

    /// At a standstill the odometer parameters are not observable (every
    /// column of `H` that carries them is proportional to the speed), so
    /// their σ stays at the prior, while the tilt falls to the accelerometer
    /// bias floor.
    #[test]
    fn standstill_keeps_the_odometer_priors_and_levels() {
        let c = cfg();
        let dt = SampleInterval::from_hz(100.0).expect("positive");
        let mut b = CovarianceBound::new(&c, &odo(), dt, 5, &still()).expect("valid");
        let f_n = Vector3::new(0.0, 0.0, 9.8);
        for _ in 0..(60 * 20) {
            b.push(&still(), &f_n).expect("positive definite");
        }
        let r = b.finish();
        let s = r.sigma();
        assert!((s[idx::K] / 1e-3 - 1.0).abs() < 1e-9, "{}", s[idx::K]);
        assert!((s[idx::AX] / 1e-3 - 1.0).abs() < 1e-9, "{}", s[idx::AX]);
        // Levelled to what a standstill can give: tilt and horizontal
        // accelerometer bias are inseparable, σ_tilt → σ_ba / g.
        let floor = 1e-3 / 9.8;
        assert!(s[0] < 1.01 * floor && s[1] < 1.01 * floor, "{s:?}");
        assert_eq!(r.updates, 600);
        assert_eq!(r.history.len(), 61);
        assert_eq!(r.history[60].t_s, 60.0);
    }

    #[test]
    fn decimation_must_divide_the_update_interval() {
        let dt = SampleInterval::from_hz(100.0).expect("positive");
        for d in [0, 3, 20] {
            assert!(CovarianceBound::new(&cfg(), &odo(), dt, d, &still()).is_err());
        }
    }
}
