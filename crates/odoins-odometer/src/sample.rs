//! [`Sample`]: what every estimator reads, one IMU increment and the odometer's
//! mean speed over the same interval, checked finite once where it is made, and
//! whether the increment was made up by a reader bridging an IMU gap ([`Bridge`]).

use odoins_strapdown::ImuIncrement;

use crate::error::OdometerError;

/// How a reader made a sample's IMU increment.
///
/// A short IMU gap is bridged by the reader, not refused: the grid keeps its steps
/// across it and each step gets a share of what the log says of the gap. That share
/// is not what the IMU sensed in that step (how the rate and specific force varied
/// within the gap is unknown), so an estimator that knows it can say so in its
/// covariance (`odoins_filter::bridge`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bridge {
    /// Measured: the increment the log holds for this interval (or its exact
    /// resampling between rows one nominal interval apart).
    #[default]
    Measured,
    /// An increment log's row after a gap holds the gap's true total; it is spread
    /// evenly over the gap's steps (the sum over the gap is exact).
    Spread,
    /// A rate log's gap: the rates either side are interpolated linearly (the
    /// integral over the gap is the trapezoid's, not the truth's).
    Interpolated,
}

/// One sample of an odometer-aided IMU on the IMU's grid: the increment over
/// `(t_{k−1}, t_k]` and the odometer's mean speed over the same interval
/// (distance / time, m/s, signed: negative when reversing).
///
/// Every field is finite: [`Sample::new`] and [`Sample::without_odometer`] are
/// the only constructors, so an estimator that takes a `Sample` need not check
/// again. A sample whose odometer reading was excluded (a dropout, a stuck or
/// slipping wheel) carries no speed: [`Sample::odometer`] is `None` there. A
/// sample inside a bridged IMU gap says how its increment was made
/// ([`Sample::bridge`]; [`Bridge::Measured`] unless [`Sample::bridged`] set it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    imu: ImuIncrement,
    odo_speed_mps: f64,
    odo_valid: bool,
    bridge: Bridge,
}

impl Sample {
    /// A sample, refused unless every component is finite.
    pub fn new(imu: ImuIncrement, odo_speed_mps: f64) -> Result<Self, OdometerError> {
        if imu.dtheta_b.is_finite() && imu.dv_b.is_finite() && odo_speed_mps.is_finite() {
            Ok(Self {
                imu,
                odo_speed_mps,
                odo_valid: true,
                bridge: Bridge::Measured,
            })
        } else {
            Err(OdometerError::NonFiniteSample)
        }
    }
    /// A sample with no usable odometer reading, refused unless the increment is finite.
    pub fn without_odometer(imu: ImuIncrement) -> Result<Self, OdometerError> {
        let mut s = Self::new(imu, 0.0)?;
        s.odo_valid = false;
        Ok(s)
    }
    /// The same IMU increment with the odometer reading excluded.
    pub fn excluding_odometer(mut self) -> Self {
        self.odo_valid = false;
        self.odo_speed_mps = 0.0;
        self
    }
    /// The same sample with another (finite) IMU increment, e.g. a spike bridged
    /// (how the increment was made, [`Sample::bridge`], is kept).
    pub fn with_imu(self, imu: ImuIncrement) -> Result<Self, OdometerError> {
        let s = Self::new(imu, self.odo_speed_mps)?;
        Ok(Self {
            odo_valid: self.odo_valid,
            bridge: self.bridge,
            ..s
        })
    }
    /// The same IMU increment (and [`Sample::bridge`]) with another odometer
    /// reading (`None`: excluded), e.g. the odometer shifted in time.
    pub fn with_odometer(self, odo_speed_mps: Option<f64>) -> Result<Self, OdometerError> {
        let s = match odo_speed_mps {
            Some(v) => Self::new(self.imu, v)?,
            None => Self::without_odometer(self.imu)?,
        };
        Ok(s.bridged(self.bridge))
    }
    /// The same sample, its increment made by a reader as `bridge` says.
    pub fn bridged(mut self, bridge: Bridge) -> Self {
        self.bridge = bridge;
        self
    }
    /// How the IMU increment was made ([`Bridge::Measured`] unless bridged).
    #[inline]
    pub fn bridge(&self) -> Bridge {
        self.bridge
    }
    /// The IMU increment.
    #[inline]
    pub fn imu(&self) -> &ImuIncrement {
        &self.imu
    }
    /// The odometer's mean speed over the interval (m/s), `None` where it was excluded.
    #[inline]
    pub fn odometer(&self) -> Option<f64> {
        self.odo_valid.then_some(self.odo_speed_mps)
    }
    /// The odometer's mean speed over the interval (m/s); 0 where it was
    /// excluded, so an estimator that can use a sample without its odometer
    /// must ask [`Sample::odometer`] instead.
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
        assert!(Sample::without_odometer(bad).is_err());
    }

    #[test]
    fn an_excluded_reading_is_absent() {
        let imu = ImuIncrement::default();
        let s = Sample::new(imu, 3.0).expect("finite");
        assert_eq!(s.odometer(), Some(3.0));
        let x = s.excluding_odometer();
        assert_eq!(x.odometer(), None);
        assert_eq!(x.odo_speed_mps(), 0.0);
        assert_eq!(
            Sample::without_odometer(imu).expect("finite").odometer(),
            None
        );
        let spiked = ImuIncrement {
            dtheta_b: Vec3::new(f64::NAN, 0.0, 0.0),
            ..imu
        };
        assert!(s.with_imu(spiked).is_err());
        assert_eq!(x.with_imu(imu).expect("finite").odometer(), None);
    }

    #[test]
    fn the_bridge_mark_survives_what_changes_a_sample() {
        let imu = ImuIncrement::default();
        let s = Sample::new(imu, 3.0).expect("finite");
        assert_eq!(s.bridge(), Bridge::Measured);
        let b = s.bridged(Bridge::Spread);
        assert_eq!(b.bridge(), Bridge::Spread);
        assert_eq!(b.excluding_odometer().bridge(), Bridge::Spread);
        assert_eq!(b.with_imu(imu).expect("finite").bridge(), Bridge::Spread);
        let o = b.with_odometer(Some(4.0)).expect("finite");
        assert_eq!((o.bridge(), o.odometer()), (Bridge::Spread, Some(4.0)));
        let o = b.with_odometer(None).expect("finite");
        assert_eq!((o.bridge(), o.odometer()), (Bridge::Spread, None));
        assert!(b.with_odometer(Some(f64::NAN)).is_err());
        // The mark is part of the sample: a bridged sample is not the measured one.
        assert_ne!(b, s);
    }
}
