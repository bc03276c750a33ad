//! The whole job: simulate (or read) → detect segments and judge observability →
//! analytic pre-calibration → coarse alignment → EKF, and the report.
//!
//! The estimators see only a [`DriveSource`] (IMU increments and odometer speeds on one
//! grid, read in passes) and [`Settings`] (location, sensor noise, priors): the same
//! code path serves `run` (a simulated [`Drive`] in memory) and `align` (a
//! [`StreamedDrive`] read from its files), which is what makes `simulate` → `align`
//! reproduce `run` bit for bit. Truth enters only [`Report::truth`] and
//! [`Report::errors`], after the estimate is final.
//!
//! # Passes
//! Each estimator streams, so a recorded drive is never held in memory: pass 1, the
//! observability analysis (its TYPE1 segments are the pre-calibration's windows);
//! pass 2, the analytic pre-calibration (eqs. 31–33); pass 3 (self-contained start
//! only), the inertial-frame coarse alignment (eqs. 26–29) over at most the first
//! [`odoins_filter::COARSE_WINDOW_S`], which needs `k` and the mounting angles; pass 4,
//! the EKF (eqs. 8–11, 34) from t = 0. A file-backed drive
//! re-reads its files for each pass (a few tens of ms per pass for 600 s at 100 Hz)
//! in exchange for memory that does not grow with the drive.

use std::time::Instant;

use odoins_attitude::NavAttitude;
use odoins_filter::faults::{
    FaultEvent, FaultKind, FaultScreen, FaultScreenConfig, FaultScreenError,
};
use odoins_filter::precal::MIN_WINDOW_SAMPLES;
use odoins_filter::{
    AlignConfig, AlignResult, FilterError, LEVELLING_WINDOW_S, Sample, SensorNoise,
};
use odoins_observe::StreamingAnalyser;
use odoins_sim::{AlignmentMode, Scenario, SimError, SimOutput};
use odoins_strapdown::ImuIncrement;

use crate::io::{Drive, IoError};
pub use crate::io::{DriveInfo, DriveSource, StreamedDrive};
pub use crate::observe_map::Observed;
use crate::report::{Event, InputInfo, Report, Timings, truth_of};
pub use crate::settings::{DEFAULT_NOISE, NHC_SIGMA_MPS, Settings, Start, sensors_for_scenario};

mod gnss;
mod screen;
mod sim;

pub use gnss::{GNSS_HORIZONTAL_WINDOW_S, GNSS_VERTICAL_WINDOW_S, GnssInput, gnss_input};
use screen::*;
pub use screen::{
    FAULT_GUARD_S, MIN_STANDSTILL_S, STANDSTILL_RATE_RADPS, STANDSTILL_SPEED_MPS, observe,
    observe_resolved, screened_pass,
};
pub use sim::{
    drive_from_sim, gnss_for_sim, gnss_rows_from_sim, run_scenario, sim_source, start_for,
};

/// A failure of the pipeline (not of the input files).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The scenario is invalid or could not be simulated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The observability analysis failed.
    #[error("observability analysis: {0}")]
    Observe(#[from] odoins_observe::ObserveError),
    /// The alignment failed (e.g. no TYPE1 window for the pre-calibration).
    #[error("alignment: {0}")]
    Filter(#[from] FilterError),
    /// The levelling window of a given-heading start is unusable.
    #[error("cannot level from the first {seconds} s: {reason}")]
    Levelling {
        /// Window length (s).
        seconds: f64,
        /// Why.
        reason: &'static str,
    },
    /// Perturbed-truth start asked for on recorded data.
    #[error("alignment mode `perturbed_truth` needs the truth; recorded data has none")]
    NeedsTruth,
    /// A file-backed drive could not be read again in a later pass.
    #[error(transparent)]
    Input(#[from] IoError),
    /// A sample of the drive is not finite.
    #[error("input sample: {0}")]
    Sample(#[from] odoins_odometer::OdometerError),
    /// The fault screen's configuration is invalid.
    #[error(transparent)]
    Screen(#[from] FaultScreenError),
    /// The drive cannot give the asked-for estimate: what is missing and what
    /// would fix it ([`crate::explain`]).
    #[error("not observable: {0}")]
    NotObservable(String),
    /// A combination of options the pipeline cannot honour honestly.
    #[error("unsupported: {0}")]
    Unsupported(String),
}

/// The pre-calibration, coarse alignment (self-contained start) and EKF passes
/// ([`odoins_filter::align_in_passes`], the batch `align`'s own code path), each
/// through its own fault screen.
fn estimate(
    drive: &dyn DriveSource<PipelineError>,
    cfg: &AlignConfig,
    noise: &SensorNoise,
    windows: &[(usize, usize)],
    aiding: odoins_filter::Aiding,
) -> Result<AlignResult, PipelineError> {
    odoins_filter::align_in_passes_aided(
        drive.info().interval,
        cfg,
        windows,
        aiding,
        |take, sink| screened_pass(drive, noise, take, &mut |s| Ok(sink(s)?)).map(|_| ()),
    )
}

/// Everything one pipeline pass produces.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The report.
    pub report: Report,
    /// The filter's full result (histories for the figures).
    pub align: AlignResult,
    /// The observability analysis.
    pub observed: Observed,
    /// The settings the estimators used: the caller's, with the noise measured
    /// in the data where none was declared ([`crate::measured::resolve`]).
    pub settings: Settings,
    /// The filter configuration the EKF ran with (from `settings`, the start
    /// and the history interval): what a re-run of the same filter needs
    /// ([`crate::smooth::smooth_drive`]).
    pub config: AlignConfig,
}

/// Whether the EKF keeps its 1 Hz history (for the figures); without it nothing the
/// alignment holds grows with the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    /// Keep one row per second in [`AlignResult::history`].
    Keep,
    /// Keep one row every this many samples (`--history-every-s`; 0: none).
    EverySamples(usize),
    /// Keep none.
    Drop,
}

/// Runs observe → pre-calibrate → coarse → EKF on a drive, in passes (see the module
/// doc). `source` and `command` only label the report.
pub fn process(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    start: Start,
    history: History,
    command: &str,
    source: &str,
) -> Result<Outcome, PipelineError> {
    process_aided(drive, settings, start, history, command, source, None)
}

/// The bound `2 Ω cos L` (rad/s) on how far an arbitrary start heading
/// resolves the horizontal Earth rate from where it is (a heading 180° off).
fn azimuth_misprojection_radps(location: &odoins_strapdown::Geodetic) -> f64 {
    2.0 * odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * location.lat_rad.cos().abs()
}

/// 1σ (rad) of the heading the EKF carries when it is not observable: the
/// start heading is arbitrary (0°, north) and held as a consider state for the
/// whole drive, so this σ only keeps the error model's small-angle
/// linearisation in its range; the report gives no heading σ.
pub const UNOBSERVABLE_HEADING_SIGMA_RAD: f64 = 10.0 * core::f64::consts::PI / 180.0;
/// Prior 1σ of `k` when the EKF starts from the nominal odometer (no TYPE1
/// stretch): a tyre within a few per cent of its nominal size.
pub const NOMINAL_K_SIGMA: f64 = 0.03;
/// Prior 1σ of αx, αz (rad) then: a mounting within 5° (the linearisation
/// holds there; issue 13 measured 3.8° on comma2k19).
pub const NOMINAL_ALPHA_SIGMA_RAD: f64 = 5.0 * core::f64::consts::PI / 180.0;
/// 1σ (rad) added in quadrature to a GNSS course to start the IMU heading
/// from it: the IMU's forward axis is not the vehicle's course (mounting αz,
/// a few degrees of crab).
pub const COURSE_TO_HEADING_SIGMA_RAD: f64 = 3.0 * core::f64::consts::PI / 180.0;

/// [`process`] with optional GNSS aiding, and what a MEMS gyro needs: when it
/// cannot gyrocompass ([`crate::measured::gyrocompass_refusal`]) and no heading
/// is given, the start is levelled with an arbitrary heading held as a
/// consider state ([`UNOBSERVABLE_HEADING_SIGMA_RAD`]) and the heading is
/// reported unobservable; with GNSS and no heading given the heading starts
/// from the first course over ground. Without a TYPE1 window (and either of
/// those cases) the EKF starts from the nominal odometer
/// ([`odoins_filter::Aiding::nominal_without_windows`]).
pub fn process_aided(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    start: Start,
    history: History,
    command: &str,
    source: &str,
    gnss: Option<&GnssInput>,
) -> Result<Outcome, PipelineError> {
    let mut given = *settings;
    if let Some(g) = gnss {
        given.location = g.location;
    }
    let settings = &given;
    let info = drive.info();
    let t0 = Instant::now();
    let measured = measure_noise(drive)?;
    let (resolved, thresholds, noise_use) =
        crate::measured::resolve(settings, &measured.noise, info.imu_resampled);
    let declared = settings.white_noise_declared.then_some(&settings.noise);
    let noise_report =
        crate::measured::NoiseReport::new(&measured.noise, noise_use, declared, info.imu_resampled);
    let mut resolved = resolved;
    let dt_s = info.interval.seconds();
    // A significant measured latency is removed from every later pass
    // (`crate::latency`); a well-timed drive is read exactly as before.
    let compensation = measured
        .odo_offset
        .filter(|_| settings.compensate_odo_offset)
        .and_then(|o| crate::latency::significant(&o, dt_s).map(|tau| (tau, o)));
    let shifted = compensation.map(|(tau, _)| crate::latency::ShiftedOdometer::new(drive, tau));
    let drive: &dyn DriveSource<PipelineError> = match &shifted {
        Some(s) => s,
        None => drive,
    };
    let odo_offset_applied = match compensation {
        Some((tau, o)) => {
            let added = crate::latency::added_speed_sigma_mps(&o);
            resolved.noise.odo_speed_sigma_mps = resolved.noise.odo_speed_sigma_mps.hypot(added);
            Some(crate::latency::OdoOffsetApplied {
                applied_s: tau,
                sigma_s: o.sigma_s,
                odo_speed_sigma_added_mps: added,
                residual: crate::latency::remeasure(drive)?,
            })
        }
        None => None,
    };
    // The timing check judges what the estimators saw: the shifted stream's.
    let odo_offset_judged = match &odo_offset_applied {
        Some(a) => a.residual,
        None => measured.odo_offset,
    };
    // The fixes' timing against the odometer the filter will see
    // (`crate::gnss_timing`): a significant offset is removed.
    let gnss_timed = match gnss {
        Some(g) => Some(crate::gnss_timing::judge(drive, &resolved.noise, g)?),
        None => None,
    };
    let gnss = gnss_timed.as_ref().map(|t| &t.input);
    let duration_s = info.samples as f64 * dt_s;
    let cannot_gyrocompass = crate::measured::gyrocompass_refusal(
        &resolved.noise,
        resolved.location.lat_rad,
        duration_s,
    );
    let mut heading_unobservable = None;
    let start = match (
        start,
        gnss.and_then(|g| g.first_course),
        &cannot_gyrocompass,
    ) {
        (Start::SelfContained, Some((_, course, sigma)), _) => levelled_start(
            drive,
            course.to_degrees(),
            sigma.hypot(COURSE_TO_HEADING_SIGMA_RAD).to_degrees(),
        )?,
        (Start::SelfContained, None, Some(why)) => {
            heading_unobservable = Some(why.clone());
            // The start heading is arbitrary, so Earth rate is projected onto
            // the wrong horizontal axes by up to 2 Ω cos L: a constant error the
            // gyro bias states must be free to absorb.
            let misprojection = azimuth_misprojection_radps(&resolved.location);
            resolved.noise.gyro_bias_sigma_radps =
                resolved.noise.gyro_bias_sigma_radps.hypot(misprojection);
            levelled_start(drive, 0.0, UNOBSERVABLE_HEADING_SIGMA_RAD.to_degrees())?
        }
        (s, _, _) => s,
    };
    let settings = &resolved;
    let (observed, screened) = observe_screened(drive, settings, &thresholds)?;
    let t1 = Instant::now();
    let mut cfg = settings.align_config(start);
    cfg.odo_speed_noise = info.odo_speed_noise;
    cfg.odometer.k_sigma = NOMINAL_K_SIGMA;
    cfg.odometer.alpha_sigma_rad = NOMINAL_ALPHA_SIGMA_RAD;
    if heading_unobservable.is_some() {
        // The arbitrary start heading resolves the horizontal Earth rate along
        // the wrong axes by up to this much: the filter's noise for it
        // (`odoins_filter::fine::azimuth_misprojection_noise`).
        cfg.azimuth_misprojection_radps = azimuth_misprojection_radps(&settings.location);
    }
    if heading_unobservable.is_some()
        && let odoins_filter::StartMode::GivenAttitude { heading_hold_s, .. } = &mut cfg.start
    {
        // Held for the whole drive: no update may move the heading.
        *heading_hold_s = duration_s + 1.0;
    }
    match history {
        History::Keep => {}
        History::EverySamples(n) => cfg.history_every_samples = n,
        History::Drop => cfg.history_every_samples = 0,
    }
    let windows = clear_windows(&observed.type1_windows, &screened.events, dt_s);
    let aiding = odoins_filter::Aiding {
        gnss: match gnss {
            Some(g) if !g.fixes.is_empty() => Some(odoins_filter::GnssAiding::new(
                g.fixes.clone(),
                g.lever_arm_b_m,
            )?),
            _ => None,
        },
        nominal_without_windows: cannot_gyrocompass.is_some() || gnss.is_some(),
    };
    let gnss_aided = aiding.gnss.is_some();
    let nominal = windows.is_empty() && aiding.nominal_without_windows;
    let align = match estimate(drive, &cfg, &settings.noise, &windows, aiding) {
        Err(PipelineError::Filter(FilterError::NoCalibrationWindows { .. })) => {
            return Err(PipelineError::NotObservable(
                crate::explain::no_calibration_window(
                    &observed.analysis,
                    info.samples as f64 * dt_s,
                    MIN_WINDOW_SAMPLES as f64 * dt_s,
                ),
            ));
        }
        other => other?,
    };
    let t2 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let input = InputInfo {
        source: source.to_owned(),
        rate_hz: info.rate_hz,
        samples: info.samples,
        duration_s: info.samples as f64 / info.rate_hz,
        imu_resampled: info.imu_resampled,
        odo_resampled: info.odo_resampled,
        noise_estimated: Some(noise_report.clone()),
        odo_offset_estimated: measured.odo_offset,
        odo_offset_applied,
        gnss_offset_estimated: gnss_timed.as_ref().and_then(|t| t.estimated),
        gnss_offset_applied_s: gnss_timed.as_ref().and_then(|t| t.applied_s),
        start_mode: match start {
            Start::SelfContained => "self_contained".to_owned(),
            Start::Given { .. } => "given_attitude".to_owned(),
        },
    };
    let timings = Timings {
        observe_ms: ms(t0, t1),
        align_ms: ms(t1, t2),
        total_ms: ms(t0, t2),
        ..Timings::default()
    };
    let health = crate::health::assess(&crate::health::HealthInputs {
        sensors_file_given: settings.sensors_file_given,
        noise_ratio: noise_report.declared_ratio.map(|[g, a]| g.max(a)),
        // Less the half sample every interval-mean speed reads late, as the
        // automatic shift judges it (`latency::significant`).
        odo_offset: odo_offset_judged.map(|o| (o.offset_s - 0.5 * dt_s, o.sigma_s)),
        monitor: &align.monitor,
        update_interval_s: cfg.update_every_samples as f64 * dt_s,
        recoveries: (
            align.stats.recoveries,
            align.recoveries.first().map(|r| r.t_s),
        ),
        precal_residual: Some((
            align.precal.rms_residual_mps,
            expected_precal_residual_mps(&settings.noise),
        )),
        k: align.estimate.odometer.k,
        alpha_x_rad: align.estimate.odometer.mounting.alpha_x_rad,
        alpha_z_rad: align.estimate.odometer.mounting.alpha_z_rad,
        pitch_roll_rad: (
            align.estimate.attitude.pitch_rad,
            align.estimate.attitude.roll_rad,
        ),
        gyro_bias_radps: align.estimate.gyro_bias_b.to_array(),
        gyro_bias_prior_sigma_radps: settings.noise.gyro_bias_sigma_radps,
        accel_bias_mps2: align.estimate.accel_bias_b.to_array(),
        accel_bias_prior_sigma_mps2: settings.noise.accel_bias_sigma_mps2,
        standstill_gravity: screened.gravity.mean().map(|(f, still)| {
            (
                f,
                odoins_strapdown::earth::normal_gravity_mps2(&settings.location),
                still,
            )
        }),
        heading_unobservable: heading_unobservable.as_deref(),
        calibration_without_type1: nominal && !gnss_aided,
        imu_errors_declared: !settings.imu_errors.is_off(),
        level_sigma_rad: {
            let sigma = align.sigma();
            let (e, n) = (
                sigma[odoins_filter::ekf::idx::ATT.start],
                sigma[odoins_filter::ekf::idx::ATT.start + 1],
            );
            Some(e.max(n))
        },
        gnss: align.gnss,
        gnss_timing_residual_s: gnss_timed
            .as_ref()
            .map(crate::gnss_timing::TimedGnss::residual_s),
    });
    let mut report = Report::assemble(
        command,
        input,
        &align,
        observed.segments.clone(),
        observed.observability.clone(),
        timings,
        health,
    );
    report.events = screened.events.iter().map(Event::from_fault).collect();
    report
        .events
        .extend(align.recoveries.iter().map(recovery_event));
    if let Some(g) = gnss {
        report.events.extend(g.stale.iter().map(|run| {
            Event {
                kind: "gnss_stale".to_owned(),
                start_s: run.t_s.0,
                end_s: run.t_s.1,
                magnitude: Some(run.distance_m),
                threshold: Some(crate::io::gnss::STALE_MIN_DISTANCE_M),
                samples: Some((run.end - run.first) as u64),
                action: "fixes left out: one position repeated while the fixes' speeds add up to \
                     that many metres (a receiver repeating its last solution)"
                    .to_owned(),
            }
        }));
    }
    report.events_dropped = screened.events_dropped;
    report.gnss = align.gnss;
    if let Some(why) = &heading_unobservable {
        // The filter's heading is the arbitrary start's: no σ, and the verdict says so.
        report.estimates.attitude_deg.sigma_heading = None;
        // The horizontal gyro bias states hold the bias plus the Earth rate
        // the arbitrary heading resolves along the wrong axes
        // (`odoins_filter::fine::azimuth_misprojection_noise`): the data fix
        // the sum, not the bias. For a true heading ψ₀ uniform on the circle
        // that misprojection, Ω cos L (sin ψ₀, cos ψ₀ − 1) in the start's
        // frame, has mean square (Ω cos L)² × ½ across and × 3/2 along the
        // start's north (its mean, −Ω cos L north, included): no horizontal
        // axis gets more than 3/2, so that is what each σ takes on
        // (measured: with start headings drawn, the reported y bias read
        // mean NEES 1.60 with (Ω cos L)², the x one 0.41).
        let unseparated_deg_per_h = (0.5 * azimuth_misprojection_radps(&settings.location))
            .to_degrees()
            * 3600.0
            * 1.5f64.sqrt();
        let g = &mut report.estimates.gyro_bias_deg_per_h;
        for s in [&mut g.sigma_x, &mut g.sigma_y] {
            *s = s.map(|v| v.hypot(unseparated_deg_per_h));
        }
        report.observability.insert(
            odoins_odometer::State::PhiU.name().to_owned(),
            crate::report::Verdict {
                verdict: "unobservable".to_owned(),
                reason: format!(
                    "{why}; no --initial-heading-deg and no --gnss, so the run started from an \
                     arbitrary heading (0°) held fixed (a consider state): the reported heading \
                     is that reference, not an estimate"
                ),
                remedy: None,
            },
        );
    }
    Ok(Outcome {
        report,
        align,
        observed,
        settings: *settings,
        config: cfg,
    })
}

/// A filter recovery ([`odoins_filter::Recovery`]) as a report event.
fn recovery_event(r: &odoins_filter::Recovery) -> Event {
    Event {
        kind: "filter_recovery".to_owned(),
        start_s: r.t_s,
        end_s: r.t_s,
        magnitude: Some(r.nis_before),
        threshold: None,
        samples: Some(r.rejected_run as u64),
        action: format!(
            "after {} rejected updates the attitude and velocity variances were inflated {}× \
             ({}); magnitude: the NIS before",
            r.rejected_run,
            r.inflation,
            if r.applied {
                "the update then passed the gate"
            } else {
                "not enough: the update stayed rejected"
            }
        ),
    }
}

/// The pre-calibration's RMS residual (m/s) a fit consistent with the configured
/// odometer noise reaches: the odometer σ itself. The residual of a window fit
/// is of speeds averaged over sub-intervals, so it sits below σ: the clean
/// default drive (σ 0.01 m/s) gives 0.0059 m/s, a ratio of 0.59 against the
/// check's limit of [`crate::health::MAX_PRECAL_RESIDUAL_RATIO`].
pub fn expected_precal_residual_mps(noise: &SensorNoise) -> f64 {
    noise.odo_speed_sigma_mps
}

/// A start from a known heading (deg, clockwise from north; e.g. a GNSS course) with
/// pitch and roll levelled from the first [`LEVELLING_WINDOW_S`] of the drive
/// ([`odoins_filter::levelled_attitude`]). Level 1σ 1°; the heading σ is the caller's.
pub fn levelled_start(
    drive: &dyn DriveSource<PipelineError>,
    heading_deg: f64,
    heading_sigma_deg: f64,
) -> Result<Start, PipelineError> {
    let info = drive.info();
    let n = ((LEVELLING_WINDOW_S * info.rate_hz).round() as usize).min(info.samples);
    let bad = |reason| PipelineError::Levelling {
        seconds: LEVELLING_WINDOW_S,
        reason,
    };
    if n < 2
        || !(heading_deg.is_finite() && heading_sigma_deg.is_finite() && heading_sigma_deg > 0.0)
    {
        return Err(bad("too few samples or a non-finite heading"));
    }
    let mut window = Vec::with_capacity(n);
    drive.pass(n, &mut |s| {
        window.push(*s);
        Ok(())
    })?;
    let attitude =
        odoins_filter::levelled_attitude(&window, info.interval, heading_deg.to_radians())
            .map_err(|e| match e {
                FilterError::Levelling { reason } => bad(reason),
                other => other.into(),
            })?;
    Ok(Start::Given {
        c_b_n: attitude.to_dcm(),
        sigma_level_rad: 1f64.to_radians(),
        sigma_heading_rad: heading_sigma_deg.to_radians(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::Vec3;
    use odoins_attitude::frame::N;

    /// Positions only, 10 Hz, a car at 12 m/s heading 30° east of north that
    /// crosses the antimeridian: one velocity per 2 s window, equal to the
    /// car's to the fix positions' rounding; the first course is 30°.
    #[test]
    fn positions_only_give_velocities_across_the_antimeridian() {
        let lat: f64 = 0.6;
        let (v_e, v_n) = (
            12.0 * 30f64.to_radians().sin(),
            12.0 * 30f64.to_radians().cos(),
        );
        let rn = odoins_strapdown::earth::meridian_radius_m(lat);
        let re = odoins_strapdown::earth::transverse_radius_m(lat);
        let rows: Vec<crate::io::gnss::GnssRow> = (0..101)
            .map(|i| {
                let t = f64::from(i) / 10.0;
                let lon = core::f64::consts::PI - 0.5e-5 + v_e * t / (re * lat.cos());
                crate::io::gnss::GnssRow {
                    t_s: t,
                    lat_rad: lat + v_n * t / rn,
                    // Wrapped into (−π, π] as a receiver writes it.
                    lon_rad: (lon + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                        - core::f64::consts::PI,
                    height_m: 0.0,
                    speed_course: None,
                    sigma_speed_course: (None, None),
                }
            })
            .collect();
        assert!(rows[0].lon_rad > 3.0 && rows[100].lon_rad < -3.0, "crosses");
        let g = gnss_input(&rows, 0.0, 10.0, &crate::io::GnssToml::default()).expect("fixes");
        let horizontal: Vec<_> = g.fixes.iter().filter(|f| f.v_u_mps.is_none()).collect();
        assert_eq!(horizontal.len(), 5);
        for f in &horizontal {
            // The rows keep cos L of the start while the latitude moves by
            // 1.6e-5 rad: 1e-5 m/s of East velocity.
            assert!((f.v_en_mps[0] - v_e).abs() < 1e-4, "{:?}", f.v_en_mps);
            assert!((f.v_en_mps[1] - v_n).abs() < 1e-3, "{:?}", f.v_en_mps);
            let var = crate::io::DEFAULT_GNSS_POSITION_VELOCITY_SIGMA_MPS.powi(2);
            assert_eq!(f.cov_en_m2ps2, [[var, 0.0], [0.0, var]]);
        }
        assert!((horizontal[0].t_s - 1.0).abs() < 1e-9);
        let (_, course, _) = g.first_course.expect("a course");
        assert!(
            (course.to_degrees() - 30.0).abs() < 1e-3,
            "{}",
            course.to_degrees()
        );
    }

    /// 10 Hz fixes with a 1 s correlation time: each horizontal fix's along-
    /// and cross-track variance is 10× the declared one; with τ = 0 (or fixes
    /// slower than τ) it is the declared one.
    #[test]
    fn correlated_gnss_fixes_are_inflated_to_one_per_correlation_time() {
        let rows: Vec<crate::io::gnss::GnssRow> = (0..50)
            .map(|i| crate::io::gnss::GnssRow {
                t_s: 100.0 + 0.1 * f64::from(i),
                // 1 m north per fix (a repeated position at 10 m/s would be
                // left out as a frozen receiver's).
                lat_rad: 0.6 + 1.57e-7 * f64::from(i),
                lon_rad: 2.0,
                height_m: 10.0,
                // Due north: East is cross-track, North along-track.
                speed_course: Some((10.0, 0.0)),
                sigma_speed_course: (None, None),
            })
            .collect();
        let cov = |tau: Option<f64>, every: usize| {
            let toml = crate::io::GnssToml {
                speed_sigma_mps: Some(0.1),
                course_sigma_deg: Some(1.0),
                correlation_time_s: tau,
                ..crate::io::GnssToml::default()
            };
            let rows: Vec<_> = rows.iter().step_by(every).cloned().collect();
            let g = gnss_input(&rows, 100.0, 10.0, &toml).expect("fixes inside the drive");
            let fix = g
                .fixes
                .iter()
                .find(|f| f.v_u_mps.is_none())
                .expect("horizontal");
            fix.cov_en_m2ps2
        };
        let declared = [(10.0 * 1f64.to_radians()).powi(2), 0.1f64.powi(2)];
        for (tau, every, factor) in [
            (None, 1, 10.0),
            (Some(1.0), 1, 10.0),
            (Some(0.0), 1, 1.0),
            (Some(1.0), 10, 1.0),
            (Some(0.5), 1, 5.0),
        ] {
            let c = cov(tau, every);
            for (axis, want) in [(0, declared[0]), (1, declared[1])] {
                let got = c[axis][axis];
                assert!(
                    (got / (factor * want) - 1.0).abs() < 1e-9,
                    "τ {tau:?}, every {every}: axis {axis} {got} vs {factor}×{want}"
                );
            }
        }
    }

    fn event(kind: FaultKind, start_s: f64, end_s: f64) -> FaultEvent {
        FaultEvent {
            kind,
            start_s,
            end_s,
            magnitude: 1.0,
            threshold: 0.3,
            detected_s: start_s,
            samples: 1,
        }
    }

    #[test]
    fn windows_near_an_odometer_fault_are_dropped_and_spikes_ignored() {
        // 100 Hz: windows 90–110 s and 570–590 s.
        let w = [(9_000, 11_000), (57_000, 59_000)];
        let stuck = event(FaultKind::OdometerStuck, 100.0, 103.0);
        assert_eq!(
            clear_windows(&w, std::slice::from_ref(&stuck), 0.01),
            vec![w[1]]
        );
        // 30 s of padding reaches a window 20 s away, so it goes too.
        let near = event(FaultKind::WheelSlip, 130.0, 131.0);
        assert_eq!(clear_windows(&w, &[near], 0.01), vec![w[1]]);
        let spike = event(FaultKind::GyroSpike, 100.0, 100.0);
        assert_eq!(clear_windows(&w, &[spike], 0.01), w.to_vec());
        // Every window touched: cut 1 s clear of the fault instead.
        let late = event(FaultKind::OdometerDropout, 580.0, 581.0);
        assert_eq!(
            clear_windows(&w, &[stuck, late], 0.01),
            vec![
                (9_000, 9_900),
                (10_401, 11_000),
                (57_000, 57_900),
                (58_201, 59_000)
            ]
        );
    }

    #[test]
    fn levelled_start_levels_a_still_drive_with_the_given_heading() {
        let att = NavAttitude {
            pitch_rad: 0.03,
            roll_rad: -0.02,
            heading_rad: 1.0,
        };
        let c_n_b = att.to_dcm().transpose();
        // At rest f^b = C_n^b (0, 0, g): the accelerometer reads "up".
        let f_b = c_n_b * Vec3::<N>::new(0.0, 0.0, 9.8);
        let inc = ImuIncrement {
            dtheta_b: Vec3::zeros(),
            dv_b: f_b * 0.01,
        };
        let drive = Drive {
            rate_hz: 100.0,
            t0_s: 0.0,
            imu: vec![inc; 300],
            odo_speed_mps: vec![0.0; 300],
            imu_resampled: false,
            odo_resampled: false,
            odo_speed_noise: odoins_filter::SpeedNoise::White,
        };
        let Start::Given { c_b_n, .. } = levelled_start(&drive, 57.0, 2.0).expect("levels") else {
            panic!("a given-attitude start");
        };
        let got = NavAttitude::from_dcm(&c_b_n);
        assert!((got.pitch_rad - att.pitch_rad).abs() < 1e-12, "{got:?}");
        assert!((got.roll_rad - att.roll_rad).abs() < 1e-12, "{got:?}");
        assert!((got.heading_rad - 57f64.to_radians()).abs() < 1e-12);
        assert!(levelled_start(&drive, f64::NAN, 2.0).is_err());
    }
}
