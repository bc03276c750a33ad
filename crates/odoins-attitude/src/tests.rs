//! Property tests of the attitude algebra.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

use crate::frame::{A, B, E, M, N};
use crate::strategies::{arb_dcm, arb_nav_attitude, arb_rotation_vector, arb_vec3};
use crate::*;

fn close(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
    (a - b).abs().max() < tol
}

#[test]
fn mounting_matrix_matches_eq3_columns_element_by_element() {
    // Columns C1, C2, C3 of C_b^m as printed under eq. (3), with the two
    // misprinted first elements replaced by their corrected forms (see the
    // erratum on `MountingAngles`).
    for &(ax, ay, az) in &[(0.3, -0.7, 1.1), (20.0, 10.0, 30.0), (-1.2, 0.4, -2.5)] {
        let (ax, ay, az): (f64, f64, f64) = if ax == 20.0 {
            (
                ax * RAD_PER_ARCMIN,
                ay * RAD_PER_ARCMIN,
                az * RAD_PER_ARCMIN,
            )
        } else {
            (ax, ay, az)
        };
        let (sx, cx) = ax.sin_cos();
        let (sy, cy) = ay.sin_cos();
        let (sz, cz) = az.sin_cos();
        let c1 = [cy * cz - sy * sx * sz, -cx * sz, sy * cz + cy * sx * sz];
        let c2 = [cy * sz + sy * sx * cz, cx * cz, sy * sz - cy * sx * cz];
        let c3 = [-sy * cx, sx, cy * cx];
        let m = MountingAngles {
            alpha_x_rad: ax,
            alpha_y_rad: ay,
            alpha_z_rad: az,
        }
        .c_b_m()
        .into_matrix();
        for (j, col) in [c1, c2, c3].iter().enumerate() {
            for (i, want) in col.iter().enumerate() {
                assert!(
                    (m[(i, j)] - want).abs() < 1e-15,
                    "C_b^m[{i}][{j}] = {} but eq. (3) gives {want}",
                    m[(i, j)]
                );
            }
        }
        // The printed (misprinted) first elements are not those of a rotation.
        let printed_c1_0 = cy * cz - sy * sx * cz;
        let printed_c2_0 = cy * sz + sy * sx * sz;
        if sy.abs() > 0.1 && sx.abs() > 0.1 {
            assert!((printed_c1_0 - m[(0, 0)]).abs() > 1e-3);
            assert!((printed_c2_0 - m[(0, 1)]).abs() > 1e-3);
        }
    }
}

#[test]
fn printed_eq3_is_not_orthogonal() {
    let (sx, cx, sy, cy, sz, cz) = (1.0f64, 0.0, 1.0f64, 0.0, 0.0, 1.0); // αx = αy = 90°, αz = 0
    let c1 = Vector3::new(cy * cz - sy * sx * cz, -cx * sz, sy * cz + cy * sx * sz);
    assert!((c1.norm() - 2f64.sqrt()).abs() < 1e-12);
}

#[test]
fn nav_attitude_signs_match_the_convention() {
    let d = 10f64.to_radians();
    // Pitch up: the forward axis gains an Up component.
    let f = NavAttitude {
        pitch_rad: d,
        roll_rad: 0.0,
        heading_rad: 0.0,
    }
    .to_dcm()
        * Vec3::<B>::new(0.0, 1.0, 0.0);
    assert!(f.z() > 0.0);
    // Roll right-side-down: the right axis gains a Down component.
    let r = NavAttitude {
        pitch_rad: 0.0,
        roll_rad: d,
        heading_rad: 0.0,
    }
    .to_dcm()
        * Vec3::<B>::new(1.0, 0.0, 0.0);
    assert!(r.z() < 0.0);
    // Heading 90° = east, clockwise from north.
    let f = NavAttitude {
        pitch_rad: 0.0,
        roll_rad: 0.0,
        heading_rad: 90f64.to_radians(),
    }
    .to_dcm()
        * Vec3::<B>::new(0.0, 1.0, 0.0);
    assert!((f.x() - 1.0).abs() < 1e-12 && f.y().abs() < 1e-12);
}

#[test]
fn odometer_forward_axis_is_eq7_column() {
    let m = MountingAngles {
        alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
        alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
        alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
    };
    let col = m.c_m_b() * Vec3::<M>::new(0.0, 1.0, 0.0);
    assert!((col - m.forward_axis_b()).norm() < 1e-15);
}

#[test]
fn wahba_rejects_collinear_and_too_few() {
    let p = VectorPair::<B, N> {
        from: Vec3::new(1.0, 0.0, 0.0),
        to: Vec3::new(0.0, 1.0, 0.0),
        weight: 1.0,
    };
    assert_eq!(
        wahba(&[p]).unwrap_err(),
        AttitudeError::TooFewPairs { got: 1 }
    );
    assert_eq!(wahba(&[p, p]).unwrap_err(), AttitudeError::CollinearVectors);
    let bad = VectorPair {
        weight: f64::NAN,
        ..p
    };
    assert_eq!(
        wahba(&[p, bad]).unwrap_err(),
        AttitudeError::NonFinite { index: 1 }
    );
}

proptest! {
    #[test]
    fn dcm_quat_roundtrip(c in arb_dcm::<B, N>()) {
        let back = c.to_quat().to_dcm();
        prop_assert!(close(c.as_matrix(), back.as_matrix(), 1e-13));
    }

    #[test]
    fn euler_roundtrip(att in arb_nav_attitude()) {
        let back = NavAttitude::from_dcm(&att.to_dcm());
        prop_assert!((back.pitch_rad - att.pitch_rad).abs() < 1e-12);
        prop_assert!((back.roll_rad - att.roll_rad).abs() < 1e-12);
        prop_assert!((back.heading_rad - att.heading_rad).abs() < 1e-12);
    }

    #[test]
    fn mounting_roundtrip(x in -1.2f64..1.2, y in -3.0f64..3.0, z in -3.0f64..3.0) {
        let m = MountingAngles { alpha_x_rad: x, alpha_y_rad: y, alpha_z_rad: z };
        let back = MountingAngles::from_c_m_b(&m.c_m_b());
        prop_assert!((back.alpha_x_rad - x).abs() < 1e-12);
        prop_assert!((back.alpha_y_rad - y).abs() < 1e-12);
        prop_assert!((back.alpha_z_rad - z).abs() < 1e-12);
    }

    #[test]
    fn dcm_is_orthonormal_and_transpose_inverts(c in arb_dcm::<B, N>(), v in arb_vec3::<B>(10.0)) {
        prop_assert!(c.orthonormality_error() < 1e-14);
        prop_assert!((c.as_matrix().determinant() - 1.0).abs() < 1e-14);
        let back = c.transpose() * (c * v);
        prop_assert!((back - v).norm() < 1e-12);
    }

    #[test]
    fn composition_is_associative(a in arb_dcm::<N, E>(), b in arb_dcm::<B, N>(), c in arb_dcm::<A, B>()) {
        let l = (a * b) * c;
        let r = a * (b * c);
        prop_assert!(close(l.as_matrix(), r.as_matrix(), 1e-14));
    }

    #[test]
    fn quat_composition_matches_dcm(a in arb_dcm::<N, E>(), b in arb_dcm::<B, N>(), v in arb_vec3::<B>(5.0)) {
        let q = a.to_quat() * b.to_quat();
        prop_assert!(close(q.to_dcm().as_matrix(), (a * b).as_matrix(), 1e-13));
        prop_assert!(((q * v) - (a * b) * v).norm() < 1e-12);
    }

    #[test]
    fn exp_log_inverse(phi in arb_rotation_vector(3.1)) {
        let c = Dcm::<B, B>::from_rotation_vector(&phi);
        prop_assert!(c.orthonormality_error() < 1e-14);
        prop_assert!((c.rotation_vector() - phi).norm() < 1e-10);
        let q = Quat::<B, B>::from_rotation_vector(&phi).to_dcm();
        prop_assert!(close(q.as_matrix(), c.as_matrix(), 1e-14));
    }

    #[test]
    fn tiny_rotation_vectors_keep_precision(phi in arb_rotation_vector(1e-6)) {
        let c = rotation_vector_to_matrix(&phi);
        let back = matrix_to_rotation_vector(&c);
        prop_assert!((back - phi).norm() <= 1e-12 * phi.norm() + 1e-300, "{back:?} vs {phi:?}");
        // Second-order expansion must hold to |φ|³/6 absolute; the naive
        // (1 − cos t)/t² would lose ~1e-16 here through cancellation.
        let k = skew(&phi);
        let second = Matrix3::identity() + k + k * k * 0.5;
        let tol = phi.norm().powi(3) / 6.0 + 1e-20;
        prop_assert!((c - second).abs().max() <= tol, "{:e} > {:e}", (c - second).abs().max(), tol);
    }

    #[test]
    fn phi_error_roundtrip(c in arb_dcm::<B, N>(), phi in arb_rotation_vector(0.5)) {
        let phi = Vec3::<N>::from_vector(phi);
        // Estimate = exp(-φ×) C  ≈ (I − φ×) C
        let est = Dcm::<B, N>::from_matrix_unchecked(rotation_vector_to_matrix(&-phi.into_vector()) * c.as_matrix());
        let got = Dcm::attitude_error_phi(&est, &c);
        prop_assert!((got - phi).norm() < 1e-12);
        let fixed = est.corrected_by_phi(&got);
        prop_assert!(close(fixed.as_matrix(), c.as_matrix(), 1e-12));
    }

    #[test]
    fn orthonormalize_restores_rotation(c in arb_dcm::<B, N>(), e in arb_rotation_vector(1e-4)) {
        let noisy = c.as_matrix() + skew(&e) * 0.5 + Matrix3::from_diagonal(&e);
        let fixed = Dcm::<B, N>::from_matrix_orthonormalized(noisy);
        prop_assert!(fixed.orthonormality_error() < 1e-14);
        prop_assert!(fixed.angle_to(&c) < 1e-3);
    }

    #[test]
    fn wahba_recovers_rotation_noise_free(c in arb_dcm::<B, N>(), vs in proptest::collection::vec(arb_vec3::<B>(10.0), 2..8)) {
        // 1e-12 needs directions that span at least a plane decently (an SVD
        // loses ~ε·σ₁/σ₂); a degenerate set must be refused, not mis-solved.
        let dm = nalgebra::DMatrix::from_fn(3, vs.len(), |i, j| vs[j].as_vector()[i]);
        let sv = dm.svd(false, false).singular_values;
        prop_assume!(sv[1] > 0.1 * sv[0] || sv[1] < 1e-9 * sv[0]);
        let pairs: Vec<_> = vs.iter().map(|v| VectorPair { from: *v, to: c * *v, weight: 1.0 }).collect();
        if let Ok(est) = wahba(&pairs) {
            prop_assert!(close(est.as_matrix(), c.as_matrix(), 1e-12), "{est:?} vs {c:?}");
        } else {
            // Only a degenerate draw may fail.
            let m = nalgebra::DMatrix::from_fn(3, vs.len(), |i, j| vs[j].as_vector()[i]);
            prop_assert!(m.svd(false, false).singular_values[1] < 1e-6);
        }
    }

    #[test]
    fn triad_maps_first_vector_exactly(c in arb_dcm::<B, N>(), a in arb_vec3::<B>(1.0), b in arb_vec3::<B>(1.0)) {
        prop_assume!(a.cross(&b).norm() > 1e-3 * a.norm() * b.norm() && a.norm() > 1e-3);
        let est = triad(&a, &b, &(c * a), &(c * b)).unwrap();
        prop_assert!(close(est.as_matrix(), c.as_matrix(), 1e-10));
    }
}

/// Deterministic noisy comparison: with many noisy pairs Wahba beats TRIAD,
/// which uses only two of them.
#[test]
fn wahba_beats_triad_on_noisy_pairs() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut err_w, mut err_t) = (0.0, 0.0);
    for _ in 0..200 {
        let q = Quat::<B, N>::from_wxyz(rng.random(), rng.random(), rng.random(), rng.random());
        let c = q.to_dcm();
        let mut noise = || {
            Vec3::<N>::new(
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
            )
        };
        let dirs: Vec<Vec3<B>> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.5;
                Vec3::new(t.cos(), t.sin(), (0.7 * t).cos())
            })
            .collect();
        let pairs: Vec<_> = dirs
            .iter()
            .map(|d| VectorPair {
                from: *d,
                to: c * *d + noise(),
                weight: 1.0,
            })
            .collect();
        let w = wahba(&pairs).unwrap();
        let t = triad(&pairs[0].from, &pairs[3].from, &pairs[0].to, &pairs[3].to).unwrap();
        err_w += w.angle_to(&c).powi(2);
        err_t += t.angle_to(&c).powi(2);
    }
    assert!(
        err_w < err_t,
        "Wahba rms {} vs TRIAD rms {}",
        err_w.sqrt(),
        err_t.sqrt()
    );
}

#[test]
fn angle_to_is_finite_for_nearly_identical_dcms() {
    let c = NavAttitude {
        pitch_rad: 0.1,
        roll_rad: -0.2,
        heading_rad: 2.0,
    }
    .to_dcm();
    let tiny = Dcm::<N, N>::from_rotation_vector(&Vector3::new(1e-13, 0.0, 0.0));
    let d = tiny * c;
    assert!(c.angle_to(&c).is_finite() && c.angle_to(&c) < 1e-12);
    assert!((c.angle_to(&d) - 1e-13).abs() < 1e-14, "{}", c.angle_to(&d));
}
