//! Planar vector helpers (rotation, the 90° turn J, the 2-D cross product) and
//! the kinematics of a point fixed on a body, in absolute body coordinates.
//!
//! Body b occupies q[3b..3b+3] = (x, y, θ): its centre of mass and its rotation
//! from the reference configuration. A point with reference offset s from the
//! com sits at r + R(θ)s; d/dθ R(θ)s = J R(θ)s with J the +90° turn.

use nalgebra::Vector2;

/// R(θ) v.
pub fn rotate(theta: f64, v: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = theta.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// J v: v turned by +90° (J = [[0, −1], [1, 0]]).
pub fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// The z component of a × b.
pub fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// A point fixed on a body: the body's index and the point's offset from the
/// body's com at the reference configuration (ground axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attach {
    pub body: usize,
    pub local: Vector2<f64>,
}

/// The centre of mass of body `b`.
pub fn com(q: &[f64], b: usize) -> Vector2<f64> {
    Vector2::new(q[3 * b], q[3 * b + 1])
}

/// The rotated arm R(θ_b) s from the com to the point.
pub fn arm(q: &[f64], a: &Attach) -> Vector2<f64> {
    rotate(q[3 * a.body + 2], a.local)
}

/// Ground position r_b + R(θ_b) s.
pub fn position(q: &[f64], a: &Attach) -> Vector2<f64> {
    com(q, a.body) + arm(q, a)
}

/// Ground velocity ṙ_b + ω_b J R s.
pub fn velocity(q: &[f64], v: &[f64], a: &Attach) -> Vector2<f64> {
    com(v, a.body) + perp(arm(q, a)) * v[3 * a.body + 2]
}

/// Ground acceleration r̈_b + α_b J R s − ω_b² R s.
pub fn acceleration(q: &[f64], v: &[f64], acc: &[f64], a: &Attach) -> Vector2<f64> {
    let w = v[3 * a.body + 2];
    let rs = arm(q, a);
    com(acc, a.body) + perp(rs) * acc[3 * a.body + 2] - rs * (w * w)
}
