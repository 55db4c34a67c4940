//! `linkgen estimate` / `weigh` and the streaming estimator, against logs made
//! by the independent reference simulator (src/reference).
//!
//! Runtime: about 15 s in debug (10 s of it `weigh_coverage_200_cycles`: 200 noisy
//! cycles, ~120k rows through the Jacobian; 1.3 s in release). Nothing is ignored.
//! `cargo test --test estimate -- --nocapture` prints the measured numbers.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Parser;
use linkgen::estimate::savgol::{error_bound_factor, UniformTable};
use linkgen::estimate::{
    run_estimate, run_weigh, EstimateArgs, EstimateError, NoiseSd, Sample, Status, StreamingConfig, StreamingEstimator,
    Strokes, WeighArgs,
};
use linkgen::reference::{DriveSample, ReferenceModel};
use linkgen::runtime::{DriveMotion, Variant};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};

mod common;
use common::{EstCli, WeighCli};
use common::loading::CycleShape;
use common::{edited_spec_copy, io_argv, read_csv_cells, spec_path};

#[path = "common/alloc_count.rs"]
mod alloc_count;
use alloc_count::allocations;

// ------------------------------------------------------------------ helpers

fn spec() -> linkgen::spec::Spec {
    linkgen::spec::Spec::from_path(&spec_path()).unwrap()
}

fn model_f() -> &'static dyn Variant {
    let l = linkgen::generated::linkage("reverse_six_bar").unwrap();
    l.variants().iter().copied().find(|v| v.name() == "model_f").unwrap()
}

fn est_args(input: &Path, output: &Path, extra: &[&str]) -> EstimateArgs {
    let v = io_argv("x", input, output, extra);
    EstCli::parse_from(v).a
}

fn weigh_args(input: &Path, output: &Path, extra: &[&str]) -> WeighArgs {
    let v = io_argv("x", input, output, extra);
    WeighCli::parse_from(v).a
}

/// The smooth motion of tests/dynamics_reference.rs: sinusoids inside the strokes.
const W: [f64; 3] = [0.7, 1.1, 1.7];
const C: [f64; 3] = [0.3, 1.6, 2.0];
const A: [f64; 3] = [0.4, 0.3, 0.18];

fn motion(t: f64) -> DriveSample {
    let mut d = DriveSample::default();
    for i in 0..3 {
        d.q[i] = C[i] + A[i] * (W[i] * t).sin();
        d.qd[i] = A[i] * W[i] * (W[i] * t).cos();
        d.qdd[i] = -A[i] * W[i] * W[i] * (W[i] * t).sin();
    }
    d
}

/// Truth at one instant: the reference's cylinder and vehicle forces for the
/// motion and a load F at R, and the loads (F_vehicle, F_buck, 3M_buck about O3).
struct Truth {
    t: f64,
    d: DriveSample,
    f_cyl: [f64; 2],
    loads: [f64; 4],
}

impl Truth {
    /// The sensor sample a perfect machine would log at this instant.
    fn sample(&self) -> Sample {
        Sample {
            t: self.t,
            s_v: self.d.q[0],
            l_lift: self.d.q[1],
            l_tilt: self.d.q[2],
            f_lift: self.f_cyl[0],
            f_tilt: self.f_cyl[1],
            phi0: 0.0,
            phi_r: PHI_R,
        }
    }
}

fn simulate(
    rm: &ReferenceModel,
    ts: &[f64],
    drive: impl Fn(f64) -> DriveSample,
    load: impl Fn(f64) -> Vector2<f64>,
    phi0: f64,
) -> Vec<Truth> {
    let mut guess = None;
    ts.iter()
        .map(|&t| {
            let d = drive(t);
            let force = load(t);
            let s = rm
                .solve(t, &d, &rm.load_at("R", force).unwrap(), phi0, guess.as_ref())
                .unwrap();
            let r = rm.point_position(&s.config, "R").unwrap();
            let o3 = rm.point_position(&s.config, "O3").unwrap();
            let arm = r - o3;
            let m3 = arm.x * force.y - arm.y * force.x;
            guess = Some(s.config.clone());
            Truth {
                t,
                d,
                f_cyl: s.f_cyl,
                loads: [s.f_vehicle, force.x, force.y, m3],
            }
        })
        .collect()
}

/// A log of exact positions and cylinder forces only (`t,s_v,l_lift,l_tilt,f_lift,f_tilt`):
/// the derivatives are left to the command's filter.
fn write_positions_log(path: &Path, truth: &[Truth]) {
    let mut s = String::from("t,s_v,l_lift,l_tilt,f_lift,f_tilt\n");
    for x in truth {
        writeln!(
            s,
            "{},{},{},{},{},{}",
            x.t, x.d.q[0], x.d.q[1], x.d.q[2], x.f_cyl[0], x.f_cyl[1]
        )
        .unwrap();
    }
    std::fs::write(path, s).unwrap();
}

fn fmt(x: f64) -> String {
    format!("{x:e}")
}

fn no_temp_files(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
}

const PHI_R: f64 = 4.0 * PI / 3.0;

// ------------------------------------------------------------------ exact derivatives

#[test]
fn exact_derivatives_give_model_f_loads() {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let phi0 = 0.08;
    let ts: Vec<f64> = (0..400).map(|k| k as f64 * 0.025).collect();
    let load = |t: f64| 50e3 * (PI * t).sin() * Vector2::new(PHI_R.cos(), PHI_R.sin());
    let truth = simulate(&rm, &ts, motion, load, phi0);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("log.csv");
    let mut s = String::from(
        "t,s_v,l_lift,l_tilt,s_v_dot,s_v_ddot,l_lift_dot,l_lift_ddot,l_tilt_dot,l_tilt_ddot,f_lift,f_tilt,phi0\n",
    );
    for x in &truth {
        let d = &x.d;
        let cells = [
            x.t, d.q[0], d.q[1], d.q[2], d.qd[0], d.qdd[0], d.qd[1], d.qdd[1], d.qd[2], d.qdd[2], x.f_cyl[0],
            x.f_cyl[1], phi0,
        ];
        writeln!(s, "{}", cells.map(fmt).join(",")).unwrap();
    }
    std::fs::write(&input, s).unwrap();
    let output = dir.path().join("out/loads.csv");
    let sum = run_estimate(&est_args(&input, &output, &["--phi-r", "4pi/3"])).unwrap();
    eprintln!("{sum}");
    let (h, rows) = read_csv_cells(&output);
    assert_eq!(
        h,
        ["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status", "cond"]
    );
    assert_eq!(rows.len(), truth.len());
    let peak = truth.iter().flat_map(|x| x.loads).fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst = [0.0f64; 4];
    for (r, x) in rows.iter().zip(&truth) {
        assert_eq!(r[5], "ok");
        for i in 0..4 {
            let v: f64 = r[1 + i].parse().unwrap();
            worst[i] = worst[i].max((v - x.loads[i]).abs());
        }
    }
    eprintln!(
        "exact derivatives: worst |error| (F_vehicle, F_buck,x0, F_buck,y0, 3M_buck) = {:?}, peak {peak:.1}",
        worst.map(|w| format!("{w:.3e}"))
    );
    for w in worst {
        assert!(w <= 1e-6 * peak, "error {w} exceeds 1e-6 x peak {peak}");
    }
    assert!(no_temp_files(&dir.path().join("out")));
}

// ------------------------------------------------------------------ positions only

/// Positions only at 100 Hz, derivatives by the fixed window 21, order 3 (`--window 21 --order 3`).
/// The bound is derived, not tuned: a cubic fit reproduces cubics, so the error
/// of derivative d of channel c is at most max|y_c''''| Σ_j |c_d[j]| |τ_j|⁴ / 4!
/// (savgol::error_bound_factor), with max|y''''| = a_c ω_c⁴ for the sinusoids;
/// to first order the load error is then at most Σ_{c,d} |∂F/∂q_c^(d)| times that.
/// Forces are exact samples, so that is the only error source. The 5 % margin is
/// for the neglected second-order terms (derivative errors are ~1e-3 relative).
#[test]
fn sampled_positions_at_100_hz() {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let (dt, n) = (0.01, 1001);
    let ts: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let load = |t: f64| 50e3 * (PI * t).sin() * Vector2::new(PHI_R.cos(), PHI_R.sin());
    let truth = simulate(&rm, &ts, motion, load, 0.0);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("log.csv");
    write_positions_log(&input, &truth);
    let output = dir.path().join("loads.csv");
    run_estimate(&est_args(&input, &output, &["--window", "21", "--order", "3"])).unwrap();
    let (_, rows) = read_csv_cells(&output);
    let (win, order) = (21usize, 3usize);
    let h = win / 2;
    let table = UniformTable::new(win, order).unwrap();
    let m4: [f64; 3] = std::array::from_fn(|c| A[c] * W[c].powi(4));
    let v = model_f();
    let peak = truth.iter().map(|x| x.loads[1].hypot(x.loads[2])).fold(0.0, f64::max);
    let (mut worst_all, mut worst_mid, mut worst_ratio, mut bound_mid) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, (r, x)) in rows.iter().zip(&truth).enumerate() {
        assert_eq!(r[5], "ok", "row {k}");
        let est = [r[2].parse::<f64>().unwrap(), r[3].parse::<f64>().unwrap()];
        let err = (est[0] - x.loads[1]).hypot(est[1] - x.loads[2]);
        // The filter the command used for row k: central, one-sided in the first/last h rows.
        let start = k.saturating_sub(h).min(n - win);
        let i = k - start;
        let tau: Vec<f64> = (0..win).map(|j| (j as f64 - i as f64) * dt).collect();
        let (u0, u1, u2) = table.rows(i);
        let scaled = [
            u0.to_vec(),
            u1.iter().map(|c| c / dt).collect(),
            u2.iter().map(|c| c / (dt * dt)).collect::<Vec<_>>(),
        ];
        let m = DriveMotion {
            q: Vector3::from(x.d.q),
            qd: Vector3::from(x.d.qd),
            qdd: Vector3::from(x.d.qdd),
        };
        let j = v
            .phi_d2_jacobian(&m, &Vector2::new(x.f_cyl[0], x.f_cyl[1]), PHI_R, 0.0)
            .unwrap()
            .jacobian;
        let mut bound = [0.0f64; 2];
        for c in 0..3 {
            for d in 0..3 {
                let e = m4[c] * error_bound_factor(&tau, &scaled[d], order);
                for (b, row) in bound.iter_mut().zip([1, 2]) {
                    *b += j[(row, 3 * d + c)].abs() * e;
                }
            }
        }
        let bound = bound[0].hypot(bound[1]);
        worst_ratio = worst_ratio.max(err / bound);
        worst_all = worst_all.max(err);
        if k >= h && k + h < n {
            worst_mid = worst_mid.max(err);
            bound_mid = bound_mid.max(bound);
        }
        assert!(
            err <= 1.05 * bound + 1e-9 * peak,
            "row {k}: |F_buck error| {err} N above the derived bound {bound} N"
        );
    }
    eprintln!(
        "100 Hz, SG window {win} order {order}: |F_buck error| / peak = {:.2e} (central rows), {:.2e} (all rows, incl. one-sided ends); \
         worst error / derived bound = {worst_ratio:.3} (largest central bound {:.2e} of peak); peak |F_buck| {peak:.0} N",
        worst_mid / peak,
        worst_all / peak,
        bound_mid / peak
    );
}

// ------------------------------------------------------------------ weigh

/// The drive of one cycle from `t0`: the bucket at the dig pose's height, curled back
/// (l_tilt fixed), the lift cylinder as `shape`, s_v creeping sinusoidally.
fn cycle_drive(shape: &CycleShape, t0: f64) -> impl Fn(f64) -> DriveSample + '_ {
    move |t: f64| {
        let tau = t - t0;
        let [l, ld, ldd] = shape.lift(tau);
        let w = 0.3;
        DriveSample {
            q: [0.5 * (w * t).sin(), l, 2.05],
            qd: [0.5 * w * (w * t).cos(), ld, 0.0],
            qdd: [-0.5 * w * w * (w * t).sin(), ldd, 0.0],
        }
    }
}

/// Noisy log rows (pressures in bar) for one cycle with `payload` kg, from the
/// zero-load and unit-load reference runs (cylinder forces are linear in the load
/// at a fixed motion).
#[allow(clippy::too_many_arguments)]
fn noisy_cycle_rows(
    out: &mut String,
    zero: &[Truth],
    unit: &[Truth],
    payload: f64,
    shape: &CycleShape,
    t_offset: f64,
    areas: &linkgen::estimate::Areas,
    rng: &mut impl Rng,
    sigma_l: f64,
    sigma_bar: f64,
) {
    let g = 9.81;
    let normal = |rng: &mut dyn rand::RngCore| -> f64 {
        // Box–Muller.
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    };
    for (z, u) in zero.iter().zip(unit) {
        let tau = z.t - zero[0].t;
        let w = if shape.loaded(tau) { payload * g } else { 0.0 };
        let f = [
            z.f_cyl[0] + w * (u.f_cyl[0] - z.f_cyl[0]),
            z.f_cyl[1] + w * (u.f_cyl[1] - z.f_cyl[1]),
        ];
        let mut cells = vec![
            t_offset + z.t,
            z.d.q[0],
            z.d.q[1] + sigma_l * normal(rng),
            z.d.q[2] + sigma_l * normal(rng),
        ];
        for (k, fk) in f.iter().enumerate() {
            // A rod-side back pressure of 8 bar; the head side carries the rest.
            let p_rod = 8e5;
            let p_head = (fk + p_rod * areas.a[k][1]) / areas.a[k][0];
            cells.push(p_head / 1e5 + sigma_bar * normal(rng));
            cells.push(p_rod / 1e5 + sigma_bar * normal(rng));
        }
        let line: Vec<String> = cells.iter().map(|x| format!("{x:.9}")).collect();
        writeln!(out, "{}", line.join(",")).unwrap();
    }
}

struct CycleRuns {
    shape: CycleShape,
    zero: Vec<Truth>,
    unit: Vec<Truth>,
}

fn cycle_runs(rm: &ReferenceModel, rate: f64, dt: f64) -> CycleRuns {
    let shape = CycleShape {
        t_hold: 0.6,
        t_ramp: 0.4,
        t_lift: 3.0,
        l0: 1.30,
        rate,
    };
    let n = (shape.duration() / dt).round() as usize;
    let ts: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let (zero, unit) = {
        let drive = cycle_drive(&shape, 0.0);
        let zero = simulate(rm, &ts, &drive, |_| Vector2::zeros(), 0.0);
        // A unit weight (1 N down) at R.
        let unit = simulate(rm, &ts, &drive, |_| Vector2::new(0.0, -1.0), 0.0);
        (zero, unit)
    };
    CycleRuns { shape, zero, unit }
}

fn weigh_run(cycles: usize, seed: u64, runs: &[CycleRuns]) -> (Vec<f64>, linkgen::estimate::WeighSummary) {
    weigh_run_with(cycles, seed, runs, &[])
}

/// [`weigh_run`] with more `weigh` flags.
fn weigh_run_with(
    cycles: usize,
    seed: u64,
    runs: &[CycleRuns],
    more: &[&str],
) -> (Vec<f64>, linkgen::estimate::WeighSummary) {
    let sp = spec();
    let areas = linkgen::estimate::Areas::from_spec(&sp).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("log.csv");
    let mut s = String::from("t,s_v,l_lift,l_tilt,p_lift_head,p_lift_rod,p_tilt_head,p_tilt_rod\n");
    let mut truths = Vec::new();
    let mut t0 = 0.0;
    for c in 0..cycles {
        let r = &runs[c % runs.len()];
        let payload = rng.gen_range(1000.0..6000.0);
        truths.push(payload);
        noisy_cycle_rows(
            &mut s, &r.zero, &r.unit, payload, &r.shape, t0, &areas, &mut rng, 1e-4, 0.5,
        );
        t0 += r.shape.duration();
    }
    std::fs::write(&input, s).unwrap();
    let output = dir.path().join("cycles.csv");
    let sum = run_weigh(&weigh_args(
        &input,
        &output,
        // These logs load the bucket with a weight at R (no inertia): the weight method's own model.
        &[
            &[
                "--bar",
                "--sigma-length",
                "1e-4",
                "--sigma-pressure",
                "0.5",
                "--method",
                "weight",
            ],
            more,
        ]
        .concat(),
    ))
    .unwrap();
    let (h, rows) = read_csv_cells(&output);
    assert_eq!(h[7], "payload_kg");
    assert_eq!(rows.len(), sum.cycles.len());
    (truths, sum)
}

fn coverage(truths: &[f64], sum: &linkgen::estimate::WeighSummary) -> (usize, f64, f64) {
    assert_eq!(
        sum.cycles.len(),
        truths.len(),
        "one weighed cycle per simulated lift:\n{sum}"
    );
    let z: Vec<f64> = sum
        .cycles
        .iter()
        .zip(truths)
        .map(|(c, m)| (c.payload_kg - m) / c.sd_kg.unwrap())
        .collect();
    let inside = z.iter().filter(|z| z.abs() <= 2.0).count();
    let mean = z.iter().sum::<f64>() / z.len() as f64;
    let sd = (z.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / (z.len() as f64 - 1.0)).sqrt();
    (inside, mean, sd)
}

/// The weighing target: with 0.1 mm on the lengths and 0.5 bar on the pressures, the payload
/// lies within its reported 2σ in ≥ 95 % of 200 cycles. The seed is fixed (2023)
/// and was not chosen: for an exactly calibrated σ, 2σ covers 95.45 % and the
/// chance of ≥ 190/200 is about 2/3, so the z-score spread (≈ 1 when calibrated)
/// is printed and checked too.
#[test]
fn weigh_coverage_200_cycles() {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let runs = vec![
        cycle_runs(&rm, 0.06, 0.01),
        cycle_runs(&rm, 0.08, 0.01),
        cycle_runs(&rm, 0.1, 0.01),
    ];
    let (truths, sum) = weigh_run(200, 2023, &runs);
    eprintln!("{}", sum.to_string().lines().take(4).collect::<Vec<_>>().join("\n"));
    let (inside, mean, sd) = coverage(&truths, &sum);
    let worst = sum
        .cycles
        .iter()
        .zip(&truths)
        .map(|(c, m)| (c.payload_kg - m).abs())
        .fold(0.0, f64::max);
    eprintln!("worst |payload error| {worst:.2} kg");
    let sds: Vec<f64> = sum.cycles.iter().map(|c| c.sd_kg.unwrap()).collect();
    eprintln!(
        "200 cycles: {inside}/200 within 2σ ({:.1} %); z mean {mean:.3}, z sd {sd:.3}; reported σ {:.1}..{:.1} kg",
        inside as f64 / 2.0,
        sds.iter().cloned().fold(f64::INFINITY, f64::min),
        sds.iter().cloned().fold(0.0, f64::max)
    );
    assert!((0.8..1.25).contains(&sd), "z spread {sd}: σ is not calibrated");
    assert!(inside >= 190, "{inside}/200 within 2σ");
}

/// One constant φ0 (no `phi0` column) has one error, which moves every cycle the
/// same way. Each cycle's shared part must match a central difference of its payload
/// in φ0 (an independent check of the generated gradient), and the total must add
/// the shared parts linearly, above the plain quadrature sum.
#[test]
fn a_constant_phi0_error_is_shared_by_the_cycles_and_added_linearly() {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let runs = vec![cycle_runs(&rm, 0.08, 0.01)];
    let (sigma, h) = (0.01, 1e-4);
    let at = |phi0: f64| {
        let p = format!("{phi0}");
        weigh_run_with(3, 11, &runs, &["--phi0", &p, "--sigma-phi0", "0.01"]).1
    };
    let (lo, mid, hi) = (at(-h), at(0.0), at(h));
    assert_eq!(mid.cycles.len(), 3, "{mid}");
    let mut fd_sum = 0.0;
    for ((a, c), b) in lo.cycles.iter().zip(&mid.cycles).zip(&hi.cycles) {
        let fd = (b.payload_kg - a.payload_kg) / (2.0 * h) * sigma;
        let shared = c.sd_shared_kg.unwrap();
        eprintln!("cycle {}: shared {shared:.4} kg, central difference {fd:.4} kg, σ {:.3} kg", c.index, c.sd_kg.unwrap());
        assert!(fd.abs() > 1e-3, "φ0 must move the payload ({fd} kg)");
        assert!((shared - fd).abs() <= 0.02 * fd.abs(), "shared {shared} vs central difference {fd}");
        assert!(shared.abs() <= c.sd_kg.unwrap() * (1.0 + 1e-12), "the shared part is part of the cycle's σ");
        fd_sum += fd;
    }
    let quadrature = mid.cycles.iter().map(|c| c.sd_kg.unwrap().powi(2)).sum::<f64>().sqrt();
    let total = mid.total_sd_kg().unwrap();
    let own: f64 = mid.cycles.iter().map(|c| c.sd_kg.unwrap().powi(2) - c.sd_shared_kg.unwrap().powi(2)).sum();
    eprintln!("total σ {total:.3} kg; quadrature {quadrature:.3} kg; shared sum by differences {fd_sum:.3} kg");
    assert!((total - (own + fd_sum * fd_sum).sqrt()).abs() <= 0.02 * total, "{total} vs {own} + {fd_sum}²");
    assert!(total > quadrature, "same-signed shared errors add up linearly: {total} ≤ {quadrature}");
    assert!(mid.to_string().contains("constant φ0's error added linearly"), "{mid}");
}

// ------------------------------------------------------------------ uncertainty

/// The propagated 1σ agrees with the spread of the estimate over noise
/// realisations (Monte Carlo), for filtered derivatives. A fixed window
/// (`--window 21 --order 3`): the propagation is linear in the samples only for a
/// fixed filter; the data-chosen window's σ is checked by coverage instead
/// (tests/estimate_hard.rs).
#[test]
fn propagated_sigma_matches_monte_carlo() {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let dt = 0.01;
    let ts: Vec<f64> = (0..61).map(|k| 2.0 + k as f64 * dt).collect();
    let load = |_t: f64| Vector2::new(0.0, -30e3);
    let truth = simulate(&rm, &ts, motion, load, 0.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (sl, sf) = (1e-4, 2000.0);
    let dir = tempfile::tempdir().unwrap();
    let k_mid = 30;
    let runs = 150;
    let mut vals = Vec::new();
    let mut sd_rep = [0.0; 4];
    for run in 0..runs {
        let mut s = String::from("t,s_v,l_lift,l_tilt,f_lift,f_tilt\n");
        for x in &truth {
            let n = |rng: &mut rand::rngs::StdRng| -> f64 {
                let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
                (-2.0 * u1.ln()).sqrt() * (2.0 * PI * rng.gen::<f64>()).cos()
            };
            let cells = [
                x.t,
                x.d.q[0],
                x.d.q[1] + sl * n(&mut rng),
                x.d.q[2] + sl * n(&mut rng),
                x.f_cyl[0] + sf * n(&mut rng),
                x.f_cyl[1] + sf * n(&mut rng),
            ];
            writeln!(s, "{}", cells.map(fmt).join(",")).unwrap();
        }
        let input = dir.path().join("mc.csv");
        std::fs::write(&input, s).unwrap();
        let output = dir.path().join("mc_out.csv");
        let flags = "--phi-r 3pi/2 --sigma-length 1e-4 --sigma-force 2000 --window 21 --order 3";
        let flags: Vec<&str> = flags.split_whitespace().collect();
        run_estimate(&est_args(&input, &output, &flags)).unwrap();
        let (h, rows) = read_csv_cells(&output);
        assert_eq!(
            &h[6..],
            ["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3", "cond"]
        );
        let r = &rows[k_mid];
        vals.push([1, 2, 3, 4].map(|i| r[i].parse::<f64>().unwrap()));
        if run == 0 {
            sd_rep = [6, 7, 8, 9].map(|i| r[i].parse::<f64>().unwrap());
        }
    }
    for i in [0usize, 2, 3] {
        let mean = vals.iter().map(|v| v[i]).sum::<f64>() / runs as f64;
        let sd = (vals.iter().map(|v| (v[i] - mean).powi(2)).sum::<f64>() / (runs as f64 - 1.0)).sqrt();
        eprintln!("output {i}: Monte Carlo sd {sd:.1}, propagated {:.1}", sd_rep[i]);
        // 150 runs: the sample sd is within ±20 % of the true one with > 99 % probability.
        assert!(
            (sd / sd_rep[i] - 1.0).abs() < 0.2,
            "output {i}: MC {sd} vs propagated {}",
            sd_rep[i]
        );
    }
}

#[test]
fn travel_position_does_not_enter_any_estimate() {
    // Why the integrated s_v's random walk is not propagated (docs/estimate.md).
    for l in linkgen::generated::LINKAGES {
        for v in l.variants() {
            let m = DriveMotion {
                q: Vector3::new(0.3, 1.6, 2.0),
                qd: Vector3::new(0.4, 0.05, -0.03),
                qdd: Vector3::new(0.3, 0.02, 0.01),
            };
            let Ok(j) = v.phi_d2_jacobian(&m, &Vector2::new(2e5, 4e4), PHI_R, 0.05) else {
                continue;
            };
            for r in 0..4 {
                assert_eq!(j.jacobian[(r, 0)], 0.0, "{}/{}: d(out {r})/d s_v", l.name(), v.name());
            }
        }
    }
}

// ------------------------------------------------------------------ streaming

fn streaming_log() -> (Vec<Truth>, f64) {
    let rm = ReferenceModel::new(&spec()).unwrap();
    let dt = 0.01;
    let ts: Vec<f64> = (0..200).map(|k| 1.0 + k as f64 * dt).collect();
    let load = |t: f64| 40e3 * (PI * t).sin() * Vector2::new(PHI_R.cos(), PHI_R.sin());
    (simulate(&rm, &ts, motion, load, 0.0), dt)
}

/// Every sample of `truth` through `est`, asserting that no push allocates.
fn push_all<const N: usize>(
    est: &mut StreamingEstimator<N>,
    truth: &[Truth],
) -> Vec<Option<linkgen::estimate::Output>> {
    let samples: Vec<Sample> = truth.iter().map(Truth::sample).collect();
    let mut outs = Vec::with_capacity(samples.len());
    let before = allocations();
    for s in &samples {
        outs.push(est.push(s));
    }
    assert_eq!(allocations(), before, "push allocated");
    outs
}

#[test]
fn streaming_central_matches_offline_and_does_not_allocate() {
    let (truth, _) = streaming_log();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("s.csv");
    write_positions_log(&input, &truth);
    let output = dir.path().join("o.csv");
    // The load passes through zero at the log's start, where the σ share limit
    // (against the load scale so far) flags rows; here only κ sets the status.
    let flags = "--max-sd-share none --phi-r 4pi/3 --sigma-length 1e-4 --sigma-force 100 --sigma-sv 0 \
                 --window 21 --order 3";
    run_estimate(&est_args(
        &input,
        &output,
        &flags.split_whitespace().collect::<Vec<_>>(),
    ))
    .unwrap();
    let (_, rows) = read_csv_cells(&output);

    let strokes = Strokes::from_spec(&spec()).unwrap();
    let noise = NoiseSd {
        channel: [0.0, 1e-4, 1e-4],
        force: [100.0; 2],
        phi0: 0.0,
        phi0_constant: true,
    };
    let mut est = StreamingEstimator::<21>::new(
        model_f(),
        strokes,
        StreamingConfig {
            order: 3,
            delay: 10,
            noise: Some(noise),
        },
    )
    .unwrap();
    est.set_conditioning(linkgen::estimate::Conditioning {
        max_sd_share: None,
        ..Default::default()
    });
    let outs = push_all(&mut est, &truth);
    assert!(outs[..20].iter().all(|o| o.is_none()), "warmup");
    for (k, o) in outs.iter().enumerate().skip(20) {
        let o = o.unwrap();
        let row = &rows[k - 10];
        assert_eq!(o.t, truth[k - 10].t, "delay of 10 samples");
        assert_eq!(o.status, Status::Ok);
        let e = o.estimate.unwrap();
        let got = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
        let sd = o.sd.unwrap();
        for i in 0..4 {
            let off: f64 = row[1 + i].parse().unwrap();
            let off_sd: f64 = row[6 + i].parse().unwrap();
            assert!(
                (got[i] - off).abs() <= 1e-9 * off.abs().max(1.0),
                "k {k} out {i}: {} vs {off}",
                got[i]
            );
            assert!((sd[i] - off_sd).abs() <= 1e-9 * off_sd.max(1.0));
        }
    }
}

#[test]
fn streaming_end_point_has_no_delay_and_is_close() {
    let (truth, _) = streaming_log();
    let strokes = Strokes::from_spec(&spec()).unwrap();
    let mut est = StreamingEstimator::<15>::new(
        model_f(),
        strokes,
        StreamingConfig {
            order: 2,
            delay: 0,
            noise: None,
        },
    )
    .unwrap();
    let mut worst: f64 = 0.0;
    for x in &truth {
        if let Some(o) = est.push(&x.sample()) {
            assert_eq!(o.t, x.t);
            let e = o.estimate.unwrap();
            worst = worst.max((e.f_buck_x0 - x.loads[1]).hypot(e.f_buck_y0 - x.loads[2]));
        }
    }
    eprintln!("end-point fit (N = 15, order 2, no delay): worst |F_buck error| {worst:.1} N of ~40 kN");
    assert!(worst < 0.05 * 40e3);
    // A repeated time is refused without disturbing the window.
    let s = Sample {
        t: truth.last().unwrap().t,
        ..Sample::default()
    };
    assert_eq!(est.push(&s).unwrap().status, Status::BadInput("t"));
}

// ------------------------------------------------------------------ bad input, nothing lost

fn small_log(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("in.csv");
    std::fs::write(&p, body).unwrap();
    p
}

/// Runs `estimate` on a log of `body`, which must be refused: the error, after checking
/// that the refusal left neither an output nor a temporary file.
fn refused(dir: &Path, body: &str, extra: &[&str]) -> EstimateError {
    let input = small_log(dir, body);
    let out = dir.join("o.csv");
    let err = run_estimate(&est_args(&input, &out, extra)).unwrap_err();
    eprintln!("{err}");
    assert!(!out.exists(), "no output on failure");
    assert!(no_temp_files(dir));
    err
}

const GOOD_HEAD: &str = "t,s_v,l_lift,l_tilt,f_lift,f_tilt\n";

fn good_rows(n: usize) -> String {
    (0..n)
        .map(|k| format!("{},0,{},2.0,2e5,4e4\n", k as f64 * 0.01, 1.6 + 0.001 * k as f64))
        .collect()
}

/// `--bar` scales pressure columns only: on a log of forces it changes nothing, and
/// the summary says it was ignored (as for the other flags a logged column overrides).
#[test]
fn bar_on_a_log_of_forces_is_noted_as_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let input = small_log(dir.path(), &(GOOD_HEAD.to_string() + &good_rows(120)));
    let (plain, bar) = (dir.path().join("plain.csv"), dir.path().join("bar.csv"));
    let s = run_estimate(&est_args(&input, &plain, &[])).unwrap();
    assert!(!s.read.notes.iter().any(|n| n.starts_with("--bar")), "{:?}", s.read.notes);
    let s = run_estimate(&est_args(&input, &bar, &["--bar"])).unwrap();
    assert!(
        s.read.notes.iter().any(|n| n.starts_with("--bar ignored")),
        "{:?}",
        s.read.notes
    );
    assert_eq!(std::fs::read(&plain).unwrap(), std::fs::read(&bar).unwrap());
}

#[test]
fn missing_columns_are_listed_with_the_present_ones() {
    let dir = tempfile::tempdir().unwrap();
    let err = refused(dir.path(), "t,s_v,l_tilt,p_lift_head,f_tilt\n0,0,2,1,1\n", &[]);
    let msg = err.to_string();
    assert!(matches!(err, EstimateError::MissingColumns { .. }));
    for m in ["l_lift", "p_lift_rod", "p_tilt_head", "p_tilt_rod"] {
        assert!(msg.contains(m), "{msg}");
    }
    assert!(
        msg.contains("columns present: t, s_v, l_tilt, p_lift_head, f_tilt"),
        "{msg}"
    );
}

#[test]
fn non_numeric_cell_names_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let mut body = String::from(GOOD_HEAD);
    body += &good_rows(30);
    body += "0.30,0,1.63,abc,2e5,4e4\n";
    body += "0.31,0,1.63,2.0,2e5,4e4\n";
    let msg = refused(dir.path(), &body, &["--phi-r", "4pi/3"]).to_string();
    assert!(
        msg.contains("line 32") && msg.contains("`l_tilt`") && msg.contains("`abc`"),
        "{msg}"
    );
}

#[test]
fn time_going_backwards_is_rejected_with_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut body = String::from(GOOD_HEAD);
    body += &good_rows(5);
    body += "0.02,0,1.6,2.0,2e5,4e4\n";
    let err = refused(dir.path(), &body, &[]);
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            EstimateError::TimeBackwards {
                line: 7,
                prev_line: 6,
                ..
            }
        ),
        "{msg}"
    );
}

#[test]
fn empty_file_and_header_only_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let msg = refused(dir.path(), "", &[]).to_string();
    assert!(msg.contains("is empty") && msg.contains("header"), "{msg}");
    let msg = refused(dir.path(), GOOD_HEAD, &[]).to_string();
    assert!(msg.contains("no data rows"), "{msg}");
}

#[test]
fn keep_going_writes_good_rows_and_lists_rejects() {
    let dir = tempfile::tempdir().unwrap();
    let mut body = String::from(GOOD_HEAD);
    let rows: Vec<String> = good_rows(40).lines().map(String::from).collect();
    for (k, r) in rows.iter().enumerate() {
        match k {
            10 => body += "0.10,0,1.61,oops,2e5,4e4\n", // line 12: bad cell, time kept
            20 => body += "0.05,0,1.6,2.0,2e5,4e4\n",   // line 22: time backwards
            25 => body += "zz,0,1.6,2.0,2e5,4e4\n",     // line 27: bad time
            30 => body += "0.30,0,1.6\n",               // line 32: short row
            _ => {
                body += r;
                body += "\n";
            }
        }
    }
    let input = small_log(dir.path(), &body);
    let out = dir.path().join("o.csv");
    let sum = run_estimate(&est_args(&input, &out, &["--keep-going"])).unwrap();
    eprintln!("{sum}");
    let (_, out_rows) = read_csv_cells(&out);
    assert_eq!(out_rows.len(), 37, "40 lines less 3 without a usable time");
    let bad = out_rows.iter().find(|r| r[0] == "0.1").unwrap();
    assert_eq!(bad[5], "bad_input:l_tilt");
    assert!(bad[1..5].iter().all(|c| c.is_empty()), "empty cells, no NaN");
    assert!(
        out_rows.iter().filter(|r| r[0] != "0.1").all(|r| r[5] == "ok"),
        "the filter skips the bad row"
    );
    let (h, rej) = read_csv_cells(&dir.path().join("o.csv.rejects.csv"));
    assert_eq!(h, ["line", "reason"]);
    let lines: Vec<&str> = rej.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(lines, ["12", "22", "27", "32"]);
    assert!(rej[1][1].contains("backwards"));
    assert!(no_temp_files(dir.path()));
}

#[test]
fn out_of_stroke_rows_keep_their_place() {
    let dir = tempfile::tempdir().unwrap();
    let mut body = String::from(
        "t,s_v,l_lift,l_tilt,s_v_dot,s_v_ddot,l_lift_dot,l_lift_ddot,l_tilt_dot,l_tilt_ddot,f_lift,f_tilt\n",
    );
    body += "0,0,1.6,2.0,0,0,0,0,0,0,2e5,4e4\n";
    body += "0.01,0,2.5,2.0,0,0,0,0,0,0,2e5,4e4\n";
    let input = small_log(dir.path(), &body);
    let out = dir.path().join("o.csv");
    run_estimate(&est_args(&input, &out, &["--sigma-length", "1e-4"])).unwrap();
    let (_, rows) = read_csv_cells(&out);
    assert_eq!(rows[0][5], "ok");
    assert_eq!(rows[1][5], "out_of_stroke:lift");
    assert!(rows[1][1..5].iter().chain(&rows[1][6..]).all(|c| c.is_empty()));
}

#[test]
fn uneven_sampling_is_fitted_in_actual_time() {
    // Jittered times: the fit in actual t still recovers the exact loads closely.
    let rm = ReferenceModel::new(&spec()).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let ts: Vec<f64> = (0..300)
        .map(|k| 1.0 + k as f64 * 0.01 + rng.gen_range(-0.003..0.003))
        .collect();
    let load = |t: f64| 40e3 * (PI * t).sin() * Vector2::new(PHI_R.cos(), PHI_R.sin());
    let truth = simulate(&rm, &ts, motion, load, 0.0);
    let dir = tempfile::tempdir().unwrap();
    let mut s = String::from("t,v_vehicle,l_lift,l_tilt,f_lift,f_tilt\n");
    for x in &truth {
        writeln!(
            s,
            "{},{},{},{},{},{}",
            x.t, x.d.qd[0], x.d.q[1], x.d.q[2], x.f_cyl[0], x.f_cyl[1]
        )
        .unwrap();
    }
    let input = small_log(dir.path(), &s);
    let out = dir.path().join("o.csv");
    let sum = run_estimate(&est_args(&input, &out, &["--phi-r", "4pi/3"])).unwrap();
    assert_eq!(sum.read.uneven_windows, 300);
    let (_, rows) = read_csv_cells(&out);
    let mut worst: f64 = 0.0;
    for (r, x) in rows.iter().zip(&truth).skip(10).take(280) {
        let e = (r[2].parse::<f64>().unwrap() - x.loads[1]).hypot(r[3].parse::<f64>().unwrap() - x.loads[2]);
        worst = worst.max(e);
    }
    eprintln!("uneven sampling (±3 ms jitter at 100 Hz), travel as v_vehicle: worst |F_buck error| {worst:.2} N");
    assert!(worst < 1e-3 * 40e3);
}

/// `estimate` refuses a spec file that differs from the compiled linkage's.
#[test]
fn estimate_refuses_a_spec_that_differs_from_the_compiled_one() {
    let dir = tempfile::tempdir().unwrap();
    let spec = edited_spec_copy(dir.path(), "bore = 0.160", "bore = 0.180");
    let input = dir.path().join("log.csv");
    std::fs::write(&input, "t,s_v,l_lift,l_tilt,f_lift,f_tilt\n0,0,1.3,2.0,1e5,1e4\n").unwrap();
    let out = dir.path().join("loads.csv");
    let mut v: Vec<String> = vec!["x".into(), "--spec".into(), spec.display().to_string()];
    v.extend([
        "--input".into(),
        input.display().to_string(),
        "--output".into(),
        out.display().to_string(),
    ]);
    let args = EstCli::parse_from(v).a;
    let err = linkgen::estimate::run_estimate(&args).expect_err("a changed spec must be refused");
    assert!(
        err.to_string().contains("differs from the spec the compiled linkage"),
        "{err}"
    );
    assert!(!out.exists(), "no output is written");
}

/// The fixed-lag form of the data-chosen window: the same numbers as the offline
/// command (which picks the same windows on this noise-free log), with a delay of 25
/// samples, and no allocation per sample.
#[test]
fn streaming_auto_matches_offline_and_does_not_allocate() {
    let (truth, _) = streaming_log();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("s.csv");
    write_positions_log(&input, &truth);
    let output = dir.path().join("o.csv");
    run_estimate(&est_args(&input, &output, &["--phi-r", "4pi/3"])).unwrap();
    let (_, rows) = read_csv_cells(&output);
    let strokes = Strokes::from_spec(&spec()).unwrap();
    let mut est = StreamingEstimator::<51>::new_auto(
        model_f(),
        strokes,
        StreamingConfig {
            order: 3,
            delay: 25,
            noise: None,
        },
    )
    .unwrap();
    let outs = push_all(&mut est, &truth);
    assert!(outs[..50].iter().all(|o| o.is_none()), "warmup");
    let mut worst: f64 = 0.0;
    for (k, o) in outs.iter().enumerate().skip(50) {
        let o = o.unwrap();
        assert_eq!(o.t, truth[k - 25].t, "delay of 25 samples");
        assert_eq!(o.status, Status::Ok);
        let e = o.estimate.unwrap();
        let got = [e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3];
        for i in 0..4 {
            let off: f64 = rows[k - 25][1 + i].parse().unwrap();
            // Relative to the load scale (40 kN): F_buck crosses zero in this log, and the
            // offline fit (window moments) and the real-time one (coefficients) round differently.
            assert!(
                (got[i] - off).abs() <= 1e-9 * 40e3,
                "k {k} out {i}: {} vs {off}",
                got[i]
            );
        }
        let x = &truth[k - 25];
        worst = worst.max((e.f_buck_x0 - x.loads[1]).hypot(e.f_buck_y0 - x.loads[2]));
    }
    eprintln!("fixed-lag auto window (ring 51, delay 25): worst |F_buck error| {worst:.3} N of ~40 kN");
}
