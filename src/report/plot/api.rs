//! The plotting API: the data types ([`Series`], [`Panel`], [`PlotOptions`]) and the
//! three figure kinds, each checked for size and data before anything is drawn.

use std::path::Path;

use super::super::ReportError;
use super::layout::{bounds_of, padded};
use super::render::{write_both, ChartSpec, Figure, CAPTION_PX, PANEL_CAPTION_PX};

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
pub(super) fn single_chart<'a>(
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
pub(super) const SIZE_PX: std::ops::RangeInclusive<u32> = 200..=8000;

pub(super) fn check_size(width: u32, height: u32) -> Result<(), ReportError> {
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

pub(super) fn no_data(title: &str) -> ReportError {
    ReportError::NoFiniteData {
        title: title.to_string(),
    }
}
