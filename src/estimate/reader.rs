//! The one log reader for `estimate`, `weigh` and `identify`: [`process`] opens
//! the CSV, checks its header and the flags against it, and streams checked rows
//! from a reader thread through the filter and Phi_d2 into a sink.

use std::fs::File;
use std::io::{BufReader, IsTerminal, Read};
use std::path::Path;

use csv::ByteRecord;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::eval::{self, Status};
use super::input::{self, Areas, CellError, Layout, RowDefaults, Travel};
use super::output::Rejects;
use super::pipeline::{Engine, FilterConfig, FilterStats, NoiseSd, Sink};
use super::sanity::{Evidence, Limits};
use super::{weigh, EstimateError, LogArgs, Session};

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

/// Reads a log row by row into `sink`. The one reader for both commands.
pub(crate) fn process(
    s: &Session,
    args: &LogArgs,
    weigh_mode: bool,
    sink: &mut dyn Sink,
    mut rejects: Option<&mut Rejects>,
) -> Result<ReadStats, EstimateError> {
    let path = &args.input;
    // `-` is stdin, of unknown size (no progress bar).
    let (source, size): (Box<dyn Read + Send>, Option<u64>) = if crate::safe_output::is_stdio(path) {
        (Box::new(std::io::stdin()), None)
    } else {
        let file = File::open(path).map_err(|source| EstimateError::Io {
            action: "opening",
            path: path.clone(),
            source,
        })?;
        let size = file.metadata().map(|m| m.len()).unwrap_or(0);
        if size == 0 {
            return Err(EstimateError::Empty { path: path.clone() });
        }
        (Box::new(file), Some(size))
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .buffer_capacity(1 << 16)
        .from_reader(Tail::new(BufReader::with_capacity(1 << 16, source)));
    let csv_err = |source| EstimateError::Csv {
        path: path.clone(),
        source,
    };
    let headers = rdr.headers().map_err(csv_err)?.clone();
    if headers.iter().all(|h| h.trim().is_empty()) {
        return Err(EstimateError::Empty { path: path.clone() });
    }
    if let Some((column, first, second)) = input::duplicate_column(&headers) {
        return Err(EstimateError::DuplicateColumn {
            path: path.clone(),
            column,
            first,
            second,
        });
    }
    let layout = Layout::from_headers(&headers).map_err(|e| EstimateError::MissingColumns {
        path: path.clone(),
        missing: e.missing,
        present: e.present,
        detail: e.detail,
    })?;
    let mut notes = layout.notes.clone();
    let pressures = matches!(layout.forces, input::Forces::Pressures(_));
    let pressure_scale = if args.bar { 1e5 } else { 1.0 };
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
    let phi_r = match (layout.phi_r, args.phi_r, s.phi_r_default) {
        _ if weigh_mode => 0.0, // replaced per row by the direction of gravity
        (Some(_), Some(_), _) => {
            notes.push("--phi-r ignored: the log has a `phi_r` column".into());
            0.0
        }
        (Some(_), None, _) => 0.0,
        (None, Some(v), _) | (None, None, Some(v)) => v,
        (None, None, None) => {
            return Err(EstimateError::Args(format!(
                "no load direction: the log has no `phi_r` column, --phi-r is not given and `{}` has no [load].phi_r",
                s.spec_path.display()
            )))
        }
    };
    if weigh_mode && (layout.phi_r.is_some() || args.phi_r.is_some()) {
        notes.push("phi_r ignored: `weigh` takes the load along gravity".into());
    }
    if layout.phi0.is_some() && args.phi0.is_some() {
        notes.push("--phi0 ignored: the log has a `phi0` column".into());
    }
    let defaults = RowDefaults {
        phi0: args.phi0.unwrap_or(0.0),
        phi_r,
        pressure_scale,
    };
    let any_noise = [
        args.sigma_length,
        args.sigma_pressure,
        args.sigma_force,
        args.sigma_sv,
        args.sigma_phi0,
    ]
    .iter()
    .any(|x| x.is_some())
        || args.sd;
    let force_sd = match args.sigma_pressure {
        Some(sp) => [
            Some(s.areas.force_sd(0, sp * pressure_scale)),
            Some(s.areas.force_sd(1, sp * pressure_scale)),
        ],
        None => [args.sigma_force; 2],
    };
    let stated = [
        args.sigma_sv,
        args.sigma_length,
        args.sigma_length,
        force_sd[0],
        force_sd[1],
    ];
    let noise = any_noise.then(|| NoiseSd {
        channel: [0.0; 3],
        force: [0.0; 2],
        phi0: args.sigma_phi0.unwrap_or(0.0),
        phi0_constant: layout.phi0.is_none(),
    });
    let cfg = FilterConfig {
        bandwidth: s.bandwidth,
        stated,
        conditioning: eval::Conditioning {
            max_cond: args.max_cond,
            max_sd_buck: args.max_sd_buck,
        },
        given: [
            layout.given[0].is_some(),
            layout.given[1].is_some(),
            layout.given[2].is_some(),
        ],
        travel_velocity: matches!(layout.travel, Travel::Velocity(_)),
        noise,
    };
    let filtered: Vec<&'static str> = ["s_v", "l_lift", "l_tilt"]
        .iter()
        .zip(cfg.given)
        .filter(|(_, g)| !g)
        .map(|(n, _)| *n)
        .collect();
    let mut engine = Engine::new(s.variant, s.strokes.clone(), cfg)?;

    let limits = Limits::new(&s.areas, &s.strokes, args.max_pressure, pressure_scale);
    let mut rdr = rdr;
    let pb = if let (true, Some(size)) = (std::io::stderr().is_terminal(), size) {
        let pb = ProgressBar::with_draw_target(Some(size), ProgressDrawTarget::stderr());
        pb.set_style(
            ProgressStyle::with_template("{spinner} {bytes}/{total_bytes} [{bar:40}] {bytes_per_sec} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Some(pb)
    } else {
        None
    };

    // The reader thread parses and checks lines into batches; this thread runs
    // the filter, Phi_d2 and the sink. Memory: a few batches in flight.
    let keep_going = rejects.is_some();
    let ctx = ReadCtx {
        path,
        layout: &layout,
        areas: &s.areas,
        defaults,
        keep_going,
        weigh_mode,
        limits: &limits,
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<Parsed>, EstimateError>>(4);
    let pb_ref = pb.as_ref();
    let (lines, evidence) = std::thread::scope(|scope| -> Result<(u64, Evidence), EstimateError> {
        let reader = scope.spawn(move || read_lines(&mut rdr, &ctx, pb_ref, &tx));
        let consumed = (|| -> Result<(), EstimateError> {
            for batch in rx.iter() {
                for p in batch? {
                    match p {
                        Parsed::Good(row) => engine.push_good(row, sink)?,
                        Parsed::Reject { line, reason } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &reason).map_err(csv_err)?;
                            }
                        }
                        Parsed::BadCell { line, t, column, value } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &format!("column `{column}`: `{value}` is not a finite number"))
                                    .map_err(csv_err)?;
                            }
                            engine.push_bad(line, t, Status::BadInput(column), sink)?;
                        }
                        Parsed::OutOfRange {
                            line,
                            t,
                            column,
                            reason,
                        } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &format!("column `{column}`: {reason}")).map_err(csv_err)?;
                            }
                            engine.push_bad(line, t, Status::BadInput(column), sink)?;
                        }
                    }
                }
            }
            Ok(())
        })();
        // On an early stop the receiver is dropped here, so the reader stops too.
        drop(rx);
        let lines = reader
            .join()
            .map_err(|_| EstimateError::Args("the reader thread panicked".into()))?;
        consumed?;
        Ok(lines)
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    engine.finish(sink)?;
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
        rejected: rejects.map_or(0, |r| r.count),
        uneven_windows: engine.stats.uneven_windows,
        filter: engine.stats.clone(),
        filtered,
        notes,
        bytes: size.unwrap_or(0),
    })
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
    layout: &'a Layout,
    areas: &'a Areas,
    defaults: RowDefaults,
    keep_going: bool,
    weigh_mode: bool,
    limits: &'a Limits,
}

pub(crate) const BATCH: usize = 4096;

/// Reads every line, checks fields, numbers and time order, and sends batches.
/// Returns the number of data lines read (0 after a fatal error, which is sent)
/// and the log-wide unit evidence.
fn read_lines<R: std::io::Read>(
    rdr: &mut csv::Reader<Tail<R>>,
    c: &ReadCtx<'_>,
    pb: Option<&ProgressBar>,
    tx: &std::sync::mpsc::SyncSender<Result<Vec<Parsed>, EstimateError>>,
) -> (u64, Evidence) {
    let path = c.path;
    let n_fields = c.layout.headers.len();
    let mut rec = ByteRecord::new();
    let mut lines = 0u64;
    let mut last_t: Option<(f64, u64)> = None;
    let mut batch = Vec::with_capacity(BATCH);
    let mut evidence = Evidence::default();
    // The last record, if it had too few fields: (line, fields).
    let mut short_last: Option<(u64, usize)> = None;
    let fail = |e: EstimateError| {
        let _ = tx.send(Err(e));
        (0, Evidence::default())
    };
    // A short last record without a newline after it: a file cut short.
    let truncated = |rdr: &csv::Reader<Tail<R>>, short: Option<(u64, usize)>| match short {
        Some((line, found)) if rdr.get_ref().last.is_some_and(|b| b != b'\n' && b != b'\r') => {
            Some(EstimateError::Truncated {
                path: path.into(),
                line,
                found,
                expected: n_fields,
            })
        }
        _ => None,
    };
    loop {
        match rdr.read_byte_record(&mut rec) {
            Ok(false) => {
                if let Some(e) = truncated(rdr, short_last) {
                    return fail(e);
                }
                break;
            }
            Ok(true) => {}
            Err(e) => {
                // An I/O or quoting problem: reject the record or stop.
                match e.position() {
                    Some(p) if c.keep_going => {
                        lines += 1;
                        batch.push(Parsed::Reject {
                            line: p.line(),
                            reason: format!("unreadable record: {e}"),
                        });
                        continue;
                    }
                    _ => {
                        return fail(EstimateError::Csv {
                            path: path.into(),
                            source: e,
                        })
                    }
                }
            }
        }
        lines += 1;
        let line = rec.position().map(|p| p.line()).unwrap_or(lines + 1);
        short_last = (rec.len() < n_fields).then_some((line, rec.len()));
        if rec.len() != n_fields {
            if !c.keep_going && short_last.is_some() {
                // Look ahead: is this the file's cut-short end?
                let mut next = ByteRecord::new();
                if let Ok(false) = rdr.read_byte_record(&mut next) {
                    if let Some(e) = truncated(rdr, short_last) {
                        return fail(e);
                    }
                }
            }
            if c.keep_going {
                batch.push(Parsed::Reject {
                    line,
                    reason: format!("{} fields, the header has {n_fields}", rec.len()),
                });
            } else {
                return fail(EstimateError::FieldCount {
                    path: path.into(),
                    line,
                    found: rec.len(),
                    expected: n_fields,
                });
            }
        } else {
            match c.layout.time(&rec) {
                Err(e) => {
                    if c.keep_going {
                        batch.push(Parsed::Reject {
                            line,
                            reason: format!("column `t`: `{}` is not a finite number", e.value),
                        });
                    } else {
                        return fail(bad_cell(path, line, &e));
                    }
                }
                Ok(t) => {
                    match last_t {
                        Some((prev_t, prev_line)) if !(t > prev_t) => {
                            if c.keep_going {
                                batch.push(Parsed::Reject {
                                line,
                                reason: format!("time goes backwards or repeats: t = {t} after t = {prev_t} on line {prev_line}"),
                            });
                            } else {
                                return fail(EstimateError::TimeBackwards {
                                    path: path.into(),
                                    line,
                                    t,
                                    prev_t,
                                    prev_line,
                                });
                            }
                        }
                        _ => {
                            last_t = Some((t, line));
                            match c.layout.values(&rec, t, line, c.areas, &c.defaults) {
                                Ok(mut row) => {
                                    if c.weigh_mode {
                                        row.phi_r = weigh::gravity_direction(row.phi0);
                                    }
                                    match c.limits.check(c.layout, &rec, &row, &mut evidence) {
                                        None => batch.push(Parsed::Good(row)),
                                        Some(o) => batch.push(Parsed::OutOfRange {
                                            line,
                                            t,
                                            column: o.column,
                                            reason: o.reason,
                                        }),
                                    }
                                }
                                Err(e) if c.keep_going => batch.push(Parsed::BadCell {
                                    line,
                                    t,
                                    column: e.column,
                                    value: e.value,
                                }),
                                Err(e) => return fail(bad_cell(path, line, &e)),
                            }
                        }
                    }
                }
            }
        }
        if batch.len() == BATCH {
            if let Some(pb) = pb {
                pb.set_position(rdr.position().byte());
            }
            if tx
                .send(Ok(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))))
                .is_err()
            {
                return (lines, evidence); // the consumer stopped
            }
        }
    }
    if !batch.is_empty() {
        let _ = tx.send(Ok(batch));
    }
    (lines, evidence)
}

fn bad_cell(path: &Path, line: u64, e: &CellError) -> EstimateError {
    EstimateError::BadCell {
        path: path.into(),
        line,
        column: e.column.to_string(),
        value: e.value.clone(),
    }
}
