//! The offline engine: rows in, one windowed Savitzky–Golay fit per row (central,
//! one-sided at the ends), Phi_d2 per row, results out in input order. Memory is
//! O(window): a window of rows and the queue of rows waiting for their window.

use std::collections::VecDeque;

use crate::runtime::{DriveMotion, Variant};

use super::eval::{evaluate, Evaluation, InputCovariance, Status, Strokes};
use super::input::Row;
use super::savgol::{covariance, fit_coefficients, scale_cct, uniform_step, UniformTable};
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

/// How each drive channel is differentiated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Window length (odd) and polynomial order of the Savitzky–Golay fit.
    pub window: usize,
    pub order: usize,
    /// Channels whose derivatives are logged (used as given).
    pub given: [bool; 3],
    /// The travel is logged as v_vehicle (integrated for s_v).
    pub travel_velocity: bool,
    pub noise: Option<NoiseSd>,
}

impl FilterConfig {
    pub fn needs_filter(&self) -> bool {
        self.given.iter().any(|g| !g)
    }
    fn effective_window(&self) -> usize {
        if self.needs_filter() {
            self.window
        } else {
            1
        }
    }
}

/// A good row with its loads and the filter that produced its derivatives.
#[derive(Debug)]
pub struct Evaluated<'a> {
    pub row: &'a Row,
    /// Index among the good rows (the filter's sample index).
    pub index: u64,
    pub motion: DriveMotion,
    pub eval: Evaluation,
    /// First good-row index of the fit window, its length, and the row's position in it.
    pub window_start: u64,
    pub window_len: usize,
    /// Coefficient rows c_0, c_1, c_2 at the actual spacing (empty without a filter).
    pub coeffs: [&'a [f64]; 3],
    /// How the channels were differentiated, and the noise model.
    pub config: &'a FilterConfig,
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

/// The windowed engine.
pub struct Engine<'v> {
    variant: &'v dyn Variant,
    strokes: Strokes,
    cfg: FilterConfig,
    table: Option<UniformTable>,
    window: VecDeque<Row>,
    base: u64,
    received: u64,
    pending: VecDeque<Pending>,
    tau: Vec<f64>,
    coeffs: Vec<f64>,
    last_v: Option<(f64, f64)>,
    s_int: f64,
    /// Rows whose window was not uniformly sampled (fit in actual times).
    pub uneven_windows: u64,
}

impl<'v> Engine<'v> {
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, cfg: FilterConfig) -> Result<Self, EstimateError> {
        let table = if cfg.needs_filter() {
            Some(UniformTable::new(cfg.window, cfg.order).ok_or_else(|| {
                EstimateError::Args(format!(
                    "a window of {} samples cannot carry an order-{} fit",
                    cfg.window, cfg.order
                ))
            })?)
        } else {
            None
        };
        let n = cfg.effective_window();
        Ok(Engine {
            variant,
            strokes,
            cfg,
            table,
            // Room beyond the window so that keeping it contiguous (make_contiguous)
            // rotates only once every few thousand rows.
            window: VecDeque::with_capacity(n + 4096),
            base: 0,
            received: 0,
            pending: VecDeque::with_capacity(n + 2),
            tau: vec![0.0; n],
            coeffs: vec![0.0; 3 * n],
            last_v: None,
            s_int: 0.0,
            uneven_windows: 0,
        })
    }

    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    pub fn push_good(&mut self, mut row: Row, sink: &mut dyn Sink) -> Result<(), EstimateError> {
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
        self.drain(true, sink)
    }

    fn ready(&self, k: u64, eof: bool) -> bool {
        let n = self.cfg.effective_window() as u64;
        let h = n / 2;
        eof || self.received > (k + h).max(n - 1)
    }

    fn drain(&mut self, eof: bool, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        while let Some(front) = self.pending.front() {
            match *front {
                Pending::Bad { line, t, status } => {
                    self.pending.pop_front();
                    sink.item(Item::Bad { line, t, status })?;
                }
                Pending::Good(k) => {
                    if !self.ready(k, eof) {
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
        let n = self.cfg.effective_window() as u64;
        let keep_from = next.saturating_sub(n / 2).min(self.received.saturating_sub(n));
        while self.base < keep_from && !self.window.is_empty() {
            self.window.pop_front();
            self.base += 1;
        }
    }

    fn evaluate(&mut self, k: u64, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let n_eff = self.cfg.effective_window() as u64;
        let len = n_eff.min(self.received);
        let start = k.saturating_sub(n_eff / 2).min(self.received - len);
        let (len, i) = (len as usize, (k - start) as usize);
        let off = (start - self.base) as usize;
        self.window.make_contiguous();
        let rows = &self.window.as_slices().0[off..off + len];
        let row = rows[i];
        let cfg = self.cfg;
        let mut cct = [[0.0; 3]; 3];
        let mut fit_ok = true;
        let mut clen = 0;
        if cfg.needs_filter() {
            clen = len;
            let dt = if len == cfg.window {
                uniform_step(rows.iter().map(|r| r.t), UNIFORM_TOL)
            } else {
                None
            };
            let (c0, rest) = self.coeffs[..3 * len].split_at_mut(len);
            let (c1, c2) = rest.split_at_mut(len);
            match (dt, &self.table) {
                (Some(dt), Some(table)) => {
                    let (u0, u1, u2) = table.rows(i);
                    let (s1, s2) = (1.0 / dt, 1.0 / (dt * dt));
                    c0.copy_from_slice(u0);
                    for j in 0..len {
                        c1[j] = u1[j] * s1;
                        c2[j] = u2[j] * s2;
                    }
                    if cfg.noise.is_some() {
                        cct = scale_cct(table.cct(i), dt);
                    }
                }
                _ => {
                    self.uneven_windows += 1;
                    for (tau, r) in self.tau.iter_mut().zip(rows) {
                        *tau = r.t - row.t;
                    }
                    fit_ok = fit_coefficients(&self.tau[..len], cfg.order, c0, c1, c2);
                    if fit_ok && cfg.noise.is_some() {
                        cct = covariance(c0, c1, c2);
                    }
                }
            }
        }
        let (c0, rest) = self.coeffs[..3 * clen].split_at(clen);
        let (c1, c2) = rest.split_at(clen);
        // All nine sums Σ_j c_d[j] y_c[j] in one pass over the window.
        let mut sums = [[0.0f64; 3]; 3];
        if fit_ok {
            for (j, r) in rows.iter().take(clen).enumerate() {
                let w = [c0[j], c1[j], c2[j]];
                for d in 0..3 {
                    for c in 0..3 {
                        sums[d][c] += w[d] * r.y[c];
                    }
                }
            }
        }
        let mut motion = DriveMotion::default();
        let mut cov = InputCovariance::default();
        let noise = cfg.noise.unwrap_or_default();
        for c in 0..3 {
            let var = noise.channel[c] * noise.channel[c];
            if cfg.given[c] {
                motion.q[c] = if c == 0 { row.s } else { row.y[c] };
                motion.qd[c] = row.given[c][0];
                motion.qdd[c] = row.given[c][1];
                cov.channel[c][0][0] = var;
            } else if fit_ok {
                if c == 0 && cfg.travel_velocity {
                    motion.q[0] = row.s;
                    motion.qd[0] = sums[0][0];
                    motion.qdd[0] = sums[1][0];
                    for a in 0..2 {
                        for b in 0..2 {
                            cov.channel[0][a + 1][b + 1] = var * cct[a][b];
                        }
                    }
                } else {
                    motion.q[c] = sums[0][c];
                    motion.qd[c] = sums[1][c];
                    motion.qdd[c] = sums[2][c];
                    for a in 0..3 {
                        for b in 0..3 {
                            cov.channel[c][a][b] = var * cct[a][b];
                        }
                    }
                }
            }
        }
        cov.force = [noise.force[0].powi(2), noise.force[1].powi(2)];
        cov.phi0 = noise.phi0 * noise.phi0;
        let eval = if fit_ok {
            evaluate(
                self.variant,
                &self.strokes,
                &motion,
                row.f,
                row.phi_r,
                row.phi0,
                cfg.noise.as_ref().map(|_| &cov),
            )
        } else {
            Evaluation::failed(Status::BadInput("too_few_rows"))
        };
        let ev = Evaluated {
            row: &row,
            index: k,
            motion,
            eval,
            window_start: start,
            window_len: clen,
            coeffs: [c0, c1, c2],
            config: &self.cfg,
        };
        sink.item(Item::Good(ev))
    }
}
