//! The commands on recorded drives: `align` and `observe`.

use super::*;

/// Reads the input files of `align`/`observe` once into a sample store, and the
/// sensors file ([`inputs`], shared with [`crate::api`]).
pub(super) fn read_inputs(a: &InputArgs) -> Result<(StreamedDrive, Settings, String), CliError> {
    let (imu_name, odo_name) = (a.imu.display().to_string(), a.odo.display().to_string());
    let i = a.prepare()?.read(&imu_name, &odo_name)?;
    Ok((i.drive, i.settings, i.source))
}

/// Notes on stderr for the gaps bridged while reading.
pub(super) fn note_events(drive: &StreamedDrive, err: &mut dyn Write) {
    for e in &drive.events {
        let _ = writeln!(err, "odoins: note: {e}");
    }
}

/// The largest 1σ of a given initial heading (deg) the EKF can start from: its
/// error-state linearisation holds for small angles only.
pub const MAX_GIVEN_HEADING_SIGMA_DEG: f64 = 30.0;

pub(super) fn cmd_align(
    a: AlignArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<u8, CliError> {
    if let Some(h) = a.initial_heading_deg.filter(|h| !h.is_finite()) {
        return Err(CliError::BadArgument {
            name: "initial-heading-deg",
            value: h.to_string(),
            why: "must be a finite angle in degrees",
        });
    }
    let sigma = a.initial_heading_sigma_deg;
    if !(sigma.is_finite() && sigma > 0.0 && sigma <= 180.0) {
        return Err(CliError::BadArgument {
            name: "initial-heading-sigma-deg",
            value: sigma.to_string(),
            why: "must be a finite angle in degrees, > 0 and <= 180",
        });
    }
    if a.initial_heading_deg.is_some() && sigma > MAX_GIVEN_HEADING_SIGMA_DEG {
        return Err(CliError::BadArgument {
            name: "initial-heading-sigma-deg",
            value: sigma.to_string(),
            why: "beyond the EKF's small-angle linearisation (at most 30°): a heading known \
                  that poorly is no start; omit --initial-heading-deg to align self-contained",
        });
    }
    check_report_path(a.report.as_deref(), &input_paths(&a.input))?;
    check_history_outputs(&a.history, a.plots.as_deref(), &input_paths(&a.input))?;
    let t0 = std::time::Instant::now();
    let progress = Progress::new(
        a.quiet,
        &pipeline_passes(
            a.initial_heading_deg.is_some() || a.gnss.is_some(),
            a.initial_heading_deg.is_none() && a.gnss.is_none(),
        ),
    );
    progress.stage("scan");
    let result = read_inputs(&a.input).and_then(|(drive, settings, source)| {
        progress.bar.suspend(|| note_events(&drive, err));
        let read_ms = t0.elapsed().as_secs_f64() * 1e3;
        if !settings.imu_errors.is_off() && (a.smooth || a.gnss.is_some()) {
            // Neither the smoother nor the GNSS update carries the consider
            // parameters' cross-covariance (odoins_filter::consider): their σ
            // would be wrong, so refuse rather than report them.
            return Err(CliError::BadArgument {
                name: if a.smooth { "smooth" } else { "gnss" },
                value: "with [imu_errors] in the sensors file".to_owned(),
                why: "the smoother and the GNSS updates do not carry the IMU-error consider \
                      parameters yet; drop one of the two",
            });
        }
        let history = history_mode(&a.history, a.plots.as_deref(), drive.info.rate_hz)?;
        let watched = Watched::new(&drive, &progress);
        let start = match a.initial_heading_deg {
            None => Start::SelfContained,
            Some(h) => pipeline::levelled_start(&watched, h, a.initial_heading_sigma_deg)?,
        };
        let gnss = read_gnss_input(&a, &drive)?;
        let source = match &a.gnss {
            Some(g) => format!("{source} + GNSS {}", g.display()),
            None => source,
        };
        let mut outcome = pipeline::process_aided(
            &watched,
            &settings,
            start,
            history,
            "align",
            &source,
            gnss.as_ref(),
        )?;
        let mut smoothed_rows = None;
        if a.smooth {
            let limit = crate::smooth::MEMORY_LIMIT_BYTES;
            let sm = crate::smooth::smooth_drive(&drive, &outcome, limit)?;
            outcome.report.smoothed = Some(sm.report());
            smoothed_rows = Some(sm.rows);
        }
        inputs::add_input_events(&mut outcome.report, &drive);
        Ok((outcome, read_ms, smoothed_rows))
    });
    progress.finish();
    let result = result.map_err(|e| match e {
        CliError::Pipeline(PipelineError::Filter(
            f @ odoins_filter::FilterError::ImplausibleScaleFactor { .. },
        )) => CliError::Implausible {
            files: format!("{} + {}", a.input.imu.display(), a.input.odo.display()),
            message: f.to_string(),
        },
        other => other,
    });
    let (mut outcome, read_ms, smoothed_rows) = result?;
    outcome.report.timings.read_ms = read_ms;
    outcome.report.timings.total_ms += read_ms;
    write_history_and_plots(
        &outcome,
        None,
        smoothed_rows.as_deref(),
        &a.history,
        a.plots.as_deref(),
    )?;
    emit(
        outcome.report,
        a.report.as_deref(),
        a.quiet,
        a.allow_degraded,
        out,
    )
}

/// The `--gnss` file as the pipeline's input (`None` without one), read with the
/// time column, units and delimiter of the other files and the `[gnss]` σ of
/// the sensors file.
pub(super) fn read_gnss_input(
    a: &AlignArgs,
    drive: &StreamedDrive,
) -> Result<Option<pipeline::GnssInput>, CliError> {
    let Some(path) = &a.gnss else {
        return Ok(None);
    };
    if a.smooth {
        return Err(CliError::BadArgument {
            name: "smooth",
            value: "with --gnss".to_owned(),
            why: "the smoother does not carry the GNSS updates yet; drop one of the two",
        });
    }
    let prepared = a.input.prepare()?;
    let name = path.display().to_string();
    let rows = io::gnss::read_gnss(&name, &prepared.options)?;
    let duration_s = drive.info.samples as f64 / drive.info.rate_hz;
    pipeline::gnss_input(&rows, drive.t0_s, duration_s, &prepared.sensors.gnss)
        .map(Some)
        .ok_or(CliError::BadArgument {
            name: "gnss",
            value: name,
            why: "no GNSS row lies within the drive's time span (the file must use the same \
                  time column and unit as the IMU and odometer files)",
        })
}

pub(super) fn input_paths(a: &InputArgs) -> Vec<&Path> {
    let mut v = vec![a.imu.as_path(), a.odo.as_path()];
    v.extend(a.sensors.as_deref());
    v
}

pub(super) fn cmd_observe(
    a: ObserveArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    check_report_path(a.report.as_deref(), &input_paths(&a.input))?;
    check_history_outputs(&a.history, None, &input_paths(&a.input))?;
    let mut passes = vec!["observe"];
    if a.history.history.is_some() {
        passes.push("history");
    }
    let progress = Progress::new(a.json, &passes);
    let t0 = std::time::Instant::now();
    progress.stage("scan");
    let result = read_inputs(&a.input).and_then(|(drive, settings, source)| {
        let read_ms = t0.elapsed().as_secs_f64() * 1e3;
        // Checked only when a history is asked for (see `history_mode`).
        let every = match &a.history.history {
            Some(_) => history::every_samples(a.history.history_every_s, drive.info.rate_hz)?,
            None => 1,
        };
        let watched = Watched::new(&drive, &progress);
        let t1 = std::time::Instant::now();
        let (obs, noise, settings) = pipeline::observe_resolved(&watched, &settings)?;
        let observe_ms = t1.elapsed().as_secs_f64() * 1e3;
        let signals = match &a.history.history {
            None => None,
            Some(_) => {
                let mut h = history::SignalHistory::new(drive.info.interval.seconds(), every);
                watched.pass(usize::MAX, &mut |s| {
                    h.push(s);
                    Ok(())
                })?;
                Some(h.finish(&obs.segments))
            }
        };
        progress.stage("remedies");
        let report = crate::report::ObserveReport::of_drive(
            &drive,
            &settings,
            &obs,
            noise.clone(),
            source,
            read_ms,
            observe_ms,
        )?;
        Ok((drive, noise, report, signals))
    });
    progress.finish();
    let (drive, noise, report, signals) = result?;
    note_events(&drive, err);
    if let (Some(p), Some(table)) = (&a.history.history, &signals) {
        io::write_atomic(p, table.to_csv().as_bytes())?;
    }
    if let Some(p) = &a.report {
        io::write_atomic(p, report.to_json().as_bytes())?;
    }
    if a.json {
        let _ = writeln!(out, "{}", report.to_json());
    } else {
        let _ = writeln!(out, "{}", crate::measured::summary(&noise));
        let _ = write!(out, "{}", table::render_observe(&report));
    }
    Ok(())
}
