//! [`run_estimate`]: `linkgen estimate` end to end, four threads (reading and
//! parsing; the despike stage and the filter; Phi_d2, κ and the statuses;
//! formatting and writing; with `--threads 1` the middle two share one);
//! [`estimate_table`]: the same on columns in memory, into columns. Either one
//! evaluates the `--compare` variants in its sink ([`Comparison`]).

use std::time::Instant;

use super::outcome::{self, FailureTally};
use super::output::{rejects_path, with_outputs};
use super::columns::Table;
use super::compare::Comparison;
use super::reader::{process, process_table, wants_sd, Purpose, ReadStats};
pub use super::writer::EstimateColumns;
use super::writer::{open_writer, write_output, ChannelSink, ColumnRows, OutBatch, RowWriter};
use super::{EstimateArgs, EstimateError, LogArgs, Session, Summary};

/// `linkgen estimate`: reads `--input` row by row, writes `--output` (via a
/// temporary file renamed on success), and with `--keep-going` the rejects file.
/// Four threads: reading and parsing, the filter, Phi_d2, formatting and writing
/// (the filter and Phi_d2 share one with `--threads 1`).
pub fn run_estimate(args: &EstimateArgs) -> Result<Summary, EstimateError> {
    let start = Instant::now();
    let log = &args.log_args();
    let s = Session::new(log)?;
    let compare = comparison(&s, log)?;
    let with_sd = wants_sd(log);
    let inputs = [log.input.as_path(), s.spec_path.as_path()];
    let ((mut read, rows, status, failures, spans, compared), stale) =
        with_outputs(&args.output, &inputs, log.keep_going, |dest, rejects| {
            let out = open_writer(dest, with_sd, &compare.column_names())?;
            estimate_into(out, &compare, |sink| process(&s, log, Purpose::Loads, sink, rejects))
        })?;
    read.notes.extend(stale);
    Ok(Summary {
        input: log.input.clone(),
        output: args.output.clone(),
        rejects: log.keep_going.then(|| rejects_path(&args.output)),
        linkage: s.linkage.name().into(),
        variant: s.variant.name().into(),
        read,
        rows_written: rows,
        status,
        with_sd,
        bandwidth: s.bandwidth,
        ill_conditioned: spans,
        seconds: start.elapsed().as_secs_f64(),
        failures,
        max_failed_share: log.max_failed_share,
        compared,
    })
}

/// The `--compare` variants of the session's linkage (with its params file).
fn comparison(s: &Session, log: &LogArgs) -> Result<Comparison, EstimateError> {
    if log.compare.is_empty() {
        return Ok(Comparison::default());
    }
    Comparison::from_flag(s.linkage, &log.compare, s.variant.name(), log.params.as_deref())
}

/// What [`estimate_into`] returns: the read, rows written, statuses, failures,
/// spans, and the compared variants' differences from the primary.
type Written = (
    ReadStats,
    u64,
    super::StatusCounts,
    FailureTally,
    super::Spans,
    Vec<super::compare::Difference>,
);

/// Runs `read` (the reader and the engine, on this thread) into `out` on a
/// writer thread; the sink evaluates `compare`'s variants on each row.
fn estimate_into(
    out: Box<dyn RowWriter>,
    compare: &Comparison,
    read: impl FnOnce(&mut dyn super::pipeline::Sink) -> Result<ReadStats, EstimateError>,
) -> Result<Written, EstimateError> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<OutBatch>(4);
    let names = compare.names();
    let names = &names;
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || write_output(out, rx, names));
        let mut sink = ChannelSink::new(tx, compare.clone());
        let mut tally = outcome::TallySink {
            inner: &mut sink,
            tally: FailureTally::default(),
        };
        let read = read(&mut tally).and_then(|r| {
            let failures = std::mem::take(&mut tally.tally);
            sink.send()?;
            Ok((r, failures))
        });
        drop(sink);
        let written = writer
            .join()
            .map_err(|_| EstimateError::Args("the writer thread panicked".into()))?;
        match (read, written) {
            (_, Err(e)) => Err(e),
            (Err(e), _) => Err(e),
            (Ok((read, failures)), Ok((rows, counts, spans, diffs))) => Ok((read, rows, counts, failures, spans, diffs)),
        }
    })
}

/// `estimate` on a table (the Python binding's columns): the CLI's reader
/// checks, filter, conditioning, σ and statuses, into columns. `log.input`
/// names the table in messages; `spec` is the parsed spec and its path when it
/// does not come from `log.spec`. With `log.keep_going` unset, as there is no
/// rejects file, a bad cell is an error.
pub fn estimate_table(
    log: &LogArgs,
    table: &mut dyn Table,
    spec: Option<(&linkgen_spec::Spec, &std::path::Path)>,
) -> Result<(EstimateColumns, ReadStats), EstimateError> {
    if log.keep_going {
        return Err(EstimateError::Args("keep_going needs a rejects file: use the CLI".into()));
    }
    let s = match spec {
        Some((spec, path)) => Session::from_spec(log, spec, path.into())?,
        None => Session::new(log)?,
    };
    let compare = comparison(&s, log)?;
    let out = std::sync::Arc::new(std::sync::Mutex::new(EstimateColumns::default()));
    let rows = ColumnRows::new(wants_sd(log), &compare.column_names(), out.clone());
    let (read, ..) = estimate_into(Box::new(rows), &compare, |sink| {
        process_table(&s, log, table, None, Purpose::Loads, sink, None)
    })?;
    let columns = std::mem::take(&mut *out.lock().map_err(|_| EstimateError::Args("the output was poisoned".into()))?);
    Ok((columns, read))
}
