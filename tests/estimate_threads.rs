//! `estimate --threads 1` against `--threads 2` (the filter on a thread of its own):
//! the same output byte for byte, the same rejects and the same summary, on a log
//! with a gap, uneven stretches, noise, spikes, a dropout, rows out of stroke and a
//! bad cell, with and without σ, with the data-chosen and a fixed window, with
//! the travel logged as a speed, with `--differentiator auto`, and with `--compare all` (whose cells are empty
//! exactly on the rows without values).

mod common;

use std::io::Write;
use std::path::Path;

use clap::Parser;
use linkgen::estimate::{run_estimate, EstimateArgs, Summary};
use rand::{Rng, SeedableRng};

#[derive(Parser)]
struct EstCli {
    #[command(flatten)]
    a: EstimateArgs,
}

/// Two segments of 1000 and 500 rows: enough for the widest window (51) and the
/// despike test's context in each, few enough for a debug build.
const ROWS: usize = 1500;

/// A 100 Hz motion inside the strokes with every kind of trouble the engine handles.
fn write_log(path: &Path, speed: bool) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let travel = if speed { "v_vehicle" } else { "s_v" };
    writeln!(w, "t,{travel},l_lift,l_tilt,f_lift,f_tilt").unwrap();
    let (wv, c, a): ([f64; 3], [f64; 3], [f64; 3]) = ([0.7, 1.1, 1.7], [0.3, 1.6, 2.0], [0.4, 0.3, 0.18]);
    let mut t: f64 = 0.0;
    for k in 0..ROWS {
        t += 0.01;
        if k == 1000 {
            t += 1.0; // a gap that splits the log
        }
        // An uneven stretch (±3 ms jitter), short: fits in actual times are slow in debug.
        let tj = t + if (500..560).contains(&k) { rng.gen_range(-0.003..0.003) } else { 0.0 };
        let mut q: [f64; 3] = std::array::from_fn(|i| c[i] + a[i] * (wv[i] * tj).sin() + 1e-4 * rng.gen_range(-1.0..1.0));
        if speed {
            q[0] = a[0] * wv[0] * (wv[0] * tj).cos();
        }
        let mut f = [2.0e5 + 5e4 * (std::f64::consts::PI * tj).sin(), 4.0e4 + 1e4 * (0.5 * tj).cos()];
        f.iter_mut().for_each(|x| *x += 2000.0 * rng.gen_range(-1.0..1.0));
        match k {
            300 | 1300 => q[1] += 0.05, // spikes
            800 => f[0] = 0.0,          // a dropout (in an evenly sampled stretch)
            1400..=1419 => q[1] = 2.6,  // out of stroke
            _ => {}
        }
        let cells = [format!("{tj:.4}"), format!("{:.6}", q[0]), format!("{:.6}", q[1]), format!("{:.6}", q[2])];
        let l_tilt = if k == 1100 { "abc".to_string() } else { cells[3].clone() };
        writeln!(w, "{},{},{},{},{:.1},{:.1}", cells[0], cells[1], cells[2], l_tilt, f[0], f[1]).unwrap();
    }
}

fn run(dir: &Path, log: &Path, name: &str, flags: &[&str]) -> (Vec<u8>, Vec<u8>, Summary) {
    let out = dir.join(format!("{name}.csv"));
    let v = common::io_argv("x", log, &out, flags);
    let sum = run_estimate(&EstCli::parse_from(v).a).unwrap();
    let rejects = std::fs::read(dir.join(format!("{name}.csv.rejects.csv"))).unwrap_or_default();
    (std::fs::read(&out).unwrap(), rejects, sum)
}

/// Runs the log with 1 and 2 threads, checks that everything is the same, and
/// returns the output.
fn same_with_one_and_two_threads(speed: bool, flags: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    write_log(&log, speed);
    let with = |n: &'static str| [flags, &["--keep-going", "--threads", n]].concat();
    let (one, rej1, s1) = run(dir.path(), &log, "one", &with("1"));
    let (two, rej2, s2) = run(dir.path(), &log, "two", &with("2"));
    let text = String::from_utf8(one.clone()).unwrap();
    // The log's troubles are in the output, so the comparison covers them.
    for status in ["bad_input:spike_l_lift", "bad_input:spike_f_lift", "out_of_stroke", "bad_input:l_tilt"] {
        assert!(text.contains(status), "no `{status}` row in the output ({flags:?})");
    }
    assert!(s1.read.filter.segments >= 2, "the gap did not split the log");
    assert!(s1.read.uneven_windows > 0, "no uneven window");
    assert_eq!(text.lines().count(), ROWS + 1);
    assert!(one == two, "the outputs differ ({flags:?}, speed {speed})");
    assert!(!rej1.is_empty() && rej1 == rej2, "the rejects differ");
    assert_eq!((s1.rows_written, &s1.status, &s1.read), (s2.rows_written, &s2.status, &s2.read));
    assert_eq!(s1.compared, s2.compared);
    text
}

/// The data-chosen ladder alone (`--differentiator savgol`; the default `auto` adds the
/// smoother on this noisy log and has its own case below, which costs three times the
/// time in a debug build).
#[test]
fn default_window_without_and_with_sigma() {
    same_with_one_and_two_threads(false, &["--differentiator", "savgol"]);
    same_with_one_and_two_threads(false, &["--differentiator", "savgol", "--sigma-length", "1e-4", "--sigma-force", "2000"]);
}

#[test]
fn fixed_window_with_sigma_and_travel_as_speed() {
    same_with_one_and_two_threads(false, &["--window", "21", "--order", "3", "--sd"]);
    same_with_one_and_two_threads(true, &["--differentiator", "savgol", "--sd"]);
}

#[test]
fn compare_all_with_one_and_two_threads() {
    let text = same_with_one_and_two_threads(false, &["--differentiator", "savgol", "--compare", "all"]);
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (status, cond) = (5, 6);
    assert_eq!((head[status], head[cond]), ("status", "cond"));
    // Four variants besides the primary, four columns each, after `cond`.
    assert_eq!(head.len(), cond + 1 + 16);
    assert_eq!(head[cond + 1], "f_vehicle_model_1");
    let (mut with, mut without) = (0, 0);
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let compared = &cells[cond + 1..];
        assert!(!line.contains("NaN"), "{line}");
        if cells[1].is_empty() {
            // No primary value (spikes, out of stroke, a bad cell): no comparison either.
            assert!(compared.iter().all(|c| c.is_empty()), "{line}");
            without += 1;
        } else {
            assert!(compared.iter().all(|c| !c.is_empty()), "{line}");
            with += 1;
        }
    }
    assert!(with > 1000 && without >= 20, "{with} rows with values, {without} without");
}

/// `--differentiator auto` runs the Rauch–Tung–Striebel smoother beside the ladder on
/// this noisy log (0.1 mm of length noise): one thread or two, the same bytes.
#[test]
fn auto_differentiator_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    write_log(&log, false);
    let flags = ["--differentiator", "auto", "--sigma-length", "1e-4", "--keep-going"];
    let (one, rej1, s1) = run(dir.path(), &log, "one", &[&flags[..], &["--threads", "1"]].concat());
    let (two, rej2, s2) = run(dir.path(), &log, "two", &[&flags[..], &["--threads", "2"]].concat());
    assert!(s1.read.filter.rts_rows > 0, "the smoother did not run");
    assert!(one == two, "the outputs differ");
    assert!(rej1 == rej2, "the rejects differ");
    assert_eq!((s1.rows_written, &s1.status, &s1.read), (s2.rows_written, &s2.status, &s2.read));
}
