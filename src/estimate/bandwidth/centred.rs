//! The data-chosen fit of an interior row of a uniformly sampled segment, with its
//! error bars, from window moments instead of coefficient rows.
//!
//! - **Why.** On a noisy log `auto` asks the ladder for its noise and bias bars on
//!   every row (the RTS smoother is chosen against them, see the pipeline's `merge`),
//!   and the coefficient path ([`Differentiator::fit`]) walked each candidate as a
//!   51-term window sum, copied the chosen rung's three coefficient rows and summed
//!   them again for the values: two thirds of that run's CPU.
//! - **How.** Every rung centred on a row is a fixed combination of the moments
//!   S_m = Σ_j j^m (y_j − y_0), m = 0…5 ([`super::central_moment_weights`]), and the
//!   moments of all rungs come from one pass over the 25 sample pairs about the row
//!   (snapshots at each rung's half-width). So a row's candidates, for the ladder and
//!   for the pilot rungs alike, cost one pass; the pilots read them at the row and at
//!   the chosen window's ends, and every row's snapshots are kept per lane and log
//!   index ([`Centred::kept`]): a row's samples never change, so the kept moments are
//!   the ones a fresh pass gives, bit for bit, and each row's pass is made once.
//! - **Forces too.** A smoothed force ([`Differentiator::smooth`]) reads rung values
//!   at the row and at its window's ends the same way ([`Differentiator::smooth_centred`]):
//!   a centred window's value is the same pairs summed in the same order as its own
//!   moments, so the same bits; a window shifted inward at the last row held is read
//!   from the moments about its own centre.
//! - **The same rule.** The ICI choice, the pilot pairs, the significance test, the
//!   untested bound and the order-3 remainder's minimum are [`Differentiator::fit`]'s
//!   with `want_bias` for a data-chosen rung, term for term; only the sums' rounding
//!   differs (`centred_bars_are_the_coefficient_fits` checks both to 1e-9). Rows
//!   within half the widest window of the rows held's ends (a segment's ends), whose
//!   own window is not centred, keep the coefficient path.
//! - **No coefficients.** The covariance σ² C Cᵀ of a centred rung is its table's,
//!   scaled by the step; a sink that sums coefficient rows over a lift (`weigh`)
//!   keeps the coefficient path.

use super::smooth::{centred_value, ValueFit};
use super::{
    add_pair, partner_in, place, table_factors, ChannelFit, Differentiator, Origin, Pilot, Rung, ICI_GAMMA,
    ICI_RESOLUTION,
};
use super::{BIAS_SAFETY, LANES, MAX_WINDOW, POWERS};

/// Rungs of a differentiator: the ladder's 8, the 8 order-3 pilot rungs, one extra.
pub(super) const RUNGS: usize = 17;
/// Distinct half-widths of those rungs at most (2, 3, 4, 6, 8, 12, 17, 25).
const WIDTHS: usize = 8;
/// Rows per lane whose moments are kept: a row reads those up to half the widest
/// window before and after it.
const KEPT_ROWS: usize = 64;
/// Half the widest window: a fast-path row needs this many rows on either side (its
/// own widest window centred).
const H: usize = MAX_WINDOW / 2;

/// One row's moments about its sample `y0`, at every half-width of the rungs up to
/// `depth` (the pairs summed; the rows held past it may be fewer than [`H`]).
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    y0: f64,
    depth: usize,
    s: [[f64; 6]; WIDTHS],
}

/// Per-rung figures of centred windows at unit spacing, and the kept moments.
#[derive(Debug, Clone)]
pub(super) struct Centred {
    /// Distinct half-widths of the rungs, rising (the first `count`), and each rung's
    /// index into them.
    hs: [usize; WIDTHS],
    count: usize,
    slot: [usize; RUNGS],
    /// Unit-spacing ‖c_2,a − c_2,b‖ of two centred rungs, aligned at the centre.
    gain: [[f64; RUNGS]; RUNGS],
    /// Unit-spacing C Cᵀ of each rung's centred fit (rows c_0, c_1, c_2).
    cct: [[[f64; 3]; 3]; RUNGS],
    /// Per lane and log index mod [`KEPT_ROWS`]: the log index (`u64::MAX`: none)
    /// and its row's moments.
    kept: Vec<(u64, Snapshot)>,
}

impl Centred {
    pub(super) fn new(rungs: &[Rung]) -> Option<Self> {
        if rungs.len() != RUNGS {
            return None;
        }
        let mut distinct: Vec<usize> = rungs.iter().map(|r| r.len() / 2).collect();
        distinct.sort_unstable();
        distinct.dedup();
        if distinct.len() > WIDTHS || distinct.last().is_some_and(|&h| h > H) {
            return None;
        }
        let slot = std::array::from_fn(|m| distinct.iter().position(|&h| h == rungs[m].len() / 2).unwrap_or(0));
        let mut hs = [0; WIDTHS];
        hs[..distinct.len()].copy_from_slice(&distinct);
        let row = |m: usize| {
            let h = rungs[m].len() / 2;
            rungs[m].table.rows(h)
        };
        let gain = std::array::from_fn(|a| {
            std::array::from_fn(|b| {
                let (ha, hb) = (rungs[a].len() / 2, rungs[b].len() / 2);
                let w = ha.max(hb);
                // Sample j of the wider window: position j + h − w of a window of half-width h.
                let at = |m: usize, h: usize, j: usize| (j + h).checked_sub(w).and_then(|i| row(m).2.get(i)).copied();
                (0..2 * w + 1)
                    .map(|j| (at(a, ha, j).unwrap_or(0.0) - at(b, hb, j).unwrap_or(0.0)).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
        });
        let cct = std::array::from_fn(|m| {
            let (c0, c1, c2) = row(m);
            super::super::savgol::covariance(c0, c1, c2)
        });
        Some(Centred {
            hs,
            count: distinct.len(),
            slot,
            gain,
            cct,
            kept: Vec::new(),
        })
    }

    /// Row `j`'s moments (log index `row0 + j` of `lane`) to at least `need` pairs,
    /// kept or made (to as many pairs as the `seg` rows allow, at most [`H`]): the
    /// index of its cell in [`Self::kept`] (rows less than [`KEPT_ROWS`] apart have
    /// cells of their own). The pairs are summed in order, so a snapshot's moments
    /// at a half-width do not depend on how deep it was grown.
    fn snapshot(
        &mut self,
        (lane, row0): Origin,
        y: &impl Fn(usize) -> f64,
        j: usize,
        need: usize,
        seg: usize,
    ) -> usize {
        if self.kept.is_empty() {
            let empty = Snapshot {
                y0: 0.0,
                depth: 0,
                s: [[0.0; 6]; WIDTHS],
            };
            self.kept = vec![(u64::MAX, empty); LANES * KEPT_ROWS];
        }
        let idx = row0 + j as u64;
        let at = lane * KEPT_ROWS + idx as usize % KEPT_ROWS;
        let (key, snap) = &mut self.kept[at];
        if *key == idx && snap.depth >= need {
            return at;
        }
        // Filled in place: a snapshot is 50 numbers, and its copies were a tenth of
        // the filter thread's time.
        let depth = j.min(seg - 1 - j).min(H);
        let y0 = y(j);
        (*key, snap.y0, snap.depth) = (idx, y0, depth);
        let mut m = [0.0f64; 6];
        let mut h = 0;
        for (out, &hm) in snap.s.iter_mut().zip(&self.hs[..self.count]) {
            if hm > depth {
                break;
            }
            while h < hm {
                h += 1;
                add_pair(&mut m, y(j + h) - y0, y(j - h) - y0, &POWERS[h]);
            }
            *out = m;
        }
        at
    }

    /// The snapshot in cell `at` ([`Self::snapshot`]).
    fn kept_at(&self, at: usize) -> &Snapshot {
        &self.kept[at].1
    }

    /// Rung `m`'s moments in a row's snapshot (grown at least to its half-width: the
    /// slots past a snapshot's depth hold another row's moments).
    fn moments<'a>(&self, snap: &'a Snapshot, m: usize) -> &'a [f64; 6] {
        debug_assert!(
            self.hs[self.slot[m]] <= snap.depth,
            "rung {m} read past the snapshot's depth"
        );
        &snap.s[self.slot[m]]
    }
}

/// Rung `r`'s unit-spacing acceleration from its moments (the even ones).
fn acceleration(r: &Rung, s: &[f64; 6]) -> f64 {
    let w = &r.moments[2];
    w[0] * s[0] + w[2] * s[2] + w[4] * s[4]
}

/// Rung `q`'s fitted value at row `j` of the `seg` rows held, its window placed as
/// the coefficient path places it ([`place`]), and the value's leading bias factor
/// there: a centred window's value by [`centred_value`] (the coefficient path's own
/// sum), a shifted one from the moments about its centre.
#[inline]
fn placed_value(
    c: &mut Centred,
    rungs: &[Rung],
    origin: Origin,
    y: &impl Fn(usize) -> f64,
    j: usize,
    q: usize,
    seg: usize,
) -> (f64, f64) {
    let rung = &rungs[q];
    let (n, h) = (rung.len(), rung.len() / 2);
    let (start, i) = place(j, n, seg);
    let at = c.snapshot(origin, y, start + h, h, seg);
    let snap = c.kept_at(at);
    let s = c.moments(snap, q);
    let value = if i == h {
        centred_value(rung, snap.y0, s)
    } else {
        let w = &rung.offset_value[i];
        snap.y0 + (w[0] * s[0] + w[1] * s[1] + w[2] * s[2]) + (w[3] * s[3] + w[4] * s[4] + w[5] * s[5])
    };
    (value, rung.lead[i][0])
}

/// Whether row `k` of the `seg` rows held is far enough inside them for the moment
/// path: its own widest window centred. The pilots' windows are then where the
/// coefficient path puts them: centred on rows clamped inside the rows held, for a
/// position's acceleration; shifted inward at the rows' ends, for a force's value.
fn interior(k: usize, seg: usize, origin: Origin) -> bool {
    k >= H && k + H < seg && origin.0 < LANES
}

impl Differentiator {
    /// Row `k`'s data-chosen fit with its bias bound, signed leading bias and unit
    /// C Cᵀ scaled to `dt`, from window moments (module docs): what
    /// [`Self::fit`] with `want_bias` gives there, with the derivatives and without
    /// coefficients. None when the row is not far enough inside the segment (every
    /// widest window centred: `H ≤ k`, `k + H < seg`), for a fixed window, or
    /// for a series of unknown origin (nothing can be kept).
    pub fn fit_central_bars(
        &mut self,
        origin: Origin,
        y: impl Fn(usize) -> f64,
        k: usize,
        seg: usize,
        dt: f64,
        sigma: f64,
    ) -> Option<(ChannelFit, [f64; 3], [[f64; 3]; 3])> {
        if self.fixed.is_some() || !interior(k, seg, origin) {
            return None;
        }
        let rungs = self.rungs;
        let c = self.centred.as_mut()?;
        let here_at = c.snapshot(origin, &y, k, H, seg);
        let here = c.kept_at(here_at);
        let s2 = 1.0 / (dt * dt);
        let y0 = here.y0;
        // The ICI rule, as `choose` walks it.
        let floor = sigma.max(ICI_RESOLUTION * y0.abs());
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut chosen = None;
        for (m, r) in rungs[..self.ladder.len()].iter().enumerate() {
            let a = acceleration(r, c.moments(here, m)) * s2;
            let sd = floor * r.norm2[r.len() / 2] * s2;
            lo = lo.max(a - ICI_GAMMA * sd);
            hi = hi.min(a + ICI_GAMMA * sd);
            if lo > hi {
                break;
            }
            chosen = Some(m);
        }
        let m = chosen?;
        let r = &rungs[m];
        let (n, order, h) = (r.len(), r.order(), r.len() / 2);
        let s = c.moments(here, m);
        let w = &r.moments;
        let v = [
            y0 + w[0][0] * s[0] + w[0][2] * s[2] + w[0][4] * s[4],
            (w[1][1] * s[1] + w[1][3] * s[3] + w[1][5] * s[5]) / dt,
            acceleration(r, s) * s2,
        ];
        // The bias bound of `bias_of` for a data-chosen rung: the pilot pair's
        // untested value at the window's ends and centre, the order-3 pair's too.
        let (bias, lead) = match partner_in(rungs, self.ladder.len(), m, seg) {
            None => ([0.0; 3], [0.0; 3]),
            Some(b) => {
                // The pilot pair's windows centred on the window's ends, clamped
                // inside the rows held (`bias_of`'s untested reading).
                let hp = h.max(rungs[b].len() / 2);
                let centred = |j: usize| j.clamp(hp, seg - 1 - hp);
                let end = |c: &mut Centred, j: usize| {
                    let j = centred(j);
                    if j == k {
                        here_at
                    } else {
                        c.snapshot(origin, &y, j, hp, seg)
                    }
                };
                let (first, last) = (end(c, k - h), end(c, k + h));
                let c = &*c;
                let ends = [c.kept_at(first), c.kept_at(here_at), c.kept_at(last)];
                let f = table_factors(r, h, order, dt);
                // dt^(p−1) for p = 3 and 5 by the products `powi` makes (the same
                // bits), once per row instead of twice per pilot.
                let d2 = dt * dt;
                let power = |p: usize| match p {
                    3 => d2,
                    5 => d2 * d2,
                    p => dt.powi(p as i32 - 1),
                };
                let beta = |m: usize| {
                    let r = &rungs[m];
                    r.beta[r.len() / 2] * power(r.order())
                };
                let acc = |snap: &Snapshot, m: usize| acceleration(&rungs[m], c.moments(snap, m)) * s2;
                let d = |snap: &Snapshot, a: usize, b: usize| acc(snap, a) - acc(snap, b);
                // Only the row's own pilot needs its significant part (the signed
                // bias); the bound reads the untested value at all three, which
                // needs neither the noise nor the test (`Pilot::raw_of`).
                let (beta_m, beta_b) = (beta(m), beta(b));
                let centre = Pilot::of(
                    d(ends[1], m, b),
                    beta_m,
                    beta_b,
                    if sigma > 0.0 { sigma * c.gain[m][b] * s2 } else { 0.0 },
                );
                let top = [ends[0], ends[2]].iter().fold(centre.raw, |x, snap| {
                    x.max(Pilot::raw_of(d(snap, m, b), beta_m, beta_b))
                });
                let at_row = centre.significant;
                let mut bias = f.bound.map(|x| x * BIAS_SAFETY * top);
                if order > 3 {
                    let (a3, b3) = (self.ladder.len(), self.ladder.len() + 1);
                    let (beta_a3, beta_b3) = (beta(a3), beta(b3));
                    let mut top4 = 0.0f64;
                    for snap in ends {
                        top4 = top4.max(Pilot::raw_of(d(snap, a3, b3), beta_a3, beta_b3));
                    }
                    for d in 0..3 {
                        bias[d] = bias[d].min(f.bound4[d] * BIAS_SAFETY * top4);
                    }
                }
                (bias, f.lead.map(|x| x * at_row))
            }
        };
        let s1 = 1.0 / dt;
        let scale = [1.0, s1, s2];
        let c = self.centred.as_ref()?;
        let cct = std::array::from_fn(|a| std::array::from_fn(|b| c.cct[m][a][b] * scale[a] * scale[b]));
        let fit = ChannelFit {
            start: k - h,
            len: n,
            rung: Some(m),
            bias,
            lead,
            uneven: false,
        };
        Some((fit, v, cct))
    }
}

impl Differentiator {
    /// [`Self::smooth`] at an interior row of a uniformly sampled segment, from the
    /// kept moments: the ICI rule on the value, the value and its gain, and the value
    /// bias from the rung and its partner at the window's centre and ends, each the
    /// same sum in the same order as `smooth`'s own moments, so the same bits. None
    /// where the row is not interior, or where `smooth` would fall back to the
    /// acceleration pilot's bound (no partner, or equal leading factors).
    pub(super) fn smooth_centred(
        &mut self,
        origin: Origin,
        y: &impl Fn(usize) -> f64,
        k: usize,
        seg: usize,
        sigma: f64,
        want_bias: bool,
    ) -> Option<ValueFit> {
        if self.fixed.is_some() || !interior(k, seg, origin) {
            return None;
        }
        let (rungs, ladder) = (self.rungs, self.ladder.len());
        let c = self.centred.as_mut()?;
        let here_at = c.snapshot(origin, y, k, H, seg);
        let here = c.kept_at(here_at);
        let y0 = here.y0;
        let (mut lo, mut hi) = (y0 - ICI_GAMMA * sigma, y0 + ICI_GAMMA * sigma);
        let mut chosen = None;
        for (m, r) in rungs[..ladder].iter().enumerate() {
            let v = centred_value(r, y0, c.moments(here, m));
            let sd = sigma * r.norm0[r.len() / 2];
            lo = lo.max(v - ICI_GAMMA * sd);
            hi = hi.min(v + ICI_GAMMA * sd);
            if lo > hi {
                break;
            }
            chosen = Some(m);
        }
        let Some(m) = chosen else {
            return Some(ValueFit::raw(y0));
        };
        let b = partner_in(rungs, ladder, m, seg)?;
        let (r, h) = (&rungs[m], rungs[m].len() / 2);
        let value = centred_value(r, y0, c.moments(here, m));
        let gain = r.norm0[h];
        // `value_bias`: both rungs' values at the window's centre and ends, each
        // window placed as the coefficient path places it (shifted inward at the last
        // row held) and read from the moments about its own centre.
        let mut worst = 0.0f64;
        for j in [k - h, k, (k + h).min(seg - 1)] {
            let (vm, lm) = placed_value(c, rungs, origin, y, j, m, seg);
            let (vb, lb) = placed_value(c, rungs, origin, y, j, b, seg);
            if !((lm - lb).abs() > 0.0) {
                return None;
            }
            worst = worst.max(((vm - vb) * lm / (lm - lb)).abs());
        }
        let bias = BIAS_SAFETY * worst;
        if !((sigma * gain).powi(2) + bias * bias < sigma * sigma) {
            return Some(ValueFit::raw(y0));
        }
        Some(ValueFit {
            value,
            gain,
            bias: if want_bias { bias } else { 0.0 },
            rung: Some(m),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::white;
    use super::super::{Series, LADDER, MAX_WINDOW};
    use super::*;
    use crate::estimate::savgol::covariance;

    /// A 1.6 m stroke with a 1 Hz, 2 cm ripple at 100 Hz, noise-free and noisy.
    fn signals() -> Vec<(f64, Vec<f64>)> {
        let n = 400usize;
        let clean: Vec<f64> = (0..n)
            .map(|j| {
                let t = j as f64 * 0.01;
                1.6 + 0.3 * (1.1 * t).sin() + 0.02 * (std::f64::consts::TAU * t).sin()
            })
            .collect();
        let noisy = |sigma: f64, seed: u64| -> Vec<f64> {
            clean.iter().zip(white(n, sigma, seed)).map(|(c, e)| c + e).collect()
        };
        vec![
            (0.0, clean.clone()),
            (1e-4, noisy(1e-4, 3)),
            (3e-7, noisy(3e-7, 11)),
            (1e-3, noisy(1e-3, 5)),
        ]
    }

    /// The rows an engine holds for row `k` of `n`: the whole series, or (as without
    /// and with the RTS smoother's look-ahead) half the widest window, or 96 rows,
    /// on either side. Returns (first row held, rows held).
    fn held(k: usize, n: usize, around: Option<usize>) -> (usize, usize) {
        match around {
            None => (0, n),
            Some(a) => {
                let base = k.saturating_sub(a);
                (base, (k + a + 1).min(n) - base)
            }
        }
    }

    /// The moment path gives the coefficient path's choice, values, covariance and
    /// bias bars (`fit` with `want_bias`, coefficients summed in sample order) to
    /// rounding, on every row where it applies, of a noise-free and three noisy
    /// series, with the rows held as the engine holds them.
    #[test]
    fn centred_bars_are_the_coefficient_fits() {
        let dt = 0.01;
        let mut fast = Differentiator::new(None).unwrap();
        let mut slow = Differentiator::new(None).unwrap();
        let mut out = vec![0.0; 3 * MAX_WINDOW];
        let (mut rows, mut biased) = (0, 0);
        for (series, (sigma, y)) in signals().into_iter().enumerate() {
            for (run, around) in [None, Some(H), Some(96)].into_iter().enumerate() {
                // Each series and run at log rows of its own (the kept moments are by log row).
                let row0 = 10_000 * (4 * series + run) as u64;
                for k in 0..y.len() {
                    let (base, seg) = held(k, y.len(), around);
                    let (kr, yf) = (k - base, |j: usize| y[base + j]);
                    let Some((f, v, cct)) = fast.fit_central_bars((1, row0 + base as u64), yf, kr, seg, dt, sigma)
                    else {
                        assert!(kr < H || kr + H >= seg, "row {k} not on the moment path");
                        continue;
                    };
                    let g = slow
                        .fit(None, |j| j as f64 * dt, yf, kr, seg, Some(dt), sigma, true, &mut out)
                        .unwrap();
                    let at = format!("σ {sigma}, rows held {around:?}, row {k}");
                    assert_eq!((f.start, f.len, f.rung), (g.start, g.len, g.rung), "{at}");
                    let c = |d: usize| &out[d * MAX_WINDOW..d * MAX_WINDOW + g.len];
                    for d in 0..3 {
                        let x: f64 = c(d).iter().enumerate().map(|(j, c)| c * yf(g.start + j)).sum();
                        let tol = 1e-9 * x.abs().max(1e-3);
                        assert!((x - v[d]).abs() <= tol, "{at}, d {d}: {x} vs {}", v[d]);
                    }
                    let want = covariance(c(0), c(1), c(2));
                    for (a, b) in (0..3).flat_map(|a| (0..3).map(move |b| (a, b))) {
                        let tol = 1e-12 * (want[a][a] * want[b][b]).abs().sqrt();
                        assert!((cct[a][b] - want[a][b]).abs() <= tol, "{at}, C Cᵀ ({a},{b})");
                    }
                    // The pilots' differences of nearby accelerations lose digits to the
                    // sums' rounding (1e-13 m/s² against differences down to 1e-9 m/s²
                    // without noise).
                    for d in 0..3 {
                        for (x, w) in [(f.bias[d], g.bias[d]), (f.lead[d], g.lead[d])] {
                            let tol = 1e-6 * w.abs() + 1e-12 * 10f64.powi(2 * d as i32);
                            assert!((x - w).abs() <= tol, "{at}, d {d}: {x} vs {w}");
                        }
                    }
                    rows += 1;
                    biased += usize::from(g.lead[2] != 0.0);
                }
            }
        }
        assert_eq!(
            rows,
            4 * 3 * (400 - 2 * H),
            "every row past the first and last half-window checked"
        );
        assert!(biased > 0, "some row had a significant pilot");
    }

    /// The smoothed forces of the moment path are `smooth`'s general path: the same
    /// choice and value, bit for bit, and the bias bound to rounding (a window shifted
    /// inward at the last row held is read from its centre's moments, not summed from
    /// its coefficient row), with the rows held as the engine holds them.
    #[test]
    fn centred_smoothing_is_the_general_path() {
        let mut fast = Differentiator::new(None).unwrap();
        let mut slow = Differentiator::new(None).unwrap();
        let n = 300usize;
        let (mut rows, mut smoothed, mut shifted) = (0, 0, 0);
        for (sigma, seed) in [(300.0, 1u64), (1000.0, 2), (1.0, 3)] {
            let noise = white(n, sigma, seed);
            let y: Vec<f64> = (0..n)
                .map(|j| 2e5 + 5e4 * (std::f64::consts::PI * j as f64 * 0.01).sin() + noise[j])
                .collect();
            for (run, around) in [None, Some(H), Some(96)].into_iter().enumerate() {
                let row0 = 10_000 * (4 * seed + run as u64);
                for k in 0..n {
                    let (base, seg) = held(k, n, around);
                    let kr = k - base;
                    let series = |origin| Series {
                        t: |j: usize| j as f64 * 0.01,
                        y: |j: usize| y[base + j],
                        seg,
                        dt: Some(0.01),
                        sigma,
                        origin,
                    };
                    let a = fast.smooth(&series(Some((3, row0 + base as u64))), kr, true).unwrap();
                    let b = slow.smooth(&series(None), kr, true).unwrap();
                    let at = format!("σ {sigma}, rows held {around:?}, row {k}");
                    assert_eq!((a.value, a.gain, a.rung), (b.value, b.gain, b.rung), "{at}");
                    // The rounding of a shifted window's value read from its centre's
                    // moments: the polynomial extrapolated to the window's end weighs
                    // the high moments up (measured: up to 1.05e-10 of the sample here,
                    // where the bias itself is 0.1–100 N).
                    let tol = 1e-9 * y[k].abs();
                    assert!((a.bias - b.bias).abs() <= tol, "{at}: {} vs {}", a.bias, b.bias);
                    if interior(kr, seg, (3, 0)) {
                        rows += 1;
                        smoothed += usize::from(a.rung.is_some());
                        shifted += usize::from(a.rung.is_some_and(|m| kr + LADDER[m].0 > seg));
                    }
                }
            }
        }
        assert!(
            rows > 0 && smoothed > rows / 2,
            "{smoothed} of {rows} rows on the moment path smoothed"
        );
        assert!(shifted > 0, "no row read a window shifted inward");
    }
}
