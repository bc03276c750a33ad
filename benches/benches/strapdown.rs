//! Benchmarks: strapdown.

use criterion::Criterion;

/// Adds this module's benchmarks.
pub fn register(_c: &mut Criterion) {}
