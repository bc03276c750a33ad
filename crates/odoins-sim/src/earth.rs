//! The simulator's own WGS-84 Earth model.
//!
//! Written independently of `odoins-strapdown` (the mechanization under test
//! must not grade its own homework). The *model* is deliberately the same one
//! the mechanization uses: geodetic latitude, WGS-84 radii of curvature, the
//! geographic (ENU) transport rate and Somigliana normal gravity with the
//! second-order height correction, acting along the ellipsoid normal. With a
//! different gravity model the strapdown comparison would measure the model
//! difference, not the integration error.
//!
//! Constants: NIMA TR8350.2 (WGS-84, 3rd ed.), Tables 3.1 and 3.3; here the
//! polar normal gravity γ_p is the primary constant and Somigliana's `k` is
//! derived from it, so a typo in one table entry shows up as a mismatch.

use nalgebra::{Matrix3, Vector3};

/// Semi-major axis a (m).
pub const A_M: f64 = 6_378_137.0;
/// Inverse flattening 1/f.
pub const INV_F: f64 = 298.257_223_563;
/// Earth rotation rate ω_ie (rad/s).
pub const OMEGA_IE_RADPS: f64 = 7.292_115e-5;
/// Geocentric gravitational constant GM (m³/s²).
pub const GM_M3PS2: f64 = 3.986_004_418e14;
/// Normal gravity at the equator γ_e (m/s²).
pub const GAMMA_EQUATOR_MPS2: f64 = 9.780_325_335_9;
/// Normal gravity at the poles γ_p (m/s²).
pub const GAMMA_POLE_MPS2: f64 = 9.832_184_937_8;
/// Standard gravity g₀ (m/s²), used only to convert µg to m/s² at the edges.
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;

/// Flattening f.
pub fn flattening() -> f64 {
    1.0 / INV_F
}

/// First eccentricity squared e² = 2f − f².
pub fn ecc2() -> f64 {
    let f = flattening();
    2.0 * f - f * f
}

/// Geodetic position of a truth sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Position {
    /// Geodetic latitude (rad), north positive.
    pub lat_rad: f64,
    /// Longitude (rad), east positive.
    pub lon_rad: f64,
    /// Height above the WGS-84 ellipsoid (m).
    pub height_m: f64,
}

impl Position {
    /// From degrees and metres.
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            height_m,
        }
    }
}

/// `(R_M, R_N)`: meridian and prime-vertical radii of curvature (m).
///
/// `R_N = a / W`, `R_M = R_N (1 − e²) / W²` with `W = √(1 − e² sin² L)`.
pub fn radii_m(lat_rad: f64) -> (f64, f64) {
    radii_from_sin(lat_rad.sin())
}

fn radii_from_sin(s: f64) -> (f64, f64) {
    let e2 = ecc2();
    let w2 = 1.0 - e2 * s * s;
    let r_n = A_M / w2.sqrt();
    (r_n * (1.0 - e2) / w2, r_n)
}

/// Earth rate resolved in ENU, `[0, ω cos L, ω sin L]`.
pub fn earth_rate_n(lat_rad: f64) -> Vector3<f64> {
    Vector3::new(
        0.0,
        OMEGA_IE_RADPS * lat_rad.cos(),
        OMEGA_IE_RADPS * lat_rad.sin(),
    )
}

/// Transport rate of the ENU frame over the Earth, `ω_en^n`, for a velocity
/// `v^n = [v_E, v_N, v_U]` at `pos`:
/// `[−v_N/(R_M+h), v_E/(R_N+h), v_E tan L/(R_N+h)]`.
pub fn transport_rate_n(pos: &Position, v_n: &Vector3<f64>) -> Vector3<f64> {
    let (r_m, r_n) = radii_m(pos.lat_rad);
    let east = v_n.x / (r_n + pos.height_m);
    Vector3::new(
        -v_n.y / (r_m + pos.height_m),
        east,
        east * pos.lat_rad.tan(),
    )
}

/// Rates of the geodetic coordinates, `[dL/dt, dλ/dt, dh/dt]`, for an ENU velocity.
pub fn position_rate(pos: &Position, v_n: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = pos.lat_rad.sin_cos();
    let (r_m, r_n) = radii_from_sin(s);
    Vector3::new(
        v_n.y / (r_m + pos.height_m),
        v_n.x / ((r_n + pos.height_m) * c),
        v_n.z,
    )
}

/// Normal gravity magnitude (m/s²): Somigliana's closed formula on the
/// ellipsoid, `γ = (a γ_e cos² L + b γ_p sin² L) / √(a² cos² L + b² sin² L)`,
/// times the second-order free-air factor
/// `1 − 2h/a (1 + f + m − 2 f sin² L) + 3 h²/a²` (TR8350.2 eq. 4-3),
/// `m = ω² a² b / GM`.
pub fn normal_gravity_mps2(pos: &Position) -> f64 {
    let (s, c) = pos.lat_rad.sin_cos();
    gravity_from_sin_cos(s, c, pos.height_m)
}

fn gravity_from_sin_cos(s: f64, c: f64, h: f64) -> f64 {
    let b = A_M * (1.0 - flattening());
    let (s2, c2) = (s * s, c * c);
    let gamma0 = (A_M * GAMMA_EQUATOR_MPS2 * c2 + b * GAMMA_POLE_MPS2 * s2)
        / (A_M * A_M * c2 + b * b * s2).sqrt();
    let m = OMEGA_IE_RADPS * OMEGA_IE_RADPS * A_M * A_M * b / GM_M3PS2;
    let f = flattening();
    gamma0 * (1.0 - 2.0 * h / A_M * (1.0 + f + m - 2.0 * f * s2) + 3.0 * h * h / (A_M * A_M))
}

/// `ω_ie^n`, `ω_en^n` and `g^n` at one position and velocity: the same
/// formulas as [`earth_rate_n`], [`transport_rate_n`] and [`gravity_n`], with
/// the latitude's sine and cosine computed once (the simulator evaluates
/// these several times per sample; the trigonometry dominated its profile).
pub fn navigation_terms(
    pos: &Position,
    v_n: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let (s, c) = pos.lat_rad.sin_cos();
    let (r_m, r_n) = radii_from_sin(s);
    let east = v_n.x / (r_n + pos.height_m);
    (
        Vector3::new(0.0, OMEGA_IE_RADPS * c, OMEGA_IE_RADPS * s),
        Vector3::new(-v_n.y / (r_m + pos.height_m), east, east * (s / c)),
        Vector3::new(0.0, 0.0, -gravity_from_sin_cos(s, c, pos.height_m)),
    )
}

/// Gravity (plumb line along the ellipsoid normal) in ENU, `[0, 0, −γ]`.
pub fn gravity_n(pos: &Position) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -normal_gravity_mps2(pos))
}

/// Earth-centred Earth-fixed coordinates of a geodetic position (m).
pub fn to_ecef_m(pos: &Position) -> Vector3<f64> {
    let (_, r_n) = radii_m(pos.lat_rad);
    let (sl, cl) = pos.lat_rad.sin_cos();
    let (so, co) = pos.lon_rad.sin_cos();
    let h = pos.height_m;
    Vector3::new(
        (r_n + h) * cl * co,
        (r_n + h) * cl * so,
        (r_n * (1.0 - ecc2()) + h) * sl,
    )
}

/// `C_n^e`: the columns are the East, North and Up unit vectors in ECEF.
pub fn c_n_e(pos: &Position) -> Matrix3<f64> {
    let (sl, cl) = pos.lat_rad.sin_cos();
    let (so, co) = pos.lon_rad.sin_cos();
    Matrix3::new(-so, -sl * co, cl * co, co, -sl * so, cl * so, 0.0, cl, sl)
}
