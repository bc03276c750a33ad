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
//! time `t_i`, `o` the odometer speed interpolated between the interval means
//! of the samples (each dated at its interval's middle), `s` the best
//! scale (≈ the odometer's `k`, fitted per lag). The lag with the least
//! residual sum `RSS(δ) = Σg² − (Σgo)²/Σo²` is the estimate; its σ is the
//! least-squares one, `σ_δ² = σ_e² / Σ (s o′)²` with `σ_e² = RSS_min / (n − 1)`,
//! inflated by `√(τ / Δ)` for fixes `Δ` apart whose errors are correlated
//! over `τ` (as the filter's fixes are, `[gnss] correlation_time_s`).
//! A drive at constant speed has `o′ = 0`: the σ is then large and nothing
//! is claimed.
//!
//! Streaming: the sums are per lag, and each fix is taken once the drive has
//! passed its time plus the largest lag, from a buffer of the last
//! [`MAX_LAG_S`]·2 of odometer means; memory does not grow with the drive.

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
    /// Whether the least residual lay on the grid's edge (then the true lag
    /// may be beyond ±[`MAX_LAG_S`]).
    pub at_grid_edge: bool,
}

/// Accumulates the per-lag sums while the drive's samples pass.
#[derive(Debug, Clone)]
pub struct GnssTimingEstimator {
    /// (time, horizontal speed) of the fixes not yet taken, in time order.
    pending: VecDeque<(f64, f64)>,
    /// Odometer interval means (time of the interval's middle, speed), the
    /// last `2·MAX_LAG_S + 2·dt` of them.
    odo: VecDeque<(f64, f64)>,
    dt_s: f64,
    samples: usize,
    lags: Vec<f64>,
    /// Per lag: Σ g², Σ g o, Σ o², Σ o′² (the last for the σ).
    sums: Vec<[f64; 4]>,
    taken: usize,
    outliers: usize,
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
            dt_s,
            samples: 0,
            sums: vec![[0.0; 4]; lags.len()],
            lags,
            taken: 0,
            outliers: 0,
            inflation,
        }
    }

    /// The next sample's odometer reading (`None`: excluded or missing).
    pub fn push(&mut self, odometer_mps: Option<f64>) {
        let t_mid = (self.samples as f64 + 0.5) * self.dt_s;
        self.samples += 1;
        if let Some(y) = odometer_mps {
            self.odo.push_back((t_mid, y));
        }
        let keep = 2.0 * MAX_LAG_S + 4.0 * self.dt_s;
        while self.odo.front().is_some_and(|o| o.0 < t_mid - keep) {
            self.odo.pop_front();
        }
        // A fix is taken once the odometer covers t − δ for every lag.
        while let Some(&(t, g)) = self.pending.front() {
            if t + MAX_LAG_S + self.dt_s > t_mid {
                break;
            }
            self.pending.pop_front();
            self.take(t, g);
        }
    }

    /// Adds fix `(t, g)` to every lag's sums, where the odometer covers it and
    /// some lag brings the odometer near it.
    fn take(&mut self, t: f64, g: f64) {
        let mut all = true;
        let mut row = Vec::with_capacity(self.lags.len());
        for &lag in &self.lags {
            match self.odometer_at(t - lag) {
                Some(v) => row.push(v),
                None => {
                    all = false;
                    break;
                }
            }
        }
        // Only fixes every lag sees: the lags' sums must be over the same fixes.
        if !all {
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
        for (s, (o, d)) in self.sums.iter_mut().zip(row) {
            s[0] += g * g;
            s[1] += g * o;
            s[2] += o * o;
            s[3] += d * d;
        }
        self.taken += 1;
    }

    /// Odometer speed and its rate of change at `t` (linear between the
    /// interval means either side); `None` outside the buffer or across a
    /// missing reading.
    fn odometer_at(&self, t: f64) -> Option<(f64, f64)> {
        let j = self.odo.partition_point(|o| o.0 <= t);
        if j == 0 || j >= self.odo.len() {
            return None;
        }
        let (a, b) = (self.odo[j - 1], self.odo[j]);
        let span = b.0 - a.0;
        if span > 1.5 * self.dt_s {
            return None;
        }
        let slope = (b.1 - a.1) / span;
        Some((a.1 + slope * (t - a.0), slope))
    }

    /// The estimate, or `None` with fewer than [`MIN_FIXES`] fixes or no
    /// speed in them.
    pub fn finish(&self) -> Option<GnssTiming> {
        if self.taken < MIN_FIXES {
            return None;
        }
        let rss = |s: &[f64; 4]| s[0] - s[1] * s[1] / s[2];
        let (best, s) = self
            .sums
            .iter()
            .enumerate()
            .filter(|(_, s)| s[2] > 0.0)
            .min_by(|a, b| rss(a.1).total_cmp(&rss(b.1)))?;
        let scale = s[1] / s[2];
        let sigma_e2 = rss(s).max(0.0) / (self.taken - 1) as f64;
        // Σ (s o′)²: the information of the lag.
        let info = scale * scale * s[3];
        let sigma_s = if info > 0.0 {
            (sigma_e2 / info).sqrt() * self.inflation
        } else {
            f64::INFINITY
        };
        // Between grid points: the vertex of the parabola through the least
        // residual and its neighbours.
        let mut offset_s = self.lags[best];
        if best > 0 && best + 1 < self.lags.len() {
            let (m, z, p) = (rss(&self.sums[best - 1]), rss(s), rss(&self.sums[best + 1]));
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
            at_grid_edge: best == 0 || best + 1 == self.lags.len(),
        })
    }
}

/// Least GNSS timing error (s) the pipeline removes, and the most the
/// `gnss_timing` health check lets pass: comma2k19's fixes, with its
/// measured 0.18 s declared, read 17 ± 5 ms early against the CAN speed (the
/// declared figure's rounding); a 0.3 s error left k unmoved (−0.02σ), 0.6 s
/// put it 2.4σ off.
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
        est.push(s.odometer());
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
                est.push(Some(speed((k as f64 + 0.5) * dt)));
            }
            let g = est.finish().expect("an estimate");
            eprintln!("late {late_s}: {g:?}");
            assert!((g.offset_s - late_s).abs() <= 3.0 * g.sigma_s, "{g:?}");
            assert!(g.sigma_s < 0.02, "{g:?}");
            assert!((g.scale - 1.01).abs() < 1e-3, "{g:?}");
            assert!(!g.at_grid_edge);
        }
    }

    /// At constant speed the lag has no information: the σ says so.
    #[test]
    fn a_constant_speed_gives_no_timing() {
        let fixes: Vec<GnssVelocityFix> = (0..300)
            .map(|i| GnssVelocityFix::from_speed_course(1.0 + i as f64 * 0.1, 10.0, 0.0, 0.1, 0.01))
            .collect();
        let mut est = GnssTimingEstimator::new(&fixes, 0.01, 1.0);
        for _ in 0..3300 {
            est.push(Some(10.0));
        }
        let g = est.finish().expect("enough fixes");
        assert!(g.sigma_s.is_infinite() || g.sigma_s > 1.0, "{g:?}");
    }
}
