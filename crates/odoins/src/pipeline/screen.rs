//! Pass 1 and the fault screen: the observability analysis with the noise
//! measured at standstill, the screened passes the estimators see, and the
//! pre-calibration windows kept clear of faults.

use super::*;

/// The IMU noise measured in the data, then segment detection and observability
/// analysis with thresholds that follow it (`crate::measured`).
pub fn observe(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
) -> Result<(Observed, crate::measured::NoiseReport), PipelineError> {
    observe_resolved(drive, settings).map(|(o, n, _)| (o, n))
}

/// [`observe`], with the settings the estimators would run with (the noise
/// measured in the data where none was declared, [`crate::measured::resolve`]):
/// what `observe`'s computed remedies ([`crate::plan::remedy`]) bound with.
pub fn observe_resolved(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
) -> Result<(Observed, crate::measured::NoiseReport, Settings), PipelineError> {
    let measured = measure_noise(drive)?;
    let resampled = drive.info().imu_resampled;
    let (resolved, thresholds, used) =
        crate::measured::resolve(settings, &measured.noise, resampled);
    let declared = settings.white_noise_declared.then_some(&settings.noise);
    let noise = crate::measured::NoiseReport::new(&measured.noise, used, declared, resampled);
    Ok((
        observe_screened(drive, &resolved, &thresholds)?.0,
        noise,
        resolved,
    ))
}

/// What the screened observability pass finds besides the analysis.
#[derive(Debug, Clone, Default)]
pub(super) struct Screened {
    /// The fault screen's events.
    pub(super) events: Vec<FaultEvent>,
    /// Events beyond the screen's limit.
    pub(super) events_dropped: u64,
    /// Standstill specific force.
    pub(super) gravity: GravityAccumulator,
}

/// The observability pass over the screened samples, with the screen's events and
/// the standstill gravity sensed on the way.
pub(super) fn observe_screened(
    drive: &dyn DriveSource<PipelineError>,
    settings: &Settings,
    thresholds: &SensorNoise,
) -> Result<(Observed, Screened), PipelineError> {
    let cfg = crate::observe_map::observe_config(settings.location, thresholds);
    let info = drive.info();
    let mut analyser = StreamingAnalyser::new(info.interval, &cfg)?;
    let mut gravity = GravityAccumulator::new(info.interval.seconds());
    let out = screened_pass(drive, &settings.noise, usize::MAX, &mut |s| {
        gravity.push(s);
        analyser.push(s);
        Ok(())
    })?;
    Ok((
        crate::observe_map::map(analyser.finish()?),
        Screened {
            events: out.events,
            events_dropped: out.events_dropped,
            gravity,
        },
    ))
}

/// The IMU noise and the odometer's time offset measured in the raw samples (before the fault screen, whose
/// thresholds depend on the noise; the measurement is median-based, so the
/// faults the screen would catch do not move it).
pub(super) fn measure_noise(
    drive: &dyn DriveSource<PipelineError>,
) -> Result<crate::measured::Measured, PipelineError> {
    let dt = drive.info().interval;
    let mut noise = odoins_observe::noise::NoiseEstimator::new(dt);
    let mut offset = odoins_observe::timing::OffsetEstimator::new(dt);
    drive.pass(usize::MAX, &mut |s| {
        noise.push(s);
        offset.push(s);
        Ok(())
    })?;
    Ok(crate::measured::Measured {
        noise: noise.finish(),
        odo_offset: offset.finish(),
    })
}

/// A pass over the first `take` samples through a fresh [`FaultScreen`]: `f` sees
/// the cleaned samples. The screen delays its output by its look-ahead, so a
/// partial pass reads that much further than `take`; as the screen is
/// deterministic, every pass sees the same cleaned samples, and on clean data
/// the very samples of the drive.
pub fn screened_pass(
    drive: &dyn DriveSource<PipelineError>,
    noise: &SensorNoise,
    take: usize,
    f: &mut dyn FnMut(&Sample) -> Result<(), PipelineError>,
) -> Result<odoins_filter::faults::ScreenOutput, PipelineError> {
    let cfg = FaultScreenConfig::default();
    let dt = drive.info().interval;
    let mut screen = FaultScreen::new(dt, noise, &cfg)?;
    let margin = (cfg.look_ahead_s / dt.seconds()).ceil() as usize + 2 * cfg.spike_half_window + 2;
    let mut sent = 0usize;
    drive.pass(take.saturating_add(margin), &mut |s| {
        if let Some(c) = screen.push(*s)
            && sent < take
        {
            sent += 1;
            f(&c)?;
        }
        Ok(())
    })?;
    let out = screen.finish();
    for s in &out.tail {
        if sent < take {
            sent += 1;
            f(s)?;
        }
    }
    Ok(out)
}

/// Largest odometer speed (m/s) of a standstill sample.
pub const STANDSTILL_SPEED_MPS: f64 = 0.05;
/// Largest angular rate (rad/s) of a standstill sample: far above Earth rate and
/// a laser gyro's noise, below any manoeuvre.
pub const STANDSTILL_RATE_RADPS: f64 = 0.01;
/// Least standstill (s) for the standstill gravity; with less, the mean specific
/// force over the whole drive is used against a wider band.
pub const MIN_STANDSTILL_S: f64 = 1.0;

/// Mean specific-force magnitude over standstill samples (odometer present,
/// |speed| < [`STANDSTILL_SPEED_MPS`], |ω| < [`STANDSTILL_RATE_RADPS`]) and over
/// every sample.
#[derive(Debug, Clone, Default)]
pub(super) struct GravityAccumulator {
    dt_s: f64,
    still_sum: f64,
    still_n: u64,
    all_sum: f64,
    all_n: u64,
}

impl GravityAccumulator {
    fn new(dt_s: f64) -> Self {
        Self {
            dt_s,
            ..Self::default()
        }
    }
    fn push(&mut self, s: &Sample) {
        let f = s.imu().dv_b.norm() / self.dt_s;
        let w = s.imu().dtheta_b.norm() / self.dt_s;
        self.all_sum += f;
        self.all_n += 1;
        if let Some(v) = s.odometer()
            && v.abs() < STANDSTILL_SPEED_MPS
            && w < STANDSTILL_RATE_RADPS
        {
            self.still_sum += f;
            self.still_n += 1;
        }
    }
    /// The mean specific force (m/s²) and whether it is a standstill's.
    pub(super) fn mean(&self) -> Option<(f64, bool)> {
        if self.still_n as f64 * self.dt_s >= MIN_STANDSTILL_S {
            Some((self.still_sum / self.still_n as f64, true))
        } else if self.all_n > 0 {
            Some((self.all_sum / self.all_n as f64, false))
        } else {
            None
        }
    }
}

/// Time (s) kept clear of an odometer fault on either side when the TYPE1
/// windows are cut: the screen dates an odometer fault up to about 0.2 s late.
pub const FAULT_GUARD_S: f64 = 1.0;

/// The TYPE1 windows (`[start, end)` sample indices) clear of every odometer
/// fault event (stuck, dropout, slip; spikes are bridged and harmless to the
/// fit). The pre-calibration pads each window up to
/// [`odoins_filter::pad::MAX_PAD_S`] into the constant-attitude data on either
/// side, stopping only at a neighbouring window, so a window is dropped whole
/// when its padded reach touches a fault; cutting it would pad the pieces
/// straight back into the fault. Only if that leaves no window are the windows
/// cut instead (pieces [`FAULT_GUARD_S`] clear of each fault, shorter ones than
/// the pre-calibration's minimum dropped), so that the run still ends with a
/// verdict (the residual check then tells).
pub(super) fn clear_windows(
    windows: &[(usize, usize)],
    events: &[FaultEvent],
    dt_s: f64,
) -> Vec<(usize, usize)> {
    let span = |guard_s: f64| -> Vec<(usize, usize)> {
        let mut v: Vec<(usize, usize)> = events
            .iter()
            .filter(|e| !matches!(e.kind, FaultKind::GyroSpike | FaultKind::AccelSpike))
            .map(|e| {
                let a = ((e.start_s - guard_s) / dt_s).floor().max(0.0) as usize;
                let b = ((e.end_s + guard_s) / dt_s).ceil().max(0.0) as usize + 1;
                (a, b)
            })
            .collect();
        v.sort_unstable();
        v
    };
    let reach = span(odoins_filter::pad::MAX_PAD_S);
    let kept: Vec<(usize, usize)> = windows
        .iter()
        .copied()
        .filter(|&(s, e)| reach.iter().all(|&(a, b)| b <= s || a >= e))
        .collect();
    if !kept.is_empty() || windows.is_empty() {
        return kept;
    }
    let cuts = span(FAULT_GUARD_S);
    let mut out = Vec::with_capacity(windows.len());
    for &(start, end) in windows {
        let mut s = start;
        for &(a, b) in &cuts {
            if b <= s || a >= end {
                continue;
            }
            if a > s {
                out.push((s, a));
            }
            s = s.max(b);
        }
        if s < end {
            out.push((s, end));
        }
    }
    out.retain(|&(a, b)| b - a >= MIN_WINDOW_SAMPLES);
    out
}
