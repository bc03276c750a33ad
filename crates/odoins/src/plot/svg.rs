//! Drawing a [`Figure`] as SVG with plotters: ticks, axes, and series broken where
//! they cannot be drawn.

use super::*;

/// A tick label on an axis spanning `span`: fixed-point with the decimals the
/// tick spacing (about a tenth of the span) needs, exponent form for very large or
/// small magnitudes, no trailing zeros; values within 1e-9 of the span of zero are 0.
pub(super) fn tick(v: f64, span: f64) -> String {
    if v == 0.0 || (span > 0.0 && v.abs() < 1e-9 * span) {
        return "0".to_owned();
    }
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s
        }
    };
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        // 1.00e-5 → 1e-5, 2.50e3 → 2.5e3
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{e}", trim(m.to_owned()));
    }
    let step = if span > 0.0 && span.is_finite() {
        span / 10.0
    } else {
        a
    };
    let digits = (1 - step.log10().floor() as i32).clamp(0, 9) as usize;
    trim(format!("{v:.digits$}"))
}

/// The finite runs of `points` (on a log axis: positive too).
pub(super) fn runs(points: &[(f64, f64)], log: bool) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() && (!log || y > 0.0) {
            cur.push((x, y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

pub(super) fn draw_err<E: std::fmt::Debug>(figure: &str) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        figure: figure.to_owned(),
        message: format!("{e:?}"),
    }
}

/// The x range of a figure and each panel's y values (for the axis ranges).
pub(super) fn extent(points: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in points.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo <= hi).then_some((lo, hi))
}

pub(super) fn all_points(p: &Panel) -> impl Iterator<Item = &(f64, f64)> {
    p.series.iter().flat_map(|s| {
        let lower: &[(f64, f64)] = match &s.mark {
            Mark::Band(l) => l,
            _ => &[],
        };
        s.points.iter().chain(lower.iter())
    })
}

pub(super) fn draw_panel<DB, Y>(
    area: &DrawingArea<DB, Shift>,
    fig: &Figure,
    panel: &Panel,
    x: Range<f64>,
    y: Y,
    log: bool,
) -> Result<(), PlotError>
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let e = draw_err(&fig.title);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        // Room for half of the last x tick label, which is centred on the edge.
        .margin_right(28)
        .x_label_area_size(38)
        .y_label_area_size(72)
        .build_cartesian_2d(x, y)
        .map_err(&e)?;
    // A tick at zero computed as a sum of steps can come out as 1e-17.
    let span = {
        let r = chart.y_range();
        (r.end - r.start).abs()
    };
    let fmt_y = move |v: &f64| {
        if log { tick(*v, 0.0) } else { tick(*v, span) }
    };
    let x_span = {
        let r = chart.x_range();
        (r.end - r.start).abs()
    };
    let fmt_x = move |v: &f64| tick(*v, x_span);
    chart
        .configure_mesh()
        .x_desc(fig.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_label_formatter(&fmt_x)
        .y_label_formatter(&fmt_y)
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .map_err(&e)?;
    let mut labelled: Vec<&str> = Vec::new();
    for s in &panel.series {
        let color = s.color;
        let legend = !s.label.is_empty() && !labelled.contains(&s.label.as_str());
        let mut first = true;
        match &s.mark {
            Mark::Band(lower) => {
                let pairs: Vec<((f64, f64), (f64, f64))> = s
                    .points
                    .iter()
                    .copied()
                    .zip(lower.iter().copied())
                    .collect();
                let mut chunk: Vec<((f64, f64), (f64, f64))> = Vec::new();
                let ok = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!log || p.1 > 0.0);
                let mut chunks = Vec::new();
                for pr in pairs {
                    if ok(&pr.0) && ok(&pr.1) {
                        chunk.push(pr);
                    } else if !chunk.is_empty() {
                        chunks.push(std::mem::take(&mut chunk));
                    }
                }
                if !chunk.is_empty() {
                    chunks.push(chunk);
                }
                for c in chunks {
                    let mut poly: Vec<(f64, f64)> = c.iter().map(|p| p.0).collect();
                    poly.extend(c.iter().rev().map(|p| p.1));
                    let anno = chart
                        .draw_series(std::iter::once(Polygon::new(
                            poly,
                            color.mix(0.18).filled(),
                        )))
                        .map_err(&e)?;
                    if legend && first {
                        anno.label(s.label.as_str()).legend(move |(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.3).filled())
                        });
                    }
                    first = false;
                }
            }
            Mark::Line | Mark::Dashed => {
                let dashed = s.mark == Mark::Dashed;
                let style = ShapeStyle::from(&color).stroke_width(if dashed { 1 } else { 2 });
                for r in runs(&s.points, log) {
                    let anno = if dashed {
                        chart.draw_series(DashedLineSeries::new(r, 6, 4, style))
                    } else {
                        chart.draw_series(LineSeries::new(r, style))
                    }
                    .map_err(&e)?;
                    if legend && first {
                        if dashed {
                            anno.label(s.label.as_str()).legend(move |(x, y)| {
                                DashedPathElement::new(vec![(x, y), (x + 22, y)], 5, 3, style)
                            });
                        } else {
                            anno.label(s.label.as_str()).legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 22, y)], style)
                            });
                        }
                    }
                    first = false;
                }
            }
        }
        if legend && !first {
            labelled.push(s.label.as_str());
        }
    }
    if !labelled.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(&e)?;
    }
    Ok(())
}

/// Pixel size of a panel.
pub(super) const PANEL_W: u32 = 800;
pub(super) const PANEL_H: u32 = 230;

/// The figure as an SVG document.
pub fn render_svg(fig: &Figure) -> Result<String, PlotError> {
    let cols = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let (w, h) = if fig.equal_aspect {
        (800, 800)
    } else {
        let w = if cols == 1 {
            PANEL_W
        } else {
            520 * cols as u32
        };
        (w, PANEL_H * rows as u32 + 50)
    };
    let mut svg = String::new();
    {
        let e = draw_err(&fig.title);
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root.titled(&fig.title, ("sans-serif", 20)).map_err(&e)?;
        let areas = root.split_evenly((rows, cols));
        let x_all = extent(fig.panels.iter().flat_map(|p| all_points(p).map(|q| q.0)))
            .unwrap_or((0.0, 1.0));
        for (panel, area) in fig.panels.iter().zip(areas.iter()) {
            let mut x = x_all;
            let ys = extent(all_points(panel).map(|q| q.1));
            match panel.axis {
                Axis::Log => {
                    let pos = extent(all_points(panel).map(|q| q.1).filter(|v| *v > 0.0))
                        .unwrap_or((1.0, 10.0));
                    // Just below the decade, so that its tick is drawn.
                    let lo = 10f64.powf(pos.0.log10().floor()) * 0.999;
                    let mut hi = 10f64.powf(pos.1.log10().ceil());
                    if hi <= lo {
                        hi = lo * 10.0;
                    }
                    draw_panel(area, fig, panel, x.0..x.1, (lo..hi).log_scale(), true)?;
                }
                Axis::Linear(given) => {
                    let (mut y0, mut y1) = given.or(ys).unwrap_or((0.0, 1.0));
                    if fig.equal_aspect {
                        x = extent(all_points(panel).map(|q| q.0)).unwrap_or(x);
                        let (cx, cy) = (0.5 * (x.0 + x.1), 0.5 * (y0 + y1));
                        let half = 0.5 * (x.1 - x.0).max(y1 - y0) * 1.05;
                        x = (cx - half, cx + half);
                        (y0, y1) = (cy - half, cy + half);
                    } else {
                        let pad = 0.05 * (y1 - y0).max(1e-12 * y0.abs().max(1e-300));
                        (y0, y1) = (y0 - pad, y1 + pad);
                    }
                    if y1 <= y0 {
                        y1 = y0 + 1.0;
                    }
                    draw_panel(area, fig, panel, x.0..x.1, y0..y1, false)?;
                }
            }
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}
