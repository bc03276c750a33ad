//! How to read a user's files: axes, column names, units, delimiter, gap limits, and the
//! events (bridged gaps) a reading reports.

use serde::{Deserialize, Serialize};

use super::*;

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
    /// Forward-right-down (KF-GINS, aviation).
    pub const FRD: Self = Self {
        map: [(1, 1), (0, 1), (2, -1)],
    };
    /// Forward-left-up (ROS, REP 103).
    pub const FLU: Self = Self {
        map: [(1, 1), (0, -1), (2, 1)],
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

    pub(super) fn byte(self) -> u8 {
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

/// The layout of the IMU file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImuFormat {
    /// Delimited text with a header naming the columns (the schema, or [`Columns`]).
    #[default]
    Csv,
    /// KF-GINS's IMU text file: no header, blank-separated, columns time (s),
    /// Δθ x y z (rad), Δv x y z (m/s) in forward-right-down axes; further columns
    /// are ignored.
    KfGins,
}

impl ImuFormat {
    /// Parses `csv` or `kf-gins`.
    pub fn parse(s: &str) -> Result<Self, IoError> {
        match s {
            "csv" => Ok(Self::Csv),
            "kf-gins" | "kfgins" => Ok(Self::KfGins),
            _ => Err(IoError::BadOption {
                name: "imu-format".to_owned(),
                message: format!("{:?}: use csv or kf-gins", text::shorten(s)),
            }),
        }
    }
}

/// How [`read_drive`] reads a pair of files.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Column names.
    pub columns: Columns,
    /// The IMU's axes; `None`: the format's own (right-forward-up for CSV,
    /// forward-right-down for KF-GINS, forward-left-up for a ROS 2 log).
    pub axes: Option<ImuAxes>,
    /// The IMU file's layout (an MCAP file is recognised by its content).
    pub imu_format: ImuFormat,
    /// The IMU topic of an MCAP file (default: its only `sensor_msgs/msg/Imu` topic).
    pub imu_topic: Option<String>,
    /// The odometer topic of an MCAP file (default: its only `nav_msgs/msg/Odometry`
    /// or `geometry_msgs/msg/TwistStamped` topic).
    pub odo_topic: Option<String>,
    /// Field separator.
    pub delimiter: Delimiter,
    /// Units of the files.
    pub units: Units,
    /// The longest IMU gap bridged (s).
    pub max_imu_gap_s: f64,
    /// The longest odometer dropout bridged (s).
    pub max_odo_gap_s: f64,
    /// The odometer's declared latency (s): its timestamps are this much later than
    /// the readings, so they are moved back by it before the odometer is laid onto
    /// the IMU grid.
    pub odo_delay_s: f64,
}

/// Default of [`ReadOptions::max_imu_gap_s`].
pub const DEFAULT_MAX_IMU_GAP_S: f64 = 0.5;
/// Default of [`ReadOptions::max_odo_gap_s`].
pub const DEFAULT_MAX_ODO_GAP_S: f64 = 30.0;

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            columns: Columns::default(),
            axes: None,
            imu_format: ImuFormat::Csv,
            imu_topic: None,
            odo_topic: None,
            delimiter: Delimiter::Comma,
            units: Units::default(),
            max_imu_gap_s: DEFAULT_MAX_IMU_GAP_S,
            max_odo_gap_s: DEFAULT_MAX_ODO_GAP_S,
            odo_delay_s: 0.0,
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
            InputEventKind::ImuGap => {
                "IMU gap bridged (increments spread or rates interpolated over it)"
            }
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
