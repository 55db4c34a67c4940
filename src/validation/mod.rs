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
//! 4. **The paper's claim** ([`ClaimCheck`]): Model N's errors as fractions of
//!    Models 1–3's (≤ 20 % for F_vehicle, ≤ 10 % for the bucket force).
//!
//! [`compute`] does 1–4 in memory; [`write_outputs`] writes report.md, CSV time
//! series, summary.json and the figures. Nothing is tuned: the paper's parameters go
//! in as given, and a path that leaves a stroke is an error.

pub mod ik;
mod output;
mod params;

pub use params::AppliedParams;

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};

use crate::reference::{AppliedLoad, DriveSample, ReferenceError, ReferenceModel};
use crate::report::{error_stats, ErrorStats, ReportError};
use crate::runtime::{Estimate, EvalError, Linkage, Variant};
use crate::trajectory::{
    load_force, load_magnitude, sample_times, LoadParams, LoadProfile, TrajectoryError, TrajectoryParams,
};

pub use ik::{IkError, IkSample, InverseKinematics, Stroke};
pub use output::{write_outputs, OutputOptions};

/// The paper's claimed bound on Model N's F_vehicle errors, as a fraction of Models 1–3's.
pub const CLAIM_VEHICLE: f64 = 0.20;
/// The paper's claimed bound on Model N's bucket-force errors, as a fraction of Models 1–3's.
pub const CLAIM_BUCKET: f64 = 0.10;
/// The load direction printed in Section 5.2 (straight down), always run as well.
pub const PRINTED_PHI_R: f64 = 1.5 * PI;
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
    #[error("{action} `{}`: {source}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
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

    /// A variant's title from the spec (generated code carries no titles).
    pub fn variant_title(&self, name: &str) -> &str {
        self.spec
            .variants
            .iter()
            .find(|v| v.name == name)
            .map_or("", |v| v.title.as_str())
    }
}

/// The run's parameters. Build with [`ValidationConfig::from_spec`], then override.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ValidationConfig {
    /// Variant names to evaluate; empty = all, in the spec's order.
    pub variants: Vec<String>,
    /// ζ of Eq. 43 (m).
    pub zeta: f64,
    /// t_max (s).
    pub t_max: f64,
    /// θ_tip1, the attitude at t_max/2 (rad).
    pub attitude_peak: f64,
    /// ξ, the load's characteristic coefficient (N).
    pub xi: f64,
    /// The load magnitude's time law (paper-notes §10).
    pub profile: LoadProfile,
    /// Load directions φ_R (rad), one dynamic run each; the first is the main run.
    pub phi_r: Vec<f64>,
    /// Ground pitch φ0 (rad), > 0: travel in +x is uphill.
    pub phi0: f64,
    /// Samples over [0, t_max], both ends included.
    pub samples: usize,
    /// Where each default came from, for the report.
    pub sources: Sources,
}

/// Where the trajectory and load defaults were taken from.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Sources {
    pub trajectory: String,
    pub load: String,
    /// The masses, centres of mass and inertias: the spec's, or a params file over them.
    pub params: String,
}

impl ValidationConfig {
    /// Defaults from the spec's `[trajectory]` and `[load]` tables, else the paper's values
    /// (ζ = 1 m, t_max = 10 s, θ_tip1 = 0.6 rad; ξ = 50 kN, ξ sin(πt), φ_R = 4π/3);
    /// load directions [φ_R, 3π/2]; φ0 = 0; 1001 samples; all variants.
    pub fn from_spec(spec: &linkgen_spec::Spec) -> Result<Self, ValidationError> {
        let tp = TrajectoryParams::default();
        let lp = LoadParams::default();
        let (zeta, t_max, attitude_peak, trajectory) = match &spec.trajectory {
            Some(t) => (t.zeta, t.t_max, t.attitude_peak, "spec [trajectory]".to_string()),
            None => (
                tp.zeta,
                tp.t_max,
                tp.attitude_peak,
                "paper defaults (spec has no [trajectory])".to_string(),
            ),
        };
        let (xi, profile, phi_r, load) = match &spec.load {
            Some(l) => (
                l.xi,
                l.profile.parse::<LoadProfile>()?,
                l.phi_r,
                "spec [load]".to_string(),
            ),
            None => (
                lp.xi,
                lp.profile,
                lp.phi_r,
                "paper defaults with φ_R = 4π/3 (spec has no [load])".to_string(),
            ),
        };
        Ok(ValidationConfig {
            variants: Vec::new(),
            zeta,
            t_max,
            attitude_peak,
            xi,
            profile,
            phi_r: directions(phi_r),
            phi0: 0.0,
            samples: DEFAULT_SAMPLES,
            sources: Sources {
                trajectory,
                load,
                params: "spec".to_string(),
            },
        })
    }

    /// Checks finiteness, positivity and sample count.
    pub fn validate(&self) -> Result<(), ValidationError> {
        let bad = |m: String| Err(ValidationError::Parameter(m));
        if self.samples < 2 {
            return bad(format!("samples must be at least 2, got {}", self.samples));
        }
        if self.phi_r.is_empty() {
            return bad("at least one load direction phi_r is needed".into());
        }
        if let Some(p) = self.phi_r.iter().find(|p| !p.is_finite()) {
            return bad(format!("phi_r must be finite, got {p}"));
        }
        if !self.phi0.is_finite() {
            return bad(format!("phi0 must be finite, got {}", self.phi0));
        }
        self.trajectory_params_at([0.0, 0.0], 0.0).validate()?;
        self.load_params(self.phi_r[0]).validate()?;
        Ok(())
    }

    fn trajectory_params_at(&self, start: [f64; 2], attitude_start: f64) -> TrajectoryParams {
        TrajectoryParams {
            zeta: self.zeta,
            t_max: self.t_max,
            attitude_peak: self.attitude_peak,
            attitude_start,
            start,
        }
    }

    /// The load of the run in direction `phi_r`.
    pub fn load_params(&self, phi_r: f64) -> LoadParams {
        LoadParams {
            xi: self.xi,
            profile: self.profile,
            phi_r,
        }
    }
}

/// The bodies' numbers with the build's rule and wording (`FILE: body.NAME: mass must
/// be > 0`), so that `validate` names the file and entry as the build does.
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

/// [main, 3π/2] without a duplicate.
pub fn directions(main: f64) -> Vec<f64> {
    let mut v = vec![main];
    if (main - PRINTED_PHI_R).abs() > 1e-12 {
        v.push(PRINTED_PHI_R);
    }
    v
}

/// "Model 1" … "Model N", "Model F" for `model_1` … `model_n`, `model_f` (the names
/// of the paper's Table 1, and ours); any other name (`model_n_link`, `model_light`)
/// is kept as it is.
pub fn display_name(variant: &str) -> String {
    match variant.strip_prefix("model_") {
        Some(s @ ("1" | "2" | "3" | "n" | "f")) => format!("Model {}", s.to_uppercase()),
        _ => variant.to_string(),
    }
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

/// Progress of [`compute`] and [`write_outputs`], for a progress bar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress<'a> {
    /// A new stage with this many steps begins.
    Stage { name: &'a str, steps: u64 },
    /// One step of the current stage is done.
    Step,
}

/// The Section 5.1 comparison: the reference's tip against the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicCheck {
    /// The reference's tip (x, y) and attitude (angle of bottom→tip, from θ_tip0), per sample.
    pub calculated: Vec<[f64; 3]>,
    /// calculated − planned, x and y (m).
    pub error_x: Vec<f64>,
    pub error_y: Vec<f64>,
    pub stats_x: ErrorStats,
    pub stats_y: ErrorStats,
    /// max |θ_calc − θ_plan| (rad).
    pub max_attitude_error: f64,
    /// max |v_tip,ref − v_plan| (m/s) and |a_tip,ref − a_plan| (m/s²), components.
    pub max_velocity_error: f64,
    pub max_acceleration_error: f64,
    /// max over samples of |generated tip pose − plan| after the IK (m or rad).
    pub max_ik_residual: f64,
}

/// One variant's estimates over a dynamic run.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantRun {
    pub name: String,
    /// The Table 1 name ("Model 1" …).
    pub label: String,
    pub estimates: Vec<Estimate>,
    /// estimate − truth for [F_vehicle, F_buck,x0, F_buck,y0] (N).
    pub errors: Vec<[f64; 3]>,
    pub stats: [ErrorStats; 3],
}

/// One dynamic run (one load direction).
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicRun {
    pub phi_r: f64,
    /// Applied force: signed magnitude F(t), F_buck,x0, F_buck,y0 (N).
    pub applied: Vec<[f64; 3]>,
    /// Reference driving forces: F_vehicle, F_lift, F_tilt (N).
    pub reference: Vec<[f64; 3]>,
    pub variants: Vec<VariantRun>,
    /// max over t of max(|F_vehicle,ref|, |F_buck|) (N).
    pub peak_force: f64,
}

/// One comparison of the paper's claim: Model N's error over another model's.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimRow {
    pub force: &'static str,
    pub against: String,
    pub ratio_avg: f64,
    pub ratio_max: f64,
    pub limit: f64,
    /// False when the force component is identically zero in this run (e.g. F_buck,x0
    /// for φ_R = 3π/2): every model then gets it right to rounding and the ratio is noise.
    pub meaningful: bool,
}

impl ClaimRow {
    /// Both ratios within the limit (NaN fails).
    pub fn met(&self) -> bool {
        self.ratio_avg <= self.limit && self.ratio_max <= self.limit
    }
}

/// The paper's claim on one run: rows for F_vehicle (≤ 20 %) and F_buck,x0/y0 (≤ 10 %)
/// against each of Models 1–3.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClaimCheck {
    pub rows: Vec<ClaimRow>,
}

impl ClaimCheck {
    /// The F_vehicle claim holds against every model.
    pub fn vehicle_met(&self) -> bool {
        self.rows.iter().filter(|r| r.force == "F_vehicle").all(ClaimRow::met)
    }
    /// The bucket-force claim holds against every model, over the meaningful components.
    pub fn bucket_met(&self) -> bool {
        self.rows
            .iter()
            .filter(|r| r.force != "F_vehicle" && r.meaningful)
            .all(ClaimRow::met)
    }
}

impl DynamicRun {
    /// The Table 1 rows: (label, [F_vehicle, F_buck,x0, F_buck,y0] stats) per variant.
    pub fn table1(&self) -> Vec<(&str, [ErrorStats; 3])> {
        self.variants.iter().map(|v| (v.label.as_str(), v.stats)).collect()
    }

    pub fn variant(&self, name: &str) -> Option<&VariantRun> {
        self.variants.iter().find(|v| v.name == name)
    }

    /// The paper's claim, or why it cannot be checked (a variant not in the run).
    pub fn claim_check(&self) -> Result<ClaimCheck, String> {
        let need = ["model_1", "model_2", "model_3", "model_n"];
        let missing: Vec<&str> = need.iter().copied().filter(|n| self.variant(n).is_none()).collect();
        if !missing.is_empty() {
            return Err(format!("needs variants {need:?}; not in this run: {missing:?}"));
        }
        let n = self.variant("model_n").expect("checked above");
        let mut rows = Vec::new();
        for (k, force) in crate::report::TABLE1_FORCES.iter().enumerate() {
            let limit = if k == 0 { CLAIM_VEHICLE } else { CLAIM_BUCKET };
            let meaningful =
                k == 0 || self.applied.iter().map(|a| a[k].abs()).fold(0.0, f64::max) > 1e-9 * self.peak_force;
            for other in &need[..3] {
                let o = self.variant(other).expect("checked above");
                rows.push(ClaimRow {
                    force,
                    against: o.label.clone(),
                    ratio_avg: n.stats[k].avg / o.stats[k].avg,
                    ratio_max: n.stats[k].max / o.stats[k].max,
                    limit,
                    meaningful,
                });
            }
        }
        Ok(ClaimCheck { rows })
    }
}

/// The selected variant with its Table 1 label and spec title.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantInfo {
    pub name: String,
    pub label: String,
    pub title: String,
}

/// Everything the validation run computed.
#[derive(Debug, Clone)]
pub struct Validation {
    pub spec_path: PathBuf,
    pub linkage: String,
    pub config: ValidationConfig,
    /// The planned path (start = the dig pose).
    pub plan: TrajectoryParams,
    pub reference_drive: Vector3<f64>,
    pub reference_joint: Vector3<f64>,
    pub strokes: Vec<Stroke>,
    pub variants: Vec<VariantInfo>,
    /// Names of the joint coordinates and drive cylinders (for labels), from the spec.
    pub joint_names: [String; 3],
    pub cylinder_names: [String; 2],
    /// The spec's load point R (markers.load) and tip marker.
    pub load_point: String,
    pub tip_point: String,
    pub motion: Vec<IkSample>,
    pub kinematics: KinematicCheck,
    pub runs: Vec<DynamicRun>,
}

impl Validation {
    /// Per cylinder: (min, max) length used over the path (m).
    pub fn stroke_use(&self) -> Vec<(f64, f64)> {
        (0..self.strokes.len())
            .map(|i| {
                self.motion
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                        (lo.min(s.drive.q[i + 1]), hi.max(s.drive.q[i + 1]))
                    })
            })
            .collect()
    }
}

fn selected_variants(setup: &Setup, names: &[String]) -> Result<Vec<&'static dyn Variant>, ValidationError> {
    let all = setup.linkage.variants();
    if names.is_empty() {
        return all.iter().map(|v| setup.variant_for_run(*v)).collect();
    }
    names
        .iter()
        .map(|n| {
            let v = all
                .iter()
                .copied()
                .find(|v| v.name() == n)
                .ok_or_else(|| ValidationError::UnknownVariant {
                    given: n.clone(),
                    linkage: setup.linkage.name().to_string(),
                    available: all.iter().map(|v| v.name()).collect::<Vec<_>>().join(", "),
                })?;
            setup.variant_for_run(v)
        })
        .collect()
}

fn to_sample(s: &IkSample) -> DriveSample {
    DriveSample {
        q: s.drive.q.into(),
        qd: s.drive.qd.into(),
        qdd: s.drive.qdd.into(),
    }
}

/// The whole validation computation (IK, kinematic and dynamic validation, every
/// selected variant, every load direction), without writing anything.
pub fn compute(
    setup: &Setup,
    config: &ValidationConfig,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Validation, ValidationError> {
    config.validate()?;
    let variants = selected_variants(setup, &config.variants)?;
    let spec = &setup.spec;
    let tip_name = spec.markers.tip.as_str();
    let bottom_name = spec.markers.bottom.as_str();
    let load_name = spec
        .markers
        .load
        .as_deref()
        .ok_or_else(|| ValidationError::Parameter("the spec's [markers] has no `load` point R".into()))?;

    // 1. Plan and inverse kinematics.
    let ikin = InverseKinematics::new(setup.linkage, spec)?;
    let plan = ikin.plan(config.zeta, config.t_max, config.attitude_peak);
    plan.validate()?;
    let times = sample_times(config.t_max, config.samples);
    let n = times.len() as u64;
    progress(Progress::Stage {
        name: "inverse kinematics",
        steps: n,
    });
    let motion = ikin.solve_path(&plan, &times, || progress(Progress::Step))?;

    // 2. Kinematic validation: reference driven by the IK drive motion, no load.
    progress(Progress::Stage {
        name: "kinematic validation (reference)",
        steps: n,
    });
    let kinematics = kinematic_check(setup, &motion, tip_name, bottom_name, &plan, progress)?;

    // 3. Dynamic validation, one run per load direction.
    let mut runs = Vec::with_capacity(config.phi_r.len());
    for &phi_r in &config.phi_r {
        let name = format!("dynamic run, φ_R = {:.1}°", phi_r.to_degrees());
        progress(Progress::Stage { name: &name, steps: n });
        runs.push(dynamic_run(
            setup, config, &variants, &motion, load_name, phi_r, progress,
        )?);
    }

    let coord = |i: usize| {
        spec.coordinates
            .joint
            .get(i)
            .map_or(format!("q{i}"), |c| c.name.clone())
    };
    let cyl = |i: usize| {
        spec.drive_cylinders()
            .get(i)
            .map_or(format!("cyl{i}"), |c| c.name.clone())
    };
    Ok(Validation {
        spec_path: setup.spec_path.clone(),
        linkage: setup.linkage.name().to_string(),
        config: with_params_source(config, setup),
        plan,
        reference_drive: ikin.reference_drive(),
        reference_joint: ikin.reference_joint(),
        strokes: ikin.strokes().to_vec(),
        variants: variants
            .iter()
            .map(|v| VariantInfo {
                name: v.name().to_string(),
                label: display_name(v.name()),
                title: setup.variant_title(v.name()).to_string(),
            })
            .collect(),
        joint_names: [coord(0), coord(1), coord(2)],
        cylinder_names: [cyl(0), cyl(1)],
        load_point: load_name.to_string(),
        tip_point: tip_name.to_string(),
        motion,
        kinematics,
        runs,
    })
}

/// The run's configuration as reported: it names the params file, if one is applied.
fn with_params_source(config: &ValidationConfig, setup: &Setup) -> ValidationConfig {
    let mut c = config.clone();
    if let Some(p) = &setup.params {
        c.sources.params = format!("`{}` over the spec (--params)", p.path.display());
    }
    c
}

fn reference_err(stage: &str) -> impl Fn(ReferenceError) -> ValidationError + '_ {
    move |source| ValidationError::Reference {
        stage: stage.to_string(),
        source,
    }
}

fn kinematic_check(
    setup: &Setup,
    motion: &[IkSample],
    tip_name: &str,
    bottom_name: &str,
    plan: &TrajectoryParams,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<KinematicCheck, ValidationError> {
    let rm = &setup.reference;
    let stage = "kinematic validation";
    let unknown = |p: &str| ValidationError::Parameter(format!("the reference model has no point `{p}`"));
    let angle = |c: &crate::reference::Configuration| -> Result<f64, ValidationError> {
        let tip = rm.point_position(c, tip_name).ok_or_else(|| unknown(tip_name))?;
        let bot = rm.point_position(c, bottom_name).ok_or_else(|| unknown(bottom_name))?;
        let d = tip - bot;
        Ok(d.y.atan2(d.x))
    };
    let angle_ref = angle(&rm.reference_configuration())?;
    let no_load = rm.no_load();
    let mut guess = None;
    let mut out = KinematicCheck {
        calculated: Vec::with_capacity(motion.len()),
        error_x: Vec::with_capacity(motion.len()),
        error_y: Vec::with_capacity(motion.len()),
        stats_x: ErrorStats::new(f64::NAN, f64::NAN),
        stats_y: ErrorStats::new(f64::NAN, f64::NAN),
        max_attitude_error: 0.0,
        max_velocity_error: 0.0,
        max_acceleration_error: 0.0,
        max_ik_residual: 0.0,
    };
    let tau = std::f64::consts::TAU;
    for s in motion {
        let r = rm
            .solve(s.t, &to_sample(s), &no_load, 0.0, guess.as_ref())
            .map_err(reference_err(stage))?;
        let p = rm
            .point_position(&r.config, tip_name)
            .ok_or_else(|| unknown(tip_name))?;
        let v = rm.point_velocity(&r, tip_name).ok_or_else(|| unknown(tip_name))?;
        let a = rm.point_acceleration(&r, tip_name).ok_or_else(|| unknown(tip_name))?;
        let mut dth = angle(&r.config)? - angle_ref;
        dth -= tau * (dth / tau).round();
        let att = plan.attitude_start + dth;
        let tg = &s.target;
        out.calculated.push([p.x, p.y, att]);
        out.error_x.push(p.x - tg.pos[0]);
        out.error_y.push(p.y - tg.pos[1]);
        let mut datt = att - tg.attitude;
        datt -= tau * (datt / tau).round();
        out.max_attitude_error = out.max_attitude_error.max(datt.abs());
        for k in 0..2 {
            out.max_velocity_error = out.max_velocity_error.max((v[k] - tg.vel[k]).abs());
            out.max_acceleration_error = out.max_acceleration_error.max((a[k] - tg.acc[k]).abs());
        }
        let target = [tg.pos[0], tg.pos[1], tg.attitude];
        for (got, want) in s.tip.pose.iter().zip(target) {
            out.max_ik_residual = out.max_ik_residual.max((got - want).abs());
        }
        guess = Some(r.config);
        progress(Progress::Step);
    }
    out.stats_x = error_stats(&out.error_x);
    out.stats_y = error_stats(&out.error_y);
    Ok(out)
}

fn dynamic_run(
    setup: &Setup,
    config: &ValidationConfig,
    variants: &[&'static dyn Variant],
    motion: &[IkSample],
    load_name: &str,
    phi_r: f64,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<DynamicRun, ValidationError> {
    let rm = &setup.reference;
    let stage = format!("dynamic run, phi_R = {phi_r} rad");
    let lp = config.load_params(phi_r);
    let template: AppliedLoad = rm
        .load_at(load_name, Vector2::zeros())
        .ok_or_else(|| ValidationError::Parameter(format!("the reference model has no load point `{load_name}`")))?;
    let mut run = DynamicRun {
        phi_r,
        applied: Vec::with_capacity(motion.len()),
        reference: Vec::with_capacity(motion.len()),
        variants: variants
            .iter()
            .map(|v| VariantRun {
                name: v.name().to_string(),
                label: display_name(v.name()),
                estimates: Vec::with_capacity(motion.len()),
                errors: Vec::with_capacity(motion.len()),
                stats: [ErrorStats::new(f64::NAN, f64::NAN); 3],
            })
            .collect(),
        peak_force: 0.0,
    };
    let mut guess = None;
    for s in motion {
        let t = s.t;
        let mag = load_magnitude(&lp, t, config.t_max);
        let f = load_force(&lp, t, config.t_max);
        let load = AppliedLoad {
            force: Vector2::new(f[0], f[1]),
            ..template.clone()
        };
        let r = rm
            .solve(t, &to_sample(s), &load, config.phi0, guess.as_ref())
            .map_err(reference_err(&stage))?;
        let cyl = Vector2::new(r.f_cyl[0], r.f_cyl[1]);
        for (v, vr) in variants.iter().zip(run.variants.iter_mut()) {
            let e = v
                .phi_d2(&s.drive, &cyl, phi_r, config.phi0)
                .map_err(|source| ValidationError::Estimate {
                    variant: v.name().to_string(),
                    t,
                    source,
                })?;
            vr.errors
                .push([e.f_vehicle - r.f_vehicle, e.f_buck_x0 - f[0], e.f_buck_y0 - f[1]]);
            vr.estimates.push(e);
        }
        run.peak_force = run.peak_force.max(r.f_vehicle.abs()).max(mag.abs());
        run.applied.push([mag, f[0], f[1]]);
        run.reference.push([r.f_vehicle, r.f_cyl[0], r.f_cyl[1]]);
        guess = Some(r.config);
        progress(Progress::Step);
    }
    for vr in &mut run.variants {
        for k in 0..3 {
            let col: Vec<f64> = vr.errors.iter().map(|e| e[k]).collect();
            vr.stats[k] = error_stats(&col);
        }
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::{direction_tag, display_name};

    #[test]
    fn paper_names_only_for_the_papers_models() {
        assert_eq!(display_name("model_1"), "Model 1");
        assert_eq!(display_name("model_n"), "Model N");
        assert_eq!(display_name("model_f"), "Model F");
        // A user variant keeps its own name.
        assert_eq!(display_name("model_n_link"), "model_n_link");
        assert_eq!(display_name("model_light"), "model_light");
        assert_eq!(display_name("model_N"), "model_N");
        assert_eq!(display_name("model_"), "model_");
        assert_eq!(display_name("light"), "light");
    }

    #[test]
    fn direction_tags_are_file_names() {
        assert_eq!(direction_tag(4.0 * std::f64::consts::PI / 3.0), "phi_r_240deg");
        assert_eq!(direction_tag(4.0), "phi_r_229p18deg");
    }
}
