//! Throughput of `linkgen estimate` (rows/s) on a generated 1M-row log, against
//! the CSV reader alone (parse every field) and reader + writer without the
//! estimate, to show where the time goes.
//!
//! Run with `cargo bench --bench estimate_throughput`. The log is written once
//! into a temporary folder in the setup (about 80 MB).

use std::f64::consts::PI;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use clap::Parser;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use linkgen::estimate::{run_estimate, EstimateArgs};

const ROWS: usize = 1_000_000;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    a: EstimateArgs,
}

/// A smooth motion inside the strokes at 100 Hz with plausible cylinder forces.
fn write_log(path: &Path, derivatives: bool) {
    let mut w = BufWriter::new(std::fs::File::create(path).unwrap());
    if derivatives {
        writeln!(
            w,
            "t,s_v,l_lift,l_tilt,s_v_dot,s_v_ddot,l_lift_dot,l_lift_ddot,l_tilt_dot,l_tilt_ddot,f_lift,f_tilt"
        )
        .unwrap();
    } else {
        writeln!(w, "t,s_v,l_lift,l_tilt,f_lift,f_tilt").unwrap();
    }
    let (wv, c, a) = ([0.7, 1.1, 1.7], [0.3, 1.6, 2.0], [0.4, 0.3, 0.18]);
    for k in 0..ROWS {
        let t = k as f64 * 0.01;
        let q: [f64; 3] = std::array::from_fn(|i| c[i] + a[i] * (wv[i] * t).sin());
        let f = [2.0e5 + 5e4 * (PI * t).sin(), 4.0e4 + 1e4 * (0.5 * t).cos()];
        if derivatives {
            let qd: [f64; 3] = std::array::from_fn(|i| a[i] * wv[i] * (wv[i] * t).cos());
            let qdd: [f64; 3] = std::array::from_fn(|i| -a[i] * wv[i] * wv[i] * (wv[i] * t).sin());
            writeln!(
                w,
                "{t:.2},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.1},{:.1}",
                q[0], q[1], q[2], qd[0], qdd[0], qd[1], qdd[1], qd[2], qdd[2], f[0], f[1]
            )
            .unwrap();
        } else {
            writeln!(w, "{t:.2},{:.6},{:.6},{:.6},{:.1},{:.1}", q[0], q[1], q[2], f[0], f[1]).unwrap();
        }
    }
    w.flush().unwrap();
}

fn args(input: &Path, output: &Path, extra: &[&str]) -> EstimateArgs {
    let spec = format!("{}/model/reverse_six_bar.toml", env!("CARGO_MANIFEST_DIR"));
    let mut v: Vec<String> = vec![
        "x".into(),
        "--spec".into(),
        spec,
        "--input".into(),
        input.display().to_string(),
    ];
    v.extend(["--output".into(), output.display().to_string()]);
    v.extend(extra.iter().map(|s| s.to_string()));
    Cli::parse_from(v).a
}

fn read_only(path: &Path) -> f64 {
    let mut r = csv::Reader::from_path(path).unwrap();
    let mut rec = csv::ByteRecord::new();
    let mut acc = 0.0;
    while r.read_byte_record(&mut rec).unwrap() {
        for f in rec.iter() {
            acc += std::str::from_utf8(f).unwrap().parse::<f64>().unwrap();
        }
    }
    acc
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let plain: PathBuf = dir.path().join("log.csv");
    let with_d: PathBuf = dir.path().join("log_d.csv");
    write_log(&plain, false);
    write_log(&with_d, true);
    let out = dir.path().join("loads.csv");

    let mut g = c.benchmark_group("estimate_1M_rows");
    g.sample_size(10);
    g.throughput(Throughput::Elements(ROWS as u64));
    g.bench_function("csv_read_and_parse_only", |b| b.iter(|| read_only(&plain)));
    g.bench_function("model_f/savgol_21", |b| {
        let a = args(&plain, &out, &["--window", "21", "--order", "3"]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    // The default: windows chosen per channel and row, the conditioning figure per row.
    g.bench_function("model_f/auto", |b| {
        let a = args(&plain, &out, &[]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_f/auto/with_sigma", |b| {
        let a = args(&plain, &out, &["--sigma-length", "1e-4", "--sigma-force", "2000"]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_f/logged_derivatives", |b| {
        let a = args(&with_d, &out, &[]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_f/savgol_21/with_sigma", |b| {
        let flags = "--sigma-length 1e-4 --sigma-force 2000 --window 21 --order 3";
        let a = args(&plain, &out, &flags.split_whitespace().collect::<Vec<_>>());
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_1/savgol_21", |b| {
        let a = args(
            &plain,
            &out,
            &["--variant", "model_1", "--window", "21", "--order", "3"],
        );
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
