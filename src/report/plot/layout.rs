//! A chart's geometry before drawing: margins and label areas, the data bounds, padded
//! and equal-aspect ranges, and the tick-label format.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::api::Series;
use super::legend::{legend_box_px, legend_placement};
use super::render::{msg, ChartSpec, FONT};

/// Outer margin around each chart (px).
pub(super) const MARGIN_PX: u32 = 14;
/// Width of the y tick labels and y description (px).
pub(super) const Y_LABEL_AREA_PX: u32 = 92;

/// Height of the x tick labels, plus the x description when there is one (px).
pub(super) fn x_label_area_px(spec: &ChartSpec<'_>) -> u32 {
    if spec.x_label.is_empty() {
        32
    } else {
        56
    }
}

/// A chart's drawing area after margin and caption, with the pixel sizes that the
/// ranges and the legend corner depend on.
pub(super) struct ChartLayout<DB: DrawingBackend> {
    pub(super) body: DrawingArea<DB, Shift>,
    pub(super) x_area: u32,
    pub(super) plot_px: (u32, u32),
    pub(super) legend_px: (u32, u32),
}

impl<DB: DrawingBackend> ChartLayout<DB> {
    /// The same layout as ChartBuilder's margin + caption, done by hand so that the
    /// plotting area's pixel size is known before the ranges are chosen.
    pub(super) fn of(area: &DrawingArea<DB, Shift>, spec: &ChartSpec<'_>) -> Result<Self, String> {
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

/// Final ranges and legend corner: equal aspect first (if asked), then a legend corner
/// free of data (possibly by extending y upwards or x to the right), then equal aspect
/// again, which can then only widen the ranges and so keeps the legend clear.
pub(super) fn chart_ranges<DB: DrawingBackend>(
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

/// Axis-aligned bounds of finite data: (min, max) in x and in y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Bounds {
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
}

pub(super) fn is_finite_point(&(x, y): &(f64, f64)) -> bool {
    x.is_finite() && y.is_finite()
}

/// The bounds of all finite points of `series`, or `None` if there is none.
pub(super) fn bounds_of<'a>(series: impl Iterator<Item = &'a Series>) -> Option<Bounds> {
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
pub(super) fn padded((lo, hi): (f64, f64)) -> Range<f64> {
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
pub(super) fn equal_aspect(x: Range<f64>, y: Range<f64>, px: (u32, u32)) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
    let per_px = ((x.end - x.start) / w).max((y.end - y.start) / h);
    let around = |r: &Range<f64>, n: f64| {
        let mid = 0.5 * (r.start + r.end);
        (mid - 0.5 * per_px * n)..(mid + 0.5 * per_px * n)
    };
    (around(&x, w), around(&y, h))
}

/// Tick label text: plain with up to 4 decimals (trailing zeros cut) for moderate
/// magnitudes, scientific for very large or very small ones.
pub(super) fn fmt_tick(v: f64) -> String {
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
