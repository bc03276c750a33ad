//! Stages 1 and 2 of the stream: centred moving averages of `ω_ib^b`, `f^b`
//! and the odometer speed by a running sum over a ring of the last `2h + 1`
//! raw samples, and their rates of change, into a ring of per-sample records.

use nalgebra::Vector3;
use odoins_odometer::Sample;

use crate::signals::Window;

/// A fixed-capacity ring indexed by absolute sample number.
#[derive(Debug, Clone)]
struct Ring<T> {
    buf: Vec<T>,
    mask: usize,
}

impl<T: Copy + Default> Ring<T> {
    /// At least `cap` slots (a power of two: indexing is a mask, not a division).
    fn new(cap: usize) -> Self {
        let cap = cap.next_power_of_two();
        Self {
            buf: vec![T::default(); cap],
            mask: cap - 1,
        }
    }
    fn get(&self, i: usize) -> &T {
        &self.buf[i & self.mask]
    }
    fn get_mut(&mut self, i: usize) -> &mut T {
        &mut self.buf[i & self.mask]
    }
    fn capacity(&self) -> usize {
        self.buf.capacity()
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Raw {
    omega: Vector3<f64>,
    f: Vector3<f64>,
    y: f64,
}

/// The smoothed signals of one sample and its masks.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Record {
    pub omega: Vector3<f64>,
    pub f: Vector3<f64>,
    pub y: f64,
    pub f_dot: Vector3<f64>,
    pub omega_dot: Vector3<f64>,
    pub y_dot: f64,
    pub dtheta: Vector3<f64>,
    pub rot: bool,
    pub near_rot: bool,
}

impl Record {
    /// A field-by-field copy: a plain `*r` becomes a `memmove` whose byte
    /// stores the following field loads cannot forward from (a store-forwarding
    /// stall in the last stage).
    #[inline(always)]
    pub fn load(&self) -> Self {
        Self {
            omega: Vector3::new(self.omega.x, self.omega.y, self.omega.z),
            f: Vector3::new(self.f.x, self.f.y, self.f.z),
            y: self.y,
            f_dot: Vector3::new(self.f_dot.x, self.f_dot.y, self.f_dot.z),
            omega_dot: Vector3::new(self.omega_dot.x, self.omega_dot.y, self.omega_dot.z),
            y_dot: self.y_dot,
            dtheta: Vector3::new(self.dtheta.x, self.dtheta.y, self.dtheta.z),
            rot: self.rot,
            near_rot: self.near_rot,
        }
    }
}

/// The raw ring, its running sum and the ring of records.
#[derive(Debug, Clone)]
pub(crate) struct Smoother {
    pub win: Window,
    raw: Ring<Raw>,
    lo: usize,
    n: usize,
    sum: Raw,
    rec: Ring<Record>,
    next_ma: usize,
    next_rate: usize,
    /// The last odometer reading the fault screen let through (0 before the
    /// first): an excluded reading is bridged by it, not taken as 0 m/s.
    held_y: f64,
}

impl Smoother {
    /// A smoother whose record ring holds `cap` samples.
    pub fn new(win: Window, cap: usize) -> Self {
        Self {
            win,
            raw: Ring::new(2 * win.half + 2),
            lo: 0,
            n: 0,
            sum: Raw::default(),
            rec: Ring::new(cap),
            next_ma: 0,
            next_rate: 0,
            held_y: 0.0,
        }
    }

    /// Samples taken so far.
    pub fn samples(&self) -> usize {
        self.n
    }
    /// The first sample whose moving average is not yet final.
    pub fn next_average(&self) -> usize {
        self.next_ma
    }
    /// The first sample whose rate of change is not yet final.
    pub fn next_rate(&self) -> usize {
        self.next_rate
    }
    /// Elements of both rings.
    pub fn capacity(&self) -> usize {
        self.raw.capacity() + self.rec.capacity()
    }
    pub fn record(&self, i: usize) -> &Record {
        self.rec.get(i)
    }
    pub fn record_mut(&mut self, i: usize) -> &mut Record {
        self.rec.get_mut(i)
    }

    /// Stage 1: takes the next raw sample into the ring and the running sum;
    /// returns its index.
    pub fn take(&mut self, sample: &Sample) -> usize {
        let dt = self.win.dt;
        let k = self.n;
        let inc = sample.imu();
        let y = sample.odometer().unwrap_or(self.held_y);
        self.held_y = y;
        let x = Raw {
            omega: *inc.dtheta_b.as_vector() / dt,
            f: *inc.dv_b.as_vector() / dt,
            y,
        };
        *self.raw.get_mut(k) = x;
        self.sum.omega += x.omega;
        self.sum.f += x.f;
        self.sum.y += x.y;
        self.n += 1;
        k
    }

    /// The moving average of sample `m` (final: `m + h` has arrived, or the
    /// stream ended), with the raw increment of the newest sample `m + h`
    /// (`None` at the end of the stream).
    pub fn average(&mut self, m: usize, dtheta_newest: Option<Vector3<f64>>) -> &mut Record {
        let h = self.win.half;
        let hi = self.n;
        let lo = m.saturating_sub(h);
        while self.lo < lo {
            let x = *self.raw.get(self.lo);
            self.sum.omega -= x.omega;
            self.sum.f -= x.f;
            self.sum.y -= x.y;
            self.lo += 1;
            // Re-sum now and then: the running sum's round-off stays at one window's.
            if self.lo % (2 * h + 1) == 0 {
                let mut s = Raw::default();
                for i in self.lo..hi {
                    let x = self.raw.get(i);
                    s.omega += x.omega;
                    s.f += x.f;
                    s.y += x.y;
                }
                self.sum = s;
            }
        }
        let inv = 1.0 / (hi - self.lo) as f64;
        // The record of sample m+h (this push) gets its raw increment; m's is set.
        if let Some(dtheta) = dtheta_newest {
            self.rec.get_mut(m + h).dtheta = dtheta;
        }
        self.next_ma = m + 1;
        let r = self.rec.get_mut(m);
        r.omega = self.sum.omega * inv;
        r.f = self.sum.f * inv;
        r.y = self.sum.y * inv;
        r
    }

    /// Stage 2: the rates of change of sample `r`'s averages, once `r + h`'s
    /// average is final (`end`: the number of samples of an ended stream).
    pub fn rate(&mut self, r: usize, end: Option<usize>) {
        let h = self.win.half;
        let a = r.saturating_sub(h);
        let b = match end {
            Some(n) => (r + h).min(n - 1),
            None => r + h,
        };
        let inv = 1.0 / ((b - a).max(1) as f64 * self.win.dt);
        let (xa, xb) = (self.rec.get(a), self.rec.get(b));
        let f_dot = (xb.f - xa.f) * inv;
        let omega_dot = (xb.omega - xa.omega) * inv;
        let y_dot = (xb.y - xa.y) * inv;
        let rec = self.rec.get_mut(r);
        rec.f_dot = f_dot;
        rec.omega_dot = omega_dot;
        rec.y_dot = y_dot;
        self.next_rate = r + 1;
    }
}
