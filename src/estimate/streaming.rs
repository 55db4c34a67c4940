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
//! Uniform sampling (within 1e-6 of the window's mean step) uses the coefficients
//! precomputed at construction, scaled by the step; otherwise the fit is made in
//! the actual times, in fixed-size arrays. A sample with a non-finite value or a
//! time not after the previous one is not taken into the window; `push` returns an
//! output for it with `bad_input:t` or `bad_input:non_finite` and no loads.

use crate::runtime::{DriveMotion, Estimate, Variant};

use super::eval::{evaluate, InputCovariance, Status, Strokes};
use super::pipeline::{NoiseSd, UNIFORM_TOL};
use super::savgol::{covariance, fit_coefficients, scale_cct, uniform_step, UniformTable};
use super::EstimateError;

/// One sample of the sensors, SI units: t (s), s_v, l_lift, l_tilt (m), cylinder
/// forces (N, positive extends; see [`super::Areas::force`] for pressures), φ0 and
/// φ_R (rad).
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
}

/// Filter settings of a [`StreamingEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamingConfig {
    /// Polynomial order, 2 or 3.
    pub order: usize,
    /// Output delay in samples, 0..N.
    pub delay: usize,
    /// Per-sample white noise 1σ (channel: s_v, l_lift, l_tilt); None: no σ.
    pub noise: Option<NoiseSd>,
}

/// Sample-by-sample Phi_d2 with a causal Savitzky–Golay differentiator over `N` samples.
pub struct StreamingEstimator<'v, const N: usize> {
    variant: &'v dyn Variant,
    strokes: Strokes,
    cfg: StreamingConfig,
    ring: [Sample; N],
    count: usize,
    head: usize,
    unit: [[f64; N]; 3],
    unit_cct: [[f64; 3]; 3],
    tau: [f64; N],
    c: [[f64; N]; 3],
    last_t: f64,
}

impl<'v, const N: usize> StreamingEstimator<'v, N> {
    /// Precomputes the unit-spaced coefficients; fails when `N` cannot carry the
    /// fit or `delay ≥ N`.
    pub fn new(variant: &'v dyn Variant, strokes: Strokes, cfg: StreamingConfig) -> Result<Self, EstimateError> {
        if cfg.delay >= N {
            return Err(EstimateError::Args(format!(
                "delay {} must be below the window {N}",
                cfg.delay
            )));
        }
        let table = UniformTable::new(N, cfg.order).ok_or_else(|| {
            EstimateError::Args(format!(
                "a window of {N} samples cannot carry an order-{} fit",
                cfg.order
            ))
        })?;
        let i = N - 1 - cfg.delay;
        let (u0, u1, u2) = table.rows(i);
        let mut unit = [[0.0; N]; 3];
        unit[0].copy_from_slice(u0);
        unit[1].copy_from_slice(u1);
        unit[2].copy_from_slice(u2);
        Ok(StreamingEstimator {
            variant,
            strokes,
            cfg,
            ring: [Sample::default(); N],
            count: 0,
            head: 0,
            unit,
            unit_cct: *table.cct(i),
            tau: [0.0; N],
            c: [[0.0; N]; 3],
            last_t: f64::NEG_INFINITY,
        })
    }

    /// The output delay in samples.
    pub fn delay(&self) -> usize {
        self.cfg.delay
    }

    /// Forgets every sample (e.g. after a gap in the data).
    pub fn reset(&mut self) {
        self.count = 0;
        self.head = 0;
        self.last_t = f64::NEG_INFINITY;
    }

    #[inline]
    fn at(&self, j: usize) -> &Sample {
        // Oldest first once full.
        &self.ring[(self.head + j) % N]
    }

    /// Takes one sample; returns the loads `delay` samples back once the window is full.
    pub fn push(&mut self, s: &Sample) -> Option<Output> {
        let vals = [s.t, s.s_v, s.l_lift, s.l_tilt, s.f_lift, s.f_tilt, s.phi0, s.phi_r];
        let bad = |status| {
            Some(Output {
                t: s.t,
                status,
                estimate: None,
                sd: None,
                motion: DriveMotion::default(),
            })
        };
        if !vals.iter().all(|x| x.is_finite()) {
            return bad(Status::BadInput("non_finite"));
        }
        if !(s.t > self.last_t) {
            return bad(Status::BadInput("t"));
        }
        self.last_t = s.t;
        self.ring[self.head] = *s;
        self.head = (self.head + 1) % N;
        self.count = (self.count + 1).min(N);
        if self.count < N {
            return None;
        }
        let i = N - 1 - self.cfg.delay;
        let row = *self.at(i);
        let times = (0..N).map(|j| self.at(j).t);
        let mut cct = [[0.0; 3]; 3];
        match uniform_step(times, UNIFORM_TOL) {
            Some(dt) => {
                let (s1, s2) = (1.0 / dt, 1.0 / (dt * dt));
                for j in 0..N {
                    self.c[0][j] = self.unit[0][j];
                    self.c[1][j] = self.unit[1][j] * s1;
                    self.c[2][j] = self.unit[2][j] * s2;
                }
                if self.cfg.noise.is_some() {
                    cct = scale_cct(&self.unit_cct, dt);
                }
            }
            None => {
                for j in 0..N {
                    self.tau[j] = self.ring[(self.head + j) % N].t - row.t;
                }
                let [c0, c1, c2] = &mut self.c;
                if !fit_coefficients(&self.tau, self.cfg.order, c0, c1, c2) {
                    return bad(Status::BadInput("too_few_rows"));
                }
                if self.cfg.noise.is_some() {
                    cct = covariance(c0, c1, c2);
                }
            }
        }
        let mut m = DriveMotion::default();
        for j in 0..N {
            let x = self.ring[(self.head + j) % N];
            let y = [x.s_v, x.l_lift, x.l_tilt];
            for c in 0..3 {
                m.q[c] += self.c[0][j] * y[c];
                m.qd[c] += self.c[1][j] * y[c];
                m.qdd[c] += self.c[2][j] * y[c];
            }
        }
        let cov = self.cfg.noise.map(|n| {
            let mut cov = InputCovariance::default();
            for c in 0..3 {
                let v = n.channel[c] * n.channel[c];
                for a in 0..3 {
                    for b in 0..3 {
                        cov.channel[c][a][b] = v * cct[a][b];
                    }
                }
            }
            cov.force = [n.force[0] * n.force[0], n.force[1] * n.force[1]];
            cov.phi0 = n.phi0 * n.phi0;
            cov
        });
        let e = evaluate(
            self.variant,
            &self.strokes,
            &m,
            [row.f_lift, row.f_tilt],
            row.phi_r,
            row.phi0,
            cov.as_ref(),
        );
        Some(Output {
            t: row.t,
            status: e.status,
            estimate: e.estimate,
            sd: e.sd,
            motion: m,
        })
    }
}
