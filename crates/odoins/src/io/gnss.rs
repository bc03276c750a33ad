//! The GNSS file of `align --gnss`: one fix per row, on the IMU's time column.
//!
//! Columns (by name, any order, others ignored): the time column
//! ([`Columns::time`], `--time-column`, in [`Units::time`]), `lat_deg`,
//! `lon_deg`, `alt_m` or `height_m` (ellipsoidal or MSL height, m), and where
//! present `speed_mps` (speed over ground) and `bearing_deg` (course over
//! ground, degrees clockwise from north), which must come together, and
//! `speed_sigma_mps`, `bearing_sigma_deg` (per-row 1σ; else the sensors
//! file's `[gnss]`). comma2k19's `gnss_ublox_fix.csv` reads as it is.
//! Each bad row is a named error (file, line, field), as in the other readers.

use super::scan::open;
use super::text::Lines;
use super::*;

/// One GNSS row, in SI (angles in radians), time on the files' time base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssRow {
    /// Time (s, the files' time base, as the IMU's).
    pub t_s: f64,
    /// Latitude (rad).
    pub lat_rad: f64,
    /// Longitude (rad).
    pub lon_rad: f64,
    /// Height (m).
    pub height_m: f64,
    /// Speed over ground (m/s) and course over ground (rad, clockwise from north).
    pub speed_course: Option<(f64, f64)>,
    /// Per-row 1σ of speed (m/s) and course (rad), where the file has them.
    pub sigma_speed_course: (Option<f64>, Option<f64>),
}

/// Reads a GNSS file (`-`: standard input) with the time column and unit and
/// the delimiter of `opts`.
pub fn read_gnss(path: &str, opts: &ReadOptions) -> Result<Vec<GnssRow>, IoError> {
    let mut lines = Lines::new(open(path)?, path, opts.delimiter);
    if !lines.next_line()? {
        return Err(IoError::Empty {
            path: path.to_owned(),
        });
    }
    let header = lines.names()?;
    let expected = format!(
        "`{}`, lat_deg, lon_deg, alt_m or height_m; optional speed_mps with bearing_deg, \
         speed_sigma_mps, bearing_sigma_deg",
        opts.columns.time
    );
    let missing = |column: &str| IoError::MissingColumn {
        path: path.to_owned(),
        column: column.to_owned(),
        expected: expected.clone(),
        found: text::shorten(&header.join(",")),
    };
    let col = |name: &str| -> Result<Option<usize>, IoError> {
        let mut hits = header.iter().enumerate().filter(|(_, h)| *h == name);
        match (hits.next(), hits.next()) {
            (Some((i, _)), None) => Ok(Some(i)),
            (Some(_), Some(_)) => Err(IoError::DuplicateColumn {
                path: path.to_owned(),
                column: name.to_owned(),
            }),
            _ => Ok(None),
        }
    };
    let need = |name: &str| col(name)?.ok_or_else(|| missing(name));
    let time_name = opts.columns.time.clone();
    let t_i = need(&time_name)?;
    let lat_i = need("lat_deg")?;
    let lon_i = need("lon_deg")?;
    let (h_i, h_name) = match (col("alt_m")?, col("height_m")?) {
        (Some(i), None) => (i, "alt_m"),
        (None, Some(i)) => (i, "height_m"),
        (Some(_), Some(_)) => {
            return Err(IoError::DuplicateColumn {
                path: path.to_owned(),
                column: "alt_m/height_m (give one height)".to_owned(),
            });
        }
        (None, None) => return Err(missing("alt_m")),
    };
    let speed_i = col("speed_mps")?;
    let course_i = col("bearing_deg")?;
    let speed_course = match (speed_i, course_i) {
        (Some(s), Some(c)) => Some((s, c)),
        (None, None) => None,
        (Some(_), None) => return Err(missing("bearing_deg")),
        (None, Some(_)) => return Err(missing("speed_mps")),
    };
    let sig_s_i = col("speed_sigma_mps")?;
    let sig_c_i = col("bearing_sigma_deg")?;
    let width = header.len();
    let mut rows: Vec<GnssRow> = Vec::new();
    let range = |line: u64, field: &str, value: f64, limit: f64, quantity, unit, hint| {
        let b = Bound {
            quantity,
            limit,
            unit,
            hint,
        };
        b.error(path, line, field, value)
    };
    while lines.next_line()? {
        lines.expect_fields(width)?;
        let line = lines.line();
        if rows.len() >= MAX_ROWS {
            return Err(IoError::TooLarge {
                path: path.to_owned(),
                what: "the number of data rows".to_owned(),
                limit: format!("{MAX_ROWS} rows"),
            });
        }
        let t = lines.number(t_i, &time_name)? * opts.units.time;
        // (`number` returns finite values, so `<=` is the whole test.)
        if let Some(prev) = rows.last()
            && t <= prev.t_s
        {
            return Err(IoError::NonMonotonicTime {
                path: path.to_owned(),
                line,
                field: time_name.clone(),
                prev_s: prev.t_s,
                next_s: t,
            });
        }
        let lat = lines.number(lat_i, "lat_deg")?;
        if lat.abs() >= MAX_ABS_LAT_DEG {
            return Err(range(
                line,
                "lat_deg",
                lat.abs(),
                MAX_ABS_LAT_DEG,
                "|latitude|",
                "deg",
                "the navigation frame is singular at the poles; or a swapped column",
            ));
        }
        let lon = lines.number(lon_i, "lon_deg")?;
        if lon.abs() > 180.0 {
            return Err(range(
                line,
                "lon_deg",
                lon.abs(),
                180.0,
                "|longitude|",
                "deg",
                "radians or a swapped column?",
            ));
        }
        let h = lines.number(h_i, h_name)?;
        if !(HEIGHT_RANGE_M.0..=HEIGHT_RANGE_M.1).contains(&h) {
            return Err(range(
                line,
                h_name,
                h,
                if h < 0.0 {
                    HEIGHT_RANGE_M.0
                } else {
                    HEIGHT_RANGE_M.1
                },
                "height",
                "m",
                "a height in feet or millimetres?",
            ));
        }
        let sc = match speed_course {
            Some((si, ci)) => {
                let s = lines.number(si, "speed_mps")?;
                if !(0.0..=MAX_SPEED_MPS).contains(&s) {
                    return Err(range(
                        line,
                        "speed_mps",
                        s,
                        MAX_SPEED_MPS,
                        "speed over ground (>= 0)",
                        "m/s",
                        "km/h or knots instead of m/s?",
                    ));
                }
                let c = lines.number(ci, "bearing_deg")?;
                if c.abs() > 720.0 {
                    return Err(range(
                        line,
                        "bearing_deg",
                        c.abs(),
                        720.0,
                        "|course over ground|",
                        "deg",
                        "not an angle in degrees",
                    ));
                }
                Some((s, c.to_radians()))
            }
            None => None,
        };
        let sigma = |i: Option<usize>, name: &str, scale: f64| -> Result<Option<f64>, IoError> {
            match i {
                None => Ok(None),
                Some(i) => {
                    let v = lines.number(i, name)?;
                    if !(v > 0.0 && v < 1e6) {
                        return Err(range(
                            line,
                            name,
                            v,
                            1e6,
                            "1σ (> 0)",
                            "",
                            "a σ must be positive",
                        ));
                    }
                    Ok(Some(v * scale))
                }
            }
        };
        let sig_s = sigma(sig_s_i, "speed_sigma_mps", 1.0)?;
        let sig_c = sigma(sig_c_i, "bearing_sigma_deg", 1f64.to_radians())?;
        rows.push(GnssRow {
            t_s: t,
            lat_rad: lat.to_radians(),
            lon_rad: lon.to_radians(),
            height_m: h,
            speed_course: sc,
            sigma_speed_course: (sig_s, sig_c),
        });
    }
    if rows.is_empty() {
        return Err(IoError::NoRows {
            path: path.to_owned(),
        });
    }
    Ok(rows)
}

/// Least distance (m) the reported speeds must add up to over a run of fixes
/// with one position before the run counts as a frozen output: far above any
/// receiver's position resolution (comma2k19's 1e-7° is 1.1 cm), so a receiver
/// that holds its position at a standstill (static hold, speed ≈ 0) is never
/// taken for a frozen one.
pub const STALE_MIN_DISTANCE_M: f64 = 1.0;

/// A run of fixes repeating one horizontal position while their own speeds
/// say the receiver moved: a receiver that kept sending its last solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaleRun {
    /// Index of the first repeat (the fix before it is the last fresh one).
    pub first: usize,
    /// Index one past the last repeat.
    pub end: usize,
    /// Time of the first and the last repeat (s, the files' time base).
    pub t_s: (f64, f64),
    /// Distance the fresh fix's and the repeats' speeds add up to over the run (m).
    pub distance_m: f64,
}

/// The frozen-output runs of `rows` (see [`StaleRun`]): fixes whose latitude
/// and longitude are bit-for-bit the ones before while the speeds over ground the fixes report add
/// up to at least [`STALE_MIN_DISTANCE_M`]. A frozen output is not an outlier
/// the χ² gate can be left to remove: its first repeats agree with the filter
/// and pass, and on comma2k19 they moved k by 6σ (`tests/it/gnss_faults.rs`).
/// Files without speed over ground give no runs (a standstill there looks the
/// same); their frozen stretches are left to the gate and the health check.
pub fn stale_runs(rows: &[GnssRow]) -> Vec<StaleRun> {
    // Latitude and longitude only: a receiver may keep filtering its height
    // while the horizontal solution is frozen, and a horizontal position
    // repeated to the last bit while the speed says moving is stale either way.
    let same = |a: &GnssRow, b: &GnssRow| {
        a.lat_rad.to_bits() == b.lat_rad.to_bits() && a.lon_rad.to_bits() == b.lon_rad.to_bits()
    };
    let mut out = Vec::new();
    let mut i = 1;
    while i < rows.len() {
        if !same(&rows[i - 1], &rows[i]) {
            i += 1;
            continue;
        }
        let first = i;
        while i < rows.len() && same(&rows[first - 1], &rows[i]) {
            i += 1;
        }
        // Trapezoid of the reported speeds from the last fresh fix to the last repeat.
        let distance_m: Option<f64> = (first..i)
            .map(|j| {
                let (a, b) = (&rows[j - 1], &rows[j]);
                Some(0.5 * (a.speed_course?.0 + b.speed_course?.0) * (b.t_s - a.t_s))
            })
            .sum();
        if let Some(d) = distance_m
            && d >= STALE_MIN_DISTANCE_M
        {
            out.push(StaleRun {
                first,
                end: i,
                t_s: (rows[first].t_s, rows[i - 1].t_s),
                distance_m: d,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64, lat_deg: f64, speed_mps: Option<f64>) -> GnssRow {
        GnssRow {
            t_s,
            lat_rad: lat_deg.to_radians(),
            lon_rad: 0.5,
            height_m: 10.0,
            speed_course: speed_mps.map(|v| (v, 0.0)),
            sigma_speed_course: (None, None),
        }
    }

    /// A frozen output while moving is a run; the same repeats at a standstill,
    /// or without a speed column, or a short repeat at walking pace, are not.
    #[test]
    fn a_position_repeated_while_the_speed_says_moving_is_a_stale_run() {
        // 10 Hz at 8 m/s; rows 5..25 repeat row 4's position.
        let moving: Vec<GnssRow> = (0..40)
            .map(|k| {
                let lat = 37.0
                    + 8.0 * (k.min(4).max(k * usize::from(!(5..25).contains(&k)))) as f64 * 0.1
                        / 111_320.0;
                row(k as f64 * 0.1, lat, Some(8.0))
            })
            .collect();
        let runs = stale_runs(&moving);
        assert_eq!(runs.len(), 1, "{runs:?}");
        assert_eq!((runs[0].first, runs[0].end), (5, 25));
        assert!((runs[0].distance_m - 16.0).abs() < 1e-9, "{runs:?}");
        assert!((runs[0].t_s.0 - 0.5).abs() < 1e-12 && (runs[0].t_s.1 - 2.4).abs() < 1e-12);
        // Static hold: one position, speed 0.
        let parked: Vec<GnssRow> = (0..40)
            .map(|k| row(k as f64 * 0.1, 37.0, Some(0.0)))
            .collect();
        assert!(stale_runs(&parked).is_empty());
        // Without speed over ground nothing can be told.
        let positions: Vec<GnssRow> = moving
            .iter()
            .map(|r| GnssRow {
                speed_course: None,
                ..*r
            })
            .collect();
        assert!(stale_runs(&positions).is_empty());
        // Two repeats at 1 m/s: 0.2 m, within a slow receiver's rounding.
        let slow: Vec<GnssRow> = (0..10)
            .map(|k| {
                row(
                    k as f64 * 0.1,
                    37.0 + (k.min(3).max(k * usize::from(k > 5))) as f64 * 1e-6,
                    Some(1.0),
                )
            })
            .collect();
        assert!(stale_runs(&slow).is_empty(), "{:?}", stale_runs(&slow));
    }

    fn read(text: &str) -> Result<Vec<GnssRow>, IoError> {
        let dir = std::env::temp_dir().join(format!("odoins-gnss-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("tmp");
        let p = dir.join(format!("g{}.csv", text.len()));
        std::fs::write(&p, text).expect("write");
        let o = ReadOptions {
            columns: Columns {
                time: "t_boot_s".to_owned(),
                ..Columns::default()
            },
            ..ReadOptions::default()
        };
        let r = read_gnss(p.to_str().expect("utf-8"), &o);
        let _ = std::fs::remove_file(&p);
        r
    }

    #[test]
    fn a_ublox_file_reads_and_bad_rows_are_named() {
        let head = "t_boot_s,lat_deg,lon_deg,speed_mps,utc_s,alt_m,bearing_deg\n";
        let ok = read(&format!(
            "{head}1.0,37.7,-122.4,8.0,0,33.3,2.0\n1.1,37.7,-122.4,8.1,0,33.3,2.1\n"
        ))
        .expect("reads");
        assert_eq!(ok.len(), 2);
        let (s, c) = ok[1].speed_course.expect("speed and course");
        assert!((s - 8.1).abs() < 1e-12 && (c - 2.1f64.to_radians()).abs() < 1e-12);
        for (row, field) in [
            ("1.1,97.7,-122.4,8.1,0,33.3,2.1", "lat_deg"),
            ("1.1,37.7,-122.4,-8.1,0,33.3,2.1", "speed_mps"),
            ("1.1,37.7,-122.4,8.1,0,33.3,x", "bearing_deg"),
            ("0.9,37.7,-122.4,8.1,0,33.3,2.1", "t_boot_s"),
        ] {
            let e = read(&format!("{head}1.0,37.7,-122.4,8.0,0,33.3,2.0\n{row}\n"))
                .expect_err(field)
                .to_string();
            assert!(e.contains("line 3") && e.contains(field), "{e}");
        }
        let e = read("t_boot_s,lat_deg,lon_deg\n1,2,3\n").expect_err("no height");
        assert!(e.to_string().contains("alt_m"), "{e}");
    }
}
