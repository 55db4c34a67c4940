//! Drawing with plotters: palette and fonts, the SVG and PNG backends (each written
//! through a temporary file), the stacked-panel figure, one chart and one series.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::super::atomic::write_atomically;
use super::super::ReportError;
use super::api::Series;
use super::layout::{chart_ranges, fmt_tick, is_finite_point, ChartLayout, Y_LABEL_AREA_PX};
use super::legend::{legend_label, LEGEND_MARGIN_PX, LEGEND_SWATCH_PX};

/// Tableau 10: ten colours that stay distinct from one another and on white.
pub(super) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub(super) const FONT: &str = "sans-serif";
pub(super) const CAPTION_PX: u32 = 26;
pub(super) const PANEL_CAPTION_PX: u32 = 20;
pub(super) const DESC_PX: u32 = 19;
pub(super) const TICK_PX: u32 = 16;
pub(super) const LEGEND_PX: u32 = 16;

/// The colour of series `i` (cycling after ten).
pub(super) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Registers the embedded font under plotters' family names, once per process.
pub(super) fn ensure_fonts() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            for family in ["sans-serif", "serif", "monospace"] {
                plotters::style::register_font(family, FontStyle::Normal, ttf_noto_sans::REGULAR)
                    .map_err(|_| "Noto Sans Regular did not parse".to_string())?;
            }
            Ok(())
        })
        .clone()
        .map_err(ReportError::Font)
}

/// Everything needed to draw one chart on some drawing area.
pub(super) struct ChartSpec<'a> {
    pub(super) caption: &'a str,
    pub(super) caption_px: u32,
    pub(super) x_label: &'a str,
    pub(super) y_label: &'a str,
    pub(super) series: &'a [Series],
    pub(super) x_range: Range<f64>,
    pub(super) y_range: Range<f64>,
    pub(super) dashed_after_first: bool,
    pub(super) equal_aspect: bool,
}

/// A whole figure: one chart, or a title over stacked charts.
pub(super) enum Figure<'a> {
    Single(ChartSpec<'a>),
    Stacked { title: &'a str, charts: Vec<ChartSpec<'a>> },
}

/// `stem` with `.ext` appended (not replacing: "fig.9" → "fig.9.svg").
pub(super) fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `fig` into `<stem>.svg` and `<stem>.png`, each through a temporary file.
pub(super) fn write_both(stem: &Path, size: (u32, u32), fig: &Figure<'_>) -> Result<(), ReportError> {
    ensure_fonts()?;
    let svg = with_suffix(stem, "svg");
    write_atomically(&svg, |tmp| {
        draw_and_present(SVGBackend::new(tmp, size).into_drawing_area(), fig, &svg)
    })?;
    let png = with_suffix(stem, "png");
    write_atomically(&png, |tmp| {
        draw_and_present(BitMapBackend::new(tmp, size).into_drawing_area(), fig, &png)
    })
}

/// Draws `fig` on `root` and flushes it; errors name `path` (the final file).
fn draw_and_present<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure<'_>,
    path: &Path,
) -> Result<(), ReportError> {
    draw_figure(&root, fig)
        .and_then(|()| root.present().map_err(msg))
        .map_err(|message| plot_err(path, message))
}

pub(super) fn plot_err(path: &Path, message: String) -> ReportError {
    ReportError::Plot {
        path: path.to_path_buf(),
        message,
    }
}

pub(super) fn msg<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

pub(super) fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure<'_>) -> Result<(), String> {
    root.fill(&WHITE).map_err(msg)?;
    match fig {
        Figure::Single(chart) => draw_chart(ChartLayout::of(root, chart)?, chart, None),
        Figure::Stacked { title, charts } => {
            let body = root.titled(title, (FONT, CAPTION_PX)).map_err(msg)?;
            let areas = body.split_evenly((charts.len(), 1));
            // The panels share one x axis: if any panel widens x to make room for its
            // legend, all of them take the widest x so that their time axes line up.
            // Each layout is made once: making it draws the panel's caption.
            let layouts = areas
                .iter()
                .zip(charts)
                .map(|(area, chart)| ChartLayout::of(area, chart))
                .collect::<Result<Vec<_>, String>>()?;
            let x_end = layouts
                .iter()
                .zip(charts)
                .map(|(layout, chart)| chart_ranges(chart, layout, None).0.end)
                .fold(f64::NEG_INFINITY, f64::max);
            for (layout, chart) in layouts.into_iter().zip(charts) {
                draw_chart(layout, chart, Some(x_end))?;
            }
            Ok(())
        }
    }
}

/// Draws one chart in its layout (caption already drawn); `x_end` widens its x range
/// to at least that end (shared axes).
pub(super) fn draw_chart<DB: DrawingBackend>(
    layout: ChartLayout<DB>,
    spec: &ChartSpec<'_>,
    x_end: Option<f64>,
) -> Result<(), String> {
    let (x_range, y_range, corner) = chart_ranges(spec, &layout, x_end);
    let ChartLayout { body, x_area, .. } = layout;

    let mut chart = ChartBuilder::on(&body)
        .x_label_area_size(x_area)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x_range, y_range)
        .map_err(msg)?;
    chart
        .configure_mesh()
        .x_desc(spec.x_label)
        .y_desc(spec.y_label)
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, DESC_PX))
        .x_label_formatter(&|v| fmt_tick(*v))
        .y_label_formatter(&|v| fmt_tick(*v))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(msg)?;
    for (i, s) in spec.series.iter().enumerate() {
        let dashed = spec.dashed_after_first && i > 0;
        draw_series(&mut chart, s, colour(i), dashed)?;
    }
    if !spec.series.is_empty() {
        chart
            .configure_series_labels()
            .position(corner)
            .margin(LEGEND_MARGIN_PX)
            .legend_area_size(LEGEND_SWATCH_PX)
            .label_font((FONT, LEGEND_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(msg)?;
    }
    Ok(())
}

/// Draws one series as lines broken at non-finite points (isolated finite points get a
/// dot), with a single legend entry.
pub(super) fn draw_series<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    s: &Series,
    c: RGBColor,
    dashed: bool,
) -> Result<(), String> {
    let style = c.stroke_width(2);
    let mut labelled = false;
    for run in finite_runs(&s.points) {
        let anno = if run.len() == 1 {
            chart.draw_series(std::iter::once(Circle::new(run[0], 3, c.filled())))
        } else if dashed {
            chart.draw_series(DashedLineSeries::new(run, 10, 6, style))
        } else {
            chart.draw_series(LineSeries::new(run, style))
        }
        .map_err(msg)?;
        if !labelled {
            anno.label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            labelled = true;
        }
    }
    if !labelled {
        // No finite point at all: keep the legend entry so the reader sees it is empty.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(msg)?
            .label(legend_label(s))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    Ok(())
}

/// Splits points into maximal runs of consecutive finite points.
pub(super) fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !is_finite_point(p))
        .filter(|run| !run.is_empty())
        .map(<[(f64, f64)]>::to_vec)
        .collect()
}
