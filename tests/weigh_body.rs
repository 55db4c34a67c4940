//! `linkgen weigh` with the payload as a rigid body (the default method) against
//! logs made by the reference simulator (src/reference/, which never calls
//! generated code). The payload is a rigid body with full inertia: the reference
//! simulates a bucket whose mass, centre of mass and Izz are the composite of the
//! bucket and the payload. Loading cycles drive to the truck while lifting
//! (1–1.5 m/s² peaks, braking near the top), on slopes of a few degrees, with the
//! payload's centre of mass moved up to ±5 cm from the nominal; positions and
//! pressures only, with 0.1 mm and 0.5 bar noise.
//!
//! The fast tests run a few cycles (about 20 s in debug); the full 26-lift table
//! (24 loaded, 2 empty) is `full_table_26_lifts`, `#[ignore]`d: run it with
//! `cargo test --test weigh_body -- --ignored --nocapture`.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Parser;
use linkgen::estimate::{run_weigh, WeighSummary};
use linkgen::reference::{DriveSample, ReferenceModel};
use linkgen::spec::Spec;
use rand::{Rng, SeedableRng};

mod common;
use common::WeighCli;
use common::loading::{smooth_move, with_payload};
use common::{io_argv, spec_path};

fn spec() -> Spec {
    Spec::from_path(&spec_path()).unwrap()
}

const NOISE: [&str; 7] = [
    "--bar",
    "--sigma-length",
    "1e-4",
    "--sigma-pressure",
    "0.5",
    "--sigma-sv",
    "1e-4",
];

fn weigh(input: &Path, output: &Path, extra: &[&str]) -> WeighSummary {
    let flags: Vec<&str> = NOISE.iter().chain(extra).copied().collect();
    let v = io_argv("x", input, output, &flags);
    run_weigh(&WeighCli::parse_from(v).a).unwrap()
}

/// The reference model of the spec with a payload (mass m, centre of mass c in
/// the bucket frame, radius of gyration k) merged into the bucket as one rigid body.
fn loaded_model(base: &Spec, m: f64, c: [f64; 2], k: f64) -> ReferenceModel {
    ReferenceModel::new(&with_payload(base, "bucket", m, c, k)).unwrap()
}

/// A sin² acceleration pulse of peak `a` over [0, T]: displacement, speed, acceleration.
fn pulse(a: f64, dur: f64, t: f64) -> [f64; 3] {
    let tt = t.clamp(0.0, dur);
    let u = tt / dur;
    let s = a / 2.0 * (tt * tt / 2.0 + dur * dur * ((2.0 * PI * u).cos() - 1.0) / (4.0 * PI * PI));
    let v = a / 2.0 * (tt - dur * (2.0 * PI * u).sin() / (2.0 * PI));
    let acc = if t > 0.0 && t < dur {
        a * (PI * u).sin().powi(2)
    } else {
        0.0
    };
    let v_end = a * dur / 2.0;
    if t > dur {
        [s + v_end * (t - dur), v_end, 0.0]
    } else {
        [s, v, acc]
    }
}

/// One loading cycle: still at the dig pose, lift while driving to the truck
/// (accelerate while the boom is low, brake near the top), hold, dump, lower
/// while reversing back to the pile.
#[derive(Debug, Clone)]
struct LoadingCycle {
    payload: f64,
    com_shift: [f64; 2],
    phi0: f64,
    accel: f64,
    brake: f64,
    lift_time: f64,
    /// The centre of mass moves by this much at mid-lift (material sliding).
    slide: Option<[f64; 2]>,
}

const HOLD: f64 = 1.0;
const L0: f64 = 1.30;
const L1: f64 = 1.90;
const L_TILT: f64 = 2.05;
const RAMP: f64 = 0.6;

impl LoadingCycle {
    fn duration(&self) -> f64 {
        4.0 * HOLD + 2.0 * self.lift_time
    }
    /// Vehicle travel during the lift: an acceleration pulse of 1.6 s from 0.2 s,
    /// a braking pulse that ends 0.3 s before the lift does.
    fn travel(&self, tl: f64) -> [f64; 3] {
        if self.accel == 0.0 {
            return [0.0; 3];
        }
        let ta = 1.6;
        let v = self.accel * ta / 2.0;
        let tb = 2.0 * v / self.brake;
        let t_brake = self.lift_time - 0.3 - tb;
        let [s1, v1, a1] = pulse(self.accel, ta, tl - 0.2);
        let [s2, v2, a2] = pulse(self.brake, tb, tl - t_brake);
        [s1 - s2, v1 - v2, a1 - a2]
    }
    fn drive(&self, tau: f64) -> DriveSample {
        let lift_end = HOLD + self.lift_time;
        let lower_start = lift_end + 2.0 * HOLD;
        let (l, s) = if tau < lower_start {
            (
                smooth_move(L1 - L0, self.lift_time, RAMP, tau - HOLD),
                self.travel(tau - HOLD),
            )
        } else {
            let [x, v, a] = smooth_move(L1 - L0, self.lift_time, RAMP, tau - lower_start);
            let total = self.travel(self.lift_time + 1.0)[0];
            let [sx, sv, sa] = self.travel(tau - lower_start);
            ([L1 - L0 - x, -v, -a], [total - sx, -sv, -sa])
        };
        DriveSample {
            q: [s[0], L0 + l[0], L_TILT],
            qd: [s[1], l[1], 0.0],
            qdd: [s[2], l[2], 0.0],
        }
    }
    /// Whether the payload is in the bucket (dumped half-way through the top hold).
    fn loaded(&self, tau: f64) -> bool {
        self.payload > 0.0 && tau < HOLD + self.lift_time + HOLD
    }
    fn lift_window(&self, t0: f64) -> (f64, f64) {
        (t0 + HOLD, t0 + HOLD + self.lift_time)
    }
}

fn normal(rng: &mut impl Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// Appends one cycle's noisy log rows (100 Hz, pressures in bar, a `phi0` column).
fn log_cycle(out: &mut String, base: &Spec, c: &LoadingCycle, t0: f64, rng: &mut impl Rng) {
    let pl = base.payload.as_ref().unwrap();
    let com = [pl.com[0] + c.com_shift[0], pl.com[1] + c.com_shift[1]];
    let empty = ReferenceModel::new(base).unwrap();
    let loaded = (c.payload > 0.0).then(|| loaded_model(base, c.payload, com, pl.gyration));
    let slid = c
        .slide
        .map(|d| loaded_model(base, c.payload, [com[0] + d[0], com[1] + d[1]], pl.gyration));
    let areas = linkgen::estimate::Areas::from_spec(base).unwrap();
    let dt = 0.01;
    let n = (c.duration() / dt).round() as usize;
    let mut guess = None;
    for k in 0..n {
        let tau = k as f64 * dt;
        let d = c.drive(tau);
        let rm = match (&loaded, &slid) {
            (Some(_), Some(s)) if c.loaded(tau) && tau > HOLD + c.lift_time / 2.0 => s,
            (Some(l), _) if c.loaded(tau) => l,
            _ => &empty,
        };
        let s = rm.solve(t0 + tau, &d, &rm.no_load(), c.phi0, guess.as_ref()).unwrap();
        guess = Some(s.config.clone());
        let mut cells = vec![
            t0 + tau,
            d.q[0] + 1e-4 * normal(rng),
            d.q[1] + 1e-4 * normal(rng),
            d.q[2] + 1e-4 * normal(rng),
        ];
        for (i, f) in s.f_cyl.iter().enumerate() {
            // 8 bar on the side that does not carry the load.
            let [ah, ar] = areas.a[i];
            let (ph, pr) = if *f >= 0.0 {
                ((f + 8e5 * ar) / ah, 8e5)
            } else {
                (8e5, (8e5 * ah - f) / ar)
            };
            cells.push(ph / 1e5 + 0.5 * normal(rng));
            cells.push(pr / 1e5 + 0.5 * normal(rng));
        }
        cells.push(c.phi0);
        let line: Vec<String> = cells.iter().map(|x| format!("{x:.9}")).collect();
        writeln!(out, "{}", line.join(",")).unwrap();
    }
}

/// Seeded realistic cycles: 1.5–5 t, ±5 cm, ±4°, 1–1.5 m/s².
fn random_cycles(n: usize, seed: u64) -> Vec<LoadingCycle> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| LoadingCycle {
            payload: rng.gen_range(1500.0..5000.0),
            com_shift: [rng.gen_range(-0.05..0.05), rng.gen_range(-0.05..0.05)],
            phi0: rng.gen_range(-4.0..4.0_f64).to_radians(),
            accel: rng.gen_range(1.0..1.5),
            brake: rng.gen_range(1.0..1.5),
            lift_time: rng.gen_range(4.5..5.5),
            slide: None,
        })
        .collect()
}

/// Writes the log of `cycles` and returns its path and each cycle's lift window.
fn write_log(dir: &Path, cycles: &[LoadingCycle], seed: u64) -> (PathBuf, Vec<(f64, f64)>) {
    let base = spec();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut s = String::from("t,s_v,l_lift,l_tilt,p_lift_head,p_lift_rod,p_tilt_head,p_tilt_rod,phi0\n");
    let mut windows = Vec::new();
    let mut t0 = 0.0;
    for c in cycles {
        log_cycle(&mut s, &base, c, t0, &mut rng);
        windows.push(c.lift_window(t0));
        t0 += c.duration();
    }
    let path = dir.join("log.csv");
    std::fs::write(&path, s).unwrap();
    (path, windows)
}

/// Per loaded cycle: (true payload, estimate, 1σ, flagged); plus phantom cycles.
struct Matched {
    rows: Vec<(f64, f64, f64, bool, f64)>,
    found: usize,
    phantom: usize,
}

fn matched(sum: &WeighSummary, cycles: &[LoadingCycle], windows: &[(f64, f64)]) -> Matched {
    let mut rows = Vec::new();
    let mut used = 0;
    for (c, &(a, b)) in cycles.iter().zip(windows) {
        let hits: Vec<_> = sum
            .cycles
            .iter()
            .filter(|w| w.t_start >= a - 0.5 && w.t_end <= b + 0.5)
            .collect();
        used += hits.len();
        if c.payload > 0.0 && hits.len() == 1 {
            let w = hits[0];
            let fit = w.fit;
            let residual = fit.and_then(|f| f.residual).unwrap_or(f64::NAN);
            rows.push((
                c.payload,
                w.payload_kg,
                w.sd_kg.unwrap(),
                fit.is_some_and(|f| f.flagged),
                residual,
            ));
        }
    }
    let loaded = cycles.iter().filter(|c| c.payload > 0.0).count();
    let empty_hits: usize = cycles
        .iter()
        .zip(windows)
        .filter(|(c, _)| c.payload == 0.0)
        .map(|(_, &(a, b))| {
            sum.cycles
                .iter()
                .filter(|w| w.t_start >= a - 0.5 && w.t_end <= b + 0.5)
                .count()
        })
        .sum();
    Matched {
        found: rows.len().min(loaded),
        phantom: sum.cycles.len() - used + empty_hits,
        rows,
    }
}

/// Bias, RMS and max |error| (% of the true payload); shares within 1 %, 2 %, 2σ.
#[derive(Debug)]
struct Stats {
    bias: f64,
    rms: f64,
    max: f64,
    within1: f64,
    within2: f64,
    within2s: f64,
}

fn stats(rows: &[(f64, f64, f64, bool, f64)]) -> Stats {
    let n = rows.len() as f64;
    let e: Vec<f64> = rows.iter().map(|(m, est, ..)| 100.0 * (est - m) / m).collect();
    let share = |f: &dyn Fn(usize) -> bool| (0..rows.len()).filter(|&i| f(i)).count() as f64 / n;
    Stats {
        bias: e.iter().sum::<f64>() / n,
        rms: (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        max: e.iter().fold(0.0, |a, x| a.max(x.abs())),
        within1: share(&|i| e[i].abs() <= 1.0),
        within2: share(&|i| e[i].abs() <= 2.0),
        within2s: share(&|i| (rows[i].1 - rows[i].0).abs() <= 2.0 * rows[i].2),
    }
}

fn print_table(label: &str, rows: &[(f64, f64, f64, bool, f64)]) {
    eprintln!("{label}: true/kg  est/kg  err/%  1σ/kg  z  residual flagged");
    for (m, est, sd, fl, res) in rows {
        eprintln!(
            "  {m:8.1} {est:8.1} {:+6.2} {sd:6.1} {:+5.2} {res:5.2} {fl}",
            100.0 * (est - m) / m,
            (est - m) / sd
        );
    }
    let s = stats(rows);
    eprintln!(
        "  bias {:+.3} %, RMS {:.3} %, max {:.3} %; within 1 %: {:.0} %, 2 %: {:.0} %, 2σ: {:.0} %",
        s.bias,
        s.rms,
        s.max,
        100.0 * s.within1,
        100.0 * s.within2,
        100.0 * s.within2s
    );
}

/// Both methods on the log of `cycles` (noise seed `seed`): each one's summary and
/// matched cycles, printed as tables.
fn weigh_both(cycles: &[LoadingCycle], seed: u64) -> [(WeighSummary, Matched); 2] {
    let dir = tempfile::tempdir().unwrap();
    let (log, windows) = write_log(dir.path(), cycles, seed);
    [("body", &[][..]), ("weight", &["--method", "weight"][..])].map(|(name, flags)| {
        let sum = weigh(&log, &dir.path().join(format!("{name}.csv")), flags);
        let m = matched(&sum, cycles, &windows);
        print_table(name, &m.rows);
        (sum, m)
    })
}

/// The σ's parts add up: sd² = sd_noise² + sd_com² + bias² per cycle.
fn check_sigma_parts(sum: &WeighSummary) {
    for c in &sum.cycles {
        let f = c.fit.unwrap();
        let (sd, n, com, b) = (c.sd_kg.unwrap(), f.sd_noise_kg.unwrap(), f.sd_com_kg.unwrap(), f.bias_kg.unwrap());
        let bound = f.bias_bound_kg.unwrap();
        eprintln!("cycle {}: 1σ {sd:.2} kg (noise {n:.2}, com {com:.2}, bias {b:.2}); bias bound {bound:.1} kg", c.index);
        assert!(b.is_finite() && b >= 0.0 && bound.is_finite() && bound >= 0.0);
        // The parts of the random term are not orthogonal (the prior and the noise
        // share H⁻¹), so only the bias is checked to join in quadrature: sd ≥ bias and
        // sd² − bias² is the random part, which is at least the noise part.
        assert!(sd >= b && sd * sd - b * b >= n * n * (1.0 - 1e-9), "{sd} {n} {b}");
    }
}

/// A few realistic cycles and an empty lift: the body method finds each loaded
/// lift once, skips the empty one, weighs within 2 % with a truthful σ and
/// flags nothing.
#[test]
fn body_method_weighs_accelerating_cycles() {
    let mut cycles = random_cycles(4, 15);
    cycles.insert(
        2,
        LoadingCycle {
            payload: 0.0,
            ..cycles[0].clone()
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let (log, windows) = write_log(dir.path(), &cycles, 7);
    let body = weigh(&log, &dir.path().join("body.csv"), &[]);
    let mb = matched(&body, &cycles, &windows);
    print_table("body", &mb.rows);
    eprintln!("{body}");
    assert_eq!((mb.found, mb.phantom), (4, 0), "cycles found, phantom:\n{body}");
    assert_eq!(body.empty_lifts, 1, "{body}");
    for &(m, est, sd, flagged, _) in &mb.rows {
        assert!((est - m).abs() <= 0.02 * m, "{est:.1} kg for {m:.1} kg");
        assert!((est - m).abs() <= 3.0 * sd, "{est:.1} ± {sd:.1} kg for {m:.1} kg");
        assert!(!flagged, "a clean cycle was flagged:\n{body}");
    }
    // The CSV carries the fit's residual and flag.
    let text = std::fs::read_to_string(dir.path().join("body.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.contains("residual") && header.contains("flag") && header.contains("sd_com_kg"));
    // The differentiator's bias is in the σ; its worst-case bound is written beside it.
    check_sigma_parts(&body);
    assert!(header.contains("bias_kg") && header.contains("bias_bound_kg"));
}

/// Nothing accelerates (no travel, a slow lift with long ramps, level ground):
/// the weight method's assumption holds, and both methods agree with each other
/// and with the truth.
#[test]
fn weight_only_case_both_methods_agree() {
    let cycles: Vec<LoadingCycle> = [2000.0, 4500.0]
        .iter()
        .map(|&m| LoadingCycle {
            payload: m,
            com_shift: [0.0, 0.0],
            phi0: 0.0,
            accel: 0.0,
            brake: 1.0,
            lift_time: 12.0,
            slide: None,
        })
        .collect();
    let [(_, mb), (_, mw)] = weigh_both(&cycles, 8);
    assert_eq!((mb.found, mb.phantom, mw.found, mw.phantom), (2, 0, 2, 0));
    for (b, w) in mb.rows.iter().zip(&mw.rows) {
        let m = b.0;
        let joint = (b.2 * b.2 + w.2 * w.2).sqrt();
        assert!(
            (b.1 - w.1).abs() <= 3.0 * joint,
            "body {:.1} vs weight {:.1} (σ {joint:.1})",
            b.1,
            w.1
        );
        assert!((b.1 - m).abs() <= 0.005 * m && (w.1 - m).abs() <= 0.005 * m);
    }
}

/// The payload slides 15 cm forward at mid-lift: the fit's residual says so.
#[test]
fn a_sliding_payload_is_flagged() {
    let mut cycles = random_cycles(2, 16);
    cycles[1].slide = Some([0.15, -0.05]);
    let dir = tempfile::tempdir().unwrap();
    let (log, windows) = write_log(dir.path(), &cycles, 9);
    let body = weigh(&log, &dir.path().join("body.csv"), &[]);
    let mb = matched(&body, &cycles, &windows);
    eprintln!("{body}");
    assert_eq!(mb.found, 2);
    assert!(!mb.rows[0].3, "the clean cycle is flagged:\n{body}");
    assert!(mb.rows[1].3, "the sliding payload is not flagged:\n{body}");
}

/// The weighing table of README and docs/estimate.md: 24 loaded cycles and 2 empty lifts, seeded (not chosen).
#[test]
#[ignore]
fn full_table_26_lifts() {
    let mut cycles = random_cycles(24, 2023);
    cycles.insert(
        8,
        LoadingCycle {
            payload: 0.0,
            ..cycles[0].clone()
        },
    );
    cycles.insert(
        17,
        LoadingCycle {
            payload: 0.0,
            ..cycles[1].clone()
        },
    );
    let [(body, mb), (weight, mw)] = weigh_both(&cycles, 2024);
    eprintln!(
        "body: found {}/24, phantom {}, empty {}",
        mb.found, mb.phantom, body.empty_lifts
    );
    eprintln!(
        "weight: found {}/24, phantom {}, empty {}",
        mw.found, mw.phantom, weight.empty_lifts
    );
    check_sigma_parts(&body);
    let part = |f: &dyn Fn(&linkgen::estimate::BodyFit) -> Option<f64>| -> Vec<f64> {
        body.cycles.iter().filter_map(|c| c.fit.as_ref().and_then(f)).collect()
    };
    let range = |v: &[f64]| {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(0.0, f64::max);
        format!("{lo:.1}–{hi:.1} kg")
    };
    let mut sds: Vec<f64> = mb.rows.iter().map(|r| r.2).collect();
    sds.sort_by(f64::total_cmp);
    let z: Vec<f64> = mb.rows.iter().map(|(m, est, sd, ..)| (est - m) / sd).collect();
    let z_mean = z.iter().sum::<f64>() / z.len() as f64;
    let z_sd = (z.iter().map(|x| (x - z_mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
    let covered_by_bound = mb
        .rows
        .iter()
        .zip(&part(&|f| f.bias_bound_kg))
        .filter(|((m, est, sd, ..), b)| (est - m).abs() <= 2.0 * sd + *b)
        .count();
    eprintln!(
        "body: 1σ {} (median {:.1} kg), bias in σ {}, noise part {}; z mean {z_mean:+.2}, sd {z_sd:.2}; \
         worst-case bias bound {}; within 2σ + bound: {covered_by_bound}/{}",
        range(&sds),
        sds[sds.len() / 2],
        range(&part(&|f| f.bias_kg)),
        range(&part(&|f| f.sd_noise_kg)),
        range(&part(&|f| f.bias_bound_kg)),
        mb.rows.len()
    );
    let s = stats(&mb.rows);
    assert_eq!((mb.found, mb.phantom), (24, 0));
    assert!(s.bias.abs() <= 0.3, "{s:?}");
    assert!(s.within1 >= 0.95 && s.within2 == 1.0 && s.within2s >= 0.9, "{s:?}");
}
