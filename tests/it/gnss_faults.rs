//! A GNSS receiver that misbehaves (issue 13's "faults found, degraded results
//! flagged"): comma2k19 (`../shared/data/comma2k19`, skipped where absent) with
//! its fix file spoiled — a frozen output, a position jump, a latency the
//! sensors file does not declare. Each is removed where the data show it and
//! flagged where they cannot.

use std::path::{Path, PathBuf};

use odoins::cli::{EXIT_DEGRADED, EXIT_OK};
use serde_json::Value;

/// The scale factor the reference speed gives (README of the data set).
const K_REFERENCE: f64 = 1.0087;

fn data() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/comma2k19");
    d.join("imu.csv").exists().then_some(d)
}

/// The fix file with `spoil(t since the first fix, fields)` applied to each
/// data row, written to `dir/name`.
fn spoiled_fixes(d: &Path, dir: &Path, name: &str, spoil: impl Fn(f64, &mut [String])) -> PathBuf {
    let text = std::fs::read_to_string(d.join("gnss_ublox_fix.csv")).expect("readable");
    let mut lines = text.lines();
    let header = lines.next().expect("a header");
    let t_i = header
        .split(',')
        .position(|c| c == "t_boot_s")
        .expect("a time column");
    let mut out = vec![header.to_owned()];
    let mut t0 = None;
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(str::to_owned).collect();
        let t: f64 = f[t_i].parse().expect("a time");
        spoil(t - *t0.get_or_insert(t), &mut f);
        out.push(f.join(","));
    }
    let p = dir.join(name);
    std::fs::write(&p, out.join("\n") + "\n").expect("write");
    p
}

/// `align` on comma2k19 with the committed sensors file and `gnss`: exit code and report.
fn align_with(d: &Path, dir: &Path, gnss: &Path) -> (u8, Value, String) {
    let s = |p: &Path| p.display().to_string();
    let sensors = Path::new(env!("CARGO_MANIFEST_DIR")).join("../figures/comma2k19/sensors.toml");
    let report = dir.join("r.json");
    let args = [
        "odoins".to_owned(),
        "align".to_owned(),
        "--imu".to_owned(),
        s(&d.join("imu.csv")),
        "--odo".to_owned(),
        s(&d.join("can_speed.csv")),
        "--imu-axes=frd".to_owned(),
        "--time-column=t_boot_s".to_owned(),
        "--odo-speed-column=car_speed_mps".to_owned(),
        "--sensors".to_owned(),
        s(&sensors),
        "--gnss".to_owned(),
        s(gnss),
        "--report".to_owned(),
        s(&report),
    ];
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let code = odoins::cli::run(args, &mut out, &mut err);
    let err = String::from_utf8_lossy(&err).into_owned();
    let text = std::fs::read_to_string(&report).unwrap_or_else(|_| panic!("exit {code}: {err}"));
    (code, serde_json::from_str(&text).expect("JSON"), err)
}

fn failed_checks(r: &Value) -> Vec<String> {
    r["health"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .filter(|c| c["passed"] == false)
        .map(|c| c["name"].as_str().expect("a name").to_owned())
        .collect()
}

fn k_and_sigma(r: &Value) -> (f64, f64) {
    let e = &r["estimates"];
    (
        e["odometer_scale_k"].as_f64().expect("k"),
        e["sigma_odometer_scale_k"].as_f64().expect("σ_k"),
    )
}

/// Drops the speed and course columns of the file at `p` (a positions-only
/// file, as an NMEA GGA log gives), written beside it as `name`.
fn positions_only(p: &Path, name: &str) -> PathBuf {
    let t = std::fs::read_to_string(p).expect("readable");
    let header: Vec<&str> = t.lines().next().expect("a header").split(',').collect();
    let drop: Vec<usize> = (0..header.len())
        .filter(|&i| matches!(header[i], "speed_mps" | "bearing_deg"))
        .collect();
    let rows: Vec<String> = t
        .lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| !drop.contains(i))
                .map(|(_, v)| v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    let out = p.with_file_name(name);
    std::fs::write(&out, rows.join("\n") + "\n").expect("write");
    out
}

/// A receiver that repeats its last solution for 20 s of the 60 s (latitude,
/// longitude, speed and course held; the height left moving): with speed over
/// ground in the file the repeats contradict themselves (one position, 8 m/s)
/// and are left out as a `gnss_stale` event — k is then the clean run's.
/// Without speed over ground nothing in the file says so: the gate rejects
/// the windows that disagree and the run is `degraded`. A 30 m position jump
/// for 10 s (positions only) is an outlier the gate removes; the run stays `ok`.
#[test]
fn a_frozen_receiver_is_left_out_or_flagged_and_a_position_jump_is_removed() {
    let Some(d) = data() else {
        eprintln!("comma2k19 not found (outside CI): skipped");
        return;
    };
    let dir = std::env::temp_dir().join(format!("odoins-it-gnss-faults-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    let text = std::fs::read_to_string(d.join("gnss_ublox_fix.csv")).expect("readable");
    let header: Vec<&str> = text.lines().next().expect("a header").split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).expect("a column");
    let frozen_cols = [
        col("lat_deg"),
        col("lon_deg"),
        col("speed_mps"),
        col("bearing_deg"),
    ];
    let held = std::cell::RefCell::new(None::<Vec<String>>);
    let frozen = spoiled_fixes(&d, &dir, "frozen.csv", |t, f| {
        if (20.0..40.0).contains(&t) {
            let mut h = held.borrow_mut();
            let v = h.get_or_insert_with(|| frozen_cols.iter().map(|&i| f[i].clone()).collect());
            for (&i, x) in frozen_cols.iter().zip(v.iter()) {
                f[i].clone_from(x);
            }
        }
    });
    let (code, r, err) = align_with(&d, &dir, &frozen);
    let (k, sk) = k_and_sigma(&r);
    let stale: Vec<&Value> = r["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| e["kind"] == "gnss_stale")
        .collect();
    eprintln!(
        "frozen receiver: exit {code}, k {k:.5} ± {sk:.5} ({:+.1}σ), gnss {}, stale {stale:?}",
        (k - K_REFERENCE) / sk,
        r["gnss"],
    );
    assert_eq!(code, EXIT_OK, "{err}: {:?}", failed_checks(&r));
    assert_eq!(stale.len(), 1, "{stale:?}");
    let span = (
        stale[0]["start_s"].as_f64().expect("start"),
        stale[0]["end_s"].as_f64().expect("end"),
    );
    // The file's first fix is at the drive's start to within a fix interval.
    assert!(
        (span.0 - 20.0).abs() < 0.5 && (span.1 - 40.0).abs() < 0.5,
        "{span:?}"
    );
    assert!((k - K_REFERENCE).abs() <= 3.0 * sk, "k {k} ± {sk}");

    let (code, r, err) = align_with(&d, &dir, &positions_only(&frozen, "frozen_positions.csv"));
    let (k, sk) = k_and_sigma(&r);
    eprintln!(
        "frozen receiver, positions only: exit {code}, k {k:.5} ± {sk:.5} ({:+.1}σ), gnss {}, \
         failed {:?}",
        (k - K_REFERENCE) / sk,
        r["gnss"],
        failed_checks(&r)
    );
    assert_eq!(code, EXIT_DEGRADED, "{err}");
    assert!(
        failed_checks(&r).contains(&"gnss_rejected_fraction".to_owned()),
        "{:?}",
        failed_checks(&r)
    );

    let lat = col("lat_deg");
    let jumped = spoiled_fixes(&d, &dir, "jumped.csv", |t, f| {
        if (25.0..35.0).contains(&t) {
            let v: f64 = f[lat].parse().expect("a latitude");
            f[lat] = format!("{:.9}", v + 30.0 / 111_320.0);
        }
    });
    // The speed and course columns would carry the truth through the jump.
    let (code, r, err) = align_with(&d, &dir, &positions_only(&jumped, "jumped_positions.csv"));
    let (k, sk) = k_and_sigma(&r);
    eprintln!(
        "position jump: exit {code}, k {k:.5} ± {sk:.5} ({:+.1}σ), gnss {}",
        (k - K_REFERENCE) / sk,
        r["gnss"]
    );
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, EXIT_OK, "{err}: {:?}", failed_checks(&r));
    assert!(r["gnss"]["rejected"].as_f64().expect("counts") >= 1.0);
    assert!((k - K_REFERENCE).abs() <= 3.0 * sk, "k {k} ± {sk}");
}

/// The GNSS–odometer timing estimator (`odoins::gnss_timing`) on comma2k19:
/// with the declared 0.18 s the fixes line up with the CAN speed (offset
/// within 3σ of 0), and fixes shifted later by hand by 0.3 s and 0.6 s are
/// found late by that much, within 3σ.
#[test]
fn gnss_timing_finds_a_late_receiver_on_comma2k19() {
    use odoins::gnss_timing::GnssTimingEstimator;
    let Some(d) = data() else {
        eprintln!("comma2k19 not found (outside CI): skipped");
        return;
    };
    let s = |p: &Path| p.display().to_string();
    let mut opts = odoins::io::ReadOptions::default();
    opts.columns.time = "t_boot_s".to_owned();
    opts.columns.speed = "car_speed_mps".to_owned();
    opts.axes = Some(odoins::io::ImuAxes::FRD);
    let drive = odoins::io::read_drive(&s(&d.join("imu.csv")), &s(&d.join("can_speed.csv")), &opts)
        .expect("reads");
    let sensors = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../figures/comma2k19/sensors.toml"),
    )
    .expect("sensors");
    let sensors = odoins::io::parse_sensors(&sensors, "sensors.toml").expect("parses");
    let settings = odoins::pipeline::Settings::from_sensors(&sensors);
    let rows =
        odoins::io::gnss::read_gnss(&s(&d.join("gnss_ublox_fix.csv")), &opts).expect("reads");
    let duration_s = drive.info.samples as f64 / drive.info.rate_hz;
    let dt = 1.0 / drive.info.rate_hz;
    let mut found = Vec::new();
    for late_s in [0.0, 0.3, 0.6] {
        let shifted: Vec<_> = rows
            .iter()
            .map(|r| odoins::io::gnss::GnssRow {
                t_s: r.t_s + late_s,
                ..*r
            })
            .collect();
        let input = odoins::pipeline::gnss_input(&shifted, drive.t0_s, duration_s, &sensors.gnss)
            .expect("fixes in the drive");
        let tau = sensors
            .gnss
            .correlation_time_s
            .unwrap_or(odoins::io::DEFAULT_GNSS_CORRELATION_TIME_S);
        let mut est = GnssTimingEstimator::new(&input.fixes, dt, tau);
        odoins::pipeline::screened_pass(&drive, &settings.noise, usize::MAX, &mut |x| {
            let r = x.imu().dtheta_b * drive.info.rate_hz;
            est.push(x.odometer(), [r.x(), r.y(), r.z()]);
            Ok(())
        })
        .expect("a pass");
        let g = est.finish().expect("an estimate");
        eprintln!("fixes {late_s} s late: {g:?}");
        found.push((late_s, g));
    }
    let (_, base) = found[0];
    for (late_s, g) in &found {
        assert!(g.sigma_s < 0.02, "{g:?}");
        assert!(
            (g.offset_s - base.offset_s - late_s).abs() <= 3.0 * g.sigma_s,
            "{late_s}: {g:?} against {base:?}"
        );
        assert!((g.scale - 1.0087).abs() < 0.002, "{g:?}");
    }
}

/// The pipeline removes a measured GNSS lateness: fixes 0.6 s late (beyond
/// the declared 0.18 s) put k 2.4σ off before; now the offset is measured,
/// removed and reported, and k is the clean run's. Fixes 2 s late lie beyond
/// the ±1 s search: nothing is removed and the run is `degraded`.
#[test]
fn a_late_gnss_is_measured_and_removed_and_one_beyond_the_search_is_flagged() {
    let Some(d) = data() else {
        eprintln!("comma2k19 not found (outside CI): skipped");
        return;
    };
    let dir = std::env::temp_dir().join(format!("odoins-it-gnss-late-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    let text = std::fs::read_to_string(d.join("gnss_ublox_fix.csv")).expect("readable");
    let t_i = text
        .lines()
        .next()
        .expect("a header")
        .split(',')
        .position(|c| c == "t_boot_s")
        .expect("a time column");
    let late = |s: f64, name: &str| {
        spoiled_fixes(&d, &dir, name, |_, f| {
            let t: f64 = f[t_i].parse().expect("a time");
            f[t_i] = format!("{:.9}", t + s);
        })
    };
    let num = |v: &Value| v.as_f64().expect("a number");
    let (code, clean, err) = align_with(&d, &dir, &d.join("gnss_ublox_fix.csv"));
    assert_eq!(code, EXIT_OK, "{err}");
    let base = &clean["input"]["gnss_offset_estimated"];
    assert!(
        clean["input"]["gnss_offset_applied_s"].is_null(),
        "the clean file is within the limit: {base}"
    );
    let (k0, _) = k_and_sigma(&clean);

    let (code, r, err) = align_with(&d, &dir, &late(0.6, "late.csv"));
    let (k, sk) = k_and_sigma(&r);
    let est = &r["input"]["gnss_offset_estimated"];
    let applied = num(&r["input"]["gnss_offset_applied_s"]);
    eprintln!(
        "0.6 s late: exit {code}, applied {applied:.4} s ({est}), k {k:.5} ± {sk:.5} (clean {k0:.5})"
    );
    assert_eq!(code, EXIT_OK, "{err}: {:?}", failed_checks(&r));
    let expected = num(&base["offset_s"]) + 0.6;
    assert!(
        (applied - expected).abs() <= 3.0 * num(&est["sigma_s"]),
        "{applied} against {expected}"
    );
    assert!((k - K_REFERENCE).abs() <= 3.0 * sk, "k {k} ± {sk}");
    assert!(
        (k - k0).abs() <= 0.25 * sk,
        "k {k} against the clean run's {k0}"
    );

    let (code, r, _) = align_with(&d, &dir, &late(2.0, "later.csv"));
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "2 s late: exit {code}, {}, failed {:?}",
        r["input"]["gnss_offset_estimated"],
        failed_checks(&r)
    );
    assert_eq!(code, EXIT_DEGRADED);
    assert!(failed_checks(&r).contains(&"gnss_timing".to_owned()));
    assert_eq!(r["input"]["gnss_offset_estimated"]["at_grid_edge"], true);
}
