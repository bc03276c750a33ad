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
//! ([`precalibrate`], [`coarse_align`], [`fine_align`], [`ErrorStateKf`]).
//! The TYPE1 windows are plain `[start, end)` sample ranges, so the API does not
//! depend on `odoins-observe`'s types.
//!
//! ## Measured on the default drive (`Scenario::paper_table1()`, `tests/it/filter.rs`)
//! | | paper | here (seed 1) | 20-run RMS | filter 1σ |
//! | --- | --- | --- | --- | --- |
//! | pre-calibration k / αx / αz | — | 0.015 % / 0.06′ / 0.04′ | (6 seeds) 0.019 % / 0.15′ / 0.09′ | formal 0.013 % |
//! | k | 0.01 % | 0.0024 % | 0.0020 % | 0.0018 % |
//! | αx, αz | 1′ | 0.02′, 0.03′ | 0.076′, 0.055′ | 0.10′, 0.05′ |
//! | lever arm x, y, z | 0.1 m | 1.3, 0.04, 7 mm | 1.4, 0.5, 6 mm | 1.2, 0.6, 7 mm |
//! | level | 0.1′ | 0.015′, 0.004′ | 0.008′, 0.006′ | 0.008′ |
//! | heading | 0.5′ | 1.04′ | 0.77′ | 0.87′ |
//!
//! Mean NEES over the 20 runs (true biases drawn from the priors) 15.9, inside
//! the 95 % interval [15.5, 20.7] for 18 states. The heading figure of the
//! paper is **out of reach** with the assumed sensor: heading is only
//! observable through gyrocompassing, `δψ ≈ ε_E/(ω_ie cos L)`, and a filter
//! linearised about the truth (test-side, same priors and noise) reaches
//! σ = 0.86′ — the bound; the EKF's own σ is 0.875′. Coarse alignment alone:
//! level 0.08′, heading 5.8′ (≈ the 6.5′ gyrocompassing floor of 0.02 °/h).
//! From the paper's `[1 1 10]°` start ([`StartMode::GivenAttitude`]) the same
//! accuracies are reached. A 1 s wheel slip (odometer +30 %) is rejected by
//! the NIS gate (ungated it costs 0.12 % of `k`). Time in release (criterion,
//! group `filter`): one covariance prediction 1.05 µs (dense form 3.3 µs), one
//! update 1.27 µs, the whole 600 s alignment 56 ms (coarse alignment ≈ 12 ms,
//! the EKF with its 100 Hz mechanization the rest); up to ~3× that while the
//! shared 2-core machine is busy.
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
