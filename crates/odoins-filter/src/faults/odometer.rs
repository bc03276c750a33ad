//! The odometer stage of the [`FaultScreen`](super::FaultScreen): the
//! IMU-propagated speed reference, the residual test and the stretches.

use std::collections::VecDeque;

use odoins_attitude::units::STANDARD_GRAVITY_MPS2;
use odoins_odometer::Sample;

use super::{FaultEvent, FaultKind, Limits};

#[derive(Debug, Clone, Copy)]
pub(super) struct Slot {
    /// As it entered the stage.
    sample: Sample,
    index: u64,
    /// Odometer minus reference (NaN without a reading).
    residual_mps: f64,
    excluded: bool,
    /// The reference (speed, gravity term) propagated over this sample,
    /// before its reading pulled it: where a fault found later restarts it.
    propagated: (f64, f64),
}

impl Slot {
    pub(super) fn released(self) -> Sample {
        if self.excluded {
            self.sample.excluding_odometer()
        } else {
            self.sample
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct OpenFault {
    start: u64,
    detected: u64,
    threshold: f64,
    max_abs_e: f64,
    /// Start of the current run of agreeing readings (not yet in the stats).
    agree_from: Option<u64>,
    min_mps: f64,
    max_mps: f64,
    all_zero: bool,
}

impl OpenFault {
    fn add(&mut self, slot: &Slot) {
        if let Some(y) = slot.sample.odometer() {
            self.min_mps = self.min_mps.min(y);
            self.max_mps = self.max_mps.max(y);
            self.all_zero &= y == 0.0;
            self.max_abs_e = self.max_abs_e.max(slot.residual_mps.abs());
        }
    }
}

#[derive(Debug, Clone, Default)]
pub(super) struct OdoStage {
    pub(super) buf: VecDeque<Slot>,
    pub(super) next_index: u64,
    pub(super) initialised: bool,
    pub(super) since_init: usize,
    pub(super) v_ref_mps: f64,
    pub(super) c_mps2: f64,
    pub(super) omega_f: [f64; 3],
    pub(super) lever_allow_mps2: f64,
    /// Bound on the error of `c` from the gyro bias (m/s²): grows by
    /// `g n σ_bg` per second, decays with `τ_c` while `c` is adapted.
    pub(super) c_drift_allow_mps2: f64,
    /// Inside a fault, the integral of `c_drift_allow_mps2` since its start
    /// (m/s): the bias's share of the IMU-only reference's drift.
    pub(super) v_drift_allow_mps: f64,
    /// Slow mean of the trusted residuals: the level a fault departs from.
    pub(super) e_base_mps: f64,
    /// First sample after the last fault (its readings are trusted again).
    trusted_from: u64,
    /// `(v_ref, c)` after the last propagation, before the pull.
    propagated: (f64, f64),
    fault: Option<OpenFault>,
}

impl OdoStage {
    pub(super) fn push(
        &mut self,
        s: Sample,
        lim: &Limits,
        events: &mut Vec<FaultEvent>,
    ) -> Option<Sample> {
        let index = self.next_index;
        self.next_index += 1;
        let e = self.step(&s, lim);
        self.buf.push_back(Slot {
            sample: s,
            index,
            residual_mps: e.unwrap_or(f64::NAN),
            excluded: self.fault.is_some(),
            propagated: self.propagated,
        });
        if let Some(e) = e {
            self.test(index, e, lim, events);
        }
        if self.buf.len() > lim.delay {
            self.buf.pop_front().map(Slot::released)
        } else {
            None
        }
    }

    /// Propagates the reference over `s`; the residual of its reading, if any.
    pub(super) fn step(&mut self, s: &Sample, lim: &Limits) -> Option<f64> {
        let dt = lim.dt_s;
        let inc = s.imu();
        let w = inc.dtheta_b.to_array();
        let mut wdot2 = 0.0;
        let mut w2 = 0.0;
        for (wf, wi) in self.omega_f.iter_mut().zip(w) {
            let old = *wf;
            *wf += lim.omega_smooth * (wi / dt - old);
            wdot2 += ((*wf - old) / dt).powi(2);
            w2 += wf.powi(2);
        }
        let allow = lim.lever_m * (w2 + wdot2.sqrt());
        self.lever_allow_mps2 = allow.max(self.lever_allow_mps2 * lim.lever_decay);
        if !self.initialised {
            let y = s.odometer()?;
            self.initialised = true;
            self.v_ref_mps = y;
            // Assumes no acceleration at the first reading; the warm-up covers it.
            self.c_mps2 = inc.dv_b.y() / dt;
            self.propagated = (self.v_ref_mps, self.c_mps2);
            return Some(0.0);
        }
        self.since_init += 1;
        self.v_ref_mps += inc.dv_b.y() - self.c_mps2 * dt;
        self.c_mps2 += STANDARD_GRAVITY_MPS2 * inc.dtheta_b.x();
        self.propagated = (self.v_ref_mps, self.c_mps2);
        // The gyro bias makes `c` drift at `g b_x` until the adaptation
        // removes it (module doc, "Gyro bias").
        self.c_drift_allow_mps2 += lim.c_drift_mps3 * dt;
        if self.fault.is_some() {
            self.v_drift_allow_mps += self.c_drift_allow_mps2 * dt;
        }
        let y = s.odometer()?;
        let e = y - self.v_ref_mps;
        if self.fault.is_none() {
            self.v_ref_mps += e * dt / lim.tau_v;
            // In a turn the residual is mostly lever-arm acceleration, which
            // must not be taken for gravity or bias. The gyro's white noise
            // alone puts `lever_noise_mps2` into the allowance (through ω̇);
            // it is no turn, and a MEMS gyro's would otherwise keep the
            // adaptation off for good.
            if lim.tau_v * (self.lever_allow_mps2 - lim.lever_noise_mps2) <= 0.25 * lim.odo_base_mps
            {
                self.c_mps2 -= e * dt / (lim.tau_v * lim.tau_c);
                self.c_drift_allow_mps2 -= self.c_drift_allow_mps2 * dt / lim.tau_c;
            }
            self.e_base_mps += lim.base_smooth * (e - self.e_base_mps);
        }
        Some(e)
    }

    /// The start test's threshold (m/s): the base, the turn allowance and the
    /// gyro bias's share of the reference's lag, `τ_v` times their accelerations.
    pub(super) fn threshold_mps(&self, lim: &Limits) -> f64 {
        lim.odo_base_mps + lim.tau_v * (self.lever_allow_mps2 + self.c_drift_allow_mps2)
    }

    fn test(&mut self, index: u64, e: f64, lim: &Limits, events: &mut Vec<FaultEvent>) {
        let thr = self.threshold_mps(lim);
        let Some(mut f) = self.fault else {
            if self.since_init < lim.warmup || e.abs() <= thr {
                return;
            }
            // Date the onset back over the samples still in the delay line,
            // to where the residual left its level.
            let quiet = 0.25 * thr;
            let mut start = index;
            for slot in self.buf.iter().rev().skip(1) {
                // Not back into the last fault: its residuals are its own.
                if slot.index < self.trusted_from {
                    break;
                }
                if slot.residual_mps.is_finite()
                    && (slot.residual_mps - self.e_base_mps).abs() <= quiet
                {
                    break;
                }
                start = slot.index;
            }
            // A ramp (an odometer stuck while the speed changes) crossed the
            // quiet level after its onset: extrapolate it back linearly.
            let first = self.buf.front().map_or(index, |s| s.index);
            let q = self.buf[(start - first) as usize].residual_mps - self.e_base_mps;
            let d = e - self.e_base_mps;
            if start < index && d.abs() > q.abs() && q * d > 0.0 {
                let back = (index - start) as f64 * q.abs() / (d.abs() - q.abs());
                start = start
                    .saturating_sub(back.round() as u64)
                    .max(first)
                    .max(self.trusted_from.min(start));
            }
            let mut f = OpenFault {
                start,
                detected: index,
                threshold: thr,
                max_abs_e: 0.0,
                agree_from: None,
                min_mps: f64::INFINITY,
                max_mps: f64::NEG_INFINITY,
                all_zero: true,
            };
            for slot in self.buf.iter_mut().filter(|s| s.index >= start) {
                slot.excluded = true;
                f.add(slot);
            }
            // The readings since the start were faulty but pulled the
            // reference towards them (for a stuck odometer found after 1–2 s,
            // by most of the threshold): restart it where the fault began
            // and run it on the IMU alone up to here.
            let mut it = self.buf.iter().filter(|s| s.index >= start);
            if let Some(first_slot) = it.next() {
                let (mut v, mut c) = first_slot.propagated;
                for slot in it {
                    let inc = slot.sample.imu();
                    v += inc.dv_b.y() - c * lim.dt_s;
                    c += STANDARD_GRAVITY_MPS2 * inc.dtheta_b.x();
                }
                self.v_ref_mps = v;
                self.c_mps2 = c;
            }
            self.fault = Some(f);
            // From the dated start the reference has run on its own.
            self.v_drift_allow_mps = self.c_drift_allow_mps2 * (index - start) as f64 * lim.dt_s;
            return;
        };
        let elapsed_s = (index - f.start) as f64 * lim.dt_s;
        let thr_end = 0.5 * thr + lim.drift_mps2 * elapsed_s + self.v_drift_allow_mps;
        if e.abs() <= thr_end {
            let from = *f.agree_from.get_or_insert(index);
            if (index - from + 1) as usize >= lim.confirm {
                self.fault = None;
                // The odometer agrees again, up to the IMU-only stretch's
                // drift that the end test allows: restart the reference on
                // it, or that drift (up to the end threshold, above the start
                // one) would fire a new fault at once.
                self.v_ref_mps += e;
                self.trusted_from = from;
                self.end_fault(f, from, lim, events);
                return;
            }
        } else {
            let from = f.agree_from.take().unwrap_or(index);
            for slot in self.buf.iter().filter(|s| s.index >= from) {
                f.add(slot);
            }
        }
        self.fault = Some(f);
    }

    /// Ends fault `f` before sample `end`, restoring the readings from there on.
    fn end_fault(&mut self, f: OpenFault, end: u64, lim: &Limits, events: &mut Vec<FaultEvent>) {
        for slot in self.buf.iter_mut().filter(|s| s.index >= end) {
            slot.excluded = false;
        }
        let kind = if f.all_zero {
            FaultKind::OdometerDropout
        } else if f.max_mps - f.min_mps <= lim.odo_sigma_mps {
            FaultKind::OdometerStuck
        } else {
            FaultKind::WheelSlip
        };
        let last = end.saturating_sub(1).max(f.start);
        events.push(FaultEvent {
            kind,
            start_s: f.start as f64 * lim.dt_s,
            end_s: last as f64 * lim.dt_s,
            magnitude: f.max_abs_e,
            threshold: f.threshold,
            detected_s: f.detected as f64 * lim.dt_s,
            samples: end - f.start,
        });
    }

    pub(super) fn close_open_fault(&mut self, lim: &Limits, events: &mut Vec<FaultEvent>) {
        if let Some(f) = self.fault.take() {
            let end = f.agree_from.unwrap_or(self.next_index);
            self.end_fault(f, end, lim, events);
        }
    }
}
