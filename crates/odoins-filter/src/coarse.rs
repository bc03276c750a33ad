//! Inertial-frame coarse alignment in motion (the paper's eqs. 24–29), with no
//! prior attitude.
//!
//! ## Method
//! Chain rule (eq. 26): `C_n^b(t) = C_{b(0)}^{b(t)} C_n^b(0) C_{n(t)}^{n(0)}`, with
//! `C_{b(t)}^{b(0)}` integrated from the gyro increments (eq. 27) and
//! `C_{n(t)}^{n(0)} = exp([ω_ie^n×] t)` (eq. 28 at a known, fixed location; the
//! transport rate, ~1e-6 rad/s at 10 m/s, is neglected).
//!
//! Instead of eq. (29)'s derivative `ẏ` this uses the exact velocity (integrated)
//! identity. With `v^b = C_n^b v^n`,
//! `d/dt (C_b^{b(0)} v^b) = C_b^{b(0)} (v̇^b + ω_ib^b × v^b)` and
//! `f^b − (v̇^b + ω_ib^b × v^b) = C_n^b (ω_ie^n × v^n − g^n)`, so
//!
//! `V(t) := ∫₀ᵗ C_b^{b(0)} f^b dτ − (C_{b(t)}^{b(0)} v^b(t) − v^b(0))
//!        = C_{n(0)}^{b(0)} [ −∫₀ᵗ C_{n(τ)}^{n(0)} g^n dτ + ω_ie^{n} × ∫₀ᵗ C_{n(τ)}^{n(0)} v^n dτ ]`.
//!
//! (`ω_ie^n` is invariant under `C_{n(τ)}^{n(0)}`, a rotation about itself.) The
//! vehicle's own acceleration is cancelled by the odometer velocity
//! `v^b = k y C_m^b e₂` (eq. 16 without the lever-arm term: epochs are taken only
//! where the body is not rotating, so `ω_nb^b × l^b` vanishes). The vector pairs
//! `(−∫ C g, V)` at many epochs form Wahba's problem for `C_{n(0)}^{b(0)}`
//! (Lemma 1; `g` in the inertial frame traces a cone, so any two epochs are
//! non-collinear). The small Coriolis term `ω_ie × ∫ C v` (≈ 7e-4 m/s² at 10 m/s)
//! needs the attitude itself: it is added in a second pass with the first-pass
//! solution.
//!
//! ## Accuracy
//! The level axes are limited by the accelerometer bias, `≈ b_a / g` (0.34′ for
//! 100 µg). Heading is gyrocompassing: its floor is `≈ ε_E / (ω_ie cos L)`, ~6.5′
//! for a 0.02 °/h drift at 45.75° N while stationary (turns modulate the drift in
//! the inertial frame and can do better); the EKF refines both.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, B0, N, N0};
use odoins_attitude::{Dcm, NavAttitude, Vec3, VectorPair, rotation_vector_to_matrix, wahba};
use odoins_strapdown::earth::{earth_rate_n, gravity_n};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::error::FilterError;
use crate::precal::validate_inputs;

/// Body rate (rad/s) above which an epoch is not used (lever-arm term not negligible).
pub const MAX_EPOCH_RATE_RADPS: f64 = 2e-3;

/// Result of the inertial-frame coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseAlignment {
    /// `C_b^n` at the first epoch (t = 0, before increment 0).
    pub c_b_n0: Dcm<B, N>,
    /// The same as navigation angles.
    pub attitude0: NavAttitude,
    /// Vector pairs used.
    pub epochs_used: usize,
    /// Time span of data used (s).
    pub duration_s: f64,
}

/// Settings of the coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CoarseConfig {
    /// Known location (latitude and height matter).
    pub location: Geodetic,
    /// Use data up to this increment index (exclusive); `None` = all.
    pub end_index: Option<usize>,
    /// Spacing of the vector-pair epochs (samples).
    pub epoch_every_samples: usize,
    /// Do not use epochs before this time (s): `V(t)` grows ∝ t, so the first
    /// seconds carry mostly noise.
    pub min_epoch_time_s: f64,
}

/// `exp([ω_ie^n ×] t)` applied in closed form: `C_{n(t)}^{n(0)}`.
fn c_n_n0(omega_ie_n: &Vector3<f64>, t: f64) -> Matrix3<f64> {
    rotation_vector_to_matrix(&(omega_ie_n * t))
}

/// Coarse alignment from the start of the data.
///
/// `k` and `u_b = C_m^b e₂` come from the pre-calibration ([`crate::precal`]):
/// they turn the odometer speed into the body velocity that cancels the
/// vehicle's acceleration.
pub fn coarse_align(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    k: f64,
    u_b: &Vec3<B>,
    cfg: &CoarseConfig,
) -> Result<CoarseAlignment, FilterError> {
    validate_inputs(imu, odo_speed_mps)?;
    let end = cfg.end_index.unwrap_or(imu.len()).min(imu.len());
    if end < 2 {
        return Err(FilterError::TooFewSamples {
            needed: 2,
            got: end,
        });
    }
    if cfg.epoch_every_samples == 0 {
        return Err(FilterError::InvalidConfig {
            field: "epoch_every_samples",
            value: 0.0,
        });
    }
    let h = dt.seconds();
    let omega_ie_n = *earth_rate_n(cfg.location.lat_rad).as_vector();
    let g_n = *gravity_n(&cfg.location).as_vector();
    let u = *u_b.as_vector();

    // Pass over the data: V, G = ∫ C_n^{n0} g, X = ∫ C_b^{b0} v^b (b0-frame, for Coriolis).
    struct Epoch {
        v_b0: Vector3<f64>,
        g_n0: Vector3<f64>,
        x_b0: Vector3<f64>,
        t: f64,
    }
    let mut epochs: Vec<Epoch> = Vec::with_capacity(end / cfg.epoch_every_samples + 1);
    let mut c_b_b0 = Matrix3::<f64>::identity();
    let mut int_f = Vector3::zeros();
    let mut int_g = Vector3::zeros();
    let mut int_x = Vector3::zeros();
    // v^b(0): mean of the first interval's odometer reading (the initial epoch's best guess).
    let v_b_0 = u * (k * odo_speed_mps[0]);
    let mut v_prev_b0 = v_b_0;
    let mut prev_dtheta = Vector3::zeros();
    for i in 0..end {
        let dth = *imu[i].dtheta_b.as_vector();
        let dv = *imu[i].dv_b.as_vector();
        // Rotation (½ Δθ×Δv) compensation of the velocity increment, then the
        // attitude with a two-sample coning term.
        int_f += c_b_b0 * (dv + 0.5 * dth.cross(&dv));
        let t_mid = (i as f64 + 0.5) * h;
        int_g += c_n_n0(&omega_ie_n, t_mid) * g_n * h;
        let coning = prev_dtheta.cross(&dth) / 12.0;
        c_b_b0 *= rotation_vector_to_matrix(&(dth + coning));
        prev_dtheta = dth;
        let v_now_b0 = c_b_b0 * (u * (k * odo_speed_mps[i]));
        int_x += 0.5 * (v_prev_b0 + v_now_b0) * h;
        v_prev_b0 = v_now_b0;
        let t = (i + 1) as f64 * h;
        if (i + 1) % cfg.epoch_every_samples == 0 && t >= cfg.min_epoch_time_s {
            let rate = dth.norm() / h;
            let next_rate = imu.get(i + 1).map_or(0.0, |m| m.dtheta_b.norm() / h);
            if rate < MAX_EPOCH_RATE_RADPS && next_rate < MAX_EPOCH_RATE_RADPS {
                // Odometer speed at the epoch: mean of the two adjacent intervals.
                let y_now = 0.5
                    * (odo_speed_mps[i]
                        + odo_speed_mps
                            .get(i + 1)
                            .copied()
                            .unwrap_or(odo_speed_mps[i]));
                let v_t_b0 = c_b_b0 * (u * (k * y_now));
                epochs.push(Epoch {
                    v_b0: int_f - (v_t_b0 - v_b_0),
                    g_n0: int_g,
                    x_b0: int_x,
                    t,
                });
            }
        }
    }
    let solve = |c_prev: Option<&Matrix3<f64>>| -> Result<Matrix3<f64>, FilterError> {
        let pairs: Vec<VectorPair<N0, B0>> = epochs
            .iter()
            .map(|ep| {
                // Model: V = C_{n0}^{b0} (−G) + (C_{n0}^{b0} ω_ie) × X.
                let cor = match c_prev {
                    Some(c) => (c * omega_ie_n).cross(&ep.x_b0),
                    None => Vector3::zeros(),
                };
                VectorPair {
                    from: Vec3::<N0>::from_vector(-ep.g_n0),
                    to: Vec3::<B0>::from_vector(ep.v_b0 - cor),
                    weight: 1.0 / (ep.t * ep.t),
                }
            })
            .collect();
        wahba(&pairs)
            .map(|c| c.into_matrix())
            .map_err(|source| FilterError::CoarseAlignment {
                epochs: pairs.len(),
                source,
            })
    };
    let c1 = solve(None)?;
    let c2 = solve(Some(&c1))?;
    let c3 = solve(Some(&c2))?;
    // C_{n(0)}^{b(0)} = C_n^b(0): transpose for C_b^n(0).
    let c_b_n0: Dcm<B, N> = Dcm::from_matrix_orthonormalized(c3.transpose());
    Ok(CoarseAlignment {
        c_b_n0,
        attitude0: NavAttitude::from_dcm(&c_b_n0),
        epochs_used: epochs.len(),
        duration_s: end as f64 * h,
    })
}
