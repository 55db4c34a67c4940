//! Throughput of `linkgen estimate` (rows/s) on a generated 1M-row log, against
//! the CSV reader alone (parse every field) and reader + writer without the
//! estimate, to show where the time goes.
//!
//! The same log as Parquet (`model_f/parquet`, `model_f/parquet_in_out`) gives
//! the reader's cost per format; `model_f/auto/threads_1` the default with the
//! filter and Phi_d2 on one thread, `model_f/auto/with_sigma` with the σ columns,
//! `model_f/auto/noisy` the default on the same motion with a machine's noise.
//!
//! Run with `cargo bench --bench estimate_throughput`. The log is written once
//! into a temporary folder in the setup (about 80 MB as CSV).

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

/// A smooth motion inside the strokes at 100 Hz with plausible cylinder forces,
/// written to 1 µm and 0.1 N (so its estimated noise is that rounding's, below the
/// level where `auto` turns the RTS smoother on); `noisy`: with seeded white noise
/// of 0.1 mm on the cylinder lengths and 1 kN on the forces, as a machine logs them
/// (so `auto` runs the smoother beside the ladder).
fn write_log(path: &Path, derivatives: bool, noisy: bool) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(2023);
    // A standard normal draw (Box–Muller).
    let mut normal = move || {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * rng.gen::<f64>()).cos()
    };
    let mut noise = |sd: f64| if noisy { sd * normal() } else { 0.0 };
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
        let mut q: [f64; 3] = std::array::from_fn(|i| c[i] + a[i] * (wv[i] * t).sin());
        q[1] += noise(1e-4);
        q[2] += noise(1e-4);
        let f = [2.0e5 + 5e4 * (PI * t).sin() + noise(1e3), 4.0e4 + 1e4 * (0.5 * t).cos() + noise(1e3)];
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

/// The CSV log as Parquet: every column a REQUIRED DOUBLE, row groups of 128k rows.
fn csv_to_parquet(csv_path: &Path, out: &Path) {
    use parquet::data_type::DoubleType;
    let mut r = csv::Reader::from_path(csv_path).unwrap();
    let names: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for rec in r.records() {
        for (c, x) in cols.iter_mut().zip(rec.unwrap().iter()) {
            c.push(x.parse().unwrap());
        }
    }
    let fields: String = names.iter().map(|n| format!("REQUIRED DOUBLE {n};")).collect();
    let schema = std::sync::Arc::new(parquet::schema::parser::parse_message_type(&format!("message log {{ {fields} }}")).unwrap());
    let f = std::fs::File::create(out).unwrap();
    let mut w = parquet::file::writer::SerializedFileWriter::new(f, schema, Default::default()).unwrap();
    for start in (0..ROWS).step_by(1 << 17) {
        let end = (start + (1 << 17)).min(ROWS);
        let mut g = w.next_row_group().unwrap();
        for c in &cols {
            let mut cw = g.next_column().unwrap().unwrap();
            cw.typed::<DoubleType>().write_batch(&c[start..end], None, None).unwrap();
            cw.close().unwrap();
        }
        g.close().unwrap();
    }
    w.close().unwrap();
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
    let noisy: PathBuf = dir.path().join("log_noisy.csv");
    write_log(&plain, false, false);
    write_log(&with_d, true, false);
    write_log(&noisy, false, true);
    let out = dir.path().join("loads.csv");
    let plain_pq: PathBuf = dir.path().join("log.parquet");
    csv_to_parquet(&plain, &plain_pq);
    let out_pq = dir.path().join("loads.parquet");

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
    // The default on a log with a machine's noise: the RTS smoother beside the ladder.
    g.bench_function("model_f/auto/noisy", |b| {
        let a = args(&noisy, &out, &[]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_f/savgol_21/noisy", |b| {
        let a = args(&noisy, &out, &["--window", "21", "--order", "3"]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    // The same with the filter and Phi_d2 on one thread (the default gives the filter its own).
    g.bench_function("model_f/auto/threads_1", |b| {
        let a = args(&plain, &out, &["--threads", "1"]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    // The same log and the same pipeline, read from Parquet (CSV out), and Parquet both ways.
    g.bench_function("model_f/parquet", |b| {
        let a = args(&plain_pq, &out, &[]);
        b.iter(|| run_estimate(&a).unwrap())
    });
    g.bench_function("model_f/parquet_in_out", |b| {
        let a = args(&plain_pq, &out_pq, &[]);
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
