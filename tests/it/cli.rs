//! Integration tests: cli. The `odoins` command line is run in-process through
//! `odoins::cli::run`, which returns the exit code and writes to captured streams.

use std::path::{Path, PathBuf};

use odoins::cli::{EXIT_BAD_INPUT, EXIT_DEGRADED, EXIT_OK};

/// A fresh scratch directory for one test.
pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("odoins-it-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

pub(crate) struct Outcome {
    pub(crate) code: u8,
    pub(crate) out: String,
    pub(crate) err: String,
}

pub(crate) fn odoins(args: &[&str]) -> Outcome {
    let mut out = Vec::new();
    let mut err = Vec::new();
    let argv: Vec<&str> = std::iter::once("odoins")
        .chain(args.iter().copied())
        .collect();
    let code = odoins::cli::run(argv, &mut out, &mut err);
    Outcome {
        code,
        out: String::from_utf8(out).expect("utf-8 stdout"),
        err: String::from_utf8(err).expect("utf-8 stderr"),
    }
}

const IMU_HEADER: &str = "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps";

/// A valid, stationary 1 s IMU log at 100 Hz, one row per line (line 2 = first row).
fn imu_rows() -> Vec<String> {
    (1..=100)
        .map(|k| format!("{:?},0.0,0.0,0.0,0.0,0.0,0.098", k as f64 / 100.0))
        .collect()
}

fn odo_rows() -> Vec<String> {
    (1..=100)
        .map(|k| format!("{:?},0.0,0.0", k as f64 / 100.0))
        .collect()
}

fn write(dir: &Path, name: &str, header: &str, rows: &[String]) -> String {
    crate::support::write_csv(dir, name, header, rows)
        .display()
        .to_string()
}

/// Runs `align` on the given IMU rows (odometer valid) and checks exit code 2, that the
/// message contains every `needle`, and that no report was left behind.
fn bad_imu(test: &str, header: &str, rows: &[String], needles: &[&str]) {
    let dir = scratch(test);
    let imu = write(&dir, "imu.csv", header, rows);
    let odo = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
    expect_bad(&dir, &imu, &odo, &[], needles);
}

fn bad_odo(test: &str, header: &str, rows: &[String], needles: &[&str]) {
    let dir = scratch(test);
    let imu = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
    let odo = write(&dir, "odo.csv", header, rows);
    expect_bad(&dir, &imu, &odo, &[], needles);
}

fn expect_bad(dir: &Path, imu: &str, odo: &str, extra: &[&str], needles: &[&str]) -> String {
    let report = dir.join("report.json");
    let report_s = report.display().to_string();
    let mut args = vec!["align", "--imu", imu, "--odo", odo, "--report", &report_s];
    args.extend_from_slice(extra);
    let r = odoins(&args);
    assert_eq!(r.code, EXIT_BAD_INPUT, "exit code; stderr: {}", r.err);
    for n in needles {
        assert!(
            r.err.contains(n),
            "stderr should contain {n:?}, got: {}",
            r.err
        );
    }
    assert!(
        r.out.is_empty(),
        "nothing on stdout on failure, got {}",
        r.out
    );
    assert!(!report.exists(), "no report may be left behind");
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains("report"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "no temporary report files: {leftovers:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
    r.err
}

#[test]
fn missing_or_renamed_column_is_named() {
    let header = IMU_HEADER.replace("dv_y_mps", "dv_Y_mps");
    bad_imu(
        "renamed",
        &header,
        &imu_rows(),
        &["imu.csv", "line 1", "missing column `dv_y_mps`"],
    );
    let header = "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps";
    let rows: Vec<String> = imu_rows()
        .iter()
        .map(|r| r.rsplit_once(',').expect("row").0.to_owned())
        .collect();
    bad_imu("missing", header, &rows, &["missing column `dv_z_mps`"]);
    bad_odo(
        "odo-missing",
        "t_s,velocity,distance",
        &odo_rows(),
        &["odo.csv", "missing column `speed_mps`"],
    );
}

#[test]
fn text_in_a_number_field_names_line_and_field() {
    let mut rows = imu_rows();
    rows[3] = "0.04,abc,0.0,0.0,0.0,0.0,0.098".to_owned();
    bad_imu(
        "text",
        IMU_HEADER,
        &rows,
        &["imu.csv", "line 5", "field `dtheta_x_rad`", "\"abc\""],
    );
}

#[test]
fn nan_and_inf_are_rejected() {
    let mut rows = imu_rows();
    rows[9] = "0.1,0.0,0.0,0.0,0.0,NaN,0.098".to_owned();
    bad_imu(
        "nan",
        IMU_HEADER,
        &rows,
        &["line 11", "field `dv_y_mps`", "not finite"],
    );
    let mut rows = odo_rows();
    rows[0] = "0.01,inf,0.0".to_owned();
    bad_odo(
        "inf",
        "t_s,speed_mps,dist_m",
        &rows,
        &["odo.csv", "line 2", "field `speed_mps`", "not finite"],
    );
}

#[test]
fn empty_file_and_header_only() {
    bad_imu("empty", "", &[], &["imu.csv", "empty"]);
    bad_imu("header-only", IMU_HEADER, &[], &["imu.csv", "no data rows"]);
    bad_odo(
        "odo-header-only",
        "t_s,speed_mps,dist_m",
        &[],
        &["odo.csv", "no data rows"],
    );
}

#[test]
fn wrong_number_of_fields_is_malformed_csv() {
    let mut rows = imu_rows();
    rows[6] = "0.07,0.0,0.0".to_owned();
    bad_imu(
        "fields",
        IMU_HEADER,
        &rows,
        &["imu.csv", "line 8", "malformed CSV"],
    );
}

#[test]
fn non_monotonic_and_duplicated_timestamps() {
    let mut rows = imu_rows();
    rows.swap(20, 21);
    bad_imu(
        "swapped",
        IMU_HEADER,
        &rows,
        &["imu.csv", "line 23", "field `t_s`", "not after"],
    );
    let mut rows = odo_rows();
    rows[30] = rows[29].clone();
    bad_odo(
        "dup",
        "t_s,speed_mps,dist_m",
        &rows,
        &["odo.csv", "line 32", "not after"],
    );
}

#[test]
fn gaps_are_rejected() {
    // 0.6 s without IMU rows: longer than the 0.5 s bridged by default.
    let mut rows = imu_rows();
    rows.drain(40..99);
    bad_imu("gap", IMU_HEADER, &rows, &["imu.csv", "line 42", "gap of"]);
}

#[test]
fn time_ranges_that_do_not_overlap() {
    let rows: Vec<String> = (1..=100)
        .map(|k| format!("{:?},0.0,0.0", 50.0 + k as f64 / 100.0))
        .collect();
    bad_odo(
        "overlap",
        "t_s,speed_mps,dist_m",
        &rows,
        &["imu.csv", "odo.csv", "do not overlap"],
    );
}

#[test]
fn implausible_magnitudes_suggest_the_unit_mistake() {
    // 0.5 rad per 10 ms = 50 rad/s: deg/s (≈ 2865 °/s?) or simply deg given as rad.
    let mut rows = imu_rows();
    rows[12] = "0.13,0.0,0.0,0.5,0.0,0.0,0.098".to_owned();
    bad_imu(
        "rate",
        IMU_HEADER,
        &rows,
        &["line 14", "angular rate", "deg/s given as rad/s"],
    );
    let mut rows = imu_rows();
    rows[12] = "0.13,0.0,0.0,0.0,0.0,0.0,9.8".to_owned();
    bad_imu("force", IMU_HEADER, &rows, &["line 14", "specific force"]);
    // Rates: 57.3 "rad/s" is 57.3 deg/s given in the wrong unit.
    let dir = scratch("rate-file");
    let rows: Vec<String> = (1..=100)
        .map(|k| format!("{:?},0.0,0.0,57.3,0.0,0.0,9.8", k as f64 / 100.0))
        .collect();
    let imu = write(
        &dir,
        "imu.csv",
        "t_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2",
        &rows,
    );
    let odo = write(
        &dir,
        "odo.csv",
        "t_s,speed_mps",
        &odo_rows()
            .iter()
            .map(|r| r.rsplit_once(',').expect("row").0.to_owned())
            .collect::<Vec<_>>(),
    );
    expect_bad(
        &dir,
        &imu,
        &odo,
        &[],
        &["line 2", "gyro_x_radps", "57.3", "deg/s given as rad/s"],
    );
    let mut rows = odo_rows();
    rows[50] = "0.51,120.0,0.0".to_owned();
    bad_odo(
        "speed",
        "t_s,speed_mps,dist_m",
        &rows,
        &["odo.csv", "line 52", "speed", "km/h"],
    );
}

#[test]
fn bad_axes_unreadable_files_and_bad_sensors_file() {
    let dir = scratch("misc");
    let imu = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
    let odo = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
    expect_bad(
        &dir,
        &imu,
        &odo,
        &["--imu-axes", "rfd"],
        &["rfd", "left-handed"],
    );

    let dir = scratch("misc2");
    let imu = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
    let odo = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
    let missing = dir.join("nope.csv").display().to_string();
    expect_bad(&dir, &missing, &odo, &[], &["nope.csv"]);

    let dir = scratch("misc3");
    let imu2 = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
    let odo2 = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
    let sensors = dir.join("sensors.toml");
    std::fs::write(
        &sensors,
        "[location]\nlat_deg = 45.0\nlon_deg = 126.0\nheight_m = 0.0\nlatitude = 3\n",
    )
    .expect("write");
    let s = sensors.display().to_string();
    expect_bad(
        &dir,
        &imu2,
        &odo2,
        &["--sensors", &s],
        &["sensors.toml", "latitude"],
    );
    let _ = (imu, odo);
}

#[test]
fn usage_errors_exit_2_and_help_exits_0() {
    let r = odoins(&["align", "--imu", "x.csv"]);
    assert_eq!(r.code, EXIT_BAD_INPUT, "{}", r.err);
    assert!(r.err.contains("--odo"), "{}", r.err);
    let r = odoins(&["--help"]);
    assert_eq!(r.code, EXIT_OK);
    assert!(r.out.contains("montecarlo"), "{}", r.out);
}

#[test]
fn scenario_print_default_round_trips() {
    let r = odoins(&["scenario", "--print-default"]);
    assert_eq!(r.code, EXIT_OK);
    let sc = odoins_sim::Scenario::from_toml_str(&r.out).expect("the printed default parses");
    assert_eq!(sc, odoins_sim::Scenario::paper_table1());
}

#[test]
fn bad_scenario_file_exits_2_naming_the_key() {
    let dir = scratch("scenario");
    let p = dir.join("s.toml");
    let text = odoins_sim::Scenario::PAPER_TABLE1_TOML
        .replace("rate_hz = 100.0", "rate_hz = 100.0\nrate_khz = 3");
    std::fs::write(&p, text).expect("write");
    let ps = p.display().to_string();
    let report = dir.join("r.json");
    let rs = report.display().to_string();
    let r = odoins(&["run", "--config", &ps, "--report", &rs]);
    assert_eq!(r.code, EXIT_BAD_INPUT, "{}", r.err);
    assert!(
        r.err.contains("s.toml") && r.err.contains("rate_khz"),
        "{}",
        r.err
    );
    assert!(!report.exists());
    let _ = std::fs::remove_dir_all(dir);
}

/// A hand-written checker of the documented report schema (README, "CLI and report").
fn check_report_schema(v: &serde_json::Value, with_truth: bool) {
    use serde_json::Value;
    let obj = |v: &Value, path: &str| -> serde_json::Map<String, Value> {
        v.as_object()
            .unwrap_or_else(|| panic!("{path} must be an object: {v}"))
            .clone()
    };
    let num = |o: &serde_json::Map<String, Value>, key: &str, path: &str| {
        let x = o.get(key).unwrap_or_else(|| panic!("{path}.{key} missing"));
        assert!(
            x.as_f64().is_some_and(f64::is_finite),
            "{path}.{key} must be a finite number: {x}"
        );
    };
    let top = obj(v, "report");
    assert_eq!(top["schema"], "odoins-report/1");
    for key in [
        "command",
        "input",
        "estimates",
        "pre_calibration",
        "segments",
        "observability",
        "indistinguishable_set",
        "filter",
        "timings",
    ] {
        assert!(top.contains_key(key), "report.{key} missing");
    }
    let check_estimates = |e: &Value, path: &str, sigma: bool| {
        let e = obj(e, path);
        num(&e, "odometer_scale_k", path);
        let m = obj(&e["mounting_arcmin"], &format!("{path}.mounting_arcmin"));
        num(&m, "alpha_x", "mounting_arcmin");
        num(&m, "alpha_z", "mounting_arcmin");
        assert!(m["alpha_y"].is_null(), "alpha_y must be null");
        assert!(
            m["alpha_y_reason"]
                .as_str()
                .is_some_and(|s| s.contains("unobservable"))
        );
        for vec in ["lever_arm_m", "gyro_bias_deg_per_h", "accel_bias_ug"] {
            let o = obj(&e[vec], vec);
            for axis in ["x", "y", "z"] {
                num(&o, axis, vec);
                if sigma {
                    num(&o, &format!("sigma_{axis}"), vec);
                } else {
                    assert!(
                        !o.contains_key(&format!("sigma_{axis}")),
                        "{path}.{vec} has no σ"
                    );
                }
            }
        }
        let a = obj(&e["attitude_deg"], "attitude_deg");
        for k in ["pitch", "roll", "heading"] {
            num(&a, k, "attitude_deg");
            if sigma {
                num(&a, &format!("sigma_{k}"), "attitude_deg");
            }
        }
        if sigma {
            num(&e, "sigma_odometer_scale_k", path);
            num(&m, "sigma_alpha_x", "mounting_arcmin");
            num(&m, "sigma_alpha_z", "mounting_arcmin");
        }
    };
    check_estimates(&top["estimates"], "estimates", true);
    let p = obj(&top["pre_calibration"], "pre_calibration");
    for k in [
        "odometer_scale_k",
        "alpha_x_arcmin",
        "alpha_z_arcmin",
        "sigma_odometer_scale_k",
    ] {
        num(&p, k, "pre_calibration");
    }
    let segs = top["segments"].as_array().expect("segments is an array");
    assert!(!segs.is_empty());
    for s in segs {
        let s = obj(s, "segment");
        assert!(
            ["TYPE1", "TYPE2", "TYPE3"].contains(&s["type"].as_str().expect("type is a string"))
        );
        num(&s, "start_s", "segment");
        num(&s, "end_s", "segment");
        assert!(s["end_s"].as_f64() >= s["start_s"].as_f64());
    }
    let obs = obj(&top["observability"], "observability");
    for state in ["k", "alpha_x", "alpha_z", "l_x", "l_y", "l_z"] {
        let v = obj(
            obs.get(state)
                .unwrap_or_else(|| panic!("observability.{state} missing")),
            state,
        );
        assert!(
            v["verdict"].is_string() && v["reason"].is_string(),
            "{state}: {v:?}"
        );
    }
    let set = top["indistinguishable_set"].as_array().expect("array");
    assert_eq!(set.len(), 4);
    // The set is built around the estimate: its first member is the estimate itself.
    let est = &top["estimates"];
    let close = |a: &serde_json::Value, b: &serde_json::Value| {
        let (a, b) = (a.as_f64().expect("number"), b.as_f64().expect("number"));
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    };
    assert!(close(&set[0]["k"], &est["odometer_scale_k"]), "{set:?}");
    assert!(
        close(
            &set[0]["alpha_x_arcmin"],
            &est["mounting_arcmin"]["alpha_x"]
        ),
        "{set:?}"
    );
    assert!(
        close(
            &set[0]["alpha_z_arcmin"],
            &est["mounting_arcmin"]["alpha_z"]
        ),
        "{set:?}"
    );
    for t in set {
        let t = obj(t, "triple");
        for k in ["k", "alpha_z_arcmin", "alpha_x_arcmin"] {
            num(&t, k, "indistinguishable_set");
        }
    }
    let t = obj(&top["timings"], "timings");
    num(&t, "total_ms", "timings");
    if with_truth {
        check_estimates(&top["truth"], "truth", false);
        check_estimates(&top["errors"], "errors", false);
    } else {
        assert!(
            !top.contains_key("truth") && !top.contains_key("errors"),
            "align reads no truth"
        );
    }
}

#[test]
fn default_run_prints_the_table_and_a_valid_report() {
    let dir = scratch("run");
    let report = dir.join("report.json");
    let rs = report.display().to_string();
    let r = odoins(&["run", "--report", &rs]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    for needle in [
        "odometer scale k",
        "mounting αx",
        "lever arm z",
        "heading",
        "paper",
        "0.01 %",
        "0.5′",
    ] {
        assert!(r.out.contains(needle), "table lacks {needle:?}:\n{}", r.out);
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report written"))
            .expect("JSON");
    check_report_schema(&v, true);
    // The paper's drive calibrates the odometer: the error must be inside the paper's
    // accuracy (k 0.01 %, mounting 1′) and inside 4σ of the filter's own claim.
    let e = &v["errors"];
    let est = &v["estimates"];
    let dk = e["odometer_scale_k"].as_f64().expect("number");
    assert!(dk.abs() < 1e-4, "k error {dk}");
    assert!(dk.abs() < 4.0 * est["sigma_odometer_scale_k"].as_f64().expect("number"));
    for a in ["alpha_x", "alpha_z"] {
        let d = e["mounting_arcmin"][a].as_f64().expect("number");
        assert!(d.abs() < 1.0, "{a} error {d}′");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A JSON report written by the command line.
pub(crate) fn read_report(path: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report")).expect("JSON")
}

/// `odoins run --config CONFIG --seed SEED` and `odoins align` on the files `simulate`
/// wrote into `dir`, both with `--report`; returns the two reports.
fn run_and_align(dir: &Path, config: &str, seed: &str) -> (serde_json::Value, serde_json::Value) {
    let p = |f: &str| dir.join(f).display().to_string();
    let (run_json, align_json) = (p("run.json"), p("align.json"));
    let r = odoins(&[
        "run", "--seed", seed, "--config", config, "--report", &run_json, "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let r = odoins(&[
        "align",
        "--imu",
        &p("imu.csv"),
        "--odo",
        &p("odo.csv"),
        "--sensors",
        &p("sensors.toml"),
        "--report",
        &align_json,
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    (read_report(&run_json), read_report(&align_json))
}

#[test]
fn simulate_then_align_equals_run_bit_for_bit() {
    let dir = scratch("roundtrip");
    let d = dir.display().to_string();
    let r = odoins(&["simulate", "--seed", "7", "--out", &d, "--quiet"]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    for f in [
        "imu.csv",
        "odo.csv",
        "truth.csv",
        "truth.json",
        "scenario.toml",
        "sensors.toml",
    ] {
        assert!(dir.join(f).exists(), "{f} written");
    }
    let config = dir.join("scenario.toml").display().to_string();
    let (run, align) = run_and_align(&dir, &config, "7");
    check_report_schema(&align, false);
    // Same estimates, σ, pre-calibration and segments: compared as JSON values, which hold
    // the shortest round-trip representation of every f64, so equality is bit equality.
    for key in [
        "estimates",
        "pre_calibration",
        "segments",
        "observability",
        "indistinguishable_set",
        "filter",
    ] {
        assert_eq!(
            run[key], align[key],
            "{key} differs between run and simulate→align"
        );
    }
    assert_eq!(run["input"]["samples"], align["input"]["samples"]);
    assert_eq!(align["input"]["imu_resampled"], false);
    assert_eq!(align["input"]["odo_resampled"], false);
    let _ = std::fs::remove_dir_all(dir);
}

/// A drive longer than the coarse alignment's window (the default loop twice, 1200 s):
/// `align` streaming its files still equals `run` on the in-memory drive bit for bit,
/// the coarse alignment stops at `COARSE_WINDOW_S`, and the estimates stay within 3σ.
#[test]
fn a_drive_longer_than_the_coarse_window_streams_bit_for_bit() {
    let dir = scratch("long");
    let p = |f: &str| dir.join(f).display().to_string();
    let mut sc = odoins_sim::Scenario::paper_table1();
    let one_loop = sc.segments.clone();
    sc.segments.extend(one_loop);
    sc.name = "paper_table1_x2".to_owned();
    let duration_s: f64 = sc.segments.iter().map(|s| s.duration_s).sum();
    assert!(
        duration_s > 1.5 * odoins_filter::COARSE_WINDOW_S,
        "{duration_s}"
    );
    std::fs::write(dir.join("long.toml"), sc.to_toml_string()).expect("write");
    let d = dir.display().to_string();
    let r = odoins(&[
        "simulate",
        "--config",
        &p("long.toml"),
        "--out",
        &d,
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let (run, align) = run_and_align(&dir, &p("long.toml"), "1");
    for key in ["estimates", "pre_calibration", "segments", "filter"] {
        assert_eq!(run[key], align[key], "{key} differs between run and align");
    }
    // The coarse alignment used the first window only (the pipeline, in memory).
    let (outcome, _) = odoins::pipeline::run_scenario(&sc, 1).expect("runs");
    let coarse = outcome.align.coarse.expect("self-contained start");
    assert!(
        (coarse.duration_s - odoins_filter::COARSE_WINDOW_S).abs() <= 1.0,
        "coarse alignment over {} s",
        coarse.duration_s
    );
    let att = &run["errors"]["attitude_deg"];
    let est = &run["estimates"]["attitude_deg"];
    for a in ["pitch", "roll", "heading"] {
        let (e, s) = (
            att[a].as_f64().expect("error"),
            est[&format!("sigma_{a}")].as_f64().expect("σ"),
        );
        assert!(e.abs() < 3.0 * s, "{a}: error {e}° vs σ {s}°");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The files `simulate` writes read back to exactly the drive the simulator produced
/// (the CSV floats round-trip; the odometer shares the IMU epochs, so nothing is resampled).
#[test]
fn simulated_files_read_back_exactly() {
    use odoins::io::{ReadOptions, parse_sensors, read_drive};
    let dir = scratch("readback");
    let mut sc = odoins_sim::Scenario::paper_table1();
    sc.segments.truncate(3);
    let sim = odoins_sim::simulate(&sc, 7).expect("simulate");
    odoins::cli::write_simulation(&dir, &sc, &sim).expect("write");
    let a = odoins::pipeline::drive_from_sim(&sim);
    let p = |f: &str| dir.join(f).display().to_string();
    let b = read_drive(&p("imu.csv"), &p("odo.csv"), &ReadOptions::default())
        .expect("reads")
        .to_drive()
        .expect("store");
    assert_eq!(a, b, "the drive read from files equals the simulated drive");
    let text = std::fs::read_to_string(dir.join("sensors.toml")).expect("sensors.toml");
    assert_eq!(
        parse_sensors(&text, "sensors.toml").expect("parses"),
        odoins::pipeline::sensors_for_scenario(&sc)
    );
    let _ = std::fs::remove_dir_all(dir);
}

fn read_columns(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("readable CSV");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
        .collect();
    (header, rows)
}

/// The recorded-data path on a known drive: the simulated IMU rewritten as rates in
/// forward-right-down axes, and the odometer as a cumulative distance at 83 Hz with
/// timestamp jitter (asynchronous to the IMU). `align` must resample both and still
/// calibrate to the paper's accuracy, agreeing with `run` on the same seed within σ.
#[test]
fn align_handles_rates_frd_axes_and_an_asynchronous_jittery_odometer() {
    let dir = scratch("async");
    let d = dir.display().to_string();
    assert_eq!(
        odoins(&["simulate", "--seed", "3", "--out", &d, "--quiet"]).code,
        EXIT_OK
    );
    let (_, imu) = read_columns(&dir.join("imu.csv"));
    let (_, odo) = read_columns(&dir.join("odo.csv"));
    let dt = 0.01;
    // Rates: each increment's mean rate, stamped at the middle of its interval.
    crate::support::write_frd_rates(&dir, &imu, dt);
    // Odometer: cumulative distance (piecewise linear between IMU epochs) at 83 Hz ± 1.5 ms.
    let mut cum = vec![(0.0, 0.0)];
    for r in &odo {
        let last = cum.last().expect("non-empty").1;
        cum.push((r[0], last + r[2]));
    }
    let mut s = String::from("time,cum_dist_m\n");
    let mut j = 0usize;
    let end = cum.last().expect("non-empty").0;
    for i in 0.. {
        let t = f64::from(i) / 83.0 + 0.0015 * ((f64::from(i) * 1.3).sin());
        if t > end {
            break;
        }
        if t < 0.0 {
            continue;
        }
        while cum[j + 1].0 < t {
            j += 1;
        }
        let (t0, d0) = cum[j];
        let (t1, d1) = cum[j + 1];
        s += &format!("{t:?},{:?}\n", d0 + (t - t0) / (t1 - t0) * (d1 - d0));
    }
    std::fs::write(dir.join("odo_83hz.csv"), s).expect("write");

    let p = |f: &str| dir.join(f).display().to_string();
    let (run_json, align_json) = (p("run.json"), p("align.json"));
    let r = odoins(&["run", "--seed", "3", "--report", &run_json, "--quiet"]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let r = odoins(&[
        "align",
        "--imu",
        &p("imu_frd.csv"),
        "--odo",
        &p("odo_83hz.csv"),
        "--imu-axes",
        "frd",
        "--time-column",
        "time",
        "--sensors",
        &p("sensors.toml"),
        "--report",
        &align_json,
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let (run, align) = (read_report(&run_json), read_report(&align_json));
    check_report_schema(&align, false);
    assert_eq!(align["input"]["imu_resampled"], true);
    assert_eq!(align["input"]["odo_resampled"], true);
    let num = |v: &serde_json::Value| v.as_f64().expect("number");
    let (ea, er) = (&align["estimates"], &run["estimates"]);
    let truth = &run["truth"];
    let dk = num(&ea["odometer_scale_k"]) - num(&truth["odometer_scale_k"]);
    assert!(dk.abs() < 1e-4, "k error {dk} beyond the paper's 0.01 %");
    let dk_run = num(&ea["odometer_scale_k"]) - num(&er["odometer_scale_k"]);
    assert!(
        dk_run.abs() < num(&er["sigma_odometer_scale_k"]),
        "k differs from run by {dk_run}"
    );
    for a in ["alpha_x", "alpha_z"] {
        let e = num(&ea["mounting_arcmin"][a]) - num(&truth["mounting_arcmin"][a]);
        assert!(e.abs() < 1.0, "{a} error {e}′");
    }
    for axis in ["x", "y", "z"] {
        let e = num(&ea["lever_arm_m"][axis]) - num(&truth["lever_arm_m"][axis]);
        assert!(e.abs() < 0.1, "lever {axis} error {e} m");
    }
    for (k, tol_arcmin) in [("pitch", 0.1), ("roll", 0.1)] {
        let e = (num(&ea["attitude_deg"][k]) - num(&truth["attitude_deg"][k])) * 60.0;
        assert!(e.abs() < tol_arcmin, "{k} error {e}′");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// An IMU read with the wrong axes: FRD rates read as FLU (x kept, y and z
/// reversed: the IMU turned 180° about x). An upside-down IMU is a model the
/// filter fits exactly, so every innovation check passes; the tilt check is
/// what refuses the result.
#[test]
fn an_imu_read_upside_down_fails_the_tilt_check() {
    let dir = scratch("upside-down");
    let d = dir.display().to_string();
    assert_eq!(
        odoins(&["simulate", "--seed", "3", "--out", &d, "--quiet"]).code,
        EXIT_OK
    );
    let (_, imu) = read_columns(&dir.join("imu.csv"));
    crate::support::write_frd_rates(&dir, &imu, 0.01);
    // The odometer file on the same time column name as the rates' file.
    let odo = std::fs::read_to_string(dir.join("odo.csv")).expect("odo.csv");
    let odo = odo.replacen("t_s,", "time,", 1);
    std::fs::write(dir.join("odo_time.csv"), odo).expect("write");
    let p = |f: &str| dir.join(f).display().to_string();
    let report = p("flu.json");
    let r = odoins(&[
        "align",
        "--imu",
        &p("imu_frd.csv"),
        "--odo",
        &p("odo_time.csv"),
        "--imu-axes",
        "flu",
        "--time-column",
        "time",
        "--sensors",
        &p("sensors.toml"),
        "--report",
        &report,
        "--quiet",
    ]);
    let v = read_report(&report);
    let failed: Vec<&str> = v["health"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .filter(|c| c["passed"] == false)
        .map(|c| c["name"].as_str().expect("name"))
        .collect();
    eprintln!(
        "FRD read as FLU: exit {}, roll {}°, failed {failed:?}",
        r.code, v["estimates"]["attitude_deg"]["roll"]
    );
    assert_eq!(r.code, EXIT_DEGRADED, "{}", r.err);
    assert_eq!(v["health"]["status"], "failed");
    assert!(failed.contains(&"level_attitude_plausible"), "{failed:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn montecarlo_summarises_seeded_runs() {
    let dir = scratch("mc");
    let rep = dir.join("mc.json");
    let rs = rep.display().to_string();
    let r = odoins(&["montecarlo", "--runs", "10", "--jobs", "2", "--report", &rs]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    assert!(
        r.out.contains("mean NEES") && r.out.contains("heading"),
        "{}",
        r.out
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).expect("summary")).expect("JSON");
    assert_eq!(v["runs"], 10);
    let states = v["states"].as_array().expect("states");
    assert_eq!(states.len(), 15);
    for s in states {
        let (e, sigma, nees) = (
            s["rms_error"].as_f64().expect("number"),
            s["rms_sigma"].as_f64().expect("number"),
            s["mean_nees"].as_f64().expect("number"),
        );
        assert!(e.is_finite() && sigma > 0.0 && nees.is_finite(), "{s}");
    }
    let k = &states[0];
    assert_eq!(k["state"], "k");
    assert!(k["rms_error"].as_f64().expect("number") < 1e-4, "{k}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Never a panic: 300 seeded random corruptions of a valid pair of files (a field
/// replaced by junk, a line dropped, duplicated or swapped, the file cut mid-line) all end
/// in an exit code with a message; input errors (2) name the corrupted file.
#[test]
fn random_corruptions_never_panic() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2018);
    let junk = [
        "", "x", "nan", "-inf", "1e400", "-", "0x10", "1,2", "\"", "1.0.0", "९",
    ];
    let dir = scratch("fuzz");
    for case in 0..300 {
        let (mut imu, mut odo) = (imu_rows(), odo_rows());
        let target_imu = rng.random_bool(0.5);
        let rows = if target_imu { &mut imu } else { &mut odo };
        crate::support::corrupt_rows(rows, &mut rng, &junk);
        let imu_p = write(&dir, "imu.csv", IMU_HEADER, &imu);
        let odo_p = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo);
        let r = odoins(&["align", "--imu", &imu_p, "--odo", &odo_p, "--quiet"]);
        assert!(r.code <= 2, "case {case}: exit code {}", r.code);
        if r.code != EXIT_OK {
            assert!(
                r.err.starts_with("odoins: error: "),
                "case {case}: {}",
                r.err
            );
        }
        if r.code == EXIT_BAD_INPUT && !r.err.contains("overlap") {
            let name = if target_imu { "imu.csv" } else { "odo.csv" };
            assert!(
                r.err.contains(name),
                "case {case}: message should name {name}: {}",
                r.err
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// One bad input of the corpus: a name, the IMU and odometer file contents (`None`:
/// the valid default), extra arguments, and what the message must contain.
struct Bad {
    name: &'static str,
    imu: Option<Vec<u8>>,
    odo: Option<Vec<u8>>,
    extra: Vec<String>,
    needles: Vec<&'static str>,
}

fn csv_bytes(header: &str, rows: &[String]) -> Vec<u8> {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        s += r;
        s.push('\n');
    }
    s.into_bytes()
}

fn imu_with(f: impl Fn(&mut Vec<String>)) -> Option<Vec<u8>> {
    let mut rows = imu_rows();
    f(&mut rows);
    Some(csv_bytes(IMU_HEADER, &rows))
}

fn odo_with(f: impl Fn(&mut Vec<String>)) -> Option<Vec<u8>> {
    let mut rows = odo_rows();
    f(&mut rows);
    Some(csv_bytes("t_s,speed_mps,dist_m", &rows))
}

fn imu_rows_timed(t: impl Fn(usize) -> String) -> Vec<String> {
    (1..=100)
        .map(|k| format!("{},0.0,0.0,0.0,0.0,0.0,0.098", t(k)))
        .collect()
}

fn bad(
    name: &'static str,
    imu: Option<Vec<u8>>,
    odo: Option<Vec<u8>>,
    needles: &[&'static str],
) -> Bad {
    Bad {
        name,
        imu,
        odo,
        extra: Vec::new(),
        needles: needles.to_vec(),
    }
}

fn bad_args(name: &'static str, extra: &[&str], needles: &[&'static str]) -> Bad {
    Bad {
        name,
        imu: None,
        odo: None,
        extra: extra.iter().map(|s| (*s).to_owned()).collect(),
        needles: needles.to_vec(),
    }
}

/// The corpus of bad inputs: every one exits 2 naming the file (and line and field
/// where there is one), writes nothing on stdout and leaves no report behind.
#[test]
fn a_corpus_of_bad_inputs_exits_2_naming_the_problem() {
    let sensors = |name: &'static str, text: &'static str, needles: &[&'static str]| {
        let mut b = bad_args(name, &[], needles);
        b.extra = vec!["--sensors".into(), format!("@{text}")];
        b
    };
    let mut corpus = vec![
        bad("empty", Some(Vec::new()), None, &["imu.csv", "empty"]),
        bad(
            "header-only",
            Some(csv_bytes(IMU_HEADER, &[])),
            None,
            &["imu.csv", "no data rows"],
        ),
        bad(
            "blank-lines-only",
            Some(b"\n\n \n".to_vec()),
            None,
            &["imu.csv", "empty"],
        ),
        bad(
            "utf16-le",
            Some(b"\xFF\xFEt\0_\0s\0".to_vec()),
            None,
            &["imu.csv", "line 1", "UTF-16"],
        ),
        bad(
            "utf16-be",
            Some(b"\xFE\xFF\0t\0_\0s".to_vec()),
            None,
            &["imu.csv", "UTF-16"],
        ),
        bad(
            "utf16-no-bom",
            Some(b"t\0_\0s\0,\0".to_vec()),
            None,
            &["imu.csv", "line 1", "NUL"],
        ),
        bad(
            "binary",
            Some((0u8..=255).cycle().take(5000).collect()),
            None,
            &["imu.csv"],
        ),
        bad(
            "long-line",
            Some(vec![b'1'; 20_000]),
            None,
            &["imu.csv", "line 1", "longer than"],
        ),
        bad(
            "no-newline",
            Some("1,".repeat(1 << 19).into_bytes()),
            None,
            &["imu.csv", "longer than"],
        ),
        bad(
            "field-too-long",
            imu_with(|r| r[4] = format!("0.05,{},0.0,0.0,0.0,0.0,0.098", "1".repeat(100))),
            None,
            &["imu.csv", "line 6", "dtheta_x_rad", "…"],
        ),
        bad(
            "text",
            imu_with(|r| r[3] = "0.04,abc,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["imu.csv", "line 5", "field `dtheta_x_rad`", "\"abc\""],
        ),
        bad(
            "nan",
            imu_with(|r| r[9] = "0.1,0.0,0.0,0.0,0.0,NaN,0.098".into()),
            None,
            &["line 11", "field `dv_y_mps`", "not finite"],
        ),
        bad(
            "inf",
            imu_with(|r| r[9] = "0.1,0.0,0.0,0.0,0.0,inf,0.098".into()),
            None,
            &["line 11", "not finite"],
        ),
        bad(
            "minus-inf",
            imu_with(|r| r[9] = "0.1,0.0,0.0,0.0,-inf,0.0,0.098".into()),
            None,
            &["line 11", "dv_x_mps", "not finite"],
        ),
        bad(
            "overflow",
            imu_with(|r| r[9] = "0.1,1e400,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["line 11", "not finite"],
        ),
        bad(
            "hex",
            imu_with(|r| r[9] = "0.1,0x10,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["line 11", "\"0x10\""],
        ),
        bad(
            "extra-field",
            imu_with(|r| r[6] = "0.07,0.0,0.0,0.0,0.0,0.0,0.098,1".into()),
            None,
            &["imu.csv", "line 8", "malformed CSV"],
        ),
        bad(
            "few-fields",
            imu_with(|r| r[6] = "0.07,0.0,0.0".into()),
            None,
            &["imu.csv", "line 8", "malformed CSV"],
        ),
        bad(
            "unclosed-quote",
            imu_with(|r| r[6] = "0.07,\"0.0,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["imu.csv", "line 8", "quoted"],
        ),
        bad(
            "empty-field",
            imu_with(|r| r[6] = "0.07,,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["imu.csv", "line 8", "dtheta_x_rad"],
        ),
        bad(
            "time-nan",
            imu_with(|r| r[6] = "nan,0.0,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["imu.csv", "line 8", "t_s"],
        ),
        bad(
            "dup-column",
            Some(csv_bytes(
                &format!("{IMU_HEADER},dv_z_mps"),
                &imu_rows()
                    .iter()
                    .map(|r| format!("{r},0.0"))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["imu.csv", "dv_z_mps", "more than once"],
        ),
        bad(
            "dup-time",
            Some(csv_bytes(
                &format!("t_s,{IMU_HEADER}"),
                &imu_rows()
                    .iter()
                    .map(|r| format!("0.0,{r}"))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["imu.csv", "t_s", "more than once"],
        ),
        bad(
            "renamed",
            Some(csv_bytes(
                &IMU_HEADER.replace("dv_y_mps", "dv_Y_mps"),
                &imu_rows(),
            )),
            None,
            &["imu.csv", "line 1", "missing column `dv_y_mps`"],
        ),
        bad(
            "time-only",
            Some(csv_bytes(
                "t_s",
                &(1..=100)
                    .map(|k| format!("{}", k as f64 / 100.0))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["imu.csv", "missing column"],
        ),
        bad(
            "swapped",
            imu_with(|r| r.swap(20, 21)),
            None,
            &["imu.csv", "line 23", "field `t_s`", "not after"],
        ),
        bad(
            "dup-stamp",
            imu_with(|r| r[30] = r[29].clone()),
            None,
            &["imu.csv", "line 32", "not after"],
        ),
        bad(
            "backwards",
            imu_with(|r| r[50] = "0.2,0.0,0.0,0.0,0.0,0.0,0.098".into()),
            None,
            &["imu.csv", "line 52", "not after"],
        ),
        bad(
            "gap",
            imu_with(|r| {
                r.drain(40..99);
            }),
            None,
            &["imu.csv", "line 42", "gap of"],
        ),
        bad(
            "ms",
            Some(csv_bytes(
                IMU_HEADER,
                &imu_rows_timed(|k| format!("{}", k * 10)),
            )),
            None,
            &["imu.csv", "t_s", "milliseconds"],
        ),
        bad(
            "us",
            Some(csv_bytes(
                IMU_HEADER,
                &imu_rows_timed(|k| format!("{}", k * 10_000)),
            )),
            None,
            &["imu.csv", "microseconds"],
        ),
        bad(
            "ns",
            Some(csv_bytes(
                IMU_HEADER,
                &imu_rows_timed(|k| {
                    format!("{}", 1_700_000_000_000_000_000u64 + k as u64 * 10_000_000)
                }),
            )),
            None,
            &["imu.csv", "nanoseconds"],
        ),
        bad(
            "one-hz",
            Some(csv_bytes(IMU_HEADER, &imu_rows_timed(|k| format!("{k}")))),
            None,
            &["imu.csv", "median sample interval"],
        ),
        bad(
            "rate",
            imu_with(|r| r[12] = "0.13,0.0,0.0,0.5,0.0,0.0,0.098".into()),
            None,
            &["line 14", "angular rate", "deg/s given as rad/s"],
        ),
        bad(
            "force",
            imu_with(|r| r[12] = "0.13,0.0,0.0,0.0,0.0,0.0,9.8".into()),
            None,
            &["line 14", "specific force"],
        ),
        bad(
            "accel-in-g",
            Some(csv_bytes(
                IMU_HEADER,
                &(1..=100)
                    .map(|k| format!("{:?},0.0,0.0,0.0,0.0,0.0,0.01", k as f64 / 100.0))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["imu.csv", "dv_z_mps", "in g instead of m/s²"],
        ),
        bad(
            "no-gravity",
            Some(csv_bytes(
                IMU_HEADER,
                &(1..=100)
                    .map(|k| format!("{:?},0.0,0.0,0.0,0.0,0.0,0.0", k as f64 / 100.0))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["imu.csv", "gravity"],
        ),
        bad(
            "one-row",
            Some(csv_bytes(IMU_HEADER, &imu_rows()[..1])),
            None,
            &["imu.csv", "at least 2 data rows"],
        ),
        bad(
            "rates-deg",
            Some(csv_bytes(
                "t_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2",
                &(1..=100)
                    .map(|k| format!("{:?},0.0,0.0,57.3,0.0,0.0,9.8", k as f64 / 100.0))
                    .collect::<Vec<_>>(),
            )),
            None,
            &["line 2", "gyro_x_radps", "deg/s given as rad/s"],
        ),
        bad(
            "semicolons-undeclared",
            Some(IMU_HEADER.replace(',', ";").into_bytes()),
            None,
            &["imu.csv", "line 1", "missing column"],
        ),
        bad("odo-empty", None, Some(Vec::new()), &["odo.csv", "empty"]),
        bad(
            "odo-header-only",
            None,
            Some(csv_bytes("t_s,speed_mps,dist_m", &[])),
            &["odo.csv", "no data rows"],
        ),
        bad(
            "odo-missing",
            None,
            Some(csv_bytes("t_s,velocity,distance", &odo_rows())),
            &["odo.csv", "missing column `speed_mps`"],
        ),
        bad(
            "odo-kmh",
            None,
            odo_with(|r| r[50] = "0.51,120.0,0.0".into()),
            &["odo.csv", "line 52", "speed", "km/h"],
        ),
        bad(
            "odo-swapped",
            None,
            odo_with(|r| r.swap(10, 11)),
            &["odo.csv", "line 13", "not after"],
        ),
        bad(
            "odo-dup",
            None,
            Some(csv_bytes("t_s,speed_mps,speed_mps", &odo_rows())),
            &["odo.csv", "speed_mps", "more than once"],
        ),
        bad(
            "odo-inf",
            None,
            odo_with(|r| r[0] = "0.01,inf,0.0".into()),
            &["odo.csv", "line 2", "field `speed_mps`", "not finite"],
        ),
        bad(
            "odo-ms",
            None,
            Some(csv_bytes(
                "t_s,speed_mps",
                &(1..=100)
                    .map(|k| format!("{},0.0", k * 10))
                    .collect::<Vec<_>>(),
            )),
            &["odo.csv", "milliseconds"],
        ),
        bad(
            "odo-far",
            None,
            Some(csv_bytes(
                "t_s,speed_mps",
                &(1..=100)
                    .map(|k| format!("{:?},0.0", 50.0 + k as f64 / 100.0))
                    .collect::<Vec<_>>(),
            )),
            &["imu.csv", "odo.csv", "do not overlap"],
        ),
        bad(
            "odo-dist-jump",
            None,
            Some(csv_bytes(
                "t_s,dist_m",
                &(1..=100)
                    .map(|k| format!("{:?},{}", k as f64 / 100.0, if k == 50 { 5.0 } else { 0.0 }))
                    .collect::<Vec<_>>(),
            )),
            &["odo.csv", "line 51", "speed"],
        ),
        bad(
            "odo-cum-jump",
            None,
            Some(csv_bytes(
                "t_s,cum_dist_m",
                &(1..=100)
                    .map(|k| {
                        format!(
                            "{:?},{}",
                            k as f64 / 100.0,
                            if k >= 50 { 500.0 } else { 0.0 }
                        )
                    })
                    .collect::<Vec<_>>(),
            )),
            &["odo.csv", "cum_dist_m", "speed"],
        ),
        Bad {
            extra: vec!["--max-odo-gap-s".into(), "0.1".into()],
            ..bad(
                "odo-gap",
                None,
                odo_with(|r| {
                    r.drain(40..60);
                }),
                &["odo.csv", "line 42", "gap of"],
            )
        },
        bad(
            "odo-utf16",
            None,
            Some(b"\xFF\xFEt\0".to_vec()),
            &["odo.csv", "UTF-16"],
        ),
        bad_args("axes", &["--imu-axes", "rfd"], &["rfd", "left-handed"]),
        bad_args("axes-letters", &["--imu-axes", "xyz"], &["xyz", "letter"]),
        bad_args(
            "delimiter",
            &["--delimiter", "pipe"],
            &["delimiter", "pipe"],
        ),
        bad_args(
            "max-imu-gap",
            &["--max-imu-gap-s", "-1"],
            &["max-imu-gap-s"],
        ),
        bad_args(
            "sigma-zero",
            &[
                "--initial-heading-deg",
                "-90",
                "--initial-heading-sigma-deg",
                "0",
            ],
            &["initial-heading-sigma-deg"],
        ),
        bad_args(
            "sigma-inf",
            &[
                "--initial-heading-deg",
                "10",
                "--initial-heading-sigma-deg",
                "inf",
            ],
            &["initial-heading-sigma-deg"],
        ),
        bad_args(
            "sigma-negative",
            &[
                "--initial-heading-deg",
                "10",
                "--initial-heading-sigma-deg",
                "-1",
            ],
            &["initial-heading-sigma-deg"],
        ),
        bad_args(
            "heading-nan",
            &["--initial-heading-deg", "nan"],
            &["initial-heading-deg"],
        ),
        bad_args(
            "stdin-twice",
            &["--imu", "-", "--odo", "-"],
            &["standard input"],
        ),
        bad_args(
            "report-dir-missing",
            &["--report", "/nonexistent-dir-odoins/r.json"],
            &["--report", "directory does not exist"],
        ),
        sensors(
            "lat",
            "[location]\nlat_deg = 89.6\nlon_deg = 0.0\nheight_m = 0.0\n",
            &["sensors.toml", "location.lat_deg"],
        ),
        sensors(
            "lon",
            "[location]\nlat_deg = 45.0\nlon_deg = 1000.0\nheight_m = 0.0\n",
            &["sensors.toml", "location.lon_deg"],
        ),
        sensors(
            "height",
            "[location]\nlat_deg = 45.0\nlon_deg = 0.0\nheight_m = 1e5\n",
            &["sensors.toml", "location.height_m"],
        ),
        sensors(
            "height-huge",
            "[location]\nlat_deg = 45.0\nlon_deg = 0.0\nheight_m = 1e9\n",
            &["sensors.toml", "location.height_m"],
        ),
        sensors(
            "noise",
            "[noise]\ngyro_arw_deg_per_sqrt_h = -1.0\n",
            &["sensors.toml", "noise.gyro_arw_deg_per_sqrt_h"],
        ),
        sensors(
            "unknown-key",
            "[location]\nlat_deg = 45.0\nlon_deg = 126.0\nheight_m = 0.0\nlatitude = 3\n",
            &["sensors.toml", "latitude"],
        ),
        sensors("syntax", "[location\nlat_deg = 45.0\n", &["sensors.toml"]),
        sensors(
            "unit",
            "[units]\ntime = \"min\"\n",
            &["sensors.toml", "units.time"],
        ),
        sensors(
            "imu-columns",
            "[columns]\nimu = [\"a\", \"b\"]\n",
            &["sensors.toml", "columns.imu"],
        ),
        sensors(
            "wheels-missing",
            "[columns]\nwheels = [\"v_rl\", \"v_rr\"]\n",
            &["odo.csv", "missing column `v_rl`"],
        ),
    ];
    let dir = scratch("corpus");
    let n = corpus.len();
    for b in corpus.drain(..) {
        let case = dir.join(b.name);
        std::fs::create_dir_all(&case).expect("dir");
        let imu = b.imu.unwrap_or_else(|| csv_bytes(IMU_HEADER, &imu_rows()));
        let odo = b
            .odo
            .unwrap_or_else(|| csv_bytes("t_s,speed_mps,dist_m", &odo_rows()));
        std::fs::write(case.join("imu.csv"), imu).expect("write");
        std::fs::write(case.join("odo.csv"), odo).expect("write");
        let (i, o) = (
            case.join("imu.csv").display().to_string(),
            case.join("odo.csv").display().to_string(),
        );
        let mut extra = Vec::new();
        for e in &b.extra {
            if let Some(text) = e.strip_prefix('@') {
                let p = case.join("sensors.toml");
                std::fs::write(&p, text).expect("write");
                extra.push(p.display().to_string());
            } else {
                extra.push(e.clone());
            }
        }
        // `--imu`/`--odo`/`--report` given again in `extra` override (the last wins).
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        let err = expect_bad(&case, &i, &o, &extra, &b.needles);
        assert!(
            err.len() < 1000,
            "{}: message too long: {}",
            b.name,
            err.len()
        );
    }
    assert!(n >= 60, "corpus of {n}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Scenarios beyond what a land vehicle does, or too large to simulate, are refused
/// by `run` and `simulate` with the file and key named (exit 2), before any work.
#[test]
fn implausible_or_huge_scenarios_exit_2_naming_the_key() {
    let dir = scratch("bad-scenarios");
    let base = odoins_sim::Scenario::PAPER_TABLE1_TOML;
    let cases: [(&str, &str, &str, &str); 6] = [
        (
            "huge",
            "duration_s = 90.0",
            "duration_s = 1e9",
            "duration_s",
        ),
        ("turn", "turn_deg = 90.0", "turn_deg = 1e6", "turn_deg"),
        (
            "speed",
            "speed_to_mps = 10.0",
            "speed_to_mps = 1000.0",
            "speed_to_mps",
        ),
        ("rate", "rate_hz = 100.0", "rate_hz = 1e6", "rate_hz"),
        (
            "lat",
            "lat_deg = 45.75",
            "lat_deg = 89.5",
            "location.lat_deg",
        ),
        (
            "height",
            "height_m = 150.0",
            "height_m = 1e9",
            "location.height_m",
        ),
    ];
    for (name, from, to, key) in cases {
        assert!(
            base.contains(from),
            "{name}: the default scenario has `{from}`"
        );
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, base.replacen(from, to, 1)).expect("write");
        let ps = p.display().to_string();
        let report = dir.join("r.json").display().to_string();
        for cmd in ["run", "simulate"] {
            let out = dir.join("out").display().to_string();
            let args: Vec<&str> = if cmd == "run" {
                vec!["run", "--config", &ps, "--report", &report, "--quiet"]
            } else {
                vec!["simulate", "--config", &ps, "--out", &out, "--quiet"]
            };
            let r = odoins(&args);
            assert_eq!(r.code, EXIT_BAD_INPUT, "{name} {cmd}: {}", r.err);
            assert!(
                r.err.contains(&ps) && r.err.contains(key),
                "{name} {cmd}: {}",
                r.err
            );
            assert!(!dir.join("r.json").exists() && !dir.join("out").exists());
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// `--report` naming an input is refused before anything is read or written.
#[test]
fn a_report_path_equal_to_an_input_is_refused() {
    let dir = scratch("report-input");
    let imu = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
    let odo = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
    let before = std::fs::read(&imu).expect("read");
    for report in [&imu, &odo] {
        let r = odoins(&["align", "--imu", &imu, "--odo", &odo, "--report", report]);
        assert_eq!(r.code, EXIT_BAD_INPUT, "{}", r.err);
        assert!(r.err.contains("input"), "{}", r.err);
    }
    assert_eq!(
        std::fs::read(&imu).expect("read"),
        before,
        "the input is intact"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Valid but odd files (BOM, CRLF, exponents, `+` signs, quoted and padded fields,
/// epoch timestamps, reordered and extra columns, semicolons, blank-separated text, no
/// final newline, blank lines) read to the same samples as the plain file, bit for bit;
/// and `observe` accepts each.
#[test]
fn valid_but_odd_files_read_like_the_plain_file() {
    use odoins::io::{Delimiter, ReadOptions, read_drive};
    let dir = scratch("odd");
    let mut sc = odoins_sim::Scenario::paper_table1();
    sc.segments.truncate(2);
    let sim = odoins_sim::simulate(&sc, 4).expect("simulate");
    odoins::cli::write_simulation(&dir, &sc, &sim).expect("write");
    let imu = std::fs::read_to_string(dir.join("imu.csv")).expect("read");
    let odo = std::fs::read_to_string(dir.join("odo.csv")).expect("read");
    let p = |f: &str| dir.join(f).display().to_string();
    let plain = read_drive(&p("imu.csv"), &p("odo.csv"), &ReadOptions::default())
        .expect("plain")
        .to_drive()
        .expect("store");
    let map_fields = |text: &str, f: &dyn Fn(usize, &str) -> String| -> String {
        text.lines()
            .enumerate()
            .map(|(k, l)| {
                if k == 0 {
                    format!("{l}\n")
                } else {
                    let fields: Vec<String> = l.split(',').map(|x| f(k, x)).collect();
                    format!("{}\n", fields.join(","))
                }
            })
            .collect()
    };
    let num = |x: &str| x.parse::<f64>().expect("number");
    let epoch = |text: &str| -> String {
        map_fields(text, &|_, x| x.to_owned())
            .lines()
            .enumerate()
            .map(|(k, l)| match (k, l.split_once(',')) {
                (0, _) | (_, None) => format!("{l}\n"),
                (_, Some((t, rest))) => format!("{:?},{rest}\n", 1.7e9 + num(t)),
            })
            .collect()
    };
    let reorder = |text: &str| -> String {
        text.lines()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                let mut r: Vec<&str> = f[1..].to_vec();
                r.reverse();
                format!("extra,{},{}\n", r.join(","), f[0])
            })
            .collect()
    };
    let variants: Vec<(&str, String, String, Delimiter)> = vec![
        (
            "bom",
            format!("\u{feff}{imu}"),
            format!("\u{feff}{odo}"),
            Delimiter::Comma,
        ),
        (
            "crlf",
            imu.replace('\n', "\r\n"),
            odo.replace('\n', "\r\n"),
            Delimiter::Comma,
        ),
        (
            "exponents",
            map_fields(&imu, &|_, x| format!("{:e}", num(x))),
            map_fields(&odo, &|_, x| format!("{:E}", num(x))),
            Delimiter::Comma,
        ),
        (
            "plus",
            map_fields(&imu, &|_, x| {
                if x.starts_with('-') {
                    x.to_owned()
                } else {
                    format!("+{x}")
                }
            }),
            odo.clone(),
            Delimiter::Comma,
        ),
        (
            "quoted",
            map_fields(&imu, &|_, x| format!("\"{x}\"")),
            map_fields(&odo, &|_, x| format!(" \" {x} \" ")),
            Delimiter::Comma,
        ),
        ("epoch", epoch(&imu), epoch(&odo), Delimiter::Comma),
        ("reordered", reorder(&imu), reorder(&odo), Delimiter::Comma),
        (
            "semicolon",
            imu.replace(',', ";"),
            odo.replace(',', ";"),
            Delimiter::Semicolon,
        ),
        (
            "whitespace",
            imu.replace(',', "  \t"),
            odo.replace(',', " "),
            Delimiter::Whitespace,
        ),
        (
            "no-final-newline-blank-lines",
            imu.trim_end().replacen('\n', "\n\n  \n", 3),
            odo.trim_end().to_owned(),
            Delimiter::Comma,
        ),
    ];
    for (name, i, o, delimiter) in variants {
        let (ip, op) = (p(&format!("{name}-imu.csv")), p(&format!("{name}-odo.csv")));
        std::fs::write(&ip, i).expect("write");
        std::fs::write(&op, o).expect("write");
        let opts = ReadOptions {
            delimiter,
            ..ReadOptions::default()
        };
        let d = read_drive(&ip, &op, &opts)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .to_drive()
            .expect("store");
        assert_eq!(d.imu, plain.imu, "{name}: IMU samples");
        assert_eq!(
            d.odo_speed_mps, plain.odo_speed_mps,
            "{name}: odometer samples"
        );
        assert!(!d.imu_resampled && !d.odo_resampled, "{name}");
        let delim = format!("{delimiter:?}").to_lowercase();
        let r = odoins(&["observe", "--imu", &ip, "--odo", &op, "--delimiter", &delim]);
        assert_eq!(r.code, EXIT_OK, "{name}: {}", r.err);
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The release or debug `odoins` binary beside the test executable, built if missing.
fn odoins_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let bin = dir.join(format!("odoins{}", std::env::consts::EXE_SUFFIX));
    // Built every time (a no-op when fresh): a binary left from before a change
    // would run old code against the in-process run it is compared with.
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let status = std::process::Command::new(cargo)
        .args(["build", "--quiet", "-p", "odoins", "--bin", "odoins"])
        .status()
        .expect("cargo runs");
    assert!(status.success());
    bin
}

/// `cat imu.csv | odoins align --imu - …` reads the pipe once and gives the report of
/// the file itself.
#[test]
fn align_reads_the_imu_from_a_pipe() {
    use std::io::Write as _;
    let dir = scratch("pipe");
    let d = dir.display().to_string();
    let r = odoins(&["simulate", "--seed", "2", "--out", &d, "--quiet"]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let p = |f: &str| dir.join(f).display().to_string();
    let mut child = std::process::Command::new(odoins_binary())
        .args([
            "align",
            "--imu",
            "-",
            "--odo",
            &p("odo.csv"),
            "--sensors",
            &p("sensors.toml"),
        ])
        .args(["--report", &p("pipe.json"), "--quiet"])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn odoins");
    let imu = std::fs::read(dir.join("imu.csv")).expect("read");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(&imu)
        .expect("pipe");
    let out = child.wait_with_output().expect("wait");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = odoins(&[
        "align",
        "--imu",
        &p("imu.csv"),
        "--odo",
        &p("odo.csv"),
        "--sensors",
        &p("sensors.toml"),
        "--report",
        &p("file.json"),
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let (a, b) = (read_report(&p("pipe.json")), read_report(&p("file.json")));
    for key in ["estimates", "pre_calibration", "segments"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn every_health_check_is_in_the_readme_table() {
    let readme = include_str!("../../README.md");
    let at = readme
        .find("### Health")
        .expect("README has a Health section");
    let table = &readme[at..];
    for name in odoins::health::CHECK_NAMES {
        let row = format!("| `{name}` |");
        assert!(table.contains(&row), "README's Health table lacks {name}");
    }
    for name in odoins::health::CAVEAT_NAMES {
        let row = format!("| `{name}` |");
        assert!(table.contains(&row), "README's caveat table lacks {name}");
    }
}

/// `align --smooth` or `--gnss` with `[imu_errors]` in the sensors file is
/// refused, naming both (neither carries the consider parameters yet).
#[test]
fn imu_errors_with_smooth_or_gnss_are_refused() {
    for (case, flag) in [("smooth", "--smooth"), ("gnss", "--gnss")] {
        let dir = scratch(&format!("imu-errors-{case}"));
        let imu = write(&dir, "imu.csv", IMU_HEADER, &imu_rows());
        let odo = write(&dir, "odo.csv", "t_s,speed_mps,dist_m", &odo_rows());
        let sensors = dir.join("s.toml");
        std::fs::write(&sensors, "[imu_errors]\naccel_scale_ppm = 50\n").expect("writable");
        let sensors = sensors.display().to_string();
        let gnss = write(
            &dir,
            "gnss.csv",
            "t_s,lat_deg,lon_deg,alt_m",
            &["0.5,45.0,126.0,100.0".to_owned()],
        );
        let mut extra = vec!["--sensors", sensors.as_str(), flag];
        if case == "gnss" {
            extra.push(&gnss);
        }
        expect_bad(&dir, &imu, &odo, &extra, &[case, "imu_errors"]);
    }
}
