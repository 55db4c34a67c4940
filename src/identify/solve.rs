//! The least-squares core of `identify`: robust (Huber) weighted least squares
//! for the base parameters on the stacked base regressor, their 1σ, and the
//! excitation check.
//!
//! Each good log row gives two equations, F_lift = y_lift·π_b and F_tilt =
//! y_tilt·π_b (the generated base regressor). Per channel, the residual scale
//! σ_c is re-estimated from the residuals (1.4826·MAD) and each equation gets
//! the weight ψ(r/σ_c)/(r/σ_c)/σ_c² of Huber's loss (k = 1.345), iterated to
//! convergence (IRLS). Rows share samples through the derivative filter, so
//! their errors are correlated: the 1σ comes from the sandwich
//! H⁻¹ (Σ_blocks g g^T) H⁻¹ over blocks much longer than the filter window,
//! not from the textbook s² H⁻¹, which would be too small.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// Huber's tuning constant (95 % efficiency for Gaussian residuals).
pub const HUBER_K: f64 = 1.345;
/// Below this eigenvalue of the normalised information matrix (relative to the
/// largest), a direction is not excited at all and identification stops.
pub const NOT_EXCITED: f64 = 1e-10;
/// Above this condition number the excitation is poor (a warning).
pub const POOR_CONDITION: f64 = 1e8;

/// Weak directions of the information matrix: per direction its relative
/// eigenvalue and the base parameters it is made of.
pub type Weak = Vec<(f64, Vec<usize>)>;

/// The stacked equations: per row two base-regressor rows and two forces.
#[derive(Debug, Default)]
pub struct Stack {
    pub n_base: usize,
    /// Row-major, 2 * n_base per log row (lift row, then tilt row).
    pub a: Vec<f64>,
    /// Measured (F_lift, F_tilt) per log row.
    pub y: Vec<f64>,
    /// Block id per log row (blocks never straddle two logs).
    pub block: Vec<u32>,
}

impl Stack {
    pub fn new(n_base: usize) -> Self {
        Stack {
            n_base,
            ..Default::default()
        }
    }
    pub fn rows(&self) -> usize {
        self.y.len() / 2
    }
    /// Appends one log row.
    pub fn push(&mut self, a: &[f64], f: [f64; 2], block: u32) {
        self.a.extend_from_slice(&a[..2 * self.n_base]);
        self.y.extend_from_slice(&f);
        self.block.push(block);
    }
    /// Residuals y - A π, per equation.
    pub fn residuals(&self, pi: &[f64]) -> Vec<f64> {
        let r = self.n_base;
        self.y
            .iter()
            .enumerate()
            .map(|(e, y)| {
                y - self.a[e * r..(e + 1) * r]
                    .iter()
                    .zip(pi)
                    .map(|(a, p)| a * p)
                    .sum::<f64>()
            })
            .collect()
    }
}

/// Per-channel RMS of the residuals (F_lift, F_tilt).
pub fn rms(res: &[f64]) -> [f64; 2] {
    let mut s = [0.0; 2];
    for (e, r) in res.iter().enumerate() {
        s[e % 2] += r * r;
    }
    let n = (res.len() / 2).max(1) as f64;
    [(s[0] / n).sqrt(), (s[1] / n).sqrt()]
}

/// 1.4826 × median absolute residual of one channel (a robust σ).
fn mad_scale(res: &[f64], channel: usize) -> f64 {
    let mut v: Vec<f64> = res.iter().skip(channel).step_by(2).map(|r| r.abs()).collect();
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    1.4826 * *m
}

/// What the robust fit found.
#[derive(Debug, Clone)]
pub struct Fit {
    pub pi: Vec<f64>,
    /// 1σ per base parameter (block sandwich).
    pub sd: Vec<f64>,
    /// Condition number of the column-normalised information matrix.
    pub condition: f64,
    /// Per weak direction (eigenvalue below POOR_CONDITION⁻¹ of the largest):
    /// its relative eigenvalue and the base parameters it is made of.
    pub weak: Weak,
    /// Robust residual scale per channel, N.
    pub scale: [f64; 2],
    /// Fraction of equations beyond 3 robust σ (0.27 % for Gaussian residuals).
    pub outliers: f64,
    pub iterations: usize,
    /// The weighted information matrix Σ w a aᵀ at the solution (the metric of the
    /// physical projection; the covariance's inverse up to the residuals' correlation).
    pub information: DMatrix<f64>,
}

/// The excitation of the stacked regressor: condition number and the base
/// parameters of every weak direction, or the not-excited ones.
pub fn excitation(h: &DMatrix<f64>) -> (f64, Weak) {
    let n = h.nrows();
    let d: Vec<f64> = (0..n).map(|i| h[(i, i)].max(0.0).sqrt()).collect();
    let hn = DMatrix::from_fn(n, n, |i, j| {
        if d[i] > 0.0 && d[j] > 0.0 {
            h[(i, j)] / (d[i] * d[j])
        } else {
            0.0
        }
    });
    let eig = SymmetricEigen::new(hn);
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let min = eig.eigenvalues.iter().cloned().fold(f64::INFINITY, f64::min).max(0.0);
    let cond = if min > 0.0 { max / min } else { f64::INFINITY };
    let mut weak = Vec::new();
    for (k, &l) in eig.eigenvalues.iter().enumerate() {
        let rel = l.max(0.0) / max;
        if rel < 1.0 / POOR_CONDITION {
            let v = eig.eigenvectors.column(k);
            let mut who: Vec<usize> = (0..n).filter(|&i| v[i].abs() > 0.25 || d[i] == 0.0).collect();
            who.sort_unstable();
            weak.push((rel, who));
        }
    }
    weak.sort_by(|a, b| a.0.total_cmp(&b.0));
    (cond, weak)
}

/// Weighted normal equations H = Σ w a a^T, b = Σ w a y (scaled columns).
fn normal(stack: &Stack, w: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    normal_of(stack, w, 0..stack.rows())
}

/// The weighted normal equations of the log rows `rows` alone.
pub fn normal_of(stack: &Stack, w: &[f64], rows: std::ops::Range<usize>) -> (DMatrix<f64>, DVector<f64>) {
    let r = stack.n_base;
    let mut h = DMatrix::<f64>::zeros(r, r);
    let mut b = DVector::<f64>::zeros(r);
    let equations = 2 * rows.start..2 * rows.end;
    for (e, (&y, &we)) in stack
        .y
        .iter()
        .zip(w)
        .enumerate()
        .skip(equations.start)
        .take(equations.len())
    {
        if we == 0.0 {
            continue;
        }
        let a = &stack.a[e * r..(e + 1) * r];
        for i in 0..r {
            let wa = we * a[i];
            b[i] += wa * y;
            for j in i..r {
                h[(i, j)] += wa * a[j];
            }
        }
    }
    for i in 0..r {
        for j in 0..i {
            h[(i, j)] = h[(j, i)];
        }
    }
    (h, b)
}

/// H x = b by Cholesky after Jacobi scaling; None when H is not positive definite.
pub fn solve(h: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    // Jacobi scaling before Cholesky: the columns' units differ (kg, kg m, kg m²).
    let n = h.nrows();
    let d: Vec<f64> = (0..n).map(|i| h[(i, i)].sqrt()).collect();
    if d.iter().any(|x| x.is_nan() || *x <= 0.0) {
        return None;
    }
    let hs = DMatrix::from_fn(n, n, |i, j| h[(i, j)] / (d[i] * d[j]));
    let bs = DVector::from_fn(n, |i, _| b[i] / d[i]);
    let x = hs.cholesky()?.solve(&bs);
    Some(DVector::from_fn(n, |i, _| x[i] / d[i]))
}

/// Why the fit stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum FitError {
    /// Too few equations for the parameters.
    TooFewRows { rows: usize, params: usize },
    /// Directions of the parameter space the data do not excite.
    NotExcited { weak: Weak },
}

/// Robust WLS (IRLS with Huber weights), starting from ordinary least squares;
/// the 1σ from the block sandwich.
pub fn fit(stack: &Stack) -> Result<Fit, FitError> {
    let (condition, weak) = check_excitation(stack)?;
    let Irls {
        pi,
        w,
        scale,
        iterations,
    } = irls(stack, &weak)?;
    let res = stack.residuals(pi.as_slice());
    let (information, _) = normal(stack, &w);
    Ok(Fit {
        pi: pi.iter().copied().collect(),
        sd: sandwich_sd(stack, &w, &res, &information),
        condition,
        weak,
        scale,
        outliers: outlier_fraction(&res, scale),
        iterations,
        information,
    })
}

/// Enough equations, and every direction excited: the condition number and the
/// weak directions of the unweighted information matrix.
fn check_excitation(stack: &Stack) -> Result<(f64, Weak), FitError> {
    let r = stack.n_base;
    if stack.y.len() < 2 * r {
        return Err(FitError::TooFewRows {
            rows: stack.rows(),
            params: r,
        });
    }
    let (h, _) = normal(stack, &vec![1.0; stack.y.len()]);
    let (cond, weak) = excitation(&h);
    let dead: Weak = weak.iter().filter(|(l, _)| *l < NOT_EXCITED).cloned().collect();
    if !dead.is_empty() {
        return Err(FitError::NotExcited { weak: dead });
    }
    Ok((cond, weak))
}

/// The converged IRLS state.
struct Irls {
    pi: DVector<f64>,
    /// Per equation: Huber's weight over the channel's σ².
    w: Vec<f64>,
    scale: [f64; 2],
    iterations: usize,
}

/// Iteratively reweighted least squares: solve the weighted normal equations,
/// re-estimate each channel's robust scale, re-weight; until π moves by ≤ 1e-8
/// relative (at most 50 rounds).
fn irls(stack: &Stack, weak: &[(f64, Vec<usize>)]) -> Result<Irls, FitError> {
    let mut w = vec![1.0; stack.y.len()];
    let mut pi = DVector::zeros(stack.n_base);
    let mut scale = [1.0; 2];
    let y_rms = rms(&stack.y);
    for it in 0..50 {
        let (h, b) = normal(stack, &w);
        let new = solve(&h, &b).ok_or_else(|| FitError::NotExcited { weak: weak.to_vec() })?;
        let converged = it > 0 && settled(&new, &pi);
        pi = new;
        let res = stack.residuals(pi.as_slice());
        scale = robust_scales(&res, y_rms);
        huber_weights(&res, scale, &mut w);
        if converged {
            return Ok(Irls {
                pi,
                w,
                scale,
                iterations: it + 1,
            });
        }
    }
    Ok(Irls {
        pi,
        w,
        scale,
        iterations: 50,
    })
}

/// Every entry moved by at most 1e-8 of its size.
fn settled(new: &DVector<f64>, old: &DVector<f64>) -> bool {
    new.iter()
        .zip(old.iter())
        .all(|(a, o)| (a - o).abs() <= 1e-8 * a.abs().max(o.abs()).max(1e-300))
}

/// Per channel 1.4826·MAD of the residuals; a floor keeps an exact
/// (noise-free) fit from dividing by zero.
fn robust_scales(res: &[f64], y_rms: [f64; 2]) -> [f64; 2] {
    std::array::from_fn(|c| mad_scale(res, c).max(1e-13 * y_rms[c]).max(f64::MIN_POSITIVE))
}

/// Huber's weight ψ(u)/u over σ_c² per equation, u = r/σ_c.
fn huber_weights(res: &[f64], scale: [f64; 2], w: &mut [f64]) {
    for (e, r) in res.iter().enumerate() {
        let s = scale[e % 2];
        let u = (r / s).abs();
        w[e] = if u <= HUBER_K { 1.0 } else { HUBER_K / u } / (s * s);
    }
}

/// The 1σ per parameter from the block sandwich H⁻¹ (Σ_b g_b g_bᵀ) H⁻¹ · m/(m − r),
/// g_b = Σ_{equations in block b} w a r; infinite when H is singular.
fn sandwich_sd(stack: &Stack, w: &[f64], res: &[f64], h: &DMatrix<f64>) -> Vec<f64> {
    let r = stack.n_base;
    let m = stack.y.len();
    let mut meat = DMatrix::<f64>::zeros(r, r);
    let mut g = DVector::<f64>::zeros(r);
    let mut current = stack.block.first().copied().unwrap_or(0);
    let flush = |g: &mut DVector<f64>, meat: &mut DMatrix<f64>| {
        *meat += &*g * g.transpose();
        g.fill(0.0);
    };
    for (row, &blk) in stack.block.iter().enumerate() {
        if blk != current {
            flush(&mut g, &mut meat);
            current = blk;
        }
        for e in [2 * row, 2 * row + 1] {
            let k = w[e] * res[e];
            for (gi, a) in g.iter_mut().zip(&stack.a[e * r..(e + 1) * r]) {
                *gi += k * a;
            }
        }
    }
    flush(&mut g, &mut meat);
    let dof = (m as f64 / (m - r).max(1) as f64).max(1.0);
    match h.clone().try_inverse() {
        Some(hi) => {
            let cov = &hi * meat * &hi * dof;
            (0..r).map(|i| cov[(i, i)].max(0.0).sqrt()).collect()
        }
        None => vec![f64::INFINITY; r],
    }
}

/// The fraction of equations beyond 3 robust σ.
fn outlier_fraction(res: &[f64], scale: [f64; 2]) -> f64 {
    let beyond = res
        .iter()
        .enumerate()
        .filter(|(e, r)| (*r / scale[e % 2]).abs() > 3.0)
        .count();
    beyond as f64 / res.len().max(1) as f64
}
