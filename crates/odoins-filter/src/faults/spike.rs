//! The spike stage of the [`FaultScreen`](super::FaultScreen): a median/MAD
//! test of each sample against its neighbours, and the bridge.

use std::collections::VecDeque;

use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_odometer::Sample;
use odoins_strapdown::ImuIncrement;

use super::{FaultEvent, FaultKind, Limits, MAD_TO_SIGMA};

fn channels(inc: &ImuIncrement) -> [f64; 6] {
    let [a, b, c] = inc.dtheta_b.to_array();
    let [d, e, f] = inc.dv_b.to_array();
    [a, b, c, d, e, f]
}

fn triad(c: &[f64; 6], first: usize) -> Vec3<B> {
    Vec3::new(c[first], c[first + 1], c[first + 2])
}

/// Median of a small slice, sorted in place.
fn median(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[derive(Debug, Clone)]
pub(super) struct SpikeStage {
    half: usize,
    /// Samples with their six channels.
    buf: VecDeque<(Sample, [f64; 6])>,
    /// Index of the next sample to leave the stage.
    next_out: u64,
    /// The last sample that left, cleaned.
    prev_clean: Option<[f64; 6]>,
    scratch: Vec<f64>,
}

impl SpikeStage {
    pub(super) fn new(half: usize) -> Self {
        Self {
            half,
            buf: VecDeque::with_capacity(2 * half + 1),
            next_out: 0,
            prev_clean: None,
            scratch: Vec::with_capacity(2 * half),
        }
    }

    pub(super) fn push(
        &mut self,
        s: Sample,
        lim: &Limits,
        events: &mut Vec<FaultEvent>,
    ) -> Option<Sample> {
        self.buf.push_back((s, channels(s.imu())));
        if self.buf.len() <= self.half {
            return None;
        }
        let out = if self.buf.len() == 2 * self.half + 1 {
            let o = self.test_middle(lim, events);
            self.buf.pop_front();
            o
        } else {
            // The first `h` samples: no full window yet.
            self.buf[self.buf.len() - self.half - 1].0
        };
        self.prev_clean = Some(channels(out.imu()));
        self.next_out += 1;
        Some(out)
    }

    /// The samples that have not left: the last `h` (all, on a drive
    /// shorter than that), untested.
    pub(super) fn drain(&mut self) -> Vec<Sample> {
        let n = self.buf.len();
        let left = self.half.min(n);
        self.buf.drain(n - left..).map(|(s, _)| s).collect()
    }

    /// Tests the middle sample of a full window; returns it, bridged if it spiked.
    fn test_middle(&mut self, lim: &Limits, events: &mut Vec<FaultEvent>) -> Sample {
        let h = self.half;
        let (mid, x) = self.buf[h];
        let mut flagged = [false; 6];
        let mut med = [0.0; 6];
        let mut thr = [0.0; 6];
        // Exact shortcut: the median lies between the neighbours' extremes, so
        // a channel within `floor` of all of them cannot fail.
        let mut lo = [f64::INFINITY; 6];
        let mut hi = [f64::NEG_INFINITY; 6];
        for (i, (_, c)) in self.buf.iter().enumerate() {
            if i != h {
                for ch in 0..6 {
                    lo[ch] = lo[ch].min(c[ch]);
                    hi[ch] = hi[ch].max(c[ch]);
                }
            }
        }
        for ch in 0..6 {
            let floor = lim.spike_floor[ch];
            if x[ch] - lo[ch] <= floor && hi[ch] - x[ch] <= floor {
                continue;
            }
            self.scratch.clear();
            self.scratch.extend(
                self.buf
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != h)
                    .map(|(_, (_, c))| c[ch]),
            );
            let m = median(&mut self.scratch);
            for v in &mut self.scratch {
                *v = (*v - m).abs();
            }
            let mad = median(&mut self.scratch);
            let t = (lim.spike_n * MAD_TO_SIGMA * mad).max(floor);
            med[ch] = m;
            thr[ch] = t;
            flagged[ch] = (x[ch] - m).abs() > t;
        }
        let k = self.next_out;
        let mut imu = *mid.imu();
        let next = self.buf[h + 1].1;
        let prev = self.prev_clean.unwrap_or(x);
        for (first, kind) in [(0, FaultKind::GyroSpike), (3, FaultKind::AccelSpike)] {
            if !flagged[first..first + 3].iter().any(|f| *f) {
                continue;
            }
            let mut bridged = [0.0; 6];
            let mut threshold: f64 = 0.0;
            for ch in first..first + 3 {
                // A neighbour that is itself an outlier is replaced by the median.
                let right = if thr[ch] > 0.0 && (next[ch] - med[ch]).abs() > thr[ch] {
                    med[ch]
                } else {
                    next[ch]
                };
                bridged[ch] = 0.5 * (prev[ch] + right);
                threshold = threshold.max(thr[ch]);
            }
            let new = triad(&bridged, first);
            let removed = (triad(&x, first) - new).norm();
            if first == 0 {
                imu.dtheta_b = new;
            } else {
                imu.dv_b = new;
            }
            let t = k as f64 * lim.dt_s;
            events.push(FaultEvent {
                kind,
                start_s: t,
                end_s: t,
                magnitude: removed,
                threshold,
                detected_s: t,
                samples: 1,
            });
        }
        if flagged.iter().any(|f| *f) {
            // Finite: means of finite values.
            mid.with_imu(imu).unwrap_or(mid)
        } else {
            mid
        }
    }
}
