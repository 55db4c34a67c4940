//! `linkgen identify`: calibrate a machine's inertial parameters from its own logs.
//!
//! The logs are read by the same reader and derivative filter as `estimate`
//! (`estimate::process` feeding a [`Sink`]); per good row the generated base
//! regressor gives the two equations (F_lift, F_tilt) = Y_b π_b. [`solve`]
//! fits π_b by robust weighted least squares with a 1σ per parameter and
//! checks the excitation; [`physical`] completes π_b to a physically possible
//! parameter set closest to the spec's; [`params_file`] writes it for
//! `--params`. The logs must have no external load on the bucket.

pub mod params_file;
pub mod physical;
pub mod solve;

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use crate::estimate::pipeline::{Item, Sink};
use crate::estimate::{process, EstimateError, LogArgs, Purpose, Session};
use crate::runtime::Linkage;

/// Rows per block of the 1σ's sandwich, in units of the filter window: long
/// enough that the filter's correlation between neighbouring blocks is small.
pub const BLOCK_WINDOWS: usize = 10;

/// Above this fraction of equations beyond 3 robust σ, the residuals are not
/// sensor noise (a warning).
pub const OUTLIER_FRACTION: f64 = 0.02;

/// `linkgen identify`: base inertial parameters from logs without external load.
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyArgs {
    /// Linkage spec file; its file stem names the compiled linkage. Default:
    /// model/<model/DEFAULT>.toml.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,

    /// One or more sensor logs (CSV, columns as for `estimate`), with no load on the bucket.
    #[arg(long, value_name = "LOG.csv", num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,

    /// The logs' format. Default: Parquet for a `.parquet` or `.pq` file, else CSV.
    #[arg(long, value_name = "FORMAT", value_enum)]
    pub format: Option<crate::estimate::LogFormat>,

    /// The params file to write (TOML; apply it with `--params`).
    #[arg(long, value_name = "PARAMS.toml")]
    pub output: PathBuf,

    /// Pressure columns are in bar instead of Pa.
    #[arg(long)]
    pub bar: bool,

    /// Ground pitch φ0, rad, for logs without a `phi0` column. Default 0.
    #[arg(long, value_name = "RAD", value_parser = crate::trajectory::parse_angle, allow_hyphen_values = true)]
    pub phi0: Option<f64>,

    /// Savitzky–Golay window, samples (odd). Wider than `estimate`'s 21: noise in
    /// the filtered accelerations enters the regressor itself and biases least
    /// squares (errors in variables); 31 at 100 Hz measured best (docs/identify.md).
    #[arg(long, value_name = "N", default_value_t = 31)]
    pub window: usize,

    /// Savitzky–Golay polynomial order, 2 or 3.
    #[arg(long, value_name = "P", default_value_t = 3)]
    pub order: usize,
}

/// Why `identify` failed. No params file is written.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error(transparent)]
    Log(#[from] EstimateError),
    #[error("the logs do not excite {}: {detail}; record motion of both cylinders over their strokes (lifting and tilting at varying speeds); no params file written", names.join(", "))]
    NotExcited { names: Vec<String>, detail: String },
    #[error("{rows} usable rows for {params} base parameters: too few; no params file written")]
    TooFewRows { rows: usize, params: usize },
    #[error("{0}")]
    Output(String),
}

/// One base parameter: the spec's value, the identified one and its 1σ.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseEstimate {
    pub name: &'static str,
    pub spec: f64,
    /// The least-squares value.
    pub identified: f64,
    pub sd: f64,
    /// The value written (after projection onto physically possible sets).
    pub written: f64,
}

/// What `identify` found and wrote.
#[derive(Debug, Clone)]
pub struct IdentifySummary {
    pub linkage: String,
    pub inputs: Vec<PathBuf>,
    pub output: PathBuf,
    pub rows: usize,
    pub skipped: u64,
    pub base: Vec<BaseEstimate>,
    /// Residual RMS (F_lift, F_tilt), N, with the spec's and the written parameters.
    pub rms_before: [f64; 2],
    pub rms_after: [f64; 2],
    pub condition: f64,
    /// Warnings: poor excitation, projection, suspicious residuals.
    pub warnings: Vec<String>,
    /// Standard parameters written (Params names and values).
    pub params: Vec<(&'static str, f64)>,
    /// Whether the least-squares set had to be projected onto physically possible ones.
    pub projected: bool,
    pub iterations: usize,
    pub seconds: f64,
}

struct RegressorSink<'a> {
    linkage: &'static dyn Linkage,
    stack: &'a mut solve::Stack,
    buf: Vec<f64>,
    block_len: u64,
    block0: u32,
    rows: u64,
    skipped: u64,
}

impl Sink for RegressorSink<'_> {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        let Item::Good(ev) = item else {
            self.skipped += 1;
            return Ok(());
        };
        // Phi_d2's own status: only a singular load direction (irrelevant
        // here, there is no load) does not disqualify the row.
        let usable = matches!(
            ev.eval.status,
            crate::estimate::Status::Ok | crate::estimate::Status::Singular
        );
        if !usable
            || self
                .linkage
                .base_regressor_into(&ev.motion, ev.row.phi0, &mut self.buf)
                .is_err()
        {
            self.skipped += 1;
            return Ok(());
        }
        if !(ev.row.f.iter().all(|f| f.is_finite()) && self.buf.iter().all(|v| v.is_finite())) {
            self.skipped += 1;
            return Ok(());
        }
        let block = self.block0 + (self.rows / self.block_len) as u32;
        self.stack.push(&self.buf, ev.row.f, block);
        self.rows += 1;
        Ok(())
    }
}

/// The standard parameters π of a parameter set (names as the generated
/// `Params`): per body m, m c_x, m c_y, Izz + m |c|².
pub fn standard_of(linkage: &dyn Linkage, values: &[f64]) -> Vec<f64> {
    let names = linkage.param_names();
    let get = |n: String| names.iter().position(|x| *x == n).map(|i| values[i]).unwrap_or(0.0);
    let mut pi = Vec::new();
    for b in linkage.body_names() {
        let b = b.to_lowercase();
        let (m, cx, cy, izz) = (
            get(format!("m_{b}")),
            get(format!("com_{b}_x")),
            get(format!("com_{b}_y")),
            get(format!("izz_{b}")),
        );
        pi.extend([m, m * cx, m * cy, izz + m * (cx * cx + cy * cy)]);
    }
    pi
}

/// Parameter values (in `param_names` order) from standard π over `base`.
pub fn values_of(linkage: &dyn Linkage, pi: &[f64], base: &[f64]) -> Vec<f64> {
    let names = linkage.param_names();
    let mut v = base.to_vec();
    let mut set = |n: String, x: f64| {
        if let Some(i) = names.iter().position(|y| *y == n) {
            v[i] = x;
        }
    };
    for (k, b) in linkage.body_names().iter().enumerate() {
        let b = b.to_lowercase();
        let (m, mx, my, io) = (pi[4 * k], pi[4 * k + 1], pi[4 * k + 2], pi[4 * k + 3]);
        if m > 0.0 {
            let (cx, cy) = (mx / m, my / m);
            set(format!("m_{b}"), m);
            set(format!("com_{b}_x"), cx);
            set(format!("com_{b}_y"), cy);
            set(format!("izz_{b}"), io - m * (cx * cx + cy * cy));
        }
    }
    v
}

fn log_args(args: &IdentifyArgs, input: &std::path::Path, variant: Option<&str>) -> LogArgs {
    LogArgs {
        spec: args.spec.clone(),
        variant: variant.map(str::to_string),
        input: input.to_path_buf(),
        format: args.format,
        bar: args.bar,
        phi0: args.phi0,
        phi_r: None,
        // identify keeps its own fixed window (wider than estimate's choice: the
        // fit averages over many rows, so acceleration noise matters more than bias).
        window: Some(args.window),
        order: Some(args.order),
        sd: false,
        // No external load: the bucket-force conditioning does not concern the fit.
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
    }
}

/// Reads every log, fits, checks and writes the params file (temp file and rename).
pub fn run_identify(args: &IdentifyArgs) -> Result<IdentifySummary, IdentifyError> {
    let start = Instant::now();
    // The variant only carries the reader's per-row checks; any of the spec's will do.
    // The spec's exact variant, else its first.
    let probe = Session::new(&log_args(args, &args.input[0], None)).or_else(|e| match e {
        EstimateError::NoExactVariant { .. } => {
            let spec = args.spec.clone().unwrap_or_else(crate::estimate::default_spec_path);
            let stem = spec
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let first = crate::generated::linkage(&stem).and_then(|l| l.variants().first().map(|v| v.name()));
            Session::new(&log_args(args, &args.input[0], first))
        }
        e => Err(e),
    })?;
    let variant = probe.variant.name();
    let linkage = probe.linkage;
    let n_base = linkage.base_names().len();
    let mut stack = solve::Stack::new(n_base);
    let mut skipped = 0;
    let mut log_rows = Vec::new();
    let block_len = (BLOCK_WINDOWS * args.window).max(100) as u64;
    for input in &args.input {
        let log = log_args(args, input, Some(variant));
        let s = Session::new(&log)?;
        let before = stack.rows();
        let block0 = stack.block.last().map(|b| b + 1).unwrap_or(0);
        let mut sink = RegressorSink {
            linkage,
            stack: &mut stack,
            buf: vec![0.0; 2 * n_base],
            block_len,
            block0,
            rows: 0,
            skipped: 0,
        };
        process(&s, &log, Purpose::Loads, &mut sink, None)?;
        skipped += sink.skipped;
        log_rows.push((input.clone(), before, stack.rows()));
    }
    let names = linkage.base_names();
    let fit = solve::fit(&stack).map_err(|e| match e {
        solve::FitError::TooFewRows { rows, params } => IdentifyError::TooFewRows { rows, params },
        solve::FitError::NotExcited { weak } => {
            let mut who: Vec<String> = weak.iter().flat_map(|(_, w)| w.iter().map(|&i| names[i].to_string())).collect();
            who.sort();
            who.dedup();
            let detail = format!(
                "{} direction(s) of the {n_base} base parameters carry no information (relative eigenvalue {:.1e} of the normalised information matrix)",
                weak.len(),
                weak.first().map(|w| w.0).unwrap_or(0.0)
            );
            IdentifyError::NotExcited { names: who, detail }
        }
    })?;
    let defaults = linkage.default_param_values();
    let pi_spec = standard_of(linkage, &defaults);
    let k = linkage.base_map();
    let base_spec = physical::base_of(k, n_base, &pi_spec);
    let mut warnings = Vec::new();
    if fit.condition > solve::POOR_CONDITION {
        let mut who: Vec<&str> = fit.weak.iter().flat_map(|(_, w)| w.iter().map(|&i| names[i])).collect();
        who.sort();
        who.dedup();
        warnings.push(format!(
            "poor excitation: condition number {:.2e} (> {:.0e}); weakly excited: {}",
            fit.condition,
            solve::POOR_CONDITION,
            who.join(", ")
        ));
    }
    let (pi_out, projected) = physical::constrained(k, n_base, &pi_spec, &fit.pi, &fit.information)
        .ok_or_else(|| IdentifyError::Output("the base map or the information matrix is singular".into()))?;
    if projected {
        let moved: Vec<String> = (0..n_base)
            .map(|i| (i, physical::base_of(k, n_base, &pi_out)[i]))
            .filter(|(i, v)| (v - fit.pi[*i]).abs() > fit.sd[*i])
            .map(|(i, v)| format!("{} by {:+.2}σ", names[i], (v - fit.pi[i]) / fit.sd[i]))
            .collect();
        warnings.push(format!(
            "the least-squares parameters are not physically possible (a mass or an inertia about the centre of mass \
             not positive); projected back by a constrained solve (closest consistent set in the metric of the fit's \
             information matrix); moved by more than 1σ: {}",
            if moved.is_empty() {
                "none".to_string()
            } else {
                moved.join(", ")
            }
        ));
    }
    let base_out = physical::base_of(k, n_base, &pi_out);
    let res_before = stack.residuals(&base_spec);
    let res_after = stack.residuals(&base_out);
    let (rms_before, rms_after) = (solve::rms(&res_before), solve::rms(&res_after));
    // (An exact fit's residuals are rounding noise: no outlier question then.)
    let exact = (0..2).all(|c| fit.scale[c] < 1e-9 * solve::rms(&stack.y)[c]);
    if fit.outliers > OUTLIER_FRACTION && !exact {
        warnings.push(format!(
            "{:.1} % of the equations are beyond 3 robust σ (0.3 % for Gaussian noise): a load on the bucket, a bad \
             sensor or an unmodelled force?",
            100.0 * fit.outliers
        ));
    }
    // A log whose residuals stand out from the others' probably carries a load.
    if log_rows.len() > 1 {
        let per: Vec<(PathBuf, f64)> = log_rows
            .iter()
            .map(|(p, a, b)| {
                let r = solve::rms(&res_after[2 * a..2 * b]);
                (p.clone(), (r[0] * r[0] + r[1] * r[1]).sqrt())
            })
            .collect();
        let mut sorted: Vec<f64> = per.iter().map(|x| x.1).collect();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        for (p, r) in &per {
            if *r > 3.0 * median && median > 0.0 {
                warnings.push(format!(
                    "`{}`: residual RMS {r:.1} N is {:.1}× the logs' median: a load on the bucket where none was declared?",
                    p.display(),
                    r / median
                ));
            }
        }
    }
    let values = values_of(linkage, &pi_out, &defaults);
    let params: Vec<(&'static str, f64)> = linkage
        .param_names()
        .iter()
        .copied()
        .zip(values.iter().copied())
        .filter(|(n, _)| *n != "g")
        .collect();
    let base: Vec<BaseEstimate> = (0..n_base)
        .map(|i| BaseEstimate {
            name: names[i],
            spec: base_spec[i],
            identified: fit.pi[i],
            sd: fit.sd[i],
            written: base_out[i],
        })
        .collect();
    let mut comments = vec![
        format!("Identified by `linkgen identify` from {} rows of {}.", stack.rows(), args
            .input
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")),
        "Apply with --params on top of the spec's defaults. Not identifiable from the cylinder forces (kept at the spec's values):".into(),
        format!("  {}", linkage.unidentifiable().join(", ")),
        "Base parameters (name: identified ± 1σ):".into(),
    ];
    for b in &base {
        comments.push(format!("  {}: {:.6e} ± {:.2e}", b.name, b.written, b.sd));
    }
    comments.extend(warnings.iter().map(|w| format!("warning: {w}")));
    let text = params_file::render(linkage.name(), &comments, &params);
    let spec_path = args.spec.clone().unwrap_or_else(crate::estimate::default_spec_path);
    let mut inputs: Vec<&std::path::Path> = args.input.iter().map(|p| p.as_path()).collect();
    inputs.push(&spec_path);
    params_file::write_atomic(&args.output, &text, &inputs).map_err(IdentifyError::Output)?;
    Ok(IdentifySummary {
        linkage: linkage.name().into(),
        inputs: args.input.clone(),
        output: args.output.clone(),
        rows: stack.rows(),
        skipped,
        base,
        rms_before,
        rms_after,
        condition: fit.condition,
        warnings,
        params,
        projected,
        iterations: fit.iterations,
        seconds: start.elapsed().as_secs_f64(),
    })
}

impl fmt::Display for IdentifySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "linkgen identify: {} from {} rows ({} skipped) of {} log(s) in {:.2} s; {} IRLS iterations; condition number {:.3e}",
            self.linkage,
            self.rows,
            self.skipped,
            self.inputs.len(),
            self.seconds,
            self.iterations,
            self.condition
        )?;
        writeln!(f, "\n| base parameter | spec | identified | 1σ | change |")?;
        writeln!(f, "|---|---:|---:|---:|---:|")?;
        for b in &self.base {
            let change = if b.spec != 0.0 {
                format!("{:+.2} %", 100.0 * (b.written - b.spec) / b.spec.abs())
            } else {
                "-".into()
            };
            writeln!(
                f,
                "| {} | {:.6e} | {:.6e} | {:.2e} | {change} |",
                b.name, b.spec, b.written, b.sd
            )?;
        }
        writeln!(f, "\n| residual RMS (N) | spec's parameters | identified | ratio |")?;
        writeln!(f, "|---|---:|---:|---:|")?;
        for (i, n) in ["F_lift", "F_tilt"].iter().enumerate() {
            let ratio = if self.rms_after[i] > 0.0 {
                format!("{:.1}×", self.rms_before[i] / self.rms_after[i])
            } else {
                "∞".into()
            };
            writeln!(
                f,
                "| {n} | {:.3} | {:.3} | {ratio} |",
                self.rms_before[i], self.rms_after[i]
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "\nwarning: {w}")?;
        }
        write!(f, "\nWrote {}", self.output.display())
    }
}
