//! Linearised error-state model of the mechanization: the continuous-time
//! dynamics matrix `F` of `ẋ = F x` for the 15 error states of the filter.
//!
//! ## Conventions
//! - **Attitude error** `φ` resolved in n, `C̃_b^n = (I − [φ×]) C_b^n`
//!   (exactly: `φ = −log(C̃_b^n C_n^b)`, as [`odoins_attitude::Dcm::attitude_error_phi`];
//!   [`attitude_error_n`] computes the same with full precision for tiny angles).
//! - **Velocity error** `δv^n = ṽ^n − v^n`; **position error**
//!   `δp = p̃ − p = (δL, δλ, δh)` in rad, rad, m.
//! - **Sensor errors**: the gyro measures `ω_ib^b + b_g`, the accelerometer
//!   `f^b + b_a`; the mechanization integrates the measurements, so `b_g`,
//!   `b_a` are the (residual) biases it does not know about. Both are modelled
//!   as constants (zero rows in `F`).
//! - Ordering: [`idx`].
//!
//! ## The blocks (full model, eqs. 1–2)
//! With `ω_in = ω_ie + ω_en`, `f^n = C_b^n f^b`, `W = 2ω_ie + ω_en`:
//! ```text
//! φ̇  = −[ω_in×] φ + ∂ω_en/∂v δv + (∂ω_ie/∂p + ∂ω_en/∂p) δp − C_b^n b_g
//! δv̇ = [f^n×] φ + ([v×] ∂ω_en/∂v − [W×]) δv + ([v×](2 ∂ω_ie/∂p + ∂ω_en/∂p) + ∂g/∂p) δp + C_b^n b_a
//! δṗ = ∂ṗ/∂v δv + ∂ṗ/∂p δp
//! ```
//! For [`DynamicsModel::PaperSimplified`] (eqs. 10–11) the transport rate and
//! Coriolis terms are absent: `φ̇ = −[ω_ie×]φ + ∂ω_ie/∂p δp − C b_g` and
//! `δv̇ = [f^n×]φ + ∂g/∂p δp + C b_a` (position rows unchanged).
//!
//! Every block is checked against a finite-difference linearisation of
//! [`nav_derivative`] (property test over random states in `tests/it/strapdown.rs`
//! and in this crate's unit tests).

use core::ops::Range;

use nalgebra::{Matrix3, SMatrix};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Vec3, skew};

use crate::earth::{
    Geodetic, WGS84_OMEGA_IE_RADPS, earth_rate_n, gravity_n, meridian_radius_m,
    normal_gravity_partials, position_rates, radii_lat_derivatives_m_per_rad, transport_rate_n,
    transverse_radius_m,
};
use crate::mechanization::{DynamicsModel, omega_in_n};
use crate::types::NavState;

/// The attitude error `φ = −log(C̃_b^n C_n^b)` of `estimate` against `truth`
/// (same convention as [`odoins_attitude::Dcm::attitude_error_phi`]), computed
/// as `atan2(‖s‖, c) s/‖s‖` from the antisymmetric part `s` and the trace `c`,
/// so that it keeps full relative precision for tiny angles. (The nalgebra
/// `scaled_axis` behind `attitude_error_phi` takes the angle from
/// `acos((tr − 1)/2)`, which cannot resolve angles below ~1e-8 rad — too coarse
/// for the 0.001″ = 4.8e-9 rad stationary requirement and for finite differences.)
pub fn attitude_error_n(
    estimate: &odoins_attitude::Dcm<B, N>,
    truth: &odoins_attitude::Dcm<B, N>,
) -> Vec3<N> {
    let d = estimate.as_matrix() * truth.as_matrix().transpose();
    let s = odoins_attitude::unskew(&d);
    let sn = s.norm();
    let c = 0.5 * (d.trace() - 1.0);
    let theta = sn.atan2(c);
    let phi_d = if sn > 0.0 { s * (theta / sn) } else { s };
    Vec3::from_vector(-phi_d)
}

/// Index ranges of the error state.
pub mod idx {
    use core::ops::Range;
    /// Attitude error φ (rad, in n).
    pub const ATT: Range<usize> = 0..3;
    /// Velocity error δv^n (m/s).
    pub const VEL: Range<usize> = 3..6;
    /// Position error (δL rad, δλ rad, δh m).
    pub const POS: Range<usize> = 6..9;
    /// Gyro bias b_g (rad/s, body).
    pub const BG: Range<usize> = 9..12;
    /// Accelerometer bias b_a (m/s², body).
    pub const BA: Range<usize> = 12..15;
    /// Number of error states.
    pub const N: usize = 15;
}

/// The continuous-time dynamics of the navigation state for given sensor
/// outputs: the right-hand side of eqs. (1)–(2) (or 10–11) plus the
/// geodetic position kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavRates {
    /// `ω_ib^b` used (rad/s).
    pub omega_ib_b: Vec3<B>,
    /// `ω_in^n` of the model (rad/s): `Ċ_b^n = C_b^n [ω_ib^b×] − [ω_in^n×] C_b^n`.
    pub omega_in_n: Vec3<N>,
    /// `v̇^n` (m/s²).
    pub v_dot_n: Vec3<N>,
    /// `[L̇, λ̇, ḣ]` (rad/s, rad/s, m/s).
    pub pos_dot: [f64; 3],
}

impl NavRates {
    /// `ω_nb^b = ω_ib^b − C_n^b ω_in^n` (eq. 1 with the printed `C_b^n`
    /// corrected to `C_n^b`: ω_in^n must be resolved in b).
    pub fn omega_nb_b(&self, c_b_n: &odoins_attitude::Dcm<B, N>) -> Vec3<B> {
        self.omega_ib_b - c_b_n.transpose() * self.omega_in_n
    }
    /// `Ċ_b^n = C_b^n [ω_nb^b×]` (eq. 1).
    pub fn c_b_n_dot(&self, c_b_n: &odoins_attitude::Dcm<B, N>) -> Matrix3<f64> {
        c_b_n.as_matrix() * skew(self.omega_nb_b(c_b_n).as_vector())
    }
}

/// The continuous-time true dynamics at `state` for the sensed rate
/// `omega_ib_b` and specific force `f_b` (biases already removed or included
/// by the caller): eqs. (1)–(2) for [`DynamicsModel::Full`], (10)–(11) for
/// [`DynamicsModel::PaperSimplified`].
pub fn nav_derivative(
    state: &NavState,
    omega_ib_b: &Vec3<B>,
    f_b: &Vec3<B>,
    model: DynamicsModel,
) -> NavRates {
    let pos = &state.pos;
    let v = state.v_n;
    let f_n = state.c_b_n * *f_b;
    let g = gravity_n(pos);
    let v_dot_n = match model {
        DynamicsModel::Full => {
            let w = earth_rate_n(pos.lat_rad) * 2.0 + transport_rate_n(pos, &v);
            f_n - w.cross(&v) + g
        }
        DynamicsModel::PaperSimplified => f_n + g,
    };
    NavRates {
        omega_ib_b: *omega_ib_b,
        omega_in_n: omega_in_n(pos, &v, model),
        v_dot_n,
        pos_dot: position_rates(pos, &v),
    }
}

/// `∂ω_ie^n/∂(L, λ, h)` (columns).
fn d_omega_ie_d_pos(lat_rad: f64) -> Matrix3<f64> {
    let (s, c) = lat_rad.sin_cos();
    let w = WGS84_OMEGA_IE_RADPS;
    Matrix3::new(0.0, 0.0, 0.0, -w * s, 0.0, 0.0, w * c, 0.0, 0.0)
}

/// `(∂ω_en^n/∂v^n, ∂ω_en^n/∂(L, λ, h))`.
fn d_omega_en(pos: &Geodetic, v: &Vec3<N>) -> (Matrix3<f64>, Matrix3<f64>) {
    let lat = pos.lat_rad;
    let h = pos.height_m;
    let rm = meridian_radius_m(lat) + h;
    let rn = transverse_radius_m(lat) + h;
    let (drm, drn) = radii_lat_derivatives_m_per_rad(lat);
    let t = lat.tan();
    let sec2 = 1.0 + t * t;
    let (ve, vn) = (v.x(), v.y());
    let dv = Matrix3::new(0.0, -1.0 / rm, 0.0, 1.0 / rn, 0.0, 0.0, t / rn, 0.0, 0.0);
    let dp = Matrix3::new(
        vn * drm / (rm * rm),
        0.0,
        vn / (rm * rm),
        -ve * drn / (rn * rn),
        0.0,
        -ve / (rn * rn),
        ve * sec2 / rn - ve * t * drn / (rn * rn),
        0.0,
        -ve * t / (rn * rn),
    );
    (dv, dp)
}

/// `(∂ṗ/∂v^n, ∂ṗ/∂p)` of the position kinematics.
fn d_pos_rates(pos: &Geodetic, v: &Vec3<N>) -> (Matrix3<f64>, Matrix3<f64>) {
    let lat = pos.lat_rad;
    let h = pos.height_m;
    let rm = meridian_radius_m(lat) + h;
    let rn = transverse_radius_m(lat) + h;
    let (drm, drn) = radii_lat_derivatives_m_per_rad(lat);
    let (s, c) = lat.sin_cos();
    let (ve, vn) = (v.x(), v.y());
    let dv = Matrix3::new(0.0, 1.0 / rm, 0.0, 1.0 / (rn * c), 0.0, 0.0, 0.0, 0.0, 1.0);
    // d/dL [vE / (rn cos L)] = vE (rn sin L − drn cos L) / (rn cos L)².
    let dp = Matrix3::new(
        -vn * drm / (rm * rm),
        0.0,
        -vn / (rm * rm),
        ve * (rn * s - drn * c) / (rn * c).powi(2),
        0.0,
        -ve / (rn * rn * c),
        0.0,
        0.0,
        0.0,
    );
    (dv, dp)
}

/// The continuous-time error dynamics matrix `F` (15×15) at `state` for the
/// specific force `f_b` (mean over the interval, e.g. [`crate::Strapdown::f_b`]).
pub fn f_matrix(state: &NavState, f_b: &Vec3<B>, model: DynamicsModel) -> SMatrix<f64, 15, 15> {
    let pos = &state.pos;
    let v = state.v_n;
    let c = *state.c_b_n.as_matrix();
    let f_n = state.c_b_n * *f_b;
    let w_in = omega_in_n(pos, &v, model);
    let d_ie_p = d_omega_ie_d_pos(pos.lat_rad);
    let (d_en_v, d_en_p) = d_omega_en(pos, &v);
    let (dg_dlat, dg_dh) = normal_gravity_partials(pos);
    // g^n = [0, 0, −γ].
    let d_g_p = Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -dg_dlat, 0.0, -dg_dh);
    let (dp_v, dp_p) = d_pos_rates(pos, &v);

    let mut f = SMatrix::<f64, 15, 15>::zeros();
    let mut put = |rows: Range<usize>, cols: Range<usize>, m: &Matrix3<f64>| {
        f.fixed_view_mut::<3, 3>(rows.start, cols.start)
            .copy_from(m);
    };
    put(idx::ATT, idx::ATT, &(-skew(w_in.as_vector())));
    put(idx::ATT, idx::BG, &(-c));
    put(idx::VEL, idx::ATT, &skew(f_n.as_vector()));
    put(idx::VEL, idx::BA, &c);
    put(idx::POS, idx::VEL, &dp_v);
    put(idx::POS, idx::POS, &dp_p);
    match model {
        DynamicsModel::Full => {
            let w = earth_rate_n(pos.lat_rad) * 2.0 + transport_rate_n(pos, &v);
            let sv = skew(v.as_vector());
            put(idx::ATT, idx::VEL, &d_en_v);
            put(idx::ATT, idx::POS, &(d_ie_p + d_en_p));
            put(idx::VEL, idx::VEL, &(sv * d_en_v - skew(w.as_vector())));
            put(idx::VEL, idx::POS, &(sv * (2.0 * d_ie_p + d_en_p) + d_g_p));
        }
        DynamicsModel::PaperSimplified => {
            put(idx::ATT, idx::POS, &d_ie_p);
            put(idx::VEL, idx::POS, &d_g_p);
        }
    }
    f
}
