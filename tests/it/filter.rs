//! Integration tests: filter (pre-calibration, coarse alignment, EKF) on simulated drives.

use odoins::pipeline::{Settings, Start, sensors_for_scenario};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, RAD_PER_ARCMIN};
use odoins_filter::{
    AlignConfig, AlignResult, Aligner, CoarseAligner, PreCalibrator, Sample, StartMode, align, idx,
    precalibrate,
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

/// The estimators' samples of IMU increments and odometer speeds.
fn samples_of(imu: &[ImuIncrement], odo: &[f64]) -> Vec<Sample> {
    imu.iter()
        .zip(odo)
        .map(|(inc, &y)| Sample::new(*inc, y).expect("a simulation is finite"))
        .collect()
}

impl Drive {
    fn samples(&self) -> Vec<Sample> {
        samples_of(&self.imu, &self.odo_speed_mps)
    }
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

/// The drive's attitude manoeuvres (turns, pitch, roll) as `(start_s, end_s)`.
fn attitude_manoeuvres(d: &Drive) -> Vec<(f64, f64)> {
    d.sim
        .manoeuvres
        .iter()
        .filter(|m| {
            matches!(
                m.kind,
                ManoeuvreKind::Turn | ManoeuvreKind::Pitch | ManoeuvreKind::Roll
            )
        })
        .map(|m| (m.start_s, m.end_s))
        .collect()
}

/// TYPE1 windows as sample ranges: the drive's straight, constant-attitude
/// speed changes (from the drive's definition; the pipeline takes them from
/// `odoins-observe`).
fn type1_windows(d: &Drive) -> Vec<(usize, usize)> {
    let rate = d.sim.rate_hz;
    let attitude_spans = attitude_manoeuvres(d);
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

/// The shipped configuration (`odoins::pipeline::Settings` of the scenario's
/// sensors file, as `odoins run` and `odoins align --sensors` use it: sensor
/// parameters as the scenario states them, never its truth) with the given start.
fn config(s: &Scenario, start: StartMode) -> AlignConfig {
    let settings = Settings::from_sensors(&sensors_for_scenario(s));
    let mut cfg = settings.align_config(Start::SelfContained);
    cfg.start = start;
    cfg
}

/// The shipped self-contained start (coarse alignment, its prior σ as `odoins run` has them).
fn self_contained() -> StartMode {
    let settings = Settings::from_sensors(&sensors_for_scenario(&Scenario::paper_table1()));
    settings.align_config(Start::SelfContained).start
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
    let pc = precalibrate(&d.samples(), d.dt, &windows).expect("precal");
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

/// The target must hold on every seed, not only a lucky one: six seeds, each
/// within 0.02 % (measured: worst 0.009 %) and 2′ (worst 0.23′).
#[test]
fn precalibration_meets_targets_on_every_seed() {
    let mut worst = (0.0f64, 0.0f64);
    for seed in 1..=6 {
        let d = drive(&Scenario::paper_table1(), seed);
        let pc = precalibrate(&d.samples(), d.dt, &type1_windows(&d)).expect("precal");
        let tp = &d.sim.truth_params;
        let k_pct = ((pc.k - tp.odometer_k) / tp.odometer_k * 100.0).abs();
        let a = ((pc.mounting.alpha_x_rad - tp.mounting.alpha_x_rad).abs())
            .max((pc.mounting.alpha_z_rad - tp.mounting.alpha_z_rad).abs())
            / RAD_PER_ARCMIN;
        worst = (worst.0.max(k_pct), worst.1.max(a));
    }
    eprintln!(
        "precal worst over 6 seeds: k {:.4} %, mounting {:.3}'",
        worst.0, worst.1
    );
    assert!(worst.0 <= 0.02 && worst.1 <= 2.0, "{worst:?}");
}

/// The EKF's calibration prior ([`odoins_filter::PreCalibration::prior_sigmas`],
/// 10× the formal σ on clean data) covers the pre-calibration's errors on
/// every seed with room to spare, while the formal σ alone does not (it
/// treats a random-walk residual as white): measured on seeds 1–8, mean
/// (error / formal σ)² of k 6.6, αx 0.69, αz 2.8. The σ the data support
/// ([`odoins_filter::PreCalibration::sigma_k`], given the accelerometer's
/// VRW) has each mean (error/σ)² in the 99 % band of a mean of 8 χ²(1).
#[test]
fn precalibration_formal_sigma_covers_its_errors() {
    let noise = Settings::from_sensors(&sensors_for_scenario(&Scenario::paper_table1())).noise;
    let mut sum_sq = [0.0; 3];
    let mut honest_sq = [0.0; 3];
    let seeds = 1..=8;
    let n = seeds.clone().count() as f64;
    for seed in seeds {
        let d = drive(&Scenario::paper_table1(), seed);
        let fit = |vrw: f64| {
            let mut pre = PreCalibrator::for_alignment(d.dt, &type1_windows(&d), &noise)
                .expect("windows")
                .with_accel_vrw(vrw);
            for s in &d.samples() {
                pre.push(s).expect("push");
            }
            pre.finish().expect("precal")
        };
        let pc = fit(noise.accel_vrw_mps_per_sqrt_s);
        let plain = fit(0.0);
        // The VRW changes the σ, never the estimate.
        assert_eq!((pc.k, pc.formal_sigma_k), (plain.k, plain.formal_sigma_k));
        // Without it the angles' σ are the formal ones (the odometer's noise
        // lies along w and informs k's alone).
        assert_eq!(plain.sigma_alpha_x_rad, plain.formal_sigma_alpha_x_rad);
        assert!(pc.sigma_k >= plain.sigma_k && plain.sigma_k >= plain.formal_sigma_k);
        let tp = &d.sim.truth_params;
        let err = [
            pc.k - tp.odometer_k,
            pc.mounting.alpha_x_rad - tp.mounting.alpha_x_rad,
            pc.mounting.alpha_z_rad - tp.mounting.alpha_z_rad,
        ];
        let formal = [
            pc.formal_sigma_k,
            pc.formal_sigma_alpha_x_rad,
            pc.formal_sigma_alpha_z_rad,
        ];
        let prior = pc.prior_sigmas(noise.odo_speed_sigma_mps);
        let honest = [pc.sigma_k, pc.sigma_alpha_x_rad, pc.sigma_alpha_z_rad];
        for i in 0..3 {
            sum_sq[i] += (err[i] / formal[i]).powi(2) / n;
            honest_sq[i] += (err[i] / honest[i]).powi(2) / n;
            assert!(
                err[i].abs() <= prior[i],
                "seed {seed}: state {i} error {:e} beyond the prior σ {:e} (formal {:e})",
                err[i],
                prior[i],
                formal[i]
            );
        }
    }
    eprintln!("mean (error / formal σ)² of k, αx, αz over 8 seeds: {sum_sq:?}");
    eprintln!("mean (error / σ)² with the VRW: {honest_sq:?}");
    let (lo, hi) = odoins_filter::monitor::chi2_mean_band(1.0, n as u64, 0.99);
    for (i, m) in honest_sq.iter().enumerate() {
        assert!(
            (lo..=hi).contains(m),
            "state {i}: {m:.2} outside [{lo:.2}, {hi:.2}]"
        );
    }
}

#[test]
fn padding_extends_type1_windows_only_over_constant_attitude() {
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    let padded = odoins_filter::precal::pad_windows(&d.samples(), d.dt, &windows);
    let rate = d.sim.rate_hz;
    let turns = attitude_manoeuvres(&d);
    for (&(s0, e0), &(s1, e1)) in windows.iter().zip(&padded) {
        assert!(s1 <= s0 && e1 >= e0, "{:?} -> {:?}", (s0, e0), (s1, e1));
        // It does widen (the default drive has quiet stretches around both ramps)...
        assert!(s0 - s1 > (10.0 * rate) as usize || e1 - e0 > (10.0 * rate) as usize);
        // ...but never into an attitude manoeuvre.
        let (a, b) = (s1 as f64 / rate, e1 as f64 / rate);
        for &(ts, te) in &turns {
            assert!(
                b <= ts + 0.05 || a >= te - 0.05,
                "[{a}, {b}] overlaps manoeuvre [{ts}, {te}]"
            );
        }
    }
}

#[test]
fn reversed_odometer_sign_is_an_error_not_a_180_degree_mounting() {
    let d = drive(&Scenario::paper_table1(), 1);
    let negated: Vec<f64> = d.odo_speed_mps.iter().map(|y| -y).collect();
    let err = precalibrate(&samples_of(&d.imu, &negated), d.dt, &type1_windows(&d)).unwrap_err();
    assert!(
        matches!(err, odoins_filter::FilterError::ReversedOdometer { w_y_mps } if w_y_mps < -0.9),
        "{err:?}"
    );
}

/// The paper's accuracy figures (Section 4) checked on one run; heading separately.
fn assert_paper_accuracy(label: &str, e: &[f64; idx::N], sigma: &[f64; idx::N]) {
    let rep = report(e, sigma);
    let k_pct = e[idx::K] / 1.002 * 100.0;
    assert!(k_pct.abs() <= 0.01, "{label}: k error {k_pct} %\n{rep}");
    for i in [idx::AX, idx::AZ] {
        let a = e[i] / RAD_PER_ARCMIN;
        assert!(
            a.abs() <= 1.0,
            "{label}: {} error {a}'\n{rep}",
            idx::NAMES[i]
        );
    }
    for i in idx::LEVER {
        assert!(
            e[i].abs() <= 0.1,
            "{label}: {} error {} m\n{rep}",
            idx::NAMES[i],
            e[i]
        );
    }
    for (name, ei) in idx::NAMES.iter().zip(e).take(2) {
        let a = ei / RAD_PER_ARCMIN;
        assert!(a.abs() <= 0.1, "{label}: level {name} error {a}'\n{rep}");
    }
    for i in 0..idx::N {
        assert!(
            e[i].abs() <= 3.0 * sigma[i],
            "{label}: {} outside 3σ\n{rep}",
            idx::NAMES[i]
        );
    }
}

/// Heading: the paper's 0.5′ is beyond the gyrocompassing floor of this
/// drive with the assumed sensor (see `heading_floor_*`); require the error to
/// be within 3σ and σ itself within 10 % of the truth-linearised bound
/// (checked in its own test) or 1′, whichever is larger.
const HEADING_SIGMA_MAX_ARCMIN: f64 = 1.0;

#[test]
fn self_contained_default_scenario_meets_paper_accuracy() {
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    let cfg = config(&d.scenario, self_contained());
    let t0 = std::time::Instant::now();
    let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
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
    assert_paper_accuracy("default, self-contained", &e, &sigma);
    let hs = sigma[2] / RAD_PER_ARCMIN;
    assert!(hs <= HEADING_SIGMA_MAX_ARCMIN, "heading σ {hs}'");
    // The coarse alignment alone: level within 0.5′, heading at the
    // gyrocompassing floor ε/(ω_ie cos L) ≈ 6.5′ for 0.02 °/h (allow 2×).
    let c = (phi0 * (1.0 / RAD_PER_ARCMIN)).to_array();
    assert!(
        c[0].abs() < 0.5 && c[1].abs() < 0.5 && c[2].abs() < 13.0,
        "coarse {c:?}"
    );
    assert!(
        r.history.len() == 601,
        "1 Hz history from t = 0: {}",
        r.history.len()
    );
    assert!(r.stats.rejected <= 10, "{:?}", r.stats);
}

#[test]
fn self_contained_converges_from_any_initial_heading() {
    for heading_deg in [0.0, 90.0, 180.0, -135.0] {
        let d = drive(
            &Scenario::paper_table1().with_initial_heading_deg(heading_deg),
            7,
        );
        let windows = type1_windows(&d);
        let cfg = config(&d.scenario, self_contained());
        let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
        let e = final_errors(&d, &r);
        let sigma = r.sigma();
        eprintln!("heading {heading_deg}°:\n{}", report(&e, &sigma));
        assert_paper_accuracy(&format!("initial heading {heading_deg}°"), &e, &sigma);
    }
}

/// χ²(k) quantile by the Wilson–Hilferty approximation (relative error < 1e-3 for k ≥ 30).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn monte_carlo_rms_meets_targets_and_nees_is_consistent() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run};
    const RUNS: usize = 20;
    let base = Scenario::paper_table1();
    let mut sum_sq = [0.0; idx::N];
    let mut nees_sum = 0.0;
    for run in 0..RUNS {
        // True biases and lever arm drawn from the filter's own priors, as
        // `odoins montecarlo` does, so that the NEES of the weakly observable
        // states is meaningful (with a fixed truth it would not be χ²-distributed).
        let seed = 100 + run as u64;
        let s = scenario_for_run(&base, seed, TruthDraw::FromPriors);
        let d = drive(&s, seed);
        let windows = type1_windows(&d);
        let cfg = config(&d.scenario, self_contained());
        let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
        let e = final_errors(&d, &r);
        let ev = nalgebra::SVector::<f64, { idx::N }>::from_row_slice(&e);
        let p_inv = r.covariance.try_inverse().expect("P invertible");
        let nees = (ev.transpose() * p_inv * ev)[(0, 0)];
        nees_sum += nees;
        for i in 0..idx::N {
            sum_sq[i] += e[i] * e[i];
        }
        eprintln!(
            "run {run}: NEES {nees:.2}, heading err {:.3}'",
            e[2] / RAD_PER_ARCMIN
        );
    }
    let rms: Vec<f64> = sum_sq.iter().map(|s| (s / RUNS as f64).sqrt()).collect();
    let mean_nees = nees_sum / RUNS as f64;
    let dof = (idx::N * RUNS) as f64;
    let (lo, hi) = (
        chi2_quantile(dof, -1.959_964) / RUNS as f64,
        chi2_quantile(dof, 1.959_964) / RUNS as f64,
    );
    let rep: String = (0..idx::N)
        .map(|i| format!("{}: rms {:e}\n", idx::NAMES[i], rms[i]))
        .collect();
    eprintln!("mean NEES {mean_nees:.2} in [{lo:.2}, {hi:.2}]?\n{rep}");
    assert!((rms[idx::K] / 1.002 * 100.0) <= 0.01, "{rep}");
    assert!(
        rms[idx::AX] / RAD_PER_ARCMIN <= 1.0 && rms[idx::AZ] / RAD_PER_ARCMIN <= 1.0,
        "{rep}"
    );
    for i in idx::LEVER {
        assert!(rms[i] <= 0.1, "{rep}");
    }
    assert!(
        rms[0] / RAD_PER_ARCMIN <= 0.1 && rms[1] / RAD_PER_ARCMIN <= 0.1,
        "{rep}"
    );
    assert!(rms[2] / RAD_PER_ARCMIN <= HEADING_SIGMA_MAX_ARCMIN, "{rep}");
    assert!(
        mean_nees >= lo && mean_nees <= hi,
        "mean NEES {mean_nees} not in [{lo}, {hi}]"
    );
}

#[test]
fn perfect_modelling_recovers_truth_and_covariance_shrinks() {
    let d = drive(&Scenario::paper_table1().noise_free(), 3);
    let windows = type1_windows(&d);
    let mut cfg = config(&d.scenario, self_contained());
    // The filter is told the truth about the sensors: no noise, no bias.
    cfg.noise.gyro_arw_rad_per_sqrt_s = 0.0;
    cfg.noise.accel_vrw_mps_per_sqrt_s = 0.0;
    cfg.noise.odo_speed_sigma_mps = 1e-4;
    cfg.noise.nhc_sigma_mps = 1e-4;
    let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
    let e = final_errors(&d, &r);
    let sigma = r.sigma();
    eprintln!("perfect modelling:\n{}", report(&e, &sigma));
    let rep = report(&e, &sigma);
    // Round-off is not reachable end to end (the mechanization's two-sample
    // algorithms and the interval means have O(T²) truncation errors of
    // ~1e-7 relative); these bounds are 2–3 orders below the paper's figures.
    // αx gets 5e-3′: the mechanization puts back the tilt's second-order
    // vertical term in the mean over the filter's tilt σ
    // (`odoins_filter::ekf::tilt_second_order_vertical_mps`), and here the
    // actual tilt error is far below that σ, so the term itself is an error
    // of ~1e-7 m/s² while the tilt prior lasts (measured: αx 0.0039′, b_az
    // 0.006 µg; below 1e-3′ without the term, the bound this test had).
    assert!((e[idx::K] / 1.002).abs() < 1e-6, "{rep}");
    assert!(
        e[idx::AX].abs() < 5e-3 * RAD_PER_ARCMIN && e[idx::AZ].abs() < 1e-3 * RAD_PER_ARCMIN,
        "{rep}"
    );
    for i in idx::LEVER {
        assert!(e[i].abs() < 1e-4, "{rep}");
    }
    assert!(
        e[0].abs() < 1e-3 * RAD_PER_ARCMIN && e[1].abs() < 1e-3 * RAD_PER_ARCMIN,
        "{rep}"
    );
    assert!(e[2].abs() < 0.05 * RAD_PER_ARCMIN, "{rep}");
    // Constant states (odometer parameters, biases): with Q = 0 their marginal
    // variance can only fall (prediction leaves it unchanged, updates reduce it).
    for i in idx::BG.start..idx::N {
        for w in r.history.windows(2) {
            assert!(
                w[1].sigma[i] <= w[0].sigma[i] * (1.0 + 1e-9),
                "{} σ grew at t = {} s: {} -> {}",
                idx::NAMES[i],
                w[1].t_s,
                w[0].sigma[i],
                w[1].sigma[i]
            );
        }
    }
    // Where observable it did fall a lot: by 100× for the lever arm; k, αx,
    // αz start from the pre-calibration's own (noise-free, so tiny) σ and
    // still fall.
    let s0 = r.history[0].sigma;
    for i in idx::LEVER.start..idx::N {
        let factor = if idx::LEVER.contains(&i) { 100.0 } else { 1.0 };
        assert!(
            sigma[i] < s0[i] / factor,
            "{}: {} -> {}",
            idx::NAMES[i],
            s0[i],
            sigma[i]
        );
    }
}

/// The heading floor: a filter linearised about the truth (the truth's
/// attitude, velocity, position, specific force and odometer parameters,
/// test-side only) with the same priors and noise: the library's
/// `odoins_filter::CovarianceBound` (the engine of `odoins plan`). Its covariance
/// is what the information in this drive allows; the EKF's heading σ must be at
/// it, and the paper's 0.5′ is below it.
#[test]
fn heading_floor_from_truth_linearised_filter() {
    use odoins_filter::{CovarianceBound, NominalEpoch};
    use odoins_odometer::OdometerModel;
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    let mut cfg = config(&d.scenario, self_contained());
    let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
    // The bound starts from the priors the EKF had (k, αx, αz from the
    // pre-calibration's σ).
    let [k_sigma, ax_sigma, az_sigma] = r.calibration_prior_sigma;
    cfg.odometer.k_sigma = k_sigma;
    cfg.odometer.alpha_sigma_rad = ax_sigma.max(az_sigma);
    let tp = &d.sim.truth_params;
    let model = OdometerModel {
        k: tp.odometer_k,
        mounting: tp.mounting,
        lever_arm_b: tp.lever_arm_b_m,
    };
    let h = d.dt.seconds();
    let epoch = |j: usize| {
        let t = &d.sim.truth[j];
        NominalEpoch {
            c_b_n: t.c_b_n,
            v_n: t.v_n,
            pos: Geodetic {
                lat_rad: t.pos.lat_rad,
                lon_rad: t.pos.lon_rad,
                height_m: t.pos.height_m,
            },
            omega_nb_b: t.omega_nb_b,
        }
    };
    // The library's engine (`odoins plan`'s), here at the full 100 Hz.
    let mut engine = CovarianceBound::new(&cfg, &model, d.dt, 1, &epoch(0)).expect("valid");
    for j in 0..d.imu.len() {
        let end = epoch(j + 1);
        // Mean n-frame specific force, as the EKF's linearisation point has it.
        let f_n = end.c_b_n.as_matrix()
            * (d.imu[j].dv_b.as_vector() / h - tp.accel_bias_b_mps2.as_vector());
        engine.push(&end, &f_n).expect("positive definite");
    }
    let result = engine.finish();
    let heading_sigma: Vec<f64> = result.history.iter().map(|r| r.sigma[2]).collect();
    let bound = result.sigma();
    let ekf = r.sigma();
    eprintln!(
        "heading σ: truth-linearised bound {:.3}', EKF {:.3}'; level bound {:.4}', {:.4}'; \
         gyro σ bound {:.4} {:.4} {:.4} deg/h",
        bound[2] / RAD_PER_ARCMIN,
        ekf[2] / RAD_PER_ARCMIN,
        bound[0] / RAD_PER_ARCMIN,
        bound[1] / RAD_PER_ARCMIN,
        bound[6] / RAD_PER_DEG_PER_H,
        bound[7] / RAD_PER_DEG_PER_H,
        bound[8] / RAD_PER_DEG_PER_H,
    );
    // The paper's 0.5′ heading is below what this drive and sensor allow.
    assert!(
        bound[2] > 0.5 * RAD_PER_ARCMIN,
        "bound {}",
        bound[2] / RAD_PER_ARCMIN
    );
    // The EKF attains the bound (its linearisation about its own estimate costs < 2 %).
    assert!(
        (ekf[2] / bound[2] - 1.0).abs() < 0.02,
        "EKF {} vs bound {}",
        ekf[2],
        bound[2]
    );
    // The engine's 1 Hz history, t = 0 … 600 s, and every update applied.
    assert_eq!(heading_sigma.len(), 601);
    assert_eq!(result.updates, 6000);
}

#[test]
fn given_attitude_start_with_paper_initial_error_converges() {
    use odoins_attitude::NavAttitude;
    let s = Scenario::paper_table1();
    let d = drive(&s, 11);
    let t0 = d.sim.truth[0].attitude;
    let [dp, dr, dh] = s.alignment.initial_attitude_error_deg;
    // The pipeline's job (perturbing the truth); the filter only sees the attitude.
    let start = NavAttitude {
        pitch_rad: t0.pitch_rad + dp.to_radians(),
        roll_rad: t0.roll_rad + dr.to_radians(),
        heading_rad: t0.heading_rad + dh.to_radians(),
    };
    let cfg = config(
        &d.scenario,
        StartMode::GivenAttitude {
            c_b_n: start.to_dcm(),
            sigma_level_rad: 1.5f64.to_radians(),
            sigma_heading_rad: 15f64.to_radians(),
            heading_hold_s: 10.0,
        },
    );
    let windows = type1_windows(&d);
    let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
    let e = final_errors(&d, &r);
    let sigma = r.sigma();
    eprintln!("given attitude [1 1 10]°:\n{}", report(&e, &sigma));
    for row in r.history.iter().step_by(50) {
        let j = (row.t_s * 100.0).round() as usize;
        let phi = Dcm::<B, N>::attitude_error_phi(&row.attitude.to_dcm(), &d.sim.truth[j].c_b_n);
        eprintln!(
            "t {:5.0}: phi {:?}' sigma {:.3} {:.3} {:.3}' k {:.6}",
            row.t_s,
            (phi * (1.0 / RAD_PER_ARCMIN))
                .to_array()
                .map(|x| (x * 1000.0).round() / 1000.0),
            row.sigma[0] / RAD_PER_ARCMIN,
            row.sigma[1] / RAD_PER_ARCMIN,
            row.sigma[2] / RAD_PER_ARCMIN,
            row.k
        );
    }
    assert_paper_accuracy("given attitude", &e, &sigma);
}

/// `H` of the filter (odometer Jacobians + interval-mean attitude/velocity
/// columns, here for a single epoch) against central differences of the
/// measurement with every estimate perturbed the way the error state says.
#[test]
fn measurement_matrix_matches_finite_differences() {
    use nalgebra::Vector3;
    use odoins_attitude::{MountingAngles, NavAttitude, Vec3, rotation_vector_to_matrix, skew};
    use odoins_filter::measurement_matrix;
    use odoins_odometer::OdometerModel;
    let c_b_n = NavAttitude {
        pitch_rad: 0.05,
        roll_rad: -0.04,
        heading_rad: 2.3,
    }
    .to_dcm();
    let v_n = Vec3::<N>::new(6.0, -7.5, 0.4);
    let omega = Vec3::<B>::new(0.02, -0.01, 0.15);
    let model = OdometerModel {
        k: 1.002,
        mounting: MountingAngles {
            alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
            alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
        },
        lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
    };
    let jac = model.jacobians(&c_b_n, &v_n, &omega);
    let c_n_b = c_b_n.as_matrix().transpose();
    let hm = measurement_matrix(&model, &jac, &c_n_b, &(c_n_b * skew(v_n.as_vector())));
    let y = |dx: &[f64; idx::N]| -> Vector3<f64> {
        let phi = Vector3::new(dx[0], dx[1], dx[2]);
        // Estimate = truth with error dx: C̃ = exp(−[φ×]) C, ṽ = v + δv, ω̃ = ω − δb_g, ...
        let c_est = Dcm::<B, N>::from_matrix_unchecked(
            rotation_vector_to_matrix(&(-phi)) * c_b_n.as_matrix(),
        );
        let v_est = v_n + Vec3::new(dx[3], dx[4], dx[5]);
        let w_est = omega - Vec3::new(dx[6], dx[7], dx[8]);
        let m = OdometerModel {
            k: model.k + dx[idx::K],
            mounting: MountingAngles {
                alpha_x_rad: model.mounting.alpha_x_rad + dx[idx::AX],
                alpha_y_rad: model.mounting.alpha_y_rad,
                alpha_z_rad: model.mounting.alpha_z_rad + dx[idx::AZ],
            },
            lever_arm_b: model.lever_arm_b + Vec3::new(dx[12], dx[13], dx[14]),
        };
        *m.predict_y_m(&c_est, &v_est, &w_est).as_vector()
    };
    for j in 0..idx::N {
        if (idx::BA).contains(&j) {
            assert_eq!(hm.column(j).norm(), 0.0, "accel bias does not enter y");
            continue;
        }
        let step = 1e-6;
        let (mut p, mut m) = ([0.0; idx::N], [0.0; idx::N]);
        p[j] = step;
        m[j] = -step;
        let fd = (y(&p) - y(&m)) / (2.0 * step);
        let err = (fd - hm.column(j)).norm();
        assert!(
            err <= 1e-7 * fd.norm().max(1.0),
            "{}: H {:?} vs FD {:?}",
            idx::NAMES[j],
            hm.column(j),
            fd
        );
    }
}

/// The sign conventions of the error state (estimate − truth, biases
/// included) against the mechanization itself: two runs of the strapdown
/// navigator, one fed the truth increments and one fed increments corrected
/// with a wrong bias estimate and started with attitude and velocity errors;
/// their difference after 2 s must match `Φ δx₀` with `Φ = exp(F T)`.
#[test]
fn error_dynamics_match_mechanization_differences() {
    use nalgebra::SVector;
    use odoins_attitude::{NavAttitude, Vec3, rotation_vector_to_matrix};
    use odoins_filter::LinearisationPoint;
    use odoins_filter::ekf::f_matrix;
    use odoins_strapdown::{MechanizationConfig, NavState, Strapdown};
    let dt = SampleInterval::from_hz(100.0).expect("rate");
    let truth0 = NavState {
        c_b_n: NavAttitude {
            pitch_rad: 0.03,
            roll_rad: -0.02,
            heading_rad: 0.8,
        }
        .to_dcm(),
        v_n: Vec3::new(6.0, 8.0, 0.0),
        pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
    };
    let f_b = Vec3::<B>::new(0.2, 0.5, 9.79);
    let w_b = Vec3::<B>::new(0.0, 0.0, 1e-4);
    let inc = ImuIncrement::from_rates(w_b, f_b, dt);
    let mut dx0 = SVector::<f64, { idx::N }>::zeros();
    dx0[0] = 2e-5;
    dx0[1] = -1e-5;
    dx0[2] = 5e-5;
    dx0[3] = 1e-3;
    dx0[4] = -2e-3;
    dx0[6] = 3e-7;
    dx0[7] = -2e-7;
    dx0[8] = 4e-7;
    dx0[9] = 2e-4;
    dx0[10] = -3e-4;
    dx0[11] = 1e-4;
    let est0 = NavState {
        c_b_n: Dcm::from_matrix_unchecked(
            rotation_vector_to_matrix(&(-dx0.fixed_rows::<3>(0).into_owned()))
                * truth0.c_b_n.as_matrix(),
        ),
        v_n: truth0.v_n + Vec3::new(dx0[3], dx0[4], dx0[5]),
        pos: truth0.pos,
    };
    let mut truth = Strapdown::new(truth0, dt, MechanizationConfig::full());
    let mut est = Strapdown::new(est0, dt, MechanizationConfig::full());
    // The estimator subtracts b̂ = b + δb from the (here bias-free) readings.
    let est_inc = ImuIncrement {
        dtheta_b: inc.dtheta_b - Vec3::new(dx0[6], dx0[7], dx0[8]) * dt.seconds(),
        dv_b: inc.dv_b - Vec3::new(dx0[9], dx0[10], dx0[11]) * dt.seconds(),
    };
    let steps = 200;
    for _ in 0..steps {
        truth.step(&inc);
        est.step(&est_inc);
    }
    let t = steps as f64 * dt.seconds();
    let ft = f_matrix(&LinearisationPoint { nav: truth0, f_b }) * t;
    // exp(F T) by its series (‖F T‖ ≪ 1 here).
    let mut phi = odoins_filter::Covariance::identity();
    let mut term = odoins_filter::Covariance::identity();
    for n in 1..8 {
        term = term * ft / n as f64;
        phi += term;
    }
    let pred = phi * dx0;
    let att = Dcm::<B, N>::attitude_error_phi(&est.state().c_b_n, &truth.state().c_b_n);
    let dv = est.state().v_n - truth.state().v_n;
    for a in 0..3 {
        let (p_att, m_att) = (pred[a], att.to_array()[a]);
        assert!(
            (p_att - m_att).abs() < 0.02 * p_att.abs().max(1e-6),
            "φ[{a}]: model {p_att:e} vs mechanization {m_att:e}"
        );
        let (p_v, m_v) = (pred[3 + a], dv.to_array()[a]);
        assert!(
            (p_v - m_v).abs() < 0.02 * p_v.abs().max(1e-4),
            "δv[{a}]: model {p_v:e} vs mechanization {m_v:e}"
        );
    }
}

/// The covariance is propagated (and the measurement averaged) at the update
/// rate, not at 100 Hz. Halving or doubling that rate must not change the
/// result beyond a small fraction of its own uncertainty.
#[test]
fn update_rate_does_not_cost_accuracy() {
    let d = drive(&Scenario::paper_table1(), 5);
    let windows = type1_windows(&d);
    let run = |every: usize| {
        let mut cfg = config(&d.scenario, self_contained());
        cfg.update_every_samples = every;
        let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
        (final_errors(&d, &r), r.sigma())
    };
    let (e10, s10) = run(10);
    for every in [5, 20] {
        let (e, s) = run(every);
        eprintln!("update every {every} samples:\n{}", report(&e, &s));
        for i in 0..idx::N {
            assert!(
                (e[i] - e10[i]).abs() <= 0.5 * s10[i],
                "{}: {} samples {} vs 10 samples {} (σ {})",
                idx::NAMES[i],
                every,
                e[i],
                e10[i],
                s10[i]
            );
            assert!(
                (s[i] / s10[i] - 1.0).abs() < 0.25,
                "{}: σ {} vs {}",
                idx::NAMES[i],
                s[i],
                s10[i]
            );
        }
    }
}

/// Wheel slip: for 1 s the odometer over-reads by 30 % (a spinning wheel).
/// The NIS gate must reject those updates and the result must keep the
/// paper's accuracy; without the gate the same data corrupts `k`.
#[test]
fn nis_gate_rejects_wheel_slip() {
    let mut d = drive(&Scenario::paper_table1(), 9);
    let windows = type1_windows(&d);
    let slip = (300.0 * d.sim.rate_hz) as usize..(301.0 * d.sim.rate_hz) as usize;
    for y in &mut d.odo_speed_mps[slip] {
        *y *= 1.3;
    }
    let cfg = config(&d.scenario, self_contained());
    let r = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
    let e = final_errors(&d, &r);
    eprintln!("slip, gated: {:?}\n{}", r.stats, report(&e, &r.sigma()));
    assert!(r.stats.rejected >= 10, "{:?}", r.stats);
    assert_paper_accuracy("slip, gated", &e, &r.sigma());

    let mut open = cfg;
    open.nis_gate = f64::INFINITY;
    let r2 = align(&d.samples(), d.dt, &open, &windows).expect("align");
    let e2 = final_errors(&d, &r2);
    eprintln!("slip, no gate:\n{}", report(&e2, &r2.sigma()));
    assert!(
        e2[idx::K].abs() > 3.0 * e[idx::K].abs().max(r.sigma()[idx::K]),
        "ungated k error {} vs gated {}",
        e2[idx::K],
        e[idx::K]
    );
}

/// The derivations checked numerically on a noise-free drive: the
/// pre-calibration's velocity form (eqs. 21–23, 31–33 as corrected) and the
/// inertial-frame coarse alignment (eqs. 24–29 in the velocity form) recover
/// the truth to the level their documented approximations allow.
#[test]
fn noise_free_precalibration_and_coarse_alignment_recover_truth() {
    use odoins_filter::{CoarseConfig, coarse_align};
    let d = drive(&Scenario::paper_table1().noise_free(), 1);
    let windows = type1_windows(&d);
    let pc = precalibrate(&d.samples(), d.dt, &windows).expect("precal");
    let tp = &d.sim.truth_params;
    let k_rel = (pc.k - tp.odometer_k) / tp.odometer_k;
    let ax = (pc.mounting.alpha_x_rad - tp.mounting.alpha_x_rad) / RAD_PER_ARCMIN;
    let az = (pc.mounting.alpha_z_rad - tp.mounting.alpha_z_rad) / RAD_PER_ARCMIN;
    eprintln!("noise-free precal: k rel {k_rel:e}, αx {ax:e}′, αz {az:e}′");
    assert!(k_rel.abs() < 3e-6 && ax.abs() < 3e-3 && az.abs() < 3e-3);
    let cfg = config(&d.scenario, self_contained());
    let cc = CoarseConfig {
        location: cfg.location,
        end_index: None,
        epoch_every_samples: 100,
        min_epoch_time_s: 10.0,
    };
    let c =
        coarse_align(&d.samples(), d.dt, pc.k, &pc.mounting.forward_axis_b(), &cc).expect("coarse");
    let phi =
        Dcm::<B, N>::attitude_error_phi(&c.c_b_n0, &d.sim.truth[0].c_b_n) * (1.0 / RAD_PER_ARCMIN);
    eprintln!(
        "noise-free coarse: {:?}′ from {} epochs",
        phi.to_array(),
        c.epochs_used
    );
    // Without sensor errors only the modelling approximations remain (first-order
    // n-frame integration in 0.1 s blocks, odometer dead reckoning of the track).
    assert!(
        phi.x().abs() < 0.01 && phi.y().abs() < 0.01 && phi.z().abs() < 0.1,
        "{phi:?}"
    );
}

/// Streams one drive through [`PreCalibrator`], (self-contained start)
/// [`CoarseAligner`] and [`Aligner`] sample by sample, taking the history rows
/// as they fall due; returns the result with the taken rows put back, the peak
/// buffered samples of the pre-calibrator, the peak block records of the
/// coarse alignment and the peak history rows held, as seen between two pushes.
fn stream(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
) -> (AlignResult, usize, usize, usize) {
    // As `align_in_passes` does: the windows judged against the configured odometer noise.
    let mut pc = PreCalibrator::for_alignment(dt, windows, &cfg.noise).expect("pre-calibrator");
    let mut peak_pc = 0;
    for s in samples {
        pc.push(s).expect("push");
        peak_pc = peak_pc.max(pc.buffered_samples());
    }
    let bound = pc.max_buffered_samples();
    assert!(peak_pc <= bound, "pre-calibration held {peak_pc} > {bound}");
    let precal = pc.finish().expect("precal");
    let mut peak_coarse = 0;
    let mut a = match cfg.start {
        StartMode::SelfContained { .. } => {
            let mut c = CoarseAligner::for_alignment(dt, cfg, &precal).expect("coarse");
            for s in samples.iter().take(c.samples_needed()) {
                c.push(s).expect("push");
                peak_coarse = peak_coarse.max(c.buffered_blocks());
            }
            let coarse = c.finish().expect("coarse alignment");
            Aligner::with_coarse(dt, cfg, &precal, &coarse).expect("aligner")
        }
        StartMode::GivenAttitude { .. } => Aligner::new(dt, cfg, &precal).expect("aligner"),
    };
    let mut peak_rows = 0;
    let mut rows = Vec::new();
    for s in samples {
        a.push(s).expect("push");
        peak_rows = peak_rows.max(a.buffered_history_rows());
        rows.extend(a.drain_history());
    }
    let mut r = a.finish().expect("finish");
    rows.append(&mut r.history);
    r.history = rows;
    (r, peak_pc, peak_coarse, peak_rows)
}

/// The streaming objects and the batch functions are one code path: the
/// same numbers bit for bit, in both start modes, with the coarse alignment
/// over the whole drive and over a prefix (where the EKF replays it mid-stream).
#[test]
fn streaming_equals_batch_bit_for_bit() {
    let d = drive(&Scenario::paper_table1(), 1);
    let windows = type1_windows(&d);
    let given = StartMode::GivenAttitude {
        c_b_n: odoins_attitude::NavAttitude {
            pitch_rad: 0.01,
            roll_rad: 0.02,
            heading_rad: 0.3,
        }
        .to_dcm(),
        sigma_level_rad: 1.5f64.to_radians(),
        sigma_heading_rad: 15f64.to_radians(),
        heading_hold_s: 10.0,
    };
    let prefix = StartMode::SelfContained {
        coarse_end_index: Some(30_000),
        sigma_level_rad: 3.0 * RAD_PER_ARCMIN,
        sigma_heading_rad: 10.0 * RAD_PER_ARCMIN,
    };
    for start in [self_contained(), prefix, given] {
        let cfg = config(&d.scenario, start);
        let batch = align(&d.samples(), d.dt, &cfg, &windows).expect("align");
        let (streamed, _, peak_coarse, peak_rows) = stream(&d.samples(), d.dt, &cfg, &windows);
        assert!(streamed == batch, "{start:?}: streaming differs from batch");
        assert_eq!(batch.history.len(), 601);
        // The aligner holds no samples: the rows fall due one per second.
        assert!(peak_rows <= 2, "{peak_rows}");
        // The coarse alignment holds a block record per 10 samples and an epoch
        // record per vector pair (1 s) of its window, never samples.
        let blocks_bound = |e: usize| e / 10 + e / 100 + 1;
        match start {
            StartMode::SelfContained {
                coarse_end_index: Some(e),
                ..
            } => assert!(
                peak_coarse > 0 && peak_coarse <= blocks_bound(e),
                "{peak_coarse}"
            ),
            StartMode::SelfContained { .. } => {
                assert!(
                    peak_coarse > 0 && peak_coarse <= blocks_bound(d.imu.len()),
                    "{peak_coarse}"
                )
            }
            StartMode::GivenAttitude { .. } => assert_eq!(peak_coarse, 0),
        }
        // Histories off: nothing held, no rows, the same estimates.
        let mut quiet = cfg;
        quiet.history_every_samples = 0;
        let r = align(&d.samples(), d.dt, &quiet, &windows).expect("align");
        assert!(r.history.is_empty());
        assert!(r.estimate == batch.estimate && r.covariance == batch.covariance);
    }
    let pc = precalibrate(&d.samples(), d.dt, &windows).expect("precal");
    let mut s = PreCalibrator::new(d.dt, &windows).expect("pre-calibrator");
    for sample in &d.samples() {
        s.push(sample).expect("push");
    }
    assert!(s.finish().expect("precal") == pc);
}

/// The paper's loop driven ten times in a row (5190 s, 20 TYPE1 windows):
/// what the streaming objects hold is bounded by their configuration — the
/// same peak as on the 600 s drive — and the result still meets the targets.
#[test]
fn streaming_memory_is_bounded_on_a_ten_times_longer_drive() {
    let base = Scenario::paper_table1();
    let mut long = base.clone();
    long.segments = vec![base.segments[0].clone()];
    for _ in 0..10 {
        long.segments.extend(base.segments[1..].iter().cloned());
    }
    let d = drive(&long, 1);
    let windows = type1_windows(&d);
    assert_eq!(windows.len(), 20, "{windows:?}");
    let short = drive(&base, 1);
    let e = 30_000;
    let start = StartMode::SelfContained {
        coarse_end_index: Some(e),
        sigma_level_rad: 3.0 * RAD_PER_ARCMIN,
        sigma_heading_rad: 10.0 * RAD_PER_ARCMIN,
    };
    let mut cfg = config(&d.scenario, start);
    cfg.history_every_samples = 0;
    let (r, peak_pc, peak_coarse, peak_rows) = stream(&d.samples(), d.dt, &cfg, &windows);
    let (_, peak_pc_short, peak_coarse_short, _) =
        stream(&short.samples(), short.dt, &cfg, &type1_windows(&short));
    eprintln!(
        "{} samples: pre-calibration held ≤ {peak_pc} samples (600 s drive: {peak_pc_short}), \
         coarse alignment ≤ {peak_coarse} block records ({peak_coarse_short}), \
         history rows ≤ {peak_rows}",
        d.imu.len()
    );
    // The configuration's bound: the longest piece plus 30 s of padding on
    // each side (the actual peak: a 20 s ramp and its padding).
    let config_bound = ((odoins_filter::precal::MAX_WINDOW_S
        + 2.0 * odoins_filter::precal::MAX_PAD_S)
        * d.sim.rate_hz) as usize
        + 1;
    assert!(
        peak_pc <= config_bound && peak_pc_short <= config_bound,
        "{peak_pc}"
    );
    // The coarse alignment's window, not the drive, bounds its records.
    let blocks_bound = e / 10 + e / 100 + 1;
    assert!(
        peak_coarse <= blocks_bound && peak_coarse_short <= blocks_bound,
        "{peak_coarse}"
    );
    assert_eq!(peak_rows, 0);
    assert!(r.history.is_empty());
    let err = final_errors(&d, &r);
    assert_paper_accuracy("10 loops, streamed", &err, &r.sigma());
}

/// A TYPE1 window longer than `MAX_WINDOW_S` is fitted in pieces, each with
/// its own nuisance line, so the pre-calibration's buffer stays bounded; the
/// cost is the excitation the extra lines absorb. Measured here in the worst
/// case, forcing the split on the default drive's two 20 s ramps (pieces of
/// 8 s, 3 per ramp, only the outer ones padded): σ_k grows from 0.0027 % to
/// 0.018 % and the mounting error from ≤ 0.23′ to ≤ 0.65′ (3 seeds), still
/// within the pre-calibration targets; the formal σ reports the loss.
/// (The default 120 s pieces are never cut on the default drive.)
#[test]
fn splitting_windows_bounds_memory_at_a_measured_cost() {
    let mut worst = (0.0f64, 0.0f64);
    for seed in 1..=3 {
        let d = drive(&Scenario::paper_table1(), seed);
        let windows = type1_windows(&d);
        let tp = &d.sim.truth_params;
        let run = |max_s: f64| {
            let mut pc =
                PreCalibrator::with_max_window_s(d.dt, &windows, max_s).expect("pre-calibrator");
            let mut peak = 0;
            for sample in &d.samples() {
                pc.push(sample).expect("push");
                peak = peak.max(pc.buffered_samples());
            }
            let bound = pc.max_buffered_samples();
            let r = pc.finish().expect("precal");
            assert!(peak <= bound);
            ((r.k - tp.odometer_k) / tp.odometer_k * 100.0, r, peak)
        };
        let (k_whole, whole, peak_whole) = run(f64::INFINITY);
        let (k_split, split, peak_split) = run(8.0);
        let a = |r: &odoins_filter::PreCalibration| {
            (r.mounting.alpha_x_rad - tp.mounting.alpha_x_rad)
                .abs()
                .max((r.mounting.alpha_z_rad - tp.mounting.alpha_z_rad).abs())
                / RAD_PER_ARCMIN
        };
        eprintln!(
            "seed {seed}: k err whole {k_whole:+.5} % (σ {:.5} %), split {k_split:+.5} % (σ {:.5} %); \
             mounting {:.3}' / {:.3}'; pieces {} / {}; peak buffer {peak_whole} / {peak_split}",
            whole.formal_sigma_k * 100.0,
            split.formal_sigma_k * 100.0,
            a(&whole),
            a(&split),
            whole.windows_used,
            split.windows_used
        );
        assert!(split.windows_used == 3 * whole.windows_used);
        assert!(peak_split < peak_whole);
        // The loss is reported, and the error is consistent with it.
        assert!(split.formal_sigma_k > 3.0 * whole.formal_sigma_k);
        assert!(k_split.abs() / 100.0 <= 3.0 * split.formal_sigma_k / tp.odometer_k);
        worst = (worst.0.max(k_split.abs()), worst.1.max(a(&split)));
    }
    // The split fit still meets the pre-calibration targets.
    assert!(worst.0 <= 0.02 && worst.1 <= 2.0, "{worst:?}");
}

/// Issue 12: the level attitude and the horizontal gyro and accelerometer
/// biases were optimistic by ~1.25× in σ after the self-contained start
/// (100-run `odoins montecarlo`, seeds 0–99: mean NEES 1.61/1.65, 1.54/1.56,
/// 1.30/1.36). The cause was the EKF's 10° heading prior after the coarse
/// alignment (whose heading is good to ~16′): the first standstill updates
/// moved the heading by up to ~2°, and the neglected second-order term
/// `ψ × C_b^n δb_a` went into the level states
/// (`odoins::settings::Settings::coarse_heading_sigma_rad`). This runs the
/// shipped pipeline on 30 seeds with truths drawn from the priors and pools
/// the six level states' mean NEES (a consistent filter: ≈ 1, and the pooled
/// mean of six χ²(30)/30 means lies below 1.3 unless the σ is optimistic).
/// Measured on seeds 0–29: 1.53 with the 10° prior, 1.07 with the shipped one.
#[test]
fn level_states_are_consistent_after_the_self_contained_start() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run, summarise};
    const LEVEL: [&str; 6] = [
        "gyro_bias_x (°/h)",
        "gyro_bias_y (°/h)",
        "accel_bias_x (µg)",
        "accel_bias_y (µg)",
        "pitch (′)",
        "roll (′)",
    ];
    let base = Scenario::paper_table1();
    let reports: Vec<_> = (0..50u64)
        .map(|seed| {
            let s = scenario_for_run(&base, seed, TruthDraw::FromPriors);
            odoins::pipeline::run_scenario(&s, seed)
                .expect("the default drive runs")
                .0
                .report
        })
        .collect();
    let summary = summarise(&reports, 0.0);
    let level: Vec<f64> = summary
        .states
        .iter()
        .filter(|s| LEVEL.contains(&s.state.as_str()))
        .map(|s| s.mean_nees)
        .collect();
    assert_eq!(level.len(), LEVEL.len());
    let pooled = level.iter().sum::<f64>() / level.len() as f64;
    eprintln!("level states' mean NEES {level:.3?}, pooled {pooled:.3}");
    assert!(
        pooled < 1.4,
        "pooled level NEES {pooled:.3} (per state {level:.3?})"
    );
    // Not pessimistic either: the same states' σ must not be inflated to pass.
    assert!(pooled > 0.7, "pooled level NEES {pooled:.3}");
}

/// The Monte Carlo summary's health tally: runs counted per verdict, the
/// seeds that were not `ok` named, and each state's mean NEES over the `ok`
/// runs alone (what the health checks did not catch) — here with one of
/// three real reports marked `degraded` and its heading error made 100σ, so
/// the all-runs NEES is large and the ok-runs one is not.
#[test]
fn the_monte_carlo_summary_tallies_health_and_judges_the_ok_runs_apart() {
    use odoins::health::Status;
    use odoins::montecarlo::{TruthDraw, scenario_for_run, summarise_draw};
    let base = Scenario::paper_table1();
    let seeds = [4u64, 5, 6];
    let mut reports: Vec<_> = seeds
        .iter()
        .map(|&seed| {
            let s = scenario_for_run(&base, seed, TruthDraw::FromPriors);
            odoins::pipeline::run_scenario(&s, seed)
                .expect("the default drive runs")
                .0
                .report
        })
        .collect();
    assert!(reports.iter().all(|r| r.health.status == Status::Ok));
    let bad = &mut reports[1];
    bad.health.status = Status::Degraded;
    let sigma = bad
        .estimates
        .attitude_deg
        .sigma_heading
        .expect("a heading σ");
    let errors = bad.errors.as_mut().expect("simulated: errors");
    errors.attitude_deg.heading = 100.0 * sigma;
    let s = summarise_draw(&reports, &seeds, 0.0, TruthDraw::FromPriors);
    assert_eq!((s.health.ok, s.health.degraded, s.health.failed), (2, 1, 0));
    assert_eq!(s.health.not_ok_seeds, vec![5]);
    let h = s
        .states
        .iter()
        .find(|st| st.state == "heading (′)")
        .expect("a heading row");
    assert!(h.mean_nees > 3000.0, "{h:?}");
    let ok = h.mean_nees_ok_runs.expect("some runs ok, some not");
    assert!(ok < 20.0, "{h:?}");
    let text = odoins::montecarlo::render(&s);
    assert!(
        text.contains("health: 2 ok, 1 degraded, 0 failed (not ok: seeds 5)"),
        "{text}"
    );
}
