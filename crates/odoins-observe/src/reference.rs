//! The batch reference of the streaming analyser (tests only): the
//! straightforward definitions over the whole record — moving averages,
//! masks and runs, stacked rows and their SVDs, the PWCS stack along a
//! dead-reckoned attitude — that the stream must reproduce.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::{Dcm, rotation_vector_to_matrix, skew};
use odoins_strapdown::earth::earth_rate_n;
use odoins_strapdown::{ImuIncrement, SampleInterval};

use crate::config::ObserveConfig;
use crate::detect::{NUMERICAL_JERK_FLOOR_MPS3, Segment, SegmentKind, Thresholds};
use crate::error::ObserveError;
use crate::metrics::{GroupMetric, StateGroup};
use crate::pwcs::{LocalCheck, PwcsStack, coarse_attitude, piece_samples};
use crate::signals::Window;

/// Smoothed per-sample signals: the batch reference of the streaming
/// analyser's (tests only). Sample `i` covers `[i·dt, (i+1)·dt]`.
#[derive(Debug, Clone)]
pub(crate) struct Signals {
    pub dt: f64,
    /// Half window (samples).
    pub half: usize,
    /// Moving average of `ω_ib^b` (rad/s).
    pub omega: Vec<Vector3<f64>>,
    /// Moving average of `f^b` (m/s²).
    pub f: Vec<Vector3<f64>>,
    /// Rate of change of the smoothed `f^b` (m/s³).
    pub f_dot: Vec<Vector3<f64>>,
    /// Rate of change of the smoothed `ω_ib^b` (rad/s²).
    pub omega_dot: Vec<Vector3<f64>>,
    /// Moving average of the odometer speed (m/s).
    pub y: Vec<f64>,
    /// Rate of change of the smoothed odometer speed (m/s²).
    pub y_dot: Vec<f64>,
}

/// Centred moving average of `x` over `2·half + 1` samples (shrunk at the ends).
fn moving_average<T>(x: &[T], half: usize) -> Vec<T>
where
    T: Copy
        + core::ops::Add<Output = T>
        + core::ops::Sub<Output = T>
        + core::ops::Mul<f64, Output = T>,
    T: Default,
{
    let n = x.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(T::default());
    let mut acc = T::default();
    for v in x {
        acc = acc + *v;
        prefix.push(acc);
    }
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half + 1).min(n);
            (prefix[b] - prefix[a]) * (1.0 / (b - a) as f64)
        })
        .collect()
}

/// Centred difference over the two adjacent half-windows: `(x̄[i+h] − x̄[i−h]) / (2h·dt)`.
fn rate_of_change<T>(x: &[T], half: usize, dt: f64) -> Vec<T>
where
    T: Copy + core::ops::Sub<Output = T> + core::ops::Mul<f64, Output = T>,
{
    let n = x.len();
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half).min(n - 1);
            let span = (b - a).max(1) as f64 * dt;
            (x[b] - x[a]) * (1.0 / span)
        })
        .collect()
}

impl Signals {
    pub fn new(
        imu: &[ImuIncrement],
        odo_speed_mps: &[f64],
        dt: SampleInterval,
        window_s: f64,
    ) -> Self {
        let dt = dt.seconds();
        let half = ((window_s / dt / 2.0).round() as usize).max(1);
        let omega_raw: Vec<Vector3<f64>> =
            imu.iter().map(|s| *s.dtheta_b.as_vector() / dt).collect();
        let f_raw: Vec<Vector3<f64>> = imu.iter().map(|s| *s.dv_b.as_vector() / dt).collect();
        let omega = moving_average(&omega_raw, half);
        let f = moving_average(&f_raw, half);
        let y = moving_average(odo_speed_mps, half);
        Self {
            dt,
            half,
            f_dot: rate_of_change(&f, half, dt),
            omega_dot: rate_of_change(&omega, half, dt),
            y_dot: rate_of_change(&y, half, dt),
            omega,
            f,
            y,
        }
    }

    pub fn len(&self) -> usize {
        self.omega.len()
    }

    fn window(&self) -> Window {
        Window {
            dt: self.dt,
            half: self.half,
        }
    }

    pub fn window_s(&self) -> f64 {
        self.window().window_s()
    }

    pub fn sigma_mean(&self, density: f64) -> f64 {
        self.window().sigma_mean(density)
    }

    pub fn sigma_rate(&self, density: f64) -> f64 {
        self.window().sigma_rate(density)
    }
}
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

pub(crate) fn thresholds(sig: &Signals, cfg: &ObserveConfig) -> Thresholds {
    let n = &cfg.noise;
    Thresholds {
        rotation_radps: crate::detect::rotation_floor_radps(
            n.gyro_bias_sigma_radps,
            cfg.n_sigma,
            sig.sigma_mean(n.gyro_arw_rad_per_sqrt_s),
        ),
        jerk_mps3: cfg.n_sigma * sig.sigma_rate(n.accel_vrw_mps_per_sqrt_s),
        window_s: sig.window_s(),
    }
}

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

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
/// Appends the three rows of `w·[v×]`.
pub(crate) fn push_skew_rows(rows: &mut Vec<[f64; 3]>, v: &Vector3<f64>, w: f64) {
    let s = skew(v) * w;
    for r in 0..3 {
        rows.push([s[(r, 0)], s[(r, 1)], s[(r, 2)]]);
    }
}

/// Appends the three rows of `w·(I − û ûᵀ)`.
pub(crate) fn push_projector_rows(rows: &mut Vec<[f64; 3]>, u: &Vector3<f64>, w: f64) {
    let p = (Matrix3::identity() - u * u.transpose()) * w;
    for r in 0..3 {
        rows.push([p[(r, 0)], p[(r, 1)], p[(r, 2)]]);
    }
}
/// The batch reference of the metrics (tests only).
pub(crate) fn compute_metrics(
    imu: &[ImuIncrement],
    sig: &Signals,
    segments: &[Segment],
    cfg: &ObserveConfig,
) -> Result<Vec<GroupMetric>, ObserveError> {
    let n = &cfg.noise;
    let ns = cfg.n_sigma;
    let dt = sig.dt;
    let g = odoins_strapdown::earth::normal_gravity_mps2(&cfg.position);

    // C_{b(t)}^{b(0)} at the middle of each constant-attitude segment (eq. 27).
    let steady: Vec<&Segment> = segments
        .iter()
        .filter(|s| s.kind != SegmentKind::Type3)
        .collect();
    let mids: Vec<usize> = steady
        .iter()
        .map(|s| (s.first_sample + s.end_sample) / 2)
        .collect();
    let mut c_b_b0 = Vec::with_capacity(mids.len());
    let mut c = Matrix3::identity();
    let mut next = 0;
    for (i, inc) in imu.iter().enumerate() {
        while next < mids.len() && mids[next] == i {
            c_b_b0.push(c);
            next += 1;
        }
        c *= rotation_vector_to_matrix(inc.dtheta_b.as_vector());
    }
    while c_b_b0.len() < mids.len() {
        c_b_b0.push(c);
    }

    // k, αx, αz: ḟ^b over TYPE1 samples; white-noise floor n·σ(ḟ)·√T.
    let mut rows = Vec::new();
    let mut t1 = 0.0;
    for s in segments.iter().filter(|s| s.kind == SegmentKind::Type1) {
        for j in &sig.f_dot[s.first_sample..s.end_sample] {
            let r = j * dt.sqrt();
            rows.push([r.x, r.y, r.z]);
        }
        t1 += s.duration_s();
    }
    let n1 = segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Type1)
        .count();
    let floor = ns * sig.sigma_rate(n.accel_vrw_mps_per_sqrt_s) * t1.sqrt();
    let sm = GroupMetric::from_rows(
        StateGroup::ScaleAndMounting,
        "(22)-(23)",
        n1,
        &rows,
        floor,
        ns,
    )?;

    // C_n^b(0): gravity direction in b(0) per steady segment. Direction noise per
    // row: VRW/(g√T) from the accelerometers and b_g,max·t from the gyro integration.
    let mut rows_att = Vec::new();
    let mut rows_ba = Vec::new();
    let mut rows_bg = Vec::new();
    let (mut var_att, mut var_ba, mut var_bg) = (0.0, 0.0, 0.0);
    for (s, c) in steady.iter().zip(&c_b_b0) {
        let Some(alpha) = s.alpha_b_mps2.map(Vector3::from) else {
            continue;
        };
        let w = s.duration_s().sqrt();
        let t_mid = 0.5 * (s.start_s + s.end_s);
        if let Some(u) = alpha.try_normalize(1e-9) {
            let r = c * u * w;
            rows_att.push([r.x, r.y, r.z]);
            push_projector_rows(&mut rows_bg, &u, w);
        }
        let r = alpha * w;
        rows_ba.push([r.x, r.y, r.z]);
        // Forces the simplified model (eqs. 10–11) neglects: Coriolis and
        // transport, ≤ 2.1·ω_ie·|v| for land speeds (1e-3 m/s² at 10 m/s, the
        // size of a 100 µg bias, so it must count as noise here).
        let v = sig.y[s.first_sample..s.end_sample]
            .iter()
            .map(|y| y.abs())
            .fold(0.0, f64::max);
        let unmodelled =
            2.1 * odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS * v * cfg.nominal.k.abs();
        var_att += (n.accel_vrw_mps_per_sqrt_s / g).powi(2)
            + s.duration_s()
                * ((n.gyro_bias_sigma_radps * t_mid).powi(2) + (unmodelled / g).powi(2));
        var_ba += n.accel_vrw_mps_per_sqrt_s.powi(2) + s.duration_s() * unmodelled.powi(2);
        var_bg +=
            (n.accel_vrw_mps_per_sqrt_s / g).powi(2) + s.duration_s() * (unmodelled / g).powi(2);
    }
    let ia = GroupMetric::from_rows(
        StateGroup::InitialAttitude,
        "(29)",
        rows_att.len(),
        &rows_att,
        ns * var_att.sqrt(),
        ns,
    )?;
    let ab = GroupMetric::from_rows(
        StateGroup::AccelBias,
        "(25)",
        rows_ba.len(),
        &rows_ba,
        ns * var_ba.sqrt(),
        ns,
    )?;
    let gb_floor = ns * var_bg.sqrt();
    let gb = GroupMetric::from_rows(
        StateGroup::GyroBias,
        "(10)",
        rows_ba.len(),
        &rows_bg,
        gb_floor,
        ns,
    )?;

    // l^b: [ω̇×] over TYPE3 samples; floor n·σ(ω̇)·√(2·T3) (two rows of each skew block see each component).
    let mut rows_l = Vec::new();
    let mut t3 = 0.0;
    let mut n3 = 0;
    for s in segments.iter().filter(|s| s.kind == SegmentKind::Type3) {
        for wd in &sig.omega_dot[s.first_sample..s.end_sample] {
            push_skew_rows(&mut rows_l, wd, dt.sqrt());
        }
        t3 += s.duration_s();
        n3 += 1;
    }
    let floor = ns * sig.sigma_rate(n.gyro_arw_rad_per_sqrt_s) * (2.0 * t3).sqrt();
    let la = GroupMetric::from_rows(StateGroup::LeverArm, "(30)", n3, &rows_l, floor, ns)?;
    Ok(vec![sm, ia, la, ab, gb])
}

/// The batch reference of the PWCS stacking (tests only).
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
