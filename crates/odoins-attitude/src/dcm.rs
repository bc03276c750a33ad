//! Frame-tagged direction cosine matrices and quaternions.

use core::fmt;
use core::marker::PhantomData;
use core::ops::Mul;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::frame::Frame;
use crate::vector::{Vec3, skew, unskew};

/// Direction cosine matrix `C_From^To`: it resolves in `To` a vector given in
/// `From` (`v^To = C_From^To v^From`).
///
/// `Dcm<B, N>` is the paper's `C_b^n`; its transpose is `Dcm<N, B>` = `C_n^b`.
/// Products only type-check when the inner frames meet, in the paper's order:
/// `Dcm<N, E> * Dcm<B, N> -> Dcm<B, E>`.
///
/// ```compile_fail
/// use odoins_attitude::{Dcm, Vec3, frame::{B, N}};
/// let c_b_n = Dcm::<B, N>::identity();
/// let f_n = Vec3::<N>::new(0.0, 0.0, 9.8);
/// let _ = c_b_n * f_n; // C_b^n takes a b-frame vector: does not compile
/// ```
pub struct Dcm<From: Frame, To: Frame> {
    m: Matrix3<f64>,
    _frames: PhantomData<fn() -> (From, To)>,
}

impl<F: Frame, T: Frame> Clone for Dcm<F, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F: Frame, T: Frame> Copy for Dcm<F, T> {}
impl<F: Frame, T: Frame> PartialEq for Dcm<F, T> {
    fn eq(&self, other: &Self) -> bool {
        self.m == other.m
    }
}
impl<F: Frame, T: Frame> fmt::Debug for Dcm<F, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Dcm<{} -> {}>{:?}", F::SYMBOL, T::SYMBOL, self.m)
    }
}

impl<F: Frame, T: Frame> Dcm<F, T> {
    /// The identity (the two frames coincide).
    pub fn identity() -> Self {
        Self::from_matrix_unchecked(Matrix3::identity())
    }
    /// Tags a raw matrix as `C_From^To`. The caller vouches that it is a proper
    /// rotation; use [`Dcm::from_matrix_orthonormalized`] for a measured one.
    pub const fn from_matrix_unchecked(m: Matrix3<f64>) -> Self {
        Self {
            m,
            _frames: PhantomData,
        }
    }
    /// The nearest proper rotation (polar decomposition, via SVD) to `m`.
    pub fn from_matrix_orthonormalized(m: Matrix3<f64>) -> Self {
        Self::from_matrix_unchecked(nearest_rotation(&m))
    }
    /// `exp([phi×])` for a rotation vector `phi` (angle × unit axis, rad).
    ///
    /// With `To` = the frame before and `From` = the frame after a body rotation
    /// of `phi`, this is the attitude increment `C_{b(k)}^{b(k-1)}`.
    pub fn from_rotation_vector(phi: &Vector3<f64>) -> Self {
        Self::from_matrix_unchecked(rotation_vector_to_matrix(phi))
    }
    /// The rotation vector `phi` with `exp([phi×]) == self` (|phi| <= π).
    pub fn rotation_vector(&self) -> Vector3<f64> {
        matrix_to_rotation_vector(&self.m)
    }
    /// The raw matrix (escape hatch for equation-heavy code).
    pub const fn as_matrix(&self) -> &Matrix3<f64> {
        &self.m
    }
    /// The raw matrix, by value.
    pub const fn into_matrix(self) -> Matrix3<f64> {
        self.m
    }
    /// `C_To^From`: transpose, which is the inverse of a rotation.
    pub fn transpose(&self) -> Dcm<T, F> {
        Dcm::from_matrix_unchecked(self.m.transpose())
    }
    /// Same as [`Dcm::transpose`].
    pub fn inverse(&self) -> Dcm<T, F> {
        self.transpose()
    }
    /// Re-orthonormalised copy (removes accumulated round-off).
    pub fn orthonormalized(&self) -> Self {
        Self::from_matrix_orthonormalized(self.m)
    }
    /// `‖C Cᵀ − I‖_F`: how far from a rotation (round-off diagnostics).
    pub fn orthonormality_error(&self) -> f64 {
        (self.m * self.m.transpose() - Matrix3::identity()).norm()
    }
    /// As a quaternion.
    pub fn to_quat(&self) -> Quat<F, T> {
        Quat::from_dcm(self)
    }
    /// Rotation angle between `self` and `other` (rad, in [0, π]).
    pub fn angle_to(&self, other: &Self) -> f64 {
        // From the rotation vector, not acos((tr − 1)/2): the latter is NaN
        // when round-off pushes the trace past 3 and loses precision near 0.
        matrix_to_rotation_vector(&(self.m.transpose() * other.m)).norm()
    }
}

impl<B: Frame, N: Frame> Dcm<B, N> {
    /// Small-angle attitude error `φ` (resolved in `To`) of an estimate against
    /// the truth, in the psi/phi convention `C̃_b^n = (I − [φ×]) C_b^n`.
    ///
    /// Computed exactly as `φ = −log(C̃ Cᵀ)`, so it is also meaningful for
    /// large errors (|φ| < π).
    pub fn attitude_error_phi(estimate: &Self, truth: &Self) -> Vec3<N> {
        let d: Dcm<N, N> = Dcm::from_matrix_unchecked(estimate.m * truth.m.transpose());
        Vec3::from_vector(-d.rotation_vector())
    }
    /// Applies a small-angle correction: `(I − [φ×])⁻¹`-exact form
    /// `C ← exp([φ×]) C̃`, the inverse of [`Dcm::attitude_error_phi`].
    pub fn corrected_by_phi(&self, phi: &Vec3<N>) -> Self {
        Self::from_matrix_unchecked(rotation_vector_to_matrix(phi.as_vector()) * self.m)
    }
}

impl<F: Frame, Mid: Frame, T: Frame> Mul<Dcm<F, Mid>> for Dcm<Mid, T> {
    type Output = Dcm<F, T>;
    fn mul(self, rhs: Dcm<F, Mid>) -> Dcm<F, T> {
        Dcm::from_matrix_unchecked(self.m * rhs.m)
    }
}

impl<F: Frame, T: Frame> Mul<Vec3<F>> for Dcm<F, T> {
    type Output = Vec3<T>;
    fn mul(self, rhs: Vec3<F>) -> Vec3<T> {
        Vec3::from_vector(self.m * rhs.as_vector())
    }
}
impl<F: Frame, T: Frame> Mul<&Vec3<F>> for &Dcm<F, T> {
    type Output = Vec3<T>;
    fn mul(self, rhs: &Vec3<F>) -> Vec3<T> {
        Vec3::from_vector(self.m * rhs.as_vector())
    }
}

/// Rodrigues' coefficients `(sin t / t, (1 − cos t) / t²)` of
/// `exp([φ×]) = I + a[φ×] + b[φ×]²` for `t² = |φ|²`, with series near zero so
/// tiny increments keep full relative precision (for callers that apply the
/// rotation without forming the matrix).
pub fn rodrigues_coefficients(t2: f64) -> (f64, f64) {
    if t2 < 1e-8 {
        // sin t / t and (1 - cos t) / t^2 to O(t^6): error < 1e-26 here.
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
        )
    } else {
        let t = t2.sqrt();
        (t.sin() / t, (1.0 - t.cos()) / t2)
    }
}

/// `exp([phi×])` (Rodrigues, [`rodrigues_coefficients`]).
pub fn rotation_vector_to_matrix(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = rodrigues_coefficients(phi.norm_squared());
    let k = skew(phi);
    Matrix3::identity() + k * a + k * k * b
}

/// Nearest rotation matrix in the Frobenius norm (`U diag(1,1,det) Vᵀ`).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    // Invariant: both factors were requested above.
    let (u, v_t) = (svd.u.expect("u requested"), svd.v_t.expect("v_t requested"));
    let d = (u * v_t).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t
}

/// Unit quaternion `q_From^To`: `v^To = q ⊗ v^From ⊗ q*` (Hamilton product,
/// scalar first), the quaternion twin of [`Dcm`].
pub struct Quat<From: Frame, To: Frame> {
    q: UnitQuaternion<f64>,
    _frames: PhantomData<fn() -> (From, To)>,
}

impl<F: Frame, T: Frame> Clone for Quat<F, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F: Frame, T: Frame> Copy for Quat<F, T> {}
impl<F: Frame, T: Frame> fmt::Debug for Quat<F, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = self.q.coords;
        write!(
            f,
            "Quat<{} -> {}>[w={}, x={}, y={}, z={}]",
            F::SYMBOL,
            T::SYMBOL,
            c.w,
            c.x,
            c.y,
            c.z
        )
    }
}

impl<F: Frame, T: Frame> Quat<F, T> {
    /// The identity.
    pub fn identity() -> Self {
        Self::from_unit_unchecked(UnitQuaternion::identity())
    }
    /// From scalar-first components; normalised.
    pub fn from_wxyz(w: f64, x: f64, y: f64, z: f64) -> Self {
        Self::from_unit_unchecked(UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            w, x, y, z,
        )))
    }
    /// Tags a nalgebra unit quaternion (escape hatch).
    pub const fn from_unit_unchecked(q: UnitQuaternion<f64>) -> Self {
        Self {
            q,
            _frames: PhantomData,
        }
    }
    /// `[w, x, y, z]` with `w >= 0`.
    pub fn to_wxyz(&self) -> [f64; 4] {
        let c = self.q.coords;
        let s = if c.w < 0.0 { -1.0 } else { 1.0 };
        [s * c.w, s * c.x, s * c.y, s * c.z]
    }
    /// The nalgebra quaternion (escape hatch).
    pub const fn as_unit_quaternion(&self) -> &UnitQuaternion<f64> {
        &self.q
    }
    /// From a DCM (Shepperd's method, robust for every attitude).
    pub fn from_dcm(c: &Dcm<F, T>) -> Self {
        Self::from_unit_unchecked(UnitQuaternion::from_rotation_matrix(
            &Rotation3::from_matrix_unchecked(*c.as_matrix()),
        ))
    }
    /// From a rotation vector, as [`Dcm::from_rotation_vector`].
    pub fn from_rotation_vector(phi: &Vector3<f64>) -> Self {
        Self::from_unit_unchecked(UnitQuaternion::from_scaled_axis(*phi))
    }
    /// As a DCM.
    pub fn to_dcm(&self) -> Dcm<F, T> {
        Dcm::from_matrix_unchecked(self.q.to_rotation_matrix().into_inner())
    }
    /// Conjugate `q_To^From`.
    pub fn inverse(&self) -> Quat<T, F> {
        Quat::from_unit_unchecked(self.q.inverse())
    }
    /// Renormalised copy.
    pub fn normalized(&self) -> Self {
        Self::from_unit_unchecked(UnitQuaternion::new_normalize(self.q.into_inner()))
    }
}

impl<F: Frame, Mid: Frame, T: Frame> Mul<Quat<F, Mid>> for Quat<Mid, T> {
    type Output = Quat<F, T>;
    fn mul(self, rhs: Quat<F, Mid>) -> Quat<F, T> {
        Quat::from_unit_unchecked(self.q * rhs.q)
    }
}
impl<F: Frame, T: Frame> Mul<Vec3<F>> for Quat<F, T> {
    type Output = Vec3<T>;
    fn mul(self, rhs: Vec3<F>) -> Vec3<T> {
        Vec3::from_vector(self.q * rhs.as_vector())
    }
}

/// The rotation vector of a raw rotation matrix (`log`), |phi| <= π.
///
/// Through the quaternion (Shepperd's method) and `θ = 2 atan2(|q_v|, q_w)`,
/// which keeps full relative precision for tiny angles; the `acos((tr − 1)/2)`
/// route loses half the digits there (θ = 1e-8 rad would come out as 0).
pub fn matrix_to_rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m));
    let (w, v) = (q.w, q.imag());
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let n = v.norm();
    // 2 atan2(n, w) / n → 2 / w as n → 0 (series: 2/w (1 − n²/(3w²))).
    let scale = if n < 1e-8 {
        2.0 / w * (1.0 - n * n / (3.0 * w * w))
    } else {
        2.0 * n.atan2(w) / n
    };
    v * scale
}

/// Antisymmetric part of `C − I` as a vector: the first-order rotation vector.
pub fn small_angle_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    unskew(&(m - Matrix3::identity()))
}
