use std::time::Instant;

use odoins_attitude::Vec3;
use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H, arw_rad_per_sqrt_s};
use odoins_sim::{Scenario, Segment, simulate};
use odoins_strapdown::ImuIncrement;

use super::*;

/// The sensor streams of a simulated drive (odometer speed = distance / dt),
/// and the noise the scenario states; nothing else of the simulation.
fn drive(sc: &Scenario, seed: u64) -> (Vec<Sample>, SampleInterval, SensorNoise) {
    let sim = simulate(sc, seed).expect("scenario simulates");
    let dt = SampleInterval::from_hz(sim.rate_hz).expect("positive rate");
    let samples = sim
        .imu
        .iter()
        .zip(&sim.odo)
        .map(|(m, o)| {
            let imu = ImuIncrement {
                dtheta_b: m.dtheta_b,
                dv_b: m.dv_b,
            };
            Sample::new(imu, o.dist_m / dt.seconds()).expect("finite")
        })
        .collect();
    let noise = SensorNoise {
        gyro_arw_rad_per_sqrt_s: arw_rad_per_sqrt_s(sc.imu.gyro_arw_deg_per_sqrt_h),
        accel_vrw_mps_per_sqrt_s: sc.imu.accel_vrw_ug_per_sqrt_hz * MPS2_PER_UG,
        odo_speed_sigma_mps: sc.odometer.speed_noise_mps,
        nhc_sigma_mps: 0.001,
        gyro_bias_sigma_radps: 1e-7,
        accel_bias_sigma_mps2: 1e-3,
        gyro_bias_rw_radps_per_sqrt_s: 0.0,
        accel_bias_rw_mps2_per_sqrt_s: 0.0,
    };
    (samples, dt, noise)
}

fn run(samples: &[Sample], dt: SampleInterval, noise: &SensorNoise) -> (Vec<Sample>, ScreenOutput) {
    screen(samples, dt, noise, &FaultScreenConfig::default()).expect("default config")
}

/// 15 m/s straight, a 30° turn entered over 1 s (30 °/s peak), a 90° turn
/// at 30 °/s peak, hard braking (3 m/s² peak) to a stop.
fn turn_and_brake() -> Scenario {
    let mut sc = Scenario::paper_table1();
    sc.name = "turn_and_brake".to_owned();
    sc.initial.speed_mps = 15.0;
    sc.segments = vec![
        Segment::hold(20.0),
        Segment::turn(2.0, 30.0),
        Segment::hold(10.0),
        Segment::turn(6.0, -90.0),
        Segment::hold(10.0),
        Segment::speed_to(10.0, 0.0),
        Segment::hold(10.0),
    ];
    sc
}

/// Start of the braking in [`turn_and_brake`] (s).
const BRAKE_START_S: f64 = 48.0;

/// The largest odometer residual over its threshold on a drive, after the warm-up.
fn odometer_margin(samples: &[Sample], dt: SampleInterval, noise: &SensorNoise) -> f64 {
    let lim = FaultScreen::new(dt, noise, &FaultScreenConfig::default())
        .expect("default config")
        .lim;
    let mut st = OdoStage::default();
    let mut worst: f64 = 0.0;
    for s in samples {
        if let Some(e) = st.step(s, &lim) {
            if st.since_init >= lim.warmup {
                let thr = st.threshold_mps(&lim);
                worst = worst.max(e.abs() / thr);
            }
        }
    }
    worst
}

/// Time of the screen against a loop that only moves the samples (best of 5).
#[test]
fn overhead_on_the_default_drive() {
    let (samples, dt, noise) = drive(&Scenario::paper_table1(), 1);
    let cfg = FaultScreenConfig::default();
    let mut sink = Vec::with_capacity(samples.len());
    let mut best = [f64::INFINITY; 2];
    for _ in 0..5 {
        sink.clear();
        let t0 = Instant::now();
        let mut fs = FaultScreen::new(dt, &noise, &cfg).expect("default config");
        sink.extend(samples.iter().filter_map(|s| fs.push(*s)));
        sink.extend(fs.finish().tail);
        best[0] = best[0].min(t0.elapsed().as_secs_f64());
        assert_eq!(sink.len(), samples.len());
        sink.clear();
        let t0 = Instant::now();
        sink.extend(samples.iter().map(|s| std::hint::black_box(*s)));
        best[1] = best[1].min(t0.elapsed().as_secs_f64());
        assert_eq!(sink.len(), samples.len());
    }
    eprintln!(
        "screen {:.2} ms, pass-through {:.3} ms for {} samples ({:.0} ns per sample more)",
        best[0] * 1e3,
        best[1] * 1e3,
        samples.len(),
        (best[0] - best[1]) / samples.len() as f64 * 1e9
    );
}

#[test]
fn clean_drives_pass_through_bit_identical() {
    for (sc, seeds) in [(Scenario::paper_table1(), 1..=3), (turn_and_brake(), 1..=3)] {
        for seed in seeds {
            let (samples, dt, noise) = drive(&sc, seed);
            let (out, rest) = run(&samples, dt, &noise);
            assert!(
                rest.events.is_empty(),
                "{} seed {seed}: {:?}",
                sc.name,
                rest.events
            );
            assert_eq!(rest.events_dropped, 0);
            assert_eq!(out.len(), samples.len());
            assert!(out == samples, "{} seed {seed}: samples changed", sc.name);
            let margin = odometer_margin(&samples, dt, &noise);
            eprintln!(
                "{} seed {seed}: largest |e| / threshold {margin:.3}",
                sc.name
            );
            assert!(margin < 0.8, "{} seed {seed}: {margin}", sc.name);
        }
    }
}

/// Where a fault was put (sample indices, end exclusive) and what must be found.
struct Injected {
    kind: FaultKind,
    start: usize,
    end: usize,
}

fn find<'a>(events: &'a [FaultEvent], inj: &Injected, dt: f64) -> &'a FaultEvent {
    events
        .iter()
        .find(|e| e.kind == inj.kind && (e.start_s - inj.start as f64 * dt).abs() <= 0.5)
        .unwrap_or_else(|| {
            panic!(
                "{:?} at {} s not found in {events:?}",
                inj.kind,
                inj.start as f64 * dt
            )
        })
}

/// Checks the events against the injections, and that the odometer stretches
/// are excluded and nothing else is.
fn check(
    samples: &[Sample],
    out: &[Sample],
    events: &[FaultEvent],
    injected: &[Injected],
    dt: f64,
    label: &str,
) {
    assert_eq!(events.len(), injected.len(), "{label}: {events:?}");
    for inj in injected {
        let ev = find(events, inj, dt);
        let end_s = (inj.end - 1) as f64 * dt;
        assert!(
            (ev.end_s - end_s).abs() <= 0.5,
            "{label}: {ev:?} should end at {end_s}"
        );
        eprintln!(
            "{label}: {:?} put {:.2}–{:.2} s, found {:.2}–{:.2} s, recognised at {:.2} s (+{:.2} s), magnitude {:.4}, threshold {:.4}",
            inj.kind,
            inj.start as f64 * dt,
            end_s,
            ev.start_s,
            ev.end_s,
            ev.detected_s,
            ev.detected_s - inj.start as f64 * dt,
            ev.magnitude,
            ev.threshold
        );
        if matches!(inj.kind, FaultKind::GyroSpike | FaultKind::AccelSpike) {
            continue;
        }
        let excluded = (inj.start..inj.end)
            .filter(|&i| out[i].odometer().is_none())
            .count();
        assert!(
            excluded * 10 >= (inj.end - inj.start) * 9,
            "{label}: {excluded} excluded of {:?}",
            inj.kind
        );
    }
    // Outside the injected stretches, at most 0.5 s of readings lost per fault.
    let inside = |i: usize| injected.iter().any(|j| (j.start..j.end).contains(&i));
    let lost = (0..out.len())
        .filter(|&i| !inside(i) && out[i].odometer().is_none() && samples[i].odometer().is_some())
        .count();
    assert!(
        (lost as f64) * dt <= 0.5 * injected.len() as f64,
        "{label}: {lost} extra readings excluded"
    );
}

#[test]
fn injected_faults_on_the_default_drive_are_found_and_removed() {
    let sc = Scenario::paper_table1();
    for seed in 1..=3 {
        let (clean, dt, noise) = drive(&sc, seed);
        let dts = dt.seconds();
        let mut samples = clean.clone();
        let imu_at = |s: &Sample, f: &dyn Fn(&mut ImuIncrement)| {
            let mut imu = *s.imu();
            f(&mut imu);
            s.with_imu(imu).expect("finite")
        };
        // A gyro spike during the first grade change, an accelerometer
        // spike on the forward axis on the south leg.
        let gyro_at = 20_000;
        samples[gyro_at] = imu_at(&samples[gyro_at], &|i| {
            i.dtheta_b += Vec3::new(0.0, 0.0, 0.05);
        });
        let accel_at = 30_050;
        samples[accel_at] = imu_at(&samples[accel_at], &|i| {
            i.dv_b += Vec3::new(0.0, 0.1, 0.0);
        });
        let set = |s: &Sample, y: f64| Sample::new(*s.imu(), y).expect("finite");
        // Odometer reads 0 for 3 s inside the acceleration (TYPE1).
        for s in &mut samples[9_800..10_100] {
            *s = set(s, 0.0);
        }
        // A 1 s burst of +10 % (wheel slip) while cruising.
        for s in &mut samples[13_000..13_100] {
            *s = set(s, 1.1 * s.odo_speed_mps());
        }
        // Stuck at a constant for 5 s inside the deceleration (TYPE1).
        let stuck = samples[57_500].odo_speed_mps();
        for s in &mut samples[57_500..58_000] {
            *s = set(s, stuck);
        }
        let (out, rest) = run(&samples, dt, &noise);
        let injected = [
            Injected {
                kind: FaultKind::OdometerDropout,
                start: 9_800,
                end: 10_100,
            },
            Injected {
                kind: FaultKind::WheelSlip,
                start: 13_000,
                end: 13_100,
            },
            Injected {
                kind: FaultKind::GyroSpike,
                start: gyro_at,
                end: gyro_at + 1,
            },
            Injected {
                kind: FaultKind::AccelSpike,
                start: accel_at,
                end: accel_at + 1,
            },
            Injected {
                kind: FaultKind::OdometerStuck,
                start: 57_500,
                end: 58_000,
            },
        ];
        let label = format!("default seed {seed}");
        check(&samples, &out, &rest.events, &injected, dts, &label);
        // The bridges land on the clean data, to the sensor noise.
        let gz = out[gyro_at].imu().dtheta_b.z() - clean[gyro_at].imu().dtheta_b.z();
        assert!(gz.abs() < 1e-6, "{label}: gyro bridge off by {gz} rad");
        let ay = out[accel_at].imu().dv_b.y() - clean[accel_at].imu().dv_b.y();
        assert!(ay.abs() < 1e-4, "{label}: accel bridge off by {ay} m/s");
        // The spike events report the removed area.
        let g = find(&rest.events, &injected[2], dts);
        assert!((g.magnitude - 0.05).abs() < 1e-4, "{g:?}");
        // Every IMU increment other than the two spikes is untouched.
        for (i, (a, b)) in out.iter().zip(&samples).enumerate() {
            if i != gyro_at && i != accel_at {
                assert_eq!(a.imu(), b.imu(), "{label}: increment {i} changed");
            }
        }
    }
}

/// The MEMS drive (`mems_gnss.toml`, ARW 0.2 °/√h) with its gyro bias prior
/// of 50 °/h declared to the screen, on the Monte Carlo's seed-6 draw (x gyro
/// 96 °/h, lever arm (0.3, −9.5, 3.2) m; `odoins montecarlo` found a false
/// wheel slip from 79 s to the end there before the gate's noise allowance and
/// the bias allowance) and on the shipped drive with ±3σ x gyro biases.
fn mems_drives() -> Vec<(String, Scenario, u64)> {
    let shipped = Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("shipped scenario");
    let mut mc6 = shipped.clone();
    mc6.imu.gyro_drift_deg_per_h = [96.440_349, -19.957_525, 16.640_579];
    mc6.imu.accel_bias_ug = [-4_264.424_8, 3_250.056_2, -8_179.577_9];
    mc6.odometer.lever_arm_m = [0.304_376, -9.508_125, 3.232_424];
    let mut out = vec![("mems mc seed 6".to_owned(), mc6, 6)];
    for bx in [150.0, -150.0] {
        let mut sc = shipped.clone();
        sc.imu.gyro_drift_deg_per_h[0] = bx;
        out.push((format!("mems x gyro {bx} deg/h"), sc, 2));
    }
    out
}

fn mems_noise(noise: SensorNoise) -> SensorNoise {
    SensorNoise {
        gyro_bias_sigma_radps: 50.0 * RADPS_PER_DEG_PER_H,
        accel_bias_sigma_mps2: 5_000.0 * MPS2_PER_UG,
        ..noise
    }
}

#[test]
fn a_mems_gyro_bias_is_no_wheel_slip() {
    for (label, sc, seed) in mems_drives() {
        let (samples, dt, noise) = drive(&sc, seed);
        let noise = mems_noise(noise);
        let (out, rest) = run(&samples, dt, &noise);
        assert!(rest.events.is_empty(), "{label}: {:?}", rest.events);
        assert!(out == samples, "{label}: samples changed");
        let margin = odometer_margin(&samples, dt, &noise);
        eprintln!("{label}: largest |e| / threshold {margin:.3}");
        assert!(margin < 0.95, "{label}: {margin}");
    }
}

/// The default drive's odometer faults put into the MEMS drives are still
/// found and excluded, against the wider MEMS thresholds.
#[test]
fn odometer_faults_on_a_mems_drive_are_found() {
    for (label, sc, seed) in mems_drives() {
        let (mut samples, dt, noise) = drive(&sc, seed);
        let noise = mems_noise(noise);
        let set = |s: &Sample, y: f64| Sample::new(*s.imu(), y).expect("finite");
        for s in &mut samples[9_800..10_100] {
            *s = set(s, 0.0);
        }
        for s in &mut samples[13_000..13_100] {
            *s = set(s, 1.1 * s.odo_speed_mps());
        }
        let stuck = samples[57_500].odo_speed_mps();
        for s in &mut samples[57_500..58_000] {
            *s = set(s, stuck);
        }
        let (out, rest) = run(&samples, dt, &noise);
        let injected = [
            Injected {
                kind: FaultKind::OdometerDropout,
                start: 9_800,
                end: 10_100,
            },
            Injected {
                kind: FaultKind::WheelSlip,
                start: 13_000,
                end: 13_100,
            },
            Injected {
                kind: FaultKind::OdometerStuck,
                start: 57_500,
                end: 58_000,
            },
        ];
        check(
            &samples,
            &out,
            &rest.events,
            &injected,
            dt.seconds(),
            &label,
        );
    }
}

#[test]
fn a_stuck_odometer_during_hard_braking_is_excluded() {
    let sc = turn_and_brake();
    for seed in 1..=3 {
        let (mut samples, dt, noise) = drive(&sc, seed);
        let dts = dt.seconds();
        let start = ((BRAKE_START_S + 1.0) / dts).round() as usize;
        let end = start + 500;
        let stuck = samples[start].odo_speed_mps();
        for s in &mut samples[start..end] {
            *s = Sample::new(*s.imu(), stuck).expect("finite");
        }
        let (out, rest) = run(&samples, dt, &noise);
        let injected = [Injected {
            kind: FaultKind::OdometerStuck,
            start,
            end,
        }];
        check(
            &samples,
            &out,
            &rest.events,
            &injected,
            dts,
            &format!("brake seed {seed}"),
        );
    }
}

#[test]
fn an_odometer_reading_zero_at_a_standstill_is_no_fault() {
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let noise = SensorNoise {
        gyro_arw_rad_per_sqrt_s: 3e-7,
        accel_vrw_mps_per_sqrt_s: 1e-4,
        odo_speed_sigma_mps: 0.01,
        nhc_sigma_mps: 1e-3,
        gyro_bias_sigma_radps: 1e-7,
        accel_bias_sigma_mps2: 1e-3,
        gyro_bias_rw_radps_per_sqrt_s: 0.0,
        accel_bias_rw_mps2_per_sqrt_s: 0.0,
    };
    let still = ImuIncrement::from_rates(Vec3::zeros(), Vec3::new(0.0, 0.3, 9.8), dt);
    let samples = vec![Sample::new(still, 0.0).expect("finite"); 3_000];
    let (out, rest) = run(&samples, dt, &noise);
    assert!(rest.events.is_empty(), "{:?}", rest.events);
    assert!(out == samples);
    // The same standstill with the odometer suddenly reading 2 m/s for 1 s is one.
    let mut bad = samples.clone();
    for s in &mut bad[1_000..1_100] {
        *s = Sample::new(still, 2.0).expect("finite");
    }
    let (out, rest) = run(&bad, dt, &noise);
    assert_eq!(rest.events.len(), 1, "{:?}", rest.events);
    assert_eq!(rest.events[0].kind, FaultKind::OdometerStuck);
    assert!(
        (rest.events[0].start_s - 10.0).abs() < 0.02,
        "{:?}",
        rest.events
    );
    assert!((1_000..1_100).all(|i| out[i].odometer().is_none()));
}

#[test]
fn a_bad_configuration_is_refused() {
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let noise = SensorNoise {
        gyro_arw_rad_per_sqrt_s: 3e-7,
        accel_vrw_mps_per_sqrt_s: 1e-4,
        odo_speed_sigma_mps: 0.01,
        nhc_sigma_mps: 1e-3,
        gyro_bias_sigma_radps: 1e-7,
        accel_bias_sigma_mps2: 1e-3,
        gyro_bias_rw_radps_per_sqrt_s: 0.0,
        accel_bias_rw_mps2_per_sqrt_s: 0.0,
    };
    let cfg = FaultScreenConfig {
        odo_floor_mps: f64::NAN,
        ..FaultScreenConfig::default()
    };
    assert!(matches!(
        FaultScreen::new(dt, &noise, &cfg),
        Err(FaultScreenError::BadParameter {
            name: "odo_floor_mps",
            ..
        })
    ));
    let cfg = FaultScreenConfig {
        end_confirm_s: 3.0,
        ..FaultScreenConfig::default()
    };
    assert!(FaultScreen::new(dt, &noise, &cfg).is_err());
    // A drive shorter than the windows comes back whole.
    let s = Sample::new(ImuIncrement::default(), 1.0).expect("finite");
    let (out, rest) = screen(&[s; 3], dt, &noise, &FaultScreenConfig::default()).expect("ok");
    assert_eq!(out, vec![s; 3]);
    assert!(rest.events.is_empty());
}
