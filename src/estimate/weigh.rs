//! `linkgen weigh`: payload mass per lift phase, with an honest 1σ.
//!
//! Rule (docs/estimate.md): a lift phase is a maximal run of consecutive good rows
//! (status ok) whose estimated lift rate l̇_lift is ≥ `--min-rate`; it counts when it
//! lasts ≥ `--min-duration`. The payload is averaged over the phase without its first
//! and last `--trim` seconds (the start and stop transients); a phase whose payload
//! is below `--min-payload` is an empty lift and is not reported as a cycle.
//!
//! Per row, with the load taken along gravity (φ_R = 3π/2 − φ0, the payload's weight),
//! m_k = F_buck,k · ĝ / g (= −F_buck,y0 / g on level ground). The cycle's payload is
//! the mean m̄ = (1/K) Σ m_k.
//!
//! Its σ is the exact first-order propagation of the sensor noise to m̄ including
//! every correlation between samples: m̄ is linear in the raw noise of every sample,
//! m̄ − m̄_true = (1/K) Σ_j Σ_c a_{j,c} ε_{j,c}, with a_{j,c} = Σ_k Σ_d ∂m_k/∂(q_c^(d)) C_k[d, j]
//! collecting, for raw sample j of channel c, its weight through every window k that
//! contains it (C_k the Savitzky–Golay coefficients of row k). So var m̄ = (1/K²) Σ_{j,c}
//! σ_c² a_{j,c}² + the per-row white force terms + the φ0 term, which is common to
//! all rows (fully correlated) when φ0 is one constant and independent per row when
//! logged. The a_{j,c} are accumulated in a window-long buffer and flushed as soon as
//! no later row can reach them, so memory stays O(window + trim).
//!
//! Not in σ: model error of the variant, derivative bias of the filter, a load that
//! is not vertical, the payload's own inertia and a bias common to a sensor.

use std::fmt;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use nalgebra::Vector2;

use super::lift_phase;
use super::outcome::{FailureTally, Shortfall, TallySink};
use super::output::{rejects_path, with_outputs};
use super::pipeline::Evaluated;
use super::{process, EstimateError, LogArgs, Purpose, ReadStats, Session};
use crate::runtime::Variant;

/// The load direction of a payload's weight in O0 at pitch φ0: gravity is
/// (−g sin φ0, −g cos φ0), i.e. at angle 3π/2 − φ0.
pub fn gravity_direction(phi0: f64) -> f64 {
    1.5 * std::f64::consts::PI - phi0
}

/// `linkgen weigh`: payload per lift phase.
#[derive(Debug, Clone, clap::Args)]
pub struct WeighArgs {
    #[command(flatten)]
    pub log: LogArgs,

    /// Output CSV, one row per cycle.
    #[arg(long, value_name = "CYCLES.csv")]
    pub output: PathBuf,

    /// Least lift rate l̇_lift of a lift phase, m/s.
    #[arg(long = "min-rate", value_name = "M/S", default_value_t = 0.02)]
    pub min_rate: f64,

    /// Least duration of a lift phase, s.
    #[arg(long = "min-duration", value_name = "S", default_value_t = 1.0)]
    pub min_duration: f64,

    /// Seconds left out at each end of a phase before averaging.
    #[arg(long, value_name = "S", default_value_t = 0.25)]
    pub trim: f64,

    /// Least payload of a loaded lift, kg; lighter phases are empty lifts.
    #[arg(long = "min-payload", value_name = "KG", default_value_t = 100.0)]
    pub min_payload: f64,

    /// The payload model: `body` (a rigid body in the bucket, fitted on both
    /// cylinder equations with its inertia) or `weight` (a force along gravity).
    #[arg(long, value_enum, default_value_t = super::weigh_body::Method::Body)]
    pub method: super::weigh_body::Method,

    /// Body method: flag a cycle whose fit residual √(χ²/dof) exceeds this (≈ 1 with noise only).
    #[arg(long = "max-residual", value_name = "RATIO", default_value_t = 1.5)]
    pub max_residual: f64,
}

/// One weighed lift.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    pub index: usize,
    /// The detected phase, s.
    pub t_start: f64,
    pub t_end: f64,
    /// The averaged span (the phase less the trims), s.
    pub t_avg_start: f64,
    pub t_avg_end: f64,
    pub samples: u64,
    pub payload_kg: f64,
    /// 1σ from the sensor noise, and for the body method also from the payload's
    /// position (None without noise flags).
    pub sd_kg: Option<f64>,
    /// The part of `sd_kg` that every cycle shares, signed: the error of one constant
    /// φ0 (`--sigma-phi0` without a `phi0` column) moves all cycles together, so the
    /// total adds these linearly, not in quadrature. None without noise flags.
    pub sd_shared_kg: Option<f64>,
    pub mean_lift_rate: f64,
    /// The body method's fit (residual, flag, centre-of-mass shift); None for the weight method.
    pub fit: Option<super::weigh_body::BodyFit>,
}

/// The outcome of `linkgen weigh` (its Display is the summary table).
#[derive(Debug, Clone)]
pub struct WeighSummary {
    pub input: PathBuf,
    pub output: PathBuf,
    pub rejects: Option<PathBuf>,
    pub linkage: String,
    pub variant: String,
    pub cycles: Vec<Cycle>,
    /// Lift phases below --min-payload.
    pub empty_lifts: u64,
    /// Lift-rate runs shorter than --min-duration.
    pub short_runs: u64,
    /// Lift-phase rows left out of the averages because they are `ill_conditioned`.
    pub ill_conditioned_skipped: u64,
    pub read: ReadStats,
    /// Rows without an estimate, by reason.
    pub failures: FailureTally,
    pub max_failed_share: f64,
}

impl WeighSummary {
    /// 1σ of the total payload: each cycle's own error (sensor noise, payload
    /// position, filter bias) in quadrature, plus the error all cycles share (one
    /// constant φ0) added linearly: σ² = Σ (σ_i² − s_i²) + (Σ s_i)². None without
    /// noise flags or without cycles.
    pub fn total_sd_kg(&self) -> Option<f64> {
        if self.cycles.is_empty() {
            return None;
        }
        let mut own = 0.0;
        let mut shared = 0.0;
        for c in &self.cycles {
            let (sd, s) = (c.sd_kg?, c.sd_shared_kg.unwrap_or(0.0));
            own += (sd * sd - s * s).max(0.0);
            shared += s;
        }
        Some((own + shared * shared).sqrt())
    }

    /// Why the run should exit non-zero: no row estimated, too many failed, or no
    /// cycle weighed (with the reasons).
    pub fn shortfall(&self) -> Option<Shortfall> {
        if let Some(s) = super::outcome::judge(&self.failures, self.max_failed_share) {
            return Some(s);
        }
        self.cycles.is_empty().then(|| Shortfall::Nothing(self.why_no_cycle()))
    }

    /// Why no cycle was weighed: the lift phases seen and the rows that broke them.
    pub fn why_no_cycle(&self) -> String {
        let mut why = format!(
            "no cycle weighed: {} lift phase(s) below --min-payload, {} lift run(s) shorter than --min-duration",
            self.empty_lifts, self.short_runs
        );
        if self.empty_lifts == 0 && self.short_runs == 0 {
            why.push_str(" (no row with status ok and l_lift rate >= --min-rate)");
        }
        why.push_str(&format!("; {}", self.failures));
        why
    }
}

impl fmt::Display for WeighSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "weigh: {} / {} on `{}`",
            self.linkage,
            self.variant,
            self.input.display()
        )?;
        writeln!(
            f,
            "{:>5}  {:>10}  {:>10}  {:>7}  {:>12}  {:>9}",
            "cycle", "t_start/s", "t_end/s", "rows", "payload/kg", "1σ/kg"
        )?;
        for c in &self.cycles {
            let sd = c.sd_kg.map_or("-".to_string(), |s| format!("{s:.1}"));
            let flag = match c.fit {
                Some(fit) if fit.flagged => format!("  flagged: fit residual {:.2}", fit.residual.unwrap_or(0.0)),
                _ => String::new(),
            };
            writeln!(
                f,
                "{:>5}  {:>10.3}  {:>10.3}  {:>7}  {:>12.1}  {:>9}{flag}",
                c.index, c.t_start, c.t_end, c.samples, c.payload_kg, sd
            )?;
        }
        let total: f64 = self.cycles.iter().map(|c| c.payload_kg).sum();
        let sd_total = self.total_sd_kg();
        if self.cycles.is_empty() {
            // No total: an empty sum would print as a meaningless `-0.0 kg`.
            writeln!(f, "0 cycles: {}", self.why_no_cycle())?;
        } else {
            writeln!(
                f,
                "{} cycles, total {:.1} kg{}; {} empty lifts, {} short lift runs skipped",
                self.cycles.len(),
                total,
                sd_total.map_or(String::new(), |s| format!(
                    // Quadrature is right for the sensor noise (other samples per
                    // cycle), not for what every cycle shares: the error of one
                    // constant φ0 adds up linearly (see `total_sd_kg`); a sensor's
                    // bias would too, but linkgen is not told of one.
                    " ± {s:.1} kg (1σ, sensor noise{}; cycles' own errors in quadrature, a constant φ0's \
                     error added linearly; a sensor bias is not included)",
                    if self.cycles.iter().any(|c| c.fit.is_some()) {
                        ", payload position and the filter's bias"
                    } else {
                        ""
                    }
                )),
                self.empty_lifts,
                self.short_runs
            )?;
            writeln!(f, "{}", self.failures)?;
        }
        if self.ill_conditioned_skipped > 0 {
            writeln!(
                f,
                "{} ill_conditioned rows inside lift phases left out of the averages",
                self.ill_conditioned_skipped
            )?;
        }
        if self.cycles.iter().any(|c| c.sd_kg.is_none()) {
            writeln!(
                f,
                "no noise flags: no 1σ (give --sigma-length, --sigma-pressure or --sigma-force)"
            )?;
        }
        for n in &self.read.notes {
            writeln!(f, "note: {n}")?;
        }
        write!(f, "cycles written to `{}`", self.output.display())?;
        if let Some(r) = &self.rejects {
            write!(f, "; {} rejected lines in `{}`", self.read.rejected, r.display())?;
        }
        Ok(())
    }
}

/// A row waiting `trim` seconds before it may join the average.
pub(crate) struct Pending {
    t: f64,
    m: f64,
    rate: f64,
    /// Good-row index of its first coefficient, and the effective coefficients
    /// e_c[j] = Σ_d ∂m/∂q_c^(d) C[d, j] per channel (3 × len, row-major by channel).
    start: u64,
    len: usize,
    e: Vec<f64>,
    /// The row's index, and how far before its row any window may start.
    index: u64,
    reach: u64,
    g_force: [f64; 2],
    g_phi0: f64,
}

#[derive(Default)]
pub(crate) struct Accum {
    tally: lift_phase::Tally,
    sum_m: f64,
    /// Per raw sample, the summed sensitivity of m to each channel.
    a: lift_phase::Reached<[f64; 3]>,
    var: f64,
    g_phi0_sum: f64,
}

lift_phase::impl_timed!(Pending, e: Vec<f64>);

pub(crate) struct WeighSink<'a> {
    variant: &'a dyn Variant,
    g: f64,
    rule: lift_phase::RuleState<Pending, Accum>,
    min_duration: f64,
    min_payload: f64,
}

impl<'a> WeighSink<'a> {
    pub fn new(variant: &'a dyn Variant, g: f64, args: &WeighArgs) -> Self {
        WeighSink {
            variant,
            g,
            rule: lift_phase::RuleState::new(args.min_rate, args.trim),
            min_duration: args.min_duration,
            min_payload: args.min_payload,
        }
    }

    /// f̃ = F_buck · u(φ_R): the signed load magnitude along φ_R.
    fn along(&self, e: &Evaluated<'_>, phi_r: f64) -> Option<f64> {
        let est = self
            .variant
            .phi_d2(&e.motion, &Vector2::new(e.row.f[0], e.row.f[1]), phi_r, e.row.phi0)
            .ok()?;
        let v = est.f_buck_x0 * phi_r.cos() + est.f_buck_y0 * phi_r.sin();
        v.is_finite().then_some(v)
    }
}

impl lift_phase::Method for WeighSink<'_> {
    type Pending = Pending;
    type Accum = Accum;
    fn state(&mut self) -> &mut lift_phase::RuleState<Pending, Accum> {
        &mut self.rule
    }
    fn pending_of(&mut self, e: &Evaluated<'_>) -> Option<Pending> {
        let est = e.eval.estimate?;
        let phi_r = e.row.phi_r;
        let (ux, uy) = (phi_r.cos(), phi_r.sin());
        let m = (est.f_buck_x0 * ux + est.f_buck_y0 * uy) / self.g;
        let mut p = Pending {
            t: e.row.t,
            m,
            rate: e.motion.qd[1],
            start: e.index,
            len: 0,
            index: e.index,
            reach: e.max_window.saturating_sub(1) as u64,
            e: Vec::new(),
            g_force: [0.0; 2],
            g_phi0: 0.0,
        };
        let cfg = e.config;
        let (Some(noise), Some(j)) = (cfg.noise, e.eval.jacobian) else {
            return Some(p);
        };
        // ∂m/∂input with φ_R held fixed; the φ0 column then also moves φ_R = 3π/2 − φ0.
        let grad: [f64; 12] = std::array::from_fn(|c| (ux * j[(1, c)] + uy * j[(2, c)]) / self.g);
        let mut g_phi0 = grad[11];
        if noise.phi0 > 0.0 {
            let h = 1e-6;
            if let (Some(a), Some(b)) = (self.along(e, phi_r + h), self.along(e, phi_r - h)) {
                g_phi0 -= (a - b) / (2.0 * h) / self.g;
            }
        }
        p.g_force = [grad[9], grad[10]];
        p.g_phi0 = g_phi0;
        // Coefficients over the union of the channels' fit windows (each channel has
        // its own window); the row itself for a channel without a filter.
        let (mut lo, mut hi) = (e.index, e.index + 1);
        for &(start, len) in e.windows.iter().filter(|w| w.1 > 0) {
            lo = lo.min(start);
            hi = hi.max(start + len as u64);
        }
        p.start = lo;
        let len = (hi - lo) as usize;
        let i = (e.index - lo) as usize;
        let mut ev = self.rule.pool.pop().unwrap_or_default();
        ev.clear();
        ev.resize(3 * len, 0.0);
        for c in 0..3 {
            let g = [grad[c], grad[3 + c], grad[6 + c]];
            let out = &mut ev[c * len..(c + 1) * len];
            let [c0, c1, c2] = e.coeffs[c];
            let off = (e.windows[c].0.max(lo) - lo) as usize;
            if cfg.given[c] {
                // The position as logged; logged derivatives carry no noise model.
                out[i] += g[0];
            } else if c == 0 && cfg.travel_velocity {
                // The filtered samples are speeds: q̇ = c_0·v, q̈ = c_1·v (s_v itself: see docs).
                for jx in 0..c0.len() {
                    out[off + jx] = g[1] * c0[jx] + g[2] * c1[jx];
                }
            } else {
                for jx in 0..c0.len() {
                    out[off + jx] = g[0] * c0[jx] + g[1] * c1[jx] + g[2] * c2[jx];
                }
            }
        }
        p.len = len;
        p.e = ev;
        Some(p)
    }

    fn commit(&mut self, p: &Pending) {
        let Some((acc, noise)) = self.rule.counting() else { return };
        let lowest = lift_phase::lowest_reached(p.start, p.index, p.reach);
        if acc.tally.add(p.t, p.rate) {
            acc.a.open(lowest);
        }
        acc.sum_m += p.m;
        if !p.e.is_empty() {
            while let Some(a) = acc.a.pop_unreachable(lowest) {
                acc.var += (0..3).map(|c| (noise.channel[c] * a[c]).powi(2)).sum::<f64>();
            }
            for (j, slot) in acc.a.window(p.start, p.len).enumerate() {
                for c in 0..3 {
                    slot[c] += p.e[c * p.len + j];
                }
            }
            acc.var += (0..2).map(|i| (p.g_force[i] * noise.force[i]).powi(2)).sum::<f64>();
            if noise.phi0_constant {
                acc.g_phi0_sum += p.g_phi0;
            } else {
                acc.var += (p.g_phi0 * noise.phi0).powi(2);
            }
        }
    }

    fn end_phase(&mut self) {
        let Some(mut ph) = self.rule.close() else { return };
        let duration = ph.t_last - ph.t_first;
        let acc = &mut ph.acc;
        if duration < self.min_duration || acc.tally.k == 0 {
            self.rule.short_runs += 1;
            return;
        }
        let noise = self.rule.noise.unwrap_or_default();
        while let Some(a) = acc.a.pop_first() {
            acc.var += (0..3).map(|c| (noise.channel[c] * a[c]).powi(2)).sum::<f64>();
        }
        if noise.phi0_constant {
            acc.var += (acc.g_phi0_sum * noise.phi0).powi(2);
        }
        let k = acc.tally.k as f64;
        let payload = acc.sum_m / k;
        if payload < self.min_payload {
            self.rule.empty_lifts += 1;
            return;
        }
        let sd = self.rule.noise.map(|_| acc.var.max(0.0).sqrt() / k);
        let shared = self
            .rule
            .noise
            .map(|_| if noise.phi0_constant { acc.g_phi0_sum * noise.phi0 / k } else { 0.0 });
        self.rule
            .push_cycle((ph.t_first, ph.t_last), &acc.tally, payload, (sd, shared), None);
    }
}

/// `linkgen weigh`: reads `--input`, writes one CSV row per weighed lift to
/// `--output` (temporary file renamed on success) and returns the table.
pub fn run_weigh(args: &WeighArgs) -> Result<WeighSummary, EstimateError> {
    for (name, v) in [
        ("--min-rate", args.min_rate),
        ("--min-duration", args.min_duration),
        ("--trim", args.trim),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(EstimateError::Args(format!("{name} must be finite and >= 0, got {v}")));
        }
    }
    if !args.min_payload.is_finite() {
        return Err(EstimateError::Args(format!(
            "--min-payload must be finite, got {}",
            args.min_payload
        )));
    }
    if args.min_duration <= 2.0 * args.trim {
        return Err(EstimateError::Args(format!(
            "--min-duration ({} s) must exceed twice --trim ({} s), or nothing is left to average",
            args.min_duration, args.trim
        )));
    }
    if args.method == super::weigh_body::Method::Body {
        return super::weigh_body::run_weigh_body(args);
    }
    let s = Session::new(&args.log)?;
    let sink = WeighSink::new(s.variant, s.gravity, args);
    let write = |w: &mut dyn Write, c: &[Cycle]| write_cycle_table(w, c, ["variant"], |_| [s.variant.name().into()]);
    let (summary, _) = weigh_log(args, &s, Purpose::Weight, s.variant.name().into(), sink, write)?;
    Ok(summary)
}

/// Both methods' run: the log through `sink` (with the failure tally), its cycles
/// written by `write` to the output through a temporary file, and the summary
/// (`variant` names the model). Returns the sink too, for what only it knows.
pub(crate) fn weigh_log<M: lift_phase::Method>(
    args: &WeighArgs,
    s: &Session,
    purpose: Purpose,
    variant: String,
    mut sink: M,
    write: impl FnOnce(&mut dyn Write, &[Cycle]) -> std::io::Result<()>,
) -> Result<(WeighSummary, M), EstimateError> {
    let log = &args.log;
    let inputs = [log.input.as_path(), s.spec_path.as_path()];
    let ((mut read, failures), stale) = with_outputs(&args.output, &inputs, log.keep_going, |dest, rejects| {
        let mut tally = TallySink {
            inner: &mut sink,
            tally: FailureTally::default(),
        };
        let read = process(s, log, purpose, &mut tally, rejects)?;
        let failures = std::mem::take(&mut tally.tally);
        sink.finish();
        let tmp = dest.label();
        let mut w = BufWriter::new(dest.open()?);
        write(&mut w, &sink.state().cycles)
            .and_then(|_| w.flush())
            .map_err(crate::safe_output::IoError::on("writing", tmp))?;
        Ok((read, failures))
    })?;
    read.notes.extend(stale);
    let st = sink.state();
    let summary = WeighSummary {
        input: log.input.clone(),
        output: args.output.clone(),
        rejects: log.keep_going.then(|| rejects_path(&args.output)),
        linkage: s.linkage.name().into(),
        variant,
        cycles: std::mem::take(&mut st.cycles),
        empty_lifts: st.empty_lifts,
        short_runs: st.short_runs,
        ill_conditioned_skipped: st.ill_conditioned_skipped,
        read,
        failures,
        max_failed_share: log.max_failed_share,
    };
    Ok((summary, sink))
}

/// The columns both methods write first, one row per cycle.
const CYCLE_COLUMNS: [&str; 10] = [
    "cycle",
    "t_start",
    "t_end",
    "duration",
    "t_avg_start",
    "t_avg_end",
    "samples",
    "payload_kg",
    "sd_payload_kg",
    "mean_lift_rate",
];

/// Writes one CSV row per cycle: [`CYCLE_COLUMNS`], then the method's own columns
/// (`extra_header`, and `extra` of each cycle).
pub(crate) fn write_cycle_table<const N: usize>(
    w: &mut dyn Write,
    cycles: &[Cycle],
    extra_header: [&str; N],
    extra: impl Fn(&Cycle) -> [String; N],
) -> std::io::Result<()> {
    let mut wtr = csv::Writer::from_writer(w);
    let io = |e: csv::Error| std::io::Error::other(e.to_string());
    wtr.write_record(CYCLE_COLUMNS.iter().chain(&extra_header))
        .map_err(io)?;
    for c in cycles {
        let common = [
            c.index.to_string(),
            c.t_start.to_string(),
            c.t_end.to_string(),
            (c.t_end - c.t_start).to_string(),
            c.t_avg_start.to_string(),
            c.t_avg_end.to_string(),
            c.samples.to_string(),
            c.payload_kg.to_string(),
            c.sd_kg.map_or(String::new(), |s| s.to_string()),
            c.mean_lift_rate.to_string(),
        ];
        wtr.write_record(common.iter().chain(&extra(c))).map_err(io)?;
    }
    let w = wtr.into_inner().map_err(|e| std::io::Error::other(e.to_string()))?;
    w.flush()
}
