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
//! 3. [`ekf`] and [`align`] — the error-state EKF fine alignment: full
//!    mechanization from `odoins-strapdown` (eqs. 1–2), constant biases and
//!    odometer parameters (eqs. 8–9), the eq. (34) odometer + non-holonomic
//!    measurement with the Jacobians of `odoins-odometer`, Joseph-form update,
//!    NIS gating, histories for the paper's Figs. 5–10.
//!
//! The entry point is [`align()`]; each stage is usable on its own
//! ([`precalibrate`], [`coarse_align`], [`fine_align`]).
//!
//! ## Example
//! A stationary IMU, levelled and facing north, with a vehicle that then
//! does nothing: too little excitation to calibrate, which is reported as an error.
//! ```
//! use odoins_attitude::Vec3;
//! use odoins_filter::{FilterError, precalibrate};
//! use odoins_strapdown::{ImuIncrement, SampleInterval};
//!
//! let dt = SampleInterval::from_hz(100.0).unwrap();
//! let still = ImuIncrement::from_rates(Vec3::zeros(), Vec3::new(0.0, 0.0, 9.8), dt);
//! let imu = vec![still; 1000];
//! let odo = vec![0.0; 1000];
//! let err = precalibrate(&imu, &odo, dt, &[(0, 1000)]).unwrap_err();
//! assert!(matches!(err, FilterError::DegenerateCalibration { .. }));
//! ```

pub mod align;
pub mod coarse;
pub mod ekf;
pub mod error;
pub mod precal;

pub use align::{
    AlignConfig, AlignResult, Estimate, FineResult, FineStart, HistoryRow, OdometerPrior,
    SensorNoise, StartMode, UpdateStats, align, fine_align, initial_covariance, measurement_matrix,
    measurement_variances, process_noise,
};
pub use coarse::{CoarseAlignment, CoarseConfig, coarse_align};
pub use ekf::{Covariance, ErrorStateKf, LinearisationPoint, MeasurementMatrix, ProcessNoise, idx};
pub use error::FilterError;
pub use precal::{PreCalibration, precalibrate};
