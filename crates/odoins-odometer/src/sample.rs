//! [`Sample`]: what every estimator reads, one IMU increment and the odometer's
//! mean speed over the same interval, checked finite once where it is made.

use odoins_strapdown::ImuIncrement;

use crate::error::OdometerError;

/// One sample of an odometer-aided IMU on the IMU's grid: the increment over
/// `(t_{k−1}, t_k]` and the odometer's mean speed over the same interval
/// (distance / time, m/s, signed: negative when reversing).
///
/// Every field is finite: [`Sample::new`] is the only constructor, so an
/// estimator that takes a `Sample` need not check again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    imu: ImuIncrement,
    odo_speed_mps: f64,
}

impl Sample {
    /// A sample, refused unless every component is finite.
    pub fn new(imu: ImuIncrement, odo_speed_mps: f64) -> Result<Self, OdometerError> {
        if imu.dtheta_b.is_finite() && imu.dv_b.is_finite() && odo_speed_mps.is_finite() {
            Ok(Self { imu, odo_speed_mps })
        } else {
            Err(OdometerError::NonFiniteSample)
        }
    }
    /// The IMU increment.
    #[inline]
    pub fn imu(&self) -> &ImuIncrement {
        &self.imu
    }
    /// The odometer's mean speed over the interval (m/s).
    #[inline]
    pub fn odo_speed_mps(&self) -> f64 {
        self.odo_speed_mps
    }
}

#[cfg(test)]
mod tests {
    use odoins_attitude::Vec3;

    use super::*;

    #[test]
    fn a_non_finite_component_is_refused() {
        let good = ImuIncrement {
            dtheta_b: Vec3::new(1e-6, 0.0, 0.0),
            dv_b: Vec3::new(0.0, 0.0, 0.098),
        };
        assert!(Sample::new(good, 10.0).is_ok());
        assert_eq!(
            Sample::new(good, f64::NAN),
            Err(OdometerError::NonFiniteSample)
        );
        let mut bad = good;
        bad.dv_b = Vec3::new(0.0, f64::INFINITY, 0.0);
        assert_eq!(Sample::new(bad, 1.0), Err(OdometerError::NonFiniteSample));
        let mut bad = good;
        bad.dtheta_b = Vec3::new(f64::NAN, 0.0, 0.0);
        assert_eq!(Sample::new(bad, 1.0), Err(OdometerError::NonFiniteSample));
    }
}
