//! One instant: status checks, the generated Phi_d2 (Eq. 42) and first-order
//! uncertainty propagation Σ_out = J Σ_in Jᵀ through `phi_d2_jacobian`.

use std::fmt;

use nalgebra::{SMatrix, Vector2};

use crate::runtime::{DriveMotion, Estimate, EvalError, Variant};

/// Why a row has (or has no) loads. `Ok` rows carry values; every other status
/// leaves the value cells empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Ok,
    /// A cylinder length outside the spec's `stroke` (the cylinder's name).
    OutOfStroke(&'static str),
    /// The named triangle of the linkage cannot close at these lengths.
    NoAssembly(&'static str),
    /// The estimate is singular (or not finite) here.
    Singular,
    /// The row's input is unusable: the column name, or `too_few_rows` (no
    /// polynomial fit possible), `time_not_increasing`, `non_finite`.
    BadInput(&'static str),
}

impl Status {
    pub fn is_ok(&self) -> bool {
        matches!(self, Status::Ok)
    }

    /// The reason's kind without its detail (`out_of_stroke`, `no_assembly`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::OutOfStroke(_) => "out_of_stroke",
            Status::NoAssembly(_) => "no_assembly",
            Status::Singular => "singular",
            Status::BadInput(_) => "bad_input",
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Status::Ok => f.write_str("ok"),
            Status::OutOfStroke(c) => write!(f, "out_of_stroke:{c}"),
            Status::NoAssembly(t) => write!(f, "no_assembly:{t}"),
            Status::Singular => f.write_str("singular"),
            Status::BadInput(w) => write!(f, "bad_input:{w}"),
        }
    }
}

/// The drive cylinders' pin-to-pin stroke ranges (m) and names, in drive order.
#[derive(Debug, Clone)]
pub struct Strokes {
    pub names: [&'static str; 2],
    pub range: [[f64; 2]; 2],
}

impl Strokes {
    /// From the spec's drive cylinders (names are leaked once: a handful of bytes
    /// per process, so statuses stay `Copy`).
    pub fn from_spec(spec: &linkgen_spec::Spec) -> Option<Self> {
        let c = spec.drive_cylinders();
        if c.len() != 2 {
            return None;
        }
        let leak = |s: &str| -> &'static str { Box::leak(s.to_owned().into_boxed_str()) };
        Some(Strokes {
            names: [leak(&c[0].name), leak(&c[1].name)],
            range: [c[0].stroke, c[1].stroke],
        })
    }

    pub fn check(&self, l: [f64; 2]) -> Result<(), Status> {
        for i in 0..2 {
            let [lo, hi] = self.range[i];
            if !(l[i] >= lo && l[i] <= hi) {
                return Err(Status::OutOfStroke(self.names[i]));
            }
        }
        Ok(())
    }
}

/// Input covariance, block by block: per drive channel (s_v, l_lift, l_tilt) the
/// 3×3 covariance of (q, q̇, q̈); the cylinder-force variances; the pitch variance.
/// Channels are independent of each other.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InputCovariance {
    pub channel: [[[f64; 3]; 3]; 3],
    pub force: [f64; 2],
    pub phi0: f64,
}

/// The loads at one instant, with their 1σ when a covariance was given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    pub status: Status,
    pub estimate: Option<Estimate>,
    /// 4×12 Jacobian (present whenever a covariance was given and the status is ok).
    pub jacobian: Option<SMatrix<f64, 4, 12>>,
    pub sd: Option<[f64; 4]>,
}

impl Evaluation {
    pub fn failed(status: Status) -> Self {
        Evaluation {
            status,
            estimate: None,
            jacobian: None,
            sd: None,
        }
    }
}

fn finite_estimate(e: &Estimate) -> bool {
    e.f_vehicle.is_finite() && e.f_buck_x0.is_finite() && e.f_buck_y0.is_finite() && e.m_buck3.is_finite()
}

fn eval_error(e: EvalError) -> Status {
    match e {
        EvalError::NoAssembly { triangle } => Status::NoAssembly(triangle),
        EvalError::Singular { .. } => Status::Singular,
        EvalError::NonFinite { .. } => Status::BadInput("non_finite"),
    }
}

/// Σ_out = J Σ_in Jᵀ for the block-diagonal Σ_in of [`InputCovariance`].
pub fn propagate(j: &SMatrix<f64, 4, 12>, cov: &InputCovariance) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for c in 0..3 {
        let s = &cov.channel[c];
        if s.iter().flatten().all(|x| *x == 0.0) {
            continue;
        }
        let cols = [c, 3 + c, 6 + c];
        // M = J_c Σ_c (4×3), then out += M J_cᵀ.
        let mut m = [[0.0; 3]; 4];
        for r in 0..4 {
            for b in 0..3 {
                m[r][b] = (0..3).map(|a| j[(r, cols[a])] * s[a][b]).sum();
            }
        }
        for r in 0..4 {
            for q in 0..4 {
                out[r][q] += (0..3).map(|b| m[r][b] * j[(q, cols[b])]).sum::<f64>();
            }
        }
    }
    let mut rank_one = |col: usize, var: f64| {
        if var != 0.0 {
            for r in 0..4 {
                for q in 0..4 {
                    out[r][q] += var * j[(r, col)] * j[(q, col)];
                }
            }
        }
    };
    rank_one(9, cov.force[0]);
    rank_one(10, cov.force[1]);
    rank_one(11, cov.phi0);
    out
}

/// The full evaluation of one instant: stroke check, Phi_d2 (its Jacobian and
/// the propagated 1σ when `cov` is given), and the no-silent-NaN check.
pub fn evaluate(
    variant: &dyn Variant,
    strokes: &Strokes,
    m: &DriveMotion,
    f: [f64; 2],
    phi_r: f64,
    phi0: f64,
    cov: Option<&InputCovariance>,
) -> Evaluation {
    let finite_in = m.q.iter().chain(m.qd.iter()).chain(m.qdd.iter()).all(|x| x.is_finite())
        && f.iter().all(|x| x.is_finite())
        && phi_r.is_finite()
        && phi0.is_finite();
    if !finite_in {
        return Evaluation::failed(Status::BadInput("non_finite"));
    }
    if let Err(s) = strokes.check([m.q[1], m.q[2]]) {
        return Evaluation::failed(s);
    }
    let fv = Vector2::new(f[0], f[1]);
    match cov {
        None => match variant.phi_d2(m, &fv, phi_r, phi0) {
            Err(e) => Evaluation::failed(eval_error(e)),
            Ok(e) if !finite_estimate(&e) => Evaluation::failed(Status::Singular),
            Ok(e) => Evaluation {
                status: Status::Ok,
                estimate: Some(e),
                jacobian: None,
                sd: None,
            },
        },
        Some(cov) => match variant.phi_d2_jacobian(m, &fv, phi_r, phi0) {
            Err(e) => Evaluation::failed(eval_error(e)),
            Ok(ej) => {
                if !finite_estimate(&ej.estimate) || !ej.jacobian.iter().all(|x| x.is_finite()) {
                    return Evaluation::failed(Status::Singular);
                }
                let s = propagate(&ej.jacobian, cov);
                let sd = [0, 1, 2, 3].map(|i| s[i][i].max(0.0).sqrt());
                if !sd.iter().all(|x| x.is_finite()) {
                    return Evaluation::failed(Status::Singular);
                }
                Evaluation {
                    status: Status::Ok,
                    estimate: Some(ej.estimate),
                    jacobian: Some(ej.jacobian),
                    sd: Some(sd),
                }
            }
        },
    }
}
