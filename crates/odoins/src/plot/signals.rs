//! The figures of `observe --history`: the measured signals per segment.

use super::*;

/// The figures of an `observe` history (sensor signals by segment).
pub fn signal_figures(table: &HistoryTable) -> Result<Vec<(String, Figure)>, PlotError> {
    let c = Cols(table);
    let t = c.get("t_s")?;
    let speed = c.get("odometer_speed_mps")?;
    let mut panels = vec![Panel {
        y_label: "odometer speed (m/s)".to_owned(),
        axis: Axis::Linear(None),
        series: by_segment(table, &t, &speed),
    }];
    for (what, stem, unit) in [
        ("angular rate", "gyro", "°/s"),
        ("specific force", "accel", "m/s²"),
    ] {
        let suffix = if stem == "gyro" { "degps" } else { "mps2" };
        let mut s = Vec::new();
        for (i, a) in ["x", "y", "z"].iter().enumerate() {
            s.push(Series::line(
                a,
                colors::AXES[i],
                pts(&t, &c.get(&format!("{stem}_{a}_{suffix}"))?),
            ));
        }
        panels.push(Panel {
            y_label: format!("{what} ({unit})"),
            axis: Axis::Linear(None),
            series: s,
        });
    }
    Ok(vec![(
        "signals".to_owned(),
        Figure {
            title: "Sensor signals (epoch means), speed coloured by segment type".to_owned(),
            x_label: "t (s)".to_owned(),
            panels,
            columns: 1,
            equal_aspect: false,
        },
    )])
}
