//! Fault screen: a streaming pass over the [`Sample`]s that every estimator
//! pass runs before the estimator sees them. It finds IMU spikes (and bridges
//! them), and stuck, dropped-out or slipping odometer stretches (and excludes
//! their readings with [`Sample::excluding_odometer`]), and reports each as a
//! [`FaultEvent`]. It is deterministic, so every pass over the same drive sees
//! the same cleaned samples, and on data with no fault it passes every sample
//! through unchanged, bit for bit.
//!
//! ## Structure and memory
//! Two delay lines in series, both sized by [`FaultScreenConfig`]:
//! [`FaultScreen::push`] takes one sample and returns at most one delayed,
//! cleaned sample; [`FaultScreen::finish`] returns the rest and the events.
//! 1. The spike stage holds `2h + 1` samples (`h` =
//!    [`FaultScreenConfig::spike_half_window`]) and tests the middle one.
//! 2. The odometer stage holds [`FaultScreenConfig::look_ahead_s`] of samples,
//!    so a fault found up to that long after its onset is still excluded from
//!    its first sample.
//!
//! At most [`FaultScreenConfig::max_events`] events are kept (the rest are
//! counted in [`ScreenOutput::events_dropped`]).
//!
//! ## IMU spikes
//! For each of the six channels (Δθ and Δv per body axis) the middle sample
//! `x` of the window is compared with the median `m` and the MAD of its `2h`
//! neighbours. It is a spike if `|x − m|` exceeds the largest of
//! - `n · 1.4826 · MAD` (`n` = [`FaultScreenConfig::spike_n_sigma`]): the
//!   neighbours' own spread, so vibration and manoeuvres widen the test;
//! - `n · σ`, the white noise per sample (`ARW·√dt` or `VRW·√dt` of
//!   [`SensorNoise`]);
//! - a vibration floor ([`FaultScreenConfig::gyro_spike_floor_radps`] or
//!   [`FaultScreenConfig::accel_spike_floor_mps2`], times `dt`).
//!
//! The median of a symmetric window of a linear trend is its middle value, so
//! a manoeuvre only leaves the curvature of the signal, `≈ ẍ (h dt)² / 4` per
//! sample: for a 30 °/s turn entered over 1 s about 10⁻⁵ rad against the gyro
//! floor of 2·10⁻⁴ rad, and a step in acceleration (hard braking starting at
//! once) splits the neighbours in two groups, whose MAD then equals the step.
//! A whole triad (Δθ or Δv) is bridged if any of its axes is a spike: it is
//! replaced by the mean of its neighbours (the cleaned previous sample and the
//! next one, or the window median where the next one is an outlier too). The
//! bridge keeps the integral of the underlying smooth rate or specific force
//! (the chord of a locally linear signal) and the continuity the two-sample
//! coning and sculling terms rely on; it drops the spike's own area, which the
//! event reports as `magnitude` (rad or m/s), since an additive glitch kept in
//! the integral would be a false rotation or velocity change. The first and
//! last `h` samples of a drive have no full window and are not tested.
//!
//! ## Odometer stretches
//! A speed reference for the odometer is propagated from the IMU's forward
//! specific force: `v̇ = f_y − c`, where `c` (gravity along the forward axis
//! plus the accelerometer bias, `g sinθ + b`) follows the pitch with the
//! gyro (`ċ = g ω_x`) and is slowly adapted; while the odometer is trusted,
//! the reference is pulled towards it with time constant
//! [`FaultScreenConfig::speed_ref_time_constant_s`] (`τ`) and `c` with
//! [`FaultScreenConfig::bias_time_constant_s`]. The residual `e = y − v` of a
//! sample is the test: a fault starts where `|e|` exceeds
//! `max(n σ_odo, floor) + τ · a_lever`, with `σ_odo` =
//! [`SensorNoise::odo_speed_sigma_mps`], the floor
//! [`FaultScreenConfig::odo_floor_mps`] (vibration, road, the scale factor's
//! share of a hard acceleration), and `a_lever = L (|ω|² + |ω̇|)` the forward
//! acceleration a lever arm of up to `L` =
//! [`FaultScreenConfig::lever_arm_bound_m`] between IMU and odometer puts
//! between them in a turn (held with a 2 s decay). A first-order reference
//! with a mismatch `Δa` in acceleration settles at `e = Δa τ`, so with the
//! defaults an odometer that stops following a vehicle accelerating at more
//! than `0.3 m/s²` (stuck, or reading 0) is found within about `2τ`, and a
//! jump (dropout, slip burst) at once. Its start is dated back to where `e`
//! left its level (its 2 s mean while trusted) by more than a quarter of the
//! threshold, and from there further back along the line through that sample
//! and the one that fired, for a ramp starts at 0 and crosses the quarter
//! later; the look-ahead keeps the samples back to then.
//!
//! Inside a fault the reference runs on the IMU alone, and the odometer
//! readings are excluded until `|e|` has stayed below half the threshold plus
//! [`FaultScreenConfig::reference_drift_mps2`] × the fault's duration (the
//! reference's own drift: bias, pitch, lever arm) for
//! [`FaultScreenConfig::end_confirm_s`]; the fault ends before that run. The
//! stretch is reported as [`FaultKind::OdometerDropout`] if every reading in
//! it was 0, [`FaultKind::OdometerStuck`] if they were constant (spread below
//! `σ_odo`), else [`FaultKind::WheelSlip`]; `magnitude` is the largest `|e|`
//! (m/s). An odometer reading 0 while the IMU shows the vehicle standing is
//! consistent and never a fault; a constant reading while the vehicle cruises
//! at constant speed cannot be told from the truth (and does no harm). The
//! first [`FaultScreenConfig::warmup_s`] after the first reading are not
//! tested while the reference settles. While the turn allowance (less the
//! gyro noise's share of it, below) is above a quarter of the floor, `c` is
//! not adapted: in a turn the residual is lever-arm acceleration, not gravity
//! or bias.
//!
//! When a fault opens, the readings from its dated start to its detection
//! have already pulled the reference towards them (a stuck odometer found
//! after 1–2 s, by most of the threshold); the reference is restarted where
//! it stood at the start, before that sample's pull, and run on the IMU alone
//! over the delay line. When it ends, the reference is re-anchored on the
//! reading: the end test accepted a residual up to its (wider) threshold,
//! and a reference left that far off would fire a new fault at once.
//!
//! ## Gyro bias (a MEMS gyro)
//! `c` follows the pitch with the raw gyro, so an x gyro bias `b` makes it
//! drift at `g b` (96 °/h: 4.6·10⁻³ m/s³). While `c` is adapted, the two-state
//! loop settles at `δc = g b τ_c`, a reference lag `g b τ_v τ_c` (0.046 m/s);
//! while it is not (turns, faults), `δc` grows by `g b` per second. The
//! screen bounds it from the prior `σ_bg` ([`SensorNoise::gyro_bias_sigma_radps`])
//! with `a_b`, `ȧ_b = g n_b σ_bg − a_b / τ_c` while `c` is adapted and
//! `ȧ_b = g n_b σ_bg` while not (`n_b` = [`FaultScreenConfig::gyro_bias_n_sigma`];
//! `τ_c` bounds the loop's slower time constant, 8.9 s for τ_v = 1 s,
//! τ_c = 10 s, so `a_b` settles at or above `δc`): the start test adds
//! `τ_v a_b`, and the end test `∫ a_b dt` over the fault (`a_b(0) t + ½ g n_b σ_bg t²`,
//! the IMU-only reference's drift from it). For 3 × 50 °/h, `a_b` settles at
//! 0.071 m/s² and a 12 s turn adds 0.085 m/s²; for the default drive's prior
//! (3 × 0.05 °/h) 7·10⁻⁵ m/s², nothing.
//!
//! The turn allowance's `ω̇` is the derivative of `ω` smoothed over 0.1 s
//! (`Δω_f = α (ω − ω_f)`, `α = dt / 0.1 s`), so white gyro noise
//! `σ_ω = ARW/√dt` alone gives it `σ_ω̇ = α σ_ω √(2/(2 − α)) / dt` per axis.
//! For the MEMS ARW of 0.2 °/√h at 100 Hz, `L σ_ω̇` = 0.036 m/s²: the norm over
//! three axes averages 0.057 m/s² and its 2 s hold 0.11 m/s², above the
//! 0.075 m/s² (a quarter of the floor over τ_v) under which `c` is adapted,
//! so `c` was adapted on 0.01 % of the samples (seed 6) and the bias drift was never
//! removed: on `mems_gnss.toml`'s 20-run Monte Carlo (seeds 0–19) the screen
//! reported a wheel slip from 72–355 s to the end of the drive in 17 runs.
//! The gate now disregards `4 L σ_ω̇` (0.14 m/s² there; 7·10⁻⁴ m/s² for the
//! default 0.001 °/√h): the norm of three axes' noise exceeds 4σ + 0.075 m/s²
//! (6.1σ) on about one sample in 2·10⁷. `c` is then adapted on 93 % of the
//! samples (seed 6), and the same Monte Carlo gives no odometer event. The
//! threshold itself keeps the noise's share (it is what `ω̇` is known to).
//!
//! ## The defaults, for the default drive's sensor
//! With ARW 0.001 °/√h, VRW 10 µg/√Hz and `σ_odo` = 0.01 m/s at 100 Hz the
//! white-noise terms are 8σ = 2.3·10⁻⁷ rad, 7.8·10⁻⁵ m/s and 0.08 m/s, so the
//! floors decide: 2·10⁻⁴ rad and 5·10⁻³ m/s per sample (0.02 rad/s and
//! 0.5 m/s², below any glitch worth removing and far above what a road
//! manoeuvre leaves in the median test), and 0.3 m/s for the odometer (30
//! σ_odo, for vibration, road and the scale factor: 0.2 % of 3 m/s² lags by
//! 0.006 m/s). Turns are the allowance's: the drive's 5 m lever arm puts
//! 0.34 m/s² between IMU and odometer at 15 °/s, a lag of 0.34 m/s, while the
//! allowance with `L` = 6 m adds about 0.8 m/s there. A noisier sensor raises the
//! tests through the σ terms; heavy vibration through the MAD. The 2 s
//! look-ahead covers the slowest onset the tests must date: an odometer stuck
//! at the start of a gentle deceleration, found about 0.8 s after it stuck.
//!
//! ## Measured (`faults::tests`, seeds 1–3)
//! The clean default drive (3 × 60 000 samples) and a drive with a 30 °/s
//! turn and 3 m/s² braking (3 × 6 800) give no event and come out bit for
//! bit. Faults put into the default drive are found at: a 0.05 rad gyro
//! spike and a 0.1 m/s forward velocity spike, on their sample, bridged to
//! within 10⁻⁶ rad and 10⁻⁴ m/s of the clean value; the odometer reading 0
//! for 3 s inside the acceleration and a 1 s +10 % slip burst, at their first
//! sample, ending on their last; the odometer stuck for 5 s inside the final
//! deceleration, recognised 0.74–0.80 s after it stuck and dated 0.05–0.12 s
//! late; stuck for 5 s during the 3 m/s² braking, recognised after 0.72 s
//! (the braking was just beginning) and dated 0.18–0.22 s late.
//!
//! On the MEMS drive (`mems_gnss.toml`, the screen told the 50 °/h prior):
//! with the Monte Carlo's seed-6 draw (x gyro 96 °/h, lever arm
//! (0.3, −9.5, 3.2) m) and with x gyro biases of ±150 °/h no event, largest
//! `|e|`/threshold 0.68, 0.33 and 0.56 (before: a wheel slip from 79 s to
//! the end on seed 6). The same dropout, slip burst and stuck odometer put
//! into them are found against thresholds of 0.47–0.48 m/s: the dropout and
//! the burst at their first sample, the stuck odometer recognised
//! 1.15–1.87 s after it stuck and dated 0.15–0.38 s late.
//!
//! ## Limits
//! The first and last `h` samples are not spike-tested; a fault recognised
//! more than the look-ahead after its onset keeps its first readings; a
//! reading that stays wrong at a constant speed (stuck while cruising) is
//! indistinguishable and not reported; a fault that lasts long lets the
//! IMU-only reference drift, and the end test widens with it, so a very long
//! fault may end late or early. The gyro noise disregarded in the gate is the
//! declared ARW's; vibration beyond it still keeps `c` from being adapted, and
//! the bias allowance is only as good as the declared `σ_bg`.

use odoins_attitude::units::STANDARD_GRAVITY_MPS2;
use odoins_odometer::{Sample, SensorNoise};
use odoins_strapdown::SampleInterval;
use serde::{Deserialize, Serialize};

mod odometer;
mod spike;

use odometer::{OdoStage, Slot};
use spike::SpikeStage;

#[cfg(test)]
mod tests;

/// MAD → σ for Gaussian data.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Width, in one axis's σ, of the gyro noise's share of the turn allowance
/// that the gravity term's adaptation disregards (module doc, "Gyro bias").
const OMEGA_DOT_NOISE_N_SIGMA: f64 = 4.0;

/// Tuning of the [`FaultScreen`]; every threshold also depends on the
/// [`SensorNoise`] and the sample interval (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultScreenConfig {
    /// Neighbours on each side of a sample in the spike test (samples).
    pub spike_half_window: usize,
    /// Width of the spike test in robust σ.
    pub spike_n_sigma: f64,
    /// Vibration floor of the gyro spike test, as a rate (rad/s; × dt per sample).
    pub gyro_spike_floor_radps: f64,
    /// Vibration floor of the accelerometer spike test (m/s²; × dt per sample).
    pub accel_spike_floor_mps2: f64,
    /// Width of the odometer test in odometer σ.
    pub odo_n_sigma: f64,
    /// Floor of the odometer test (m/s).
    pub odo_floor_mps: f64,
    /// Time constant pulling the speed reference towards a trusted odometer (s).
    pub speed_ref_time_constant_s: f64,
    /// Time constant of the forward gravity-plus-bias term's adaptation (s).
    pub bias_time_constant_s: f64,
    /// Bound on the IMU-to-odometer lever arm (m), for the turn allowance.
    pub lever_arm_bound_m: f64,
    /// Drift of the IMU-only speed reference inside a fault (m/s²).
    pub reference_drift_mps2: f64,
    /// Gyro bias allowed for, in [`SensorNoise::gyro_bias_sigma_radps`]
    /// (the x gyro's bias makes the gravity term drift; module doc).
    pub gyro_bias_n_sigma: f64,
    /// How long the odometer must agree again before a fault ends (s).
    pub end_confirm_s: f64,
    /// Delay of the odometer stage (s): the longest detection latency that
    /// still excludes a fault from its first sample.
    pub look_ahead_s: f64,
    /// Settling time of the speed reference after the first reading (s).
    pub warmup_s: f64,
    /// Most events kept.
    pub max_events: usize,
}

impl Default for FaultScreenConfig {
    /// `h` = 5 (±50 ms at 100 Hz); 8σ tests; floors of 0.02 rad/s, 0.5 m/s²
    /// and 0.3 m/s; τ = 1 s, bias adaptation 10 s; lever arm ≤ 6 m; drift
    /// 0.05 m/s²; gyro bias 3σ; 0.3 s to end a fault; 2 s look-ahead; 3 s
    /// warm-up.
    fn default() -> Self {
        Self {
            spike_half_window: 5,
            spike_n_sigma: 8.0,
            gyro_spike_floor_radps: 0.02,
            accel_spike_floor_mps2: 0.5,
            odo_n_sigma: 8.0,
            odo_floor_mps: 0.3,
            speed_ref_time_constant_s: 1.0,
            bias_time_constant_s: 10.0,
            lever_arm_bound_m: 6.0,
            reference_drift_mps2: 0.05,
            gyro_bias_n_sigma: 3.0,
            end_confirm_s: 0.3,
            look_ahead_s: 2.0,
            warmup_s: 3.0,
            max_events: 1024,
        }
    }
}

/// A configuration the screen cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultScreenError {
    /// A parameter out of its range.
    #[error("fault screen: {name} = {value} must be {requirement}")]
    BadParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
}

/// What a [`FaultEvent`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// One angle increment inconsistent with its neighbours; bridged.
    GyroSpike,
    /// One velocity increment inconsistent with its neighbours; bridged.
    AccelSpike,
    /// The odometer read 0 while the IMU showed motion; excluded.
    OdometerDropout,
    /// The odometer read a constant while the IMU showed a speed change; excluded.
    OdometerStuck,
    /// The odometer's speed change disagreed with the IMU's; excluded.
    WheelSlip,
}

/// One fault: its kind, where it was (sample times `k · dt`, both ends
/// included), how large it was, and when it was found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultEvent {
    /// What was found.
    pub kind: FaultKind,
    /// Time of the first affected sample (s).
    pub start_s: f64,
    /// Time of the last affected sample (s).
    pub end_s: f64,
    /// Spikes: the area removed by the bridge (rad or m/s, norm over the
    /// axes); odometer stretches: the largest odometer-minus-reference (m/s).
    pub magnitude: f64,
    /// The test's threshold when it fired (same unit as `magnitude`).
    pub threshold: f64,
    /// Time of the sample at which the fault was recognised (s).
    pub detected_s: f64,
    /// Samples affected (bridged or excluded).
    pub samples: u64,
}

/// What [`FaultScreen::finish`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct ScreenOutput {
    /// The samples still in the delay lines, cleaned, in order.
    pub tail: Vec<Sample>,
    /// Every event, in order of their start.
    pub events: Vec<FaultEvent>,
    /// Events beyond [`FaultScreenConfig::max_events`], counted only.
    pub events_dropped: u64,
}

/// Thresholds resolved from the configuration, the noise and `dt`.
#[derive(Debug, Clone, Copy)]
struct Limits {
    dt_s: f64,
    /// Per-channel floor of the spike test: 3 gyro then 3 accelerometer.
    spike_floor: [f64; 6],
    spike_n: f64,
    odo_base_mps: f64,
    odo_sigma_mps: f64,
    tau_v: f64,
    tau_c: f64,
    lever_m: f64,
    lever_decay: f64,
    /// What the gyro's white noise alone puts into the turn allowance (m/s²).
    lever_noise_mps2: f64,
    /// Drift rate of the gravity term from an `n σ` x gyro bias (m/s³).
    c_drift_mps3: f64,
    drift_mps2: f64,
    confirm: usize,
    delay: usize,
    warmup: usize,
    omega_smooth: f64,
    base_smooth: f64,
}

/// The streaming screen (see the module doc).
#[derive(Debug, Clone)]
pub struct FaultScreen {
    lim: Limits,
    max_events: usize,
    spike: SpikeStage,
    odo: OdoStage,
    events: Vec<FaultEvent>,
    events_dropped: u64,
}

impl FaultScreen {
    /// A screen for samples `dt` apart from a sensor with `noise`.
    pub fn new(
        dt: SampleInterval,
        noise: &SensorNoise,
        cfg: &FaultScreenConfig,
    ) -> Result<Self, FaultScreenError> {
        let positive = [
            ("spike_n_sigma", cfg.spike_n_sigma),
            ("gyro_spike_floor_radps", cfg.gyro_spike_floor_radps),
            ("accel_spike_floor_mps2", cfg.accel_spike_floor_mps2),
            ("odo_n_sigma", cfg.odo_n_sigma),
            ("odo_floor_mps", cfg.odo_floor_mps),
            ("speed_ref_time_constant_s", cfg.speed_ref_time_constant_s),
            ("bias_time_constant_s", cfg.bias_time_constant_s),
        ];
        let non_negative = [
            ("lever_arm_bound_m", cfg.lever_arm_bound_m),
            ("reference_drift_mps2", cfg.reference_drift_mps2),
            ("gyro_bias_n_sigma", cfg.gyro_bias_n_sigma),
            ("end_confirm_s", cfg.end_confirm_s),
            ("look_ahead_s", cfg.look_ahead_s),
            ("warmup_s", cfg.warmup_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(FaultScreenError::BadParameter {
                    name,
                    value,
                    requirement: "finite and > 0",
                });
            }
        }
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(FaultScreenError::BadParameter {
                    name,
                    value,
                    requirement: "finite and >= 0",
                });
            }
        }
        if cfg.spike_half_window == 0 {
            return Err(FaultScreenError::BadParameter {
                name: "spike_half_window",
                value: 0.0,
                requirement: ">= 1",
            });
        }
        if cfg.end_confirm_s >= cfg.look_ahead_s {
            return Err(FaultScreenError::BadParameter {
                name: "end_confirm_s",
                value: cfg.end_confirm_s,
                requirement: "shorter than look_ahead_s",
            });
        }
        let dt_s = dt.seconds();
        let sqrt_dt = dt_s.sqrt();
        let n = cfg.spike_n_sigma;
        let gyro =
            (n * noise.gyro_arw_rad_per_sqrt_s * sqrt_dt).max(cfg.gyro_spike_floor_radps * dt_s);
        let accel =
            (n * noise.accel_vrw_mps_per_sqrt_s * sqrt_dt).max(cfg.accel_spike_floor_mps2 * dt_s);
        let samples = |s: f64| (s / dt_s).round() as usize;
        let omega_smooth = (dt_s / 0.1).min(1.0);
        // σ of one axis of the smoothed ω's derivative from white gyro noise
        // σ_ω = ARW/√dt: Δω_f = α (ω − ω_f) with var(ω − ω_f) = σ_ω² · 2/(2 − α).
        let omega_dot_noise = omega_smooth
            * (noise.gyro_arw_rad_per_sqrt_s / sqrt_dt)
            * (2.0 / (2.0 - omega_smooth)).sqrt()
            / dt_s;
        if !(omega_dot_noise.is_finite() && noise.gyro_bias_sigma_radps.is_finite()) {
            return Err(FaultScreenError::BadParameter {
                name: "gyro noise (ARW, bias σ)",
                value: omega_dot_noise + noise.gyro_bias_sigma_radps,
                requirement: "finite",
            });
        }
        let lim = Limits {
            dt_s,
            spike_floor: [gyro, gyro, gyro, accel, accel, accel],
            spike_n: n,
            odo_base_mps: (cfg.odo_n_sigma * noise.odo_speed_sigma_mps).max(cfg.odo_floor_mps),
            odo_sigma_mps: noise.odo_speed_sigma_mps,
            tau_v: cfg.speed_ref_time_constant_s,
            tau_c: cfg.bias_time_constant_s,
            lever_m: cfg.lever_arm_bound_m,
            lever_decay: (-dt_s / 2.0).exp(),
            lever_noise_mps2: cfg.lever_arm_bound_m * OMEGA_DOT_NOISE_N_SIGMA * omega_dot_noise,
            c_drift_mps3: STANDARD_GRAVITY_MPS2
                * cfg.gyro_bias_n_sigma
                * noise.gyro_bias_sigma_radps.abs(),
            drift_mps2: cfg.reference_drift_mps2,
            confirm: samples(cfg.end_confirm_s).max(1),
            delay: samples(cfg.look_ahead_s).max(1),
            warmup: samples(cfg.warmup_s),
            // ω is smoothed over 0.1 s before it is differentiated.
            omega_smooth,
            // The residual's level is its mean over the last 2 s.
            base_smooth: (dt_s / 2.0).min(1.0),
        };
        Ok(Self {
            lim,
            max_events: cfg.max_events,
            spike: SpikeStage::new(cfg.spike_half_window),
            odo: OdoStage::default(),
            events: Vec::new(),
            events_dropped: 0,
        })
    }

    /// Takes the next sample; returns the sample `delay` pushes ago, cleaned,
    /// once the delay lines are full.
    pub fn push(&mut self, s: Sample) -> Option<Sample> {
        let cleaned = self.spike.push(s, &self.lim, &mut self.events)?;
        let out = self.odo.push(cleaned, &self.lim, &mut self.events);
        self.trim_events();
        out
    }

    /// Events found so far (an odometer stretch appears once it has ended).
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// Flushes the delay lines; returns their samples and every event.
    pub fn finish(mut self) -> ScreenOutput {
        let mut tail = Vec::new();
        for s in self.spike.drain() {
            if let Some(out) = self.odo.push(s, &self.lim, &mut self.events) {
                tail.push(out);
            }
        }
        self.odo.close_open_fault(&self.lim, &mut self.events);
        tail.extend(self.odo.buf.drain(..).map(Slot::released));
        self.events.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        self.trim_events();
        ScreenOutput {
            tail,
            events: self.events,
            events_dropped: self.events_dropped,
        }
    }

    fn trim_events(&mut self) {
        if self.events.len() > self.max_events {
            self.events_dropped += (self.events.len() - self.max_events) as u64;
            self.events.truncate(self.max_events);
        }
    }
}

/// Screens a whole drive at once: the cleaned samples and the events.
pub fn screen(
    samples: &[Sample],
    dt: SampleInterval,
    noise: &SensorNoise,
    cfg: &FaultScreenConfig,
) -> Result<(Vec<Sample>, ScreenOutput), FaultScreenError> {
    let mut fs = FaultScreen::new(dt, noise, cfg)?;
    let mut out = Vec::with_capacity(samples.len());
    out.extend(samples.iter().filter_map(|s| fs.push(*s)));
    let mut rest = fs.finish();
    out.append(&mut rest.tail);
    Ok((out, rest))
}
