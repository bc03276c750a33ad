//! Cross-check by the classical local method: the stacked observability
//! matrix of the linearised error model along the drive, piece-wise constant
//! (PWCS, Goshen-Meskin & Bar-Itzhack 1992), and its SVD.
//!
//! # Model
//! 19 error states, [`STATE_NAMES`]: `φ` (n), `δv^n`, `b_g`, `b_a` from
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
#[cfg(test)]
use odoins_attitude::rotation_vector_to_matrix;
use odoins_attitude::{Dcm, Vec3};
#[cfg(test)]
use odoins_strapdown::ImuIncrement;
use odoins_strapdown::NavState;
use odoins_strapdown::earth::{WGS84_OMEGA_IE_RADPS, earth_rate_n};
use odoins_strapdown::error_model::{f_matrix, idx};
use odoins_strapdown::mechanization::DynamicsModel;
use serde::{Deserialize, Serialize};

use crate::config::ObserveConfig;
#[cfg(test)]
use crate::detect::{Segment, SegmentKind};
use crate::error::ObserveError;
#[cfg(test)]
use crate::signals::Signals;
use crate::tri::TriFactor;

/// Number of states of the local model.
pub const NX: usize = 19;
/// State names, in the order of the local model's columns.
pub const STATE_NAMES: [&str; NX] = [
    "phi_e", "phi_n", "phi_u", "v_e", "v_n", "v_u", "b_gx", "b_gy", "b_gz", "b_ax", "b_ay", "b_az",
    "l_x", "l_y", "l_z", "k", "alpha_x", "alpha_y", "alpha_z",
];

type Mx = SMatrix<f64, NX, NX>;

/// Result of the local cross-check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalCheck {
    /// [`STATE_NAMES`].
    pub state_names: Vec<String>,
    /// Singular values of the scaled stacked observability matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// Right singular vector of the smallest singular value.
    pub null_direction: Vec<f64>,
    /// The state with the largest component in `null_direction`.
    pub null_state: String,
    /// `√(P⁺_ii / P⁰_ii)` per state (1: no information from the drive).
    pub posterior_ratio: Vec<f64>,
    /// State names from weakest to strongest.
    pub ranking_weakest_first: Vec<String>,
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

/// Columns of the states that enter the dynamics (attitude, velocity, biases).
pub(crate) const DYN_COLS: usize = 12;

/// Rows that the error model can couple (attitude and velocity errors); the
/// others are constants.
pub(crate) const DYN: usize = 6;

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
        let p = &cfg.prior;
        let mut d = [0.0; NX];
        let tilt = p.tilt_deg.to_radians();
        let scale: [(core::ops::Range<usize>, f64); 8] = [
            (0..2, tilt),
            (2..3, p.heading_deg.to_radians()),
            (3..6, p.velocity_mps),
            (6..9, p.gyro_bias_deg_per_h.to_radians() / 3600.0),
            (9..12, p.accel_bias_ug * 9.806_65e-6),
            (12..15, p.lever_arm_m),
            (15..16, p.scale_factor),
            (16..19, p.mounting_arcmin.to_radians() / 60.0),
        ];
        for (r, s) in scale {
            for i in r {
                d[i] = s;
            }
        }
        let noise = &cfg.noise;
        Self {
            d_diag: d,
            r_inv_sqrt: Matrix3::from_diagonal(&Vector3::new(
                1.0 / noise.nhc_noise_mps,
                1.0 / noise.odo_speed_noise_mps,
                1.0 / noise.nhc_noise_mps,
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
        let map = [(idx::ATT, 0), (idx::VEL, 3), (idx::BG, 6), (idx::BA, 9)];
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
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(&j.d_phi_n);
        h.fixed_view_mut::<3, 3>(0, 3).copy_from(&j.d_v_n);
        h.fixed_view_mut::<3, 3>(0, 6).copy_from(&j.d_omega_nb_b);
        h.fixed_view_mut::<3, 3>(0, 12).copy_from(&j.d_lever_arm_b);
        h.set_column(15, &j.d_k);
        h.set_column(16, &j.d_alpha_x);
        h.set_column(17, &j.d_alpha_y);
        h.set_column(18, &j.d_alpha_z);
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
            state_names: STATE_NAMES.iter().map(|s| (*s).to_owned()).collect(),
            singular_values: s,
            null_direction,
            null_state: STATE_NAMES[null_idx].to_owned(),
            posterior_ratio,
            ranking_weakest_first: order.iter().map(|&i| STATE_NAMES[i].to_owned()).collect(),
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

/// The batch reference of the PWCS stacking (tests only).
#[cfg(test)]
pub(crate) fn local_check(
    imu: &[ImuIncrement],
    sig: &Signals,
    segments: &[Segment],
    cfg: &ObserveConfig,
) -> Result<LocalCheck, ObserveError> {
    let mut notes = Vec::new();
    let dt = sig.dt;
    // Prefer a steady segment: during an acceleration f^b is not the gravity reaction.
    let first = segments
        .iter()
        .find(|s| s.kind == SegmentKind::Type2)
        .or_else(|| segments.iter().find(|s| s.kind == SegmentKind::Type1))
        .copied();
    let Some(first) = first else {
        return Err(ObserveError::NoConstantAttitudeSegment { samples: imu.len() });
    };
    let mut c_b_n = coarse_attitude(
        &Vector3::from(first.mean_specific_force_b_mps2),
        &Vector3::from(first.mean_angular_rate_b_radps),
        (first.start_s, first.end_s),
        cfg.position.lat_rad,
        &mut notes,
    );
    let w_ie_n = earth_rate_n(cfg.position.lat_rad);
    let earth_step = rotation_vector_to_matrix(&(-w_ie_n.into_vector() * dt));
    let piece = piece_samples(cfg, dt);
    let mut stack = PwcsStack::new(cfg, dt);
    let start = first.first_sample;
    let mut i = start;
    while i < imu.len() {
        let end = (i + piece).min(imu.len());
        stack.add_piece(
            cfg,
            &c_b_n,
            &sig.omega[i],
            sig.y[i],
            &sig.f[(i + end) / 2],
            end - i,
        );
        // Dead-reckon the attitude over the piece.
        for inc in &imu[i..end] {
            let m = earth_step
                * c_b_n.as_matrix()
                * rotation_vector_to_matrix(inc.dtheta_b.as_vector());
            c_b_n = Dcm::from_matrix_unchecked(m);
        }
        c_b_n = c_b_n.orthonormalized();
        i = end;
    }
    stack.finish(start as f64 * dt, notes)
}
