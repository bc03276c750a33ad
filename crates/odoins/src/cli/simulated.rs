//! The commands on simulated drives: `run`, `simulate` and `montecarlo`.

use super::*;

pub(super) fn cmd_run(a: RunArgs, out: &mut dyn Write) -> Result<u8, CliError> {
    let inputs: Vec<&Path> = a.config.as_deref().into_iter().collect();
    check_report_path(a.report.as_deref(), &inputs)?;
    check_history_outputs(&a.history, a.plots.as_deref(), &inputs)?;
    let sc = load_scenario(a.config.as_deref())?;
    let history = history_mode(&a.history, a.plots.as_deref(), sc.rate_hz)?;
    let self_contained = matches!(sc.alignment.mode, odoins_sim::AlignmentMode::SelfContained);
    let progress = Progress::new(a.quiet, &pipeline_passes(false, self_contained));
    progress.stage("simulate");
    let result = run_watched(&sc, a.seed, history, &progress);
    progress.finish();
    let (outcome, sim) = result?;
    write_history_and_plots(&outcome, Some(&sim), None, &a.history, a.plots.as_deref())?;
    emit(
        outcome.report,
        a.report.as_deref(),
        a.quiet,
        a.allow_degraded,
        out,
    )
}

/// [`pipeline::run_scenario`]'s steps (simulate, process, then the truth and
/// errors), with the drive seen through the progress bar and the history kept
/// as asked. `tests/it/history.rs` checks that the report equals `run_scenario`'s.
pub(super) fn run_watched(
    sc: &Scenario,
    seed: u64,
    history: History,
    progress: &Progress,
) -> Result<(pipeline::Outcome, odoins_sim::SimOutput), CliError> {
    let t0 = std::time::Instant::now();
    let sim = odoins_sim::simulate(sc, seed).map_err(PipelineError::from)?;
    let sim_ms = t0.elapsed().as_secs_f64() * 1e3;
    let drive = pipeline::drive_from_sim(&sim);
    let settings = Settings::from_sensors(&pipeline::sensors_for_scenario(sc));
    let gnss = pipeline::gnss_for_sim(sc, &sim);
    let mut outcome = pipeline::process_aided(
        &Watched::new(&drive, progress),
        &settings,
        pipeline::start_for(sc, &sim),
        history,
        "run",
        &pipeline::sim_source(sc, seed),
        gnss.as_ref(),
    )?;
    let truth = crate::report::truth_of(&sim);
    outcome.report.errors = Some(outcome.report.estimates.minus(&truth));
    outcome.report.truth = Some(truth);
    outcome.report.timings.simulate_ms = sim_ms;
    outcome.report.timings.total_ms += sim_ms;
    Ok((outcome, sim))
}

pub(super) fn cmd_simulate(a: SimulateArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let sc = load_scenario(a.config.as_deref())?;
    let bar = spinner(a.quiet, "simulating and writing");
    let result = odoins_sim::simulate(&sc, a.seed)
        .map_err(|e| CliError::from(PipelineError::from(e)))
        .and_then(|sim| {
            write_simulation(&a.out, &sc, &sim)
                .map(|()| sim)
                .map_err(CliError::from)
        });
    bar.finish_and_clear();
    let sim = result?;
    if !a.quiet {
        let _ = writeln!(
            out,
            "wrote {} IMU and odometer samples ({} Hz, seed {}) to {}",
            sim.imu.len(),
            sim.rate_hz,
            a.seed,
            a.out.display()
        );
    }
    Ok(())
}

/// Writes a simulation's files into `dir` (each atomically).
pub fn write_simulation(
    dir: &Path,
    sc: &Scenario,
    sim: &odoins_sim::SimOutput,
) -> Result<(), IoError> {
    let name = |f: &str| dir.join(f);
    std::fs::create_dir_all(dir).map_err(|source| IoError::File {
        path: dir.display().to_string(),
        source,
    })?;
    let drive = pipeline::drive_from_sim(sim);
    let mut buf = Vec::with_capacity(sim.imu.len() * 140);
    io::write_imu(
        &mut buf,
        "imu.csv",
        sim.imu.iter().map(|s| s.t_s),
        &drive.imu,
    )?;
    io::write_atomic(&name("imu.csv"), &buf)?;
    buf.clear();
    io::write_odo(
        &mut buf,
        "odo.csv",
        sim.odo.iter().map(|o| (o.t_s, o.speed_mps, o.dist_m)),
    )?;
    io::write_atomic(&name("odo.csv"), &buf)?;
    buf.clear();
    io::write_truth(
        &mut buf,
        "truth.csv",
        sim.truth.iter().map(|t| TruthRow {
            t_s: t.t_s,
            lat_deg: t.pos.lat_rad.to_degrees(),
            lon_deg: t.pos.lon_rad.to_degrees(),
            height_m: t.pos.height_m,
            v_enu_mps: t.v_n.to_array(),
            pitch_deg: t.attitude.pitch_rad.to_degrees(),
            roll_deg: t.attitude.roll_rad.to_degrees(),
            heading_deg: t.attitude.heading_deg_0_360(),
        }),
    )?;
    io::write_atomic(&name("truth.csv"), &buf)?;
    let truth = serde_json::to_string_pretty(&sim.truth_params).expect("plain data serialises");
    io::write_atomic(&name("truth.json"), truth.as_bytes())?;
    if !sim.gnss.is_empty() {
        io::write_atomic(&name("gnss.csv"), &gnss_csv(&sim.gnss))?;
    }
    io::write_atomic(&name("scenario.toml"), sc.to_toml_string().as_bytes())?;
    let sensors =
        toml::to_string(&pipeline::sensors_for_scenario(sc)).expect("plain data serialises");
    let header = "# Data sheet of the simulated sensors (odoins simulate): pass to `odoins align --sensors`.\n";
    io::write_atomic(
        &name("sensors.toml"),
        format!("{header}{sensors}").as_bytes(),
    )?;
    Ok(())
}

/// Header of the `gnss.csv` that `simulate` writes for a scenario with
/// `[gnss]`: the columns `align --gnss` reads (with the IMU's `t_s`).
pub const SIM_GNSS_HEADER: &str = "t_s,lat_deg,lon_deg,height_m,speed_mps,bearing_deg";

/// The simulated GNSS fixes as CSV ([`SIM_GNSS_HEADER`]), numbers in Rust's
/// shortest round-trip form, so reading them back gives the same `f64`s.
pub(super) fn gnss_csv(fixes: &[odoins_sim::GnssSample]) -> Vec<u8> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(64 * (fixes.len() + 1));
    let _ = writeln!(s, "{SIM_GNSS_HEADER}");
    for g in fixes {
        let _ = writeln!(
            s,
            "{:?},{:?},{:?},{:?},{:?},{:?}",
            g.t_s, g.lat_deg, g.lon_deg, g.height_m, g.speed_mps, g.course_deg
        );
    }
    s.into_bytes()
}

pub(super) fn cmd_montecarlo(a: MonteCarloArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let sc = load_scenario(a.config.as_deref())?;
    sc.validate().map_err(|source| CliError::Scenario {
        path: a.config.as_ref().map_or_else(
            || "<embedded default>".to_owned(),
            |p| p.display().to_string(),
        ),
        source,
    })?;
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(j) = a.jobs {
        builder = builder.num_threads(j);
    }
    let pool = builder.build()?;
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(a.runs)
    };
    let t0 = std::time::Instant::now();
    let Some(last_seed) = a.first_seed.checked_add(a.runs) else {
        return Err(CliError::BadArgument {
            name: "first-seed",
            value: a.first_seed.to_string(),
            why: "first seed + runs overflows a 64-bit seed",
        });
    };
    let seeds: Vec<u64> = (a.first_seed..last_seed).collect();
    let draw = match a.truths {
        TruthsArg::Priors => montecarlo::TruthDraw::FromPriors,
        TruthsArg::Fixed => montecarlo::TruthDraw::Fixed,
    };
    let results: Vec<Result<crate::report::Report, PipelineError>> = pool.install(|| {
        seeds
            .par_iter()
            .map(|&seed| {
                let mut run = montecarlo::scenario_for_run(&sc, seed, draw);
                if a.heading == HeadingArg::Drawn {
                    run = run.with_initial_heading_deg(montecarlo::drawn_start_heading_deg(seed));
                }
                let r = pipeline::run_scenario(&run, seed).map(|(o, _)| o.report);
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    // A run that errors is named with its seed, and the others still counted:
    // one pre-calibration failure in 100 MEMS runs used to abort the whole
    // Monte Carlo without saying which seed.
    let mut reports = Vec::with_capacity(results.len());
    let mut done_seeds = Vec::with_capacity(results.len());
    let mut aborted = Vec::new();
    let mut first_error = None;
    for (r, &seed) in results.into_iter().zip(&seeds) {
        match r {
            Ok(rep) => {
                reports.push(rep);
                done_seeds.push(seed);
            }
            Err(e) => {
                aborted.push(montecarlo::AbortedRun {
                    seed,
                    error: e.to_string(),
                });
                first_error.get_or_insert(e);
            }
        }
    }
    if reports.is_empty()
        && let Some(e) = first_error
    {
        return Err(e.into());
    }
    let mut summary =
        montecarlo::summarise_draw(&reports, &done_seeds, t0.elapsed().as_secs_f64(), draw);
    summary.health.aborted = aborted;
    if a.heading == HeadingArg::Drawn {
        summary
            .truths
            .push_str("; start heading drawn uniformly on [0°, 360°) per run");
    }
    if let Some(p) = &a.report {
        let json = serde_json::to_string_pretty(&summary).expect("plain data serialises");
        io::write_atomic(p, json.as_bytes())?;
    }
    if !a.quiet {
        let _ = write!(out, "{}", montecarlo::render(&summary));
    }
    match summary.health.aborted.first() {
        Some(first) => Err(CliError::RunsAborted {
            aborted: summary.health.aborted.len(),
            runs: seeds.len(),
            first_seed: first.seed,
            first_error: first.error.clone(),
        }),
        None => Ok(()),
    }
}
