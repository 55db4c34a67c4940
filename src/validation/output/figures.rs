//! The figures of Section 5 (Figs. 9, 10, 11, 13–16) as PNG and SVG. Cylinder and
//! coordinate names come from the spec; variant labels from its titles.

use std::path::Path;

use crate::report::{multi_panel_plot, xy_plot, Panel, Series};

use super::super::{direction_tag, DynamicRun, Progress, Validation, ValidationError};

pub(super) fn series(name: &str, t: &[f64], y: impl Iterator<Item = f64>) -> Series {
    Series::from_xy(name, t, &y.collect::<Vec<f64>>())
}

/// A panel holding one curve.
fn one_curve(title: String, y_label: String, name: &str, t: &[f64], y: impl Iterator<Item = f64>) -> Panel {
    Panel {
        title,
        y_label,
        series: vec![series(name, t, y)],
    }
}

/// The three drive-space panels (vehicle, first and second cylinder) of Figs. 9 and 13:
/// `curve(k)` gives the values, `names[k]` the curve name, `units` the y unit.
fn drive_panels<I: Iterator<Item = f64>>(
    v: &Validation,
    t: &[f64],
    names: [String; 3],
    units: &str,
    mut curve: impl FnMut(usize) -> I,
) -> Vec<Panel> {
    let [c0, c1] = &v.cylinder_names;
    let bodies = [
        "vehicle body".to_string(),
        format!("{c0} cylinder"),
        format!("{c1} cylinder"),
    ];
    (0..3)
        .map(|k| {
            let name = &names[k];
            one_curve(
                format!("{}: {name}", bodies[k]),
                format!("{name} ({units})"),
                name,
                t,
                curve(k),
            )
        })
        .collect()
}

/// Draws the figures; returns their stems (relative to `out`).
pub(super) fn write_figures(
    v: &Validation,
    out: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<String>, ValidationError> {
    let t: Vec<f64> = v.motion.iter().map(|s| s.t).collect();
    let mut stems = kinematic_figures(v, out, &t, progress)?;
    for run in &v.runs {
        stems.extend(run_figures(v, run, out, &t, progress)?);
    }
    Ok(stems)
}

/// Figs. 9 (drive accelerations), 10 (tip path) and 11 (tip path errors).
fn kinematic_figures(
    v: &Validation,
    out: &Path,
    t: &[f64],
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<String>, ValidationError> {
    let [c0, c1] = &v.cylinder_names;
    let sv = &v.joint_names[0];
    let names = [format!("d²{sv}/dt²"), format!("d²l_{c0}/dt²"), format!("d²l_{c1}/dt²")];
    let stem9 = "fig09_drive_accelerations".to_string();
    multi_panel_plot(
        &out.join(&stem9),
        "Fig. 9: accelerations of the vehicle body, lift and tilt cylinders (inverse kinematics)",
        "t (s)",
        &drive_panels(v, t, names, "m/s²", |k| v.motion.iter().map(move |s| s.drive.qdd[k])),
    )?;
    progress(Progress::Step);

    let k = &v.kinematics;
    let stem10 = "fig10_tip_path".to_string();
    let planned: Vec<(f64, f64)> = v.motion.iter().map(|s| (s.target.pos[0], s.target.pos[1])).collect();
    let calc: Vec<(f64, f64)> = k.calculated.iter().map(|c| (c[0], c[1])).collect();
    xy_plot(
        &out.join(&stem10),
        "Fig. 10: planned vs calculated (reference) bucket-tip path",
        "x0 (m)",
        "y0 (m)",
        &[
            Series::new("planned (Eq. 44)", planned),
            Series::new("calculated (reference simulator)", calc),
        ],
        true,
    )?;
    progress(Progress::Step);

    let stem11 = "fig11_tip_errors".to_string();
    let abs = |e: &[f64]| e.iter().map(|e| e.abs()).collect::<Vec<f64>>();
    multi_panel_plot(
        &out.join(&stem11),
        "Fig. 11: absolute errors of the calculated tip path",
        "t (s)",
        &[
            one_curve(
                "x0 coordinate".into(),
                "|x_calc − x_plan| (m)".into(),
                "|Δx|",
                t,
                abs(&k.error_x).into_iter(),
            ),
            one_curve(
                "y0 coordinate".into(),
                "|y_calc − y_plan| (m)".into(),
                "|Δy|",
                t,
                abs(&k.error_y).into_iter(),
            ),
        ],
    )?;
    progress(Progress::Step);
    Ok(vec![stem9, stem10, stem11])
}

/// Figs. 13 (driving forces) and 14–16 (each variant against the truth) of one run.
fn run_figures(
    v: &Validation,
    run: &DynamicRun,
    out: &Path,
    t: &[f64],
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<String>, ValidationError> {
    let tag = direction_tag(run.phi_r);
    let dir = format!("φ_R = {:.1}°", run.phi_r.to_degrees());
    let [c0, c1] = &v.cylinder_names;
    let stem = format!("fig13_driving_forces_{tag}");
    let mut panels = drive_panels(
        v,
        t,
        ["F_vehicle".into(), format!("F_{c0}"), format!("F_{c1}")],
        "N",
        |i| run.reference.iter().map(move |r| r[i]),
    );
    for p in &mut panels[1..] {
        p.title.push_str(" (positive extends)");
    }
    multi_panel_plot(
        &out.join(&stem),
        &format!("Fig. 13: driving forces of the vehicle body, lift and tilt cylinders (reference, {dir})"),
        "t (s)",
        &panels,
    )?;
    progress(Progress::Step);
    let mut stems = vec![stem];
    for (k, fig) in COMPARISON_FIGURES.iter().enumerate() {
        stems.push(comparison_figure(run, fig, k, out, t, &tag, &dir)?);
        progress(Progress::Step);
    }
    Ok(stems)
}

/// Figs. 14–16: number, file name, force symbol, what it is, what the truth is called.
const COMPARISON_FIGURES: [(u32, &str, &str, &str, &str); 3] = [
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

/// One of Figs. 14–16: (a) every variant's estimate and the truth, (b) their errors.
fn comparison_figure(
    run: &DynamicRun,
    &(num, file, sym, what, truth_name): &(u32, &str, &str, &str, &str),
    k: usize,
    out: &Path,
    t: &[f64],
    tag: &str,
    dir: &str,
) -> Result<String, ValidationError> {
    let truth: Vec<f64> = if k == 0 {
        run.reference.iter().map(|r| r[0]).collect()
    } else {
        run.applied.iter().map(|a| a[k]).collect()
    };
    // The truth is drawn last so that each model keeps its colour in both panels.
    let mut compare = Vec::new();
    let mut errors = Vec::new();
    for vr in &run.variants {
        let est = vr.estimates.iter().map(|e| [e.f_vehicle, e.f_buck_x0, e.f_buck_y0][k]);
        compare.push(series(&vr.label, t, est));
        errors.push(series(&vr.label, t, vr.errors.iter().map(|e| e[k].abs())));
    }
    compare.push(Series::from_xy(truth_name, t, &truth));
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
    Ok(stem)
}
