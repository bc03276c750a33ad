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
//!
//! # Reading: in memory or as a stream
//!
//! [`read_imu`], [`read_odo`] and [`synchronise`] hold whole logs and give a [`Drive`];
//! [`DriveFiles`] validates and lays out the same drive in a scan ([`DriveLayout`]) and
//! then yields its samples while holding a few rows, so passes over an hours-long drive
//! take memory independent of its length. Both are one algorithm (the private
//! `stream` module): the same checks in the same order, the same messages, the same
//! samples bit for bit. The median of the intervals is exact in bounded memory
//! ([`MEDIAN_DISTINCT_CAP`]).

use std::io::{Read, Write};
use std::path::PathBuf;

use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

mod median;
mod stream;

pub use median::{MEDIAN_COLLECT_CAP, MEDIAN_DISTINCT_CAP};
use stream::{CsvRows, Fields, FileRows, FileSource, MemSource, Rewind, RowSource, Which};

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
    /// A file changed between two passes of a streaming read (or a log in memory has
    /// columns of different lengths).
    #[error("{path}: the file changed while it was being read (its rows differ between passes)")]
    Changed {
        /// The file.
        path: String,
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
///
/// The whole file is held in memory; [`DriveFiles`] reads a drive without that. Both
/// run the same parsing and validation.
pub fn read_imu(
    reader: impl Read,
    path: &str,
    columns: &Columns,
    axes: ImuAxes,
) -> Result<ImuLog, IoError> {
    let mut rows = CsvRows::open(reader, path, columns, axes, Which::Imu, Fields::All)?;
    let spec = rows.spec().clone();
    let mut log = ImuLog {
        path: path.to_owned(),
        kind: spec.imu_kind().expect("an IMU header gives an IMU kind"),
        t_s: Vec::new(),
        gyro: Vec::new(),
        accel: Vec::new(),
        line: Vec::new(),
    };
    while let Some(r) = rows.next_row()? {
        log.t_s.push(r.t);
        log.gyro.push([r.v[0], r.v[1], r.v[2]]);
        log.accel.push([r.v[3], r.v[4], r.v[5]]);
        log.line.push(r.line);
    }
    stream::validate(&MemSource::imu(&log, Some(spec)))?;
    Ok(log)
}

/// Reads an odometer log: `speed` column (name from [`Columns::speed`]) if present,
/// else distance increments `dist_m`, else cumulative distance `cum_dist_m`.
///
/// The whole file is held in memory; [`DriveFiles`] reads a drive without that. Both
/// run the same parsing and validation.
pub fn read_odo(reader: impl Read, path: &str, columns: &Columns) -> Result<OdoLog, IoError> {
    let mut rows = CsvRows::open(reader, path, columns, ImuAxes::RFU, Which::Odo, Fields::All)?;
    let spec = rows.spec().clone();
    let mut log = OdoLog {
        path: path.to_owned(),
        kind: spec
            .odo_kind()
            .expect("an odometer header gives an odometer kind"),
        t_s: Vec::new(),
        value: Vec::new(),
        line: Vec::new(),
    };
    while let Some(r) = rows.next_row()? {
        log.t_s.push(r.t);
        log.value.push(r.v[0]);
        log.line.push(r.line);
    }
    stream::validate(&MemSource::odo(&log, Some(spec)))?;
    Ok(log)
}

/// The nominal interval of strictly increasing timestamps (median rule, snapped to
/// whole hertz within 1e-6). Needs at least two timestamps (else NaN).
pub fn nominal_interval(t_s: &[f64]) -> f64 {
    let intervals = || t_s.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0.0);
    let mut acc = median::IntervalMedian::new();
    intervals().for_each(|d| acc.push(d));
    let dt = acc
        .finish("timestamps", |f| {
            intervals().for_each(f);
            Ok(())
        })
        .expect("a slice feeds the same intervals again")
        .unwrap_or(f64::NAN);
    stream::snap_interval(dt)
}

/// Puts an IMU log and an odometer log onto one uniform grid (the module's time-base rule).
///
/// The logs are validated again (as [`read_imu`] and [`read_odo`] do; messages name the
/// default columns), then laid out and sampled by the code [`DriveFiles`] streams with.
pub fn synchronise(imu: &ImuLog, odo: &OdoLog) -> Result<Drive, IoError> {
    let (i, o) = (MemSource::imu(imu, None), MemSource::odo(odo, None));
    let layout = stream::scan_pair(&i, &o)?;
    let samples = stream::SampleStream::new(&layout, i.rows(Fields::All)?, o.rows(Fields::All)?)?;
    layout.collect(samples)
}

/// Where a synchronised drive lies and how its samples are made, found by
/// [`DriveFiles::scan`] without holding the files: everything a [`Drive`] holds but
/// the samples.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveLayout {
    /// IMU rate (Hz), `1 / dt_s`.
    pub rate_hz: f64,
    /// The nominal IMU interval (s) of the time-base rule; the grid is
    /// `t0_s + k · dt_s` (use this, not `1 / rate_hz`, to reproduce it bit for bit).
    pub dt_s: f64,
    /// Start of the first interval (s).
    pub t0_s: f64,
    /// Number of samples on the grid.
    pub samples: usize,
    /// Whether the IMU is resampled.
    pub imu_resampled: bool,
    /// Whether the odometer is resampled.
    pub odo_resampled: bool,
    /// The overlap `[start, end]` (s) of the two logs' time ranges.
    pub overlap_s: [f64; 2],
    /// What the IMU file holds.
    pub imu_kind: ImuKind,
    /// What the odometer file holds.
    pub odo_kind: OdoKind,
    /// Data rows of the IMU file.
    pub imu_rows: usize,
    /// Data rows of the odometer file.
    pub odo_rows: usize,
    /// Rows skipped before the first sample (when rows are used unchanged).
    first_row: usize,
    /// The odometer's own nominal interval (s).
    odo_nominal_s: f64,
    /// Size and modification time of the IMU and odometer files when they were
    /// scanned (files only): a later pass over an edited file refuses to start.
    stamps: Option<[FileStamp; 2]>,
    /// Where the data of each file starts if the scan found it plain.
    imu_plain: Option<stream::PlainStart>,
    odo_plain: Option<stream::PlainStart>,
}

impl DriveLayout {
    /// The validated sample interval.
    pub fn interval(&self) -> SampleInterval {
        SampleInterval::from_hz(self.rate_hz).expect("rate validated when the layout was made")
    }

    /// Duration of the drive (s).
    pub fn duration_s(&self) -> f64 {
        self.samples as f64 * self.dt_s
    }

    fn collect(
        &self,
        samples: impl Iterator<Item = Result<(ImuIncrement, f64), IoError>>,
    ) -> Result<Drive, IoError> {
        let mut imu = Vec::with_capacity(self.samples);
        let mut odo_speed_mps = Vec::with_capacity(self.samples);
        for s in samples {
            let (inc, v) = s?;
            imu.push(inc);
            odo_speed_mps.push(v);
        }
        Ok(Drive {
            rate_hz: self.rate_hz,
            t0_s: self.t0_s,
            imu,
            odo_speed_mps,
            imu_resampled: self.imu_resampled,
            odo_resampled: self.odo_resampled,
        })
    }
}

/// What identifies a file's contents between passes without reading it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FileStamp {
    len: u64,
    modified: Option<std::time::SystemTime>,
}

impl FileStamp {
    fn of(path: &std::path::Path) -> Result<Self, IoError> {
        let meta =
            std::fs::metadata(path).map_err(|e| IoError::file(&path.display().to_string(), e))?;
        Ok(Self {
            len: meta.len(),
            modified: meta.modified().ok(),
        })
    }
}

/// A recorded drive on disk, read as a stream: [`scan`](Self::scan) validates both
/// files and lays out the drive, [`samples`](Self::samples) yields its samples. Memory
/// does not grow with the length of the files: each pass holds one record and a 64 KiB
/// read buffer per file (both grow only to the longest line), the scan a bounded
/// interval table (see [`MEDIAN_DISTINCT_CAP`]), the samples at most four rows per file
/// ([`Samples::buffered_rows`]).
///
/// The checks, their messages and the samples are those of [`read_imu`], [`read_odo`]
/// and [`synchronise`] (the same code): `samples` yields bit for bit the `imu` and
/// `odo_speed_mps` of the batch [`Drive`].
///
/// Cost: the scan runs the CSV reader over every field. A samples pass parses only the
/// fields it uses and, when the scan found a file *plain* (every data row one line of
/// unquoted fields, as `odoins simulate` writes), splits its lines directly, eight bytes
/// at a time, which the scan proved gives the CSV reader's fields. On the default
/// 600 s drive (60 000 rows in each file, 10.9 MB) a scan is about 450 M instructions
/// and a samples pass about 320 M (≈ 30 ms and ≈ 20 ms on the 2-core machine); half of
/// a pass is the standard library's float parsing.
///
/// ```no_run
/// use odoins::io::{Columns, DriveFiles, ImuAxes};
///
/// let files = DriveFiles::new("imu.csv", "odo.csv", Columns::default(), ImuAxes::RFU);
/// let layout = files.scan()?;
/// let mut distance_m = 0.0;
/// for s in files.samples(&layout)? {
///     let (_imu, speed_mps) = s?;
///     distance_m += speed_mps * layout.dt_s;
/// }
/// println!("{} samples at {} Hz, {distance_m} m", layout.samples, layout.rate_hz);
/// # Ok::<(), odoins::io::IoError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DriveFiles {
    imu: PathBuf,
    odo: PathBuf,
    columns: Columns,
    axes: ImuAxes,
}

impl DriveFiles {
    /// The drive in `imu` and `odo` (messages name the paths as given), with the
    /// column names and IMU axes to read them with.
    pub fn new(
        imu: impl Into<PathBuf>,
        odo: impl Into<PathBuf>,
        columns: Columns,
        axes: ImuAxes,
    ) -> Self {
        Self {
            imu: imu.into(),
            odo: odo.into(),
            columns,
            axes,
        }
    }

    fn sources(&self) -> (FileSource<'_>, FileSource<'_>) {
        let src = |path, which| FileSource {
            path,
            columns: &self.columns,
            axes: self.axes,
            which,
        };
        (
            src(self.imu.as_path(), Which::Imu),
            src(self.odo.as_path(), Which::Odo),
        )
    }

    /// Reads both files, in lockstep, validating every row as [`read_imu`],
    /// [`read_odo`] and [`synchronise`] do (same errors, first error of the IMU file
    /// before any of the odometer file), and lays out the drive.
    ///
    /// One pass over each file, plus: up to five time-column passes of a file whose
    /// intervals take more than [`MEDIAN_DISTINCT_CAP`] distinct values (jittery
    /// clocks; see the median's documentation), one to find the line of a gap (an
    /// error), one of the IMU file when the odometer starts later or ends earlier than
    /// an IMU used unchanged.
    pub fn scan(&self) -> Result<DriveLayout, IoError> {
        // Stamped before reading: a file written during the scan fails the next pass.
        let stamps = [FileStamp::of(&self.imu)?, FileStamp::of(&self.odo)?];
        let (i, o) = self.sources();
        let mut layout = stream::scan_pair(&i, &o)?;
        layout.stamps = Some(stamps);
        Ok(layout)
    }

    /// Reads the files again and yields the samples of `layout` (from [`scan`](Self::scan)
    /// of these files): the IMU increment (RFU) and the mean odometer speed (m/s) of each
    /// interval. A file whose size or modification time differs from the scan's is
    /// refused with [`IoError::Changed`] before anything is read; one changed within the
    /// same size and clock tick is still caught where its rows show it (header, number
    /// of rows, a time out of order, a field that no longer parses), never with a panic. Rows used unchanged are read for their values only: the scan checked their
    /// times, and a pass skips parsing them (a ninth of the floats of a pass).
    pub fn samples(&self, layout: &DriveLayout) -> Result<Samples, IoError> {
        if let Some(then) = layout.stamps {
            for (path, then) in [(&self.imu, then[0]), (&self.odo, then[1])] {
                if FileStamp::of(path)? != then {
                    return Err(IoError::Changed {
                        path: path.display().to_string(),
                    });
                }
            }
        }
        let (i, o) = self.sources();
        // Rows used unchanged need only their values (the scan checked their times).
        let fields = |resampled| {
            if resampled {
                Fields::All
            } else {
                Fields::Values
            }
        };
        let imu = match layout.imu_plain {
            Some(p) => i.plain_rows(fields(layout.imu_resampled), p)?,
            None => i.rows(fields(layout.imu_resampled))?,
        };
        let odo = match layout.odo_plain {
            Some(p) => o.plain_rows(fields(layout.odo_resampled), p)?,
            None => o.rows(fields(layout.odo_resampled))?,
        };
        Ok(Samples {
            inner: stream::SampleStream::new(layout, imu, odo)?,
        })
    }

    /// [`scan`](Self::scan), then all the samples in memory: the [`Drive`] that
    /// [`read_imu`], [`read_odo`] and [`synchronise`] give.
    pub fn read_drive(&self) -> Result<Drive, IoError> {
        let layout = self.scan()?;
        let samples = self.samples(&layout)?;
        layout.collect(samples)
    }
}

/// The samples of a [`DriveFiles`] drive, read as they are needed. Yields
/// `Ok((increment, speed_mps))` per grid interval; after an `Err` it ends.
pub struct Samples {
    inner: stream::SampleStream<FileRows, FileRows>,
}

impl Samples {
    /// The rows (or integral knots) of both files held now: at most 8 (4 per file: a
    /// resampled file keeps its current segment, the next knot and one pending row; a
    /// file used unchanged, the current row). Independent of the length of the files.
    pub fn buffered_rows(&self) -> usize {
        self.inner.buffered_rows()
    }

    /// Samples not yet yielded.
    pub fn remaining(&self) -> usize {
        self.inner.remaining()
    }
}

impl Iterator for Samples {
    type Item = Result<(ImuIncrement, f64), IoError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.inner.next()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.inner.size_hint()
    }
}

impl std::fmt::Debug for Samples {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Samples")
            .field("remaining", &self.remaining())
            .field("buffered_rows", &self.buffered_rows())
            .finish()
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
