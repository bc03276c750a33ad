//! WGS-84 Earth model: radii of curvature, Earth and transport rates, normal gravity.
//!
//! Constants: NIMA TR8350.2 (WGS-84, 3rd ed., 2000), Tables 3.1 and 3.4.

use odoins_attitude::Vec3;
use odoins_attitude::frame::N;
use serde::{Deserialize, Serialize};

/// Semi-major axis a (m).
pub const WGS84_A_M: f64 = 6_378_137.0;
/// Flattening f.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared e² = f (2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Earth rotation rate ω_ie (rad/s).
pub const WGS84_OMEGA_IE_RADPS: f64 = 7.292_115e-5;
/// Geocentric gravitational constant GM (m³/s²).
pub const WGS84_GM_M3PS2: f64 = 3.986_004_418e14;
/// Normal gravity at the equator γ_e (m/s²).
pub const WGS84_GAMMA_E_MPS2: f64 = 9.780_325_335_9;
/// Somigliana's constant k = (b γ_p − a γ_e) / (a γ_e).
pub const WGS84_SOMIGLIANA_K: f64 = 0.001_931_852_652_41;

/// Geodetic position: latitude, longitude (rad) and ellipsoidal height (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    /// Geodetic latitude L (rad), north positive.
    pub lat_rad: f64,
    /// Longitude λ (rad), east positive.
    pub lon_rad: f64,
    /// Height above the WGS-84 ellipsoid h (m).
    pub height_m: f64,
}

impl Geodetic {
    /// From degrees and metres (the edge where people type positions).
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            height_m,
        }
    }
}

/// Meridian radius of curvature R_M = a (1 − e²) / (1 − e² sin² L)^{3/2} (m).
pub fn meridian_radius_m(lat_rad: f64) -> f64 {
    let s2 = lat_rad.sin().powi(2);
    WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2).powf(1.5)
}

/// Prime-vertical (transverse) radius of curvature R_N = a / (1 − e² sin² L)^{1/2} (m).
pub fn transverse_radius_m(lat_rad: f64) -> f64 {
    let s2 = lat_rad.sin().powi(2);
    WGS84_A_M / (1.0 - WGS84_E2 * s2).sqrt()
}

/// Earth rate in the ENU frame, ω_ie^n = [0, ω cos L, ω sin L] (rad/s).
pub fn earth_rate_n(lat_rad: f64) -> Vec3<N> {
    let (s, c) = lat_rad.sin_cos();
    Vec3::new(0.0, WGS84_OMEGA_IE_RADPS * c, WGS84_OMEGA_IE_RADPS * s)
}

/// Transport rate ω_en^n = [−v_N/(R_M+h), v_E/(R_N+h), v_E tan L/(R_N+h)] (rad/s).
///
/// **Erratum (eq. 1).** The paper prints `[−v_N^N  v_E^E  v_E^E tan L]ᵀ/(R+h)`:
/// the doubled super/subscripts are typesetting debris, and a single radius R
/// is used where the meridian (R_M) and prime-vertical (R_N) radii differ by up
/// to 0.7 %. The form here follows from dL/dt = v_N/(R_M+h) and
/// dλ/dt = v_E/((R_N+h) cos L); a test checks it against finite differences
/// of the ENU axes along a moving position.
pub fn transport_rate_n(pos: &Geodetic, v_n: &Vec3<N>) -> Vec3<N> {
    let rm = meridian_radius_m(pos.lat_rad) + pos.height_m;
    let rn = transverse_radius_m(pos.lat_rad) + pos.height_m;
    Vec3::new(
        -v_n.y() / rm,
        v_n.x() / rn,
        v_n.x() * pos.lat_rad.tan() / rn,
    )
}

/// Normal gravity magnitude (m/s²) at a geodetic position: Somigliana's formula
/// on the ellipsoid with the standard second-order height correction
/// (TR8350.2 eq. 4-3): γ_h = γ [1 − 2/a (1 + f + m − 2 f sin² L) h + 3 h²/a²].
pub fn normal_gravity_mps2(pos: &Geodetic) -> f64 {
    let s = pos.lat_rad.sin();
    normal_gravity_from_sin2(s * s, pos.height_m)
}

/// `m = ω² a² b / GM`, the ratio in the normal-gravity height correction.
const WGS84_M: f64 = WGS84_OMEGA_IE_RADPS
    * WGS84_OMEGA_IE_RADPS
    * WGS84_A_M
    * WGS84_A_M
    * (WGS84_A_M * (1.0 - WGS84_F))
    / WGS84_GM_M3PS2;

/// [`normal_gravity_mps2`] from `sin² L` (shared with the mechanization's
/// per-step Earth quantities so both give bit-identical gravity).
pub(crate) fn normal_gravity_from_sin2(s2: f64, h: f64) -> f64 {
    let gamma = WGS84_GAMMA_E_MPS2 * (1.0 + WGS84_SOMIGLIANA_K * s2) / (1.0 - WGS84_E2 * s2).sqrt();
    gamma
        * (1.0 - 2.0 / WGS84_A_M * (1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * s2) * h
            + 3.0 * h * h / (WGS84_A_M * WGS84_A_M))
}

/// Gravity vector in ENU, g^n = [0, 0, −γ_h] (the normal-gravity plumb line;
/// the ~1e-5 rad deflection of normal gravity with height is neglected).
pub fn gravity_n(pos: &Geodetic) -> Vec3<N> {
    Vec3::new(0.0, 0.0, -normal_gravity_mps2(pos))
}

/// Derivatives of the radii of curvature with latitude, `(dR_M/dL, dR_N/dL)` (m/rad):
/// `dR_M/dL = 3 a (1 − e²) e² sin L cos L / (1 − e² sin² L)^{5/2}`,
/// `dR_N/dL = a e² sin L cos L / (1 − e² sin² L)^{3/2}`.
pub fn radii_lat_derivatives_m_per_rad(lat_rad: f64) -> (f64, f64) {
    let (s, c) = lat_rad.sin_cos();
    let w = 1.0 - WGS84_E2 * s * s;
    let drm = 3.0 * WGS84_A_M * (1.0 - WGS84_E2) * WGS84_E2 * s * c / w.powf(2.5);
    let drn = WGS84_A_M * WGS84_E2 * s * c / w.powf(1.5);
    (drm, drn)
}

/// Partial derivatives of [`normal_gravity_mps2`]: `(∂γ/∂L (m/s² per rad), ∂γ/∂h (1/s²))`.
/// Needed by the error-state model's gravity coupling `∂g^n/∂(L, h)`.
pub fn normal_gravity_partials(pos: &Geodetic) -> (f64, f64) {
    let (s, c) = pos.lat_rad.sin_cos();
    let s2 = s * s;
    let ds2 = 2.0 * s * c;
    let w = 1.0 - WGS84_E2 * s2;
    let gamma0 = WGS84_GAMMA_E_MPS2 * (1.0 + WGS84_SOMIGLIANA_K * s2) / w.sqrt();
    let dgamma0 = WGS84_GAMMA_E_MPS2
        * (WGS84_SOMIGLIANA_K * ds2 / w.sqrt()
            + (1.0 + WGS84_SOMIGLIANA_K * s2) * 0.5 * WGS84_E2 * ds2 / w.powf(1.5));
    let h = pos.height_m;
    let c1 = 2.0 / WGS84_A_M * (1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * s2);
    let dc1 = 2.0 / WGS84_A_M * (-2.0 * WGS84_F * ds2);
    let a2 = WGS84_A_M * WGS84_A_M;
    let factor = 1.0 - c1 * h + 3.0 * h * h / a2;
    let d_lat = dgamma0 * factor + gamma0 * (-dc1 * h);
    let d_h = gamma0 * (-c1 + 6.0 * h / a2);
    (d_lat, d_h)
}

/// Rates of the geodetic coordinates for a velocity over the Earth:
/// `[dL/dt, dλ/dt, dh/dt] = [v_N/(R_M+h), v_E/((R_N+h) cos L), v_U]`.
pub fn position_rates(pos: &Geodetic, v_n: &Vec3<N>) -> [f64; 3] {
    let rm = meridian_radius_m(pos.lat_rad) + pos.height_m;
    let rn = transverse_radius_m(pos.lat_rad) + pos.height_m;
    [v_n.y() / rm, v_n.x() / (rn * pos.lat_rad.cos()), v_n.z()]
}
