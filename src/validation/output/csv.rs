//! The CSV time series: the IK motion (a complete `linkgen estimate` input), the tip
//! path check, and one forces file per load direction.

use std::path::{Path, PathBuf};

use crate::report::write_csv;

use super::super::{direction_tag, DynamicRun, Validation, ValidationError};

pub(super) fn write_motion_csv(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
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

pub(super) fn write_tip_csv(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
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

pub(super) fn forces_csv_name(run: &DynamicRun) -> String {
    format!("forces_{}.csv", direction_tag(run.phi_r))
}

pub(super) fn write_forces_csv(v: &Validation, run: &DynamicRun, out: &Path) -> Result<PathBuf, ValidationError> {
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
