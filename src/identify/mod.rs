//! `linkgen identify`: calibrate a machine's inertial parameters from its own logs.
//!
//! [`read`] turns the logs, through the same reader and derivative filter as
//! `estimate`, into two equations per good row, (F_lift, F_tilt) = Y_b π_b
//! (the generated base regressor), less the forces of a known payload
//! ([`known_load`]). [`solve`] fits π_b by robust weighted least squares with a
//! 1σ per parameter and checks the excitation; [`physical`] completes π_b to a
//! physically possible parameter set closest to the spec's; [`consistency`]
//! holds each log against the others (a load nobody declared); [`report`] words the
//! warnings and the summary; [`params_file`] writes the set for `--params`.
//! Besides the declared payloads, the logs must have no external load on the bucket.

pub mod consistency;
pub mod known_load;
pub mod params_file;
pub mod physical;
pub mod read;
pub mod report;
pub mod solve;

use std::path::PathBuf;
use std::time::Instant;

use crate::estimate::EstimateError;
use crate::runtime::Linkage;
use known_load::KnownLoads;

/// Rows per block of the 1σ's sandwich, in units of the filter window: long
/// enough that the filter's correlation between neighbouring blocks is small.
pub const BLOCK_WINDOWS: usize = 10;

/// Above this fraction of equations beyond 3 robust σ, the residuals are not
/// sensor noise (a warning).
pub const OUTLIER_FRACTION: f64 = 0.02;

/// `linkgen identify`: base inertial parameters from logs without external load,
/// or with a known payload in the bucket.
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyArgs {
    /// Linkage spec file; its file stem names the compiled linkage. Default:
    /// model/<model/DEFAULT>.toml.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,

    /// One or more sensor logs (CSV, columns as for `estimate`), with no load on the
    /// bucket other than the payload declared by `--payload-mass`.
    #[arg(long, value_name = "LOG.csv", num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,

    /// The known payload in the bucket of each log, kg: one value per `--input`, in
    /// the same order (0 for an empty bucket). The payload is the spec's `[payload]`
    /// rigid body (its nominal centre of mass and radius of gyration); its forces are
    /// subtracted before the fit. Default: every bucket empty.
    #[arg(long, value_name = "KG", num_args = 1.., allow_negative_numbers = true)]
    pub payload_mass: Vec<f64>,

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
    #[error("{0}; no params file written")]
    KnownLoad(String),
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
    /// The payload declared for each input, kg (0: an empty bucket).
    pub payload_kg: Vec<f64>,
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

/// The fit completed to a physically possible parameter set.
struct Completed {
    /// K π of the spec's parameters, and of the written ones.
    base_spec: Vec<f64>,
    base_out: Vec<f64>,
    /// The written standard parameters.
    pi_out: Vec<f64>,
    projected: bool,
}

/// Projects the fit onto physically possible parameter sets ([`physical`]).
fn complete(linkage: &dyn Linkage, fit: &solve::Fit) -> Result<Completed, IdentifyError> {
    let n_base = linkage.base_names().len();
    let pi_spec = standard_of(linkage, &linkage.default_param_values());
    let k = linkage.base_map();
    let (pi_out, projected) = physical::constrained(k, n_base, &pi_spec, &fit.pi, &fit.information)
        .ok_or_else(|| IdentifyError::Output("the base map or the information matrix is singular".into()))?;
    Ok(Completed {
        base_spec: physical::base_of(k, n_base, &pi_spec),
        base_out: physical::base_of(k, n_base, &pi_out),
        pi_out,
        projected,
    })
}

/// The fit's refusal in the user's terms: the base parameters the logs do not excite.
fn fit_error(e: solve::FitError, names: &[&str]) -> IdentifyError {
    match e {
        solve::FitError::TooFewRows { rows, params } => IdentifyError::TooFewRows { rows, params },
        solve::FitError::NotExcited { weak } => {
            let mut who: Vec<String> = weak
                .iter()
                .flat_map(|(_, w)| w.iter().map(|&i| names[i].to_string()))
                .collect();
            who.sort();
            who.dedup();
            let detail = format!(
                "{} direction(s) of the {} base parameters carry no information (relative eigenvalue {:.1e} of the normalised information matrix)",
                weak.len(),
                names.len(),
                weak.first().map(|w| w.0).unwrap_or(0.0)
            );
            IdentifyError::NotExcited { names: who, detail }
        }
    }
}

/// Every warning of a fit, in the order they are printed.
fn warnings(fit: &solve::Fit, logs: &read::Logs, done: &Completed, loads: &KnownLoads, names: &[&str]) -> Vec<String> {
    let mut w: Vec<String> = report::excitation_warning(fit, names).into_iter().collect();
    if done.projected {
        w.push(report::projection_warning(fit, &done.base_out, names));
    }
    w.extend(report::outlier_warning(fit, &logs.stack));
    let rows: Vec<_> = logs.rows.iter().map(|(_, r)| r.clone()).collect();
    let left_out = consistency::leave_one_out(&logs.stack, &rows, fit.scale);
    // Rounding noise of a noise-free fit is no standard to hold a log to.
    let y = solve::rms(&logs.stack.y);
    let floor = 1e-6 * (y[0] * y[0] + y[1] * y[1]).sqrt();
    w.extend(report::per_log_warnings(&logs.rows, loads.masses(), &left_out, floor));
    w
}

/// One row per base parameter: the spec's value, the fit with its 1σ, the written value.
fn base_table(names: &[&'static str], fit: &solve::Fit, done: &Completed) -> Vec<BaseEstimate> {
    (0..names.len())
        .map(|i| BaseEstimate {
            name: names[i],
            spec: done.base_spec[i],
            identified: fit.pi[i],
            sd: fit.sd[i],
            written: done.base_out[i],
        })
        .collect()
}

/// The written standard parameters as `Params` names and values (without `g`).
fn written_params(linkage: &dyn Linkage, pi_out: &[f64]) -> Vec<(&'static str, f64)> {
    let values = values_of(linkage, pi_out, &linkage.default_param_values());
    linkage
        .param_names()
        .iter()
        .copied()
        .zip(values)
        .filter(|(n, _)| *n != "g")
        .collect()
}

/// Writes the params file through a temporary file and a rename; never over an input.
fn write_params(args: &IdentifyArgs, linkage: &dyn Linkage, s: &IdentifySummary) -> Result<(), IdentifyError> {
    let comments = report::params_comments(s, linkage.unidentifiable());
    let text = params_file::render(linkage.name(), &comments, &s.params);
    let spec_path = args.spec.clone().unwrap_or_else(crate::estimate::default_spec_path);
    let mut inputs: Vec<&std::path::Path> = args.input.iter().map(|p| p.as_path()).collect();
    inputs.push(&spec_path);
    params_file::write_atomic(&args.output, &text, &inputs).map_err(IdentifyError::Output)
}

/// Reads every log, fits, checks and writes the params file (temp file and rename).
pub fn run_identify(args: &IdentifyArgs) -> Result<IdentifySummary, IdentifyError> {
    let start = Instant::now();
    let probe = read::probe_session(args)?;
    let linkage = probe.linkage;
    let payload = probe.payload.as_ref().zip(probe.payload_body.as_deref());
    let loads = KnownLoads::new(&args.payload_mass, &args.input, linkage, payload, &probe.spec_path)?;
    let logs = read::read_logs(args, &probe, &loads)?;
    let names = linkage.base_names();
    let fit = solve::fit(&logs.stack).map_err(|e| fit_error(e, names))?;
    let done = complete(linkage, &fit)?;
    let summary = IdentifySummary {
        linkage: linkage.name().into(),
        inputs: args.input.clone(),
        payload_kg: loads.masses().to_vec(),
        output: args.output.clone(),
        rows: logs.stack.rows(),
        skipped: logs.skipped,
        base: base_table(names, &fit, &done),
        rms_before: solve::rms(&logs.stack.residuals(&done.base_spec)),
        rms_after: solve::rms(&logs.stack.residuals(&done.base_out)),
        condition: fit.condition,
        warnings: warnings(&fit, &logs, &done, &loads, names),
        params: written_params(linkage, &done.pi_out),
        projected: done.projected,
        iterations: fit.iterations,
        seconds: 0.0,
    };
    write_params(args, linkage, &summary)?;
    Ok(IdentifySummary {
        seconds: start.elapsed().as_secs_f64(),
        ..summary
    })
}
