//! Compensation of the odometer latency measured in the data (issue 13, item 3).
//!
//! The first pass measures the odometer–IMU time offset
//! ([`odoins_observe::timing::OffsetEstimator`], `input.odo_offset_estimated`,
//! after any declared `--odo-delay-s`). When it is significant
//! ([`significant`]: beyond 3σ **and** beyond [`MIN_COMPENSATED_OFFSET_S`], 10 ms,
//! the offset the `odometer_timing` check tolerates)
//! and compensation is on ([`crate::settings::Settings::compensate_odo_offset`]),
//! every later pass reads the drive through [`ShiftedOdometer`], which moves the
//! odometer stream earlier by the estimate, and the report says so in
//! `input.odo_offset_applied` ([`OdoOffsetApplied`]).
//!
//! # The shift
//!
//! The estimator pairs the odometer's speed difference `v_k − v_{k−N}` with the IMU's
//! Δv over samples `k−N+1..k`. A grid sample's speed is the **mean over its interval**
//! `(t_{k−1}, t_k]` (the trapezoid of the readings at its ends, or Δdistance/dt), centred
//! half a sample before `t_k`, so on a perfectly timed drive the estimator reads
//! `dt/2` late (5 ms at 100 Hz; see the `timing` module doc). The latency of the
//! interval means, which is what the filter consumes, is therefore
//! `τ = offset − dt/2`, and the shifted stream is
//!
//! `v'_k = v(k + τ/dt)`, linearly interpolated between the two neighbouring grid
//! samples (exact for a whole-sample shift).
//!
//! The last `⌈τ/dt⌉` samples of a late odometer (the first ones of an early one) have
//! no reading to take the speed from and carry none ([`Sample::without_odometer`]):
//! the drive keeps its length and the filter propagates through them.
//!
//! # Honesty about what is left
//!
//! The shift is known to `σ_offset` only. A residual time error `δt` is a speed error
//! `a·δt` at longitudinal acceleration `a`, so the odometer's speed σ becomes
//! `√(σ_v² + (a_rms·σ_offset)²)` with `a_rms` the RMS of the (per stretch centred)
//! acceleration the estimator matched ([`TimeOffset::accel_rms_mps2`]). That error is
//! correlated over the drive, not white; as white noise it is under-counted, which is
//! why it is reported (`odo_speed_sigma_added_mps`) and why a second pass re-measures
//! the offset of the shifted stream (`residual`, used by the `odometer_timing` check).
//!
//! # When not to shift
//!
//! A non-significant offset is left alone, so a well-timed drive is processed bit
//! for bit as before (the figures do not move). `--no-odo-offset-compensation` (or
//! [`crate::settings::Settings::compensate_odo_offset`] = false) only reports, as
//! before this module existed; a declared `--odo-delay-s` does **not** switch the
//! compensation off: the estimate is then of the residual, and a significant
//! residual means the declaration is off.
//!
//! ```
//! use odoins::latency::significant;
//! use odoins_observe::timing::TimeOffset;
//!
//! let late = TimeOffset { offset_s: 0.055, sigma_s: 0.005, correlation: 0.99, moving_s: 400.0, accel_rms_mps2: 0.4 };
//! // 100 Hz: 55 ms raw is a 50 ms latency of the interval means.
//! assert!((significant(&late, 0.01).expect("significant") - 0.05).abs() < 1e-12);
//! let clean = TimeOffset { offset_s: 0.006, ..late };
//! assert!(significant(&clean, 0.01).is_none());
//! ```

use odoins_observe::timing::{OffsetEstimator, TimeOffset};
use odoins_odometer::Sample;
use serde::{Deserialize, Serialize};

use crate::io::{DriveInfo, DriveSource};
use crate::pipeline::PipelineError;

/// `input.odo_offset_applied`: the shift the pipeline applied to the odometer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdoOffsetApplied {
    /// The latency removed (s; positive: the odometer was late and was moved
    /// earlier): `offset_s − dt/2` of `input.odo_offset_estimated`.
    pub applied_s: f64,
    /// 1σ of `applied_s` (s): the estimate's.
    pub sigma_s: f64,
    /// Speed σ added in quadrature to the odometer noise for it (m/s):
    /// `accel_rms_mps2 · sigma_s`.
    pub odo_speed_sigma_added_mps: f64,
    /// The offset measured again on the shifted stream (same convention as
    /// `input.odo_offset_estimated`: about `dt/2` when the shift is right).
    pub residual: Option<TimeOffset>,
}

/// Smallest latency of the interval means (s) that is removed: the offset the
/// `odometer_timing` check tolerates ([`crate::measured::MAX_ODO_OFFSET_S`]).
/// It was 30 ms while the estimator read a wheel's lever arm as latency (up to
/// 22.2 ms at σ 3.4 ms on 50 well-timed drives with truths drawn from the
/// priors; shifting by those estimates made seeds 11 and 27 diverge). With the
/// lever-arm regressors (`odoins_observe::timing`) the same 50 drives read at
/// most 4.4 ms (1.33σ), and 15, 20, 25 and 50 ms latencies on 12 drives (6
/// drawn, 6 fixed truths) are all shifted, every run `ok`, worst error 3.0σ
/// (the same seed's roll is 2.99σ without latency). With the estimator's
/// rotation guard and wide peak fit (its module doc) the 50 drives read at
/// most 2.25 ms (0.62σ), and 50 MEMS drives (`mems_gnss.toml`, truths drawn)
/// −0.04 ± 2.76 ms at σ 3.02 ms, worst 9.7 ms (3.2σ), none shifted.
pub const MIN_COMPENSATED_OFFSET_S: f64 = 0.01;

/// The latency (s) of the interval means to remove, or `None` when the measured
/// offset is not significant: within 3σ or within [`MIN_COMPENSATED_OFFSET_S`]
/// (after the `dt/2` of the interval means).
pub fn significant(o: &TimeOffset, dt_s: f64) -> Option<f64> {
    let tau = o.offset_s - 0.5 * dt_s;
    (tau.is_finite()
        && o.sigma_s.is_finite()
        && tau.abs() > 3.0 * o.sigma_s
        && tau.abs() > MIN_COMPENSATED_OFFSET_S
        && tau.abs() > crate::measured::MAX_ODO_OFFSET_S)
        .then_some(tau)
}

/// The speed σ (m/s) a residual time error of `o.sigma_s` adds.
pub fn added_speed_sigma_mps(o: &TimeOffset) -> f64 {
    (o.accel_rms_mps2 * o.sigma_s).abs()
}

/// A drive whose odometer is moved earlier by `shift_s` (the IMU untouched); see
/// the module doc.
pub struct ShiftedOdometer<'a> {
    inner: &'a dyn DriveSource<PipelineError>,
    /// The shift in samples (may be fractional or negative).
    lag: f64,
}

impl<'a> ShiftedOdometer<'a> {
    /// `inner` with its odometer moved earlier by `shift_s` (s).
    pub fn new(inner: &'a dyn DriveSource<PipelineError>, shift_s: f64) -> Self {
        let dt = inner.info().interval.seconds();
        Self {
            inner,
            lag: shift_s / dt,
        }
    }
}

/// The speed at fractional index `x` from the samples held (`base`: index of
/// `held[0]`), `None` outside them or next to a sample without odometer.
fn speed_at(held: &std::collections::VecDeque<Sample>, base: usize, x: f64) -> Option<f64> {
    let lo = x.floor();
    if lo < base as f64 {
        return None;
    }
    let i = lo as usize - base;
    let f = x - lo;
    let a = held.get(i)?.odometer()?;
    if f == 0.0 {
        return Some(a);
    }
    let b = held.get(i + 1)?.odometer()?;
    Some(a + f * (b - a))
}

impl DriveSource<PipelineError> for ShiftedOdometer<'_> {
    fn info(&self) -> DriveInfo {
        self.inner.info()
    }

    fn pass(
        &self,
        take: usize,
        f: &mut dyn FnMut(&Sample) -> Result<(), PipelineError>,
    ) -> Result<(), PipelineError> {
        let n = self.info().samples.min(take);
        // Samples read ahead of the one emitted, and kept behind it.
        let ahead = self.lag.max(0.0).ceil() as usize + 1;
        let behind = (-self.lag).max(0.0).ceil() as usize + 1;
        let mut held = std::collections::VecDeque::<Sample>::with_capacity(ahead + behind + 2);
        let mut base = 0usize;
        let mut next = 0usize;
        let lag = self.lag;
        let mut emit = |held: &std::collections::VecDeque<Sample>,
                        base: usize,
                        k: usize|
         -> Result<(), PipelineError> {
            // `with_odometer` keeps the reader's bridge mark of an IMU gap.
            let s = held[k - base].with_odometer(speed_at(held, base, k as f64 + lag))?;
            f(&s)
        };
        self.inner
            .pass(take.saturating_add(ahead), &mut |s: &Sample| {
                held.push_back(*s);
                let last = base + held.len() - 1;
                // Emit every sample whose interpolation partners have arrived.
                while next < n && next + ahead <= last {
                    emit(&held, base, next)?;
                    next += 1;
                }
                while base + behind < next && held.len() > 1 {
                    held.pop_front();
                    base += 1;
                }
                Ok(())
            })?;
        while next < n && next < base + held.len() {
            emit(&held, base, next)?;
            next += 1;
        }
        Ok(())
    }
}

/// The offset of `drive` measured again (the residual after a shift).
pub fn remeasure(
    drive: &dyn DriveSource<PipelineError>,
) -> Result<Option<TimeOffset>, PipelineError> {
    let mut est = OffsetEstimator::new(drive.info().interval);
    drive.pass(usize::MAX, &mut |s| {
        est.push(s);
        Ok(())
    })?;
    Ok(est.finish())
}

#[cfg(test)]
mod tests {
    use odoins_strapdown::ImuIncrement;

    use super::*;
    use crate::io::Drive;

    fn drive(n: usize) -> Drive {
        Drive {
            rate_hz: 100.0,
            t0_s: 0.0,
            imu: (0..n)
                .map(|i| ImuIncrement {
                    dtheta_b: odoins_attitude::Vec3::new(i as f64, 0.0, 0.0),
                    dv_b: odoins_attitude::Vec3::new(0.0, 0.0, 0.098),
                })
                .collect(),
            odo_speed_mps: (0..n).map(|i| i as f64).collect(),
            imu_resampled: false,
            odo_resampled: false,
            odo_speed_noise: odoins_filter::SpeedNoise::White,
        }
    }

    fn collect(d: &dyn DriveSource<PipelineError>, take: usize) -> Vec<Sample> {
        let mut v = Vec::new();
        d.pass(take, &mut |s| {
            v.push(*s);
            Ok(())
        })
        .expect("pass");
        v
    }

    #[test]
    fn the_odometer_moves_by_the_shift_and_the_imu_stays() {
        let d = drive(50);
        for (shift_s, take) in [
            (0.03, usize::MAX),
            (0.025, 20),
            (-0.02, usize::MAX),
            (0.0, 7),
        ] {
            let s = ShiftedOdometer::new(&d, shift_s);
            let got = collect(&s, take);
            assert_eq!(got.len(), 50.min(take), "shift {shift_s}");
            for (k, g) in got.iter().enumerate() {
                // The IMU of sample k is still sample k's.
                assert_eq!(g.imu().dtheta_b.x(), k as f64);
                let x = k as f64 + shift_s / 0.01;
                match g.odometer() {
                    Some(v) => assert!((v - x).abs() < 1e-9, "shift {shift_s} k {k}: {v}"),
                    // Only past the ends of the odometer stream.
                    None => assert!(!(0.0..=49.0).contains(&x), "shift {shift_s} k {k}"),
                }
            }
        }
    }

    #[test]
    fn only_a_significant_offset_is_applied() {
        let o = TimeOffset {
            offset_s: 0.055,
            sigma_s: 0.005,
            correlation: 0.99,
            moving_s: 400.0,
            accel_rms_mps2: 0.4,
        };
        assert!((significant(&o, 0.01).expect("50 ms") - 0.05).abs() < 1e-12);
        // Beyond 10 ms but within 3σ.
        let wide = TimeOffset { sigma_s: 0.02, ..o };
        assert!(significant(&wide, 0.01).is_none());
        // Beyond 3σ but within 10 ms (the dt/2 of the interval means removed).
        let small = TimeOffset {
            offset_s: 0.014,
            sigma_s: 0.001,
            ..o
        };
        assert!(significant(&small, 0.01).is_none());
        let beyond = TimeOffset {
            offset_s: 0.024,
            sigma_s: 0.001,
            ..o
        };
        assert!((significant(&beyond, 0.01).expect("19 ms") - 0.019).abs() < 1e-12);
        let early = TimeOffset {
            offset_s: -0.03,
            ..o
        };
        assert!((significant(&early, 0.01).expect("early") + 0.035).abs() < 1e-12);
        assert!((added_speed_sigma_mps(&o) - 0.002).abs() < 1e-12);
    }
}
