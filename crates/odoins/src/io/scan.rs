//! One read of each file: parse and validate every row into a raw record store,
//! find the nominal interval (exact median of the nanosecond intervals by counting),
//! then lay the drive onto the IMU grid and write its samples (the module doc of
//! [`super`] states the rules).

use std::collections::BTreeMap;
use std::io::Read;

use super::store::RecordStore;
use super::text::{Lines, shorten};
use super::{
    Bound, Delimiter, GAP_FACTOR, ImuAxes, ImuFormat, ImuKind, InputEvent, InputEventKind, IoError,
    MAX_RATE_RADPS, MAX_ROWS, MAX_SPECIFIC_FORCE_MPS2, MAX_SPEED_MPS, OdoKind, ReadOptions,
};

/// A raw row: time (s), source line, up to six values.
pub(super) type Raw = [f64; 8];

const INC_COLS: [&str; 6] = [
    "dtheta_x_rad",
    "dtheta_y_rad",
    "dtheta_z_rad",
    "dv_x_mps",
    "dv_y_mps",
    "dv_z_mps",
];
const RATE_COLS: [&str; 6] = [
    "gyro_x_radps",
    "gyro_y_radps",
    "gyro_z_radps",
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
];

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Imu(ImuKind),
    Odo(OdoKind),
}

/// Feeds every interval (ns) of a log to the callback again.
type Intervals<'a> = dyn Fn(&mut dyn FnMut(i64)) -> Result<(), IoError> + 'a;

/// Interval counts in nanoseconds, merged into coarser bins (powers of two) when
/// they take more than [`Histogram::CAP`] distinct values, so memory stays bounded.
struct Histogram {
    bins: BTreeMap<i64, u64>,
    quantum_ns: i64,
    count: u64,
    /// The latest bin and how many pushes it has had since it was last added to
    /// `bins`: a steady log repeats one interval, so most pushes touch no map.
    run: Option<(i64, u64)>,
}

impl Histogram {
    const CAP: usize = 4096;

    fn new() -> Self {
        Self {
            bins: BTreeMap::new(),
            quantum_ns: 1,
            count: 0,
            run: None,
        }
    }

    fn push(&mut self, d_ns: i64) {
        self.count += 1;
        if let Some((k, n)) = &mut self.run
            && *k == d_ns.div_euclid(self.quantum_ns)
        {
            *n += 1;
            return;
        }
        self.flush();
        self.run = Some((d_ns.div_euclid(self.quantum_ns), 1));
    }

    /// Adds the pending run to the bins, coarsening them while they are too many.
    fn flush(&mut self) {
        let Some((k, n)) = self.run.take() else {
            return;
        };
        *self.bins.entry(k).or_insert(0) += n;
        while self.bins.len() > Self::CAP {
            self.quantum_ns *= 2;
            let old = std::mem::take(&mut self.bins);
            for (k, c) in old {
                *self.bins.entry(k.div_euclid(2)).or_insert(0) += c;
            }
        }
    }

    /// The interval of rank `rank` (0-based, ascending): from the bins when each holds
    /// one value, else by counting the values inside the bin that holds it, in one
    /// more pass over the rows (`intervals` feeds every interval again).
    fn rank(&self, rank: u64, intervals: &Intervals<'_>) -> Result<i64, IoError> {
        let mut seen = 0;
        for (&k, &c) in &self.bins {
            if seen + c > rank {
                if self.quantum_ns == 1 {
                    return Ok(k);
                }
                let (lo, hi) = (k * self.quantum_ns, (k + 1) * self.quantum_ns);
                let mut inside = BTreeMap::new();
                intervals(&mut |d| {
                    if (lo..hi).contains(&d) {
                        *inside.entry(d).or_insert(0u64) += 1;
                    }
                })?;
                for (&v, &n) in &inside {
                    seen += n;
                    if seen > rank {
                        return Ok(v);
                    }
                }
                break;
            }
            seen += c;
        }
        Err(IoError::Internal(
            "the median's rank lies inside the counts",
        ))
    }

    /// The exact median (ns) of the intervals counted.
    fn median_ns(&mut self, intervals: &Intervals<'_>) -> Result<Option<f64>, IoError> {
        self.flush();
        if self.count == 0 {
            return Ok(None);
        }
        let m = self.count;
        let (a, b) = (
            self.rank((m - 1) / 2, intervals)?,
            self.rank(m / 2, intervals)?,
        );
        Ok(Some(0.5 * (a as f64 + b as f64)))
    }
}

fn interval_ns(t: f64, prev: f64) -> i64 {
    // Saturating: a nonsense interval still counts, and the unit check names it.
    ((t - prev) * 1e9).round().max(1.0) as i64
}

/// One file after its read: the rows (in a store), what they hold, and the time base.
pub(super) struct Log {
    pub(super) path: String,
    pub(super) kind: Kind,
    /// Column names for messages: time, then the value columns.
    pub(super) names: Vec<String>,
    pub(super) rows: RecordStore<8>,
    pub(super) t_first: f64,
    pub(super) t_last: f64,
    /// The nominal interval (s), snapped to whole hertz within 1e-6.
    pub(super) nominal_s: f64,
    pub(super) nominal_ns: i64,
    pub(super) min_ns: i64,
    pub(super) max_ns: i64,
}

/// The rate snap of the time-base rule: within 1e-6 of whole hertz is whole.
pub(super) fn snap_interval(dt: f64) -> f64 {
    let rate = 1.0 / dt;
    let whole = rate.round();
    if whole >= 1.0 && (rate - whole).abs() <= 1e-6 * rate {
        1.0 / whole
    } else {
        dt
    }
}

pub(super) fn norm(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Which column of `header` each wanted name is, refusing missing and duplicated ones.
fn find(
    header: &[String],
    path: &str,
    wanted: &[&str],
    expected: &str,
) -> Result<Vec<usize>, IoError> {
    wanted
        .iter()
        .map(|w| {
            let mut hits = header.iter().enumerate().filter(|(_, h)| h == w);
            match (hits.next(), hits.next()) {
                (Some((i, _)), None) => Ok(i),
                (Some(_), Some(_)) => Err(IoError::DuplicateColumn {
                    path: path.to_owned(),
                    column: shorten(w),
                }),
                (None, _) => Err(IoError::MissingColumn {
                    path: path.to_owned(),
                    column: shorten(w),
                    expected: expected.to_owned(),
                    found: shorten(&header.join(",")),
                }),
            }
        })
        .collect()
}

/// The kind of log a header holds and the columns to read (time first).
fn resolve(
    header: &[String],
    path: &str,
    imu: bool,
    o: &ReadOptions,
) -> Result<(Kind, Vec<String>, Vec<usize>), IoError> {
    let has = |n: &str| header.iter().any(|h| h == n);
    let c = &o.columns;
    let (kind, names): (Kind, Vec<String>) = if imu {
        match &c.imu {
            Some((k, n)) => (Kind::Imu(*k), n.to_vec()),
            None if has(INC_COLS[0]) || !has(RATE_COLS[0]) => (
                Kind::Imu(ImuKind::Increments),
                INC_COLS.map(str::to_owned).to_vec(),
            ),
            None => (
                Kind::Imu(ImuKind::Rates),
                RATE_COLS.map(str::to_owned).to_vec(),
            ),
        }
    } else if !c.wheels.is_empty() {
        (Kind::Odo(OdoKind::Speed), c.wheels.clone())
    } else if has(&c.speed) {
        (Kind::Odo(OdoKind::Speed), vec![c.speed.clone()])
    } else if has(&c.distance) {
        (
            Kind::Odo(OdoKind::DistanceIncrement),
            vec![c.distance.clone()],
        )
    } else if has(&c.cum_distance) {
        (Kind::Odo(OdoKind::Distance), vec![c.cum_distance.clone()])
    } else {
        (Kind::Odo(OdoKind::Speed), vec![c.speed.clone()])
    };
    let time = if imu {
        &c.time
    } else {
        c.odo_time.as_ref().unwrap_or(&c.time)
    };
    let mut all = vec![time.clone()];
    all.extend(names);
    let expected = if imu {
        format!(
            "`{time}` and {} or {}",
            INC_COLS.join(","),
            RATE_COLS.join(",")
        )
    } else {
        format!(
            "`{time}` and `{}`, `{}` or `{}`",
            c.speed, c.distance, c.cum_distance
        )
    };
    let refs: Vec<&str> = all.iter().map(String::as_str).collect();
    let idx = find(header, path, &refs, &expected)?;
    Ok((kind, all, idx))
}

/// Opens `path` (`-`: standard input) with a file-size sanity check.
/// Unbuffered: [`Lines`] reads in large blocks of its own.
pub(super) fn open(path: &str) -> Result<Box<dyn Read>, IoError> {
    if path == "-" {
        return Ok(Box::new(std::io::stdin()));
    }
    let f = std::fs::File::open(path).map_err(|e| IoError::file(path, e))?;
    let meta = f.metadata().map_err(|e| IoError::file(path, e))?;
    if meta.is_dir() {
        return Err(IoError::file(
            path,
            std::io::Error::other("is a directory, not a file"),
        ));
    }
    if meta.is_file() && meta.len() > super::MAX_FILE_BYTES {
        return Err(IoError::TooLarge {
            path: path.to_owned(),
            what: format!("{} bytes", meta.len()),
            limit: format!("{} bytes", super::MAX_FILE_BYTES),
        });
    }
    Ok(Box::new(f))
}

/// Reads and validates one file into a [`Log`].
pub(super) fn read_log(path: &str, imu: bool, o: &ReadOptions) -> Result<Log, IoError> {
    let kf_gins = imu && o.imu_format == ImuFormat::KfGins;
    let delimiter = if kf_gins {
        Delimiter::Whitespace
    } else {
        o.delimiter
    };
    let mut lines = Lines::new(open(path)?, path, delimiter);
    let (kind, names, idx, width) = if kf_gins {
        // Headerless: the columns by position, named as the schema's for messages.
        let mut names = vec!["column 1 (time)".to_owned()];
        names.extend((2..=7).map(|c| format!("column {c}")));
        (
            Kind::Imu(ImuKind::Increments),
            names,
            (0..7).collect(),
            None,
        )
    } else {
        if !lines.next_line()? {
            return Err(IoError::Empty {
                path: path.to_owned(),
            });
        }
        let header = lines.names()?;
        let (kind, names, idx) = resolve(&header, path, imu, o)?;
        (kind, names, idx, Some(header.len()))
    };
    let axes = o
        .axes
        .unwrap_or(if kf_gins { ImuAxes::FRD } else { ImuAxes::RFU });
    let u = &o.units;
    let scale = match kind {
        Kind::Imu(_) => [u.gyro, u.gyro, u.gyro, u.accel, u.accel, u.accel],
        Kind::Odo(_) => [u.speed; 6],
    };
    let mut b = LogBuilder::new(path, kind, names);
    let delay_s = if imu { 0.0 } else { o.odo_delay_s };
    // Field j of a data line goes to slot `slots[j]` of `raw` (the order of `idx`).
    let mut slots = vec![None; width.unwrap_or(0)];
    for (k, &i) in idx.iter().enumerate() {
        if let Some(s) = slots.get_mut(i) {
            *s = Some(k);
        }
    }
    let mut raw = vec![0.0; idx.len()];
    while lines.next_unsplit()? {
        if width.is_none() || !lines.fast_row(&slots, &mut raw) {
            lines.split()?;
            match width {
                Some(w) => lines.expect_fields(w)?,
                None => lines.expect_at_least(7)?,
            }
            for (k, &i) in idx.iter().enumerate() {
                raw[k] = lines.number(i, &b.log.names[k])?;
            }
        }
        let t = raw[0] * u.time - delay_s;
        let mut v = [0.0; 6];
        for (k, &x) in raw[1..].iter().enumerate() {
            match kind {
                Kind::Odo(_) => v[0] += x,
                Kind::Imu(_) => v[k] = x * scale[k],
            }
        }
        if let Kind::Odo(_) = kind {
            // The mean of the wheel columns (one column: itself).
            v[0] = if idx.len() == 2 {
                v[0] * scale[0]
            } else {
                v[0] / (idx.len() - 1) as f64 * scale[0]
            };
        } else {
            let g = axes.to_rfu([v[0], v[1], v[2]]);
            let a = axes.to_rfu([v[3], v[4], v[5]]);
            v = [g[0], g[1], g[2], a[0], a[1], a[2]];
        }
        b.push([t, lines.line() as f64, v[0], v[1], v[2], v[3], v[4], v[5]])?;
    }
    b.finish(imu)
}

/// Checks rows one at a time (finite, increasing time, plausible magnitudes, row
/// cap), stores them and counts their intervals: every input format feeds one.
pub(super) struct LogBuilder {
    log: Log,
    hist: Histogram,
    prev: Option<Raw>,
}

impl LogBuilder {
    /// A log of `kind` from `path`; `names`: the time column, then the value columns.
    pub(super) fn new(path: &str, kind: Kind, names: Vec<String>) -> Self {
        Self {
            log: Log {
                path: path.to_owned(),
                kind,
                names,
                rows: RecordStore::default(),
                t_first: f64::NAN,
                t_last: f64::NAN,
                nominal_s: f64::NAN,
                nominal_ns: 0,
                min_ns: i64::MAX,
                max_ns: 0,
            },
            hist: Histogram::new(),
            prev: None,
        }
    }

    /// Adds a row `[t (s), line, values…]` (values in SI units and RFU axes).
    pub(super) fn push(&mut self, row: Raw) -> Result<(), IoError> {
        let log = &mut self.log;
        let (t, line) = (row[0], row[1] as u64);
        if !t.is_finite() {
            return Err(IoError::NotFinite {
                path: log.path.clone(),
                line,
                field: log.names[0].clone(),
                value: t,
            });
        }
        if let Some(p) = self.prev {
            if t <= p[0] {
                return Err(IoError::NonMonotonicTime {
                    path: log.path.clone(),
                    line,
                    field: log.names[0].clone(),
                    prev_s: p[0],
                    next_s: t,
                });
            }
            let d_ns = interval_ns(t, p[0]);
            self.hist.push(d_ns);
            log.min_ns = log.min_ns.min(d_ns);
            log.max_ns = log.max_ns.max(d_ns);
            magnitude(log, &row, Some(&p), t - p[0])?;
        } else {
            log.t_first = t;
            if !matches!(
                log.kind,
                Kind::Imu(ImuKind::Increments) | Kind::Odo(OdoKind::DistanceIncrement)
            ) {
                magnitude(log, &row, None, f64::NAN)?;
            }
        }
        if log.rows.len() >= MAX_ROWS {
            return Err(IoError::TooLarge {
                path: log.path.clone(),
                what: format!("more than {MAX_ROWS} data rows"),
                limit: format!("{MAX_ROWS} rows"),
            });
        }
        log.rows.push(row)?;
        log.t_last = t;
        self.prev = Some(row);
        Ok(())
    }

    /// The log, with its nominal interval (exact median) checked against the
    /// sensor's plausible range, and the first row's magnitude over it.
    pub(super) fn finish(mut self, imu: bool) -> Result<Log, IoError> {
        let mut log = self.log;
        if log.rows.is_empty() {
            return Err(IoError::NoRows { path: log.path });
        }
        let rows = &log.rows;
        let intervals = |f: &mut dyn FnMut(i64)| {
            let mut prev: Option<f64> = None;
            rows.for_each(usize::MAX, |r| {
                if let Some(p) = prev {
                    f(interval_ns(r[0], p));
                }
                prev = Some(r[0]);
                Ok::<(), IoError>(())
            })
        };
        let median = self
            .hist
            .median_ns(&intervals)?
            .ok_or_else(|| IoError::TooFewRows {
                path: log.path.clone(),
                rows: log.rows.len(),
            })?;
        log.nominal_s = snap_interval(median * 1e-9);
        log.nominal_ns = (log.nominal_s * 1e9).round() as i64;
        check_time_unit(&log, imu)?;
        let mut first = None;
        log.rows.for_each(1, |r| {
            first = Some(*r);
            Ok::<(), IoError>(())
        })?;
        if let Some(r) = first {
            magnitude(&log, &r, None, log.nominal_s)?;
        }
        Ok(log)
    }
}

/// A nominal interval outside what the sensor can have, with the unit that fits.
fn check_time_unit(log: &Log, imu: bool) -> Result<(), IoError> {
    let (lo, hi) = if imu {
        super::IMU_INTERVAL_RANGE_S
    } else {
        super::ODO_INTERVAL_RANGE_S
    };
    let dt = log.nominal_s;
    if (lo..=hi).contains(&dt) {
        return Ok(());
    }
    let hint = [
        (
            1e-3,
            "timestamps in milliseconds? (set [units] time = \"ms\")",
        ),
        (
            1e-6,
            "timestamps in microseconds? (set [units] time = \"us\")",
        ),
        (
            1e-9,
            "timestamps in nanoseconds? (set [units] time = \"ns\")",
        ),
    ]
    .into_iter()
    .find(|(s, _)| (lo..=hi).contains(&(dt * s)))
    .map_or("a sensor this slow or fast is not supported", |(_, h)| h);
    Err(IoError::TimeUnit {
        path: log.path.clone(),
        field: log.names[0].clone(),
        interval: dt,
        lo,
        hi,
        hint,
    })
}

/// The IMU's angular rate (norm of the three axes), with the likely unit mistake.
const RATE_BOUND: Bound = Bound {
    quantity: "angular rate",
    limit: MAX_RATE_RADPS,
    unit: "rad/s",
    hint: "deg/s given as rad/s?",
};

/// The IMU's specific force (norm of the three axes), with the likely unit mistake.
const SPECIFIC_FORCE_BOUND: Bound = Bound {
    quantity: "specific force",
    limit: MAX_SPECIFIC_FORCE_MPS2,
    unit: "m/s²",
    hint: "mm/s² or a wrong unit?",
};

/// The odometer's speed (however the file gives it), with the likely unit mistake.
const SPEED_BOUND: Bound = Bound {
    quantity: "speed",
    limit: MAX_SPEED_MPS,
    unit: "m/s",
    hint: "km/h given as m/s?",
};

/// The magnitude check of one row over an interval of `h` seconds.
fn magnitude(log: &Log, row: &Raw, prev: Option<&Raw>, h: f64) -> Result<(), IoError> {
    let bad =
        |field: &str, bound: Bound, value| Err(bound.error(&log.path, row[1] as u64, field, value));
    let v = &row[2..];
    match log.kind {
        Kind::Imu(kind) => {
            let s = if kind == ImuKind::Rates { 1.0 } else { 1.0 / h };
            let (w, f) = (norm(&v[0..3]) * s, norm(&v[3..6]) * s);
            if w > MAX_RATE_RADPS {
                return bad(&log.names[1], RATE_BOUND, w);
            }
            if f > MAX_SPECIFIC_FORCE_MPS2 {
                return bad(&log.names[4], SPECIFIC_FORCE_BOUND, f);
            }
            Ok(())
        }
        Kind::Odo(kind) => {
            let speed = match kind {
                OdoKind::Speed => v[0].abs(),
                OdoKind::DistanceIncrement => v[0].abs() / h,
                OdoKind::Distance => prev.map_or(0.0, |p| (v[0] - p[2]).abs() / h),
            };
            if speed > MAX_SPEED_MPS {
                return bad(&log.names[1], SPEED_BOUND, speed);
            }
            Ok(())
        }
    }
}

/// Finds the gaps of a log (intervals over [`GAP_FACTOR`] nominal, in whole
/// nanoseconds): those up to `limit_s` become events, a longer one is an error.
pub(super) fn gaps(
    log: &Log,
    limit_s: f64,
    kind: InputEventKind,
) -> Result<Vec<InputEvent>, IoError> {
    let mut events = Vec::new();
    if log.max_ns <= GAP_FACTOR * log.nominal_ns {
        return Ok(events);
    }
    let mut prev: Option<Raw> = None;
    log.rows.for_each(usize::MAX, |r| {
        if let Some(p) = prev {
            let d_ns = ((r[0] - p[0]) * 1e9).round() as i64;
            if d_ns > GAP_FACTOR * log.nominal_ns {
                let gap_s = r[0] - p[0];
                if gap_s > limit_s {
                    return Err(IoError::Gap {
                        path: log.path.clone(),
                        line: r[1] as u64,
                        field: log.names[0].clone(),
                        prev_s: p[0],
                        gap_s,
                        nominal_s: log.nominal_s,
                        limit_s,
                    });
                }
                events.push(InputEvent {
                    kind,
                    start_s: p[0],
                    end_s: r[0],
                    file: log.path.clone(),
                    line: r[1] as u64,
                });
            }
        }
        prev = Some(*r);
        Ok(())
    })?;
    Ok(events)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_counts_exactly_and_stays_bounded() {
        let mut h = Histogram::new();
        for d in [10, 10, 12, 9, 10, 50] {
            h.push(d);
        }
        let none = |_: &mut dyn FnMut(i64)| Ok(());
        assert_eq!(h.median_ns(&none).expect("counted"), Some(10.0));
        let mut h = Histogram::new();
        for d in [3, 3, 3, 8, 8, 8, 8, 8, 1, 1] {
            h.push(d);
        }
        assert_eq!(h.median_ns(&none).expect("counted"), Some(5.5));
        let values: Vec<i64> = (0..100_001i64)
            .map(|d| 10_000_000 + (d * 7919) % 20_011)
            .collect();
        let mut h = Histogram::new();
        values.iter().for_each(|&d| h.push(d));
        h.flush();
        assert!(h.bins.len() <= Histogram::CAP && h.quantum_ns > 1);
        let again = |f: &mut dyn FnMut(i64)| {
            values.iter().for_each(|&d| f(d));
            Ok(())
        };
        let mut sorted = values.clone();
        sorted.sort_unstable();
        let m = h.median_ns(&again).expect("counted").expect("median");
        assert_eq!(m, sorted[50_000] as f64);
    }

    #[test]
    fn the_rate_snaps_to_whole_hertz() {
        assert_eq!(snap_interval(0.010_000_000_01), 0.01);
        assert_eq!(snap_interval(0.00958), 0.00958);
    }
}
