//! From identified base parameters back to a physically possible parameter set.
//!
//! The base parameters fix only K π (K = the generated base map); the rest of
//! π is not seen by the cylinder forces. [`constrained`] takes the π whose
//! K π is closest to the fit in the metric of the fit's information matrix, with a
//! tiny pull to the spec's values (each body's four parameters scaled by its
//! spec mass) for what no force sees. A body is physically possible when
//! m > 0 and its inertia about its centre of mass, izz_o − |m c|²/m, is > 0
//! (both with a margin). These sets are convex in π (the planar
//! pseudo-inertia condition m·izz_o ≥ |m c|², m > 0) and the spec's π is
//! inside, so when the closest π is outside, a log-barrier Newton solve
//! started on the segment from the spec's π finds the closest consistent one.

use nalgebra::{DMatrix, DVector};

/// A body is consistent if m ≥ MARGIN·m_spec and Izz_com ≥ MARGIN·Izz_spec.
pub const MARGIN: f64 = 1e-3;

/// One body's standard parameters at indices 4k..4k+4: (m, mx, my, izz_o).
pub fn izz_com(pi: &[f64], body: usize) -> f64 {
    let (m, mx, my, io) = (pi[4 * body], pi[4 * body + 1], pi[4 * body + 2], pi[4 * body + 3]);
    io - (mx * mx + my * my) / m
}

/// Names of the bodies (by index) that are not physically possible.
pub fn inconsistent(pi: &[f64], spec: &[f64]) -> Vec<usize> {
    (0..pi.len() / 4)
        .filter(|&b| {
            let m = pi[4 * b];
            let ok_m = m >= MARGIN * spec[4 * b];
            !(ok_m && izz_com(pi, b) >= MARGIN * izz_com(spec, b))
        })
        .collect()
}

/// The last consistent point on the segment from `pi_spec` to `pi`: (t, π(t)),
/// t = 1 when `pi` is consistent already.
pub fn project(pi_spec: &[f64], pi: &[f64]) -> (f64, Vec<f64>) {
    let at = |t: f64| -> Vec<f64> { pi_spec.iter().zip(pi).map(|(s, x)| s + t * (x - s)).collect() };
    if inconsistent(pi, pi_spec).is_empty() {
        return (1.0, pi.to_vec());
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if inconsistent(&at(mid), pi_spec).is_empty() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, at(lo))
}

/// K π.
pub fn base_of(k: &[f64], n_base: usize, pi: &[f64]) -> Vec<f64> {
    let p = pi.len();
    (0..n_base)
        .map(|i| (0..p).map(|j| k[i * p + j] * pi[j]).sum())
        .collect()
}

/// The constraints of one body as (value, gradient, Hessian) in π's four
/// entries: c1 = m − MARGIN m_spec ≥ 0 and c2 = m izz_o − mx² − my² −
/// m MARGIN Izz_com,spec ≥ 0 (the pseudo-inertia condition with a margin).
fn body_constraints(pi: &[f64], spec: &[f64], b: usize) -> [(f64, [f64; 4], [[f64; 4]; 4]); 2] {
    let (m, mx, my, io) = (pi[4 * b], pi[4 * b + 1], pi[4 * b + 2], pi[4 * b + 3]);
    let e = MARGIN * izz_com(spec, b);
    let c1 = (m - MARGIN * spec[4 * b], [1.0, 0.0, 0.0, 0.0], [[0.0; 4]; 4]);
    let mut h = [[0.0; 4]; 4];
    h[0][3] = 1.0;
    h[3][0] = 1.0;
    h[1][1] = -2.0;
    h[2][2] = -2.0;
    let c2 = (m * io - mx * mx - my * my - m * e, [io - e, -2.0 * mx, -2.0 * my, m], h);
    [c1, c2]
}

/// The physically possible π closest to the fit in the metric of the base
/// parameters' information matrix `h` (so badly determined combinations move
/// and well determined ones stay), with a tiny pull to the spec's values for
/// the combinations no force sees: minimise
///   ½ (K π − π̂_b)ᵀ H (K π − π̂_b) + ½ ε |Ω⁻¹ (π − π_s)|²
/// subject to every body's constraints, by a log-barrier Newton method started
/// inside the feasible set. Returns (π, whether the constraints were active).
pub fn constrained(
    k: &[f64],
    n_base: usize,
    pi_spec: &[f64],
    pib: &[f64],
    h: &DMatrix<f64>,
) -> Option<(Vec<f64>, bool)> {
    let (problem, x_star) = Problem::new(k, n_base, pi_spec, pib, h)?;
    let pi_star = problem.to_pi(&x_star);
    if inconsistent(&pi_star, pi_spec).is_empty() {
        return Some((pi_star, false));
    }
    // A strictly feasible start on the segment from the spec's values.
    let (t, _) = project(pi_spec, &pi_star);
    let mut x = &x_star * (0.99 * t);
    let mut mu = (problem.f(&x) - problem.f(&x_star)).abs().max(1e-300) / (2 * problem.bodies()) as f64;
    for _ in 0..14 {
        x = problem.centre(x, mu)?;
        mu *= 0.1;
    }
    Some((problem.to_pi(&x), true))
}

/// The projection in scaled variables x, π = π_s + Ω x (Ω: each body's spec
/// mass): f(x) = ½ xᵀ Q_ε x − rhsᵀ x, Q = Aᵀ H A, A = K Ω.
struct Problem<'a> {
    pi_spec: &'a [f64],
    omega: Vec<f64>,
    qe: DMatrix<f64>,
    rhs: DVector<f64>,
}

impl<'a> Problem<'a> {
    /// The problem and its unconstrained minimiser as ε → 0: K π = π̂_b exactly,
    /// the rest at the spec's values (minimum norm in the scaled variables).
    fn new(
        k: &[f64],
        n_base: usize,
        pi_spec: &'a [f64],
        pib: &[f64],
        h: &DMatrix<f64>,
    ) -> Option<(Self, DVector<f64>)> {
        let p = pi_spec.len();
        let omega: Vec<f64> = (0..p).map(|j| pi_spec[4 * (j / 4)].abs().max(1e-9)).collect();
        let km = DMatrix::from_row_slice(n_base, p, k);
        let a = DMatrix::from_fn(n_base, p, |i, j| km[(i, j)] * omega[j]);
        let e = DVector::from_column_slice(pib) - &km * DVector::from_column_slice(pi_spec);
        let q = a.transpose() * h * &a;
        let eps = 1e-12 * q.trace() / p as f64;
        let qe = &q + DMatrix::identity(p, p) * eps;
        let rhs = a.transpose() * h * &e;
        let x_star = a.transpose() * (&a * a.transpose()).cholesky()?.solve(&e);
        Some((
            Problem {
                pi_spec,
                omega,
                qe,
                rhs,
            },
            x_star,
        ))
    }

    fn bodies(&self) -> usize {
        self.pi_spec.len() / 4
    }

    fn to_pi(&self, x: &DVector<f64>) -> Vec<f64> {
        (0..self.pi_spec.len())
            .map(|j| self.pi_spec[j] + self.omega[j] * x[j])
            .collect()
    }

    fn f(&self, x: &DVector<f64>) -> f64 {
        0.5 * (x.transpose() * &self.qe * x)[(0, 0)] - self.rhs.dot(x)
    }

    /// f − μ Σ ln c over every body's constraints; None outside the feasible set.
    fn barrier(&self, x: &DVector<f64>, mu: f64) -> Option<f64> {
        let pi = self.to_pi(x);
        let mut s = self.f(x);
        for b in 0..self.bodies() {
            for (c, _, _) in body_constraints(&pi, self.pi_spec, b) {
                if c.is_nan() || c <= 0.0 {
                    return None;
                }
                s -= mu * c.ln();
            }
        }
        Some(s)
    }

    /// The barrier function's gradient and Hessian in x.
    fn gradient_hessian(&self, x: &DVector<f64>, mu: f64) -> (DVector<f64>, DMatrix<f64>) {
        let pi = self.to_pi(x);
        let om = &self.omega;
        let mut g = &self.qe * x - &self.rhs;
        let mut hh = self.qe.clone();
        for b in 0..self.bodies() {
            for (c, dc, d2c) in body_constraints(&pi, self.pi_spec, b) {
                for i in 0..4 {
                    let gi = om[4 * b + i] * dc[i];
                    g[4 * b + i] -= mu * gi / c;
                    for j in 0..4 {
                        let gj = om[4 * b + j] * dc[j];
                        hh[(4 * b + i, 4 * b + j)] +=
                            mu * (gi * gj / (c * c) - om[4 * b + i] * om[4 * b + j] * d2c[i][j] / c);
                    }
                }
            }
        }
        (g, hh)
    }

    /// Damped Newton steps on the barrier function at a fixed μ (at most 50),
    /// from a strictly feasible x; None if x is not.
    fn centre(&self, mut x: DVector<f64>, mu: f64) -> Option<DVector<f64>> {
        for _ in 0..50 {
            let (g, hh) = self.gradient_hessian(&x, mu);
            let step = match hh.cholesky() {
                Some(ch) => ch.solve(&(-&g)),
                None => -&g,
            };
            let dec = -g.dot(&step);
            if dec < 1e-14 * self.f(&x).abs().max(1e-300) {
                break;
            }
            let now = self.barrier(&x, mu)?;
            match self.line_search(&x, &step, dec, now, mu) {
                Some(next) => x = next,
                None => break,
            }
        }
        Some(x)
    }

    /// Backtracking (Armijo, halving up to 60 times) that stays inside the feasible set.
    fn line_search(&self, x: &DVector<f64>, step: &DVector<f64>, dec: f64, now: f64, mu: f64) -> Option<DVector<f64>> {
        let mut s = 1.0;
        for _ in 0..60 {
            let trial = x + step * s;
            if self.barrier(&trial, mu).is_some_and(|v| v <= now - 1e-4 * s * dec) {
                return Some(trial);
            }
            s *= 0.5;
        }
        None
    }
}
