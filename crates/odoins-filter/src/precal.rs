//! Analytic pre-calibration of the odometer scale factor `k` and the mounting
//! angles `αx, αz` (the paper's eqs. 21–23 and 31–33), as a linear least-squares
//! fit over every constant-attitude (TYPE1) window.
//!
//! ## Derivation (the form used here)
//! In a window of constant attitude (`ω_nb^b = 0`) the lever-arm term of eq. (16)
//! vanishes and the IMU velocity in the body frame is the odometer reading along
//! the odometer's forward axis, `v^b = k y u` with `u = C_m^b e₂ =
//! [−cos αx sin αz, cos αx cos αz, sin αx]ᵀ` (eq. 7). Write `w = k u` (shared by
//! all windows). The full velocity equation resolved in the (non-rotating
//! relative to n) body frame is
//!
//! `v̇^b = f̃^b − b_a + C_n^b g^n − (2ω_ie^b + ω_en^b) × v^b`,
//!
//! with `f̃^b` the accelerometer output. Integrating twice from the window start,
//! with `P(t) = ∫∫ f̃^b`, `D(t) = ∫ y` (the odometer distance) and `E(t) = ∫ D`:
//!
//! `P(t) = w D(t) − c t²/2 − v^b(t₀) t + a + (2Ω × w) E(t)`
//!
//! where `c = C_n^b g^n − b_a` is constant per window, `v^b(t₀)` is the unknown
//! initial velocity and `Ω ≈ ω_ie^b + ω_en^b` is taken as the window's mean gyro
//! rate (at constant attitude the gyro sees exactly that plus its drift). So per
//! window the unknown constants enter as a quadratic polynomial in time; they
//! are eliminated exactly by projecting `P`, `D` and `E` onto the complement of
//! `{1, t, t²}` (Frisch–Waugh), and `w` is the least-squares slope of the
//! projected `P` against the projected `D`, pooled over all windows. The
//! Coriolis term (≈ 1.5e-3 m/s² at 10 m/s: several arcmin of direction if
//! ignored) is removed by a second pass with the first-pass `w`.
//!
//! Then `k = |w|`, `αx = asin(w_z/|w|)`, `αz = atan2(−w_x, w_y)`.
//! Only what survives the projection informs `w`: the part of the distance that
//! is not a quadratic of time, i.e. a changing acceleration (jerk, `ḟ^b ≠ 0`),
//! which is the paper's TYPE1 condition.
//!
//! The double-integral (position) form is preferred to the velocity form
//! because its regressor `D` is integrated odometer output: its noise is a
//! random walk of ~mm, so the errors-in-variables bias of the slope is ~1e-6,
//! where regressing on the raw speed `y` would bias `k` by σ_y²/var(ỹ) ≈ 1e-4.
//!
//! ## Indistinguishable set (Theorem 1, remark 2)
//! Only `w = k u` is identified. `(−k, −u)` gives the same `w`, and `u` itself
//! is reached by `(αx, αz)` and `(π − αx, αz + π)`. The small-angle prior picks
//! `k > 0` and `|αx| ≤ π/2` (the principal `asin`), which is unique.
//!
//! ## Errata
//! - Eq. (32) is inverted relative to eq. (31): from `k C_m^b α = β` with a unit
//!   vector `C_m^b e₂`, `k = |β| / |α|`, not `|α| / |β|`.
//! - Eq. (20) writes `C_b^n g^n`: gravity must be resolved in the body frame,
//!   `C_n^b g^n`.
//! - The double integral of eq. (31) needs `ẏ(t₀)` (and the paper's `β` drops the
//!   gravity/bias constant by subtracting `f^b(t₀)(t − t₀)`, which holds only if
//!   `f^b(t₀)` is noise-free); here all such constants are fitted, not assumed.

use odoins_attitude::frame::B;
use odoins_attitude::{MountingAngles, Vec3};
use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::error::FilterError;

/// Shortest window (samples) that is used; shorter ones are skipped.
pub const MIN_WINDOW_SAMPLES: usize = 20;

/// The pre-calibration result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreCalibration {
    /// Odometer scale factor `k` (eq. 4; the paper's 0.002 error is `k = 1.002`).
    pub k: f64,
    /// Mounting angles; `αy` is unobservable and reported as 0.
    pub mounting: MountingAngles,
    /// The identified vector `w = k C_m^b e₂` in the body frame.
    pub w_b: Vec3<B>,
    /// Formal 1σ of `k` from the fit residuals, treating them as white (they
    /// are not: integrated noise is correlated, so this is optimistic).
    pub formal_sigma_k: f64,
    /// Formal 1σ of αx (rad), same caveat.
    pub formal_sigma_alpha_x_rad: f64,
    /// Formal 1σ of αz (rad), same caveat.
    pub formal_sigma_alpha_z_rad: f64,
    /// Windows used.
    pub windows_used: usize,
    /// Samples used.
    pub samples_used: usize,
    /// RMS of the fit residual of `P` (m).
    pub rms_residual_m: f64,
}

/// Per-window projected series: `D̃`, `Ẽ`, `P̃` and the window's mean gyro rate.
struct WindowFit {
    d: Vec<f64>,
    e: Vec<f64>,
    p: Vec<[f64; 3]>,
    omega_b: [f64; 3],
}

/// Orthonormal basis of `{1, t, t²}` over `n` equally spaced samples (Gram–Schmidt on a
/// centred, scaled time, so it stays well conditioned for long windows).
fn quadratic_basis(n: usize) -> [Vec<f64>; 3] {
    let mid = (n as f64 - 1.0) / 2.0;
    let scale = if mid > 0.0 { 1.0 / mid } else { 1.0 };
    let mut basis: [Vec<f64>; 3] = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let [b0, b1, b2] = &mut basis;
    for (i, ((x0, x1), x2)) in b0
        .iter_mut()
        .zip(b1.iter_mut())
        .zip(b2.iter_mut())
        .enumerate()
    {
        let s = (i as f64 - mid) * scale;
        *x0 = 1.0;
        *x1 = s;
        *x2 = s * s;
    }
    for j in 0..3 {
        for m in 0..j {
            let (done, rest) = basis.split_at_mut(j);
            let dot: f64 = done[m].iter().zip(rest[0].iter()).map(|(a, b)| a * b).sum();
            for (r, d) in rest[0].iter_mut().zip(done[m].iter()) {
                *r -= dot * d;
            }
        }
        let norm = basis[j].iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in basis[j].iter_mut() {
            *x /= norm;
        }
    }
    basis
}

fn project_out(basis: &[Vec<f64>; 3], x: &mut [f64]) {
    for q in basis {
        let dot: f64 = q.iter().zip(x.iter()).map(|(a, b)| a * b).sum();
        for (xi, qi) in x.iter_mut().zip(q.iter()) {
            *xi -= dot * qi;
        }
    }
}

pub(crate) fn validate_inputs(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
) -> Result<(), FilterError> {
    if imu.len() != odo_speed_mps.len() {
        return Err(FilterError::LengthMismatch {
            imu: imu.len(),
            odo: odo_speed_mps.len(),
        });
    }
    for (index, (m, y)) in imu.iter().zip(odo_speed_mps).enumerate() {
        if !(m.dtheta_b.is_finite() && m.dv_b.is_finite() && y.is_finite()) {
            return Err(FilterError::NonFiniteInput { index });
        }
    }
    Ok(())
}

/// Solves for `k`, `αx`, `αz` from the TYPE1 windows (`[start, end)` ranges of
/// IMU increment indices; increment `i` covers `(t_{i−1}, t_i]` and
/// `odo_speed_mps[i]` is the mean odometer speed over that interval).
///
/// Windows shorter than [`MIN_WINDOW_SAMPLES`] are skipped.
pub fn precalibrate(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    windows: &[(usize, usize)],
) -> Result<PreCalibration, FilterError> {
    validate_inputs(imu, odo_speed_mps)?;
    let h = dt.seconds();
    let mut fits = Vec::with_capacity(windows.len());
    for (window, &(start, end)) in windows.iter().enumerate() {
        if start > end || end > imu.len() {
            return Err(FilterError::WindowOutOfRange {
                window,
                start,
                end,
                len: imu.len(),
            });
        }
        let n = end - start;
        if n < MIN_WINDOW_SAMPLES {
            continue;
        }
        // Cumulative integrals at the sample epochs t_start..t_end (n + 1 points,
        // the first at the window's opening epoch where all are zero).
        let mut d = Vec::with_capacity(n + 1);
        let mut e = Vec::with_capacity(n + 1);
        let mut p = Vec::with_capacity(n + 1);
        let (mut v, mut pp, mut dd, mut ee) = ([0.0; 3], [0.0; 3], 0.0, 0.0);
        d.push(0.0);
        e.push(0.0);
        p.push([0.0; 3]);
        let mut theta = [0.0; 3];
        for i in start..end {
            let dv = imu[i].dv_b.to_array();
            let dth = imu[i].dtheta_b.to_array();
            for a in 0..3 {
                let v_new = v[a] + dv[a];
                // Trapezoid on V: exact for a specific force constant over the interval
                // up to O(h³ ḟ), far below the noise.
                pp[a] += 0.5 * (v[a] + v_new) * h;
                v[a] = v_new;
                theta[a] += dth[a];
            }
            let d_new = dd + odo_speed_mps[i] * h;
            ee += 0.5 * (dd + d_new) * h;
            dd = d_new;
            d.push(dd);
            e.push(ee);
            p.push(pp);
        }
        let basis = quadratic_basis(n + 1);
        project_out(&basis, &mut d);
        project_out(&basis, &mut e);
        for a in 0..3 {
            let mut col: Vec<f64> = p.iter().map(|x| x[a]).collect();
            project_out(&basis, &mut col);
            for (x, c) in p.iter_mut().zip(col) {
                x[a] = c;
            }
        }
        let span = n as f64 * h;
        fits.push(WindowFit {
            d,
            e,
            p,
            omega_b: [theta[0] / span, theta[1] / span, theta[2] / span],
        });
    }
    if fits.is_empty() {
        return Err(FilterError::NoCalibrationWindows {
            min_len: MIN_WINDOW_SAMPLES,
        });
    }
    let energy: f64 = fits.iter().flat_map(|f| f.d.iter()).map(|x| x * x).sum();
    // A detrended distance below ~1 mm RMS per window carries no information.
    let samples: usize = fits.iter().map(|f| f.d.len()).sum();
    if energy.is_nan() || energy <= 1e-6 * samples as f64 {
        return Err(FilterError::DegenerateCalibration { energy_m2: energy });
    }

    let solve = |w_prev: Option<[f64; 3]>| -> ([f64; 3], f64) {
        let mut num = [0.0; 3];
        for f in &fits {
            // Coriolis correction (2Ω × w) Ẽ with this window's Ω.
            let cor = match w_prev {
                Some(w) => {
                    let o = f.omega_b;
                    [
                        2.0 * (o[1] * w[2] - o[2] * w[1]),
                        2.0 * (o[2] * w[0] - o[0] * w[2]),
                        2.0 * (o[0] * w[1] - o[1] * w[0]),
                    ]
                }
                None => [0.0; 3],
            };
            for i in 0..f.d.len() {
                for a in 0..3 {
                    num[a] += f.d[i] * (f.p[i][a] - cor[a] * f.e[i]);
                }
            }
        }
        let w = [num[0] / energy, num[1] / energy, num[2] / energy];
        let mut ss = 0.0;
        for f in &fits {
            let o = f.omega_b;
            let cor = [
                2.0 * (o[1] * w[2] - o[2] * w[1]),
                2.0 * (o[2] * w[0] - o[0] * w[2]),
                2.0 * (o[0] * w[1] - o[1] * w[0]),
            ];
            for i in 0..f.d.len() {
                for a in 0..3 {
                    let r = f.p[i][a] - cor[a] * f.e[i] - w[a] * f.d[i];
                    ss += r * r;
                }
            }
        }
        (w, ss)
    };
    let (w0, _) = solve(None);
    let (w1, _) = solve(Some(w0));
    let (w, ss) = solve(Some(w1));

    let wv = Vec3::<B>::from_array(w);
    let k = wv.norm();
    let alpha_x = (w[2] / k).clamp(-1.0, 1.0).asin();
    let alpha_z = (-w[0]).atan2(w[1]);
    // Each of the 3 axes fits 1 pooled slope + 3 nuisance terms per window.
    let dof = (3 * samples).saturating_sub(3 + 9 * fits.len()).max(1);
    let s2 = ss / dof as f64;
    let sigma_w = (s2 / energy).sqrt();
    Ok(PreCalibration {
        k,
        mounting: MountingAngles::new(alpha_x, 0.0, alpha_z),
        w_b: wv,
        formal_sigma_k: sigma_w,
        formal_sigma_alpha_x_rad: sigma_w / k,
        formal_sigma_alpha_z_rad: sigma_w / (k * alpha_x.cos()),
        windows_used: fits.len(),
        samples_used: samples,
        rms_residual_m: (ss / (3 * samples) as f64).sqrt(),
    })
}
