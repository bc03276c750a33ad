//! Attitude of a parked vehicle from two vector pairs (the paper's Lemma 1):
//! the IMU measures gravity's reaction and the Earth's rotation in its body
//! frame, both are known in the East-North-Up frame, and TRIAD or Wahba's
//! least squares turn the pairs into `C_b^n`.
//!
//! The program aligns an IMU at 45.75° N (pitch 2°, roll −1°, heading 30°)
//! from exact measurements, then with a 0.01 °/h east gyro bias and a 100 µg
//! north accelerometer bias, and checks the errors against the closed forms
//! of analytic alignment: heading `atan(ε_E / (Ω cos L))`, tilt
//! `atan(∇_N / g)`. Exits non-zero when a check fails. Run it with
//! `cargo run -p odoins-attitude --example parked_alignment`.

use std::process::ExitCode;

use odoins_attitude::frame::{B, N};
use odoins_attitude::{
    AttitudeError, Dcm, NavAttitude, RAD_PER_ARCMIN, Vec3, VectorPair, triad, wahba,
};

/// Earth rotation rate (rad/s), WGS-84.
const OMEGA_IE_RADPS: f64 = 7.292_115e-5;
/// Gravity magnitude used for the example (m/s²); only directions matter here.
const G_MPS2: f64 = 9.806_65;
const RAD_PER_DEG_PER_H: f64 = core::f64::consts::PI / 180.0 / 3600.0;

/// Wraps an angle difference to (−π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI);
    w - core::f64::consts::PI
}

/// Pitch, roll and heading errors of an estimate (arcmin).
fn errors_arcmin(estimate: &Dcm<B, N>, truth: &NavAttitude) -> [f64; 3] {
    let e = NavAttitude::from_dcm(estimate);
    [
        wrap(e.pitch_rad - truth.pitch_rad) / RAD_PER_ARCMIN,
        wrap(e.roll_rad - truth.roll_rad) / RAD_PER_ARCMIN,
        wrap(e.heading_rad - truth.heading_rad) / RAD_PER_ARCMIN,
    ]
}

/// TRIAD trusting the accelerometer, and Wahba over the two measured
/// directions plus their cross product.
fn align(f_b: Vec3<B>, w_b: Vec3<B>, lat_rad: f64) -> Result<[Dcm<B, N>; 2], AttitudeError> {
    let up_n = Vec3::<N>::new(0.0, 0.0, G_MPS2);
    let w_n = Vec3::<N>::new(
        0.0,
        OMEGA_IE_RADPS * lat_rad.cos(),
        OMEGA_IE_RADPS * lat_rad.sin(),
    );
    let by_triad = triad(&f_b, &w_b, &up_n, &w_n)?;
    let unit = |v: Vec3<B>| v.try_normalize(0.0).ok_or(AttitudeError::CollinearVectors);
    let unit_n = |v: Vec3<N>| v.try_normalize(0.0).ok_or(AttitudeError::CollinearVectors);
    let pairs = [
        VectorPair {
            from: unit(f_b)?,
            to: unit_n(up_n)?,
            weight: 1.0,
        },
        VectorPair {
            from: unit(w_b)?,
            to: unit_n(w_n)?,
            weight: 1.0,
        },
        VectorPair {
            from: unit(f_b.cross(&w_b))?,
            to: unit_n(up_n.cross(&w_n))?,
            weight: 1.0,
        },
    ];
    Ok([by_triad, wahba(&pairs)?])
}

fn main() -> ExitCode {
    let lat_rad = 45.75f64.to_radians();
    let truth = NavAttitude {
        pitch_rad: 2f64.to_radians(),
        roll_rad: (-1f64).to_radians(),
        heading_rad: 30f64.to_radians(),
    };
    let c_n_b = truth.to_dcm().transpose();
    let f_n = Vec3::<N>::new(0.0, 0.0, G_MPS2);
    let w_n = Vec3::<N>::new(
        0.0,
        OMEGA_IE_RADPS * lat_rad.cos(),
        OMEGA_IE_RADPS * lat_rad.sin(),
    );
    let eps_e_radps = 0.01 * RAD_PER_DEG_PER_H;
    let nabla_n_mps2 = 100e-6 * G_MPS2;

    let cases = [
        ("exact", Vec3::zeros(), Vec3::zeros()),
        (
            "0.01 °/h east gyro bias",
            Vec3::<N>::zeros(),
            Vec3::<N>::new(eps_e_radps, 0.0, 0.0),
        ),
        (
            "100 µg north accel bias",
            Vec3::<N>::new(0.0, nabla_n_mps2, 0.0),
            Vec3::<N>::zeros(),
        ),
    ];
    let mut results = Vec::new();
    println!("parked at 45.75° N, truth pitch 2°, roll −1°, heading 30°; errors in arcmin");
    println!(
        "{:<26} {:>8} {:>9} {:>9} {:>9}",
        "case", "method", "pitch", "roll", "heading"
    );
    for (name, df_n, dw_n) in cases {
        let f_b = c_n_b * (f_n + df_n);
        let w_b = c_n_b * (w_n + dw_n);
        let [by_triad, by_wahba] = match align(f_b, w_b, lat_rad) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{name}: {e}");
                return ExitCode::FAILURE;
            }
        };
        for (method, c) in [("TRIAD", &by_triad), ("Wahba", &by_wahba)] {
            let [p, r, h] = errors_arcmin(c, &truth);
            println!("{name:<26} {method:>8} {p:>9.4} {r:>9.4} {h:>9.4}");
        }
        results.push((by_triad, by_wahba));
    }

    let mut failures = 0;
    let mut check = |ok: bool, what: String| {
        println!("  [{}] {what}", if ok { "ok" } else { "FAIL" });
        failures += usize::from(!ok);
    };
    let c_b_n = truth.to_dcm();
    let (exact_triad, exact_wahba) = &results[0];
    check(
        exact_triad.angle_to(&c_b_n) < 1e-12 && exact_wahba.angle_to(&c_b_n) < 1e-12,
        "exact measurements give the true attitude (both methods, < 1e-12 rad)".to_string(),
    );
    let want_heading = (eps_e_radps / (OMEGA_IE_RADPS * lat_rad.cos())).atan();
    let [p, r, h] = errors_arcmin(&results[1].0, &truth);
    check(
        (h.abs() * RAD_PER_ARCMIN / want_heading - 1.0).abs() < 1e-9 && p.abs().max(r.abs()) < 1e-9,
        format!(
            "the gyro bias turns only the heading, by atan(ε/(Ω cos L)) = {:.4}′",
            want_heading / RAD_PER_ARCMIN
        ),
    );
    let want_tilt = (nabla_n_mps2 / G_MPS2).atan();
    let up_b_true = c_n_b * Vec3::<N>::new(0.0, 0.0, 1.0);
    let up_b_est = results[2].0.transpose() * Vec3::<N>::new(0.0, 0.0, 1.0);
    let tilt = up_b_true
        .cross(&up_b_est)
        .norm()
        .atan2(up_b_true.dot(&up_b_est));
    check(
        (tilt / want_tilt - 1.0).abs() < 1e-9,
        format!(
            "the accelerometer bias tilts the vertical by atan(∇/g) = {:.4}′",
            want_tilt / RAD_PER_ARCMIN
        ),
    );

    if failures == 0 {
        println!("all checks passed");
        ExitCode::SUCCESS
    } else {
        eprintln!("{failures} check(s) failed");
        ExitCode::FAILURE
    }
}
