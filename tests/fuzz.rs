//! Property-based fuzzing on stable Rust (proptest) of everything that takes a
//! user's input: the CSV reader behind `estimate`, the spec reader, the streaming
//! estimator and the generated functions.
//!
//! The rules: no panic; no NaN or infinity in any output cell; every rejection
//! carries a located reason (the file, and the line for a line's fault); the
//! output is complete or absent (no partial file, no temporary file left).
//!
//! The normal tests run 2 000 cases per target (`LINKGEN_FUZZ_CASES` overrides);
//! `cargo test --release --test fuzz -- --ignored` runs 100 000 per target.

use std::path::Path;

use clap::Parser;
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

use linkgen::estimate::input::DERIVATIVES;
use linkgen::estimate::{
    eval, run_estimate, EstimateError, InputCovariance, NoiseSd, Sample, StreamingConfig,
    StreamingEstimator, Strokes,
};
use linkgen::runtime::DriveMotion;

mod common;
use common::EstCli;
use common::{io_argv, spec_path};

const LONG_RUN: u32 = 100_000;

fn cases() -> u32 {
    std::env::var("LINKGEN_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000)
}

/// Runs `body` on `n` generated cases; panics (with the shrunk case) on a failure.
fn fuzz<S: Strategy>(name: &str, n: u32, strategy: S, body: impl Fn(S::Value) -> Result<(), TestCaseError>)
where
    S::Value: std::fmt::Debug,
{
    let config = Config {
        cases: n,
        failure_persistence: None,
        max_shrink_iters: 2_000,
        ..Config::default()
    };
    let mut runner = TestRunner::new_with_rng(
        config,
        proptest::test_runner::TestRng::deterministic_rng(proptest::test_runner::RngAlgorithm::ChaCha),
    );
    let start = std::time::Instant::now();
    if let Err(e) = runner.run(&strategy, body) {
        panic!("{name}: {e}");
    }
    eprintln!("{name}: {n} cases, 0 failures, {:.1} s", start.elapsed().as_secs_f64());
}

// ------------------------------------------------------------------ CSV reader

/// A fuzz target's two tests: the normal run ([`cases`]) and the ignored
/// 100 000-case run, on the same strategy and body.
macro_rules! fuzz_target {
    ($normal:ident, $long:ident, $name:literal, $strategy:ident, $body:ident) => {
        #[test]
        fn $normal() {
            fuzz($name, cases(), $strategy(), $body);
        }

        #[test]
        #[ignore = "100 000 cases: run with --release -- --ignored"]
        fn $long() {
            fuzz($name, LONG_RUN, $strategy(), $body);
        }
    };
}

const COLUMN_SETS: [&[&str]; 4] = [
    &["t", "s_v", "l_lift", "l_tilt", "f_lift", "f_tilt"],
    &[
        "t",
        "v_vehicle",
        "l_lift",
        "l_tilt",
        "p_lift_head",
        "p_lift_rod",
        "p_tilt_head",
        "p_tilt_rod",
    ],
    // Every channel's logged derivatives, by the reader's own names.
    &[
        "t",
        "s_v",
        "l_lift",
        "l_tilt",
        DERIVATIVES[0][0],
        DERIVATIVES[0][1],
        DERIVATIVES[1][0],
        DERIVATIVES[1][1],
        DERIVATIVES[2][0],
        DERIVATIVES[2][1],
        "f_lift",
        "f_tilt",
        "phi0",
    ],
    &["t", "s_v", "l_lift", "l_tilt", "f_lift", "f_tilt", "phi_r", "comment"],
];

/// A plausible value for `column` at row `i`.
fn plausible(column: &str, i: usize, x: f64) -> String {
    match column {
        "t" => format!("{}", i as f64 * 0.01),
        "s_v" | "v_vehicle" => format!("{}", 0.2 * x),
        "l_lift" => format!("{}", 1.6 + 0.3 * x),
        "l_tilt" => format!("{}", 1.85 + 0.1 * x),
        "f_lift" => format!("{}", 1.5e5 + 5e4 * x),
        "f_tilt" => format!("{}", 2e4 * x),
        "p_lift_head" | "p_tilt_head" => format!("{}", 1.2e7 + 5e6 * x),
        "p_lift_rod" | "p_tilt_rod" => format!("{}", 2e6),
        "phi0" => format!("{}", 0.05 * x),
        "phi_r" => "4.18879".into(),
        "comment" => "x".into(),
        _ => format!("{}", 0.1 * x),
    }
}

/// A hostile cell.
fn glitch() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e300".to_string()),
        Just("-1e300".to_string()),
        Just("\"1.5\"".to_string()),
        Just("\"a,b\"".to_string()),
        Just("0x10".to_string()),
        Just("1,5".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        "[ -~]{0,8}",
        "\\PC{0,4}",
    ]
}

#[derive(Debug, Clone)]
struct CsvCase {
    bytes: Vec<u8>,
    flags: Vec<&'static str>,
}

/// The header of column set `set` after the shape edits that touch it: rotated
/// (by the seed), a column duplicated (edit 0) or dropped (1), an empty name (2).
fn edited_header(set: usize, r: u64, shape_edits: &[u8]) -> Vec<String> {
    let mut cols: Vec<String> = COLUMN_SETS[set].iter().map(|s| s.to_string()).collect();
    if r % 3 == 0 {
        let k = (r as usize / 3) % cols.len();
        cols.rotate_left(k);
    }
    for e in shape_edits {
        match e {
            0 => {
                let dup = cols[(r as usize) % cols.len()].clone();
                cols.push(dup);
            }
            1 if cols.len() > 1 => {
                let k = (r as usize / 7) % cols.len();
                cols.remove(k);
            }
            2 => cols.push(String::new()),
            _ => {}
        }
    }
    cols
}

/// Row `i` of `n_rows` after the shape edits that touch rows: an extra field (edit 3),
/// a blank line (4), the last line cut short (5), a repeated time (6).
fn shaped_row(mut line: String, i: usize, n_rows: usize, shape_edits: &[u8]) -> String {
    for e in shape_edits {
        match e {
            3 if i == n_rows / 2 => line.push_str(",9"),
            4 if i == n_rows / 3 => line.clear(), // a blank line
            5 if i + 1 == n_rows => {
                let cut = line.len() / 2;
                line.truncate(floor_boundary(&line, cut));
            }
            6 if i == 1 => line = line.replace(&plausible("t", 1, 0.0), "0"), // time repeats
            _ => {}
        }
    }
    line
}

/// A log of plausible rows with the header edits, glitched cells (row, column, text),
/// the row edits, CRLF line ends (edit 7) and an optional final newline.
fn structured_log(
    set: usize,
    r: u64,
    n_rows: usize,
    glitches: &[(usize, usize, String)],
    shape_edits: &[u8],
    trailing_nl: bool,
) -> Vec<u8> {
    let cols = edited_header(set, r, shape_edits);
    let mut lines: Vec<String> = vec![cols.join(",")];
    for i in 0..n_rows {
        let x = ((i as f64) * 0.37 + (r % 100) as f64).sin();
        let mut cells: Vec<String> = cols.iter().map(|c| plausible(c, i, x)).collect();
        for (row, c, g) in glitches {
            if *row == i && !cells.is_empty() {
                let k = c % cells.len();
                cells[k] = g.clone();
            }
        }
        lines.push(shaped_row(cells.join(","), i, n_rows, shape_edits));
    }
    let mut text = lines.join(if shape_edits.contains(&7) { "\r\n" } else { "\n" });
    if trailing_nl {
        text.push('\n');
    }
    text.into_bytes()
}

fn csv_case() -> impl Strategy<Value = CsvCase> {
    let structured = (
        0..COLUMN_SETS.len(),
        any::<u64>(),
        0usize..40,
        prop::collection::vec((0usize..40, 0usize..14, glitch()), 0..4),
        prop::collection::vec(0u8..8, 0..3),
        any::<bool>(),
    )
        .prop_map(|(set, seed, n_rows, glitches, shape_edits, trailing_nl)| {
            structured_log(set, seed, n_rows, &glitches, &shape_edits, trailing_nl)
        });
    let bytes = prop_oneof![
        8 => structured,
        1 => prop::collection::vec(any::<u8>(), 0..200),
        1 => "[-0-9a-z_,.\n\" e]{0,300}".prop_map(String::into_bytes),
    ];
    let flags = prop::collection::vec(
        prop::sample::select(vec![
            "--keep-going",
            "--bar",
            "--window=5",
            "--window=9",
            "--order=2",
            "--sigma-length=1e-4",
            "--sigma-force=100",
            "--sigma-pressure=1e4",
            "--max-failed-share=50%",
        ]),
        0..3,
    );
    (bytes, flags).prop_map(|(bytes, mut flags)| {
        flags.sort();
        flags.dedup_by_key(|f| f.split('=').next().unwrap_or(f).to_string());
        CsvCase { bytes, flags }
    })
}

/// The largest char boundary of `s` at or below `i`.
fn floor_boundary(s: &str, i: usize) -> usize {
    let mut i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "in.csv" && n != linkgen::safe_output::LEDGER)
        .collect()
}

/// Every cell of a successful output: a status, finite numbers or empty value cells.
fn check_output(out: &Path, rows_written: u64) -> Result<(), TestCaseError> {
    let mut r = csv::Reader::from_path(out).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    prop_assert_eq!(
        &h[..6],
        ["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status"]
    );
    let mut n = 0u64;
    for rec in r.records() {
        let rec = rec.map_err(|e| TestCaseError::fail(format!("output unreadable: {e}")))?;
        n += 1;
        prop_assert_eq!(rec.len(), h.len());
        let status = &rec[5];
        prop_assert!(!status.is_empty());
        for (i, cell) in rec.iter().enumerate() {
            if i == 5 {
                continue;
            }
            let value_cell = i != 0;
            // `ok` and `ill_conditioned` rows carry values (the latter flagged as not
            // to be trusted); every other status leaves the value cells empty.
            let with_values = status == "ok" || status == "ill_conditioned";
            if cell.is_empty() {
                prop_assert!(value_cell && !with_values, "empty cell {i} in a `{}` row", status);
                continue;
            }
            let v: f64 = cell
                .parse()
                .map_err(|_| TestCaseError::fail(format!("cell `{cell}`")))?;
            prop_assert!(v.is_finite(), "non-finite cell `{}`", cell);
            prop_assert!(!value_cell || with_values, "a value in a `{}` row", status);
        }
    }
    prop_assert_eq!(n, rows_written);
    Ok(())
}

fn csv_body(case: CsvCase) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let output = dir.path().join("out.csv");
    std::fs::write(&input, &case.bytes).unwrap();
    let argv = io_argv("x", &input, &output, &case.flags);
    let args = EstCli::try_parse_from(argv)
        .map_err(|e| TestCaseError::fail(e.to_string()))?
        .a;
    match run_estimate(&args) {
        Ok(summary) => {
            check_output(&output, summary.rows_written)?;
            let mut expected = vec!["out.csv".to_string()];
            if args.log.keep_going {
                expected.push("out.csv.rejects.csv".into());
            }
            let mut left = leftovers(dir.path());
            left.sort();
            prop_assert_eq!(left, expected);
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert_eq!(leftovers(dir.path()), Vec::<String>::new(), "{}", msg);
            let line_fault = matches!(
                e,
                EstimateError::BadCell { .. }
                    | EstimateError::TimeBackwards { .. }
                    | EstimateError::FieldCount { .. }
                    | EstimateError::Truncated { .. }
                    | EstimateError::DuplicateColumn { .. }
            );
            if let EstimateError::Args(_) = e {
                // A flag that does not fit the log's columns: the flag is named.
                prop_assert!(msg.contains("--"), "{}", msg);
            } else {
                prop_assert!(msg.contains(&input.display().to_string()), "not located: {}", msg);
            }
            if line_fault {
                prop_assert!(msg.contains("line "), "no line: {}", msg);
            }
        }
    }
    Ok(())
}

fuzz_target!(fuzz_csv_reader, fuzz_csv_reader_long, "csv reader", csv_case, csv_body);

// ------------------------------------------------------------------ spec reader

#[derive(Debug, Clone)]
enum SpecEdit {
    DeleteLine(usize),
    DuplicateLine(usize),
    Number(usize, String),
    Truncate(usize),
    Insert(usize, String),
}

fn spec_edit() -> impl Strategy<Value = SpecEdit> {
    let number = prop_oneof![
        Just("-1.0".to_string()),
        Just("0".to_string()),
        Just("0.0".to_string()),
        Just("1e308".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("\"x\"".to_string()),
        Just("[]".to_string()),
        Just("true".to_string()),
        any::<f64>()
            .prop_filter("toml float", |v| v.is_finite())
            .prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ];
    prop_oneof![
        any::<usize>().prop_map(SpecEdit::DeleteLine),
        any::<usize>().prop_map(SpecEdit::DuplicateLine),
        (any::<usize>(), number).prop_map(|(i, v)| SpecEdit::Number(i, v)),
        any::<usize>().prop_map(SpecEdit::Truncate),
        (any::<usize>(), "[ -~\n]{0,12}").prop_map(|(i, s)| SpecEdit::Insert(i, s)),
    ]
}

fn apply(text: &str, e: &SpecEdit) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return format!("{text}\n");
    }
    match e {
        SpecEdit::DeleteLine(i) => {
            lines.remove(i % lines.len());
        }
        SpecEdit::DuplicateLine(i) => {
            let l = lines[i % lines.len()].clone();
            lines.insert(i % lines.len(), l);
        }
        SpecEdit::Number(i, v) => {
            // The i-th `key = number` line (mod their count) gets a new value.
            let numeric: Vec<usize> = (0..lines.len())
                .filter(|&k| {
                    lines[k].split_once('=').is_some_and(|(_, r)| {
                        r.trim()
                            .starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '[')
                    })
                })
                .collect();
            if !numeric.is_empty() {
                let k = numeric[i % numeric.len()];
                let key = lines[k].split_once('=').map(|(a, _)| a.to_string()).unwrap_or_default();
                lines[k] = format!("{key}= {v}");
            }
        }
        SpecEdit::Truncate(i) => {
            let t = lines.join("\n");
            let cut = floor_boundary(&t, i % (t.len() + 1));
            return t[..cut].to_string();
        }
        SpecEdit::Insert(i, s) => {
            let t = lines.join("\n");
            let at = floor_boundary(&t, i % (t.len() + 1));
            return format!("{}{}{}", &t[..at], s, &t[at..]);
        }
    }
    lines.join("\n")
}

fn spec_body(edits: Vec<SpecEdit>) -> Result<(), TestCaseError> {
    let base = std::fs::read_to_string(spec_path()).unwrap();
    let text = edits.iter().fold(base, |t, e| apply(&t, e));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("reverse_six_bar.toml");
    std::fs::write(&path, &text).unwrap();
    let shown = path.display().to_string();
    match linkgen::spec::Spec::from_path(&path) {
        Err(e) => prop_assert!(e.to_string().contains(&shown), "not located: {}", e),
        Ok(spec) => {
            let _ = Strokes::from_spec(&spec);
            let _ = linkgen::estimate::Areas::from_spec(&spec);
            match linkgen::validation::Setup::from_spec(&path, spec) {
                Ok(_) => {}
                Err(e) => prop_assert!(e.to_string().contains(&shown), "not located: {}", e),
            }
        }
    }
    Ok(())
}

fn spec_case() -> impl Strategy<Value = Vec<SpecEdit>> {
    prop::collection::vec(spec_edit(), 1..4)
}

fuzz_target!(
    fuzz_spec_reader,
    fuzz_spec_reader_long,
    "spec reader",
    spec_case,
    spec_body
);

// ------------------------------------------------------------------ streaming estimator

/// A value: mostly plausible around `centre`, sometimes hostile.
fn channel(centre: f64, spread: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => (-1.0f64..1.0).prop_map(move |x| centre + spread * x),
        1 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(1e300),
            Just(-1e300),
            Just(0.0)
        ],
        1 => any::<f64>(),
    ]
}

fn sample() -> impl Strategy<Value = (f64, [f64; 7])> {
    (
        prop_oneof![8 => 0.001f64..0.05, 1 => -0.05f64..0.0, 1 => any::<f64>()],
        (
            channel(0.0, 1.0),
            channel(1.6, 0.5),
            channel(1.85, 0.2),
            channel(1.5e5, 1e5),
            channel(0.0, 5e4),
            channel(0.0, 0.2),
            channel(4.19, 3.0),
        ),
    )
        .prop_map(|(dt, (a, b, c, d, e, f, g))| (dt, [a, b, c, d, e, f, g]))
}

#[derive(Debug, Clone)]
struct StreamCase {
    order: usize,
    delay: usize,
    noise: bool,
    samples: Vec<(f64, [f64; 7])>,
}

fn stream_case() -> impl Strategy<Value = StreamCase> {
    (
        2usize..=3,
        0usize..15,
        any::<bool>(),
        prop::collection::vec(sample(), 1..40),
    )
        .prop_map(|(order, delay, noise, samples)| StreamCase {
            order,
            delay,
            noise,
            samples,
        })
}

/// A shipped linkage's strokes (the spec parsed once: parsing is most of a case's time).
fn strokes_of(name: &str) -> Strokes {
    static CACHE: std::sync::Mutex<Vec<(String, Strokes)>> = std::sync::Mutex::new(Vec::new());
    let mut c = CACHE.lock().unwrap();
    if let Some((_, s)) = c.iter().find(|(n, _)| n == name) {
        return s.clone();
    }
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("model/{name}.toml"));
    let s = Strokes::from_spec(&linkgen::spec::Spec::from_path(&file).unwrap()).unwrap();
    c.push((name.to_string(), s.clone()));
    s
}

fn stream_body(case: StreamCase) -> Result<(), TestCaseError> {
    let linkage = linkgen::generated::linkage("reverse_six_bar").unwrap();
    let variant = linkage
        .variants()
        .iter()
        .copied()
        .find(|v| v.name() == "model_f")
        .unwrap();
    let noise = case.noise.then_some(NoiseSd {
        channel: [1e-4, 1e-4, 1e-4],
        force: [100.0, 100.0],
        phi0: 1e-3,
        phi0_constant: false,
    });
    let cfg = StreamingConfig {
        order: case.order,
        delay: case.delay,
        noise,
    };
    let mut est = StreamingEstimator::<15>::new(variant, strokes_of("reverse_six_bar"), cfg)
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    let mut t = 0.0;
    for (dt, v) in &case.samples {
        t += dt;
        let s = Sample {
            t,
            s_v: v[0],
            l_lift: v[1],
            l_tilt: v[2],
            f_lift: v[3],
            f_tilt: v[4],
            phi0: v[5],
            phi_r: v[6],
        };
        if let Some(out) = est.push(&s) {
            // `ok` and `ill_conditioned` carry an estimate; no other status does.
            let with_values = matches!(out.status, eval::Status::Ok | eval::Status::IllConditioned);
            match (with_values, out.estimate) {
                (true, Some(e)) => {
                    for x in [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3] {
                        prop_assert!(x.is_finite(), "`{}` row with {:?}", out.status, e);
                    }
                    if let Some(sd) = out.sd {
                        prop_assert!(sd.iter().all(|x| x.is_finite() && *x >= 0.0), "sd {:?}", sd);
                    }
                }
                (true, None) => prop_assert!(false, "`{}` without an estimate", out.status),
                (false, e) => prop_assert!(e.is_none(), "`{}` row with an estimate", out.status),
            }
        }
    }
    Ok(())
}

fuzz_target!(
    fuzz_streaming_estimator,
    fuzz_streaming_estimator_long,
    "streaming estimator",
    stream_case,
    stream_body
);

// ------------------------------------------------------------------ generated functions

#[derive(Debug, Clone)]
struct GenCase {
    linkage: usize,
    q: [f64; 3],
    qd: [f64; 3],
    qdd: [f64; 3],
    f: [f64; 2],
    phi_r: f64,
    phi0: f64,
}

fn gen_case() -> impl Strategy<Value = GenCase> {
    let any3 = || [channel(0.0, 2.0), channel(1.6, 0.6), channel(1.8, 0.5)];
    (
        0usize..linkgen::generated::LINKAGES.len(),
        any3(),
        [channel(0.0, 2.0), channel(0.0, 0.5), channel(0.0, 0.5)],
        [channel(0.0, 5.0), channel(0.0, 5.0), channel(0.0, 5.0)],
        [channel(1.5e5, 2e5), channel(0.0, 1e5)],
        channel(4.19, 4.0),
        channel(0.0, 0.3),
    )
        .prop_map(|(linkage, q, qd, qdd, f, phi_r, phi0)| GenCase {
            linkage,
            q,
            qd,
            qdd,
            f,
            phi_r,
            phi0,
        })
}

fn gen_body(c: GenCase) -> Result<(), TestCaseError> {
    let l = linkgen::generated::LINKAGES[c.linkage];
    let strokes = strokes_of(l.name());
    let m = DriveMotion {
        q: Vector3::from(c.q),
        qd: Vector3::from(c.qd),
        qdd: Vector3::from(c.qdd),
    };
    let f = Vector2::from(c.f);
    let all_finite = c.q.iter().chain(&c.qd).chain(&c.qdd).chain(&c.f).all(|x| x.is_finite())
        && c.phi_r.is_finite()
        && c.phi0.is_finite();
    let bounded =
        c.q.iter()
            .chain(&c.qd)
            .chain(&c.qdd)
            .chain(&c.f)
            .chain([&c.phi_r, &c.phi0])
            .all(|x| !x.is_finite() || x.abs() <= 1e7);
    let kin = l.phi_k2(&m);
    if !all_finite && c.q.iter().chain(&c.qd).chain(&c.qdd).any(|x| !x.is_finite()) {
        prop_assert!(kin.is_err(), "non-finite motion accepted by phi_k2");
    }
    if let Ok(j) = &kin {
        let _ = l.tip(j);
    }
    let cov = InputCovariance {
        channel: [[[1e-8, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-4]]; 3],
        bias: [[1e-6, 1e-4, 1e-2]; 3],
        force: [1e4, 1e4],
        force_bias: [0.0; 2],
        phi0: 1e-6,
    };
    for v in l.variants() {
        let d2 = v.phi_d2(&m, &f, c.phi_r, c.phi0);
        let jac = v.phi_d2_jacobian(&m, &f, c.phi_r, c.phi0);
        // Finite inputs can overflow (l_tilt_dot = 1e300 gives inf − inf = NaN in an
        // Ok result; `evaluate` below turns that into `singular`), so the raw
        // functions are held to finite results only for physical magnitudes.
        if bounded {
            // A variant checks the inputs it uses (Model 2 has no tilt-rate term):
            // a non-finite input is refused, or it did not reach the result.
            if let Ok(e) = &d2 {
                let x = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
                prop_assert!(
                    x.iter().all(|x| x.is_finite()),
                    "{}: non-finite input gave {:?}",
                    v.name(),
                    e
                );
            }
            if let Ok(j) = &jac {
                prop_assert!(
                    j.jacobian.iter().all(|x| x.is_finite()),
                    "{}: non-finite input gave a non-finite Jacobian",
                    v.name()
                );
            }
        }
        let _ = v.phi_d1(&m, c.phi0);
        // Through the runtime check: a status with values (ok, ill_conditioned) always
        // carries finite loads and σ; every other status carries none.
        let cond = eval::Conditioning::default();
        for cov in [None, Some(&cov)] {
            let e = eval::evaluate(*v, &strokes, &m, c.f, c.phi_r, c.phi0, cov, &cond);
            if matches!(e.status, eval::Status::Ok | eval::Status::IllConditioned) {
                let est = e.estimate.expect("a status with values carries an estimate");
                for x in [est.f_vehicle, est.f_buck_x0, est.f_buck_y0, est.m_buck3] {
                    prop_assert!(x.is_finite(), "{}: ok with {:?}", v.name(), est);
                }
                if let Some(sd) = e.sd {
                    prop_assert!(sd.iter().all(|x| x.is_finite()), "{}: sd {:?}", v.name(), sd);
                }
            } else {
                prop_assert!(e.estimate.is_none());
            }
        }
    }
    Ok(())
}

fuzz_target!(
    fuzz_generated_functions,
    fuzz_generated_functions_long,
    "generated functions",
    gen_case,
    gen_body
);
