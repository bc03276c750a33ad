//! The figure model: series, panels and figures, and the palette they are drawn in.

use super::*;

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
