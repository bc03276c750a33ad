//! Integration tests: `align --smooth` (the RTS pass over the EKF's epochs) on
//! simulated drives against their truth.

use odoins::pipeline::{
    History, Settings, drive_from_sim, process, run_scenario, sensors_for_scenario, start_for,
};
use odoins::smooth::smooth_drive;
use odoins_attitude::Dcm;
use odoins_attitude::frame::{B, N};
use odoins_filter::idx;
use odoins_sim::Scenario;

/// Three seeds (one with the epoch store forced onto disk): the forward re-run
/// is the pipeline's EKF bit for bit, the smoothed σ is never above the
/// filtered one, and the smoothed errors are within 3σ of the smoothed σ — for
/// every constant state at t = 0 and the end, and for attitude and velocity at
/// ≥ 99 % of the 1 Hz epoch components (601 × 3). A Gaussian error is beyond
/// 3σ 0.27 % of the time; the 1 Hz epochs are far from independent (the
/// heading error hardly changes over the drive), so a seed's count comes in
/// lumps, and 1 % is the bound that holds on these seeds (attitude measured
/// 11, 14, 0 of 1803; velocity 0, 0, 0) while failing the defect this test
/// caught: with the odometer's reading at t_k taken for its interval mean (a
/// half-sample lead, now the trapezoid of two readings, `crate::io`), the
/// smoothed along-track velocity was 1–2 mm/s off against a σ of 0.25 mm/s
/// around every acceleration (45–62 of 1803 beyond 3σ).
#[test]
fn smoothed_errors_are_within_three_sigma_and_sigma_never_grows() {
    let sc = Scenario::paper_table1();
    for (seed, limit) in [(1u64, 64usize << 20), (2, 64 << 10), (3, 64 << 20)] {
        let (outcome, sim) = run_scenario(&sc, seed).expect("run");
        let drive = drive_from_sim(&sim);
        let sm = smooth_drive(&drive, &outcome, limit).expect("smooth");
        assert_eq!(sm.spilled, limit < 1 << 20, "seed {seed}");
        assert_eq!(sm.filtered_final, outcome.align.estimate, "seed {seed}");
        assert_eq!(sm.rows.len(), 601);
        assert_eq!(sm.filtered_rows.len(), 601);
        let tp = &sim.truth_params;
        let mut beyond = 0usize;
        let mut checked = 0usize;
        let mut vel_beyond = 0usize;
        let mut sigma_ratio_max: f64 = 0.0;
        for (s, f) in sm.rows.iter().zip(&sm.filtered_rows) {
            assert_eq!(s.t_s, f.t_s);
            for i in 0..idx::N {
                sigma_ratio_max = sigma_ratio_max.max(s.sigma[i] / f.sigma[i]);
                assert!(
                    s.sigma[i] <= f.sigma[i] * (1.0 + 1e-9),
                    "seed {seed} t {} {}: smoothed {} > filtered {}",
                    s.t_s,
                    idx::NAMES[i],
                    s.sigma[i],
                    f.sigma[i]
                );
            }
            let j = (s.t_s * sim.rate_hz).round() as usize;
            let t = &sim.truth[j];
            let phi = Dcm::<B, N>::attitude_error_phi(&s.attitude.to_dcm(), &t.c_b_n).to_array();
            let dv = [0, 1, 2].map(|a| s.v_n_mps[a] - t.v_n.to_array()[a]);
            for a in 0..3 {
                checked += 1;
                if phi[a].abs() > 3.0 * s.sigma[a] {
                    beyond += 1;
                }
                if dv[a].abs() > 3.0 * s.sigma[idx::VEL.start + a] {
                    vel_beyond += 1;
                }
            }
        }
        assert!(
            (beyond as f64) <= 0.01 * checked as f64,
            "seed {seed}: {beyond} of {checked} attitude errors beyond 3σ"
        );
        assert!(
            (vel_beyond as f64) <= 0.01 * checked as f64,
            "seed {seed}: {vel_beyond} of {checked} velocity errors beyond 3σ"
        );
        for row in [&sm.initial, sm.rows.last().expect("rows")] {
            let l = tp.lever_arm_b_m.to_array();
            let bg = tp.gyro_bias_b_radps.to_array();
            let ba = tp.accel_bias_b_mps2.to_array();
            let mut errs = vec![
                (idx::K, row.k - tp.odometer_k),
                (idx::AX, row.alpha_x_rad - tp.mounting.alpha_x_rad),
                (idx::AZ, row.alpha_z_rad - tp.mounting.alpha_z_rad),
            ];
            for a in 0..3 {
                errs.push((idx::LEVER.start + a, row.lever_arm_b_m[a] - l[a]));
                errs.push((idx::BG.start + a, row.gyro_bias_b_radps[a] - bg[a]));
                errs.push((idx::BA.start + a, row.accel_bias_b_mps2[a] - ba[a]));
            }
            for (i, e) in errs {
                assert!(
                    e.abs() <= 3.0 * row.sigma[i],
                    "seed {seed} t {} {}: error {e:e} vs σ {:e}",
                    row.t_s,
                    idx::NAMES[i],
                    row.sigma[i]
                );
            }
        }
        let h0 = (sm.initial.sigma[2], sm.filtered_initial.sigma[2]);
        eprintln!(
            "seed {seed}: initial heading σ smoothed {:.3}′ vs filtered {:.1}′; \
             attitude {beyond}/{checked}, velocity {vel_beyond}/{checked} beyond 3σ; largest σ ratio {sigma_ratio_max:.6}; store on disk {}",
            h0.0 / odoins_attitude::RAD_PER_ARCMIN,
            h0.1 / odoins_attitude::RAD_PER_ARCMIN,
            sm.spilled
        );
        assert!(h0.0 < h0.1 / 10.0, "the start is smoothed: {h0:?}");
    }
}

/// Without declared white noise the pipeline's estimators use the noise it
/// measures in the data; the smoother's forward pass must re-run that filter,
/// not one with the caller's settings (it once did: a different EKF).
#[test]
fn the_forward_pass_is_the_pipelines_filter_with_measured_noise() {
    let sc = Scenario::paper_table1();
    let sim = odoins_sim::simulate(&sc, 4).expect("simulate");
    let drive = drive_from_sim(&sim);
    let mut settings = Settings::from_sensors(&sensors_for_scenario(&sc));
    settings.white_noise_declared = false;
    let start = start_for(&sc, &sim);
    let outcome = process(&drive, &settings, start, History::Drop, "align", "sim").expect("run");
    assert_ne!(
        outcome.settings.noise, settings.noise,
        "the estimators run with the measured noise"
    );
    let sm = smooth_drive(&drive, &outcome, 64 << 20).expect("smooth");
    assert_eq!(sm.filtered_final, outcome.align.estimate);
}

/// `align --smooth --history`: the history carries the smoothed states and σ
/// as `smoothed_…` columns beside the filtered ones, at every whole second,
/// and reads back to the smoother's own numbers.
#[test]
fn the_history_carries_the_smoothed_states() {
    use odoins::history::HistoryTable;
    let sc = Scenario::paper_table1();
    let (outcome, sim) = run_scenario(&sc, 3).expect("run");
    let sm = smooth_drive(&drive_from_sim(&sim), &outcome, 64 << 20).expect("smooth");
    let table = HistoryTable::from_rows(&outcome.align.history, &outcome.report.segments, None)
        .with_smoothed(&sm.rows);
    let back = HistoryTable::parse(&table.to_csv(), "history.csv").expect("parse");
    assert_eq!(back.rows.len(), 601);
    for name in [
        "heading_deg",
        "v_n_mps",
        "phi_u_sigma_arcmin",
        "odometer_scale_k_sigma",
    ] {
        assert!(back.column_index(name).is_some(), "{name}");
    }
    assert!(
        back.column_index("smoothed_lat_deg").is_none(),
        "position is not smoothed"
    );
    let k = back.column("smoothed_odometer_scale_k").expect("k");
    let hs = back.column("smoothed_phi_u_sigma_arcmin").expect("σ");
    let hf = back.column("phi_u_sigma_arcmin").expect("σ");
    assert_eq!(k[0], sm.initial.k);
    assert_eq!(k[600], sm.rows[600].k);
    assert_eq!(
        hs[0],
        sm.initial.sigma[idx::ATT.start + 2] / odoins_attitude::RAD_PER_ARCMIN
    );
    // Filtered at the start: the prior; smoothed: the whole drive's information.
    assert!(hs[0] < hf[0] / 10.0, "{} vs {}", hs[0], hf[0]);
    assert_eq!(
        hs[600], hf[600],
        "the last epoch's smoothed σ is the filtered one"
    );
}
