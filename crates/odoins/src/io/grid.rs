//! The logs laid onto the IMU grid: cumulative integrals of the IMU (increments or
//! trapezoid-integrated rates) and of the odometer distance, read at the grid's epochs
//! to give one `Sample` per IMU interval. A grid step that overlaps a bridged IMU
//! gap (a segment between two rows longer than [`GAP_FACTOR`] nominal intervals) is
//! marked: [`Bridge::Spread`] for an increment log, [`Bridge::Interpolated`] for a
//! rate log, so the estimator can widen its covariance there.

use super::store::{RecordStore, StreamedDrive};
use super::{
    DriveInfo, GAP_FACTOR, ImuKind, InputEventKind, IoError, MIN_OVERLAP_SAMPLES, OdoKind,
    ReadOptions,
};
use odoins_odometer::Bridge;
use odoins_strapdown::SampleInterval;

use super::scan::*;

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
    /// A segment longer than this is a gap (ns, as [`super::scan::gaps`] counts them).
    gap_ns: i64,
    /// An overlap of a step with a gap shorter than this is rounding (s).
    overlap_tol_s: f64,
    /// The abscissa asked for last (the start of the current step).
    last_x: f64,
    /// Whether the step from the previous abscissa to the last one overlaps a gap.
    crossed_gap: bool,
}

impl<'a> Cursor<'a> {
    /// A cursor over `rows`; segments longer than [`GAP_FACTOR`] × `nominal_ns`
    /// are gaps.
    fn new(
        rows: super::store::Reader<'a, 8>,
        mode: Mode,
        nominal_ns: i64,
    ) -> Result<Self, IoError> {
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
            gap_ns: GAP_FACTOR * nominal_ns,
            overlap_tol_s: nominal_ns as f64 * 1e-12,
            last_x: f64::NEG_INFINITY,
            crossed_gap: false,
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
    /// Also records whether the step from the previous `x` overlaps a gap segment.
    fn locate(&mut self, x: f64) -> Result<f64, IoError> {
        let from = self.last_x;
        let mut crossed = self.overlaps_gap(from, x);
        while self.b.t < x && !self.done {
            match self.next_knot(Some(self.b))? {
                Some(k) => {
                    self.a = self.b;
                    self.b = k;
                    crossed |= self.overlaps_gap(from, x);
                }
                None => self.done = true,
            }
        }
        self.last_x = x;
        self.crossed_gap = crossed;
        Ok(((x - self.a.t) / (self.b.t - self.a.t)).clamp(0.0, 1.0))
    }

    /// Whether the current segment is a gap that `(from, x]` overlaps.
    fn overlaps_gap(&self, from: f64, x: f64) -> bool {
        let (a, b) = (self.a.t, self.b.t);
        ((b - a) * 1e9).round() as i64 > self.gap_ns && x.min(b) - from.max(a) > self.overlap_tol_s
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
    let tol_ns = (imu.nominal_ns / 10_000).max(1);
    let tol = tol_ns as f64 * 1e-9;
    let uniform = imu_kind == ImuKind::Increments
        && imu.max_ns - imu.nominal_ns <= tol_ns
        && imu.nominal_ns - imu.min_ns <= tol_ns;
    // Whether the odometer shares the IMU's stamps is judged here on the ends and
    // row by row while the samples are written (one pass over the rows); at the
    // first stamp that differs the layout starts again with the odometer resampled.
    let maybe_same = uniform
        && odo_kind == OdoKind::Speed
        && odo.rows.len() == imu.rows.len()
        && (imu.t_first - odo.t_first).abs() <= tol
        && (imu.t_last - odo.t_last).abs() <= tol;
    let l = Layout {
        imu: &imu,
        odo: &odo,
        imu_kind,
        odo_kind,
        dt: imu.nominal_s,
        tol,
        uniform,
    };
    let (store, t0, samples, same_stamps) = match l.write(maybe_same)? {
        Some(done) => done,
        None => l
            .write(false)?
            .ok_or(IoError::Internal("a resampled odometer always lays out"))?,
    };
    let dt = imu.nominal_s;
    let interval = SampleInterval::from_hz(1.0 / dt).map_err(|_| IoError::TimeUnit {
        path: imu.path.clone(),
        field: imu.names[0].clone(),
        interval: dt,
        lo: super::IMU_INTERVAL_RANGE_S.0,
        hi: super::IMU_INTERVAL_RANGE_S.1,
        hint: "not a usable sample interval",
    })?;
    Ok(StreamedDrive {
        info: DriveInfo {
            rate_hz: 1.0 / dt,
            interval,
            samples,
            imu_resampled: !uniform,
            odo_resampled: !same_stamps,
            // A speed column's sample is the trapezoid of two readings (on the
            // IMU's stamps exactly; resampled, the differenced trapezoid integral,
            // close to it at the IMU's rate; a slower odometer's is neither). A
            // distance column's is Δdistance/dt, white for increments with
            // independent errors (the simulator's `dist_m`).
            odo_speed_noise: match odo_kind {
                OdoKind::Speed => odoins_filter::SpeedNoise::Trapezoid,
                OdoKind::Distance | OdoKind::DistanceIncrement => odoins_filter::SpeedNoise::White,
            },
        },
        t0_s: t0,
        events,
        store,
    })
}

/// The two logs and what was decided about them, for [`Layout::write`].
struct Layout<'a> {
    imu: &'a Log,
    odo: &'a Log,
    imu_kind: ImuKind,
    odo_kind: OdoKind,
    dt: f64,
    tol: f64,
    uniform: bool,
}

impl Layout<'_> {
    /// Writes the samples of the overlap: the store, `t0`, the sample count and
    /// whether the odometer rows were used as they are (`same`); `None` when `same`
    /// was assumed and a stamp differs.
    #[allow(clippy::type_complexity)]
    fn write(&self, same: bool) -> Result<Option<(RecordStore<8>, f64, usize, bool)>, IoError> {
        let (imu, odo, dt, tol) = (self.imu, self.odo, self.dt, self.tol);
        let imu_start = match self.imu_kind {
            ImuKind::Increments => imu.t_first - dt,
            ImuKind::Rates => imu.t_first,
        };
        let odo_start = if same {
            imu_start
        } else if self.odo_kind == OdoKind::DistanceIncrement {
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
        let mut store = RecordStore::<8>::default();
        // Uniform: the rows whose whole interval lies in the overlap, used unchanged.
        let (mut rows, mut next, mut skipped) = (None, None, 0usize);
        let (mut cursor, mut imu_prev, rates) = (None, [0.0; 6], self.imu_kind == ImuKind::Rates);
        let t0 = if self.uniform {
            let mut r = imu.rows.reader()?;
            next = r.next_record()?;
            while next.is_some_and(|x| x[0] - dt < start - tol) {
                next = r.next_record()?;
                skipped += 1;
            }
            rows = Some(r);
            next.map_or(start, |x| x[0] - dt)
        } else {
            let mode = if rates {
                Mode::Trapezoid
            } else {
                Mode::Increment { offset: dt }
            };
            let mut c = Cursor::new(imu.rows.reader()?, mode, imu.nominal_ns)?;
            imu_prev = c.at(start, rates)?;
            cursor = Some(c);
            start
        };
        let resampled_len = ((end - start) / dt).floor() as usize;
        let (mut odo_rows, mut odo_cursor, mut odo_prev) = (None, None, 0.0);
        // On the IMU's stamps: the previous speed reading (the trapezoid's left end).
        let mut reading_prev: Option<f64> = None;
        let odo_integral = self.odo_kind == OdoKind::Speed;
        if same {
            let mut r = odo.rows.reader()?;
            for _ in 0..skipped {
                reading_prev = r.next_record()?.map(|y| y[2]);
            }
            odo_rows = Some(r);
        } else {
            let mode = match self.odo_kind {
                OdoKind::Speed => Mode::Trapezoid,
                OdoKind::Distance => Mode::Value,
                OdoKind::DistanceIncrement => Mode::Increment {
                    offset: odo.nominal_s,
                },
            };
            let mut c = Cursor::new(odo.rows.reader()?, mode, odo.nominal_ns)?;
            odo_prev = c.at(t0, odo_integral)?[0];
            odo_cursor = Some(c);
        }
        let mut dv_sum = [0.0; 3];
        let mut k = 0usize;
        loop {
            let x = t0 + (k + 1) as f64 * dt;
            // Uniform rows have no gap; a resampled step that overlaps one is bridged.
            let (v, t_row, bridge): ([f64; 6], f64, Bridge) = match (&mut cursor, &mut rows) {
                (None, Some(r)) => match next.filter(|n| n[0] <= end + tol) {
                    Some(n) => {
                        next = r.next_record()?;
                        (std::array::from_fn(|i| n[2 + i]), n[0], Bridge::Measured)
                    }
                    None => break,
                },
                (Some(c), _) if k < resampled_len => {
                    let now = c.at(x, rates)?;
                    let d: [f64; 6] = std::array::from_fn(|i| now[i] - imu_prev[i]);
                    imu_prev = now;
                    let bridge = match (c.crossed_gap, rates) {
                        (false, _) => Bridge::Measured,
                        (true, false) => Bridge::Spread,
                        (true, true) => Bridge::Interpolated,
                    };
                    (d, x, bridge)
                }
                (Some(_), _) => break,
                (None, None) => return Err(IoError::Internal("one IMU reader")),
            };
            let speed = match (&mut odo_cursor, &mut odo_rows) {
                (None, Some(r)) => {
                    let y = r
                        .next_record()?
                        .ok_or(IoError::Internal("as many odometer rows as IMU rows"))?;
                    if (y[0] - t_row).abs() > tol {
                        return Ok(None);
                    }
                    // A reading is the speed at t_k; the sample's speed is the mean
                    // over (t_{k−1}, t_k], the trapezoid of the two readings (what the
                    // resampled path's trapezoid integral gives on these stamps too).
                    // The reading alone would lead the mean by half a sample: a
                    // velocity error of a·dt/2, 2.5 mm/s at 0.5 m/s² and 100 Hz.
                    let mean = reading_prev.map_or(y[2], |p| (p + y[2]) * 0.5);
                    reading_prev = Some(y[2]);
                    mean
                }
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
            let code = super::store::bridge_code(bridge);
            store.push([v[0], v[1], v[2], v[3], v[4], v[5], speed, code])?;
            k += 1;
        }
        if k < MIN_OVERLAP_SAMPLES {
            return Err(no_overlap());
        }
        gravity(imu, &dv_sum, k as f64 * dt)?;
        Ok(Some((store, t0, k, same)))
    }
}

/// The mean specific force over the drive (Σ Δv over `span_s`) must be gravity's.
fn gravity(imu: &Log, dv_sum: &[f64; 3], span_s: f64) -> Result<(), IoError> {
    let f = norm(dv_sum) / span_s;
    if (super::MEAN_SPECIFIC_FORCE_RANGE_MPS2.0..=super::MEAN_SPECIFIC_FORCE_RANGE_MPS2.1)
        .contains(&f)
    {
        return Ok(());
    }
    let hint = if (0.5..1.5).contains(&f) {
        "accelerometer in g instead of m/s²? (set [units] accel = \"g\")"
    } else if f < 0.5 {
        "gravity removed from the accelerometer, or a wrong column?"
    } else {
        "a wrong accelerometer unit or column?"
    };
    Err(IoError::Gravity {
        path: imu.path.clone(),
        field: imu.names[4..7].join(","),
        mean_mps2: f,
        hint,
    })
}
