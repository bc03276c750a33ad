//! The padding of the pre-calibration's TYPE1 windows: each window is widened
//! into the constant-attitude data on either side of it ([`pad_windows`]), in
//! streaming form (`Padder`) for [`crate::PreCalibrator`].

use std::collections::VecDeque;

use nalgebra::Vector3;
use odoins_odometer::Sample;
use odoins_strapdown::SampleInterval;

/// Longest extension (s) of a TYPE1 window, on each side, into the
/// constant-attitude data around it (see [`pad_windows`]).
pub const MAX_PAD_S: f64 = 30.0;

/// Attitude change (rad, ≈ 4″) relative to the window's own mean rotation
/// rate at which the padding stops: below it, gravity in the body frame moves
/// by < 2e-4 m/s², far below what the fit resolves.
pub const PAD_ATTITUDE_TOL_RAD: f64 = 2e-5;

/// Extends each TYPE1 window into the constant-attitude stretches on either
/// side (up to [`MAX_PAD_S`], never into a neighbouring window).
///
/// Why: the fit eliminates one straight line in time per window, and inside a
/// bare 20 s speed ramp the speed profile is nearly such a line, so only its
/// small curvature informs `w`. The stationary or cruising stretches around
/// the ramp pin the line down, so the whole speed step informs `w`. The
/// attitude stays constant there, so eq. (20) still holds; the padding stops
/// as soon as the integrated gyro output departs from the window's mean rate
/// (Earth rate + drift, at constant attitude) by [`PAD_ATTITUDE_TOL_RAD`].
pub fn pad_windows(
    samples: &[Sample],
    dt: SampleInterval,
    windows: &[(usize, usize)],
) -> Vec<(usize, usize)> {
    let mut p = Padder::new(dt, windows.to_vec());
    for s in samples {
        p.push(s);
        if p.due() {
            while p.resolve(None).is_some() {}
            p.trim();
        }
    }
    while p.resolve(Some(samples.len())).is_some() {}
    p.out
}

/// The padding of [`pad_windows`] in streaming form: the windows are
/// resolved one at a time in order of their start, each as soon as its
/// padded end is known, from a buffer of the recent samples.
#[derive(Debug, Clone)]
pub(crate) struct Padder {
    pub(crate) max_pad: usize,
    pub(crate) windows: Vec<(usize, usize)>,
    /// Window indices sorted by start (stable).
    order: Vec<usize>,
    /// Rank in `order` of the next window to resolve.
    next: usize,
    /// Padded end of the previously resolved window (padding never crosses it).
    prev_end: usize,
    /// The next window's drift, padded start and forward scan so far.
    pending: Option<Pending>,
    pub(crate) buf: VecDeque<Sample>,
    /// Sample index of `buf[0]`.
    buf_start: usize,
    /// Samples pushed.
    pub(crate) n: usize,
    /// Padded windows, in the order given (unresolved ones as given).
    pub(crate) out: Vec<(usize, usize)>,
    /// [`Padder::resolve`] cannot succeed before this many samples.
    wake: usize,
    /// The earliest sample a window not yet resolved can need (see `keep_from`).
    keep: usize,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    drift_per_sample: Vector3<f64>,
    lo: usize,
    hi: usize,
    acc: Vector3<f64>,
}

impl Padder {
    pub(crate) fn new(dt: SampleInterval, windows: Vec<(usize, usize)>) -> Self {
        let mut order: Vec<usize> = (0..windows.len()).collect();
        order.sort_by_key(|&i| windows[i].0);
        let mut p = Self {
            max_pad: (MAX_PAD_S / dt.seconds()).round() as usize,
            out: windows.clone(),
            windows,
            order,
            next: 0,
            prev_end: 0,
            pending: None,
            buf: VecDeque::new(),
            buf_start: 0,
            n: 0,
            wake: 0,
            keep: 0,
        };
        p.keep = p.keep_from();
        p
    }

    /// Whether [`Padder::resolve`] may resolve a window now (it cannot
    /// before the next window's end, or, while its forward padding is being
    /// decided, before the next sample).
    pub(crate) fn due(&self) -> bool {
        self.n >= self.wake
    }

    fn advance(&mut self) {
        self.next += 1;
        self.keep = self.keep_from();
        self.wake = 0;
    }

    /// The earliest sample a window not yet resolved can need: its
    /// backward padding reaches at most `MAX_PAD_S` before its start (the
    /// windows come sorted by start, so the next one bounds all later ones).
    fn keep_from(&self) -> usize {
        self.order.get(self.next).map_or(usize::MAX, |&j| {
            self.windows[j].0.saturating_sub(self.max_pad)
        })
    }

    pub(crate) fn push(&mut self, sample: &Sample) {
        if self.buf.is_empty() && self.n < self.keep {
            // No window can need it (between windows nothing is held).
            self.n += 1;
            self.buf_start = self.n;
            return;
        }
        self.buf.push_back(*sample);
        self.n += 1;
    }

    fn dtheta(&self, i: usize) -> Vector3<f64> {
        *self.buf[i - self.buf_start].imu().dtheta_b.as_vector()
    }

    /// Samples `[lo, hi)`, which must still be buffered.
    pub(crate) fn samples(&self, lo: usize, hi: usize) -> impl Iterator<Item = &Sample> {
        self.buf.range(lo - self.buf_start..hi - self.buf_start)
    }

    /// Drops what no window can still need (see `keep_from`).
    pub(crate) fn trim(&mut self) {
        let keep = self.keep;
        while self.buf_start < keep && !self.buf.is_empty() {
            self.buf.pop_front();
            self.buf_start += 1;
        }
    }

    /// Resolves the next window if its padding is decided by the samples so
    /// far (`len`: the data have ended with this many samples). Returns
    /// `(index, lo, hi)` of a resolved window with data, and skips (resolves
    /// without returning) empty or out-of-range ones; `None` when it has to
    /// wait for more samples or all are resolved.
    pub(crate) fn resolve(&mut self, len: Option<usize>) -> Option<(usize, usize, usize)> {
        loop {
            let Some(&wi) = self.order.get(self.next) else {
                self.wake = usize::MAX;
                return None;
            };
            let (start, end) = self.windows[wi];
            let known_len = len.unwrap_or(usize::MAX);
            if start >= end || end > known_len {
                // No data to pad (or the data end first, which the caller
                // reports): a barrier for its neighbours' padding.
                if len.is_none() && self.n < end {
                    self.wake = end;
                    return None;
                }
                self.prev_end = self.prev_end.max(end.min(known_len));
                self.advance();
                continue;
            }
            if self.n < end {
                self.wake = end;
                return None;
            }
            let mut pd = match self.pending {
                Some(pd) => pd,
                None => {
                    let mut omega = Vector3::zeros();
                    for i in start..end {
                        omega += self.dtheta(i);
                    }
                    let drift_per_sample = omega / (end - start) as f64;
                    let (mut lo, mut acc) = (start, Vector3::zeros());
                    while lo > self.prev_end.max(start.saturating_sub(self.max_pad)) {
                        acc += self.dtheta(lo - 1) - drift_per_sample;
                        if departs(&acc) {
                            break;
                        }
                        lo -= 1;
                    }
                    Pending {
                        drift_per_sample,
                        lo,
                        hi: end,
                        acc: Vector3::zeros(),
                    }
                }
            };
            let next_start = self
                .order
                .get(self.next + 1)
                .map_or(known_len, |&j| self.windows[j].0.max(end));
            let bound = next_start.min(end + self.max_pad).min(known_len);
            let mut done = false;
            while pd.hi < bound {
                if pd.hi >= self.n {
                    break;
                }
                pd.acc += self.dtheta(pd.hi) - pd.drift_per_sample;
                if departs(&pd.acc) {
                    done = true;
                    break;
                }
                pd.hi += 1;
            }
            if !(done || pd.hi >= bound) {
                self.pending = Some(pd);
                self.wake = self.n + 1;
                return None;
            }
            self.pending = None;
            self.out[wi] = (pd.lo, pd.hi);
            self.prev_end = pd.hi;
            self.advance();
            return Some((wi, pd.lo, pd.hi));
        }
    }
}

/// Whether the integrated gyro output, less the window's own mean rate, has
/// left the constant attitude.
fn departs(acc: &Vector3<f64>) -> bool {
    acc.norm() > PAD_ATTITUDE_TOL_RAD
}

#[cfg(test)]
pub(crate) mod tests {
    use odoins_attitude::Vec3;
    use odoins_strapdown::ImuIncrement;
    use proptest::prelude::*;

    use super::*;

    /// The padding as one loop over the whole series, the oracle of the
    /// streaming [`Padder`].
    fn pad_windows_reference(
        imu: &[Sample],
        dt: SampleInterval,
        windows: &[(usize, usize)],
    ) -> Vec<(usize, usize)> {
        let max_pad = (MAX_PAD_S / dt.seconds()).round() as usize;
        let mut order: Vec<usize> = (0..windows.len()).collect();
        order.sort_by_key(|&i| windows[i].0);
        let mut out = windows.to_vec();
        let mut prev_end = 0usize;
        for (rank, &wi) in order.iter().enumerate() {
            let (start, end) = windows[wi];
            if start >= end || end > imu.len() {
                prev_end = prev_end.max(end.min(imu.len()));
                continue;
            }
            let next_start = order
                .get(rank + 1)
                .map_or(imu.len(), |&j| windows[j].0.max(end));
            let mut omega = Vector3::zeros();
            for m in &imu[start..end] {
                omega += m.imu().dtheta_b.as_vector();
            }
            let drift = omega / (end - start) as f64;
            let (mut lo, mut acc) = (start, Vector3::zeros());
            while lo > prev_end.max(start.saturating_sub(max_pad)) {
                acc += imu[lo - 1].imu().dtheta_b.as_vector() - drift;
                if departs(&acc) {
                    break;
                }
                lo -= 1;
            }
            let (mut hi, mut acc) = (end, Vector3::zeros());
            while hi < next_start.min(end + max_pad) {
                acc += imu[hi].imu().dtheta_b.as_vector() - drift;
                if departs(&acc) {
                    break;
                }
                hi += 1;
            }
            out[wi] = (lo, hi);
            prev_end = hi;
        }
        out
    }

    /// A still IMU (20 Hz, so the 30 s padding is 600 samples) with turns
    /// (bursts of rotation) at the given samples, the odometer reading 1 m/s.
    pub(crate) fn imu_with_turns(len: usize, turns: &[usize]) -> (Vec<Sample>, SampleInterval) {
        let dt = SampleInterval::from_hz(20.0).expect("rate");
        let mut imu =
            vec![
                ImuIncrement::from_rates(Vec3::new(1e-6, 2e-6, 3e-6), Vec3::new(0.0, 0.0, 9.8), dt);
                len
            ];
        for &t in turns {
            for m in imu.iter_mut().skip(t).take(5) {
                *m = ImuIncrement::from_rates(
                    Vec3::new(0.0, 0.0, 0.05),
                    Vec3::new(0.0, 0.0, 9.8),
                    dt,
                );
            }
        }
        let samples = imu
            .into_iter()
            .map(|m| Sample::new(m, 1.0).expect("finite"))
            .collect();
        (samples, dt)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Any windows — unsorted, overlapping, nested, empty, reversed —
        /// are padded exactly as the whole-series loop does.
        #[test]
        fn streaming_padding_equals_the_whole_series_loop(
            raw in proptest::collection::vec((0usize..3000, 0usize..1500), 0..6),
            turns in proptest::collection::vec(0usize..3000, 0..6),
        ) {
            let len = 3000;
            let (imu, dt) = imu_with_turns(len, &turns);
            let windows: Vec<(usize, usize)> = raw
                .iter()
                .map(|&(s, l)| if l % 7 == 0 { (s, s.saturating_sub(l)) } else { (s, (s + l).min(len)) })
                .collect();
            prop_assert_eq!(
                pad_windows(&imu, dt, &windows),
                pad_windows_reference(&imu, dt, &windows)
            );
        }

    }
}
