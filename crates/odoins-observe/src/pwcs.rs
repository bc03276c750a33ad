//! Cross-check by the classical local method: the stacked observability
//! matrix of the linearised error model along the drive, piece-wise constant
//! (PWCS, Goshen-Meskin & Bar-Itzhack 1992), and its SVD.
//!
//! # Model
//! The 19 error states of [`odoins_odometer::State`], in its order: `φ` (n), `δv^n`, `b_g`, `b_a` from
//! [`odoins_strapdown::error_model::f_matrix`] (full model; its position rows
//! and columns are dropped: without a position measurement they are
//! unobservable by construction and couple only through `ω_ie`/`g` gradients
//! of order 1e-7, and the paper's states omit them), augmented with `l^b`,
//! `δk`, `αx, αy, αz` (constants, zero rows). The measurement is the full
//! 3-vector `y` of eq. (6) with the Jacobians of
//! [`odoins_odometer::OdometerModel::jacobians`]; the gyro bias enters `ω_nb^b`
//! with `+1` because the error model's `b_g` is the residual the mechanization
//! integrates (`ω̃ = ω + b_g`).
//!
//! # Linearisation points (sensor data only)
//! Coarse attitude from the first constant-attitude segment (level from the
//! mean specific force, heading by gyrocompassing the mean rate), then the
//! gyro increments integrated with Earth rate; velocity from the odometer
//! under the non-holonomic constraint with the nominal installation,
//! `v^n = C_b^n (k y u − ω_nb^b × l^b)`.
//!
//! # Stacking
//! For piece `j` (length `Δ` = [`crate::ObserveConfig::pwcs_piece_s`]) with
//! `F_j`, `H_j` frozen at its start, the row block is `H_j Φ(t_j, t_0)`,
//! `Φ` the product of `exp(F_i Δ)`, weighted by `√(Δ/dt)` (the samples in the
//! piece) and `R^{-1/2}`; columns are scaled by the prior standard deviations
//! so that the SVD compares like with like. Per-state index:
//! `√(P⁺_ii / P⁰_ii)` with `P⁺ = (OᵀO + P₀⁻¹)⁻¹` from the SVD — 1 means the
//! drive tells nothing about the state, small means well observed.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::units::{RAD_PER_ARCMIN, RADPS_PER_DEG_PER_H};
use odoins_attitude::{Dcm, Vec3};
use odoins_odometer::State;
use odoins_strapdown::NavState;
use odoins_strapdown::earth::{WGS84_OMEGA_IE_RADPS, earth_rate_n};
use odoins_strapdown::error_model::{f_matrix, idx};
use odoins_strapdown::mechanization::DynamicsModel;
use serde::{Deserialize, Serialize};

use crate::config::{ObserveConfig, StatePrior};
use crate::error::ObserveError;
use crate::tri::TriFactor;

/// Number of states of the local model: its columns are [`State::ALL`].
pub const NX: usize = State::ALL.len();

type Mx = SMatrix<f64, NX, NX>;

/// Result of the local cross-check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalCheck {
    /// The states of the columns ([`State::ALL`]); the per-state vectors
    /// below are in this order.
    pub states: [State; NX],
    /// Singular values of the scaled stacked observability matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// Right singular vector of the smallest singular value.
    pub null_direction: Vec<f64>,
    /// The state with the largest component in `null_direction`.
    pub null_state: State,
    /// `√(P⁺_ii / P⁰_ii)` per state (1: no information from the drive).
    pub posterior_ratio: Vec<f64>,
    /// The states from weakest to strongest.
    pub ranking_weakest_first: Vec<State>,
    /// Number of pieces stacked.
    pub pieces: usize,
    /// Start of the linearised span (s).
    pub start_s: f64,
    /// Notes about the linearisation (e.g. a heading that could not be gyrocompassed).
    pub notes: Vec<String>,
}

pub(crate) fn expm(a: &Mx) -> Mx {
    let norm = a.abs().row_sum().max();
    let s = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let a = a / 2f64.powi(s);
    let mut term = Mx::identity();
    let mut sum = Mx::identity();
    for k in 1..=12 {
        term = term * a / k as f64;
        sum += term;
    }
    for _ in 0..s {
        sum = sum * sum;
    }
    sum
}

/// Coarse `C_b^n` from the mean specific force `f` and rate `w` over the
/// span `(start_s, end_s)` of a constant-attitude segment.
pub(crate) fn coarse_attitude(
    f: &Vector3<f64>,
    w: &Vector3<f64>,
    (start_s, end_s): (f64, f64),
    lat_rad: f64,
    notes: &mut Vec<String>,
) -> Dcm<B, N> {
    let up = f.try_normalize(1e-9).unwrap_or_else(Vector3::z);
    let w_h = w - up * w.dot(&up);
    let north = if w_h.norm() > 0.3 * WGS84_OMEGA_IE_RADPS * lat_rad.cos() {
        w_h.normalize()
    } else {
        notes.push(format!(
            "heading not gyrocompassable in the first steady segment ({:.1}–{:.1} s): linearised with the body y axis as north",
            start_s, end_s
        ));
        (Vector3::y() - up * up.y)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x)
    };
    let east = north.cross(&up);
    let north = up.cross(&east);
    // Columns of C_n^b are the n axes in b; C_b^n is its transpose.
    Dcm::from_matrix_unchecked(Matrix3::from_columns(&[east, north, up]).transpose())
}

/// The exponential of `A` when only the first [`DYN`] rows of `A` can be
/// non-zero (constant parameters have zero rows): `exp(A)` then has identity
/// lower rows and only its top `DYN × NX` block is computed, by the same
/// scaling and squaring Taylor series as [`expm`] applied to the block
/// powers `Aᵏ = [A₁₁ᵏ⁻¹·[A₁₁ A₁₂]; 0]`. `None` when a lower row is not zero.
pub(crate) fn expm_top(a: &Mx) -> Option<SMatrix<f64, DYN, NX>> {
    if a.fixed_rows::<{ NX - DYN }>(DYN).iter().any(|x| *x != 0.0) {
        return None;
    }
    let norm = a.abs().row_sum().max();
    let s = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let top = a.fixed_rows::<DYN>(0) / 2f64.powi(s);
    // Columns of parameters that never enter the dynamics (l^b, k, α) stay zero.
    if top
        .fixed_columns::<{ NX - DYN_COLS }>(DYN_COLS)
        .iter()
        .all(|x| *x == 0.0)
    {
        let e = taylor_top(&top.fixed_columns::<DYN_COLS>(0).into_owned(), s);
        let mut out = SMatrix::<f64, DYN, NX>::zeros();
        out.fixed_columns_mut::<DYN_COLS>(0).copy_from(&e);
        Some(out)
    } else {
        Some(taylor_top(&top, s))
    }
}

/// `[P Q]` of `exp([A₁₁ A₁₂; 0 0]·2ˢ) = [P Q; 0 I]` from the scaled top rows.
fn taylor_top<const C: usize>(top: &SMatrix<f64, DYN, C>, s: i32) -> SMatrix<f64, DYN, C> {
    let a11 = top.fixed_columns::<DYN>(0).into_owned();
    let mut term = *top;
    let mut sum = *top;
    for k in 2..=12 {
        term = a11 * term / k as f64;
        sum += term;
        // The remaining terms (‖A‖ ≤ 0.5: each at most half the last) are
        // below a tenth of the round-off of exp(A), whose diagonal is ≈ 1.
        if term.amax() <= 1e-17 {
            break;
        }
    }
    // `sum` is exp(A) − [I 0]; square `[P Q; 0 I]` s times: `[P² PQ + Q; 0 I]`.
    for i in 0..DYN {
        sum[(i, i)] += 1.0;
    }
    for _ in 0..s {
        let p = sum.fixed_columns::<DYN>(0).into_owned();
        let mut next = p * sum;
        for c in DYN..C {
            for r in 0..DYN {
                next[(r, c)] += sum[(r, c)];
            }
        }
        sum = next;
    }
    sum
}

/// Columns of the states that enter the dynamics (attitude, velocity, biases):
/// every state before the lever arm.
pub(crate) const DYN_COLS: usize = State::LeverX.index();

/// Rows that the error model can couple (attitude and velocity errors, every
/// state before the gyro bias); the others are constants.
pub(crate) const DYN: usize = State::GyroBiasX.index();

/// The prior 1σ of a state in SI, from the per-group priors.
fn prior_sigma(state: State, p: &StatePrior) -> f64 {
    match state {
        State::PhiE | State::PhiN => p.tilt_deg.to_radians(),
        State::PhiU => p.heading_deg.to_radians(),
        State::VelE | State::VelN | State::VelU => p.velocity_mps,
        State::GyroBiasX | State::GyroBiasY | State::GyroBiasZ => {
            p.gyro_bias_deg_per_h * RADPS_PER_DEG_PER_H
        }
        // One literal rather than `units::MPS2_PER_UG` (= 9.806_65 × 1e-6, which
        // rounds to a different double): the column scales, and with them the
        // local check's singular values, stay bit-identical to the reference results.
        State::AccelBiasX | State::AccelBiasY | State::AccelBiasZ => p.accel_bias_ug * 9.806_65e-6,
        State::LeverX | State::LeverY | State::LeverZ => p.lever_arm_m,
        State::ScaleK => p.scale_factor,
        State::AlphaX | State::AlphaY | State::AlphaZ => p.mounting_arcmin * RAD_PER_ARCMIN,
    }
}

/// The stacked PWCS observability matrix, kept as its triangular factor.
#[derive(Debug, Clone)]
pub(crate) struct PwcsStack {
    d_diag: [f64; NX],
    r_inv_sqrt: Matrix3<f64>,
    dt: f64,
    phi: Mx,
    stack: TriFactor<NX>,
    pieces: usize,
}

impl PwcsStack {
    pub fn new(cfg: &ObserveConfig, dt: f64) -> Self {
        let d = State::ALL.map(|s| prior_sigma(s, &cfg.prior));
        let noise = &cfg.noise;
        Self {
            d_diag: d,
            r_inv_sqrt: Matrix3::from_diagonal(&Vector3::new(
                1.0 / noise.nhc_sigma_mps,
                1.0 / noise.odo_speed_sigma_mps,
                1.0 / noise.nhc_sigma_mps,
            )),
            dt,
            phi: Mx::identity(),
            stack: TriFactor::default(),
            pieces: 0,
        }
    }

    /// Adds the piece of `len` samples that starts with the body attitude
    /// `c_b_n`, smoothed rate `omega_ib_b` and odometer speed `y`, with the
    /// smoothed specific force `f_b_mid` at its middle sample.
    pub fn add_piece(
        &mut self,
        cfg: &ObserveConfig,
        c_b_n: &Dcm<B, N>,
        omega_ib_b: &Vector3<f64>,
        y: f64,
        f_b_mid: &Vector3<f64>,
        len: usize,
    ) {
        let nominal = &cfg.nominal;
        let u = *nominal.mounting.forward_axis_b().as_vector();
        let w_ie_n = earth_rate_n(cfg.position.lat_rad);
        let omega_nb = Vec3::<B>::from_vector(*omega_ib_b) - c_b_n.transpose() * w_ie_n;
        let v_q_b = Vec3::<B>::from_vector(u * (nominal.k * y));
        let v_n = *c_b_n * (v_q_b - omega_nb.cross(&nominal.lever_arm_b));
        let state = NavState {
            c_b_n: *c_b_n,
            v_n,
            pos: cfg.position,
        };
        let f15 = f_matrix(
            &state,
            &Vec3::<B>::from_vector(*f_b_mid),
            DynamicsModel::Full,
        );
        // F scaled by the prior: D⁻¹ F D.
        let mut f_s = Mx::zeros();
        let map = [
            (idx::ATT, State::PhiE.index()),
            (idx::VEL, State::VelE.index()),
            (idx::BG, State::GyroBiasX.index()),
            (idx::BA, State::AccelBiasX.index()),
        ];
        for (rr, ro) in &map {
            for (cr, co) in &map {
                for a in 0..3 {
                    for b in 0..3 {
                        f_s[(ro + a, co + b)] = f15[(rr.start + a, cr.start + b)]
                            * self.d_diag[co + b]
                            / self.d_diag[ro + a];
                    }
                }
            }
        }
        let j = nominal.jacobians(c_b_n, &v_n, &omega_nb);
        let mut h = SMatrix::<f64, 3, NX>::zeros();
        h.fixed_view_mut::<3, 3>(0, State::PhiE.index())
            .copy_from(&j.d_phi_n);
        h.fixed_view_mut::<3, 3>(0, State::VelE.index())
            .copy_from(&j.d_v_n);
        h.fixed_view_mut::<3, 3>(0, State::GyroBiasX.index())
            .copy_from(&j.d_omega_nb_b);
        h.fixed_view_mut::<3, 3>(0, State::LeverX.index())
            .copy_from(&j.d_lever_arm_b);
        h.set_column(State::ScaleK.index(), &j.d_k);
        h.set_column(State::AlphaX.index(), &j.d_alpha_x);
        h.set_column(State::AlphaY.index(), &j.d_alpha_y);
        h.set_column(State::AlphaZ.index(), &j.d_alpha_z);
        // Weight √(samples in the piece), R^{-1/2}, column scaling D.
        let w = (len as f64).sqrt();
        let mut hs = self.r_inv_sqrt * h * w;
        for (c, d) in self.d_diag.iter().enumerate() {
            hs.column_mut(c).scale_mut(*d);
        }
        let block = hs * self.phi;
        for r in 0..3 {
            self.stack.fold_row(core::array::from_fn(|c| block[(r, c)]));
        }
        let a = f_s * (len as f64 * self.dt);
        match expm_top(&a) {
            // exp(A) = [E; 0 I]: only the dynamic rows of Φ change.
            Some(e) => {
                // Rows DYN_COLS.. of Φ are identity rows of constant states; e's
                // columns there are zero whenever the parameters stay out of F.
                let top = e.fixed_columns::<DYN_COLS>(0) * self.phi.fixed_rows::<DYN_COLS>(0)
                    + e.fixed_columns::<{ NX - DYN_COLS }>(DYN_COLS)
                        * self.phi.fixed_rows::<{ NX - DYN_COLS }>(DYN_COLS);
                self.phi.fixed_rows_mut::<DYN>(0).copy_from(&top);
            }
            None => self.phi = expm(&a) * self.phi,
        }
        self.pieces += 1;
    }

    /// Sample interval (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The SVD of the stack and the per-state indices.
    pub fn finish(mut self, start_s: f64, notes: Vec<String>) -> Result<LocalCheck, ObserveError> {
        let r = self.stack.rows_of_r();
        let a = faer::Mat::<f64>::from_fn(NX, NX, |i, j| r[i][j]);
        let svd = a.thin_svd().map_err(|_| ObserveError::Svd {
            what: "PWCS observability",
        })?;
        let s: Vec<f64> = (0..NX).map(|k| svd.S().column_vector()[k]).collect();
        let v = svd.V();
        let posterior_ratio: Vec<f64> = (0..NX)
            .map(|i| {
                (0..NX)
                    .map(|k| v[(i, k)].powi(2) / (s[k] * s[k] + 1.0))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let null_direction: Vec<f64> = (0..NX).map(|i| v[(i, NX - 1)]).collect();
        let null_idx = (0..NX)
            .max_by(|&a, &b| null_direction[a].abs().total_cmp(&null_direction[b].abs()))
            .expect("NX > 0");
        let mut order: Vec<usize> = (0..NX).collect();
        order.sort_by(|&a, &b| posterior_ratio[b].total_cmp(&posterior_ratio[a]));
        Ok(LocalCheck {
            states: State::ALL,
            singular_values: s,
            null_direction,
            null_state: State::ALL[null_idx],
            posterior_ratio,
            ranking_weakest_first: order.iter().map(|&i| State::ALL[i]).collect(),
            pieces: self.pieces,
            start_s,
            notes,
        })
    }
}

/// Samples per PWCS piece.
pub(crate) fn piece_samples(cfg: &ObserveConfig, dt: f64) -> usize {
    ((cfg.pwcs_piece_s / dt).round() as usize).max(1)
}
