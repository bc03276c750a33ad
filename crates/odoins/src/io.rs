//! CSV readers and writers for recorded drives, and the rule that puts an IMU log
//! and an asynchronous odometer log onto one sample grid.
//!
//! # Schema (shared by `odoins simulate` output and `odoins align` input)
//!
//! - `imu.csv`: `t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps`.
//!   Row k holds the integrals over `(t_{k−1}, t_k]`; the first row is at `t = 1/fs`.
//!   Instead of increments a file may hold rates `gyro_{x,y,z}_radps, acc_{x,y,z}_mps2`
//!   (instantaneous samples at `t_k`). Columns are found by name, in any order (other
//!   names with [`Columns`]); extra columns are ignored, a used one given twice is an
//!   error. Axes are declared with [`ImuAxes`] (default rfu), units with [`Units`].
//! - `odo.csv`: `t_s,speed_mps,dist_m`: speed reading at `t_k` and the distance travelled
//!   over `(t_{k−1}, t_k]`. A file may give only `speed_mps` (used when present), only
//!   the increments `dist_m`, only a cumulative distance `cum_dist_m`, or wheel speeds
//!   whose mean is the speed ([`Columns::wheels`]).
//! - Fields are separated by commas, semicolons or blanks ([`Delimiter`]); a field may be
//!   quoted and padded with blanks; lines may end in CRLF; a UTF-8 byte-order mark is
//!   skipped. `-` as a path is standard input.
//!
//! # Time-base rule
//!
//! Intervals are counted in whole nanoseconds; the nominal IMU interval is their
//! **median** (exact, by counting); a rate within 1e-6 of whole hertz is snapped to it.
//! - If every IMU interval is within 1e-4 of nominal (1 µs at 100 Hz, which absorbs the
//!   rounding of epoch timestamps) and the file holds increments, the rows are used as
//!   they are (so `simulate` → `align` is bit-exact).
//! - Otherwise (jitter, gaps, or rates) the IMU is resampled: the cumulative integral of
//!   the increments (or the integral of the linearly interpolated rates) is interpolated
//!   at a uniform grid and differenced.
//! - The odometer is used as is when its timestamps coincide with the IMU's (same
//!   tolerance); otherwise its cumulative distance (given, summed from increments, or the
//!   trapezoid integral of speed) is interpolated at the grid, and the speed of each IMU
//!   interval is `Δdistance / dt` (the mean speed over the interval).
//! - The drive is the overlap of the two time ranges; no overlap is an error.
//! - An interval longer than [`GAP_FACTOR`] × nominal (in whole nanoseconds, so the same
//!   gap is judged the same wherever it lies) is a gap: up to
//!   [`ReadOptions::max_imu_gap_s`] (IMU) or [`ReadOptions::max_odo_gap_s`] (odometer) it
//!   is bridged by the interpolation above (increments spread evenly, distance linear)
//!   and reported as an [`InputEvent`]; a longer one is an error.
//!
//! # Reading once
//!
//! [`read_drive`] reads each file once (a pipe works) into a store of raw rows, checks
//! it, and writes the drive's samples into a sample store ([`StreamedDrive`]) that the
//! estimators read in passes. Stores keep [`store::MEMORY_LIMIT_BYTES`] in memory and
//! move to an unlinked temporary file beyond, so memory does not grow with the drive.
//! Every length is bounded: lines ([`text::MAX_LINE_BYTES`]), number fields
//! ([`text::MAX_FIELD_BYTES`]), file size ([`MAX_FILE_BYTES`]) and rows ([`MAX_ROWS`]).

use std::io::Write;

use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

mod scan;
pub mod store;
pub mod text;

pub use store::{DriveInfo, DriveSource, StreamedDrive};

pub use odoins_sim::scenario::limits::{
    MAX_RATE_RADPS, MAX_SAMPLES, MAX_SPECIFIC_FORCE_MPS2, MAX_SPEED_MPS,
};
/// An interval longer than this many nominal intervals is a gap.
pub const GAP_FACTOR: i64 = 5;
/// The shortest usable overlap of IMU and odometer, in IMU samples.
pub const MIN_OVERLAP_SAMPLES: usize = 10;
/// The largest input file accepted (bytes; 8 GiB).
pub const MAX_FILE_BYTES: u64 = 8 << 30;
/// The most data rows read from one file (the simulator's sample cap).
pub const MAX_ROWS: usize = MAX_SAMPLES;
/// Plausible nominal IMU intervals (s): 10 Hz … 10 kHz.
pub const IMU_INTERVAL_RANGE_S: (f64, f64) = (1e-4, 0.1);
/// Plausible nominal odometer intervals (s): 1 Hz … 10 kHz.
pub const ODO_INTERVAL_RANGE_S: (f64, f64) = (1e-4, 1.0);
/// The magnitude of the mean specific force over a drive must lie here (m/s²).
pub const MEAN_SPECIFIC_FORCE_RANGE_MPS2: (f64, f64) = (7.0, 12.5);
/// Latitudes the navigation model handles (|lat| below this, deg).
pub const MAX_ABS_LAT_DEG: f64 = 89.5;
/// Heights the sensors file may give (m).
pub const HEIGHT_RANGE_M: (f64, f64) = (-500.0, 10_000.0);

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
    /// A gap in the timestamps longer than can be bridged.
    #[error(
        "{path}: line {line}, field `{field}`: gap of {gap_s} s after t = {prev_s} s (nominal interval {nominal_s} s; gaps over {GAP_FACTOR}× nominal are bridged up to {limit_s} s)"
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
        /// The longest gap bridged (s).
        limit_s: f64,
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
    /// A column the reader uses appears more than once in the header.
    #[error("{path}: line 1: column `{column}` appears more than once (which one is meant?)")]
    DuplicateColumn {
        /// The file.
        path: String,
        /// The column.
        column: String,
    },
    /// A file beyond the size the reader accepts.
    #[error("{path}: {what} exceeds the limit of {limit}")]
    TooLarge {
        /// The file.
        path: String,
        /// What was found.
        what: String,
        /// The limit.
        limit: String,
    },
    /// The nominal sample interval is outside the sensor's plausible range.
    #[error(
        "{path}: field `{field}`: the median sample interval is {interval} s, outside {lo}…{hi} s ({hint})"
    )]
    TimeUnit {
        /// The file.
        path: String,
        /// The time column.
        field: String,
        /// The nominal interval found (s).
        interval: f64,
        /// Smallest plausible interval (s).
        lo: f64,
        /// Largest plausible interval (s).
        hi: f64,
        /// The likely unit.
        hint: &'static str,
    },
    /// The mean specific force over the drive is far from gravity.
    #[error(
        "{path}: fields `{field}`: the mean specific force over the drive is {mean_mps2:.3} m/s², far from gravity (9.8 m/s²): {hint}"
    )]
    Gravity {
        /// The file.
        path: String,
        /// The accelerometer columns.
        field: String,
        /// The magnitude of the mean (m/s²).
        mean_mps2: f64,
        /// A likely cause.
        hint: &'static str,
    },
    /// A sample of an in-memory drive is not finite.
    #[error("sample {index} of the drive is not finite")]
    NonFiniteSample {
        /// The sample's index.
        index: usize,
    },
    /// A command-line or sensors-file reading option that makes no sense.
    #[error("{name}: {message}")]
    BadOption {
        /// The option (flag or `file: key`).
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A broken invariant of the reader (a bug, reported instead of a panic).
    #[error("internal error in the input reader: {0}")]
    Internal(&'static str),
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
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    /// Time column of the IMU file (and of the odometer file unless `odo_time`).
    pub time: String,
    /// Time column of the odometer file, if it differs.
    pub odo_time: Option<String>,
    /// IMU columns (x, y, z of gyro, then accelerometer) and what they hold, if not the
    /// schema's names.
    pub imu: Option<(ImuKind, [String; 6])>,
    /// Odometer speed column.
    pub speed: String,
    /// Odometer distance-increment column.
    pub distance: String,
    /// Odometer cumulative-distance column.
    pub cum_distance: String,
    /// Wheel-speed columns whose mean is the speed (e.g. the two rear wheels of a CAN
    /// log); empty: use `speed`.
    pub wheels: Vec<String>,
}

impl Default for Columns {
    fn default() -> Self {
        Self {
            time: "t_s".to_owned(),
            odo_time: None,
            imu: None,
            speed: "speed_mps".to_owned(),
            distance: "dist_m".to_owned(),
            cum_distance: "cum_dist_m".to_owned(),
            wheels: Vec::new(),
        }
    }
}

/// What separates the fields of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Delimiter {
    /// `,`
    #[default]
    Comma,
    /// `;`
    Semicolon,
    /// A tab.
    Tab,
    /// Any run of blanks (text files such as KF-GINS's).
    Whitespace,
}

impl Delimiter {
    /// Parses `comma`, `semicolon`, `tab` or `whitespace`.
    pub fn parse(s: &str) -> Result<Self, IoError> {
        Ok(match s {
            "comma" | "," => Self::Comma,
            "semicolon" | ";" => Self::Semicolon,
            "tab" => Self::Tab,
            "whitespace" | "space" => Self::Whitespace,
            _ => {
                return Err(IoError::BadOption {
                    name: "delimiter".to_owned(),
                    message: format!(
                        "{:?}: use comma, semicolon, tab or whitespace",
                        text::shorten(s)
                    ),
                });
            }
        })
    }

    fn byte(self) -> u8 {
        match self {
            Self::Comma => b',',
            Self::Semicolon => b';',
            Self::Tab => b'\t',
            Self::Whitespace => b' ',
        }
    }
}

/// Scale factors from the files' units to SI (1 when the files are in the schema's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// Seconds per time unit.
    pub time: f64,
    /// Radians (per second) per gyro unit.
    pub gyro: f64,
    /// m/s (per second) per accelerometer unit.
    pub accel: f64,
    /// m/s (or m) per odometer unit.
    pub speed: f64,
}

impl Default for Units {
    fn default() -> Self {
        Self {
            time: 1.0,
            gyro: 1.0,
            accel: 1.0,
            speed: 1.0,
        }
    }
}

/// How [`read_drive`] reads a pair of files.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Column names.
    pub columns: Columns,
    /// The IMU's axes.
    pub axes: ImuAxes,
    /// Field separator.
    pub delimiter: Delimiter,
    /// Units of the files.
    pub units: Units,
    /// The longest IMU gap bridged (s).
    pub max_imu_gap_s: f64,
    /// The longest odometer dropout bridged (s).
    pub max_odo_gap_s: f64,
}

/// Default of [`ReadOptions::max_imu_gap_s`].
pub const DEFAULT_MAX_IMU_GAP_S: f64 = 0.5;
/// Default of [`ReadOptions::max_odo_gap_s`].
pub const DEFAULT_MAX_ODO_GAP_S: f64 = 30.0;

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            columns: Columns::default(),
            axes: ImuAxes::RFU,
            delimiter: Delimiter::Comma,
            units: Units::default(),
            max_imu_gap_s: DEFAULT_MAX_IMU_GAP_S,
            max_odo_gap_s: DEFAULT_MAX_ODO_GAP_S,
        }
    }
}

/// What an [`InputEvent`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputEventKind {
    /// IMU rows missing; the increments of the row after the gap are spread over it.
    ImuGap,
    /// Odometer rows missing; the distance is interpolated linearly across it.
    OdometerGap,
}

/// A gap bridged while reading (for the report and the user).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputEvent {
    /// What it is.
    pub kind: InputEventKind,
    /// Time of the row before the gap (s, the file's time base).
    pub start_s: f64,
    /// Time of the row after it (s).
    pub end_s: f64,
    /// The file.
    pub file: String,
    /// The line after the gap.
    pub line: u64,
}

impl std::fmt::Display for InputEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match self.kind {
            InputEventKind::ImuGap => "IMU gap bridged (increments spread over it)",
            InputEventKind::OdometerGap => {
                "odometer dropout bridged (distance interpolated linearly)"
            }
        };
        write!(
            f,
            "{}: line {}: {what}: {} s from t = {} s",
            self.file,
            self.line,
            self.end_s - self.start_s,
            self.start_s
        )
    }
}

/// Reads the IMU and odometer files once each (`-`: standard input), validates them
/// and writes the drive's samples into a store (the module's rules).
pub fn read_drive(imu: &str, odo: &str, opts: &ReadOptions) -> Result<StreamedDrive, IoError> {
    if imu == "-" && odo == "-" {
        return Err(IoError::BadOption {
            name: "--imu/--odo".to_owned(),
            message: "only one of the files can be standard input (-)".to_owned(),
        });
    }
    for (name, v) in [
        ("max-imu-gap-s", opts.max_imu_gap_s),
        ("max-odo-gap-s", opts.max_odo_gap_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(IoError::BadOption {
                name: name.to_owned(),
                message: format!("{v}: must be a finite number of seconds >= 0"),
            });
        }
    }
    // The two files are independent until the layout: read them side by side. The
    // IMU's error is reported first, as when they were read one after the other.
    let (i, o) = std::thread::scope(|s| {
        let odo_log = s.spawn(|| scan::read_log(odo, false, opts));
        let imu_log = scan::read_log(imu, true, opts);
        let odo_log = odo_log
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (imu_log, odo_log)
    });
    scan::build(i?, o?, opts)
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

/// `[columns]` of a sensors file: the names of the recorded files' columns.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColumnsToml {
    /// Time column (both files).
    pub time: Option<String>,
    /// Time column of the odometer file.
    pub odo_time: Option<String>,
    /// Six IMU columns: gyro x, y, z, accelerometer x, y, z.
    pub imu: Option<Vec<String>>,
    /// Whether `imu` holds `increments` or `rates` (default increments).
    pub imu_kind: Option<ImuKind>,
    /// Odometer speed column.
    pub speed: Option<String>,
    /// Odometer distance-increment column.
    pub distance: Option<String>,
    /// Odometer cumulative-distance column.
    pub cum_distance: Option<String>,
    /// Wheel-speed columns averaged into the speed.
    pub wheels: Option<Vec<String>>,
}

/// `[units]` of a sensors file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitsToml {
    /// `s` (default), `ms`, `us` or `ns`.
    pub time: Option<String>,
    /// `rad` (default: rad/s or rad) or `deg`.
    pub gyro: Option<String>,
    /// `mps2` (default: m/s² or m/s) or `g`.
    pub accel: Option<String>,
    /// `mps` (default: m/s or m) or `kmh` (km/h, or km for distances).
    pub speed: Option<String>,
}

/// `[input]` of a sensors file: how to read the files.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputToml {
    /// Field separator.
    pub delimiter: Option<Delimiter>,
    /// IMU axes (as `--imu-axes`).
    pub imu_axes: Option<String>,
    /// The longest IMU gap bridged (s).
    pub max_imu_gap_s: Option<f64>,
    /// The longest odometer dropout bridged (s).
    pub max_odo_gap_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WholeToml {
    location: Option<LocationToml>,
    #[serde(default)]
    noise: NoiseToml,
    #[serde(default)]
    columns: ColumnsToml,
    #[serde(default)]
    units: UnitsToml,
    #[serde(default)]
    input: InputToml,
}

fn parse_whole(text: &str, path: &str) -> Result<WholeToml, IoError> {
    toml::from_str(text).map_err(|e| IoError::Toml {
        path: path.to_owned(),
        message: e.to_string(),
    })
}

/// Parses a sensors file (location and noise), checking every value's range.
///
/// Longitude must lie in [−180°, 180°] (refused, not wrapped: a value outside is more
/// likely a wrong column than a longitude), latitude below [`MAX_ABS_LAT_DEG`], height
/// in [`HEIGHT_RANGE_M`].
pub fn parse_sensors(text: &str, path: &str) -> Result<SensorsFile, IoError> {
    let s = parse_whole(text, path)?;
    let bad = |key: &str, v: f64, what: &str| IoError::Toml {
        path: path.to_owned(),
        message: format!("key `{key}` = {v}: {what}"),
    };
    if let Some(l) = s.location {
        if l.lat_deg.abs() >= MAX_ABS_LAT_DEG || l.lat_deg.is_nan() {
            return Err(bad(
                "location.lat_deg",
                l.lat_deg,
                "must be a latitude within ±89.5° (the navigation frame is singular at the poles)",
            ));
        }
        if l.lon_deg.abs() > 180.0 || l.lon_deg.is_nan() {
            return Err(bad(
                "location.lon_deg",
                l.lon_deg,
                "must be a longitude in [-180, 180]°",
            ));
        }
        if !(HEIGHT_RANGE_M.0..=HEIGHT_RANGE_M.1).contains(&l.height_m) {
            return Err(bad(
                "location.height_m",
                l.height_m,
                "must be an ellipsoidal height in -500…10000 m",
            ));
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
            if !(v.is_finite() && v > 0.0 && v < 1e9) {
                return Err(bad(name, v, "must be finite and > 0"));
            }
        }
    }
    Ok(SensorsFile {
        location: s.location,
        noise: s.noise,
    })
}

/// The reading options a sensors file's `[columns]`, `[units]` and `[input]` give,
/// applied over `base` (the command line's).
pub fn read_options(text: &str, path: &str, base: ReadOptions) -> Result<ReadOptions, IoError> {
    let s = parse_whole(text, path)?;
    let bad = |key: &str, message: String| IoError::Toml {
        path: path.to_owned(),
        message: format!("key `{key}`: {message}"),
    };
    let mut o = base;
    let c = s.columns;
    if let Some(t) = c.time {
        o.columns.time = t;
    }
    if c.odo_time.is_some() {
        o.columns.odo_time = c.odo_time;
    }
    if let Some(names) = c.imu {
        let names: [String; 6] = names
            .try_into()
            .map_err(|v: Vec<String>| bad("columns.imu", format!("{} names, need 6", v.len())))?;
        o.columns.imu = Some((c.imu_kind.unwrap_or(ImuKind::Increments), names));
    } else if c.imu_kind.is_some() {
        return Err(bad(
            "columns.imu_kind",
            "needs `columns.imu` (the six names)".to_owned(),
        ));
    }
    if let Some(v) = c.speed {
        o.columns.speed = v;
    }
    if let Some(v) = c.distance {
        o.columns.distance = v;
    }
    if let Some(v) = c.cum_distance {
        o.columns.cum_distance = v;
    }
    if let Some(w) = c.wheels {
        if w.is_empty() || w.len() > 4 {
            return Err(bad(
                "columns.wheels",
                format!("{} names, need 1 to 4", w.len()),
            ));
        }
        o.columns.wheels = w;
    }
    let u = s.units;
    let unit =
        |key: &str, v: &Option<String>, table: &[(&str, f64)]| -> Result<Option<f64>, IoError> {
            let Some(v) = v else { return Ok(None) };
            table
                .iter()
                .find(|(n, _)| n == v)
                .map(|&(_, f)| Some(f))
                .ok_or_else(|| {
                    let names: Vec<&str> = table.iter().map(|t| t.0).collect();
                    bad(
                        key,
                        format!("{:?}: use one of {}", text::shorten(v), names.join(", ")),
                    )
                })
        };
    use odoins_attitude::units::{MPS_PER_KMPH, STANDARD_GRAVITY_MPS2};
    if let Some(f) = unit(
        "units.time",
        &u.time,
        &[
            ("s", 1.0),
            ("ms", 1e-3),
            ("us", 1e-6),
            ("µs", 1e-6),
            ("ns", 1e-9),
        ],
    )? {
        o.units.time = f;
    }
    if let Some(f) = unit(
        "units.gyro",
        &u.gyro,
        &[("rad", 1.0), ("deg", std::f64::consts::PI / 180.0)],
    )? {
        o.units.gyro = f;
    }
    if let Some(f) = unit(
        "units.accel",
        &u.accel,
        &[("mps2", 1.0), ("g", STANDARD_GRAVITY_MPS2)],
    )? {
        o.units.accel = f;
    }
    if let Some(f) = unit(
        "units.speed",
        &u.speed,
        &[("mps", 1.0), ("kmh", MPS_PER_KMPH)],
    )? {
        o.units.speed = f;
    }
    let i = s.input;
    if let Some(d) = i.delimiter {
        o.delimiter = d;
    }
    if let Some(a) = i.imu_axes {
        o.axes = ImuAxes::parse(&a)?;
    }
    if let Some(v) = i.max_imu_gap_s {
        o.max_imu_gap_s = v;
    }
    if let Some(v) = i.max_odo_gap_s {
        o.max_odo_gap_s = v;
    }
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_frd_maps_forward_right_down() {
        let a = ImuAxes::parse("frd").expect("valid");
        assert_eq!(a.to_rfu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert!(ImuAxes::parse("rfd").is_err(), "left-handed");
        assert!(ImuAxes::parse("rrf").is_err());
        assert!(ImuAxes::parse("flu").is_ok());
    }

    #[test]
    fn sensors_ranges_name_the_key() {
        for (text, key) in [
            (
                "[location]\nlat_deg = 89.6\nlon_deg = 0.0\nheight_m = 0.0\n",
                "location.lat_deg",
            ),
            (
                "[location]\nlat_deg = 45.0\nlon_deg = 1000.0\nheight_m = 0.0\n",
                "location.lon_deg",
            ),
            (
                "[location]\nlat_deg = 45.0\nlon_deg = 0.0\nheight_m = 1e5\n",
                "location.height_m",
            ),
            (
                "[noise]\nodo_speed_sigma_mps = -1.0\n",
                "noise.odo_speed_sigma_mps",
            ),
        ] {
            let e = parse_sensors(text, "s.toml").expect_err(key).to_string();
            assert!(e.contains("s.toml") && e.contains(key), "{e}");
        }
        let o = read_options(
            "[units]\ntime = \"ms\"\naccel = \"g\"\n[input]\ndelimiter = \"whitespace\"\n",
            "s.toml",
            ReadOptions::default(),
        )
        .expect("valid");
        assert_eq!((o.units.time, o.delimiter), (1e-3, Delimiter::Whitespace));
        let e = read_options(
            "[units]\ntime = \"min\"\n",
            "s.toml",
            ReadOptions::default(),
        );
        assert!(e.expect_err("bad unit").to_string().contains("units.time"));
    }
}
