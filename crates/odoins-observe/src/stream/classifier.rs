//! Stages 3 and 4's membership: the rotation and jerk masks, their bridged
//! runs, and the TYPE1/TYPE2/TYPE3 segments with their running sums.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};
use odoins_strapdown::earth::{WGS84_A_M, WGS84_F, WGS84_OMEGA_IE_RADPS};

use crate::config::ObserveConfig;
use crate::detect::{NUMERICAL_JERK_FLOOR_MPS3, Segment, SegmentKind, Thresholds};
use crate::signals::Window;
use crate::stream::smoother::Record;

pub(crate) const K_T1: usize = 0;
pub(crate) const K_T2: usize = 1;
pub(crate) const K_T3: usize = 2;
const KINDS: [SegmentKind; 3] = [SegmentKind::Type1, SegmentKind::Type2, SegmentKind::Type3];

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
    /// far enough past `c` (see [`crate::stream`]).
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

/// A closed segment, for the metric stacks and the local cross-check.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Closed {
    /// Its first sample.
    pub first: usize,
    /// The segment; `None` for a steady run shorter than the minimum (dropped).
    pub segment: Option<Segment>,
    /// For a kept constant-attitude segment: `α`, the mean `C_{b(t)}^{b(0)}`
    /// and the largest `|ȳ|`.
    pub steady: Option<Steady>,
}

/// What the metrics of eqs. (29), (25), (10) take from a constant-attitude segment.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Steady {
    pub alpha: Vector3<f64>,
    pub mean_c_b_b0: Matrix3<f64>,
    pub max_abs_y: f64,
}

/// The masks, their run machines and the open segments.
#[derive(Debug, Clone)]
pub(crate) struct Classifier {
    pub th: Thresholds,
    transport: f64,
    g: f64,
    guard: usize,
    min_steady: usize,
    u_k: Vector3<f64>,
    last_rot: Option<usize>,
    rot_runs: Bridge,
    jerk_runs: Bridge,
    next_b: usize,
    open: [Option<SegAcc>; 3],
    pub segments: Vec<Segment>,
}

impl Classifier {
    /// Run queues of `cap` runs.
    pub fn new(cfg: &ObserveConfig, win: &Window, cap: usize) -> Self {
        let dts = win.dt;
        let h = win.half;
        let n = &cfg.noise;
        let gap = (cfg.merge_gap_s / dts).round() as usize;
        Self {
            th: Thresholds {
                rotation_radps: crate::detect::rotation_floor_radps(
                    n.gyro_bias_sigma_radps,
                    cfg.n_sigma,
                    win.sigma_mean(n.gyro_arw_rad_per_sqrt_s),
                ),
                jerk_mps3: cfg.n_sigma * win.sigma_rate(n.accel_vrw_mps_per_sqrt_s),
                window_s: win.window_s(),
            },
            transport: 1.05 / (WGS84_A_M * (1.0 - WGS84_F)) / cfg.position.lat_rad.cos(),
            g: odoins_strapdown::earth::normal_gravity_mps2(&cfg.position),
            guard: 2 * h + 1,
            min_steady: ((cfg.min_steady_s / dts).round() as usize).max(1),
            u_k: *cfg.nominal.mounting.forward_axis_b().as_vector() * cfg.nominal.k,
            last_rot: None,
            rot_runs: Bridge::new(gap, 0, cap),
            jerk_runs: Bridge::new(gap, 2 * h, cap),
            next_b: 0,
            open: [None; 3],
            segments: Vec::new(),
        }
    }

    /// Samples of the rotation guard (one window, `2h + 1`).
    pub fn guard(&self) -> usize {
        self.guard
    }
    /// The first sample stage 3 has not seen.
    pub fn next_jerk(&self) -> usize {
        self.next_b
    }
    /// Elements of the run queues.
    pub fn capacity(&self) -> usize {
        self.rot_runs.done.capacity() + self.jerk_runs.done.capacity()
    }

    /// The rotation flag of sample `m`, from its final average.
    pub fn rotation(&mut self, m: usize, r: &mut Record) {
        let th = self.th.rotation_radps + r.y.abs() * self.transport;
        let rot = r.omega.norm_squared() > th * th;
        r.rot = rot;
        if rot {
            self.last_rot = Some(m);
        }
        self.rot_runs.step(m, rot);
    }

    /// Stage 3: the near-rotation and jerk flags of sample `q`.
    pub fn jerk(&mut self, q: usize, r: &mut Record) {
        let near_rot = self.last_rot.is_some_and(|j| j + self.guard >= q);
        r.near_rot = near_rot;
        let floor = NUMERICAL_JERK_FLOOR_MPS3
            + self.g * r.y.abs() * self.transport
            + 2.1 * WGS84_OMEGA_IE_RADPS * r.y_dot.abs();
        let th = self.th.jerk_mps3 + floor;
        let jerk = !near_rot && r.f_dot.norm_squared() > th * th;
        self.jerk_runs.step(q, jerk);
        self.next_b = q + 1;
    }

    /// Every rotation flag is final: close the open rotation run.
    pub fn end_rotation(&mut self) {
        self.rot_runs.close();
    }
    /// Every jerk flag is final: close the open jerk run.
    pub fn end_jerk(&mut self) {
        self.jerk_runs.close();
    }

    /// Stage 4: whether sample `c` is in a TYPE1, steady, TYPE3 run (indexed by `K_T*`).
    pub fn membership(&mut self, c: usize, r: &Record) -> [bool; 3] {
        let in_t3 = self.rot_runs.contains(c);
        let in_t1 = self.jerk_runs.contains(c);
        let steady = !r.near_rot && !in_t1;
        [in_t1, steady, in_t3]
    }

    pub fn is_open(&self, k: usize) -> bool {
        self.open[k].is_some()
    }
    pub fn start(&mut self, k: usize, c: usize) {
        self.open[k] = Some(SegAcc::new(c));
    }
    pub fn add(&mut self, k: usize, r: &Record, c_b_b0: &Matrix3<f64>) {
        if let Some(acc) = self.open[k].as_mut() {
            acc.add(k, r, c_b_b0);
        }
    }
    /// Whether the open steady run has just reached the minimum length.
    pub fn steady_reached_minimum(&self) -> bool {
        self.open[K_T2].is_some_and(|a| a.count == self.min_steady)
    }

    /// Closes the open segment of kind `k` at `end` (one past its last sample).
    pub fn close(&mut self, k: usize, end: usize, dt: f64) -> Option<Closed> {
        let acc = self.open[k].take()?;
        let kind = KINDS[k];
        if kind == SegmentKind::Type2 && acc.count < self.min_steady {
            return Some(Closed {
                first: acc.first,
                segment: None,
                steady: None,
            });
        }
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
        self.segments.push(seg);
        Some(Closed {
            first: acc.first,
            segment: Some(seg),
            steady: alpha.map(|alpha| Steady {
                alpha,
                mean_c_b_b0: acc.sum_c / nf,
                max_abs_y: acc.max_abs_y,
            }),
        })
    }

    /// The segments in time order, with the TYPE2 excitations.
    pub fn finish(&mut self) {
        self.segments
            .sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        type2_excitation(&mut self.segments);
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
