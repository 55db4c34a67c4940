//! Savitzky–Golay differentiation: a local least-squares polynomial fit.
//!
//! For samples y_j at times t_j (j = 0..n) and an evaluation time t*, fit
//! p(τ) = a0 + a1 τ + … + a_p τ^p (p = 2 … 5) to (τ_j = t_j − t*, y_j) by least squares and
//! read the value, first and second derivative at τ = 0: (a0, a1, 2 a2). Each is a
//! linear combination of the samples, y^(d)(t*) ≈ Σ_j c_d[j] y_j, and the
//! coefficient rows c_0, c_1, c_2 are what this module computes.
//!
//! - With uniform spacing dt the coefficients are those of the unit-spaced fit
//!   scaled by dt^−d ([`UniformTable`], precomputed once for every evaluation
//!   position in the window: the centre for the offline command, the ends for
//!   one-sided fits at the first/last half-window and for the causal filter).
//! - With uneven spacing the same fit is made in the actual τ_j
//!   ([`fit_coefficients`]); nothing assumes uniform sampling.
//!
//! A fit of order p reproduces every polynomial of degree ≤ p exactly, so for a
//! smooth signal the error of derivative d is Σ_j c_d[j] R(τ_j) with the Taylor
//! remainder |R(τ)| ≤ max|y^(p+1)| |τ|^(p+1) / (p+1)! ([`error_bound_factor`]).
//!
//! White noise of variance σ² on y_j becomes noise on (ŷ, ŷ', ŷ'') with the 3×3
//! covariance σ² C Cᵀ, where C is the 3×n matrix of the rows c_0, c_1, c_2
//! ([`covariance`]): the three estimates are correlated with each other, and the
//! estimates at neighbouring times are correlated through overlapping windows.

use nalgebra::{SMatrix, SVector};

/// Highest polynomial order supported (the CLI's fixed window takes 2 or 3; the
/// data-chosen ladder also uses order 5).
pub const MAX_ORDER: usize = 5;

/// Least-squares coefficients at τ = 0 for samples at `tau` (t_j − t*, any
/// spacing, any order of magnitude): writes c_0 (value), c_1 (first derivative,
/// per unit of τ) and c_2 (second derivative) into the three slices (each
/// `tau.len()` long). Returns false, leaving them unspecified, when the fit is
/// not determined (fewer than `order + 1` distinct times) or `order` is not 2 … 5.
pub fn fit_coefficients(tau: &[f64], order: usize, c0: &mut [f64], c1: &mut [f64], c2: &mut [f64]) -> bool {
    let n = tau.len();
    if !(2..=MAX_ORDER).contains(&order) || n < order + 1 || c0.len() != n || c1.len() != n || c2.len() != n {
        return false;
    }
    // Scale τ to [-1, 1] for conditioning.
    let scale = tau.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return false;
    }
    let basis = |t: f64| {
        let u = t / scale;
        let mut v = SVector::<f64, 6>::zeros();
        let mut x = 1.0;
        for k in 0..=order {
            v[k] = x;
            x *= u;
        }
        v
    };
    let mut m = SMatrix::<f64, 6, 6>::zeros();
    for &t in tau {
        let v = basis(t);
        m += v * v.transpose();
    }
    // Unused powers are decoupled (identity rows), so one 6×6 solve serves every order.
    for k in order + 1..6 {
        m[(k, k)] = 1.0;
    }
    let Some(ch) = m.cholesky() else { return false };
    let inv = ch.inverse();
    // Reject a nearly singular fit (clustered times): the Gram matrix is scaled
    // to O(1) entries, so its inverse must stay moderate.
    if !(inv.amax() < 1e12) {
        return false;
    }
    for j in 0..n {
        let w = inv * basis(tau[j]);
        c0[j] = w[0];
        c1[j] = w[1] / scale;
        c2[j] = 2.0 * w[2] / (scale * scale);
    }
    c0.iter().chain(c1.iter()).chain(c2.iter()).all(|c| c.is_finite())
}

/// 3×3 product C Cᵀ of the coefficient rows (multiply by σ² for the covariance
/// of (ŷ, ŷ', ŷ'') under white noise of variance σ² on the samples).
pub fn covariance(c0: &[f64], c1: &[f64], c2: &[f64]) -> [[f64; 3]; 3] {
    let rows = [c0, c1, c2];
    let mut out = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in a..3 {
            let s: f64 = rows[a].iter().zip(rows[b]).map(|(x, y)| x * y).sum();
            out[a][b] = s;
            out[b][a] = s;
        }
    }
    out
}

/// Σ_j |c_d[j]| |τ_j|^(p+1) / (p+1)!: times max|y^(p+1)| over the window, a bound on
/// the error of the estimate whose coefficients are `c` (derivative d of a fit of
/// order p) for a signal with a bounded (p+1)-th derivative.
pub fn error_bound_factor(tau: &[f64], c: &[f64], order: usize) -> f64 {
    let k = order as i32 + 1;
    let fact: f64 = (1..=k).map(f64::from).product();
    tau.iter().zip(c).map(|(t, c)| c.abs() * t.abs().powi(k)).sum::<f64>() / fact
}

/// Unit-spaced fits (dt = 1) of a window of `n` samples, for every evaluation
/// position 0..n (position i: the fit evaluated at sample i of the window).
#[derive(Debug, Clone)]
pub struct UniformTable {
    n: usize,
    order: usize,
    /// Per position: c_0, c_1, c_2 (n each), unit spacing.
    coeffs: Vec<f64>,
    /// Per position: C Cᵀ at unit spacing.
    cct: Vec<[[f64; 3]; 3]>,
}

impl UniformTable {
    /// None when the window cannot carry the fit (n < order + 1, order not 2 or 3).
    pub fn new(n: usize, order: usize) -> Option<Self> {
        let mut coeffs = vec![0.0; 3 * n * n];
        let mut cct = Vec::with_capacity(n);
        let mut tau = vec![0.0; n];
        for i in 0..n {
            for (j, t) in tau.iter_mut().enumerate() {
                *t = j as f64 - i as f64;
            }
            let block = &mut coeffs[3 * n * i..3 * n * (i + 1)];
            let (c0, rest) = block.split_at_mut(n);
            let (c1, c2) = rest.split_at_mut(n);
            if !fit_coefficients(&tau, order, c0, c1, c2) {
                return None;
            }
            cct.push(covariance(c0, c1, c2));
        }
        Some(UniformTable { n, order, coeffs, cct })
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn order(&self) -> usize {
        self.order
    }

    /// (c_0, c_1, c_2) at unit spacing for evaluation position `i`.
    pub fn rows(&self, i: usize) -> (&[f64], &[f64], &[f64]) {
        let n = self.n;
        let b = &self.coeffs[3 * n * i..3 * n * (i + 1)];
        (&b[..n], &b[n..2 * n], &b[2 * n..])
    }

    /// C Cᵀ at unit spacing for evaluation position `i`; entry (a, b) scales as dt^−(a+b).
    pub fn cct(&self, i: usize) -> &[[f64; 3]; 3] {
        &self.cct[i]
    }
}

/// C Cᵀ of unit-spaced coefficients rescaled to spacing `dt`.
pub fn scale_cct(cct: &[[f64; 3]; 3], dt: f64) -> [[f64; 3]; 3] {
    let s = [1.0, 1.0 / dt, 1.0 / (dt * dt)];
    let mut out = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            out[a][b] = cct[a][b] * s[a] * s[b];
        }
    }
    out
}

/// Whether times `t` (n ≥ 2) are uniformly spaced to within `rel_tol` of their
/// mean step (and the times' own resolution), and that step.
pub fn uniform_step<I: ExactSizeIterator<Item = f64> + Clone>(t: I, rel_tol: f64) -> Option<f64> {
    let n = t.len();
    if n < 2 {
        return None;
    }
    let mut it = t.clone();
    let first = it.next()?;
    let last = t.clone().last()?;
    let dt = (last - first) / (n - 1) as f64;
    if !(dt > 0.0) {
        return None;
    }
    // Plus the timestamps' own resolution: a time near t is a double within half an
    // ulp of its decimal, and the line first + j·dt adds about two more, so times
    // that are uniform as written may lie up to 3 ε |t| off it (ulp(t) ≤ ε |t|).
    // Without it a log stamped in epoch seconds (1.7e9 s: 2.4e-7 s, 2.4e-5 of a
    // 0.01 s step) counted as uneven on every row, and each candidate was fitted in
    // its own times: 80× slower, and no more exact (the times' rounding is not the
    // machine's jitter).
    let tol = rel_tol * dt + 4.0 * f64::EPSILON * first.abs().max(last.abs());
    for (j, tj) in t.enumerate() {
        if (tj - (first + j as f64 * dt)).abs() > tol {
            return None;
        }
    }
    Some(dt)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Times uniform as written stay uniform at any magnitude: a 100 Hz log stamped
    /// in epoch seconds (two decimals, 1.7e9 s) is uniform to its resolution, while
    /// a real jitter of 1 ms, at either magnitude, is not.
    #[test]
    fn uniform_times_at_epoch_magnitude_count_as_uniform() {
        let written = |t0: f64, jitter: f64| -> Vec<f64> {
            (0..51)
                .map(|k| {
                    let t = t0 + k as f64 * 0.01 + if k == 20 { jitter } else { 0.0 };
                    format!("{t:.3}").parse::<f64>().unwrap()
                })
                .collect()
        };
        for t0 in [0.0, 9_000.0, 1.7e9, 1.7e9 + 3.21, 1.7e9 + 777.77] {
            let dt = uniform_step(written(t0, 0.0).into_iter(), 1e-6);
            assert!(dt.is_some_and(|d| (d - 0.01).abs() < 1e-9), "t0 {t0}: {dt:?}");
            assert_eq!(uniform_step(written(t0, 0.001).into_iter(), 1e-6), None, "t0 {t0}");
        }
    }

    #[test]
    fn central_five_point_quadratic_matches_the_textbook() {
        // SG 5-point, order 2: smoothing (-3, 12, 17, 12, -3)/35,
        // first derivative (-2, -1, 0, 1, 2)/10, second (2, -1, -2, -1, 2)/7.
        let t = UniformTable::new(5, 2).unwrap();
        let (c0, c1, c2) = t.rows(2);
        let e0 = [-3.0, 12.0, 17.0, 12.0, -3.0].map(|x| x / 35.0);
        let e1 = [-2.0, -1.0, 0.0, 1.0, 2.0].map(|x| x / 10.0);
        let e2 = [2.0, -1.0, -2.0, -1.0, 2.0].map(|x| x / 7.0);
        for j in 0..5 {
            assert!((c0[j] - e0[j]).abs() < 1e-14);
            assert!((c1[j] - e1[j]).abs() < 1e-14);
            assert!((c2[j] - e2[j]).abs() < 1e-14);
        }
    }

    #[test]
    fn fits_reproduce_cubics_on_uneven_grids() {
        let tau = [-0.31, -0.2, -0.13, -0.01, 0.05, 0.12, 0.3];
        let y = |t: f64| 1.0 + 2.0 * t - 3.0 * t * t + 0.5 * t * t * t;
        let (mut c0, mut c1, mut c2) = ([0.0; 7], [0.0; 7], [0.0; 7]);
        assert!(fit_coefficients(&tau, 3, &mut c0, &mut c1, &mut c2));
        let dot = |c: &[f64]| c.iter().zip(&tau).map(|(c, t)| c * y(*t)).sum::<f64>();
        assert!((dot(&c0) - 1.0).abs() < 1e-12);
        assert!((dot(&c1) - 2.0).abs() < 1e-11);
        assert!((dot(&c2) + 6.0).abs() < 1e-9);
    }

    #[test]
    fn too_few_points_is_refused() {
        let (mut a, mut b, mut c) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        assert!(!fit_coefficients(&[-1.0, 0.0, 1.0], 3, &mut a, &mut b, &mut c));
        assert!(fit_coefficients(&[-1.0, 0.0, 1.0], 2, &mut a, &mut b, &mut c));
    }
}
