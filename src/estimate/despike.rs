//! One-sample spikes (sensor glitches, dropouts to zero) in the logged channels,
//! caught before the differentiator sees them.
//!
//! A single bad sample in a length channel corrupts every fit whose window holds
//! it, so the neighbouring rows would get absurd accelerations and loads; a bad
//! force (or pressure) corrupts its own row. The test is the leave-one-out residual
//! of each sample against the degree-5 polynomial through its six neighbours,
//! r_k = y_k − P(t_k) = D_k / w_k with D_k = Σ_j w_j y_j the sixth divided difference
//! of the seven samples around k (w_j = 1/Π_{i≠j}(t_j − t_i)). A smooth motion gives
//! r_k ≈ y⁽⁶⁾ dt⁶ / 20, white noise a spread of about 1.5σ. A spike of size A at k gives
//! the residual pattern A·(…, 6, −15, 20, −15, 6, …)/20 (the binomial weights of Δ⁶ with
//! alternating signs), so a sample is a spike when
//! - |r_k| exceeds [`SPIKE_GAMMA`] times the channel's mean |r| over the last
//!   [`SCALE_ROWS`] samples (and a floor of 1e-9 of the samples' magnitude, for logs
//!   without noise), and
//! - |r_k| exceeds the signal's second differences two samples to either side (a
//!   kink in a smooth signal's derivatives, e.g. a force whose second derivative
//!   jumps at a start from rest, leaves a residual below them), and
//! - r_k is a local extreme whose two neighbours have the opposite sign (a C3 motion
//!   whose y'''' jumps, or a step, gives a two-lobed residual instead).
//!
//! A spike's row goes on as `bad_input:spike_<channel>` (no estimate; the summary
//! counts it), it is left out of every fit, and the test's context takes the
//! interpolated value so that the next samples are judged on clean neighbours.
//! The stage delays rows by four samples; it restarts after a gap or an uneven step,
//! where no spike is looked for. [`SpikeGate`] is the same test at a fixed lag for
//! the real-time estimator.

use std::collections::VecDeque;

use super::eval::Status;
use super::input::Row;
use super::EstimateError;

/// A residual above this many times the channel's recent mean |r| (about 8σ for
/// white noise, whose mean |r| is 0.8 of its spread) can be a spike.
pub const SPIKE_GAMMA: f64 = 10.0;
/// Samples in the running mean of |r|.
pub const SCALE_ROWS: usize = 64;
/// Residuals needed in the mean before any sample is tested.
const MIN_SCALE_ROWS: usize = 16;
/// A spike's residual is 20/15 of its neighbours'; a step in the signal gives two
/// equal ones (…, 5, −10, 10, −5, …), which this ratio tells apart.
const PEAK_RATIO: f64 = 1.15;
/// Channels tested: s_v (or v_vehicle), l_lift, l_tilt, f_lift, f_tilt.
const CHANNELS: usize = 5;
const STATUS: [&str; CHANNELS] = ["spike_s_v", "spike_l_lift", "spike_l_tilt", "spike_f_lift", "spike_f_tilt"];
/// Context: the candidate and four samples on each side.
const CTX: usize = 9;
/// A step more than this factor off the previous one restarts the test.
const STEP_RATIO: f64 = 2.0;

enum Held {
    Good(Row),
    Bad { line: u64, t: f64, status: Status },
}

/// The test itself over the last [`CTX`] samples (module docs): the context, its
/// residuals and the running scale of |r| per channel; fixed arrays only.
struct SpikeTest {
    /// The last `n` good samples (times and channel values), oldest first.
    t: [f64; CTX],
    v: [[f64; CHANNELS]; CTX],
    n: usize,
    /// Residuals at context positions 3, 4, 5 (valid once `n` reaches 7, 8, 9).
    r: [[f64; CHANNELS]; 3],
    last_step: f64,
    /// Per channel: the ring of recent |r|, its sum, count and next slot.
    ring: [[f64; SCALE_ROWS]; CHANNELS],
    sum: [f64; CHANNELS],
    count: usize,
    slot: usize,
}

impl Default for SpikeTest {
    fn default() -> Self {
        SpikeTest {
            t: [0.0; CTX],
            v: [[0.0; CHANNELS]; CTX],
            n: 0,
            r: [[0.0; CHANNELS]; 3],
            last_step: 0.0,
            ring: [[0.0; SCALE_ROWS]; CHANNELS],
            sum: [0.0; CHANNELS],
            count: 0,
            slot: 0,
        }
    }
}

/// The spike stage in front of the [`Engine`](super::pipeline::Engine); it allocates nothing per row.
pub struct Despiker {
    held: VecDeque<Held>,
    /// Good rows in `held` not yet tested.
    pending_goods: usize,
    test: SpikeTest,
    /// Rows marked as spikes.
    pub spikes: u64,
}

impl Default for Despiker {
    fn default() -> Self {
        Despiker {
            held: VecDeque::with_capacity(64),
            pending_goods: 0,
            test: SpikeTest::default(),
            spikes: 0,
        }
    }
}

fn channels(row: &Row) -> [f64; CHANNELS] {
    [row.y[0], row.y[1], row.y[2], row.f[0], row.f[1]]
}

/// The weights of the leave-one-out residual of sample 3 of `t[0..7]` (module docs):
/// r = Σ_j q_j y_j with q_j = w_j / w_3, so q_3 = 1 (times scaled by their span, for
/// conditioning; the ratio does not depend on the scale).
fn residual_weights(t: &[f64]) -> [f64; 7] {
    let span = t[6] - t[0];
    // Each scaled time once (the same quotients as before, so the same bits): 7
    // divisions instead of 84 (they were most of the despike stage's time).
    let u: [f64; 7] = std::array::from_fn(|j| (t[j] - t[3]) / span);
    let w: [f64; 7] = std::array::from_fn(|j| 1.0 / (0..7).filter(|&i| i != j).map(|i| u[j] - u[i]).product::<f64>());
    w.map(|x| x / w[3])
}

/// The leave-one-out residual of sample 3 of `t[0..7]`, `y(j)`.
#[cfg(test)]
fn residual(t: &[f64], y: impl Fn(usize) -> f64) -> f64 {
    let q = residual_weights(t);
    (0..7).map(|j| q[j] * y(j)).sum()
}

impl SpikeTest {
    /// Whether a sample at `t` restarts the test: a time not after the last one, or a
    /// step more than [`STEP_RATIO`] off the previous one (a gap, uneven sampling).
    fn restarts_at(&mut self, t: f64) -> bool {
        if self.n == 0 {
            return false;
        }
        let step = t - self.t[self.n - 1];
        let uneven = self.last_step > 0.0 && !(step <= STEP_RATIO * self.last_step && step * STEP_RATIO >= self.last_step);
        if !(step > 0.0) || uneven {
            return true;
        }
        self.last_step = step;
        false
    }

    /// Forgets the context (the running scale is kept).
    fn restart(&mut self) {
        self.n = 0;
        self.last_step = 0.0;
    }

    /// Adds a sample. Once the context is full, tests the sample four back: Some(the
    /// first channel found to spike there, or None).
    fn push(&mut self, t: f64, vals: [f64; CHANNELS]) -> Option<Option<usize>> {
        if self.n == CTX {
            self.t.copy_within(1.., 0);
            self.v.copy_within(1.., 0);
            self.r.copy_within(1.., 0);
            self.n -= 1;
        }
        self.t[self.n] = t;
        self.v[self.n] = vals;
        self.n += 1;
        if self.n >= 7 {
            // The newest residual: context position n − 4.
            let at = self.n - 7;
            self.r[self.n - 7] = self.residuals(at);
        }
        (self.n == CTX).then(|| self.test_candidate())
    }

    /// Residuals of every channel at the sample `at + 3` (context positions at…at+6).
    fn residuals(&self, at: usize) -> [f64; CHANNELS] {
        let q = residual_weights(&self.t[at..at + 7]);
        std::array::from_fn(|c| (0..7).map(|j| q[j] * self.v[at + j][c]).sum())
    }

    /// Tests context position 4; a spike repairs the context. Returns the first
    /// channel that spikes.
    fn test_candidate(&mut self) -> Option<usize> {
        let [r3, r4, r5] = self.r;
        let ready = self.count >= MIN_SCALE_ROWS;
        let mut hit: Option<usize> = None;
        let mut post = r4;
        for c in 0..CHANNELS {
            let scale = SPIKE_GAMMA * self.sum[c] / self.count.clamp(1, SCALE_ROWS) as f64;
            let size = (3..6).map(|j| self.v[j][c].abs()).fold(0.0, f64::max);
            let floor = 1e-9 * size;
            let (a, b, x) = (r3[c], r5[c], r4[c]);
            // The signal's own second differences beside the sample (at ±2, which do
            // not hold it): a kink in a smooth motion's derivatives leaves a residual
            // below them, a spike one far above.
            let d2 = |j: usize| (self.v[j - 1][c] - 2.0 * self.v[j][c] + self.v[j + 1][c]).abs();
            let spike = ready
                && x.abs() > scale.max(floor).max(d2(2)).max(d2(6))
                && a * x < 0.0
                && b * x < 0.0
                && x.abs() > PEAK_RATIO * a.abs().max(b.abs());
            if spike {
                hit.get_or_insert(c);
                self.v[4][c] -= x;
                post[c] = 0.0;
            }
        }
        if hit.is_some() {
            // The newest residual saw the spike: recompute it on the repaired context.
            self.r[2] = self.residuals(2);
            self.r[1] = post;
        }
        self.add_to_scale(ready, post);
        hit
    }

    /// The candidate's residuals (0 where it spiked) into the running scale,
    /// winsorised at half the threshold, so that a spike's neighbours, whose
    /// residuals entered before it was found, raise the scale only a little.
    fn add_to_scale(&mut self, ready: bool, post: [f64; CHANNELS]) {
        for c in 0..CHANNELS {
            let mean = self.sum[c] / self.count.clamp(1, SCALE_ROWS) as f64;
            let cap = if ready { 0.5 * SPIKE_GAMMA * mean } else { f64::INFINITY };
            let x = post[c].abs().min(cap);
            if x.is_finite() {
                self.sum[c] += x - self.ring[c][self.slot];
                self.ring[c][self.slot] = x;
            }
        }
        self.slot = (self.slot + 1) % SCALE_ROWS;
        self.count += 1;
    }
}

/// Where the despike stage hands its rows, in the order the engine is to take them
/// (the reader's batch of staged lines).
pub trait Downstream {
    fn good(&mut self, row: Row) -> Result<(), EstimateError>;
    fn bad(&mut self, line: u64, t: f64, status: Status) -> Result<(), EstimateError>;
}

impl Despiker {
    pub fn push_good(&mut self, row: Row, out: &mut impl Downstream) -> Result<(), EstimateError> {
        if self.test.restarts_at(row.t) {
            self.flush(out)?;
        }
        let tested = self.test.push(row.t, channels(&row));
        self.held.push_back(Held::Good(row));
        self.pending_goods += 1;
        if let Some(hit) = tested {
            if let Some(c) = hit {
                self.mark_candidate(c);
            }
            self.release(4, out)?;
        }
        Ok(())
    }

    pub fn push_bad(
        &mut self,
        line: u64,
        t: f64,
        status: Status,
        out: &mut impl Downstream,
    ) -> Result<(), EstimateError> {
        if self.held.is_empty() {
            return out.bad(line, t, status);
        }
        self.held.push_back(Held::Bad { line, t, status });
        Ok(())
    }

    /// Releases every held row untested (end of input, or a restart).
    pub fn flush(&mut self, out: &mut impl Downstream) -> Result<(), EstimateError> {
        self.release(0, out)?;
        self.test.restart();
        Ok(())
    }

    /// Turns the candidate (the oldest untested good row held) into a spike of channel `c`.
    fn mark_candidate(&mut self, c: usize) {
        self.spikes += 1;
        let idx = self.candidate_index();
        if let Some(h) = self.held.get_mut(idx) {
            if let Held::Good(row) = h {
                let (line, t) = (row.line, row.t);
                *h = Held::Bad {
                    line,
                    t,
                    status: Status::BadInput(STATUS[c]),
                };
            }
        }
    }

    /// Index in `held` of the candidate: the fifth good row from the end.
    fn candidate_index(&self) -> usize {
        let mut goods = 0;
        for (i, h) in self.held.iter().enumerate().rev() {
            if matches!(h, Held::Good(_)) {
                goods += 1;
                if goods == 5 {
                    return i;
                }
            }
        }
        usize::MAX
    }

    /// Hands on held rows, oldest first, until `keep` good rows (and the bad rows
    /// between them) are left.
    fn release(&mut self, keep: usize, out: &mut impl Downstream) -> Result<(), EstimateError> {
        while self.pending_goods > keep || (keep == 0 && !self.held.is_empty()) {
            let Some(h) = self.held.pop_front() else { break };
            match h {
                Held::Good(row) => {
                    self.pending_goods -= 1;
                    out.good(row)?;
                }
                Held::Bad { line, t, status } => {
                    if matches!(status, Status::BadInput(s) if s.starts_with("spike_")) {
                        self.pending_goods -= 1;
                    }
                    out.bad(line, t, status)?;
                }
            }
        }
        Ok(())
    }
}

/// Samples a [`SpikeGate`] holds back: the test needs four samples after the one it judges.
pub const GATE_LAG: usize = 4;

/// What a [`SpikeGate`] hands on: the sample [`GATE_LAG`] pushes back, clean or a
/// spike (with its `spike_<channel>` status).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gated<T> {
    Clean(T),
    Spike(T, Status),
}

/// The same test for a real-time stream, at a fixed lag of [`GATE_LAG`] samples: every
/// push hands on the sample four pushes back. After a restart (a gap, uneven steps)
/// the held samples still go out in order, untested, until the context has refilled
/// (the batch stage releases them at once instead). Fixed arrays only.
pub struct SpikeGate<T> {
    test: SpikeTest,
    held: [T; GATE_LAG + 1],
    len: usize,
    head: usize,
}

impl<T: Copy + Default> Default for SpikeGate<T> {
    fn default() -> Self {
        SpikeGate {
            test: SpikeTest::default(),
            held: [T::default(); GATE_LAG + 1],
            len: 0,
            head: 0,
        }
    }
}

impl<T: Copy + Default> SpikeGate<T> {
    /// Takes `item` (time `t`, channels s_v, l_lift, l_tilt, f_lift, f_tilt); returns
    /// the item [`GATE_LAG`] pushes back once that many are held.
    pub fn push(&mut self, t: f64, vals: [f64; CHANNELS], item: T) -> Option<Gated<T>> {
        if self.test.restarts_at(t) {
            self.test.restart();
        }
        let hit = self.test.push(t, vals).flatten();
        self.held[(self.head + self.len) % (GATE_LAG + 1)] = item;
        self.len += 1;
        if self.len <= GATE_LAG {
            return None;
        }
        let out = self.held[self.head];
        self.head = (self.head + 1) % (GATE_LAG + 1);
        self.len -= 1;
        // The test judged the sample four back in its context, which a full context
        // shares with the held queue: the oldest held item.
        Some(match hit {
            Some(c) => Gated::Spike(out, Status::BadInput(STATUS[c])),
            None => Gated::Clean(out),
        })
    }

    /// Forgets the held samples and the context (the running scale is kept).
    pub fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
        self.test.restart();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_of_a_quintic_is_zero_and_of_a_spike_is_its_size() {
        let t: Vec<f64> = (0..7).map(|j| 0.01 * j as f64 + 0.002 * (j as f64).sin()).collect();
        let quintic = |x: f64| 1.0 + x - 3.0 * x.powi(3) + 40.0 * x.powi(5);
        let r = residual(&t, |j| quintic(t[j]));
        assert!(r.abs() < 1e-12, "{r}");
        let r = residual(&t, |j| quintic(t[j]) + if j == 3 { 0.005 } else { 0.0 });
        assert!((r - 0.005).abs() < 1e-12, "{r}");
    }
}
