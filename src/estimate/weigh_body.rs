//! `linkgen weigh --method body` (the default): the payload weighed as a rigid
//! body in the bucket, its inertia and weight through the generated regressor.
//!
//! Model. The drive forces are linear in the standard parameters π (per body m,
//! m c_x, m c_y, izz_o in the body frame): (F_vehicle, F_lift, F_tilt) = Y(motion, φ0) π.
//! A payload of mass m_p whose centre of mass is at c (bucket frame) with radius of
//! gyration k adds m_p (1, c_x, c_y, |c|² + k²) to the bucket's four parameters, so
//! F_cyl = Y π_spec + m_p y_p(c), y_p = Y_bucket (1, c_x, c_y, |c|² + k²): the same
//! generated Y, never a second derivation. With c = c_nom + δc and θ = (m_p, m_p δc_x,
//! m_p δc_y) this is linear in θ to first order in δc:
//! F_cyl − Y π_spec = A θ, A = Y_bucket [u_m u_x u_y], u_m = (1, c_x, c_y, |c|² + k²),
//! u_x = (0, 1, 0, 2 c_x), u_y = (0, 0, 1, 2 c_y) at c_nom.
//!
//! Fit. Over the averaged span of a lift phase (the same phase rule and trims as the
//! weight method), θ̂ = (Σ Aᵀ W A + P)⁻¹ Σ Aᵀ W r on both cylinder equations, with
//! r = F_cyl − Y π_spec from the filtered motion, W the per-row inverse noise variance
//! of each equation, and the prior P = diag(0, p, p), p = 1/(m̂ σ_c)², that holds δc
//! to the spec's `com_sd` where the lift does not tell it.
//!
//! σ. θ̂ − θ = H⁻¹ (Σ Aᵀ W δr − P θ_δc), H = Σ AᵀWA + P, to first order. δr carries
//! every sample's sensor noise through the filter windows (the same exact accounting
//! as the weight method: per raw sample, its weight through every row whose window
//! holds it), the force noise and φ0; θ_δc has covariance P⁻¹. So
//! cov θ̂ = H⁻¹ (S + P) H⁻¹, S the noise part. The Jacobian of the predicted forces
//! with respect to the motion, needed for δr, comes from one more evaluation of Y
//! per input ([`row_model`]: exact in q̈ and φ0, one-sided in q and q̇).
//!
//! Bias. Per row the filter gives, per channel and derivative order, a worst-case
//! bound |δx| ≤ β_x (from an estimate of max|q⁽⁴⁾|) and a signed leading-order
//! estimate δx ≈ λ_x (β_d q⁽⁴⁾ at the row, 0 where q⁽⁴⁾ is not significant; see
//! bandwidth.rs). Through the fit, a row's input bias moves m̂ by
//! h₀ · Σ_i w_i A_i ∂r_i/∂x δx, h₀ the first row of H⁻¹. The signed sum of
//! λ over rows and inputs, times the bound's safety factor, is the bias in the
//! σ (`bias_kg`, joined in quadrature): a ramp's q⁽⁴⁾ changes sign within the
//! ramp, and its effects cancel in the fit as they do in this sum. The sum of
//! |·| of β over rows and inputs is the worst case over every sign pattern
//! (`bias_bound_kg`, beside the σ): on the loading cycles it is 6–12× the noise σ
//! while the errors stay within the noise (docs/estimate.md has the figures).
//!
//! Residual. χ²/dof of the weighted fit, ≈ 1 when only sensor noise is left; a
//! cycle above `--max-residual` is flagged: the payload moved, the machine hit a
//! bump, or the bucket dug while lifting.
//!
//! Not in σ: the differentiator's bias beyond leading order (its worst case is
//! `bias_bound_kg`), a sensor's calibration bias, the radius of gyration's error (second order through the
//! bucket's angular acceleration) and δc beyond first order.

use std::io::Write;

use nalgebra::{Matrix3, Vector3};

use super::bandwidth::BIAS_SAFETY;
use super::lift_phase;
use super::payload_column::PayloadColumns;
use super::pipeline::{Evaluated, NoiseSd};
use super::weigh::{weigh_log, write_cycle_table, Cycle, WeighArgs, WeighSummary};
use super::{EstimateError, Purpose, Session};
use crate::runtime::{DriveMotion, Linkage};

/// How `weigh` models the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Method {
    /// A rigid body in the bucket: its weight and inertia through the generated
    /// regressor, fitted on both cylinder equations.
    #[default]
    Body,
    /// A force along gravity without inertia (m = F_buck · ĝ / g per row, averaged).
    Weight,
}

/// What the body fit adds to a weighed cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFit {
    /// √(χ²/dof) of the weighted fit (≈ 1 with sensor noise only); None without noise flags.
    pub residual: Option<f64>,
    /// RMS of the unweighted residuals of the lift and tilt equations, N.
    pub rms_n: [f64; 2],
    /// `residual` above `--max-residual`.
    pub flagged: bool,
    /// Fitted shift of the payload's centre of mass from the nominal, bucket frame, m.
    pub com_shift: [f64; 2],
    /// The parts of the 1σ: sensor noise, and the centre of mass's uncertainty, kg.
    pub sd_noise_kg: Option<f64>,
    pub sd_com_kg: Option<f64>,
    /// Worst-case bound of the differentiator's bias on the payload, kg (|·| over
    /// rows and inputs; not part of the 1σ).
    pub bias_bound_kg: Option<f64>,
    /// The differentiator's leading-order bias on the payload (signed over the rows,
    /// its magnitude times the bound's safety factor), kg: part of the 1σ.
    pub bias_kg: Option<f64>,
}

/// The payload model of one compiled linkage: the spec's standard parameters,
/// the bucket's columns of Y and the nominal payload.
#[derive(Debug, Clone)]
pub struct PayloadModel {
    n_std: usize,
    pi_spec: Vec<f64>,
    /// The bucket's columns of Y and u_m, u_x, u_y (see the module doc).
    columns: PayloadColumns,
    com_sd: f64,
}

impl PayloadModel {
    /// From a compiled linkage, the body carrying the payload and the `[payload]` entry.
    pub fn new(linkage: &dyn Linkage, body: &str, payload: &linkgen_spec::PayloadSpec) -> Result<Self, String> {
        let names = linkage.standard_names();
        let values = linkage.default_param_values();
        let pnames = linkage.param_names();
        let param = |n: String| -> Result<f64, String> {
            pnames
                .iter()
                .position(|p| *p == n)
                .map(|i| values[i])
                .ok_or_else(|| format!("the compiled linkage has no parameter `{n}`"))
        };
        let mut pi_spec = Vec::with_capacity(names.len());
        for n in names {
            // π per body from the spec's m, com and izz about the com (izz_o = izz + m |c|²).
            let v = if let Some(b) = n.strip_prefix("izz_o_") {
                let (m, cx, cy) = (
                    param(format!("m_{b}"))?,
                    param(format!("com_{b}_x"))?,
                    param(format!("com_{b}_y"))?,
                );
                param(format!("izz_{b}"))? + m * (cx * cx + cy * cy)
            } else if let Some(b) = n.strip_prefix("mx_") {
                param(format!("m_{b}"))? * param(format!("com_{b}_x"))?
            } else if let Some(b) = n.strip_prefix("my_") {
                param(format!("m_{b}"))? * param(format!("com_{b}_y"))?
            } else if let Some(b) = n.strip_prefix("m_") {
                param(format!("m_{b}"))?
            } else {
                return Err(format!("unexpected standard parameter `{n}`"));
            };
            pi_spec.push(v);
        }
        Ok(PayloadModel {
            n_std: names.len(),
            pi_spec,
            columns: PayloadColumns::new(linkage, body, payload)?,
            com_sd: payload.com_sd,
        })
    }

    /// The number of fitted parameters: m_p alone when the position is exact.
    fn n_theta(&self) -> usize {
        if self.com_sd > 0.0 {
            3
        } else {
            1
        }
    }

    /// From a row-major 3 × n_std Y: the predicted cylinder forces without payload
    /// (rows F_lift, F_tilt) and A (2 × 3).
    fn split(&self, y: &[f64]) -> ([f64; 2], [[f64; 3]; 2]) {
        let n = self.n_std;
        let f0 = std::array::from_fn(|i| {
            let row = &y[(1 + i) * n..(2 + i) * n];
            row.iter().zip(&self.pi_spec).map(|(y, p)| y * p).sum()
        });
        (f0, self.columns.of(y))
    }
}

/// Per-row gradients of the predicted forces: ∂F0/∂x and ∂A[·][0]/∂x (the m_p column,
/// which carries the payload's own dependence on the motion), x = 3 d + c for the
/// derivative order d (q, q̇, q̈) of channel c, then φ0 (x = 9).
struct RowModel {
    f0: [f64; 2],
    a: [[f64; 3]; 2],
    g0: [[f64; 10]; 2],
    gm: [[f64; 10]; 2],
}

/// Fixed scratch for Y and one perturbed Y (allocated once per run).
struct Scratch {
    y: Vec<f64>,
    yp: Vec<f64>,
}

/// The forward step per derivative order (q, q̇, q̈), relative to 1 + |value|. Y is
/// affine in q̈ (the Lagrange equations, Eq. 28, are linear in the accelerations,
/// and the drive-to-joint map of q̈ is affine), so a unit step is exact there. Y is
/// quadratic in q̇ and smooth in q: there the one-sided error is O(h), about 1e-6
/// of the derivative at these steps (rounding is about as large), far below what
/// the σ needs. φ0 is handled apart (exact, see [`row_model`]).
const STEP: [f64; 3] = [1e-8, 1e-7, 1.0];

/// Y at the row and its derivatives with respect to the ten inputs: 10 more
/// evaluations of the generated regressor (9 without φ0 noise), one per input.
/// φ0 enters Y only through gravity, g (−sin φ0, −cos φ0) in the vehicle frame,
/// which is linear in that vector; its φ0-derivative is the same vector turned
/// by π/2, so ∂Y/∂φ0 = Y(q, 0, 0, φ0 + π/2) exactly.
fn row_model(
    linkage: &dyn Linkage,
    model: &PayloadModel,
    m: &DriveMotion,
    phi0: f64,
    with_phi0: bool,
    s: &mut Scratch,
) -> Option<RowModel> {
    linkage.regressor_into(m, phi0, &mut s.y).ok()?;
    let (f0, a) = model.split(&s.y);
    let mut g0 = [[0.0; 10]; 2];
    let mut gm = [[0.0; 10]; 2];
    for x in 0..9 {
        let (d, c) = (x / 3, x % 3);
        let mut mp = *m;
        let v = match d {
            0 => &mut mp.q[c],
            1 => &mut mp.qd[c],
            _ => &mut mp.qdd[c],
        };
        // The step as represented, so the difference quotient divides by what was added.
        let h = (*v + STEP[d] * (1.0 + v.abs())) - *v;
        *v += h;
        linkage.regressor_into(&mp, phi0, &mut s.yp).ok()?;
        let (fp, ap) = model.split(&s.yp);
        for i in 0..2 {
            g0[i][x] = (fp[i] - f0[i]) / h;
            gm[i][x] = (ap[i][0] - a[i][0]) / h;
        }
    }
    if with_phi0 {
        let still = DriveMotion {
            q: m.q,
            ..DriveMotion::default()
        };
        linkage
            .regressor_into(&still, phi0 + std::f64::consts::FRAC_PI_2, &mut s.yp)
            .ok()?;
        let (fp, ap) = model.split(&s.yp);
        for i in 0..2 {
            g0[i][9] = fp[i];
            gm[i][9] = ap[i][0];
        }
    }
    let finite = f0.iter().chain(a.iter().flatten()).all(|v| v.is_finite());
    finite.then_some(RowModel { f0, a, g0, gm })
}

/// One row's share of the differentiator's bias bound: w_i A_i of both equations,
/// and the motion gradients of F0 and of A's m_p column times each input's bound
/// (the filter's β per channel and derivative order).
#[derive(Debug, Clone, Copy, Default)]
struct BiasRow {
    wa: [[f64; 3]; 2],
    /// [F0 or A_m][equation][x], x = 3 d + c.
    gb: [[[f64; 9]; 2]; 2],
    /// The same gradients times each input's signed leading-order bias estimate.
    gl: [[[f64; 9]; 2]; 2],
}

impl BiasRow {
    /// The worst case of this row's bias on m̂ = h0 · θ̂ numerator: the bound adds up
    /// through |·| over the inputs (as for Phi_d2's σ).
    fn bound(&self, h0: &Vector3<f64>, m: f64) -> f64 {
        self.share(h0, m, &self.gb, true)
    }

    /// This row's signed leading-order bias on m̂ (the same sum without |·|): rows
    /// add up with their signs, so a bias that changes sign over a lift (a ramp's
    /// y'''' does) cancels as it does in the fit.
    fn lead(&self, h0: &Vector3<f64>, m: f64) -> f64 {
        self.share(h0, m, &self.gl, false)
    }

    /// Σ_x h0 · Σ_i w_i A_i (g_F0 + m g_Am)[i][x], each input's term through |·| when
    /// `worst`.
    fn share(&self, h0: &Vector3<f64>, m: f64, g: &[[[f64; 9]; 2]; 2], worst: bool) -> f64 {
        let s = [0, 1].map(|i| h0.dot(&Vector3::from(self.wa[i])));
        (0..9)
            .map(|x| {
                let v: f64 = (0..2).map(|i| s[i] * (g[0][i][x] + m * g[1][i][x])).sum();
                if worst {
                    v.abs()
                } else {
                    v
                }
            })
            .sum()
    }
}

/// The union of a row's channel fit windows (each channel has its own window,
/// chosen per row); the row itself for a channel without a filter.
struct UnionWindow {
    start: u64,
    len: usize,
    /// The row's position in the union.
    row: usize,
}

impl UnionWindow {
    fn of(e: &Evaluated<'_>) -> Self {
        let (mut start, mut hi) = (e.index, e.index + 1);
        for &(lo, n) in e.windows.iter().filter(|w| w.1 > 0) {
            start = start.min(lo);
            hi = hi.max(lo + n as u64);
        }
        UnionWindow {
            start,
            len: (hi - start) as usize,
            row: (e.index - start) as usize,
        }
    }

    /// The effective coefficient of raw sample j (union index) of channel c on a
    /// row quantity with motion gradient g: Σ_d g[3d + c] C_c[d][j].
    fn eff(&self, e: &Evaluated<'_>, g: &[f64; 10], c: usize, j: usize) -> f64 {
        let (gq, gd, gdd) = (g[c], g[3 + c], g[6 + c]);
        if e.config.given[c] {
            return if j == self.row { gq } else { 0.0 };
        }
        let [c0, c1, c2] = e.coeffs[c];
        let off = (e.windows[c].0.max(self.start) - self.start) as usize;
        let Some(jj) = j.checked_sub(off).filter(|&jj| jj < c0.len()) else {
            return 0.0;
        };
        if c == 0 && e.config.travel_velocity {
            gd * c0[jj] + gdd * c1[jj]
        } else {
            gq * c0[jj] + gd * c1[jj] + gdd * c2[jj]
        }
    }
}

/// Weights of the two equations: the inverse of each one's noise variance (force
/// noise plus the motion noise through the window), at a quick m_p of this row from
/// the lift equation at the nominal position.
fn weights(rm: &RowModel, r: [f64; 2], win: &UnionWindow, e: &Evaluated<'_>, nz: &NoiseSd) -> [f64; 2] {
    let m_row = if rm.a[0][0] != 0.0 {
        (r[0] / rm.a[0][0]).max(0.0)
    } else {
        0.0
    };
    std::array::from_fn(|i| {
        let g: [f64; 10] = std::array::from_fn(|x| rm.g0[i][x] + m_row * rm.gm[i][x]);
        let mut var = nz.force[i] * nz.force[i] + (g[9] * nz.phi0).powi(2);
        for c in 0..3 {
            let s = (0..win.len).map(|j| win.eff(e, &g, c, j).powi(2)).sum::<f64>();
            var += nz.channel[c] * nz.channel[c] * s;
        }
        if var > 0.0 {
            1.0 / var
        } else {
            1.0
        }
    })
}

/// A row waiting `trim` seconds before it may join the fit.
pub(crate) struct Pending {
    t: f64,
    rate: f64,
    a: [[f64; 3]; 2],
    w: [f64; 2],
    r: [f64; 2],
    /// First good-row index of its window and the window's length.
    start: u64,
    len: usize,
    /// The row's index, and how far before its row any window may start.
    index: u64,
    reach: u64,
    /// Per raw sample j of the window: for each channel c, the θ-numerator's
    /// sensitivity split as e0 + m_p e1 (3 + 3 numbers): 18 per sample.
    e: Vec<[f64; 18]>,
    /// φ0: the numerator's sensitivity, e0 + m_p e1.
    g_phi0: [[f64; 3]; 2],
    bias: BiasRow,
}

type Sym3 = Matrix3<f64>;

#[derive(Default)]
pub(crate) struct Accum {
    tally: lift_phase::Tally,
    n: Sym3,
    b: Vector3<f64>,
    rr: f64,
    /// Unweighted residual bookkeeping: Σ r_i², Σ r_i A_i, Σ A_i A_iᵀ per equation.
    raw_rr: [f64; 2],
    raw_ra: [Vector3<f64>; 2],
    raw_aa: [Sym3; 2],
    /// Per raw sample, the summed sensitivities (see [`Pending::e`]).
    a: lift_phase::Reached<[f64; 18]>,
    /// The noise part S = S00 + m (S01 + S01ᵀ) + m² S11.
    s00: Sym3,
    s01: Sym3,
    s11: Sym3,
    g_phi0_sum: [Vector3<f64>; 2],
}

impl Accum {
    fn flush(&mut self, e: &[f64; 18], noise: &NoiseSd) {
        for c in 0..3 {
            let v = noise.channel[c] * noise.channel[c];
            if v == 0.0 {
                continue;
            }
            let e0 = Vector3::new(e[6 * c], e[6 * c + 1], e[6 * c + 2]);
            let e1 = Vector3::new(e[6 * c + 3], e[6 * c + 4], e[6 * c + 5]);
            self.s00 += v * e0 * e0.transpose();
            self.s01 += v * e0 * e1.transpose();
            self.s11 += v * e1 * e1.transpose();
        }
    }
}

lift_phase::impl_timed!(Pending, e: Vec<[f64; 18]>);

/// The body method's sink: lift phases, the per-phase fit and its σ.
pub(crate) struct BodySink<'a> {
    linkage: &'a dyn Linkage,
    model: PayloadModel,
    rule: lift_phase::RuleState<Pending, Accum>,
    min_duration: f64,
    min_payload: f64,
    max_residual: f64,
    /// Phases whose fit had no solution (singular normal equations).
    pub unfitted: u64,
    scratch: Scratch,
    /// The committed rows' bias shares of the open phase (capacity kept between phases).
    bias_rows: Vec<BiasRow>,
}

impl<'a> BodySink<'a> {
    pub fn new(linkage: &'a dyn Linkage, model: PayloadModel, args: &WeighArgs) -> Self {
        let n = 3 * model.n_std;
        BodySink {
            linkage,
            model,
            rule: lift_phase::RuleState::new(args.min_rate, args.trim),
            min_duration: args.min_duration,
            min_payload: args.min_payload,
            max_residual: args.max_residual,
            unfitted: 0,
            scratch: Scratch {
                y: vec![0.0; n],
                yp: vec![0.0; n],
            },
            bias_rows: Vec::new(),
        }
    }
}

impl lift_phase::Method for BodySink<'_> {
    type Pending = Pending;
    type Accum = Accum;
    fn state(&mut self) -> &mut lift_phase::RuleState<Pending, Accum> {
        &mut self.rule
    }
    fn pending_of(&mut self, e: &Evaluated<'_>) -> Option<Pending> {
        let noise = e.config.noise;
        let with_phi0 = noise.is_some_and(|n| n.phi0 > 0.0);
        let rm = row_model(
            self.linkage,
            &self.model,
            &e.motion,
            e.row.phi0,
            with_phi0,
            &mut self.scratch,
        )?;
        let r = [e.row.f[0] - rm.f0[0], e.row.f[1] - rm.f0[1]];
        let win = UnionWindow::of(e);
        let w = noise.map_or([1.0; 2], |nz| weights(&rm, r, &win, e, &nz));
        let mut ev = self.rule.pool.pop().unwrap_or_default();
        ev.clear();
        let mut g_phi0 = [[0.0; 3]; 2];
        let mut bias = BiasRow::default();
        if noise.is_some() {
            ev.resize(win.len, [0.0; 18]);
            for i in 0..2 {
                for p in 0..3 {
                    let wa = w[i] * rm.a[i][p];
                    for (j, slot) in ev.iter_mut().enumerate() {
                        for c in 0..3 {
                            slot[6 * c + p] -= wa * win.eff(e, &rm.g0[i], c, j);
                            slot[6 * c + 3 + p] -= wa * win.eff(e, &rm.gm[i], c, j);
                        }
                    }
                    g_phi0[0][p] -= wa * rm.g0[i][9];
                    g_phi0[1][p] -= wa * rm.gm[i][9];
                    bias.wa[i][p] = wa;
                }
                for x in 0..9 {
                    // A logged derivative has no filter, so no filter bias.
                    let (b, l) = if e.config.given[x % 3] {
                        (0.0, 0.0)
                    } else {
                        (e.bias[x % 3][x / 3], e.lead[x % 3][x / 3])
                    };
                    bias.gb[0][i][x] = rm.g0[i][x] * b;
                    bias.gb[1][i][x] = rm.gm[i][x] * b;
                    bias.gl[0][i][x] = rm.g0[i][x] * l;
                    bias.gl[1][i][x] = rm.gm[i][x] * l;
                }
            }
        }
        Some(Pending {
            t: e.row.t,
            rate: e.motion.qd[1],
            a: rm.a,
            w,
            r,
            start: win.start,
            len: win.len,
            index: e.index,
            reach: e.max_window.saturating_sub(1) as u64,
            e: ev,
            g_phi0,
            bias,
        })
    }

    fn commit(&mut self, p: &Pending) {
        let Some((acc, noise)) = self.rule.counting() else { return };
        let lowest = lift_phase::lowest_reached(p.start, p.index, p.reach);
        if acc.tally.add(p.t, p.rate) {
            self.bias_rows.clear();
            acc.a.open(lowest);
        }
        for i in 0..2 {
            let a = Vector3::new(p.a[i][0], p.a[i][1], p.a[i][2]);
            acc.n += p.w[i] * a * a.transpose();
            acc.b += p.w[i] * p.r[i] * a;
            acc.rr += p.w[i] * p.r[i] * p.r[i];
            acc.raw_rr[i] += p.r[i] * p.r[i];
            acc.raw_ra[i] += p.r[i] * a;
            acc.raw_aa[i] += a * a.transpose();
            // Force noise on this row's equation i: ∂(numerator)/∂F_i = w_i A_i.
            let gf = p.w[i] * a;
            acc.s00 += (noise.force[i] * noise.force[i]) * gf * gf.transpose();
        }
        if !p.e.is_empty() {
            while let Some(a) = acc.a.pop_unreachable(lowest) {
                acc.flush(&a, &noise);
            }
            for (slot, e) in acc.a.window(p.start, p.len).zip(&p.e) {
                for (dst, src) in slot.iter_mut().zip(e) {
                    *dst += src;
                }
            }
            let g0 = Vector3::from(p.g_phi0[0]);
            let g1 = Vector3::from(p.g_phi0[1]);
            if noise.phi0_constant {
                acc.g_phi0_sum[0] += g0;
                acc.g_phi0_sum[1] += g1;
            } else {
                let v = noise.phi0 * noise.phi0;
                acc.s00 += v * g0 * g0.transpose();
                acc.s01 += v * g0 * g1.transpose();
                acc.s11 += v * g1 * g1.transpose();
            }
        }
        if !p.e.is_empty() {
            self.bias_rows.push(p.bias);
        }
    }

    fn end_phase(&mut self) {
        let Some(mut ph) = self.rule.close() else { return };
        let duration = ph.t_last - ph.t_first;
        if duration < self.min_duration || ph.acc.tally.k == 0 {
            self.rule.short_runs += 1;
            return;
        }
        let noise = self.rule.noise.unwrap_or_default();
        let acc = &mut ph.acc;
        while let Some(a) = acc.a.pop_first() {
            acc.flush(&a, &noise);
        }
        let Some(fit) = solve(acc, &self.model, self.rule.noise.map(|_| noise), &self.bias_rows) else {
            self.unfitted += 1;
            return;
        };
        if fit.m < self.min_payload {
            self.rule.empty_lifts += 1;
            return;
        }
        let residual = fit.chi2_dof.map(f64::sqrt);
        let body = BodyFit {
            residual,
            rms_n: fit.rms_n,
            flagged: residual.is_some_and(|r| r > self.max_residual),
            com_shift: fit.com_shift,
            sd_noise_kg: fit.sd.map(|s| s[1]),
            sd_com_kg: fit.sd.map(|s| s[2]),
            bias_bound_kg: fit.sd.map(|s| s[3]),
            bias_kg: fit.sd.map(|s| s[4]),
        };
        let sd = (fit.sd.map(|s| s[0]), fit.sd.map(|s| s[5]));
        self.rule
            .push_cycle((ph.t_first, ph.t_last), &acc.tally, fit.m, sd, Some(body));
    }
}

struct Fit {
    m: f64,
    com_shift: [f64; 2],
    /// The 1σ of m_p; its noise and centre-of-mass parts; the filter's worst-case
    /// bias bound; the filter's leading-order bias (the part of the σ); the signed
    /// part of the σ that all cycles share (a constant φ0's error).
    sd: Option<[f64; 6]>,
    chi2_dof: Option<f64>,
    rms_n: [f64; 2],
}

/// θ̂ = H⁻¹ b with H = N + P; P's strength follows m̂ (a few fixed-point steps,
/// starting from the fit with the nominal position).
fn solve(acc: &Accum, model: &PayloadModel, noise: Option<NoiseSd>, bias_rows: &[BiasRow]) -> Option<Fit> {
    let n_theta = model.n_theta();
    if !(acc.n[(0, 0)] > 0.0) {
        return None;
    }
    let mut m = acc.b[0] / acc.n[(0, 0)];
    let mut theta = Vector3::new(m, 0.0, 0.0);
    let mut h_inv = Sym3::zeros();
    h_inv[(0, 0)] = 1.0 / acc.n[(0, 0)];
    let mut p = 0.0;
    if n_theta == 3 {
        for _ in 0..4 {
            // A floor of 1 kg keeps P finite for an empty lift.
            p = 1.0 / (m.abs().max(1.0) * model.com_sd).powi(2);
            let h = acc.n + Sym3::from_diagonal(&Vector3::new(0.0, p, p));
            h_inv = h.try_inverse()?;
            theta = h_inv * acc.b;
            m = theta[0];
        }
    }
    if !theta.iter().all(|v| v.is_finite()) {
        return None;
    }
    let dof = (2 * acc.tally.k) as f64 - n_theta as f64;
    let chi2 = acc.rr - 2.0 * theta.dot(&acc.b) + (theta.transpose() * acc.n * theta)[0];
    let rms_n = std::array::from_fn(|i| {
        let ss = acc.raw_rr[i] - 2.0 * theta.dot(&acc.raw_ra[i]) + (theta.transpose() * acc.raw_aa[i] * theta)[0];
        (ss.max(0.0) / acc.tally.k as f64).sqrt()
    });
    let sd = noise.map(|nz| {
        let mut s = acc.s00 + m * (acc.s01 + acc.s01.transpose()) + m * m * acc.s11;
        if nz.phi0_constant {
            let g = acc.g_phi0_sum[0] + m * acc.g_phi0_sum[1];
            s += nz.phi0 * nz.phi0 * g * g.transpose();
        }
        let prior = Sym3::from_diagonal(&Vector3::new(0.0, p, p));
        let part = |x: &Sym3| (h_inv * x * h_inv)[(0, 0)].max(0.0).sqrt();
        // The worst-case bound adds |·| over rows and inputs; the leading-order bias
        // keeps the signs (with the bound's safety factor) and joins the σ.
        let h0 = Vector3::new(h_inv[(0, 0)], h_inv[(0, 1)], h_inv[(0, 2)]);
        let bound: f64 = bias_rows.iter().map(|b| b.bound(&h0, m)).sum();
        let lead = BIAS_SAFETY * bias_rows.iter().map(|b| b.lead(&h0, m)).sum::<f64>().abs();
        let random = part(&(s + prior));
        // The signed part every cycle shares: one constant φ0's error through H⁻¹.
        let shared = if nz.phi0_constant {
            let g = acc.g_phi0_sum[0] + m * acc.g_phi0_sum[1];
            nz.phi0 * (h_inv * g)[0]
        } else {
            0.0
        };
        [random.hypot(lead), part(&s), part(&prior), bound, lead, shared]
    });
    let safe = |x: f64| if m.abs() > 0.0 { x / m } else { 0.0 };
    Some(Fit {
        m,
        com_shift: [safe(theta[1]), safe(theta[2])],
        sd,
        chi2_dof: noise.map(|_| chi2.max(0.0) / dof.max(1.0)),
        rms_n,
    })
}

/// `linkgen weigh` with the body method.
pub(crate) fn run_weigh_body(args: &WeighArgs) -> Result<WeighSummary, EstimateError> {
    if !(args.max_residual.is_finite() && args.max_residual > 0.0) {
        return Err(EstimateError::Args(format!(
            "--max-residual must be finite and > 0, got {}",
            args.max_residual
        )));
    }
    let s = Session::new(&args.log)?;
    let log = &args.log;
    let no_payload = || {
        EstimateError::Args(format!(
            "`{}` has no [payload] entry: `weigh --method body` needs the payload's nominal centre of mass \
             (docs/spec-schema.md), or use --method weight",
            s.spec_path.display()
        ))
    };
    let (payload, body) = match (&s.payload, &s.payload_body) {
        (Some(p), Some(b)) => (p, b.as_str()),
        _ => return Err(no_payload()),
    };
    let model = PayloadModel::new(s.linkage, body, payload)
        .map_err(|e| EstimateError::Args(format!("`{}`: {e}", s.spec_path.display())))?;
    let sink = BodySink::new(s.linkage, model, args);
    let (mut summary, sink) = weigh_log(
        args,
        &s,
        Purpose::Body,
        "model_f (body)".into(),
        sink,
        write_body_cycles,
    )?;
    let notes = &mut summary.read.notes;
    notes.retain(|n| !n.starts_with("phi_r ignored"));
    notes.push(format!(
        "method body: the payload is a rigid body in `{body}` (Model F's regressor); flagged cycles have a fit \
         residual above {}",
        args.max_residual
    ));
    if let Some(v) = &log.variant {
        notes.push(format!("--variant {v} ignored by --method body"));
    }
    if sink.unfitted > 0 {
        notes.push(format!(
            "{} lift phases had no fit (singular normal equations)",
            sink.unfitted
        ));
    }
    Ok(summary)
}

/// The cycles' CSV: the common columns, then the fit's.
fn write_body_cycles(w: &mut dyn Write, cycles: &[Cycle]) -> std::io::Result<()> {
    let header = [
        "method",
        "residual",
        "flag",
        "rms_lift_n",
        "rms_tilt_n",
        "com_shift_x",
        "com_shift_y",
        "sd_noise_kg",
        "sd_com_kg",
        "bias_kg",
        "bias_bound_kg",
    ];
    let opt = |v: Option<f64>| v.map_or(String::new(), |s| s.to_string());
    write_cycle_table(w, cycles, header, |c| {
        let f = c.fit.unwrap_or(BodyFit {
            residual: None,
            rms_n: [f64::NAN; 2],
            flagged: false,
            com_shift: [f64::NAN; 2],
            sd_noise_kg: None,
            sd_com_kg: None,
            bias_bound_kg: None,
            bias_kg: None,
        });
        [
            "body".to_string(),
            opt(f.residual),
            if f.flagged { "residual" } else { "ok" }.to_string(),
            f.rms_n[0].to_string(),
            f.rms_n[1].to_string(),
            f.com_shift[0].to_string(),
            f.com_shift[1].to_string(),
            opt(f.sd_noise_kg),
            opt(f.sd_com_kg),
            opt(f.bias_kg),
            opt(f.bias_bound_kg),
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3 as V3;

    /// The one-sided and exact derivatives of `row_model` against central
    /// differences of the regressor at two other steps (an independent check).
    #[test]
    fn row_model_gradients_match_central_differences() {
        let linkage = crate::generated::linkage("reverse_six_bar").unwrap();
        let spec_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("model/reverse_six_bar.toml");
        let spec = linkgen_spec::Spec::from_path(&spec_path).unwrap();
        let model = PayloadModel::new(linkage, "bucket", spec.payload.as_ref().unwrap()).unwrap();
        let n = 3 * model.n_std;
        let mut s = Scratch {
            y: vec![0.0; n],
            yp: vec![0.0; n],
        };
        let mut ym = vec![0.0; n];
        for (k, m) in [
            DriveMotion {
                q: V3::new(0.3, 1.6, 2.0),
                qd: V3::new(0.4, 0.05, -0.03),
                qdd: V3::new(0.3, 0.02, 0.01),
            },
            DriveMotion {
                q: V3::new(-2.0, 1.8, 1.9),
                qd: V3::new(-1.2, 0.12, 0.08),
                qdd: V3::new(-1.4, -0.3, 0.2),
            },
        ]
        .iter()
        .enumerate()
        {
            let phi0 = [0.05, -0.07][k];
            let rm = row_model(linkage, &model, m, phi0, true, &mut s).unwrap();
            for x in 0..10 {
                let h = [1e-5, 1e-4, 1e-2, 1e-5][x / 3];
                let (mut mp, mut mm, mut pp, mut pm) = (*m, *m, phi0, phi0);
                match x {
                    0..=2 => (mp.q[x], mm.q[x]) = (m.q[x] + h, m.q[x] - h),
                    3..=5 => (mp.qd[x - 3], mm.qd[x - 3]) = (m.qd[x - 3] + h, m.qd[x - 3] - h),
                    6..=8 => (mp.qdd[x - 6], mm.qdd[x - 6]) = (m.qdd[x - 6] + h, m.qdd[x - 6] - h),
                    _ => (pp, pm) = (phi0 + h, phi0 - h),
                }
                linkage.regressor_into(&mp, pp, &mut s.yp).unwrap();
                linkage.regressor_into(&mm, pm, &mut ym).unwrap();
                let ((fp, ap), (fm, am)) = (model.split(&s.yp), model.split(&ym));
                for i in 0..2 {
                    let c0 = (fp[i] - fm[i]) / (2.0 * h);
                    let cm = (ap[i][0] - am[i][0]) / (2.0 * h);
                    let scale0 = rm.g0[i].iter().fold(1.0_f64, |a, v| a.max(v.abs()));
                    let scalem = rm.gm[i].iter().fold(1.0_f64, |a, v| a.max(v.abs()));
                    assert!(
                        (rm.g0[i][x] - c0).abs() <= 1e-5 * scale0,
                        "∂F0[{i}]/∂x{x}: {} vs central {c0}",
                        rm.g0[i][x]
                    );
                    assert!(
                        (rm.gm[i][x] - cm).abs() <= 1e-5 * scalem,
                        "∂A[{i}]/∂x{x}: {} vs central {cm}",
                        rm.gm[i][x]
                    );
                }
            }
        }
    }
}
