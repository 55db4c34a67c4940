//! The paper's validation run (Liang et al. 2023, Section 5) as the project's main job.
//!
//! 1. **Plan and inverse kinematics** ([`ik`]): the cardioid tip path and attitude of
//!    Eqs. 43–44, started at the dig pose, turned into joint and drive motion by the
//!    generated kinematics.
//! 2. **Kinematic validation** (Section 5.1, Figs. 10–11): the independent reference
//!    simulator ([`crate::reference`]) is driven by the IK drive motion, without load;
//!    its tip path is compared with the plan.
//! 3. **Dynamic validation** (Section 5.2, Figs. 13–16, Table 1): the added force
//!    F_buck = ξ·profile(t) along φ_R acts at the spec's load point R; the reference
//!    gives the driving forces (F_vehicle, F_lift, F_tilt); every selected variant's
//!    Φ_d2 (Eq. 42) estimates F_vehicle and F_buck from the IK motion and the
//!    reference's cylinder forces; the errors are against the reference F_vehicle and
//!    the applied F_buck,x0 / F_buck,y0. One run per load direction (the spec's φ_R,
//!    4π/3 by default, and the printed 3π/2).
//! 4. **The claims** ([`ClaimCheck`]): the spec's `[comparison]` claims, one variant's
//!    errors as fractions of others' against a limit (for the paper's loaders: Model
//!    N within 20 % of Models 1–3 for F_vehicle, 10 % for the bucket force). Labels
//!    come from the variants' titles; nothing here names a variant.
//!
//! [`compute`] does 1–4 in memory; [`write_outputs`] writes report.md, CSV time
//! series, summary.json and the figures. Nothing is tuned: the paper's parameters go
//! in as given, and a path that leaves a stroke is an error.

mod claim;
mod config;
pub mod ik;
mod output;
mod params;
mod run;

pub use params::AppliedParams;

use std::path::{Path, PathBuf};

use nalgebra::Vector2;

use crate::reference::{ReferenceError, ReferenceModel};
use crate::report::ReportError;
use crate::runtime::{EvalError, Linkage};
use crate::trajectory::TrajectoryError;

pub use claim::{check_claims, ClaimCheck, ClaimRow, ClaimVerdict};
pub use config::{directions, Sources, ValidationConfig};
pub use ik::{IkError, IkSample, InverseKinematics, Stroke};
pub use output::{write_outputs, OutputOptions};
pub use run::{compute, DynamicRun, KinematicCheck, Progress, Validation, VariantInfo, VariantRun};

/// Default number of samples over [0, t_max].
pub const DEFAULT_SAMPLES: usize = 1001;

/// Why the validation run failed.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    #[error(transparent)]
    Spec(#[from] linkgen_spec::SpecError),
    #[error(
        "no compiled linkage `{stem}` for the spec {}; compiled in: {available}. \
         Put the spec in model/ as {stem}.toml and rebuild (cargo build) to generate its code",
        path.display()
    )]
    LinkageNotCompiled {
        stem: String,
        path: PathBuf,
        available: String,
    },
    #[error(
        "the spec {} does not match the compiled linkage `{linkage}`: {detail}. \
         Rebuild (cargo build) after editing the spec in model/",
        path.display()
    )]
    LinkageMismatch {
        path: PathBuf,
        linkage: String,
        detail: String,
    },
    #[error("unknown variant `{given}` of linkage `{linkage}`; available: {available}")]
    UnknownVariant {
        given: String,
        linkage: String,
        available: String,
    },
    #[error("invalid parameter: {0}")]
    Parameter(String),
    /// A spec value the build would refuse too: `FILE: ENTRY: REASON`.
    #[error("{0}")]
    BadSpec(String),
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    #[error("inverse kinematics: {0}")]
    Ik(#[from] IkError),
    #[error("reference simulator ({stage}): {source}")]
    Reference {
        stage: String,
        #[source]
        source: ReferenceError,
    },
    #[error("variant {variant}, t = {t:.4} s: {source}")]
    Estimate {
        variant: String,
        t: f64,
        #[source]
        source: EvalError,
    },
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error(transparent)]
    Io(#[from] crate::safe_output::IoError),
}

/// A spec, its compiled linkage and its reference model.
pub struct Setup {
    pub spec_path: PathBuf,
    pub spec: linkgen_spec::Spec,
    pub linkage: &'static dyn Linkage,
    pub reference: ReferenceModel,
    /// A params file applied on top of the spec ([`Setup::with_params`]).
    pub params: Option<AppliedParams>,
}

impl std::fmt::Debug for Setup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Setup")
            .field("spec_path", &self.spec_path)
            .field("linkage", &self.linkage.name())
            .finish_non_exhaustive()
    }
}

/// The spec file of the default linkage (`model/DEFAULT`): `model/<name>.toml` under the
/// current folder if it is there, else under the crate's source folder.
pub fn default_spec_path() -> PathBuf {
    let rel = PathBuf::from(format!("model/{}.toml", crate::generated::DEFAULT_LINKAGE));
    if rel.is_file() {
        rel
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

impl Setup {
    /// Reads the spec at `path` and finds its compiled linkage by the file's stem.
    pub fn load(path: &Path) -> Result<Self, ValidationError> {
        let spec = linkgen_spec::Spec::from_path(path)?;
        Self::from_spec(path, spec)
    }

    /// As [`Setup::load`] with the spec already read.
    pub fn from_spec(path: &Path, spec: linkgen_spec::Spec) -> Result<Self, ValidationError> {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let linkage = crate::generated::linkage(&stem).ok_or_else(|| {
            let names: Vec<&str> = crate::generated::LINKAGES.iter().map(|l| l.name()).collect();
            ValidationError::LinkageNotCompiled {
                stem: stem.clone(),
                path: path.to_path_buf(),
                available: names.join(", "),
            }
        })?;
        check_body_numbers(path, &spec)?;
        let reference = ReferenceModel::new(&spec).map_err(|source| ValidationError::Reference {
            stage: format!("building the model from `{}`", path.display()),
            source,
        })?;
        let setup = Setup {
            spec_path: path.to_path_buf(),
            spec,
            linkage,
            reference,
            params: None,
        };
        setup.check_matches_linkage()?;
        Ok(setup)
    }

    /// The generated code must come from this spec: at the reference drive position
    /// every spec point must be where the spec puts it, and the spec's variants must
    /// be the compiled ones.
    fn check_matches_linkage(&self) -> Result<(), ValidationError> {
        let mismatch = |detail: String| ValidationError::LinkageMismatch {
            path: self.spec_path.clone(),
            linkage: self.linkage.name().to_string(),
            detail,
        };
        // The spec file must be the one the module was generated from: any edit
        // (a mass, a stroke, a variant) changes the numbers the code computes.
        if self.spec.source_hash != self.linkage.spec_hash() {
            return Err(mismatch(
                "the spec file differs from the one the compiled code was generated from; put it in model/ and run \
                 `cargo build` to regenerate"
                    .to_string(),
            ));
        }
        let drive = ik::reference_drive(&self.spec)?;
        for p in &self.spec.points {
            let got = self
                .linkage
                .point(&drive, &p.name)
                .map_err(|e| mismatch(format!("point {} does not evaluate: {e}", p.name)))?
                .ok_or_else(|| mismatch(format!("point {} is not in the generated code", p.name)))?;
            let d = (got - Vector2::new(p.at[0], p.at[1])).amax();
            // NaN counts as a mismatch.
            if d.is_nan() || d > 1e-9 {
                return Err(mismatch(format!(
                    "point {} is at ({}, {}) in the spec but ({:.6}, {:.6}) in the generated code",
                    p.name, p.at[0], p.at[1], got.x, got.y
                )));
            }
        }
        let compiled: Vec<&str> = self.linkage.variants().iter().map(|v| v.name()).collect();
        let in_spec: Vec<&str> = self.spec.variants.iter().map(|v| v.name.as_str()).collect();
        if compiled != in_spec {
            return Err(mismatch(format!(
                "variants {in_spec:?} in the spec, {compiled:?} compiled"
            )));
        }
        Ok(())
    }

    /// A variant's short label from the spec's title ("Model 1"), else its name.
    pub fn variant_label<'a>(&'a self, name: &'a str) -> &'a str {
        self.spec.variant(name).map_or(name, |v| v.label())
    }

    /// A variant's title from the spec (generated code carries no titles).
    pub fn variant_title(&self, name: &str) -> &str {
        self.spec
            .variants
            .iter()
            .find(|v| v.name == name)
            .map_or("", |v| v.title.as_str())
    }
}

/// The bodies' numbers, by the build's rule, located as `FILE: body.NAME: REASON`. The
/// spec reader checks them in the file; this catches a [`Spec`](linkgen_spec::Spec)
/// edited in memory and handed to [`Setup::from_spec`] (its source hash still matches),
/// before the reference simulator builds a body with no or negative mass.
fn check_body_numbers(path: &Path, spec: &linkgen_spec::Spec) -> Result<(), ValidationError> {
    for b in &spec.bodies {
        let bad = if !(b.mass.is_finite() && b.mass > 0.0) {
            Some(format!("mass must be finite and > 0 (got {})", b.mass))
        } else if !(b.izz.is_finite() && b.izz >= 0.0) {
            Some(format!("izz must be finite and >= 0 (got {})", b.izz))
        } else {
            None
        };
        if let Some(reason) = bad {
            return Err(ValidationError::BadSpec(format!(
                "{}: body.{}: {reason}",
                path.display(),
                b.name
            )));
        }
    }
    Ok(())
}

/// A short file-name tag for a direction: "phi_r_240deg", "phi_r_229p18deg".
pub fn direction_tag(phi_r: f64) -> String {
    let deg = phi_r.to_degrees();
    let mut s = format!("{deg:.2}");
    while s.ends_with('0') {
        s.pop();
    }
    if s.ends_with('.') {
        s.pop();
    }
    format!("phi_r_{}deg", s.replace('.', "p").replace('-', "m"))
}

#[cfg(test)]
mod tests {
    use super::direction_tag;

    #[test]
    fn direction_tags_are_file_names() {
        assert_eq!(direction_tag(4.0 * std::f64::consts::PI / 3.0), "phi_r_240deg");
        assert_eq!(direction_tag(4.0), "phi_r_229p18deg");
    }
}
