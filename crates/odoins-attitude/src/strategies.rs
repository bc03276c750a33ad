//! proptest strategies for frame-tagged types (feature `proptest`), so that
//! downstream crates write property tests over the same distributions.

use nalgebra::Vector3;
use proptest::prelude::*;

use crate::dcm::Dcm;
use crate::euler::NavAttitude;
use crate::frame::{B, Frame, N};
use crate::vector::Vec3;

/// Vectors with components in `[-scale, scale]`.
pub fn arb_vec3<F: Frame>(scale: f64) -> impl Strategy<Value = Vec3<F>> {
    (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Rotations uniformly distributed over SO(3) (from a normalised 4-D Gaussian-like sample).
pub fn arb_dcm<F: Frame, T: Frame>() -> impl Strategy<Value = Dcm<F, T>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-degenerate quaternion", |(w, x, y, z)| {
            let n = w * w + x * x + y * y + z * z;
            (0.01..=1.0).contains(&n)
        })
        .prop_map(|(w, x, y, z)| crate::Quat::<F, T>::from_wxyz(w, x, y, z).to_dcm())
}

/// Rotation vectors with angle up to `max_angle_rad`.
pub fn arb_rotation_vector(max_angle_rad: f64) -> impl Strategy<Value = Vector3<f64>> {
    let s = max_angle_rad / 3f64.sqrt();
    (-s..s, -s..s, -s..s).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// Navigation attitudes away from the pitch singularity (|pitch| < 80°).
pub fn arb_nav_attitude() -> impl Strategy<Value = NavAttitude> {
    use core::f64::consts::PI;
    let lim = 80f64.to_radians();
    (-lim..lim, -PI * 0.999..PI * 0.999, -PI * 0.999..PI * 0.999).prop_map(|(p, r, h)| {
        NavAttitude {
            pitch_rad: p,
            roll_rad: r,
            heading_rad: h,
        }
    })
}

/// Convenience: a random `C_b^n`.
pub fn arb_c_b_n() -> impl Strategy<Value = Dcm<B, N>> {
    arb_dcm::<B, N>()
}
