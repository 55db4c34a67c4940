//! Parquet outputs: [`ParquetRows`], `estimate`'s rows as typed columns
//! (DOUBLE, null where the CSV has an empty cell; `status` as UTF-8) written a
//! row group at a time; and [`CsvAsParquet`], which turns the small CSV tables
//! of `weigh` into Parquet with each column's type inferred.

use std::fs::File;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, Repetition, Type as PhysicalType};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use super::eval::Status;
use super::compare::Loads;
use super::writer::{output_columns, OutRec, RowWriter};
use super::EstimateError;

/// Rows per row group: large enough for good compression, small enough to hold in memory.
const ROW_GROUP: usize = 1 << 17;

fn write_error(path: &Path, e: parquet::errors::ParquetError) -> EstimateError {
    EstimateError::from(crate::safe_output::IoError::new("writing", path, std::io::Error::other(e.to_string())))
}

/// How one output column is typed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    F64,
    I64,
    Utf8,
}

fn schema(columns: &[(&str, Kind, Repetition)]) -> parquet::errors::Result<Arc<Type>> {
    let fields = columns
        .iter()
        .map(|(name, kind, rep)| {
            let (ty, logical) = match kind {
                Kind::F64 => (PhysicalType::DOUBLE, None),
                Kind::I64 => (PhysicalType::INT64, None),
                Kind::Utf8 => (PhysicalType::BYTE_ARRAY, Some(parquet::basic::LogicalType::String)),
            };
            Type::primitive_type_builder(name, ty)
                .with_repetition(*rep)
                .with_logical_type(logical)
                .build()
                .map(Arc::new)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Arc::new(Type::group_type_builder("linkgen").with_fields(fields).build()?))
}

fn properties() -> Arc<WriterProperties> {
    Arc::new(
        WriterProperties::builder()
            // Snappy: fast, and read by every Parquet reader.
            .set_compression(Compression::SNAPPY)
            .set_created_by(format!("linkgen {}", env!("CARGO_PKG_VERSION")))
            .build(),
    )
}

/// One buffered column: values, and definition levels for a nullable one.
#[derive(Default)]
struct Buffered {
    f64s: Vec<f64>,
    i64s: Vec<i64>,
    bytes: Vec<ByteArray>,
    def: Vec<i16>,
}

/// Writes one row group of `cols` (in schema order) through `w`.
fn write_group<W: Write + Send>(
    w: &mut SerializedFileWriter<W>,
    kinds: &[(Kind, bool)],
    cols: &mut [Buffered],
) -> parquet::errors::Result<()> {
    let mut g = w.next_row_group()?;
    for ((kind, nullable), b) in kinds.iter().zip(cols.iter_mut()) {
        let mut c = g.next_column()?.ok_or_else(|| parquet::errors::ParquetError::General("schema ended".into()))?;
        let def = nullable.then_some(&b.def[..]);
        match kind {
            Kind::F64 => c.typed::<DoubleType>().write_batch(&b.f64s, def, None)?,
            Kind::I64 => c.typed::<Int64Type>().write_batch(&b.i64s, def, None)?,
            Kind::Utf8 => c.typed::<ByteArrayType>().write_batch(&b.bytes, def, None)?,
        };
        c.close()?;
        *b = Buffered::default();
    }
    g.close()?;
    Ok(())
}

/// `estimate`'s rows as Parquet: the CSV's columns; the loads, σ and κ are
/// nullable DOUBLE (null where the CSV cell is empty), `status` is UTF-8.
pub(crate) struct ParquetRows {
    w: SerializedFileWriter<Box<dyn Write + Send>>,
    path: PathBuf,
    kinds: Vec<(Kind, bool)>,
    cols: Vec<Buffered>,
    with_sd: bool,
    rows: usize,
    /// Each status seen, as its bytes (a clone shares them: no allocation per row).
    statuses: Vec<(Status, ByteArray)>,
}

impl ParquetRows {
    pub(crate) fn new(
        f: Box<dyn Write + Send>,
        with_sd: bool,
        compared: &[&'static str],
        path: &Path,
    ) -> Result<Self, EstimateError> {
        let columns: Vec<(&str, Kind, Repetition)> = output_columns(with_sd, compared)
            .into_iter()
            .map(|n| match n {
                "t" => (n, Kind::F64, Repetition::REQUIRED),
                "status" => (n, Kind::Utf8, Repetition::REQUIRED),
                _ => (n, Kind::F64, Repetition::OPTIONAL),
            })
            .collect();
        let kinds = columns.iter().map(|c| (c.1, c.2 == Repetition::OPTIONAL)).collect();
        let w = schema(&columns)
            .and_then(|s| SerializedFileWriter::new(f, s, properties()))
            .map_err(|e| write_error(path, e))?;
        Ok(ParquetRows {
            w,
            path: path.into(),
            kinds,
            cols: (0..columns.len()).map(|_| Buffered::default()).collect(),
            with_sd,
            rows: 0,
            statuses: Vec::new(),
        })
    }

    fn status_bytes(&mut self, s: Status) -> ByteArray {
        if let Some((_, b)) = self.statuses.iter().find(|(x, _)| *x == s) {
            return b.clone();
        }
        let b = ByteArray::from(s.to_string().into_bytes());
        self.statuses.push((s, b.clone()));
        b
    }
}

/// Pushes an optional value into a nullable column.
fn push_opt(b: &mut Buffered, x: Option<f64>) {
    match x {
        Some(v) => {
            b.f64s.push(v);
            b.def.push(1);
        }
        None => b.def.push(0),
    }
}

impl RowWriter for ParquetRows {
    fn write(&mut self, r: &OutRec, compared: &[Option<Loads>]) -> Result<(), EstimateError> {
        let status = self.status_bytes(r.status);
        let c = &mut self.cols;
        c[0].f64s.push(r.t);
        for k in 0..4 {
            push_opt(&mut c[1 + k], r.est.map(|e| e[k]));
        }
        c[5].bytes.push(status);
        let mut next = 6;
        if self.with_sd {
            for k in 0..4 {
                push_opt(&mut c[next + k], r.sd.map(|e| e[k]));
            }
            next += 4;
        }
        push_opt(&mut c[next], (!r.cond.is_nan()).then_some(r.cond));
        next += 1;
        // The compared variants' columns (`--compare`), null where the CSV cell is empty.
        for v in compared {
            for k in 0..4 {
                push_opt(&mut c[next + k], v.map(|e| e[k]));
            }
            next += 4;
        }
        self.rows += 1;
        if self.rows % ROW_GROUP == 0 {
            write_group(&mut self.w, &self.kinds, &mut self.cols).map_err(|e| write_error(&self.path, e))?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<(), EstimateError> {
        if self.rows % ROW_GROUP != 0 || self.rows == 0 {
            write_group(&mut self.w, &self.kinds, &mut self.cols).map_err(|e| write_error(&self.path, e))?;
        }
        let path = self.path.clone();
        let mut f = self.w.into_inner().map_err(|e| write_error(&path, e))?;
        f.flush()
            .map_err(|source| crate::safe_output::IoError::new("writing", path, source).into())
    }
}

/// A writer that takes a small CSV table and keeps the file holding it as
/// Parquet: each flush rewrites the file from all the CSV so far, so after the
/// last flush the file is the whole table. A column is INT64 when every
/// non-empty cell is an integer, else DOUBLE when every one is a number, else
/// UTF-8; an empty cell is null.
pub(crate) struct CsvAsParquet {
    csv: Vec<u8>,
    file: File,
}

impl CsvAsParquet {
    pub(crate) fn new(file: File) -> Self {
        CsvAsParquet { csv: Vec::new(), file }
    }
}

impl Write for CsvAsParquet {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.csv.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.set_len(0)?;
        self.file.rewind()?;
        let f = self.file.try_clone()?;
        csv_to_parquet(&self.csv, f).map_err(std::io::Error::other)?;
        self.file.flush()
    }
}

/// The type of a CSV column from its cells.
fn infer(cells: &[&str]) -> Kind {
    let filled = || cells.iter().filter(|c| !c.is_empty());
    if cells.iter().all(|c| c.is_empty()) {
        Kind::F64
    } else if filled().all(|c| c.parse::<i64>().is_ok()) {
        Kind::I64
    } else if filled().all(|c| c.parse::<f64>().is_ok()) {
        Kind::F64
    } else {
        Kind::Utf8
    }
}

/// Writes the CSV table `csv` (with a header) to `out` as one Parquet row group.
fn csv_to_parquet(csv: &[u8], out: File) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut rdr = csv::Reader::from_reader(csv);
    let names: Vec<String> = rdr.headers()?.iter().map(str::to_string).collect();
    let records: Vec<csv::StringRecord> = rdr.records().collect::<Result<_, _>>()?;
    let cells = |j: usize| -> Vec<&str> { records.iter().map(|r| r.get(j).unwrap_or("")).collect() };
    let kinds: Vec<Kind> = (0..names.len()).map(|j| infer(&cells(j))).collect();
    let columns: Vec<(&str, Kind, Repetition)> = names
        .iter()
        .zip(&kinds)
        .map(|(n, k)| (n.as_str(), *k, Repetition::OPTIONAL))
        .collect();
    let mut w = SerializedFileWriter::new(out, schema(&columns)?, properties())?;
    let mut cols: Vec<Buffered> = (0..names.len()).map(|_| Buffered::default()).collect();
    for (j, (b, kind)) in cols.iter_mut().zip(&kinds).enumerate() {
        for c in cells(j) {
            b.def.push(i16::from(!c.is_empty()));
            match (kind, c.is_empty()) {
                (_, true) => {}
                (Kind::I64, false) => b.i64s.push(c.parse()?),
                (Kind::F64, false) => b.f64s.push(c.parse()?),
                (Kind::Utf8, false) => b.bytes.push(ByteArray::from(c)),
            }
        }
    }
    let nullable: Vec<(Kind, bool)> = kinds.iter().map(|k| (*k, true)).collect();
    write_group(&mut w, &nullable, &mut cols)?;
    w.close()?;
    Ok(())
}
