//! The whole in-motion alignment: pre-calibration, coarse alignment
//! (self-contained start) and the EKF fine alignment, streaming ([`Aligner`])
//! or in passes over data that can be read more than once ([`align_in_passes`],
//! [`align()`]).

use odoins_attitude::{MountingAngles, Vec3};
use odoins_odometer::{OdometerModel, Sample};
use odoins_strapdown::{NavState, SampleInterval};

use crate::coarse::{CoarseAligner, CoarseAlignment, CoarseConfig};
use crate::config::{AlignConfig, COARSE_WINDOW_S, CalibrationPrior, StartMode, validate};
use crate::ekf::{Covariance, NX};
use crate::error::FilterError;
use crate::fine::{Estimate, FineAligner, FineStart, HistoryRow, Recovery, UpdateStats};
use crate::monitor::MonitorSummary;
use crate::precal::{PreCalibration, PreCalibrator, check_windows};

/// The result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignResult {
    /// Analytic pre-calibration.
    pub precal: PreCalibration,
    /// Coarse alignment (self-contained mode only).
    pub coarse: Option<CoarseAlignment>,
    /// Final estimates.
    pub estimate: Estimate,
    /// Final error covariance (layout [`crate::idx`]).
    pub covariance: Covariance,
    /// History (1 Hz by default), starting at t = 0.
    pub history: Vec<HistoryRow>,
    /// Update statistics.
    pub stats: UpdateStats,
    /// Innovation statistics per measurement component (health checks).
    pub monitor: MonitorSummary,
    /// The EKF's prior 1σ of `k`, `αx`, `αz` (rad for the angles), as
    /// [`AlignConfig::calibration_prior`] chose them.
    pub calibration_prior_sigma: [f64; 3],
    /// The filter's recoveries from long runs of rejected updates.
    pub recoveries: Vec<Recovery>,
    /// The GNSS updates' statistics, when aided ([`Aiding::gnss`]).
    pub gnss: Option<crate::gnss::GnssStats>,
}

impl AlignResult {
    /// Final 1σ of every error state.
    pub fn sigma(&self) -> [f64; NX] {
        core::array::from_fn(|i| self.covariance[(i, i)].max(0.0).sqrt())
    }
}

/// Where the streaming [`Aligner`] is.
#[derive(Debug, Clone)]
enum Phase {
    /// Before the first sample (its odometer speed gives the initial velocity).
    Start,
    /// The EKF runs per sample.
    Fine(Box<FineAligner>),
    /// An error was returned; the aligner is spent.
    Failed,
}

/// The streaming alignment after the pre-calibration (and, in the
/// self-contained mode, after the coarse alignment): the EKF from t = 0 over
/// every sample pushed, started at the given attitude ([`Aligner::new`],
/// [`StartMode::GivenAttitude`]) or at a coarse alignment solved in an
/// earlier pass over the data ([`Aligner::with_coarse`], e.g. a
/// [`CoarseAligner::for_alignment`] pass).
///
/// Memory: nothing grows with the drive but the history rows, held until
/// taken with [`Aligner::drain_history`]; with `history_every_samples = 0`
/// there are none.
///
/// After an error the aligner is spent: every later call returns an error.
#[derive(Debug, Clone)]
pub struct Aligner {
    dt: SampleInterval,
    cfg: AlignConfig,
    precal: PreCalibration,
    mounting: MountingAngles,
    coarse: Option<CoarseAlignment>,
    phase: Phase,
    samples: usize,
    gnss: Option<crate::gnss::GnssAiding>,
}

impl Aligner {
    /// An alignment from the given attitude of `cfg`
    /// ([`StartMode::GivenAttitude`]) with the pre-calibration `precal` (from
    /// [`crate::PreCalibrator`] over the same data). A self-contained start
    /// needs its coarse alignment: [`Aligner::with_coarse`]
    /// ([`FilterError::NeedsCoarseAlignment`] here).
    pub fn new(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
    ) -> Result<Self, FilterError> {
        if matches!(cfg.start, StartMode::SelfContained { .. }) {
            return Err(FilterError::NeedsCoarseAlignment);
        }
        Self::start(dt, cfg, precal, None)
    }

    /// A self-contained alignment whose coarse alignment was solved
    /// in an earlier pass (a [`CoarseAligner::for_alignment`] over the same
    /// data): the EKF starts at `coarse.c_b_n0` with the σ of `cfg`'s
    /// [`StartMode::SelfContained`]. (With a [`StartMode::GivenAttitude`]
    /// configuration `coarse` is not used.)
    pub fn with_coarse(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
        coarse: &CoarseAlignment,
    ) -> Result<Self, FilterError> {
        let coarse = matches!(cfg.start, StartMode::SelfContained { .. }).then_some(*coarse);
        Self::start(dt, cfg, precal, coarse)
    }

    fn start(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
        coarse: Option<CoarseAlignment>,
    ) -> Result<Self, FilterError> {
        validate(cfg)?;
        Ok(Self {
            dt,
            cfg: *cfg,
            precal: *precal,
            mounting: mounting_of(cfg, precal),
            coarse,
            phase: Phase::Start,
            samples: 0,
            gnss: None,
        })
    }

    /// GNSS velocity aiding of the EKF ([`crate::gnss`]).
    pub fn with_gnss(mut self, gnss: crate::gnss::GnssAiding) -> Self {
        self.gnss = Some(gnss);
        self
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// History rows due but not yet taken.
    pub fn buffered_history_rows(&self) -> usize {
        match &self.phase {
            Phase::Fine(f) => f.buffered_history_rows(),
            _ => 0,
        }
    }

    /// The history rows due since the last call, oldest first (at most two
    /// per push). Rows never taken end up in [`AlignResult::history`].
    pub fn drain_history(&mut self) -> impl Iterator<Item = HistoryRow> + '_ {
        match &mut self.phase {
            Phase::Fine(f) => Some(f.drain_history()),
            _ => None,
        }
        .into_iter()
        .flatten()
    }

    /// The configuration the EKF starts with: the calibration priors of
    /// [`AlignConfig::calibration_prior`], and with no odometer reading at the
    /// first sample a velocity prior of [`UNKNOWN_SPEED_SIGMA_MPS`].
    fn fine_config(&self, first_reading: bool) -> AlignConfig {
        let mut cfg = self.cfg;
        let [k, ax, az] = self.calibration_prior_sigma();
        cfg.odometer.k_sigma = k;
        cfg.odometer.alpha_sigma_rad = ax.max(az);
        if !first_reading {
            cfg.odometer.velocity_sigma_mps =
                cfg.odometer.velocity_sigma_mps.max(UNKNOWN_SPEED_SIGMA_MPS);
        }
        cfg
    }

    /// The EKF's prior 1σ of `k`, `αx`, `αz` (rad for the angles).
    pub fn calibration_prior_sigma(&self) -> [f64; 3] {
        match self.cfg.calibration_prior {
            CalibrationPrior::FromPreCalibration => {
                self.precal.prior_sigmas(self.cfg.noise.odo_speed_sigma_mps)
            }
            CalibrationPrior::Fixed => {
                let o = &self.cfg.odometer;
                [o.k_sigma, o.alpha_sigma_rad, o.alpha_sigma_rad]
            }
        }
    }

    /// The EKF this aligner runs from the first sample, whose odometer reading
    /// (`None`: excluded) gives the initial velocity along the odometer's axis:
    /// the start (coarse or given attitude, pre-calibrated `k` and mounting) and
    /// the configuration of [`Aligner::calibration_prior_sigma`]'s priors. It is
    /// the one code path of the EKF's start: [`Aligner::push`] calls it at the
    /// first sample, and a smoother's forward pass
    /// ([`crate::smooth`], with [`FineAligner::record_epochs`]) starts from it, so
    /// that both run the same filter bit for bit.
    pub fn start_fine(&self, first_odo_speed_mps: Option<f64>) -> Result<FineAligner, FilterError> {
        let u_b = self.mounting.forward_axis_b();
        let (c_b_n0, sigma_level_rad, sigma_heading_rad, heading_hold_s) = match self.cfg.start {
            StartMode::SelfContained {
                sigma_level_rad,
                sigma_heading_rad,
                ..
            } => {
                let c = self.coarse.ok_or(FilterError::NeedsCoarseAlignment)?;
                (c.c_b_n0, sigma_level_rad, sigma_heading_rad, 0.0)
            }
            StartMode::GivenAttitude {
                c_b_n,
                sigma_level_rad,
                sigma_heading_rad,
                heading_hold_s,
            } => (c_b_n, sigma_level_rad, sigma_heading_rad, heading_hold_s),
        };
        // Without a reading the speed is unknown: start at rest with a prior
        // wide enough for any road speed (the first odometer update fixes it).
        let v_b0 = u_b * (self.precal.k * first_odo_speed_mps.unwrap_or(0.0));
        let start = FineStart {
            nav: NavState {
                c_b_n: c_b_n0,
                v_n: c_b_n0 * v_b0,
                pos: self.cfg.location,
            },
            odometer: OdometerModel {
                k: self.precal.k,
                mounting: self.mounting,
                lever_arm_b: Vec3::from_array(self.cfg.odometer.lever_arm_b_m),
            },
            sigma_level_rad,
            sigma_heading_rad,
            heading_hold_s,
        };
        FineAligner::new(
            self.dt,
            &self.fine_config(first_odo_speed_mps.is_some()),
            &start,
        )
    }

    /// The next sample: IMU increment and the odometer's mean speed over its interval.
    pub fn push(&mut self, sample: &Sample) -> Result<(), FilterError> {
        let r = self.push_inner(sample);
        if r.is_err() {
            self.phase = Phase::Failed;
        }
        r
    }

    fn push_inner(&mut self, sample: &Sample) -> Result<(), FilterError> {
        self.samples += 1;
        match core::mem::replace(&mut self.phase, Phase::Failed) {
            Phase::Start => {
                let mut fine = self.start_fine(sample.odometer())?;
                if let Some(g) = self.gnss.take() {
                    fine = fine.with_gnss(g);
                }
                fine.push(sample)?;
                self.phase = Phase::Fine(Box::new(fine));
            }
            Phase::Fine(mut fine) => {
                fine.push(sample)?;
                self.phase = Phase::Fine(fine);
            }
            Phase::Failed => return Err(FilterError::Spent),
        }
        Ok(())
    }

    /// The result: estimates, covariance, statistics, and the history rows
    /// not taken.
    pub fn finish(self) -> Result<AlignResult, FilterError> {
        if self.samples < self.cfg.update_every_samples {
            return Err(FilterError::TooFewSamples {
                needed: self.cfg.update_every_samples,
                got: self.samples,
            });
        }
        let calibration_prior_sigma = self.calibration_prior_sigma();
        let fine = match self.phase {
            Phase::Fine(fine) => fine.finish(),
            Phase::Failed => return Err(FilterError::Spent),
            // Samples were pushed (at least `update_every_samples` ≥ 1), so the EKF runs.
            Phase::Start => {
                return Err(FilterError::TooFewSamples {
                    needed: 1,
                    got: self.samples,
                });
            }
        };
        Ok(AlignResult {
            precal: self.precal,
            coarse: self.coarse,
            estimate: fine.estimate,
            covariance: fine.covariance,
            history: fine.history,
            stats: fine.stats,
            monitor: fine.monitor,
            calibration_prior_sigma,
            recoveries: fine.recoveries,
            gnss: fine.gnss,
        })
    }
}

/// 1σ of the initial speed (m/s) when the first sample has no odometer
/// reading: a road vehicle's speed is unknown within this.
pub const UNKNOWN_SPEED_SIGMA_MPS: f64 = 30.0;

/// The mounting the alignment uses: the pre-calibrated `αx, αz`, the configured `αy`.
fn mounting_of(cfg: &AlignConfig, precal: &PreCalibration) -> MountingAngles {
    MountingAngles {
        alpha_x_rad: precal.mounting.alpha_x_rad,
        alpha_y_rad: cfg.odometer.alpha_y_rad,
        alpha_z_rad: precal.mounting.alpha_z_rad,
    }
}

impl CoarseAligner {
    /// The coarse alignment a self-contained [`Aligner`] with `cfg` starts
    /// from (1 s epochs from 10 s on, up to `coarse_end_index` and at most
    /// [`COARSE_WINDOW_S`], with the pre-calibrated `k` and mounting): a pass
    /// over the data before [`Aligner::with_coarse`].
    pub fn for_alignment(
        dt: SampleInterval,
        cfg: &AlignConfig,
        precal: &PreCalibration,
    ) -> Result<Self, FilterError> {
        let window = (COARSE_WINDOW_S / dt.seconds()).round() as usize;
        let end_index = match cfg.start {
            StartMode::SelfContained {
                coarse_end_index, ..
            } => Some(coarse_end_index.map_or(window, |e| e.min(window))),
            StartMode::GivenAttitude { .. } => None,
        };
        let cc = CoarseConfig {
            location: cfg.location,
            end_index,
            epoch_every_samples: (1.0 / dt.seconds()).round().max(1.0) as usize,
            min_epoch_time_s: 10.0,
        };
        let u_b = mounting_of(cfg, precal).forward_axis_b();
        CoarseAligner::new(dt, precal.k, &u_b, &cc)
    }
}

/// One pass over the data from its first sample: the closure given to
/// [`align_in_passes`]' reader, fed with the samples in order.
pub type Sink<'a> = dyn FnMut(&Sample) -> Result<(), FilterError> + 'a;

/// The whole alignment over data that can be read more than once, in order:
/// a [`crate::PreCalibrator`] pass over the TYPE1 `windows` (`[start, end)`
/// increment indices, e.g. from `odoins-observe`), in self-contained mode a
/// [`CoarseAligner`] pass over the first [`COARSE_WINDOW_S`] (or
/// `coarse_end_index`) samples, then an [`Aligner`] pass with the EKF over
/// everything. `pass(take, sink)` must feed `sink` the first `take` samples
/// (`usize::MAX`: all) and may fail with the caller's own error (a file that
/// cannot be read again, say). Nothing here holds the data: memory is that of
/// the three objects.
pub fn align_in_passes<E: From<FilterError>>(
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
    pass: impl FnMut(usize, &mut Sink<'_>) -> Result<(), E>,
) -> Result<AlignResult, E> {
    align_in_passes_aided(dt, cfg, windows, Aiding::default(), pass)
}

/// What [`align_in_passes_aided`] adds to [`align_in_passes`].
#[derive(Debug, Clone, Default)]
pub struct Aiding {
    /// GNSS velocity aiding of the EKF.
    pub gnss: Option<crate::gnss::GnssAiding>,
    /// With no TYPE1 window, start the EKF from the nominal odometer
    /// ([`PreCalibration::nominal`]: `k = 1`, `αx = αz = 0`) with the fixed
    /// priors of `cfg.odometer` ([`CalibrationPrior::Fixed`]) instead of
    /// failing with [`FilterError::NoCalibrationWindows`]: for drives where
    /// the EKF alone (or GNSS) must find `k` and the mounting angles.
    pub nominal_without_windows: bool,
}

/// [`align_in_passes`] with [`Aiding`].
pub fn align_in_passes_aided<E: From<FilterError>>(
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
    aiding: Aiding,
    mut pass: impl FnMut(usize, &mut Sink<'_>) -> Result<(), E>,
) -> Result<AlignResult, E> {
    validate(cfg)?;
    let nominal = windows.is_empty() && aiding.nominal_without_windows;
    let fixed = AlignConfig {
        calibration_prior: CalibrationPrior::Fixed,
        ..*cfg
    };
    let cfg = if nominal { &fixed } else { cfg };
    let precal = if nominal {
        PreCalibration::nominal(cfg.odometer.alpha_y_rad)
    } else {
        let mut pre = PreCalibrator::for_alignment(dt, windows, &cfg.noise)?
            .with_speed_noise(cfg.odo_speed_noise);
        pass(usize::MAX, &mut |s| pre.push(s))?;
        pre.finish()?
    };
    // A scale factor this far from 1 is a unit or axis error, not a tyre: the
    // EKF, linearised about it, would only diverge (to NaN with km/h speeds).
    if !(PLAUSIBLE_K.0..=PLAUSIBLE_K.1).contains(&precal.k) {
        return Err(FilterError::ImplausibleScaleFactor {
            k: precal.k,
            windows: precal.windows_used,
            window_s: precal.samples_used as f64 * dt.seconds(),
        }
        .into());
    }
    let mut a = match cfg.start {
        StartMode::SelfContained { .. } => {
            let mut c = CoarseAligner::for_alignment(dt, cfg, &precal)?;
            pass(c.samples_needed(), &mut |s| c.push(s))?;
            Aligner::with_coarse(dt, cfg, &precal, &c.finish()?)?
        }
        StartMode::GivenAttitude { .. } => Aligner::new(dt, cfg, &precal)?,
    };
    if let Some(g) = aiding.gnss {
        a = a.with_gnss(g);
    }
    pass(usize::MAX, &mut |s| a.push(s))?;
    Ok(a.finish()?)
}

/// The odometer scale factors `k` (y = v/k) the alignment accepts from the
/// pre-calibration: a tyre is within a few per cent of its nominal size, so
/// anything outside is a wrong unit (km/h gives k ≈ 0.28, an accelerometer in g
/// about 0.1) or a wrong axis.
pub const PLAUSIBLE_K: (f64, f64) = (0.7, 1.3);

/// [`align_in_passes`] over data in memory.
pub fn align(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &AlignConfig,
    windows: &[(usize, usize)],
) -> Result<AlignResult, FilterError> {
    validate(cfg)?;
    if samples.len() < cfg.update_every_samples {
        return Err(FilterError::TooFewSamples {
            needed: cfg.update_every_samples,
            got: samples.len(),
        });
    }
    check_windows(windows, samples.len())?;
    align_in_passes(dt, cfg, windows, |take, sink| {
        samples.iter().take(take).try_for_each(&mut *sink)
    })
}
