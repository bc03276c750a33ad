//! The one-call analysis: sensor data in, [`ObservabilityReport`] out, as the
//! push loop of the [`StreamingAnalyser`].

use odoins_odometer::Sample;
use odoins_strapdown::SampleInterval;

use crate::config::ObserveConfig;
use crate::detect::Segment;
use crate::error::ObserveError;
use crate::report::ObservabilityReport;
use crate::stream::StreamingAnalyser;

/// Runs the whole analysis: segment detection, metrics, verdicts and the
/// local cross-check, from sensor data and configuration only. The batch
/// form of [`StreamingAnalyser`]: every sample pushed in order, then finished.
pub fn analyse(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<ObservabilityReport, ObserveError> {
    streamed(samples, dt, cfg)?.finish()
}

/// Only the segment detection (for callers that need no verdicts).
pub fn detect_segments(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<Vec<Segment>, ObserveError> {
    streamed(samples, dt, cfg)?.finish_segments()
}

fn streamed(
    samples: &[Sample],
    dt: SampleInterval,
    cfg: &ObserveConfig,
) -> Result<StreamingAnalyser, ObserveError> {
    let mut a = StreamingAnalyser::new(dt, cfg)?;
    for s in samples {
        a.push(s);
    }
    Ok(a)
}
