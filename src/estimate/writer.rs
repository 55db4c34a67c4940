//! The `estimate` output: rows batched from the engine to a writer thread,
//! which formats each as CSV (shortest round-trip decimals) and flushes it.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::eval::Status;
use super::output::Dest;
use super::pipeline::{Item, Sink};
use super::reader::BATCH;
use super::summary::{Spans, StatusCounts};
use super::EstimateError;

/// The output's column names: the four loads, `status`, the 1σ columns when
/// asked, and κ.
pub(crate) fn column_names(with_sd: bool) -> Vec<&'static str> {
    let mut h = vec!["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status"];
    if with_sd {
        h.extend(["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3"]);
    }
    h.push("cond");
    h
}

/// Where the writer thread puts the rows: CSV, Parquet, or columns in memory.
pub(crate) trait RowWriter: Send {
    fn write(&mut self, r: &OutRec) -> Result<(), EstimateError>;
    /// Flushes everything (a file is synced by the commit, not here).
    fn finish(self: Box<Self>) -> Result<(), EstimateError>;
}

/// The CSV output: one line per row; an empty cell where there is no value. The
/// cells are numbers (shortest round-trip decimals, ryu), `inf` and status names,
/// none of which the csv crate would quote, so the line is written straight into
/// the buffer (the bytes the csv crate writes, without its per-field scan); a
/// status that would need quoting goes through the csv crate's own quoting.
struct CsvRows<W: Write> {
    out: W,
    path: PathBuf,
    line: Vec<u8>,
    buf: ryu::Buffer,
    with_sd: bool,
    status_buf: String,
}

impl<W: Write + Send> CsvRows<W> {
    fn new(w: W, with_sd: bool, path: &Path) -> Result<Self, EstimateError> {
        let mut rows = CsvRows {
            out: w,
            path: path.into(),
            line: Vec::with_capacity(256),
            buf: ryu::Buffer::new(),
            with_sd,
            status_buf: String::new(),
        };
        rows.line.extend_from_slice(column_names(with_sd).join(",").as_bytes());
        rows.line.push(b'\n');
        rows.flush_line()?;
        Ok(rows)
    }

    fn flush_line(&mut self) -> Result<(), EstimateError> {
        let r = self.out.write_all(&self.line);
        self.line.clear();
        r.map_err(|e| crate::safe_output::IoError::new("writing", self.path.clone(), e).into())
    }

    /// A finite number's cell and its separator.
    fn number(&mut self, x: f64) {
        self.line.extend_from_slice(self.buf.format_finite(x).as_bytes());
        self.line.push(b',');
    }

    /// Four numbers, or four empty cells.
    fn four(&mut self, v: Option<[f64; 4]>) {
        match v {
            Some(v) => v.iter().for_each(|x| self.number(*x)),
            None => self.line.extend_from_slice(b",,,,"),
        }
    }

    /// The status cell and its separator.
    fn status(&mut self, status: &Status) {
        use std::fmt::Write as _;
        if status.is_ok() {
            self.line.extend_from_slice(b"ok,");
            return;
        }
        self.status_buf.clear();
        let _ = write!(self.status_buf, "{status}");
        if self.status_buf.bytes().any(|b| matches!(b, b',' | b'"' | b'\r' | b'\n')) {
            let mut w = csv::WriterBuilder::new().terminator(csv::Terminator::Any(b',')).from_writer(Vec::new());
            let _ = w.write_field(&self.status_buf);
            let _ = w.write_record(None::<&[u8]>);
            self.line.extend_from_slice(&w.into_inner().unwrap_or_default());
        } else {
            self.line.extend_from_slice(self.status_buf.as_bytes());
            self.line.push(b',');
        }
    }
}

impl<W: Write + Send> RowWriter for CsvRows<W> {
    fn write(&mut self, r: &OutRec) -> Result<(), EstimateError> {
        self.number(r.t);
        self.four(r.est);
        self.status(&r.status);
        if self.with_sd {
            self.four(r.sd);
        }
        if r.cond.is_finite() {
            self.number(r.cond);
        } else if !r.cond.is_nan() {
            self.line.extend_from_slice(b"inf,");
        } else {
            self.line.push(b',');
        }
        // The last cell's separator becomes the line's end.
        if let Some(last) = self.line.last_mut() {
            *last = b'\n';
        }
        self.flush_line()
    }

    fn finish(mut self: Box<Self>) -> Result<(), EstimateError> {
        let r = self.out.flush();
        r.map_err(|e| crate::safe_output::IoError::new("writing", self.path.clone(), e).into())
    }
}

/// One output row, handed to the writer thread.
#[derive(Debug, Clone, Copy)]
pub(crate) struct OutRec {
    pub t: f64,
    pub status: Status,
    /// f_vehicle, f_buck_x0, f_buck_y0, m_buck3, if the row has an estimate.
    pub est: Option<[f64; 4]>,
    pub sd: Option<[f64; 4]>,
    /// κ: NaN for a row without an evaluation, inf on the singular direction.
    pub cond: f64,
}

/// The engine's sink for `estimate`: batches rows for the writer thread.
pub(crate) struct ChannelSink {
    pub(crate) batch: Vec<OutRec>,
    pub(crate) tx: std::sync::mpsc::SyncSender<Vec<OutRec>>,
}

impl ChannelSink {
    pub(crate) fn send(&mut self) -> Result<(), EstimateError> {
        let b = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        // A closed channel means the writer failed; its error is reported instead.
        self.tx
            .send(b)
            .map_err(|_| EstimateError::Args("the output writer stopped".into()))
    }
}

impl Sink for ChannelSink {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        let r = match item {
            Item::Good(e) => OutRec {
                t: e.row.t,
                status: e.eval.status,
                est: e
                    .eval
                    .estimate
                    .map(|x| [x.f_vehicle, x.f_buck_x0, x.f_buck_y0, x.m_buck3]),
                sd: e.eval.sd,
                cond: e.eval.cond,
            },
            Item::Bad { t, status, .. } => OutRec {
                t,
                status,
                est: None,
                sd: None,
                cond: f64::NAN,
            },
        };
        self.batch.push(r);
        if self.batch.len() == BATCH {
            self.send()?;
        }
        Ok(())
    }
}

/// The file writer for `dest`: Parquet for a `.parquet` output, else CSV.
pub(crate) fn open_writer(dest: &Dest, with_sd: bool) -> Result<Box<dyn RowWriter>, EstimateError> {
    let path = dest.label();
    let f = dest.open_raw()?;
    if dest.is_parquet() {
        #[cfg(feature = "parquet")]
        return Ok(Box::new(super::parquet_out::ParquetRows::new(f, with_sd, path)?));
        #[cfg(not(feature = "parquet"))]
        return Err(no_parquet_output());
    }
    Ok(Box::new(CsvRows::new(BufWriter::with_capacity(1 << 16, f), with_sd, path)?))
}

/// The error for a `.parquet` output in a build without Parquet.
#[cfg(not(feature = "parquet"))]
pub(crate) fn no_parquet_output() -> EstimateError {
    EstimateError::Args("this build of linkgen writes no Parquet (built without the `parquet` feature)".into())
}

/// The writer thread: writes every row (counting statuses and ill-conditioned
/// spans), then flushes.
pub(crate) fn write_output(
    mut out: Box<dyn RowWriter>,
    rx: std::sync::mpsc::Receiver<Vec<OutRec>>,
) -> Result<(u64, StatusCounts, Spans), EstimateError> {
    let mut counts = StatusCounts::default();
    let mut spans = Spans::default();
    let mut rows = 0;
    for batch in rx {
        for r in batch {
            counts.add(&r.status);
            spans.add(r.t, r.status == Status::IllConditioned);
            rows += 1;
            out.write(&r)?;
        }
    }
    out.finish()?;
    Ok((rows, counts, spans))
}

/// `estimate`'s output as columns in memory (the Python binding's result): the
/// CSV's columns, NaN where the CSV has an empty cell, and the status as codes
/// into `status_names` (`ok` is 0).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimateColumns {
    /// (name, values) in the CSV's order, without `status`.
    pub columns: Vec<(&'static str, Vec<f64>)>,
    pub status_code: Vec<u32>,
    pub status_names: Vec<String>,
}

/// Collects the rows into [`EstimateColumns`].
pub(crate) struct ColumnRows {
    pub(crate) out: std::sync::Arc<std::sync::Mutex<EstimateColumns>>,
    cols: Vec<Vec<f64>>,
    codes: Vec<u32>,
    statuses: Vec<(Status, u32)>,
    names: Vec<String>,
    with_sd: bool,
}

impl ColumnRows {
    pub(crate) fn new(with_sd: bool, out: std::sync::Arc<std::sync::Mutex<EstimateColumns>>) -> Self {
        let n = column_names(with_sd).len() - 1;
        ColumnRows {
            out,
            cols: vec![Vec::new(); n],
            codes: Vec::new(),
            statuses: vec![(Status::Ok, 0)],
            names: vec!["ok".into()],
            with_sd,
        }
    }
}

impl RowWriter for ColumnRows {
    fn write(&mut self, r: &OutRec) -> Result<(), EstimateError> {
        let nan4 = [f64::NAN; 4];
        let mut k = 0;
        let mut push = |x: f64| {
            self.cols[k].push(x);
            k += 1;
        };
        push(r.t);
        r.est.unwrap_or(nan4).into_iter().for_each(&mut push);
        if self.with_sd {
            r.sd.unwrap_or(nan4).into_iter().for_each(&mut push);
        }
        push(r.cond);
        let code = match self.statuses.iter().find(|(s, _)| *s == r.status) {
            Some((_, c)) => *c,
            None => {
                let c = self.names.len() as u32;
                self.names.push(r.status.to_string());
                self.statuses.push((r.status, c));
                c
            }
        };
        self.codes.push(code);
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), EstimateError> {
        let names: Vec<&'static str> = column_names(self.with_sd).into_iter().filter(|n| *n != "status").collect();
        let mut out = self.out.lock().map_err(|_| EstimateError::Args("the output was poisoned".into()))?;
        *out = EstimateColumns {
            columns: names.into_iter().zip(self.cols).collect(),
            status_code: self.codes,
            status_names: self.names,
        };
        Ok(())
    }
}
