//! The indistinguishable set of `[k αz αx]` (Theorem 1, item 2) and the
//! small-angle prior that picks one member (remark 2).
//!
//! # Derivation
//!
//! Write `u(αx, αz) = C_m^b e₂ = [−cos αx sin αz, cos αx cos αz, sin αx]ᵀ`, the
//! odometer's forward axis in the body frame (eq. 7); it does not depend on αy.
//! A motion that obeys the non-holonomic constraint (no side-slip, no jump) has
//! `v_Q^b = C_n^b v^n + ω_nb^b × l^b = s·u` for a forward speed `s`, and then
//! `y = (1/k) C_b^m (s u) = (s/k) e₂` for **every** αy (so αy is unobservable).
//!
//! A second triple `[k′, αz′, αx′]` gives the same output for all such motions iff
//! the set of velocities `s·u` it accepts, and the speed it reports for each,
//! agree: `(s/k) = (s′/k′)` with `s u = s′ u′`, i.e. `k′ u′ = k u`. Since `u` and
//! `u′` are unit vectors, either `k′ = k, u′ = u` or `k′ = −k, u′ = −u`.
//! Solving `u′ = ±u` component-wise (`sin αx′ = ±sin αx`, then
//! `cos αx′ sin αz′ = ±cos αx sin αz`, `cos αx′ cos αz′ = ±cos αx cos αz`):
//!
//! | member | `k′` | `αz′` | `αx′` | `u′` |
//! | --- | --- | --- | --- | --- |
//! | 0 | `k` | `αz` | `αx` | `u` |
//! | 1 | `k` | `αz + π` | `π − αx` | `u` |
//! | 2 | `−k` | `αz + π` | `−αx` | `−u` |
//! | 3 | `−k` | `αz` | `π + αx` | `−u` |
//!
//! (angles mod 2π; for `cos αx ≠ 0` these are all the solutions.)
//!
//! **Erratum (text after eq. 23).** The paper prints the set as
//! `[k, π−αz, π+αx]`, `[−k, −αz, π+αx]`, `[−k, π+αz, αx]`. These do not satisfy
//! eq. (7) in general: `[k, π−αz, π+αx]` gives
//! `u′ = [cos αx sin αz, cos αx cos αz, −sin αx]ᵀ`, which is neither `u` nor `−u`
//! unless `αz = 0` and `αx = 0` (mod π); similarly for the other two. A test in
//! `tests/it/odometer.rs` sends the printed set through the full model and shows
//! the outputs differ.
//!
//! **Scope.** The members are indistinguishable only for NHC-consistent motion,
//! which is the paper's setting. For a motion that violates the constraint (a
//! skid: `v_Q^b` with any component off `u`) the full 3-vector `y` separates
//! every pair: equal outputs for all `v_Q^b` would need `C′_b^m / k′ = C_b^m / k`,
//! i.e. `C′ = ±C` with `k′ = ±k`, and `−C` is not a rotation (det = −1), so only
//! the member itself survives. Real data violates the constraint only in noise,
//! so the set is the practical answer.

use core::f64::consts::PI;

use odoins_attitude::MountingAngles;
use serde::{Deserialize, Serialize};

use crate::error::OdometerError;

/// One candidate value of the odometer's indistinguishable states `[k αz αx]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometerTriple {
    /// Scale factor `k`.
    pub k: f64,
    /// Mounting angle αz (rad), wrapped to (−π, π].
    pub alpha_z_rad: f64,
    /// Mounting angle αx (rad), wrapped to (−π, π].
    pub alpha_x_rad: f64,
}

impl OdometerTriple {
    /// The mounting angles of this triple with a given (unobservable) αy.
    pub fn mounting(&self, alpha_y_rad: f64) -> MountingAngles {
        MountingAngles {
            alpha_x_rad: self.alpha_x_rad,
            alpha_y_rad,
            alpha_z_rad: self.alpha_z_rad,
        }
    }
    /// True for `k > 0` and `|αx|, |αz| < π/2` (remark 2's prior).
    pub fn satisfies_small_angle_prior(&self) -> bool {
        self.k > 0.0 && self.alpha_x_rad.abs() < PI / 2.0 && self.alpha_z_rad.abs() < PI / 2.0
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// The four members of the indistinguishable set of `[k αz αx]` (see the
/// module documentation for the derivation). Member 0 is the input itself.
pub fn indistinguishable_set(k: f64, mounting: &MountingAngles) -> [OdometerTriple; 4] {
    let (ax, az) = (mounting.alpha_x_rad, mounting.alpha_z_rad);
    let t = |k: f64, z: f64, x: f64| OdometerTriple {
        k,
        alpha_z_rad: wrap_pi(z),
        alpha_x_rad: wrap_pi(x),
    };
    [
        t(k, az, ax),
        t(k, az + PI, PI - ax),
        t(-k, az + PI, -ax),
        t(-k, az, PI + ax),
    ]
}

/// Remark 2: choose the member with `k > 0` and `|αx|, |αz| < π/2` (odometer
/// and IMU mounted the same way round, small mounting errors).
///
/// Errors when no member or more than one satisfies the prior (an angle at
/// ±π/2 exactly, or a solution whose `k u` has a backward component, which
/// contradicts the prior itself).
pub fn resolve_by_small_angle_prior(
    set: &[OdometerTriple; 4],
) -> Result<OdometerTriple, OdometerError> {
    let matching = set
        .iter()
        .filter(|t| t.satisfies_small_angle_prior())
        .count();
    match set.iter().find(|t| t.satisfies_small_angle_prior()) {
        Some(t) if matching == 1 => Ok(*t),
        _ => Err(OdometerError::PriorNotUnique { matching }),
    }
}
