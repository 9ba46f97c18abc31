//! Charts and tables for reports: a [`Figure`] is a grid of [`Panel`]s, each a set of line
//! [`Series`] on linear or logarithmic axes, and a [`Figure3d`] is lines in space (a trajectory);
//! both are written as PNG (to look at) and SVG (to put in documents). A [`Table`] is written as
//! markdown or aligned text.
//!
//! Text is rendered with the system's fonts through fontconfig (Debian's `fonts-dejavu-core`).

mod table;
mod text;

pub use table::{Align, Table};

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

/// A line on a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: LineStyle,
}

/// How a series is drawn: one of a fixed palette, solid or dashed (references are dashed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineStyle {
    pub color: usize,
    pub dashed: bool,
}

impl LineStyle {
    pub const REFERENCE: LineStyle = LineStyle {
        color: 0,
        dashed: true,
    };

    pub fn solid(color: usize) -> LineStyle {
        LineStyle {
            color,
            dashed: false,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    Linear,
    Log,
}

/// One chart in a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_axis: Axis,
    pub y_axis: Axis,
    pub series: Vec<Series>,
    /// Labels for the x axis ticks instead of numbers, as `(position, label)` (for percentile
    /// charts); empty for numeric ticks.
    pub x_ticks: Vec<(f64, String)>,
}

impl Panel {
    /// A linear panel of series against time.
    pub fn over_time(title: &str, y_label: &str, series: Vec<Series>) -> Panel {
        Panel {
            title: title.into(),
            x_label: "t [s]".into(),
            y_label: y_label.into(),
            x_axis: Axis::Linear,
            y_axis: Axis::Linear,
            series,
            x_ticks: Vec::new(),
        }
    }
}

/// A titled grid of panels.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    pub columns: usize,
    /// Pixel size of one panel.
    pub panel_size: (u32, u32),
}

impl Figure {
    pub fn new(title: &str, columns: usize, panels: Vec<Panel>) -> Figure {
        Figure {
            title: title.into(),
            panels,
            columns: columns.max(1),
            panel_size: (640, 360),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("cannot draw {}: {message}", path.display())]
pub struct PlotError {
    pub path: PathBuf,
    pub message: String,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// Series with more points than this are drawn with hairlines.
const DENSE: usize = 2000;

impl LineStyle {
    /// The colour and stroke of a series of `points` points. plotters draws wide strokes as
    /// polygons, which spike out of the chart on the nearly vertical segments of dense series;
    /// those get hairlines, as dashed ones do.
    fn stroke(self, points: usize) -> (RGBColor, ShapeStyle) {
        let color = PALETTE[self.color % PALETTE.len()];
        let wide = !self.dashed && points <= DENSE;
        (
            color,
            ShapeStyle::from(&color).stroke_width(if wide { 2 } else { 1 }),
        )
    }
}

/// A series' mark in the legend: a short line in its colour.
fn legend_mark(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color)
}

/// Writes `stem.png` and `stem.svg` and returns their paths.
pub fn render(figure: &Figure, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
    let rows = figure.panels.len().div_ceil(figure.columns) as u32;
    let size = (
        figure.panel_size.0 * figure.columns as u32,
        figure.panel_size.1 * rows + 40,
    );
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(
        text::Unclipped(BitMapBackend::new(&png, size)).into_drawing_area(),
        figure,
        &png,
    )?;
    draw(
        SVGBackend::new(&svg, size).into_drawing_area(),
        figure,
        &svg,
    )?;
    Ok([png, svg])
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &Figure,
    path: &Path,
) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let body = root
        .titled(&figure.title, ("sans-serif", 22))
        .map_err(|e| err(&e))?;
    let rows = figure.panels.len().div_ceil(figure.columns);
    let areas = body.split_evenly((rows, figure.columns));
    for (panel, area) in figure.panels.iter().zip(areas.iter()) {
        draw_panel(area, panel).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}

fn bounds(panel: &Panel, pick: impl Fn(&(f64, f64)) -> f64, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in panel.series.iter().flat_map(|s| s.points.iter()).map(pick) {
        if v.is_finite() && (!log || v > 0.0) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return if log { (1.0, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        return (lo / 1.5, hi * 1.5);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        lo.abs().max(1.0) * 0.05
    };
    (lo - pad, hi + pad)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x0, x1) = bounds(panel, |p| p.0, panel.x_axis == Axis::Log);
    let (y0, y1) = bounds(panel, |p| p.1, panel.y_axis == Axis::Log);
    match (panel.x_axis, panel.y_axis) {
        (Axis::Linear, Axis::Linear) => draw_on(area, panel, x0..x1, y0..y1),
        (Axis::Linear, Axis::Log) => draw_on(area, panel, x0..x1, (y0..y1).log_scale()),
        (Axis::Log, Axis::Linear) => draw_on(area, panel, (x0..x1).log_scale(), y0..y1),
        (Axis::Log, Axis::Log) => draw_on(area, panel, (x0..x1).log_scale(), (y0..y1).log_scale()),
    }
}

fn draw_on<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: X,
    y: Y,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)?;
    let ticks = &panel.x_ticks;
    let tick_label = |v: &f64| {
        ticks
            .iter()
            .find(|(p, _)| (p - v).abs() <= 1e-6 * p.abs().max(1.0))
            .map(|(_, l)| l.clone())
            .unwrap_or_default()
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 12));
    if !ticks.is_empty() {
        mesh.x_label_formatter(&tick_label);
    }
    mesh.draw()?;
    for s in &panel.series {
        let (color, style) = s.style.stroke(s.points.len());
        let points = s
            .points
            .iter()
            .copied()
            .filter(|(a, b)| a.is_finite() && b.is_finite());
        let drawn = if s.style.dashed {
            chart.draw_series(DashedLineSeries::new(points, 6, 4, style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        drawn.label(s.label.as_str()).legend(legend_mark(color));
    }
    if panel.series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
    }
    Ok(())
}

/// A line in space, world coordinates `(x, y, z)` with z up.
#[derive(Debug, Clone)]
pub struct Series3d {
    pub label: String,
    pub points: Vec<(f64, f64, f64)>,
    pub style: LineStyle,
}

/// A 3-D chart of lines (a flown trajectory against its reference), seen from above and aside.
#[derive(Debug, Clone)]
pub struct Figure3d {
    pub title: String,
    pub series: Vec<Series3d>,
    pub size: (u32, u32),
}

impl Figure3d {
    pub fn new(title: &str, series: Vec<Series3d>) -> Figure3d {
        Figure3d {
            title: title.into(),
            series,
            size: (800, 700),
        }
    }
}

/// Writes `stem.png` and `stem.svg` of a 3-D figure and returns their paths.
pub fn render_3d(figure: &Figure3d, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let err = |path: &Path, e: &dyn std::fmt::Display| PlotError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    draw_3d(
        BitMapBackend::new(&png, figure.size).into_drawing_area(),
        figure,
    )
    .map_err(|e| err(&png, &e))?;
    draw_3d(
        SVGBackend::new(&svg, figure.size).into_drawing_area(),
        figure,
    )
    .map_err(|e| err(&svg, &e))?;
    Ok([png, svg])
}

fn draw_3d<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &Figure3d,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let range = |pick: fn(&(f64, f64, f64)) -> f64| {
        let (lo, hi) = figure
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .map(pick)
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
        if !lo.is_finite() {
            return -1.0..1.0;
        }
        let pad = 0.05 * (hi - lo).max(0.2);
        (lo - pad)..(hi + pad)
    };
    // plotters' 3-D charts have y up: world (x, y, z) is drawn as (x, z, y).
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{} (x, y horizontal, z up; m)", figure.title),
            ("sans-serif", 20),
        )
        .margin(16)
        .build_cartesian_3d(range(|p| p.0), range(|p| p.2), range(|p| p.1))?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.1))
        .max_light_lines(4)
        .label_style(("sans-serif", 12))
        .draw()?;
    for s in &figure.series {
        let (color, style) = s.style.stroke(s.points.len());
        let points = s
            .points
            .iter()
            .filter(|(x, y, z)| x.is_finite() && y.is_finite() && z.is_finite())
            .map(|&(x, y, z)| (x, z, y));
        chart
            .draw_series(LineSeries::new(points, style))?
            .label(s.label.as_str())
            .legend(legend_mark(color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    root.present()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_png_and_svg() {
        let dir = std::env::temp_dir().join(format!("quadloop-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sine: Vec<_> = (0..200)
            .map(|i| (i as f64 * 0.05, (i as f64 * 0.05).sin()))
            .collect();
        let mut log_panel = Panel::over_time(
            "latency",
            "µs",
            vec![Series {
                label: "p".into(),
                points: (1..100).map(|i| (i as f64, (i * i) as f64)).collect(),
                style: LineStyle::solid(2),
            }],
        );
        log_panel.x_axis = Axis::Log;
        log_panel.y_axis = Axis::Log;
        let figure = Figure::new(
            "test",
            2,
            vec![
                Panel::over_time(
                    "sine",
                    "x [m]",
                    vec![
                        Series {
                            label: "ref".into(),
                            points: sine.clone(),
                            style: LineStyle::REFERENCE,
                        },
                        Series {
                            label: "actual".into(),
                            points: sine,
                            style: LineStyle::solid(1),
                        },
                    ],
                ),
                log_panel,
            ],
        );
        let [png, svg] = render(&figure, &dir.join("fig")).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("actual"));

        let helix = |r: f64| -> Vec<(f64, f64, f64)> {
            (0..500)
                .map(|i| i as f64 * 0.02)
                .map(|t| (r * (1.0 - t.cos()), r * t.sin(), t))
                .collect()
        };
        let figure = Figure3d::new(
            "helix",
            vec![
                Series3d {
                    label: "reference".into(),
                    points: helix(1.0),
                    style: LineStyle::REFERENCE,
                },
                Series3d {
                    label: "flown".into(),
                    points: helix(1.05),
                    style: LineStyle::solid(1),
                },
            ],
        );
        let [png, svg] = render_3d(&figure, &dir.join("fig3d")).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(
            svg_text.contains("flown") && svg_text.contains("<polyline"),
            "3-D lines drawn"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
