//! The lift-phase rule shared by both weighing methods (`weigh.rs`, the weight;
//! `weigh_body.rs`, the rigid body): which rows belong to a lift phase, and the
//! trim delay that leaves a phase's first and last `--trim` seconds out.
//!
//! A lift phase is a maximal run of consecutive good rows whose estimated lift
//! rate l̇_lift is at least `--min-rate`. An `ill_conditioned` row inside it keeps
//! the phase going but is left out of the average. Each method turns a row into
//! its own pending record (`P`) and accumulator (`A`); this module decides where
//! a record goes, and [`feed`] drives a [`Method`] with it.

use std::collections::VecDeque;

use super::eval::Status;
use super::pipeline::{Evaluated, Item, NoiseSd, Sink};
use super::weigh::Cycle;
use super::weigh_body::BodyFit;
use super::EstimateError;

/// What a row means for the lift phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RowClass {
    /// Not lifting, or no values: the phase (if any) ends here.
    Ends,
    /// Lifting, but the row is `ill_conditioned`: the phase goes on without it.
    Skipped,
    /// Lifting with a trusted estimate: the row joins the phase.
    Joins,
}

/// Classifies one evaluated row against the least lift rate `min_rate` (m/s).
pub(crate) fn classify(e: &Evaluated<'_>, min_rate: f64) -> RowClass {
    let has_values = matches!(e.eval.status, Status::Ok | Status::IllConditioned);
    if !(has_values && e.motion.qd[1] >= min_rate) {
        RowClass::Ends
    } else if e.eval.status == Status::IllConditioned {
        RowClass::Skipped
    } else {
        RowClass::Joins
    }
}

/// A record that knows its row's time, and gives back its buffer when it is done
/// (the buffers are pooled, so a row allocates nothing once the pool is warm).
pub(crate) trait Timed {
    type Buf;
    fn t(&self) -> f64;
    fn into_buf(self) -> Self::Buf;
}

/// [`Timed`] for a record whose time is its field `t` and whose pooled buffer is
/// its field `$buf` of type `$ty`: `impl_timed!(Pending, e: Vec<f64>)`.
macro_rules! impl_timed {
    ($record:ty, $buf:ident: $ty:ty) => {
        impl $crate::estimate::lift_phase::Timed for $record {
            type Buf = $ty;
            fn t(&self) -> f64 {
                self.t
            }
            fn into_buf(self) -> $ty {
                self.$buf
            }
        }
    };
}
pub(crate) use impl_timed;

/// What both methods count of a phase's counted rows: how many, the sum of their
/// lift rates, and the averaged span (first and last counted row's time, s).
#[derive(Default)]
pub(crate) struct Tally {
    pub k: u64,
    pub sum_rate: f64,
    pub t_lo: f64,
    pub t_hi: f64,
}

impl Tally {
    /// Counts a row at time `t` with lift rate `rate`; true for the phase's first.
    pub fn add(&mut self, t: f64, rate: f64) -> bool {
        let first = self.k == 0;
        if first {
            self.t_lo = t;
        }
        self.k += 1;
        self.sum_rate += rate;
        self.t_hi = t;
        first
    }
}

/// The lowest raw sample that a row (its fit window starting at sample `start`,
/// the row itself at `index`) or any later row can still reach: a later row's
/// window starts at most `reach` samples before that row, and each row picks its
/// own windows, so its start may be earlier than this row's.
pub(crate) fn lowest_reached(start: u64, index: u64, reach: u64) -> u64 {
    start.min(index.saturating_sub(reach))
}

/// Per raw sample of an open phase, what its counted rows' fit windows have put
/// on it (the sensitivities whose noise adds up once per sample, not per row),
/// from sample `base` on: samples no later row can reach are handed back.
#[derive(Default)]
pub(crate) struct Reached<T> {
    base: u64,
    samples: VecDeque<T>,
}

impl<T: Copy + Default> Reached<T> {
    /// Empties it for a phase whose lowest reachable sample is `lowest`.
    pub fn open(&mut self, lowest: u64) {
        self.base = lowest;
        self.samples.clear();
    }

    /// The next sample below `lowest` (no row from here on reaches it), taken out.
    pub fn pop_unreachable(&mut self, lowest: u64) -> Option<T> {
        while self.base < lowest {
            self.base += 1;
            if let Some(a) = self.samples.pop_front() {
                return Some(a);
            }
        }
        None
    }

    /// The `len` samples of a window from sample `start`, zero-filled where new.
    pub fn window(&mut self, start: u64, len: usize) -> std::collections::vec_deque::IterMut<'_, T> {
        let off = (start - self.base) as usize;
        if self.samples.len() < off + len {
            self.samples.resize(off + len, T::default());
        }
        self.samples.range_mut(off..off + len)
    }

    /// The first sample left, taken out (the phase has ended: each one is final).
    pub fn pop_first(&mut self) -> Option<T> {
        self.samples.pop_front()
    }
}

/// One lift phase in progress: its time span, the rows waiting out the end trim,
/// and the method's accumulator.
pub(crate) struct Phase<P, A> {
    pub t_first: f64,
    pub t_last: f64,
    delay: VecDeque<P>,
    pub acc: A,
}

impl<P: Timed, A: Default> Phase<P, A> {
    /// Adds `p` to the phase in `slot`, opening one at `p`'s time if none is open.
    pub fn push(slot: &mut Option<Self>, p: P) {
        let t = p.t();
        let ph = slot.get_or_insert_with(|| Phase {
            t_first: t,
            t_last: t,
            delay: VecDeque::new(),
            acc: A::default(),
        });
        ph.t_last = t;
        ph.delay.push_back(p);
    }

    /// The next record that is `trim` seconds older than the phase's newest row,
    /// with whether it counts (it is not within `trim` of the phase's start). Rows
    /// still waiting when the phase ends fall in its end trim and never count.
    pub fn due(&mut self, trim: f64) -> Option<(P, bool)> {
        if !self.delay.front().is_some_and(|q| q.t() <= self.t_last - trim) {
            return None;
        }
        let q = self.delay.pop_front()?;
        let counts = q.t() >= self.t_first + trim;
        Some((q, counts))
    }

    /// The records still waiting when the phase ends (they fall in its end trim).
    pub fn drain(&mut self) -> std::collections::vec_deque::Drain<'_, P> {
        self.delay.drain(..)
    }
}

/// The part of the lift-phase rule both methods keep alike: the thresholds, the
/// open phase, the noise model the rows carry, and the rows left out.
pub(crate) struct RuleState<P: Timed, A> {
    /// The least lift rate (m/s) and the trim at each end of a phase (s).
    pub min_rate: f64,
    pub trim: f64,
    pub phase: Option<Phase<P, A>>,
    /// The rows' noise model (None: no σ); every good row brings it.
    pub noise: Option<NoiseSd>,
    /// Lifting rows left out of the fit as `ill_conditioned`.
    pub ill_conditioned_skipped: u64,
    /// Buffers of records that are done, for the next rows.
    pub pool: Vec<P::Buf>,
    /// What the method found: the weighed cycles, the empty lifts (below
    /// `--min-payload`), and the lift runs shorter than `--min-duration`.
    pub cycles: Vec<Cycle>,
    pub empty_lifts: u64,
    pub short_runs: u64,
}

impl<P: Timed, A: Default> RuleState<P, A> {
    pub fn new(min_rate: f64, trim: f64) -> Self {
        RuleState {
            min_rate,
            trim,
            phase: None,
            noise: None,
            ill_conditioned_skipped: 0,
            pool: Vec::new(),
            cycles: Vec::new(),
            empty_lifts: 0,
            short_runs: 0,
        }
    }

    /// The open phase's accumulator with the rows' noise model (zero without σ),
    /// for a counted record; None with no phase open.
    pub fn counting(&mut self) -> Option<(&mut A, NoiseSd)> {
        let noise = self.noise.unwrap_or_default();
        self.phase.as_mut().map(|ph| (&mut ph.acc, noise))
    }

    /// Records the next weighed cycle: the phase from `t_first` to `t_last`, its
    /// counted rows' `tally`, and the method's payload, its 1σ (and the signed part
    /// of it that all cycles share) and fit.
    pub fn push_cycle(
        &mut self,
        (t_first, t_last): (f64, f64),
        tally: &Tally,
        payload_kg: f64,
        (sd_kg, sd_shared_kg): (Option<f64>, Option<f64>),
        fit: Option<BodyFit>,
    ) {
        self.cycles.push(Cycle {
            index: self.cycles.len() + 1,
            t_start: t_first,
            t_end: t_last,
            t_avg_start: tally.t_lo,
            t_avg_end: tally.t_hi,
            samples: tally.k,
            payload_kg,
            sd_kg,
            sd_shared_kg,
            mean_lift_rate: tally.sum_rate / tally.k as f64,
            fit,
        });
    }

    /// Closes the open phase: the records still waiting (in its end trim) give
    /// their buffers back, and the phase is returned for its fit.
    pub fn close(&mut self) -> Option<Phase<P, A>> {
        let mut ph = self.phase.take()?;
        for q in ph.drain() {
            self.pool.push(q.into_buf());
        }
        Some(ph)
    }
}

/// A weighing method's side of the lift-phase rule: how it turns a row into a
/// record, what it does with a counted one, and how it closes a phase.
pub(crate) trait Method {
    type Pending: Timed;
    type Accum: Default;
    fn state(&mut self) -> &mut RuleState<Self::Pending, Self::Accum>;
    /// The row's record; None ends the phase (its model could not be evaluated).
    fn pending_of(&mut self, e: &Evaluated<'_>) -> Option<Self::Pending>;
    /// A record past the start trim: it joins the phase's fit (its buffer then
    /// goes back to the pool).
    fn commit(&mut self, p: &Self::Pending);
    fn end_phase(&mut self);
    /// End of input: the open phase ends.
    fn finish(&mut self) {
        self.end_phase();
    }
}

/// One good row through the lift-phase rule into `m`.
pub(crate) fn feed<M: Method>(m: &mut M, e: &Evaluated<'_>) {
    let st = m.state();
    st.noise = e.config.noise;
    let (min_rate, trim) = (st.min_rate, st.trim);
    match classify(e, min_rate) {
        RowClass::Ends => return m.end_phase(),
        RowClass::Skipped => {
            m.state().ill_conditioned_skipped += 1;
            return;
        }
        RowClass::Joins => {}
    }
    let Some(p) = m.pending_of(e) else {
        return m.end_phase();
    };
    Phase::push(&mut m.state().phase, p);
    while let Some((q, counts)) = m.state().phase.as_mut().and_then(|ph| ph.due(trim)) {
        // Inside a trim, only its buffer is kept, for the pool.
        if counts {
            m.commit(&q);
        }
        m.state().pool.push(q.into_buf());
    }
}

/// Every weighing method is a sink: a good row is fed to it, a bad one ends the phase.
impl<M: Method> Sink for M {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        match item {
            Item::Good(e) => feed(self, &e),
            Item::Bad { .. } => self.end_phase(),
        }
        Ok(())
    }
}
