//! The lag of the interval-mean measurement behind the error state it updates.
//!
//! The EKF propagates its covariance once per update interval and applies the
//! measurement at the interval's end `t_b`, but the measurement is the *mean*
//! over the interval of `ŷ(t) − y(t) = H(t) δx(t)`, and the error state moves
//! within the interval: with `δv̇ = [f^n×] φ − C_b^n δb_a + …`,
//!
//! `δv(t) = δv(t_b) − [S(t)×] φ + D(t) δb_a`, `S(t) = ∫_t^{t_b} f^n`, `D(t) = ∫_t^{t_b} C_b^n`.
//!
//! So the mean measurement is `H_eff δx(t_b)` with
//! `H_eff = H̄ + (1/k) C_b^m · mean_t C_n^b(t) (−[S(t)×] φ-columns, D(t) δb_a-columns)`,
//! where `H̄` is the interval-mean `H` of [`crate::measurement_matrix`].
//! Without this term `H̄ δx(t_b)` does not vanish on the heading-rotation
//! direction `(φ = e_U, δv = v × e_U)`, which is unobservable in a
//! non-rotating world: over a 0.1 s interval with 1 m/s² of horizontal
//! specific force the residual is ≈ ½ · 0.1 s · 1 m/s² = 0.05 m/s per radian,
//! information the data do not contain (it took a 600′ heading prior to
//! ≈ 12′ in a non-rotating linearisation of the default drive, where the
//! correct answer is 600′).
//!
//! Neglected: the attitude error's own drift within the interval and the
//! Coriolis and transport terms of `δv̇`, `O(ω_ie T)` relative to the terms
//! kept (measured: no change in the fourth digit of the default drive's
//! heading bound).

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::skew;
use odoins_odometer::OdometerModel;

use crate::ekf::{MeasurementMatrix, idx};

/// Running sums over one update interval for [`IntervalLag::correction`]:
/// push every sample of the interval in order, with the body-to-nav attitude
/// at both ends of the sample and its mean n-frame specific force.
/// Every sum is twice the trapezoid sum over the interval's epochs, like the
/// interval means of [`crate::fine`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalLag {
    samples: usize,
    /// `∫ f^n dt` from the interval's start to the last epoch (m/s).
    s_n: Vector3<f64>,
    /// `∫ C_b^n dt` from the interval's start to the last epoch (s).
    d: Matrix3<f64>,
    /// Twice the trapezoid sum of `C_n^b`.
    c_n_b: Matrix3<f64>,
    /// Twice the trapezoid sum of `C_n^b [s_n×]`.
    c_n_b_s: Matrix3<f64>,
    /// Twice the trapezoid sum of `C_n^b D`.
    c_n_b_d: Matrix3<f64>,
}

impl Default for IntervalLag {
    fn default() -> Self {
        Self {
            samples: 0,
            s_n: Vector3::zeros(),
            d: Matrix3::zeros(),
            c_n_b: Matrix3::zeros(),
            c_n_b_s: Matrix3::zeros(),
            c_n_b_d: Matrix3::zeros(),
        }
    }
}

impl IntervalLag {
    /// One sample of length `h_s`: `C_n^b` at its start and end epochs and its
    /// mean specific force in the navigation frame (m/s²).
    pub fn push(
        &mut self,
        h_s: f64,
        c_n_b_start: &Matrix3<f64>,
        c_n_b_end: &Matrix3<f64>,
        f_n_mps2: &Vector3<f64>,
    ) {
        self.samples += 1;
        // Start-epoch terms with the integrals so far, end-epoch terms after.
        let mut at_start = c_n_b_start * skew(&self.s_n);
        let mut at_start_d = c_n_b_start * self.d;
        self.s_n += f_n_mps2 * h_s;
        self.d += (c_n_b_start + c_n_b_end).transpose() * (0.5 * h_s);
        at_start += c_n_b_end * skew(&self.s_n);
        at_start_d += c_n_b_end * self.d;
        self.c_n_b += c_n_b_start + c_n_b_end;
        self.c_n_b_s += at_start;
        self.c_n_b_d += at_start_d;
    }

    /// Samples pushed.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The term to add to the interval-mean `H` of [`crate::measurement_matrix`]
    /// for the measurement to refer to the error state at the interval's end
    /// (see the module doc); zero before the first sample.
    pub fn correction(&self, odo: &OdometerModel) -> MeasurementMatrix {
        let mut dh = MeasurementMatrix::zeros();
        if self.samples == 0 {
            return dh;
        }
        let inv_2n = 0.5 / self.samples as f64;
        let scale = c_b_m_over_k(odo);
        // mean C_n^b [S(t)×] with S(t) = S_total − S_so_far(t); likewise D.
        let mean_c_s = (self.c_n_b * skew(&self.s_n) - self.c_n_b_s) * inv_2n;
        let mean_c_d = (self.c_n_b * self.d - self.c_n_b_d) * inv_2n;
        dh.fixed_view_mut::<3, 3>(0, idx::ATT.start)
            .copy_from(&(-scale * mean_c_s));
        dh.fixed_view_mut::<3, 3>(0, idx::BA.start)
            .copy_from(&(scale * mean_c_d));
        dh
    }
}

fn c_b_m_over_k(odo: &OdometerModel) -> Matrix3<f64> {
    odo.mounting.c_b_m().as_matrix() / odo.k
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::{MountingAngles, NavAttitude, Vec3};

    fn odo() -> OdometerModel {
        OdometerModel {
            k: 1.002,
            mounting: MountingAngles {
                alpha_x_rad: 0.006,
                alpha_y_rad: 0.003,
                alpha_z_rad: 0.009,
            },
            lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
        }
    }

    /// Constant attitude and specific force: mean τ over the interval is T/2,
    /// so the φ columns are `−(1/k) C_b^m C_n^b [f^n×] T/2` and the `δb_a`
    /// columns `(1/k) C_b^m C_n^b C_b^n T/2 = (1/k) C_b^m T/2`.
    #[test]
    fn constant_motion_gives_half_the_interval() {
        let c_n_b: Matrix3<f64> = NavAttitude {
            pitch_rad: 0.02,
            roll_rad: -0.01,
            heading_rad: 0.7,
        }
        .to_dcm()
        .as_matrix()
        .transpose();
        let f_n = Vector3::new(0.8, -0.3, 9.8);
        let mut lag = IntervalLag::default();
        for _ in 0..10 {
            lag.push(0.01, &c_n_b, &c_n_b, &f_n);
        }
        let dh = lag.correction(&odo());
        let s = c_b_m_over_k(&odo());
        let att = -s * c_n_b * skew(&f_n) * 0.05;
        let ba = s * 0.05;
        let got_att = dh.fixed_view::<3, 3>(0, idx::ATT.start).into_owned();
        let got_ba = dh.fixed_view::<3, 3>(0, idx::BA.start).into_owned();
        assert!((got_att - att).abs().max() < 1e-15, "{got_att} vs {att}");
        assert!((got_ba - ba).abs().max() < 1e-15, "{got_ba} vs {ba}");
        assert_eq!(dh.fixed_view::<3, 3>(0, idx::VEL.start).abs().max(), 0.0);
    }
}
