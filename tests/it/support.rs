//! Helpers shared by the test modules.

use rand::Rng;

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
