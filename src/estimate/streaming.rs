//! The real-time estimator: one sample in, at most one output out, no allocation
//! per sample.
//!
//! The window is a fixed ring of `N` samples (a const generic). Each push fits the
//! last `N` samples (the Savitzky–Golay fit of [`super::savgol`]) and evaluates the
//! fit at position `N − 1 − delay`: the output refers to the sample `delay` steps
//! back. `delay = 0` is the end-point fit (no delay; the noisiest and most biased
//! derivatives), `delay = (N − 1)/2` for odd `N` is the central fit of the offline
//! command (delay (N − 1)/2 samples, i.e. the same numbers as `linkgen estimate`
//! away from the ends). Until `N` samples have arrived `push` returns `None` (warmup).
//!
//! [`StreamingEstimator::new_auto`] (the recommended default) is the fixed-lag form of
//! the data-chosen bandwidth of [`super::bandwidth`]: per channel and sample, a ladder
//! window of at most `N` samples around the delayed sample, picked by the same rule as
//! the offline command, with the stated noise or a running estimate of it from the
//! sixth differences of the newest samples. [`StreamingEstimator::new`] fits all `N`.
//! With noise configured, [`StreamingEstimator::set_smooth_forces`] also smooths the
//! cylinder forces by the batch command's rule (`bandwidth::smooth`), inside the ring.
//!
//! Uniform sampling (within 1e-6 of the window's mean step) uses the coefficients
//! precomputed at construction, scaled by the step; otherwise the fit is made in
//! the actual times, in arrays sized at construction. A sample with a non-finite value or a
//! time not after the previous one is not taken into the window; `push` returns an
//! output for it with `bad_input:t` or `bad_input:non_finite` and no loads.

use crate::runtime::{DriveMotion, Estimate, Variant};

use super::bandwidth::{smooth_forces, Differentiator};
use super::despike::{Gated, SpikeGate, GATE_LAG};
use super::eval::{evaluate, Conditioning, InputCovariance, LoadScale, Status, Strokes};
use super::pipeline::{NoiseSd, UNIFORM_TOL};
use super::savgol::{covariance, uniform_step};
use super::EstimateError;

/// One sample of the sensors, SI units: t (s), s_v, l_lift, l_tilt (m), cylinder
/// forces (N, positive extends; see [`super::Areas::force`] for pressures), φ0 and
/// φ_R (rad). `repr(C)`: the C ABI passes it as it is (`LinkgenSample`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    pub t: f64,
    pub s_v: f64,
    pub l_lift: f64,
    pub l_tilt: f64,
    pub f_lift: f64,
    pub f_tilt: f64,
    pub phi0: f64,
    pub phi_r: f64,
}

/// The loads at time `t` (the sample `delay` steps before the newest one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub t: f64,
    pub status: Status,
    pub estimate: Option<Estimate>,
    /// 1σ of (F_vehicle, F_buck,x0, F_buck,y0, 3M_buck), when noise is configured.
    pub sd: Option<[f64; 4]>,
    /// The filtered drive motion the loads come from.
    pub motion: DriveMotion,
    /// Conditioning figure κ (see [`super::eval::conditioning`]); NaN without loads.
    pub cond: f64,
}

/// Filter settings of a [`StreamingEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamingConfig {
    /// Polynomial order, 2 or 3 (the fixed window of [`StreamingEstimator::new`];
    /// `new_auto` walks the batch command's ladder, of order 5 and 3).
    pub order: usize,
    /// Output delay in samples, 0..N.
    pub delay: usize,
    /// Per-sample white noise 1σ (channel: s_v, l_lift, l_tilt); None: no σ.
    pub noise: Option<NoiseSd>,
}

/// Samples of the running noise estimate before it is used by the ladder.
const NOISE_WARMUP: u64 = 64;

/// Sample-by-sample Phi_d2 with a causal Savitzky–Golay differentiator over at most `N` samples.
pub struct StreamingEstimator<'v, const N: usize> {
    variant: &'v dyn Variant,
    strokes: Strokes,
    cfg: StreamingConfig,
    conditioning: Conditioning,
    /// The run's load scale for the σ share limit (kept across `reset`).
    scale: LoadScale,
    diff: Differentiator,
    auto: bool,
    ring: [Sample; N],
    count: usize,
    head: usize,
    c: Vec<f64>,
    last_t: f64,
    /// Running mean of |Δ⁶y| per channel and its sample count (noise estimate).
    d6: [f64; 3],
    d6_n: u64,
    /// The spike test in front of the ring ([`Self::set_despike`]), and the time of
    /// the last sample it took.
    gate: Option<SpikeGate<Sample>>,
    gate_t: f64,
    /// Smooth the forces with the data-chosen window ([`Self::set_smooth_forces`]).
    smooth: bool,
}

impl<'v, const N: usize> StreamingEstimator<'v, N> {
    /// A fixed window of all `N` samples and `cfg.order`; fails when `N` cannot carry
    /// the fit or `delay ≥ N`.
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, cfg: StreamingConfig) -> Result<Self, EstimateError> {
        Self::build(variant, strokes, cfg, false)
    }

    /// The data-chosen window (ladder windows of at most `N` samples, order 3) around
    /// the sample `cfg.delay` back; `cfg.order` is ignored. Noise: `cfg.noise` when
    /// given (then with σ), else a running estimate from the samples.
    pub fn new_auto(variant: &'v dyn Variant, strokes: Strokes, cfg: StreamingConfig) -> Result<Self, EstimateError> {
        Self::build(variant, strokes, cfg, true)
    }

    fn build(
        variant: &'v dyn Variant,
        strokes: Strokes,
        cfg: StreamingConfig,
        auto: bool,
    ) -> Result<Self, EstimateError> {
        if cfg.delay >= N {
            return Err(EstimateError::Args(format!(
                "delay {} must be below the window {N}",
                cfg.delay
            )));
        }
        if auto && N < 5 {
            return Err(EstimateError::Args(format!(
                "a ring of {N} samples is below the narrowest window (5)"
            )));
        }
        let diff = Differentiator::new((!auto).then_some((N, cfg.order))).ok_or_else(|| {
            EstimateError::Args(format!(
                "a window of {N} samples cannot carry an order-{} fit",
                cfg.order
            ))
        })?;
        let c = vec![0.0; 3 * diff.max_window()];
        Ok(StreamingEstimator {
            variant,
            strokes,
            cfg,
            conditioning: Conditioning::default(),
            scale: LoadScale::default(),
            diff,
            auto,
            ring: [Sample::default(); N],
            count: 0,
            head: 0,
            c,
            last_t: f64::NEG_INFINITY,
            d6: [0.0; 3],
            d6_n: 0,
            gate: None,
            gate_t: f64::NEG_INFINITY,
            smooth: false,
        })
    }

    /// Sets the thresholds of the `ill_conditioned` status (default: κ ≤ 4 and, with
    /// noise configured, 1σ ≤ 1.5 % of the load scale; see [`Conditioning`]).
    pub fn set_conditioning(&mut self, c: Conditioning) {
        self.conditioning = c;
    }

    /// Puts the batch command's spike test in front of the window (or takes it out):
    /// a one-sample spike or dropout in s_v, a length or a force gets an output with
    /// `bad_input:spike_<channel>` and is left out of every fit, as in `estimate`. The
    /// test needs four samples after the one it judges, so the outputs lag
    /// [`GATE_LAG`] more samples ([`Self::delay`] counts them). Forgets the window.
    pub fn set_despike(&mut self, on: bool) {
        self.gate = on.then(SpikeGate::default);
        self.reset();
    }

    /// The output delay in samples (with the spike test, [`GATE_LAG`] more).
    pub fn delay(&self) -> usize {
        self.cfg.delay + if self.gate.is_some() { GATE_LAG } else { 0 }
    }

    /// Smooths the cylinder forces as `linkgen estimate` does by default (off by
    /// default here): the data-chosen window ([`Self::new_auto`]) with the configured
    /// force noise, each force raw wherever smoothing would not narrow its error bar,
    /// the smoothed value's noise gain and bias bound in the σ. Without noise
    /// configured, or with a fixed window, the forces stay raw (as in the batch, where
    /// `--window` keeps them raw).
    pub fn set_smooth_forces(&mut self, on: bool) {
        self.smooth = on;
    }

    /// Forgets every sample (e.g. after a gap in the data).
    pub fn reset(&mut self) {
        self.count = 0;
        self.head = 0;
        self.last_t = f64::NEG_INFINITY;
        self.gate_t = f64::NEG_INFINITY;
        if let Some(g) = self.gate.as_mut() {
            g.reset();
        }
    }

    #[inline]
    fn at(&self, j: usize) -> &Sample {
        // Oldest first once full.
        &self.ring[(self.head + j) % N]
    }

    /// Updates the running |Δ⁶y| means with the newest seven samples.
    fn track_noise(&mut self) {
        if self.count < 7 {
            return;
        }
        const W: [f64; 7] = [1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0];
        let times = (0..7).map(|j| self.at(self.count - 7 + j).t);
        // Uneven times (jitter, or a spike left out of the window): the sixth divided
        // difference in actual time, scaled to Δ⁶y's white-noise gain (‖W‖ = √924).
        let weights = match uniform_step(times.clone(), UNIFORM_TOL) {
            Some(_) => W,
            None => {
                let t: [f64; 7] = std::array::from_fn(|j| self.at(self.count - 7 + j).t);
                let u = |j: usize| (t[j] - t[3]) / (t[6] - t[0]);
                let w: [f64; 7] =
                    std::array::from_fn(|j| 1.0 / (0..7).filter(|&i| i != j).map(|i| u(j) - u(i)).product::<f64>());
                let g = w.iter().map(|x| x * x).sum::<f64>().sqrt();
                w.map(|x| x * 924f64.sqrt() / g)
            }
        };
        self.d6_n += 1;
        let w = 1.0 / (self.d6_n.min(1024) as f64);
        for c in 0..3 {
            let d: f64 = (0..7)
                .map(|j| {
                    let s = self.at(self.count - 7 + j);
                    weights[j] * [s.s_v, s.l_lift, s.l_tilt][c]
                })
                .sum();
            self.d6[c] += w * (d.abs() - self.d6[c]);
        }
    }

    /// Checks `s` and puts it into the ring (the oldest sample drops out once full).
    fn take(&mut self, s: &Sample) -> Result<(), Status> {
        check(s, self.last_t)?;
        self.last_t = s.t;
        if self.count == N {
            self.head = (self.head + 1) % N;
        } else {
            self.count += 1;
        }
        let newest = (self.head + self.count - 1) % N;
        self.ring[newest] = *s;
        if self.auto && self.cfg.noise.is_none() {
            self.track_noise();
        }
        Ok(())
    }

    /// The drive motion at ring position `i` from each channel's fit over the full
    /// ring, and (with noise configured) the channels' covariance and bias bounds.
    fn filtered_motion(&mut self, i: usize) -> Result<(DriveMotion, InputCovariance), Status> {
        let dt = uniform_step((0..N).map(|j| self.at(j).t), UNIFORM_TOL);
        let noise = self.cfg.noise;
        // Mean |x| of white noise is σ √(2/π); Δ⁶ has variance 924 σ².
        let running = |d: f64| d * (std::f64::consts::PI / 2.0).sqrt() / 924f64.sqrt();
        let mut m = DriveMotion::default();
        let mut cov = InputCovariance::default();
        let width = self.diff.max_window();
        for c in 0..3 {
            let sigma = match noise {
                Some(n) => n.channel[c],
                None if self.d6_n >= NOISE_WARMUP => running(self.d6[c]),
                None => 0.0,
            };
            let (ring, head) = (&self.ring, self.head);
            let y = |j: usize| {
                let x = &ring[(head + j) % N];
                [x.s_v, x.l_lift, x.l_tilt][c]
            };
            let t = |j: usize| ring[(head + j) % N].t;
            let Some(fit) = self.diff.fit(None, t, y, i, N, dt, sigma, noise.is_some(), &mut self.c) else {
                return Err(Status::BadInput("too_few_rows"));
            };
            let (c0, rest) = self.c.split_at(width);
            let (c1, c2) = rest.split_at(width);
            let (c0, c1, c2) = (&c0[..fit.len], &c1[..fit.len], &c2[..fit.len]);
            for j in 0..fit.len {
                let v = y(fit.start + j);
                m.q[c] += c0[j] * v;
                m.qd[c] += c1[j] * v;
                m.qdd[c] += c2[j] * v;
            }
            if noise.is_some() {
                let cct = covariance(c0, c1, c2);
                let v = sigma * sigma;
                for a in 0..3 {
                    for b in 0..3 {
                        cov.channel[c][a][b] = v * cct[a][b];
                    }
                }
                cov.bias[c] = fit.bias;
            }
        }
        Ok((m, cov))
    }

    /// Takes one sample; returns the loads [`Self::delay`] samples back once the window
    /// is full.
    pub fn push(&mut self, s: &Sample) -> Option<Output> {
        let s = &match self.gate.as_mut() {
            None => *s,
            Some(gate) => {
                if let Err(status) = check(s, self.gate_t) {
                    return Some(bad_output(s.t, status));
                }
                self.gate_t = s.t;
                match gate.push(s.t, [s.s_v, s.l_lift, s.l_tilt, s.f_lift, s.f_tilt], *s)? {
                    Gated::Clean(x) => x,
                    Gated::Spike(x, status) => return Some(bad_output(x.t, status)),
                }
            }
        };
        if let Err(status) = self.take(s) {
            return Some(bad_output(s.t, status));
        }
        if self.count < N {
            return None;
        }
        let i = N - 1 - self.cfg.delay;
        let row = *self.at(i);
        let (m, mut cov) = match self.filtered_motion(i) {
            Ok(x) => x,
            Err(status) => return Some(bad_output(s.t, status)),
        };
        let noise = self.cfg.noise;
        let mut forces = [row.f_lift, row.f_tilt];
        let mut gain = [1.0; 2];
        let mut force_bias = [0.0; 2];
        if let Some(n) = noise.filter(|_| self.smooth && self.auto) {
            let dt = uniform_step((0..N).map(|j| self.at(j).t), UNIFORM_TOL);
            let (ring, head) = (&self.ring, self.head);
            let t = |j: usize| ring[(head + j) % N].t;
            let f = |j: usize, i: usize| {
                let x = &ring[(head + j) % N];
                [x.f_lift, x.f_tilt][i]
            };
            // None (a window that cannot be fitted): the raw forces, as in the batch.
            if let Some(v) = smooth_forces(&mut self.diff, t, f, i, N, dt, n.force, true, None) {
                forces = v.map(|v| v.value);
                gain = v.map(|v| v.gain);
                force_bias = v.map(|v| v.bias);
            }
        }
        let cov = noise.map(|n| {
            cov.force = std::array::from_fn(|k| (n.force[k] * gain[k]).powi(2));
            cov.force_bias = force_bias;
            cov.phi0 = n.phi0 * n.phi0;
            cov
        });
        let e = evaluate(
            self.variant,
            &self.strokes,
            &m,
            forces,
            row.phi_r,
            row.phi0,
            cov.as_ref(),
            &Conditioning {
                scale: self.scale.peak,
                ..self.conditioning
            },
        );
        self.scale.update(&e);
        Some(Output {
            t: row.t,
            status: e.status,
            estimate: e.estimate,
            sd: e.sd,
            motion: m,
            cond: e.cond,
        })
    }
}

/// `bad_input:non_finite` for a non-finite value, `bad_input:t` for a time not after `last_t`.
fn check(s: &Sample, last_t: f64) -> Result<(), Status> {
    let vals = [s.t, s.s_v, s.l_lift, s.l_tilt, s.f_lift, s.f_tilt, s.phi0, s.phi_r];
    if !vals.iter().all(|x| x.is_finite()) {
        return Err(Status::BadInput("non_finite"));
    }
    if !(s.t > last_t) {
        return Err(Status::BadInput("t"));
    }
    Ok(())
}

/// The output for a sample that gave no loads (`status` says why).
fn bad_output(t: f64, status: Status) -> Output {
    Output {
        t,
        status,
        estimate: None,
        sd: None,
        motion: DriveMotion::default(),
        cond: f64::NAN,
    }
}
