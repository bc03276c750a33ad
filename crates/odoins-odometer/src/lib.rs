//! # odoins-odometer
//!
//! The odometer and non-holonomic-constraint measurement model of a land
//! vehicle INS (the paper's eqs. 4–7 and 34): scale factor `k`, mounting
//! angles `αx, αy, αz` and lever arm `l^b`.
//!
//! - [`OdometerModel::predict_y_m`]: the 3-vector measurement of eq. (6),
//!   `y = (1/k) C_b^m (C_n^b v^n + ω_nb^b × l^b)`; its second component is the
//!   odometer reading (eq. 4), the other two the NHC pseudo-measurements (eq. 5).
//! - [`OdometerModel::velocity_q_b_from_reading`]: eq. (7)/(34) read the other way.
//! - [`OdometerModel::jacobians`]: `∂y/∂(φ, v^n, ω_nb^b, k, αx, αy, αz, l^b)`
//!   ([`MeasurementJacobians`]), each checked against finite differences.
//! - [`indistinguishable_set`]: the four triples `[k αz αx]` that no
//!   NHC-consistent drive can tell apart (Theorem 1), with the corrected
//!   derivation (the set printed after eq. 23 is wrong), and
//!   [`resolve_by_small_angle_prior`] (remark 2).
//!
//! It also holds the vocabulary every estimator of an odometer-aided INS shares:
//! [`Sample`] (an IMU increment and the odometer's mean speed over the same
//! interval, checked finite once), [`SensorNoise`] (the one sensor
//! specification, in SI, from a [`Datasheet`]) and [`State`] (the error states,
//! named once, from which filter layouts and report names derive).
//!
//! ```
//! use odoins_attitude::{Dcm, MountingAngles, RAD_PER_ARCMIN, Vec3, frame::{B, N}};
//! use odoins_odometer::{OdometerModel, indistinguishable_set, resolve_by_small_angle_prior};
//!
//! let odo = OdometerModel {
//!     k: 1.002,
//!     mounting: MountingAngles {
//!         alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
//!         alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
//!         alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
//!     },
//!     lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
//! };
//! // Driving north at 10 m/s with the body aligned to the odometer axes... almost:
//! let c_b_n = Dcm::<B, N>::identity();
//! let v_n = Vec3::<N>::new(0.0, 10.0, 0.0);
//! let y = odo.predict_y_m(&c_b_n, &v_n, &Vec3::zeros());
//! assert!((y.y() - 10.0 / 1.002).abs() < 1e-3);
//! // Sensitivity of the reading to the scale factor: ∂y/∂k = −y/k.
//! let h = odo.jacobians(&c_b_n, &v_n, &Vec3::zeros());
//! assert!((h.d_k[1] + y.y() / 1.002).abs() < 1e-12);
//! // Of the four indistinguishable triples, the small-angle prior keeps the truth.
//! let set = indistinguishable_set(odo.k, &odo.mounting);
//! let pick = resolve_by_small_angle_prior(&set).expect("small angles, k > 0");
//! assert_eq!(pick, set[0]);
//! ```

pub mod error;
pub mod indistinguishable;
pub mod jacobian;
pub mod model;
pub mod noise;
pub mod sample;
pub mod state;
#[cfg(any(test, feature = "proptest"))]
pub mod strategies;

pub use error::OdometerError;
pub use indistinguishable::{
    OdometerTriple, indistinguishable_set, resolve_by_small_angle_prior, wrap_pi,
};
pub use jacobian::MeasurementJacobians;
pub use model::OdometerModel;
pub use noise::{Datasheet, SensorNoise};
pub use sample::{Bridge, Sample};
pub use state::State;

#[cfg(test)]
mod tests;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
