//! The logs into the stacked equations: each log is read by `estimate`'s reader
//! and derivative filter (`estimate::process` feeding a [`Sink`]), and each good
//! row gives two equations (F_lift, F_tilt) = Y_b π_b from the generated base
//! regressor, with the log's known payload subtracted ([`KnownLoads`]).

use std::ops::Range;
use std::path::{Path, PathBuf};

use super::known_load::{without_payload, KnownLoads};
use super::{solve, IdentifyArgs, IdentifyError, BLOCK_WINDOWS};
use crate::estimate::payload_column::PayloadColumns;
use crate::estimate::pipeline::{Item, Sink};
use crate::estimate::{process, EstimateError, LogArgs, Purpose, Session, Status};
use crate::runtime::Linkage;

/// The stacked equations of every log, and where each log's rows are.
pub struct Logs {
    pub stack: solve::Stack,
    /// Per input: its path and its rows of the stack.
    pub rows: Vec<(PathBuf, Range<usize>)>,
    /// Rows without equations (bad cells, no assembly, non-finite values).
    pub skipped: u64,
}

/// The `estimate` reader's arguments for one log of `identify`.
pub fn log_args(args: &IdentifyArgs, input: &Path, variant: Option<&str>) -> LogArgs {
    LogArgs {
        spec: args.spec.clone(),
        variant: variant.map(str::to_string),
        input: input.to_path_buf(),
        format: args.format,
        bar: args.bar,
        phi0: args.phi0,
        phi_r: None,
        compare: Vec::new(),
        // identify keeps its own fixed window (wider than estimate's choice: the
        // fit averages over many rows, so acceleration noise matters more than bias).
        window: Some(args.window),
        order: Some(args.order),
        // identify fits the raw forces (its regression weighs rows as independent).
        raw_forces: true,
        // Its fixed window is a Savitzky–Golay fit; the choice would not apply.
        differentiator: crate::estimate::kalman::Choice::Savgol,
        sd: false,
        // The bucket-force conditioning does not concern the fit.
        max_cond: f64::INFINITY,
        max_sd_buck: None,
        max_sd_share: None,
        sigma_length: None,
        sigma_pressure: None,
        sigma_force: None,
        sigma_sv: None,
        sigma_phi0: None,
        keep_going: false,
        // identify writes no per-row output, and a failed share is its own check.
        max_failed_share: 1.0,
        max_pressure: crate::estimate::sanity::DEFAULT_MAX_PRESSURE_BAR,
        params: None,
        threads: None,
    }
}

/// The session of the first log. The variant only carries the reader's per-row
/// checks, so any of the spec's will do: its exact variant, else its first.
pub(crate) fn probe_session(args: &IdentifyArgs) -> Result<Session, IdentifyError> {
    let first = &args.input[0];
    Ok(Session::new(&log_args(args, first, None)).or_else(|e| match e {
        EstimateError::NoExactVariant { .. } => {
            let spec = args.spec.clone().unwrap_or_else(crate::estimate::default_spec_path);
            let stem = spec
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let name = crate::generated::linkage(&stem).and_then(|l| l.variants().first().map(|v| v.name()));
            Session::new(&log_args(args, first, name))
        }
        e => Err(e),
    })?)
}

/// Reads every log into one stack of equations.
pub(crate) fn read_logs(args: &IdentifyArgs, probe: &Session, loads: &KnownLoads) -> Result<Logs, IdentifyError> {
    let linkage = probe.linkage;
    let n_base = linkage.base_names().len();
    let mut logs = Logs {
        stack: solve::Stack::new(n_base),
        rows: Vec::new(),
        skipped: 0,
    };
    let block_len = (BLOCK_WINDOWS * args.window).max(100) as u64;
    for (k, input) in args.input.iter().enumerate() {
        let log = log_args(args, input, Some(probe.variant.name()));
        let s = Session::new(&log)?;
        let before = logs.stack.rows();
        let mut sink = RegressorSink {
            linkage,
            block0: logs.stack.block.last().map(|b| b + 1).unwrap_or(0),
            stack: &mut logs.stack,
            buf: vec![0.0; 2 * n_base],
            payload: loads.of_log(k).map(|(m, c)| (m, c, vec![0.0; 3 * c.n_std()])),
            block_len,
            rows: 0,
            skipped: 0,
        };
        process(&s, &log, Purpose::Loads, &mut sink, None)?;
        logs.skipped += sink.skipped;
        logs.rows.push((input.clone(), before..logs.stack.rows()));
    }
    Ok(logs)
}

/// Turns each good row into its two equations (buffers allocated once per log).
struct RegressorSink<'a> {
    linkage: &'static dyn Linkage,
    stack: &'a mut solve::Stack,
    /// The base regressor's two rows.
    buf: Vec<f64>,
    /// The log's known payload: its mass, the carrying body's columns and room for Y.
    payload: Option<(f64, &'a PayloadColumns, Vec<f64>)>,
    block_len: u64,
    block0: u32,
    rows: u64,
    skipped: u64,
}

impl RegressorSink<'_> {
    /// The row's measured cylinder forces less the known payload's, or None when
    /// the regressor cannot be evaluated there.
    fn machine_forces(&mut self, motion: &crate::runtime::DriveMotion, phi0: f64, f: [f64; 2]) -> Option<[f64; 2]> {
        let Some((mass, columns, y)) = self.payload.as_mut() else {
            return Some(f);
        };
        self.linkage.regressor_into(motion, phi0, y).ok()?;
        Some(without_payload(f, *mass, columns.y_p(y)))
    }
}

impl Sink for RegressorSink<'_> {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        let Item::Good(ev) = item else {
            self.skipped += 1;
            return Ok(());
        };
        // Phi_d2's own status: only a singular load direction (irrelevant to
        // the fit) does not disqualify the row.
        let usable = matches!(ev.eval.status, Status::Ok | Status::Singular)
            && self
                .linkage
                .base_regressor_into(&ev.motion, ev.row.phi0, &mut self.buf)
                .is_ok();
        let f = if usable {
            self.machine_forces(&ev.motion, ev.row.phi0, ev.row.f)
        } else {
            None
        };
        match f.filter(|f| f.iter().chain(&self.buf).all(|v| v.is_finite())) {
            Some(f) => {
                let block = self.block0 + (self.rows / self.block_len) as u32;
                self.stack.push(&self.buf, f, block);
                self.rows += 1;
            }
            None => self.skipped += 1,
        }
        Ok(())
    }
}
