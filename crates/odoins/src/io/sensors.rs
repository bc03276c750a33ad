//! The sensors TOML (`--sensors`): location, noise, and the `[columns]`, `[units]`,
//! `[input]` sections of a user's own files, with their ranges checked.

use serde::{Deserialize, Serialize};

use super::*;

/// Location and noise of a recorded drive (`--sensors sensors.toml`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsFile {
    /// Where the drive starts.
    pub location: Option<LocationToml>,
    /// Sensor noise and prior uncertainties; absent fields keep the pipeline's defaults.
    #[serde(default)]
    pub noise: NoiseToml,
    /// GNSS σ and antenna lever arm (`--gnss`); absent fields take the defaults
    /// of [`GnssToml`].
    #[serde(default)]
    pub gnss: GnssToml,
    /// IMU scale-factor and misalignment σ carried as consider parameters;
    /// absent = none (a navigation-grade IMU). Not written when empty, so a
    /// sensors file written for a drive without them is as before.
    #[serde(default, skip_serializing_if = "ImuErrorsToml::is_empty")]
    pub imu_errors: ImuErrorsToml,
}

/// `[imu_errors]` of a sensors file: prior 1σ of the IMU's scale-factor and
/// axis-misalignment errors, the same for every axis; the filter carries
/// them as consider parameters (`odoins_filter::consider`: not estimated,
/// but their uncertainty enters every σ). All optional; absent = 0 = not
/// carried.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuErrorsToml {
    /// Gyro scale factor 1σ per axis (ppm).
    pub gyro_scale_ppm: Option<f64>,
    /// Accelerometer scale factor 1σ per axis (ppm).
    pub accel_scale_ppm: Option<f64>,
    /// Gyro axis misalignment 1σ, each of the six (arcsec).
    pub gyro_misalignment_arcsec: Option<f64>,
    /// Accelerometer axis misalignment 1σ, each of the six (arcsec).
    pub accel_misalignment_arcsec: Option<f64>,
}

impl ImuErrorsToml {
    /// Whether no field is given.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// Largest σ `[imu_errors]` accepts for a scale factor (ppm): 10 % — beyond,
/// the first-order error model is meaningless.
pub const MAX_IMU_SCALE_PPM: f64 = 1e5;
/// Largest σ `[imu_errors]` accepts for a misalignment (arcsec): 1°.
pub const MAX_IMU_MISALIGNMENT_ARCSEC: f64 = 3600.0;

/// `[gnss]` of a sensors file: σ of a GNSS file (`align --gnss`) whose rows
/// carry none, and the antenna's lever arm. All optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssToml {
    /// Horizontal position 1σ (m; default [`DEFAULT_GNSS_POSITION_SIGMA_M`]).
    /// Read and range-checked; positions are not measurements of the EKF
    /// (position is not a state), only the location and, for a file without
    /// speed and course, velocities from their differences
    /// ([`GnssToml::position_velocity_sigma_mps`]).
    pub position_sigma_m: Option<f64>,
    /// Speed over ground 1σ (m/s; default [`DEFAULT_GNSS_SPEED_SIGMA_MPS`]).
    pub speed_sigma_mps: Option<f64>,
    /// Course over ground 1σ (deg; default [`DEFAULT_GNSS_COURSE_SIGMA_DEG`]).
    pub course_sigma_deg: Option<f64>,
    /// 1σ of a vertical velocity from the heights of fixes 1 s apart (m/s;
    /// default [`DEFAULT_GNSS_VERTICAL_SPEED_SIGMA_MPS`]).
    pub vertical_speed_sigma_mps: Option<f64>,
    /// 1σ per horizontal axis of a velocity from the positions of two fixes
    /// [`crate::pipeline::GNSS_HORIZONTAL_WINDOW_S`] apart, used when the file
    /// has no speed and course columns (m/s; default
    /// [`DEFAULT_GNSS_POSITION_VELOCITY_SIGMA_MPS`]).
    pub position_velocity_sigma_mps: Option<f64>,
    /// Antenna position in the IMU body frame, right-forward-up (m; default 0).
    pub lever_arm_m: Option<[f64; 3]>,
    /// The fixes' latency (s; default 0): their timestamps are this much later
    /// than the measurement, so they are moved back by it (as `--odo-delay-s`).
    pub delay_s: Option<f64>,
    /// Correlation time of the speed and course errors (s; default
    /// [`DEFAULT_GNSS_CORRELATION_TIME_S`]): fixes closer than this share most
    /// of their error (the receiver's filter, multipath, its own latency), so
    /// each one's σ is inflated by `√(τ / interval)` and a correlation time's
    /// worth of fixes counts as one independent measurement. 0 treats every
    /// fix as independent.
    pub correlation_time_s: Option<f64>,
}

/// Default of [`GnssToml::position_sigma_m`]: a u-blox fix without corrections.
pub const DEFAULT_GNSS_POSITION_SIGMA_M: f64 = 2.5;
/// Default of [`GnssToml::speed_sigma_mps`]: a consumer receiver's Doppler speed
/// with the time-correlated part of its error (its own 1σ estimate is often 0.1–0.5).
pub const DEFAULT_GNSS_SPEED_SIGMA_MPS: f64 = 0.2;
/// Default of [`GnssToml::course_sigma_deg`] at driving speed.
pub const DEFAULT_GNSS_COURSE_SIGMA_DEG: f64 = 1.0;
/// Default of [`GnssToml::correlation_time_s`]: a consumer receiver's speed
/// and course errors are correlated over about a second (its navigation
/// filter's time constant); treating 10 Hz fixes as independent would shrink
/// σ(k) by √10 below what the data support (comma2k19, `figures/README.md`).
pub const DEFAULT_GNSS_CORRELATION_TIME_S: f64 = 1.0;
/// Default of [`GnssToml::vertical_speed_sigma_mps`].
pub const DEFAULT_GNSS_VERTICAL_SPEED_SIGMA_MPS: f64 = 0.15;
/// Default of [`GnssToml::position_velocity_sigma_mps`]: comma2k19's u-blox
/// positions 2 s apart give 0.11–0.13 m/s RMS along track (the fixes' arrival
/// times jitter by ±30 ms) and 0.025 m/s across, against the reference.
pub const DEFAULT_GNSS_POSITION_VELOCITY_SIGMA_MPS: f64 = 0.2;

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
    /// IMU file layout: `csv` (default) or `kf-gins` (as `--imu-format`).
    pub imu_format: Option<ImuFormat>,
    /// The longest IMU gap bridged (s).
    pub max_imu_gap_s: Option<f64>,
    /// The longest odometer dropout bridged (s).
    pub max_odo_gap_s: Option<f64>,
    /// The odometer's latency (s), as `--odo-delay-s`.
    pub odo_delay_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WholeToml {
    location: Option<LocationToml>,
    #[serde(default)]
    noise: NoiseToml,
    #[serde(default)]
    gnss: GnssToml,
    #[serde(default)]
    imu_errors: ImuErrorsToml,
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
    let g = s.gnss;
    for (name, v) in [
        ("gnss.position_sigma_m", g.position_sigma_m),
        ("gnss.speed_sigma_mps", g.speed_sigma_mps),
        ("gnss.course_sigma_deg", g.course_sigma_deg),
        ("gnss.vertical_speed_sigma_mps", g.vertical_speed_sigma_mps),
        (
            "gnss.position_velocity_sigma_mps",
            g.position_velocity_sigma_mps,
        ),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return Err(bad(name, v, "must be finite and > 0"));
            }
        }
    }
    if let Some(v) = g.delay_s
        && !(v.is_finite() && v.abs() <= MAX_ODO_DELAY_S)
    {
        return Err(bad(
            "gnss.delay_s",
            v,
            "must be a finite latency within ±1 s (as odo_delay_s)",
        ));
    }
    if let Some(v) = g.correlation_time_s
        && !(v.is_finite() && (0.0..=600.0).contains(&v))
    {
        return Err(bad(
            "gnss.correlation_time_s",
            v,
            "must be a finite time in seconds, 0 to 600",
        ));
    }
    if let Some(l) = g.lever_arm_m {
        for v in l {
            if !(v.is_finite() && v.abs() <= 100.0) {
                return Err(bad(
                    "gnss.lever_arm_m",
                    v,
                    "must be finite metres, at most 100 from the IMU",
                ));
            }
        }
    }
    let e = s.imu_errors;
    for (name, v, max) in [
        (
            "imu_errors.gyro_scale_ppm",
            e.gyro_scale_ppm,
            MAX_IMU_SCALE_PPM,
        ),
        (
            "imu_errors.accel_scale_ppm",
            e.accel_scale_ppm,
            MAX_IMU_SCALE_PPM,
        ),
        (
            "imu_errors.gyro_misalignment_arcsec",
            e.gyro_misalignment_arcsec,
            MAX_IMU_MISALIGNMENT_ARCSEC,
        ),
        (
            "imu_errors.accel_misalignment_arcsec",
            e.accel_misalignment_arcsec,
            MAX_IMU_MISALIGNMENT_ARCSEC,
        ),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && (0.0..=max).contains(&v))
        {
            return Err(bad(
                name,
                v,
                &format!("must be a 1σ in [0, {max}] (0 = not carried)"),
            ));
        }
    }
    Ok(SensorsFile {
        location: s.location,
        noise: s.noise,
        gnss: s.gnss,
        imu_errors: s.imu_errors,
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
        o.axes = Some(ImuAxes::parse(&a)?);
    }
    if let Some(f) = i.imu_format {
        o.imu_format = f;
    }
    if let Some(v) = i.max_imu_gap_s {
        o.max_imu_gap_s = v;
    }
    if let Some(v) = i.max_odo_gap_s {
        o.max_odo_gap_s = v;
    }
    if let Some(v) = i.odo_delay_s {
        o.odo_delay_s = v;
    }
    Ok(o)
}
