//! Attitude from vector pairs (the paper's Lemma 1): TRIAD and Wahba.

use nalgebra::{Matrix3, Vector3};

use crate::dcm::Dcm;
use crate::error::AttitudeError;
use crate::frame::Frame;
use crate::vector::Vec3;

/// One observation for Wahba's problem: the same physical direction measured
/// in both frames, with a weight (1/σ²-like; only ratios matter).
pub struct VectorPair<F: Frame, T: Frame> {
    /// Coordinates in the source frame.
    pub from: Vec3<F>,
    /// Coordinates in the target frame.
    pub to: Vec3<T>,
    /// Non-negative weight.
    pub weight: f64,
}

impl<F: Frame, T: Frame> Clone for VectorPair<F, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F: Frame, T: Frame> Copy for VectorPair<F, T> {}

/// Below this `sin` of the angle between the two reference vectors, TRIAD is
/// ill-posed (collinear pair).
const MIN_SIN_ANGLE: f64 = 1e-9;

fn triad_basis(a: &Vector3<f64>, b: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let t1 = a.try_normalize(0.0)?;
    let c = a.cross(b);
    if c.norm() < MIN_SIN_ANGLE * a.norm() * b.norm() {
        return None;
    }
    let t2 = c.normalize();
    let t3 = t1.cross(&t2);
    Some(Matrix3::from_columns(&[t1, t2, t3]))
}

/// TRIAD: the rotation that maps `a_from → a_to` exactly and `b_from → b_to`
/// as nearly as the angle between them allows. `a` is trusted more.
pub fn triad<F: Frame, T: Frame>(
    a_from: &Vec3<F>,
    b_from: &Vec3<F>,
    a_to: &Vec3<T>,
    b_to: &Vec3<T>,
) -> Result<Dcm<F, T>, AttitudeError> {
    let mf = triad_basis(a_from.as_vector(), b_from.as_vector())
        .ok_or(AttitudeError::CollinearVectors)?;
    let mt =
        triad_basis(a_to.as_vector(), b_to.as_vector()).ok_or(AttitudeError::CollinearVectors)?;
    Ok(Dcm::from_matrix_unchecked(mt * mf.transpose()))
}

/// Least-squares attitude (Wahba's problem): minimises
/// `Σ wᵢ ‖toᵢ − C fromᵢ‖²` over proper rotations, by the SVD of the
/// attitude profile matrix `B = Σ wᵢ toᵢ fromᵢᵀ` (Markley 1988):
/// `C = U diag(1, 1, det U det V) Vᵀ`.
///
/// Errors when fewer than two non-collinear directions carry weight.
pub fn wahba<F: Frame, T: Frame>(pairs: &[VectorPair<F, T>]) -> Result<Dcm<F, T>, AttitudeError> {
    if pairs.len() < 2 {
        return Err(AttitudeError::TooFewPairs { got: pairs.len() });
    }
    let mut b = Matrix3::zeros();
    for (index, p) in pairs.iter().enumerate() {
        if !(p.weight.is_finite() && p.weight >= 0.0 && p.from.is_finite() && p.to.is_finite()) {
            return Err(AttitudeError::NonFinite { index });
        }
        b += p.weight * p.to.as_vector() * p.from.as_vector().transpose();
    }
    let svd = b.svd(true, true);
    // Rank test: two independent directions give σ₂ > 0.
    let mut s = svd.singular_values;
    s.as_mut_slice().sort_by(|x, y| y.total_cmp(x));
    if s[1].is_nan() || s[1] <= 1e-12 * s[0] {
        return Err(AttitudeError::CollinearVectors);
    }
    let (u, v_t) = (svd.u.expect("u requested"), svd.v_t.expect("v_t requested"));
    let d = (u * v_t).determinant().signum();
    Ok(Dcm::from_matrix_unchecked(
        u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t,
    ))
}
