//! The validation computation: the plan and inverse kinematics, the kinematic check
//! against the reference simulator, and one dynamic run per load direction.

use std::path::PathBuf;

use nalgebra::{Vector2, Vector3};

use crate::reference::{AppliedLoad, DriveSample, ReferenceError};
use crate::report::{error_stats, ErrorStats};
use crate::runtime::{Estimate, Variant};
use crate::trajectory::{load_force, load_magnitude, sample_times, TrajectoryParams};

use super::claim::check_claims;
use super::ik::{IkSample, InverseKinematics, Stroke};
use super::{ClaimCheck, Setup, ValidationConfig, ValidationError};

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
    /// The spec's claims ([comparison]), checked by [`DynamicRun::claim_check`].
    pub claims: Vec<linkgen_spec::Claim>,
}

impl DynamicRun {
    /// The Table 1 rows: (label, [F_vehicle, F_buck,x0, F_buck,y0] stats) per variant.
    pub fn table1(&self) -> Vec<(&str, [ErrorStats; 3])> {
        self.variants.iter().map(|v| (v.label.as_str(), v.stats)).collect()
    }

    pub fn variant(&self, name: &str) -> Option<&VariantRun> {
        self.variants.iter().find(|v| v.name == name)
    }

    /// The spec's claims on this run, or why they cannot be checked.
    pub fn claim_check(&self) -> Result<ClaimCheck, String> {
        check_claims(self, &self.claims)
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
    /// The spec's exact variant (`[comparison] exact`), if it is among them.
    pub exact: Option<String>,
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

/// The run's configuration as reported: it names the params file, if one is applied.
fn with_params_source(config: &ValidationConfig, setup: &Setup) -> ValidationConfig {
    let mut c = config.clone();
    if let Some(p) = &setup.params {
        c.sources.params = format!("`{}` over the spec (--params)", p.path.display());
    }
    c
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
    let load_name = spec.load_marker();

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

    let (joint_names, cylinder_names) = label_names(spec);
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
                label: setup.variant_label(v.name()).to_string(),
                title: setup.variant_title(v.name()).to_string(),
            })
            .collect(),
        exact: spec
            .exact_variant()
            .filter(|e| variants.iter().any(|v| v.name() == *e))
            .map(str::to_string),
        joint_names,
        cylinder_names,
        load_point: load_name.to_string(),
        tip_point: tip_name.to_string(),
        motion,
        kinematics,
        runs,
    })
}

/// The joint coordinates' and drive cylinders' names from the spec, for labels.
fn label_names(spec: &linkgen_spec::Spec) -> ([String; 3], [String; 2]) {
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
    ([coord(0), coord(1), coord(2)], [cyl(0), cyl(1)])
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
                label: setup.variant_label(v.name()).to_string(),
                estimates: Vec::with_capacity(motion.len()),
                errors: Vec::with_capacity(motion.len()),
                stats: [ErrorStats::new(f64::NAN, f64::NAN); 3],
            })
            .collect(),
        peak_force: 0.0,
        claims: setup.spec.comparison.claims.clone(),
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
        // One kinematics pass for every variant on this row; a row the drive
        // chain cannot close falls back to each variant's own call, so the
        // error names that variant and the triangle as before.
        let mut estimated: Result<(), ValidationError> = Ok(());
        setup.linkage.with_drive_kinematics(&s.drive, &mut |kin| {
            for (v, vr) in variants.iter().zip(run.variants.iter_mut()) {
                let e = match kin {
                    Ok(k) => v.phi_d2_shared(k, &s.drive, &cyl, phi_r, config.phi0),
                    Err(_) => v.phi_d2(&s.drive, &cyl, phi_r, config.phi0),
                };
                let e = match e {
                    Ok(e) => e,
                    Err(source) => {
                        estimated = Err(ValidationError::Estimate {
                            variant: v.name().to_string(),
                            t,
                            source,
                        });
                        return;
                    }
                };
                vr.errors
                    .push([e.f_vehicle - r.f_vehicle, e.f_buck_x0 - f[0], e.f_buck_y0 - f[1]]);
                vr.estimates.push(e);
            }
        });
        estimated?;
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
