//! Integration tests: io — the streaming drive reader (`DriveFiles`) against the batch
//! readers (`read_imu` → `read_odo` → `synchronise`) and the simulator: the same samples
//! bit for bit on every path of the time-base rule, the same errors, bounded buffers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use odoins::io::{
    Columns, Drive, DriveFiles, ImuAxes, IoError, open, read_imu, read_odo, synchronise,
};
use odoins_strapdown::ImuIncrement;

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("odoins-it-io-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

/// The batch path, as `odoins align` used it.
fn batch(imu: &Path, odo: &Path, cols: &Columns, axes: ImuAxes) -> Result<Drive, IoError> {
    let i = read_imu(open(imu)?, &imu.display().to_string(), cols, axes)?;
    let o = read_odo(open(odo)?, &odo.display().to_string(), cols)?;
    synchronise(&i, &o)
}

fn bits(s: &ImuIncrement) -> [u64; 6] {
    let (g, a) = (&s.dtheta_b, &s.dv_b);
    [g.x(), g.y(), g.z(), a.x(), a.y(), a.z()].map(f64::to_bits)
}

/// Streams the drive (scan, then samples one by one) and checks every sample equals
/// the batch drive's bit for bit, and that the buffers stay at their documented bound.
/// Returns the layout's flags and the sample count.
fn assert_stream_equals_batch(
    imu: &Path,
    odo: &Path,
    cols: &Columns,
    axes: ImuAxes,
) -> (bool, bool, usize) {
    let want = batch(imu, odo, cols, axes).expect("batch reads the drive");
    let files = DriveFiles::new(imu, odo, cols.clone(), axes);
    let layout = files.scan().expect("scan");
    assert_eq!(layout.rate_hz.to_bits(), want.rate_hz.to_bits());
    assert_eq!(layout.t0_s.to_bits(), want.t0_s.to_bits());
    assert_eq!(layout.samples, want.imu.len());
    assert_eq!(layout.imu_resampled, want.imu_resampled);
    assert_eq!(layout.odo_resampled, want.odo_resampled);
    let mut n = 0usize;
    let mut samples = files.samples(&layout).expect("samples");
    while let Some(s) = samples.next() {
        let (inc, v) = s.expect("sample");
        assert_eq!(bits(&inc), bits(&want.imu[n]), "IMU sample {n}");
        assert_eq!(
            v.to_bits(),
            want.odo_speed_mps[n].to_bits(),
            "odometer sample {n}: {v} vs {}",
            want.odo_speed_mps[n]
        );
        assert!(samples.buffered_rows() <= 8, "{}", samples.buffered_rows());
        n += 1;
    }
    assert_eq!(n, want.imu.len(), "sample count");
    let whole = files.read_drive().expect("read_drive");
    assert_eq!(whole.imu.len(), want.imu.len());
    assert!(
        whole
            .imu
            .iter()
            .zip(&want.imu)
            .all(|(a, b)| bits(a) == bits(b))
    );
    (want.imu_resampled, want.odo_resampled, n)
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

/// The simulator's default 600 s drive, as `simulate` writes it: used unchanged
/// (no resampling) and equal to the simulated drive itself.
#[test]
fn default_simulation_streams_bit_for_bit() {
    let dir = scratch("default");
    let sim = simulated(&dir, usize::MAX);
    let (imu, odo) = (dir.join("imu.csv"), dir.join("odo.csv"));
    let cols = Columns::default();
    let flags = assert_stream_equals_batch(&imu, &odo, &cols, ImuAxes::RFU);
    assert_eq!(flags, (false, false, sim.imu.len()));
    let streamed = DriveFiles::new(&imu, &odo, cols, ImuAxes::RFU)
        .read_drive()
        .expect("read");
    assert_eq!(streamed, sim, "the files read back to the simulated drive");
    let _ = std::fs::remove_dir_all(dir);
}

/// Rates in forward-right-down axes and a cumulative distance at 83 Hz with jitter:
/// both resampled (trapezoid integral of the rates, interpolated distance).
#[test]
fn rates_imu_and_jittery_distance_odometer_stream_bit_for_bit() {
    let dir = scratch("rates");
    simulated(&dir, 3);
    let imu = rows_of(&dir.join("imu.csv"));
    let odo = rows_of(&dir.join("odo.csv"));
    let dt = 0.01;
    crate::support::write_frd_rates(&dir, &imu, dt);
    let mut s = String::from("time,cum_dist_m\n");
    let mut cum = 0.0;
    for (i, r) in odo.iter().enumerate().step_by(2) {
        cum += r[2] + odo.get(i + 1).map_or(0.0, |n| n[2]);
        let jitter = 0.0015 * (i as f64 * 1.3).sin();
        let _ = writeln!(s, "{:?},{cum:?}", r[0] + jitter);
    }
    std::fs::write(dir.join("odo_cum.csv"), s).expect("write");
    let cols = Columns {
        time: "time".into(),
        speed: "speed_mps".into(),
    };
    let axes = ImuAxes::parse("frd").expect("valid");
    let (ri, ro, n) = assert_stream_equals_batch(
        &dir.join("imu_frd.csv"),
        &dir.join("odo_cum.csv"),
        &cols,
        axes,
    );
    assert!(ri && ro && n > 1000, "{ri} {ro} {n}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Increments at the simulator's stamps, with the odometer's speed at 83 Hz (other
/// stamps, starting later and ending earlier than the IMU): the IMU is used unchanged,
/// only the first and last rows of the overlap; the odometer is resampled.
#[test]
fn odometer_at_other_stamps_streams_bit_for_bit() {
    let dir = scratch("other-stamps");
    simulated(&dir, 3);
    std::fs::write(
        dir.join("odo_83.csv"),
        odometer_at_83_hz(&dir).join("\n") + "\n",
    )
    .expect("write");
    let (ri, ro, n) = assert_stream_equals_batch(
        &dir.join("imu.csv"),
        &dir.join("odo_83.csv"),
        &Columns::default(),
        ImuAxes::RFU,
    );
    assert!(!ri && ro && n > 1000, "{ri} {ro} {n}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Distance increments (`dist_m` only) at 50 Hz, and a jittered IMU (increments over
/// uneven intervals, resampled through the cumulative integral).
#[test]
fn distance_increment_odometer_and_jittered_imu_stream_bit_for_bit() {
    let dir = scratch("dist");
    simulated(&dir, 3);
    let odo = rows_of(&dir.join("odo.csv"));
    let mut s = String::from("t_s,dist_m\n");
    for pair in odo.chunks_exact(2) {
        let _ = writeln!(s, "{:?},{:?}", pair[1][0], pair[0][2] + pair[1][2]);
    }
    std::fs::write(dir.join("odo_inc.csv"), s).expect("write");
    let (ri, ro, _) = assert_stream_equals_batch(
        &dir.join("imu.csv"),
        &dir.join("odo_inc.csv"),
        &Columns::default(),
        ImuAxes::RFU,
    );
    assert!(!ri && ro);
    // Jitter the IMU stamps (every 7th row 3 ms late: the increments then cover uneven
    // intervals), keeping the odometer at the original stamps.
    let imu = rows_of(&dir.join("imu.csv"));
    let mut s =
        String::from("t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps\n");
    for (k, r) in imu.iter().enumerate() {
        let t = r[0] + if k % 7 == 3 { 0.003 } else { 0.0 };
        let _ = write!(s, "{t:?}");
        for x in &r[1..] {
            let _ = write!(s, ",{x:?}");
        }
        s.push('\n');
    }
    std::fs::write(dir.join("imu_jitter.csv"), s).expect("write");
    let (ri, ro, _) = assert_stream_equals_batch(
        &dir.join("imu_jitter.csv"),
        &dir.join("odo.csv"),
        &Columns::default(),
        ImuAxes::RFU,
    );
    assert!(ri && ro);
    let _ = std::fs::remove_dir_all(dir);
}

/// Files the CSV reader reads but that are not plain one-row-per-line text (CRLF line
/// ends, quoted fields, blank lines, no final newline), and plain ones with a byte-order
/// mark, extra columns, literal quotes inside a field and a row longer than the 64 KiB
/// read buffer:
/// the later passes (split directly where the scan found a file plain) give the samples
/// of the batch readers bit for bit.
#[test]
fn unusual_but_valid_files_stream_bit_for_bit() {
    let dir = scratch("unusual");
    simulated(&dir, 2);
    let imu_text = std::fs::read_to_string(dir.join("imu.csv")).expect("read");
    let odo_text = std::fs::read_to_string(dir.join("odo.csv")).expect("read");
    let variants: Vec<(&str, String, String)> = vec![
        ("crlf", imu_text.replace('\n', "\r\n"), odo_text.clone()),
        ("bom", format!("\u{feff}{imu_text}"), odo_text.clone()),
        (
            "quoted",
            imu_text.replacen("\n0.5,", "\n\"0.5\",", 1),
            odo_text.replace("\n1.0,", "\n1.0 , "),
        ),
        (
            "blank-lines",
            imu_text.replacen("\n0.3,", "\n\n0.3,", 1),
            odo_text.trim_end().to_owned(),
        ),
        (
            "extra-columns",
            imu_text
                .lines()
                .enumerate()
                .map(|(k, l)| match k {
                    0 => format!("note,{l},more\n"),
                    7 => format!("{},{l},x\n", "y".repeat(100_000)),
                    _ => format!("say \"hi\",{l},{k}\n"),
                })
                .collect(),
            odo_text.clone(),
        ),
    ];
    for (name, imu, odo) in variants {
        let (i, o) = (
            dir.join(format!("{name}-imu.csv")),
            dir.join(format!("{name}-odo.csv")),
        );
        std::fs::write(&i, imu).expect("write");
        std::fs::write(&o, odo).expect("write");
        let (ri, ro, n) = assert_stream_equals_batch(&i, &o, &Columns::default(), ImuAxes::RFU);
        assert!(n > 1000, "{name}: {ri} {ro} {n}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A synthetic drive of `seconds` at 100 Hz with 1 ms timestamp jitter (every interval
/// a distinct value, so the median takes its narrowing passes), constant rate and
/// specific force, and a speed odometer at 83 Hz. Returns the paths and the IMU's
/// timestamps.
fn synthetic(dir: &Path, seconds: usize) -> (PathBuf, PathBuf, Vec<f64>) {
    let (w, f, v) = (0.01, 0.2, 10.0);
    let mut s = String::with_capacity(seconds * 100 * 80);
    s.push_str("t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps\n");
    let mut prev = 0.0;
    let mut stamps = Vec::with_capacity(seconds * 100);
    for k in 1..=seconds * 100 {
        let t = k as f64 * 0.01 + 0.001 * ((k as f64) * 0.7).sin();
        let h = t - prev;
        prev = t;
        stamps.push(t);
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
    (imu, odo, stamps)
}

/// A 6000 s drive (600 000 IMU rows, 498 000 odometer rows, ten times the default)
/// streams with at most 8 rows held, and its samples are right: the resampled
/// increments are the constant rate times dt, the speeds the constant speed.
#[test]
fn a_long_drive_streams_with_bounded_buffers() {
    let dir = scratch("long");
    let seconds = 6000;
    let (imu, odo, stamps) = synthetic(&dir, seconds);
    let files = DriveFiles::new(&imu, &odo, Columns::default(), ImuAxes::RFU);
    let layout = files.scan().expect("scan");
    assert!(layout.imu_resampled && layout.odo_resampled);
    // Every interval is a distinct value: the median took its narrowing passes and is
    // still the sorted median (the rate is 1.2e-6 off 100 Hz, so it is not snapped).
    let mut d: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    let m = d.len();
    let median = if m % 2 == 1 {
        d[m / 2]
    } else {
        0.5 * (d[m / 2 - 1] + d[m / 2])
    };
    assert_eq!(
        layout.dt_s.to_bits(),
        median.to_bits(),
        "{} vs {median}",
        layout.dt_s
    );
    assert!((layout.rate_hz - 100.0).abs() < 1e-3, "{}", layout.rate_hz);
    let dt = layout.dt_s;
    assert!(layout.samples + 2 >= seconds * 100 && layout.samples <= seconds * 100);
    let mut samples = files.samples(&layout).expect("samples");
    let (mut n, mut max_buffered) = (0usize, 0usize);
    let mut worst = 0.0f64;
    while let Some(s) = samples.next() {
        let (inc, v) = s.expect("sample");
        max_buffered = max_buffered.max(samples.buffered_rows());
        // Away from the ends, every grid interval lies inside the data.
        if n > 0 && n + 1 < layout.samples {
            worst = worst
                .max((inc.dtheta_b.z() - 0.01 * dt).abs() / 1e-4)
                .max((inc.dv_b.y() - 0.2 * dt).abs() / 2e-3)
                .max((inc.dv_b.z() - 9.8 * dt).abs() / 0.098)
                .max((v - 10.0).abs() / 10.0);
        }
        n += 1;
    }
    assert_eq!(n, layout.samples);
    assert!(max_buffered <= 8, "buffered {max_buffered} rows");
    assert!(worst < 1e-9, "relative error {worst}");
    let _ = std::fs::remove_dir_all(dir);
}

/// A bad-input case: IMU rows, odometer rows, IMU header, what the message must name.
type Case<'a> = (Vec<String>, Vec<String>, String, Vec<&'a str>);

/// The streaming reader's errors are the batch readers' errors, message for message, on
/// the bad inputs the command line is tested with and on seeded random corruptions.
#[test]
fn streaming_errors_equal_batch_errors() {
    let dir = scratch("errors");
    let imu_header = "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,dv_x_mps,dv_y_mps,dv_z_mps";
    let odo_header = "t_s,speed_mps,dist_m";
    let imu_rows: Vec<String> = (1..=100)
        .map(|k| format!("{:?},0.0,0.0,0.0,0.0,0.0,0.098", k as f64 / 100.0))
        .collect();
    let odo_rows: Vec<String> = (1..=100)
        .map(|k| format!("{:?},0.0,0.0", k as f64 / 100.0))
        .collect();
    let write = |name: &str, header: &str, rows: &[String]| {
        crate::support::write_csv(&dir, name, header, rows)
    };
    let compare = |imu: &[String], odo: &[String], imu_h: &str, odo_h: &str, needles: &[&str]| {
        let (i, o) = (write("imu.csv", imu_h, imu), write("odo.csv", odo_h, odo));
        let cols = Columns::default();
        let b = batch(&i, &o, &cols, ImuAxes::RFU).map(|_| ());
        let s = DriveFiles::new(&i, &o, cols, ImuAxes::RFU)
            .scan()
            .map(|_| ());
        let (b, s) = (b.map_err(|e| e.to_string()), s.map_err(|e| e.to_string()));
        assert_eq!(s, b, "streaming vs batch");
        if let Err(msg) = &s {
            for n in needles {
                assert!(msg.contains(n), "{msg:?} lacks {n:?}");
            }
        }
        s
    };
    let edit = |rows: &[String], i: usize, r: &str| {
        let mut v = rows.to_vec();
        v[i] = r.to_owned();
        v
    };
    // Named cases, each an error naming file, line and field.
    let cases: Vec<Case> = vec![
        (
            edit(&imu_rows, 3, "0.04,abc,0.0,0.0,0.0,0.0,0.098"),
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "line 5", "field `dtheta_x_rad`", "\"abc\""],
        ),
        (
            edit(&imu_rows, 9, "0.1,0.0,0.0,0.0,0.0,NaN,0.098"),
            odo_rows.clone(),
            imu_header.into(),
            vec!["line 11", "field `dv_y_mps`", "not finite"],
        ),
        (
            edit(&imu_rows, 6, "0.07,0.0,0.0"),
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "line 8", "malformed CSV"],
        ),
        (
            {
                let mut v = imu_rows.clone();
                v.swap(20, 21);
                v
            },
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "line 23", "field `t_s`", "not after"],
        ),
        (
            {
                let mut v = imu_rows.clone();
                v.drain(40..60);
                v
            },
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "line 42", "gap of"],
        ),
        (
            edit(&imu_rows, 12, "0.13,0.0,0.0,0.5,0.0,0.0,0.098"),
            odo_rows.clone(),
            imu_header.into(),
            vec!["line 14", "angular rate", "deg/s given as rad/s"],
        ),
        (
            edit(&imu_rows, 0, "0.01,0.0,0.0,0.0,0.0,0.0,9.8"),
            odo_rows.clone(),
            imu_header.into(),
            vec!["line 2", "specific force"],
        ),
        (
            imu_rows.clone(),
            edit(&odo_rows, 50, "0.51,120.0,0.0"),
            imu_header.into(),
            vec!["odo.csv", "line 52", "speed", "km/h"],
        ),
        (
            imu_rows.clone(),
            edit(&odo_rows, 30, &odo_rows[29]),
            imu_header.into(),
            vec!["odo.csv", "line 32", "not after"],
        ),
        (
            imu_rows.clone(),
            odo_rows
                .iter()
                .enumerate()
                .map(|(k, _)| format!("{:?},0.0,0.0", 50.0 + (k + 1) as f64 / 100.0))
                .collect(),
            imu_header.into(),
            vec!["imu.csv", "odo.csv", "do not overlap"],
        ),
        (
            imu_rows.clone(),
            odo_rows.clone(),
            imu_header.replace("dv_y_mps", "dv_Y_mps"),
            vec!["imu.csv", "line 1", "missing column `dv_y_mps`"],
        ),
        (
            Vec::new(),
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "no data rows"],
        ),
        (
            Vec::new(),
            odo_rows.clone(),
            String::new(),
            vec!["imu.csv", "empty"],
        ),
        (
            imu_rows[..1].to_vec(),
            odo_rows.clone(),
            imu_header.into(),
            vec!["imu.csv", "at least 2 data rows"],
        ),
        // Both files bad: the IMU's error, although the odometer's comes first in the file.
        (
            edit(&imu_rows, 80, "0.81,x,0.0,0.0,0.0,0.0,0.098"),
            edit(&odo_rows, 2, "0.03,y,0.0"),
            imu_header.into(),
            vec!["imu.csv", "line 82"],
        ),
        // A later parse error outranks an earlier non-increasing time (all rows parse first).
        (
            {
                let mut v = edit(&imu_rows, 70, "0.71,0.0,0.0,0.0,0.0,inf,0.098");
                v.swap(10, 11);
                v
            },
            odo_rows.clone(),
            imu_header.into(),
            vec!["line 72", "not finite"],
        ),
    ];
    for (imu, odo, header, needles) in &cases {
        let r = compare(imu, odo, header, odo_header, needles);
        assert!(r.is_err(), "{needles:?}: expected an error");
    }
    // A missing file.
    let o = write("odo.csv", odo_header, &odo_rows);
    let missing = dir.join("nope.csv");
    let e = DriveFiles::new(&missing, &o, Columns::default(), ImuAxes::RFU)
        .scan()
        .expect_err("missing file");
    assert!(e.to_string().contains("nope.csv"), "{e}");

    // Seeded random corruptions: identical outcome, error or not.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let junk = [
        "", "x", "nan", "-inf", "1e400", "-", "1,2", "\"", "1.0.0", "९", " 7 ",
    ];
    for _ in 0..300 {
        let (mut imu, mut odo) = (imu_rows.clone(), odo_rows.clone());
        for _ in 0..rng.random_range(1..3) {
            let rows = if rng.random_bool(0.5) {
                &mut imu
            } else {
                &mut odo
            };
            crate::support::corrupt_rows(rows, &mut rng, &junk);
            if rows.is_empty() {
                break;
            }
        }
        let _ = compare(&imu, &odo, imu_header, odo_header, &[]);
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A file rewritten between the scan and the samples gives an error, not a panic.
#[test]
fn a_file_changed_after_the_scan_is_an_error() {
    let dir = scratch("changed");
    simulated(&dir, 2);
    let (imu, odo) = (dir.join("imu.csv"), dir.join("odo.csv"));
    let files = DriveFiles::new(&imu, &odo, Columns::default(), ImuAxes::RFU);
    let layout = files.scan().expect("scan");
    let text = std::fs::read_to_string(&imu).expect("read");
    let half: String = text
        .lines()
        .take(layout.samples / 2)
        .map(|l| format!("{l}\n"))
        .collect();
    // Behind the size-and-time check, the pass itself sees the rows run out.
    rewrite_keeping_stamp(&imu, &half);
    let errors: Vec<IoError> = files
        .samples(&layout)
        .expect("size and time unchanged")
        .filter_map(Result::err)
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].to_string().contains("imu.csv") && errors[0].to_string().contains("changed"));
    // An ordinary edit is refused before the pass starts.
    std::fs::write(&imu, &text).expect("write");
    let e = files.samples(&layout).expect_err("edited since the scan");
    assert!(
        e.to_string().contains("imu.csv") && e.to_string().contains("changed"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Rewrites `path` with `content` (ending in a newline) padded to the old length by
/// spaces at the end of its last line (a number field may carry them), and gives it
/// back its old modification time: a change the reader's size-and-time check cannot
/// see, so only the pass itself can catch it.
fn rewrite_keeping_stamp(path: &Path, content: &str) {
    let meta = std::fs::metadata(path).expect("metadata");
    let old_len = meta.len() as usize;
    assert!(
        content.len() <= old_len,
        "the new content must not be longer"
    );
    let body = content.strip_suffix('\n').expect("ends in a newline");
    let padded = format!("{body}{}\n", " ".repeat(old_len - content.len()));
    std::fs::write(path, padded).expect("write");
    let f = std::fs::File::options()
        .write(true)
        .open(path)
        .expect("open");
    f.set_modified(meta.modified().expect("mtime"))
        .expect("set mtime");
}

/// The default simulation's odometer resampled to 83 Hz (so the reader resamples it
/// back onto the IMU grid), as file lines with the header first.
fn odometer_at_83_hz(dir: &std::path::Path) -> Vec<String> {
    let odo = rows_of(&dir.join("odo.csv"));
    let end = odo.last().expect("rows")[0];
    let mut lines = vec![String::from("t_s,speed_mps")];
    let mut j = 0usize;
    for i in 40.. {
        let t = f64::from(i) / 83.0;
        if t > end - 0.7 {
            break;
        }
        while odo[j + 1][0] < t {
            j += 1;
        }
        let (a, b) = (&odo[j], &odo[j + 1]);
        let v = a[1] + (t - a[0]) / (b[0] - a[0]) * (b[1] - a[1]);
        lines.push(format!("{t:?},{v:?}"));
    }
    lines
}

/// A resampled file cut short after the scan: the pass that runs out of its rows
/// says the file changed instead of holding its last value (found in review: the
/// cursor clamped, and half the drive read as standing still).
#[test]
fn a_resampled_file_cut_after_the_scan_is_an_error() {
    let dir = scratch("changed-resampled");
    simulated(&dir, 3);
    let lines = odometer_at_83_hz(&dir);
    let p = dir.join("odo_83.csv");
    std::fs::write(&p, lines.join("\n") + "\n").expect("write");
    let files = DriveFiles::new(dir.join("imu.csv"), &p, Columns::default(), ImuAxes::RFU);
    let layout = files.scan().expect("scan");
    assert!(layout.odo_resampled);
    rewrite_keeping_stamp(&p, &(lines[..lines.len() / 2].join("\n") + "\n"));
    let all: Vec<_> = files
        .samples(&layout)
        .expect("size and time unchanged")
        .collect();
    let errors: Vec<&IoError> = all.iter().filter_map(|r| r.as_ref().err()).collect();
    assert_eq!(errors.len(), 1, "{} samples, errors {errors:?}", all.len());
    assert!(
        errors[0].to_string().contains("odo_83.csv"),
        "{}",
        errors[0]
    );
    assert!(all.len() < layout.samples, "the pass stops at the error");
    let _ = std::fs::remove_dir_all(dir);
}

/// A timestamp duplicated after the scan (same row count) is caught by the pass that
/// reads it, and the whole streamed pipeline fails with an input error.
#[test]
fn a_stamp_duplicated_after_the_scan_fails_the_pipeline() {
    use odoins::pipeline::{self, History, PipelineError, Settings, Start, StreamedDrive};
    let dir = scratch("changed-stamp");
    simulated(&dir, 3);
    let mut lines = odometer_at_83_hz(&dir);
    let p = dir.join("odo_83.csv");
    std::fs::write(&p, lines.join("\n") + "\n").expect("write");
    let files = DriveFiles::new(dir.join("imu.csv"), &p, Columns::default(), ImuAxes::RFU);
    let drive = StreamedDrive::open(files).expect("scan");
    // A row near the middle whose time has as many characters as the one before.
    let time = |l: &str| l.split(',').next().expect("time").to_owned();
    let k = (lines.len() / 2..lines.len())
        .find(|&k| time(&lines[k]).len() == time(&lines[k - 1]).len())
        .expect("such a row");
    let value = lines[k].split(',').nth(1).expect("speed").to_owned();
    lines[k] = format!("{},{value}", time(&lines[k - 1]));
    rewrite_keeping_stamp(&p, &(lines.join("\n") + "\n"));
    let settings = Settings::from_sensors(&Default::default());
    let r = pipeline::process(
        &drive,
        &settings,
        Start::SelfContained,
        History::Drop,
        "align",
        "test",
    );
    match r {
        Err(PipelineError::Input(e)) => assert!(e.to_string().contains("odo_83.csv"), "{e}"),
        other => panic!("expected an input error, got {:?}", other.map(|_| ())),
    }
    let _ = std::fs::remove_dir_all(dir);
}
