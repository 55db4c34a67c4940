//! Inverse kinematics of the validation run (Section 5.1): the planned tip pose
//! (x, y, attitude) of Eq. 44 with its rates → joint motion (s_v, θ2, θ3) → drive
//! motion (s_v, l_lift, l_tilt), the "inverse solution of the kinematic model
//! (Equations (6), (7), and (14))" of the paper.
//!
//! # Method
//!
//! - **Position.** Newton on the generated `tip().pose` (x, y, attitude) with its
//!   Jacobian J = ∂pose/∂(s_v, θ2, θ3), warm-started at each sample from the previous
//!   sample's joint position. The first sample starts from the reference configuration (the dig pose, s_v = 0),
//!   whose joint angles come from `phi_k2` at the reference drive position, i.e. the
//!   cylinders' pin-to-pin distances in the spec. Newton stops when every component of
//!   the pose residual is ≤ [`POSE_TOL`]. The attitude residual is wrapped to (−π, π].
//! - **Velocity.** q̇ = J⁻¹ ṗ_plan.
//! - **Acceleration.** The tip's acceleration is J q̈ + b(q, q̇); b is read from `tip`
//!   evaluated with the true q̇ and q̈ = 0, so q̈ = J⁻¹ (p̈_plan − b).
//! - **Drive.** `drive_from_joint` gives the cylinder lengths and their exact first
//!   and second time derivatives from (q, q̇, q̈).
//!
//! Each sample's cylinder lengths are checked against the spec's `stroke` ranges;
//! leaving one is an error naming the cylinder, the time, the length and the range.
//! Only the samples are checked, not the motion between them. Nothing is clipped or
//! rescaled: the paper's path parameters are used as given.

use nalgebra::{Matrix3, Vector3};

use crate::runtime::{DriveMotion, EvalError, JointMotion, Linkage, TipState};
use crate::trajectory::{tip_target, TipTarget, TrajectoryParams};

/// Newton's stopping tolerance on each pose component (m for x, y; rad for the attitude).
pub const POSE_TOL: f64 = 1e-13;
/// Newton iterations allowed per sample.
pub const MAX_ITER: usize = 30;

/// A cylinder's pin-to-pin length range from the spec, m.
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    pub cylinder: String,
    pub min: f64,
    pub max: f64,
}

/// Why the inverse kinematics has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The planned path needs a cylinder length outside the cylinder's stroke.
    #[error(
        "the planned tip path leaves the {cylinder} cylinder's stroke at t = {t:.4} s: it needs \
         l_{cylinder} = {length:.4} m, outside [{min}, {max}] m"
    )]
    StrokeExceeded {
        cylinder: String,
        t: f64,
        length: f64,
        min: f64,
        max: f64,
    },
    /// Newton did not reach the planned pose.
    #[error(
        "t = {t:.4} s: Newton did not reach the planned tip pose in {MAX_ITER} iterations \
         (residual {residual:.3e})"
    )]
    NoConvergence { t: f64, residual: f64 },
    /// The tip Jacobian is singular (or not finite).
    #[error("t = {t:.4} s: the tip Jacobian d(x, y, attitude)/d(s_v, theta2, theta3) is singular")]
    Singular { t: f64 },
    /// A generated kinematics function has no value (e.g. a triangle of the
    /// linkage cannot close at the joint position the path needs).
    #[error("t = {t:.4} s: {source}")]
    Eval {
        t: f64,
        #[source]
        source: EvalError,
    },
    /// The spec lacks what the inverse kinematics needs.
    #[error("spec: {0}")]
    Spec(String),
}

/// One solved sample of the inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSample {
    pub t: f64,
    /// The planned tip state (Eq. 44).
    pub target: TipTarget,
    /// Joint motion (s_v, θ2, θ3) with rates.
    pub joint: JointMotion,
    /// Drive motion (s_v, l_lift, l_tilt) with rates: the input of the reference.
    pub drive: DriveMotion,
    /// The generated tip state at the solution (pose, rates and accelerations).
    pub tip: TipState,
    /// Newton iterations used.
    pub iterations: usize,
}

/// The inverse kinematics of one linkage, with its reference configuration and strokes.
pub struct InverseKinematics<'a> {
    linkage: &'a dyn Linkage,
    reference_drive: Vector3<f64>,
    reference_joint: Vector3<f64>,
    dig_pose: Vector3<f64>,
    strokes: Vec<Stroke>,
}

impl std::fmt::Debug for InverseKinematics<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InverseKinematics")
            .field("linkage", &self.linkage.name())
            .field("reference_drive", &self.reference_drive)
            .field("reference_joint", &self.reference_joint)
            .field("dig_pose", &self.dig_pose)
            .field("strokes", &self.strokes)
            .finish()
    }
}

/// The drive position of the spec's reference configuration: s_v = 0 and each drive
/// cylinder's pin-to-pin distance at the spec's point coordinates.
pub fn reference_drive(spec: &linkgen_spec::Spec) -> Result<Vector3<f64>, IkError> {
    let cyls = spec.drive_cylinders();
    if cyls.len() != 2 {
        return Err(IkError::Spec(format!(
            "the drive space needs 2 cylinders after the travel, found {}",
            cyls.len()
        )));
    }
    let mut d = Vector3::zeros();
    for (i, c) in cyls.iter().enumerate() {
        let at = |name: &str| {
            spec.point(name)
                .map(|p| p.at)
                .ok_or_else(|| IkError::Spec(format!("cylinder {}: unknown point {name}", c.name)))
        };
        let (a, b) = (at(&c.from)?, at(&c.to)?);
        d[i + 1] = (b[0] - a[0]).hypot(b[1] - a[1]);
    }
    Ok(d)
}

/// The drive cylinders' strokes, in drive order.
pub fn strokes(spec: &linkgen_spec::Spec) -> Vec<Stroke> {
    spec.drive_cylinders()
        .iter()
        .map(|c| Stroke {
            cylinder: c.name.clone(),
            min: c.stroke[0],
            max: c.stroke[1],
        })
        .collect()
}

fn still(q: Vector3<f64>) -> JointMotion {
    JointMotion {
        q,
        qd: Vector3::zeros(),
        qdd: Vector3::zeros(),
    }
}

/// x − y for poses, with the attitude difference wrapped to (−π, π].
fn pose_residual(target: &Vector3<f64>, pose: &Vector3<f64>) -> Vector3<f64> {
    let mut r = target - pose;
    let tau = std::f64::consts::TAU;
    r[2] -= tau * (r[2] / tau).round();
    r
}

fn solve3(j: &Matrix3<f64>, b: &Vector3<f64>) -> Option<Vector3<f64>> {
    let x = j.lu().solve(b)?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

impl<'a> InverseKinematics<'a> {
    /// The inverse kinematics of `linkage`, whose reference configuration and strokes
    /// are read from `spec` (the spec it was generated from).
    pub fn new(linkage: &'a dyn Linkage, spec: &linkgen_spec::Spec) -> Result<Self, IkError> {
        let reference_drive = reference_drive(spec)?;
        let strokes = strokes(spec);
        let at0 = |source| IkError::Eval { t: 0.0, source };
        let m = DriveMotion {
            q: reference_drive,
            qd: Vector3::zeros(),
            qdd: Vector3::zeros(),
        };
        let reference_joint = linkage.phi_k2(&m).map_err(at0)?.q;
        let dig_pose = linkage.tip(&still(reference_joint)).map_err(at0)?.pose;
        Ok(InverseKinematics {
            linkage,
            reference_drive,
            reference_joint,
            dig_pose,
            strokes,
        })
    }

    pub fn linkage(&self) -> &'a dyn Linkage {
        self.linkage
    }

    /// (s_v, l_lift, l_tilt) at the reference configuration (the dig pose), m.
    pub fn reference_drive(&self) -> Vector3<f64> {
        self.reference_drive
    }

    /// (s_v, θ2, θ3) at the reference configuration, from `phi_k2`.
    pub fn reference_joint(&self) -> Vector3<f64> {
        self.reference_joint
    }

    /// The tip pose (x, y, attitude) at the dig pose: the cardioid's start point
    /// (x0, y0) and θ_tip0.
    pub fn dig_pose(&self) -> Vector3<f64> {
        self.dig_pose
    }

    pub fn strokes(&self) -> &[Stroke] {
        &self.strokes
    }

    /// The planned path of Eq. 44 with the paper's free parameters ζ, t_max, θ_tip1 and
    /// its start at the dig pose: (x0, y0) = the tip there, θ_tip0 = the attitude there.
    pub fn plan(&self, zeta: f64, t_max: f64, attitude_peak: f64) -> TrajectoryParams {
        TrajectoryParams {
            zeta,
            t_max,
            attitude_peak,
            attitude_start: self.dig_pose[2],
            start: [self.dig_pose[0], self.dig_pose[1]],
        }
    }

    /// Newton on the tip pose from `guess`; returns q, the tip state there (with zero
    /// rates) and the iteration count.
    fn position(
        &self,
        t: f64,
        target: &Vector3<f64>,
        guess: Vector3<f64>,
    ) -> Result<(Vector3<f64>, TipState, usize), IkError> {
        let eval = |source| IkError::Eval { t, source };
        let mut q = guess;
        let mut residual = f64::INFINITY;
        for it in 0..=MAX_ITER {
            let ts = self.linkage.tip(&still(q)).map_err(eval)?;
            let r = pose_residual(target, &ts.pose);
            residual = r.amax();
            if !residual.is_finite() {
                break;
            }
            if residual <= POSE_TOL {
                return Ok((q, ts, it));
            }
            if it == MAX_ITER {
                break;
            }
            q += solve3(&ts.jacobian, &r).ok_or(IkError::Singular { t })?;
        }
        Err(IkError::NoConvergence { t, residual })
    }

    /// The joint and drive motion realising the planned tip state `target`, Newton
    /// started from joint position `guess`. Checks the strokes.
    pub fn solve_target(&self, target: &TipTarget, guess: Vector3<f64>) -> Result<IkSample, IkError> {
        let t = target.t;
        let eval = |source| IkError::Eval { t, source };
        let pose = Vector3::new(target.pos[0], target.pos[1], target.attitude);
        let vel = Vector3::new(target.vel[0], target.vel[1], target.attitude_rate);
        let acc = Vector3::new(target.acc[0], target.acc[1], target.attitude_acc);
        let (q, at_q, iterations) = self.position(t, &pose, guess)?;
        let jac = at_q.jacobian;
        let qd = solve3(&jac, &vel).ok_or(IkError::Singular { t })?;
        // The bias b(q, q̇) with q̈ = 0: then tip().acc = J·0 + b.
        let bias = self
            .linkage
            .tip(&JointMotion {
                q,
                qd,
                qdd: Vector3::zeros(),
            })
            .map_err(eval)?
            .bias;
        let qdd = solve3(&jac, &(acc - bias)).ok_or(IkError::Singular { t })?;
        let joint = JointMotion { q, qd, qdd };
        let tip = self.linkage.tip(&joint).map_err(eval)?;
        let drive = self.linkage.drive_from_joint(&joint).map_err(eval)?;
        self.check_strokes(t, &drive)?;
        Ok(IkSample {
            t,
            target: *target,
            joint,
            drive,
            tip,
            iterations,
        })
    }

    fn check_strokes(&self, t: f64, drive: &DriveMotion) -> Result<(), IkError> {
        for (i, s) in self.strokes.iter().enumerate() {
            let length = drive.q[i + 1];
            // NaN fails both comparisons: reported, never accepted.
            if !(length >= s.min && length <= s.max) {
                return Err(IkError::StrokeExceeded {
                    cylinder: s.cylinder.clone(),
                    t,
                    length,
                    min: s.min,
                    max: s.max,
                });
            }
        }
        Ok(())
    }

    /// The planned state at time `t` solved from `guess` (see [`Self::solve_target`]).
    pub fn solve_at(&self, plan: &TrajectoryParams, t: f64, guess: Vector3<f64>) -> Result<IkSample, IkError> {
        self.solve_target(&tip_target(plan, t), guess)
    }

    /// The whole path at `times` (in increasing order), each sample's Newton started
    /// from the previous sample's joint position, the first from the reference
    /// configuration. `step` is called after each solved sample.
    pub fn solve_path(
        &self,
        plan: &TrajectoryParams,
        times: &[f64],
        mut step: impl FnMut(),
    ) -> Result<Vec<IkSample>, IkError> {
        let mut out: Vec<IkSample> = Vec::with_capacity(times.len());
        for &t in times {
            let guess = out.last().map_or(self.reference_joint, |prev| prev.joint.q);
            out.push(self.solve_at(plan, t, guess)?);
            step();
        }
        Ok(out)
    }
}
