//! CSV readers and writers for recorded drives, and the rule that puts an
//! IMU log and an asynchronous odometer log onto one sample grid.
//!
//! # Schema (shared by `odoins simulate` output and `odoins align` input)
//!
//! - `imu.csv`: `t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps`.
//!   Row k holds the integrals over `(t_{k−1}, t_k]`; the first row is at `t = 1/fs`.
//!   Instead of increments a file may hold rates `gyro_{x,y,z}_radps, acc_{x,y,z}_mps2`
//!   (instantaneous samples at `t_k`). Columns are found by name, in any order;
//!   extra columns are ignored. Axes are declared with [`ImuAxes`] (default rfu).
//! - `odo.csv`: `t_s,speed_mps,dist_m`: speed reading at `t_k` and the distance travelled
//!   over `(t_{k−1}, t_k]`. A file may give only `speed_mps` (used when present), only
//!   the increments `dist_m`, or only a cumulative distance `cum_dist_m`.
//!
//! # Time-base rule
//!
//! The nominal IMU interval is the **median** of the timestamp differences; if the rate
//! `1/median` is within 1e-6 (relative) of a whole number of hertz it is snapped to it.
//! - If every IMU interval is within 1e-6 (relative) of nominal and the file holds
//!   increments, the rows are used as they are (so `simulate` → `align` is bit-exact).
//! - Otherwise (jitter, or rates) the IMU is resampled: the cumulative integral of the
//!   increments (or the trapezoid integral of the rates) is interpolated linearly at a
//!   uniform grid and differenced.
//! - The odometer is used as is when its timestamps coincide with the IMU grid; otherwise
//!   its cumulative distance (given, summed from increments, or the trapezoid integral of
//!   speed) is interpolated at the grid, and the speed of each IMU interval is
//!   `Δdistance / dt` (the mean speed over the interval).
//! - The drive is the overlap of the two time ranges; no overlap is an error.
//! - An interval longer than [`GAP_FACTOR`] × nominal is a gap and an error (the pipeline
//!   assumes one continuous drive).

use std::io::{Read, Write};

use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

/// Largest plausible angular rate (rad/s); larger values usually mean deg/s given as rad/s.
pub const MAX_RATE_RADPS: f64 = 10.0;
/// Largest plausible specific force (m/s²), 20 g.
pub const MAX_SPECIFIC_FORCE_MPS2: f64 = 20.0 * 9.80665;
/// Largest plausible land-vehicle speed (m/s); larger usually means km/h given as m/s.
pub const MAX_SPEED_MPS: f64 = 100.0;
/// An interval longer than this many nominal intervals is a gap.
pub const GAP_FACTOR: f64 = 5.0;
/// The shortest usable overlap of IMU and odometer, in IMU samples.
pub const MIN_OVERLAP_SAMPLES: usize = 10;

/// Bad input or a file that cannot be read or written. Every variant names the file;
/// row-level variants name the line (1-based, the header is line 1) and the field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The CSV structure is broken (e.g. a row with the wrong number of fields).
    #[error("{path}: line {line}: malformed CSV: {message}")]
    Csv {
        /// The file.
        path: String,
        /// The line (0 if unknown).
        line: u64,
        /// What the CSV parser said.
        message: String,
    },
    /// The file has no header.
    #[error("{path}: the file is empty (expected a header line)")]
    Empty {
        /// The file.
        path: String,
    },
    /// The file has a header but no data rows.
    #[error("{path}: the file has a header but no data rows")]
    NoRows {
        /// The file.
        path: String,
    },
    /// A required column is missing (or renamed).
    #[error("{path}: line 1: missing column `{column}` (expected {expected}; found: {found})")]
    MissingColumn {
        /// The file.
        path: String,
        /// The first missing column.
        column: String,
        /// What the reader accepts.
        expected: String,
        /// The header that was found.
        found: String,
    },
    /// A field does not parse as a number.
    #[error("{path}: line {line}, field `{field}`: cannot parse {text:?} as a number")]
    NotANumber {
        /// The file.
        path: String,
        /// The line.
        line: u64,
        /// The column name.
        field: String,
        /// The text found.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("{path}: line {line}, field `{field}`: value {value} is not finite")]
    NotFinite {
        /// The file.
        path: String,
        /// The line.
        line: u64,
        /// The column name.
        field: String,
        /// The value.
        value: f64,
    },
    /// A timestamp is not after the previous one.
    #[error(
        "{path}: line {line}, field `{field}`: time {next_s} s is not after the previous row's {prev_s} s (timestamps must increase strictly)"
    )]
    NonMonotonicTime {
        /// The file.
        path: String,
        /// The line of the offending row.
        line: u64,
        /// The time column.
        field: String,
        /// Previous time (s).
        prev_s: f64,
        /// This row's time (s).
        next_s: f64,
    },
    /// A gap in the timestamps.
    #[error(
        "{path}: line {line}, field `{field}`: gap of {gap_s} s after t = {prev_s} s (nominal interval {nominal_s} s; more than {GAP_FACTOR}× nominal)"
    )]
    Gap {
        /// The file.
        path: String,
        /// The line after the gap.
        line: u64,
        /// The time column.
        field: String,
        /// Time before the gap (s).
        prev_s: f64,
        /// Length of the gap (s).
        gap_s: f64,
        /// Nominal interval (s).
        nominal_s: f64,
    },
    /// A value beyond what a land vehicle can produce.
    #[error(
        "{path}: line {line}, field `{field}`: {quantity} {value} {unit} exceeds the plausible limit {limit} {unit} ({hint})"
    )]
    Implausible {
        /// The file.
        path: String,
        /// The line.
        line: u64,
        /// The column name.
        field: String,
        /// What was checked (e.g. "angular rate").
        quantity: &'static str,
        /// The magnitude found.
        value: f64,
        /// The limit.
        limit: f64,
        /// Unit of value and limit.
        unit: &'static str,
        /// A likely cause.
        hint: &'static str,
    },
    /// The IMU and odometer time ranges do not overlap (enough).
    #[error(
        "{imu_path} covers [{imu_start_s}, {imu_end_s}] s and {odo_path} covers [{odo_start_s}, {odo_end_s}] s: they do not overlap by at least {MIN_OVERLAP_SAMPLES} IMU samples"
    )]
    NoOverlap {
        /// The IMU file.
        imu_path: String,
        /// IMU start (s).
        imu_start_s: f64,
        /// IMU end (s).
        imu_end_s: f64,
        /// The odometer file.
        odo_path: String,
        /// Odometer start (s).
        odo_start_s: f64,
        /// Odometer end (s).
        odo_end_s: f64,
    },
    /// A file needs at least two rows to define a time base.
    #[error("{path}: need at least 2 data rows to define a sample interval, found {rows}")]
    TooFewRows {
        /// The file.
        path: String,
        /// Rows found.
        rows: usize,
    },
    /// An `--imu-axes` string that is not a right-handed permutation of r/l, f/b, u/d.
    #[error(
        "IMU axes {axes:?}: {reason} (give three letters, one of r/l, one of f/b, one of u/d, right-handed, e.g. rfu, frd, flu)"
    )]
    BadAxes {
        /// The string given.
        axes: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The sensors TOML file is invalid.
    #[error("{path}: {message}")]
    Toml {
        /// The file.
        path: String,
        /// What the TOML parser said (it names line and key).
        message: String,
    },
}

impl IoError {
    fn file(path: &str, source: std::io::Error) -> Self {
        Self::File {
            path: path.to_owned(),
            source,
        }
    }
}

/// How the file's IMU axes map onto right-forward-up: for each file axis (x, y, z),
/// which RFU axis it points along and with which sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImuAxes {
    /// For file axis i: (RFU index, sign).
    map: [(usize, i8); 3],
}

impl ImuAxes {
    /// Right-forward-up: the identity.
    pub const RFU: Self = Self {
        map: [(0, 1), (1, 1), (2, 1)],
    };

    /// Parses three letters from `r/l`, `f/b`, `u/d` naming where file x, y, z point
    /// (e.g. `frd`: x forward, y right, z down). Left-handed triads are rejected.
    pub fn parse(s: &str) -> Result<Self, IoError> {
        let bad = |reason| IoError::BadAxes {
            axes: s.to_owned(),
            reason,
        };
        let letters: Vec<char> = s.to_ascii_lowercase().chars().collect();
        if letters.len() != 3 {
            return Err(bad("not three letters"));
        }
        let mut map = [(0usize, 1i8); 3];
        let mut seen = [false; 3];
        for (i, c) in letters.iter().enumerate() {
            let (axis, sign) = match c {
                'r' => (0, 1),
                'l' => (0, -1),
                'f' => (1, 1),
                'b' => (1, -1),
                'u' => (2, 1),
                'd' => (2, -1),
                _ => return Err(bad("a letter is not one of r l f b u d")),
            };
            if seen[axis] {
                return Err(bad("an axis is named twice"));
            }
            seen[axis] = true;
            map[i] = (axis, sign);
        }
        let axes = Self { map };
        if axes.determinant() < 0.0 {
            return Err(bad("the triad is left-handed"));
        }
        Ok(axes)
    }

    fn matrix(&self) -> [[f64; 3]; 3] {
        // m[rfu][file]
        let mut m = [[0.0; 3]; 3];
        for (i, &(axis, sign)) in self.map.iter().enumerate() {
            m[axis][i] = f64::from(sign);
        }
        m
    }

    fn determinant(&self) -> f64 {
        let m = self.matrix();
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// A file-axis vector expressed in right-forward-up.
    pub fn to_rfu(&self, v: [f64; 3]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (i, &(axis, sign)) in self.map.iter().enumerate() {
            out[axis] = f64::from(sign) * v[i];
        }
        out
    }
}

impl Default for ImuAxes {
    fn default() -> Self {
        Self::RFU
    }
}

/// Column names the readers look for; defaults follow the schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    /// Time column of both files (default `t_s`).
    pub time: String,
    /// Odometer speed column (default `speed_mps`).
    pub speed: String,
}

impl Default for Columns {
    fn default() -> Self {
        Self {
            time: "t_s".to_owned(),
            speed: "speed_mps".to_owned(),
        }
    }
}

/// Whether IMU rows are increments over the preceding interval or instantaneous rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuKind {
    /// `dtheta_*_rad, dv_*_mps`.
    Increments,
    /// `gyro_*_radps, acc_*_mps2`.
    Rates,
}

/// An IMU log as read, in right-forward-up axes.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuLog {
    /// File name (for messages).
    pub path: String,
    /// Increments or rates.
    pub kind: ImuKind,
    /// Timestamps (s), strictly increasing.
    pub t_s: Vec<f64>,
    /// Gyro column per row: Δθ (rad) or ω (rad/s), RFU.
    pub gyro: Vec<[f64; 3]>,
    /// Accelerometer column per row: Δv (m/s) or f (m/s²), RFU.
    pub accel: Vec<[f64; 3]>,
    /// Source line of each row.
    pub line: Vec<u64>,
}

/// What an odometer log holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdoKind {
    /// Speed samples (m/s).
    Speed,
    /// Cumulative distance (m).
    Distance,
    /// Distance over the preceding interval (m).
    DistanceIncrement,
}

/// An odometer log as read.
#[derive(Debug, Clone, PartialEq)]
pub struct OdoLog {
    /// File name (for messages).
    pub path: String,
    /// Which quantity `value` holds.
    pub kind: OdoKind,
    /// Timestamps (s), strictly increasing.
    pub t_s: Vec<f64>,
    /// Speed (m/s), cumulative distance or distance increment (m).
    pub value: Vec<f64>,
    /// Source line of each row.
    pub line: Vec<u64>,
}

/// A drive on one uniform grid: sample k covers `(t0 + k dt, t0 + (k+1) dt]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// IMU rate (Hz); `dt = 1 / rate_hz`.
    pub rate_hz: f64,
    /// Start of the first interval (s).
    pub t0_s: f64,
    /// IMU increments, RFU body frame.
    pub imu: Vec<ImuIncrement>,
    /// Mean odometer speed over each interval (m/s).
    pub odo_speed_mps: Vec<f64>,
    /// Whether the IMU had to be resampled.
    pub imu_resampled: bool,
    /// Whether the odometer had to be resampled.
    pub odo_resampled: bool,
}

impl Drive {
    /// The validated sample interval.
    pub fn interval(&self) -> SampleInterval {
        SampleInterval::from_hz(self.rate_hz).expect("rate validated when the drive was built")
    }
}

/// A header and the chosen numeric columns of a CSV file, parsed row by row into
/// columns (one reused record, no per-row allocation).
struct Table {
    /// Source line of each data row.
    lines: Vec<u64>,
    /// The chosen columns, in the order they were chosen.
    cols: Vec<Vec<f64>>,
}

/// The header of a CSV file, for choosing columns.
struct Header<'a> {
    path: &'a str,
    names: Vec<String>,
}

impl Header<'_> {
    fn has(&self, name: &str) -> bool {
        self.names.iter().any(|h| h == name)
    }

    fn index(&self, name: &str, expected: &str) -> Result<usize, IoError> {
        self.names
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| IoError::MissingColumn {
                path: self.path.to_owned(),
                column: name.to_owned(),
                expected: expected.to_owned(),
                found: self.names.join(","),
            })
    }
}

/// Reads `reader`; `pick` looks at the header and names the column indices to parse
/// (the first must be the time column, checked strictly increasing).
fn read_table<T>(
    reader: impl Read,
    path: &str,
    pick: impl FnOnce(&Header<'_>) -> Result<(Vec<usize>, T), IoError>,
) -> Result<(Table, T), IoError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let csv_err = |e: csv::Error| {
        let line = e.position().map_or(0, csv::Position::line);
        match e.into_kind() {
            csv::ErrorKind::Io(source) => IoError::file(path, source),
            kind => IoError::Csv {
                path: path.to_owned(),
                line,
                message: csv_kind_message(&kind),
            },
        }
    };
    let names: Vec<String> = rdr
        .headers()
        .map_err(csv_err)?
        .iter()
        .map(str::to_owned)
        .collect();
    if names.is_empty() || names.iter().all(String::is_empty) {
        return Err(IoError::Empty {
            path: path.to_owned(),
        });
    }
    let header = Header { path, names };
    let (idx, extra) = pick(&header)?;
    let mut cols: Vec<Vec<f64>> = idx.iter().map(|_| Vec::new()).collect();
    let mut lines = Vec::new();
    let mut rec = csv::ByteRecord::new();
    while rdr.read_byte_record(&mut rec).map_err(csv_err)? {
        let line = rec.position().map_or(0, csv::Position::line);
        if rec.len() == 1 && rec.get(0) == Some(b"") {
            continue;
        }
        for (c, &i) in cols.iter_mut().zip(&idx) {
            c.push(number(
                path,
                &header.names[i],
                line,
                rec.get(i).unwrap_or(b""),
            )?);
        }
        lines.push(line);
    }
    if lines.is_empty() {
        return Err(IoError::NoRows {
            path: path.to_owned(),
        });
    }
    let t = &cols[0];
    for k in 1..t.len() {
        if t[k] <= t[k - 1] {
            return Err(IoError::NonMonotonicTime {
                path: path.to_owned(),
                line: lines[k],
                field: header.names[idx[0]].clone(),
                prev_s: t[k - 1],
                next_s: t[k],
            });
        }
    }
    Ok((Table { lines, cols }, extra))
}

fn number(path: &str, field: &str, line: u64, bytes: &[u8]) -> Result<f64, IoError> {
    let text = std::str::from_utf8(bytes).unwrap_or("");
    let value: f64 = text.parse().map_err(|_| IoError::NotANumber {
        path: path.to_owned(),
        line,
        field: field.to_owned(),
        text: String::from_utf8_lossy(bytes).into_owned(),
    })?;
    if !value.is_finite() {
        return Err(IoError::NotFinite {
            path: path.to_owned(),
            line,
            field: field.to_owned(),
            value,
        });
    }
    Ok(value)
}

fn csv_kind_message(kind: &csv::ErrorKind) -> String {
    match kind {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields where the header has {expected_len}"),
        csv::ErrorKind::Utf8 { err, .. } => format!("invalid UTF-8 ({err})"),
        other => format!("{other:?}"),
    }
}

const INC_COLS: [&str; 6] = [
    "dtheta_x_rad",
    "dtheta_y_rad",
    "dtheta_z_rad",
    "dv_x_mps",
    "dv_y_mps",
    "dv_z_mps",
];
const RATE_COLS: [&str; 6] = [
    "gyro_x_radps",
    "gyro_y_radps",
    "gyro_z_radps",
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
];

/// Reads an IMU log (increments or rates, found by column name) and maps its axes to RFU.
pub fn read_imu(
    reader: impl Read,
    path: &str,
    columns: &Columns,
    axes: ImuAxes,
) -> Result<ImuLog, IoError> {
    let expected = format!(
        "`{}` and either {} or {}",
        columns.time,
        INC_COLS.join(","),
        RATE_COLS.join(",")
    );
    let (table, (kind, names)) = read_table(reader, path, |h| {
        let (kind, names) = if h.has(RATE_COLS[0]) && !h.has(INC_COLS[0]) {
            (ImuKind::Rates, RATE_COLS)
        } else {
            (ImuKind::Increments, INC_COLS)
        };
        let mut idx = vec![h.index(&columns.time, &expected)?];
        for name in names {
            idx.push(h.index(name, &expected)?);
        }
        Ok((idx, (kind, names)))
    })?;
    let c = &table.cols;
    let n = table.lines.len();
    let gyro: Vec<[f64; 3]> = (0..n)
        .map(|k| axes.to_rfu([c[1][k], c[2][k], c[3][k]]))
        .collect();
    let accel: Vec<[f64; 3]> = (0..n)
        .map(|k| axes.to_rfu([c[4][k], c[5][k], c[6][k]]))
        .collect();
    let Table {
        lines: line, cols, ..
    } = table;
    let t_s = cols
        .into_iter()
        .next()
        .expect("the time column is always chosen");
    let nominal = time_base(path, &columns.time, &t_s, &line)?;
    let log = ImuLog {
        path: path.to_owned(),
        kind,
        t_s,
        gyro,
        accel,
        line,
    };
    check_imu_magnitudes(&log, &names, nominal)?;
    Ok(log)
}

/// The common time-base checks of a log: at least two rows, no gaps; returns
/// the nominal interval (s).
fn time_base(path: &str, time_col: &str, t_s: &[f64], line: &[u64]) -> Result<f64, IoError> {
    if t_s.len() < 2 {
        return Err(IoError::TooFewRows {
            path: path.to_owned(),
            rows: t_s.len(),
        });
    }
    let nominal = nominal_interval(t_s);
    check_gaps(path, time_col, t_s, line, nominal)?;
    Ok(nominal)
}

/// Reads an odometer log: `speed` column (name from [`Columns::speed`]) if present,
/// else distance increments `dist_m`, else cumulative distance `cum_dist_m`.
pub fn read_odo(reader: impl Read, path: &str, columns: &Columns) -> Result<OdoLog, IoError> {
    let expected = format!(
        "`{}` and one of `{}`, `dist_m`, `cum_dist_m`",
        columns.time, columns.speed
    );
    let (table, (kind, name)) = read_table(reader, path, |h| {
        let (kind, name) = if h.has(&columns.speed) {
            (OdoKind::Speed, columns.speed.clone())
        } else if h.has("dist_m") {
            (OdoKind::DistanceIncrement, "dist_m".to_owned())
        } else if h.has("cum_dist_m") {
            (OdoKind::Distance, "cum_dist_m".to_owned())
        } else {
            (OdoKind::Speed, columns.speed.clone())
        };
        let idx = vec![
            h.index(&columns.time, &expected)?,
            h.index(&name, &expected)?,
        ];
        Ok((idx, (kind, name)))
    })?;
    let Table {
        lines: line, cols, ..
    } = table;
    let mut cols = cols.into_iter();
    let t_s = cols.next().expect("the time column is always chosen");
    let value = cols.next().expect("the value column is always chosen");
    let nominal = time_base(path, &columns.time, &t_s, &line)?;
    let log = OdoLog {
        path: path.to_owned(),
        kind,
        t_s,
        value,
        line,
    };
    // Speed plausibility, from whichever quantity the file holds.
    for k in 0..log.t_s.len() {
        let speed = match kind {
            OdoKind::Speed => log.value[k].abs(),
            OdoKind::Distance if k > 0 => {
                (log.value[k] - log.value[k - 1]).abs() / (log.t_s[k] - log.t_s[k - 1])
            }
            OdoKind::DistanceIncrement if k > 0 => {
                log.value[k].abs() / (log.t_s[k] - log.t_s[k - 1])
            }
            OdoKind::DistanceIncrement => log.value[k].abs() / nominal,
            OdoKind::Distance => 0.0,
        };
        if speed > MAX_SPEED_MPS {
            return Err(IoError::Implausible {
                path: log.path.clone(),
                line: log.line[k],
                field: name.to_owned(),
                quantity: "speed",
                value: speed,
                limit: MAX_SPEED_MPS,
                unit: "m/s",
                hint: "km/h given as m/s?",
            });
        }
    }
    Ok(log)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The nominal interval of strictly increasing timestamps (median rule, snapped to
/// whole hertz within 1e-6). Needs at least two timestamps.
pub fn nominal_interval(t_s: &[f64]) -> f64 {
    let d: Vec<f64> = t_s.windows(2).map(|w| w[1] - w[0]).collect();
    let dt = median(d);
    let rate = 1.0 / dt;
    let whole = rate.round();
    if whole >= 1.0 && (rate - whole).abs() <= 1e-6 * rate {
        1.0 / whole
    } else {
        dt
    }
}

fn check_gaps(
    path: &str,
    field: &str,
    t: &[f64],
    line: &[u64],
    nominal: f64,
) -> Result<(), IoError> {
    for k in 1..t.len() {
        let gap = t[k] - t[k - 1];
        if gap > GAP_FACTOR * nominal {
            return Err(IoError::Gap {
                path: path.to_owned(),
                line: line[k],
                field: field.to_owned(),
                prev_s: t[k - 1],
                gap_s: gap,
                nominal_s: nominal,
            });
        }
    }
    Ok(())
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn check_imu_magnitudes(log: &ImuLog, names: &[&str; 6], nominal: f64) -> Result<(), IoError> {
    for k in 0..log.t_s.len() {
        let scale = match log.kind {
            ImuKind::Rates => 1.0,
            ImuKind::Increments if k > 0 => 1.0 / (log.t_s[k] - log.t_s[k - 1]),
            ImuKind::Increments => 1.0 / nominal,
        };
        let (w, f) = (norm(log.gyro[k]) * scale, norm(log.accel[k]) * scale);
        let implausible = |field: &str, quantity, value, limit, unit, hint| IoError::Implausible {
            path: log.path.clone(),
            line: log.line[k],
            field: field.to_owned(),
            quantity,
            value,
            limit,
            unit,
            hint,
        };
        if w > MAX_RATE_RADPS {
            let field = names[..3].join("|");
            return Err(implausible(
                &field,
                "angular rate",
                w,
                MAX_RATE_RADPS,
                "rad/s",
                "deg/s given as rad/s?",
            ));
        }
        if f > MAX_SPECIFIC_FORCE_MPS2 {
            let field = names[3..].join("|");
            return Err(implausible(
                &field,
                "specific force",
                f,
                MAX_SPECIFIC_FORCE_MPS2,
                "m/s²",
                "mm/s² or a wrong unit?",
            ));
        }
    }
    Ok(())
}

/// The segment of increasing knots `t` holding `x` and the weight within it
/// (clamped to the ends), advancing the cursor `j` (x must not decrease between calls).
fn locate(t: &[f64], x: f64, j: &mut usize) -> (usize, f64) {
    while *j + 2 < t.len() && t[*j + 1] < x {
        *j += 1;
    }
    let (t0, t1) = (t[*j], t[*j + 1]);
    (*j, ((x - t0) / (t1 - t0)).clamp(0.0, 1.0))
}

/// The integral from `t[0]` to `x` of the piecewise-linear interpolant of `rate`, given its
/// cumulative trapezoid integral `cum` at the knots: exact for a rate linear between knots,
/// where interpolating `cum` linearly would not be.
fn integral_at(t: &[f64], rate: &[f64], cum: &[f64], x: f64, j: &mut usize) -> f64 {
    let (seg, w) = locate(t, x, j);
    let h = w * (t[seg + 1] - t[seg]);
    cum[seg] + h * (rate[seg] + 0.5 * w * (rate[seg + 1] - rate[seg]))
}

fn interp(t: &[f64], y: &[f64], x: f64, j: &mut usize) -> f64 {
    let (seg, w) = locate(t, x, j);
    y[seg] + w * (y[seg + 1] - y[seg])
}

/// Puts an IMU log and an odometer log onto one uniform grid (the module's time-base rule).
pub fn synchronise(imu: &ImuLog, odo: &OdoLog) -> Result<Drive, IoError> {
    let dt = nominal_interval(&imu.t_s);
    let rate_hz = 1.0 / dt;
    let n = imu.t_s.len();
    let uniform = imu.kind == ImuKind::Increments
        && (1..n).all(|k| ((imu.t_s[k] - imu.t_s[k - 1]) - dt).abs() <= 1e-6 * dt);
    // Cumulative IMU integrals at knot times.
    let (imu_knots, cum_g, cum_a) = cumulative_imu(imu, dt);
    let imu_start = imu_knots[0];
    let imu_end = *imu_knots.last().expect("at least two rows");
    let (odo_knots, cum_d) = cumulative_odo(odo, nominal_interval(&odo.t_s));
    // An odometer sampled at the IMU's own epochs covers the IMU's intervals, the first
    // one included (its speed at t_k stands for the interval ending at t_k).
    let same_stamps = uniform
        && odo.kind == OdoKind::Speed
        && odo.t_s.len() == n
        && (0..n).all(|k| (odo.t_s[k] - imu.t_s[k]).abs() <= 1e-6 * dt);
    let odo_start = if same_stamps { imu_start } else { odo_knots[0] };
    let odo_end = *odo_knots.last().expect("at least two rows");
    let start = imu_start.max(odo_start);
    let end = imu_end.min(odo_end);
    let no_overlap = || IoError::NoOverlap {
        imu_path: imu.path.clone(),
        imu_start_s: imu_start,
        imu_end_s: imu_end,
        odo_path: odo.path.clone(),
        odo_start_s: odo_start,
        odo_end_s: odo_end,
    };
    // Timestamps are validated finite, so the span is a number.
    if end - start < MIN_OVERLAP_SAMPLES as f64 * dt {
        return Err(no_overlap());
    }

    let (t0_s, imu_inc, first_k) = if uniform {
        // Rows whose whole interval lies in the overlap, used unchanged.
        let tol = 1e-6 * dt;
        let first = (0..n)
            .find(|&k| imu.t_s[k] - dt >= start - tol)
            .unwrap_or(n);
        let last = (0..n).rev().find(|&k| imu.t_s[k] <= end + tol);
        let rows: Vec<ImuIncrement> = match last {
            Some(last) if last >= first => (first..=last)
                .map(|k| ImuIncrement {
                    dtheta_b: Vec3::<B>::new(imu.gyro[k][0], imu.gyro[k][1], imu.gyro[k][2]),
                    dv_b: Vec3::<B>::new(imu.accel[k][0], imu.accel[k][1], imu.accel[k][2]),
                })
                .collect(),
            _ => Vec::new(),
        };
        (imu.t_s.get(first).map_or(start, |t| t - dt), rows, first)
    } else {
        let count = ((end - start) / dt).floor() as usize;
        let mut rows = Vec::with_capacity(count);
        let (mut j, mut prev_g, mut prev_a) = (0usize, [0.0; 3], [0.0; 3]);
        let gyro_i: [Vec<f64>; 3] =
            std::array::from_fn(|i| imu.gyro.iter().map(|v| v[i]).collect());
        let accel_i: [Vec<f64>; 3] =
            std::array::from_fn(|i| imu.accel.iter().map(|v| v[i]).collect());
        for step in 0..=count {
            let x = start + step as f64 * dt;
            let (seg, w) = locate(&imu_knots, x, &mut j);
            let (g, a) = match imu.kind {
                ImuKind::Increments => {
                    let at = |y: &[f64]| y[seg] + w * (y[seg + 1] - y[seg]);
                    (
                        [at(&cum_g[0]), at(&cum_g[1]), at(&cum_g[2])],
                        [at(&cum_a[0]), at(&cum_a[1]), at(&cum_a[2])],
                    )
                }
                ImuKind::Rates => {
                    let at = |r: &[f64], c: &[f64]| {
                        let mut jj = seg;
                        integral_at(&imu_knots, r, c, x, &mut jj)
                    };
                    (
                        std::array::from_fn(|i| at(&gyro_i[i], &cum_g[i])),
                        std::array::from_fn(|i| at(&accel_i[i], &cum_a[i])),
                    )
                }
            };
            if step > 0 {
                rows.push(ImuIncrement {
                    dtheta_b: Vec3::<B>::new(g[0] - prev_g[0], g[1] - prev_g[1], g[2] - prev_g[2]),
                    dv_b: Vec3::<B>::new(a[0] - prev_a[0], a[1] - prev_a[1], a[2] - prev_a[2]),
                });
            }
            prev_g = g;
            prev_a = a;
        }
        (start, rows, usize::MAX)
    };
    if imu_inc.len() < MIN_OVERLAP_SAMPLES {
        return Err(no_overlap());
    }
    let m = imu_inc.len();
    // Odometer on the same rows, unchanged when it shares the IMU timestamps.
    let synchronous = same_stamps;
    let odo_speed_mps: Vec<f64> = if synchronous {
        odo.value[first_k..first_k + m].to_vec()
    } else {
        let mut j = 0usize;
        let mut dist_at = |x: f64| match odo.kind {
            OdoKind::Speed => integral_at(&odo_knots, &odo.value, &cum_d, x, &mut j),
            OdoKind::Distance | OdoKind::DistanceIncrement => interp(&odo_knots, &cum_d, x, &mut j),
        };
        let mut prev = dist_at(t0_s);
        (1..=m)
            .map(|i| {
                let d = dist_at(t0_s + i as f64 * dt);
                let v = (d - prev) / dt;
                prev = d;
                v
            })
            .collect()
    };
    Ok(Drive {
        rate_hz,
        t0_s,
        imu: imu_inc,
        odo_speed_mps,
        imu_resampled: !uniform,
        odo_resampled: !synchronous,
    })
}

type Cum3 = [Vec<f64>; 3];

fn cumulative_imu(imu: &ImuLog, dt: f64) -> (Vec<f64>, Cum3, Cum3) {
    let n = imu.t_s.len();
    let mut g: Cum3 = Default::default();
    let mut a: Cum3 = Default::default();
    let mut knots = Vec::with_capacity(n + 1);
    match imu.kind {
        ImuKind::Increments => {
            // Row k integrates over (t_{k-1}, t_k]; the first row's interval is one nominal dt.
            knots.push(imu.t_s[0] - dt);
            for i in 0..3 {
                g[i].push(0.0);
                a[i].push(0.0);
            }
            for k in 0..n {
                knots.push(imu.t_s[k]);
                for i in 0..3 {
                    let (pg, pa) = (g[i][k], a[i][k]);
                    g[i].push(pg + imu.gyro[k][i]);
                    a[i].push(pa + imu.accel[k][i]);
                }
            }
        }
        ImuKind::Rates => {
            knots.push(imu.t_s[0]);
            for i in 0..3 {
                g[i].push(0.0);
                a[i].push(0.0);
            }
            for k in 1..n {
                let h = imu.t_s[k] - imu.t_s[k - 1];
                knots.push(imu.t_s[k]);
                for i in 0..3 {
                    let (pg, pa) = (g[i][k - 1], a[i][k - 1]);
                    g[i].push(pg + 0.5 * h * (imu.gyro[k - 1][i] + imu.gyro[k][i]));
                    a[i].push(pa + 0.5 * h * (imu.accel[k - 1][i] + imu.accel[k][i]));
                }
            }
        }
    }
    (knots, g, a)
}

fn cumulative_odo(odo: &OdoLog, nominal: f64) -> (Vec<f64>, Vec<f64>) {
    let n = odo.t_s.len();
    match odo.kind {
        OdoKind::Distance => (odo.t_s.clone(), odo.value.clone()),
        OdoKind::DistanceIncrement => {
            // Row k covers (t_{k-1}, t_k]; the first row's interval is one nominal interval.
            let mut knots = Vec::with_capacity(n + 1);
            let mut d = Vec::with_capacity(n + 1);
            knots.push(odo.t_s[0] - nominal);
            d.push(0.0);
            for k in 0..n {
                knots.push(odo.t_s[k]);
                d.push(d[k] + odo.value[k]);
            }
            (knots, d)
        }
        OdoKind::Speed => {
            let mut d = Vec::with_capacity(n);
            d.push(0.0);
            for k in 1..n {
                let h = odo.t_s[k] - odo.t_s[k - 1];
                let p = d[k - 1];
                d.push(p + 0.5 * h * (odo.value[k - 1] + odo.value[k]));
            }
            (odo.t_s.clone(), d)
        }
    }
}

/// Header of `imu.csv` as written.
pub const IMU_HEADER: &str =
    "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps";
/// Header of `odo.csv` as written.
pub const ODO_HEADER: &str = "t_s,speed_mps,dist_m";
/// Header of `truth.csv` as written.
pub const TRUTH_HEADER: &str =
    "t_s,lat_deg,lon_deg,height_m,v_e_mps,v_n_mps,v_u_mps,pitch_deg,roll_deg,heading_deg";

/// Writes `imu.csv` (increments, RFU). Floats use Rust's shortest round-trip form.
pub fn write_imu(
    mut w: impl Write,
    path: &str,
    t_s: impl IntoIterator<Item = f64>,
    imu: &[ImuIncrement],
) -> Result<(), IoError> {
    let e = |s| IoError::file(path, s);
    writeln!(w, "{IMU_HEADER}").map_err(e)?;
    for (t, s) in t_s.into_iter().zip(imu) {
        let (g, a) = (&s.dtheta_b, &s.dv_b);
        writeln!(
            w,
            "{t:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            g.x(),
            g.y(),
            g.z(),
            a.x(),
            a.y(),
            a.z()
        )
        .map_err(e)?;
    }
    w.flush().map_err(e)
}

/// Writes `odo.csv`.
pub fn write_odo(
    mut w: impl Write,
    path: &str,
    rows: impl IntoIterator<Item = (f64, f64, f64)>,
) -> Result<(), IoError> {
    let e = |s| IoError::file(path, s);
    writeln!(w, "{ODO_HEADER}").map_err(e)?;
    for (t, v, d) in rows {
        writeln!(w, "{t:?},{v:?},{d:?}").map_err(e)?;
    }
    w.flush().map_err(e)
}

/// One row of `truth.csv` (degrees at this edge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Time (s).
    pub t_s: f64,
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Height (m).
    pub height_m: f64,
    /// ENU velocity (m/s).
    pub v_enu_mps: [f64; 3],
    /// Pitch (deg), nose-up.
    pub pitch_deg: f64,
    /// Roll (deg), right-side-down.
    pub roll_deg: f64,
    /// Heading (deg), clockwise from north, [0, 360).
    pub heading_deg: f64,
}

/// Writes `truth.csv`.
pub fn write_truth(
    mut w: impl Write,
    path: &str,
    rows: impl IntoIterator<Item = TruthRow>,
) -> Result<(), IoError> {
    let e = |s| IoError::file(path, s);
    writeln!(w, "{TRUTH_HEADER}").map_err(e)?;
    for r in rows {
        writeln!(
            w,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            r.t_s,
            r.lat_deg,
            r.lon_deg,
            r.height_m,
            r.v_enu_mps[0],
            r.v_enu_mps[1],
            r.v_enu_mps[2],
            r.pitch_deg,
            r.roll_deg,
            r.heading_deg
        )
        .map_err(e)?;
    }
    w.flush().map_err(e)
}

/// Opens a file for reading, naming it in the error.
pub fn open(path: &std::path::Path) -> Result<std::io::BufReader<std::fs::File>, IoError> {
    std::fs::File::open(path)
        .map(std::io::BufReader::new)
        .map_err(|e| IoError::file(&path.display().to_string(), e))
}

/// Writes a file atomically: the content goes to a temporary file in the same directory,
/// which is renamed over the target only once complete, so a failure leaves no partial file.
pub fn write_atomic(path: &std::path::Path, content: &[u8]) -> Result<(), IoError> {
    let name = path.display().to_string();
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        path.file_name()
            .map_or_else(|| "out".into(), |s| s.to_string_lossy()),
        std::process::id()
    ));
    let res = std::fs::write(&tmp, content).and_then(|()| std::fs::rename(&tmp, path));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(|e| IoError::file(&name, e))
}

/// Location and noise of a recorded drive (`--sensors sensors.toml`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsFile {
    /// Where the drive starts.
    pub location: Option<LocationToml>,
    /// Sensor noise and prior uncertainties; absent fields keep the pipeline's defaults.
    #[serde(default)]
    pub noise: NoiseToml,
}

/// `[location]` of a sensors file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocationToml {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Ellipsoidal height (m).
    pub height_m: f64,
}

/// `[noise]` of a sensors file: all optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseToml {
    /// Gyro angle random walk (deg/√h).
    pub gyro_arw_deg_per_sqrt_h: Option<f64>,
    /// Accelerometer velocity random walk (µg/√Hz).
    pub accel_vrw_ug_per_sqrt_hz: Option<f64>,
    /// Prior 1σ of the gyro bias (deg/h).
    pub gyro_bias_sigma_deg_per_h: Option<f64>,
    /// Prior 1σ of the accelerometer bias (µg).
    pub accel_bias_sigma_ug: Option<f64>,
    /// Odometer speed noise 1σ (m/s).
    pub odo_speed_sigma_mps: Option<f64>,
}

/// Parses a sensors file.
pub fn parse_sensors(text: &str, path: &str) -> Result<SensorsFile, IoError> {
    let s: SensorsFile = toml::from_str(text).map_err(|e| IoError::Toml {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let bad = |what: &str| IoError::Toml {
        path: path.to_owned(),
        message: format!("{what} must be finite and in range"),
    };
    if let Some(l) = s.location {
        if !(l.lat_deg.abs() <= 90.0 && l.lon_deg.is_finite() && l.height_m.is_finite()) {
            return Err(bad("location"));
        }
    }
    let n = s.noise;
    for (name, v) in [
        ("noise.gyro_arw_deg_per_sqrt_h", n.gyro_arw_deg_per_sqrt_h),
        ("noise.accel_vrw_ug_per_sqrt_hz", n.accel_vrw_ug_per_sqrt_hz),
        (
            "noise.gyro_bias_sigma_deg_per_h",
            n.gyro_bias_sigma_deg_per_h,
        ),
        ("noise.accel_bias_sigma_ug", n.accel_bias_sigma_ug),
        ("noise.odo_speed_sigma_mps", n.odo_speed_sigma_mps),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name));
            }
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn imu_csv(rows: &[(f64, [f64; 6])]) -> String {
        let mut s = String::from(IMU_HEADER);
        s.push('\n');
        for (t, v) in rows {
            s += &format!(
                "{t:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
                v[0], v[1], v[2], v[3], v[4], v[5]
            );
        }
        s
    }

    #[test]
    fn axes_frd_maps_forward_right_down() {
        let a = ImuAxes::parse("frd").expect("valid");
        assert_eq!(a.to_rfu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert!(ImuAxes::parse("rfd").is_err(), "left-handed");
        assert!(ImuAxes::parse("rrf").is_err());
        assert!(ImuAxes::parse("flu").is_ok());
    }

    #[test]
    fn nominal_interval_snaps_to_whole_hertz() {
        let t: Vec<f64> = (1..=100).map(|k| k as f64 / 100.0).collect();
        assert_eq!(nominal_interval(&t), 1.0 / 100.0);
        let t: Vec<f64> = (1..=100).map(|k| k as f64 * 0.00958).collect();
        assert!((nominal_interval(&t) - 0.00958).abs() < 1e-15);
    }

    #[test]
    fn jittered_increments_resample_to_the_same_totals() {
        // Constant rate 0.1 rad/s and 1 m/s², increments over jittered intervals.
        let mut rows = Vec::new();
        let mut t_prev = 0.0;
        for k in 1..=400 {
            let t = k as f64 * 0.01 + if k % 7 == 0 { 0.003 } else { 0.0 };
            let h = t - t_prev;
            rows.push((t, [0.1 * h, 0.0, 0.0, 1.0 * h, 0.0, 0.0]));
            t_prev = t;
        }
        let imu = read_imu(
            imu_csv(&rows).as_bytes(),
            "imu",
            &Columns::default(),
            ImuAxes::RFU,
        )
        .expect("ok");
        let odo_csv: String = std::iter::once("t_s,speed_mps\n".to_owned())
            .chain((0..=300).map(|j| format!("{:?},{:?}\n", j as f64 * 0.013, 2.0)))
            .collect();
        let odo = read_odo(odo_csv.as_bytes(), "odo", &Columns::default()).expect("ok");
        let d = synchronise(&imu, &odo).expect("ok");
        assert!(d.imu_resampled && d.odo_resampled);
        assert_eq!(d.rate_hz, 100.0);
        for s in &d.imu[..d.imu.len() - 1] {
            assert!(
                (s.dtheta_b.x() - 0.1 * 0.01).abs() < 1e-12,
                "{}",
                s.dtheta_b.x()
            );
            assert!((s.dv_b.x() - 0.01).abs() < 1e-12);
        }
        for v in &d.odo_speed_mps {
            assert!((v - 2.0).abs() < 1e-9, "{v}");
        }
    }

    #[test]
    fn asynchronous_odometer_gives_mean_speed_per_interval() {
        // Speed ramps linearly: v = 1 + 0.5 t. Mean over (a, b] is v((a+b)/2) exactly.
        let rows: Vec<(f64, [f64; 6])> = (1..=500).map(|k| (k as f64 / 100.0, [0.0; 6])).collect();
        let imu = read_imu(
            imu_csv(&rows).as_bytes(),
            "imu",
            &Columns::default(),
            ImuAxes::RFU,
        )
        .expect("ok");
        let odo_csv: String = std::iter::once("time,car_speed_mps\n".to_owned())
            .chain((0..=420).map(|j| {
                let t = j as f64 / 83.0;
                format!("{t:?},{:?}\n", 1.0 + 0.5 * t)
            }))
            .collect();
        let cols = Columns {
            time: "time".into(),
            speed: "car_speed_mps".into(),
        };
        let odo = read_odo(odo_csv.as_bytes(), "odo", &cols).expect("ok");
        let d = synchronise(&imu, &odo).expect("ok");
        assert!(!d.imu_resampled && d.odo_resampled);
        for (i, v) in d.odo_speed_mps.iter().enumerate() {
            let mid = d.t0_s + (i as f64 + 0.5) * 0.01;
            assert!((v - (1.0 + 0.5 * mid)).abs() < 1e-9, "{i}: {v}");
        }
    }
}
