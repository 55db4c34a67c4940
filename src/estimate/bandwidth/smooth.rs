//! The value of a raw channel (a cylinder force, from the chamber pressures) smoothed
//! by the same data-chosen Savitzky–Golay ladder as the positions, with its noise gain
//! and its bias bound.
//!
//! - **The rule** is the ladder's intersection of confidence intervals, on the value
//!   instead of the acceleration: the raw sample y_k ± Γσ first, then each rung's
//!   fitted value ŷ_m ± Γ σ ‖c_0,m‖, narrowest first. A rung is taken only while its
//!   interval still meets every narrower one's, so a noise-free channel (σ = 0) keeps
//!   its raw samples exactly, and a noisy, slowly varying force gets a wide window.
//! - **The σ** of the smoothed value is σ ‖c_0‖ (σ for the raw sample); its bias bound
//!   is the rung's Σ_j |c_0[j]| |τ_j|⁴ / 4! times the pilot's max|y''''| (the same
//!   pilot as the positions', see the parent module), 0 for the raw sample.
//! - A force is linear in the pressures (A_head p_head − A_rod p_rod), so smoothing the
//!   force smooths each pressure with the same window.

use super::{add_pair, moments, place, Differentiator, Origin, Placed, Series, BIAS_SAFETY, ICI_GAMMA, POWERS};

/// One smoothed sample of a raw channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ValueFit {
    pub value: f64,
    /// ‖c_0‖: the value's noise 1σ per unit sample σ (1 for the raw sample).
    pub gain: f64,
    /// Bias bound of the value (0 for the raw sample, or when not asked for).
    pub bias: f64,
    /// The ladder rung used; None: the raw sample.
    pub rung: Option<usize>,
}

impl ValueFit {
    pub(super) fn raw(value: f64) -> Self {
        ValueFit {
            value,
            gain: 1.0,
            bias: 0.0,
            rung: None,
        }
    }
}

/// Whether a smoothed value's bias bound takes the pilot's untested value (as the
/// positions' data-chosen rungs do) rather than its significant part. Measured on the
/// default loader's 1 Hz ripple at 100 Hz with 0.5 bar on the pressures alone: the
/// significant part covered 80.5 % of ok rows at 2σ, the untested value 100 %.
const UNTESTED_PILOT: bool = true;

impl Differentiator {
    /// The value of row `k` of the series (its noise 1σ `s.sigma`) smoothed by the
    /// data-chosen rung. `want_bias`: report the bias bound (it is
    /// always computed: the raw sample is kept wherever the smoothed value's error bar,
    /// noise and bias bound together, would not be narrower than the raw σ, so that
    /// the values do not depend on whether σ is asked for). None when a candidate
    /// cannot be fitted (clustered times). A fixed-window differentiator, or σ = 0,
    /// keeps the raw sample.
    pub(super) fn smooth(
        &mut self,
        series: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
        k: usize,
        want_bias: bool,
    ) -> Option<ValueFit> {
        let (seg, dt, sigma) = (series.seg, series.dt, series.sigma);
        self.cands.clear();
        self.values.clear();
        if self.fixed.is_some() || !(sigma > 0.0) {
            return Some(ValueFit::raw((series.y)(k)));
        }
        if let (Some(_), Some(o)) = (dt, series.origin) {
            if let Some(v) = self.smooth_centred(o, &series.y, k, seg, sigma, want_bias) {
                return Some(v);
            }
        }
        let Some(m) = self.choose_value(series, k)? else {
            return Some(ValueFit::raw((series.y)(k)));
        };
        let (n, order) = self.ladder[m];
        let (start, i) = place(k, n, seg);
        let mut out = std::mem::take(&mut self.value_out);
        // At uniform spacing nothing reads the coefficients (the value is the ladder's
        // candidate, the gain the table's ‖c_0‖), so only the table's factors are taken.
        let fitted = match dt {
            Some(dt) => Some(super::table_factors(&self.rungs[m], i, order, dt)),
            None => self.coefficients(&series.t, Some(m), n, order, start, i, dt, &mut out),
        };
        let result = fitted.and_then(|factors| {
            let c0 = &out[..n];
            // At uniform spacing c_0 is the table's row, so the ladder's candidate is
            // this very sum (kept in `values`), and its gain is the rung's `norm0`
            // (summed as here, so the same bits).
            let (value, gain): (f64, f64) = match dt {
                Some(_) => (self.value_candidate(series, k, m)?.0, self.rungs[m].norm0[i]),
                None => (
                    (0..n).map(|j| c0[j] * (series.y)(start + j)).sum(),
                    c0.iter().map(|c| c * c).sum::<f64>().sqrt(),
                ),
            };
            let bias = match self.value_bias(series, k, m)? {
                Some(b) => b,
                None => {
                    let win = Placed { start, i, n, order };
                    self.bias_of(series, k, Some(m), &win, &factors, UNTESTED_PILOT)?.0[0]
                }
            };
            // Smoothing only where it narrows the error bar: the raw sample's is σ
            // (compared squared: `hypot` was 6 % of the filter thread's samples).
            if !((sigma * gain).powi(2) + bias * bias < sigma * sigma) {
                return Some(ValueFit::raw((series.y)(k)));
            }
            Some(ValueFit {
                value,
                gain,
                bias: if want_bias { bias } else { 0.0 },
                rung: Some(m),
            })
        });
        self.value_out = out;
        result
    }

    /// The ICI rule on the value: the raw sample's interval first, then the ladder's
    /// rungs. Some(None): the raw sample; None: a candidate cannot be fitted.
    /// A centred rung's candidate comes from the window moments grown pair by pair
    /// as the rungs widen ([`add_pair`], as the positions' `fit_central` grows
    /// them), the same sums in the same order as [`moments`] makes afresh in
    /// [`Self::value_candidate`], so the same bits (and kept as its).
    fn choose_value(
        &mut self,
        s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
        k: usize,
    ) -> Option<Option<usize>> {
        let (y, sigma) = ((s.y)(k), s.sigma);
        let (mut lo, mut hi) = (y - ICI_GAMMA * sigma, y + ICI_GAMMA * sigma);
        let mut chosen = None;
        let (mut sums, mut h) = ([0.0f64; 6], 0usize);
        for (m, &(n, _)) in self.ladder.iter().enumerate() {
            if n > s.seg {
                continue;
            }
            let hm = n / 2;
            let grown = s.dt.is_some() && hm >= h && centred(k, n, s.seg);
            let (v, sd) = if grown {
                while h < hm {
                    h += 1;
                    add_pair(&mut sums, (s.y)(k + h) - y, (s.y)(k - h) - y, &POWERS[h]);
                }
                {
                    let v = centred_value(&self.rungs[m], y, &sums);
                    keep_value(&mut self.values, &mut self.value_sums, &self.rungs, s, k, m, || v)
                }
            } else {
                self.value_candidate(s, k, m)?
            };
            lo = lo.max(v - ICI_GAMMA * sd);
            hi = hi.min(v + ICI_GAMMA * sd);
            if lo > hi {
                break;
            }
            chosen = Some(m);
        }
        Some(chosen)
    }

    /// The bias bound of rung `m`'s value at row `k` from the values themselves
    /// (uniform times; Some(None) otherwise, or without a pilot partner). To leading
    /// order a value's bias is β₀ y^(p+1) with β₀ = Σ_j c_0[j] τ_j^(p+1)/(p+1)!, so
    /// the difference of rung m's value and its partner b's, D = (β₀,m − β₀,b) y^(p+1)
    /// plus noise, gives the bias of m as D β₀,m / (β₀,m − β₀,b). Untested (D's
    /// noise left in, as for a data-chosen rung's acceleration), the largest over the
    /// window's centre and ends, times [`BIAS_SAFETY`]. The absolute-value bound of
    /// the parent module (Σ_j |c_0[j]| |τ_j|^(p+1) from the acceleration pilot) is
    /// valid too but wider than the raw sample's σ on most noisy rows, which would
    /// leave smoothing nothing to gain.
    fn value_bias(
        &mut self,
        s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
        k: usize,
        m: usize,
    ) -> Option<Option<f64>> {
        let Some(b) = self.partner(m, s.seg).filter(|_| s.dt.is_some()) else {
            return Some(None);
        };
        let h = self.rungs[m].len() / 2;
        let mut worst = 0.0f64;
        for j in [k.saturating_sub(h), k, (k + h).min(s.seg - 1)] {
            let lead = |r: usize| {
                let rung = &self.rungs[r];
                rung.lead[place(j, rung.len(), s.seg).1][0]
            };
            let (lm, lb) = (lead(m), lead(b));
            if !((lm - lb).abs() > 0.0) {
                return Some(None);
            }
            let (vm, _) = self.value_candidate(s, j, m)?;
            let (vb, _) = self.value_candidate(s, j, b)?;
            worst = worst.max(((vm - vb) * lm / (lm - lb)).abs());
        }
        Some(Some(BIAS_SAFETY * worst))
    }

    /// Rung `m`'s fitted value at row `k` and its noise 1σ.
    fn value_candidate(
        &mut self,
        s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
        k: usize,
        m: usize,
    ) -> Option<(f64, f64)> {
        let n = self.rungs[m].len();
        // A series kept across rows finds its values in the kept sums instead.
        if s.dt.is_some() && !super::kept(s.origin) {
            if let Some((_, vs)) = self.values.iter().find(|(key, _)| *key == (k, m)) {
                return Some(*vs);
            }
        }
        let Some(_) = s.dt else {
            // The uneven fit leaves c_0, c_1, c_2 of rung m in the scratch.
            let c = self.candidate(s, k, m)?;
            let base = 3 * self.tau.len() * m;
            let c0 = &self.scratch[base..base + n];
            let v = (0..n).map(|j| c0[j] * (s.y)(c.start + j)).sum::<f64>();
            return Some((v, s.sigma * c0.iter().map(|c| c * c).sum::<f64>().sqrt()));
        };
        let rung = &self.rungs[m];
        Some(if centred(k, n, s.seg) {
            // A centred window from its even moments ([`centred_value`]), a one-sided
            // one by its table row.
            let value = || centred_value(rung, (s.y)(k), &moments(&s.y, k, n / 2));
            keep_value(&mut self.values, &mut self.value_sums, &self.rungs, s, k, m, value)
        } else {
            let (start, i) = place(k, n, s.seg);
            let c0 = rung.table.rows(i).0;
            let sum = || super::dot(&c0[..n], &s.y, start);
            keep_value(&mut self.values, &mut self.value_sums, &self.rungs, s, k, m, sum)
        })
    }
}

/// Rung `m`'s uniformly spaced value `v()` at row `k` with its noise 1σ, kept across
/// rows ([`super::kept_sum`]: a value summed before for the same samples is returned
/// instead of calling `v`, the same bits), or for the row ([`Differentiator::values`])
/// when the series has no origin.
fn keep_value(
    values: &mut Vec<((usize, usize), (f64, f64))>,
    sums: &mut Vec<Option<(super::SumKey, f64)>>,
    rungs: &[super::Rung],
    s: &Series<impl Fn(usize) -> f64, impl Fn(usize) -> f64>,
    k: usize,
    m: usize,
    v: impl FnOnce() -> f64,
) -> (f64, f64) {
    let (start, i) = place(k, rungs[m].len(), s.seg);
    let v = super::kept_sum(sums, rungs.len(), s.origin, m, start, i, 0, v);
    let vs = (v, s.sigma * rungs[m].norm0[i]);
    if !super::kept(s.origin) && !values.iter().any(|(key, _)| *key == (k, m)) && values.len() < super::CANDS {
        values.push(((k, m), vs));
    }
    vs
}

/// Whether an `n`-sample window at row `k` of a segment of `seg` rows is centred on it.
fn centred(k: usize, n: usize, seg: usize) -> bool {
    k >= n / 2 && k + n / 2 < seg
}

/// A centred rung's fitted value at unit spacing from the window moments about the
/// centre sample `y0` (the rung's moment weights, as the positions' fits use them;
/// a value reads only the even moments).
pub(super) fn centred_value(r: &super::Rung, y0: f64, s: &[f64; 6]) -> f64 {
    let w = &r.moments[0];
    y0 + w[0] * s[0] + w[2] * s[2] + w[4] * s[4]
}

/// Both cylinder forces of row `kr` smoothed by the data-chosen rung (module docs); `f(j, i)` gives
/// row j's force i (one value, not the pair: indexing a returned pair by a run-time `i`
/// went through a copy on the stack in every term of the window sums). None when either
/// cannot be fitted (the raw forces are then used).
#[allow(clippy::too_many_arguments)]
pub fn smooth_forces(
    diff: &mut Differentiator,
    t: impl Fn(usize) -> f64,
    f: impl Fn(usize, usize) -> f64,
    kr: usize,
    seg: usize,
    dt: Option<f64>,
    sigma: [f64; 2],
    want_bias: bool,
    origin: Option<[Origin; 2]>,
) -> Option<[ValueFit; 2]> {
    let f = &f;
    let channel = |i: usize| Series {
        t: &t,
        y: move |j: usize| f(j, i),
        seg,
        dt,
        sigma: sigma[i],
        origin: origin.map(|o| o[i]),
    };
    let lift = diff.smooth(&channel(0), kr, want_bias)?;
    let tilt = diff.smooth(&channel(1), kr, want_bias)?;
    Some([lift, tilt])
}

#[cfg(test)]
mod tests {
    use super::super::tests::white;
    use super::*;

    #[test]
    fn noise_free_samples_stay_raw() {
        let mut d = Differentiator::new(None).unwrap();
        let y = |j: usize| 4e4 + 1e4 * (0.03 * j as f64).sin();
        for k in [0usize, 30, 99] {
            let s = Series {
                t: |j: usize| j as f64 * 0.01,
                y,
                seg: 100,
                dt: Some(0.01),
                sigma: 0.0,
                origin: None,
            };
            let v = d.smooth(&s, k, true).unwrap();
            assert_eq!(v, ValueFit::raw(y(k)));
        }
    }

    /// A centred rung's value from the window moments is the table row's c_0·y to
    /// rounding, on every rung, with and without the kept sums, and the ICI walk's
    /// grown moments give the same bits as the moments made afresh.
    #[test]
    fn centred_values_from_moments_are_the_table_fits() {
        let n = 200usize;
        let noise = white(n, 300.0, 7);
        let y = |j: usize| 4e4 + 1e4 * (0.05 * j as f64).sin() + noise[j];
        for origin in [None, Some((3, 1000u64))] {
            let mut d = Differentiator::new(None).unwrap();
            let s = Series {
                t: |j: usize| j as f64 * 0.01,
                y,
                seg: n,
                dt: Some(0.01),
                sigma: 300.0,
                origin,
            };
            let k = 100;
            for m in 0..d.ladder.len() {
                let r = &d.rungs[m];
                let (start, i) = place(k, r.len(), n);
                assert_eq!(i, r.len() / 2);
                let table: f64 = r.table.rows(i).0.iter().enumerate().map(|(j, c)| c * y(start + j)).sum();
                let (v, sd) = d.value_candidate(&s, k, m).unwrap();
                assert!((v - table).abs() <= 1e-12 * table.abs(), "rung {m}: {v} vs {table}");
                assert_eq!(sd, 300.0 * d.rungs[m].norm0[i]);
            }
            // The walk's values (kept, or listed for the row) against afresh ones.
            let mut fresh = Differentiator::new(None).unwrap();
            d.values.clear();
            let _ = d.choose_value(&s, k).unwrap();
            for m in 0..d.ladder.len() {
                let walked = d.value_candidate(&s, k, m).unwrap();
                fresh.values.clear();
                assert_eq!(walked, fresh.value_candidate(&s, k, m).unwrap(), "rung {m}");
            }
        }
    }

    /// A slowly varying force under white noise: the smoothed value's error against
    /// the truth is within 2σ (σ = noise gain and bias bound) in ≥ 95 % of rows, and
    /// its spread is well below the raw noise with uniform times (measured: rms 0.28 of
    /// the raw σ). With uneven times the wider absolute-value bound keeps most rows raw
    /// (measured: rms 0.54), so there it is only held to no worse than raw.
    #[test]
    fn noisy_force_is_smoothed_and_its_sigma_covers_the_error() {
        let mut d = Differentiator::new(None).unwrap();
        let (n, sigma) = (1500usize, 2400.0);
        let noise = white(n, sigma, 2023);
        for uneven in [false, true] {
            let t = |j: usize| j as f64 * 0.01 + if uneven { 0.003 * (j as f64 * 1.7).sin() } else { 0.0 };
            let truth =
                |j: usize| 4e4 + 1e4 * (std::f64::consts::PI * t(j)).sin() + 3e3 * (std::f64::consts::TAU * t(j)).sin();
            let y = |j: usize| truth(j) + noise[j];
            let s = Series {
                t: &t,
                y: &y,
                seg: n,
                dt: (!uneven).then_some(0.01),
                sigma,
                origin: None,
            };
            let (mut covered, mut sq) = (0usize, 0.0);
            for k in 0..n {
                let v = d.smooth(&s, k, true).unwrap();
                let e = v.value - truth(k);
                let s = (sigma * v.gain).hypot(v.bias);
                covered += usize::from(e.abs() <= 2.0 * s);
                sq += e * e;
            }
            let rms = (sq / n as f64).sqrt();
            eprintln!("uneven {uneven}: rms error {rms:.0} N (raw noise {sigma} N), {covered} of {n} within 2σ");
            assert!(rms < if uneven { 1.0 } else { 0.5 } * sigma, "rms {rms}");
            assert!(covered * 100 >= 95 * n, "{covered} of {n}");
        }
    }
}
