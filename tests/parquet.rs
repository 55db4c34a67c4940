//! Parquet logs and outputs of `estimate`, `weigh` and `identify`, checked
//! against the CSV path on the same data: a Parquet log written here with the
//! `parquet` crate directly (not through linkgen's writer) must give the very
//! same output bytes as its CSV twin, and a Parquet output must hold the very
//! same doubles as the CSV output. Bad Parquet input must give the CSV path's
//! kinds of errors, located by row and column, and leave no file behind.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::Parser;
use linkgen::estimate::{run_estimate, run_weigh, EstimateArgs, EstimateError};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, FloatType};
use parquet::file::reader::SerializedFileReader;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;

mod common;
use common::{EstCli, WeighCli, IdCli};
use common::io_argv;
use common::parquet_csv::parquet_as_csv;

fn est_args(input: &Path, output: &Path, extra: &[&str]) -> EstimateArgs {
    EstCli::parse_from(io_argv("x", input, output, extra)).a
}

/// A column to write: doubles (None is a null), floats, or strings.
enum Col {
    F64(Vec<Option<f64>>),
    F32(Vec<f32>),
    Str(Vec<String>),
}

/// Writes `cols` as one Parquet file in row groups of `group` rows (nullable columns).
fn write_parquet(path: &Path, cols: &[(&str, Col)], group: usize) {
    let fields: String = cols
        .iter()
        .map(|(n, c)| match c {
            Col::F64(_) => format!("OPTIONAL DOUBLE {n};"),
            Col::F32(_) => format!("REQUIRED FLOAT {n};"),
            Col::Str(_) => format!("REQUIRED BYTE_ARRAY {n} (UTF8);"),
        })
        .collect();
    let schema = Arc::new(parse_message_type(&format!("message log {{ {fields} }}")).unwrap());
    let mut w = SerializedFileWriter::new(File::create(path).unwrap(), schema, Default::default()).unwrap();
    let n = match &cols[0].1 {
        Col::F64(v) => v.len(),
        Col::F32(v) => v.len(),
        Col::Str(v) => v.len(),
    };
    for start in (0..n).step_by(group) {
        let end = (start + group).min(n);
        let mut g = w.next_row_group().unwrap();
        for (_, c) in cols {
            let mut cw = g.next_column().unwrap().unwrap();
            match c {
                Col::F64(v) => {
                    let part = &v[start..end];
                    let values: Vec<f64> = part.iter().flatten().copied().collect();
                    let def: Vec<i16> = part.iter().map(|x| i16::from(x.is_some())).collect();
                    cw.typed::<DoubleType>().write_batch(&values, Some(&def), None).unwrap();
                }
                Col::F32(v) => {
                    cw.typed::<FloatType>().write_batch(&v[start..end], None, None).unwrap();
                }
                Col::Str(v) => {
                    let values: Vec<ByteArray> = v[start..end].iter().map(|s| ByteArray::from(s.as_str())).collect();
                    cw.typed::<ByteArrayType>().write_batch(&values, None, None).unwrap();
                }
            }
            cw.close().unwrap();
        }
        g.close().unwrap();
    }
    w.close().unwrap();
}

/// A log inside the default loader's strokes, with pressures, as CSV text and
/// as the columns of the same doubles (the CSV holds their round-trip decimals).
/// Row 40 is out of the lift stroke (a one-sample spike).
fn log(n: usize) -> (String, Vec<(&'static str, Col)>) {
    let names = ["t", "s_v", "l_lift", "l_tilt", "p_lift_head", "p_lift_rod", "p_tilt_head", "p_tilt_rod"];
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for k in 0..n {
        let t = k as f64 * 0.01;
        let l_lift = if k == 40 { 2.5 } else { 1.6 + 0.25 * (1.1 * t).sin() };
        let row = [
            t,
            0.3 * (0.7 * t).sin(),
            l_lift,
            2.0 + 0.15 * (1.7 * t).sin(),
            100e5 + 20e5 * t.sin(),
            10e5,
            50e5,
            20e5 + 5e5 * t.cos(),
        ];
        for (c, x) in cols.iter_mut().zip(row) {
            c.push(x);
        }
    }
    let mut csv = names.join(",") + "\n";
    for k in 0..n {
        let row: Vec<String> = cols.iter().map(|c| format!("{:?}", c[k])).collect();
        csv += &(row.join(",") + "\n");
    }
    let cols = names
        .into_iter()
        .zip(cols)
        .map(|(n, c)| (n, Col::F64(c.into_iter().map(Some).collect())))
        .collect();
    (csv, cols)
}

fn no_temp_files(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
}

struct Twins {
    dir: tempfile::TempDir,
    csv: PathBuf,
    parquet: PathBuf,
}

/// The same log as CSV and as Parquet (row groups of 97 rows, so batches and
/// row groups do not line up).
fn twins(n: usize) -> Twins {
    let dir = tempfile::tempdir().unwrap();
    let (text, cols) = log(n);
    let csv = dir.path().join("log.csv");
    std::fs::write(&csv, text).unwrap();
    let parquet = dir.path().join("log.parquet");
    write_parquet(&parquet, &cols, 97);
    Twins { dir, csv, parquet }
}

#[test]
fn parquet_log_gives_the_csv_logs_estimates_bit_for_bit() {
    let w = twins(2000);
    for extra in [&[][..], &["--window", "31"][..]] {
        let from_csv = w.dir.path().join("from_csv.csv");
        let from_pq = w.dir.path().join("from_parquet.csv");
        let a = run_estimate(&est_args(&w.csv, &from_csv, extra)).unwrap();
        let b = run_estimate(&est_args(&w.parquet, &from_pq, extra)).unwrap();
        let text = std::fs::read_to_string(&from_csv).unwrap();
        assert_eq!(text, std::fs::read_to_string(&from_pq).unwrap(), "the outputs differ");
        assert_eq!(a.status, b.status);
        assert_eq!(a.read.lines, 2000);
        // Row 40's one-sample jump out of the stroke is a spike, marked and left out of the fits.
        assert!(text.contains("bad_input:spike_l_lift"), "row 40 is a spike");
    }
    // With the 1σ columns: a Parquet output holds the CSV output's doubles.
    let extra = ["--sigma-length", "1e-4", "--sigma-pressure", "5e4"];
    let from_csv = w.dir.path().join("sd.csv");
    let to_pq = w.dir.path().join("sd.parquet");
    run_estimate(&est_args(&w.csv, &from_csv, &extra)).unwrap();
    run_estimate(&est_args(&w.parquet, &to_pq, &extra)).unwrap();
    let text = std::fs::read_to_string(&from_csv).unwrap();
    assert!(text.starts_with("t,f_vehicle,f_buck_x0,f_buck_y0,m_buck3,status,sd_f_vehicle"));
    assert_eq!(parquet_as_csv(&to_pq), text);
    assert!(no_temp_files(w.dir.path()));
}

#[test]
fn format_flag_overrides_the_extension() {
    let w = twins(300);
    let renamed = w.dir.path().join("log.dat");
    std::fs::copy(&w.parquet, &renamed).unwrap();
    let a = w.dir.path().join("a.csv");
    let b = w.dir.path().join("b.csv");
    run_estimate(&est_args(&w.csv, &a, &[])).unwrap();
    run_estimate(&est_args(&renamed, &b, &["--format", "parquet"])).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    // A CSV file read as Parquet is a clear Parquet error, and writes nothing.
    let c = w.dir.path().join("c.csv");
    let err = run_estimate(&est_args(&w.csv, &c, &["--format", "parquet"])).unwrap_err();
    assert!(matches!(err, EstimateError::Parquet { .. }), "{err}");
    assert!(err.to_string().contains("log.csv"), "{err}");
    assert!(!c.exists());
}

#[test]
fn weigh_reads_and_writes_parquet_like_csv() {
    let w = twins(3000);
    let a = w.dir.path().join("cycles.csv");
    let b = w.dir.path().join("cycles.parquet");
    let sa = run_weigh(&WeighCli::parse_from(io_argv("x", &w.csv, &a, &[])).a).unwrap();
    let sb = run_weigh(&WeighCli::parse_from(io_argv("x", &w.parquet, &b, &[])).a).unwrap();
    assert_eq!(sa.read.lines, sb.read.lines);
    assert_eq!(sa.cycles.len(), sb.cycles.len());
    // The Parquet table has the CSV's header (and its rows, typed).
    let csv_head = std::fs::read_to_string(&a).unwrap().lines().next().unwrap().to_string();
    assert_eq!(parquet_as_csv(&b).lines().next().unwrap(), csv_head);
    assert_eq!(parquet_as_csv(&b).lines().count(), sa.cycles.len() + 1);
}

#[test]
fn identify_reads_parquet_through_the_same_reader() {
    let w = twins(600);
    let run = |input: &Path, out: &str| {
        let args = IdCli::parse_from([
            "x",
            "--spec",
            &common::spec_path().display().to_string(),
            "--input",
            &input.display().to_string(),
            "--output",
            &w.dir.path().join(out).display().to_string(),
        ]);
        linkgen::identify::run_identify(&args.a).map(|_| ()).map_err(|e| e.to_string())
    };
    let a = run(&w.csv, "a.toml");
    let b = run(&w.parquet, "b.toml");
    // Same outcome (this log has no load-free excitation worth fitting, so
    // either both fit or both refuse it with the same reason).
    assert_eq!(a.is_ok(), b.is_ok(), "{a:?} vs {b:?}");
    if let (Err(x), Err(y)) = (&a, &b) {
        assert_eq!(x.replace("log.csv", "LOG"), y.replace("log.parquet", "LOG"));
    }
}

/// The Parquet twin of the good log with one column replaced.
fn with_column(n: usize, name: &str, col: Option<Col>) -> (tempfile::TempDir, PathBuf) {
    let (_, mut cols) = log(n);
    let i = cols.iter().position(|(c, _)| *c == name).unwrap();
    match col {
        Some(c) => cols[i].1 = c,
        None => {
            cols.remove(i);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.parquet");
    write_parquet(&p, &cols, 1000);
    (dir, p)
}

fn doubles_with(n: usize, base: impl Fn(usize) -> f64, at: usize, x: Option<f64>) -> Col {
    Col::F64((0..n).map(|k| if k == at { x } else { Some(base(k)) }).collect())
}

#[test]
fn bad_parquet_logs_are_located_errors() {
    let n = 200;
    let lift = |k: usize| 1.6 + 0.25 * (1.1 * k as f64 * 0.01).sin();
    let check = |dir: &tempfile::TempDir, p: &Path, want: &dyn Fn(&EstimateError) -> bool, text: &[&str]| {
        let out = dir.path().join("o.parquet");
        let err = run_estimate(&est_args(p, &out, &[])).unwrap_err();
        let msg = err.to_string();
        assert!(want(&err), "{msg}");
        for t in text {
            assert!(msg.contains(t), "`{t}` not in: {msg}");
        }
        assert!(!out.exists(), "{msg}");
        assert!(no_temp_files(dir.path()));
    };
    let (d, p) = with_column(n, "l_lift", None);
    check(
        &d,
        &p,
        &|e| matches!(e, EstimateError::MissingColumns { .. }),
        &["missing column(s): l_lift", "columns present: t, s_v, l_tilt"],
    );
    let (d, p) = with_column(n, "l_lift", Some(Col::Str((0..n).map(|k| lift(k).to_string()).collect())));
    check(
        &d,
        &p,
        &|e| matches!(e, EstimateError::ColumnType { .. }),
        &["column `l_lift` holds BYTE_ARRAY", "not numbers"],
    );
    let (d, p) = with_column(n, "l_lift", Some(doubles_with(n, lift, 4, Some(f64::NAN))));
    check(
        &d,
        &p,
        &|e| matches!(e, EstimateError::BadCell { line: 5, .. }),
        &["bad.parquet` row 5, column `l_lift`: `NaN` is not a finite number"],
    );
    let (d, p) = with_column(n, "l_lift", Some(doubles_with(n, lift, 2, None)));
    check(
        &d,
        &p,
        &|e| matches!(e, EstimateError::BadCell { line: 3, .. }),
        &["row 3, column `l_lift`: `null` is not a finite number"],
    );
    let (d, p) = with_column(n, "t", Some(doubles_with(n, |k| k as f64 * 0.01, 7, Some(0.0))));
    check(
        &d,
        &p,
        &|e| matches!(e, EstimateError::TimeBackwards { line: 8, prev_line: 7, .. }),
        &["row 8: time goes backwards or repeats", "on row 7"],
    );
    // A FLOAT column is read (widened), not refused.
    let (d, p) = with_column(n, "l_tilt", Some(Col::F32((0..n).map(|_| 2.0).collect())));
    let out = d.path().join("ok.csv");
    run_estimate(&est_args(&p, &out, &[])).unwrap();
    // Not a Parquet file at all, and an empty one.
    let d = tempfile::tempdir().unwrap();
    let junk = d.path().join("junk.parquet");
    std::fs::write(&junk, "t,s_v\n1,2\n").unwrap();
    check(&d, &junk, &|e| matches!(e, EstimateError::Parquet { .. }), &["junk.parquet`: Parquet:"]);
    let empty = d.path().join("empty.parquet");
    std::fs::write(&empty, "").unwrap();
    check(&d, &empty, &|e| matches!(e, EstimateError::Empty { .. }), &["empty.parquet` is empty"]);
}

#[test]
fn parquet_output_is_atomic() {
    let w = twins(300);
    let out = w.dir.path().join("loads.parquet");
    // An earlier run's output (linkgen's own, so a later run may replace it).
    run_estimate(&est_args(&w.csv, &out, &[])).unwrap();
    let previous = std::fs::read(&out).unwrap();
    // A failing run (a bad cell) leaves the previous file as it was, and no temporary file.
    let (_, bad) = with_column(300, "l_lift", None);
    let err = run_estimate(&est_args(&bad, &out, &[])).unwrap_err();
    assert!(!matches!(err, EstimateError::Output(_)), "the log's fault, not the output's: {err}");
    assert_eq!(std::fs::read(&out).unwrap(), previous);
    assert!(no_temp_files(w.dir.path()));
    // The output may not be the input.
    let err = run_estimate(&est_args(&w.parquet, &w.parquet, &[])).unwrap_err();
    assert!(matches!(err, EstimateError::Output(_)), "{err}");
    assert!(SerializedFileReader::new(File::open(&w.parquet).unwrap()).is_ok());
    // A successful run replaces it whole with a Parquet file.
    run_estimate(&est_args(&w.parquet, &out, &[])).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..4], b"PAR1");
    assert_eq!(&bytes[bytes.len() - 4..], b"PAR1");
    assert_eq!(parquet_as_csv(&out).lines().count(), 301);
    assert!(no_temp_files(w.dir.path()));
}
