//! Odometer latency measured in the data and removed (`odoins::latency`, issue 13
//! item 3): the default simulated drive with a 50 ms late odometer.

use odoins::health::Status;
use odoins_sim::Scenario;

/// The default drive with its odometer `delay_s` late.
fn late(delay_s: f64) -> Scenario {
    let mut sc = Scenario::paper_table1();
    sc.odometer.delay_s = delay_s;
    sc
}

fn table(r: &odoins::report::Report) -> (String, Vec<(String, f64, f64)>) {
    let rows: Vec<(String, f64, f64)> = odoins::montecarlo::errors_and_sigmas(r)
        .into_iter()
        .map(|(n, e, s)| (n.to_string(), e.expect("errors"), s.expect("σ")))
        .collect();
    let t = rows
        .iter()
        .map(|(n, e, s)| format!("{n:>20}: err {e:+.5e} σ {s:.5e} ({:+.2}σ)\n", e / s))
        .collect();
    (t, rows)
}

/// 50 ms late, three seeds: the latency is found within 3σ of 50 ms and
/// removed, every estimate (k, αx, αz, heading, pitch, roll, biases) is within
/// 3σ of the truth, and the health is `ok` or `degraded` with the failed
/// check named.
#[test]
fn a_50_ms_late_odometer_is_measured_and_removed() {
    for seed in [1, 2, 3] {
        let (o, _) = odoins::pipeline::run_scenario(&late(0.05), seed).expect("runs");
        let r = &o.report;
        let est = r.input.odo_offset_estimated.expect("the drive accelerates");
        let applied = r.input.odo_offset_applied.expect("50 ms is significant");
        let (t, rows) = table(r);
        let failed: Vec<String> = r
            .health
            .failed()
            .map(|c| format!("{} = {:?} (limit {:?})", c.name, c.value, c.limit))
            .collect();
        eprintln!(
            "seed {seed}: estimated {est:?}\napplied {applied:?}\nhealth {:?} {failed:?}\n{t}",
            r.health.status
        );
        assert!(
            (applied.applied_s - 0.05).abs() <= 3.0 * applied.sigma_s,
            "seed {seed}: {applied:?}"
        );
        // Shifted right, the stream reads as well timed (the dt/2 of interval means).
        let res = applied.residual.expect("re-measured");
        assert!(
            (res.offset_s - 0.005).abs() <= 3.0 * res.sigma_s,
            "seed {seed}: {res:?}"
        );
        for (name, e, s) in &rows {
            assert!(e.abs() <= 3.0 * s, "seed {seed}: {name} beyond 3σ\n{t}");
        }
        match r.health.status {
            Status::Ok => {}
            Status::Degraded => assert!(!failed.is_empty()),
            other => panic!("seed {seed}: health {other:?} {failed:?}"),
        }
    }
}

/// Without the compensation the same drive's k is far beyond its σ (the
/// error the shift removes), and the timing check says why.
#[test]
fn without_compensation_the_latency_biases_k() {
    let sc = late(0.05);
    let out = odoins_sim::simulate(&sc, 1).expect("simulates");
    let drive = odoins::pipeline::drive_from_sim(&out);
    let mut settings =
        odoins::pipeline::Settings::from_sensors(&odoins::pipeline::sensors_for_scenario(&sc));
    settings.compensate_odo_offset = false;
    let o = odoins::pipeline::process(
        &drive,
        &settings,
        odoins::pipeline::start_for(&sc, &out),
        odoins::pipeline::History::Drop,
        "run",
        "test",
    )
    .expect("runs");
    assert!(o.report.input.odo_offset_applied.is_none());
    let truth = odoins::report::truth_of(&out);
    let e = o.report.estimates.minus(&truth);
    let mut r = o.report.clone();
    r.errors = Some(e);
    r.truth = Some(truth);
    let (t, rows) = table(&r);
    eprintln!("uncompensated:\n{t}");
    let worst = rows
        .iter()
        .map(|(_, e, s)| (e / s).abs())
        .fold(0.0, f64::max);
    assert!(worst > 3.0, "{t}");
    assert!(
        r.health.failed().any(|c| c.name == "odometer_timing"),
        "{:?}",
        r.health
    );
}

/// The clean default drive is not shifted (its offset is the dt/2 of interval
/// means, not significant), so its figures stay as they were.
#[test]
fn a_well_timed_drive_is_not_shifted() {
    for seed in [1, 2] {
        let (o, _) = odoins::pipeline::run_scenario(&late(0.0), seed).expect("runs");
        let est = o.report.input.odo_offset_estimated.expect("accelerates");
        eprintln!("clean seed {seed}: {est:?}");
        assert!(o.report.input.odo_offset_applied.is_none(), "{est:?}");
    }
}

/// `simulate` → `align` of the 50 ms late drive shifts as `run` does (the same
/// estimates bit for bit); `--no-odo-offset-compensation` only reports (and the
/// timing check fails); a declared `--odo-delay-s 0.05` leaves nothing
/// significant to shift.
#[test]
fn align_shifts_as_run_does_and_the_switches_work() {
    use crate::cli::{odoins, read_report, scratch};
    use odoins::cli::EXIT_OK;
    let dir = scratch("latency");
    let p = |f: &str| dir.join(f).display().to_string();
    std::fs::write(p("late.toml"), late(0.05).to_toml_string()).expect("write");
    let r = odoins(&[
        "simulate",
        "--config",
        &p("late.toml"),
        "--seed",
        "2",
        "--out",
        &p("d"),
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let r = odoins(&[
        "run",
        "--config",
        &p("late.toml"),
        "--seed",
        "2",
        "--report",
        &p("run.json"),
        "--quiet",
    ]);
    assert_eq!(r.code, EXIT_OK, "{}", r.err);
    let align = |extra: &[&str], name: &str| {
        let (imu, odo, sensors, out) =
            (p("d/imu.csv"), p("d/odo.csv"), p("d/sensors.toml"), p(name));
        let mut args = vec!["align", "--imu", &imu, "--odo", &odo, "--sensors", &sensors];
        args.extend_from_slice(&["--report", &out, "--quiet", "--allow-degraded"]);
        args.extend_from_slice(extra);
        let r = odoins(&args);
        (r.code, r.err, read_report(&out))
    };
    let run = read_report(&p("run.json"));
    let (code, err, a) = align(&[], "align.json");
    assert_eq!(code, EXIT_OK, "{err}");
    assert_eq!(run["estimates"], a["estimates"]);
    assert_eq!(
        run["input"]["odo_offset_applied"],
        a["input"]["odo_offset_applied"]
    );
    let applied = a["input"]["odo_offset_applied"]["applied_s"]
        .as_f64()
        .expect("applied");
    assert!((applied - 0.05).abs() < 0.01, "{applied}");

    let (code, err, off) = align(&["--no-odo-offset-compensation"], "off.json");
    assert_eq!(code, EXIT_OK, "{err}");
    assert_eq!(off["health"]["status"], "degraded");
    assert!(off["input"]["odo_offset_applied"].is_null());
    let timing = off["health"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["name"] == "odometer_timing")
        .expect("timing check");
    assert_eq!(timing["passed"], false, "{timing}");

    let (code, err, declared) = align(&["--odo-delay-s", "0.05"], "declared.json");
    assert_eq!(code, EXIT_OK, "{err}");
    eprintln!("declared: {}", declared["input"]["odo_offset_estimated"]);
    assert!(declared["input"]["odo_offset_applied"].is_null());
}

/// Well-timed drives with truths drawn from the priors (seeds 0–49, lever arms
/// of metres): the estimate is within 3σ of a well-timed odometer (`dt/2`) on
/// every one, so nothing is shifted. Before the timing matching fitted the
/// wheel's lever-arm term it read up to 22.2 ms here (12 drives beyond 3σ).
#[test]
fn drives_drawn_from_the_priors_are_not_shifted() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run};
    let base = Scenario::paper_table1();
    for seed in 0..50u64 {
        let s = scenario_for_run(&base, seed, TruthDraw::FromPriors);
        let r = odoins::pipeline::run_scenario(&s, seed)
            .expect("runs")
            .0
            .report;
        assert!(
            r.input.odo_offset_applied.is_none(),
            "seed {seed}: {:?} {:?}",
            r.input.odo_offset_estimated,
            r.input.odo_offset_applied
        );
        let o = r.input.odo_offset_estimated.expect("the drive accelerates");
        assert!(
            (o.offset_s - 0.005).abs() <= 3.0 * o.sigma_s,
            "seed {seed}: {o:?}"
        );
    }
}

/// A latency between the check's 10 ms and the old 30 ms limit (20 ms, drawn
/// truths and fixed): found, removed, every estimate within 3σ (tolerance 3.1σ:
/// 15 states × 4 runs), health `ok`. It used to be left in place and flagged.
#[test]
fn a_20_ms_late_odometer_is_removed() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run};
    for (seed, draw) in [
        (1, TruthDraw::Fixed),
        (2, TruthDraw::Fixed),
        (3, TruthDraw::FromPriors),
        (4, TruthDraw::FromPriors),
    ] {
        let sc = scenario_for_run(&late(0.02), seed, draw);
        let (o, _) = odoins::pipeline::run_scenario(&sc, seed).expect("runs");
        let r = &o.report;
        let applied = r.input.odo_offset_applied.expect("20 ms is significant");
        assert!(
            (applied.applied_s - 0.02).abs() <= 3.0 * applied.sigma_s,
            "seed {seed}: {applied:?}"
        );
        let (t, rows) = table(r);
        for (name, e, s) in &rows {
            assert!(e.abs() <= 3.1 * s, "seed {seed}: {name} beyond 3σ\n{t}");
        }
        assert_eq!(r.health.status, Status::Ok, "seed {seed}");
    }
}
