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
//! **Errors in variables.** The regressor `y` is noisy, which shrinks the
//! slope by the projected noise's energy over `Σ ỹ²` (~1e-4 here). That
//! energy is estimated from the data (the mean squared second difference
//! of `y`) and removed from `Σ ỹ²`; what remains is the odometer noise
//! along the excitation, `σ_w ≈ σ_y / √(Σ ỹ²)`. The estimate depends on how
//! the samples' speeds are made from the readings ([`SpeedNoise`], declared
//! by the caller, [`PreCalibrator::with_speed_noise`]): white per sample,
//! the second differences carry `6 σ_y²` and the energy is `(n − 2) σ_y²`;
//! trapezoids of two white readings (what the `odoins` pipeline forms of a
//! speed column, and of the simulator's drive), they carry `σ_y²` and the
//! energy is `(n/2 − 2) σ_y²`, each sample holding `σ_y²/2`. The white
//! formulas on trapezoid speeds removed a third of that energy and left `k`
//! low by about `n σ_y² / (3 Σ ỹ²)`. Measured (`odoins run`, seeds 0–199,
//! the same seeds before and after): on the default drive `k` moves up by
//! 8.7e-6 (0.15 of its σ) and its mean error falls from −0.20σ (±0.07) to
//! −0.05σ; on `scenarios/mems_gnss.toml` it moves up by 9.6e-5 (0.16σ),
//! the mean error from −0.27σ (±0.08) to −0.11σ. The EKF, which takes `k`
//! again from all the data, barely moves (100-run Monte Carlos from seed 0:
//! every state's mean NEES within 0.002). The noise-alone Monte Carlo of
//! both structures is a unit test
//! (`the_noise_moments_are_unbiased_for_both_structures`). The velocity
//! form is used
//! instead of the paper's double integral (eq. 31) because the double integral
//! turns both noises into random walks that correlate with the smooth
//! excitation.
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

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::B;
use odoins_attitude::{MountingAngles, Vec3, skew};
use odoins_odometer::Sample;
use odoins_strapdown::SampleInterval;
use serde::{Deserialize, Serialize};

use crate::error::FilterError;
use crate::pad::Padder;
pub use crate::pad::{MAX_PAD_S, PAD_ATTITUDE_TOL_RAD, pad_windows};

/// Shortest window (samples) that is used; shorter ones are skipped.
pub const MIN_WINDOW_SAMPLES: usize = 20;

/// Longest TYPE1 window (s) fitted as one piece: a longer one is split into
/// consecutive pieces of equal length ≤ this, each padded (only at the
/// outer ends, since the pieces adjoin) and fitted with its own straight
/// line, so that what [`PreCalibrator`] buffers is bounded by configuration
/// (≤ `MAX_WINDOW_S + 2 MAX_PAD_S`), not by the drive. The split costs the
/// information the per-piece lines absorb at the cut; measured in
/// `tests/it/filter.rs` (`long_window_split_costs_little`).
pub const MAX_WINDOW_S: f64 = 120.0;

/// How the noise of the per-sample speeds is made from the odometer's
/// readings, whose errors are white (σ_y each): what the fit's
/// errors-in-variables correction and its fallback score variance need
/// ([`PreCalibrator::with_speed_noise`]).
///
/// A sample's noise is a fixed filter of the readings' errors, `nᵢ = Σⱼ cⱼ rᵢ₋ⱼ`
/// ([`SpeedNoise::taps`]). Its variance is `σ_y² Σ cⱼ²`, its long-run
/// variance (the sum of its autocovariances, what a sum against a smooth
/// regressor sees) `σ_y² (Σ cⱼ)²`, and its second difference has variance
/// `σ_y² κ` with `κ = Σ (c ∗ [1, −2, 1])ⱼ²`, which is how σ_y is estimated
/// from the data. Both structures here pass the readings' mean with gain 1
/// (`Σ cⱼ = 1`): a specified σ_y is the long-run σ of either.
///
/// | structure | taps | per sample | long run | `E[(Δ²y)²]` |
/// |---|---|---|---|---|
/// | [`SpeedNoise::White`] | `[1]` | `σ_y²` | `σ_y²` | `6 σ_y²` |
/// | [`SpeedNoise::Trapezoid`] | `[½, ½]` | `σ_y²/2` | `σ_y²` | `σ_y²` |
///
/// The default is [`SpeedNoise::White`], the structure of what the library
/// asks for when each reading is one sample's own (a speed per IMU
/// interval, or Δdistance/dt of distance increments with independent
/// errors, as the integration tests feed it). The `odoins` pipeline
/// declares what it forms: trapezoids of a speed column's readings (and of
/// the simulator's in-memory drive), white for distance columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpeedNoise {
    /// Independent per sample: `yᵢ = vᵢ + rᵢ`.
    #[default]
    White,
    /// The mean of the two readings at the interval's ends,
    /// `yᵢ = (r̃ᵢ₋₁ + r̃ᵢ)/2` (r̃ the readings): what a speed reading taken
    /// on the IMU's epochs gives the interval mean.
    Trapezoid,
}

impl SpeedNoise {
    /// The filter `cⱼ` from the readings' white errors to a sample's noise.
    pub const fn taps(self) -> &'static [f64] {
        match self {
            Self::White => &[1.0],
            Self::Trapezoid => &[0.5, 0.5],
        }
    }

    /// The noise's per-sample and long-run variances estimated from the
    /// mean squared second difference of the speeds `y` (at least 3).
    fn moments(self, y: &[f64]) -> NoiseMoments {
        let d2 = y
            .windows(3)
            .map(|w| (w[2] - 2.0 * w[1] + w[0]).powi(2))
            .sum::<f64>()
            / y.len().saturating_sub(2).max(1) as f64;
        let c = self.taps();
        // κ = Σ (c ∗ [1, −2, 1])²: 6 for white, 1 for the trapezoid.
        let kappa: f64 = (0..c.len() + 2)
            .map(|j| {
                [1.0, -2.0, 1.0]
                    .iter()
                    .enumerate()
                    .filter_map(|(m, &s)| j.checked_sub(m).and_then(|i| c.get(i)).map(|&ci| s * ci))
                    .sum::<f64>()
                    .powi(2)
            })
            .sum();
        let sigma2 = d2 / kappa;
        NoiseMoments {
            per_sample: sigma2 * c.iter().map(|x| x * x).sum::<f64>(),
            long_run: sigma2 * c.iter().sum::<f64>().powi(2),
        }
    }
}

/// The speeds' noise variances ((m/s)²) a window's data give
/// ([`SpeedNoise::moments`]).
#[derive(Debug, Clone, Copy)]
struct NoiseMoments {
    per_sample: f64,
    long_run: f64,
}

impl NoiseMoments {
    /// The noise energy `E[Σ wᵢ ñᵢ²]` of the noise projected onto the
    /// complement of `{1, t}` with weights summing to `sum_w`: each
    /// sample's variance, less what the two smooth directions removed
    /// carry, the long-run variance each (`qᵀ Σ q → λ |q|²` for a smooth
    /// unit `q`, to O(1/n)). For white noise `(Σ w − 2) σ_y²`.
    fn projected_energy(&self, sum_w: f64) -> f64 {
        (sum_w * self.per_sample - 2.0 * self.long_run).max(0.0)
    }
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
    /// Formal 1σ of `k` from the fit residuals, treating them as white. The
    /// accelerometer part of the residual is a random walk, so this is
    /// optimistic, by about 2× on the default drive and 4× on a MEMS one:
    /// the σ to report is [`PreCalibration::sigma_k`].
    pub formal_sigma_k: f64,
    /// Formal 1σ of αx (rad), same caveat.
    pub formal_sigma_alpha_x_rad: f64,
    /// Formal 1σ of αz (rad), same caveat.
    pub formal_sigma_alpha_z_rad: f64,
    /// 1σ of `k` the data support: the variance the fit's two noises give
    /// the pooled score `Σ ỹ Ṽ`, over the squared excitation energy, or the
    /// formal σ where that is larger (a residual the two noises do not
    /// explain: an unmodelled error, which the formal σ then prices as
    /// white).
    ///
    /// The noises: the accelerometer's white noise (VRW), whose random walk
    /// in `V` meets the score through the tail sums of the regressor
    /// (`walk_sum`), on every axis of `w`, and the odometer's white noise
    /// (the specification's per-reading σ_y, [`PreCalibrator::with_odometer_sigma`];
    /// estimated from the readings' second
    /// differences only where the specification gives none), along `w`
    /// only, so on `k` alone. The VRW is given by
    /// [`PreCalibrator::with_accel_vrw`]; without it the angles' σ are the
    /// formal ones.
    ///
    /// Why (issue 13, "k and the mounting angles get the σ the data
    /// support"): the formal σ treats the random walk as white. Measured on
    /// `scenarios/mems_gnss.toml` (VRW 100 µg/√Hz, the scenario's truths,
    /// seeds 1–16), RMS error/σ of k, αx, αz: formal 3.6, 4.6, 2.6; this
    /// 0.87, 0.99, 1.13. On the default drive (laser IMU, seeds 1–16): 0.85,
    /// 0.70, 1.09 (the formal σ's mean (error/σ)² there is 6.6 for k). With
    /// the VRW at 1 µg/√Hz the MEMS drive's errors fall to the odometer
    /// noise's (k 1.9e-4, RMS error/σ 0.89; the angles 0.12′, where the
    /// formal σ, 0.43′, is then the larger and pessimistic).
    #[serde(default)]
    pub sigma_k: f64,
    /// 1σ of αx (rad) the data support ([`PreCalibration::sigma_k`]).
    #[serde(default)]
    pub sigma_alpha_x_rad: f64,
    /// 1σ of αz (rad) the data support ([`PreCalibration::sigma_k`]).
    #[serde(default)]
    pub sigma_alpha_z_rad: f64,
    /// Windows used.
    pub windows_used: usize,
    /// Samples used.
    pub samples_used: usize,
    /// RMS of the fit residual of `V` (m/s).
    pub rms_residual_mps: f64,
    /// Windows refused: their own fit's residual was above
    /// [`MAX_WINDOW_RESIDUAL_RATIO`] × the odometer noise. When every window
    /// is refused they are fitted all the same ([`PreCalibration::refused_only`]):
    /// the residual then says how bad the fit is.
    #[serde(default)]
    pub windows_refused: usize,
    /// Whether the fit is of refused windows only.
    #[serde(default)]
    pub refused_only: bool,
    /// Windows in which an excluded reading was bridged by the last one let through.
    #[serde(default)]
    pub windows_excluded: usize,
    /// Samples given a Huber weight below 1 ([`HUBER_K`]).
    #[serde(default)]
    pub samples_down_weighted: usize,
}

impl PreCalibration {
    /// No pre-calibration: the nominal odometer (`k = 1`, `αx = αz = 0`, the
    /// given `αy`), no window used, formal σ 0 (the EKF then takes its priors
    /// from [`crate::CalibrationPrior::Fixed`]; see [`crate::align::Aiding`]).
    pub fn nominal(alpha_y_rad: f64) -> Self {
        Self {
            k: 1.0,
            mounting: MountingAngles {
                alpha_x_rad: 0.0,
                alpha_y_rad,
                alpha_z_rad: 0.0,
            },
            w_b: Vec3::new(0.0, 1.0, 0.0),
            formal_sigma_k: 0.0,
            formal_sigma_alpha_x_rad: 0.0,
            formal_sigma_alpha_z_rad: 0.0,
            sigma_k: 0.0,
            sigma_alpha_x_rad: 0.0,
            sigma_alpha_z_rad: 0.0,
            windows_used: 0,
            samples_used: 0,
            rms_residual_mps: 0.0,
            windows_refused: 0,
            refused_only: false,
            windows_excluded: 0,
            samples_down_weighted: 0,
        }
    }

    /// The EKF's prior 1σ of `(k, αx, αz)` (rad for the angles) from this fit
    /// ([`crate::CalibrationPrior::FromPreCalibration`]): the formal σ times
    /// [`crate::config::PRECAL_SIGMA_INFLATION`], times the residual's excess
    /// over what the odometer noise explains where it exceeds it. A fit
    /// consistent with white odometer noise `σ_y` per sample leaves an RMS
    /// residual (over the three axes) of `σ_y/√3`: the reading's noise lies
    /// along the forward axis only (measured: 0.0059 m/s for σ_y = 0.01 m/s
    /// on the default drive, a ratio of 1.02).
    ///
    /// Still the formal σ, not [`PreCalibration::sigma_k`]: 10× the formal
    /// σ is 2.5–5× the σ the data support, a prior of a few per cent of the
    /// fit's information, and the EKF's result does not depend on it
    /// (measured: the 100-run MEMS Monte Carlo from seed 0 with a prior of
    /// 10× [`PreCalibration::sigma_k`] gives every state's mean NEES within
    /// 0.04 of this one's). It is floored at [`PRIOR_FLOOR_SIGMAS`] × the σ
    /// the data support, so that a fit whose random walk the formal σ
    /// misprices by more than 10/3 (a long window, a noisy accelerometer)
    /// cannot hand the EKF a prior tighter than 3σ of what it knows.
    pub fn prior_sigmas(&self, odo_speed_sigma_mps: f64) -> [f64; 3] {
        let expected = odo_speed_sigma_mps / 3f64.sqrt();
        let excess = if expected > 0.0 {
            (self.rms_residual_mps / expected).max(1.0)
        } else {
            1.0
        };
        let f = crate::config::PRECAL_SIGMA_INFLATION * excess;
        [
            (self.formal_sigma_k * f).max(PRIOR_FLOOR_SIGMAS * self.sigma_k),
            (self.formal_sigma_alpha_x_rad * f).max(PRIOR_FLOOR_SIGMAS * self.sigma_alpha_x_rad),
            (self.formal_sigma_alpha_z_rad * f).max(PRIOR_FLOOR_SIGMAS * self.sigma_alpha_z_rad),
        ]
    }
}

/// The least EKF prior ([`PreCalibration::prior_sigmas`]) in units of the σ
/// the data support ([`PreCalibration::sigma_k`]).
pub const PRIOR_FLOOR_SIGMAS: f64 = 3.0;

/// One window's contribution to the pooled fit: the sums over the window of
/// products of the projected series — the regressor `ỹ` (`d`), the Coriolis
/// regressor `D̃` (`e`), the left side `Ṽ` (`p`) — its noise energy and the
/// Coriolis matrix `C = 2[Ω×]` of its mean gyro rate `Ω`.
#[derive(Debug, Clone, Copy)]
struct WindowSums {
    samples: usize,
    noise_energy: f64,
    dd: f64,
    dp: Vector3<f64>,
    de: f64,
    ee: f64,
    pe: Vector3<f64>,
    pp: f64,
    c: Matrix3<f64>,
    /// `Σ_m T_m²`, `T_m` the tail sums of the weighted regressor
    /// ([`walk_sum`]): times the accelerometer's white noise per increment
    /// it is the variance its random walk gives the score `Σ ỹ Ṽ`.
    walk: f64,
    /// `Σ wᵢ² ỹᵢ² σ_y²`: the variance the odometer's white noise gives the
    /// score along `w`.
    odo_score: f64,
}

/// The pooled normal equations of `w` over the windows folded so far.
///
/// Per window the residual is `r = p − C w e − w d`, linear in `w`, so
/// `Σ ỹ (Ṽ − C w D̃) = Σ dp − (Σ de C) w` and
/// `Σ |r|² = Σ pp − 2 wᵀ Σ Cᵀ pe − 2 w·Σ dp + wᵀ (Σ ee CᵀC) w + |w|² Σ dd`
/// (the cross term `2 de (Cw)·w` vanishes because `C` is a cross product):
/// a fixed number of sums, whatever the number of windows.
#[derive(Debug, Clone, Copy, Default)]
struct Normal {
    /// The fit is of refused windows only (every window was refused).
    fits_refused_only: bool,
    refused: usize,
    excluded: usize,
    down_weighted: usize,
    fits: usize,
    samples: usize,
    energy: f64,
    dp: Vector3<f64>,
    m: Matrix3<f64>,
    pp: f64,
    cpe: Vector3<f64>,
    g: Matrix3<f64>,
    dd: f64,
    walk: f64,
    odo_score: f64,
}

impl Normal {
    fn fold(&mut self, f: &WindowSums) {
        self.fits += 1;
        self.samples += f.samples;
        // Errors in variables: the projected noise adds (n − 2) σ² to Σ ỹ²
        // on average, which would shrink |w| by ~1e-4; remove it.
        self.energy += f.dd - f.noise_energy;
        self.dp += f.dp;
        self.m += f.c * f.de;
        self.pp += f.pp;
        self.cpe += f.c.transpose() * f.pe;
        self.g += f.c.transpose() * f.c * f.ee;
        self.dd += f.dd;
        self.walk += f.walk;
        self.odo_score += f.odo_score;
    }

    /// `w` with the Coriolis correction of `w_prev` (none in the first pass).
    fn solve(&self, w_prev: Option<&Vector3<f64>>) -> Vector3<f64> {
        let num = match w_prev {
            Some(w) => self.dp - self.m * w,
            None => self.dp,
        };
        num / self.energy
    }

    /// Σ of the squared residuals at `w` (≥ 0; round-off can make the
    /// expanded form slightly negative for an exact fit).
    fn residual_ss(&self, w: &Vector3<f64>) -> f64 {
        let ss = self.pp - 2.0 * w.dot(&self.cpe) - 2.0 * w.dot(&self.dp)
            + w.dot(&(self.g * w))
            + w.norm_squared() * self.dd;
        ss.max(0.0)
    }
}

/// What became of one padded window.
#[derive(Debug, Clone, Copy)]
enum WindowFit {
    /// Shorter than [`MIN_WINDOW_SAMPLES`].
    Short,
    /// Its own fit leaves a residual far above the odometer noise
    /// ([`MAX_WINDOW_RESIDUAL_RATIO`]): the window does not obey eq. (20).
    /// Its sums are kept for the case that every window is refused.
    Refused(WindowSums),
    /// Fitted (with `down_weighted` samples down-weighted; whether an
    /// excluded reading was bridged).
    Fitted(WindowSums, usize, bool),
}

/// A window whose own fit leaves an RMS residual (over the three axes) above
/// this many times `σ_y/√3`, the residual white odometer noise `σ_y` leaves
/// ([`PreCalibration::prior_sigmas`]), is refused: a stuck or slipping wheel,
/// a turn the segmentation missed. Clean windows of the default drive sit at
/// 1.0 ([`PreCalibrator::with_odometer_sigma`] gives `σ_y`; without it the
/// window's own second-difference estimate is used).
pub const MAX_WINDOW_RESIDUAL_RATIO: f64 = 3.0;

/// Huber's constant for the per-sample weights of a window's fit: a sample
/// whose residual exceeds this many robust σ is down-weighted in proportion
/// (0.3 % of Gaussian residuals are; the loss of efficiency is negligible).
pub const HUBER_K: f64 = 3.0;

/// The projected series of one window and its sums for per-sample weights
/// `wts` (`None`: all 1, the plain least-squares fit).
fn window_sums(
    d_raw: &[f64],
    e_raw: &[f64],
    p_raw: &[[f64; 3]],
    wts: Option<&[f64]>,
    noise: NoiseMoments,
    score_var: f64,
    c: Matrix3<f64>,
) -> (WindowSums, Vec<f64>, Vec<f64>, Vec<[f64; 3]>) {
    let n = d_raw.len();
    let basis = poly_basis(n, 2, wts);
    let mut d = d_raw.to_vec();
    let mut e = e_raw.to_vec();
    let mut p = p_raw.to_vec();
    project_out(&basis, &mut d, wts);
    project_out(&basis, &mut e, wts);
    for a in 0..3 {
        let mut col: Vec<f64> = p.iter().map(|x| x[a]).collect();
        project_out(&basis, &mut col, wts);
        for (x, c) in p.iter_mut().zip(col) {
            x[a] = c;
        }
    }
    let weight = |i: usize| wts.map_or(1.0, |w| w[i]);
    let sum_w: f64 = (0..n).map(weight).sum();
    let mut f = WindowSums {
        samples: n,
        noise_energy: noise.projected_energy(sum_w),
        dd: 0.0,
        dp: Vector3::zeros(),
        de: 0.0,
        ee: 0.0,
        pe: Vector3::zeros(),
        pp: 0.0,
        c,
        walk: walk_sum(&d, wts),
        odo_score: (0..n).map(|i| (weight(i) * d[i]).powi(2)).sum::<f64>() * score_var,
    };
    match wts {
        // The plain fit, summed as it always was.
        None => {
            f.dd = d.iter().map(|x| x * x).sum::<f64>();
            for i in 0..n {
                let pi = Vector3::from(p[i]);
                f.dp += pi * d[i];
                f.de += d[i] * e[i];
                f.ee += e[i] * e[i];
                f.pe += pi * e[i];
                f.pp += pi.norm_squared();
            }
        }
        Some(w) => {
            for i in 0..n {
                let pi = Vector3::from(p[i]);
                f.dd += w[i] * d[i] * d[i];
                f.dp += pi * (w[i] * d[i]);
                f.de += w[i] * d[i] * e[i];
                f.ee += w[i] * e[i] * e[i];
                f.pe += pi * (w[i] * e[i]);
                f.pp += w[i] * pi.norm_squared();
            }
        }
    }
    (f, d, e, p)
}

/// `Σ_m T_m²` with `T_m = wₘ ỹₘ/2 + Σ_{i>m} wᵢ ỹᵢ` (`None`: all weights 1):
/// the score `Σ wᵢ ỹᵢ Ṽᵢ` meets the accelerometer's white noise `εₘ` of
/// increment `m` through every later `Vᵢ` in full and through `Vₘ`, an
/// interval mean, by half, so its variance is `σ_Δv² Σ_m T_m²`. The
/// projection of `V` onto the complement of `{1, t}` is immaterial here, as
/// `ỹ` is already orthogonal to both.
fn walk_sum(d: &[f64], wts: Option<&[f64]>) -> f64 {
    let mut tail = 0.0;
    let mut sum = 0.0;
    for i in (0..d.len()).rev() {
        let wd = wts.map_or(1.0, |w| w[i]) * d[i];
        sum += (tail + 0.5 * wd).powi(2);
        tail += wd;
    }
    sum
}

/// The fit of one padded window `[lo, hi)` (its samples in order): interval
/// means of the speed ȳ, of `V(t) = ∫ f̃` and of `D(t) = ∫ y` from the
/// window's opening epoch, projected onto the complement of `{1, t}`, and
/// their sums.
///
/// Robust within the window: the window is fitted alone (its own `w`, with
/// the Coriolis term), each sample's residual `r_i = Ṽ_i − C w D̃_i − w ỹ_i`
/// is compared with a robust scale (1.4826 × the median |r_i|, at least the
/// odometer noise's `σ_y/√3`), and samples beyond [`HUBER_K`] of it get
/// Huber weights `HUBER_K σ/|r_i|` in a refit (a wheel-slip sample, a
/// reading spike); then a window whose own RMS residual is above
/// [`MAX_WINDOW_RESIDUAL_RATIO`] × `σ_y/√3` is refused.
fn fit_window<'a>(
    samples: impl Iterator<Item = &'a Sample>,
    n: usize,
    h: f64,
    odo_sigma_mps: Option<f64>,
    speed_noise: SpeedNoise,
) -> WindowFit {
    if n < MIN_WINDOW_SAMPLES {
        return WindowFit::Short;
    }
    let mut d = Vec::with_capacity(n);
    let mut e = Vec::with_capacity(n);
    let mut p = Vec::with_capacity(n);
    let (mut v, mut dd) = ([0.0; 3], 0.0);
    let mut theta = [0.0; 3];
    let samples: Vec<&Sample> = samples.collect();
    // An excluded reading is bridged by the last one let through (the first
    // one after it at the window's start); the residual test then judges it.
    let Some(mut held) = samples.iter().find_map(|s| s.odometer()) else {
        return WindowFit::Short;
    };
    let mut bridged = false;
    for s in samples {
        let y = match s.odometer() {
            Some(y) => y,
            None => {
                bridged = true;
                held
            }
        };
        held = y;
        let (dv, dth) = (s.imu().dv_b.to_array(), s.imu().dtheta_b.to_array());
        let mut v_mean = [0.0; 3];
        for a in 0..3 {
            let v_new = v[a] + dv[a];
            // Mean of V over the interval: exact for a specific force linear in
            // time within the interval.
            v_mean[a] = 0.5 * (v[a] + v_new);
            v[a] = v_new;
            theta[a] += dth[a];
        }
        let d_new = dd + y * h;
        e.push(0.5 * (dd + d_new));
        dd = d_new;
        d.push(y);
        p.push(v_mean);
    }
    debug_assert_eq!(d.len(), n);
    // The speeds' noise, from their second differences ([`SpeedNoise::moments`];
    // the signal's own second difference, jerk × h², is ~1e-5 m/s and
    // negligible).
    let noise = speed_noise.moments(&d);
    let span = n as f64 * h;
    let omega = Vector3::new(theta[0] / span, theta[1] / span, theta[2] / span);
    let c = skew(&omega) * 2.0;
    // The odometer noise's weight in the score is its long-run variance: the
    // specification's per-reading σ_y² for either structure (both pass the
    // readings' mean with gain 1, [`SpeedNoise`]); the data's estimate is
    // the fallback only.
    let score_var = odo_sigma_mps.map_or(noise.long_run, |s| s * s);
    let (plain, dp, ep, pp) = window_sums(&d, &e, &p, None, noise, score_var, c);
    // Without the odometer's noise there is nothing to judge a window by (its
    // own second-difference estimate is 0 for a stuck wheel): the plain fit.
    let Some(odo_sigma_mps) = odo_sigma_mps else {
        return WindowFit::Fitted(plain, 0, bridged);
    };
    // The window alone: its own w and per-sample residuals.
    let mut alone = Normal::default();
    alone.fold(&plain);
    if alone.energy.is_nan() || alone.energy <= 1e-6 * n as f64 {
        // No excitation of its own (the pooled fit's degeneracy level):
        // nothing to judge it by; the pooled fit decides whether the windows
        // together are degenerate.
        return WindowFit::Fitted(plain, 0, bridged);
    }
    let w_own = alone.solve(Some(&alone.solve(Some(&alone.solve(None)))));
    let cw = c * w_own;
    let resid: Vec<f64> = (0..n)
        .map(|i| (Vector3::from(pp[i]) - cw * ep[i] - w_own * dp[i]).norm())
        .collect();
    let floor = odo_sigma_mps / 3f64.sqrt();
    let mut sorted = resid.clone();
    sorted.sort_unstable_by(f64::total_cmp);
    // |r| is the norm of a 3-vector: 1.4826 × median is the scale of each
    // component only roughly; the floor keeps clean windows unweighted.
    let scale = (1.4826 * sorted[n / 2] / 3f64.sqrt()).max(floor);
    let cut = HUBER_K * scale * 3f64.sqrt();
    let down = resid.iter().filter(|&&r| r > cut).count();
    let (fit, ss_n) = if down == 0 {
        (plain, alone.residual_ss(&w_own) / (3 * n) as f64)
    } else {
        let wts: Vec<f64> = resid
            .iter()
            .map(|&r| if r > cut { cut / r } else { 1.0 })
            .collect();
        let (weighted, ..) = window_sums(&d, &e, &p, Some(&wts), noise, score_var, c);
        let mut nm = Normal::default();
        nm.fold(&weighted);
        let w = nm.solve(Some(&nm.solve(Some(&nm.solve(None)))));
        let sum_w: f64 = wts.iter().sum();
        (weighted, nm.residual_ss(&w) / (3.0 * sum_w))
    };
    if ss_n.sqrt() > MAX_WINDOW_RESIDUAL_RATIO * floor {
        return WindowFit::Refused(plain);
    }
    WindowFit::Fitted(fit, down, bridged)
}

/// Orthonormal basis of the polynomials of degree < `order` over `n` equally
/// spaced samples, under the inner product weighted by `wts` (`None`: all 1)
/// (Gram–Schmidt on a centred, scaled time, so it stays well conditioned for
/// long windows).
fn poly_basis(n: usize, order: usize, wts: Option<&[f64]>) -> Vec<Vec<f64>> {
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
            let dot = inner(q, cur, wts);
            for (r, qi) in cur.iter_mut().zip(q.iter()) {
                *r -= dot * qi;
            }
        }
        let norm = inner(cur, cur, wts).sqrt();
        for x in cur.iter_mut() {
            *x /= norm;
        }
    }
    basis
}

/// `Σ wᵢ aᵢ bᵢ` (`None`: all weights 1, summed as the plain dot product).
fn inner(a: &[f64], b: &[f64], wts: Option<&[f64]>) -> f64 {
    match wts {
        None => a.iter().zip(b).map(|(x, y)| x * y).sum(),
        Some(w) => a.iter().zip(b).zip(w).map(|((x, y), wi)| wi * x * y).sum(),
    }
}

fn project_out(basis: &[Vec<f64>], x: &mut [f64], wts: Option<&[f64]>) {
    for q in basis {
        let dot = inner(q, x, wts);
        for (xi, qi) in x.iter_mut().zip(q.iter()) {
            *xi -= dot * qi;
        }
    }
}

/// The streaming pre-calibration: push every sample of the drive in order
/// ([`PreCalibrator::push`]), then [`PreCalibrator::finish`].
///
/// The windows are `[start, end)` ranges of IMU increment indices (increment
/// `i` covers `(t_{i−1}, t_i]` and its odometer speed is the mean over that
/// interval). Each is widened as [`pad_windows`] describes, fitted as soon
/// as its padded end is known, folded into the pooled normal equations and
/// its samples dropped; windows shorter than [`MIN_WINDOW_SAMPLES`] are
/// skipped, windows longer than [`MAX_WINDOW_S`] are fitted in pieces.
///
/// Memory: the samples from [`MAX_PAD_S`] before the next window's start
/// (its backward padding) until its padded end is known — nothing between
/// windows — at most [`PreCalibrator::max_buffered_samples`]
/// `= max_window + 2·max_pad + 1` samples ([`PreCalibrator::buffered_samples`]),
/// whatever the drive's length; plus a fixed-size set of sums.
#[derive(Debug, Clone)]
pub struct PreCalibrator {
    h: f64,
    padder: Padder,
    /// The windows as given (for error reports).
    given: Vec<(usize, usize)>,
    max_window: usize,
    normal: Normal,
    /// The refused windows' sums: used only when every window is refused.
    refused: Normal,
    odo_sigma_mps: Option<f64>,
    speed_noise: SpeedNoise,
    accel_vrw_mps_per_sqrt_s: f64,
    spent: bool,
}

impl PreCalibrator {
    /// A pre-calibration over `windows`, split at [`MAX_WINDOW_S`].
    pub fn new(dt: SampleInterval, windows: &[(usize, usize)]) -> Result<Self, FilterError> {
        Self::with_max_window_s(dt, windows, MAX_WINDOW_S)
    }

    /// The pre-calibration the alignment runs: [`PreCalibrator::new`] with the
    /// sensor specification's odometer noise
    /// ([`PreCalibrator::with_odometer_sigma`]) and accelerometer white noise
    /// ([`PreCalibrator::with_accel_vrw`]); the alignment then declares the
    /// speeds' noise structure of its configuration
    /// ([`crate::AlignConfig::odo_speed_noise`], [`PreCalibrator::with_speed_noise`]).
    pub fn for_alignment(
        dt: SampleInterval,
        windows: &[(usize, usize)],
        noise: &odoins_odometer::SensorNoise,
    ) -> Result<Self, FilterError> {
        Ok(Self::new(dt, windows)?
            .with_odometer_sigma(noise.odo_speed_sigma_mps)
            .with_accel_vrw(noise.accel_vrw_mps_per_sqrt_s))
    }

    /// As [`PreCalibrator::new`] with another split length (s; `f64::INFINITY`:
    /// never split, memory then bounded by the longest window).
    pub fn with_max_window_s(
        dt: SampleInterval,
        windows: &[(usize, usize)],
        max_window_s: f64,
    ) -> Result<Self, FilterError> {
        if max_window_s.is_nan() || max_window_s / dt.seconds() < MIN_WINDOW_SAMPLES as f64 {
            return Err(FilterError::InvalidConfig {
                field: "max_window_s",
                value: max_window_s,
            });
        }
        let max_window = if max_window_s.is_finite() {
            (max_window_s / dt.seconds()).round() as usize
        } else {
            usize::MAX
        };
        let mut pieces = Vec::with_capacity(windows.len());
        for &(start, end) in windows {
            let len = end.saturating_sub(start);
            if len <= max_window {
                pieces.push((start, end));
                continue;
            }
            let m = len.div_ceil(max_window);
            pieces.extend((0..m).map(|j| (start + len * j / m, start + len * (j + 1) / m)));
        }
        Ok(Self {
            h: dt.seconds(),
            padder: Padder::new(dt, pieces),
            given: windows.to_vec(),
            max_window,
            normal: Normal::default(),
            refused: Normal::default(),
            odo_sigma_mps: None,
            speed_noise: SpeedNoise::White,
            accel_vrw_mps_per_sqrt_s: 0.0,
            spent: false,
        })
    }

    /// The odometer's white noise per sample (m/s, 1σ, from the sensor
    /// specification) against which each window's residual is judged
    /// ([`MAX_WINDOW_RESIDUAL_RATIO`], [`HUBER_K`]); without it, each window's
    /// own second-difference estimate, which a stuck wheel makes too small and
    /// a slipping one too large.
    pub fn with_odometer_sigma(mut self, odo_speed_sigma_mps: f64) -> Self {
        self.odo_sigma_mps = (odo_speed_sigma_mps.is_finite() && odo_speed_sigma_mps > 0.0)
            .then_some(odo_speed_sigma_mps);
        self
    }

    /// How the speeds' noise is made from the odometer's readings
    /// ([`SpeedNoise`]; default [`SpeedNoise::White`]), which the
    /// errors-in-variables correction and the fallback score variance
    /// depend on.
    pub fn with_speed_noise(mut self, speed_noise: SpeedNoise) -> Self {
        self.speed_noise = speed_noise;
        self
    }

    /// The accelerometer's white noise (velocity random walk, m/s/√s, per
    /// axis, from the sensor specification or the noise estimated from the
    /// data), whose random walk in `V` is the part of the fit's residual the
    /// formal σ misprices ([`PreCalibration::sigma_k`]); without it (or 0)
    /// the angles' σ are the formal ones.
    pub fn with_accel_vrw(mut self, vrw_mps_per_sqrt_s: f64) -> Self {
        self.accel_vrw_mps_per_sqrt_s = if vrw_mps_per_sqrt_s.is_finite() {
            vrw_mps_per_sqrt_s.max(0.0)
        } else {
            0.0
        };
        self
    }

    /// The accelerometer's white-noise variance per increment, `VRW² h` ((m/s)²).
    fn walk_var(&self) -> f64 {
        self.accel_vrw_mps_per_sqrt_s.powi(2) * self.h
    }

    /// Samples held now.
    pub fn buffered_samples(&self) -> usize {
        self.padder.buf.len()
    }

    /// The bound on [`PreCalibrator::buffered_samples`]: the longest piece
    /// plus twice the padding, plus one.
    pub fn max_buffered_samples(&self) -> usize {
        let longest = self
            .padder
            .windows
            .iter()
            .map(|&(s, e)| e.saturating_sub(s))
            .max()
            .unwrap_or(0);
        longest
            .min(self.max_window)
            .saturating_add(2 * self.padder.max_pad + 1)
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.padder.n
    }

    /// The next sample.
    pub fn push(&mut self, sample: &Sample) -> Result<(), FilterError> {
        if self.spent {
            return Err(FilterError::Spent);
        }
        self.padder.push(sample);
        if self.padder.due() {
            self.fold_resolved(None);
            self.padder.trim();
        }
        Ok(())
    }

    fn fold_resolved(&mut self, len: Option<usize>) {
        while let Some((_, lo, hi)) = self.padder.resolve(len) {
            match fit_window(
                self.padder.samples(lo, hi),
                hi - lo,
                self.h,
                self.odo_sigma_mps,
                self.speed_noise,
            ) {
                WindowFit::Short => {}
                WindowFit::Refused(f) => {
                    self.normal.refused += 1;
                    self.refused.fold(&f);
                }
                WindowFit::Fitted(f, down, bridged) => {
                    self.normal.down_weighted += down;
                    self.normal.excluded += usize::from(bridged);
                    self.normal.fold(&f);
                }
            }
        }
    }

    /// Solves for `k`, `αx`, `αz`.
    pub fn finish(mut self) -> Result<PreCalibration, FilterError> {
        if self.spent {
            return Err(FilterError::Spent);
        }
        let len = self.padder.n;
        check_windows(&self.given, len)?;
        self.fold_resolved(Some(len));
        if self.normal.fits == 0 && self.refused.fits > 0 {
            // Every window refused: fit them anyway, so that the run ends with
            // a verdict (the residual check, an implausible k) rather than no
            // calibration at all.
            let mut nm = self.refused;
            nm.refused = self.normal.refused;
            nm.excluded = self.normal.excluded;
            nm.fits_refused_only = true;
            return solve(&nm, self.walk_var());
        }
        solve(&self.normal, self.walk_var())
    }
}

/// `w` from the pooled sums: the slope, then two passes of the Coriolis
/// correction `(2Ω × w) D̃` with the previous `w`; then `k`, `αx`, `αz`.
fn solve(nm: &Normal, walk_var_m2ps2: f64) -> Result<PreCalibration, FilterError> {
    if nm.fits == 0 {
        return Err(FilterError::NoCalibrationWindows {
            min_len: MIN_WINDOW_SAMPLES,
        });
    }
    let energy = nm.energy;
    let samples = nm.samples;
    // A detrended speed below ~1 mm/s RMS carries no information.
    if energy.is_nan() || energy <= 1e-6 * samples as f64 {
        return Err(FilterError::DegenerateCalibration {
            energy_m2ps2: energy,
        });
    }
    let w0 = nm.solve(None);
    let w1 = nm.solve(Some(&w0));
    let w = nm.solve(Some(&w1));
    let ss = nm.residual_ss(&w);
    // Remark 2's prior (k > 0, small angles) needs the forward axis forward;
    // otherwise the principal angles would silently report αz ≈ 180°.
    if w[1].is_nan() || w[1] <= 0.0 {
        return Err(FilterError::ReversedOdometer { w_y_mps: w[1] });
    }
    let wv = Vec3::<B>::from_vector(w);
    let k = wv.norm();
    let alpha_x = (w[2] / k).clamp(-1.0, 1.0).asin();
    let alpha_z = (-w[0]).atan2(w[1]);
    // Each of the 3 axes fits 1 pooled slope + 2 nuisance terms per window.
    let dof = (3 * samples).saturating_sub(3 + 6 * nm.fits).max(1);
    let s2 = ss / dof as f64;
    let sigma_w = (s2 / energy).sqrt();
    // The σ the data support: the score's variance from its two noises, the
    // accelerometer's random walk (every axis of w) and the odometer's white
    // noise (along w only, so k only), over the squared energy; the formal σ
    // where that is larger (a residual beyond what the two noises explain).
    let walk_var_w = walk_var_m2ps2 * nm.walk / (energy * energy);
    let odo_var_k = k * k * nm.odo_score / (energy * energy);
    let sigma_perp = walk_var_w.sqrt().max(sigma_w);
    let sigma_k = (walk_var_w + odo_var_k).sqrt().max(sigma_w);
    Ok(PreCalibration {
        k,
        mounting: MountingAngles {
            alpha_x_rad: alpha_x,
            alpha_y_rad: 0.0,
            alpha_z_rad: alpha_z,
        },
        w_b: wv,
        formal_sigma_k: sigma_w,
        formal_sigma_alpha_x_rad: sigma_w / k,
        formal_sigma_alpha_z_rad: sigma_w / (k * alpha_x.cos()),
        sigma_k,
        sigma_alpha_x_rad: sigma_perp / k,
        sigma_alpha_z_rad: sigma_perp / (k * alpha_x.cos()),
        windows_used: nm.fits,
        samples_used: samples,
        rms_residual_mps: (ss / (3 * samples) as f64).sqrt(),
        windows_refused: nm.refused,
        refused_only: nm.fits_refused_only,
        windows_excluded: nm.excluded,
        samples_down_weighted: nm.down_weighted,
    })
}

/// Every window `[start, end)` lies inside data of `len` samples (checked up front
/// when the data are in memory; a stream finds out at its end).
pub(crate) fn check_windows(windows: &[(usize, usize)], len: usize) -> Result<(), FilterError> {
    for (window, &(start, end)) in windows.iter().enumerate() {
        if start > end || end > len {
            return Err(FilterError::WindowOutOfRange {
                window,
                start,
                end,
                len,
            });
        }
    }
    Ok(())
}

/// Solves for `k`, `αx`, `αz` from the TYPE1 windows (`[start, end)` ranges of
/// IMU increment indices; increment `i` covers `(t_{i−1}, t_i]` and
/// `odo_speed_mps[i]` is the mean odometer speed over that interval):
/// a [`PreCalibrator`] over the slices.
///
/// Each window is first widened by [`pad_windows`]. Windows shorter than
/// [`MIN_WINDOW_SAMPLES`] are skipped; longer than [`MAX_WINDOW_S`], split.
pub fn precalibrate(
    samples: &[Sample],
    dt: SampleInterval,
    windows: &[(usize, usize)],
) -> Result<PreCalibration, FilterError> {
    check_windows(windows, samples.len())?;
    let mut pc = PreCalibrator::new(dt, windows)?;
    for s in samples {
        pc.push(s)?;
    }
    pc.finish()
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::pad::tests::imu_with_turns;

    /// Standard normal draws (splitmix64, Box–Muller): a fixed stream.
    struct Gauss(u64);

    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// A Monte Carlo of the odometer noise alone, white readings (σ = 0.01
    /// m/s) made into per-sample speeds of either structure: the noise
    /// energy the errors-in-variables correction removes is, on average, the
    /// energy the projected noise has, and the long-run variance estimated
    /// prices the score `Σ xᵢ nᵢ` of a smooth projected regressor. The white
    /// formulas (`d2/6`, what the fit used for both before) remove a third
    /// of the trapezoid's energy and price its score at a sixth, which this
    /// checks too.
    #[test]
    fn the_noise_moments_are_unbiased_for_both_structures() {
        let (n, trials, sigma) = (600, 2000, 0.01);
        let basis = poly_basis(n, 2, None);
        let mut x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.02).sin()).collect();
        project_out(&basis, &mut x, None);
        let xx: f64 = x.iter().map(|v| v * v).sum();
        for structure in [SpeedNoise::White, SpeedNoise::Trapezoid] {
            let mut g = Gauss(7);
            let (mut actual, mut est, mut white_est) = (0.0, 0.0, 0.0);
            let (mut score2, mut score_var, mut white_score_var) = (0.0, 0.0, 0.0);
            for _ in 0..trials {
                let r: Vec<f64> = (0..=n).map(|_| sigma * g.normal()).collect();
                let y: Vec<f64> = match structure {
                    SpeedNoise::White => r[1..].to_vec(),
                    SpeedNoise::Trapezoid => r.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect(),
                };
                let m = structure.moments(&y);
                let w = SpeedNoise::White.moments(&y);
                est += m.projected_energy(n as f64);
                white_est += w.projected_energy(n as f64);
                let mut yt = y.clone();
                project_out(&basis, &mut yt, None);
                actual += yt.iter().map(|v| v * v).sum::<f64>();
                score2 += x.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>().powi(2);
                score_var += m.long_run * xx;
                white_score_var += w.long_run * xx;
            }
            // Sampling error: 0.2 % (energy), 3 % (score variance) 1σ.
            let energy_ratio = est / actual;
            let score_ratio = score_var / score2;
            assert!(
                (energy_ratio - 1.0).abs() < 0.01,
                "{structure:?}: energy {energy_ratio}"
            );
            assert!(
                (score_ratio - 1.0).abs() < 0.12,
                "{structure:?}: score {score_ratio}"
            );
            let (white_energy, white_score) = (white_est / actual, white_score_var / score2);
            match structure {
                SpeedNoise::White => assert_eq!(white_est, est),
                SpeedNoise::Trapezoid => {
                    assert!((white_energy - 1.0 / 3.0).abs() < 0.01, "{white_energy}");
                    assert!((white_score - 1.0 / 6.0).abs() < 0.03, "{white_score}");
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// `walk_sum` is the variance of the score `Σ wᵢ dᵢ Vᵢ` per unit
        /// increment variance: checked against the direct double sum
        /// `Σᵢ Σⱼ wᵢdᵢ wⱼdⱼ Cov(Vᵢ, Vⱼ)`, with `Vᵢ = Σ_{m<i} εₘ + εᵢ/2` (the
        /// interval mean of the running sum) and the covariance summed over
        /// the increments, not taken from the tail-sum identity.
        #[test]
        fn walk_sum_is_the_score_variance_of_the_random_walk(
            d in proptest::collection::vec(-3.0f64..3.0, 1..40),
            weighted in proptest::bool::ANY,
        ) {
            let n = d.len();
            let w: Vec<f64> = (0..n).map(|i| if weighted { 0.2 + (i % 5) as f64 * 0.3 } else { 1.0 }).collect();
            // Coefficient of increment m in V_i: 1 for m < i, ½ for m = i, 0 beyond.
            let coef = |i: usize, m: usize| if m < i { 1.0 } else if m == i { 0.5 } else { 0.0 };
            let mut direct = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let cov: f64 = (0..n).map(|m| coef(i, m) * coef(j, m)).sum();
                    direct += w[i] * d[i] * w[j] * d[j] * cov;
                }
            }
            let fast = walk_sum(&d, weighted.then_some(&w[..]));
            prop_assert!((fast - direct).abs() <= 1e-9 * (1.0 + direct.abs()), "{fast} vs {direct}");
        }

        /// The EKF prior is never below 3σ of what the data support, however
        /// small the formal σ.
        #[test]
        fn the_prior_is_floored_at_three_supported_sigmas(
            formal in 1e-7f64..1e-3,
            supported in 1e-7f64..1e-2,
        ) {
            let mut pc = PreCalibration::nominal(0.0);
            pc.formal_sigma_k = formal;
            pc.formal_sigma_alpha_x_rad = formal;
            pc.formal_sigma_alpha_z_rad = formal;
            pc.sigma_k = supported;
            pc.sigma_alpha_x_rad = supported;
            pc.sigma_alpha_z_rad = supported;
            for p in pc.prior_sigmas(0.01) {
                prop_assert!(p >= PRIOR_FLOOR_SIGMAS * supported * (1.0 - 1e-12));
                prop_assert!(p >= crate::config::PRECAL_SIGMA_INFLATION * formal * (1.0 - 1e-12));
            }
        }

        /// What the pre-calibrator holds stays within its bound for any windows.
        #[test]
        fn buffer_stays_within_its_bound(
            raw in proptest::collection::vec((0usize..6000, 0usize..4000), 0..6),
            turns in proptest::collection::vec(0usize..6000, 0..6),
        ) {
            let len = 6000;
            let (imu, dt) = imu_with_turns(len, &turns);
            let windows: Vec<(usize, usize)> =
                raw.iter().map(|&(s, l)| (s, (s + l).min(len))).collect();
            let mut pc = PreCalibrator::with_max_window_s(dt, &windows, 60.0).expect("valid");
            let bound = pc.max_buffered_samples();
            prop_assert!(bound <= 1200 + 2 * 600 + 1);
            for m in &imu {
                pc.push(m).expect("finite");
                prop_assert!(pc.buffered_samples() <= bound, "{} > {}", pc.buffered_samples(), bound);
            }
        }
    }
}
