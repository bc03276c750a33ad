//! Strapdown mechanization from IMU increments (the laser-gyro form of the
//! paper's Fig. 4): the discrete-time solution of eqs. (1)–(2), or of the
//! simplified eqs. (10)–(11), plus the geodetic position update.
//!
//! ## Algorithm (one sample, `k−1 → k`, interval `T`)
//! With `Δθ_k`, `Δv_k` the current and `Δθ_{k−1}`, `Δv_{k−1}` the previous
//! increments (on the first sample the previous ones are taken as zero, so the
//! two-sample terms vanish):
//!
//! 1. **Mid-interval navigation quantities.** Velocity extrapolated to the
//!    middle of the interval, `v_{k−½} = v_{k−1} + (v_{k−1} − v_{k−2})/2`,
//!    position advanced by half a step with it; from these `ω_ie^n`, `ω_en^n`,
//!    `g^n` and `ζ = ω_in^n T` (rotation of the n frame over the interval).
//! 2. **Velocity.** Body-frame specific-force increment with rotation and
//!    sculling compensation
//!    `Δv_sf^b = Δv_k + ½ Δθ_k × Δv_k + (Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)/12`,
//!    resolved as `Δv_sf^n = (I − ½[ζ×]) C_b^n(k−1) Δv_sf^b`; then
//!    `v_k = v_{k−1} + Δv_sf^n + (g^n − (2ω_ie^n + ω_en^n) × v^n)_{k−½} T`.
//! 3. **Position** with the trapezoidal mean velocity `(v_{k−1} + v_k)/2`
//!    and the radii at the mid-interval latitude and height.
//! 4. **Attitude.** Two-sample coning rotation vector
//!    `φ_k = Δθ_k + (Δθ_{k−1} × Δθ_k)/12`, then
//!    `C_b^n(k) = exp(−[ζ×]) C_b^n(k−1) exp([φ_k×])`.
//! 5. **Orthonormalisation every step**, first order:
//!    `C ← C − ½ (C Cᵀ − I) C` (two 3×3 products; it keeps `‖CCᵀ − I‖` at
//!    round-off level, ~1e-15, instead of letting it random-walk).
//!
//! The rotation compensation `½ Δθ × Δv` is always applied (without it a
//! stationary IMU on the rotating Earth would not stay at rest); the flags of
//! [`MechanizationConfig`] switch only the two-sample coning and sculling
//! terms, so their effect can be measured.
//!
//! ## Simplified model (eqs. 10–11)
//! [`DynamicsModel::PaperSimplified`] uses `ω_in^n = ω_ie^n` (no transport
//! rate in the attitude update) and `v̇^n = C_b^n f^b + g^n` (no Coriolis or
//! transport terms); the position update is unchanged.
//!
//! Measured effect (`simplified_model_error_is_measured` in
//! `tests/it/strapdown.rs`): driving east at 20 m/s at 45° N with exact
//! increments, after 60 s the full model is within 6e-11 m/s and 2e-7 m of the
//! truth, while the simplified model is off by δv = [0.055, 0.128, −0.128] m/s
//! (E, N, U) and δp = [1.1, 3.8, −3.8] m. North and up are the dropped Coriolis
//! and transport terms `(2ω_ie + ω_en) × v` (predicted N 0.1275 m/s); east is
//! the tilt left by the missing `ω_en` in the attitude update,
//! `g ω_en,N t²/2` (predicted 0.0553 m/s). The velocity error grows roughly
//! linearly (plus the quadratic tilt term), so over the paper's 600 s
//! alignment it would reach metres per second unaided; with odometer updates
//! it is bounded but enters the filter as unmodelled dynamics.
//!
//! ## Verified figures (`cargo test -p odoins-tests -- strapdown:: --nocapture`)
//! - Stationary, exact increments, 1 h at 100 Hz: position drift ≤ 2.3e-4 m,
//!   attitude drift ≤ 2.8e-6″, `‖CCᵀ − I‖` ≈ 1e-16.
//! - Savage coning (α = 0.02 rad, 2 Hz, 100 Hz): drift without the coning term
//!   6.607e-6 rad/s (theory `Ωα²(ΩT)²/12` = 6.615e-6); with it 2.084e-8 rad/s
//!   (theory `Ωα²(ΩT)⁴/60` = 2.089e-8).
//! - Planar sculling (θ0 = 0.01 rad, A = 1 m/s², 2 Hz, 200 Hz, 20 s): velocity
//!   error 6.6e-5 m/s without the sculling term, 6.7e-8 m/s with it (×990).
//! - Schuler: period 84.28 min = `2π√((R_M+h)/g)` at the equator to < 0.01 %.
//! - General manoeuvres against an independent RK4 integration of eqs. (1)–(2)
//!   (`general_motion_converges_at_second_order`): after 30 s at 100 Hz,
//!   attitude error ≈ 5e-9 rad and velocity error ≈ 1–2e-4 m/s; halving the
//!   interval divides the velocity error by 4.00 (second order) and the
//!   attitude error by ≈ 7.9.
//! - Cost: ≈ 300 ns per step (full model; 220 ns simplified) in release mode,
//!   measured with `cargo bench -p odoins-benches -- strapdown` on the shared
//!   2-core machine at load average ≈ 8, so an upper bound.
//!
//! Not modelled: the second-order velocity rotation term `−(1/12) ω×(ω×f) T²`
//! (≈ 3e-7 m/s² for 0.13 rad/s rocking across 1 g at 200 Hz), as in the usual
//! two-sample algorithms.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, Vec3, rotation_vector_to_matrix};
use serde::{Deserialize, Serialize};

use crate::earth::{
    Geodetic, WGS84_A_M, WGS84_E2, WGS84_OMEGA_IE_RADPS, earth_rate_n, normal_gravity_from_sin2,
    transport_rate_n,
};
use crate::types::{ImuIncrement, NavState, SampleInterval};

/// Which continuous-time dynamics the mechanization (and the error model) follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsModel {
    /// Eqs. (1)–(2) complete: Earth rate and transport rate in the attitude
    /// update, Coriolis and transport terms and normal gravity in the velocity update.
    Full,
    /// The paper's simplification, eqs. (10)–(11): `ω_nb^b = ω_ib^b − C_n^b ω_ie^n`
    /// and `v̇^n = C_b^n f^b + g^n`.
    PaperSimplified,
}

/// Mechanization options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanizationConfig {
    /// Continuous-time model discretised.
    pub model: DynamicsModel,
    /// Two-sample coning correction `Δθ_{k−1} × Δθ_k / 12`.
    pub coning: bool,
    /// Two-sample sculling correction `(Δθ_{k−1} × Δv_k + Δv_{k−1} × Δθ_k)/12`.
    pub sculling: bool,
}

impl MechanizationConfig {
    /// Full dynamics (eqs. 1–2) with coning and sculling compensation: the reference choice.
    pub const fn full() -> Self {
        Self {
            model: DynamicsModel::Full,
            coning: true,
            sculling: true,
        }
    }
    /// The paper's simplified dynamics (eqs. 10–11), with coning and sculling compensation.
    pub const fn paper_simplified() -> Self {
        Self {
            model: DynamicsModel::PaperSimplified,
            coning: true,
            sculling: true,
        }
    }
    /// Full dynamics without the two-sample coning and sculling terms (single-sample algorithm).
    pub const fn uncompensated() -> Self {
        Self {
            model: DynamicsModel::Full,
            coning: false,
            sculling: false,
        }
    }
    /// This configuration with the coning correction switched on or off.
    pub const fn with_coning(mut self, on: bool) -> Self {
        self.coning = on;
        self
    }
    /// This configuration with the sculling correction switched on or off.
    pub const fn with_sculling(mut self, on: bool) -> Self {
        self.sculling = on;
        self
    }
}

/// `ω_in^n` of a model: `ω_ie^n + ω_en^n` (full) or `ω_ie^n` (eq. 10).
pub fn omega_in_n(pos: &Geodetic, v_n: &Vec3<N>, model: DynamicsModel) -> Vec3<N> {
    match model {
        DynamicsModel::Full => earth_rate_n(pos.lat_rad) + transport_rate_n(pos, v_n),
        DynamicsModel::PaperSimplified => earth_rate_n(pos.lat_rad),
    }
}

/// Strapdown navigator: integrates IMU increments at a fixed rate.
#[derive(Debug, Clone)]
pub struct Strapdown {
    state: NavState,
    dt: SampleInterval,
    cfg: MechanizationConfig,
    k: u64,
    /// The last increment processed: the "previous sample" of the two-sample terms.
    prev: ImuIncrement,
    v_prev_n: Vec3<N>,
    omega_in_last_n: Vec3<N>,
}

impl Strapdown {
    /// Starts at `initial` (sample index 0).
    pub fn new(initial: NavState, dt: SampleInterval, cfg: MechanizationConfig) -> Self {
        Self {
            state: initial,
            dt,
            cfg,
            k: 0,
            prev: ImuIncrement::default(),
            v_prev_n: initial.v_n,
            omega_in_last_n: omega_in_n(&initial.pos, &initial.v_n, cfg.model),
        }
    }

    /// Advances one sample with the increments over `[t_{k−1}, t_k]`. No heap allocation.
    pub fn step(&mut self, inc: &ImuIncrement) {
        let t = self.dt.seconds();
        let model = self.cfg.model;
        let c0 = *self.state.c_b_n.as_matrix();
        let v0 = *self.state.v_n.as_vector();
        let pos0 = self.state.pos;

        // 1. Mid-interval quantities (extrapolated velocity, half-step position).
        let v_half = v0 + 0.5 * (v0 - self.v_prev_n.as_vector());
        let e0 = LocalEarth::at(pos0.lat_rad, pos0.height_m);
        let pos_half = Geodetic {
            lat_rad: pos0.lat_rad + 0.5 * t * v_half.y / e0.rm_h,
            lon_rad: pos0.lon_rad + 0.5 * t * v_half.x / (e0.rn_h * e0.cos_lat),
            height_m: pos0.height_m + 0.5 * t * v_half.z,
        };
        let e = LocalEarth::at(pos_half.lat_rad, pos_half.height_m);
        let w_ie = Vector3::new(
            0.0,
            WGS84_OMEGA_IE_RADPS * e.cos_lat,
            WGS84_OMEGA_IE_RADPS * e.sin_lat,
        );
        let w_en = Vector3::new(
            -v_half.y / e.rm_h,
            v_half.x / e.rn_h,
            v_half.x * e.sin_lat / (e.cos_lat * e.rn_h),
        );
        let w_in = match model {
            DynamicsModel::Full => w_ie + w_en,
            DynamicsModel::PaperSimplified => w_ie,
        };
        let zeta = w_in * t;

        // 2. Velocity.
        let dth = *inc.dtheta_b.as_vector();
        let dv = *inc.dv_b.as_vector();
        let mut dv_sf_b = dv + 0.5 * dth.cross(&dv);
        if self.cfg.sculling {
            let pth = self.prev.dtheta_b.as_vector();
            let pv = self.prev.dv_b.as_vector();
            dv_sf_b += (pth.cross(&dv) + pv.cross(&dth)) / 12.0;
        }
        let dv_sf_n = c0 * dv_sf_b - 0.5 * zeta.cross(&(c0 * dv_sf_b));
        let g = Vector3::new(0.0, 0.0, -e.gravity);
        let a_extra = match model {
            DynamicsModel::Full => g - (2.0 * w_ie + w_en).cross(&v_half),
            DynamicsModel::PaperSimplified => g,
        };
        let v1 = v0 + dv_sf_n + a_extra * t;

        // 3. Position with the trapezoidal mean velocity; radii at the
        //    mid-interval point (their change across it is O(vT/R · e²)).
        let v_mean = 0.5 * (v0 + v1);
        let h1 = pos0.height_m + v_mean.z * t;
        let dh_mid = 0.5 * (h1 - pos0.height_m) - (pos_half.height_m - pos0.height_m);
        let pos1 = Geodetic {
            lat_rad: pos0.lat_rad + t * v_mean.y / (e.rm_h + dh_mid),
            lon_rad: pos0.lon_rad + t * v_mean.x / ((e.rn_h + dh_mid) * e.cos_lat),
            height_m: h1,
        };

        // 4. Attitude.
        let mut phi = dth;
        if self.cfg.coning {
            phi += self.prev.dtheta_b.as_vector().cross(&dth) / 12.0;
        }
        let c1 = rotation_vector_to_matrix(&(-zeta)) * c0 * rotation_vector_to_matrix(&phi);
        // 5. First-order orthonormalisation.
        let c1 = c1 - 0.5 * (c1 * c1.transpose() - Matrix3::identity()) * c1;

        self.v_prev_n = Vec3::from_vector(v0);
        self.state = NavState {
            c_b_n: Dcm::from_matrix_unchecked(c1),
            v_n: Vec3::from_vector(v1),
            pos: pos1,
        };
        self.prev = *inc;
        self.omega_in_last_n = Vec3::from_vector(w_in);
        self.k += 1;
    }

    /// Sets the "previous" increment used by the two-sample coning and
    /// sculling terms of the next step, for a navigator started in the middle
    /// of a data stream (otherwise the first step has no previous sample and
    /// omits those terms).
    pub fn seed_previous_increment(&mut self, inc: &ImuIncrement) {
        self.prev = *inc;
    }

    /// Advances one sample from rate samples held over the interval
    /// (zero-order hold, [`ImuIncrement::from_rates`]).
    pub fn step_rates(&mut self, omega_ib_b: Vec3<B>, f_b: Vec3<B>) {
        let inc = ImuIncrement::from_rates(omega_ib_b, f_b, self.dt);
        self.step(&inc);
    }

    /// The current solution (at time `sample_index() * dt`).
    pub fn state(&self) -> &NavState {
        &self.state
    }
    /// Mutable access, so a filter can feed corrections back.
    ///
    /// The mid-interval velocity extrapolation remembers the previous
    /// velocity; after a large velocity correction call
    /// [`Strapdown::reset_velocity_history`] so that the jump is not
    /// extrapolated as an acceleration (for small corrections it hardly matters).
    pub fn state_mut(&mut self) -> &mut NavState {
        &mut self.state
    }
    /// Forgets the velocity history used for mid-interval extrapolation (call
    /// after changing the velocity through [`Strapdown::state_mut`] so that
    /// the correction is not extrapolated as an acceleration).
    pub fn reset_velocity_history(&mut self) {
        self.v_prev_n = self.state.v_n;
    }
    /// Number of samples processed; the solution time is `index * dt`.
    pub fn sample_index(&self) -> u64 {
        self.k
    }
    /// Time of the current solution (s), computed from the index.
    pub fn time_s(&self) -> f64 {
        self.dt.time_of(self.k)
    }
    /// The sample interval.
    pub fn sample_interval(&self) -> SampleInterval {
        self.dt
    }
    /// The configuration.
    pub fn config(&self) -> MechanizationConfig {
        self.cfg
    }
    /// The last increment processed (zero before the first step).
    pub fn last_increment(&self) -> &ImuIncrement {
        &self.prev
    }
    /// Mean angular rate `ω_ib^b = Δθ/T` over the last interval (zero before the first step).
    pub fn omega_ib_b(&self) -> Vec3<B> {
        self.prev.dtheta_b / self.dt.seconds()
    }
    /// Mean specific force `f^b = Δv/T` over the last interval (zero before the first step).
    pub fn f_b(&self) -> Vec3<B> {
        self.prev.dv_b / self.dt.seconds()
    }
    /// `ω_nb^b = ω_ib^b − C_n^b ω_in^n` over the last interval, with the
    /// model's `ω_in^n` (mid-interval value used by the last step: `ω_ie + ω_en`
    /// for [`DynamicsModel::Full`], `ω_ie` for eq. 10) and the current `C_n^b`.
    pub fn omega_nb_b(&self) -> Vec3<B> {
        let c_n_b = self.state.c_b_n.transpose();
        self.omega_ib_b() - c_n_b * self.omega_in_last_n
    }
}

/// Earth quantities at one latitude and height, from one `sin_cos` and one
/// `sqrt` (the per-step hot path; the public functions of [`crate::earth`]
/// compute the same values one by one).
struct LocalEarth {
    sin_lat: f64,
    cos_lat: f64,
    /// `R_M + h`.
    rm_h: f64,
    /// `R_N + h`.
    rn_h: f64,
    /// Normal gravity magnitude.
    gravity: f64,
}

impl LocalEarth {
    fn at(lat_rad: f64, height_m: f64) -> Self {
        let (s, c) = lat_rad.sin_cos();
        let w = 1.0 - WGS84_E2 * s * s;
        let rn = WGS84_A_M / w.sqrt();
        let rm = rn * (1.0 - WGS84_E2) / w;
        Self {
            sin_lat: s,
            cos_lat: c,
            rm_h: rm + height_m,
            rn_h: rn + height_m,
            gravity: normal_gravity_from_sin2(s * s, height_m),
        }
    }
}
