//! `odoins-observe`'s analysis in the report's terms.

use std::collections::BTreeMap;

use odoins_attitude::{MountingAngles, RAD_PER_ARCMIN, Vec3};
use odoins_observe::{ObservabilityReport, ObserveConfig, SegmentKind, SensorNoise, StatePrior};
use odoins_odometer::OdometerModel;

use crate::pipeline::{Observed, Settings};
use crate::report::{Segment, Triple, Verdict};

/// The analysis configuration for a drive: the settings' noise, a nominal installation
/// of `k = 1` with zero mounting angles and lever arm (nothing is known from a drawing),
/// and the paper's Table 1 priors for the local cross-check's scaling.
pub fn observe_config(settings: &Settings) -> ObserveConfig {
    let n = settings.datasheet();
    let noise = SensorNoise::from_datasheet(
        n.gyro_arw_deg_per_sqrt_h,
        n.accel_vrw_ug_per_sqrt_hz,
        n.gyro_bias_sigma_deg_per_h,
        n.odo_speed_sigma_mps,
        n.nhc_sigma_mps,
    );
    let nominal = OdometerModel {
        k: 1.0,
        mounting: MountingAngles::ZERO,
        lever_arm_b: Vec3::zeros(),
    };
    ObserveConfig::new(
        settings.location,
        noise,
        nominal,
        StatePrior::paper_table1(),
    )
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
            (v.state.clone(), Verdict { verdict, reason })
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
