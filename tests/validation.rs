//! The validation run (Section 5): inverse kinematics, kinematic and dynamic
//! validation against the reference simulator, stroke errors and the CLI.
//!
//! Runs use 201 samples (Δt = 0.05 s) to keep debug-mode test time low; nothing
//! here depends on the sample count except the run time.

use std::process::Command;

use linkgen::trajectory::{sample_times, tip_target};
use linkgen::validation::{self, IkError, InverseKinematics, Setup, ValidationConfig, ValidationError};

mod common;
use common::spec_path;

const SAMPLES: usize = 201;

fn setup() -> Setup {
    Setup::load(&spec_path()).expect("the default spec loads and matches its compiled linkage")
}

fn config(setup: &Setup) -> ValidationConfig {
    let mut c = ValidationConfig::from_spec(&setup.spec).unwrap();
    c.samples = SAMPLES;
    c
}

fn quiet() -> impl FnMut(validation::Progress<'_>) {
    |_| {}
}

/// The generated tip at the IK joint motion reproduces the plan: pose, rates and
/// accelerations. The IK solves pose to 1e-13 and the rates by 3×3 solves of a
/// well-conditioned Jacobian, so anything near 1e-9 would be a real defect.
#[test]
fn ik_round_trip_reproduces_the_plan() {
    let s = setup();
    let c = config(&s);
    let ik = InverseKinematics::new(s.linkage, &s.spec).unwrap();
    let plan = ik.plan(c.zeta, c.t_max, c.attitude_peak);
    let times = sample_times(plan.t_max, SAMPLES);
    let path = ik.solve_path(&plan, &times, || {}).unwrap();
    assert_eq!(path.len(), SAMPLES);
    // The plan starts at the dig pose.
    let dig = ik.dig_pose();
    assert!((plan.start[0] - dig[0]).abs() < 1e-15 && (plan.start[1] - dig[1]).abs() < 1e-15);
    let mut worst = [0.0f64; 3];
    for smp in &path {
        // Re-evaluate the generated tip independently of the IK's own bookkeeping.
        let tip = s.linkage.tip(&smp.joint).unwrap();
        let g = tip_target(&plan, smp.t);
        let want = [
            [g.pos[0], g.pos[1], g.attitude],
            [g.vel[0], g.vel[1], g.attitude_rate],
            [g.acc[0], g.acc[1], g.attitude_acc],
        ];
        let got = [tip.pose, tip.vel, tip.acc];
        for d in 0..3 {
            for k in 0..3 {
                worst[d] = worst[d].max((got[d][k] - want[d][k]).abs());
            }
        }
        // The drive motion is drive_from_joint of the joint motion, and phi_k2 maps it back.
        let back = s.linkage.phi_k2(&smp.drive).unwrap();
        for k in 0..3 {
            assert!((back.q[k] - smp.joint.q[k]).abs() < 1e-9, "t={}: phi_k2 q[{k}]", smp.t);
            assert!(
                (back.qd[k] - smp.joint.qd[k]).abs() < 1e-9,
                "t={}: phi_k2 qd[{k}]",
                smp.t
            );
            assert!(
                (back.qdd[k] - smp.joint.qdd[k]).abs() < 1e-9,
                "t={}: phi_k2 qdd[{k}]",
                smp.t
            );
        }
    }
    eprintln!("IK round trip worst |pose|, |vel|, |acc| errors: {worst:?}");
    for w in worst {
        assert!(w <= 1e-9, "round-trip error {w}");
    }
}

/// The IK's drive rates and accelerations against central differences of IK drive
/// positions solved at t ± h.
///
/// First derivative, h = 1e-4 s: truncation h²/6·|l'''| with |l'''| of order 1 m/s³
/// (≈ 2e-9), rounding ≈ 1e-13 m (Newton tolerance) / h = 1e-9; bound 1e-6 m/s.
/// Second derivative, h = 1e-3 s: truncation h²/12·|l''''| ≈ 1e-7, rounding
/// 4·1e-13 / h² = 4e-7; bound 1e-5 m/s². A wrong chain-rule term is ≥ 1e-3.
#[test]
fn ik_drive_derivatives_match_central_differences() {
    let s = setup();
    let c = config(&s);
    let ik = InverseKinematics::new(s.linkage, &s.spec).unwrap();
    let plan = ik.plan(c.zeta, c.t_max, c.attitude_peak);
    let path = ik.solve_path(&plan, &sample_times(plan.t_max, SAMPLES), || {}).unwrap();
    for &t in &[0.37, 1.5, 2.5, 4.9, 5.0, 6.25, 8.8, 9.6] {
        let near = path
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .unwrap();
        let g = near.joint.q;
        let at = |tt: f64| ik.solve_at(&plan, tt, g).unwrap();
        let mid = at(t);
        let h = 1e-4;
        let (p, m) = (at(t + h), at(t - h));
        for k in 0..3 {
            let fd = (p.drive.q[k] - m.drive.q[k]) / (2.0 * h);
            assert!(
                (mid.drive.qd[k] - fd).abs() <= 1e-6,
                "t={t} k={k}: qd {} vs fd {fd}",
                mid.drive.qd[k]
            );
        }
        let h = 1e-3;
        let (p, m) = (at(t + h), at(t - h));
        for k in 0..3 {
            let fd = (p.drive.q[k] - 2.0 * mid.drive.q[k] + m.drive.q[k]) / (h * h);
            assert!(
                (mid.drive.qdd[k] - fd).abs() <= 1e-5,
                "t={t} k={k}: qdd {} vs fd {fd}",
                mid.drive.qdd[k]
            );
        }
    }
}

/// One validation computation shared by the kinematic and dynamic checks below.
fn computed() -> &'static validation::Validation {
    static V: std::sync::OnceLock<validation::Validation> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        let s = setup();
        let c = config(&s);
        validation::compute(&s, &c, &mut quiet()).unwrap()
    })
}

/// Section 5.1: the reference simulator driven by the IK drive motion follows the
/// planned tip path (and its velocity and acceleration) to 1e-9.
#[test]
fn kinematic_validation_error_is_below_1e_9_m() {
    let v = computed();
    let k = &v.kinematics;
    assert_eq!(k.error_x.len(), SAMPLES);
    eprintln!(
        "tip error x avg {:.3e} max {:.3e}, y avg {:.3e} max {:.3e}; vel {:.3e}, acc {:.3e}, attitude {:.3e}",
        k.stats_x.avg,
        k.stats_x.max,
        k.stats_y.avg,
        k.stats_y.max,
        k.max_velocity_error,
        k.max_acceleration_error,
        k.max_attitude_error
    );
    assert!(k.stats_x.max <= 1e-9, "x error {}", k.stats_x.max);
    assert!(k.stats_y.max <= 1e-9, "y error {}", k.stats_y.max);
    assert!(k.max_attitude_error <= 1e-9, "attitude error {}", k.max_attitude_error);
    assert!(k.max_velocity_error <= 1e-9, "velocity error {}", k.max_velocity_error);
    assert!(
        k.max_acceleration_error <= 1e-9,
        "acceleration error {}",
        k.max_acceleration_error
    );
    // The path really moves (a constant path would pass the above trivially): the
    // cardioid's height is y − y0 = 2ζ + ζ s(1 − s), s = sin θ ∈ [−1, 1], so 9ζ/4 at s = 1/2.
    let span = k.calculated.iter().map(|c| c[1]).fold(f64::NEG_INFINITY, f64::max)
        - k.calculated.iter().map(|c| c[1]).fold(f64::INFINITY, f64::min);
    assert!(
        (span - 2.25 * v.config.zeta).abs() < 1e-3 * v.config.zeta,
        "y span {span}"
    );
}

/// Section 5.2: Model F, the exact rigid-body model, recovers the reference
/// F_vehicle and the applied bucket force to 1e-6 × the peak force, in every run.
#[test]
fn model_f_errors_are_below_1e_6_of_peak_force() {
    let v = computed();
    assert_eq!(v.runs.len(), 2, "the spec's φ_R and the printed 3π/2");
    assert!((v.runs[1].phi_r - 1.5 * std::f64::consts::PI).abs() < 1e-15);
    for run in &v.runs {
        let f = run
            .variant("model_f")
            .expect("model_f is a variant of the default spec");
        assert_eq!(f.errors.len(), SAMPLES);
        assert!(run.peak_force >= v.config.xi * 0.99, "peak {}", run.peak_force);
        for (k, s) in f.stats.iter().enumerate() {
            eprintln!(
                "φ_R = {}: Model F force {k}: max error {:.3e} N, peak {:.1} N",
                run.phi_r, s.max, run.peak_force
            );
            assert!(s.max <= 1e-6 * run.peak_force, "force {k}: {} N", s.max);
        }
        // The check is not vacuous: the approximate models do differ from the truth.
        let m1 = run.variant("model_1").unwrap();
        assert!(m1.stats[0].max > 1e-3 * run.peak_force);
        // The claim check is computed on every run of the default spec.
        let cc = run.claim_check().unwrap();
        assert_eq!(cc.rows.len(), 9);
    }
}

/// A path that leaves a stroke (ζ = 3 m) is an error naming the cylinder, the time and
/// the length against its range; every sample before it is inside the strokes.
#[test]
fn leaving_a_stroke_is_an_error_naming_cylinder_and_time() {
    let s = setup();
    let mut c = config(&s);
    c.zeta = 3.0;
    let err = validation::compute(&s, &c, &mut quiet()).unwrap_err();
    let msg = err.to_string();
    let ValidationError::Ik(IkError::StrokeExceeded {
        cylinder,
        t,
        length,
        min,
        max,
    }) = &err
    else {
        panic!("expected a stroke error, got: {msg}");
    };
    eprintln!("{msg}");
    assert!(s.spec.drive_cylinders().iter().any(|cy| &cy.name == cylinder));
    assert!(*length < *min || *length > *max);
    assert!(*t > 0.0 && *t <= c.t_max);
    assert!(msg.contains(cylinder.as_str()), "{msg}");
    assert!(msg.contains(&format!("t = {t:.4} s")), "{msg}");
    assert!(msg.contains(&format!("[{min}, {max}]")), "{msg}");
    // The samples before the failing one solve fine.
    let ik = InverseKinematics::new(s.linkage, &s.spec).unwrap();
    let plan = ik.plan(c.zeta, c.t_max, c.attitude_peak);
    let before: Vec<f64> = sample_times(c.t_max, SAMPLES).into_iter().filter(|x| x < t).collect();
    assert!(!before.is_empty());
    ik.solve_path(&plan, &before, || {}).unwrap();
}

fn linkgen() -> Command {
    Command::new(env!("CARGO_BIN_EXE_linkgen"))
}

/// The CLI writes report.md, the CSV files, summary.json and every figure as PNG + SVG.
#[test]
fn cli_writes_report_csv_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = linkgen()
        .args(["validate", "--samples", "201", "--out"])
        .arg(&out)
        .arg("--spec")
        .arg(spec_path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "stdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("Error_avg") && stdout.contains("Claim check"),
        "{stdout}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in ["Table 1", "sin_pi_t", "ζ", "φ0", "samples", "Model N", "claim"] {
        assert!(report.contains(needle), "report.md lacks `{needle}`");
    }
    for csv in [
        "motion.csv",
        "tip_path.csv",
        "forces_phi_r_240deg.csv",
        "forces_phi_r_270deg.csv",
    ] {
        let (header, rows) = linkgen::report::read_csv(&out.join(csv)).unwrap();
        assert_eq!(rows.len(), 201, "{csv}");
        assert_eq!(header[0], "t", "{csv}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().map(Vec::len), Some(2));
    let mut figures = vec![
        "fig09_drive_accelerations".to_string(),
        "fig10_tip_path".into(),
        "fig11_tip_errors".into(),
    ];
    for tag in ["phi_r_240deg", "phi_r_270deg"] {
        for f in [
            "fig13_driving_forces",
            "fig14_vehicle_force",
            "fig15_bucket_force_x0",
            "fig16_bucket_force_y0",
        ] {
            figures.push(format!("{f}_{tag}"));
        }
    }
    for f in &figures {
        let png = std::fs::read(out.join(format!("{f}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{f}.png is not a PNG");
        let svg = std::fs::read_to_string(out.join(format!("{f}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{f}.svg is not an SVG");
        assert!(report.contains(&format!("{f}.png")), "report.md does not show {f}");
        // The figure's content, not only its file: Figs. 14–16 hold one curve per
        // variant plus the truth, and name the spec's cylinders in Fig. 13.
        // plotters writes each text on a line of its own between the tags.
        let texts = |label: &str| svg.matches(&format!(">\n{label}\n</text>")).count();
        if f.starts_with("fig14") {
            assert_eq!(texts("Model F"), 2, "{f}: Model F in both panels' legends");
            assert_eq!(texts("reference"), 1, "{f}: the truth once");
            assert_eq!(texts("F_vehicle (N)"), 1, "{f}: y label");
        }
        if f.starts_with("fig13") {
            assert_eq!((texts("F_lift (N)"), texts("F_tilt (N)")), (1, 1), "{f}");
        }
    }
    // Without --variant, `estimate` takes the spec's exact variant ([comparison] exact).
    let loads = dir.path().join("loads.csv");
    let o = linkgen()
        .arg("estimate")
        .arg("--spec")
        .arg(spec_path())
        .arg("--input")
        .arg(out.join("motion.csv"))
        .arg("--output")
        .arg(&loads)
        .output()
        .unwrap();
    let (said, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{err}");
    assert!(said.contains("reverse_six_bar / model_f"), "{said}");
}

/// Which variant is exact and what the claims compare are spec data: another
/// `[comparison]` changes the report's roles without any code naming a variant.
#[test]
fn claims_and_the_exact_variant_come_from_the_spec() {
    use linkgen::spec::{Claim, ClaimForce, Comparison};
    let mut spec = linkgen::spec::Spec::from_path(&spec_path()).unwrap();
    spec.comparison = Comparison {
        exact: Some("model_2".into()),
        claims: vec![Claim {
            variant: "model_2".into(),
            against: vec!["model_1".into()],
            forces: vec![ClaimForce::FBuckY0, ClaimForce::FVehicle],
            limit: 0.5,
            note: String::new(),
        }],
    };
    let s = Setup::from_spec(&spec_path(), spec).unwrap();
    let mut c = config(&s);
    c.samples = 51;
    c.variants = vec!["model_1".into(), "model_2".into()];
    let v = validation::compute(&s, &c, &mut quiet()).unwrap();
    assert_eq!(v.exact.as_deref(), Some("model_2"));
    let labels: Vec<&str> = v.variants.iter().map(|vi| vi.label.as_str()).collect();
    assert_eq!(labels, ["Model 1", "Model 2"], "labels from the titles");
    let run = &v.runs[0];
    let cc = run.claim_check().unwrap();
    assert_eq!(cc.rows.len(), 2);
    assert_eq!(cc.verdicts.len(), 1);
    assert_eq!(cc.verdicts[0].statement, "Model 2 ≤ 50 % of Model 1 in F_buck,y0 and F_vehicle");
    let (m1, m2) = (run.variant("model_1").unwrap(), run.variant("model_2").unwrap());
    let y0 = &cc.rows[0];
    assert_eq!((y0.force, y0.variant.as_str(), y0.against.as_str()), ("F_buck,y0", "Model 2", "Model 1"));
    assert_eq!(y0.ratio_avg, m2.stats[2].avg / m1.stats[2].avg);
    assert_eq!(cc.rows[1].ratio_max, m2.stats[0].max / m1.stats[0].max);
    // The verdict is the rows' (Model 2's vehicle error is Model 1's size: not met).
    assert_eq!(cc.verdicts[0].met, cc.rows.iter().all(|r| r.met()));
    // A claim naming a variant the run leaves out is reported, not guessed.
    let mut c1 = c.clone();
    c1.variants = vec!["model_2".into()];
    let v1 = validation::compute(&s, &c1, &mut quiet()).unwrap();
    let why = v1.runs[0].claim_check().unwrap_err();
    assert!(why.contains("model_1"), "{why}");
}

/// User errors exit non-zero with a message, never a panic.
#[test]
fn cli_errors_are_clear_and_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let o = linkgen()
            .args(args)
            .arg("--out")
            .arg(dir.path().join("o"))
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (code, err) = run(&["validate", "--spec", "/nonexistent/spec.toml"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("error:") && err.contains("/nonexistent/spec.toml") && !err.contains("panicked"),
        "{err}"
    );

    // A valid spec whose stem is not a compiled linkage (not the README's example
    // name `my_loader`, which a user following the README does compile).
    let stem = "linkgen_test_uncompiled";
    assert!(linkgen::generated::linkage(stem).is_none());
    let copy = dir.path().join(format!("{stem}.toml"));
    std::fs::copy(spec_path(), &copy).unwrap();
    let (code, err) = run(&["validate", "--spec", copy.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(stem) && err.contains("model/") && err.contains("rebuild"),
        "{err}"
    );

    let spec = spec_path();
    let (code, err) = run(&["validate", "--spec", spec.to_str().unwrap(), "--variants", "model_x"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("model_x") && err.contains("model_n"), "{err}");

    let (code, err) = run(&[
        "validate",
        "--spec",
        spec.to_str().unwrap(),
        "--zeta",
        "3",
        "--samples",
        "201",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("stroke") && err.contains("t = "), "{err}");

    let (code, err) = run(&["validate", "--samples", "1"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("samples"), "{err}");

    // clap's own usage errors exit with 2.
    let (code, err) = run(&["validate", "--phi-r", "north"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("north"), "{err}");
}

/// A spec file that differs from the one the code was generated from (here a
/// heavier bucket) is refused: the compiled numbers would silently be wrong.
#[test]
fn a_spec_that_differs_from_the_compiled_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(spec_path())
        .unwrap()
        .replacen("mass = 1600.0", "mass = 1900.0", 1);
    let path = dir.path().join("reverse_six_bar.toml");
    std::fs::write(&path, text).unwrap();
    let err = Setup::load(&path).expect_err("a changed spec must not load");
    let msg = err.to_string();
    assert!(
        msg.contains("differs from the one the compiled code was generated from"),
        "{msg}"
    );
    // The unchanged file, copied elsewhere, still loads.
    std::fs::copy(spec_path(), &path).unwrap();
    assert!(Setup::load(&path).is_ok());
}
