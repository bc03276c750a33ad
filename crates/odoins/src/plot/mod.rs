//! SVG figures of a run (`--plots DIR` on `run` and `align`, `odoins plot
//! HISTORY.csv --out DIR`), drawn from its time history ([`HistoryTable`]), and the
//! small figure model the paper's reference figures (`cargo xtask figures`) are
//! drawn with too.
//!
//! A [`Figure`] is a grid of [`Panel`]s sharing a title; a panel has a linear or
//! logarithmic y axis and series drawn as lines, dashed lines or ±3σ bands. The
//! σ of a state falls by orders of magnitude over a drive, so every state is shown
//! twice: its value with the ±3σ band on a linear axis zoomed to where 3σ is within
//! [`ZOOM_FACTOR`] of its final value (earlier, wider parts are clipped), and its σ
//! on a log axis over the whole drive.
//!
//! Every figure is written as SVG, and as PNG rasterised from that same SVG by
//! resvg (pure Rust), so the two never differ in content. plotters itself draws
//! bitmap text only through font-kit (the system's FreeType and Fontconfig) or
//! `ab_glyph` (which would also replace the SVG backend's text measurement and
//! change every SVG); resvg instead needs only a TrueType font file at run time.
//! It looks for one among the system's fonts (and in `ODOINS_FONT_DIR` if set);
//! with none, the PNGs are skipped and [`Written::png_skipped`] says why, rather
//! than written without their labels.

use std::ops::Range;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use odoins_filter::CHI2_3_999;
use odoins_filter::monitor::{COMPONENT_NAMES, chi2_mean_band, chi2_quantile};

use crate::history::HistoryTable;

/// A state's value panel is zoomed to where its 3σ is within this factor of the
/// final 3σ.
pub const ZOOM_FACTOR: f64 = 10.0;

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// plotters failed (the message is its own).
    #[error("drawing {figure}: {message}")]
    Draw {
        /// The figure.
        figure: String,
        /// What plotters said.
        message: String,
    },
    /// The history lacks a column a figure needs.
    #[error("the history has no column `{0}` (is it an `odoins … --history` file?)")]
    MissingColumn(String),
    /// A figure file could not be written.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
}

/// How a series is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Mark {
    /// A solid line, 2 px.
    Line,
    /// A dashed line, 1.5 px (dashed in the legend too).
    Dashed,
    /// A filled band from these lower points up to the series' points.
    Band(Vec<(f64, f64)>),
}

/// One series of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text; empty: not in the legend (nor is a second series of the same label).
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// How it is drawn.
    pub mark: Mark,
    /// Points (x, y); a non-finite y (or, on a log axis, y ≤ 0) breaks the line.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A solid line.
    pub fn line(label: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.to_owned(),
            color,
            mark: Mark::Line,
            points,
        }
    }
    /// A dashed line.
    pub fn dashed(label: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self {
            mark: Mark::Dashed,
            ..Self::line(label, color, points)
        }
    }
    /// A band between `lower` and `upper` (same x).
    pub fn band(
        label: &str,
        color: RGBColor,
        lower: Vec<(f64, f64)>,
        upper: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            mark: Mark::Band(lower),
            ..Self::line(label, color, upper)
        }
    }
}

/// The y axis of a panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    /// Linear; the range from the data (padded 5 %) unless given.
    Linear(Option<(f64, f64)>),
    /// Logarithmic, whole decades around the positive data.
    Log,
}

/// One chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// y-axis label (with unit).
    pub y_label: String,
    /// The y axis.
    pub axis: Axis,
    /// The series, drawn in order (bands first reads best).
    pub series: Vec<Series>,
}

/// A grid of panels under one title.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title.
    pub title: String,
    /// x-axis label of every panel.
    pub x_label: String,
    /// Panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
    /// x and y in the same unit at the same scale (a trajectory).
    pub equal_aspect: bool,
}

/// Colours: estimate, truth, bound, and the three axes.
pub mod colors {
    use plotters::style::RGBColor;
    /// Estimate.
    pub const EST: RGBColor = RGBColor(31, 119, 180);
    /// Truth.
    pub const TRUTH: RGBColor = RGBColor(44, 160, 44);
    /// ±3σ bounds.
    pub const BOUND: RGBColor = RGBColor(214, 39, 40);
    /// x/east, y/north, z/up.
    pub const AXES: [RGBColor; 3] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
    ];
    /// Segment types TYPE1, TYPE2, TYPE3, none.
    pub const SEGMENTS: [RGBColor; 4] = [
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(127, 127, 127),
    ];
}

/// A tick label on an axis spanning `span`: fixed-point with the decimals the
/// tick spacing (about a tenth of the span) needs, exponent form for very large or
/// small magnitudes, no trailing zeros; values within 1e-9 of the span of zero are 0.
fn tick(v: f64, span: f64) -> String {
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
fn runs(points: &[(f64, f64)], log: bool) -> Vec<Vec<(f64, f64)>> {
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

fn draw_err<E: std::fmt::Debug>(figure: &str) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        figure: figure.to_owned(),
        message: format!("{e:?}"),
    }
}

/// The x range of a figure and each panel's y values (for the axis ranges).
fn extent(points: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in points.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo <= hi).then_some((lo, hi))
}

fn all_points(p: &Panel) -> impl Iterator<Item = &(f64, f64)> {
    p.series.iter().flat_map(|s| {
        let lower: &[(f64, f64)] = match &s.mark {
            Mark::Band(l) => l,
            _ => &[],
        };
        s.points.iter().chain(lower.iter())
    })
}

fn draw_panel<DB, Y>(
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
const PANEL_W: u32 = 800;
const PANEL_H: u32 = 230;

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

fn pts(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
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
struct Cols<'a>(&'a HistoryTable);

impl Cols<'_> {
    fn get(&self, name: &str) -> Result<Vec<f64>, PlotError> {
        self.0
            .column(name)
            .ok_or_else(|| PlotError::MissingColumn(name.to_owned()))
    }
    fn has(&self, name: &str) -> bool {
        self.0.column_index(name).is_some()
    }
}

/// A state group figure: two panels (value ± 3σ, log σ) per state.
fn group_figure(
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
fn sigma_column(col: &str) -> String {
    for unit in ["_deg_per_h", "_ug", "_arcmin", "_m"] {
        if let Some(stem) = col.strip_suffix(unit) {
            return format!("{stem}_sigma{unit}");
        }
    }
    format!("{col}_sigma")
}

fn segment_index(kind: &str) -> usize {
    match kind {
        "TYPE1" => 0,
        "TYPE2" => 1,
        "TYPE3" => 2,
        _ => 3,
    }
}

/// Lines of `(x, y)` coloured by the segment type of each row (a row's colour runs
/// to the next row).
fn by_segment(table: &HistoryTable, x: &[f64], y: &[f64]) -> Vec<Series> {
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
fn unwrap_deg(v: &mut [f64]) {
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

fn unit_suffix(unit: &str) -> &'static str {
    match unit {
        "m" => "_m",
        "°/h" => "_deg_per_h",
        "µg" => "_ug",
        "′" => "_arcmin",
        _ => "",
    }
}

/// Error against the truth with ±3σ of the filter (zoomed as a value panel).
fn error_panel(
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

fn error_figures(c: &Cols<'_>, t: &[f64]) -> Result<Vec<(String, Figure)>, PlotError> {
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

/// Every figure of a history: an EKF history's, or an `observe` history's.
pub fn figures(table: &HistoryTable) -> Result<Vec<(String, Figure)>, PlotError> {
    if table.column_index("odometer_scale_k").is_some() {
        ekf_figures(table)
    } else {
        signal_figures(table)
    }
}

/// PNGs are drawn at this many pixels per SVG unit, so their text stays legible.
pub const PNG_SCALE: f32 = 2.0;

/// The font families the SVGs' `sans-serif` text is drawn with, in order of preference.
const SANS_FAMILIES: [&str; 5] = [
    "DejaVu Sans",
    "Liberation Sans",
    "Noto Sans",
    "Arial",
    "Helvetica",
];

/// The fonts for PNG text, loaded once per process: the system's, plus
/// `ODOINS_FONT_DIR`; `None` when there is no font at all.
fn font_database() -> Option<&'static (Arc<resvg::usvg::fontdb::Database>, String)> {
    static FONTS: OnceLock<Option<(Arc<resvg::usvg::fontdb::Database>, String)>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = resvg::usvg::fontdb::Database::new();
            db.load_system_fonts();
            if let Some(dir) = std::env::var_os("ODOINS_FONT_DIR") {
                db.load_fonts_dir(dir);
            }
            let has = |family: &str| {
                db.faces()
                    .any(|f| f.families.iter().any(|(name, _)| name == family))
            };
            let family = SANS_FAMILIES
                .iter()
                .find(|f| has(f))
                .map(|f| (*f).to_owned())
                .or_else(|| {
                    db.faces()
                        .find_map(|f| f.families.first().map(|(name, _)| name.clone()))
                })?;
            db.set_sans_serif_family(family.clone());
            Some((Arc::new(db), family))
        })
        .as_ref()
}

/// Why PNGs cannot be drawn on this machine, if they cannot.
pub fn png_unavailable() -> Option<String> {
    font_database().is_none().then(|| {
        "no TrueType/OpenType font found among the system's fonts or in ODOINS_FONT_DIR \
         (PNG text needs one; e.g. install fonts-dejavu-core or set ODOINS_FONT_DIR)"
            .to_owned()
    })
}

/// The PNG of an SVG text drawn by [`render_svg`]: white background,
/// [`PNG_SCALE`] pixels per SVG unit; `None` when no font is available
/// ([`png_unavailable`] says why).
pub fn render_png(svg: &str, figure: &str) -> Result<Option<Vec<u8>>, PlotError> {
    let Some((fonts, family)) = font_database() else {
        return Ok(None);
    };
    let draw = |message: String| PlotError::Draw {
        figure: figure.to_owned(),
        message,
    };
    let options = resvg::usvg::Options {
        font_family: family.clone(),
        fontdb: Arc::clone(fonts),
        ..resvg::usvg::Options::default()
    };
    let tree = resvg::usvg::Tree::from_str(svg, &options)
        .map_err(|e| draw(format!("re-reading the SVG for PNG: {e}")))?;
    let size = tree.size();
    // Plain f32 → u32 of a figure's size in pixels (a few thousand at most).
    let (w, h) = (
        (size.width() * PNG_SCALE).ceil() as u32,
        (size.height() * PNG_SCALE).ceil() as u32,
    );
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h)
        .ok_or_else(|| draw(format!("a {w}×{h} px PNG cannot be allocated")))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(PNG_SCALE, PNG_SCALE),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map(Some)
        .map_err(|e| draw(format!("encoding the PNG: {e}")))
}

/// What [`write_figures`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    /// The SVG files, one per figure.
    pub svg: Vec<String>,
    /// The PNG files, one per figure (empty when `png_skipped`).
    pub png: Vec<String>,
    /// Why no PNG was written ([`png_unavailable`]).
    pub png_skipped: Option<String>,
}

/// Draws every figure of `table` into `dir` (created if missing) as `STEM.svg`
/// and `STEM.png` (see the module doc for when PNGs are skipped).
pub fn write_figures(dir: &Path, table: &HistoryTable) -> Result<Written, PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| crate::io::IoError::File {
        path: dir.display().to_string(),
        source,
    })?;
    let mut written = Written {
        png_skipped: png_unavailable(),
        ..Written::default()
    };
    for (stem, fig) in figures(table)? {
        let svg = render_svg(&fig)?;
        let path = dir.join(format!("{stem}.svg"));
        crate::io::write_atomic(&path, svg.as_bytes())?;
        written.svg.push(path.display().to_string());
        if let Some(png) = render_png(&svg, &stem)? {
            let path = dir.join(format!("{stem}.png"));
            crate::io::write_atomic(&path, &png)?;
            written.png.push(path.display().to_string());
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PNG carries the SVG's text: the same figure drawn with its labels
    /// blanked out differs from it in many pixels (a PNG without a font would
    /// not). Skipped, and says so, on a machine without any font.
    #[test]
    fn png_is_the_svg_with_its_text() {
        if let Some(why) = png_unavailable() {
            eprintln!("skipped: {why}");
            return;
        }
        let svg = r##"<svg width="120" height="40" viewBox="0 0 120 40" xmlns="http://www.w3.org/2000/svg"><rect x="0" y="0" width="120" height="40" fill="#FFFFFF"/><text x="5" y="25" font-family="sans-serif" font-size="16">heading °</text></svg>"##;
        let blank = svg.replace("heading °", "");
        let png = render_png(svg, "t").expect("renders").expect("a font");
        let empty = render_png(&blank, "t").expect("renders").expect("a font");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let decode = |b: &[u8]| {
            resvg::tiny_skia::Pixmap::decode_png(b)
                .expect("decodes")
                .data()
                .to_vec()
        };
        let (a, b) = (decode(&png), decode(&empty));
        assert_eq!(a.len(), 240 * 80 * 4, "2 px per SVG unit");
        let differ = a.chunks(4).zip(b.chunks(4)).filter(|(x, y)| x != y).count();
        assert!(differ > 200, "{differ} pixels of text");
        assert!(b.iter().all(|&v| v == 255), "white background");
    }

    #[test]
    fn headings_unwrap_across_north() {
        let mut v = [359.0, 1.0, 90.0, 179.0, f64::NAN, 268.0, 359.5, 0.5];
        unwrap_deg(&mut v);
        assert_eq!(v[..4], [-1.0, 1.0, 90.0, 179.0]);
        assert_eq!(v[5..], [268.0, 359.5, 360.5]);
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(600.0, 600.0), "600");
        assert_eq!(tick(0.25, 1.0), "0.25");
        assert_eq!(tick(1e-5, 0.0), "1e-5");
        assert_eq!(tick(1.0015, 0.0035), "1.0015");
        assert_eq!(tick(1.0, 0.0035), "1");
        assert_eq!(tick(-2.5e6, 1e7), "-2.5e6");
        assert_eq!(tick(-5.55e-17, 0.6), "0");
    }

    #[test]
    fn zoom_starts_where_sigma_is_near_its_final_value() {
        let v = [0.0, 0.0, 1.0, 1.0];
        let s = [100.0, 50.0, 1.0, 0.5];
        let (lo, hi) = zoomed_range(&v, &s, None).expect("range");
        assert_eq!((lo, hi), (-2.0, 4.0));
    }

    #[test]
    fn runs_break_at_nan_and_on_log_axes_at_non_positive_values() {
        let p = [
            (0.0, 1.0),
            (1.0, f64::NAN),
            (2.0, 2.0),
            (3.0, -1.0),
            (4.0, 3.0),
        ];
        assert_eq!(runs(&p, false).len(), 2);
        assert_eq!(runs(&p, true).len(), 3);
    }

    #[test]
    fn a_dashed_series_is_dashed_in_the_legend() {
        let fig = Figure {
            title: "t".into(),
            x_label: "x".into(),
            panels: vec![Panel {
                y_label: "y".into(),
                axis: Axis::Linear(None),
                series: vec![Series::dashed(
                    "d",
                    colors::EST,
                    vec![(0.0, 0.0), (1.0, 1.0)],
                )],
            }],
            columns: 1,
            equal_aspect: false,
        };
        let svg = render_svg(&fig).expect("draws");
        // The series and its legend entry are both several short strokes: far
        // more path elements than the mesh alone draws.
        let lines = svg.matches("<polyline").count() + svg.matches("<path").count();
        assert!(lines > 10, "{lines} strokes:\n{svg}");
    }
}
