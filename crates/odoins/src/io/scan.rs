//! One read of each file: parse and validate every row into a raw record store,
//! find the nominal interval (exact median of the nanosecond intervals by counting),
//! then lay the drive onto the IMU grid and write its samples (the module doc of
//! [`super`] states the rules).

use std::collections::BTreeMap;
use std::io::Read;

use super::store::{RecordStore, StreamedDrive};
use super::text::{Lines, shorten};
use super::{
    DriveInfo, GAP_FACTOR, ImuKind, InputEvent, InputEventKind, IoError, MAX_RATE_RADPS, MAX_ROWS,
    MAX_SPECIFIC_FORCE_MPS2, MAX_SPEED_MPS, MIN_OVERLAP_SAMPLES, OdoKind, ReadOptions,
};
use odoins_strapdown::SampleInterval;

/// A raw row: time (s), source line, up to six values.
type Raw = [f64; 8];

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
    names: Vec<String>,
    rows: RecordStore<8>,
    t_first: f64,
    t_last: f64,
    /// The nominal interval (s), snapped to whole hertz within 1e-6.
    pub(super) nominal_s: f64,
    nominal_ns: i64,
    min_ns: i64,
    max_ns: i64,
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

fn norm(v: &[f64]) -> f64 {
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
    let mut lines = Lines::new(open(path)?, path, o.delimiter);
    if !lines.next_line()? {
        return Err(IoError::Empty {
            path: path.to_owned(),
        });
    }
    let header = lines.names()?;
    let (kind, names, idx) = resolve(&header, path, imu, o)?;
    let u = &o.units;
    let scale = match kind {
        Kind::Imu(ImuKind::Increments) => [u.gyro, u.gyro, u.gyro, u.accel, u.accel, u.accel],
        Kind::Imu(ImuKind::Rates) => [u.gyro, u.gyro, u.gyro, u.accel, u.accel, u.accel],
        Kind::Odo(_) => [u.speed; 6],
    };
    let mut log = Log {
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
    };
    let mut hist = Histogram::new();
    let mut prev: Option<Raw> = None;
    let width = header.len();
    while lines.next_line()? {
        lines.expect_fields(width)?;
        let line = lines.line();
        let t = lines.number(idx[0], &log.names[0])? * u.time;
        let mut v = [0.0; 6];
        for (k, &i) in idx[1..].iter().enumerate() {
            let x = lines.number(i, &log.names[k + 1])?;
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
            let g = o.axes.to_rfu([v[0], v[1], v[2]]);
            let a = o.axes.to_rfu([v[3], v[4], v[5]]);
            v = [g[0], g[1], g[2], a[0], a[1], a[2]];
        }
        let row: Raw = [t, line as f64, v[0], v[1], v[2], v[3], v[4], v[5]];
        if !t.is_finite() {
            return Err(IoError::NotFinite {
                path: path.to_owned(),
                line,
                field: log.names[0].clone(),
                value: t,
            });
        }
        if let Some(p) = prev {
            if t <= p[0] {
                return Err(IoError::NonMonotonicTime {
                    path: path.to_owned(),
                    line,
                    field: log.names[0].clone(),
                    prev_s: p[0],
                    next_s: t,
                });
            }
            let d_ns = interval_ns(t, p[0]);
            hist.push(d_ns);
            log.min_ns = log.min_ns.min(d_ns);
            log.max_ns = log.max_ns.max(d_ns);
            magnitude(&log, &row, Some(&p), t - p[0])?;
        } else {
            log.t_first = t;
            if !matches!(
                kind,
                Kind::Imu(ImuKind::Increments) | Kind::Odo(OdoKind::DistanceIncrement)
            ) {
                magnitude(&log, &row, None, f64::NAN)?;
            }
        }
        if log.rows.len() >= MAX_ROWS {
            return Err(IoError::TooLarge {
                path: path.to_owned(),
                what: format!("more than {MAX_ROWS} data rows"),
                limit: format!("{MAX_ROWS} rows"),
            });
        }
        log.rows.push(row)?;
        log.t_last = t;
        prev = Some(row);
    }
    if log.rows.is_empty() {
        return Err(IoError::NoRows {
            path: path.to_owned(),
        });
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
    let median = hist
        .median_ns(&intervals)?
        .ok_or_else(|| IoError::TooFewRows {
            path: path.to_owned(),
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

/// The magnitude check of one row over an interval of `h` seconds.
fn magnitude(log: &Log, row: &Raw, prev: Option<&Raw>, h: f64) -> Result<(), IoError> {
    let bad = |field: &str, quantity, value, limit, unit, hint| {
        Err(IoError::Implausible {
            path: log.path.clone(),
            line: row[1] as u64,
            field: field.to_owned(),
            quantity,
            value,
            limit,
            unit,
            hint,
        })
    };
    let v = &row[2..];
    match log.kind {
        Kind::Imu(kind) => {
            let s = if kind == ImuKind::Rates { 1.0 } else { 1.0 / h };
            let (w, f) = (norm(&v[0..3]) * s, norm(&v[3..6]) * s);
            if w > MAX_RATE_RADPS {
                return bad(
                    &log.names[1],
                    "angular rate",
                    w,
                    MAX_RATE_RADPS,
                    "rad/s",
                    "deg/s given as rad/s?",
                );
            }
            if f > MAX_SPECIFIC_FORCE_MPS2 {
                return bad(
                    &log.names[4],
                    "specific force",
                    f,
                    MAX_SPECIFIC_FORCE_MPS2,
                    "m/s²",
                    "mm/s² or a wrong unit?",
                );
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
                return bad(
                    &log.names[1],
                    "speed",
                    speed,
                    MAX_SPEED_MPS,
                    "m/s",
                    "km/h given as m/s?",
                );
            }
            Ok(())
        }
    }
}

/// Finds the gaps of a log (intervals over [`GAP_FACTOR`] nominal, in whole
/// nanoseconds): those up to `limit_s` become events, a longer one is an error.
fn gaps(log: &Log, limit_s: f64, kind: InputEventKind) -> Result<Vec<InputEvent>, IoError> {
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

/// A knot of a cumulative integral: time, integrals from the first knot, and the
/// column values there (for trapezoid-integrated rates).
#[derive(Debug, Clone, Copy)]
struct Knot {
    t: f64,
    cum: [f64; 6],
    rate: [f64; 6],
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Rows are increments over (t_{k−1}, t_k]; a first knot `offset` before the first row.
    Increment { offset: f64 },
    /// Rows are rates at t_k, integrated by trapezoids.
    Trapezoid,
    /// Rows are the cumulative value itself.
    Value,
}

/// The segment of the knots holding the last abscissa asked for.
struct Cursor<'a> {
    rows: super::store::Reader<'a, 8>,
    mode: Mode,
    pending: Option<Raw>,
    a: Knot,
    b: Knot,
    done: bool,
}

impl<'a> Cursor<'a> {
    fn new(rows: super::store::Reader<'a, 8>, mode: Mode) -> Result<Self, IoError> {
        let zero = Knot {
            t: 0.0,
            cum: [0.0; 6],
            rate: [0.0; 6],
        };
        let mut c = Self {
            rows,
            mode,
            pending: None,
            a: zero,
            b: zero,
            done: false,
        };
        let first = c.next_knot(None)?;
        let second = c.next_knot(first)?;
        match (first, second) {
            (Some(a), Some(b)) => {
                c.a = a;
                c.b = b;
                Ok(c)
            }
            _ => Err(IoError::Internal("a laid-out log has two knots")),
        }
    }

    fn next_knot(&mut self, last: Option<Knot>) -> Result<Option<Knot>, IoError> {
        let row = match self.pending.take() {
            Some(r) => r,
            None => match self.rows.next_record()? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        let v: [f64; 6] = std::array::from_fn(|i| row[2 + i]);
        Ok(Some(match (self.mode, last) {
            (Mode::Increment { offset }, None) => {
                self.pending = Some(row);
                Knot {
                    t: row[0] - offset,
                    cum: [0.0; 6],
                    rate: [0.0; 6],
                }
            }
            (Mode::Increment { .. }, Some(p)) => Knot {
                t: row[0],
                cum: std::array::from_fn(|i| p.cum[i] + v[i]),
                rate: v,
            },
            (Mode::Trapezoid, None) => Knot {
                t: row[0],
                cum: [0.0; 6],
                rate: v,
            },
            (Mode::Trapezoid, Some(p)) => {
                let h = row[0] - p.t;
                Knot {
                    t: row[0],
                    cum: std::array::from_fn(|i| p.cum[i] + 0.5 * h * (p.rate[i] + v[i])),
                    rate: v,
                }
            }
            (Mode::Value, _) => Knot {
                t: row[0],
                cum: v,
                rate: v,
            },
        }))
    }

    /// Moves to the segment holding `x` (non-decreasing between calls); returns the
    /// weight of `b` (clamped to the ends: grid points lie in the range up to rounding).
    fn locate(&mut self, x: f64) -> Result<f64, IoError> {
        while self.b.t < x && !self.done {
            match self.next_knot(Some(self.b))? {
                Some(k) => {
                    self.a = self.b;
                    self.b = k;
                }
                None => self.done = true,
            }
        }
        Ok(((x - self.a.t) / (self.b.t - self.a.t)).clamp(0.0, 1.0))
    }

    /// The cumulative value at `x`: linear interpolation of the knots, or for rates
    /// the integral of their piecewise-linear interpolant.
    fn at(&mut self, x: f64, integral: bool) -> Result<[f64; 6], IoError> {
        let w = self.locate(x)?;
        let (a, b) = (&self.a, &self.b);
        Ok(std::array::from_fn(|i| {
            if integral {
                let h = w * (b.t - a.t);
                a.cum[i] + h * (a.rate[i] + 0.5 * w * (b.rate[i] - a.rate[i]))
            } else {
                a.cum[i] + w * (b.cum[i] - a.cum[i])
            }
        }))
    }
}

/// Lays both logs onto the IMU grid and writes the samples.
pub(super) fn build(imu: Log, odo: Log, o: &ReadOptions) -> Result<StreamedDrive, IoError> {
    let mut events = gaps(&imu, o.max_imu_gap_s, InputEventKind::ImuGap)?;
    events.extend(gaps(&odo, o.max_odo_gap_s, InputEventKind::OdometerGap)?);
    let Kind::Imu(imu_kind) = imu.kind else {
        return Err(IoError::Internal("the IMU side reads an IMU log"));
    };
    let Kind::Odo(odo_kind) = odo.kind else {
        return Err(IoError::Internal("the odometer side reads an odometer log"));
    };
    let dt = imu.nominal_s;
    let tol_ns = (imu.nominal_ns / 10_000).max(1);
    let tol = tol_ns as f64 * 1e-9;
    let uniform = imu_kind == ImuKind::Increments
        && imu.max_ns - imu.nominal_ns <= tol_ns
        && imu.nominal_ns - imu.min_ns <= tol_ns;
    let same_stamps =
        uniform && odo_kind == OdoKind::Speed && odo.rows.len() == imu.rows.len() && {
            let (mut a, mut b) = (imu.rows.reader()?, odo.rows.reader()?);
            let mut same = true;
            while let (Some(x), Some(y)) = (a.next_record()?, b.next_record()?) {
                if (x[0] - y[0]).abs() > tol {
                    same = false;
                    break;
                }
            }
            same
        };
    let imu_start = match imu_kind {
        ImuKind::Increments => imu.t_first - dt,
        ImuKind::Rates => imu.t_first,
    };
    let odo_start = if same_stamps {
        imu_start
    } else if odo_kind == OdoKind::DistanceIncrement {
        odo.t_first - odo.nominal_s
    } else {
        odo.t_first
    };
    let (start, end) = (imu_start.max(odo_start), imu.t_last.min(odo.t_last));
    let no_overlap = || IoError::NoOverlap {
        imu_path: imu.path.clone(),
        imu_start_s: imu_start,
        imu_end_s: imu.t_last,
        odo_path: odo.path.clone(),
        odo_start_s: odo_start,
        odo_end_s: odo.t_last,
    };
    // Times are finite, so the span is a number.
    if end - start < MIN_OVERLAP_SAMPLES as f64 * dt {
        return Err(no_overlap());
    }
    // Rows used unchanged: those whose whole interval lies in the overlap.
    let (t0, samples, first_row) = if uniform {
        let (mut first, mut t_first, mut ending_in, mut k) = (None, None, 0usize, 0usize);
        imu.rows.for_each(usize::MAX, |r| {
            if first.is_none() && r[0] - dt >= start - tol {
                first = Some(k);
                t_first = Some(r[0]);
            }
            if r[0] <= end + tol {
                ending_in = k + 1;
            }
            k += 1;
            Ok::<(), IoError>(())
        })?;
        let first = first.unwrap_or(k);
        (
            t_first.map_or(start, |t| t - dt),
            ending_in.saturating_sub(first),
            first,
        )
    } else {
        (start, ((end - start) / dt).floor() as usize, 0)
    };
    if samples < MIN_OVERLAP_SAMPLES {
        return Err(no_overlap());
    }
    let interval = SampleInterval::from_hz(1.0 / dt).map_err(|_| IoError::TimeUnit {
        path: imu.path.clone(),
        field: imu.names[0].clone(),
        interval: dt,
        lo: super::IMU_INTERVAL_RANGE_S.0,
        hi: super::IMU_INTERVAL_RANGE_S.1,
        hint: "not a usable sample interval",
    })?;
    let mut store = RecordStore::<7>::default();
    let (mut imu_direct, mut imu_cursor) = (None, None);
    let (mut odo_direct, mut odo_cursor) = (None, None);
    let (mut imu_prev, mut odo_prev) = ([0.0; 6], 0.0);
    if uniform {
        let mut r = imu.rows.reader()?;
        for _ in 0..first_row {
            r.next_record()?;
        }
        imu_direct = Some(r);
    } else {
        let mode = if imu_kind == ImuKind::Rates {
            Mode::Trapezoid
        } else {
            Mode::Increment { offset: dt }
        };
        let mut c = Cursor::new(imu.rows.reader()?, mode)?;
        imu_prev = c.at(t0, imu_kind == ImuKind::Rates)?;
        imu_cursor = Some(c);
    }
    let odo_integral = odo_kind == OdoKind::Speed;
    if same_stamps {
        let mut r = odo.rows.reader()?;
        for _ in 0..first_row {
            r.next_record()?;
        }
        odo_direct = Some(r);
    } else {
        let mode = match odo_kind {
            OdoKind::Speed => Mode::Trapezoid,
            OdoKind::Distance => Mode::Value,
            OdoKind::DistanceIncrement => Mode::Increment {
                offset: odo.nominal_s,
            },
        };
        let mut c = Cursor::new(odo.rows.reader()?, mode)?;
        odo_prev = c.at(t0, odo_integral)?[0];
        odo_cursor = Some(c);
    }
    let mut dv_sum = [0.0; 3];
    for k in 0..samples {
        let x = t0 + (k + 1) as f64 * dt;
        let v = match (&mut imu_cursor, &mut imu_direct) {
            (None, Some(rows)) => {
                let r = rows
                    .next_record()?
                    .ok_or(IoError::Internal("rows counted in the layout"))?;
                std::array::from_fn(|i| r[2 + i])
            }
            (Some(c), _) => {
                let now = c.at(x, imu_kind == ImuKind::Rates)?;
                let d: [f64; 6] = std::array::from_fn(|i| now[i] - imu_prev[i]);
                imu_prev = now;
                d
            }
            (None, None) => return Err(IoError::Internal("one IMU reader")),
        };
        let speed = match (&mut odo_cursor, &mut odo_direct) {
            (None, Some(rows)) => rows
                .next_record()?
                .ok_or(IoError::Internal("rows counted in the layout"))?[2],
            (Some(c), _) => {
                let d = c.at(x, odo_integral)?[0];
                let s = (d - odo_prev) / dt;
                odo_prev = d;
                s
            }
            (None, None) => return Err(IoError::Internal("one odometer reader")),
        };
        for i in 0..3 {
            dv_sum[i] += v[3 + i];
        }
        store.push([v[0], v[1], v[2], v[3], v[4], v[5], speed])?;
    }
    let f = norm(&dv_sum) / (samples as f64 * dt);
    if !(super::MEAN_SPECIFIC_FORCE_RANGE_MPS2.0..=super::MEAN_SPECIFIC_FORCE_RANGE_MPS2.1)
        .contains(&f)
    {
        let hint = if (0.5..1.5).contains(&f) {
            "accelerometer in g instead of m/s²? (set [units] accel = \"g\")"
        } else if f < 0.5 {
            "gravity removed from the accelerometer, or a wrong column?"
        } else {
            "a wrong accelerometer unit or column?"
        };
        return Err(IoError::Gravity {
            path: imu.path.clone(),
            field: imu.names[4..7].join(","),
            mean_mps2: f,
            hint,
        });
    }
    Ok(StreamedDrive {
        info: DriveInfo {
            rate_hz: 1.0 / dt,
            interval,
            samples,
            imu_resampled: !uniform,
            odo_resampled: !same_stamps,
        },
        t0_s: t0,
        events,
        store,
    })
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
