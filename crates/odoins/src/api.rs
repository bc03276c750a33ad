//! In-memory entry points for bindings (the Python package `odoins`,
//! `crates/odoins-py`): named columns in, the same [`Report`] the CLI writes and
//! the filter's history out.
//!
//! There is no second pipeline and no second reader here. A [`Table`] is written
//! as the CSV the CLI reads (floats in Rust's shortest round-trip form, so every
//! value reaches the reader bit for bit) into a private scratch directory, and
//! [`crate::io::read_drive`] reads it under the very rules of the module doc of
//! [`crate::io`]: columns by name (`t_s`, `dtheta_{x,y,z}_rad`, `dv_{x,y,z}_mps` or
//! rates `gyro_{x,y,z}_radps`, `acc_{x,y,z}_mps2`; `speed_mps`, `dist_m` or
//! `cum_dist_m`), the time-base rule, gap bridging, units and axes from a sensors
//! file, and every validation with its message; the sensors file, the options'
//! precedence and the settings come from the same function as the CLI's (the
//! crate's private `inputs` module). The files are removed as soon as
//! the reader has its sample store (which is itself bounded in memory). Then
//! [`pipeline::process`] runs exactly as for `odoins align`, with
//! [`History::Keep`]. `align` on the same values as the CLI's files therefore
//! gives the same estimates (the Python package's tests check it against the
//! binary to 1e-12).
//!
//! Errors name the table (`imu`, `odo`, or the caller's label) instead of the
//! scratch file; a line number counts the header as line 1, so table row `i`
//! (0-based) is line `i + 2`.
//!
//! The history is built here from the filter's [`HistoryRow`]s (one per second,
//! the pipeline's [`History::Keep`] period), with the columns of
//! [`history_columns`]; it is independent of any CSV history writer.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use odoins_attitude::RAD_PER_ARCMIN;
use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_filter::{HistoryRow, idx};
use odoins_odometer::State;
use odoins_sim::{Scenario, SimError};

use crate::inputs::{self, InputFlags, Inputs};
use crate::io::{self, IoError};
use crate::pipeline::{self, History, PipelineError, Start};
use crate::report::Report;

/// A failure of an API call, classified as the CLI's exit codes are.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ApiError {
    /// Bad input: a table, the sensors, an option or a scenario (the CLI's exit 2).
    #[error("{message}")]
    Input {
        /// What is wrong, naming the table, line and field.
        message: String,
    },
    /// The pipeline failed on valid input (the CLI's exit 1), e.g. a drive
    /// without a TYPE1 stretch.
    #[error("{message}")]
    Failed {
        /// What failed.
        message: String,
    },
}

impl ApiError {
    fn input(message: impl Into<String>) -> Self {
        Self::Input {
            message: message.into(),
        }
    }

    /// Whether this is bad input (the CLI's exit code 2) rather than a failure
    /// of the pipeline on valid input (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::Input { .. })
    }
}

/// A table of named `f64` columns of equal length: one row per CSV line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// What errors call it (e.g. `imu`).
    pub name: String,
    /// `(column name, values)` in file order.
    pub columns: Vec<(String, Vec<f64>)>,
}

impl Table {
    /// An empty table called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            columns: Vec::new(),
        }
    }

    /// Appends a column.
    pub fn with(mut self, column: impl Into<String>, values: Vec<f64>) -> Self {
        self.columns.push((column.into(), values));
        self
    }

    /// The values of a column, if there is one of that name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Rows (0 for no columns).
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, v)| v.len())
    }

    /// The table as the CSV the reader takes: a header, then one line per row.
    /// Names that would break the CSV structure and columns of unequal length
    /// are refused (naming the table and the column).
    fn write_csv(&self, w: &mut dyn Write, path: &Path) -> Result<(), ApiError> {
        let file_err = |e: std::io::Error| {
            ApiError::input(
                IoError::File {
                    path: path.display().to_string(),
                    source: e,
                }
                .to_string(),
            )
        };
        let rows = self.rows();
        for (name, values) in &self.columns {
            if name.is_empty() || name.contains([',', '"', '\n', '\r']) {
                return Err(ApiError::input(format!(
                    "{}: column name {name:?}: must be non-empty, without commas, quotes or line breaks",
                    self.name
                )));
            }
            if values.len() != rows {
                return Err(ApiError::input(format!(
                    "{}: column `{name}` has {} rows, column `{}` has {rows}",
                    self.name,
                    values.len(),
                    self.columns[0].0
                )));
            }
        }
        let names: Vec<&str> = self.columns.iter().map(|(n, _)| n.as_str()).collect();
        writeln!(w, "{}", names.join(",")).map_err(file_err)?;
        let mut line = String::with_capacity(24 * self.columns.len());
        for i in 0..rows {
            line.clear();
            for (j, (_, values)) in self.columns.iter().enumerate() {
                if j > 0 {
                    line.push(',');
                }
                // `{:?}` is the shortest form that parses back to the same f64
                // (with an exponent for tiny and huge values, which the reader
                // takes); NaN and inf are written as such and refused by the
                // reader with their line and field.
                use std::fmt::Write as _;
                let _ = write!(line, "{:?}", values[i]);
            }
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(file_err)?;
        }
        Ok(())
    }
}

/// Where the sensors specification comes from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Sensors {
    /// None: the defaults (and the `sensors_file_given` health check fails, as
    /// for `align` without `--sensors`).
    #[default]
    None,
    /// A sensors TOML file, as `--sensors`.
    File(PathBuf),
    /// The text of a sensors TOML, named `name` in errors.
    Toml {
        /// The TOML.
        text: String,
        /// What errors call it.
        name: String,
    },
}

/// The reading options of `align` and `observe`: the CLI's flags of the same
/// names, applied over the sensors file's `[columns]`, `[units]`, `[input]`.
/// There is no delimiter: the tables are written comma-separated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InputOptions {
    /// `--imu-axes` (e.g. `frd`).
    pub imu_axes: Option<String>,
    /// `--time-column`.
    pub time_column: Option<String>,
    /// `--odo-speed-column`.
    pub odo_speed_column: Option<String>,
    /// `--wheels`.
    pub wheels: Vec<String>,
    /// `--max-imu-gap-s`.
    pub max_imu_gap_s: Option<f64>,
    /// `--max-odo-gap-s`.
    pub max_odo_gap_s: Option<f64>,
}

/// The options of [`align`]: the reading options and the start.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignOptions {
    /// How the tables are read.
    pub input: InputOptions,
    /// `--initial-heading-deg`: start from this heading with a levelled attitude
    /// instead of the self-contained coarse alignment.
    pub initial_heading_deg: Option<f64>,
    /// `--initial-heading-sigma-deg` (1σ, deg).
    pub initial_heading_sigma_deg: f64,
}

/// The CLI's default of `--initial-heading-sigma-deg` (deg).
pub const DEFAULT_INITIAL_HEADING_SIGMA_DEG: f64 = 2.0;

impl Default for AlignOptions {
    fn default() -> Self {
        Self {
            input: InputOptions::default(),
            initial_heading_deg: None,
            initial_heading_sigma_deg: DEFAULT_INITIAL_HEADING_SIGMA_DEG,
        }
    }
}

/// What [`align`] returns.
#[derive(Debug, Clone)]
pub struct Aligned {
    /// The report (`odoins-report/1`, command `align`), as `align --report` writes it.
    pub report: Report,
    /// The filter's history rows (one per second).
    pub history: Vec<HistoryRow>,
    /// The start of the drive on the input's time base (s): a history row's
    /// `t_s` counts from here.
    pub t0_s: f64,
}

/// A private directory for the tables' CSV, removed with everything in it on drop.
struct Scratch {
    dir: PathBuf,
}

impl Scratch {
    fn new() -> Result<Self, ApiError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let base = std::env::temp_dir();
        let mut last = None;
        for _ in 0..16 {
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let dir = base.join(format!("odoins-api-{}-{n}", std::process::id()));
            match std::fs::create_dir(&dir) {
                Ok(()) => return Ok(Self { dir }),
                Err(e) => last = Some(e),
            }
        }
        Err(ApiError::input(format!(
            "cannot make a scratch directory in {}: {}",
            base.display(),
            last.map_or_else(String::new, |e| e.to_string())
        )))
    }

    /// Writes `t` as `<dir>/<file>` and returns the path.
    fn write(&self, t: &Table, file: &str) -> Result<String, ApiError> {
        let path = self.dir.join(file);
        let f = std::fs::File::create(&path).map_err(|e| {
            ApiError::input(format!("{}: cannot write {}: {e}", t.name, path.display()))
        })?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        t.write_csv(&mut w, &path)?;
        w.flush().map_err(|e| {
            ApiError::input(format!("{}: cannot write {}: {e}", t.name, path.display()))
        })?;
        Ok(path.display().to_string())
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The sensors text and its name, as `--sensors` reads them.
fn sensors_text(s: &Sensors) -> Result<Option<(String, String)>, ApiError> {
    match s {
        Sensors::None => Ok(None),
        Sensors::Toml { text, name } => Ok(Some((text.clone(), name.clone()))),
        Sensors::File(p) => inputs::read_sensors_text(p)
            .map(Some)
            .map_err(|e| ApiError::input(e.to_string())),
    }
}

impl InputOptions {
    /// The CLI's flags these options stand for; always comma-separated, as the
    /// tables are written.
    fn flags(&self) -> InputFlags {
        InputFlags {
            imu_axes: self.imu_axes.clone(),
            time_column: self.time_column.clone(),
            odo_speed_column: self.odo_speed_column.clone(),
            wheels: self.wheels.clone(),
            delimiter: Some("comma".to_owned()),
            max_imu_gap_s: self.max_imu_gap_s,
            max_odo_gap_s: self.max_odo_gap_s,
            ..InputFlags::default()
        }
    }
}

/// Writes the tables and reads them as the CLI reads its files
/// ([`inputs::prepare`], then [`inputs::Prepared::read`]), naming the tables
/// instead of the scratch files.
fn read_input(
    imu: &Table,
    odo: &Table,
    sensors: &Sensors,
    opts: &InputOptions,
) -> Result<Inputs, ApiError> {
    let text = sensors_text(sensors)?;
    let text_ref = text.as_ref().map(|(t, n)| (t.as_str(), n.as_str()));
    let prepared =
        inputs::prepare(text_ref, &opts.flags()).map_err(|e| ApiError::input(e.to_string()))?;
    let scratch = Scratch::new()?;
    let imu_path = scratch.write(imu, "imu.csv")?;
    let odo_path = scratch.write(odo, "odo.csv")?;
    let rename = |msg: String| {
        msg.replace(&imu_path, &imu.name)
            .replace(&odo_path, &odo.name)
    };
    let mut input = prepared
        .read(&imu_path, &odo_path)
        .map_err(|e| ApiError::input(rename(e.to_string())))?;
    drop(scratch);
    // Events and the source label name the file they come from: the table, as
    // in errors.
    for e in &mut input.drive.events {
        e.file = rename(std::mem::take(&mut e.file));
    }
    input.source = rename(std::mem::take(&mut input.source));
    Ok(input)
}

/// A pipeline error as the CLI classifies it (bad input or a failure).
fn pipeline_error(e: PipelineError, imu: &Table, odo: &Table) -> ApiError {
    match e {
        PipelineError::Sim(_) | PipelineError::NeedsTruth | PipelineError::Input(_) => {
            ApiError::input(e.to_string())
        }
        // A pre-calibrated k far from 1 means the tables' units or axes are wrong.
        PipelineError::Filter(f @ odoins_filter::FilterError::ImplausibleScaleFactor { .. }) => {
            ApiError::input(format!("{} + {}: {f}", imu.name, odo.name))
        }
        other => ApiError::Failed {
            message: other.to_string(),
        },
    }
}

/// `odoins align` on two tables: the report it writes with `--report`, and the
/// filter's history. The start options are checked as the CLI checks its flags.
pub fn align(
    imu: &Table,
    odo: &Table,
    sensors: &Sensors,
    opts: &AlignOptions,
) -> Result<Aligned, ApiError> {
    if let Some(h) = opts.initial_heading_deg.filter(|h| !h.is_finite()) {
        return Err(ApiError::input(format!(
            "initial_heading_deg {h}: must be a finite angle in degrees"
        )));
    }
    let sigma = opts.initial_heading_sigma_deg;
    if !(sigma.is_finite() && sigma > 0.0 && sigma <= 180.0) {
        return Err(ApiError::input(format!(
            "initial_heading_sigma_deg {sigma}: must be a finite angle in degrees, > 0 and <= 180"
        )));
    }
    if opts.initial_heading_deg.is_some() && sigma > crate::cli::MAX_GIVEN_HEADING_SIGMA_DEG {
        return Err(ApiError::input(format!(
            "initial_heading_sigma_deg {sigma}: beyond the EKF's small-angle linearisation \
             (at most {}°): omit initial_heading_deg to align self-contained",
            crate::cli::MAX_GIVEN_HEADING_SIGMA_DEG
        )));
    }
    let t0 = Instant::now();
    let input = read_input(imu, odo, sensors, &opts.input)?;
    let read_ms = t0.elapsed().as_secs_f64() * 1e3;
    let perr = |e| pipeline_error(e, imu, odo);
    let start = match opts.initial_heading_deg {
        None => Start::SelfContained,
        Some(h) => pipeline::levelled_start(&input.drive, h, sigma).map_err(perr)?,
    };
    let outcome = pipeline::process(
        &input.drive,
        &input.settings,
        start,
        History::Keep,
        "align",
        &input.source,
    )
    .map_err(perr)?;
    let mut report = outcome.report;
    inputs::add_input_events(&mut report, &input.drive);
    report.timings.read_ms = read_ms;
    report.timings.total_ms += read_ms;
    report.timings.peak_rss_kib = crate::cli::peak_rss_kib();
    Ok(Aligned {
        report,
        history: outcome.align.history,
        t0_s: input.drive.t0_s,
    })
}

/// `odoins observe --report` on two tables: the report as JSON, the text the
/// CLI writes (schema [`crate::report::OBSERVE_SCHEMA`]).
pub fn observe(
    imu: &Table,
    odo: &Table,
    sensors: &Sensors,
    opts: &InputOptions,
) -> Result<String, ApiError> {
    let t0 = Instant::now();
    let input = read_input(imu, odo, sensors, opts)?;
    let read_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let (obs, noise, settings) = pipeline::observe_resolved(&input.drive, &input.settings)
        .map_err(|e| pipeline_error(e, imu, odo))?;
    let observe_ms = t1.elapsed().as_secs_f64() * 1e3;
    let report = crate::report::ObserveReport::of_drive(
        &input.drive,
        &settings,
        &obs,
        noise,
        input.source,
        read_ms,
        observe_ms,
    )
    .map_err(|e| pipeline_error(e, imu, odo))?;
    Ok(report.to_json())
}

/// What [`simulate`] returns: the tables `odoins simulate` writes as CSV (same
/// columns, same values) and its JSON and TOML files' contents.
#[derive(Debug, Clone)]
pub struct Simulated {
    /// `imu.csv`: `t_s`, `dtheta_{x,y,z}_rad`, `dv_{x,y,z}_mps` (RFU).
    pub imu: Table,
    /// `odo.csv`: `t_s`, `speed_mps`, `dist_m`.
    pub odo: Table,
    /// `truth.csv`: [`io::TRUTH_HEADER`]'s columns.
    pub truth: Table,
    /// `truth.json`: the true sensor parameters.
    pub truth_params_json: String,
    /// `sensors.toml` as JSON (the data sheet to align with).
    pub sensors_json: String,
    /// `scenario.toml`.
    pub scenario_toml: String,
}

/// The scenario of a TOML text (named `name` in errors), or the embedded default.
pub fn scenario(config: Option<(&str, &str)>) -> Result<Scenario, ApiError> {
    let Some((text, name)) = config else {
        return Ok(Scenario::paper_table1());
    };
    Scenario::from_toml_str(text)
        .and_then(|sc| sc.validate().map(|()| sc))
        .map_err(|e: SimError| ApiError::input(format!("{name}: {e}")))
}

/// `odoins simulate` in memory: the scenario `config` (TOML text and its name;
/// `None`: the embedded paper_table1) with noise seed `seed`.
pub fn simulate(config: Option<(&str, &str)>, seed: u64) -> Result<Simulated, ApiError> {
    let sc = scenario(config)?;
    let sim = odoins_sim::simulate(&sc, seed).map_err(|e| ApiError::input(e.to_string()))?;
    let col = |f: &dyn Fn(usize) -> f64, n: usize| (0..n).map(f).collect::<Vec<f64>>();
    let n = sim.imu.len();
    let imu = &sim.imu;
    let names: Vec<&str> = io::IMU_HEADER.split(',').collect();
    let imu_cols: [Vec<f64>; 7] = [
        col(&|i| imu[i].t_s, n),
        col(&|i| imu[i].dtheta_b.x(), n),
        col(&|i| imu[i].dtheta_b.y(), n),
        col(&|i| imu[i].dtheta_b.z(), n),
        col(&|i| imu[i].dv_b.x(), n),
        col(&|i| imu[i].dv_b.y(), n),
        col(&|i| imu[i].dv_b.z(), n),
    ];
    let mut imu_t = Table::new("imu");
    for (name, c) in names.iter().zip(imu_cols) {
        imu_t = imu_t.with(*name, c);
    }
    let o = &sim.odo;
    let m = o.len();
    let odo_t = Table::new("odo")
        .with("t_s", col(&|i| o[i].t_s, m))
        .with("speed_mps", col(&|i| o[i].speed_mps, m))
        .with("dist_m", col(&|i| o[i].dist_m, m));
    let tr = &sim.truth;
    let k = tr.len();
    let truth_cols: [Vec<f64>; 10] = [
        col(&|i| tr[i].t_s, k),
        col(&|i| tr[i].pos.lat_rad.to_degrees(), k),
        col(&|i| tr[i].pos.lon_rad.to_degrees(), k),
        col(&|i| tr[i].pos.height_m, k),
        col(&|i| tr[i].v_n.to_array()[0], k),
        col(&|i| tr[i].v_n.to_array()[1], k),
        col(&|i| tr[i].v_n.to_array()[2], k),
        col(&|i| tr[i].attitude.pitch_rad.to_degrees(), k),
        col(&|i| tr[i].attitude.roll_rad.to_degrees(), k),
        col(&|i| tr[i].attitude.heading_deg_0_360(), k),
    ];
    let mut truth_t = Table::new("truth");
    for (name, c) in io::TRUTH_HEADER.split(',').zip(truth_cols) {
        truth_t = truth_t.with(name, c);
    }
    Ok(Simulated {
        imu: imu_t,
        odo: odo_t,
        truth: truth_t,
        truth_params_json: serde_json::to_string_pretty(&sim.truth_params)
            .expect("plain data serialises"),
        sensors_json: sensors_json(&sc),
        scenario_toml: sc.to_toml_string(),
    })
}

/// The sensors data sheet of a scenario (`sensors.toml` of `odoins simulate`) as JSON.
pub fn sensors_json(sc: &Scenario) -> String {
    serde_json::to_string(&pipeline::sensors_for_scenario(sc)).expect("plain data serialises")
}

/// A sensors specification given as JSON (e.g. a Python dict) as TOML text, the
/// form the sensors reader takes; `null` values are left out (absent keys).
pub fn sensors_toml_from_json(json: &str, name: &str) -> Result<String, ApiError> {
    fn convert(v: serde_json::Value) -> Option<toml::Value> {
        use serde_json::Value as J;
        Some(match v {
            J::Null => return None,
            J::Bool(b) => toml::Value::Boolean(b),
            J::Number(n) => match n.as_i64() {
                Some(i) => toml::Value::Integer(i),
                None => toml::Value::Float(n.as_f64()?),
            },
            J::String(s) => toml::Value::String(s),
            J::Array(a) => toml::Value::Array(a.into_iter().filter_map(convert).collect()),
            J::Object(o) => toml::Value::Table(
                o.into_iter()
                    .filter_map(|(k, v)| convert(v).map(|v| (k, v)))
                    .collect(),
            ),
        })
    }
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| ApiError::input(format!("{name}: {e}")))?;
    match convert(value) {
        Some(toml::Value::Table(t)) => {
            toml::to_string(&t).map_err(|e| ApiError::input(format!("{name}: {e}")))
        }
        _ => Err(ApiError::input(format!(
            "{name}: must be a mapping of sections ([location], [noise], [columns], [units], [input])"
        ))),
    }
}

/// The unit suffix and the factor from the filter's SI value of a state to it:
/// the report's units (deg, °/h, µg, arcmin), SI otherwise.
fn unit_of(s: State) -> (&'static str, f64) {
    match s {
        State::PhiE | State::PhiN | State::PhiU => ("_deg", 1f64.to_degrees()),
        State::VelE | State::VelN | State::VelU => ("_mps", 1.0),
        State::GyroBiasX | State::GyroBiasY | State::GyroBiasZ => {
            ("_deg_per_h", 1.0 / RADPS_PER_DEG_PER_H)
        }
        State::AccelBiasX | State::AccelBiasY | State::AccelBiasZ => ("_ug", 1.0 / MPS2_PER_UG),
        State::LeverX | State::LeverY | State::LeverZ => ("_m", 1.0),
        State::ScaleK => ("", 1.0),
        State::AlphaX | State::AlphaY | State::AlphaZ => ("_arcmin", 1.0 / RAD_PER_ARCMIN),
    }
}

/// The columns of [`history_table`], in order:
///
/// - `t_s`: seconds from the start of the drive (the first IMU interval's start);
///   `t_input_s`: the same epoch on the input's time base;
/// - `pitch_deg, roll_deg, heading_deg` (heading in [0, 360)), the IMU body's
///   attitude; `v_e_mps, v_n_mps, v_u_mps`;
/// - the estimated sensor states in the report's units: `gyro_bias_{x,y,z}_deg_per_h`,
///   `accel_bias_{x,y,z}_ug`, `lever_arm_{x,y,z}_m`, `odometer_scale_k`,
///   `alpha_x_arcmin`, `alpha_z_arcmin`;
/// - `sigma_<state>` for each of the filter's error states (`idx::NAMES`, e.g.
///   `sigma_phi_u_deg` is the 1σ of the heading tilt error about Up,
///   `sigma_b_gx_deg_per_h`, `sigma_k`, `sigma_alpha_z_arcmin`) from the
///   covariance's diagonal; the attitude σ are of the navigation-frame tilt errors
///   φ_E, φ_N, φ_U, not of pitch/roll/heading (the report maps those through the
///   full covariance, which a history row does not keep).
///
/// Not in a row (the filter's [`HistoryRow`] does not carry them): position,
/// innovations and NIS, the health checks' running values, the segment type.
pub fn history_columns() -> Vec<String> {
    let mut v: Vec<String> = [
        "t_s",
        "t_input_s",
        "pitch_deg",
        "roll_deg",
        "heading_deg",
        "v_e_mps",
        "v_n_mps",
        "v_u_mps",
        "gyro_bias_x_deg_per_h",
        "gyro_bias_y_deg_per_h",
        "gyro_bias_z_deg_per_h",
        "accel_bias_x_ug",
        "accel_bias_y_ug",
        "accel_bias_z_ug",
        "lever_arm_x_m",
        "lever_arm_y_m",
        "lever_arm_z_m",
        "odometer_scale_k",
        "alpha_x_arcmin",
        "alpha_z_arcmin",
    ]
    .map(str::to_owned)
    .to_vec();
    for s in idx::STATES {
        v.push(format!("sigma_{}{}", s.name(), unit_of(s).0));
    }
    v
}

/// The filter's history as a table with the columns of [`history_columns`];
/// `t0_s` is [`Aligned::t0_s`].
pub fn history_table(rows: &[HistoryRow], t0_s: f64) -> Table {
    let to_deg_h = 1.0 / RADPS_PER_DEG_PER_H;
    let to_ug = 1.0 / MPS2_PER_UG;
    let names = history_columns();
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(rows.len()); names.len()];
    for r in rows {
        let a = &r.attitude;
        let mut vals = vec![
            r.t_s,
            t0_s + r.t_s,
            a.pitch_rad.to_degrees(),
            a.roll_rad.to_degrees(),
            a.heading_deg_0_360(),
        ];
        vals.extend(r.v_n_mps);
        vals.extend(r.gyro_bias_b_radps.map(|v| v * to_deg_h));
        vals.extend(r.accel_bias_b_mps2.map(|v| v * to_ug));
        vals.extend(r.lever_arm_b_m);
        vals.push(r.k);
        vals.push(r.alpha_x_rad / RAD_PER_ARCMIN);
        vals.push(r.alpha_z_rad / RAD_PER_ARCMIN);
        for (i, s) in idx::STATES.iter().enumerate() {
            vals.push(r.sigma[i] * unit_of(*s).1);
        }
        for (c, v) in cols.iter_mut().zip(vals) {
            c.push(v);
        }
    }
    Table {
        name: "history".to_owned(),
        columns: names.into_iter().zip(cols).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::DriveSource;

    #[test]
    fn tables_reach_the_reader_bit_for_bit_and_name_themselves_in_errors() {
        let sim = simulate(None, 3).expect("default scenario");
        let s = Sensors::Toml {
            text: sensors_toml_from_json(&sim.sensors_json, "sensors").expect("valid"),
            name: "sensors".to_owned(),
        };
        let input = read_input(&sim.imu, &sim.odo, &s, &InputOptions::default()).expect("reads");
        assert!(!input.drive.info.imu_resampled && !input.drive.info.odo_resampled);
        assert!(input.settings.sensors_file_given);
        // The first sample is the first row, unchanged.
        let mut first = None;
        DriveSource::<IoError>::pass(&input.drive, 1, &mut |s| {
            first = Some(*s);
            Ok(())
        })
        .expect("one sample");
        let first = first.expect("a sample");
        let want = sim.imu.column("dtheta_x_rad").expect("column")[0];
        assert_eq!(first.imu().dtheta_b.x().to_bits(), want.to_bits());

        let mut bad = sim.imu.clone();
        bad.columns[2].1[5] = f64::NAN;
        let e = read_input(&bad, &sim.odo, &s, &InputOptions::default())
            .err()
            .expect("NaN refused")
            .to_string();
        assert!(
            e.starts_with("imu: line 7, field `dtheta_y_rad`") && !e.contains("odoins-api"),
            "{e}"
        );
        let short = Table::new("odo")
            .with("t_s", vec![1.0, 2.0])
            .with("speed_mps", vec![0.0]);
        let e = read_input(&sim.imu, &short, &s, &InputOptions::default())
            .err()
            .expect("ragged refused");
        assert!(
            e.is_bad_input() && e.to_string().contains("`speed_mps` has 1 rows"),
            "{e}"
        );
    }

    #[test]
    fn history_columns_match_the_rows_and_end_at_the_report() {
        let sim = simulate(None, 1).expect("default scenario");
        let sensors = Sensors::Toml {
            text: sensors_toml_from_json(&sim.sensors_json, "sensors").expect("valid"),
            name: "sensors".to_owned(),
        };
        let out = align(&sim.imu, &sim.odo, &sensors, &AlignOptions::default()).expect("aligns");
        let h = history_table(&out.history, out.t0_s);
        assert_eq!(h.columns.len(), history_columns().len());
        assert!(h.rows() >= 590, "{} rows", h.rows());
        let last = |c: &str| *h.column(c).expect(c).last().expect("rows");
        let e = &out.report.estimates;
        assert!((last("odometer_scale_k") - e.odometer_scale_k).abs() < 1e-6);
        let sk = e.sigma_odometer_scale_k.expect("σ");
        assert!(
            (last("sigma_k") - sk).abs() < 0.01 * sk,
            "{} vs {sk}",
            last("sigma_k")
        );
    }
}
