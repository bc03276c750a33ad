//! `odoins observe`'s computed remedies: the bound of [`super`] run on a
//! *recorded* drive, and the manoeuvre of the library ([`Manoeuvre`]) that,
//! driven after the recording's end, most lowers the σ of each state the
//! verdicts call weak or unobservable.
//!
//! **The nominal.** A recorded drive has no truth, so [`CovarianceBound`] is
//! linearised about the trajectory the sensors give:
//!
//! * attitude: the strapdown attitude ([`Strapdown`], full dynamics, coning)
//!   integrated from the recorded gyro increments, started from the
//!   inertial-frame coarse alignment in motion (eqs. 26–29,
//!   [`CoarseAligner`], over the first [`odoins_filter::COARSE_WINDOW_S`]) with
//!   the installation below — the attitude the self-contained EKF starts from. Where the coarse alignment fails, pitch and roll are
//!   levelled from the first [`odoins_filter::LEVELLING_WINDOW_S`] and the heading
//!   is taken as 0° (north); [`RecordedBound::heading_source`] says which;
//! * installation: `k` and the mounting angles of the analytic
//!   pre-calibration (eqs. 31–33) over the analysis's TYPE1 windows, no lever arm
//!   (`k = 1`, zero angles without a window) — what the EKF's estimate converges
//!   to on a drive that determines them;
//! * velocity: the odometer's, `v^n = C_b^n k y C_m^b e₂` (eq. 16 without the
//!   lever-arm term; a reading the fault screen excluded holds the last one),
//!   reset into the strapdown every sample so that it does not drift;
//! * position: integrated from that velocity from the sensors file's location;
//! * `ω_nb^b`: the gyro rate less `C_n^b ω_in^n`, low-passed with a
//!   [`RATE_TIME_CONSTANT_S`] time constant;
//! * `f^n`: the specific force the nominal velocity needs,
//!   `v̇^n − g^n + (2ω_ie^n + ω_en^n) × v^n`, not the recorded one.
//!
//! Why this is a fair linearisation point: the bound's Jacobians need only
//! what these give to first order. The body-frame quantities that carry the
//! information — speed, `ω_nb^b` (turns: lever arm), `f` (accelerations: `k`,
//! mounting) — follow the recorded motion; the absolute heading enters only
//! through the Earth-rate projection, and a coarse heading a few degrees off
//! moves no σ much. Two choices matter and were measured
//! (`tests/it/observe.rs`, a straight drive of the paper's sensors): with the
//! *recorded* `f^n` the nominal is not a solution of the dynamics the bound
//! linearises (sensor noise and bias break `v̇ = f + g − …` that the truth
//! satisfies) and the bound reads the mismatch as information — heading and
//! the east gyro bias came out at 0.66 of the truth-linearised σ; with the
//! kinematic `f^n` they agree to 1e-4. The gyro noise on an unfiltered
//! `ω_nb^b` feeds the lever-arm columns information a straight drive does not
//! have (lever-arm σ 0.95–0.97 of the truth-linearised one); the low-pass
//! removes it. On that drive every σ the test compares is within 1 % of the
//! truth-linearised bound.
//!
//! **The continuation.** For each manoeuvre the bound's state at the end of the
//! recording is cloned and fed a noise-free simulation of the manoeuvre that
//! starts where the recording ends (its location, attitude and speed; a stopped
//! vehicle first drives off to 10 m/s and stops again after it), at the bound's
//! rate: the σ after it is what the same recursion gives for the recording
//! with the manoeuvre appended. A state's remedy is the manoeuvre with the
//! lowest σ after, if it lowers the σ by at least [`MIN_GAIN`]. "Repeat the
//! loop" ([`RecordedBound::repeated`]) is no simulation: the same nominal is
//! pushed a second time from the recording itself (one more pass over the
//! stored samples, so memory stays flat in drive length).

use std::fmt::Write as _;

use nalgebra::Vector3;
use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_attitude::{MountingAngles, NavAttitude, RAD_PER_ARCMIN, Vec3};
use odoins_filter::{
    AlignConfig, COARSE_WINDOW_S, CoarseAligner, CoarseConfig, CovarianceBound, LEVELLING_WINDOW_S,
    NominalEpoch, Sample, idx,
};
use odoins_observe::Observability;
use odoins_odometer::{OdometerModel, State};
use odoins_sim::{Scenario, SimOutput};
use odoins_strapdown::earth::{earth_rate_n, gravity_n, transport_rate_n};
use odoins_strapdown::{MechanizationConfig, NavState, Strapdown};
use serde::{Deserialize, Serialize};

use super::advice::Manoeuvre;
use crate::pipeline::{self, DriveSource, PipelineError, Settings, Start};

/// A manoeuvre is named as a state's remedy only if it lowers the σ to at most
/// this fraction of the σ at the end of the recording (a 10 % gain); below it
/// the remedy says that no manoeuvre of the library helps.
pub const MIN_GAIN: f64 = 0.9;

/// Time constant (s) of the low-pass on the nominal's `ω_nb^b` (see the module
/// doc): far shorter than a manoeuvre (a 90° turn takes 12 s), far longer than
/// a sample.
pub const RATE_TIME_CONSTANT_S: f64 = 1.0;

/// Where the nominal's initial heading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSource {
    /// The inertial-frame coarse alignment in motion.
    CoarseAlignment,
    /// The coarse alignment failed: levelled, heading taken as 0°.
    AssumedNorth,
}

/// The bound of a recorded drive at its end, ready to be continued.
#[derive(Debug, Clone)]
pub struct RecordedBound {
    bound: CovarianceBound,
    /// The installation linearised about.
    odometer: OdometerModel,
    /// Whether it is the pre-calibration's (else the nominal `k = 1`, zero angles).
    precalibrated: bool,
    /// The nominal's attitude at the drive's start.
    start_attitude: NavAttitude,
    /// The last nominal epoch.
    end: NominalEpoch,
    /// The odometer speed at the end (m/s).
    end_speed_mps: f64,
    /// Sensor samples per pushed interval.
    decimation: usize,
    rate_hz: f64,
    heading_source: HeadingSource,
}

/// The σ a continuation of the recorded drive reaches.
#[derive(Debug, Clone, PartialEq)]
pub struct Continued {
    /// The manoeuvre.
    pub manoeuvre: Manoeuvre,
    /// Driving time added (s).
    pub added_s: f64,
    /// What is driven, in words.
    pub description: String,
    /// 1σ of every error state at its end ([`idx::NAMES`] order, SI).
    pub sigma: [f64; idx::N],
}

/// The decimation of the recorded drive for the bound: as [`super::predict`]'s,
/// the largest of 5, 2, 1 dividing the update interval that leaves the
/// continuation's rate within the simulator's.
fn decimation(rate_hz: f64, update_every: usize) -> usize {
    for d in [5usize, 2] {
        let r = rate_hz / d as f64;
        if update_every.is_multiple_of(d) && (10.0..=10_000.0).contains(&r) {
            return d;
        }
    }
    1
}

/// The observe analysis's nominal installation: `k = 1`, no mounting angles,
/// no lever arm ([`crate::observe_map::observe_config`]).
fn nominal_installation() -> OdometerModel {
    OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::zeros(),
    }
}

/// The installation the nominal uses: the analytic pre-calibration's `k` and
/// mounting (eqs. 31–33) over the analysis's TYPE1 windows, with no lever arm;
/// the nominal installation where there is no window or the fit fails.
fn installation(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    windows: &[(usize, usize)],
) -> Result<(OdometerModel, bool), PipelineError> {
    let Some(last) = windows.iter().map(|w| w.1).max() else {
        return Ok((nominal_installation(), false));
    };
    let dt = drive.info().interval;
    let Ok(mut pc) =
        odoins_filter::precal::PreCalibrator::for_alignment(dt, windows, &settings.noise)
            .map(|pc| pc.with_speed_noise(drive.info().odo_speed_noise))
    else {
        return Ok((nominal_installation(), false));
    };
    pipeline::screened_pass(drive, &settings.noise, last, &mut |s| Ok(pc.push(s)?))?;
    Ok(match pc.finish() {
        Ok(p) if p.k.is_finite() && p.k > 0.0 => (
            OdometerModel {
                k: p.k,
                mounting: p.mounting,
                lever_arm_b: Vec3::zeros(),
            },
            true,
        ),
        _ => (nominal_installation(), false),
    })
}

/// The initial attitude of the nominal (see the module doc).
fn initial_attitude(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    odo: &OdometerModel,
) -> Result<(NavAttitude, HeadingSource), PipelineError> {
    let info = drive.info();
    let dt = info.interval;
    let window = ((COARSE_WINDOW_S / dt.seconds()).round() as usize).min(info.samples.max(1) - 1);
    let cc = CoarseConfig {
        location: settings.location,
        end_index: Some(window),
        epoch_every_samples: (1.0 / dt.seconds()).round().max(1.0) as usize,
        min_epoch_time_s: 10.0,
    };
    let u_b = odo.mounting.forward_axis_b();
    let mut coarse = CoarseAligner::new(dt, odo.k, &u_b, &cc)?;
    let need = coarse.samples_needed();
    pipeline::screened_pass(drive, &settings.noise, need, &mut |s| Ok(coarse.push(s)?))?;
    if let Ok(c) = coarse.finish() {
        return Ok((c.attitude0, HeadingSource::CoarseAlignment));
    }
    let n = ((LEVELLING_WINDOW_S * info.rate_hz).round() as usize).min(info.samples);
    let mut first: Vec<Sample> = Vec::with_capacity(n);
    pipeline::screened_pass(drive, &settings.noise, n, &mut |s| {
        first.push(*s);
        Ok(())
    })?;
    let a = odoins_filter::levelled_attitude(&first, dt, 0.0)?;
    Ok((a, HeadingSource::AssumedNorth))
}

/// The bound of the recorded `drive` with the filter configuration of a
/// self-contained `align` ([`Settings::align_config`] of `settings`, which
/// should be the resolved ones of [`pipeline::observe_resolved`]).
pub fn recorded_bound(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    observed: &crate::observe_map::Observed,
) -> Result<RecordedBound, PipelineError> {
    let info = drive.info();
    let cfg: AlignConfig = settings.align_config(Start::SelfContained);
    let d = decimation(info.rate_hz, cfg.update_every_samples);
    let (odo, precalibrated) = installation(drive, settings, &observed.type1_windows)?;
    let (att0, heading_source) = initial_attitude(drive, settings, &odo)?;
    let (bound, end, end_speed_mps) = nominal_pass(drive, settings, &cfg, &odo, &att0, d, None)?;
    Ok(RecordedBound {
        bound,
        odometer: odo,
        precalibrated,
        start_attitude: att0,
        end,
        end_speed_mps,
        decimation: d,
        rate_hz: info.rate_hz,
        heading_source,
    })
}

/// One pass of the nominal (see the module doc) over `drive` from `att0` at the
/// sensors file's location, pushed into `bound` (a new one from the first
/// epoch when `None`): the bound, its last epoch and the odometer speed there.
/// A given `bound` continues from wherever it ended: the nominal jumps back
/// to the drive's start, which moves no covariance (the recursion takes each
/// epoch's own nominal) and stands for a return to the start not counted.
fn nominal_pass(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    cfg: &AlignConfig,
    odo: &OdometerModel,
    att0: &NavAttitude,
    d: usize,
    mut bound: Option<CovarianceBound>,
) -> Result<(CovarianceBound, NominalEpoch, f64), PipelineError> {
    let dt = drive.info().interval;
    let h = dt.seconds();
    let c0 = att0.to_dcm();
    // v^b = k y C_m^b e₂ (eq. 16 without the lever-arm term).
    let w_b = odo.mounting.forward_axis_b() * odo.k;
    let forward =
        |c: &odoins_attitude::Dcm<odoins_attitude::frame::B, odoins_attitude::frame::N>, y: f64| {
            *c * (w_b * y)
        };
    let mut strap = Strapdown::new(
        NavState {
            c_b_n: c0,
            v_n: Vec3::zeros(),
            pos: settings.location,
        },
        dt,
        MechanizationConfig::full(),
    );
    let first = NominalEpoch {
        c_b_n: c0,
        v_n: Vec3::zeros(),
        pos: settings.location,
        omega_nb_b: Vec3::zeros(),
    };
    let mut held = 0.0f64;
    let mut k = 0usize;
    let mut omega = Vector3::zeros();
    let mut end = first;
    let mut v_prev = Vector3::zeros();
    let mut epochs = 0usize;
    let mut omega_lp = Vector3::zeros();
    pipeline::screened_pass(drive, &settings.noise, usize::MAX, &mut |s| {
        if let Some(y) = s.odometer() {
            held = y;
        }
        if k == 0 {
            // The first epoch's velocity is the first reading's.
            let v = forward(&c0, held);
            strap.state_mut().v_n = v;
            strap.reset_velocity_history();
            let mut e = first;
            e.v_n = v;
            v_prev = *v.as_vector();
            if bound.is_none() {
                bound = Some(CovarianceBound::new(cfg, odo, dt, d, &e)?);
            }
        }
        strap.step(s.imu());
        let c = strap.state().c_b_n;
        let v = forward(&c, held);
        strap.state_mut().v_n = v;
        strap.reset_velocity_history();
        omega += strap.omega_nb_b().as_vector();
        k += 1;
        if k.is_multiple_of(d) {
            let st = strap.state();
            end = NominalEpoch {
                c_b_n: st.c_b_n,
                v_n: st.v_n,
                pos: st.pos,
                omega_nb_b: Vec3::from_vector(omega / d as f64),
            };
            let hd = d as f64 * h;
            // The specific force the nominal velocity needs (full dynamics),
            // f^n = v̇^n − g^n + (2ω_ie^n + ω_en^n) × v^n, not the recorded one:
            // see the module doc.
            let v = *st.v_n.as_vector();
            let w = 2.0 * earth_rate_n(st.pos.lat_rad).as_vector()
                + transport_rate_n(&st.pos, &st.v_n).as_vector();
            let f_n = (v - v_prev) / hd - gravity_n(&st.pos).as_vector() + w.cross(&v);
            v_prev = v;
            epochs += 1;
            let alpha = (1.0 / epochs as f64).max(hd / RATE_TIME_CONSTANT_S);
            omega_lp += (omega / d as f64 - omega_lp) * alpha;
            end.omega_nb_b = Vec3::from_vector(omega_lp);
            if let Some(b) = bound.as_mut() {
                b.push(&end, &f_n)?;
            }
            omega = Vector3::zeros();
        }
        Ok(())
    })?;
    let bound = bound.ok_or(PipelineError::Filter(
        odoins_filter::FilterError::InvalidConfig {
            field: "samples",
            value: 0.0,
        },
    ))?;
    Ok((bound, end, held))
}

/// Pushes a noise-free simulation (at the bound's interval) into `bound`,
/// from its second epoch on: its first is where the bound already is.
pub(crate) fn push_simulation(
    bound: &mut CovarianceBound,
    nominal: &SimOutput,
    h_sub_s: f64,
) -> Result<(), odoins_filter::FilterError> {
    for (j, s) in nominal.imu.iter().enumerate() {
        let end = super::epoch_of(&nominal.truth[j + 1]);
        // Noise-free increments: the mean specific force of the interval, put
        // in the navigation frame with the end attitude as the EKF does.
        let f_n = end.c_b_n.as_matrix() * (s.dv_b.as_vector() / h_sub_s);
        bound.push(&end, &f_n)?;
    }
    Ok(())
}

impl RecordedBound {
    /// 1σ of every error state at the end of the recording.
    pub fn sigma(&self) -> [f64; idx::N] {
        self.bound.sigma()
    }

    /// The installation the bound is linearised about, and whether it is the
    /// pre-calibration's.
    pub fn installation(&self) -> (OdometerModel, bool) {
        (self.odometer, self.precalibrated)
    }

    /// The nominal's attitude at the end of the recording.
    pub fn end_attitude(&self) -> NavAttitude {
        NavAttitude::from_dcm(&self.end.c_b_n)
    }

    /// With `[imu_errors]` declared: posterior and prior 1σ of the 18 IMU
    /// errors as estimated states at the end of the recording.
    pub fn imu_error_sigma(
        &self,
    ) -> Option<(
        [f64; odoins_filter::consider::NC],
        [f64; odoins_filter::consider::NC],
    )> {
        self.bound.imu_error_sigma()
    }

    /// Where the nominal's heading came from.
    pub fn heading_source(&self) -> HeadingSource {
        self.heading_source
    }

    /// Rate the bound ran at (Hz).
    pub fn bound_rate_hz(&self) -> f64 {
        self.rate_hz / self.decimation as f64
    }

    /// The noise-free scenario that continues the recording with `m`; `None`
    /// where `m` is not a simulated continuation ([`Manoeuvre::RepeatLoop`]:
    /// see [`RecordedBound::repeated`]).
    pub fn continuation(&self, m: Manoeuvre) -> Option<(Scenario, String)> {
        if m == Manoeuvre::RepeatLoop {
            return None;
        }
        // The simulator's initial attitude is the vehicle's (odometer frame):
        // C_m^n = C_b^n C_m^b.
        let c_m_n = self.end.c_b_n.as_matrix() * self.odometer.mounting.c_m_b().as_matrix();
        let a = NavAttitude::from_dcm(&odoins_attitude::Dcm::from_matrix_unchecked(c_m_n));
        let (p, r) = (a.pitch_rad.to_degrees(), a.roll_rad.to_degrees());
        let v = self.end_speed_mps.max(0.0);
        let stopped = v <= 0.5;
        let needs_motion = matches!(
            m,
            Manoeuvre::TurnLeft | Manoeuvre::TurnRight | Manoeuvre::GradeChange | Manoeuvre::Bank
        );
        let (segments, description) = if stopped && needs_motion {
            use odoins_sim::Segment;
            let mut s = vec![Segment::speed_to(20.0, 10.0).labelled("remedy: drive off")];
            s.extend(m.segments(10.0, p, r)?);
            s.push(Segment::speed_to(20.0, 0.0).labelled("remedy: stop"));
            (
                s,
                format!(
                    "a drive-off to 10 m/s, {} and a stop after the drive's end",
                    m.phrase()
                ),
            )
        } else {
            (
                m.segments(v, p, r)?,
                format!("{} after the drive's end", m.phrase()),
            )
        };
        let mut sc = Scenario::paper_table1().noise_free();
        sc.name = format!("continuation: {}", m.phrase());
        sc.rate_hz = self.bound_rate_hz();
        let pos = &self.end.pos;
        sc.location.lat_deg = pos.lat_rad.to_degrees();
        sc.location.lon_deg = pos.lon_rad.to_degrees();
        sc.location.height_m = pos.height_m;
        sc.initial.heading_deg = a.heading_deg_0_360();
        sc.initial.pitch_deg = p;
        sc.initial.roll_deg = r;
        sc.initial.speed_mps = v;
        let mt = &self.odometer.mounting;
        sc.odometer.scale_factor_k = self.odometer.k;
        sc.odometer.mounting_arcmin =
            [mt.alpha_x_rad, mt.alpha_y_rad, mt.alpha_z_rad].map(|x| x / RAD_PER_ARCMIN);
        sc.odometer.lever_arm_m = [0.0; 3];
        sc.segments = segments;
        sc.validate().ok()?;
        Some((sc, description))
    }

    /// The bound after the recording continued by `m` (`None` where `m` makes
    /// no sense here).
    pub fn continued(&self, m: Manoeuvre) -> Result<Option<Continued>, PipelineError> {
        let Some((sc, description)) = self.continuation(m) else {
            return Ok(None);
        };
        let nominal = odoins_sim::simulate(&sc, 0)?;
        let mut b = self.bound.clone();
        let h_sub = 1.0 / sc.rate_hz;
        push_simulation(&mut b, &nominal, h_sub)?;
        Ok(Some(Continued {
            manoeuvre: m,
            added_s: sc.duration_s(),
            description,
            sigma: b.sigma(),
        }))
    }

    /// The bound after the recorded `drive` (the one this bound was made from,
    /// with the same `settings`) is driven once more from its start
    /// ([`Manoeuvre::RepeatLoop`]): a second pass of the same nominal over the
    /// recording, with no added manoeuvre. A return to the start, where the
    /// drive is not a loop, is not counted.
    pub fn repeated(
        &self,
        drive: &dyn DriveSource<PipelineError>,
        settings: &Settings,
    ) -> Result<Continued, PipelineError> {
        let cfg = settings.align_config(Start::SelfContained);
        let (b, _, _) = nominal_pass(
            drive,
            settings,
            &cfg,
            &self.odometer,
            &self.start_attitude,
            self.decimation,
            Some(self.bound.clone()),
        )?;
        let info = drive.info();
        Ok(Continued {
            manoeuvre: Manoeuvre::RepeatLoop,
            added_s: info.samples as f64 * info.interval.seconds(),
            description: "the recorded drive once more from its start".to_owned(),
            sigma: b.sigma(),
        })
    }

    /// [`RecordedBound::continued`] for every manoeuvre of the library that
    /// applies.
    pub fn continue_all(&self) -> Result<Vec<Continued>, PipelineError> {
        let mut out = Vec::new();
        for m in Manoeuvre::ALL {
            out.extend(self.continued(m)?);
        }
        Ok(out)
    }
}

/// A state's σ in the unit people read it in: (scale from SI, unit).
pub fn display_unit(state: State) -> (f64, &'static str) {
    use State::*;
    match state {
        ScaleK => (1e6, "ppm"),
        AlphaX | AlphaY | AlphaZ | PhiE | PhiN | PhiU => (1.0 / RAD_PER_ARCMIN, "′"),
        VelE | VelN | VelU => (1e3, "mm/s"),
        GyroBiasX | GyroBiasY | GyroBiasZ => (1.0 / RADPS_PER_DEG_PER_H, "°/h"),
        AccelBiasX | AccelBiasY | AccelBiasZ => (1.0 / MPS2_PER_UG, "µg"),
        LeverX | LeverY | LeverZ => (1e3, "mm"),
    }
}

/// The computed remedy of one state, in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComputedRemedy {
    /// The manoeuvre of the library that lowers this state's σ most, driven
    /// after the recording's end; `null` if none lowers it by 10 % ([`MIN_GAIN`]).
    pub manoeuvre: Option<Manoeuvre>,
    /// Driving time it adds (s; 0 without a manoeuvre).
    pub added_s: f64,
    /// The bound's 1σ at the end of the recording, in `unit`.
    pub sigma_before: f64,
    /// The bound's 1σ after the manoeuvre, in `unit` (the same as before without one).
    pub sigma_after: f64,
    /// Unit of the two σ.
    pub unit: String,
    /// In words, e.g. "add a drive-off to 10 m/s, a 90° right turn and a stop
    /// after the drive's end (+52 s): l_y σ 4985 mm → 29.3 mm".
    pub summary: String,
}

/// What the remedy engine ran on, for `observe`'s `analysis`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RemedyEngine {
    /// What the bound is linearised about.
    pub nominal: String,
    /// Where the nominal's initial heading came from.
    pub heading_source: HeadingSource,
    /// Whether `k` and the mounting angles linearised about are the analytic
    /// pre-calibration's (else `k = 1`, zero angles: no TYPE1 window).
    pub precalibrated: bool,
    /// Rate of the bound (Hz).
    pub bound_rate_hz: f64,
    /// Manoeuvres simulated after the recording's end.
    pub manoeuvres_tried: usize,
    /// Least gain for a manoeuvre to be named ([`MIN_GAIN`]: σ after ≤ this × σ before).
    pub min_gain: f64,
}

/// One-line description of the nominal, for the report.
pub const NOMINAL_DESCRIPTION: &str = "strapdown attitude from the recorded gyros (coarse-aligned \
     start), odometer velocity k y C_m^b e2 with the pre-calibrated k and mounting (no lever \
     arm), position integrated from it";

fn fmt_sigma(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// The remedy of `state` from the σ at the end of the recording and the
/// continuations; `None` for a state the filter does not carry (αy).
pub fn remedy_of(
    state: State,
    before: &[f64; idx::N],
    continued: &[Continued],
) -> Option<ComputedRemedy> {
    let i = idx::of(state)?;
    let (scale, unit) = display_unit(state);
    let s0 = before[i];
    // The repeat of the whole drive is the fallback: it adds the drive's
    // length, so it would win on σ alone over any short manoeuvre on a long
    // recording; it is named only where no manoeuvre of the library helps.
    let best_of = |repeat: bool| {
        continued
            .iter()
            .filter(|c| (c.manoeuvre == Manoeuvre::RepeatLoop) == repeat)
            .filter(|c| c.sigma[i] <= MIN_GAIN * s0)
            .min_by(|a, b| {
                a.sigma[i]
                    .total_cmp(&b.sigma[i])
                    .then(a.added_s.total_cmp(&b.added_s))
            })
    };
    let best = best_of(false).or_else(|| best_of(true));
    let name = state.name();
    Some(match best {
        Some(c) => ComputedRemedy {
            manoeuvre: Some(c.manoeuvre),
            added_s: c.added_s,
            sigma_before: s0 * scale,
            sigma_after: c.sigma[i] * scale,
            unit: unit.to_owned(),
            summary: format!(
                "add {} (+{:.0} s): {name} σ {} {unit} → {} {unit}",
                c.description,
                c.added_s,
                fmt_sigma(s0 * scale),
                fmt_sigma(c.sigma[i] * scale)
            ),
        },
        None => ComputedRemedy {
            manoeuvre: None,
            added_s: 0.0,
            sigma_before: s0 * scale,
            sigma_after: s0 * scale,
            unit: unit.to_owned(),
            summary: format!(
                "no manoeuvre of the library driven after the drive's end lowers {name} σ ({} {unit}) by {:.0} %",
                fmt_sigma(s0 * scale),
                (1.0 - MIN_GAIN) * 100.0
            ),
        },
    })
}

/// What [`remedies`] finds: (state name, remedy) of every weak or
/// unobservable state, the engine's description, and with `[imu_errors]`
/// declared the IMU errors' verdicts from the bound ([`super::imu_error_verdicts`]).
pub type Remedies = (
    Vec<(String, ComputedRemedy)>,
    RemedyEngine,
    Vec<(String, crate::report::Verdict)>,
);

/// Computed remedies of every weak or unobservable state of `observed` (see [`Remedies`]).
pub fn remedies(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    observed: &crate::observe_map::Observed,
) -> Result<Remedies, PipelineError> {
    let rb = recorded_bound(drive, settings, observed)?;
    let before = rb.sigma();
    let mut continued = rb.continue_all()?;
    continued.push(rb.repeated(drive, settings)?);
    let mut out = Vec::new();
    for v in &observed.analysis.verdicts {
        let needs = matches!(
            v.observability,
            Observability::WeaklyObservable | Observability::Unobservable
        );
        if needs && let Some(r) = remedy_of(v.state, &before, &continued) {
            out.push((v.state.name().to_owned(), r));
        }
    }
    Ok((
        out,
        RemedyEngine {
            nominal: NOMINAL_DESCRIPTION.to_owned(),
            heading_source: rb.heading_source(),
            precalibrated: rb.precalibrated,
            bound_rate_hz: rb.bound_rate_hz(),
            manoeuvres_tried: continued.len(),
            min_gain: MIN_GAIN,
        },
        rb.imu_error_sigma()
            .map(|(post, prior)| super::imu_error_verdicts(&post, &prior))
            .unwrap_or_default(),
    ))
}

/// The remedies as lines for the table.
pub fn render(remedies: &[(String, ComputedRemedy)]) -> String {
    let mut s = String::new();
    for (name, r) in remedies {
        let _ = writeln!(s, "  {name:12} {}", r.summary);
    }
    s
}
