//! GNSS velocity aiding of the fine alignment ([`GnssAiding`], hooked into
//! [`crate::FineAligner`] with [`crate::FineAligner::with_gnss`]).
//!
//! ## Measurement
//! A fix gives the antenna's horizontal velocity over the ground from its speed
//! `s` and course over ground `χ` (clockwise from north):
//! `v_E = s sin χ`, `v_N = s cos χ`, with covariance
//! `R = Rot(χ) diag(σ_s², (s σ_χ)²) Rot(χ)ᵀ` (along-track, cross-track).
//! The predicted antenna velocity is
//! `v̂_ant^n = ṽ^n + C̃_b^n (ω̂_nb^b × l_ant^b)` (IMU velocity plus the lever-arm
//! term, `ω̂_nb^b` the bias-corrected body rate over the navigation frame), and
//! the innovation `z = v̂_ant − v_GNSS` (prediction − measurement, as in
//! [`crate::fine`]) has, with the filter's error convention
//! (estimate − truth, `C̃ = (I − [φ×]) C`, `ω̂ = ω − δb_g`),
//!
//! `z = δv^n + [(C_b^n (ω_nb^b × l))×] φ + C_b^n [l×] δb_g + noise`
//!
//! (rows East and North; a vertical fix, e.g. from the heights of two fixes
//! a second apart, [`GnssVelocityFix::vertical`], uses the Up row alone and
//! its own χ²(1) gate). A test checks this Jacobian against finite
//! differences of the prediction. With the odometer (velocity in the body
//! frame) this makes the heading observable: the two velocities differ by the
//! rotation `C_b^n`.
//!
//! Why the Cartesian velocity and not speed and course as two rows: a
//! receiver derives both from its Doppler velocity, whose errors are
//! Cartesian and Gaussian, and `s (sin χ, cos χ)` gives that velocity back
//! exactly, so the ellipse `R` is the right one (to its rotation by the
//! measured course, which matters only when the course σ is far wider than
//! the speed's, unlike a receiver's, whose course σ is `σ_v / s`). Polar rows
//! (`ŝ − s`, `χ̂ − χ`, measured for issue 13) are exact only for independent
//! speed and course errors, as the simulator drew them then: against those,
//! with a course σ of 15° at every speed, they took the rejected fixes on
//! `scenarios/mems_gnss.toml` from 24 % to 0.1–1.6 % and the heading from
//! 26σ to within 3.2σ; the simulator now draws the error on the velocity
//! (`odoins_sim`'s `GnssConfig::course_sigma_deg`), for which this update is
//! the exact one.
//!
//! ## Timing
//! A fix is taken at the IMU epoch nearest its time (at most half a sample
//! away: 4.8 ms at 104 Hz, 1.3 cm/s at 2.7 m/s²); its prediction is kept and
//! the update is applied at the next odometer update epoch (≤ one update
//! interval later), after the odometer update, with the velocity correction
//! that update fed back subtracted from the kept prediction. Over that
//! interval (0.1 s) the error state itself moves by `f × φ T`, far below the
//! GNSS velocity noise.
//!
//! ## Not done
//! Position is not an EKF state (see [`crate::ekf`]), so GNSS positions are
//! not used as measurements; the pipeline uses the first fix's position as
//! the location (gravity, Earth rate), and a receiver without speed and course
//! gives velocities from position differences (a [`GnssVelocityFix`] like any
//! other). Fixes below [`MIN_COURSE_SPEED_MPS`]
//! are skipped: their course is noise.

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};
use odoins_attitude::skew;
use odoins_strapdown::{NavState, Strapdown};
use serde::{Deserialize, Serialize};

use crate::ekf::{Covariance, ErrorStateKf, NX, Params, StateVector, apply_feedback, idx};
use crate::error::FilterError;
use crate::reset::carry_over_velocity_feedback;

/// Speed (m/s) below which a fix's course over ground is not used.
pub const MIN_COURSE_SPEED_MPS: f64 = 2.0;
/// χ²(2) 99.9 % quantile: the gate of a horizontal GNSS velocity update.
pub const CHI2_2_999: f64 = 13.816;
/// χ²(1) 99.9 % quantile: the gate of a vertical one.
pub const CHI2_1_999: f64 = 10.828;

/// One GNSS velocity measurement on the drive's time axis: horizontal (from
/// speed and course) or vertical (from height differences,
/// [`GnssVelocityFix::vertical`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GnssVelocityFix {
    /// Time (s from the drive's start, the IMU epochs' axis).
    pub t_s: f64,
    /// Antenna velocity East, North (m/s).
    pub v_en_mps: [f64; 2],
    /// Its covariance (m²/s²), row-major.
    pub cov_en_m2ps2: [[f64; 2]; 2],
    /// Vertical velocity (m/s) and its 1σ instead of the horizontal one
    /// (then `v_en_mps` and `cov_en_m2ps2` are not used).
    #[serde(default)]
    pub v_u_mps: Option<(f64, f64)>,
}

impl GnssVelocityFix {
    /// From speed over ground (m/s) and course over ground (rad, clockwise
    /// from north) with their 1σ: along-track σ `sigma_speed_mps`,
    /// cross-track `speed · sigma_course_rad` (see the module doc).
    pub fn from_speed_course(
        t_s: f64,
        speed_mps: f64,
        course_rad: f64,
        sigma_speed_mps: f64,
        sigma_course_rad: f64,
    ) -> Self {
        let (s, c) = course_rad.sin_cos();
        // Along-track unit (E, N) = (sin χ, cos χ); cross-track (cos χ, −sin χ).
        let a = sigma_speed_mps.powi(2);
        let x = (speed_mps * sigma_course_rad).powi(2);
        Self {
            t_s,
            v_en_mps: [speed_mps * s, speed_mps * c],
            cov_en_m2ps2: [
                [a * s * s + x * c * c, (a - x) * s * c],
                [(a - x) * s * c, a * c * c + x * s * s],
            ],
            v_u_mps: None,
        }
    }

    /// A vertical velocity (m/s, up) with its 1σ, e.g. the height difference of
    /// two fixes over their time difference, dated at their mid-time (the mean
    /// velocity over an interval equals the velocity at its middle up to
    /// `T² v⃛/24`).
    pub fn vertical(t_s: f64, v_u_mps: f64, sigma_mps: f64) -> Self {
        Self {
            t_s,
            v_en_mps: [0.0; 2],
            cov_en_m2ps2: [[1.0, 0.0], [0.0, 1.0]],
            v_u_mps: Some((v_u_mps, sigma_mps)),
        }
    }
}

/// The predicted antenna velocity ENU (m/s): `v^n + C_b^n (ω_nb^b × l^b)`.
pub fn antenna_velocity_n(
    c_b_n: &Matrix3<f64>,
    v_n: &Vector3<f64>,
    omega_nb_b: &Vector3<f64>,
    lever_arm_b_m: &Vector3<f64>,
) -> Vector3<f64> {
    v_n + c_b_n * omega_nb_b.cross(lever_arm_b_m)
}

/// `∂z/∂δx` of the antenna velocity (rows East, North, Up; see the module doc).
pub fn velocity_jacobian(
    c_b_n: &Matrix3<f64>,
    omega_nb_b: &Vector3<f64>,
    lever_arm_b_m: &Vector3<f64>,
) -> SMatrix<f64, 3, NX> {
    let mut h = SMatrix::<f64, 3, NX>::zeros();
    let arm_n = c_b_n * omega_nb_b.cross(lever_arm_b_m);
    let att = skew(&arm_n);
    let bg = c_b_n * skew(lever_arm_b_m);
    for r in 0..3 {
        h[(r, idx::VEL.start + r)] = 1.0;
        for c in 0..3 {
            h[(r, idx::ATT.start + c)] = att[(r, c)];
            h[(r, idx::BG.start + c)] = bg[(r, c)];
        }
    }
    h
}

/// Running statistics of the GNSS updates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GnssStats {
    /// Fixes in the drive's time span, fast enough for a course.
    pub used: usize,
    /// Updates applied.
    pub accepted: usize,
    /// Updates rejected by the χ²(2) gate.
    pub rejected: usize,
    /// Mean NIS of the accepted horizontal updates (≈ 2 when consistent).
    pub mean_nis: f64,
    /// Of `used`, the vertical fixes ([`GnssVelocityFix::vertical`]).
    #[serde(default)]
    pub vertical_used: usize,
    /// Of `rejected`, the vertical ones.
    #[serde(default)]
    pub vertical_rejected: usize,
    /// Mean NIS of the accepted vertical updates (≈ 1 when consistent).
    #[serde(default)]
    pub vertical_mean_nis: f64,
}

/// A fix taken at an epoch, waiting for the next update epoch.
#[derive(Debug, Clone, Copy)]
struct Pending {
    fix: GnssVelocityFix,
    predicted_n: Vector3<f64>,
    h: SMatrix<f64, 3, NX>,
}

/// The GNSS velocity aiding of one [`crate::FineAligner`].
#[derive(Debug, Clone)]
pub struct GnssAiding {
    fixes: Vec<GnssVelocityFix>,
    next: usize,
    pending: Vec<Pending>,
    lever_arm_b_m: Vector3<f64>,
    gate: f64,
    stats: GnssStats,
    nis_sum: f64,
    vertical_nis_sum: f64,
    vertical_accepted: usize,
}

impl GnssAiding {
    /// The aiding from fixes in time order (at least one; finite, covariance
    /// positive definite) and the antenna lever arm in the body frame (m).
    pub fn new(fixes: Vec<GnssVelocityFix>, lever_arm_b_m: [f64; 3]) -> Result<Self, FilterError> {
        let bad = |reason: &'static str| FilterError::Gnss { reason };
        if fixes.is_empty() {
            return Err(bad("no GNSS fix fast enough for a course over ground"));
        }
        for f in &fixes {
            let c = f.cov_en_m2ps2;
            let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
            let finite = f.t_s.is_finite()
                && f.v_en_mps.iter().all(|v| v.is_finite())
                && c.iter().flatten().all(|v| v.is_finite());
            let vertical_ok = f
                .v_u_mps
                .is_none_or(|(v, s)| v.is_finite() && s.is_finite() && s > 0.0);
            if !finite || !vertical_ok || c[0][0] <= 0.0 || det <= 0.0 {
                return Err(bad(
                    "a GNSS fix is not finite or its covariance is not positive definite",
                ));
            }
        }
        // (Times are finite here.)
        if fixes.windows(2).any(|w| w[1].t_s < w[0].t_s) {
            return Err(bad("GNSS fixes are not in increasing time order"));
        }
        if !lever_arm_b_m.iter().all(|v| v.is_finite()) {
            return Err(bad("the GNSS antenna lever arm is not finite"));
        }
        Ok(Self {
            fixes,
            next: 0,
            pending: Vec::new(),
            lever_arm_b_m: Vector3::from(lever_arm_b_m),
            gate: CHI2_2_999,
            stats: GnssStats::default(),
            nis_sum: 0.0,
            vertical_nis_sum: 0.0,
            vertical_accepted: 0,
        })
    }

    /// The statistics so far.
    pub fn stats(&self) -> GnssStats {
        let mut s = self.stats;
        let v_acc = self.vertical_accepted;
        let h_acc = s.accepted.saturating_sub(v_acc);
        s.mean_nis = if h_acc > 0 {
            self.nis_sum / h_acc as f64
        } else {
            0.0
        };
        s.vertical_mean_nis = if v_acc > 0 {
            self.vertical_nis_sum / v_acc as f64
        } else {
            0.0
        };
        s
    }

    /// After the mechanization step to epoch `t_s` (sample interval `h_s`):
    /// keep the prediction of every fix whose time is nearest this epoch.
    pub(crate) fn at_epoch(&mut self, t_s: f64, h_s: f64, s: &NavState, omega_nb_b: &Vector3<f64>) {
        while let Some(f) = self.fixes.get(self.next) {
            if f.t_s > t_s + 0.5 * h_s {
                break;
            }
            self.next += 1;
            // Fixes before the first epoch have no INS state to compare with.
            if f.t_s < t_s - 0.5 * h_s {
                continue;
            }
            let c = *s.c_b_n.as_matrix();
            let v = antenna_velocity_n(&c, s.v_n.as_vector(), omega_nb_b, &self.lever_arm_b_m);
            self.pending.push(Pending {
                fix: *f,
                predicted_n: v,
                h: velocity_jacobian(&c, omega_nb_b, &self.lever_arm_b_m),
            });
            self.stats.used += 1;
            if f.v_u_mps.is_some() {
                self.stats.vertical_used += 1;
            }
        }
    }

    /// At an update epoch, after the odometer update whose feedback moved the
    /// velocity by `−dv_fed_back_n` (zero when rejected): the kept fixes'
    /// updates, each fed back. Returns whether anything was fed back.
    pub(crate) fn update(
        &mut self,
        kf: &mut ErrorStateKf,
        nav: &mut Strapdown,
        p: &mut Params,
        dv_fed_back_n: &Vector3<f64>,
    ) -> bool {
        let mut fed = *dv_fed_back_n;
        let mut any = false;
        for q in core::mem::take(&mut self.pending) {
            let pred = q.predicted_n - fed;
            let result = match q.fix.v_u_mps {
                None => {
                    let m = Vector2::new(q.fix.v_en_mps[0], q.fix.v_en_mps[1]);
                    let z = Vector2::new(pred[0], pred[1]) - m;
                    let c = q.fix.cov_en_m2ps2;
                    let r = Matrix2::new(c[0][0], c[0][1], c[1][0], c[1][1]);
                    let h: SMatrix<f64, 2, NX> = q.h.fixed_rows::<2>(0).into_owned();
                    update_rows(&mut kf.p, &z, &h, &r, self.gate)
                }
                Some((v_u, sigma)) => {
                    let z = SMatrix::<f64, 1, 1>::new(pred[2] - v_u);
                    let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                    let h: SMatrix<f64, 1, NX> = q.h.fixed_rows::<1>(2).into_owned();
                    update_rows(&mut kf.p, &z, &h, &r, CHI2_1_999)
                }
            };
            let vertical = q.fix.v_u_mps.is_some();
            match result {
                Some((dx, nis)) => {
                    self.stats.accepted += 1;
                    if vertical {
                        self.vertical_nis_sum += nis;
                        self.vertical_accepted += 1;
                    } else {
                        self.nis_sum += nis;
                    }
                    apply_feedback(nav, p, &dx);
                    let dv: Vector3<f64> = dx.fixed_rows::<3>(idx::VEL.start).into_owned();
                    carry_over_velocity_feedback(&mut kf.p, &dv);
                    fed += dv;
                    any = true;
                }
                None => {
                    self.stats.rejected += 1;
                    if vertical {
                        self.stats.vertical_rejected += 1;
                    }
                }
            }
        }
        any
    }
}

/// A Kalman update of `R` rows in Joseph form, `P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ`;
/// `None` (no change) when `S` is not positive definite or the NIS exceeds `gate`.
fn update_rows<const R: usize>(
    p: &mut Covariance,
    z: &SMatrix<f64, R, 1>,
    h: &SMatrix<f64, R, NX>,
    r: &SMatrix<f64, R, R>,
    gate: f64,
) -> Option<(StateVector, f64)> {
    let ph_t: SMatrix<f64, NX, R> = *p * h.transpose();
    let s = h * ph_t + r;
    let s = (s + s.transpose()) * 0.5;
    let chol = s.cholesky()?;
    let nis = z.dot(&chol.solve(z));
    if nis.is_nan() || nis > gate {
        return None;
    }
    let k: SMatrix<f64, NX, R> = ph_t * chol.inverse();
    let dx = k * z;
    let mut i_kh = -k * h;
    for i in 0..NX {
        i_kh[(i, i)] += 1.0;
    }
    let np = i_kh * *p * i_kh.transpose() + k * r * k.transpose();
    *p = (np + np.transpose()) * 0.5;
    Some((dx, nis))
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::NavAttitude;

    /// The Jacobian against central differences of the prediction, with the
    /// filter's error convention: `C̃ = (I − [φ×]) C` (exactly: `exp(−[φ×]) C`),
    /// `ṽ = v + δv`, `ω̂ = ω − δb_g`.
    #[test]
    fn jacobian_matches_finite_differences() {
        let c = *NavAttitude {
            pitch_rad: 0.05,
            roll_rad: -0.03,
            heading_rad: 1.1,
        }
        .to_dcm()
        .as_matrix();
        let v = Vector3::new(12.0, -7.0, 0.3);
        let w = Vector3::new(0.02, -0.05, 0.3);
        let l = Vector3::new(0.4, 1.5, 1.2);
        let predict = |dx: &StateVector| -> Vector3<f64> {
            let phi: Vector3<f64> = dx.fixed_rows::<3>(idx::ATT.start).into_owned();
            let rot = odoins_attitude::dcm::rotation_vector_to_matrix(&(-phi));
            let c_est = rot * c;
            let v_est = v + dx.fixed_rows::<3>(idx::VEL.start);
            let w_est = w - dx.fixed_rows::<3>(idx::BG.start);
            antenna_velocity_n(&c_est, &v_est, &w_est, &l)
        };
        let h = velocity_jacobian(&c, &w, &l);
        let z0 = predict(&StateVector::zeros());
        for j in 0..NX {
            let step = 1e-6;
            let mut dp = StateVector::zeros();
            dp[j] = step;
            let num = (predict(&dp) - predict(&(-dp))) / (2.0 * step);
            for r in 0..3 {
                assert!(
                    (num[r] - h[(r, j)]).abs() < 1e-7,
                    "row {r} column {j}: numeric {} analytic {}",
                    num[r],
                    h[(r, j)]
                );
            }
        }
        assert!(z0.norm() > 0.0);
    }

    #[test]
    fn speed_and_course_give_the_velocity_and_its_rotated_covariance() {
        let f = GnssVelocityFix::from_speed_course(1.0, 10.0, 90f64.to_radians(), 0.1, 0.01);
        assert!((f.v_en_mps[0] - 10.0).abs() < 1e-12 && f.v_en_mps[1].abs() < 1e-9);
        // Heading east: along-track is East, cross-track North (10 m/s × 0.01 rad).
        assert!((f.cov_en_m2ps2[0][0] - 0.01).abs() < 1e-12);
        assert!((f.cov_en_m2ps2[1][1] - 0.01).abs() < 1e-12);
        let g = GnssVelocityFix::from_speed_course(1.0, 10.0, 0.0, 0.1, 0.05);
        assert!((g.cov_en_m2ps2[0][0] - 0.25).abs() < 1e-12, "{g:?}");
        assert!((g.cov_en_m2ps2[1][1] - 0.01).abs() < 1e-12, "{g:?}");
        let late = GnssVelocityFix { t_s: 0.5, ..f };
        let bad = GnssAiding::new(vec![f, late], [0.0; 3]);
        assert!(bad.is_err(), "time going back");
        let v = GnssVelocityFix::vertical(1.0, 0.3, -1.0);
        assert!(GnssAiding::new(vec![v], [0.0; 3]).is_err(), "σ ≤ 0");
        assert!(GnssAiding::new(vec![], [0.0; 3]).is_err());
    }

    #[test]
    fn an_update_pulls_the_velocity_towards_the_fix_and_shrinks_its_variance() {
        let mut p = Covariance::identity();
        let mut h = SMatrix::<f64, 2, NX>::zeros();
        h[(0, idx::VEL.start)] = 1.0;
        h[(1, idx::VEL.start + 1)] = 1.0;
        let r = Matrix2::identity();
        let (dx, nis) =
            update_rows(&mut p, &Vector2::new(1.0, 0.0), &h, &r, CHI2_2_999).expect("ok");
        assert!((dx[idx::VEL.start] - 0.5).abs() < 1e-12);
        assert!((nis - 0.5).abs() < 1e-12);
        assert!((p[(idx::VEL.start, idx::VEL.start)] - 0.5).abs() < 1e-12);
        let big = update_rows(&mut p, &Vector2::new(100.0, 0.0), &h, &r, CHI2_2_999);
        assert!(big.is_none(), "gated");
    }
}
