//! The Rauch–Tung–Striebel smoother, one per channel: the alternative to the
//! Savitzky–Golay ladder for noisy logs (`--differentiator rts`).
//!
//! - **Model.** Constant jerk: the state x = (y, y', y'', y''') is driven by white snap
//!   of spectral density q. Over a step dt (each step its own: uneven sampling needs
//!   nothing more) the transition is F_ij = dt^(j−i)/(j−i)! and the process noise, in
//!   closed form, Q_ij = q dt^(7−i−j) / ((3−i)! (3−j)! (7−i−j)). A sample measures y
//!   with white noise of variance r: the stated σ², or the residual estimate.
//! - **The process noise by maximum likelihood.** q is the one free figure: per channel
//!   and segment, the innovations' Gaussian log-likelihood over the segment's first
//!   [`FIT_ROWS`] samples is maximised over log q (a coarse grid over 20 decades of the
//!   dimensionless λ = q dt⁷ / r, then a golden-section search around the best point).
//!   It runs once per segment, not per row.
//! - **Start.** The first four samples of a segment are interpolated exactly by a cubic
//!   (the state at the fourth, with covariance r A Aᵀ): no prior to choose, and the
//!   likelihood counts the innovations after it. The first three samples' states are
//!   the fourth's, carried back by F(−dt).
//! - **Fixed lag.** [`FixedLag`] keeps the last [`RING`] samples' filtered states and
//!   smoother gains in fixed arrays (nalgebra's stack matrices): a sample is smoothed
//!   by the backward pass from the newest sample, at most [`LAG`] samples later (at a
//!   segment's end, fewer: there it is the full RTS smoother). Nothing is allocated
//!   per sample; the memory is `RING` × 73 f64 per channel (the slots and the steady
//!   state's covariance table; 57 kB; 0.28 MB for five channels), plus the smoothed
//!   block (`BLOCK` × 20 f64 per channel).
//! - **Steady state.** On uniform sampling the filtered covariance converges, and with
//!   it the prediction, both gains and, back from the newest sample, the smoothed
//!   covariances. Once it has stopped changing (to the rounding floor) under a
//!   repeated step, [`FixedLag`] keeps that step's matrices: a sample then costs a
//!   state prediction and update (no 4×4 products, no Cholesky), and a backward step
//!   a gain times a 4-vector, its covariance read from a table made once per run.
//!   Steps count as repeated within [`STEP_TOL`] relative (decimal timestamps differ
//!   in their last bits), or within the timestamps' own resolution (2 ε |t|: late in
//!   a long log the steps' last bits differ by more than `STEP_TOL`;
//!   `steps_within_the_timestamps_resolution_keep_the_steady_state`); a longer or
//!   shorter step leaves the steady state, and the
//!   exact per-step matrices are used until it settles again. Against the full
//!   recursion the smoothed states and covariances agree to ~1e-13 (the step
//!   tolerance adds ~3e-11 on the covariances; `the_steady_state_shortcut_matches_the_full_recursion`).
//!   The likelihood in the q fit keeps its own exact-bits shortcut (q unchanged).
//! - **σ.** The smoothed covariance's (y, y', y'') block is the derivative covariance
//!   that the Jacobian propagates (the role of σ² C Cᵀ for a Savitzky–Golay window).
//!   It is a posterior under the fitted model, so it carries the model's own bias
//!   (the process noise) and no separate bias bound is added.

use nalgebra::{SMatrix, SVector};

/// The smoother's state: value, rate, acceleration, jerk.
pub type State = SVector<f64, 4>;
/// A 4×4 matrix of the state space.
pub type Mat = SMatrix<f64, 4, 4>;

/// How many samples past a row its smoothing looks, at least (the offline engine
/// waits for them).
pub const LAG: usize = 64;
/// Rows smoothed by one backward pass ([`FixedLag::sweep`]): the pass from the newest
/// sample runs down through a block of this many rows, so a row costs
/// (LAG + BLOCK)/BLOCK backward steps instead of LAG, and each row of the block is
/// smoothed with a lag of LAG to LAG + BLOCK − 1 samples.
pub const BLOCK: usize = 32;
/// Samples kept by a [`FixedLag`] smoother: a block, its lag, and one more.
pub const RING: usize = LAG + BLOCK + 1;
/// Samples of a segment's start over which q is fitted.
pub const FIT_ROWS: usize = 1000;
/// The least measurement variance, relative to the squared sample magnitude: the
/// filter needs r > 0, and a noise-free log's residual estimate can be 0.
const R_FLOOR: f64 = 1e-20;
/// The bracket of log10 λ, λ = q dt⁷ / r, and its coarse grid step.
const LOG_LAMBDA: (f64, f64, f64) = (-18.0, 2.0, 2.0);
/// Golden-section iterations within ± one grid step of the best grid point.
const GOLDEN_STEPS: usize = 12;

const FACT: [f64; 8] = [1.0, 1.0, 2.0, 6.0, 24.0, 120.0, 720.0, 5040.0];

/// Which differentiator the engine uses for data-chosen bandwidths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Choice {
    /// The Savitzky–Golay ladder on noise-free logs; on noisy ones (a length's σ at or
    /// above [`AUTO_RTS_SIGMA`], or a smoothed force's at or above
    /// [`AUTO_RTS_FORCE_SIGMA`]) per channel and row the ladder or the RTS smoother,
    /// whichever has the smaller error bar, its bias bound grown by the two estimates'
    /// disagreement that neither bar explains. The default.
    #[default]
    Auto,
    /// Always the Savitzky–Golay ladder.
    Savgol,
    /// Always the Rauch–Tung–Striebel smoother.
    Rts,
}

/// The length noise 1σ (m, stated or estimated) from which `auto` takes the RTS smoother.
pub const AUTO_RTS_SIGMA: f64 = 1e-5;
/// The same for a cylinder force's noise 1σ (N): 0.05 bar on both chambers of the
/// default loader's lift cylinder is about 240 N; a noise-free log's residual estimate
/// is far below 1 N.
pub const AUTO_RTS_FORCE_SIGMA: f64 = 1.0;

/// Transition of the constant-jerk model over a step dt.
pub fn transition(dt: f64) -> Mat {
    // The powers by products, not `powi` (a libm call per entry, made again at every
    // new step's bits): dt·dt and dt·(dt·dt) are the bits powi gives.
    let d2 = dt * dt;
    let pow = [1.0, dt, d2, dt * d2];
    Mat::from_fn(|i, j| if j >= i { pow[j - i] / FACT[j - i] } else { 0.0 })
}

/// Process noise of the constant-jerk model over a step dt, white snap of density q.
pub fn process_noise(dt: f64, q: f64) -> Mat {
    Mat::from_fn(|i, j| {
        let e = 7 - i - j;
        q * dt.powi(e as i32) / (FACT[3 - i] * FACT[3 - j] * e as f64)
    })
}

/// The state at t[3] of the cubic through four samples, and the gain A with state = A y.
fn interpolate(t: [f64; 4], y: [f64; 4]) -> Option<(State, Mat)> {
    let v = Mat::from_fn(|j, m| (t[j] - t[3]).powi(m as i32));
    let inv = v.try_inverse()?;
    // Coefficients a = V⁻¹ y; the state's d-th entry is d! a_d.
    let a = Mat::from_fn(|d, j| FACT[d] * inv[(d, j)]);
    let x = a * State::from(y);
    x.iter().all(|v| v.is_finite()).then_some((x, a))
}

fn symmetric(m: Mat) -> Mat {
    (m + m.transpose()) * 0.5
}

/// One measurement update of the prediction (xp, pp) with sample y of variance r:
/// the filtered state, its covariance and the innovation's (v, S). With gain
/// k = p₀/S (p₀ = Pp's first column) the Joseph form (I − k e₀ᵀ) Pp (I − k e₀ᵀ)ᵀ +
/// r k kᵀ equals Pp − p₀ p₀ᵀ/S exactly; that form is symmetric by construction.
fn update(xp: &State, pp: &Mat, y: f64, r: f64) -> (State, Mat, f64, f64) {
    let s = pp[(0, 0)] + r;
    let p0: State = pp.column(0).into();
    let v = y - xp[0];
    let x = xp + p0 * (v / s);
    let p = pp - p0 * p0.transpose() / s;
    (x, p, v, s)
}

/// The step's transition and process noise, reused while the step's bits repeat
/// (uniform sampling): (dt bits, F, Q).
#[derive(Debug, Clone, Copy)]
struct StepCache {
    bits: u64,
    f: Mat,
    q: Mat,
}

impl StepCache {
    fn new() -> Self {
        StepCache {
            bits: u64::MAX,
            f: Mat::zeros(),
            q: Mat::zeros(),
        }
    }

    fn get(&mut self, dt: f64, q: f64) -> (Mat, Mat) {
        if dt.to_bits() != self.bits {
            *self = StepCache {
                bits: dt.to_bits(),
                f: transition(dt),
                q: process_noise(dt, q),
            };
        }
        (self.f, self.q)
    }
}

/// Relative difference of two steps under which [`FixedLag`]'s covariance recursion
/// counts them as one step (the same F and Q; the states always use the step's own
/// F). Decimal timestamps make a uniform log's steps differ in their last bits
/// (0.01 s written with two decimals differs by up to 2.3e-11 relative at 2000 s;
/// no run of equal bits there is longer than 30 rows), and without this the
/// covariance would never settle to [`STEADY_TOL`]. A step error δ moves Q by at
/// most 7δ and the gains by less, so the outputs move by about 1e-10 relative at
/// most; a jitter above it (uneven sampling) gets the exact per-step matrices.
const STEP_TOL: f64 = 1e-10;

/// [`FixedLag`]'s transitions: the step's own F for the states (by its bits), and
/// (F, Q) for the covariance, kept while steps stay within [`STEP_TOL`] of the step
/// they were made for.
#[derive(Debug, Clone, Copy)]
struct LagCache {
    /// [`STEP_TOL`], or 0 for the exact per-step matrices (tests).
    tol: f64,
    exact: (u64, Mat),
    dt: f64,
    f: Mat,
    q: Mat,
}

impl LagCache {
    fn new(tol: f64) -> Self {
        LagCache {
            tol,
            exact: (u64::MAX, Mat::zeros()),
            dt: f64::NAN,
            f: Mat::zeros(),
            q: Mat::zeros(),
        }
    }

    /// The step's own transition (for the states).
    fn state(&mut self, dt: f64) -> Mat {
        if dt.to_bits() != self.exact.0 {
            self.exact = (dt.to_bits(), transition(dt));
        }
        self.exact.1
    }

    /// Whether `dt`, a step ending at time `t`, counts as the step `of`: within
    /// [`STEP_TOL`] relative, or within the timestamps' own resolution. A difference
    /// of two times near t is only known to about one ulp of t (2 ε |t| bounds it), so
    /// steps that differ by less are the same step as far as the log can tell: at
    /// t = 10 000 s, 0.01 s steps written with two decimals differ by up to 1.8e-10
    /// relative, and past about 5 000 s most steps left the steady state (18 % of a
    /// 1M-row log's steps took the exact recursion, with its Cholesky).
    fn same(&self, dt: f64, of: f64, t: f64) -> bool {
        let resolution = if self.tol > 0.0 { 2.0 * f64::EPSILON * t.abs() } else { 0.0 };
        (dt - of).abs() <= self.tol * of.abs() + resolution
    }

    /// Whether `dt` (ending at `t`) counts as the cached covariance step.
    fn same_step(&self, dt: f64, t: f64) -> bool {
        self.same(dt, self.dt, t)
    }

    /// (F, Q) for the covariance recursion.
    fn cov(&mut self, dt: f64, t: f64, q: f64) -> (Mat, Mat) {
        if !self.same_step(dt, t) {
            let f = self.state(dt);
            (self.dt, self.f, self.q) = (dt, f, process_noise(dt, q));
        }
        (self.f, self.q)
    }
}

/// The smoother gain G = P Fᵀ Pp⁻¹ of a step (P the earlier sample's filtered
/// covariance, Pp the next one's prediction): Gᵀ = Pp⁻¹ F P, by Cholesky.
fn gain(p: &Mat, f: &Mat, pp: &Mat) -> Mat {
    let fp = f * p;
    match pp.cholesky() {
        Some(c) => c.solve(&fp).transpose(),
        None => pp.try_inverse().map_or(Mat::zeros(), |inv| (inv * fp).transpose()),
    }
}

/// The measurement variance actually used for σ² on samples of magnitude `scale`.
pub fn variance(sigma: f64, scale: f64) -> f64 {
    (sigma * sigma).max(R_FLOOR * scale * scale).max(f64::MIN_POSITIVE)
}

/// The innovations' log-likelihood (less its constant) of samples `0..n` under
/// spectral density q and measurement variance r; −∞ when the filter cannot start.
pub fn log_likelihood(t: &impl Fn(usize) -> f64, y: &impl Fn(usize) -> f64, n: usize, q: f64, r: f64) -> f64 {
    if n < 5 {
        return f64::NEG_INFINITY;
    }
    let Some((mut x, a)) = interpolate([t(0), t(1), t(2), t(3)], [y(0), y(1), y(2), y(3)]) else {
        return f64::NEG_INFINITY;
    };
    let mut p = symmetric(a * a.transpose() * r);
    let mut ll = 0.0;
    let mut cache = StepCache::new();
    // Once the filtered covariance stops changing under a repeated step (uniform
    // sampling), the gain and S are constant: (step bits, gain, S, ln S).
    let mut steady: Option<(u64, State, f64, f64)> = None;
    for i in 4..n {
        let dt = t(i) - t(i - 1);
        let (f, qm) = cache.get(dt, q);
        let xp = f * x;
        if let Some((bits, k, s, ln_s)) = steady.filter(|s| s.0 == dt.to_bits()) {
            let v = y(i) - xp[0];
            x = xp + k * v;
            ll -= 0.5 * (ln_s + v * v / s);
            steady = Some((bits, k, s, ln_s));
            continue;
        }
        steady = None;
        let pp = symmetric(f * p * f.transpose() + qm);
        let (xn, pn, v, s) = update(&xp, &pp, y(i), r);
        if !(s > 0.0) || !s.is_finite() {
            return f64::NEG_INFINITY;
        }
        ll -= 0.5 * (s.ln() + v * v / s);
        let settled = (pn - p)
            .iter()
            .zip(pn.iter())
            .all(|(d, v)| d.abs() <= STEADY_TOL * v.abs());
        if settled {
            steady = Some((dt.to_bits(), pp.column(0) / s, s, s.ln()));
        }
        (x, p) = (xn, pn);
    }
    ll
}

/// Relative change of every filtered covariance entry under which the likelihood's
/// filter counts as settled (steady-state gain).
const STEADY_TOL: f64 = 1e-12;

/// The maximum-likelihood spectral density q of samples `0..n` (measurement variance
/// r): a grid over log10 λ, λ = q dt⁷ / r with dt the mean step, then golden section.
pub fn fit_q(t: &impl Fn(usize) -> f64, y: &impl Fn(usize) -> f64, n: usize, r: f64) -> f64 {
    if n < 6 {
        return 0.0;
    }
    let dt = (t(n - 1) - t(0)) / (n - 1) as f64;
    let q_of = |l: f64| 10f64.powf(l) * r / dt.powi(7);
    let ll = |l: f64| log_likelihood(t, y, n, q_of(l), r);
    let (lo, hi, step) = LOG_LAMBDA;
    let (mut best, mut best_ll) = (lo, f64::NEG_INFINITY);
    let mut l = lo;
    while l <= hi + 1e-9 {
        let v = ll(l);
        if v > best_ll {
            (best, best_ll) = (l, v);
        }
        l += step;
    }
    // Golden section on [best − step, best + step], clamped to the bracket.
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = ((best - step).max(lo), (best + step).min(hi));
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (ll(c), ll(d));
    for _ in 0..GOLDEN_STEPS {
        if fc > fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = ll(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = ll(d);
        }
    }
    let l = if fc.max(fd) >= best_ll {
        if fc > fd {
            c
        } else {
            d
        }
    } else {
        best
    };
    q_of(l)
}

/// One sample's record in the ring.
#[derive(Debug, Clone, Copy)]
struct Slot {
    t: f64,
    /// Filtered state and covariance (zero for the three samples before the start).
    x: State,
    p: Mat,
    /// The prediction into this sample (zero at and before the start).
    xp: State,
    pp: Mat,
    /// Smoother gain from the next sample back to this one (set when it arrives).
    g: Mat,
}

impl Default for Slot {
    fn default() -> Self {
        Slot {
            t: 0.0,
            x: State::zeros(),
            p: Mat::zeros(),
            xp: State::zeros(),
            pp: Mat::zeros(),
            g: Mat::zeros(),
        }
    }
}

/// The filter's steady state: on uniform sampling the filtered covariance converges
/// (the Riccati recursion contracts), and then so do the prediction, the gains and,
/// back from the newest sample, the smoothed covariances. Once the filtered
/// covariance changes by no more than [`STEADY_TOL`] relative per entry over a step
/// (the criterion of [`log_likelihood`]), the step's matrices are kept and reused,
/// and a step costs two 4-vector products instead of six 4×4 ones and a Cholesky.
#[derive(Debug, Clone, Copy)]
struct Steady {
    /// The step they hold for (others within [`STEP_TOL`] count as it).
    dt: f64,
    /// Filtered covariance, prediction, smoother gain, measurement gain p₀/S.
    p: Mat,
    pp: Mat,
    g: Mat,
    k: State,
    /// The first sample (count index) with these p and pp, and (if not the newest)
    /// this g: the samples from it to the newest. Their slots' matrices are stale
    /// until [`FixedLag::leave_steady`] writes them.
    from: usize,
}

/// The relative change per step (largest over the entries) of [`FixedLag`]'s filtered
/// covariance at which it counts as at its fixed point: a few rounding errors. The
/// shortcut then gives the full recursion's smoothed states and covariances to about
/// 1e-13 (measured: `the_steady_state_shortcut_matches_the_full_recursion`).
const SETTLED_TOL: f64 = 1e-15;
/// Steps without a smaller change after which a change of at most [`STEADY_TOL`]
/// counts as the rounding floor too (some 60× less on the way down at 0.984 a step).
const SETTLED_STEPS: u32 = 256;

/// A forward Kalman filter with the last [`RING`] samples kept for the RTS backward
/// pass: smoothed estimates at a fixed lag, in fixed arrays.
#[derive(Debug, Clone)]
pub struct FixedLag {
    ring: [Slot; RING],
    /// Samples filtered since the last reset.
    count: usize,
    q: f64,
    r: f64,
    /// The first four samples, until the filter starts.
    head: [(f64, f64); 4],
    cache: LagCache,
    /// Whether the steady state may be used (false: the full recursion on every
    /// step; for tests), and the covariance step tolerance ([`STEP_TOL`]; 0 for the
    /// exact per-step matrices, for tests).
    shortcut: bool,
    step_tol: f64,
    /// The least largest relative change of the filtered covariance over a step in
    /// the present run of repeated steps, and the steps since.
    least_change: (f64, u32),
    steady: Option<Steady>,
    /// With `steady`: the smoothed covariance `b` steps back from a newest sample of
    /// the steady run, while the steps back stay in it (`table[0]` = its p). The
    /// same expression as [`FixedLag::sweep`]'s recursion on the same matrices, so
    /// the same bits; computed once per steady run instead of once per sweep step.
    table: [Mat; RING],
}

impl Default for FixedLag {
    fn default() -> Self {
        FixedLag {
            ring: [Slot::default(); RING],
            count: 0,
            q: 0.0,
            r: 1.0,
            head: [(0.0, 0.0); 4],
            cache: LagCache::new(STEP_TOL),
            shortcut: true,
            step_tol: STEP_TOL,
            least_change: (f64::INFINITY, 0),
            steady: None,
            table: [Mat::zeros(); RING],
        }
    }
}

impl FixedLag {
    /// Starts a new segment with spectral density q and measurement variance r.
    pub fn reset(&mut self, q: f64, r: f64) {
        self.count = 0;
        self.q = q;
        self.r = r;
        self.cache = LagCache::new(self.step_tol);
        self.steady = None;
        self.least_change = (f64::INFINITY, 0);
    }

    /// Samples taken since the reset.
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Whether the filter has started (four samples in), so that [`Self::smoothed`] works.
    pub fn started(&self) -> bool {
        self.count >= 4
    }

    fn slot(&mut self, i: usize) -> &mut Slot {
        &mut self.ring[i % RING]
    }

    /// Ends the steady run: its slots still in the ring get its matrices written
    /// (at most [`RING`] copies, once per run, not per sample).
    fn leave_steady(&mut self) {
        if let Some(st) = self.steady.take() {
            for i in st.from.max(self.count.saturating_sub(RING))..self.count {
                let s = self.slot(i);
                (s.p, s.pp, s.g) = (st.p, st.pp, st.g);
            }
        }
    }

    /// Takes sample (t, y), the next in time. False if the filter could not start on
    /// it (four samples at coincident times) or its update is not finite; the
    /// smoother is then reset and starts again at the next sample.
    pub fn push(&mut self, t: f64, y: f64) -> bool {
        let i = self.count;
        if i < 4 {
            self.steady = None;
            self.head[i] = (t, y);
            *self.slot(i) = Slot { t, ..Slot::default() };
            self.count += 1;
            if i < 3 {
                return true;
            }
            let Some((x, a)) = interpolate(self.head.map(|h| h.0), self.head.map(|h| h.1)) else {
                self.count = 0;
                return false;
            };
            let p = symmetric(a * a.transpose() * self.r);
            // The first three samples are the start's state carried back exactly.
            for j in 0..3 {
                let back = transition(self.head[j].0 - self.head[j + 1].0);
                self.slot(j).g = back;
            }
            let s = self.slot(3);
            (s.x, s.p) = (x, p);
            return true;
        }
        let (prev_t, prev_x) = {
            let prev = &self.ring[(i - 1) % RING];
            (prev.t, prev.x)
        };
        let dt = t - prev_t;
        let f_state = self.cache.state(dt);
        let xp = f_state * prev_x;
        // (Only the gain is copied out: the whole `Steady` is 54 f64.)
        let steady_k = self
            .steady
            .as_ref()
            .filter(|st| self.cache.same(dt, st.dt, t))
            .map(|st| st.k);
        if let Some(k) = steady_k {
            // Steady: the kept gain; p, pp and g are the run's (see `Steady::from`).
            let x = xp + k * (y - xp[0]);
            if !x.iter().all(|v| v.is_finite()) {
                self.count = 0;
                self.steady = None;
                return false;
            }
            let s = self.slot(i);
            (s.t, s.x, s.xp) = (t, x, xp);
            self.count += 1;
            return true;
        }
        self.leave_steady();
        let prev_p = self.ring[(i - 1) % RING].p;
        let (f, qm) = self.cache.cov(dt, t, self.q);
        let pp = symmetric(f * prev_p * f.transpose() + qm);
        let (x, p, _, s) = update(&xp, &pp, y, self.r);
        if !(s > 0.0) || !x.iter().chain(p.iter()).all(|v| v.is_finite()) {
            self.count = 0;
            return false;
        }
        let g = gain(&prev_p, &f, &pp);
        self.slot(i - 1).g = g;
        *self.slot(i) = Slot {
            t,
            x,
            p,
            xp,
            pp,
            g: Mat::zeros(),
        };
        self.count += 1;
        // Settled when the step repeats the previous one's (F, Q) and p has stopped
        // changing: from here the run's matrices are this step's. The recursion
        // contracts slowly (by about 0.98 a step on the noisy logs), so a change of
        // STEADY_TOL still leaves p some 50× that from its fixed point; the test is a
        // change at the rounding floor (≤ SETTLED_TOL), or one at most STEADY_TOL that
        // has not become smaller over SETTLED_STEPS steps (a higher floor).
        let (t1, t2) = (self.ring[(i - 1) % RING].t, self.ring[(i - 2) % RING].t);
        let same = i >= 5 && self.cache.same_step(t1 - t2, t1);
        let change = (p - prev_p)
            .iter()
            .zip(p.iter())
            .map(|(d, v)| d.abs() / v.abs())
            .fold(0.0, f64::max);
        if !same || change < self.least_change.0 {
            self.least_change = (if same { change } else { f64::INFINITY }, 0);
        } else {
            self.least_change.1 += 1;
        }
        let settled = self.shortcut
            && same
            && (change <= SETTLED_TOL || (change <= STEADY_TOL && self.least_change.1 >= SETTLED_STEPS));
        if settled {
            let st = Steady {
                dt: self.cache.dt,
                p,
                pp,
                g,
                k: pp.column(0) / s,
                from: i,
            };
            self.table[0] = p;
            for b in 1..RING {
                self.table[b] = symmetric(p + g * (self.table[b - 1] - pp) * g.transpose());
            }
            self.steady = Some(st);
        }
        true
    }

    /// The smoothed state of the sample `back` samples before the newest (0: the
    /// newest, the filtered state), and its covariance when `with_cov`. None before
    /// the filter has started, or past what the ring holds.
    pub fn smoothed(&self, back: usize, with_cov: bool) -> Option<(State, Mat)> {
        let mut out = [(State::zeros(), Mat::zeros())];
        self.sweep(back, with_cov, &mut out).then_some(out[0])
    }

    /// One backward pass from the newest sample: `out[j]` gets the smoothed state (and
    /// covariance when `with_cov`, else zero) of the sample `back − j` samples before
    /// the newest, for j < out.len() (and j ≤ back). False before the filter has
    /// started, or past what the ring holds.
    ///
    /// Within the steady run (the newest samples, see [`Steady`]) the steps use its
    /// gain, and the covariances come from its table; before it, the recursion goes
    /// on from the table's last value with the slots' own matrices.
    pub fn sweep(&self, back: usize, with_cov: bool, out: &mut [(State, Mat)]) -> bool {
        if !self.started() || back >= RING.min(self.count) {
            return false;
        }
        let newest = self.count - 1;
        let steady = self.steady.as_ref();
        let from = steady.map_or(usize::MAX, |st| st.from);
        let s = &self.ring[newest % RING];
        let mut x = s.x;
        let mut p = match (with_cov, steady) {
            (false, _) => Mat::zeros(),
            (true, Some(st)) => st.p,
            (true, None) => s.p,
        };
        let put = |out: &mut [(State, Mat)], b: usize, x: State, p: &Mat| {
            if b <= back && back - b < out.len() {
                out[back - b] = (x, *p);
            }
        };
        put(out, 0, x, &p);
        for i in (newest - back..newest).rev() {
            let (cur, next) = (&self.ring[i % RING], &self.ring[(i + 1) % RING]);
            match steady {
                Some(st) if i >= from => {
                    x = cur.x + st.g * (x - next.xp);
                    if with_cov {
                        p = self.table[newest - i];
                    }
                }
                _ => {
                    x = cur.x + cur.g * (x - next.xp);
                    if with_cov {
                        // The next sample's prediction is the run's when it is its first.
                        let next_pp = match steady {
                            Some(st) if i + 1 >= from => &st.pp,
                            _ => &next.pp,
                        };
                        p = symmetric(cur.p + cur.g * (p - next_pp) * cur.g.transpose());
                    }
                }
            }
            put(out, newest - i, x, &p);
        }
        true
    }
}

/// The summary's line on the RTS smoother (nothing when no row used it).
pub(crate) fn describe(f: &mut std::fmt::Formatter<'_>, st: &super::pipeline::FilterStats) -> std::fmt::Result {
    if st.rts_rows == 0 {
        return Ok(());
    }
    let q: Vec<String> = ["s_v", "l_lift", "l_tilt", "f_lift", "f_tilt"]
        .iter()
        .zip(st.rts_q)
        .filter(|(_, q)| *q > 0.0)
        .map(|(n, q)| format!("{n} {q:.3e}"))
        .collect();
    writeln!(
        f,
        "  Rauch–Tung–Striebel smoother (constant jerk, lag {LAG}) in {} rows; q by maximum likelihood: {}",
        st.rts_rows,
        q.join(", ")
    )?;
    if st.rts_won.iter().any(|n| *n > 0) {
        let won: Vec<String> = ["s_v", "l_lift", "l_tilt", "f_lift", "f_tilt"]
            .iter()
            .zip(st.rts_won)
            .map(|(n, k)| format!("{n} {:.1} %", 100.0 * k as f64 / st.rts_rows.max(1) as f64))
            .collect();
        writeln!(
            f,
            "    rows where its error bar was the smaller (used): {}",
            won.join(", ")
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Q must be the integral of F(s) e₃ e₃ᵀ F(s)ᵀ q ds: checked by the midpoint rule.
    #[test]
    fn process_noise_is_the_integral_of_the_snap() {
        let (dt, q) = (0.013, 2.5);
        let n = 20_000;
        let mut sum = Mat::zeros();
        for k in 0..n {
            let s = (k as f64 + 0.5) * dt / n as f64;
            let g = State::new(s.powi(3) / 6.0, s * s / 2.0, s, 1.0);
            sum += g * g.transpose() * (q * dt / n as f64);
        }
        let qm = process_noise(dt, q);
        for (a, b) in qm.iter().zip(sum.iter()) {
            assert!((a - b).abs() <= 1e-7 * b.abs().max(1e-30), "{a} vs {b}");
        }
    }

    /// On a cubic without noise the smoother is exact, whatever q (the model holds).
    #[test]
    fn a_cubic_is_reproduced() {
        let y = |t: f64| 0.3 + 0.2 * t - 0.7 * t * t + 0.05 * t.powi(3);
        let mut s = FixedLag::default();
        s.reset(1e-3, 1e-12);
        let times: Vec<f64> = (0..40)
            .map(|k| k as f64 * 0.01 + if k % 3 == 1 { 0.003 } else { 0.0 })
            .collect();
        for &t in &times {
            assert!(s.push(t, y(t)));
        }
        for back in 0..times.len() {
            let (x, _) = s.smoothed(back, false).unwrap();
            let t = times[times.len() - 1 - back];
            assert!((x[0] - y(t)).abs() < 1e-9, "back {back}: {} vs {}", x[0], y(t));
            assert!((x[2] - (-1.4 + 0.3 * t)).abs() < 1e-5, "back {back}: acc {}", x[2]);
        }
    }

    /// On a noisy sine the smoothed acceleration's error is within its 2σ on ≥ 90 %
    /// of samples, and the ML q is finite and positive.
    #[test]
    fn noisy_sine_is_covered_by_the_posterior() {
        let (dt, sigma) = (0.01, 1e-4);
        let n = 600;
        let mut state = 12345u64;
        let mut noise = || {
            // Box–Muller on a small LCG: deterministic, no dependency.
            let mut u = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let w = std::f64::consts::TAU;
        let truth = |t: f64| {
            [
                0.02 * (w * t).sin(),
                0.02 * w * (w * t).cos(),
                -0.02 * w * w * (w * t).sin(),
            ]
        };
        let ys: Vec<f64> = (0..n).map(|k| truth(k as f64 * dt)[0] + sigma * noise()).collect();
        let r = variance(sigma, 1.0);
        let q = fit_q(&|k| k as f64 * dt, &|k| ys[k], n, r);
        assert!(q.is_finite() && q > 0.0, "q = {q}");
        let mut s = FixedLag::default();
        s.reset(q, r);
        let (mut inside, mut total) = (0, 0);
        for k in 0..n {
            s.push(k as f64 * dt, ys[k]);
            if k >= LAG {
                let (x, p) = s.smoothed(LAG, true).unwrap();
                let tr = truth((k - LAG) as f64 * dt);
                total += 1;
                if (x[2] - tr[2]).abs() <= 2.0 * p[(2, 2)].sqrt() {
                    inside += 1;
                }
            }
        }
        assert!(inside as f64 >= 0.9 * total as f64, "{inside} of {total}");
    }

    /// A noisy sine's samples at times `t`: (t, y) with 1e-4 noise, deterministic.
    fn noisy(times: &[f64]) -> Vec<f64> {
        let mut state = 99u64;
        times
            .iter()
            .map(|&t| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64 - 0.5;
                0.02 * (std::f64::consts::TAU * t).sin() + 3.5e-4 * u
            })
            .collect()
    }

    /// The largest difference of the shortcut's sweeps from the full recursion's
    /// (exact per-step matrices, no steady state), relative per entry to the
    /// entry's scale: a state entry's largest magnitude over the run, a covariance
    /// entry's sqrt(p_aa p_bb). Also whether the steady state was used.
    fn shortcut_error(times: &[f64], step_tol: f64) -> (f64, f64, bool) {
        let ys = noisy(times);
        let r = variance(1e-4, 1.0);
        let q = fit_q(&|k| times[k], &|k| ys[k], times.len().min(FIT_ROWS), r);
        let (mut fast, mut full) = (FixedLag::default(), FixedLag::default());
        (full.shortcut, full.step_tol) = (false, step_tol);
        fast.reset(q, r);
        full.reset(q, r);
        let n = LAG + BLOCK;
        let (mut a, mut b) = (
            vec![(State::zeros(), Mat::zeros()); n],
            vec![(State::zeros(), Mat::zeros()); n],
        );
        let mut pairs = Vec::new();
        let mut used = false;
        for (&t, &y) in times.iter().zip(&ys) {
            assert!(fast.push(t, y) && full.push(t, y));
            used |= fast.steady.is_some();
            let back = (fast.len() - 1).min(n - 1);
            if fast.started() {
                assert!(fast.sweep(back, true, &mut a) && full.sweep(back, true, &mut b));
                pairs.extend(a.iter().zip(&b).take(back + 1).map(|(u, v)| (*u, *v)));
            }
        }
        let mut scale = State::zeros();
        for (_, (x, _)) in &pairs {
            scale = scale.zip_map(x, |s, v| s.max(v.abs()));
        }
        let (mut ex, mut ep) = (0f64, 0f64);
        for ((xa, pa), (xb, pb)) in &pairs {
            for j in 0..4 {
                ex = ex.max((xa[j] - xb[j]).abs() / scale[j]);
                for k in 0..4 {
                    let sc = (pb[(j, j)] * pb[(k, k)]).sqrt();
                    ep = ep.max((pa[(j, k)] - pb[(j, k)]).abs() / sc);
                }
            }
        }
        (ex, ep, used)
    }

    /// Late in a long log the steps of decimal timestamps differ by more than
    /// [`STEP_TOL`] (at t ≈ 9 000 s, 0.01 s written with two decimals: up to 1.8e-10
    /// relative), but by less than the timestamps' own resolution: they count as one
    /// step, so the steady state holds (before, most of such steps took the exact
    /// recursion), and the smoothed states and covariances stay those of the exact
    /// per-step matrices to the timestamps' resolution.
    #[test]
    fn steps_within_the_timestamps_resolution_keep_the_steady_state() {
        let times: Vec<f64> = (0..1500)
            .map(|k| ((k as f64 * 0.01 + 9000.0) * 100.0).round() / 100.0)
            .collect();
        let worst = times
            .windows(3)
            .map(|w| ((w[2] - w[1]) - (w[1] - w[0])).abs() / 0.01)
            .fold(0.0f64, f64::max);
        assert!(worst > STEP_TOL, "the steps differ by {worst:.1e} only: not the case this checks");
        let ys = noisy(&times);
        let r = variance(1e-4, 1.0);
        let q = fit_q(&|k| times[k], &|k| ys[k], times.len(), r);
        let mut f = FixedLag::default();
        f.reset(q, r);
        let mut steady = 0usize;
        for (&t, &y) in times.iter().zip(&ys) {
            assert!(f.push(t, y));
            steady += usize::from(f.steady.is_some());
        }
        assert!(steady > times.len() * 3 / 4, "steady on {steady} of {} steps", times.len());
        let (ex, ep, used) = shortcut_error(&times, 0.0);
        assert!(used);
        assert!(ex <= 1e-8 && ep <= 1e-8, "states {ex:.2e}, covariances {ep:.2e}");
    }

    /// The steady-state shortcut (the kept gains and the smoothed covariance table)
    /// gives the full recursion's smoothed states and covariances to 1e-12, on uniform
    /// decimal times (whose steps differ in their last bits), and on times with a
    /// ±3 ms jittered stretch between uniform ones (the run is left, the exact
    /// per-step matrices taken, and a new run found).
    #[test]
    fn the_steady_state_shortcut_matches_the_full_recursion() {
        let uniform: Vec<f64> = (0..1500)
            .map(|k| ((k + 1) as f64 * 0.01 * 100.0).round() / 100.0 + 1000.0)
            .collect();
        let mut jitter = uniform.clone();
        let mut state = 7u64;
        for t in &mut jitter[500..700] {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *t += 0.003 * (((state >> 11) as f64) / (1u64 << 53) as f64 * 2.0 - 1.0);
        }
        for (name, times) in [("uniform", &uniform), ("jittered", &jitter)] {
            let (ex, ep, used) = shortcut_error(times, STEP_TOL);
            eprintln!("{name}: states {ex:.2e}, covariances {ep:.2e}");
            assert!(used, "{name}: the steady state was never reached");
            assert!(
                ex <= 1e-12 && ep <= 1e-12,
                "{name}: states {ex:.2e}, covariances {ep:.2e}"
            );
            // Against the exact per-step matrices the step tolerance adds its own.
            let (ex, ep, _) = shortcut_error(times, 0.0);
            eprintln!("{name}, exact steps: states {ex:.2e}, covariances {ep:.2e}");
            assert!(
                ex <= 1e-10 && ep <= 1e-10,
                "{name}, exact steps: states {ex:.2e}, covariances {ep:.2e}"
            );
        }
    }
}
