//! The command-line flags of `estimate` and `weigh`: [`LogArgs`] (the log-reading
//! flags both share), [`EstimateArgs`], and their value parsers.

use std::path::PathBuf;

use super::{eval, outcome, sanity};
pub use crate::trajectory::parse_angle;

fn parse_cond(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v >= 1.0 => Ok(v),
        _ => Err(format!("`{s}` is not a conditioning figure >= 1 (inf: never flag)")),
    }
}

fn parse_sigma(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a finite 1σ >= 0")),
    }
}

/// A share (0.015, 1.5%), or `none` (no limit: infinity).
fn parse_sd_share(s: &str) -> Result<f64, String> {
    if s.trim().eq_ignore_ascii_case("none") {
        return Ok(f64::INFINITY);
    }
    outcome::parse_share(s)
}

/// How a log is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    Csv,
    Parquet,
}

impl LogFormat {
    /// `--format`, else by extension: `.parquet` or `.pq` is Parquet, anything else
    /// (and stdin) CSV.
    pub fn of(path: &std::path::Path, flag: Option<LogFormat>) -> LogFormat {
        flag.unwrap_or_else(|| match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("parquet") || e.eq_ignore_ascii_case("pq") => LogFormat::Parquet,
            _ => LogFormat::Csv,
        })
    }
}

/// The log-reading flags shared by `estimate` and `weigh`.
#[derive(Debug, Clone, clap::Args)]
pub struct LogArgs {
    /// Linkage spec file; its file stem names the compiled linkage. Default:
    /// model/<model/DEFAULT>.toml.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,

    /// Model variant whose Phi_d2 is evaluated: one of the spec's [[variant]] names.
    /// Default: the spec's exact variant (`[comparison] exact`).
    #[arg(long, value_name = "NAME", long_help = variant_help())]
    pub variant: Option<String>,

    /// The sensor log (CSV with a header, or Parquet; columns in docs/estimate.md); `-`
    /// reads CSV from stdin.
    #[arg(long, value_name = "LOG.csv")]
    pub input: PathBuf,

    /// The log's format. Default: Parquet for a `.parquet` or `.pq` file, else CSV.
    #[arg(long, value_name = "FORMAT", value_enum)]
    pub format: Option<LogFormat>,

    /// Pressure columns (and --sigma-pressure) are in bar instead of Pa.
    #[arg(long)]
    pub bar: bool,

    /// Ground pitch φ0, rad (e.g. 0.05, 3deg), for a log without a `phi0` column. Default 0.
    #[arg(long, value_name = "RAD", value_parser = parse_angle, allow_hyphen_values = true)]
    pub phi0: Option<f64>,

    /// φ_R for `estimate` (its `--phi-r` flag); `weigh` takes the load along gravity.
    #[arg(skip)]
    pub phi_r: Option<f64>,

    /// The variants `estimate` compares with the primary one (its `--compare` flag);
    /// `weigh` and `identify` compare none.
    #[arg(skip)]
    pub compare: Vec<String>,

    /// A fixed Savitzky–Golay window, samples (odd; ≥ 3 for order 2, ≥ 5 for order 3),
    /// instead of the window chosen per channel and row from the data. With --order
    /// alone: 21.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub window: Option<usize>,

    /// Polynomial order of the fixed window, 2 or 3 (default 3; implies --window 21 if alone).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub order: Option<usize>,

    /// Use the force or pressure columns raw, unsmoothed (by default `estimate` smooths
    /// them with the data-chosen window when the positions' window is data-chosen).
    #[arg(long = "raw-forces")]
    pub raw_forces: bool,

    /// The data-chosen differentiator: `auto` (the Savitzky–Golay ladder, or the
    /// Rauch–Tung–Striebel smoother too, per channel and row the smaller error bar, when
    /// a length's noise σ, stated or estimated, is ≥ 10 µm or a force's ≥ 1 N; on noisy
    /// logs more rows ok and smaller errors, at about half the ladder's rows/s;
    /// docs/estimate.md), `savgol` (the ladder alone) or `rts`. `estimate` only;
    /// --window/--order fix a window instead.
    #[arg(long, value_name = "METHOD", value_enum, default_value_t = super::kalman::Choice::Auto)]
    pub differentiator: super::kalman::Choice,

    /// Write the 1σ columns even without --sigma-* flags (the noise of every channel
    /// without a flag is then estimated from the log's high-frequency residual).
    #[arg(long)]
    pub sd: bool,

    /// Largest conditioning figure κ = 1/|sin(φ_R − θ_s)| of an `ok` row; rows above
    /// it are `ill_conditioned` (values still written).
    #[arg(long = "max-cond", value_name = "K", default_value_t = eval::DEFAULT_MAX_COND, value_parser = parse_cond, allow_hyphen_values = true)]
    pub max_cond: f64,

    /// Largest 1σ of F_buck (N) of an `ok` row, when σ is computed; rows above it
    /// are `ill_conditioned` (values still written).
    #[arg(long = "max-sd-buck", value_name = "N", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub max_sd_buck: Option<f64>,

    /// Largest 1σ of F_vehicle and of F_buck of an `ok` row, when σ is computed, as a
    /// share of the run's load scale (per load, the largest |F| − 3σ so far), e.g. 1.5%;
    /// rows above it are `ill_conditioned` (values still written). Default for
    /// `estimate`: 1.5 %; `weigh` (which averages rows): none. `none` switches it off.
    #[arg(long = "max-sd-share", value_name = "SHARE", value_parser = parse_sd_share, allow_hyphen_values = true)]
    pub max_sd_share: Option<f64>,

    /// 1σ white noise of the length sensors (l_lift, l_tilt), m.
    #[arg(long = "sigma-length", value_name = "M", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub sigma_length: Option<f64>,

    /// 1σ white noise of each pressure sensor, Pa (bar with --bar).
    #[arg(long = "sigma-pressure", value_name = "P", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub sigma_pressure: Option<f64>,

    /// 1σ white noise of the force columns f_lift, f_tilt, N.
    #[arg(long = "sigma-force", value_name = "N", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub sigma_force: Option<f64>,

    /// 1σ white noise of s_v (m), or of v_vehicle (m/s) when the travel is logged as a speed.
    #[arg(long = "sigma-sv", value_name = "M", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub sigma_sv: Option<f64>,

    /// 1σ of φ0, rad: per row for a `phi0` column, one common error for a constant φ0.
    #[arg(long = "sigma-phi0", value_name = "RAD", value_parser = parse_sigma, allow_hyphen_values = true)]
    pub sigma_phi0: Option<f64>,

    /// Keep going past bad lines: write the good rows and list every rejected line
    /// (line number, reason) in <output>.rejects.csv.
    #[arg(long = "keep-going")]
    pub keep_going: bool,

    /// Exit with code 4 when more than this share of the rows has no estimate
    /// (a fraction, or a percentage such as 5%). Code 3 is for no estimate at all.
    #[arg(long = "max-failed-share", value_name = "SHARE", default_value = "100%",
          value_parser = outcome::parse_share, allow_hyphen_values = true)]
    pub max_failed_share: f64,

    /// Plausible pressure limit, bar: a pressure above it (or below −1 bar), or a
    /// force beyond what the cylinder gives at it, makes the row bad_input:<column>.
    #[arg(long = "max-pressure", value_name = "BAR", default_value_t = sanity::DEFAULT_MAX_PRESSURE_BAR,
          value_parser = parse_max_pressure, allow_hyphen_values = true)]
    pub max_pressure: f64,

    /// Parameter file (e.g. from `linkgen identify`) applied on top of the spec's
    /// masses, centres of mass and inertias.
    #[arg(long, value_name = "PARAMS.toml")]
    pub params: Option<PathBuf>,

    /// Threads for the despike stage, the filter and Phi_d2: 1 runs them on one
    /// thread, 2 gives the despike stage and the filter a thread each (the output is
    /// the same byte for byte). Default: 2 on a machine with two or more cores, else
    /// 1. (Reading and writing have a thread each in any case.)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=2))]
    pub threads: Option<u8>,
}

impl LogArgs {
    /// Whether the filter gets a thread of its own ([`LogArgs::threads`]).
    pub fn filter_thread(&self) -> bool {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        self.threads.map_or(cores >= 2, |n| n >= 2)
    }
}

fn parse_max_pressure(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a pressure > 0 bar")),
    }
}

/// `--variant`'s help: the variants of every compiled linkage.
fn variant_help() -> String {
    format!(
        "Model variant whose Phi_d2 is evaluated: one of the spec's [[variant]] names. Compiled:\n{}",
        compiled_variants()
    )
}

/// `linkgen estimate`: loads from a sensor log.
#[derive(Debug, Clone, clap::Args)]
pub struct EstimateArgs {
    #[command(flatten)]
    pub log: LogArgs,

    /// Output CSV, or Parquet when it ends in `.parquet`: t, f_vehicle, f_buck_x0,
    /// f_buck_y0, m_buck3, status [, sd_*], cond [, the --compare columns]; `-` streams CSV to stdout (the
    /// summary then goes to stderr).
    #[arg(long, value_name = "LOADS.csv")]
    pub output: PathBuf,

    /// Load direction φ_R in O0, rad (e.g. 4pi/3), for a log without a `phi_r` column.
    /// Default: the spec's [load].phi_r.
    #[arg(long = "phi-r", value_name = "RAD", value_parser = parse_angle, allow_hyphen_values = true)]
    pub phi_r: Option<f64>,

    /// Also evaluate these variants on every row (comma-separated names, or `all`: every
    /// variant but the primary), from one kinematics pass per row: four columns each
    /// (f_vehicle_<name>, f_buck_x0_<name>, f_buck_y0_<name>, m_buck3_<name>) after
    /// `cond`, and in the summary each one's RMS and max difference from the primary.
    #[arg(long, value_name = "NAMES", value_delimiter = ',', long_help = compare_help())]
    pub compare: Vec<String>,
}

/// `--compare`'s help: the variants of every compiled linkage.
fn compare_help() -> String {
    format!(
        "Also evaluate these variants on every row, from one kinematics pass per row: comma-separated \
         [[variant]] names, or `all` (every variant but the primary). Each adds four columns after `cond` \
         (f_vehicle_<name>, f_buck_x0_<name>, f_buck_y0_<name>, m_buck3_<name>; empty where the row has no \
         primary value or the variant none), and the summary gives each one's RMS and max difference from \
         the primary over the ok rows, as shares of the primary's peak. Compiled:\n{}",
        compiled_variants()
    )
}

/// One line per compiled linkage: its variants.
fn compiled_variants() -> String {
    crate::generated::LINKAGES
        .iter()
        .map(|l| {
            let v: Vec<&str> = l.variants().iter().map(|v| v.name()).collect();
            format!("  {}: {}", l.name(), v.join(", "))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `linkgen estimate`'s flags as the command line gives them.
#[derive(Debug, clap::Parser)]
#[command(name = "estimate", no_binary_name = true, disable_help_flag = true)]
struct EstimateFlags {
    #[command(flatten)]
    args: EstimateArgs,
}

impl EstimateArgs {
    /// The log flags with `estimate`'s own that the reader and the writer take from
    /// them (`--phi-r`, `--compare`) filled in.
    pub fn log_args(&self) -> LogArgs {
        let mut log = self.log.clone();
        log.phi_r = self.phi_r;
        log.compare = self.compare.clone();
        log
    }

    /// These flags with [`EstimateArgs::log_args`] as the log flags.
    fn with_log_fields(mut self) -> Self {
        self.log = self.log_args();
        self
    }

    /// The flags from command-line words (e.g. `["--sigma-length", "1e-4"]`),
    /// checked by the CLI's own parsers, so another front end (Python) takes the
    /// same values and gives the same messages. `--input` names the log in
    /// messages; `--output` is `-`, unused.
    pub fn from_flags(input: &str, words: &[String]) -> Result<EstimateArgs, String> {
        let mut argv: Vec<String> = vec!["--input".into(), input.into(), "--output".into(), "-".into()];
        argv.extend(words.iter().cloned());
        <EstimateFlags as clap::Parser>::try_parse_from(argv)
            .map(|f| f.args.with_log_fields())
            .map_err(|e| {
                let text = e.render().to_string();
                text.lines().next().unwrap_or("").trim_start_matches("error: ").to_string()
            })
    }
}
