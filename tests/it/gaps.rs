//! Integration tests: short IMU gaps bridged by the reader and told to the filter
//! (`odoins_filter::bridge`). The default drive (seed 2) is written as files with
//! four 0.4 s gaps (40 rows dropped each): at the start of the first acceleration,
//! at the first turn's onset, on a grade change and in the second turn; once as an
//! increment log (the row after a gap holds the gap's total) and once as a rate
//! log. Every estimate must stay within 3σ of the truth, the gaps must be reported,
//! and the health must stay `ok` (exit 0): 1.6 s of 600 s bridged, with the noise
//! they leave in the covariance, is no reason to distrust the result.

use std::path::{Path, PathBuf};

use crate::cli::{odoins, read_report, scratch};
use odoins::cli::EXIT_OK;
use odoins::io::{DriveSource, IoError, ReadOptions, read_drive};
use odoins_odometer::Bridge;

/// First dropped row of each gap (t = (row + 1) · 10 ms): 91.0 s (accelerating),
/// 145.6 s (turn onset), 199.5 s (grade change), 273.0 s (second turn).
const GAP_ROWS: [usize; 4] = [9_100, 14_560, 19_950, 27_300];
const GAP_LEN: usize = 40;
const DT: f64 = 0.01;

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .expect("read")
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
        .collect()
}

fn write(path: &Path, header: &str, rows: &[Vec<f64>]) {
    let mut s = format!("{header}\n");
    for r in rows {
        let line: Vec<String> = r.iter().map(|x| format!("{x:?}")).collect();
        s += &line.join(",");
        s.push('\n');
    }
    std::fs::write(path, s).expect("write");
}

fn dropped(i: usize) -> bool {
    GAP_ROWS.iter().any(|&a| (a..a + GAP_LEN).contains(&i))
}

/// The gapped increment log and rate log (and the rate log without gaps).
fn write_logs(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let imu = rows(&dir.join("imu.csv"));
    // Increments: the row after a gap carries the gap's whole increment (a logger
    // that dropped rows but kept integrating).
    let mut inc = Vec::new();
    let mut carry = [0.0; 6];
    for (i, r) in imu.iter().enumerate() {
        if dropped(i) {
            for k in 0..6 {
                carry[k] += r[1 + k];
            }
            continue;
        }
        let mut r = r.clone();
        for k in 0..6 {
            r[1 + k] += carry[k];
        }
        carry = [0.0; 6];
        inc.push(r);
    }
    let inc_path = dir.join("gaps-inc.csv");
    write(
        &inc_path,
        "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps",
        &inc,
    );
    // Rates: each increment's mean rate, stamped at the middle of its interval.
    let rates = |keep: &dyn Fn(usize) -> bool| -> Vec<Vec<f64>> {
        imu.iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(_, r)| {
                std::iter::once(r[0] - 0.5 * DT)
                    .chain(r[1..7].iter().map(|x| x / DT))
                    .collect()
            })
            .collect()
    };
    let header = "t_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2";
    let (rate_path, plain_rate_path) = (dir.join("gaps-rate.csv"), dir.join("rates.csv"));
    write(&rate_path, header, &rates(&|i| !dropped(i)));
    write(&plain_rate_path, header, &rates(&|_| true));
    (inc_path, rate_path, plain_rate_path)
}

/// `align` (health verdict included: no `--allow-degraded`); exit code and report.
fn align(dir: &Path, imu: &Path, name: &str) -> (u8, serde_json::Value) {
    let p = |f: &Path| f.display().to_string();
    let report = dir.join(format!("{name}.json"));
    let r = odoins(&[
        "align",
        "--imu",
        &p(imu),
        "--odo",
        &p(&dir.join("odo.csv")),
        "--sensors",
        &p(&dir.join("sensors.toml")),
        "--report",
        &p(&report),
        "--quiet",
    ]);
    (r.code, read_report(&p(&report)))
}

/// Every estimate's error against the simulator's truth over its σ, by name.
fn errors_over_sigma(dir: &Path, report: &serde_json::Value) -> Vec<(String, f64)> {
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).expect("truth"))
            .expect("JSON");
    let last = std::fs::read_to_string(dir.join("truth.csv")).expect("truth.csv");
    let last: Vec<f64> = last
        .lines()
        .last()
        .expect("rows")
        .split(',')
        .map(|x| x.parse().expect("number"))
        .collect();
    let num = |v: &serde_json::Value| v.as_f64().expect("number");
    let e = &report["estimates"];
    let arcmin = 180.0 * 60.0 / core::f64::consts::PI;
    let deg_h = 180.0 * 3600.0 / core::f64::consts::PI;
    let mut out = vec![(
        "k".to_owned(),
        (num(&e["odometer_scale_k"]) - num(&truth["odometer_k"]))
            / num(&e["sigma_odometer_scale_k"]),
    )];
    let m = &e["mounting_arcmin"];
    for a in ["alpha_x", "alpha_z"] {
        let t = num(&truth["mounting"][format!("{a}_rad")]) * arcmin;
        out.push((
            a.to_owned(),
            (num(&m[a]) - t) / num(&m[format!("sigma_{a}")]),
        ));
    }
    for (group, key, scale) in [
        ("lever_arm_m", "lever_arm_b_m", 1.0),
        ("gyro_bias_deg_per_h", "gyro_bias_b_radps", deg_h),
        ("accel_bias_ug", "accel_bias_b_mps2", 1e6 / 9.806_65),
    ] {
        for (i, a) in ["x", "y", "z"].iter().enumerate() {
            let t = num(&truth[key][i]) * scale;
            let g = &e[group];
            out.push((
                format!("{group}.{a}"),
                (num(&g[a]) - t) / num(&g[format!("sigma_{a}")]),
            ));
        }
    }
    for (a, col) in [("pitch", 7), ("roll", 8), ("heading", 9)] {
        let g = &e["attitude_deg"];
        let d = (num(&g[a]) - last[col] + 180.0).rem_euclid(360.0) - 180.0;
        out.push((a.to_owned(), d / num(&g[format!("sigma_{a}")])));
    }
    out
}

fn worst(v: &[(String, f64)]) -> (String, f64) {
    v.iter()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .cloned()
        .expect("estimates")
}

/// How many samples of a read drive carry each mark.
fn marks(imu: &Path, odo: &Path) -> [usize; 3] {
    let d = read_drive(
        &imu.display().to_string(),
        &odo.display().to_string(),
        &ReadOptions::default(),
    )
    .expect("reads");
    let mut n = [0usize; 3];
    DriveSource::<IoError>::pass(&d, usize::MAX, &mut |s| {
        n[match s.bridge() {
            Bridge::Measured => 0,
            Bridge::Spread => 1,
            Bridge::Interpolated => 2,
        }] += 1;
        Ok(())
    })
    .expect("pass");
    n
}

/// Four 0.4 s gaps, increment log and rate log: within 3σ of the truth, reported,
/// health ok. Measured (seed 2): increments worst 1.82σ (accelerometer bias x, as
/// without gaps: 1.76σ), rates worst 2.16σ (accelerometer bias x); before the
/// filter was told of the gaps the rate log's gyro bias x was 10.6σ off. The same
/// gaps on seeds 1, 3–6 (CLI, not in this test): rate logs 8.1, 9.3, 8.5, 11.5,
/// 9.8σ before → 1.4, 1.3, 2.7, 2.9, 3.0σ after (seeds 5 and 6: roll, 2.9σ and
/// 3.0σ on the gap-free files too); increment logs unchanged (1.4–3.0σ, each as
/// its gap-free drive to 0.2σ).
#[test]
fn four_short_gaps_keep_every_estimate_within_three_sigma() {
    let dir = scratch("gaps4");
    let d = dir.display().to_string();
    let r = odoins(&["simulate", "--seed", "2", "--out", &d, "--quiet"]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let (inc, rate, plain_rate) = write_logs(&dir);
    let odo = dir.join("odo.csv");

    // The reader marks the bridged steps: 41 per gap (the 40 dropped rows and the
    // row after, whose increment is spread over them), 42 for a rate log's (the
    // interpolation spans from the row before to the row after); none without gaps.
    assert_eq!(marks(&dir.join("imu.csv"), &odo)[1..], [0, 0]);
    assert_eq!(marks(&plain_rate, &odo)[1..], [0, 0]);
    let m = marks(&inc, &odo);
    assert_eq!(m[1..], [4 * (GAP_LEN + 1), 0], "increment log marks {m:?}");
    let m = marks(&rate, &odo);
    assert_eq!(m[1], 0, "rate log marks {m:?}");
    assert!(
        (4 * (GAP_LEN + 1)..=4 * (GAP_LEN + 2)).contains(&m[2]),
        "rate log marks {m:?}"
    );

    for (imu, name) in [(&inc, "increments"), (&rate, "rates")] {
        let (code, report) = align(&dir, imu, name);
        assert_eq!(
            code, EXIT_OK,
            "{name}: health {}",
            report["health"]["status"]
        );
        let gaps: Vec<f64> = report["events"]
            .as_array()
            .expect("events")
            .iter()
            .filter(|e| e["kind"] == "imu_gap")
            .map(|e| e["start_s"].as_f64().expect("start"))
            .collect();
        assert_eq!(gaps.len(), 4, "{name}: gap events {gaps:?}");
        let e = errors_over_sigma(&dir, &report);
        let (what, w) = worst(&e);
        eprintln!("{name}: worst {what} {w:.2} σ; {e:?}");
        assert!(w.abs() < 3.0, "{name}: {what} {w} σ off the truth");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
