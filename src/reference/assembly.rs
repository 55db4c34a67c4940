//! Position analysis: Newton–Raphson on Φ(q) = 0 for a given drive position,
//! with a continuation fallback (the drive ramped in sub-steps from the
//! guess's own drive values) and an assembly-mode guard.
//!
//! The guard: along any motion that avoids singular configurations det Φ_q
//! keeps its sign, so a converged pose whose det Φ_q has the other sign than
//! at the spec's reference configuration lies in another assembly mode
//! (a flipped loop) and is rejected.

use nalgebra::{DMatrix, DVector, Dyn, LU};

use super::constraints::{driver_value, jacobian, residual};
use super::topology::Topology;

/// Newton stops once max |Φ| ≤ TOL_REL · scale (scale ≈ the largest coordinate, m).
const TOL_REL: f64 = 1e-13;
const MAX_ITER: usize = 40;
/// Largest rotation per Newton step (rad): keeps a far guess from leaping
/// across to another assembly mode.
const MAX_TURN: f64 = 0.3;
/// Continuation sub-step counts tried after a direct Newton solve fails.
const SUBSTEPS: [usize; 4] = [1, 4, 16, 64];
/// LU pivot ratio below which Φ_q counts as singular.
pub const PIVOT_RATIO_MIN: f64 = 1e-10;

pub type Lu = LU<f64, Dyn, Dyn>;

/// A failed assembly: the smallest constraint residual reached by the
/// attempts that did not converge, and whether some attempt converged but
/// only into another assembly mode.
#[derive(Debug, Clone, Copy)]
pub struct Failure {
    pub residual: f64,
    pub mode_flip: bool,
}

/// The drive position (s_v, l_1, l_2) a configuration realises.
pub fn drive_of(topo: &Topology, q: &[f64]) -> [f64; 3] {
    let mut d = [0.0; 3];
    for c in &topo.constraints {
        if let Some((slot, value)) = driver_value(c, q) {
            d[slot] = value;
        }
    }
    d
}

/// Φ_q at q and its LU factorisation.
pub fn factor(topo: &Topology, q: &[f64]) -> (DMatrix<f64>, Lu) {
    let n = q.len();
    let mut jac = DMatrix::zeros(n, n);
    jacobian(&topo.constraints, q, &mut jac);
    let lu = jac.clone().lu();
    (jac, lu)
}

/// min |U_ii| / max |U_ii| of the LU: a cheap conditioning indicator.
pub fn pivot_ratio(lu: &Lu) -> f64 {
    let u = lu.u();
    let d = u.diagonal();
    let (lo, hi) = d.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), x| {
        (lo.min(x.abs()), hi.max(x.abs()))
    });
    if hi > 0.0 && lo.is_finite() {
        lo / hi
    } else {
        0.0
    }
}

/// Sign of det Φ_q (0 when singular).
pub fn mode_sign(lu: &Lu) -> f64 {
    let det = lu.determinant();
    if det > 0.0 {
        1.0
    } else if det < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// max |Φ(q)| at drive position `drive`.
pub fn residual_norm(topo: &Topology, q: &[f64], drive: &[f64; 3]) -> f64 {
    let mut phi = DVector::zeros(q.len());
    residual(&topo.constraints, q, drive, &mut phi);
    phi.amax()
}

/// Plain Newton–Raphson from q (updated in place).
fn newton(topo: &Topology, drive: &[f64; 3], q: &mut DVector<f64>) -> Result<(), Failure> {
    let n = q.len();
    let tol = TOL_REL * topo.scale;
    let mut phi = DVector::zeros(n);
    let mut jac = DMatrix::zeros(n, n);
    let mut best = f64::INFINITY;
    for _ in 0..MAX_ITER {
        residual(&topo.constraints, q.as_slice(), drive, &mut phi);
        let norm = phi.amax();
        if !norm.is_finite() {
            break;
        }
        best = best.min(norm);
        if norm <= tol {
            return Ok(());
        }
        jacobian(&topo.constraints, q.as_slice(), &mut jac);
        phi.neg_mut();
        let Some(mut dq) = jac.clone().lu().solve(&phi) else {
            break;
        };
        let turn = (0..n / 3).fold(0.0_f64, |m, b| m.max(dq[3 * b + 2].abs()));
        if !turn.is_finite() {
            break;
        }
        if turn > MAX_TURN {
            dq *= MAX_TURN / turn;
        }
        *q += dq;
    }
    Err(Failure {
        residual: best,
        mode_flip: false,
    })
}

/// Ramps the drive from `from` to `to` in `steps` equal sub-steps, Newton at each.
fn continuation(
    topo: &Topology,
    from: &[f64; 3],
    to: &[f64; 3],
    steps: usize,
    q: &mut DVector<f64>,
) -> Result<(), Failure> {
    for k in 1..=steps {
        let f = k as f64 / steps as f64;
        let d = if k == steps {
            *to
        } else {
            std::array::from_fn(|i| from[i] + (to[i] - from[i]) * f)
        };
        newton(topo, &d, q)?;
    }
    Ok(())
}

/// Assembles at `drive` from `guess`, keeping the assembly mode `mode`
/// (the sign of det Φ_q at the reference configuration).
/// Returns the pose with its Φ_q and LU.
pub fn assemble(
    topo: &Topology,
    drive: &[f64; 3],
    guess: &[f64],
    mode: f64,
) -> Result<(DVector<f64>, DMatrix<f64>, Lu), Failure> {
    let start = drive_of(topo, guess);
    let mut best = f64::INFINITY;
    let mut mode_flip = false;
    for steps in SUBSTEPS {
        let mut q = DVector::from_column_slice(guess);
        match continuation(topo, &start, drive, steps, &mut q) {
            Ok(()) => {
                let (jac, lu) = factor(topo, q.as_slice());
                if mode_sign(&lu) == mode {
                    return Ok((q, jac, lu));
                }
                // Converged into another assembly mode: retry with finer steps.
                mode_flip = true;
            }
            Err(f) => best = best.min(f.residual),
        }
    }
    Err(Failure {
        residual: if best.is_finite() { best } else { f64::MAX },
        mode_flip,
    })
}
