//! The human-readable table of a report: each estimated quantity, its 1σ, and for
//! simulated runs the truth, the error and the paper's reported accuracy beside it.

use std::fmt::Write as _;

use crate::report::{Estimates, Report};

/// The paper's reported accuracies (§4, text to Figs. 5–8): k 0.01 %, mounting 1′,
/// lever arm 0.1 m, level attitude 0.1′, heading 0.5′. It gives none for the biases.
pub mod paper {
    /// Scale factor (relative): 0.01 %.
    pub const K_REL: f64 = 1e-4;
    /// Mounting angles (arcmin).
    pub const MOUNTING_ARCMIN: f64 = 1.0;
    /// Lever arm (m).
    pub const LEVER_ARM_M: f64 = 0.1;
    /// Pitch and roll (arcmin).
    pub const LEVEL_ARCMIN: f64 = 0.1;
    /// Heading (arcmin).
    pub const HEADING_ARCMIN: f64 = 0.5;
}

struct Row {
    name: String,
    est: String,
    sigma: String,
    truth: String,
    error: String,
    paper: String,
}

/// Name, accessor, σ and the paper's accuracy of a body-frame vector quantity.
type VecRow = (
    &'static str,
    fn(&Estimates) -> [f64; 3],
    [Option<f64>; 3],
    &'static str,
);
/// Name, value, σ, accessor and the paper's accuracy of an attitude angle.
type AttRow = (
    &'static str,
    f64,
    Option<f64>,
    fn(&Estimates) -> f64,
    &'static str,
);

fn g(v: f64) -> String {
    if v == 0.0 {
        "0".to_owned()
    } else if v.abs() >= 1e4 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), g)
}

/// Most events listed one per line; the rest are counted.
const EVENTS_LISTED: usize = 5;

/// The health verdict (status, each failed check with its explanation) and the
/// events, which the table prints before anything else.
fn verdict(r: &Report) -> String {
    let h = &r.health;
    let failed: Vec<_> = h.failed().collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "health: {}{}",
        h.status.as_str().to_uppercase(),
        if failed.is_empty() {
            format!(" (all {} checks passed)", h.checks.len())
        } else {
            format!(" ({} of {} checks failed)", failed.len(), h.checks.len())
        }
    );
    for c in failed {
        let limit = match (c.limit.min, c.limit.max) {
            (Some(a), Some(b)) if a == b => format!("= {}", g(a)),
            (Some(a), Some(b)) => format!("in [{}, {}]", g(a), g(b)),
            (None, Some(b)) => format!("≤ {}", g(b)),
            (Some(a), None) => format!("≥ {}", g(a)),
            (None, None) => String::new(),
        };
        let _ = writeln!(
            out,
            "  FAILED {} ({}): {} (must be {limit}): {}",
            c.name,
            c.severity.as_str(),
            c.value.map_or_else(|| "—".to_owned(), g),
            c.explanation
        );
    }
    let total = r.events.len() as u64 + r.events_dropped;
    if total > 0 {
        let _ = writeln!(out, "events: {total}");
        for e in r.events.iter().take(EVENTS_LISTED) {
            let mag = e
                .magnitude
                .map_or_else(String::new, |m| format!(", magnitude {}", g(m)));
            let _ = writeln!(
                out,
                "  {} {:.2}–{:.2} s{mag}: {}",
                e.kind, e.start_s, e.end_s, e.action
            );
        }
        if total > EVENTS_LISTED as u64 {
            let _ = writeln!(
                out,
                "  … and {} more (see the report's events)",
                total - EVENTS_LISTED as u64
            );
        }
    }
    out
}

/// Renders the table. Attitude errors and σ are shown in arcminutes.
pub fn render(r: &Report) -> String {
    let e = &r.estimates;
    let t = r.truth.as_ref();
    let er = r.errors.as_ref();
    let mut rows = Vec::new();
    let mut add = |name: &str,
                   est: f64,
                   sigma: Option<f64>,
                   truth: Option<f64>,
                   err: Option<String>,
                   paper: &str| {
        rows.push(Row {
            name: name.to_owned(),
            est: g(est),
            sigma: opt(sigma),
            truth: truth.map_or_else(|| "—".to_owned(), g),
            error: err.unwrap_or_else(|| "—".to_owned()),
            paper: paper.to_owned(),
        });
    };
    let field = |f: fn(&Estimates) -> f64| (t.map(f), er.map(f));
    let (tk, ek) = field(|x| x.odometer_scale_k);
    add(
        "odometer scale k",
        e.odometer_scale_k,
        e.sigma_odometer_scale_k,
        tk,
        ek.map(|v| format!("{} ({:.4} %)", g(v), 100.0 * v / e.odometer_scale_k)),
        "0.01 %",
    );
    let m = &e.mounting_arcmin;
    let (tx, ex) = field(|x| x.mounting_arcmin.alpha_x);
    add(
        "mounting αx (′)",
        m.alpha_x,
        m.sigma_alpha_x,
        tx,
        ex.map(g),
        "1′",
    );
    let (tz, ez) = field(|x| x.mounting_arcmin.alpha_z);
    add(
        "mounting αz (′)",
        m.alpha_z,
        m.sigma_alpha_z,
        tz,
        ez.map(g),
        "1′",
    );
    let vec_rows: [VecRow; 3] = [
        (
            "lever arm",
            |x| x.lever_arm_m.to_array(),
            [
                e.lever_arm_m.sigma_x,
                e.lever_arm_m.sigma_y,
                e.lever_arm_m.sigma_z,
            ],
            "0.1 m",
        ),
        (
            "gyro bias",
            |x| x.gyro_bias_deg_per_h.to_array(),
            [
                e.gyro_bias_deg_per_h.sigma_x,
                e.gyro_bias_deg_per_h.sigma_y,
                e.gyro_bias_deg_per_h.sigma_z,
            ],
            "—",
        ),
        (
            "accel bias",
            |x| x.accel_bias_ug.to_array(),
            [
                e.accel_bias_ug.sigma_x,
                e.accel_bias_ug.sigma_y,
                e.accel_bias_ug.sigma_z,
            ],
            "—",
        ),
    ];
    let units = ["m", "°/h", "µg"];
    for ((name, f, s, paper), unit) in vec_rows.into_iter().zip(units) {
        let est = f(e);
        let tr = t.map(f);
        let ev = er.map(f);
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            add(
                &format!("{name} {axis} ({unit})"),
                est[i],
                s[i],
                tr.map(|v| v[i]),
                ev.map(|v| g(v[i])),
                paper,
            );
        }
    }
    let a = &e.attitude_deg;
    let arcmin = |v: Option<f64>| v.map(|d| d * 60.0);
    let att: [AttRow; 3] = [
        (
            "pitch (°; σ, error in ′)",
            a.pitch,
            a.sigma_pitch,
            |x| x.attitude_deg.pitch,
            "0.1′",
        ),
        (
            "roll (°; σ, error in ′)",
            a.roll,
            a.sigma_roll,
            |x| x.attitude_deg.roll,
            "0.1′",
        ),
        (
            "heading (°; σ, error in ′)",
            a.heading,
            a.sigma_heading,
            |x| x.attitude_deg.heading,
            "0.5′",
        ),
    ];
    for (name, v, s, f, paper) in att {
        add(
            name,
            v,
            arcmin(s),
            t.map(f),
            er.map(|x| g(f(x) * 60.0)),
            paper,
        );
    }
    // k is near 1 and its interesting digits are the fifth and sixth.
    rows[0].est = format!("{:.6}", e.odometer_scale_k);
    if let Some(tk) = tk {
        rows[0].truth = format!("{tk:.6}");
    }

    let mut out = verdict(r);
    let i = &r.input;
    let _ = writeln!(
        out,
        "odoins {}: {} — {} samples at {} Hz ({:.1} s), start: {}",
        r.command, i.source, i.samples, i.rate_hz, i.duration_s, i.start_mode
    );
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    for s in &r.segments {
        *counts.entry(s.kind.as_str()).or_default() += 1;
    }
    let seg: Vec<String> = counts.iter().map(|(k, n)| format!("{k} ×{n}")).collect();
    let _ = writeln!(
        out,
        "segments: {}",
        if seg.is_empty() {
            "none".to_owned()
        } else {
            seg.join(", ")
        }
    );
    let p = &r.pre_calibration;
    let _ = writeln!(
        out,
        "pre-calibration (eqs. 31–33, {} TYPE1 windows): k = {}, αx = {}′, αz = {}′",
        p.windows_used,
        g(p.odometer_scale_k),
        g(p.alpha_x_arcmin),
        g(p.alpha_z_arcmin)
    );
    let _ = writeln!(out);
    let head = Row {
        name: "quantity".into(),
        est: "estimate".into(),
        sigma: "1σ".into(),
        truth: "truth".into(),
        error: "error".into(),
        paper: "paper".into(),
    };
    let w = |f: fn(&Row) -> &String| {
        rows.iter()
            .chain(std::iter::once(&head))
            .map(|r| f(r).chars().count())
            .max()
            .unwrap_or(0)
    };
    let widths = [
        w(|r| &r.name),
        w(|r| &r.est),
        w(|r| &r.sigma),
        w(|r| &r.truth),
        w(|r| &r.error),
        w(|r| &r.paper),
    ];
    let pad = |s: &str, n: usize| format!("{s}{}", " ".repeat(n.saturating_sub(s.chars().count())));
    let has_truth = t.is_some();
    for row in std::iter::once(&head).chain(rows.iter()) {
        let mut line = format!(
            "{}  {}  {}",
            pad(&row.name, widths[0]),
            pad(&row.est, widths[1]),
            pad(&row.sigma, widths[2])
        );
        if has_truth {
            line += &format!(
                "  {}  {}",
                pad(&row.truth, widths[3]),
                pad(&row.error, widths[4])
            );
        }
        line += &format!("  {}", row.paper);
        let _ = writeln!(out, "{}", line.trim_end());
    }
    let _ = writeln!(
        out,
        "mounting αy: not estimated ({})",
        e.mounting_arcmin.alpha_y_reason
    );
    let unobs: Vec<String> = r
        .observability
        .iter()
        .filter(|(_, v)| v.verdict != "observable")
        .map(|(k, v)| format!("{k} ({})", v.verdict))
        .collect();
    if !unobs.is_empty() {
        let _ = writeln!(
            out,
            "not (fully) observable on this drive: {}",
            unobs.join(", ")
        );
    }
    let f = &r.filter;
    let _ = writeln!(
        out,
        "EKF: {} updates accepted, {} rejected, mean NIS {:.2} (3 if consistent); {:.1} ms total",
        f.accepted_updates, f.rejected_updates, f.mean_nis, r.timings.total_ms
    );
    out
}
