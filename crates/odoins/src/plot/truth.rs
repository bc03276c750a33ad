//! The figures of a simulated run's estimation errors against its truth, with ±3σ.

use super::*;

/// Error against the truth with ±3σ of the filter (zoomed as a value panel).
pub(super) fn error_panel(
    c: &Cols<'_>,
    t: &[f64],
    label: &str,
    err_col: &str,
    sigma_col: &str,
) -> Result<Panel, PlotError> {
    let e = c.get(err_col)?;
    let s = c.get(sigma_col)?;
    let zero = vec![0.0; e.len()];
    let range = zoomed_range(&zero, &s, Some(&e));
    let lo: Vec<f64> = s.iter().map(|s| -3.0 * s).collect();
    let hi: Vec<f64> = s.iter().map(|s| 3.0 * s).collect();
    Ok(Panel {
        y_label: label.to_owned(),
        axis: Axis::Linear(range),
        series: vec![
            Series::band("± 3σ", colors::BOUND, pts(t, &lo), pts(t, &hi)),
            Series::line("error", colors::EST, pts(t, &e)),
        ],
    })
}

pub(super) fn error_figures(c: &Cols<'_>, t: &[f64]) -> Result<Vec<(String, Figure)>, PlotError> {
    let mut a = Vec::new();
    for x in ["e", "n", "u"] {
        a.push(error_panel(
            c,
            t,
            &format!("φ_{} (′)", x.to_uppercase()),
            &format!("err_phi_{x}_arcmin"),
            &format!("phi_{x}_sigma_arcmin"),
        )?);
    }
    a.push(error_panel(
        c,
        t,
        "k",
        "err_odometer_scale_k",
        "odometer_scale_k_sigma",
    )?);
    for x in ["x", "z"] {
        a.push(error_panel(
            c,
            t,
            &format!("α{x} (′)"),
            &format!("err_alpha_{x}_arcmin"),
            &format!("alpha_{x}_sigma_arcmin"),
        )?);
    }
    for x in ["x", "y", "z"] {
        a.push(error_panel(
            c,
            t,
            &format!("l_{x} (m)"),
            &format!("err_lever_arm_{x}_m"),
            &format!("lever_arm_{x}_sigma_m"),
        )?);
    }
    let mut b = Vec::new();
    for x in ["x", "y", "z"] {
        b.push(error_panel(
            c,
            t,
            &format!("b_g,{x} (°/h)"),
            &format!("err_gyro_bias_{x}_deg_per_h"),
            &format!("gyro_bias_{x}_sigma_deg_per_h"),
        )?);
    }
    for x in ["x", "y", "z"] {
        b.push(error_panel(
            c,
            t,
            &format!("b_a,{x} (µg)"),
            &format!("err_accel_bias_{x}_ug"),
            &format!("accel_bias_{x}_sigma_ug"),
        )?);
    }
    let fig = |title: &str, panels| Figure {
        title: title.to_owned(),
        x_label: "t (s)".to_owned(),
        panels,
        columns: 3,
        equal_aspect: false,
    };
    Ok(vec![
        (
            "errors_attitude_odometer".to_owned(),
            fig(
                "Errors against the truth, ± 3σ: attitude φ, k, mounting, lever arm",
                a,
            ),
        ),
        (
            "errors_biases".to_owned(),
            fig(
                "Errors against the truth, ± 3σ: gyro and accelerometer biases",
                b,
            ),
        ),
    ])
}
