//! Inverse dynamics in absolute coordinates: the applied generalized forces
//! (gravity on every body, the bucket load at its point), the diagonal mass
//! matrix, the Lagrange multipliers of M q̈ − F_ext = −Φ_qᵀ λ, and the
//! energies.
//!
//! The cylinders are massless two-force members, so their forces are exactly
//! the multipliers of their length drivers (the paper's Newton–Euler part,
//! Eqs. 35–41, is the same statement by virtual work: paper-notes §7).

use nalgebra::{DMatrix, DVector, Vector2};

use super::planar::{arm, com, cross, Attach};
use super::topology::Topology;

/// Gravity in the ground frame: g⃗ = g (−sin φ0, −cos φ0). The ground is
/// pitched by φ0 (Eq. 22); φ0 > 0 makes travel in +x uphill, so gravity
/// gains a −x component.
pub fn gravity(g: f64, phi0: f64) -> Vector2<f64> {
    let (s, c) = phi0.sin_cos();
    Vector2::new(-g * s, -g * c)
}

/// F_ext: m g⃗ at every com (no moment about the com), plus the load force
/// F at its point, whose moment about the body's com is (R s) × F.
pub fn applied_forces(topo: &Topology, q: &[f64], gvec: Vector2<f64>, load: (&Attach, Vector2<f64>)) -> DVector<f64> {
    let mut f = DVector::zeros(q.len());
    for (b, body) in topo.bodies.iter().enumerate() {
        f[3 * b] = body.mass * gvec.x;
        f[3 * b + 1] = body.mass * gvec.y;
    }
    let (at, force) = load;
    f[3 * at.body] += force.x;
    f[3 * at.body + 1] += force.y;
    f[3 * at.body + 2] += cross(arm(q, at), force);
    f
}

/// M a with M = diag(m, m, izz) per body.
pub fn mass_times(topo: &Topology, a: &[f64]) -> DVector<f64> {
    let mut out = DVector::zeros(a.len());
    for (b, body) in topo.bodies.iter().enumerate() {
        out[3 * b] = body.mass * a[3 * b];
        out[3 * b + 1] = body.mass * a[3 * b + 1];
        out[3 * b + 2] = body.izz * a[3 * b + 2];
    }
    out
}

/// λ from Φ_qᵀ λ = F_ext − M q̈ (Φ_q is square and regular here).
pub fn multipliers(jac: &DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    jac.transpose().lu().solve(rhs)
}

/// Σ ½ m |v|² + ½ izz ω².
pub fn kinetic_energy(topo: &Topology, v: &[f64]) -> f64 {
    topo.bodies
        .iter()
        .enumerate()
        .map(|(b, body)| 0.5 * body.mass * com(v, b).norm_squared() + 0.5 * body.izz * v[3 * b + 2].powi(2))
        .sum()
}

/// Σ −m g⃗·r = Σ m g (x sin φ0 + y cos φ0), zero at the ground-frame origin.
pub fn potential_energy(topo: &Topology, q: &[f64], gvec: Vector2<f64>) -> f64 {
    topo.bodies
        .iter()
        .enumerate()
        .map(|(b, body)| -body.mass * gvec.dot(&com(q, b)))
        .sum()
}
