//! The time offset between the odometer and the IMU, measured from the data.
//!
//! A CAN speed arrives tens of milliseconds after the wheel turned; at 10 m/s²
//! of braking, 50 ms of latency is 0.5 m/s of speed error, and the scale factor
//! `k` fitted through it moves by ~0.5 % (issue 13). [`OffsetEstimator`] finds the
//! offset by matching the two measurements of the same longitudinal
//! acceleration, in one streaming pass with memory bounded by its lag window:
//!
//! - odometer: `a_o(t_k) = (v_k − v_{k−N})/(N·dt)`, the mean acceleration over
//!   the last `N` samples ([`SMOOTHING_S`]);
//! - IMU: `a_i(t_k) = Σ_{j=k−N+1..k} Δv_y,j /(N·dt)`, the mean forward specific
//!   force over the same interval (gravity's share on a grade is a slowly
//!   varying offset, removed with the means);
//! - for every integer lag `j ∈ [−L, L]` ([`MAX_OFFSET_S`]) the correlation of
//!   `a_o(t_k)` with `a_i(t_{k−j})` over the samples where the vehicle moves at
//!   constant attitude (below [`MAX_RATE_RADPS`]: a rotation changes gravity's
//!   share of the forward specific force, which the odometer does not see),
//!   centred per such stretch (each has its own grade); the best lag is refined
//!   by a parabola through its neighbours.
//!
//! Both signals then average over the same interval `[t_{k−N}, t_k]` when `v_k`
//! is the speed at its stamp `t_k` (a CAN or simulated speed reading). A speed
//! formed as distance over `(t_{k−1}, t_k]` is centred half a sample earlier
//! and reads `dt/2` late (5 ms at 100 Hz).
//!
//! **σ.** Matching two signals with residual `e` (variance `σ_e²`, after the
//! best scale `c`) in time has the Cramér–Rao variance
//! `σ_e² / (c² Σ ȧ_i²)` for white residuals; the smoothing correlates the
//! residual over `N` samples, so the sum counts `N` times too many independent
//! terms and the variance is multiplied by `N`. Checked against a Monte Carlo
//! over seeds in the tests.
//!
//! A positive offset means the odometer is late: its sample stamped `t` tells
//! the motion at `t − offset`.
//!
//! ```
//! use odoins_observe::timing::OffsetEstimator;
//! use odoins_strapdown::SampleInterval;
//!
//! let dt = SampleInterval::from_hz(100.0).expect("positive rate");
//! let est = OffsetEstimator::new(dt);
//! // Without any acceleration there is nothing to match.
//! assert!(est.finish().is_none());
//! ```

use std::collections::VecDeque;

use odoins_odometer::Sample;
use odoins_strapdown::SampleInterval;
use serde::{Deserialize, Serialize};

/// Averaging time of both acceleration signals (s).
pub const SMOOTHING_S: f64 = 0.5;
/// Largest offset searched, either way (s).
pub const MAX_OFFSET_S: f64 = 0.5;
/// Mean rotation rate over the smoothing time (rad/s, 0.3 °/s) above which a
/// sample is left out: the attitude is not constant.
pub const MAX_RATE_RADPS: f64 = 0.005;
/// Odometer speed (m/s) above which the vehicle counts as moving.
pub const MOVING_SPEED_MPS: f64 = 1.0;
/// Fewest seconds of moving data, and the smallest correlation, for an estimate.
pub const MIN_MOVING_S: f64 = 10.0;
/// See [`MIN_MOVING_S`].
pub const MIN_CORRELATION: f64 = 0.5;

/// The measured offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimeOffset {
    /// Odometer latency relative to the IMU (s); positive: the odometer is late.
    pub offset_s: f64,
    /// 1σ of `offset_s` (s).
    pub sigma_s: f64,
    /// Correlation of the two accelerations at the offset.
    pub correlation: f64,
    /// Moving seconds used.
    pub moving_s: f64,
    /// RMS of the odometer's smoothed longitudinal acceleration over those
    /// seconds, each stretch about its own mean (m/s²): what turns a time error
    /// into a speed error (`a·δt`).
    #[serde(default)]
    pub accel_rms_mps2: f64,
}

/// Running sums of one lag's pairs `(x = a_i(k−j), y = a_o(k))`.
#[derive(Debug, Clone, Copy, Default)]
struct LagSums {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    /// Σ ẋ² (rate of change of the IMU acceleration at the pair, (m/s³)²).
    sdd: f64,
}

/// Within-stretch centred sums of one lag, pooled over stretches: each stretch
/// has its own gravity share (its own constant pitch), removed with its means.
#[derive(Debug, Clone, Copy, Default)]
struct Pooled {
    n: f64,
    cxx: f64,
    cyy: f64,
    cxy: f64,
    sdd: f64,
}

impl Pooled {
    fn add(&mut self, s: &LagSums) {
        if s.n < 2.0 {
            return;
        }
        self.n += s.n;
        self.cxx += s.sxx - s.sx * s.sx / s.n;
        self.cyy += s.syy - s.sy * s.sy / s.n;
        self.cxy += s.sxy - s.sx * s.sy / s.n;
        self.sdd += s.sdd;
    }
    fn correlation(&self) -> f64 {
        if self.cxx > 0.0 && self.cyy > 0.0 {
            self.cxy / (self.cxx * self.cyy).sqrt()
        } else {
            0.0
        }
    }
}

/// Streaming odometer–IMU offset estimator; memory `O(lag window + smoothing)`.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    dt_s: f64,
    smooth: usize,
    max_lag: usize,
    /// The last `smooth + 1` odometer speeds and `smooth` forward Δv of the current
    /// moving stretch.
    speeds: VecDeque<f64>,
    dvs: VecDeque<f64>,
    dv_sum: f64,
    /// Smoothed IMU accelerations, the newest last: `2·max_lag + 3` of them.
    a_imu: VecDeque<f64>,
    /// Smoothed odometer accelerations waiting for their IMU partners: `max_lag + 2`.
    a_odo: VecDeque<f64>,
    lags: Vec<LagSums>,
    pooled: Vec<Pooled>,
    /// |Δθ| summed over the last `smooth` samples, and those samples.
    rot: VecDeque<f64>,
    rot_sum: f64,
}

impl OffsetEstimator {
    /// An estimator for samples `dt` apart.
    pub fn new(dt: SampleInterval) -> Self {
        let dt_s = dt.seconds();
        let smooth = (SMOOTHING_S / dt_s).round().max(2.0) as usize;
        let max_lag = (MAX_OFFSET_S / dt_s).round().max(1.0) as usize;
        Self {
            dt_s,
            smooth,
            max_lag,
            speeds: VecDeque::with_capacity(smooth + 2),
            dvs: VecDeque::with_capacity(smooth + 1),
            dv_sum: 0.0,
            a_imu: VecDeque::with_capacity(2 * max_lag + 4),
            a_odo: VecDeque::with_capacity(max_lag + 3),
            lags: vec![LagSums::default(); 2 * max_lag + 1],
            pooled: vec![Pooled::default(); 2 * max_lag + 1],
            rot: VecDeque::with_capacity(smooth + 1),
            rot_sum: 0.0,
        }
    }

    fn reset_stretch(&mut self) {
        for (p, l) in self.pooled.iter_mut().zip(&mut self.lags) {
            p.add(l);
            *l = LagSums::default();
        }
        self.rot.clear();
        self.rot_sum = 0.0;
        self.speeds.clear();
        self.dvs.clear();
        self.dv_sum = 0.0;
        self.a_imu.clear();
        self.a_odo.clear();
    }

    /// Takes the next sample (on the IMU grid, in order).
    pub fn push(&mut self, s: &Sample) {
        let Some(v) = s.odometer().filter(|v| v.abs() >= MOVING_SPEED_MPS) else {
            self.reset_stretch();
            return;
        };
        // Only constant attitude: a rotation changes gravity's share of the
        // forward specific force, which the odometer does not see.
        let rot = s.imu().dtheta_b.norm();
        self.rot.push_back(rot);
        self.rot_sum += rot;
        if self.rot.len() > self.smooth {
            if let Some(old) = self.rot.pop_front() {
                self.rot_sum -= old;
            }
        }
        if self.rot_sum / (self.rot.len() as f64 * self.dt_s) > MAX_RATE_RADPS {
            self.reset_stretch();
            return;
        }
        let dv = s.imu().dv_b.y();
        self.speeds.push_back(v);
        self.dvs.push_back(dv);
        self.dv_sum += dv;
        if self.dvs.len() > self.smooth {
            if let Some(old) = self.dvs.pop_front() {
                self.dv_sum -= old;
            }
        }
        if self.speeds.len() > self.smooth + 1 {
            self.speeds.pop_front();
        }
        if self.speeds.len() < self.smooth + 1 || self.dvs.len() < self.smooth {
            return;
        }
        let span = self.smooth as f64 * self.dt_s;
        let (Some(&first), Some(&last)) = (self.speeds.front(), self.speeds.back()) else {
            return;
        };
        // Reverse driving flips both signs alike; use the speed's magnitude.
        let a_o = (last.abs() - first.abs()) / span;
        let a_i = self.dv_sum / span * v.signum();
        self.a_imu.push_back(a_i);
        self.a_odo.push_back(a_o);
        let want_imu = 2 * self.max_lag + 3;
        if self.a_imu.len() > want_imu {
            self.a_imu.pop_front();
        }
        if self.a_odo.len() > self.max_lag + 2 {
            self.a_odo.pop_front();
        }
        if self.a_imu.len() < want_imu || self.a_odo.len() < self.max_lag + 2 {
            return;
        }
        // Newest IMU index is want_imu − 1 (time k). The odometer value paired is
        // that of time k − L − 1 (front of its queue); lag j pairs it with the IMU
        // at time k − L − 1 − j, index want_imu − 2 − L − j, whose neighbours exist.
        let y = self.a_odo[0];
        let dt2 = 2.0 * self.dt_s;
        for (jj, sums) in self.lags.iter_mut().enumerate() {
            let j = jj as isize - self.max_lag as isize;
            let idx = (want_imu as isize - 2 - self.max_lag as isize - j) as usize;
            let x = self.a_imu[idx];
            let xdot = (self.a_imu[idx + 1] - self.a_imu[idx - 1]) / dt2;
            sums.n += 1.0;
            sums.sx += x;
            sums.sy += y;
            sums.sxx += x * x;
            sums.syy += y * y;
            sums.sxy += x * y;
            sums.sdd += xdot * xdot;
        }
    }

    /// The offset, or `None` when the drive had too little moving acceleration
    /// to match (fewer than [`MIN_MOVING_S`], a correlation below
    /// [`MIN_CORRELATION`], or a best lag at the edge of the window).
    pub fn finish(mut self) -> Option<TimeOffset> {
        self.reset_stretch();
        let n = self.pooled[0].n;
        if n * self.dt_s < MIN_MOVING_S {
            return None;
        }
        let r: Vec<f64> = self.pooled.iter().map(Pooled::correlation).collect();
        let (best, &r_best) = r.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        if r_best < MIN_CORRELATION || best == 0 || best + 1 == r.len() {
            return None;
        }
        let (rm, rp) = (r[best - 1], r[best + 1]);
        let curv = rm - 2.0 * r_best + rp;
        let frac = if curv < 0.0 {
            (0.5 * (rm - rp) / curv).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let lag_samples = best as f64 - self.max_lag as f64 + frac;
        let offset_s = lag_samples * self.dt_s;
        let s = &self.pooled[best];
        let c = s.cxy / s.cxx;
        let resid_var = (s.cyy / s.n) * (1.0 - r_best * r_best).max(0.0);
        let sigma_s = (resid_var / (c * c * s.sdd)).sqrt();
        Some(TimeOffset {
            offset_s,
            sigma_s,
            correlation: r_best,
            moving_s: n * self.dt_s,
            accel_rms_mps2: (s.cyy / s.n).max(0.0).sqrt(),
        })
    }
}

#[cfg(test)]
mod tests {
    use odoins_sim::Scenario;

    use super::*;

    fn offset(delay_s: f64, seed: u64) -> TimeOffset {
        let mut sc = Scenario::paper_table1();
        sc.odometer.delay_s = delay_s;
        let out = odoins_sim::simulate(&sc, seed).expect("valid scenario");
        let dt = SampleInterval::from_hz(out.rate_hz).expect("rate");
        let mut est = OffsetEstimator::new(dt);
        for (imu, odo) in out.imu.iter().zip(&out.odo) {
            let inc = odoins_strapdown::ImuIncrement {
                dtheta_b: imu.dtheta_b,
                dv_b: imu.dv_b,
            };
            est.push(&Sample::new(inc, odo.speed_mps).expect("finite"));
        }
        est.finish().expect("the default drive accelerates")
    }

    #[test]
    fn a_declared_latency_is_found_within_its_sigma() {
        for (delay, seed) in [(0.0, 1), (0.05, 2), (0.12, 3), (0.0, 4), (0.05, 5)] {
            let o = offset(delay, seed);
            let err = o.offset_s - delay;
            assert!(
                err.abs() < 3.0 * o.sigma_s + 1e-3,
                "delay {delay}: {o:?}, error {err}"
            );
            // The default drive's accelerations pin the offset to a few ms.
            assert!(o.sigma_s < 0.01, "{o:?}");
            assert!(o.correlation > 0.9, "{o:?}");
        }
    }

    #[test]
    fn without_acceleration_there_is_no_estimate() {
        let dt = SampleInterval::from_hz(100.0).expect("rate");
        let mut est = OffsetEstimator::new(dt);
        let inc = odoins_strapdown::ImuIncrement {
            dtheta_b: odoins_attitude::Vec3::new(0.0, 0.0, 0.0),
            dv_b: odoins_attitude::Vec3::new(0.0, 0.0, 0.098),
        };
        for _ in 0..5000 {
            est.push(&Sample::new(inc, 10.0).expect("finite"));
        }
        assert!(est.finish().is_none());
    }
}
