//! Integration tests: `odoins plan` (the filter linearised about the noise-free
//! truth) against independent figures, the full-rate recursion and Monte Carlo;
//! the `--targets` advice re-checked on the scenarios it suggests.

use odoins::plan::{self, Prediction, TargetKey, parse_targets, predict, settings_for};
use odoins_attitude::RAD_PER_ARCMIN;
use odoins_filter::idx;
use odoins_sim::{Scenario, Segment};

fn arcmin(x: f64) -> f64 {
    x / RAD_PER_ARCMIN
}

/// The figures of the issue (a separate linearised-about-truth recursion at 100 Hz
/// with the shipped configuration), per quantity: (name, expected, planned).
fn figures(p: &Prediction) -> Vec<(&'static str, f64, f64)> {
    let s = &p.sigma;
    let l = idx::LEVER.start;
    vec![
        ("heading (′)", 0.878, arcmin(p.sigma_euler_rad[2])),
        ("pitch (′)", 0.0082, arcmin(p.sigma_euler_rad[0])),
        ("roll (′)", 0.0091, arcmin(p.sigma_euler_rad[1])),
        ("k (ppm)", 18.0, s[idx::K] * 1e6),
        ("αx (′)", 0.095, arcmin(s[idx::AX])),
        ("αz (′)", 0.055, arcmin(s[idx::AZ])),
        ("lever x (mm)", 1.2, s[l] * 1e3),
        ("lever y (mm)", 0.56, s[l + 1] * 1e3),
        ("lever z (mm)", 7.4, s[l + 2] * 1e3),
    ]
}

fn heading_at(p: &Prediction, t_s: f64) -> f64 {
    let row = p
        .history
        .iter()
        .find(|r| (r.t_s - t_s).abs() < 1e-6)
        .unwrap_or_else(|| panic!("a history row at {t_s} s"));
    arcmin(row.sigma_euler_rad[2])
}

fn twice(sc: &Scenario) -> Scenario {
    let mut s = sc.clone();
    s.segments.extend(sc.segments.iter().cloned());
    s
}

/// The independent figures were computed with the tests' priors and
/// noise ([`test_config`]); the planner's engine with that configuration is
/// within 10 % of every one but roll, which it puts 14 % lower (0.0079′ against
/// 0.0091′, at 20 Hz and at 100 Hz alike; the test keeps the difference visible
/// instead of widening the tolerance). The bound's roll is the EKF's own σ (both
/// 0.00787′ with the shipped configuration over 12 seeds), and no prior or noise
/// of the model gives roll/pitch the figure's 1.11 (0.91–0.96 throughout): the
/// figure is not this model's (README, Plan, has the numbers). With the
/// CLI's shipped configuration the same engine gives what `odoins plan`
/// prints (e.g. NHC 0.02 m/s on main: k 36 ppm), and those follow the settings.
#[test]
fn default_drive_is_within_ten_percent_of_the_independent_figures() {
    let sc = Scenario::paper_table1();
    let cfg = |_: &odoins_sim::SimOutput| test_config(&sc);
    let p = plan::predict_with(&sc, &cfg, 5).expect("plan");
    let twice = plan::predict_with(&twice(&sc), &cfg, 5).expect("plan ×2");
    let mut table = String::new();
    let mut worst: f64 = 0.0;
    let mut rows = figures(&p);
    rows.extend([
        ("heading at 150 s (′)", 7.0, heading_at(&p, 150.0)),
        ("heading at 300 s (′)", 2.05, heading_at(&p, 300.0)),
        ("heading at 600 s (′)", 0.88, heading_at(&p, 600.0)),
        (
            "heading at 1200 s, loop ×2 (′)",
            0.63,
            heading_at(&twice, 1200.0),
        ),
    ]);
    let mut roll = f64::NAN;
    for (name, want, got) in &rows {
        let r = got / want;
        if name.starts_with("roll") {
            roll = r;
        } else {
            worst = worst.max((r - 1.0).abs());
        }
        table += &format!("{name:32} expected {want:8.4}  plan {got:8.4}  ratio {r:.3}\n");
    }
    let shipped = predict(&sc, &settings_for(&sc)).expect("plan, shipped configuration");
    table += "shipped configuration:\n";
    for (name, _, got) in figures(&shipped) {
        table += &format!("{name:32} plan {got:8.4}\n");
    }
    eprintln!("{table}");
    assert!(
        worst < 0.10,
        "worst relative difference {worst:.3}\n{table}"
    );
    assert!((0.84..0.89).contains(&roll), "roll ratio {roll}\n{table}");
}

/// The planner's 20 Hz nominal drive against the same recursion at the
/// scenario's 100 Hz: within 1 % in every σ (measured: heading 0.5 % low).
#[test]
fn decimated_bound_equals_the_full_rate_one() {
    let sc = Scenario::paper_table1();
    let settings = settings_for(&sc);
    let fast = predict(&sc, &settings).expect("plan");
    assert_eq!(fast.bound_rate_hz, 20.0);
    let full = plan::predict_at(&sc, &settings, 1).expect("plan at 100 Hz");
    let mut worst: f64 = 0.0;
    let mut rep = String::new();
    for i in 0..idx::N {
        let r = fast.sigma[i] / full.sigma[i];
        worst = worst.max((r - 1.0).abs());
        rep += &format!(
            "{}: {:e} vs {:e}\n",
            idx::NAMES[i],
            fast.sigma[i],
            full.sigma[i]
        );
    }
    for i in 0..3 {
        let r = fast.sigma_euler_rad[i] / full.sigma_euler_rad[i];
        worst = worst.max((r - 1.0).abs());
    }
    eprintln!(
        "20 Hz vs 100 Hz: worst {worst:.2e}; timings 20 Hz {:.1}+{:.1} ms, 100 Hz {:.1}+{:.1} ms\n{rep}",
        fast.simulate_ms, fast.bound_ms, full.simulate_ms, full.bound_ms
    );
    assert!(worst < 0.01, "{rep}");
}

/// The bound against the shipped EKF over seeded runs (shipped configuration):
/// the EKF's own σ sits at the bound (within 3 %), and no RMS error is above
/// the upper edge of the bound's 95 % χ² interval (the bound is not
/// optimistic). Measured on main's configuration: k, lever x/z, pitch and
/// heading are inside the interval; αx, αz and lever y are far below it,
/// because the shipped NHC σ (0.02 m/s) is 20× what the simulator's vehicle,
/// which obeys the constraint exactly, needs: the σ is pessimistic there, for
/// the EKF and the bound alike.
#[test]
fn bound_agrees_with_the_ekf_over_seeded_runs() {
    use odoins::pipeline::run_scenario;
    const RUNS: usize = 24;
    let sc = Scenario::paper_table1();
    let p = predict(&sc, &settings_for(&sc)).expect("plan");
    let planned = plan::predicted_of(&p);
    let reports: Vec<_> = (1..=RUNS as u64)
        .map(|seed| run_scenario(&sc, seed).expect("run").0.report)
        .collect();
    type Get = fn(&odoins::report::Estimates) -> (f64, Option<f64>);
    let picks: [(&str, Get); 8] = [
        ("k", |e| (e.odometer_scale_k, e.sigma_odometer_scale_k)),
        ("αx", |e| {
            (e.mounting_arcmin.alpha_x, e.mounting_arcmin.sigma_alpha_x)
        }),
        ("αz", |e| {
            (e.mounting_arcmin.alpha_z, e.mounting_arcmin.sigma_alpha_z)
        }),
        ("lever x", |e| (e.lever_arm_m.x, e.lever_arm_m.sigma_x)),
        ("lever y", |e| (e.lever_arm_m.y, e.lever_arm_m.sigma_y)),
        ("lever z", |e| (e.lever_arm_m.z, e.lever_arm_m.sigma_z)),
        ("pitch", |e| {
            (e.attitude_deg.pitch, e.attitude_deg.sigma_pitch)
        }),
        ("heading", |e| {
            (e.attitude_deg.heading, e.attitude_deg.sigma_heading)
        }),
    ];
    // 95 % interval of RMS/σ for RUNS samples (Wilson–Hilferty).
    let q = |z: f64| {
        let n = RUNS as f64;
        let a = 2.0 / (9.0 * n);
        (1.0 - a + z * a.sqrt()).powi(3).sqrt()
    };
    let (lo, hi) = (q(-1.96), q(1.96));
    let mut rep = String::new();
    let mut bad = Vec::new();
    for (name, get) in picks {
        let bound = get(&planned).1.expect("σ");
        let mut se = 0.0;
        let mut ss = 0.0;
        for r in &reports {
            let (est, sig) = get(&r.estimates);
            let (tru, _) = get(r.truth.as_ref().expect("run has truth"));
            let mut e = est - tru;
            if name == "heading" {
                e = (e + 180.0).rem_euclid(360.0) - 180.0;
            }
            se += e * e;
            ss += sig.expect("σ").powi(2);
        }
        let rms = (se / RUNS as f64).sqrt();
        let rms_sigma = (ss / RUNS as f64).sqrt();
        rep += &format!(
            "{name:8} bound {bound:.4e}  EKF σ {rms_sigma:.4e} ({:.3})  RMS error {rms:.4e} ({:.3})\n",
            rms_sigma / bound,
            rms / bound
        );
        if !(0.97..1.03).contains(&(rms_sigma / bound)) || rms / bound > hi {
            bad.push(name);
        }
    }
    eprintln!("{RUNS} runs, RMS/bound 95 % interval [{lo:.3}, {hi:.3}]\n{rep}");
    assert!(bad.is_empty(), "{bad:?}\n{rep}");
}

/// Re-runs the bound on the scenario an advice suggests and checks every claim.
fn recheck(advice: &plan::Advice, settings: &odoins::pipeline::Settings) -> Prediction {
    let toml = advice
        .suggested_scenario_toml
        .as_deref()
        .expect("a suggested scenario");
    let sc = Scenario::from_toml_str(toml).expect("the suggestion is a valid scenario");
    let p = predict(&sc, settings).expect("plan of the suggestion");
    for o in &advice.outcomes {
        let got = p.sigma_of(o.key);
        assert!(
            (got / o.after_si - 1.0).abs() < 1e-9,
            "{:?}: claimed {} re-planned {}",
            o.key,
            o.after_si,
            got
        );
        assert!(got <= o.target_si, "{:?}: {got} > {}", o.key, o.target_si);
    }
    p
}

#[test]
fn targets_on_the_default_drive_find_a_change_for_k() {
    let sc = Scenario::paper_table1();
    let settings = settings_for(&sc);
    let targets = parse_targets("k=0.001%").expect("valid");
    let r = plan::plan(&sc, &settings, &targets).expect("plan");
    let a = r.advice.expect("advice");
    eprintln!("{}", plan::advice::render(&a));
    assert!(!a.already_reached);
    if a.reached {
        recheck(&a, &settings);
        assert!(!a.changes.is_empty());
    } else {
        // Then it says why, and which sensor figure would.
        assert!(a.summary.contains("no drive"), "{}", a.summary);
    }
}

#[test]
fn a_straight_drive_is_told_to_add_a_turn_for_the_lever_arm() {
    let mut sc = Scenario::paper_table1();
    sc.name = "straight".to_owned();
    sc.segments = vec![
        Segment::hold(30.0),
        Segment::speed_to(20.0, 10.0),
        Segment::hold(120.0),
        Segment::speed_to(20.0, 0.0),
        Segment::hold(10.0),
    ];
    let settings = settings_for(&sc);
    let targets = parse_targets("lever_x=5cm,lever_y=5cm").expect("valid");
    let r = plan::plan(&sc, &settings, &targets).expect("plan");
    let a = r.advice.expect("advice");
    eprintln!("{}", plan::advice::render(&a));
    assert!(a.reached, "{}", a.summary);
    assert!(
        a.changes.iter().any(|c| matches!(
            c.manoeuvre,
            plan::advice::Manoeuvre::TurnLeft | plan::advice::Manoeuvre::TurnRight
        )),
        "{}",
        a.summary
    );
    assert!(a.summary.contains("turn"), "{}", a.summary);
    let p = recheck(&a, &settings);
    assert!(p.sigma_of(TargetKey::LeverX) < a.outcomes[0].before_si / 10.0);
}

/// A heading target the library's drives (within 3× the planned duration)
/// cannot reach: the answer names the sensor figures that would, each claim
/// re-checked by planning the drive with that figure; or it says that none does.
#[test]
fn heading_beyond_any_drive_names_the_sensor_figure() {
    let sc = Scenario::paper_table1();
    let settings = settings_for(&sc);
    let targets = parse_targets("heading=0.3arcmin").expect("valid");
    let r = plan::plan(&sc, &settings, &targets).expect("plan");
    let a = r.advice.expect("advice");
    eprintln!("{}", plan::advice::render(&a));
    if a.reached {
        recheck(&a, &settings);
        return;
    }
    assert!(a.summary.contains("no drive"), "{}", a.summary);
    let o = &a.outcomes[0];
    if o.sensor_figures.is_empty() {
        assert!(
            a.summary.contains("no single sensor figure"),
            "{}",
            a.summary
        );
    }
    for f in &o.sensor_figures {
        assert!(f.needed < f.shipped, "{f:?}");
        let mut better = settings;
        let k = f.needed / f.shipped;
        let n = &mut better.noise;
        match f.figure {
            plan::advice::SensorFigure::GyroArw => n.gyro_arw_rad_per_sqrt_s *= k,
            plan::advice::SensorFigure::AccelVrw => n.accel_vrw_mps_per_sqrt_s *= k,
            plan::advice::SensorFigure::GyroBiasSigma => n.gyro_bias_sigma_radps *= k,
            plan::advice::SensorFigure::AccelBiasSigma => n.accel_bias_sigma_mps2 *= k,
            plan::advice::SensorFigure::OdometerNoise => n.odo_speed_sigma_mps *= k,
            plan::advice::SensorFigure::NhcSigma => n.nhc_sigma_mps *= k,
        }
        let p = predict(&sc, &better).expect("plan");
        assert!(
            p.sigma_of(TargetKey::Heading) <= o.target_si * 1.001,
            "{f:?}: {}",
            p.sigma_of(TargetKey::Heading)
        );
    }
}

#[test]
fn cli_plan_writes_report_and_history() {
    let dir = std::env::temp_dir().join(format!("odoins-plan-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let (rep, hist) = (dir.join("plan.json"), dir.join("plan.csv"));
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let code = odoins::cli::run(
        [
            "odoins",
            "plan",
            "--report",
            rep.to_str().expect("utf-8"),
            "--history",
            hist.to_str().expect("utf-8"),
        ],
        &mut out,
        &mut err,
    );
    assert_eq!(code, 0, "{}", String::from_utf8_lossy(&err));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).expect("report")).expect("json");
    assert_eq!(j["schema"], "odoins-plan/1");
    let pr = &j["predicted"];
    for key in [
        "/sigma_odometer_scale_k",
        "/mounting_arcmin/sigma_alpha_x",
        "/mounting_arcmin/sigma_alpha_z",
        "/lever_arm_m/sigma_x",
        "/attitude_deg/sigma_heading",
        "/gyro_bias_deg_per_h/sigma_z",
    ] {
        assert!(pr.pointer(key).and_then(|v| v.as_f64()).is_some(), "{key}");
    }
    assert!(j["segments"].as_array().is_some_and(|s| !s.is_empty()));
    assert!(j["observability"]["k"]["verdict"].is_string());
    let csv = std::fs::read_to_string(&hist).expect("history");
    assert_eq!(csv.lines().count(), 1 + 601);
    let code = odoins::cli::run(
        ["odoins", "plan", "--targets", "k=0.001"],
        &mut out,
        &mut err,
    );
    assert_eq!(code, 2, "a target without a unit is refused");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The tests' own priors and noise (`tests/it/filter.rs::config`: NHC 1 mm/s,
/// k 5e-4, α 3′, lever arm 3 m, level 3′, heading 10′).
fn test_config(s: &Scenario) -> odoins_filter::AlignConfig {
    use odoins_filter::{AlignConfig, OdometerPrior, SensorNoise, StartMode};
    const G0: f64 = 9.806_65;
    let rad_per_deg_per_h = 1f64.to_radians() / 3600.0;
    let noise = SensorNoise {
        gyro_arw_rad_per_sqrt_s: s.imu.gyro_arw_deg_per_sqrt_h.to_radians() / 60.0,
        accel_vrw_mps_per_sqrt_s: s.imu.accel_vrw_ug_per_sqrt_hz * 1e-6 * G0,
        odo_speed_sigma_mps: s.odometer.speed_noise_mps.max(1e-4),
        nhc_sigma_mps: 0.001,
        gyro_bias_sigma_radps: 0.03 * rad_per_deg_per_h,
        accel_bias_sigma_mps2: 150e-6 * G0,
        gyro_bias_rw_radps_per_sqrt_s: 0.0,
        accel_bias_rw_mps2_per_sqrt_s: 0.0,
    };
    let odometer = OdometerPrior {
        lever_arm_b_m: [0.0; 3],
        lever_arm_sigma_m: 3.0,
        k_sigma: 5e-4,
        alpha_sigma_rad: 3.0 * RAD_PER_ARCMIN,
        alpha_y_rad: 0.0,
        velocity_sigma_mps: 0.1,
    };
    AlignConfig::new(
        odoins_strapdown::Geodetic::from_degrees(
            s.location.lat_deg,
            s.location.lon_deg,
            s.location.height_m,
        ),
        noise,
        odometer,
        StartMode::SelfContained {
            coarse_end_index: None,
            sigma_level_rad: 3.0 * RAD_PER_ARCMIN,
            sigma_heading_rad: 10.0 * RAD_PER_ARCMIN,
        },
    )
}

/// Issue 13 item 4: with `[imu_errors]` declared (issue 13's combined case:
/// 10 ppm gyro and 50 ppm accelerometer scale factors, 10″ misalignments),
/// `plan` gives each of the 18 IMU errors a verdict from the bound with them
/// estimated from that prior: posterior/prior σ ≤ 0.5 observable, ≤ 0.9 weak,
/// else unobservable. The reported σ of the filter states are those without
/// them (the shipped filter only considers them).
#[test]
fn imu_error_verdicts_on_the_default_drive() {
    use odoins::plan::{IMU_ERROR_NAMES, plan, settings_for};
    use odoins_attitude::RAD_PER_ARCSEC;
    let sc = odoins_sim::Scenario::paper_table1();
    let base = settings_for(&sc);
    let mut settings = base;
    settings.imu_errors = odoins_filter::ImuErrorPrior {
        gyro_scale_sigma: 10e-6,
        accel_scale_sigma: 50e-6,
        gyro_misalignment_sigma_rad: 10.0 * RAD_PER_ARCSEC,
        accel_misalignment_sigma_rad: 10.0 * RAD_PER_ARCSEC,
    };
    let off = plan(&sc, &base, &[]).expect("plan");
    let on = plan(&sc, &settings, &[]).expect("plan");
    assert_eq!(off.predicted, on.predicted, "the reported σ do not change");
    let mut counts = std::collections::BTreeMap::new();
    for name in IMU_ERROR_NAMES {
        assert!(
            !off.observability.contains_key(name),
            "{name} without [imu_errors]"
        );
        let v = &on.observability[name];
        eprintln!("{name}: {} — {}", v.verdict, v.reason);
        *counts.entry(v.verdict.clone()).or_insert(0usize) += 1;
    }
    eprintln!("{counts:?}");
    // Measured: the forward accelerometer scale factor is observable (0.44:
    // the accelerations against the odometer), the vertical one is not (0.93:
    // against gravity it is the z bias), nor are the gyro scale factors
    // (0.975–0.988: two 90° turns and Earth rate); nine are weak.
    let v = |n: &str| on.observability[n].verdict.as_str();
    assert_eq!(v("s_ay"), "observable");
    for n in ["s_az", "s_gx", "s_gy", "s_gz"] {
        assert_eq!(v(n), "unobservable", "{n}");
    }
    assert_eq!(counts.get("weakly_observable"), Some(&9));
}
