//! Sensor glitches in a machine log: one-sample spikes and dropouts (a reading of
//! zero) in the cylinder lengths and chamber pressures, injected into reference-
//! simulator logs (src/reference) of a 1 Hz ripple at 100 Hz, with and without
//! 0.1 mm / 0.5 bar noise, with and without `--sigma-*`. Each glitch's row must say
//! `bad_input:spike_<channel>`, and no `ok` row may be off by more than 5 % of peak
//! (without the spike stage, the rows around a length spike were `ok` at −3e7 N).

use std::f64::consts::PI;
use std::path::Path;

use clap::Parser;
use linkgen::estimate::{run_estimate, Areas, NoiseSd, Output, Status, StreamingConfig, StreamingEstimator, Strokes};
use linkgen::reference::DriveSample;

mod common;
use common::reference_log::{self, sine, Truth};
use common::model_spec_path as spec_path;
use common::EstCli;

const RATE: f64 = 100.0;
const PHI_R: f64 = 4.0 * PI / 3.0;

/// A glitch: row, CSV column (0 t, 1 s_v, 2 l_lift, 3 l_tilt, 4–7 pressures), and the
/// value written instead (None: a reading of zero).
struct Glitch {
    row: usize,
    column: usize,
    offset: Option<f64>,
    status: &'static str,
}

const GLITCHES: [Glitch; 6] = [
    Glitch { row: 150, column: 2, offset: Some(5e-3), status: "bad_input:spike_l_lift" },
    Glitch { row: 260, column: 3, offset: Some(-3e-2), status: "bad_input:spike_l_tilt" },
    Glitch { row: 420, column: 2, offset: None, status: "bad_input:spike_l_lift" },
    Glitch { row: 220, column: 4, offset: Some(80.0), status: "bad_input:spike_f_lift" },
    Glitch { row: 350, column: 6, offset: None, status: "bad_input:spike_f_tilt" },
    Glitch { row: 500, column: 4, offset: Some(-40.0), status: "bad_input:spike_f_lift" },
];

/// (length m, pressure bar) noise 1σ, or none.
type Noise = Option<(f64, f64)>;
const NOISY: Noise = Some((1e-4, 0.5));
/// Light pressure noise, so that with the stated σ some rows stay ok.
const LIGHT: Noise = Some((1e-4, 0.05));

fn simulate() -> Vec<Truth> {
    let spec = linkgen::spec::Spec::from_path(&spec_path("reverse_six_bar")).unwrap();
    let st = [spec.drive_cylinders()[0].stroke, spec.drive_cylinders()[1].stroke];
    reference_log::simulate("reverse_six_bar", 600, RATE, PHI_R, |t| {
        let chan = |i: usize, w: f64, ph: f64| {
            let (mid, amp) = (0.5 * (st[i][0] + st[i][1]), 0.25 * (st[i][1] - st[i][0]));
            let g = sine(amp, w, 0.0, t);
            let r = sine(0.02, 2.0 * PI, ph, t);
            [mid + g[0] + r[0], g[1] + r[1], g[2] + r[2]]
        };
        let (sv, l, tl) = (sine(0.4, 0.7, 0.0, t), chan(0, 1.1, 0.0), chan(1, 1.7, 1.0));
        DriveSample {
            q: [0.3 + sv[0], l[0], tl[0]],
            qd: [sv[1], l[1], tl[1]],
            qdd: [sv[2], l[2], tl[2]],
        }
    })
}

/// Lengths and chamber pressures in bar ([`reference_log::write_log`]), noise, then
/// the glitches.
fn write_log(path: &Path, log: &[Truth], areas: &Areas, noise: Noise, glitches: bool) {
    reference_log::write_log(path, log, areas, noise.unwrap_or((0.0, 0.0)), 7, |k, cells| {
        for g in GLITCHES.iter().filter(|g| glitches && g.row == k) {
            cells[g.column] = g.offset.map_or(0.0, |o| cells[g.column] + o);
        }
    });
}

/// What one run gave, over the rows without a glitch.
struct Outcome {
    ok: usize,
    /// Rows marked as spikes that carry no glitch.
    extra: usize,
    /// ok rows off by more than 5 % of peak (F_buck or F_vehicle).
    over: usize,
}

/// Runs `estimate` on the log with (`glitches`) or without the glitches and checks
/// that every glitch row is marked.
fn check(log: &[Truth], noise: Noise, glitches: bool, flags: &[&str]) -> Outcome {
    let noisy = noise.is_some();
    let spec = linkgen::spec::Spec::from_path(&spec_path("reverse_six_bar")).unwrap();
    let areas = Areas::from_spec(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (input, output) = (dir.path().join("log.csv"), dir.path().join("loads.csv"));
    write_log(&input, log, &areas, noise, glitches);
    let mut v: Vec<String> = ["x", "--spec"].map(String::from).to_vec();
    v.push(spec_path("reverse_six_bar").display().to_string());
    for (a, b) in [("--input", &input), ("--output", &output)] {
        v.extend([a.to_string(), b.display().to_string()]);
    }
    v.extend(["--bar", "--phi-r", "4pi/3"].map(String::from));
    v.extend(flags.iter().map(|s| s.to_string()));
    let sum = run_estimate(&EstCli::parse_from(v).a).unwrap();
    let text = sum.to_string();
    for g in GLITCHES.iter().filter(|_| glitches) {
        assert!(text.contains(g.status.trim_start_matches("bad_input:")), "summary: {text}");
    }
    let peak_b = log.iter().map(|x| x.loads[1].hypot(x.loads[2])).fold(0.0, f64::max);
    let peak_v = log.iter().map(|x| x.loads[0].abs()).fold(0.0, f64::max);
    let mut r = csv::Reader::from_path(&output).unwrap();
    let (mut ok, mut extra, mut over) = (0, 0, 0);
    for (k, (rec, x)) in r.records().zip(log).enumerate() {
        let rec = rec.unwrap();
        let status = &rec[5];
        if let Some(g) = GLITCHES.iter().find(|g| glitches && g.row == k) {
            assert_eq!(status, g.status, "row {k} (flags {flags:?}, noisy {noisy})");
            continue;
        }
        if status.starts_with("bad_input:spike_") {
            extra += 1;
        }
        if status != "ok" {
            continue;
        }
        ok += 1;
        let val = |i: usize| rec[i].parse::<f64>().unwrap();
        let eb = (val(2) - x.loads[1]).hypot(val(3) - x.loads[2]) / peak_b;
        let ev = (val(1) - x.loads[0]).abs() / peak_v;
        if eb > 0.05 || ev > 0.05 {
            over += 1;
            eprintln!("row {k} is ok with F_buck error {eb:.3e} and F_vehicle error {ev:.3e} of peak");
        }
    }
    eprintln!(
        "noisy {noisy}, glitches {glitches}, flags {flags:?}: {ok} ok rows, {over} of them > 5 %, {extra} other rows \
         marked as spikes\n{text}"
    );
    Outcome { ok, extra, over }
}

/// Noise-free, with and without σ, and noisy (0.1 mm with 0.5 bar or 0.05 bar) with
/// the stated σ: every glitch row is marked, no other row is, and no ok row is off by
/// more than 5 % of peak.
#[test]
fn glitches_are_marked_and_no_ok_row_is_off_by_more_than_5_percent() {
    let log = simulate();
    let stated = ["--sigma-length", "1e-4", "--sigma-pressure", "0.5"];
    let light = ["--sigma-length", "1e-4", "--sigma-pressure", "0.05"];
    for (noise, flags) in [
        (None, &[][..]),
        (None, &["--sd"][..]),
        (NOISY, &stated[..]),
        (LIGHT, &light[..]),
    ] {
        let o = check(&log, noise, true, flags);
        assert!(o.extra <= 1, "{} rows without a glitch marked as spikes", o.extra);
        assert_eq!(o.over, 0, "ok rows off by more than 5 % of peak (noise {noise:?}, flags {flags:?})");
        if noise.is_none() {
            // The rows around the glitches keep their estimates.
            assert!(o.ok >= 590, "only {} of 600 rows ok", o.ok);
        }
        if noise == LIGHT {
            assert!(o.ok > 0, "no ok row to check");
        }
    }
}

/// Noisy, with neither `--sigma-*` nor `--sd`: the glitches are marked all the same,
/// but without σ only κ is checked, so `ok` does not bound the error: 0.5 bar on the
/// pressures alone puts single rows beyond 5 % of peak, glitches or not (the same
/// count of such rows with and without them, give or take the rows they replace).
/// Shown with the Savitzky–Golay ladder (`--differentiator savgol`): `auto` on this
/// noisy log also runs the RTS smoother, whose smaller errors leave no such row here,
/// which says nothing about `ok` bounding the error without σ.
#[test]
fn without_sigma_a_noisy_log_is_marked_but_not_bounded() {
    let log = simulate();
    let ladder = ["--differentiator", "savgol"];
    let with = check(&log, NOISY, true, &ladder);
    let without = check(&log, NOISY, false, &ladder);
    assert!(with.extra <= 1 && without.extra <= 1, "rows without a glitch marked as spikes");
    assert!(without.over > 0, "the noise alone puts ok rows beyond 5 %");
    assert!(
        with.over <= without.over + 1,
        "glitches add ok rows beyond 5 %: {} vs {}",
        with.over,
        without.over
    );
}

/// The log (with or without the glitches) read back from its CSV and pushed through
/// `StreamingEstimator::<51>::new_auto` with the spike test, delay 25; one push per line.
fn stream_log(log: &[Truth], noise: Noise, glitches: bool) -> Vec<Option<Output>> {
    #[allow(unused_imports)]
    use linkgen::runtime::Variant as _;
    let spec = linkgen::spec::Spec::from_path(&spec_path("reverse_six_bar")).unwrap();
    let areas = Areas::from_spec(&spec).unwrap();
    let variant = common::variant("reverse_six_bar", "model_f");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log.csv");
    write_log(&path, log, &areas, noise, glitches);
    let mut est = StreamingEstimator::<51>::new_auto(
        variant,
        Strokes::from_spec(&spec).unwrap(),
        StreamingConfig {
            order: 3,
            delay: 25,
            // The stated σ when noisy: without it only κ is checked (as in the batch).
            noise: noise.map(|(sl, sb)| NoiseSd {
                channel: [0.0, sl, sl],
                force: [areas.force_sd(0, sb * 1e5), areas.force_sd(1, sb * 1e5)],
                phi0: 0.0,
                phi0_constant: true,
            }),
        },
    )
    .unwrap();
    est.set_despike(true);
    assert_eq!(est.delay(), 29);
    let mut r = csv::Reader::from_path(&path).unwrap();
    r.records()
        .map(|rec| {
            let c: Vec<f64> = rec.unwrap().iter().map(|x| x.parse().unwrap()).collect();
            est.push(&reference_log::sample_of_row(&c, &areas, PHI_R))
        })
        .collect()
}

/// The real-time estimator with its spike test (`set_despike`), on the same logs read
/// back from the CSV (pressures in bar to forces): every glitch sample gets
/// `bad_input:spike_<channel>` as in the batch command (four pushes later), no other
/// sample is marked, the outputs lag the delay plus four samples (plus one for the
/// samples whose window a spike left), and the rows that are ok (noisy: with the stated σ) keep the
/// glitch-free log's loads (noise-free: to 1e-9 of the load scale, where neither
/// window holds a glitch) or stay off by no more than 5 % of peak where they do.
#[test]
fn streaming_marks_the_same_glitches() {
    let log = simulate();
    let peak_b = log.iter().map(|x| x.loads[1].hypot(x.loads[2])).fold(0.0, f64::max);
    let run = |noise: Noise, glitches: bool| stream_log(&log, noise, glitches);
    for noise in [None, LIGHT] {
        let clean = run(noise, false);
        let outs = run(noise, true);
        let mut marked = 0;
        for (k, o) in outs.iter().enumerate() {
            let Some(o) = o else { continue };
            let row = ((o.t * RATE).round()) as usize;
            if let Some(g) = GLITCHES.iter().find(|g| g.row == row) {
                assert_eq!(o.status, Status::BadInput(g.status.trim_start_matches("bad_input:")), "t {}", o.t);
                marked += 1;
                continue;
            }
            assert!(!matches!(o.status, Status::BadInput(_)), "t {}: {:?}", o.t, o.status);
            // 25 window samples and the gate's four; a spike is not in the window, so
            // the samples just before one come out a push later.
            let near_spike = GLITCHES.iter().any(|g| g.row > row && g.row + 4 < k);
            assert_eq!(k - row, 29 + usize::from(near_spike), "lag of the delay and four samples");
            if o.status != Status::Ok {
                continue;
            }
            let e = o.estimate.unwrap();
            let x = &log[row];
            let err = (e.f_buck_x0 - x.loads[1]).hypot(e.f_buck_y0 - x.loads[2]) / peak_b;
            assert!(err <= 0.05, "t {}: ok with F_buck error {err:.3e} of peak", o.t);
            let near = GLITCHES.iter().any(|g| g.row.abs_diff(row) <= 29);
            if noise.is_none() && !near {
                let c = clean[k].unwrap().estimate.unwrap();
                assert!((c.f_buck_x0 - e.f_buck_x0).abs() <= 1e-9 * 40e3, "t {}", o.t);
            }
        }
        assert_eq!(marked, GLITCHES.len(), "noise {noise:?}: every glitch marked once");
    }
}
