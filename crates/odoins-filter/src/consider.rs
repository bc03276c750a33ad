//! IMU scale factors and misalignments as Schmidt *consider* parameters.
//!
//! A navigation-grade IMU's scale-factor and axis-misalignment errors (a few
//! ppm, a few arcseconds) are not worth estimating over one drive, but they
//! are not zero either: 10″ of accelerometer misalignment is a 48 µg
//! horizontal error at 1 g, i.e. 0.16′ of tilt, ten times the level σ a
//! filter that ignores it reports. Here they are *consider* parameters `c`:
//! never estimated or fed back (their estimate stays 0), but their prior
//! uncertainty is carried into the covariance of the 18 filter states
//! through the cross-covariance `P_xc` (18 × [`NC`]) and the constant
//! `P_cc = diag(σ_c²)` (Schmidt–Kalman). `idx::N` stays 18.
//!
//! ## Parameters ([`NC`] = 18, in this order)
//! `c = [s_g (3), m_g (6), s_a (3), m_a (6)]`: the gyro and accelerometer
//! scale factors per axis and their six misalignments ordered
//! `[xy, xz, yx, yz, zx, zy]` (element `ij`: sensitivity of sensor axis `i`
//! to body axis `j`), the same layout as the simulator's `I + S`. All six
//! misalignments per sensor, not just a rotation: a sensor triad's axes are
//! non-orthogonal in general (`S` is not antisymmetric), and the cost
//! (an 18 × 18 block more per update) is small.
//!
//! ## Dynamics
//! The sensors read `(I + S_g) ω_ib^b` and `(I + S_a) f^b`, so the
//! mechanization's rate is off by `S_g ω` and its specific force by `S_a f`
//! (reading − truth). With the error convention of [`crate::ekf`] (a gyro
//! bias error `δb_g` makes the rate short by `δb_g` and enters
//! `φ̇ = … + C_b^n δb_g`; an accelerometer bias error enters `δv̇ = … − C_b^n δb_a`):
//!
//! `φ̇ = … − C_b^n S_g ω_ib^b`, `δv̇ = … + C_b^n S_a f^b`,
//!
//! i.e. `F_c = ∂(φ̇, δv̇)/∂c` with columns `−C_b^n e_i ω_j` (gyro `ij`) and
//! `+C_b^n e_i f_j` (accelerometer `ij`; `i = j` for the scale factors),
//! `ω`, `f` the interval means ([`f_c`]; checked against finite differences
//! of the mechanization in this module's tests).
//!
//! ## Covariance
//! Over a step `T` with the filter's `Φ` and `Γ = (I T + F T²/2) F_c`:
//!
//! `P_xx ← Φ P_xx Φᵀ + Q + Φ P_xc Γᵀ + Γ P_cx Φᵀ + Γ P_cc Γᵀ`,
//! `P_xc ← Φ P_xc + Γ P_cc`;
//!
//! the odometer and non-holonomic measurements do not depend on `c`, so an
//! update is the filter's own (with `S` from the `P_xx` that already holds
//! the consider terms) and `P_xc ← (I − K H) P_xc` for the gain `K` applied,
//! optimal or not (heading hold). The velocity carry-over of
//! [`crate::reset`] (`P ← G P Gᵀ`) and a recovery's inflation (`P ← D P D`)
//! act on the `x` rows: `P_xc ← G P_xc`, `P_xc ← D P_xc`.
//!
//! Limits: GNSS updates ([`crate::gnss`]) do not carry `P_xc` (their gain is
//! internal there), nor do the smoother's epoch records; with either, the
//! consider terms are those up to the last odometer update.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::skew;
use serde::{Deserialize, Serialize};

use crate::ekf::{Covariance, ErrorStateKf, Gain, LinearisationPoint, MeasurementMatrix, NX, idx};

/// Number of consider parameters.
pub const NC: usize = 18;
/// Gyro scale factors x, y, z (dimensionless).
pub const GYRO_SCALE: core::ops::Range<usize> = 0..3;
/// Gyro misalignments `[xy, xz, yx, yz, zx, zy]` (rad).
pub const GYRO_MISALIGNMENT: core::ops::Range<usize> = 3..9;
/// Accelerometer scale factors x, y, z (dimensionless).
pub const ACCEL_SCALE: core::ops::Range<usize> = 9..12;
/// Accelerometer misalignments, as the gyro's (rad).
pub const ACCEL_MISALIGNMENT: core::ops::Range<usize> = 12..18;
/// The `(i, j)` (sensor axis, body axis) of misalignment `k` of a triad.
pub const MISALIGNMENT_AXES: [(usize, usize); 6] = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];

/// Cross-covariance block.
pub type CrossCovariance = SMatrix<f64, NX, NC>;

/// Prior 1σ of the IMU errors carried as consider parameters (the same σ
/// for every axis of a kind); all zero ([`ImuErrorPrior::OFF`]) = none.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ImuErrorPrior {
    /// Gyro scale factor 1σ (dimensionless; 1e-5 = 10 ppm).
    pub gyro_scale_sigma: f64,
    /// Accelerometer scale factor 1σ (dimensionless).
    pub accel_scale_sigma: f64,
    /// Gyro axis misalignment 1σ (rad).
    pub gyro_misalignment_sigma_rad: f64,
    /// Accelerometer axis misalignment 1σ (rad).
    pub accel_misalignment_sigma_rad: f64,
}

impl ImuErrorPrior {
    /// No consider parameters (the default: a navigation-grade IMU as the paper's).
    pub const OFF: Self = Self {
        gyro_scale_sigma: 0.0,
        accel_scale_sigma: 0.0,
        gyro_misalignment_sigma_rad: 0.0,
        accel_misalignment_sigma_rad: 0.0,
    };

    /// Whether every σ is zero (the filter then carries no consider block).
    pub fn is_off(&self) -> bool {
        self.gyro_scale_sigma == 0.0
            && self.accel_scale_sigma == 0.0
            && self.gyro_misalignment_sigma_rad == 0.0
            && self.accel_misalignment_sigma_rad == 0.0
    }

    /// The named σ and their values, for validation.
    pub fn fields(&self) -> [(&'static str, f64); 4] {
        [
            ("imu_errors.gyro_scale_sigma", self.gyro_scale_sigma),
            ("imu_errors.accel_scale_sigma", self.accel_scale_sigma),
            (
                "imu_errors.gyro_misalignment_sigma_rad",
                self.gyro_misalignment_sigma_rad,
            ),
            (
                "imu_errors.accel_misalignment_sigma_rad",
                self.accel_misalignment_sigma_rad,
            ),
        ]
    }

    /// `diag(P_cc)`.
    pub fn variances(&self) -> [f64; NC] {
        core::array::from_fn(|k| {
            let s = if GYRO_SCALE.contains(&k) {
                self.gyro_scale_sigma
            } else if GYRO_MISALIGNMENT.contains(&k) {
                self.gyro_misalignment_sigma_rad
            } else if ACCEL_SCALE.contains(&k) {
                self.accel_scale_sigma
            } else {
                self.accel_misalignment_sigma_rad
            };
            s * s
        })
    }
}

/// `Φ = I + F T + (F T)²/2` and `Γ = (I + F T/2) F_c T` of the augmented
/// `[x c]` recursion over `t_s` (`ċ = 0`): shared by the consider states here
/// and by the bound's estimated IMU errors (`crate::bound`).
pub(crate) fn transition(
    lin: &LinearisationPoint,
    omega_ib_b: &Vector3<f64>,
    t_s: f64,
) -> (Covariance, CrossCovariance) {
    let ft = crate::ekf::f_matrix(lin) * t_s;
    let mut phi = ft * ft * 0.5 + ft;
    let mut half = ft * 0.5;
    for i in 0..NX {
        phi[(i, i)] += 1.0;
        half[(i, i)] += 1.0;
    }
    let gamma: CrossCovariance =
        half * f_c(lin.nav.c_b_n.as_matrix(), omega_ib_b, lin.f_b.as_vector()) * t_s;
    (phi, gamma)
}

/// The cross terms of the augmented prediction, after `P_xx ← Φ P_xx Φᵀ + Q`:
/// `P_xx += Φ P_xc Γᵀ + Γ P_cx Φᵀ + Γ P_cc Γᵀ` (symmetrised) and
/// `P_xc ← Φ P_xc + Γ P_cc`, with `gamma_pcc = Γ P_cc` given by the caller
/// (diagonal `P_cc` for consider states, full for estimated ones).
pub(crate) fn add_cross_terms(
    p_xx: &mut Covariance,
    p_xc: &mut CrossCovariance,
    phi: &Covariance,
    gamma: &CrossCovariance,
    gamma_pcc: &CrossCovariance,
) {
    let phi_pxc: CrossCovariance = phi * *p_xc;
    let cross: Covariance = phi_pxc * gamma.transpose();
    let add: Covariance = cross + cross.transpose() + gamma_pcc * gamma.transpose();
    let p = *p_xx + add;
    *p_xx = (p + p.transpose()) * 0.5;
    *p_xc = phi_pxc + gamma_pcc;
}

/// `F_c = ∂(φ̇, δv̇)/∂c` (rows of the 18 filter states; only attitude and
/// velocity are non-zero) at attitude `C_b^n` with body rate `ω_ib^b` and
/// specific force `f^b` (see the module doc for the signs).
pub fn f_c(c_b_n: &Matrix3<f64>, omega_ib_b: &Vector3<f64>, f_b: &Vector3<f64>) -> CrossCovariance {
    let mut out = CrossCovariance::zeros();
    let mut column = |k: usize, rows: usize, sign: f64, i: usize, j: usize, x: &Vector3<f64>| {
        let col = c_b_n.column(i) * (sign * x[j]);
        out.fixed_view_mut::<3, 1>(rows, k).copy_from(&col);
    };
    for a in 0..3 {
        column(GYRO_SCALE.start + a, idx::ATT.start, -1.0, a, a, omega_ib_b);
        column(ACCEL_SCALE.start + a, idx::VEL.start, 1.0, a, a, f_b);
    }
    for (m, &(i, j)) in MISALIGNMENT_AXES.iter().enumerate() {
        column(
            GYRO_MISALIGNMENT.start + m,
            idx::ATT.start,
            -1.0,
            i,
            j,
            omega_ib_b,
        );
        column(ACCEL_MISALIGNMENT.start + m, idx::VEL.start, 1.0, i, j, f_b);
    }
    out
}

/// The consider block of a filter: `P_xc` and the constant `diag(P_cc)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsiderStates {
    /// Cross-covariance of the filter states and the consider parameters.
    pub p_xc: CrossCovariance,
    /// `diag(P_cc)` (constant).
    pub p_cc: [f64; NC],
}

impl ConsiderStates {
    /// Uncorrelated with the filter states at the start; `None` when the prior is off.
    pub fn new(prior: &ImuErrorPrior) -> Option<Self> {
        (!prior.is_off()).then(|| Self {
            p_xc: CrossCovariance::zeros(),
            p_cc: prior.variances(),
        })
    }

    /// The consider terms of a covariance prediction over `t_s`, to call
    /// right after [`ErrorStateKf::predict`] with the same `lin` (which has
    /// already formed `Φ P_xx Φᵀ + Q`): adds `Φ P_xc Γᵀ + Γ P_cx Φᵀ + Γ P_cc Γᵀ`
    /// to `P_xx` and sets `P_xc ← Φ P_xc + Γ P_cc`. `omega_ib_b` is the
    /// interval's mean body rate (`lin.f_b` its specific force).
    pub fn predict(
        &mut self,
        kf: &mut ErrorStateKf,
        lin: &LinearisationPoint,
        omega_ib_b: &Vector3<f64>,
        t_s: f64,
    ) {
        let (phi, gamma) = transition(lin, omega_ib_b, t_s);
        let gamma_pcc = CrossCovariance::from_fn(|i, k| gamma[(i, k)] * self.p_cc[k]);
        add_cross_terms(&mut kf.p, &mut self.p_xc, &phi, &gamma, &gamma_pcc);
    }

    /// After an update with gain `k` and matrix `h`: `P_xc ← (I − K H) P_xc`.
    pub fn update(&mut self, k: &Gain, h: &MeasurementMatrix) {
        let hp: SMatrix<f64, 3, NC> = h * self.p_xc;
        self.p_xc -= k * hp;
    }

    /// After [`crate::reset::carry_over_velocity_feedback`] with the same
    /// `dv_n_mps`: `P_xc ← G P_xc` (`G = I − [δv̂×]` in the (velocity, attitude) block).
    pub fn carry_over_velocity_feedback(&mut self, dv_n_mps: &Vector3<f64>) {
        let a: Matrix3<f64> = -skew(dv_n_mps);
        let ap: SMatrix<f64, 3, NC> = a * self.p_xc.fixed_view::<3, NC>(idx::ATT.start, 0);
        let mut rows = self.p_xc.fixed_view_mut::<3, NC>(idx::VEL.start, 0);
        rows += ap;
    }

    /// After a row/column scaling of `P_xx` (a recovery's inflation
    /// `P ← D P D`, see [`ErrorStateKf::inflate_navigation`]): the same `D`
    /// on the rows of `P_xc`, from the diagonals before and after.
    pub fn rescale(&mut self, diag_before: &[f64; NX], p_after: &Covariance) {
        for (i, &before) in diag_before.iter().enumerate() {
            if before > 0.0 {
                let d = (p_after[(i, i)] / before).sqrt();
                if d != 1.0 {
                    self.p_xc.row_mut(i).scale_mut(d);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::frame::B;
    use odoins_attitude::{NavAttitude, Vec3};
    use odoins_strapdown::{
        Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval, Strapdown,
    };

    fn start() -> NavState {
        NavState {
            c_b_n: NavAttitude {
                pitch_rad: 0.04,
                roll_rad: -0.02,
                heading_rad: 1.1,
            }
            .to_dcm(),
            v_n: Vec3::new(3.0, 4.0, 0.1),
            pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
        }
    }

    /// The attitude and velocity error (estimate − truth) after `steps`
    /// samples of the mechanization fed `(I + S_g) ω` and `(I + S_a) f`
    /// against one fed `ω` and `f`.
    fn error_after(
        s_g: &Matrix3<f64>,
        s_a: &Matrix3<f64>,
        omega: &Vector3<f64>,
        f: &Vector3<f64>,
        steps: usize,
    ) -> [f64; 6] {
        let dt = SampleInterval::from_hz(100.0).expect("rate");
        let mut truth = Strapdown::new(start(), dt, MechanizationConfig::full());
        let mut est = truth.clone();
        let read = |m: &Matrix3<f64>, x: &Vector3<f64>| Vec3::<B>::from_vector(m * x);
        let i3 = Matrix3::identity();
        for _ in 0..steps {
            truth.step(&ImuIncrement::from_rates(
                read(&i3, omega),
                read(&i3, f),
                dt,
            ));
            est.step(&ImuIncrement::from_rates(
                read(&(i3 + s_g), omega),
                read(&(i3 + s_a), f),
                dt,
            ));
        }
        // C̃ = (I − [φ×]) C  ⇒  [φ×] = I − C̃ Cᵀ.
        let e = Matrix3::identity()
            - est.state().c_b_n.as_matrix() * truth.state().c_b_n.as_matrix().transpose();
        let phi = Vector3::new(
            e[(2, 1)] - e[(1, 2)],
            e[(0, 2)] - e[(2, 0)],
            e[(1, 0)] - e[(0, 1)],
        ) * 0.5;
        let dv = est.state().v_n.as_vector() - truth.state().v_n.as_vector();
        [phi[0], phi[1], phi[2], dv[0], dv[1], dv[2]]
    }

    #[test]
    fn f_c_matches_finite_differences_of_the_mechanization() {
        // A turning, accelerating body: every column is exercised.
        let omega = Vector3::new(0.03, -0.02, 0.05);
        let f = Vector3::new(0.8, -0.5, 9.8);
        let steps = 10;
        let t = steps as f64 * 0.01;
        // The prediction to compare with is the one the filter uses,
        // `Γ c = (I T + F T²/2) F_c c`: over T the attitude error feeds the
        // velocity error through `f × φ` (F), which at 1 g is as large as
        // the direct term, so `F_c T c` alone would not do.
        let lin = LinearisationPoint {
            nav: start(),
            f_b: Vec3::from_vector(f),
        };
        let mut half = crate::ekf::f_matrix(&lin) * (0.5 * t * t);
        for i in 0..NX {
            half[(i, i)] += t;
        }
        let fc = f_c(start().c_b_n.as_matrix(), &omega, &f);
        let gamma = half * fc;
        let eps = 1e-4;
        for k in 0..NC {
            let (mut s_g, mut s_a) = (Matrix3::zeros(), Matrix3::zeros());
            let (i, j) = match k {
                k if GYRO_SCALE.contains(&k) => (k, k),
                k if GYRO_MISALIGNMENT.contains(&k) => MISALIGNMENT_AXES[k - 3],
                k if ACCEL_SCALE.contains(&k) => (k - 9, k - 9),
                k => MISALIGNMENT_AXES[k - 12],
            };
            if k < 9 {
                s_g[(i, j)] = eps;
            } else {
                s_a[(i, j)] = eps;
            }
            let got = error_after(&s_g, &s_a, &omega, &f, steps);
            let col = gamma.column(k);
            let want: [f64; 6] = core::array::from_fn(|r| col[r] * eps);
            let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(scale > 0.0, "column {k} is zero");
            for r in 0..6 {
                // Left out: O(T³) terms and the body's rotation within T
                // (|ω| T = 0.6 %, F_c is taken at the start): 2 % of the column.
                assert!(
                    (got[r] - want[r]).abs() < 0.02 * scale,
                    "column {k} row {r}: mechanization {:e}, F_c T c {:e}",
                    got[r],
                    want[r]
                );
            }
        }
        // Nothing outside the attitude and velocity rows.
        assert_eq!(fc.rows(6, NX - 6).abs().max(), 0.0);
    }

    #[test]
    fn predict_equals_the_augmented_covariance_propagation() {
        use crate::ekf::ProcessNoise;
        let lin = LinearisationPoint {
            nav: start(),
            f_b: Vec3::new(0.4, 1.1, 9.7),
        };
        let omega = Vector3::new(0.01, 0.02, -0.3);
        let q = ProcessNoise {
            att: 1e-12,
            vel: 1e-8,
            gyro_bias: 0.0,
            accel_bias: 0.0,
        };
        let m = Covariance::from_fn(|i, j| ((i * 7 + j * 13) % 11) as f64 * 0.01 - 0.05);
        let mut kf = ErrorStateKf::new(m * m.transpose() + Covariance::identity() * 1e-3, q);
        let prior = ImuErrorPrior {
            gyro_scale_sigma: 1e-3,
            accel_scale_sigma: 2e-3,
            gyro_misalignment_sigma_rad: 3e-3,
            accel_misalignment_sigma_rad: 4e-3,
        };
        let mut c = ConsiderStates::new(&prior).expect("on");
        c.p_xc = CrossCovariance::from_fn(|i, k| ((i * 3 + k * 5) % 7) as f64 * 1e-6);
        // The augmented system [x; c] with ċ = 0.
        type Aug = SMatrix<f64, { NX + NC }, { NX + NC }>;
        let mut pa = Aug::zeros();
        pa.fixed_view_mut::<NX, NX>(0, 0).copy_from(&kf.p);
        pa.fixed_view_mut::<NX, NC>(0, NX).copy_from(&c.p_xc);
        pa.fixed_view_mut::<NC, NX>(NX, 0)
            .copy_from(&c.p_xc.transpose());
        for k in 0..NC {
            pa[(NX + k, NX + k)] = c.p_cc[k];
        }
        let t = 0.1;
        let mut fa = Aug::zeros();
        fa.fixed_view_mut::<NX, NX>(0, 0)
            .copy_from(&crate::ekf::f_matrix(&lin));
        fa.fixed_view_mut::<NX, NC>(0, NX).copy_from(&f_c(
            lin.nav.c_b_n.as_matrix(),
            &omega,
            lin.f_b.as_vector(),
        ));
        let ft = fa * t;
        let phi = Aug::identity() + ft + ft * ft * 0.5;
        let mut want = phi * pa * phi.transpose();
        for i in 0..3 {
            want[(i, i)] += q.att * t;
            want[(3 + i, 3 + i)] += q.vel * t;
        }
        kf.predict(&lin, t);
        c.predict(&mut kf, &lin, &omega, t);
        let dxx = (kf.p - want.fixed_view::<NX, NX>(0, 0)).abs().max();
        let dxc = (c.p_xc - want.fixed_view::<NX, NC>(0, NX)).abs().max();
        // Γ = (I T + F T²/2) F_c is the augmented Φ's block to second order.
        assert!(dxx < 1e-9 * want.abs().max(), "P_xx off by {dxx:e}");
        assert!(dxc < 1e-9 * want.abs().max(), "P_xc off by {dxc:e}");
    }
}
