//! The IMU noise actually present in a recording, measured from the data alone.
//!
//! A data sheet states what a sensor should do; a recording shows what it did
//! in that vehicle (engine vibration, a mount that rings, a phone IMU whose data
//! sheet nobody has). The estimators and the segment thresholds are only as
//! honest as the noise they assume, so [`NoiseEstimator`] measures it, in one
//! streaming pass with bounded memory:
//!
//! - **White noise (ARW, VRW) per axis** from second differences of the
//!   increments, `Δ²x_k = x_k − 2x_{k−1} + x_{k−2}`. For increments
//!   `x_k = s(t_k)·dt + n_k` with white `n_k` of variance `σ²`, `var(Δ²x) = 6σ²`
//!   while a smooth signal contributes only `s̈·dt³` (at 100 Hz, ~10⁻⁶ of the
//!   signal), so a moving vehicle's own motion does not count as noise. The
//!   density is `N = σ/√dt` (rad/√s, or m/s/√s). The variance is read off the
//!   **median** of `|Δ²x|` (`σ_Δ² = median/0.6745` for a normal variable), so a
//!   spike or a pothole does not inflate it; a log-spaced histogram keeps that
//!   exact to the bin's interpolation (0.25 %) without storing samples.
//! - Where the vehicle stands still (mean odometer speed over 1 s blocks below [`STILL_SPEED_MPS`] for at
//!   least [`MIN_STILL_S`], trimmed by [`STILL_TRIM_S`] at both ends against
//!   the settling of the suspension), the white-noise figures are the sensor's
//!   own plus idle vibration. Elsewhere they also hold the vibration of driving,
//!   an upper bound of the sensor's noise: [`NoiseEstimate::source`] says which.
//! - **Vibration level** at standstill: the standard deviation of the rate and
//!   specific force about their mean.
//! - **Allan deviation** over the standstill stretches at octave-spaced cluster
//!   times `τ = 2^j·dt` (non-overlapping clusters, `σ²(τ) = ½⟨(ȳ_{i+1} − ȳ_i)²⟩`),
//!   and from it the bias instability (the minimum of the curve / 0.664, IEEE
//!   Std 952) where the curve has turned up again, else an upper bound.
//!
//! Earth rate, gravity and constant biases cancel in all of these: they are
//! constant over a standstill and drop out of second differences.
//!
//! ```
//! use odoins_attitude::{Vec3, frame::B};
//! use odoins_observe::noise::{NoiseEstimator, NoiseSource};
//! use odoins_odometer::Sample;
//! use odoins_strapdown::{ImuIncrement, SampleInterval};
//!
//! let dt = SampleInterval::from_hz(100.0).expect("positive rate");
//! let mut est = NoiseEstimator::new(dt);
//! // 60 s parked: a gyro with a white sequence of ±1e-6 rad per increment.
//! for k in 0..6000 {
//!     let n = if k % 2 == 0 { 1e-6 } else { -1e-6 };
//!     let inc = ImuIncrement {
//!         dtheta_b: Vec3::<B>::new(n, n, n),
//!         dv_b: Vec3::<B>::new(0.0, 0.0, 0.0981),
//!     };
//!     est.push(&Sample::new(inc, 0.0).expect("finite"));
//! }
//! let e = est.finish();
//! assert_eq!(e.source, NoiseSource::Standstill);
//! assert!(e.standstill_s > 50.0);
//! ```

use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_odometer::{Sample, SensorNoise};
use odoins_strapdown::SampleInterval;
use serde::{Deserialize, Serialize};

/// Mean odometer speed over a [`BLOCK_S`] block (m/s) below which the vehicle
/// counts as standing still.
pub const STILL_SPEED_MPS: f64 = 0.05;
/// Shortest standstill (s, after trimming) whose samples are used.
pub const MIN_STILL_S: f64 = 2.0;
/// Seconds dropped at both ends of a standstill: the suspension settles.
pub const STILL_TRIM_S: f64 = 1.0;
/// Standstill (s) below which the white noise comes from the driving data instead.
pub const MIN_STANDSTILL_FOR_ESTIMATE_S: f64 = 10.0;
/// Octave levels of the Allan deviation: `τ` from `dt` to `2^(LEVELS−1)·dt`.
const ALLAN_LEVELS: usize = 16;
/// Cluster differences below which an Allan point is not reported (its relative
/// error, `1/√(2(n−1))`, would exceed 25 %).
const MIN_ALLAN_DIFFERENCES: u64 = 9;
/// `|Δ²x|` histogram: log-spaced bins over `[10^LOG_MIN, 10^LOG_MAX)`.
const LOG_MIN: f64 = -16.0;
const LOG_MAX: f64 = 2.0;
const BINS_PER_DECADE: f64 = 200.0;
const BINS: usize = ((LOG_MAX - LOG_MIN) * BINS_PER_DECADE) as usize;
/// Median of `|X|` for a standard normal `X`.
const MEDIAN_ABS_NORMAL: f64 = 0.674_489_750_196_081_7;

/// Where the white-noise figures of a [`NoiseEstimate`] come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSource {
    /// Standstill stretches: the sensor's noise plus idle vibration.
    Standstill,
    /// The high-frequency content while driving: noise plus the vibration of
    /// driving, an upper bound of the sensor's own noise.
    Driving,
    /// Too little data for either.
    None,
}

/// One point of an Allan deviation curve, per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AllanPoint {
    /// Cluster time (s).
    pub tau_s: f64,
    /// Cluster differences averaged.
    pub differences: u64,
    /// Gyro Allan deviation per axis (rad/s).
    pub gyro_radps: [f64; 3],
    /// Accelerometer Allan deviation per axis (m/s²).
    pub accel_mps2: [f64; 3],
}

/// What one pass over a recording says about its IMU noise. SI units, per body
/// axis; the `*_deg_per_sqrt_h` / `*_ug_*` views are for reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseEstimate {
    /// Where [`Self::gyro_arw_rad_per_sqrt_s`] and [`Self::accel_vrw_mps_per_sqrt_s`] come from.
    pub source: NoiseSource,
    /// Standstill used (s, after trimming).
    pub standstill_s: f64,
    /// Driving used (s).
    pub driving_s: f64,
    /// White gyro noise per axis (rad/√s) from [`Self::source`].
    pub gyro_arw_rad_per_sqrt_s: [f64; 3],
    /// White accelerometer noise per axis (m/s/√s) from [`Self::source`].
    pub accel_vrw_mps_per_sqrt_s: [f64; 3],
    /// White gyro noise while driving (rad/√s), noise plus vibration.
    pub gyro_driving_rad_per_sqrt_s: Option<[f64; 3]>,
    /// White accelerometer noise while driving (m/s/√s), noise plus vibration.
    pub accel_driving_mps_per_sqrt_s: Option<[f64; 3]>,
    /// Standstill rate scatter about its mean (rad/s, 1σ per sample).
    pub gyro_vibration_radps: Option<[f64; 3]>,
    /// Standstill specific-force scatter about its mean (m/s², 1σ per sample).
    pub accel_vibration_mps2: Option<[f64; 3]>,
    /// Allan deviation of the standstill stretches.
    pub allan: Vec<AllanPoint>,
    /// Gyro bias instability per axis (rad/s): the Allan minimum / 0.664.
    pub gyro_bias_instability_radps: Option<[f64; 3]>,
    /// Whether the Allan minimum was reached inside the curve (a measurement)
    /// or only at its longest `τ` (an upper bound: the standstill was too short).
    pub bias_instability_resolved: bool,
}

impl NoiseEstimate {
    /// Largest per-axis gyro white noise, in °/√h.
    pub fn gyro_arw_deg_per_sqrt_h(&self) -> f64 {
        max3(&self.gyro_arw_rad_per_sqrt_s) / (RADPS_PER_DEG_PER_H * 60.0)
    }
    /// Largest per-axis accelerometer white noise, in µg/√Hz.
    pub fn accel_vrw_ug_per_sqrt_hz(&self) -> f64 {
        max3(&self.accel_vrw_mps_per_sqrt_s) / MPS2_PER_UG
    }
    /// `noise` with its white-noise densities replaced by the largest measured
    /// per-axis value; bias priors and the odometer stay as they were. `None`
    /// when there was too little data to measure anything.
    pub fn applied_to(&self, noise: &SensorNoise) -> Option<SensorNoise> {
        (self.source != NoiseSource::None).then(|| SensorNoise {
            gyro_arw_rad_per_sqrt_s: max3(&self.gyro_arw_rad_per_sqrt_s),
            accel_vrw_mps_per_sqrt_s: max3(&self.accel_vrw_mps_per_sqrt_s),
            ..*noise
        })
    }
    /// How far `declared` is from the measurement: the ratio (≥ 1, either
    /// direction) of the gyro and of the accelerometer white-noise densities,
    /// `None` when nothing was measured. Vibration counts: the filter sees it as
    /// noise as much as the sensor's own. With `lower_bound` (the increments were
    /// interpolated onto a new grid, which smooths white noise) a measured value
    /// below the declared one is no disagreement, so only the excess counts.
    pub fn disagreement(&self, declared: &SensorNoise, lower_bound: bool) -> Option<(f64, f64)> {
        let ratio = |measured: f64, stated: f64| {
            let r = if stated > 0.0 {
                measured / stated
            } else {
                f64::INFINITY
            };
            if lower_bound {
                r.max(1.0)
            } else {
                r.max(1.0 / r)
            }
        };
        (self.source != NoiseSource::None).then(|| {
            (
                ratio(
                    max3(&self.gyro_arw_rad_per_sqrt_s),
                    declared.gyro_arw_rad_per_sqrt_s,
                ),
                ratio(
                    max3(&self.accel_vrw_mps_per_sqrt_s),
                    declared.accel_vrw_mps_per_sqrt_s,
                ),
            )
        })
    }
}

fn max3(v: &[f64; 3]) -> f64 {
    v[0].max(v[1]).max(v[2])
}

/// A log-spaced histogram of `|Δ²x|`: an exact-to-the-bin median in constant memory.
#[derive(Debug, Clone)]
struct AbsHistogram {
    counts: Vec<u32>,
    total: u64,
}

impl AbsHistogram {
    fn new() -> Self {
        Self {
            counts: vec![0; BINS],
            total: 0,
        }
    }
    fn push(&mut self, x: f64) {
        let a = x.abs();
        let bin = if a > 0.0 {
            ((a.log10() - LOG_MIN) * BINS_PER_DECADE).clamp(0.0, (BINS - 1) as f64) as usize
        } else {
            0
        };
        self.counts[bin] += 1;
        self.total += 1;
    }
    /// The median, interpolated log-linearly inside its bin.
    fn median(&self) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let half = self.total as f64 / 2.0;
        let mut below = 0.0;
        for (i, &c) in self.counts.iter().enumerate() {
            let c = f64::from(c);
            if below + c >= half && c > 0.0 {
                let frac = (half - below) / c;
                let log = LOG_MIN + (i as f64 + frac) / BINS_PER_DECADE;
                return Some(10f64.powf(log));
            }
            below += c;
        }
        None
    }
}

/// Per-axis second differences of one contiguous stretch, into a histogram.
#[derive(Debug, Clone)]
struct SecondDifferences {
    hist: [AbsHistogram; 6],
    prev: [[f64; 6]; 2],
    have: usize,
}

impl SecondDifferences {
    fn new() -> Self {
        Self {
            hist: std::array::from_fn(|_| AbsHistogram::new()),
            prev: [[0.0; 6]; 2],
            have: 0,
        }
    }
    fn push(&mut self, x: &[f64; 6]) {
        if self.have >= 2 {
            for (i, h) in self.hist.iter_mut().enumerate() {
                h.push(x[i] - 2.0 * self.prev[1][i] + self.prev[0][i]);
            }
        }
        self.prev[0] = self.prev[1];
        self.prev[1] = *x;
        self.have = (self.have + 1).min(2);
    }
    fn break_stretch(&mut self) {
        self.have = 0;
    }
    fn samples(&self) -> u64 {
        self.hist[0].total
    }
    /// White noise density per axis (per √s), from `σ = median|Δ²x| / (0.6745·√6)`.
    fn densities(&self, dt_s: f64) -> Option<[f64; 6]> {
        let mut out = [0.0; 6];
        for (o, h) in out.iter_mut().zip(&self.hist) {
            *o = h.median()? / (MEDIAN_ABS_NORMAL * 6f64.sqrt()) / dt_s.sqrt();
        }
        Some(out)
    }
}

/// Non-overlapping Allan variance at octave cluster sizes, per axis, over
/// contiguous stretches; state is O(levels).
#[derive(Debug, Clone)]
struct Allan {
    sum: [[f64; 6]; ALLAN_LEVELS],
    count: [u64; ALLAN_LEVELS],
    last_mean: [Option<[f64; 6]>; ALLAN_LEVELS],
    sq_diff: [[f64; 6]; ALLAN_LEVELS],
    differences: [u64; ALLAN_LEVELS],
}

impl Allan {
    fn new() -> Self {
        Self {
            sum: [[0.0; 6]; ALLAN_LEVELS],
            count: [0; ALLAN_LEVELS],
            last_mean: [None; ALLAN_LEVELS],
            sq_diff: [[0.0; 6]; ALLAN_LEVELS],
            differences: [0; ALLAN_LEVELS],
        }
    }
    fn push(&mut self, x: &[f64; 6]) {
        for j in 0..ALLAN_LEVELS {
            for (s, v) in self.sum[j].iter_mut().zip(x) {
                *s += v;
            }
            self.count[j] += 1;
            if self.count[j] == 1 << j {
                let mean = self.sum[j].map(|s| s / (1u64 << j) as f64);
                if let Some(prev) = self.last_mean[j] {
                    for i in 0..6 {
                        self.sq_diff[j][i] += (mean[i] - prev[i]).powi(2);
                    }
                    self.differences[j] += 1;
                }
                self.last_mean[j] = Some(mean);
                self.sum[j] = [0.0; 6];
                self.count[j] = 0;
            }
        }
    }
    fn break_stretch(&mut self) {
        self.sum = [[0.0; 6]; ALLAN_LEVELS];
        self.count = [0; ALLAN_LEVELS];
        self.last_mean = [None; ALLAN_LEVELS];
    }
    /// The curve in rates (increment means / dt), points with enough differences.
    fn curve(&self, dt_s: f64) -> Vec<AllanPoint> {
        (0..ALLAN_LEVELS)
            .filter(|&j| self.differences[j] >= MIN_ALLAN_DIFFERENCES)
            .map(|j| {
                let n = self.differences[j] as f64;
                let adev = |i: usize| (0.5 * self.sq_diff[j][i] / n).sqrt() / dt_s;
                AllanPoint {
                    tau_s: (1u64 << j) as f64 * dt_s,
                    differences: self.differences[j],
                    gyro_radps: [adev(0), adev(1), adev(2)],
                    accel_mps2: [adev(3), adev(4), adev(5)],
                }
            })
            .collect()
    }
}

/// Welford mean and variance per axis, pooled over stretches.
#[derive(Debug, Clone, Copy, Default)]
struct Scatter {
    n: u64,
    mean: [f64; 6],
    m2_stretch: [f64; 6],
    m2_pooled: [f64; 6],
    n_pooled_dof: u64,
}

impl Scatter {
    fn push(&mut self, x: &[f64; 6]) {
        self.n += 1;
        let n = self.n as f64;
        for ((&xi, mean), m2) in x.iter().zip(&mut self.mean).zip(&mut self.m2_stretch) {
            let d = xi - *mean;
            *mean += d / n;
            *m2 += d * (xi - *mean);
        }
    }
    fn break_stretch(&mut self) {
        if self.n >= 2 {
            for i in 0..6 {
                self.m2_pooled[i] += self.m2_stretch[i];
            }
            self.n_pooled_dof += self.n - 1;
        }
        *self = Self {
            m2_pooled: self.m2_pooled,
            n_pooled_dof: self.n_pooled_dof,
            ..Self::default()
        };
    }
    fn sigma(&self) -> Option<[f64; 6]> {
        (self.n_pooled_dof > 0).then(|| {
            self.m2_pooled
                .map(|m| (m / self.n_pooled_dof as f64).sqrt())
        })
    }
}

/// The streaming noise measurement: [`NoiseEstimator::push`] every sample,
/// then [`NoiseEstimator::finish`]. Memory is constant in the drive length.
///
/// Samples are judged in blocks of [`BLOCK_S`]: a block is standing still when
/// its mean odometer speed is below [`STILL_SPEED_MPS`] (a noisy odometer reads
/// around zero, not zero), driving otherwise, and unusable when a reading in it
/// was excluded.
#[derive(Debug, Clone)]
pub struct NoiseEstimator {
    dt_s: f64,
    block_len: usize,
    /// Blocks trimmed at each end of a standstill, and the fewest it must keep.
    trim_blocks: usize,
    min_blocks: usize,
    block: Vec<[f64; 6]>,
    block_abs_speed: f64,
    block_excluded: bool,
    /// Blocks of the current standstill seen so far (including the trimmed lead).
    run_blocks: usize,
    /// The standstill's samples not yet committed (the trailing trim, and the
    /// whole run until it is long enough).
    pending: std::collections::VecDeque<[f64; 6]>,
    still_committed: u64,
    still_diff: SecondDifferences,
    still_allan: Allan,
    still_scatter: Scatter,
    drive_diff: SecondDifferences,
}

/// Block over which standing still is judged (s).
pub const BLOCK_S: f64 = 1.0;

impl NoiseEstimator {
    /// An estimator for samples `dt` apart.
    pub fn new(dt: SampleInterval) -> Self {
        let dt_s = dt.seconds();
        let block_len = (BLOCK_S / dt_s).round().max(1.0) as usize;
        let blocks = |s: f64| (s / BLOCK_S).ceil().max(1.0) as usize;
        Self {
            dt_s,
            block_len,
            trim_blocks: blocks(STILL_TRIM_S),
            min_blocks: blocks(MIN_STILL_S),
            block: Vec::with_capacity(block_len),
            block_abs_speed: 0.0,
            block_excluded: false,
            run_blocks: 0,
            pending: std::collections::VecDeque::new(),
            still_committed: 0,
            still_diff: SecondDifferences::new(),
            still_allan: Allan::new(),
            still_scatter: Scatter::default(),
            drive_diff: SecondDifferences::new(),
        }
    }

    /// Takes the next sample (on the IMU grid, in order).
    pub fn push(&mut self, s: &Sample) {
        let inc = s.imu();
        self.block.push([
            inc.dtheta_b.x(),
            inc.dtheta_b.y(),
            inc.dtheta_b.z(),
            inc.dv_b.x(),
            inc.dv_b.y(),
            inc.dv_b.z(),
        ]);
        match s.odometer() {
            Some(v) => self.block_abs_speed += v.abs(),
            None => self.block_excluded = true,
        }
        if self.block.len() == self.block_len {
            self.close_block();
        }
    }

    fn close_block(&mut self) {
        if self.block.is_empty() {
            return;
        }
        let block = std::mem::take(&mut self.block);
        let mean_speed = self.block_abs_speed / block.len() as f64;
        let excluded = self.block_excluded;
        self.block_abs_speed = 0.0;
        self.block_excluded = false;
        if excluded {
            // An excluded reading says nothing about standing still or driving.
            self.end_still_run();
            self.drive_diff.break_stretch();
        } else if mean_speed < STILL_SPEED_MPS {
            self.drive_diff.break_stretch();
            self.run_blocks += 1;
            if self.run_blocks > self.trim_blocks {
                self.pending.extend(block.iter().copied());
                // Hold the trailing trim, and the whole run until it is long enough.
                let hold = (self.trim_blocks + self.min_blocks) * self.block_len;
                while self.pending.len() > hold {
                    if let Some(x) = self.pending.pop_front() {
                        self.commit_still(&x);
                    }
                }
            }
        } else {
            self.end_still_run();
            for x in &block {
                self.drive_diff.push(x);
            }
        }
        self.block = block;
        self.block.clear();
    }

    fn commit_still(&mut self, x: &[f64; 6]) {
        self.still_diff.push(x);
        self.still_allan.push(x);
        self.still_scatter.push(x);
        self.still_committed += 1;
    }

    fn end_still_run(&mut self) {
        if self.run_blocks == 0 {
            return;
        }
        // A run long enough to use commits its middle: everything pending but
        // the trailing trim. A run never long enough commits nothing.
        if self.run_blocks >= 2 * self.trim_blocks + self.min_blocks {
            let keep = self
                .pending
                .len()
                .saturating_sub(self.trim_blocks * self.block_len);
            let middle: Vec<[f64; 6]> = self.pending.drain(..keep).collect();
            for x in &middle {
                self.commit_still(x);
            }
        }
        self.pending.clear();
        self.run_blocks = 0;
        self.still_diff.break_stretch();
        self.still_allan.break_stretch();
        self.still_scatter.break_stretch();
    }

    /// The estimate from everything pushed.
    pub fn finish(mut self) -> NoiseEstimate {
        self.close_block();
        self.end_still_run();
        let dt = self.dt_s;
        let split = |v: [f64; 6]| ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
        let standstill_s = self.still_committed as f64 * dt;
        let driving_s = self.drive_diff.samples() as f64 * dt;
        let still = self.still_diff.densities(dt).map(split);
        let driving = self.drive_diff.densities(dt).map(split);
        let (source, (gyro, accel)) = match (still, driving) {
            (Some(s), _) if standstill_s >= MIN_STANDSTILL_FOR_ESTIMATE_S => {
                (NoiseSource::Standstill, s)
            }
            (_, Some(d)) if driving_s >= MIN_STANDSTILL_FOR_ESTIMATE_S => (NoiseSource::Driving, d),
            (Some(s), _) => (NoiseSource::Standstill, s),
            _ => (NoiseSource::None, ([0.0; 3], [0.0; 3])),
        };
        let allan = self.still_allan.curve(dt);
        let (gyro_bias_instability_radps, bias_instability_resolved) = bias_instability(&allan);
        let vib = self.still_scatter.sigma().map(|v| {
            let (g, a) = split(v);
            (g.map(|x| x / dt), a.map(|x| x / dt))
        });
        NoiseEstimate {
            source,
            standstill_s,
            driving_s,
            gyro_arw_rad_per_sqrt_s: gyro,
            accel_vrw_mps_per_sqrt_s: accel,
            gyro_driving_rad_per_sqrt_s: driving.map(|d| d.0),
            accel_driving_mps_per_sqrt_s: driving.map(|d| d.1),
            gyro_vibration_radps: vib.map(|v| v.0),
            accel_vibration_mps2: vib.map(|v| v.1),
            allan,
            gyro_bias_instability_radps,
            bias_instability_resolved,
        }
    }
}

/// The gyro Allan minimum per axis / 0.664, and whether it lies inside the curve
/// (resolved) rather than at its longest τ (an upper bound).
fn bias_instability(allan: &[AllanPoint]) -> (Option<[f64; 3]>, bool) {
    let Some(last) = allan.len().checked_sub(1) else {
        return (None, false);
    };
    let mut out = [0.0; 3];
    let mut resolved = true;
    for (axis, o) in out.iter_mut().enumerate() {
        let (i_min, min) = allan.iter().map(|p| p.gyro_radps[axis]).enumerate().fold(
            (0, f64::INFINITY),
            |a, (i, v)| if v < a.1 { (i, v) } else { a },
        );
        *o = min / 0.664;
        resolved &= i_min < last;
    }
    (Some(out), resolved && last >= 2)
}

#[cfg(test)]
mod tests {
    use odoins_attitude::{Vec3, frame::B};
    use odoins_strapdown::ImuIncrement;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    use super::*;

    /// A parked then driving recording with white noise of known density, a
    /// constant bias, and (while driving) a smooth manoeuvre that must not count.
    fn recording(
        gyro_n: f64,
        accel_n: f64,
        park_s: f64,
        drive_s: f64,
        seed: u64,
    ) -> (SampleInterval, Vec<Sample>) {
        let dt = SampleInterval::from_hz(100.0).expect("rate");
        let d = dt.seconds();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let g = Normal::new(0.0, gyro_n * d.sqrt()).expect("sigma");
        let a = Normal::new(0.0, accel_n * d.sqrt()).expect("sigma");
        let n_park = (park_s / d) as usize;
        let n = n_park + (drive_s / d) as usize;
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * d;
                let moving = k >= n_park;
                // A 0.1 Hz turn rate and a 0.05 Hz acceleration while driving.
                let w = if moving { 0.1 * (0.6 * t).sin() } else { 0.0 };
                let f = if moving { 1.5 * (0.3 * t).sin() } else { 0.0 };
                let inc = ImuIncrement {
                    dtheta_b: Vec3::<B>::new(
                        (1e-5 + w) * d + g.sample(&mut rng),
                        -2e-5 * d + g.sample(&mut rng),
                        (7.3e-5 + w) * d + g.sample(&mut rng),
                    ),
                    dv_b: Vec3::<B>::new(
                        a.sample(&mut rng),
                        f * d + a.sample(&mut rng),
                        9.8 * d + a.sample(&mut rng),
                    ),
                };
                // A noisy odometer reads around zero when parked, not zero.
                let speed = if moving { 10.0 } else { 0.0 } + 0.01 * (k as f64 * 1.7).sin();
                Sample::new(inc, speed).expect("finite")
            })
            .collect();
        (dt, samples)
    }

    fn estimate(dt: SampleInterval, samples: &[Sample]) -> NoiseEstimate {
        let mut e = NoiseEstimator::new(dt);
        for s in samples {
            e.push(s);
        }
        e.finish()
    }

    #[test]
    fn white_noise_is_measured_at_standstill_and_motion_does_not_count() {
        // A MEMS-like gyro (0.3 °/√h) and accelerometer (150 µg/√Hz).
        let gyro_n = 0.3 * RADPS_PER_DEG_PER_H * 60.0;
        let accel_n = 150.0 * MPS2_PER_UG;
        let (dt, samples) = recording(gyro_n, accel_n, 60.0, 300.0, 7);
        let e = estimate(dt, &samples);
        assert_eq!(e.source, NoiseSource::Standstill);
        // 60 s parked, minus the 1 s trims at both ends.
        assert!((e.standstill_s - 58.0).abs() < 0.05, "{}", e.standstill_s);
        // 5 800 samples: the median's standard error is ~1.6 %; 6 % is ~4σ.
        for axis in 0..3 {
            let rg = e.gyro_arw_rad_per_sqrt_s[axis] / gyro_n;
            let ra = e.accel_vrw_mps_per_sqrt_s[axis] / accel_n;
            assert!((rg - 1.0).abs() < 0.06, "gyro axis {axis}: ratio {rg}");
            assert!((ra - 1.0).abs() < 0.06, "accel axis {axis}: ratio {ra}");
            let dg = e.gyro_driving_rad_per_sqrt_s.expect("driving")[axis] / gyro_n;
            assert!(
                (dg - 1.0).abs() < 0.04,
                "driving gyro axis {axis}: ratio {dg}"
            );
            let da = e.accel_driving_mps_per_sqrt_s.expect("driving")[axis] / accel_n;
            assert!(
                (da - 1.0).abs() < 0.04,
                "driving accel axis {axis}: ratio {da}"
            );
        }
        // Standstill scatter of white noise: σ_rate = N/√dt.
        let vib = e.gyro_vibration_radps.expect("standstill");
        let want = gyro_n / dt.seconds().sqrt();
        assert!((vib[0] / want - 1.0).abs() < 0.05, "{} vs {want}", vib[0]);
    }

    #[test]
    fn allan_deviation_of_white_noise_falls_as_one_over_root_tau() {
        let gyro_n = 0.05 * RADPS_PER_DEG_PER_H * 60.0;
        let (dt, samples) = recording(gyro_n, 50.0 * MPS2_PER_UG, 600.0, 0.0, 3);
        let e = estimate(dt, &samples);
        assert!(e.allan.len() >= 8, "{} points", e.allan.len());
        for p in &e.allan {
            let want = gyro_n / p.tau_s.sqrt();
            // Relative error of the Allan deviation: ~1/√(2(n−1)); allow 4 of it.
            let tol = 4.0 / (2.0 * (p.differences as f64 - 1.0)).sqrt();
            for axis in 0..3 {
                let r = p.gyro_radps[axis] / want;
                assert!(
                    (r - 1.0).abs() < tol,
                    "τ {} axis {axis}: {r} (tol {tol})",
                    p.tau_s
                );
            }
        }
        // White noise only: the curve keeps falling, so the instability is a bound.
        assert!(!e.bias_instability_resolved);
        assert!(e.gyro_bias_instability_radps.is_some());
    }

    #[test]
    fn a_spike_does_not_inflate_the_white_noise() {
        let gyro_n = 0.01 * RADPS_PER_DEG_PER_H * 60.0;
        let (dt, mut samples) = recording(gyro_n, 20.0 * MPS2_PER_UG, 60.0, 60.0, 11);
        let clean = estimate(dt, &samples);
        for k in [1000, 2500, 4000] {
            let mut inc = *samples[k].imu();
            inc.dtheta_b = Vec3::<B>::new(0.05, 0.05, 0.05);
            samples[k] = samples[k].with_imu(inc).expect("finite");
        }
        let spiked = estimate(dt, &samples);
        for axis in 0..3 {
            let r = spiked.gyro_arw_rad_per_sqrt_s[axis] / clean.gyro_arw_rad_per_sqrt_s[axis];
            assert!((r - 1.0).abs() < 0.01, "axis {axis}: {r}");
        }
    }

    #[test]
    fn without_a_standstill_the_driving_figure_is_used_and_a_lower_bound_is_one_sided() {
        let gyro_n = 0.2 * RADPS_PER_DEG_PER_H * 60.0;
        let accel_n = 100.0 * MPS2_PER_UG;
        let (dt, samples) = recording(gyro_n, accel_n, 0.0, 120.0, 5);
        let e = estimate(dt, &samples);
        assert_eq!(e.source, NoiseSource::Driving);
        assert_eq!(e.standstill_s, 0.0);
        assert!(e.allan.is_empty() && e.gyro_vibration_radps.is_none());
        let declared = |g: f64, a: f64| SensorNoise {
            gyro_arw_rad_per_sqrt_s: g,
            accel_vrw_mps_per_sqrt_s: a,
            odo_speed_sigma_mps: 0.01,
            nhc_sigma_mps: 0.02,
            gyro_bias_sigma_radps: 1e-6,
            accel_bias_sigma_mps2: 1e-3,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        };
        // A data sheet 3× worse than the data is a disagreement…
        let (rg, ra) = e
            .disagreement(&declared(3.0 * gyro_n, 3.0 * accel_n), false)
            .expect("measured");
        assert!(
            (rg - 3.0).abs() < 0.2 && (ra - 3.0).abs() < 0.2,
            "{rg} {ra}"
        );
        // …except against a lower bound (resampled increments), where only one 3× better is.
        let (rg, ra) = e
            .disagreement(&declared(3.0 * gyro_n, 3.0 * accel_n), true)
            .expect("measured");
        assert_eq!((rg, ra), (1.0, 1.0));
        let (rg, _) = e
            .disagreement(&declared(gyro_n / 3.0, accel_n), true)
            .expect("measured");
        assert!((rg - 3.0).abs() < 0.2, "{rg}");
        let applied = e.applied_to(&declared(1.0, 1.0)).expect("measured");
        assert!((applied.gyro_arw_rad_per_sqrt_s / gyro_n - 1.0).abs() < 0.06);
        assert_eq!(applied.odo_speed_sigma_mps, 0.01);
    }

    #[test]
    fn short_stops_and_excluded_readings_are_not_a_standstill() {
        let dt = SampleInterval::from_hz(100.0).expect("rate");
        let inc = ImuIncrement {
            dtheta_b: Vec3::<B>::new(1e-7, 0.0, 0.0),
            dv_b: Vec3::<B>::new(0.0, 0.0, 0.098),
        };
        let mut e = NoiseEstimator::new(dt);
        for k in 0..10_000 {
            // 3 s stops (< 1 + 2 + 1 s) between 10 s drives, and excluded readings.
            let s = match k % 1300 {
                0..300 => Sample::new(inc, 0.0),
                300..350 => Sample::without_odometer(inc),
                _ => Sample::new(inc, 8.0),
            }
            .expect("finite");
            e.push(&s);
        }
        let out = e.finish();
        assert_eq!(out.standstill_s, 0.0);
        assert_eq!(out.source, NoiseSource::Driving);
    }

    #[test]
    fn memory_is_constant_in_the_drive_length() {
        let (dt, samples) = recording(1e-6, 1e-4, 400.0, 10.0, 1);
        let mut e = NoiseEstimator::new(dt);
        let mut most = 0;
        for s in &samples {
            e.push(s);
            most = most.max(e.pending.len());
        }
        assert!(
            most <= (e.trim_blocks + e.min_blocks) * e.block_len,
            "{most}"
        );
    }
}
