//! A GNSS receiver that misbehaves for a while (issue 13's "degraded results
//! flagged"): comma2k19 (`../shared/data/comma2k19`, skipped where absent) with
//! its fix file spoiled. A frozen output lets a few stale fixes through the gate
//! that pull k off; the run must say so. An isolated position jump is an
//! outlier the gate removes, and the run stays `ok`.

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

#[test]
fn a_frozen_receiver_degrades_the_run_and_a_position_jump_does_not() {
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

    // Position, speed and course held at their t = 20 s values for 20 s, as a
    // receiver that keeps repeating its last solution.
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
    eprintln!(
        "frozen receiver: exit {code}, k {k:.5} ± {sk:.5} ({:+.1}σ), gnss {}, failed {:?}",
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

    // Positions only, 30 m north for 10 s: the windows across the jump are
    // rejected, the rest is the clean run.
    let lat = col("lat_deg");
    let keep = |f: &mut [String], t: f64| {
        if (25.0..35.0).contains(&t) {
            let v: f64 = f[lat].parse().expect("a latitude");
            f[lat] = format!("{:.9}", v + 30.0 / 111_320.0);
        }
    };
    let jumped = spoiled_fixes(&d, &dir, "jumped.csv", |t, f| keep(f, t));
    // The speed and course columns would carry the truth through the jump.
    let positions = {
        let t = std::fs::read_to_string(&jumped).expect("readable");
        let drop = [col("speed_mps"), col("bearing_deg")];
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
        let p = dir.join("jumped_positions.csv");
        std::fs::write(&p, rows.join("\n") + "\n").expect("write");
        p
    };
    let (code, r, err) = align_with(&d, &dir, &positions);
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
