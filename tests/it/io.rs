//! Integration tests: io — the drive reader (`read_drive`: each file read once into a
//! sample store) against the simulator and known signals: the same samples bit for bit
//! where nothing is resampled, right values where it is, bounded memory, gaps bridged.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use odoins::io::{Drive, DriveSource, InputEventKind, ReadOptions, read_drive};
use odoins_strapdown::ImuIncrement;

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("odoins-it-io-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn bits(s: &ImuIncrement) -> [u64; 6] {
    let (g, a) = (&s.dtheta_b, &s.dv_b);
    [g.x(), g.y(), g.z(), a.x(), a.y(), a.z()].map(f64::to_bits)
}

/// The numeric rows of a CSV file (after its header).
fn rows_of(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("readable CSV");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
        .collect()
}

/// The default scenario (shortened to `segments` segments) written by `simulate`.
fn simulated(dir: &Path, segments: usize) -> Drive {
    let mut sc = odoins_sim::Scenario::paper_table1();
    sc.segments.truncate(segments);
    let sim = odoins_sim::simulate(&sc, 5).expect("simulate");
    odoins::cli::write_simulation(dir, &sc, &sim).expect("write");
    odoins::pipeline::drive_from_sim(&sim)
}

/// The simulator's default 600 s drive reads back to exactly the simulated drive
/// (nothing resampled); the store stays in memory (the spilled store is read back by
/// the 1200 s test in cli.rs and the store's unit test) and a pass over the
/// store yields the same samples as the in-memory drive, twice.
#[test]
fn default_simulation_reads_back_bit_for_bit_through_the_store() {
    let dir = scratch("default");
    let sim = simulated(&dir, usize::MAX);
    let d = read_drive(
        &s(&dir.join("imu.csv")),
        &s(&dir.join("odo.csv")),
        &ReadOptions::default(),
    )
    .expect("reads");
    assert!(
        !d.spilled(),
        "600 s of samples stay within the in-memory limit"
    );
    assert_eq!(d.to_drive().expect("store"), sim);
    // A speed column on the IMU's stamps: trapezoids of two readings, as the
    // simulator's in-memory drive declares them too (the equality above).
    assert_eq!(d.info.odo_speed_noise, odoins_filter::SpeedNoise::Trapezoid);
    for _ in 0..2 {
        let mut k = 0usize;
        d.pass(usize::MAX, &mut |x| {
            assert_eq!(bits(x.imu()), bits(&sim.imu[k]), "sample {k}");
            assert_eq!(x.odo_speed_mps().to_bits(), sim.odo_speed_mps[k].to_bits());
            k += 1;
            Ok::<(), odoins::io::IoError>(())
        })
        .expect("pass");
        assert_eq!(k, sim.imu.len());
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Rates in forward-right-down axes and a cumulative distance at 83 Hz with jitter:
/// both resampled, and the resampled drive keeps the totals (angle, velocity change,
/// distance) of the simulated one.
#[test]
fn rates_imu_and_jittery_distance_odometer_are_resampled_keeping_the_totals() {
    let dir = scratch("rates");
    let sim = simulated(&dir, 3);
    let imu = rows_of(&dir.join("imu.csv"));
    let odo = rows_of(&dir.join("odo.csv"));
    crate::support::write_frd_rates(&dir, &imu, 0.01);
    let mut text = String::from("time,cum_dist_m\n");
    let mut cum = 0.0;
    for (i, r) in odo.iter().enumerate().step_by(2) {
        cum += r[2] + odo.get(i + 1).map_or(0.0, |n| n[2]);
        let jitter = 0.0015 * (i as f64 * 1.3).sin();
        let _ = writeln!(text, "{:?},{cum:?}", r[0] + jitter);
    }
    std::fs::write(dir.join("odo_cum.csv"), text).expect("write");
    let mut o = ReadOptions::default();
    o.columns.time = "time".into();
    o.axes = Some(odoins::io::ImuAxes::parse("frd").expect("valid"));
    let d = read_drive(
        &s(&dir.join("imu_frd.csv")),
        &s(&dir.join("odo_cum.csv")),
        &o,
    )
    .expect("reads");
    assert!(d.info.imu_resampled && d.info.odo_resampled);
    // A distance column: Δdistance/dt, declared white.
    assert_eq!(d.info.odo_speed_noise, odoins_filter::SpeedNoise::White);
    let got = d.to_drive().expect("store");
    assert!(got.imu.len() > 1000);
    let total = |v: &[ImuIncrement]| -> f64 { v.iter().map(|s| s.dv_b.z()).sum() };
    let n = got.imu.len();
    let rel = (total(&got.imu) - total(&sim.imu[..n])).abs() / total(&sim.imu[..n]);
    assert!(rel < 2e-3, "Δv_z total differs by {rel}");
    let dist = |v: &[f64]| -> f64 { v.iter().sum::<f64>() * 0.01 };
    let dd = (dist(&got.odo_speed_mps) - dist(&sim.odo_speed_mps[..n])).abs();
    assert!(dd < 0.5, "distance differs by {dd} m");
    let _ = std::fs::remove_dir_all(dir);
}

/// A synthetic drive of `seconds` at 100 Hz with 1 ms timestamp jitter, constant rate
/// and specific force, and a speed odometer at 83 Hz.
fn synthetic(dir: &Path, seconds: usize) -> (PathBuf, PathBuf) {
    let (w, f, v) = (0.01, 0.2, 10.0);
    let mut s = String::with_capacity(seconds * 100 * 80);
    s.push_str("t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps\n");
    let mut prev = 0.0;
    for k in 1..=seconds * 100 {
        let t = k as f64 * 0.01 + 0.001 * ((k as f64) * 0.7).sin();
        let h = t - prev;
        prev = t;
        let _ = writeln!(s, "{t:?},0.0,0.0,{:?},0.0,{:?},{:?}", w * h, f * h, 9.8 * h);
    }
    let imu = dir.join("imu.csv");
    std::fs::write(&imu, &s).expect("write");
    s.clear();
    s.push_str("t_s,speed_mps\n");
    for k in 0..=seconds * 83 {
        let _ = writeln!(s, "{:?},{v:?}", k as f64 / 83.0);
    }
    let odo = dir.join("odo.csv");
    std::fs::write(&odo, &s).expect("write");
    (imu, odo)
}

/// A 6000 s jittery drive (600 000 IMU rows): the median (by counting) lands on
/// 100 Hz, the resampled samples are the constant rate times dt.
#[test]
fn a_long_jittery_drive_resamples_right() {
    let dir = scratch("long");
    let seconds = 6000;
    let (imu, odo) = synthetic(&dir, seconds);
    let d = read_drive(&s(&imu), &s(&odo), &ReadOptions::default()).expect("reads");
    assert!(d.info.imu_resampled && d.info.odo_resampled);
    assert!((d.info.rate_hz - 100.0).abs() < 1e-2, "{}", d.info.rate_hz);
    let dt = 1.0 / d.info.rate_hz;
    let n = d.info.samples;
    assert!(n + 2 >= seconds * 100 && n <= seconds * 100);
    let (mut k, mut worst) = (0usize, 0.0f64);
    d.pass(usize::MAX, &mut |x| {
        if k > 0 && k + 1 < n {
            let (inc, v) = (x.imu(), x.odo_speed_mps());
            worst = worst
                .max((inc.dtheta_b.z() - 0.01 * dt).abs() / 1e-4)
                .max((inc.dv_b.y() - 0.2 * dt).abs() / 2e-3)
                .max((inc.dv_b.z() - 9.8 * dt).abs() / 0.098)
                .max((v - 10.0).abs() / 10.0);
        }
        k += 1;
        Ok::<(), odoins::io::IoError>(())
    })
    .expect("pass");
    assert_eq!(k, n);
    assert!(worst < 1e-9, "relative error {worst}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Short gaps are bridged and reported (IMU 0.2 s, odometer 5 s), longer ones are
/// errors naming file, line and time; the same dropped rows are judged alike
/// wherever they fall (whole-nanosecond intervals).
#[test]
fn short_gaps_are_bridged_and_reported_long_ones_refused() {
    let dir = scratch("gaps");
    simulated(&dir, 4);
    let imu_text = std::fs::read_to_string(dir.join("imu.csv")).expect("read");
    let odo_text = std::fs::read_to_string(dir.join("odo.csv")).expect("read");
    let drop_lines = |text: &str, from: usize, n: usize| -> String {
        text.lines()
            .enumerate()
            .filter(|(i, _)| *i < from || *i >= from + n)
            .map(|(_, l)| format!("{l}\n"))
            .collect()
    };
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        s(&p)
    };
    let imu_gap = write("imu_gap.csv", &drop_lines(&imu_text, 2000, 20));
    let odo_gap = write("odo_gap.csv", &drop_lines(&odo_text, 3000, 500));
    let odo = write("odo.csv", &odo_text);
    let imu = write("imu.csv", &imu_text);
    let d = read_drive(&imu_gap, &odo_gap, &ReadOptions::default()).expect("bridged");
    let kinds: Vec<_> = d.events.iter().map(|e| e.kind).collect();
    assert_eq!(
        kinds,
        [InputEventKind::ImuGap, InputEventKind::OdometerGap],
        "{:?}",
        d.events
    );
    assert!((d.events[0].end_s - d.events[0].start_s - 0.21).abs() < 1e-9);
    assert!((d.events[1].end_s - d.events[1].start_s - 5.01).abs() < 1e-9);
    assert!(d.info.imu_resampled && d.info.odo_resampled);
    let strict = ReadOptions {
        max_odo_gap_s: 1.0,
        ..ReadOptions::default()
    };
    let e = read_drive(&imu, &odo_gap, &strict).expect_err("too long");
    let m = e.to_string();
    assert!(
        m.contains("odo_gap.csv") && m.contains("line 3001") && m.contains("gap of"),
        "{m}"
    );
    // Four rows dropped (a 50 ms interval, exactly 5 × nominal) is no gap, anywhere.
    for at in [100, 1234, 2890] {
        let p = write("imu4.csv", &drop_lines(&imu_text, at, 4));
        let d = read_drive(&p, &odo, &ReadOptions::default()).expect("not a gap");
        assert!(d.events.is_empty(), "at {at}: {:?}", d.events);
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Memory stays bounded on hostile inputs: `/dev/zero` and a long file without a
/// newline fail at the line cap, fast.
#[test]
fn endless_lines_fail_at_the_cap() {
    let dir = scratch("endless");
    simulated(&dir, 2);
    let odo = s(&dir.join("odo.csv"));
    let t = std::time::Instant::now();
    if Path::new("/dev/zero").exists() {
        let e = read_drive("/dev/zero", &odo, &ReadOptions::default()).expect_err("zeros");
        assert!(e.to_string().contains("/dev/zero"), "{e}");
    }
    let p = dir.join("one-line.csv");
    std::fs::write(&p, "1,".repeat(1 << 20)).expect("write");
    let e = read_drive(&s(&p), &odo, &ReadOptions::default()).expect_err("no newline");
    assert!(e.to_string().contains("longer than"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 5.0);
    let _ = std::fs::remove_dir_all(dir);
}
