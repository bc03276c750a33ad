//! The one-call analysis: sensor data in, [`ObservabilityReport`] out.

#[cfg(test)]
use nalgebra::{Matrix3, Vector3};
#[cfg(test)]
use odoins_attitude::rotation_vector_to_matrix;
use odoins_odometer::OdometerTriple;
use odoins_strapdown::{ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::config::ObserveConfig;
use crate::detect::{Segment, SegmentKind, Thresholds};
use crate::error::ObserveError;
use crate::metrics::{GroupMetric, StateGroup};
#[cfg(test)]
use crate::metrics::{push_projector_rows, push_skew_rows};
use crate::pwcs::LocalCheck;
#[cfg(test)]
use crate::signals::Signals;
use crate::stream::StreamingAnalyser;
use crate::verdict::{Observability, Verdict};

/// Everything the analysis found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservabilityReport {
    /// Detected TYPE1/2/3 segments, in time order.
    pub segments: Vec<Segment>,
    /// The detection thresholds used.
    pub thresholds: Thresholds,
    /// Linear-independence metrics per state group.
    pub metrics: Vec<GroupMetric>,
    /// Per-state verdicts (Theorem 1).
    pub verdicts: Vec<Verdict>,
    /// The four triples `[k αz αx]` no NHC-consistent drive distinguishes,
    /// around the nominal installation (corrected set; see `odoins_odometer`).
    pub indistinguishable_set: [OdometerTriple; 4],
    /// The local PWCS cross-check.
    pub local: LocalCheck,
    /// Where the global verdicts and the local ranking disagree.
    pub disagreements: Vec<String>,
}

impl ObservabilityReport {
    /// The verdict for a state name (`"l_z"`, `"k"`, ...).
    pub fn verdict(&self, state: &str) -> Option<&Verdict> {
        self.verdicts.iter().find(|v| v.state == state)
    }
    /// Segments of one kind.
    pub fn segments_of(&self, kind: SegmentKind) -> impl Iterator<Item = &Segment> {
        self.segments.iter().filter(move |s| s.kind == kind)
    }
    /// The metric of one group.
    pub fn metric(&self, group: StateGroup) -> Option<&GroupMetric> {
        self.metrics.iter().find(|m| m.group == group)
    }
}

fn validate(imu: &[ImuIncrement], odo: &[f64], sig_len_needed: usize) -> Result<(), ObserveError> {
    if imu.len() != odo.len() {
        return Err(ObserveError::LengthMismatch {
            imu: imu.len(),
            odo: odo.len(),
        });
    }
    if imu.len() < sig_len_needed {
        return Err(ObserveError::TooShort {
            samples: imu.len(),
            needed: sig_len_needed,
        });
    }
    // Non-finite samples are the streaming analyser's check.
    Ok(())
}

/// Runs the whole analysis: segment detection, metrics, verdicts and the
/// local cross-check, from sensor data and configuration only. The batch
/// form of [`StreamingAnalyser`]: every sample pushed in order, then finished.
pub fn analyse(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<ObservabilityReport, ObserveError> {
    streamed(imu, odo_speed_mps, dt, cfg)?.finish()
}

/// Only the segment detection (for callers that need no verdicts).
pub fn detect_segments(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<Vec<Segment>, ObserveError> {
    streamed(imu, odo_speed_mps, dt, cfg)?.finish_segments()
}

fn streamed(
    imu: &[ImuIncrement],
    odo_speed_mps: &[f64],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<StreamingAnalyser, ObserveError> {
    let mut a = StreamingAnalyser::new(dt, cfg)?;
    // Whole-record checks first, so that errors keep their precedence.
    let needed = (4.0 * cfg.smoothing_window_s / dt.seconds()).ceil() as usize + 4;
    validate(imu, odo_speed_mps, needed)?;
    for (inc, y) in imu.iter().zip(odo_speed_mps) {
        a.push(inc, *y)?;
    }
    Ok(a)
}

/// The batch reference of the metrics (tests only).
#[cfg(test)]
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
                * ((n.gyro_bias_bound_radps * t_mid).powi(2) + (unmodelled / g).powi(2));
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

/// Global verdicts against the local ranking. Three checks, each reported
/// state by state: (1) a globally unobservable state the local model learns
/// about; (2) a globally weak state in the locally stronger half (or a globally
/// observable one in the locally weakest quarter); (3) within each group with
/// per-axis strengths (`l^b`, `b_a`, `b_g`), a pair ordered one way by the
/// global axis strength and the other way by the local posterior ratio.
pub(crate) fn compare(
    verdicts: &[Verdict],
    metrics: &[GroupMetric],
    local: &LocalCheck,
) -> Vec<String> {
    let mut out = Vec::new();
    let nx = local.state_names.len();
    let idx = |name: &str| local.state_names.iter().position(|s| s == name);
    let rank = |name: &str| local.ranking_weakest_first.iter().position(|s| s == name);
    for v in verdicts {
        let (Some(i), Some(r)) = (idx(&v.state), rank(&v.state)) else {
            continue;
        };
        let ratio = local.posterior_ratio[i];
        match v.observability {
            Observability::Unobservable if ratio < 0.5 => out.push(format!(
                "{}: globally unobservable, but the local model gains information (posterior/prior {ratio:.3})",
                v.state
            )),
            Observability::WeaklyObservable if r >= nx / 2 => out.push(format!(
                "{}: globally weak, but locally in the stronger half (rank {} of {nx} weakest-first, posterior/prior {ratio:.3})",
                v.state,
                r + 1
            )),
            Observability::Observable if r < nx / 4 => out.push(format!(
                "{}: globally observable, but locally among the weakest quarter (rank {} of {nx}, posterior/prior {ratio:.3})",
                v.state,
                r + 1
            )),
            _ => {}
        }
    }
    let groups = [
        (
            StateGroup::LeverArm,
            ["l_x", "l_y", "l_z"],
            "the centripetal ω×(ω×l) and the NHC channels also inform l^b",
        ),
        (
            StateGroup::AccelBias,
            ["b_ax", "b_ay", "b_az"],
            "heading changes also separate horizontal biases from tilt",
        ),
        (
            StateGroup::GyroBias,
            ["b_gx", "b_gy", "b_gz"],
            "heading changes also rotate the body biases against the level channels",
        ),
    ];
    for (g, names, why) in groups {
        let Some(m) = metrics.iter().find(|m| m.group == g) else {
            continue;
        };
        for a in 0..3 {
            for b in (a + 1)..3 {
                let (Some(ia), Some(ib)) = (idx(names[a]), idx(names[b])) else {
                    continue;
                };
                let global_a_weaker = m.axis_strength[a] < m.axis_strength[b];
                let local_a_weaker = local.posterior_ratio[ia] > local.posterior_ratio[ib];
                if global_a_weaker != local_a_weaker {
                    let (w, st) = if global_a_weaker { (a, b) } else { (b, a) };
                    out.push(format!(
                        "{} vs {}: the global metric calls {} the weaker (strength {:.3e} vs {:.3e}), the local model {} (posterior/prior {:.3e} vs {:.3e}); Theorem 1 is only sufficient (remark 1): {why}",
                        names[a], names[b], names[w], m.axis_strength[w], m.axis_strength[st], names[st],
                        local.posterior_ratio[if w == a { ia } else { ib }],
                        local.posterior_ratio[if w == a { ib } else { ia }],
                    ));
                }
            }
        }
    }
    out
}
