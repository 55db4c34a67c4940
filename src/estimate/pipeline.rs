//! The offline engine: rows in, one windowed Savitzky–Golay fit per row and channel
//! (window chosen by the data, or fixed; central, one-sided at segment ends), Phi_d2
//! per row, results out in input order. A gap longer than half the widest window
//! splits the log into segments that no fit bridges. Memory is O(window): a window
//! of rows and the queue of rows waiting for their window.

use std::collections::VecDeque;

use crate::runtime::{DriveMotion, Variant};

use super::bandwidth::{noise_from_residual, place, smooth_forces, ChannelFit, Differentiator, LADDER};
use super::eval::{evaluate, Conditioning, Evaluation, InputCovariance, LoadScale, Status, Strokes};
use super::input::Row;
use super::lanes::{Instant, Lanes};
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
    /// Per filtered channel: rows per ladder rung (auto bandwidth), in [`LADDER`] order.
    pub window_counts: [[u64; LADDER.len()]; 3],
    /// The noise 1σ used per (s_v, l_lift, l_tilt, f_lift, f_tilt), and whether each was estimated.
    pub noise: Option<[f64; 5]>,
    pub estimated: [bool; 5],
}

/// The windowed engine.
pub struct Engine<'v> {
    variant: &'v dyn Variant,
    strokes: Strokes,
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
    last_v: Option<(f64, f64)>,
    s_int: f64,
    /// Noise 1σ of (s_v, l_lift, l_tilt, f_lift, f_tilt) once known.
    sigma: Option<[f64; 5]>,
    /// The run's load scale for the σ share limit.
    scale: LoadScale,
    pub stats: FilterStats,
    /// Rows waiting for the batch Phi_d2 (the path without σ).
    deferred: Deferred,
}

impl<'v> Engine<'v> {
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, cfg: FilterConfig) -> Result<Self, EstimateError> {
        let fixed = match cfg.bandwidth {
            Bandwidth::Auto => None,
            Bandwidth::Fixed { window, order } => Some((window, order)),
        };
        let diff = Differentiator::new(fixed).ok_or_else(|| {
            let (w, o) = fixed.unwrap_or((0, 0));
            EstimateError::Args(format!("a window of {w} samples cannot carry an order-{o} fit"))
        })?;
        let n = if cfg.needs_filter() { diff.max_window() } else { 1 };
        let coeffs = vec![0.0; 9 * diff.max_window()];
        let deferred = Deferred::new(diff.max_window());
        let sigma = (!cfg.needs_noise_estimate()).then(|| cfg.stated.map(|s| s.unwrap_or(0.0)));
        let mut e = Engine {
            variant,
            strokes,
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
            last_v: None,
            s_int: 0.0,
            sigma: None,
            scale: LoadScale::default(),
            stats: FilterStats {
                segments: 1,
                ..FilterStats::default()
            },
            deferred,
        };
        if let Some(s) = sigma {
            e.set_sigma(s, [false; 5]);
        }
        Ok(e)
    }

    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The widest window a row can use (1 without a filter).
    fn span(&self) -> u64 {
        if self.cfg.needs_filter() {
            self.diff.max_window() as u64
        } else {
            1
        }
    }

    fn set_sigma(&mut self, s: [f64; 5], estimated: [bool; 5]) {
        self.sigma = Some(s);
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

    /// End of input: the last half-window gets one-sided fits.
    pub fn finish(&mut self, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        self.drain(true, sink)?;
        self.flush(sink)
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
                    // Rows held back for the batch go first: items stay in input order.
                    self.flush(sink)?;
                    self.pending.pop_front();
                    sink.item(Item::Bad { line, t, status })?;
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
        while self.base < keep_from && !self.window.is_empty() {
            self.window.pop_front();
            self.base += 1;
        }
    }

    /// Row k's motion from its fits (coefficients in `self.coeffs`), before Phi_d2.
    fn prepare(&mut self, k: u64) -> Prepared {
        let cfg = self.cfg;
        let sigma = self.sigma.unwrap_or_default();
        // Rows before `first` are either in an earlier segment or trimmed (no window
        // of a row still to come reaches them), so positions are counted from it.
        let first = self.base.max(self.seg_base);
        let seg = (self.received - first) as usize;
        let kr = (k - first) as usize;
        self.window.make_contiguous();
        let off = (first - self.base) as usize;
        let rows = &self.window.as_slices().0[off..off + seg];
        let row = rows[kr];
        let nmax = self.diff.max_window();
        let want_sd = cfg.noise.is_some();
        // Uniform sampling over the widest window: every narrower one lies inside it.
        let dt = if cfg.needs_filter() {
            let (s, _) = place(kr, nmax.min(seg), seg);
            uniform_step(rows[s..s + nmax.min(seg)].iter().map(|r| r.t), UNIFORM_TOL)
        } else {
            None
        };
        let mut fits = [ChannelFit::default(); 3];
        // Channels fitted from moments carry no coefficients (only without σ).
        let mut moments_only = [false; 3];
        let mut fit_ok = true;
        let mut motion = DriveMotion::default();
        let mut cov = InputCovariance::default();
        let mut lead = [[0.0; 3]; 3];
        for c in 0..3 {
            let var = sigma[c] * sigma[c];
            if cfg.given[c] {
                motion.q[c] = if c == 0 { row.s } else { row.y[c] };
                motion.qd[c] = row.given[c][0];
                motion.qdd[c] = row.given[c][1];
                cov.channel[c][0][0] = var;
                continue;
            }
            if let (Some(dt), false, Bandwidth::Auto) = (dt, want_sd, cfg.bandwidth) {
                // Interior rows without σ: the choice and the fit from window moments.
                if let Some((fit, v)) = self.diff.fit_central(|j| rows[j].y[c], kr, seg, dt, sigma[c]) {
                    fits[c] = fit;
                    moments_only[c] = true;
                    if let Some(m) = fit.rung {
                        self.stats.window_counts[c][m] += 1;
                    }
                    if c == 0 && cfg.travel_velocity {
                        motion.q[0] = row.s;
                        motion.qd[0] = v[0];
                        motion.qdd[0] = v[1];
                    } else {
                        motion.q[c] = v[0];
                        motion.qd[c] = v[1];
                        motion.qdd[c] = v[2];
                    }
                    continue;
                }
            }
            let out = &mut self.coeffs[3 * nmax * c..][..3 * nmax];
            let Some(fit) = self
                .diff
                .fit(|j| rows[j].t, |j| rows[j].y[c], kr, seg, dt, sigma[c], want_sd, out)
            else {
                fit_ok = false;
                break;
            };
            fits[c] = fit;
            if let Some(m) = fit.rung {
                self.stats.window_counts[c][m] += 1;
            }
            let (c0, rest) = out.split_at(nmax);
            let (c1, c2) = rest.split_at(nmax);
            let (c0, c1, c2) = (&c0[..fit.len], &c1[..fit.len], &c2[..fit.len]);
            let w = &rows[fit.start..fit.start + fit.len];
            let dot = |cf: &[f64]| cf.iter().zip(w).map(|(a, r)| a * r.y[c]).sum::<f64>();
            let cct = if want_sd { covariance(c0, c1, c2) } else { [[0.0; 3]; 3] };
            if c == 0 && cfg.travel_velocity {
                // The filtered samples are speeds: q̇ = c_0·v, q̈ = c_1·v.
                motion.q[0] = row.s;
                motion.qd[0] = dot(c0);
                motion.qdd[0] = dot(c1);
                for a in 0..2 {
                    for b in 0..2 {
                        cov.channel[0][a + 1][b + 1] = var * cct[a][b];
                    }
                }
                cov.bias[0] = [0.0, fit.bias[0], fit.bias[1]];
                lead[0] = [0.0, fit.lead[0], fit.lead[1]];
            } else {
                motion.q[c] = dot(c0);
                motion.qd[c] = dot(c1);
                motion.qdd[c] = dot(c2);
                for a in 0..3 {
                    for b in 0..3 {
                        cov.channel[c][a][b] = var * cct[a][b];
                    }
                }
                cov.bias[c] = fit.bias;
                lead[c] = fit.lead;
            }
        }
        if fits.iter().any(|f| f.uneven) {
            self.stats.uneven_windows += 1;
        }
        // Forces: raw, or smoothed by the data-chosen window with its noise gain and bias bound.
        let forces = (cfg.smooths_forces() && fit_ok)
            .then(|| smooth_forces(&mut self.diff, |j| rows[j].t, |j| rows[j].f, kr, seg, dt, [sigma[3], sigma[4]], want_sd))
            .flatten();
        let row = Row { f: forces.map_or(row.f, |v| v.map(|v| v.value)), ..row };
        cov.force = std::array::from_fn(|i| (sigma[3 + i] * forces.map_or(1.0, |v| v[i].gain)).powi(2));
        cov.force_bias = forces.map_or([0.0; 2], |v| v.map(|v| v.bias));
        let noise = cfg.noise.unwrap_or_default();
        cov.phi0 = noise.phi0 * noise.phi0;
        let windows: [(u64, usize); 3] =
            std::array::from_fn(|c| (first + fits[c].start as u64, if fit_ok { fits[c].len } else { 0 }));
        let lens = std::array::from_fn(|c| if fit_ok && !moments_only[c] { fits[c].len } else { 0 });
        Prepared {
            row,
            index: k,
            motion,
            cov,
            lead,
            windows,
            lens,
            fit_ok,
        }
    }

    /// Row k through Phi_d2 and into `sink`: at once with σ (the load scale grows row
    /// by row), else held back for the next batch of [`DEFER`] rows.
    fn evaluate(&mut self, k: u64, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let p = self.prepare(k);
        let cfg = self.cfg;
        if !(cfg.noise.is_some() && cfg.load_sd) {
            self.deferred.push(p, &self.coeffs, self.diff.max_window());
            if self.deferred.rows.len() == DEFER {
                self.flush(sink)?;
            }
            return Ok(());
        }
        let conditioning = Conditioning {
            scale: self.scale.peak,
            ..cfg.conditioning
        };
        let eval = if p.fit_ok {
            evaluate(
                self.variant,
                &self.strokes,
                &p.motion,
                p.row.f,
                p.row.phi_r,
                p.row.phi0,
                Some(&p.cov),
                &conditioning,
            )
        } else {
            Evaluation::failed(Status::BadInput("too_few_rows"))
        };
        self.scale.update(&eval);
        let nmax = self.diff.max_window();
        let ev = evaluated(&p, eval, coeff_views(&self.coeffs, nmax, p.lens), &self.cfg, nmax);
        sink.item(Item::Good(ev))
    }

    /// The held-back rows through the batch Phi_d2 and into `sink`, in order.
    fn flush(&mut self, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let Engine {
            deferred: d,
            scale,
            cfg,
            variant,
            strokes,
            diff,
            ..
        } = self;
        let n = d.rows.len();
        if n == 0 {
            return Ok(());
        }
        d.inputs.clear();
        d.inputs.extend(d.rows.iter().map(|p| Instant {
            motion: p.motion,
            f: p.row.f,
            phi_r: p.row.phi_r,
            phi0: p.row.phi0,
        }));
        d.evals.resize(n, Evaluation::failed(Status::Singular));
        let conditioning = Conditioning {
            scale: scale.peak,
            ..cfg.conditioning
        };
        d.lanes.evaluate(*variant, strokes, &conditioning, &d.inputs, &mut d.evals[..n]);
        let nmax = diff.max_window();
        for (slot, p) in d.rows.iter().enumerate() {
            let eval = if p.fit_ok {
                d.evals[slot]
            } else {
                Evaluation::failed(Status::BadInput("too_few_rows"))
            };
            scale.update(&eval);
            let coeffs = coeff_views(&d.coeffs[slot * 9 * nmax..(slot + 1) * 9 * nmax], nmax, p.lens);
            sink.item(Item::Good(evaluated(p, eval, coeffs, cfg, nmax)))?;
        }
        d.rows.clear();
        Ok(())
    }
}

/// Rows held back for one batch of Phi_d2 without σ.
const DEFER: usize = 128;

/// A row's motion and filters, before Phi_d2.
struct Prepared {
    row: Row,
    index: u64,
    motion: DriveMotion,
    cov: InputCovariance,
    lead: [[f64; 3]; 3],
    windows: [(u64, usize); 3],
    /// Per channel: how many coefficients its fit left (0: none, or from moments).
    lens: [usize; 3],
    fit_ok: bool,
}

/// The rows held back, a copy of each one's coefficients (slot s at 9·nmax·s, laid
/// out like the engine's own buffer), and the batch buffers; allocated once.
struct Deferred {
    rows: Vec<Prepared>,
    coeffs: Vec<f64>,
    inputs: Vec<Instant>,
    evals: Vec<Evaluation>,
    lanes: Lanes,
}

impl Deferred {
    fn new(nmax: usize) -> Self {
        Deferred {
            rows: Vec::with_capacity(DEFER),
            coeffs: vec![0.0; DEFER * 9 * nmax],
            inputs: Vec::with_capacity(DEFER),
            evals: Vec::with_capacity(DEFER),
            lanes: Lanes::new(DEFER),
        }
    }

    /// Holds `p` back with the coefficients its fits left in `coeffs`.
    fn push(&mut self, p: Prepared, coeffs: &[f64], nmax: usize) {
        let slot = &mut self.coeffs[self.rows.len() * 9 * nmax..][..9 * nmax];
        for c in 0..3 {
            for r in 0..3 {
                let at = 3 * nmax * c + nmax * r;
                slot[at..at + p.lens[c]].copy_from_slice(&coeffs[at..at + p.lens[c]]);
            }
        }
        self.rows.push(p);
    }
}

/// Per channel the coefficient rows c_0, c_1, c_2 of a 9·nmax buffer, `lens[c]` long.
fn coeff_views(buf: &[f64], nmax: usize, lens: [usize; 3]) -> [[&[f64]; 3]; 3] {
    std::array::from_fn(|c| {
        let out = &buf[3 * nmax * c..][..3 * nmax];
        let len = lens[c];
        [&out[..len], &out[nmax..nmax + len], &out[2 * nmax..2 * nmax + len]]
    })
}

fn evaluated<'a>(
    p: &'a Prepared,
    eval: Evaluation,
    coeffs: [[&'a [f64]; 3]; 3],
    config: &'a FilterConfig,
    max_window: usize,
) -> Evaluated<'a> {
    Evaluated {
        row: &p.row,
        index: p.index,
        motion: p.motion,
        eval,
        bias: p.cov.bias,
        lead: p.lead,
        windows: p.windows,
        coeffs,
        config,
        max_window,
    }
}
