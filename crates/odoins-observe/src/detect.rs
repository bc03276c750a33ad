//! TYPE1/2/3 segment detection from sensor data only (Theorem 1's conditions).
//!
//! # Rule
//! With `x̄` a centred moving average over `W` = [`ObserveConfig::smoothing_window_s`](crate::ObserveConfig::smoothing_window_s)
//! and `σ(·)` the standard deviation that white sensor noise alone gives it:
//!
//! - **rotating** (`ω_nb^b ≠ 0`): `‖ω̄_ib^b‖ > ω_ie + |ȳ|·1.05/(R cos L) + b_g,max + n·σ(ω̄)`.
//!   The gyro senses `ω_ie^b + ω_en^b + ω_nb^b + b_g` with `‖ω_en‖ ≤ v/(R cos L)` (the
//!   transport rate; 1.05 covers the scale factor and the ellipsoid), so a rate
//!   above that floor can only be an attitude change; `σ(ω̄) = ARW/√W`.
//! - **jerk** (`ḟ^b ≠ 0`): `‖ḟ̄^b‖ > n·σ(ḟ̄) + g·|ȳ|·1.05/(R cos L) + 2.1·ω_ie·|ẏ|`,
//!   `ḟ̄` the difference of adjacent averages, `σ(ḟ̄) = √2·VRW/√W / W`; the
//!   deterministic terms are the transport rate turning gravity in the body
//!   frame and the Coriolis force changing with speed, plus
//!   [`NUMERICAL_JERK_FLOOR_MPS3`] (they matter only for noise-free data).
//! - Samples within one window of a rotating sample are neither rotating nor
//!   steady (the averages straddle the edge).
//!
//! Segments: runs of rotating samples are **TYPE3**; runs of non-rotating
//! samples with jerk (gaps < [`ObserveConfig::merge_gap_s`](crate::ObserveConfig::merge_gap_s) bridged, because
//! the jerk of a smooth speed change passes through zero at peak
//! acceleration) are **TYPE1**; the remaining non-rotating runs of at least
//! [`ObserveConfig::min_steady_s`](crate::ObserveConfig::min_steady_s) are **TYPE2** candidates — constant-attitude
//! segments each contributing one `α = k C_m^b ẏ − f^b` vector; Theorem 1's
//! TYPE2 condition (two non-collinear `α`) is a property of a *pair* and is
//! judged by the metrics ([`crate::metrics`]).
//!
//! Excitation: TYPE3 the peak `‖ω̄‖` (rad/s), TYPE1 the peak `‖ḟ̄‖` (m/s³),
//! TYPE2 the angle (rad) between the segment's `α` and the duration-weighted
//! mean `α` of all TYPE2 segments (the tilt difference that TYPE2
//! pairs need).

#[cfg(test)]
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

#[cfg(test)]
use crate::config::ObserveConfig;
#[cfg(test)]
use crate::signals::Signals;

/// Jerk below this is float round-off of `Δv/dt` differences, not motion
/// (m/s³): far below a vehicle's jerk (≳ 1e-2) and below the noise term of any
/// real accelerometer (≈ 1e-4 for 1 µg/√Hz); it only matters for noise-free data.
pub const NUMERICAL_JERK_FLOOR_MPS3: f64 = 1e-8;

/// Which of Theorem 1's trajectory types a segment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// Constant attitude with changing specific force (`ω_nb^b = 0`, `ḟ^b ≠ 0`):
    /// acceleration or deceleration. Supplies `k, αx, αz` (eqs. 22–23).
    Type1,
    /// Constant attitude, steady specific force: one `α` vector for the TYPE2
    /// condition (eq. 25) and the gravity direction for eq. (29).
    Type2,
    /// Attitude manoeuvre (`ω_nb^b ≠ 0`): angular accelerations for `l^b` (eq. 30).
    Type3,
}

/// One detected segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Trajectory type.
    pub kind: SegmentKind,
    /// Start (s, from the start of the first IMU interval).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
    /// Excitation magnitude; unit by kind (see the module documentation).
    pub excitation: f64,
    /// Mean `f^b` over the segment (m/s²).
    pub mean_specific_force_b_mps2: [f64; 3],
    /// Mean `ω_ib^b` over the segment (rad/s).
    pub mean_angular_rate_b_radps: [f64; 3],
    /// Mean `α = k C_m^b ẏ − f^b` (nominal `k`, `C_m^b`), constant-attitude
    /// segments only (m/s²).
    pub alpha_b_mps2: Option<[f64; 3]>,
    /// First sample index.
    pub first_sample: usize,
    /// One past the last sample index.
    pub end_sample: usize,
}

impl Segment {
    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// The per-sample thresholds actually used, for the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Rotation threshold on `‖ω̄_ib^b‖` at standstill (rad/s); the transport
    /// rate bound `|ȳ|·1.05/(R cos L)` is added per sample.
    pub rotation_radps: f64,
    /// Jerk threshold on `‖ḟ̄^b‖` from noise (m/s³); the deterministic floor
    /// (module documentation) is added per sample.
    pub jerk_mps3: f64,
    /// Averaging time actually used (s).
    pub window_s: f64,
}

#[cfg(test)]
fn runs(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &m) in mask.iter().enumerate() {
        match (m, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, mask.len()));
    }
    out
}

#[cfg(test)]
fn bridge(runs: Vec<(usize, usize)>, max_gap: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
    for r in runs {
        match out.last_mut() {
            Some(last) if r.0 - last.1 <= max_gap => last.1 = r.1,
            _ => out.push(r),
        }
    }
    out
}

#[cfg(test)]
pub(crate) fn thresholds(sig: &Signals, cfg: &ObserveConfig) -> Thresholds {
    let n = &cfg.noise;
    Thresholds {
        rotation_radps: odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS
            + n.gyro_bias_bound_radps
            + cfg.n_sigma * sig.sigma_mean(n.gyro_arw_rad_per_sqrt_s),
        jerk_mps3: cfg.n_sigma * sig.sigma_rate(n.accel_vrw_mps_per_sqrt_s),
        window_s: sig.window_s(),
    }
}

#[cfg(test)]
fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

#[cfg(test)]
pub(crate) fn detect(sig: &Signals, cfg: &ObserveConfig, th: &Thresholds) -> Vec<Segment> {
    let n = sig.len();
    let dt = sig.dt;
    let g = odoins_strapdown::earth::normal_gravity_mps2(&cfg.position);
    let transport = 1.05
        / (odoins_strapdown::earth::WGS84_A_M * (1.0 - odoins_strapdown::earth::WGS84_F))
        / cfg.position.lat_rad.cos();
    let rot: Vec<bool> = sig
        .omega
        .iter()
        .zip(&sig.y)
        .map(|(w, y)| w.norm() > th.rotation_radps + y.abs() * transport)
        .collect();
    // Dilate the rotation mask by one full window: averages there straddle an edge.
    let guard = 2 * sig.half + 1;
    let mut near_rot = vec![false; n];
    for (a, b) in runs(&rot) {
        for v in near_rot
            .iter_mut()
            .take((b + guard).min(n))
            .skip(a.saturating_sub(guard))
        {
            *v = true;
        }
    }
    let jerk: Vec<bool> = (0..n)
        .map(|i| {
            // Deterministic floor: the transport rate turns gravity in the body
            // frame (g·v/(R cos L)) and the Coriolis force changes with speed
            // (2ω_ie·|ẏ|), both without any manoeuvre.
            let floor = NUMERICAL_JERK_FLOOR_MPS3
                + g * sig.y[i].abs() * transport
                + 2.1 * odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * sig.y_dot[i].abs();
            !near_rot[i] && sig.f_dot[i].norm() > th.jerk_mps3 + floor
        })
        .collect();
    let gap = (cfg.merge_gap_s / dt).round() as usize;
    let type3 = bridge(runs(&rot), gap);
    let type1: Vec<(usize, usize)> = bridge(runs(&jerk), gap)
        .into_iter()
        .filter(|&(a, b)| (b - a) > 2 * sig.half)
        .collect();
    let mut in_type1 = vec![false; n];
    for &(a, b) in &type1 {
        for v in &mut in_type1[a..b] {
            *v = true;
        }
    }
    let steady: Vec<bool> = (0..n).map(|i| !near_rot[i] && !in_type1[i]).collect();
    let min_steady = (cfg.min_steady_s / dt).round() as usize;
    let type2: Vec<(usize, usize)> = runs(&steady)
        .into_iter()
        .filter(|&(a, b)| b - a >= min_steady.max(1))
        .collect();

    let u = *cfg.nominal.mounting.forward_axis_b().as_vector() * cfg.nominal.k;
    let make = |kind: SegmentKind, (a, b): (usize, usize)| {
        let f = mean(&sig.f[a..b]);
        let w = mean(&sig.omega[a..b]);
        let (excitation, alpha) = match kind {
            SegmentKind::Type3 => (
                sig.omega[a..b].iter().map(|w| w.norm()).fold(0.0, f64::max),
                None,
            ),
            SegmentKind::Type1 | SegmentKind::Type2 => {
                let y_dot = sig.y_dot[a..b].iter().sum::<f64>() / (b - a) as f64;
                let alpha = u * y_dot - f;
                let exc = if kind == SegmentKind::Type1 {
                    sig.f_dot[a..b].iter().map(|j| j.norm()).fold(0.0, f64::max)
                } else {
                    0.0 // filled in below, once all α are known
                };
                (exc, Some(alpha))
            }
        };
        Segment {
            kind,
            start_s: a as f64 * dt,
            end_s: b as f64 * dt,
            excitation,
            mean_specific_force_b_mps2: [f.x, f.y, f.z],
            mean_angular_rate_b_radps: [w.x, w.y, w.z],
            alpha_b_mps2: alpha.map(|a| [a.x, a.y, a.z]),
            first_sample: a,
            end_sample: b,
        }
    };
    let mut segs: Vec<Segment> = type1
        .iter()
        .map(|&r| make(SegmentKind::Type1, r))
        .chain(type2.iter().map(|&r| make(SegmentKind::Type2, r)))
        .chain(type3.iter().map(|&r| make(SegmentKind::Type3, r)))
        .collect();
    segs.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    // TYPE2 excitation: tilt of each α against the weighted mean α.
    let mut alpha_mean = Vector3::zeros();
    for s in segs.iter().filter(|s| s.kind == SegmentKind::Type2) {
        if let Some(a) = s.alpha_b_mps2 {
            alpha_mean += Vector3::from(a) * s.duration_s();
        }
    }
    if let Some(dir) = alpha_mean.try_normalize(1e-12) {
        for s in segs.iter_mut().filter(|s| s.kind == SegmentKind::Type2) {
            if let Some(a) = s
                .alpha_b_mps2
                .and_then(|a| Vector3::from(a).try_normalize(1e-12))
            {
                s.excitation = a.cross(&dir).norm().atan2(a.dot(&dir));
            }
        }
    }
    segs
}
