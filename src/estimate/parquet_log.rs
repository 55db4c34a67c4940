//! A Parquet log as a [`Table`]: the file's flat numeric columns decoded a
//! batch of rows at a time (DOUBLE, FLOAT, INT32 and INT64; nulls kept as
//! nulls), one row group after another, so memory stays a few batches whatever
//! the file's size.

use std::fs::File;
use std::path::{Path, PathBuf};

use parquet::basic::{LogicalType, Type as PhysicalType};
use parquet::column::reader::ColumnReader;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::schema::types::ColumnDescriptor;

use super::columns::{Batch, ColumnSlice, Table};
use super::reader::BATCH;
use super::EstimateError;

/// One selected column's reader in the current row group and its decoded batch.
struct Selected {
    idx: usize,
    reader: Option<ColumnReader>,
    max_def: i16,
    def: Vec<i16>,
    dense: Dense,
    values: Vec<f64>,
    valid: Vec<bool>,
}

/// The physical values as read, before widening to f64.
enum Dense {
    F64(Vec<f64>),
    F32(Vec<f32>),
    I32(Vec<i32>),
    I64(Vec<i64>),
}

pub(crate) struct ParquetTable {
    path: PathBuf,
    file: SerializedFileReader<File>,
    names: Vec<String>,
    selected: Vec<Selected>,
    /// The next row group to open, and the rows left in the open one.
    group: usize,
    left: usize,
}

fn parquet_error(path: &Path, e: parquet::errors::ParquetError) -> EstimateError {
    EstimateError::Parquet {
        path: path.into(),
        reason: e.to_string(),
    }
}

impl ParquetTable {
    /// Opens `path` and reads its footer (the schema); no rows yet.
    pub(crate) fn open(path: &Path) -> Result<Self, EstimateError> {
        let f = File::open(path).map_err(|source| EstimateError::from(crate::safe_output::IoError::new("opening", path, source)))?;
        if f.metadata().map(|m| m.len()).unwrap_or(0) == 0 {
            return Err(EstimateError::Empty { path: path.into() });
        }
        let file = SerializedFileReader::new(f).map_err(|e| parquet_error(path, e))?;
        let names = file
            .metadata()
            .file_metadata()
            .schema_descr()
            .columns()
            .iter()
            .map(|c| c.path().string())
            .collect();
        Ok(ParquetTable {
            path: path.into(),
            file,
            names,
            selected: Vec::new(),
            group: 0,
            left: 0,
        })
    }

    /// Opens the next non-empty row group's column readers; false after the last.
    fn next_group(&mut self) -> Result<bool, EstimateError> {
        while self.group < self.file.num_row_groups() {
            let g = self.file.get_row_group(self.group).map_err(|e| parquet_error(&self.path, e))?;
            self.group += 1;
            self.left = usize::try_from(g.metadata().num_rows()).unwrap_or(0);
            for s in &mut self.selected {
                s.reader = Some(g.get_column_reader(s.idx).map_err(|e| parquet_error(&self.path, e))?);
            }
            if self.left > 0 {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// Why a column cannot be read as numbers, if it cannot: its type, as Parquet names it.
fn not_numeric(c: &ColumnDescriptor) -> Option<String> {
    let numeric = matches!(
        c.physical_type(),
        PhysicalType::DOUBLE | PhysicalType::FLOAT | PhysicalType::INT32 | PhysicalType::INT64
    );
    // A timestamp, date or decimal is stored as an integer but is not a number in SI units.
    let plain = matches!(c.logical_type_ref(), None | Some(LogicalType::Integer { .. }));
    if numeric && plain && c.max_rep_level() == 0 {
        return None;
    }
    let mut found = c.physical_type().to_string();
    if let Some(l) = c.logical_type_ref() {
        found += &format!(" ({l:?})");
    }
    if c.max_rep_level() > 0 {
        found += ", repeated";
    }
    Some(found)
}

impl Table for ParquetTable {
    fn names(&self) -> &[String] {
        &self.names
    }

    fn select(&mut self, used: &[usize]) -> Result<(), EstimateError> {
        let schema = self.file.metadata().file_metadata().schema_descr_ptr();
        self.selected.clear();
        for &idx in used {
            let c = schema.column(idx);
            if let Some(found) = not_numeric(&c) {
                return Err(EstimateError::ColumnType {
                    path: self.path.clone(),
                    column: self.names[idx].clone(),
                    found,
                });
            }
            let dense = match c.physical_type() {
                PhysicalType::FLOAT => Dense::F32(Vec::new()),
                PhysicalType::INT32 => Dense::I32(Vec::new()),
                PhysicalType::INT64 => Dense::I64(Vec::new()),
                _ => Dense::F64(Vec::new()),
            };
            self.selected.push(Selected {
                idx,
                reader: None,
                max_def: c.max_def_level(),
                def: Vec::with_capacity(BATCH),
                dense,
                values: Vec::with_capacity(BATCH),
                valid: Vec::with_capacity(BATCH),
            });
        }
        Ok(())
    }

    fn next_batch(&mut self) -> Result<Option<Batch<'_>>, EstimateError> {
        if self.left == 0 && !self.next_group()? {
            return Ok(None);
        }
        let n = self.left.min(BATCH);
        self.left -= n;
        for s in &mut self.selected {
            s.read(n).map_err(|reason| EstimateError::Parquet {
                path: self.path.clone(),
                reason: format!("column `{}`: {reason}", self.names[s.idx]),
            })?;
        }
        let mut cols = vec![None; self.names.len()];
        for s in &self.selected {
            cols[s.idx] = Some(ColumnSlice {
                values: &s.values,
                valid: (s.valid.len() == n).then_some(&s.valid[..]),
            });
        }
        Ok(Some(Batch { cols, len: n }))
    }
}

impl Selected {
    /// Decodes the next `n` rows into `values` (nulls as NaN, flagged in `valid`).
    fn read(&mut self, n: usize) -> Result<(), String> {
        self.def.clear();
        let reader = self.reader.as_mut().ok_or("no reader")?;
        let (records, _, levels) = match (reader, &mut self.dense) {
            (ColumnReader::DoubleColumnReader(r), Dense::F64(v)) => read_into(r, n, &mut self.def, v),
            (ColumnReader::FloatColumnReader(r), Dense::F32(v)) => read_into(r, n, &mut self.def, v),
            (ColumnReader::Int32ColumnReader(r), Dense::I32(v)) => read_into(r, n, &mut self.def, v),
            (ColumnReader::Int64ColumnReader(r), Dense::I64(v)) => read_into(r, n, &mut self.def, v),
            _ => return Err("the column's type changed between row groups".into()),
        }
        .map_err(|e| e.to_string())?;
        if records != n {
            return Err(format!("{records} of the row group's {n} remaining rows could be read"));
        }
        self.values.clear();
        let widened: &mut dyn Iterator<Item = f64> = match &self.dense {
            Dense::F64(v) => &mut v.iter().copied(),
            Dense::F32(v) => &mut v.iter().map(|&x| f64::from(x)),
            Dense::I32(v) => &mut v.iter().map(|&x| f64::from(x)),
            Dense::I64(v) => &mut v.iter().map(|&x| x as f64),
        };
        self.valid.clear();
        if self.max_def == 0 || levels == 0 {
            self.values.extend(widened);
            return Ok(());
        }
        // Nullable column: values are dense, the definition levels place them.
        for &d in &self.def {
            let present = d == self.max_def;
            self.valid.push(present);
            self.values.push(if present { widened.next().unwrap_or(f64::NAN) } else { f64::NAN });
        }
        Ok(())
    }
}

/// One typed read of `n` records (the buffers are cleared first).
fn read_into<T: parquet::data_type::DataType>(
    r: &mut parquet::column::reader::ColumnReaderImpl<T>,
    n: usize,
    def: &mut Vec<i16>,
    values: &mut Vec<T::T>,
) -> parquet::errors::Result<(usize, usize, usize)> {
    values.clear();
    r.read_records(n, Some(def), None, values)
}
