//! Integration tests: sim — the simulator against the other crates.
//!
//! The simulator shares no code with `odoins-strapdown` or `odoins-odometer`,
//! so these are differential checks in both directions.

use odoins_attitude::frame::B;
use odoins_attitude::{Dcm, RAD_PER_ARCSEC, Vec3};
use odoins_odometer::OdometerModel;
use odoins_sim::{Scenario, SimOutput, TruthSample, simulate};
use odoins_strapdown::earth as sd_earth;
use odoins_strapdown::mechanization::{MechanizationConfig, Strapdown};
use odoins_strapdown::{Geodetic, ImuIncrement, NavState, SampleInterval};

fn geodetic(t: &TruthSample) -> Geodetic {
    Geodetic {
        lat_rad: t.pos.lat_rad,
        lon_rad: t.pos.lon_rad,
        height_m: t.pos.height_m,
    }
}

/// Position difference in metres (north, east, up).
fn pos_err_m(est: &Geodetic, truth: &TruthSample) -> f64 {
    let r_m = sd_earth::meridian_radius_m(truth.pos.lat_rad) + truth.pos.height_m;
    let r_n = sd_earth::transverse_radius_m(truth.pos.lat_rad) + truth.pos.height_m;
    let dn = (est.lat_rad - truth.pos.lat_rad) * r_m;
    let de = (est.lon_rad - truth.pos.lon_rad) * r_n * truth.pos.lat_rad.cos();
    let du = est.height_m - truth.pos.height_m;
    (dn * dn + de * de + du * du).sqrt()
}

fn noise_free_paper() -> SimOutput {
    simulate(&Scenario::paper_table1().noise_free(), 0).expect("the paper scenario is valid")
}

#[test]
fn strapdown_reproduces_the_truth_over_the_paper_drive() {
    let out = noise_free_paper();
    let t0 = &out.truth[0];
    let init = NavState {
        c_b_n: t0.c_b_n,
        v_n: t0.v_n,
        pos: geodetic(t0),
    };
    let dt = SampleInterval::from_hz(out.rate_hz).unwrap();
    let mut sd = Strapdown::new(init, dt, MechanizationConfig::full());
    let (mut max_p, mut max_v, mut max_a) = ((0.0f64, 0.0), (0.0f64, 0.0), (0.0f64, 0.0));
    for (s, truth) in out.imu.iter().zip(&out.truth[1..]) {
        sd.step(&ImuIncrement {
            dtheta_b: s.dtheta_b,
            dv_b: s.dv_b,
        });
        let st = sd.state();
        let ep = pos_err_m(&st.pos, truth);
        let ev = (st.v_n - truth.v_n).norm();
        let ea = Dcm::attitude_error_phi(&st.c_b_n, &truth.c_b_n).norm() / RAD_PER_ARCSEC;
        if ep > max_p.0 {
            max_p = (ep, truth.t_s);
        }
        if ev > max_v.0 {
            max_v = (ev, truth.t_s);
        }
        if ea > max_a.0 {
            max_a = (ea, truth.t_s);
        }
    }
    let report = format!(
        "max errors over 600 s: position {:.3e} m (t={} s), velocity {:.3e} m/s (t={} s), attitude {:.3e} arcsec (t={} s)",
        max_p.0, max_p.1, max_v.0, max_v.1, max_a.0, max_a.1
    );
    println!("{report}");
    assert!(max_p.0 < 0.05, "{report}");
    assert!(max_v.0 < 1e-3, "{report}");
    assert!(max_a.0 < 2.0, "{report}");
}

#[test]
fn odometer_output_is_eq4_on_the_truth_and_the_nhc_components_vanish() {
    let sc = Scenario::paper_table1().noise_free();
    let out = simulate(&sc, 0).unwrap();
    let tp = &out.truth_params;
    let model = OdometerModel {
        k: tp.odometer_k,
        mounting: tp.mounting,
        lever_arm_b: tp.lever_arm_b_m,
    };
    assert_eq!(model.k, 1.002);
    let (mut worst_y, mut worst_nhc, mut moving) = (0.0f64, 0.0f64, 0);
    for (o, t) in out.odo.iter().zip(&out.truth[1..]) {
        assert_eq!(o.t_s, t.t_s);
        let y = model.predict_y_m(&t.c_b_n, &t.v_n, &t.omega_nb_b);
        worst_y = worst_y.max((y.y() - o.speed_mps).abs());
        worst_nhc = worst_nhc.max(y.x().abs()).max(y.z().abs());
        if o.speed_mps > 1.0 {
            moving += 1;
        }
    }
    assert!(
        moving > 40_000,
        "the drive must actually move: {moving} samples"
    );
    assert!(worst_y < 1e-9, "eq. (4) mismatch {worst_y:e} m/s");
    assert!(worst_nhc < 1e-9, "eq. (5) components {worst_nhc:e} m/s");
    // The lever-arm term matters: without it eq. (5) would not vanish in turns.
    let no_arm = OdometerModel {
        lever_arm_b: Vec3::<B>::zeros(),
        ..model
    };
    let worst_no_arm = out.truth[1..]
        .iter()
        .map(|t| {
            no_arm
                .predict_y_m(&t.c_b_n, &t.v_n, &t.omega_nb_b)
                .x()
                .abs()
        })
        .fold(0.0, f64::max);
    assert!(worst_no_arm > 0.1, "{worst_no_arm}");
}

#[test]
fn sim_and_strapdown_earth_models_agree() {
    for lat_deg in [-60.0, -10.0, 0.0, 30.0, 45.75, 80.0] {
        for h in [-100.0, 0.0, 150.0, 3000.0] {
            let g = Geodetic::from_degrees(lat_deg, 126.63, h);
            let p = odoins_sim::Position::from_degrees(lat_deg, 126.63, h);
            let (rm, rn) = odoins_sim::earth::radii_m(p.lat_rad);
            assert!((rm / sd_earth::meridian_radius_m(g.lat_rad) - 1.0).abs() < 1e-14);
            assert!((rn / sd_earth::transverse_radius_m(g.lat_rad) - 1.0).abs() < 1e-14);
            let gs = odoins_sim::earth::normal_gravity_mps2(&p);
            let gd = sd_earth::normal_gravity_mps2(&g);
            // The sim derives Somigliana's k from γ_p; strapdown uses the
            // published 12-digit k: they differ by ~5e-11 m/s² (5e-6 µg).
            assert!((gs - gd).abs() < 1e-10, "lat {lat_deg} h {h}: {gs} vs {gd}");
            let v = nalgebra::Vector3::new(7.0, -12.0, 0.5);
            let ws = odoins_sim::earth::transport_rate_n(&p, &v);
            let wd = sd_earth::transport_rate_n(&g, &Vec3::from_vector(v));
            assert!((ws - wd.as_vector()).norm() < 1e-20);
            let es = odoins_sim::earth::earth_rate_n(p.lat_rad);
            let ed = sd_earth::earth_rate_n(g.lat_rad);
            assert!((es - ed.as_vector()).norm() < 1e-20);
        }
    }
}

#[test]
fn same_seed_same_output_different_seed_different_noise() {
    let sc = Scenario::paper_table1();
    let mut short = sc.clone();
    short.segments.truncate(3);
    let a = simulate(&short, 42).unwrap();
    let b = simulate(&short, 42).unwrap();
    assert_eq!(a, b);
    let c = simulate(&short, 43).unwrap();
    assert_eq!(a.truth, c.truth);
    let differ = a
        .imu
        .iter()
        .zip(&c.imu)
        .filter(|(x, y)| x.dtheta_b != y.dtheta_b && x.dv_b != y.dv_b)
        .count();
    assert_eq!(
        differ,
        a.imu.len(),
        "every IMU sample must carry fresh noise"
    );
    let odo_differ = a
        .odo
        .iter()
        .zip(&c.odo)
        .filter(|(x, y)| x.speed_mps != y.speed_mps)
        .count();
    assert_eq!(odo_differ, a.odo.len());
    assert_eq!((a.truth_params.seed, c.truth_params.seed), (42, 43));
}

#[test]
fn shipped_scenario_file_equals_paper_table1() {
    let text = include_str!("../../crates/odoins-sim/scenarios/paper_table1.toml");
    assert_eq!(text, Scenario::PAPER_TABLE1_TOML);
    let parsed = Scenario::from_toml_str(text).expect("the shipped file parses");
    assert_eq!(parsed, Scenario::paper_table1());
    // A user's edit takes effect and a typo is reported by name.
    let edited = text.replace("scale_factor_k = 1.002", "scale_factor_k = 1.004");
    assert_eq!(
        Scenario::from_toml_str(&edited)
            .unwrap()
            .odometer
            .scale_factor_k,
        1.004
    );
    let typo = text.replace("lever_arm_m", "lever_arm");
    let err = Scenario::from_toml_str(&typo).unwrap_err().to_string();
    assert!(err.contains("lever_arm"), "{err}");
}

#[test]
fn truth_params_serialise_for_the_side_file() {
    let out = simulate(
        &{
            let mut s = Scenario::paper_table1();
            s.segments.truncate(1);
            s.segments[0].duration_s = 1.0;
            s
        },
        11,
    )
    .unwrap();
    let json = serde_json::to_string(&out.truth_params).unwrap();
    let back: odoins_sim::TruthParams = serde_json::from_str(&json).unwrap();
    // serde_json's default float parser may be 1 ulp off; compare closely.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * a.abs().max(b.abs());
    let tp = &out.truth_params;
    assert_eq!(back.seed, tp.seed);
    assert!(close(back.odometer_k, tp.odometer_k));
    assert!(close(
        back.accel_vrw_mps_per_sqrt_s,
        tp.accel_vrw_mps_per_sqrt_s
    ));
    assert!(close(back.mounting.alpha_z_rad, tp.mounting.alpha_z_rad));
    for i in 0..3 {
        assert!(close(
            back.lever_arm_b_m.to_array()[i],
            tp.lever_arm_b_m.to_array()[i]
        ));
        assert!(close(
            back.gyro_bias_b_radps.to_array()[i],
            tp.gyro_bias_b_radps.to_array()[i]
        ));
        assert!(close(
            back.accel_bias_b_mps2.to_array()[i],
            tp.accel_bias_b_mps2.to_array()[i]
        ));
    }
    let spans = serde_json::to_string(&out.manoeuvres).unwrap();
    assert!(spans.contains("\"stationary\""), "{spans}");
}
