//! Benchmarks: observe. Segment detection over the paper's 600 s drive, and
//! the full analysis (metrics' SVDs and the PWCS observability SVD), which is
//! the streaming analyser's push loop; and the pushes alone (everything but
//! the final flush and SVDs).

use criterion::Criterion;
use odoins_attitude::{MountingAngles, Vec3};
use odoins_observe::{ObserveConfig, StatePrior, StreamingAnalyser, analyse, detect_segments};
use odoins_odometer::{Datasheet, OdometerModel, Sample, SensorNoise};
use odoins_sim::{Scenario, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let sc = Scenario::paper_table1();
    let out = simulate(&sc, 1).expect("the paper's scenario is valid");
    let dt = SampleInterval::from_hz(out.rate_hz).expect("positive rate");
    let samples: Vec<Sample> = out
        .imu
        .iter()
        .zip(&out.odo)
        .map(|(s, o)| {
            let inc = ImuIncrement {
                dtheta_b: s.dtheta_b,
                dv_b: s.dv_b,
            };
            Sample::new(inc, o.dist_m / dt.seconds()).expect("simulated data are finite")
        })
        .collect();
    let cfg = ObserveConfig::new(
        Geodetic::from_degrees(
            sc.location.lat_deg,
            sc.location.lon_deg,
            sc.location.height_m,
        ),
        SensorNoise::from(Datasheet {
            gyro_arw_deg_per_sqrt_h: 0.001,
            accel_vrw_ug_per_sqrt_hz: 10.0,
            gyro_bias_sigma_deg_per_h: 0.02,
            accel_bias_sigma_ug: 100.0,
            odo_speed_sigma_mps: 0.01,
            nhc_sigma_mps: 0.1,
        }),
        OdometerModel {
            k: 1.0,
            mounting: MountingAngles::ZERO,
            lever_arm_b: Vec3::new(2.1, 4.9, -0.4),
        },
        StatePrior::paper_table1(),
    );
    let mut g = c.benchmark_group("observe");
    g.sample_size(10);
    g.bench_function("detect_segments_600s", |b| {
        b.iter(|| detect_segments(&samples, dt, &cfg).expect("valid input"))
    });
    g.bench_function("analyse_600s_with_pwcs_svd", |b| {
        b.iter(|| analyse(&samples, dt, &cfg).expect("valid input"))
    });
    g.bench_function("stream_push_600s", |b| {
        b.iter(|| {
            let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
            for s in &samples {
                a.push(s);
            }
            a
        })
    });
    // What `finish` adds to the pushes: the flush of the last segment, the
    // remark-3 metrics' SVDs and the 19-state PWCS observability SVD (of the
    // triangular factor the pushes folded the stacked rows into).
    let mut pushed = StreamingAnalyser::new(dt, &cfg).expect("valid config");
    for s in &samples {
        pushed.push(s);
    }
    g.bench_function("finish_observability_svds_600s", |b| {
        b.iter_batched(
            || pushed.clone(),
            |a| a.finish().expect("valid drive"),
            criterion::BatchSize::SmallInput,
        )
    });
    g.finish();
}
