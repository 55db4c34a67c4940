//! The differentiator's bandwidth, chosen by the data: per channel and per row, a
//! Savitzky–Golay window and order picked from a ladder of candidates, its bias bound,
//! and the sensor-noise estimate from the high-frequency residual when no σ is stated.
//!
//! - **The ladders** ([`Ladder`]): by default [`LADDER`], order 5 from 7 to 51 samples
//!   then 51/3; for `weigh` [`LADDER_CUBIC`], order 3 from 5 to 51. Each is ordered by
//!   falling noise gain ‖c_2‖, and each rung carries its own order: an order-5
//!   window's acceleration bias is β₆ y⁽⁶⁾ dt⁴ instead of β₄ y'''' dt², and the bias
//!   bound, the pilot pairs and the moment fits below are written for either.
//! - **Selection** (intersection of confidence intervals, ICI): the acceleration
//!   estimates ŷ''_m of the ladder's rungs are compared with their noise 1σ
//!   s_m = σ ‖c_2,m‖. The chosen rung is the last m whose intervals
//!   [ŷ''_i − Γ s_i, ŷ''_i + Γ s_i], i ≤ m, still share a point: a smoother rung is
//!   taken only while its bias stays within the noise of the noisier ones. The noise
//!   is never taken below [`ICI_RESOLUTION`] of the sample value (the rounding of the
//!   fits), so on a noise-free log the smoothest rung whose estimate agrees with the
//!   narrower ones to that resolution wins.
//! - **Bias bound** (the remainder of the fit, see [`super::savgol::error_bound_factor`]):
//!   |ŷ^(d) − y^(d)| ≤ max|y^(p+1)| Σ_j |c_d[j]| |τ_j|^(p+1) / (p+1)!. The derivative
//!   y^(p+1) is estimated from two rungs of the same order at the same row: to leading
//!   order ŷ''_m − y'' = β_m y^(p+1) with β_m = Σ_j c_2,m[j] τ_j^(p+1) / (p+1)!, so
//!   y^(p+1) ≈ (ŷ''_a − ŷ''_b)/(β_a − β_b). That difference is a linear filter of the
//!   samples, so its noise 1σ is known exactly, σ ‖c_2,a − c_2,b‖ (the two windows
//!   share samples); it counts only past a 3σ significance test, with the noise's
//!   variance taken out in quadrature. Without that, on a noisy log the estimate sits
//!   at its noise floor, and a sum of bias bounds over the rows of a lift (`weigh`)
//!   treats that floor as systematic. The largest of the estimates at the window's
//!   first, middle and last sample, times a safety factor, bounds the maximum over the
//!   window. An order-5 fit also reproduces cubics, so the order-3 remainder bounds it
//!   too; each bound holds where its derivative is bounded, and the smaller is kept
//!   (on a C3 motion, where y'''' jumps, the y⁽⁶⁾ pilot reads the jump as large, and
//!   the order-3 bound is the smaller).
//! - **Noise** (when no `--sigma-*` is given): white noise σ shows in the sixth
//!   divided difference of seven samples, in actual time ([`noise_from_residual`]);
//!   for uniform times that is Δ⁶y, of variance C(12, 6) σ² = 924 σ². A smooth motion
//!   adds y⁽⁶⁾ dt⁶, negligible at 50–200 Hz (1e-9 m for a 2 cm, 1 Hz ripple at 100 Hz).

use nalgebra::SMatrix;

use super::memo::Memo;
use super::savgol::{fit_coefficients, UniformTable};

mod centred;
mod smooth;
pub use smooth::{smooth_forces, ValueFit};

/// The candidates (window in samples, polynomial order) of the default ladder, in the
/// order the ICI rule walks them: falling noise gain of the acceleration. Order 5 from
/// 7 to 51 samples, then 51/3 (the lowest noise gain, for gentle noisy motions). For a
/// smooth motion an order-5 window's acceleration bias is β₆ y⁽⁶⁾ dt⁴ instead of
/// β₄ y'''' dt².
pub const LADDER: [(usize, usize); 8] = [(7, 5), (9, 5), (13, 5), (17, 5), (25, 5), (35, 5), (51, 5), (51, 3)];
/// The order-3 ladder (windows 5 to 51): what `weigh` uses. Its σ treats the rows of a
/// lift as independent and has no bias term, and with the order-5 ladder the 200-cycle
/// weighing test kept 180 instead of 190 of 200 payloads within 2σ.
pub const LADDER_CUBIC: [(usize, usize); 8] = [(5, 3), (7, 3), (9, 3), (13, 3), (17, 3), (25, 3), (35, 3), (51, 3)];

/// Which ladder a data-chosen differentiator walks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ladder {
    /// [`LADDER`] (the default of `estimate` and the streaming estimator).
    #[default]
    Quintic,
    /// [`LADDER_CUBIC`] (`weigh`).
    Cubic,
}

impl Ladder {
    /// The rungs (window, order), in the order the ICI rule walks them.
    pub fn rungs(self) -> &'static [(usize, usize); 8] {
        match self {
            Ladder::Quintic => &LADDER,
            Ladder::Cubic => &LADDER_CUBIC,
        }
    }
}

/// Widest candidate window.
pub const MAX_WINDOW: usize = 51;
/// Order of the fallback fit of a segment shorter than every candidate.
pub const LADDER_ORDER: usize = 3;
/// Order-3 windows whose pairs estimate y'''' for a fixed order-3 window's bias bound
/// (the two widest inside it).
const PILOT_WINDOWS: [usize; 8] = [5, 7, 9, 13, 17, 25, 35, 51];
/// Rungs used only as the pilot partner of a ladder rung with no other of its order
/// (the order-5 ladder's 51/3; the order-3 ladder needs none).
const PILOT_EXTRA: [(usize, usize); 1] = [(35, 3)];
/// Confidence-interval half-width of the ICI rule, in noise σ.
pub const ICI_GAMMA: f64 = 3.0;
/// The least noise 1σ the ICI rule assumes, relative to the sample's magnitude: the
/// fits' own rounding. An order-5 window's coefficients carry relative errors of about
/// 1e-10 (a one-sided fit solves a Gram matrix of condition ~1e8; measured 2.4e-11 m on
/// a value of 1.2 m), so on a noise-free log two rungs whose accelerations differ by
/// less than that are not told apart by the data; below it the choice would follow
/// the noise estimate's last digits (a spike left out of a real-time ring, which
/// changes the running noise estimate by a few 1e-11 m, changed the chosen rung at
/// rows a second away). Only the choice uses it; the σ and the bias bound use the
/// channel's own noise.
pub const ICI_RESOLUTION: f64 = 1e-10;
/// Significance threshold of a pilot estimate of y^(p+1), in its own noise σ: pure
/// noise passes it at one point in 370, so on a noisy log the bias bound is the
/// signal's, not the noise floor's.
pub const PILOT_GAMMA: f64 = 3.0;
/// Factor on the estimated |y^(p+1)| for its maximum over the window.
pub const BIAS_SAFETY: f64 = 1.5;

/// One window length's unit-spaced coefficients and the figures the selection needs,
/// for every evaluation position (the centre, and one-sided positions at segment ends).
#[derive(Debug, Clone)]
pub struct Rung {
    pub table: UniformTable,
    /// Per position: ‖c_2‖ (noise gain of the acceleration), unit spacing.
    norm2: Vec<f64>,
    /// Per position: ‖c_0‖ (noise gain of the smoothed value), summed as a smoothed
    /// value's gain is, so that either gives the same bits.
    norm0: Vec<f64>,
    /// Per position: β = Σ_j c_2[j] τ_j^(p+1) / (p+1)! (signed leading bias of the acceleration).
    beta: Vec<f64>,
    /// Per position and derivative d: Σ_j c_d[j] τ_j^(p+1) / (p+1)!, the signed leading
    /// bias of derivative d per unit y^(p+1).
    lead: Vec<[f64; 3]>,
    /// Per position and derivative d: Σ_j |c_d[j]| |τ_j|^(p+1) / (p+1)!.
    bound: Vec<[f64; 3]>,
    /// Per position and derivative d: Σ_j |c_d[j]| |τ_j|⁴ / 4! (the order-3 remainder,
    /// also valid for an order-5 fit, which reproduces cubics too).
    bound4: Vec<[f64; 3]>,
    /// The centred fit from window moments S_m = Σ_j j^m (y_j − y_centre), m = 0…5:
    /// (value − y_centre, first, second derivative) = Σ_m w[d][m] S_m at unit spacing.
    moments: [[f64; 6]; 3],
    /// Per evaluation position i: the fitted value at sample i from the moments about
    /// the window's centre, value − y_centre = Σ_m w[m] S_m (a window shifted inward at
    /// a segment's end, read from the moments its centre already has).
    offset_value: Vec<[f64; 6]>,
}

impl Rung {
    pub fn new(n: usize, order: usize) -> Option<Self> {
        let table = UniformTable::new(n, order)?;
        let k = order as i32 + 1;
        let fact: f64 = (1..=k).map(f64::from).product();
        let (mut norm2, mut beta, mut bound, mut bound4) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut norm0 = Vec::new();
        let mut lead = Vec::new();
        for i in 0..n {
            let (c0, c1, c2) = table.rows(i);
            let tau = |j: usize| j as f64 - i as f64;
            norm2.push(c2.iter().map(|c| c * c).sum::<f64>().sqrt());
            norm0.push(c0.iter().map(|c| c * c).sum::<f64>().sqrt());
            beta.push((0..n).map(|j| c2[j] * tau(j).powi(k)).sum::<f64>() / fact);
            let b = |c: &[f64]| (0..n).map(|j| c[j].abs() * tau(j).abs().powi(k)).sum::<f64>() / fact;
            bound.push([b(c0), b(c1), b(c2)]);
            let l = |c: &[f64]| (0..n).map(|j| c[j] * tau(j).powi(k)).sum::<f64>() / fact;
            lead.push([l(c0), l(c1), l(c2)]);
            let b4 = |c: &[f64]| (0..n).map(|j| c[j].abs() * tau(j).abs().powi(4)).sum::<f64>() / 24.0;
            bound4.push([b4(c0), b4(c1), b4(c2)]);
        }
        Some(Rung {
            moments: central_moment_weights(n, order)?,
            offset_value: (0..n).map(|i| offset_value_weights(n, order, i)).collect::<Option<_>>()?,
            table,
            norm2,
            norm0,
            beta,
            lead,
            bound,
            bound4,
        })
    }

    pub fn len(&self) -> usize {
        self.table.len()
    }

    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    pub fn order(&self) -> usize {
        self.table.order()
    }
}

/// The centred least-squares fit of order p over j = −h…h in terms of the moments
/// S_m = Σ_j j^m (y_j − y_0): with the Gram matrix G_ab = Σ_j j^(a+b), the fitted
/// coefficients are a = G⁻¹ S (the constant's part, y_0 Σ_j j^m, fits to a = e_0 and is
/// added back as y_0). Solved in u = j/h for conditioning: a_d = Σ_m (G_u⁻¹)_dm S_m / h^(d+m).
/// Rows: value offset a_0, first derivative a_1, second derivative 2 a_2.
fn central_moment_weights(n: usize, order: usize) -> Option<[[f64; 6]; 3]> {
    if n % 2 == 0 || n < order + 1 {
        return Some([[0.0; 6]; 3]);
    }
    let h = (n / 2) as f64;
    let inv = unit_gram(n, order).try_inverse()?;
    let mut w = [[0.0; 6]; 3];
    for (d, row) in w.iter_mut().enumerate() {
        let f = if d == 2 { 2.0 } else { 1.0 };
        for (m, x) in row.iter_mut().enumerate().take(order + 1) {
            *x = f * inv[(d, m)] / h.powi((d + m) as i32);
        }
    }
    Some(w)
}

/// The fitted value at position `i` of a centred window of `n` samples and order p
/// from the moments about its centre ([`central_moment_weights`]): with τ = i − h,
/// value − y_0 = Σ_d a_d τ^d = Σ_m S_m Σ_d (τ/h)^d (G_u⁻¹)_dm / h^m.
fn offset_value_weights(n: usize, order: usize, i: usize) -> Option<[f64; 6]> {
    if n % 2 == 0 || n < order + 1 {
        return Some([0.0; 6]);
    }
    let h = (n / 2) as f64;
    let inv = unit_gram(n, order).try_inverse()?;
    let u = (i as f64 - h) / h;
    let mut w = [0.0; 6];
    for (m, x) in w.iter_mut().enumerate().take(order + 1) {
        *x = (0..=order).map(|d| u.powi(d as i32) * inv[(d, m)]).sum::<f64>() / h.powi(m as i32);
    }
    Some(w)
}

/// The Gram matrix Σ_j u_j^(a+b), u = j/h, of a centred window (unit diagonal past
/// the order, so that it inverts).
fn unit_gram(n: usize, order: usize) -> SMatrix<f64, 6, 6> {
    let h = (n / 2) as f64;
    let mut g = SMatrix::<f64, 6, 6>::zeros();
    for j in -(n as i64 / 2)..=(n as i64 / 2) {
        let u = j as f64 / h;
        for a in 0..=order {
            for b in 0..=order {
                g[(a, b)] += u.powi((a + b) as i32);
            }
        }
    }
    for k in order + 1..6 {
        g[(k, k)] = 1.0;
    }
    g
}

/// Σ_j c[j] y(start + j) in four interleaved partial sums (j mod 4), added
/// pairwise at the end: one running sum waits on each add's latency, and a window
/// sum at the look-ahead's edge (one-sided, so never kept) was most of a smoothed
/// force's time. Always this order, so the same window gives the same bits.
#[inline]
fn dot(c: &[f64], y: impl Fn(usize) -> f64, start: usize) -> f64 {
    let mut acc = [0.0f64; 4];
    let quads = c.len() / 4;
    for q in 0..quads {
        for (l, a) in acc.iter_mut().enumerate() {
            let j = 4 * q + l;
            *a += c[j] * y(start + j);
        }
    }
    for (j, cj) in c.iter().enumerate().skip(4 * quads) {
        acc[j % 4] += cj * y(start + j);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// S_m = Σ_{j=−h…h} j^m (y_{k+j} − y_k), m = 0…5.
fn moments(y: &impl Fn(usize) -> f64, k: usize, h: usize) -> [f64; 6] {
    let y0 = y(k);
    let mut s = [0.0f64; 6];
    for i in 1..=h {
        add_pair(&mut s, y(k + i) - y0, y(k - i) - y0, &POWERS[i]);
    }
    s
}

/// j^m for j = 0…MAX_WINDOW/2, m = 0…5: integers below 2^53, so exact, and the
/// same values as the products j·j·… they replace.
static POWERS: [[f64; 6]; MAX_WINDOW / 2 + 1] = {
    let mut p = [[0.0; 6]; MAX_WINDOW / 2 + 1];
    let mut j = 0;
    while j < p.len() {
        let x = j as f64;
        p[j] = [1.0, x, x * x, x * x * x, x * x * x * x, x * x * x * x * x];
        j += 1;
    }
    p
};

/// Adds the pair at ±j (differences a = y_{k+j} − y_k, b = y_{k−j} − y_k) to the
/// moments, with `p` = [`POWERS`]\[j\]: S_m += j^m (a + b) for even m, j^m (a − b) for
/// odd m. One multiply and one add per moment, lane-wise, so that the six sums
/// vectorise; each sum still adds its terms in order of j.
#[inline(always)]
fn add_pair(s: &mut [f64; 6], a: f64, b: f64, p: &[f64; 6]) {
    let (e, o) = (a + b, a - b);
    let v = [e, o, e, o, e, o];
    for m in 0..6 {
        s[m] += p[m] * v[m];
    }
}

/// The window of `n` samples for row `k` of a segment of `seg` rows: centred,
/// shifted inward at the segment's ends. Returns (start, position of k).
#[inline]
pub fn place(k: usize, n: usize, seg: usize) -> (usize, usize) {
    let start = k.saturating_sub(n / 2).min(seg - n);
    (start, k - start)
}

/// How one channel of one row was differentiated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelFit {
    /// First row of the window (segment-relative) and its length; 0 when no fit.
    pub start: usize,
    pub len: usize,
    /// The ladder rung used (None: a fixed window, or a segment shorter than every rung).
    pub rung: Option<usize>,
    /// Bias bound of (ŷ, ŷ', ŷ'').
    pub bias: [f64; 3],
    /// Leading-order estimate of the signed bias of (ŷ, ŷ', ŷ''): β_d · y^(p+1), with
    /// β_d = Σ_j c_d[j] τ_j^(p+1) / (p+1)! and y^(p+1) the pilot's signed significant
    /// estimate at the row (0 where it is not significant). Not a bound: the bias
    /// itself, to leading order, so that a sum over rows keeps its signs.
    pub lead: [f64; 3],
    /// Whether the fit was solved in the actual (uneven) times.
    pub uneven: bool,
}

/// Scratch and tables of the differentiator, built once; `fit` allocates nothing.
#[derive(Debug, Clone)]
pub struct Differentiator {
    /// The ladder's rungs ([`LADDER`]), the order-3 pilot rungs ([`PILOT_WINDOWS`]),
    /// then the pilot-only rungs ([`PILOT_EXTRA`]). The same for every
    /// differentiator, so built once per process ([`ladder_rungs`]).
    rungs: &'static [Rung],
    /// The ladder's (window, order) pairs, as `rungs[..8]`.
    ladder: &'static [(usize, usize); 8],
    /// A fixed window (`--window/--order`), or None for the data-chosen ladder.
    fixed: Option<Rung>,
    tau: Vec<f64>,
    /// Uneven fits of every candidate: per candidate c_0, c_1, c_2.
    scratch: Vec<f64>,
    /// The coefficients of a smoothed raw channel's window ([`Differentiator::smooth`]).
    value_out: Vec<f64>,
    /// [`Self::difference_gain`] at uniform spacing, by (rung a, rung b, their
    /// evaluation positions, b's window start less a's, the step's bits).
    gains: Memo<GainKey, f64>,
    /// The uniformly spaced candidates of the series being fitted, by (row, rung):
    /// the ladder's rule and the pilot at the row itself evaluate the same ones.
    /// Emptied whenever another series comes in ([`Self::fit`], [`Self::smooth`],
    /// a pilot over a part of the series); at most [`CANDS`] kept.
    cands: Vec<((usize, usize), Cand)>,
    /// The same for a smoothed channel's uniformly spaced values (value, noise 1σ),
    /// emptied by [`Self::smooth`].
    values: Vec<((usize, usize), (f64, f64))>,
    /// Uniformly spaced acceleration sums of the candidates (`Cand::a`) kept across
    /// rows, per (lane, rung, evaluation row mod [`SUM_ROWS`]), for series whose
    /// [`Origin`] is known. The pilot of a row reads candidates at the row ± half its
    /// window, and those half a window back were summed when that row was fitted; on
    /// the 200k-row noisy log that was most of `auto`'s time. A hit is the sum
    /// computed for the same key, so the bits are those of summing afresh. Allocated
    /// on first use (a differentiator fed no origin keeps none).
    sums: Vec<Option<(SumKey, f64)>>,
    /// The same for the smoothed values' sums ([`Self::value_candidate`]).
    value_sums: Vec<Option<(SumKey, f64)>>,
    /// The centred rungs' tables and kept candidates of [`Self::fit_central_bars`]
    /// (None for a fixed window).
    centred: Option<Box<centred::Centred>>,
}

/// Candidates kept per series ([`Differentiator::cands`]).
const CANDS: usize = 64;

/// See [`Differentiator::gains`].
type GainKey = (usize, usize, usize, usize, isize, u64);

/// One pilot estimate of y^(p+1) at a row ([`Differentiator::pilot`]).
#[derive(Clone, Copy, Default)]
struct Pilot {
    /// Signed, past the significance test (0 below it), noise taken out in quadrature.
    significant: f64,
    /// |D| / |β_a − β_b| with no test and the noise left in: its square estimates
    /// y^(p+1)² plus the pilot's own noise variance (E D² = signal² + s_D²).
    raw: f64,
}

impl Pilot {
    /// The pilot of D = ŷ''_a − ŷ''_b (noise 1σ `sd`) from rungs of leading bias
    /// factors β_a, β_b ([`Differentiator::pilot`]).
    fn of(d: f64, beta_a: f64, beta_b: f64, sd: f64) -> Pilot {
        let db = (beta_a - beta_b).abs();
        if !(db > 0.0) {
            return Pilot::default();
        }
        let raw = Pilot::raw_of(d, beta_a, beta_b);
        if !(d.abs() > PILOT_GAMMA * sd) {
            return Pilot { significant: 0.0, raw };
        }
        let sign = d.signum() * (beta_a - beta_b).signum();
        Pilot {
            significant: sign * (d * d - sd * sd).sqrt() / db,
            raw,
        }
    }

    /// [`Pilot::of`]'s untested value alone, |D| / |β_a − β_b| (0 for equal β).
    fn raw_of(d: f64, beta_a: f64, beta_b: f64) -> f64 {
        let db = (beta_a - beta_b).abs();
        if db > 0.0 {
            d.abs() / db
        } else {
            0.0
        }
    }
}

/// One channel of a segment as the fits read it: time and value of segment row j,
/// the segment's length, its uniform step (None: fit in the actual times), and the
/// channel's white-noise 1σ.
struct Series<T, Y> {
    t: T,
    y: Y,
    seg: usize,
    dt: Option<f64>,
    sigma: f64,
    /// Where the series lies in the log: its lane and the log's index of its row 0
    /// (None: unknown, so nothing is kept across calls; see [`Differentiator::sums`]).
    origin: Option<Origin>,
}

/// A series' lane (a channel of the log, below [`LANES`]) and the log-wide index of
/// its row 0: one lane's samples at one log index never change, so a window's sum
/// over them is the same whichever row asks for it.
pub type Origin = (usize, u64);

/// Lanes whose window sums are kept across rows ([`Differentiator::sums`]): the
/// engine's three positions and two forces.
pub const LANES: usize = 5;

/// Rows of one lane and rung whose window sums are kept ([`Differentiator::sums`]):
/// a row's bias bound reads sums evaluated up to half the widest window (25 rows)
/// before it, so 64 keeps those of every row that can still ask.
const SUM_ROWS: usize = 64;

/// The key of a kept window sum: the log index of the window's first sample, the
/// evaluation position in it, and the step's bits (the acceleration sums are scaled
/// by 1/dt²; the values' are not, and carry 0).
type SumKey = (u64, usize, u64);

impl<T: Fn(usize) -> f64, Y: Fn(usize) -> f64> Series<T, Y> {
    /// The same channel from segment row `base` on, `len` rows long.
    fn from(&self, base: usize, len: usize) -> Series<impl Fn(usize) -> f64 + '_, impl Fn(usize) -> f64 + '_> {
        Series {
            t: move |j: usize| (self.t)(base + j),
            y: move |j: usize| (self.y)(base + j),
            seg: len,
            dt: self.dt,
            sigma: self.sigma,
            origin: self.origin.map(|(lane, row0)| (lane, row0 + base as u64)),
        }
    }
}

/// Where a fit's window lies: first sample, evaluation position, length and order.
struct Placed {
    start: usize,
    i: usize,
    n: usize,
    order: usize,
}

/// A window's bias factors per derivative d (actual spacing): the bound
/// Σ_j |c_d[j]| |τ_j|^(p+1) / (p+1)!, its order-3 form, and the signed leading factor.
struct Factors {
    bound: [f64; 3],
    bound4: [f64; 3],
    lead: [f64; 3],
    uneven: bool,
}

/// Results per candidate: acceleration estimate, its noise σ, β, and where its
/// coefficients lie (first sample of the window, evaluation position).
#[derive(Debug, Clone, Copy)]
struct Cand {
    a: f64,
    s: f64,
    beta: f64,
    start: usize,
    pos: usize,
}

/// The ladder's rungs, the pilot rungs and the pilot-only rungs, built on first
/// use: they depend on no input, and building their tables is most of a short
/// run's time (in a debug build, about 0.1 s per differentiator).
fn ladder_rungs(ladder: Ladder) -> Option<&'static [Rung]> {
    type Rungs = std::sync::OnceLock<Option<Vec<Rung>>>;
    static QUINTIC: Rungs = std::sync::OnceLock::new();
    static CUBIC: Rungs = std::sync::OnceLock::new();
    let cell = match ladder {
        Ladder::Quintic => &QUINTIC,
        Ladder::Cubic => &CUBIC,
    };
    cell.get_or_init(|| {
        ladder
            .rungs()
            .iter()
            .copied()
            .chain(PILOT_WINDOWS.iter().map(|&n| (n, 3)))
            .chain(PILOT_EXTRA.iter().copied())
            .map(|(n, p)| Rung::new(n, p))
            .collect()
    })
    .as_deref()
}

impl Differentiator {
    /// `fixed`: Some((window, order)) for a fixed window; None for the ladder.
    pub fn new(fixed: Option<(usize, usize)>) -> Option<Self> {
        Self::with_ladder(fixed, Ladder::default())
    }

    /// [`Self::new`] walking `ladder` when no window is fixed.
    pub fn with_ladder(fixed: Option<(usize, usize)>, ladder: Ladder) -> Option<Self> {
        let rungs = ladder_rungs(ladder)?;
        let fixed = match fixed {
            Some((n, p)) => Some(Rung::new(n, p)?),
            None => None,
        };
        let nmax = fixed.as_ref().map_or(0, |r| r.len()).max(MAX_WINDOW);
        let count = rungs.len();
        let centred = match fixed {
            None => Some(Box::new(centred::Centred::new(rungs)?)),
            Some(_) => None,
        };
        Some(Differentiator {
            rungs,
            ladder: ladder.rungs(),
            fixed,
            tau: vec![0.0; nmax],
            scratch: vec![0.0; 3 * nmax * (count + 1)],
            value_out: vec![0.0; 3 * nmax],
            gains: Memo::default(),
            cands: Vec::with_capacity(CANDS),
            values: Vec::with_capacity(CANDS),
            sums: Vec::new(),
            value_sums: Vec::new(),
            centred,
        })
    }

    /// The ladder's choice and the derivatives of row `k` from the window moments,
    /// without coefficients: for the data-chosen window at an interior row of a
    /// uniformly sampled segment (every rung centred), when no σ is wanted. The same
    /// fits as [`Self::fit`] (checked in the tests): one pass over ≤ 51 samples
    /// accumulates S_m = Σ j^m (y_j − y_0), m = 0…5, for every rung, and each rung's
    /// fit is a fixed combination of them ([`central_moment_weights`]). A centred
    /// window's acceleration uses only the even moments, its rate only the odd ones.
    /// None when the row is not interior (then use `fit`).
    pub fn fit_central(
        &self,
        y: impl Fn(usize) -> f64,
        k: usize,
        seg: usize,
        dt: f64,
        sigma: f64,
    ) -> Option<(ChannelFit, [f64; 3])> {
        if self.fixed.is_some() || k < MAX_WINDOW / 2 || k + MAX_WINDOW / 2 >= seg {
            return None;
        }
        let y0 = y(k);
        let mut s = [0.0f64; 6];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut best: Option<(usize, [f64; 6])> = None;
        let mut h = 0usize;
        let s2dt = 1.0 / (dt * dt);
        for (m, r) in self.rungs[..self.ladder.len()].iter().enumerate() {
            let hm = r.len() / 2;
            while h < hm {
                h += 1;
                add_pair(&mut s, y(k + h) - y0, y(k - h) - y0, &POWERS[h]);
            }
            // A rung narrower than one before it (a ladder need not grow monotonically,
            // e.g. an order-5 7/5 before 5/3) sums its own moments afresh.
            let s = if hm < h { moments(&y, k, hm) } else { s };
            let w = &r.moments[2];
            let acc = (w[0] * s[0] + w[2] * s[2] + w[4] * s[4]) * s2dt;
            let sd = sigma.max(ICI_RESOLUTION * y0.abs()) * r.norm2[hm] * s2dt;
            lo = lo.max(acc - ICI_GAMMA * sd);
            hi = hi.min(acc + ICI_GAMMA * sd);
            if lo > hi {
                break;
            }
            best = Some((m, s));
        }
        let (m, s) = best?;
        let (n, _) = self.ladder[m];
        let w = &self.rungs[m].moments;
        let v = y0 + w[0][0] * s[0] + w[0][2] * s[2] + w[0][4] * s[4];
        let d1 = (w[1][1] * s[1] + w[1][3] * s[3] + w[1][5] * s[5]) / dt;
        let d2 = (w[2][0] * s[0] + w[2][2] * s[2] + w[2][4] * s[4]) * s2dt;
        Some((
            ChannelFit {
                start: k - n / 2,
                len: n,
                rung: Some(m),
                bias: [0.0; 3],
                lead: [0.0; 3],
                uneven: false,
            },
            [v, d1, d2],
        ))
    }

    /// Widest window any row can use (the engine's look-ahead is half of it).
    pub fn max_window(&self) -> usize {
        self.fixed.as_ref().map_or(MAX_WINDOW, |r| r.len())
    }

    pub fn is_fixed(&self) -> bool {
        self.fixed.is_some()
    }

    /// Order of the fixed window (the ladder's fallback for short segments is 3).
    pub fn order(&self) -> usize {
        self.fixed.as_ref().map_or(LADDER_ORDER, |r| r.table.order())
    }

    /// The pilot partner of ladder rung `a`: another rung of its order that fits in
    /// `len` rows, the next smoother one in the ladder if there is one, else the
    /// previous one, else a pilot-only rung ([`PILOT_EXTRA`]).
    fn partner(&self, a: usize, len: usize) -> Option<usize> {
        partner_in(self.rungs, self.ladder.len(), a, len)
    }

    /// Differentiates row `k` of a segment of `seg` rows with times `t(j)` and values
    /// `y(j)`; `dt` is Some(step) when the whole neighbourhood is uniformly sampled.
    /// Writes c_0, c_1, c_2 (actual spacing, `fit.len` each) into `out` (3 × max_window).
    /// `sigma`: the channel's white-noise 1σ. `want_bias`: compute the bias bound.
    /// Returns None when no fit is possible (too few rows or clustered times).
    /// `origin`: where the series sits in the log, when known, so that its window sums
    /// are kept across rows ([`Self::sums`]): the same results; None for a series of
    /// its own (the streaming estimator, the tests).
    #[allow(clippy::too_many_arguments)]
    pub fn fit(
        &mut self,
        origin: Option<Origin>,
        t: impl Fn(usize) -> f64,
        y: impl Fn(usize) -> f64,
        k: usize,
        seg: usize,
        dt: Option<f64>,
        sigma: f64,
        want_bias: bool,
        out: &mut [f64],
    ) -> Option<ChannelFit> {
        let fixed_n = self.fixed.as_ref().map(|r| r.len());
        let series = Series {
            t,
            y,
            seg,
            dt,
            sigma,
            origin,
        };
        self.cands.clear();
        let chosen = match fixed_n {
            None => self.choose(&series, k)?,
            Some(_) => None,
        };
        // The window used.
        let n = match (fixed_n, chosen) {
            (Some(n), _) => n.min(seg),
            (None, Some(m)) => self.ladder[m].0,
            // A segment shorter than every rung: fit all of it.
            (None, None) => seg,
        };
        let order = match (fixed_n, chosen) {
            (None, Some(m)) => self.ladder[m].1,
            _ => self.order(),
        };
        if n < order + 1 {
            return None;
        }
        let (start, i) = place(k, n, seg);
        let factors = self.coefficients(&series.t, chosen, n, order, start, i, dt, out)?;
        let (bias, lead) = if want_bias {
            let win = Placed { start, i, n, order };
            // A data-chosen rung's bound keeps the pilot's noise in (see `bias_of`).
            self.bias_of(&series, k, chosen, &win, &factors, chosen.is_some())?
        } else {
            ([0.0; 3], [0.0; 3])
        };
        Some(ChannelFit {
            start,
            len: n,
            rung: if fixed_n.is_none() { chosen } else { None },
            bias,
            lead,
            uneven: factors.uneven,
        })
    }

    /// The ICI rule over the ladder at row `k`: the last rung whose confidence
    /// intervals, with every narrower rung's, still share a point. Some(None) when no
    /// rung fits in the segment; None when a candidate cannot be fitted.
    fn choose(&mut self, s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>, k: usize) -> Option<Option<usize>> {
        let s = &Series {
            t: &s.t,
            y: &s.y,
            seg: s.seg,
            dt: s.dt,
            sigma: s.sigma.max(ICI_RESOLUTION * (s.y)(k).abs()),
            origin: s.origin,
        };
        let mut chosen = None;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for (m, &(n, _)) in self.ladder.iter().enumerate() {
            if n > s.seg {
                continue;
            }
            let c = self.candidate(s, k, m)?;
            lo = lo.max(c.a - ICI_GAMMA * c.s);
            hi = hi.min(c.a + ICI_GAMMA * c.s);
            if lo > hi {
                break;
            }
            chosen = Some(m);
        }
        Some(chosen)
    }

    /// Writes the fit's coefficients c_0, c_1, c_2 at actual spacing into `out` and
    /// returns the bias factors of the window (from the rung's table when uniform,
    /// else fitted in the actual times).
    #[allow(clippy::too_many_arguments)]
    fn coefficients(
        &mut self,
        t: &impl Fn(usize) -> f64,
        chosen: Option<usize>,
        n: usize,
        order: usize,
        start: usize,
        i: usize,
        dt: Option<f64>,
        out: &mut [f64],
    ) -> Option<Factors> {
        let nmax = self.max_window();
        let rung: Option<&Rung> = match (&self.fixed, chosen) {
            (Some(r), _) => Some(r).filter(|r| r.len() == n),
            (None, Some(m)) => Some(&self.rungs[m]),
            (None, None) => None,
        };
        let (c0, rest) = out[..3 * nmax].split_at_mut(nmax);
        let (c1, c2) = rest.split_at_mut(nmax);
        if let (Some(dt), Some(r)) = (dt, rung) {
            let (u0, u1, u2) = r.table.rows(i);
            let (s1, s2) = (1.0 / dt, 1.0 / (dt * dt));
            c0[..n].copy_from_slice(u0);
            for j in 0..n {
                c1[j] = u1[j] * s1;
                c2[j] = u2[j] * s2;
            }
            return Some(table_factors(r, i, order, dt));
        }
        let t0 = t(start + i);
        for j in 0..n {
            self.tau[j] = t(start + j) - t0;
        }
        if !fit_coefficients(&self.tau[..n], order, &mut c0[..n], &mut c1[..n], &mut c2[..n]) {
            return None;
        }
        let tau = &self.tau[..n];
        let b = |c: &[f64]| super::savgol::error_bound_factor(tau, c, order);
        let b4 = |c: &[f64]| super::savgol::error_bound_factor(tau, c, 3);
        let k1 = order as i32 + 1;
        let fact: f64 = (1..=k1).map(f64::from).product();
        let l = |c: &[f64]| tau.iter().zip(c).map(|(t, c)| c * t.powi(k1)).sum::<f64>() / fact;
        let (c0, c1, c2) = (&c0[..n], &c1[..n], &c2[..n]);
        Some(Factors {
            bound: [b(c0), b(c1), b(c2)],
            bound4: [b4(c0), b4(c1), b4(c2)],
            lead: [l(c0), l(c1), l(c2)],
            uneven: true,
        })
    }

    /// The bias bound and the signed leading-order bias of (ŷ, ŷ', ŷ'') of the window
    /// `win` at row `k`, from the pilot's y^(p+1) ([`Self::pilot`]). Pilot pair: the
    /// chosen rung and another of its order, over the segment; for a fixed order-3
    /// window the two widest order-3 pilot rungs inside it, over the window alone (so
    /// the real-time estimator, which holds only the window, gets the same numbers).
    /// The bound of a data-chosen rung takes the pilot's untested value ([`Pilot::raw`]):
    /// the ICI rule accepted the rung because its bias hid within the noise of the
    /// narrower rungs, and the pilot has no more power than that rule, so the bias it
    /// leaves undetected is as large as its own noise, not zero (with the significant
    /// estimate alone, the widest rung at 200 Hz, where the ladder never stops, covered
    /// 28 % of a noisy 1 Hz ripple's accelerations at 2σ; with this bound, 99.5 %). A
    /// fixed window, which no test chose, keeps the significant estimate, so that its
    /// σ stays the noise where the bias is negligible.
    /// `untested`: bound with the pilot's untested value (a data-chosen rung), else
    /// with its significant part.
    fn bias_of(
        &mut self,
        s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
        k: usize,
        chosen: Option<usize>,
        win: &Placed,
        f: &Factors,
        untested: bool,
    ) -> Option<([f64; 3], [f64; 3])> {
        let pilots: [usize; PILOT_WINDOWS.len()] = std::array::from_fn(|i| self.ladder.len() + i);
        let (n, order) = (win.n, win.order);
        let pair = match (self.fixed.is_some(), chosen) {
            (true, _) if order == 3 => {
                let fits = PILOT_WINDOWS.iter().take_while(|&&w| w <= n).count();
                (fits >= 2).then(|| (pilots[fits - 1], pilots[fits - 2], win.start, n, win.i))
            }
            (false, Some(m)) => self.partner(m, s.seg).map(|b| (m, b, 0, s.seg, k)),
            _ => None,
        };
        let Some((a, b, base, len, at)) = pair else {
            return Some(([0.0; 3], [0.0; 3]));
        };
        let raw = untested;
        let sub = s.from(base, len);
        if base != 0 || len != s.seg {
            self.cands.clear();
        }
        // The largest estimate over the window's extent (y^(p+1) may jump inside it).
        // The untested value is taken where the pilot's windows are centred (nearest
        // to the window's ends and row): a one-sided pilot's noise, left in, would be
        // tens of times the row's own.
        let h = n / 2;
        let hp = self.rungs[a].len().max(self.rungs[b].len()) / 2;
        let centred = |j: usize| if raw && len > 2 * hp { j.clamp(hp, len - 1 - hp) } else { j };
        // A data-chosen window's own extent (shifted inward at a segment's ends): read
        // at the row ± h alone, a one-sided window's bound saw one pilot point at the
        // segment's end, and a sine whose y'''' and y⁽⁶⁾ both vanish there got a bound
        // of 1e-16 m against a value error of 7e-11 m.
        let ends = match chosen.filter(|_| !self.fixed.is_some()) {
            Some(_) => [win.start - base, win.start - base + h, win.start - base + n - 1].map(centred),
            None => [at.saturating_sub(h), at, (at + h).min(len - 1)].map(centred),
        };
        let (mut m, mut at_row) = (0.0f64, None);
        for j in ends {
            let p = self.pilot(&sub, j, a, b)?;
            if j == at {
                at_row = Some(p.significant);
            }
            m = m.max(if raw { p.raw } else { p.significant.abs() });
        }
        let at_row = match at_row {
            Some(x) => x,
            None => self.pilot(&sub, at, a, b)?.significant,
        };
        let mut bias = f.bound.map(|x| x * BIAS_SAFETY * m);
        let lead = f.lead.map(|x| x * at_row);
        if order > 3 {
            // An order-5 fit reproduces cubics too, so the order-3 remainder with the
            // order-3 pilot's y'''' bounds it as well. Each bound holds where its own
            // derivative is bounded, so the smaller one is kept: on a smooth motion
            // that is the y⁽⁶⁾ bound (orders of magnitude below the y'''' one on a wide
            // window); where y'''' jumps (a motion that is only C3) the y⁽⁶⁾ pilot
            // reads the jump as a y⁽⁶⁾ of order J/dt², and the y'''' bound is kept.
            // (The larger of the two, kept before, flagged 2.8 % of the noise-free
            // ripple's rows: the wide order-5 windows the ICI takes where y⁽⁶⁾
            // crosses zero carry a large y'''' bound.)
            // The two narrowest order-3 pilot rungs (5/3 and 7/3).
            let (a3, b3) = (self.ladder.len(), self.ladder.len() + 1);
            if self.rungs[b3].len() <= len {
                let mut m4 = 0.0f64;
                for j in ends {
                    let p = self.pilot(&sub, j, a3, b3)?;
                    m4 = m4.max(if raw { p.raw } else { p.significant.abs() });
                }
                for d in 0..3 {
                    bias[d] = bias[d].min(f.bound4[d] * BIAS_SAFETY * m4);
                }
            }
        }
        Some((bias, lead))
    }

    /// The derivative y^(p+1)'s significant part at row `j` from rungs `a` and `b` (of
    /// one order p). D = ŷ''_a − ŷ''_b is a linear filter of the samples, so its noise
    /// 1σ is exactly s_D = σ ‖c_2,a − c_2,b‖ ([`Self::difference_gain`]); its signal
    /// part is (β_a − β_b) y^(p+1). D counts only when it passes a [`PILOT_GAMMA`]σ
    /// significance test, and then with the noise's own variance taken out in
    /// quadrature, √(D² − s_D²) / |β_a − β_b| (E D² = signal² + s_D²). Otherwise it
    /// is 0 (signed: D / (β_a − β_b) estimates y^(p+1) itself). What the test leaves
    /// undetected is a y^(p+1) within the pilot's own noise, so |D| / |β_a − β_b|,
    /// untested and with the noise left in, is returned beside it for a bound.
    fn pilot(&mut self, s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>, j: usize, a: usize, b: usize) -> Option<Pilot> {
        let (dt, sigma) = (s.dt, s.sigma);
        let ca = self.candidate(s, j, a)?;
        let cb = self.candidate(s, j, b)?;
        if !((ca.beta - cb.beta).abs() > 0.0) {
            return Some(Pilot::default());
        }
        let sd = if sigma > 0.0 {
            sigma * self.difference_gain(a, &ca, b, &cb, dt)
        } else {
            0.0
        };
        Some(Pilot::of(ca.a - cb.a, ca.beta, cb.beta, sd))
    }

    /// The acceleration coefficients of rung `m` as [`Self::candidate`] evaluated them
    /// for `c`, and the factor to actual spacing: the table's row and 1/dt², or the
    /// uneven fit left in the scratch and 1.
    fn c2_of(&self, m: usize, c: &Cand, dt: Option<f64>) -> (&[f64], f64) {
        let r = &self.rungs[m];
        let n = r.len();
        match dt {
            Some(dt) => (r.table.rows(c.pos).2, 1.0 / (dt * dt)),
            None => {
                let base = 3 * self.tau.len() * m;
                (&self.scratch[base + 2 * n..base + 3 * n], 1.0)
            }
        }
    }

    /// ‖c_2,a − c_2,b‖ with both rows aligned by sample: the noise gain of
    /// ŷ''_a − ŷ''_b. The two windows share samples, so their noise is correlated
    /// (for nested windows of one order var(ŷ''_a − ŷ''_b) = var ŷ''_a − var ŷ''_b,
    /// the wider fit being the best linear unbiased one), not √(s_a² + s_b²).
    /// At uniform spacing the gain depends only on the two rows, the windows' offset
    /// and the step, so it is summed once per such key ([`Memo`]: the same bits).
    fn difference_gain(&mut self, a: usize, ca: &Cand, b: usize, cb: &Cand, dt: Option<f64>) -> f64 {
        let Some(step) = dt else {
            let (xa, sa) = self.c2_of(a, ca, dt);
            let (xb, sb) = self.c2_of(b, cb, dt);
            return difference_norm((xa, sa, ca.start), (xb, sb, cb.start));
        };
        let key = (a, b, ca.pos, cb.pos, cb.start as isize - ca.start as isize, step.to_bits());
        let rungs = self.rungs;
        let s = 1.0 / (step * step);
        let row = |m: usize, c: &Cand| rungs[m].table.rows(c.pos).2;
        let sum = || Some(difference_norm((row(a, ca), s, ca.start), (row(b, cb), s, cb.start)));
        self.gains.get_or(key, sum).unwrap_or_default()
    }

    /// Acceleration estimate of rung `m` (an index into `rungs`) at row `k`, with its
    /// noise σ and β.
    fn candidate(&mut self, s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>, k: usize, m: usize) -> Option<Cand> {
        let Series {
            t,
            y,
            seg,
            dt,
            sigma,
            origin,
        } = s;
        let (seg, dt, sigma) = (*seg, *dt, *sigma);
        let r = &self.rungs[m];
        let n = r.len();
        let order = r.order();
        let (start, i) = place(k, n, seg);
        match dt {
            Some(dt) => {
                // A series kept across rows finds its sums in the kept ones instead
                // (the rest of a candidate is read off the rung's tables).
                let listed = !kept(*origin);
                if listed {
                    if let Some((_, c)) = self.cands.iter().find(|(key, _)| *key == (k, m)) {
                        return Some(*c);
                    }
                }
                let (_, _, u2) = r.table.rows(i);
                let s2 = 1.0 / (dt * dt);
                let count = self.rungs.len();
                let sum = || dot(&u2[..n], y, start) * s2;
                let a = kept_sum(&mut self.sums, count, *origin, m, start, i, dt.to_bits(), sum);
                let c = Cand {
                    a,
                    s: sigma * r.norm2[i] * s2,
                    beta: r.beta[i] * dt.powi(order as i32 - 1),
                    start,
                    pos: i,
                };
                if listed && self.cands.len() < CANDS {
                    self.cands.push(((k, m), c));
                }
                Some(c)
            }
            None => {
                let t0 = t(start + i);
                for j in 0..n {
                    self.tau[j] = t(start + j) - t0;
                }
                let nmax = self.tau.len();
                let base = 3 * nmax * m;
                let block = &mut self.scratch[base..base + 3 * n];
                let (c0, rest) = block.split_at_mut(n);
                let (c1, c2) = rest.split_at_mut(n);
                if !fit_coefficients(&self.tau[..n], order, c0, c1, c2) {
                    return None;
                }
                let a: f64 = (0..n).map(|j| c2[j] * y(start + j)).sum();
                let norm = c2.iter().map(|c| c * c).sum::<f64>().sqrt();
                let k1 = order as i32 + 1;
                let fact: f64 = (1..=k1).map(f64::from).product();
                let beta = (0..n).map(|j| c2[j] * self.tau[j].powi(k1)).sum::<f64>() / fact;
                Some(Cand {
                    a,
                    s: sigma * norm,
                    beta,
                    start,
                    pos: i,
                })
            }
        }
    }
}

/// [`Differentiator::partner`] among `rungs`, whose first `ladder` are the ladder's.
fn partner_in(rungs: &[Rung], ladder: usize, a: usize, len: usize) -> Option<usize> {
    let p = rungs[a].order();
    let same = |i: &usize| *i != a && rungs[*i].order() == p && rungs[*i].len() <= len;
    let extra = rungs.len() - PILOT_EXTRA.len();
    (a + 1..ladder)
        .find(same)
        .or_else(|| (0..a).rev().find(same))
        .or_else(|| (extra..rungs.len()).find(same))
}

/// Whether a series' window sums are kept across rows ([`kept_sum`]).
fn kept(origin: Option<Origin>) -> bool {
    origin.is_some_and(|o| o.0 < LANES)
}

/// The window sum `sum()` of rung `m` over the window from segment row `start`,
/// evaluated at its position `i`, kept in `slots` ([`Differentiator::sums`]) when the
/// series' origin is known: a hit returns the sum made for the same lane, rung, first
/// sample, position and step, so the bits are those of `sum()`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn kept_sum(
    slots: &mut Vec<Option<(SumKey, f64)>>,
    rungs: usize,
    origin: Option<Origin>,
    m: usize,
    start: usize,
    i: usize,
    bits: u64,
    sum: impl FnOnce() -> f64,
) -> f64 {
    let Some((lane, row0)) = origin.filter(|_| kept(origin)) else {
        return sum();
    };
    if slots.is_empty() {
        *slots = vec![None; LANES * rungs * SUM_ROWS];
    }
    let first = row0 + start as u64;
    let key = (first, i, bits);
    let slot = &mut slots[(lane * rungs + m) * SUM_ROWS + ((first + i as u64) as usize % SUM_ROWS)];
    if let Some((k, v)) = slot {
        if *k == key {
            return *v;
        }
    }
    let v = sum();
    *slot = Some((key, v));
    v
}

/// The bias factors of rung `r`'s window at evaluation position `i`, uniform step
/// `dt`: its table's, scaled to the step (what [`Differentiator::coefficients`]
/// returns there, without writing the coefficients).
fn table_factors(r: &Rung, i: usize, order: usize, dt: f64) -> Factors {
    let p1 = (order + 1) as i32;
    let scale = |x: [f64; 3], p: i32| [x[0] * dt.powi(p), x[1] * dt.powi(p - 1), x[2] * dt.powi(p - 2)];
    Factors {
        bound: scale(r.bound[i], p1),
        bound4: scale(r.bound4[i], 4),
        lead: scale(r.lead[i], p1),
        uneven: false,
    }
}

/// ‖x_a s_a − x_b s_b‖ of two coefficient rows placed at their windows' first
/// samples (a sample outside a window has coefficient 0), summed in sample order.
fn difference_norm((xa, sa, start_a): (&[f64], f64, usize), (xb, sb, start_b): (&[f64], f64, usize)) -> f64 {
    let coef = |x: &[f64], s: f64, start: usize, j: usize| j.checked_sub(start).and_then(|i| x.get(i)).map_or(0.0, |c| c * s);
    let lo = start_a.min(start_b);
    let hi = (start_a + xa.len()).max(start_b + xb.len());
    (lo..hi)
        .map(|j| (coef(xa, sa, start_a, j) - coef(xb, sb, start_b, j)).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// White-noise 1σ of a sampled channel from its sixth divided differences: for every
/// seven consecutive samples, D = Σ_j w_j y_j with w_j = 1/Π_{i≠j}(t_j − t_i) (any
/// spacing), whose variance under white noise is σ² Σ_j w_j² and whose smooth part is
/// y⁽⁶⁾/720 (Δ⁶y/dt⁶ for uniform times). Robust: 1.4826 · median of |D|/√Σw².
/// 0 for fewer than 7 samples.
pub fn noise_from_residual(t: &[f64], y: &[f64]) -> f64 {
    let n = t.len().min(y.len());
    if n < 7 {
        return 0.0;
    }
    let mut z: Vec<f64> = Vec::with_capacity(n - 6);
    for k in 0..n - 6 {
        // Times relative to the window's middle, scaled by its span, for conditioning.
        let span = t[k + 6] - t[k];
        if !(span > 0.0) {
            continue;
        }
        let u = |j: usize| (t[k + j] - t[k + 3]) / span;
        let w: [f64; 7] =
            std::array::from_fn(|j| 1.0 / (0..7).filter(|&i| i != j).map(|i| u(j) - u(i)).product::<f64>());
        let d: f64 = (0..7).map(|j| w[j] * y[k + j]).sum();
        let g = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        if g.is_finite() && g > 0.0 {
            z.push(d.abs() / g);
        }
    }
    if z.is_empty() {
        return 0.0;
    }
    let mid = z.len() / 2;
    let (_, med, _) = z.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    1.4826 * *med
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_estimate_recovers_white_noise_on_a_smooth_signal() {
        // A deterministic pseudo-random sequence (LCG, Box–Muller) on a 1 Hz sine at 100 Hz.
        let mut s: u64 = 12345;
        let mut u = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let sigma = 1e-4;
        let y = (0..4000).map(|k| {
            let t = k as f64 * 0.01 + 0.003 * (k as f64 * 1.7).sin();
            let n = (-2.0 * u().ln()).sqrt() * (2.0 * std::f64::consts::PI * u()).cos();
            0.02 * (2.0 * std::f64::consts::PI * t).sin() + sigma * n
        });
        let t: Vec<f64> = (0..4000)
            .map(|k| k as f64 * 0.01 + 0.003 * (k as f64 * 1.7).sin())
            .collect();
        let est = noise_from_residual(&t, &y.collect::<Vec<_>>());
        assert!((est / sigma - 1.0).abs() < 0.05, "estimate {est}");
        let clean: Vec<f64> = t
            .iter()
            .map(|t| 0.02 * (2.0 * std::f64::consts::PI * t).sin())
            .collect();
        assert!(noise_from_residual(&t, &clean) < 1e-8);
    }

    #[test]
    fn without_noise_the_first_rung_wins_and_its_bias_bound_holds() {
        let mut d = Differentiator::new(None).unwrap();
        let dt = 0.01;
        let w = 2.0 * std::f64::consts::PI;
        let y = |j: usize| 0.02 * (w * j as f64 * dt).sin();
        let t = |j: usize| j as f64 * dt;
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        for k in [2usize, 40, 97] {
            let f = d.fit(None, t, y, k, 100, Some(dt), 0.0, true, &mut out).unwrap();
            assert_eq!((f.len, f.rung), (LADDER[0].0, Some(0)));
            let acc: f64 = (0..f.len).map(|j| out[2 * MAX_WINDOW + j] * y(f.start + j)).sum();
            let truth = -0.02 * w * w * (w * k as f64 * dt).sin();
            assert!(
                (acc - truth).abs() <= f.bias[2],
                "k {k}: error {} bound {}",
                acc - truth,
                f.bias[2]
            );
            assert!(f.bias[2] < 5.0 * (acc - truth).abs().max(1e-4), "bound not tight");
        }
    }

    #[test]
    fn moments_give_the_same_fits_as_the_coefficients() {
        let mut d = Differentiator::new(None).unwrap();
        let dt = 0.01;
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        for (sigma, amp) in [(0.0, 0.02), (1e-4, 0.02), (1e-4, 0.0), (3e-7, 0.005)] {
            let y = |j: usize| {
                let t = j as f64 * dt;
                1.6 + 0.3 * (1.1 * t).sin()
                    + amp * (std::f64::consts::TAU * t).sin()
                    + sigma * ((j * 7919 % 1000) as f64 / 500.0 - 1.0)
            };
            for k in [25usize, 60, 174] {
                let (fast, v) = d.fit_central(y, k, 200, dt, sigma).unwrap();
                let f = d
                    .fit(None, |j| j as f64 * dt, y, k, 200, Some(dt), sigma, false, &mut out)
                    .unwrap();
                assert_eq!(
                    (fast.start, fast.len, fast.rung),
                    (f.start, f.len, f.rung),
                    "σ {sigma}, k {k}"
                );
                for dd in 0..3 {
                    let c = &out[dd * MAX_WINDOW..dd * MAX_WINDOW + f.len];
                    let x: f64 = c.iter().enumerate().map(|(j, c)| c * y(f.start + j)).sum();
                    assert!(
                        (x - v[dd]).abs() <= 1e-9 * x.abs().max(1e-3),
                        "σ {sigma}, k {k}, d {dd}: {x} vs {}",
                        v[dd]
                    );
                }
            }
        }
    }

    /// A seeded white-noise sequence (LCG, Box–Muller) of 1σ `sigma` (also used by
    /// the smoother's tests).
    pub(super) fn white(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut u = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| sigma * (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos())
            .collect()
    }

    /// The pilot difference's noise gain against the spread of D = ŷ''_a − ŷ''_b over
    /// many noise realisations, at an interior row and at a segment's end (where the
    /// two windows are shifted inward differently), uniform and uneven times.
    #[test]
    fn pilot_difference_gain_matches_monte_carlo() {
        let mut d = Differentiator::new(None).unwrap();
        let dt = 0.01;
        let (a, b) = (1usize, 2usize);
        for (k, uneven) in [(60usize, false), (1, false), (60, true)] {
            let t = |j: usize| j as f64 * dt + if uneven { 0.003 * (j as f64 * 1.7).sin() } else { 0.0 };
            let step = (!uneven).then_some(dt);
            let (mut s1, mut s2) = (0.0, 0.0);
            let runs = 4000;
            let mut gain = 0.0;
            for r in 0..runs {
                let y = white(120, 1.0, 17 + r as u64);
                let series = Series {
                    t,
                    y: |j: usize| y[j],
                    seg: 120,
                    dt: step,
                    sigma: 1.0,
                    origin: None,
                };
                // A new series: its candidates are not the last one's (`fit` does this).
                d.cands.clear();
                let ca = d.candidate(&series, k, a).unwrap();
                let cb = d.candidate(&series, k, b).unwrap();
                gain = d.difference_gain(a, &ca, b, &cb, step);
                let x = ca.a - cb.a;
                s1 += x;
                s2 += x * x;
            }
            let sd = (s2 / runs as f64 - (s1 / runs as f64).powi(2)).sqrt();
            // 4000 runs: the sample sd is within about 1.1 % (1σ) of the truth.
            assert!(
                (sd / gain - 1.0).abs() < 0.05,
                "k {k}, uneven {uneven}: sd {sd} vs gain {gain}"
            );
        }
    }

    /// Noise alone (a straight line, so y'''' = 0): the 3σ test leaves almost every
    /// row without a signed bias estimate (the former 1σ test, with the two rungs'
    /// noise taken as independent, left most rows at the noise floor), while the bias
    /// bound of the data-chosen rung stays at the pilot's noise floor: never 0, and at
    /// centred rows about ten times the rung's own noise 1σ (the widest rung, whose
    /// only pilot partner is the noisier 35-sample rung; the one-sided rows at the
    /// log's ends reach about 110). Order-3 ladder (`weigh`'s) with the limits it had
    /// as the default; the order-5 ladder's worst centred row is higher (measured 54,
    /// a middle order-5 rung whose pilot partner is the next one), held below 60.
    #[test]
    fn noise_alone_gives_no_bias_estimate_and_a_floor_bound() {
        for (ladder, max_hi) in [(Ladder::Cubic, 40.0), (Ladder::Quintic, 60.0)] {
            noise_floor_bound(ladder, max_hi);
        }
    }

    fn noise_floor_bound(ladder: Ladder, max_hi: f64) {
        let mut d = Differentiator::with_ladder(None, ladder).unwrap();
        let dt = 0.01;
        let sigma = 1e-4;
        let n = 3000;
        let noise = white(n, sigma, 99);
        let y = |j: usize| 1.6 + 0.05 * j as f64 * dt + noise[j];
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        let (mut biased, mut lo, mut centred) = (0, f64::INFINITY, Vec::new());
        for k in 0..n {
            let f = d
                .fit(None, |j| j as f64 * dt, y, k, n, Some(dt), sigma, true, &mut out)
                .unwrap();
            biased += usize::from(f.lead[2] != 0.0);
            let c2 = &out[2 * MAX_WINDOW..2 * MAX_WINDOW + f.len];
            let s = sigma * c2.iter().map(|c| c * c).sum::<f64>().sqrt();
            lo = lo.min(f.bias[2] / s);
            if (MAX_WINDOW / 2..n - MAX_WINDOW / 2).contains(&k) {
                centred.push(f.bias[2] / s);
            }
        }
        centred.sort_by(f64::total_cmp);
        let (med, hi) = (centred[centred.len() / 2], centred[centred.len() - 1]);
        eprintln!("{ladder:?}: bias bound / noise 1σ: min {lo:.2}; centred rows: median {med:.2}, max {hi:.2}");
        assert!(biased * 100 <= 2 * n, "{biased} of {n} rows carry a signed bias estimate");
        assert!(lo > 0.0 && med < 15.0 && hi < max_hi, "bias bound / noise 1σ {lo}, {med}, {hi}");
    }

    /// The order-5 ladder's bias bound against analytic signals, noise-free (so the
    /// whole error is bias, beside the coefficients' own rounding).
    /// - Smooth signals (1–4 Hz sines over a slow sweep at 50–200 Hz, where the y⁽⁶⁾ remainder is the
    ///   smaller bound): |ŷ^(d) − y^(d)| ≤ bias_d at every row, for the value, rate and
    ///   acceleration, and the bound is useful (median within 20 times the median
    ///   acceleration error; measured 5–8 times).
    /// - A C3 step (35u⁴ − 84u⁵ + 70u⁶ − 20u⁷, y'''' jumps at both ends): the bound
    ///   fails on at most two row-derivatives per jump (two jumps). Measured: 3, 3 and
    ///   2 at 50, 100 and 200 Hz, the rate at or next to a jump's row, error/bound up
    ///   to 1.1, 2.0 and 3.8 (neither pilot reads the jump there: the y⁽⁶⁾ one
    ///   under-reads it and is the smaller bound). Known and kept: a shortfall at the
    ///   onset of a C3 step; the order-3 ladder fails there too (1, 1 and 0 rows,
    ///   error/bound up to 1.95).
    #[test]
    fn order_5_bias_bound_holds_on_analytic_signals() {
        use std::f64::consts::TAU;
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        type Signal = Box<dyn Fn(f64) -> [f64; 3]>;
        // A sine with a phase and a slow sweep, as a cylinder moves: a pure sine
        // sampled at its own zeros is exactly odd about those samples, where every
        // centred window's acceleration agrees to rounding, and the rule (which
        // compares accelerations only) takes the widest window, with a rate error of
        // 15 % of its amplitude and a bound its pilots (read at the same symmetric
        // samples) put at 1e-14. No measured log is exactly symmetric.
        let sine = |a: f64, f: f64| -> Signal {
            Box::new(move |t: f64| {
                let (w, ph) = (TAU * f, 0.3);
                [
                    0.1 * t * t + a * (w * t + ph).sin(),
                    0.2 * t + a * w * (w * t + ph).cos(),
                    0.2 - a * w * w * (w * t + ph).sin(),
                ]
            })
        };
        // A 0.6 s C3 step of 0.3 m starting at 0.5 s.
        let step: Signal = Box::new(|t: f64| {
            let (h, t0, dur) = (0.3, 0.5, 0.6);
            let u = ((t - t0) / dur).clamp(0.0, 1.0);
            let p = 35.0 * u.powi(4) - 84.0 * u.powi(5) + 70.0 * u.powi(6) - 20.0 * u.powi(7);
            let dp = 140.0 * u.powi(3) - 420.0 * u.powi(4) + 420.0 * u.powi(5) - 140.0 * u.powi(6);
            let ddp = 420.0 * u.powi(2) - 1680.0 * u.powi(3) + 2100.0 * u.powi(4) - 840.0 * u.powi(5);
            [h * p, h * dp / dur, h * ddp / (dur * dur)]
        });
        let cases: Vec<(&str, Signal, bool)> = vec![
            ("1 Hz", sine(0.02, 1.0), true),
            ("2 Hz", sine(0.01, 2.0), true),
            ("4 Hz", sine(0.005, 4.0), true),
            ("C3 step", step, false),
        ];
        for (name, sig, smooth) in &cases {
            for rate in [50.0, 100.0, 200.0] {
                let dt = 1.0 / rate;
                let n = (1.6 * rate) as usize;
                let y = |j: usize| 1.2 + sig(j as f64 * dt)[0];
                // Per ladder: row-derivatives where the bound fails, the worst
                // error/bound; the order-5 accelerations' errors and bounds.
                let mut fails = [0usize; 2];
                let mut worst = [0.0f64; 2];
                let (mut errs, mut bounds) = (Vec::new(), Vec::new());
                for (li, ladder) in [Ladder::Quintic, Ladder::Cubic].into_iter().enumerate() {
                    let mut d = Differentiator::with_ladder(None, ladder).unwrap();
                    for k in 0..n {
                        let f = d.fit(None, |j| j as f64 * dt, y, k, n, Some(dt), 0.0, true, &mut out).unwrap();
                        let truth = sig(k as f64 * dt);
                        for dd in 0..3 {
                            let c = &out[dd * MAX_WINDOW..dd * MAX_WINDOW + f.len];
                            let mut est: f64 = c.iter().enumerate().map(|(j, c)| c * y(f.start + j)).sum();
                            if dd == 0 {
                                est -= 1.2;
                            }
                            let err = (est - truth[dd]).abs();
                            // The coefficients' own rounding, times the samples (y ≈ 1.2 m):
                            // a one-sided order-5 fit solves a Gram matrix of condition ~1e8
                            // in the monomial basis (measured: 2.4e-11 m on the value at a
                            // log's first row, 200 Hz), far below any load's resolution.
                            let round = 1e-10 * 1.2 * c.iter().map(|c| c.abs()).sum::<f64>();
                            if err > f.bias[dd] + round {
                                fails[li] += 1;
                                worst[li] = worst[li].max(err / f.bias[dd]);
                                assert!(
                                    !smooth || li == 1,
                                    "{name} at {rate} Hz, row {k}, d {dd} (window {}): error {err:.3e} > bound {:.3e}",
                                    f.len,
                                    f.bias[dd]
                                );
                            }
                            if dd == 2 && li == 0 {
                                errs.push(err);
                                bounds.push(f.bias[dd]);
                            }
                        }
                    }
                }
                errs.sort_by(f64::total_cmp);
                bounds.sort_by(f64::total_cmp);
                let (me, mb) = (errs[errs.len() / 2], bounds[bounds.len() / 2]);
                eprintln!(
                    "{name} at {rate} Hz: acceleration error median {me:.2e}, bound median {mb:.2e}; \
                     bound fails on {} (order 5) and {} (order 3) of {} row-derivatives, worst error/bound {:.2} and {:.2}",
                    fails[0],
                    fails[1],
                    3 * n,
                    worst[0],
                    worst[1]
                );
                if *smooth {
                    assert!(mb <= 20.0 * me.max(1e-9), "{name} at {rate} Hz: bound {mb:.2e} vs error {me:.2e}");
                } else {
                    assert!(fails[0] <= 4, "{name} at {rate} Hz: {} of {} fail", fails[0], 3 * n);
                }
            }
        }
    }

    #[test]
    fn with_noise_a_gentle_signal_takes_a_wide_window() {
        let mut d = Differentiator::new(None).unwrap();
        let dt = 0.01;
        let y = |j: usize| 1.6 + 0.3 * (0.5 * j as f64 * dt).sin();
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        let f = d
            .fit(None, |j| j as f64 * dt, y, 200, 400, Some(dt), 1e-4, true, &mut out)
            .unwrap();
        assert_eq!(f.len, MAX_WINDOW);
    }
}
