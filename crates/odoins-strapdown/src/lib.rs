//! # odoins-strapdown
//!
//! Strapdown inertial navigation for land vehicles, as in the paper's
//! eqs. (1)–(2): the WGS-84 Earth model ([`earth`]) and the navigation
//! types ([`NavState`], [`ImuIncrement`], [`SampleInterval`]).
//!
//! ```
//! use odoins_strapdown::earth::{Geodetic, normal_gravity_mps2};
//! let harbin = Geodetic::from_degrees(45.75, 126.63, 150.0);
//! let g = normal_gravity_mps2(&harbin);
//! assert!((g - 9.806).abs() < 0.002);
//! ```

pub mod earth;
pub mod types;

pub use earth::Geodetic;
pub use types::{ImuIncrement, NavState, SampleInterval, StrapdownError};
