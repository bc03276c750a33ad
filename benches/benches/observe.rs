//! Benchmarks: observe. Segment detection over the paper's 600 s drive, and
//! the full analysis (metrics' SVDs and the PWCS observability SVD), which is
//! the streaming analyser's push loop; and the pushes alone (everything but
//! the final flush and SVDs).

use criterion::Criterion;
use odoins_attitude::{MountingAngles, Vec3};
use odoins_observe::{
    ObserveConfig, SensorNoise, StatePrior, StreamingAnalyser, analyse, detect_segments,
};
use odoins_odometer::OdometerModel;
use odoins_sim::{Scenario, simulate};
use odoins_strapdown::{Geodetic, ImuIncrement, SampleInterval};

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let sc = Scenario::paper_table1();
    let out = simulate(&sc, 1).expect("the paper's scenario is valid");
    let dt = SampleInterval::from_hz(out.rate_hz).expect("positive rate");
    let imu: Vec<ImuIncrement> = out
        .imu
        .iter()
        .map(|s| ImuIncrement {
            dtheta_b: s.dtheta_b,
            dv_b: s.dv_b,
        })
        .collect();
    let odo: Vec<f64> = out.odo.iter().map(|o| o.dist_m / dt.seconds()).collect();
    let cfg = ObserveConfig::new(
        Geodetic::from_degrees(
            sc.location.lat_deg,
            sc.location.lon_deg,
            sc.location.height_m,
        ),
        SensorNoise::from_datasheet(0.001, 10.0, 0.02, 0.01, 0.1),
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
        b.iter(|| detect_segments(&imu, &odo, dt, &cfg).expect("valid input"))
    });
    g.bench_function("analyse_600s_with_pwcs_svd", |b| {
        b.iter(|| analyse(&imu, &odo, dt, &cfg).expect("valid input"))
    });
    g.bench_function("stream_push_600s", |b| {
        b.iter(|| {
            let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
            for (inc, y) in imu.iter().zip(&odo) {
                a.push(inc, *y).expect("finite");
            }
            a
        })
    });
    // What `finish` adds to the pushes: the flush of the last segment, the
    // remark-3 metrics' SVDs and the 19-state PWCS observability SVD (of the
    // triangular factor the pushes folded the stacked rows into).
    let mut pushed = StreamingAnalyser::new(dt, &cfg).expect("valid config");
    for (inc, y) in imu.iter().zip(&odo) {
        pushed.push(inc, *y).expect("finite");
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
