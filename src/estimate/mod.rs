//! From sensors to loads: the `estimate` and `weigh` commands and a
//! real-time [`StreamingEstimator`].
//!
//! A log of cylinder lengths, travel and cylinder forces (or chamber pressures)
//! goes through a Savitzky–Golay differentiator (unless the derivatives are
//! logged) and the generated Phi_d2 (Eq. 42) of one variant, row by row. The
//! column set, units, the filter, the edge rule, the uncertainty model and the
//! weighing rule are documented in `docs/estimate.md`.
//!
//! - [`EstimateArgs`] / [`run_estimate`]: `linkgen estimate`, CSV in, CSV out, streaming.
//! - [`WeighArgs`] / [`run_weigh`]: `linkgen weigh`, payload per lift phase.
//! - [`StreamingEstimator`]: one sample at a time, causal, allocation-free per sample.
//! - [`savgol`]: the filter coefficients and their noise covariance.
//! - `args`, `session`, `reader`, `writer`, `summary`, `run`: the `estimate`
//!   command's flags, resolved setup, log reader, output writer, printed summary and driver.
//! - [`columns`], `parquet_log`, `parquet_out`: logs stored by columns (Parquet files,
//!   Python arrays) and Parquet outputs; [`estimate_table`] runs `estimate` on a [`columns::Table`].
//! - [`despike`]: one-sample spikes in the logged channels, marked and left out of the fits.
//! - [`bandwidth`]: the window chosen per channel and row from the data, its bias bound, the noise estimate.
//! - [`compare`]: `estimate --compare`, other variants on the same rows from one kinematics pass per row.

// Numeric kernels index several arrays by one loop variable, and `!(x > y)`
// comparisons are deliberate: they are true for NaN.
#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::manual_is_multiple_of
)]

mod args;
pub mod bandwidth;
pub mod columns;
pub mod compare;
pub mod despike;
pub mod eval;
mod evaluator;
pub mod input;
pub mod kalman;
pub mod lanes;
pub(crate) mod lift_phase;
mod memo;
pub mod outcome;
pub mod output;
pub mod payload_column;
#[cfg(feature = "parquet")]
mod parquet_log;
#[cfg(feature = "parquet")]
mod parquet_out;
pub mod pipeline;
mod reader;
mod run;
pub mod sanity;
pub mod savgol;
mod session;
pub mod streaming;
mod summary;
pub mod weigh;
pub mod weigh_body;
mod writer;

use std::path::PathBuf;

pub use args::{parse_angle, EstimateArgs, LogArgs, LogFormat};
pub use eval::{Conditioning, InputCovariance, Status, Strokes};
pub use input::Areas;
pub use outcome::{FailureTally, Shortfall};
pub use output::rejects_path;
pub use pipeline::{Bandwidth, NoiseSd};
pub use reader::ReadStats;
pub(crate) use reader::{process, Purpose};
pub use run::{estimate_table, run_estimate, EstimateColumns};
pub(crate) use session::{default_spec_path, Session};
pub use streaming::{Output, Sample, StreamingConfig, StreamingEstimator};
pub use summary::{Spans, StatusCounts, Summary};
pub use weigh::{run_weigh, Cycle, WeighArgs, WeighSummary};
pub use weigh_body::{BodyFit, Method, PayloadModel};

/// Why `estimate` or `weigh` failed. Every message names the file and, for bad
/// input, the line (1-based, the header is line 1) and the column.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    #[error(transparent)]
    Spec(#[from] linkgen_spec::SpecError),
    #[error("no compiled linkage is named `{stem}` (the spec file's stem, from `{}`); compiled: {available}", path.display())]
    LinkageNotCompiled {
        stem: String,
        path: PathBuf,
        available: String,
    },
    #[error("`{}` names no exact variant ([comparison] exact): pass --variant", path.display())]
    NoExactVariant { path: PathBuf },
    #[error("linkage `{linkage}` has no variant `{name}`; variants: {available}")]
    UnknownVariant {
        linkage: String,
        name: String,
        available: String,
    },
    #[error("{0}")]
    Args(String),
    #[error(transparent)]
    Io(#[from] crate::safe_output::IoError),
    #[error("`{}`: {source}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("`{}` is empty: expected a header line naming the columns (t, s_v or v_vehicle, l_lift, l_tilt, f_lift and f_tilt or the four pressures; see docs/estimate.md)", path.display())]
    Empty { path: PathBuf },
    #[error("`{}` has a header but no data rows", path.display())]
    NoRows { path: PathBuf },
    #[error("`{}`: missing column(s): {}{}; columns present: {}", path.display(), missing.join(", "), detail.as_deref().map(|d| format!(" ({d})")).unwrap_or_default(), present.join(", "))]
    MissingColumns {
        path: PathBuf,
        missing: Vec<String>,
        present: Vec<String>,
        detail: Option<String>,
    },
    #[error("`{}` {at} {line}, column `{column}`: `{value}` is not a finite number", path.display())]
    BadCell {
        path: PathBuf,
        /// `line` of a CSV file (the header is line 1), `row` of a table (from 1).
        at: input::Locus,
        line: u64,
        column: String,
        value: String,
    },
    #[error("`{}` {at} {line}: time goes backwards or repeats: t = {t} after t = {prev_t} on {at} {prev_line}", path.display())]
    TimeBackwards {
        path: PathBuf,
        at: input::Locus,
        line: u64,
        t: f64,
        prev_t: f64,
        prev_line: u64,
    },
    #[error("`{}` line {line}: {found} fields, but the header has {expected}", path.display())]
    FieldCount {
        path: PathBuf,
        line: u64,
        found: usize,
        expected: usize,
    },
    #[error("`{}` line {line}: the last line has {found} of {expected} fields and no newline at its end: the file looks cut short (still being written, or truncated)", path.display())]
    Truncated {
        path: PathBuf,
        line: u64,
        found: usize,
        expected: usize,
    },
    #[error("`{}` line 1: column `{column}` appears twice (columns {first} and {second}); rename or drop one", path.display())]
    DuplicateColumn {
        path: PathBuf,
        column: String,
        first: usize,
        second: usize,
    },
    #[error("`{}`: {hint}", path.display())]
    Units { path: PathBuf, hint: String },
    #[error("`{}`: column `{column}` holds {found}, not numbers (float or integer)", path.display())]
    ColumnType {
        path: PathBuf,
        column: String,
        found: String,
    },
    #[error("`{}`: Parquet: {reason}", path.display())]
    Parquet { path: PathBuf, reason: String },
    #[error(transparent)]
    Output(#[from] crate::safe_output::OutputError),
}
