//! # odoins-strapdown
//!
//! Strapdown inertial navigation for land vehicles: the WGS-84 Earth model
//! ([`earth`]), the mechanization of the paper's eqs. (1)–(2) from angle and
//! velocity increments ([`Strapdown`], [`mechanization`]) with the simplified
//! eqs. (10)–(11) selectable ([`DynamicsModel`]), and the linearised 15-state
//! error model for the filter ([`error_model`]).
//!
//! ## Equations implemented
//! - (1) `Ċ_b^n = C_b^n [ω_nb^b×]`, `ω_nb^b = ω_ib^b − b_g − C_n^b (ω_ie^n + ω_en^n)`;
//! - (2) `v̇^n = C_b^n (f^b − b_a) − (2ω_ie^n + ω_en^n) × v^n + g^n`;
//! - (10) `ω_nb^b = ω_ib^b − b_g − C_n^b ω_ie^n`, (11) `v̇^n = C_b^n (f^b − b_a) + g^n`;
//! - position `L̇ = v_N/(R_M+h)`, `λ̇ = v_E/((R_N+h) cos L)`, `ḣ = v_U`.
//!
//! The discrete algorithm (two-sample coning and sculling, rotation
//! compensation, mid-interval Earth terms, per-step orthonormalisation) and
//! its measured accuracy and cost are documented in [`mechanization`]; the
//! error-state conventions and blocks of `F` in [`error_model`].
//!
//! ## Errata
//! - Eq. (1) prints `ω_nb^b = ω_ib^b − b_g − C_b^n (ω_ie^n + ω_en^n)`: the
//!   n-frame rates must be resolved in b, i.e. `C_n^b` (eq. 10 has it right).
//! - Eq. (1)'s `ω_en^n` has typesetting debris and a single radius: see
//!   [`earth::transport_rate_n`].
//!
//! ## Example
//! ```
//! use odoins_attitude::{NavAttitude, frame::B};
//! use odoins_strapdown::{
//!     Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval, Strapdown,
//!     earth::{earth_rate_n, gravity_n},
//! };
//!
//! let pos = Geodetic::from_degrees(45.75, 126.63, 150.0);
//! let c_b_n = NavAttitude::level_with_heading(30f64.to_radians()).to_dcm();
//! let dt = SampleInterval::from_hz(100.0).expect("positive rate");
//! // A stationary IMU senses Earth rate and the reaction to gravity.
//! let c_n_b = c_b_n.transpose();
//! let inc = ImuIncrement {
//!     dtheta_b: (c_n_b * earth_rate_n(pos.lat_rad)) * dt.seconds(),
//!     dv_b: (c_n_b * (-gravity_n(&pos))) * dt.seconds(),
//! };
//! let start = NavState { c_b_n, v_n: Default::default(), pos };
//! let mut ins = Strapdown::new(start, dt, MechanizationConfig::full());
//! for _ in 0..6000 {
//!     ins.step(&inc);
//! }
//! assert_eq!(ins.sample_index(), 6000);
//! assert!(ins.state().v_n.norm() < 1e-9); // stays at rest
//! ```

pub mod earth;
pub mod error_model;
pub mod mechanization;
pub mod types;

pub use earth::Geodetic;
pub use error_model::{NavRates, f_matrix, idx, nav_derivative};
pub use mechanization::{DynamicsModel, MechanizationConfig, Strapdown};
pub use types::{ImuIncrement, NavState, SampleInterval, StrapdownError};

#[cfg(test)]
mod tests;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
