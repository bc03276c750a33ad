//! Euler sequences as types: the navigation attitude and the paper's mounting matrix.
//!
//! Both sequences have the same Z-X-Y structure, `C = R_z(·) R_x(·) R_y(·)`,
//! where `R_*` are active right-handed rotations:
//!
//! ```text
//! R_x(a) = [1 0 0; 0 c −s; 0 s c]   R_y(a) = [c 0 s; 0 1 0; −s 0 c]   R_z(a) = [c −s 0; s c 0; 0 0 1]
//! ```

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::dcm::Dcm;
use crate::frame::{B, Frame, M, N};
use crate::vector::skew;

fn r_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
fn r_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
fn r_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `R_z(z) R_x(x) R_y(y)` and its inverse map (x in [−π/2, π/2]).
fn zxy(z: f64, x: f64, y: f64) -> Matrix3<f64> {
    r_z(z) * r_x(x) * r_y(y)
}
fn zxy_angles(m: &Matrix3<f64>) -> (f64, f64, f64) {
    let x = m[(2, 1)].clamp(-1.0, 1.0).asin();
    let y = (-m[(2, 0)]).atan2(m[(2, 2)]);
    let z = (-m[(0, 1)]).atan2(m[(1, 1)]);
    (z, x, y)
}

/// Attitude of a right-forward-up body in the East-North-Up navigation frame,
/// in the angles a navigator reads:
///
/// - `heading_rad`: of the body's forward (y) axis, **clockwise from north**
///   (as a compass reads; 90° = east);
/// - `pitch_rad`: **positive nose-up** (rotation about the body right axis);
/// - `roll_rad`: **positive right-side-down** (rotation about the forward axis).
///
/// `C_b^n = R_z(−heading) R_x(pitch) R_y(roll)`. The internal yaw about Up is
/// counter-clockwise positive, hence the minus sign; extraction:
/// `pitch = asin C₃₂`, `roll = atan2(−C₃₁, C₃₃)`, `heading = atan2(C₁₂, C₂₂)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavAttitude {
    /// Pitch, nose-up positive (rad).
    pub pitch_rad: f64,
    /// Roll, right-side-down positive (rad).
    pub roll_rad: f64,
    /// Heading clockwise from north (rad), in (−π, π].
    pub heading_rad: f64,
}

impl NavAttitude {
    /// Level attitude with the given heading (rad, clockwise from north).
    pub const fn level_with_heading(heading_rad: f64) -> Self {
        Self {
            pitch_rad: 0.0,
            roll_rad: 0.0,
            heading_rad,
        }
    }
    /// `C_b^n` for this attitude.
    pub fn to_dcm(&self) -> Dcm<B, N> {
        Dcm::from_matrix_unchecked(zxy(-self.heading_rad, self.pitch_rad, self.roll_rad))
    }
    /// The angles of `C_b^n` (valid away from pitch = ±90°).
    pub fn from_dcm(c_b_n: &Dcm<B, N>) -> Self {
        let (yaw, pitch, roll) = zxy_angles(c_b_n.as_matrix());
        Self {
            pitch_rad: pitch,
            roll_rad: roll,
            heading_rad: -yaw,
        }
    }
    /// Heading in [0°, 360°), as reported to people.
    pub fn heading_deg_0_360(&self) -> f64 {
        self.heading_rad.to_degrees().rem_euclid(360.0)
    }
}

/// Mounting angles between the IMU body frame `b` and the odometer frame `m`
/// (eq. 3): from `b` to `m`, rotate about Z by `αz`, then about X by `αx`,
/// then about Y by `αy`.
///
/// As a frame rotation, `C_m^b = R_z(αz) R_x(αx) R_y(αy)` and `C_b^m` is its
/// transpose, so column j of the paper's `C_b^m = [C₁ C₂ C₃]` is row j of `C_m^b`.
///
/// **Erratum (eq. 3).** The printed first elements of `C₁` and `C₂` are wrong:
/// `C₁[0]` reads `cos αy cos αz − sin αy sin αx cos αz` and `C₂[0]` reads
/// `cos αy sin αz + sin αy sin αx sin αz`. The rotation defined in words has
/// `C₁[0] = cos αy cos αz − sin αy sin αx sin αz` and
/// `C₂[0] = cos αy sin αz + sin αy sin αx cos αz`; with the printed forms the
/// matrix is not orthogonal (e.g. αx = αy = 90°, αz = 0 gives ‖C₁‖ = √2).
/// The other seven elements are as printed; a test checks all nine.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MountingAngles {
    /// Rotation about X (pitch-like mounting error), rad.
    pub alpha_x_rad: f64,
    /// Rotation about Y (roll-like, about the forward axis), rad. Unobservable from the odometer.
    pub alpha_y_rad: f64,
    /// Rotation about Z (heading-like mounting error), rad.
    pub alpha_z_rad: f64,
}

impl MountingAngles {
    /// No mounting rotation: the odometer axes are the body axes.
    pub const ZERO: Self = Self {
        alpha_x_rad: 0.0,
        alpha_y_rad: 0.0,
        alpha_z_rad: 0.0,
    };
    /// `C_m^b = R_z(αz) R_x(αx) R_y(αy)`.
    pub fn c_m_b(&self) -> Dcm<M, B> {
        Dcm::from_matrix_unchecked(zxy(self.alpha_z_rad, self.alpha_x_rad, self.alpha_y_rad))
    }
    /// `C_b^m`, the paper's eq. (3).
    pub fn c_b_m(&self) -> Dcm<B, M> {
        self.c_m_b().transpose()
    }
    /// The angles of a mounting matrix (valid for |αx| < 90°).
    pub fn from_c_m_b(c_m_b: &Dcm<M, B>) -> Self {
        let (z, x, y) = zxy_angles(c_m_b.as_matrix());
        Self {
            alpha_x_rad: x,
            alpha_y_rad: y,
            alpha_z_rad: z,
        }
    }
    /// The odometer forward axis in the body frame, `C_m^b e₂ =
    /// [−cos αx sin αz, cos αx cos αz, sin αx]` (eq. 7). It does not depend on αy.
    pub fn forward_axis_b(&self) -> crate::Vec3<B> {
        let (sx, cx) = self.alpha_x_rad.sin_cos();
        let (sz, cz) = self.alpha_z_rad.sin_cos();
        crate::Vec3::new(-cx * sz, cx * cz, sx)
    }
}

/// Euler angles of any frame pair in the Z-X-Y sequence (for diagnostics).
pub fn zxy_of<F: Frame, T: Frame>(c: &Dcm<F, T>) -> [f64; 3] {
    let (z, x, y) = zxy_angles(c.as_matrix());
    [z, x, y]
}

/// `∂(pitch, roll, heading)/∂φ` (rad/rad) at `c_b_n`, for an attitude error φ
/// (ENU) with `C̃ = (I − [φ×]) C`, differentiated numerically: it carries a
/// filter's φ covariance into Euler-angle σ.
pub fn euler_jacobian(c_b_n: &Dcm<B, N>) -> Matrix3<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
