//! # odoins-filter
//!
//! In-motion alignment and odometer calibration of a land-vehicle strapdown
//! INS, the paper's Section 4 algorithm, reading only sensor data (IMU
//! increments, odometer speeds) and configuration — never truth.
//!
//! 1. [`precal`] — analytic pre-calibration of the odometer scale factor `k`
//!    and the mounting angles `αx, αz` over the constant-attitude (TYPE1)
//!    windows (eqs. 21–23, 31–33, as a least-squares fit that eliminates the
//!    unknown constants; errata of eqs. 20 and 32 documented there).
//! 2. [`coarse`] — inertial-frame coarse alignment in motion with no prior
//!    attitude (eqs. 24–29), odometer velocity compensating the vehicle's
//!    acceleration, solved with Wahba's method (Lemma 1).
//! 3. [`ekf`] and [`fine`] — the error-state EKF fine alignment: the state
//!    layout ([`idx`], from `odoins_odometer::State`) and the filter model
//!    (initial covariance, process noise, measurement matrix and variances,
//!    feedback) beside the prediction and the Joseph-form update; full
//!    mechanization from `odoins-strapdown` (eqs. 1–2), constant biases and
//!    odometer parameters (eqs. 8–9), the eq. (34) odometer + non-holonomic
//!    measurement with the Jacobians of `odoins-odometer` (the lever-arm
//!    columns from the rate through a 3σ deadband,
//!    [`ekf::lever_arm_regressor_rate`]: a rate within its noise and bias
//!    error is no regressor), NIS gating, histories for the paper's Figs. 5–10.
//! 4. [`align`](mod@align) — the stages in order ([`Aligner`],
//!    [`align_in_passes`], [`align()`]); [`config`] holds what they are told
//!    besides the data. [`align_in_passes_aided`] adds [`Aiding`]: GNSS
//!    velocity updates ([`gnss`]: `z = ṽ^n + C̃_b^n (ω̂_nb^b × l_ant) − v_GNSS`,
//!    horizontal from speed and course, vertical from height differences;
//!    Jacobian checked by finite differences) and, without a TYPE1 window, an
//!    EKF started from the nominal odometer (`k = 1`, `αx = αz = 0`) with
//!    fixed priors ([`PreCalibration::nominal`]).
//! 5. [`consider`] — optional (off by default, [`AlignConfig::imu_errors`]):
//!    the IMU's scale factors and misalignments (18 parameters `c`: gyro and
//!    accelerometer `s` ×3, `m` ×6) as Schmidt consider parameters, not
//!    estimated but carried in the covariance: with
//!    `F_c = [−C_b^n e_i ω_j (gyro ij); +C_b^n e_i f_j (accelerometer ij)]`
//!    (finite-difference checked against the mechanization) and
//!    `Γ = (I T + F T²/2) F_c`, the prediction adds
//!    `Φ P_xc Γᵀ + Γ P_cx Φᵀ + Γ P_cc Γᵀ` to `P_xx` and sets
//!    `P_xc ← Φ P_xc + Γ P_cc`, an update `P_xc ← (I − K H) P_xc`; the 18
//!    filter states (`idx::N`) are unchanged.
//! 6. [`bridge`] — a short IMU gap a reader bridged ([`Sample::bridge`]: an
//!    increment log's total spread over the gap, a rate log's ends
//!    interpolated) gets no measurement update in its intervals and, at the
//!    first prediction after it, the covariance of the attitude and velocity
//!    error it leaves, `φ = C_b^n E`, `δv^n = −C_b^n V` with
//!    `E = Σ R_j u_ω,j`, `V = Σ R_j u_f,j + Ẽ_j × R_j Δv_j` over the unknown
//!    within-gap deviations `u` (a manoeuvre at an unknown instant sized by the
//!    change of the increments either side, with the pulse that keeps an
//!    increment log's known total, and a white-noise floor), checked against
//!    mechanized manoeuvres in its tests. A gap-free drive is unchanged bit for bit.
//!
//! The entry point is [`align()`]; each stage is usable on its own
//! ([`precalibrate`], [`coarse_align`], [`fine_align`], [`ErrorStateKf`]).
//! Every stage reads [`Sample`]s (an IMU increment and the odometer's mean
//! speed over its interval, finite by construction) and the one sensor
//! specification [`SensorNoise`]. The TYPE1 windows are plain `[start, end)`
//! sample ranges, so the API does not depend on `odoins-observe`'s types.
//!
//! ## Streaming
//! The batch functions are loops over streaming objects that take one sample
//! at a time (`push`, then `finish`), so a long log can be aligned in passes
//! over a file without holding it:
//! - [`PreCalibrator`] (pass 1, once the windows are known): holds the samples
//!   of the open window and [`precal::MAX_PAD_S`] on either side of it (nothing
//!   between windows), at most [`PreCalibrator::max_buffered_samples`]; windows longer than
//!   [`precal::MAX_WINDOW_S`] are fitted in pieces. Each fitted window is folded
//!   into a fixed set of sums.
//! - [`CoarseAligner`] (pass 2, self-contained start only): keeps 10 Hz block
//!   summaries of the first [`COARSE_WINDOW_S`] at most, not samples.
//! - [`Aligner`] (pass 3): the EKF per sample, from the given attitude
//!   ([`Aligner::new`]) or the coarse alignment ([`Aligner::with_coarse`]).
//!   History rows are taken with [`Aligner::drain_history`] as they fall due,
//!   or left for the result; `history_every_samples = 0` turns them off.
//! - [`FineAligner`]: the EKF alone, from a [`FineStart`].
//!
//! Streaming and batch give the same numbers bit for bit (one code path).
//!
//! The heading accuracy is bounded by gyrocompassing: heading is only
//! observable through `δψ ≈ ε_E/(ω_ie cos L)`, so the paper's 0.5′ is out of
//! reach with the assumed gyro at 45.75° N. A filter linearised about the
//! truth reaches σ = 0.878′ on the default drive, as does an independent
//! 100 Hz recursion, and the EKF's own σ is 0.878′. The limit is the gyro's
//! angle random walk (0.001 °/√h), not its 0.02 °/h drift: with 0.0005 °/√h
//! the bound is 0.485′ (`tests/it/honest.rs`; `tests/it/filter.rs` measures
//! the accuracies on the default drive; `benches/README.md` the run times).
//!
//! ## Example
//! A stationary IMU, levelled and facing north, with a vehicle that then
//! does nothing: too little excitation to calibrate, which is reported as an error.
//! ```
//! use odoins_attitude::Vec3;
//! use odoins_filter::{FilterError, Sample, precalibrate};
//! use odoins_strapdown::{ImuIncrement, SampleInterval};
//!
//! let dt = SampleInterval::from_hz(100.0).unwrap();
//! let still = ImuIncrement::from_rates(Vec3::zeros(), Vec3::new(0.0, 0.0, 9.8), dt);
//! let samples = vec![Sample::new(still, 0.0).unwrap(); 1000];
//! let err = precalibrate(&samples, dt, &[(0, 1000)]).unwrap_err();
//! assert!(matches!(err, FilterError::DegenerateCalibration { .. }));
//! ```

//! Streaming, with a known attitude and calibration: a vehicle standing still,
//! levelled and facing north, for 20 s.
//! ```
//! use odoins_attitude::{MountingAngles, NavAttitude, Vec3};
//! use odoins_filter::{
//!     AlignConfig, Aligner, OdometerPrior, PreCalibration, Sample, SensorNoise, StartMode,
//! };
//! use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};
//!
//! let dt = SampleInterval::from_hz(100.0).unwrap();
//! let noise = SensorNoise {
//!     gyro_arw_rad_per_sqrt_s: 3e-7,
//!     accel_vrw_mps_per_sqrt_s: 1e-4,
//!     odo_speed_sigma_mps: 0.01,
//!     nhc_sigma_mps: 1e-3,
//!     gyro_bias_sigma_radps: 1e-7,
//!     accel_bias_sigma_mps2: 1e-3,
//!     gyro_bias_rw_radps_per_sqrt_s: 0.0,
//!     accel_bias_rw_mps2_per_sqrt_s: 0.0,
//! };
//! let prior = OdometerPrior {
//!     lever_arm_b_m: [0.0; 3],
//!     lever_arm_sigma_m: 1.0,
//!     k_sigma: 1e-3,
//!     alpha_sigma_rad: 1e-3,
//!     alpha_y_rad: 0.0,
//!     velocity_sigma_mps: 0.1,
//! };
//! let start = StartMode::GivenAttitude {
//!     c_b_n: NavAttitude::level_with_heading(0.0).to_dcm(),
//!     sigma_level_rad: 1e-3,
//!     sigma_heading_rad: 1e-2,
//!     heading_hold_s: 0.0,
//! };
//! let location = Geodetic::from_degrees(45.75, 126.63, 150.0);
//! let cfg = AlignConfig::new(location, noise, prior, start);
//! // A calibration from an earlier drive (normally a `PreCalibrator` pass).
//! let precal = PreCalibration {
//!     k: 1.0,
//!     mounting: MountingAngles::ZERO,
//!     w_b: Vec3::new(0.0, 1.0, 0.0),
//!     formal_sigma_k: 1e-4,
//!     formal_sigma_alpha_x_rad: 1e-4,
//!     formal_sigma_alpha_z_rad: 1e-4,
//!     sigma_k: 1e-4,
//!     sigma_alpha_x_rad: 1e-4,
//!     sigma_alpha_z_rad: 1e-4,
//!     windows_used: 1,
//!     samples_used: 1000,
//!     rms_residual_mps: 1e-3,
//!     windows_refused: 0,
//!     refused_only: false,
//!     windows_excluded: 0,
//!     samples_down_weighted: 0,
//! };
//! // Body axes = ENU (level, facing north): the gyros read the Earth rate.
//! let omega_ie = odoins_strapdown::earth::earth_rate_n(location.lat_rad);
//! let g = odoins_strapdown::earth::gravity_n(&location).as_vector().norm();
//! let w_b = Vec3::from_vector(*omega_ie.as_vector());
//! let still = ImuIncrement::from_rates(w_b, Vec3::new(0.0, 0.0, g), dt);
//! let still = Sample::new(still, 0.0).unwrap();
//! let mut aligner = Aligner::new(dt, &cfg, &precal).unwrap();
//! let mut rows = 0;
//! for _ in 0..2000 {
//!     aligner.push(&still).unwrap();
//!     rows += aligner.drain_history().count(); // or write them out
//! }
//! assert_eq!(aligner.buffered_history_rows(), 0);
//! let result = aligner.finish().unwrap();
//! assert_eq!(rows, 21); // t = 0, 1, …, 20 s
//! assert!(result.history.is_empty()); // all taken
//! assert!(result.estimate.nav.v_n.norm() < 1e-3, "{:?}", result.estimate.nav.v_n);
//! ```

pub mod align;
pub mod bound;
pub mod bridge;
pub mod coarse;
pub mod config;
pub mod consider;
pub mod ekf;
pub mod error;
pub mod faults;
pub mod fine;
pub mod gnss;
pub mod lag;
pub mod monitor;
pub mod pad;
pub mod precal;
pub mod reset;
pub mod smooth;

pub use align::{
    Aiding, AlignResult, Aligner, Sink, align, align_in_passes, align_in_passes_aided,
};
pub use bound::{BoundResult, BoundRow, CovarianceBound, NominalEpoch};
pub use coarse::{
    CoarseAligner, CoarseAlignment, CoarseConfig, LEVELLING_WINDOW_S, coarse_align,
    levelled_attitude,
};
pub use config::{
    AlignConfig, CHI2_3_999, COARSE_WINDOW_S, CalibrationPrior, OdometerPrior,
    PRECAL_SIGMA_INFLATION, StartMode,
};
pub use consider::ImuErrorPrior;
pub use ekf::{
    Covariance, ErrorStateKf, LinearisationPoint, MeasurementMatrix, ProcessNoise, idx,
    initial_covariance, measurement_matrix, measurement_variances, process_noise,
};
pub use error::FilterError;
pub use fine::{
    Estimate, FineAligner, FineResult, FineStart, HistoryRow, Recovery, UpdateStats, fine_align,
};
pub use gnss::{GnssAiding, GnssStats, GnssVelocityFix};
pub use lag::IntervalLag;
pub use odoins_odometer::{Sample, SensorNoise};
pub use precal::{PreCalibration, PreCalibrator, SpeedNoise, precalibrate};
pub use reset::carry_over_velocity_feedback;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

/// Seeded standard normal draws for the crate's Monte Carlo unit tests:
/// xorshift uniforms, Box–Muller's cosine branch.
#[cfg(test)]
pub(crate) fn test_normals(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        let mut u = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 11) as f64 + 1.0) / (1u64 << 53) as f64
        };
        let (u1, u2) = (u(), u());
        (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
    }
}
