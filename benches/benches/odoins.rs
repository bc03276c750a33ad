//! Criterion benchmarks of the hot paths, one module per crate.
//! Run: `cargo bench -p odoins-benches` (release profile).

use criterion::{Criterion, criterion_group, criterion_main};

mod filter;
mod observe;
mod pipeline;
mod sim;
mod strapdown;

fn all(c: &mut Criterion) {
    strapdown::register(c);
    sim::register(c);
    observe::register(c);
    filter::register(c);
    pipeline::register(c);
}

criterion_group!(benches, all);
criterion_main!(benches);
