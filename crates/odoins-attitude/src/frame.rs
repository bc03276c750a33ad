//! Reference frames as zero-sized marker types.
//!
//! A frame never exists at run time; it only tags vectors and rotations so that
//! the compiler checks what the equations say.

/// A reference frame. Implemented only by the marker types of this module (and
/// by any frame a downstream crate declares with [`Frame`] itself).
pub trait Frame: 'static {
    /// Short symbol, as in the paper (`"n"`, `"b"`, ...).
    const SYMBOL: &'static str;
}

macro_rules! frames {
    ($($(#[$doc:meta])* $name:ident = $sym:literal;)*) => {$(
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        pub struct $name;
        impl Frame for $name {
            const SYMBOL: &'static str = $sym;
        }
    )*};
}

frames! {
    /// Inertial frame `i`.
    I = "i";
    /// Earth-centred Earth-fixed frame `e` (WGS-84).
    E = "e";
    /// Navigation frame `n`: local level, East-North-Up.
    N = "n";
    /// IMU body frame `b`: the sensor triad's axes (nominally right-forward-up).
    B = "b";
    /// Vehicle frame `a` (the paper's a-frame): right-forward-up, origin at the rear-axle point P.
    A = "a";
    /// Odometer frame `m`: parallel to `a`, origin at the front-axle centre Q.
    M = "m";
    /// Navigation frame frozen in inertial space at the start of alignment, `n(0)` (eq. 26).
    N0 = "n(0)";
    /// Body frame frozen in inertial space at the start of alignment, `b(0)` (eq. 26).
    B0 = "b(0)";
}
