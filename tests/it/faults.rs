//! Integration tests: fault injection. The default drive is simulated, one realistic
//! fault is put into its files, and `odoins align` is run on them as a user would.
//! Every case must end in one of three honest ways:
//! - **recovered**: exit 0, `health.status` `ok`, every estimate within 3σ of the truth;
//! - **flagged**: exit [`EXIT_DEGRADED`], `health.status` not `ok`;
//! - **refused**: exit [`EXIT_BAD_INPUT`], the message naming the file or the option.
//!
//! and never exit 0 with status `ok` and an error beyond 5σ.

use std::path::{Path, PathBuf};

use odoins::cli::{EXIT_BAD_INPUT, EXIT_DEGRADED, EXIT_OK};
use serde_json::Value;

use crate::support::odoins;

fn scratch(name: &str) -> PathBuf {
    crate::support::scratch("faults", name)
}

/// A simulated drive's files, parsed: `rows[i] = [t, values…]`.
struct Files {
    dir: PathBuf,
    imu_header: String,
    imu: Vec<Vec<f64>>,
    odo: Vec<Vec<f64>>,
    truth: Value,
    truth_end: Vec<f64>,
}

fn parse(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("simulated file");
    let mut lines = text.lines();
    let header = lines.next().expect("header").to_owned();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|f| f.parse().expect("simulated number"))
                .collect()
        })
        .collect();
    (header, rows)
}

fn simulate(seed: u64) -> Files {
    let dir = scratch(&format!("sim-{seed}"));
    let seed_s = seed.to_string();
    let out = dir.display().to_string();
    let (code, _, err) = odoins(&["simulate", "--seed", &seed_s, "--out", &out, "--quiet"]);
    assert_eq!(code, EXIT_OK, "simulate: {err}");
    let (imu_header, imu) = parse(&dir.join("imu.csv"));
    let (_, odo) = parse(&dir.join("odo.csv"));
    let (_, truth_rows) = parse(&dir.join("truth.csv"));
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).expect("truth.json"))
            .expect("truth json");
    Files {
        dir,
        imu_header,
        imu,
        odo,
        truth,
        truth_end: truth_rows.last().expect("truth rows").clone(),
    }
}

fn write(path: &Path, header: &str, rows: &[Vec<f64>]) {
    let mut s = String::with_capacity(rows.len() * 120);
    s += header;
    s.push('\n');
    for r in rows {
        let fields: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
        s += &fields.join(",");
        s.push('\n');
    }
    std::fs::write(path, s).expect("write case file");
}

/// One fault: how it changes the files and the extra command-line arguments.
struct Case {
    name: &'static str,
    imu: fn(&mut Vec<Vec<f64>>),
    /// Changes the odometer rows `[t, speed, dist]`; returns the header to write.
    odo: fn(&mut Vec<Vec<f64>>) -> &'static str,
    args: &'static [&'static str],
}

const ODO_HEADER: &str = "t_s,speed_mps,dist_m";

fn keep_imu(_: &mut Vec<Vec<f64>>) {}
fn keep_odo(_: &mut Vec<Vec<f64>>) -> &'static str {
    ODO_HEADER
}
fn in_span(t: f64, a: f64, b: f64) -> bool {
    t > a && t <= b
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "clean",
            imu: keep_imu,
            odo: keep_odo,
            args: &[],
        },
        Case {
            name: "odometer_stuck_at_zero_in_type1",
            imu: keep_imu,
            odo: |o| {
                for r in o.iter_mut().filter(|r| in_span(r[0], 100.0, 103.0)) {
                    r[1] = 0.0;
                    r[2] = 0.0;
                }
                ODO_HEADER
            },
            args: &[],
        },
        Case {
            name: "odometer_stuck_at_zero_cruising",
            imu: keep_imu,
            odo: |o| {
                for r in o.iter_mut().filter(|r| in_span(r[0], 170.0, 173.0)) {
                    r[1] = 0.0;
                    r[2] = 0.0;
                }
                ODO_HEADER
            },
            args: &[],
        },
        Case {
            name: "odometer_frozen_while_accelerating",
            imu: keep_imu,
            odo: |o| {
                let i0 = o.iter().position(|r| r[0] > 95.0).expect("rows");
                let (v, d) = (o[i0][1], o[i0][2]);
                for r in o.iter_mut().filter(|r| in_span(r[0], 95.0, 100.0)) {
                    r[1] = v;
                    r[2] = d;
                }
                ODO_HEADER
            },
            args: &[],
        },
        Case {
            name: "wheel_slip_bursts",
            imu: keep_imu,
            odo: |o| {
                for r in o.iter_mut().filter(|r| {
                    in_span(r[0], 120.0, 121.0)
                        || in_span(r[0], 300.0, 301.0)
                        || in_span(r[0], 450.0, 450.5)
                }) {
                    r[1] *= 1.15;
                    r[2] *= 1.15;
                }
                ODO_HEADER
            },
            args: &[],
        },
        Case {
            name: "odometer_dropout_2s",
            imu: keep_imu,
            odo: |o| {
                o.retain(|r| !in_span(r[0], 250.0, 252.0));
                ODO_HEADER
            },
            args: &[],
        },
        Case {
            name: "gyro_spike",
            imu: |m| {
                let i = m.iter().position(|r| r[0] > 300.0).expect("rows");
                m[i][3] += 0.05;
            },
            odo: keep_odo,
            args: &[],
        },
        Case {
            name: "accelerometer_spike",
            imu: |m| {
                let i = m.iter().position(|r| r[0] > 330.0).expect("rows");
                m[i][4] += 0.5;
            },
            odo: keep_odo,
            args: &[],
        },
        Case {
            name: "odometer_in_kmph",
            imu: keep_imu,
            odo: |o| {
                for r in o.iter_mut() {
                    r[1] *= 3.6;
                    r.truncate(2);
                }
                "t_s,speed_mps"
            },
            args: &[],
        },
        Case {
            name: "accelerometer_in_g_seconds",
            imu: |m| {
                for r in m.iter_mut() {
                    for v in &mut r[4..7] {
                        *v /= 9.806_65;
                    }
                }
            },
            odo: keep_odo,
            args: &[],
        },
        Case {
            name: "odometer_at_1hz",
            imu: keep_imu,
            odo: |o| {
                let mut out = Vec::new();
                let mut acc = 0.0;
                for r in o.iter() {
                    acc += r[2];
                    let t = r[0];
                    if (t - t.round()).abs() < 1e-6 {
                        out.push(vec![t.round(), acc]);
                        acc = 0.0;
                    }
                }
                *o = out;
                "t_s,dist_m"
            },
            args: &[],
        },
        Case {
            name: "initial_heading_180_off_sigma_90",
            imu: keep_imu,
            odo: keep_odo,
            args: &[
                "--initial-heading-deg",
                "180.5",
                "--initial-heading-sigma-deg",
                "90",
            ],
        },
        Case {
            name: "odometer_50ms_late",
            imu: keep_imu,
            odo: |o| {
                for r in o.iter_mut() {
                    r[0] += 0.05;
                }
                ODO_HEADER
            },
            args: &[],
        },
    ]
}

/// `(name, estimate, σ, truth)` of every reported state, in the report's units.
fn compare(report: &Value, f: &Files) -> Vec<(String, f64, f64, f64)> {
    let e = &report["estimates"];
    let t = &f.truth;
    let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let arcmin = |rad: &Value| num(rad).to_degrees() * 60.0;
    let mut rows = vec![
        (
            "k".to_owned(),
            num(&e["odometer_scale_k"]),
            num(&e["sigma_odometer_scale_k"]),
            num(&t["odometer_k"]),
        ),
        (
            "alpha_x".to_owned(),
            num(&e["mounting_arcmin"]["alpha_x"]),
            num(&e["mounting_arcmin"]["sigma_alpha_x"]),
            arcmin(&t["mounting"]["alpha_x_rad"]),
        ),
        (
            "alpha_z".to_owned(),
            num(&e["mounting_arcmin"]["alpha_z"]),
            num(&e["mounting_arcmin"]["sigma_alpha_z"]),
            arcmin(&t["mounting"]["alpha_z_rad"]),
        ),
    ];
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        let sig = format!("sigma_{axis}");
        rows.push((
            format!("lever_{axis}"),
            num(&e["lever_arm_m"][axis]),
            num(&e["lever_arm_m"][&sig]),
            num(&t["lever_arm_b_m"][i]),
        ));
        rows.push((
            format!("gyro_bias_{axis}"),
            num(&e["gyro_bias_deg_per_h"][axis]),
            num(&e["gyro_bias_deg_per_h"][&sig]),
            num(&t["gyro_bias_b_radps"][i]).to_degrees() * 3600.0,
        ));
        rows.push((
            format!("accel_bias_{axis}"),
            num(&e["accel_bias_ug"][axis]),
            num(&e["accel_bias_ug"][&sig]),
            num(&t["accel_bias_b_mps2"][i]) / 9.806_65e-6,
        ));
    }
    let a = &e["attitude_deg"];
    // truth.csv: t, lat, lon, h, v_e, v_n, v_u, pitch, roll, heading (deg).
    let end = &f.truth_end;
    rows.push((
        "pitch".into(),
        num(&a["pitch"]),
        num(&a["sigma_pitch"]),
        end[7],
    ));
    rows.push((
        "roll".into(),
        num(&a["roll"]),
        num(&a["sigma_roll"]),
        end[8],
    ));
    let wrap = |d: f64| (d + 180.0).rem_euclid(360.0) - 180.0;
    rows.push((
        "heading".into(),
        wrap(num(&a["heading"])),
        num(&a["sigma_heading"]),
        wrap(end[9]),
    ));
    rows
}

#[derive(Debug, PartialEq)]
enum Ending {
    Recovered,
    Flagged(String),
    Refused,
}

fn run_case(f: &Files, case: &Case) -> Result<(Ending, f64), String> {
    let dir = f.dir.join(case.name);
    std::fs::create_dir_all(&dir).expect("case dir");
    let mut imu = f.imu.clone();
    (case.imu)(&mut imu);
    let mut odo = f.odo.clone();
    let odo_header = (case.odo)(&mut odo);
    let (imu_p, odo_p, rep_p) = (dir.join("imu.csv"), dir.join("odo.csv"), dir.join("r.json"));
    write(&imu_p, &f.imu_header, &imu);
    write(&odo_p, odo_header, &odo);
    let (imu_s, odo_s, rep_s) = (
        imu_p.display().to_string(),
        odo_p.display().to_string(),
        rep_p.display().to_string(),
    );
    let sensors = f.dir.join("sensors.toml").display().to_string();
    let mut args = vec![
        "align",
        "--imu",
        &imu_s,
        "--odo",
        &odo_s,
        "--sensors",
        &sensors,
        "--report",
        &rep_s,
        "--quiet",
    ];
    args.extend_from_slice(case.args);
    let (code, _, err) = odoins(&args);
    if code == EXIT_BAD_INPUT {
        // A refusal names what it refuses: the file, or the option it was given.
        let names_flag = case
            .args
            .iter()
            .any(|a| a.starts_with("--") && err.contains(a.trim_start_matches('-')));
        if !(err.contains("imu.csv") || err.contains("odo.csv") || names_flag) {
            return Err(format!("refused without naming the file or option: {err}"));
        }
        if rep_p.exists() {
            return Err("refused but left a report behind".into());
        }
        return Ok((Ending::Refused, f64::NAN));
    }
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(&rep_p)
            .map_err(|e| format!("exit {code}, no report: {e}: {err}"))?,
    )
    .map_err(|e| format!("report is not JSON: {e}"))?;
    let status = report["health"]["status"]
        .as_str()
        .ok_or("report without health.status")?
        .to_owned();
    let worst = compare(&report, f)
        .into_iter()
        .map(|(n, est, sigma, truth)| ((est - truth).abs() / sigma, n))
        .fold((0.0_f64, String::new()), |a, b| {
            if b.0 > a.0 || b.0.is_nan() { b } else { a }
        });
    match (code, status.as_str()) {
        (EXIT_OK, "ok") if worst.0 <= 3.0 => Ok((Ending::Recovered, worst.0)),
        (EXIT_OK, "ok") => Err(format!(
            "exit 0, status ok, but {} is {:.1}σ off",
            worst.1, worst.0
        )),
        (EXIT_DEGRADED, s) if s != "ok" => {
            let failed: Vec<String> = report["health"]["checks"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter(|c| c["passed"] == false)
                        .filter_map(|c| c["name"].as_str().map(str::to_owned))
                        .collect()
                })
                .unwrap_or_default();
            Ok((Ending::Flagged(failed.join(" ")), worst.0))
        }
        (c, s) => Err(format!("exit {c} with status {s}: {err}")),
    }
}

#[test]
fn every_fault_is_recovered_flagged_or_refused() {
    let mut problems = Vec::new();
    let mut table = String::new();
    for seed in 1..=3 {
        let f = simulate(seed);
        for case in cases() {
            match run_case(&f, &case) {
                Ok((ending, worst)) => {
                    table += &format!(
                        "seed {seed} {:<36} {ending:?} (worst {worst:.1}σ)\n",
                        case.name
                    );
                    if case.name == "clean" && ending != Ending::Recovered {
                        problems.push(format!("seed {seed}: the clean drive is {ending:?}"));
                    }
                }
                Err(e) => problems.push(format!("seed {seed} {}: {e}", case.name)),
            }
        }
        let _ = std::fs::remove_dir_all(&f.dir);
    }
    eprintln!("{table}");
    assert!(problems.is_empty(), "{}\n{table}", problems.join("\n"));
}

// The real phone-IMU drive (comma2k19) is no longer refused: `tests/it/gnss.rs`
// checks its MEMS-gyro result (heading unobservable, degraded) and the GNSS-aided one.
