//! Process noise for a bridged IMU gap ([`BridgeNoise`]).
//!
//! A reader bridges a short IMU gap instead of refusing the log
//! ([`odoins_odometer::Bridge`]): an increment log's row after the gap holds the
//! gap's true total, spread evenly over the gap's `n` grid steps
//! ([`Bridge::Spread`]); a rate log's rates either side are interpolated
//! linearly ([`Bridge::Interpolated`]). What the data do not give is how the
//! rate and specific force varied *within* the gap, so the spread increments put
//! attitude and velocity increments at the wrong time. The filter is told:
//!
//! - no measurement update for an update interval that holds a bridged sample:
//!   inside the gap the mechanization's error is transient (for a spread
//!   increment log the attitude error returns to ≈ 0 at the gap's end), and an
//!   update would feed a correction of it back as a lasting error;
//! - at the first prediction after the gap, the covariance of the error the gap
//!   leaves, [`span_covariance`], added to the attitude and velocity block of `P`.
//!
//! ## The error a gap leaves
//! Per step `j` of the gap let `u_j` be the truth minus the bridged increment
//! (`u_ω` rad, `u_f` m/s, body frame). With `R_j = I − [ρ_j×]` the rotation from
//! the body at step `j` to the body at the gap's end (`ρ_j` the bridged rotation
//! from the middle of step `j` on), the attitude error at the end and the
//! velocity error are, to first order,
//!
//! `E = Σ_j R_j u_ω,j (+ ½ E_{j−1} × R_j u_ω,j)`,  `V = Σ_j R_j u_f,j + Ẽ_j × (R_j Δv_j)`
//!
//! (`Ẽ_j` the attitude error accumulated to the middle of step `j`, `Δv_j` the
//! bridged increment: gravity's reaction in it turns a tilt error into a
//! horizontal velocity error; the attitude's second-order term is kept because
//! for a spread increment log the first-order sum nearly cancels), and in the
//! filter's error state (estimate − truth, [`crate::ekf`]) `φ = C_b^n E`,
//! `δv^n = −C_b^n V`.
//!
//! `u` is unknown; its size is what the data either side give: the change
//! `D = x_b − x_a` of the increments (per channel) between the last measured
//! sample before the gap and the first after. The covariance is the mean of
//! `[E; V][E; V]ᵀ` over these deviations, each family added:
//!
//! - **a manoeuvre at an unknown instant**: the truth steps from `x_a` to `x_b`
//!   (all six channels together, so a turn's rate and its centripetal force
//!   keep their correlation) at step `J`, `J = 0 … n` equally likely.
//!   Interpolated (rate log): `u_j = D (1[j ≥ J] − (j + ½)/n)`; for the
//!   attitude integral this gives `Var ∫u = D² G²/12` (gap length `G`), the
//!   same as a Brownian bridge between the two ends whose diffusion the change
//!   `D` sets, so the figure does not hang on the step's shape, and a linear
//!   ramp (a smooth manoeuvre to first order) is inside it. Spread (increment
//!   log): the gap's total is known too, so each such truth also carries, at
//!   step `J`, a pulse of what the step leaves of it,
//!   `r = n x̄ − (J x_a + (n − J) x_b)` (`x̄` the spread increment): every truth
//!   of the family has the data's ends *and* mean, and `Σ u = 0`. The pulse is
//!   what shows a manoeuvre that begins and ends within the gap (a brake's nod);
//!   with it at the step's instant the errors of the two together (a nod while
//!   the turn begins) are in the family. Measured on the unit test's
//!   manoeuvres: separate step and pulse families left the roll-axis attitude
//!   error at 1.25σ rms; the joint one at ≤ 0.95σ rms, worst 2.0σ;
//! - **a floor**: per channel on its own, the step of size `√2 σ` with `σ`
//!   the white noise of one increment (`N √dt`): a change the noisy ends
//!   cannot show;
//! - **the ends' noise** (rate logs): the interpolation carries the two end
//!   samples' white noise over the whole gap (`u_j = σ (1 − w_j)` and
//!   `σ w_j`, `w_j = (j + ½)/n`), where the filter's `Q T` assumes noise
//!   averaging over `n` samples; an increment log's total holds the gap's own
//!   noise, which `Q T` already covers.
//!
//! Unit tests check the formula numerically: increments of a simulated
//! manoeuvre during a gap, spread and interpolated, mechanized exactly, leave
//! errors within the added σ (and not far inside it).
//!
//! Not covered: what begins and ends within a rate log's gap (a nod of the
//! body over a bump): its ends do not show it, and nothing else in the data
//! does (an increment log's total does: the first family's pulse). A gap at
//! the very start has no sample before it (`x_a = x_b`: the pulse and the
//! floor remain); one still open at the end of the drive never adds its noise
//! (nothing after it is estimated). The smoother's re-prediction
//! ([`crate::smooth`]) does not know the added noise.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::skew;
use odoins_odometer::{Bridge, Sample, SensorNoise};

/// Covariance of `[φ; δv^n]` (rad, m/s): the attitude and velocity block of `P`.
pub type NavNoise = SMatrix<f64, 6, 6>;

/// One increment as six numbers: Δθ (rad), Δv (m/s), body frame.
type Inc = [f64; 6];

/// Tracks bridged spans sample by sample and hands out the process noise each
/// leaves (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct BridgeNoise {
    /// White noise of one increment, per channel (Δθ ×3, Δv ×3).
    sigma: Inc,
    last_measured: Option<Inc>,
    before: Option<Inc>,
    span: Vec<Inc>,
    kind: Option<Bridge>,
    /// Body-frame `[E; V]` covariance of the spans ended and not yet taken.
    pending: Option<NavNoise>,
    interval_bridged: bool,
}

impl BridgeNoise {
    /// For increments of `dt_s` from sensors with `noise`.
    pub fn new(noise: &SensorNoise, dt_s: f64) -> Self {
        let g = noise.gyro_arw_rad_per_sqrt_s * dt_s.sqrt();
        let a = noise.accel_vrw_mps_per_sqrt_s * dt_s.sqrt();
        Self {
            sigma: [g, g, g, a, a, a],
            ..Self::default()
        }
    }

    /// The next sample: a bridged one extends the open span, a measured one ends it.
    pub fn push(&mut self, s: &Sample) {
        let (w, f) = (s.imu().dtheta_b.to_array(), s.imu().dv_b.to_array());
        let inc: Inc = [w[0], w[1], w[2], f[0], f[1], f[2]];
        match s.bridge() {
            Bridge::Measured => {
                if let Some(kind) = self.kind.take() {
                    let q = span_covariance(kind, self.before, &self.span, &inc, &self.sigma);
                    self.pending = Some(self.pending.unwrap_or_else(NavNoise::zeros) + q);
                    self.span.clear();
                }
                self.last_measured = Some(inc);
            }
            b => {
                if self.kind.is_none() {
                    self.before = self.last_measured;
                }
                self.kind = Some(b);
                self.span.push(inc);
                self.interval_bridged = true;
            }
        }
    }

    /// Whether the update interval so far holds a bridged sample (then it gets
    /// no measurement update).
    pub fn interval_bridged(&self) -> bool {
        self.interval_bridged
    }

    /// At an interval's prediction: the noise of the spans that ended, in the
    /// filter's error state with the attitude `c_b_n` now (`None`: none), and
    /// the next interval begins.
    pub fn take(&mut self, c_b_n: &Matrix3<f64>) -> Option<NavNoise> {
        self.interval_bridged = false;
        let q = self.pending.take()?;
        // φ = C E, δv = −C V (module doc).
        let mut t = NavNoise::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(c_b_n);
        t.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-c_b_n));
        let q = t * q * t.transpose();
        Some((q + q.transpose()) * 0.5)
    }
}

/// The body-frame covariance of `[E; V]` a bridged span leaves (module doc):
/// `before`/`after` the measured increments either side, `span` the bridged
/// ones, `sigma` one increment's white noise per channel.
pub fn span_covariance(
    kind: Bridge,
    before: Option<Inc>,
    span: &[Inc],
    after: &Inc,
    sigma: &Inc,
) -> NavNoise {
    let n = span.len();
    let mut q = NavNoise::zeros();
    if n == 0 || kind == Bridge::Measured {
        return q;
    }
    let xa = before.unwrap_or(*after);
    let d: Inc = core::array::from_fn(|k| after[k] - xa[k]);
    let rot = rotations(span);
    let nf = n as f64;
    let interp = kind == Bridge::Interpolated;
    let w = |j: usize| (j as f64 + 0.5) / nf;
    // A step of `d` at step `jj` (0 ..= n), as the reader would have bridged it.
    let step = |d: &Inc, jj: usize, j: usize| -> Inc {
        let base = if interp { w(j) } else { (n - jj) as f64 / nf };
        let s = if j >= jj { 1.0 } else { 0.0 };
        core::array::from_fn(|k| d[k] * (s - base))
    };
    let add_steps = |d: &Inc, q: &mut NavNoise| {
        let weight = 1.0 / (nf + 1.0);
        for jj in 0..=n {
            let e = errors(span, &rot, |j| step(d, jj, j));
            *q += e * e.transpose() * weight;
        }
    };
    if interp {
        // A manoeuvre at an unknown instant, all channels together.
        add_steps(&d, &mut q);
    } else {
        // The same, with a pulse at that instant carrying what the step leaves of
        // the gap's known total: every such truth has the data's ends and mean.
        let mean: Inc = core::array::from_fn(|k| span.iter().map(|x| x[k]).sum::<f64>() / nf);
        for jj in 0..=n {
            let at = jj.min(n - 1);
            let r: Inc =
                core::array::from_fn(|k| nf * (mean[k] - xa[k] - d[k] * (n - jj) as f64 / nf));
            let e = errors(span, &rot, |j| {
                let u = step(&d, jj, j);
                let p = if j == at { 1.0 } else { 0.0 };
                core::array::from_fn(|k| u[k] + r[k] * (p - 1.0 / nf))
            });
            q += e * e.transpose() / (nf + 1.0);
        }
    }
    // The floor: each channel on its own.
    for k in 0..6 {
        let mut dk = [0.0; 6];
        dk[k] = core::f64::consts::SQRT_2 * sigma[k];
        add_steps(&dk, &mut q);
    }
    // A rate log: the two ends' noise carried over the gap.
    if interp {
        for k in 0..6 {
            for end in [false, true] {
                let e = errors(span, &rot, |j| {
                    let mut u = [0.0; 6];
                    u[k] = sigma[k] * if end { w(j) } else { 1.0 - w(j) };
                    u
                });
                q += e * e.transpose();
            }
        }
    }
    (q + q.transpose()) * 0.5
}

/// `R_j = I − [ρ_j×]`, `ρ_j` the bridged rotation from the middle of step `j`
/// to the gap's end.
fn rotations(span: &[Inc]) -> Vec<Matrix3<f64>> {
    let mut rest = Vector3::zeros();
    let mut r = vec![Matrix3::identity(); span.len()];
    for (j, x) in span.iter().enumerate().rev() {
        let th = Vector3::new(x[0], x[1], x[2]);
        r[j] = Matrix3::identity() - skew(&(rest + th * 0.5));
        rest += th;
    }
    r
}

/// `[E; V]` (module doc) of the deviations `u(j)` over the span.
fn errors(span: &[Inc], rot: &[Matrix3<f64>], u: impl Fn(usize) -> Inc) -> SMatrix<f64, 6, 1> {
    let (mut e, mut v) = (Vector3::zeros(), Vector3::zeros());
    for (j, (x, r)) in span.iter().zip(rot).enumerate() {
        let uj = u(j);
        let uw = r * Vector3::new(uj[0], uj[1], uj[2]);
        let uf = r * Vector3::new(uj[3], uj[4], uj[5]);
        let f = r * Vector3::new(x[3], x[4], x[5]);
        v += uf + (e + uw * 0.5).cross(&f);
        // With the second-order term of the composition (BCH): a spread total is
        // exact to first order only, and two axes changing together (a nod while
        // turning) leave `½ Σ_{i<j} u_i × u_j`.
        e += uw + e.cross(&uw) * 0.5;
    }
    let mut out = SMatrix::<f64, 6, 1>::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&e);
    out.fixed_rows_mut::<3>(3).copy_from(&v);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    const DT: f64 = 0.01;
    const G: f64 = 9.80665;

    /// Exact increments of a body with rate `w(t)` and specific force `f(t)` (body
    /// frame) over steps of `DT`, integrated at 100 sub-steps each, and the
    /// attitude (body to a fixed frame) and velocity in that frame at each step's end.
    struct Truth {
        inc: Vec<Inc>,
        att: Vec<Rotation3<f64>>,
        vel: Vec<Vector3<f64>>,
    }

    fn truth(
        steps: usize,
        w: impl Fn(f64) -> Vector3<f64>,
        f: impl Fn(f64) -> Vector3<f64>,
    ) -> Truth {
        let sub = 100;
        let h = DT / sub as f64;
        let (mut c, mut v) = (Rotation3::identity(), Vector3::zeros());
        let mut out = Truth {
            inc: Vec::new(),
            att: Vec::new(),
            vel: Vec::new(),
        };
        for k in 0..steps {
            let (mut dth, mut dv) = (Vector3::zeros(), Vector3::zeros());
            for s in 0..sub {
                let t = (k * sub + s) as f64 * h + 0.5 * h;
                let wb = w(t);
                let cm = c * Rotation3::from_scaled_axis(wb * 0.5 * h);
                let fb = f(t);
                v += cm * fb * h;
                // Raw increments, as the sensors integrate them.
                dth += wb * h;
                dv += fb * h;
                c *= Rotation3::from_scaled_axis(wb * h);
            }
            out.inc.push([dth.x, dth.y, dth.z, dv.x, dv.y, dv.z]);
            out.att.push(c);
            out.vel.push(v);
        }
        out
    }

    /// Mechanizes increments from `truth`'s state at step `from` over `[from, to)`.
    fn mechanize(t: &Truth, from: usize, incs: &[Inc]) -> (Rotation3<f64>, Vector3<f64>) {
        let (mut c, mut v) = (t.att[from - 1], t.vel[from - 1]);
        for x in incs {
            let th = Vector3::new(x[0], x[1], x[2]);
            let dv = Vector3::new(x[3], x[4], x[5]);
            // Velocity with the mid-step attitude (what the increments mean to first order).
            v += c * Rotation3::from_scaled_axis(th * 0.5) * dv;
            c *= Rotation3::from_scaled_axis(th);
        }
        (c, v)
    }

    /// Bridges `[a, b)` of the increments as a reader would: spread (increment log)
    /// or the trapezoid of the rates either side interpolated (rate log, rates as
    /// the increments' means at the steps' middles).
    fn bridge(t: &Truth, a: usize, b: usize, kind: Bridge) -> Vec<Inc> {
        let n = b - a;
        match kind {
            Bridge::Spread => {
                let tot: Inc = core::array::from_fn(|k| t.inc[a..b].iter().map(|x| x[k]).sum());
                vec![core::array::from_fn(|k| tot[k] / n as f64); n]
            }
            _ => {
                let (xa, xb) = (t.inc[a - 1], t.inc[b]);
                (0..n)
                    .map(|j| {
                        let w = (j as f64 + 1.0) / (n as f64 + 1.0);
                        core::array::from_fn(|k| xa[k] + (xb[k] - xa[k]) * w)
                    })
                    .collect()
            }
        }
    }

    /// Errors (estimate − truth: φ in the fixed frame, δv) at the gap's end
    /// over their σ from the noise [`BridgeNoise`] adds, per component.
    fn ratios(t: &Truth, a: usize, b: usize, kind: Bridge) -> [f64; 6] {
        let span = bridge(t, a, b, kind);
        let (c, v) = mechanize(t, a, &span);
        // Against the same mechanization of the true increments: what the bridge
        // adds, not the mechanization's own (second-order) error.
        let (ct, vt) = mechanize(t, a, &t.inc[a..b]);
        // C̃ = (I − [φ×]) C  ⇒  [φ×] ≈ I − C̃ Cᵀ.
        let d = (c * ct.inverse()).scaled_axis();
        let phi = -d;
        let dv = v - vt;
        // A navigation-grade IMU's white noise (0.001°/√h, 10 µg/√Hz): the floor.
        let mut noise = BridgeNoise {
            sigma: [3e-8, 3e-8, 3e-8, 1e-5, 1e-5, 1e-5],
            ..BridgeNoise::default()
        };
        let measured = |x: &Inc| {
            Sample::new(
                odoins_strapdown::ImuIncrement {
                    dtheta_b: odoins_attitude::Vec3::new(x[0], x[1], x[2]),
                    dv_b: odoins_attitude::Vec3::new(x[3], x[4], x[5]),
                },
                0.0,
            )
            .expect("finite")
        };
        noise.push(&measured(&t.inc[a - 1]));
        for x in &span {
            noise.push(&measured(x).bridged(kind));
        }
        assert!(noise.interval_bridged());
        noise.push(&measured(&t.inc[b]));
        let q = noise.take(ct.matrix()).expect("the span ended");
        let err = [phi.x, phi.y, phi.z, dv.x, dv.y, dv.z];
        core::array::from_fn(|i| err[i] / q[(i, i)].sqrt())
    }

    /// Driving at 10 m/s: a turn (yaw rate to 0.2 rad/s and its centripetal force)
    /// that starts at `t_on`, ramped over `ramp_s`, a brake (1.5 m/s²) from `t_on` as
    /// well, and the body's nod of `nod` rad over the ramp.
    fn manoeuvre(t_on: f64, ramp_s: f64, nod: f64) -> Truth {
        let s = move |t: f64| ((t - t_on) / ramp_s).clamp(0.0, 1.0);
        let ds = move |t: f64| {
            if (t_on..t_on + ramp_s).contains(&t) {
                1.0 / ramp_s
            } else {
                0.0
            }
        };
        truth(
            120,
            move |t| Vector3::new(0.0, nod * ds(t), -0.2 * s(t)),
            move |t| Vector3::new(2.0 * s(t), -1.5 * s(t), G),
        )
    }

    /// Measured: spread, error/σ worst [1.57, 0.76, 0.92, 1.32, 0.57, 2.02] (φ x y z,
    /// δv x y z), rms [0.75, 0.45, 0.44, 0.64, 0.37, 0.95]; interpolated, worst
    /// 1.68, rms 0.87 (the components the manoeuvre moves).
    #[test]
    fn a_manoeuvre_during_a_gap_leaves_errors_within_the_added_sigma() {
        // A 0.41 s gap (41 steps) from step 40; the manoeuvre starts at several
        // instants in and around it, as a step (ramp 0.02 s) and as a ramp.
        let (a, b) = (40, 81);
        for kind in [Bridge::Spread, Bridge::Interpolated] {
            let mut worst = [0.0f64; 6];
            let mut sum_sq = [0.0f64; 6];
            let mut cases = 0.0;
            for ramp in [0.02, 0.2] {
                for i in 0..10 {
                    let t_on = 0.4 + 0.41 * i as f64 / 10.0 - 0.05;
                    // The brake's nod of the body (0.5°) begins and ends within the
                    // gap: an increment log's mean shows it, a rate log's ends do
                    // not (nothing in a rate log can: see the module doc).
                    let nod = if kind == Bridge::Spread { 0.009 } else { 0.0 };
                    let r = ratios(&manoeuvre(t_on, ramp, nod), a, b, kind);
                    for k in 0..6 {
                        worst[k] = worst[k].max(r[k].abs());
                        sum_sq[k] += r[k] * r[k];
                    }
                    cases += 1.0;
                }
            }
            let rms: [f64; 6] = core::array::from_fn(|k| (sum_sq[k] / cases).sqrt());
            eprintln!("{kind:?}: error/σ worst {worst:.2?}, rms {rms:.2?}");
            for k in 0..6 {
                assert!(
                    worst[k] < 3.0,
                    "{kind:?}: component {k} off by {} σ (rms {})",
                    worst[k],
                    rms[k]
                );
            }
            // Not vacuous: the σ the formula adds is of the size of the errors.
            let big = rms.iter().cloned().fold(0.0, f64::max);
            assert!(big > 0.2, "{kind:?}: errors far inside the σ: rms {rms:?}");
        }
    }

    #[test]
    fn a_steady_turn_during_a_gap_adds_little() {
        // Constant rate and specific force: the spread is exact, only the floor is left.
        let t = truth(
            120,
            |_| Vector3::new(0.0, 0.0, -0.2),
            |_| Vector3::new(0.0, -2.0, G),
        );
        let span = bridge(&t, 40, 81, Bridge::Spread);
        let sigma = [1e-8, 1e-8, 1e-8, 1e-6, 1e-6, 1e-6];
        let q = span_covariance(Bridge::Spread, Some(t.inc[39]), &span, &t.inc[81], &sigma);
        for i in 0..6 {
            assert!(
                q[(i, i)].sqrt() < 1e-5,
                "component {i}: σ {}",
                q[(i, i)].sqrt()
            );
        }
        // And a change of rate does add: 0.2 rad/s of yaw rate change during the gap.
        let q2 = span_covariance(
            Bridge::Interpolated,
            Some([0.0, 0.0, 0.0, 0.0, 0.0, G * DT]),
            &span,
            &t.inc[81],
            &sigma,
        );
        assert!(q2[(2, 2)].sqrt() > 0.2 * DT * 41.0 / 12f64.sqrt() * 0.9);
    }

    #[test]
    fn measured_samples_add_nothing() {
        let noise = SensorNoise {
            gyro_arw_rad_per_sqrt_s: 1e-6,
            accel_vrw_mps_per_sqrt_s: 1e-4,
            odo_speed_sigma_mps: 0.01,
            nhc_sigma_mps: 0.01,
            gyro_bias_sigma_radps: 1e-6,
            accel_bias_sigma_mps2: 1e-3,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        };
        let mut b = BridgeNoise::new(&noise, DT);
        let s = Sample::new(odoins_strapdown::ImuIncrement::default(), 1.0).expect("finite");
        for _ in 0..100 {
            b.push(&s);
        }
        assert!(!b.interval_bridged());
        assert!(b.take(&Matrix3::identity()).is_none());
    }
}
