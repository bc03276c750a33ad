//! Integration tests: odometer. Theorem 1's indistinguishable set, through the
//! FULL measurement model of eq. (6).

use core::f64::consts::PI;
use odoins_attitude::RAD_PER_ARCMIN;

use nalgebra::Vector3;
use odoins_attitude::frame::{B, N};
use odoins_attitude::strategies::{arb_c_b_n, arb_vec3};
use odoins_attitude::{Dcm, MountingAngles, Vec3};
use odoins_odometer::{
    OdometerModel, OdometerTriple, indistinguishable_set, resolve_by_small_angle_prior, wrap_pi,
};
use proptest::prelude::*;

/// A motion that obeys the non-holonomic constraint for `model`:
/// `C_n^b v^n + ω_nb^b × l^b = s·u(αx, αz)`.
fn nhc_velocity_n(
    model: &OdometerModel,
    c_b_n: &Dcm<B, N>,
    omega_nb_b: &Vec3<B>,
    s: f64,
) -> Vec3<N> {
    let v_q_b = model.mounting.forward_axis_b() * s;
    *c_b_n * (v_q_b - omega_nb_b.cross(&model.lever_arm_b))
}

fn with_triple(model: &OdometerModel, t: &OdometerTriple, alpha_y_rad: f64) -> OdometerModel {
    OdometerModel {
        k: t.k,
        mounting: t.mounting(alpha_y_rad),
        lever_arm_b: model.lever_arm_b,
    }
}

fn rel_diff(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / a.norm().max(b.norm()).max(1e-300)
}

fn arb_model() -> impl Strategy<Value = OdometerModel> {
    (
        prop_oneof![0.5f64..1.5, -1.5f64..-0.5],
        -PI..PI,
        -PI..PI,
        -PI..PI,
        arb_vec3::<B>(6.0),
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

/// The set printed in the paper after eq. (23), kept here only to show it is wrong.
fn paper_printed_set(k: f64, m: &MountingAngles) -> [OdometerTriple; 3] {
    let (ax, az) = (m.alpha_x_rad, m.alpha_z_rad);
    let t = |k, z: f64, x: f64| OdometerTriple {
        k,
        alpha_z_rad: wrap_pi(z),
        alpha_x_rad: wrap_pi(x),
    };
    [
        t(k, PI - az, PI + ax),
        t(-k, -az, PI + ax),
        t(-k, PI + az, ax),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_member_of_the_set_gives_identical_full_outputs(
        model in arb_model(),
        c_b_n in arb_c_b_n(),
        omega in arb_vec3::<B>(0.8),
        s in prop_oneof![-30.0f64..-0.5, 0.5f64..30.0],
        alpha_y_other in -PI..PI,
    ) {
        let v_n = nhc_velocity_n(&model, &c_b_n, &omega, s);
        let y0 = model.predict_y_m(&c_b_n, &v_n, &omega).into_vector();
        // The motion really is NHC-consistent: y = (s/k) e2.
        prop_assert!(rel_diff(&y0, &Vector3::new(0.0, s / model.k, 0.0)) < 1e-12, "y0 = {y0}");
        let set = indistinguishable_set(model.k, &model.mounting);
        for (i, t) in set.iter().enumerate() {
            // Every member, and with any αy.
            for ay in [model.mounting.alpha_y_rad, alpha_y_other] {
                let y = with_triple(&model, t, ay).predict_y_m(&c_b_n, &v_n, &omega).into_vector();
                prop_assert!(
                    rel_diff(&y, &y0) < 1e-12,
                    "member {i} {t:?} with αy = {ay}: y = {y} but y0 = {y0}"
                );
            }
        }
        // The members are genuinely different states (not the same point four times).
        for i in 0..4 {
            for j in (i + 1)..4 {
                let (a, b) = (set[i], set[j]);
                let d = (a.k - b.k).abs()
                    + wrap_pi(a.alpha_z_rad - b.alpha_z_rad).abs()
                    + wrap_pi(a.alpha_x_rad - b.alpha_x_rad).abs();
                prop_assert!(d > 1e-6, "members {i} and {j} coincide: {a:?} {b:?}");
            }
        }
    }

    #[test]
    fn alpha_y_never_changes_nhc_consistent_outputs(
        model in arb_model(),
        c_b_n in arb_c_b_n(),
        omega in arb_vec3::<B>(0.8),
        s in -30.0f64..30.0,
        alpha_y in -PI..PI,
    ) {
        let v_n = nhc_velocity_n(&model, &c_b_n, &omega, s);
        let y0 = model.predict_y_m(&c_b_n, &v_n, &omega).into_vector();
        let mut other = model;
        other.mounting.alpha_y_rad = alpha_y;
        let y = other.predict_y_m(&c_b_n, &v_n, &omega).into_vector();
        prop_assert!((y - y0).norm() <= 1e-12 * y0.norm().max(1.0), "y = {y}, y0 = {y0}");
        let h = model.jacobians(&c_b_n, &v_n, &omega);
        prop_assert!(h.d_alpha_y.norm() <= 1e-12 * y0.norm().max(1.0), "∂y/∂αy = {}", h.d_alpha_y);
    }

    #[test]
    fn a_skid_separates_every_pair_of_members(
        model in arb_model(),
        c_b_n in arb_c_b_n(),
        omega in arb_vec3::<B>(0.8),
        slip_b in arb_vec3::<B>(1.0),
    ) {
        prop_assume!(slip_b.norm() > 0.2);
        // Off the NHC manifold: v_Q^b has a component off the forward axis.
        let v_n = nhc_velocity_n(&model, &c_b_n, &omega, 10.0) + c_b_n * slip_b;
        let u = model.mounting.forward_axis_b();
        prop_assume!(slip_b.cross(&u).norm() > 0.1);
        let y0 = model.predict_y_m(&c_b_n, &v_n, &omega).into_vector();
        for t in &indistinguishable_set(model.k, &model.mounting)[1..] {
            let y = with_triple(&model, t, model.mounting.alpha_y_rad)
                .predict_y_m(&c_b_n, &v_n, &omega)
                .into_vector();
            prop_assert!(rel_diff(&y, &y0) > 1e-6, "{t:?} not separated by a skid: {y} vs {y0}");
        }
    }
}

#[test]
fn the_set_printed_after_eq23_does_not_reproduce_the_outputs() {
    // Table 1 values: k = 1.002, [αx αy αz] = [20 10 30]'.
    let model = OdometerModel {
        k: 1.002,
        mounting: MountingAngles {
            alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
            alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
        },
        lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
    };
    let c_b_n = odoins_attitude::NavAttitude {
        pitch_rad: 0.05,
        roll_rad: -0.02,
        heading_rad: 1.0,
    }
    .to_dcm();
    let omega = Vec3::<B>::new(0.01, -0.02, 0.2);
    let v_n = nhc_velocity_n(&model, &c_b_n, &omega, 15.0);
    let y0 = model.predict_y_m(&c_b_n, &v_n, &omega).into_vector();
    for t in paper_printed_set(model.k, &model.mounting) {
        let y = with_triple(&model, &t, model.mounting.alpha_y_rad)
            .predict_y_m(&c_b_n, &v_n, &omega)
            .into_vector();
        // 15 m/s with arcminute-size angle errors: differences of order 15·2·αx ≈ 0.17 m/s.
        assert!(
            (y - y0).norm() > 1e-2,
            "printed member {t:?} unexpectedly reproduces y0: {y} vs {y0}"
        );
    }
    // The corrected set does reproduce it.
    for t in indistinguishable_set(model.k, &model.mounting) {
        let y = with_triple(&model, &t, 0.3)
            .predict_y_m(&c_b_n, &v_n, &omega)
            .into_vector();
        assert!((y - y0).norm() < 1e-12, "{t:?}: {y} vs {y0}");
    }
}

#[test]
fn small_angle_prior_recovers_the_truth_from_any_member() {
    let truth = MountingAngles {
        alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
        alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
        alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
    };
    let set = indistinguishable_set(1.002, &truth);
    for start in set {
        // The set is the same whichever member one starts from.
        let again = indistinguishable_set(start.k, &start.mounting(0.0));
        let pick = resolve_by_small_angle_prior(&again).expect("exactly one member is small");
        assert!((pick.k - 1.002).abs() < 1e-15, "{pick:?}");
        assert!(
            (pick.alpha_x_rad - truth.alpha_x_rad).abs() < 1e-12,
            "{pick:?}"
        );
        assert!(
            (pick.alpha_z_rad - truth.alpha_z_rad).abs() < 1e-12,
            "{pick:?}"
        );
    }
    // A backward-facing solution (k u with negative forward component) has no small-angle member with k > 0.
    let backward = indistinguishable_set(
        1.0,
        &MountingAngles {
            alpha_x_rad: 0.1,
            alpha_y_rad: 0.0,
            alpha_z_rad: 3.0,
        },
    );
    assert_eq!(
        resolve_by_small_angle_prior(&backward),
        Err(odoins_odometer::OdometerError::PriorNotUnique { matching: 0 })
    );
    let err = resolve_by_small_angle_prior(&indistinguishable_set(
        1.0,
        &MountingAngles {
            alpha_x_rad: 0.1,
            alpha_y_rad: 0.0,
            alpha_z_rad: PI / 2.0,
        },
    ));
    assert!(err.is_err(), "αz = π/2 is ambiguous: {err:?}");
}
