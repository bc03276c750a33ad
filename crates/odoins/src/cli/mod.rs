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

mod args;
mod output;
mod progress;
mod recorded;
mod simulated;

use args::*;
use output::*;
use progress::*;
pub use recorded::MAX_GIVEN_HEADING_SIGMA_DEG;
use recorded::{cmd_align, cmd_observe};
pub use simulated::{SIM_GNSS_HEADER, write_simulation};
use simulated::{cmd_montecarlo, cmd_run, cmd_simulate};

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
    /// Monte Carlo runs that ended with an error (the summary of the others
    /// was still printed and written).
    #[error(
        "{aborted} of {runs} Monte Carlo runs ended with an error (first: seed {first_seed}: {first_error})"
    )]
    RunsAborted {
        /// Runs that errored.
        aborted: usize,
        /// Runs asked for.
        runs: usize,
        /// The first errored run's seed.
        first_seed: u64,
        /// Its error.
        first_error: String,
    },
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
                PipelineError::Sim(_)
                | PipelineError::NeedsTruth
                | PipelineError::Input(_)
                | PipelineError::Unsupported(_),
            ) => EXIT_BAD_INPUT,
            Self::Pipeline(_) | Self::ThreadPool(_) | Self::Plot(_) | Self::RunsAborted { .. } => {
                EXIT_FAILED
            }
        }
    }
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

/// Peak resident set size of this process (KiB), from Linux's `/proc/self/status`
/// (`VmHWM`); `None` elsewhere. It is how `cargo xtask memory` shows that `align`
/// streams: the figure must not grow with the length of the drive.
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A sensors file's text and name (kept here for the commands that take
/// `--sensors` beside `align`/`observe`).
pub(crate) use crate::inputs::read_sensors_text;
