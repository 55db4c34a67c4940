//! Numeric CSV files (a header row, then one row of f64 per sample), written atomically.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so reading a file back
//! gives the same f64 bit for bit (NaN and ±inf are written as `NaN`, `inf`, `-inf`).

use std::path::Path;

use super::atomic::write_atomically;
use super::ReportError;
use crate::safe_output::IoError;

/// Writes `header` and `rows` to `path` as CSV.
///
/// The data go to a temporary file in the same folder, renamed to `path` only when every
/// row is written and flushed; a row whose length differs from the header's is an error
/// and leaves no file behind.
pub fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<(), ReportError> {
    write_atomically(path, |tmp| write_rows(tmp, header, rows))
}

fn write_rows(tmp: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<(), ReportError> {
    let csv_err = |source| ReportError::Csv {
        path: tmp.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(tmp).map_err(csv_err)?;
    w.write_record(header).map_err(csv_err)?;
    for (i, row) in rows.enumerate() {
        if row.len() != header.len() {
            return Err(ReportError::InvalidInput(format!(
                "CSV row {i} has {} values but the header has {} columns",
                row.len(),
                header.len()
            )));
        }
        w.write_record(row.iter().map(|v| number_text(*v))).map_err(csv_err)?;
    }
    w.flush().map_err(|source| IoError::new("flushing", tmp, source).into())
}

/// Shortest round-trip text of a number, in exponent form when very small or
/// very large (`-8.326672684688674e-16`, not thirty zeros); exact either way.
fn number_text(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// Reads a file written by [`write_csv`]: the header and the rows of numbers.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), ReportError> {
    let csv_err = |source| ReportError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut r = csv::Reader::from_path(path).map_err(csv_err)?;
    let header = r.headers().map_err(csv_err)?.iter().map(str::to_string).collect();
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(csv_err)?;
        let line = rec.position().map_or(0, |p| p.line());
        let row = rec
            .iter()
            .map(|cell| parse_cell(path, line, cell))
            .collect::<Result<Vec<f64>, _>>()?;
        rows.push(row);
    }
    Ok((header, rows))
}

fn parse_cell(path: &Path, line: u64, cell: &str) -> Result<f64, ReportError> {
    cell.trim().parse().map_err(|_| ReportError::CsvParse {
        path: path.to_path_buf(),
        line,
        cell: cell.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("tip.csv");
        let rows = vec![
            vec![0.0, 0.1 + 0.2, -1.0 / 3.0],
            vec![1e-300, 12345.678901234567, f64::INFINITY],
            vec![f64::MIN_POSITIVE, -0.0, 6.02214076e23],
        ];
        write_csv(&path, &["t", "x", "y"], rows.clone().into_iter()).unwrap();
        let (header, back) = read_csv(&path).unwrap();
        assert_eq!(header, ["t", "x", "y"]);
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            let a: Vec<u64> = a.iter().map(|v| v.to_bits()).collect();
            let b: Vec<u64> = b.iter().map(|v| v.to_bits()).collect();
            assert_eq!(a, b);
        }
        // Only the final file is left: no temporary sibling.
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n != crate::safe_output::LEDGER)
            .collect();
        assert_eq!(names, ["tip.csv"]);
    }

    #[test]
    fn csv_nan_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.csv");
        write_csv(&path, &["a"], std::iter::once(vec![f64::NAN])).unwrap();
        let (_, back) = read_csv(&path).unwrap();
        assert!(back[0][0].is_nan());
    }

    #[test]
    fn csv_wrong_row_length_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.csv");
        let rows = vec![vec![1.0, 2.0], vec![3.0]];
        let err = write_csv(&path, &["a", "b"], rows.into_iter()).unwrap_err();
        assert!(matches!(err, ReportError::InvalidInput(_)), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn csv_failed_rewrite_keeps_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("keep.csv");
        write_csv(&path, &["a"], std::iter::once(vec![1.0])).unwrap();
        let bad = write_csv(&path, &["a"], std::iter::once(vec![1.0, 2.0]));
        assert!(bad.is_err());
        let (_, back) = read_csv(&path).unwrap();
        assert_eq!(back, vec![vec![1.0]]);
    }

    #[test]
    fn read_csv_reports_non_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("text.csv");
        std::fs::write(&path, "a,b\n1,oops\n").unwrap();
        let err = read_csv(&path).unwrap_err().to_string();
        assert!(err.contains("oops") && err.contains("line 2"), "{err}");
    }
}
