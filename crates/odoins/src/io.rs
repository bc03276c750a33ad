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
//! - When its timestamps coincide with the IMU's (same tolerance) the odometer's
//!   speed of each interval is the trapezoid mean of the readings at its two ends
//!   (the first interval: its own reading), as the resampled path's trapezoid
//!   integral of the speed has it: a reading at `t_k` taken for the mean over
//!   `(t_{k−1}, t_k]` would lead it by half a sample (a velocity error of `a·dt/2`,
//!   2.5 mm/s at 0.5 m/s² and 100 Hz, which the filter and smoother read as real).
//!   Otherwise its cumulative distance (given, summed from increments, or the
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

pub mod gnss;
mod grid;
pub mod mcap;
mod options;
mod scan;
mod sensors;
pub mod store;
pub mod text;
mod write;

pub use options::*;
pub use sensors::*;
pub use write::*;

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
/// The largest odometer latency accepted (s; a CAN bus or wheel filter delays
/// readings by milliseconds to a few tenths of a second).
pub const MAX_ODO_DELAY_S: f64 = 1.0;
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

/// A plausibility limit and what to say when a value exceeds it: the one builder
/// of [`IoError::Implausible`], for the IMU/odometer magnitudes and the GNSS rows.
pub(crate) struct Bound {
    /// What is checked (e.g. "angular rate").
    pub(crate) quantity: &'static str,
    /// The limit (in `unit`).
    pub(crate) limit: f64,
    /// Unit of value and limit.
    pub(crate) unit: &'static str,
    /// A likely cause.
    pub(crate) hint: &'static str,
}

impl Bound {
    /// The error for `value` found in `field` on `line` of `path`.
    pub(crate) fn error(&self, path: &str, line: u64, field: &str, value: f64) -> IoError {
        IoError::Implausible {
            path: path.to_owned(),
            line,
            field: field.to_owned(),
            quantity: self.quantity,
            value,
            limit: self.limit,
            unit: self.unit,
            hint: self.hint,
        }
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
    if !(opts.odo_delay_s.is_finite() && opts.odo_delay_s.abs() <= MAX_ODO_DELAY_S) {
        return Err(IoError::BadOption {
            name: "odo-delay-s".to_owned(),
            message: format!(
                "{}: must be a finite latency within ±{MAX_ODO_DELAY_S} s",
                opts.odo_delay_s
            ),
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
        let odo_log = s.spawn(|| read_log(odo, false, opts));
        let imu_log = read_log(imu, true, opts);
        let odo_log = odo_log
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (imu_log, odo_log)
    });
    grid::build(i?, o?, opts)
}

/// One file into a log: an MCAP file (by its magic bytes) or delimited text.
fn read_log(path: &str, imu: bool, opts: &ReadOptions) -> Result<scan::Log, IoError> {
    if mcap::is_mcap(path) {
        mcap::read_log(path, imu, opts)
    } else {
        scan::read_log(path, imu, opts)
    }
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
