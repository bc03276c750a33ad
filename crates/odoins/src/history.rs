//! Time histories of a run (`--history FILE.csv` on `run`, `align` and `observe`):
//! one CSV row per history epoch, units in the column names, and the reader that
//! `odoins plot` uses to draw the figures of any run ([`crate::plot`]).
//!
//! # The EKF history (`run`, `align`)
//! A row at `t = 0` (the filter's start: the coarse or given attitude and the prior
//! σ) and one every `--history-every-s` (default 1 s) after it, so
//! `duration / every + 1` rows. Every estimated state with its 1σ (the attitude and
//! velocity errors are fed back at each update, so for them only their σ is a
//! state; the attitude itself, velocity and position are columns), the latest
//! measurement update at or before the row (innovation `ŷ − y` of eq. 34 per
//! component, its σ from `S`, its NIS), the running statistics of the health checks
//! (mean NIS per component, rejected fraction) and the segment type of the
//! observability pass (`TYPE1`, `TYPE2`, `TYPE3`, `none`). A simulated `run` adds
//! the errors against the truth (`err_…`), which `align` cannot have. Numbers are
//! written in Rust's shortest round-trip form, so the last row holds exactly the
//! report's estimates; a value that does not exist yet (no update before the row)
//! is an empty field.
//!
//! # The signal history (`observe`)
//! `observe` runs no filter: its rows are the means of the sensor signals over each
//! epoch `(t − every, t]` (odometer speed, angular rate, specific force), with the
//! segment type at `t`: `duration / every` rows.

use std::fmt::Write as _;

use odoins_attitude::frame::{B, N};
use odoins_attitude::units::{MPS2_PER_UG, RADPS_PER_DEG_PER_H};
use odoins_attitude::{Dcm, RAD_PER_ARCMIN};
use odoins_filter::monitor::COMPONENT_NAMES;
use odoins_filter::{HistoryRow, Sample, idx};
use odoins_sim::SimOutput;
use odoins_strapdown::Geodetic;
use odoins_strapdown::earth::{meridian_radius_m, transverse_radius_m};

use crate::report::Segment;

/// The default interval between history rows (s).
pub const DEFAULT_EVERY_S: f64 = 1.0;

/// The name of the text column holding the segment type.
pub const SEGMENT_COLUMN: &str = "segment";

/// A bad `--history-every-s` or an unreadable history file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HistoryError {
    /// The interval is not a positive whole number of samples.
    #[error(
        "--history-every-s {every_s}: must be a positive whole number of samples at {rate_hz} Hz"
    )]
    BadInterval {
        /// The interval asked for (s).
        every_s: f64,
        /// The drive's rate (Hz).
        rate_hz: f64,
    },
    /// The file could not be read.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A malformed history file.
    #[error("{path} line {line}: {message}")]
    Malformed {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// The history interval in samples: `every_s` must be a whole number (to 1e-6) of
/// sample intervals, at least one.
pub fn every_samples(every_s: f64, rate_hz: f64) -> Result<usize, HistoryError> {
    let n = (every_s * rate_hz).round();
    if !(every_s.is_finite() && n >= 1.0 && (every_s * rate_hz - n).abs() < 1e-6 && n < 1e12) {
        return Err(HistoryError::BadInterval { every_s, rate_hz });
    }
    Ok(n as usize)
}

/// A history in columns: numbers by column name, and the segment type per row.
/// Built from the filter's rows ([`HistoryTable::from_rows`]) or read back from a
/// history file ([`HistoryTable::parse`]); the figures are drawn from it either way.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HistoryTable {
    /// Numeric column names, in file order (the segment column is apart).
    pub columns: Vec<String>,
    /// Rows of numbers (NaN: empty field), one value per column.
    pub rows: Vec<Vec<f64>>,
    /// Segment type per row (empty when the file has no segment column).
    pub segment: Vec<String>,
}

/// The segment type at `t_s`: the segment containing it (a TYPE1 segment wins
/// over a constant-attitude TYPE2 one it lies in, then TYPE3), or `none`.
pub fn segment_at(segments: &[Segment], t_s: f64) -> &str {
    let mut best: Option<&str> = None;
    let rank = |k: &str| match k {
        "TYPE1" => 0,
        "TYPE3" => 1,
        "TYPE2" => 2,
        _ => 3,
    };
    for s in segments {
        if s.start_s <= t_s && t_s <= s.end_s && best.is_none_or(|b| rank(&s.kind) < rank(b)) {
            best = Some(s.kind.as_str());
        }
    }
    best.unwrap_or("none")
}

/// Local east/north/up (m) of `p` from `origin` (flat Earth about the origin:
/// for a plot of the trajectory, not for navigation).
fn local_enu_m(p: &Geodetic, origin: &Geodetic) -> [f64; 3] {
    let rm = meridian_radius_m(origin.lat_rad) + origin.height_m;
    let rn = transverse_radius_m(origin.lat_rad) + origin.height_m;
    [
        (p.lon_rad - origin.lon_rad) * rn * origin.lat_rad.cos(),
        (p.lat_rad - origin.lat_rad) * rm,
        p.height_m - origin.height_m,
    ]
}

const XYZ: [&str; 3] = ["x", "y", "z"];

/// Prefixes of the EKF history's columns that the smoother gives
/// ([`HistoryTable::with_smoothed`]): the states and their σ.
const SMOOTHED_COLUMNS: [&str; 11] = [
    "heading_deg",
    "pitch_deg",
    "roll_deg",
    "v_",
    "phi_",
    "gyro_bias_",
    "accel_bias_",
    "odometer_scale_k",
    "alpha_x_",
    "alpha_z_",
    "lever_arm_",
];
const ENU: [&str; 3] = ["e", "n", "u"];

/// Every numeric field of one EKF row, in column order: `put(name, value)`.
/// The report's unit conversions, written the same way, so that the last row
/// equals the report's estimates.
fn ekf_fields(r: &HistoryRow, origin: &Geodetic, put: &mut dyn FnMut(&str, f64)) {
    let to_deg_h = 1.0 / RADPS_PER_DEG_PER_H;
    let to_ug = 1.0 / MPS2_PER_UG;
    put("t_s", r.t_s);
    put("heading_deg", r.attitude.heading_deg_0_360());
    put("pitch_deg", r.attitude.pitch_rad.to_degrees());
    put("roll_deg", r.attitude.roll_rad.to_degrees());
    for (i, a) in ENU.iter().enumerate() {
        put(&format!("v_{a}_mps"), r.v_n_mps[i]);
    }
    put("lat_deg", r.pos.lat_rad.to_degrees());
    put("lon_deg", r.pos.lon_rad.to_degrees());
    put("height_m", r.pos.height_m);
    let enu = local_enu_m(&r.pos, origin);
    for (v, name) in enu.iter().zip(["east_m", "north_m", "up_m"]) {
        put(name, *v);
    }
    let s = &r.sigma;
    for (i, a) in ENU.iter().enumerate() {
        put(
            &format!("phi_{a}_sigma_arcmin"),
            s[idx::ATT.start + i] / RAD_PER_ARCMIN,
        );
    }
    for (i, a) in ENU.iter().enumerate() {
        put(&format!("v_{a}_sigma_mps"), s[idx::VEL.start + i]);
    }
    for (i, a) in XYZ.iter().enumerate() {
        put(
            &format!("gyro_bias_{a}_deg_per_h"),
            r.gyro_bias_b_radps[i] * to_deg_h,
        );
        put(
            &format!("gyro_bias_{a}_sigma_deg_per_h"),
            s[idx::BG.start + i] * to_deg_h,
        );
    }
    for (i, a) in XYZ.iter().enumerate() {
        put(
            &format!("accel_bias_{a}_ug"),
            r.accel_bias_b_mps2[i] * to_ug,
        );
        put(
            &format!("accel_bias_{a}_sigma_ug"),
            s[idx::BA.start + i] * to_ug,
        );
    }
    put("odometer_scale_k", r.k);
    put("odometer_scale_k_sigma", s[idx::K]);
    put("alpha_x_arcmin", r.alpha_x_rad / RAD_PER_ARCMIN);
    put("alpha_x_sigma_arcmin", s[idx::AX] / RAD_PER_ARCMIN);
    put("alpha_z_arcmin", r.alpha_z_rad / RAD_PER_ARCMIN);
    put("alpha_z_sigma_arcmin", s[idx::AZ] / RAD_PER_ARCMIN);
    for (i, a) in XYZ.iter().enumerate() {
        put(&format!("lever_arm_{a}_m"), r.lever_arm_b_m[i]);
        put(&format!("lever_arm_{a}_sigma_m"), s[idx::LEVER.start + i]);
    }
    let nan3 = [f64::NAN; 3];
    let u = r.update.as_ref();
    let get = |f: fn(&odoins_filter::fine::UpdateTrace) -> f64| u.map_or(f64::NAN, f);
    let innovation = u.map_or(nan3, |u| u.innovation_mps);
    let var = u.map_or(nan3, |u| u.innovation_var_m2ps2);
    put("update_t_s", get(|u| u.t_s));
    put("update_accepted", get(|u| f64::from(u8::from(u.accepted))));
    for (i, c) in COMPONENT_NAMES.iter().enumerate() {
        put(&format!("innovation_{c}_mps"), innovation[i]);
    }
    for (i, c) in COMPONENT_NAMES.iter().enumerate() {
        put(&format!("innovation_{c}_sigma_mps"), var[i].sqrt());
    }
    for (i, c) in COMPONENT_NAMES.iter().enumerate() {
        put(&format!("nis_{c}"), innovation[i].powi(2) / var[i]);
    }
    put("nis", get(|u| u.nis));
    put("updates", u.map_or(0.0, |u| u.updates as f64));
    put("rejected_updates", u.map_or(0.0, |u| u.rejected as f64));
    put(
        "rejected_fraction",
        u.filter(|u| u.updates > 0)
            .map_or(f64::NAN, |u| u.rejected as f64 / u.updates as f64),
    );
    put(
        "mean_nis",
        u.filter(|u| u.updates > u.rejected)
            .map_or(f64::NAN, |u| u.mean_nis),
    );
    for (i, c) in COMPONENT_NAMES.iter().enumerate() {
        put(
            &format!("mean_nis_{c}"),
            u.and_then(|u| u.mean_nis_per_component[i])
                .unwrap_or(f64::NAN),
        );
    }
}

/// The errors of one EKF row against a simulation's truth at the same epoch.
fn error_fields(r: &HistoryRow, sim: &SimOutput, put: &mut dyn FnMut(&str, f64)) {
    let k = (r.t_s * sim.rate_hz).round().max(0.0) as usize;
    let truth = &sim.truth[k.min(sim.truth.len() - 1)];
    let tp = &sim.truth_params;
    let c_est: Dcm<B, N> = r.attitude.to_dcm();
    let phi = Dcm::attitude_error_phi(&c_est, &truth.c_b_n).to_array();
    for (i, a) in ENU.iter().enumerate() {
        put(&format!("err_phi_{a}_arcmin"), phi[i] / RAD_PER_ARCMIN);
    }
    let v = truth.v_n.to_array();
    for (i, a) in ENU.iter().enumerate() {
        put(&format!("err_v_{a}_mps"), r.v_n_mps[i] - v[i]);
    }
    let to_deg_h = 1.0 / RADPS_PER_DEG_PER_H;
    let to_ug = 1.0 / MPS2_PER_UG;
    let bg = tp.gyro_bias_b_radps.to_array();
    let ba = tp.accel_bias_b_mps2.to_array();
    for (i, a) in XYZ.iter().enumerate() {
        put(
            &format!("err_gyro_bias_{a}_deg_per_h"),
            (r.gyro_bias_b_radps[i] - bg[i]) * to_deg_h,
        );
    }
    for (i, a) in XYZ.iter().enumerate() {
        put(
            &format!("err_accel_bias_{a}_ug"),
            (r.accel_bias_b_mps2[i] - ba[i]) * to_ug,
        );
    }
    put("err_odometer_scale_k", r.k - tp.odometer_k);
    put(
        "err_alpha_x_arcmin",
        (r.alpha_x_rad - tp.mounting.alpha_x_rad) / RAD_PER_ARCMIN,
    );
    put(
        "err_alpha_z_arcmin",
        (r.alpha_z_rad - tp.mounting.alpha_z_rad) / RAD_PER_ARCMIN,
    );
    let l = tp.lever_arm_b_m.to_array();
    for (i, a) in XYZ.iter().enumerate() {
        put(&format!("err_lever_arm_{a}_m"), r.lever_arm_b_m[i] - l[i]);
    }
}

impl HistoryTable {
    /// The table of the filter's rows, with the segment type of each row and, for a
    /// simulated run, the errors against `truth`.
    pub fn from_rows(rows: &[HistoryRow], segments: &[Segment], truth: Option<&SimOutput>) -> Self {
        let mut t = Self::default();
        let Some(first) = rows.first() else {
            return t;
        };
        let origin = first.pos;
        let fields = |r: &HistoryRow, put: &mut dyn FnMut(&str, f64)| {
            ekf_fields(r, &origin, put);
            if let Some(sim) = truth {
                error_fields(r, sim, put);
            }
        };
        fields(first, &mut |name, _| t.columns.push(name.to_owned()));
        for r in rows {
            let mut v = Vec::with_capacity(t.columns.len());
            fields(r, &mut |_, x| v.push(x));
            t.rows.push(v);
            t.segment.push(segment_at(segments, r.t_s).to_owned());
        }
        t
    }

    /// Adds the smoothed states and σ (`align --smooth`) as columns
    /// `smoothed_<name>` beside the filtered ones: every state column of the EKF
    /// history but position (no error state: the smoother leaves the filtered
    /// one). `smoothed` holds the smoother's rows (whole seconds); a row of the
    /// table at a time with none (an `--history-every-s` that is not a whole
    /// second) has empty fields there.
    pub fn with_smoothed(mut self, smoothed: &[HistoryRow]) -> Self {
        let Some(first) = smoothed.first() else {
            return self;
        };
        let origin = first.pos;
        let wanted = |name: &str| SMOOTHED_COLUMNS.iter().any(|c| name.starts_with(c));
        let mut names = Vec::new();
        ekf_fields(first, &origin, &mut |name, _| {
            if wanted(name) {
                names.push(format!("smoothed_{name}"));
            }
        });
        let by_time: std::collections::HashMap<u64, &HistoryRow> =
            smoothed.iter().map(|r| (r.t_s.to_bits(), r)).collect();
        let Some(ti) = self.column_index("t_s") else {
            return self;
        };
        for row in &mut self.rows {
            match by_time.get(&row[ti].to_bits()) {
                Some(r) => ekf_fields(r, &origin, &mut |name, x| {
                    if wanted(name) {
                        row.push(x);
                    }
                }),
                None => row.extend(std::iter::repeat_n(f64::NAN, names.len())),
            }
        }
        self.columns.extend(names);
        self
    }

    /// The index of a column.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// A column's values, if it is there.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.column_index(name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }

    /// The table as CSV: `t_s`, the segment type, then the other columns.
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(self.rows.len() * self.columns.len() * 12 + 256);
        let has_segment = !self.segment.is_empty();
        for (i, c) in self.columns.iter().enumerate() {
            if i > 0 {
                s.push(',');
            }
            s += c;
            if i == 0 && has_segment {
                s.push(',');
                s += SEGMENT_COLUMN;
            }
        }
        s.push('\n');
        for (j, r) in self.rows.iter().enumerate() {
            for (i, v) in r.iter().enumerate() {
                if i > 0 {
                    s.push(',');
                }
                if v.is_finite() {
                    let _ = write!(s, "{v}");
                }
                if i == 0 && has_segment {
                    s.push(',');
                    s += &self.segment[j];
                }
            }
            s.push('\n');
        }
        s
    }

    /// Reads a history file written by [`HistoryTable::to_csv`] (or any CSV with a
    /// `t_s` column and numeric fields; an empty field is NaN). `path` names the
    /// file in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, HistoryError> {
        let bad = |line: usize, message: String| HistoryError::Malformed {
            path: path.to_owned(),
            line,
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(bad(1, "empty file: no header".to_owned()));
        };
        let names: Vec<&str> = header
            .trim_start_matches('\u{feff}')
            .split(',')
            .map(str::trim)
            .collect();
        if !names.contains(&"t_s") {
            return Err(bad(1, "no `t_s` column".to_owned()));
        }
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(bad(1, format!("column `{n}` given twice")));
            }
        }
        let seg = names.iter().position(|n| *n == SEGMENT_COLUMN);
        let mut t = Self {
            columns: names
                .iter()
                .filter(|n| **n != SEGMENT_COLUMN)
                .map(|n| (*n).to_owned())
                .collect(),
            ..Self::default()
        };
        for (ln, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(bad(
                    ln + 1,
                    format!("{} fields, the header has {}", fields.len(), names.len()),
                ));
            }
            let mut row = Vec::with_capacity(t.columns.len());
            for (i, f) in fields.iter().enumerate() {
                if Some(i) == seg {
                    t.segment.push((*f).to_owned());
                } else if f.is_empty() {
                    row.push(f64::NAN);
                } else {
                    row.push(f.parse::<f64>().map_err(|_| {
                        bad(
                            ln + 1,
                            format!("field `{}`: `{f}` is not a number", names[i]),
                        )
                    })?);
                }
            }
            t.rows.push(row);
        }
        if t.rows.is_empty() {
            return Err(bad(2, "no data rows".to_owned()));
        }
        Ok(t)
    }
}

/// The `observe` history: means of the sensor signals over each epoch, pushed
/// sample by sample (memory: the rows).
#[derive(Debug, Clone)]
pub struct SignalHistory {
    dt_s: f64,
    every: usize,
    n: usize,
    samples: usize,
    odo_sum: f64,
    odo_n: usize,
    rate_sum: [f64; 3],
    force_sum: [f64; 3],
    rows: Vec<[f64; 8]>,
}

impl SignalHistory {
    /// Rows every `every` samples of interval `dt_s`.
    pub fn new(dt_s: f64, every: usize) -> Self {
        Self {
            dt_s,
            every: every.max(1),
            n: 0,
            samples: 0,
            odo_sum: 0.0,
            odo_n: 0,
            rate_sum: [0.0; 3],
            force_sum: [0.0; 3],
            rows: Vec::new(),
        }
    }

    /// The next sample.
    pub fn push(&mut self, s: &Sample) {
        let imu = s.imu();
        let w = imu.dtheta_b.to_array();
        let f = imu.dv_b.to_array();
        for i in 0..3 {
            self.rate_sum[i] += w[i];
            self.force_sum[i] += f[i];
        }
        if let Some(y) = s.odometer() {
            self.odo_sum += y;
            self.odo_n += 1;
        }
        self.n += 1;
        self.samples += 1;
        if self.n == self.every {
            let span_s = self.n as f64 * self.dt_s;
            let w_degps = self.rate_sum.map(|v| (v / span_s).to_degrees());
            let f_mps2 = self.force_sum.map(|v| v / span_s);
            let odo = if self.odo_n > 0 {
                self.odo_sum / self.odo_n as f64
            } else {
                f64::NAN
            };
            self.rows.push([
                self.samples as f64 * self.dt_s,
                odo,
                w_degps[0],
                w_degps[1],
                w_degps[2],
                f_mps2[0],
                f_mps2[1],
                f_mps2[2],
            ]);
            self.n = 0;
            self.odo_sum = 0.0;
            self.odo_n = 0;
            self.rate_sum = [0.0; 3];
            self.force_sum = [0.0; 3];
        }
    }

    /// The table, with the segment type at each row's time.
    pub fn finish(self, segments: &[Segment]) -> HistoryTable {
        let columns = [
            "t_s",
            "odometer_speed_mps",
            "gyro_x_degps",
            "gyro_y_degps",
            "gyro_z_degps",
            "accel_x_mps2",
            "accel_y_mps2",
            "accel_z_mps2",
        ];
        HistoryTable {
            columns: columns.iter().map(|c| (*c).to_owned()).collect(),
            segment: self
                .rows
                .iter()
                .map(|r| segment_at(segments, r[0]).to_owned())
                .collect(),
            rows: self.rows.iter().map(|r| r.to_vec()).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_samples_needs_a_whole_number_of_samples() {
        assert_eq!(every_samples(1.0, 100.0).expect("1 s at 100 Hz"), 100);
        assert_eq!(every_samples(0.01, 100.0).expect("one sample"), 1);
        assert!(every_samples(0.015, 100.0).is_err());
        assert!(every_samples(0.0, 100.0).is_err());
        assert!(every_samples(f64::NAN, 100.0).is_err());
        assert!(every_samples(-1.0, 100.0).is_err());
    }

    #[test]
    fn segment_at_prefers_type1_inside_type2() {
        let seg = |k: &str, a: f64, b: f64| Segment {
            kind: k.to_owned(),
            start_s: a,
            end_s: b,
        };
        let s = [seg("TYPE2", 0.0, 100.0), seg("TYPE1", 40.0, 60.0)];
        assert_eq!(segment_at(&s, 10.0), "TYPE2");
        assert_eq!(segment_at(&s, 50.0), "TYPE1");
        assert_eq!(segment_at(&s, 150.0), "none");
    }

    #[test]
    fn csv_round_trips_with_empty_fields_for_nan() {
        let t = HistoryTable {
            columns: vec!["t_s".into(), "a_m".into()],
            rows: vec![vec![0.0, f64::NAN], vec![1.0, 0.1 + 0.2]],
            segment: vec!["none".into(), "TYPE1".into()],
        };
        let csv = t.to_csv();
        assert_eq!(
            csv,
            "t_s,segment,a_m\n0,none,\n1,TYPE1,0.30000000000000004\n"
        );
        let back = HistoryTable::parse(&csv, "h.csv").expect("parses");
        assert_eq!(back.columns, t.columns);
        assert_eq!(back.segment, t.segment);
        assert!(back.rows[0][1].is_nan());
        assert_eq!(back.rows[1][1], 0.1 + 0.2);
        let err = HistoryTable::parse("t_s,a\n1,x\n", "h.csv").expect_err("text");
        assert!(err.to_string().contains("h.csv line 2"), "{err}");
        assert!(HistoryTable::parse("a\n1\n", "h.csv").is_err());
    }
}
