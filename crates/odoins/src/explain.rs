//! Plain statements of why a drive cannot give an estimate, and what would fix
//! it, from the observability analysis of that same drive.

use odoins_observe::{ObservabilityReport, SegmentKind};
use odoins_odometer::State;

/// Why `k`, `αx`, `αz` cannot be calibrated on this drive (no usable TYPE1
/// window), with the figures of the drive and the detection thresholds, and
/// the remedy the analysis gives. `duration_s` is the drive's length and
/// `min_window_s` the shortest window the pre-calibration fits.
pub fn no_calibration_window(
    analysis: &ObservabilityReport,
    duration_s: f64,
    min_window_s: f64,
) -> String {
    let time_in = |kind| -> f64 {
        analysis
            .segments_of(kind)
            .map(|s| (s.end_s - s.start_s).max(0.0))
            .sum::<f64>()
            + 0.0 // an empty sum is −0.0
    };
    let (t1, t2, t3) = (
        time_in(SegmentKind::Type1),
        time_in(SegmentKind::Type2),
        time_in(SegmentKind::Type3),
    );
    let th = &analysis.thresholds;
    let remedy = analysis
        .verdict(State::ScaleK)
        .and_then(|v| v.remedy.clone())
        .unwrap_or_else(|| "add an acceleration or deceleration on a straight, level road".into());
    format!(
        "the odometer scale factor k and the mounting angles αx, αz are not observable on this \
         drive: they need a TYPE1 stretch (constant attitude while the speed changes, eqs. 20–23) \
         of at least {min_window_s:.2} s, and none is usable. Of the {duration_s:.1} s, \
         {t3:.1} s read as rotating (‖ω̄_ib‖ above {rot:.2e} rad/s over {win:.2} s averages), \
         {t2:.1} s as constant attitude at constant speed, {t1:.1} s as TYPE1 (each too short \
         or refused). What would fix it: a stretch of ≥ {min_window_s:.2} s on a straight, \
         smooth, level road during which the speed changes with a jerk above {jerk:.2e} m/s³ \
         (e.g. building up an acceleration of {ramp:.1} m/s² within 2 s) while the IMU reads no \
         rotation above that threshold; on a rough road or with a vibrating mount, several such \
         stretches, since vibration reads as rotation. The analysis's remedy: {remedy}",
        rot = th.rotation_radps,
        win = th.window_s,
        jerk = th.jerk_mps3,
        ramp = 2.0 * th.jerk_mps3,
    )
}
