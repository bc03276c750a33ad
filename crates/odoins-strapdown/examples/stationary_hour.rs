//! A stationary strapdown INS left to navigate on its own for one hour.
//!
//! Two runs from the same exact IMU increments (a vehicle parked near Harbin,
//! heading 30°, 100 Hz):
//!
//! 1. started at the true attitude: the mechanization must stay at rest, so
//!    any drift is the algorithm's own error;
//! 2. started with a 1′ tilt: the classic Schuler oscillation, a horizontal
//!    velocity error of amplitude `φ √(g R)` (about 2.3 m/s) and a position
//!    error that peaks at `2 φ R` (about 3.7 km) half a Schuler period
//!    (84.4 min) after the start.
//!
//! The height is held at its known value in the second run (height aiding), as
//! the free vertical channel of an INS is unstable; the program shows what it
//! does when left free. It checks both runs against the figures above and
//! exits non-zero when a check fails. Run it with
//! `cargo run --release -p odoins-strapdown --example stationary_hour`.

use std::process::ExitCode;

use odoins_attitude::{Dcm, NavAttitude, RAD_PER_ARCMIN, RAD_PER_ARCSEC, Vec3, frame::N};
use odoins_strapdown::earth::{
    earth_rate_n, gravity_n, meridian_radius_m, normal_gravity_mps2, transverse_radius_m,
};
use odoins_strapdown::{
    Geodetic, ImuIncrement, MechanizationConfig, NavState, SampleInterval, Strapdown,
};

const RATE_HZ: f64 = 100.0;
const DURATION_S: f64 = 3600.0;

/// Horizontal distance (m) between two nearby positions, on the local radii.
fn horizontal_offset_m(a: &Geodetic, b: &Geodetic) -> f64 {
    let north = (a.lat_rad - b.lat_rad) * (meridian_radius_m(b.lat_rad) + b.height_m);
    let east =
        (a.lon_rad - b.lon_rad) * (transverse_radius_m(b.lat_rad) + b.height_m) * b.lat_rad.cos();
    north.hypot(east)
}

struct Run {
    final_state: NavState,
    peak_velocity_mps: f64,
    peak_offset_m: f64,
    peak_offset_at_s: f64,
}

/// Navigates for [`DURATION_S`]. With `hold_height` the vertical channel is
/// clamped to the known height after every step, as a land INS with height
/// aiding would; free, it diverges (e-folding time `√(R/2g)` ≈ 570 s).
fn navigate(
    start: NavState,
    truth_pos: &Geodetic,
    inc: &ImuIncrement,
    dt: SampleInterval,
    hold_height: bool,
) -> Run {
    let mut ins = Strapdown::new(start, dt, MechanizationConfig::full());
    let steps = (DURATION_S * RATE_HZ).round() as u64;
    let mut run = Run {
        final_state: start,
        peak_velocity_mps: 0.0,
        peak_offset_m: 0.0,
        peak_offset_at_s: 0.0,
    };
    for _ in 0..steps {
        ins.step(inc);
        if hold_height {
            let s = ins.state_mut();
            s.pos.height_m = truth_pos.height_m;
            s.v_n = Vec3::new(s.v_n.x(), s.v_n.y(), 0.0);
        }
        let s = ins.state();
        let v_h = s.v_n.x().hypot(s.v_n.y());
        run.peak_velocity_mps = run.peak_velocity_mps.max(v_h);
        let d = horizontal_offset_m(&s.pos, truth_pos);
        if d > run.peak_offset_m {
            run.peak_offset_m = d;
            run.peak_offset_at_s = ins.time_s();
        }
    }
    run.final_state = *ins.state();
    run
}

fn main() -> ExitCode {
    let pos = Geodetic::from_degrees(45.75, 126.63, 150.0);
    let truth = NavAttitude::level_with_heading(30f64.to_radians());
    let c_b_n = truth.to_dcm();
    let dt = SampleInterval::from_hz(RATE_HZ).expect("a positive rate");
    // At rest the body turns with the Earth and feels the reaction to gravity;
    // both are constant in the body frame, so rate × dt is the exact increment.
    let c_n_b = c_b_n.transpose();
    let inc = ImuIncrement {
        dtheta_b: (c_n_b * earth_rate_n(pos.lat_rad)) * dt.seconds(),
        dv_b: (c_n_b * (-gravity_n(&pos))) * dt.seconds(),
    };
    let at_rest = NavState {
        c_b_n,
        v_n: Vec3::zeros(),
        pos,
    };

    let mut failures = Vec::new();
    let mut check = |ok: bool, what: String| {
        println!("  [{}] {what}", if ok { "ok" } else { "FAIL" });
        if !ok {
            failures.push(what);
        }
    };

    println!("stationary INS, {DURATION_S} s at {RATE_HZ} Hz, lat 45.75°, heading 30°");
    println!("1. started at the true attitude");
    let exact = navigate(at_rest, &pos, &inc, dt, false);
    let att_drift_rad = exact.final_state.c_b_n.angle_to(&c_b_n);
    check(
        exact.peak_offset_m < 1e-3,
        format!("horizontal drift {:.2e} m (< 1 mm)", exact.peak_offset_m),
    );
    check(
        exact.peak_velocity_mps < 1e-6,
        format!(
            "horizontal velocity {:.2e} m/s (< 1e-6)",
            exact.peak_velocity_mps
        ),
    );
    check(
        att_drift_rad < 1e-3 * RAD_PER_ARCSEC,
        format!(
            "attitude drift {:.2e} arcsec (< 0.001)",
            att_drift_rad / RAD_PER_ARCSEC
        ),
    );
    println!(
        "  height {:+.2e} m (vertical channel free)",
        exact.final_state.pos.height_m - pos.height_m
    );

    println!("2. started with a 1′ tilt (rotation about north), height held");
    let tilt_rad = RAD_PER_ARCMIN;
    let tilted = NavState {
        c_b_n: Dcm::<N, N>::from_rotation_vector(&nalgebra::Vector3::new(0.0, tilt_rad, 0.0))
            * c_b_n,
        ..at_rest
    };
    let schuler = navigate(tilted, &pos, &inc, dt, true);
    let free = navigate(tilted, &pos, &inc, dt, false);
    let g = normal_gravity_mps2(&pos);
    let r = (meridian_radius_m(pos.lat_rad) * transverse_radius_m(pos.lat_rad)).sqrt();
    let omega_s = (g / r).sqrt();
    let v_amp = tilt_rad * (g * r).sqrt();
    let d_peak = 2.0 * tilt_rad * r;
    let t_half = std::f64::consts::PI / omega_s;
    println!(
        "  Schuler period {:.1} min; expected peaks {v_amp:.3} m/s and {d_peak:.0} m at {:.1} min",
        2.0 * t_half / 60.0,
        t_half / 60.0
    );
    check(
        (schuler.peak_velocity_mps / v_amp - 1.0).abs() < 0.01,
        format!(
            "peak velocity error {:.3} m/s (within 1 % of φ√(gR))",
            schuler.peak_velocity_mps
        ),
    );
    check(
        (schuler.peak_offset_m / d_peak - 1.0).abs() < 0.01,
        format!(
            "peak position error {:.0} m (within 1 % of 2φR)",
            schuler.peak_offset_m
        ),
    );
    check(
        (schuler.peak_offset_at_s - t_half).abs() < 30.0,
        format!(
            "reached at {:.1} min (within 30 s of half a Schuler period)",
            schuler.peak_offset_at_s / 60.0
        ),
    );
    println!(
        "  the same run with a free vertical channel ends {:+.0} m off in height: the Coriolis term of the \
         Schuler velocity drives the unstable vertical loop",
        free.final_state.pos.height_m - pos.height_m
    );

    if failures.is_empty() {
        println!("all checks passed");
        ExitCode::SUCCESS
    } else {
        eprintln!("{} check(s) failed", failures.len());
        ExitCode::FAILURE
    }
}
