//! The odometer / non-holonomic measurement model, eqs. (4)–(7) and (34).

use odoins_attitude::frame::{B, M, N};
use odoins_attitude::{Dcm, MountingAngles, Vec3};
use serde::{Deserialize, Serialize};

/// The odometer's installation and calibration: what eq. (4) calls `k`,
/// `C_b^m` (through the mounting angles) and `l^b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometerModel {
    /// Scale factor `k`: the odometer reads `y = (1/k) ×` the true forward speed
    /// at Q (eq. 4). The paper's "scale factor error 0.002" is `k = 1.002`.
    pub k: f64,
    /// Mounting angles between the IMU body frame and the odometer frame (eq. 3).
    pub mounting: MountingAngles,
    /// Lever arm `l^b` from the IMU (point P) to the odometer point Q, in the body frame (m).
    pub lever_arm_b: Vec3<B>,
}

impl OdometerModel {
    /// Velocity of the odometer point Q over the Earth, in the body frame:
    /// `v_Q^b = C_n^b v^n + ω_nb^b × l^b`.
    pub fn velocity_q_b(
        c_b_n: &Dcm<B, N>,
        v_n: &Vec3<N>,
        omega_nb_b: &Vec3<B>,
        lever_arm_b: &Vec3<B>,
    ) -> Vec3<B> {
        c_b_n.transpose() * *v_n + omega_nb_b.cross(lever_arm_b)
    }

    /// The full 3-vector measurement of eq. (6): `y = (1/k) C_b^m (C_n^b v^n + ω_nb^b × l^b)`.
    /// Its second component is the odometer output (eq. 4); the first and
    /// third are the non-holonomic pseudo-measurements (eq. 5), zero for a
    /// vehicle that neither slides nor jumps.
    pub fn predict_y_m(&self, c_b_n: &Dcm<B, N>, v_n: &Vec3<N>, omega_nb_b: &Vec3<B>) -> Vec3<M> {
        let v_q_b = Self::velocity_q_b(c_b_n, v_n, omega_nb_b, &self.lever_arm_b);
        (self.mounting.c_b_m() * v_q_b) / self.k
    }

    /// Eq. (7)/(34) read the other way: the body-frame velocity of Q implied by
    /// an odometer reading with zero lateral/vertical motion,
    /// `k C_m^b [0, y_odo, 0]ᵀ = k y_odo [−cos αx sin αz, cos αx cos αz, sin αx]ᵀ`.
    pub fn velocity_q_b_from_reading(&self, y_odo_mps: f64) -> Vec3<B> {
        self.mounting.forward_axis_b() * (self.k * y_odo_mps)
    }
}
