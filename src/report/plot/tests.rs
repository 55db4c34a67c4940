//! Checks of the figures written and of the layout rules (ranges, legend corner, ticks).

use std::path::Path;

use plotters::prelude::*;

use super::super::ReportError;
use super::api::{line_plot, line_plot_with, multi_panel_plot, xy_plot, Panel, PlotOptions, Series};
use super::layout::{bounds_of, equal_aspect, fmt_tick, padded, Bounds};
use super::legend::legend_placement;
use super::render::{finite_runs, with_suffix, PALETTE};

fn sine(name: &str, amp: f64, n: usize) -> Series {
    let pts = (0..n)
        .map(|i| {
            let t = 10.0 * i as f64 / (n - 1) as f64;
            (t, amp * (std::f64::consts::PI * t / 5.0).sin())
        })
        .collect();
    Series::new(name, pts)
}

/// How many of the palette's colours, in order from the first, the SVG strokes with:
/// the number of series drawn (each series takes the next colour, see render::colour).
fn series_drawn(svg: &str) -> usize {
    let svg = svg.to_ascii_lowercase();
    PALETTE
        .iter()
        .take_while(|c| svg.contains(&format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)))
        .count()
}

/// The number of `<text>` elements whose content is exactly `label` (plotters writes
/// the text on a line of its own between the tags).
fn text_count(svg: &str, label: &str) -> usize {
    svg.matches(&format!(">\n{label}\n</text>")).count()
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
    assert_eq!(text_count(&svg, "Vehicle driving force"), 1, "the title");
    assert_eq!(text_count(&svg, "t (s)"), 1, "the x label");
    assert_eq!(text_count(&svg, "F_vehicle (N)"), 1, "the y label");
    for legend in ["reference", "Model 1 (N)", "empty (no finite data)"] {
        assert_eq!(text_count(&svg, legend), 1, "legend entry {legend}");
    }
    assert_eq!(series_drawn(&svg), 3, "three series, three colours");
    let png = with_suffix(&stem, "png");
    assert!(png_size(&png) > 1000);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // Only the two figures are left: no temporary files.
    let left = std::fs::read_dir(dir.path()).unwrap().filter(|e| e.as_ref().unwrap().file_name() != crate::safe_output::LEDGER);
    assert_eq!(left.count(), 2);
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
    let svg = std::fs::read_to_string(with_suffix(&stem, "svg")).unwrap();
    assert_eq!(text_count(&svg, "Fig. 9 accelerations"), 1, "the figure title");
    // The panels share x: its label is drawn once, under the bottom panel.
    assert_eq!(text_count(&svg, "t (s)"), 1);
    for p in &panels {
        assert_eq!(text_count(&svg, &p.title), 1, "panel title {}", p.title);
        assert_eq!(text_count(&svg, &p.y_label), 1, "y label {}", p.y_label);
        assert_eq!(text_count(&svg, &p.series[0].name), 1, "legend {}", p.series[0].name);
    }
    // Each panel's one series takes the first colour: no second colour anywhere.
    assert_eq!(series_drawn(&svg), 1);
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
    let svg = std::fs::read_to_string(with_suffix(&stem, "svg")).unwrap();
    for label in ["Fig. 10 tip path", "x0 (m)", "y0 (m)", "planned", "calculated"] {
        assert_eq!(text_count(&svg, label), 1, "{label}");
    }
    assert_eq!(series_drawn(&svg), 2);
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

/// Two points only each: one line across the whole plot at mid height, one along the bottom.
fn busy_series() -> [Series; 2] {
    [
        Series::new("mid", vec![(0.0, 9.0), (10.0, 9.0)]),
        Series::new("low", vec![(0.0, 1.0), (10.0, 1.0)]),
    ]
}

#[test]
fn legend_sees_sparse_lines_and_makes_room_above() {
    // Two points only, one line across the whole plot at mid height, and one along
    // the bottom: no corner is free, so y is extended above the data.
    let (pos, x, y) = legend_placement(&busy_series(), &(0.0..10.0), &(0.0..10.0), (0.3, 0.2));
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
    let (pos, x, y) = legend_placement(&busy_series(), &(0.0..10.0), &(0.0..10.0), (0.2, 0.6));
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
