//! Figures with plotters, each written as both `<stem>.svg` and `<stem>.png`: line plots
//! (e.g. Figs. 11, 14–16), stacked panels sharing x (Fig. 9 accelerations, Fig. 13
//! forces) and an x–y plot with equal aspect (Fig. 10, planned vs calculated tip path).
//!
//! Text is drawn with Noto Sans embedded in the binary (crate `ttf-noto-sans`, registered
//! through plotters' `ab_glyph` feature), so PNGs render their labels on machines without
//! any system font or fontconfig. Non-finite points are skipped (the line is broken
//! there); a constant series gets a non-degenerate range around its value.

mod api;
mod layout;
mod legend;
mod render;
#[cfg(test)]
mod tests;

pub use api::{line_plot, line_plot_with, multi_panel_plot, xy_plot, Panel, PlotOptions, Series};
