//! Monte Carlo summaries: RMS error and mean NEES per estimated state over seeded runs.
//!
//! For a scalar state, NEES = (error/σ)²; over N independent runs of a consistent filter
//! the mean NEES is χ²(N)/N distributed, so its two-sided 95 % interval is
//! `[χ²_{0.025}(N)/N, χ²_{0.975}(N)/N]` (Wilson–Hilferty approximation, good to
//! < 1 % for N ≥ 10).
//!
//! **What the runs vary.** Each run draws a new noise seed and, by default
//! ([`TruthDraw::FromPriors`]), new truths for the states whose estimate
//! keeps part of its prior on this drive: the gyro and accelerometer biases
//! from the priors the estimator is told (`N(0, σ²)`: the scenario's
//! `[alignment]` bias priors, else [`crate::settings::DEFAULT_NOISE`]),
//! the lever arm from its prior (`N(0, σ²)` per axis,
//! [`crate::settings::LEVER_ARM_PRIOR_SIGMA_M`]). With a fixed truth the error
//! of a weakly observable state (z-gyro drift, horizontal accelerometer bias,
//! forward lever arm) keeps a fixed share of (truth − prior mean), so its NEES
//! would read low or high for that truth rather than test consistency. `k`,
//! the mounting angles and the attitude get their priors from the data
//! (pre-calibration, coarse alignment), so the scenario's values stay.
//! [`TruthDraw::Fixed`] keeps every truth of the scenario.

use serde::{Deserialize, Serialize};

use odoins_sim::Scenario;

use crate::report::{Estimates, Report};

/// One state's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateStats {
    /// State name with unit.
    pub state: String,
    /// RMS of estimate − truth.
    pub rms_error: f64,
    /// RMS of the filter's 1σ.
    pub rms_sigma: f64,
    /// Mean of (error/σ)².
    pub mean_nees: f64,
    /// Mean of error/σ: a consistent filter's is N(0, 1/N) over N runs, so
    /// beyond ±1.96/√N it says the error has a part common to the runs (a
    /// modelling error that the same drive repeats), which the NEES alone
    /// cannot tell from a σ that is too small.
    #[serde(default)]
    pub mean_normalised_error: f64,
    /// Whether the mean NEES is inside the 95 % interval.
    pub consistent_95: bool,
    /// Mean NEES over the runs whose health was `ok` only (absent when every
    /// run was `ok`, or none was). The pipeline's promise is "σ honest, or
    /// the run flagged": this is the number that promise is judged by, and
    /// beside [`StateStats::mean_nees`] it says how much of an inconsistency
    /// the health checks caught.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_nees_ok_runs: Option<f64>,
    /// Why the state has no NEES: no run reported a σ for it (e.g. a heading
    /// that the gyro cannot observe, reported without σ), with the reports'
    /// own observability verdict where they give one. Such a state is neither
    /// consistent nor inconsistent; it is excluded, not hidden.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub excluded: Option<String>,
}

/// The Monte Carlo summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Runs.
    pub runs: usize,
    /// Wall time (s).
    pub wall_s: f64,
    /// 95 % interval of a consistent filter's mean NEES.
    pub nees_interval_95: [f64; 2],
    /// The family-wise 95 % interval ([`nees_band_family_95`]) over the states
    /// with a NEES: a consistent filter has all of them inside it in 95 % of
    /// Monte Carlos, where it has all inside [`Summary::nees_interval_95`]
    /// only `0.95^states` of the time (46 % for 15 states).
    #[serde(default)]
    pub nees_interval_family_95: [f64; 2],
    /// How many states have a NEES (those not [`StateStats::excluded`]): the
    /// count [`Summary::nees_interval_family_95`] is taken over and the
    /// rendered family line names (0 in summaries written before it existed).
    #[serde(default)]
    pub judged_states: usize,
    /// What the runs took as the truth ([`TruthDraw`]).
    #[serde(default)]
    pub truths: String,
    /// Per state.
    pub states: Vec<StateStats>,
    /// The runs' health verdicts (absent in summaries written before it existed).
    #[serde(default)]
    pub health: HealthTally,
}

/// How many runs each health verdict had, and which seeds were not `ok`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HealthTally {
    /// Runs with health `ok`.
    pub ok: usize,
    /// Runs with health `degraded`.
    pub degraded: usize,
    /// Runs with health `failed`.
    pub failed: usize,
    /// Seeds of the runs that were not `ok`, in run order.
    pub not_ok_seeds: Vec<u64>,
    /// Runs that ended with an error instead of a report (no statistics
    /// include them), in seed order.
    #[serde(default)]
    pub aborted: Vec<AbortedRun>,
}

/// A Monte Carlo run that ended with an error: on simulated data that is a
/// failure of the pipeline, so the summary names it instead of stopping at it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AbortedRun {
    /// The run's seed.
    pub seed: u64,
    /// The error, as the CLI prints it.
    pub error: String,
}

/// What each Monte Carlo run takes as the truth (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TruthDraw {
    /// Biases and lever arm drawn from the priors, per seed.
    FromPriors,
    /// The scenario's own values in every run.
    Fixed,
}

/// The scenario of run `seed`: `base` with the truths [`TruthDraw`] says,
/// drawn from a generator of its own seeded by `seed` (so the sensor noise of
/// the run, seeded by `seed` in the simulator, is not disturbed).
pub fn scenario_for_run(base: &Scenario, seed: u64, draw: TruthDraw) -> Scenario {
    let mut s = base.clone();
    if draw == TruthDraw::Fixed {
        return s;
    }
    // The priors the estimator is told for this scenario (`[alignment]`, else the defaults).
    let gyro_sigma = crate::settings::gyro_bias_prior_deg_per_h(base);
    let accel_sigma = crate::settings::accel_bias_prior_ug(base);
    let mut g = Normals::new(seed);
    for a in 0..3 {
        s.imu.gyro_drift_deg_per_h[a] = gyro_sigma * g.draw();
        s.imu.accel_bias_ug[a] = accel_sigma * g.draw();
        s.odometer.lever_arm_m[a] = crate::settings::LEVER_ARM_PRIOR_SIGMA_M * g.draw();
    }
    s.name = format!("{} (truths drawn from the priors, seed {seed})", base.name);
    s
}

/// Run `seed`'s start heading (deg, clockwise from north) when the Monte
/// Carlo draws it (`odoins montecarlo --heading drawn`): uniform on
/// [0°, 360°), from a generator of its own (apart from the truths' and the
/// noise's). A scenario drives one way; what depends on the direction of
/// travel (the Earth rate's projection, above all when the heading is
/// unobservable and the run starts from an arbitrary one) shows only when
/// the runs start at many headings.
pub fn drawn_start_heading_deg(seed: u64) -> f64 {
    let mut g = Normals::new(seed ^ 0x6865_6164_696e_6721);
    360.0 * (1.0 - g.uniform())
}

/// Standard normal draws: SplitMix64 (Steele, Lea & Flood 2014) into
/// Box–Muller. Statistical quality far beyond what nine draws a run need;
/// no dependency for it. Also the crate's tests' seeded noise.
pub(crate) struct Normals {
    state: u64,
    spare: Option<f64>,
}

impl Normals {
    pub(crate) fn new(seed: u64) -> Self {
        // A fixed offset keeps these draws apart from anything else seeded by `seed`.
        Self {
            state: seed ^ 0x6f64_6f69_6e73_7472,
            spare: None,
        }
    }
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        // 53 random bits in (0, 1].
        ((z >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
    pub(crate) fn draw(&mut self) -> f64 {
        if let Some(x) = self.spare.take() {
            return x;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

type Pick = fn(&Estimates) -> Option<f64>;

fn picks() -> Vec<(&'static str, Pick, Pick)> {
    vec![
        (
            "k",
            |e| Some(e.odometer_scale_k),
            |e| e.sigma_odometer_scale_k,
        ),
        (
            "alpha_x (′)",
            |e| Some(e.mounting_arcmin.alpha_x),
            |e| e.mounting_arcmin.sigma_alpha_x,
        ),
        (
            "alpha_z (′)",
            |e| Some(e.mounting_arcmin.alpha_z),
            |e| e.mounting_arcmin.sigma_alpha_z,
        ),
        (
            "lever_x (m)",
            |e| Some(e.lever_arm_m.x),
            |e| e.lever_arm_m.sigma_x,
        ),
        (
            "lever_y (m)",
            |e| Some(e.lever_arm_m.y),
            |e| e.lever_arm_m.sigma_y,
        ),
        (
            "lever_z (m)",
            |e| Some(e.lever_arm_m.z),
            |e| e.lever_arm_m.sigma_z,
        ),
        (
            "gyro_bias_x (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.x),
            |e| e.gyro_bias_deg_per_h.sigma_x,
        ),
        (
            "gyro_bias_y (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.y),
            |e| e.gyro_bias_deg_per_h.sigma_y,
        ),
        (
            "gyro_bias_z (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.z),
            |e| e.gyro_bias_deg_per_h.sigma_z,
        ),
        (
            "accel_bias_x (µg)",
            |e| Some(e.accel_bias_ug.x),
            |e| e.accel_bias_ug.sigma_x,
        ),
        (
            "accel_bias_y (µg)",
            |e| Some(e.accel_bias_ug.y),
            |e| e.accel_bias_ug.sigma_y,
        ),
        (
            "accel_bias_z (µg)",
            |e| Some(e.accel_bias_ug.z),
            |e| e.accel_bias_ug.sigma_z,
        ),
        (
            "pitch (′)",
            |e| Some(e.attitude_deg.pitch * 60.0),
            |e| e.attitude_deg.sigma_pitch.map(|s| s * 60.0),
        ),
        (
            "roll (′)",
            |e| Some(e.attitude_deg.roll * 60.0),
            |e| e.attitude_deg.sigma_roll.map(|s| s * 60.0),
        ),
        (
            "heading (′)",
            |e| Some(e.attitude_deg.heading * 60.0),
            |e| e.attitude_deg.sigma_heading.map(|s| s * 60.0),
        ),
    ]
}

/// One `run` report's error and 1σ per state (the states of the summary, in
/// its order, units in the names); `None` where the report has no errors or σ.
pub fn errors_and_sigmas(r: &Report) -> Vec<(&'static str, Option<f64>, Option<f64>)> {
    picks()
        .into_iter()
        .map(|(name, value, sigma)| (name, r.errors.as_ref().and_then(value), sigma(&r.estimates)))
        .collect()
}

/// Quantile of χ²(n)/n by Wilson–Hilferty, for the standard-normal quantile `z`.
fn chi2_mean_quantile(n: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * n);
    (1.0 - a + z * a.sqrt()).powi(3)
}

/// The two-sided 95 % interval of a consistent filter's mean NEES over
/// `runs` runs of a scalar state (χ²(runs)/runs; `runs` taken as at least 1).
pub fn nees_band_95(runs: usize) -> [f64; 2] {
    let n = runs.max(1) as f64;
    [
        chi2_mean_quantile(n, -1.959_964),
        chi2_mean_quantile(n, 1.959_964),
    ]
}

/// The family-wise two-sided 95 % interval of the mean NEES of `states`
/// scalar states over `runs` runs: each state's interval at coverage
/// `1 − 0.05/states` (Bonferroni; [`odoins_filter::monitor::chi2_mean_band`]), so that a consistent filter has all
/// `states` inside in at least 95 % of Monte Carlos. Why: judged one by one
/// against [`nees_band_95`], 15 consistent states all pass only
/// 0.95¹⁵ = 46 % of the time, so one state outside is what chance gives about
/// half the time (issue 13's 20-run MEMS check).
pub fn nees_band_family_95(runs: usize, states: usize) -> [f64; 2] {
    let coverage = 1.0 - 0.05 / states.max(1) as f64;
    let (lo, hi) = odoins_filter::monitor::chi2_mean_band(1.0, runs.max(1) as u64, coverage);
    [lo, hi]
}

/// Summarises `run` reports (each must carry `errors`) of runs whose truths
/// were drawn as [`TruthDraw::FromPriors`], the `odoins montecarlo` default;
/// the runs' seeds are taken to be their indices (`HealthTally::not_ok_seeds`).
pub fn summarise(reports: &[Report], wall_s: f64) -> Summary {
    let seeds: Vec<u64> = (0..reports.len() as u64).collect();
    summarise_draw(reports, &seeds, wall_s, TruthDraw::FromPriors)
}

/// [`summarise`] of runs whose truths were drawn as `draw`; `seeds[i]` is
/// the seed of `reports[i]` (for [`HealthTally::not_ok_seeds`]).
pub fn summarise_draw(reports: &[Report], seeds: &[u64], wall_s: f64, draw: TruthDraw) -> Summary {
    use crate::health::Status;
    debug_assert_eq!(seeds.len(), reports.len(), "one seed per report");
    let n = reports.len().max(1) as f64;
    let [lo, hi] = nees_band_95(reports.len());
    let is_ok = |r: &Report| r.health.status == Status::Ok;
    let mut health = HealthTally::default();
    for (r, &seed) in reports.iter().zip(seeds) {
        match r.health.status {
            Status::Ok => health.ok += 1,
            Status::Degraded => health.degraded += 1,
            Status::Failed => health.failed += 1,
        }
        if !is_ok(r) {
            health.not_ok_seeds.push(seed);
        }
    }
    let n_ok = health.ok;
    let states: Vec<StateStats> = picks()
        .into_iter()
        .map(|(name, value, sigma)| {
            let (mut se, mut ss, mut nees, mut z, mut nees_ok) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for r in reports {
                let e = r.errors.as_ref().and_then(value).unwrap_or(f64::NAN);
                let s = sigma(&r.estimates).unwrap_or(f64::NAN);
                se += e * e;
                ss += s * s;
                nees += (e / s).powi(2);
                z += e / s;
                if is_ok(r) {
                    nees_ok += (e / s).powi(2);
                }
            }
            let mean_nees = nees / n;
            let mean_nees_ok_runs =
                (n_ok > 0 && n_ok < reports.len()).then(|| nees_ok / n_ok as f64);
            let excluded = reports
                .iter()
                .all(|r| sigma(&r.estimates).is_none())
                .then(|| excluded_reason(name, reports));
            StateStats {
                state: name.to_owned(),
                rms_error: (se / n).sqrt(),
                rms_sigma: (ss / n).sqrt(),
                mean_nees,
                mean_normalised_error: z / n,
                consistent_95: mean_nees >= lo && mean_nees <= hi,
                mean_nees_ok_runs,
                excluded,
            }
        })
        .collect();
    let judged = states.iter().filter(|s| s.excluded.is_none()).count();
    Summary {
        runs: reports.len(),
        wall_s,
        nees_interval_95: [lo, hi],
        nees_interval_family_95: nees_band_family_95(reports.len(), judged),
        judged_states: judged,
        truths: match draw {
            TruthDraw::FromPriors => {
                "biases and lever arm drawn from the priors per run; k, mounting and attitude \
                 as in the scenario"
            }
            TruthDraw::Fixed => "the scenario's own truths in every run",
        }
        .to_owned(),
        states,
        health,
    }
}

/// Why a state without σ in every report is excluded: the first report's
/// observability verdict for it, where the summary's state maps to one.
fn excluded_reason(name: &str, reports: &[Report]) -> String {
    let key = match name {
        "heading (′)" => Some(odoins_odometer::State::PhiU.name()),
        _ => None,
    };
    let verdict = key.and_then(|k| reports.first()?.observability.get(k));
    match verdict {
        Some(v) => format!("{}: {}", v.verdict, v.reason),
        None => "no run reported a σ for it".to_owned(),
    }
}

/// The summary as a table ([`crate::table::montecarlo`]), with the excluded
/// states and why after it.
pub fn render(s: &Summary) -> String {
    let table = crate::table::montecarlo(s);
    // The table's first line is its title; the truths drawn follow it.
    let mut out = match table.split_once('\n') {
        Some((title, rest)) => format!("{title}\ntruths: {}\n{rest}", s.truths),
        None => table,
    };
    for st in &s.states {
        if let Some(why) = &st.excluded {
            out.push_str(&format!("excluded (no NEES): {}: {why}\n", st.state));
        }
    }
    let [flo, fhi] = s.nees_interval_family_95;
    let outside: Vec<String> = s
        .states
        .iter()
        .filter(|st| st.excluded.is_none() && !(flo..=fhi).contains(&st.mean_nees))
        .map(|st| format!("{} {:.3}", st.state, st.mean_nees))
        .collect();
    out.push_str(&format!(
        "family-wise 95 % (all {} states at once, each in [{flo:.3}, {fhi:.3}]): {}\n",
        // A summary written before the count was stored reads 0: count them.
        if s.judged_states > 0 {
            s.judged_states
        } else {
            s.states.iter().filter(|st| st.excluded.is_none()).count()
        },
        if outside.is_empty() {
            "every state in band".to_owned()
        } else {
            format!("outside: {}", outside.join(", "))
        }
    ));
    out.push_str(&render_health(s));
    out
}

/// The health line: the verdicts, and where some runs were not `ok`, the
/// states whose mean NEES over the `ok` runs alone is still outside the band
/// (χ² band of that many runs), i.e. what the health checks did not catch.
fn render_health(s: &Summary) -> String {
    let h = &s.health;
    let mut out = format!(
        "health: {} ok, {} degraded, {} failed",
        h.ok, h.degraded, h.failed
    );
    if !h.not_ok_seeds.is_empty() {
        let seeds: Vec<String> = h.not_ok_seeds.iter().map(u64::to_string).collect();
        out.push_str(&format!(" (not ok: seeds {})", seeds.join(", ")));
    }
    out.push('\n');
    for a in &h.aborted {
        out.push_str(&format!(
            "aborted: seed {} (not in the statistics): {}\n",
            a.seed, a.error
        ));
    }
    if h.ok > 0 && h.ok < s.runs {
        let [lo, hi] = nees_band_95(h.ok);
        let outside: Vec<String> = s
            .states
            .iter()
            .filter_map(|st| {
                let v = st.mean_nees_ok_runs?;
                (!(lo..=hi).contains(&v)).then(|| format!("{} {v:.3}", st.state))
            })
            .collect();
        out.push_str(&format!(
            "over the {} ok runs (band [{lo:.3}, {hi:.3}]): {}\n",
            h.ok,
            if outside.is_empty() {
                "every state's mean NEES in band".to_owned()
            } else {
                format!("outside: {}", outside.join(", "))
            }
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawn_truths_follow_the_priors_and_fixed_keeps_the_scenario() {
        let base = Scenario::paper_table1();
        assert_eq!(scenario_for_run(&base, 3, TruthDraw::Fixed), base);
        let n = 400;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for seed in 0..n {
            let s = scenario_for_run(&base, seed, TruthDraw::FromPriors);
            let z = s.odometer.lever_arm_m[1] / crate::settings::LEVER_ARM_PRIOR_SIGMA_M;
            sum += z;
            sum_sq += z * z;
            assert_eq!(s.segments, base.segments);
            assert_eq!(s.odometer.scale_factor_k, base.odometer.scale_factor_k);
        }
        let (mean, var) = (sum / n as f64, sum_sq / n as f64);
        // 400 draws: mean within 4/√400 = 0.2, variance within 0.3 of 1.
        assert!(mean.abs() < 0.2 && (var - 1.0).abs() < 0.3, "{mean} {var}");
        assert_ne!(
            scenario_for_run(&base, 1, TruthDraw::FromPriors),
            scenario_for_run(&base, 2, TruthDraw::FromPriors)
        );
    }

    /// The drawn start headings lie on [0°, 360°), repeat per seed and fill
    /// the circle evenly.
    #[test]
    fn drawn_start_headings_cover_the_circle_and_repeat_per_seed() {
        let h: Vec<f64> = (0..400).map(drawn_start_heading_deg).collect();
        assert!(h.iter().all(|x| (0.0..360.0).contains(x)));
        assert_eq!(drawn_start_heading_deg(7), drawn_start_heading_deg(7));
        // Every 45° sector gets its share (50 expected, 3.5σ ≈ 23).
        for k in 0..8 {
            let n = h.iter().filter(|x| (**x / 45.0) as usize == k).count();
            assert!((27..=73).contains(&n), "sector {k}: {n}");
        }
    }

    /// A run that ended with an error is named, with its seed and message, and
    /// kept out of the statistics (the CLI then exits non-zero).
    #[test]
    fn an_aborted_run_is_named_in_the_summary() {
        let mut s = summarise_draw(&[], &[], 0.0, TruthDraw::FromPriors);
        s.health.aborted.push(AbortedRun {
            seed: 1026,
            error: "alignment: k = 0.27".to_owned(),
        });
        let text = render(&s);
        assert!(
            text.contains("aborted: seed 1026 (not in the statistics): alignment: k = 0.27"),
            "{text}"
        );
        let json = serde_json::to_string(&s).expect("serialises");
        let back: Summary = serde_json::from_str(&json).expect("parses");
        assert_eq!(back.health.aborted, s.health.aborted);
    }

    /// The count of judged states is stored once: it is the states with a
    /// NEES, the family line prints it, and a summary written before the
    /// field existed still reads (as 0).
    #[test]
    fn the_judged_state_count_is_stored_and_old_summaries_read() {
        let mut s = summarise_draw(&[], &[], 0.0, TruthDraw::FromPriors);
        // No report gives a σ: every state is excluded.
        assert_eq!(s.judged_states, 0);
        assert!(s.states.iter().all(|st| st.excluded.is_some()));
        s.judged_states = 7;
        assert!(
            render(&s).contains("all 7 states at once"),
            "{}",
            render(&s)
        );
        let mut json: serde_json::Value = serde_json::to_value(&s).expect("serialises");
        assert_eq!(json["judged_states"], 7);
        json.as_object_mut()
            .expect("an object")
            .remove("judged_states");
        let back: Summary = serde_json::from_value(json).expect("an old summary parses");
        assert_eq!(back.judged_states, 0);
    }

    /// The family-wise band: with one state it is the per-state band, with 15
    /// it is wider (each at 99.67 %).
    #[test]
    fn the_family_wise_band_widens_each_state_s_interval() {
        let one = nees_band_family_95(20, 1);
        let per_state = nees_band_95(20);
        assert!((one[0] - per_state[0]).abs() < 1e-4 && (one[1] - per_state[1]).abs() < 1e-4);
        let [lo, hi] = nees_band_family_95(20, 15);
        assert!(lo < per_state[0] && hi > per_state[1], "{lo} {hi}");
        // χ²(20) quantiles at 0.1667 % and 99.8333 %: 6.351 and 43.668 (by
        // integrating the χ² density; Wilson–Hilferty is good to 1 % here).
        assert!(
            (lo * 20.0 - 6.351).abs() < 0.1 && (hi * 20.0 - 43.668).abs() < 0.4,
            "{lo} {hi}"
        );
    }

    #[test]
    fn wilson_hilferty_matches_tabulated_chi_square() {
        // χ²_{0.975}(100) = 129.561, χ²_{0.025}(100) = 74.222 (standard tables).
        assert!((chi2_mean_quantile(100.0, 1.959_964) * 100.0 - 129.561).abs() < 0.1);
        assert!((chi2_mean_quantile(100.0, -1.959_964) * 100.0 - 74.222).abs() < 0.1);
    }
}
