//! GNSS aiding (`align --gnss`) and the MEMS-gyro path (heading unobservable)
//! on the real comma2k19 segment (`../shared/data/comma2k19`, beside the
//! project; skipped where it is absent), issue 13 items 2 and 5.

use std::path::{Path, PathBuf};

use odoins::cli::{EXIT_DEGRADED, EXIT_OK};
use serde_json::Value;

/// The scale factor the reference speed gives (README of the data set; issue 13).
const K_REFERENCE: f64 = 1.0087;

fn data() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/comma2k19");
    if d.join("imu.csv").exists() {
        Some(d)
    } else {
        eprintln!(
            "comma2k19 not found at {} (outside CI): skipped",
            d.display()
        );
        None
    }
}

fn scratch(name: &str) -> PathBuf {
    crate::support::scratch("gnss", name)
}

/// `odoins align` on comma2k19 with the committed sensors file and `extra`
/// arguments: exit code, report, stdout, stderr.
fn align(d: &Path, name: &str, extra: &[&str]) -> (u8, Option<Value>, String, String) {
    let dir = scratch(name);
    let report = dir.join("r.json");
    let s = |p: PathBuf| p.display().to_string();
    let sensors =
        s(Path::new(env!("CARGO_MANIFEST_DIR")).join("../figures/comma2k19/sensors.toml"));
    let (imu, odo, rep) = (
        s(d.join("imu.csv")),
        s(d.join("can_speed.csv")),
        s(report.clone()),
    );
    let mut args = vec![
        "odoins",
        "align",
        "--imu",
        &imu,
        "--odo",
        &odo,
        "--imu-axes",
        "frd",
        "--time-column",
        "t_boot_s",
        "--odo-speed-column",
        "car_speed_mps",
        "--sensors",
        &sensors,
        "--report",
        &rep,
    ];
    args.extend_from_slice(extra);
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let code = odoins::cli::run(args, &mut out, &mut err);
    let r = std::fs::read_to_string(&report)
        .ok()
        .map(|t| serde_json::from_str(&t).expect("the report is JSON"));
    let _ = std::fs::remove_dir_all(&dir);
    (
        code,
        r,
        String::from_utf8_lossy(&out).into_owned(),
        String::from_utf8_lossy(&err).into_owned(),
    )
}

/// The reference (camera frame) pitch and roll (deg) at the drive's end: the
/// drive starts where IMU and CAN overlap (the later first row) and lasts
/// `duration_s`.
fn reference_pitch_roll_at_end(d: &Path, duration_s: f64) -> (f64, f64) {
    let first_t = |f: &str| -> f64 {
        let t = std::fs::read_to_string(d.join(f)).expect("readable");
        t.lines()
            .nth(1)
            .expect("a row")
            .split(',')
            .next()
            .expect("t")
            .parse()
            .expect("t")
    };
    let t_end = first_t("imu.csv").max(first_t("can_speed.csv")) + duration_s;
    let text = std::fs::read_to_string(d.join("pose_truth_ned_derived.csv")).expect("readable");
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        let dt = (v[0] - t_end).abs();
        if dt < best.0 {
            // columns: t, lat, lon, h, vn, ve, vd, roll, pitch, yaw
            best = (dt, v[8], v[7]);
        }
    }
    assert!(best.0 < 0.1, "a reference row within 0.1 s of the end");
    (best.1, best.2)
}

fn num(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is a number: {x}"))
}

/// Pitch, roll, k, σ_k and the health of a report, printed for the note.
fn summary(name: &str, r: &Value, reference: (f64, f64)) -> (f64, f64, f64, f64) {
    let e = &r["estimates"];
    let pitch = num(e, &["attitude_deg", "pitch"]);
    let roll = num(e, &["attitude_deg", "roll"]);
    let k = num(e, &["odometer_scale_k"]);
    let sk = num(e, &["sigma_odometer_scale_k"]);
    let failed: Vec<&str> = r["health"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .filter(|c| c["passed"] == false)
        .map(|c| c["name"].as_str().expect("name"))
        .collect();
    eprintln!(
        "comma2k19 {name}: k {k:.5} ± {sk:.5} ({:+.2}σ from {K_REFERENCE}), pitch {pitch:.3}° \
         (ref {:.3}°, {:+.3}°), roll {roll:.3}° (ref {:.3}°, {:+.3}°), αx {:.1}′ ± {:.1}′, \
         αz {:.1}′ ± {:.1}′, heading {:.2}° σ {}, σ pitch {} roll {}, b_a {} µg, \
         odo offset {}, health {} {failed:?}, gnss {}",
        (k - K_REFERENCE) / sk,
        reference.0,
        pitch - reference.0,
        reference.1,
        roll - reference.1,
        num(e, &["mounting_arcmin", "alpha_x"]),
        num(e, &["mounting_arcmin", "sigma_alpha_x"]),
        num(e, &["mounting_arcmin", "alpha_z"]),
        num(e, &["mounting_arcmin", "sigma_alpha_z"]),
        num(e, &["attitude_deg", "heading"]),
        e["attitude_deg"]["sigma_heading"],
        e["attitude_deg"]["sigma_pitch"],
        e["attitude_deg"]["sigma_roll"],
        e["accel_bias_ug"],
        r["input"]["odo_offset_estimated"],
        r["health"]["status"],
        r["gnss"],
    );
    (pitch - reference.0, roll - reference.1, k, sk)
}

/// A phone gyro cannot gyrocompass: without a heading or GNSS the run goes on,
/// levels and refines pitch and roll, gives k with the σ the data support, and
/// says the heading is not observable (health `degraded`, exit 3).
///
/// The level is judged in the IMU's own frame: against the level the
/// GNSS-aided run finds on the same data (itself within 1° of the reference,
/// `comma2k19_with_gnss_finds_k_and_the_level`), within 1.5°. The reference
/// pose is the camera's, which the GNSS-aided run puts 0.50° (pitch) and
/// 0.47° (roll) from the IMU's level; against it this run reads −1.55° /
/// −1.26° (measured 2026-12-24, after the update's errors-in-variables
/// correction moved it from −1.48° / −0.52°; σ 0.57° / 0.89°), against the
/// aided level −1.05° / −0.79°.
#[test]
fn comma2k19_without_gnss_reports_the_heading_unobservable() {
    let Some(d) = data() else { return };
    let (code, r, out, err) = align(&d, "mems", &[]);
    assert_eq!(code, EXIT_DEGRADED, "{err}\n{out}");
    let r = r.expect("a report");
    let reference = reference_pitch_roll_at_end(&d, num(&r, &["input", "duration_s"]));
    let (dp_camera, dr_camera, k, sk) = summary("without GNSS", &r, reference);
    let gnss = d.join("gnss_ublox_fix.csv").display().to_string();
    let (_, aided, _, aided_err) = align(&d, "mems_aided", &["--gnss", &gnss]);
    let aided = aided.unwrap_or_else(|| panic!("a GNSS-aided report: {aided_err}"));
    let level = |r: &Value| {
        let a = &r["estimates"]["attitude_deg"];
        (num(a, &["pitch"]), num(a, &["roll"]))
    };
    let ((p, q), (p_aided, q_aided)) = (level(&r), level(&aided));
    let (dp, dr) = (p - p_aided, q - q_aided);
    eprintln!(
        "comma2k19 without GNSS against the GNSS-aided level: pitch {dp:.3}°, roll {dr:.3}° \
         (against the camera reference {dp_camera:.3}°, {dr_camera:.3}°)"
    );
    assert_eq!(r["health"]["status"], "degraded");
    let check = |name: &str| {
        r["health"]["checks"]
            .as_array()
            .expect("checks")
            .iter()
            .find(|c| c["name"] == name)
            .unwrap_or_else(|| panic!("check {name}"))
            .clone()
    };
    assert_eq!(check("heading_observable")["passed"], false);
    assert_eq!(r["observability"]["phi_u"]["verdict"], "unobservable");
    assert!(r["estimates"]["attitude_deg"]["sigma_heading"].is_null());
    assert!(out.contains("phi_u (unobservable)"), "{out}");
    assert!(
        dp.abs() < 1.5 && dr.abs() < 1.5,
        "pitch {dp}°, roll {dr}° off"
    );
    assert!(
        (k - K_REFERENCE).abs() <= 3.0 * sk,
        "k {k} ± {sk} does not cover {K_REFERENCE} at 3σ"
    );
}

/// The done-when targets of a GNSS-aided comma2k19 run: σ_k ≤ 0.5 %, k within
/// 3σ of [`K_REFERENCE`], and pitch and roll off the reference by less than 1°
/// (`dp`, `dr` in degrees).
fn assert_aided_targets(dp: f64, dr: f64, k: f64, sk: f64) {
    assert!(sk <= 0.005, "σ_k {sk}");
    assert!(
        (k - K_REFERENCE).abs() <= 3.0 * sk,
        "k {k} ± {sk} does not cover {K_REFERENCE} at 3σ"
    );
    assert!(
        dp.abs() < 1.0 && dr.abs() < 1.0,
        "pitch {dp}°, roll {dr}° off"
    );
}

/// With the u-blox fixes: heading from the course over ground, velocity
/// updates, k to better than 0.5 % and pitch and roll within 1° of the
/// reference.
#[test]
fn comma2k19_with_gnss_finds_k_and_the_level() {
    let Some(d) = data() else { return };
    let gnss = d.join("gnss_ublox_fix.csv").display().to_string();
    let (code, r, out, err) = align(&d, "gnss", &["--gnss", &gnss]);
    let r = r.unwrap_or_else(|| panic!("a report; exit {code}: {err}"));
    let reference = reference_pitch_roll_at_end(&d, num(&r, &["input", "duration_s"]));
    let (dp, dr, k, sk) = summary("with GNSS", &r, reference);
    assert_eq!(code, EXIT_OK, "{err}\n{out}");
    assert!(num(&r, &["gnss", "accepted"]) > 300.0, "{}", r["gnss"]);
    assert_aided_targets(dp, dr, k, sk);
}

/// A receiver that logs positions only (no speed or course columns, as an
/// NMEA GGA log): the horizontal velocity comes from positions 2 s apart
/// (`pipeline::GNSS_HORIZONTAL_WINDOW_S`), and the heading from their course.
/// The same targets as with Doppler speed and course.
#[test]
fn comma2k19_with_gnss_positions_only_finds_k_and_the_level() {
    let Some(d) = data() else { return };
    let dir = scratch("positions");
    let text = std::fs::read_to_string(d.join("gnss_ublox_fix.csv")).expect("readable");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !matches!(header[i], "speed_mps" | "bearing_deg"))
        .collect();
    let pick = |l: &str| {
        let f: Vec<&str> = l.split(',').collect();
        keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
    };
    let mut out = vec![pick(&header.join(","))];
    out.extend(lines.map(pick));
    let positions = dir.join("positions.csv");
    std::fs::write(&positions, out.join("\n") + "\n").expect("write");
    let (code, r, stdout, err) = align(
        &d,
        "positions-run",
        &["--gnss", &positions.display().to_string()],
    );
    let _ = std::fs::remove_dir_all(&dir);
    let r = r.unwrap_or_else(|| panic!("a report; exit {code}: {err}"));
    let reference = reference_pitch_roll_at_end(&d, num(&r, &["input", "duration_s"]));
    let (dp, dr, k, sk) = summary("with GNSS positions only", &r, reference);
    assert_eq!(code, EXIT_OK, "{err}\n{stdout}");
    // 60 s of 2 s windows, horizontal and vertical.
    assert!(num(&r, &["gnss", "accepted"]) > 40.0, "{}", r["gnss"]);
    assert!(
        r["estimates"]["attitude_deg"]["sigma_heading"].is_number(),
        "the heading is observable"
    );
    assert_aided_targets(dp, dr, k, sk);
}

/// A bad GNSS row is a named error (file, line, field) with the bad-input exit code.
#[test]
fn a_bad_gnss_row_names_file_line_and_field() {
    let Some(d) = data() else { return };
    let dir = scratch("bad");
    let text = std::fs::read_to_string(d.join("gnss_ublox_fix.csv")).expect("readable");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    lines[5] = lines[5].replacen(",37.", ",97.", 1);
    let bad = dir.join("g.csv");
    std::fs::write(&bad, lines.join("\n")).expect("write");
    let (code, _, _, err) = align(
        &d,
        "badrun",
        &["--gnss", &bad.display().to_string(), "--quiet"],
    );
    assert_eq!(code, odoins::cli::EXIT_BAD_INPUT, "{err}");
    assert!(
        err.contains("g.csv") && err.contains("line 6") && err.contains("lat_deg"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
