//! Monte Carlo summaries: RMS error and mean NEES per estimated state over seeded runs.
//!
//! For a scalar state, NEES = (error/σ)²; over N independent runs of a consistent filter
//! the mean NEES is χ²(N)/N distributed, so its two-sided 95 % interval is
//! `[χ²_{0.025}(N)/N, χ²_{0.975}(N)/N]` (Wilson–Hilferty approximation, good to
//! < 1 % for N ≥ 10).
//!
//! **What the runs vary.** Every run uses the scenario's own sensor errors
//! (biases, k, mounting, lever arm) and a new noise seed, so these NEES are
//! *conditional on that fixed truth*. For states the drive determines well the
//! prior's influence is gone and the interval applies; for weakly observable
//! states (z-gyro drift, horizontal accelerometer bias) the error keeps a
//! fixed share of (truth − prior mean), so their NEES reads low or high for
//! this truth rather than testing consistency. The workspace test
//! `filter::monte_carlo_rms_meets_targets_and_nees_is_consistent` draws the
//! truth from the priors as well and is the consistency check proper.

use serde::{Deserialize, Serialize};

use crate::report::{Estimates, Report};

/// One state's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateStats {
    /// State name with unit.
    pub state: String,
    /// RMS of estimate − truth.
    pub rms_error: f64,
    /// RMS of the filter's 1σ.
    pub rms_sigma: f64,
    /// Mean of (error/σ)².
    pub mean_nees: f64,
    /// Whether the mean NEES is inside the 95 % interval.
    pub consistent_95: bool,
}

/// The Monte Carlo summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Runs.
    pub runs: usize,
    /// Wall time (s).
    pub wall_s: f64,
    /// 95 % interval of a consistent filter's mean NEES.
    pub nees_interval_95: [f64; 2],
    /// Per state.
    pub states: Vec<StateStats>,
}

type Pick = fn(&Estimates) -> Option<f64>;

fn picks() -> Vec<(&'static str, Pick, Pick)> {
    vec![
        (
            "k",
            |e| Some(e.odometer_scale_k),
            |e| e.sigma_odometer_scale_k,
        ),
        (
            "alpha_x (′)",
            |e| Some(e.mounting_arcmin.alpha_x),
            |e| e.mounting_arcmin.sigma_alpha_x,
        ),
        (
            "alpha_z (′)",
            |e| Some(e.mounting_arcmin.alpha_z),
            |e| e.mounting_arcmin.sigma_alpha_z,
        ),
        (
            "lever_x (m)",
            |e| Some(e.lever_arm_m.x),
            |e| e.lever_arm_m.sigma_x,
        ),
        (
            "lever_y (m)",
            |e| Some(e.lever_arm_m.y),
            |e| e.lever_arm_m.sigma_y,
        ),
        (
            "lever_z (m)",
            |e| Some(e.lever_arm_m.z),
            |e| e.lever_arm_m.sigma_z,
        ),
        (
            "gyro_bias_x (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.x),
            |e| e.gyro_bias_deg_per_h.sigma_x,
        ),
        (
            "gyro_bias_y (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.y),
            |e| e.gyro_bias_deg_per_h.sigma_y,
        ),
        (
            "gyro_bias_z (°/h)",
            |e| Some(e.gyro_bias_deg_per_h.z),
            |e| e.gyro_bias_deg_per_h.sigma_z,
        ),
        (
            "accel_bias_x (µg)",
            |e| Some(e.accel_bias_ug.x),
            |e| e.accel_bias_ug.sigma_x,
        ),
        (
            "accel_bias_y (µg)",
            |e| Some(e.accel_bias_ug.y),
            |e| e.accel_bias_ug.sigma_y,
        ),
        (
            "accel_bias_z (µg)",
            |e| Some(e.accel_bias_ug.z),
            |e| e.accel_bias_ug.sigma_z,
        ),
        (
            "pitch (′)",
            |e| Some(e.attitude_deg.pitch * 60.0),
            |e| e.attitude_deg.sigma_pitch.map(|s| s * 60.0),
        ),
        (
            "roll (′)",
            |e| Some(e.attitude_deg.roll * 60.0),
            |e| e.attitude_deg.sigma_roll.map(|s| s * 60.0),
        ),
        (
            "heading (′)",
            |e| Some(e.attitude_deg.heading * 60.0),
            |e| e.attitude_deg.sigma_heading.map(|s| s * 60.0),
        ),
    ]
}

/// Quantile of χ²(n)/n by Wilson–Hilferty, for the standard-normal quantile `z`.
fn chi2_mean_quantile(n: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * n);
    (1.0 - a + z * a.sqrt()).powi(3)
}

/// Summarises `run` reports (each must carry `errors`).
pub fn summarise(reports: &[Report], wall_s: f64) -> Summary {
    let n = reports.len().max(1) as f64;
    let lo = chi2_mean_quantile(n, -1.959_964);
    let hi = chi2_mean_quantile(n, 1.959_964);
    let states = picks()
        .into_iter()
        .map(|(name, value, sigma)| {
            let (mut se, mut ss, mut nees) = (0.0, 0.0, 0.0);
            for r in reports {
                let e = r.errors.as_ref().and_then(value).unwrap_or(f64::NAN);
                let s = sigma(&r.estimates).unwrap_or(f64::NAN);
                se += e * e;
                ss += s * s;
                nees += (e / s).powi(2);
            }
            let mean_nees = nees / n;
            StateStats {
                state: name.to_owned(),
                rms_error: (se / n).sqrt(),
                rms_sigma: (ss / n).sqrt(),
                mean_nees,
                consistent_95: mean_nees >= lo && mean_nees <= hi,
            }
        })
        .collect();
    Summary {
        runs: reports.len(),
        wall_s,
        nees_interval_95: [lo, hi],
        states,
    }
}

/// The summary as a table ([`crate::table::montecarlo`]).
pub fn render(s: &Summary) -> String {
    crate::table::montecarlo(s)
}

#[cfg(test)]
mod tests {
    use super::chi2_mean_quantile;

    #[test]
    fn wilson_hilferty_matches_tabulated_chi_square() {
        // χ²_{0.975}(100) = 129.561, χ²_{0.025}(100) = 74.222 (standard tables).
        assert!((chi2_mean_quantile(100.0, 1.959_964) * 100.0 - 129.561).abs() < 0.1);
        assert!((chi2_mean_quantile(100.0, -1.959_964) * 100.0 - 74.222).abs() < 0.1);
    }
}
