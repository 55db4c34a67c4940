//! The evaluation stage of the offline engine: the filter's prepared rows (motion,
//! covariance, coefficients) through Phi_d2 (Eq. 42), κ and the status rule, into
//! the sink, in input order. It runs on the engine's thread, or on its own when the
//! filter has a thread of its own (`--threads 2`): either way it sees the same rows
//! in the same order and computes the same values, so the output is byte-identical.
//! Rows without σ go through the batch Phi_d2 in groups of [`DEFER`]; rows with σ
//! one by one, since the run's load scale grows row by row.

use crate::runtime::Variant;

use super::eval::{evaluate, Conditioning, Evaluation, LoadScale, Status, Strokes};
use super::lanes::{Instant, Lanes};
use super::pipeline::{Evaluated, FilterConfig, Item, Prepared, Sink};
use super::EstimateError;

/// Rows held back for one batch of Phi_d2 without σ.
const DEFER: usize = 128;

/// Items of one hand-over from the filter to the evaluation (at most).
pub(super) const WORK_ITEMS: usize = 1024;
/// Rows with coefficients (a fixed window, σ, the segment ends) per hand-over (at most).
const WORK_COEFF_ROWS: usize = 256;

/// What the filter hands on, in input order.
#[derive(Debug)]
pub(super) enum Work {
    /// A good row, its coefficient rows at `at` in [`WorkBatch::coeffs`].
    Good { p: Prepared, at: usize },
    Bad { line: u64, t: f64, status: Status },
}

/// One hand-over: the filter's configuration as it stood (the noise is set once it
/// is estimated, before any row is handed on), the items and their coefficients.
/// Allocated once per batch in flight and reused.
#[derive(Debug)]
pub(super) struct WorkBatch {
    pub cfg: FilterConfig,
    pub items: Vec<Work>,
    pub coeffs: Vec<f64>,
    max_window: usize,
}

impl WorkBatch {
    pub fn new(cfg: FilterConfig, max_window: usize) -> Self {
        WorkBatch {
            cfg,
            items: Vec::with_capacity(WORK_ITEMS),
            coeffs: Vec::with_capacity(WORK_COEFF_ROWS * 9 * max_window),
            max_window,
        }
    }

    /// Whether another row might not fit.
    pub fn is_full(&self) -> bool {
        self.items.len() >= WORK_ITEMS || self.coeffs.len() + 9 * self.max_window > self.coeffs.capacity()
    }

    pub fn clear(&mut self) {
        self.items.clear();
        self.coeffs.clear();
    }

    /// Appends a good row with its coefficients: per channel c the rows c_0, c_1, c_2
    /// of a 9·max_window buffer laid out as the engine's (3·max_window per channel),
    /// `p.lens[c]` of each.
    pub fn push_good(&mut self, p: Prepared, buf: &[f64]) {
        let (at, nmax) = (self.coeffs.len(), self.max_window);
        for c in 0..3 {
            for r in 0..3 {
                let from = 3 * nmax * c + nmax * r;
                self.coeffs.extend_from_slice(&buf[from..from + p.lens[c]]);
            }
        }
        self.items.push(Work::Good { p, at });
    }

    /// Per channel the coefficient rows c_0, c_1, c_2 of the row stored at `at`.
    fn views(&self, at: usize, lens: [usize; 3]) -> [[&[f64]; 3]; 3] {
        let mut start = at;
        std::array::from_fn(|c| {
            std::array::from_fn(|_| {
                let s = &self.coeffs[start..start + lens[c]];
                start += lens[c];
                s
            })
        })
    }
}

/// The evaluation stage; its buffers are allocated once.
pub(super) struct Evaluator<'v> {
    variant: &'v dyn Variant,
    strokes: Strokes,
    /// The run's load scale for the σ share limit.
    scale: LoadScale,
    max_window: usize,
    /// Positions (in the batch) of the rows held for the next batch Phi_d2.
    held: Vec<usize>,
    inputs: Vec<Instant>,
    evals: Vec<Evaluation>,
    lanes: Lanes,
}

impl<'v> Evaluator<'v> {
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, max_window: usize) -> Self {
        Evaluator {
            variant,
            strokes,
            scale: LoadScale::default(),
            max_window,
            held: Vec::with_capacity(DEFER),
            inputs: Vec::with_capacity(DEFER),
            evals: Vec::with_capacity(DEFER),
            lanes: Lanes::new(DEFER),
        }
    }

    /// Every item of `b` into `sink`, in order (nothing is held past the batch).
    pub fn run(&mut self, b: &WorkBatch, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let per_row = b.cfg.noise.is_some() && b.cfg.load_sd;
        for (i, w) in b.items.iter().enumerate() {
            match *w {
                Work::Bad { line, t, status } => {
                    // Rows held back for the batch go first: items stay in input order.
                    self.flush(b, sink)?;
                    sink.item(Item::Bad { line, t, status })?;
                }
                Work::Good { ref p, at } if per_row => self.one(b, p, at, sink)?,
                Work::Good { .. } => {
                    self.held.push(i);
                    if self.held.len() == DEFER {
                        self.flush(b, sink)?;
                    }
                }
            }
        }
        self.flush(b, sink)
    }

    fn conditioning(&self, cfg: &FilterConfig) -> Conditioning {
        Conditioning {
            scale: self.scale.peak,
            ..cfg.conditioning
        }
    }

    /// One row with σ: Phi_d2's Jacobian, the propagated 1σ and the status at the
    /// load scale so far, which the row then updates.
    fn one(&mut self, b: &WorkBatch, p: &Prepared, at: usize, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let eval = if p.fit_ok {
            let cond = self.conditioning(&b.cfg);
            let (m, r) = (&p.motion, &p.row);
            evaluate(self.variant, &self.strokes, m, r.f, r.phi_r, r.phi0, Some(&p.cov), &cond)
        } else {
            Evaluation::failed(Status::BadInput("too_few_rows"))
        };
        self.scale.update(&eval);
        let ev = evaluated(p, eval, b.views(at, p.lens), &b.cfg, self.max_window);
        sink.item(Item::Good(ev))
    }

    /// The held rows through the batch Phi_d2 and into `sink`, in order.
    fn flush(&mut self, b: &WorkBatch, sink: &mut dyn Sink) -> Result<(), EstimateError> {
        let n = self.held.len();
        if n == 0 {
            return Ok(());
        }
        let prepared = |i: usize| match &b.items[i] {
            Work::Good { p, at } => Some((p, *at)),
            Work::Bad { .. } => None,
        };
        self.inputs.clear();
        self.inputs.extend(self.held.iter().filter_map(|&i| prepared(i)).map(|(p, _)| Instant {
            motion: p.motion,
            f: p.row.f,
            phi_r: p.row.phi_r,
            phi0: p.row.phi0,
        }));
        self.evals.clear();
        self.evals.resize(n, Evaluation::failed(Status::Singular));
        let cond = self.conditioning(&b.cfg);
        self.lanes.evaluate(self.variant, &self.strokes, &cond, &self.inputs, &mut self.evals);
        for (slot, &i) in self.held.iter().enumerate() {
            let Some((p, at)) = prepared(i) else { continue };
            let eval = if p.fit_ok {
                self.evals[slot]
            } else {
                Evaluation::failed(Status::BadInput("too_few_rows"))
            };
            self.scale.update(&eval);
            sink.item(Item::Good(evaluated(p, eval, b.views(at, p.lens), &b.cfg, self.max_window)))?;
        }
        self.held.clear();
        Ok(())
    }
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
