//! `linkgen identify` against logs made by the independent reference simulator
//! (src/reference, which never calls generated code) on machines whose true
//! parameters differ from the spec's: bucket +12 %, boom −8 %, link +20 %,
//! centres of mass moved by 3–5 cm, Izz ±15 %.
//!
//! `cargo test --test identify -- --nocapture` prints the measured numbers;
//! the long (3-minute, 100 Hz) logs and the weighing run are `#[ignore]`d.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Parser;
use linkgen::estimate::Areas;
use linkgen::identify::physical::base_of;
use linkgen::identify::{run_identify, standard_of, IdentifyArgs, IdentifyError, IdentifySummary};
use linkgen::reference::{DriveSample, ReferenceModel};
use linkgen::runtime::Linkage;
use linkgen::spec::Spec;
use rand::{Rng, SeedableRng};

mod common;
use common::loading::{with_payload, CycleShape};
use common::model_spec_path as spec_path;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    a: IdentifyArgs,
}

fn linkage(name: &str) -> &'static dyn Linkage {
    linkgen::generated::linkage(name).unwrap()
}

/// The true machine: the spec with its mass properties changed (by role: the
/// boom is the body of the second spec entry, the bucket is named `bucket`, the
/// link is the last body).
fn true_spec(name: &str) -> Spec {
    let mut s = Spec::from_path(&spec_path(name)).unwrap();
    let n = s.bodies.len();
    let moves = [[0.04, -0.03], [-0.05, 0.03], [0.03, 0.04], [0.0, -0.035], [0.035, 0.0]];
    for (i, b) in s.bodies.iter_mut().enumerate().skip(1) {
        let factor = if b.name == "bucket" {
            1.12
        } else if i == 1 {
            0.92
        } else if i == n - 1 {
            1.20
        } else {
            1.05
        };
        b.mass *= factor;
        b.com[0] += moves[i % 5][0];
        b.com[1] += moves[i % 5][1];
        b.izz *= if i % 2 == 0 { 1.15 } else { 0.85 };
    }
    s
}

/// Varied motion: two incommensurate sinusoids per cylinder inside 12–88 % of
/// its stroke, and travel back and forth; exact derivatives.
fn motion(spec: &Spec, t: f64) -> DriveSample {
    let cyl = spec.drive_cylinders();
    let mut d = DriveSample::default();
    let (w, a) = (0.5, 2.0);
    d.q[0] = a * (w * t).sin();
    d.qd[0] = a * w * (w * t).cos();
    d.qdd[0] = -a * w * w * (w * t).sin();
    let freqs = [[0.53, 1.31], [0.79, 1.73]];
    for (i, c) in cyl.iter().enumerate() {
        let mid = 0.5 * (c.stroke[0] + c.stroke[1]);
        let amp = 0.38 * (c.stroke[1] - c.stroke[0]);
        let [f1, f2] = freqs[i];
        let (p1, p2) = (0.6 * amp, 0.4 * amp);
        d.q[i + 1] = mid + p1 * (f1 * t).sin() + p2 * (f2 * t + 1.0).sin();
        d.qd[i + 1] = p1 * f1 * (f1 * t).cos() + p2 * f2 * (f2 * t + 1.0).cos();
        d.qdd[i + 1] = -p1 * f1 * f1 * (f1 * t).sin() - p2 * f2 * f2 * (f2 * t + 1.0).sin();
    }
    d
}

struct Truth {
    t: f64,
    d: DriveSample,
    f: [f64; 2],
}

fn simulate(truth: &Spec, ts: impl Iterator<Item = f64>, phi0: f64) -> Vec<Truth> {
    let rm = ReferenceModel::new(truth).unwrap();
    let mut guess = None;
    ts.map(|t| {
        let d = motion(truth, t);
        let s = rm.solve(t, &d, &rm.no_load(), phi0, guess.as_ref()).unwrap();
        guess = Some(s.config.clone());
        Truth { t, d, f: s.f_cyl }
    })
    .collect()
}

/// The true machine carrying a payload of `kg` as the spec's `[payload]` body
/// (its nominal centre of mass and radius of gyration) merged into the bucket.
fn loaded_truth(truth: &Spec, kg: f64) -> Spec {
    let p = truth.payload.as_ref().expect("the spec has a [payload]");
    with_payload(truth, "bucket", kg, p.com, p.gyration)
}

/// How a log is written.
#[derive(Clone, Copy)]
enum Log {
    /// Forces and exact derivative columns.
    Exact,
    /// Positions only, pressures in bar; 1σ noise on lengths (m) and pressures (bar).
    Noisy { sd_l: f64, sd_p_bar: f64, seed: u64 },
}

/// The noisy log of the tests: 0.1 mm on the lengths, 0.5 bar on the pressures.
fn noisy(seed: u64) -> Log {
    Log::Noisy {
        sd_l: 1e-4,
        sd_p_bar: 0.5,
        seed,
    }
}

fn write_log(path: &Path, spec: &Spec, rows: &[Truth], how: Log) {
    let mut s = String::new();
    match how {
        Log::Exact => {
            s.push_str(
                "t,s_v,l_lift,l_tilt,s_v_dot,s_v_ddot,l_lift_dot,l_lift_ddot,l_tilt_dot,l_tilt_ddot,f_lift,f_tilt\n",
            );
            for r in rows {
                let d = &r.d;
                writeln!(
                    s,
                    "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                    r.t,
                    d.q[0],
                    d.q[1],
                    d.q[2],
                    d.qd[0],
                    d.qdd[0],
                    d.qd[1],
                    d.qdd[1],
                    d.qd[2],
                    d.qdd[2],
                    r.f[0],
                    r.f[1]
                )
                .unwrap();
            }
        }
        Log::Noisy { sd_l, sd_p_bar, seed } => {
            let areas = Areas::from_spec(spec).unwrap();
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let mut gauss = move |sd: f64| {
                // Box–Muller.
                let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
                let u2: f64 = rng.gen_range(0.0..1.0);
                sd * (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
            };
            s.push_str("t,s_v,l_lift,l_tilt,p_lift_head,p_lift_rod,p_tilt_head,p_tilt_rod\n");
            for r in rows {
                write!(
                    s,
                    "{:e},{:e},{:e},{:e}",
                    r.t,
                    r.d.q[0],
                    r.d.q[1] + gauss(sd_l),
                    r.d.q[2] + gauss(sd_l)
                )
                .unwrap();
                for c in 0..2 {
                    // A rod-side pressure of 20 bar; the head side carries the rest.
                    let p_rod = 20.0;
                    let p_head = (r.f[c] + p_rod * 1e5 * areas.a[c][1]) / areas.a[c][0] / 1e5;
                    write!(s, ",{:e},{:e}", p_head + gauss(sd_p_bar), p_rod + gauss(sd_p_bar)).unwrap();
                }
                s.push('\n');
            }
        }
    }
    std::fs::write(path, s).unwrap();
}

/// `log.csv` (forces, exact derivatives) written in `dir`, and the params file's path there.
fn exact_log_in(dir: &Path, truth: &Spec, rows: &[Truth]) -> (PathBuf, PathBuf) {
    let log = dir.join("log.csv");
    write_log(&log, truth, rows, Log::Exact);
    (log, dir.join("params.toml"))
}

fn identify(name: &str, inputs: &[&Path], output: &Path, extra: &[&str]) -> Result<IdentifySummary, IdentifyError> {
    let mut v: Vec<String> = vec![
        "x".into(),
        "--spec".into(),
        spec_path(name).display().to_string(),
        "--input".into(),
    ];
    v.extend(inputs.iter().map(|p| p.display().to_string()));
    v.extend(["--output".into(), output.display().to_string()]);
    v.extend(extra.iter().map(|s| s.to_string()));
    run_identify(&Cli::parse_from(v).a)
}

/// K π of a spec's mass properties: the true base parameters.
fn base_of_spec(l: &dyn Linkage, s: &Spec) -> Vec<f64> {
    let names = l.param_names();
    let mut values = l.default_param_values();
    for b in &s.bodies {
        let n = b.name.to_lowercase();
        for (k, v) in [
            (format!("m_{n}"), b.mass),
            (format!("com_{n}_x"), b.com[0]),
            (format!("com_{n}_y"), b.com[1]),
            (format!("izz_{n}"), b.izz),
        ] {
            values[names.iter().position(|x| *x == k).unwrap()] = v;
        }
    }
    base_of(l.base_map(), l.base_names().len(), &standard_of(l, &values))
}

#[test]
fn exact_derivatives_recover_the_true_base_parameters() {
    for name in ["reverse_six_bar", "tp_linkage"] {
        let l = linkage(name);
        let truth = true_spec(name);
        let rows = simulate(&truth, (0..300).map(|k| k as f64 * 0.1), 0.03);
        let dir = tempfile::tempdir().unwrap();
        let (log, out) = exact_log_in(dir.path(), &truth, &rows);
        let s = identify(name, &[&log], &out, &["--phi0", "0.03"]).unwrap();
        println!("{s}");
        let want = base_of_spec(l, &truth);
        let spec = base_of_spec(l, &Spec::from_path(&spec_path(name)).unwrap());
        for (i, b) in s.base.iter().enumerate() {
            // Relative to the parameter, or to its spec value for one near zero.
            let scale = want[i].abs().max(1e-3 * spec[i].abs());
            let rel = (b.written - want[i]).abs() / scale;
            println!(
                "{name} {:<14} true {:>14.6e} identified {:>14.6e} rel {rel:.1e}",
                b.name, want[i], b.written
            );
            assert!(
                rel <= 1e-6,
                "{name}: {} = {} vs true {} (rel {rel:.2e})",
                b.name,
                b.written,
                want[i]
            );
        }
        assert!(
            s.rms_after[0] < 1e-6 * s.rms_before[0],
            "{name}: residual {:?} vs {:?}",
            s.rms_after,
            s.rms_before
        );
        assert!(out.is_file());
    }
}

/// Model error of the cylinder forces against the noise-free truth, RMS per
/// cylinder: the base regressor at the exact motion times π_b, minus the
/// reference simulator's forces.
fn model_error(l: &dyn Linkage, rows: &[Truth], pib: &[f64], phi0: f64) -> [f64; 2] {
    let r = pib.len();
    let mut yb = vec![0.0; 2 * r];
    let mut s = [0.0; 2];
    for t in rows {
        let m = linkgen::runtime::DriveMotion {
            q: t.d.q.into(),
            qd: t.d.qd.into(),
            qdd: t.d.qdd.into(),
        };
        l.base_regressor_into(&m, phi0, &mut yb).unwrap();
        for c in 0..2 {
            let f: f64 = (0..r).map(|i| yb[c * r + i] * pib[i]).sum();
            s[c] += (f - t.f[c]).powi(2);
        }
    }
    let n = rows.len() as f64;
    [(s[0] / n).sqrt(), (s[1] / n).sqrt()]
}

/// Positions only at 100 Hz, 0.1 mm and 0.5 bar noise: every base parameter
/// within 3σ of the truth, and the cylinder-force model error down ≥ 10×. With
/// `payload_kg` > 0 the log carries that payload (the spec's `[payload]` body,
/// merged into the true bucket), declared with `--payload-mass`; the model error
/// is then against the empty true machine on the same motion.
fn noisy_case(name: &str, seconds: f64, seed: u64, payload_kg: f64) {
    let l = linkage(name);
    let truth = true_spec(name);
    let n = (seconds * 100.0) as usize;
    let times = || (0..n).map(|k| k as f64 * 0.01);
    let rows = simulate(&truth, times(), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.csv");
    let mass = payload_kg.to_string();
    let mut flags = vec!["--bar"];
    if payload_kg > 0.0 {
        let loaded = simulate(&loaded_truth(&truth, payload_kg), times(), 0.0);
        write_log(&log, &truth, &loaded, noisy(seed));
        flags.extend(["--payload-mass", &mass]);
    } else {
        write_log(&log, &truth, &rows, noisy(seed));
    }
    let out = dir.path().join("params.toml");
    let s = identify(name, &[&log], &out, &flags).unwrap();
    println!("{s}");
    let want = base_of_spec(l, &truth);
    // z of the least-squares values and of the written ones (after the
    // physical projection, which is what identify outputs).
    let (mut worst, mut worst_ls): (f64, f64) = (0.0, 0.0);
    for (i, b) in s.base.iter().enumerate() {
        let z_ls = (b.identified - want[i]) / b.sd;
        let z = (b.written - want[i]) / b.sd;
        worst = worst.max(z.abs());
        worst_ls = worst_ls.max(z_ls.abs());
        println!(
            "{name} {:<14} true {:>12.5e} least squares {:>12.5e} (z {z_ls:+.2}) written {:>12.5e} ± {:>9.2e} (z {z:+.2})",
            b.name, want[i], b.identified, b.written, b.sd
        );
    }
    let pib_spec: Vec<f64> = s.base.iter().map(|b| b.spec).collect();
    let pib_out: Vec<f64> = s.base.iter().map(|b| b.written).collect();
    let before = model_error(l, &rows, &pib_spec, 0.0);
    let after = model_error(l, &rows, &pib_out, 0.0);
    println!(
        "{name}, {seconds} s, payload {payload_kg} kg: worst |z| written {worst:.2}, least squares {worst_ls:.2}; model error RMS F_lift {:.1} -> {:.1} N ({:.0}x), F_tilt {:.1} -> {:.1} N ({:.0}x); residual RMS vs the noisy log {:?} -> {:?}",
        before[0], after[0], before[0] / after[0], before[1], after[1], before[1] / after[1], s.rms_before, s.rms_after
    );
    assert!(worst <= 3.0, "{name}: a base parameter is {worst:.2} σ from the truth");
    for c in 0..2 {
        assert!(
            after[c] * 10.0 <= before[c],
            "{name}: model error {:?} -> {:?} is not 10x smaller",
            before,
            after
        );
    }
}

#[test]
fn noisy_positions_only_one_minute() {
    noisy_case("reverse_six_bar", 60.0, 2023, 0.0);
}

#[test]
fn noisy_positions_only_one_minute_with_a_known_payload() {
    noisy_case("reverse_six_bar", 60.0, 2026, 2500.0);
}

#[test]
#[ignore = "long logs: 3 minutes at 100 Hz per linkage, empty and with a known payload (run once for the README's figures)"]
fn noisy_positions_only_three_minutes_both_linkages() {
    noisy_case("reverse_six_bar", 180.0, 2024, 0.0);
    noisy_case("tp_linkage", 180.0, 2025, 0.0);
    noisy_case("reverse_six_bar", 180.0, 2027, 2500.0);
    noisy_case("tp_linkage", 180.0, 2028, 2500.0);
}

#[test]
fn a_log_without_motion_is_not_excited_and_writes_nothing() {
    let name = "reverse_six_bar";
    let truth = true_spec(name);
    let rm = ReferenceModel::new(&truth).unwrap();
    let q = [0.0, 1.6, 2.0];
    let s = rm.solve(0.0, &DriveSample::still(q), &rm.no_load(), 0.0, None).unwrap();
    let rows: Vec<Truth> = (0..200)
        .map(|k| Truth {
            t: k as f64 * 0.01,
            d: DriveSample::still(q),
            f: s.f_cyl,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("still.csv");
    write_log(&log, &truth, &rows, Log::Exact);
    let out = dir.path().join("params.toml");
    let e = identify(name, &[&log], &out, &[]).unwrap_err();
    let msg = e.to_string();
    println!("{msg}");
    assert!(matches!(e, IdentifyError::NotExcited { .. }), "{msg}");
    assert!(
        msg.contains("do not excite") && msg.contains("no params file written"),
        "{msg}"
    );
    // It names base parameters.
    assert!(linkage(name).base_names().iter().any(|n| msg.contains(n)), "{msg}");
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only the log: no temp file left"
    );
}

#[test]
fn csv_errors_carry_line_numbers_and_leave_an_existing_params_file_alone() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("bad.csv");
    std::fs::write(
        &log,
        "t,s_v,l_lift,l_tilt,f_lift,f_tilt\n0,0,1.6,2.0,1,2\n0.01,0,abc,2.0,1,2\n",
    )
    .unwrap();
    let out = dir.path().join("params.toml");
    std::fs::write(&out, "keep me").unwrap();
    let msg = identify("reverse_six_bar", &[&log], &out, &[]).unwrap_err().to_string();
    assert!(
        msg.contains("line 3") && msg.contains("l_lift") && msg.contains("abc"),
        "{msg}"
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    std::fs::write(
        &log,
        "t,s_v,l_lift,l_tilt,f_lift,f_tilt\n0,0,1.6,2.0,1,2\n0.01,0,1.6,2.0\n",
    )
    .unwrap();
    let msg = identify("reverse_six_bar", &[&log], &out, &[]).unwrap_err().to_string();
    assert!(msg.contains("line 3"), "{msg}");
    std::fs::write(&log, "t,s_v,l_lift,f_lift,f_tilt\n0,0,1.6,1,2\n").unwrap();
    let msg = identify("reverse_six_bar", &[&log], &out, &[]).unwrap_err().to_string();
    assert!(msg.contains("missing column") && msg.contains("l_tilt"), "{msg}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
}

/// The params file identify writes, applied with `--params`, makes Model F see
/// no load in a load-free log of the true machine (with the spec's parameters
/// it sees a phantom load).
#[test]
fn identified_params_file_applies_through_params() {
    let name = "reverse_six_bar";
    let l = linkage(name);
    let truth = true_spec(name);
    let rows = simulate(&truth, (0..200).map(|k| 0.5 + k as f64 * 0.15), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let (log, out) = exact_log_in(dir.path(), &truth, &rows);
    identify(name, &[&log], &out, &[]).unwrap();
    let calibrated = linkgen::identify::params_file::variant_with_file(&out, l, "model_f").unwrap();
    let spec_f = l.variants().iter().copied().find(|v| v.name() == "model_f").unwrap();
    let (mut worst_cal, mut worst_spec) = (0.0f64, 0.0f64);
    for r in &rows {
        let m = linkgen::runtime::DriveMotion {
            q: r.d.q.into(),
            qd: r.d.qd.into(),
            qdd: r.d.qdd.into(),
        };
        let f = nalgebra::Vector2::new(r.f[0], r.f[1]);
        let a = calibrated.phi_d2(&m, &f, 1.5 * PI, 0.0).unwrap();
        let b = spec_f.phi_d2(&m, &f, 1.5 * PI, 0.0).unwrap();
        worst_cal = worst_cal.max(a.f_buck_y0.abs());
        worst_spec = worst_spec.max(b.f_buck_y0.abs());
    }
    println!("phantom vertical bucket load: spec's parameters {worst_spec:.1} N, identified {worst_cal:.2e} N");
    assert!(
        worst_spec > 500.0,
        "the true machine should differ visibly from the spec ({worst_spec} N)"
    );
    assert!(worst_cal < 1e-6 * worst_spec, "calibrated phantom load {worst_cal} N");
    // A params file for another linkage, or with an unknown name, is refused with the file named.
    std::fs::write(&out, "linkage = \"tp_linkage\"\n[params]\nm_bucket = 1.0\n").unwrap();
    let e = linkgen::identify::params_file::variant_with_file(&out, l, "model_f")
        .err()
        .unwrap();
    assert!(e.contains("tp_linkage") && e.contains("params.toml"), "{e}");
    std::fs::write(&out, "linkage = \"reverse_six_bar\"\n[params]\nm_buckt = 1.0\n").unwrap();
    let e = linkgen::identify::params_file::variant_with_file(&out, l, "model_f")
        .err()
        .unwrap();
    assert!(e.contains("m_buckt"), "{e}");
    std::fs::write(&out, "linkage = \"reverse_six_bar\"\n[params]\nm_bucket = \"x\"\n").unwrap();
    let e = linkgen::identify::params_file::variant_with_file(&out, l, "model_f")
        .err()
        .unwrap();
    assert!(e.contains("line 3"), "{e}");
}

/// The true machine's parameters as a params file (the names `identify` writes).
fn true_params_file(path: &Path, truth: &Spec) {
    let mut values: Vec<(String, f64)> = Vec::new();
    for b in &truth.bodies {
        values.push((format!("m_{}", b.name), b.mass));
        values.push((format!("com_{}_x", b.name), b.com[0]));
        values.push((format!("com_{}_y", b.name), b.com[1]));
        values.push((format!("izz_{}", b.name), b.izz));
    }
    let refs: Vec<(&str, f64)> = values.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    let text = linkgen::identify::params_file::render(truth.name.as_str(), &["the true machine".into()], &refs);
    std::fs::write(path, text).unwrap();
}

/// `validate --params` runs the paper's validation on the calibrated machine: the
/// file's values go into the reference simulator and into every variant. Model F
/// then agrees with the reference as on the spec's machine (both sides moved), the
/// reference's cylinder forces are the true machine's, and the report names the file.
/// Applied to the reference alone, Model F would be visibly off.
#[test]
fn validate_with_params_runs_on_the_calibrated_machine() {
    use linkgen::validation::{compute, write_outputs, OutputOptions, Setup, ValidationConfig};
    let name = "reverse_six_bar";
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.toml");
    true_params_file(&params, &true_spec(name));
    let run = |setup: &Setup| {
        let mut c = ValidationConfig::from_spec(&setup.spec).unwrap();
        c.samples = 101;
        c.variants = vec!["model_f".into()];
        compute(setup, &c, &mut |_| {}).unwrap()
    };
    let worst = |v: &linkgen::validation::Validation| {
        let r = &v.runs[0];
        let f = r.variant("model_f").unwrap();
        f.stats.iter().map(|s| s.max).fold(0.0, f64::max) / r.peak_force
    };
    let plain = run(&Setup::load(&spec_path(name)).unwrap());
    let setup = Setup::load(&spec_path(name)).unwrap().with_params(&params).unwrap();
    let calibrated = run(&setup);
    let peak_lift = plain.runs[0].reference.iter().map(|r| r[1].abs()).fold(0.0, f64::max);
    let lift_change = plain.runs[0]
        .reference
        .iter()
        .zip(&calibrated.runs[0].reference)
        .map(|(a, b)| (a[1] - b[1]).abs() / peak_lift)
        .fold(0.0, f64::max);
    let mut half = setup;
    half.params = None; // the reference keeps the true machine, the variants the spec's
    let reference_only = run(&half);
    println!(
        "validate --params: Model F max error / peak {:.1e} (spec's machine {:.1e}); reference F_lift changed by up to \
         {:.1} % of its peak; params on the reference only: {:.1e}",
        worst(&calibrated),
        worst(&plain),
        100.0 * lift_change,
        worst(&reference_only)
    );
    assert!(worst(&calibrated) < 1e-9, "{}", worst(&calibrated));
    // Relative to F_lift's peak: the true machine moves it by 1.5 %; with the
    // spec's parameters it would not move at all.
    assert!(
        lift_change > 0.005,
        "the params file did not reach the reference ({lift_change})"
    );
    assert!(worst(&reference_only) > 1e-3, "{}", worst(&reference_only));
    let out = dir.path().join("out");
    write_outputs(&calibrated, &out, OutputOptions { plots: false }, &mut |_| {}).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("params.toml` over the spec (--params)"),
        "the report does not name the params file"
    );
    // A params file of another linkage is refused with the file named.
    std::fs::write(&params, "linkage = \"tp_linkage\"\n[params]\nm_bucket = 1.0\n").unwrap();
    let e = Setup::load(&spec_path(name)).unwrap().with_params(&params).unwrap_err();
    assert!(
        e.to_string().contains("params.toml") && e.to_string().contains("tp_linkage"),
        "{e}"
    );
}

// ------------------------------------------------------------------ weighing on a calibrated machine

/// The weighing cycle of [`weighing_bias_on_a_calibrated_machine`]: a lift from
/// 1.30 m at 0.08 m/s with the tilt cylinder held, sampled at 100 Hz.
const WEIGH_SHAPE: CycleShape = CycleShape {
    t_hold: 0.6,
    t_ramp: 0.4,
    t_lift: 3.0,
    l0: 1.30,
    rate: 0.08,
};

/// The drive motion of the weighing cycle at time `t` into it.
fn weigh_drive(t: f64) -> DriveSample {
    let [l, ld, ldd] = WEIGH_SHAPE.lift(t);
    DriveSample {
        q: [0.0, l, 2.05],
        qd: [0.0, ld, 0.0],
        qdd: [0.0, ldd, 0.0],
    }
}

/// The true machine's cylinder forces over one weighing cycle (`n` samples) with
/// no load and with a unit downward load at R: the forces are linear in the
/// payload at a fixed motion, so these two give every payload's.
fn weigh_cycle_forces(truth: &Spec, n: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let rm = ReferenceModel::new(truth).unwrap();
    let solve = |f: nalgebra::Vector2<f64>| -> Vec<[f64; 2]> {
        let mut guess = None;
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.01;
                let smp = rm
                    .solve(t, &weigh_drive(t), &rm.load_at("R", f).unwrap(), 0.0, guess.as_ref())
                    .unwrap();
                guess = Some(smp.config.clone());
                smp.f_cyl
            })
            .collect()
    };
    (
        solve(nalgebra::Vector2::zeros()),
        solve(nalgebra::Vector2::new(0.0, -1.0)),
    )
}

/// A log of `cycles` noisy weighing cycles of the true machine, each with a
/// payload drawn from 1000..6000 kg: the CSV text and the payloads.
fn weigh_cycles_log(truth: &Spec, cycles: usize) -> (String, Vec<f64>) {
    let n = (WEIGH_SHAPE.duration() / 0.01).round() as usize;
    let (zero, unit) = weigh_cycle_forces(truth, n);
    let areas = Areas::from_spec(truth).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(2023);
    let gauss = |sd: f64, rng: &mut rand::rngs::StdRng| {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen_range(0.0..1.0);
        sd * (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    };
    let mut text = String::from("t,s_v,l_lift,l_tilt,p_lift_head,p_lift_rod,p_tilt_head,p_tilt_rod\n");
    let mut payloads = Vec::new();
    for c in 0..cycles {
        let payload: f64 = rng.gen_range(1000.0..6000.0);
        payloads.push(payload);
        for k in 0..n {
            let tau = k as f64 * 0.01;
            let d = weigh_drive(tau);
            let w = if WEIGH_SHAPE.loaded(tau) { payload * 9.81 } else { 0.0 };
            write!(
                text,
                "{:.6},{:e},{:e},{:e}",
                c as f64 * WEIGH_SHAPE.duration() + tau,
                d.q[0],
                d.q[1] + gauss(1e-4, &mut rng),
                d.q[2] + gauss(1e-4, &mut rng)
            )
            .unwrap();
            for cyl in 0..2 {
                let f = zero[k][cyl] + w * (unit[k][cyl] - zero[k][cyl]);
                let p_rod = 8e5;
                let p_head = (f + p_rod * areas.a[cyl][1]) / areas.a[cyl][0];
                write!(
                    text,
                    ",{:e},{:e}",
                    p_head / 1e5 + gauss(0.5, &mut rng),
                    p_rod / 1e5 + gauss(0.5, &mut rng)
                )
                .unwrap();
            }
            text.push('\n');
        }
    }
    (text, payloads)
}

/// `weigh` of `log` on linkage `name` with `extra` flags: the payload error's
/// mean, its standard error, and the mean per-cycle σ (kg).
fn weigh_bias(name: &str, log: &Path, out: &Path, payloads: &[f64], extra: &[&str]) -> (f64, f64, f64) {
    #[derive(Parser)]
    struct W {
        #[command(flatten)]
        a: linkgen::estimate::WeighArgs,
    }
    let mut v: Vec<String> = ["x", "--spec"].iter().map(|s| s.to_string()).collect();
    v.push(spec_path(name).display().to_string());
    v.extend(["--input".into(), log.display().to_string(), "--output".into()]);
    v.push(out.display().to_string());
    v.extend(
        ["--bar", "--sigma-length", "1e-4", "--sigma-pressure", "0.5"]
            .iter()
            .map(|s| s.to_string()),
    );
    v.extend(extra.iter().map(|s| s.to_string()));
    let sum = linkgen::estimate::run_weigh(&W::parse_from(v).a).unwrap();
    let k = payloads.len();
    assert_eq!(sum.cycles.len(), k);
    let err: Vec<f64> = sum.cycles.iter().zip(payloads).map(|(c, m)| c.payload_kg - m).collect();
    let mean = err.iter().sum::<f64>() / k as f64;
    let sd = (err.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (k - 1) as f64).sqrt();
    let sigma = sum.cycles.iter().map(|c| c.sd_kg.unwrap()).sum::<f64>() / k as f64;
    (mean, sd / (k as f64).sqrt(), sigma)
}

/// Payload bias of `weigh` over 200 noisy cycles of the true machine, with the
/// spec's parameters and with the ones `identify` found from a 3-minute
/// load-free log of the same machine.
#[test]
#[ignore = "long: a 3-minute calibration log and 200 weighing cycles (run once for the README's figures)"]
fn weighing_bias_on_a_calibrated_machine() {
    let name = "reverse_six_bar";
    let truth = true_spec(name);
    let dir = tempfile::tempdir().unwrap();
    // 1. Calibrate.
    let rows = simulate(&truth, (0..18000).map(|k| k as f64 * 0.01), 0.0);
    let log = dir.path().join("calib.csv");
    write_log(&log, &truth, &rows, noisy(77));
    let params = dir.path().join("params.toml");
    let s = identify(name, &[&log], &params, &["--bar"]).unwrap();
    println!("{s}");
    // 2. Weighing cycles of the true machine, weighed with either parameter set.
    let (text, payloads) = weigh_cycles_log(&truth, 200);
    let log = dir.path().join("cycles.csv");
    std::fs::write(&log, text).unwrap();
    let out = dir.path().join("out.csv");
    let (bias_spec, sem_spec, sig_spec) = weigh_bias(name, &log, &out, &payloads, &[]);
    let p = params.display().to_string();
    let (bias_cal, sem_cal, sig_cal) = weigh_bias(name, &log, &out, &payloads, &["--params", &p]);
    println!(
        "payload bias over 200 cycles: spec's parameters {bias_spec:+.2} ± {sem_spec:.2} kg (per-cycle σ {sig_spec:.2} kg); \
         calibrated {bias_cal:+.2} ± {sem_cal:.2} kg (per-cycle σ {sig_cal:.2} kg)"
    );
    assert!(
        bias_spec.abs() > 10.0 * sig_spec,
        "the uncalibrated machine should be visibly biased"
    );
    assert!(
        bias_cal.abs() <= sig_cal,
        "calibrated bias {bias_cal} kg vs per-cycle σ {sig_cal} kg"
    );
}

/// Writes a 1M-row noisy log (the 3-minute log tiled in time) to
/// `$LINKGEN_MILLION_LOG`, for timing `linkgen identify` on 1M rows.
#[test]
#[ignore = "writes an 80 MB file for the throughput figure"]
fn million_row_log() {
    let Some(path) = std::env::var_os("LINKGEN_MILLION_LOG") else {
        return;
    };
    let name = "reverse_six_bar";
    let truth = true_spec(name);
    let rows = simulate(&truth, (0..18000).map(|k| k as f64 * 0.01), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one.csv");
    write_log(&one, &truth, &rows, noisy(5));
    let text = std::fs::read_to_string(&one).unwrap();
    let (header, body) = text.split_once('\n').unwrap();
    let mut out = String::with_capacity(90 << 20);
    out.push_str(header);
    out.push('\n');
    let mut n = 0;
    'tiles: for tile in 0.. {
        for line in body.lines() {
            let (t, rest) = line.split_once(',').unwrap();
            let t: f64 = t.parse().unwrap();
            writeln!(out, "{:.2},{rest}", t + 180.0 * tile as f64).unwrap();
            n += 1;
            if n == 1_000_000 {
                break 'tiles;
            }
        }
    }
    std::fs::write(path, out).unwrap();
}

/// A load on the bucket in a log declared load-free is reported: three logs,
/// the third with a 5 kN push at R for half of it.
#[test]
fn an_undeclared_load_is_reported() {
    let name = "reverse_six_bar";
    let truth = true_spec(name);
    let rm = ReferenceModel::new(&truth).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut logs = Vec::new();
    for k in 0..3 {
        let mut guess = None;
        let rows: Vec<Truth> = (0..200)
            .map(|i| {
                let t = 30.0 * k as f64 + i as f64 * 0.1;
                let d = motion(&truth, t);
                let f = if k == 2 && i % 100 < 50 {
                    nalgebra::Vector2::new(-5000.0, 0.0)
                } else {
                    nalgebra::Vector2::zeros()
                };
                let s = rm
                    .solve(t, &d, &rm.load_at("R", f).unwrap(), 0.0, guess.as_ref())
                    .unwrap();
                guess = Some(s.config.clone());
                Truth { t, d, f: s.f_cyl }
            })
            .collect();
        let p = dir.path().join(format!("log{k}.csv"));
        write_log(&p, &truth, &rows, Log::Exact);
        logs.push(p);
    }
    let out = dir.path().join("params.toml");
    let refs: Vec<&Path> = logs.iter().map(|p| p.as_path()).collect();
    let s = identify(name, &refs, &out, &[]).unwrap();
    println!("{s}");
    only_log2_reported(&s.warnings, "load on the bucket where none was declared");
}

/// Of three logs, log2 alone is reported, with `says`.
fn only_log2_reported(warnings: &[String], says: &str) {
    let names = |w: &&String, logs: &[&str]| logs.iter().any(|l| w.contains(l));
    assert!(
        warnings.iter().any(|w| names(&w, &["log2.csv"]) && w.contains(says)),
        "{says}: {warnings:?}"
    );
    assert!(
        !warnings.iter().any(|w| names(&w, &["log0.csv", "log1.csv"])),
        "{warnings:?}"
    );
}

/// A known payload is subtracted before the fit: three noise-free logs with
/// exact derivatives (empty, 1.5 t, 3 t in the bucket, simulated by the reference
/// as one rigid body with the bucket) recover the true base parameters as the
/// load-free logs do. Declared wrongly, the log stands out and is reported.
#[test]
fn known_payloads_recover_the_true_base_parameters() {
    let payloads = [0.0, 1500.0, 3000.0];
    for name in ["reverse_six_bar", "tp_linkage"] {
        let l = linkage(name);
        let truth = true_spec(name);
        let dir = tempfile::tempdir().unwrap();
        let mut logs = Vec::new();
        for (k, &kg) in payloads.iter().enumerate() {
            let machine = if kg > 0.0 {
                loaded_truth(&truth, kg)
            } else {
                truth.clone()
            };
            let rows = simulate(&machine, (0..150).map(|i| 20.0 * k as f64 + i as f64 * 0.1), 0.03);
            let p = dir.path().join(format!("log{k}.csv"));
            write_log(&p, &truth, &rows, Log::Exact);
            logs.push(p);
        }
        let refs: Vec<&Path> = logs.iter().map(|p| p.as_path()).collect();
        let out = dir.path().join("params.toml");
        let declared = |masses: &str| {
            let mut flags = vec!["--phi0", "0.03", "--payload-mass"];
            flags.extend(masses.split(' '));
            identify(name, &refs, &out, &flags).unwrap()
        };
        let s = declared("0 1500 3000");
        println!("{s}");
        let want = base_of_spec(l, &truth);
        let spec = base_of_spec(l, &Spec::from_path(&spec_path(name)).unwrap());
        let worst = s
            .base
            .iter()
            .enumerate()
            .map(|(i, b)| (b.written - want[i]).abs() / want[i].abs().max(1e-3 * spec[i].abs()))
            .fold(0.0, f64::max);
        println!("{name}, known payloads 0/1.5/3 t: worst relative error {worst:.1e}");
        assert!(worst <= 1e-6, "{name}: worst relative error {worst:.2e}");
        assert!(
            !s.warnings.iter().any(|w| w.contains("load on the bucket")),
            "{name}: {:?}",
            s.warnings
        );
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(
            text.contains("Known payloads") && text.contains("log2.csv: 3000 kg"),
            "{text}"
        );
        if name != "reverse_six_bar" {
            continue;
        }
        // The 3 t payload left undeclared, then declared as 2 t: log2 is reported.
        for (masses, says) in [
            ("0 1500 0", "where none was declared"),
            ("0 1500 2000", "other than the declared 2000 kg"),
        ] {
            let s = declared(masses);
            println!("declared {masses}: {:?}", s.warnings);
            only_log2_reported(&s.warnings, says);
        }
    }
}

/// A negative or non-finite payload, or one mass too few, is an error that
/// names the flag, and no params file (nor a temporary one) is written.
#[test]
fn a_bad_payload_mass_is_refused_and_writes_nothing() {
    let name = "reverse_six_bar";
    let truth = true_spec(name);
    let rows = simulate(&truth, (0..50).map(|k| k as f64 * 0.1), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let (log, out) = exact_log_in(dir.path(), &truth, &rows);
    for (masses, says) in [
        (vec!["-5"], "not a mass"),
        (vec!["NaN"], "not a mass"),
        (vec!["inf"], "not a mass"),
        (vec!["100", "200"], "2 value(s) for 1 --input log(s)"),
    ] {
        let mut flags = vec!["--payload-mass"];
        flags.extend(&masses);
        let e = identify(name, &[&log], &out, &flags).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, IdentifyError::KnownLoad(_)), "{masses:?}: {msg}");
        assert!(
            msg.contains("--payload-mass") && msg.contains(says),
            "{masses:?}: {msg}"
        );
        assert!(msg.contains("no params file written"), "{msg}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "only the log");
    }
}
