//! proptest strategies for the odometer's calibration states (feature
//! `proptest`), so that downstream crates write property tests over the same
//! distributions: parameter triples `[k αz αx]`, whole installations
//! ([`OdometerModel`]) and the indistinguishable sets of Theorem 1.
//!
//! Every strategy keeps `|cos αx|` away from zero: at `αx = ±π/2` the forward
//! axis is vertical, the set has more than four members and the small-angle
//! prior is ambiguous, so a property that holds for the four-member set would
//! fail there for a reason unrelated to the code under test.
//!
//! ```
//! use odoins_odometer::resolve_by_small_angle_prior;
//! use odoins_odometer::strategies::arb_set_from_any_member;
//! use proptest::prelude::*;
//! use proptest::test_runner::TestRunner;
//!
//! // Remark 2: whichever member a calibration converges to, the prior recovers the truth.
//! TestRunner::default()
//!     .run(&arb_set_from_any_member(30f64.to_radians()), |(truth, set)| {
//!         let pick = resolve_by_small_angle_prior(&set).expect("one member is small");
//!         prop_assert!((pick.k - truth.k).abs() < 1e-12);
//!         prop_assert!((pick.alpha_z_rad - truth.alpha_z_rad).abs() < 1e-12);
//!         prop_assert!((pick.alpha_x_rad - truth.alpha_x_rad).abs() < 1e-12);
//!         Ok(())
//!     })
//!     .expect("the prior resolves every set");
//! ```

use core::f64::consts::{FRAC_PI_2, PI};

use odoins_attitude::MountingAngles;
use odoins_attitude::frame::B;
use odoins_attitude::strategies::arb_vec3;
use proptest::prelude::*;

use crate::indistinguishable::{OdometerTriple, indistinguishable_set, wrap_pi};
use crate::model::OdometerModel;

/// Smallest `|cos αx|` any strategy here produces (αx at most about 87° from
/// the forward axis, see the module documentation).
pub const MIN_COS_ALPHA_X: f64 = 0.05;

/// Largest angle (rad) the small-angle strategies accept: the prior needs
/// `|α| < π/2` strictly, and [`MIN_COS_ALPHA_X`] bounds αx further.
pub const MAX_SMALL_ANGLE_RAD: f64 = FRAC_PI_2 - 0.06;

/// Odometer scale factors `k` in `[0.5, 1.5]` (positive: the odometer reads
/// forward motion as positive).
pub fn arb_scale_factor() -> impl Strategy<Value = f64> {
    0.5f64..=1.5
}

/// Any triple `[k αz αx]`: `|k|` in `[0.5, 1.5]` of either sign, αz and αx
/// over the whole circle, wrapped to (−π, π] as [`OdometerTriple`] documents,
/// with `|cos αx| ≥` [`MIN_COS_ALPHA_X`]. Roughly a quarter of these satisfy
/// the small-angle prior.
pub fn arb_triple() -> impl Strategy<Value = OdometerTriple> {
    (prop_oneof![0.5f64..=1.5, -1.5f64..=-0.5], -PI..PI, -PI..PI)
        .prop_filter("αx away from ±π/2", |(_, _, ax)| {
            ax.cos().abs() >= MIN_COS_ALPHA_X
        })
        .prop_map(|(k, az, ax)| OdometerTriple {
            k,
            alpha_z_rad: wrap_pi(az),
            alpha_x_rad: wrap_pi(ax),
        })
}

/// Triples that satisfy remark 2's prior: `k` from [`arb_scale_factor`],
/// `|αz|, |αx| ≤ max_angle_rad` (clamped to [`MAX_SMALL_ANGLE_RAD`]).
pub fn arb_small_angle_triple(max_angle_rad: f64) -> impl Strategy<Value = OdometerTriple> {
    let a = max_angle_rad.abs().min(MAX_SMALL_ANGLE_RAD);
    (arb_scale_factor(), -a..=a, -a..=a).prop_map(|(k, az, ax)| OdometerTriple {
        k,
        alpha_z_rad: az,
        alpha_x_rad: ax,
    })
}

/// Mounting angles `[αx αy αz]` each in `[−max_angle_rad, max_angle_rad]`
/// (αx clamped to [`MAX_SMALL_ANGLE_RAD`]).
pub fn arb_mounting(max_angle_rad: f64) -> impl Strategy<Value = MountingAngles> {
    let a = max_angle_rad.abs();
    let ax = a.min(MAX_SMALL_ANGLE_RAD);
    (-ax..=ax, -a..=a, -a..=a).prop_map(|(x, y, z)| MountingAngles {
        alpha_x_rad: x,
        alpha_y_rad: y,
        alpha_z_rad: z,
    })
}

/// Installations: `k` from [`arb_scale_factor`], mounting from
/// [`arb_mounting`]`(max_angle_rad)`, lever arm components in
/// `[−max_lever_arm_m, max_lever_arm_m]`.
pub fn arb_odometer_model(
    max_angle_rad: f64,
    max_lever_arm_m: f64,
) -> impl Strategy<Value = OdometerModel> {
    (
        arb_scale_factor(),
        arb_mounting(max_angle_rad),
        arb_vec3::<B>(max_lever_arm_m),
    )
        .prop_map(|(k, mounting, lever_arm_b)| OdometerModel {
            k,
            mounting,
            lever_arm_b,
        })
}

/// The indistinguishable set of a triple from [`arb_triple`]; member 0 is that
/// triple, as [`indistinguishable_set`] returns it.
pub fn arb_indistinguishable_set() -> impl Strategy<Value = [OdometerTriple; 4]> {
    arb_triple().prop_map(|t| indistinguishable_set(t.k, &t.mounting(0.0)))
}

/// `(truth, set)`: a truth from [`arb_small_angle_triple`]`(max_angle_rad)`
/// and its indistinguishable set as computed from a randomly chosen member, so
/// the truth sits at any position of the set (what a calibration that may
/// converge to any member hands to [`crate::resolve_by_small_angle_prior`]).
pub fn arb_set_from_any_member(
    max_angle_rad: f64,
) -> impl Strategy<Value = (OdometerTriple, [OdometerTriple; 4])> {
    (arb_small_angle_triple(max_angle_rad), 0usize..4).prop_map(|(truth, i)| {
        let start = indistinguishable_set(truth.k, &truth.mounting(0.0))[i];
        (truth, indistinguishable_set(start.k, &start.mounting(0.0)))
    })
}

#[cfg(test)]
mod tests {
    use odoins_attitude::strategies::arb_c_b_n;

    use super::*;
    use crate::resolve_by_small_angle_prior;

    fn same_triple(a: &OdometerTriple, b: &OdometerTriple) -> bool {
        (a.k - b.k).abs() < 1e-12
            && wrap_pi(a.alpha_z_rad - b.alpha_z_rad).abs() < 1e-12
            && wrap_pi(a.alpha_x_rad - b.alpha_x_rad).abs() < 1e-12
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        #[test]
        fn triples_stay_in_their_documented_ranges(t in arb_triple(), s in arb_small_angle_triple(10.0)) {
            prop_assert!((0.5..=1.5).contains(&t.k.abs()), "{t:?}");
            for a in [t.alpha_z_rad, t.alpha_x_rad] {
                prop_assert!(a > -PI && a <= PI, "{t:?}");
            }
            prop_assert!(t.alpha_x_rad.cos().abs() >= MIN_COS_ALPHA_X, "{t:?}");
            // An oversized bound is clamped so the prior still holds strictly.
            prop_assert!(s.satisfies_small_angle_prior(), "{s:?}");
            prop_assert!(s.alpha_x_rad.abs() <= MAX_SMALL_ANGLE_RAD, "{s:?}");
        }

        #[test]
        fn a_generated_set_is_the_set_of_each_of_its_members(set in arb_indistinguishable_set()) {
            for (i, m) in set.iter().enumerate() {
                let again = indistinguishable_set(m.k, &m.mounting(0.0));
                for t in &again {
                    prop_assert!(
                        set.iter().any(|s| same_triple(s, t)),
                        "member {i} {m:?} generates {t:?}, not in {set:?}"
                    );
                }
            }
            // At most one member satisfies the prior (none when k·u points backwards).
            let small = set.iter().filter(|t| t.satisfies_small_angle_prior()).count();
            prop_assert!(small <= 1, "{small} small members in {set:?}");
        }

        #[test]
        fn members_of_a_generated_set_predict_identical_readings(
            set in arb_indistinguishable_set(),
            c_b_n in arb_c_b_n(),
            s_mps in 0.5f64..30.0,
            alpha_y_rad in -PI..PI,
        ) {
            // An NHC-consistent drive of the member-0 installation, without lever-arm motion.
            let truth = set[0];
            let v_b = truth.mounting(alpha_y_rad).forward_axis_b() * s_mps;
            let v_n = c_b_n * v_b;
            let reading = |t: &OdometerTriple| OdometerModel {
                k: t.k,
                mounting: t.mounting(alpha_y_rad),
                lever_arm_b: odoins_attitude::Vec3::zeros(),
            }
            .predict_y_m(&c_b_n, &v_n, &odoins_attitude::Vec3::zeros())
            .into_vector();
            let y0 = reading(&truth);
            prop_assert!((y0 - nalgebra::Vector3::new(0.0, s_mps / truth.k, 0.0)).norm() < 1e-9);
            for t in &set[1..] {
                let y = reading(t);
                prop_assert!((y - y0).norm() < 1e-9 * y0.norm(), "{t:?}: {y} vs {y0}");
            }
        }

        #[test]
        fn the_prior_recovers_the_truth_from_any_member((truth, set) in arb_set_from_any_member(1.2)) {
            let pick = resolve_by_small_angle_prior(&set).expect("exactly one small member");
            prop_assert!(same_triple(&pick, &truth), "{pick:?} vs {truth:?} in {set:?}");
        }

        #[test]
        fn models_respect_their_bounds(m in arb_odometer_model(0.2, 3.0)) {
            prop_assert!((0.5..=1.5).contains(&m.k));
            for a in [m.mounting.alpha_x_rad, m.mounting.alpha_y_rad, m.mounting.alpha_z_rad] {
                prop_assert!(a.abs() <= 0.2);
            }
            prop_assert!(m.lever_arm_b.to_array().iter().all(|c| c.abs() <= 3.0));
        }
    }
}
