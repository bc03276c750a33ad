//! Integration tests: users' own files, end to end through `odoins align`. The
//! simulated default drive is rewritten the ways users' logs come (own column names,
//! units, delimiters, wheel speeds, KF-GINS text, a ROS 2 MCAP log) and each must
//! give the estimates of the plain files: bit for bit where the rewriting is exact,
//! within a stated fraction of each estimate's σ where units are converted.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::cli::{odoins, read_report, scratch};
use odoins::cli::EXIT_OK;

/// The default drive (seed 2) as `simulate` writes it, and its rows.
struct Files {
    dir: PathBuf,
    imu: Vec<Vec<f64>>,
    odo: Vec<Vec<f64>>,
}

impl Files {
    fn new(name: &str) -> Self {
        let dir = scratch(name);
        let d = dir.display().to_string();
        let r = odoins(&["simulate", "--seed", "2", "--out", &d, "--quiet"]);
        assert_eq!(r.code, EXIT_OK, "{}", r.err);
        let rows = |f: &str| -> Vec<Vec<f64>> {
            std::fs::read_to_string(dir.join(f))
                .expect("read")
                .lines()
                .skip(1)
                .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
                .collect()
        };
        let (imu, odo) = (rows("imu.csv"), rows("odo.csv"));
        Self { dir, imu, odo }
    }

    fn p(&self, f: &str) -> String {
        self.dir.join(f).display().to_string()
    }

    /// Writes `name` from a header and one line per row made by `row`.
    fn write(&self, name: &str, header: &str, rows: &[Vec<f64>], row: impl Fn(&[f64]) -> String) {
        let mut s = String::new();
        if !header.is_empty() {
            s += header;
            s.push('\n');
        }
        for r in rows {
            s += &row(r);
            s.push('\n');
        }
        std::fs::write(self.dir.join(name), s).expect("write");
    }

    /// `align` on `imu` and `odo` with extra arguments; the report's estimates.
    fn align(&self, imu: &str, odo: &str, extra: &[&str]) -> serde_json::Value {
        let report = self.p(&format!("report-{}.json", imu.replace(['/', '.'], "_")));
        let (imu, odo, sensors) = (self.p(imu), self.p(odo), self.p("sensors.toml"));
        let mut args = vec![
            "align",
            "--imu",
            &imu,
            "--odo",
            &odo,
            "--report",
            &report,
            "--quiet",
            // The estimates are compared; a health verdict is not the question here.
            "--allow-degraded",
        ];
        if !extra.contains(&"--sensors") {
            args.extend(["--sensors", &sensors]);
        }
        args.extend_from_slice(extra);
        let r = odoins(&args);
        assert_eq!(r.code, EXIT_OK, "{imu}: {}", r.err);
        read_report(&report)["estimates"].clone()
    }
}

/// The largest |a − b| / σ over every estimate with a σ (a number `K` beside `sigma_K`).
fn max_sigma_fraction(a: &serde_json::Value, b: &serde_json::Value) -> f64 {
    let (Some(x), Some(y)) = (a.as_object(), b.as_object()) else {
        return 0.0;
    };
    let mut worst = 0.0f64;
    for (k, v) in x {
        if let (Some(p), Some(q), Some(s)) = (
            v.as_f64(),
            y.get(k).and_then(serde_json::Value::as_f64),
            x.get(&format!("sigma_{k}"))
                .and_then(serde_json::Value::as_f64),
        ) {
            worst = worst.max((p - q).abs() / s);
        } else if v.is_object() {
            worst = worst.max(max_sigma_fraction(v, &y[k]));
        }
    }
    worst
}

/// A sensors file: the simulated one plus extra sections.
fn sensors_with(f: &Files, name: &str, extra: &str) -> String {
    let base = std::fs::read_to_string(f.dir.join("sensors.toml")).expect("read");
    std::fs::write(f.dir.join(name), format!("{base}\n{extra}")).expect("write");
    f.p(name)
}

#[test]
fn own_names_delimiters_wheels_units_and_kf_gins_give_the_plain_estimates() {
    let f = Files::new("own");
    let plain = f.align("imu.csv", "odo.csv", &[]);
    let join = |r: &[f64], sep: &str| {
        r.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(sep)
    };

    // Own column names (sensors [columns]) with semicolons: exact.
    f.write(
        "own-imu.csv",
        "Time;gx;gy;gz;ax;ay;az;temp_C",
        &f.imu,
        |r| format!("{};21.5", join(r, ";")),
    );
    f.write("own-odo.csv", "Time;v;ticks", &f.odo, |r| {
        format!("{:?};{:?};7", r[0], r[1])
    });
    let s = sensors_with(
        &f,
        "own.toml",
        "[columns]\ntime = \"Time\"\nimu = [\"gx\", \"gy\", \"gz\", \"ax\", \"ay\", \"az\"]\n\
         speed = \"v\"\n[input]\ndelimiter = \"semicolon\"\n",
    );
    assert_eq!(
        f.align("own-imu.csv", "own-odo.csv", &["--sensors", &s]),
        plain
    );

    // Whitespace-separated text (--delimiter): exact.
    let ws = "t_s dtheta_x_rad dtheta_y_rad dtheta_z_rad dv_x_mps dv_y_mps dv_z_mps";
    f.write("ws-imu.txt", ws, &f.imu, |r| join(r, "  \t"));
    f.write("ws-odo.txt", "t_s  speed_mps dist_m", &f.odo, |r| {
        join(r, " ")
    });
    let e = f.align("ws-imu.txt", "ws-odo.txt", &["--delimiter", "whitespace"]);
    assert_eq!(e, plain);

    // KF-GINS IMU text: headerless, blank-separated, forward-right-down, an 8th
    // column ignored: exact (the axis swap only moves and negates numbers).
    f.write("kf-gins.txt", "", &f.imu, |r| {
        format!(
            "{:?} {:?} {:?} {:?} {:?} {:?} {:?} 0",
            r[0], r[2], r[1], -r[3], r[5], r[4], -r[6]
        )
    });
    let e = f.align("kf-gins.txt", "odo.csv", &["--imu-format", "kf-gins"]);
    assert_eq!(e, plain);

    // Four wheel speeds: the rear two straddle the speed (their mean is it to
    // rounding), the front two are off by 5 % so that using them would show.
    f.write("wheels.csv", "t_s,v_fl,v_fr,v_rl,v_rr", &f.odo, |r| {
        let d = 0.3 * (r[0] * 0.7).sin();
        format!(
            "{:?},{:?},{:?},{:?},{:?}",
            r[0],
            1.05 * r[1],
            1.05 * r[1],
            r[1] + d,
            r[1] - d
        )
    });
    let e = f.align("imu.csv", "wheels.csv", &["--wheels", "v_rl,v_rr"]);
    let w = max_sigma_fraction(&e, &plain);
    assert!(w < 1e-3, "rear-wheel mean: estimates off by {w} σ");
    let front = f.align("imu.csv", "wheels.csv", &["--wheels", "v_fl,v_fr"]);
    let k = |v: &serde_json::Value| v["odometer_scale_k"].as_f64().expect("k");
    assert!(
        (k(&front) / k(&plain) - 1.0 / 1.05).abs() < 1e-3,
        "the front wheels are read 5 % fast: k {} vs {}",
        k(&front),
        k(&plain)
    );

    // [units]: milliseconds, degrees, g, km/h (conversions round: within 1e-3 σ).
    let g = odoins_attitude::units::STANDARD_GRAVITY_MPS2;
    let kmh = odoins_attitude::units::MPS_PER_KMPH;
    f.write(
        "units-imu.csv",
        "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps",
        &f.imu,
        |r| {
            format!(
                "{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                r[0] * 1e3,
                r[1].to_degrees(),
                r[2].to_degrees(),
                r[3].to_degrees(),
                r[4] / g,
                r[5] / g,
                r[6] / g
            )
        },
    );
    f.write("units-odo.csv", "t_s,speed_mps", &f.odo, |r| {
        format!("{:?},{:?}", r[0] * 1e3, r[1] / kmh)
    });
    let s = sensors_with(
        &f,
        "units.toml",
        "[units]\ntime = \"ms\"\ngyro = \"deg\"\naccel = \"g\"\nspeed = \"kmh\"\n",
    );
    let e = f.align("units-imu.csv", "units-odo.csv", &["--sensors", &s]);
    let w = max_sigma_fraction(&e, &plain);
    assert!(w < 1e-3, "units: estimates off by {w} σ");
    // Micro- and nanosecond timestamps read to the same drive as seconds (to rounding).
    for (unit, scale) in [("us", 1e6), ("ns", 1e9)] {
        let name = format!("{unit}-imu.csv");
        f.write(
            &name,
            "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps",
            &f.imu,
            |r| {
                let mut r = r.to_vec();
                r[0] = (r[0] * scale).round();
                join(&r, ",")
            },
        );
        let oname = format!("{unit}-odo.csv");
        f.write(&oname, "t_s,speed_mps", &f.odo, |r| {
            format!("{:?},{:?}", (r[0] * scale).round(), r[1])
        });
        let s = sensors_with(
            &f,
            &format!("{unit}.toml"),
            &format!("[units]\ntime = \"{unit}\"\n"),
        );
        let e = f.align(&name, &oname, &["--sensors", &s]);
        let w = max_sigma_fraction(&e, &plain);
        assert!(w < 1e-3, "{unit}: estimates off by {w} σ");
    }
    let _ = std::fs::remove_dir_all(&f.dir);
}

/// Writes the drive as a ROS 2 log: IMU rates (each increment's mean rate, stamped
/// at the middle of its interval) in forward-left-up axes, odometer speed as
/// `nav_msgs/Odometry` or `geometry_msgs/TwistStamped`; and the same rates and
/// speeds as CSV files (`rates.csv`, `odo-ros.csv`, the times as the reader makes them).
fn write_ros2(f: &Files, twist: bool) -> PathBuf {
    use odoins::io::mcap::{RosMessage, stamp_s, write_ros2_log};
    let dt = 0.01;
    let ns = |t: f64| {
        let n = (t * 1e9).round() as i64;
        ((n / 1_000_000_000) as i32, (n % 1_000_000_000) as u32)
    };
    let mut msgs = Vec::new();
    let mut csv = String::from(
        "t_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2\n",
    );
    let mut odo_csv = String::from("t_s,speed_mps\n");
    let (mut i, mut o) = (f.imu.iter().peekable(), f.odo.iter().peekable());
    // Interleaved by time, as a recorder writes them.
    loop {
        let ti = i.peek().map(|r| r[0] - 0.5 * dt);
        let to = o.peek().map(|r| r[0]);
        match (ti, to) {
            (Some(a), b) if b.is_none_or(|b| a <= b) => {
                let r = i.next().expect("peeked");
                let stamp = ns(a);
                let w = [r[1] / dt, r[2] / dt, r[3] / dt];
                let a_ = [r[4] / dt, r[5] / dt, r[6] / dt];
                // RFU → FLU: x forward, y left, z up.
                let (gyro_radps, accel_mps2) = ([w[1], -w[0], w[2]], [a_[1], -a_[0], a_[2]]);
                msgs.push(RosMessage::Imu {
                    stamp,
                    gyro_radps,
                    accel_mps2,
                });
                writeln!(
                    csv,
                    "{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                    stamp_s(stamp.0, stamp.1),
                    w[0],
                    w[1],
                    w[2],
                    a_[0],
                    a_[1],
                    a_[2]
                )
                .expect("string");
            }
            (_, Some(b)) => {
                let r = o.next().expect("peeked");
                let stamp = ns(b);
                writeln!(odo_csv, "{:?},{:?}", stamp_s(stamp.0, stamp.1), r[1]).expect("string");
                msgs.push(if twist {
                    RosMessage::Twist {
                        stamp,
                        speed_mps: r[1],
                    }
                } else {
                    RosMessage::Odometry {
                        stamp,
                        speed_mps: r[1],
                    }
                });
            }
            _ => break,
        }
    }
    let mcap = f.dir.join(if twist { "twist.mcap" } else { "drive.mcap" });
    write_ros2_log(&mcap, &msgs).expect("write MCAP");
    std::fs::write(f.dir.join("rates.csv"), csv).expect("write");
    std::fs::write(f.dir.join("odo-ros.csv"), odo_csv).expect("write");
    mcap
}

/// An MCAP log of the simulated drive (ROS 2 Imu + Odometry, one file for both)
/// aligns to exactly the estimates of the same rates and speeds as CSV, and to the
/// plain increments' estimates within 0.5 σ (measured 0.15 σ with the NHC σ at 0.02 m/s,
/// 0.31 σ at the shipped 0.001 m/s, whose σ are smaller; seed 2: rates stamped
/// mid-interval, then integrated as a piecewise-linear rate, are not the increments).
#[test]
fn a_ros2_mcap_log_aligns_like_the_csv_files() {
    let f = Files::new("mcap");
    let plain = f.align("imu.csv", "odo.csv", &[]);
    let m = write_ros2(&f, false).display().to_string();
    let from_mcap = f.align(&m, &m, &[]);
    let rates_csv = f.align("rates.csv", "odo-ros.csv", &[]);
    assert_eq!(from_mcap, rates_csv, "MCAP vs the same rates as CSV");
    let w = max_sigma_fraction(&from_mcap, &plain);
    assert!(w < 0.5, "MCAP vs increments: {w} σ");
    // TwistStamped, and the topics named.
    let t = write_ros2(&f, true).display().to_string();
    let e = f.align(&t, &t, &["--imu-topic", "/imu", "--odo-topic", "/twist"]);
    assert_eq!(e, from_mcap);
    // A topic that is not there, or of the wrong type: exit 2 naming the topics.
    for (flag, topic, needle) in [
        ("--imu-topic", "/nope", "no topic `/nope`"),
        ("--odo-topic", "/imu", "holds sensor_msgs/msg/Imu"),
    ] {
        let r = odoins(&["align", "--imu", &m, "--odo", &m, flag, topic, "--quiet"]);
        assert_eq!(r.code, odoins::cli::EXIT_BAD_INPUT, "{}", r.err);
        assert!(r.err.contains(needle) && r.err.contains(flag), "{}", r.err);
    }
    let _ = std::fs::remove_dir_all(&f.dir);
}

/// An odometer whose timestamps are 50 ms late: with `--odo-delay-s 0.05` the
/// estimates are those of the clean files (the shifted stamps land on the IMU's
/// epochs again, so nothing is resampled); without it they are not.
#[test]
fn a_declared_odometer_latency_recovers_the_clean_result() {
    let f = Files::new("delay");
    let plain = f.align("imu.csv", "odo.csv", &[]);
    f.write("late.csv", "t_s,speed_mps,dist_m", &f.odo, |r| {
        format!("{:?},{:?},{:?}", r[0] + 0.05, r[1], r[2])
    });
    let fixed = f.align("imu.csv", "late.csv", &["--odo-delay-s", "0.05"]);
    assert_eq!(fixed, plain);
    let late = f.align("imu.csv", "late.csv", &[]);
    let w = max_sigma_fraction(&late, &plain);
    assert!(
        w > 0.01,
        "a 50 ms latency left alone moves the estimates ({w} σ)"
    );
    let r = odoins(&[
        "align",
        "--imu",
        &f.p("imu.csv"),
        "--odo",
        &f.p("odo.csv"),
        "--odo-delay-s",
        "5",
    ]);
    assert_eq!(r.code, odoins::cli::EXIT_BAD_INPUT);
    assert!(r.err.contains("odo-delay-s"), "{}", r.err);
    let _ = std::fs::remove_dir_all(&f.dir);
}

/// A 0.4 s IMU gap (40 rows dropped mid-drive) is bridged: the grid keeps its
/// steps across it, so the drive has the samples of the gap-free one and the EKF
/// adds its process noise Q·T over the gap's real length (no step is stretched);
/// the gap is reported and the estimates stay within 1σ of the plain files'.
#[test]
fn a_short_imu_gap_is_bridged_over_its_real_length() {
    use odoins::io::{InputEventKind, ReadOptions, read_drive};
    let f = Files::new("gap");
    let plain = f.align("imu.csv", "odo.csv", &[]);
    let header = "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps";
    let (a, b) = (30_000, 30_040);
    let kept: Vec<Vec<f64>> = f.imu[..a].iter().chain(&f.imu[b..]).cloned().collect();
    // The row after the gap carries the whole gap's increments (as a logger that
    // dropped rows but kept integrating would write them).
    let mut kept = kept;
    for r in &f.imu[a..b] {
        for i in 1..7 {
            kept[a][i] += r[i];
        }
    }
    f.write("gap.csv", header, &kept, |r| {
        r.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(",")
    });
    let o = ReadOptions::default();
    let d = read_drive(&f.p("gap.csv"), &f.p("odo.csv"), &o).expect("bridged");
    let full = read_drive(&f.p("imu.csv"), &f.p("odo.csv"), &o).expect("plain");
    // One step per nominal interval across the gap (the resampled span is floored,
    // which can drop the last sample).
    let n = (d.info.samples, full.info.samples);
    assert!(n.0 <= n.1 && n.1 - n.0 <= 1, "samples {n:?}");
    assert!(d.info.imu_resampled);
    assert_eq!(d.events.len(), 1);
    assert_eq!(d.events[0].kind, InputEventKind::ImuGap);
    assert!((d.events[0].end_s - d.events[0].start_s - 0.41).abs() < 1e-9);
    let e = f.align("gap.csv", "odo.csv", &[]);
    let w = max_sigma_fraction(&e, &plain);
    assert!(w < 1.0, "a bridged 0.4 s gap moves the estimates by {w} σ");
    let _ = std::fs::remove_dir_all(&f.dir);
}
