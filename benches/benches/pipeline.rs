//! Benchmarks: pipeline. The whole `odoins run` on the default scenario (simulate +
//! observe + pre-calibrate + coarse + EKF, 600 s at 100 Hz), the same without the
//! simulation (the estimators alone), and `odoins align` streaming the CSV files that
//! `odoins simulate` writes (read once into the sample store, which each estimator's pass
//! reads), and that read alone. `estimate_default` and `align_csv` both drop the EKF
//! history (what `odoins align` does without `--history`/`--plots`), so their ratio is
//! the cost of reading the files against the estimation (issue 14's 1.3× target).

use std::hint::black_box;
use std::time::Duration;

use criterion::Criterion;
use odoins::pipeline::{self, History, Settings, Start};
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
                History::Drop,
                "run",
                "bench",
            )
            .expect("default drive aligns")
        })
    });

    let dir = std::env::temp_dir().join(format!("odoins-bench-{}", std::process::id()));
    odoins::cli::write_simulation(&dir, &sc, &sim).expect("temp dir is writable");
    let (imu, odo) = (
        dir.join("imu.csv").display().to_string(),
        dir.join("odo.csv").display().to_string(),
    );
    g.bench_function("read_csv", |b| {
        b.iter(|| {
            odoins::io::read_drive(black_box(&imu), &odo, &Default::default())
                .expect("valid, overlapping files")
        })
    });
    g.bench_function("align_csv", |b| {
        b.iter(|| {
            let d = odoins::io::read_drive(&imu, &odo, &Default::default())
                .expect("valid, overlapping files");
            pipeline::process(
                &d,
                &settings,
                Start::SelfContained,
                History::Drop,
                "align",
                "bench",
            )
            .expect("aligns")
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}
