//! Jacobians of the 3-vector measurement `y = (1/k) C_b^m (C_n^b v^n + ω_nb^b × l^b)` (eq. 6).

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, MountingAngles, Vec3, skew};
use serde::{Deserialize, Serialize};

use crate::model::OdometerModel;

/// Partial derivatives of [`OdometerModel::predict_y_m`] (the m-frame 3-vector
/// `y`) at one state. Rows are the components of `y`.
///
/// Derivations (each checked against central finite differences by a property
/// test in `src/tests.rs`):
///
/// - attitude error `φ` (n-frame, `C̃_b^n = (I − [φ×]) C_b^n`, so
///   `C̃_n^b = C_n^b (I + [φ×])` to first order):
///   `∂y/∂φ = −(1/k) C_b^m C_n^b [v^n×]`;
/// - `∂y/∂v^n = (1/k) C_b^m C_n^b`;
/// - `∂y/∂ω_nb^b = −(1/k) C_b^m [l^b×]`. The gyro measures `ω_ib^b + b_g` and the
///   model forms `ω_nb^b = ω̃_ib^b − b_g − C_n^b ω_in^n` (eq. 10), so
///   `∂y/∂b_g = −∂y/∂ω_nb^b` ([`MeasurementJacobians::d_gyro_bias`]);
/// - `∂y/∂k = −y/k`;
/// - with `C_b^m = R_y(αy)ᵀ R_x(αx)ᵀ R_z(αz)ᵀ` and `dR_a(α)/dα = R_a(α)[e_a×]`:
///   `∂C_b^m/∂αx = −R_y(αy)ᵀ [e₁×] R_x(αx)ᵀ R_z(αz)ᵀ`,
///   `∂C_b^m/∂αy = −[e₂×] C_b^m`, `∂C_b^m/∂αz = −R_y(αy)ᵀ R_x(αx)ᵀ [e₃×] R_z(αz)ᵀ`,
///   each times `v_Q^b / k`;
/// - `∂y/∂l^b = (1/k) C_b^m [ω_nb^b×]`.
///
/// Note `∂y/∂αy = −(1/k)[e₂×] C_b^m v_Q^b = −[e₂×] y`, which vanishes exactly
/// when `y ∥ e₂`, i.e. for motions that obey the non-holonomic constraint: αy
/// is unobservable there (Theorem 1, item 3), not in general.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementJacobians {
    /// `∂y/∂φ` (φ in the n-frame).
    pub d_phi_n: Matrix3<f64>,
    /// `∂y/∂v^n`.
    pub d_v_n: Matrix3<f64>,
    /// `∂y/∂ω_nb^b`.
    pub d_omega_nb_b: Matrix3<f64>,
    /// `∂y/∂k`.
    pub d_k: Vector3<f64>,
    /// `∂y/∂αx`.
    pub d_alpha_x: Vector3<f64>,
    /// `∂y/∂αy` (zero for NHC-consistent motion).
    pub d_alpha_y: Vector3<f64>,
    /// `∂y/∂αz`.
    pub d_alpha_z: Vector3<f64>,
    /// `∂y/∂l^b`.
    pub d_lever_arm_b: Matrix3<f64>,
}

impl MeasurementJacobians {
    /// `∂y/∂b_g` for the gyro bias `b_g` in `ω̃_ib^b = ω_ib^b + b_g`, when the
    /// estimator forms `ω_nb^b = ω̃_ib^b − b_g − C_n^b ω_in^n` (eq. 10): the
    /// output depends on `b_g` through `ω_nb^b` with coefficient −1.
    pub fn d_gyro_bias(&self) -> Matrix3<f64> {
        -self.d_omega_nb_b
    }
}

fn r_x(a: f64) -> Matrix3<f64> {
    *MountingAngles {
        alpha_x_rad: a,
        alpha_y_rad: 0.0,
        alpha_z_rad: 0.0,
    }
    .c_m_b()
    .as_matrix()
}
fn r_y(a: f64) -> Matrix3<f64> {
    *MountingAngles {
        alpha_x_rad: 0.0,
        alpha_y_rad: a,
        alpha_z_rad: 0.0,
    }
    .c_m_b()
    .as_matrix()
}
fn r_z(a: f64) -> Matrix3<f64> {
    *MountingAngles {
        alpha_x_rad: 0.0,
        alpha_y_rad: 0.0,
        alpha_z_rad: a,
    }
    .c_m_b()
    .as_matrix()
}

impl OdometerModel {
    /// The Jacobians of [`OdometerModel::predict_y_m`] at `(C_b^n, v^n, ω_nb^b)`
    /// and this model's `k`, mounting angles and lever arm.
    pub fn jacobians(
        &self,
        c_b_n: &Dcm<B, N>,
        v_n: &Vec3<N>,
        omega_nb_b: &Vec3<B>,
    ) -> MeasurementJacobians {
        let inv_k = 1.0 / self.k;
        let c_b_m = *self.mounting.c_b_m().as_matrix();
        let c_n_b = c_b_n.as_matrix().transpose();
        let v_q_b = *Self::velocity_q_b(c_b_n, v_n, omega_nb_b, &self.lever_arm_b).as_vector();
        let y = c_b_m * v_q_b * inv_k;
        let a = &self.mounting;
        let (rx_t, ry_t, rz_t) = (
            r_x(a.alpha_x_rad).transpose(),
            r_y(a.alpha_y_rad).transpose(),
            r_z(a.alpha_z_rad).transpose(),
        );
        let (e1, e2, e3) = (
            skew(&Vector3::x()),
            skew(&Vector3::y()),
            skew(&Vector3::z()),
        );
        MeasurementJacobians {
            d_phi_n: -inv_k * c_b_m * c_n_b * skew(v_n.as_vector()),
            d_v_n: inv_k * c_b_m * c_n_b,
            d_omega_nb_b: -inv_k * c_b_m * skew(self.lever_arm_b.as_vector()),
            d_k: -y * inv_k,
            d_alpha_x: -(ry_t * e1 * rx_t * rz_t) * v_q_b * inv_k,
            d_alpha_y: -(e2 * y),
            d_alpha_z: -(ry_t * rx_t * e3 * rz_t) * v_q_b * inv_k,
            d_lever_arm_b: inv_k * c_b_m * skew(omega_nb_b.as_vector()),
        }
    }
}
