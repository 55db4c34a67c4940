//! Never lose or fake a user's data: the `linkgen` binary on the cases that used to
//! destroy an input, leave a temporary file, give plausible wrong loads or exit 0
//! with nothing estimated. The log is the main job's own `motion.csv` (exact
//! derivatives and the reference simulator's cylinder forces), so a good run's loads
//! are checked against the applied force in `forces_phi_r_240deg.csv`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;
use common::{io_argv, read_csv_cells, spec_path};

const BIN: &str = env!("CARGO_BIN_EXE_linkgen");

/// The main job's output folder (run once per test binary, 201 samples, no plots).
fn main_job() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = run(&[
            "validate",
            "--no-plots",
            "--samples",
            "201",
            "--out",
            dir.path().to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        dir
    })
    .path()
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// `linkgen estimate --spec <default> --input … --output … extra…`, not yet run.
fn estimate_cmd(input: &Path, output: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(io_argv("estimate", input, output, extra));
    c
}

fn estimate(input: &Path, output: &Path, extra: &[&str]) -> Output {
    estimate_cmd(input, output, extra).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn write(path: &Path, header: &[String], rows: &[Vec<String>]) {
    let mut w = csv::Writer::from_path(path).unwrap();
    w.write_record(header).unwrap();
    for r in rows {
        w.write_record(r).unwrap();
    }
    w.flush().unwrap();
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|x| x == name)
        .unwrap_or_else(|| panic!("no column {name} in {h:?}"))
}

/// A copy of motion.csv in `dir` with `edit` applied to every data row.
fn edited(dir: &Path, name: &str, edit: impl Fn(&[String], &mut Vec<String>)) -> PathBuf {
    let (h, mut rows) = read_csv_cells(&main_job().join("motion.csv"));
    for r in rows.iter_mut() {
        edit(&h, r);
    }
    let p = dir.join(name);
    write(&p, &h, &rows);
    p
}

/// motion.csv with the forces replaced by four chamber pressures (in `unit` Pa).
fn pressure_log(dir: &Path, name: &str, unit: f64) -> PathBuf {
    let spec = linkgen::spec::Spec::from_path(&spec_path()).unwrap();
    let areas = linkgen::estimate::Areas::from_spec(&spec).unwrap();
    let (h, rows) = read_csv_cells(&main_job().join("motion.csv"));
    let keep: Vec<usize> = (0..h.len()).filter(|&i| h[i] != "f_lift" && h[i] != "f_tilt").collect();
    let mut header: Vec<String> = keep.iter().map(|&i| h[i].clone()).collect();
    header.extend(["p_lift_head", "p_lift_rod", "p_tilt_head", "p_tilt_rod"].map(String::from));
    let base = 20e5; // 20 bar on the low side
    let out: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut o: Vec<String> = keep.iter().map(|&i| r[i].clone()).collect();
            for (k, name) in ["f_lift", "f_tilt"].iter().enumerate() {
                let f: f64 = r[col(&h, name)].parse().unwrap();
                let [ah, ar] = areas.a[k];
                // F = p_head A_head − p_rod A_rod, both pressures ≥ 20 bar.
                let (ph, pr) = if f >= 0.0 {
                    ((f + base * ar) / ah, base)
                } else {
                    (base, (base * ah - f) / ar)
                };
                o.push((ph / unit).to_string());
                o.push((pr / unit).to_string());
            }
            o
        })
        .collect();
    let p = dir.join(name);
    write(&p, &header, &out);
    p
}

fn column_f64(path: &Path, name: &str) -> Vec<f64> {
    let (h, rows) = read_csv_cells(path);
    let i = col(&h, name);
    rows.iter().map(|r| r[i].parse().unwrap_or(f64::NAN)).collect()
}

fn temp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".linkgen-"))
        .collect()
}

// ---------------------------------------------------------------- the main job's log

#[test]
fn estimate_reads_the_main_jobs_own_motion_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("loads.csv");
    let o = estimate(&main_job().join("motion.csv"), &out, &["--variant", "model_f"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Model F on exact derivatives and reference forces recovers the applied load.
    let forces = main_job().join("forces_phi_r_240deg.csv");
    for (ours, truth) in [
        ("f_buck_x0", "F_buck_x0"),
        ("f_buck_y0", "F_buck_y0"),
        ("f_vehicle", "F_vehicle_ref"),
    ] {
        let a = column_f64(&out, ours);
        let b = column_f64(&forces, truth);
        assert_eq!(a.len(), b.len());
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "{ours}: worst error {worst} N");
    }
}

// ---------------------------------------------------------------- outputs that are inputs

#[test]
fn output_that_is_the_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("s.csv");
    std::fs::copy(main_job().join("motion.csv"), &log).unwrap();
    let before = std::fs::read(&log).unwrap();
    let dotted = dir.path().join(".").join("s.csv");
    let hard = dir.path().join("hard.csv");
    std::fs::hard_link(&log, &hard).unwrap();
    for output in [&log, &dotted, &hard] {
        let o = estimate(&log, output, &[]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("same file as the input"), "{}", stderr(&o));
    }
    // The same through stdin: `--input - < s.csv --output s.csv`.
    let o = Command::new(BIN)
        .args(["estimate", "--input", "-", "--output", log.to_str().unwrap()])
        .stdin(std::fs::File::open(&log).unwrap())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("same file as the input"), "{}", stderr(&o));
    // The spec is an input too.
    let spec_copy = dir.path().join("reverse_six_bar.toml");
    std::fs::copy(spec_path(), &spec_copy).unwrap();
    let o = run(&[
        "estimate",
        "--spec",
        spec_copy.to_str().unwrap(),
        "--input",
        log.to_str().unwrap(),
        "--output",
        spec_copy.to_str().unwrap(),
    ]);
    assert!(stderr(&o).contains("same file as the input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&log).unwrap(), before);
    assert_eq!(temp_files(dir.path()), Vec::<String>::new());
}

/// Another file at the output path (the user's other log, a result edited by hand)
/// is refused and kept byte for byte; a file linkgen wrote and nobody changed is
/// replaced; `--overwrite` replaces anything regular.
#[test]
fn an_existing_file_linkgen_did_not_write_is_refused_and_kept() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("s.csv");
    std::fs::copy(main_job().join("motion.csv"), &log).unwrap();
    let other = dir.path().join("other_log.csv");
    std::fs::copy(&log, &other).unwrap();
    let before = std::fs::read(&other).unwrap();
    let o = estimate(&log, &other, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("linkgen did not write it"), "{}", stderr(&o));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&other).unwrap(), before);
    // linkgen's own output is replaced by the next run...
    let out = dir.path().join("loads.csv");
    for _ in 0..2 {
        let o = estimate(&log, &out, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // ...until somebody changes it.
    let mut edited = std::fs::read(&out).unwrap();
    edited.extend_from_slice(b"# checked by hand\n");
    std::fs::write(&out, &edited).unwrap();
    let o = estimate(&log, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), edited);
    // --overwrite is the user's consent.
    let o = estimate(&log, &other, &["--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(std::fs::read(&other).unwrap(), before);
    assert_eq!(temp_files(dir.path()), Vec::<String>::new());
}

// ---------------------------------------------------------------- non-regular outputs, stdin and stdout

#[test]
fn non_regular_outputs_are_refused_and_stdout_streams() {
    let dir = tempfile::tempdir().unwrap();
    let log = main_job().join("motion.csv");
    let target = dir.path().join("target.csv");
    std::fs::write(&target, "keep\n").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let o = estimate(&log, &link, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("symbolic link"), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep\n");
    let fifo = dir.path().join("fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let o = estimate(&log, &fifo, &[]);
    assert!(stderr(&o).contains("FIFO"), "{}", stderr(&o));
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    let o = estimate(&log, Path::new("/dev/null"), &[]);
    assert!(stderr(&o).contains("device"), "{}", stderr(&o));

    // `--output -`: the CSV on stdout, the summary on stderr; `--input -` reads stdin.
    let o = estimate(&log, Path::new("-"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let file_out = dir.path().join("file.csv");
    assert!(estimate(&log, &file_out, &[]).status.success());
    assert_eq!(o.stdout, std::fs::read(&file_out).unwrap());
    assert!(stderr(&o).contains("rows written to `-`"), "{}", stderr(&o));
    let o = Command::new(BIN)
        .args(["estimate", "--input", "-", "--output", "-"])
        .stdin(std::fs::File::open(&log).unwrap())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(o.stdout, std::fs::read(&file_out).unwrap());
    let o = estimate(&log, Path::new("-"), &["--keep-going"]);
    assert!(stderr(&o).contains("--keep-going"), "{}", stderr(&o));
}

// ---------------------------------------------------------------- signals

/// A log long enough (positions only, the filter runs) to be stopped halfway.
fn big_log(dir: &Path, rows: usize) -> PathBuf {
    use std::io::Write;
    let p = dir.join("big.csv");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
    writeln!(w, "t,s_v,l_lift,l_tilt,f_lift,f_tilt").unwrap();
    for i in 0..rows {
        let t = i as f64 * 0.01;
        let x = (0.3 * t).sin();
        writeln!(
            w,
            "{t},{},{},{},{},{}",
            0.1 * x,
            1.6 + 0.3 * x,
            1.85 + 0.1 * x,
            1.5e5 + 1e4 * x,
            2e4
        )
        .unwrap();
    }
    w.flush().unwrap();
    p
}

fn wait_for_temp(dir: &Path) -> bool {
    for _ in 0..400 {
        if !temp_files(dir).is_empty() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    false
}

#[test]
fn sigterm_and_sigint_remove_the_temporary_file_and_keep_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let log = big_log(dir.path(), 400_000);
    let out = dir.path().join("loads.csv");
    for (sig, code) in [("TERM", 143), ("INT", 130)] {
        std::fs::write(&out, "previous\n").unwrap();
        let child = estimate_cmd(&log, &out, &["--overwrite"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        assert!(wait_for_temp(dir.path()), "no temporary file appeared");
        assert!(Command::new("kill")
            .args([&format!("-{sig}"), &child.id().to_string()])
            .status()
            .unwrap()
            .success());
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        if o.status.success() {
            // Finished before the signal landed: the output must then be complete.
            assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 400_001);
            continue;
        }
        assert_eq!(o.status.code(), Some(code), "{err}");
        assert!(err.contains("temporary file(s) removed"), "{err}");
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "previous\n");
        assert_eq!(temp_files(dir.path()), Vec::<String>::new());
    }
}

#[test]
fn sigkill_never_leaves_a_partial_output_and_the_next_run_cleans_up() {
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let rows = 300_000;
    let log = big_log(dir.path(), rows);
    let out = dir.path().join("loads.csv");
    std::fs::write(&out, "previous\n").unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(13);
    let mut killed = 0;
    for _ in 0..6 {
        let mut child = estimate_cmd(&log, &out, &["--overwrite"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        assert!(wait_for_temp(dir.path()));
        std::thread::sleep(std::time::Duration::from_millis(rng.gen_range(0..400)));
        child.kill().unwrap(); // SIGKILL: no handler runs
        let status = child.wait().unwrap();
        killed += usize::from(!status.success());
        // The output path holds the previous file or a complete new one, never a part.
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(
            text == "previous\n" || (text.lines().count() == rows + 1 && text.ends_with('\n')),
            "partial output: {} lines",
            text.lines().count()
        );
    }
    assert!(killed >= 3, "only {killed} of 6 runs were killed mid-way");
    let stale = temp_files(dir.path());
    assert!(!stale.is_empty(), "SIGKILL leaves its temporary file for the next run");
    // The next run on the same output reports and removes them.
    let o = estimate(&log, &out, &["--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = stdout(&o);
    for name in &stale {
        assert!(summary.contains(name.as_str()), "{name} not reported in:\n{summary}");
    }
    assert_eq!(temp_files(dir.path()), Vec::<String>::new());
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), rows + 1);
}

// ---------------------------------------------------------------- unit sanity

#[test]
fn pressures_in_the_wrong_unit_fail_naming_the_cause() {
    let dir = tempfile::tempdir().unwrap();
    let in_bar = pressure_log(dir.path(), "bar.csv", 1e5);
    let in_pa = pressure_log(dir.path(), "pa.csv", 1.0);
    let out = dir.path().join("loads.csv");
    let o = estimate(&in_bar, &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("pressures look like bar") && stderr(&o).contains("pass --bar"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "no output from a log in the wrong unit");
    let o = estimate(&in_pa, &out, &["--bar"]);
    assert!(
        stderr(&o).contains("pressures look like Pa") && stderr(&o).contains("drop --bar"),
        "{}",
        stderr(&o)
    );
    // Right units both ways: the same loads as from the forces.
    let from_forces = dir.path().join("forces.csv");
    assert!(estimate(&main_job().join("motion.csv"), &from_forces, &[])
        .status
        .success());
    let a = column_f64(&from_forces, "f_buck_y0");
    for (log, extra) in [(&in_bar, &["--bar"][..]), (&in_pa, &[][..])] {
        let o = estimate(log, &out, extra);
        assert!(o.status.success(), "{}", stderr(&o));
        let b = column_f64(&out, "f_buck_y0");
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-4, "pressure route differs by {worst} N");
    }
    // Forces logged in kN.
    let kn = edited(dir.path(), "kn.csv", |h, r| {
        for name in ["f_lift", "f_tilt"] {
            let i = col(h, name);
            r[i] = (r[i].parse::<f64>().unwrap() / 1e3).to_string();
        }
    });
    let o = estimate(&kn, &out, &[]);
    assert!(stderr(&o).contains("forces look like kN"), "{}", stderr(&o));
    // Lengths logged in mm.
    let mm = edited(dir.path(), "mm.csv", |h, r| {
        for name in [
            "l_lift",
            "l_tilt",
            "l_lift_dot",
            "l_tilt_dot",
            "l_lift_ddot",
            "l_tilt_ddot",
        ] {
            let i = col(h, name);
            r[i] = (r[i].parse::<f64>().unwrap() * 1e3).to_string();
        }
    });
    let o = estimate(&mm, &out, &[]);
    assert!(stderr(&o).contains("lengths look like mm"), "{}", stderr(&o));
}

#[test]
fn implausible_values_are_bad_input_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("loads.csv");
    // One force of 1e300 N, one pressure of 5000 bar.
    let spike = edited(dir.path(), "spike.csv", |h, r| {
        if r[0] == "1" {
            r[col(h, "f_lift")] = "1e300".into();
        }
    });
    let o = estimate(&spike, &out, &["--keep-going"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = read_csv_cells(&out);
    let st = col(&h, "status");
    let bad: Vec<&Vec<String>> = rows.iter().filter(|r| r[st] != "ok").collect();
    assert_eq!(bad.len(), 1);
    assert_eq!(bad[0][st], "bad_input:f_lift");
    assert_eq!(bad[0][0].parse::<f64>().unwrap(), 1.0);
    assert!(
        stdout(&o).contains("bad_input:f_lift 1 (first on line 22)"),
        "{}",
        stdout(&o)
    );
    let rejects = std::fs::read_to_string(dir.path().join("loads.csv.rejects.csv")).unwrap();
    assert!(
        rejects.contains("22,") && rejects.contains("beyond what the cylinder gives"),
        "{rejects}"
    );

    let in_bar = pressure_log(dir.path(), "bar.csv", 1e5);
    let (h, mut rows) = read_csv_cells(&in_bar);
    rows[5][col(&h, "p_tilt_rod")] = "5000".into();
    write(&in_bar, &h, &rows);
    let o = estimate(&in_bar, &out, &["--bar"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("bad_input:p_tilt_rod 1 (first on line 7)"),
        "{}",
        stdout(&o)
    );
    // --max-pressure moves the limit: at 1 bar, every row of a clean log is beyond it.
    let clean = pressure_log(dir.path(), "clean.csv", 1e5);
    let o = estimate(&clean, &out, &["--bar", "--max-pressure", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
}

// ---------------------------------------------------------------- exit codes

#[test]
fn nothing_estimated_or_too_many_failed_exit_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("loads.csv");
    let oos = edited(dir.path(), "oos.csv", |h, r| {
        let i = col(h, "l_lift");
        r[i] = (r[i].parse::<f64>().unwrap() + 5.0).to_string();
    });
    let o = estimate(&oos, &out, &[]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no row has an estimate") && stderr(&o).contains("out_of_stroke:lift 201"),
        "{}",
        stderr(&o)
    );
    // The output is complete: every row with its status.
    assert_eq!(read_csv_cells(&out).1.len(), 201);

    let some = edited(dir.path(), "some.csv", |h, r| {
        let t: f64 = r[0].parse().unwrap();
        if t < 1.0 {
            let i = col(h, "l_lift");
            r[i] = "9".into();
        }
    });
    let o = estimate(&some, &out, &[]);
    assert!(
        o.status.success(),
        "default --max-failed-share is 100 %: {}",
        stderr(&o)
    );
    assert!(
        stdout(&o).contains("20 of 201 rows (10.0 %) have no estimate: out_of_stroke:lift 20"),
        "{}",
        stdout(&o)
    );
    let o = estimate(&some, &out, &["--max-failed-share", "5%"]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("--max-failed-share"), "{}", stderr(&o));
    assert!(estimate(&some, &out, &["--max-failed-share", "0.1"]).status.success());

    // weigh with no cycle says why and prints no `-0.0 kg`.
    let cycles = dir.path().join("cycles.csv");
    let o = run(&[
        "weigh",
        "--input",
        oos.to_str().unwrap(),
        "--output",
        cycles.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let text = stdout(&o) + &stderr(&o);
    assert!(!text.contains("-0.0"), "{text}");
    assert!(
        text.contains("no cycle weighed") && text.contains("out_of_stroke:lift 201"),
        "{text}"
    );
}

// ---------------------------------------------------------------- strict CSV

#[test]
fn strict_csv_duplicates_truncation_blank_lines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("loads.csv");
    let text = std::fs::read_to_string(main_job().join("motion.csv")).unwrap();
    let (header, body) = text.split_once('\n').unwrap();
    let dup = dir.path().join("dup.csv");
    std::fs::write(&dup, format!("{header},f_lift\n{}", body.replace('\n', ",1\n"))).unwrap();
    let o = estimate(&dup, &out, &[]);
    assert!(
        stderr(&o).contains("column `f_lift` appears twice (columns 18 and 22)"),
        "{}",
        stderr(&o)
    );

    let cut = dir.path().join("cut.csv");
    let trimmed = text.trim_end_matches('\n');
    std::fs::write(&cut, &trimmed[..trimmed.len() - 30]).unwrap();
    for extra in [&[][..], &["--keep-going"][..]] {
        let o = estimate(&cut, &out, extra);
        assert_eq!(o.status.code(), Some(1));
        assert!(
            stderr(&o).contains("line 202: the last line has") && stderr(&o).contains("no newline"),
            "{}",
            stderr(&o)
        );
        assert!(!out.exists());
    }
    // A complete last line without a newline, and blank lines, are fine.
    let blank = dir.path().join("blank.csv");
    std::fs::write(
        &blank,
        format!("{header}\n\n{}", body.replacen('\n', "\n\n", 5).trim_end()),
    )
    .unwrap();
    let o = estimate(&blank, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(read_csv_cells(&out).1.len(), 201);
}

// ---------------------------------------------------------------- small confusions

#[test]
fn small_confusions_are_cleared() {
    let dir = tempfile::tempdir().unwrap();
    let log = main_job().join("motion.csv");
    let out = dir.path().join("loads.csv");
    let o = estimate(&log, &out, &["--sigma-length", "-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`-1` is not a finite 1σ >= 0"), "{}", stderr(&o));
    let o = estimate(&log, &out, &["--window", "-1"]);
    assert!(
        stderr(&o).contains("invalid value '-1' for '--window"),
        "{}",
        stderr(&o)
    );

    let weigh_help = stdout(&run(&["weigh", "--help"]));
    assert!(!weigh_help.contains("--phi-r"), "{weigh_help}");
    assert!(weigh_help.contains("--max-failed-share"));
    let est_help = stdout(&run(&["estimate", "--help"]));
    assert!(est_help.contains("--phi-r"));
    assert!(est_help.contains("Exit codes: 0 success") && weigh_help.contains("3 no row has an estimate"));
    for l in linkgen::generated::LINKAGES {
        let names: Vec<&str> = l.variants().iter().map(|v| v.name()).collect();
        assert!(
            est_help.contains(&format!("{}: {}", l.name(), names.join(", "))),
            "{est_help}"
        );
    }

    let bad = dir.path().join("reverse_six_bar.toml");
    let spec = std::fs::read_to_string(spec_path()).unwrap();
    let (head, tail) = spec.split_once("mass = 1600.0").expect("the bucket's mass");
    std::fs::write(&bad, format!("{head}mass = -1.0{tail}")).unwrap();
    let o = run(&[
        "validate",
        "--spec",
        bad.to_str().unwrap(),
        "--no-plots",
        "--out",
        dir.path().join("v").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    // The spec reader's message, the build's too: file, line and column, entry, reason.
    let err = stderr(&o);
    assert!(
        err.contains(&format!("{}:", bad.display())) && err.contains(": body.bucket: mass must be > 0 (got -1.0)"),
        "{err}"
    );
}
