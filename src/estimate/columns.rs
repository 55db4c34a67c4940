//! The columnar log source: a [`Table`] of named columns (a Parquet file, or
//! arrays handed over from Python) read in batches of rows. Each row of a batch
//! is a [`Cells`] like a CSV record, so both feed the reader's same checks
//! (time order, finite values, plausibility) and the same pipeline.

use std::path::PathBuf;

use super::input::Cells;
use super::reader::BATCH;
use super::EstimateError;

/// One column of a batch: its values, and which are present (None: all are).
#[derive(Debug, Clone, Copy)]
pub struct ColumnSlice<'a> {
    pub values: &'a [f64],
    pub valid: Option<&'a [bool]>,
}

/// Consecutive rows of a table; `cols` is indexed like the table's names and
/// holds only the columns the layout uses.
#[derive(Debug, Default)]
pub struct Batch<'a> {
    pub cols: Vec<Option<ColumnSlice<'a>>>,
    pub len: usize,
}

impl<'a> Batch<'a> {
    /// Row `i` of the batch.
    pub fn row(&self, i: usize) -> BatchRow<'_, 'a> {
        BatchRow { batch: self, i }
    }
}

/// One row of a [`Batch`].
pub struct BatchRow<'b, 'a> {
    batch: &'b Batch<'a>,
    i: usize,
}

impl BatchRow<'_, '_> {
    /// The cell as stored: None for a null (or an unread column).
    fn raw(&self, idx: usize) -> Option<f64> {
        let c = self.batch.cols.get(idx).copied().flatten()?;
        if c.valid.is_some_and(|v| !v[self.i]) {
            return None;
        }
        Some(c.values[self.i])
    }
}

impl Cells for BatchRow<'_, '_> {
    #[inline]
    fn number(&self, idx: usize) -> Option<f64> {
        self.raw(idx).filter(|v| v.is_finite())
    }

    fn text(&self, idx: usize) -> String {
        // f64's Display gives `NaN`, `inf`, `-inf` as a CSV reader would see them.
        self.raw(idx).map_or_else(|| "null".to_string(), |v| v.to_string())
    }
}

/// A log stored by columns.
pub trait Table: Send {
    /// The column names, in the table's order.
    fn names(&self) -> &[String];
    /// Prepares to read the columns at `used` (indices into [`Table::names`]);
    /// a column that does not hold numbers is an error naming it and its type.
    fn select(&mut self, used: &[usize]) -> Result<(), EstimateError>;
    /// The next rows (at most [`BATCH`]), or None after the last.
    fn next_batch(&mut self) -> Result<Option<Batch<'_>>, EstimateError>;
}

/// A column handed over in memory: float64 values, or the name of a type that
/// is not numeric (an error only if the column is used).
#[derive(Debug, Clone, Copy)]
pub enum MemColumn<'a> {
    Values(&'a [f64]),
    NotNumeric(&'a str),
}

/// Columns in memory (the Python binding's frames and dicts), read in place.
pub struct MemTable<'a> {
    path: PathBuf,
    names: Vec<String>,
    cols: Vec<MemColumn<'a>>,
    used: Vec<usize>,
    len: usize,
    at: usize,
}

impl<'a> MemTable<'a> {
    /// `label` stands for the file name in messages. Columns of unequal length are an error.
    pub fn new(label: &str, columns: Vec<(String, MemColumn<'a>)>) -> Result<Self, EstimateError> {
        let len = columns
            .iter()
            .find_map(|(_, c)| match c {
                MemColumn::Values(v) => Some(v.len()),
                MemColumn::NotNumeric(_) => None,
            })
            .unwrap_or(0);
        if let Some((name, MemColumn::Values(v))) = columns
            .iter()
            .find(|(_, c)| matches!(c, MemColumn::Values(v) if v.len() != len))
        {
            return Err(EstimateError::Args(format!(
                "`{label}`: column `{name}` has {} rows, the first numeric column has {len}: every column must have the same length",
                v.len()
            )));
        }
        let (names, cols) = columns.into_iter().unzip();
        Ok(MemTable {
            path: PathBuf::from(label),
            names,
            cols,
            used: Vec::new(),
            len,
            at: 0,
        })
    }
}

impl Table for MemTable<'_> {
    fn names(&self) -> &[String] {
        &self.names
    }

    fn select(&mut self, used: &[usize]) -> Result<(), EstimateError> {
        for &i in used {
            if let MemColumn::NotNumeric(ty) = self.cols[i] {
                return Err(EstimateError::ColumnType {
                    path: self.path.clone(),
                    column: self.names[i].clone(),
                    found: ty.to_string(),
                });
            }
        }
        self.used = used.to_vec();
        Ok(())
    }

    fn next_batch(&mut self) -> Result<Option<Batch<'_>>, EstimateError> {
        if self.at >= self.len {
            return Ok(None);
        }
        let (a, b) = (self.at, (self.at + BATCH).min(self.len));
        self.at = b;
        let mut cols = vec![None; self.names.len()];
        for &i in &self.used {
            if let MemColumn::Values(v) = self.cols[i] {
                cols[i] = Some(ColumnSlice {
                    values: &v[a..b],
                    valid: None,
                });
            }
        }
        Ok(Some(Batch { cols, len: b - a }))
    }
}
