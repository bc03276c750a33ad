//! Finite-difference checks of every Jacobian of eq. (6).

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::strategies::{arb_c_b_n, arb_vec3};
use odoins_attitude::{Dcm, MountingAngles, Vec3};
use proptest::prelude::*;

use crate::OdometerModel;

const H: f64 = 1e-6;

fn arb_model() -> impl Strategy<Value = OdometerModel> {
    (
        0.5f64..1.5,
        -1.2f64..1.2,
        -3.0f64..3.0,
        -3.0f64..3.0,
        arb_vec3::<B>(5.0),
    )
        .prop_map(|(k, ax, ay, az, l)| OdometerModel {
            k,
            mounting: MountingAngles {
                alpha_x_rad: ax,
                alpha_y_rad: ay,
                alpha_z_rad: az,
            },
            lever_arm_b: l,
        })
}

/// Central difference of `f` along each of 3 directions, as matrix columns.
fn fd3(f: impl Fn(&Vector3<f64>) -> Vector3<f64>) -> Matrix3<f64> {
    let mut j = Matrix3::zeros();
    for c in 0..3 {
        let mut d = Vector3::zeros();
        d[c] = H;
        j.set_column(c, &((f(&d) - f(&-d)) / (2.0 * H)));
    }
    j
}
fn fd1(f: impl Fn(f64) -> Vector3<f64>) -> Vector3<f64> {
    (f(H) - f(-H)) / (2.0 * H)
}

fn assert_close_m(name: &str, got: &Matrix3<f64>, want: &Matrix3<f64>, scale: f64) {
    let err = (got - want).abs().max();
    assert!(
        err <= 1e-6 * scale.max(1.0),
        "{name}: analytic {got} vs finite difference {want} (max err {err:e})"
    );
}
fn assert_close_v(name: &str, got: &Vector3<f64>, want: &Vector3<f64>, scale: f64) {
    let err = (got - want).abs().max();
    assert!(
        err <= 1e-6 * scale.max(1.0),
        "{name}: analytic {got} vs finite difference {want} (max err {err:e})"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn jacobians_match_central_differences(
        m in arb_model(),
        c_b_n in arb_c_b_n(),
        v_n in arb_vec3::<N>(30.0),
        w in arb_vec3::<B>(1.0),
    ) {
        let j = m.jacobians(&c_b_n, &v_n, &w);
        let y = |m: &OdometerModel, c: &Dcm<B, N>, v: &Vec3<N>, w: &Vec3<B>| {
            m.predict_y_m(c, v, w).into_vector()
        };
        let scale = v_n.norm() + w.norm() * m.lever_arm_b.norm();

        // φ: the perturbed attitude is exp(−[φ×]) C_b^n, first order (I − [φ×]) C_b^n.
        let d_phi = fd3(|p| {
            let c = Dcm::<N, N>::from_rotation_vector(&-p) * c_b_n;
            y(&m, &c, &v_n, &w)
        });
        assert_close_m("d_phi_n", &j.d_phi_n, &d_phi, scale);
        let d_v = fd3(|d| y(&m, &c_b_n, &(v_n + Vec3::from_vector(*d)), &w));
        assert_close_m("d_v_n", &j.d_v_n, &d_v, scale);
        let d_w = fd3(|d| y(&m, &c_b_n, &v_n, &(w + Vec3::from_vector(*d))));
        assert_close_m("d_omega_nb_b", &j.d_omega_nb_b, &d_w, scale);
        assert_close_m("d_gyro_bias", &j.d_gyro_bias(), &-d_w, scale);
        let d_l = fd3(|d| {
            let mut m2 = m;
            m2.lever_arm_b = m.lever_arm_b + Vec3::from_vector(*d);
            y(&m2, &c_b_n, &v_n, &w)
        });
        assert_close_m("d_lever_arm_b", &j.d_lever_arm_b, &d_l, scale);
        let d_k = fd1(|d| {
            let mut m2 = m;
            m2.k += d;
            y(&m2, &c_b_n, &v_n, &w)
        });
        assert_close_v("d_k", &j.d_k, &d_k, scale);
        let with_angle = |i: usize, d: f64| {
            let mut m2 = m;
            match i {
                0 => m2.mounting.alpha_x_rad += d,
                1 => m2.mounting.alpha_y_rad += d,
                _ => m2.mounting.alpha_z_rad += d,
            }
            y(&m2, &c_b_n, &v_n, &w)
        };
        assert_close_v("d_alpha_x", &j.d_alpha_x, &fd1(|d| with_angle(0, d)), scale);
        assert_close_v("d_alpha_y", &j.d_alpha_y, &fd1(|d| with_angle(1, d)), scale);
        assert_close_v("d_alpha_z", &j.d_alpha_z, &fd1(|d| with_angle(2, d)), scale);
    }
}

#[test]
fn alpha_y_jacobian_vanishes_only_on_the_nhc_manifold() {
    let m = OdometerModel {
        k: 1.002,
        mounting: MountingAngles {
            alpha_x_rad: 0.1,
            alpha_y_rad: 0.4,
            alpha_z_rad: -0.2,
        },
        lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
    };
    let c_b_n = Dcm::<B, N>::identity();
    // NHC-consistent: v_Q^b along the odometer forward axis, ω = 0.
    let v_n = c_b_n * (m.mounting.forward_axis_b() * 12.0);
    let j = m.jacobians(&c_b_n, &v_n, &Vec3::zeros());
    assert!(j.d_alpha_y.norm() < 1e-12, "{}", j.d_alpha_y);
    // A side-slip makes αy visible in the NHC channels.
    let j = m.jacobians(&c_b_n, &(v_n + Vec3::new(0.5, 0.0, 0.0)), &Vec3::zeros());
    assert!(j.d_alpha_y.norm() > 0.1, "{}", j.d_alpha_y);
}
