//! The health verdict of a run: can its σ be trusted?
//!
//! Every report carries `health`: a `status` (`ok`, `degraded`, `failed`) and the
//! `checks` behind it, each `{name, value, limit, passed, severity, explanation}`.
//! A check that fails with severity `degraded` says "the numbers may be right but
//! their σ is not to be trusted as it stands"; with severity `failed`, "these
//! numbers are wrong or meaningless". The status is the worst failed severity.
//! The checks and their thresholds are the table in README.md ("Health"), which
//! a test keeps in step with [`CHECK_NAMES`].
//!
//! Beside the checks, `caveats` ([`CAVEAT_NAMES`]) name what the σ rest on
//! that the data cannot test: an IMU triad assumed perfect because no
//! `[imu_errors]` were declared. Undeclared 10″ gyro misalignments put the
//! level 20σ off while every innovation statistic stays within a perfect
//! triad's scatter (README "Health"), so a check could only fail both or
//! neither; a caveat qualifies the verdict without changing it.
//!
//! The thresholds are chosen so that a consistent filter on a clean drive passes
//! with a wide margin (a false alarm rate far below 1 % per check on the default
//! drive's Monte Carlo), while each fault class of the fault-injection tests
//! trips at least one check.

use odoins_filter::monitor::{COMPONENT_NAMES, MonitorSummary, chi2_mean_band};
use serde::{Deserialize, Serialize};

/// The verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Every check passed.
    Ok,
    /// A check of severity `degraded` failed: σ not to be trusted as given.
    Degraded,
    /// A check of severity `failed` failed: the estimates are not usable.
    Failed,
}

impl Status {
    /// As printed.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Degraded => "degraded",
            Status::Failed => "failed",
        }
    }
}

/// The accepted interval of a check's value (either bound may be open).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limit {
    /// Lowest accepted value.
    pub min: Option<f64>,
    /// Highest accepted value.
    pub max: Option<f64>,
}

impl Limit {
    /// At most `max`.
    pub fn at_most(max: f64) -> Self {
        Self {
            min: None,
            max: Some(max),
        }
    }
    /// Within `[min, max]`.
    pub fn within(min: f64, max: f64) -> Self {
        Self {
            min: Some(min),
            max: Some(max),
        }
    }
    /// A true value: pass when the value is 1.
    pub fn is_true() -> Self {
        Self::within(1.0, 1.0)
    }
    fn admits(&self, v: f64) -> bool {
        v.is_finite() && self.min.is_none_or(|m| v >= m) && self.max.is_none_or(|m| v <= m)
    }
}

/// One check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// Stable name (see [`CHECK_NAMES`]).
    pub name: String,
    /// The measured value (`null` in JSON when it could not be measured).
    pub value: Option<f64>,
    /// The accepted interval.
    pub limit: Limit,
    /// Whether the value lies in the limit (a check that could not be measured passes).
    pub passed: bool,
    /// What a failure of this check means for the status.
    pub severity: Status,
    /// What the check measures and, when it failed, what it points to.
    pub explanation: String,
}

/// Something the σ of the run rest on that no check can test in the data:
/// said beside the verdict, without changing it (a check that cannot tell
/// the case from a clean run would fail both, or neither).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Caveat {
    /// Stable name (see [`CAVEAT_NAMES`]).
    pub name: String,
    /// What is assumed, what it costs when wrong, and what to declare.
    pub explanation: String,
}

/// The health of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// The verdict: the worst severity among the failed checks.
    pub status: Status,
    /// Every check, passed or not.
    pub checks: Vec<Check>,
    /// What the checks cannot see (README "Health"); absent in reports
    /// written before it existed.
    #[serde(default)]
    pub caveats: Vec<Caveat>,
}

impl Health {
    /// From the checks (no caveats).
    pub fn from_checks(checks: Vec<Check>) -> Self {
        let status = checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.severity)
            .max()
            .unwrap_or(Status::Ok);
        Self {
            status,
            checks,
            caveats: Vec::new(),
        }
    }
    /// The failed checks.
    pub fn failed(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }
}

/// The names of every check [`assess`] can produce, in order.
pub const CHECK_NAMES: &[&str] = &[
    "sensors_file_given",
    "noise_matches_sensors",
    "odometer_timing",
    "mean_nis_nhc_lateral",
    "mean_nis_odometer",
    "mean_nis_nhc_vertical",
    "window_nis_nhc_lateral",
    "window_nis_odometer",
    "window_nis_nhc_vertical",
    "innovation_bias_nhc_lateral",
    "innovation_bias_odometer",
    "innovation_bias_nhc_vertical",
    "rejected_fraction",
    "longest_rejection_run_s",
    "filter_recoveries",
    "precal_residual_ratio",
    "scale_factor_plausible",
    "mounting_angles_plausible",
    "level_attitude_plausible",
    "gyro_bias_vs_prior",
    "accel_bias_vs_prior",
    "standstill_gravity_ratio",
    "heading_observable",
    "calibration_from_type1",
    "gnss_rejected_fraction",
    "gnss_timing",
];

/// The names of every caveat [`assess`] can attach, in order.
pub const CAVEAT_NAMES: &[&str] = &["imu_triad_not_declared"];

/// What the checks look at: the filter's innovation statistics and the inputs
/// and estimates of the run, all in SI.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthInputs<'a> {
    /// Whether a sensors file gave the noise and the location (else both assumed).
    pub sensors_file_given: bool,
    /// Declared / measured IMU white noise, the larger of gyro and accelerometer
    /// (≥ 1), when a declaration and a measurement exist.
    pub noise_ratio: Option<f64>,
    /// The odometer's measured latency against the IMU, less the half sample an
    /// interval-mean speed reads late, and its 1σ (s), where measured.
    pub odo_offset: Option<(f64, f64)>,
    /// The EKF's innovation statistics.
    pub monitor: &'a MonitorSummary,
    /// Update interval of the filter (s), to turn a run of updates into seconds.
    pub update_interval_s: f64,
    /// Recoveries of the filter from long runs of rejections
    /// (`odoins_filter::Recovery`), and the time of the first.
    pub recoveries: (usize, Option<f64>),
    /// RMS residual of the pre-calibration fit (m/s) and the level a consistent
    /// fit reaches with the configured noise (m/s).
    pub precal_residual: Option<(f64, f64)>,
    /// Estimated scale factor `k`.
    pub k: f64,
    /// Estimated mounting angles αx, αz (rad).
    pub alpha_x_rad: f64,
    /// See `alpha_x_rad`.
    pub alpha_z_rad: f64,
    /// Estimated pitch and roll of the IMU at the end of the drive (rad).
    pub pitch_roll_rad: (f64, f64),
    /// Estimated gyro bias (rad/s) and its prior 1σ (rad/s).
    pub gyro_bias_radps: [f64; 3],
    /// See `gyro_bias_radps`.
    pub gyro_bias_prior_sigma_radps: f64,
    /// Estimated accelerometer bias (m/s²) and its prior 1σ (m/s²).
    pub accel_bias_mps2: [f64; 3],
    /// See `accel_bias_mps2`.
    pub accel_bias_prior_sigma_mps2: f64,
    /// Mean specific-force magnitude sensed while standing still (m/s²), the
    /// normal gravity at the location (m/s²), and whether it was a standstill
    /// (else the mean over the whole drive, judged against the wider
    /// [`MOVING_GRAVITY_RATIO_RANGE`]).
    pub standstill_gravity: Option<(f64, f64, bool)>,
    /// Why the heading is not observable on this run (no Earth-rate sensing,
    /// no heading given, no GNSS), or `None` when it is.
    pub heading_unobservable: Option<&'a str>,
    /// The EKF started from the nominal odometer (no TYPE1 stretch for the
    /// pre-calibration) and no GNSS helped: `k` and the mounting angles rest
    /// on the IMU and odometer alone.
    pub calibration_without_type1: bool,
    /// Whether the sensors file declared the IMU's scale factors and
    /// misalignments (`[imu_errors]`, carried as consider parameters).
    pub imu_errors_declared: bool,
    /// The larger 1σ of the two level-attitude error states (rad), for the
    /// `imu_triad_not_declared` caveat.
    pub level_sigma_rad: Option<f64>,
    /// The GNSS updates' counts, when GNSS aided the run.
    pub gnss: Option<odoins_filter::GnssStats>,
    /// The timing error left in the GNSS fixes the filter used (s,
    /// `crate::gnss_timing`), when GNSS aided the run.
    pub gnss_timing_residual_s: Option<f64>,
}

/// Coverage of the χ² bands of the NIS checks. Wide on purpose: a band that
/// excludes a consistent filter's mean NIS 1 time in 1000 per check.
pub const NIS_BAND_COVERAGE: f64 = 0.999;
/// A window's mean NIS may exceed its χ² band's upper edge by this factor
/// before the check fails: successive 10 Hz innovations are correlated, which
/// widens the spread of a window mean beyond the independent-sample band.
pub const WINDOW_NIS_FACTOR: f64 = 3.0;
/// The drive's mean NIS may exceed its χ² band's upper edge by this factor:
/// successive 10 Hz innovations are correlated, so the band of independent
/// samples is too narrow. Measured on the clean default drive, seeds 1–5: the
/// odometer component's mean NIS is 1.022–1.065 against an upper edge of 1.061
/// (limit 1.33 with the factor, a margin of 25 %); σ too small by √2 gives 2.
pub const MEAN_NIS_FACTOR: f64 = 1.25;
/// Largest |window mean of the normalised innovation| (in σ).
pub const MAX_INNOVATION_BIAS_SIGMA: f64 = 1.0;
/// Largest fraction of updates the gate may reject.
pub const MAX_REJECTED_FRACTION: f64 = 0.05;
/// Largest fraction of the GNSS velocity updates the gate may reject. Measured
/// on comma2k19 (`tests/it/gnss_faults.rs`): 0 of 633 with speed and course, 0
/// of 85 from positions only, 2 of 85 (2.4 %) with a 30 m position jump for 10
/// s (both windows across the jump rejected, the estimates unmoved). A
/// receiver whose output froze for 20 s of the 60 s had 115 of 633 (18 %)
/// rejected and, from the frozen fixes the gate let through, k 6σ off; such
/// fixes are now left out where the file has speed over ground
/// (`crate::io::gnss::stale_runs`), and a positions-only file frozen the same
/// way has 11 of 85 (13 %) rejected.
pub const MAX_GNSS_REJECTED_FRACTION: f64 = 0.05;
/// Longest run of rejected updates (s).
pub const MAX_REJECTION_RUN_S: f64 = 5.0;
/// Largest ratio of the pre-calibration residual to its expected level.
pub const MAX_PRECAL_RESIDUAL_RATIO: f64 = 3.0;
/// Plausible odometer scale factors (a tyre is not 30 % off its nominal size).
pub const K_RANGE: (f64, f64) = (0.7, 1.3);
/// Largest plausible mounting angle (rad): the odometer axes of a vehicle are
/// its own; tens of degrees means an axis or sign mix-up.
pub const MAX_MOUNTING_RAD: f64 = 0.35;
/// Largest plausible |pitch| or |roll| of the IMU (rad): a land vehicle's grades
/// and banks stay far below 30° and the mounting angles within 10°, so an IMU
/// that ends a drive tilted by more than 45° has axes the reader mapped wrong.
/// Measured: comma2k19's FRD phone IMU read with `--imu-axes flu` (x kept, y and
/// z reversed, i.e. 180° about x) ends at roll −179.5°, with every innovation
/// check passing and k 1.7σ off — the filter models an upside-down IMU exactly.
pub const MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// Largest estimated bias in prior σ.
pub const MAX_BIAS_PRIOR_SIGMAS: f64 = 5.0;
/// Accepted ratio of the standstill specific force to normal gravity.
pub const GRAVITY_RATIO_RANGE: (f64, f64) = (0.98, 1.02);
/// Accepted ratio of the mean specific force over a drive without a standstill
/// to normal gravity: manoeuvres add their accelerations (3 m/s² at right angles
/// to gravity raises |f| by 4.6 %), so the band is wide, yet a g·s accelerometer
/// (ratio about 0.1) or one in other units still fails.
pub const MOVING_GRAVITY_RATIO_RANGE: (f64, f64) = (0.9, 1.1);

/// Runs every check.
pub fn assess(h: &HealthInputs<'_>) -> Health {
    let mut checks = Vec::with_capacity(CHECK_NAMES.len());
    checks.push(check(
        "sensors_file_given",
        Some(f64::from(u8::from(h.sensors_file_given))),
        Limit::is_true(),
        Status::Degraded,
        "a sensors file gives the location and bias priors; without one they are Harbin and \
         the shipped laser-gyro defaults (the white noise is then measured in the data, \
         input.noise_estimated), and every σ rests on that guess",
    ));
    checks.push(check(
        "noise_matches_sensors",
        h.noise_ratio,
        Limit::at_most(crate::measured::MAX_NOISE_RATIO),
        Status::Degraded,
        "ratio (either way) of the declared IMU white noise to the one measured in the data \
         (standstill stretches, else the high-frequency content while driving: input.noise_estimated); \
         beyond the limit the σ rest on a noise the sensor does not have",
    ));
    checks.push(check(
        "odometer_timing",
        h.odo_offset.map(|(o, _)| o.abs()),
        Limit::at_most(
            h.odo_offset
                .map_or(0.0, |(_, s)| 3.0 * s)
                .max(crate::measured::MAX_ODO_OFFSET_S),
        ),
        Status::Degraded,
        "|odometer latency against the IMU| (s) measured by matching their accelerations \
         (input.odo_offset_estimated; after an automatic shift, of the shifted stream: \
         input.odo_offset_applied.residual), less the half sample an interval-mean speed \
         reads late, against the larger of 3σ and 10 ms: a late \
         odometer biases k and the mounting angles; declare a known latency with \
         --odo-delay-s, or leave it to the automatic shift (off with \
         --no-odo-offset-compensation)",
    ));
    let m = h.monitor;
    for (i, name) in COMPONENT_NAMES.iter().enumerate() {
        let band = chi2_mean_band(1.0, m.accepted.max(1), NIS_BAND_COVERAGE);
        checks.push(check(
            &format!("mean_nis_{name}"),
            m.mean_nis[i],
            // One-sided: below the band the noise is overstated and the σ
            // pessimistic, which is honest; the shipped non-holonomic σ
            // (1 mm/s) against a simulated drive with no side slip gives a
            // mean NIS of 0.016 on the lateral and vertical components.
            Limit::at_most(band.1 * MEAN_NIS_FACTOR),
            Status::Degraded,
            &format!(
                "mean normalised innovation squared of the {name} component over the drive, \
                 against the {:.1} % χ² band of {} accepted updates (1 when the noise model \
                 is right; above: σ too small, noise or faults not modelled; below, which passes: \
                 noise overstated, σ pessimistic)",
                NIS_BAND_COVERAGE * 100.0,
                m.accepted
            ),
        ));
    }
    for (i, name) in COMPONENT_NAMES.iter().enumerate() {
        let (value, limit) = match m.windows[i] {
            Some(w) => {
                let band = chi2_mean_band(1.0, w.updates_per_window, NIS_BAND_COVERAGE);
                (
                    Some(w.max_mean_nis),
                    Limit::at_most(band.1 * WINDOW_NIS_FACTOR),
                )
            }
            None => (None, Limit::at_most(f64::INFINITY)),
        };
        let at = m.windows[i].map_or(String::new(), |w| {
            format!(" (worst window from t = {:.0} s)", w.max_mean_nis_at_s)
        });
        checks.push(check(
            &format!("window_nis_{name}"),
            value,
            limit,
            Status::Degraded,
            &format!(
                "largest mean NIS of the {name} component over {:.0} s windows{at}: a fault \
                 confined to part of the drive (slip, stuck wheel, a bad stretch) shows here",
                m.window_s
            ),
        ));
    }
    for (i, name) in COMPONENT_NAMES.iter().enumerate() {
        let value = m.windows[i].map(|w| w.max_abs_mean_normalised);
        let at = m.windows[i].map_or(String::new(), |w| {
            format!(
                " (worst window from t = {:.0} s)",
                w.max_abs_mean_normalised_at_s
            )
        });
        checks.push(check(
            &format!("innovation_bias_{name}"),
            value,
            Limit::at_most(MAX_INNOVATION_BIAS_SIGMA),
            Status::Degraded,
            &format!(
                "largest |mean normalised innovation| of the {name} component over a window, \
                 in σ{at}: a persistent bias means a modelling error (scale factor, latency, \
                 mounting) the filter is not absorbing"
            ),
        ));
    }
    checks.push(check(
        "rejected_fraction",
        Some(m.rejected_fraction()),
        Limit::at_most(MAX_REJECTED_FRACTION),
        Status::Degraded,
        &format!(
            "fraction of the {} updates the NIS gate rejected: a few are slips or spikes, \
             many mean the filter and the data disagree",
            m.updates
        ),
    ));
    let run_s = m.longest_rejection_run as f64 * h.update_interval_s;
    checks.push(check(
        "longest_rejection_run_s",
        Some(run_s),
        Limit::at_most(MAX_REJECTION_RUN_S),
        Status::Degraded,
        &format!(
            "longest run of consecutive rejected updates (s), from t = {:.1} s: the odometer \
             was ignored that long, so the estimate coasted on the IMU",
            m.longest_rejection_run_start_s
        ),
    ));
    let (recoveries, first) = h.recoveries;
    checks.push(check(
        "filter_recoveries",
        Some(recoveries as f64),
        Limit::at_most(0.0),
        Status::Degraded,
        &format!(
            "times the filter recovered from a long run of rejected updates by inflating its \
             attitude and velocity covariance{}: the data disagreed with the filter for that \
             long, so its estimate before then was off; the σ after it is honest but wide",
            first.map_or(String::new(), |t| format!(" (first at t = {t:.1} s)"))
        ),
    ));
    checks.push(check(
        "precal_residual_ratio",
        h.precal_residual
            .map(|(rms, expected)| rms / expected.max(f64::MIN_POSITIVE)),
        Limit::at_most(MAX_PRECAL_RESIDUAL_RATIO),
        Status::Degraded,
        "RMS residual of the analytic pre-calibration (eqs. 31-33) over the level the \
         configured noise gives: above, the TYPE1 windows hold something the model lacks \
         (a stuck or slipping odometer, attitude change, wrong units)",
    ));
    checks.push(check(
        "scale_factor_plausible",
        Some(h.k),
        Limit::within(K_RANGE.0, K_RANGE.1),
        Status::Failed,
        "odometer scale factor k of y = v/k (eq. 4): far from 1 means the odometer is in \
         other units (km/h gives k ≈ 0.28) or the accelerometer is (g·s gives k ≈ 0.1)",
    ));
    let alpha = h.alpha_x_rad.abs().max(h.alpha_z_rad.abs());
    checks.push(check(
        "mounting_angles_plausible",
        Some(alpha),
        Limit::at_most(MAX_MOUNTING_RAD),
        Status::Failed,
        "largest |mounting angle| αx, αz (rad): tens of degrees means the IMU axes are \
         mis-declared (--imu-axes) or the fit is meaningless",
    ));
    let ratio = |b: &[f64; 3], s: f64| {
        b.iter()
            .map(|v| v.abs() / s.max(f64::MIN_POSITIVE))
            .fold(0.0, f64::max)
    };
    let (pitch, roll) = h.pitch_roll_rad;
    checks.push(check(
        "level_attitude_plausible",
        Some(pitch.abs().max(roll.abs())),
        Limit::at_most(MAX_TILT_RAD),
        Status::Failed,
        &format!(
            "largest |pitch|, |roll| of the IMU at the end (rad; pitch {:.1}°, roll {:.1}°): a \
             land vehicle is not tilted by more than 45°, so a roll near ±180° (or a pitch \
             near ±90°) means the IMU axes are mapped wrong (--imu-axes, [columns], a sign)",
            pitch.to_degrees(),
            roll.to_degrees()
        ),
    ));
    checks.push(check(
        "gyro_bias_vs_prior",
        Some(ratio(&h.gyro_bias_radps, h.gyro_bias_prior_sigma_radps)),
        Limit::at_most(MAX_BIAS_PRIOR_SIGMAS),
        Status::Degraded,
        "largest estimated gyro bias in prior σ: far outside its prior, the sensors file \
         understates the IMU (a MEMS gyro declared as a laser gyro) or something else \
         is being absorbed into the bias",
    ));
    checks.push(check(
        "accel_bias_vs_prior",
        Some(ratio(&h.accel_bias_mps2, h.accel_bias_prior_sigma_mps2)),
        Limit::at_most(MAX_BIAS_PRIOR_SIGMAS),
        Status::Degraded,
        "largest estimated accelerometer bias in prior σ (see gyro_bias_vs_prior)",
    ));
    let still = h.standstill_gravity.is_none_or(|(_, _, s)| s);
    let band = if still {
        GRAVITY_RATIO_RANGE
    } else {
        MOVING_GRAVITY_RATIO_RANGE
    };
    checks.push(check(
        "standstill_gravity_ratio",
        h.standstill_gravity
            .map(|(f, g, _)| f / g.max(f64::MIN_POSITIVE)),
        Limit::within(band.0, band.1),
        Status::Failed,
        if still {
            "mean specific force sensed while standing still over normal gravity at the \
             location: 1 for an accelerometer in m/s²; about 0.1 means it is in g"
        } else {
            "no standstill of 1 s: mean specific force over the whole drive over normal \
             gravity, in a wider band (manoeuvres add to it); about 0.1 means it is in g"
        },
    ));
    let heading_why;
    checks.push(check(
        "heading_observable",
        Some(f64::from(u8::from(h.heading_unobservable.is_none()))),
        Limit::is_true(),
        Status::Degraded,
        match h.heading_unobservable {
            None => {
                "whether the heading is observable on this run (a gyro that senses Earth \
                     rate, a given heading, or GNSS)"
            }
            Some(why) => {
                heading_why = format!(
                    "the heading is reported unobservable (its σ is not given): {why}; pitch, \
                     roll, k and the mounting angles do not need it"
                );
                &heading_why
            }
        },
    ));
    checks.push(check(
        "calibration_from_type1",
        Some(f64::from(u8::from(!h.calibration_without_type1))),
        Limit::is_true(),
        Status::Degraded,
        if h.calibration_without_type1 {
            "no TYPE1 stretch (constant attitude while the speed changes) for the analytic \
             pre-calibration and no GNSS: the EKF started from k = 1, αx = αz = 0 with wide \
             priors, and k and the mounting angles come from the IMU and odometer alone, \
             which several effects the EKF does not model (odometer latency, IMU scale \
             factors) also move"
        } else {
            "whether k and the mounting angles had a TYPE1 pre-calibration or GNSS"
        },
    ));
    checks.push(check(
        "gnss_rejected_fraction",
        h.gnss
            .filter(|g| g.used > 0)
            .map(|g| g.rejected as f64 / g.used as f64),
        Limit::at_most(MAX_GNSS_REJECTED_FRACTION),
        Status::Degraded,
        &match h.gnss {
            Some(g) => format!(
                "fraction of the {} GNSS velocity updates the NIS gate rejected ({} of them \
                 vertical): a jump or two is an outlier, many mean the receiver's output froze \
                 or jumped for a while, and the fixes the gate let through then moved the \
                 estimates",
                g.used, g.vertical_rejected
            ),
            None => "fraction of the GNSS velocity updates the NIS gate rejected (no GNSS \
                     on this run)"
                .to_owned(),
        },
    ));
    checks.push(check(
        "gnss_timing",
        h.gnss_timing_residual_s.map(f64::abs),
        Limit::at_most(crate::gnss_timing::MIN_COMPENSATED_OFFSET_S),
        Status::Degraded,
        "GNSS timing error left after the declared [gnss] delay_s and any offset the \
         pipeline removed (s; input.gnss_offset_estimated): the fixes' speed matches the \
         odometer's best at that lag; a value at the ±1 s edge of the search means a larger \
         latency or another time base, which is not removed",
    ));
    let mut health = Health::from_checks(checks);
    if !h.imu_errors_declared {
        health.caveats.push(triad_caveat(h.level_sigma_rad));
    }
    health
}

/// `imu_triad_not_declared`. Why a caveat and not a check (measured, README
/// "Health"): a gyro whose x or y axis leans by `m` towards z reports a turn
/// about z as one about an axis tilted by `m`; the turns are what separate
/// tilt from accelerometer bias, so the filter takes that axis for the
/// vertical and its level ends `m` off. To first order the data are those of
/// a perfect triad mounted tilted by `m` with a bias `g·m` more, which the
/// filter models exactly: on the default drive 10″ misalignments put pitch and
/// roll 10″ (20σ) off while every innovation statistic moves by less than the
/// seed-to-seed scatter of a clean run.
fn triad_caveat(level_sigma_rad: Option<f64>) -> Caveat {
    let sigma = level_sigma_rad.map_or(String::new(), |s| {
        format!(" ({:.2}″)", s / odoins_attitude::RAD_PER_ARCSEC)
    });
    Caveat {
        name: "imu_triad_not_declared".to_owned(),
        explanation: format!(
            "no [imu_errors] in the sensors file: the pitch and roll σ{sigma} assume a perfect \
             IMU triad. A gyro misalignment m (x or y axis towards z) tilts the level the filter \
             finds by about m, and no check can see it: in the turns the gyros report the \
             rotation about an axis tilted by m, and the data are those of a perfect triad \
             mounted tilted by m (measured on the default drive: 10″ misalignments put pitch \
             and roll 10″ off, 20σ, with health ok). Declare the datasheet's scale factors and \
             misalignments as [imu_errors] (ppm, arcsec) to have them in the σ"
        ),
    }
}

fn check(
    name: &str,
    value: Option<f64>,
    limit: Limit,
    severity: Status,
    explanation: &str,
) -> Check {
    Check {
        name: name.to_owned(),
        passed: value.is_none_or(|v| limit.admits(v)),
        value,
        limit,
        severity,
        explanation: explanation.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use odoins_filter::monitor::InnovationMonitor;

    use super::*;

    #[test]
    fn every_name_assess_produces_is_listed() {
        let m = consistent_monitor();
        let h = assess(&inputs(&m));
        let names: Vec<&str> = h.checks.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, CHECK_NAMES);
    }

    fn consistent_monitor() -> MonitorSummary {
        let mut m = InnovationMonitor::new(60.0);
        for k in 0..6000 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            m.record(k as f64 * 0.125, &[s, s, s], &[1.0; 3], true);
        }
        m.summary()
    }

    fn inputs(m: &MonitorSummary) -> HealthInputs<'_> {
        HealthInputs {
            sensors_file_given: true,
            noise_ratio: Some(1.1),
            odo_offset: Some((0.002, 0.001)),
            monitor: m,
            update_interval_s: 0.1,
            recoveries: (0, None),
            precal_residual: Some((0.01, 0.01)),
            k: 1.002,
            alpha_x_rad: 0.005,
            alpha_z_rad: -0.003,
            pitch_roll_rad: (0.03, -0.02),
            gyro_bias_radps: [1e-7; 3],
            gyro_bias_prior_sigma_radps: 2.4e-7,
            accel_bias_mps2: [1e-4; 3],
            accel_bias_prior_sigma_mps2: 2.5e-3,
            standstill_gravity: Some((9.80, 9.806, true)),
            heading_unobservable: None,
            calibration_without_type1: false,
            imu_errors_declared: true,
            level_sigma_rad: Some(2.4e-6),
            gnss: None,
            gnss_timing_residual_s: None,
        }
    }

    #[test]
    fn a_clean_run_is_ok_and_names_every_check() {
        let m = consistent_monitor();
        let h = assess(&inputs(&m));
        assert_eq!(h.status, Status::Ok, "{:?}", h.failed().collect::<Vec<_>>());
        let names: Vec<&str> = h.checks.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, CHECK_NAMES);
    }

    #[test]
    fn each_fault_trips_its_check_with_its_severity() {
        let m = consistent_monitor();
        type Spoil = Box<dyn Fn(&mut HealthInputs<'_>)>;
        let cases: Vec<(&str, Spoil, Status)> = vec![
            (
                "sensors_file_given",
                Box::new(|h| h.sensors_file_given = false),
                Status::Degraded,
            ),
            (
                "noise_matches_sensors",
                Box::new(|h| h.noise_ratio = Some(3.2)),
                Status::Degraded,
            ),
            (
                "odometer_timing",
                Box::new(|h| h.odo_offset = Some((0.05, 0.002))),
                Status::Degraded,
            ),
            (
                "scale_factor_plausible",
                Box::new(|h| h.k = 1.0 / 3.6),
                Status::Failed,
            ),
            (
                "mounting_angles_plausible",
                Box::new(|h| h.alpha_z_rad = 0.8),
                Status::Failed,
            ),
            (
                "level_attitude_plausible",
                Box::new(|h| h.pitch_roll_rad = (-0.02, -3.132)),
                Status::Failed,
            ),
            (
                "gyro_bias_vs_prior",
                Box::new(|h| h.gyro_bias_radps[2] = 2e-6),
                Status::Degraded,
            ),
            (
                "accel_bias_vs_prior",
                Box::new(|h| h.accel_bias_mps2[0] = 0.02),
                Status::Degraded,
            ),
            (
                "filter_recoveries",
                Box::new(|h| h.recoveries = (1, Some(120.0))),
                Status::Degraded,
            ),
            (
                "precal_residual_ratio",
                Box::new(|h| h.precal_residual = Some((0.2, 0.01))),
                Status::Degraded,
            ),
            (
                "standstill_gravity_ratio",
                Box::new(|h| h.standstill_gravity = Some((1.0, 9.806, true))),
                Status::Failed,
            ),
            (
                "gnss_rejected_fraction",
                Box::new(|h| {
                    h.gnss = Some(odoins_filter::GnssStats {
                        used: 633,
                        accepted: 518,
                        rejected: 115,
                        ..Default::default()
                    })
                }),
                Status::Degraded,
            ),
            (
                "gnss_timing",
                Box::new(|h| h.gnss_timing_residual_s = Some(-1.0)),
                Status::Degraded,
            ),
        ];
        for (name, spoil, severity) in cases {
            let mut i = inputs(&m);
            spoil(&mut i);
            let h = assess(&i);
            let failed: Vec<&str> = h.failed().map(|c| c.name.as_str()).collect();
            assert_eq!(failed, [name]);
            assert_eq!(h.status, severity, "{name}");
        }
    }

    /// Undeclared scale factors and misalignments are a caveat beside the
    /// verdict, never a change of it: the data cannot tell them apart.
    #[test]
    fn an_undeclared_triad_is_a_caveat_not_a_verdict() {
        let m = consistent_monitor();
        let declared = assess(&inputs(&m));
        assert!(declared.caveats.is_empty());
        let mut i = inputs(&m);
        i.imu_errors_declared = false;
        let h = assess(&i);
        assert_eq!(h.status, Status::Ok);
        assert_eq!(h.checks, declared.checks);
        let names: Vec<&str> = h.caveats.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, CAVEAT_NAMES);
        let e = &h.caveats[0].explanation;
        assert!(e.contains("[imu_errors]") && e.contains("0.50″"), "{e}");
        // A report written before caveats existed still reads.
        let old = r#"{"status":"ok","checks":[]}"#;
        let back: Health = serde_json::from_str(old).expect("reads");
        assert!(back.caveats.is_empty());
    }

    #[test]
    fn inconsistent_innovations_degrade() {
        let mut mon = InnovationMonitor::new(60.0);
        for k in 0..6000 {
            let t = k as f64 * 0.125;
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            // The odometer component is 3σ off for a minute, and 10 s are rejected.
            let odo = if (300.0..360.0).contains(&t) { 3.0 } else { s };
            mon.record(t, &[s, odo, s], &[1.0; 3], !(500.0..510.0).contains(&t));
        }
        let m = mon.summary();
        let h = assess(&inputs(&m));
        let failed: Vec<&str> = h.failed().map(|c| c.name.as_str()).collect();
        assert_eq!(
            failed,
            [
                "mean_nis_odometer",
                "window_nis_odometer",
                "innovation_bias_odometer",
                "longest_rejection_run_s"
            ]
        );
        assert_eq!(h.status, Status::Degraded);
    }
}
