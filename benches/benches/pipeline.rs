//! Benchmarks: pipeline. The whole `odoins run` on the default scenario (simulate +
//! observe + pre-calibrate + coarse + EKF, 600 s at 100 Hz), the same without the
//! simulation (the estimators alone), and `odoins align` reading the CSV files that
//! `odoins simulate` writes (read + synchronise + estimate).

use std::hint::black_box;
use std::time::Duration;

use criterion::Criterion;
use odoins::io::{Columns, ImuAxes, open, read_imu, read_odo, synchronise};
use odoins::pipeline::{self, Settings, Start};
use odoins_sim::Scenario;

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let sc = Scenario::paper_table1();
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("run_default", |b| {
        b.iter(|| pipeline::run_scenario(black_box(&sc), 1).expect("default run succeeds"))
    });

    let sim = odoins_sim::simulate(&sc, 1).expect("default scenario simulates");
    let drive = pipeline::drive_from_sim(&sim);
    let settings = Settings::from_sensors(&pipeline::sensors_for_scenario(&sc));
    g.bench_function("estimate_default", |b| {
        b.iter(|| {
            pipeline::process(
                black_box(&drive),
                &settings,
                Start::SelfContained,
                "run",
                "bench",
            )
            .expect("default drive aligns")
        })
    });

    let dir = std::env::temp_dir().join(format!("odoins-bench-{}", std::process::id()));
    odoins::cli::write_simulation(&dir, &sc, &sim).expect("temp dir is writable");
    let cols = Columns::default();
    g.bench_function("align_csv", |b| {
        b.iter(|| {
            let imu = read_imu(
                open(&dir.join("imu.csv")).expect("open"),
                "imu.csv",
                &cols,
                ImuAxes::RFU,
            )
            .expect("valid imu.csv");
            let odo = read_odo(open(&dir.join("odo.csv")).expect("open"), "odo.csv", &cols)
                .expect("valid odo.csv");
            let d = synchronise(&imu, &odo).expect("overlapping files");
            pipeline::process(&d, &settings, Start::SelfContained, "align", "bench")
                .expect("aligns")
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}
