//! GNSS fixes as the EKF's aiding: velocities (Doppler, or from positions) and
//! the course that gives the initial heading.

/// Least time (s) between the two fixes whose height difference gives a
/// vertical velocity: at 10 Hz a u-blox height is smooth over a second
/// (comma2k19: 0.09 m/s RMS against the reference over 1 s, 0.24 m/s over 0.1 s).
pub const GNSS_VERTICAL_WINDOW_S: f64 = 1.0;

/// Least time (s) between the two fixes whose position difference gives a
/// horizontal velocity, for a file without speed and course: a fix's time
/// stamp jitters (comma2k19: ±30 ms of arrival time against its UTC), which
/// over 1 s is 3 % of the speed along track (0.30 m/s RMS against the
/// reference) and over 2 s 0.11–0.13 m/s.
pub const GNSS_HORIZONTAL_WINDOW_S: f64 = 2.0;

/// GNSS aiding of one run (`align --gnss`), on the drive's time axis.
#[derive(Debug, Clone)]
pub struct GnssInput {
    /// The velocity fixes fast enough for a course over ground.
    pub fixes: Vec<odoins_filter::GnssVelocityFix>,
    /// Antenna lever arm in the body frame (m).
    pub lever_arm_b_m: [f64; 3],
    /// The first fix in the drive's span fast enough for a course: its time
    /// (s), course (rad, clockwise from north) and that course's 1σ (rad).
    pub first_course: Option<(f64, f64, f64)>,
    /// Position of the first fix (the location).
    pub location: odoins_strapdown::Geodetic,
    /// Time over which the fixes' errors are correlated (s, `[gnss]
    /// correlation_time_s`), for the timing estimate's σ.
    pub correlation_time_s: f64,
    /// Runs of fixes left out as a frozen output
    /// ([`crate::io::gnss::stale_runs`]), times on the drive's axis.
    pub stale: Vec<crate::io::gnss::StaleRun>,
}

/// The GNSS rows of a file as the filter's input: times moved onto the drive's
/// axis (`t0_s`: the drive's start on the files' time base), σ from the row
/// where given, else from `[gnss]`. `None` when no row lies within the drive.
pub fn gnss_input(
    rows: &[crate::io::gnss::GnssRow],
    t0_s: f64,
    duration_s: f64,
    toml: &crate::io::GnssToml,
) -> Option<GnssInput> {
    let sigma_speed = toml
        .speed_sigma_mps
        .unwrap_or(crate::io::DEFAULT_GNSS_SPEED_SIGMA_MPS);
    let sigma_course = toml
        .course_sigma_deg
        .unwrap_or(crate::io::DEFAULT_GNSS_COURSE_SIGMA_DEG)
        .to_radians();
    // A late timestamp moves back by the declared latency.
    let t0_s = t0_s + toml.delay_s.unwrap_or(0.0);
    let inside: Vec<crate::io::gnss::GnssRow> = rows
        .iter()
        .filter(|r| (0.0..=duration_s).contains(&(r.t_s - t0_s)))
        .copied()
        .collect();
    // A frozen output is left out before anything else sees it.
    let mut stale = crate::io::gnss::stale_runs(&inside);
    let mut keep = vec![true; inside.len()];
    for run in &mut stale {
        keep[run.first..run.end].fill(false);
        run.t_s = (run.t_s.0 - t0_s, run.t_s.1 - t0_s);
    }
    let inside: Vec<&crate::io::gnss::GnssRow> = inside
        .iter()
        .zip(&keep)
        .filter_map(|(r, k)| k.then_some(r))
        .collect();
    let first = *inside.first()?;
    // Fixes closer than the errors' correlation time are not independent: each
    // one's σ grows by √(τ / interval), so τ's worth of them weighs as one fix
    // (`[gnss] correlation_time_s`). The interval is the median of the rows'.
    let tau = toml
        .correlation_time_s
        .unwrap_or(crate::io::DEFAULT_GNSS_CORRELATION_TIME_S);
    let mut intervals: Vec<f64> = inside
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .filter(|d| *d > 0.0)
        .collect();
    intervals.sort_by(f64::total_cmp);
    let inflation = intervals
        .get(intervals.len() / 2)
        .map_or(1.0, |dt| (tau / dt).max(1.0).sqrt());
    let mut fixes = Vec::new();
    let mut first_course = None;
    for r in &inside {
        let Some((speed, course)) = r.speed_course else {
            continue;
        };
        if speed < odoins_filter::gnss::MIN_COURSE_SPEED_MPS {
            continue;
        }
        let ss = r.sigma_speed_course.0.unwrap_or(sigma_speed) * inflation;
        let sc = r.sigma_speed_course.1.unwrap_or(sigma_course) * inflation;
        let t = r.t_s - t0_s;
        first_course.get_or_insert((t, course, sc));
        fixes.push(odoins_filter::GnssVelocityFix::from_speed_course(
            t, speed, course, ss, sc,
        ));
    }
    // Vertical velocity from the heights of fixes about a second apart, in
    // windows that do not overlap (so their errors are not shared): with the
    // horizontal velocity it separates a pitch error (a vertical velocity
    // error while the car accelerates, f × φ) from a forward accelerometer bias.
    let sigma_vertical = toml
        .vertical_speed_sigma_mps
        .unwrap_or(crate::io::DEFAULT_GNSS_VERTICAL_SPEED_SIGMA_MPS);
    let mut anchor: &crate::io::gnss::GnssRow = first;
    for r in inside.iter().skip(1) {
        let dt = r.t_s - anchor.t_s;
        if dt >= GNSS_VERTICAL_WINDOW_S {
            fixes.push(odoins_filter::GnssVelocityFix::vertical(
                0.5 * (r.t_s + anchor.t_s) - t0_s,
                (r.height_m - anchor.height_m) / dt,
                sigma_vertical,
            ));
            anchor = *r;
        }
    }
    if inside.iter().all(|r| r.speed_course.is_none()) {
        let sigma = toml
            .position_velocity_sigma_mps
            .unwrap_or(crate::io::DEFAULT_GNSS_POSITION_VELOCITY_SIGMA_MPS);
        for fix in velocities_from_positions(&inside, t0_s, sigma) {
            let [v_e, v_n] = fix.v_en_mps;
            let speed = v_e.hypot(v_n);
            if speed >= odoins_filter::gnss::MIN_COURSE_SPEED_MPS {
                first_course.get_or_insert((fix.t_s, v_e.atan2(v_n), sigma / speed));
            }
            fixes.push(fix);
        }
    }
    fixes.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Some(GnssInput {
        fixes,
        lever_arm_b_m: toml.lever_arm_m.unwrap_or([0.0; 3]),
        first_course,
        location: odoins_strapdown::Geodetic {
            lat_rad: first.lat_rad,
            lon_rad: first.lon_rad,
            height_m: first.height_m,
        },
        correlation_time_s: tau,
        stale,
    })
}

/// Horizontal antenna velocities (East, North) from the positions of fixes at
/// least [`GNSS_HORIZONTAL_WINDOW_S`] apart, in windows that do not overlap
/// (each position enters one difference only, so the velocities' errors are
/// not shared), each the mean over its window, stamped at the window's middle
/// (the same to second order in the jerk). Positions become velocity
/// measurements because position is not an EKF state; unlike a course over
/// ground the velocity is informative at any speed, standstill included.
pub(super) fn velocities_from_positions(
    rows: &[&crate::io::gnss::GnssRow],
    t0_s: f64,
    sigma_mps: f64,
) -> Vec<odoins_filter::GnssVelocityFix> {
    let Some(mut anchor) = rows.first().copied() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for &r in &rows[1..] {
        let dt = r.t_s - anchor.t_s;
        if dt < GNSS_HORIZONTAL_WINDOW_S {
            continue;
        }
        let mid_lat = 0.5 * (r.lat_rad + anchor.lat_rad);
        let h = 0.5 * (r.height_m + anchor.height_m);
        let rn_m = odoins_strapdown::earth::meridian_radius_m(mid_lat);
        let re_m = odoins_strapdown::earth::transverse_radius_m(mid_lat);
        let v_n = (r.lat_rad - anchor.lat_rad) * (rn_m + h) / dt;
        let d_lon = (r.lon_rad - anchor.lon_rad + core::f64::consts::PI)
            .rem_euclid(core::f64::consts::TAU)
            - core::f64::consts::PI;
        let v_e = d_lon * (re_m + h) * mid_lat.cos() / dt;
        let var = sigma_mps * sigma_mps;
        out.push(odoins_filter::GnssVelocityFix {
            t_s: 0.5 * (r.t_s + anchor.t_s) - t0_s,
            v_en_mps: [v_e, v_n],
            cov_en_m2ps2: [[var, 0.0], [0.0, var]],
            v_u_mps: None,
        });
        anchor = r;
    }
    out
}
