//! Benchmarks: strapdown. One mechanization step (full model, coning and
//! sculling on, with a varying increment so nothing is constant-folded) and
//! one evaluation of the 15×15 error-state matrix F.

use std::hint::black_box;

use criterion::Criterion;
use odoins_attitude::frame::B;
use odoins_attitude::{NavAttitude, Vec3};
use odoins_strapdown::{
    DynamicsModel, Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval,
    Strapdown, f_matrix,
};

fn start() -> NavState {
    NavState {
        c_b_n: NavAttitude {
            pitch_rad: 0.02,
            roll_rad: -0.01,
            heading_rad: 0.7,
        }
        .to_dcm(),
        v_n: Vec3::new(10.0, 5.0, 0.1),
        pos: Geodetic::from_degrees(45.75, 126.63, 150.0),
    }
}

/// Adds this module's benchmarks.
pub fn register(c: &mut Criterion) {
    let dt = SampleInterval::from_hz(100.0).expect("positive rate");
    let mut g = c.benchmark_group("strapdown");
    for (name, cfg) in [
        ("step_full", MechanizationConfig::full()),
        (
            "step_paper_simplified",
            MechanizationConfig::paper_simplified(),
        ),
    ] {
        let mut ins = Strapdown::new(start(), dt, cfg);
        let mut k = 0u32;
        g.bench_function(name, |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let s = f64::from(k % 97) * 1e-6;
                let inc = ImuIncrement {
                    dtheta_b: Vec3::<B>::new(1e-4 + s, -2e-5, 3e-5),
                    dv_b: Vec3::<B>::new(0.001, 0.002 + s, 0.0981),
                };
                ins.step(black_box(&inc));
                // Keep the state bounded over millions of iterations.
                if k.is_multiple_of(100_000) {
                    *ins.state_mut() = start();
                    ins.reset_velocity_history();
                }
                black_box(ins.state().v_n.x())
            })
        });
    }
    let s = start();
    let f_b = Vec3::<B>::new(0.1, 0.2, 9.8);
    g.bench_function("f_matrix_full", |b| {
        b.iter(|| f_matrix(black_box(&s), black_box(&f_b), DynamicsModel::Full))
    });
    g.finish();
}
