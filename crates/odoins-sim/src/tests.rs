//! Unit tests of the simulator against independent computations.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::RAD_PER_ARCMIN;
use odoins_attitude::unskew;

use crate::earth::{self, Position};
use crate::simulate::{PositionIntegrator, inertial_rates};
use crate::trajectory::Trajectory;
use crate::{ManoeuvreKind, Scenario, Segment, SimError, simulate};

/// A short drive that moves every channel at once, with segment boundaries
/// off the sample grid's round numbers and a non-zero initial state.
fn busy() -> Scenario {
    let mut sc = Scenario::paper_table1();
    sc.initial = crate::InitialState {
        heading_deg: 30.0,
        pitch_deg: 1.0,
        roll_deg: -2.0,
        speed_mps: 6.0,
    };
    sc.segments = vec![
        Segment::speed_to(3.005, 12.0)
            .with_turn(-50.0)
            .with_pitch_to(5.0)
            .with_roll_to(3.0),
        Segment::turn(2.5, 80.0).with_pitch_to(-3.0),
        Segment::hold(1.495),
    ];
    sc
}

fn pos(p: &Vector3<f64>) -> Position {
    Position {
        lat_rad: p.x,
        lon_rad: p.y,
        height_m: p.z,
    }
}

fn c_b_a(sc: &Scenario) -> Matrix3<f64> {
    crate::test_support::c_b_a(sc)
}

fn traj(sc: &Scenario) -> Trajectory {
    Trajectory::new(sc, &c_b_a(sc), &Vector3::from(sc.odometer.lever_arm_m))
}

/// Position at each of `times` (increasing), by RK4 with steps ≤ `h_max`.
fn positions_at(sc: &Scenario, tr: &Trajectory, times: &[f64], h_max: f64) -> Vec<Vector3<f64>> {
    let l = &sc.location;
    let integ = PositionIntegrator::new(Vector3::new(
        l.lat_deg.to_radians(),
        l.lon_deg.to_radians(),
        l.height_m,
    ));
    let mut p = Vector3::zeros();
    let mut pd = integ.rate(&p, &tr.eval(0.0).v_p_n);
    let mut t = 0.0;
    let mut out = Vec::new();
    for &target in times {
        let n = ((target - t) / h_max).ceil().max(1.0) as usize;
        let h = (target - t) / n as f64;
        for i in 0..n {
            let ti = t + i as f64 * h;
            let (v_mid, v_end) = (tr.eval(ti + 0.5 * h).v_p_n, tr.eval(ti + h).v_p_n);
            (p, pd) = integ.step_with(&p, &pd, h, &v_mid, &v_end);
        }
        t = target;
        out.push(integ.absolute(&p));
    }
    out
}

/// Independent oracle for `ω_ib^b` and `f^b`: finite differences in the
/// inertial frame of the ECEF position and of `C_b^i = C_e^i C_n^e C_b^n`,
/// with `f = C_i^b (r̈^i − G^i)` and `G = g + ω_ie × (ω_ie × r)`. No transport
/// rate, Coriolis or ENU kinematics formula is involved.
fn oracle(sc: &Scenario, tr: &Trajectory, t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let (h, hr) = (0.1, 1e-3);
    let c_ba = c_b_a(sc);
    let times: Vec<f64> = [-2.0 * h, -h, -hr, -hr / 2.0, 0.0, hr / 2.0, hr, h, 2.0 * h]
        .iter()
        .map(|d| t + d)
        .collect();
    let ps = positions_at(sc, tr, &times, 2e-3);
    let w = earth::OMEGA_IE_RADPS;
    let c_e_i = |t: f64| {
        let (s, c) = (w * t).sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    };
    let r_i: Vec<Vector3<f64>> = ps
        .iter()
        .zip(&times)
        .map(|(p, &ti)| c_e_i(ti) * earth::to_ecef_m(&pos(p)))
        .collect();
    let c_b_i =
        |k: usize| c_e_i(times[k]) * earth::c_n_e(&pos(&ps[k])) * tr.eval(times[k]).c_a_n * c_ba;
    // ω from the relative rotation over ±d, Richardson-extrapolated (O(d⁴)).
    // Small-angle-exact log: the antisymmetric part is sin θ · axis (an
    // acos-based log would lose digits at these 1e-4 rad angles).
    let rate = |a: usize, b: usize, d: f64| {
        let v = unskew(&(c_b_i(a).transpose() * c_b_i(b)));
        v * (v.norm().asin() / v.norm()) / (2.0 * d)
    };
    // The rotation vector of C(t−d)ᵀ C(t+d) is ∫ω over ±d plus O(d³)
    // symmetric terms, so Richardson on d and d/2 leaves O(d⁴).
    let w_h = rate(2, 6, hr);
    let w_h2 = rate(3, 5, hr / 2.0);
    let omega_ib_b = (4.0 * w_h2 - w_h) / 3.0;
    let acc = (-r_i[0] + 16.0 * r_i[1] - 30.0 * r_i[4] + 16.0 * r_i[7] - r_i[8]) / (12.0 * h * h);
    let p0 = pos(&ps[4]);
    let r_e = earth::to_ecef_m(&p0);
    let g_e = earth::c_n_e(&p0) * earth::gravity_n(&p0);
    let we = Vector3::new(0.0, 0.0, w);
    let big_g_i = c_e_i(t) * (g_e + we.cross(&we.cross(&r_e)));
    let f_b = c_b_i(4).transpose() * (acc - big_g_i);
    (omega_ib_b, f_b)
}

#[test]
fn exact_rates_match_an_inertial_frame_finite_difference_oracle() {
    // Every channel moving, fast (transport rate ~5e-6 rad/s), over segments
    // long enough for the FD stencil's truncation to stay below 1e-7 m/s².
    let mut sc = busy();
    sc.initial.speed_mps = 25.0;
    sc.segments = vec![
        Segment::speed_to(20.0, 35.0)
            .with_turn(-50.0)
            .with_pitch_to(5.0)
            .with_roll_to(3.0),
        Segment::turn(15.0, 80.0)
            .with_pitch_to(-3.0)
            .with_speed_to(20.0),
    ];
    let tr = traj(&sc);
    let c_ab = c_b_a(&sc).transpose();
    for t in [3.0, 10.0, 17.0, 24.0, 31.0] {
        let (w_o, f_o) = oracle(&sc, &tr, t);
        let p = positions_at(&sc, &tr, &[t], 2e-3)[0];
        let (w, f) = inertial_rates(&tr.eval(t), &c_ab, &p);
        assert!(
            (w - w_o).norm() < 1e-11,
            "t={t}: ω diff {:e}, f diff {:e}",
            (w - w_o).norm(),
            (f - f_o).norm()
        );
        assert!(
            (f - f_o).norm() < 1e-6,
            "t={t}: f {f} vs oracle {f_o}, diff {:e}",
            (f - f_o).norm()
        );
    }
}

#[test]
fn stationary_increments_are_earth_rate_and_gravity() {
    let sc = Scenario::paper_table1()
        .noise_free()
        .with_initial_heading_deg(37.0);
    let mut short = sc.clone();
    short.segments = vec![Segment::hold(1.0)];
    let out = simulate(&short, 1).unwrap();
    let tr0 = &out.truth[0];
    let p = Position::from_degrees(45.75, 126.63, 150.0);
    let c_n_b = tr0.c_b_n.transpose().into_matrix();
    let w = c_n_b * earth::earth_rate_n(p.lat_rad) * 0.01;
    let f = c_n_b * Vector3::new(0.0, 0.0, earth::normal_gravity_mps2(&p)) * 0.01;
    for s in &out.imu {
        assert!(
            (s.dtheta_b.as_vector() - w).norm() < 1e-18,
            "{:?} vs {w}",
            s.dtheta_b
        );
        assert!(
            (s.dv_b.as_vector() - f).norm() < 1e-15,
            "{:?} vs {f}",
            s.dv_b
        );
    }
    assert!((out.truth.last().unwrap().pos.lat_rad - p.lat_rad).abs() < 1e-15);
    assert!(
        (tr0.attitude.heading_rad
            - (37.0f64.to_radians() + 30.0 * odoins_attitude::RAD_PER_ARCMIN))
            .abs()
            < 2e-3
    );
}

#[test]
fn increments_straddling_a_segment_boundary_match_fine_composite_simpson() {
    let sc = busy().noise_free();
    let out = simulate(&sc, 3).unwrap();
    let tr = traj(&sc);
    let c_ab = c_b_a(&sc).transpose();
    // Interval 301 is (3.00, 3.01] and contains the boundary at 3.005 s.
    for k in [150usize, 301, 551] {
        let (t0, t1) = ((k - 1) as f64 / 100.0, k as f64 / 100.0);
        let mut cuts = vec![t0];
        cuts.extend(tr.boundaries().filter(|&b| b > t0 && b < t1));
        cuts.push(t1);
        let (mut dth, mut dv) = (Vector3::zeros(), Vector3::zeros());
        for w in cuts.windows(2) {
            let n = 400;
            let h = (w[1] - w[0]) / n as f64;
            let piece = tr.piece_at(0.5 * (w[0] + w[1]));
            let times: Vec<f64> = (0..=n).map(|i| w[0] + i as f64 * h).collect();
            let ps = positions_at(&sc, &tr, &times, 2e-3);
            for (i, (t, p)) in times.iter().zip(&ps).enumerate() {
                let c = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                let (wi, fi) = inertial_rates(&tr.eval_in(piece, *t), &c_ab, p);
                dth += wi * (c * h / 3.0);
                dv += fi * (c * h / 3.0);
            }
        }
        let s = &out.imu[k - 1];
        assert!((s.t_s - t1).abs() < 1e-15);
        assert!(
            (s.dtheta_b.as_vector() - dth).norm() < 1e-15,
            "k={k}: {:?} vs {dth}",
            s.dtheta_b
        );
        assert!(
            (s.dv_b.as_vector() - dv).norm() < 1e-13,
            "k={k}: {:?} vs {dv}",
            s.dv_b
        );
    }
}

#[test]
fn truth_position_converges_under_step_refinement() {
    let sc = Scenario::paper_table1().noise_free();
    let out = simulate(&sc, 0).unwrap();
    let tr = traj(&sc);
    let fine = positions_at(&sc, &tr, &[300.0, 600.0], 1e-3);
    let (r_m, r_n) = earth::radii_m(fine[1].x);
    for (k, f) in [(30_000usize, fine[0]), (60_000, fine[1])] {
        let p = &out.truth[k].pos;
        let dn = (p.lat_rad - f.x) * r_m;
        let de = (p.lon_rad - f.y) * r_n * f.x.cos();
        let du = p.height_m - f.z;
        let err = (dn * dn + de * de + du * du).sqrt();
        assert!(
            err < 1e-6,
            "t={} s: RK4 at 100 Hz vs 1 kHz differ by {err:e} m",
            k / 100
        );
    }
}

#[test]
fn paper_drive_closes_and_has_the_papers_manoeuvres() {
    let sc = Scenario::paper_table1();
    assert_eq!(sc.duration_s(), 600.0);
    let out = simulate(&sc.noise_free(), 0).unwrap();
    let (a, b) = (&out.truth[0], out.truth.last().unwrap());
    let (r_m, r_n) = earth::radii_m(a.pos.lat_rad);
    let dn = (b.pos.lat_rad - a.pos.lat_rad) * r_m;
    let de = (b.pos.lon_rad - a.pos.lon_rad) * r_n * a.pos.lat_rad.cos();
    println!("paper drive stops {dn:.3} m N, {de:.3} m E of the start");
    assert!(
        dn.hypot(de) < 0.5,
        "stop {dn:.3} m N, {de:.3} m E of the start"
    );
    assert!((b.pos.height_m - a.pos.height_m).abs() < 1e-6);
    // (Frobenius distance: `Dcm::angle_to` is acos-based and NaN-prone for
    // rotations this close.)
    let d_att = (a.c_b_n.into_matrix() - b.c_b_n.into_matrix()).norm();
    assert!(
        b.v_n.norm() < 1e-12 && d_att < 1e-12,
        "{:?} {d_att:e}",
        b.v_n
    );
    // Peak speed and the extent of the loop (about 1 km per side).
    let vmax = out.odo.iter().map(|o| o.speed_mps).fold(0.0, f64::max) * 1.002;
    assert!((vmax - 10.0).abs() < 1e-12, "{vmax}");
    let north_max = out
        .truth
        .iter()
        .map(|t| (t.pos.lat_rad - a.pos.lat_rad) * r_m)
        .fold(0.0, f64::max);
    assert!((500.0..560.0).contains(&north_max), "{north_max}");
    let span = |kind| {
        out.manoeuvres
            .iter()
            .filter(|m| m.kind == kind)
            .map(|m| (m.start_s, m.end_s))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        span(ManoeuvreKind::Stationary),
        vec![(0.0, 90.0), (590.0, 600.0)]
    );
    assert_eq!(span(ManoeuvreKind::Accelerate), vec![(90.0, 110.0)]);
    assert_eq!(span(ManoeuvreKind::Decelerate), vec![(570.0, 590.0)]);
    let turns = span(ManoeuvreKind::Turn);
    assert_eq!(turns.len(), 4);
    assert_eq!(turns[0], (145.0, 157.0));
    let pitch = span(ManoeuvreKind::Pitch);
    assert_eq!(pitch.len(), 8);
    assert_eq!(pitch[0], (197.0, 203.0));
    assert_eq!(span(ManoeuvreKind::Roll).len(), 2);
    // Heading after the four right turns: north again, through east, south, west.
    let heading_at = |t: usize| out.truth[t * 100].attitude.heading_deg_0_360();
    let hb = heading_at(0);
    for (t, h) in [(170, 90.0), (300, 180.0), (420, 270.0), (560, 0.0)] {
        let d = (heading_at(t) - hb - h).rem_euclid(360.0);
        assert!(d.min(360.0 - d) < 1e-9, "t={t}: heading {}", heading_at(t));
    }
}

#[test]
fn sensor_errors_have_the_requested_statistics() {
    let mut sc = Scenario::paper_table1();
    sc.segments = vec![
        Segment::hold(100.0),
        Segment::speed_to(50.0, 8.0),
        Segment::hold(50.0),
    ];
    let clean = simulate(&sc.noise_free(), 9).unwrap();
    let noisy = simulate(&sc, 9).unwrap();
    let n = clean.imu.len() as f64;
    let dt = 0.01;
    let tp = &noisy.truth_params;
    let stats = |f: &dyn Fn(usize) -> f64| {
        let xs: Vec<f64> = (0..clean.imu.len()).map(f).collect();
        let m = xs.iter().sum::<f64>() / n;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, v.sqrt())
    };
    for i in 0..3 {
        let (m, s) =
            stats(&|k| noisy.imu[k].dtheta_b.to_array()[i] - clean.imu[k].dtheta_b.to_array()[i]);
        let (b, sig) = (
            tp.gyro_bias_b_radps.to_array()[i] * dt,
            tp.gyro_arw_rad_per_sqrt_s * dt.sqrt(),
        );
        assert!((s / sig - 1.0).abs() < 0.02, "gyro {i}: σ {s:e} vs {sig:e}");
        assert!(
            (m - b).abs() < 4.0 * sig / n.sqrt(),
            "gyro {i}: mean {m:e} vs {b:e}"
        );
        let (m, s) = stats(&|k| noisy.imu[k].dv_b.to_array()[i] - clean.imu[k].dv_b.to_array()[i]);
        let (b, sig) = (
            tp.accel_bias_b_mps2.to_array()[i] * dt,
            tp.accel_vrw_mps_per_sqrt_s * dt.sqrt(),
        );
        assert!(
            (s / sig - 1.0).abs() < 0.02,
            "accel {i}: σ {s:e} vs {sig:e}"
        );
        assert!(
            (m - b).abs() < 4.0 * sig / n.sqrt(),
            "accel {i}: mean {m:e} vs {b:e}"
        );
    }
    assert!((tp.gyro_bias_b_radps.y() - (-0.02f64).to_radians() / 3600.0).abs() < 1e-20);
    assert!((tp.accel_bias_b_mps2.x() - 100e-6 * 9.80665).abs() < 1e-18);
    let (m, s) = stats(&|k| noisy.odo[k].speed_mps - clean.odo[k].speed_mps);
    assert!(
        m.abs() < 4.0 * 0.01 / n.sqrt() && (s / 0.01 - 1.0).abs() < 0.02,
        "odo {m} {s}"
    );
    let (_, s) = stats(&|k| noisy.odo[k].dist_m - clean.odo[k].dist_m);
    assert!((s / (0.01 * dt) - 1.0).abs() < 0.02, "odo dist σ {s}");
    // Truth and manoeuvres do not depend on the sensor errors.
    assert_eq!(clean.truth, noisy.truth);
    assert_eq!(clean.manoeuvres, noisy.manoeuvres);
}

#[test]
fn gauss_markov_bias_has_its_variance_and_correlation() {
    let mut sc = Scenario::paper_table1().noise_free();
    sc.segments = vec![Segment::hold(400.0)];
    sc.imu.gyro_bias_instability_deg_per_h = 0.01;
    sc.imu.gyro_bias_correlation_time_s = 0.5;
    let clean = simulate(&Scenario::paper_table1().noise_free().with_segments(&sc), 4).unwrap();
    let out = simulate(&sc, 4).unwrap();
    let sigma = 0.01f64.to_radians() / 3600.0;
    let b: Vec<f64> = out
        .imu
        .iter()
        .zip(&clean.imu)
        .map(|(a, c)| (a.dtheta_b.x() - c.dtheta_b.x()) / 0.01)
        .collect();
    let n = b.len() as f64;
    let var = b.iter().map(|x| x * x).sum::<f64>() / n;
    let lag1 = b.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (n - 1.0) / var;
    // 800 correlation times: the variance estimate is good to ~10 %.
    assert!(
        (var.sqrt() / sigma - 1.0).abs() < 0.1,
        "σ {:e} vs {sigma:e}",
        var.sqrt()
    );
    assert!((lag1 - (-0.01f64 / 0.5).exp()).abs() < 0.01, "lag-1 {lag1}");
}

impl Scenario {
    /// Test helper: `self` with `other`'s segments.
    fn with_segments(mut self, other: &Scenario) -> Scenario {
        self.segments = other.segments.clone();
        self
    }
}

#[test]
fn scale_misalignment_quantisation_and_delay() {
    let mut sc = Scenario::paper_table1().noise_free();
    sc.segments = vec![
        Segment::speed_to(5.0, 10.0).with_turn(40.0),
        Segment::hold(5.0),
    ];
    let clean = simulate(&sc, 1).unwrap();
    let mut e = sc.clone();
    e.imu.gyro_scale_factor_ppm = [100.0, -50.0, 20.0];
    e.imu.gyro_misalignment_arcsec = [10.0, -20.0, 30.0, -40.0, 50.0, -60.0];
    e.imu.accel_scale_factor_ppm = [-30.0, 60.0, 90.0];
    e.imu.accel_misalignment_arcsec = [5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
    let out = simulate(&e, 1).unwrap();
    let sg = Matrix3::from_fn(|i, j| out.truth_params.gyro_scale_misalignment[i][j]);
    let sa = Matrix3::from_fn(|i, j| out.truth_params.accel_scale_misalignment[i][j]);
    let asec = odoins_attitude::RAD_PER_ARCSEC;
    assert!((sg[(0, 0)] - 1.0001).abs() < 1e-15 && (sg[(1, 2)] - -40.0 * asec).abs() < 1e-18);
    assert!((sa[(2, 1)] - 10.0 * asec).abs() < 1e-18);
    for (a, c) in out.imu.iter().zip(&clean.imu) {
        assert!((a.dtheta_b.as_vector() - sg * c.dtheta_b.as_vector()).norm() < 1e-17);
        assert!((a.dv_b.as_vector() - sa * c.dv_b.as_vector()).norm() < 1e-15);
    }

    // Quantisation: whole quanta, and the running sums never drift by a quantum.
    let mut q = sc.clone();
    q.imu.gyro_quantum_arcsec = 1.0;
    q.imu.accel_quantum_mps = 1e-3;
    q.odometer.distance_per_pulse_m = 0.05;
    let out = simulate(&q, 1).unwrap();
    let (mut s_th, mut s_th0, mut s_v, mut s_v0, mut s_d, mut s_d0) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (a, c) in out.imu.iter().zip(&clean.imu) {
        let pulses = a.dtheta_b.z() / asec;
        assert!((pulses - pulses.round()).abs() < 1e-6, "{pulses}");
        s_th += a.dtheta_b.z();
        s_th0 += c.dtheta_b.z();
        s_v += a.dv_b.y();
        s_v0 += c.dv_b.y();
        assert!(s_th0 - s_th >= -1e-15 && s_th0 - s_th < asec);
        assert!(s_v0 - s_v >= -1e-15 && s_v0 - s_v < 1e-3);
    }
    for (a, c) in out.odo.iter().zip(&clean.odo) {
        let pulses = a.dist_m / 0.05;
        assert!((pulses - pulses.round()).abs() < 1e-9);
        s_d += a.dist_m;
        s_d0 += c.dist_m;
        assert!(s_d0 - s_d >= -1e-12 && s_d0 - s_d < 0.05);
    }
    assert!(s_d0 > 50.0);

    // Delay: the odometer reports the motion of `delay_s` earlier.
    let mut d = sc.clone();
    d.odometer.delay_s = 0.25;
    let out = simulate(&d, 1).unwrap();
    for k in 25..out.odo.len() {
        assert!((out.odo[k].speed_mps - clean.odo[k - 25].speed_mps).abs() < 1e-12);
        assert!((out.odo[k].dist_m - clean.odo[k - 25].dist_m).abs() < 1e-12);
    }
    assert_eq!(out.odo[3].speed_mps, 0.0);
}

#[test]
fn distance_increments_integrate_the_speed() {
    let sc = busy().noise_free();
    let out = simulate(&sc, 0).unwrap();
    // Simpson over each pair of intervals using the speed samples (with the
    // initial speed): agrees to the quadrature error.
    let mut speeds = vec![6.0 / sc.odometer.scale_factor_k];
    speeds.extend(out.odo.iter().map(|o| o.speed_mps));
    for k in (0..out.odo.len() - 1).step_by(2) {
        if (k as f64 / 100.0 - 3.005).abs() < 0.03 {
            continue; // Simpson across the jump in the third derivative
        }
        let simpson = (speeds[k] + 4.0 * speeds[k + 1] + speeds[k + 2]) * 0.01 / 3.0;
        let d = out.odo[k].dist_m + out.odo[k + 1].dist_m;
        assert!((simpson - d).abs() < 1e-9, "k={k}: {simpson} vs {d}");
    }
}

#[test]
fn shipped_toml_equals_the_constructor_and_round_trips() {
    let shipped = Scenario::from_toml_str(Scenario::PAPER_TABLE1_TOML).unwrap();
    assert_eq!(shipped, Scenario::paper_table1());
    let perturbed = Scenario::PAPER_TABLE1_TOML
        .replace("mode = \"self_contained\"", "mode = \"perturbed_truth\"");
    assert_eq!(
        Scenario::from_toml_str(&perturbed).unwrap().alignment.mode,
        crate::AlignmentMode::PerturbedTruth
    );
    for sc in [Scenario::paper_table1(), busy().noise_free()] {
        assert_eq!(Scenario::from_toml_str(&sc.to_toml_string()).unwrap(), sc);
    }
}

#[test]
fn bad_scenarios_are_rejected_with_the_field_named() {
    let base = Scenario::PAPER_TABLE1_TOML;
    let unknown = base.replace("speed_noise_mps", "speed_noise_mph");
    match Scenario::from_toml_str(&unknown) {
        Err(SimError::Toml { message }) => {
            assert!(message.contains("speed_noise_mph"), "{message}")
        }
        other => panic!("expected a TOML error, got {other:?}"),
    }
    let missing = base.replace("gyro_arw_deg_per_sqrt_h = 0.001", "");
    match Scenario::from_toml_str(&missing) {
        Err(SimError::Toml { message }) => {
            assert!(message.contains("gyro_arw_deg_per_sqrt_h"), "{message}")
        }
        other => panic!("expected a TOML error, got {other:?}"),
    }
    let mut sc = Scenario::paper_table1();
    sc.odometer.scale_factor_k = 0.0;
    assert!(matches!(
        simulate(&sc, 0),
        Err(SimError::InvalidField {
            field: "odometer.scale_factor_k",
            ..
        })
    ));
    let mut sc = Scenario::paper_table1();
    sc.segments[3].pitch_to_deg = Some(75.0);
    assert!(matches!(
        sc.validate(),
        Err(SimError::InvalidSegment {
            index: 3,
            field: "pitch_to_deg",
            ..
        })
    ));
    let mut sc = Scenario::paper_table1();
    sc.segments[0].duration_s = 90.004;
    assert!(matches!(
        sc.validate(),
        Err(SimError::DurationNotWholeSamples { .. })
    ));
    sc.segments.clear();
    assert_eq!(sc.validate(), Err(SimError::NoSegments));
    let mut sc = Scenario::paper_table1();
    sc.imu.gyro_bias_instability_deg_per_h = 0.01;
    assert!(matches!(
        sc.validate(),
        Err(SimError::InvalidField {
            field: "imu.gyro_bias_correlation_time_s",
            ..
        })
    ));
}

#[test]
fn noise_free_keeps_installation_and_drops_every_error() {
    let sc = Scenario::paper_table1();
    let nf = sc.noise_free();
    assert_eq!(nf.segments, sc.segments);
    assert_eq!(nf.odometer.scale_factor_k, 1.002);
    assert_eq!(nf.odometer.mounting_arcmin, [20.0, 10.0, 30.0]);
    assert_eq!(nf.odometer.lever_arm_m, [2.0, 5.0, -0.5]);
    let out = simulate(&nf, 5).unwrap();
    assert_eq!(out, simulate(&nf, 6).unwrap().with_seed(5));
}

impl crate::SimOutput {
    fn with_seed(mut self, seed: u64) -> Self {
        self.truth_params.seed = seed;
        self
    }
}

#[test]
fn heading_offset_rotates_the_drive() {
    let mut sc = busy().noise_free();
    sc.initial.heading_deg = 0.0;
    let a = simulate(&sc, 0).unwrap();
    let b = simulate(&sc.with_initial_heading_deg(90.0), 0).unwrap();
    for (x, y) in a.truth.iter().zip(&b.truth).step_by(50) {
        // Turning the whole drive 90° clockwise: v_E' = v_N, v_N' = −v_E.
        assert!((y.v_n.x() - x.v_n.y()).abs() < 1e-12 && (y.v_n.y() + x.v_n.x()).abs() < 1e-12);
        let dh = (y.attitude.heading_rad - x.attitude.heading_rad)
            .to_degrees()
            .rem_euclid(360.0);
        assert!((dh - 90.0).abs() < 1e-9, "{dh}");
    }
}

#[test]
fn paper_drive_has_type1_type2_and_type3_stretches() {
    let out = simulate(&Scenario::paper_table1().noise_free(), 0).unwrap();
    let idx = |t: f64| (t * 100.0).round() as usize;
    let f_b = |t: f64| out.imu[idx(t) - 1].dv_b.into_vector() / 0.01;
    let w_ib = |t: f64| out.imu[idx(t) - 1].dtheta_b.into_vector() / 0.01;
    // TYPE1 (Theorem 1): constant attitude, changing specific force — the
    // straight acceleration and deceleration.
    for (a, b) in [(90.5, 109.5), (570.5, 589.5)] {
        for t in [a, 0.5 * (a + b), b] {
            let w = out.truth[idx(t)].omega_nb_b.norm();
            assert!(w < 1e-15, "t={t}: ω_nb = {w:e}");
        }
        let df = (f_b(0.5 * (a + b)) - f_b(a)).norm();
        assert!(df > 0.5, "ḟ too small in [{a}, {b}]: {df}");
    }
    // TYPE2: constant attitude on different grades/cambers — the specific
    // forces (α = −f^b at constant speed) point in independent directions.
    let (flat, grade, camber) = (f_b(130.0), f_b(210.0), f_b(335.0));
    let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.angle(b).to_degrees();
    assert!(angle(&flat, &grade) > 3.5 && angle(&flat, &camber) > 2.5);
    let det = Matrix3::from_columns(&[flat.normalize(), grade.normalize(), camber.normalize()])
        .determinant()
        .abs();
    assert!(det > 1e-3, "TYPE2 directions nearly coplanar: {det}");
    // TYPE3: attitude manoeuvres with linearly independent ω̇_ib^b: a turn
    // (about up) and a grade change (about right).
    let w_dot = |t: f64| (w_ib(t + 0.5) - w_ib(t - 0.5)).normalize();
    let s = w_dot(147.0).cross(&w_dot(198.0)).norm();
    assert!(
        s > 0.9,
        "turn and pitch angular accelerations nearly parallel: {s}"
    );
}

mod properties {
    use proptest::prelude::*;

    use super::*;

    fn arb_segment() -> impl Strategy<Value = Segment> {
        (
            1u32..=20,
            proptest::option::of(0.0..30.0f64),
            // Within `Scenario::validate`'s limits (peak turn rate 2·90°/0.5 s < 10 rad/s).
            proptest::option::of(-90.0..90.0f64),
            proptest::option::of(-20.0..20.0f64),
            proptest::option::of(-20.0..20.0f64),
        )
            .prop_map(|(halves, speed, turn, pitch, roll)| Segment {
                duration_s: f64::from(halves) * 0.5,
                speed_to_mps: speed,
                turn_deg: turn,
                pitch_to_deg: pitch,
                roll_to_deg: roll,
                label: None,
            })
    }

    fn arb_scenario() -> impl Strategy<Value = Scenario> {
        (
            proptest::collection::vec(arb_segment(), 1..4),
            -80.0..80.0f64,
            prop::array::uniform3(-120.0..120.0f64),
            prop::array::uniform3(-6.0..6.0f64),
            0.5..2.0f64,
        )
            .prop_map(|(segments, lat, mount, arm, k)| {
                let mut sc = Scenario::paper_table1().noise_free();
                sc.location.lat_deg = lat;
                sc.odometer.mounting_arcmin = mount;
                sc.odometer.lever_arm_m = arm;
                sc.odometer.scale_factor_k = k;
                sc.segments = segments;
                sc
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// For any drive and installation, Q has no lateral or vertical
        /// velocity in m (eq. 5) and the odometer reads eq. (4) of the truth.
        #[test]
        fn any_drive_satisfies_eqs_4_and_5(sc in arb_scenario()) {
            let out = simulate(&sc, 0).unwrap();
            let c_b_m = odoins_attitude::MountingAngles { alpha_x_rad: (sc.odometer.mounting_arcmin[0]) * RAD_PER_ARCMIN, alpha_y_rad: (sc.odometer.mounting_arcmin[1]) * RAD_PER_ARCMIN, alpha_z_rad: (sc.odometer.mounting_arcmin[2]) * RAD_PER_ARCMIN }.c_b_m().into_matrix();
            let l_b = Vector3::from(sc.odometer.lever_arm_m);
            for (o, t) in out.odo.iter().zip(&out.truth[1..]) {
                let v_q_b = t.c_b_n.transpose().into_matrix() * t.v_n.as_vector()
                    + t.omega_nb_b.as_vector().cross(&l_b);
                let y = c_b_m * v_q_b / sc.odometer.scale_factor_k;
                prop_assert!(y.x.abs() < 1e-9 && y.z.abs() < 1e-9, "t={}: {y}", t.t_s);
                prop_assert!((y.y - o.speed_mps).abs() < 1e-9);
            }
        }

        /// Any valid scenario survives a TOML round trip unchanged.
        #[test]
        fn toml_round_trip(sc in arb_scenario()) {
            prop_assert_eq!(Scenario::from_toml_str(&sc.to_toml_string()).unwrap(), sc);
        }
    }
}

/// The 3-point rule the simulator uses against a 5-point reference (exact
/// for degree 9) over every 10 ms interval of a drive that moves every
/// channel at once, with boundaries inside intervals: the two agree to the
/// rounding of the increments, so the cheaper rule loses nothing.
#[test]
fn three_point_quadrature_matches_five_point_on_a_busy_drive() {
    use crate::simulate::{GL3, Interval, exact_increments};
    const GL5: [(f64, f64); 5] = [
        (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
        (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
        (0.0, 0.568_888_888_888_888_9),
        (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
        (0.906_179_845_938_664, 0.236_926_885_056_189_1),
    ];
    // The nodes are ±√(3/5) and 0; the weights integrate x⁴ exactly.
    assert!((GL3[2].0 - 0.6f64.sqrt()).abs() < 1e-16);
    let x4: f64 = GL3.iter().map(|(x, w)| w * x.powi(4)).sum();
    assert!((x4 - 0.4).abs() < 1e-15, "{x4}");
    let sc = busy();
    let tr = traj(&sc);
    let c_a_b = c_b_a(&sc).transpose();
    let l = &sc.location;
    let integ = PositionIntegrator::new(Vector3::new(
        l.lat_deg.to_radians(),
        l.lon_deg.to_radians(),
        l.height_m,
    ));
    let boundaries: Vec<f64> = tr.boundaries().collect();
    let (mut bi3, mut bi5) = (0, 0);
    let h = 0.01;
    let mut p = Vector3::zeros();
    let mut pdot = integ.rate(&p, &tr.eval(0.0).v_p_n);
    let (mut worst_theta, mut worst_v) = (0.0f64, 0.0f64);
    let (mut max_theta, mut max_v) = (0.0f64, 0.0f64);
    for k in 0..700 {
        let t0 = k as f64 * h;
        let k_mid = tr.eval(t0 + 0.5 * h);
        let k_end = tr.eval(t0 + h);
        let (p1, pdot1) = integ.step_with(&p, &pdot, h, &k_mid.v_p_n, &k_end.v_p_n);
        let iv = Interval {
            t0,
            t1: t0 + h,
            p0: p,
            pdot0: pdot,
            p1,
            pdot1,
            k_mid: &k_mid,
        };
        let (th3, v3) = exact_increments(&tr, &c_a_b, &integ, &boundaries, &mut bi3, &iv, &GL3);
        let (th5, v5) = exact_increments(&tr, &c_a_b, &integ, &boundaries, &mut bi5, &iv, &GL5);
        worst_theta = worst_theta.max((th3 - th5).norm());
        worst_v = worst_v.max((v3 - v5).norm());
        max_theta = max_theta.max(th5.norm());
        max_v = max_v.max(v5.norm());
        (p, pdot) = (p1, pdot1);
    }
    // The increments reach ~1e-2 rad and ~1e-1 m/s; 1e-14 of that is rounding.
    assert!(max_theta > 1e-3 && max_v > 1e-2, "{max_theta} {max_v}");
    assert!(
        worst_theta < 1e-14 * max_theta.max(1.0),
        "Δθ differs by {worst_theta:e} rad"
    );
    assert!(worst_v < 1e-13, "Δv differs by {worst_v:e} m/s");
}

/// The fused Earth terms are the separate formulas, to rounding.
#[test]
fn fused_navigation_terms_equal_the_separate_formulas() {
    for (lat_deg, h) in [(45.78, 120.0), (-33.9, -20.0), (0.0, 0.0), (80.0, 3000.0)] {
        let pos = Position::from_degrees(lat_deg, 126.0, h);
        let v = Vector3::new(12.0, -7.0, 0.4);
        let (w_ie, w_en, g) = earth::navigation_terms(&pos, &v);
        assert!((w_ie - earth::earth_rate_n(pos.lat_rad)).norm() < 1e-20);
        assert!((w_en - earth::transport_rate_n(&pos, &v)).norm() < 1e-18);
        assert!((g - earth::gravity_n(&pos)).norm() < 1e-14);
    }
}

/// `[gnss]` adds fixes on their own stream (IMU, odometer and truth are
/// unchanged), at the configured rate, with the configured white errors:
/// over the 600 s drive's fixes above 2 m/s the speed error's σ and the
/// course error's σ match the declared ones within 10 %, and their means are
/// within 4σ/√n of 0.
#[test]
fn gnss_fixes_have_the_declared_errors_and_disturb_nothing_else() {
    let base = Scenario::paper_table1();
    let mut sc = base.clone();
    sc.gnss = Some(crate::GnssConfig {
        rate_hz: 10.0,
        position_sigma_m: 2.5,
        speed_sigma_mps: 0.1,
        course_sigma_deg: 0.5,
        vertical_speed_sigma_mps: 0.15,
        lever_arm_m: [0.0, 1.0, 1.0],
    });
    let back = Scenario::from_toml_str(&sc.to_toml_string()).unwrap();
    assert_eq!(back, sc);
    assert!(!base.to_toml_string().contains("[gnss]"), "off by default");
    let a = simulate(&base, 4).unwrap();
    let b = simulate(&sc, 4).unwrap();
    assert!(a.gnss.is_empty());
    assert_eq!(
        (a.imu == b.imu, a.odo == b.odo, a.truth == b.truth),
        (true, true, true)
    );
    assert_eq!(b.gnss.len(), 6001);
    let (mut ds, mut dc) = (Vec::new(), Vec::new());
    let l = nalgebra::Vector3::new(0.0, 1.0, 1.0);
    for g in &b.gnss {
        let k = (g.t_s * 100.0).round() as usize;
        let t = &b.truth[k];
        let v = t.v_n.as_vector() + t.c_b_n.as_matrix() * t.omega_nb_b.as_vector().cross(&l);
        let speed = v.x.hypot(v.y);
        if speed > 2.0 {
            ds.push(g.speed_mps - speed);
            let mut d = g.course_deg.to_radians() - v.x.atan2(v.y);
            d = (d + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                - core::f64::consts::PI;
            dc.push(d.to_degrees());
        }
    }
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (
            m,
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
            n,
        )
    };
    for ((m, s, n), want) in [(stats(&ds), 0.1), (stats(&dc), 0.5)] {
        assert!(n > 4000.0, "{n} moving fixes");
        assert!((s / want - 1.0).abs() < 0.1, "σ {s} vs {want}");
        assert!(m.abs() < 4.0 * want / n.sqrt(), "mean {m}");
    }
}
