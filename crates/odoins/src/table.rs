//! The human-readable table of a report: each estimated quantity, its 1σ, and for
//! simulated runs the truth, the error and the paper's reported accuracy beside it.

use std::fmt::Write as _;

use crate::report::{Estimates, ObserveReport, Report};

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

/// One row of the table: numbers, formatted together at the end so that every
/// number of the row has the same decimals (from its σ) and each column is
/// right-aligned.
struct Row {
    name: String,
    est: f64,
    sigma: Option<f64>,
    truth: Option<f64>,
    error: Option<f64>,
    paper: String,
    /// Decimals for this row's numbers.
    decimals: usize,
}

/// Decimals that show two significant digits of `sigma` (4 without one), at most 9.
pub fn decimals_for(sigma: Option<f64>) -> usize {
    match sigma {
        Some(s) if s.is_finite() && s > 0.0 => (1 - s.log10().floor() as i64).clamp(0, 9) as usize,
        _ => 4,
    }
}

/// Fixed-point with `d` decimals; `—` for none; `-0.000` printed as `0.000`.
pub fn fixed(v: Option<f64>, d: usize) -> String {
    match v {
        None => "—".to_owned(),
        Some(x) if !x.is_finite() => format!("{x}"),
        Some(x) => {
            let s = format!("{x:.d$}");
            if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
                s[1..].to_owned()
            } else {
                s
            }
        }
    }
}

/// Lays out `cells` (first row the header) in columns: `right[i]` right-aligns column i.
pub fn columns(cells: &[Vec<String>], right: &[bool]) -> String {
    let n = cells.iter().map(Vec::len).max().unwrap_or(0);
    let width: Vec<usize> = (0..n)
        .map(|i| {
            cells
                .iter()
                .filter_map(|r| r.get(i))
                .map(|c| c.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for r in cells {
        let mut line = String::new();
        for (i, c) in r.iter().enumerate() {
            let pad = " ".repeat(width[i] - c.chars().count());
            if i > 0 {
                line += "  ";
            }
            if right.get(i).copied().unwrap_or(false) {
                line += &pad;
                line += c;
            } else {
                line += c;
                line += &pad;
            }
        }
        let _ = writeln!(out, "{}", line.trim_end());
    }
    out
}

/// Words of `text` in lines of at most `width` characters, the later ones
/// indented by `indent` spaces.
pub fn wrap(text: &str, width: usize, indent: usize) -> String {
    let mut out = String::new();
    let mut line = 0usize;
    for w in text.split_whitespace() {
        let n = w.chars().count();
        if line > 0 && line + 1 + n > width {
            out.push('\n');
            out += &" ".repeat(indent);
            line = indent;
        } else if line > 0 {
            out.push(' ');
            line += 1;
        }
        out += w;
        line += n;
    }
    out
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

/// The width text lines are wrapped to.
pub const WIDTH: usize = 100;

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
        let line = format!(
            "  FAILED {} ({}): {} (must be {limit}): {}",
            c.name,
            c.severity.as_str(),
            c.value.map_or_else(|| "—".to_owned(), g),
            c.explanation
        );
        let _ = writeln!(out, "{}", wrap(&line, WIDTH, 4));
    }
    // What the checks cannot see, after them: it qualifies the verdict, it
    // does not change it.
    for c in &h.caveats {
        let line = format!("  CAVEAT {}: {}", c.name, c.explanation);
        let _ = writeln!(out, "{}", wrap(&line, WIDTH, 4));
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
                   error: Option<f64>,
                   paper: &str| {
        rows.push(Row {
            name: name.to_owned(),
            est,
            sigma,
            truth,
            error,
            paper: paper.to_owned(),
            decimals: decimals_for(sigma),
        });
    };
    let field = |f: fn(&Estimates) -> f64| (t.map(f), er.map(f));
    let (tk, ek) = field(|x| x.odometer_scale_k);
    add(
        "odometer scale k",
        e.odometer_scale_k,
        e.sigma_odometer_scale_k,
        tk,
        ek,
        "0.01 %",
    );
    let m = &e.mounting_arcmin;
    let (tx, ex) = field(|x| x.mounting_arcmin.alpha_x);
    add("mounting αx (′)", m.alpha_x, m.sigma_alpha_x, tx, ex, "1′");
    let (tz, ez) = field(|x| x.mounting_arcmin.alpha_z);
    add("mounting αz (′)", m.alpha_z, m.sigma_alpha_z, tz, ez, "1′");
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
                ev.map(|v| v[i]),
                paper,
            );
        }
    }
    // Attitude in degrees throughout (value, σ, truth, error); the paper's
    // accuracy is in arcminutes, so it says both.
    let a = &e.attitude_deg;
    let att: [AttRow; 3] = [
        (
            "pitch (°)",
            a.pitch,
            a.sigma_pitch,
            |x| x.attitude_deg.pitch,
            "0.1′ (0.0017°)",
        ),
        (
            "roll (°)",
            a.roll,
            a.sigma_roll,
            |x| x.attitude_deg.roll,
            "0.1′ (0.0017°)",
        ),
        (
            "heading (°)",
            a.heading,
            a.sigma_heading,
            |x| x.attitude_deg.heading,
            "0.5′ (0.0083°)",
        ),
    ];
    for (name, v, s, f, paper) in att {
        add(name, v, s, t.map(f), er.map(f), paper);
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
    let pm = |x: f64, s: Option<f64>| match s {
        Some(s) => format!("{} ± {}", g(x), g(s)),
        None => g(x),
    };
    if p.windows_used == 0 {
        // A k of 1 and zero angles here are the start, not a measurement.
        let _ = writeln!(
            out,
            "pre-calibration (eqs. 31–33): none, no TYPE1 window; the EKF starts from the nominal installation"
        );
    } else {
        let _ = writeln!(
            out,
            "pre-calibration (eqs. 31–33, {} TYPE1 windows): k = {}, αx = {}′, αz = {}′",
            p.windows_used,
            pm(p.odometer_scale_k, p.sigma_odometer_scale_k),
            pm(p.alpha_x_arcmin, p.sigma_alpha_x_arcmin),
            pm(p.alpha_z_arcmin, p.sigma_alpha_z_arcmin)
        );
    }
    let _ = writeln!(out);
    let has_truth = t.is_some();
    let mut cells = vec![
        if has_truth {
            vec!["quantity", "estimate", "1σ", "truth", "error", "paper"]
        } else {
            vec!["quantity", "estimate", "1σ", "paper"]
        }
        .into_iter()
        .map(str::to_owned)
        .collect::<Vec<_>>(),
    ];
    for row in &rows {
        let d = row.decimals;
        let mut c = vec![
            row.name.clone(),
            fixed(Some(row.est), d),
            fixed(row.sigma, d),
        ];
        if has_truth {
            c.push(fixed(row.truth, d));
            c.push(fixed(row.error, d));
        }
        c.push(row.paper.clone());
        cells.push(c);
    }
    let right: Vec<bool> = (0..cells[0].len())
        .map(|i| i > 0 && i + 1 < cells[0].len())
        .collect();
    out += &columns(&cells, &right);
    let line = format!(
        "mounting αy: not estimated ({})",
        e.mounting_arcmin.alpha_y_reason
    );
    let _ = writeln!(out, "{}", wrap(&line, WIDTH, 2));
    let unobs: Vec<String> = r
        .observability
        .iter()
        .filter(|(_, v)| v.verdict != "observable")
        .map(|(k, v)| format!("{k} ({})", v.verdict))
        .collect();
    if !unobs.is_empty() {
        let line = format!("not (fully) observable on this drive: {}", unobs.join(", "));
        let _ = writeln!(out, "{}", wrap(&line, WIDTH, 2));
    }
    let f = &r.filter;
    let _ = writeln!(
        out,
        "EKF: {} updates accepted, {} rejected, mean NIS {:.2} (3 if consistent); {:.1} ms total",
        f.accepted_updates, f.rejected_updates, f.mean_nis, r.timings.total_ms
    );
    out
}

/// The `observe` table: segments, each state's verdict with its reason wrapped
/// beside it, and the indistinguishable set in degrees.
pub fn render_observe(r: &ObserveReport) -> String {
    let mut out = String::new();
    let i = &r.input;
    let _ = writeln!(
        out,
        "odoins observe: {} — {} samples at {} Hz ({:.1} s)",
        i.source, i.samples, i.rate_hz, i.duration_s
    );
    let _ = writeln!(out, "segments:");
    let mut cells = vec![vec![
        "  type".to_owned(),
        "start (s)".to_owned(),
        "end (s)".to_owned(),
        "length (s)".to_owned(),
    ]];
    for s in &r.segments {
        cells.push(vec![
            format!("  {}", s.kind),
            fixed(Some(s.start_s), 2),
            fixed(Some(s.end_s), 2),
            fixed(Some(s.end_s - s.start_s), 2),
        ]);
    }
    out += &columns(&cells, &[false, true, true, true]);
    let _ = writeln!(out, "observability:");
    let name_w = r
        .observability
        .keys()
        .map(|k| k.chars().count())
        .max()
        .unwrap_or(0);
    let verdict_w = r
        .observability
        .values()
        .map(|v| v.verdict.chars().count())
        .max()
        .unwrap_or(0);
    let indent = 2 + name_w + 2 + verdict_w + 2;
    for (state, v) in &r.observability {
        let head = format!(
            "  {state:name_w$}  {:verdict_w$}  ",
            v.verdict,
            name_w = name_w,
            verdict_w = verdict_w
        );
        let reason = wrap(&v.reason, WIDTH.saturating_sub(indent).max(30), 0);
        let mut lines = reason.lines();
        let _ = writeln!(out, "{head}{}", lines.next().unwrap_or(""));
        for l in lines {
            let _ = writeln!(out, "{}{l}", " ".repeat(indent));
        }
        if let Some(rm) = &v.remedy {
            let text = format!("computed remedy: {}", rm.summary);
            for l in wrap(&text, WIDTH.saturating_sub(indent).max(30), 0).lines() {
                let _ = writeln!(out, "{}{l}", " ".repeat(indent));
            }
        }
    }
    let _ = writeln!(
        out,
        "indistinguishable [k, αz, αx] around the nominal installation (Theorem 1):"
    );
    let mut cells = vec![vec![
        "  k".to_owned(),
        "αz (°)".to_owned(),
        "αx (°)".to_owned(),
    ]];
    for t in &r.indistinguishable_set {
        cells.push(vec![
            format!("  {}", fixed(Some(t.k), 6)),
            fixed(Some(t.alpha_z_arcmin / 60.0), 3),
            fixed(Some(t.alpha_x_arcmin / 60.0), 3),
        ]);
    }
    out += &columns(&cells, &[true, true, true]);
    out
}

/// The Monte Carlo table: per state, RMS error and RMS σ in one fixed-point
/// format (decimals from the RMS σ), the mean NEES to three decimals.
pub fn montecarlo(s: &crate::montecarlo::Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "odoins montecarlo: {} runs in {:.2} s; a consistent filter's mean NEES lies in [{:.3}, {:.3}], its mean err/σ within ±{:.3} (95 %)",
        s.runs,
        s.wall_s,
        s.nees_interval_95[0],
        s.nees_interval_95[1],
        1.959_964 / (s.runs.max(1) as f64).sqrt()
    );
    let mut cells = vec![
        [
            "state",
            "RMS error",
            "RMS 1σ",
            "mean NEES",
            "mean err/σ",
            "consistent",
        ]
        .map(str::to_owned)
        .to_vec(),
    ];
    for st in &s.states {
        let d = decimals_for(Some(st.rms_sigma));
        cells.push(vec![
            st.state.clone(),
            fixed(Some(st.rms_error), d),
            fixed(Some(st.rms_sigma), d),
            fixed(Some(st.mean_nees), 3),
            fixed(Some(st.mean_normalised_error), 3),
            if st.consistent_95 { "yes" } else { "no" }.to_owned(),
        ]);
    }
    out += &columns(&cells, &[false, true, true, true, true, false]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_show_two_digits_of_sigma() {
        assert_eq!(decimals_for(Some(0.00028)), 5);
        assert_eq!(decimals_for(Some(5.0)), 1);
        assert_eq!(decimals_for(Some(12.0)), 0);
        assert_eq!(decimals_for(None), 4);
        assert_eq!(fixed(Some(-0.00001), 3), "0.000");
        assert_eq!(fixed(Some(1.6045), 3), "1.605");
    }

    #[test]
    fn columns_right_align_numbers() {
        let cells = vec![
            vec!["a".to_owned(), "1.5".to_owned()],
            vec!["bb".to_owned(), "-10.25".to_owned()],
        ];
        assert_eq!(columns(&cells, &[false, true]), "a      1.5\nbb  -10.25\n");
    }

    #[test]
    fn wrap_keeps_lines_short() {
        let w = wrap("one two three four five six", 10, 2);
        assert!(w.lines().all(|l| l.chars().count() <= 10), "{w}");
        assert_eq!(w, "one two\n  three\n  four\n  five six");
    }
}
