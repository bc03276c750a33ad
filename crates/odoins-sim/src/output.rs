//! What a simulation produces: the sensor streams, the truth and the true
//! sensor parameters.

use odoins_attitude::frame::B;
use odoins_attitude::frame::N;
use odoins_attitude::{Dcm, MountingAngles, NavAttitude, Vec3};
use serde::{Deserialize, Serialize};

use crate::earth::Position;

/// One IMU sample: the integrals over `(t_{k−1}, t_k]`, stamped `t_k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// End of the integration interval (s); the first sample is at `1/fs`.
    pub t_s: f64,
    /// Angle increment `∫ ω_ib^b dt` with sensor errors (rad).
    pub dtheta_b: Vec3<B>,
    /// Velocity increment `∫ f^b dt` with sensor errors (m/s).
    pub dv_b: Vec3<B>,
}

/// One odometer sample at an IMU epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdoSample {
    /// Time stamp (s), equal to the IMU sample's.
    pub t_s: f64,
    /// Speed reading at `t_s` (m/s): eq. (4), `(1/k)·` the forward speed of Q.
    pub speed_mps: f64,
    /// Distance increment over `(t_{k−1}, t_k]` (m), scaled by `1/k` likewise.
    pub dist_m: f64,
}

/// One simulated GNSS fix ([`crate::GnssConfig`]): the antenna's position
/// and horizontal velocity with their errors, in the units of a GNSS file
/// (degrees at the edge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssSample {
    /// Time stamp (s), an IMU epoch.
    pub t_s: f64,
    /// Latitude of the antenna (deg).
    pub lat_deg: f64,
    /// Longitude of the antenna (deg).
    pub lon_deg: f64,
    /// Height of the antenna above the ellipsoid (m).
    pub height_m: f64,
    /// Speed over ground (m/s, ≥ 0).
    pub speed_mps: f64,
    /// Course over ground (deg clockwise from north, in [0, 360)); noise
    /// about 0° at standstill.
    pub course_deg: f64,
}

/// The truth at one epoch (`t = 0` and every IMU epoch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Time (s).
    pub t_s: f64,
    /// Position of the IMU point P.
    pub pos: Position,
    /// Velocity of P over the Earth, ENU (m/s).
    pub v_n: Vec3<N>,
    /// Attitude of the IMU body frame (heading, pitch, roll).
    pub attitude: NavAttitude,
    /// Attitude of the IMU body frame, `C_b^n`.
    pub c_b_n: Dcm<B, N>,
    /// Body rate over the navigation frame, `ω_nb^b` (rad/s).
    pub omega_nb_b: Vec3<B>,
}

/// What the vehicle does in a span of the drive (from the drive's definition).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ManoeuvreKind {
    /// Speed zero, attitude constant.
    Stationary,
    /// Speed increasing, attitude constant unless another span overlaps.
    Accelerate,
    /// Speed decreasing.
    Decelerate,
    /// Constant non-zero speed and constant attitude.
    Cruise,
    /// Heading changing.
    Turn,
    /// Pitch (grade) changing.
    Pitch,
    /// Roll (bank) changing.
    Roll,
}

/// A manoeuvre and when it happens.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ManoeuvreSpan {
    /// What happens.
    pub kind: ManoeuvreKind,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// The sensor parameters actually used, in SI, for evaluating estimators
/// (never for feeding them). Body-frame vectors are `[x, y, z]` arrays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthParams {
    /// Seed of the noise generators.
    pub seed: u64,
    /// Constant gyro drift `b_g` (rad/s, body).
    pub gyro_bias_b_radps: Vec3<B>,
    /// Constant accelerometer bias `b_a` (m/s², body).
    pub accel_bias_b_mps2: Vec3<B>,
    /// Gyro `I + S` multiplies the true increment: scale factors on the
    /// diagonal, misalignments off it (rows are sensor axes).
    pub gyro_scale_misalignment: [[f64; 3]; 3],
    /// Accelerometer scale/misalignment matrix `S`, as the gyro's.
    pub accel_scale_misalignment: [[f64; 3]; 3],
    /// Angle random walk density (rad/√s).
    pub gyro_arw_rad_per_sqrt_s: f64,
    /// Velocity random walk density (m/s/√s).
    pub accel_vrw_mps_per_sqrt_s: f64,
    /// Gauss–Markov gyro bias σ (rad/s) and correlation time (s); σ = 0: off.
    pub gyro_bias_instability_radps: f64,
    /// Correlation time of the gyro Gauss–Markov bias (s).
    pub gyro_bias_correlation_time_s: f64,
    /// Gauss–Markov accelerometer bias σ (m/s²); 0: off.
    pub accel_bias_instability_mps2: f64,
    /// Correlation time of the accelerometer Gauss–Markov bias (s).
    pub accel_bias_correlation_time_s: f64,
    /// Gyro pulse quantum (rad); 0: off.
    pub gyro_quantum_rad: f64,
    /// Velocity-increment quantum (m/s); 0: off.
    pub accel_quantum_mps: f64,
    /// Odometer scale factor `k` (eq. 4).
    pub odometer_k: f64,
    /// Mounting angles (rad), eq. (3).
    pub mounting: MountingAngles,
    /// Lever arm `l^b` from P to Q (m, body).
    pub lever_arm_b_m: Vec3<B>,
    /// Odometer speed white noise (m/s, 1σ per sample).
    pub odometer_speed_noise_mps: f64,
    /// Odometer distance white noise (m, 1σ per sample).
    pub odometer_distance_noise_m: f64,
    /// Distance per pulse (m); 0: off.
    pub odometer_distance_per_pulse_m: f64,
    /// Odometer latency (s).
    pub odometer_delay_s: f64,
}

/// Everything one simulation run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutput {
    /// Sample rate (Hz).
    pub rate_hz: f64,
    /// IMU samples, `k = 1..=n`.
    pub imu: Vec<ImuSample>,
    /// Odometer samples at the IMU epochs.
    pub odo: Vec<OdoSample>,
    /// Truth at `t = 0` and every IMU epoch (`n + 1` samples).
    pub truth: Vec<TruthSample>,
    /// True sensor parameters.
    pub truth_params: TruthParams,
    /// The drive's manoeuvres, in order of start time.
    pub manoeuvres: Vec<ManoeuvreSpan>,
    /// GNSS fixes (empty without a `[gnss]` section), `t = 0` first.
    pub gnss: Vec<GnssSample>,
}
