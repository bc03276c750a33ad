//! Inertial-frame coarse alignment in motion (the paper's eqs. 24–29), with no
//! prior attitude.
//!
//! ## Method
//! Chain rule (eq. 26): `C_n^b(t) = C_{b(0)}^{b(t)} C_n^b(0) C_{n(t)}^{n(0)}`, with
//! `C_{b(t)}^{b(0)}` integrated from the gyro increments (eq. 27) and
//! `C_{n(t)}^{n(0)}` from `ω_in^n` (eq. 28): in the first pass `ω_ie^n` at the
//! known start location, in the later passes `ω_ie^n + ω_en^n` along the
//! odometer dead-reckoned track.
//!
//! Instead of eq. (29)'s derivative `ẏ` this uses the exact velocity (integrated)
//! identity. With `v^b = C_n^b v^n`,
//! `d/dt (C_b^{b(0)} v^b) = C_b^{b(0)} (v̇^b + ω_ib^b × v^b)` and
//! `f^b − (v̇^b + ω_ib^b × v^b) = C_n^b (ω_ie^n × v^n − g^n)`, so
//!
//! `V(t) := ∫₀ᵗ C_b^{b(0)} f^b dτ − (C_{b(t)}^{b(0)} v^b(t) − v^b(0))
//!        = C_{n(0)}^{b(0)} [ −∫₀ᵗ C_{n(τ)}^{n(0)} g^n dτ + ω_ie^{n} × ∫₀ᵗ C_{n(τ)}^{n(0)} v^n dτ ]`.
//!
//! (`ω_ie^n` is invariant under `C_{n(τ)}^{n(0)}`, a rotation about itself.) The
//! vehicle's own acceleration is cancelled by the odometer velocity
//! `v^b = k y C_m^b e₂` (eq. 16 without the lever-arm term: epochs are taken only
//! where the body is not rotating, so `ω_nb^b × l^b` vanishes). The vector pairs
//! `(−∫ C g, V)` at many epochs form Wahba's problem for `C_{n(0)}^{b(0)}`
//! (Lemma 1; `g` in the inertial frame traces a cone, so any two epochs are
//! non-collinear). The small Coriolis term `ω_ie × ∫ C v` (≈ 7e-4 m/s² at 10 m/s)
//! needs the attitude itself: it is added in a second pass with the first-pass
//! solution, which also dead-reckons the position so that `C_{n(t)}^{n(0)}`
//! includes the transport rate (see [`coarse_align`]'s passes); a third pass
//! repeats that with the second solution.
//!
//! A constant accelerometer bias enters `V` as `∫ C_b^{b(0)} dτ b_a`; it is
//! fitted jointly (alternating Wahba and linear least squares), since left in
//! it costs ~20′ of heading over 600 s.
//!
//! ## Accuracy
//! The level axes are limited by the accelerometer bias, `≈ b_a / g` (0.34′ for
//! 100 µg; the joint fit does better on a drive with turns). Heading is
//! gyrocompassing: its floor is `≈ ε_E / (ω_ie cos L)`, ~6.5′ for a 0.02 °/h
//! drift at 45.75° N; the EKF refines both (`tests/it/filter.rs` checks the
//! coarse result on the default drive against these floors).

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, B0, N, N0};
use odoins_attitude::{Dcm, NavAttitude, Vec3, VectorPair, rotation_vector_to_matrix, wahba};
use odoins_odometer::Sample;
use odoins_strapdown::earth::{earth_rate_n, gravity_n, position_rates, transport_rate_n};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::error::FilterError;

/// Body rate (rad/s) above which an epoch is not used (lever-arm term not negligible).
pub const MAX_EPOCH_RATE_RADPS: f64 = 2e-3;

/// Result of the inertial-frame coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoarseAlignment {
    /// `C_b^n` at the first epoch (t = 0, before increment 0).
    pub c_b_n0: Dcm<B, N>,
    /// The same as navigation angles.
    pub attitude0: NavAttitude,
    /// Vector pairs used.
    pub epochs_used: usize,
    /// Time span of data used (s).
    pub duration_s: f64,
}

/// Settings of the coarse alignment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CoarseConfig {
    /// Known location (latitude and height matter).
    pub location: Geodetic,
    /// Use data up to this increment index (exclusive); `None` = all.
    pub end_index: Option<usize>,
    /// Spacing of the vector-pair epochs (samples).
    pub epoch_every_samples: usize,
    /// Do not use epochs before this time (s): `V(t)` grows ∝ t, so the first
    /// seconds carry mostly noise.
    pub min_epoch_time_s: f64,
}

fn epoch_ok(i: usize, rate: f64, next_rate: Option<f64>, h: f64, cfg: &CoarseConfig) -> bool {
    let t = (i + 1) as f64 * h;
    (i + 1) % cfg.epoch_every_samples == 0
        && t >= cfg.min_epoch_time_s
        && rate < MAX_EPOCH_RATE_RADPS
        && next_rate.unwrap_or(0.0) < MAX_EPOCH_RATE_RADPS
}

/// One block of samples (≤ `COARSE_BLOCK_SAMPLES`, closed early at an
/// epoch or at the end of the data): what the navigation-frame part of a
/// pass needs. Everything here is independent of the pass's prior attitude,
/// so the body-frame integration runs once, not once per pass.
#[derive(Debug, Clone, Copy)]
struct Block {
    /// Σ over the block of the interval-mean b(0)-frame odometer velocity.
    v_b0_sum: Vector3<f64>,
    /// Samples in the block.
    n: usize,
    /// Whether the block ends at an epoch (then it owns the next `Epoch`).
    epoch: bool,
}

/// The prior-independent half of one vector pair.
#[derive(Debug, Clone, Copy)]
struct Epoch {
    /// `V(t)` in b(0): `∫ C_b^{b0} f dτ − (C_{b(t)}^{b0} v^b(t) − v^b(0))`.
    to: Vector3<f64>,
    /// `1/t²` (|V| grows ∝ t: equalise the epochs).
    weight: f64,
    /// `A(t) = ∫ C_b^{b0} dτ`: how a constant accelerometer bias enters V.
    a: Matrix3<f64>,
}

/// The streaming coarse alignment: push the IMU increments and odometer
/// speeds from the start of the data, then [`CoarseAligner::finish`].
///
/// The body-frame integration (`C_b^{b(0)}`, `∫ C_b^{b0} f`, the odometer
/// velocity in b(0)) runs once per sample as the data arrive; what the three
/// passes of the n-frame integration need is kept per block of
/// 10 samples (one block record per block, one epoch record per vector
/// pair), so [`CoarseAligner::finish`] solves the three passes
/// from those summaries without the samples. Memory: about
/// `end / 10` blocks of 5 words plus `end / epoch_every_samples`
/// epochs of 13 words — bounded by `end_index`; [`CoarseAligner::buffered_blocks`]
/// reports it. Samples after `end_index` are ignored, except the one at
/// `end_index` itself: an epoch's validity and its odometer speed look one
/// sample ahead.
#[derive(Debug, Clone)]
pub struct CoarseAligner {
    h: f64,
    k: f64,
    u: Vector3<f64>,
    cfg: CoarseConfig,
    /// Samples pushed (including ignored ones).
    pushed: usize,
    /// The last sample, waiting for its successor (the epoch test looks ahead).
    pending: Option<(Sample, f64)>,
    /// The last odometer speed the fault screen let through (m/s): an excluded
    /// reading is bridged by it, since this pass integrates the speed and a
    /// stretch read as 0 m/s would bias the velocity integral.
    held_odo_mps: f64,
    blocks: Vec<Block>,
    epochs: Vec<Epoch>,
    a_acc: Matrix3<f64>,
    c_b_b0: Matrix3<f64>,
    int_f: Vector3<f64>,
    v_b_0: Vector3<f64>,
    prev_dtheta: Vector3<f64>,
    block_v_b0: Vector3<f64>,
    block_n: usize,
    /// Samples processed (the index of the next one to process).
    processed: usize,
}

impl CoarseAligner {
    /// A coarse alignment with `k` and `u_b = C_m^b e₂` from the
    /// pre-calibration ([`crate::precal`]): they turn the odometer speed into
    /// the body velocity that cancels the vehicle's acceleration.
    pub fn new(
        dt: SampleInterval,
        k: f64,
        u_b: &Vec3<B>,
        cfg: &CoarseConfig,
    ) -> Result<Self, FilterError> {
        if cfg.epoch_every_samples == 0 {
            return Err(FilterError::InvalidConfig {
                field: "epoch_every_samples",
                value: 0.0,
            });
        }
        Ok(Self {
            h: dt.seconds(),
            k,
            u: *u_b.as_vector(),
            cfg: *cfg,
            pushed: 0,
            pending: None,
            held_odo_mps: 0.0,
            blocks: Vec::new(),
            epochs: Vec::new(),
            a_acc: Matrix3::zeros(),
            c_b_b0: Matrix3::identity(),
            int_f: Vector3::zeros(),
            v_b_0: Vector3::zeros(),
            prev_dtheta: Vector3::zeros(),
            block_v_b0: Vector3::zeros(),
            block_n: 0,
            processed: 0,
        })
    }

    /// Whether every sample the alignment uses (up to `end_index`, plus the
    /// one look-ahead sample) has been pushed; later pushes are ignored.
    pub fn is_complete(&self) -> bool {
        self.cfg.end_index.is_some_and(|e| self.pushed > e)
    }

    /// How many samples from the start the alignment uses: up to `end_index`
    /// and the one it looks ahead to (`usize::MAX` without an end).
    pub fn samples_needed(&self) -> usize {
        self.cfg
            .end_index
            .map_or(usize::MAX, |e| e.saturating_add(1))
    }

    /// Blocks and epochs held (see the type's doc for the bound).
    pub fn buffered_blocks(&self) -> usize {
        self.blocks.len() + self.epochs.len()
    }

    /// The next sample (increment `i` covers `(t_{i−1}, t_i]`; the speed is
    /// its interval mean).
    pub fn push(&mut self, sample: &Sample) -> Result<(), FilterError> {
        let index = self.pushed;
        self.pushed += 1;
        if self.cfg.end_index.is_some_and(|e| index > e) {
            return Ok(());
        }
        let speed = sample.odometer().unwrap_or(self.held_odo_mps);
        self.held_odo_mps = speed;
        if index == 0 {
            self.v_b_0 = self.u * (self.k * speed);
        }
        if let Some((prev, prev_speed)) = self.pending.take() {
            let is_last = self.cfg.end_index == Some(index);
            self.process(prev.imu(), prev_speed, Some(sample), is_last);
        }
        if !self.is_complete() {
            self.pending = Some((*sample, speed));
        }
        Ok(())
    }

    /// One sample of the body-frame integration; `next` is the following
    /// sample if there is one, `is_last` whether this sample ends the data used.
    fn process(&mut self, inc: &ImuIncrement, y: f64, next: Option<&Sample>, is_last: bool) {
        let (h, k, u) = (self.h, self.k, self.u);
        let i = self.processed;
        self.processed += 1;
        let dth = *inc.dtheta_b.as_vector();
        let dv = *inc.dv_b.as_vector();
        // Rotation (½ Δθ×Δv) compensation of the velocity increment.
        self.int_f += self.c_b_b0 * (dv + 0.5 * dth.cross(&dv));
        self.a_acc += self.c_b_b0 * h;
        // Trapezoid over the interval of the b(0)-frame odometer velocity.
        let v_b = u * (k * y);
        let c_start = self.c_b_b0;
        let coning = self.prev_dtheta.cross(&dth) / 12.0;
        self.c_b_b0 *= rotation_vector_to_matrix(&(dth + coning));
        self.prev_dtheta = dth;
        self.block_v_b0 += 0.5 * ((c_start + self.c_b_b0) * v_b);
        self.block_n += 1;
        let rate = inc.dtheta_b.norm() / h;
        let next_rate = next.map(|m| m.imu().dtheta_b.norm() / h);
        let epoch = epoch_ok(i, rate, next_rate, h, &self.cfg);
        if self.block_n == COARSE_BLOCK_SAMPLES || epoch || is_last {
            self.blocks.push(Block {
                v_b0_sum: self.block_v_b0,
                n: self.block_n,
                epoch,
            });
            self.block_v_b0 = Vector3::zeros();
            self.block_n = 0;
        }
        if epoch {
            let t = (i + 1) as f64 * h;
            // Odometer speed at the epoch: mean of the two adjacent intervals.
            // (An excluded next reading is bridged by this one, as `push` does.)
            let y_next = next.and_then(Sample::odometer).unwrap_or(y);
            let y_now = 0.5 * (y + y_next);
            let v_t_b0 = self.c_b_b0 * (u * (k * y_now));
            self.epochs.push(Epoch {
                to: self.int_f - (v_t_b0 - self.v_b_0),
                weight: 1.0 / (t * t),
                a: self.a_acc,
            });
        }
    }

    /// Solves the three passes (see [`coarse_align`]).
    pub fn finish(mut self) -> Result<CoarseAlignment, FilterError> {
        if let Some((last, speed)) = self.pending.take() {
            self.process(last.imu(), speed, None, true);
        }
        let end = self.processed;
        if end < 2 {
            return Err(FilterError::TooFewSamples {
                needed: 2,
                got: end,
            });
        }
        let c1 = self.solve_pass(None)?;
        let c2 = self.solve_pass(Some(&c1))?;
        let c3 = self.solve_pass(Some(&c2))?;
        // C_{n(0)}^{b(0)} = C_n^b(0): transpose for C_b^n(0).
        let c_b_n0: Dcm<B, N> = Dcm::from_matrix_orthonormalized(c3.transpose());
        Ok(CoarseAlignment {
            c_b_n0,
            attitude0: NavAttitude::from_dcm(&c_b_n0),
            epochs_used: self.epochs.len(),
            duration_s: end as f64 * self.h,
        })
    }

    /// One pass of the navigation-frame integration and one Wahba solution.
    /// Without a prior attitude the n frame is taken as fixed on the Earth
    /// (`ω_in = ω_ie`, no Coriolis term); with one (`c_n0_b0` = the previous
    /// pass's `C_{n(0)}^{b(0)}`) the trajectory is dead-reckoned from the
    /// odometer, `v^n = C_b^n v^b`, so that `C_{n(t)}^{n(0)}` includes the
    /// transport rate and gravity and Earth rate follow the position. That
    /// matters for heading: over the 600 s drive the plumb line turns by
    /// ~1.5e-4 rad with the position while Earth rotation turns it by only
    /// ~0.03 rad, so ignoring it costs ~5e-3 rad (~17′) of heading.
    ///
    /// The navigation frame turns at ~1e-5 rad/s and gravity and Earth rate
    /// change with the position over kilometres: they are updated per block
    /// of samples (0.1 s at 100 Hz), with the block-mean velocity, while the
    /// body attitude and the specific-force integral run at the full rate.
    fn solve_pass(&self, c_n0_b0: Option<&Matrix3<f64>>) -> Result<Matrix3<f64>, FilterError> {
        let h = self.h;
        let cfg = &self.cfg;
        let mut pairs: Vec<VectorPair<N0, B0>> = Vec::with_capacity(self.epochs.len());
        let mut c_n_n0 = Matrix3::<f64>::identity();
        let mut pos = cfg.location;
        // ∫ C_n^{n0} (ω_ie^n × v^n − g^n) dτ, the right-hand side in n(0).
        let mut int_rhs = Vector3::zeros();
        let c_b0_n0 = c_n0_b0.map(|c| c.transpose());
        let mut epochs = self.epochs.iter();
        // Earth rate and gravity at the current position (which only moves
        // when the track is dead-reckoned, i.e. not in the first pass).
        let earth = |pos: &Geodetic| {
            (
                *earth_rate_n(pos.lat_rad).as_vector(),
                *gravity_n(pos).as_vector(),
            )
        };
        let (mut omega_ie_n, mut g_n) = earth(&pos);
        for blk in &self.blocks {
            let tb = blk.n as f64 * h;
            let (v_n, omega_in_n) = match c_b0_n0 {
                Some(c_b0_n0) => {
                    let v_n = Vec3::<N>::from_vector(
                        c_n_n0.transpose() * c_b0_n0 * (blk.v_b0_sum / blk.n as f64),
                    );
                    let omega_en_n = *transport_rate_n(&pos, &v_n).as_vector();
                    (Some(v_n), omega_ie_n + omega_en_n)
                }
                None => (None, omega_ie_n),
            };
            let cor_n = v_n.map_or(Vector3::zeros(), |v| omega_ie_n.cross(v.as_vector()));
            // The n frame's turn over the block as two half turns: the mid-block
            // attitude for the integrand, and the block's end.
            let half = rotation_vector_to_matrix(&(omega_in_n * (0.5 * tb)));
            let c_mid = c_n_n0 * half;
            int_rhs += c_mid * (cor_n - g_n) * tb;
            c_n_n0 = c_mid * half;
            if let Some(v) = v_n {
                let rates = position_rates(&pos, &v);
                pos.lat_rad += rates[0] * tb;
                pos.lon_rad += rates[1] * tb;
                pos.height_m += rates[2] * tb;
                (omega_ie_n, g_n) = earth(&pos);
            }
            if blk.epoch {
                let e = epochs
                    .next()
                    .expect("one epoch record per epoch block, pushed together");
                pairs.push(VectorPair {
                    from: Vec3::<N0>::from_vector(int_rhs),
                    to: Vec3::<B0>::from_vector(e.to),
                    weight: e.weight,
                });
            }
        }
        // V = C G + A b_a: alternate Wahba for C with linear least squares for b_a.
        // A horizontal bias grows linearly in V where the Earth-rotation part of G
        // grows quadratically, so left in it would bias heading by
        // ≈ 2 b_a / (g ω_ie cos L T) (~20′ for 100 µg over 600 s); fitted, it only
        // trades against tilt (b_a/g), the classical level-bias ambiguity.
        let n_pairs = pairs.len();
        let err = |source| FilterError::CoarseAlignment {
            epochs: n_pairs,
            source,
        };
        let mut c = wahba(&pairs).map_err(err)?.into_matrix();
        let mut normal = Matrix3::<f64>::zeros();
        for (p, e) in pairs.iter().zip(&self.epochs) {
            normal += p.weight * e.a.transpose() * e.a;
        }
        let Some(normal_inv) = normal.try_inverse() else {
            return Ok(c);
        };
        for _ in 0..COARSE_BIAS_ITERATIONS {
            let mut rhs = Vector3::zeros();
            for (p, e) in pairs.iter().zip(&self.epochs) {
                rhs += p.weight * e.a.transpose() * (e.to - c * p.from.as_vector());
            }
            let b_a = normal_inv * rhs;
            for (p, e) in pairs.iter_mut().zip(&self.epochs) {
                p.to = Vec3::from_vector(e.to - e.a * b_a);
            }
            c = wahba(&pairs).map_err(err)?.into_matrix();
        }
        Ok(c)
    }
}

/// Samples per navigation-frame block (see `solve_pass`).
const COARSE_BLOCK_SAMPLES: usize = 10;

/// Alternations of the Wahba / accelerometer-bias fit.
const COARSE_BIAS_ITERATIONS: usize = 20;

/// Coarse alignment from the start of the data.
///
/// `k` and `u_b = C_m^b e₂` come from the pre-calibration ([`crate::precal`]):
/// they turn the odometer speed into the body velocity that cancels the
/// vehicle's acceleration.
pub fn coarse_align(
    samples: &[Sample],
    dt: SampleInterval,
    k: f64,
    u_b: &Vec3<B>,
    cfg: &CoarseConfig,
) -> Result<CoarseAlignment, FilterError> {
    let mut c = CoarseAligner::new(dt, k, u_b, cfg)?;
    for s in samples.iter().take(c.samples_needed()) {
        c.push(s)?;
    }
    c.finish()
}

/// Length of the levelling window a known-heading start uses (s): the
/// samples given to [`levelled_attitude`].
pub const LEVELLING_WINDOW_S: f64 = 2.0;

/// The attitude of a start from a known heading (rad, clockwise from north;
/// e.g. a GNSS course), with pitch and roll from the mean specific force over
/// `samples` (the first [`LEVELLING_WINDOW_S`] of the drive):
/// `f^b = a^b + g C_n^b u`, with the vehicle's acceleration `a^b` taken along
/// the body forward axis from the odometer's speed change (mounting angles and
/// `k ≈ 1` neglected, a 1e-4 rad effect for 30′ at 0.2 m/s²). Then
/// `u^b = C_n^b e_up ∝ f̄^b − ā^b`, pitch = asin u_y, roll = atan2(−u_x, u_z)
/// (rows of `C_b^n = R_z(−H) R_x(θ) R_y(γ)`).
pub fn levelled_attitude(
    samples: &[Sample],
    dt: SampleInterval,
    heading_rad: f64,
) -> Result<NavAttitude, FilterError> {
    let n = samples.len();
    if n < 2 || !heading_rad.is_finite() {
        return Err(FilterError::Levelling {
            reason: "too few samples or a non-finite heading",
        });
    }
    let h = dt.seconds();
    let dv: Vector3<f64> = samples.iter().map(|s| s.imu().dv_b.as_vector()).sum();
    // The speed change between the first and the last reading the fault
    // screen let through (none, or one: no acceleration known, taken as 0).
    let reading = |(i, s): (usize, &Sample)| s.odometer().map(|y| (i, y));
    let first = samples.iter().enumerate().find_map(reading);
    let last = samples.iter().enumerate().rev().find_map(reading);
    let f_mean = dv / (n as f64 * h);
    let accel_fwd = match (first, last) {
        (Some((i, y_first)), Some((j, y_last))) if j > i => {
            (y_last - y_first) / ((j - i) as f64 * h)
        }
        _ => 0.0,
    };
    let up = f_mean - Vector3::new(0.0, accel_fwd, 0.0);
    let norm = up.norm();
    if !(norm > 5.0 && norm < 15.0) {
        return Err(FilterError::Levelling {
            reason: "mean specific force is not near 1 g",
        });
    }
    let u = up / norm;
    Ok(NavAttitude {
        pitch_rad: u.y.clamp(-1.0, 1.0).asin(),
        roll_rad: (-u.x).atan2(u.z),
        heading_rad,
    })
}

#[cfg(test)]
mod tests {
    use odoins_attitude::frame::N;

    use super::*;

    #[test]
    fn levelling_recovers_pitch_and_roll_of_a_still_imu() {
        let att = NavAttitude {
            pitch_rad: 0.03,
            roll_rad: -0.02,
            heading_rad: 1.0,
        };
        let c_n_b = att.to_dcm().transpose();
        // At rest f^b = C_n^b (0, 0, g): the accelerometer reads "up".
        let f_b = c_n_b * Vec3::<N>::new(0.0, 0.0, 9.8);
        let dt = SampleInterval::from_hz(100.0).expect("rate");
        let inc = ImuIncrement {
            dtheta_b: Vec3::zeros(),
            dv_b: f_b * dt.seconds(),
        };
        let still = vec![Sample::new(inc, 0.0).expect("finite"); 200];
        let heading = 57f64.to_radians();
        let got = levelled_attitude(&still, dt, heading).expect("levels");
        assert!((got.pitch_rad - att.pitch_rad).abs() < 1e-12, "{got:?}");
        assert!((got.roll_rad - att.roll_rad).abs() < 1e-12, "{got:?}");
        assert_eq!(got.heading_rad, heading);
        assert!(levelled_attitude(&still, dt, f64::NAN).is_err());
        assert!(levelled_attitude(&still[..1], dt, heading).is_err());
    }
}
