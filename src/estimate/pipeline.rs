//! The offline engine: rows in, one windowed Savitzky–Golay fit per row and channel
//! (window chosen by the data, or fixed; central, one-sided at segment ends), Phi_d2
//! per row, results out in input order. A gap longer than half the widest window
//! splits the log into segments that no fit bridges. The prepared rows go on, in
//! hand-overs of up to [`WORK_ITEMS`](super::evaluator::WORK_ITEMS) items, to the evaluation stage (Phi_d2, κ, the
//! status: [`Evaluator`]), here or on a thread of its own. Memory is O(window +
//! hand-overs): a window of rows, the queue of rows waiting for their window, and
//! the hand-overs in flight.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, SyncSender};

use crate::runtime::{DriveMotion, Variant};

use super::bandwidth::{noise_from_residual, place, smooth_forces, ChannelFit, Differentiator, Ladder, ValueFit, LADDER};
use super::eval::{Conditioning, Evaluation, InputCovariance, Status, Strokes};
use super::evaluator::{Evaluator, Work, WorkBatch};
use super::input::Row;
use super::kalman::{self, Choice, FixedLag, Mat, State};
use super::memo::Memo;
use super::savgol::{covariance, uniform_step};
use super::EstimateError;

/// Relative tolerance under which a window counts as uniformly sampled (and the
/// precomputed coefficients are used); above it the fit is made in the actual times.
pub const UNIFORM_TOL: f64 = 1e-6;

/// Per-sample white-noise 1σ of the raw channels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoiseSd {
    /// s_v (m) or v_vehicle (m/s), l_lift (m), l_tilt (m).
    pub channel: [f64; 3],
    /// Cylinder forces, N (from pressures: σ_p √(A_head² + A_rod²)).
    pub force: [f64; 2],
    /// Pitch, rad.
    pub phi0: f64,
    /// Whether phi0 is one constant for the whole log (flag or default), so its
    /// error is common to every row, or a logged column (independent per row).
    pub phi0_constant: bool,
}

/// How the derivative filter's bandwidth is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bandwidth {
    /// Per channel and row, a window from the ladder chosen by the data (the default).
    Auto,
    /// One window (odd, samples) and polynomial order for every channel and row.
    Fixed { window: usize, order: usize },
}

/// Rows of the log's first segment used to estimate unstated noise.
pub const NOISE_ROWS: usize = 1000;

/// How each drive channel is differentiated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    pub bandwidth: Bandwidth,
    /// The ladder a data-chosen bandwidth walks (order 5 for `estimate`, order 3 for `weigh`).
    pub ladder: Ladder,
    /// Channels whose derivatives are logged (used as given).
    pub given: [bool; 3],
    /// The travel is logged as v_vehicle (integrated for s_v).
    pub travel_velocity: bool,
    /// The noise model of the σ columns (None: no σ). Entries not stated in
    /// `stated` are replaced by the residual estimate once it is made.
    pub noise: Option<NoiseSd>,
    /// Stated 1σ of (s_v, l_lift, l_tilt, f_lift, f_tilt); None: estimated from the log.
    pub stated: [Option<f64>; 5],
    pub conditioning: Conditioning,
    /// Whether Phi_d2's σ is wanted with `noise` (false: the sink propagates the
    /// noise itself, and Phi_d2's Jacobian is not evaluated).
    pub load_sd: bool,
    /// Smooth the cylinder forces with the data-chosen window (`bandwidth::smooth`;
    /// only with [`Bandwidth::Auto`] and a filter); false: the raw forces.
    pub smooth_forces: bool,
    /// Which data-chosen differentiator ([`Bandwidth::Auto`] only): the Savitzky–Golay
    /// ladder, the RTS smoother ([`kalman`]), or by the noise (`auto`).
    pub differentiator: Choice,
    /// Whether the sink reads the fits' coefficient rows (`weigh`, whose σ sums them
    /// over a lift); false lets interior rows be fitted from window moments with
    /// their error bars ([`Differentiator::fit_central_bars`]).
    pub coefficients: bool,
}

impl FilterConfig {
    pub fn needs_filter(&self) -> bool {
        self.given.iter().any(|g| !g)
    }
    /// Whether some noise figure must come from the log's residual.
    fn needs_noise_estimate(&self) -> bool {
        let ladder = self.needs_filter() && self.bandwidth == Bandwidth::Auto;
        let filtered_unstated = (0..3).any(|c| !self.given[c] && self.stated[c].is_none());
        let force_unstated = self.stated[3].is_none() || self.stated[4].is_none();
        (ladder && filtered_unstated)
            || (self.noise.is_some() && (filtered_unstated || force_unstated))
            || (self.smooths_forces() && force_unstated)
    }
    /// Whether the RTS smoother may be used (it is, for `auto`, once the noise is known).
    fn may_use_rts(&self) -> bool {
        self.needs_filter() && self.bandwidth == Bandwidth::Auto && self.differentiator != Choice::Savgol
    }
    /// Whether the forces go through the data-chosen smoother.
    pub fn smooths_forces(&self) -> bool {
        self.smooth_forces && self.needs_filter() && self.bandwidth == Bandwidth::Auto
    }
}

/// A good row with its loads and the filters that produced its derivatives.
#[derive(Debug)]
pub struct Evaluated<'a> {
    pub row: &'a Row,
    /// Index among the good rows (the filter's sample index).
    pub index: u64,
    pub motion: DriveMotion,
    pub eval: Evaluation,
    /// Per channel (s_v, l_lift, l_tilt): the differentiator's bias bound on (q, q̇, q̈).
    pub bias: [[f64; 3]; 3],
    /// Per channel: the differentiator's signed leading-order bias estimate on (q, q̇, q̈)
    /// ([`ChannelFit::lead`]; 0 for a logged channel).
    pub lead: [[f64; 3]; 3],
    /// Per channel: first good-row index of its fit window and its length (0: no fit).
    pub windows: [(u64, usize); 3],
    /// Per channel: coefficient rows c_0, c_1, c_2 at the actual spacing (`windows[c].1`
    /// long; empty when the fit came from window moments, which happens only without σ).
    pub coeffs: [[&'a [f64]; 3]; 3],
    /// How the channels were differentiated, and the noise model.
    pub config: &'a FilterConfig,
    /// The widest window any row may use (a window starts at most this − 1 rows before its row).
    pub max_window: usize,
}

/// What the engine hands on, in input order (built on the stack, passed once).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Item<'a> {
    Good(Evaluated<'a>),
    /// A row with a usable time but an unusable cell (kept in the output as a status).
    Bad {
        line: u64,
        t: f64,
        status: Status,
    },
}

pub trait Sink {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError>;
}

enum Pending {
    Good(u64),
    Bad { line: u64, t: f64, status: Status },
}

/// What the engine saw, for the summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FilterStats {
    /// Rows fitted in actual (uneven) times.
    pub uneven_windows: u64,
    /// Segments (1 + the gaps that split the log).
    pub segments: u64,
    /// Per filtered channel: rows per ladder rung (auto bandwidth), in the order of
    /// [`FilterStats::ladder`].
    pub window_counts: [[u64; LADDER.len()]; 3],
    /// The ladder walked (auto bandwidth).
    pub ladder: Ladder,
    /// Rows whose cylinder forces (either one) were smoothed rather than used raw.
    pub smoothed_forces: u64,
    /// Rows differentiated by the RTS smoother, and its fitted spectral density q per
    /// (s_v, l_lift, l_tilt, f_lift, f_tilt) in the last segment (0: not fitted).
    pub rts_rows: u64,
    pub rts_q: [f64; 5],
    /// With `auto`: per (s_v, l_lift, l_tilt, f_lift, f_tilt), the rows where the RTS
    /// estimate had the smaller error bar and was used.
    pub rts_won: [u64; 5],
    /// The noise 1σ used per (s_v, l_lift, l_tilt, f_lift, f_tilt), and whether each was estimated.
    pub noise: Option<[f64; 5]>,
    pub estimated: [bool; 5],
}

/// The windowed engine.
pub struct Engine<'v> {
    cfg: FilterConfig,
    diff: Differentiator,
    window: VecDeque<Row>,
    base: u64,
    received: u64,
    /// First good-row index of the current segment, and its time.
    seg_base: u64,
    seg_t0: f64,
    pending: VecDeque<Pending>,
    coeffs: Vec<f64>,
    /// C Cᵀ of uniformly spaced fits, by their window's shape and step ([`CctKey`]).
    ccts: Memo<CctKey, [[f64; 3]; 3]>,
    last_v: Option<(f64, f64)>,
    s_int: f64,
    /// Noise 1σ of (s_v, l_lift, l_tilt, f_lift, f_tilt) once known.
    sigma: Option<[f64; 5]>,
    pub stats: FilterStats,
    /// The prepared rows not yet handed on, and where they go.
    work: WorkBatch,
    out: Out<'v>,
    /// Boxed: its rings and block are about 0.25 MB, allocated once.
    rts: Box<Rts>,
}

/// The RTS smoothers of (s_v, l_lift, l_tilt, f_lift, f_tilt), and how far they are.
struct Rts {
    /// Whether the rows go through them (decided once the noise is known).
    on: Option<bool>,
    lanes: [FixedLag; 5],
    /// The segment (its first good-row index) whose q has been fitted.
    fitted: Option<u64>,
    /// Next good-row index to filter.
    next: u64,
    /// The smoothed (state, covariance) of rows `block_first..` per lane, from one
    /// backward pass ([`FixedLag::sweep`]), and how many.
    block: [[(State, Mat); kalman::BLOCK]; 5],
    block_first: u64,
    block_len: usize,
}

impl Default for Rts {
    fn default() -> Self {
        Rts {
            on: None,
            lanes: Default::default(),
            fitted: None,
            next: 0,
            block: [[(State::zeros(), Mat::zeros()); kalman::BLOCK]; 5],
            block_first: 0,
            block_len: 0,
        }
    }
}

/// A uniformly spaced fit's coefficients, and so their C Cᵀ, depend only on the
/// rung (None: the fixed window), the window's length, the evaluation position and
/// the step's bits.
type CctKey = (Option<usize>, usize, usize, u64);

/// Where the engine hands its prepared rows.
enum Out<'v> {
    /// To the evaluation stage on this thread.
    Here(Evaluator<'v>),
    /// To the evaluation stage on another thread, which sends spent batches back.
    Thread {
        tx: SyncSender<WorkBatch>,
        spare: Receiver<WorkBatch>,
    },
    /// Closed: the evaluation thread has been told that the rows have ended.
    Closed,
}

impl<'v> Engine<'v> {
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, cfg: FilterConfig) -> Result<Self, EstimateError> {
        let fixed = match cfg.bandwidth {
            Bandwidth::Auto => None,
            Bandwidth::Fixed { window, order } => Some((window, order)),
        };
        let diff = Differentiator::with_ladder(fixed, cfg.ladder).ok_or_else(|| {
            let (w, o) = fixed.unwrap_or((0, 0));
            EstimateError::Args(format!("a window of {w} samples cannot carry an order-{o} fit"))
        })?;
        let n = if cfg.needs_filter() { diff.max_window() } else { 1 };
        let coeffs = vec![0.0; 9 * diff.max_window()];
        let work = WorkBatch::new(cfg, diff.max_window());
        let out = Out::Here(Evaluator::new(variant, strokes, diff.max_window()));
        let sigma = (!cfg.needs_noise_estimate()).then(|| cfg.stated.map(|s| s.unwrap_or(0.0)));
        let mut e = Engine {
            cfg,
            diff,
            // Room beyond the window so that keeping it contiguous (make_contiguous)
            // rotates only once every few thousand rows.
            window: VecDeque::with_capacity(n + 4096),
            base: 0,
            received: 0,
            seg_base: 0,
            seg_t0: 0.0,
            pending: VecDeque::with_capacity(n + 2),
            coeffs,
            ccts: Memo::default(),
            last_v: None,
            s_int: 0.0,
            sigma: None,
            stats: FilterStats {
                segments: 1,
                ladder: cfg.ladder,
                ..FilterStats::default()
            },
            work,
            out,
            rts: Box::default(),
        };
        if let Some(s) = sigma {
            e.set_sigma(s, [false; 5]);
        }
        Ok(e)
    }

    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The widest window a row can use (1 without a filter); with the RTS smoother on,
    /// twice its lag and block plus one. Only then: the ladder's bias bounds read
    /// pilots up to a window beyond the row, placed within the rows held, so a longer
    /// look-ahead changes them.
    fn span(&self) -> u64 {
        if self.rts.on == Some(true) {
            (self.diff.max_window() as u64).max(2 * (kalman::LAG + kalman::BLOCK) as u64 + 1)
        } else if self.cfg.needs_filter() {
            self.diff.max_window() as u64
        } else {
            1
        }
    }

    fn set_sigma(&mut self, s: [f64; 5], estimated: [bool; 5]) {
        self.sigma = Some(s);
        self.rts.on = None;
        self.rts_on();
        self.stats.noise = Some(s);
        self.stats.estimated = estimated;
        if let Some(n) = self.cfg.noise.as_mut() {
            n.channel = [s[0], s[1], s[2]];
            n.force = [s[3], s[4]];
        }
    }

    /// Estimates the unstated noise from the rows of the first segment held so far.
    fn estimate_noise(&mut self) {
        let rows = &self.window;
        let t: Vec<f64> = rows.iter().map(|r| r.t).collect();
        let mut s = [0.0; 5];
        let mut est = [false; 5];
        for (i, v) in s.iter_mut().enumerate() {
            match self.cfg.stated[i] {
                Some(x) => *v = x,
                None => {
                    est[i] = true;
                    let y: Vec<f64> = rows.iter().map(|r| if i < 3 { r.y[i] } else { r.f[i - 3] }).collect();
                    *v = noise_from_residual(&t, &y);
                }
            }
        }
        self.set_sigma(s, est);
    }

    /// Whether `t` opens a new segment: a step longer than half the widest window at
    /// the segment's mean step so far.
    fn is_gap(&self, t: f64) -> bool {
        let n = self.received - self.seg_base;
        if n < 2 || !self.cfg.needs_filter() {
            return false;
        }
        let Some(last) = self.window.back() else {
            return false;
        };
        let mean = (last.t - self.seg_t0) / (n - 1) as f64;
        let half = (self.diff.max_window() / 2).max(1) as f64;
        t - last.t > half * mean
    }

    pub fn push_good(&mut self, mut row: Row, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        if self.is_gap(row.t) {
            // Close the segment: its last rows get one-sided fits; nothing bridges the gap.
            self.drain(true, sink)?;
            self.seg_base = self.received;
            self.stats.segments += 1;
            self.last_v = None;
        }
        if self.received == self.seg_base {
            self.seg_t0 = row.t;
        }
        if self.cfg.travel_velocity {
            if let Some((t0, v0)) = self.last_v {
                self.s_int += 0.5 * (v0 + row.y[0]) * (row.t - t0);
            }
            self.last_v = Some((row.t, row.y[0]));
            row.s = self.s_int;
        }
        self.window.push_back(row);
        self.pending.push_back(Pending::Good(self.received));
        self.received += 1;
        self.drain(false, sink)
    }

    pub fn push_bad(&mut self, line: u64, t: f64, status: Status, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        self.pending.push_back(Pending::Bad { line, t, status });
        self.drain(false, sink)
    }

    /// End of input: the last half-window gets one-sided fits, and every row is handed on.
    pub fn finish(&mut self, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        self.drain(true, sink)?;
        self.hand_on(sink)
    }

    /// Row k can be evaluated once every window it may use is final: the segment
    /// has closed, or it holds half the widest window past k and a whole window.
    fn ready(&self, k: u64, seg_closed: bool) -> bool {
        let n = self.span();
        seg_closed || self.received > (k + n / 2).max(self.seg_base + n - 1)
    }

    fn drain(&mut self, seg_closed: bool, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        while let Some(front) = self.pending.front() {
            match *front {
                Pending::Bad { line, t, status } => {
                    self.pending.pop_front();
                    self.work.items.push(Work::Bad { line, t, status });
                    self.hand_on_if_full(sink)?;
                }
                Pending::Good(k) => {
                    if !self.ready(k, seg_closed) {
                        break;
                    }
                    if self.sigma.is_none() {
                        if !seg_closed && ((self.received - self.seg_base) as usize) < NOISE_ROWS {
                            break;
                        }
                        self.estimate_noise();
                    }
                    // The RTS smoothers fit q on the segment's first rows before its first row.
                    let held = (self.received - self.seg_base) as usize;
                    if !seg_closed && held < kalman::FIT_ROWS && self.rts_on() && self.rts.fitted != Some(self.seg_base) {
                        break;
                    }
                    self.pending.pop_front();
                    self.evaluate(k, sink)?;
                    self.trim(k + 1);
                }
            }
        }
        Ok(())
    }

    fn trim(&mut self, next: u64) {
        let n = self.span();
        let keep_from = next
            .saturating_sub(n / 2)
            .min(self.received.saturating_sub(n))
            .max(self.seg_base);
        // Until the noise is known, the first segment's rows are kept for its estimate.
        if self.sigma.is_none() {
            return;
        }
        // Until the RTS smoothers' q is fitted, the segment's rows are kept for the fit.
        if self.rts.on == Some(true) && self.rts.fitted != Some(self.seg_base) {
            return;
        }
        while self.base < keep_from && !self.window.is_empty() {
            self.window.pop_front();
            self.base += 1;
        }
    }

    /// Row k's motion from its fits (coefficients in `self.coeffs`), before Phi_d2.
    fn prepare(&mut self, k: u64) -> Prepared {
        if self.rts_on() {
            if let Some(p) = self.prepare_rts(k) {
                self.stats.rts_rows += 1;
                if self.cfg.differentiator != Choice::Auto {
                    return p;
                }
                let smoothed = self.stats.smoothed_forces;
                let s = self.prepare_savgol(k, true);
                let (merged, ladder_forces) = self.merge(p, s);
                // The ladder's smoothed forces count only where they were used.
                if !ladder_forces {
                    self.stats.smoothed_forces = smoothed;
                }
                return merged;
            }
        }
        self.prepare_savgol(k, false)
    }

    /// `auto` on a noisy log: per channel, the RTS estimate `r` or the ladder's `s`,
    /// whichever has the smaller error bar (noise and bias bound) on the acceleration
    /// (on the value, for a force). Both bars are computed with or without σ asked
    /// for, so the values do not depend on `--sd`.
    ///
    /// The chosen estimate's bias bound then grows by the part of the two estimates'
    /// disagreement that their bars do not explain ([`unexplained`]), per channel on
    /// the value, rate and acceleration, and per force on the value: where the two
    /// differ by more than that, one of the bars is wrong and nothing in the row says
    /// which, so the row's σ must cover either being the right one. (Measured: on the
    /// 2 Hz ripple at 50 Hz the ladder's wide window smooths the ripple away, its lift
    /// rate 0.12 m/s off with a bar of 1.5e-3, and the row was `ok` off by 5.3 % of peak.)
    /// Only the σ changes, never the value.
    /// Also says whether a force of the ladder's was used.
    fn merge(&mut self, mut r: Prepared, s: Prepared) -> (Prepared, bool) {
        let mut ladder_forces = false;
        if !s.fit_ok {
            return (r, false);
        }
        for c in 0..3 {
            if self.cfg.given[c] {
                continue;
            }
            let vel = c == 0 && self.cfg.travel_velocity;
            let values = |p: &Prepared| [p.motion.q[c], p.motion.qd[c], p.motion.qdd[c]];
            let (vr, vs) = (values(&r), values(&s));
            // A travel velocity keeps the smoother's value whichever wins (below), so
            // only its rate and acceleration are compared.
            let excess: [f64; 3] = std::array::from_fn(|j| {
                if vel && j == 0 {
                    return 0.0;
                }
                unexplained(
                    vr[j] - vs[j],
                    (r.cov.channel[c][j][j], r.cov.bias[c][j]),
                    (s.cov.channel[c][j][j], s.cov.bias[c][j]),
                )
            });
            let bar_s = s.cov.channel[c][2][2] + s.cov.bias[c][2].powi(2);
            if r.cov.channel[c][2][2] <= bar_s {
                self.stats.rts_won[c] += 1;
                for (b, e) in r.cov.bias[c].iter_mut().zip(excess) {
                    *b += e;
                }
                continue;
            }
            if !vel {
                r.motion.q[c] = s.motion.q[c];
            }
            r.motion.qd[c] = s.motion.qd[c];
            r.motion.qdd[c] = s.motion.qdd[c];
            r.cov.channel[c] = s.cov.channel[c];
            r.cov.bias[c] = std::array::from_fn(|j| s.cov.bias[c][j] + excess[j]);
            r.lead[c] = s.lead[c];
            r.windows[c] = s.windows[c];
            r.lens[c] = s.lens[c];
        }
        if self.cfg.smooths_forces() {
            for i in 0..2 {
                let excess = unexplained(
                    r.row.f[i] - s.row.f[i],
                    (r.cov.force[i], r.cov.force_bias[i]),
                    (s.cov.force[i], s.cov.force_bias[i]),
                );
                if r.cov.force[i] <= s.cov.force[i] + s.cov.force_bias[i].powi(2) {
                    self.stats.rts_won[3 + i] += 1;
                } else {
                    ladder_forces = true;
                    r.row.f[i] = s.row.f[i];
                    r.cov.force[i] = s.cov.force[i];
                    r.cov.force_bias[i] = s.cov.force_bias[i];
                }
                r.cov.force_bias[i] += excess;
            }
        }
        (r, ladder_forces)
    }

    /// Whether rows go through the RTS smoothers: `rts`, or `auto` with a length
    /// channel's noise at or above [`kalman::AUTO_RTS_SIGMA`], or a smoothed force's
    /// at or above [`kalman::AUTO_RTS_FORCE_SIGMA`] (decided once the noise is known).
    fn rts_on(&mut self) -> bool {
        if let Some(on) = self.rts.on {
            return on;
        }
        if self.sigma.is_none() {
            return false;
        }
        let on = self.cfg.may_use_rts()
            && match self.cfg.differentiator {
                Choice::Rts => true,
                Choice::Savgol => false,
                Choice::Auto => {
                    let s = self.sigma.unwrap_or_default();
                    (1..3).any(|c| !self.cfg.given[c] && s[c] >= kalman::AUTO_RTS_SIGMA)
                        || (self.cfg.smooths_forces() && s[3].max(s[4]) >= kalman::AUTO_RTS_FORCE_SIGMA)
                }
            };
        self.rts.on = Some(on);
        on
    }

    /// The segment's rows held (from the first still needed), and row k's position.
    fn segment_rows(&mut self, k: u64) -> (usize, usize, usize) {
        let first = self.base.max(self.seg_base);
        let seg = (self.received - first) as usize;
        self.window.make_contiguous();
        ((first - self.base) as usize, seg, (k - first) as usize)
    }

    /// Row k through the RTS smoothers (None: the segment is too short for them, and
    /// the ladder takes the row). The first row of a segment fits each channel's q on
    /// the segment's first [`kalman::FIT_ROWS`] rows and restarts the smoothers; each
    /// row then filters up to [`kalman::LAG`] rows ahead and smooths back to itself.
    fn prepare_rts(&mut self, k: u64) -> Option<Prepared> {
        let cfg = self.cfg;
        let sigma = self.sigma.unwrap_or_default();
        let (off, seg, kr) = self.segment_rows(k);
        let first = k - kr as u64;
        let rows = &self.window.as_slices().0[off..off + seg];
        let value = |r: &Row, c: usize| if c < 3 { r.y[c] } else { r.f[c - 3] };
        let lanes = if cfg.smooths_forces() { 5 } else { 3 };
        if self.rts.fitted != Some(self.seg_base) {
            if self.seg_base < first || seg < 6 {
                return None;
            }
            let n = seg.min(kalman::FIT_ROWS);
            for c in 0..lanes {
                if c < 3 && cfg.given[c] {
                    continue;
                }
                let scale = rows[0..n].iter().map(|r| value(r, c).abs()).fold(0.0, f64::max);
                let r = kalman::variance(sigma[c], scale);
                let q = kalman::fit_q(&|j| rows[j].t, &|j| value(&rows[j], c), n, r);
                self.stats.rts_q[c] = q;
                self.rts.lanes[c].reset(q, r);
            }
            self.rts.fitted = Some(self.seg_base);
            self.rts.next = self.seg_base;
            self.rts.block_len = 0;
        }
        let want_sd = cfg.noise.is_some();
        let rts = &mut *self.rts;
        if !(rts.block_first..rts.block_first + rts.block_len as u64).contains(&k) {
            // Filter on to LAG rows past the block's last row, then one backward pass.
            let upto = self.received.min(k + (kalman::LAG + kalman::BLOCK) as u64);
            while rts.next < upto {
                let row = &rows[(rts.next - first) as usize];
                for c in 0..lanes {
                    if c >= 3 || !cfg.given[c] {
                        rts.lanes[c].push(row.t, value(row, c));
                    }
                }
                rts.next += 1;
            }
            let back = (rts.next - 1 - k) as usize;
            rts.block_first = k;
            rts.block_len = (back + 1).min(kalman::BLOCK);
            for c in 0..lanes {
                if c >= 3 || !cfg.given[c] {
                    // Forces always carry their variance: it sets the smoothed value's σ.
                    // Under `auto` every channel does: `merge` chooses on it (and on the
                    // disagreement beyond it), so without it the smoother would win every
                    // channel when no σ is asked for and the values would depend on `--sd`.
                    let cov = want_sd || c >= 3 || cfg.differentiator == Choice::Auto;
                    if !rts.lanes[c].sweep(back, cov, &mut rts.block[c]) {
                        rts.block_len = 0;
                        return None;
                    }
                }
            }
        }
        let j = (k - rts.block_first) as usize;
        let mut acc = Fits {
            fit_ok: true,
            ..Fits::default()
        };
        for c in 0..3 {
            if cfg.given[c] {
                acc.given(rows[kr], c, sigma[c] * sigma[c]);
                continue;
            }
            let (x, p) = rts.block[c][j];
            let vel = c == 0 && cfg.travel_velocity;
            acc.place(c, vel, rows[kr].s, [x[0], x[1], x[2]]);
            let cov: [[f64; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| p[(a, b)]));
            acc.noise(c, vel, 1.0, &cov, &ChannelFit::default());
        }
        let mut forces = None;
        if lanes == 5 {
            let mut v = [ValueFit::default(); 2];
            for (i, f) in v.iter_mut().enumerate() {
                let (x, p) = rts.block[3 + i][j];
                let gain = if sigma[3 + i] > 0.0 { p[(0, 0)].max(0.0).sqrt() / sigma[3 + i] } else { 0.0 };
                *f = ValueFit { value: x[0], gain, bias: 0.0, rung: None };
            }
            forces = Some(v);
        }
        let mut p = acc.into_prepared(rows[kr], forces, k, first, &sigma, &cfg);
        p.windows = [(k, 0); 3];
        Some(p)
    }

    /// Row k through the Savitzky–Golay ladder (or the fixed window); with `bars`, its
    /// noise and bias bounds even when no σ is asked for (for [`Self::merge`]).
    fn prepare_savgol(&mut self, k: u64, bars: bool) -> Prepared {
        let mut cfg = self.cfg;
        let sigma = self.sigma.unwrap_or_default();
        if bars && cfg.noise.is_none() {
            cfg.noise = Some(NoiseSd {
                channel: [sigma[0], sigma[1], sigma[2]],
                force: [sigma[3], sigma[4]],
                ..NoiseSd::default()
            });
        }
        // Rows before `first` are either in an earlier segment or trimmed (no window
        // of a row still to come reaches them), so positions are counted from it.
        let first = self.base.max(self.seg_base);
        let seg = (self.received - first) as usize;
        let kr = (k - first) as usize;
        self.window.make_contiguous();
        let off = (first - self.base) as usize;
        let rows = &self.window.as_slices().0[off..off + seg];
        let nmax = self.diff.max_window();
        // Uniform sampling over the widest window: every narrower one lies inside it.
        let dt = if cfg.needs_filter() {
            let (s, _) = place(kr, nmax.min(seg), seg);
            uniform_step(rows[s..s + nmax.min(seg)].iter().map(|r| r.t), UNIFORM_TOL)
        } else {
            None
        };
        let mut acc = Fits {
            fit_ok: true,
            ..Fits::default()
        };
        let at = Position {
            rows,
            first,
            kr,
            seg,
            dt,
        };
        for c in 0..3 {
            let var = sigma[c] * sigma[c];
            let fitted = if cfg.given[c] {
                acc.given(rows[kr], c, var);
                true
            } else {
                let out = &mut self.coeffs[3 * nmax * c..][..3 * nmax];
                acc.filtered(&mut self.diff, &mut self.ccts, &cfg, &at, c, sigma[c], out)
            };
            if let Some(m) = acc.fits[c].rung.filter(|_| fitted && !cfg.given[c]) {
                self.stats.window_counts[c][m] += 1;
            }
            if !fitted {
                acc.fit_ok = false;
                break;
            }
        }
        if acc.fits.iter().any(|f| f.uneven) {
            self.stats.uneven_windows += 1;
        }
        // Forces: raw, or smoothed by the data-chosen window with its noise gain and bias bound.
        let want_sd = cfg.noise.is_some();
        let forces = (cfg.smooths_forces() && acc.fit_ok)
            .then(|| {
                // Lanes 3 and 4 (after the positions'), row 0 at good row `first`.
                let origin = Some([(3, first), (4, first)]);
                smooth_forces(
                    &mut self.diff,
                    |j| rows[j].t,
                    |j, i| rows[j].f[i],
                    kr,
                    seg,
                    dt,
                    [sigma[3], sigma[4]],
                    want_sd,
                    origin,
                )
            })
            .flatten();
        if forces.is_some_and(|v| v.iter().any(|v| v.rung.is_some())) {
            self.stats.smoothed_forces += 1;
        }
        acc.into_prepared(rows[kr], forces, k, first, &sigma, &cfg)
    }

    /// Row k through its fits and on to the evaluation stage.
    fn evaluate(&mut self, k: u64, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let p = self.prepare(k);
        self.work.push_good(p, &self.coeffs);
        self.hand_on_if_full(sink)
    }

    fn hand_on_if_full(&mut self, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        if self.work.is_full() {
            self.hand_on(sink)?;
        }
        Ok(())
    }

    /// The prepared rows so far to the evaluation stage (with the configuration as
    /// it stands: the noise, once estimated, is in it).
    fn hand_on(&mut self, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        if self.work.items.is_empty() {
            return Ok(());
        }
        self.work.cfg = self.cfg;
        match &mut self.out {
            Out::Here(ev) => {
                ev.run(&self.work, sink)?;
                self.work.clear();
                Ok(())
            }
            Out::Thread { tx, spare } => {
                let fresh = spare
                    .try_recv()
                    .unwrap_or_else(|_| WorkBatch::new(self.cfg, self.diff.max_window()));
                let full = std::mem::replace(&mut self.work, fresh);
                // A closed channel means the evaluation stopped; its error is reported instead.
                tx.send(full)
                    .map_err(|_| EstimateError::Args("the evaluation stage stopped".into()))
            }
            Out::Closed => Err(EstimateError::Args("rows after the end of the evaluation".into())),
        }
    }

    /// Moves the evaluation stage out, for a thread of its own: from now on the
    /// engine sends its prepared rows on `tx` (and takes spent batches back from
    /// `spare`), and the sinks passed to it are not used. None if already moved.
    pub(super) fn hand_off(&mut self, tx: SyncSender<WorkBatch>, spare: Receiver<WorkBatch>) -> Option<Evaluator<'v>> {
        match std::mem::replace(&mut self.out, Out::Thread { tx, spare }) {
            Out::Here(ev) => Some(ev),
            other => {
                self.out = other;
                None
            }
        }
    }

    /// Closes the channel to the evaluation thread (after `finish`, or on an error),
    /// so that it ends.
    pub(super) fn close(&mut self) {
        if let Out::Thread { .. } = self.out {
            self.out = Out::Closed;
        }
    }
}

/// Where row k's fits look: the segment's rows held, k's position, the uniform step.
struct Position<'r> {
    rows: &'r [Row],
    /// The good-row index of `rows[0]` (the differentiator keeps window sums by it).
    first: u64,
    kr: usize,
    seg: usize,
    dt: Option<f64>,
}

/// One row's fits per channel, as they are made.
#[derive(Default)]
struct Fits {
    fits: [ChannelFit; 3],
    /// Channels fitted from moments carry no coefficients (only without σ).
    moments_only: [bool; 3],
    fit_ok: bool,
    motion: DriveMotion,
    cov: InputCovariance,
    lead: [[f64; 3]; 3],
}

impl Fits {
    /// A logged channel: used as given, with the noise on its position only.
    fn given(&mut self, row: Row, c: usize, var: f64) {
        self.motion.q[c] = if c == 0 { row.s } else { row.y[c] };
        self.motion.qd[c] = row.given[c][0];
        self.motion.qdd[c] = row.given[c][1];
        self.cov.channel[c][0][0] = var;
    }

    /// Channel `c` through the differentiator: from window moments at interior rows
    /// without σ, else from coefficients (left in `out`). False when no fit is possible.
    #[allow(clippy::too_many_arguments)]
    fn filtered(
        &mut self,
        diff: &mut Differentiator,
        ccts: &mut Memo<CctKey, [[f64; 3]; 3]>,
        cfg: &FilterConfig,
        at: &Position<'_>,
        c: usize,
        sigma: f64,
        out: &mut [f64],
    ) -> bool {
        let (rows, kr, seg) = (at.rows, at.kr, at.seg);
        let want_sd = cfg.noise.is_some();
        let vel = c == 0 && cfg.travel_velocity;
        if let (Some(dt), Bandwidth::Auto) = (at.dt, cfg.bandwidth) {
            let y = |j: usize| rows[j].y[c];
            if !want_sd {
                if let Some((fit, v)) = diff.fit_central(y, kr, seg, dt, sigma) {
                    self.fits[c] = fit;
                    self.moments_only[c] = true;
                    self.place(c, vel, rows[kr].s, v);
                    return true;
                }
            } else if !cfg.coefficients {
                if let Some((fit, v, cct)) = diff.fit_central_bars((c, at.first), y, kr, seg, dt, sigma) {
                    self.fits[c] = fit;
                    self.moments_only[c] = true;
                    self.place(c, vel, rows[kr].s, v);
                    self.noise(c, vel, sigma * sigma, &cct, &fit);
                    return true;
                }
            }
        }
        let origin = Some((c, at.first));
        let Some(fit) = diff.fit(origin, |j| rows[j].t, |j| rows[j].y[c], kr, seg, at.dt, sigma, want_sd, out) else {
            return false;
        };
        self.fits[c] = fit;
        let nmax = out.len() / 3;
        let (c0, rest) = out.split_at(nmax);
        let (c1, c2) = rest.split_at(nmax);
        let (c0, c1, c2) = (&c0[..fit.len], &c1[..fit.len], &c2[..fit.len]);
        let w = &rows[fit.start..fit.start + fit.len];
        let dot = |cf: &[f64]| cf.iter().zip(w).map(|(a, r)| a * r.y[c]).sum::<f64>();
        // A filtered speed needs no c_2: q̇ = c_0·v, q̈ = c_1·v.
        let v = if vel { [dot(c0), dot(c1), 0.0] } else { [dot(c0), dot(c1), dot(c2)] };
        self.place(c, vel, rows[kr].s, v);
        let cct = match (want_sd, at.dt) {
            (false, _) => [[0.0; 3]; 3],
            // Uniform spacing: the table's rows scaled by the step (see `CctKey`).
            (true, Some(dt)) if !fit.uneven => {
                let key = (fit.rung, fit.len, kr - fit.start, dt.to_bits());
                ccts.get_or(key, || Some(covariance(c0, c1, c2))).unwrap_or_default()
            }
            (true, _) => covariance(c0, c1, c2),
        };
        self.noise(c, vel, sigma * sigma, &cct, &fit);
        true
    }

    /// Channel c's (q, q̇, q̈) from the fit's values: for a filtered speed (`vel`) the
    /// values are (v, v̇) and q is the integrated travel `s`.
    fn place(&mut self, c: usize, vel: bool, s: f64, v: [f64; 3]) {
        let m = &mut self.motion;
        if vel {
            (m.q[0], m.qd[0], m.qdd[0]) = (s, v[0], v[1]);
        } else {
            (m.q[c], m.qd[c], m.qdd[c]) = (v[0], v[1], v[2]);
        }
    }

    /// Channel c's covariance block var·C Cᵀ, bias bound and signed bias (shifted one
    /// derivative up for a filtered speed).
    fn noise(&mut self, c: usize, vel: bool, var: f64, cct: &[[f64; 3]; 3], fit: &ChannelFit) {
        if vel {
            for a in 0..2 {
                for b in 0..2 {
                    self.cov.channel[0][a + 1][b + 1] = var * cct[a][b];
                }
            }
            self.cov.bias[0] = [0.0, fit.bias[0], fit.bias[1]];
            self.lead[0] = [0.0, fit.lead[0], fit.lead[1]];
        } else {
            for a in 0..3 {
                for b in 0..3 {
                    self.cov.channel[c][a][b] = var * cct[a][b];
                }
            }
            self.cov.bias[c] = fit.bias;
            self.lead[c] = fit.lead;
        }
    }

    /// The row's [`Prepared`] record: the forces (raw, or `smoothed` with their noise
    /// gain and bias bound: this is the one place their covariance is set), the
    /// pitch's noise, the windows used.
    fn into_prepared(
        mut self,
        raw: Row,
        smoothed: Option<[ValueFit; 2]>,
        k: u64,
        first: u64,
        sigma: &[f64; 5],
        cfg: &FilterConfig,
    ) -> Prepared {
        let row = Row { f: smoothed.map_or(raw.f, |v| v.map(|v| v.value)), ..raw };
        self.cov.force = std::array::from_fn(|i| (sigma[3 + i] * smoothed.map_or(1.0, |v| v[i].gain)).powi(2));
        self.cov.force_bias = smoothed.map_or([0.0; 2], |v| v.map(|v| v.bias));
        let noise = cfg.noise.unwrap_or_default();
        self.cov.phi0 = noise.phi0 * noise.phi0;
        let ok = self.fit_ok;
        let fits = &self.fits;
        let windows = std::array::from_fn(|c| (first + fits[c].start as u64, if ok { fits[c].len } else { 0 }));
        let lens = std::array::from_fn(|c| if ok && !self.moments_only[c] { fits[c].len } else { 0 });
        Prepared {
            row,
            index: k,
            motion: self.motion,
            cov: self.cov,
            lead: self.lead,
            windows,
            lens,
            fit_ok: ok,
        }
    }
}

/// How many 1σ of the two estimates' combined noise a disagreement may reach by
/// chance before it counts as unexplained (the same 2σ the σ column is judged by).
pub const DISAGREEMENT_SIGMAS: f64 = 2.0;

/// The part of the disagreement `d` between two estimates of one quantity that their
/// error bars (noise variance, bias bound) do not explain: |d| beyond the sum of
/// both bias bounds and [`DISAGREEMENT_SIGMAS`] times the root of the summed
/// variances (0 within that). When it is positive at least one of the two bars is
/// too small by about that much, so the estimate taken adds it to its bias bound.
pub(super) fn unexplained(d: f64, (var_a, bias_a): (f64, f64), (var_b, bias_b): (f64, f64)) -> f64 {
    let explained = bias_a.abs() + bias_b.abs() + DISAGREEMENT_SIGMAS * (var_a.max(0.0) + var_b.max(0.0)).sqrt();
    (d.abs() - explained).max(0.0)
}

/// A row's motion and filters, before Phi_d2.
#[derive(Debug)]
pub(super) struct Prepared {
    pub row: Row,
    pub index: u64,
    pub motion: DriveMotion,
    pub cov: InputCovariance,
    pub lead: [[f64; 3]; 3],
    pub windows: [(u64, usize); 3],
    /// Per channel: how many coefficients its fit left (0: none, or from moments).
    pub lens: [usize; 3],
    pub fit_ok: bool,
}

#[cfg(test)]
mod tests {
    use super::{unexplained, DISAGREEMENT_SIGMAS};

    /// Within both bars nothing is unexplained; beyond them, the excess over the bias
    /// bounds plus 2σ of the summed noise, whichever sign the disagreement has.
    #[test]
    fn unexplained_is_the_disagreement_beyond_both_bars() {
        assert_eq!(DISAGREEMENT_SIGMAS, 2.0);
        // 2·sqrt(9 + 16) = 10, plus bias bounds 1 and 2: 13 explained.
        assert_eq!(unexplained(13.0, (9.0, 1.0), (16.0, 2.0)), 0.0);
        assert_eq!(unexplained(-5.0, (9.0, 1.0), (16.0, 2.0)), 0.0);
        assert_eq!(unexplained(20.0, (9.0, 1.0), (16.0, 2.0)), 7.0);
        assert_eq!(unexplained(-20.0, (9.0, -1.0), (16.0, 2.0)), 7.0);
        // No bars at all (σ not computed): the whole disagreement.
        assert_eq!(unexplained(0.5, (0.0, 0.0), (0.0, 0.0)), 0.5);
    }
}
