//! Issue 13 item 4: IMU scale factors and misalignments as consider
//! parameters (`odoins_filter::consider`, `[imu_errors]` of the sensors TOML).

use odoins::io::parse_sensors;
use odoins::montecarlo::{TruthDraw, errors_and_sigmas, scenario_for_run};
use odoins::pipeline::{
    History, Settings, drive_from_sim, process, sensors_for_scenario, start_for,
};
use odoins::report::Report;
use odoins_filter::ImuErrorPrior;
use odoins_sim::Scenario;

/// The default drive with the sensor errors: 10 ppm gyro and 50 ppm
/// accelerometer scale factors, 10″ misalignments (signs alternating).
fn with_imu_errors() -> Scenario {
    let mut sc = Scenario::paper_table1();
    sc.imu.gyro_scale_factor_ppm = [10.0, -10.0, 10.0];
    sc.imu.accel_scale_factor_ppm = [50.0, -50.0, 50.0];
    sc.imu.gyro_misalignment_arcsec = [10.0, -10.0, 10.0, -10.0, 10.0, -10.0];
    sc.imu.accel_misalignment_arcsec = [10.0, -10.0, 10.0, -10.0, 10.0, -10.0];
    sc
}

/// The run's report with truth and errors, the filter told `imu_errors`.
fn run(sc: &Scenario, seed: u64, imu_errors: Option<ImuErrorPrior>) -> Report {
    run_drawn(sc, seed, imu_errors, TruthDraw::FromPriors)
}

/// [`run`] with the truths drawn as `draw` says.
fn run_drawn(
    sc: &Scenario,
    seed: u64,
    imu_errors: Option<ImuErrorPrior>,
    draw: TruthDraw,
) -> Report {
    let sc = scenario_for_run(sc, seed, draw);
    let out = odoins_sim::simulate(&sc, seed).expect("simulates");
    let mut settings = Settings::from_sensors(&sensors_for_scenario(&sc));
    if let Some(e) = imu_errors {
        settings.imu_errors = e;
    }
    let o = process(
        &drive_from_sim(&out),
        &settings,
        start_for(&sc, &out),
        History::Drop,
        "run",
        "test",
    )
    .expect("runs");
    let mut r = o.report;
    let truth = odoins::report::truth_of(&out);
    r.errors = Some(r.estimates.minus(&truth));
    r
}

/// The largest |error| / σ over the states, and its state.
fn worst(r: &Report) -> (&'static str, f64) {
    errors_and_sigmas(r)
        .into_iter()
        .map(|(n, e, s)| (n, (e.expect("errors") / s.expect("σ")).abs()))
        .fold(("", 0.0), |a, b| if b.1 > a.1 { b } else { a })
}

/// With the consider parameters declared (the simulator's sensors declare
/// its scale factors and misalignments as `[imu_errors]` σ, as it declares
/// its noise densities), every estimate is within 3σ; told nothing, the
/// level attitude is not (the 15σ).
#[test]
fn scale_factors_and_misalignments_within_3_sigma_as_consider_states() {
    let sc = with_imu_errors();
    let declared = Settings::from_sensors(&sensors_for_scenario(&sc)).imu_errors;
    assert!((declared.accel_scale_sigma - 50e-6).abs() < 1e-15);
    assert!(
        (declared.gyro_misalignment_sigma_rad - 10.0 * odoins_attitude::RAD_PER_ARCSEC).abs()
            < 1e-18
    );
    for seed in [0, 1, 2] {
        let r = run(&sc, seed, None);
        let (name, x) = worst(&r);
        eprintln!("seed {seed}: worst {name} at {x:.2}σ");
        assert!(x <= 3.0, "seed {seed}: {name} at {x:.2}σ");
    }
    let r = run(&sc, 0, Some(ImuErrorPrior::OFF));
    let (name, x) = worst(&r);
    eprintln!("without consider states: worst {name} at {x:.1}σ");
    assert!(x > 10.0, "{name} at {x:.2}σ");
}

/// Issue 13's combined case: the scale factors and misalignments above and a
/// 50 ms late odometer. The latency is measured and removed from the data
/// (`odoins::latency`), the IMU errors carried as consider parameters: every
/// estimate within 3σ (measured 2026-12-24: latency 49.6, 49.6, 50.8 ms
/// removed; worst roll 1.64σ, roll 1.19σ, gyro bias x 1.37σ on seeds 0–2;
/// health `ok` on all three. Before session 8's timing changes seed 0 was
/// shifted by 58 ms and `degraded` by `odometer_timing`).
#[test]
fn scale_factors_misalignments_and_a_late_odometer_together_within_3_sigma() {
    let mut sc = with_imu_errors();
    sc.odometer.delay_s = 0.05;
    for seed in [0, 1, 2] {
        let r = run(&sc, seed, None);
        let applied = r
            .input
            .odo_offset_applied
            .as_ref()
            .expect("a 50 ms latency is compensated");
        assert!(
            (applied.applied_s - 0.05).abs() < 3.0 * applied.sigma_s,
            "seed {seed}: applied {} ± {}",
            applied.applied_s,
            applied.sigma_s
        );
        let (name, x) = worst(&r);
        let failed: Vec<&str> = r
            .health
            .checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.name.as_str())
            .collect();
        eprintln!(
            "seed {seed}: latency {:.1} ms applied, worst {name} at {x:.2}σ, health {:?} {failed:?}",
            applied.applied_s * 1e3,
            r.health.status
        );
        assert!(x <= 3.0, "seed {seed}: {name} at {x:.2}σ");
    }
}

/// `[imu_errors]`: absent = off (the default's filter unchanged), given in
/// ppm and arcsec, and a bad value a named error.
#[test]
fn sensors_toml_imu_errors_section() {
    let off = parse_sensors("", "s.toml").expect("empty is valid");
    assert_eq!(Settings::from_sensors(&off).imu_errors, ImuErrorPrior::OFF);
    let on = parse_sensors(
        "[imu_errors]\ngyro_scale_ppm = 10\naccel_scale_ppm = 50\n\
         gyro_misalignment_arcsec = 10\naccel_misalignment_arcsec = 20\n",
        "s.toml",
    )
    .expect("valid");
    let e = Settings::from_sensors(&on).imu_errors;
    assert!((e.gyro_scale_sigma - 1e-5).abs() < 1e-18);
    assert!((e.accel_scale_sigma - 5e-5).abs() < 1e-18);
    assert!(
        (e.accel_misalignment_sigma_rad - 20.0 * odoins_attitude::RAD_PER_ARCSEC).abs() < 1e-18
    );
    assert!(!e.is_off());
    for (text, key) in [
        (
            "[imu_errors]\ngyro_scale_ppm = -1\n",
            "imu_errors.gyro_scale_ppm",
        ),
        (
            "[imu_errors]\naccel_scale_ppm = 1e9\n",
            "imu_errors.accel_scale_ppm",
        ),
        (
            "[imu_errors]\naccel_misalignment_arcsec = nan\n",
            "imu_errors.accel_misalignment_arcsec",
        ),
        ("[imu_errors]\nscale_ppm = 1\n", "scale_ppm"),
    ] {
        let err = parse_sensors(text, "bad.toml").expect_err(text).to_string();
        assert!(
            err.contains("bad.toml") && err.contains(key),
            "{text}: {err}"
        );
    }
    // A sensors file written for a drive without them has no such section.
    let written = toml::to_string(&sensors_for_scenario(&Scenario::paper_table1())).expect("toml");
    assert!(!written.contains("imu_errors"), "{written}");
}

/// The names of the failed checks and of the caveats of a report.
fn verdict(r: &Report) -> (Vec<&str>, Vec<&str>) {
    (
        r.health.failed().map(|c| c.name.as_str()).collect(),
        r.health.caveats.iter().map(|c| c.name.as_str()).collect(),
    )
}

/// Issue 13 item 4's silent failure, and why it stays a caveat: undeclared,
/// the 10″ gyro misalignments towards z put pitch and roll ≈ 10″ (≈ 20σ)
/// off, and the data cannot say so — the same seed's drive with a perfect
/// triad gives the same verdict and every innovation statistic within the
/// clean runs' own scatter (measured, seeds 0–2: |Δ| ≤ 0.006 in mean NIS,
/// ≤ 0.017 in window NIS, ≤ 0.064σ in innovation bias, against limits of
/// 1.33, 3.6 and 1σ; the clean runs' own innovation-bias values are
/// 0.04–0.10σ). What the report can honestly do is say that the
/// level σ assume a perfect triad (`imu_triad_not_declared`), on both; with
/// `[imu_errors]` declared the caveat goes and the σ cover the error.
#[test]
fn undeclared_triad_errors_are_a_caveat_the_innovations_cannot_confirm() {
    let sc = with_imu_errors();
    let clean_sc = Scenario::paper_table1();
    for seed in [0, 1, 2] {
        let undeclared = run(&sc, seed, Some(ImuErrorPrior::OFF));
        let clean = run(&clean_sc, seed, None);
        let (name, x) = worst(&undeclared);
        let (failed, caveats) = verdict(&undeclared);
        eprintln!("seed {seed}: undeclared worst {name} at {x:.1}σ, failed {failed:?}");
        assert!(x > 10.0, "seed {seed}: {name} at {x:.2}σ");
        assert_eq!(caveats, ["imu_triad_not_declared"]);
        let e = &undeclared.health.caveats[0].explanation;
        assert!(e.contains("[imu_errors]") && e.contains("perfect"), "{e}");
        // The perfect triad's run: the same verdict, the same caveat.
        let (clean_failed, clean_caveats) = verdict(&clean);
        assert_eq!(failed, clean_failed, "seed {seed}");
        assert_eq!(clean_caveats, caveats, "seed {seed}");
        let (cname, cx) = worst(&clean);
        assert!(cx <= 3.0, "seed {seed}: clean {cname} at {cx:.2}σ");
        for (a, b) in undeclared.health.checks.iter().zip(&clean.health.checks) {
            assert_eq!(a.name, b.name);
            let statistic = ["mean_nis_", "window_nis_", "innovation_bias_"]
                .iter()
                .any(|p| a.name.starts_with(p));
            if let (true, Some(va), Some(vb)) = (statistic, a.value, b.value) {
                eprintln!("  {}: {va:.4} vs clean {vb:.4}", a.name);
                assert!(
                    (va - vb).abs() < 0.15,
                    "seed {seed}: {} {va} vs {vb}",
                    a.name
                );
            }
        }
        // Declared: within 3σ and no caveat.
        let declared = run(&sc, seed, None);
        let (dname, dx) = worst(&declared);
        assert!(dx <= 3.0, "seed {seed}: declared {dname} at {dx:.2}σ");
        assert!(declared.health.caveats.is_empty());
        assert_eq!(verdict(&declared).0, clean_failed, "seed {seed}");
    }
    // The clean default drive (its own truths): ok, with the caveat (its
    // triad is perfect, but nothing said so). Drawn from the priors, 20 of
    // 50 such drives are `degraded` by `odometer_timing` alone (measured
    // 3.6–27.2 ms at σ 3.4 ms for a true 0), seed 5 among them: not this
    // caveat's doing, which never changes the status.
    for seed in 1..=5 {
        let r = run_drawn(&clean_sc, seed, None, TruthDraw::Fixed);
        assert_eq!(
            r.health.status,
            odoins::health::Status::Ok,
            "seed {seed}: {:?}",
            verdict(&r)
        );
        assert_eq!(verdict(&r).1, ["imu_triad_not_declared"]);
    }
}
