//! Integration tests: time histories (`--history`), figures (`--plots`, `odoins plot`)
//! and the tables of `observe` and `run`.

use std::path::PathBuf;

use odoins::cli::{EXIT_BAD_INPUT, EXIT_OK};
use odoins::history::HistoryTable;

use crate::support::odoins;

fn scratch(name: &str) -> PathBuf {
    crate::support::scratch("history", name)
}

fn read_table(path: &std::path::Path) -> HistoryTable {
    let text = std::fs::read_to_string(path).expect("history written");
    HistoryTable::parse(&text, &path.display().to_string()).expect("history parses")
}

fn last(t: &HistoryTable, col: &str) -> f64 {
    let i = t
        .column_index(col)
        .unwrap_or_else(|| panic!("column {col} in {:?}", t.columns));
    t.rows.last().expect("rows")[i]
}

fn svgs(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("plots dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".svg"))
        .collect();
    v.sort();
    v
}

/// `simulate` → `align --history --plots` on the default drive: the last row holds
/// the report's estimates and σ (the same numbers, not just close), there is a row
/// at t = 0 and one per `--history-every-s`, the segment column names the
/// observability pass's segments, and at least 8 figures are written; `odoins plot`
/// on the history draws the same figures byte for byte.
#[test]
fn align_history_ends_at_the_report_and_plots_any_run() {
    let dir = scratch("align");
    let d = dir.display().to_string();
    let (code, _, err) = odoins(&["simulate", "--out", &d, "--quiet"]);
    assert_eq!(code, EXIT_OK, "{err}");
    let (h, r, p) = (dir.join("h.csv"), dir.join("r.json"), dir.join("plots"));
    let (hs, rs, ps) = (
        h.display().to_string(),
        r.display().to_string(),
        p.display().to_string(),
    );
    let imu = format!("{d}/imu.csv");
    let odo = format!("{d}/odo.csv");
    let sensors = format!("{d}/sensors.toml");
    let (code, _, err) = odoins(&[
        "align",
        "--imu",
        &imu,
        "--odo",
        &odo,
        "--sensors",
        &sensors,
        "--history",
        &hs,
        "--history-every-s",
        "2",
        "--plots",
        &ps,
        "--report",
        &rs,
        "--quiet",
    ]);
    assert_eq!(code, EXIT_OK, "{err}");
    let t = read_table(&h);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&r).expect("report")).expect("json");
    let duration = report["input"]["duration_s"].as_f64().expect("duration");
    assert_eq!(
        t.rows.len() as f64,
        duration / 2.0 + 1.0,
        "a row at t = 0 and one every 2 s over {duration} s"
    );
    assert_eq!(t.column("t_s").expect("t_s")[1], 2.0);
    assert_eq!(last(&t, "t_s"), duration);
    let e = &report["estimates"];
    let num = |v: &serde_json::Value| v.as_f64().expect("number");
    let pairs = [
        ("odometer_scale_k", num(&e["odometer_scale_k"])),
        ("odometer_scale_k_sigma", num(&e["sigma_odometer_scale_k"])),
        ("alpha_x_arcmin", num(&e["mounting_arcmin"]["alpha_x"])),
        (
            "alpha_x_sigma_arcmin",
            num(&e["mounting_arcmin"]["sigma_alpha_x"]),
        ),
        ("alpha_z_arcmin", num(&e["mounting_arcmin"]["alpha_z"])),
        ("lever_arm_x_m", num(&e["lever_arm_m"]["x"])),
        ("lever_arm_y_sigma_m", num(&e["lever_arm_m"]["sigma_y"])),
        ("gyro_bias_z_deg_per_h", num(&e["gyro_bias_deg_per_h"]["z"])),
        (
            "gyro_bias_x_sigma_deg_per_h",
            num(&e["gyro_bias_deg_per_h"]["sigma_x"]),
        ),
        ("accel_bias_y_ug", num(&e["accel_bias_ug"]["y"])),
        ("accel_bias_z_sigma_ug", num(&e["accel_bias_ug"]["sigma_z"])),
        ("heading_deg", num(&e["attitude_deg"]["heading"])),
        ("pitch_deg", num(&e["attitude_deg"]["pitch"])),
        ("roll_deg", num(&e["attitude_deg"]["roll"])),
    ];
    for (col, want) in pairs {
        let got = last(&t, col);
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1e-300),
            "{col}: history {got:?}, report {want:?}"
        );
    }
    // The health checks' running values end where the report's do.
    let f = &report["filter"];
    assert_eq!(
        last(&t, "rejected_updates"),
        num(&f["rejected_updates"]),
        "rejected updates"
    );
    assert!((last(&t, "mean_nis") - num(&f["mean_nis"])).abs() < 1e-12);
    let kinds: Vec<String> = report["segments"]
        .as_array()
        .expect("segments")
        .iter()
        .map(|s| s["type"].as_str().expect("type").to_owned())
        .collect();
    assert!(t.segment.iter().any(|s| s == "TYPE1"), "TYPE1 rows");
    assert!(
        t.segment.iter().all(|s| s == "none" || kinds.contains(s)),
        "segment column from the report's segments"
    );
    // The first row is the start: no update yet.
    assert!(t.rows[0][t.column_index("nis").expect("nis")].is_nan());

    let figs = svgs(&p);
    assert!(figs.len() >= 8, "{figs:?}");
    for f in &figs {
        let text = std::fs::read_to_string(p.join(f)).expect("svg");
        assert!(
            text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
            "{f}"
        );
    }
    assert!(
        !figs.iter().any(|f| f.starts_with("errors")),
        "align has no truth"
    );
    // Each figure also as PNG, rasterised from its SVG, where a font exists
    // (the CI machine has DejaVu); the PNG's size is the SVG's at PNG_SCALE.
    if odoins::plot::png_unavailable().is_none() {
        for f in &figs {
            let png = std::fs::read(p.join(f.replace(".svg", ".png"))).expect("png beside svg");
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{f}");
            let width = u32::from_be_bytes(png[16..20].try_into().expect("IHDR width"));
            let text = std::fs::read_to_string(p.join(f)).expect("svg");
            let svg_width: f64 = text
                .split("width=\"")
                .nth(1)
                .and_then(|r| r.split('"').next())
                .and_then(|w| w.parse().ok())
                .expect("svg width");
            assert_eq!(
                f64::from(width),
                (svg_width * f64::from(odoins::plot::PNG_SCALE)).ceil(),
                "{f}"
            );
        }
    }

    let again = dir.join("again");
    let again_s = again.display().to_string();
    let (code, out, err) = odoins(&["plot", &hs, "--out", &again_s]);
    assert_eq!(code, EXIT_OK, "{err}");
    assert!(
        out.contains(&format!("wrote {} figures", figs.len())),
        "{out}"
    );
    for f in &figs {
        assert_eq!(
            std::fs::read(p.join(f)).expect("svg"),
            std::fs::read(again.join(f)).expect("replotted svg"),
            "{f}: `odoins plot` redraws the run's figure"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `run --history --plots`: its report equals `pipeline::run_scenario`'s (the CLI
/// composes the same steps to show progress), the history carries the errors
/// against the truth, whose last values are the report's errors, and the error
/// figures are drawn.
#[test]
fn run_history_has_errors_against_truth() {
    let dir = scratch("run");
    let (h, p, r) = (dir.join("h.csv"), dir.join("p"), dir.join("r.json"));
    let (hs, ps, rs) = (
        h.display().to_string(),
        p.display().to_string(),
        r.display().to_string(),
    );
    let (code, _, err) = odoins(&[
        "run",
        "--history",
        &hs,
        "--plots",
        &ps,
        "--report",
        &rs,
        "--quiet",
    ]);
    assert_eq!(code, EXIT_OK, "{err}");
    let report: odoins::report::Report =
        serde_json::from_str(&std::fs::read_to_string(&r).expect("report")).expect("json");
    let (reference, _) =
        odoins::pipeline::run_scenario(&odoins::stack::sim::Scenario::paper_table1(), 1)
            .expect("runs");
    // Compared as the JSON they print to (serde_json's parsing may differ from
    // Rust's in the last bit, so both go through it).
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&r).expect("report")).expect("json");
    let estimates = serde_json::to_string(&reference.report.estimates).expect("json");
    let errors = serde_json::to_string(&reference.report.errors).expect("json");
    assert_eq!(
        file["estimates"],
        serde_json::from_str::<serde_json::Value>(&estimates).expect("json")
    );
    assert_eq!(
        file["errors"],
        serde_json::from_str::<serde_json::Value>(&errors).expect("json")
    );
    let t = read_table(&h);
    assert_eq!(t.rows.len(), 601);
    let errors = report.errors.expect("run has errors");
    for (col, want) in [
        ("err_odometer_scale_k", errors.odometer_scale_k),
        ("err_alpha_z_arcmin", errors.mounting_arcmin.alpha_z),
        ("err_lever_arm_y_m", errors.lever_arm_m.y),
        ("err_accel_bias_z_ug", errors.accel_bias_ug.z),
    ] {
        let got = last(&t, col);
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1e-12),
            "{col}: {got} vs {want}"
        );
    }
    // For a near-level vehicle φ_U and the heading error are the same angle
    // (on this drive they agree to 1e-5′), so the error columns are of the
    // right epoch and sign.
    let phi_u = last(&t, "err_phi_u_arcmin");
    let dh = errors.attitude_deg.heading * 60.0;
    assert!(
        (phi_u - dh).abs() < 0.05,
        "φ_U {phi_u}′ vs heading error {dh}′"
    );
    let figs = svgs(&p);
    assert!(figs.iter().any(|f| f == "errors_biases.svg"), "{figs:?}");
    assert!(figs.len() >= 10, "{figs:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `observe --history`: one row per epoch of signal means, the segment type beside
/// it; `--report` follows `align`'s conventions (`schema`, `command`, `input`,
/// `segments[].type`); a history interval that is not a whole number of samples
/// is refused.
#[test]
fn observe_history_and_report_follow_the_align_conventions() {
    let dir = scratch("observe");
    let d = dir.display().to_string();
    let (code, _, err) = odoins(&["simulate", "--out", &d, "--quiet"]);
    assert_eq!(code, EXIT_OK, "{err}");
    let (imu, odo) = (format!("{d}/imu.csv"), format!("{d}/odo.csv"));
    let h = dir.join("obs.csv");
    let r = dir.join("obs.json");
    let (hs, rs) = (h.display().to_string(), r.display().to_string());
    let (code, out, err) = odoins(&[
        "observe",
        "--imu",
        &imu,
        "--odo",
        &odo,
        "--history",
        &hs,
        "--history-every-s",
        "5",
        "--report",
        &rs,
    ]);
    assert_eq!(code, EXIT_OK, "{err}");
    assert!(
        out.contains("αz (°)"),
        "indistinguishable set in degrees:\n{out}"
    );
    assert!(
        out.lines()
            .skip_while(|l| !l.starts_with("segments:"))
            .all(|l| l.chars().count() <= 100),
        "lines within 100 columns:\n{out}"
    );
    let t = read_table(&h);
    assert_eq!(t.rows.len(), 120, "600 s / 5 s");
    assert_eq!(t.column("t_s").expect("t")[0], 5.0);
    assert!(t.segment.iter().any(|s| s == "TYPE1"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&r).expect("report")).expect("json");
    assert_eq!(report["schema"], "odoins-observe/1");
    assert_eq!(report["command"], "observe");
    assert_eq!(report["input"]["samples"], 60_000);
    assert!(report["segments"][0]["type"].is_string());
    let verdicts = report["observability"]
        .as_object()
        .expect("verdicts by state");
    assert!(!verdicts.is_empty() && verdicts.values().all(|v| v["verdict"].is_string()));
    assert!(report["indistinguishable_set"][0]["alpha_z_arcmin"].is_number());
    let p = dir.join("p");
    let ps = p.display().to_string();
    let (code, _, err) = odoins(&["plot", &hs, "--out", &ps]);
    assert_eq!(code, EXIT_OK, "{err}");
    assert_eq!(svgs(&p), vec!["signals.svg".to_owned()]);

    let (code, _, err) = odoins(&[
        "observe",
        "--imu",
        &imu,
        "--odo",
        &odo,
        "--history",
        &hs,
        "--history-every-s",
        "0.015",
    ]);
    assert_eq!(code, EXIT_BAD_INPUT, "{err}");
    assert!(err.contains("whole number of samples"), "{err}");
    let (code, _, err) = odoins(&["plot", &imu, "--out", &ps]);
    assert_eq!(code, EXIT_BAD_INPUT, "an IMU file is no history: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `run` table: numbers right-aligned, one fixed-point format per row (no
/// exponents), attitude value, σ and error all in degrees.
#[test]
fn run_table_is_aligned_and_in_one_unit_per_row() {
    let (code, out, err) = odoins(&["run"]);
    assert_eq!(code, EXIT_OK, "{err}");
    let header = out
        .lines()
        .find(|l| l.starts_with("quantity"))
        .expect("table header");
    let rows: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("quantity"))
        .skip(1)
        .take_while(|l| !l.starts_with("mounting αy"))
        .collect();
    assert_eq!(rows.len(), 15, "{out}");
    assert!(rows.iter().any(|r| r.starts_with("heading (°)")), "{out}");
    // Right-aligned: the σ column ends at the same character on every row.
    let end_of = |l: &str, col: &str| {
        let start = header.find(col).expect("column");
        let chars: Vec<char> = l.chars().collect();
        let hs = header[..start].chars().count();
        let mut i = hs;
        while i < chars.len() && chars[i] == ' ' {
            i += 1;
        }
        while i < chars.len() && chars[i] != ' ' {
            i += 1;
        }
        i
    };
    let e0 = end_of(rows[0], "1σ");
    for r in &rows {
        assert_eq!(end_of(r, "1σ"), e0, "σ column right-aligned:\n{out}");
        let numbers: String = r.chars().skip(20).collect();
        assert!(
            !numbers.contains("e-") && !numbers.contains("e0"),
            "no exponents: {r}"
        );
    }
}
