//! `estimate --compare`: the compared variants' columns against independent call
//! paths on a reference-simulator log with exact derivatives: the compared Model F
//! (shared kinematics pass) against the primary Model F (batch path), the compared
//! Models 1/2/3/N against the single-call `phi_d2` of those variants on the same
//! rows, and the summary's differences against the columns. Also the flag's errors,
//! a pass that cannot assemble, no allocation per row, the Parquet output and the
//! in-memory table API (about 20 s in debug).

mod common;

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

use clap::Parser;
use linkgen::estimate::compare::{Comparison, LOAD_COLUMNS};
use linkgen::estimate::{run_estimate, EstimateArgs, EstimateError, Summary};
use linkgen::reference::DriveSample;
use linkgen::runtime::{DriveMotion, EvalError, Linkage};
use nalgebra::{Vector2, Vector3};

use common::reference_log::{simulate, sine};
use common::{io_argv, read_csv_cells, EstCli, WeighCli};

#[path = "common/alloc_count.rs"]
mod alloc_count;
use alloc_count::allocations;

const PHI_R: f64 = 4.0 * PI / 3.0;
const PHI0: f64 = 0.0;
const OTHERS: [&str; 4] = ["model_1", "model_2", "model_3", "model_n"];

fn linkage() -> &'static dyn Linkage {
    linkgen::generated::linkage("reverse_six_bar").unwrap()
}

fn est_args(input: &Path, output: &Path, extra: &[&str]) -> EstimateArgs {
    EstCli::parse_from(io_argv("x", input, output, extra)).a
}

/// A drive motion inside the strokes (the travel, the lift and the tilt on sines).
fn drive(t: f64) -> DriveSample {
    let (c, a, w) = ([0.3, 1.6, 2.0], [0.4, 0.3, 0.18], [0.7, 1.1, 1.7]);
    let mut d = DriveSample::default();
    for i in 0..3 {
        let [y, yd, ydd] = sine(a[i], w[i], 0.0, t);
        (d.q[i], d.qd[i], d.qdd[i]) = (c[i] + y, yd, ydd);
    }
    d
}

/// A reference-simulator log with exact derivative columns and cylinder forces, so the
/// command uses every input as logged (no filter, raw forces): 240 rows at 40 Hz.
fn exact_log(path: &Path) {
    let rows = simulate("reverse_six_bar", 240, 40.0, PHI_R, drive);
    let mut s = String::from(
        "t,s_v,l_lift,l_tilt,s_v_dot,s_v_ddot,l_lift_dot,l_lift_ddot,l_tilt_dot,l_tilt_ddot,f_lift,f_tilt\n",
    );
    for x in &rows {
        let d = drive(x.t);
        let cells = [
            x.t, d.q[0], d.q[1], d.q[2], d.qd[0], d.qdd[0], d.qd[1], d.qdd[1], d.qd[2], d.qdd[2], x.f_cyl[0],
            x.f_cyl[1],
        ];
        // Shortest round-trip decimals: the command parses back these very doubles.
        let line: Vec<String> = cells.iter().map(|v| v.to_string()).collect();
        writeln!(s, "{}", line.join(",")).unwrap();
    }
    std::fs::write(path, s).unwrap();
}

/// An output as its header and rows of cells.
struct Table {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Table {
        let (head, rows) = read_csv_cells(path);
        Table { head, rows }
    }

    fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.head))
    }

    /// Column `name` as numbers (None for an empty cell).
    fn values(&self, name: &str) -> Vec<Option<f64>> {
        let j = self.col(name);
        self.rows
            .iter()
            .map(|r| (!r[j].is_empty()).then(|| r[j].parse().unwrap()))
            .collect()
    }

    /// The four load columns of the primary (`suffix` "") or of a compared variant.
    fn loads(&self, suffix: &str) -> [Vec<Option<f64>>; 4] {
        LOAD_COLUMNS.map(|c| self.values(&format!("{c}{suffix}")))
    }
}

/// The largest |a − b| over rows with both values, as a share of max |b|; every
/// row must have both or neither.
fn worst_relative(a: &[Option<f64>], b: &[Option<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    let peak = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0);
    a.iter()
        .zip(b)
        .map(|(x, y)| match (x, y) {
            (Some(x), Some(y)) => (x - y).abs() / peak,
            (None, None) => 0.0,
            _ => panic!("one has a value, the other none"),
        })
        .fold(0.0, f64::max)
}

fn run(dir: &Path, log: &Path, name: &str, flags: &[&str]) -> (Table, Summary) {
    let out = dir.join(format!("{name}.csv"));
    let sum = run_estimate(&est_args(log, &out, flags)).unwrap();
    (Table::read(&out), sum)
}

#[test]
fn compared_columns_match_the_primary_and_the_single_call() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    exact_log(&log);
    let phi_r = ["--phi-r", "4pi/3"];
    // Model F primary, every other variant and Model F itself compared.
    let (f, sum_f) = run(
        dir.path(),
        &log,
        "f",
        &[&phi_r[..], &["--compare", "all,model_f"]].concat(),
    );
    eprintln!("{sum_f}");
    let names: Vec<&str> = sum_f.compared.iter().map(|d| d.variant).collect();
    assert_eq!(names, ["model_1", "model_2", "model_3", "model_n", "model_f"]);
    let mut head = vec!["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status", "cond"];
    let compared_cols: Vec<String> = names
        .iter()
        .flat_map(|v| LOAD_COLUMNS.map(|c| format!("{c}_{v}")))
        .collect();
    head.extend(compared_cols.iter().map(String::as_str));
    assert_eq!(f.head, head);
    assert!(
        f.rows.iter().all(|r| r[5] == "ok" || r[5] == "ill_conditioned"),
        "every row has values"
    );
    assert!(f.rows.iter().filter(|r| r[5] == "ok").count() > 200);

    // The compared Model F (shared pass) against the primary Model F (batch path).
    let primary = f.loads("");
    let shared = f.loads("_model_f");
    for i in 0..4 {
        let w = worst_relative(&shared[i], &primary[i]);
        eprintln!("compared model_f vs primary, {}: {w:.2e} of peak", LOAD_COLUMNS[i]);
        assert!(w <= 1e-12, "{}: {w:e}", LOAD_COLUMNS[i]);
    }

    // Models 1/2/3/N against their single-call Phi_d2 on the rows as logged.
    let cells: Vec<Vec<f64>> = read_csv_cells(&log)
        .1
        .iter()
        .map(|r| r.iter().map(|c| c.parse().unwrap()).collect())
        .collect();
    for v in OTHERS {
        let variant = common::variant("reverse_six_bar", v);
        let single: Vec<[f64; 4]> = cells
            .iter()
            .map(|c| {
                let m = DriveMotion {
                    q: Vector3::new(c[1], c[2], c[3]),
                    qd: Vector3::new(c[4], c[6], c[8]),
                    qdd: Vector3::new(c[5], c[7], c[9]),
                };
                let e = variant.phi_d2(&m, &Vector2::new(c[10], c[11]), PHI_R, PHI0).unwrap();
                [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3]
            })
            .collect();
        let got = f.loads(&format!("_{v}"));
        for i in 0..4 {
            let want: Vec<Option<f64>> = single.iter().map(|e| Some(e[i])).collect();
            let w = worst_relative(&got[i], &want);
            assert!(w <= 1e-12, "{v} {}: {w:e} of peak", LOAD_COLUMNS[i]);
        }
    }

    // Another primary: Model N, with Model F compared. Each side's columns match the other run's.
    let (n, sum_n) = run(
        dir.path(),
        &log,
        "n",
        &[&phi_r[..], &["--variant", "model_n", "--compare", "model_f"]].concat(),
    );
    assert_eq!(sum_n.variant, "model_n");
    let compared_f = n.loads("_model_f");
    let primary_n = n.loads("");
    let shared_n = f.loads("_model_n");
    for i in 0..4 {
        assert!(
            worst_relative(&compared_f[i], &primary[i]) <= 1e-12,
            "model_f as compared, {}",
            LOAD_COLUMNS[i]
        );
        assert!(
            worst_relative(&primary_n[i], &shared_n[i]) <= 1e-12,
            "model_n as primary, {}",
            LOAD_COLUMNS[i]
        );
    }

    // The summary's differences, recomputed from the columns over the ok rows.
    let status = f.col("status");
    let ok: Vec<bool> = f.rows.iter().map(|r| r[status] == "ok").collect();
    for d in &sum_f.compared {
        let other = f.loads(&format!("_{}", d.variant));
        let mut peak = [0.0f64; 4];
        let (mut sum_sq, mut max) = ([0.0f64; 4], [0.0f64; 4]);
        for k in (0..ok.len()).filter(|k| ok[*k]) {
            let p: [f64; 4] = std::array::from_fn(|i| primary[i][k].unwrap());
            let buck = p[1].hypot(p[2]);
            for (i, size) in [p[0].abs(), buck, buck, p[3].abs()].into_iter().enumerate() {
                peak[i] = peak[i].max(size);
                let e = other[i][k].unwrap() - p[i];
                sum_sq[i] += e * e;
                max[i] = max[i].max(e.abs());
            }
        }
        let rows = ok.iter().filter(|o| **o).count();
        assert_eq!((d.rows, d.missing), (rows as u64, 0), "{}", d.variant);
        let rms = d.rms();
        for i in 0..4 {
            assert_eq!(d.peak[i], peak[i], "{} peak {i}", d.variant);
            assert_eq!(d.max[i], max[i], "{} max {i}", d.variant);
            let want = (sum_sq[i] / rows as f64).sqrt();
            assert!(
                (rms[i] - want).abs() <= 1e-12 * want.max(1e-300),
                "{} rms {i}: {} vs {want}",
                d.variant,
                rms[i]
            );
        }
    }
    let self_diff = sum_f.compared.iter().find(|d| d.variant == "model_f").unwrap();
    assert!(self_diff.relative().1.iter().all(|m| *m <= 1e-12), "{self_diff:?}");
    // The simpler models differ from the exact one by far more than rounding.
    let model_1 = &sum_f.compared[0];
    assert!(model_1.relative().1[0] > 1e-3, "{model_1:?}");
    let text = sum_f.to_string();
    assert!(text.contains("compared with model_f on its ok rows"), "{text}");
    assert!(text.contains("    model_n: "), "{text}");
}

#[test]
fn no_compare_flag_changes_nothing_and_bad_names_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    exact_log(&log);
    let (plain, sum) = run(dir.path(), &log, "plain", &[]);
    assert_eq!(
        plain.head,
        ["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status", "cond"]
    );
    assert!(sum.compared.is_empty());
    assert!(!sum.to_string().contains("compared"));
    // The primary's columns are the same bytes with and without --compare.
    let (with, _) = run(dir.path(), &log, "with", &["--compare", "model_1"]);
    assert!(plain.rows.iter().zip(&with.rows).all(|(a, b)| a[..] == b[..a.len()]));
    assert_eq!(with.head.len(), plain.head.len() + 4);

    let out = dir.path().join("bad.csv");
    let list = "model_1, model_2, model_3, model_n, model_f, or `all`";
    for (flag, what) in [
        (
            "model_x",
            "--compare: linkage `reverse_six_bar` has no variant `model_x`",
        ),
        ("model_1,,model_2", "--compare: an empty variant name"),
        ("model_1,model_1", "--compare: variant `model_1` is named twice"),
        ("all,model_2", "--compare: variant `model_2` is named twice"),
    ] {
        let err = run_estimate(&est_args(&log, &out, &["--compare", flag])).unwrap_err();
        assert!(matches!(err, EstimateError::Args(_)), "{err}");
        let msg = err.to_string();
        assert!(msg.contains(what), "{flag}: {msg}");
        if !what.contains("twice") {
            assert!(msg.contains(list), "{flag}: {msg}");
        }
        assert!(!out.exists(), "no output for a bad flag");
    }
    // `weigh` has no --compare.
    let argv = io_argv("x", &log, &out, &["--compare", "all"]);
    assert!(WeighCli::try_parse_from(argv).is_err());
}

#[test]
fn a_pass_that_cannot_assemble_leaves_every_slot_empty_and_nothing_is_allocated() {
    let l = linkage();
    let others: Vec<_> = OTHERS.iter().map(|v| common::variant("reverse_six_bar", v)).collect();
    let cmp = Comparison::new(l, others.clone());
    assert_eq!(
        cmp.column_names()[..4],
        [
            "f_vehicle_model_1",
            "f_buck_x0_model_1",
            "f_buck_y0_model_1",
            "m_buck3_model_1"
        ]
    );
    let mut out = [Some([1.0; 4]); 4];
    // A lift cylinder far longer than the linkage can reach.
    let far = DriveMotion {
        q: Vector3::new(0.0, 9.0, 2.0),
        ..DriveMotion::default()
    };
    let err = cmp.evaluate(&far, [1e5, 1e4], PHI_R, PHI0, &mut out).unwrap_err();
    assert!(
        matches!(err, EvalError::NoAssembly { triangle } if l.triangles().contains(&triangle)),
        "{err:?}"
    );
    assert_eq!(out, [None; 4]);
    // A motion that assembles: every slot is the variant's single call, and none allocates.
    let mut motions = Vec::with_capacity(200);
    for k in 0..200 {
        let d = drive(k as f64 * 0.05);
        motions.push(DriveMotion {
            q: d.q.into(),
            qd: d.qd.into(),
            qdd: d.qdd.into(),
        });
    }
    let before = allocations();
    let mut worst = 0.0f64;
    for m in &motions {
        cmp.evaluate(m, [2e5, 4e4], PHI_R, PHI0, &mut out).unwrap();
        for (v, o) in others.iter().zip(&out) {
            let e = v.phi_d2(m, &Vector2::new(2e5, 4e4), PHI_R, PHI0).unwrap();
            let o = o.unwrap();
            let want = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
            let scale = want.iter().fold(1.0f64, |a, x| a.max(x.abs()));
            worst = (0..4).fold(worst, |w, i| w.max((o[i] - want[i]).abs() / scale));
        }
    }
    assert_eq!(allocations(), before, "a comparison allocated");
    assert!(worst <= 1e-12, "shared pass vs single call: {worst:e}");
}

#[test]
fn the_table_api_and_parquet_carry_the_compared_columns() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    exact_log(&log);
    let flags = ["--compare", "model_n,model_2"];
    let (csv, _) = run(dir.path(), &log, "csv", &flags);
    // The in-memory table (the Python binding's path), with the flags as the CLI parses them.
    let (head, rows) = read_csv_cells(&log);
    let values: Vec<Vec<f64>> = (0..head.len())
        .map(|j| rows.iter().map(|r| r[j].parse().unwrap()).collect())
        .collect();
    let cols = head
        .iter()
        .zip(&values)
        .map(|(h, v)| (h.clone(), linkgen::estimate::columns::MemColumn::Values(v)))
        .collect();
    let mut table = linkgen::estimate::columns::MemTable::new("log", cols).unwrap();
    let words: Vec<String> = flags.iter().map(|s| s.to_string()).collect();
    let args = EstimateArgs::from_flags("log", &words).unwrap();
    let spec = common::spec();
    let (mem, _) =
        linkgen::estimate::estimate_table(&args.log, &mut table, Some((&spec, &common::spec_path()))).unwrap();
    let names: Vec<&str> = mem.columns.iter().map(|c| c.0).collect();
    let csv_names: Vec<&str> = csv.head.iter().map(String::as_str).filter(|h| *h != "status").collect();
    assert_eq!(names, csv_names);
    for (name, v) in &mem.columns {
        let want = csv.values(name);
        assert!(
            v.iter().zip(&want).all(|(a, b)| b.map_or(a.is_nan(), |b| *a == b)),
            "column {name}"
        );
    }
    #[cfg(feature = "parquet")]
    parquet_output_holds_the_csv_doubles(dir.path(), &log, &flags);
}

/// A Parquet output with `--compare` holds the CSV output's doubles (null where the CSV cell is empty).
#[cfg(feature = "parquet")]
fn parquet_output_holds_the_csv_doubles(dir: &Path, log: &Path, flags: &[&str]) {
    let pq = dir.join("out.parquet");
    run_estimate(&est_args(log, &pq, flags)).unwrap();
    let csv = Table::read(&dir.join("csv.csv"));
    let text = common::parquet_csv::parquet_as_csv(&pq);
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    assert_eq!(names, csv.head);
    assert_eq!(text.lines().count() - 1, csv.rows.len());
    for (line, want) in lines.zip(&csv.rows) {
        let cells: Vec<String> = line.split(',').map(String::from).collect();
        assert_eq!(&cells, want);
    }
}
