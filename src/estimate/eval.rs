//! One instant: status checks, the generated Phi_d2 (Eq. 42), its conditioning
//! figure, and first-order uncertainty propagation through `phi_d2_jacobian`:
//! Σ_out = J Σ_in Jᵀ for the noise, plus the differentiator's bias bound carried
//! through |J|.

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
    /// Values are written, but the row is past the conditioning threshold: near the
    /// estimator's singular load direction, or its 1σ above the limits (a share of the
    /// run's load scale by default, or the user's limit on F_buck).
    IllConditioned,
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
            Status::IllConditioned => "ill_conditioned",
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
            Status::IllConditioned => f.write_str("ill_conditioned"),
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
/// Channels are independent of each other. `bias` is the differentiator's bias
/// bound on (q, q̇, q̈) per channel, not a variance: it is added through |J|.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InputCovariance {
    pub channel: [[[f64; 3]; 3]; 3],
    pub bias: [[f64; 3]; 3],
    pub force: [f64; 2],
    /// Bias bound of each smoothed cylinder force (0 for raw forces), added through |J|
    /// with `bias`.
    pub force_bias: [f64; 2],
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
    /// Conditioning figure κ = 1/|sin(φ_R − θ_s)| (≥ 1; NaN when there is no estimate).
    pub cond: f64,
}

impl Evaluation {
    pub fn failed(status: Status) -> Self {
        Evaluation {
            status,
            estimate: None,
            jacobian: None,
            sd: None,
            cond: f64::NAN,
        }
    }
}

/// When a row with values is `ill_conditioned`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditioning {
    /// Largest conditioning figure κ still `ok`.
    pub max_cond: f64,
    /// Largest 1σ of |F_buck| (N) still `ok`, when σ is computed.
    pub max_sd_buck: Option<f64>,
    /// Largest 1σ of F_vehicle and of |F_buck| still `ok`, as a share of the run's load
    /// scale ([`LoadScale`]), when σ is computed.
    pub max_sd_share: Option<f64>,
    /// The run's load scale so far (F_vehicle, F_buck), N: set by the caller from its
    /// [`LoadScale`] before each row.
    pub scale: [f64; 2],
}

/// Default largest κ: within asin(1/4) ≈ 14.5° of the singular load direction a row
/// is ill-conditioned.
pub const DEFAULT_MAX_COND: f64 = 4.0;

/// Default largest 1σ as a share of the load scale: 1.5 %, so that an `ok` row's error
/// reaches 5 % of the run's peak load only beyond 3.3σ.
pub const DEFAULT_MAX_SD_SHARE: f64 = 0.015;

/// Lower confidence bounds are taken this many σ below the estimate.
const SCALE_SIGMAS: f64 = 3.0;

impl Default for Conditioning {
    fn default() -> Self {
        Conditioning {
            max_cond: DEFAULT_MAX_COND,
            max_sd_buck: None,
            max_sd_share: Some(DEFAULT_MAX_SD_SHARE),
            scale: [0.0; 2],
        }
    }
}

/// The run's load scale, known without the truth: per load (F_vehicle, |F_buck|), the
/// largest lower confidence bound |F̂| − 3σ over the rows so far (at least 0). The
/// true peak is at least that (but for a > 3σ error), so a σ below a share of it is
/// below that share of the true peak. It only grows, row by row, in time order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoadScale {
    pub peak: [f64; 2],
}

/// Lower confidence bounds (F_vehicle, |F_buck|) of one row's loads.
fn lower_bounds(e: &Estimate, sd: &[f64; 4]) -> [f64; 2] {
    let b = e.f_buck_x0.hypot(e.f_buck_y0);
    [
        (e.f_vehicle.abs() - SCALE_SIGMAS * sd[0]).max(0.0),
        (b - SCALE_SIGMAS * sd[1].hypot(sd[2])).max(0.0),
    ]
}

impl LoadScale {
    /// Takes in a row's loads and σ (rows without σ leave the scale as it is).
    pub fn update(&mut self, e: &Evaluation) {
        if let (Some(est), Some(sd)) = (&e.estimate, &e.sd) {
            let l = lower_bounds(est, sd);
            for i in 0..2 {
                if l[i].is_finite() {
                    self.peak[i] = self.peak[i].max(l[i]);
                }
            }
        }
    }
}

/// The conditioning figure of Eq. 40. The load is solved for along u(φ_R), and only
/// that column of the solve depends on φ_R, linearly in (cos φ_R, sin φ_R); so for any
/// linkage |F_buck(φ)| = |N| / (D |sin(φ − θ_s)|), with N and D free of φ and θ_s the
/// singular direction (θ2 for the paper's Z-bar). One more evaluation at φ_R + π/2
/// gives |cot(φ_R − θ_s)| = |F_buck(φ_R)| / |F_buck(φ_R + π/2)|, and
/// κ = 1/|sin(φ_R − θ_s)| = √(1 + cot²). With no net load at these forces (N = 0) the
/// ratio is taken at zero cylinder forces, where gravity loads the numerator instead.
pub fn conditioning(
    variant: &dyn Variant,
    m: &DriveMotion,
    f: &Vector2<f64>,
    phi_r: f64,
    phi0: f64,
    e: &Estimate,
) -> f64 {
    let mag = |e: &Estimate| e.f_buck_x0.hypot(e.f_buck_y0);
    let quarter = phi_r + std::f64::consts::FRAC_PI_2;
    let ratio = |a: f64, b: f64| (1.0 + (a / b).powi(2)).sqrt();
    let (a, b) = (
        mag(e),
        variant.phi_d2(m, f, quarter, phi0).map(|x| mag(&x)).unwrap_or(f64::NAN),
    );
    if b > 0.0 && a.is_finite() && b.is_finite() {
        return ratio(a, b);
    }
    let zero = Vector2::zeros();
    match (
        variant.phi_d2(m, &zero, phi_r, phi0),
        variant.phi_d2(m, &zero, quarter, phi0),
    ) {
        (Ok(x), Ok(y)) if mag(&y) > 0.0 => ratio(mag(&x), mag(&y)),
        _ => f64::INFINITY,
    }
}

pub(super) fn finite_estimate(e: &Estimate) -> bool {
    e.f_vehicle.is_finite() && e.f_buck_x0.is_finite() && e.f_buck_y0.is_finite() && e.m_buck3.is_finite()
}

pub(super) fn eval_error(e: EvalError) -> Status {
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
    // Bias bound: the worst case adds up through |J|, then joins the noise in quadrature.
    for r in 0..4 {
        let b: f64 = (0..3)
            .flat_map(|c| (0..3).map(move |d| (c, d)))
            .map(|(c, d)| j[(r, 3 * d + c)].abs() * cov.bias[c][d])
            .sum::<f64>()
            + j[(r, 9)].abs() * cov.force_bias[0]
            + j[(r, 10)].abs() * cov.force_bias[1];
        out[r][r] += b * b;
    }
    out
}

/// `ok`, or `ill_conditioned` for κ above its limit, or a 1σ above the absolute limit on
/// F_buck or above the share limit of the load scale (which includes this row's own
/// lower bound).
pub(super) fn status_of(k: f64, loads: Option<(&Estimate, &[f64; 4])>, c: &Conditioning) -> Status {
    let mut past = !(k <= c.max_cond);
    if let Some((e, sd)) = loads {
        let sd_buck = sd[1].hypot(sd[2]);
        if let Some(m) = c.max_sd_buck {
            past |= !(sd_buck <= m);
        }
        if let Some(share) = c.max_sd_share {
            let own = lower_bounds(e, sd);
            let scale = [c.scale[0].max(own[0]), c.scale[1].max(own[1])];
            past |= !(sd[0] <= share * scale[0]) || !(sd_buck <= share * scale[1]);
        }
    }
    if past {
        Status::IllConditioned
    } else {
        Status::Ok
    }
}

/// The full evaluation of one instant: stroke check, Phi_d2 (its Jacobian and
/// the propagated 1σ when `cov` is given), and the no-silent-NaN check.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    variant: &dyn Variant,
    strokes: &Strokes,
    m: &DriveMotion,
    f: [f64; 2],
    phi_r: f64,
    phi0: f64,
    cov: Option<&InputCovariance>,
    cond: &Conditioning,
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
            Ok(e) => {
                let k = conditioning(variant, m, &fv, phi_r, phi0, &e);
                Evaluation {
                    status: status_of(k, None, cond),
                    estimate: Some(e),
                    jacobian: None,
                    sd: None,
                    cond: k,
                }
            }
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
                let k = conditioning(variant, m, &fv, phi_r, phi0, &ej.estimate);
                Evaluation {
                    status: status_of(k, Some((&ej.estimate, &sd)), cond),
                    estimate: Some(ej.estimate),
                    jacobian: Some(ej.jacobian),
                    sd: Some(sd),
                    cond: k,
                }
            }
        },
    }
}
