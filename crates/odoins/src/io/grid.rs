//! The logs laid onto the IMU grid: cumulative integrals of the IMU (increments or
//! trapezoid-integrated rates) and of the odometer distance, read at the grid's epochs
//! to give one `Sample` per IMU interval.

use super::store::{RecordStore, StreamedDrive};
use super::{
    DriveInfo, ImuKind, InputEventKind, IoError, MIN_OVERLAP_SAMPLES, OdoKind, ReadOptions,
};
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
