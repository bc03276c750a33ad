//! Where a command writes: output paths checked before any work, the report and
//! table, the history and figures (and `odoins plot`).

use super::*;

/// Writes the JSON report (atomically, if asked for) and then the table, with the
/// process's peak memory so far in the report's timings; the exit code follows
/// the health ([`EXIT_DEGRADED`] unless `allow_degraded`).
pub(super) fn emit(
    mut report: crate::report::Report,
    path: Option<&Path>,
    quiet: bool,
    allow_degraded: bool,
    out: &mut dyn Write,
) -> Result<u8, CliError> {
    report.timings.peak_rss_kib = peak_rss_kib();
    if let Some(p) = path {
        io::write_atomic(p, report.to_json().as_bytes())?;
    }
    if !quiet {
        let _ = write!(out, "{}", table::render(&report));
    }
    Ok(
        if report.health.status == crate::health::Status::Ok || allow_degraded {
            EXIT_OK
        } else {
            EXIT_DEGRADED
        },
    )
}

/// Refuses `--history`/`--plots` paths that are inputs or cannot be written, before any work.
pub(super) fn check_history_outputs(
    h: &HistoryArgs,
    plots: Option<&Path>,
    inputs: &[&Path],
) -> Result<(), CliError> {
    check_output_path("history", h.history.as_deref(), inputs)?;
    if let Some(p) = plots
        && p.exists()
        && !p.is_dir()
    {
        return Err(CliError::BadArgument {
            name: "plots",
            value: p.display().to_string(),
            why: "exists and is not a directory",
        });
    }
    Ok(())
}

/// What the EKF keeps: rows every `--history-every-s` if a history or plots are
/// asked for, none otherwise (nothing then grows with the drive).
pub(super) fn history_mode(
    h: &HistoryArgs,
    plots: Option<&Path>,
    rate_hz: f64,
) -> Result<History, CliError> {
    // The interval is checked only when a history is asked for: a log at an odd
    // rate (104.36 Hz) must not fail for an option it did not use.
    Ok(if h.history.is_some() || plots.is_some() {
        History::EverySamples(history::every_samples(h.history_every_s, rate_hz)?)
    } else {
        History::Drop
    })
}

/// Writes the history CSV and the figures a run asked for.
pub(super) fn write_history_and_plots(
    outcome: &pipeline::Outcome,
    truth: Option<&odoins_sim::SimOutput>,
    smoothed: Option<&[odoins_filter::HistoryRow]>,
    h: &HistoryArgs,
    plots: Option<&Path>,
) -> Result<(), CliError> {
    if h.history.is_none() && plots.is_none() {
        return Ok(());
    }
    let mut table =
        HistoryTable::from_rows(&outcome.align.history, &outcome.report.segments, truth);
    if let Some(rows) = smoothed {
        table = table.with_smoothed(rows);
    }
    if let Some(p) = &h.history {
        io::write_atomic(p, table.to_csv().as_bytes())?;
    }
    if let Some(dir) = plots {
        crate::plot::write_figures(dir, &table)?;
    }
    Ok(())
}

pub(super) fn cmd_plot(a: PlotArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let name = a.history.display().to_string();
    let file = |source| HistoryError::File {
        path: name.clone(),
        source,
    };
    let meta = std::fs::metadata(&a.history).map_err(file)?;
    if meta.len() > 1 << 30 {
        return Err(IoError::TooLarge {
            path: name,
            what: format!("{} bytes", meta.len()),
            limit: "1 GiB for a history file".to_owned(),
        }
        .into());
    }
    let text = std::fs::read_to_string(&a.history).map_err(file)?;
    let table = HistoryTable::parse(&text, &name)?;
    if a.out.exists() && !a.out.is_dir() {
        return Err(CliError::BadArgument {
            name: "out",
            value: a.out.display().to_string(),
            why: "exists and is not a directory",
        });
    }
    let written = crate::plot::write_figures(&a.out, &table)?;
    let formats = if written.png.is_empty() {
        "SVG"
    } else {
        "SVG and PNG"
    };
    let _ = writeln!(
        out,
        "wrote {} figures ({formats}) to {}",
        written.svg.len(),
        a.out.display()
    );
    if let Some(why) = &written.png_skipped {
        let _ = writeln!(out, "odoins: note: no PNG written: {why}");
    }
    Ok(())
}

/// Refuses a report path that is one of the inputs or whose directory does not
/// exist, before any work.
pub(super) fn check_report_path(report: Option<&Path>, inputs: &[&Path]) -> Result<(), CliError> {
    check_output_path("report", report, inputs)
}

/// Refuses an output file (`--NAME`) that is one of the inputs, a directory, or
/// in a directory that does not exist, before any work.
pub(super) fn check_output_path(
    name: &'static str,
    path: Option<&Path>,
    inputs: &[&Path],
) -> Result<(), CliError> {
    let Some(r) = path else { return Ok(()) };
    let bad = |why: &'static str| CliError::BadArgument {
        name,
        value: r.display().to_string(),
        why,
    };
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    let rc = canon(r);
    for i in inputs {
        if *i == r || (rc.is_some() && canon(i) == rc) {
            return Err(bad("is one of the input files"));
        }
    }
    let dir = match r.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(bad("its directory does not exist"));
    }
    if r.is_dir() {
        return Err(bad("is a directory"));
    }
    Ok(())
}
