//! Reading a recorded drive's inputs, the one way both the command line (`align`,
//! `observe`) and [`crate::api`] do it: the sensors file, the reading options in
//! their order of precedence, then the drive, the settings and the report's
//! source label. One function, so the Python package cannot drift from the CLI.

use std::path::Path;

use crate::io::{self, Delimiter, ImuAxes, ImuFormat, IoError, ReadOptions, SensorsFile};
use crate::pipeline::{Settings, StreamedDrive};
use crate::report::{Event, Report};

/// The largest sensors file read (bytes): a data sheet, not a data file.
pub(crate) const MAX_SENSORS_BYTES: u64 = 1 << 20;

/// A sensors file's text and name, refused above [`MAX_SENSORS_BYTES`] (shared by
/// every command that takes `--sensors`, and by [`crate::api`]).
pub(crate) fn read_sensors_text(p: &Path) -> Result<(String, String), IoError> {
    let name = p.display().to_string();
    let meta = std::fs::metadata(p).map_err(|source| IoError::File {
        path: name.clone(),
        source,
    })?;
    if meta.len() > MAX_SENSORS_BYTES {
        return Err(IoError::TooLarge {
            path: name,
            what: format!("{} bytes", meta.len()),
            limit: "1 MiB for a sensors file".to_owned(),
        });
    }
    let text = std::fs::read_to_string(p).map_err(|source| IoError::File {
        path: name.clone(),
        source,
    })?;
    Ok((text, name))
}

/// The reading options given beside the sensors file (the CLI's flags of the
/// same names; `None`/empty: not given). They override the sensors file's
/// `[columns]` and `[input]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct InputFlags {
    /// `--imu-axes` (e.g. `frd`).
    pub imu_axes: Option<String>,
    /// `--imu-format`.
    pub imu_format: Option<String>,
    /// `--imu-topic`.
    pub imu_topic: Option<String>,
    /// `--odo-topic`.
    pub odo_topic: Option<String>,
    /// `--time-column`.
    pub time_column: Option<String>,
    /// `--odo-speed-column`.
    pub odo_speed_column: Option<String>,
    /// `--wheels`.
    pub wheels: Vec<String>,
    /// `--delimiter`.
    pub delimiter: Option<String>,
    /// `--max-imu-gap-s`.
    pub max_imu_gap_s: Option<f64>,
    /// `--max-odo-gap-s`.
    pub max_odo_gap_s: Option<f64>,
    /// `--odo-delay-s`.
    pub odo_delay_s: Option<f64>,
    /// `--no-odo-offset-compensation`.
    pub no_odo_offset_compensation: bool,
}

impl InputFlags {
    /// The reading options: defaults, then the sensors file's `[columns]`,
    /// `[units]`, `[input]` (`sensors`: its text and name), then these flags.
    pub(crate) fn read_options(
        &self,
        sensors: Option<(&str, &str)>,
    ) -> Result<ReadOptions, IoError> {
        let mut o = ReadOptions::default();
        if let Some((text, name)) = sensors {
            o = io::read_options(text, name, o)?;
        }
        if let Some(axes) = &self.imu_axes {
            o.axes = Some(ImuAxes::parse(axes)?);
        }
        if let Some(f) = &self.imu_format {
            o.imu_format = ImuFormat::parse(f)?;
        }
        if self.imu_topic.is_some() {
            o.imu_topic.clone_from(&self.imu_topic);
        }
        if self.odo_topic.is_some() {
            o.odo_topic.clone_from(&self.odo_topic);
        }
        if let Some(t) = &self.time_column {
            o.columns.time.clone_from(t);
        }
        if let Some(c) = &self.odo_speed_column {
            o.columns.speed.clone_from(c);
        }
        if !self.wheels.is_empty() {
            o.columns.wheels.clone_from(&self.wheels);
        }
        if let Some(d) = &self.delimiter {
            o.delimiter = Delimiter::parse(d)?;
        }
        if let Some(v) = self.max_imu_gap_s {
            o.max_imu_gap_s = v;
        }
        if let Some(v) = self.max_odo_gap_s {
            o.max_odo_gap_s = v;
        }
        if let Some(v) = self.odo_delay_s {
            o.odo_delay_s = v;
        }
        Ok(o)
    }
}

/// Everything but the data files: the sensors file parsed and the reading
/// options resolved. Split from [`Prepared::read`] so that a bad sensors file or
/// option is reported before any data is touched (the API writes its tables in
/// between).
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// The sensors file (its defaults without one).
    pub sensors: SensorsFile,
    /// How the data files are read.
    pub options: ReadOptions,
    /// Whether a sensors file was given (the `sensors_file_given` health check).
    sensors_given: bool,
    /// `--no-odo-offset-compensation`.
    no_odo_offset_compensation: bool,
}

/// Parses the sensors file (`sensors`: its text and name) and resolves the
/// reading options.
pub(crate) fn prepare(
    sensors: Option<(&str, &str)>,
    flags: &InputFlags,
) -> Result<Prepared, IoError> {
    let parsed = match sensors {
        None => SensorsFile::default(),
        Some((text, name)) => io::parse_sensors(text, name)?,
    };
    let options = flags.read_options(sensors)?;
    Ok(Prepared {
        sensors: parsed,
        options,
        sensors_given: sensors.is_some(),
        no_odo_offset_compensation: flags.no_odo_offset_compensation,
    })
}

/// A drive read once into a sample store, with its settings and the report's
/// source label (`<imu> + <odo>`, and a note when the location was assumed).
pub(crate) struct Inputs {
    /// The drive.
    pub drive: StreamedDrive,
    /// Location, noise and options, resolved.
    pub settings: Settings,
    /// The report's `source`.
    pub source: String,
}

impl Prepared {
    /// Reads the IMU and odometer files with these options.
    pub(crate) fn read(&self, imu: &str, odo: &str) -> Result<Inputs, IoError> {
        let drive = io::read_drive(imu, odo, &self.options)?;
        // Latitude sets gravity, Earth rate and the gyrocompass heading: say so in
        // the report (and the table's first line) when it was not given.
        let assumed = if self.sensors.location.is_none() {
            " (no [location] in a sensors file: assumed Harbin 45.75° N, 126.63° E, 150 m)"
        } else {
            ""
        };
        let mut settings = Settings::from_sensors(&self.sensors);
        settings.sensors_file_given = self.sensors_given;
        settings.compensate_odo_offset = !self.no_odo_offset_compensation;
        Ok(Inputs {
            drive,
            settings,
            source: format!("{imu} + {odo}{assumed}"),
        })
    }
}

/// Adds the reader's events (the gaps it bridged) to a report of the drive,
/// beside the pipeline's own, in time order.
pub(crate) fn add_input_events(report: &mut Report, drive: &StreamedDrive) {
    report
        .events
        .extend(drive.events.iter().map(Event::from_input));
    report
        .events
        .sort_by(|x, y| x.start_s.total_cmp(&y.start_s));
}
