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
//! 3. [`ekf`] and [`align`](mod@align) — the error-state EKF fine alignment: full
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
//! ## Streaming
//! The batch functions are loops over streaming objects that take one sample
//! at a time (`push`, then `finish`), so a long log can be aligned in passes
//! over a file without holding it:
//! - [`PreCalibrator`] (pass 1, once the windows are known): holds the samples
//!   of the open window and [`precal::MAX_PAD_S`] on either side of it (nothing
//!   between windows), at most [`PreCalibrator::max_buffered_samples`]; windows longer than
//!   [`precal::MAX_WINDOW_S`] are fitted in pieces. Each fitted window is folded
//!   into a fixed set of sums.
//! - [`Aligner`] (pass 2): the EKF per sample; in self-contained mode it first
//!   holds the coarse-alignment prefix (`coarse_end_index + 1` samples; the
//!   whole drive if `None`) and replays it. History rows are taken with
//!   [`Aligner::drain_history`] as they fall due, or left for the result;
//!   `history_every_samples = 0` turns them off. [`Aligner::with_coarse`]
//!   starts from a coarse alignment solved in an earlier pass
//!   ([`CoarseAligner`], which keeps 10 Hz block summaries instead of samples).
//! - [`FineAligner`]: the EKF alone, from a [`FineStart`].
//!
//! Streaming and batch give the same numbers bit for bit (one code path).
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
//! group `filter`, median): the whole 600 s alignment 24.7 ms (37 ms before
//! the in-place prediction, the regrouped update and the single body-frame
//! pass of the coarse alignment), streamed sample by sample 25.8 ms, the
//! pre-calibration alone 0.84 ms; one covariance prediction 0.56 µs (dense
//! form 3.0 µs), one update 0.85 µs. The rest is mostly the 100 Hz
//! mechanization (`odoins-strapdown`, ~18 %). Up to ~2× that while the shared
//! 2-core machine is busy.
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

//! Streaming, with a known attitude and calibration: a vehicle standing still,
//! levelled and facing north, for 20 s.
//! ```
//! use odoins_attitude::{MountingAngles, NavAttitude, Vec3};
//! use odoins_filter::{
//!     AlignConfig, Aligner, OdometerPrior, PreCalibration, SensorNoise, StartMode,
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
//!     windows_used: 1,
//!     samples_used: 1000,
//!     rms_residual_mps: 1e-3,
//! };
//! // Body axes = ENU (level, facing north): the gyros read the Earth rate.
//! let omega_ie = odoins_strapdown::earth::earth_rate_n(location.lat_rad);
//! let g = odoins_strapdown::earth::gravity_n(&location).as_vector().norm();
//! let w_b = Vec3::from_vector(*omega_ie.as_vector());
//! let still = ImuIncrement::from_rates(w_b, Vec3::new(0.0, 0.0, g), dt);
//! let mut aligner = Aligner::new(dt, &cfg, &precal).unwrap();
//! let mut rows = 0;
//! for _ in 0..2000 {
//!     aligner.push(&still, 0.0).unwrap();
//!     rows += aligner.drain_history().count(); // or write them out
//! }
//! assert_eq!(aligner.buffered_samples(), 0);
//! let result = aligner.finish().unwrap();
//! assert_eq!(rows, 21); // t = 0, 1, …, 20 s
//! assert!(result.history.is_empty()); // all taken
//! assert!(result.estimate.nav.v_n.norm() < 1e-3, "{:?}", result.estimate.nav.v_n);
//! ```

pub mod align;
pub mod coarse;
pub mod ekf;
pub mod error;
pub mod faults;
pub mod monitor;
pub mod precal;

pub use align::{
    AlignConfig, AlignResult, Aligner, COARSE_WINDOW_S, Estimate, FineAligner, FineResult,
    FineStart, HistoryRow, OdometerPrior, SensorNoise, Sink, StartMode, UpdateStats, align,
    align_in_passes, fine_align, initial_covariance, measurement_matrix, measurement_variances,
    process_noise,
};
pub use coarse::{CoarseAligner, CoarseAlignment, CoarseConfig, coarse_align};
pub use ekf::{Covariance, ErrorStateKf, LinearisationPoint, MeasurementMatrix, ProcessNoise, idx};
pub use error::FilterError;
pub use precal::{PreCalibration, PreCalibrator, precalibrate};
