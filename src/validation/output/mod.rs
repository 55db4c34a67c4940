//! Writing a [`Validation`]: report.md, CSV time series, summary.json and the figures
//! of Section 5 (Figs. 9, 10, 11, 13, 14, 15, 16) as PNG and SVG.

mod csv;
mod figures;
mod format;
mod report_md;
mod summary;

use std::path::{Path, PathBuf};

use super::{Progress, Validation, ValidationError};
use crate::safe_output::IoError;
use csv::{write_forces_csv, write_motion_csv, write_tip_csv};
use figures::write_figures;
use report_md::report_markdown;
use summary::write_summary_json;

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
    std::fs::create_dir_all(out).map_err(IoError::on("creating folder", out))?;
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
