//! The figures of an EKF run's history: states with ±3σ bands and their σ,
//! velocities, the track, innovations and NIS.

use super::*;

/// The linear range of a value panel: value ± 3σ (and truth) over the rows from
/// which 3σ stays within [`ZOOM_FACTOR`] of its final value.
pub fn zoomed_range(value: &[f64], sigma: &[f64], truth: Option<&[f64]>) -> Option<(f64, f64)> {
    let last = sigma.iter().rev().copied().find(|s| s.is_finite())?;
    let mut from = 0;
    for (i, s) in sigma.iter().enumerate().rev() {
        if s.is_finite() && *s > ZOOM_FACTOR * last {
            from = i + 1;
            break;
        }
    }
    let mut vals = Vec::new();
    for i in from..value.len() {
        vals.extend([
            value[i] + 3.0 * sigma[i],
            value[i] - 3.0 * sigma[i],
            value[i],
        ]);
        if let Some(t) = truth {
            vals.push(t[i]);
        }
    }
    extent(vals.into_iter())
}

pub(super) fn pts(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(v.iter().copied()).collect()
}

/// The two panels of one state: value with ±3σ band (zoomed, with the truth when
/// known) and σ on a log axis.
pub fn state_panels(
    name: &str,
    unit: &str,
    t: &[f64],
    value: &[f64],
    sigma: &[f64],
    truth: Option<&[f64]>,
) -> [Panel; 2] {
    let band_lo: Vec<f64> = value.iter().zip(sigma).map(|(v, s)| v - 3.0 * s).collect();
    let band_hi: Vec<f64> = value.iter().zip(sigma).map(|(v, s)| v + 3.0 * s).collect();
    let mut series = vec![
        Series::band(
            "estimate ± 3σ",
            colors::BOUND,
            pts(t, &band_lo),
            pts(t, &band_hi),
        ),
        Series::line("estimate", colors::EST, pts(t, value)),
    ];
    if let Some(tr) = truth {
        series.push(Series::dashed("truth", colors::TRUTH, pts(t, tr)));
    }
    let unit_s = if unit.is_empty() {
        String::new()
    } else {
        format!(" ({unit})")
    };
    [
        Panel {
            y_label: format!("{name}{unit_s}"),
            axis: Axis::Linear(zoomed_range(value, sigma, truth)),
            series,
        },
        Panel {
            y_label: format!("1σ {name}{unit_s}"),
            axis: Axis::Log,
            series: vec![Series::line("1σ", colors::EST, pts(t, sigma))],
        },
    ]
}

/// Column access that names what is missing.
pub(super) struct Cols<'a>(pub(super) &'a HistoryTable);

impl Cols<'_> {
    pub(super) fn get(&self, name: &str) -> Result<Vec<f64>, PlotError> {
        self.0
            .column(name)
            .ok_or_else(|| PlotError::MissingColumn(name.to_owned()))
    }
    pub(super) fn has(&self, name: &str) -> bool {
        self.0.column_index(name).is_some()
    }
}

/// A state group figure: two panels (value ± 3σ, log σ) per state.
pub(super) fn group_figure(
    c: &Cols<'_>,
    title: &str,
    states: &[(&str, &str, &str)],
) -> Result<Figure, PlotError> {
    let t = c.get("t_s")?;
    let mut panels = Vec::new();
    for (label, unit, col) in states {
        let v = c.get(col)?;
        let s = c.get(&sigma_column(col))?;
        let err = format!("err_{col}");
        let truth: Option<Vec<f64>> = c
            .has(&err)
            .then(|| c.get(&err))
            .transpose()?
            .map(|e| v.iter().zip(&e).map(|(v, e)| v - e).collect());
        panels.extend(state_panels(label, unit, &t, &v, &s, truth.as_deref()));
    }
    Ok(Figure {
        title: title.to_owned(),
        x_label: "t (s)".to_owned(),
        panels,
        columns: 2,
        equal_aspect: false,
    })
}

/// `lever_arm_x_m` → `lever_arm_x_sigma_m`; `odometer_scale_k` → `odometer_scale_k_sigma`.
pub(super) fn sigma_column(col: &str) -> String {
    for unit in ["_deg_per_h", "_ug", "_arcmin", "_m"] {
        if let Some(stem) = col.strip_suffix(unit) {
            return format!("{stem}_sigma{unit}");
        }
    }
    format!("{col}_sigma")
}

pub(super) fn segment_index(kind: &str) -> usize {
    match kind {
        "TYPE1" => 0,
        "TYPE2" => 1,
        "TYPE3" => 2,
        _ => 3,
    }
}

/// Lines of `(x, y)` coloured by the segment type of each row (a row's colour runs
/// to the next row).
pub(super) fn by_segment(table: &HistoryTable, x: &[f64], y: &[f64]) -> Vec<Series> {
    let names = ["TYPE1", "TYPE2", "TYPE3", "none"];
    let mut out = Vec::new();
    let mut i = 0;
    let n = x.len().min(y.len()).min(table.segment.len());
    while i < n {
        let k = segment_index(&table.segment[i]);
        let mut j = i;
        while j + 1 < n && segment_index(&table.segment[j + 1]) == k {
            j += 1;
        }
        let end = (j + 1).min(n - 1);
        let points: Vec<(f64, f64)> = (i..=end).map(|r| (x[r], y[r])).collect();
        out.push(Series::line(names[k], colors::SEGMENTS[k], points));
        i = j + 1;
    }
    out
}

/// The figures of an EKF history (`run`, `align`): file stem → figure. With the
/// `err_…` columns of a simulated run, the errors against the truth too.
pub fn ekf_figures(table: &HistoryTable) -> Result<Vec<(String, Figure)>, PlotError> {
    let c = Cols(table);
    let t = c.get("t_s")?;
    let mut figs = Vec::new();
    let fig = |title: &str, panels: Vec<Panel>, columns: usize| Figure {
        title: title.to_owned(),
        x_label: "t (s)".to_owned(),
        panels,
        columns,
        equal_aspect: false,
    };

    // Attitude; the heading unwrapped, so that a drive about north does not
    // jump between 0° and 360°.
    let mut panels = Vec::new();
    for (name, col) in [
        ("heading (°, unwrapped)", "heading_deg"),
        ("pitch (°)", "pitch_deg"),
        ("roll (°)", "roll_deg"),
    ] {
        let mut v = c.get(col)?;
        if col == "heading_deg" {
            unwrap_deg(&mut v);
        }
        panels.push(Panel {
            y_label: name.to_owned(),
            axis: Axis::Linear(None),
            series: vec![Series::line(
                name.split(' ').next().unwrap_or(name),
                colors::EST,
                pts(&t, &v),
            )],
        });
    }
    let mut sig = Vec::new();
    for (i, a) in ["E", "N", "U"].iter().enumerate() {
        let col = format!("phi_{}_sigma_arcmin", a.to_lowercase());
        sig.push(Series::line(
            &format!("φ_{a}"),
            colors::AXES[i],
            pts(&t, &c.get(&col)?),
        ));
    }
    panels.push(Panel {
        y_label: "1σ attitude error φ (′)".to_owned(),
        axis: Axis::Log,
        series: sig,
    });
    figs.push((
        "attitude".to_owned(),
        fig(
            "Attitude of the IMU (heading clockwise from north) and its 1σ",
            panels,
            1,
        ),
    ));

    // Velocity.
    let mut v = Vec::new();
    let mut vs = Vec::new();
    for (i, a) in ["e", "n", "u"].iter().enumerate() {
        let name = ["east", "north", "up"][i];
        v.push(Series::line(
            name,
            colors::AXES[i],
            pts(&t, &c.get(&format!("v_{a}_mps"))?),
        ));
        vs.push(Series::line(
            name,
            colors::AXES[i],
            pts(&t, &c.get(&format!("v_{a}_sigma_mps"))?),
        ));
    }
    figs.push((
        "velocity".to_owned(),
        fig(
            "Velocity (ENU) and its 1σ",
            vec![
                Panel {
                    y_label: "velocity (m/s)".to_owned(),
                    axis: Axis::Linear(None),
                    series: v,
                },
                Panel {
                    y_label: "1σ velocity (m/s)".to_owned(),
                    axis: Axis::Log,
                    series: vs,
                },
            ],
            1,
        ),
    ));

    // Trajectory with the segments.
    let (e, n) = (c.get("east_m")?, c.get("north_m")?);
    figs.push((
        "trajectory".to_owned(),
        Figure {
            title: "Trajectory (dead-reckoned by the filter), coloured by segment type".to_owned(),
            x_label: "east (m)".to_owned(),
            panels: vec![Panel {
                y_label: "north (m)".to_owned(),
                axis: Axis::Linear(None),
                series: by_segment(table, &e, &n),
            }],
            columns: 1,
            equal_aspect: true,
        },
    ));

    // State groups.
    figs.push((
        "odometer_scale_mounting".to_owned(),
        group_figure(
            &c,
            "Odometer scale factor k and mounting angles αx, αz (± 3σ; right: 1σ, log)",
            &[
                ("k", "", "odometer_scale_k"),
                ("αx", "′", "alpha_x_arcmin"),
                ("αz", "′", "alpha_z_arcmin"),
            ],
        )?,
    ));
    let xyz = |stem: &str, sym: &str, unit: &'static str| -> Vec<(String, &'static str, String)> {
        ["x", "y", "z"]
            .iter()
            .map(|a| {
                (
                    format!("{sym}_{a}"),
                    unit,
                    format!("{stem}_{a}{}", unit_suffix(unit)),
                )
            })
            .collect()
    };
    for (stem, title, group) in [
        (
            "lever_arm",
            "Lever arm l^b (± 3σ; right: 1σ, log)",
            xyz("lever_arm", "l", "m"),
        ),
        (
            "gyro_bias",
            "Gyro bias b_g (± 3σ; right: 1σ, log)",
            xyz("gyro_bias", "b_g", "°/h"),
        ),
        (
            "accel_bias",
            "Accelerometer bias b_a (± 3σ; right: 1σ, log)",
            xyz("accel_bias", "b_a", "µg"),
        ),
    ] {
        let states: Vec<(&str, &str, &str)> = group
            .iter()
            .map(|(l, u, col)| (l.as_str(), *u, col.as_str()))
            .collect();
        figs.push((stem.to_owned(), group_figure(&c, title, &states)?));
    }

    // Innovations with ±3σ of S.
    let mut panels = Vec::new();
    for comp in COMPONENT_NAMES {
        let nu = c.get(&format!("innovation_{comp}_mps"))?;
        let s = c.get(&format!("innovation_{comp}_sigma_mps"))?;
        let lo: Vec<f64> = s.iter().map(|s| -3.0 * s).collect();
        let hi: Vec<f64> = s.iter().map(|s| 3.0 * s).collect();
        panels.push(Panel {
            y_label: format!("{} (m/s)", comp.replace('_', " ")),
            axis: Axis::Linear(None),
            series: vec![
                Series::band("± 3√S", colors::BOUND, pts(&t, &lo), pts(&t, &hi)),
                Series::line("innovation ŷ − y", colors::EST, pts(&t, &nu)),
            ],
        });
    }
    figs.push((
        "innovations".to_owned(),
        fig(
            "Innovations of the update at each history epoch (eq. 34), with ± 3√S",
            panels,
            1,
        ),
    ));

    // NIS: the latest update's against χ²(3), the running means against their band,
    // the rejected fraction against the health limit.
    let nis = c.get("nis")?;
    let lo3 = chi2_quantile(3.0, 0.0005);
    let flat = |v: f64| t.iter().map(|&x| (x, v)).collect::<Vec<_>>();
    let mut panels = vec![Panel {
        y_label: "NIS of the update".to_owned(),
        axis: Axis::Log,
        series: vec![
            Series::band(
                "χ²(3) 99.9 % band",
                colors::TRUTH,
                flat(lo3),
                flat(CHI2_3_999),
            ),
            Series::line("NIS", colors::EST, pts(&t, &nis)),
        ],
    }];
    let updates = c.get("updates")?;
    let rejected = c.get("rejected_updates")?;
    let accepted: Vec<f64> = updates.iter().zip(&rejected).map(|(u, r)| u - r).collect();
    let mut mean_series = Vec::new();
    let band: Vec<(f64, f64)> = accepted
        .iter()
        .map(|&n| {
            if n >= 1.0 {
                chi2_mean_band(1.0, n as u64, 0.999)
            } else {
                (f64::NAN, f64::NAN)
            }
        })
        .collect();
    mean_series.push(Series::band(
        "99.9 % band of a mean of χ²(1)",
        colors::TRUTH,
        pts(&t, &band.iter().map(|b| b.0).collect::<Vec<_>>()),
        pts(&t, &band.iter().map(|b| b.1).collect::<Vec<_>>()),
    ));
    for (i, comp) in COMPONENT_NAMES.iter().enumerate() {
        mean_series.push(Series::line(
            &comp.replace('_', " "),
            colors::AXES[i],
            pts(&t, &c.get(&format!("mean_nis_{comp}"))?),
        ));
    }
    panels.push(Panel {
        y_label: "running mean NIS".to_owned(),
        axis: Axis::Log,
        series: mean_series,
    });
    panels.push(Panel {
        y_label: "rejected fraction".to_owned(),
        axis: Axis::Linear(None),
        series: vec![
            Series::dashed("health limit 5 %", colors::BOUND, flat(0.05)),
            Series::line(
                "rejected",
                colors::EST,
                pts(&t, &c.get("rejected_fraction")?),
            ),
        ],
    });
    figs.push((
        "nis".to_owned(),
        fig("NIS and the health checks' running values", panels, 1),
    ));

    if c.has("err_phi_e_arcmin") {
        figs.extend(error_figures(&c, &t)?);
    }
    Ok(figs)
}

/// Unwraps angles in degrees in place: each differs from the one before by at
/// most 180°; the first is put in (−180, 180].
pub(super) fn unwrap_deg(v: &mut [f64]) {
    let mut prev: Option<f64> = None;
    for x in v.iter_mut().filter(|x| x.is_finite()) {
        let mut y = *x;
        match prev {
            None => {
                if y > 180.0 {
                    y -= 360.0;
                }
            }
            Some(p) => y = p + (y - p + 180.0).rem_euclid(360.0) - 180.0,
        }
        *x = y;
        prev = Some(y);
    }
}

pub(super) fn unit_suffix(unit: &str) -> &'static str {
    match unit {
        "m" => "_m",
        "°/h" => "_deg_per_h",
        "µg" => "_ug",
        "′" => "_arcmin",
        _ => "",
    }
}
