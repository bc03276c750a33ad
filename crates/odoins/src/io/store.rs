//! The sample store the estimators read: fixed-size records of `f64`, in memory up
//! to [`MEMORY_LIMIT_BYTES`] per store and in an anonymous temporary file beyond, so a
//! drive of any length costs the same memory; and the [`DriveSource`] view of it.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::sync::Mutex;

use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_odometer::{Bridge, Sample};
use odoins_strapdown::{ImuIncrement, SampleInterval};

use super::{Drive, InputEvent, IoError};

/// Records a store keeps in memory before it moves them to a temporary file (bytes).
/// A 600 s drive at 100 Hz (60 000 records of 56–64 bytes) stays in memory, where a
/// pass costs a copy instead of a read from the file; a longer one spills, so the
/// three stores of a read hold at most 12 MiB whatever the drive's length.
pub const MEMORY_LIMIT_BYTES: usize = 4 << 20;

/// A sequence of `[f64; N]` records, appended once and then read in passes.
#[derive(Debug)]
pub struct RecordStore<const N: usize> {
    mem: Vec<[f64; N]>,
    file: Option<Mutex<Spill>>,
    len: usize,
    limit: usize,
}

#[derive(Debug)]
struct Spill {
    writer: Option<BufWriter<File>>,
    file: File,
    path: std::path::PathBuf,
    removed: bool,
}

impl Drop for Spill {
    fn drop(&mut self) {
        if !self.removed {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

fn temp_file() -> Result<Spill, IoError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir();
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let path = dir.join(format!(".odoins-samples-{}-{n}.bin", std::process::id()));
    let file = File::options()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)
        .map_err(|e| IoError::file(&path.display().to_string(), e))?;
    // Unlinked at once where the OS allows it (Unix): nothing is left even on a crash.
    let removed = std::fs::remove_file(&path).is_ok();
    let writer = file
        .try_clone()
        .map_err(|e| IoError::file(&path.display().to_string(), e))?;
    Ok(Spill {
        writer: Some(BufWriter::with_capacity(64 * 1024, writer)),
        file,
        path,
        removed,
    })
}

impl<const N: usize> Default for RecordStore<N> {
    fn default() -> Self {
        Self::with_limit(MEMORY_LIMIT_BYTES)
    }
}

impl<const N: usize> RecordStore<N> {
    /// A store that keeps up to `limit_bytes` in memory.
    pub fn with_limit(limit_bytes: usize) -> Self {
        Self {
            mem: Vec::new(),
            file: None,
            len: 0,
            limit: (limit_bytes / (8 * N)).max(1),
        }
    }

    /// Records stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether none are.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the records went to a temporary file.
    pub fn spilled(&self) -> bool {
        self.file.is_some()
    }

    fn io_err(path: &std::path::Path, e: std::io::Error) -> IoError {
        IoError::file(&path.display().to_string(), e)
    }

    /// Appends a record.
    pub fn push(&mut self, r: [f64; N]) -> Result<(), IoError> {
        self.len += 1;
        if self.file.is_none() {
            if self.mem.len() < self.limit {
                if self.mem.capacity() == 0 {
                    // The whole in-memory share at once: no copies as it grows, and
                    // pages never written are not resident.
                    self.mem.reserve_exact(self.limit);
                }
                self.mem.push(r);
                return Ok(());
            }
            let spill = temp_file()?;
            self.file = Some(Mutex::new(spill));
            let mem = std::mem::take(&mut self.mem);
            self.len -= 1 + mem.len();
            for m in mem {
                self.push(m)?;
            }
            return self.push(r);
        }
        let spill = self.file.as_mut().map(|m| {
            m.get_mut()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
        });
        let Some(s) = spill else { return Ok(()) };
        let path = &s.path;
        let w = s.writer.as_mut().ok_or_else(|| {
            Self::io_err(path, std::io::Error::other("store appended after reading"))
        })?;
        let bytes = r.map(f64::to_le_bytes);
        w.write_all(bytes.as_flattened())
            .map_err(|e| Self::io_err(path, e))
    }

    /// A reader of the records from the first (one at a time per store).
    pub fn reader(&self) -> Result<Reader<'_, N>, IoError> {
        let Some(m) = &self.file else {
            return Ok(Reader {
                mem: self.mem.iter(),
                file: None,
                left: 0,
            });
        };
        let mut s = m.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let path = s.path.clone();
        if let Some(mut w) = s.writer.take() {
            w.flush().map_err(|e| Self::io_err(&path, e))?;
        }
        let mut f = s.file.try_clone().map_err(|e| Self::io_err(&path, e))?;
        f.seek(SeekFrom::Start(0))
            .map_err(|e| Self::io_err(&path, e))?;
        Ok(Reader {
            mem: [].iter(),
            file: Some((s, BufReader::with_capacity(64 * 1024, f), path)),
            left: self.len,
        })
    }

    /// Calls `f` with each of the first `take` records in order.
    pub fn for_each<E: From<IoError>>(
        &self,
        take: usize,
        mut f: impl FnMut(&[f64; N]) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut r = self.reader()?;
        for _ in 0..take {
            match r.next_record()? {
                Some(rec) => f(&rec)?,
                None => break,
            }
        }
        Ok(())
    }
}

/// Reads a [`RecordStore`] in order; holds the store's file while it lives.
pub struct Reader<'a, const N: usize> {
    mem: std::slice::Iter<'a, [f64; N]>,
    file: Option<(
        std::sync::MutexGuard<'a, Spill>,
        BufReader<File>,
        std::path::PathBuf,
    )>,
    left: usize,
}

impl<const N: usize> Reader<'_, N> {
    /// The next record, `None` after the last.
    #[inline]
    pub fn next_record(&mut self) -> Result<Option<[f64; N]>, IoError> {
        let Some((_guard, r, path)) = &mut self.file else {
            return Ok(self.mem.next().copied());
        };
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        let mut bytes = [[0u8; 8]; N];
        r.read_exact(bytes.as_flattened_mut())
            .map_err(|e| IoError::file(&path.display().to_string(), e))?;
        Ok(Some(bytes.map(f64::from_le_bytes)))
    }
}

/// What the pipeline needs to know of a drive besides its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveInfo {
    /// IMU rate (Hz).
    pub rate_hz: f64,
    /// The sample interval.
    pub interval: SampleInterval,
    /// Number of samples.
    pub samples: usize,
    /// Whether the IMU was resampled onto the grid.
    pub imu_resampled: bool,
    /// Whether the odometer was resampled onto the grid.
    pub odo_resampled: bool,
    /// How the speeds' noise was made from the readings
    /// ([`odoins_filter::SpeedNoise`]).
    pub odo_speed_noise: odoins_filter::SpeedNoise,
}

/// A drive the estimators read in passes, each in order from the first sample: held
/// in memory ([`Drive`]) or read from its sample store ([`StreamedDrive`]). `E` is
/// the caller's error type (the pipeline's), which a reading error converts into,
/// so that the reader need not know the layer above it.
pub trait DriveSource<E> {
    /// Rate, length and provenance.
    fn info(&self) -> DriveInfo;
    /// Calls `f` with each of the first `take` samples (all: `usize::MAX`), stopping
    /// at the first error.
    fn pass(&self, take: usize, f: &mut dyn FnMut(&Sample) -> Result<(), E>) -> Result<(), E>;
}

fn sample(imu: ImuIncrement, speed: f64, index: usize) -> Result<Sample, IoError> {
    Sample::new(imu, speed).map_err(|_| IoError::NonFiniteSample { index })
}

impl<E: From<IoError>> DriveSource<E> for Drive {
    fn info(&self) -> DriveInfo {
        DriveInfo {
            rate_hz: self.rate_hz,
            interval: self.interval(),
            samples: self.imu.len(),
            imu_resampled: self.imu_resampled,
            odo_resampled: self.odo_resampled,
            odo_speed_noise: self.odo_speed_noise,
        }
    }

    fn pass(&self, take: usize, f: &mut dyn FnMut(&Sample) -> Result<(), E>) -> Result<(), E> {
        for (i, (inc, &y)) in self.imu.iter().zip(&self.odo_speed_mps).enumerate() {
            if i >= take {
                break;
            }
            f(&sample(*inc, y, i)?)?;
        }
        Ok(())
    }
}

/// A recorded drive, read once from its files ([`super::read_drive`]) into a sample
/// store: memory independent of its length.
#[derive(Debug)]
pub struct StreamedDrive {
    /// Rate, length and provenance.
    pub info: DriveInfo,
    /// Start of the first interval (s, the files' time base).
    pub t0_s: f64,
    /// Gaps bridged while reading.
    pub events: Vec<InputEvent>,
    /// Per sample: Δθ (3, rad), Δv (3, m/s), odometer mean speed (m/s), and how
    /// the increment was made ([`bridge_code`]).
    pub(super) store: RecordStore<8>,
}

impl StreamedDrive {
    /// All the samples in memory (for tests and small drives). A [`Drive`] has no
    /// place for [`Bridge`] marks: a bridged gap's samples read from it are
    /// measured ones (use the streamed drive, [`DriveSource`], to keep them).
    pub fn to_drive(&self) -> Result<Drive, IoError> {
        let mut d = Drive {
            rate_hz: self.info.rate_hz,
            t0_s: self.t0_s,
            imu: Vec::with_capacity(self.info.samples),
            odo_speed_mps: Vec::with_capacity(self.info.samples),
            imu_resampled: self.info.imu_resampled,
            odo_resampled: self.info.odo_resampled,
            odo_speed_noise: self.info.odo_speed_noise,
        };
        self.store.for_each(usize::MAX, |r| {
            d.imu.push(increment(r));
            d.odo_speed_mps.push(r[6]);
            Ok::<(), IoError>(())
        })?;
        Ok(d)
    }

    /// Whether the samples went to a temporary file.
    pub fn spilled(&self) -> bool {
        self.store.spilled()
    }
}

/// The store's number for how a sample's increment was made (exact in `f64`).
pub(super) fn bridge_code(b: Bridge) -> f64 {
    match b {
        Bridge::Measured => 0.0,
        Bridge::Spread => 1.0,
        Bridge::Interpolated => 2.0,
    }
}

fn bridge_of(code: f64) -> Bridge {
    if code == 1.0 {
        Bridge::Spread
    } else if code == 2.0 {
        Bridge::Interpolated
    } else {
        Bridge::Measured
    }
}

pub(super) fn increment(r: &[f64; 8]) -> ImuIncrement {
    ImuIncrement {
        dtheta_b: Vec3::<B>::new(r[0], r[1], r[2]),
        dv_b: Vec3::<B>::new(r[3], r[4], r[5]),
    }
}

impl<E: From<IoError>> DriveSource<E> for StreamedDrive {
    fn info(&self) -> DriveInfo {
        self.info
    }

    fn pass(&self, take: usize, f: &mut dyn FnMut(&Sample) -> Result<(), E>) -> Result<(), E> {
        let mut i = 0usize;
        self.store.for_each(take, |r| {
            let s = sample(increment(r), r[6], i)?.bridged(bridge_of(r[7]));
            i += 1;
            f(&s)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spilled_store_reads_back_what_was_pushed_in_every_pass() {
        let mut s = RecordStore::<3>::with_limit(100);
        for k in 0..1000 {
            let x = f64::from(k);
            s.push([x, -x, x * 0.5]).expect("push");
        }
        assert!(s.spilled() && s.len() == 1000);
        for _ in 0..2 {
            let mut k = 0.0;
            s.for_each(usize::MAX, |r| {
                assert_eq!(*r, [k, -k, k * 0.5]);
                k += 1.0;
                Ok::<(), IoError>(())
            })
            .expect("read");
            assert_eq!(k, 1000.0);
        }
        let mut n = 0;
        s.for_each(10, |_| {
            n += 1;
            Ok::<(), IoError>(())
        })
        .expect("read");
        assert_eq!(n, 10);
    }
}
