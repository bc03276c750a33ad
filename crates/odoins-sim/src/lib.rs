//! # odoins-sim
//!
//! Land-vehicle drive simulator for odometer-aided SINS alignment (Gao et al.
//! 2018): a truth trajectory, exact IMU increments with seeded sensor errors,
//! and odometer readings, from a [`Scenario`] that loads from TOML. The
//! default, [`Scenario::paper_table1`], is the paper's 600 s simulation with
//! its Table 1 errors.
//!
//! The simulator depends only on `odoins-attitude`: it has its own WGS-84
//! Earth model ([`earth`]) and never runs a mechanization, so tests that
//! compare `odoins-strapdown` against it are a real differential check.
//!
//! ## Kinematics
//!
//! - The drive is a list of [`Segment`]s. Each moves some of four channels —
//!   the forward speed `s` of the front-axle centre **Q** and the heading,
//!   pitch and roll of the vehicle frame **a** (right-forward-up) over local
//!   ENU — to a target with a rate ∝ sin²(πτ/T). Attitude and the velocity
//!   of Q are C² (angular acceleration and acceleration continuous); the
//!   IMU's velocity is C¹ with continuous specific force (its second
//!   derivative contains `ω̈ × l`, and `ω̈` jumps at segment boundaries).
//! - Q moves along a's forward axis: `v_Q^n = s C_a^n e₂`. The odometer
//!   frame m is parallel to a (the paper's assumption), so Q has no lateral or
//!   vertical velocity in m, which is what eqs. (4)–(6) state.
//! - The IMU body frame b is a rotated by the mounting angles (eq. 3):
//!   `C_b^n = C_a^n C_b^a`, `C_b^a = C_b^m` from
//!   [`MountingAngles::c_b_m`](odoins_attitude::MountingAngles::c_b_m). The IMU
//!   sits at **P** with `r_Q = r_P + C_b^n l^b`, and its velocity is
//!   `v_P^n = v_Q^n − C_b^n (ω_nb^b × l^b)`, eq. (4)'s lever-arm term read
//!   backwards. Rigorously the lever arm turns at `ω_eb = ω_en + ω_nb`; the
//!   omitted `ω_en × l` is ≤ 1e-5 m/s here (10 m/s over a 6.4e6 m radius,
//!   5 m arm), three orders below the odometer noise. It is left out on
//!   purpose so that the truth satisfies the paper's model (eqs. 4–6)
//!   exactly; the position truth follows P.
//! - **A real front-steered car** is not like this: when steering, the front
//!   wheels point away from the body's forward axis, so the front-axle centre
//!   slides sideways in the body frame. The non-holonomic constraint holds
//!   at the rear axle. The paper's front-axle Q with zero lateral velocity is
//!   an idealisation (a vehicle whose body turns with its front wheels), and
//!   this simulator reproduces that idealisation; with real data, put Q at
//!   the rear axle or expect lateral residuals of `s·tan(steer)` in turns.
//!
//! ## Truth and exact increments
//!
//! `ω_ib^b = ω_nb^b + C_n^b (ω_ie^n + ω_en^n)` and
//! `f^b = C_n^b (v̇^n + (2ω_ie^n + ω_en^n) × v^n − g^n)` (eqs. 1–2 with true
//! values) are evaluated analytically from the drive's derivatives, with
//! Earth rate, transport rate, Coriolis and WGS-84 normal gravity at the
//! current position, and integrated over each sample interval with 5-point
//! Gauss–Legendre quadrature (split at segment boundaries, where the third
//! derivatives jump). Attitude and velocity truth are analytic; position is
//! integrated by RK4 on the sample grid (Hermite-interpolated at the
//! quadrature nodes).
//!
//! ## Sensor errors (seeded, ChaCha12, one stream per sensor)
//!
//! - Gyro: `Δθ̃ = (I + S_g) Δθ + (b_g + b_gm) dt + N_arw √dt w`, then optional
//!   pulse quantisation with carried remainder; `S_g` = scale factors and
//!   misalignments; `b_gm` an optional first-order Gauss–Markov bias.
//! - Accelerometer: the same with bias, VRW and optional Gauss–Markov,
//!   scale/misalignment and quantisation.
//! - Odometer (eq. 4): `speed = s(t − τ)/k + σ w`, distance increments
//!   `(D(t_k − τ) − D(t_{k−1} − τ))/k + σ dt w'`, optionally quantised to whole
//!   pulses with the remainder carried.
//! - GNSS (optional [`GnssConfig`], `[gnss]`; off by default): fixes every
//!   `rate_hz / gnss.rate_hz` epochs from `t = 0` of the antenna at
//!   `r_P + C_b^n l`, moving at `v_P^n + C_b^n (ω_nb^b × l)`: position `+ σ_pos w`
//!   (East, North), horizontal velocity `+ σ_s w_a` along the true track and
//!   `+ s σ_χ w_c` across it, reported as speed and course over ground, height a
//!   random walk with `σ_v √Δt` per step
//!   ([`GnssSample`], `SimOutput::gnss`; stream 4).
//!
//! ## How it is checked
//!
//! - `ω_ib^b` and `f^b` against an oracle that differentiates the ECEF
//!   position and `C_b^i` numerically in the inertial frame (no ENU
//!   kinematics, transport rate or Coriolis formula involved): agreement to
//!   1e-11 rad/s and 1e-6 m/s² at 35 m/s with every channel moving.
//! - Increments against composite Simpson of the rates, also across a
//!   segment boundary inside a sample interval; position against RK4 at
//!   ten times the rate (< 1e-6 m after 600 s).
//! - Eqs. (4)–(5) on the truth for random drives and installations (1e-9).
//! - Workspace test: `odoins-strapdown` integrating the noise-free
//!   increments of the paper drive stays within 3.6 mm, 1.6e-5 m/s and
//!   0.004 arcsec of the truth over 600 s.
//!
//! ## Example
//!
//! ```
//! use odoins_sim::{Scenario, Segment, simulate};
//!
//! let mut sc = Scenario::paper_table1().noise_free();
//! sc.segments = vec![Segment::speed_to(2.0, 5.0), Segment::turn(2.0, 30.0)];
//! let out = simulate(&sc, 7).unwrap();
//! assert_eq!(out.imu.len(), 400);
//! assert_eq!(out.truth.len(), 401);
//! // Eq. (4): the odometer reads (1/k) × the speed of Q.
//! assert!((out.odo.last().unwrap().speed_mps - 5.0 / 1.002).abs() < 1e-12);
//! let back = Scenario::from_toml_str(&sc.to_toml_string()).unwrap();
//! assert_eq!(back, sc);
//! ```

pub mod earth;
pub mod error;
pub mod output;
pub mod scenario;
mod simulate;
mod trajectory;

pub use earth::Position;
pub use error::SimError;
pub use output::{
    GnssSample, ImuSample, ManoeuvreKind, ManoeuvreSpan, OdoSample, SimOutput, TruthParams,
    TruthSample,
};
pub use scenario::{
    AlignmentConfig, AlignmentMode, GnssConfig, ImuErrors, InitialState, Location, OdometerConfig,
    Scenario, Segment,
};
pub use simulate::simulate;

#[cfg(test)]
mod test_support {
    use nalgebra::Matrix3;
    use odoins_attitude::RAD_PER_ARCMIN;

    use crate::Scenario;

    pub fn c_b_a(sc: &Scenario) -> Matrix3<f64> {
        let [x, y, z] = sc.odometer.mounting_arcmin;
        *odoins_attitude::MountingAngles {
            alpha_x_rad: x * RAD_PER_ARCMIN,
            alpha_y_rad: y * RAD_PER_ARCMIN,
            alpha_z_rad: z * RAD_PER_ARCMIN,
        }
        .c_b_m()
        .as_matrix()
    }
}

#[cfg(test)]
mod tests;

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
