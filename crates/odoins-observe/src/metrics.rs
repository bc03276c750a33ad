//! Linear-independence metrics of remark 3, by SVD (faer) of the stacked
//! vectors each step of the proof of Theorem 1 relies on.
//!
//! | group | equation | rows stacked | per-row weight |
//! | --- | --- | --- | --- |
//! | `k, αx, αz` | (22)–(23) | `ḟ^b` at TYPE1 samples | `√dt` |
//! | `C_n^b(0)` | (29) | `C_{b(t)}^{b(0)} α̂` (gravity direction in the frozen body frame) per constant-attitude segment | `√duration` |
//! | `l^b` | (30) | `[ω̇_ib^b×]` at TYPE3 samples | `√dt` |
//! | `b_a` | (25) | `α` per constant-attitude segment | `√duration` |
//! | `b_g` | (10) via the level channels | `I − α̂ α̂ᵀ` per constant-attitude segment | `√duration` |
//!
//! For `l^b`, remark 3 names `ω̇_nb^b + (ω_ib^b + ω_ie^b) × ω_nb^b`; during a
//! manoeuvre `ω_nb^b = ω_ib^b − ω_ie^b − b_g`, so that term equals
//! `ω̇_ib^b + ω_ie^b × ω_ib^b` up to `O(ω_ie²)`: the cross term is below
//! `7.3e-5·‖ω‖` rad/s², three orders under the angular accelerations of a road
//! manoeuvre, and eq. (30) itself uses `ω̇_ib^b`. We stack `ω̇_ib^b`.
//!
//! The `b_g` row: a gyro bias drives the attitude error at `−C_b^n b_g`; only
//! its horizontal part tilts the platform, which the accelerometers see against
//! gravity. The body-frame directions of `b_g` that reach the level channels
//! are those orthogonal to the body-frame up vector `α̂`; the vertical part
//! (heading drift) is seen only through the weak heading channel.
//!
//! **Noise floor** of each group: `n_sigma` times the singular value that the
//! white sensor noise of the rows alone would produce (documented per group in
//! the code). **Axis strength** of state `i`: `1/√((V (S² + ε²)⁻¹ Vᵀ)_ii)` with
//! `ε` = floor / `n_sigma` — the singular value "seen" by that state once
//! correlations with the others are accounted for.

use faer::Mat;
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::error::ObserveError;

/// The state groups of Theorem 1's proof.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateGroup {
    /// `k, αx, αz` from `ḟ^b` (eqs. 22–23).
    ScaleAndMounting,
    /// `C_n^b(0)` from the inertial gravity directions (eq. 29).
    InitialAttitude,
    /// `l^b` from angular accelerations (eq. 30, remark 3).
    LeverArm,
    /// `b_a` from the `α` vectors (eq. 25).
    AccelBias,
    /// `b_g` through the level channels (eq. 10).
    GyroBias,
}

/// The metric of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupMetric {
    /// Which group.
    pub group: StateGroup,
    /// The paper's equation the rows come from.
    pub equation: String,
    /// Number of stacked row vectors (or row blocks).
    pub vectors: usize,
    /// Singular values, non-increasing.
    pub singular_values: Vec<f64>,
    /// `σ_max / σ_min` (infinite when `σ_min = 0`).
    pub condition_number: f64,
    /// Noise floor (same unit as the singular values).
    pub noise_floor: f64,
    /// Strength of each body axis `x, y, z` (see the module documentation).
    pub axis_strength: [f64; 3],
    /// Right singular vectors (columns of `V`), in the order of `singular_values`.
    pub directions: Vec<[f64; 3]>,
}

impl GroupMetric {
    /// Builds the metric from stacked 3-column rows.
    pub(crate) fn from_rows(
        group: StateGroup,
        equation: &str,
        vectors: usize,
        rows: &[[f64; 3]],
        noise_floor: f64,
        n_sigma: f64,
    ) -> Result<Self, ObserveError> {
        let (s, v) = svd3(rows)?;
        let eps = noise_floor / n_sigma;
        let mut axis_strength = [0.0; 3];
        for (i, a) in axis_strength.iter_mut().enumerate() {
            let inv: f64 = (0..3)
                .map(|k| v[(i, k)].powi(2) / (s[k].powi(2) + eps * eps))
                .sum();
            *a = if inv > 0.0 && inv.is_finite() {
                1.0 / inv.sqrt()
            } else {
                0.0
            };
        }
        Ok(Self {
            group,
            equation: equation.to_owned(),
            vectors,
            condition_number: if s[2] > 0.0 {
                s[0] / s[2]
            } else {
                f64::INFINITY
            },
            singular_values: s.to_vec(),
            noise_floor,
            axis_strength,
            directions: (0..3).map(|k| [v[(0, k)], v[(1, k)], v[(2, k)]]).collect(),
        })
    }
}

/// SVD of an `m × 3` stack with faer: singular values (non-increasing, padded
/// with zeros when `m < 3`) and `V`.
pub(crate) fn svd3(rows: &[[f64; 3]]) -> Result<([f64; 3], Matrix3<f64>), ObserveError> {
    if rows.is_empty() {
        return Ok(([0.0; 3], Matrix3::identity()));
    }
    // Pad to at least 3 rows so that the thin SVD always returns a 3×3 V.
    let m = rows.len().max(3);
    let a = Mat::<f64>::from_fn(m, 3, |i, j| rows.get(i).map_or(0.0, |r| r[j]));
    let svd = a
        .thin_svd()
        .map_err(|_| ObserveError::Svd { what: "metric" })?;
    let s_diag = svd.S().column_vector();
    let v = svd.V();
    let mut s = [0.0; 3];
    let mut vm = Matrix3::zeros();
    for k in 0..3 {
        s[k] = s_diag[k];
        for i in 0..3 {
            vm[(i, k)] = v[(i, k)];
        }
    }
    Ok((s, vm))
}
