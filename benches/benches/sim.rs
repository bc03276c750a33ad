//! Benchmarks: sim — generating the paper's 600 s, 100 Hz drive.

use criterion::Criterion;
use odoins_sim::{Scenario, simulate};

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    let sc = Scenario::paper_table1();
    g.bench_function("paper_table1_600s_100hz", |b| {
        b.iter(|| simulate(std::hint::black_box(&sc), 1).expect("valid scenario"))
    });
    let nf = sc.noise_free();
    g.bench_function("paper_table1_noise_free", |b| {
        b.iter(|| simulate(std::hint::black_box(&nf), 1).expect("valid scenario"))
    });
    g.bench_function("parse_paper_table1_toml", |b| {
        b.iter(|| Scenario::from_toml_str(std::hint::black_box(Scenario::PAPER_TABLE1_TOML)))
    });
    g.finish();
}
