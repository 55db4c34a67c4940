//! The `estimate` output: rows batched from the engine to a writer thread,
//! which formats each as CSV (shortest round-trip decimals) and flushes it.

use std::io::{BufWriter, Write};

use csv::ByteRecord;

use super::eval::Status;
use super::output::Dest;
use super::pipeline::{Item, Sink};
use super::reader::BATCH;
use super::summary::{Spans, StatusCounts};
use super::EstimateError;

/// Shortest round-trip decimal of a finite f64.
fn push_f64(rec: &mut ByteRecord, buf: &mut ryu::Buffer, x: f64) {
    rec.push_field(buf.format_finite(x).as_bytes());
}

/// The `estimate` sink: one CSV row per input row.
struct CsvSink<W: Write> {
    wtr: csv::Writer<W>,
    rec: ByteRecord,
    buf: ryu::Buffer,
    with_sd: bool,
    counts: StatusCounts,
    spans: Spans,
    rows: u64,
    status_buf: String,
}

impl<W: Write> CsvSink<W> {
    fn new(w: W, with_sd: bool) -> Result<Self, csv::Error> {
        let mut wtr = csv::WriterBuilder::new().buffer_capacity(1 << 16).from_writer(w);
        let mut h = vec!["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status"];
        if with_sd {
            h.extend(["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3"]);
        }
        h.push("cond");
        wtr.write_record(&h)?;
        Ok(CsvSink {
            wtr,
            rec: ByteRecord::new(),
            buf: ryu::Buffer::new(),
            with_sd,
            counts: StatusCounts::default(),
            spans: Spans::default(),
            rows: 0,
            status_buf: String::new(),
        })
    }

    fn write(
        &mut self,
        t: f64,
        status: &Status,
        est: Option<[f64; 4]>,
        sd: Option<[f64; 4]>,
        cond: f64,
    ) -> Result<(), csv::Error> {
        use std::fmt::Write as _;
        self.rec.clear();
        push_f64(&mut self.rec, &mut self.buf, t);
        match est {
            Some(v) => v.iter().for_each(|x| push_f64(&mut self.rec, &mut self.buf, *x)),
            None => (0..4).for_each(|_| self.rec.push_field(b"")),
        }
        if status.is_ok() {
            self.rec.push_field(b"ok");
        } else {
            self.status_buf.clear();
            let _ = write!(self.status_buf, "{status}");
            self.rec.push_field(self.status_buf.as_bytes());
        }
        if self.with_sd {
            match sd {
                Some(v) => v.iter().for_each(|x| push_f64(&mut self.rec, &mut self.buf, *x)),
                None => (0..4).for_each(|_| self.rec.push_field(b"")),
            }
        }
        if cond.is_finite() {
            push_f64(&mut self.rec, &mut self.buf, cond);
        } else {
            self.rec.push_field(if cond.is_nan() { b"" } else { b"inf" });
        }
        self.counts.add(status);
        self.spans.add(t, *status == Status::IllConditioned);
        self.rows += 1;
        self.wtr.write_byte_record(&self.rec)
    }
}

/// One output row, handed to the writer thread.
#[derive(Debug, Clone, Copy)]
pub(crate) struct OutRec {
    t: f64,
    status: Status,
    est: Option<[f64; 4]>,
    sd: Option<[f64; 4]>,
    cond: f64,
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

/// The writer thread: formats and writes every row, then flushes and syncs.
pub(crate) fn write_output(
    dest: &Dest,
    with_sd: bool,
    rx: std::sync::mpsc::Receiver<Vec<OutRec>>,
) -> Result<(u64, StatusCounts, Spans), EstimateError> {
    let tmp = dest.label();
    let f = dest.open()?;
    let csv_err = |source| EstimateError::Csv {
        path: tmp.into(),
        source,
    };
    let mut sink = CsvSink::new(BufWriter::with_capacity(1 << 16, f), with_sd).map_err(csv_err)?;
    for batch in rx {
        for r in batch {
            sink.write(r.t, &r.status, r.est, r.sd, r.cond).map_err(csv_err)?;
        }
    }
    let CsvSink {
        wtr,
        rows,
        counts,
        spans,
        ..
    } = sink;
    let w = wtr
        .into_inner()
        .map_err(|e| crate::safe_output::IoError::new("writing", tmp, std::io::Error::other(e.to_string())))?;
    // The commit syncs a file before its rename.
    w.into_inner()
        .map_err(|e| crate::safe_output::IoError::new("writing", tmp, e.into_error()))?;
    Ok((rows, counts, spans))
}
