//! summary.json: the run's parameters, error statistics and claim ratios, machine-readable.

use std::path::{Path, PathBuf};

use crate::report::ErrorStats;

use super::super::{DynamicRun, Validation, ValidationError};

#[derive(serde::Serialize)]
pub(super) struct Stats {
    avg: f64,
    max: f64,
}

impl From<ErrorStats> for Stats {
    fn from(s: ErrorStats) -> Self {
        Stats { avg: s.avg, max: s.max }
    }
}

#[derive(serde::Serialize)]
pub(super) struct JsonModel {
    name: String,
    label: String,
    f_vehicle: Stats,
    f_buck_x0: Stats,
    f_buck_y0: Stats,
    max_error_over_peak: f64,
}

#[derive(serde::Serialize)]
pub(super) struct JsonRun {
    phi_r: f64,
    peak_force: f64,
    models: Vec<JsonModel>,
    claim: Option<super::super::ClaimCheck>,
    /// Every claim of the spec holds on this run (absent when none is checked).
    claims_met: Option<bool>,
}

#[derive(serde::Serialize)]
pub(super) struct JsonSummary<'a> {
    spec: String,
    linkage: &'a str,
    /// The spec's exact variant, when it is in the run.
    exact: Option<&'a str>,
    config: &'a super::super::ValidationConfig,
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

pub(super) fn max_error_over_peak(run: &DynamicRun, name: &str) -> f64 {
    run.variant(name).map_or(f64::NAN, |v| {
        v.stats.iter().map(|s| s.max).fold(0.0, f64::max) / run.peak_force
    })
}

pub(super) fn write_summary_json(v: &Validation, out: &Path) -> Result<PathBuf, ValidationError> {
    let k = &v.kinematics;
    let summary = JsonSummary {
        spec: v.spec_path.display().to_string(),
        linkage: &v.linkage,
        exact: v.exact.as_deref(),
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
                    claims_met: claim.as_ref().map(|c| c.all_met()),
                    claim,
                }
            })
            .collect(),
    };
    let text =
        serde_json::to_string_pretty(&summary).map_err(|e| ValidationError::Parameter(format!("summary.json: {e}")))?;
    let path = out.join("summary.json");
    // Through safe_output, as every other output: complete or the previous file.
    crate::report::write_text(&path, &text)?;
    Ok(path)
}
