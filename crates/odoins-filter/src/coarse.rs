//! Inertial-frame coarse alignment in motion (the paper's eqs. 24–29), with no
//! prior attitude.
//!
//! ## Method
//! Chain rule (eq. 26): `C_n^b(t) = C_{b(0)}^{b(t)} C_n^b(0) C_{n(t)}^{n(0)}`, with
//! `C_{b(t)}^{b(0)}` integrated from the gyro increments (eq. 27) and
//! `C_{n(t)}^{n(0)}` from `ω_in^n` (eq. 28): in the first pass `ω_ie^n` at the
//! known start location, in the later passes `ω_ie^n + ω_en^n` along the
//! odometer dead-reckoned track.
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
//! solution, which also dead-reckons the position so that `C_{n(t)}^{n(0)}`
//! includes the transport rate (see [`coarse_align`]'s passes); a third pass
//! repeats that with the second solution.
//!
//! A constant accelerometer bias enters `V` as `∫ C_b^{b(0)} dτ b_a`; it is
//! fitted jointly (alternating Wahba and linear least squares), since left in
//! it costs ~20′ of heading over 600 s.
//!
//! ## Accuracy (measured, `tests/it/filter.rs`)
//! The level axes are limited by the accelerometer bias, `≈ b_a / g` (0.34′ for
//! 100 µg; the joint fit does better on a drive with turns). Heading is
//! gyrocompassing: its floor is `≈ ε_E / (ω_ie cos L)`, ~6.5′ for a 0.02 °/h
//! drift at 45.75° N. On the default drive (seed 1) the coarse alignment over
//! the whole 600 s reaches level 0.08′, 0.08′ and heading 5.8′; the EKF refines both.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, B0, N, N0};
use odoins_attitude::{Dcm, NavAttitude, Vec3, VectorPair, rotation_vector_to_matrix, wahba};
use odoins_strapdown::earth::{earth_rate_n, gravity_n, position_rates, transport_rate_n};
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

fn epoch_ok(imu: &[ImuIncrement], i: usize, h: f64, cfg: &CoarseConfig) -> bool {
    let t = (i + 1) as f64 * h;
    let rate = imu[i].dtheta_b.norm() / h;
    let next_rate = imu.get(i + 1).map_or(0.0, |m| m.dtheta_b.norm() / h);
    (i + 1) % cfg.epoch_every_samples == 0
        && t >= cfg.min_epoch_time_s
        && rate < MAX_EPOCH_RATE_RADPS
        && next_rate < MAX_EPOCH_RATE_RADPS
}

fn count_epochs(imu: &[ImuIncrement], h: f64, end: usize, cfg: &CoarseConfig) -> usize {
    (0..end).filter(|&i| epoch_ok(imu, i, h, cfg)).count()
}

/// One pass over the data and one Wahba solution. Without a prior attitude
/// the n frame is taken as fixed on the Earth (`ω_in = ω_ie`, no Coriolis
/// term); with one (`c_n0_b0` = the previous pass's `C_{n(0)}^{b(0)}`) the
/// trajectory is dead-reckoned from the odometer, `v^n = C_b^n v^b`, so that
/// `C_{n(t)}^{n(0)}` includes the transport rate and gravity and Earth rate follow
/// the position. That matters for heading: over the 600 s drive the plumb line
/// turns by ~1.5e-4 rad with the position while Earth rotation turns it by
/// only ~0.03 rad, so ignoring it costs ~5e-3 rad (~17′) of heading.
#[allow(clippy::too_many_arguments)]
fn solve_pass(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    h: f64,
    end: usize,
    k: f64,
    u: &Vector3<f64>,
    cfg: &CoarseConfig,
    c_n0_b0: Option<&Matrix3<f64>>,
) -> Result<Matrix3<f64>, FilterError> {
    let mut pairs: Vec<VectorPair<N0, B0>> = Vec::with_capacity(end / cfg.epoch_every_samples + 1);
    // A(t) = ∫ C_b^{b0} dτ: how a constant accelerometer bias enters V.
    let mut a_int: Vec<Matrix3<f64>> = Vec::with_capacity(end / cfg.epoch_every_samples + 1);
    let mut a_acc = Matrix3::<f64>::zeros();
    let mut c_b_b0 = Matrix3::<f64>::identity();
    let mut c_n_n0 = Matrix3::<f64>::identity();
    let mut pos = cfg.location;
    let mut int_f = Vector3::zeros();
    // ∫ C_n^{n0} (ω_ie^n × v^n − g^n) dτ, the right-hand side in n(0).
    let mut int_rhs = Vector3::zeros();
    let v_b_0 = u * (k * odo_speed_mps[0]);
    let mut prev_dtheta = Vector3::zeros();
    let c_b0_n0 = c_n0_b0.map(|c| c.transpose());
    // The navigation frame turns at ~1e-5 rad/s and gravity and Earth rate
    // change with the position over kilometres: they are updated per block
    // of samples (0.1 s at 100 Hz), with the block-mean velocity, while the
    // body attitude and the specific-force integral run at the full rate.
    let mut block_v_b0 = Vector3::zeros();
    let mut block_n = 0usize;
    for i in 0..end {
        let dth = *imu[i].dtheta_b.as_vector();
        let dv = *imu[i].dv_b.as_vector();
        // Rotation (½ Δθ×Δv) compensation of the velocity increment.
        int_f += c_b_b0 * (dv + 0.5 * dth.cross(&dv));
        a_acc += c_b_b0 * h;
        // Trapezoid over the interval of the b(0)-frame odometer velocity.
        let v_b0_start = c_b_b0 * (u * (k * odo_speed_mps[i]));
        let coning = prev_dtheta.cross(&dth) / 12.0;
        c_b_b0 *= rotation_vector_to_matrix(&(dth + coning));
        prev_dtheta = dth;
        let v_b0_end = c_b_b0 * (u * (k * odo_speed_mps[i]));
        block_v_b0 += 0.5 * (v_b0_start + v_b0_end);
        block_n += 1;
        let epoch = epoch_ok(imu, i, h, cfg);
        if block_n == COARSE_BLOCK_SAMPLES || epoch || i + 1 == end {
            let tb = block_n as f64 * h;
            let omega_ie_n = *earth_rate_n(pos.lat_rad).as_vector();
            let g_n = *gravity_n(&pos).as_vector();
            let (v_n, omega_in_n) = match c_b0_n0 {
                Some(c_b0_n0) => {
                    let v_n = Vec3::<N>::from_vector(
                        c_n_n0.transpose() * c_b0_n0 * (block_v_b0 / block_n as f64),
                    );
                    let omega_en_n = *transport_rate_n(&pos, &v_n).as_vector();
                    (Some(v_n), omega_ie_n + omega_en_n)
                }
                None => (None, omega_ie_n),
            };
            let cor_n = v_n.map_or(Vector3::zeros(), |v| omega_ie_n.cross(v.as_vector()));
            let c_mid = c_n_n0 * rotation_vector_to_matrix(&(omega_in_n * (0.5 * tb)));
            int_rhs += c_mid * (cor_n - g_n) * tb;
            c_n_n0 *= rotation_vector_to_matrix(&(omega_in_n * tb));
            if let Some(v) = v_n {
                let rates = position_rates(&pos, &v);
                pos.lat_rad += rates[0] * tb;
                pos.lon_rad += rates[1] * tb;
                pos.height_m += rates[2] * tb;
            }
            block_v_b0 = Vector3::zeros();
            block_n = 0;
        }
        if epoch {
            let t = (i + 1) as f64 * h;
            // Odometer speed at the epoch: mean of the two adjacent intervals.
            let y_next = odo_speed_mps
                .get(i + 1)
                .copied()
                .unwrap_or(odo_speed_mps[i]);
            let y_now = 0.5 * (odo_speed_mps[i] + y_next);
            let v_t_b0 = c_b_b0 * (u * (k * y_now));
            pairs.push(VectorPair {
                from: Vec3::<N0>::from_vector(int_rhs),
                to: Vec3::<B0>::from_vector(int_f - (v_t_b0 - v_b_0)),
                // |V| grows ∝ t: equalise the epochs.
                weight: 1.0 / (t * t),
            });
            a_int.push(a_acc);
        }
    }
    // V = C G + A b_a: alternate Wahba for C with linear least squares for b_a.
    // A horizontal bias grows linearly in V where the Earth-rotation part of G
    // grows quadratically, so left in it would bias heading by
    // ≈ 2 b_a / (g ω_ie cos L T) (~20′ for 100 µg over 600 s); fitted, it only
    // trades against tilt (b_a/g), the classical level-bias ambiguity.
    let n_pairs = pairs.len();
    let err = |source| FilterError::CoarseAlignment {
        epochs: n_pairs,
        source,
    };
    let raw: Vec<Vector3<f64>> = pairs.iter().map(|p| *p.to.as_vector()).collect();
    let mut c = wahba(&pairs).map_err(err)?.into_matrix();
    let mut normal = Matrix3::<f64>::zeros();
    for (p, a) in pairs.iter().zip(&a_int) {
        normal += p.weight * a.transpose() * a;
    }
    let Some(normal_inv) = normal.try_inverse() else {
        return Ok(c);
    };
    for _ in 0..COARSE_BIAS_ITERATIONS {
        let mut rhs = Vector3::zeros();
        for ((p, a), v) in pairs.iter().zip(&a_int).zip(&raw) {
            rhs += p.weight * a.transpose() * (v - c * p.from.as_vector());
        }
        let b_a = normal_inv * rhs;
        for ((p, a), v) in pairs.iter_mut().zip(&a_int).zip(&raw) {
            p.to = Vec3::from_vector(v - a * b_a);
        }
        c = wahba(&pairs).map_err(err)?.into_matrix();
    }
    Ok(c)
}

/// Samples per navigation-frame block (see `solve_pass`).
const COARSE_BLOCK_SAMPLES: usize = 10;

/// Alternations of the Wahba / accelerometer-bias fit.
const COARSE_BIAS_ITERATIONS: usize = 20;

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
    let u = *u_b.as_vector();
    let c1 = solve_pass(imu, odo_speed_mps, h, end, k, &u, cfg, None)?;
    let c2 = solve_pass(imu, odo_speed_mps, h, end, k, &u, cfg, Some(&c1))?;
    let (c3, epochs_used) = {
        let c = solve_pass(imu, odo_speed_mps, h, end, k, &u, cfg, Some(&c2))?;
        (c, count_epochs(imu, h, end, cfg))
    };
    // C_{n(0)}^{b(0)} = C_n^b(0): transpose for C_b^n(0).
    let c_b_n0: Dcm<B, N> = Dcm::from_matrix_orthonormalized(c3.transpose());
    Ok(CoarseAlignment {
        c_b_n0,
        attitude0: NavAttitude::from_dcm(&c_b_n0),
        epochs_used,
        duration_s: end as f64 * h,
    })
}
