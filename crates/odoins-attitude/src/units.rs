//! Unit conversions between the data-sheet units people read and the SI/radian
//! units used inside every odoins crate. They live here, in the bottom crate, so
//! that each conversion is written once.
//!
//! Each conversion is a multiplication by one constant named `SI_PER_UNIT`
//! (`RADPS_PER_DEG_PER_H`: rad/s per °/h), so `x_si = x_unit * SI_PER_UNIT` and
//! `x_unit = x_si / SI_PER_UNIT`. The angle random walk is the one exception kept
//! as a function ([`arw_rad_per_sqrt_s`]): its historical form `to_radians() / 60`
//! rounds differently from a single product, and the reference results are
//! reproduced bit for bit.
//!
//! ```
//! use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H, arw_rad_per_sqrt_s};
//! let drift_radps = 0.02 * RADPS_PER_DEG_PER_H;
//! assert!((drift_radps - 9.696e-8).abs() < 1e-11);
//! assert!((100.0 * MPS2_PER_UG - 9.80665e-4).abs() < 1e-15);
//! // 1 °/√h = (π/180) rad / √(3600 s) = π/10800 rad/√s.
//! assert!((arw_rad_per_sqrt_s(1.0) - core::f64::consts::PI / 10_800.0).abs() < 1e-18);
//! ```

/// Standard gravity (m/s²), CGPM 1901; the g of µg and of "20 g".
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;
/// m/s² per µg.
pub const MPS2_PER_UG: f64 = STANDARD_GRAVITY_MPS2 * 1e-6;
/// m/s/√s per µg/√Hz (velocity random walk): numerically [`MPS2_PER_UG`].
pub const MPS_PER_SQRT_S_PER_UG_PER_SQRT_HZ: f64 = MPS2_PER_UG;
/// rad/s per °/h.
pub const RADPS_PER_DEG_PER_H: f64 = core::f64::consts::PI / 180.0 / 3600.0;
/// Radians per arcminute.
pub const RAD_PER_ARCMIN: f64 = core::f64::consts::PI / (180.0 * 60.0);
/// Radians per arcsecond.
pub const RAD_PER_ARCSEC: f64 = core::f64::consts::PI / (180.0 * 3600.0);
/// m/s per km/h.
pub const MPS_PER_KMPH: f64 = 1.0 / 3.6;

/// Gyro angle random walk: °/√h → rad/√s (`1 °/√h = (π/180)/60 rad/√s`).
pub fn arw_rad_per_sqrt_s(arw_deg_per_sqrt_h: f64) -> f64 {
    arw_deg_per_sqrt_h.to_radians() / 60.0
}

/// Gyro angle random walk: rad/√s → °/√h, the inverse of [`arw_rad_per_sqrt_s`].
pub fn arw_deg_per_sqrt_h(arw_rad_per_sqrt_s: f64) -> f64 {
    (arw_rad_per_sqrt_s * 60.0).to_degrees()
}
