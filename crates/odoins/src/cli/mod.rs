//! The `odoins` command line, as a library function so that it can be tested in-process:
//! [`run`] takes the arguments and two output streams and returns the exit code
//! (0 success, 1 the pipeline failed on valid input, 2 bad input or usage).

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};
use rayon::prelude::*;

use odoins_sim::{Scenario, SimError};

use crate::history::{self, HistoryError, HistoryTable};
use crate::inputs::{self, InputFlags};
use crate::io::{self, IoError, TruthRow};
use crate::montecarlo;
use crate::pipeline::{
    self, DriveInfo, DriveSource, History, PipelineError, Settings, Start, StreamedDrive,
};
use crate::plot::PlotError;
use crate::table;

/// Exit code: success.
pub const EXIT_OK: u8 = 0;
/// Exit code: the pipeline failed on valid input (e.g. a drive without a TYPE1 window).
pub const EXIT_FAILED: u8 = 1;
/// Exit code: bad input files, configuration or usage.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code: the run finished but its health is `degraded` or `failed` (the
/// report and table say which checks failed); `--allow-degraded` gives
/// [`EXIT_OK`] instead.
pub const EXIT_DEGRADED: u8 = 3;

/// A failure of a command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CliError {
    /// Bad input files.
    #[error(transparent)]
    Input(#[from] IoError),
    /// A bad scenario file.
    #[error("{path}: {source}")]
    Scenario {
        /// The file (or `<embedded default>`).
        path: String,
        /// What is wrong.
        source: SimError,
    },
    /// The pipeline failed.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A command-line value that parses but makes no sense.
    #[error("--{name} {value}: {why}")]
    BadArgument {
        /// The option.
        name: &'static str,
        /// Its value as given.
        value: String,
        /// What is wrong with it.
        why: &'static str,
    },
    /// The files read, but what they hold is implausible for their declared
    /// units or axes (found by the estimators, not the reader).
    #[error("{files}: {message}")]
    Implausible {
        /// The files concerned.
        files: String,
        /// What is implausible and what it suggests.
        message: String,
    },
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    /// A bad history interval or history file.
    #[error(transparent)]
    History(#[from] HistoryError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl CliError {
    /// The exit code for this failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Input(_)
            | Self::Scenario { .. }
            | Self::BadArgument { .. }
            | Self::Implausible { .. }
            | Self::History(_)
            | Self::Plot(PlotError::MissingColumn(_)) => EXIT_BAD_INPUT,
            Self::Pipeline(
                PipelineError::Sim(_) | PipelineError::NeedsTruth | PipelineError::Input(_),
            ) => EXIT_BAD_INPUT,
            Self::Pipeline(_) | Self::ThreadPool(_) | Self::Plot(_) => EXIT_FAILED,
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "odoins",
    version,
    about = "Odometer-aided strapdown INS in-motion alignment (Gao et al. 2018)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a scenario and run the whole pipeline; prints estimates beside the truth.
    Run(RunArgs),
    /// Simulate a scenario and write imu.csv, odo.csv, truth.csv, truth.json,
    /// scenario.toml and sensors.toml (and gnss.csv when the scenario has `[gnss]`).
    Simulate(SimulateArgs),
    /// Run the pipeline on recorded data (reads no truth).
    Align(AlignArgs),
    /// Segments, observability metrics and per-state verdicts of recorded data.
    Observe(ObserveArgs),
    /// Scenario files.
    Scenario(ScenarioArgs),
    /// Seeded runs in parallel: RMS error and mean NEES per state against the filter's σ.
    Montecarlo(MonteCarloArgs),
    /// Predict the accuracy a scenario's drive gives (the filter linearised about its
    /// noise-free truth), and with --targets the shortest change that reaches them.
    Plan(crate::plan::PlanArgs),
    /// Many drives in parallel from a manifest: one report each and summary.csv
    /// (exit 0 all ok, 3 some degraded, 1 some failed, 2 bad manifest).
    Batch(crate::batch::BatchArgs),
    /// SVG figures of a history file written by `run`, `align` or `observe --history`.
    Plot(PlotArgs),
}

#[derive(Args, Debug)]
struct HistoryArgs {
    /// Write the time history here (CSV, one row per history epoch; see README "History").
    #[arg(long)]
    history: Option<PathBuf>,
    /// Interval between history rows (s), a whole number of samples.
    #[arg(long, default_value_t = history::DEFAULT_EVERY_S, allow_negative_numbers = true)]
    history_every_s: f64,
}

#[derive(Args, Debug)]
struct PlotArgs {
    /// The history CSV.
    history: PathBuf,
    /// Output directory for the SVG figures (created if missing).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario TOML (default: the embedded paper_table1, self-contained).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// No table on stdout.
    #[arg(long)]
    quiet: bool,
    /// Exit 0 even when the health is `degraded` or `failed`.
    #[arg(long)]
    allow_degraded: bool,
    #[command(flatten)]
    history: HistoryArgs,
    /// Write SVG figures of the run into this directory (created if missing).
    #[arg(long)]
    plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct SimulateArgs {
    /// Scenario TOML (default: the embedded paper_table1).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// No summary on stdout.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct InputArgs {
    /// IMU CSV (`-`: standard input): `t_s` and increments `dtheta_{x,y,z}_rad,
    /// dv_{x,y,z}_mps` or rates `gyro_{x,y,z}_radps, acc_{x,y,z}_mps2`; or a
    /// KF-GINS text file (`--imu-format kf-gins`); or a ROS 2 MCAP log.
    #[arg(long)]
    imu: PathBuf,
    /// Odometer CSV (`-`: standard input): `t_s` and `speed_mps` (or `dist_m`
    /// increments, or `cum_dist_m`); or a ROS 2 MCAP log (may be the IMU's).
    #[arg(long)]
    odo: PathBuf,
    /// Where the IMU's x, y, z axes point: three letters of r/l, f/b, u/d (e.g. frd;
    /// default rfu for CSV, frd for KF-GINS, flu for MCAP).
    #[arg(long)]
    imu_axes: Option<String>,
    /// IMU file layout: csv (with a header) or kf-gins (headerless text: time,
    /// Δθ xyz rad, Δv xyz m/s, forward-right-down).
    #[arg(long)]
    imu_format: Option<String>,
    /// IMU topic of an MCAP log (sensor_msgs/msg/Imu; default: the only one).
    #[arg(long)]
    imu_topic: Option<String>,
    /// Odometer topic of an MCAP log (nav_msgs/msg/Odometry or
    /// geometry_msgs/msg/TwistStamped; default: the only one).
    #[arg(long)]
    odo_topic: Option<String>,
    /// Name of the time column in both files.
    #[arg(long)]
    time_column: Option<String>,
    /// Name of the odometer speed column.
    #[arg(long)]
    odo_speed_column: Option<String>,
    /// Odometer wheel-speed columns (comma-separated) whose mean is the speed, e.g.
    /// the rear wheels of a CAN log: `--wheels v_rl,v_rr`.
    #[arg(long, value_delimiter = ',')]
    wheels: Vec<String>,
    /// Field separator: comma, semicolon, tab or whitespace.
    #[arg(long)]
    delimiter: Option<String>,
    /// Longest IMU gap bridged (s); longer gaps are errors.
    #[arg(long, allow_negative_numbers = true)]
    max_imu_gap_s: Option<f64>,
    /// Longest odometer dropout bridged (s); longer dropouts are errors.
    #[arg(long, allow_negative_numbers = true)]
    max_odo_gap_s: Option<f64>,
    /// The odometer's latency (s): its timestamps are moved back by this much before
    /// it is resampled onto the IMU's epochs.
    #[arg(long, allow_negative_numbers = true)]
    odo_delay_s: Option<f64>,
    /// Do not remove a significant odometer latency measured in the data (only
    /// report it: `input.odo_offset_estimated` and the `odometer_timing` check).
    /// By default it is removed, also after a declared `--odo-delay-s`
    /// (then the estimate is of what the declaration missed).
    #[arg(long)]
    no_odo_offset_compensation: bool,
    /// Sensors TOML: `[location]`, `[noise]`, and for the files `[columns]`, `[units]`,
    /// `[input]` (see README). Flags override `[columns]` and `[input]`.
    #[arg(long)]
    sensors: Option<PathBuf>,
}

#[derive(Args, Debug)]
#[command(args_override_self = true)]
struct AlignArgs {
    #[command(flatten)]
    input: InputArgs,
    /// Start from this initial heading (deg clockwise from north, e.g. a GNSS course)
    /// with pitch and roll levelled from the first seconds of data, instead of the
    /// self-contained coarse alignment (which needs a gyro that senses Earth rate).
    #[arg(long, allow_negative_numbers = true)]
    initial_heading_deg: Option<f64>,
    /// 1σ of --initial-heading-deg (deg), finite and > 0.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    initial_heading_sigma_deg: f64,
    /// GNSS fixes (CSV on the same --time-column): `lat_deg`, `lon_deg`, `alt_m` or
    /// `height_m`, optional `speed_mps` with `bearing_deg` (course over ground, deg
    /// clockwise from north) and per-row `speed_sigma_mps`, `bearing_sigma_deg`; σ
    /// otherwise from the sensors file's `[gnss]`. Velocity updates in the EKF; the
    /// location and (without --initial-heading-deg) the initial heading from it.
    #[arg(long)]
    gnss: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// No table on stdout.
    #[arg(long)]
    quiet: bool,
    /// Exit 0 even when the health is `degraded` or `failed`.
    #[arg(long)]
    allow_degraded: bool,
    /// Also run a Rauch–Tung–Striebel smoother over the EKF's epochs; the report's
    /// `smoothed` gives the smoothed initial attitude, and `--history` the smoothed
    /// states and σ (`smoothed_…` columns, whole seconds).
    #[arg(long)]
    smooth: bool,
    #[command(flatten)]
    history: HistoryArgs,
    /// Write SVG figures of the run into this directory (created if missing).
    #[arg(long)]
    plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
#[command(args_override_self = true)]
struct ObserveArgs {
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    history: HistoryArgs,
    /// Write the JSON analysis here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct ScenarioArgs {
    /// Print the default scenario TOML (the paper's Table 1 drive).
    #[arg(long)]
    print_default: bool,
}

#[derive(Args, Debug)]
struct MonteCarloArgs {
    /// Number of runs (seeds first_seed .. first_seed + runs); at least 10,
    /// below which the χ² interval of the mean NEES is not meaningful.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(10..))]
    runs: u64,
    /// Scenario TOML (default: the embedded paper_table1).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Write the JSON summary here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// No progress bar and no table.
    #[arg(long)]
    quiet: bool,
    /// What each run takes as the truth: `priors` (biases and lever arm drawn
    /// from the filter's priors per run) or `fixed` (the scenario's own values
    /// in every run, e.g. to isolate one error source with a scenario TOML).
    #[arg(long, value_enum, default_value_t = TruthsArg::Priors)]
    truths: TruthsArg,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum TruthsArg {
    Priors,
    Fixed,
}

/// Runs the command line `args` (including the program name), writing to `out` and `err`.
pub fn run<I, T>(args: I, out: &mut dyn Write, err: &mut dyn Write) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let text = e.render().to_string();
            return if e.use_stderr() {
                let _ = write!(err, "{text}");
                EXIT_BAD_INPUT
            } else {
                let _ = write!(out, "{text}");
                EXIT_OK
            };
        }
    };
    match dispatch(cli.command, out, err) {
        Ok(code) => code,
        Err(e) => {
            let _ = writeln!(err, "odoins: error: {e}");
            e.exit_code()
        }
    }
}

fn dispatch(cmd: Command, out: &mut dyn Write, err: &mut dyn Write) -> Result<u8, CliError> {
    let ok = |r: Result<(), CliError>| r.map(|()| EXIT_OK);
    match cmd {
        Command::Run(a) => cmd_run(a, out),
        Command::Simulate(a) => ok(cmd_simulate(a, out)),
        Command::Align(a) => cmd_align(a, out, err),
        Command::Observe(a) => ok(cmd_observe(a, out, err)),
        Command::Scenario(a) => {
            if a.print_default {
                let _ = write!(out, "{}", Scenario::PAPER_TABLE1_TOML);
            } else {
                let _ = writeln!(err, "odoins scenario: nothing to do (try --print-default)");
            }
            Ok(EXIT_OK)
        }
        Command::Montecarlo(a) => ok(cmd_montecarlo(a, out)),
        Command::Plan(a) => crate::plan::cmd_plan(a, out),
        Command::Batch(a) => crate::batch::cmd_batch(a, out),
        Command::Plot(a) => ok(cmd_plot(a, out)),
    }
}

/// Loads a scenario file, or the embedded default.
pub fn load_scenario(path: Option<&Path>) -> Result<Scenario, CliError> {
    match path {
        None => Ok(Scenario::paper_table1()),
        Some(p) => {
            let name = p.display().to_string();
            let text = std::fs::read_to_string(p).map_err(|source| IoError::File {
                path: name.clone(),
                source,
            })?;
            // Validated here so that the error names the file (simulate checks again).
            Scenario::from_toml_str(&text)
                .and_then(|sc| sc.validate().map(|()| sc))
                .map_err(|source| CliError::Scenario { path: name, source })
        }
    }
}

/// A spinner on stderr for work that may take more than a second (hidden with `--quiet`
/// and, by indicatif, when stderr is not a terminal).
fn spinner(quiet: bool, msg: &'static str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner().with_message(msg);
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// Peak resident set size of this process (KiB), from Linux's `/proc/self/status`
/// (`VmHWM`); `None` elsewhere. It is how `cargo xtask memory` shows that `align`
/// streams: the figure must not grow with the length of the drive.
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Writes the JSON report (atomically, if asked for) and then the table, with the
/// process's peak memory so far in the report's timings; the exit code follows
/// the health ([`EXIT_DEGRADED`] unless `allow_degraded`).
fn emit(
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

fn cmd_run(a: RunArgs, out: &mut dyn Write) -> Result<u8, CliError> {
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
fn run_watched(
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

/// The names of the pipeline's passes over the drive, in order (the progress
/// bar's stages): a levelling pass for a given heading, the observability pass,
/// the pre-calibration, the coarse alignment (self-contained start only), the EKF.
fn pipeline_passes(levelled: bool, self_contained: bool) -> Vec<&'static str> {
    let mut v = Vec::new();
    if levelled {
        v.push("level");
    }
    v.extend(["observe", "calibrate"]);
    if self_contained {
        v.push("coarse");
    }
    v.push("EKF");
    v
}

/// Refuses `--history`/`--plots` paths that are inputs or cannot be written, before any work.
fn check_history_outputs(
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
fn history_mode(h: &HistoryArgs, plots: Option<&Path>, rate_hz: f64) -> Result<History, CliError> {
    // The interval is checked only when a history is asked for: a log at an odd
    // rate (104.36 Hz) must not fail for an option it did not use.
    Ok(if h.history.is_some() || plots.is_some() {
        History::EverySamples(history::every_samples(h.history_every_s, rate_hz)?)
    } else {
        History::Drop
    })
}

/// Writes the history CSV and the figures a run asked for.
fn write_history_and_plots(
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

fn cmd_plot(a: PlotArgs, out: &mut dyn Write) -> Result<(), CliError> {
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

/// The progress of the passes over a drive on stderr: the pass by name, its
/// percentage and the time left. Drawn only when stderr is a terminal and
/// `--quiet` is not given.
struct Progress {
    bar: indicatif::ProgressBar,
    passes: Vec<&'static str>,
    next: std::cell::Cell<usize>,
}

impl Progress {
    fn new(quiet: bool, passes: &[&'static str]) -> Self {
        use std::io::IsTerminal as _;
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::with_draw_target(
                None,
                indicatif::ProgressDrawTarget::stderr_with_hz(8),
            )
        };
        Self {
            bar,
            passes: passes.to_vec(),
            next: std::cell::Cell::new(0),
        }
    }

    /// A stage without a known length (reading the files, simulating): a spinner.
    fn stage(&self, name: &str) {
        self.bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {prefix:>14} {elapsed:>4} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        self.bar.set_prefix(name.to_owned());
        self.bar
            .enable_steady_tick(std::time::Duration::from_millis(120));
    }

    /// The next pass, over `len` samples.
    fn pass(&self, len: u64) {
        let i = self.next.get();
        self.next.set(i + 1);
        let name = self.passes.get(i).copied().unwrap_or("pass");
        self.bar.disable_steady_tick();
        self.bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix:>14} [{bar:32}] {percent:>3}% ETA {eta:>4}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        self.bar
            .set_prefix(format!("{}/{} {name}", i + 1, self.passes.len().max(i + 1)));
        self.bar.reset();
        self.bar.set_length(len);
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A drive whose passes move a [`Progress`].
struct Watched<'a> {
    inner: &'a dyn DriveSource<PipelineError>,
    progress: &'a Progress,
}

impl<'a> Watched<'a> {
    fn new(inner: &'a dyn DriveSource<PipelineError>, progress: &'a Progress) -> Self {
        Self { inner, progress }
    }
}

impl DriveSource<PipelineError> for Watched<'_> {
    fn info(&self) -> DriveInfo {
        self.inner.info()
    }
    fn pass(
        &self,
        take: usize,
        f: &mut dyn FnMut(&odoins_filter::Sample) -> Result<(), PipelineError>,
    ) -> Result<(), PipelineError> {
        let len = take.min(self.inner.info().samples) as u64;
        self.progress.pass(len);
        let mut k = 0u64;
        let r = self.inner.pass(take, &mut |s| {
            k += 1;
            // The bar's own rate limit keeps drawing cheap; this keeps the atomic
            // updates to one per 1024 samples.
            if k & 1023 == 0 {
                self.progress.bar.set_position(k);
            }
            f(s)
        });
        self.progress.bar.set_position(len);
        r
    }
}

fn cmd_simulate(a: SimulateArgs, out: &mut dyn Write) -> Result<(), CliError> {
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
fn gnss_csv(fixes: &[odoins_sim::GnssSample]) -> Vec<u8> {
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

/// Refuses a report path that is one of the inputs or whose directory does not
/// exist, before any work.
fn check_report_path(report: Option<&Path>, inputs: &[&Path]) -> Result<(), CliError> {
    check_output_path("report", report, inputs)
}

/// Refuses an output file (`--NAME`) that is one of the inputs, a directory, or
/// in a directory that does not exist, before any work.
fn check_output_path(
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

impl InputArgs {
    /// The flags that override the sensors file's reading options.
    fn flags(&self) -> InputFlags {
        InputFlags {
            imu_axes: self.imu_axes.clone(),
            imu_format: self.imu_format.clone(),
            imu_topic: self.imu_topic.clone(),
            odo_topic: self.odo_topic.clone(),
            time_column: self.time_column.clone(),
            odo_speed_column: self.odo_speed_column.clone(),
            wheels: self.wheels.clone(),
            delimiter: self.delimiter.clone(),
            max_imu_gap_s: self.max_imu_gap_s,
            max_odo_gap_s: self.max_odo_gap_s,
            odo_delay_s: self.odo_delay_s,
            no_odo_offset_compensation: self.no_odo_offset_compensation,
        }
    }

    /// The sensors file parsed and the reading options resolved.
    fn prepare(&self) -> Result<inputs::Prepared, CliError> {
        let text = self
            .sensors
            .as_deref()
            .map(inputs::read_sensors_text)
            .transpose()?;
        let text = text.as_ref().map(|(t, n)| (t.as_str(), n.as_str()));
        Ok(inputs::prepare(text, &self.flags())?)
    }
}

/// Reads the input files of `align`/`observe` once into a sample store, and the
/// sensors file ([`inputs`], shared with [`crate::api`]).
fn read_inputs(a: &InputArgs) -> Result<(StreamedDrive, Settings, String), CliError> {
    let (imu_name, odo_name) = (a.imu.display().to_string(), a.odo.display().to_string());
    let i = a.prepare()?.read(&imu_name, &odo_name)?;
    Ok((i.drive, i.settings, i.source))
}

/// Notes on stderr for the gaps bridged while reading.
fn note_events(drive: &StreamedDrive, err: &mut dyn Write) {
    for e in &drive.events {
        let _ = writeln!(err, "odoins: note: {e}");
    }
}

/// The largest 1σ of a given initial heading (deg) the EKF can start from: its
/// error-state linearisation holds for small angles only.
pub const MAX_GIVEN_HEADING_SIGMA_DEG: f64 = 30.0;

fn cmd_align(a: AlignArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<u8, CliError> {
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
        outcome
            .report
            .events
            .extend(drive.events.iter().map(crate::report::Event::from_input));
        outcome
            .report
            .events
            .sort_by(|x, y| x.start_s.total_cmp(&y.start_s));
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
fn read_gnss_input(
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

fn input_paths(a: &InputArgs) -> Vec<&Path> {
    let mut v = vec![a.imu.as_path(), a.odo.as_path()];
    v.extend(a.sensors.as_deref());
    v
}

fn cmd_observe(a: ObserveArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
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

fn cmd_montecarlo(a: MonteCarloArgs, out: &mut dyn Write) -> Result<(), CliError> {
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
                let run = montecarlo::scenario_for_run(&sc, seed, draw);
                let r = pipeline::run_scenario(&run, seed).map(|(o, _)| o.report);
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut reports = Vec::with_capacity(results.len());
    for r in results {
        reports.push(r?);
    }
    let summary = montecarlo::summarise_draw(&reports, t0.elapsed().as_secs_f64(), draw);
    if let Some(p) = &a.report {
        let json = serde_json::to_string_pretty(&summary).expect("plain data serialises");
        io::write_atomic(p, json.as_bytes())?;
    }
    if !a.quiet {
        let _ = write!(out, "{}", montecarlo::render(&summary));
    }
    Ok(())
}

/// A sensors file's text and name (kept here for the commands that take
/// `--sensors` beside `align`/`observe`).
pub(crate) use crate::inputs::read_sensors_text;
