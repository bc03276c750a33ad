//! The `--targets` answer: the shortest change of the drive, from a library of
//! manoeuvres, that the bound says reaches every target; where none does, the
//! sensor figure that would.
//!
//! **Search.** Every manoeuvre of [`Manoeuvre::ALL`] is tried at up to
//! [`MAX_POSITIONS`] points of the scenario (the start and after segments
//! that hold; "repeat the loop" once at the end), each
//! candidate scored by re-running [`super::predict`] on the changed scenario.
//! If none reaches every target, the three singles that gain most per added
//! second (in log worst σ/target) are tried 2, 4, 8 and 16 times in a row. Of
//! the candidates that reach every target the one adding the least driving
//! time wins (ties: the lower worst ratio σ/target). If none does, the one that
//! gains most per second is kept and the search repeats on the changed drive,
//! up to [`MAX_CHANGES`] changes and [`MAX_ADDED_FACTOR`] times the planned
//! duration added: a greedy search, so the answer is the shortest *found*, not
//! proven shortest over all combinations.
//!
//! **Sensors.** For a target no searched drive reaches, each sensor figure of
//! [`SensorFigure::ALL`] is scaled down alone on the *original* drive and the
//! bound re-run; a bisection in log-scale finds the figure at which the target
//! is just met (down to a thousandth of the shipped value).

use std::fmt::Write as _;

use odoins_sim::{Scenario, Segment};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::targets::{Target, TargetKey};
use super::{PlanError, Prediction, predict};
use crate::pipeline::Settings;

/// At most this many manoeuvres are added by the greedy search.
pub const MAX_CHANGES: usize = 6;

/// The manoeuvres the search tries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Manoeuvre {
    /// A 10 m/s speed change and back, straight and level (TYPE1: `k`, `αx`, `αz`).
    AccelerateAndBrake,
    /// A 90° left turn (TYPE3: lever arm).
    TurnLeft,
    /// A 90° right turn.
    TurnRight,
    /// Up a 4° grade and back to level (pitch manoeuvre, TYPE2 on the grade).
    GradeChange,
    /// Onto a 3° bank and back (roll manoeuvre, TYPE2 on the bank).
    Bank,
    /// Stop for 30 s (and drive on at the same speed).
    Standstill,
    /// The whole drive again at its end.
    RepeatLoop,
}

impl Manoeuvre {
    /// Every manoeuvre of the library.
    pub const ALL: [Self; 7] = [
        Self::AccelerateAndBrake,
        Self::TurnLeft,
        Self::TurnRight,
        Self::GradeChange,
        Self::Bank,
        Self::Standstill,
        Self::RepeatLoop,
    ];

    /// The segments to insert where the vehicle drives at `speed_mps` with
    /// `pitch_deg` and `roll_deg`; `None` where it makes no sense (a turn or a
    /// grade at a standstill).
    pub(crate) fn segments(
        self,
        speed_mps: f64,
        pitch_deg: f64,
        roll_deg: f64,
    ) -> Option<Vec<Segment>> {
        let moving = speed_mps > 0.5;
        let l = |s: Segment, t: &str| s.labelled(&format!("plan: {t}"));
        Some(match self {
            Self::AccelerateAndBrake if moving => vec![
                l(
                    Segment::speed_to(20.0, speed_mps + 10.0),
                    "accelerate by 10 m/s",
                ),
                Segment::hold(5.0),
                l(Segment::speed_to(20.0, speed_mps), "brake back"),
            ],
            Self::AccelerateAndBrake => vec![
                l(Segment::speed_to(20.0, 10.0), "accelerate to 10 m/s"),
                Segment::hold(5.0),
                l(Segment::speed_to(20.0, 0.0), "brake to a stop"),
            ],
            Self::TurnLeft if moving => vec![l(Segment::turn(12.0, -90.0), "90° left turn")],
            Self::TurnRight if moving => vec![l(Segment::turn(12.0, 90.0), "90° right turn")],
            Self::GradeChange if moving => vec![
                l(Segment::pitch_to(6.0, pitch_deg + 4.0), "up a 4° grade"),
                Segment::hold(15.0),
                l(Segment::pitch_to(6.0, pitch_deg), "level off"),
            ],
            Self::Bank if moving => vec![
                l(Segment::roll_to(5.0, roll_deg + 3.0), "onto a 3° bank"),
                Segment::hold(20.0),
                l(Segment::roll_to(5.0, roll_deg), "level"),
            ],
            Self::Standstill if moving => vec![
                l(Segment::speed_to(20.0, 0.0), "stop"),
                l(Segment::hold(30.0), "stand still 30 s"),
                l(Segment::speed_to(20.0, speed_mps), "drive on"),
            ],
            Self::Standstill => vec![l(Segment::hold(30.0), "stand still 30 s")],
            _ => return None,
        })
    }

    /// What the change is, in words.
    pub fn phrase(self) -> &'static str {
        match self {
            Self::AccelerateAndBrake => "a 10 m/s acceleration and braking",
            Self::TurnLeft => "a 90° left turn",
            Self::TurnRight => "a 90° right turn",
            Self::GradeChange => "a 4° grade change (up and back)",
            Self::Bank => "a 3° bank (on and off)",
            Self::Standstill => "a 30 s standstill",
            Self::RepeatLoop => "the whole drive once more",
        }
    }
}

/// One change of the drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// The manoeuvre.
    pub manoeuvre: Manoeuvre,
    /// How many times in a row.
    pub repeat: usize,
    /// Inserted after this many segments of the drive it was applied to (the
    /// end for [`Manoeuvre::RepeatLoop`]).
    pub after_segments: usize,
    /// Time of the insertion in that drive (s).
    pub at_s: f64,
    /// Driving time added (s).
    pub added_s: f64,
    /// In words.
    pub description: String,
}

/// A target's σ before and after the suggested changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The key (`k`, `heading`, …).
    pub key: TargetKey,
    /// The target σ (SI).
    pub target_si: f64,
    /// σ on the drive as planned (SI).
    pub before_si: f64,
    /// σ with the changes (SI; the same as before when no change is suggested).
    pub after_si: f64,
    /// Whether `after_si ≤ target_si`.
    pub reached: bool,
    /// The sensor figures that would reach this target on the drive as planned
    /// (when the changes do not).
    pub sensor_figures: Vec<SensorAdvice>,
}

/// A sensor figure that alone would reach a target on the planned drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorAdvice {
    /// Which figure.
    pub figure: SensorFigure,
    /// The shipped value in the data-sheet unit.
    pub shipped: f64,
    /// The value at which the target is met (same unit).
    pub needed: f64,
    /// The data-sheet unit.
    pub unit: String,
    /// In words.
    pub description: String,
}

/// The `--targets` answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Advice {
    /// Whether the drive as planned already reaches every target.
    pub already_reached: bool,
    /// The changes, in the order they were applied (empty: none needed or none found).
    pub changes: Vec<Change>,
    /// Per target: σ before and after.
    pub outcomes: Vec<Outcome>,
    /// Whether the changes reach every target.
    pub reached: bool,
    /// The changed scenario as TOML (when there are changes).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub suggested_scenario_toml: Option<String>,
    /// Candidates the search evaluated.
    pub candidates_tried: usize,
    /// The answer in one paragraph.
    pub summary: String,
}

/// The vehicle's speed, pitch and roll after each segment (index 0: the start).
fn states_after(sc: &Scenario) -> Vec<(f64, f64, f64, f64)> {
    let mut v = sc.initial.speed_mps;
    let (mut p, mut r) = (sc.initial.pitch_deg, sc.initial.roll_deg);
    let mut t = 0.0;
    let mut out = vec![(t, v, p, r)];
    for s in &sc.segments {
        v = s.speed_to_mps.unwrap_or(v);
        p = s.pitch_to_deg.unwrap_or(p);
        r = s.roll_to_deg.unwrap_or(r);
        t += s.duration_s;
        out.push((t, v, p, r));
    }
    out
}

/// Where manoeuvres are inserted: the start and after every segment that
/// holds (cruise or standstill: a manoeuvre there does not cut another one),
/// thinned evenly to at most [`MAX_POSITIONS`].
fn insertion_points(sc: &Scenario) -> Vec<usize> {
    let mut v: Vec<usize> = core::iter::once(0)
        .chain(sc.segments.iter().enumerate().filter_map(|(i, s)| {
            let holds = s.speed_to_mps.is_none()
                && s.turn_deg.is_none()
                && s.pitch_to_deg.is_none()
                && s.roll_to_deg.is_none();
            holds.then_some(i + 1)
        }))
        .collect();
    v.dedup();
    if v.len() > MAX_POSITIONS {
        let n = v.len();
        v = (0..MAX_POSITIONS)
            .map(|j| v[j * (n - 1) / (MAX_POSITIONS - 1)])
            .collect();
        v.dedup();
    }
    v
}

/// At most this many insertion points per manoeuvre and search step.
pub const MAX_POSITIONS: usize = 12;

/// Manoeuvre `m` repeated `n` times after `i` segments of `sc` (the whole of
/// `original` `n` times at the end for [`Manoeuvre::RepeatLoop`]); `None` where
/// it makes no sense or the scenario would be invalid.
fn build(
    sc: &Scenario,
    original: &Scenario,
    states: &[(f64, f64, f64, f64)],
    m: Manoeuvre,
    i: usize,
    n: usize,
) -> Option<(Change, Scenario)> {
    let times = if n > 1 {
        format!("{n}× ")
    } else {
        String::new()
    };
    if m == Manoeuvre::RepeatLoop {
        let mut s = sc.clone();
        for _ in 0..n {
            s.segments.extend(original.segments.iter().cloned());
        }
        s.validate().ok()?;
        return Some((
            Change {
                manoeuvre: m,
                repeat: n,
                after_segments: sc.segments.len(),
                at_s: sc.duration_s(),
                added_s: original.duration_s() * n as f64,
                description: format!("add {times}{} at its end", m.phrase()),
            },
            s,
        ));
    }
    let (t, v, p, r) = *states.get(i)?;
    let one = m.segments(v, p, r)?;
    let segs: Vec<Segment> = (0..n).flat_map(|_| one.iter().cloned()).collect();
    let added_s: f64 = segs.iter().map(|s| s.duration_s).sum();
    let mut s = sc.clone();
    s.segments.splice(i..i, segs);
    s.validate().ok()?;
    let place = if i == 0 {
        "at the start".to_owned()
    } else {
        match &sc.segments[i - 1].label {
            Some(l) => format!("after segment {i} (`{l}`, t = {t:.0} s)"),
            None => format!("after segment {i} (t = {t:.0} s)"),
        }
    };
    Some((
        Change {
            manoeuvre: m,
            repeat: n,
            after_segments: i,
            at_s: t,
            added_s,
            description: format!("add {times}{} {place}", m.phrase()),
        },
        s,
    ))
}

/// The single manoeuvres of one search step: (change, changed scenario).
fn candidates(sc: &Scenario, original: &Scenario) -> Vec<(Change, Scenario)> {
    let states = states_after(sc);
    let mut out = Vec::new();
    for m in Manoeuvre::ALL {
        if m == Manoeuvre::RepeatLoop {
            out.extend(build(sc, original, &states, m, sc.segments.len(), 1));
            continue;
        }
        for &i in &insertion_points(sc) {
            out.extend(build(sc, original, &states, m, i, 1));
        }
    }
    out
}

/// Repetitions tried of the most promising single manoeuvres of a step.
const REPEATS: [usize; 4] = [2, 4, 8, 16];
/// How many of a step's single manoeuvres are tried repeated.
const REPEAT_BEST: usize = 3;
/// The search adds at most this many times the planned drive's duration.
pub const MAX_ADDED_FACTOR: f64 = 3.0;

/// Worst σ/target over the targets.
fn worst_ratio(p: &Prediction, targets: &[Target]) -> f64 {
    targets
        .iter()
        .map(|t| p.sigma_of(t.key) / t.sigma_si)
        .fold(0.0, f64::max)
}

/// The sensor figures the advice may scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFigure {
    /// Gyro angle random walk.
    GyroArw,
    /// Accelerometer velocity random walk.
    AccelVrw,
    /// Prior 1σ of the gyro bias (a better-known or more stable gyro).
    GyroBiasSigma,
    /// Prior 1σ of the accelerometer bias.
    AccelBiasSigma,
    /// Odometer speed noise.
    OdometerNoise,
    /// Non-holonomic constraint σ (road roughness, suspension).
    NhcSigma,
}

impl SensorFigure {
    /// Every figure.
    pub const ALL: [Self; 6] = [
        Self::GyroArw,
        Self::AccelVrw,
        Self::GyroBiasSigma,
        Self::AccelBiasSigma,
        Self::OdometerNoise,
        Self::NhcSigma,
    ];

    /// The figure in its data-sheet unit, and the unit.
    fn value(self, s: &Settings) -> (f64, &'static str) {
        use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
        let n = &s.noise;
        match self {
            // rad/√s → °/√h: × 180/π × 60.
            Self::GyroArw => (n.gyro_arw_rad_per_sqrt_s.to_degrees() * 60.0, "°/√h"),
            // m/s/√s → µg/√Hz.
            Self::AccelVrw => (n.accel_vrw_mps_per_sqrt_s / MPS2_PER_UG, "µg/√Hz"),
            Self::GyroBiasSigma => (n.gyro_bias_sigma_radps / RADPS_PER_DEG_PER_H, "°/h"),
            Self::AccelBiasSigma => (n.accel_bias_sigma_mps2 / MPS2_PER_UG, "µg"),
            Self::OdometerNoise => (n.odo_speed_sigma_mps, "m/s"),
            Self::NhcSigma => (n.nhc_sigma_mps, "m/s"),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::GyroArw => "gyro ARW",
            Self::AccelVrw => "accelerometer VRW",
            Self::GyroBiasSigma => "gyro bias 1σ",
            Self::AccelBiasSigma => "accelerometer bias 1σ",
            Self::OdometerNoise => "odometer speed noise",
            Self::NhcSigma => "non-holonomic σ",
        }
    }

    /// `s` with this figure scaled by `f`.
    fn scaled(self, s: &Settings, f: f64) -> Settings {
        let mut o = *s;
        let n = &mut o.noise;
        match self {
            Self::GyroArw => n.gyro_arw_rad_per_sqrt_s *= f,
            Self::AccelVrw => n.accel_vrw_mps_per_sqrt_s *= f,
            Self::GyroBiasSigma => n.gyro_bias_sigma_radps *= f,
            Self::AccelBiasSigma => n.accel_bias_sigma_mps2 *= f,
            Self::OdometerNoise => n.odo_speed_sigma_mps *= f,
            Self::NhcSigma => n.nhc_sigma_mps *= f,
        }
        o
    }
}

/// Smallest scale of a sensor figure the advice considers.
const MIN_SENSOR_SCALE: f64 = 1e-3;

/// The figure at which `target` is just met on `sc` (bisection in log-scale
/// over [`MIN_SENSOR_SCALE`, 1]); `None` if not even a thousandth does.
fn sensor_figure(
    sc: &Scenario,
    settings: &Settings,
    target: &Target,
    fig: SensorFigure,
) -> Result<Option<SensorAdvice>, PlanError> {
    let sigma_at = |f: f64| -> Result<f64, PlanError> {
        Ok(predict(sc, &fig.scaled(settings, f))?.sigma_of(target.key))
    };
    if sigma_at(MIN_SENSOR_SCALE)? > target.sigma_si {
        return Ok(None);
    }
    let (mut lo, mut hi) = (MIN_SENSOR_SCALE.ln(), 0.0f64);
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        if sigma_at(mid.exp())? <= target.sigma_si {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (shipped, unit) = fig.value(settings);
    let needed = shipped * lo.exp();
    Ok(Some(SensorAdvice {
        figure: fig,
        shipped,
        needed,
        unit: unit.to_owned(),
        description: format!(
            "{} {} needs {} ≤ {:.3e} {unit} on this drive (shipped {:.3e} {unit})",
            target.key.name(),
            target.key.display(target.sigma_si),
            fig.name(),
            needed,
            shipped
        ),
    }))
}

/// The advice for `targets` on `sc`, `base` being `sc`'s own prediction.
pub fn advise(
    sc: &Scenario,
    settings: &Settings,
    targets: &[Target],
    base: &Prediction,
) -> Result<Advice, PlanError> {
    let reached_by = |p: &Prediction| targets.iter().all(|t| p.sigma_of(t.key) <= t.sigma_si);
    let already = reached_by(base);
    let mut changes = Vec::new();
    let mut current = sc.clone();
    let mut best_pred: Option<Prediction> = None;
    let mut tried = 0usize;
    if !already {
        let budget_s = MAX_ADDED_FACTOR * sc.duration_s();
        let mut added_s = 0.0;
        for _ in 0..MAX_CHANGES {
            let w0 = best_pred
                .as_ref()
                .map_or_else(|| worst_ratio(base, targets), |p| worst_ratio(p, targets));
            let score =
                |c: &Change, p: &Prediction| (w0.ln() - worst_ratio(p, targets).ln()) / c.added_s;
            let within = |c: &Change| added_s + c.added_s <= budget_s;
            let eval = |cands: Vec<(Change, Scenario)>| -> Result<Vec<(Change, Scenario, Prediction)>, PlanError> {
                cands
                    .into_par_iter()
                    .filter(|(c, _)| within(c))
                    .map(|(c, s)| predict(&s, settings).map(|p| (c, s, p)))
                    .collect()
            };
            let mut scored = eval(candidates(&current, sc))?;
            tried += scored.len();
            if !scored.iter().any(|x| reached_by(&x.2)) {
                // The most promising singles, repeated.
                let mut order: Vec<usize> = (0..scored.len()).collect();
                order.sort_by(|&a, &b| {
                    score(&scored[b].0, &scored[b].2).total_cmp(&score(&scored[a].0, &scored[a].2))
                });
                let states = states_after(&current);
                let mut more = Vec::new();
                for &j in order.iter().take(REPEAT_BEST) {
                    let c = &scored[j].0;
                    for n in REPEATS {
                        more.extend(build(
                            &current,
                            sc,
                            &states,
                            c.manoeuvre,
                            c.after_segments,
                            n,
                        ));
                    }
                }
                let more = eval(more)?;
                tried += more.len();
                scored.extend(more);
            }
            let reaching = scored
                .iter()
                .filter(|(_, _, p)| reached_by(p))
                .min_by(|a, b| {
                    a.0.added_s
                        .total_cmp(&b.0.added_s)
                        .then(worst_ratio(&a.2, targets).total_cmp(&worst_ratio(&b.2, targets)))
                });
            let pick = match reaching {
                Some(r) => r.clone(),
                None => {
                    let Some(b) = scored
                        .iter()
                        .filter(|x| score(&x.0, &x.2) > 0.0)
                        .max_by(|a, b| score(&a.0, &a.2).total_cmp(&score(&b.0, &b.2)))
                    else {
                        break;
                    };
                    b.clone()
                }
            };
            let done = reached_by(&pick.2);
            added_s += pick.0.added_s;
            changes.push(pick.0);
            current = pick.1;
            best_pred = Some(pick.2);
            if done {
                break;
            }
        }
    }
    let after = best_pred.as_ref().unwrap_or(base);
    let reached = reached_by(after);
    let mut outcomes = Vec::new();
    for t in targets {
        let after_si = after.sigma_of(t.key);
        let mut figures = Vec::new();
        if after_si > t.sigma_si {
            for fig in SensorFigure::ALL {
                if let Some(a) = sensor_figure(sc, settings, t, fig)? {
                    figures.push(a);
                }
            }
            // Least improvement first: the figure closest to the shipped one.
            figures.sort_by(|a, b| (b.needed / b.shipped).total_cmp(&(a.needed / a.shipped)));
        }
        outcomes.push(Outcome {
            key: t.key,
            target_si: t.sigma_si,
            before_si: base.sigma_of(t.key),
            after_si,
            reached: after_si <= t.sigma_si,
            sensor_figures: figures,
        });
    }
    // Keep a change list only if it helps: a failed search reports the
    // sensor figures instead of a drive that does not reach the targets.
    if !reached {
        changes.clear();
    }
    let suggested_scenario_toml = (!changes.is_empty()).then(|| {
        let mut s = current.clone();
        s.name = format!("{}+plan", sc.name);
        s.to_toml_string()
    });
    let mut advice = Advice {
        already_reached: already,
        changes,
        outcomes,
        reached,
        suggested_scenario_toml,
        candidates_tried: tried,
        summary: String::new(),
    };
    advice.summary = summary(&advice);
    Ok(advice)
}

fn summary(a: &Advice) -> String {
    let figures = |o: &Outcome| -> String {
        format!(
            "{} σ {} ≤ {}",
            o.key.name(),
            o.key.display(o.after_si),
            o.key.display(o.target_si)
        )
    };
    if a.already_reached {
        let v: Vec<String> = a.outcomes.iter().map(figures).collect();
        return format!(
            "the drive as planned reaches every target: {}",
            v.join(", ")
        );
    }
    if a.reached {
        let what: Vec<&str> = a.changes.iter().map(|c| c.description.as_str()).collect();
        let v: Vec<String> = a
            .outcomes
            .iter()
            .map(|o| {
                format!(
                    "{} σ {} → {}",
                    o.key.name(),
                    o.key.display(o.before_si),
                    o.key.display(o.after_si)
                )
            })
            .collect();
        let added: f64 = a.changes.iter().map(|c| c.added_s).sum();
        return format!("{} (+{added:.0} s): {}", what.join("; then "), v.join(", "));
    }
    let mut parts = Vec::new();
    for o in a.outcomes.iter().filter(|o| !o.reached) {
        let best = o.sensor_figures.first().map_or_else(
            || {
                "and no single sensor figure down to a thousandth of the shipped one does"
                    .to_owned()
            },
            |s| s.description.clone(),
        );
        parts.push(format!(
            "no drive of the library reaches {} {} (σ {} as planned, {} changes searched); {best}",
            o.key.name(),
            o.key.display(o.target_si),
            o.key.display(o.before_si),
            MAX_CHANGES
        ));
    }
    parts.join("; ")
}

/// The advice for the table.
pub fn render(a: &Advice) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "targets:");
    let _ = writeln!(s, "  {}", a.summary);
    for o in &a.outcomes {
        let _ = writeln!(
            s,
            "  {:8} target {}  planned {}  with changes {}  {}",
            o.key.name(),
            o.key.display(o.target_si),
            o.key.display(o.before_si),
            o.key.display(o.after_si),
            if o.reached { "reached" } else { "not reached" }
        );
        for f in &o.sensor_figures {
            let _ = writeln!(s, "    {}", f.description);
        }
    }
    s
}
