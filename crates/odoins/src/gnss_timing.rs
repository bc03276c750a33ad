//! The GNSS fixes' timing against the odometer: the lag at which the fixes'
//! speed over ground best matches the odometer's speed, with its σ.
//!
//! Why: a GNSS latency the sensors file does not declare (`[gnss] delay_s`)
//! dates each velocity fix late, and where the car accelerates the filter
//! reads the difference as a scale-factor and attitude error. Measured on
//! comma2k19 (fixes shifted by hand, `delay_s` = 0.18 s declared): 0.6 s
//! undeclared put k 2.4σ off with health `ok` and only 9 of 632 updates
//! rejected; the innovation gate cannot see it because the fixes stay smooth.
//!
//! The model, for each trial lag `δ` on a grid: `g_i = s · o(t_i − δ) + e_i`,
//! with `g_i` the fix's horizontal speed at its (declared-delay-corrected)
//! time `t_i`, `o` the odometer speed from the straight line fitted to its
//! readings within ±[`SMOOTH_HALF_WIDTH_S`] of `t_i − δ` (each reading dated
//! at its interval's middle), `s` the best scale (≈ the odometer's `k`,
//! fitted per lag). The lag with the least residual sum
//! `RSS(δ) = Σg² − (Σgo)²/Σo²` is the estimate. Its σ is the sandwich
//! (heteroscedastic-robust) one of the joint fit of scale and lag,
//! `A⁻¹ B A⁻¹` with `A = Σ J Jᵀ`, `B = Σ (J r)(J r)ᵀ`, `J = (o, −s o′)`,
//! `r` the residuals at the least one: the information of the lag is where
//! the odometer's (smoothed) slope `o′` is, and its noise is the residuals
//! found there. It is inflated by `√(τ / Δ)` for fixes `Δ` apart whose errors
//! are correlated over `τ` (as the filter's fixes are,
//! `[gnss] correlation_time_s`). A drive at constant speed has `o′ = 0`: the
//! σ is then large and nothing is claimed. Fixes in turns
//! ([`MAX_TURN_RATE_RADPS`]: the antenna's speed differs from the odometer
//! point's by the unknown lever arm's `ω × l`) and at low speed
//! ([`MIN_SPEED_MPS`]: slow fixes are cut by their own noisy speed) are left
//! out, as the model has no term for them.
//!
//! Measured on the simulated MEMS drive (`mems_gnss.toml`, true offset 0,
//! 40 seeds): with the scenario's truths the offsets' RMS in units of their
//! σ is 1.10 (σ about 10 ms), with truths drawn as `odoins montecarlo` draws
//! them (odometer lever arm from its 5 m prior) 1.10; no offset is applied.
//! Before (the slope between neighbouring raw readings, whose 1.4 m/s² noise
//! dominated `Σ o′²`, a white least-squares σ, no turns left out): 7.0 and
//! 7.1, offsets up to 45 ms with σ 3 ms, and seed 31's drawn truths had a
//! false 67 ms applied, which put the heading 9σ and the lever arm 6σ off
//! with health `ok`; seed 0's drawn 10 m lever arm made 163 turning fixes
//! outliers and pulled the scale to 1.0070 (true k 1.002; now 1.0020).
//! comma2k19 (0.18 s declared): −9 ± 14 ms over 542
//! fixes (14 in turns left out), was −17 ± 5 ms: the CAN speed's
//! reading-to-reading noise had overstated the information there too.
//!
//! Streaming: the sums are per lag, and each fix is taken once the drive has
//! passed its time plus the largest lag and the smoothing window, from a
//! buffer of the last `2·(MAX_LAG_S + SMOOTH_HALF_WIDTH_S)` of samples;
//! memory does not grow with the drive.

use std::collections::VecDeque;

use odoins_filter::GnssVelocityFix;
use serde::{Deserialize, Serialize};

/// Largest lag tried either way (s).
pub const MAX_LAG_S: f64 = 1.0;
/// Step of the lag grid (s).
pub const LAG_STEP_S: f64 = 0.01;
/// Fewest fixes for an estimate.
pub const MIN_FIXES: usize = 20;
/// A fix whose speed no lag brings within this (m/s) plus
/// [`OUTLIER_FRACTION`] of the odometer's is an outlier: far above a
/// receiver's speed noise (0.1–0.3 m/s) and a scale factor's share, far below
/// a 30 m position jump's 15 m/s over a 2 s window.
pub const OUTLIER_MPS: f64 = 1.0;
/// See [`OUTLIER_MPS`]: room for the scale factor (a tyre 10 % off).
pub const OUTLIER_FRACTION: f64 = 0.1;
/// Half-width (s) of the local straight line fitted to the odometer around
/// each trial time, whose value and slope the fit uses. Why: a single 100 Hz
/// reading's noise (mems_gnss: 0.01 m/s) gives a slope between neighbours of
/// 1.4 m/s² noise, above the drive's true accelerations (≤ 1 m/s²), and
/// the interpolated readings' noise, new at every lag, scatters the residual
/// sum's minimum (the estimator before, mems_gnss, 40 seeds, no true offset:
/// offsets of 20 ms RMS with a claimed σ of 3 ms; now 11 ms with 10 ms).
/// Over ±0.25 s (50 readings) the slope's noise is 0.01 m/s², the value's
/// 1.4 mm/s, and the line's bias from the speed's curvature (`o'' h²/6`) is
/// 1.6 mm/s at mems_gnss's 0.16 m/s³, all far below a receiver's 0.1 m/s.
pub const SMOOTH_HALF_WIDTH_S: f64 = 0.25;
/// Fixes where the IMU turns faster than this (rad/s, the magnitude of the
/// mean rotation rate over the smoothing window) are left out: there the antenna moves
/// at `ω × l` against the odometer's point, `l` the unknown lever arm between
/// them (mems_gnss: 2 m across, 0.5 m/s at its 15 °/s turns), an error the
/// speed model has no term for and that stays correlated over the turn. At
/// 2 °/s a 2 m lever arm gives 0.07 m/s.
pub const MAX_TURN_RATE_RADPS: f64 = 0.035;
/// Fixes where the smoothed odometer is below this at some lag (m/s) are left
/// out: fixes slower than `odoins_filter::gnss::MIN_COURSE_SPEED_MPS` (2 m/s)
/// never reach the estimator, so near that speed only the fixes whose noise
/// is positive remain, and a simulated receiver's speed is clipped at 0. At
/// 3 m/s a 0.3 m/s receiver noise is 3σ above the cut.
pub const MIN_SPEED_MPS: f64 = 3.0;

/// The estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GnssTiming {
    /// How late the fixes are against the odometer after the declared
    /// `delay_s` (s; positive: a fix describes the vehicle `offset_s` before
    /// its time stamp).
    pub offset_s: f64,
    /// Its 1σ (s).
    pub sigma_s: f64,
    /// The scale of the fit at that lag (GNSS speed / odometer reading).
    pub scale: f64,
    /// Fixes used.
    pub fixes: usize,
    /// Fixes left out as outliers ([`OUTLIER_MPS`]).
    #[serde(default)]
    pub outliers: usize,
    /// Fixes left out because the vehicle turned ([`MAX_TURN_RATE_RADPS`]) or
    /// was slow ([`MIN_SPEED_MPS`]) there.
    #[serde(default)]
    pub turning_or_slow: usize,
    /// Whether the least residual lay on the grid's edge (then the true lag
    /// may be beyond ±[`MAX_LAG_S`]).
    pub at_grid_edge: bool,
}

/// Per lag, the sums over the fixes of `g` (fix speed), `x` (smoothed
/// odometer at `t − δ`) and `d` (its slope): the first five give the fit and
/// the sandwich's bread, the rest its meat `Σ (J r)(J r)ᵀ` with `r = g − s x`,
/// `J = (x, −s d)`, expanded in powers of the scale `s` (fitted at the end).
#[derive(Debug, Clone, Copy, Default)]
struct LagSums {
    gg: f64,
    gx: f64,
    xx: f64,
    xd: f64,
    dd: f64,
    xxgg: f64,
    xxxg: f64,
    xxxx: f64,
    xdgg: f64,
    xxdg: f64,
    xxxd: f64,
    ddgg: f64,
    ddxg: f64,
    ddxx: f64,
}

impl LagSums {
    fn add(&mut self, g: f64, x: f64, d: f64) {
        let (gg, xx, dd) = (g * g, x * x, d * d);
        self.gg += gg;
        self.gx += g * x;
        self.xx += xx;
        self.xd += x * d;
        self.dd += dd;
        self.xxgg += xx * gg;
        self.xxxg += xx * x * g;
        self.xxxx += xx * xx;
        self.xdgg += x * d * gg;
        self.xxdg += xx * d * g;
        self.xxxd += xx * x * d;
        self.ddgg += dd * gg;
        self.ddxg += dd * x * g;
        self.ddxx += dd * xx;
    }

    /// Residual sum at the best scale.
    fn rss(&self) -> f64 {
        self.gg - self.gx * self.gx / self.xx
    }

    /// The lag's variance (s²) from the sandwich `A⁻¹ B A⁻¹` of the fit of
    /// (scale, lag), `A = Σ J Jᵀ`, `B = Σ (J r)(J r)ᵀ` (heteroscedastic-
    /// robust, HC1: × n/(n − 2)), for `n` fixes; infinite without information.
    fn lag_variance(&self, n: usize) -> f64 {
        let s = self.gx / self.xx;
        let (a11, a12, a22) = (self.xx, -s * self.xd, s * s * self.dd);
        let det = a11 * a22 - a12 * a12;
        let b11 = self.xxgg - 2.0 * s * self.xxxg + s * s * self.xxxx;
        let b12 = -s * (self.xdgg - 2.0 * s * self.xxdg + s * s * self.xxxd);
        let b22 = s * s * (self.ddgg - 2.0 * s * self.ddxg + s * s * self.ddxx);
        let v = (a12 * a12 * b11 - 2.0 * a12 * a11 * b12 + a11 * a11 * b22) / (det * det);
        let hc1 = n as f64 / (n as f64 - 2.0).max(1.0);
        if det > 0.0 && v.is_finite() && v > 0.0 {
            v * hc1
        } else {
            f64::INFINITY
        }
    }
}

/// Accumulates the per-lag sums while the drive's samples pass.
#[derive(Debug, Clone)]
pub struct GnssTimingEstimator {
    /// (time, horizontal speed) of the fixes not yet taken, in time order.
    pending: VecDeque<(f64, f64)>,
    /// The last samples (odometer reading or `None`, rotation rate), one per
    /// sample from sample number `first`, each dated at its interval's middle:
    /// enough for every lag's smoothing window of the next fix.
    odo: VecDeque<(Option<f64>, [f64; 3])>,
    first: usize,
    dt_s: f64,
    samples: usize,
    lags: Vec<f64>,
    sums: Vec<LagSums>,
    taken: usize,
    outliers: usize,
    turning_or_slow: usize,
    inflation: f64,
}

impl GnssTimingEstimator {
    /// For the horizontal `fixes` (vertical ones are skipped) on the drive's
    /// time axis, samples `dt_s` apart, fix errors correlated over
    /// `correlation_time_s`.
    pub fn new(fixes: &[GnssVelocityFix], dt_s: f64, correlation_time_s: f64) -> Self {
        let mut pending: Vec<(f64, f64)> = fixes
            .iter()
            .filter(|f| f.v_u_mps.is_none())
            .map(|f| (f.t_s, f.v_en_mps[0].hypot(f.v_en_mps[1])))
            .collect();
        pending.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut gaps: Vec<f64> = pending
            .windows(2)
            .map(|w| w[1].0 - w[0].0)
            .filter(|d| *d > 0.0)
            .collect();
        gaps.sort_by(f64::total_cmp);
        let inflation = gaps
            .get(gaps.len() / 2)
            .map_or(1.0, |d| (correlation_time_s / d).max(1.0).sqrt());
        let n = (MAX_LAG_S / LAG_STEP_S).round() as i64;
        let lags: Vec<f64> = (-n..=n).map(|i| i as f64 * LAG_STEP_S).collect();
        Self {
            pending: pending.into(),
            odo: VecDeque::new(),
            first: 0,
            dt_s,
            samples: 0,
            sums: vec![LagSums::default(); lags.len()],
            lags,
            taken: 0,
            outliers: 0,
            turning_or_slow: 0,
            inflation,
        }
    }

    /// The next sample's odometer reading (`None`: excluded or missing) and
    /// its rotation rate (rad/s, `Δθ / dt`, any frame fixed to the IMU). The
    /// rate is averaged over the window before its magnitude is taken: a
    /// phone gyro's white noise (comma2k19: up to 7.7 °/√h, 0.02 rad/s per
    /// 100 Hz sample) would otherwise read as a turn.
    pub fn push(&mut self, odometer_mps: Option<f64>, rotation_rate_radps: [f64; 3]) {
        let t_mid = (self.samples as f64 + 0.5) * self.dt_s;
        self.samples += 1;
        self.odo.push_back((odometer_mps, rotation_rate_radps));
        let keep = 2.0 * (MAX_LAG_S + SMOOTH_HALF_WIDTH_S) + 4.0 * self.dt_s;
        let keep_n = (keep / self.dt_s).ceil() as usize + 2;
        while self.odo.len() > keep_n {
            self.odo.pop_front();
            self.first += 1;
        }
        // A fix is taken once the odometer covers every lag's window.
        while let Some(&(t, g)) = self.pending.front() {
            if t + MAX_LAG_S + SMOOTH_HALF_WIDTH_S + self.dt_s > t_mid {
                break;
            }
            self.pending.pop_front();
            self.take(t, g);
        }
    }

    /// The buffered samples whose middles lie within the smoothing window
    /// about `t`, as buffer indices; `None` where the window leaves the buffer.
    fn window(&self, t: f64) -> Option<core::ops::RangeInclusive<usize>> {
        let h = SMOOTH_HALF_WIDTH_S;
        let lo = ((t - h) / self.dt_s - 0.5).ceil();
        let hi = ((t + h) / self.dt_s - 0.5).floor();
        if lo < self.first as f64 || hi < lo {
            return None;
        }
        let (lo, hi) = (lo as usize - self.first, hi as usize - self.first);
        (hi < self.odo.len()).then_some(lo..=hi)
    }

    /// Adds fix `(t, g)` to every lag's sums, where the odometer covers it,
    /// the vehicle neither turns nor crawls, and some lag brings the
    /// odometer near it.
    fn take(&mut self, t: f64, g: f64) {
        let Some(w) = self.window(t) else {
            return;
        };
        let n = (w.end() - w.start() + 1) as f64;
        let mut mean = [0.0; 3];
        for s in self.odo.range(w) {
            for (m, r) in mean.iter_mut().zip(s.1) {
                *m += r / n;
            }
        }
        let rate = mean.iter().map(|m| m * m).sum::<f64>().sqrt();
        if rate > MAX_TURN_RATE_RADPS {
            self.turning_or_slow += 1;
            return;
        }
        let mut row = Vec::with_capacity(self.lags.len());
        for &lag in &self.lags {
            match self.odometer_at(t - lag) {
                Some(v) => row.push(v),
                // Only fixes every lag sees: the lags' sums must be over the
                // same fixes.
                None => return,
            }
        }
        if row.iter().any(|&(x, _)| x < MIN_SPEED_MPS) {
            self.turning_or_slow += 1;
            return;
        }
        // An outlier (a position jump's velocity, a fix of another vehicle)
        // would weigh as its square: a fix no lag brings within
        // OUTLIER_MPS + OUTLIER_FRACTION·speed of the odometer is left out.
        let near = row
            .iter()
            .any(|&(o, _)| (g - o).abs() <= OUTLIER_MPS + OUTLIER_FRACTION * o.abs());
        if !near {
            self.outliers += 1;
            return;
        }
        for (s, (x, d)) in self.sums.iter_mut().zip(row) {
            s.add(g, x, d);
        }
        self.taken += 1;
    }

    /// Odometer speed and its rate of change at `t`: the least-squares line
    /// through the readings within ±[`SMOOTH_HALF_WIDTH_S`] (each dated at
    /// its interval's middle), evaluated at `t`; `None` outside the buffer or
    /// where a reading in the window is missing.
    fn odometer_at(&self, t: f64) -> Option<(f64, f64)> {
        let w = self.window(t)?;
        let t0 = (self.first + w.start()) as f64 + 0.5;
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, s) in self.odo.range(w).enumerate() {
            let y = s.0?;
            let x = i as f64;
            n += 1.0;
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
        }
        let var = sxx - sx * sx / n;
        if n < 3.0 || var <= 0.0 {
            return None;
        }
        // In sample steps from the window's first middle.
        let slope = (sxy - sx * sy / n) / var;
        let at = t / self.dt_s - t0;
        Some((sy / n + slope * (at - sx / n), slope / self.dt_s))
    }

    /// The estimate, or `None` with fewer than [`MIN_FIXES`] fixes or no
    /// speed in them.
    pub fn finish(&self) -> Option<GnssTiming> {
        if self.taken < MIN_FIXES {
            return None;
        }
        let (best, s) = self
            .sums
            .iter()
            .enumerate()
            .filter(|(_, s)| s.xx > 0.0)
            .min_by(|a, b| a.1.rss().total_cmp(&b.1.rss()))?;
        let scale = s.gx / s.xx;
        let sigma_s = s.lag_variance(self.taken).sqrt() * self.inflation;
        // Between grid points: the vertex of the parabola through the least
        // residual and its neighbours.
        let mut offset_s = self.lags[best];
        if best > 0 && best + 1 < self.lags.len() {
            let (m, z, p) = (
                self.sums[best - 1].rss(),
                s.rss(),
                self.sums[best + 1].rss(),
            );
            let curv = m - 2.0 * z + p;
            if curv > 0.0 {
                offset_s -= 0.5 * LAG_STEP_S * (p - m) / curv;
            }
        }
        Some(GnssTiming {
            offset_s,
            sigma_s,
            scale,
            fixes: self.taken,
            outliers: self.outliers,
            turning_or_slow: self.turning_or_slow,
            at_grid_edge: best == 0 || best + 1 == self.lags.len(),
        })
    }
}

/// Least GNSS timing error (s) the pipeline removes, and the most the
/// `gnss_timing` health check lets pass: comma2k19's fixes, with its
/// measured 0.18 s declared, read 9 ± 14 ms early against the CAN speed
/// (within 1σ of the declared figure; the least-squares σ before read
/// 17 ± 5 ms); a 0.3 s error left k unmoved (−0.02σ), 0.6 s put it 2.4σ off.
pub const MIN_COMPENSATED_OFFSET_S: f64 = 0.05;

/// The GNSS input of a run after its timing was judged.
#[derive(Debug, Clone)]
pub struct TimedGnss {
    /// The fixes, moved back by the applied offset.
    pub input: crate::pipeline::GnssInput,
    /// The estimate (`None`: too few fixes).
    pub estimated: Option<GnssTiming>,
    /// The offset removed (s), when the estimate was beyond 3σ and
    /// [`MIN_COMPENSATED_OFFSET_S`] and inside the lag grid.
    pub applied_s: Option<f64>,
}

impl TimedGnss {
    /// The timing error left in the fixes the filter uses (s): what the
    /// estimate says was not removed (0 without an estimate).
    /// Only a residual beyond 3σ counts: a drive without speed changes
    /// measures no timing, and that is no fault of the fixes.
    pub fn residual_s(&self) -> f64 {
        self.estimated
            .map(|g| (g.offset_s - self.applied_s.unwrap_or(0.0), g.sigma_s))
            .filter(|(r, sigma)| r.abs() > 3.0 * sigma)
            .map_or(0.0, |(r, _)| r)
    }
}

/// Measures the timing of `input`'s fixes against the odometer of `drive` (one
/// screened pass) and removes a significant offset from them (see the module doc).
pub fn judge(
    drive: &dyn crate::pipeline::DriveSource<crate::pipeline::PipelineError>,
    noise: &odoins_filter::SensorNoise,
    input: &crate::pipeline::GnssInput,
) -> Result<TimedGnss, crate::pipeline::PipelineError> {
    let dt_s = drive.info().interval.seconds();
    let mut est = GnssTimingEstimator::new(&input.fixes, dt_s, input.correlation_time_s);
    crate::pipeline::screened_pass(drive, noise, usize::MAX, &mut |s| {
        let d = s.imu().dtheta_b;
        est.push(s.odometer(), [d.x(), d.y(), d.z()].map(|a| a / dt_s));
        Ok(())
    })?;
    let estimated = est.finish();
    let applied_s = estimated
        .filter(|g| {
            !g.at_grid_edge
                && g.offset_s.abs() >= MIN_COMPENSATED_OFFSET_S
                && g.offset_s.abs() > 3.0 * g.sigma_s
        })
        .map(|g| g.offset_s);
    let mut input = input.clone();
    if let Some(d) = applied_s {
        for f in &mut input.fixes {
            f.t_s -= d;
        }
        if let Some(c) = &mut input.first_course {
            c.0 -= d;
        }
    }
    Ok(TimedGnss {
        input,
        estimated,
        applied_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A speed profile with accelerations and braking, the fixes `late_s` late
    /// and `k` times the odometer, with a little noise: the estimate finds the
    /// lateness within its σ, and the σ is of the size the noise gives.
    #[test]
    fn a_late_gnss_is_found_within_its_sigma() {
        let dt = 0.01;
        let speed = |t: f64| 8.0 + 3.0 * (t / 4.0).sin() + 1.5 * (t / 1.7).cos();
        for late_s in [0.0, 0.25, -0.4, 0.6] {
            let fixes: Vec<GnssVelocityFix> = (0..600)
                .map(|i| {
                    let t = 1.0 + i as f64 * 0.1;
                    // A deterministic "noise" of ±2 cm/s.
                    let e = 0.02 * ((i as f64 * 12.9898).sin() * 43_758.545).fract();
                    GnssVelocityFix::from_speed_course(
                        t,
                        1.01 * speed(t - late_s) + e,
                        0.3,
                        0.1,
                        0.01,
                    )
                })
                .collect();
            let mut est = GnssTimingEstimator::new(&fixes, dt, 0.1);
            for k in 0..6300 {
                est.push(Some(speed((k as f64 + 0.5) * dt)), [0.0; 3]);
            }
            let g = est.finish().expect("an estimate");
            eprintln!("late {late_s}: {g:?}");
            assert!((g.offset_s - late_s).abs() <= 3.0 * g.sigma_s, "{g:?}");
            assert!(g.sigma_s < 0.02, "{g:?}");
            assert!((g.scale - 1.01).abs() < 1e-3, "{g:?}");
            assert!(!g.at_grid_edge);
        }
    }

    /// The case the estimator before failed (mems_gnss: RMS offset/σ 7.0
    /// over 40 seeds): a 100 Hz odometer with 0.01 m/s noise per reading,
    /// 10 Hz fixes with 0.1 m/s, no offset, speed changes in two 10 s spells
    /// of a 150 s drive at otherwise constant speed. Over 40 seeds the
    /// offsets' RMS in units of their σ is near 1 (measured 1.05).
    #[test]
    fn a_noisy_odometer_without_offset_is_covered_by_the_sigma() {
        let dt = 0.01;
        let speed =
            |t: f64| 8.0 + 3.0 * ((t - 40.0) / 5.0).tanh() - 3.0 * ((t - 110.0) / 5.0).tanh();
        let mut z2 = 0.0;
        let seeds = 40;
        for seed in 0..seeds {
            let mut noise = crate::montecarlo::Normals::new(seed);
            let fixes: Vec<GnssVelocityFix> = (0..1480)
                .map(|i| {
                    let t = 1.0 + i as f64 * 0.1;
                    let g = speed(t) + 0.1 * noise.draw();
                    GnssVelocityFix::from_speed_course(t, g, 0.3, 0.1, 0.01)
                })
                .collect();
            let mut est = GnssTimingEstimator::new(&fixes, dt, 0.0);
            for k in 0..15_000 {
                let o = speed((k as f64 + 0.5) * dt) + 0.01 * noise.draw();
                est.push(Some(o), [0.0; 3]);
            }
            let g = est.finish().expect("an estimate");
            let z = g.offset_s / g.sigma_s;
            assert!(z.abs() < 4.0, "seed {seed}: {g:?}");
            z2 += z * z;
        }
        let rms = (z2 / seeds as f64).sqrt();
        eprintln!("RMS offset/sigma over {seeds} seeds: {rms:.3}");
        assert!((0.7..=1.4).contains(&rms), "{rms}");
    }

    /// Speed changes while the vehicle turns, with the antenna 2 m to the
    /// side of the odometer's point: the fixes read `ω · 2 m` more than the
    /// odometer (0.6 m/s at 0.3 rad/s), which correlates with the
    /// deceleration during the turns. Told the rotation rate, the estimator
    /// leaves the turns out and finds no offset within 3σ (measured
    /// 6.2 ± 3.9 ms, 231 fixes left out); told none, the turns pull the lag
    /// far beyond 3σ (measured 205 ± 12 ms).
    #[test]
    fn turns_with_the_antenna_off_the_odometer_are_left_out() {
        let dt = 0.01;
        let speed = |t: f64| 10.0 + 2.0 * (core::f64::consts::TAU * t / 20.0).sin();
        // Turns over [25, 35] and [65, 75] s, where the speed falls.
        let rate = |t: f64| {
            let x = (t % 40.0 - 25.0) / 10.0;
            if (0.0..1.0).contains(&x) {
                0.3 * (core::f64::consts::PI * x).sin().powi(2)
            } else {
                0.0
            }
        };
        let mut noise = crate::montecarlo::Normals::new(7);
        let fixes: Vec<GnssVelocityFix> = (0..1180)
            .map(|i| {
                let t = 1.0 + i as f64 * 0.1;
                let g = speed(t) + 2.0 * rate(t) + 0.05 * noise.draw();
                GnssVelocityFix::from_speed_course(t, g, 0.3, 0.1, 0.01)
            })
            .collect();
        let run = |told: bool| {
            let mut est = GnssTimingEstimator::new(&fixes, dt, 0.0);
            for k in 0..12_000 {
                let t = (k as f64 + 0.5) * dt;
                est.push(Some(speed(t)), [0.0, 0.0, if told { rate(t) } else { 0.0 }]);
            }
            est.finish().expect("an estimate")
        };
        let (screened, blind) = (run(true), run(false));
        eprintln!("told the rate: {screened:?}\nblind: {blind:?}");
        assert!(screened.turning_or_slow > 100, "{screened:?}");
        assert!(
            screened.offset_s.abs() <= 3.0 * screened.sigma_s,
            "{screened:?}"
        );
        assert!(blind.offset_s.abs() > 3.0 * blind.sigma_s, "{blind:?}");
    }

    /// At constant speed the lag has no information: the σ says so.
    #[test]
    fn a_constant_speed_gives_no_timing() {
        let fixes: Vec<GnssVelocityFix> = (0..300)
            .map(|i| GnssVelocityFix::from_speed_course(1.0 + i as f64 * 0.1, 10.0, 0.0, 0.1, 0.01))
            .collect();
        let mut est = GnssTimingEstimator::new(&fixes, 0.01, 1.0);
        for _ in 0..3300 {
            est.push(Some(10.0), [0.0; 3]);
        }
        let g = est.finish().expect("enough fixes");
        assert!(g.sigma_s.is_infinite() || g.sigma_s > 1.0, "{g:?}");
    }
}
