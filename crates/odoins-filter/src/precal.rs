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
//! with `f̃^b` the accelerometer output. Integrating once from the window
//! start, with `V(t) = ∫ f̃^b` and `D(t) = ∫ y` (the odometer distance):
//!
//! `V(t) = w y(t) − c t − v^b(t₀) + (2Ω × w) D(t)`
//!
//! where `c = C_n^b g^n − b_a` is constant per window, `v^b(t₀)` is the unknown
//! initial velocity and `Ω ≈ ω_ie^b + ω_en^b` is taken as the window's mean gyro
//! rate (at constant attitude the gyro sees exactly that plus its drift). Every
//! quantity is used as its mean over each IMU interval (the odometer gives
//! interval means), which keeps the relation exact. Per window the unknown
//! constants enter as a straight line in time; they are eliminated exactly by
//! projecting `V`, `y` and `D` onto the complement of `{1, t}` (Frisch–Waugh),
//! and `w` is the least-squares slope of the projected `V` against the projected
//! `y`, pooled over all windows. The Coriolis term (≈ 1.5e-3 m/s² at 10 m/s:
//! several arcmin of direction if ignored) is removed by further passes with
//! the previous `w`.
//!
//! Then `k = |w|`, `αx = asin(w_z/|w|)`, `αz = atan2(−w_x, w_y)`.
//! Only what survives the projection informs `w`: the part of the speed that
//! is not linear in time, i.e. a changing acceleration (jerk, `ḟ^b ≠ 0`),
//! which is the paper's TYPE1 condition.
//!
//! **Errors in variables.** The regressor `y` is noisy (white, σ_y per sample),
//! which shrinks the slope by `(n − 2) σ_y² / Σ ỹ²` (~1e-4 here). σ_y is
//! estimated from the data (second differences of `y`: `6 σ_y²` for white
//! noise) and its energy removed from `Σ ỹ²`. What remains is the odometer noise
//! along the excitation, `σ_w ≈ σ_y / √(Σ ỹ²)`: 1.3e-4 (0.013 % of `k`) for the
//! default drive's two 20 s windows, so the 0.02 % target is a ~1.5σ figure.
//! This velocity form replaced the paper's double integral (eq. 31) after both
//! were measured on the default drive: the double integral turns both noises
//! into random walks that correlate with the smooth excitation, and its `k`
//! error reached 0.06 % on one of three seeds (velocity form: ≤ 0.033 % on six).
//!
//! ## Indistinguishable set (Theorem 1, remark 2)
//! Only `w = k u` is identified. `(−k, −u)` gives the same `w`, and `u` itself
//! is reached by `(αx, αz)` and `(π − αx, αz + π)`. The small-angle prior picks
//! `k > 0` and `|αx| ≤ π/2` (the principal `asin`), which is unique. (The set
//! printed after eq. 23 is itself misprinted; the corrected set and its proof
//! live in `odoins_odometer::indistinguishable`.)
//!
//! ## Errata
//! - Eq. (32) is inverted relative to eq. (31): from `k C_m^b α = β` with a unit
//!   vector `C_m^b e₂`, `k = |β| / |α|`, not `|α| / |β|`.
//! - Eq. (20) writes `C_b^n g^n`: gravity must be resolved in the body frame,
//!   `C_n^b g^n`.
//! - The double integral of eq. (31) needs `ẏ(t₀)` (and the paper's `β` drops the
//!   gravity/bias constant by subtracting `f^b(t₀)(t − t₀)`, which holds only if
//!   `f^b(t₀)` is noise-free); here all such constants are fitted, not assumed.

use nalgebra::Vector3;
use odoins_attitude::frame::B;
use odoins_attitude::{MountingAngles, Vec3};
use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::error::FilterError;

/// Shortest window (samples) that is used; shorter ones are skipped.
pub const MIN_WINDOW_SAMPLES: usize = 20;

/// Longest extension (s) of a TYPE1 window, on each side, into the
/// constant-attitude data around it (see [`pad_windows`]).
pub const MAX_PAD_S: f64 = 30.0;

/// Attitude change (rad, ≈ 4″) relative to the window's own mean rotation
/// rate at which the padding stops: below it, gravity in the body frame moves
/// by < 2e-4 m/s², far below what the fit resolves.
pub const PAD_ATTITUDE_TOL_RAD: f64 = 2e-5;

/// Extends each TYPE1 window into the constant-attitude stretches on either
/// side (up to [`MAX_PAD_S`], never into a neighbouring window).
///
/// Why: the fit eliminates one straight line in time per window, and inside a
/// bare 20 s speed ramp the speed profile is nearly such a line, so only its
/// small curvature informs `w` (σ_k ≈ 0.013 % on the default drive). The
/// stationary or cruising stretches around the ramp pin the line down, so the
/// whole speed step informs `w` (measured on the default drive over three
/// seeds: k error 0.015–0.026 % → 0.0004–0.009 % over six seeds). The
/// attitude stays constant there, so eq. (20) still holds; the padding stops
/// as soon as the integrated gyro output departs from the window's mean rate
/// (Earth rate + drift, at constant attitude) by [`PAD_ATTITUDE_TOL_RAD`].
pub fn pad_windows(
    imu: &[ImuIncrement],
    dt: SampleInterval,
    windows: &[(usize, usize)],
) -> Vec<(usize, usize)> {
    let h = dt.seconds();
    let max_pad = (MAX_PAD_S / h).round() as usize;
    let mut order: Vec<usize> = (0..windows.len()).collect();
    order.sort_by_key(|&i| windows[i].0);
    let mut out = windows.to_vec();
    let mut prev_end = 0usize;
    for (rank, &wi) in order.iter().enumerate() {
        let (start, end) = windows[wi];
        if start >= end || end > imu.len() {
            prev_end = prev_end.max(end.min(imu.len()));
            continue; // precalibrate reports the bad window itself
        }
        let next_start = order
            .get(rank + 1)
            .map_or(imu.len(), |&j| windows[j].0.max(end));
        let mut omega = Vector3::zeros();
        for m in &imu[start..end] {
            omega += m.dtheta_b.as_vector();
        }
        let drift_per_sample = omega / (end - start) as f64;
        let departs = |acc: &Vector3<f64>| acc.norm() > PAD_ATTITUDE_TOL_RAD;
        let (mut lo, mut acc) = (start, Vector3::zeros());
        while lo > prev_end.max(start.saturating_sub(max_pad)) {
            acc += imu[lo - 1].dtheta_b.as_vector() - drift_per_sample;
            if departs(&acc) {
                break;
            }
            lo -= 1;
        }
        let (mut hi, mut acc) = (end, Vector3::zeros());
        while hi < next_start.min(end + max_pad) {
            acc += imu[hi].dtheta_b.as_vector() - drift_per_sample;
            if departs(&acc) {
                break;
            }
            hi += 1;
        }
        out[wi] = (lo, hi);
        prev_end = hi;
    }
    out
}

/// The pre-calibration result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreCalibration {
    /// Odometer scale factor `k` (eq. 4; the paper's 0.002 error is `k = 1.002`).
    pub k: f64,
    /// Mounting angles; `αy` is unobservable and reported as 0.
    pub mounting: MountingAngles,
    /// The identified vector `w = k C_m^b e₂` in the body frame.
    pub w_b: Vec3<B>,
    /// Formal 1σ of `k` from the fit residuals, treating them as white (the
    /// accelerometer part of the residual is a random walk, so this is
    /// somewhat optimistic: ~1.5× over six seeds of the default drive).
    pub formal_sigma_k: f64,
    /// Formal 1σ of αx (rad), same caveat.
    pub formal_sigma_alpha_x_rad: f64,
    /// Formal 1σ of αz (rad), same caveat.
    pub formal_sigma_alpha_z_rad: f64,
    /// Windows used.
    pub windows_used: usize,
    /// Samples used.
    pub samples_used: usize,
    /// RMS of the fit residual of `V` (m/s).
    pub rms_residual_mps: f64,
}

/// Per-window projected series — the regressor `ỹ` (`d`), the Coriolis
/// regressor `D̃` (`e`), the left side `Ṽ` (`p`) — its noise energy and mean gyro rate.
struct WindowFit {
    noise_energy: f64,
    d: Vec<f64>,
    e: Vec<f64>,
    p: Vec<[f64; 3]>,
    omega_b: [f64; 3],
}

/// Orthonormal basis of the polynomials of degree < `order` over `n` equally spaced
/// samples (Gram–Schmidt on a centred, scaled time, so it stays well conditioned
/// for long windows).
fn poly_basis(n: usize, order: usize) -> Vec<Vec<f64>> {
    let mid = (n as f64 - 1.0) / 2.0;
    let scale = if mid > 0.0 { 1.0 / mid } else { 1.0 };
    let mut basis: Vec<Vec<f64>> = (0..order)
        .map(|j| {
            (0..n)
                .map(|i| ((i as f64 - mid) * scale).powi(j as i32))
                .collect()
        })
        .collect();
    for j in 0..order {
        let (done, rest) = basis.split_at_mut(j);
        let cur = &mut rest[0];
        for q in done.iter() {
            let dot: f64 = q.iter().zip(cur.iter()).map(|(a, b)| a * b).sum();
            for (r, qi) in cur.iter_mut().zip(q.iter()) {
                *r -= dot * qi;
            }
        }
        let norm = cur.iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in cur.iter_mut() {
            *x /= norm;
        }
    }
    basis
}

fn project_out(basis: &[Vec<f64>], x: &mut [f64]) {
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
/// Each window is first widened by [`pad_windows`]. Windows shorter than
/// [`MIN_WINDOW_SAMPLES`] are skipped.
pub fn precalibrate(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    windows: &[(usize, usize)],
) -> Result<PreCalibration, FilterError> {
    validate_inputs(imu, odo_speed_mps)?;
    for (window, &(start, end)) in windows.iter().enumerate() {
        if start > end || end > imu.len() {
            return Err(FilterError::WindowOutOfRange {
                window,
                start,
                end,
                len: imu.len(),
            });
        }
    }
    let windows = &pad_windows(imu, dt, windows)[..];
    let h = dt.seconds();
    let mut fits = Vec::with_capacity(windows.len());
    // Validated above; padding keeps every window inside the drive.
    for &(start, end) in windows {
        let n = end - start;
        if n < MIN_WINDOW_SAMPLES {
            continue;
        }
        // Cumulative integrals at the sample epochs t_start..t_end (n + 1 points,
        // the first at the window's opening epoch where all are zero).
        // Interval means (interval i covers (t_{i-1}, t_i]) of the speed ȳ, of
        // V(t) = ∫ f̃ and of D(t) = ∫ y, all from the window's opening epoch.
        let mut d = Vec::with_capacity(n);
        let mut e = Vec::with_capacity(n);
        let mut p = Vec::with_capacity(n);
        let (mut v, mut dd) = ([0.0; 3], 0.0);
        let mut theta = [0.0; 3];
        for i in start..end {
            let dv = imu[i].dv_b.to_array();
            let dth = imu[i].dtheta_b.to_array();
            let mut v_mean = [0.0; 3];
            for a in 0..3 {
                let v_new = v[a] + dv[a];
                // Mean of V over the interval: exact for a specific force linear in
                // time within the interval.
                v_mean[a] = 0.5 * (v[a] + v_new);
                v[a] = v_new;
                theta[a] += dth[a];
            }
            let d_new = dd + odo_speed_mps[i] * h;
            e.push(0.5 * (dd + d_new));
            dd = d_new;
            d.push(odo_speed_mps[i]);
            p.push(v_mean);
        }
        // White odometer noise per sample, from the second differences of the
        // readings (6σ² for white noise; the signal's own second difference,
        // jerk × h², is ~1e-5 m/s and negligible).
        let d2: f64 = d
            .windows(3)
            .map(|w| (w[2] - 2.0 * w[1] + w[0]).powi(2))
            .sum::<f64>()
            / (n - 2) as f64;
        let noise_var = d2 / 6.0;
        let basis = poly_basis(n, 2);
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
            // Errors in variables: the projected noise adds (n − 2) σ² to Σ ỹ²
            // on average, which would shrink |w| by ~1e-4; remove it.
            noise_energy: (n - 2) as f64 * noise_var,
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
    let energy: f64 = fits
        .iter()
        .map(|f| f.d.iter().map(|x| x * x).sum::<f64>() - f.noise_energy)
        .sum();
    // A detrended speed below ~1 mm/s RMS carries no information.
    let samples: usize = fits.iter().map(|f| f.d.len()).sum();
    if energy.is_nan() || energy <= 1e-6 * samples as f64 {
        return Err(FilterError::DegenerateCalibration {
            energy_m2ps2: energy,
        });
    }

    let solve = |w_prev: Option<[f64; 3]>| -> ([f64; 3], f64) {
        let mut num = [0.0; 3];
        for f in &fits {
            // Coriolis correction (2Ω × w) D̃ with this window's Ω.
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
    // Remark 2's prior (k > 0, small angles) needs the forward axis forward;
    // otherwise the principal angles would silently report αz ≈ 180°.
    if w[1].is_nan() || w[1] <= 0.0 {
        return Err(FilterError::ReversedOdometer { w_y_mps: w[1] });
    }
    let k = wv.norm();
    let alpha_x = (w[2] / k).clamp(-1.0, 1.0).asin();
    let alpha_z = (-w[0]).atan2(w[1]);
    // Each of the 3 axes fits 1 pooled slope + 2 nuisance terms per window.
    let dof = (3 * samples).saturating_sub(3 + 6 * fits.len()).max(1);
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
        rms_residual_mps: (ss / (3 * samples) as f64).sqrt(),
    })
}
