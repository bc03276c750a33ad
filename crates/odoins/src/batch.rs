//! `odoins batch MANIFEST.toml --jobs N --out DIR`: many drives in parallel, one
//! report each and a summary CSV; a drive that fails does not stop the others.
//!
//! The manifest lists drives, each recorded (`imu`, `odo`, optional `sensors`,
//! paths relative to the manifest's directory; processed as `odoins align` does,
//! self-contained) or simulated (`scenario`, a TOML path or `"default"`, and
//! `seed`; processed as `odoins run` does):
//!
//! ```toml
//! [[drive]]
//! name = "van-monday"
//! imu = "monday/imu.csv"
//! odo = "monday/odo.csv"
//! sensors = "monday/sensors.toml"
//!
//! [[drive]]
//! name = "sim-3"
//! scenario = "default"
//! seed = 3
//! ```
//!
//! Each drive that finishes writes `DIR/NAME.json` (the `align`/`run` report);
//! `DIR/summary.csv` has one line per drive in manifest order: name, status
//! (`ok`, `degraded`, `failed`: the report's health; `error`: no report),
//! `k`, mounting angles, lever arm, heading, each with its σ, and the error.
//!
//! **Exit code**: 0 every drive `ok`; 3 every drive gave a report but some
//! health is `degraded` or `failed`; 1 some drive gave no report (bad input or a
//! pipeline failure: its line says why); 2 the manifest itself is unusable
//! (nothing run).

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;
use rayon::prelude::*;
use serde::Deserialize;

use crate::cli::{CliError, EXIT_DEGRADED, EXIT_FAILED, EXIT_OK};
use crate::health::Status;
use crate::io::{self, IoError, ReadOptions, SensorsFile};
use crate::pipeline::{self, History, Settings, Start};
use crate::report::Report;

/// The manifest file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The drives, in order.
    pub drive: Vec<DriveEntry>,
}

/// One drive of a manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveEntry {
    /// Unique name (letters, digits, `.`, `_`, `-`): the report is `NAME.json`.
    pub name: String,
    /// Recorded: IMU CSV.
    pub imu: Option<PathBuf>,
    /// Recorded: odometer CSV.
    pub odo: Option<PathBuf>,
    /// Recorded: sensors TOML.
    pub sensors: Option<PathBuf>,
    /// Simulated: scenario TOML or `"default"`.
    pub scenario: Option<String>,
    /// Simulated: noise seed (default 1).
    pub seed: Option<u64>,
}

/// What one drive gave.
#[derive(Debug)]
pub struct DriveOutcome {
    /// The drive's name.
    pub name: String,
    /// The report, or why there is none.
    pub result: Result<Report, String>,
}

/// Reads and checks a manifest; paths are made relative to its directory.
pub fn read_manifest(path: &Path) -> Result<Manifest, CliError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| IoError::File {
        path: name.clone(),
        source,
    })?;
    let bad = |message: String| {
        CliError::Input(IoError::Toml {
            path: name.clone(),
            message,
        })
    };
    let mut m: Manifest = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut seen = std::collections::BTreeSet::new();
    for (i, d) in m.drive.iter_mut().enumerate() {
        let n = i + 1;
        let ok_name = !d.name.is_empty()
            && d.name.len() <= 100
            && d.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
            && !d.name.starts_with('.');
        if !ok_name {
            return Err(bad(format!(
                "drive {n}: `name` = {:?}: letters, digits, `.`, `_`, `-` only (it names the report file)",
                d.name
            )));
        }
        if d.name == "summary" || !seen.insert(d.name.clone()) {
            return Err(bad(format!(
                "drive {n}: `name` = {:?} is used twice (or is `summary`)",
                d.name
            )));
        }
        let recorded = d.imu.is_some() || d.odo.is_some() || d.sensors.is_some();
        let simulated = d.scenario.is_some() || d.seed.is_some();
        if recorded == simulated || (recorded && (d.imu.is_none() || d.odo.is_none())) {
            return Err(bad(format!(
                "drive {n} (`{}`): give either `imu` and `odo` (and optionally `sensors`), or `scenario` (and optionally `seed`)",
                d.name
            )));
        }
        for p in [&mut d.imu, &mut d.odo, &mut d.sensors]
            .into_iter()
            .flatten()
        {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        if let Some(s) = &mut d.scenario
            && s != "default"
            && Path::new(s).is_relative()
        {
            *s = base.join(&*s).display().to_string();
        }
    }
    if m.drive.is_empty() {
        return Err(bad("no [[drive]] entries".to_owned()));
    }
    Ok(m)
}

/// One drive, as `align` (recorded) or `run` (simulated) would process it.
fn process(d: &DriveEntry) -> Result<Report, String> {
    let fail = |e: CliError| e.to_string();
    if let Some(sc) = &d.scenario {
        let path = (sc != "default").then(|| PathBuf::from(sc));
        let scenario = crate::cli::load_scenario(path.as_deref()).map_err(fail)?;
        let (outcome, _) =
            pipeline::run_scenario(&scenario, d.seed.unwrap_or(1)).map_err(|e| fail(e.into()))?;
        return Ok(outcome.report);
    }
    let (imu, odo) = match (&d.imu, &d.odo) {
        (Some(i), Some(o)) => (i.display().to_string(), o.display().to_string()),
        _ => return Err("a recorded drive needs `imu` and `odo`".to_owned()),
    };
    let (sensors, opts) = match &d.sensors {
        None => (SensorsFile::default(), ReadOptions::default()),
        Some(p) => {
            let name = p.display().to_string();
            let text = std::fs::read_to_string(p).map_err(|source| {
                fail(
                    IoError::File {
                        path: name.clone(),
                        source,
                    }
                    .into(),
                )
            })?;
            let s = io::parse_sensors(&text, &name).map_err(|e| fail(e.into()))?;
            let o = io::read_options(&text, &name, ReadOptions::default())
                .map_err(|e| fail(e.into()))?;
            (s, o)
        }
    };
    let drive = io::read_drive(&imu, &odo, &opts).map_err(|e| fail(e.into()))?;
    let mut settings = Settings::from_sensors(&sensors);
    settings.sensors_file_given = d.sensors.is_some();
    let outcome = pipeline::process(
        &drive,
        &settings,
        Start::SelfContained,
        History::Drop,
        "align",
        &format!("{imu} + {odo}"),
    )
    .map_err(|e| fail(e.into()))?;
    Ok(outcome.report)
}

/// Runs every drive of `m` on `jobs` threads (all cores if `None`), calling
/// `tick` after each; the outcomes in manifest order.
pub fn run_all(
    m: &Manifest,
    jobs: Option<usize>,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<DriveOutcome>, CliError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(j) = jobs {
        builder = builder.num_threads(j);
    }
    let pool = builder.build()?;
    Ok(pool.install(|| {
        m.drive
            .par_iter()
            .map(|d| {
                // A panic in one drive is that drive's failure, not the batch's.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| process(d)))
                    .unwrap_or_else(|_| Err("internal error (panic) while processing".to_owned()));
                tick();
                DriveOutcome {
                    name: d.name.clone(),
                    result,
                }
            })
            .collect()
    }))
}

/// CSV field: quoted when it holds a comma, quote or line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// The summary CSV (header + one line per drive).
pub fn summary_csv(outcomes: &[DriveOutcome]) -> String {
    let mut s = String::from(
        "name,status,k,sigma_k,alpha_x_arcmin,sigma_alpha_x_arcmin,alpha_z_arcmin,sigma_alpha_z_arcmin,\
         lever_x_m,lever_y_m,lever_z_m,sigma_lever_x_m,sigma_lever_y_m,sigma_lever_z_m,\
         heading_deg,sigma_heading_deg,error\n",
    );
    for o in outcomes {
        match &o.result {
            Ok(r) => {
                let e = &r.estimates;
                let f = |v: Option<f64>| v.map_or_else(String::new, |x| format!("{x:e}"));
                let l = &e.lever_arm_m;
                let cols = [
                    f(Some(e.odometer_scale_k)),
                    f(e.sigma_odometer_scale_k),
                    f(Some(e.mounting_arcmin.alpha_x)),
                    f(e.mounting_arcmin.sigma_alpha_x),
                    f(Some(e.mounting_arcmin.alpha_z)),
                    f(e.mounting_arcmin.sigma_alpha_z),
                    f(Some(l.x)),
                    f(Some(l.y)),
                    f(Some(l.z)),
                    f(l.sigma_x),
                    f(l.sigma_y),
                    f(l.sigma_z),
                    f(Some(e.attitude_deg.heading)),
                    f(e.attitude_deg.sigma_heading),
                ];
                let _ = writeln!(
                    s,
                    "{},{},{},",
                    field(&o.name),
                    r.health.status.as_str(),
                    cols.join(",")
                );
            }
            Err(msg) => {
                let _ = writeln!(
                    s,
                    "{},error,{}{}",
                    field(&o.name),
                    ",".repeat(14),
                    field(msg)
                );
            }
        }
    }
    s
}

/// The exit code of a batch (see the module doc).
pub fn exit_code(outcomes: &[DriveOutcome]) -> u8 {
    if outcomes.iter().any(|o| o.result.is_err()) {
        EXIT_FAILED
    } else if outcomes.iter().any(|o| {
        o.result
            .as_ref()
            .is_ok_and(|r| r.health.status != Status::Ok)
    }) {
        EXIT_DEGRADED
    } else {
        EXIT_OK
    }
}

/// Arguments of `odoins batch`.
#[derive(Args, Debug)]
pub struct BatchArgs {
    /// The manifest TOML: `[[drive]]` entries (see README "Batch").
    manifest: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory (created if missing): NAME.json per drive, summary.csv.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar and no summary on stdout.
    #[arg(long)]
    quiet: bool,
}

/// `odoins batch`.
pub fn cmd_batch(a: BatchArgs, out: &mut dyn Write) -> Result<u8, CliError> {
    if a.jobs == Some(0) {
        return Err(CliError::BadArgument {
            name: "jobs",
            value: "0".to_owned(),
            why: "at least one worker",
        });
    }
    let m = read_manifest(&a.manifest)?;
    std::fs::create_dir_all(&a.out).map_err(|source| IoError::File {
        path: a.out.display().to_string(),
        source,
    })?;
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(m.drive.len() as u64)
    };
    let outcomes = run_all(&m, a.jobs, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let mut outcomes = outcomes;
    for o in &mut outcomes {
        if let Ok(r) = &o.result {
            let path = a.out.join(format!("{}.json", o.name));
            if let Err(e) = io::write_atomic(&path, r.to_json().as_bytes()) {
                o.result = Err(format!("report not written: {e}"));
            }
        }
    }
    io::write_atomic(
        &a.out.join("summary.csv"),
        summary_csv(&outcomes).as_bytes(),
    )?;
    if !a.quiet {
        for o in &outcomes {
            let _ = match &o.result {
                Ok(r) => writeln!(out, "{:24} {}", o.name, r.health.status.as_str()),
                Err(e) => writeln!(out, "{:24} error: {e}", o.name),
            };
        }
        let _ = writeln!(
            out,
            "{} drives, {} reports in {}",
            outcomes.len(),
            outcomes.iter().filter(|o| o.result.is_ok()).count(),
            a.out.display()
        );
    }
    Ok(exit_code(&outcomes))
}
