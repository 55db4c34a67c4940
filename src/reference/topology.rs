//! Builds the planar multibody model from a linkage spec: bodies with their
//! inertia, named points resolved to (body, offset from the com), and the
//! constraint blocks in row order (revolutes, prismatic locks, travel driver,
//! cylinder drivers). It knows no body or point names beyond what the spec says.

use linkgen_spec::{JointKind, Spec};
use nalgebra::Vector2;

use super::constraints::Constraint;
use super::error::ReferenceError;
use super::planar::Attach;

/// A rigid body's inertia and reference pose (θ = 0 at the reference configuration).
#[derive(Debug, Clone)]
pub struct BodyData {
    pub name: String,
    pub mass: f64,
    pub izz: f64,
    pub com_ref: Vector2<f64>,
}

/// A named spec point fixed on its (first) carrying body.
#[derive(Debug, Clone)]
pub struct NamedPoint {
    pub name: String,
    pub at: Attach,
}

/// What kind of joint a reaction belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReactionKind {
    /// A pin: a force, no moment.
    Revolute,
    /// The prismatic travel: a normal force and a moment (the along-axis
    /// force is the drive force F_vehicle, reported separately).
    Prismatic,
}

/// Where a joint's multipliers sit in λ.
#[derive(Debug, Clone)]
pub struct JointRows {
    pub name: String,
    pub kind: ReactionKind,
    /// The body receiving the reported reaction, and the other one (None = ground).
    pub body: usize,
    pub other: Option<usize>,
    /// Index of the joint's constraint block, and its first row in Φ and λ.
    pub constraint: usize,
    pub row: usize,
}

/// The whole model, ready for the solver.
#[derive(Debug, Clone)]
pub struct Topology {
    pub bodies: Vec<BodyData>,
    pub points: Vec<NamedPoint>,
    pub constraints: Vec<Constraint>,
    pub joints: Vec<JointRows>,
    /// Row of the travel driver, rows of the two cylinder drivers (drive order).
    pub travel_row: usize,
    pub cylinder_rows: [usize; 2],
    pub cylinder_names: [String; 2],
    /// A length scale (m) for the assembly tolerance.
    pub scale: f64,
}

fn finite2(v: [f64; 2]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn body_index(bodies: &[BodyData], name: &str, entry: &str) -> Result<usize, ReferenceError> {
    bodies
        .iter()
        .position(|b| b.name == name)
        .ok_or_else(|| ReferenceError::spec(entry, format!("unknown body '{name}'")))
}

fn read_bodies(spec: &Spec) -> Result<Vec<BodyData>, ReferenceError> {
    if spec.bodies.is_empty() {
        return Err(ReferenceError::spec("body", "no bodies"));
    }
    spec.bodies
        .iter()
        .map(|b| {
            let entry = format!("body.{}", b.name);
            // Zero mass or inertia is allowed (M is never inverted); negative is not.
            if !(b.mass.is_finite() && b.mass >= 0.0 && b.izz.is_finite() && b.izz >= 0.0) {
                return Err(ReferenceError::spec(entry, "mass and izz must be finite and >= 0"));
            }
            if !finite2(b.com) {
                return Err(ReferenceError::spec(entry, "com must be finite"));
            }
            if spec.bodies.iter().filter(|o| o.name == b.name).count() > 1 {
                return Err(ReferenceError::spec(entry, "duplicate body name"));
            }
            Ok(BodyData {
                name: b.name.clone(),
                mass: b.mass,
                izz: b.izz,
                com_ref: Vector2::from(b.com),
            })
        })
        .collect()
}

/// The reference position of a named point.
fn point_ref(spec: &Spec, name: &str, entry: &str) -> Result<Vector2<f64>, ReferenceError> {
    let p = spec
        .point(name)
        .ok_or_else(|| ReferenceError::spec(entry, format!("unknown point '{name}'")))?;
    if !finite2(p.at) {
        return Err(ReferenceError::spec(
            format!("point.{name}"),
            "coordinates must be finite",
        ));
    }
    Ok(Vector2::from(p.at))
}

/// A named point fixed on its first carrying body (its `on` body, else the
/// first body of a revolute at it; both carriers coincide once assembled).
fn attach_point(spec: &Spec, bodies: &[BodyData], name: &str, entry: &str) -> Result<Attach, ReferenceError> {
    let at = point_ref(spec, name, entry)?;
    let carrier = spec
        .bodies_of_point(name)
        .first()
        .copied()
        .ok_or_else(|| ReferenceError::spec(entry, format!("point '{name}' is on no body")))?;
    let body = body_index(bodies, carrier, entry)?;
    Ok(Attach {
        body,
        local: at - bodies[body].com_ref,
    })
}

fn revolute(
    spec: &Spec,
    bodies: &[BodyData],
    j: &linkgen_spec::Joint,
) -> Result<(Constraint, usize, usize), ReferenceError> {
    let entry = format!("joint.{}", j.name);
    let at_name =
        j.at.as_deref()
            .ok_or_else(|| ReferenceError::spec(&entry, "revolute without `at`"))?;
    let at = point_ref(spec, at_name, &entry)?;
    if j.bodies.len() != 2 || j.bodies[0] == j.bodies[1] {
        return Err(ReferenceError::spec(
            entry,
            "a revolute joins exactly two distinct bodies",
        ));
    }
    let i = body_index(bodies, &j.bodies[0], &entry)?;
    let k = body_index(bodies, &j.bodies[1], &entry)?;
    let a = Attach {
        body: i,
        local: at - bodies[i].com_ref,
    };
    let b = Attach {
        body: k,
        local: at - bodies[k].com_ref,
    };
    Ok((Constraint::Revolute { a, b }, i, k))
}

/// The prismatic joint's body and unit axis; it must be the first drive entry.
fn prismatic(spec: &Spec, bodies: &[BodyData]) -> Result<(String, usize, Vector2<f64>), ReferenceError> {
    let mut prismatics = spec.joints.iter().filter(|j| j.kind == JointKind::Prismatic);
    let j = prismatics
        .next()
        .ok_or_else(|| ReferenceError::spec("joint", "no prismatic joint"))?;
    if prismatics.next().is_some() {
        return Err(ReferenceError::spec("joint", "more than one prismatic joint"));
    }
    let entry = format!("joint.{}", j.name);
    let body_name = j
        .body
        .as_deref()
        .ok_or_else(|| ReferenceError::spec(&entry, "prismatic without `body`"))?;
    let body = body_index(bodies, body_name, &entry)?;
    let axis = Vector2::from(
        j.axis
            .ok_or_else(|| ReferenceError::spec(&entry, "prismatic without `axis`"))?,
    );
    let n = axis.norm();
    if !(n.is_finite() && n > 0.0) {
        return Err(ReferenceError::spec(entry, "axis must be a finite non-zero vector"));
    }
    Ok((j.name.clone(), body, axis / n))
}

/// The two drive cylinders (drive entries 2 and 3) as drivers in slots 1, 2.
fn cylinders(spec: &Spec, bodies: &[BodyData], travel: &str) -> Result<Vec<(String, Constraint)>, ReferenceError> {
    let drive = &spec.coordinates.drive;
    if drive.len() != 3 || drive[0] != travel {
        return Err(ReferenceError::spec(
            "coordinates.drive",
            format!("expected [\"{travel}\", <cylinder>, <cylinder>], got {drive:?}"),
        ));
    }
    drive[1..]
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let entry = format!("cylinder.{name}");
            let c = spec
                .cylinder(name)
                .ok_or_else(|| ReferenceError::spec("coordinates.drive", format!("unknown cylinder '{name}'")))?;
            let from = attach_point(spec, bodies, &c.from, &entry)?;
            let to = attach_point(spec, bodies, &c.to, &entry)?;
            Ok((name.clone(), Constraint::Cylinder { from, to, slot: k + 1 }))
        })
        .collect()
}

/// Builds the model and checks it is square (3 equations per body).
pub fn build(spec: &Spec) -> Result<Topology, ReferenceError> {
    let bodies = read_bodies(spec)?;
    let mut constraints = Vec::new();
    let mut joints = Vec::new();
    let mut row = 0;
    for j in spec.joints.iter().filter(|j| j.kind == JointKind::Revolute) {
        let (c, i, k) = revolute(spec, &bodies, j)?;
        joints.push(JointRows {
            name: j.name.clone(),
            kind: ReactionKind::Revolute,
            body: i,
            other: Some(k),
            constraint: constraints.len(),
            row,
        });
        row += c.rows();
        constraints.push(c);
    }
    let (travel_name, vb, axis) = prismatic(spec, &bodies)?;
    let r0 = bodies[vb].com_ref;
    joints.push(JointRows {
        name: travel_name.clone(),
        kind: ReactionKind::Prismatic,
        body: vb,
        other: None,
        constraint: constraints.len(),
        row,
    });
    constraints.push(Constraint::Lock {
        body: vb,
        normal: Vector2::new(-axis.y, axis.x),
        r0,
    });
    row += 2;
    let travel_row = row;
    constraints.push(Constraint::Travel { body: vb, axis, r0 });
    row += 1;
    let cyl = cylinders(spec, &bodies, &travel_name)?;
    let cylinder_rows = [row, row + 1];
    let cylinder_names = [cyl[0].0.clone(), cyl[1].0.clone()];
    constraints.extend(cyl.into_iter().map(|(_, c)| c));
    row += 2;
    if row != 3 * bodies.len() {
        return Err(ReferenceError::spec(
            "joint",
            format!(
                "{row} constraint equations for {} bodies ({} unknowns): not kinematically determinate",
                bodies.len(),
                3 * bodies.len()
            ),
        ));
    }
    let points = named_points(spec, &bodies);
    let scale = length_scale(spec, &bodies);
    Ok(Topology {
        bodies,
        points,
        constraints,
        joints,
        travel_row,
        cylinder_rows,
        cylinder_names,
        scale,
    })
}

/// Every spec point that some body carries, attached to it.
fn named_points(spec: &Spec, bodies: &[BodyData]) -> Vec<NamedPoint> {
    spec.points
        .iter()
        .filter_map(|p| {
            attach_point(spec, bodies, &p.name, &format!("point.{}", p.name))
                .ok()
                .map(|at| NamedPoint {
                    name: p.name.clone(),
                    at,
                })
        })
        .collect()
}

/// The model's length scale (m, at least 1): its largest point or com coordinate.
fn length_scale(spec: &Spec, bodies: &[BodyData]) -> f64 {
    spec.points
        .iter()
        .flat_map(|p| p.at)
        .chain(bodies.iter().flat_map(|b| [b.com_ref.x, b.com_ref.y]))
        .fold(1.0_f64, |m, x| m.max(x.abs()))
}

impl Topology {
    /// The reference configuration: every com at its spec position, θ = 0.
    pub fn reference_q(&self) -> Vec<f64> {
        self.bodies
            .iter()
            .flat_map(|b| [b.com_ref.x, b.com_ref.y, 0.0])
            .collect()
    }

    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    pub fn point(&self, name: &str) -> Option<&NamedPoint> {
        self.points.iter().find(|p| p.name == name)
    }
}
