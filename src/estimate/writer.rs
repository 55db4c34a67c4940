//! The `estimate` output: rows batched from the engine to a writer thread,
//! which formats each as CSV (shortest round-trip decimals) and flushes it. With
//! `--compare`, the sink evaluates the compared variants on each row (one
//! kinematics pass) and the writer sums their differences from the primary.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::compare::{Comparison, Difference, Loads};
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

/// The output's column names with the compared variants' columns after `cond`.
pub(crate) fn output_columns(with_sd: bool, compared: &[&'static str]) -> Vec<&'static str> {
    let mut h = column_names(with_sd);
    h.extend_from_slice(compared);
    h
}

/// Where the writer thread puts the rows: CSV, Parquet, or columns in memory.
pub(crate) trait RowWriter: Send {
    /// One row; `compared` holds one slot per compared variant (empty without `--compare`).
    fn write(&mut self, r: &OutRec, compared: &[Option<Loads>]) -> Result<(), EstimateError>;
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
    fn new(w: W, with_sd: bool, compared: &[&'static str], path: &Path) -> Result<Self, EstimateError> {
        let mut rows = CsvRows {
            out: w,
            path: path.into(),
            line: Vec::with_capacity(256),
            buf: ryu::Buffer::new(),
            with_sd,
            status_buf: String::new(),
        };
        rows.line.extend_from_slice(output_columns(with_sd, compared).join(",").as_bytes());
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
    fn write(&mut self, r: &OutRec, compared: &[Option<Loads>]) -> Result<(), EstimateError> {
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
        for c in compared {
            self.four(*c);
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

/// Rows on their way to the writer thread: per row its record and, after one
/// another, the compared variants' slots (`compared.len()` = rows × variants).
#[derive(Debug)]
pub(crate) struct OutBatch {
    pub rows: Vec<OutRec>,
    pub compared: Vec<Option<Loads>>,
}

impl OutBatch {
    /// An empty batch with room for [`BATCH`] rows of `variants` compared variants.
    pub(crate) fn new(variants: usize) -> Self {
        OutBatch {
            rows: Vec::with_capacity(BATCH),
            compared: Vec::with_capacity(BATCH * variants),
        }
    }
}

/// The engine's sink for `estimate`: evaluates the compared variants on each row
/// with a primary value, and batches the rows for the writer thread.
pub(crate) struct ChannelSink {
    pub(crate) batch: OutBatch,
    pub(crate) tx: std::sync::mpsc::SyncSender<OutBatch>,
    pub(crate) compare: Comparison,
}

impl ChannelSink {
    pub(crate) fn new(tx: std::sync::mpsc::SyncSender<OutBatch>, compare: Comparison) -> Self {
        ChannelSink {
            batch: OutBatch::new(compare.len()),
            tx,
            compare,
        }
    }

    pub(crate) fn send(&mut self) -> Result<(), EstimateError> {
        let b = std::mem::replace(&mut self.batch, OutBatch::new(self.compare.len()));
        // A closed channel means the writer failed; its error is reported instead.
        self.tx
            .send(b)
            .map_err(|_| EstimateError::Args("the output writer stopped".into()))
    }
}

impl Sink for ChannelSink {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        let k = self.compare.len();
        let at = self.batch.compared.len();
        // Within the capacity reserved for the batch: no allocation per row.
        self.batch.compared.resize(at + k, None);
        if let Item::Good(e) = &item {
            // Only a row with a primary value is compared; a row that cannot assemble has
            // none (its status names the triangle), so its compared cells stay empty.
            if k > 0 && e.eval.estimate.is_some() {
                let r = e.row;
                // An error leaves every slot empty; the primary's status already says why.
                let _ = self.compare.evaluate(&e.motion, r.f, r.phi_r, r.phi0, &mut self.batch.compared[at..]);
            }
        }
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
        self.batch.rows.push(r);
        if self.batch.rows.len() == BATCH {
            self.send()?;
        }
        Ok(())
    }
}

/// The file writer for `dest`: Parquet for a `.parquet` output, else CSV.
pub(crate) fn open_writer(
    dest: &Dest,
    with_sd: bool,
    compared: &[&'static str],
) -> Result<Box<dyn RowWriter>, EstimateError> {
    let path = dest.label();
    let f = dest.open_raw()?;
    if dest.is_parquet() {
        #[cfg(feature = "parquet")]
        return Ok(Box::new(super::parquet_out::ParquetRows::new(f, with_sd, compared, path)?));
        #[cfg(not(feature = "parquet"))]
        return Err(no_parquet_output());
    }
    Ok(Box::new(CsvRows::new(BufWriter::with_capacity(1 << 16, f), with_sd, compared, path)?))
}

/// The error for a `.parquet` output in a build without Parquet.
#[cfg(not(feature = "parquet"))]
pub(crate) fn no_parquet_output() -> EstimateError {
    EstimateError::Args("this build of linkgen writes no Parquet (built without the `parquet` feature)".into())
}

/// What the writer thread counted: rows, statuses, ill-conditioned spans, and
/// per compared variant its difference from the primary.
pub(crate) type WriterTally = (u64, StatusCounts, Spans, Vec<Difference>);

/// The writer thread: writes every row (counting statuses and ill-conditioned
/// spans, and summing the compared variants' differences from the primary over the
/// `ok` rows), then flushes. `compared` names the compared variants.
pub(crate) fn write_output(
    mut out: Box<dyn RowWriter>,
    rx: std::sync::mpsc::Receiver<OutBatch>,
    compared: &[&'static str],
) -> Result<WriterTally, EstimateError> {
    let mut counts = StatusCounts::default();
    let mut spans = Spans::default();
    let mut diffs: Vec<Difference> = compared.iter().map(|v| Difference::new(v)).collect();
    let k = compared.len();
    let mut rows = 0;
    for batch in rx {
        for (i, r) in batch.rows.iter().enumerate() {
            let slots = &batch.compared[i * k..(i + 1) * k];
            counts.add(&r.status);
            spans.add(r.t, r.status == Status::IllConditioned);
            if let (Status::Ok, Some(p)) = (r.status, &r.est) {
                diffs.iter_mut().zip(slots).for_each(|(d, c)| d.add(p, c.as_ref()));
            }
            rows += 1;
            out.write(r, slots)?;
        }
    }
    out.finish()?;
    Ok((rows, counts, spans, diffs))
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
    compared: Vec<&'static str>,
}

impl ColumnRows {
    pub(crate) fn new(
        with_sd: bool,
        compared: &[&'static str],
        out: std::sync::Arc<std::sync::Mutex<EstimateColumns>>,
    ) -> Self {
        let n = output_columns(with_sd, compared).len() - 1;
        ColumnRows {
            out,
            cols: vec![Vec::new(); n],
            codes: Vec::new(),
            statuses: vec![(Status::Ok, 0)],
            names: vec!["ok".into()],
            with_sd,
            compared: compared.to_vec(),
        }
    }
}

impl RowWriter for ColumnRows {
    fn write(&mut self, r: &OutRec, compared: &[Option<Loads>]) -> Result<(), EstimateError> {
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
        compared.iter().for_each(|c| c.unwrap_or(nan4).into_iter().for_each(&mut push));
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
        let names: Vec<&'static str> = output_columns(self.with_sd, &self.compared)
            .into_iter()
            .filter(|n| *n != "status")
            .collect();
        let mut out = self.out.lock().map_err(|_| EstimateError::Args("the output was poisoned".into()))?;
        *out = EstimateColumns {
            columns: names.into_iter().zip(self.cols).collect(),
            status_code: self.codes,
            status_names: self.names,
        };
        Ok(())
    }
}
