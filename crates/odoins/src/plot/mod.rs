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

mod ekf;
mod model;
mod png;
mod signals;
mod svg;
mod truth;

use ekf::*;
pub use ekf::{ekf_figures, state_panels, zoomed_range};
pub use model::{Axis, Figure, Mark, Panel, Series, colors};
pub use png::{PNG_SCALE, png_unavailable, render_png};
pub use signals::signal_figures;
pub use svg::render_svg;
use svg::*;
use truth::*;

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

/// Every figure of a history: an EKF history's, or an `observe` history's.
pub fn figures(table: &HistoryTable) -> Result<Vec<(String, Figure)>, PlotError> {
    if table.column_index("odometer_scale_k").is_some() {
        ekf_figures(table)
    } else {
        signal_figures(table)
    }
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
