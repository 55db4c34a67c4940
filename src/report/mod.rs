//! Report output: figures (SVG + PNG), CSV files, the paper's Table 1 layout and a small
//! markdown document builder. Generic utilities only; which data go into which figure of
//! Section 5 (Figs. 9–16, Table 1) is decided by the caller.
//!
//! Every file is written to a temporary sibling and renamed into place on success, so a
//! failed run never leaves a half-written file under the final name.

mod atomic;
pub mod csv_out;
pub mod markdown;
pub mod plot;
pub mod table;

use std::path::PathBuf;

use thiserror::Error;

pub use csv_out::{read_csv, write_csv};
pub use markdown::MarkdownDoc;
pub use plot::{line_plot, line_plot_with, multi_panel_plot, xy_plot, Panel, PlotOptions, Series};
pub use table::{
    error_stats, markdown_table, table1_markdown, table1_text, text_table, ErrorStats, TABLE1_FORCES,
};

/// Errors from writing report files.
#[derive(Debug, Error)]
pub enum ReportError {
    /// A filesystem operation failed.
    #[error("{action} `{}`: {source}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The csv crate failed to write or read a record.
    #[error("CSV `{}`: {source}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    /// A CSV cell is not a number.
    #[error("CSV `{}` line {line}: `{cell}` is not a number", path.display())]
    CsvParse { path: PathBuf, line: u64, cell: String },
    /// plotters failed to draw or encode a figure.
    #[error("plotting `{}`: {message}", path.display())]
    Plot { path: PathBuf, message: String },
    /// The embedded font could not be registered with plotters.
    #[error("the embedded font could not be loaded: {0}")]
    Font(String),
    /// Nothing finite to plot: every point of every series is NaN or infinite.
    #[error("figure `{title}` has no finite data point")]
    NoFiniteData { title: String },
    /// The caller passed inconsistent input (e.g. a row of the wrong length).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The output path was refused or its temporary file failed.
    #[error(transparent)]
    Output(#[from] crate::safe_output::OutputError),
}
