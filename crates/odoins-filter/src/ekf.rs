//! The error-state EKF of the fine alignment (the paper's eqs. 8–11 and 34):
//! state layout, continuous-time error dynamics, discrete prediction and the
//! Joseph-form update with innovation gating.
//!
//! ## Error state (18)
//! Every error is *estimate − truth* ([`idx`]):
//! `φ` (attitude, n-frame, `C̃_b^n = (I − [φ×]) C_b^n`), `δv^n`, `δb_g`, `δb_a`,
//! `δl^b`, `δk`, `δαx`, `δαz`. Position is not a state: the location is known
//! (configuration) and a few metres of position error change gravity and Earth
//! rate by ~1e-6 relative, far below the sensor errors. `αy` is not a state: it
//! rotates the odometer frame about its own forward axis, so for a vehicle that
//! obeys the non-holonomic constraint (`y ∥ e₂`) `∂y/∂αy = −[e₂×] y = 0`
//! (Theorem 1, item 3) — it would only add a direction with no information.
//!
//! ## Error dynamics (from eqs. 1–2, 8–9)
//! With the gyro reading `ω_ib^b + b_g`, the accelerometer `f^b + b_a` and
//! the mechanization using the estimates `b̂ = b + δb`:
//!
//! `φ̇ = −ω_in^n × φ + C_b^n δb_g + J_en δv^n`,
//! `δv̇^n = f^n × φ − (2ω_ie^n + ω_en^n) × δv^n + [v^n×] J_en δv^n − C_b^n δb_a`,
//! and the biases and odometer parameters constant (eqs. 8–9; small random
//! walks may be configured), where `J_en = ∂ω_en^n/∂v^n`
//! (`ω_en^n = [−v_N/(R_M+h), v_E/(R_N+h), v_E tan L/(R_N+h)]`). The sign of
//! `C_b^n δb_g` follows from `C̃ = exp(−[δb_g t×])` for a body at rest in a
//! non-rotating frame, i.e. `φ = δb_g t`. The blocks are taken from
//! `odoins_strapdown::f_matrix`, whose every block is checked against finite
//! differences of the true dynamics there; this crate's tests check the sign
//! conversion of the bias columns against a mechanization run.
//!
//! ## Discretisation
//! `Φ = I + F T + (F T)²/2` over the covariance step `T`, with `F` evaluated at
//! the interval's mean specific force; `Q_d = Q T` with the continuous white
//! noise densities (ARW² for `φ`, VRW² for `δv`, both isotropic so the
//! rotation `C_b^n` of their input matrix drops out).
//!
//! ## Update
//! Joseph form written out, `P⁺ = P − KHP − (KHP)ᵀ + K S Kᵀ`, which equals
//! `(I − KH) P (I − KH)ᵀ + K R Kᵀ` identically for any gain `K` and costs
//! `O(n² m)` instead of `O(n³)`; grouped as `P − (K Mᵀ + M Kᵀ)` with
//! `M = P Hᵀ − ½ K S`, only its upper triangle computed and mirrored.

use core::ops::Range;

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{MountingAngles, Vec3};
use odoins_odometer::{MeasurementJacobians, OdometerModel, SensorNoise};
use odoins_strapdown::{DynamicsModel, NavState, Strapdown};

use crate::config::AlignConfig;

/// The error-state layout, derived from [`State`](odoins_odometer::State):
/// every state of `State::ALL` except `αy` (see the module doc), in that order.
pub mod idx {
    use core::ops::Range;

    use odoins_odometer::State;

    /// State dimension.
    pub const N: usize = 18;
    /// The filter's states, in layout order.
    pub const STATES: [State; N] = {
        let mut out = [State::PhiE; N];
        let (mut i, mut j) = (0, 0);
        while i < State::ALL.len() {
            if !matches!(State::ALL[i], State::AlphaY) {
                out[j] = State::ALL[i];
                j += 1;
            }
            i += 1;
        }
        assert!(j == N, "every state but αy");
        out
    };
    /// The position of `s` in the layout; `None` for the state the filter
    /// does not carry (`αy`).
    pub const fn of(s: State) -> Option<usize> {
        let mut i = 0;
        while i < N {
            if STATES[i] as usize == s as usize {
                return Some(i);
            }
            i += 1;
        }
        None
    }
    /// [`of`] for a state the filter carries; panics for `αy` (at compile
    /// time where used in a constant).
    pub const fn at(s: State) -> usize {
        match of(s) {
            Some(i) => i,
            None => panic!("not a filter state"),
        }
    }
    /// The three consecutive positions from `first`.
    const fn three(first: State) -> Range<usize> {
        at(first)..at(first) + 3
    }
    /// Attitude error φ (n-frame, rad).
    pub const ATT: Range<usize> = three(State::PhiE);
    /// Velocity error δv^n (m/s).
    pub const VEL: Range<usize> = three(State::VelE);
    /// Gyro bias error δb_g (rad/s, body).
    pub const BG: Range<usize> = three(State::GyroBiasX);
    /// Accelerometer bias error δb_a (m/s², body).
    pub const BA: Range<usize> = three(State::AccelBiasX);
    /// Lever-arm error δl^b (m).
    pub const LEVER: Range<usize> = three(State::LeverX);
    /// Scale-factor error δk.
    pub const K: usize = at(State::ScaleK);
    /// Mounting angle error δαx (rad).
    pub const AX: usize = at(State::AlphaX);
    /// Mounting angle error δαz (rad).
    pub const AZ: usize = at(State::AlphaZ);
    /// The states' names (`State::name`), for histories and plots.
    pub const NAMES: [&str; N] = {
        let mut out = [""; N];
        let mut i = 0;
        while i < N {
            out[i] = STATES[i].name();
            i += 1;
        }
        out
    };
}

/// Error-state dimension.
pub const NX: usize = idx::N;
/// Measurement dimension (NHC lateral, odometer forward, NHC vertical).
pub const NZ: usize = 3;
/// Error-state vector.
pub type StateVector = SVector<f64, NX>;
/// Error-state covariance.
pub type Covariance = SMatrix<f64, NX, NX>;
/// Measurement matrix.
pub type MeasurementMatrix = SMatrix<f64, NZ, NX>;
/// Kalman gain of one update.
pub type Gain = SMatrix<f64, NX, NZ>;

/// The point the error dynamics are linearised about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearisationPoint {
    /// Navigation state (attitude, velocity, position).
    pub nav: NavState,
    /// Specific force in the body frame, mean over the step (m/s²).
    pub f_b: Vec3<B>,
}

/// Continuous-time error dynamics matrix `F` (see the module doc): the
/// attitude and velocity blocks of the mechanization's own error model,
/// [`odoins_strapdown::f_matrix`] (full dynamics), with the bias columns
/// negated because here the bias states are *estimate − truth* while the
/// strapdown model's `b` is the residual bias the mechanization does not know.
/// The position columns are dropped (position is not a state here).
pub fn f_matrix(p: &LinearisationPoint) -> Covariance {
    let mut f = Covariance::zeros();
    f.fixed_view_mut::<6, 12>(0, 0).copy_from(&f_top(p));
    f
}

/// The non-zero block of [`f_matrix`]: rows 0..6 (attitude, velocity),
/// columns 0..12 (attitude, velocity, gyro bias, accelerometer bias).
fn f_top(p: &LinearisationPoint) -> SMatrix<f64, 6, 12> {
    use odoins_strapdown::idx as s;
    let fs = odoins_strapdown::f_matrix(&p.nav, &p.f_b, DynamicsModel::Full);
    let block = |r: Range<usize>, c: Range<usize>| -> Matrix3<f64> {
        fs.fixed_view::<3, 3>(r.start, c.start).into_owned()
    };
    let mut f = SMatrix::<f64, 6, 12>::zeros();
    let mut set = |r: Range<usize>, c: Range<usize>, b: &Matrix3<f64>| {
        f.fixed_view_mut::<3, 3>(r.start, c.start).copy_from(b);
    };
    set(idx::ATT, idx::ATT, &block(s::ATT, s::ATT));
    set(idx::ATT, idx::VEL, &block(s::ATT, s::VEL));
    set(idx::ATT, idx::BG, &(-block(s::ATT, s::BG)));
    set(idx::VEL, idx::ATT, &block(s::VEL, s::ATT));
    set(idx::VEL, idx::VEL, &block(s::VEL, s::VEL));
    set(idx::VEL, idx::BA, &(-block(s::VEL, s::BA)));
    f
}

/// Continuous white-noise densities of the error dynamics (diagonal `Q`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// Attitude, ARW² (rad²/s).
    pub att: f64,
    /// Velocity, VRW² ((m/s)²/s).
    pub vel: f64,
    /// Gyro-bias random walk ((rad/s)²/s).
    pub gyro_bias: f64,
    /// Accelerometer-bias random walk ((m/s²)²/s).
    pub accel_bias: f64,
}

/// Outcome of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOutcome {
    /// Normalised innovation squared `νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// Whether the update was applied (false: rejected by the gate).
    pub accepted: bool,
    /// Diagonal of the innovation covariance `S = H P Hᵀ + R` (infinite when
    /// `S` was not positive definite), for per-component monitoring.
    pub s_diag: [f64; NZ],
}

/// The error-state Kalman filter: covariance and the error-state estimate of
/// the current step (reset to zero after each feedback).
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorStateKf {
    /// Error covariance.
    pub p: Covariance,
    /// Continuous process noise.
    pub q: ProcessNoise,
}

impl ErrorStateKf {
    /// From an initial covariance and the process noise.
    pub fn new(p0: Covariance, q: ProcessNoise) -> Self {
        Self { p: p0, q }
    }

    /// Propagates the covariance over `t_s` with the dynamics at `lin`
    /// (`P` must be symmetric, as every method here leaves it).
    ///
    /// `F` is non-zero only in its first six rows (attitude, velocity) and
    /// first twelve columns, so `Φ = I + A` with `A` a 6×12 block and
    /// `Φ P Φᵀ = P + A P₁ + (A P₁)ᵀ + A P₁₁ Aᵀ` (P₁ = rows 0..12): about a
    /// tenth of the dense 18×18 products, with identical results up to
    /// round-off (a unit test compares it with the dense form).
    pub fn predict(&mut self, lin: &LinearisationPoint, t_s: f64) {
        let top: SMatrix<f64, 6, 12> = f_top(lin) * t_s;
        // (F T)² has rows 0..6 only: top[:, 0..6] · top.
        let a: SMatrix<f64, 6, 12> = top + top.fixed_view::<6, 6>(0, 0) * top * 0.5;
        // (A view, not a copy: nalgebra copies views element by element.)
        let ap: SMatrix<f64, 6, NX> = a * self.p.fixed_view::<12, NX>(0, 0);
        let apa: SMatrix<f64, 6, 6> = ap.fixed_view::<6, 12>(0, 0) * a.transpose();
        // In place: only rows and columns 0..6 change (and the diagonal's
        // process noise). P is exactly symmetric on entry, so the rest is
        // already symmetric; the 6×6 block is symmetrised as `(X + Xᵀ)/2`
        // with each side summed in the order rows, columns, block, noise.
        let q = self.noise_diagonal(t_s);
        let p = &mut self.p;
        for i in 0..6 {
            for j in i..6 {
                let mut x = p[(i, j)] + ap[(i, j)];
                x += ap[(j, i)];
                x += apa[(i, j)];
                let mut y = p[(j, i)] + ap[(j, i)];
                y += ap[(i, j)];
                y += apa[(j, i)];
                if i == j {
                    x += q[i];
                    y += q[i];
                }
                let v = (x + y) * 0.5;
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
            for j in 6..NX {
                let x = p[(i, j)] + ap[(i, j)];
                let y = p[(j, i)] + ap[(i, j)];
                let v = (x + y) * 0.5;
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
        for (i, &qi) in q.iter().enumerate().skip(6) {
            if qi != 0.0 {
                let d = p[(i, i)] + qi;
                p[(i, i)] = (d + d) * 0.5;
            }
        }
    }

    /// `Q T` on the diagonal.
    fn noise_diagonal(&self, t_s: f64) -> [f64; NX] {
        let mut q = [0.0; NX];
        for i in idx::ATT {
            q[i] = self.q.att * t_s;
        }
        for i in idx::VEL {
            q[i] = self.q.vel * t_s;
        }
        for i in idx::BG {
            q[i] = self.q.gyro_bias * t_s;
        }
        for i in idx::BA {
            q[i] = self.q.accel_bias * t_s;
        }
        q
    }

    /// The dense reference form of [`ErrorStateKf::predict`]:
    /// `Φ = I + F T + (F T)²/2`, `P ← Φ P Φᵀ + Q T`.
    pub fn predict_dense(&mut self, lin: &LinearisationPoint, t_s: f64) {
        let ft = f_matrix(lin) * t_s;
        let mut phi = ft * ft * 0.5 + ft;
        for i in 0..NX {
            phi[(i, i)] += 1.0;
        }
        let mut p = phi * self.p * phi.transpose();
        self.add_process_noise(&mut p, t_s);
        self.p = (p + p.transpose()) * 0.5;
    }

    fn add_process_noise(&self, p: &mut Covariance, t_s: f64) {
        for (i, q) in self.noise_diagonal(t_s).iter().enumerate() {
            p[(i, i)] += q;
        }
    }

    /// Measurement update with `z = H δx + noise` (`z` = prediction − measurement,
    /// see [`crate::fine`]), `R` diagonal with variances `r_diag`.
    /// Rejected (no change) when the NIS exceeds `gate`. Returns the error-state
    /// estimate (zero when rejected).
    pub fn update(
        &mut self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r_diag: &Vector3<f64>,
        gate: f64,
    ) -> (StateVector, UpdateOutcome) {
        self.update_considering(z, h, r_diag, gate, &[false; NX])
    }

    /// As [`ErrorStateKf::update`], but the states flagged in `consider` get
    /// zero gain (Schmidt–Kalman "consider" states): they are not corrected, but
    /// their uncertainty still enters `S` and the others' gains, and the
    /// general Joseph form keeps the covariance exact for this sub-optimal gain.
    pub fn update_considering(
        &mut self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r_diag: &Vector3<f64>,
        gate: f64,
        consider: &[bool; NX],
    ) -> (StateVector, UpdateOutcome) {
        let (dx, outcome, _) = self.update_with_gain(z, h, r_diag, gate, consider);
        (dx, outcome)
    }

    /// As [`ErrorStateKf::update_considering`], also returning the gain `K`
    /// it applied (zero when rejected): what [`crate::consider`] needs to
    /// carry its cross-covariance over the update, `P_xc ← (I − K H) P_xc`.
    pub fn update_with_gain(
        &mut self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r_diag: &Vector3<f64>,
        gate: f64,
        consider: &[bool; NX],
    ) -> (StateVector, UpdateOutcome, Gain) {
        self.update_with_covariance(z, h, &Matrix3::from_diagonal(r_diag), gate, consider)
    }

    /// As [`ErrorStateKf::update_with_gain`], with the whole measurement
    /// noise covariance `r` (symmetric, positive definite): the rows' noises
    /// may be correlated ([`lever_arm_rate_noise_covariance`]).
    pub fn update_with_covariance(
        &mut self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r: &Matrix3<f64>,
        gate: f64,
        consider: &[bool; NX],
    ) -> (StateVector, UpdateOutcome, Gain) {
        let ph_t: SMatrix<f64, NX, NZ> = self.p * h.transpose();
        let mut s = h * ph_t;
        s += r;
        let s = (s + s.transpose()) * 0.5;
        let s_diag = [s[(0, 0)], s[(1, 1)], s[(2, 2)]];
        let Some(chol) = s.cholesky() else {
            return (
                StateVector::zeros(),
                UpdateOutcome {
                    nis: f64::INFINITY,
                    accepted: false,
                    s_diag: [f64::INFINITY; NZ],
                },
                Gain::zeros(),
            );
        };
        let s_inv_z = chol.solve(z);
        let nis = z.dot(&s_inv_z);
        // NaN NIS is rejected too.
        if nis.is_nan() || nis > gate {
            return (
                StateVector::zeros(),
                UpdateOutcome {
                    nis,
                    accepted: false,
                    s_diag,
                },
                Gain::zeros(),
            );
        }
        // K = P Hᵀ S⁻¹ (S is 3×3: its inverse from the Cholesky factor).
        let s_inv = chol.inverse();
        let mut k = ph_t * s_inv;
        for (i, &c) in consider.iter().enumerate() {
            if c {
                k.row_mut(i).fill(0.0);
            }
        }
        let dx = k * z;
        // P − K Gᵀ − G Kᵀ + K S Kᵀ (G = P Hᵀ) = P − (K Mᵀ + M Kᵀ) with
        // M = G − ½ K S: the same expression grouped so that only the upper
        // triangle is computed, then mirrored (exactly symmetric).
        let m: SMatrix<f64, NX, NZ> = ph_t - k * s * 0.5;
        let p = &mut self.p;
        for j in 0..NX {
            for i in 0..=j {
                let mut acc = 0.0;
                for c in 0..NZ {
                    acc += k[(i, c)] * m[(j, c)] + m[(i, c)] * k[(j, c)];
                }
                let v = p[(i, j)] - acc;
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
        (
            dx,
            UpdateOutcome {
                nis,
                accepted: true,
                s_diag,
            },
            k,
        )
    }

    /// The NIS of innovation `z` with the covariance as it is (`None` when
    /// `S` is not positive definite).
    pub fn nis(
        &self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r_diag: &Vector3<f64>,
    ) -> Option<f64> {
        let mut s = h * self.p * h.transpose();
        for i in 0..NZ {
            s[(i, i)] += r_diag[i];
        }
        let s = (s + s.transpose()) * 0.5;
        let chol = s.cholesky()?;
        Some(z.dot(&chol.solve(z)))
    }

    /// Inflates the attitude and velocity variances by `factor` (≥ 1), each
    /// σ only up to its cap (`max_attitude_sigma_rad`, `max_velocity_sigma_mps`;
    /// not at all when it is already larger): rows and columns scaled,
    /// `P ← D P D`, which keeps `P` positive definite and the correlations as
    /// they were.
    pub fn inflate_navigation(
        &mut self,
        factor: f64,
        max_attitude_sigma_rad: f64,
        max_velocity_sigma_mps: f64,
    ) {
        let s = factor.max(1.0).sqrt();
        let d: [f64; NX] = core::array::from_fn(|i| {
            let cap = if idx::ATT.contains(&i) {
                max_attitude_sigma_rad
            } else if idx::VEL.contains(&i) {
                max_velocity_sigma_mps
            } else {
                return 1.0;
            };
            let sigma = self.p[(i, i)].max(0.0).sqrt();
            if sigma > 0.0 {
                s.min(cap / sigma).max(1.0)
            } else {
                1.0
            }
        });
        for i in 0..NX {
            for j in 0..NX {
                self.p[(i, j)] *= d[i] * d[j];
            }
        }
    }

    /// The recovery of [`crate::fine::Recovery`]: the smallest power of 4 (at
    /// most [`crate::fine::MAX_RECOVERY_INFLATION`]) by which the attitude and
    /// velocity variances must grow for `z` to pass `gate` (an attitude σ not
    /// beyond [`crate::fine::MAX_RECOVERY_ATTITUDE_SIGMA_RAD`]); `P` is left
    /// inflated by it (by the maximum when none suffices).
    pub fn recover(
        &mut self,
        z: &Vector3<f64>,
        h: &MeasurementMatrix,
        r_diag: &Vector3<f64>,
        gate: f64,
        t_s: f64,
        rejected_run: usize,
    ) -> crate::fine::Recovery {
        let nis_before = self.nis(z, h, r_diag).unwrap_or(f64::INFINITY);
        let p0 = self.p;
        let mut factor = 1.0;
        let mut applied = nis_before <= gate;
        while !applied && factor < crate::fine::MAX_RECOVERY_INFLATION {
            factor *= 4.0;
            self.p = p0;
            self.inflate_navigation(
                factor,
                crate::fine::MAX_RECOVERY_ATTITUDE_SIGMA_RAD,
                crate::align::UNKNOWN_SPEED_SIGMA_MPS,
            );
            applied = self.nis(z, h, r_diag).is_some_and(|n| n <= gate);
        }
        crate::fine::Recovery {
            t_s,
            rejected_run,
            inflation: factor,
            nis_before,
            applied,
        }
    }

    /// 1σ of every state.
    pub fn sigma(&self) -> [f64; NX] {
        core::array::from_fn(|i| self.p[(i, i)].max(0.0).sqrt())
    }

    /// The index of the first non-positive (or NaN) diagonal element, if any.
    pub fn first_non_positive(&self) -> Option<(usize, f64)> {
        (0..NX)
            .map(|i| (i, self.p[(i, i)]))
            .find(|(_, v)| v.is_nan() || *v <= 0.0)
    }
    /// Adds `q` (symmetric, positive semi-definite) to the attitude and velocity
    /// block of `P`: process noise that is not white, e.g. a bridged IMU gap's
    /// ([`crate::bridge`]).
    pub fn add_nav_noise(&mut self, q: &SMatrix<f64, 6, 6>) {
        for i in 0..6 {
            for j in 0..6 {
                self.p[(i, j)] += 0.5 * (q[(i, j)] + q[(j, i)]);
            }
        }
    }
}

/// The initial error covariance: attitude from the start mode's σ (level on
/// the East/North axes, heading on Up), velocity, biases and odometer
/// parameters from the configuration's priors; uncorrelated.
pub fn initial_covariance(
    cfg: &AlignConfig,
    sigma_level_rad: f64,
    sigma_heading_rad: f64,
) -> Covariance {
    let nz = &cfg.noise;
    let o = &cfg.odometer;
    let mut p0 = Covariance::zeros();
    let sl2 = sigma_level_rad.powi(2);
    // Level on East and North, heading on Up.
    let up = idx::ATT.start + 2;
    for i in idx::ATT {
        p0[(i, i)] = if i == up {
            sigma_heading_rad.powi(2)
        } else {
            sl2
        };
    }
    for i in idx::VEL {
        p0[(i, i)] = o.velocity_sigma_mps.powi(2);
    }
    for i in idx::BG {
        p0[(i, i)] = nz.gyro_bias_sigma_radps.powi(2);
    }
    for i in idx::BA {
        p0[(i, i)] = nz.accel_bias_sigma_mps2.powi(2);
    }
    for i in idx::LEVER {
        p0[(i, i)] = o.lever_arm_sigma_m.powi(2);
    }
    p0[(idx::K, idx::K)] = o.k_sigma.powi(2);
    p0[(idx::AX, idx::AX)] = o.alpha_sigma_rad.powi(2);
    p0[(idx::AZ, idx::AZ)] = o.alpha_sigma_rad.powi(2);
    p0
}

/// Continuous process noise from the sensor parameters: `ARW²`, `VRW²`, bias random walks².
pub fn process_noise(n: &SensorNoise) -> ProcessNoise {
    ProcessNoise {
        att: n.gyro_arw_rad_per_sqrt_s.powi(2),
        vel: n.accel_vrw_mps_per_sqrt_s.powi(2),
        gyro_bias: n.gyro_bias_rw_radps_per_sqrt_s.powi(2),
        accel_bias: n.accel_bias_rw_mps2_per_sqrt_s.powi(2),
    }
}

/// The gyro's white noise on an update's interval-mean body rate (rad/s, 1σ
/// per axis): `N / √(samples · dt)`.
pub fn mean_rate_noise_radps(n: &SensorNoise, samples: usize, dt_s: f64) -> f64 {
    n.gyro_arw_rad_per_sqrt_s / (samples.max(1) as f64 * dt_s).sqrt()
}

/// The variances the gyro's white noise adds to the odometer/NHC rows through
/// the lever-arm term of the prediction, for an update whose mean rate has
/// noise `sigma_radps` ([`mean_rate_noise_radps`]): `ŷ` contains
/// `(1/k) C_b^m (ω̄̃ × l̂)` and the truth `(1/k) C_b^m (ω̄ × l)`, so the rows get
/// the diagonal of `(σ_ω²/k²) C_b^m (tr(M) I − M) C_m^b` with
/// `M = E[l lᵀ] = l̂ l̂ᵀ + P_l` (`p_lever_m2`, the lever-arm block of `P`): the
/// noise multiplies the *true* lever arm, which the filter knows only to `P_l`.
///
/// Why `P_l` and not `l̂` alone (issue 13): far from its prior the lever arm
/// is unknown by metres, and with `l̂ l̂ᵀ` alone the straight-road updates
/// (true rate zero, innovation `δω × l`) claimed information that the lever
/// arm is `l̂`. On the 20-run MEMS Monte Carlo (`scenarios/mems_gnss.toml`,
/// truths from the 5 m prior; with the regressor of
/// [`lever_arm_regressor_rate`]) adding `P_l` took the mean NEES of the
/// horizontal accelerometer biases from 765/56 to 0.73/1.39, roll from 193 to
/// 0.80, `αz` from 11.0 to 1.12 and the x lever arm from 11.7 to 1.42.
///
/// `P_l` enters scaled so that its largest variance is at most
/// [`LEVER_ARM_NOISE_VARIANCE_CAP_M2`] (1 m²). A tuning, measured: with the
/// whole 5 m prior the term de-weighted comma2k19's NHC rows (phone gyro,
/// `σ_ω` 4.7 mrad/s over an update) until its roll ended 2.56° off the
/// reference (σ 0.86°; 0.47° with the cap), while the MEMS Monte Carlo reads
/// the same with the cap as without it (mean NEES within 0.2 of each other,
/// every state on the same side of the band).
///
/// Negligible for a laser gyro (0.001 °/√h: 2e-5 m/s at 5 m); for a MEMS
/// gyro (0.2 °/√h) 0.9 mm/s at 5 m, as large as the NHC σ. One rate error
/// moves the three rows at once, so the fine aligner takes the whole
/// matrix, [`lever_arm_rate_noise_covariance`].
///
/// `H`'s lever-arm columns take the rate through
/// [`lever_arm_regressor_rate`]'s deadband (errors in variables); the
/// mismatch this leaves, `(ω̄̃ − regressor) × δl`, is not added here: with the
/// lever arm's prior covariance it made the EKF pessimistic enough on
/// comma2k19's phone gyro (deadband 0.8 °/s) to move its roll by 2°, see
/// that function.
pub fn lever_arm_rate_noise_variances(
    odo: &OdometerModel,
    sigma_radps: f64,
    p_lever_m2: &Matrix3<f64>,
) -> Vector3<f64> {
    lever_arm_rate_noise_covariance(odo, sigma_radps, p_lever_m2).diagonal()
}

/// The whole covariance whose diagonal [`lever_arm_rate_noise_variances`]
/// gives, `(σ_ω²/k²) C_b^m (tr(M) I − M) C_m^b` (m²/s²; rows lateral,
/// odometer, vertical).
///
/// Why the off-diagonal terms (issue 13): one rate error `δω̄` moves all
/// three rows, `δω̄ × l`, so a lever arm with two large components
/// correlates their errors (`Cov(lateral, forward) = −σ_ω² l_x l_y / k²`
/// before the mounting rotation). With `l` = (5, −10, 3) m on
/// `scenarios/mems_gnss.toml` the residuals of the lateral and odometer rows
/// (innovation less `H` times the true error state, 4 runs) correlate by
/// +0.25 (this expression: +0.26), lateral and vertical by −0.13. A diagonal
/// `R` took them for independent evidence.
pub fn lever_arm_rate_noise_covariance(
    odo: &OdometerModel,
    sigma_radps: f64,
    p_lever_m2: &Matrix3<f64>,
) -> Matrix3<f64> {
    let s2 = sigma_radps * sigma_radps;
    let l = *odo.lever_arm_b.as_vector();
    // E[l lᵀ] = l̂ l̂ᵀ + P_l, with P_l scaled down to LEVER_ARM_NOISE_VARIANCE_CAP_M2
    // (scaling keeps it positive semi-definite).
    let largest = (0..3).map(|i| p_lever_m2[(i, i)]).fold(0.0, f64::max);
    let scale = if largest > LEVER_ARM_NOISE_VARIANCE_CAP_M2 {
        LEVER_ARM_NOISE_VARIANCE_CAP_M2 / largest
    } else {
        1.0
    };
    let m2 = l * l.transpose() + p_lever_m2 * scale;
    let cov_b = (Matrix3::identity() * m2.trace() - m2) * s2;
    let c = *odo.mounting.c_b_m().as_matrix();
    let cov_m = c * cov_b * c.transpose() / (odo.k * odo.k);
    (cov_m + cov_m.transpose()) * 0.5
}

/// How an update's `H` and prediction move with the interval-mean rate,
/// per odometer-frame axis, and that rate's noise: the input of
/// [`rate_noise_update_bias`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSensitivity {
    /// `G_j = ∂H/∂ω̄_j` (per rad/s).
    pub d_h: [MeasurementMatrix; 3],
    /// `g_j = ∂ŷ/∂ω̄_j` (m/s per rad/s).
    pub d_y: [Vector3<f64>; 3],
    /// 1σ of the rate's noise per axis (rad/s), [`mean_rate_noise_radps`].
    pub sigma_radps: f64,
}

/// The mean of the update `K z` that the rate's noise alone causes, to be
/// subtracted from it (errors in variables, issue 13): `H` is formed with the
/// measured interval-mean rate `ω̄̃ = ω̄ + u` (the k, mounting-angle and
/// lever-arm columns, through [`lever_arm_regressor_rate`] for the last two),
/// and the innovation carries the same `u` through the prediction's
/// `ω̄̃ × l̂`. With `H = H₀ + Σ_j u_j G_j`, `z = H₀ δx + Σ_j u_j g_j + …`
/// (`G_j = ∂H/∂ω̄_j`, `g_j = ∂ŷ/∂ω̄_j`, per odometer-frame axis `j`, each
/// `u_j` of variance `σ_ω²`) the gain `K = P Hᵀ S⁻¹` is correlated with `z`,
/// and to first order in `σ_ω²`
///
/// `E[K z] − K₀ E[z] = σ_ω² Σ_j (P G_jᵀ − K₀ (G_j P H₀ᵀ + H₀ P G_jᵀ)) S⁻¹ g_j`.
///
/// Nonzero whenever `l̂ ≠ 0`: on the straights and the ramps of turns the
/// estimate is pulled towards the lever arm's origin by a fraction of order
/// `σ_ω²/ω_eff²`, `ω_eff` the part of the rate the other states cannot
/// absorb. Measured on `scenarios/mems_gnss.toml` with the lever arm at
/// (5, −10, 3) m and the other truths fixed (100 runs): the mean error/σ of
/// lever y +0.88, αz −0.67 (mean NEES 2.09, 1.49); with the noise-free rate
/// in `H` (a simulator-only check) +0.17, −0.01; with this correction
/// +0.33, −0.14 (1.42, 1.06). Rows of `consider` states get none.
pub fn rate_noise_update_bias(
    p: &Covariance,
    h0: &MeasurementMatrix,
    s_inv: &Matrix3<f64>,
    gain: &Gain,
    rate: &RateSensitivity,
    consider: &[bool; NX],
) -> StateVector {
    let ph0: Gain = p * h0.transpose();
    let mut bias = StateVector::zeros();
    let sigma_radps = rate.sigma_radps;
    for (gj, gyj) in rate.d_h.iter().zip(&rate.d_y) {
        let sg = s_inv * gyj;
        let pg: Gain = p * gj.transpose();
        let ds = gj * ph0 + ph0.transpose() * gj.transpose();
        bias += pg * sg - gain * (ds * sg);
    }
    bias *= sigma_radps * sigma_radps;
    for (b, &c) in bias.iter_mut().zip(consider) {
        if c {
            *b = 0.0;
        }
    }
    bias
}

/// The mean vertical velocity (m/s, up) the mechanization loses over `t_s`
/// to the tilt error's second-order term, `f_up (P_φE + P_φN) t / 2`, added
/// to the velocity before each interval's prediction (`f_up_mps2` the
/// interval-mean vertical specific force, ≈ g).
///
/// Why: the mechanization rotates the specific force with
/// `C̃_b^n = exp(−[φ×]) C_b^n`, which keeps its length, so a tilt error
/// `φ_h` turns `f_up` into `f_up cos|φ_h| ≈ f_up (1 − |φ_h|²/2)`: the
/// computed vertical acceleration is short by `f_up |φ_h|²/2`, a term the
/// linear error model (`δv̇ = f^n × φ`) does not have. Its mean over the
/// filter's belief is `f_up tr(P_h)/2` (a second-order EKF's mean term).
/// Negligible for a navigation-grade IMU (tilt σ 0.1′: 4e-9 m/s²); for a
/// MEMS one whose 5 mg horizontal biases tilt the first levelling by
/// 5 mrad it is 2.5e-4 m/s² (25 µg) per axis at the start, and the vertical
/// accelerometer bias took it: on the 20-run MEMS Monte Carlo with the
/// scenario's own truths (`mems_gnss.toml`, `--truths fixed`) b_az read
/// 6 µg low on average (mean err/σ −1.47, mean NEES 3.28 against the band's
/// 1.71); with the horizontal biases at 0 it read right (+0.14, 1.04). With
/// this term: mean err/σ −0.43, mean NEES 1.36. The term's spread about its mean
/// (`f_up √(tr(P_h²)/2)`) is not added as noise.
pub fn tilt_second_order_vertical_mps(p: &Covariance, f_up_mps2: f64, t_s: f64) -> f64 {
    let a = idx::ATT.start;
    0.5 * (p[(a, a)] + p[(a + 1, a + 1)]) * f_up_mps2 * t_s
}

/// The spread (1σ, m/s²) of the tilt's second-order vertical term about its
/// mean ([`tilt_second_order_vertical_mps`]): `f_up √(tr(P_h²)/2)`, with
/// `P_h` the 2×2 tilt covariance (for Gaussian `φ_h`,
/// `Var(|φ_h|²) = 2 tr(P_h²)`).
///
/// Why: the mean term is right only on average over the tilts the filter
/// believes possible. The real term, `f_up |φ_h|²/2` with the real tilt
/// error, is a vertical acceleration error that lasts as long as the tilt is
/// unlearnt (a MEMS drive: the 5 mg horizontal biases tilt the first
/// levelling by 5 mrad until the first turn separates them), so it reads
/// like a vertical accelerometer bias of `b_az + (term − mean)`, and when the
/// tilt is learnt that apparent bias moves back to `b_az`. The fine aligner
/// models this as a random walk of the accelerometer bias along the vertical
/// (body axis `C_n^b e_up`): at each update, the decrease of this spread's
/// variance since the previous update is added to the bias covariance. On
/// `scenarios/mems_gnss.toml` (20-run Monte Carlo, truths drawn from the
/// priors, seeds 0–19) b_az's error grew with the drawn horizontal biases
/// (correlation of err/σ with `b_ax²`, `b_az²` about −0.5; mean err/σ +0.54,
/// mean NEES 1.85 against the band's 1.71, σ 4.2 µg); with the walk mean
/// err/σ +0.09, mean NEES 1.02, σ 4.6 µg (200 runs: −0.16, 1.18). The early,
/// tilt-polluted vertical data weigh less, so the error shrinks as well as
/// the σ growing. Without GNSS (the same drive with `[gnss]` removed, where
/// the vertical channel has only the odometer's vertical row) the
/// mispriced vertical bias had spread into the level and the lever arm:
/// mean NEES lever y 532 → 0.90, b_ax 632 → 2.3, pitch 95 → 2.3, roll
/// 372 → 2.2, k 9.8 → 6.7 (20 runs, every one still `degraded` as its
/// heading is unobservable). A navigation-grade IMU is untouched (tilt σ
/// 0.1′: a spread of 4e-9 m/s²).
pub fn tilt_second_order_spread_mps2(p: &Covariance, f_up_mps2: f64) -> f64 {
    let a = idx::ATT.start;
    let h = p.fixed_view::<2, 2>(a, a);
    f_up_mps2.abs() * ((h * h).trace() / 2.0).sqrt()
}

/// The largest lever-arm variance (m²) [`lever_arm_rate_noise_variances`]
/// counts (see there).
pub const LEVER_ARM_NOISE_VARIANCE_CAP_M2: f64 = 1.0;

/// The rate `H`'s lever-arm columns are formed with, per axis: the measured
/// interval-mean rate `ω̄̃` through a deadband of `d = 3σ`, 0 for
/// `|ω̄̃| ≤ d` and `ω̄̃ (1 − d²/ω̄̃²)` beyond, with `σ² = σ_ω² + P_bg` the
/// variance of the rate's error (white noise over the interval,
/// [`mean_rate_noise_radps`], and the gyro-bias estimate's variance, the
/// diagonal `p_bg_radps2`). Continuous at `d`, and within `d²/|ω̄̃|` of the
/// measured rate beyond it.
///
/// Why a deadband (errors in variables, issue 13): with the measured rate as
/// the regressor, the rate's error is in `H` (`∂ŷ/∂l = (1/k) C_b^m [ω̄̃×]`) and
/// in the innovation (`δω × l`) alike. Where the true rate is zero (a
/// standstill, a straight road) the innovation is `δω × l̂` and a regression
/// on `[δω×]` reads it as "no lever-arm effect seen", i.e. as information
/// that the lever arm is its estimate: on `scenarios/mems_gnss.toml`
/// (0.2 °/√h, 50 °/h) the lever-arm σ fell from 5 m to 0.1 m in the first
/// 90 s at a standstill, about 0 with the truth at 5 m. More `R` cannot
/// remove that, since the false information grows with the number of
/// updates; a rate within its error is no evidence of rotation, so here it
/// gives none. The prediction `ŷ` keeps the measured rate (deadbanding it too
/// removed real moderate rates on comma2k19's phone gyro, where 3σ_ω is
/// 0.8 °/s, and moved its roll by 0.6°).
///
/// Why `d²/ω̄̃` and not a shift by `d` (`sign(ω̄̃) max(|ω̄̃| − d, 0)`, before):
/// a shift understates a real rate by `d` where a turn sets in, while the
/// innovation carries the whole `ω̄ × δl`. On the MEMS Monte Carlo's seed 18
/// (lever arm drawn at 2.9σ, y = −14.4 m; `d` = 0.9 mrad/s) the first turn's
/// first updates saw `H` at 0–75 % of the rate: the gate rejected them, the
/// first accepted one put the lever arm 3.5 m (7σ) beyond the truth, and 509
/// rejections and 8 filter recoveries followed (lever arm y 0.81 m = 78σ
/// off at the end). With `d²/ω̄̃`: 6 rejections, no recovery, 7 mm (1.2σ) off.
/// A hard threshold (the measured rate above 3σ, 0 below) left the lever arm
/// 1e5 out: just beyond the threshold the regressor is mostly error, which
/// `d²/ω̄̃` takes to zero continuously.
///
/// The scale factor's column: the fine alignment forms `∂y/∂k`
/// at this rate too. `∂y/∂k = −y/k` contains the odometer point's velocity
/// `v_b + ω̄̃ × l̂`, so with the measured rate its NHC rows hold
/// `(ω̄̃ × l̂)/k²` on a straight road: the rate's error times the lever arm,
/// the same error the innovation carries as `δω × l`, and every such update
/// read a little of that noise as k. On the MEMS drive with the lever arm
/// at (0, 5, 0) m (the scenario's other truths, `--truths fixed`, 100 runs
/// from seed 1000) k's mean err/σ grew steadily after the first turn, from
/// +0.05 at 160 s to +0.38 at 600 s; with this rate it ends at −0.16 (from
/// +0.26; mean NEES 0.93 → 0.89). On `scenarios/mems_gnss.toml` (truths
/// drawn from the priors) k's mean NEES over seeds 0–99 went 1.46 → 1.17
/// (seeds 0–19: 1.35 → 0.80), every other state within 0.02 (lever x
/// 1.38 → 1.16 on seeds 0–19). comma2k19 with GNSS reads the same (pitch
/// and roll within 0.01°); without GNSS its pitch went from 0.49° to 1.04°
/// off the reference and its roll from 1.11° to 0.69° (the test allows 1.5°).
/// The α columns (`C_b^m`'s derivatives times the same velocity) carry the
/// same term, but forming them at this rate as well moved comma2k19's pitch
/// (phone gyro, `d` = 0.8 °/s, which removes real moderate rates) by −0.3°
/// with GNSS and −0.9° without (to 1.36° off the reference, against the
/// test's 1.5°), for αz 1.30 → 1.19 and lever y 1.64 → 1.57 on seeds 0–99:
/// they keep the measured rate.
pub fn lever_arm_regressor_rate(
    measured_radps: &Vector3<f64>,
    sigma_noise_radps: f64,
    p_bg_radps2: &Vector3<f64>,
) -> Vector3<f64> {
    lever_arm_regressor_rate_within(
        measured_radps,
        &lever_arm_deadband_radps(sigma_noise_radps, p_bg_radps2),
    )
}

/// [`lever_arm_regressor_rate`] with its deadband already computed
/// ([`lever_arm_deadband_radps`]), for a caller that needs `d` as well.
pub fn lever_arm_regressor_rate_within(
    measured_radps: &Vector3<f64>,
    dead_radps: &Vector3<f64>,
) -> Vector3<f64> {
    Vector3::from_fn(|a, _| {
        let (w, dead) = (measured_radps[a], dead_radps[a]);
        if w.abs() > dead {
            w * (1.0 - (dead / w).powi(2))
        } else {
            0.0
        }
    })
}

/// Half-width of [`lever_arm_regressor_rate`]'s deadband in σ of the rate's
/// error: 3σ leaves a non-rotating axis out 99.7 % of the time.
pub const LEVER_ARM_DEADBAND_SIGMAS: f64 = 3.0;

/// The deadband `d = 3σ` of [`lever_arm_regressor_rate`] per axis (rad/s),
/// `σ² = σ_ω² + P_bg`.
pub fn lever_arm_deadband_radps(
    sigma_noise_radps: f64,
    p_bg_radps2: &Vector3<f64>,
) -> Vector3<f64> {
    p_bg_radps2.map(|p| {
        LEVER_ARM_DEADBAND_SIGMAS * (sigma_noise_radps * sigma_noise_radps + p.max(0.0)).sqrt()
    })
}

/// Odometer speed (m/s, the update interval's mean) below which the fine
/// alignment ([`crate::FineAligner`]) gives the lever arm no regressor at
/// all: a car cannot yaw without rolling, so at a standstill any rate the
/// gyro reports beyond the deadband is bias the filter has not yet learnt.
///
/// Why (issue 13): the deadband's `d` is 3σ of the bias estimate, so a gyro
/// bias beyond 3σ of its prior passes it throughout a standstill, where the z
/// bias is not yet observable (no heading reference before the drive moves).
/// MEMS drive with the z gyro bias at 150 °/h (3σ of the 50 °/h prior), 20
/// runs with the scenario's truths: the lever arm y mean NEES was 574 and z
/// gyro bias 33 (seeds 15 and 17: lever arm y 0.80 m and 0.70 m off, health
/// `degraded`); with this, 2.1 and 1.8, and no run off by more than 0.021 m.
/// The shipped MEMS Monte Carlo, the default drive's and comma2k19 (no
/// standstill) read the same as without it.
///
/// Below the same speed the k and mounting-angle columns of `H` are zero
/// too. `∂y/∂k = −ŷ/k` and `∂y/∂α` are the predicted odometer-point
/// velocity, which at rest is the INS velocity's error `δv`; the innovation
/// is `δv/k` minus the odometer's noise, so `E[H z] ∝ E[δv²] > 0` and every
/// update moved k the same way. MEMS drive without GNSS, lever arm and
/// biases 0 (`--truths fixed`, 40 runs): k's mean error grew by +4.6e-4
/// (0.27σ of its prior) over the 90 s standstill, in every run alike
/// (seeds 0–3: +4.5, +5.0, +4.7, +4.6e-4); now it stays put. Mean NEES of k
/// over 100 drawn-truth runs 2.08 → 1.86 without GNSS (mean error +1.01σ →
/// +0.88σ; the rest of that bias grows on the straights, open), 1.21 → 1.20
/// with GNSS; αz 1.53 → 1.42 without.
pub const LEVER_ARM_STANDSTILL_SPEED_MPS: f64 = 0.1;

/// The frame [`lever_arm_regressor_rate`]'s deadband acts in, as the fine
/// alignment ([`crate::FineAligner`]) applies it: the odometer (vehicle)
/// frame m, the body rate rotated by `C_b^m` (and `P_bg` with it), the
/// regressor rotated back. Documentation only: the constant names the choice.
///
/// Why (issue 13): a land vehicle turns about its own axes, so in m a flat
/// turn has one rate and two zeros; in the body frame the mounting angles
/// spread it, and `αx` = 20′ puts 0.6–0.8 mrad/s of a 0.13 rad/s yaw rate on
/// the body y axis, about the deadband `d` there. A per-body-axis deadband
/// then cut or removed that share while the prediction and the truth carry
/// it: the regressor's direction was wrong, and the lever arm's y and z,
/// which a flat turn sees only as one combination, looked separable (MEMS
/// seed 13, lever arm z 9.6 m: its σ fell from 5 m to 2.9 m in one update at
/// 148 s around an estimate of −0.2 m; a filter recovery followed at the first
/// grade change). Measured on the 20-run MEMS Monte Carlo, truths from the
/// priors: lever arm z mean NEES 2.62 → 1.47 (in the band); with the
/// scenario's own truths and `l_z` = −5 m 3.25 → 1.69, as with the mounting
/// angles at zero (1.69). A deadband on the whole rate vector instead (one χ²
/// test) was worse: lever arm z 4.2, comma2k19's roll without GNSS 2.2° off.
pub const LEVER_ARM_DEADBAND_FRAME: &str = "odometer frame m";

/// A rate that leaves the deadband by less than this many `d` (below
/// `2d = 6σ`) gives the lever arm nothing in its first interval: the fine
/// alignment ([`crate::FineAligner`]) takes it from the next interval beyond
/// the deadband on the same side.
///
/// Why (issue 13): 3σ is passed by the rate error alone in 0.27 % of the
/// updates per axis, every 12 s on three axes at 10 Hz, and with the NHC's
/// 1 mm/s such an update claims a lever-arm σ of `1 mm/s / |ω̄̃|`, metres:
/// on the MEMS drive with the lever arm at (2, −10, −0.5) m (2σ of its 5 m
/// prior in y) the lever-arm σ fell from 5 m to 1.6 m on the straight road
/// before the first turn, around an estimate near 0, and in 3 of 20 runs
/// the turn's updates then failed the gate (seed 13: 25 filter recoveries;
/// lever arm y 0.9, 0.9 and 5.8 m off; mean NEES 14213 over the 20 runs).
/// With the confirmation: mean NEES 2.58, no run off by more than 0.022 m. Two such excursions in a
/// row on the same side have odds of 2e-6; a real turn lasts seconds and loses
/// one 0.1 s interval. A rate beyond `2d` counts at once: the rate error
/// reaches 6σ with odds of 2e-9, and on comma2k19 (phone gyro, `d` = 0.8 °/s,
/// highway rates of 1–3 °/s) confirming those as well moved the roll of the
/// run without GNSS by 2.2° (to 3.0° off the reference, σ 0.85°).
pub const LEVER_ARM_CONFIRMING_DEADBANDS: f64 = 2.0;

/// Measurement variances of one update averaging `samples` odometer samples:
/// `[σ_nhc², σ_y²/samples, σ_nhc²]`.
pub fn measurement_variances(n: &SensorNoise, samples: usize) -> Vector3<f64> {
    Vector3::new(
        n.nhc_sigma_mps.powi(2),
        n.odo_speed_sigma_mps.powi(2) / samples.max(1) as f64,
        n.nhc_sigma_mps.powi(2),
    )
}

/// `H = ∂ŷ/∂δx` of the interval-mean measurement: attitude and velocity
/// columns from the interval means of `C_n^b` and `C_n^b [v^n×]` (the
/// interval-mean forms of `MeasurementJacobians::d_phi_n`, `d_v_n`), the
/// others from `odoins-odometer`'s Jacobians at the interval-mean motion.
/// With `δb_g = b̂_g − b_g` the estimated `ω_nb^b` is short by `δb_g`, hence
/// `∂ŷ/∂δb_g = MeasurementJacobians::d_gyro_bias`.
pub fn measurement_matrix(
    odo: &OdometerModel,
    jac: &MeasurementJacobians,
    mean_c_n_b: &Matrix3<f64>,
    mean_c_n_b_vx: &Matrix3<f64>,
) -> MeasurementMatrix {
    let c_b_m = *odo.mounting.c_b_m().as_matrix();
    let inv_k = 1.0 / odo.k;
    let mut hm = MeasurementMatrix::zeros();
    hm.fixed_view_mut::<3, 3>(0, idx::ATT.start)
        .copy_from(&(-inv_k * c_b_m * mean_c_n_b_vx));
    hm.fixed_view_mut::<3, 3>(0, idx::VEL.start)
        .copy_from(&(inv_k * c_b_m * mean_c_n_b));
    hm.fixed_view_mut::<3, 3>(0, idx::BG.start)
        .copy_from(&jac.d_gyro_bias());
    hm.fixed_view_mut::<3, 3>(0, idx::LEVER.start)
        .copy_from(&jac.d_lever_arm_b);
    hm.fixed_view_mut::<3, 1>(0, idx::K).copy_from(&jac.d_k);
    hm.fixed_view_mut::<3, 1>(0, idx::AX)
        .copy_from(&jac.d_alpha_x);
    hm.fixed_view_mut::<3, 1>(0, idx::AZ)
        .copy_from(&jac.d_alpha_z);
    hm
}

/// Closed-loop feedback: every estimate minus its estimated error.
pub(crate) fn apply_feedback(nav: &mut Strapdown, p: &mut Params, dx: &StateVector) {
    let phi = Vec3::<N>::from_vector(dx.fixed_rows::<3>(idx::ATT.start).into_owned());
    let dv: Vector3<f64> = dx.fixed_rows::<3>(idx::VEL.start).into_owned();
    {
        let s = nav.state_mut();
        s.c_b_n = s.c_b_n.corrected_by_phi(&phi);
        s.v_n = Vec3::from_vector(s.v_n.as_vector() - dv);
    }
    if dv.norm() > 0.05 {
        nav.reset_velocity_history();
    }
    p.b_g -= dx.fixed_rows::<3>(idx::BG.start);
    p.b_a -= dx.fixed_rows::<3>(idx::BA.start);
    p.l_b -= dx.fixed_rows::<3>(idx::LEVER.start);
    p.k -= dx[idx::K];
    p.alpha_x -= dx[idx::AX];
    p.alpha_z -= dx[idx::AZ];
}

/// The filter's total (non-error) estimates besides the navigation state:
/// what the feedback corrects.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Params {
    pub(crate) b_g: Vector3<f64>,
    pub(crate) b_a: Vector3<f64>,
    pub(crate) l_b: Vector3<f64>,
    pub(crate) k: f64,
    pub(crate) alpha_x: f64,
    pub(crate) alpha_z: f64,
    pub(crate) alpha_y: f64,
}

impl Params {
    /// The odometer model of the current estimates.
    pub(crate) fn odometer(&self) -> OdometerModel {
        OdometerModel {
            k: self.k,
            mounting: MountingAngles {
                alpha_x_rad: self.alpha_x,
                alpha_y_rad: self.alpha_y,
                alpha_z_rad: self.alpha_z,
            },
            lever_arm_b: Vec3::from_vector(self.l_b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_attitude::NavAttitude;
    use odoins_strapdown::Geodetic;

    /// `rate_noise_update_bias` is the mean of `K z` that a noisy regressor
    /// causes: with `H = H₀ + Σ u_j G_j` and `z = Σ u_j g_j` (the error state
    /// and the other noise are zero-mean and independent of `u`, so they add
    /// nothing to the mean), the Monte Carlo mean of `K(u) z(u)` over
    /// antithetic draws of `u` matches the first-order expression to a few
    /// per cent, and is far from zero.
    #[test]
    fn the_rate_noise_bias_is_the_mean_update_of_a_noisy_regressor() {
        let a = Covariance::from_fn(|i, j| ((i * 5 + j * 11) % 7) as f64 * 0.02);
        let p = a * a.transpose() + Covariance::identity() * 1e-2;
        let h0 = MeasurementMatrix::from_fn(|r, c| ((3 * r + c) % 5) as f64 * 0.2 - 0.3);
        let r_cov = Matrix3::new(2e-2, 5e-3, 0.0, 5e-3, 3e-2, -4e-3, 0.0, -4e-3, 1e-2);
        let rate = RateSensitivity {
            d_h: core::array::from_fn(|j| {
                MeasurementMatrix::from_fn(|r, c| (((r + 2 * c + 3 * j) % 6) as f64 - 2.5) * 0.1)
            }),
            d_y: core::array::from_fn(|j| {
                Vector3::from_fn(|r, _| ((r + j) % 3) as f64 * 0.2 - 0.1)
            }),
            sigma_radps: 0.05,
        };
        let consider = [false; NX];
        let update = |h: &MeasurementMatrix, z: &Vector3<f64>| {
            let q = ProcessNoise {
                att: 0.0,
                vel: 0.0,
                gyro_bias: 0.0,
                accel_bias: 0.0,
            };
            let mut kf = ErrorStateKf::new(p, q);
            kf.update_with_covariance(z, h, &r_cov, f64::INFINITY, &consider)
        };
        let mut normal = crate::test_normals(0x9e37_79b9_7f4a_7c15u64);
        let trials = 20_000;
        let mut mean = StateVector::zeros();
        for _ in 0..trials {
            let u: [f64; 3] = core::array::from_fn(|_| rate.sigma_radps * normal());
            for sign in [1.0, -1.0] {
                let mut h = h0;
                let mut z = Vector3::zeros();
                for ((dh, dy), uj) in rate.d_h.iter().zip(&rate.d_y).zip(u) {
                    h += dh * (sign * uj);
                    z += dy * (sign * uj);
                }
                mean += update(&h, &z).0;
            }
        }
        mean /= (2 * trials) as f64;
        let (_, _, gain) = update(&h0, &Vector3::zeros());
        let s_inv = (h0 * p * h0.transpose() + r_cov)
            .try_inverse()
            .expect("S invertible");
        let bias = rate_noise_update_bias(&p, &h0, &s_inv, &gain, &rate, &consider);
        let scale = bias.abs().max();
        assert!(scale > 1e-4, "a bias to find: {bias}");
        assert!((mean - bias).abs().max() < 0.05 * scale, "{mean} vs {bias}");
        // A consider state gets none.
        let mut held = [false; NX];
        held[idx::LEVER.start + 1] = true;
        let b = rate_noise_update_bias(&p, &h0, &s_inv, &gain, &rate, &held);
        assert_eq!(b[idx::LEVER.start + 1], 0.0);
    }

    fn lin() -> LinearisationPoint {
        LinearisationPoint {
            nav: NavState {
                c_b_n: NavAttitude {
                    pitch_rad: 0.05,
                    roll_rad: -0.03,
                    heading_rad: 2.0,
                }
                .to_dcm(),
                v_n: Vec3::new(7.0, -6.0, 0.3),
                pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
            },
            f_b: Vec3::new(0.4, 1.1, 9.7),
        }
    }

    fn spd() -> Covariance {
        // A dense, well-conditioned SPD matrix: M Mᵀ + I with a deterministic M.
        let m = Covariance::from_fn(|i, j| ((i * 7 + j * 13) % 11) as f64 * 0.1 - 0.5);
        m * m.transpose() + Covariance::identity()
    }

    #[test]
    fn block_predict_equals_dense_predict() {
        let q = ProcessNoise {
            att: 1e-12,
            vel: 1e-8,
            gyro_bias: 1e-18,
            accel_bias: 1e-12,
        };
        let mut a = ErrorStateKf::new(spd(), q);
        let mut b = a.clone();
        for _ in 0..50 {
            a.predict(&lin(), 0.1);
            b.predict_dense(&lin(), 0.1);
        }
        let d = (a.p - b.p).abs().max() / b.p.abs().max();
        assert!(d < 1e-13, "relative difference {d:e}");
    }

    #[test]
    fn joseph_update_equals_textbook_forms_for_optimal_gain() {
        let mut kf = ErrorStateKf::new(
            spd(),
            ProcessNoise {
                att: 0.0,
                vel: 0.0,
                gyro_bias: 0.0,
                accel_bias: 0.0,
            },
        );
        let h = MeasurementMatrix::from_fn(|i, j| ((i * 5 + j * 3) % 7) as f64 * 0.2 - 0.6);
        let r = Vector3::new(0.3, 0.2, 0.5);
        let p = kf.p;
        let s = h * p * h.transpose() + Matrix3::from_diagonal(&r);
        let k = p * h.transpose() * s.try_inverse().expect("S invertible");
        let ikh = Covariance::identity() - k * h;
        let joseph = ikh * p * ikh.transpose() + k * Matrix3::from_diagonal(&r) * k.transpose();
        let z = Vector3::new(0.1, -0.2, 0.05);
        let (dx, out) = kf.update(&z, &h, &r, f64::INFINITY);
        assert!(out.accepted);
        assert!((kf.p - joseph).abs().max() < 1e-12 * joseph.abs().max());
        assert!((dx - k * z).abs().max() < 1e-12);
        let nis = z.dot(&(s.try_inverse().expect("S invertible") * z));
        assert!((out.nis - nis).abs() < 1e-12 * nis);
    }

    #[test]
    fn consider_states_keep_their_estimate_and_joseph_stays_exact() {
        let mut kf = ErrorStateKf::new(
            spd(),
            ProcessNoise {
                att: 0.0,
                vel: 0.0,
                gyro_bias: 0.0,
                accel_bias: 0.0,
            },
        );
        let h = MeasurementMatrix::from_fn(|i, j| ((i * 5 + j * 3) % 7) as f64 * 0.2 - 0.6);
        let r = Vector3::new(0.3, 0.2, 0.5);
        let p = kf.p;
        let mut consider = [false; NX];
        consider[2] = true;
        let s = h * p * h.transpose() + Matrix3::from_diagonal(&r);
        let mut k = p * h.transpose() * s.try_inverse().expect("S invertible");
        k.row_mut(2).fill(0.0);
        let ikh = Covariance::identity() - k * h;
        let joseph = ikh * p * ikh.transpose() + k * Matrix3::from_diagonal(&r) * k.transpose();
        let z = Vector3::new(0.1, -0.2, 0.05);
        let (dx, _) = kf.update_considering(&z, &h, &r, f64::INFINITY, &consider);
        assert_eq!(dx[2], 0.0);
        assert!((kf.p - joseph).abs().max() < 1e-12 * joseph.abs().max());
        assert!((kf.p[(2, 2)] - p[(2, 2)]).abs() < 1e-12 * p[(2, 2)]);
    }

    #[test]
    fn gate_rejects_outliers_without_touching_covariance() {
        let mut kf = ErrorStateKf::new(
            spd(),
            ProcessNoise {
                att: 0.0,
                vel: 0.0,
                gyro_bias: 0.0,
                accel_bias: 0.0,
            },
        );
        let p = kf.p;
        let h = MeasurementMatrix::from_fn(|i, j| if j == i { 1.0 } else { 0.0 });
        let (dx, out) = kf.update(
            &Vector3::new(1e3, 0.0, 0.0),
            &h,
            &Vector3::repeat(1e-2),
            16.27,
        );
        assert!(!out.accepted && out.nis > 16.27);
        assert_eq!(dx, StateVector::zeros());
        assert_eq!(kf.p, p);
    }

    /// The tilt's second-order term against the exact rotation: the
    /// mechanization's `exp(−[φ×])` shortens the vertical of `(0, 0, g)` by
    /// `g |φ_h|²/2` (within `|φ|²/12` relative), whatever the heading error, and the
    /// mean over `φ_h ~ N(0, P_h)` is what the function adds per second.
    #[test]
    fn tilt_second_order_term_is_the_rotations_vertical_loss() {
        let g: f64 = 9.8;
        for phi in [
            Vector3::new(5e-3, -3e-3, 0.2),
            Vector3::new(-2e-3, 4e-3, -0.1),
            Vector3::new(1e-2, 0.0, 0.0),
        ] {
            let angle = phi.norm();
            let rot =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(-phi), angle);
            let up = (rot * Vector3::new(0.0, 0.0, g)).z;
            let loss = g * (phi.x * phi.x + phi.y * phi.y) / 2.0;
            assert!(
                ((g - up) - loss).abs() < 1e-2 * loss,
                "{phi}: {} vs {loss}",
                g - up
            );
        }
        let mut p = Covariance::zeros();
        p[(idx::ATT.start, idx::ATT.start)] = 25e-6;
        p[(idx::ATT.start + 1, idx::ATT.start + 1)] = 9e-6;
        p[(idx::ATT.start + 2, idx::ATT.start + 2)] = 1.0; // heading: no part
        let dv = tilt_second_order_vertical_mps(&p, g, 0.1);
        assert!((dv - g * 34e-6 / 2.0 * 0.1).abs() < 1e-15, "{dv}");
    }

    /// The spread is the standard deviation of `f_up |φ_h|²/2` for
    /// `φ_h ~ N(0, P_h)`, here with a correlated `P_h`: the moments taken by
    /// a 3-point Gauss–Hermite rule per axis (exact up to degree 5, and
    /// `|φ_h|⁴` is of degree 4), not from the closed form.
    #[test]
    fn tilt_second_order_spread_is_the_terms_standard_deviation() {
        let g = 9.8;
        let mut p = Covariance::zeros();
        let a = idx::ATT.start;
        p[(a, a)] = 25e-6;
        p[(a + 1, a + 1)] = 9e-6;
        p[(a, a + 1)] = -6e-6;
        p[(a + 1, a)] = -6e-6;
        p[(a + 2, a + 2)] = 1.0; // heading: no part
        let ph = p.fixed_view::<2, 2>(a, a).into_owned();
        let l = ph.cholesky().expect("positive definite").l();
        let nodes = [
            (-3f64.sqrt(), 1.0 / 6.0),
            (0.0, 2.0 / 3.0),
            (3f64.sqrt(), 1.0 / 6.0),
        ];
        let (mut m1, mut m2) = (0.0, 0.0);
        for &(z1, w1) in &nodes {
            for &(z2, w2) in &nodes {
                let phi = l * nalgebra::Vector2::new(z1, z2);
                let term = g * phi.norm_squared() / 2.0;
                m1 += w1 * w2 * term;
                m2 += w1 * w2 * term * term;
            }
        }
        let sd = (m2 - m1 * m1).sqrt();
        let spread = tilt_second_order_spread_mps2(&p, g);
        assert!(
            (spread - sd).abs() < 1e-12 * sd.max(1e-30) + 1e-15,
            "{spread} vs {sd}"
        );
        // And the mean is the mean term's rate.
        assert!((tilt_second_order_vertical_mps(&p, g, 1.0) - m1).abs() < 1e-15);
    }

    /// The rate noise multiplies the true lever arm: with `l̂ = 0` and
    /// `P_l = 0.5 I` m² each row gets `σ² (P_jj + P_kk)` (identity mounting,
    /// `k = 1`), and with `P_l = 0` the `l̂`-only variance of before.
    #[test]
    fn lever_arm_rate_noise_counts_the_lever_arm_uncertainty() {
        let odo = |l: [f64; 3]| OdometerModel {
            k: 1.0,
            mounting: MountingAngles {
                alpha_x_rad: 0.0,
                alpha_y_rad: 0.0,
                alpha_z_rad: 0.0,
            },
            lever_arm_b: Vec3::new(l[0], l[1], l[2]),
        };
        let s = 2e-4;
        let v = lever_arm_rate_noise_variances(&odo([0.0; 3]), s, &(Matrix3::identity() * 0.5));
        for a in 0..3 {
            assert!((v[a] - 1.0 * s * s).abs() < 1e-18, "{v}");
        }
        // Beyond the cap P_l counts as scaled to it (25 m² → 1 m²).
        let v = lever_arm_rate_noise_variances(&odo([0.0; 3]), s, &(Matrix3::identity() * 25.0));
        for a in 0..3 {
            assert!((v[a] - 2.0 * s * s).abs() < 1e-18, "{v}");
        }
        let v = lever_arm_rate_noise_variances(&odo([0.0, 5.0, 0.0]), s, &Matrix3::zeros());
        assert!(
            (v[0] - 25.0 * s * s).abs() < 1e-18 && v[1].abs() < 1e-18,
            "{v}"
        );
        assert!((v[2] - 25.0 * s * s).abs() < 1e-18, "{v}");
    }

    /// The lever-arm regressor: zero within 3σ (noise and bias variance
    /// combined per axis), `ω (1 − d²/ω²)` outside: sign kept, continuous at
    /// the threshold, within `d²/|ω|` of a real rate.
    #[test]
    fn lever_arm_regressor_rate_is_a_soft_deadband_of_the_rate_error() {
        let (s_n, p_bg) = (3e-4, Vector3::new(0.0, 16e-8, 0.0)); // σ_y = 5e-4
        let w = Vector3::new(-1.0e-3, 1.0e-3, 8.9e-4);
        let r = lever_arm_regressor_rate(&w, s_n, &p_bg);
        let d = 9e-4;
        assert!((r[0] - (-1.0e-3 + d * d / 1.0e-3)).abs() < 1e-15, "{r}");
        assert_eq!(r[1], 0.0, "|ω| 1e-3 < 3 × 5e-4");
        assert_eq!(r[2], 0.0, "|ω| 8.9e-4 < 3 × 3e-4");
        let near = lever_arm_regressor_rate(&Vector3::new(9.0001e-4, 0.0, 0.0), s_n, &p_bg);
        assert!(near[0] > 0.0 && near[0] < 1e-6, "continuous at d: {near}");
        let big = lever_arm_regressor_rate(&Vector3::new(0.3, -0.2, 0.0), s_n, &p_bg);
        assert!((big[0] - (0.3 - d * d / 0.3)).abs() < 1e-15);
        assert!((big[1] + (0.2 - 1.5e-3f64.powi(2) / 0.2)).abs() < 1e-15);
        // A turn setting in at 4d reads 94 % of its rate (a shift by d: 75 %).
        let onset = lever_arm_regressor_rate(&Vector3::new(0.0, 0.0, 4.0 * d), s_n, &p_bg);
        assert!((onset[2] / (4.0 * d) - 15.0 / 16.0).abs() < 1e-12);
    }
}
