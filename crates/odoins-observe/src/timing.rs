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
//!   by a parabola through its neighbours;
//! - the odometer measures the velocity of its wheel, `l` away from the IMU:
//!   its forward speed carries `(ω × l)_y = ω_z l_x − ω_x l_z`, so `a_o` carries
//!   `l_x Δω_z/(N·dt) − l_z Δω_x/(N·dt)`, which the IMU's specific force does not.
//!   Below the rotation limit that term is small but not zero, and it is not
//!   symmetric in time where a turn or a grade change begins or ends: with lever
//!   arms drawn from the shipped 5 m prior it moved the offset by 6 ms on
//!   average (spread 6.9 ms against a σ of 3.5 ms; 30 drives). The two rate
//!   changes, from the gyro at the odometer's time, are therefore fitted with
//!   free coefficients alongside the scale `c` (a multiple regression per lag),
//!   and the "correlation" is the multiple one: with them the same drives read
//!   the lever-free offset.
//!
//! **σ of the lever term.** The rate change in those regressors is that of
//! the rates averaged over the first and the last fifth of the span
//! ([`RATE_END_SAMPLES_PER_SMOOTHING`]), not of two single samples: a MEMS
//! gyro's white noise (0.2 °/√h at 100 Hz: 0.6 mrad/s per sample) is as
//! large as the rate changes the limit lets through, and a regressor that
//! is mostly noise fits a fraction of the lever term only (errors in
//! variables), which leaves the rest to the lag. On the 20-run MEMS Monte
//! Carlo (`scenarios/mems_gnss.toml`, lever arms from the 5 m prior, no
//! latency) single samples read 1–29 ms, growing with `|l_z|` (27–29 ms at
//! 7.6–9.9 m); 4 runs had a false latency applied and 4 failed the timing
//! check. The 0.1 s means did not cure it (next paragraph).
//!
//! **Rotation guard.** The rotation limit is on the mean rate over the
//! *trailing* smoothing span, so a stretch is cut only once a manoeuvre is
//! well under way (by the sin² rate profiles, 0.8 s into a 90° turn in
//! 12 s, 1.2 s into a 4° grade change in 6 s) and reopens while its tail
//! still turns: the pairs at both ends of every stretch carry rates up to
//! [`MAX_RATE_RADPS`], and with them the wheel's lever term. The regressors
//! remove it only with a clean gyro: with a MEMS gyro's white noise in them
//! (errors in variables, as above) it stays and reads as latency. Measured
//! on the 20 drives of the shipped `mems_gnss.toml` with `odoins
//! montecarlo`'s draws (speeds as interval means, so `dt/2` = 5 ms is the
//! right reading): 9.5 ± 6.6 ms (σ 2.9 ms);
//! without odometer noise and VRW, 10.6 ± 5.8 ms, but 5.0 ms with either the
//! gyro's ARW or the lever arm switched off, and 11.5 ms without the
//! lever-arm regressors, so at that noise they hardly act; the biases do not
//! matter (9.8 ms without them). The estimator therefore holds every sample
//! back [`ROTATION_GUARD_S`] (1 s), drops the held samples when the rotation
//! limit cuts the stretch, and skips as much after it reopens: then that
//! noise-free-odometer case reads 5.04 ms on all 20 drives, with or without
//! the regressors (still fitted, for drives whose rates wander below the
//! limit all the time). Stops cut stretches too but are no rotation: the
//! held samples are used.
//!
//! **Peak.** The IMU's white noise (VRW, in `a_i`) and the odometer's (in
//! `a_o`) meet in the correlation: their cross term changes by an independent
//! amount with every lag step (one Δv leaves the smoothing window, another
//! enters), a random walk in the lag whose slope between neighbouring lags
//! is as large as the signal's near the peak on a drive whose accelerations
//! last tens of seconds. Either noise alone moved the lag little (VRW alone
//! 5.0 ± 1.6 ms, odometer noise alone 5.0 ± 0.7 ms on the same 20 MEMS
//! drives), both together 3.7 ± 4.1 ms. The peak is therefore the vertex of
//! a least-squares parabola over ±[`PEAK_FIT_S`] (0.1 s, 21 lags at 100 Hz)
//! around the best lag, not the parabola through its two neighbours: with
//! the guard, ±0.1 s read 4.7 ± 2.0 ms, ±0.2 s 5.0 ± 1.8 ms, ±0.05 s
//! 3.8 ± 2.3 ms, neighbours only 3.4 ± 5.0 ms (seed 4 at 14.5 ms, 3.1σ).
//!
//! Before/after both changes, raw `offset_s` (ms) of `odoins run` on the 20
//! MEMS drives (seeds 0–19; `dt/2` = 5 ms is no latency): before 14.5, 7.3,
//! 5.5, 3.3, 13.6, 8.1, 1.0, 9.4, 18.6, 7.0, 13.6, 25.4, 3.1, 17.2, 7.7,
//! 13.5, 0.7, 3.2, 13.6, 3.3 (mean 9.5, spread 6.6, σ 2.9; false shifts in
//! 3 drives, `odometer_timing` failed in 5); after 3.8, 5.8, 5.4, 3.8, 5.7,
//! 2.3, 1.3, 6.1, 4.0, 3.3, 9.3, 3.5, 3.6, 2.6, 4.2, 4.8, 3.7, 8.2, 5.2, 7.4
//! (mean 4.7, spread 2.0, σ 3.0; worst 1.4σ from `dt/2`, no shift,
//! `odometer_timing` passed in all 20). The default drive (`paper_table1`,
//! 20 seeds) moved from 4.9 ± 0.8 to 5.1 ± 0.9 ms, with a 50 ms latency from
//! 55.3 ± 0.9 to 55.2 ± 0.9 ms (σ 3.5 → 3.6 ms: the guard costs samples; on
//! the MEMS drive 386 → 357 moving seconds). On 50 MEMS drives (seeds 0–49,
//! the same draws) the offset less `dt/2` reads −0.04 ± 2.76 ms at σ
//! 3.02 ms; the worst, seed 48 at 9.7 ms (3.2σ; raw 14.7 ms, 5.0 with
//! neither white noise, 8.5 with the VRW alone, 6.5 with the odometer's
//! alone), is the noises' cross term, and below the 10 ms that would shift
//! it.
//!
//! Both signals then average over the same interval `[t_{k−N}, t_k]` when `v_k`
//! is the speed at its stamp `t_k` (a CAN or simulated speed reading). A speed
//! formed as distance over `(t_{k−1}, t_k]` is centred half a sample earlier
//! and reads `dt/2` late (5 ms at 100 Hz).
//!
//! **σ.** Matching two signals with residual `e` (variance `σ_e²`, after the
//! best scale `c`) in time has the Cramér–Rao variance
//! `σ_e² / (c² Σ ȧ_i²)` for white residuals, which is what is reported. The
//! residual is not white, and which way that errs depends on its source
//! (measured, 20 drives each): the odometer's noise enters `a_o` as a
//! difference of two speeds `N` apart, nearly blind to the slow signal, and
//! σ overstates it (default drive: spread 0.9 ms, σ 3.6 ms; MEMS drive with
//! only odometer noise: 1.0 ms, σ 3.6 ms); the VRW enters `a_i` as a moving
//! sum, correlated over `N` samples, and σ understates it (MEMS drive with
//! only the VRW: spread 1.7 ms, σ 0.2 ms). With both, as on every shipped
//! scenario, σ is conservative (MEMS: spread 2.0 ms, σ 3.0 ms); an odometer
//! far quieter than the accelerometer would make it optimistic.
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

use nalgebra::{Matrix3, Vector3};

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
/// The lever-arm regressors take the rate at each end of the smoothing span
/// as the mean over this fraction of it (1/5: 0.1 s), not one sample's.
pub const RATE_END_SAMPLES_PER_SMOOTHING: usize = 5;
/// Samples this long (s) before a stretch is cut by the rotation limit, and
/// after it opens again, are left out: the limit is on the mean rate over the
/// trailing smoothing span, so it admits the tails of every manoeuvre (rates up
/// to [`MAX_RATE_RADPS`]) at both ends of a stretch, where the wheel's lever
/// term is largest (module doc, "Rotation guard").
pub const ROTATION_GUARD_S: f64 = 1.0;
/// Half-width (s) of the lag range a least-squares parabola is fitted to
/// around the best lag (module doc, "Peak").
pub const PEAK_FIT_S: f64 = 0.1;
/// RMS (rad/s²) below which a lever-arm regressor is left out of the fit: a
/// wheel 10 m away turns it into 10 µm/s² at most, and a regressor that is
/// nothing but rounding and transport rate (a noise-free gyro, no rotation)
/// is a scaled copy of the acceleration, which makes the fit degenerate.
pub const MIN_LEVER_REGRESSOR_RMS: f64 = 1e-6;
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

/// Running sums of one stretch's lag-independent values: the odometer
/// acceleration `y = a_o(k)` and the lever-arm regressors `w = (Δω_z, Δω_x)/(N·dt)`
/// at the same time.
#[derive(Debug, Clone, Copy, Default)]
struct SharedSums {
    n: f64,
    sy: f64,
    syy: f64,
    sw: [f64; 2],
    sww: [f64; 3],
    swy: [f64; 2],
}

/// Running sums of one lag's `x = a_i(k−j)` against the stretch's `y` and `w`.
#[derive(Debug, Clone, Copy, Default)]
struct LagSums {
    sx: f64,
    sxx: f64,
    sxy: f64,
    sxw: [f64; 2],
    /// Σ ẋ² (rate of change of the IMU acceleration at the pair, (m/s³)²).
    sdd: f64,
}

/// Within-stretch centred sums, pooled over stretches: each stretch has its own
/// gravity share (its own constant pitch), removed with its means.
#[derive(Debug, Clone, Copy, Default)]
struct PooledShared {
    n: f64,
    cyy: f64,
    cww: [f64; 3],
    cwy: [f64; 2],
}

/// See [`PooledShared`]; one lag's part.
#[derive(Debug, Clone, Copy, Default)]
struct Pooled {
    cxx: f64,
    cxy: f64,
    cxw: [f64; 2],
    sdd: f64,
}

impl PooledShared {
    fn add(&mut self, s: &SharedSums) {
        if s.n < 2.0 {
            return;
        }
        self.n += s.n;
        self.cyy += s.syy - s.sy * s.sy / s.n;
        self.cww[0] += s.sww[0] - s.sw[0] * s.sw[0] / s.n;
        self.cww[1] += s.sww[1] - s.sw[0] * s.sw[1] / s.n;
        self.cww[2] += s.sww[2] - s.sw[1] * s.sw[1] / s.n;
        for a in 0..2 {
            self.cwy[a] += s.swy[a] - s.sw[a] * s.sy / s.n;
        }
    }
}

impl Pooled {
    fn add(&mut self, s: &LagSums, shared: &SharedSums) {
        if shared.n < 2.0 {
            return;
        }
        let n = shared.n;
        self.cxx += s.sxx - s.sx * s.sx / n;
        self.cxy += s.sxy - s.sx * shared.sy / n;
        for a in 0..2 {
            self.cxw[a] += s.sxw[a] - s.sx * shared.sw[a] / n;
        }
        self.sdd += s.sdd;
    }

    /// The multiple correlation of `y` with `(x, w)` and the coefficient `c`
    /// of `x`: the least-squares fit `y ≈ c x + d·w`, solved on the
    /// regressors scaled to unit variance (a rotation-free drive has `w ≡ 0`;
    /// the tiny ridge then leaves `c` the simple regression's).
    fn fit(&self, sh: &PooledShared) -> (f64, f64) {
        if !(self.cxx > 0.0 && sh.cyy > 0.0) {
            return (0.0, 0.0);
        }
        // A regressor below the floor is left out (a huge scale: its
        // normalised column is ~0 and the ridge keeps it there).
        let floor = MIN_LEVER_REGRESSOR_RMS * MIN_LEVER_REGRESSOR_RMS * sh.n;
        let w_scale = |cww: f64| if cww > floor { cww.sqrt() } else { f64::MAX };
        let scale = [self.cxx.sqrt(), w_scale(sh.cww[0]), w_scale(sh.cww[2])];
        let a = Matrix3::new(
            self.cxx,
            self.cxw[0],
            self.cxw[1],
            self.cxw[0],
            sh.cww[0],
            sh.cww[1],
            self.cxw[1],
            sh.cww[1],
            sh.cww[2],
        );
        let b = Vector3::new(self.cxy, sh.cwy[0], sh.cwy[1]);
        let mut an = Matrix3::zeros();
        let mut bn = Vector3::zeros();
        for i in 0..3 {
            bn[i] = b[i] / scale[i];
            for j in 0..3 {
                an[(i, j)] = a[(i, j)] / (scale[i] * scale[j]);
            }
            an[(i, i)] += 1e-9;
        }
        let Some(chol) = an.cholesky() else {
            let r = self.cxy / (self.cxx * sh.cyy).sqrt();
            return (r, self.cxy / self.cxx);
        };
        let beta_n = chol.solve(&bn);
        let explained = beta_n.dot(&bn);
        let r2 = (explained / sh.cyy).clamp(0.0, 1.0);
        // The sign of the fit of x: a negative scale is no match.
        let c = beta_n[0] / scale[0];
        (r2.sqrt() * c.signum(), c)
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
    /// The lever-arm regressors `w`, aligned with `a_imu`.
    w_imu: VecDeque<[f64; 2]>,
    /// The last `smooth + 1` body rates (z, x; rad/s) of the stretch.
    rates: VecDeque<[f64; 2]>,
    shared: SharedSums,
    pooled_shared: PooledShared,
    lags: Vec<LagSums>,
    pooled: Vec<Pooled>,
    /// |Δθ| summed over the last `smooth` samples, and those samples.
    rot: VecDeque<f64>,
    rot_sum: f64,
    /// Samples that passed the limits, held back [`ROTATION_GUARD_S`]: dropped
    /// when the rotation limit cuts the stretch, used otherwise.
    pending: VecDeque<Sample>,
    /// [`ROTATION_GUARD_S`] in samples.
    guard: usize,
    /// Samples since the stretch opened (the first `guard` are left out).
    open: usize,
}

impl OffsetEstimator {
    /// An estimator for samples `dt` apart.
    pub fn new(dt: SampleInterval) -> Self {
        let dt_s = dt.seconds();
        let smooth = (SMOOTHING_S / dt_s).round().max(2.0) as usize;
        let max_lag = (MAX_OFFSET_S / dt_s).round().max(1.0) as usize;
        let guard = (ROTATION_GUARD_S / dt_s).round() as usize;
        Self {
            dt_s,
            smooth,
            max_lag,
            speeds: VecDeque::with_capacity(smooth + 2),
            dvs: VecDeque::with_capacity(smooth + 1),
            dv_sum: 0.0,
            a_imu: VecDeque::with_capacity(2 * max_lag + 4),
            a_odo: VecDeque::with_capacity(max_lag + 3),
            w_imu: VecDeque::with_capacity(2 * max_lag + 4),
            rates: VecDeque::with_capacity(smooth + 2),
            shared: SharedSums::default(),
            pooled_shared: PooledShared::default(),
            lags: vec![LagSums::default(); 2 * max_lag + 1],
            pooled: vec![Pooled::default(); 2 * max_lag + 1],
            rot: VecDeque::with_capacity(smooth + 1),
            rot_sum: 0.0,
            pending: VecDeque::with_capacity(guard + 1),
            guard,
            open: 0,
        }
    }

    fn reset_stretch(&mut self) {
        for (p, l) in self.pooled.iter_mut().zip(&mut self.lags) {
            p.add(l, &self.shared);
            *l = LagSums::default();
        }
        self.pooled_shared.add(&self.shared);
        self.shared = SharedSums::default();
        self.w_imu.clear();
        self.rates.clear();
        self.rot.clear();
        self.rot_sum = 0.0;
        self.open = 0;
        self.speeds.clear();
        self.dvs.clear();
        self.dv_sum = 0.0;
        self.a_imu.clear();
        self.a_odo.clear();
    }

    /// Takes the next sample (on the IMU grid, in order).
    pub fn push(&mut self, s: &Sample) {
        if s.odometer()
            .filter(|v| v.abs() >= MOVING_SPEED_MPS)
            .is_none()
        {
            // Stopping is no rotation: the samples held back are good.
            self.flush();
            self.reset_stretch();
            return;
        }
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
            // The rotation began in the samples held back: they go too.
            self.pending.clear();
            self.reset_stretch();
            return;
        }
        self.open += 1;
        if self.open <= self.guard {
            // The tail of the rotation that closed the previous stretch.
            return;
        }
        self.pending.push_back(*s);
        if self.pending.len() > self.guard {
            if let Some(old) = self.pending.pop_front() {
                self.accept(&old);
            }
        }
    }

    /// Passes the samples held back to the stretch.
    fn flush(&mut self) {
        while let Some(old) = self.pending.pop_front() {
            self.accept(&old);
        }
    }

    /// One sample of a stretch of constant attitude, after the guard.
    fn accept(&mut self, s: &Sample) {
        let Some(v) = s.odometer() else {
            return;
        };
        let dv = s.imu().dv_b.y();
        let dtheta = s.imu().dtheta_b;
        self.rates
            .push_back([dtheta.z() / self.dt_s, dtheta.x() / self.dt_s]);
        if self.rates.len() > self.smooth + 1 {
            self.rates.pop_front();
        }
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
        // The rates at both ends of the span, each the mean of
        // `RATE_END_SAMPLES_PER_SMOOTHING`-th of it (errors in variables: see
        // the module doc, "σ of the lever term").
        let ends = (self.smooth / RATE_END_SAMPLES_PER_SMOOTHING).max(1);
        if self.rates.len() < 2 * ends {
            return;
        }
        let mean_of = |it: &mut dyn Iterator<Item = &[f64; 2]>| {
            let (mut z, mut x) = (0.0, 0.0);
            for r in it {
                z += r[0];
                x += r[1];
            }
            [z / ends as f64, x / ends as f64]
        };
        let r_old = mean_of(&mut self.rates.iter().take(ends));
        let r_new = mean_of(&mut self.rates.iter().rev().take(ends));
        // In the speed's magnitude the lever term flips sign with the
        // direction of travel, as the IMU's acceleration does.
        let w = [
            (r_new[0] - r_old[0]) / span * v.signum(),
            (r_new[1] - r_old[1]) / span * v.signum(),
        ];
        self.a_imu.push_back(a_i);
        self.w_imu.push_back(w);
        self.a_odo.push_back(a_o);
        let want_imu = 2 * self.max_lag + 3;
        if self.a_imu.len() > want_imu {
            self.a_imu.pop_front();
            self.w_imu.pop_front();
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
        // The lever term is the wheel's, at the odometer's own time (lag 0).
        let w = self.w_imu[want_imu - 2 - self.max_lag];
        let sh = &mut self.shared;
        sh.n += 1.0;
        sh.sy += y;
        sh.syy += y * y;
        for ((sw, swy), wa) in sh.sw.iter_mut().zip(&mut sh.swy).zip(w) {
            *sw += wa;
            *swy += wa * y;
        }
        sh.sww[0] += w[0] * w[0];
        sh.sww[1] += w[0] * w[1];
        sh.sww[2] += w[1] * w[1];
        let dt2 = 2.0 * self.dt_s;
        for (jj, sums) in self.lags.iter_mut().enumerate() {
            let j = jj as isize - self.max_lag as isize;
            let idx = (want_imu as isize - 2 - self.max_lag as isize - j) as usize;
            let x = self.a_imu[idx];
            let xdot = (self.a_imu[idx + 1] - self.a_imu[idx - 1]) / dt2;
            sums.sx += x;
            sums.sxx += x * x;
            sums.sxy += x * y;
            sums.sxw[0] += x * w[0];
            sums.sxw[1] += x * w[1];
            sums.sdd += xdot * xdot;
        }
    }

    /// The offset, or `None` when the drive had too little moving acceleration
    /// to match (fewer than [`MIN_MOVING_S`], a correlation below
    /// [`MIN_CORRELATION`], or a best lag at the edge of the window).
    pub fn finish(mut self) -> Option<TimeOffset> {
        self.flush();
        self.reset_stretch();
        let sh = self.pooled_shared;
        let n = sh.n;
        if n * self.dt_s < MIN_MOVING_S {
            return None;
        }
        let fits: Vec<(f64, f64)> = self.pooled.iter().map(|p| p.fit(&sh)).collect();
        let r: Vec<f64> = fits.iter().map(|f| f.0).collect();
        let (best, &r_best) = r.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        if r_best < MIN_CORRELATION || best == 0 || best + 1 == r.len() {
            return None;
        }
        let half = ((PEAK_FIT_S / self.dt_s).round() as usize).max(1);
        let frac = peak_offset(&r, best, half);
        let lag_samples = best as f64 - self.max_lag as f64 + frac;
        let offset_s = lag_samples * self.dt_s;
        let s = &self.pooled[best];
        let c = fits[best].1;
        let resid_var = (sh.cyy / n) * (1.0 - r_best * r_best).max(0.0);
        let sigma_s = (resid_var / (c * c * s.sdd)).sqrt();
        Some(TimeOffset {
            offset_s,
            sigma_s,
            correlation: r_best,
            moving_s: n * self.dt_s,
            accel_rms_mps2: (sh.cyy / n).max(0.0).sqrt(),
        })
    }
}

/// The vertex (in samples, relative to `best`) of the least-squares parabola
/// through `r` over `best ± half` (clipped to `r`), within that range; 0 when
/// the fit does not open downwards. With `half = 1` and both neighbours this
/// is the parabola through three points.
fn peak_offset(r: &[f64], best: usize, half: usize) -> f64 {
    let lo = best.saturating_sub(half);
    let hi = (best + half).min(r.len() - 1);
    let mut m = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for (i, &ri) in r.iter().enumerate().take(hi + 1).skip(lo) {
        let u = i as f64 - best as f64;
        let phi = Vector3::new(1.0, u, u * u);
        m += phi * phi.transpose();
        rhs += phi * ri;
    }
    match m.lu().solve(&rhs) {
        Some(p) if p[2] < 0.0 => (-p[1] / (2.0 * p[2])).clamp(-(half as f64), half as f64),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use odoins_sim::Scenario;

    use super::*;

    fn offset(delay_s: f64, seed: u64) -> TimeOffset {
        offset_with_lever_arm(delay_s, seed, Scenario::paper_table1().odometer.lever_arm_m)
    }

    fn offset_with_lever_arm(delay_s: f64, seed: u64, lever_arm_m: [f64; 3]) -> TimeOffset {
        let mut sc = Scenario::paper_table1();
        sc.odometer.delay_s = delay_s;
        sc.odometer.lever_arm_m = lever_arm_m;
        estimate(&sc, seed, false)
            .0
            .expect("the default drive accelerates")
    }

    /// The estimate on the simulated drive of `sc` and `seed`, and the sample
    /// interval (s). `interval_means`: speeds as the pipeline makes them
    /// (`odoins::pipeline::drive_from_sim`: the mean of two readings, `dt/2`
    /// late), else the readings as they are.
    fn estimate(sc: &Scenario, seed: u64, interval_means: bool) -> (Option<TimeOffset>, f64) {
        let out = odoins_sim::simulate(sc, seed).expect("valid scenario");
        let dt = SampleInterval::from_hz(out.rate_hz).expect("rate");
        let mut est = OffsetEstimator::new(dt);
        let mut prev: Option<f64> = None;
        for (imu, odo) in out.imu.iter().zip(&out.odo) {
            let inc = odoins_strapdown::ImuIncrement {
                dtheta_b: imu.dtheta_b,
                dv_b: imu.dv_b,
            };
            let v = match prev {
                Some(p) if interval_means => 0.5 * (p + odo.speed_mps),
                _ => odo.speed_mps,
            };
            prev = Some(odo.speed_mps);
            est.push(&Sample::new(inc, v).expect("finite"));
        }
        (est.finish(), dt.seconds())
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

    /// A wheel metres from the IMU (a lever arm drawn from the shipped 5 m
    /// prior): without the lever-arm regressors this drive read 20.9 ms at
    /// σ 3.3 ms for a well-timed odometer.
    #[test]
    fn a_long_lever_arm_does_not_read_as_latency() {
        for (delay, seed) in [(0.0, 1), (0.05, 2)] {
            let o = offset_with_lever_arm(delay, seed, [10.05, -6.11, 7.61]);
            let err = o.offset_s - delay;
            assert!(
                err.abs() < 3.0 * o.sigma_s && err.abs() < 0.004,
                "delay {delay}: {o:?}, error {err}"
            );
        }
    }

    /// The shipped MEMS scenario (ARW 0.2 °/√h) on noise seeds 8, 11 and 13,
    /// each with a long lever arm that `odoins montecarlo` drew in its 20-seed
    /// run (those of seeds 0, 8 and 11; 7.6–9.9 m vertical), no
    /// latency, speeds as the pipeline makes them (interval means, read
    /// `dt/2` late). Without the rotation guard and the wide peak fit these
    /// read 16.1, 14.8 and 17.3 ms at σ 2.8 ms (3.5–4.4σ beyond `dt/2`:
    /// false latencies of 10–12 ms); with them 3.9, 3.4 and 2.6 ms at σ 3.0.
    #[test]
    fn a_mems_gyro_and_a_long_lever_arm_do_not_read_as_latency() {
        let base =
            Scenario::from_toml_str(include_str!("../../odoins-sim/scenarios/mems_gnss.toml"))
                .expect("shipped scenario");
        for (seed, lever_arm_m) in [
            (8, [10.05, -6.11, 7.61]),
            (11, [-0.02, -0.99, -9.08]),
            (13, [-2.75, 7.99, 9.88]),
        ] {
            let mut sc = base.clone();
            sc.odometer.lever_arm_m = lever_arm_m;
            let (o, dt_s) = estimate(&sc, seed, true);
            let o = o.expect("the drive accelerates");
            let err = o.offset_s - 0.5 * dt_s;
            // 10 ms: the pipeline's smallest compensated latency.
            assert!(
                err.abs() < 3.0 * o.sigma_s && err.abs() < 0.01,
                "seed {seed}: {o:?}, error {err}"
            );
        }
    }

    /// Error-free sensors and no lever arm: the lever-arm regressors are then
    /// rounding and transport rate only (a scaled copy of the acceleration),
    /// which made every lag fit alike: without [`MIN_LEVER_REGRESSOR_RMS`]
    /// this drive read −100 ms (the edge of the peak fit) at σ 1 µs, and the
    /// MEMS drives with the gyro's noise and the lever arm off up to ±480 ms.
    #[test]
    fn error_free_sensors_read_no_latency() {
        let mut sc = Scenario::paper_table1().noise_free();
        sc.odometer.lever_arm_m = [0.0; 3];
        let o = estimate(&sc, 1, false)
            .0
            .expect("the default drive accelerates");
        assert!(o.offset_s.abs() < 1e-3 && o.sigma_s < 1e-3, "{o:?}");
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
