//! Unit tests: Earth model partials and the F matrix against finite differences.

use nalgebra::Matrix3;
use odoins_attitude::frame::{B, N};
use odoins_attitude::strategies::{arb_c_b_n, arb_vec3};
use odoins_attitude::{Dcm, Vec3, rotation_vector_to_matrix, skew};
use proptest::prelude::*;

use crate::earth::*;
use crate::error_model::{attitude_error_n, f_matrix, idx, nav_derivative};
use crate::mechanization::DynamicsModel;
use crate::types::NavState;

#[test]
fn attitude_error_is_precise_for_tiny_angles() {
    let truth = odoins_attitude::NavAttitude {
        pitch_rad: 0.3,
        roll_rad: -0.2,
        heading_rad: 1.0,
    }
    .to_dcm();
    for &a in &[1e-12, 1e-9, 1e-6, 1e-2, 1.0, 3.0] {
        let phi = nalgebra::Vector3::new(0.3, -0.5, 0.8).normalize() * a;
        let est: Dcm<B, N> =
            Dcm::from_matrix_unchecked(rotation_vector_to_matrix(&(-phi)) * truth.as_matrix());
        let got = attitude_error_n(&est, &truth);
        if a >= 1e-3 {
            // Same convention as odoins-attitude where that one is precise.
            let theirs = Dcm::attitude_error_phi(&est, &truth);
            assert!(
                (got - theirs).norm() < 1e-9 * a,
                "angle {a:e}: {got:?} vs {theirs:?}"
            );
        }
        let rel = (got.into_vector() - phi).norm() / a;
        assert!(
            rel < 1e-9 + 1e-15 / a,
            "angle {a:e}: relative error {rel:e}"
        );
    }
}

#[test]
fn gravity_partials_match_finite_differences() {
    for &(lat_deg, h) in &[(0.0, 0.0), (30.0, 500.0), (-60.0, 3000.0), (80.0, -100.0)] {
        let p = Geodetic::from_degrees(lat_deg, 10.0, h);
        let (dl, dh) = normal_gravity_partials(&p);
        let e = 1e-5;
        let g = |lat: f64, h: f64| {
            normal_gravity_mps2(&Geodetic {
                lat_rad: lat,
                lon_rad: 0.0,
                height_m: h,
            })
        };
        let fd_l = (g(p.lat_rad + e, h) - g(p.lat_rad - e, h)) / (2.0 * e);
        let fd_h = (g(p.lat_rad, h + 1.0) - g(p.lat_rad, h - 1.0)) / 2.0;
        assert!((dl - fd_l).abs() < 1e-9, "dγ/dL {dl} vs {fd_l}");
        assert!((dh - fd_h).abs() < 1e-11, "dγ/dh {dh} vs {fd_h}");
        let (drm, drn) = radii_lat_derivatives_m_per_rad(p.lat_rad);
        let fd_rm =
            (meridian_radius_m(p.lat_rad + e) - meridian_radius_m(p.lat_rad - e)) / (2.0 * e);
        let fd_rn =
            (transverse_radius_m(p.lat_rad + e) - transverse_radius_m(p.lat_rad - e)) / (2.0 * e);
        assert!((drm - fd_rm).abs() < 1e-3 && (drn - fd_rn).abs() < 1e-3);
    }
}

/// Exact time derivative of the navigation error (attitude via the
/// derivative of the matrix logarithm, velocity and position as differences
/// of rates) when the estimate starts perturbed by `dx[0..9]` and is driven by
/// sensors biased by `dx[9..15]`. No time stepping, so a central difference in
/// `dx` is accurate to O(dx²).
fn error_rate(
    truth: &NavState,
    w: &Vec3<B>,
    f: &Vec3<B>,
    m: DynamicsModel,
    dx: &[f64; 15],
) -> [f64; 9] {
    let phi = nalgebra::Vector3::new(dx[0], dx[1], dx[2]);
    let c = *truth.c_b_n.as_matrix();
    let c_est = rotation_vector_to_matrix(&(-phi)) * c;
    let est = NavState {
        c_b_n: Dcm::from_matrix_unchecked(c_est),
        v_n: truth.v_n + Vec3::new(dx[3], dx[4], dx[5]),
        pos: Geodetic {
            lat_rad: truth.pos.lat_rad + dx[6],
            lon_rad: truth.pos.lon_rad + dx[7],
            height_m: truth.pos.height_m + dx[8],
        },
    };
    let wm = *w + Vec3::new(dx[9], dx[10], dx[11]);
    let fm = *f + Vec3::new(dx[12], dx[13], dx[14]);
    let rt = nav_derivative(truth, w, f, m);
    let re = nav_derivative(&est, &wm, &fm, m);
    // D = C̃ Cᵀ = exp([ψ×]), ψ = −φ;  Ḋ = C̃[(ω̃_ib − ω_ib)×]Cᵀ − [ω̃_in×]D + D[ω_in×].
    let d = c_est * c.transpose();
    let d_dot = c_est * skew(&(wm - *w).into_vector()) * c.transpose()
        - skew(re.omega_in_n.as_vector()) * d
        + d * skew(rt.omega_in_n.as_vector());
    let sigma = odoins_attitude::unskew(&(d_dot * d.transpose()));
    let psi = -phi;
    let th = psi.norm();
    let k = skew(&psi);
    let jinv = if th > 0.0 {
        Matrix3::identity() - 0.5 * k
            + (1.0 / (th * th) - (1.0 + th.cos()) / (2.0 * th * th.sin())) * k * k
    } else {
        Matrix3::identity()
    };
    let phi_dot = -(jinv * sigma);
    let dv = re.v_dot_n - rt.v_dot_n;
    [
        phi_dot.x,
        phi_dot.y,
        phi_dot.z,
        dv.x(),
        dv.y(),
        dv.z(),
        re.pos_dot[0] - rt.pos_dot[0],
        re.pos_dot[1] - rt.pos_dot[1],
        re.pos_dot[2] - rt.pos_dot[2],
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn f_matrix_matches_finite_differences(
        c_b_n in arb_c_b_n(),
        v_n in arb_vec3::<N>(30.0),
        lat in -80f64..80.0,
        h in -200f64..5000.0,
        w in arb_vec3::<B>(0.5),
        f in arb_vec3::<B>(12.0),
        simplified in any::<bool>(),
    ) {
        let m = if simplified { DynamicsModel::PaperSimplified } else { DynamicsModel::Full };
        let truth = NavState { c_b_n, v_n, pos: Geodetic::from_degrees(lat, 20.0, h) };
        let fm = f_matrix(&truth, &f, m);
        // Perturbation size per state, chosen so the linear term dominates round-off.
        let scale = [1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2, 1e-6, 1e-6, 10.0, 1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2];
        let mut fd = nalgebra::SMatrix::<f64, 9, 15>::zeros();
        for j in 0..idx::N {
            let mut dx = [0.0; 15];
            dx[j] = scale[j];
            let rp = error_rate(&truth, &w, &f, m, &dx);
            dx[j] = -scale[j];
            let rm = error_rate(&truth, &w, &f, m, &dx);
            for i in 0..9 {
                fd[(i, j)] = (rp[i] - rm[i]) / (2.0 * scale[j]);
            }
        }
        // Per entry: relative 1e-6, with a floor at the round-off level of
        // the rate being differenced (mag_i · 16 eps / step), far below the
        // smallest physical entry (v/R² ≈ 1e-12 per metre of height).
        let rt = nav_derivative(&truth, &w, &f, m);
        for i in 0..9 {
            let mag = match i {
                0..3 => 1.0,
                3..6 => f.norm() + 10.0,
                6 | 7 => rt.pos_dot[i - 6].abs() + 1e-7,
                _ => v_n.norm() + 1.0,
            };
            for j in 0..idx::N {
                let tol = 1e-6 * fm[(i, j)].abs() + 16.0 * f64::EPSILON * mag / scale[j];
                prop_assert!((fd[(i, j)] - fm[(i, j)]).abs() <= tol,
                    "F[{i},{j}] ({m:?}): analytic {:e} fd {:e} tol {tol:e}", fm[(i, j)], fd[(i, j)]);
            }
        }
        // Bias rows are zero (constant biases, eq. 8).
        for i in 9..15 {
            for j in 0..15 {
                prop_assert_eq!(fm[(i, j)], 0.0);
            }
        }
    }
}
