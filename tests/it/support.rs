//! Helpers shared by the test modules.

use std::path::PathBuf;

use rand::Rng;

/// A fresh scratch directory `odoins-it-<module>-<pid>-<name>` in the system's
/// temp directory, emptied first (an earlier failed run leaves its files), so
/// tests running in parallel never share one.
pub fn scratch(module: &str, name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("odoins-it-{module}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

/// `odoins ARGS…` run in-process ([`odoins::cli::run`]): the exit code, stdout
/// and stderr, which must be UTF-8.
pub fn odoins(args: &[&str]) -> (u8, String, String) {
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let argv: Vec<&str> = std::iter::once("odoins")
        .chain(args.iter().copied())
        .collect();
    let code = odoins::cli::run(argv, &mut out, &mut err);
    (
        code,
        String::from_utf8(out).expect("utf-8"),
        String::from_utf8(err).expect("utf-8"),
    )
}

/// One random corruption of the data rows of a CSV file: a field replaced by one of
/// `junk`, a row dropped, duplicated or swapped with another, or the file cut in the
/// middle of a row. `rows` must not be empty.
pub fn corrupt_rows(rows: &mut Vec<String>, rng: &mut impl Rng, junk: &[&str]) {
    let i = rng.random_range(0..rows.len());
    match rng.random_range(0..5) {
        0 => {
            let mut fields: Vec<String> = rows[i].split(',').map(str::to_owned).collect();
            let f = rng.random_range(0..fields.len());
            fields[f] = junk[rng.random_range(0..junk.len())].to_owned();
            rows[i] = fields.join(",");
        }
        1 => {
            rows.remove(i);
        }
        2 => {
            let r = rows[i].clone();
            rows.insert(i, r);
        }
        3 => {
            let j = rng.random_range(0..rows.len());
            rows.swap(i, j);
        }
        _ => {
            rows.truncate(i + 1);
            let cut = rng.random_range(0..rows[i].len());
            rows[i].truncate(cut);
        }
    }
}

/// Writes `header` (if not empty) and `rows` as lines of `dir/name`; returns the path.
pub fn write_csv(
    dir: &std::path::Path,
    name: &str,
    header: &str,
    rows: &[String],
) -> std::path::PathBuf {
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
    p
}

/// `dir/imu_frd.csv`: the increments of `imu.csv` rows `[t, Δθ_xyz, Δv_xyz]` (RFU, at
/// interval `dt`) as rates in forward-right-down axes, each stamped at the middle of
/// its interval, with the time column named `time`.
pub fn write_frd_rates(dir: &std::path::Path, imu: &[Vec<f64>], dt: f64) {
    let mut s = String::from(
        "time,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2\n",
    );
    for r in imu {
        let (w, f) = (
            [r[1] / dt, r[2] / dt, r[3] / dt],
            [r[4] / dt, r[5] / dt, r[6] / dt],
        );
        // RFU → FRD: x_frd = forward, y_frd = right, z_frd = down.
        s += &format!(
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
            r[0] - 0.5 * dt,
            w[1],
            w[0],
            -w[2],
            f[1],
            f[0],
            -f[2]
        );
    }
    std::fs::write(dir.join("imu_frd.csv"), s).expect("write");
}
