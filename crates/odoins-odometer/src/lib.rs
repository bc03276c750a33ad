//! # odoins-odometer
//!
//! The odometer and non-holonomic-constraint measurement model of a land
//! vehicle INS (the paper's eqs. 4–7 and 34): scale factor `k`, mounting
//! angles `αx, αy, αz` and lever arm `l^b`.
//!
//! ```
//! use odoins_attitude::{Dcm, MountingAngles, Vec3, frame::{B, N}};
//! use odoins_odometer::OdometerModel;
//!
//! let odo = OdometerModel {
//!     k: 1.002,
//!     mounting: MountingAngles::from_arcmin(20.0, 10.0, 30.0),
//!     lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
//! };
//! // Driving north at 10 m/s with the body aligned to the odometer axes... almost:
//! let y = odo.predict_y_m(&Dcm::<B, N>::identity(), &Vec3::<N>::new(0.0, 10.0, 0.0), &Vec3::zeros());
//! assert!((y.y() - 10.0 / 1.002).abs() < 1e-3);
//! ```

pub mod model;

pub use model::OdometerModel;
