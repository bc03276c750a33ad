//! The JSON report of `odoins run` / `odoins align` (schema `odoins-report/1`, documented
//! in the README's "CLI and report" section).
//!
//! Angles at this edge: attitude in degrees (heading clockwise from north in [0, 360),
//! pitch nose-up, roll right-side-down, of the IMU body frame), mounting angles in
//! arcminutes; biases in deg/h and µg; lever arm in metres.

use std::collections::BTreeMap;

use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_attitude::{RAD_PER_ARCMIN, euler_jacobian};
use odoins_filter::faults::{FaultEvent, FaultKind};
use odoins_filter::{AlignResult, idx};

use crate::health::Health;
use crate::io::{InputEvent, InputEventKind};
use odoins_odometer::State;
use odoins_sim::SimOutput;
use serde::{Deserialize, Serialize};

/// Schema identifier written into every report.
pub const SCHEMA: &str = "odoins-report/1";

/// Why `αy` is not reported (eq. 7: the odometer forward axis does not depend on it).
pub const ALPHA_Y_REASON: &str = "unobservable: the odometer measures only along its forward axis, \
     C_m^b e2 = [-cos ax sin az, cos ax cos az, sin ax] does not depend on alpha_y (eq. 7)";

/// A body-frame vector with optional 1σ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Axes3 {
    /// x (right).
    pub x: f64,
    /// y (forward).
    pub y: f64,
    /// z (up).
    pub z: f64,
    /// 1σ of x.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_x: Option<f64>,
    /// 1σ of y.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_y: Option<f64>,
    /// 1σ of z.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_z: Option<f64>,
}

impl Axes3 {
    /// Without σ.
    pub fn new(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
            sigma_x: None,
            sigma_y: None,
            sigma_z: None,
        }
    }
    /// With σ.
    pub fn with_sigma(v: [f64; 3], s: [f64; 3]) -> Self {
        Self {
            sigma_x: Some(s[0]),
            sigma_y: Some(s[1]),
            sigma_z: Some(s[2]),
            ..Self::new(v)
        }
    }
    /// As an array.
    pub fn to_array(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    fn minus(&self, t: &Self) -> Self {
        Self::new([self.x - t.x, self.y - t.y, self.z - t.z])
    }
}

/// Mounting angles (arcmin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mounting {
    /// αx (arcmin).
    pub alpha_x: f64,
    /// αz (arcmin).
    pub alpha_z: f64,
    /// αy: always null.
    pub alpha_y: Option<f64>,
    /// Why αy is null.
    pub alpha_y_reason: String,
    /// 1σ of αx (arcmin).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_alpha_x: Option<f64>,
    /// 1σ of αz (arcmin).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_alpha_z: Option<f64>,
}

/// Attitude of the IMU body frame (deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    /// Pitch, nose-up (deg).
    pub pitch: f64,
    /// Roll, right-side-down (deg).
    pub roll: f64,
    /// Heading clockwise from north (deg); [0, 360) for estimates and truth,
    /// (−180, 180] for errors.
    pub heading: f64,
    /// 1σ pitch (deg).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_pitch: Option<f64>,
    /// 1σ roll (deg).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_roll: Option<f64>,
    /// 1σ heading (deg).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_heading: Option<f64>,
}

/// The estimated quantities (also the shape of `truth` and `errors`, without σ).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    /// Odometer scale factor k (eq. 4).
    pub odometer_scale_k: f64,
    /// 1σ of k.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub sigma_odometer_scale_k: Option<f64>,
    /// Mounting angles.
    pub mounting_arcmin: Mounting,
    /// Lever arm l^b (m).
    pub lever_arm_m: Axes3,
    /// Gyro bias (deg/h).
    pub gyro_bias_deg_per_h: Axes3,
    /// Accelerometer bias (µg).
    pub accel_bias_ug: Axes3,
    /// Attitude at the end of the drive.
    pub attitude_deg: Attitude,
}

impl Estimates {
    /// `self − truth`, heading wrapped to (−180°, 180°].
    pub fn minus(&self, truth: &Self) -> Self {
        let mut dh = (self.attitude_deg.heading - truth.attitude_deg.heading).rem_euclid(360.0);
        if dh > 180.0 {
            dh -= 360.0;
        }
        Self {
            odometer_scale_k: self.odometer_scale_k - truth.odometer_scale_k,
            sigma_odometer_scale_k: None,
            mounting_arcmin: Mounting {
                alpha_x: self.mounting_arcmin.alpha_x - truth.mounting_arcmin.alpha_x,
                alpha_z: self.mounting_arcmin.alpha_z - truth.mounting_arcmin.alpha_z,
                alpha_y: None,
                alpha_y_reason: ALPHA_Y_REASON.to_owned(),
                sigma_alpha_x: None,
                sigma_alpha_z: None,
            },
            lever_arm_m: self.lever_arm_m.minus(&truth.lever_arm_m),
            gyro_bias_deg_per_h: self.gyro_bias_deg_per_h.minus(&truth.gyro_bias_deg_per_h),
            accel_bias_ug: self.accel_bias_ug.minus(&truth.accel_bias_ug),
            attitude_deg: Attitude {
                pitch: self.attitude_deg.pitch - truth.attitude_deg.pitch,
                roll: self.attitude_deg.roll - truth.attitude_deg.roll,
                heading: dh,
                sigma_pitch: None,
                sigma_roll: None,
                sigma_heading: None,
            },
        }
    }
}

/// The analytic pre-calibration (eqs. 31–33).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreCal {
    /// k.
    pub odometer_scale_k: f64,
    /// 1σ of k the data support (the accelerometer's random walk and the
    /// odometer's noise, or the formal σ where larger:
    /// `odoins_filter::PreCalibration::sigma_k`); `null` when no TYPE1
    /// window was fitted (`windows_used` 0: k and the angles are then the
    /// nominal installation the EKF starts from, not a measurement).
    pub sigma_odometer_scale_k: Option<f64>,
    /// αx (arcmin).
    pub alpha_x_arcmin: f64,
    /// 1σ of αx (arcmin), as k's.
    pub sigma_alpha_x_arcmin: Option<f64>,
    /// αz (arcmin).
    pub alpha_z_arcmin: f64,
    /// 1σ of αz (arcmin), as k's.
    pub sigma_alpha_z_arcmin: Option<f64>,
    /// TYPE1 windows used.
    pub windows_used: usize,
    /// RMS fit residual of the velocity-form fit (m/s).
    pub rms_residual_mps: f64,
}

/// One detected segment of the drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// `TYPE1`, `TYPE2` or `TYPE3` (the paper's Theorem 1), or `none`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Start (s from the start of the drive).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// A per-state observability verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// E.g. `observable`, `weakly_observable`, `unobservable`.
    pub verdict: String,
    /// Why (with the analysis's written remedy, if any, in parentheses).
    pub reason: String,
    /// `observe` only: the remedy computed by the bound — the manoeuvre of the
    /// library that, driven after the recording's end, lowers this state's σ
    /// most, with σ before → after ([`crate::plan::remedy`]); on weak and
    /// unobservable states the filter carries.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub remedy: Option<crate::plan::remedy::ComputedRemedy>,
}

/// One member of the indistinguishable set of `[k αz αx]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Triple {
    /// Scale factor.
    pub k: f64,
    /// αz (arcmin).
    pub alpha_z_arcmin: f64,
    /// αx (arcmin).
    pub alpha_x_arcmin: f64,
}

/// Wall-clock timings (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timings {
    /// Simulation (run only).
    pub simulate_ms: f64,
    /// Reading and synchronising the files (align only).
    pub read_ms: f64,
    /// Segment detection and observability analysis.
    pub observe_ms: f64,
    /// Pre-calibration, coarse alignment and EKF.
    pub align_ms: f64,
    /// Everything.
    pub total_ms: f64,
    /// `observe` only: the bound on the recording and its continuations (the
    /// computed remedies, `crate::plan::remedy`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remedy_ms: Option<f64>,
    /// Peak resident memory of the process (KiB, Linux `VmHWM`), filled when the
    /// report is emitted; absent where the platform does not tell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_rss_kib: Option<u64>,
}

/// What the pipeline ran on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputInfo {
    /// `simulated (seed N)` or the file names.
    pub source: String,
    /// IMU rate (Hz).
    pub rate_hz: f64,
    /// IMU samples used.
    pub samples: usize,
    /// Duration (s).
    pub duration_s: f64,
    /// Whether the IMU was resampled onto a uniform grid.
    pub imu_resampled: bool,
    /// Whether the odometer was resampled onto the IMU grid.
    pub odo_resampled: bool,
    /// The IMU noise measured in the data (`crate::measured`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_estimated: Option<crate::measured::NoiseReport>,
    /// The odometer's latency relative to the IMU measured in the data, after
    /// any declared `--odo-delay-s` (`odoins_observe::timing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odo_offset_estimated: Option<odoins_observe::timing::TimeOffset>,
    /// The latency the pipeline removed from the odometer when the estimate was
    /// significant (`crate::latency`); absent when nothing was shifted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odo_offset_applied: Option<crate::latency::OdoOffsetApplied>,
    /// The GNSS fixes' lateness against the odometer measured in the data,
    /// after the declared `[gnss] delay_s` (`crate::gnss_timing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_offset_estimated: Option<crate::gnss_timing::GnssTiming>,
    /// The lateness removed from the fixes (s) when the estimate was
    /// significant; absent when nothing was shifted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_offset_applied_s: Option<f64>,
    /// Start mode of the fine alignment.
    pub start_mode: String,
}

/// EKF update statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterStats {
    /// Accepted updates.
    pub accepted_updates: usize,
    /// Updates rejected by the NIS gate.
    pub rejected_updates: usize,
    /// Mean normalised innovation squared of accepted updates (3 if consistent).
    pub mean_nis: f64,
}

/// Something found in the input and dealt with: a fault the screen bridged or
/// excluded, or a gap bridged while reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// `gyro_spike`, `accel_spike`, `odometer_dropout`, `odometer_stuck`,
    /// `wheel_slip` (fault screen); `imu_gap`, `odometer_gap` (reading);
    /// `gnss_stale` (GNSS fixes of a frozen receiver, left out).
    pub kind: String,
    /// First affected time (s from the first sample; reading gaps: the file's time base).
    pub start_s: f64,
    /// Last affected time (s).
    pub end_s: f64,
    /// Screen events: bridged area (rad or m/s) or largest odometer residual (m/s).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub magnitude: Option<f64>,
    /// Screen events: the test's threshold (same unit).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub threshold: Option<f64>,
    /// Samples bridged or excluded (screen events).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub samples: Option<u64>,
    /// What was done.
    pub action: String,
}

impl Event {
    /// From a fault-screen event.
    pub fn from_fault(e: &FaultEvent) -> Self {
        let kind = serde_json::to_value(e.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        let action = match e.kind {
            FaultKind::GyroSpike | FaultKind::AccelSpike => "bridged (mean of its neighbours)",
            _ => {
                "odometer excluded (EKF: non-holonomic rows only); no pre-calibration window near it"
            }
        };
        Self {
            kind,
            start_s: e.start_s,
            end_s: e.end_s,
            magnitude: Some(e.magnitude),
            threshold: Some(e.threshold),
            samples: Some(e.samples),
            action: action.to_owned(),
        }
    }
    /// From a gap bridged while reading.
    pub fn from_input(e: &InputEvent) -> Self {
        let (kind, action) = match e.kind {
            InputEventKind::ImuGap => (
                "imu_gap",
                "bridged (an increment log's total spread over it, a rate log's rates interpolated); no odometer update inside it and the process noise of the motion it may hide added (odoins_filter::bridge)",
            ),
            InputEventKind::OdometerGap => ("odometer_gap", "distance interpolated linearly"),
        };
        Self {
            kind: kind.to_owned(),
            start_s: e.start_s,
            end_s: e.end_s,
            magnitude: None,
            threshold: None,
            samples: None,
            action: format!("{action} ({} line {})", e.file, e.line),
        }
    }
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// [`SCHEMA`].
    pub schema: String,
    /// `run` or `align`.
    pub command: String,
    /// What was processed.
    pub input: InputInfo,
    /// Final estimates with 1σ.
    pub estimates: Estimates,
    /// Analytic pre-calibration.
    pub pre_calibration: PreCal,
    /// Detected segments.
    pub segments: Vec<Segment>,
    /// Verdict per state.
    pub observability: BTreeMap<String, Verdict>,
    /// The `[k αz αx]` triples no drive distinguishes (Theorem 1, corrected set).
    pub indistinguishable_set: Vec<Triple>,
    /// EKF statistics.
    pub filter: FilterStats,
    /// Timings.
    pub timings: Timings,
    /// The health verdict: whether the σ above can be trusted (README "Health").
    pub health: Health,
    /// Faults found and bridged or excluded by the fault screen, and gaps
    /// bridged while reading, in order of their start.
    pub events: Vec<Event>,
    /// Fault events beyond the screen's limit, counted only.
    pub events_dropped: u64,
    /// Truth (run only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub truth: Option<Estimates>,
    /// Estimate − truth (run only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub errors: Option<Estimates>,
    /// The smoother's results (`align --smooth` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub smoothed: Option<crate::smooth::SmoothedReport>,
    /// The GNSS velocity updates (`align --gnss` only): fixes used, accepted,
    /// rejected by the χ²(2) gate, mean NIS (2 when consistent).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gnss: Option<odoins_filter::GnssStats>,
}

impl Report {
    /// The report of one pipeline pass: the filter's result in the report's
    /// units beside what was processed, the observability analysis's segments and
    /// verdicts, and the timings; no truth (see [`truth_of`]).
    pub fn assemble(
        command: &str,
        input: InputInfo,
        align: &AlignResult,
        segments: Vec<Segment>,
        observability: BTreeMap<String, Verdict>,
        timings: Timings,
        health: Health,
    ) -> Self {
        let pc = &align.precal;
        let fitted = pc.windows_used > 0;
        Self {
            schema: SCHEMA.to_owned(),
            command: command.to_owned(),
            input,
            estimates: estimates_of(align),
            pre_calibration: PreCal {
                odometer_scale_k: pc.k,
                sigma_odometer_scale_k: fitted.then_some(pc.sigma_k),
                alpha_x_arcmin: pc.mounting.alpha_x_rad / RAD_PER_ARCMIN,
                sigma_alpha_x_arcmin: fitted.then_some(pc.sigma_alpha_x_rad / RAD_PER_ARCMIN),
                alpha_z_arcmin: pc.mounting.alpha_z_rad / RAD_PER_ARCMIN,
                sigma_alpha_z_arcmin: fitted.then_some(pc.sigma_alpha_z_rad / RAD_PER_ARCMIN),
                windows_used: pc.windows_used,
                rms_residual_mps: pc.rms_residual_mps,
            },
            segments,
            observability,
            // Theorem 1's set around what was estimated: the triples this drive
            // cannot tell from the estimate (the observe-only command, which has
            // no estimate, reports it around the nominal installation).
            indistinguishable_set: odoins_odometer::indistinguishable_set(
                align.estimate.odometer.k,
                &align.estimate.odometer.mounting,
            )
            .iter()
            .map(|t| Triple {
                k: t.k,
                alpha_z_arcmin: t.alpha_z_rad / RAD_PER_ARCMIN,
                alpha_x_arcmin: t.alpha_x_rad / RAD_PER_ARCMIN,
            })
            .collect(),
            filter: FilterStats {
                accepted_updates: align.stats.accepted,
                rejected_updates: align.stats.rejected,
                mean_nis: align.stats.mean_nis,
            },
            timings,
            health,
            events: Vec::new(),
            events_dropped: 0,
            truth: None,
            errors: None,
            smoothed: None,
            gnss: None,
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the report holds only serialisable plain data")
    }
}

/// The report's `estimates` from a filter result: the states by name through the
/// filter's layout ([`idx`]), the attitude σ through [`euler_jacobian`].
pub fn estimates_of(r: &AlignResult) -> Estimates {
    const ATT: usize = idx::at(State::PhiE);
    let s = r.sigma();
    let sigma = |st: State| idx::of(st).map_or(f64::NAN, |i| s[i]);
    let sigma3 = |states: [State; 3], scale: f64| states.map(|st| sigma(st) * scale);
    let e = &r.estimate;
    let p: nalgebra::Matrix3<f64> = r.covariance.fixed_view::<3, 3>(ATT, ATT).into_owned();
    let j = euler_jacobian(&e.nav.c_b_n);
    let pe = j * p * j.transpose();
    let sd = |i: usize| pe[(i, i)].max(0.0).sqrt().to_degrees();
    let to_deg_h = 1.0 / RADPS_PER_DEG_PER_H;
    let to_ug = 1.0 / MPS2_PER_UG;
    let bg = e.gyro_bias_b.to_array().map(|v| v * to_deg_h);
    let ba = e.accel_bias_b.to_array().map(|v| v * to_ug);
    Estimates {
        odometer_scale_k: e.odometer.k,
        sigma_odometer_scale_k: Some(sigma(State::ScaleK)),
        mounting_arcmin: Mounting {
            alpha_x: e.odometer.mounting.alpha_x_rad / RAD_PER_ARCMIN,
            alpha_z: e.odometer.mounting.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_y: None,
            alpha_y_reason: ALPHA_Y_REASON.to_owned(),
            sigma_alpha_x: Some(sigma(State::AlphaX) / RAD_PER_ARCMIN),
            sigma_alpha_z: Some(sigma(State::AlphaZ) / RAD_PER_ARCMIN),
        },
        lever_arm_m: Axes3::with_sigma(
            e.odometer.lever_arm_b.to_array(),
            sigma3(State::LEVER_ARM, 1.0),
        ),
        gyro_bias_deg_per_h: Axes3::with_sigma(bg, sigma3(State::GYRO_BIAS, to_deg_h)),
        accel_bias_ug: Axes3::with_sigma(ba, sigma3(State::ACCEL_BIAS, to_ug)),
        attitude_deg: Attitude {
            pitch: e.attitude.pitch_rad.to_degrees(),
            roll: e.attitude.roll_rad.to_degrees(),
            heading: e.attitude.heading_deg_0_360(),
            sigma_pitch: Some(sd(0)),
            sigma_roll: Some(sd(1)),
            sigma_heading: Some(sd(2)),
        },
    }
}

/// The truth of a simulation in the report's shape (attitude at the last epoch).
pub fn truth_of(out: &SimOutput) -> Estimates {
    let t = &out.truth_params;
    let last = out
        .truth
        .last()
        .expect("a simulation has at least the t = 0 truth sample");
    Estimates {
        odometer_scale_k: t.odometer_k,
        sigma_odometer_scale_k: None,
        mounting_arcmin: Mounting {
            alpha_x: t.mounting.alpha_x_rad / RAD_PER_ARCMIN,
            alpha_z: t.mounting.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_y: None,
            alpha_y_reason: ALPHA_Y_REASON.to_owned(),
            sigma_alpha_x: None,
            sigma_alpha_z: None,
        },
        lever_arm_m: Axes3::new(t.lever_arm_b_m.to_array()),
        gyro_bias_deg_per_h: Axes3::new(
            t.gyro_bias_b_radps
                .to_array()
                .map(|v| v / RADPS_PER_DEG_PER_H),
        ),
        accel_bias_ug: Axes3::new(t.accel_bias_b_mps2.to_array().map(|v| v / MPS2_PER_UG)),
        attitude_deg: Attitude {
            pitch: last.attitude.pitch_rad.to_degrees(),
            roll: last.attitude.roll_rad.to_degrees(),
            heading: last.attitude.heading_deg_0_360(),
            sigma_pitch: None,
            sigma_roll: None,
            sigma_heading: None,
        },
    }
}

/// Schema identifier of the `observe` report.
pub const OBSERVE_SCHEMA: &str = "odoins-observe/1";

/// The report of `odoins observe` (schema [`OBSERVE_SCHEMA`]): the keys of
/// [`Report`] it shares (`schema`, `command`, `input`, `segments`,
/// `observability`, `indistinguishable_set`, `events`, `timings`) have the same
/// shape and units; `analysis` holds the rest of `odoins-observe`'s analysis
/// (thresholds, metrics per state group, the local cross-check) as it returns it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObserveReport {
    /// [`OBSERVE_SCHEMA`].
    pub schema: String,
    /// `observe`.
    pub command: String,
    /// What was analysed (`start_mode`: `none`, no alignment is run).
    pub input: InputInfo,
    /// Detected segments.
    pub segments: Vec<Segment>,
    /// Verdict per state.
    pub observability: BTreeMap<String, Verdict>,
    /// The `[k αz αx]` triples no drive tells apart, around the nominal installation.
    pub indistinguishable_set: Vec<Triple>,
    /// Gaps bridged while reading.
    pub events: Vec<Event>,
    /// Timings (`read_ms`, `observe_ms`, `total_ms`; the others 0).
    pub timings: Timings,
    /// Detection thresholds, metrics, local cross-check and disagreements.
    pub analysis: ObserveDetails,
}

/// The parts of the observability analysis with no counterpart in [`Report`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObserveDetails {
    /// The detection thresholds used.
    pub thresholds: odoins_observe::Thresholds,
    /// Linear-independence metrics per state group.
    pub metrics: Vec<odoins_observe::GroupMetric>,
    /// The local PWCS cross-check; `null` without a constant-attitude segment to start from.
    pub local: Option<odoins_observe::LocalCheck>,
    /// Where the global verdicts and the local ranking disagree.
    pub disagreements: Vec<String>,
    /// What the computed remedies ([`Verdict::remedy`]) were bound on.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub remedy_engine: Option<crate::plan::remedy::RemedyEngine>,
}

impl ObserveReport {
    /// The report of an observability pass.
    pub fn assemble(
        input: InputInfo,
        observed: &crate::observe_map::Observed,
        events: Vec<Event>,
        timings: Timings,
    ) -> Self {
        let a = &observed.analysis;
        Self {
            schema: OBSERVE_SCHEMA.to_owned(),
            command: "observe".to_owned(),
            input,
            segments: observed.segments.clone(),
            observability: observed.observability.clone(),
            indistinguishable_set: observed.indistinguishable_set.clone(),
            events,
            timings,
            analysis: ObserveDetails {
                thresholds: a.thresholds,
                metrics: a.metrics.clone(),
                local: a.local.clone(),
                disagreements: a.disagreements.clone(),
                remedy_engine: None,
            },
        }
    }

    /// The report of `odoins observe` on a drive read from files (the CLI) or
    /// tables (`odoins::api`): one constructor, so both write the same keys.
    /// `settings` are the ones the analysis resolved
    /// ([`crate::pipeline::observe_resolved`]); with them the bound computes the
    /// remedies of the weak and unobservable states ([`crate::plan::remedy`]),
    /// which is the one more pass over the drive this makes.
    pub fn of_drive(
        drive: &crate::io::StreamedDrive,
        settings: &crate::pipeline::Settings,
        observed: &crate::observe_map::Observed,
        noise: crate::measured::NoiseReport,
        source: String,
        read_ms: f64,
        observe_ms: f64,
    ) -> Result<Self, crate::pipeline::PipelineError> {
        let info = drive.info;
        let t0 = std::time::Instant::now();
        let (remedies, engine, imu_verdicts) =
            crate::plan::remedy::remedies(drive, settings, observed)?;
        let remedy_ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut r = Self::assemble(
            InputInfo {
                source,
                rate_hz: info.rate_hz,
                samples: info.samples,
                duration_s: info.samples as f64 / info.rate_hz,
                imu_resampled: info.imu_resampled,
                odo_resampled: info.odo_resampled,
                noise_estimated: Some(noise),
                odo_offset_estimated: None,
                odo_offset_applied: None,
                gnss_offset_estimated: None,
                gnss_offset_applied_s: None,
                start_mode: "none".to_owned(),
            },
            observed,
            drive.events.iter().map(Event::from_input).collect(),
            Timings {
                read_ms,
                observe_ms,
                total_ms: read_ms + observe_ms + remedy_ms,
                remedy_ms: Some(remedy_ms),
                peak_rss_kib: crate::cli::peak_rss_kib(),
                ..Timings::default()
            },
        );
        for (name, remedy) in remedies {
            if let Some(v) = r.observability.get_mut(&name) {
                v.remedy = Some(remedy);
            }
        }
        r.observability.extend(imu_verdicts);
        r.analysis.remedy_engine = Some(engine);
        Ok(r)
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the report holds only serialisable plain data")
    }
}
