//! The figures of Section 5 (Figs. 9, 10, 11, 13–16) as PNG and SVG.

use std::path::Path;

use crate::report::{multi_panel_plot, xy_plot, Panel, Series};

use super::super::{direction_tag, Progress, Validation, ValidationError};

pub(super) fn series(name: &str, t: &[f64], y: impl Iterator<Item = f64>) -> Series {
    Series::from_xy(name, t, &y.collect::<Vec<f64>>())
}

/// Draws the figures; returns their stems (relative to `out`).
pub(super) fn write_figures(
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
