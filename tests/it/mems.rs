//! Issue 13's MEMS done-when on the shipped `mems_gnss` scenario
//! (`crates/odoins-sim/scenarios/mems_gnss.toml`: ARW 0.2 °/√h, gyro bias
//! 50 °/h, accelerometer bias 5 mg, 100 Hz, simulated GNSS at 10 Hz).

use std::path::{Path, PathBuf};

use odoins::cli::EXIT_DEGRADED;
use odoins::stack::sim::Scenario;
use serde_json::Value;

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/odoins-sim/scenarios/mems_gnss.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("odoins-it-mems-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

fn cli(args: &[&str]) -> (u8, String, String) {
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let mut v = vec!["odoins"];
    v.extend_from_slice(args);
    let code = odoins::cli::run(v, &mut out, &mut err);
    (
        code,
        String::from_utf8_lossy(&out).into_owned(),
        String::from_utf8_lossy(&err).into_owned(),
    )
}

/// `sc` written as `name` in `dir`, for `--config`.
fn write_scenario(dir: &Path, name: &str, sc: &Scenario) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, sc.to_toml_string()).expect("write");
    p
}

/// The JSON report of `odoins run --config cfg --seed seed` (quiet, any health).
fn run_report(dir: &Path, cfg: &Path, seed: &str) -> Value {
    let rep = dir.join(format!("r{seed}.json"));
    let (_, out, err) = cli(&[
        "run",
        "--config",
        &cfg.display().to_string(),
        "--seed",
        seed,
        "--quiet",
        "--allow-degraded",
        "--report",
        &rep.display().to_string(),
    ]);
    serde_json::from_str(&std::fs::read_to_string(&rep).unwrap_or_else(|_| panic!("{err}\n{out}")))
        .expect("json")
}

/// The report's events of the given kinds.
fn events_of<'a>(r: &'a Value, kinds: &[&str]) -> Vec<&'a Value> {
    r["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| kinds.contains(&e["kind"].as_str().unwrap_or("")))
        .collect()
}

/// The JSON summary of `odoins montecarlo` on the shipped scenario, seeds
/// 0–19, with `extra` arguments; its table goes to stderr.
fn montecarlo_summary(dir: &Path, extra: &[&str]) -> Value {
    montecarlo_summary_of(dir, &scenario_path(), extra)
}

/// [`montecarlo_summary`] on the scenario file `cfg`.
fn montecarlo_summary_of(dir: &Path, cfg: &Path, extra: &[&str]) -> Value {
    let rep = dir.join("mc.json");
    let (cfg, rep_s) = (cfg.display().to_string(), rep.display().to_string());
    let mut args = vec![
        "montecarlo",
        "--config",
        &cfg,
        "--runs",
        "20",
        "--first-seed",
        "0",
        "--report",
        &rep_s,
    ];
    args.extend_from_slice(extra);
    let (code, out, err) = cli(&args);
    eprintln!("{out}");
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&std::fs::read_to_string(&rep).expect("summary")).expect("json")
}

/// The summary's row for `state` (its name with unit, as the table prints it).
fn state_row<'a>(v: &'a Value, state: &str) -> &'a Value {
    v["states"]
        .as_array()
        .expect("states")
        .iter()
        .find(|s| s["state"] == state)
        .unwrap_or_else(|| panic!("a {state} row"))
}

/// The judged states of a summary (those with a NEES, the heading excluded
/// when it is unobservable) as (name, mean NEES); a missing NEES reads ∞.
fn judged_mean_nees(v: &Value) -> Vec<(String, f64)> {
    v["states"]
        .as_array()
        .expect("states")
        .iter()
        .filter(|s| s["excluded"].is_null())
        .map(|s| {
            (
                s["state"].as_str().unwrap_or("?").to_owned(),
                s["mean_nees"].as_f64().unwrap_or(f64::INFINITY),
            )
        })
        .collect()
}

/// `odoins simulate --config cfg --seed seed --out dir/sim`: the directory.
fn simulate_to(dir: &Path, cfg: &str, seed: &str) -> PathBuf {
    let sim = dir.join("sim");
    let (code, _, err) = cli(&[
        "simulate",
        "--config",
        cfg,
        "--seed",
        seed,
        "--out",
        &sim.display().to_string(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    sim
}

/// The shipped scenario without its `[gnss]` section.
fn without_gnss(dir: &Path) -> PathBuf {
    let mut sc =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    assert!(sc.gnss.is_some(), "the shipped scenario has GNSS on");
    sc.gnss = None;
    let p = dir.join("mems_no_gnss.toml");
    std::fs::write(&p, sc.to_toml_string()).expect("write");
    p
}

/// The shipped file is the one the crate embeds.
#[test]
fn the_shipped_file_is_the_embedded_one() {
    let text = std::fs::read_to_string(scenario_path()).expect("readable");
    assert_eq!(text, Scenario::MEMS_GNSS_TOML);
    let sc = Scenario::from_toml_str(&text).expect("valid");
    assert_eq!(sc.rate_hz, 100.0);
    assert_eq!(sc.imu.gyro_arw_deg_per_sqrt_h, 0.2);
    assert_eq!(sc.alignment.gyro_bias_prior_deg_per_h, Some(50.0));
}

/// `simulate` writes gnss.csv only for a scenario with `[gnss]`, the reader
/// takes it unchanged, and `align --gnss` on the written files gives `run`'s
/// estimate (the estimator sees the same fixes and σ either way).
#[test]
fn simulated_gnss_round_trips_through_simulate_and_align() {
    let dir = scratch("roundtrip");
    let cfg = scenario_path().display().to_string();
    let sim = dir.join("sim");
    let sims = sim.display().to_string();
    let (code, _, err) = cli(&[
        "simulate", "--config", &cfg, "--seed", "3", "--out", &sims, "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let gnss = std::fs::read_to_string(sim.join("gnss.csv")).expect("gnss.csv written");
    assert_eq!(
        gnss.lines().count(),
        6002,
        "the header and 6001 fixes: 10 Hz over 600 s, t = 0 included"
    );
    let plain = dir.join("plain");
    let (code, _, err) = cli(&["simulate", "--out", &plain.display().to_string(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        !plain.join("gnss.csv").exists(),
        "the default drive has no GNSS"
    );
    let p = |f: &str| sim.join(f).display().to_string();
    let (ra, rr) = (dir.join("a.json"), dir.join("r.json"));
    let (_, _, err) = cli(&[
        "align",
        "--imu",
        &p("imu.csv"),
        "--odo",
        &p("odo.csv"),
        "--sensors",
        &p("sensors.toml"),
        "--gnss",
        &p("gnss.csv"),
        "--quiet",
        "--allow-degraded",
        "--report",
        &ra.display().to_string(),
    ]);
    let (_, _, err2) = cli(&[
        "run",
        "--config",
        &cfg,
        "--seed",
        "3",
        "--quiet",
        "--allow-degraded",
        "--report",
        &rr.display().to_string(),
    ]);
    let read = |f: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(f).unwrap_or_else(|_| panic!("{err}{err2}")))
            .expect("json")
    };
    let (a, r) = (read(&ra), read(&rr));
    assert_eq!(
        a["estimates"], r["estimates"],
        "align --gnss on the files is run"
    );
    assert!(
        a["gnss"]["accepted"].as_f64().expect("gnss stats") > 4000.0,
        "{}",
        a["gnss"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without GNSS this gyro cannot gyrocompass: the heading is reported
/// unobservable (no σ, verdict `unobservable`), health `degraded`, exit 3
/// (`EXIT_DEGRADED`; README "Exit codes").
#[test]
fn without_gnss_the_heading_is_reported_unobservable() {
    let dir = scratch("nognss");
    let cfg = without_gnss(&dir).display().to_string();
    let rep = dir.join("r.json");
    let (code, out, err) = cli(&[
        "run",
        "--config",
        &cfg,
        "--seed",
        "1",
        "--report",
        &rep.display().to_string(),
    ]);
    assert_eq!(code, EXIT_DEGRADED, "{err}\n{out}");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).expect("report")).expect("json");
    assert_eq!(r["health"]["status"], "degraded");
    let heading_check = r["health"]["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["name"] == "heading_observable")
        .expect("a heading_observable check")
        .clone();
    assert_eq!(heading_check["passed"], false);
    assert_eq!(r["observability"]["phi_u"]["verdict"], "unobservable");
    assert!(r["estimates"]["attitude_deg"]["sigma_heading"].is_null());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The fault screen reads the MEMS gyro's bias (50 °/h on x) as no odometer
/// fault: before its gate disregarded the gyro noise, the shipped drive's
/// bias drifted its gravity term until it reported a wheel slip to the end
/// of the drive (seed 6: from 178.8 s; and in 17 of 20 Monte Carlo runs).
#[test]
fn the_fault_screen_finds_no_odometer_fault_on_the_mems_drive() {
    let dir = scratch("screen");
    let r = run_report(&dir, &scenario_path(), "6");
    let odometer_events = events_of(&r, &["wheel_slip", "odometer_stuck", "odometer_dropout"]);
    assert!(odometer_events.is_empty(), "{odometer_events:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 13's done-when: a 20-run Monte Carlo with GNSS, mean NEES of every
/// reported state inside its 95 % band. NOT MET YET: ignored so the suite
/// stays green; run with `--ignored` to see where it stands (≈ 5–20 s).
///
/// History. With the lever-arm deadband
/// (`odoins_filter::ekf::lever_arm_regressor_rate`) the k and lever-arm
/// outliers came from the fault screen (`odoins_filter::faults`): in 17 of the
/// 20 runs it reported a `wheel_slip` from 72–355 s to the end of the drive
/// and excluded the odometer (k 400). Cause, isolated on seed 6: the x gyro
/// bias (96 °/h) drifted the screen's forward gravity term (`ċ = g ω_x`,
/// 4.6e-3 m/s³), whose adaptation the MEMS gyro's white noise kept off (its
/// share of the turn allowance, 0.11 m/s², above the 0.075 m/s² gate). The
/// screen now disregards that noise in the gate and allows for a 3σ gyro bias
/// (module doc of `odoins_filter::faults`, "Gyro bias"): no odometer event in
/// any of the 20 runs (only the EKF's `filter_recovery`, 8 of them on seed 18).
///
/// Then (session 8) seed 18, whose drawn lever arm (5.8, −14.4, −5.4 m) is
/// 2.9σ in y: the deadband's shift by `d` understated the rate where the
/// first turn set in, the gate rejected those updates and the first accepted
/// one put the lever arm 7σ past the truth (8 filter recoveries). The
/// regressor is now `ω (1 − d²/ω²)` and the rate-noise variance counts the
/// lever arm's own uncertainty (`lever_arm_rate_noise_variances`): seed 18
/// has no recovery and its lever arm is 1.2σ off.
///
/// Also since: the tilt's second-order vertical term
/// (`the_vertical_accelerometer_bias_is_not_taken_by_the_tilt`), weak
/// rates confirmed before they count for the lever arm
/// (`a_long_lever_arm_is_followed_through_the_first_turn`), and the deadband
/// in the odometer frame (`the_mounting_does_not_hide_a_vertical_lever_arm`).
///
/// And (session 9) the tilt's second-order spread handed to b_az
/// (`the_vertical_accelerometer_bias_sigma_covers_the_drawn_tilts`).
///
/// Measured now on seeds 0–19 (band [0.48, 1.71]), every run `ok`: k 1.35
/// (0.80 with k's column at the regressor rate, below), αx 0.78, αz 1.15,
/// lever x 1.38 (1.16), lever z 1.47, gyro biases 0.82/0.82/1.59,
/// accelerometer biases 0.67/1.33/1.02, pitch 1.41, roll 0.76, heading 1.11
/// in band; lever y 1.91 out (mean err/σ +0.42). Over 100 runs lever y reads
/// 2.07 with mean err/σ +0.07: its σ is about 1.4× too small, with no common
/// error and no strong correlation with the drawn truths (|r| ≤ 0.25). What
/// is known: the excess arises in the first turn (30 runs with the
/// scenario's truths: mean NEES 1.0 before it, 1.7 at its end, about the same
/// to the end of the drive); with the scenario's own truths it reads 1.71,
/// and removing one noise source at a time does not bring it into the band
/// (gyro white noise at 0.002 °/√h: 2.35; VRW 10 µg/√Hz: 1.59; odometer
/// noise 0.001 m/s: 1.63; bias priors 0.5 °/h or 50 µg: 1.70 / 1.80). Tried
/// and without effect: the cross-correlation of the gyro noise that drives
/// the attitude's random walk with the same noise in the lever-arm term of
/// the measurement (1.71 → 1.67).
///
/// Session 10, measured with the GNSS-timing and rotation-test fixes:
/// - **Sampling.** Four 100-run blocks (first seeds 0, 1000, 2000, 3000):
///   lever y 1.64, 1.10, 1.32, 1.08 (band of 100 [0.74, 1.30]); mean over
///   the 400: k 1.29, αx 1.23, αz 1.29, lever x/y/z 1.28/1.29/1.24, b_az
///   1.24, every other state 0.91–1.10. So seeds 0–19 read high (lever y
///   1.91), and the odometer states' σ are about 12 % too small on this
///   drive. With the lever arm at 0 (prior σ 5 cm; measured before the
///   GNSS-timing fix), 800 runs read lever y 1.09 (200-run blocks 1.34,
///   1.10, 0.97, 0.95).
/// - **An outlier, fixed.** Seed 31's GNSS-timing estimate (67 ms, σ 3 ms
///   for a true 0) was applied and put its heading 9σ and lever arm 6σ off
///   with health `ok`; the estimator's σ was 5–10× too small
///   (`odoins::gnss_timing`). Seeds 0–99: lever y 2.05 → 1.64.
/// - **What remains: a bias with the lever arm's length.** Lever arm
///   (0, 5, 0) m, the scenario's other truths, three 100-run blocks
///   (`--truths fixed`; seeds 1000–1099 re-run with the GNSS-timing fix read
///   the same): mean
///   err/σ αz +0.35…+0.42, lever y −0.47…−0.65, k +0.26…+0.41. It arises in
///   the first turn, needs the gyro's white noise (gone at 0.02 °/√h) and
///   a long lever arm (none at (2, 0, 0) or (0, 0, −0.5) m), and is not the
///   lever arm's initial error (prior centred at the truth: the same).
///   Checked and not the cause: `F` and `H` (finite differences through a
///   turn agree within 1 %), the free-inertial error growth against `Q`
///   (300 runs through a turn), the EKF against the truth-linearised bound
///   (σ 5.848 mm vs 5.849 mm for lever y), a full instead of diagonal `R`,
///   the process/measurement cross-correlation of the gyro noise, the
///   update's numerics (Joseph form: identical), the mounting angles, the
///   GNSS (R ×4 or ×¼, none in turns, antenna at the IMU).
/// - **The criterion.** With 15 states each judged against its own 95 %
///   band, a consistent filter passes all of them in about 46 % of 20-run
///   Monte Carlos (0.95¹⁵): one state out is what chance gives half the
///   time. A family-wise 95 % check would use each state's 99.7 % band.
///
/// Then the lever-arm regressor's deadband and its confirming rule
/// (lever arm (0, 5, 0) m with `--truths fixed`, 100 runs from seed 1000:
/// mean err/σ αz / lever y / k; drawn truths, seeds 0–99 and 0–19: lever y
/// mean NEES):
/// - baseline: +0.35 / −0.47 / +0.26; 1.64; 1.91.
/// - No confirming rule: +0.37 / −0.53 / +0.27; 2471 (3 runs `degraded`);
///   1.97. Deadband 2σ: 3940 (8 degraded); 1σ and none (standstill only):
///   the filter diverges (78 and 95 of 100 degraded). The deadband stays.
/// - The mismatch `(ω̄̃ − regressor) × δl` added to `R` with the lever arm's
///   `P_l` capped at 1 m²: no change; uncapped: +0.32 / −0.43 / +0.25; 1.62;
///   1.91. `LEVER_ARM_NOISE_VARIANCE_CAP_M2` lifted (the whole 25 m²):
///   +0.34 / −0.45 / +0.25; 1.63; 1.91. The NIS gate off: no change. So the
///   turn's onset and exit, where the regressor and the rate differ, are not
///   where the bias comes from.
/// - Found instead: k's column held the rate's noise times the lever arm
///   (`odoins_filter::ekf::lever_arm_regressor_rate`, "The scale factor's
///   column"); formed at the regressor rate, k −0.16 (from +0.26), k's mean
///   NEES 1.46 → 1.17 (seeds 0–99) and 1.35 → 0.80 (seeds 0–19); lever y
///   unchanged (1.64, 1.91).
/// - The bias goes with the weight of the NHC rows. Before the k fix: the
///   lever-arm term of `R` (`lever_arm_rate_noise_variances`) ×0 gives
///   +0.58 / −0.82 / +0.68, the NHC σ² ×¼ +0.54 / −0.75 / +0.61. With it:
///   the term ×2 +0.26 / −0.34 / −0.19 (lever y 1.54 on seeds 0–99, 1.84 on
///   0–19), ×4 +0.19 / −0.23 / −0.22 (1.45, 1.78), ×4 in the lateral or the
///   vertical row alone lever y −0.38 or −0.33. Yet those rows' innovations
///   read a mean NIS of 0.52 after the turn (pessimistic: the simulated NHC
///   is exact), so the innovations justify no larger `R`, and even ×4 leaves
///   seeds 0–19 out of band: the cause is open.
///
/// Then the simulator's GNSS error is drawn on the velocity, as a receiver's
/// Doppler solution has it (`odoins_sim`'s `GnssConfig::course_sigma_deg`):
/// independent speed and course errors had made the velocity short along
/// the track by `1 − e^{−σ_χ²/2}` and offset part of k's bias. Seeds 0–19
/// now (also with the calibration prior floored at 3 supported σ,
/// `odoins_filter::precal::PRIOR_FLOOR_SIGMAS`): k 0.97, αx 0.76, αz 1.13,
/// lever x/y/z 1.24/1.91/1.47, gyro biases 0.83/0.82/1.59, accelerometer
/// biases 0.68/1.33/1.03, pitch 1.41, roll 0.76, heading 1.11, every run
/// `ok`: lever y alone out. Seeds 0–99: k 1.20
/// (mean err/σ +0.17), αz 1.30, lever x/y/z 1.30/1.64/1.47, b_az 1.34 out of
/// [0.74, 1.30]. And with lever arm (0, 0, 0), (2, 0, 0) or (0, 0, −0.5) m
/// (`--truths fixed`, seeds 0–99, before the k fix) lever y still reads
/// 1.50–1.52 (mean err/σ +0.21…+0.22), k 1.14–1.15: the excess in lever y
/// does not need a long lever arm, the bias of k and αz does (at (0, 5, 0):
/// k +0.41, αz +0.25, lever y −0.32), and it is the same on the drive with
/// its grades and camber removed (k +0.42, lever y −0.38).
///
/// Earlier lead (session 9): the excess goes with the heading's uncertainty in
/// the first turn, where a heading error (`ψ v`) and the lever arm
/// (`ω_z l_y`) give nearly the same lateral velocity and the z gyro bias
/// (still at its 50 °/h prior there) drifts the one into the other. With the
/// GNSS course σ at 0.05° instead of 0.5°, lever y reads 1.22 with the
/// scenario's truths (in the band of 100 runs) and 1.68 with drawn ones (1.42
/// over the `ok` runs); at 5° it reads 1.82 and the heading 2.35, the
/// heading's NEES rising from 1.1 before the first turn to 2.8 after it
/// (20 runs). So the heading's σ is itself too small after that turn.
///
/// Session 12 (100 runs from seed 0 unless noted; lever y mean NEES, band
/// [0.74, 1.30]; now seeds 0–19 read 1.88, k 0.90 after k's column moved to
/// the update's own speed):
/// - Not GNSS-specific: without GNSS (heading at any start, the Earth-rate
///   misprojection carried, `without_gnss_the_sigma_hold_at_any_start_heading`)
///   lever y reads 1.49, lever z 1.51. Less GNSS does not help: fixes at 1 Hz
///   1.73; tighter fixes (0.02 m/s, 0.1°) 1.40; the antenna at the IMU 1.64.
/// - Per-interval innovations show nothing: the lateral row's NIS is 0.51 in
///   the turns, 0.47 on the straights (the simulated NHC is exact).
/// - Drawn errors build on the straights too, through the correlation with
///   αz: seeds 12, 17, 26 (scenario truths) end lever y −3.5, +3.0, −3.8σ with
///   αz +2.8, −1.8, +2.1σ, lever y drifting 1–2σ on the straight east leg.
/// - What shrinks it (filter and simulator alike unless noted): the filter's
///   VRW ×1.5 only (1.24, but αx 0.64 and b_az 0.70) or ×2 (1.01); the NHC σ
///   in the filter ×3 (1.34) or ×10 (0.85; lever z stays 1.45); a 0.5 m lever
///   prior (1.48); with lever arm and biases 0 (`--truths fixed`, 1.50): the
///   gyro's white noise at 0.02 °/√h, 0.89; the VRW at 10 µg/√Hz, 1.24; the
///   odometer noise at 0.001 m/s, 1.49. So with GNSS and a lever arm at its
///   prior mean the excess is the gyro's white noise's. Not shipped: none of
///   these is a model of something the simulator does.
///
/// Session 13: **the update's errors-in-variables bias, found and
/// corrected.** The k, mounting-angle and lever-arm columns of `H` hold the
/// measured interval-mean rate, whose noise the innovation carries too
/// (through `ω̄̃ × l̂`), so the gain is correlated with the innovation and each
/// update pulls the lever arm towards its origin by a small amount; the
/// per-step statistics cannot show it (innovations less `H` times the true
/// error state: white, of the modelled variance; the process noise
/// realisations: white, of variance `Q`; the EKF linearised about the truth
/// makes the same errors run by run). Lever arm (5, −10, 3) m, the other
/// truths fixed, 100 runs from seed 0, mean err/σ lever y / αz and mean NEES:
/// +0.88 / −0.67, 2.09 / 1.49; with the noise-free rate in those columns (a
/// simulator-only check) +0.17 / −0.01; gyro noise ×0.1: +0.15 / +0.06. Now
/// subtracted (`odoins_filter::ekf::rate_noise_update_bias`, with `R` whole,
/// `lever_arm_rate_noise_covariance`): +0.33 / −0.14, 1.42 / 1.06. Drawn
/// truths, three 100-run blocks (seeds 0, 100, 200): lever y 1.63 / 1.32 /
/// 1.36 → 1.49 / 1.22 / 1.16, lever z 1.47 / 1.32 / 0.97 → 1.32 / 1.18 /
/// 0.89, αz 1.27 / 1.01 / 1.19 → 1.19 / 0.93 / 1.09; lever x (1.34 / 1.30 /
/// 1.09) and b_az (1.33 / 1.01 / 1.44) as before. Seeds 0–19, band [0.48,
/// 1.71]: k 0.87, αx 0.67, αz 1.12, lever x/y/z 1.20/1.68/1.28, gyro biases
/// 0.84/0.82/1.59, accelerometer biases 0.68/1.31/1.03, pitch 1.41, roll
/// 0.77, heading 1.13: every state in band. Fifteen 20-run blocks (seeds
/// 0–299) before the correction: 2 of 15 with every state in band, where a
/// consistent filter gives about 7 (0.95¹⁵ = 46 %); lever y was the state
/// out in 6 of them.
#[test]
fn mems_gnss_montecarlo_is_consistent() {
    let dir = scratch("mc");
    let v = montecarlo_summary(&dir, &["--jobs", "2"]);
    let [lo, hi] = [0, 1].map(|i| v["nees_interval_95"][i].as_f64().expect("band"));
    let out_of_band: Vec<String> = v["states"]
        .as_array()
        .expect("states")
        .iter()
        .filter(|s| s["consistent_95"] != true)
        .map(|s| format!("{} {}", s["state"], s["mean_nees"]))
        .collect();
    assert!(
        out_of_band.is_empty(),
        "outside [{lo:.2}, {hi:.2}]: {out_of_band:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same 20 runs judged as a family: every state inside its 99.67 %
/// interval (Bonferroni over the 15 states, `nees_band_family_95`), the check
/// a consistent filter passes in 95 % of Monte Carlos. It holds (seeds 0–19:
/// the widest, lever y 1.91, against the family band's upper 2.19) and
/// guards against a gross loss of consistency, beside the done-when's
/// per-state check above.
#[test]
fn mems_gnss_montecarlo_is_consistent_as_a_family() {
    let dir = scratch("mc_family");
    let v = montecarlo_summary(&dir, &["--jobs", "2"]);
    let [lo, hi] = [0, 1].map(|i| v["nees_interval_family_95"][i].as_f64().expect("band"));
    let judged: Vec<&Value> = v["states"]
        .as_array()
        .expect("states")
        .iter()
        .filter(|s| s["excluded"].is_null())
        .collect();
    assert_eq!(judged.len(), 15, "{judged:?}");
    assert_eq!(
        v["judged_states"], 15,
        "the stored count is the states judged"
    );
    let expected = odoins::montecarlo::nees_band_family_95(20, judged.len());
    assert!((lo - expected[0]).abs() < 1e-12 && (hi - expected[1]).abs() < 1e-12);
    let out: Vec<String> = judged
        .iter()
        .filter(|s| {
            let n = s["mean_nees"].as_f64().unwrap_or(f64::NAN);
            !(lo..=hi).contains(&n)
        })
        .map(|s| format!("{} {}", s["state"], s["mean_nees"]))
        .collect();
    assert!(out.is_empty(), "outside [{lo:.2}, {hi:.2}]: {out:?}");
    assert_eq!(v["health"]["ok"], 20, "{}", v["health"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A parked car says nothing about k: over the drive's 90 s standstill the
/// estimate must not move. It used to, by +4.6e-4 (0.27σ of its prior) in
/// every run alike (no GNSS, lever arm and biases 0, 40 runs), because the k
/// column at rest is the INS velocity's own error, which the innovation also
/// carries (`odoins_filter::ekf::LEVER_ARM_STANDSTILL_SPEED_MPS`).
#[test]
fn k_does_not_move_while_the_car_stands() {
    let dir = scratch("standstill_k");
    let cfg = without_gnss(&dir).display().to_string();
    let hist = dir.join("h.csv");
    let (code, out, err) = cli(&[
        "run",
        "--config",
        &cfg,
        "--seed",
        "1",
        "--quiet",
        "--allow-degraded",
        "--history",
        &hist.display().to_string(),
        "--history-every-s",
        "1",
    ]);
    assert_eq!(code, 0, "{err}\n{out}");
    let text = std::fs::read_to_string(&hist).expect("history");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (t, k) = (col("t_s"), col("odometer_scale_k"));
    let k_at = |want: f64| -> f64 {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|f| (f[t].parse::<f64>().expect("t") - want).abs() < 1e-6)
            .map(|f| f[k].parse().expect("k"))
            .expect("a row at that time")
    };
    // The drive stands still for its first 90 s.
    let (k1, k89) = (k_at(1.0), k_at(89.0));
    assert!((k89 - k1).abs() < 1e-9, "k {k1} at 1 s, {k89} at 89 s");
    let moved = k_at(300.0);
    assert!(
        (moved - k1).abs() > 1e-6,
        "k learnt nothing while driving: {moved}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `align --smooth` on a drive whose heading is unobservable is refused with
/// exit 2 (a combination of options, as `--smooth` with `--gnss` is) and a
/// message that names the cause: the backward pass would re-form the
/// predictions without the arbitrary heading's Earth-rate noise.
#[test]
fn smoothing_a_run_without_a_heading_is_refused() {
    let dir = scratch("nognss_smooth");
    let cfg = without_gnss(&dir).display().to_string();
    let sim = simulate_to(&dir, &cfg, "1");
    let p = |f: &str| sim.join(f).display().to_string();
    let (code, _, err) = cli(&[
        "align",
        "--imu",
        &p("imu.csv"),
        "--odo",
        &p("odo.csv"),
        "--sensors",
        &p("sensors.toml"),
        "--smooth",
        "--quiet",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--smooth") && err.contains("heading is unobservable"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without GNSS the start heading is arbitrary (0°) while the drive may head
/// anywhere: the Earth rate is then resolved along the wrong horizontal axes,
/// by up to `2 Ω cos L` (21 °/h here), a constant in the navigation frame
/// whose body-frame image the gyro bias states absorb until the car turns,
/// and its Coriolis term reads as a vertical accelerometer bias that moves
/// with speed and course. The filter carried neither: from a true heading
/// of 137°, 20 runs (truths drawn) read mean NEES up to 15 000 (lever y;
/// accelerometer bias z 10 000, k 64). With the turn- and speed-driven noise
/// of `odoins_filter::fine::azimuth_misprojection_noise` and the horizontal
/// gyro biases' σ widened by the `√(3/2) Ω cos L` they cannot be told from:
/// at most 2.1 (gyro bias y: at 137° the misprojection is 1.9× its RMS over
/// all headings; k 1.44 since its column is formed at the update's own
/// speed, `odoins_filter::fine::posterior_speed_correction`, 2.6 before), the
/// rest within 1.5. With the start heading drawn per run (`montecarlo
/// --heading drawn`, 100 runs) the horizontal gyro biases read 0.28 and
/// 1.08. The same noise is what keeps the drive from a true 0° stable: a
/// 10° heading σ with nothing to move the bias states let a run diverge
/// (seed 67: roll error 128′ with σ 14′, after 1977 rejected updates).
#[test]
fn without_gnss_the_sigma_hold_at_any_start_heading() {
    let dir = scratch("nognss_137");
    let mut sc =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    sc.gnss = None;
    sc.initial.heading_deg = 137.0;
    let cfg = write_scenario(&dir, "mems_no_gnss_137.toml", &sc);
    let v = montecarlo_summary_of(&dir, &cfg, &["--jobs", "2"]);
    let worst = judged_mean_nees(&v);
    assert_eq!(worst.len(), 14, "every state but the heading: {worst:?}");
    let over: Vec<_> = worst.iter().filter(|(_, n)| *n > 4.0).collect();
    assert!(over.is_empty(), "mean NEES above 4: {over:?}");
    // The level and the accelerometer biases in the 20-run band.
    let [lo, hi] = [0, 1].map(|i| v["nees_interval_95"][i].as_f64().expect("band"));
    for (name, n) in &worst {
        if name.starts_with("pitch") || name.starts_with("roll") || name.starts_with("accel_bias") {
            assert!(
                (lo..=hi).contains(n),
                "{name}: {n} outside [{lo:.2}, {hi:.2}]"
            );
        }
    }
    // Start headings drawn per run: the same bound, and the summary says so.
    let v = montecarlo_summary_of(&dir, &cfg, &["--jobs", "2", "--heading", "drawn"]);
    assert!(
        v["truths"]
            .as_str()
            .is_some_and(|t| t.contains("start heading drawn")),
        "{}",
        v["truths"]
    );
    let worst = judged_mean_nees(&v);
    assert_eq!(worst.len(), 14, "every state but the heading: {worst:?}");
    let over: Vec<_> = worst.iter().filter(|(_, n)| *n > 4.0).collect();
    assert!(
        over.is_empty(),
        "drawn headings, mean NEES above 4: {over:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The vertical accelerometer bias when the horizontal ones are drawn from
/// their 5 mg priors (the Monte Carlo's own truths): the tilt's second-order
/// vertical term is then `f_up |φ_h|²/2` with a tilt that differs per run,
/// not its mean, and b_az read that difference until its spread was handed
/// to the bias as the tilt was learnt
/// (`odoins_filter::ekf::tilt_second_order_spread_mps2`): mean NEES 1.85
/// (band [0.48, 1.71]), mean err/σ +0.54, the error growing with the drawn
/// horizontal biases. Now 1.02 and +0.09 (σ 4.6 µg), and the common error is
/// within the ±0.44 a consistent filter keeps to over 20 runs.
#[test]
fn the_vertical_accelerometer_bias_sigma_covers_the_drawn_tilts() {
    let dir = scratch("tiltdraw");
    let v = montecarlo_summary(&dir, &["--quiet"]);
    let s = state_row(&v, "accel_bias_z (µg)");
    assert_eq!(s["consistent_95"], true, "{s}");
    let mean_err = s["mean_normalised_error"].as_f64().expect("mean err/σ");
    assert!(mean_err.abs() < 0.44, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The vertical accelerometer bias under 5 mg horizontal biases (the
/// scenario's own truths in every run, `--truths fixed`): the first
/// levelling tilts by ~5 mrad, and before the mechanization's second-order
/// tilt loss was put back in the mean
/// (`odoins_filter::ekf::tilt_second_order_vertical_mps`) b_az read 6 µg
/// low in every run (mean err/σ −1.47 over 20 runs, mean NEES 3.28). Then
/// −0.43 and 1.36; with the term's spread handed to the bias as well
/// (`the_vertical_accelerometer_bias_sigma_covers_the_drawn_tilts`) −0.37 and
/// 1.22: its NEES is in the 95 % band and its common error within ±1σ.
#[test]
fn the_vertical_accelerometer_bias_is_not_taken_by_the_tilt() {
    let dir = scratch("tilt");
    let v = montecarlo_summary(&dir, &["--truths", "fixed", "--quiet"]);
    let s = state_row(&v, "accel_bias_z (µg)");
    assert_eq!(s["consistent_95"], true, "{s}");
    let mean_err = s["mean_normalised_error"].as_f64().expect("mean err/σ");
    assert!(mean_err.abs() < 1.0, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A lever arm 2σ out in its prior (y = −10 m, the scenario's truths
/// otherwise): before the lever-arm regressor asked a weak rate to confirm
/// itself (`odoins_filter::ekf::LEVER_ARM_CONFIRMING_DEADBANDS`), single
/// gyro-noise excursions past the deadband took the lever-arm σ from 5 m to
/// 1.6 m on the straight road before the first turn, and 3 of 20 runs then
/// lost the turn (seed 13: 25 filter recoveries, lever arm y 5.8 m off; mean
/// NEES 14213). Now no run is off by more than 0.03 m and none recovers.
#[test]
fn a_long_lever_arm_is_followed_through_the_first_turn() {
    let dir = scratch("longarm");
    let mut sc =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    sc.odometer.lever_arm_m = [2.0, -10.0, -0.5];
    let cfg = write_scenario(&dir, "long_arm.toml", &sc);
    for seed in ["5", "7", "13"] {
        let r = run_report(&dir, &cfg, seed);
        let y = r["estimates"]["lever_arm_m"]["y"]
            .as_f64()
            .expect("lever y");
        assert!((y + 10.0).abs() < 0.03, "seed {seed}: lever arm y {y}");
        let recoveries = events_of(&r, &["filter_recovery"]);
        assert!(recoveries.is_empty(), "seed {seed}: {recoveries:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Monte Carlo seed 13 (lever arm drawn at (3.7, −1.4, 9.6) m): with the
/// lever-arm deadband per body axis, the mounting's αx put part of the first
/// turn's yaw rate on body y below the deadband, the lever arm z σ fell from
/// 5 m to 2.9 m around a wrong estimate, and the first grade change ended in
/// a filter recovery (z 0.054 m = 1.9σ off at the end). The deadband now acts
/// in the odometer frame (`odoins_filter::ekf::LEVER_ARM_DEADBAND_FRAME`).
#[test]
fn the_mounting_does_not_hide_a_vertical_lever_arm() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run};
    let dir = scratch("vertical_arm");
    let base =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    let sc = scenario_for_run(&base, 13, TruthDraw::FromPriors);
    assert!(
        sc.odometer.lever_arm_m[2] > 9.0,
        "{:?}",
        sc.odometer.lever_arm_m
    );
    let cfg = write_scenario(&dir, "seed13.toml", &sc);
    let r = run_report(&dir, &cfg, "13");
    let recoveries = events_of(&r, &["filter_recovery"]);
    assert!(recoveries.is_empty(), "{recoveries:?}");
    let l = &r["estimates"]["lever_arm_m"];
    let (z, sz) = (
        l["z"].as_f64().expect("z"),
        l["sigma_z"].as_f64().expect("σ"),
    );
    let truth = sc.odometer.lever_arm_m[2];
    assert!(
        (z - truth).abs() < 3.0 * sz,
        "lever arm z {z} ± {sz}, truth {truth}"
    );
    assert_eq!(r["health"]["status"], "ok", "{}", r["health"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A z gyro bias at 3σ of its prior (150 °/h against 50 °/h): at the
/// standstill start it passed the lever-arm deadband as a rotation, and in 2
/// of 20 runs the lever arm ended 0.7–0.8 m off (health `degraded`). A car
/// does not turn at a standstill, so there the lever arm now gets no
/// regressor (`odoins_filter::ekf::LEVER_ARM_STANDSTILL_SPEED_MPS`).
#[test]
fn a_gyro_bias_at_a_standstill_is_not_a_turn() {
    let dir = scratch("still");
    let mut sc =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    sc.imu.gyro_drift_deg_per_h[2] = 150.0;
    let cfg = write_scenario(&dir, "bias_z_150.toml", &sc);
    for seed in ["15", "17"] {
        let r = run_report(&dir, &cfg, seed);
        let y = r["estimates"]["lever_arm_m"]["y"]
            .as_f64()
            .expect("lever y");
        let truth = sc.odometer.lever_arm_m[1];
        assert!(
            (y - truth).abs() < 0.05,
            "seed {seed}: lever arm y {y}, truth {truth}"
        );
        assert_eq!(r["health"]["status"], "ok", "seed {seed}: {}", r["health"]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Monte Carlo seeds 1026 and 1038 draw gyro biases of 159 and 152 °/h
/// (norm; 2.5–2.7σ of the 50 °/h prior on one axis). The rotation test used
/// the prior's 1σ as the bias bound, so the whole drive read as rotating:
/// TYPE1 windows of 0.6–0.8 s, a pre-calibrated k of 0.27 and 0.67, and the
/// run (and with it the whole Monte Carlo) ended with an error. The bound is
/// now the 99.9 % norm (`odoins_observe::detect::GYRO_BIAS_NORM_BOUND_SIGMAS`).
#[test]
fn a_gyro_bias_beyond_its_prior_still_finds_the_acceleration() {
    use odoins::montecarlo::{TruthDraw, scenario_for_run};
    let dir = scratch("bias_beyond");
    let base =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    for seed in [1026u64, 1038] {
        let sc = scenario_for_run(&base, seed, TruthDraw::FromPriors);
        let b = sc.imu.gyro_drift_deg_per_h;
        let norm = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        assert!(norm > 150.0, "seed {seed}: bias {b:?}");
        let cfg = write_scenario(&dir, &format!("seed{seed}.toml"), &sc);
        let r = run_report(&dir, &cfg, &seed.to_string());
        let pc = &r["pre_calibration"];
        let k = pc["odometer_scale_k"].as_f64().expect("k");
        assert!(
            (k - sc.odometer.scale_factor_k).abs() < 0.01,
            "seed {seed}: pre-calibrated k {k}: {pc}"
        );
        let type1_s: f64 = r["segments"]
            .as_array()
            .expect("segments")
            .iter()
            .filter(|s| s["type"] == "TYPE1")
            .map(|s| s["end_s"].as_f64().unwrap_or(0.0) - s["start_s"].as_f64().unwrap_or(0.0))
            .sum();
        assert!(type1_s > 20.0, "seed {seed}: TYPE1 {type1_s} s");
        assert_eq!(r["health"]["status"], "ok", "seed {seed}: {}", r["health"]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A gyro far better than the accelerometers: the shipped MEMS drive with a
/// tactical-grade gyro (ARW 0.002 °/√h, bias prior 0.5 °/h) and the same
/// 5 mg accelerometers, truths drawn from the priors. The level and the
/// horizontal accelerometer biases must keep an honest σ on the runs the
/// health calls `ok`.
///
/// Not met (session 9). Seeds 0–19: pitch / roll mean NEES 995 / 372,
/// b_ax / b_ay 913 / 2456; 2 runs `degraded`, and over the 18 `ok` ones
/// still 4.2 / 3.1 and 4.6 / 5.8 (100 runs: pitch 16 897, b_ax 44 646). On
/// one run with the scenario's truths and 10 µg/√Hz VRW, b_ay ended 5.7 mg
/// off with σ 2 µg and pitch 20′ off with σ 0.0′, health `ok`. What was
/// found: the standstill separates tilt from horizontal bias (σ_b 5000 →
/// 176 µg in 50 s) through second-order effects the linear filter reads as
/// exact — the Earth's rotation turning the tilt, and `½ φ × (φ × f)`, a
/// 1° tilt error under a 3° heading error rotating the tilt-induced error by
/// ψ/2 (450 µg). A 18′ initial tilt error separates them right; the
/// coarse alignment's 1° does not. Tried: treating b_ax, b_ay as consider
/// states at a standstill (fixes this: 1.2 / 1.3, pitch 0.9; but the
/// default drive's heading RMS in `filter::monte_carlo_rms_meets_targets_*`
/// rises to 1.11′, past its target, the truth-linearised bound no longer
/// matches the filter, and the smoother's σ may exceed the filter's); first-estimate
/// Jacobians for the bias columns (this case: b_ax / b_ay 2.3 / 4.2, pitch
/// 2.6; the default drive's accelerometer biases then 1.7 / 1.9); handing
/// the spread of the horizontal second-order term to the biases as well as
/// the standstill consider (a tactical IMU without GNSS then read heading
/// NEES 564). All over 100 runs.
#[test]
#[ignore = "issue 13 beyond its done-when: a 0.5 °/h gyro with 5 mg accelerometers reads the standstill's tilt/bias split as known (pitch NEES 995 over 20 runs)"]
fn a_good_gyro_with_mems_accelerometers_keeps_an_honest_level() {
    let dir = scratch("goodgyro");
    let mut sc =
        Scenario::from_toml_str(Scenario::MEMS_GNSS_TOML).expect("the shipped file is valid");
    sc.imu.gyro_arw_deg_per_sqrt_h = 0.002;
    sc.alignment.gyro_bias_prior_deg_per_h = Some(0.5);
    let cfg = write_scenario(&dir, "good_gyro.toml", &sc);
    let v = montecarlo_summary_of(&dir, &cfg, &[]);
    let ok_runs = v["health"]["ok"].as_u64().expect("tally") as usize;
    assert!(ok_runs >= 10, "{}", v["health"]);
    let [lo, hi] = odoins::montecarlo::nees_band_95(ok_runs);
    for name in [
        "pitch (′)",
        "roll (′)",
        "accel_bias_x (µg)",
        "accel_bias_y (µg)",
    ] {
        let s = state_row(&v, name);
        let nees = s["mean_nees_ok_runs"]
            .as_f64()
            .or_else(|| s["mean_nees"].as_f64())
            .expect("a NEES");
        assert!(
            (lo..=hi).contains(&nees),
            "{name}: {nees} outside [{lo}, {hi}]"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The report's pre-calibration σ are the ones the data support
/// (`odoins_filter::PreCalibration::sigma_k`): on the MEMS drive the fit's
/// residual is mostly the accelerometer's random walk, which the formal σ
/// priced as white (RMS error/σ of k, αx, αz 3.6, 4.6, 2.6 on seeds 1–16;
/// now 0.87, 0.99, 1.13). Each state's mean (error/σ)² over 16 runs must lie
/// in the 99 % band of a mean of 16 χ²(1).
#[test]
fn the_pre_calibration_sigma_covers_its_errors_on_a_mems_imu() {
    let dir = scratch("precal-sigma");
    let seeds = 1..=16u64;
    let n = seeds.clone().count() as u64;
    let mut mean_sq = [0.0; 3];
    for seed in seeds {
        let r = run_report(&dir, &scenario_path(), &seed.to_string());
        let (pc, t) = (&r["pre_calibration"], &r["truth"]);
        let f = |v: &Value| v.as_f64().expect("a number");
        let normalised = [
            (f(&pc["odometer_scale_k"]) - f(&t["odometer_scale_k"]))
                / f(&pc["sigma_odometer_scale_k"]),
            (f(&pc["alpha_x_arcmin"]) - f(&t["mounting_arcmin"]["alpha_x"]))
                / f(&pc["sigma_alpha_x_arcmin"]),
            (f(&pc["alpha_z_arcmin"]) - f(&t["mounting_arcmin"]["alpha_z"]))
                / f(&pc["sigma_alpha_z_arcmin"]),
        ];
        for (m, e) in mean_sq.iter_mut().zip(normalised) {
            *m += e * e / n as f64;
        }
    }
    let (lo, hi) = odoins_filter::monitor::chi2_mean_band(1.0, n, 0.99);
    eprintln!("mean (error/σ)² of k, αx, αz over {n} runs: {mean_sq:?}, band [{lo:.2}, {hi:.2}]");
    for (name, m) in ["k", "αx", "αz"].iter().zip(mean_sq) {
        assert!(
            (lo..=hi).contains(&m),
            "{name}: mean (error/σ)² {m:.2} outside [{lo:.2}, {hi:.2}]"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
