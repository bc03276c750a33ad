//! Scenario definition: the drive, the sensor errors and the pass-through
//! alignment settings, as plain data that loads from and saves to TOML.
//!
//! Units live in the field names (`gyro_drift_deg_per_h`, `accel_bias_ug`, ...);
//! conversion to SI happens once, when a scenario is simulated.

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// A complete simulation scenario.
///
/// Load one with [`Scenario::from_toml_str`], start from the paper's with
/// [`Scenario::paper_table1`] (also shipped as `scenarios/paper_table1.toml`,
/// [`Scenario::PAPER_TABLE1_TOML`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-text name (reports only).
    pub name: String,
    /// IMU (and odometer) sample rate (Hz).
    pub rate_hz: f64,
    /// Start position.
    pub location: Location,
    /// Vehicle-frame attitude and speed at `t = 0`.
    pub initial: InitialState,
    /// IMU error model.
    pub imu: ImuErrors,
    /// Odometer installation and error model.
    pub odometer: OdometerConfig,
    /// Pass-through settings for the alignment pipeline (ignored by the simulator).
    pub alignment: AlignmentConfig,
    /// Simulated GNSS fixes (`[gnss]`); absent (the default): none, and the
    /// scenario's TOML and every other output are as without the section.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss: Option<GnssConfig>,
    /// The drive, in order; each segment starts where the previous one ended.
    pub segments: Vec<Segment>,
}

/// Simulated GNSS receiver: fixes of the antenna's position and velocity from
/// the truth with seeded white errors (their own noise stream, so switching
/// GNSS on changes no other sensor's noise).
///
/// Per fix: horizontal position `+ σ_pos w` per axis (East, North); the
/// horizontal velocity `v_EN + σ_s w_a a + s σ_χ w_c c` (`a`, `c` the unit
/// vectors along and across the true track, `s` the true speed: the
/// measurement model of `odoins_filter::gnss`), reported as its speed and
/// course over ground ([`GnssConfig::course_sigma_deg`]); height a random
/// walk whose increments are white, `σ_v √Δt` over `Δt`, so the height
/// difference of two fixes `T` apart divided by `T` has σ `σ_v / √T` and is
/// independent of any other disjoint pair's. At standstill the whole error
/// lies north-south, so the course is 0° or 180° and the speed `σ_s |w_a|`:
/// readers must ignore the course at low speed, as the pipeline does below
/// `odoins_filter::gnss::MIN_COURSE_SPEED_MPS`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// Fix rate (Hz); must divide the IMU's `rate_hz` (fixes at IMU epochs).
    pub rate_hz: f64,
    /// Horizontal position white noise, 1σ per axis (m).
    pub position_sigma_m: f64,
    /// Speed-over-ground white noise, 1σ (m/s): the velocity error along
    /// the track.
    pub speed_sigma_mps: f64,
    /// Course-over-ground white noise, 1σ (deg): the velocity error across
    /// the track is `s σ_χ`.
    ///
    /// The error is drawn on the velocity, as a receiver's Doppler solution
    /// has it (Gaussian along and across the track), and speed and course
    /// are that velocity's polar form; the filter's update
    /// (`odoins_filter::gnss`) takes the same velocity back, so its `R` is
    /// exact to the rotation by the measured course. A real receiver's two
    /// σ are about equal (its course σ is `σ_v / s`); a course σ far wider
    /// than the speed's makes that rotation matter (15° with 0.1 m/s: a
    /// third of the fixes fail the gate). Until issue 13 speed and course
    /// were perturbed independently, whose velocity is short along the
    /// track by `s (1 − e^{−σ_χ²/2})`: 3.8e-5 of the speed at 0.5°, which
    /// moved the MEMS Monte Carlo's `k` by about −0.3σ (mean NEES over seeds
    /// 0–99 1.17 with the independent errors, 1.20 with the velocity-drawn
    /// ones).
    pub course_sigma_deg: f64,
    /// Vertical velocity noise density of the height's random walk (m/s over
    /// 1 s: the 1 s height difference has this 1σ).
    pub vertical_speed_sigma_mps: f64,
    /// Antenna position in the IMU body frame, right-forward-up (m).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
}

/// Start position (geodetic, WGS-84).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Location {
    /// Geodetic latitude (deg), north positive.
    pub lat_deg: f64,
    /// Longitude (deg), east positive.
    pub lon_deg: f64,
    /// Height above the ellipsoid (m).
    pub height_m: f64,
}

/// State of the vehicle frame `a` at `t = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// Heading of the vehicle's forward axis, clockwise from north (deg).
    pub heading_deg: f64,
    /// Pitch (road grade), nose-up positive (deg).
    #[serde(default)]
    pub pitch_deg: f64,
    /// Roll (road camber), right-side-down positive (deg).
    #[serde(default)]
    pub roll_deg: f64,
    /// Forward speed of the odometer point Q (m/s).
    #[serde(default)]
    pub speed_mps: f64,
}

/// IMU errors. Constant biases are per body axis (right, forward, up).
///
/// The optional terms (`#[serde(default)]`) default to zero, i.e. off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuErrors {
    /// Constant gyro drift per axis (°/h).
    pub gyro_drift_deg_per_h: [f64; 3],
    /// Angle random walk (°/√h); white rate noise of that density.
    pub gyro_arw_deg_per_sqrt_h: f64,
    /// Steady-state σ of a first-order Gauss–Markov gyro bias (°/h); 0 = off.
    #[serde(default)]
    pub gyro_bias_instability_deg_per_h: f64,
    /// Correlation time of the Gauss–Markov gyro bias (s).
    #[serde(default)]
    pub gyro_bias_correlation_time_s: f64,
    /// Gyro scale-factor errors per axis (ppm).
    #[serde(default)]
    pub gyro_scale_factor_ppm: [f64; 3],
    /// Gyro axis misalignments (arcsec), `[xy, xz, yx, yz, zx, zy]`: element
    /// `ij` is the sensitivity of sensor axis `i` to rate about body axis `j`.
    #[serde(default)]
    pub gyro_misalignment_arcsec: [f64; 6],
    /// Gyro pulse quantum (arcsec, e.g. a laser gyro's pulse weight); 0 = off.
    #[serde(default)]
    pub gyro_quantum_arcsec: f64,
    /// Constant accelerometer bias per axis (µg, 1 g = 9.80665 m/s²).
    pub accel_bias_ug: [f64; 3],
    /// Velocity random walk (µg/√Hz); white specific-force noise of that density.
    pub accel_vrw_ug_per_sqrt_hz: f64,
    /// Steady-state σ of a first-order Gauss–Markov accelerometer bias (µg); 0 = off.
    #[serde(default)]
    pub accel_bias_instability_ug: f64,
    /// Correlation time of the Gauss–Markov accelerometer bias (s).
    #[serde(default)]
    pub accel_bias_correlation_time_s: f64,
    /// Accelerometer scale-factor errors per axis (ppm).
    #[serde(default)]
    pub accel_scale_factor_ppm: [f64; 3],
    /// Accelerometer axis misalignments (arcsec), ordered as the gyro's.
    #[serde(default)]
    pub accel_misalignment_arcsec: [f64; 6],
    /// Velocity-increment quantum (m/s); 0 = off.
    #[serde(default)]
    pub accel_quantum_mps: f64,
}

/// Odometer installation (eqs. 3–4) and errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometerConfig {
    /// Scale factor `k` of eq. (4): the odometer reads `(1/k) ×` the true speed.
    /// The paper's "scale factor error 0.002" is `k = 1.002`.
    pub scale_factor_k: f64,
    /// Mounting angles `[αx, αy, αz]` between the IMU body frame and the
    /// odometer/vehicle frame (arcmin), eq. (3).
    pub mounting_arcmin: [f64; 3],
    /// Lever arm `l^b` from the IMU (P) to the front-axle centre Q, in the IMU body frame (m).
    pub lever_arm_m: [f64; 3],
    /// White noise on each speed sample (m/s, 1σ); the distance increment gets
    /// an independent white error of `speed_noise_mps × dt` (m, 1σ).
    pub speed_noise_mps: f64,
    /// Distance per odometer pulse (m); the distance increments are whole
    /// pulses with the remainder carried over. 0 = off.
    #[serde(default)]
    pub distance_per_pulse_m: f64,
    /// Odometer latency (s): the sample stamped `t` reports the motion at `t − delay_s`.
    #[serde(default)]
    pub delay_s: f64,
}

/// Pass-through alignment settings: pure data for the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignmentConfig {
    /// How the pipeline obtains its initial attitude.
    pub mode: AlignmentMode,
    /// Initial attitude error `[pitch, roll, heading]` (deg), the paper's Table 1.
    pub initial_attitude_error_deg: [f64; 3],
    /// Prior 1σ of each gyro bias the estimator is told (°/h; the sensors
    /// file's `gyro_bias_sigma_deg_per_h`); absent: the pipeline's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_bias_prior_deg_per_h: Option<f64>,
    /// Prior 1σ of each accelerometer bias the estimator is told (µg);
    /// absent: the pipeline's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_bias_prior_ug: Option<f64>,
}

/// How the pipeline starts the fine alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlignmentMode {
    /// From the data alone (coarse alignment first).
    SelfContained,
    /// From the truth perturbed by `initial_attitude_error_deg` (the paper's set-up).
    PerturbedTruth,
}

/// One piece of the drive, lasting `duration_s`.
///
/// Every channel that names a target moves there over the whole segment with
/// a rate ∝ sin²(πτ/T) (so rates start and end at zero and the motion is C²);
/// channels without a target hold. Several targets at once make a combined
/// manoeuvre (e.g. a turn on a grade change). A segment with no target is a
/// cruise (or a stop, if the speed is zero).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Duration (s), > 0.
    pub duration_s: f64,
    /// Forward speed of Q at the end of the segment (m/s), ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_to_mps: Option<f64>,
    /// Heading change (deg), positive = turn right (clockwise seen from above).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_deg: Option<f64>,
    /// Pitch (grade) at the end of the segment (deg), nose-up positive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_to_deg: Option<f64>,
    /// Roll (bank) at the end of the segment (deg), right-side-down positive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_to_deg: Option<f64>,
    /// Free-text note (reports only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
}

impl Segment {
    /// Hold everything for `duration_s` (stationary or cruise, depending on the speed).
    pub fn hold(duration_s: f64) -> Self {
        Self {
            duration_s,
            ..Self::default()
        }
    }
    /// Change speed to `speed_mps` over `duration_s`.
    pub fn speed_to(duration_s: f64, speed_mps: f64) -> Self {
        Self::hold(duration_s).with_speed_to(speed_mps)
    }
    /// Turn by `deg` (positive right) over `duration_s`.
    pub fn turn(duration_s: f64, deg: f64) -> Self {
        Self::hold(duration_s).with_turn(deg)
    }
    /// Change pitch to `deg` over `duration_s`.
    pub fn pitch_to(duration_s: f64, deg: f64) -> Self {
        Self::hold(duration_s).with_pitch_to(deg)
    }
    /// Change roll to `deg` over `duration_s`.
    pub fn roll_to(duration_s: f64, deg: f64) -> Self {
        Self::hold(duration_s).with_roll_to(deg)
    }
    /// Adds a speed target.
    pub fn with_speed_to(mut self, speed_mps: f64) -> Self {
        self.speed_to_mps = Some(speed_mps);
        self
    }
    /// Adds a heading change.
    pub fn with_turn(mut self, deg: f64) -> Self {
        self.turn_deg = Some(deg);
        self
    }
    /// Adds a pitch target.
    pub fn with_pitch_to(mut self, deg: f64) -> Self {
        self.pitch_to_deg = Some(deg);
        self
    }
    /// Adds a roll target.
    pub fn with_roll_to(mut self, deg: f64) -> Self {
        self.roll_to_deg = Some(deg);
        self
    }
    /// Adds a label.
    pub fn labelled(mut self, label: &str) -> Self {
        self.label = Some(label.to_owned());
        self
    }
}

/// Largest |pitch| and |roll| a segment may ask for (deg): far from the
/// Euler singularity and from anything a road vehicle does.
pub const MAX_TILT_DEG: f64 = 60.0;

/// What a land vehicle's sensors can plausibly see: one set of limits for scenarios
/// ([`Scenario::validate`]) and for recorded data (the `odoins` readers).
pub mod limits {
    /// Largest plausible angular rate (rad/s); larger usually means deg/s given as rad/s.
    pub const MAX_RATE_RADPS: f64 = 10.0;
    /// Largest plausible specific force (m/s²), 20 g.
    pub const MAX_SPECIFIC_FORCE_MPS2: f64 = 20.0 * 9.80665;
    /// Largest plausible land-vehicle speed (m/s); larger usually means km/h given as m/s.
    pub const MAX_SPEED_MPS: f64 = 100.0;
    /// The most samples of one drive (55.6 h at 100 Hz): bounds what a scenario asks
    /// the simulator to hold and what a reader accepts.
    pub const MAX_SAMPLES: usize = 20_000_000;
    /// IMU rates a scenario may use (Hz), as the readers accept (10 Hz … 10 kHz).
    pub const RATE_RANGE_HZ: (f64, f64) = (10.0, 10_000.0);
}

impl Scenario {
    /// The shipped TOML of [`Scenario::paper_table1`], with comments.
    pub const PAPER_TABLE1_TOML: &'static str = include_str!("../scenarios/paper_table1.toml");
    /// The MEMS-grade IMU on the same drive with simulated GNSS (issue 13),
    /// `scenarios/mems_gnss.toml`.
    pub const MEMS_GNSS_TOML: &'static str = include_str!("../scenarios/mems_gnss.toml");

    /// The paper's simulation (Gao et al. 2018, §4, Figs. 2–3, Table 1):
    /// 600 s at 100 Hz near Harbin, a closed "回"-shaped loop of four right
    /// turns driven at 10 m/s.
    ///
    /// | t (s) | motion |
    /// | --- | --- |
    /// | 0–90 | stationary, heading north |
    /// | 90–110 | accelerate to 10 m/s, straight and level (TYPE1) |
    /// | 110–145 | cruise north |
    /// | 145–157 | first 90° right turn (TYPE3), now east |
    /// | 157–271 | east leg: grade up to +4° at 197 s (TYPE3 pitch), 15 s on the grade (TYPE2), back to level; 10 s level; down to −4°, 15 s, level |
    /// | 271–283 | second turn, now south |
    /// | 283–385 | south leg with a 3° bank (camber) 319–349 s |
    /// | 385–397 | third turn, now west |
    /// | 397–511 | west leg: the east leg's grade changes again |
    /// | 511–523 | fourth turn, north |
    /// | 523–570 | cruise north |
    /// | 570–590 | decelerate to a stop (TYPE1) |
    /// | 590–600 | stationary |
    ///
    /// The legs close: north 450 m + 570 m = south 1020 m, and east = west
    /// (same segments), so the vehicle stops where it started (to the
    /// 0.24 m east that meridian convergence leaves on a rectangle this size).
    ///
    /// Sensor values, Table 1: gyro drift 0.02 °/h per axis as
    /// `[+0.02, −0.02, +0.02]`, accelerometer bias 100 µg per axis as
    /// `[+100, −100, +100]`, `k = 1.002`, `[αx αy αz] = [20 10 30]'`,
    /// `l^b = [2 5 −0.5]` m, initial attitude error `[1 1 10]°`.
    /// **Project assumptions** (the paper gives no noise): ARW 0.001 °/√h,
    /// VRW 10 µg/√Hz, odometer white noise 0.01 m/s per sample, height 150 m;
    /// no bias instability, scale-factor, misalignment, quantisation or delay.
    pub fn paper_table1() -> Self {
        let east_west_leg = |dir: &str| {
            vec![
                Segment::hold(40.0),
                Segment::pitch_to(6.0, 4.0)
                    .labelled(&format!("{dir} leg: grade change up (TYPE3)")),
                Segment::hold(15.0).labelled(&format!("{dir} leg: climb on a +4° grade (TYPE2)")),
                Segment::pitch_to(6.0, 0.0).labelled(&format!("{dir} leg: level off")),
                Segment::hold(10.0),
                Segment::pitch_to(6.0, -4.0).labelled(&format!("{dir} leg: grade change down")),
                Segment::hold(15.0).labelled(&format!("{dir} leg: descend a −4° grade (TYPE2)")),
                Segment::pitch_to(6.0, 0.0).labelled(&format!("{dir} leg: level off")),
                Segment::hold(10.0),
            ]
        };
        let mut segments = vec![
            Segment::hold(90.0).labelled("stationary start"),
            Segment::speed_to(20.0, 10.0).labelled("accelerate north (TYPE1)"),
            Segment::hold(35.0),
            Segment::turn(12.0, 90.0).labelled("first turn, to east (TYPE3)"),
        ];
        segments.extend(east_west_leg("east"));
        segments.extend([
            Segment::turn(12.0, 90.0).labelled("second turn, to south"),
            Segment::hold(36.0),
            Segment::roll_to(5.0, 3.0).labelled("bank onto a 3° camber"),
            Segment::hold(20.0).labelled("cruise on the camber (TYPE2)"),
            Segment::roll_to(5.0, 0.0).labelled("level"),
            Segment::hold(36.0),
            Segment::turn(12.0, 90.0).labelled("third turn, to west"),
        ]);
        segments.extend(east_west_leg("west"));
        segments.extend([
            Segment::turn(12.0, 90.0).labelled("fourth turn, to north"),
            Segment::hold(47.0),
            Segment::speed_to(20.0, 0.0).labelled("decelerate to a stop (TYPE1)"),
            Segment::hold(10.0).labelled("stationary end"),
        ]);
        Self {
            name: "paper_table1".to_owned(),
            rate_hz: 100.0,
            location: Location {
                lat_deg: 45.75,
                lon_deg: 126.63,
                height_m: 150.0,
            },
            initial: InitialState {
                heading_deg: 0.0,
                pitch_deg: 0.0,
                roll_deg: 0.0,
                speed_mps: 0.0,
            },
            imu: ImuErrors {
                gyro_drift_deg_per_h: [0.02, -0.02, 0.02],
                gyro_arw_deg_per_sqrt_h: 0.001,
                gyro_bias_instability_deg_per_h: 0.0,
                gyro_bias_correlation_time_s: 0.0,
                gyro_scale_factor_ppm: [0.0; 3],
                gyro_misalignment_arcsec: [0.0; 6],
                gyro_quantum_arcsec: 0.0,
                accel_bias_ug: [100.0, -100.0, 100.0],
                accel_vrw_ug_per_sqrt_hz: 10.0,
                accel_bias_instability_ug: 0.0,
                accel_bias_correlation_time_s: 0.0,
                accel_scale_factor_ppm: [0.0; 3],
                accel_misalignment_arcsec: [0.0; 6],
                accel_quantum_mps: 0.0,
            },
            odometer: OdometerConfig {
                scale_factor_k: 1.002,
                mounting_arcmin: [20.0, 10.0, 30.0],
                lever_arm_m: [2.0, 5.0, -0.5],
                speed_noise_mps: 0.01,
                distance_per_pulse_m: 0.0,
                delay_s: 0.0,
            },
            alignment: AlignmentConfig {
                mode: AlignmentMode::SelfContained,
                initial_attitude_error_deg: [1.0, 1.0, 10.0],
                gyro_bias_prior_deg_per_h: None,
                accel_bias_prior_ug: None,
            },
            gnss: None,
            segments,
        }
    }

    /// Parses and validates a scenario. Unknown or missing fields are errors
    /// that name the field (toml's message); out-of-range values are
    /// [`SimError::InvalidField`] / [`SimError::InvalidSegment`].
    pub fn from_toml_str(s: &str) -> Result<Self, SimError> {
        let sc: Self = toml::from_str(s).map_err(|e| SimError::Toml {
            message: e.to_string(),
        })?;
        sc.validate()?;
        Ok(sc)
    }

    /// The scenario as TOML (round-trips through [`Scenario::from_toml_str`]).
    pub fn to_toml_string(&self) -> String {
        // Invariant: every field is a plain number, string, array or table,
        // all of which TOML represents.
        toml::to_string(self).expect("a Scenario is always representable in TOML")
    }

    /// The same drive and installation (`k`, mounting, lever arm) with every
    /// sensor error switched off: no biases, noise, bias instability, scale
    /// factor, misalignment, quantisation or delay (GNSS noise too, if any).
    pub fn noise_free(&self) -> Self {
        let mut s = self.clone();
        s.imu = ImuErrors {
            gyro_drift_deg_per_h: [0.0; 3],
            gyro_arw_deg_per_sqrt_h: 0.0,
            gyro_bias_instability_deg_per_h: 0.0,
            gyro_bias_correlation_time_s: self.imu.gyro_bias_correlation_time_s,
            gyro_scale_factor_ppm: [0.0; 3],
            gyro_misalignment_arcsec: [0.0; 6],
            gyro_quantum_arcsec: 0.0,
            accel_bias_ug: [0.0; 3],
            accel_vrw_ug_per_sqrt_hz: 0.0,
            accel_bias_instability_ug: 0.0,
            accel_bias_correlation_time_s: self.imu.accel_bias_correlation_time_s,
            accel_scale_factor_ppm: [0.0; 3],
            accel_misalignment_arcsec: [0.0; 6],
            accel_quantum_mps: 0.0,
        };
        s.odometer.speed_noise_mps = 0.0;
        s.odometer.distance_per_pulse_m = 0.0;
        s.odometer.delay_s = 0.0;
        if let Some(g) = &mut s.gnss {
            g.position_sigma_m = 0.0;
            g.speed_sigma_mps = 0.0;
            g.course_sigma_deg = 0.0;
            g.vertical_speed_sigma_mps = 0.0;
        }
        s
    }

    /// The same scenario starting at another heading (deg, clockwise from
    /// north); the whole drive turns with it.
    pub fn with_initial_heading_deg(&self, heading_deg: f64) -> Self {
        let mut s = self.clone();
        s.initial.heading_deg = heading_deg;
        s
    }

    /// Total drive duration (s): the sum of the segment durations.
    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(|s| s.duration_s).sum()
    }

    /// Number of IMU samples of the drive (`duration × rate`), after validation.
    pub fn sample_count(&self) -> Result<usize, SimError> {
        self.validate()?;
        Ok(self.whole_samples().expect("validated above"))
    }

    fn whole_samples(&self) -> Option<usize> {
        let n = self.duration_s() * self.rate_hz;
        let r = n.round();
        ((n - r).abs() < 1e-6 * r.max(1.0) && r >= 1.0).then_some(r as usize)
    }

    /// Checks every field's range; [`simulate`](crate::simulate) calls it too.
    pub fn validate(&self) -> Result<(), SimError> {
        let field = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SimError::InvalidField {
                    field,
                    value,
                    reason,
                })
            }
        };
        let finite = |name: &'static str, v: &[f64]| {
            v.iter()
                .try_for_each(|&x| field(name, x, true, "must be finite"))
        };
        let nonneg =
            |name: &'static str, v: f64| field(name, v, v >= 0.0, "must be finite and >= 0");
        use limits::{MAX_RATE_RADPS, MAX_SAMPLES, MAX_SPECIFIC_FORCE_MPS2, MAX_SPEED_MPS};
        field(
            "rate_hz",
            self.rate_hz,
            (limits::RATE_RANGE_HZ.0..=limits::RATE_RANGE_HZ.1).contains(&self.rate_hz),
            "must be within 10…10000 Hz",
        )?;
        let loc = &self.location;
        field(
            "location.lat_deg",
            loc.lat_deg,
            loc.lat_deg.abs() < 89.0,
            "must be within ±89° (the ENU frame is singular at the poles)",
        )?;
        field(
            "location.lon_deg",
            loc.lon_deg,
            loc.lon_deg.abs() <= 180.0,
            "must be within [-180, 180]°",
        )?;
        field(
            "location.height_m",
            loc.height_m,
            (-500.0..=10_000.0).contains(&loc.height_m),
            "must be within -500…10000 m",
        )?;
        let ini = &self.initial;
        finite("initial.heading_deg", &[ini.heading_deg])?;
        field(
            "initial.pitch_deg",
            ini.pitch_deg,
            ini.pitch_deg.abs() < MAX_TILT_DEG,
            "|pitch| must be < 60°",
        )?;
        field(
            "initial.roll_deg",
            ini.roll_deg,
            ini.roll_deg.abs() < MAX_TILT_DEG,
            "|roll| must be < 60°",
        )?;
        field(
            "initial.speed_mps",
            ini.speed_mps,
            (0.0..=MAX_SPEED_MPS).contains(&ini.speed_mps),
            "must be within 0…100 m/s (a land vehicle; km/h given as m/s?)",
        )?;
        let imu = &self.imu;
        finite("imu.gyro_drift_deg_per_h", &imu.gyro_drift_deg_per_h)?;
        nonneg("imu.gyro_arw_deg_per_sqrt_h", imu.gyro_arw_deg_per_sqrt_h)?;
        nonneg(
            "imu.gyro_bias_instability_deg_per_h",
            imu.gyro_bias_instability_deg_per_h,
        )?;
        field(
            "imu.gyro_bias_correlation_time_s",
            imu.gyro_bias_correlation_time_s,
            imu.gyro_bias_instability_deg_per_h == 0.0 || imu.gyro_bias_correlation_time_s > 0.0,
            "must be > 0 when gyro_bias_instability_deg_per_h is set",
        )?;
        finite("imu.gyro_scale_factor_ppm", &imu.gyro_scale_factor_ppm)?;
        finite(
            "imu.gyro_misalignment_arcsec",
            &imu.gyro_misalignment_arcsec,
        )?;
        nonneg("imu.gyro_quantum_arcsec", imu.gyro_quantum_arcsec)?;
        finite("imu.accel_bias_ug", &imu.accel_bias_ug)?;
        nonneg("imu.accel_vrw_ug_per_sqrt_hz", imu.accel_vrw_ug_per_sqrt_hz)?;
        nonneg(
            "imu.accel_bias_instability_ug",
            imu.accel_bias_instability_ug,
        )?;
        field(
            "imu.accel_bias_correlation_time_s",
            imu.accel_bias_correlation_time_s,
            imu.accel_bias_instability_ug == 0.0 || imu.accel_bias_correlation_time_s > 0.0,
            "must be > 0 when accel_bias_instability_ug is set",
        )?;
        finite("imu.accel_scale_factor_ppm", &imu.accel_scale_factor_ppm)?;
        finite(
            "imu.accel_misalignment_arcsec",
            &imu.accel_misalignment_arcsec,
        )?;
        nonneg("imu.accel_quantum_mps", imu.accel_quantum_mps)?;
        let odo = &self.odometer;
        field(
            "odometer.scale_factor_k",
            odo.scale_factor_k,
            odo.scale_factor_k > 0.0,
            "must be finite and > 0",
        )?;
        finite("odometer.mounting_arcmin", &odo.mounting_arcmin)?;
        field(
            "odometer.mounting_arcmin",
            odo.mounting_arcmin[0],
            odo.mounting_arcmin[0].abs() < 90.0 * 60.0,
            "|αx| must be < 90°",
        )?;
        finite("odometer.lever_arm_m", &odo.lever_arm_m)?;
        nonneg("odometer.speed_noise_mps", odo.speed_noise_mps)?;
        nonneg("odometer.distance_per_pulse_m", odo.distance_per_pulse_m)?;
        nonneg("odometer.delay_s", odo.delay_s)?;
        finite(
            "alignment.initial_attitude_error_deg",
            &self.alignment.initial_attitude_error_deg,
        )?;
        for (name, v) in [
            (
                "alignment.gyro_bias_prior_deg_per_h",
                self.alignment.gyro_bias_prior_deg_per_h,
            ),
            (
                "alignment.accel_bias_prior_ug",
                self.alignment.accel_bias_prior_ug,
            ),
        ] {
            if let Some(v) = v {
                field(name, v, v > 0.0, "must be finite and > 0")?;
            }
        }
        if let Some(g) = &self.gnss {
            let per_fix = self.rate_hz / g.rate_hz;
            field(
                "gnss.rate_hz",
                g.rate_hz,
                g.rate_hz > 0.0
                    && g.rate_hz <= self.rate_hz
                    && (per_fix - per_fix.round()).abs() < 1e-9 * per_fix,
                "must be > 0 and divide rate_hz (fixes fall on IMU epochs)",
            )?;
            nonneg("gnss.position_sigma_m", g.position_sigma_m)?;
            nonneg("gnss.speed_sigma_mps", g.speed_sigma_mps)?;
            nonneg("gnss.course_sigma_deg", g.course_sigma_deg)?;
            nonneg("gnss.vertical_speed_sigma_mps", g.vertical_speed_sigma_mps)?;
            finite("gnss.lever_arm_m", &g.lever_arm_m)?;
        }
        if self.segments.is_empty() {
            return Err(SimError::NoSegments);
        }
        let duration = self.duration_s();
        field(
            "segments.duration_s",
            duration,
            duration * self.rate_hz <= MAX_SAMPLES as f64,
            "the drive (sum of durations × rate_hz) exceeds 20 000 000 samples",
        )?;
        let mut speed = ini.speed_mps;
        for (index, s) in self.segments.iter().enumerate() {
            let seg = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
                if ok && value.is_finite() {
                    Ok(())
                } else {
                    Err(SimError::InvalidSegment {
                        index,
                        field,
                        value,
                        reason,
                    })
                }
            };
            seg(
                "duration_s",
                s.duration_s,
                s.duration_s > 0.0,
                "must be finite and > 0",
            )?;
            if let Some(v) = s.speed_to_mps {
                seg(
                    "speed_to_mps",
                    v,
                    v >= 0.0,
                    "must be finite and >= 0 (no reversing)",
                )?;
                seg(
                    "speed_to_mps",
                    v,
                    v <= MAX_SPEED_MPS,
                    "must be <= 100 m/s (a land vehicle; km/h given as m/s?)",
                )?;
                // The profiles are sin²-shaped: the peak is twice the mean rate.
                seg(
                    "speed_to_mps",
                    v,
                    2.0 * (v - speed).abs() / s.duration_s <= MAX_SPECIFIC_FORCE_MPS2,
                    "the speed change is faster than 20 g over the segment's duration",
                )?;
            }
            let v_max = speed.max(s.speed_to_mps.unwrap_or(speed));
            if let Some(v) = s.turn_deg {
                seg("turn_deg", v, true, "must be finite")?;
                let peak_radps = 2.0 * v.to_radians().abs() / s.duration_s;
                seg(
                    "turn_deg",
                    v,
                    peak_radps <= MAX_RATE_RADPS,
                    "turns faster than 10 rad/s over the segment's duration",
                )?;
                seg(
                    "turn_deg",
                    v,
                    peak_radps * v_max <= MAX_SPECIFIC_FORCE_MPS2,
                    "the centripetal acceleration of this turn exceeds 20 g",
                )?;
            }
            speed = s.speed_to_mps.unwrap_or(speed);
            if let Some(v) = s.pitch_to_deg {
                seg(
                    "pitch_to_deg",
                    v,
                    v.abs() < MAX_TILT_DEG,
                    "|pitch| must be < 60°",
                )?;
            }
            if let Some(v) = s.roll_to_deg {
                seg(
                    "roll_to_deg",
                    v,
                    v.abs() < MAX_TILT_DEG,
                    "|roll| must be < 60°",
                )?;
            }
        }
        if self.whole_samples().is_none() {
            return Err(SimError::DurationNotWholeSamples {
                duration_s: self.duration_s(),
                rate_hz: self.rate_hz,
            });
        }
        Ok(())
    }
}
