//! Integration tests: cli. The `odoins` command line is run in-process through
//! `odoins::cli::run`, which returns the exit code and writes to captured streams.

use std::path::{Path, PathBuf};

use odoins::cli::{EXIT_BAD_INPUT, EXIT_OK};

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("odoins-it-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

struct Outcome {
    code: u8,
    out: String,
    err: String,
}

fn odoins(args: &[&str]) -> Outcome {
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
    let mut s = String::new();
    if !header.is_empty() {
        s += header;
        s.push('\n');
    }
    for r in rows {
        s += r;
        s.push('\n');
    }
    let p = dir.join(name);
    std::fs::write(&p, s).expect("write test input");
    p.display().to_string()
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

fn expect_bad(dir: &Path, imu: &str, odo: &str, extra: &[&str], needles: &[&str]) {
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
    let mut rows = imu_rows();
    rows.drain(40..60);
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
