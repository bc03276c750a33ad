//! Simulates the paper's drive (Gao et al. 2018, Table 1 errors, seed 1) and
//! summarises it: the manoeuvres, the distance, the loop closure, and what
//! the parked IMU feels before the vehicle moves.
//!
//! Self-checks, each exiting non-zero when it fails: the truth's heading
//! change equals the scenario's turns; the odometer's distance times `k`
//! equals the truth path of the odometer point (eq. 4); the parked IMU senses
//! gravity and the Earth's rotation to within its Table 1 biases. Run it with
//! `cargo run -p odoins-sim --example drive_summary` (add `--release` for
//! speed; a scenario file can be passed as the first argument).

use std::collections::BTreeMap;
use std::process::ExitCode;

use odoins_sim::earth::normal_gravity_mps2;
use odoins_sim::{ManoeuvreKind, Scenario, simulate};

const OMEGA_IE_RADPS: f64 = 7.292_115e-5;

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn main() -> ExitCode {
    let scenario = match std::env::args().nth(1) {
        None => Scenario::paper_table1(),
        Some(path) => {
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("{path}: {e}");
                    return ExitCode::FAILURE;
                }
            };
            match Scenario::from_toml_str(&text) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{path}: {e}");
                    return ExitCode::FAILURE;
                }
            }
        }
    };
    let seed = 1;
    let out = match simulate(&scenario, seed) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("simulate: {e}");
            return ExitCode::FAILURE;
        }
    };
    let dt = 1.0 / out.rate_hz;
    let tp = &out.truth_params;

    println!(
        "scenario {:?}, seed {seed}: {:.0} s at {} Hz, {} IMU and odometer samples",
        scenario.name,
        scenario.duration_s(),
        out.rate_hz,
        out.imu.len()
    );
    println!("manoeuvres (kind, spans, total time, start times):");
    let mut by_kind: BTreeMap<String, (f64, Vec<String>)> = BTreeMap::new();
    for m in &out.manoeuvres {
        let e = by_kind.entry(format!("{:?}", m.kind)).or_default();
        e.0 += m.end_s - m.start_s;
        e.1.push(format!("{:.0}", m.start_s));
    }
    for (kind, (secs, starts)) in &by_kind {
        println!(
            "  {kind:<11} {:>2} {secs:>6.1} s  at {} s",
            starts.len(),
            starts.join(", ")
        );
    }

    // Path of the odometer point Q: v_Q^n = v_P^n + C_b^n (ω_nb^b × l^b).
    let speed_q = |k: usize| {
        let t = &out.truth[k];
        (t.v_n + t.c_b_n * t.omega_nb_b.cross(&tp.lever_arm_b_m)).norm()
    };
    let path_q_m: f64 = (1..out.truth.len())
        .map(|k| 0.5 * (speed_q(k - 1) + speed_q(k)) * dt)
        .sum();
    let odo_m: f64 = out.odo.iter().map(|o| o.dist_m).sum::<f64>() * tp.odometer_k;
    let max_speed = out.truth.iter().map(|t| t.v_n.norm()).fold(0.0, f64::max);
    let (first, last) = (&out.truth[0], &out.truth[out.truth.len() - 1]);
    let r_m = 6_371_000.0;
    let closure_m = ((last.pos.lat_rad - first.pos.lat_rad) * r_m)
        .hypot((last.pos.lon_rad - first.pos.lon_rad) * r_m * first.pos.lat_rad.cos());
    let heading_change_deg: f64 = out
        .truth
        .windows(2)
        .map(|w| {
            wrap_deg(
                w[1].attitude.heading_rad.to_degrees() - w[0].attitude.heading_rad.to_degrees(),
            )
        })
        .sum();
    let turns_deg: f64 = scenario.segments.iter().filter_map(|s| s.turn_deg).sum();
    println!(
        "distance {path_q_m:.1} m (odometer × k: {odo_m:.1} m), top speed {max_speed:.2} m/s, \
         heading change {heading_change_deg:+.3}°, ends {closure_m:.1} m from the start"
    );

    // What the IMU senses while parked (the first stationary span).
    let parked = out
        .manoeuvres
        .iter()
        .find(|m| m.kind == ManoeuvreKind::Stationary);
    let mut failures = 0;
    let mut check = |ok: bool, what: String| {
        println!("  [{}] {what}", if ok { "ok" } else { "FAIL" });
        failures += usize::from(!ok);
    };
    check(
        out.truth.len() == out.imu.len() + 1 && out.odo.len() == out.imu.len(),
        "truth at t = 0 and every epoch, one odometer sample per IMU sample".to_string(),
    );
    check(
        (heading_change_deg - turns_deg).abs() < 1e-6,
        format!("the truth turns by the scenario's {turns_deg:+.1}°"),
    );
    let odo_sigma_m = tp.odometer_distance_noise_m * (out.odo.len() as f64).sqrt();
    check(
        (odo_m - path_q_m).abs() < 5.0 * odo_sigma_m + 1e-6 * path_q_m,
        format!(
            "odometer distance × k matches the path of Q within 5σ of its noise ({:.3} m)",
            odo_m - path_q_m
        ),
    );
    if let Some(p) = parked {
        let samples: Vec<_> = out
            .imu
            .iter()
            .filter(|s| s.t_s > p.start_s && s.t_s <= p.end_s)
            .collect();
        let span_s = samples.len() as f64 * dt;
        let (mut dv, mut dth) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros());
        for s in &samples {
            dv += s.dv_b.as_vector();
            dth += s.dtheta_b.as_vector();
        }
        let f_mps2 = dv.norm() / span_s;
        let w_radps = dth.norm() / span_s;
        let g = normal_gravity_mps2(&first.pos);
        let bias_f = tp.accel_bias_b_mps2.norm();
        let bias_w = tp.gyro_bias_b_radps.norm();
        println!(
            "parked {span_s:.0} s: |f| = {f_mps2:.6} m/s² (normal gravity {g:.6}), \
             |ω| = {:.4} °/h (Earth {:.4} °/h)",
            w_radps.to_degrees() * 3600.0,
            OMEGA_IE_RADPS.to_degrees() * 3600.0
        );
        // White noise averages down over the span; the biases do not.
        let noise_f = tp.accel_vrw_mps_per_sqrt_s / span_s.sqrt();
        let noise_w = tp.gyro_arw_rad_per_sqrt_s / span_s.sqrt();
        check(
            (f_mps2 - g).abs() <= bias_f + 5.0 * noise_f,
            format!(
                "|f| within the accelerometer bias of g ({:+.2e} m/s²)",
                f_mps2 - g
            ),
        );
        check(
            (w_radps - OMEGA_IE_RADPS).abs() <= bias_w + 5.0 * noise_w,
            format!(
                "|ω| within the gyro bias of the Earth rate ({:+.4} °/h)",
                (w_radps - OMEGA_IE_RADPS).to_degrees() * 3600.0
            ),
        );
    }

    if failures == 0 {
        println!("all checks passed");
        ExitCode::SUCCESS
    } else {
        eprintln!("{failures} check(s) failed");
        ExitCode::FAILURE
    }
}
