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

mod classifier;
mod local;
mod smoother;
mod stacks;

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::Dcm;
use odoins_attitude::frame::{B, B0};
use odoins_odometer::{Sample, indistinguishable_set};
use odoins_strapdown::SampleInterval;

use crate::config::ObserveConfig;
use crate::detect::Segment;
use crate::error::ObserveError;
use crate::pwcs::{LocalCheck, piece_samples};
use crate::report::ObservabilityReport;
use crate::signals::Window;
use crate::verdict::{compare, verdicts};
use classifier::Classifier;
use local::LocalRuns;
#[cfg(test)]
pub(crate) use smoother::Record;
use smoother::Smoother;
use stacks::MetricStacks;

/// Longest stretch of the first constant-attitude segment averaged for the
/// coarse attitude of the PWCS linearisation (s). Beyond a few tens of
/// seconds the gyrocompass heading is limited by the gyro bias, not by the
/// averaging time, for every IMU this crate targets.
pub const COARSE_MAX_S: f64 = 120.0;

/// The streaming observability analysis: push one [`Sample`] per sample
/// interval, then [`Self::finish`].
///
/// Memory is bounded by the configuration (ring buffers of a few smoothing
/// windows plus the merge gap, one PWCS piece, at most
/// [`COARSE_MAX_S`]`/pwcs_piece_s` pieces waiting for the coarse attitude,
/// 3×3 and 19×19 triangular factors); only the list of detected segments
/// grows, and it is part of the output.
#[derive(Debug, Clone)]
pub struct StreamingAnalyser {
    cfg: ObserveConfig,
    /// Gravity at the drive's position (m/s²).
    g: f64,
    /// Samples the smoothing needs at least.
    needed: usize,
    /// Lag of stage 4 behind stage 3 (samples): the merge gap plus one window.
    lag_c: usize,
    smoother: Smoother,
    classifier: Classifier,
    stacks: MetricStacks,
    local: LocalRuns,
    /// `C_{b(c)}^{b(0)}` of the next sample `c` of stage 4.
    c_b_b0: Matrix3<f64>,
    next_c: usize,
    #[cfg(test)]
    pub(crate) tap: Vec<Record>,
}

impl StreamingAnalyser {
    /// An analyser for samples `dt` apart.
    pub fn new(dt: SampleInterval, cfg: &ObserveConfig) -> Result<Self, ObserveError> {
        cfg.validate()?;
        let dts = dt.seconds();
        let win = Window::new(dts, cfg.smoothing_window_s);
        let h = win.half;
        let gap = (cfg.merge_gap_s / dts).round() as usize;
        let guard = 2 * h + 1;
        let lag_c = gap + 2 * h + 1;
        let cap = h + guard + lag_c + 2;
        let coarse_max = ((COARSE_MAX_S / dts).round() as usize).max(1);
        Ok(Self {
            cfg: *cfg,
            g: odoins_strapdown::earth::normal_gravity_mps2(&cfg.position),
            needed: (4.0 * cfg.smoothing_window_s / dts).ceil() as usize + 4,
            lag_c,
            smoother: Smoother::new(win, cap),
            classifier: Classifier::new(cfg, &win, cap),
            stacks: MetricStacks::default(),
            local: LocalRuns::new(piece_samples(cfg, dts), coarse_max, dts),
            c_b_b0: Matrix3::identity(),
            next_c: 0,
            #[cfg(test)]
            tap: Vec::new(),
        })
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.smoother.samples()
    }

    /// Total capacity, in elements, of every internal buffer except the
    /// output list of segments: constant for a configuration, whatever the
    /// number of samples pushed (the memory bound made measurable).
    pub fn buffered_samples(&self) -> usize {
        self.smoother.capacity() + self.classifier.capacity() + self.local.capacity()
    }

    /// Takes the next sample: the IMU increment over one interval and the
    /// odometer's mean speed over the same interval.
    pub fn push(&mut self, sample: &Sample) {
        let k = self.smoother.take(sample);
        // Keep the raw increment for the attitude integration downstream.
        let dtheta = *sample.imu().dtheta_b.as_vector();
        let h = self.smoother.win.half;
        if k >= h {
            self.average(k - h, Some(dtheta));
        } else {
            self.smoother.record_mut(k).dtheta = dtheta;
        }
    }

    /// Sample `m`'s moving average and rotation flag, then the later stages
    /// that became due (`dtheta_newest`: `None` once the stream has ended).
    fn average(&mut self, m: usize, dtheta_newest: Option<Vector3<f64>>) {
        let r = self.smoother.average(m, dtheta_newest);
        self.classifier.rotation(m, r);
        if dtheta_newest.is_some() {
            let h = self.smoother.win.half;
            if m >= h {
                self.smoother.rate(m - h, None);
            }
            let guard = self.classifier.guard();
            if m >= guard {
                self.jerk(m - guard, true);
            }
        }
    }

    /// Stage 3 at sample `q`, then stage 4 if it is due and `then_classify`.
    fn jerk(&mut self, q: usize, then_classify: bool) {
        self.classifier.jerk(q, self.smoother.record_mut(q));
        if then_classify && q >= self.lag_c {
            self.classify(q - self.lag_c);
        }
    }

    /// Stage 4 at sample `c`: segment membership, the metric rows, the PWCS
    /// runs and the attitude integration.
    fn classify(&mut self, c: usize) {
        let r = self.smoother.record(c).load();
        #[cfg(test)]
        self.tap.push(r);
        let member = self.classifier.membership(c, &r);
        for (k, &is_member) in member.iter().enumerate() {
            match (is_member, self.classifier.is_open(k)) {
                (true, false) => {
                    self.classifier.start(k, c);
                    self.local.segment_started(k, c, &self.c_b_b0, &self.cfg);
                }
                (false, true) => self.close(k, c),
                _ => {}
            }
            self.classifier.add(k, &r, &self.c_b_b0);
        }
        let [in_t1, steady, in_t3] = member;
        self.stacks
            .sample(&r, in_t1, in_t3, self.smoother.win.dt.sqrt());
        let steady_start = steady && self.classifier.steady_reached_minimum();
        self.local
            .sample(&self.cfg, &r, c, &self.c_b_b0, steady_start);
        times_exp_skew(&mut self.c_b_b0, &r.dtheta);
        if c % 1024 == 1023 {
            self.c_b_b0 = Dcm::<B, B0>::from_matrix_unchecked(self.c_b_b0)
                .orthonormalized()
                .into_matrix();
        }
        self.next_c = c + 1;
    }

    /// Closes the open segment of kind `k` at `end` (one past its last sample).
    fn close(&mut self, k: usize, end: usize) {
        let Some(closed) = self.classifier.close(k, end, self.smoother.win.dt) else {
            return;
        };
        self.local.segment_closed(&closed, &self.cfg);
        if let Some(seg) = &closed.segment {
            self.stacks
                .segment(seg, closed.steady.as_ref(), &self.cfg, self.g);
        }
    }

    /// Flushes the tail with the shrunken windows of the end of the data.
    pub(crate) fn flush(&mut self) -> Result<(), ObserveError> {
        let n = self.samples();
        if n < self.needed {
            return Err(ObserveError::TooShort {
                samples: n,
                needed: self.needed,
            });
        }
        for m in self.smoother.next_average()..n {
            self.average(m, None);
        }
        self.classifier.end_rotation();
        for r in self.smoother.next_rate()..n {
            self.smoother.rate(r, Some(n));
        }
        // All rotation flags are final now; stage 4 waits for the jerk runs.
        for q in self.classifier.next_jerk()..n {
            self.jerk(q, false);
        }
        self.classifier.end_jerk();
        for c in self.next_c..n {
            self.classify(c);
        }
        for k in 0..3 {
            self.close(k, n);
        }
        self.classifier.finish();
        Ok(())
    }

    /// Only the segments (no metrics, verdicts or local check).
    pub fn finish_segments(mut self) -> Result<Vec<Segment>, ObserveError> {
        self.flush()?;
        Ok(self.classifier.segments)
    }

    /// Ends the stream and returns the report; [`ObserveError::TooShort`]
    /// when fewer samples came than the smoothing needs.
    pub fn finish(mut self) -> Result<ObservabilityReport, ObserveError> {
        self.flush()?;
        let n = self.samples();
        let segments = core::mem::take(&mut self.classifier.segments);
        let metrics = self
            .stacks
            .metrics(&segments, &self.cfg, &self.smoother.win)?;
        let verdicts = verdicts(&segments, &metrics, &self.cfg);
        // Without a constant-attitude segment to linearise from, the local
        // cross-check cannot run; the global analysis stands on its own.
        let local: Option<LocalCheck> = match self.local.finish(&self.cfg, n) {
            Some(run) => Some(
                run.stack
                    .finish(run.start as f64 * self.smoother.win.dt, run.notes)?,
            ),
            None => None,
        };
        let disagreements = match &local {
            Some(l) => compare(&verdicts, &metrics, l),
            None => vec![format!(
                "local cross-check not run: no constant-attitude segment in {n} samples \
                 to start its linearisation from"
            )],
        };
        Ok(ObservabilityReport {
            segments,
            thresholds: self.classifier.th,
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
