//! The analysis as a stream: one sample in at a time, memory bounded by the
//! configuration.
//!
//! # Pipeline (all lags in samples, `h` the half window, `G` the merge gap)
//! 1. Centred moving averages by a running sum over a ring of the last
//!    `2h + 1` raw samples: sample `m` is final when `m + h` has arrived.
//! 2. Rates of change of the averages: final `h` later (ring of averages).
//! 3. The rotation mask dilated by one window (`near_rot`) and the jerk mask:
//!    final one window (`2h + 1`) after the rotation mask.
//! 4. Bridged runs of the rotation and jerk masks (TYPE3, TYPE1 with its
//!    length filter) as run machines whose decisions are final `G + 2h + 1`
//!    samples later; at that lag every sample's TYPE1/TYPE2/TYPE3
//!    membership is known, and the segment accumulators, the metric stacks
//!    (3×3 triangular factors) and the PWCS stack (19×19 triangular factor)
//!    take it in.
//!
//! At [`StreamingAnalyser::finish`] the tail is flushed with the shrunken
//! windows the batch definitions use at the end of the data.
//!
//! # What differs from a definition over the whole record
//! - The gravity direction of eq. (29) uses the **mean** of `C_{b(t)}^{b(0)}`
//!   over each constant-attitude segment rather than its value at the middle
//!   sample (the middle is not known until the segment ends, arbitrarily
//!   long after it passed). For a rotation at rate `ω` over a segment of
//!   length `T` the two differ by `O((ωT)²/24)`: 3e-6 for Earth rate over
//!   120 s — far below the metric's noise floor.
//! - The coarse attitude that starts the PWCS linearisation averages at most
//!   the first [`COARSE_MAX_S`] of its segment, so that the pieces waiting for
//!   it are bounded; on drives whose first constant-attitude segment is
//!   shorter (the paper's loop: 90 s) nothing changes.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, B0, N};
use odoins_attitude::{Dcm, rotation_vector_to_matrix, skew};
use odoins_odometer::indistinguishable_set;
use odoins_strapdown::earth::{WGS84_A_M, WGS84_F, WGS84_OMEGA_IE_RADPS, earth_rate_n};
use odoins_strapdown::{ImuIncrement, SampleInterval};

use crate::analyse::{ObservabilityReport, compare};
use crate::config::ObserveConfig;
use crate::detect::{NUMERICAL_JERK_FLOOR_MPS3, Segment, SegmentKind, Thresholds};
use crate::error::ObserveError;
use crate::metrics::{GroupMetric, StateGroup};
use crate::pwcs::{LocalCheck, PwcsStack, coarse_attitude, piece_samples};
use crate::signals::Window;
use crate::tri::TriFactor;
use crate::verdict::verdicts;

/// Longest stretch of the first constant-attitude segment averaged for the
/// coarse attitude of the PWCS linearisation (s). Beyond a few tens of
/// seconds the gyrocompass heading is limited by the gyro bias, not by the
/// averaging time, for every IMU this crate targets.
pub const COARSE_MAX_S: f64 = 120.0;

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
    rot: bool,
    near_rot: bool,
}

impl Record {
    /// A field-by-field copy: a plain `*r` becomes a `memmove` whose byte
    /// stores the following field loads cannot forward from (a stall that
    /// was a fifth of the last stage's time).
    #[inline(always)]
    fn load(&self) -> Self {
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

/// Bridged runs of a mask (gaps of at most `gap` samples closed), kept when
/// longer than `min_len_exclusive`.
#[derive(Debug, Clone)]
struct Bridge {
    gap: usize,
    min_len_exclusive: usize,
    open: Option<(usize, usize)>,
    done: VecDeque<(usize, usize)>,
}

impl Bridge {
    fn new(gap: usize, min_len_exclusive: usize, cap: usize) -> Self {
        Self {
            gap,
            min_len_exclusive,
            open: None,
            done: VecDeque::with_capacity(cap),
        }
    }
    fn close(&mut self) {
        if let Some((s, e)) = self.open.take()
            && e - s > self.min_len_exclusive
        {
            self.done.push_back((s, e));
        }
    }
    fn step(&mut self, i: usize, bit: bool) {
        match (bit, self.open) {
            (true, Some((s, e))) if i - e <= self.gap => self.open = Some((s, i + 1)),
            (true, _) => {
                self.close();
                self.open = Some((i, i + 1));
            }
            (false, Some((_, e))) if i + 1 - e > self.gap => self.close(),
            (false, _) => {}
        }
    }
    /// Whether sample `c` is in a kept run; valid once the machine has seen
    /// far enough past `c` (see the module documentation).
    fn contains(&mut self, c: usize) -> bool {
        while self.done.front().is_some_and(|&(_, e)| e <= c) {
            self.done.pop_front();
        }
        if self.done.front().is_some_and(|&(s, _)| s <= c) {
            return true;
        }
        self.open.is_some_and(|(s, e)| s <= c && c < e)
    }
}

/// Running sums of one segment.
#[derive(Debug, Clone, Copy)]
struct SegAcc {
    first: usize,
    count: usize,
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
    sum_y_dot: f64,
    max_w: f64,
    max_f_dot: f64,
    max_abs_y: f64,
    sum_c: Matrix3<f64>,
}

impl SegAcc {
    fn new(first: usize) -> Self {
        Self {
            first,
            count: 0,
            sum_f: Vector3::zeros(),
            sum_w: Vector3::zeros(),
            sum_y_dot: 0.0,
            max_w: 0.0,
            max_f_dot: 0.0,
            max_abs_y: 0.0,
            sum_c: Matrix3::zeros(),
        }
    }
    /// Adds a sample; the maxima are of squared norms until [`Self::maxima`].
    fn add(&mut self, k: usize, r: &Record, c_b_b0: &Matrix3<f64>) {
        self.count += 1;
        self.sum_f += r.f;
        self.sum_w += r.omega;
        if k == K_T3 {
            self.max_w = self.max_w.max(r.omega.norm_squared());
            return;
        }
        self.sum_y_dot += r.y_dot;
        if k == K_T1 {
            self.max_f_dot = self.max_f_dot.max(r.f_dot.norm_squared());
        }
        self.max_abs_y = self.max_abs_y.max(r.y.abs());
        self.sum_c += c_b_b0;
    }
    /// `(max ‖ω̄‖, max ‖ḟ̄‖)`.
    fn maxima(&self) -> (f64, f64) {
        (self.max_w.sqrt(), self.max_f_dot.sqrt())
    }
}

/// A PWCS stack under way from the start of one constant-attitude segment.
#[derive(Debug, Clone)]
struct PwcsRun {
    start: usize,
    /// Still averaging the start segment for the coarse attitude.
    averaging: bool,
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
    n_avg: usize,
    /// `C_b^n` at the start, once known.
    c0: Option<Dcm<B, N>>,
    /// `C_{b(0)}^{b(start)}`: body attitude at the start relative to the first sample.
    c_start_b0: Matrix3<f64>,
    notes: Vec<String>,
    /// Pieces waiting for `c0`: (offset, C_b^b0 at the piece start, ω, y, f_mid, len).
    pending: Vec<Piece>,
    piece_first: usize,
    piece_head: Option<(Matrix3<f64>, Vector3<f64>, f64)>,
    piece_f: Vec<Vector3<f64>>,
    stack: PwcsStack,
}

#[derive(Debug, Clone, Copy)]
struct Piece {
    first: usize,
    c_b_b0: Matrix3<f64>,
    omega: Vector3<f64>,
    y: f64,
    f_mid: Vector3<f64>,
    len: usize,
}

/// The streaming observability analysis: push one IMU increment and one
/// odometer mean speed per sample interval, then [`Self::finish`].
///
/// Memory is bounded by the configuration (ring buffers of a few smoothing
/// windows plus the merge gap, one PWCS piece, at most
/// [`COARSE_MAX_S`]`/pwcs_piece_s` pieces waiting for the coarse attitude,
/// 3×3 and 19×19 triangular factors); only the list of detected segments
/// grows, and it is part of the output.
#[derive(Debug, Clone)]
pub struct StreamingAnalyser {
    cfg: ObserveConfig,
    win: Window,
    th: Thresholds,
    transport: f64,
    g: f64,
    guard: usize,
    lag_c: usize,
    min_steady: usize,
    piece: usize,
    coarse_max: usize,
    u_k: Vector3<f64>,
    needed: usize,
    /// The first non-finite sample: once one is refused, every later call
    /// reports it again (taking more samples would shift every index after it).
    failed: Option<usize>,
    // Stage 1.
    raw: Ring<Raw>,
    lo: usize,
    n: usize,
    sum: Raw,
    // Stages 2-4.
    rec: Ring<Record>,
    next_ma: usize,
    next_rate: usize,
    next_b: usize,
    next_c: usize,
    last_rot: Option<usize>,
    rot_runs: Bridge,
    jerk_runs: Bridge,
    // Stage 4 state.
    c_b_b0: Matrix3<f64>,
    open: [Option<SegAcc>; 3],
    segments: Vec<Segment>,
    rows_sm: TriFactor<3>,
    rows_la: TriFactor<3>,
    rows_att: TriFactor<3>,
    rows_ba: TriFactor<3>,
    rows_bg: TriFactor<3>,
    n_att: usize,
    n_ba: usize,
    t1: f64,
    t3: f64,
    var_att: f64,
    var_ba: f64,
    var_bg: f64,
    pwcs: Option<PwcsRun>,
    pwcs_t1: Option<PwcsRun>,
    pwcs_t2: Option<PwcsRun>,
    seen_t1: bool,
    #[cfg(test)]
    pub(crate) tap: Vec<Record>,
}

const K_T1: usize = 0;
const K_T2: usize = 1;
const K_T3: usize = 2;
const KINDS: [SegmentKind; 3] = [SegmentKind::Type1, SegmentKind::Type2, SegmentKind::Type3];

impl StreamingAnalyser {
    /// An analyser for samples `dt` apart.
    pub fn new(dt: SampleInterval, cfg: &ObserveConfig) -> Result<Self, ObserveError> {
        cfg.validate()?;
        let dts = dt.seconds();
        let win = Window::new(dts, cfg.smoothing_window_s);
        let h = win.half;
        let n = &cfg.noise;
        let th = Thresholds {
            rotation_radps: WGS84_OMEGA_IE_RADPS
                + n.gyro_bias_bound_radps
                + cfg.n_sigma * win.sigma_mean(n.gyro_arw_rad_per_sqrt_s),
            jerk_mps3: cfg.n_sigma * win.sigma_rate(n.accel_vrw_mps_per_sqrt_s),
            window_s: win.window_s(),
        };
        let gap = (cfg.merge_gap_s / dts).round() as usize;
        let guard = 2 * h + 1;
        let lag_c = gap + 2 * h + 1;
        let cap = h + guard + lag_c + 2;
        let piece = piece_samples(cfg, dts);
        Ok(Self {
            cfg: *cfg,
            win,
            th,
            transport: 1.05 / (WGS84_A_M * (1.0 - WGS84_F)) / cfg.position.lat_rad.cos(),
            g: odoins_strapdown::earth::normal_gravity_mps2(&cfg.position),
            guard,
            lag_c,
            min_steady: ((cfg.min_steady_s / dts).round() as usize).max(1),
            piece,
            coarse_max: ((COARSE_MAX_S / dts).round() as usize).max(1),
            u_k: *cfg.nominal.mounting.forward_axis_b().as_vector() * cfg.nominal.k,
            needed: (4.0 * cfg.smoothing_window_s / dts).ceil() as usize + 4,
            failed: None,
            raw: Ring::new(2 * h + 2),
            lo: 0,
            n: 0,
            sum: Raw::default(),
            rec: Ring::new(cap),
            next_ma: 0,
            next_rate: 0,
            next_b: 0,
            next_c: 0,
            last_rot: None,
            rot_runs: Bridge::new(gap, 0, cap),
            jerk_runs: Bridge::new(gap, 2 * h, cap),
            c_b_b0: Matrix3::identity(),
            open: [None; 3],
            segments: Vec::new(),
            rows_sm: TriFactor::default(),
            rows_la: TriFactor::default(),
            rows_att: TriFactor::default(),
            rows_ba: TriFactor::default(),
            rows_bg: TriFactor::default(),
            n_att: 0,
            n_ba: 0,
            t1: 0.0,
            t3: 0.0,
            var_att: 0.0,
            var_ba: 0.0,
            var_bg: 0.0,
            pwcs: None,
            pwcs_t1: None,
            pwcs_t2: None,
            seen_t1: false,
            #[cfg(test)]
            tap: Vec::new(),
        })
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.n
    }

    /// Total capacity, in elements, of every internal buffer except the
    /// output list of segments: constant for a configuration, whatever the
    /// number of samples pushed (the memory bound made measurable).
    pub fn buffered_samples(&self) -> usize {
        let run = |r: &Option<PwcsRun>| {
            r.as_ref()
                .map_or(0, |r| r.pending.capacity() + r.piece_f.capacity())
        };
        self.raw.capacity()
            + self.rec.capacity()
            + self.rot_runs.done.capacity()
            + self.jerk_runs.done.capacity()
            + run(&self.pwcs)
            + run(&self.pwcs_t1)
            + run(&self.pwcs_t2)
    }

    /// Takes the next sample: the IMU increment over one interval and the
    /// odometer's mean speed over the same interval.
    pub fn push(&mut self, inc: &ImuIncrement, odo_speed_mps: f64) -> Result<(), ObserveError> {
        if let Some(index) = self.failed {
            return Err(ObserveError::NonFinite { index });
        }
        if !(inc.dtheta_b.is_finite() && inc.dv_b.is_finite() && odo_speed_mps.is_finite()) {
            self.failed = Some(self.n);
            return Err(ObserveError::NonFinite { index: self.n });
        }
        let dt = self.win.dt;
        let k = self.n;
        let x = Raw {
            omega: *inc.dtheta_b.as_vector() / dt,
            f: *inc.dv_b.as_vector() / dt,
            y: odo_speed_mps,
        };
        *self.raw.get_mut(k) = x;
        self.sum.omega += x.omega;
        self.sum.f += x.f;
        self.sum.y += x.y;
        self.n += 1;
        // Keep the raw increment for the attitude integration downstream.
        let h = self.win.half;
        if k >= h {
            let m = k - h;
            self.emit_ma(m, *inc.dtheta_b.as_vector(), None);
        } else {
            self.rec.get_mut(k).dtheta = *inc.dtheta_b.as_vector();
        }
        Ok(())
    }

    fn emit_ma(&mut self, m: usize, dtheta_k: Vector3<f64>, end: Option<usize>) {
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
        if end.is_none() {
            self.rec.get_mut(m + h).dtheta = dtheta_k;
        }
        let rot = {
            let r = self.rec.get_mut(m);
            r.omega = self.sum.omega * inv;
            r.f = self.sum.f * inv;
            r.y = self.sum.y * inv;
            let th = self.th.rotation_radps + r.y.abs() * self.transport;
            r.omega.norm_squared() > th * th
        };
        self.rec.get_mut(m).rot = rot;
        self.next_ma = m + 1;
        if rot {
            self.last_rot = Some(m);
        }
        self.rot_runs.step(m, rot);
        if end.is_none() && m >= h {
            self.emit_rate(m - h, None);
        }
        if end.is_none() && m >= self.guard {
            self.stage_b(m - self.guard);
        }
    }

    fn emit_rate(&mut self, r: usize, end: Option<usize>) {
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

    fn stage_b(&mut self, q: usize) {
        let near_rot = self.last_rot.is_some_and(|j| j + self.guard >= q);
        let r = self.rec.get_mut(q);
        r.near_rot = near_rot;
        let floor = NUMERICAL_JERK_FLOOR_MPS3
            + self.g * r.y.abs() * self.transport
            + 2.1 * WGS84_OMEGA_IE_RADPS * r.y_dot.abs();
        let th = self.th.jerk_mps3 + floor;
        let jerk = !near_rot && r.f_dot.norm_squared() > th * th;
        self.jerk_runs.step(q, jerk);
        self.next_b = q + 1;
        if q >= self.lag_c {
            self.stage_c(q - self.lag_c);
        }
    }

    fn stage_c(&mut self, c: usize) {
        let r = self.rec.get(c).load();
        #[cfg(test)]
        self.tap.push(r);
        let in_t3 = self.rot_runs.contains(c);
        let in_t1 = self.jerk_runs.contains(c);
        let steady = !r.near_rot && !in_t1;
        for (k, member) in [in_t1, steady, in_t3].into_iter().enumerate() {
            match (member, self.open[k].is_some()) {
                (true, false) => {
                    self.open[k] = Some(SegAcc::new(c));
                    self.segment_started(k, c);
                }
                (false, true) => self.close(k, c),
                _ => {}
            }
            if let Some(acc) = self.open[k].as_mut() {
                acc.add(k, &r, &self.c_b_b0);
            }
        }
        let sdt = self.win.dt.sqrt();
        if in_t1 {
            let j = r.f_dot * sdt;
            self.rows_sm.fold_row([j.x, j.y, j.z]);
        }
        if in_t3 {
            let s = skew(&r.omega_dot) * sdt;
            for i in 0..3 {
                self.rows_la.fold_row([s[(i, 0)], s[(i, 1)], s[(i, 2)]]);
            }
        }
        // A steady run that reaches the minimum length is the first TYPE2: the PWCS start.
        if self.pwcs.is_none()
            && steady
            && self.open[K_T2].is_some_and(|a| a.count == self.min_steady)
        {
            self.pwcs = self.pwcs_t2.take();
            self.pwcs_t1 = None;
        }
        let cb = self.c_b_b0;
        for run in [&mut self.pwcs, &mut self.pwcs_t1, &mut self.pwcs_t2]
            .into_iter()
            .flatten()
        {
            run_sample(
                run,
                &self.cfg,
                self.piece,
                self.coarse_max,
                &r,
                c,
                &cb,
                None,
            );
        }
        times_exp_skew(&mut self.c_b_b0, &r.dtheta);
        if c % 1024 == 1023 {
            self.c_b_b0 = Dcm::<B, B0>::from_matrix_unchecked(self.c_b_b0)
                .orthonormalized()
                .into_matrix();
        }
        self.next_c = c + 1;
    }

    fn new_run(&self, c: usize) -> PwcsRun {
        PwcsRun {
            start: c,
            averaging: true,
            sum_f: Vector3::zeros(),
            sum_w: Vector3::zeros(),
            n_avg: 0,
            c0: None,
            c_start_b0: self.c_b_b0,
            notes: Vec::new(),
            pending: Vec::with_capacity(self.coarse_max / self.piece + 2),
            piece_first: c,
            piece_head: None,
            piece_f: Vec::with_capacity(self.piece),
            stack: PwcsStack::new(&self.cfg, self.win.dt),
        }
    }

    fn segment_started(&mut self, k: usize, c: usize) {
        if self.pwcs.is_some() {
            return;
        }
        if k == K_T2 {
            self.pwcs_t2 = Some(self.new_run(c));
        } else if k == K_T1 && !self.seen_t1 {
            self.seen_t1 = true;
            self.pwcs_t1 = Some(self.new_run(c));
        }
    }

    /// Closes the open segment of kind `k` at `end` (one past its last sample).
    fn close(&mut self, k: usize, end: usize) {
        let Some(acc) = self.open[k].take() else {
            return;
        };
        let kind = KINDS[k];
        for run in [&mut self.pwcs, &mut self.pwcs_t1, &mut self.pwcs_t2]
            .into_iter()
            .flatten()
        {
            if run.start == acc.first && run.averaging {
                fix_coarse(run, &self.cfg);
            }
        }
        if kind == SegmentKind::Type2 && acc.count < self.min_steady {
            if self.pwcs_t2.as_ref().is_some_and(|r| r.start == acc.first) {
                self.pwcs_t2 = None;
            }
            return;
        }
        let dt = self.win.dt;
        let nf = acc.count as f64;
        let f = acc.sum_f / nf;
        let w = acc.sum_w / nf;
        let (max_w, max_f_dot) = acc.maxima();
        let (excitation, alpha) = match kind {
            SegmentKind::Type3 => (max_w, None),
            _ => {
                let alpha = self.u_k * (acc.sum_y_dot / nf) - f;
                let exc = if kind == SegmentKind::Type1 {
                    max_f_dot
                } else {
                    0.0
                };
                (exc, Some(alpha))
            }
        };
        let seg = Segment {
            kind,
            start_s: acc.first as f64 * dt,
            end_s: end as f64 * dt,
            excitation,
            mean_specific_force_b_mps2: [f.x, f.y, f.z],
            mean_angular_rate_b_radps: [w.x, w.y, w.z],
            alpha_b_mps2: alpha.map(|a| [a.x, a.y, a.z]),
            first_sample: acc.first,
            end_sample: end,
        };
        match kind {
            SegmentKind::Type1 => self.t1 += seg.duration_s(),
            SegmentKind::Type3 => self.t3 += seg.duration_s(),
            SegmentKind::Type2 => {}
        }
        if let Some(alpha) = alpha {
            self.steady_rows(&seg, alpha, &(acc.sum_c / nf), acc.max_abs_y);
        }
        self.segments.push(seg);
    }

    /// The per-segment rows of eqs. (29), (25), (10) and their noise.
    fn steady_rows(&mut self, s: &Segment, alpha: Vector3<f64>, c: &Matrix3<f64>, v: f64) {
        let n = &self.cfg.noise;
        let g = self.g;
        let w = s.duration_s().sqrt();
        let t_mid = 0.5 * (s.start_s + s.end_s);
        if let Some(u) = alpha.try_normalize(1e-9) {
            let r = c * u * w;
            self.rows_att.fold_row([r.x, r.y, r.z]);
            self.n_att += 1;
            let p = (Matrix3::identity() - u * u.transpose()) * w;
            for i in 0..3 {
                self.rows_bg.fold_row([p[(i, 0)], p[(i, 1)], p[(i, 2)]]);
            }
        }
        let r = alpha * w;
        self.rows_ba.fold_row([r.x, r.y, r.z]);
        self.n_ba += 1;
        // Forces the simplified model (eqs. 10–11) neglects: Coriolis and
        // transport, ≤ 2.1·ω_ie·|v| for land speeds (1e-3 m/s² at 10 m/s, the
        // size of a 100 µg bias, so it must count as noise here).
        let unmodelled = 2.1 * WGS84_OMEGA_IE_RADPS * v * self.cfg.nominal.k.abs();
        self.var_att += (n.accel_vrw_mps_per_sqrt_s / g).powi(2)
            + s.duration_s()
                * ((n.gyro_bias_bound_radps * t_mid).powi(2) + (unmodelled / g).powi(2));
        self.var_ba += n.accel_vrw_mps_per_sqrt_s.powi(2) + s.duration_s() * unmodelled.powi(2);
        self.var_bg +=
            (n.accel_vrw_mps_per_sqrt_s / g).powi(2) + s.duration_s() * (unmodelled / g).powi(2);
    }

    /// Flushes the tail and returns the segments (time order) and thresholds.
    pub(crate) fn flush(&mut self) -> Result<(), ObserveError> {
        if let Some(index) = self.failed {
            return Err(ObserveError::NonFinite { index });
        }
        let n = self.n;
        if n < self.needed {
            return Err(ObserveError::TooShort {
                samples: n,
                needed: self.needed,
            });
        }
        for m in self.next_ma..n {
            self.emit_ma(m, Vector3::zeros(), Some(n));
        }
        self.rot_runs.close();
        for r in self.next_rate..n {
            self.emit_rate(r, Some(n));
        }
        for q in self.next_b..n {
            // All rotation flags are final now; stage C waits for the jerk runs.
            let lag = self.lag_c;
            self.lag_c = usize::MAX;
            self.stage_b(q);
            self.lag_c = lag;
        }
        self.jerk_runs.close();
        for c in self.next_c..n {
            self.stage_c(c);
        }
        for k in 0..3 {
            self.close(k, n);
        }
        if self.pwcs.is_none() {
            self.pwcs = self.pwcs_t1.take();
        }
        if let Some(run) = self.pwcs.as_mut() {
            if run.averaging {
                fix_coarse(run, &self.cfg);
            }
            let cb = self.c_b_b0;
            run_sample(
                run,
                &self.cfg,
                self.piece,
                self.coarse_max,
                &Record::default(),
                n,
                &cb,
                Some(()),
            );
        }
        self.segments
            .sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        type2_excitation(&mut self.segments);
        Ok(())
    }

    fn metrics(&self) -> Result<Vec<GroupMetric>, ObserveError> {
        let n = &self.cfg.noise;
        let ns = self.cfg.n_sigma;
        let count = |k: SegmentKind| self.segments.iter().filter(|s| s.kind == k).count();
        let rows = |t: &TriFactor<3>| -> Vec<[f64; 3]> {
            if t.rows() == 0 {
                Vec::new()
            } else {
                t.clone().rows_of_r().to_vec()
            }
        };
        let floor = ns * self.win.sigma_rate(n.accel_vrw_mps_per_sqrt_s) * self.t1.sqrt();
        let sm = GroupMetric::from_rows(
            StateGroup::ScaleAndMounting,
            "(22)-(23)",
            count(SegmentKind::Type1),
            &rows(&self.rows_sm),
            floor,
            ns,
        )?;
        let ia = GroupMetric::from_rows(
            StateGroup::InitialAttitude,
            "(29)",
            self.n_att,
            &rows(&self.rows_att),
            ns * self.var_att.sqrt(),
            ns,
        )?;
        let ab = GroupMetric::from_rows(
            StateGroup::AccelBias,
            "(25)",
            self.n_ba,
            &rows(&self.rows_ba),
            ns * self.var_ba.sqrt(),
            ns,
        )?;
        let gb = GroupMetric::from_rows(
            StateGroup::GyroBias,
            "(10)",
            self.n_ba,
            &rows(&self.rows_bg),
            ns * self.var_bg.sqrt(),
            ns,
        )?;
        // l^b: floor n·σ(ω̇)·√(2·T3) (two rows of each skew block see each component).
        let floor = ns * self.win.sigma_rate(n.gyro_arw_rad_per_sqrt_s) * (2.0 * self.t3).sqrt();
        let la = GroupMetric::from_rows(
            StateGroup::LeverArm,
            "(30)",
            count(SegmentKind::Type3),
            &rows(&self.rows_la),
            floor,
            ns,
        )?;
        Ok(vec![sm, ia, la, ab, gb])
    }

    /// Only the segments (no metrics, verdicts or local check).
    pub fn finish_segments(mut self) -> Result<Vec<Segment>, ObserveError> {
        self.flush()?;
        Ok(self.segments)
    }

    /// Ends the stream and returns the report; [`ObserveError::TooShort`]
    /// when fewer samples came than the smoothing needs.
    pub fn finish(mut self) -> Result<ObservabilityReport, ObserveError> {
        self.flush()?;
        let metrics = self.metrics()?;
        let verdicts = verdicts(&self.segments, &metrics, &self.cfg);
        let Some(run) = self.pwcs.take() else {
            return Err(ObserveError::NoConstantAttitudeSegment { samples: self.n });
        };
        let local: LocalCheck = run
            .stack
            .finish(run.start as f64 * self.win.dt, run.notes)?;
        let disagreements = compare(&verdicts, &metrics, &local);
        Ok(ObservabilityReport {
            segments: self.segments,
            thresholds: self.th,
            metrics,
            verdicts,
            indistinguishable_set: indistinguishable_set(
                self.cfg.nominal.k,
                &self.cfg.nominal.mounting,
            ),
            local,
            disagreements,
        })
    }
}

fn fix_coarse(run: &mut PwcsRun, cfg: &ObserveConfig) {
    run.averaging = false;
    let nf = run.n_avg.max(1) as f64;
    let (f, w) = (run.sum_f / nf, run.sum_w / nf);
    let dt = run.stack.dt();
    let span = (run.start as f64 * dt, (run.start + run.n_avg) as f64 * dt);
    let c0 = coarse_attitude(&f, &w, span, cfg.position.lat_rad, &mut run.notes);
    run.c0 = Some(c0);
    let pending = core::mem::take(&mut run.pending);
    for p in &pending {
        add_piece(run, cfg, p);
    }
    run.pending = pending;
    run.pending.clear();
}

fn add_piece(run: &mut PwcsRun, cfg: &ObserveConfig, p: &Piece) {
    let c0 = run.c0.expect("coarse attitude fixed");
    let dt = run.stack.dt();
    // C_b^n(t) = E(t) C_b^n(start) C_{b(t)}^{b(start)}, E the Earth rotation since the start.
    let w_ie_n = earth_rate_n(cfg.position.lat_rad).into_vector();
    let e = rotation_vector_to_matrix(&(-w_ie_n * (dt * (p.first - run.start) as f64)));
    let body = run.c_start_b0.transpose() * p.c_b_b0;
    let c = Dcm::<B, N>::from_matrix_unchecked(e * c0.as_matrix() * body).orthonormalized();
    run.stack.add_piece(cfg, &c, &p.omega, p.y, &p.f_mid, p.len);
}

/// One sample into a PWCS run (`finish`: close the last partial piece at `c`).
#[allow(clippy::too_many_arguments)]
fn run_sample(
    run: &mut PwcsRun,
    cfg: &ObserveConfig,
    piece: usize,
    coarse_max: usize,
    r: &Record,
    c: usize,
    c_b_b0: &Matrix3<f64>,
    finish: Option<()>,
) {
    if finish.is_some() {
        if let Some((cb, omega, y)) = run.piece_head.take() {
            let len = c - run.piece_first;
            let p = Piece {
                first: run.piece_first,
                c_b_b0: cb,
                omega,
                y,
                f_mid: run.piece_f[len / 2],
                len,
            };
            add_piece(run, cfg, &p);
        }
        return;
    }
    if run.averaging {
        run.sum_f += r.f;
        run.sum_w += r.omega;
        run.n_avg += 1;
    }
    if run.piece_head.is_none() {
        run.piece_first = c;
        run.piece_head = Some((*c_b_b0, r.omega, r.y));
        run.piece_f.clear();
    }
    run.piece_f.push(r.f);
    if run.piece_f.len() == piece {
        let (cb, omega, y) = run.piece_head.take().expect("set above");
        let p = Piece {
            first: run.piece_first,
            c_b_b0: cb,
            omega,
            y,
            f_mid: run.piece_f[piece / 2],
            len: piece,
        };
        if run.c0.is_some() {
            add_piece(run, cfg, &p);
        } else {
            run.pending.push(p);
        }
    }
    if run.averaging && run.n_avg >= coarse_max {
        fix_coarse(run, cfg);
    }
}

/// `C ← C·exp([φ×])` without forming either matrix product: with Rodrigues'
/// `exp([φ×]) = I + a[φ×] + b[φ×]²`, row `r` of `C` becomes
/// `r + a(r × φ) + b((r × φ) × φ)` (since `r[φ×] = r × φ` for a row vector).
/// Same coefficients as [`odoins_attitude::rotation_vector_to_matrix`].
pub(crate) fn times_exp_skew(c: &mut Matrix3<f64>, phi: &Vector3<f64>) {
    let (a, b) = odoins_attitude::rodrigues_coefficients(phi.norm_squared());
    for i in 0..3 {
        let r = Vector3::new(c[(i, 0)], c[(i, 1)], c[(i, 2)]);
        let rk = r.cross(phi);
        let out = r + rk * a + rk.cross(phi) * b;
        c[(i, 0)] = out.x;
        c[(i, 1)] = out.y;
        c[(i, 2)] = out.z;
    }
}

/// TYPE2 excitation: tilt of each α against the duration-weighted mean α.
fn type2_excitation(segs: &mut [Segment]) {
    let mut alpha_mean = Vector3::zeros();
    for s in segs.iter().filter(|s| s.kind == SegmentKind::Type2) {
        if let Some(a) = s.alpha_b_mps2 {
            alpha_mean += Vector3::from(a) * s.duration_s();
        }
    }
    if let Some(dir) = alpha_mean.try_normalize(1e-12) {
        for s in segs.iter_mut().filter(|s| s.kind == SegmentKind::Type2) {
            if let Some(a) = s
                .alpha_b_mps2
                .and_then(|a| Vector3::from(a).try_normalize(1e-12))
            {
                s.excitation = a.cross(&dir).norm().atan2(a.dot(&dir));
            }
        }
    }
}
