//! Simulated drives through the pipeline: the drive, start, GNSS and source of a
//! scenario's simulation, and `run` end to end.

use super::*;

/// The simulated drive as the estimators see it.
pub fn drive_from_sim(out: &SimOutput) -> Drive {
    Drive {
        rate_hz: out.rate_hz,
        t0_s: 0.0,
        imu: out
            .imu
            .iter()
            .map(|s| ImuIncrement {
                dtheta_b: s.dtheta_b,
                dv_b: s.dv_b,
            })
            .collect(),
        // The sample's speed is the mean over its interval: the trapezoid of the
        // readings at its two ends (the first has only its own), as the CSV
        // reader makes it of the same readings (`simulate` → `align` is bit-exact).
        odo_speed_mps: out
            .odo
            .iter()
            .scan(None, |prev: &mut Option<f64>, o| {
                let mean = prev.map_or(o.speed_mps, |p| (p + o.speed_mps) * 0.5);
                *prev = Some(o.speed_mps);
                Some(mean)
            })
            .collect(),
        imu_resampled: false,
        odo_resampled: false,
        odo_speed_noise: odoins_filter::SpeedNoise::Trapezoid,
    }
}

/// The start of the fine alignment a scenario asks for. `perturbed_truth` (the paper's
/// set-up) perturbs the true t = 0 attitude by `initial_attitude_error_deg` and uses
/// those errors as the prior σ; the estimator still never sees the truth itself.
pub fn start_for(sc: &Scenario, out: &SimOutput) -> Start {
    match sc.alignment.mode {
        AlignmentMode::SelfContained => Start::SelfContained,
        AlignmentMode::PerturbedTruth => {
            let [dp, dr, dh] = sc.alignment.initial_attitude_error_deg.map(f64::to_radians);
            let a = out.truth[0].attitude;
            let c_b_n = NavAttitude {
                pitch_rad: a.pitch_rad + dp,
                roll_rad: a.roll_rad + dr,
                heading_rad: a.heading_rad + dh,
            }
            .to_dcm();
            Start::Given {
                c_b_n,
                sigma_level_rad: dp.abs().max(dr.abs()).max(0.1f64.to_radians()),
                sigma_heading_rad: dh.abs().max(1f64.to_radians()),
            }
        }
    }
}

/// The simulated GNSS fixes as the rows [`crate::io::gnss::read_gnss`] reads
/// from the `gnss.csv` that `odoins simulate` writes of them (degrees → radians
/// as the reader converts, so `simulate` → `align --gnss` is `run`).
pub fn gnss_rows_from_sim(out: &SimOutput) -> Vec<crate::io::gnss::GnssRow> {
    out.gnss
        .iter()
        .map(|g| crate::io::gnss::GnssRow {
            t_s: g.t_s,
            lat_rad: g.lat_deg.to_radians(),
            lon_rad: g.lon_deg.to_radians(),
            height_m: g.height_m,
            speed_course: Some((g.speed_mps, g.course_deg.to_radians())),
            sigma_speed_course: (None, None),
        })
        .collect()
}

/// The GNSS input of a simulated drive whose scenario has `[gnss]`: its fixes
/// with the σ and lever arm the scenario's sensors file declares
/// ([`sensors_for_scenario`]), never the truth. `None` without `[gnss]`.
pub fn gnss_for_sim(sc: &Scenario, out: &SimOutput) -> Option<GnssInput> {
    sc.gnss?;
    let duration_s = out.imu.len() as f64 / out.rate_hz;
    gnss_input(
        &gnss_rows_from_sim(out),
        0.0,
        duration_s,
        &sensors_for_scenario(sc).gnss,
    )
}

/// The report's source label of a simulated run.
pub fn sim_source(sc: &Scenario, seed: u64) -> String {
    let gnss = if sc.gnss.is_some() {
        " + simulated GNSS"
    } else {
        ""
    };
    format!("simulated `{}`, seed {seed}{gnss}", sc.name)
}

/// `odoins run`: simulate the scenario with `seed` and process it, with truth and
/// errors (and the simulated GNSS fixes when the scenario has `[gnss]`).
pub fn run_scenario(sc: &Scenario, seed: u64) -> Result<(Outcome, SimOutput), PipelineError> {
    let t0 = Instant::now();
    let out = odoins_sim::simulate(sc, seed)?;
    let t1 = Instant::now();
    let drive = drive_from_sim(&out);
    let settings = Settings::from_sensors(&sensors_for_scenario(sc));
    let gnss = gnss_for_sim(sc, &out);
    let mut outcome = process_aided(
        &drive,
        &settings,
        start_for(sc, &out),
        History::Keep,
        "run",
        &sim_source(sc, seed),
        gnss.as_ref(),
    )?;
    let truth = truth_of(&out);
    outcome.report.errors = Some(outcome.report.estimates.minus(&truth));
    outcome.report.truth = Some(truth);
    let sim_ms = (t1 - t0).as_secs_f64() * 1e3;
    outcome.report.timings.simulate_ms = sim_ms;
    outcome.report.timings.total_ms += sim_ms;
    Ok((outcome, out))
}
