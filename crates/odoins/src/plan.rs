//! `odoins plan`: what accuracy a drive will give, before it is driven, and which
//! change to the drive (or to the sensors) would reach a target.
//!
//! The prediction is the covariance of the fine alignment's EKF linearised about
//! the scenario's noise-free truth ([`odoins_filter::CovarianceBound`]: the
//! posterior Cramér–Rao bound for the filter's model), with the configuration the
//! CLI gives `run` — [`Settings`] from the scenario's sensors (or a `--sensors`
//! file) and [`Settings::align_config`] — so priors and noise are the shipped
//! ones and follow them when they change. No random numbers: the same scenario
//! gives the same figures, bit for bit.
//!
//! The nominal drive is the simulator's noise-free output at a fifth of the
//! scenario's rate where the update interval allows (100 Hz → 20 Hz, two
//! intervals per 10 Hz update): the interval means the EKF forms over ten
//! samples are then trapezoid rules over three epochs, which moves no σ of the
//! default drive by more than 1 % (heading: 0.5 %; a test) and makes the whole plan a few
//! milliseconds. The segments and observability verdicts are
//! `odoins-observe`'s analysis of the same noise-free drive.
//!
//! [`advice`] searches a library of manoeuvres for the shortest change that
//! reaches `--targets`, each candidate scored by re-running the bound.
//! [`remedy`] runs the same bound on a *recorded* drive (linearised about the
//! trajectory its sensors give) and continues it with each manoeuvre: the
//! computed remedies of `odoins observe`.

pub mod advice;
pub mod remedy;
pub mod targets;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use odoins_attitude::RAD_PER_ARCMIN;
use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_filter::consider::NC;
use odoins_filter::{AlignConfig, BoundRow, CovarianceBound, FilterError, NominalEpoch, idx};
use odoins_odometer::{OdometerModel, State};
use odoins_sim::{Scenario, SimError, SimOutput};
use odoins_strapdown::{Geodetic, SampleInterval};
use serde::{Deserialize, Serialize};

use crate::cli::{CliError, EXIT_OK};
use crate::io;
use crate::pipeline::{self, PipelineError, Settings, Start};
use crate::report::{Estimates, Segment, Verdict, truth_of};

pub use advice::{Advice, Change};
pub use targets::{Target, TargetKey, parse_targets};

/// Schema of the plan report.
pub const SCHEMA: &str = "odoins-plan/1";

/// A failure of the planner.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The scenario could not be simulated.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The bound's recursion failed (an invalid configuration or a covariance
    /// that lost positive definiteness).
    #[error("bound: {0}")]
    Filter(#[from] FilterError),
    /// The observability analysis failed.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// The bound of one scenario: final σ and their history.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Final 1σ of every error state ([`idx::NAMES`] order, SI).
    pub sigma: [f64; idx::N],
    /// Final 1σ of pitch, roll, heading (rad).
    pub sigma_euler_rad: [f64; 3],
    /// History (1 Hz).
    pub history: Vec<BoundRow>,
    /// The noise-free simulation it is linearised about.
    pub nominal: SimOutput,
    /// Rate the recursion ran at (Hz).
    pub bound_rate_hz: f64,
    /// Time to simulate the nominal drive (ms).
    pub simulate_ms: f64,
    /// Time of the recursion (ms).
    pub bound_ms: f64,
    /// With `[imu_errors]` declared: posterior and prior 1σ of the 18 IMU
    /// errors as estimated states ([`CovarianceBound::imu_error_sigma`]).
    pub imu_error_sigma: Option<([f64; NC], [f64; NC])>,
}

impl Prediction {
    /// The σ of a target's quantity, in SI (rad, m, dimensionless).
    pub fn sigma_of(&self, key: TargetKey) -> f64 {
        key.sigma_in(&self.sigma, &self.sigma_euler_rad)
    }
}

/// The settings `run` gives a scenario: the scenario's own data sheet.
pub fn settings_for(sc: &Scenario) -> Settings {
    Settings::from_sensors(&pipeline::sensors_for_scenario(sc))
}

/// The largest divisor `d` of the update interval (in samples) among 5, 2, 1 for
/// which the scenario at `rate_hz / d` is still a whole number of samples and
/// within the simulator's rates.
fn decimation(sc: &Scenario, update_every: usize) -> usize {
    for d in [5usize, 2] {
        if !update_every.is_multiple_of(d) {
            continue;
        }
        let mut s = sc.clone();
        s.rate_hz = sc.rate_hz / d as f64;
        if s.validate().is_ok() {
            return d;
        }
    }
    1
}

/// The bound of `sc` with `settings` (see the module doc).
pub fn predict(sc: &Scenario, settings: &Settings) -> Result<Prediction, PlanError> {
    sc.validate()?;
    let probe = settings.align_config(Start::SelfContained);
    predict_at(sc, settings, decimation(sc, probe.update_every_samples))
}

/// [`predict`] with the nominal drive at `sc.rate_hz / d` (`d` must divide the
/// update interval in samples and leave a valid scenario).
pub fn predict_at(sc: &Scenario, settings: &Settings, d: usize) -> Result<Prediction, PlanError> {
    predict_with(
        sc,
        &|nominal| settings.align_config(pipeline::start_for(sc, nominal)),
        d,
    )
}

/// The recursion with the filter configuration `cfg_of` gives for the nominal
/// drive (the CLI's: [`predict_at`]; a test's own priors otherwise).
pub fn predict_with(
    sc: &Scenario,
    cfg_of: &dyn Fn(&SimOutput) -> AlignConfig,
    d: usize,
) -> Result<Prediction, PlanError> {
    let t0 = Instant::now();
    let mut nf = sc.noise_free();
    nf.rate_hz = sc.rate_hz / d as f64;
    let nominal = odoins_sim::simulate(&nf, 0)?;
    let t1 = Instant::now();
    let cfg = cfg_of(&nominal);
    let dt = SampleInterval::from_hz(sc.rate_hz).map_err(|_| SimError::InvalidField {
        field: "rate_hz",
        value: sc.rate_hz,
        reason: "must be positive",
    })?;
    let h_sub = d as f64 / sc.rate_hz;
    let tp = &nominal.truth_params;
    let odometer = OdometerModel {
        k: tp.odometer_k,
        mounting: tp.mounting,
        lever_arm_b: tp.lever_arm_b_m,
    };
    let mut bound = CovarianceBound::new(&cfg, &odometer, dt, d, &epoch_of(&nominal.truth[0]))?;
    remedy::push_simulation(&mut bound, &nominal, h_sub)?;
    let imu_error_sigma = bound.imu_error_sigma();
    let r = bound.finish();
    let t2 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(Prediction {
        sigma: r.sigma(),
        sigma_euler_rad: r.sigma_euler_rad,
        history: r.history,
        nominal,
        bound_rate_hz: nf.rate_hz,
        simulate_ms: ms(t0, t1),
        bound_ms: ms(t1, t2),
        imu_error_sigma,
    })
}

/// Names of the 18 IMU errors ([`odoins_filter::consider`]'s order): scale
/// factors `s_g*`, `s_a*`; misalignments `m_g_ij`, `m_a_ij` (sensor axis `i`,
/// body axis `j`).
pub const IMU_ERROR_NAMES: [&str; NC] = [
    "s_gx", "s_gy", "s_gz", "m_g_xy", "m_g_xz", "m_g_yx", "m_g_yz", "m_g_zx", "m_g_zy", "s_ax",
    "s_ay", "s_az", "m_a_xy", "m_a_xz", "m_a_yx", "m_a_yz", "m_a_zx", "m_a_zy",
];

/// An IMU error is `observable` when the drive takes its σ to at most this
/// fraction of the prior's (the bound, the errors estimated).
pub const IMU_ERROR_OBSERVABLE_RATIO: f64 = 0.5;
/// … `weakly_observable` up to this fraction, `unobservable` above it.
pub const IMU_ERROR_WEAK_RATIO: f64 = 0.9;

/// Verdicts of the IMU errors from their posterior and prior σ (see
/// [`IMU_ERROR_OBSERVABLE_RATIO`], [`IMU_ERROR_WEAK_RATIO`]).
pub fn imu_error_verdicts(posterior: &[f64; NC], prior: &[f64; NC]) -> Vec<(String, Verdict)> {
    (0..NC)
        .filter(|&k| prior[k] > 0.0)
        .map(|k| {
            let r = posterior[k] / prior[k];
            let verdict = if r <= IMU_ERROR_OBSERVABLE_RATIO {
                "observable"
            } else if r <= IMU_ERROR_WEAK_RATIO {
                "weakly_observable"
            } else {
                "unobservable"
            };
            (
                IMU_ERROR_NAMES[k].to_owned(),
                Verdict {
                    verdict: verdict.to_owned(),
                    reason: format!(
                        "the bound with the IMU errors estimated from their declared prior \
                         (σ {:.3e}): posterior/prior σ {r:.3} (observable ≤ \
                         {IMU_ERROR_OBSERVABLE_RATIO}, weak ≤ {IMU_ERROR_WEAK_RATIO}, else \
                         unobservable)",
                        prior[k]
                    ),
                    remedy: None,
                },
            )
        })
        .collect()
}

/// The bound's epoch of a noise-free truth sample.
pub(crate) fn epoch_of(t: &odoins_sim::TruthSample) -> NominalEpoch {
    NominalEpoch {
        c_b_n: t.c_b_n,
        v_n: t.v_n,
        pos: Geodetic {
            lat_rad: t.pos.lat_rad,
            lon_rad: t.pos.lon_rad,
            height_m: t.pos.height_m,
        },
        omega_nb_b: t.omega_nb_b,
    }
}

/// One row of the σ history, in the report's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HistoryRow {
    /// Time (s).
    pub t_s: f64,
    /// 1σ of k.
    pub sigma_odometer_scale_k: f64,
    /// 1σ of αx (arcmin).
    pub sigma_alpha_x_arcmin: f64,
    /// 1σ of αz (arcmin).
    pub sigma_alpha_z_arcmin: f64,
    /// 1σ of the lever arm x, y, z (m).
    pub sigma_lever_arm_m: [f64; 3],
    /// 1σ of the gyro bias x, y, z (deg/h).
    pub sigma_gyro_bias_deg_per_h: [f64; 3],
    /// 1σ of the accelerometer bias x, y, z (µg).
    pub sigma_accel_bias_ug: [f64; 3],
    /// 1σ of pitch (deg).
    pub sigma_pitch_deg: f64,
    /// 1σ of roll (deg).
    pub sigma_roll_deg: f64,
    /// 1σ of heading (deg).
    pub sigma_heading_deg: f64,
}

fn sigma3(s: &[f64; idx::N], states: [State; 3], scale: f64) -> [f64; 3] {
    states.map(|st| s[idx::at(st)] * scale)
}

impl HistoryRow {
    fn of(row: &BoundRow) -> Self {
        let s = &row.sigma;
        Self {
            t_s: row.t_s,
            sigma_odometer_scale_k: s[idx::K],
            sigma_alpha_x_arcmin: s[idx::AX] / RAD_PER_ARCMIN,
            sigma_alpha_z_arcmin: s[idx::AZ] / RAD_PER_ARCMIN,
            sigma_lever_arm_m: sigma3(s, State::LEVER_ARM, 1.0),
            sigma_gyro_bias_deg_per_h: sigma3(s, State::GYRO_BIAS, 1.0 / RADPS_PER_DEG_PER_H),
            sigma_accel_bias_ug: sigma3(s, State::ACCEL_BIAS, 1.0 / MPS2_PER_UG),
            sigma_pitch_deg: row.sigma_euler_rad[0].to_degrees(),
            sigma_roll_deg: row.sigma_euler_rad[1].to_degrees(),
            sigma_heading_deg: row.sigma_euler_rad[2].to_degrees(),
        }
    }
}

/// Wall-clock timings of a plan (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanTimings {
    /// The noise-free simulation.
    pub simulate_ms: f64,
    /// The bound's recursion.
    pub bound_ms: f64,
    /// Segment detection and verdicts.
    pub observe_ms: f64,
    /// The `--targets` search.
    pub advice_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// The plan report (schema `odoins-plan/1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanReport {
    /// [`SCHEMA`].
    pub schema: String,
    /// `"plan"`.
    pub command: String,
    /// The scenario's name.
    pub scenario: String,
    /// Duration of the drive (s).
    pub duration_s: f64,
    /// The scenario's sample rate (Hz).
    pub rate_hz: f64,
    /// Rate of the nominal drive the bound was computed at (Hz).
    pub bound_rate_hz: f64,
    /// The scenario's installation and the σ the filter can reach at the end
    /// of the drive, with `align`'s `estimates` keys (values: the nominal truth).
    pub predicted: Estimates,
    /// The σ at 1 Hz.
    pub history: Vec<HistoryRow>,
    /// Segments of the noise-free drive.
    pub segments: Vec<Segment>,
    /// Verdict per state.
    pub observability: BTreeMap<String, Verdict>,
    /// The `--targets` answer.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub advice: Option<Advice>,
    /// Timings.
    pub timings: PlanTimings,
}

/// `predicted` of the report: the nominal installation with the bound's σ.
pub fn predicted_of(p: &Prediction) -> Estimates {
    let mut e = truth_of(&p.nominal);
    let s = &p.sigma;
    e.sigma_odometer_scale_k = Some(s[idx::K]);
    e.mounting_arcmin.sigma_alpha_x = Some(s[idx::AX] / RAD_PER_ARCMIN);
    e.mounting_arcmin.sigma_alpha_z = Some(s[idx::AZ] / RAD_PER_ARCMIN);
    let set = |a: &mut crate::report::Axes3, v: [f64; 3]| {
        a.sigma_x = Some(v[0]);
        a.sigma_y = Some(v[1]);
        a.sigma_z = Some(v[2]);
    };
    set(&mut e.lever_arm_m, sigma3(s, State::LEVER_ARM, 1.0));
    set(
        &mut e.gyro_bias_deg_per_h,
        sigma3(s, State::GYRO_BIAS, 1.0 / RADPS_PER_DEG_PER_H),
    );
    set(
        &mut e.accel_bias_ug,
        sigma3(s, State::ACCEL_BIAS, 1.0 / MPS2_PER_UG),
    );
    let [p_, r_, h_] = p.sigma_euler_rad.map(f64::to_degrees);
    e.attitude_deg.sigma_pitch = Some(p_);
    e.attitude_deg.sigma_roll = Some(r_);
    e.attitude_deg.sigma_heading = Some(h_);
    e
}

/// The whole plan of `sc`: bound, observability of the noise-free drive, and
/// with `targets` the advice.
pub fn plan(
    sc: &Scenario,
    settings: &Settings,
    targets: &[Target],
) -> Result<PlanReport, PlanError> {
    let t0 = Instant::now();
    let p = predict(sc, settings)?;
    let t1 = Instant::now();
    let drive = pipeline::drive_from_sim(&p.nominal);
    let (mut observed, _noise) = pipeline::observe(&drive, settings)?;
    if let Some((post, prior)) = &p.imu_error_sigma {
        observed
            .observability
            .extend(imu_error_verdicts(post, prior));
    }
    let t2 = Instant::now();
    let advice = if targets.is_empty() {
        None
    } else {
        Some(advice::advise(sc, settings, targets, &p)?)
    };
    let t3 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(PlanReport {
        schema: SCHEMA.to_owned(),
        command: "plan".to_owned(),
        scenario: sc.name.clone(),
        duration_s: sc.duration_s(),
        rate_hz: sc.rate_hz,
        bound_rate_hz: p.bound_rate_hz,
        predicted: predicted_of(&p),
        history: p.history.iter().map(HistoryRow::of).collect(),
        segments: observed.segments,
        observability: observed.observability,
        advice,
        timings: PlanTimings {
            simulate_ms: p.simulate_ms,
            bound_ms: p.bound_ms,
            observe_ms: ms(t1, t2),
            advice_ms: ms(t2, t3),
            total_ms: ms(t0, t3),
        },
    })
}

/// The σ history as CSV (header, then one row per second).
pub fn history_csv(rows: &[HistoryRow]) -> String {
    let mut s = String::from(
        "t_s,sigma_odometer_scale_k,sigma_alpha_x_arcmin,sigma_alpha_z_arcmin,\
         sigma_lever_x_m,sigma_lever_y_m,sigma_lever_z_m,\
         sigma_gyro_bias_x_deg_per_h,sigma_gyro_bias_y_deg_per_h,sigma_gyro_bias_z_deg_per_h,\
         sigma_accel_bias_x_ug,sigma_accel_bias_y_ug,sigma_accel_bias_z_ug,\
         sigma_pitch_deg,sigma_roll_deg,sigma_heading_deg\n",
    );
    for r in rows {
        let mut v = vec![
            r.t_s,
            r.sigma_odometer_scale_k,
            r.sigma_alpha_x_arcmin,
            r.sigma_alpha_z_arcmin,
        ];
        v.extend(r.sigma_lever_arm_m);
        v.extend(r.sigma_gyro_bias_deg_per_h);
        v.extend(r.sigma_accel_bias_ug);
        v.extend([r.sigma_pitch_deg, r.sigma_roll_deg, r.sigma_heading_deg]);
        let line: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        s += &line.join(",");
        s.push('\n');
    }
    s
}

/// The human summary of a plan.
pub fn render(r: &PlanReport) -> String {
    let e = &r.predicted;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "odoins plan: `{}`, {:.0} s (bound linearised about the noise-free drive at {} Hz; \
         shipped priors and noise)",
        r.scenario, r.duration_s, r.bound_rate_hz
    );
    let opt = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let _ = writeln!(s, "predicted 1σ at the end of the drive:");
    let _ = writeln!(
        s,
        "  k            {:.2} ppm ({:.5} %)",
        opt(e.sigma_odometer_scale_k) * 1e6,
        opt(e.sigma_odometer_scale_k) * 100.0
    );
    let _ = writeln!(
        s,
        "  αx, αz       {:.4}′, {:.4}′",
        opt(e.mounting_arcmin.sigma_alpha_x),
        opt(e.mounting_arcmin.sigma_alpha_z)
    );
    let l = &e.lever_arm_m;
    let _ = writeln!(
        s,
        "  lever arm    {:.2} / {:.2} / {:.2} mm",
        opt(l.sigma_x) * 1e3,
        opt(l.sigma_y) * 1e3,
        opt(l.sigma_z) * 1e3
    );
    let a = &e.attitude_deg;
    let _ = writeln!(
        s,
        "  pitch, roll  {:.4}′, {:.4}′",
        opt(a.sigma_pitch) * 60.0,
        opt(a.sigma_roll) * 60.0
    );
    let _ = writeln!(s, "  heading      {:.3}′", opt(a.sigma_heading) * 60.0);
    let g = &e.gyro_bias_deg_per_h;
    let _ = writeln!(
        s,
        "  gyro bias    {:.4} / {:.4} / {:.4} °/h",
        opt(g.sigma_x),
        opt(g.sigma_y),
        opt(g.sigma_z)
    );
    let b = &e.accel_bias_ug;
    let _ = writeln!(
        s,
        "  accel bias   {:.1} / {:.1} / {:.1} µg",
        opt(b.sigma_x),
        opt(b.sigma_y),
        opt(b.sigma_z)
    );
    let _ = writeln!(s, "segments:");
    for g in &r.segments {
        let _ = writeln!(s, "  {:6} {:8.2} s .. {:8.2} s", g.kind, g.start_s, g.end_s);
    }
    let _ = writeln!(s, "observability:");
    for (state, v) in &r.observability {
        let _ = writeln!(s, "  {state:12} {}", v.verdict);
    }
    if let Some(a) = &r.advice {
        s += &advice::render(a);
    }
    let t = &r.timings;
    let _ = writeln!(
        s,
        "timings: simulate {:.1} ms, bound {:.1} ms, observe {:.1} ms, advice {:.0} ms",
        t.simulate_ms, t.bound_ms, t.observe_ms, t.advice_ms
    );
    s
}

/// Arguments of `odoins plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Scenario TOML (default: the embedded paper_table1).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Sensors TOML (`[location]`, `[noise]`); default: the scenario's own data sheet.
    #[arg(long)]
    sensors: Option<PathBuf>,
    /// Write the JSON plan here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the σ history (1 Hz) as CSV here.
    #[arg(long)]
    history: Option<PathBuf>,
    /// Targets with units, e.g. `k=0.005%,heading=0.5arcmin,lever=0.05m`: the
    /// shortest change of the drive (or the sensor figure) that reaches them.
    #[arg(long)]
    targets: Option<String>,
    /// Write the suggested scenario TOML here (with --targets).
    #[arg(long)]
    suggest: Option<PathBuf>,
    /// No summary on stdout.
    #[arg(long)]
    quiet: bool,
}

fn read_sensors(p: &Path) -> Result<Settings, CliError> {
    let (text, name) = crate::cli::read_sensors_text(p)?;
    Ok(Settings::from_sensors(&io::parse_sensors(&text, &name)?))
}

/// `odoins plan` (exit 0, or the CLI's codes for bad input and failures).
pub fn cmd_plan(a: PlanArgs, out: &mut dyn Write) -> Result<u8, CliError> {
    let targets = match &a.targets {
        None => Vec::new(),
        Some(t) => parse_targets(t).map_err(|why| CliError::BadArgument {
            name: "targets",
            value: t.clone(),
            why,
        })?,
    };
    let sc = crate::cli::load_scenario(a.config.as_deref())?;
    let settings = match &a.sensors {
        Some(p) => read_sensors(p)?,
        None => settings_for(&sc),
    };
    let report = plan(&sc, &settings, &targets).map_err(|e| match e {
        PlanError::Sim(source) => CliError::Scenario {
            path: a.config.as_ref().map_or_else(
                || "<embedded default>".to_owned(),
                |p| p.display().to_string(),
            ),
            source,
        },
        PlanError::Pipeline(p) => CliError::Pipeline(p),
        PlanError::Filter(f) => CliError::Pipeline(PipelineError::Filter(f)),
    })?;
    if let Some(p) = &a.report {
        let json = serde_json::to_string_pretty(&report).expect("plain data serialises");
        io::write_atomic(p, json.as_bytes())?;
    }
    if let Some(p) = &a.history {
        io::write_atomic(p, history_csv(&report.history).as_bytes())?;
    }
    if let (Some(p), Some(adv)) = (&a.suggest, &report.advice)
        && let Some(toml) = &adv.suggested_scenario_toml
    {
        io::write_atomic(p, toml.as_bytes())?;
    }
    if !a.quiet {
        let _ = write!(out, "{}", render(&report));
    }
    Ok(EXIT_OK)
}
