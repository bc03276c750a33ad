//! Per-state verdicts following Theorem 1, with the reason and the manoeuvre
//! that would supply what is missing, and their comparison with the local
//! cross-check.

use odoins_odometer::State;
use serde::{Deserialize, Serialize};

use crate::config::ObserveConfig;
use crate::detect::{Segment, SegmentKind};
use crate::metrics::{GroupMetric, StateGroup};
use crate::pwcs::LocalCheck;

/// How observable a state is on this drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observability {
    /// Uniquely determined (Theorem 1, item 1), with a metric well above the noise floor.
    Observable,
    /// Determined, but its metric is below `weak_ratio` of its group's best.
    WeaklyObservable,
    /// Determined up to the indistinguishable set of `[k αz αx]` (item 2).
    ObservableUpToIndistinguishableSet,
    /// Not determined by this drive (missing condition, or below the noise floor).
    Unobservable,
}

impl Observability {
    /// True for every verdict except [`Observability::Unobservable`].
    pub fn is_observable(&self) -> bool {
        !matches!(self, Self::Unobservable)
    }
}

/// The verdict for one state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// The state; serialised by its name (`"phi_e"`, `"l_z"`, `"b_gz"`, `"k"`, ...).
    pub state: State,
    /// The verdict.
    pub observability: Observability,
    /// Which condition holds or is missing, with the metric.
    pub reason: String,
    /// The manoeuvre that would supply what is missing, if anything.
    pub remedy: Option<String>,
}

fn v(state: State, o: Observability, reason: String, remedy: Option<&str>) -> Verdict {
    Verdict {
        state,
        observability: o,
        reason,
        remedy: remedy.map(str::to_owned),
    }
}

fn axis_verdict(m: &GroupMetric, axis: usize, weak_ratio: f64) -> (Observability, f64) {
    let best = m.axis_strength.iter().copied().fold(0.0, f64::max);
    let s = m.axis_strength[axis];
    let o = if s <= m.noise_floor {
        Observability::Unobservable
    } else if s < weak_ratio * best {
        Observability::WeaklyObservable
    } else {
        Observability::Observable
    };
    (o, s)
}

pub(crate) fn verdicts(
    segments: &[Segment],
    metrics: &[GroupMetric],
    cfg: &ObserveConfig,
) -> Vec<Verdict> {
    use Observability::*;
    let get = |g: StateGroup| {
        metrics
            .iter()
            .find(|m| m.group == g)
            .expect("all groups are computed")
    };
    let count = |k: SegmentKind| segments.iter().filter(|s| s.kind == k).count();
    let (n1, n3) = (count(SegmentKind::Type1), count(SegmentKind::Type3));
    let n_const = n1 + count(SegmentKind::Type2);
    let wr = cfg.weak_ratio;
    let mut out = Vec::new();

    // k, αx, αz (eqs. 22–23).
    let sm = get(StateGroup::ScaleAndMounting);
    for name in [State::ScaleK, State::AlphaX, State::AlphaZ] {
        if n1 > 0 && sm.singular_values[0] > sm.noise_floor {
            out.push(v(
                name,
                ObservableUpToIndistinguishableSet,
                format!(
                    "{n1} TYPE1 segment(s): ḟ^b stack σ₁ = {:.3e} > floor {:.3e}; eqs. (22)–(23) fix k·C_m^b e₂ up to the 4-member indistinguishable set",
                    sm.singular_values[0], sm.noise_floor
                ),
                Some("resolve the set with remark 2's prior (k > 0, small mounting angles)"),
            ));
        } else {
            out.push(v(
                name,
                Unobservable,
                format!("no TYPE1 segment (constant attitude with ḟ^b ≠ 0): {n1} found, ḟ^b σ₁ = {:.3e}", sm.singular_values[0]),
                Some("add an acceleration or deceleration on a straight, level road"),
            ));
        }
    }
    out.push(v(
        State::AlphaY,
        Unobservable,
        "rotation about the odometer forward axis leaves y unchanged for every NHC-consistent motion (eq. 7, Theorem 1 item 3)".to_owned(),
        Some("none from odometer data: needs an external attitude reference"),
    ));

    // Attitude: tilt from any α (eq. 24), heading from eq. (29).
    let ia = get(StateGroup::InitialAttitude);
    for name in [State::PhiE, State::PhiN] {
        out.push(if n_const > 0 {
            v(name, Observable, format!("{n_const} constant-attitude segment(s): α gives the gravity direction in b (eq. 24)"), None)
        } else {
            v(name, Unobservable, "no constant-attitude segment".to_owned(), Some("hold the attitude for a few seconds"))
        });
    }
    let (s1, s2) = (ia.singular_values[0], ia.singular_values[1]);
    out.push(if s2 <= ia.noise_floor {
        v(
            State::PhiU,
            Unobservable,
            format!("inertial gravity directions collinear within noise (σ₂ = {s2:.3e} ≤ floor {:.3e}, eq. 29)", ia.noise_floor),
            Some("drive longer: Earth rotation must turn the gravity direction measurably"),
        )
    } else if s2 < wr * s1 {
        v(
            State::PhiU,
            WeaklyObservable,
            format!("eq. (29): the inertial gravity direction sweeps only σ₂/σ₁ = {:.3e} (Earth rotation over the drive); heading is a gyrocompass quantity", s2 / s1),
            Some("a longer drive (or a stationary gyrocompass period) strengthens it"),
        )
    } else {
        v(State::PhiU, Observable, format!("eq. (29): σ₂/σ₁ = {:.3e}", s2 / s1), None)
    });
    // Velocity: one verdict for the three components.
    for name in State::VELOCITY {
        out.push(if n_const > 0 {
            v(
                name,
                Observable,
                "from the odometer and the attitude (eqs. 16, 11)".to_owned(),
                None,
            )
        } else {
            v(
                name,
                Unobservable,
                "attitude not determined".to_owned(),
                Some("hold the attitude for a few seconds"),
            )
        });
    }

    // Lever arm (eq. 30).
    let la = get(StateGroup::LeverArm);
    let rank = la
        .singular_values
        .iter()
        .filter(|&&s| s > la.noise_floor)
        .count();
    let remedies = [
        "no TYPE3 segment with a turn or roll: lateral lever arm weak; add a turn",
        "no TYPE3 segment with a turn or pitch: forward lever arm weak; add a turn",
        "no TYPE3 segment with pitch or roll: vertical lever arm weakly observable; add a grade change",
    ];
    for (axis, name) in State::LEVER_ARM.into_iter().enumerate() {
        if n3 == 0 {
            out.push(v(name, Unobservable, "no TYPE3 segment (no attitude manoeuvre, ω_nb^b = 0 throughout): l^b never enters the dynamics (eq. 30)".to_owned(), Some("add turns and a grade change")));
            continue;
        }
        let (o, s) = axis_verdict(la, axis, wr);
        let reason = format!(
            "{n3} TYPE3 segment(s), rank of ω̇ stack {rank}/3 (Theorem 1 needs two segments with independent ω̇): axis strength {s:.3e}, best {:.3e}, floor {:.3e}",
            la.axis_strength.iter().copied().fold(0.0, f64::max),
            la.noise_floor
        );
        out.push(v(
            name,
            o,
            reason,
            (o != Observable).then_some(remedies[axis]),
        ));
    }

    // Accelerometer bias (eq. 25).
    let ab = get(StateGroup::AccelBias);
    let remedies = [
        "α vectors all in the y–z plane: add a bank (roll) change",
        "α vectors all in the x–z plane: add a grade (pitch) change",
        "hold the attitude for a few seconds",
    ];
    for (axis, name) in State::ACCEL_BIAS.into_iter().enumerate() {
        let (o, s) = axis_verdict(ab, axis, wr);
        out.push(v(
            name,
            o,
            format!("{n_const} α vectors (eq. 25, TYPE2 needs two non-collinear): axis strength {s:.3e}, floor {:.3e}", ab.noise_floor),
            (o != Observable).then_some(remedies[axis]),
        ));
    }
    // Gyro bias (eq. 10).
    let gb = get(StateGroup::GyroBias);
    let remedies = [
        "body x axis always vertical? tilt the vehicle",
        "body y axis always vertical? tilt the vehicle",
        "body z axis always vertical: its bias is heading drift; add grade or bank segments",
    ];
    for (axis, name) in State::GYRO_BIAS.into_iter().enumerate() {
        let (o, s) = axis_verdict(gb, axis, wr);
        out.push(v(
            name,
            o,
            format!("level-channel projection of the body axis (eq. 10): strength {s:.3e}, floor {:.3e}", gb.noise_floor),
            (o != Observable).then_some(remedies[axis]),
        ));
    }
    out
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
    let nx = State::ALL.len();
    let ratio = |s: State| local.posterior_ratio[s.index()];
    let rank = |s: State| local.ranking_weakest_first.iter().position(|&r| r == s);
    for v in verdicts {
        let Some(r) = rank(v.state) else {
            continue;
        };
        let ratio = ratio(v.state);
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
            State::LEVER_ARM,
            "the centripetal ω×(ω×l) and the NHC channels also inform l^b",
        ),
        (
            StateGroup::AccelBias,
            State::ACCEL_BIAS,
            "heading changes also separate horizontal biases from tilt",
        ),
        (
            StateGroup::GyroBias,
            State::GYRO_BIAS,
            "heading changes also rotate the body biases against the level channels",
        ),
    ];
    for (g, states, why) in groups {
        let Some(m) = metrics.iter().find(|m| m.group == g) else {
            continue;
        };
        for a in 0..3 {
            for b in (a + 1)..3 {
                let global_a_weaker = m.axis_strength[a] < m.axis_strength[b];
                let local_a_weaker = ratio(states[a]) > ratio(states[b]);
                if global_a_weaker != local_a_weaker {
                    let (w, st) = if global_a_weaker { (a, b) } else { (b, a) };
                    out.push(format!(
                        "{} vs {}: the global metric calls {} the weaker (strength {:.3e} vs {:.3e}), the local model {} (posterior/prior {:.3e} vs {:.3e}); Theorem 1 is only sufficient (remark 1): {why}",
                        states[a], states[b], states[w], m.axis_strength[w], m.axis_strength[st], states[st],
                        ratio(states[w]),
                        ratio(states[st]),
                    ));
                }
            }
        }
    }
    out
}
