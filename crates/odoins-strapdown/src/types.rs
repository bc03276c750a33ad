//! Navigation state and IMU sample types.

use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, Vec3};

use crate::earth::Geodetic;

/// Error building a validated type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StrapdownError {
    /// The sample interval must be finite and positive.
    #[error("sample interval must be finite and > 0 s, got {dt_s} s")]
    InvalidSampleInterval {
        /// The rejected interval (s).
        dt_s: f64,
    },
}

/// A fixed IMU sample interval, validated once so that inner loops need not check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleInterval {
    dt_s: f64,
}

impl SampleInterval {
    /// From seconds; errors unless finite and positive.
    pub fn from_seconds(dt_s: f64) -> Result<Self, StrapdownError> {
        if dt_s.is_finite() && dt_s > 0.0 {
            Ok(Self { dt_s })
        } else {
            Err(StrapdownError::InvalidSampleInterval { dt_s })
        }
    }
    /// From a rate in Hz.
    pub fn from_hz(rate_hz: f64) -> Result<Self, StrapdownError> {
        Self::from_seconds(1.0 / rate_hz)
    }
    /// The interval (s).
    pub fn seconds(&self) -> f64 {
        self.dt_s
    }
    /// Time of sample index `k` (s), computed, never accumulated.
    pub fn time_of(&self, k: u64) -> f64 {
        k as f64 * self.dt_s
    }
}

/// One IMU sample in increment form (the laser-gyro output of the paper's
/// Fig. 4): `Δθ = ∫ ω_ib^b dt` and `Δv = ∫ f^b dt` over the sample interval.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuIncrement {
    /// Angle increment in the body frame (rad).
    pub dtheta_b: Vec3<B>,
    /// Velocity increment in the body frame (m/s).
    pub dv_b: Vec3<B>,
}

impl ImuIncrement {
    /// From rate samples held over `dt` (zero-order hold): `Δθ = ω dt`, `Δv = f dt`.
    pub fn from_rates(omega_ib_b: Vec3<B>, f_b: Vec3<B>, dt: SampleInterval) -> Self {
        Self {
            dtheta_b: omega_ib_b * dt.seconds(),
            dv_b: f_b * dt.seconds(),
        }
    }
}

/// The navigation solution: attitude `C_b^n`, ENU velocity and geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Attitude `C_b^n`.
    pub c_b_n: Dcm<B, N>,
    /// Velocity over the Earth in ENU (m/s).
    pub v_n: Vec3<N>,
    /// Position.
    pub pos: Geodetic,
}
