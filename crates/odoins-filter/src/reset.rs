//! Carrying the covariance over a velocity feedback without inventing heading.
//!
//! Rotating the whole navigation solution about the vertical by `ψ` moves the
//! error state along `u = (φ = e_U, δv = ṽ^n × e_U)` (first order): the
//! direction depends on the estimated velocity `ṽ^n`. In a world where only
//! Earth rate tells heading (gyrocompassing, Coriolis), the covariance must
//! keep `u` as uninformative as that allows. The feedback `ṽ⁺ = ṽ⁻ − δv̂`
//! leaves the additive error covariance as it is, but moves the direction the
//! next Jacobians leave unseen from `u(ṽ⁻)` to `u(ṽ⁺)`: every update then
//! reads a little of the old weak direction as measured, and over a drive the
//! heading σ falls far below what the data support (a 600′ prior with a
//! 0.5 °/√h gyro: 10.6′ against the 24.5′ of a truth-linearised 100 Hz
//! filter, `tests/it/honest.rs`).
//!
//! The remedy carries `P` over the feedback in the coordinates
//! `(φ, ν = δv − ṽ^n × φ)`, in which `u = (e_U, 0)` whatever the velocity, so
//! the feedback changes nothing there. Back in the filter's coordinates that
//! is `P ← G P Gᵀ` with `G = I − [δv̂×]` in the (velocity, attitude) block:
//! `δv⁺ = ν + ṽ⁺ × φ = δv⁻ − δv̂ × φ`.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::skew;

use crate::ekf::{Covariance, NX, idx};

/// `P ← G P Gᵀ` for the velocity feedback `dv_n_mps` (the velocity error
/// estimate just subtracted from the velocity), `G = I` but `−[δv̂×]` in the
/// (velocity, attitude) block (see the module doc). Only the velocity rows
/// and columns change; `P` stays exactly symmetric.
pub fn carry_over_velocity_feedback(p: &mut Covariance, dv_n_mps: &Vector3<f64>) {
    let a: Matrix3<f64> = -skew(dv_n_mps);
    // E P with E = A in rows VEL, columns ATT: A · P[ATT, :].
    let ap: SMatrix<f64, 3, NX> = a * p.fixed_view::<3, NX>(idx::ATT.start, 0);
    let apa: Matrix3<f64> = ap.fixed_view::<3, 3>(0, idx::ATT.start) * a.transpose();
    let v0 = idx::VEL.start;
    for r in 0..3 {
        for c in 0..NX {
            p[(v0 + r, c)] += ap[(r, c)];
        }
    }
    for r in 0..NX {
        for c in 0..3 {
            // (P Eᵀ)[:, VEL] = (E P)ᵀ with P symmetric.
            p[(r, v0 + c)] += ap[(c, r)];
        }
    }
    for r in 0..3 {
        for c in 0..3 {
            p[(v0 + r, v0 + c)] += apa[(r, c)];
        }
    }
    *p = (*p + p.transpose()) * 0.5;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_the_dense_congruence() {
        let m = Covariance::from_fn(|i, j| ((i * 7 + j * 13) % 11) as f64 * 0.1 - 0.5);
        let p0 = m * m.transpose() + Covariance::identity();
        let dv = Vector3::new(0.03, -0.02, 0.01);
        let mut g = Covariance::identity();
        g.fixed_view_mut::<3, 3>(idx::VEL.start, idx::ATT.start)
            .copy_from(&(-skew(&dv)));
        let dense = g * p0 * g.transpose();
        let mut p = p0;
        carry_over_velocity_feedback(&mut p, &dv);
        assert!((p - dense).abs().max() < 1e-14 * dense.abs().max());
        // The rotation direction before the feedback maps onto the one after.
        let v_before = Vector3::new(8.0, -3.0, 0.2);
        let v_after = v_before - dv;
        let mut u = nalgebra::SVector::<f64, NX>::zeros();
        u[2] = 1.0;
        u.fixed_rows_mut::<3>(idx::VEL.start)
            .copy_from(&v_before.cross(&Vector3::z()));
        let gu = g * u;
        let want = v_after.cross(&Vector3::z());
        assert!((gu.fixed_rows::<3>(idx::VEL.start) - want).abs().max() < 1e-15);
    }
}
