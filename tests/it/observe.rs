//! Integration tests: observe. The segment detectors, verdicts and the local
//! cross-check on simulated drives (sensor data only go in; the truth is used
//! only to judge the output).

use odoins_attitude::{MountingAngles, Vec3};
use odoins_observe::{
    Observability, ObservabilityReport, ObserveConfig, ObserveError, SegmentKind, SensorNoise,
    StateGroup, StatePrior, StreamingAnalyser, analyse,
};
use odoins_odometer::OdometerModel;
use odoins_sim::{ManoeuvreKind, Scenario, SimOutput, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};

fn sensor_data(out: &SimOutput) -> (Vec<ImuIncrement>, Vec<f64>, SampleInterval) {
    let dt = SampleInterval::from_hz(out.rate_hz).expect("positive rate");
    let imu = out
        .imu
        .iter()
        .map(|s| ImuIncrement {
            dtheta_b: s.dtheta_b,
            dv_b: s.dv_b,
        })
        .collect();
    // Mean speed over each IMU interval, from the distance increments.
    let odo = out.odo.iter().map(|o| o.dist_m / dt.seconds()).collect();
    (imu, odo, dt)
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
    let noise = SensorNoise::from_datasheet(
        sc.imu.gyro_arw_deg_per_sqrt_h,
        sc.imu.accel_vrw_ug_per_sqrt_hz,
        0.02,
        sc.odometer.speed_noise_mps.max(1e-3),
        0.1,
    );
    let nominal = OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::new(2.1, 4.9, -0.4),
    };
    ObserveConfig::new(pos, noise, nominal, StatePrior::paper_table1())
}

fn run(sc: &Scenario, seed: u64) -> (SimOutput, ObservabilityReport) {
    let out = simulate(sc, seed).expect("valid scenario");
    let (imu, odo, dt) = sensor_data(&out);
    let report = analyse(&imu, &odo, dt, &config(sc)).expect("analysis runs");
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
    let verdict = |s: &str| r.verdict(s).expect("reported").observability;
    for s in ["l_x", "l_y", "l_z"] {
        assert!(verdict(s).is_observable(), "{s}: {:?}", r.verdict(s));
    }
    for s in ["k", "alpha_x", "alpha_z"] {
        assert_eq!(
            verdict(s),
            Observability::ObservableUpToIndistinguishableSet,
            "{s}"
        );
    }
    assert_eq!(verdict("alpha_y"), Observability::Unobservable);
    // Vertical lever arm weaker than horizontal: pitch manoeuvres are small (paper, Fig. 7).
    let la = r.metric(StateGroup::LeverArm).expect("computed");
    assert!(
        la.axis_strength[2] < 0.5 * la.axis_strength[0].min(la.axis_strength[1]),
        "lever-arm axis strengths {:?}",
        la.axis_strength
    );
    assert_eq!(
        verdict("l_z"),
        Observability::WeaklyObservable,
        "{:?}",
        r.verdict("l_z")
    );
    assert_eq!(
        verdict("b_gz"),
        Observability::WeaklyObservable,
        "{:?}",
        r.verdict("b_gz")
    );

    // Local cross-check: αy is the null direction of the stacked PWCS matrix.
    let l = &r.local;
    assert_eq!(
        l.null_state, "alpha_y",
        "null direction {:?}",
        l.null_direction
    );
    let s = &l.singular_values;
    assert!(s[s.len() - 1] < 1e-9 * s[0], "singular values {s:?}");
    let ay = l
        .state_names
        .iter()
        .position(|n| n == "alpha_y")
        .expect("state");
    assert!(
        l.null_direction[ay].abs() > 1.0 - 1e-9,
        "{:?}",
        l.null_direction
    );
    // ... and the global verdict's weak states are weak locally too: the z gyro
    // drift is the weakest state after αy, the vertical lever arm is in the
    // weaker half overall and the weakest lever-arm component (paper, Figs. 7, 10).
    let rank = |name: &str| {
        l.ranking_weakest_first
            .iter()
            .position(|n| n == name)
            .expect("ranked")
    };
    let ratio = |name: &str| {
        l.posterior_ratio[l.state_names.iter().position(|n| n == name).expect("state")]
    };
    let ctx = format!(
        "{:?} (ratios {:?})",
        l.ranking_weakest_first, l.posterior_ratio
    );
    assert_eq!(l.ranking_weakest_first[0], "alpha_y", "{ctx}");
    assert_eq!(l.ranking_weakest_first[1], "b_gz", "{ctx}");
    assert!(rank("l_z") < l.state_names.len() / 2, "{ctx}");
    assert!(
        ratio("l_z") > ratio("l_x") && ratio("l_z") > ratio("l_y"),
        "{ctx}"
    );
    // No global-vs-local disagreement for the states the global verdict calls weak.
    for name in ["l_z", "b_gz"] {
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
        eprintln!("{:8} {:?}", v.state, v.observability);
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
    for s in ["l_x", "l_y", "l_z"] {
        let v = r.verdict(s).expect("reported");
        assert_eq!(v.observability, Observability::Unobservable, "{v:?}");
        assert!(v.remedy.is_some());
    }
    // Level throughout: horizontal accelerometer biases and the z gyro bias are not separable.
    for s in ["b_ax", "b_ay", "b_gz"] {
        let v = r.verdict(s).expect("reported");
        assert_eq!(v.observability, Observability::Unobservable, "{v:?}");
    }
    assert_eq!(
        r.verdict("k").expect("reported").observability,
        Observability::ObservableUpToIndistinguishableSet
    );
}

#[test]
fn mismatched_lengths_are_an_error() {
    let sc = straight_flat();
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let imu = vec![ImuIncrement::default(); 1000];
    let err = analyse(&imu, &[0.0; 999], dt, &config(&sc)).expect_err("length mismatch");
    assert!(
        matches!(
            err,
            odoins_observe::ObserveError::LengthMismatch {
                imu: 1000,
                odo: 999
            }
        ),
        "{err:?}"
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
    let imu = vec![inc; 3000];
    let segs = odoins_observe::detect_segments(&imu, &[0.0; 3000], dt, &config(&sc))
        .expect("detection runs");
    assert_eq!(segs.len(), 1, "{segs:?}");
    assert_eq!(segs[0].kind, SegmentKind::Type3);
    let err = analyse(&imu, &[0.0; 3000], dt, &config(&sc)).expect_err("nothing to start from");
    assert!(
        matches!(
            err,
            odoins_observe::ObserveError::NoConstantAttitudeSegment { samples: 3000 }
        ),
        "{err:?}"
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
        let (imu, odo, dt) = sensor_data(&out);
        let cfg = config(&sc);
        let batch = analyse(&imu, &odo, dt, &cfg).expect("analysis runs");
        let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
        for (inc, y) in imu.iter().zip(&odo) {
            a.push(inc, *y).expect("finite");
        }
        assert_eq!(a.samples(), imu.len());
        let streamed = a.finish().expect("analysis runs");
        assert_eq!(streamed, batch, "{}", sc.name);
    }
}

#[test]
fn streaming_rejects_non_finite_samples_and_short_streams() {
    let sc = straight_flat();
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let mut a = StreamingAnalyser::new(dt, &config(&sc)).expect("valid config");
    let inc = ImuIncrement::from_rates(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 9.8), dt);
    for _ in 0..10 {
        a.push(&inc, 0.0).expect("finite");
    }
    let err = a.push(&inc, f64::NAN).expect_err("NaN speed");
    assert_eq!(err, ObserveError::NonFinite { index: 10 });
    let mut bad = inc;
    bad.dv_b = Vec3::new(0.0, f64::INFINITY, 0.0);
    assert_eq!(
        a.push(&bad, 0.0).expect_err("infinite Δv"),
        ObserveError::NonFinite { index: 10 }
    );
    // The rejected samples were not taken, and the analyser stays failed: a good
    // sample after a bad one would shift every later index by one.
    assert_eq!(a.samples(), 10);
    assert_eq!(
        a.push(&inc, 0.0).expect_err("failed before"),
        ObserveError::NonFinite { index: 10 }
    );
    assert_eq!(a.samples(), 10);
    assert_eq!(
        a.finish().expect_err("failed before"),
        ObserveError::NonFinite { index: 10 }
    );
    let mut short = StreamingAnalyser::new(dt, &config(&sc)).expect("valid config");
    for _ in 0..10 {
        short.push(&inc, 0.0).expect("finite");
    }
    let err = short.finish().expect_err("10 samples");
    assert!(
        matches!(err, ObserveError::TooShort { samples: 10, needed } if needed > 10),
        "{err:?}"
    );
    // The batch form reports the same index.
    let mut imu = vec![inc; 500];
    imu[321].dtheta_b = Vec3::new(f64::NAN, 0.0, 0.0);
    let err = analyse(&imu, &[0.0; 500], dt, &config(&sc)).expect_err("NaN rate");
    assert_eq!(err, ObserveError::NonFinite { index: 321 });
}

/// Memory: the analyser's buffers are sized by the configuration. Ten times
/// the default drive (6000 s, 600 000 samples) leaves every internal buffer's
/// capacity where 600 s left it; only the output list of segments grows.
#[test]
fn streaming_memory_does_not_grow_with_the_drive() {
    let sc = Scenario::paper_table1();
    let out = simulate(&sc, 7).expect("valid scenario");
    let (imu, odo, dt) = sensor_data(&out);
    let cfg = config(&sc);
    let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
    let at_start = a.buffered_samples();
    let mut after_one = 0;
    for lap in 0..10 {
        for (inc, y) in imu.iter().zip(&odo) {
            a.push(inc, *y).expect("finite");
        }
        if lap == 0 {
            after_one = a.buffered_samples();
        }
    }
    assert_eq!(a.samples(), 10 * imu.len());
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
    let one = analyse(&imu, &odo, dt, &cfg).expect("analysis runs");
    assert!(
        r.segments.len() >= 10 * one.segments.len() - 10,
        "{} vs {}",
        r.segments.len(),
        one.segments.len()
    );
}
