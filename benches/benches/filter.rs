//! Benchmarks: filter. One EKF covariance prediction (block form, and the
//! dense reference), one measurement update, the pre-calibration alone, and
//! the whole alignment (pre-calibration, coarse alignment, EKF) on the
//! default 600 s drive — batch, and streamed sample by sample with the
//! histories off (what `odoins align` on a long log does).

use std::hint::black_box;

use criterion::Criterion;
use nalgebra::Vector3;
use odoins_attitude::{NavAttitude, RAD_PER_ARCMIN, Vec3};
use odoins_filter::{
    AlignConfig, Aligner, CoarseAligner, Covariance, ErrorStateKf, LinearisationPoint,
    MeasurementMatrix, OdometerPrior, PreCalibrator, ProcessNoise, Sample, SensorNoise, StartMode,
    align, precalibrate,
};
use odoins_sim::{ManoeuvreKind, Scenario, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, NavState, SampleInterval};

fn lin() -> LinearisationPoint {
    LinearisationPoint {
        nav: NavState {
            c_b_n: NavAttitude {
                pitch_rad: 0.02,
                roll_rad: -0.01,
                heading_rad: 0.7,
            }
            .to_dcm(),
            v_n: Vec3::new(10.0, 5.0, 0.1),
            pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
        },
        f_b: Vec3::new(0.3, 0.8, 9.8),
    }
}

fn kf() -> ErrorStateKf {
    let m = Covariance::from_fn(|i, j| ((i * 7 + j * 13) % 11) as f64 * 1e-3);
    ErrorStateKf::new(
        m * m.transpose() + Covariance::identity() * 1e-4,
        ProcessNoise {
            att: 8.5e-14,
            vel: 9.6e-9,
            gyro_bias: 0.0,
            accel_bias: 0.0,
        },
    )
}

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let mut g = c.benchmark_group("filter");
    let l = lin();
    let mut f = kf();
    g.bench_function("ekf_predict", |b| {
        b.iter(|| {
            f.predict(black_box(&l), 0.1);
            black_box(&f.p);
        })
    });
    let mut f = kf();
    g.bench_function("ekf_predict_dense", |b| {
        b.iter(|| {
            f.predict_dense(black_box(&l), 0.1);
            black_box(&f.p);
        })
    });
    let h = MeasurementMatrix::from_fn(|i, j| ((i * 5 + j * 3) % 7) as f64 * 0.2 - 0.6);
    let r = Vector3::new(1e-6, 1e-5, 1e-6);
    let base = kf();
    g.bench_function("ekf_update", |b| {
        b.iter(|| {
            let mut f = base.clone();
            black_box(f.update(
                black_box(&Vector3::new(1e-3, 2e-3, -1e-3)),
                &h,
                &r,
                f64::INFINITY,
            ))
        })
    });

    // The whole alignment on the default drive (simulated once, outside the timing).
    let s = Scenario::paper_table1();
    let sim = simulate(&s, 1).expect("default scenario simulates");
    let dt = SampleInterval::from_hz(sim.rate_hz).expect("positive rate");
    let imu: Vec<ImuIncrement> = sim
        .imu
        .iter()
        .map(|m| ImuIncrement {
            dtheta_b: m.dtheta_b,
            dv_b: m.dv_b,
        })
        .collect();
    let odo: Vec<f64> = sim.odo.iter().map(|o| o.dist_m / dt.seconds()).collect();
    let samples: Vec<Sample> = imu
        .iter()
        .zip(&odo)
        .map(|(inc, &y)| Sample::new(*inc, y).expect("a simulation is finite"))
        .collect();
    let windows: Vec<(usize, usize)> = sim
        .manoeuvres
        .iter()
        .filter(|m| {
            matches!(
                m.kind,
                ManoeuvreKind::Accelerate | ManoeuvreKind::Decelerate
            )
        })
        .map(|m| {
            (
                (m.start_s * sim.rate_hz).round() as usize,
                ((m.end_s * sim.rate_hz).round() as usize).min(imu.len()),
            )
        })
        .collect();
    let g0 = 9.806_65;
    let cfg = AlignConfig::new(
        Geodetic::from_degrees(s.location.lat_deg, s.location.lon_deg, s.location.height_m),
        SensorNoise {
            gyro_arw_rad_per_sqrt_s: s.imu.gyro_arw_deg_per_sqrt_h.to_radians() / 60.0,
            accel_vrw_mps_per_sqrt_s: s.imu.accel_vrw_ug_per_sqrt_hz * 1e-6 * g0,
            odo_speed_sigma_mps: s.odometer.speed_noise_mps,
            nhc_sigma_mps: 1e-3,
            gyro_bias_sigma_radps: 0.03f64.to_radians() / 3600.0,
            accel_bias_sigma_mps2: 150e-6 * g0,
            gyro_bias_rw_radps_per_sqrt_s: 0.0,
            accel_bias_rw_mps2_per_sqrt_s: 0.0,
        },
        OdometerPrior {
            lever_arm_b_m: [0.0; 3],
            lever_arm_sigma_m: 3.0,
            k_sigma: 5e-4,
            alpha_sigma_rad: 3.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 0.0,
            velocity_sigma_mps: 0.1,
        },
        StartMode::SelfContained {
            coarse_end_index: None,
            sigma_level_rad: 3.0 * RAD_PER_ARCMIN,
            sigma_heading_rad: 10.0 * RAD_PER_ARCMIN,
        },
    );
    g.sample_size(10);
    g.bench_function("precalibrate_default_drive", |b| {
        b.iter(|| black_box(precalibrate(&samples, dt, &windows).expect("calibrates")))
    });
    g.bench_function("align_default_drive", |b| {
        b.iter(|| black_box(align(&samples, dt, &cfg, &windows).expect("aligns")))
    });
    let mut quiet = cfg;
    quiet.history_every_samples = 0;
    g.bench_function("align_streaming_default_drive", |b| {
        b.iter(|| {
            let mut pc = PreCalibrator::new(dt, &windows).expect("windows");
            for s in &samples {
                pc.push(s).expect("windows in range");
            }
            let precal = pc.finish().expect("calibrates");
            let mut c = CoarseAligner::for_alignment(dt, &quiet, &precal).expect("configuration");
            for s in samples.iter().take(c.samples_needed()) {
                c.push(s).expect("coarse");
            }
            let coarse = c.finish().expect("coarse alignment");
            let mut a = Aligner::with_coarse(dt, &quiet, &precal, &coarse).expect("configuration");
            for s in &samples {
                a.push(s).expect("aligns");
            }
            black_box(a.finish().expect("aligns"))
        })
    });
    g.finish();
}
