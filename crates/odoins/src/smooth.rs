//! `align --smooth`: a Rauch–Tung–Striebel pass ([`odoins_filter::smooth`]) over
//! the EKF's stored epochs, after the pipeline: a fifth pass over the screened
//! samples re-runs the fine alignment — the aligner's own EKF start
//! ([`Aligner::start_fine`]) from the pipeline's pre-calibration, coarse alignment
//! and configuration — with its epochs recorded (the same numbers: a test), into an
//! [`EpochFileStore`] — in memory up to [`MEMORY_LIMIT_BYTES`], in an unlinked
//! temporary file beyond — which the backward pass reads in reverse.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};

use odoins_filter::smooth::{EpochRecord, EpochStore, RECORD_F64S};
use odoins_filter::{Aligner, FilterError, FineAligner, HistoryRow, process_noise};

use serde::{Deserialize, Serialize};

use crate::io::{DriveSource, IoError};
use crate::pipeline::{Outcome, PipelineError};
use crate::report::Attitude;

/// Epoch records held in memory before the rest go to a temporary file (bytes):
/// about 4 000 updates (400 s at 10 Hz).
pub const MEMORY_LIMIT_BYTES: usize = 8 << 20;

const RECORD_BYTES: usize = RECORD_F64S * 8;

/// Random-access store of epoch records: memory, then a temporary file.
#[derive(Debug)]
pub struct EpochFileStore {
    mem: Vec<EpochRecord>,
    limit: usize,
    file: Option<(File, std::path::PathBuf)>,
    on_disk: usize,
}

impl Drop for EpochFileStore {
    fn drop(&mut self) {
        if let Some((_, p)) = &self.file {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl EpochFileStore {
    /// A store keeping `limit_bytes` of records in memory.
    pub fn with_limit(limit_bytes: usize) -> Self {
        Self {
            mem: Vec::new(),
            limit: (limit_bytes / RECORD_BYTES).max(1),
            file: None,
            on_disk: 0,
        }
    }

    /// Whether records went to disk.
    pub fn spilled(&self) -> bool {
        self.on_disk > 0
    }

    fn io(path: &std::path::Path, e: std::io::Error) -> IoError {
        IoError::File {
            path: path.display().to_string(),
            source: e,
        }
    }

    /// Appends a record.
    pub fn push(&mut self, r: EpochRecord) -> Result<(), IoError> {
        if self.mem.len() < self.limit {
            self.mem.push(r);
            return Ok(());
        }
        if self.file.is_none() {
            use std::sync::atomic::{AtomicU64, Ordering};
            static NEXT: AtomicU64 = AtomicU64::new(0);
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let path =
                std::env::temp_dir().join(format!(".odoins-epochs-{}-{n}.bin", std::process::id()));
            let f = File::options()
                .read(true)
                .write(true)
                .create_new(true)
                .open(&path)
                .map_err(|e| Self::io(&path, e))?;
            self.file = Some((f, path));
        }
        let (f, path) = self.file.as_mut().expect("opened above");
        let mut buf = Vec::with_capacity(RECORD_BYTES);
        for x in r.to_f64s() {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        f.seek(SeekFrom::Start((self.on_disk * RECORD_BYTES) as u64))
            .and_then(|_| f.write_all(&buf))
            .map_err(|e| Self::io(path, e))?;
        self.on_disk += 1;
        Ok(())
    }
}

impl EpochStore for EpochFileStore {
    type Error = PipelineError;
    fn len(&self) -> usize {
        self.mem.len() + self.on_disk
    }
    fn get(&mut self, i: usize) -> Result<EpochRecord, PipelineError> {
        if i < self.mem.len() {
            return Ok(self.mem[i]);
        }
        let (f, path) =
            self.file
                .as_mut()
                .ok_or(PipelineError::Filter(FilterError::TooFewSamples {
                    needed: i + 1,
                    got: 0,
                }))?;
        let mut buf = vec![0u8; RECORD_BYTES];
        f.seek(SeekFrom::Start(
            ((i - self.mem.len()) * RECORD_BYTES) as u64,
        ))
        .and_then(|_| f.read_exact(&mut buf))
        .map_err(|e| PipelineError::Input(Self::io(path, e)))?;
        let mut v = [0.0; RECORD_F64S];
        for (k, c) in buf.chunks_exact(8).enumerate() {
            v[k] = f64::from_le_bytes(c.try_into().expect("8 bytes"));
        }
        Ok(EpochRecord::from_f64s(&v))
    }
}

/// The smoother's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothed {
    /// Smoothed state and σ at t = 0.
    pub initial: HistoryRow,
    /// Filtered state and σ at t = 0 (the EKF's start).
    pub filtered_initial: HistoryRow,
    /// Smoothed epochs at whole seconds, in time order.
    pub rows: Vec<HistoryRow>,
    /// Filtered epochs at the same times.
    pub filtered_rows: Vec<HistoryRow>,
    /// The forward pass's final estimate (the pipeline's, re-run).
    pub filtered_final: odoins_filter::Estimate,
    /// Epochs smoothed.
    pub epochs: usize,
    /// Whether the store went to disk.
    pub spilled: bool,
}

/// The smoothed block of the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothedReport {
    /// Smoothed attitude at t = 0 with 1σ (deg).
    pub initial_attitude_deg: Attitude,
    /// The filter's attitude at t = 0 (its start) with 1σ (deg).
    pub filtered_initial_attitude_deg: Attitude,
    /// Epochs smoothed (10 Hz updates).
    pub epochs: usize,
    /// Whether the epoch store went to a temporary file.
    pub store_on_disk: bool,
}

fn attitude_of(r: &HistoryRow) -> Attitude {
    // The σ of the n-frame attitude error; at the level start φ_E, φ_N are
    // pitch/roll to first order and φ_U the heading.
    Attitude {
        pitch: r.attitude.pitch_rad.to_degrees(),
        roll: r.attitude.roll_rad.to_degrees(),
        heading: r.attitude.heading_deg_0_360(),
        sigma_pitch: Some(r.sigma[0].to_degrees()),
        sigma_roll: Some(r.sigma[1].to_degrees()),
        sigma_heading: Some(r.sigma[2].to_degrees()),
    }
}

impl Smoothed {
    /// The report's block.
    pub fn report(&self) -> SmoothedReport {
        SmoothedReport {
            initial_attitude_deg: attitude_of(&self.initial),
            filtered_initial_attitude_deg: attitude_of(&self.filtered_initial),
            epochs: self.epochs,
            store_on_disk: self.spilled,
        }
    }
}

fn whole_second(t: f64) -> bool {
    (t - t.round()).abs() < 1e-6
}

/// Smooths the drive `outcome` came from ([`crate::pipeline::process`] over
/// `drive`), with the epoch store's memory limit. The forward pass is the
/// pipeline's EKF re-run: the same screened samples, the same configuration
/// and noise ([`Outcome::config`], [`Outcome::settings`]) and the aligner's own
/// start ([`Aligner::start_fine`]) from the pipeline's pre-calibration and
/// coarse alignment.
pub fn smooth_drive(
    drive: &dyn DriveSource<PipelineError>,
    outcome: &Outcome,
    memory_limit_bytes: usize,
) -> Result<Smoothed, PipelineError> {
    let dt = drive.info().interval;
    let cfg = &outcome.config;
    if cfg.azimuth_misprojection_radps > 0.0 {
        // The backward pass re-forms each prediction from the filter's own
        // process noise, without the noise the forward pass adds for the
        // arbitrary start heading (`odoins_filter::fine::azimuth_misprojection_noise`):
        // its σ would lack it.
        return Err(PipelineError::Unsupported(
            "--smooth on a run whose heading is unobservable (no --gnss, no \
             --initial-heading-deg, a gyro that cannot gyrocompass): the smoother does not \
             carry the noise of the arbitrary start heading's Earth-rate error; drop --smooth \
             or give the heading"
                .to_owned(),
        ));
    }
    let precal = &outcome.align.precal;
    let aligner = match &outcome.align.coarse {
        Some(c) => Aligner::with_coarse(dt, cfg, precal, c)?,
        None => Aligner::new(dt, cfg, precal)?,
    };
    let mut store = EpochFileStore::with_limit(memory_limit_bytes);
    let mut fine: Option<FineAligner> = None;
    let mut filtered_rows = Vec::new();
    crate::pipeline::screened_pass(drive, &outcome.settings.noise, usize::MAX, &mut |s| {
        let f = match &mut fine {
            Some(f) => f,
            None => {
                let mut f = aligner.start_fine(s.odometer())?;
                f.record_epochs();
                fine.insert(f)
            }
        };
        f.push(s)?;
        for r in f.drain_epochs() {
            if whole_second(r.state.t_s) {
                filtered_rows.push(r.state);
            }
            store.push(r)?;
        }
        let _ = f.drain_history().count();
        Ok(())
    })?;
    let filtered_final = fine
        .ok_or(FilterError::TooFewSamples { needed: 1, got: 0 })?
        .finish()
        .estimate;
    let mut rows = Vec::new();
    let first = odoins_filter::smooth::smooth(&mut store, &process_noise(&cfg.noise), &mut |r| {
        if whole_second(r.t_s) {
            rows.push(*r);
        }
        Ok(())
    })?;
    rows.reverse();
    let filtered_initial = store.get(0)?.state;
    Ok(Smoothed {
        initial: first,
        filtered_initial,
        rows,
        filtered_rows,
        filtered_final,
        epochs: store.len(),
        spilled: store.spilled(),
    })
}
