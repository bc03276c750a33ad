//! Integration tests: observe. The segment detectors, verdicts and the local
//! cross-check on simulated drives (sensor data only go in; the truth is used
//! only to judge the output).

use odoins_attitude::{MountingAngles, Vec3};
use odoins_observe::{
    Observability, ObservabilityReport, ObserveConfig, ObserveError, SegmentKind, StateGroup,
    StatePrior, StreamingAnalyser, analyse,
};
use odoins_odometer::{Datasheet, OdometerModel, Sample, SensorNoise, State};
use odoins_sim::{ManoeuvreKind, Scenario, SimOutput, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};

fn sensor_data(out: &SimOutput) -> (Vec<Sample>, SampleInterval) {
    let dt = SampleInterval::from_hz(out.rate_hz).expect("positive rate");
    let samples = out
        .imu
        .iter()
        .zip(&out.odo)
        .map(|(s, o)| {
            let inc = ImuIncrement {
                dtheta_b: s.dtheta_b,
                dv_b: s.dv_b,
            };
            // Mean speed over each IMU interval, from the distance increments.
            Sample::new(inc, o.dist_m / dt.seconds()).expect("simulated data are finite")
        })
        .collect();
    (samples, dt)
}

fn repeated(inc: ImuIncrement, n: usize) -> Vec<Sample> {
    vec![Sample::new(inc, 0.0).expect("finite"); n]
}

/// The configuration an engineer would write for this scenario: the data-sheet
/// noise of the paper's Table 1 scenario and the installation drawing
/// (nominal `k = 1`, zero mounting angles, a tape-measured lever arm).
fn config(sc: &Scenario) -> ObserveConfig {
    let pos = Geodetic::from_degrees(
        sc.location.lat_deg,
        sc.location.lon_deg,
        sc.location.height_m,
    );
    let noise = SensorNoise::from(Datasheet {
        gyro_arw_deg_per_sqrt_h: sc.imu.gyro_arw_deg_per_sqrt_h,
        accel_vrw_ug_per_sqrt_hz: sc.imu.accel_vrw_ug_per_sqrt_hz,
        gyro_bias_sigma_deg_per_h: 0.02,
        accel_bias_sigma_ug: 100.0,
        odo_speed_sigma_mps: sc.odometer.speed_noise_mps.max(1e-3),
        nhc_sigma_mps: 0.1,
    });
    let nominal = OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::new(2.1, 4.9, -0.4),
    };
    ObserveConfig::new(pos, noise, nominal, StatePrior::paper_table1())
}

fn run(sc: &Scenario, seed: u64) -> (SimOutput, ObservabilityReport) {
    let out = simulate(sc, seed).expect("valid scenario");
    let (samples, dt) = sensor_data(&out);
    let report = analyse(&samples, dt, &config(sc)).expect("analysis runs");
    (out, report)
}

fn straight_flat() -> Scenario {
    use odoins_sim::Segment as S;
    let mut sc = Scenario::paper_table1();
    sc.name = "straight_flat".to_owned();
    sc.segments = vec![
        S::hold(60.0),
        S::speed_to(20.0, 10.0),
        S::hold(120.0),
        S::speed_to(20.0, 0.0),
        S::hold(20.0),
    ];
    sc
}

fn expected_kind(k: ManoeuvreKind) -> SegmentKind {
    match k {
        ManoeuvreKind::Accelerate | ManoeuvreKind::Decelerate => SegmentKind::Type1,
        ManoeuvreKind::Turn | ManoeuvreKind::Pitch | ManoeuvreKind::Roll => SegmentKind::Type3,
        _ => SegmentKind::Type2,
    }
}

fn summary(r: &ObservabilityReport) -> String {
    r.segments
        .iter()
        .map(|s| {
            format!(
                "{:?} {:.2}-{:.2} exc {:.3e}",
                s.kind, s.start_s, s.end_s, s.excitation
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn default_loop_detects_every_manoeuvre_and_calls_the_lever_arm_observable() {
    let sc = Scenario::paper_table1();
    let (out, r) = run(&sc, 7);
    // Every manoeuvre the scenario defines has a segment of the matching type within ±1 s.
    for m in &out.manoeuvres {
        let kind = expected_kind(m.kind);
        let hit = r
            .segments_of(kind)
            .any(|s| (s.start_s - m.start_s).abs() <= 1.0 && (s.end_s - m.end_s).abs() <= 1.0);
        assert!(
            hit,
            "no {kind:?} segment for {m:?}; detected:\n{}",
            summary(&r)
        );
    }
    // ... and nothing else: every detected segment matches one manoeuvre.
    for s in &r.segments {
        let hit = out.manoeuvres.iter().any(|m| {
            expected_kind(m.kind) == s.kind
                && (s.start_s - m.start_s).abs() <= 1.0
                && (s.end_s - m.end_s).abs() <= 1.0
        });
        assert!(hit, "spurious segment {s:?}");
    }
    // Theorem 1 on the loop.
    let verdict = |s: State| r.verdict(s).expect("reported").observability;
    for s in State::LEVER_ARM {
        assert!(verdict(s).is_observable(), "{s}: {:?}", r.verdict(s));
    }
    for s in [State::ScaleK, State::AlphaX, State::AlphaZ] {
        assert_eq!(
            verdict(s),
            Observability::ObservableUpToIndistinguishableSet,
            "{s}"
        );
    }
    assert_eq!(verdict(State::AlphaY), Observability::Unobservable);
    // Vertical lever arm weaker than horizontal: pitch manoeuvres are small (paper, Fig. 7).
    let la = r.metric(StateGroup::LeverArm).expect("computed");
    assert!(
        la.axis_strength[2] < 0.5 * la.axis_strength[0].min(la.axis_strength[1]),
        "lever-arm axis strengths {:?}",
        la.axis_strength
    );
    assert_eq!(
        verdict(State::LeverZ),
        Observability::WeaklyObservable,
        "{:?}",
        r.verdict(State::LeverZ)
    );
    assert_eq!(
        verdict(State::GyroBiasZ),
        Observability::WeaklyObservable,
        "{:?}",
        r.verdict(State::GyroBiasZ)
    );

    // Local cross-check: αy is the null direction of the stacked PWCS matrix.
    let l = r.local.as_ref().expect("a constant-attitude segment");
    assert_eq!(
        l.null_state,
        State::AlphaY,
        "null direction {:?}",
        l.null_direction
    );
    let s = &l.singular_values;
    assert!(s[s.len() - 1] < 1e-9 * s[0], "singular values {s:?}");
    let ay = l
        .states
        .iter()
        .position(|&s| s == State::AlphaY)
        .expect("state");
    assert!(
        l.null_direction[ay].abs() > 1.0 - 1e-9,
        "{:?}",
        l.null_direction
    );
    // ... and the global verdict's weak states are weak locally too: the z gyro
    // drift is the weakest state after αy, the vertical lever arm is in the
    // weaker half overall and the weakest lever-arm component (paper, Figs. 7, 10).
    let rank = |state: State| {
        l.ranking_weakest_first
            .iter()
            .position(|&s| s == state)
            .expect("ranked")
    };
    let ratio =
        |state: State| l.posterior_ratio[l.states.iter().position(|&s| s == state).expect("state")];
    let ctx = format!(
        "{:?} (ratios {:?})",
        l.ranking_weakest_first, l.posterior_ratio
    );
    assert_eq!(l.ranking_weakest_first[0], State::AlphaY, "{ctx}");
    assert_eq!(l.ranking_weakest_first[1], State::GyroBiasZ, "{ctx}");
    assert!(rank(State::LeverZ) < l.states.len() / 2, "{ctx}");
    assert!(
        ratio(State::LeverZ) > ratio(State::LeverX) && ratio(State::LeverZ) > ratio(State::LeverY),
        "{ctx}"
    );
    // No global-vs-local disagreement for the states the global verdict calls weak.
    for name in [State::LeverZ, State::GyroBiasZ] {
        assert!(
            !r.disagreements
                .iter()
                .any(|d| d.starts_with(&format!("{name}:"))),
            "{:#?}",
            r.disagreements
        );
    }
    // The report serialises and reads back.
    let json = serde_json::to_string(&r).expect("serialisable");
    let back: ObservabilityReport = serde_json::from_str(&json).expect("deserialisable");
    // (serde_json's default float parsing may differ in the last bit, so compare exactly what is exact.)
    assert_eq!(back.verdicts, r.verdicts);
    assert_eq!(back.segments.len(), r.segments.len());
    for (a, b) in back.segments.iter().zip(&r.segments) {
        assert_eq!(
            (a.kind, a.first_sample, a.end_sample),
            (b.kind, b.first_sample, b.end_sample)
        );
        assert!((a.excitation - b.excitation).abs() <= 1e-12 * b.excitation.abs());
    }
    for v in &r.verdicts {
        eprintln!("{:8} {:?}", v.state.name(), v.observability);
    }
    eprintln!(
        "local ranking (weakest first): {:?}",
        l.ranking_weakest_first
    );
    eprintln!("disagreements on the default loop: {:#?}", r.disagreements);
}

#[test]
fn straight_flat_drive_has_no_type3_and_an_unobservable_lever_arm() {
    let sc = straight_flat();
    let (out, r) = run(&sc, 11);
    assert_eq!(
        r.segments_of(SegmentKind::Type3).count(),
        0,
        "spurious TYPE3 on a straight flat drive:\n{}",
        summary(&r)
    );
    // The accelerations are still found.
    for m in out
        .manoeuvres
        .iter()
        .filter(|m| expected_kind(m.kind) == SegmentKind::Type1)
    {
        assert!(
            r.segments_of(SegmentKind::Type1)
                .any(|s| (s.start_s - m.start_s).abs() <= 1.0 && (s.end_s - m.end_s).abs() <= 1.0),
            "{m:?} missed:\n{}",
            summary(&r)
        );
    }
    for s in State::LEVER_ARM {
        let v = r.verdict(s).expect("reported");
        assert_eq!(v.observability, Observability::Unobservable, "{v:?}");
        assert!(v.remedy.is_some());
    }
    // Level throughout: horizontal accelerometer biases and the z gyro bias are not separable.
    for s in [State::AccelBiasX, State::AccelBiasY, State::GyroBiasZ] {
        let v = r.verdict(s).expect("reported");
        assert_eq!(v.observability, Observability::Unobservable, "{v:?}");
    }
    assert_eq!(
        r.verdict(State::ScaleK).expect("reported").observability,
        Observability::ObservableUpToIndistinguishableSet
    );
}

#[test]
fn a_drive_without_constant_attitude_is_reported_not_linearised() {
    // Spinning about the vertical at 0.2 rad/s for 30 s: TYPE3 throughout.
    let sc = straight_flat();
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let inc = ImuIncrement::from_rates(
        odoins_attitude::Vec3::new(0.0, 0.0, 0.2),
        odoins_attitude::Vec3::new(0.0, 0.0, 9.8),
        dt,
    );
    let samples = repeated(inc, 3000);
    let segs = odoins_observe::detect_segments(&samples, dt, &config(&sc)).expect("detection runs");
    assert_eq!(segs.len(), 1, "{segs:?}");
    assert_eq!(segs[0].kind, SegmentKind::Type3);
    // The global analysis stands; the local cross-check says it could not run.
    let r = analyse(&samples, dt, &config(&sc)).expect("global analysis runs");
    assert!(r.local.is_none());
    assert!(
        r.disagreements
            .iter()
            .any(|d| d.contains("local cross-check not run")),
        "{:?}",
        r.disagreements
    );
}

#[test]
fn noise_free_loop_gives_the_same_segments() {
    // With every sensor error off, the noise terms of the rule vanish and only
    // the deterministic floors (Earth and transport rate, Coriolis) remain.
    let sc = Scenario::paper_table1().noise_free();
    let (out, r) = run(&sc, 1);
    for m in &out.manoeuvres {
        let kind = expected_kind(m.kind);
        assert!(
            r.segments_of(kind)
                .any(|s| (s.start_s - m.start_s).abs() <= 1.0 && (s.end_s - m.end_s).abs() <= 1.0),
            "no {kind:?} segment for {m:?}; detected:\n{}",
            summary(&r)
        );
    }
    assert_eq!(r.segments.len(), out.manoeuvres.len(), "{}", summary(&r));
}

/// The streaming analyser fed sample by sample gives the batch report (the
/// batch form is its push loop; this checks the public streaming API end to
/// end, including the report's serialised form).
#[test]
fn streaming_push_loop_gives_the_batch_report() {
    for (sc, seed) in [(Scenario::paper_table1(), 7), (straight_flat(), 11)] {
        let out = simulate(&sc, seed).expect("valid scenario");
        let (samples, dt) = sensor_data(&out);
        let cfg = config(&sc);
        let batch = analyse(&samples, dt, &cfg).expect("analysis runs");
        let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
        for s in &samples {
            a.push(s);
        }
        assert_eq!(a.samples(), samples.len());
        let streamed = a.finish().expect("analysis runs");
        assert_eq!(streamed, batch, "{}", sc.name);
    }
}

#[test]
fn short_streams_are_refused() {
    let sc = straight_flat();
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let inc = ImuIncrement::from_rates(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 9.8), dt);
    let mut short = StreamingAnalyser::new(dt, &config(&sc)).expect("valid config");
    for s in &repeated(inc, 10) {
        short.push(s);
    }
    assert_eq!(short.samples(), 10);
    let err = short.finish().expect_err("10 samples");
    assert!(
        matches!(err, ObserveError::TooShort { samples: 10, needed } if needed > 10),
        "{err:?}"
    );
    // The batch form refuses the same.
    let err = analyse(&repeated(inc, 10), dt, &config(&sc)).expect_err("10 samples");
    assert!(
        matches!(err, ObserveError::TooShort { samples: 10, .. }),
        "{err:?}"
    );
}

/// Memory: the analyser's buffers are sized by the configuration. Ten times
/// the default drive (6000 s, 600 000 samples) leaves every internal buffer's
/// capacity where 600 s left it; only the output list of segments grows.
#[test]
fn streaming_memory_does_not_grow_with_the_drive() {
    let sc = Scenario::paper_table1();
    let out = simulate(&sc, 7).expect("valid scenario");
    let (samples, dt) = sensor_data(&out);
    let cfg = config(&sc);
    let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
    let at_start = a.buffered_samples();
    let mut after_one = 0;
    for lap in 0..10 {
        for s in &samples {
            a.push(s);
        }
        if lap == 0 {
            after_one = a.buffered_samples();
        }
    }
    assert_eq!(a.samples(), 10 * samples.len());
    let after_ten = a.buffered_samples();
    assert_eq!(
        after_one, after_ten,
        "buffers grew: {after_one} -> {after_ten}"
    );
    // Bounded by the configuration, not the 60 000 samples of one lap: a few
    // smoothing windows and merge gaps, one PWCS piece, the coarse-attitude wait.
    let bound = 4 * 512 + 2 * 100 + 2 * (odoins_observe::COARSE_MAX_S / cfg.pwcs_piece_s) as usize;
    assert!(
        at_start <= after_one && after_one <= bound,
        "{at_start} {after_one} > {bound}"
    );
    let r = a.finish().expect("analysis runs");
    // The long drive is still analysed: ten laps of segments.
    let one = analyse(&samples, dt, &cfg).expect("analysis runs");
    assert!(
        r.segments.len() >= 10 * one.segments.len() - 10,
        "{} vs {}",
        r.segments.len(),
        one.segments.len()
    );
}

/// A recorded drive for `observe`'s remedies: `sc` simulated, written to CSV
/// and read back (the engine sees only the files; the directory is returned
/// because a file-backed drive re-reads its files for every pass).
fn recorded(
    sc: &Scenario,
    name: &str,
) -> (
    std::path::PathBuf,
    odoins::io::StreamedDrive,
    odoins::pipeline::Observed,
    odoins::measured::NoiseReport,
    odoins::pipeline::Settings,
) {
    let sim = simulate(sc, 5).expect("valid scenario");
    let dir = std::env::temp_dir().join(format!("odoins-it-observe-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    odoins::cli::write_simulation(&dir, sc, &sim).expect("write");
    let p = |f: &str| dir.join(f).display().to_string();
    let drive = odoins::io::read_drive(
        &p("imu.csv"),
        &p("odo.csv"),
        &odoins::io::ReadOptions::default(),
    )
    .expect("reads");
    let text = std::fs::read_to_string(dir.join("sensors.toml")).expect("sensors.toml");
    let settings = odoins::pipeline::Settings::from_sensors(
        &odoins::io::parse_sensors(&text, "sensors.toml").expect("parses"),
    );
    let (obs, noise, resolved) =
        odoins::pipeline::observe_resolved(&drive, &settings).expect("observes");
    (dir, drive, obs, noise, resolved)
}

/// Issue 17: `observe`'s remedies come from the bound. On a straight drive
/// (no turn: the lever arm never enters the dynamics) recorded to CSV, the
/// computed remedy for the horizontal lever arm is a turn driven after the
/// drive's end, with the bound's σ before → after; appending exactly that
/// continuation to the scenario, recording it again and re-running the bound on
/// the new files gives the claimed σ. The recorded-data bound (linearised
/// about the strapdown/odometer nominal) is also held against the
/// truth-linearised bound `plan` computes for the same scenario.
#[test]
fn computed_remedy_names_a_turn_for_the_lever_arm_and_the_appended_drive_confirms_it() {
    use odoins::plan::advice::Manoeuvre;
    use odoins::plan::remedy;
    use odoins_filter::idx;
    use odoins_sim::Segment as S;
    let mut sc = Scenario::paper_table1();
    sc.name = "straight_remedy".to_owned();
    sc.segments = vec![
        S::hold(60.0),
        S::speed_to(20.0, 10.0),
        S::hold(240.0),
        S::speed_to(20.0, 0.0),
        S::hold(20.0),
    ];
    let (dir, drive, obs, noise, settings) = recorded(&sc, "straight");
    let report = odoins::report::ObserveReport::of_drive(
        &drive,
        &settings,
        &obs,
        noise,
        "test".to_owned(),
        0.0,
        0.0,
    )
    .expect("remedies");
    let engine = report.analysis.remedy_engine.as_ref().expect("engine");
    assert_eq!(
        engine.heading_source,
        remedy::HeadingSource::CoarseAlignment
    );
    let rb = remedy::recorded_bound(&drive, &settings, &obs).expect("bound");
    // Against the truth-linearised bound of the same scenario and settings.
    let truth = odoins::plan::predict(&sc, &settings).expect("plan");
    let rec = rb.sigma();
    let ea = rb.end_attitude();
    let ta = truth.nominal.truth.last().expect("truth").attitude;
    eprintln!(
        "end attitude: nominal heading {:.3}° pitch {:.4}° roll {:.4}°, truth {:.3}° {:.4}° {:.4}°",
        ea.heading_deg_0_360(),
        ea.pitch_rad.to_degrees(),
        ea.roll_rad.to_degrees(),
        ta.heading_deg_0_360(),
        ta.pitch_rad.to_degrees(),
        ta.roll_rad.to_degrees()
    );
    let mut worst = 0.0f64;
    for st in [
        State::ScaleK,
        State::AlphaX,
        State::AlphaZ,
        State::PhiE,
        State::PhiU,
        State::LeverX,
        State::LeverY,
        State::LeverZ,
        State::GyroBiasX,
        State::GyroBiasZ,
        State::AccelBiasX,
    ] {
        let i = idx::at(st);
        let r = rec[i] / truth.sigma[i];
        eprintln!(
            "{st}: recorded-data bound {:.4e}, truth-linearised {:.4e} (ratio {r:.4})",
            rec[i], truth.sigma[i]
        );
        worst = worst.max((r - 1.0).abs());
    }
    // Measured: worst 0.3 % (l_y, 4.985 m against the 5 m prior).
    assert!(worst < 0.01, "worst ratio off by {worst}");
    let mut lever_y = None;
    for axis in [State::LeverX, State::LeverY] {
        let v = &report.observability[axis.name()];
        assert_eq!(v.verdict, "unobservable", "{axis}: {}", v.reason);
        assert!(v.reason.contains("remedy:"), "the written remedy is kept");
        let r = v.remedy.as_ref().expect("a computed remedy");
        eprintln!("{axis}: {}", r.summary);
        assert!(
            matches!(
                r.manoeuvre,
                Some(Manoeuvre::TurnLeft | Manoeuvre::TurnRight)
            ),
            "{axis}: {}",
            r.summary
        );
        assert!(r.summary.contains("turn"), "{}", r.summary);
        assert!(r.sigma_after < 0.5 * r.sigma_before, "{}", r.summary);
        if axis == State::LeverY {
            lever_y = Some(r.clone());
        }
    }
    let r = lever_y.expect("l_y");
    let m = r.manoeuvre.expect("a turn");
    let (cont, _) = rb.continuation(m).expect("applies");
    let mut appended = sc.clone();
    appended.name = "straight_remedy_appended".to_owned();
    appended.segments.extend(cont.segments);
    let (dir2, drive2, obs2, _, settings2) = recorded(&appended, "appended");
    let rb2 = remedy::recorded_bound(&drive2, &settings2, &obs2).expect("bound");
    let (scale, _) = remedy::display_unit(State::LeverY);
    let got = rb2.sigma()[idx::at(State::LeverY)] * scale;
    eprintln!(
        "l_y on the recorded appended drive: {got:.4} {} (claimed {:.4})",
        r.unit, r.sigma_after
    );
    assert!(
        (got / r.sigma_after - 1.0).abs() < 0.05,
        "claimed {} {}, re-run {got}",
        r.sigma_after,
        r.unit
    );
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(dir2);
}

/// Issue 17's "repeat the loop" for recorded data: on the default drive (a
/// closed loop) no manoeuvre of the library lowers the heading σ by 10 %, and
/// the computed remedy is to drive the recording once more, its σ from a
/// second pass of the recorded nominal. Recording the scenario with its
/// segments twice and re-running the bound on those files gives the claimed σ.
#[test]
fn the_heading_remedy_of_the_default_loop_is_to_drive_it_again_and_the_doubled_drive_confirms_it() {
    use odoins::plan::advice::Manoeuvre;
    use odoins::plan::remedy;
    use odoins_filter::idx;
    let sc = Scenario::paper_table1();
    let (dir, drive, obs, noise, settings) = recorded(&sc, "loop");
    let report = odoins::report::ObserveReport::of_drive(
        &drive,
        &settings,
        &obs,
        noise,
        "test".to_owned(),
        0.0,
        0.0,
    )
    .expect("remedies");
    let v = &report.observability[State::PhiU.name()];
    let r = v.remedy.as_ref().expect("a computed remedy");
    eprintln!("phi_u: {}", r.summary);
    assert_eq!(r.manoeuvre, Some(Manoeuvre::RepeatLoop), "{}", r.summary);
    assert!((r.added_s - sc.duration_s()).abs() < 0.1, "{}", r.added_s);
    assert!(r.sigma_after < 0.9 * r.sigma_before, "{}", r.summary);
    let mut twice = sc.clone();
    twice.name = "loop_twice".to_owned();
    twice.segments.extend(sc.segments.clone());
    let (dir2, drive2, obs2, _, settings2) = recorded(&twice, "loop-twice");
    let rb2 = remedy::recorded_bound(&drive2, &settings2, &obs2).expect("bound");
    let (scale, _) = remedy::display_unit(State::PhiU);
    let got = rb2.sigma()[idx::at(State::PhiU)] * scale;
    eprintln!(
        "phi_u on the recorded doubled drive: {got:.4} {} (claimed {:.4})",
        r.unit, r.sigma_after
    );
    assert!(
        // Measured: 0.7185′ against 0.7186′ claimed.
        (got / r.sigma_after - 1.0).abs() < 0.01,
        "claimed {} {}, re-run {got}",
        r.sigma_after,
        r.unit
    );
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(dir2);
}
