//! Unit tests: the numerical building blocks against independent oracles.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_strapdown::{ImuIncrement, SampleInterval};
use proptest::prelude::*;

use crate::metrics::svd3;
use crate::pwcs::{DYN, NX, expm, expm_top};
use crate::signals::Signals;
use crate::tri::TriFactor;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// faer's SVD of an m×3 stack against nalgebra's eigen-decomposition of AᵀA.
    #[test]
    fn svd3_matches_the_gram_eigenvalues(rows in proptest::collection::vec(
        (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0), 1..40)
    ) {
        let r: Vec<[f64; 3]> = rows.iter().map(|&(a, b, c)| [a, b, c]).collect();
        let (s, v) = svd3(&r).expect("converges");
        let mut g = Matrix3::zeros();
        for x in &r {
            let x = Vector3::from(*x);
            g += x * x.transpose();
        }
        // Compare σ² with the Gram's eigenvalues: √ of a round-off-level eigenvalue is not a test.
        let mut eig: Vec<f64> = g.symmetric_eigenvalues().iter().copied().collect();
        eig.sort_by(|a, b| b.total_cmp(a));
        for k in 0..3 {
            prop_assert!((s[k] * s[k] - eig[k]).abs() <= 1e-9 * (1.0 + eig[0]), "σ {s:?} vs eig {eig:?}");
            // Each right singular vector satisfies Gv = σ²v.
            let vk = v.column(k).into_owned();
            prop_assert!((g * vk - vk * s[k] * s[k]).norm() <= 1e-8 * (1.0 + eig[0]));
        }
    }

    /// Scaling-and-squaring Taylor exponential against nalgebra's Padé `exp`.
    #[test]
    fn expm_matches_nalgebra(entries in proptest::collection::vec(-2.0f64..2.0, NX * NX), scale in 0.01f64..3.0) {
        let a = SMatrix::<f64, NX, NX>::from_iterator(entries.into_iter()) * scale;
        let ours = expm(&a);
        let theirs = a.exp();
        let err = (ours - theirs).norm() / theirs.norm();
        prop_assert!(err < 1e-10, "relative error {err:e}");
    }

    /// The block exponential (zero lower rows) against the full one.
    #[test]
    fn expm_top_matches_the_full_exponential(entries in proptest::collection::vec(-2.0f64..2.0, DYN * NX), scale in 0.001f64..3.0) {
        let mut a = SMatrix::<f64, NX, NX>::zeros();
        for (k, x) in entries.iter().enumerate() {
            a[(k % DYN, k / DYN)] = *x * scale;
        }
        let full = expm(&a);
        let top = expm_top(&a).expect("lower rows are zero");
        let err = (full.fixed_rows::<DYN>(0) - top).norm() / full.norm();
        prop_assert!(err < 1e-13, "relative error {err:e}");
        let lower = full.fixed_rows::<{ NX - DYN }>(DYN)
            - SMatrix::<f64, NX, NX>::identity().fixed_rows::<{ NX - DYN }>(DYN);
        prop_assert!(lower.norm() == 0.0, "lower rows of exp: {}", lower);
        a[(NX - 1, 0)] = 1.0;
        prop_assert!(expm_top(&a).is_none());
    }

    /// Givens-folded triangular factor: same singular values as the SVD of
    /// the stack itself, including a rank-deficient column (zero σ_min).
    #[test]
    fn tri_factor_keeps_the_singular_values_of_the_stack(rows in proptest::collection::vec(
        proptest::collection::vec(-3.0f64..3.0, 5), 1..60), dead in 0usize..5
    ) {
        let mut t = TriFactor::<5>::default();
        let mut split = TriFactor::<5>::default();
        let mut other = TriFactor::<5>::default();
        for (k, r) in rows.iter().enumerate() {
            let mut row: [f64; 5] = core::array::from_fn(|j| r[j]);
            row[dead] = 0.0;
            t.fold_row(row);
            if k % 2 == 0 { split.fold_row(row) } else { other.fold_row(row) }
        }
        split.merge(&other);
        prop_assert_eq!(t.rows(), rows.len());
        prop_assert_eq!(split.rows(), rows.len());
        let a = faer::Mat::<f64>::from_fn(rows.len().max(5), 5, |i, j| rows.get(i).map_or(0.0, |r| if j == dead { 0.0 } else { r[j] }));
        let sv = |m: &faer::Mat<f64>| -> Vec<f64> {
            let s = m.thin_svd().expect("converges");
            (0..5).map(|k| s.S().column_vector()[k]).collect()
        };
        let want = sv(&a);
        for f in [&t, &split] {
            let r = f.matrix();
            prop_assert!((0..5).all(|i| (0..i).all(|j| r[(i, j)] == 0.0)), "not triangular: {r}");
            let got = sv(&faer::Mat::<f64>::from_fn(5, 5, |i, j| r[(i, j)]));
            for k in 0..5 {
                prop_assert!((got[k] - want[k]).abs() <= 1e-12 * want[0], "{got:?} vs {want:?}");
            }
            prop_assert!(got[4] <= 1e-14 * want[0], "dead column: {got:?}");
        }
    }
}

/// The noise rule's σ formulas (detect.rs) against Monte Carlo on white noise.
#[test]
fn noise_sigma_formulas_match_monte_carlo() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let dt = SampleInterval::from_hz(100.0).expect("positive");
    let density = 2e-4; // unit/√s
    let sigma_sample = density / dt.seconds().sqrt();
    let n = 200_000;
    let imu: Vec<ImuIncrement> = (0..n)
        .map(|_| {
            let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
            let w = Vec3::<B>::new(g(), g(), g()) * sigma_sample;
            ImuIncrement::from_rates(w, w, dt)
        })
        .collect();
    let odo = vec![0.0; n];
    let sig = Signals::new(&imu, &odo, dt, 0.5);
    let h = sig.half * 2;
    let std_of = |v: &[Vector3<f64>]| {
        let x: Vec<f64> = v[h..n - h].iter().map(|v| v.x).collect();
        let m = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
    };
    let mean_mc = std_of(&sig.omega);
    let rate_mc = std_of(&sig.omega_dot);
    let (mean_f, rate_f) = (sig.sigma_mean(density), sig.sigma_rate(density));
    assert!(
        (mean_mc / mean_f - 1.0).abs() < 0.05,
        "mean: MC {mean_mc:e} vs formula {mean_f:e}"
    );
    assert!(
        (rate_mc / rate_f - 1.0).abs() < 0.05,
        "rate: MC {rate_mc:e} vs formula {rate_f:e}"
    );
}
