//! Innovation monitoring: the statistics that tell whether the filter's σ can be
//! trusted, gathered while it runs, in memory that does not grow with the drive.
//!
//! For a consistent filter each component `i` of the innovation `ν` is zero-mean
//! with variance `S_ii`, so the normalised innovation `ν_i/√S_ii` has mean 0 and
//! the normalised innovation squared `ν_i²/S_ii` has mean 1 (χ²(1)). An
//! [`InnovationMonitor`] keeps, per component, the mean of both over the whole
//! drive and over consecutive windows, and counts rejected updates and the
//! longest run of them. [`chi2_mean_band`] gives the interval the mean NIS of `n`
//! independent updates lies in with a given probability.
//!
//! Successive innovations of a filter updated at 10 Hz are not independent when
//! the vehicle's own errors (road roughness, tyre deformation) are correlated in
//! time; the band is then too narrow and a check built on it says so (false
//! alarms), never the other way round.

use serde::{Deserialize, Serialize};

/// Number of measurement components monitored (NHC lateral, odometer, NHC vertical).
pub const COMPONENTS: usize = 3;
/// Names of the components, in the measurement's order.
pub const COMPONENT_NAMES: [&str; COMPONENTS] = ["nhc_lateral", "odometer", "nhc_vertical"];

/// Running sums of one component.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct Sums {
    n: u64,
    nis: f64,
    normalised: f64,
}

impl Sums {
    fn add(&mut self, normalised: f64) {
        self.n += 1;
        self.nis += normalised * normalised;
        self.normalised += normalised;
    }
    fn mean_nis(&self) -> Option<f64> {
        (self.n > 0).then(|| self.nis / self.n as f64)
    }
    fn mean_normalised(&self) -> Option<f64> {
        (self.n > 0).then(|| self.normalised / self.n as f64)
    }
}

/// The extremes over the completed windows of one component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowExtremes {
    /// Largest window mean NIS.
    pub max_mean_nis: f64,
    /// Time at the start of that window (s).
    pub max_mean_nis_at_s: f64,
    /// Smallest window mean NIS.
    pub min_mean_nis: f64,
    /// Largest |window mean of the normalised innovation| (a bias in units of σ).
    pub max_abs_mean_normalised: f64,
    /// Time at the start of that window (s).
    pub max_abs_mean_normalised_at_s: f64,
    /// Updates in each full window.
    pub updates_per_window: u64,
}

/// What the monitor saw over a whole drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonitorSummary {
    /// Updates offered to the filter.
    pub updates: u64,
    /// Updates rejected by the gate.
    pub rejected: u64,
    /// Longest run of consecutive rejected updates.
    pub longest_rejection_run: u64,
    /// Time at which that run started (s).
    pub longest_rejection_run_start_s: f64,
    /// Per component: mean NIS of the accepted updates (≈ 1 when consistent).
    pub mean_nis: [Option<f64>; COMPONENTS],
    /// Per component: mean normalised innovation of the accepted updates (≈ 0).
    pub mean_normalised: [Option<f64>; COMPONENTS],
    /// Accepted updates per component.
    pub accepted: u64,
    /// Per component: the extremes over complete windows (`None` before the
    /// first window completes).
    pub windows: [Option<WindowExtremes>; COMPONENTS],
    /// Window length (s).
    pub window_s: f64,
}

impl MonitorSummary {
    /// Fraction of the updates the gate rejected (0 when there were none).
    pub fn rejected_fraction(&self) -> f64 {
        if self.updates == 0 {
            0.0
        } else {
            self.rejected as f64 / self.updates as f64
        }
    }
}

/// Gathers innovation statistics update by update; memory is constant.
#[derive(Debug, Clone, PartialEq)]
pub struct InnovationMonitor {
    window_s: f64,
    total: [Sums; COMPONENTS],
    window: [Sums; COMPONENTS],
    window_start_s: Option<f64>,
    extremes: [Option<WindowExtremes>; COMPONENTS],
    updates: u64,
    rejected: u64,
    run: u64,
    run_start_s: f64,
    longest_run: u64,
    longest_run_start_s: f64,
}

impl InnovationMonitor {
    /// A monitor whose windows are `window_s` long (s, > 0).
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s: if window_s.is_finite() && window_s > 0.0 {
                window_s
            } else {
                60.0
            },
            total: [Sums::default(); COMPONENTS],
            window: [Sums::default(); COMPONENTS],
            window_start_s: None,
            extremes: [None; COMPONENTS],
            updates: 0,
            rejected: 0,
            run: 0,
            run_start_s: 0.0,
            longest_run: 0,
            longest_run_start_s: 0.0,
        }
    }

    /// Records one update at time `t_s`: its innovation, the diagonal of its
    /// innovation covariance `S`, and whether the filter applied it. Rejected
    /// updates count towards the rejection statistics only (their innovations
    /// are, by the gate's verdict, not of the model).
    pub fn record(
        &mut self,
        t_s: f64,
        innovation: &[f64; COMPONENTS],
        s_diag: &[f64; COMPONENTS],
        accepted: bool,
    ) {
        self.updates += 1;
        if !accepted {
            self.rejected += 1;
            if self.run == 0 {
                self.run_start_s = t_s;
            }
            self.run += 1;
            if self.run > self.longest_run {
                self.longest_run = self.run;
                self.longest_run_start_s = self.run_start_s;
            }
            return;
        }
        self.run = 0;
        let start = *self.window_start_s.get_or_insert(t_s);
        if t_s - start >= self.window_s {
            self.close_window(start);
            self.window_start_s = Some(t_s);
        }
        for i in 0..COMPONENTS {
            if s_diag[i] > 0.0 && s_diag[i].is_finite() && innovation[i].is_finite() {
                let normalised = innovation[i] / s_diag[i].sqrt();
                self.total[i].add(normalised);
                self.window[i].add(normalised);
            }
        }
    }

    fn close_window(&mut self, start_s: f64) {
        for i in 0..COMPONENTS {
            let w = self.window[i];
            let (Some(nis), Some(bias)) = (w.mean_nis(), w.mean_normalised()) else {
                continue;
            };
            let e = self.extremes[i].get_or_insert(WindowExtremes {
                max_mean_nis: nis,
                max_mean_nis_at_s: start_s,
                min_mean_nis: nis,
                max_abs_mean_normalised: bias.abs(),
                max_abs_mean_normalised_at_s: start_s,
                updates_per_window: w.n,
            });
            if nis > e.max_mean_nis {
                e.max_mean_nis = nis;
                e.max_mean_nis_at_s = start_s;
            }
            e.min_mean_nis = e.min_mean_nis.min(nis);
            if bias.abs() > e.max_abs_mean_normalised {
                e.max_abs_mean_normalised = bias.abs();
                e.max_abs_mean_normalised_at_s = start_s;
            }
            e.updates_per_window = e.updates_per_window.min(w.n);
            self.window[i] = Sums::default();
        }
    }

    /// The statistics so far (complete windows only).
    pub fn summary(&self) -> MonitorSummary {
        MonitorSummary {
            updates: self.updates,
            rejected: self.rejected,
            longest_rejection_run: self.longest_run,
            longest_rejection_run_start_s: self.longest_run_start_s,
            mean_nis: core::array::from_fn(|i| self.total[i].mean_nis()),
            mean_normalised: core::array::from_fn(|i| self.total[i].mean_normalised()),
            accepted: self.updates - self.rejected,
            windows: self.extremes,
            window_s: self.window_s,
        }
    }
}

/// The standard normal quantile `z_p` (Acklam's rational approximation,
/// relative error below 1.2e-9 over (0, 1)).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The `p` quantile of χ²(`dof`) (Wilson–Hilferty: within 2 % of the exact
/// value for `dof ≥ 3` at the 0.1 %–99.9 % levels, within 1 % for `dof ≥ 10`
/// at 2.5 %–97.5 %, and better as `dof` grows; a mean NIS over hundreds of
/// updates has `dof` in the hundreds).
pub fn chi2_quantile(dof: f64, p: f64) -> f64 {
    let z = normal_quantile(p);
    let c = 2.0 / (9.0 * dof);
    (dof * (1.0 - c + z * c.sqrt()).powi(3)).max(0.0)
}

/// The two-sided interval, with probability `coverage`, of the mean of `n`
/// independent χ²(`dof`) variables (so, for a consistent filter, of a mean NIS).
pub fn chi2_mean_band(dof: f64, n: u64, coverage: f64) -> (f64, f64) {
    let nd = n.max(1) as f64 * dof;
    let a = (1.0 - coverage) / 2.0;
    (
        chi2_quantile(nd, a) / n.max(1) as f64,
        chi2_quantile(nd, 1.0 - a) / n.max(1) as f64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tabulated_values() {
        // z_0.975 = 1.959964, z_0.995 = 2.575829 (standard tables).
        assert!((normal_quantile(0.975) - 1.959_964).abs() < 1e-6);
        assert!((normal_quantile(0.005) + 2.575_829).abs() < 1e-6);
        assert!(normal_quantile(0.5).abs() < 1e-12);
        // χ²(3) 99.9 % = 16.266; χ²(10) 2.5 % = 3.247, 97.5 % = 20.483.
        assert!((chi2_quantile(3.0, 0.999) - 16.266).abs() / 16.266 < 0.02);
        // χ²(300) 0.5 % = 240.663, 99.5 % = 366.844 (regularised-gamma inversion).
        assert!((chi2_quantile(300.0, 0.005) - 240.66).abs() / 240.66 < 1e-3);
        assert!((chi2_quantile(300.0, 0.995) - 366.844).abs() / 366.844 < 1e-3);
        assert!((chi2_quantile(10.0, 0.025) - 3.247).abs() / 3.247 < 0.01);
        assert!((chi2_quantile(10.0, 0.975) - 20.483).abs() / 20.483 < 0.01);
        let (lo, hi) = chi2_mean_band(1.0, 1000, 0.99);
        assert!(lo > 0.88 && lo < 0.9 && hi > 1.1 && hi < 1.13, "{lo} {hi}");
    }

    #[test]
    fn consistent_innovations_give_unit_nis_and_no_bias() {
        let mut m = InnovationMonitor::new(10.0);
        // A deterministic sequence with mean 0 and mean square 1: ±1 alternating.
        for k in 0..1000 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            m.record(
                k as f64 * 0.125,
                &[2.0 * s, 0.5 * s, s],
                &[4.0, 0.25, 1.0],
                true,
            );
        }
        let s = m.summary();
        for i in 0..COMPONENTS {
            assert!((s.mean_nis[i].expect("accepted updates") - 1.0).abs() < 1e-12);
            assert!(s.mean_normalised[i].expect("accepted updates").abs() < 1e-2);
            let w = s.windows[i].expect("complete windows");
            assert_eq!(w.updates_per_window, 80);
            assert!((w.max_mean_nis - 1.0).abs() < 1e-12);
        }
        assert_eq!(s.rejected, 0);
    }

    #[test]
    fn a_biased_window_and_a_rejection_run_are_found() {
        let mut m = InnovationMonitor::new(10.0);
        for k in 0..600 {
            // Binary-exact times, so the window edges fall where the test says.
            let t = k as f64 * 0.125;
            let biased = (20.0..30.0).contains(&t);
            let rejected = (40.0..42.0).contains(&t);
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            let v = if biased { 3.0 } else { s };
            m.record(t, &[s, v, s], &[1.0; 3], !rejected);
        }
        let s = m.summary();
        let w = s.windows[1].expect("complete windows");
        assert!((w.max_abs_mean_normalised - 3.0).abs() < 1e-9);
        assert!((w.max_abs_mean_normalised_at_s - 20.0).abs() < 1e-9);
        assert!((w.max_mean_nis - 9.0).abs() < 1e-9);
        assert_eq!(s.longest_rejection_run, 16);
        assert!((s.longest_rejection_run_start_s - 40.0).abs() < 1e-9);
        assert!((s.rejected_fraction() - 16.0 / 600.0).abs() < 1e-12);
    }
}
