//! Unit tests: the numerical building blocks against independent oracles.

use nalgebra::{Matrix3, SMatrix, Vector3};
use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_strapdown::{ImuIncrement, SampleInterval};
use proptest::prelude::*;

use crate::metrics::svd3;
use crate::pwcs::{DYN, NX, expm, expm_top};
use crate::reference::Signals;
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
            // Half the cases keep the parameter columns zero (the 12-column path).
            if scale > 1.5 || k / DYN < crate::pwcs::DYN_COLS {
                a[(k % DYN, k / DYN)] = *x * scale;
            }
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

proptest! {
    /// The row-wise attitude update against the matrix product it replaces.
    #[test]
    fn times_exp_skew_matches_the_matrix_product(
        phi in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), scale in prop_oneof![Just(1e-7), Just(1e-3), Just(0.5)],
        psi in (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
    ) {
        let phi = Vector3::new(phi.0, phi.1, phi.2) * scale;
        let c0 = odoins_attitude::rotation_vector_to_matrix(&Vector3::new(psi.0, psi.1, psi.2));
        let want = c0 * odoins_attitude::rotation_vector_to_matrix(&phi);
        let mut got = c0;
        crate::stream::times_exp_skew(&mut got, &phi);
        prop_assert!((got - want).norm() <= 1e-15, "{got} vs {want}");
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

/// The sensor data of a simulated drive and the configuration an engineer
/// would write for it (as in the integration tests).
fn drive(
    sc: &odoins_sim::Scenario,
    seed: u64,
) -> (
    Vec<ImuIncrement>,
    Vec<f64>,
    SampleInterval,
    crate::ObserveConfig,
) {
    use odoins_attitude::MountingAngles;
    use odoins_odometer::OdometerModel;
    let out = odoins_sim::simulate(sc, seed).expect("valid scenario");
    let dt = SampleInterval::from_hz(out.rate_hz).expect("positive rate");
    let imu = out
        .imu
        .iter()
        .map(|s| ImuIncrement {
            dtheta_b: s.dtheta_b,
            dv_b: s.dv_b,
        })
        .collect();
    let odo = out.odo.iter().map(|o| o.dist_m / dt.seconds()).collect();
    let pos = odoins_strapdown::Geodetic::from_degrees(
        sc.location.lat_deg,
        sc.location.lon_deg,
        sc.location.height_m,
    );
    let noise = odoins_odometer::SensorNoise::from(odoins_odometer::Datasheet {
        gyro_arw_deg_per_sqrt_h: sc.imu.gyro_arw_deg_per_sqrt_h,
        accel_vrw_ug_per_sqrt_hz: sc.imu.accel_vrw_ug_per_sqrt_hz,
        gyro_bias_sigma_deg_per_h: 0.02,
        accel_bias_sigma_ug: 100.0,
        odo_speed_sigma_mps: sc.odometer.speed_noise_mps.max(1e-3),
        nhc_sigma_mps: 0.1,
    });
    let nominal = OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::new(2.1, 4.9, -0.4),
    };
    let cfg = crate::ObserveConfig::new(pos, noise, nominal, crate::StatePrior::paper_table1());
    (imu, odo, dt, cfg)
}

fn samples_of(imu: &[ImuIncrement], odo: &[f64]) -> Vec<odoins_odometer::Sample> {
    imu.iter()
        .zip(odo)
        .map(|(inc, y)| odoins_odometer::Sample::new(*inc, *y).expect("simulated data are finite"))
        .collect()
}

/// `|a − b| ≤ rel · max(scale, |a|, |b|)`.
fn close(a: f64, b: f64, rel: f64, scale: f64) -> bool {
    (a - b).abs() <= rel * scale.max(a.abs()).max(b.abs())
}

/// The streaming analyser against the straightforward batch definitions
/// (whole-record moving averages, masks, runs, stacked rows and their SVDs):
/// the same signals per sample, the same segments, metrics and local check.
#[test]
fn streaming_reproduces_the_batch_reference() {
    use crate::reference::{compute_metrics, detect, local_check, thresholds};
    use crate::stream::StreamingAnalyser;
    let mut flat = odoins_sim::Scenario::paper_table1();
    flat.segments = vec![
        odoins_sim::Segment::hold(60.0),
        odoins_sim::Segment::speed_to(20.0, 10.0),
        odoins_sim::Segment::hold(120.0),
        odoins_sim::Segment::speed_to(20.0, 0.0),
        odoins_sim::Segment::hold(20.0),
    ];
    for (name, sc, seed) in [
        ("default", odoins_sim::Scenario::paper_table1(), 7),
        (
            "noise-free default",
            odoins_sim::Scenario::paper_table1().noise_free(),
            1,
        ),
        ("straight flat", flat, 11),
    ] {
        let (imu, odo, dt, cfg) = drive(&sc, seed);
        // Reference.
        let sig = Signals::new(&imu, &odo, dt, cfg.smoothing_window_s);
        let th = thresholds(&sig, &cfg);
        let segs = detect(&sig, &cfg, &th);
        let metrics = compute_metrics(&imu, &sig, &segs, &cfg).expect("reference metrics");
        let local = local_check(&imu, &sig, &segs, &cfg).expect("reference local check");
        // Stream.
        let samples = samples_of(&imu, &odo);
        let mut a = StreamingAnalyser::new(dt, &cfg).expect("valid config");
        for s in &samples {
            a.push(s);
        }
        let r = a.finish().expect("analysis runs");
        // Signals, sample by sample (the tap of the last stage, after the flush).
        let tap = {
            let mut t = StreamingAnalyser::new(dt, &cfg).expect("valid config");
            for s in &samples {
                t.push(s);
            }
            t.flush().expect("long enough");
            core::mem::take(&mut t.tap)
        };
        assert_eq!(tap.len(), imu.len(), "{name}");
        for (i, t) in tap.iter().enumerate() {
            let ok = (t.omega - sig.omega[i]).norm() <= 1e-12
                && (t.f - sig.f[i]).norm() <= 1e-10
                && (t.y - sig.y[i]).abs() <= 1e-10
                && (t.f_dot - sig.f_dot[i]).norm() <= 1e-9
                && (t.omega_dot - sig.omega_dot[i]).norm() <= 1e-11
                && (t.y_dot - sig.y_dot[i]).abs() <= 1e-9
                && t.dtheta == *imu[i].dtheta_b.as_vector();
            assert!(
                ok,
                "{name}: sample {i}: stream {t:?} vs batch ω {:?} f {:?} y {} ḟ {:?} ω̇ {:?} ẏ {}",
                sig.omega[i], sig.f[i], sig.y[i], sig.f_dot[i], sig.omega_dot[i], sig.y_dot[i]
            );
        }
        assert_eq!(r.thresholds, th, "{name}");
        assert_eq!(
            r.segments.len(),
            segs.len(),
            "{name}: {:?}\nvs\n{:?}",
            r.segments,
            segs
        );
        for (s, b) in r.segments.iter().zip(&segs) {
            assert_eq!(
                (s.kind, s.first_sample, s.end_sample),
                (b.kind, b.first_sample, b.end_sample),
                "{name}"
            );
            assert!(
                close(s.excitation, b.excitation, 1e-9, 1e-12),
                "{name}: {s:?} vs {b:?}"
            );
            for k in 0..3 {
                assert!(
                    close(
                        s.mean_specific_force_b_mps2[k],
                        b.mean_specific_force_b_mps2[k],
                        1e-10,
                        10.0 // the reference's prefix sums reach 6e5 m/s²: round-off 1e-10 of g
                    ),
                    "{name}: {s:?} vs {b:?}"
                );
                assert!(
                    close(
                        s.mean_angular_rate_b_radps[k],
                        b.mean_angular_rate_b_radps[k],
                        1e-9,
                        1e-12
                    ),
                    "{name}: {s:?} vs {b:?}"
                );
                assert!(
                    close(
                        s.alpha_b_mps2.map_or(0.0, |a| a[k]),
                        b.alpha_b_mps2.map_or(0.0, |a| a[k]),
                        1e-9,
                        1e-9
                    ),
                    "{name}: {s:?} vs {b:?}"
                );
            }
        }
        assert_eq!(r.metrics.len(), metrics.len(), "{name}");
        for (m, b) in r.metrics.iter().zip(&metrics) {
            assert_eq!((m.group, m.vectors), (b.group, b.vectors), "{name}");
            assert!(
                close(m.noise_floor, b.noise_floor, 1e-12, 0.0),
                "{name}: {m:?} vs {b:?}"
            );
            // Eq. (29) uses the segment-mean C_b^b0 instead of its middle
            // sample (module docs of `stream`): rows move by ~1e-8 of σ₁.
            let (rel, abs, strength) = if m.group == crate::StateGroup::InitialAttitude {
                (0.0, 1e-6 * b.singular_values[0], 1e-2)
            } else {
                (1e-9, 1e-9 * b.singular_values[0], 1e-9)
            };
            for k in 0..3 {
                assert!(
                    close(m.singular_values[k], b.singular_values[k], rel, 0.0)
                        || (m.singular_values[k] - b.singular_values[k]).abs() <= abs,
                    "{name}: {m:?}\nvs\n{b:?}"
                );
                assert!(
                    close(m.axis_strength[k], b.axis_strength[k], strength, 0.0)
                        || (m.axis_strength[k] - b.axis_strength[k]).abs() <= abs,
                    "{name}: {m:?}\nvs\n{b:?}"
                );
            }
        }
        let v_ref = crate::verdict::verdicts(&segs, &metrics, &cfg);
        assert_eq!(r.verdicts.len(), v_ref.len(), "{name}");
        for (v, b) in r.verdicts.iter().zip(&v_ref) {
            assert_eq!(
                (&v.state, v.observability),
                (&b.state, b.observability),
                "{name}"
            );
        }
        let l = r.local.as_ref().expect("a constant-attitude segment");
        assert_eq!(
            (l.pieces, l.start_s, l.null_state),
            (local.pieces, local.start_s, local.null_state),
            "{name}"
        );
        assert_eq!(l.notes, local.notes, "{name}");
        for k in 0..NX {
            assert!(
                close(
                    l.singular_values[k],
                    local.singular_values[k],
                    1e-6,
                    1e-12 * local.singular_values[0]
                ),
                "{name}: {:?}\nvs\n{:?}",
                l.singular_values,
                local.singular_values
            );
            assert!(
                (l.posterior_ratio[k] - local.posterior_ratio[k]).abs() <= 1e-6,
                "{name}: {:?}\nvs\n{:?}",
                l.posterior_ratio,
                local.posterior_ratio
            );
        }
        assert_eq!(
            l.ranking_weakest_first, local.ranking_weakest_first,
            "{name}"
        );
    }
}
