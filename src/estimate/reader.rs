//! The one log reader for `estimate`, `weigh` and `identify`: [`process`] opens
//! the CSV, checks its header and the flags against it, and streams checked rows
//! from a reader thread through the filter and Phi_d2 into a sink.

use std::fs::File;
use std::io::{BufReader, IsTerminal, Read};
use std::path::Path;
use std::sync::mpsc::Receiver;

use csv::ByteRecord;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::bandwidth::Ladder;
use super::kalman::Choice;
use super::eval::{self, Status};
use super::columns::Table;
use super::despike::{Despiker, Downstream};
use super::input::{self, Areas, CellError, Cells, Layout, Locus, RowDefaults, Travel};
#[cfg(feature = "parquet")]
use super::parquet_log::ParquetTable;
use super::output::Rejects;
use super::pipeline::{Engine, FilterConfig, FilterStats, Item, NoiseSd, Sink};
use super::sanity::{Evidence, Limits};
use super::{weigh, EstimateError, LogArgs, LogFormat, Session};

/// What reading a log found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadStats {
    /// Data lines read (excluding the header).
    pub lines: u64,
    /// Lines rejected (only with --keep-going).
    pub rejected: u64,
    /// Rows whose fit window was unevenly sampled (fit in actual times).
    pub uneven_windows: u64,
    /// Segments, the windows chosen and the noise used.
    pub filter: FilterStats,
    /// Derivative channels estimated by the filter (names), and the rest given.
    pub filtered: Vec<&'static str>,
    pub notes: Vec<String>,
    pub bytes: u64,
}

/// What the rows are read for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Purpose {
    /// `estimate` and `identify`: loads along φ_R, with Phi_d2's σ when asked.
    Loads,
    /// `weigh --method weight`: the load along gravity, with Phi_d2's σ.
    Weight,
    /// `weigh --method body`: along gravity; the sink propagates the noise through
    /// the regressor itself, so Phi_d2's Jacobian is not evaluated.
    Body,
}

/// Reads a log row by row into `sink`. The one reader for every command: a
/// CSV file or stdin, or a Parquet file ([`LogFormat::of`]).
pub(crate) fn process(
    s: &Session,
    args: &LogArgs,
    purpose: Purpose,
    sink: &mut dyn Sink,
    rejects: Option<&mut Rejects>,
) -> Result<ReadStats, EstimateError> {
    let path = &args.input;
    if LogFormat::of(path, args.format) == LogFormat::Parquet {
        if crate::safe_output::is_stdio(path) {
            return Err(EstimateError::Args(
                "a Parquet log cannot be read from stdin (its schema is at its end): give the file".into(),
            ));
        }
        #[cfg(feature = "parquet")]
        {
            let mut table = ParquetTable::open(path)?;
            let size = std::fs::metadata(path).map(|m| m.len()).ok();
            return process_table(s, args, &mut table, size, purpose, sink, rejects);
        }
        #[cfg(not(feature = "parquet"))]
        return Err(EstimateError::Args(
            "this build of linkgen reads no Parquet (built without the `parquet` feature)".into(),
        ));
    }
    let (source, size) = open_log(path)?;
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .buffer_capacity(1 << 16)
        .from_reader(Tail::new(BufReader::with_capacity(1 << 16, source)));
    let layout = read_layout(&mut rdr, path)?;
    let pb = progress_bar(size);
    let stats = process_rows(s, args, &layout, Locus::Line, purpose, sink, rejects, |ctx, tx| {
        read_lines(&mut rdr, ctx, pb.as_ref(), tx)
    });
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    Ok(ReadStats {
        bytes: size.unwrap_or(0),
        ..stats?
    })
}

/// [`process`] on a log stored by columns (a Parquet file, or columns from Python);
/// `bytes` is its size for the summary, if it is a file.
pub(crate) fn process_table(
    s: &Session,
    args: &LogArgs,
    table: &mut dyn Table,
    bytes: Option<u64>,
    purpose: Purpose,
    sink: &mut dyn Sink,
    rejects: Option<&mut Rejects>,
) -> Result<ReadStats, EstimateError> {
    let layout = check_layout(table.names(), &args.input)?;
    table.select(&layout.used_columns())?;
    let stats = process_rows(s, args, &layout, Locus::Row, purpose, sink, rejects, |ctx, tx| {
        read_table(table, ctx, tx)
    })?;
    Ok(ReadStats {
        bytes: bytes.unwrap_or(0),
        ..stats
    })
}

/// The source-independent part of a read: the flags against the layout, the
/// filter's set-up, the stream of checked rows from `read` (run on a reader
/// thread) through the engine, and the log-wide unit check.
#[allow(clippy::too_many_arguments)]
fn process_rows(
    s: &Session,
    args: &LogArgs,
    layout: &Layout,
    locus: Locus,
    purpose: Purpose,
    sink: &mut dyn Sink,
    rejects: Option<&mut Rejects>,
    read: impl FnOnce(&ReadCtx<'_>, &Batches) -> (u64, Evidence) + Send,
) -> Result<ReadStats, EstimateError> {
    let path = &args.input;
    let weigh_mode = purpose != Purpose::Loads;
    let mut notes = layout.notes.clone();
    let pressures = matches!(layout.forces, input::Forces::Pressures(_));
    check_noise_flags(args, pressures)?;
    let pressure_scale = if args.bar { 1e5 } else { 1.0 };
    let defaults = RowDefaults {
        phi0: args.phi0.unwrap_or(0.0),
        phi_r: default_phi_r(s, args, layout, weigh_mode, &mut notes)?,
        pressure_scale,
    };
    if layout.phi0.is_some() && args.phi0.is_some() {
        notes.push("--phi0 ignored: the log has a `phi0` column".into());
    }
    if args.bar && !pressures {
        notes.push("--bar ignored: the forces are logged (`f_lift`, `f_tilt`, in N), not pressures".into());
    }
    let cfg = FilterConfig {
        load_sd: purpose != Purpose::Body,
        ..filter_config(s, args, layout, pressure_scale, weigh_mode)
    };
    let filtered: Vec<&'static str> = ["s_v", "l_lift", "l_tilt"]
        .iter()
        .zip(cfg.given)
        .filter(|(_, g)| !g)
        .map(|(n, _)| *n)
        .collect();
    let mut engine = Engine::new(s.variant, s.strokes.clone(), cfg)?;
    let limits = Limits::new(&s.areas, &s.strokes, args.max_pressure, pressure_scale);
    let ctx = ReadCtx {
        path,
        locus,
        layout,
        areas: &s.areas,
        defaults,
        keep_going: rejects.is_some(),
        weigh_mode,
        limits: &limits,
    };
    let (lines, evidence, rejected) = stream(&ctx, read, &mut engine, args.filter_thread(), sink, rejects)?;
    if lines == 0 {
        return Err(EstimateError::NoRows { path: path.clone() });
    }
    if let Some(hint) = evidence.diagnose(&limits, &s.areas, args.bar) {
        return Err(EstimateError::Units {
            path: path.clone(),
            hint,
        });
    }
    Ok(ReadStats {
        lines,
        rejected,
        uneven_windows: engine.stats.uneven_windows,
        filter: engine.stats.clone(),
        filtered,
        notes,
        bytes: 0,
    })
}

/// The log's byte source and size; `-` is stdin, of unknown size (no progress bar).
fn open_log(path: &Path) -> Result<(Box<dyn Read + Send>, Option<u64>), EstimateError> {
    if crate::safe_output::is_stdio(path) {
        return Ok((Box::new(std::io::stdin()), None));
    }
    let file = File::open(path).map_err(crate::safe_output::IoError::on("opening", path))?;
    let size = file.metadata().map(|m| m.len()).unwrap_or(0);
    if size == 0 {
        return Err(EstimateError::Empty { path: path.into() });
    }
    Ok((Box::new(file), Some(size)))
}

/// The CSV header's column layout.
fn read_layout<R: Read>(rdr: &mut csv::Reader<R>, path: &Path) -> Result<Layout, EstimateError> {
    let headers = rdr.headers().map_err(|source| EstimateError::Csv {
        path: path.into(),
        source,
    })?;
    let names: Vec<&str> = headers.iter().collect();
    check_layout(&names, path)
}

/// The column layout of a header or a table: not empty, no duplicated name,
/// every needed column.
fn check_layout<S: AsRef<str>>(names: &[S], path: &Path) -> Result<Layout, EstimateError> {
    if names.iter().all(|h| h.as_ref().trim().is_empty()) {
        return Err(EstimateError::Empty { path: path.into() });
    }
    if let Some((column, first, second)) = input::duplicate_column(names) {
        return Err(EstimateError::DuplicateColumn {
            path: path.into(),
            column,
            first,
            second,
        });
    }
    Layout::from_headers(names).map_err(|e| EstimateError::MissingColumns {
        path: path.into(),
        missing: e.missing,
        present: e.present,
        detail: e.detail,
    })
}

/// A force noise flag must match the log's force columns.
fn check_noise_flags(args: &LogArgs, pressures: bool) -> Result<(), EstimateError> {
    if args.sigma_force.is_some() && pressures {
        return Err(EstimateError::Args(
            "--sigma-force applies to force columns; this log has pressures: use --sigma-pressure".into(),
        ));
    }
    if args.sigma_pressure.is_some() && !pressures {
        return Err(EstimateError::Args(
            "--sigma-pressure applies to pressure columns; this log has forces: use --sigma-force".into(),
        ));
    }
    Ok(())
}

/// φ_R for rows without a `phi_r` column: the flag, else the spec's `[load]`;
/// `weigh` replaces it per row by the direction of gravity.
fn default_phi_r(
    s: &Session,
    args: &LogArgs,
    layout: &Layout,
    weigh_mode: bool,
    notes: &mut Vec<String>,
) -> Result<f64, EstimateError> {
    if weigh_mode {
        if layout.phi_r.is_some() || args.phi_r.is_some() {
            notes.push("phi_r ignored: `weigh` takes the load along gravity".into());
        }
        return Ok(0.0);
    }
    match (layout.phi_r, args.phi_r, s.phi_r_default) {
        (Some(_), Some(_), _) => {
            notes.push("--phi-r ignored: the log has a `phi_r` column".into());
            Ok(0.0)
        }
        (Some(_), None, _) => Ok(0.0),
        (None, Some(v), _) | (None, None, Some(v)) => Ok(v),
        (None, None, None) => Err(EstimateError::Args(format!(
            "no load direction: the log has no `phi_r` column, --phi-r is not given and `{}` has no [load].phi_r",
            s.spec_path.display()
        ))),
    }
}

/// Whether any noise flag asks for the 1σ columns.
pub(crate) fn wants_sd(args: &LogArgs) -> bool {
    [
        args.sigma_length,
        args.sigma_pressure,
        args.sigma_force,
        args.sigma_sv,
        args.sigma_phi0,
    ]
    .iter()
    .any(|x| x.is_some())
        || args.sd
}

/// The filter's configuration from the flags and the log's columns.
fn filter_config(s: &Session, args: &LogArgs, layout: &Layout, pressure_scale: f64, weigh_mode: bool) -> FilterConfig {
    let force_sd = match args.sigma_pressure {
        Some(sp) => [
            Some(s.areas.force_sd(0, sp * pressure_scale)),
            Some(s.areas.force_sd(1, sp * pressure_scale)),
        ],
        None => [args.sigma_force; 2],
    };
    let noise = wants_sd(args).then(|| NoiseSd {
        channel: [0.0; 3],
        force: [0.0; 2],
        phi0: args.sigma_phi0.unwrap_or(0.0),
        phi0_constant: layout.phi0.is_none(),
    });
    FilterConfig {
        bandwidth: s.bandwidth,
        // `weigh` keeps the order-3 ladder: its σ has no bias term, and with order 5
        // the 200-cycle weighing test's payload coverage fell from 190 to 180 of 200.
        ladder: if weigh_mode { Ladder::Cubic } else { Ladder::Quintic },
        stated: [
            args.sigma_sv,
            args.sigma_length,
            args.sigma_length,
            force_sd[0],
            force_sd[1],
        ],
        conditioning: eval::Conditioning {
            max_cond: args.max_cond,
            max_sd_buck: args.max_sd_buck,
            // A σ share limit by default for `estimate`; `weigh` averages rows instead.
            max_sd_share: args
                .max_sd_share
                .or((!weigh_mode).then_some(eval::DEFAULT_MAX_SD_SHARE))
                .filter(|s| s.is_finite()),
            scale: [0.0; 2],
        },
        given: [
            layout.given[0].is_some(),
            layout.given[1].is_some(),
            layout.given[2].is_some(),
        ],
        travel_velocity: matches!(layout.travel, Travel::Velocity(_)),
        noise,
        load_sd: true,
        // `estimate` smooths the forces; `weigh` averages raw rows (its σ takes them as independent).
        smooth_forces: !weigh_mode && !args.raw_forces,
        // `weigh` and `identify` keep the ladder (their σ sums the windows' coefficients).
        differentiator: if weigh_mode { Choice::Savgol } else { args.differentiator },
        coefficients: weigh_mode,
    }
}

/// A progress bar on an interactive stderr, for a file of known size.
fn progress_bar(size: Option<u64>) -> Option<ProgressBar> {
    let size = size.filter(|_| std::io::stderr().is_terminal())?;
    let pb = ProgressBar::with_draw_target(Some(size), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template("{spinner} {bytes}/{total_bytes} [{bar:40}] {bytes_per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    Some(pb)
}

/// The channel from the reader thread: batches of checked rows, or the error that stopped it.
type Batches = std::sync::mpsc::SyncSender<Result<Vec<Parsed>, EstimateError>>;

/// The reader thread (`read`) parses and checks rows into batches; the despike
/// stage, the filter, Phi_d2 and the sink run on this thread, or (`filter_thread`)
/// the despike stage, the filter, and Phi_d2 with the sink on three threads, each
/// handing its batches on to the next. Memory: a few batches in flight.
/// Returns the rows read, the unit evidence and the rows rejected.
fn stream(
    ctx: &ReadCtx<'_>,
    read: impl FnOnce(&ReadCtx<'_>, &Batches) -> (u64, Evidence) + Send,
    engine: &mut Engine,
    filter_thread: bool,
    sink: &mut dyn Sink,
    mut rejects: Option<&mut Rejects>,
) -> Result<(u64, Evidence, u64), EstimateError> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<Parsed>, EstimateError>>(4);
    let (lines, evidence) = std::thread::scope(|scope| -> Result<(u64, Evidence), EstimateError> {
        let reader = scope.spawn(move || read(ctx, &tx));
        // Either way `rx` is dropped when the filter stops, so on an early stop the
        // reader stops too.
        let filtered = if filter_thread {
            filter_apart(ctx.path, rx, engine, sink, rejects.as_deref_mut())
        } else {
            let mut despike = Despiker::default();
            filter(ctx.path, staged(rx.iter(), &mut despike), engine, sink, rejects.as_deref_mut())
        };
        let lines = reader
            .join()
            .map_err(|_| EstimateError::Args("the reader thread panicked".into()))?;
        filtered?;
        Ok(lines)
    })?;
    Ok((lines, evidence, rejects.map_or(0, |r| r.count)))
}

/// A checked line after the despike stage, in the order the engine takes it; a
/// line without a usable time goes to the rejects file only.
enum Staged {
    Good(input::Row),
    Bad { line: u64, t: f64, status: Status },
    Reject { line: u64, reason: String },
}

impl Downstream for Vec<Staged> {
    fn good(&mut self, row: input::Row) -> Result<(), EstimateError> {
        self.push(Staged::Good(row));
        Ok(())
    }

    fn bad(&mut self, line: u64, t: f64, status: Status) -> Result<(), EstimateError> {
        self.push(Staged::Bad { line, t, status });
        Ok(())
    }
}

/// The reader's batches through the despike stage, then what it still holds at
/// the end of the input.
fn staged<'d>(
    mut batches: impl Iterator<Item = Result<Vec<Parsed>, EstimateError>> + 'd,
    despike: &'d mut Despiker,
) -> impl Iterator<Item = Result<Vec<Staged>, EstimateError>> + 'd {
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        Some(match batches.next() {
            Some(batch) => stage(batch, despike),
            None => {
                done = true;
                flush(despike)
            }
        })
    })
}

/// One reader batch through the despike stage (rows it holds back come out in a
/// later batch, or in [`flush`]'s).
fn stage(
    batch: Result<Vec<Parsed>, EstimateError>,
    despike: &mut Despiker,
) -> Result<Vec<Staged>, EstimateError> {
    let batch = batch?;
    let mut out = Vec::with_capacity(batch.len() + 8);
    for p in batch {
        consume(p, despike, &mut out)?;
    }
    Ok(out)
}

/// The rows the despike stage still holds, at the end of the input.
fn flush(despike: &mut Despiker) -> Result<Vec<Staged>, EstimateError> {
    let mut out = Vec::new();
    despike.flush(&mut out)?;
    Ok(out)
}

/// Every staged line into the engine (and the rejects file, with --keep-going),
/// then the engine's end: the rows' items into `sink` (or, once the engine has
/// handed its evaluation off, to the evaluation thread).
fn filter(
    path: &Path,
    staged: impl Iterator<Item = Result<Vec<Staged>, EstimateError>>,
    engine: &mut Engine,
    sink: &mut dyn Sink,
    mut rejects: Option<&mut Rejects>,
) -> Result<(), EstimateError> {
    for batch in staged {
        for s in batch? {
            match s {
                Staged::Good(row) => engine.push_good(row, sink)?,
                Staged::Bad { line, t, status } => engine.push_bad(line, t, status, sink)?,
                Staged::Reject { line, reason } => {
                    if let Some(r) = rejects.as_deref_mut() {
                        r.push(line, &reason).map_err(|source| EstimateError::Csv {
                            path: path.into(),
                            source,
                        })?;
                    }
                }
            }
        }
    }
    engine.finish(sink)
}

/// [`filter`] on a thread of its own, fed by the despike stage on another, Phi_d2
/// and the sink on this one: the same rows in the same order through the same code,
/// so the same output. (The despike stage was 7 % of the filter thread's time, the
/// thread that bounds the run on two cores.)
fn filter_apart(
    path: &Path,
    rx: Receiver<Result<Vec<Parsed>, EstimateError>>,
    engine: &mut Engine,
    sink: &mut dyn Sink,
    rejects: Option<&mut Rejects>,
) -> Result<(), EstimateError> {
    // Two hand-overs in flight, and the spent ones back for reuse.
    let (tx, work) = std::sync::mpsc::sync_channel(2);
    let (spent, spare) = std::sync::mpsc::channel();
    let Some(mut eval) = engine.hand_off(tx, spare) else {
        return Err(EstimateError::Args("the evaluation stage was already handed off".into()));
    };
    std::thread::scope(|scope| {
        let (staged_tx, batches) = std::sync::mpsc::sync_channel(4);
        let despiker = scope.spawn(move || {
            let mut despike = Despiker::default();
            for out in staged(rx.iter(), &mut despike) {
                let stop = out.is_err();
                if staged_tx.send(out).is_err() || stop {
                    return;
                }
            }
        });
        let filterer = scope.spawn(move || {
            let r = filter(path, batches.iter(), engine, &mut Unused, rejects);
            // On an early stop, the despike stage's next hand-over fails and it stops.
            drop(batches);
            engine.close();
            r
        });
        let evaluated = (|| {
            for mut batch in work.iter() {
                eval.run(&batch, sink)?;
                batch.clear();
                let _ = spent.send(batch);
            }
            Ok(())
        })();
        // On an error here the filter's next hand-over fails, and it stops.
        drop(work);
        let filtered = filterer
            .join()
            .map_err(|_| EstimateError::Args("the filter thread panicked".into()))?;
        despiker
            .join()
            .map_err(|_| EstimateError::Args("the despike thread panicked".into()))?;
        evaluated.and(filtered)
    })
}

/// The sink the filter thread is given: its engine sends its rows on instead.
struct Unused;

impl Sink for Unused {
    fn item(&mut self, _: Item<'_>) -> Result<(), EstimateError> {
        Err(EstimateError::Args("a row reached the filter thread's sink".into()))
    }
}

/// One checked line through the despike stage into `out`.
fn consume(p: Parsed, despike: &mut Despiker, out: &mut Vec<Staged>) -> Result<(), EstimateError> {
    match p {
        Parsed::Good(row) => despike.push_good(row, out),
        Parsed::Reject { line, reason } => {
            out.push(Staged::Reject { line, reason });
            Ok(())
        }
        Parsed::BadCell { line, t, column, value } => {
            let reason = format!("column `{column}`: `{value}` is not a finite number");
            out.push(Staged::Reject { line, reason });
            despike.push_bad(line, t, Status::BadInput(column), out)
        }
        Parsed::OutOfRange {
            line,
            t,
            column,
            reason,
        } => {
            out.push(Staged::Reject {
                line,
                reason: format!("column `{column}`: {reason}"),
            });
            despike.push_bad(line, t, Status::BadInput(column), out)
        }
    }
}

/// Remembers the last byte read, so that a last line without a newline is known.
struct Tail<R> {
    inner: R,
    last: Option<u8>,
}

impl<R> Tail<R> {
    fn new(inner: R) -> Self {
        Tail { inner, last: None }
    }
}

impl<R: Read> Read for Tail<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        if n > 0 {
            self.last = Some(buf[n - 1]);
        }
        Ok(n)
    }
}

/// One checked line from the reader thread.
enum Parsed {
    Good(input::Row),
    /// A usable time but an unusable cell (--keep-going): a `bad_input` row.
    BadCell {
        line: u64,
        t: f64,
        column: &'static str,
        value: String,
    },
    /// A line without a usable time (--keep-going): only in the rejects file.
    Reject {
        line: u64,
        reason: String,
    },
    /// A value beyond its plausibility limit (sanity.rs): a `bad_input` row, in
    /// every mode (a sensor glitch, not a broken file).
    OutOfRange {
        line: u64,
        t: f64,
        column: &'static str,
        reason: String,
    },
}

struct ReadCtx<'a> {
    path: &'a Path,
    locus: Locus,
    layout: &'a Layout,
    areas: &'a Areas,
    defaults: RowDefaults,
    keep_going: bool,
    weigh_mode: bool,
    limits: &'a Limits,
}

pub(crate) const BATCH: usize = 4096;

/// What the reader thread keeps from line to line.
#[derive(Default)]
struct LineState {
    lines: u64,
    /// The last good time and its line.
    last_t: Option<(f64, u64)>,
    evidence: Evidence,
    /// The last record, if it had too few fields: (line, fields).
    short_last: Option<(u64, usize)>,
}

/// Reads every line, checks fields, numbers and time order, and sends batches.
/// Returns the number of data lines read (0 after a fatal error, which is sent)
/// and the log-wide unit evidence.
fn read_lines<R: std::io::Read>(
    rdr: &mut csv::Reader<Tail<R>>,
    c: &ReadCtx<'_>,
    pb: Option<&ProgressBar>,
    tx: &std::sync::mpsc::SyncSender<Result<Vec<Parsed>, EstimateError>>,
) -> (u64, Evidence) {
    let mut rec = ByteRecord::new();
    let mut st = LineState::default();
    let mut batch = Vec::with_capacity(BATCH);
    let fail = |e: EstimateError| {
        let _ = tx.send(Err(e));
        (0, Evidence::default())
    };
    loop {
        match rdr.read_byte_record(&mut rec) {
            Ok(false) => {
                if let Some(e) = truncated(rdr, c, st.short_last) {
                    return fail(e);
                }
                break;
            }
            Ok(true) => {}
            // An I/O or quoting problem: reject the record or stop.
            Err(e) => match e.position() {
                Some(p) if c.keep_going => {
                    st.lines += 1;
                    batch.push(Parsed::Reject {
                        line: p.line(),
                        reason: format!("unreadable record: {e}"),
                    });
                    continue;
                }
                _ => {
                    return fail(EstimateError::Csv {
                        path: c.path.into(),
                        source: e,
                    })
                }
            },
        }
        st.lines += 1;
        match check_record(rdr, &rec, c, &mut st) {
            Ok(p) => batch.push(p),
            Err(e) => return fail(e),
        }
        if batch.len() == BATCH {
            if let Some(pb) = pb {
                pb.set_position(rdr.position().byte());
            }
            if tx
                .send(Ok(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))))
                .is_err()
            {
                return (st.lines, st.evidence); // the consumer stopped
            }
        }
    }
    if !batch.is_empty() {
        let _ = tx.send(Ok(batch));
    }
    (st.lines, st.evidence)
}

/// Reads every row of a table, checks numbers and time order, and sends a batch
/// per batch of the table. Returns what [`read_lines`] does.
fn read_table(table: &mut dyn Table, c: &ReadCtx<'_>, tx: &Batches) -> (u64, Evidence) {
    let mut st = LineState::default();
    let fail = |e: EstimateError| {
        let _ = tx.send(Err(e));
        (0, Evidence::default())
    };
    loop {
        let batch = match table.next_batch() {
            Ok(Some(b)) => b,
            Ok(None) => break,
            Err(e) => return fail(e),
        };
        let mut out = Vec::with_capacity(batch.len);
        for i in 0..batch.len {
            st.lines += 1;
            match check_row(&batch.row(i), st.lines, c, &mut st) {
                Ok(p) => out.push(p),
                Err(e) => return fail(e),
            }
        }
        if tx.send(Ok(out)).is_err() {
            break; // the consumer stopped
        }
    }
    (st.lines, st.evidence)
}

/// A short last record without a newline after it: a file cut short.
fn truncated<R: std::io::Read>(
    rdr: &csv::Reader<Tail<R>>,
    c: &ReadCtx<'_>,
    short: Option<(u64, usize)>,
) -> Option<EstimateError> {
    match short {
        Some((line, found)) if rdr.get_ref().last.is_some_and(|b| b != b'\n' && b != b'\r') => {
            Some(EstimateError::Truncated {
                path: c.path.into(),
                line,
                found,
                expected: c.layout.headers.len(),
            })
        }
        _ => None,
    }
}

/// One record checked: its field count, its time and time order, its values.
/// An error stops the read (it only comes without --keep-going).
fn check_record<R: std::io::Read>(
    rdr: &mut csv::Reader<Tail<R>>,
    rec: &ByteRecord,
    c: &ReadCtx<'_>,
    st: &mut LineState,
) -> Result<Parsed, EstimateError> {
    let n_fields = c.layout.headers.len();
    let line = rec.position().map(|p| p.line()).unwrap_or(st.lines + 1);
    st.short_last = (rec.len() < n_fields).then_some((line, rec.len()));
    if rec.len() != n_fields {
        if !c.keep_going && st.short_last.is_some() {
            // Look ahead: is this the file's cut-short end?
            let mut next = ByteRecord::new();
            if let Ok(false) = rdr.read_byte_record(&mut next) {
                if let Some(e) = truncated(rdr, c, st.short_last) {
                    return Err(e);
                }
            }
        }
        if c.keep_going {
            return Ok(Parsed::Reject {
                line,
                reason: format!("{} fields, the header has {n_fields}", rec.len()),
            });
        }
        return Err(EstimateError::FieldCount {
            path: c.path.into(),
            line,
            found: rec.len(),
            expected: n_fields,
        });
    }
    check_row(rec, line, c, st)
}

/// One row checked, from any source: its time and time order, its values.
/// An error stops the read (it only comes without --keep-going).
fn check_row(rec: &impl Cells, line: u64, c: &ReadCtx<'_>, st: &mut LineState) -> Result<Parsed, EstimateError> {
    let t = match c.layout.time(rec) {
        Ok(t) => t,
        Err(e) if c.keep_going => {
            return Ok(Parsed::Reject {
                line,
                reason: format!("column `t`: `{}` is not a finite number", e.value),
            })
        }
        Err(e) => return Err(bad_cell(c, line, &e)),
    };
    if let Some((prev_t, prev_line)) = st.last_t.filter(|(prev_t, _)| !(t > *prev_t)) {
        if c.keep_going {
            return Ok(Parsed::Reject {
                line,
                reason: format!("time goes backwards or repeats: t = {t} after t = {prev_t} on line {prev_line}"),
            });
        }
        return Err(EstimateError::TimeBackwards {
            path: c.path.into(),
            at: c.locus,
            line,
            t,
            prev_t,
            prev_line,
        });
    }
    st.last_t = Some((t, line));
    checked_values(rec, t, line, c, &mut st.evidence)
}

/// A record with a good time: its values, and their plausibility limits.
fn checked_values(
    rec: &impl Cells,
    t: f64,
    line: u64,
    c: &ReadCtx<'_>,
    evidence: &mut Evidence,
) -> Result<Parsed, EstimateError> {
    match c.layout.values(rec, t, line, c.areas, &c.defaults) {
        Ok(mut row) => {
            if c.weigh_mode {
                row.phi_r = weigh::gravity_direction(row.phi0);
            }
            Ok(match c.limits.check(c.layout, rec, &row, evidence) {
                None => Parsed::Good(row),
                Some(o) => Parsed::OutOfRange {
                    line,
                    t,
                    column: o.column,
                    reason: o.reason,
                },
            })
        }
        Err(e) if c.keep_going => Ok(Parsed::BadCell {
            line,
            t,
            column: e.column,
            value: e.value,
        }),
        Err(e) => Err(bad_cell(c, line, &e)),
    }
}

fn bad_cell(c: &ReadCtx<'_>, line: u64, e: &CellError) -> EstimateError {
    EstimateError::BadCell {
        path: c.path.into(),
        at: c.locus,
        line,
        column: e.column.to_string(),
        value: e.value.clone(),
    }
}
