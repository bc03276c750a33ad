//! # odoins-observe
//!
//! The paper's Section 3 as a tool: a **global, segment-based observability
//! analysis** of odometer-aided strapdown INS alignment along a planned or
//! recorded drive, from sensor data only (IMU increments and odometer speed),
//! with a classical local cross-check. The sensors are described by the one
//! [`odoins_odometer::SensorNoise`] every odoins estimator reads.
//!
//! - [`detect`]: TYPE1 (constant attitude, `ḟ^b ≠ 0`), TYPE2 (constant-attitude
//!   segments, each an `α = k C_m^b ẏ − f^b`), TYPE3 (attitude manoeuvres,
//!   `ω_nb^b ≠ 0`) segments (Theorem 1), thresholds from the noise levels.
//! - [`metrics`]: remark 3's linear-independence metrics, singular values by
//!   faer: `ḟ^b` for `k, αx, αz` (eqs. 22–23), the inertial gravity direction
//!   for `C_n^b(0)` (eq. 29), angular accelerations for `l^b` (eq. 30), `α`
//!   for `b_a` (eq. 25), the level-channel projection for `b_g` (eq. 10).
//! - [`verdict`]: one verdict per [`odoins_odometer::State`] (observable / up
//!   to the indistinguishable set / weakly observable / unobservable) with
//!   reasons and remedies, and their comparison with the local check.
//! - [`report`]: [`ObservabilityReport`], everything one analysis found.
//! - [`pwcs`]: the stacked piece-wise constant observability matrix of the
//!   linearised error model (`odoins_strapdown::f_matrix` + the odometer
//!   Jacobians) and its SVD; disagreements with the global verdict are
//!   reported, not hidden.
//! - [`stream`]: all of it as a stream — [`StreamingAnalyser`] takes one
//!   [`odoins_odometer::Sample`] at a time with memory bounded by the configuration (ring
//!   buffers of a few smoothing windows, running segment sums, 3×3 and
//!   19×19 triangular factors of the stacked matrices, never the rows);
//!   [`analyse()`] is its push loop.
//!
//! ```
//! use odoins_attitude::{MountingAngles, Vec3, frame::B};
//! use odoins_observe::{ObserveConfig, SegmentKind, StatePrior, StreamingAnalyser, analyse};
//! use odoins_odometer::{Datasheet, OdometerModel, Sample, SensorNoise, State};
//! use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval, earth::*};
//!
//! // 40 s standing still, level, facing north: only constant-attitude data.
//! let pos = Geodetic::from_degrees(45.75, 126.63, 150.0);
//! let dt = SampleInterval::from_hz(100.0).expect("positive rate");
//! let inc = ImuIncrement::from_rates(
//!     Vec3::<B>::from_vector(earth_rate_n(pos.lat_rad).into_vector()),
//!     Vec3::<B>::from_vector(-gravity_n(&pos).into_vector()),
//!     dt,
//! );
//! let samples = vec![Sample::new(inc, 0.0).expect("finite"); 4000];
//! let nominal = OdometerModel { k: 1.0, mounting: MountingAngles::ZERO, lever_arm_b: Vec3::zeros() };
//! let noise = SensorNoise::from(Datasheet {
//!     gyro_arw_deg_per_sqrt_h: 0.001,
//!     accel_vrw_ug_per_sqrt_hz: 10.0,
//!     gyro_bias_sigma_deg_per_h: 0.02,
//!     accel_bias_sigma_ug: 100.0,
//!     odo_speed_sigma_mps: 0.01,
//!     nhc_sigma_mps: 0.1,
//! });
//! let cfg = ObserveConfig::new(pos, noise, nominal, StatePrior::paper_table1());
//! let report = analyse(&samples, dt, &cfg).expect("long enough");
//! assert_eq!(report.segments_of(SegmentKind::Type3).count(), 0);
//! assert!(!report.verdict(State::LeverX).expect("reported").observability.is_observable());
//! assert!(!report.verdict(State::ScaleK).expect("reported").observability.is_observable());
//!
//! // The same analysis as a stream, e.g. while reading a log: memory does not
//! // grow with the number of samples.
//! let mut stream = StreamingAnalyser::new(dt, &cfg)?;
//! let buffers = stream.buffered_samples();
//! for s in &samples {
//!     stream.push(s);
//! }
//! assert!(stream.buffered_samples() <= buffers + 300);
//! assert_eq!(stream.finish()?, report);
//! # Ok::<(), odoins_observe::ObserveError>(())
//! ```

pub mod analyse;
pub mod config;
pub mod detect;
pub mod error;
pub mod metrics;
pub mod noise;
pub mod pwcs;
#[cfg(test)]
mod reference;
pub mod report;
mod signals;
pub mod stream;
pub mod timing;
mod tri;
pub mod verdict;

pub use analyse::{analyse, detect_segments};
pub use config::{ObserveConfig, StatePrior};
pub use detect::{Segment, SegmentKind, Thresholds};
pub use error::ObserveError;
pub use metrics::{GroupMetric, StateGroup};
pub use pwcs::LocalCheck;
pub use report::ObservabilityReport;
pub use stream::{COARSE_MAX_S, StreamingAnalyser};
pub use verdict::{Observability, Verdict};

#[cfg(test)]
mod tests;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
