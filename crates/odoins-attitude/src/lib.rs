//! # odoins-attitude
//!
//! Frame-tagged attitude mathematics for strapdown navigation, the bottom
//! layer of the odoins workspace.
//!
//! ## Conventions
//! - **Frames** are zero-sized marker types ([`frame`]): inertial `I`, Earth `E`,
//!   navigation `N` (East-North-Up), IMU body `B`, vehicle `A`
//!   (right-forward-up, the paper's a-frame), odometer `M` (parallel to `A`),
//!   and the frozen frames `N0`, `B0` of inertial-frame alignment (eq. 26).
//! - **`Dcm<From, To>`** is `C_From^To`: `v^To = C_From^To v^From`. The paper's
//!   `C_b^n` is `Dcm<B, N>`; `C_n^b` is `Dcm<N, B>`. Products keep the paper's
//!   order and only compile when the inner frames meet:
//!   `Dcm<N, E> * Dcm<B, N> -> Dcm<B, E>`, `Dcm<B, N> * Vec3<B> -> Vec3<N>`.
//! - **Rotation vectors**: `C = exp([φ×])` (Rodrigues), `φ = log C`.
//! - **Attitude error** `φ` (psi/phi convention): `C̃_b^n = (I − [φ×]) C_b^n`,
//!   [`Dcm::attitude_error_phi`].
//! - **Navigation Euler angles** ([`NavAttitude`]): `C_b^n = R_z(−H) R_x(θ) R_y(γ)`
//!   with heading `H` clockwise from north, pitch `θ` nose-up, roll `γ`
//!   right-side-down.
//! - **Mounting** ([`MountingAngles`], eq. 3): `C_m^b = R_z(αz) R_x(αx) R_y(αy)`,
//!   `C_b^m = (C_m^b)ᵀ` (with an erratum for two printed elements).
//! - **Lemma 1** (attitude from vector pairs): [`triad`] and the least-squares
//!   [`wahba`] solver.
//!
//! Radians and SI throughout; degrees only in names that say so.
//!
//! ## Example
//! ```
//! use odoins_attitude::{Dcm, NavAttitude, Vec3, frame::{B, N}};
//!
//! let att = NavAttitude::level_with_heading(90f64.to_radians()); // facing east
//! let c_b_n: Dcm<B, N> = att.to_dcm();
//! let forward_b = Vec3::<B>::new(0.0, 1.0, 0.0);
//! let forward_n: Vec3<N> = c_b_n * forward_b;
//! assert!((forward_n.x() - 1.0).abs() < 1e-12); // East component
//! let back = NavAttitude::from_dcm(&c_b_n);
//! assert!((back.heading_rad - att.heading_rad).abs() < 1e-12);
//! ```

pub mod dcm;
pub mod error;
pub mod euler;
pub mod frame;
pub mod pairs;
#[cfg(any(test, feature = "proptest"))]
pub mod strategies;
pub mod units;
pub mod vector;

pub use dcm::{
    Dcm, Quat, matrix_to_rotation_vector, nearest_rotation, rodrigues_coefficients,
    rotation_vector_to_matrix,
};
pub use error::AttitudeError;
pub use euler::{MountingAngles, NavAttitude, euler_jacobian};
pub use pairs::{VectorPair, triad, wahba};
pub use vector::{Vec3, skew, unskew};

pub use units::{RAD_PER_ARCMIN, RAD_PER_ARCSEC};

#[cfg(test)]
mod tests;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
