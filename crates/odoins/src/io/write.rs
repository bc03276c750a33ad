//! The in-memory drive of a simulation and the CSV files `odoins simulate` writes (the
//! schema `align` reads), written atomically.

use serde::{Deserialize, Serialize};

use super::*;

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
    /// How the speeds' noise was made from the readings (what the
    /// pre-calibration's errors-in-variables correction needs).
    pub odo_speed_noise: odoins_filter::SpeedNoise,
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
