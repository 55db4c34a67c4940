//! The constraint equations Φ(q, t) = 0 in absolute coordinates, their
//! Jacobian Φ_q, the velocity right-hand side −Φ_t and the acceleration
//! right-hand side γ = −(Φ_q q̇)_q q̇ − 2Φ_qt q̇ − Φ_tt, each derived by hand
//! per constraint type (no finite differences).
//!
//! The drivers are rheonomic: Φ = g(q) − d(t), so Φ_t = −ḋ, Φ_qt = 0 and
//! −Φ_tt = d̈. Revolute and prismatic-lock rows are scleronomic.

use nalgebra::{DMatrix, DVector, Vector2};

use super::planar::{arm, com, perp, position, velocity, Attach};

/// One constraint block; its rows sit consecutively in Φ.
#[derive(Debug, Clone, PartialEq)]
pub enum Constraint {
    /// Revolute pin: the point as carried by `a` coincides with the point as
    /// carried by `b` (2 rows: p_a − p_b = 0).
    Revolute { a: Attach, b: Attach },
    /// The prismatic joint's locks (2 rows): θ_b = 0, and the com's
    /// displacement from its reference `r0` along `normal` is 0.
    Lock {
        body: usize,
        normal: Vector2<f64>,
        r0: Vector2<f64>,
    },
    /// The travel driver (1 row): axis·(r_b − r0) − s_v(t) = 0; drive slot 0.
    Travel {
        body: usize,
        axis: Vector2<f64>,
        r0: Vector2<f64>,
    },
    /// A cylinder driver (1 row): |p_to − p_from| − l(t) = 0; drive slot `slot`.
    Cylinder { from: Attach, to: Attach, slot: usize },
}

impl Constraint {
    /// Number of scalar equations in the block.
    pub fn rows(&self) -> usize {
        match self {
            Constraint::Revolute { .. } | Constraint::Lock { .. } => 2,
            Constraint::Travel { .. } | Constraint::Cylinder { .. } => 1,
        }
    }
}

/// Unit vector along d, or zero for a degenerate (zero-length) cylinder, so
/// that its Jacobian row vanishes and the LU reports the singularity.
fn unit_or_zero(d: Vector2<f64>) -> (Vector2<f64>, f64) {
    let n = d.norm();
    if n > 0.0 {
        (d / n, n)
    } else {
        (Vector2::zeros(), 0.0)
    }
}

/// The drive value the configuration realises for a driver block
/// (s_v for the travel, the pin-to-pin length for a cylinder).
pub fn driver_value(c: &Constraint, q: &[f64]) -> Option<(usize, f64)> {
    match c {
        Constraint::Travel { body, axis, r0 } => Some((0, axis.dot(&(com(q, *body) - r0)))),
        Constraint::Cylinder { from, to, slot } => Some((*slot, (position(q, to) - position(q, from)).norm())),
        _ => None,
    }
}

/// Φ(q) for drive position `drive`, written into `out`.
pub fn residual(cs: &[Constraint], q: &[f64], drive: &[f64; 3], out: &mut DVector<f64>) {
    let mut r = 0;
    for c in cs {
        match c {
            Constraint::Revolute { a, b } => {
                let d = position(q, a) - position(q, b);
                out[r] = d.x;
                out[r + 1] = d.y;
            }
            Constraint::Lock { body, normal, r0 } => {
                out[r] = q[3 * body + 2];
                out[r + 1] = normal.dot(&(com(q, *body) - r0));
            }
            Constraint::Travel { .. } | Constraint::Cylinder { .. } => {
                if let Some((slot, value)) = driver_value(c, q) {
                    out[r] = value - drive[slot];
                }
            }
        }
        r += c.rows();
    }
}

/// Adds the 1×3 block ∂(w·p)/∂(x, y, θ) of a body point p, scaled by `sign`:
/// ∂p/∂(x, y) = I, ∂p/∂θ = J R s.
fn add_point_row(jac: &mut DMatrix<f64>, row: usize, q: &[f64], a: &Attach, w: Vector2<f64>, sign: f64) {
    let col = 3 * a.body;
    jac[(row, col)] += sign * w.x;
    jac[(row, col + 1)] += sign * w.y;
    jac[(row, col + 2)] += sign * w.dot(&perp(arm(q, a)));
}

/// Φ_q(q), written into `jac` (overwritten).
pub fn jacobian(cs: &[Constraint], q: &[f64], jac: &mut DMatrix<f64>) {
    jac.fill(0.0);
    let ex = Vector2::new(1.0, 0.0);
    let ey = Vector2::new(0.0, 1.0);
    let mut r = 0;
    for c in cs {
        match c {
            Constraint::Revolute { a, b } => {
                for (k, e) in [ex, ey].into_iter().enumerate() {
                    add_point_row(jac, r + k, q, a, e, 1.0);
                    add_point_row(jac, r + k, q, b, e, -1.0);
                }
            }
            Constraint::Lock { body, normal, .. } => {
                jac[(r, 3 * body + 2)] = 1.0;
                jac[(r + 1, 3 * body)] = normal.x;
                jac[(r + 1, 3 * body + 1)] = normal.y;
            }
            Constraint::Travel { body, axis, .. } => {
                jac[(r, 3 * body)] = axis.x;
                jac[(r, 3 * body + 1)] = axis.y;
            }
            Constraint::Cylinder { from, to, .. } => {
                // ∂|d|/∂q = eᵀ (∂p_to/∂q − ∂p_from/∂q), e = d/|d|.
                let (e, _) = unit_or_zero(position(q, to) - position(q, from));
                add_point_row(jac, r, q, to, e, 1.0);
                add_point_row(jac, r, q, from, e, -1.0);
            }
        }
        r += c.rows();
    }
}

/// −Φ_t: zero for scleronomic rows, the drive rate ḋ for driver rows.
pub fn velocity_rhs(cs: &[Constraint], drive_rate: &[f64; 3], out: &mut DVector<f64>) {
    let mut r = 0;
    for c in cs {
        match c {
            Constraint::Revolute { .. } | Constraint::Lock { .. } => {
                out[r] = 0.0;
                out[r + 1] = 0.0;
            }
            Constraint::Travel { .. } => out[r] = drive_rate[0],
            Constraint::Cylinder { slot, .. } => out[r] = drive_rate[*slot],
        }
        r += c.rows();
    }
}

/// γ at (q, q̇) for drive accelerations `drive_acc`.
///
/// - Revolute: d²/dt²(R s) = J R s α − R s ω², so γ = R s_a ω_a² − R s_b ω_b².
/// - Lock: linear in q, γ = 0.
/// - Travel: linear in q, γ = s̈_v.
/// - Cylinder: d²|d|/dt² = e·d̈ + (|ḋ|² − (e·ḋ)²)/|d|, and d̈ = (Φ_q-part)·q̈ + c
///   with c = −ω_to² R s_to + ω_from² R s_from; so γ = l̈ − e·c − (|ḋ|² − (e·ḋ)²)/|d|.
pub fn gamma(cs: &[Constraint], q: &[f64], v: &[f64], drive_acc: &[f64; 3], out: &mut DVector<f64>) {
    let mut r = 0;
    for c in cs {
        match c {
            Constraint::Revolute { a, b } => {
                let wa = v[3 * a.body + 2];
                let wb = v[3 * b.body + 2];
                let g = arm(q, a) * (wa * wa) - arm(q, b) * (wb * wb);
                out[r] = g.x;
                out[r + 1] = g.y;
            }
            Constraint::Lock { .. } => {
                out[r] = 0.0;
                out[r + 1] = 0.0;
            }
            Constraint::Travel { .. } => out[r] = drive_acc[0],
            Constraint::Cylinder { from, to, slot } => {
                let (e, len) = unit_or_zero(position(q, to) - position(q, from));
                let w_to = v[3 * to.body + 2];
                let w_from = v[3 * from.body + 2];
                let centripetal = arm(q, from) * (w_from * w_from) - arm(q, to) * (w_to * w_to);
                let dd = velocity(q, v, to) - velocity(q, v, from);
                let along = e.dot(&dd);
                let transverse = if len > 0.0 {
                    (dd.norm_squared() - along * along) / len
                } else {
                    0.0
                };
                out[r] = drive_acc[*slot] - e.dot(&centripetal) - transverse;
            }
        }
        r += c.rows();
    }
}
