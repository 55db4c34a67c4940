//! The independent numeric reference simulator (the project's ADAMS stand-in).
//!
//! It reads only the linkage spec (`linkgen_spec`) and never the symbolic or
//! generated code. Every body gets absolute planar coordinates (x, y, θ) in
//! the ground frame O0; revolute pins, the prismatic travel and the drivers
//! (s_v(t), the cylinder pin-to-pin lengths l(t)) are algebraic constraints.
//! Position by Newton–Raphson, velocity from Φ_q q̇ = −Φ_t, acceleration from
//! Φ_q q̈ = γ, forces from M q̈ − F_ext = −Φ_qᵀ λ; massless cylinders.
//!
//! Sign conventions of the results:
//! - `f_vehicle`: the force along +axis (the prismatic joint's axis, +x0 in the
//!   default spec) that the ground/drive applies to the travelling body.
//! - `f_cyl[k]`: positive pushes the cylinder's pins apart (extending).
//! - `JointReaction::force`: the force `other` exerts on `body`, ground frame.

mod assembly;
mod constraints;
mod dynamics;
mod error;
mod planar;
mod topology;

#[cfg(test)]
mod tests;

use nalgebra::{DMatrix, DVector, Vector2};

pub use error::ReferenceError;
pub use topology::ReactionKind;

use assembly::{drive_of, factor, mode_sign, pivot_ratio, residual_norm, Lu, PIVOT_RATIO_MIN};
use constraints::{gamma, velocity_rhs, Constraint};
use planar::Attach;
use topology::Topology;

/// Drive position (s_v, l_lift, l_tilt) and its first and second time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveSample {
    pub q: [f64; 3],
    pub qd: [f64; 3],
    pub qdd: [f64; 3],
}

impl DriveSample {
    /// The mechanism held still at drive position `q`.
    pub fn still(q: [f64; 3]) -> Self {
        DriveSample {
            q,
            qd: [0.0; 3],
            qdd: [0.0; 3],
        }
    }
}

/// A force `force` (ground frame, N) acting at a point fixed on `body`; the
/// point is `point_ref`, in ground coordinates at the reference configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedLoad {
    pub body: String,
    pub point_ref: Vector2<f64>,
    pub force: Vector2<f64>,
}

/// x, y (of the com) and θ of one body, or their time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyCoords {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// The pose of every body, in the spec's body order.
#[derive(Debug, Clone, PartialEq)]
pub struct Configuration {
    pub bodies: Vec<BodyCoords>,
}

impl Configuration {
    fn from_flat(q: &[f64]) -> Self {
        Configuration {
            bodies: coords_from_flat(q),
        }
    }
    fn flat(&self) -> Vec<f64> {
        flat_from_coords(&self.bodies)
    }
}

fn coords_from_flat(q: &[f64]) -> Vec<BodyCoords> {
    q.chunks_exact(3)
        .map(|c| BodyCoords {
            x: c[0],
            y: c[1],
            theta: c[2],
        })
        .collect()
}

fn flat_from_coords(c: &[BodyCoords]) -> Vec<f64> {
    c.iter().flat_map(|b| [b.x, b.y, b.theta]).collect()
}

/// The reaction of one joint at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct JointReaction {
    /// The spec joint's name.
    pub joint: String,
    pub kind: ReactionKind,
    /// The body the reaction acts on, and the body exerting it (None = ground).
    pub body: String,
    pub other: Option<String>,
    /// Force on `body` by `other`, ground frame, N. For the prismatic joint
    /// only the component normal to the axis (the along-axis force is `f_vehicle`).
    pub force: Vector2<f64>,
    /// Where `force` acts (the pin; the com for the prismatic joint), ground frame.
    pub at: Vector2<f64>,
    /// Pure moment on `body` by `other`, N m (non-zero only for the prismatic joint).
    pub moment: f64,
}

/// Everything the reference solves at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSample {
    pub t: f64,
    pub drive: DriveSample,
    pub phi0: f64,
    pub config: Configuration,
    pub velocities: Vec<BodyCoords>,
    pub accelerations: Vec<BodyCoords>,
    /// Drive force on the travelling body along +axis, N.
    pub f_vehicle: f64,
    /// Cylinder forces in drive order, N; positive pushes the pins apart.
    pub f_cyl: [f64; 2],
    pub reactions: Vec<JointReaction>,
    /// The load point R in the ground frame.
    pub load_point: Vector2<f64>,
    pub kinetic_energy: f64,
    pub potential_energy: f64,
    /// F⃗_buck · v_R, W.
    pub load_power: f64,
    /// F_vehicle ṡ_v + Σ F_cyl l̇, W.
    pub drive_power: f64,
}

/// The planar multibody model of a spec, built once.
#[derive(Debug, Clone)]
pub struct ReferenceModel {
    topo: Topology,
    /// Sign of det Φ_q at the reference configuration: the assembly mode kept.
    mode: f64,
    q_ref: Vec<f64>,
    g: f64,
}

impl ReferenceModel {
    /// Builds the model; fails on unresolved names, a non-square constraint
    /// set, or a reference configuration where Φ_q is singular.
    pub fn new(spec: &linkgen_spec::Spec) -> Result<Self, ReferenceError> {
        let topo = topology::build(spec)?;
        let g = spec.gravity();
        if !g.is_finite() {
            return Err(ReferenceError::spec("gravity", "must be finite"));
        }
        let q_ref = topo.reference_q();
        let (_, lu) = factor(&topo, &q_ref);
        if pivot_ratio(&lu) < PIVOT_RATIO_MIN {
            return Err(ReferenceError::spec(
                "joint",
                "constraint Jacobian singular at the reference configuration",
            ));
        }
        let mode = mode_sign(&lu);
        Ok(ReferenceModel { topo, mode, q_ref, g })
    }

    pub fn body_names(&self) -> Vec<&str> {
        self.topo.bodies.iter().map(|b| b.name.as_str()).collect()
    }

    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.topo.body_index(name)
    }

    /// The cylinder names in drive order.
    pub fn cylinder_names(&self) -> [&str; 2] {
        [&self.topo.cylinder_names[0], &self.topo.cylinder_names[1]]
    }

    /// Total mass of all bodies, kg.
    pub fn total_mass(&self) -> f64 {
        self.topo.bodies.iter().map(|b| b.mass).sum()
    }

    pub fn gravity(&self) -> f64 {
        self.g
    }

    /// The spec's reference configuration (every θ = 0).
    pub fn reference_configuration(&self) -> Configuration {
        Configuration::from_flat(&self.q_ref)
    }

    /// The drive position (s_v, l_1, l_2) of the reference configuration.
    pub fn reference_drive(&self) -> [f64; 3] {
        drive_of(&self.topo, &self.q_ref)
    }

    /// The drive position a configuration realises.
    pub fn drive_of(&self, config: &Configuration) -> [f64; 3] {
        drive_of(&self.topo, &config.flat())
    }

    /// max |Φ| of a configuration at drive position `drive`, m (or rad).
    pub fn constraint_residual(&self, config: &Configuration, drive: [f64; 3]) -> f64 {
        residual_norm(&self.topo, &config.flat(), &drive)
    }

    /// A load `force` at the named point, on the body carrying it.
    pub fn load_at(&self, point: &str, force: Vector2<f64>) -> Option<AppliedLoad> {
        let p = self.topo.point(point)?;
        let body = &self.topo.bodies[p.at.body];
        Some(AppliedLoad {
            body: body.name.clone(),
            point_ref: body.com_ref + p.at.local,
            force,
        })
    }

    /// No load (a zero force at the first body's com).
    pub fn no_load(&self) -> AppliedLoad {
        let b = &self.topo.bodies[0];
        AppliedLoad {
            body: b.name.clone(),
            point_ref: b.com_ref,
            force: Vector2::zeros(),
        }
    }

    /// Pose at drive position (s_v, l_1, l_2) by Newton–Raphson from `guess`
    /// (None = reference configuration). Errors report t = 0.
    pub fn assemble(&self, drive: [f64; 3], guess: Option<&Configuration>) -> Result<Configuration, ReferenceError> {
        self.assemble_at(0.0, drive, guess)
    }

    /// As `assemble`, with the time `t` to report in errors.
    pub fn assemble_at(
        &self,
        t: f64,
        drive: [f64; 3],
        guess: Option<&Configuration>,
    ) -> Result<Configuration, ReferenceError> {
        let (q, _, _) = self.assemble_q(t, drive, guess)?;
        Ok(Configuration::from_flat(q.as_slice()))
    }

    fn assemble_q(
        &self,
        t: f64,
        drive: [f64; 3],
        guess: Option<&Configuration>,
    ) -> Result<(DVector<f64>, DMatrix<f64>, Lu), ReferenceError> {
        if !drive.iter().all(|x| x.is_finite()) {
            return Err(ReferenceError::NonFinite {
                t,
                what: "drive position",
            });
        }
        let start = match guess {
            Some(c) => {
                if c.bodies.len() != self.topo.bodies.len() {
                    return Err(ReferenceError::ConfigurationSize {
                        expected: self.topo.bodies.len(),
                        got: c.bodies.len(),
                    });
                }
                let q = c.flat();
                if !q.iter().all(|x| x.is_finite()) {
                    return Err(ReferenceError::NonFinite {
                        t,
                        what: "guess configuration",
                    });
                }
                q
            }
            None => self.q_ref.clone(),
        };
        let (q, jac, lu) = assembly::assemble(&self.topo, &drive, &start, self.mode).map_err(|f| {
            if f.mode_flip {
                ReferenceError::AssemblyMode { t, drive }
            } else {
                ReferenceError::NoAssembly {
                    t,
                    residual: f.residual,
                    drive,
                }
            }
        })?;
        if pivot_ratio(&lu) < PIVOT_RATIO_MIN {
            return Err(ReferenceError::Singular { t });
        }
        Ok((q, jac, lu))
    }

    fn resolve_load(&self, load: &AppliedLoad) -> Result<Attach, ReferenceError> {
        let body = self
            .topo
            .body_index(&load.body)
            .ok_or_else(|| ReferenceError::UnknownBody(load.body.clone()))?;
        Ok(Attach {
            body,
            local: load.point_ref - self.topo.bodies[body].com_ref,
        })
    }

    /// Full inverse-dynamics solve at one instant.
    pub fn solve(
        &self,
        t: f64,
        drive: &DriveSample,
        load: &AppliedLoad,
        phi0: f64,
        guess: Option<&Configuration>,
    ) -> Result<ReferenceSample, ReferenceError> {
        check_inputs(t, drive, load, phi0)?;
        let at = self.resolve_load(load)?;
        let (q, jac, lu) = self.assemble_q(t, drive.q, guess)?;
        let n = q.len();
        let cs = &self.topo.constraints;
        let singular = || ReferenceError::Singular { t };

        let mut rhs = DVector::zeros(n);
        velocity_rhs(cs, &drive.qd, &mut rhs);
        let v = lu.solve(&rhs).ok_or_else(singular)?;
        gamma(cs, q.as_slice(), v.as_slice(), &drive.qdd, &mut rhs);
        let a = lu.solve(&rhs).ok_or_else(singular)?;

        let gvec = dynamics::gravity(self.g, phi0);
        let f_ext = dynamics::applied_forces(&self.topo, q.as_slice(), gvec, (&at, load.force));
        let lambda = dynamics::multipliers(&jac, &(f_ext - dynamics::mass_times(&self.topo, a.as_slice())))
            .ok_or_else(singular)?;

        let sample = self.assemble_sample(t, drive, phi0, &q, &v, &a, &lambda, (&at, load.force), gvec);
        if sample_is_finite(&sample) {
            Ok(sample)
        } else {
            Err(ReferenceError::NonFinite { t, what: "result" })
        }
    }

    /// Packs the solved state into a sample: drive forces are −λ of their
    /// driver rows (the constraint force −Φ_qᵀλ pushes the `to` pin along
    /// +e for λ < 0), reactions −λ of the joint rows.
    #[allow(clippy::too_many_arguments)]
    fn assemble_sample(
        &self,
        t: f64,
        drive: &DriveSample,
        phi0: f64,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a: &DVector<f64>,
        lambda: &DVector<f64>,
        load: (&Attach, Vector2<f64>),
        gvec: Vector2<f64>,
    ) -> ReferenceSample {
        let (q, v, a) = (q.as_slice(), v.as_slice(), a.as_slice());
        let f_vehicle = -lambda[self.topo.travel_row];
        let f_cyl = [-lambda[self.topo.cylinder_rows[0]], -lambda[self.topo.cylinder_rows[1]]];
        let drive_power = f_vehicle * drive.qd[0] + f_cyl[0] * drive.qd[1] + f_cyl[1] * drive.qd[2];
        let (at, force) = load;
        ReferenceSample {
            t,
            drive: *drive,
            phi0,
            config: Configuration::from_flat(q),
            velocities: coords_from_flat(v),
            accelerations: coords_from_flat(a),
            f_vehicle,
            f_cyl,
            reactions: self.reactions(q, lambda),
            load_point: planar::position(q, at),
            kinetic_energy: dynamics::kinetic_energy(&self.topo, v),
            potential_energy: dynamics::potential_energy(&self.topo, q, gvec),
            load_power: force.dot(&planar::velocity(q, v, at)),
            drive_power,
        }
    }

    /// Joint reactions from λ. A revolute row pair Φ = p_body − p_other puts
    /// −λ on `body`; the prismatic lock rows (θ, n·r) put the moment −λ_θ and
    /// the normal force −λ_n n on the travelling body.
    fn reactions(&self, q: &[f64], lambda: &DVector<f64>) -> Vec<JointReaction> {
        self.topo
            .joints
            .iter()
            .map(|j| {
                let (l0, l1) = (lambda[j.row], lambda[j.row + 1]);
                let name = |i: usize| self.topo.bodies[i].name.clone();
                let (force, at, moment) = match &self.topo.constraints[j.constraint] {
                    Constraint::Revolute { a, .. } => (Vector2::new(-l0, -l1), planar::position(q, a), 0.0),
                    Constraint::Lock { body, normal, .. } => (-l1 * normal, planar::com(q, *body), -l0),
                    // JointRows only ever points at the two blocks above.
                    Constraint::Travel { .. } | Constraint::Cylinder { .. } => {
                        (Vector2::zeros(), Vector2::zeros(), 0.0)
                    }
                };
                JointReaction {
                    joint: j.name.clone(),
                    kind: j.kind,
                    body: name(j.body),
                    other: j.other.map(name),
                    force,
                    at,
                    moment,
                }
            })
            .collect()
    }

    /// Runs `solve` over a sequence of instants, warm-starting each step from
    /// the previous one; stops at the first failing step (its error names the time).
    pub fn simulate(
        &self,
        samples: impl Iterator<Item = (f64, DriveSample, AppliedLoad)>,
        phi0: f64,
    ) -> Result<Vec<ReferenceSample>, ReferenceError> {
        let mut out: Vec<ReferenceSample> = Vec::with_capacity(samples.size_hint().0);
        for (t, drive, load) in samples {
            let s = self.solve(t, &drive, &load, phi0, out.last().map(|s| &s.config))?;
            out.push(s);
        }
        Ok(out)
    }

    /// Position of a named point in the ground frame for a configuration.
    pub fn point_position(&self, config: &Configuration, point: &str) -> Option<Vector2<f64>> {
        let p = self.topo.point(point)?;
        let q = self.checked_flat(&config.bodies)?;
        Some(planar::position(&q, &p.at))
    }

    /// Velocity of a named point, from a solved sample.
    pub fn point_velocity(&self, sample: &ReferenceSample, point: &str) -> Option<Vector2<f64>> {
        let p = self.topo.point(point)?;
        let q = self.checked_flat(&sample.config.bodies)?;
        let v = self.checked_flat(&sample.velocities)?;
        Some(planar::velocity(&q, &v, &p.at))
    }

    /// Acceleration of a named point, from a solved sample.
    pub fn point_acceleration(&self, sample: &ReferenceSample, point: &str) -> Option<Vector2<f64>> {
        let p = self.topo.point(point)?;
        let q = self.checked_flat(&sample.config.bodies)?;
        let v = self.checked_flat(&sample.velocities)?;
        let a = self.checked_flat(&sample.accelerations)?;
        Some(planar::acceleration(&q, &v, &a, &p.at))
    }

    /// Flat coordinates, or None when the body count does not match the model.
    fn checked_flat(&self, c: &[BodyCoords]) -> Option<Vec<f64>> {
        (c.len() == self.topo.bodies.len()).then(|| flat_from_coords(c))
    }
}

fn check_inputs(t: f64, drive: &DriveSample, load: &AppliedLoad, phi0: f64) -> Result<(), ReferenceError> {
    let t_ok = if t.is_finite() { t } else { 0.0 };
    let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
    if !t.is_finite() {
        return Err(ReferenceError::NonFinite { t: t_ok, what: "time" });
    }
    if !(finite(&drive.q) && finite(&drive.qd) && finite(&drive.qdd)) {
        return Err(ReferenceError::NonFinite {
            t,
            what: "drive sample",
        });
    }
    if !(finite(load.point_ref.as_slice()) && finite(load.force.as_slice())) {
        return Err(ReferenceError::NonFinite { t, what: "load" });
    }
    if !phi0.is_finite() {
        return Err(ReferenceError::NonFinite {
            t,
            what: "ground pitch phi0",
        });
    }
    Ok(())
}

fn sample_is_finite(s: &ReferenceSample) -> bool {
    let coords = s
        .config
        .bodies
        .iter()
        .chain(&s.velocities)
        .chain(&s.accelerations)
        .all(|b| b.x.is_finite() && b.y.is_finite() && b.theta.is_finite());
    let reactions = s
        .reactions
        .iter()
        .all(|r| r.force.iter().all(|x| x.is_finite()) && r.moment.is_finite());
    let scalars = [
        s.f_vehicle,
        s.f_cyl[0],
        s.f_cyl[1],
        s.kinetic_energy,
        s.potential_energy,
        s.load_power,
        s.drive_power,
    ];
    coords && reactions && scalars.iter().all(|x| x.is_finite()) && s.load_point.iter().all(|x| x.is_finite())
}
