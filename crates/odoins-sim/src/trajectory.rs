//! Analytic vehicle kinematics: the segment list turned into smooth functions
//! of time, with their exact derivatives.
//!
//! Four channels — speed `s` of Q, heading `H`, pitch `θ`, roll `γ` of the
//! vehicle frame `a` — each follow, inside a segment of length `T`,
//! `c(τ) = c₀ + Δ S(τ/T)` with `S(x) = x − sin(2πx)/(2π)`, so
//! `ċ = (Δ/T)·2 sin²(πx)` and `c̈ = (Δ/T²)·2π sin(2πx)`: value, rate and
//! rate-of-rate are continuous across segments (C²).

use nalgebra::{Matrix3, Vector3};

use crate::output::ManoeuvreKind;
use crate::scenario::Scenario;

const TAU: f64 = core::f64::consts::TAU;

/// `S(x)` and its first two derivatives (x clamped to [0, 1]).
fn shape(x: f64) -> (f64, f64, f64) {
    let x = x.clamp(0.0, 1.0);
    let (s2, c2) = (TAU * x).sin_cos();
    (x - s2 / TAU, 1.0 - c2, TAU * s2)
}

/// `∫₀ˣ S(u) du = x²/2 + (cos 2πx − 1)/(4π²)` (x clamped to [0, 1]).
fn shape_integral(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    0.5 * x * x + ((TAU * x).cos() - 1.0) / (TAU * TAU)
}

#[derive(Debug, Clone, Copy)]
struct Channel {
    start: f64,
    delta: f64,
    /// `sin_cos(start)`, for an angle channel that does not move in its piece
    /// (most pieces move one channel; the trigonometry dominated the profile).
    start_sin_cos: (f64, f64),
}

impl Channel {
    fn new(start: f64, delta: f64) -> Self {
        Self {
            start,
            delta,
            start_sin_cos: start.sin_cos(),
        }
    }
    /// `sin_cos` of the value `v` this channel has at some instant.
    fn sin_cos_of(&self, v: f64) -> (f64, f64) {
        if self.delta == 0.0 {
            self.start_sin_cos
        } else {
            v.sin_cos()
        }
    }
    /// Value, rate and acceleration for the shape values `S, S', S''` of one
    /// instant (shared by the four channels of a piece: one `sin_cos`, not four),
    /// for a segment of `dur` s.
    fn eval(&self, (s, ds, dds): (f64, f64, f64), dur: f64) -> (f64, f64, f64) {
        (
            self.start + self.delta * s,
            self.delta * ds / dur,
            self.delta * dds / (dur * dur),
        )
    }
    fn end(&self) -> f64 {
        self.start + self.delta
    }
}

#[derive(Debug, Clone, Copy)]
struct Piece {
    t0: f64,
    dur: f64,
    speed: Channel,
    heading: Channel,
    pitch: Channel,
    roll: Channel,
    /// Distance travelled by Q before this piece (m).
    dist0: f64,
}

/// The vehicle motion at one instant, everything in SI.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Kinematics {
    /// `C_a^n`.
    pub c_a_n: Matrix3<f64>,
    /// `ω_na^a`.
    pub omega_na_a: Vector3<f64>,
    /// Velocity of the IMU point P over the Earth, ENU (m/s).
    pub v_p_n: Vector3<f64>,
    /// Time derivative of the ENU components of `v_p_n` (m/s²).
    pub v_dot_p_n: Vector3<f64>,
}

/// The drive as analytic functions of time.
#[derive(Debug, Clone)]
pub(crate) struct Trajectory {
    pieces: Vec<Piece>,
    /// Lever arm P→Q in the vehicle frame, `l^a = C_b^a l^b`.
    l_a: Vector3<f64>,
}

impl Trajectory {
    /// Builds the pieces from a validated scenario; `c_b_a` is `C_b^a = C_b^m`.
    pub fn new(sc: &Scenario, c_b_a: &Matrix3<f64>, l_b: &Vector3<f64>) -> Self {
        let mut pieces = Vec::with_capacity(sc.segments.len());
        let mut t0 = 0.0;
        let mut dist0 = 0.0;
        let ini = &sc.initial;
        let mut cur = [
            ini.speed_mps,
            ini.heading_deg.to_radians(),
            ini.pitch_deg.to_radians(),
            ini.roll_deg.to_radians(),
        ];
        for seg in &sc.segments {
            let ch =
                |start: f64, end: Option<f64>| Channel::new(start, end.map_or(0.0, |e| e - start));
            let p = Piece {
                t0,
                dur: seg.duration_s,
                speed: ch(cur[0], seg.speed_to_mps),
                heading: Channel::new(cur[1], seg.turn_deg.unwrap_or(0.0).to_radians()),
                pitch: ch(cur[2], seg.pitch_to_deg.map(f64::to_radians)),
                roll: ch(cur[3], seg.roll_to_deg.map(f64::to_radians)),
                dist0,
            };
            cur = [p.speed.end(), p.heading.end(), p.pitch.end(), p.roll.end()];
            dist0 += p.dur * (p.speed.start + p.speed.delta * shape_integral(1.0));
            t0 += seg.duration_s;
            pieces.push(p);
        }
        Self {
            pieces,
            l_a: c_b_a * l_b,
        }
    }

    /// Index of the piece containing `t` (the later one on a boundary;
    /// clamped to the first/last piece outside the drive).
    pub fn piece_at(&self, t: f64) -> usize {
        self.pieces
            .partition_point(|p| p.t0 + p.dur <= t)
            .min(self.pieces.len() - 1)
    }

    /// Start times of pieces 1.. (the instants where higher derivatives jump).
    pub fn boundaries(&self) -> impl Iterator<Item = f64> + '_ {
        self.pieces.iter().skip(1).map(|p| p.t0)
    }

    /// Distance travelled by Q from `t = 0` to `t` (m); constant-speed
    /// extrapolation before 0 and after the end.
    pub fn distance_m(&self, t: f64) -> f64 {
        let p = &self.pieces[self.piece_at(t)];
        let tau = t - p.t0;
        if tau < 0.0 {
            return p.speed.start * tau;
        }
        if tau > p.dur {
            return p.dist0
                + p.dur * (p.speed.start + p.speed.delta * shape_integral(1.0))
                + p.speed.end() * (tau - p.dur);
        }
        if p.speed.delta == 0.0 {
            return p.dist0 + p.speed.start * tau;
        }
        p.dist0 + p.speed.start * tau + p.speed.delta * p.dur * shape_integral(tau / p.dur)
    }

    /// Forward speed of Q at `t` (m/s).
    pub fn speed_mps(&self, t: f64) -> f64 {
        let p = &self.pieces[self.piece_at(t)];
        if p.speed.delta == 0.0 {
            return p.speed.start;
        }
        p.speed.eval(shape((t - p.t0) / p.dur), p.dur).0
    }

    /// The motion at `t`, evaluated in piece `i` (so a quadrature node just
    /// inside a piece never picks up its neighbour's formula).
    pub fn eval_in(&self, i: usize, t: f64) -> Kinematics {
        let p = &self.pieces[i];
        let x = (t - p.t0) / p.dur;
        // A piece where nothing moves needs no shape function at all.
        let moving = p.speed.delta != 0.0
            || p.heading.delta != 0.0
            || p.pitch.delta != 0.0
            || p.roll.delta != 0.0;
        let sh = if moving { shape(x) } else { (0.0, 0.0, 0.0) };
        let (s, s_dot, _) = p.speed.eval(sh, p.dur);
        let (h, h_dot, h_ddot) = p.heading.eval(sh, p.dur);
        let (th, th_dot, th_ddot) = p.pitch.eval(sh, p.dur);
        let (ga, ga_dot, ga_ddot) = p.roll.eval(sh, p.dur);
        // C_a^n = R_z(ψ) R_x(θ) R_y(γ) with ψ = −H (NavAttitude's convention).
        let (psi_dot, psi_ddot) = (-h_dot, -h_ddot);
        let (sh, ch) = p.heading.sin_cos_of(h);
        let (st, ct) = p.pitch.sin_cos_of(th);
        let (sg, cg) = p.roll.sin_cos_of(ga);
        let rz = Matrix3::new(ch, sh, 0.0, -sh, ch, 0.0, 0.0, 0.0, 1.0);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, ct, -st, 0.0, st, ct);
        let ry = Matrix3::new(cg, 0.0, sg, 0.0, 1.0, 0.0, -sg, 0.0, cg);
        let c_a_n = rz * rx * ry;
        // Body rate from the Euler rates: ω = ψ̇ R_yᵀR_xᵀ e₃ + θ̇ R_yᵀ e₁ + γ̇ e₂.
        let a = Vector3::new(-sg * ct, st, cg * ct);
        let b = Vector3::new(cg, 0.0, sg);
        let e2 = Vector3::new(0.0, 1.0, 0.0);
        let omega = psi_dot * a + th_dot * b + ga_dot * e2;
        let a_dot = Vector3::new(
            -cg * ct * ga_dot + sg * st * th_dot,
            ct * th_dot,
            -sg * ct * ga_dot - cg * st * th_dot,
        );
        let b_dot = Vector3::new(-sg * ga_dot, 0.0, cg * ga_dot);
        let omega_dot =
            psi_ddot * a + th_ddot * b + ga_ddot * e2 + psi_dot * a_dot + th_dot * b_dot;
        // Q moves along a's forward axis (eqs. 4-6: no lateral or vertical
        // velocity in m ∥ a); P = Q − C_a^n l^a, with the lever-arm velocity
        // taken relative to n, as in eq. (4).
        let u = c_a_n * e2;
        let v_q = s * u;
        let v_q_dot = s_dot * u + s * (c_a_n * omega.cross(&e2));
        let w_l = omega.cross(&self.l_a);
        let v_p_n = v_q - c_a_n * w_l;
        let v_dot_p_n = v_q_dot - c_a_n * (omega.cross(&w_l) + omega_dot.cross(&self.l_a));
        Kinematics {
            c_a_n,
            omega_na_a: omega,
            v_p_n,
            v_dot_p_n,
        }
    }

    /// The motion at `t` (see [`Trajectory::eval_in`]).
    pub fn eval(&self, t: f64) -> Kinematics {
        self.eval_in(self.piece_at(t), t)
    }

    /// Ground truth of the drive definition: which manoeuvre happens when.
    /// A combined segment yields one span per moving channel; touching spans
    /// of the same kind merge.
    pub fn manoeuvres(&self) -> Vec<(ManoeuvreKind, f64, f64)> {
        let mut out: Vec<(ManoeuvreKind, f64, f64)> = Vec::new();
        for p in &self.pieces {
            let (a, b) = (p.t0, p.t0 + p.dur);
            let mut kinds = Vec::new();
            if p.speed.delta > 0.0 {
                kinds.push(ManoeuvreKind::Accelerate);
            } else if p.speed.delta < 0.0 {
                kinds.push(ManoeuvreKind::Decelerate);
            }
            if p.heading.delta != 0.0 {
                kinds.push(ManoeuvreKind::Turn);
            }
            if p.pitch.delta != 0.0 {
                kinds.push(ManoeuvreKind::Pitch);
            }
            if p.roll.delta != 0.0 {
                kinds.push(ManoeuvreKind::Roll);
            }
            if kinds.is_empty() {
                kinds.push(if p.speed.start == 0.0 {
                    ManoeuvreKind::Stationary
                } else {
                    ManoeuvreKind::Cruise
                });
            }
            for k in kinds {
                if let Some(m) = out
                    .iter_mut()
                    .rev()
                    .find(|m| m.0 == k && (m.2 - a).abs() < 1e-9)
                {
                    m.2 = b;
                } else {
                    out.push((k, a, b));
                }
            }
        }
        out.sort_by(|x, y| x.1.total_cmp(&y.1));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Segment;

    fn traj() -> Trajectory {
        let mut sc = Scenario::paper_table1();
        sc.initial.speed_mps = 3.0;
        sc.initial.roll_deg = 2.0;
        sc.initial.pitch_deg = -1.0;
        sc.segments = vec![
            Segment::speed_to(4.0, 8.0)
                .with_turn(70.0)
                .with_pitch_to(5.0)
                .with_roll_to(-4.0),
            Segment::turn(3.0, -40.0).with_pitch_to(-2.0),
        ];
        let c_b_a = crate::test_support::c_b_a(&sc);
        Trajectory::new(&sc, &c_b_a, &Vector3::new(2.0, 5.0, -0.5))
    }

    #[test]
    fn euler_body_rate_matches_finite_differences_of_the_dcm() {
        let tr = traj();
        let h = 1e-5;
        for t in [0.7, 1.9, 3.3, 5.1] {
            let k = tr.eval(t);
            let c_m = tr.eval(t - h).c_a_n;
            let c_p = tr.eval(t + h).c_a_n;
            // Ċ = C [ω×]  ⇒  ω = unskew(Cᵀ Ċ).
            let w_fd = odoins_attitude::unskew(&(k.c_a_n.transpose() * (c_p - c_m) / (2.0 * h)));
            assert!(
                (w_fd - k.omega_na_a).norm() < 1e-8,
                "t={t}: {w_fd} vs {}",
                k.omega_na_a
            );
        }
    }

    #[test]
    fn velocity_derivative_matches_finite_differences() {
        let tr = traj();
        let h = 1e-4;
        for t in [0.7, 1.9, 3.3, 5.1] {
            let k = tr.eval(t);
            let fd = (tr.eval(t + h).v_p_n - tr.eval(t - h).v_p_n) / (2.0 * h);
            assert!(
                (fd - k.v_dot_p_n).norm() < 1e-6,
                "t={t}: {fd} vs {}",
                k.v_dot_p_n
            );
        }
    }

    #[test]
    fn motion_is_continuous_across_segment_boundaries() {
        let tr = traj();
        let tb = 4.0;
        let (l, r) = (tr.eval_in(0, tb), tr.eval_in(1, tb));
        assert!((l.c_a_n - r.c_a_n).norm() < 1e-14);
        assert!((l.omega_na_a - r.omega_na_a).norm() < 1e-14);
        assert!((l.v_p_n - r.v_p_n).norm() < 1e-13);
        assert!(
            (l.v_dot_p_n - r.v_dot_p_n).norm() < 1e-12,
            "{} {}",
            l.v_dot_p_n,
            r.v_dot_p_n
        );
    }

    #[test]
    fn distance_is_the_integral_of_speed() {
        let tr = traj();
        // Composite Simpson on a fine grid, piece by piece.
        let simpson = |a: f64, b: f64| {
            let n = 2000;
            let h = (b - a) / n as f64;
            let mut s = tr.speed_mps(a) + tr.speed_mps(b);
            for i in 1..n {
                s += if i % 2 == 1 { 4.0 } else { 2.0 } * tr.speed_mps(a + i as f64 * h);
            }
            s * h / 3.0
        };
        let d = simpson(0.0, 4.0) + simpson(4.0, 6.5);
        assert!(
            (d - tr.distance_m(6.5)).abs() < 1e-9,
            "{d} vs {}",
            tr.distance_m(6.5)
        );
        assert!((tr.distance_m(-0.5) + 1.5).abs() < 1e-12);
        assert!((tr.distance_m(8.0) - tr.distance_m(7.0) - 8.0).abs() < 1e-9);
    }
}
