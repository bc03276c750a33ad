//! The metric part of the stream: remark 3's stacked rows, folded into 3×3
//! triangular factors as the samples and segments go by, with the noise that
//! sets each group's floor.

use nalgebra::Matrix3;
use odoins_attitude::skew;
use odoins_strapdown::earth::WGS84_OMEGA_IE_RADPS;

use crate::config::ObserveConfig;
use crate::detect::{Segment, SegmentKind};
use crate::error::ObserveError;
use crate::metrics::{GroupMetric, StateGroup};
use crate::signals::Window;
use crate::stream::classifier::Steady;
use crate::stream::smoother::Record;
use crate::tri::TriFactor;

/// The five stacks and their noise.
#[derive(Debug, Clone, Default)]
pub(crate) struct MetricStacks {
    rows_sm: TriFactor<3>,
    rows_la: TriFactor<3>,
    rows_att: TriFactor<3>,
    rows_ba: TriFactor<3>,
    rows_bg: TriFactor<3>,
    n_att: usize,
    n_ba: usize,
    t1: f64,
    t3: f64,
    var_att: f64,
    var_ba: f64,
    var_bg: f64,
}

impl MetricStacks {
    /// The per-sample rows: `ḟ^b` in TYPE1 (eqs. 22–23), `[ω̇×]` in TYPE3 (eq. 30).
    pub fn sample(&mut self, r: &Record, in_t1: bool, in_t3: bool, sqrt_dt: f64) {
        if in_t1 {
            let j = r.f_dot * sqrt_dt;
            self.rows_sm.fold_row([j.x, j.y, j.z]);
        }
        if in_t3 {
            let s = skew(&r.omega_dot) * sqrt_dt;
            for i in 0..3 {
                self.rows_la.fold_row([s[(i, 0)], s[(i, 1)], s[(i, 2)]]);
            }
        }
    }

    /// A closed segment: its duration, and for a constant-attitude one the rows
    /// of eqs. (29), (25), (10).
    pub fn segment(&mut self, s: &Segment, steady: Option<&Steady>, cfg: &ObserveConfig, g: f64) {
        match s.kind {
            SegmentKind::Type1 => self.t1 += s.duration_s(),
            SegmentKind::Type3 => self.t3 += s.duration_s(),
            SegmentKind::Type2 => {}
        }
        if let Some(st) = steady {
            self.steady_rows(s, st, cfg, g);
        }
    }

    /// The per-segment rows of eqs. (29), (25), (10) and their noise.
    fn steady_rows(&mut self, s: &Segment, st: &Steady, cfg: &ObserveConfig, g: f64) {
        let n = &cfg.noise;
        let (alpha, c, v) = (st.alpha, &st.mean_c_b_b0, st.max_abs_y);
        let w = s.duration_s().sqrt();
        let t_mid = 0.5 * (s.start_s + s.end_s);
        if let Some(u) = alpha.try_normalize(1e-9) {
            let r = c * u * w;
            self.rows_att.fold_row([r.x, r.y, r.z]);
            self.n_att += 1;
            let p = (Matrix3::identity() - u * u.transpose()) * w;
            for i in 0..3 {
                self.rows_bg.fold_row([p[(i, 0)], p[(i, 1)], p[(i, 2)]]);
            }
        }
        let r = alpha * w;
        self.rows_ba.fold_row([r.x, r.y, r.z]);
        self.n_ba += 1;
        // Forces the simplified model (eqs. 10–11) neglects: Coriolis and
        // transport, ≤ 2.1·ω_ie·|v| for land speeds (1e-3 m/s² at 10 m/s, the
        // size of a 100 µg bias, so it must count as noise here).
        let unmodelled = 2.1 * WGS84_OMEGA_IE_RADPS * v * cfg.nominal.k.abs();
        self.var_att += (n.accel_vrw_mps_per_sqrt_s / g).powi(2)
            + s.duration_s()
                * ((n.gyro_bias_sigma_radps * t_mid).powi(2) + (unmodelled / g).powi(2));
        self.var_ba += n.accel_vrw_mps_per_sqrt_s.powi(2) + s.duration_s() * unmodelled.powi(2);
        self.var_bg +=
            (n.accel_vrw_mps_per_sqrt_s / g).powi(2) + s.duration_s() * (unmodelled / g).powi(2);
    }

    /// The metrics of the five groups.
    pub fn metrics(
        &self,
        segments: &[Segment],
        cfg: &ObserveConfig,
        win: &Window,
    ) -> Result<Vec<GroupMetric>, ObserveError> {
        let n = &cfg.noise;
        let ns = cfg.n_sigma;
        let count = |k: SegmentKind| segments.iter().filter(|s| s.kind == k).count();
        let rows = |t: &TriFactor<3>| -> Vec<[f64; 3]> {
            if t.rows() == 0 {
                Vec::new()
            } else {
                t.clone().rows_of_r().to_vec()
            }
        };
        let floor = ns * win.sigma_rate(n.accel_vrw_mps_per_sqrt_s) * self.t1.sqrt();
        let sm = GroupMetric::from_rows(
            StateGroup::ScaleAndMounting,
            "(22)-(23)",
            count(SegmentKind::Type1),
            &rows(&self.rows_sm),
            floor,
            ns,
        )?;
        let ia = GroupMetric::from_rows(
            StateGroup::InitialAttitude,
            "(29)",
            self.n_att,
            &rows(&self.rows_att),
            ns * self.var_att.sqrt(),
            ns,
        )?;
        let ab = GroupMetric::from_rows(
            StateGroup::AccelBias,
            "(25)",
            self.n_ba,
            &rows(&self.rows_ba),
            ns * self.var_ba.sqrt(),
            ns,
        )?;
        let gb = GroupMetric::from_rows(
            StateGroup::GyroBias,
            "(10)",
            self.n_ba,
            &rows(&self.rows_bg),
            ns * self.var_bg.sqrt(),
            ns,
        )?;
        // l^b: floor n·σ(ω̇)·√(2·T3) (two rows of each skew block see each component).
        let floor = ns * win.sigma_rate(n.gyro_arw_rad_per_sqrt_s) * (2.0 * self.t3).sqrt();
        let la = GroupMetric::from_rows(
            StateGroup::LeverArm,
            "(30)",
            count(SegmentKind::Type3),
            &rows(&self.rows_la),
            floor,
            ns,
        )?;
        Ok(vec![sm, ia, la, ab, gb])
    }
}
