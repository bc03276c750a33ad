//! `odoins-observe`'s analysis in the report's terms.

use std::collections::BTreeMap;

use odoins_attitude::{MountingAngles, RAD_PER_ARCMIN, Vec3};
use odoins_observe::{ObservabilityReport, ObserveConfig, SegmentKind, StatePrior};
use odoins_odometer::{OdometerModel, SensorNoise};
use odoins_strapdown::Geodetic;

use crate::report::{Segment, Triple, Verdict};

/// The observability analysis in report form, plus the TYPE1 windows for the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The analysis as `odoins-observe` returns it.
    pub analysis: ObservabilityReport,
    /// Segments (s from the start of the drive).
    pub segments: Vec<Segment>,
    /// Verdict per state, keyed by the state's name (`odoins_odometer::State::name`).
    pub observability: BTreeMap<String, Verdict>,
    /// The `[k αz αx]` triples no drive distinguishes (around the nominal installation).
    pub indistinguishable_set: Vec<Triple>,
    /// TYPE1 windows `[start, end)` in sample indices.
    pub type1_windows: Vec<(usize, usize)>,
}

/// The analysis configuration for a drive at `location` with sensors `noise`: a
/// nominal installation of `k = 1` with zero mounting angles and lever arm (nothing
/// is known from a drawing), and the paper's Table 1 priors for the local
/// cross-check's scaling.
pub fn observe_config(location: Geodetic, noise: &SensorNoise) -> ObserveConfig {
    let nominal = OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::zeros(),
    };
    ObserveConfig::new(location, *noise, nominal, StatePrior::paper_table1())
}

/// The analysis in the report's terms, with the TYPE1 windows for the pre-calibration.
pub fn map(analysis: ObservabilityReport) -> Observed {
    let segments = analysis
        .segments
        .iter()
        .map(|s| Segment {
            kind: match s.kind {
                SegmentKind::Type1 => "TYPE1",
                SegmentKind::Type2 => "TYPE2",
                SegmentKind::Type3 => "TYPE3",
            }
            .to_owned(),
            start_s: s.start_s,
            end_s: s.end_s,
        })
        .collect();
    let type1_windows = analysis
        .segments_of(SegmentKind::Type1)
        .map(|s| (s.first_sample, s.end_sample))
        .collect();
    let observability: BTreeMap<String, Verdict> = analysis
        .verdicts
        .iter()
        .map(|v| {
            let verdict = serde_json::to_value(v.observability)
                .ok()
                .and_then(|j| j.as_str().map(str::to_owned))
                .unwrap_or_else(|| format!("{:?}", v.observability));
            let reason = match &v.remedy {
                Some(r) => format!("{} (remedy: {r})", v.reason),
                None => v.reason.clone(),
            };
            (
                v.state.name().to_owned(),
                Verdict {
                    verdict,
                    reason,
                    remedy: None,
                },
            )
        })
        .collect();
    let indistinguishable_set = analysis
        .indistinguishable_set
        .iter()
        .map(|t| Triple {
            k: t.k,
            alpha_z_arcmin: t.alpha_z_rad / RAD_PER_ARCMIN,
            alpha_x_arcmin: t.alpha_x_rad / RAD_PER_ARCMIN,
        })
        .collect();
    Observed {
        analysis,
        segments,
        observability,
        indistinguishable_set,
        type1_windows,
    }
}
