//! Frame-tagged 3-vectors.

use core::fmt;
use core::marker::PhantomData;
use core::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

use nalgebra::{Matrix3, Vector3};

use crate::frame::Frame;

/// A 3-vector resolved in frame `F` (its coordinates along `F`'s axes).
///
/// Adding a `Vec3<N>` to a `Vec3<B>` does not compile; resolve one in the
/// other's frame with a [`crate::Dcm`] first.
pub struct Vec3<F: Frame> {
    v: Vector3<f64>,
    _frame: PhantomData<fn() -> F>,
}

// Derives would demand `F: Clone`; the marker is zero-sized, so implement by hand.
impl<F: Frame> Clone for Vec3<F> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F: Frame> Copy for Vec3<F> {}
impl<F: Frame> PartialEq for Vec3<F> {
    fn eq(&self, other: &Self) -> bool {
        self.v == other.v
    }
}
impl<F: Frame> fmt::Debug for Vec3<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Vec3<{}>[{:e}, {:e}, {:e}]",
            F::SYMBOL,
            self.v.x,
            self.v.y,
            self.v.z
        )
    }
}
impl<F: Frame> Default for Vec3<F> {
    fn default() -> Self {
        Self::zeros()
    }
}

impl<F: Frame> Vec3<F> {
    /// From components along `F`'s axes.
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self {
            v: Vector3::new(x, y, z),
            _frame: PhantomData,
        }
    }
    /// The zero vector.
    pub const fn zeros() -> Self {
        Self::new(0.0, 0.0, 0.0)
    }
    /// Tags a raw vector as resolved in `F`. The caller vouches for the frame.
    pub const fn from_vector(v: Vector3<f64>) -> Self {
        Self {
            v,
            _frame: PhantomData,
        }
    }
    /// From an array `[x, y, z]`.
    pub const fn from_array(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }
    /// The raw coordinates (escape hatch for equation-heavy code).
    pub const fn as_vector(&self) -> &Vector3<f64> {
        &self.v
    }
    /// The raw coordinates, by value.
    pub const fn into_vector(self) -> Vector3<f64> {
        self.v
    }
    /// Components as an array.
    pub fn to_array(&self) -> [f64; 3] {
        [self.v.x, self.v.y, self.v.z]
    }
    /// X component.
    pub fn x(&self) -> f64 {
        self.v.x
    }
    /// Y component.
    pub fn y(&self) -> f64 {
        self.v.y
    }
    /// Z component.
    pub fn z(&self) -> f64 {
        self.v.z
    }
    /// Euclidean norm.
    pub fn norm(&self) -> f64 {
        self.v.norm()
    }
    /// Dot product (both in `F`).
    pub fn dot(&self, other: &Self) -> f64 {
        self.v.dot(&other.v)
    }
    /// Cross product (both in `F`).
    pub fn cross(&self, other: &Self) -> Self {
        Self::from_vector(self.v.cross(&other.v))
    }
    /// The skew-symmetric matrix `[v×]` acting on vectors of `F`.
    pub fn skew(&self) -> Matrix3<f64> {
        skew(&self.v)
    }
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.v.iter().all(|c| c.is_finite())
    }
    /// Unit vector, or `None` for a (near) zero vector.
    pub fn try_normalize(&self, min_norm: f64) -> Option<Self> {
        self.v.try_normalize(min_norm).map(Self::from_vector)
    }
}

/// The skew-symmetric (cross-product) matrix: `skew(a) * b == a × b`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vector of a skew-symmetric matrix (inverse of [`skew`]; the
/// antisymmetric part is taken, so a nearly skew matrix is accepted).
pub fn unskew(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

impl<F: Frame> Add for Vec3<F> {
    type Output = Self;
    fn add(self, rhs: Self) -> Self {
        Self::from_vector(self.v + rhs.v)
    }
}
impl<F: Frame> AddAssign for Vec3<F> {
    fn add_assign(&mut self, rhs: Self) {
        self.v += rhs.v;
    }
}
impl<F: Frame> Sub for Vec3<F> {
    type Output = Self;
    fn sub(self, rhs: Self) -> Self {
        Self::from_vector(self.v - rhs.v)
    }
}
impl<F: Frame> SubAssign for Vec3<F> {
    fn sub_assign(&mut self, rhs: Self) {
        self.v -= rhs.v;
    }
}
impl<F: Frame> Neg for Vec3<F> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::from_vector(-self.v)
    }
}
impl<F: Frame> Mul<f64> for Vec3<F> {
    type Output = Self;
    fn mul(self, rhs: f64) -> Self {
        Self::from_vector(self.v * rhs)
    }
}
impl<F: Frame> Mul<Vec3<F>> for f64 {
    type Output = Vec3<F>;
    fn mul(self, rhs: Vec3<F>) -> Vec3<F> {
        Vec3::from_vector(rhs.v * self)
    }
}
impl<F: Frame> Div<f64> for Vec3<F> {
    type Output = Self;
    fn div(self, rhs: f64) -> Self {
        Self::from_vector(self.v / rhs)
    }
}

// Serialised as a plain `[x, y, z]` array; the frame lives in the field name.
impl<F: Frame> serde::Serialize for Vec3<F> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_array().serialize(s)
    }
}
impl<'de, F: Frame> serde::Deserialize<'de> for Vec3<F> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        <[f64; 3]>::deserialize(d).map(Self::from_array)
    }
}
