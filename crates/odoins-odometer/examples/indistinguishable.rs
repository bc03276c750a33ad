//! The indistinguishable set of the paper's odometer installation (Table 1:
//! `k = 1.002`, `[αx αy αz] = [20′ 10′ 30′]`, `l^b = [2, 5, −0.5]` m).
//!
//! Prints the four triples `[k αz αx]` that no drive obeying the
//! non-holonomic constraint can tell apart, shows that each predicts the same
//! reading for a turning, climbing vehicle, that a skid or a bump separates them, and
//! that remark 2's small-angle prior keeps the true one. Exits non-zero when
//! any of that fails. Run it with
//! `cargo run -p odoins-odometer --example indistinguishable`.

use std::process::ExitCode;

use nalgebra::Vector3;
use odoins_attitude::frame::{B, N};
use odoins_attitude::{MountingAngles, NavAttitude, RAD_PER_ARCMIN, Vec3};
use odoins_odometer::{
    OdometerModel, OdometerTriple, indistinguishable_set, resolve_by_small_angle_prior,
};

/// The installation with one member's `[k αz αx]` and the true αy and lever arm.
fn with_triple(model: &OdometerModel, t: &OdometerTriple) -> OdometerModel {
    OdometerModel {
        k: t.k,
        mounting: t.mounting(model.mounting.alpha_y_rad),
        lever_arm_b: model.lever_arm_b,
    }
}

fn main() -> ExitCode {
    let truth = OdometerModel {
        k: 1.002,
        mounting: MountingAngles {
            alpha_x_rad: 20.0 * RAD_PER_ARCMIN,
            alpha_y_rad: 10.0 * RAD_PER_ARCMIN,
            alpha_z_rad: 30.0 * RAD_PER_ARCMIN,
        },
        lever_arm_b: Vec3::new(2.0, 5.0, -0.5),
    };
    let set = indistinguishable_set(truth.k, &truth.mounting);

    // A vehicle climbing a 3° grade while turning right at 9°/s, 12 m/s at the
    // odometer: the IMU velocity that makes the odometer point Q slide neither
    // sideways nor vertically in the odometer frame.
    let c_b_n = NavAttitude {
        pitch_rad: 3f64.to_radians(),
        roll_rad: 0.5f64.to_radians(),
        heading_rad: 1.0,
    }
    .to_dcm();
    let omega_nb_b = Vec3::<B>::new(0.0, 0.0, -9f64.to_radians());
    let speed_q_mps = 12.0;
    let v_q_b = truth.mounting.forward_axis_b() * speed_q_mps;
    let v_n: Vec3<N> = c_b_n * (v_q_b - omega_nb_b.cross(&truth.lever_arm_b));
    // Off the constraint: a 0.3 m/s side skid, or a 0.1 m/s vertical slip (a bump).
    let side_n: Vec3<N> = v_n + c_b_n * Vec3::<B>::new(0.3, 0.0, 0.0);
    let bump_n: Vec3<N> = v_n + c_b_n * Vec3::<B>::new(0.0, 0.0, 0.1);

    let y = |m: &OdometerModel, v: &Vec3<N>| m.predict_y_m(&c_b_n, v, &omega_nb_b).into_vector();
    let y_true = y(&truth, &v_n);
    let y_true_side = y(&truth, &side_n);
    let y_true_bump = y(&truth, &bump_n);

    let mut failures = 0;
    let mut check = |ok: bool, what: String| {
        println!("  [{}] {what}", if ok { "ok" } else { "FAIL" });
        failures += usize::from(!ok);
    };

    println!(
        "odometer k = {}, mounting [αx αy αz] = [20′ 10′ 30′], lever arm [2 5 −0.5] m",
        truth.k
    );
    println!(
        "reading for a 12 m/s climbing right turn: {:.6} m/s",
        y_true[1]
    );
    println!(
        "Δy: each member's reading minus the truth's, for the turn, a side skid and a bump (m/s)"
    );
    println!("member        k     αz (deg)     αx (deg)     Δy NHC    Δy skid    Δy bump");
    let rows: Vec<[f64; 3]> = set
        .iter()
        .map(|t| {
            let m = with_triple(&truth, t);
            [
                (y(&m, &v_n) - y_true).norm(),
                (y(&m, &side_n) - y_true_side).norm(),
                (y(&m, &bump_n) - y_true_bump).norm(),
            ]
        })
        .collect();
    for (i, (t, [d_nhc, d_side, d_bump])) in set.iter().zip(&rows).enumerate() {
        println!(
            "{i:>6} {:>8.4} {:>12.4} {:>12.4} {d_nhc:>10.1e} {d_side:>10.1e} {d_bump:>10.1e}",
            t.k,
            t.alpha_z_rad.to_degrees(),
            t.alpha_x_rad.to_degrees()
        );
    }
    for (i, [d_nhc, d_side, d_bump]) in rows.iter().enumerate() {
        check(
            *d_nhc <= 1e-12 * y_true.norm(),
            format!("member {i} reproduces the NHC reading"),
        );
        // Breaking the constraint separates every other member, though not
        // always both ways: member 2 (k negated, the odometer frame turned half
        // a turn about its vertical axis) reads a side skid almost like the truth, and
        // member 3 a bump.
        if i > 0 {
            check(
                d_side.max(*d_bump) > 1e-2,
                format!("member {i} is told apart once the constraint is broken"),
            );
        }
    }
    // Member 0 is the truth; the NHC pseudo-measurements of the truth are zero.
    check(
        Vector3::new(y_true[0], 0.0, y_true[2]).norm() < 1e-12,
        "the true installation sees no side or vertical slip".to_string(),
    );
    check(
        (y_true[1] - speed_q_mps / truth.k).abs() < 1e-12,
        format!("it reads speed/k = {:.6} m/s", speed_q_mps / truth.k),
    );
    match resolve_by_small_angle_prior(&set) {
        Ok(pick) => check(
            pick == set[0],
            format!(
                "small-angle prior keeps k = {}, αz = {:.3}′, αx = {:.3}′",
                pick.k,
                pick.alpha_z_rad / RAD_PER_ARCMIN,
                pick.alpha_x_rad / RAD_PER_ARCMIN
            ),
        ),
        Err(e) => check(false, format!("small-angle prior: {e}")),
    }

    if failures == 0 {
        println!("all checks passed");
        ExitCode::SUCCESS
    } else {
        eprintln!("{failures} check(s) failed");
        ExitCode::FAILURE
    }
}
