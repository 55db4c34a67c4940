//! Figures with plotters, each written as both `<stem>.svg` and `<stem>.png`: line plots
//! (e.g. Figs. 11, 14–16), stacked panels sharing x (Fig. 9 accelerations, Fig. 13
//! forces) and an x–y plot with equal aspect (Fig. 10, planned vs calculated tip path).
//!
//! Text is drawn with Noto Sans embedded in the binary (crate `ttf-noto-sans`, registered
//! through plotters' `ab_glyph` feature), so PNGs render their labels on machines without
//! any system font or fontconfig. Non-finite points are skipped (the line is broken
//! there); a constant series gets a non-degenerate range around its value.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::atomic::write_atomically;
use super::ReportError;

/// One named curve: (x, y) points in the caller's units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The points, in drawing order. Non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series from points.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
        }
    }

    /// A series from separate x and y slices (zipped; the longer one is cut).
    pub fn from_xy(name: impl Into<String>, xs: &[f64], ys: &[f64]) -> Self {
        Self::new(name, xs.iter().copied().zip(ys.iter().copied()).collect())
    }
}

/// One panel of a [`multi_panel_plot`]: its own title, y label and curves.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Caption above the panel (may be empty).
    pub title: String,
    /// The y-axis label, with its unit, e.g. "a_lift (m/s²)".
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
}

/// Size and line style of a [`line_plot_with`] figure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotOptions {
    /// Width in pixels (the SVG uses the same user units).
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Draw every series after the first dashed, so that a calculated curve lying on a
    /// reference (the first series) still shows both.
    pub dashed_after_first: bool,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width: 1000,
            height: 600,
            dashed_after_first: false,
        }
    }
}

/// Tableau 10: ten colours that stay distinct from one another and on white.
const PALETTE: [RGBColor; 10] = [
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

const FONT: &str = "sans-serif";
const CAPTION_PX: u32 = 26;
const PANEL_CAPTION_PX: u32 = 20;
const DESC_PX: u32 = 19;
const TICK_PX: u32 = 16;
const LEGEND_PX: u32 = 16;

/// The colour of series `i` (cycling after ten).
fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Registers the embedded font under plotters' family names, once per process.
fn ensure_fonts() -> Result<(), ReportError> {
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

/// A line plot of `series` against a shared x axis, written as `<stem>.svg` and
/// `<stem>.png`. Axis labels should carry their SI units, e.g. "t (s)", "F (N)".
pub fn line_plot(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), ReportError> {
    line_plot_with(path_stem, title, x_label, y_label, series, &PlotOptions::default())
}

/// [`line_plot`] with explicit size and line style.
pub fn line_plot_with(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    opts: &PlotOptions,
) -> Result<(), ReportError> {
    check_size(opts.width, opts.height)?;
    let chart = single_chart(title, x_label, y_label, series, opts.dashed_after_first, false)?;
    write_both(path_stem, (opts.width, opts.height), &Figure::Single(chart))
}

/// One full-size chart whose axes span the data with a margin.
fn single_chart<'a>(
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: &'a [Series],
    dashed_after_first: bool,
    equal_aspect: bool,
) -> Result<ChartSpec<'a>, ReportError> {
    let b = bounds_of(series.iter()).ok_or_else(|| no_data(title))?;
    Ok(ChartSpec {
        caption: title,
        caption_px: CAPTION_PX,
        x_label,
        y_label,
        series,
        x_range: padded(b.x),
        y_range: padded(b.y),
        dashed_after_first,
        equal_aspect,
    })
}

/// 1–6 vertically stacked panels sharing one x range (e.g. Fig. 9: accelerations of s_v,
/// l_lift, l_tilt; Fig. 13: driving forces), each with its own y range and label; the x
/// label is drawn under the bottom panel. 1000 px wide, 300 px per panel.
pub fn multi_panel_plot(path_stem: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<(), ReportError> {
    if panels.is_empty() || panels.len() > 6 {
        return Err(ReportError::InvalidInput(format!(
            "multi_panel_plot `{title}` needs 1 to 6 panels, got {}",
            panels.len()
        )));
    }
    let all = bounds_of(panels.iter().flat_map(|p| p.series.iter())).ok_or_else(|| no_data(title))?;
    let x_range = padded(all.x);
    let charts: Vec<ChartSpec<'_>> = panels
        .iter()
        .enumerate()
        .map(|(i, p)| ChartSpec {
            caption: &p.title,
            caption_px: PANEL_CAPTION_PX,
            x_label: if i + 1 == panels.len() { x_label } else { "" },
            y_label: &p.y_label,
            series: &p.series,
            x_range: x_range.clone(),
            // A panel with no finite point still gets a valid (arbitrary) y range.
            y_range: bounds_of(p.series.iter()).map_or(-1.0..1.0, |b| padded(b.y)),
            dashed_after_first: false,
            equal_aspect: false,
        })
        .collect();
    let height = 60 + 300 * panels.len() as u32;
    write_both(path_stem, (1000, height), &Figure::Stacked { title, charts })
}

/// An x–y plot of paths (e.g. Fig. 10: planned and calculated tip path, in m), with
/// equal scales on both axes when `equal_aspect` is set. The first series is drawn
/// solid and the others dashed, so a calculated path lying on the planned one still
/// shows both. 900 × 800 px.
pub fn xy_plot(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    equal_aspect: bool,
) -> Result<(), ReportError> {
    let chart = single_chart(title, x_label, y_label, series, true, equal_aspect)?;
    write_both(path_stem, (900, 800), &Figure::Single(chart))
}

/// Figure sizes plotters can lay out (labels need room) and that fit in memory.
const SIZE_PX: std::ops::RangeInclusive<u32> = 200..=8000;

fn check_size(width: u32, height: u32) -> Result<(), ReportError> {
    if SIZE_PX.contains(&width) && SIZE_PX.contains(&height) {
        Ok(())
    } else {
        Err(ReportError::InvalidInput(format!(
            "figure size {width} × {height} px is outside {}–{} px",
            SIZE_PX.start(),
            SIZE_PX.end()
        )))
    }
}

fn no_data(title: &str) -> ReportError {
    ReportError::NoFiniteData {
        title: title.to_string(),
    }
}

/// Everything needed to draw one chart on some drawing area.
struct ChartSpec<'a> {
    caption: &'a str,
    caption_px: u32,
    x_label: &'a str,
    y_label: &'a str,
    series: &'a [Series],
    x_range: Range<f64>,
    y_range: Range<f64>,
    dashed_after_first: bool,
    equal_aspect: bool,
}

/// A whole figure: one chart, or a title over stacked charts.
enum Figure<'a> {
    Single(ChartSpec<'a>),
    Stacked { title: &'a str, charts: Vec<ChartSpec<'a>> },
}

/// `stem` with `.ext` appended (not replacing: "fig.9" → "fig.9.svg").
fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `fig` into `<stem>.svg` and `<stem>.png`, each through a temporary file.
fn write_both(stem: &Path, size: (u32, u32), fig: &Figure<'_>) -> Result<(), ReportError> {
    ensure_fonts()?;
    let svg = with_suffix(stem, "svg");
    write_atomically(&svg, |tmp| {
        let root = SVGBackend::new(tmp, size).into_drawing_area();
        draw_figure(&root, fig)
            .and_then(|()| root.present().map_err(msg))
            .map_err(|message| plot_err(&svg, message))
    })?;
    let png = with_suffix(stem, "png");
    write_atomically(&png, |tmp| {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        draw_figure(&root, fig)
            .and_then(|()| root.present().map_err(msg))
            .map_err(|message| plot_err(&png, message))
    })
}

fn plot_err(path: &Path, message: String) -> ReportError {
    ReportError::Plot {
        path: path.to_path_buf(),
        message,
    }
}

fn msg<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure<'_>) -> Result<(), String> {
    root.fill(&WHITE).map_err(msg)?;
    match fig {
        Figure::Single(chart) => draw_chart(root, chart, None),
        Figure::Stacked { title, charts } => {
            let body = root.titled(title, (FONT, CAPTION_PX)).map_err(msg)?;
            let areas = body.split_evenly((charts.len(), 1));
            // The panels share one x axis: if any panel widens x to make room for its
            // legend, all of them take the widest x so that their time axes line up.
            let mut x_end = f64::NEG_INFINITY;
            for (area, chart) in areas.iter().zip(charts) {
                let layout = ChartLayout::of(area, chart)?;
                x_end = x_end.max(chart_ranges(chart, &layout, None).0.end);
            }
            for (area, chart) in areas.iter().zip(charts) {
                draw_chart(area, chart, Some(x_end))?;
            }
            Ok(())
        }
    }
}

/// Outer margin around each chart (px).
const MARGIN_PX: u32 = 14;
/// Width of the y tick labels and y description (px).
const Y_LABEL_AREA_PX: u32 = 92;

/// Height of the x tick labels, plus the x description when there is one (px).
fn x_label_area_px(spec: &ChartSpec<'_>) -> u32 {
    if spec.x_label.is_empty() {
        32
    } else {
        56
    }
}

/// A chart's drawing area after margin and caption, with the pixel sizes that the
/// ranges and the legend corner depend on.
struct ChartLayout<DB: DrawingBackend> {
    body: DrawingArea<DB, Shift>,
    x_area: u32,
    plot_px: (u32, u32),
    legend_px: (u32, u32),
}

impl<DB: DrawingBackend> ChartLayout<DB> {
    /// The same layout as ChartBuilder's margin + caption, done by hand so that the
    /// plotting area's pixel size is known before the ranges are chosen.
    fn of(area: &DrawingArea<DB, Shift>, spec: &ChartSpec<'_>) -> Result<Self, String> {
        let body = area.margin(MARGIN_PX, MARGIN_PX, MARGIN_PX, MARGIN_PX);
        let body = if spec.caption.is_empty() {
            body
        } else {
            body.titled(spec.caption, (FONT, spec.caption_px)).map_err(msg)?
        };
        let (bw, bh) = body.dim_in_pixel();
        let x_area = x_label_area_px(spec);
        let plot_px = (bw.saturating_sub(Y_LABEL_AREA_PX), bh.saturating_sub(x_area));
        let legend_px = legend_box_px(&body, spec.series)?;
        Ok(ChartLayout {
            body,
            x_area,
            plot_px,
            legend_px,
        })
    }
}

/// Draws one chart; `x_end` widens its x range to at least that end (shared axes).
fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    spec: &ChartSpec<'_>,
    x_end: Option<f64>,
) -> Result<(), String> {
    let layout = ChartLayout::of(area, spec)?;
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

/// Final ranges and legend corner: equal aspect first (if asked), then a legend corner
/// free of data (possibly by extending y upwards or x to the right), then equal aspect
/// again, which can then only widen the ranges and so keeps the legend clear.
fn chart_ranges<DB: DrawingBackend>(
    spec: &ChartSpec<'_>,
    layout: &ChartLayout<DB>,
    x_end: Option<f64>,
) -> (Range<f64>, Range<f64>, SeriesLabelPosition) {
    let (plot_px, legend_px) = (layout.plot_px, layout.legend_px);
    let (mut x, mut y) = (spec.x_range.clone(), spec.y_range.clone());
    if let Some(end) = x_end {
        x.end = x.end.max(end);
    }
    if spec.equal_aspect {
        (x, y) = equal_aspect(x, y, plot_px);
    }
    let frac = (
        f64::from(legend_px.0) / f64::from(plot_px.0.max(1)),
        f64::from(legend_px.1) / f64::from(plot_px.1.max(1)),
    );
    let (corner, x2, y2) = legend_placement(spec.series, &x, &y, frac);
    (x, y) = (x2, y2);
    if spec.equal_aspect {
        (x, y) = equal_aspect(x, y, plot_px);
    }
    (x, y, corner)
}

/// Legend layout constants, as passed to plotters' series-label style.
const LEGEND_MARGIN_PX: u32 = 8;
const LEGEND_SWATCH_PX: u32 = 34;
/// plotters puts the legend box this far from the plotting area's edges.
const LEGEND_OFFSET_PX: u32 = 5;

/// The legend box's size in pixels, including its offset from the plot edges (mirrors
/// plotters' `SeriesLabelStyle::draw`: widest label + swatch + margins; lines at
/// 1.25 × font size).
fn legend_box_px<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, series: &[Series]) -> Result<(u32, u32), String> {
    if series.is_empty() {
        return Ok((0, 0));
    }
    let style = TextStyle::from((FONT, LEGEND_PX).into_font());
    let mut w = 0;
    for s in series {
        // Label text as drawn: see draw_series.
        let label = legend_label(s);
        w = w.max(area.estimate_text_size(&label, &style).map_err(msg)?.0);
    }
    let lines = series.len() as f64;
    let h = (1.25 * f64::from(LEGEND_PX) * lines).ceil() as u32;
    let pad = 2 * LEGEND_MARGIN_PX + LEGEND_OFFSET_PX + 2;
    Ok((w + LEGEND_SWATCH_PX + pad, h + pad))
}

/// The legend text of a series: its name, flagged when it has nothing to draw.
fn legend_label(s: &Series) -> String {
    if s.points.iter().any(is_finite_point) {
        s.name.clone()
    } else {
        format!("{} (no finite data)", s.name)
    }
}

/// Draws one series as lines broken at non-finite points (isolated finite points get a
/// dot), with a single legend entry.
fn draw_series<DB: DrawingBackend>(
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

/// Axis-aligned bounds of finite data: (min, max) in x and in y.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
}

fn is_finite_point(&(x, y): &(f64, f64)) -> bool {
    x.is_finite() && y.is_finite()
}

/// The bounds of all finite points of `series`, or `None` if there is none.
fn bounds_of<'a>(series: impl Iterator<Item = &'a Series>) -> Option<Bounds> {
    series
        .flat_map(|s| s.points.iter())
        .filter(|p| is_finite_point(p))
        .fold(None, |acc: Option<Bounds>, &(x, y)| {
            Some(match acc {
                None => Bounds { x: (x, x), y: (y, y) },
                Some(b) => Bounds {
                    x: (b.x.0.min(x), b.x.1.max(x)),
                    y: (b.y.0.min(y), b.y.1.max(y)),
                },
            })
        })
}

/// A plotting range for data in [lo, hi]: 5 % padding on each side; a (nearly) constant
/// value c gets ±10 % of |c| (±1 for c = 0) so the range never has zero width.
fn padded((lo, hi): (f64, f64)) -> Range<f64> {
    let span = hi - lo;
    let scale = lo.abs().max(hi.abs());
    // Inputs are finite (see bounds_of), so span is never NaN.
    let (a, b) = if span <= 1e-9 * scale {
        let mid = 0.5 * (lo + hi);
        let half = if scale > 0.0 { 0.1 * scale } else { 1.0 };
        (mid - half, mid + half)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
    };
    if a.is_finite() && b.is_finite() {
        a..b
    } else {
        // Padding overflowed (data near f64::MAX): draw the unpadded range.
        lo..hi
    }
}

/// Expands the shorter range about its centre so that one unit spans as many pixels in
/// x as in y on a plotting area of `px` = (width, height) pixels.
fn equal_aspect(x: Range<f64>, y: Range<f64>, px: (u32, u32)) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
    let per_px = ((x.end - x.start) / w).max((y.end - y.start) / h);
    let around = |r: &Range<f64>, n: f64| {
        let mid = 0.5 * (r.start + r.end);
        (mid - 0.5 * per_px * n)..(mid + 0.5 * per_px * n)
    };
    (around(&x, w), around(&y, h))
}

/// Splits points into maximal runs of consecutive finite points.
fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !is_finite_point(p))
        .filter(|run| !run.is_empty())
        .map(<[(f64, f64)]>::to_vec)
        .collect()
}

/// Where the legend goes, and the x and y ranges that keep it clear of the data.
///
/// `frac` is the legend box's size as a fraction of the plotting area (width, height).
/// The first corner (upper right, upper left, lower right, lower left) whose box holds
/// no point and no line of any series is taken as is. If every corner is busy, y is
/// extended upwards so that the data end below the box, and the legend goes upper
/// right. A box taller than half the plot (a long legend on a short panel) would
/// squeeze the data too much that way, so x is extended to the right instead, giving
/// the legend a margin of its own; only a box wider than half the plot too takes the
/// least busy corner.
fn legend_placement(
    series: &[Series],
    x: &Range<f64>,
    y: &Range<f64>,
    frac: (f64, f64),
) -> (SeriesLabelPosition, Range<f64>, Range<f64>) {
    use SeriesLabelPosition::{LowerLeft, LowerRight, UpperLeft, UpperRight};
    let (bw, bh) = frac;
    let corners = [
        (UpperRight, true, true),
        (UpperLeft, false, true),
        (LowerRight, true, false),
        (LowerLeft, false, false),
    ];
    let mut counts = corners.map(|(pos, right, top)| {
        let inside = |(px, py): (f64, f64)| {
            let fx = (px - x.start) / (x.end - x.start);
            let fy = (py - y.start) / (y.end - y.start);
            let in_x = if right { fx >= 1.0 - bw } else { fx <= bw };
            let in_y = if top { fy >= 1.0 - bh } else { fy <= bh };
            in_x && in_y
        };
        (points_inside(series, inside), pos)
    });
    counts.sort_by_key(|(n, _)| *n); // stable: ties keep the corner order above
    let [(least, pos), ..] = counts;
    if least == 0 {
        return (pos, x.clone(), y.clone());
    }
    if bh < 0.5 {
        // Data top stays at or below the old y.end, which must sit at the box's bottom
        // edge: end' − bh (end' − start) = end.
        let end = (y.end - bh * y.start) / (1.0 - bh);
        return (UpperRight, x.clone(), y.start..end);
    }
    if bw < 0.5 {
        // The same in x: the old x.end sits at the box's left edge.
        let end = (x.end - bw * x.start) / (1.0 - bw);
        return (UpperRight, x.start..end, y.clone());
    }
    (pos, x.clone(), y.clone())
}

/// How many points of `series`, and of 7 points interpolated along each segment
/// between consecutive finite points (so that a sparse line crossing the box counts),
/// satisfy `inside`.
fn points_inside(series: &[Series], inside: impl Fn((f64, f64)) -> bool) -> usize {
    const STEPS: usize = 8;
    let mut n = 0;
    for s in series {
        for run in finite_runs(&s.points) {
            n += usize::from(inside(run[0]));
            for w in run.windows(2) {
                let ((x0, y0), (x1, y1)) = (w[0], w[1]);
                n += (1..=STEPS)
                    .map(|k| k as f64 / STEPS as f64)
                    .filter(|&f| inside((x0 + f * (x1 - x0), y0 + f * (y1 - y0))))
                    .count();
            }
        }
    }
    n
}

/// Tick label text: plain with up to 4 decimals (trailing zeros cut) for moderate
/// magnitudes, scientific for very large or very small ones.
fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".to_string()
    } else if !(1e-3..1e6).contains(&a) {
        format!("{v:.2e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".to_string()
        } else {
            s.to_string()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(name: &str, amp: f64, n: usize) -> Series {
        let pts = (0..n)
            .map(|i| {
                let t = 10.0 * i as f64 / (n - 1) as f64;
                (t, amp * (std::f64::consts::PI * t / 5.0).sin())
            })
            .collect();
        Series::new(name, pts)
    }

    fn png_size(path: &Path) -> u64 {
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
    }

    #[test]
    fn line_plot_writes_svg_and_png() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("fig14_vehicle_force");
        let mut broken = sine("Model 1 (N)", 2.0e4, 200);
        broken.points[50].1 = f64::NAN;
        broken.points[120].0 = f64::INFINITY;
        let series = vec![sine("reference", 3.0e4, 200), broken, Series::new("empty", vec![])];
        line_plot(&stem, "Vehicle driving force", "t (s)", "F_vehicle (N)", &series).unwrap();
        let svg = std::fs::read_to_string(with_suffix(&stem, "svg")).unwrap();
        assert!(svg.contains("F_vehicle (N)") && svg.contains("reference"));
        assert!(svg.contains("empty (no finite data)"));
        let png = with_suffix(&stem, "png");
        assert!(png_size(&png) > 1000);
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // Only the two figures are left: no temporary files.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn silly_sizes_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let s = [sine("s", 1.0, 10)];
        let opts = PlotOptions {
            width: 0,
            ..PlotOptions::default()
        };
        let err = line_plot_with(&dir.path().join("z"), "t", "x", "y", &s, &opts).unwrap_err();
        assert!(matches!(err, ReportError::InvalidInput(_)), "{err}");
    }

    #[test]
    fn constant_series_plots() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("const");
        let s = Series::new("c", vec![(0.0, 5.0), (1.0, 5.0), (2.0, 5.0)]);
        line_plot(&stem, "constant", "t (s)", "y (m)", &[s]).unwrap();
        let zero = Series::new("z", vec![(1.0, 0.0)]);
        line_plot(&stem, "single zero point", "t (s)", "y (m)", &[zero]).unwrap();
        assert!(png_size(&with_suffix(&stem, "png")) > 0);
    }

    #[test]
    fn all_non_finite_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("nan");
        let s = Series::new("nan", vec![(f64::NAN, 1.0), (0.0, f64::INFINITY)]);
        let err = line_plot(&stem, "nothing", "t (s)", "y", &[s]).unwrap_err();
        assert!(matches!(err, ReportError::NoFiniteData { .. }), "{err}");
        assert!(line_plot(&stem, "no series", "t", "y", &[]).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn multi_panel_and_xy_plots_write_files() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("fig9_acc");
        let panels = vec![
            Panel {
                title: "vehicle body".into(),
                y_label: "a_sv (m/s²)".into(),
                series: vec![sine("s_v", 0.3, 100)],
            },
            Panel {
                title: "lift cylinder".into(),
                y_label: "a_lift (m/s²)".into(),
                series: vec![sine("l_lift", 0.02, 100)],
            },
            Panel {
                title: "tilt cylinder".into(),
                y_label: "a_tilt (m/s²)".into(),
                series: vec![sine("l_tilt", 1e-4, 100)],
            },
        ];
        multi_panel_plot(&stem, "Fig. 9 accelerations", "t (s)", &panels).unwrap();
        assert!(png_size(&with_suffix(&stem, "png")) > 1000);
        assert!(multi_panel_plot(&stem, "none", "t", &[]).is_err());

        let stem = dir.path().join("fig10_path");
        let planned: Vec<(f64, f64)> = (0..=400)
            .map(|i| {
                let th = 1.5 * std::f64::consts::PI - 2.0 * std::f64::consts::PI * i as f64 / 400.0;
                let r = 1.0 - th.sin();
                (r * th.cos() + 3.0, r * th.sin() + 2.0)
            })
            .collect();
        let calc: Vec<(f64, f64)> = planned.iter().map(|&(x, y)| (x + 1e-4, y)).collect();
        let series = [Series::new("planned", planned), Series::new("calculated", calc)];
        xy_plot(&stem, "Fig. 10 tip path", "x0 (m)", "y0 (m)", &series, true).unwrap();
        assert!(png_size(&with_suffix(&stem, "png")) > 1000);
        assert!(std::fs::metadata(with_suffix(&stem, "svg")).is_ok());
    }

    #[test]
    fn padded_ranges_are_never_degenerate() {
        assert_eq!(padded((0.0, 10.0)), -0.5..10.5);
        assert_eq!(padded((5.0, 5.0)), 4.5..5.5);
        assert_eq!(padded((-2.0, -2.0)), -2.2..-1.8);
        assert_eq!(padded((0.0, 0.0)), -1.0..1.0);
        let r = padded((1e-7, 1e-7));
        assert!(r.end > r.start);
        let r = padded((-f64::MAX, f64::MAX));
        assert!(r.start.is_finite() && r.end.is_finite());
    }

    #[test]
    fn equal_aspect_has_equal_units_per_pixel() {
        let (x, y) = equal_aspect(0.0..4.0, 0.0..1.0, (800, 400));
        let ux = (x.end - x.start) / 800.0;
        let uy = (y.end - y.start) / 400.0;
        assert!((ux - uy).abs() < 1e-15);
        assert_eq!(x, 0.0..4.0);
        assert!((y.start + 0.5).abs() < 1e-12 && (y.end - 1.5).abs() < 1e-12);
    }

    #[test]
    fn finite_runs_break_at_nan() {
        let pts = [
            (0.0, 1.0),
            (1.0, f64::NAN),
            (2.0, 2.0),
            (3.0, 3.0),
            (f64::INFINITY, 0.0),
        ];
        assert_eq!(finite_runs(&pts), vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
    }

    #[test]
    fn bounds_skip_non_finite() {
        let s = Series::new(
            "s",
            vec![(f64::NAN, 9.0), (1.0, -2.0), (3.0, 4.0), (2.0, f64::INFINITY)],
        );
        let b = bounds_of(std::iter::once(&s)).unwrap();
        assert_eq!(
            b,
            Bounds {
                x: (1.0, 3.0),
                y: (-2.0, 4.0)
            }
        );
    }

    #[test]
    fn legend_takes_a_free_corner() {
        // A line rising from (0, 6) to (10, 10): upper right is busy, upper left (box
        // y ≥ 8 for x ≤ 3, where the line is below 7.2) is free.
        let s = Series::new("s", (0..=10).map(|i| (i as f64, 6.0 + 0.4 * i as f64)).collect());
        let (pos, x, y) = legend_placement(&[s], &(0.0..10.0), &(0.0..10.0), (0.3, 0.2));
        assert!(matches!(pos, SeriesLabelPosition::UpperLeft));
        assert_eq!((x, y), (0.0..10.0, 0.0..10.0));
        // A flat line across the top: both upper corners busy, lower right is next.
        let s = Series::new("s", vec![(0.0, 9.0), (10.0, 9.0)]);
        let (pos, _, _) = legend_placement(&[s], &(0.0..10.0), &(0.0..10.0), (0.3, 0.2));
        assert!(matches!(pos, SeriesLabelPosition::LowerRight));
    }

    #[test]
    fn legend_sees_sparse_lines_and_makes_room_above() {
        // Two points only, one line across the whole plot at mid height, and one along
        // the bottom: no corner is free, so y is extended above the data.
        let mid = Series::new("mid", vec![(0.0, 9.0), (10.0, 9.0)]);
        let low = Series::new("low", vec![(0.0, 1.0), (10.0, 1.0)]);
        let (pos, x, y) = legend_placement(&[mid, low], &(0.0..10.0), &(0.0..10.0), (0.3, 0.2));
        assert!(matches!(pos, SeriesLabelPosition::UpperRight));
        assert_eq!(x, 0.0..10.0);
        // The old top (10) is now the legend box's lower edge.
        assert!((y.end - 12.5).abs() < 1e-12 && y.start == 0.0);
        assert!(((10.0 - y.start) / (y.end - y.start) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn a_tall_legend_gets_a_margin_on_the_right() {
        // The same busy plot with a box 60 % of the height: x grows instead, so that
        // the old right end (10) is the box's left edge and no data lie under it.
        let mid = Series::new("mid", vec![(0.0, 9.0), (10.0, 9.0)]);
        let low = Series::new("low", vec![(0.0, 1.0), (10.0, 1.0)]);
        let (pos, x, y) = legend_placement(&[mid, low], &(0.0..10.0), &(0.0..10.0), (0.2, 0.6));
        assert!(matches!(pos, SeriesLabelPosition::UpperRight));
        assert_eq!(y, 0.0..10.0);
        assert!((x.end - 12.5).abs() < 1e-12 && x.start == 0.0);
        let box_left = x.end - 0.2 * (x.end - x.start);
        assert!((box_left - 10.0).abs() < 1e-12);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(2.5), "2.5");
        assert_eq!(fmt_tick(-50000.0), "-50000");
        assert_eq!(fmt_tick(0.30000000000000004), "0.3");
        assert_eq!(fmt_tick(1.5e-5), "1.50e-5");
        assert_eq!(fmt_tick(2.0e7), "2.00e7");
    }
}
