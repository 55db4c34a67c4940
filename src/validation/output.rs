//! Writing a [`Validation`]: report.md, CSV time series, summary.json and the figures
//! of Section 5 (Figs. 9, 10, 11, 13, 14, 15, 16) as PNG and SVG.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::report::{
    multi_panel_plot, table1_markdown, write_csv, xy_plot, ErrorStats, MarkdownDoc, Panel, Series, PAPER_TABLE1,
};

use super::{direction_tag, DynamicRun, Progress, Validation, ValidationError, CLAIM_BUCKET, CLAIM_VEHICLE};

/// What [`write_outputs`] writes besides report.md, the CSV files and summary.json.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputOptions {
    /// Draw the figures (PNG + SVG each).
    pub plots: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        Self { plots: true }
    }
}

/// The paper's Section 5.1 tip-path errors (m): x avg, x max, y avg, y max.
const PAPER_KINEMATIC: [f64; 4] = [1.38e-4, 2.48e-4, 5.22e-5, 1.14e-4];

/// Figures per dynamic run (13, 14, 15, 16) and for the kinematics (9, 10, 11).
const RUN_FIGURES: u64 = 4;
const KINEMATIC_FIGURES: u64 = 3;

/// Writes everything into `out` (created if missing) and returns the files written.
pub fn write_outputs(
    v: &Validation,
    out: &Path,
    opts: OutputOptions,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<PathBuf>, ValidationError> {
    std::fs::create_dir_all(out).map_err(|source| ValidationError::Io {
        action: "creating folder",
        path: out.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    files.push(write_motion_csv(v, out)?);
    files.push(write_tip_csv(v, out)?);
    for run in &v.runs {
        files.push(write_forces_csv(v, run, out)?);
    }
    let mut figures = Vec::new();
    if opts.plots {
        let steps = KINEMATIC_FIGURES + RUN_FIGURES * v.runs.len() as u64;
        progress(Progress::Stage { name: "figures", steps });
        figures = write_figures(v, out, progress)?;
        for f in &figures {
            files.push(out.join(format!("{f}.png")));
            files.push(out.join(format!("{f}.svg")));
        }
    }
    files.push(write_summary_json(v, out)?);
    let report = out.join("report.md");
    report_markdown(v, &figures).write(&report)?;
    files.push(report);
    Ok(files)
}

// ------------------------------------------------------------------ formatting

/// An angle in rad with degrees, and as a multiple of π/6 when it is one.
pub(crate) fn fmt_angle(a: f64) -> String {
    let k = a / (PI / 6.0);
    let frac = if (k - k.round()).abs() < 1e-9 && k.round() != 0.0 {
        let (mut num, mut den) = (k.round() as i64, 6_i64);
        let g = gcd(num.unsigned_abs(), den as u64) as i64;
        num /= g;
        den /= g;
        let n = match num {
            1 => String::new(),
            -1 => "-".into(),
            n => n.to_string(),
        };
        if den == 1 {
            format!(" = {n}π")
        } else {
            format!(" = {n}π/{den}")
        }
    } else {
        String::new()
    };
    format!("{a:.6} rad ({:.2}°{frac})", a.to_degrees())
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a.max(1)
    } else {
        gcd(b, a % b)
    }
}

/// A value in N with two decimals (scientific when tiny), like Table 1.
fn fmt_n(v: f64) -> String {
    if v.is_finite() && v != 0.0 && v.abs() < 0.01 {
        format!("{v:.2e}")
    } else {
        format!("{v:.2}")
    }
}

fn fmt_ratio(r: f64) -> String {
    if r.is_finite() {
        format!("{:.2} %", 100.0 * r)
    } else {
        format!("{r}")
    }
}

fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "**not met**"
    }
}

// ------------------------------------------------------------------ CSV

fn write_motion_csv(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
    let [j0, j1, j2] = &v.joint_names;
    let [c0, c1] = &v.cylinder_names;
    let drive = [j0.clone(), format!("l_{c0}"), format!("l_{c1}")];
    // The names `linkgen estimate` reads (`s_v_dot`, `l_lift_ddot`, `f_lift`, `phi0`,
    // `phi_r`), so that this file is a complete estimate input: the main run's
    // reference cylinder forces ride along.
    let mut header = vec!["t".to_string()];
    for suffix in ["", "_dot", "_ddot"] {
        header.extend(drive.iter().map(|d| format!("{d}{suffix}")));
    }
    for suffix in ["", "_dot", "_ddot"] {
        header.extend([j1, j2].iter().map(|j| format!("{j}{suffix}")));
    }
    header.push("newton_iterations".into());
    let main = v.runs.first();
    if main.is_some() {
        header.extend([format!("f_{c0}"), format!("f_{c1}"), "phi0".into(), "phi_r".into()]);
    }
    let rows = v.motion.iter().enumerate().map(|(i, s)| {
        let d = &s.drive;
        let j = &s.joint;
        let mut r = vec![s.t];
        r.extend(d.q.iter().chain(d.qd.iter()).chain(d.qdd.iter()));
        r.extend([j.q[1], j.q[2], j.qd[1], j.qd[2], j.qdd[1], j.qdd[2]]);
        r.push(s.iterations as f64);
        if let Some(run) = main {
            r.extend([run.reference[i][1], run.reference[i][2], v.config.phi0, run.phi_r]);
        }
        r
    });
    let path = out.join("motion.csv");
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(&path, &h, rows)?;
    Ok(path)
}

fn write_tip_csv(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
    let header = [
        "t",
        "x_plan",
        "y_plan",
        "attitude_plan",
        "x_calc",
        "y_calc",
        "attitude_calc",
        "err_x",
        "err_y",
        "x_ik",
        "y_ik",
        "attitude_ik",
    ];
    let k = &v.kinematics;
    let rows = v.motion.iter().enumerate().map(|(i, s)| {
        let c = k.calculated[i];
        vec![
            s.t,
            s.target.pos[0],
            s.target.pos[1],
            s.target.attitude,
            c[0],
            c[1],
            c[2],
            k.error_x[i],
            k.error_y[i],
            s.tip.pose[0],
            s.tip.pose[1],
            s.tip.pose[2],
        ]
    });
    let path = out.join("tip_path.csv");
    write_csv(&path, &header, rows)?;
    Ok(path)
}

fn forces_csv_name(run: &DynamicRun) -> String {
    format!("forces_{}.csv", direction_tag(run.phi_r))
}

fn write_forces_csv(v: &Validation, run: &DynamicRun, out: &Path) -> Result<PathBuf, ValidationError> {
    let [c0, c1] = &v.cylinder_names;
    let mut header: Vec<String> = ["t", "F_buck", "F_buck_x0", "F_buck_y0", "F_vehicle_ref"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.push(format!("F_{c0}_ref"));
    header.push(format!("F_{c1}_ref"));
    for vr in &run.variants {
        for col in [
            "F_vehicle",
            "F_buck_x0",
            "F_buck_y0",
            "M_buck3",
            "err_F_vehicle",
            "err_F_buck_x0",
            "err_F_buck_y0",
        ] {
            header.push(format!("{}_{col}", vr.name));
        }
    }
    let rows = v.motion.iter().enumerate().map(|(i, s)| {
        let mut r = vec![s.t];
        r.extend(run.applied[i]);
        r.extend(run.reference[i]);
        for vr in &run.variants {
            let e = &vr.estimates[i];
            r.extend([e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3]);
            r.extend(vr.errors[i]);
        }
        r
    });
    let path = out.join(forces_csv_name(run));
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(&path, &h, rows)?;
    Ok(path)
}

// ------------------------------------------------------------------ JSON

#[derive(serde::Serialize)]
struct Stats {
    avg: f64,
    max: f64,
}

impl From<ErrorStats> for Stats {
    fn from(s: ErrorStats) -> Self {
        Stats { avg: s.avg, max: s.max }
    }
}

#[derive(serde::Serialize)]
struct JsonModel {
    name: String,
    label: String,
    f_vehicle: Stats,
    f_buck_x0: Stats,
    f_buck_y0: Stats,
    max_error_over_peak: f64,
}

#[derive(serde::Serialize)]
struct JsonRun {
    phi_r: f64,
    peak_force: f64,
    models: Vec<JsonModel>,
    claim: Option<super::ClaimCheck>,
    claim_vehicle_met: Option<bool>,
    claim_bucket_met: Option<bool>,
}

#[derive(serde::Serialize)]
struct JsonSummary<'a> {
    spec: String,
    linkage: &'a str,
    config: &'a super::ValidationConfig,
    plan: &'a crate::trajectory::TrajectoryParams,
    kinematic_error_x: Stats,
    kinematic_error_y: Stats,
    kinematic_max_attitude_error: f64,
    kinematic_max_velocity_error: f64,
    kinematic_max_acceleration_error: f64,
    ik_max_residual: f64,
    stroke_use: Vec<(String, f64, f64, f64, f64)>,
    runs: Vec<JsonRun>,
}

fn max_error_over_peak(run: &DynamicRun, name: &str) -> f64 {
    run.variant(name).map_or(f64::NAN, |v| {
        v.stats.iter().map(|s| s.max).fold(0.0, f64::max) / run.peak_force
    })
}

fn write_summary_json(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
    let k = &v.kinematics;
    let summary = JsonSummary {
        spec: v.spec_path.display().to_string(),
        linkage: &v.linkage,
        config: &v.config,
        plan: &v.plan,
        kinematic_error_x: k.stats_x.into(),
        kinematic_error_y: k.stats_y.into(),
        kinematic_max_attitude_error: k.max_attitude_error,
        kinematic_max_velocity_error: k.max_velocity_error,
        kinematic_max_acceleration_error: k.max_acceleration_error,
        ik_max_residual: k.max_ik_residual,
        stroke_use: v
            .strokes
            .iter()
            .zip(v.stroke_use())
            .map(|(s, (lo, hi))| (s.cylinder.clone(), s.min, s.max, lo, hi))
            .collect(),
        runs: v
            .runs
            .iter()
            .map(|run| {
                let claim = run.claim_check().ok();
                JsonRun {
                    phi_r: run.phi_r,
                    peak_force: run.peak_force,
                    models: run
                        .variants
                        .iter()
                        .map(|m| JsonModel {
                            name: m.name.clone(),
                            label: m.label.clone(),
                            f_vehicle: m.stats[0].into(),
                            f_buck_x0: m.stats[1].into(),
                            f_buck_y0: m.stats[2].into(),
                            max_error_over_peak: max_error_over_peak(run, &m.name),
                        })
                        .collect(),
                    claim_vehicle_met: claim.as_ref().map(|c| c.vehicle_met()),
                    claim_bucket_met: claim.as_ref().map(|c| c.bucket_met()),
                    claim,
                }
            })
            .collect(),
    };
    let text =
        serde_json::to_string_pretty(&summary).map_err(|e| ValidationError::Parameter(format!("summary.json: {e}")))?;
    let path = out.join("summary.json");
    let tmp = out.join(format!(".summary.json.{}.tmp", std::process::id()));
    let io = |action, path: &Path| {
        let path = path.to_path_buf();
        move |source| ValidationError::Io { action, path, source }
    };
    std::fs::write(&tmp, text).map_err(io("writing", &tmp))?;
    std::fs::rename(&tmp, &path).map_err(io("renaming into", &path))?;
    Ok(path)
}

// ------------------------------------------------------------------ figures

fn series(name: &str, t: &[f64], y: impl Iterator<Item = f64>) -> Series {
    Series::from_xy(name, t, &y.collect::<Vec<f64>>())
}

/// Draws the figures; returns their stems (relative to `out`).
fn write_figures(
    v: &Validation,
    out: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<String>, ValidationError> {
    let t: Vec<f64> = v.motion.iter().map(|s| s.t).collect();
    let [c0, c1] = &v.cylinder_names;
    let sv = &v.joint_names[0];
    let mut stems = Vec::new();

    let stem = "fig09_drive_accelerations".to_string();
    let acc = |k: usize| v.motion.iter().map(move |s| s.drive.qdd[k]);
    multi_panel_plot(
        &out.join(&stem),
        "Fig. 9: accelerations of the vehicle body, lift and tilt cylinders (inverse kinematics)",
        "t (s)",
        &[
            Panel {
                title: format!("vehicle body: d²{sv}/dt²"),
                y_label: format!("d²{sv}/dt² (m/s²)"),
                series: vec![series(&format!("d²{sv}/dt²"), &t, acc(0))],
            },
            Panel {
                title: format!("{c0} cylinder: d²l_{c0}/dt²"),
                y_label: format!("d²l_{c0}/dt² (m/s²)"),
                series: vec![series(&format!("d²l_{c0}/dt²"), &t, acc(1))],
            },
            Panel {
                title: format!("{c1} cylinder: d²l_{c1}/dt²"),
                y_label: format!("d²l_{c1}/dt² (m/s²)"),
                series: vec![series(&format!("d²l_{c1}/dt²"), &t, acc(2))],
            },
        ],
    )?;
    stems.push(stem);
    progress(Progress::Step);

    let k = &v.kinematics;
    let stem = "fig10_tip_path".to_string();
    let planned: Vec<(f64, f64)> = v.motion.iter().map(|s| (s.target.pos[0], s.target.pos[1])).collect();
    let calc: Vec<(f64, f64)> = k.calculated.iter().map(|c| (c[0], c[1])).collect();
    xy_plot(
        &out.join(&stem),
        "Fig. 10: planned vs calculated (reference) bucket-tip path",
        "x0 (m)",
        "y0 (m)",
        &[
            Series::new("planned (Eq. 44)", planned),
            Series::new("calculated (reference simulator)", calc),
        ],
        true,
    )?;
    stems.push(stem);
    progress(Progress::Step);

    let stem = "fig11_tip_errors".to_string();
    multi_panel_plot(
        &out.join(&stem),
        "Fig. 11: absolute errors of the calculated tip path",
        "t (s)",
        &[
            Panel {
                title: "x0 coordinate".into(),
                y_label: "|x_calc − x_plan| (m)".into(),
                series: vec![series("|Δx|", &t, k.error_x.iter().map(|e| e.abs()))],
            },
            Panel {
                title: "y0 coordinate".into(),
                y_label: "|y_calc − y_plan| (m)".into(),
                series: vec![series("|Δy|", &t, k.error_y.iter().map(|e| e.abs()))],
            },
        ],
    )?;
    stems.push(stem);
    progress(Progress::Step);

    for run in &v.runs {
        let tag = direction_tag(run.phi_r);
        let dir = format!("φ_R = {:.1}°", run.phi_r.to_degrees());

        let stem = format!("fig13_driving_forces_{tag}");
        let rf = |i: usize| run.reference.iter().map(move |r| r[i]);
        multi_panel_plot(
            &out.join(&stem),
            &format!("Fig. 13: driving forces of the vehicle body, lift and tilt cylinders (reference, {dir})"),
            "t (s)",
            &[
                Panel {
                    title: "vehicle body".into(),
                    y_label: "F_vehicle (N)".into(),
                    series: vec![series("F_vehicle", &t, rf(0))],
                },
                Panel {
                    title: format!("{c0} cylinder (positive extends)"),
                    y_label: format!("F_{c0} (N)"),
                    series: vec![series(&format!("F_{c0}"), &t, rf(1))],
                },
                Panel {
                    title: format!("{c1} cylinder (positive extends)"),
                    y_label: format!("F_{c1} (N)"),
                    series: vec![series(&format!("F_{c1}"), &t, rf(2))],
                },
            ],
        )?;
        stems.push(stem);
        progress(Progress::Step);

        let figs = [
            (14, "vehicle_force", "F_vehicle", "vehicle driving force", "reference"),
            (
                15,
                "bucket_force_x0",
                "F_buck,x0",
                "bucket force, x0 direction",
                "added force",
            ),
            (
                16,
                "bucket_force_y0",
                "F_buck,y0",
                "bucket force, y0 direction",
                "added force",
            ),
        ];
        for (k, (num, file, sym, what, truth_name)) in figs.into_iter().enumerate() {
            let truth: Vec<f64> = if k == 0 {
                run.reference.iter().map(|r| r[0]).collect()
            } else {
                run.applied.iter().map(|a| a[k]).collect()
            };
            // The truth is drawn last so that each model keeps its colour in both panels.
            let mut compare = Vec::new();
            let mut errors = Vec::new();
            for vr in &run.variants {
                compare.push(series(
                    &vr.label,
                    &t,
                    vr.estimates.iter().map(|e| match k {
                        0 => e.f_vehicle,
                        1 => e.f_buck_x0,
                        _ => e.f_buck_y0,
                    }),
                ));
                errors.push(series(&vr.label, &t, vr.errors.iter().map(|e| e[k].abs())));
            }
            compare.push(Series::from_xy(truth_name, &t, &truth));
            let stem = format!("fig{num}_{file}_{tag}");
            multi_panel_plot(
                &out.join(&stem),
                &format!("Fig. {num}: {what}, each model vs the {truth_name} ({dir})"),
                "t (s)",
                &[
                    Panel {
                        title: format!("(a) calculated {sym} and the {truth_name}"),
                        y_label: format!("{sym} (N)"),
                        series: compare,
                    },
                    Panel {
                        title: format!("(b) absolute errors of the calculated {sym}"),
                        y_label: format!("|error {sym}| (N)"),
                        series: errors,
                    },
                ],
            )?;
            stems.push(stem);
            progress(Progress::Step);
        }
    }
    Ok(stems)
}

// ------------------------------------------------------------------ report.md

fn claim_lines(run: &DynamicRun) -> (String, Vec<Vec<String>>) {
    match run.claim_check() {
        Err(why) => (
            format!("The claim cannot be checked on this run: it {why}."),
            Vec::new(),
        ),
        Ok(c) => {
            let rows = c
                .rows
                .iter()
                .map(|r| {
                    vec![
                        r.force.to_string(),
                        r.against.clone(),
                        fmt_ratio(r.ratio_avg),
                        fmt_ratio(r.ratio_max),
                        format!("≤ {:.0} %", 100.0 * r.limit),
                        if r.meaningful {
                            verdict(r.met()).to_string()
                        } else {
                            "n/a (component ≡ 0)".to_string()
                        },
                    ]
                })
                .collect();
            let any_degenerate = c.rows.iter().any(|r| !r.meaningful);
            let mut s = format!(
                "F_vehicle claim (Model N ≤ {:.0} % of each of Models 1–3, avg and max): **{}**. \
                 Bucket-force claim (≤ {:.0} %, x0 and y0): **{}**.",
                100.0 * CLAIM_VEHICLE,
                if c.vehicle_met() { "met" } else { "not met" },
                100.0 * CLAIM_BUCKET,
                if c.bucket_met() { "met" } else { "not met" },
            );
            if any_degenerate {
                s.push_str(
                    " With this φ_R the x0 component of the added force is identically zero, so every \
                     model estimates it exactly (F_buck,x0 = |F_buck| cos φ_R) and its ratios are \
                     rounding noise; they are left out of the verdict.",
                );
            }
            (s, rows)
        }
    }
}

fn report_markdown(v: &Validation, figures: &[String]) -> MarkdownDoc {
    let c = &v.config;
    let k = &v.kinematics;
    let mut doc = MarkdownDoc::new();
    doc.heading(1, &format!("Validation run: `{}`", v.linkage));
    doc.paragraph(&format!(
        "The validation of Liang et al., *Machines* 2023, 11, 9, Section 5, repeated on the linkage \
         spec `{}` with its generated kinematics and dynamics. The paper's ADAMS virtual prototype is \
         replaced by this project's independent numeric multibody simulator (`linkgen::reference`), \
         which reads only the spec. Written by `linkgen validate`; every number below was computed by \
         this run, none is copied from the paper except where marked \"paper\".",
        v.spec_path.display()
    ));

    // ---------------------------------------------------------- summary
    doc.heading(2, "Summary");
    let mut bullets = vec![format!(
        "Kinematic validation (Section 5.1): the reference simulator, driven by the inverse-kinematics \
         drive motion, follows the planned tip path with x0 error avg {:.2e} m / max {:.2e} m and y0 \
         error avg {:.2e} m / max {:.2e} m (paper, ADAMS: x0 {:.2e} / {:.2e} m, y0 {:.2e} / {:.2e} m).",
        k.stats_x.avg,
        k.stats_x.max,
        k.stats_y.avg,
        k.stats_y.max,
        PAPER_KINEMATIC[0],
        PAPER_KINEMATIC[1],
        PAPER_KINEMATIC[2],
        PAPER_KINEMATIC[3]
    )];
    for (i, run) in v.runs.iter().enumerate() {
        let main = if i == 0 { "main run" } else { "second run" };
        let mut s = format!("Dynamic validation, {main}, φ_R = {}: ", fmt_angle(run.phi_r));
        match run.claim_check() {
            Ok(cc) => {
                let _ = write!(
                    s,
                    "the paper's F_vehicle claim (Model N ≤ 20 % of Models 1–3) is **{}**, its bucket-force \
                     claim (≤ 10 %) is **{}**",
                    if cc.vehicle_met() { "met" } else { "not met" },
                    if cc.bucket_met() { "met" } else { "not met" }
                );
            }
            Err(why) => {
                let _ = write!(s, "the paper's claim is not checked (the run {why})");
            }
        }
        if run.variant("model_f").is_some() {
            let _ = write!(
                s,
                "; Model F (exact rigid-body model) has max error {:.2e} × the peak force ({:.0} N)",
                max_error_over_peak(run, "model_f"),
                run.peak_force
            );
        }
        s.push('.');
        bullets.push(s);
    }
    doc.bullets(&bullets);

    // ---------------------------------------------------------- parameters
    doc.heading(2, "Parameters of this run");
    let sp = &c.sources;
    let dt = c.t_max / (c.samples as f64 - 1.0);
    let variants: Vec<String> = v
        .variants
        .iter()
        .map(|vi| format!("`{}` ({})", vi.name, vi.label))
        .collect();
    let dirs: Vec<String> = c.phi_r.iter().map(|p| fmt_angle(*p)).collect();
    let rows = vec![
        vec!["spec".into(), format!("`{}`", v.spec_path.display()), "--spec".into()],
        vec![
            "linkage (compiled)".into(),
            format!("`{}`", v.linkage),
            "spec file stem".into(),
        ],
        vec![
            "variants".into(),
            variants.join(", "),
            "--variants (default: all)".into(),
        ],
        vec![
            "masses, centres of mass, inertias".into(),
            sp.params.clone(),
            "--params (default: the spec's)".into(),
        ],
        vec!["ζ (Eq. 43)".into(), format!("{} m", c.zeta), sp.trajectory.clone()],
        vec!["t_max".into(), format!("{} s", c.t_max), sp.trajectory.clone()],
        vec![
            "θ_tip1 (attitude at t_max/2)".into(),
            format!("{} rad", c.attitude_peak),
            sp.trajectory.clone(),
        ],
        vec![
            "θ_tip0 (attitude at t = 0)".into(),
            format!("{:.3e} rad", v.plan.attitude_start),
            "the dig pose (reference configuration)".into(),
        ],
        vec![
            "(x0, y0), start of the cardioid".into(),
            format!("({:.6}, {:.6}) m", v.plan.start[0], v.plan.start[1]),
            "the tip at the dig pose (s_v = 0)".into(),
        ],
        vec!["ξ".into(), format!("{} N", c.xi), sp.load.clone()],
        vec![
            "load law".into(),
            format!("`{}`: {}", c.profile.name(), c.profile.formula()),
            sp.load.clone(),
        ],
        vec![
            "φ_R (one run each; first = main)".into(),
            dirs.join("; "),
            format!("{} (--phi-r); the printed 3π/2 is always added", sp.load),
        ],
        vec![
            "φ0 (ground pitch)".into(),
            fmt_angle(c.phi0),
            "--phi0 (default 0)".into(),
        ],
        vec![
            "samples".into(),
            format!("{} over [0, t_max], Δt = {dt} s", c.samples),
            "--samples".into(),
        ],
        vec![
            "load point R / tip".into(),
            format!("`{}` / `{}`", v.load_point, v.tip_point),
            "spec [markers]".into(),
        ],
    ];
    doc.table(&["parameter", "value", "source"], &rows);
    let profile_note = match c.profile {
        crate::trajectory::LoadProfile::SinPiT => {
            "The load law is ξ sin(πt) as printed in Section 5.2: it swings between +ξ and −ξ with a \
             2 s period (five periods in t_max = 10 s). The text also says the force \"changes \
             sinusoidally from 0 kN to 50 kN\", which would rather fit ξ sin(πt/t_max) \
             (`--profile sin_pi_t_over_tmax`); see docs/paper-notes.md §10."
        }
        crate::trajectory::LoadProfile::SinPiTOverTmax => {
            "The load law is ξ sin(πt/t_max), the reading of the text's \"from 0 kN to 50 kN\"; the \
             formula printed in Section 5.2 is ξ sin(πt) (`--profile sin_pi_t`); see docs/paper-notes.md §10."
        }
        crate::trajectory::LoadProfile::Constant => {
            "The load law is a constant ξ (not the paper's; a check case). The paper prints ξ sin(πt)."
        }
    };
    doc.paragraph(profile_note);
    doc.paragraph(
        "Load direction: the paper prints φ_R = 3π/2 (straight down), which makes F_buck,x0 ≡ 0 in \
         every model, yet its Table 1 lists non-zero x0 errors whose ratio to the y0 errors is tan 30° \
         in all eight pairs; so its simulation applied the force at 60° from x0. The main run uses \
         the spec's φ_R (4π/3 by default, down and backward like digging resistance; docs/paper-notes.md \
         §9); the printed 3π/2 is run as well.",
    );

    // ---------------------------------------------------------- method
    doc.heading(2, "How the run works");
    doc.bullets(&[
        "Plan (Eqs. 43–44): the cardioid ρ = ζ(1 − sin θ) with θ = 3π/2 − 2πt/t_max, run once \
         clockwise from its lowest point (x0, y0); attitude θ_tip(t) = (θ_tip0 − θ_tip1)(2t/t_max − 1)² \
         + θ_tip1. Positions, rates and accelerations are exact (closed form).",
        "Inverse kinematics (Eqs. 6, 7, 14): Newton on the generated tip pose (x, y, attitude) with its \
         Jacobian, warm-started from the previous sample (the first from the dig pose); q̇ = J⁻¹ṗ, \
         q̈ = J⁻¹(p̈ − b) with the bias b from the generated `tip` at the true q̇ and q̈ = 0; then the \
         generated `drive_from_joint` gives s_v, l_lift, l_tilt with exact derivatives. Every sample \
         is checked against the spec's cylinder strokes; nothing is clipped.",
        "Kinematic validation: the reference simulator (absolute coordinates, Newton–Raphson on the \
         constraints) is driven by that drive motion without load; its tip is compared with the plan.",
        "Dynamic validation: the added force acts at the spec's load point R along φ_R; the reference \
         solves the inverse dynamics (massless cylinders) for F_vehicle, F_lift, F_tilt. Each variant's \
         Φ_d2 (Eq. 42) then estimates F_vehicle and F_buck from the IK drive motion and the reference's \
         F_lift, F_tilt; errors are against the reference F_vehicle and the applied F_buck,x0, F_buck,y0.",
        "Table 1 statistics: error_avg = mean |e|, error_max = max |e| over all samples.",
    ]);

    // ---------------------------------------------------------- IK
    doc.heading(2, "Inverse kinematics and strokes");
    let rd = v.reference_drive;
    let rj = v.reference_joint;
    let [j0, j1, j2] = &v.joint_names;
    doc.paragraph(&format!(
        "Dig pose (reference configuration): drive ({j0}, l_{}, l_{}) = ({:.6}, {:.6}, {:.6}) m, joint \
         ({j0}, {j1}, {j2}) = ({:.6} m, {:.6} rad, {:.6} rad). The tip there is the cardioid's start \
         (x0, y0) = ({:.6}, {:.6}) m, attitude θ_tip0 = {:.3e} rad. Newton used at most {} iterations per \
         sample; the generated tip pose matches the plan to {:.2e} (m or rad, max over samples).",
        v.cylinder_names[0],
        v.cylinder_names[1],
        rd[0],
        rd[1],
        rd[2],
        rj[0],
        rj[1],
        rj[2],
        v.plan.start[0],
        v.plan.start[1],
        v.plan.attitude_start,
        v.motion.iter().map(|s| s.iterations).max().unwrap_or(0),
        k.max_ik_residual
    ));
    let stroke_rows: Vec<Vec<String>> = v
        .strokes
        .iter()
        .zip(v.stroke_use())
        .map(|(s, (lo, hi))| {
            vec![
                s.cylinder.clone(),
                format!("[{}, {}]", s.min, s.max),
                format!("{lo:.4}"),
                format!("{hi:.4}"),
                format!("{:.1} mm", 1e3 * (lo - s.min)),
                format!("{:.1} mm", 1e3 * (s.max - hi)),
            ]
        })
        .collect();
    doc.table(
        &[
            "cylinder",
            "stroke (m)",
            "min used (m)",
            "max used (m)",
            "margin at min",
            "margin at max",
        ],
        &stroke_rows,
    );
    if figures.iter().any(|f| f.starts_with("fig09")) {
        doc.image("Fig. 9: drive accelerations", "fig09_drive_accelerations.png");
    }

    // ---------------------------------------------------------- kinematics
    doc.heading(2, "Kinematic validation (Section 5.1, Figs. 10–11)");
    doc.table(
        &[
            "coordinate",
            "error_avg (m)",
            "error_max (m)",
            "paper error_avg (m)",
            "paper error_max (m)",
        ],
        &[
            vec![
                "x0".into(),
                format!("{:.3e}", k.stats_x.avg),
                format!("{:.3e}", k.stats_x.max),
                format!("{:.2e}", PAPER_KINEMATIC[0]),
                format!("{:.2e}", PAPER_KINEMATIC[1]),
            ],
            vec![
                "y0".into(),
                format!("{:.3e}", k.stats_y.avg),
                format!("{:.3e}", k.stats_y.max),
                format!("{:.2e}", PAPER_KINEMATIC[2]),
                format!("{:.2e}", PAPER_KINEMATIC[3]),
            ],
        ],
    );
    doc.paragraph(&format!(
        "Also from the reference: max attitude error {:.2e} rad, max tip velocity error {:.2e} m/s, \
         max tip acceleration error {:.2e} m/s² (so the IK's drive rates and accelerations are right \
         too, not only its positions). Here the plan, the IK and the reference are all evaluated at \
         the same instants and solved to near machine precision, so the errors are set by the two \
         Newton solvers' stopping tolerances (the steps in Fig. 11 are where the reference takes one \
         iteration more or less); the paper's ADAMS errors (~1e-4 m) include ADAMS's integration and \
         interpolation, so the two are not comparable beyond both being negligible.",
        k.max_attitude_error, k.max_velocity_error, k.max_acceleration_error
    ));
    if figures.iter().any(|f| f.starts_with("fig10")) {
        doc.image("Fig. 10: planned vs calculated tip path", "fig10_tip_path.png");
        doc.image("Fig. 11: tip path errors", "fig11_tip_errors.png");
    }

    // ---------------------------------------------------------- dynamics
    doc.heading(2, "Dynamic validation (Section 5.2, Table 1, Figs. 13–16)");
    doc.paragraph(
        "Every variant's Φ_d2 estimates the bucket force along the known direction φ_R, so its \
         F_buck,x0 and F_buck,y0 errors are cos φ_R and sin φ_R times one magnitude error: their \
         ratio is |cot φ_R| at every instant (tan 30° for 4π/3, which is also what the paper's \
         Table 1 shows), and the x0 and y0 claim ratios are equal.",
    );
    for (i, run) in v.runs.iter().enumerate() {
        let tag = direction_tag(run.phi_r);
        let which = if i == 0 { "main run" } else { "second run" };
        doc.heading(3, &format!("φ_R = {} ({which})", fmt_angle(run.phi_r)));
        doc.paragraph(&format!(
            "Table 1 (absolute errors, N) of this run, each model beside the paper's value (the paper's figures are \
             for its own loader and path, not for this spec). Peak force \
             (max of |F_vehicle,ref| and |F_buck|) {:.1} N.",
            run.peak_force
        ));
        doc.raw(&table1_markdown(&run.table1(), Some(&PAPER_TABLE1)));
        if run.variant("model_f").is_some() {
            let f = run.variant("model_f").expect("checked");
            doc.paragraph(&format!(
                "Model F (every body with full inertia: the exact model of the reference) has error_max \
                 {} N (F_vehicle), {} N (F_buck,x0), {} N (F_buck,y0): {:.2e} of the peak force. It \
                 confirms that the reference and the generated equations describe the same mechanism; \
                 the other models' errors are therefore their modelling simplifications alone.",
                fmt_n(f.stats[0].max),
                fmt_n(f.stats[1].max),
                fmt_n(f.stats[2].max),
                max_error_over_peak(run, "model_f")
            ));
        }
        let (text, rows) = claim_lines(run);
        doc.paragraph(&format!("**The paper's claim.** {text}"));
        if !rows.is_empty() {
            doc.table(
                &["force", "Model N vs", "avg ratio", "max ratio", "claim", "verdict"],
                &rows,
            );
        }
        let has = |prefix: &str| figures.iter().any(|f| *f == format!("{prefix}_{tag}"));
        for (prefix, alt) in [
            ("fig13_driving_forces", "Fig. 13: driving forces (reference)"),
            ("fig14_vehicle_force", "Fig. 14: vehicle driving force"),
            ("fig15_bucket_force_x0", "Fig. 15: bucket force x0"),
            ("fig16_bucket_force_y0", "Fig. 16: bucket force y0"),
        ] {
            if has(prefix) {
                doc.image(alt, &format!("{prefix}_{tag}.png"));
            }
        }
    }

    // ---------------------------------------------------------- models
    doc.heading(2, "The variants");
    let rows: Vec<Vec<String>> = v
        .variants
        .iter()
        .map(|vi| vec![format!("`{}`", vi.name), vi.label.clone(), vi.title.clone()])
        .collect();
    doc.table(&["variant", "Table 1 name", "assumptions (spec title)"], &rows);

    // ---------------------------------------------------------- files
    doc.heading(2, "Files");
    let mut list: Vec<String> = vec![
        "`motion.csv`: t, drive (s_v, l_lift, l_tilt) with first and second derivatives (`_dot`, \
         `_ddot`), joint angles with rates, Newton iterations, and the main run's reference cylinder \
         forces with φ0 and φ_R: a complete `linkgen estimate --input` log"
            .into(),
        "`tip_path.csv`: planned tip (x, y, attitude), calculated by the reference, errors, and the \
         generated tip at the IK solution"
            .into(),
    ];
    for run in &v.runs {
        list.push(format!(
            "`{}`: φ_R = {:.1}°: applied force, reference F_vehicle/F_lift/F_tilt, and per variant its \
             estimates (F_vehicle, F_buck,x0, F_buck,y0, M_buck3) and errors",
            forces_csv_name(run),
            run.phi_r.to_degrees()
        ));
    }
    list.push("`summary.json`: parameters, error statistics, claim ratios".into());
    if !figures.is_empty() {
        list.push(format!(
            "figures (PNG and SVG): {}",
            figures.iter().map(|f| format!("`{f}`")).collect::<Vec<_>>().join(", ")
        ));
    }
    doc.bullets(&list);
    doc
}
