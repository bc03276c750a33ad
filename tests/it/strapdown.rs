//! Integration tests: strapdown. The Earth model against independent
//! geometry, the mechanization against closed-form motions (stationary,
//! Savage's coning, planar sculling, Schuler) and against an independent
//! RK4 integration of the continuous-time equations, the F matrix against
//! finite differences.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::strategies::arb_vec3;
use odoins_attitude::{
    Dcm, NavAttitude, RAD_PER_ARCSEC, Vec3, rotation_vector_to_matrix, skew, unskew,
};
use odoins_strapdown::earth::{
    WGS84_A_M, WGS84_E2, WGS84_OMEGA_IE_RADPS, earth_rate_n, gravity_n, meridian_radius_m,
    normal_gravity_mps2, normal_gravity_partials, position_rates, transport_rate_n,
    transverse_radius_m,
};
use odoins_strapdown::error_model::attitude_error_n;
use odoins_strapdown::{
    DynamicsModel, Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval,
    Strapdown, nav_derivative,
};
use proptest::prelude::*;

// ---------------------------------------------------------------- Earth model

/// ECEF position of a geodetic point (independent of the radii functions'
/// use in the navigation equations: the ellipsoid's parametric form).
fn ecef(p: &Geodetic) -> Vector3<f64> {
    let (sl, cl) = p.lat_rad.sin_cos();
    let (so, co) = p.lon_rad.sin_cos();
    let rn = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
    Vector3::new(
        (rn + p.height_m) * cl * co,
        (rn + p.height_m) * cl * so,
        (rn * (1.0 - WGS84_E2) + p.height_m) * sl,
    )
}

/// `C_n^e`: columns are the East, North, Up axes in ECEF.
fn c_n_e(p: &Geodetic) -> Matrix3<f64> {
    let (sl, cl) = p.lat_rad.sin_cos();
    let (so, co) = p.lon_rad.sin_cos();
    Matrix3::new(-so, -sl * co, cl * co, co, -sl * so, cl * so, 0.0, cl, sl)
}

fn moved(p: &Geodetic, v: &Vec3<N>, t: f64) -> Geodetic {
    let r = position_rates(p, v);
    Geodetic {
        lat_rad: p.lat_rad + r[0] * t,
        lon_rad: p.lon_rad + r[1] * t,
        height_m: p.height_m + r[2] * t,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Position rates: moving the geodetic coordinates at `position_rates`
    /// moves the ECEF point at `C_n^e v^n`.
    #[test]
    fn position_rates_match_ecef_velocity(
        lat in -80f64..80.0, lon in -179f64..179.0, h in -300f64..8000.0, v in arb_vec3::<N>(30.0),
    ) {
        let p = Geodetic::from_degrees(lat, lon, h);
        let tau = 1e-2;
        let fd = (ecef(&moved(&p, &v, tau)) - ecef(&moved(&p, &v, -tau))) / (2.0 * tau);
        let expect = c_n_e(&p) * v.as_vector();
        prop_assert!((fd - expect).norm() < 1e-6, "fd {fd:?} vs C_n^e v {expect:?}");
    }

    /// Transport rate vs finite differences of the ENU axes along a moving position:
    /// `Ċ_n^e = C_n^e [ω_en^n ×]`; Earth rate: `ω_ie^n = C_e^n [0 0 ω]ᵀ`.
    #[test]
    fn transport_and_earth_rate_match_enu_axes(
        lat in -80f64..80.0, lon in -179f64..179.0, h in -300f64..8000.0, v in arb_vec3::<N>(30.0),
    ) {
        let p = Geodetic::from_degrees(lat, lon, h);
        let tau = 1.0;
        let c_dot = (c_n_e(&moved(&p, &v, tau)) - c_n_e(&moved(&p, &v, -tau))) / (2.0 * tau);
        let w_fd = unskew(&(c_n_e(&p).transpose() * c_dot));
        let w = transport_rate_n(&p, &v).into_vector();
        prop_assert!((w_fd - w).norm() < 1e-14 + 1e-9 * w.norm(), "fd {w_fd:?} vs ω_en {w:?}");
        let w_ie = c_n_e(&p).transpose() * Vector3::new(0.0, 0.0, WGS84_OMEGA_IE_RADPS);
        prop_assert!((w_ie - earth_rate_n(p.lat_rad).into_vector()).norm() < 1e-18);
    }
}

#[test]
fn radii_match_ellipsoid_geometry() {
    // R_N is the distance along the normal to the polar axis; R_M the radius
    // of curvature of the meridian: check R_M against the arc length of the
    // meridian between two nearby latitudes.
    for lat_deg in [0.0, 30.0, 60.0, 89.0] {
        let lat = f64::to_radians(lat_deg);
        let d = 1e-5;
        let a = ecef(&Geodetic {
            lat_rad: lat - d,
            lon_rad: 0.0,
            height_m: 0.0,
        });
        let b = ecef(&Geodetic {
            lat_rad: lat + d,
            lon_rad: 0.0,
            height_m: 0.0,
        });
        let rm_fd = (b - a).norm() / (2.0 * d);
        let rm = meridian_radius_m(lat);
        assert!(
            (rm_fd - rm).abs() < 1e-3,
            "lat {lat_deg}: R_M {rm} vs arc {rm_fd}"
        );
        let r = ecef(&Geodetic {
            lat_rad: lat,
            lon_rad: 0.0,
            height_m: 0.0,
        });
        if lat_deg < 89.0 {
            let rn_geom = r.x / lat.cos();
            assert!((rn_geom - transverse_radius_m(lat)).abs() < 1e-6);
        }
    }
}

#[test]
fn normal_gravity_matches_published_values() {
    // NIMA TR8350.2 Table 3.4: γ_e = 9.7803253359, γ_p = 9.8321849378 m/s².
    let eq = normal_gravity_mps2(&Geodetic::from_degrees(0.0, 0.0, 0.0));
    let pole = normal_gravity_mps2(&Geodetic::from_degrees(90.0, 0.0, 0.0));
    assert!((eq - 9.780_325_335_9).abs() < 1e-9, "equator {eq}");
    assert!((pole - 9.832_184_937_8).abs() < 1e-8, "pole {pole}");
    // Free-air gradient ≈ −0.3086 mGal/m = −3.086e-6 s⁻² at mid-latitudes.
    let p45 = Geodetic::from_degrees(45.0, 0.0, 0.0);
    let (_, dg_dh) = normal_gravity_partials(&p45);
    assert!((dg_dh + 3.086e-6).abs() < 0.01e-6, "∂γ/∂h {dg_dh:e}");
    let up = normal_gravity_mps2(&Geodetic::from_degrees(45.0, 0.0, 1000.0));
    let down = normal_gravity_mps2(&p45);
    assert!(((up - down) / 1000.0 - dg_dh).abs() < 1e-9);
    assert_eq!(gravity_n(&p45).z(), -down);
}

// F against finite differences of the exact error rate is a property test of
// the crate itself (`odoins-strapdown/src/tests.rs`), with its oracle there.

// ------------------------------------------------------------- stationary

fn stationary_increment(s: &NavState, dt: SampleInterval) -> ImuIncrement {
    let c_n_b = s.c_b_n.transpose();
    ImuIncrement {
        dtheta_b: (c_n_b * earth_rate_n(s.pos.lat_rad)) * dt.seconds(),
        dv_b: (c_n_b * (-gravity_n(&s.pos))) * dt.seconds(),
    }
}

fn horizontal_distance_m(a: &Geodetic, b: &Geodetic) -> Vector3<f64> {
    Vector3::new(
        (a.lon_rad - b.lon_rad) * (transverse_radius_m(b.lat_rad) + b.height_m) * b.lat_rad.cos(),
        (a.lat_rad - b.lat_rad) * (meridian_radius_m(b.lat_rad) + b.height_m),
        a.height_m - b.height_m,
    )
}

#[test]
fn stationary_one_hour_at_100_hz_stays_put() {
    let dt = SampleInterval::from_hz(100.0).expect("positive");
    let cases = [
        (
            Geodetic::from_degrees(45.75, 126.63, 150.0),
            NavAttitude {
                pitch_rad: 0.02,
                roll_rad: -0.01,
                heading_rad: 0.7,
            },
        ),
        (
            Geodetic::from_degrees(-33.9, 18.4, 20.0),
            NavAttitude {
                pitch_rad: -0.3,
                roll_rad: 0.5,
                heading_rad: -2.5,
            },
        ),
        (
            Geodetic::from_degrees(78.0, 15.0, 1000.0),
            NavAttitude {
                pitch_rad: 0.0,
                roll_rad: 0.0,
                heading_rad: 0.0,
            },
        ),
    ];
    for (pos, att) in cases {
        let start = NavState {
            c_b_n: att.to_dcm(),
            v_n: Vec3::zeros(),
            pos,
        };
        let inc = stationary_increment(&start, dt);
        let mut ins = Strapdown::new(start, dt, MechanizationConfig::full());
        let t0 = Instant::now();
        for _ in 0..360_000 {
            ins.step(&inc);
        }
        let elapsed = t0.elapsed().as_secs_f64();
        let s = ins.state();
        let dp = horizontal_distance_m(&s.pos, &pos).norm();
        let datt = attitude_error_n(&s.c_b_n, &start.c_b_n).norm() / RAD_PER_ARCSEC;
        let ortho = s.c_b_n.orthonormality_error();
        println!(
            "stationary 1 h @ {:.1}°: position drift {dp:.3e} m, attitude drift {datt:.3e}″, \
             |v| {:.3e} m/s, ‖CCᵀ−I‖ {ortho:.1e}, {elapsed:.3} s for 360 000 steps",
            pos.lat_rad.to_degrees(),
            s.v_n.norm()
        );
        assert_eq!(ins.sample_index(), 360_000);
        // Body fixed in n: ω_nb^b vanishes (up to the transport rate of the
        // residual velocity, |δv|/R ≈ 5e-14 rad/s); f^b is the sensed mean.
        assert!(
            ins.omega_nb_b().norm() < 1e-13,
            "ω_nb {:?}",
            ins.omega_nb_b()
        );
        assert!((ins.f_b() - inc.dv_b / dt.seconds()).norm() < 1e-15);
        assert!(dp < 1e-3, "position drift {dp:e} m");
        assert!(datt < 1e-3, "attitude drift {datt:e} arcsec");
        assert!(ortho < 1e-14, "orthonormality {ortho:e}");
        // Generous bound: the machine is shared; the bench gives the real figure.
        assert!(elapsed < 3.0, "{elapsed} s for 360 000 steps");
    }
}

#[test]
fn rate_path_equals_increment_path() {
    let dt = SampleInterval::from_hz(200.0).expect("positive");
    let start = NavState {
        c_b_n: NavAttitude {
            pitch_rad: 0.1,
            roll_rad: 0.2,
            heading_rad: 0.3,
        }
        .to_dcm(),
        v_n: Vec3::new(3.0, -2.0, 0.1),
        pos: Geodetic::from_degrees(30.0, 100.0, 50.0),
    };
    let mut a = Strapdown::new(start, dt, MechanizationConfig::full());
    let mut b = a.clone();
    for k in 0..200 {
        let t = dt.time_of(k);
        let w = Vec3::<B>::new(0.1 * t.sin(), 0.05, -0.02 * t);
        let f = Vec3::<B>::new(0.3, 1.0 * t.cos(), 9.8);
        a.step_rates(w, f);
        b.step(&ImuIncrement::from_rates(w, f, dt));
    }
    assert_eq!(a.state(), b.state());
    assert!((a.omega_ib_b() - b.last_increment().dtheta_b / dt.seconds()).norm() < 1e-15);
    assert!((a.time_s() - 1.0).abs() < 1e-15);
}

// -------------------------------------------- independent truth integrator

/// Inputs as functions of time: `ω_ib^b(t)`, `f^b(t)`.
trait Motion {
    fn omega_ib_b(&self, t: f64) -> Vector3<f64>;
    fn f_b(&self, t: f64) -> Vector3<f64>;
    /// Closed-form `∫ ω_ib^b dt` over `[t0, t1]`.
    fn dtheta(&self, t0: f64, t1: f64) -> Vector3<f64>;
    /// `∫ f^b dt` over `[t0, t1]` (closed form or Gauss–Legendre, exact to round-off).
    fn dv(&self, t0: f64, t1: f64) -> Vector3<f64> {
        gauss5(|t| self.f_b(t), t0, t1)
    }
}

/// Five-point Gauss–Legendre quadrature (exact for degree 9).
fn gauss5(f: impl Fn(f64) -> Vector3<f64>, a: f64, b: f64) -> Vector3<f64> {
    const X: [f64; 5] = [
        0.0,
        -0.538_469_310_105_683,
        0.538_469_310_105_683,
        -0.906_179_845_938_664,
        0.906_179_845_938_664,
    ];
    const W: [f64; 5] = [
        0.568_888_888_888_889,
        0.478_628_670_499_366,
        0.478_628_670_499_366,
        0.236_926_885_056_189,
        0.236_926_885_056_189,
    ];
    let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
    (0..5).map(|i| f(m + r * X[i]) * W[i]).sum::<Vector3<f64>>() * r
}

/// Truth: classical RK4 of eqs. (1)–(2) plus position (`nav_derivative`,
/// full model) with `sub` sub-steps per sample. Independent of the
/// mechanization's discrete algorithm.
struct Truth {
    c: Matrix3<f64>,
    v: Vector3<f64>,
    p: Vector3<f64>,
}

impl Truth {
    fn new(s: &NavState) -> Self {
        Self {
            c: *s.c_b_n.as_matrix(),
            v: s.v_n.into_vector(),
            p: Vector3::new(s.pos.lat_rad, s.pos.lon_rad, s.pos.height_m),
        }
    }
    fn state(&self) -> NavState {
        NavState {
            c_b_n: Dcm::from_matrix_unchecked(self.c),
            v_n: Vec3::from_vector(self.v),
            pos: Geodetic {
                lat_rad: self.p.x,
                lon_rad: self.p.y,
                height_m: self.p.z,
            },
        }
    }
    fn deriv(
        c: &Matrix3<f64>,
        v: &Vector3<f64>,
        p: &Vector3<f64>,
        w: &Vector3<f64>,
        f: &Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) {
        let s = NavState {
            c_b_n: Dcm::from_matrix_unchecked(*c),
            v_n: Vec3::from_vector(*v),
            pos: Geodetic {
                lat_rad: p.x,
                lon_rad: p.y,
                height_m: p.z,
            },
        };
        let r = nav_derivative(
            &s,
            &Vec3::from_vector(*w),
            &Vec3::from_vector(*f),
            DynamicsModel::Full,
        );
        let c_dot = c * skew(w) - skew(r.omega_in_n.as_vector()) * c;
        (c_dot, r.v_dot_n.into_vector(), Vector3::from(r.pos_dot))
    }
    fn advance(&mut self, motion: &impl Motion, t0: f64, t1: f64, sub: usize) {
        let h = (t1 - t0) / sub as f64;
        for i in 0..sub {
            let t = t0 + h * i as f64;
            let (w1, f1) = (motion.omega_ib_b(t), motion.f_b(t));
            let (w2, f2) = (motion.omega_ib_b(t + 0.5 * h), motion.f_b(t + 0.5 * h));
            let (w4, f4) = (motion.omega_ib_b(t + h), motion.f_b(t + h));
            let (c, v, p) = (self.c, self.v, self.p);
            let k1 = Self::deriv(&c, &v, &p, &w1, &f1);
            let k2 = Self::deriv(
                &(c + k1.0 * (0.5 * h)),
                &(v + k1.1 * (0.5 * h)),
                &(p + k1.2 * (0.5 * h)),
                &w2,
                &f2,
            );
            let k3 = Self::deriv(
                &(c + k2.0 * (0.5 * h)),
                &(v + k2.1 * (0.5 * h)),
                &(p + k2.2 * (0.5 * h)),
                &w2,
                &f2,
            );
            let k4 = Self::deriv(&(c + k3.0 * h), &(v + k3.1 * h), &(p + k3.2 * h), &w4, &f4);
            self.c += (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0) * (h / 6.0);
            self.v += (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1) * (h / 6.0);
            self.p += (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2) * (h / 6.0);
        }
    }
}

/// Runs the mechanization and the truth side by side; calls `record(t, ins, truth)` after each sample.
fn run_against_truth(
    motion: &impl Motion,
    start: NavState,
    dt: SampleInterval,
    cfg: MechanizationConfig,
    samples: u64,
    sub: usize,
    mut record: impl FnMut(f64, &NavState, &NavState),
) {
    let mut ins = Strapdown::new(start, dt, cfg);
    let mut truth = Truth::new(&start);
    for k in 1..=samples {
        let (t0, t1) = (dt.time_of(k - 1), dt.time_of(k));
        let inc = ImuIncrement {
            dtheta_b: Vec3::from_vector(motion.dtheta(t0, t1)),
            dv_b: Vec3::from_vector(motion.dv(t0, t1)),
        };
        ins.step(&inc);
        truth.advance(motion, t0, t1, sub);
        record(t1, ins.state(), &truth.state());
    }
}

/// Least-squares slope of `y` against `t`.
fn slope(t: &[f64], y: &[f64]) -> f64 {
    let n = t.len() as f64;
    let (mt, my) = (t.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = t.iter().zip(y).map(|(a, b)| (a - mt) * (b - my)).sum();
    let sxx: f64 = t.iter().map(|a| (a - mt) * (a - mt)).sum();
    sxy / sxx
}

// ----------------------------------------------------------------- coning

/// Savage's classical coning: body attitude relative to a frame R fixed in
/// inertial space `C_b^R(t) = exp([φ(t)×])`, `φ(t) = α [0, cos Ωt, sin Ωt]`
/// (half-cone angle α about R's x axis). Body rate (checked below against
/// finite differences of the closed-form attitude):
/// `ω = [−Ω(1 − cos α), −Ω sin α sin Ωt, Ω sin α cos Ωt]`.
/// The specific force is the reaction to gravity at the start, fixed in R.
struct Coning {
    alpha: f64,
    big_omega: f64,
    c_r_n0: Matrix3<f64>,
    f_r: Vector3<f64>,
}

impl Coning {
    fn c_b_r(&self, t: f64) -> Matrix3<f64> {
        let (s, c) = (self.big_omega * t).sin_cos();
        rotation_vector_to_matrix(&Vector3::new(0.0, self.alpha * c, self.alpha * s))
    }
}

impl Motion for Coning {
    fn omega_ib_b(&self, t: f64) -> Vector3<f64> {
        let (a, w) = (self.alpha, self.big_omega);
        let (s, c) = (w * t).sin_cos();
        Vector3::new(-w * (1.0 - a.cos()), -w * a.sin() * s, w * a.sin() * c)
    }
    fn f_b(&self, t: f64) -> Vector3<f64> {
        self.c_b_r(t).transpose() * self.f_r
    }
    fn dtheta(&self, t0: f64, t1: f64) -> Vector3<f64> {
        let (a, w) = (self.alpha, self.big_omega);
        Vector3::new(
            -w * (1.0 - a.cos()) * (t1 - t0),
            a.sin() * ((w * t1).cos() - (w * t0).cos()),
            a.sin() * ((w * t1).sin() - (w * t0).sin()),
        )
    }
}

#[test]
fn coning_body_rate_matches_closed_form_attitude() {
    let m = Coning {
        alpha: 0.3,
        big_omega: 7.0,
        c_r_n0: Matrix3::identity(),
        f_r: Vector3::zeros(),
    };
    for &t in &[0.0, 0.1, 0.77, 2.0] {
        let e = 1e-6;
        let c_dot = (m.c_b_r(t + e) - m.c_b_r(t - e)) / (2.0 * e);
        let w_fd = unskew(&(m.c_b_r(t).transpose() * c_dot));
        assert!(
            (w_fd - m.omega_ib_b(t)).norm() < 1e-8,
            "t {t}: fd {w_fd:?} vs {:?}",
            m.omega_ib_b(t)
        );
        let th = m.dtheta(t, t + 0.01);
        let q = gauss5(|s| m.omega_ib_b(s), t, t + 0.01);
        assert!((th - q).norm() < 1e-15);
    }
}

/// Drift rate of the attitude error about the coning axis (rad/s).
fn coning_drift_rate(
    cfg: MechanizationConfig,
    alpha: f64,
    big_omega: f64,
    dt: SampleInterval,
    seconds: f64,
) -> f64 {
    let pos = Geodetic::from_degrees(40.0, 116.0, 50.0);
    let c_b_n0 = NavAttitude {
        pitch_rad: 0.0,
        roll_rad: 0.0,
        heading_rad: 0.4,
    }
    .to_dcm();
    // R coincides with n(0) rotated so that body(0) = exp(φ(0)) in R.
    let m0 = Coning {
        alpha,
        big_omega,
        c_r_n0: Matrix3::identity(),
        f_r: Vector3::zeros(),
    };
    let c_r_n0 = c_b_n0.as_matrix() * m0.c_b_r(0.0).transpose();
    let f_r = c_r_n0.transpose() * (-gravity_n(&pos).into_vector());
    let motion = Coning {
        alpha,
        big_omega,
        c_r_n0,
        f_r,
    };
    let start = NavState {
        c_b_n: c_b_n0,
        v_n: Vec3::zeros(),
        pos,
    };
    let axis_n = motion.c_r_n0 * Vector3::x();
    let samples = (seconds / dt.seconds()).round() as u64;
    let (mut ts, mut ys) = (Vec::new(), Vec::new());
    let every = (0.1 / dt.seconds()).round() as u64;
    let mut k = 0u64;
    run_against_truth(&motion, start, dt, cfg, samples, 10, |t, ins, truth| {
        k += 1;
        if k.is_multiple_of(every) {
            ts.push(t);
            ys.push(
                attitude_error_n(&ins.c_b_n, &truth.c_b_n)
                    .into_vector()
                    .dot(&axis_n),
            );
        }
    });
    slope(&ts, &ys)
}

#[test]
fn savage_coning_drift_matches_theory() {
    let (alpha, big_omega) = (0.02f64, 2.0 * core::f64::consts::PI * 2.0);
    let dt = SampleInterval::from_hz(100.0).expect("positive");
    let x = big_omega * dt.seconds();
    let s2 = alpha.sin().powi(2);
    // Exact first-order coning term per interval: ½∫θ×ω dt = ½ sin²α (x − sin x) about x,
    // i.e. rate sin²α (x − sin x) / (2T) ≈ Ω α² x² / 12.
    let uncorr_exact = s2 * (x - x.sin()) / (2.0 * dt.seconds());
    let uncorr_approx = big_omega * alpha * alpha * x * x / 12.0;
    // Two-sample correction Δθ₁×Δθ₂/12 has x component ⅓ sin²α sin²(x/2) sin x,
    // leaving sin²α [½(x − sin x) − ⅓ sin²(x/2) sin x] = sin²α (x⁵/60 + O(x⁷)).
    let corr_exact =
        s2 * (0.5 * (x - x.sin()) - (x / 2.0).sin().powi(2) * x.sin() / 3.0) / dt.seconds();
    let corr_approx = big_omega * alpha * alpha * x.powi(4) / 60.0;
    let without = coning_drift_rate(
        MechanizationConfig::full().with_coning(false),
        alpha,
        big_omega,
        dt,
        30.0,
    );
    let with = coning_drift_rate(MechanizationConfig::full(), alpha, big_omega, dt, 30.0);
    println!(
        "coning α={alpha} Ω={big_omega:.3} T={}: without correction {without:.4e} rad/s \
         (theory exact {uncorr_exact:.4e}, Ωα²(ΩT)²/12 = {uncorr_approx:.4e}); with {with:.4e} rad/s \
         (theory exact {corr_exact:.4e}, Ωα²(ΩT)⁴/60 = {corr_approx:.4e})",
        dt.seconds()
    );
    assert!(
        (without / uncorr_approx - 1.0).abs() < 0.2,
        "without: {without:e} vs {uncorr_approx:e}"
    );
    assert!(
        (with / corr_approx - 1.0).abs() < 0.2,
        "with: {with:e} vs {corr_approx:e}"
    );
    // The exact expressions agree more tightly still (they include the higher-order terms in x).
    assert!(
        (without / uncorr_exact - 1.0).abs() < 0.02,
        "without: {without:e} vs {uncorr_exact:e}"
    );
    assert!(
        (with / corr_exact - 1.0).abs() < 0.05,
        "with: {with:e} vs {corr_exact:e}"
    );
}

// ---------------------------------------------------------------- sculling

/// Planar sculling: body rocks about x relative to R, `θx = θ0 sin Ωt`
/// (`ω_x = θ0 Ω cos Ωt`), while sensing `f_y = A sin Ωt` on top of the
/// reaction to gravity (fixed in R). The in-phase rotation and acceleration
/// rectify into a steady acceleration `≈ A θ0 / 2` along R's z axis.
struct Sculling {
    theta0: f64,
    big_omega: f64,
    amp: f64,
    f_r: Vector3<f64>,
}

impl Sculling {
    fn c_b_r(&self, t: f64) -> Matrix3<f64> {
        rotation_vector_to_matrix(&Vector3::new(
            self.theta0 * (self.big_omega * t).sin(),
            0.0,
            0.0,
        ))
    }
}

impl Motion for Sculling {
    fn omega_ib_b(&self, t: f64) -> Vector3<f64> {
        Vector3::new(
            self.theta0 * self.big_omega * (self.big_omega * t).cos(),
            0.0,
            0.0,
        )
    }
    fn f_b(&self, t: f64) -> Vector3<f64> {
        self.c_b_r(t).transpose() * self.f_r
            + Vector3::new(0.0, self.amp * (self.big_omega * t).sin(), 0.0)
    }
    fn dtheta(&self, t0: f64, t1: f64) -> Vector3<f64> {
        let w = self.big_omega;
        Vector3::new(self.theta0 * ((w * t1).sin() - (w * t0).sin()), 0.0, 0.0)
    }
}

fn sculling_velocity_error(cfg: MechanizationConfig, seconds: f64) -> f64 {
    let dt = SampleInterval::from_hz(200.0).expect("positive");
    let pos = Geodetic::from_degrees(35.0, 139.0, 30.0);
    // Rolled 90°: the body x (rocking) axis is vertical, so the reaction to
    // gravity lies along the rotation axis and only the A sin Ωt force sculls.
    // (With gravity across the rocking axis the second-order rotation term
    // −(1/12) ω×(ω×f) T² ≈ 3e-7 m/s², which no two-sample sculling algorithm
    // models, would hide the sculling residual.)
    let c_b_n0 = NavAttitude {
        pitch_rad: 0.0,
        roll_rad: core::f64::consts::FRAC_PI_2,
        heading_rad: 1.2,
    }
    .to_dcm();
    let f_r = c_b_n0.as_matrix().transpose() * (-gravity_n(&pos).into_vector());
    // C_b^R(0) = I, R = b(0): f^R is the reaction to gravity resolved in b(0).
    let motion = Sculling {
        theta0: 0.01,
        big_omega: 2.0 * core::f64::consts::PI * 2.0,
        amp: 1.0,
        f_r,
    };
    let start = NavState {
        c_b_n: c_b_n0,
        v_n: Vec3::zeros(),
        pos,
    };
    let samples = (seconds / dt.seconds()).round() as u64;
    let mut last = 0.0;
    run_against_truth(&motion, start, dt, cfg, samples, 10, |_, ins, truth| {
        last = (ins.v_n - truth.v_n).norm();
    });
    last
}

#[test]
fn planar_sculling_correction_gains_two_orders() {
    let seconds = 20.0;
    let without =
        sculling_velocity_error(MechanizationConfig::full().with_sculling(false), seconds);
    let with = sculling_velocity_error(MechanizationConfig::full(), seconds);
    println!(
        "sculling 200 Hz, θ0 = 0.01 rad, A = 1 m/s², 2 Hz, {seconds} s: velocity error without \
         {without:.3e} m/s, with {with:.3e} m/s, ratio {:.0}",
        without / with
    );
    assert!(without > 100.0 * with, "without {without:e}, with {with:e}");
}

// ----------------------------------------------------------------- Schuler

/// Upward zero crossings of `y(t)` (linear interpolation).
fn upward_crossings(t: &[f64], y: &[f64]) -> Vec<f64> {
    t.windows(2)
        .zip(y.windows(2))
        .filter(|(_, w)| w[0] < 0.0 && w[1] >= 0.0)
        .map(|(tt, w)| tt[0] + (tt[1] - tt[0]) * (-w[0]) / (w[1] - w[0]))
        .collect()
}

#[test]
fn schuler_period_from_initial_velocity_error() {
    // At the equator, so that Earth rate does not split the oscillation
    // (Foucault modulation ∝ ω_ie sin L); vertical channel held (as a baro-aided
    // INS would), since the free inertial vertical channel diverges.
    let dt = SampleInterval::from_hz(10.0).expect("positive");
    let pos = Geodetic::from_degrees(0.0, 30.0, 0.0);
    let truth = NavState {
        c_b_n: NavAttitude {
            pitch_rad: 0.0,
            roll_rad: 0.0,
            heading_rad: 0.3,
        }
        .to_dcm(),
        v_n: Vec3::zeros(),
        pos,
    };
    let inc = stationary_increment(&truth, dt);
    let mut start = truth;
    start.v_n = Vec3::new(0.0, 0.1, 0.0);
    let mut ins = Strapdown::new(start, dt, MechanizationConfig::full());
    let (mut ts, mut vn) = (Vec::new(), Vec::new());
    let g = normal_gravity_mps2(&pos);
    let expected =
        2.0 * core::f64::consts::PI * ((meridian_radius_m(0.0) + pos.height_m) / g).sqrt();
    let samples = (3.3 * expected / dt.seconds()) as u64;
    for _ in 0..samples {
        ins.step(&inc);
        let s = ins.state_mut();
        s.v_n = Vec3::new(s.v_n.x(), s.v_n.y(), 0.0);
        s.pos.height_m = pos.height_m;
        ts.push(ins.time_s());
        vn.push(ins.state().v_n.y());
    }
    let zc = upward_crossings(&ts, &vn);
    assert!(zc.len() >= 3, "only {} crossings", zc.len());
    let period = (zc[zc.len() - 1] - zc[0]) / (zc.len() - 1) as f64;
    let nominal = 2.0 * core::f64::consts::PI * (WGS84_A_M / 9.80665).sqrt();
    println!(
        "Schuler: measured period {:.2} min, 2π√((R_M+h)/g) = {:.2} min ({:+.3} %), \
         2π√(a/g₀) = {:.2} min",
        period / 60.0,
        expected / 60.0,
        100.0 * (period / expected - 1.0),
        nominal / 60.0
    );
    assert!(
        (period / expected - 1.0).abs() < 0.005,
        "period {period} s vs {expected} s"
    );
    // The amplitude stays at the initial error (undamped, not growing).
    let max_late = vn[vn.len() / 2..]
        .iter()
        .fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(
        (max_late / 0.1 - 1.0).abs() < 0.05,
        "late amplitude {max_late}"
    );
}

// ------------------------------------------------- simplified model effect

/// Driving east at constant speed along a parallel: the body is fixed in the
/// n frame, so the exact increments are constant:
/// `Δθ = C_n^b (ω_ie + ω_en) T`, `Δv = C_n^b ((2ω_ie + ω_en) × v − g) T`.
#[test]
fn simplified_model_error_is_measured() {
    let dt = SampleInterval::from_hz(100.0).expect("positive");
    let pos = Geodetic::from_degrees(45.0, 10.0, 100.0);
    let v = Vec3::<N>::new(20.0, 0.0, 0.0);
    let c_b_n = NavAttitude {
        pitch_rad: 0.0,
        roll_rad: 0.0,
        heading_rad: core::f64::consts::FRAC_PI_2,
    }
    .to_dcm();
    let c_n_b = c_b_n.transpose();
    let w_ie = earth_rate_n(pos.lat_rad);
    let w_en = transport_rate_n(&pos, &v);
    let inc = ImuIncrement {
        dtheta_b: (c_n_b * (w_ie + w_en)) * dt.seconds(),
        dv_b: (c_n_b * ((w_ie * 2.0 + w_en).cross(&v) - gravity_n(&pos))) * dt.seconds(),
    };
    let start = NavState { c_b_n, v_n: v, pos };
    let seconds = 60.0;
    let samples = (seconds / dt.seconds()) as u64;
    let mut full = Strapdown::new(start, dt, MechanizationConfig::full());
    let mut simp = Strapdown::new(start, dt, MechanizationConfig::paper_simplified());
    for _ in 0..samples {
        full.step(&inc);
        simp.step(&inc);
    }
    let truth_lon = pos.lon_rad + position_rates(&pos, &v)[1] * seconds;
    let truth_pos = Geodetic {
        lon_rad: truth_lon,
        ..pos
    };
    let full_dv = (full.state().v_n - v).norm();
    let full_dp = horizontal_distance_m(&full.state().pos, &truth_pos).norm();
    let dv = simp.state().v_n - v;
    let dp = horizontal_distance_m(&simp.state().pos, &truth_pos);
    // First-order predictions from the dropped terms: north from the Coriolis
    // and transport terms (2ω_ie + ω_en)_U v_E t, east from the tilt −ω_en t
    // left in the attitude: g ω_en,N t²/2.
    let w = w_ie * 2.0 + w_en;
    let pred_n = w.z() * v.x() * seconds;
    let pred_e = normal_gravity_mps2(&pos) * w_en.y() * seconds * seconds / 2.0;
    println!(
        "east 20 m/s at 45°N, 60 s: full model |δv| {full_dv:.2e} m/s |δp| {full_dp:.2e} m; \
         simplified δv = [{:.4}, {:.4}, {:.4}] m/s (predicted N {pred_n:.4}, E {pred_e:.4}), \
         δp = [{:.2}, {:.2}, {:.2}] m",
        dv.x(),
        dv.y(),
        dv.z(),
        dp.x,
        dp.y,
        dp.z
    );
    // The full model sees the body fixed in n; the simplified one (eq. 10)
    // sees the transport rate as body motion.
    assert!(full.omega_nb_b().norm() < 1e-15, "{:?}", full.omega_nb_b());
    let seen = simp.omega_nb_b() - simp.state().c_b_n.transpose() * w_en;
    assert!(
        seen.norm() < 1e-7,
        "simplified ω_nb − C_n^b ω_en = {seen:?}"
    );
    assert!(
        full_dv < 1e-6 && full_dp < 1e-4,
        "full model: {full_dv:e} m/s {full_dp:e} m"
    );
    assert!(
        (dv.y() / pred_n - 1.0).abs() < 0.05,
        "north {} vs {pred_n}",
        dv.y()
    );
    assert!(
        (dv.x() / pred_e - 1.0).abs() < 0.1,
        "east {} vs {pred_e}",
        dv.x()
    );
}

// ------------------------------------------------ general motion, convergence

/// A smooth manoeuvre: rates and specific forces as sums of sinusoids on top
/// of the reaction to gravity at the start (fixed in the body, so the vehicle
/// wanders, turns and accelerates).
struct Wander {
    w_amp: Vector3<f64>,
    w_freq: Vector3<f64>,
    f_amp: Vector3<f64>,
    f_freq: Vector3<f64>,
    f0: Vector3<f64>,
}

impl Motion for Wander {
    fn omega_ib_b(&self, t: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.w_amp[i] * (self.w_freq[i] * t).sin())
    }
    fn f_b(&self, t: f64) -> Vector3<f64> {
        self.f0 + Vector3::from_fn(|i, _| self.f_amp[i] * (self.f_freq[i] * t).cos())
    }
    fn dtheta(&self, t0: f64, t1: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            let w = self.w_freq[i];
            self.w_amp[i] * ((w * t0).cos() - (w * t1).cos()) / w
        })
    }
}

/// Final attitude (rad) and velocity (m/s) errors against the RK4 truth.
fn wander_errors(motion: &Wander, start: NavState, rate_hz: f64, seconds: f64) -> (f64, f64) {
    let dt = SampleInterval::from_hz(rate_hz).expect("positive");
    let samples = (seconds * rate_hz).round() as u64;
    let sub = (4000.0 / rate_hz) as usize;
    let (mut att, mut vel) = (0.0, 0.0);
    run_against_truth(
        motion,
        start,
        dt,
        MechanizationConfig::full(),
        samples,
        sub,
        |_, ins, truth| {
            att = attitude_error_n(&ins.c_b_n, &truth.c_b_n).norm();
            vel = (ins.v_n - truth.v_n).norm();
        },
    );
    (att, vel)
}

#[test]
fn general_motion_converges_at_second_order() {
    // Same truth sampled at 100 and 200 Hz: a consistent second-order
    // algorithm quarters its error when the interval halves.
    let cases = [
        (
            Vector3::new(0.2, 0.1, 0.3),
            Vector3::new(1.3, 2.1, 0.7),
            20.0,
            0.6,
            45.0,
        ),
        (
            Vector3::new(0.05, 0.3, 0.1),
            Vector3::new(3.0, 1.1, 1.9),
            5.0,
            -0.3,
            -20.0,
        ),
    ];
    for (w_amp, w_freq, speed, heading, lat) in cases {
        let pos = Geodetic::from_degrees(lat, 10.0, 200.0);
        let c_b_n = NavAttitude {
            pitch_rad: 0.05,
            roll_rad: -0.04,
            heading_rad: heading,
        }
        .to_dcm();
        let f0 = c_b_n.transpose().into_matrix() * (-gravity_n(&pos).into_vector());
        let motion = Wander {
            w_amp,
            w_freq,
            f_amp: Vector3::new(1.0, 2.0, 0.5),
            f_freq: Vector3::new(0.9, 1.7, 2.3),
            f0,
        };
        let v_n = c_b_n * Vec3::<B>::new(0.0, speed, 0.0);
        let start = NavState { c_b_n, v_n, pos };
        let (a1, v1) = wander_errors(&motion, start, 100.0, 30.0);
        let (a2, v2) = wander_errors(&motion, start, 200.0, 30.0);
        println!(
            "wander {w_amp:?}: 100 Hz att {a1:.3e} rad vel {v1:.3e} m/s; 200 Hz att {a2:.3e} \
             vel {v2:.3e}; ratios {:.2}, {:.2}",
            a1 / a2,
            v1 / v2
        );
        assert!(
            a1 < 1e-6 && v1 < 1e-3,
            "100 Hz errors {a1:e} rad {v1:e} m/s"
        );
        assert!(
            v1 / v2 > 3.5 && v1 / v2 < 4.5,
            "velocity error ratio {}",
            v1 / v2
        );
        assert!(a1 / a2 > 3.5, "attitude error ratio {}", a1 / a2);
    }
}

#[test]
fn mechanization_config_round_trips_and_rejects_unknown_fields() {
    let cfg = MechanizationConfig::paper_simplified().with_sculling(false);
    let text = serde_json::to_string(&cfg).expect("serialisable");
    assert_eq!(
        text,
        r#"{"model":"paper_simplified","coning":true,"sculling":false}"#
    );
    let back: MechanizationConfig = serde_json::from_str(&text).expect("round trip");
    assert_eq!(back, cfg);
    let bad = r#"{"model":"full","coning":true,"sculling":true,"scull":true}"#;
    assert!(serde_json::from_str::<MechanizationConfig>(bad).is_err());
}

#[test]
fn restart_mid_stream_with_seeded_previous_increment_is_seamless() {
    let dt = SampleInterval::from_hz(100.0).expect("positive");
    let start = NavState {
        c_b_n: NavAttitude {
            pitch_rad: 0.1,
            roll_rad: -0.2,
            heading_rad: 2.0,
        }
        .to_dcm(),
        v_n: Vec3::new(1.0, 2.0, 0.0),
        pos: Geodetic::from_degrees(-10.0, 50.0, 10.0),
    };
    let inc = |k: u64| {
        let a = k as f64;
        ImuIncrement {
            dtheta_b: Vec3::new(1e-3 * a.cos(), 1e-3 * a.sin(), 5e-4),
            dv_b: Vec3::new(0.01 * a.cos(), 0.02, 0.098),
        }
    };
    let mut a = Strapdown::new(start, dt, MechanizationConfig::full());
    a.step(&inc(0));
    let mut b = Strapdown::new(*a.state(), dt, MechanizationConfig::full());
    b.seed_previous_increment(&inc(0));
    let mut c = Strapdown::new(*a.state(), dt, MechanizationConfig::full());
    a.step(&inc(1));
    b.step(&inc(1));
    c.step(&inc(1));
    let ab = attitude_error_n(&a.state().c_b_n, &b.state().c_b_n).norm();
    let ac = attitude_error_n(&a.state().c_b_n, &c.state().c_b_n).norm();
    // b differs from a only through the velocity extrapolation (≈ 1e-11 rad
    // here); c also misses the coning term Δθ₀×Δθ₁/12 (≈ 1e-7 rad).
    assert!(ab < 1e-3 * ac, "seeded {ab:e} rad vs unseeded {ac:e} rad");
    assert!(
        ac > 1e-8,
        "unseeded restart should miss the coning term: {ac:e}"
    );
}
