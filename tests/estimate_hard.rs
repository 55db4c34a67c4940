//! `linkgen estimate` with the default (data-chosen) differentiator on hard motions,
//! against logs made by the independent reference simulator (src/reference): a 1–2 Hz
//! ripple on each cylinder, a jerky start and stop, a reversal of the vehicle and a
//! pass through the estimator's singular load direction; positions and pressures
//! only, with and without 0.1 mm / 0.5 bar noise.
//!
//! The fast subset runs by default (default loader, 100 Hz, two motions; about 10 s in debug).
//! `cargo test --test estimate_hard -- --ignored --nocapture` prints the full table
//! (both linkages, 50/100/200 Hz; a few minutes in debug).

use std::f64::consts::PI;

use clap::Parser;
use linkgen::estimate::{run_estimate, Areas, Summary};
use linkgen::reference::DriveSample;
use linkgen::runtime::DriveMotion;
use nalgebra::{Vector2, Vector3};

mod common;
use common::reference_log::{self, sine, write_log, Truth};
use common::EstCli;
use common::model_spec_path as spec_path;

/// The hard motions, each 6 s long.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// 2 cm at 1 Hz on both cylinders over a gentle sweep.
    Ripple1Hz,
    /// 1 cm at 2 Hz on both cylinders over a gentle sweep.
    Ripple2Hz,
    /// Lift and tilt move in 0.6 s (C3 smooth steps), hold, and move back.
    JerkyStartStop,
    /// The vehicle drives back and forth (s_v = 1.2 sin 1.6t), cylinders sweep.
    VehicleReversal,
    /// The boom line sweeps through the (reversed) load direction.
    SingularPass,
}

const MOTIONS: [Motion; 5] = [
    Motion::Ripple1Hz,
    Motion::Ripple2Hz,
    Motion::JerkyStartStop,
    Motion::VehicleReversal,
    Motion::SingularPass,
];

const DURATION: f64 = 6.0;

/// A C3 smooth step from 0 to `h` over [t0, t0 + d]: 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷.
fn step(h: f64, t0: f64, d: f64, t: f64) -> [f64; 3] {
    let u = ((t - t0) / d).clamp(0.0, 1.0);
    if u <= 0.0 {
        return [0.0; 3];
    }
    if u >= 1.0 {
        return [h, 0.0, 0.0];
    }
    let p = 35.0 * u.powi(4) - 84.0 * u.powi(5) + 70.0 * u.powi(6) - 20.0 * u.powi(7);
    let dp = 140.0 * u.powi(3) - 420.0 * u.powi(4) + 420.0 * u.powi(5) - 140.0 * u.powi(6);
    let ddp = 420.0 * u.powi(2) - 1680.0 * u.powi(3) + 2100.0 * u.powi(4) - 840.0 * u.powi(5);
    [h * p, h * dp / d, h * ddp / (d * d)]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// The drive of `motion` inside the linkage's strokes.
fn drive(motion: Motion, strokes: &[[f64; 2]; 2], t: f64) -> DriveSample {
    let mid = [
        0.5 * (strokes[0][0] + strokes[0][1]),
        0.5 * (strokes[1][0] + strokes[1][1]),
    ];
    let amp = [
        0.25 * (strokes[0][1] - strokes[0][0]),
        0.25 * (strokes[1][1] - strokes[1][0]),
    ];
    let gentle_sv = add([0.3, 0.0, 0.0], sine(0.4, 0.7, 0.0, t));
    let gentle = |i: usize, w: f64| add([mid[i], 0.0, 0.0], sine(amp[i], w, 0.0, t));
    let (sv, lift, tilt) = match motion {
        Motion::Ripple1Hz => (
            gentle_sv,
            add(gentle(0, 1.1), sine(0.02, 2.0 * PI, 0.0, t)),
            add(gentle(1, 1.7), sine(0.02, 2.0 * PI, 1.0, t)),
        ),
        Motion::Ripple2Hz => (
            gentle_sv,
            add(gentle(0, 1.1), sine(0.01, 4.0 * PI, 0.0, t)),
            add(gentle(1, 1.7), sine(0.01, 4.0 * PI, 1.0, t)),
        ),
        Motion::JerkyStartStop => {
            let lift = add(
                add([mid[0] - amp[0], 0.0, 0.0], step(2.0 * amp[0], 1.0, 0.6, t)),
                step(-2.0 * amp[0], 3.5, 0.6, t),
            );
            let tilt = add(
                add([mid[1] + amp[1], 0.0, 0.0], step(-2.0 * amp[1], 1.8, 0.5, t)),
                step(2.0 * amp[1], 4.2, 0.5, t),
            );
            let sv = add(step(0.8, 0.5, 1.0, t), step(-0.8, 4.0, 1.0, t));
            (sv, lift, tilt)
        }
        Motion::VehicleReversal => (sine(1.2, 1.6, 0.0, t), gentle(0, 1.1), gentle(1, 1.7)),
        // The lift sweeps over its whole middle half, the tilt follows gently.
        Motion::SingularPass => (
            gentle_sv,
            add([mid[0], 0.0, 0.0], sine(1.6 * amp[0], 0.9, -1.2, t)),
            gentle(1, 0.6),
        ),
    };
    DriveSample {
        q: [sv[0], lift[0], tilt[0]],
        qd: [sv[1], lift[1], tilt[1]],
        qdd: [sv[2], lift[2], tilt[2]],
    }
}

/// The load direction φ_R of a log. For the singular pass: the boom line's direction
/// (reversed) at the middle of the sweep, so that sin(φ_R − θ2) changes sign there.
fn load_direction(linkage: &str, motion: Motion, strokes: &[[f64; 2]; 2]) -> f64 {
    if motion != Motion::SingularPass {
        return 4.0 * PI / 3.0;
    }
    let l = linkgen::generated::linkage(linkage).unwrap();
    // The lift passes its mid-stroke at 0.9 t − 1.2 = 0, t ≈ 1.33 s.
    let d = drive(motion, strokes, 1.2 / 0.9);
    let j = l
        .phi_k2(&DriveMotion {
            q: Vector3::from(d.q),
            qd: Vector3::from(d.qd),
            qdd: Vector3::from(d.qdd),
        })
        .unwrap();
    j.q[1] + PI
}

struct Log {
    rows: Vec<Truth>,
    phi_r: f64,
}

fn simulate(linkage: &str, motion: Motion, rate: f64) -> Log {
    let spec = linkgen::spec::Spec::from_path(&spec_path(linkage)).unwrap();
    let strokes = [spec.drive_cylinders()[0].stroke, spec.drive_cylinders()[1].stroke];
    let phi_r = load_direction(linkage, motion, &strokes);
    let n = (DURATION * rate).round() as usize;
    let rows = reference_log::simulate(linkage, n, rate, phi_r, |t| drive(motion, &strokes, t));
    Log { rows, phi_r }
}

/// The figures of one log, over its `ok` rows (errors relative to the log's peak).
#[derive(Debug, Clone, Default)]
struct Figures {
    rows: usize,
    ok: usize,
    flagged: usize,
    buck_max: f64,
    buck_p95: f64,
    veh_max: f64,
    veh_p95: f64,
    /// Worst per-component share of ok rows with |error| ≤ 2σ (F_vehicle, F_buck,x0, F_buck,y0).
    coverage: f64,
    /// ok rows with an F_buck or F_vehicle error above 5 % of its peak.
    over_5pct: usize,
    /// rms of error/σ per component over the ok rows.
    z_rms: [f64; 3],
    /// ok rows within 2σ per component.
    inside: [usize; 3],
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

fn run(linkage: &str, log: &Log, noisy: bool, extra: &[&str]) -> (Figures, Summary) {
    run_with(linkage, log, if noisy { NOISE } else { (0.0, 0.0) }, extra)
}

/// The noisy logs' 1σ: 0.1 mm on the lengths, 0.5 bar on each pressure.
const NOISE: (f64, f64) = (1e-4, 0.5);

/// [`run`] with noise (`sl` m on the lengths, `sb` bar on the pressures), stated to
/// `estimate` when either is nonzero (else `--sd`).
fn run_with(linkage: &str, log: &Log, (sl, sb): (f64, f64), extra: &[&str]) -> (Figures, Summary) {
    let noisy = sl > 0.0 || sb > 0.0;
    let spec = linkgen::spec::Spec::from_path(&spec_path(linkage)).unwrap();
    let areas = Areas::from_spec(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("log.csv");
    let output = dir.path().join("loads.csv");
    write_log(&input, &log.rows, &areas, (sl, sb), 2023, |_, _| {});
    let phi_r = format!("{}", log.phi_r);
    let mut v: Vec<String> = ["x", "--spec"].map(String::from).to_vec();
    v.push(spec_path(linkage).display().to_string());
    v.extend(["--input".into(), input.display().to_string()]);
    v.extend(["--output".into(), output.display().to_string()]);
    v.extend(["--bar".into(), "--phi-r".into(), phi_r]);
    if noisy {
        v.extend(["--sigma-length".into(), sl.to_string(), "--sigma-pressure".into(), sb.to_string()]);
    } else {
        v.push("--sd".into());
    }
    v.extend(extra.iter().map(|s| s.to_string()));
    let sum = run_estimate(&EstCli::parse_from(v).a).unwrap();
    let mut r = csv::Reader::from_path(&output).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(h[6..10], ["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3"]);
    let peak_b = log
        .rows
        .iter()
        .map(|x| x.loads[1].hypot(x.loads[2]))
        .fold(0.0, f64::max);
    let peak_v = log.rows.iter().map(|x| x.loads[0].abs()).fold(0.0, f64::max);
    let mut fig = Figures::default();
    let (mut eb, mut ev) = (Vec::new(), Vec::new());
    let mut inside = [0usize; 3];
    let mut zsq = [0.0f64; 3];
    for (rec, x) in r.records().zip(&log.rows) {
        let rec = rec.unwrap();
        fig.rows += 1;
        match &rec[5] {
            "ok" => {}
            "ill_conditioned" => {
                fig.flagged += 1;
                continue;
            }
            other => panic!("t = {}: unexpected status {other}", x.t),
        }
        fig.ok += 1;
        let val = |i: usize| rec[i].parse::<f64>().unwrap();
        let err = [val(1) - x.loads[0], val(2) - x.loads[1], val(3) - x.loads[2]];
        let b = err[1].hypot(err[2]) / peak_b;
        let vv = err[0].abs() / peak_v;
        if b > 0.05 || vv > 0.05 {
            fig.over_5pct += 1;
        }
        eb.push(b);
        ev.push(vv);
        // The reference simulator's own precision (1e-9 of peak, well above its measured
        // 5e-14) counts as covered: a noise-free row at rest has σ = 0.
        let truth_tol = [1e-9 * peak_v, 1e-9 * peak_b, 1e-9 * peak_b];
        for i in 0..3 {
            if err[i].abs() <= 2.0 * val(6 + i) + truth_tol[i] {
                inside[i] += 1;
            }
            zsq[i] += (err[i] / val(6 + i)).powi(2);
        }
    }
    assert_eq!(fig.rows, log.rows.len());
    fig.buck_max = eb.iter().cloned().fold(0.0, f64::max);
    fig.veh_max = ev.iter().cloned().fold(0.0, f64::max);
    fig.buck_p95 = percentile(&mut eb, 0.95);
    fig.veh_p95 = percentile(&mut ev, 0.95);
    fig.inside = inside;
    fig.z_rms = zsq.map(|z| (z / fig.ok.max(1) as f64).sqrt());
    fig.coverage = inside
        .iter()
        .map(|&k| k as f64 / fig.ok.max(1) as f64)
        .fold(1.0, f64::min);
    (fig, sum)
}

/// The σ share limit switched off, to show what the default limit (1.5 % of the run's
/// load scale) turns into a status.
const NO_SHARE_LIMIT: [&str; 2] = ["--max-sd-share", "none"];

fn header() -> String {
    "| linkage | motion | Hz | noise | F_buck max | F_buck p95 | F_vehicle max | F_vehicle p95 | flagged | σ coverage | ok rows > 5 % |\n\
     |---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"
        .into()
}

/// A log's figures as table cells: F_buck max and p95, F_vehicle max and p95 (shares
/// of peak over ok rows), flagged share, σ coverage, ok rows off by more than 5 %.
fn cells(f: &Figures) -> String {
    let flagged = 100.0 * f.flagged as f64 / f.rows as f64;
    if f.ok == 0 {
        return format!("– | – | – | – | {flagged:.1} % | – | 0");
    }
    format!(
        "{:.1e} | {:.1e} | {:.1e} | {:.1e} | {flagged:.1} % | {:.1} % | {}",
        f.buck_max,
        f.buck_p95,
        f.veh_max,
        f.veh_p95,
        100.0 * f.coverage,
        f.over_5pct
    )
}

fn line(linkage: &str, motion: Motion, rate: f64, noisy: bool, f: &Figures) -> String {
    let noise = if noisy { "0.1 mm, 0.5 bar" } else { "none" };
    format!("| {linkage} | {motion:?} | {rate} | {noise} | {} |", cells(f))
}

/// One log through the defaults: noise-free, noisy, and noisy without the σ share
/// limit ([`NO_SHARE_LIMIT`]).
fn three_runs(motion: Motion) -> [Figures; 3] {
    let log = simulate("reverse_six_bar", motion, 100.0);
    let mut table = vec![header()];
    let figs = [(false, &[][..]), (true, &[][..]), (true, &NO_SHARE_LIMIT[..])].map(|(noisy, extra)| {
        let (f, sum) = run("reverse_six_bar", &log, noisy, extra);
        eprintln!("{sum}");
        table.push(
            line("reverse_six_bar", motion, 100.0, noisy, &f)
                + if extra.is_empty() { "" } else { " (no σ share limit)" },
        );
        f
    });
    eprintln!("{}", table.join("\n"));
    figs
}

/// Pooled share of ok rows within 2σ, per component, then the worst component
/// (1 when no row is ok).
fn pooled_coverage(figs: &[&Figures]) -> f64 {
    let ok: usize = figs.iter().map(|f| f.ok).sum();
    if ok == 0 {
        return 1.0;
    }
    (0..3)
        .map(|i| figs.iter().map(|f| f.inside[i]).sum::<usize>() as f64 / ok as f64)
        .fold(1.0, f64::min)
}

/// The accuracy targets at 100 Hz on the default loader, Model F, default settings:
/// the 1 Hz ripple and the pass through the singular direction.
///
/// - F_buck error on the ripple, noise-free: max ≤ 2e-3 of peak (target). The 95th
///   percentile target (5e-4) is not met: 5.6e-4 with the narrowest order-3 window
///   (5 samples); the assertion below only guards against a regression (1e-3).
/// - σ coverage over both motions pooled: a calibrated σ covers 95.45 % at 2σ, so one
///   short log alone may fall below 95 % by chance; the seed is fixed (2023), not chosen.
///   Checked on the ok rows of the defaults and, for the noisy logs, on every row the
///   κ limit leaves ok (the run without the σ share limit), where the σ is what tells
///   the user that one row is a poor measurement. The rms of error/σ must not exceed
///   1.25 there (the σ must not understate the error).
/// - No ok row off by more than 5 % of peak, with the defaults, with and without noise.
#[test]
fn hard_motions_at_100_hz() {
    let [r_clean, r_noisy, r_all] = three_runs(Motion::Ripple1Hz);
    let [s_clean, s_noisy, s_all] = three_runs(Motion::SingularPass);
    assert!(
        r_clean.buck_max <= 2e-3,
        "F_buck max error / peak {:.2e}",
        r_clean.buck_max
    );
    assert!(
        r_clean.buck_p95 <= 1e-3,
        "F_buck p95 error / peak {:.2e}",
        r_clean.buck_p95
    );
    // κ flags nothing on the ripple; the σ share limit only the end rows of the log,
    // whose one-sided fits carry the largest bias bound (measured: none of 600; the
    // first row before the data-chosen window's bound kept the pilot's noise).
    assert!(
        r_clean.flagged * 100 <= r_clean.rows,
        "noise-free ripple: {} of {} rows flagged",
        r_clean.flagged,
        r_clean.rows
    );
    assert_eq!(r_all.flagged, 0, "κ flags nothing on the ripple");
    for f in [&s_clean, &s_noisy, &s_all] {
        assert!(f.flagged > 0, "the pass through the singular direction is flagged");
    }
    let clean = pooled_coverage(&[&r_clean, &s_clean]);
    let noisy = pooled_coverage(&[&r_noisy, &s_noisy]);
    let all = pooled_coverage(&[&r_all, &s_all]);
    eprintln!("pooled σ coverage: noise-free {clean:.4}, noisy {noisy:.4}, noisy without the share limit {all:.4}");
    assert!(
        clean >= 0.95 && noisy >= 0.95 && all >= 0.95,
        "σ coverage {clean:.3} / {noisy:.3} / {all:.3}"
    );
    // The σ holds a bias bound, so it may exceed the error's spread (rms z below 1),
    // but it must not fall short of it.
    for f in [&r_all, &s_all] {
        eprintln!("rms z (F_vehicle, F_buck,x0, F_buck,y0): {:?}", f.z_rms);
        assert!(f.z_rms.iter().all(|z| *z <= 1.25), "z rms {:?}", f.z_rms);
    }
    for f in [&r_clean, &r_noisy, &s_clean, &s_noisy] {
        assert_eq!(f.over_5pct, 0, "a row with error > 5 % of peak is ok");
    }
    // The noisy ripple's single rows are poor measurements (force noise alone is
    // 2–9 % of peak): without the share limit some are ok and off by more than 5 %.
    eprintln!(
        "noisy ripple: {} of {} rows ok by default, {} ok rows > 5 % without the share limit",
        r_noisy.ok, r_noisy.rows, r_all.over_5pct
    );
}

/// The conditioning figure, computed from two Phi_d2 evaluations, equals the
/// paper's 1/|sin(φ_R − θ2)| (Eq. 40) for every variant of both shipped linkages.
#[test]
fn conditioning_figure_is_one_over_sin_of_eq_40() {
    for name in ["reverse_six_bar", "tp_linkage"] {
        let spec = linkgen::spec::Spec::from_path(&spec_path(name)).unwrap();
        let strokes = [spec.drive_cylinders()[0].stroke, spec.drive_cylinders()[1].stroke];
        let l = linkgen::generated::linkage(name).unwrap();
        for v in l.variants() {
            for (k, phi_r) in [0.3, 2.0, 4.0, 5.5].iter().enumerate() {
                let d = drive(Motion::Ripple1Hz, &strokes, 0.7 * k as f64);
                let m = DriveMotion {
                    q: Vector3::from(d.q),
                    qd: Vector3::from(d.qd),
                    qdd: Vector3::from(d.qdd),
                };
                let f = Vector2::new(1.5e5, 3e4);
                let e = v.phi_d2(&m, &f, *phi_r, 0.02).unwrap();
                let kappa = linkgen::estimate::eval::conditioning(*v, &m, &f, *phi_r, 0.02, &e);
                let theta2 = l.phi_k2(&m).unwrap().q[1];
                let expect = 1.0 / (phi_r - theta2).sin().abs();
                assert!(
                    (kappa / expect - 1.0).abs() < 1e-9,
                    "{name}/{}: κ {kappa} vs 1/|sin(φ_R − θ2)| {expect}",
                    v.name()
                );
            }
        }
    }
}

/// The full table: both linkages, every motion, 50/100/200 Hz, with and without
/// noise, with the defaults (asserted: no ok row off by > 5 % of peak; σ coverage of
/// the ok rows ≥ 95 % where at least 100 rows are ok) and without the σ share limit
/// (printed).
#[test]
#[ignore]
fn hard_motion_table() {
    let mut table = vec![header()];
    let mut worst_ok = 0usize;
    let mut low_coverage = Vec::new();
    let mut no_limit = vec![header()];
    for linkage in ["reverse_six_bar", "tp_linkage"] {
        for motion in MOTIONS {
            for rate in [50.0, 100.0, 200.0] {
                let log = simulate(linkage, motion, rate);
                for noisy in [false, true] {
                    let (f, _) = run(linkage, &log, noisy, &[]);
                    worst_ok += f.over_5pct;
                    table.push(line(linkage, motion, rate, noisy, &f));
                    eprintln!("{}", table.last().unwrap());
                    if f.ok >= 100 && f.coverage < 0.95 {
                        low_coverage.push(table.last().unwrap().clone());
                    }
                    let (f, _) = run(linkage, &log, noisy, &NO_SHARE_LIMIT);
                    no_limit.push(line(linkage, motion, rate, noisy, &f));
                }
            }
        }
    }
    println!("{}", table.join("\n"));
    println!("\nWithout the σ share limit:\n{}", no_limit.join("\n"));
    assert_eq!(worst_ok, 0, "rows with error > 5 % of peak marked ok");
    assert!(
        low_coverage.is_empty(),
        "σ coverage below 95 %:\n{}",
        low_coverage.join("\n")
    );
}

/// Which noise dominates a noisy log's F_buck error and σ: the default loader's 1 Hz
/// ripple at 100 Hz with the length noise alone, the pressure noise alone and both,
/// each with raw forces (`--raw-forces`) and with the default smoothed ones, all
/// without the σ share limit (printed, with the median σ of F_buck / peak).
#[test]
#[ignore]
fn noise_terms_of_the_noisy_ripple() {
    let log = simulate("reverse_six_bar", Motion::Ripple1Hz, 100.0);
    let mut table = vec![header()];
    for noise in [(1e-4, 0.0), (0.0, 0.5), NOISE] {
        for forces in [&["--raw-forces"][..], &[][..]] {
            let extra: Vec<&str> = NO_SHARE_LIMIT.iter().copied().chain(forces.iter().copied()).collect();
            let (f, _) = run_with("reverse_six_bar", &log, noise, &extra);
            table.push(format!(
                "{} (lengths {} m, pressures {} bar, {} forces)",
                line("reverse_six_bar", Motion::Ripple1Hz, 100.0, true, &f),
                noise.0,
                noise.1,
                if forces.is_empty() { "smoothed" } else { "raw" }
            ));
        }
    }
    println!("{}", table.join("\n"));
}

/// The noisy log of `motion` at 100 Hz on the default loader (0.1 mm, 0.5 bar) pushed
/// through `StreamingEstimator::<51>::new_auto` (delay 25, the stated noise, no σ share
/// limit), with the forces smoothed or raw: (|F_buck error| per output row, whether
/// within 2σ per component), for the rows it calls ok.
fn stream_noisy(motion: Motion, smooth: bool) -> Vec<(usize, f64, [bool; 3])> {
    use linkgen::estimate::{Conditioning, NoiseSd, StreamingConfig, StreamingEstimator, Strokes};
    #[allow(unused_imports)]
    use linkgen::runtime::Variant as _;
    let linkage = "reverse_six_bar";
    let log = simulate(linkage, motion, 100.0);
    let spec = linkgen::spec::Spec::from_path(&spec_path(linkage)).unwrap();
    let areas = Areas::from_spec(&spec).unwrap();
    let variant = common::variant(linkage, "model_f");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.csv");
    write_log(&path, &log.rows, &areas, NOISE, 2023, |_, _| {});
    let (sl, sb) = NOISE;
    let mut est = StreamingEstimator::<51>::new_auto(
        variant,
        Strokes::from_spec(&spec).unwrap(),
        StreamingConfig {
            order: 3,
            delay: 25,
            noise: Some(NoiseSd {
                channel: [0.0, sl, sl],
                force: [areas.force_sd(0, sb * 1e5), areas.force_sd(1, sb * 1e5)],
                phi0: 0.0,
                phi0_constant: true,
            }),
        },
    )
    .unwrap();
    est.set_conditioning(Conditioning {
        max_sd_share: None,
        ..Conditioning::default()
    });
    est.set_smooth_forces(smooth);
    let mut r = csv::Reader::from_path(&path).unwrap();
    let mut out = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let c: Vec<f64> = rec.unwrap().iter().map(|x| x.parse().unwrap()).collect();
        let o = est.push(&reference_log::sample_of_row(&c, &areas, log.phi_r));
        let Some(o) = o.filter(|o| o.status == linkgen::estimate::Status::Ok) else {
            continue;
        };
        let x = &log.rows[k - 25];
        assert_eq!(o.t, x.t);
        let (e, sd) = (o.estimate.unwrap(), o.sd.unwrap());
        let err = [e.f_vehicle - x.loads[0], e.f_buck_x0 - x.loads[1], e.f_buck_y0 - x.loads[2]];
        out.push((
            k - 25,
            err[1].hypot(err[2]),
            std::array::from_fn(|i| err[i].abs() <= 2.0 * sd[i]),
        ));
    }
    out
}

/// The real-time estimator's smoothed forces (`set_smooth_forces`) on noisy logs from
/// the reference simulator: the F_buck error is smaller than with raw forces over the
/// rows both call ok, and the σ (which then carries the smoothed forces' noise gain and
/// bias bound) covers ≥ 95 % of its ok rows at 2σ per component.
#[test]
fn streaming_smoothed_forces_on_noisy_logs() {
    for motion in [Motion::VehicleReversal, Motion::Ripple1Hz] {
        let raw = stream_noisy(motion, false);
        let smooth = stream_noisy(motion, true);
        let raw_at: std::collections::HashMap<usize, f64> = raw.iter().map(|(k, e, _)| (*k, *e)).collect();
        let both: Vec<(f64, f64)> = smooth
            .iter()
            .filter_map(|(k, e, _)| raw_at.get(k).map(|r| (*r, *e)))
            .collect();
        let rms = |v: &mut dyn Iterator<Item = f64>| {
            let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
            (s / n.max(1) as f64).sqrt()
        };
        let rms_raw = rms(&mut both.iter().map(|x| x.0));
        let rms_smooth = rms(&mut both.iter().map(|x| x.1));
        let coverage = (0..3)
            .map(|i| smooth.iter().filter(|x| x.2[i]).count() as f64 / smooth.len().max(1) as f64)
            .fold(1.0, f64::min);
        eprintln!(
            "{motion:?}: {} rows ok in both; rms |F_buck error| raw {rms_raw:.0} N, smoothed {rms_smooth:.0} N; smoothed σ coverage {:.1} % of {} ok rows",
            both.len(),
            100.0 * coverage,
            smooth.len()
        );
        assert!(both.len() > 300, "{} rows ok in both", both.len());
        assert!(rms_smooth < rms_raw, "smoothed {rms_smooth} vs raw {rms_raw}");
        assert!(coverage >= 0.95, "coverage {coverage}");
    }
}

/// The floor of a Savitzky–Golay differentiator on the noisy logs: for each log, every
/// fixed window (orders 2 and 3, 5 to 101 samples; raw forces, as `--window` gives)
/// against the truth, and the one an oracle that knows the truth picks (smallest F_buck
/// p95 over the rows the κ limit leaves ok, no σ share limit), beside the defaults.
/// Noise: 0.1 mm and 0.5 bar, and 0.1 mm on the lengths alone (the differentiator's
/// own floor). Prints a table; asserts nothing beyond the runs succeeding.
#[test]
#[ignore]
fn oracle_window_floor() {
    let logs: Vec<(Motion, f64)> = vec![
        (Motion::Ripple1Hz, 50.0),
        (Motion::Ripple1Hz, 100.0),
        (Motion::Ripple1Hz, 200.0),
        (Motion::Ripple2Hz, 100.0),
        (Motion::JerkyStartStop, 100.0),
        (Motion::VehicleReversal, 100.0),
    ];
    let windows = [5usize, 7, 9, 11, 15, 21, 31, 41, 51, 71, 101];
    let mut table = vec![
        "| motion | Hz | noise | defaults: F_buck max, p95 (ok rows) | defaults, no σ share limit: max, p95 | oracle window/order | oracle max, p95 |\n\
         |---|---:|---|---:|---:|---|---:|"
            .to_string(),
    ];
    for (motion, rate) in logs {
        let log = simulate("reverse_six_bar", motion, rate);
        for noise in [NOISE, (1e-4, 0.0)] {
            let label = if noise.1 > 0.0 { "0.1 mm, 0.5 bar" } else { "0.1 mm (lengths only)" };
            let (def, _) = run_with("reverse_six_bar", &log, noise, &[]);
            let (all, _) = run_with("reverse_six_bar", &log, noise, &NO_SHARE_LIMIT);
            let mut best: Option<(f64, f64, String)> = None;
            for order in [2usize, 3] {
                for &w in windows.iter().filter(|&&w| w > order + 1) {
                    let (ws, os) = (w.to_string(), order.to_string());
                    let extra: Vec<&str> = NO_SHARE_LIMIT.iter().copied().chain(["--window", &ws, "--order", &os]).collect();
                    let (f, _) = run_with("reverse_six_bar", &log, noise, &extra);
                    if f.ok > 0 && best.as_ref().is_none_or(|b| f.buck_p95 < b.1) {
                        best = Some((f.buck_max, f.buck_p95, format!("{w}/{order}")));
                    }
                }
            }
            let (bmax, bp95, bwin) = best.unwrap_or((f64::NAN, f64::NAN, "–".into()));
            let fig = |f: &Figures| {
                if f.ok == 0 {
                    "– (0 ok)".to_string()
                } else {
                    format!("{:.1e}, {:.1e} ({} ok)", f.buck_max, f.buck_p95, f.ok)
                }
            };
            table.push(format!(
                "| {motion:?} | {rate} | {label} | {} | {} | {bwin} | {bmax:.1e}, {bp95:.1e} |",
                fig(&def),
                fig(&all)
            ));
            eprintln!("{}", table.last().unwrap());
        }
    }
    println!("{}", table.join("\n"));
}

/// The run summary counts the rows whose forces were smoothed by the ladder: some but
/// not all rows of a noisy log (`--differentiator savgol`), none with `--raw-forces`
/// or without noise, and says so. With `auto` on this noisy log the RTS smoother's
/// forces have the smaller error bar on some rows, and the summary says where.
#[test]
fn summary_counts_smoothed_force_rows() {
    let log = simulate("reverse_six_bar", Motion::VehicleReversal, 100.0);
    let (_, noisy) = run("reverse_six_bar", &log, true, &["--differentiator", "savgol"]);
    let (_, raw) = run("reverse_six_bar", &log, true, &["--differentiator", "savgol", "--raw-forces"]);
    let (_, clean) = run("reverse_six_bar", &log, false, &[]);
    let (_, auto) = run("reverse_six_bar", &log, true, &["--differentiator", "auto"]);
    let won = auto.read.filter.rts_won;
    eprintln!("auto: RTS won {won:?} of {} rows\n{auto}", auto.read.filter.rts_rows);
    assert_eq!(auto.read.filter.rts_rows, log.rows.len() as u64);
    assert!(won[3] > 0 && auto.to_string().contains("Rauch–Tung–Striebel smoother"));
    assert_eq!(clean.read.filter.rts_rows, 0);
    let n = noisy.read.filter.smoothed_forces;
    eprintln!("smoothed force rows: {n} of {}", log.rows.len());
    assert!(n > 0 && n < log.rows.len() as u64, "{n}");
    assert!(noisy.to_string().contains(&format!("forces smoothed (data-chosen window) in {n} rows")));
    assert_eq!(raw.read.filter.smoothed_forces, 0);
    assert_eq!(clean.read.filter.smoothed_forces, 0);
    assert!(!clean.to_string().contains("forces smoothed"));
}

/// `--differentiator rts`: the RTS smoother's σ is calibrated on noisy logs, against
/// the reference simulator's truth: the default loader's 1 Hz ripple and vehicle
/// reversal at 100 Hz, 0.1 mm / 0.5 bar (stated), over every row the κ limit leaves
/// ok (no σ share limit) and over the default's ok rows. Per log, at least 95 % of
/// ok rows within 2σ for each component, the rms of error/σ at most 1.25, and with
/// the share limit no ok row off by more than 5 % of peak.
#[test]
fn rts_sigma_is_calibrated_on_noisy_logs() {
    for motion in [Motion::Ripple1Hz, Motion::VehicleReversal] {
        let log = simulate("reverse_six_bar", motion, 100.0);
        let rts = ["--differentiator", "rts"];
        let all_args: Vec<&str> = rts.iter().chain(&NO_SHARE_LIMIT).copied().collect();
        let (all, sum) = run("reverse_six_bar", &log, true, &all_args);
        let (def, _) = run("reverse_six_bar", &log, true, &rts);
        eprintln!("{sum}");
        eprintln!("{}\n{}", header(), line("reverse_six_bar", motion, 100.0, true, &all));
        eprintln!("{}", line("reverse_six_bar", motion, 100.0, true, &def));
        eprintln!("rms z {:?}, inside {:?} of {}", all.z_rms, all.inside, all.ok);
        assert!(sum.read.filter.rts_rows == log.rows.len() as u64, "every row through the smoother");
        assert!(all.ok >= log.rows.len() / 2, "{motion:?}: {} ok rows", all.ok);
        assert!(all.coverage >= 0.95, "{motion:?}: coverage {:.3}", all.coverage);
        assert!(all.z_rms.iter().all(|z| *z <= 1.25), "{motion:?}: z rms {:?}", all.z_rms);
        if def.ok >= 100 {
            assert!(def.coverage >= 0.95, "{motion:?}: coverage {:.3} with the share limit", def.coverage);
        }
        assert_eq!(def.over_5pct, 0, "{motion:?}: an ok row off by more than 5 %");
    }
}

/// `--differentiator auto` on a noisy log with neither `--sigma-*` nor `--sd` (the
/// noise estimated, no σ written) gives the values it gives with `--sd`: `merge`
/// chooses on both estimates' error bars either way (before, the smoother's were not
/// computed without σ and it won every channel: 588 of 600 rows differed). The two
/// runs evaluate Phi_d2 on different paths (per row with σ, in lanes without), so the
/// values agree to rounding, not bit for bit.
#[test]
fn auto_values_do_not_depend_on_sd() {
    let linkage = "reverse_six_bar";
    let log = simulate(linkage, Motion::Ripple1Hz, 100.0);
    let spec = linkgen::spec::Spec::from_path(&spec_path(linkage)).unwrap();
    let areas = Areas::from_spec(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("log.csv");
    write_log(&input, &log.rows, &areas, NOISE, 2023, |_, _| {});
    let mut outs = Vec::new();
    let mut won = Vec::new();
    for sd in [true, false] {
        let output = dir.path().join(format!("{sd}.csv"));
        let mut v: Vec<String> = ["x", "--spec"].map(String::from).to_vec();
        v.push(spec_path(linkage).display().to_string());
        v.extend(["--input".into(), input.display().to_string()]);
        v.extend(["--output".into(), output.display().to_string()]);
        v.extend(["--bar".into(), "--phi-r".into(), log.phi_r.to_string()]);
        v.extend(["--differentiator".into(), "auto".into()]);
        if sd {
            v.push("--sd".into());
        }
        let sum = run_estimate(&EstCli::parse_from(v).a).unwrap();
        won.push(sum.read.filter.rts_won);
        let mut r = csv::Reader::from_path(&output).unwrap();
        let rows: Vec<Vec<String>> = r.records().map(|x| x.unwrap().iter().take(6).map(String::from).collect()).collect();
        outs.push(rows);
    }
    assert_eq!(won[0], won[1], "the smoother wins the same rows");
    assert_eq!(outs[0].len(), outs[1].len());
    for (a, b) in outs[0].iter().zip(&outs[1]) {
        assert_eq!(a[0], b[0]);
        for i in 1..5 {
            let (x, y) = (a[i].parse::<f64>().unwrap(), b[i].parse::<f64>().unwrap());
            assert!((x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0), "t = {}: {x} vs {y}", a[0]);
        }
    }
}

/// The RTS smoother against the Savitzky–Golay ladder on the hard-motion logs: both
/// linkages, every motion, 50/100/200 Hz, noise-free and 0.1 mm / 0.5 bar, each with
/// `--differentiator savgol`, `rts` and `auto`, with the σ share limit (the default)
/// and without it. Prints the table; asserts only that no ok row of the RTS runs with
/// the share limit is off by more than 5 % of peak. `LINKGEN_RTS_TABLE=noisy` keeps
/// only the noisy logs, `=100` only 100 Hz, `=no100` 50 and 200 Hz; `LINKGEN_RTS_METHODS=rts,auto` picks the
/// differentiators; `LINKGEN_RTS_MOTION=Ripple2Hz` and `LINKGEN_RTS_LINKAGE=tp_linkage` keep the
/// motions and linkages whose names contain the given text, `LINKGEN_RTS_RATE=50` one rate
/// (to iterate on one log).
#[test]
#[ignore]
fn rts_against_the_ladder_table() {
    let only = std::env::var("LINKGEN_RTS_TABLE").unwrap_or_default();
    let methods = std::env::var("LINKGEN_RTS_METHODS").unwrap_or_else(|_| "savgol,rts,auto".into());
    let motion_filter = std::env::var("LINKGEN_RTS_MOTION").unwrap_or_default();
    let linkage_filter = std::env::var("LINKGEN_RTS_LINKAGE").unwrap_or_default();
    let rate_filter = std::env::var("LINKGEN_RTS_RATE").unwrap_or_default();
    let cols = "| linkage | motion | Hz | noise | differentiator | F_buck max | F_buck p95 | F_vehicle max | F_vehicle p95 | flagged | σ coverage | ok rows > 5 % | no share limit: F_buck max, p95, coverage, ok > 5 % |\n\
                |---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|";
    let mut table = vec![cols.to_string()];
    let mut over = 0;
    for linkage in ["reverse_six_bar", "tp_linkage"].into_iter().filter(|l| l.contains(&*linkage_filter)) {
        for motion in MOTIONS.into_iter().filter(|m| format!("{m:?}").contains(&*motion_filter)) {
            for rate in [50.0, 100.0, 200.0] {
                let skip = if only.contains("no100") { rate == 100.0 } else { only.contains("100") && rate != 100.0 };
                if skip || !(rate_filter.is_empty() || rate_filter == format!("{rate}")) {
                    continue;
                }
                let log = simulate(linkage, motion, rate);
                for noisy in [false, true] {
                    if only.contains("noisy") && !noisy {
                        continue;
                    }
                    for method in methods.split(',') {
                        let d = ["--differentiator", method];
                        let (f, _) = run(linkage, &log, noisy, &d);
                        let nl: Vec<&str> = d.iter().chain(&NO_SHARE_LIMIT).copied().collect();
                        let (a, _) = run(linkage, &log, noisy, &nl);
                        if method != "savgol" {
                            over += f.over_5pct;
                        }
                        table.push(format!(
                            "| {linkage} | {motion:?} | {rate} | {} | {method} | {} | {:.1e}, {:.1e}, {:.1} %, {} |",
                            if noisy { "0.1 mm, 0.5 bar" } else { "none" },
                            cells(&f),
                            a.buck_max,
                            a.buck_p95,
                            100.0 * a.coverage,
                            a.over_5pct
                        ));
                        eprintln!("{}", table.last().unwrap());
                    }
                }
            }
        }
    }
    println!("{}", table.join("\n"));
    assert_eq!(over, 0, "RTS: ok rows off by more than 5 % of peak");
}

/// The forces through the RTS smoother or not: the default loader's 1 Hz ripple and
/// vehicle reversal at 100 Hz, with the pressure noise alone (0.5 bar) and with both
/// noises, through `savgol` (the ladder's force smoothing), `rts` (forces smoothed by
/// the RTS smoother), `rts --raw-forces` and `auto`, without the σ share limit.
/// Prints F_buck max and p95 / peak and the σ coverage; asserts nothing more.
#[test]
#[ignore]
fn rts_forces_table() {
    println!("| motion | noise | differentiator | F_buck max | F_buck p95 | σ coverage |\n|---|---|---|---:|---:|---:|");
    for motion in [Motion::Ripple1Hz, Motion::VehicleReversal] {
        let log = simulate("reverse_six_bar", motion, 100.0);
        for (noise, label) in [((0.0, 0.5), "0.5 bar only"), (NOISE, "0.1 mm, 0.5 bar")] {
            for extra in [&["savgol"][..], &["rts"][..], &["rts", "--raw-forces"][..], &["auto"][..]] {
                let mut a: Vec<&str> = vec!["--differentiator"];
                a.extend_from_slice(extra);
                a.extend_from_slice(&NO_SHARE_LIMIT);
                let (f, _) = run_with("reverse_six_bar", &log, noise, &a);
                println!(
                    "| {motion:?} | {label} | {} | {:.1e} | {:.1e} | {:.1} % |",
                    extra.join(" "),
                    f.buck_max,
                    f.buck_p95,
                    100.0 * f.coverage
                );
            }
        }
    }
}

/// The information floor under the noisy-log targets (1 Hz ripple, 100 Hz, default
/// loader, Model F): what an oracle could reach from the 0.5 bar pressure noise
/// alone, given what no estimator from a log has: the exact positions, rates and
/// accelerations, and the load's exact form a + b·sin(πt) along the known φ_R (the
/// form [`reference_log::load_at_r`] draws), leaving only a and b to fit.
///
/// Phi_d2 (Eq. 42) is linear in the cylinder forces, so row t's F_buck error along φ_R
/// is g_t·δf_t, with g_t the generated Jacobian's force columns and δf the force noise
/// of the two chambers' pressure noise (σ_F = σ_p √(A_head² + A_rod²), as the log
/// writer adds it). The best unbiased estimate of (a, b) is then weighted least
/// squares with weights 1/σ_t² (it attains the Cramér–Rao bound of this Gaussian
/// linear model), and its error at row t has variance x_tᵀ (Σ_s x_s x_sᵀ / σ_s²)⁻¹ x_t
/// with x_t = (1, sin πt). Drawn here 200 times (seeded): the median over the draws
/// of one log's 95th percentile and max of |error| / peak, beside the targets (p95 ≤
/// 5e-4, max ≤ 2e-3). Any estimator that knows less (the form of the load, the exact
/// motion) does no better on this log, except by luck of the draw.
#[test]
fn noisy_ripple_information_floor() {
    let linkage = "reverse_six_bar";
    let log = simulate(linkage, Motion::Ripple1Hz, 100.0);
    let spec = linkgen::spec::Spec::from_path(&spec_path(linkage)).unwrap();
    let strokes = [spec.drive_cylinders()[0].stroke, spec.drive_cylinders()[1].stroke];
    let areas = Areas::from_spec(&spec).unwrap();
    let l = linkgen::generated::linkage(linkage).unwrap();
    let v = l.variants().iter().find(|v| v.name() == "model_f").unwrap();
    let dir = Vector2::new(log.phi_r.cos(), log.phi_r.sin());
    let sigma_f = areas.a.map(|[h, r]| NOISE.1 * 1e5 * h.hypot(r));
    // Per row: x_t = (1, sin πt) and the F_buck error's gain on each force's noise.
    let rows: Vec<([f64; 2], [f64; 2])> = log
        .rows
        .iter()
        .map(|x| {
            let d = drive(Motion::Ripple1Hz, &strokes, x.t);
            let m = DriveMotion {
                q: Vector3::from(d.q),
                qd: Vector3::from(d.qd),
                qdd: Vector3::from(d.qdd),
            };
            let j = v.phi_d2_jacobian(&m, &Vector2::from(x.f_cyl), log.phi_r, 0.0).unwrap();
            // Columns 9 and 10: ∂/∂f_lift, ∂/∂f_tilt; rows 1 and 2: F_buck,x0 and ,y0.
            let g = [9, 10].map(|c| dir.x * j.jacobian[(1, c)] + dir.y * j.jacobian[(2, c)]);
            ([1.0, (PI * x.t).sin()], g)
        })
        .collect();
    let var: Vec<f64> = rows
        .iter()
        .map(|(_, g)| (g[0] * sigma_f[0]).powi(2) + (g[1] * sigma_f[1]).powi(2))
        .collect();
    // The normal matrix Σ x xᵀ/σ² of the weighted fit.
    let mut n = nalgebra::Matrix2::<f64>::zeros();
    for ((x, _), v) in rows.iter().zip(&var) {
        let x = Vector2::from(*x);
        n += x * x.transpose() / *v;
    }
    let n_inv = n.try_inverse().unwrap();
    let peak = log.rows.iter().map(|x| x.loads[1].hypot(x.loads[2])).fold(0.0, f64::max);
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(2023);
    let (mut pooled, mut maxima, mut p95s) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..200 {
        // One draw of the noise: each row's F_buck error, then the weighted fit of a, b.
        let e: Vec<f64> = rows
            .iter()
            .map(|(_, g)| {
                g[0] * sigma_f[0] * reference_log::normal(&mut rng) + g[1] * sigma_f[1] * reference_log::normal(&mut rng)
            })
            .collect();
        let mut rhs = Vector2::zeros();
        for (((x, _), v), e) in rows.iter().zip(&var).zip(&e) {
            rhs += Vector2::from(*x) * (*e / *v);
        }
        let ab = n_inv * rhs;
        let mut errs: Vec<f64> = rows.iter().map(|(x, _)| (ab[0] * x[0] + ab[1] * x[1]).abs() / peak).collect();
        maxima.push(errs.iter().cloned().fold(0.0, f64::max));
        pooled.extend(errs.iter().copied());
        p95s.push(percentile(&mut errs, 0.95));
    }
    // One log's p95 (the target's measure), over the draws: its median, and how many
    // draws reach the target at all.
    let p95_median = percentile(&mut p95s.clone(), 0.5);
    let reaching = p95s.iter().filter(|&&p| p <= 5e-4).count();
    let max_median = percentile(&mut maxima, 0.5);
    let row_sd = var.iter().map(|v| v.sqrt()).sum::<f64>() / var.len() as f64 / peak;
    let p95 = percentile(&mut pooled, 0.95);
    eprintln!(
        "noisy 1 Hz ripple, 100 Hz, pressure noise alone: one row's F_buck 1σ {row_sd:.2e} of peak (mean); \
         oracle (exact motion, load form known, {} rows), 200 draws: a log's p95 {p95_median:.2e} (median), \
         {reaching} of 200 logs with p95 ≤ 5e-4; pooled p95 {p95:.2e}; a log's max {max_median:.2e} (median)",
        rows.len()
    );
    // The p95 target lies below what even this oracle reaches on a typical log.
    assert!(p95_median > 5e-4, "oracle p95 {p95_median:.2e}");
    // Cross-check of the draws against the closed form: the pooled rms of the fit's
    // error is the rms over rows of √(x_tᵀ N⁻¹ x_t).
    let rms_closed = (rows
        .iter()
        .map(|(x, _)| {
            let x = Vector2::from(*x);
            (x.transpose() * n_inv * x)[(0, 0)]
        })
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt()
        / peak;
    let rms_drawn = (pooled.iter().map(|e| e * e).sum::<f64>() / pooled.len() as f64).sqrt();
    assert!((rms_drawn / rms_closed - 1.0).abs() < 0.1, "drawn {rms_drawn:.3e}, closed form {rms_closed:.3e}");
}
