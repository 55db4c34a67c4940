//! The C ABI from C: `tests/c/linkgen_check.c` is compiled against
//! `include/linkgen.h` with the cc crate, linked with this crate's static
//! library, and its printed results are compared with the Rust functions'
//! (values to 1e-12 relative, statuses and their CLI strings equal).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

use linkgen::estimate::{Sample, StreamingConfig, StreamingEstimator, Strokes};
use linkgen::runtime::{DriveMotion, EvalError, Linkage};
use linkgen_capi as capi;
use nalgebra::{Vector2, Vector3};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The newest `liblinkgen_capi-*.a` beside this test's executable (cargo builds
/// the staticlib with the rlib this test links).
fn staticlib() -> PathBuf {
    let deps = std::env::current_exe().unwrap().parent().unwrap().to_path_buf();
    std::fs::read_dir(&deps)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("liblinkgen_capi-") && n.ends_with(".a")
        })
        .max_by_key(|p| p.metadata().and_then(|m| m.modified()).ok())
        .unwrap_or_else(|| panic!("no liblinkgen_capi-*.a in {}", deps.display()))
}

/// The C client, compiled and linked once per run.
fn client() -> &'static Path {
    static EXE: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &EXE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let target = env!("LINKGEN_CAPI_TARGET");
        let cc = cc::Build::new()
            .target(target)
            .host(target)
            .opt_level(0)
            .cargo_metadata(false)
            .warnings(true)
            .get_compiler();
        let exe = dir.path().join("linkgen_check");
        let out = cc
            .to_command()
            .arg("-std=c99")
            .arg("-Wall")
            .arg("-Werror")
            .arg("-I")
            .arg(root().join("include"))
            .arg(root().join("tests/c/linkgen_check.c"))
            .arg(staticlib())
            // What a Rust staticlib needs from the system (rustc --print native-static-libs).
            .args(["-lgcc_s", "-lutil", "-lrt", "-lpthread", "-lm", "-ldl", "-lc"])
            .arg("-o")
            .arg(&exe)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "the C client does not build:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (dir, exe)
    })
    .1
}

/// Runs the C client on `input`; its output lines.
fn run_c(input: &str) -> Vec<String> {
    let mut child = Command::new(client())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "the C client exited with {}", out.status);
    String::from_utf8(out.stdout).unwrap().lines().map(str::to_string).collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

fn linkage(name: &str) -> &'static dyn Linkage {
    linkgen::generated::linkage(name).unwrap()
}

fn strokes(name: &str) -> Strokes {
    let spec = linkgen::spec::Spec::from_path(&root().join(format!("model/{name}.toml"))).unwrap();
    Strokes::from_spec(&spec).unwrap()
}

/// A few drive states inside the stroke box, one far outside it (no assembly),
/// one with a NaN.
fn states(name: &str) -> Vec<DriveMotion> {
    let s = strokes(name);
    let at = |a: f64, b: f64| {
        let l = |i: usize, x: f64| s.range[i][0] + x * (s.range[i][1] - s.range[i][0]);
        DriveMotion {
            q: Vector3::new(0.3 * a, l(0, a), l(1, b)),
            qd: Vector3::new(0.8, 0.05 * (a - 0.5), -0.04 * b),
            qdd: Vector3::new(-0.3, 0.02, 0.01 * a),
        }
    };
    let mut v = vec![at(0.5, 0.5), at(0.1, 0.8), at(0.9, 0.2), at(0.3, 0.35)];
    let mut far = at(0.5, 0.5);
    far.q.y = 50.0;
    v.push(far);
    let mut nan = at(0.5, 0.5);
    nan.qd.z = f64::NAN;
    v.push(nan);
    v
}

fn motion_args(m: &DriveMotion) -> String {
    let v: Vec<String> = m.q.iter().chain(m.qd.iter()).chain(m.qdd.iter()).map(|x| format!("{x:e}")).collect();
    v.join(" ")
}

/// (code, CLI text) Rust expects for an evaluation error.
fn expected(e: &EvalError) -> (i32, String) {
    match e {
        EvalError::NoAssembly { triangle } => (capi::LINKGEN_NO_ASSEMBLY, format!("no_assembly:{triangle}")),
        EvalError::Singular { .. } => (capi::LINKGEN_SINGULAR, "singular".into()),
        EvalError::NonFinite { .. } => (capi::LINKGEN_BAD_INPUT, "bad_input:non_finite".into()),
    }
}

/// One result line: tag, status, detail, text, values.
fn parse(line: &str) -> (i32, String, Vec<f64>) {
    let f: Vec<&str> = line.split_whitespace().collect();
    let values = f[4..].iter().map(|x| x.parse().unwrap()).collect();
    (f[1].parse().unwrap(), f[3].to_string(), values)
}

#[test]
fn phi_k2_and_phi_d2_from_c_equal_rust() {
    let mut input = String::new();
    let mut want = Vec::new();
    let mut seen_no_assembly = false;
    for name in ["reverse_six_bar", "tp_linkage"] {
        let l = linkage(name);
        for m in states(name) {
            input += &format!("K {name} {}\n", motion_args(&m));
            want.push(match l.phi_k2(&m) {
                Ok(j) => (0, "ok".into(), j.q.iter().chain(j.qd.iter()).chain(j.qdd.iter()).copied().collect()),
                Err(e) => (expected(&e).0, expected(&e).1, vec![]),
            });
            for v in l.variants() {
                let (f, phi_r, phi0) = (Vector2::new(2.1e5, -4.0e4), 4.2, 0.05);
                input += &format!("D {name} {} {} {:e} {:e} {phi_r} {phi0}\n", v.name(), motion_args(&m), f.x, f.y);
                want.push(match v.phi_d2(&m, &f, phi_r, phi0) {
                    Ok(e) => (0, "ok".into(), vec![e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3]),
                    Err(e) => {
                        seen_no_assembly |= matches!(e, EvalError::NoAssembly { .. });
                        (expected(&e).0, expected(&e).1, vec![])
                    }
                });
            }
        }
    }
    assert!(seen_no_assembly, "the states include a no-assembly one");
    let got = run_c(&input);
    assert_eq!(got.len(), want.len());
    for (line, (code, text, values)) in got.iter().zip(&want) {
        let (c, t, v) = parse(line);
        assert_eq!((c, &t), (*code, text), "{line}");
        if *code == 0 {
            assert_eq!(v.len(), values.len(), "{line}");
            assert!(v.iter().zip(values).all(|(a, b)| close(*a, *b)), "{line} vs {values:?}");
        }
    }
}

#[test]
fn the_streaming_estimator_from_c_equals_rust() {
    let name = "reverse_six_bar";
    let l = linkage(name);
    let v = l.variants().iter().find(|v| v.name() == "model_f").unwrap();
    let s = strokes(name);
    let cfg = StreamingConfig {
        order: 3,
        delay: 25,
        noise: None,
    };
    let mut rust = StreamingEstimator::<51>::new_auto(*v, s.clone(), cfg).unwrap();
    let mut input = format!("S {name} model_f 25\n");
    let mut want = Vec::new();
    let mid = |i: usize| 0.5 * (s.range[i][0] + s.range[i][1]);
    for k in 0..200 {
        let t = if k == 90 { 0.5 } else { 0.01 * k as f64 }; // row 90 goes back in time
        let x = Sample {
            t,
            s_v: 0.4 * t,
            l_lift: mid(0) + 0.05 * (3.0 * t).sin(),
            // The last rows leave the tilt stroke.
            l_tilt: if k >= 150 { s.range[1][1] + 0.2 } else { mid(1) + 0.03 * (2.0 * t).cos() },
            f_lift: 2.0e5 + 1.0e4 * t,
            f_tilt: -3.0e4,
            phi0: 0.0,
            phi_r: 4.0,
        };
        input += &format!(
            "P {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}\n",
            x.t, x.s_v, x.l_lift, x.l_tilt, x.f_lift, x.f_tilt, x.phi0, x.phi_r
        );
        want.push(rust.push(&x));
    }
    let got = run_c(&input);
    assert_eq!(got[0], "S ok");
    let mut texts = std::collections::BTreeSet::new();
    for (line, w) in got[1..].iter().zip(&want) {
        let (c, t, v) = parse(line);
        let Some(o) = w else {
            assert_eq!(c, capi::LINKGEN_WARMUP, "{line}");
            continue;
        };
        assert_eq!(t, o.status.to_string(), "{line}");
        texts.insert(t);
        assert!(close(v[0], o.t), "{line}");
        assert_eq!(v[1] == 1.0, o.estimate.is_some(), "{line}");
        if let Some(e) = o.estimate {
            let r = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3, o.cond];
            assert!(v[2..].iter().zip(&r).all(|(a, b)| close(*a, *b)), "{line} vs {r:?}");
        }
    }
    // The run covers a good row, a bad time and a stroke exit.
    for t in ["ok", "bad_input:t", "out_of_stroke:tilt"] {
        assert!(texts.contains(t), "{t} not among {texts:?}");
    }
}

#[test]
fn null_pointers_and_unknown_ids_are_statuses_not_crashes() {
    let got = run_c("N\n");
    let n = capi::LINKGEN_NULL_POINTER;
    let u = capi::LINKGEN_UNKNOWN;
    // linkage_id(NULL), unknown name, phi_d2 without motion, without out, unknown
    // variant id, phi_k2 without motion, push on NULL; two NULL handles (unknown
    // variant, delay = window); the detail of a NULL-motion phi_d2 is reset to 0.
    // Last: a Model 1 handle given to Model F's push is refused; its own push takes it.
    let (i, w) = (capi::LINKGEN_INVALID_ARGUMENT, capi::LINKGEN_WARMUP);
    assert_eq!(got, vec![format!("N {n} {u} {n} {n} {u} {n} {n} 1 1 0 {i} {w}")]);
}

/// The id-based commands of `input` for reverse_six_bar's Model F, rewritten to
/// the per-linkage symbols (K → k, D → d, S → s, P → p).
fn per_linkage_input(input: &str) -> String {
    input
        .lines()
        .filter_map(|l| {
            let rest = |p: &str| l.strip_prefix(p).map(str::to_string);
            rest("K reverse_six_bar ")
                .map(|r| format!("k {r}"))
                .or_else(|| rest("D reverse_six_bar model_f ").map(|r| format!("d {r}")))
                .or_else(|| rest("S reverse_six_bar model_f ").map(|r| format!("s {r}")))
                .or_else(|| rest("P ").map(|r| format!("p {r}")))
        })
        .map(|l| l + "\n")
        .collect()
}

#[test]
fn the_per_linkage_symbols_equal_the_id_entry_points() {
    let name = "reverse_six_bar";
    let l = linkage(name);
    let f = l.variants().iter().find(|v| v.name() == "model_f").unwrap();
    let (forces, phi_r, phi0) = (Vector2::new(2.1e5, -4.0e4), 4.2, 0.05);
    let mut by_id = String::new();
    for m in states(name) {
        by_id += &format!("K {name} {}\n", motion_args(&m));
        by_id += &format!(
            "D {name} model_f {} {:e} {:e} {phi_r} {phi0}\n",
            motion_args(&m),
            forces.x,
            forces.y
        );
    }
    let s = strokes(name);
    let mid = |i: usize| 0.5 * (s.range[i][0] + s.range[i][1]);
    by_id += &format!("S {name} model_f 25\n");
    for k in 0..80 {
        let t = 0.01 * k as f64;
        let (a, b) = (mid(0) + 0.05 * (3.0 * t).sin(), mid(1) + 0.03 * (2.0 * t).cos());
        by_id += &format!("P {t:e} {:e} {a:e} {b:e} 2e5 -3e4 0 4\n", 0.4 * t);
    }
    let per = per_linkage_input(&by_id);
    assert_eq!(per.lines().count(), by_id.lines().count());
    let (got_id, got_per) = (run_c(&by_id), run_c(&per));
    assert_eq!(got_id.len(), got_per.len());
    let mut compared = 0;
    for (a, b) in got_id.iter().zip(&got_per) {
        // Same status, text and values, bit for bit: one body serves both.
        assert_eq!(a[1..], b[1..], "{a} vs {b}");
        compared += a.starts_with('D') as usize;
    }
    // And the values are Rust's.
    let d: Vec<&String> = got_per.iter().filter(|l| l.starts_with('d')).collect();
    for (line, m) in d.iter().zip(states(name)) {
        let (c, _, v) = parse(line);
        if let Ok(e) = f.phi_d2(&m, &forces, phi_r, phi0) {
            assert_eq!(c, 0, "{line}");
            let r = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
            assert!(v.iter().zip(&r).all(|(a, b)| close(*a, *b)), "{line} vs {r:?}");
        } else {
            assert_ne!(c, 0, "{line}");
        }
    }
    assert_eq!(compared, states(name).len());
    assert!(got_per.iter().any(|l| l.starts_with("p 0 ")), "the per-variant stream gives ok rows");
}
