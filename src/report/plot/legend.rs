//! Where the legend goes: its box size as plotters draws it, and the corner that keeps
//! it clear of the data (or the range extension that makes room for it).

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::api::Series;
use super::layout::is_finite_point;
use super::render::{finite_runs, msg, FONT, LEGEND_PX};

/// Legend layout constants, as passed to plotters' series-label style.
pub(super) const LEGEND_MARGIN_PX: u32 = 8;
pub(super) const LEGEND_SWATCH_PX: u32 = 34;
/// plotters puts the legend box this far from the plotting area's edges.
pub(super) const LEGEND_OFFSET_PX: u32 = 5;

/// The legend box's size in pixels, including its offset from the plot edges (mirrors
/// plotters' `SeriesLabelStyle::draw`: widest label + swatch + margins; lines at
/// 1.25 × font size).
pub(super) fn legend_box_px<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Series],
) -> Result<(u32, u32), String> {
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
pub(super) fn legend_label(s: &Series) -> String {
    if s.points.iter().any(is_finite_point) {
        s.name.clone()
    } else {
        format!("{} (no finite data)", s.name)
    }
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
pub(super) fn legend_placement(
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
pub(super) fn points_inside(series: &[Series], inside: impl Fn((f64, f64)) -> bool) -> usize {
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
