//! Figures: a grid of panels (lines over time, grouped bars per motion cycle), each with axes
//! in units and a legend, the paper's values marked where it gives them, written as SVG and
//! PNG. The PNG's text is drawn with the embedded DejaVu Sans, so no system font is needed.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::ExperimentError;

/// A line of a panel.
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend text.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates (non-finite values are gaps).
    pub y: Vec<f64>,
    /// Colour index into the palette.
    pub color: usize,
    /// Dashed (a second estimate of the same quantity).
    pub dashed: bool,
}

/// A reference mark: the paper's value, or a threshold.
#[derive(Debug, Clone)]
pub enum Mark {
    /// A vertical line at `x`.
    Vertical {
        /// Where.
        x: f64,
        /// Legend text.
        label: String,
        /// Colour index.
        color: usize,
    },
    /// A horizontal line at `y`.
    Horizontal {
        /// Where.
        y: f64,
        /// Legend text.
        label: String,
    },
}

/// Grouped bars: one group per category, one bar per series.
#[derive(Debug, Clone)]
pub struct Bars {
    /// Category names (x axis).
    pub categories: Vec<String>,
    /// Series, one value per category each.
    pub series: Vec<BarSeries>,
}

/// A bar series: legend text, colour index, one value per category.
pub type BarSeries = (String, usize, Vec<f64>);

/// One panel.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above it.
    pub title: String,
    /// X axis label with unit.
    pub x_label: String,
    /// Y axis label with unit.
    pub y_label: String,
    /// Lines.
    pub lines: Vec<Line>,
    /// Marks.
    pub marks: Vec<Mark>,
    /// Bars instead of lines.
    pub bars: Option<Bars>,
    /// Y range; `None`: from the data.
    pub y_range: Option<(f64, f64)>,
    /// Lines: the legend in the upper right instead of the lower right (where the data are
    /// low). Bars: in the upper left instead of the upper right.
    pub legend_up: bool,
}

/// A figure: panels in a grid, row by row.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Title over the grid.
    pub title: String,
    /// Columns of the grid.
    pub columns: usize,
    /// The panels.
    pub panels: Vec<Panel>,
    /// Size of one panel, px.
    pub panel_size: (u32, u32),
}

/// Colour-blind-safe palette (Okabe & Ito, 2008).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The font of every text, registered once.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // A font that does not parse leaves PNG text undrawn; SVG text needs no font.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Writes `figure` to `stem.svg` and `stem.png`; returns both paths.
pub fn save(figure: &Figure, stem: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
    register_font();
    let rows = figure.panels.len().div_ceil(figure.columns.max(1)) as u32;
    let cols = figure.columns.max(1) as u32;
    let size = (figure.panel_size.0 * cols, figure.panel_size.1 * rows + 40);
    let svg = stem.with_extension("svg");
    let png = stem.with_extension("png");
    let fail = |path: &Path, e: String| ExperimentError::Write { path: path.to_owned(), reason: e };
    draw(SVGBackend::new(&svg, size).into_drawing_area(), figure).map_err(|e| fail(&svg, e))?;
    draw(BitMapBackend::new(&png, size).into_drawing_area(), figure).map_err(|e| fail(&png, e))?;
    Ok(vec![svg, png])
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, figure: &Figure) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(&figure.title, ("sans-serif", 22).into_font().style(FontStyle::Bold)).map_err(e)?;
    let cols = figure.columns.max(1);
    let rows = figure.panels.len().div_ceil(cols);
    let areas = root.split_evenly((rows.max(1), cols));
    for (panel, area) in figure.panels.iter().zip(areas.iter()) {
        if let Some(bars) = &panel.bars {
            draw_bars(area, panel, bars).map_err(e)?;
        } else {
            draw_lines(area, panel).map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The range of finite values, padded by 5 %; a flat or empty range gets a unit span.
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        return (lo - 0.5, hi + 0.5);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let x =
        padded_range(panel.lines.iter().flat_map(|l| l.x.iter().copied()).chain(panel.marks.iter().filter_map(|m| {
            match m {
                Mark::Vertical { x, .. } => Some(*x),
                Mark::Horizontal { .. } => None,
            }
        })));
    let x = (x.0.max(0.0).min(x.1), x.1);
    let y = panel.y_range.unwrap_or_else(|| {
        padded_range(panel.lines.iter().flat_map(|l| l.y.iter().copied()).chain(panel.marks.iter().filter_map(|m| {
            match m {
                Mark::Horizontal { y, .. } => Some(*y),
                Mark::Vertical { .. } => None,
            }
        })))
    });
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for line in &panel.lines {
        let style = ShapeStyle { color: color(line.color).to_rgba(), filled: false, stroke_width: 2 };
        // Non-finite samples split the line.
        let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for (&a, &b) in line.x.iter().zip(&line.y) {
            if a.is_finite() && b.is_finite() {
                if let Some(last) = segments.last_mut() {
                    last.push((a, b));
                }
            } else if segments.last().is_some_and(|s| !s.is_empty()) {
                segments.push(Vec::new());
            }
        }
        let mut first = true;
        for seg in segments.into_iter().filter(|s| !s.is_empty()) {
            let drawn = if line.dashed {
                chart.draw_series(DashedLineSeries::new(seg, 6, 4, style))?
            } else {
                chart.draw_series(LineSeries::new(seg, style))?
            };
            if first {
                let c = color(line.color);
                drawn
                    .label(&line.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
                first = false;
            }
        }
    }
    for mark in &panel.marks {
        match mark {
            Mark::Vertical { x, label, color: c } => {
                let c = color(*c);
                let style = ShapeStyle { color: c.mix(0.8), filled: false, stroke_width: 1 };
                chart
                    .draw_series(DashedLineSeries::new(vec![(*x, y.0), (*x, y.1)], 3, 3, style))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.mix(0.8).stroke_width(1)));
            }
            Mark::Horizontal { y: level, label } => {
                let style = ShapeStyle { color: BLACK.mix(0.6), filled: false, stroke_width: 1 };
                chart
                    .draw_series(DashedLineSeries::new(vec![(x.0, *level), (x.1, *level)], 3, 3, style))?
                    .label(label)
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.6).stroke_width(1)));
            }
        }
    }
    if panel.lines.iter().any(|l| !l.label.is_empty()) || !panel.marks.is_empty() {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 11))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .position(if panel.legend_up { SeriesLabelPosition::UpperRight } else { SeriesLabelPosition::LowerRight })
            .draw()?;
    }
    Ok(())
}

fn draw_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    bars: &Bars,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let n = bars.categories.len().max(1);
    // Bars grow from zero, up or down: the range always holds 0.
    let (y_lo, y_hi) = panel.y_range.unwrap_or_else(|| {
        let values = || bars.series.iter().flat_map(|s| s.2.iter().copied()).filter(|v| v.is_finite());
        let (lo, hi) = padded_range(values().chain([0.0]));
        let negative = values().any(|v| v < 0.0);
        let positive = values().any(|v| v > 0.0);
        (if negative { lo } else { 0.0 }, if positive || !negative { hi } else { 0.0 })
    });
    let categories = bars.categories.clone();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_labels(n.min(24))
        .x_label_formatter(&|v| {
            // Ticks fall on the categories' centres (integers); others get no label.
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                categories.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .disable_x_mesh()
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let k = bars.series.len().max(1) as f64;
    let width = 0.8 / k;
    for (j, (label, c, values)) in bars.series.iter().enumerate() {
        let c = color(*c);
        chart
            .draw_series(values.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(i, &v)| {
                let x0 = i as f64 - 0.4 + j as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.92, v)], c.filled())
            }))?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 11))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .position(if panel.legend_up { SeriesLabelPosition::UpperLeft } else { SeriesLabelPosition::UpperRight })
        .draw()?;
    Ok(())
}
