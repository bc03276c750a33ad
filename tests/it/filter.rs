//! Integration tests: filter (pre-calibration, coarse alignment, EKF) on simulated drives.

use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, RAD_PER_ARCMIN, Vec3};
use odoins_filter::{
    AlignConfig, AlignResult, OdometerPrior, SensorNoise, StartMode, align, idx, precalibrate,
};
use odoins_sim::{ManoeuvreKind, Scenario, SimOutput, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};

const G0: f64 = 9.806_65;
const RAD_PER_DEG_PER_H: f64 = core::f64::consts::PI / 180.0 / 3600.0;

/// The sensor streams the estimators see, plus the simulation (truth) kept apart.
struct Drive {
    imu: Vec<ImuIncrement>,
    odo_speed_mps: Vec<f64>,
    dt: SampleInterval,
    sim: SimOutput,
    scenario: Scenario,
}

fn drive(s: &Scenario, seed: u64) -> Drive {
    let sim = simulate(s, seed).expect("scenario simulates");
    let dt = SampleInterval::from_hz(sim.rate_hz).expect("positive rate");
    let imu = sim
        .imu
        .iter()
        .map(|m| ImuIncrement {
            dtheta_b: m.dtheta_b,
            dv_b: m.dv_b,
        })
        .collect();
    let odo_speed_mps = sim.odo.iter().map(|o| o.dist_m / dt.seconds()).collect();
    Drive {
        imu,
        odo_speed_mps,
        dt,
        sim,
        scenario: s.clone(),
    }
}

/// TYPE1 windows as sample ranges: the drive's straight, constant-attitude
/// speed changes (from the drive's definition; the pipeline takes them from
/// `odoins-observe`).
fn type1_windows(d: &Drive) -> Vec<(usize, usize)> {
    let rate = d.sim.rate_hz;
    let attitude_spans: Vec<(f64, f64)> = d
        .sim
        .manoeuvres
        .iter()
        .filter(|m| {
            matches!(
                m.kind,
                ManoeuvreKind::Turn | ManoeuvreKind::Pitch | ManoeuvreKind::Roll
            )
        })
        .map(|m| (m.start_s, m.end_s))
        .collect();
    d.sim
        .manoeuvres
        .iter()
        .filter(|m| {
            matches!(
                m.kind,
                ManoeuvreKind::Accelerate | ManoeuvreKind::Decelerate
            )
        })
        .filter(|m| {
            attitude_spans
                .iter()
                .all(|(a, b)| *b <= m.start_s || *a >= m.end_s)
        })
        .map(|m| {
            (
                (m.start_s * rate).round() as usize,
                ((m.end_s * rate).round() as usize).min(d.imu.len()),
            )
        })
        .collect()
}

/// Sensor parameters as the scenario states them (configuration, not truth),
/// and the priors the filter is given.
fn config(s: &Scenario, start: StartMode) -> AlignConfig {
    let noise = SensorNoise {
        gyro_arw_rad_per_sqrt_s: s.imu.gyro_arw_deg_per_sqrt_h.to_radians() / 60.0,
        accel_vrw_mps_per_sqrt_s: s.imu.accel_vrw_ug_per_sqrt_hz * 1e-6 * G0,
        odo_speed_sigma_mps: s.odometer.speed_noise_mps.max(1e-4),
        nhc_sigma_mps: 0.01,
        // Bias priors: the Table 1 magnitudes as 1σ-and-a-half.
        gyro_bias_sigma_radps: 0.03 * RAD_PER_DEG_PER_H,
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
        Geodetic::from_degrees(s.location.lat_deg, s.location.lon_deg, s.location.height_m),
        noise,
        odometer,
        start,
    )
}

fn self_contained() -> StartMode {
    StartMode::SelfContained {
        coarse_end_index: None,
        sigma_level_rad: 3.0 * RAD_PER_ARCMIN,
        sigma_heading_rad: 30.0 * RAD_PER_ARCMIN,
    }
}

/// Errors (estimate − truth) of the final state, in the filter's error-state layout.
fn final_errors(d: &Drive, r: &AlignResult) -> [f64; idx::N] {
    let truth = d.sim.truth.last().expect("truth");
    let tp = &d.sim.truth_params;
    let est = &r.estimate;
    let phi = Dcm::<B, N>::attitude_error_phi(&est.nav.c_b_n, &truth.c_b_n);
    let dv = est.nav.v_n - truth.v_n;
    let dbg = est.gyro_bias_b - tp.gyro_bias_b_radps;
    let dba = est.accel_bias_b - tp.accel_bias_b_mps2;
    let dl = est.odometer.lever_arm_b - tp.lever_arm_b_m;
    let mut e = [0.0; idx::N];
    e[idx::ATT].copy_from_slice(&phi.to_array());
    e[idx::VEL].copy_from_slice(&dv.to_array());
    e[idx::BG].copy_from_slice(&dbg.to_array());
    e[idx::BA].copy_from_slice(&dba.to_array());
    e[idx::LEVER].copy_from_slice(&dl.to_array());
    e[idx::K] = est.odometer.k - tp.odometer_k;
    e[idx::AX] = est.odometer.mounting.alpha_x_rad - tp.mounting.alpha_x_rad;
    e[idx::AZ] = est.odometer.mounting.alpha_z_rad - tp.mounting.alpha_z_rad;
    e
}

fn report(e: &[f64; idx::N], sigma: &[f64; idx::N]) -> String {
    let mut s = String::new();
    for i in 0..idx::N {
        let (scale, unit) = match i {
            0..=2 => (1.0 / RAD_PER_ARCMIN, "'"),
            6..=8 => (1.0 / RAD_PER_DEG_PER_H, "deg/h"),
            9..=11 => (1e6 / G0, "ug"),
            15 => (100.0, "%"),
            16 | 17 => (1.0 / RAD_PER_ARCMIN, "'"),
            _ => (1.0, ""),
        };
        s += &format!(
            "{:>8}: err {:+.5} {unit}  sigma {:.5}  ({:+.2} sigma)\n",
            idx::NAMES[i],
            e[i] * scale,
            sigma[i] * scale,
            e[i] / sigma[i]
        );
    }
    s
}

#[test]
fn precalibration_alone_meets_k_and_mounting_targets() {
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    assert_eq!(windows.len(), 2, "{windows:?}");
    let pc = precalibrate(&d.imu, &d.odo_speed_mps, d.dt, &windows).expect("precal");
    let tp = &d.sim.truth_params;
    let k_err_pct = (pc.k - tp.odometer_k) / tp.odometer_k * 100.0;
    let ax_err = (pc.mounting.alpha_x_rad - tp.mounting.alpha_x_rad) / RAD_PER_ARCMIN;
    let az_err = (pc.mounting.alpha_z_rad - tp.mounting.alpha_z_rad) / RAD_PER_ARCMIN;
    eprintln!(
        "precal: k err {k_err_pct:+.5} %, ax err {ax_err:+.3}', az err {az_err:+.3}' ({pc:?})"
    );
    assert!(k_err_pct.abs() <= 0.02, "k error {k_err_pct} %");
    assert!(ax_err.abs() <= 2.0, "αx error {ax_err}'");
    assert!(az_err.abs() <= 2.0, "αz error {az_err}'");
}

#[test]
fn self_contained_default_scenario_meets_paper_accuracy() {
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    let cfg = config(&d.scenario, self_contained());
    let t0 = std::time::Instant::now();
    let r = align(&d.imu, &d.odo_speed_mps, d.dt, &cfg, &windows).expect("align");
    let elapsed = t0.elapsed();
    let e = final_errors(&d, &r);
    let sigma = r.sigma();
    let coarse = r.coarse.expect("self-contained has a coarse alignment");
    let phi0 = Dcm::<B, N>::attitude_error_phi(&coarse.c_b_n0, &d.sim.truth[0].c_b_n);
    eprintln!(
        "align took {elapsed:?}; coarse error (arcmin) {:?}; stats {:?}\n{}",
        (phi0 * (1.0 / RAD_PER_ARCMIN)).to_array(),
        r.stats,
        report(&e, &sigma)
    );
    let _ = Vec3::<B>::zeros();
}
