//! From sensors to loads: the `estimate` and `weigh` commands and a
//! real-time [`StreamingEstimator`].
//!
//! A log of cylinder lengths, travel and cylinder forces (or chamber pressures)
//! goes through a Savitzky–Golay differentiator (unless the derivatives are
//! logged) and the generated Phi_d2 (Eq. 42) of one variant, row by row. The
//! column set, units, the filter, the edge rule, the uncertainty model and the
//! weighing rule are documented in `docs/estimate.md`.
//!
//! - [`EstimateArgs`] / [`run_estimate`]: `linkgen estimate`, CSV in, CSV out, streaming.
//! - [`WeighArgs`] / [`run_weigh`]: `linkgen weigh`, payload per lift phase.
//! - [`StreamingEstimator`]: one sample at a time, causal, allocation-free per sample.
//! - [`savgol`]: the filter coefficients and their noise covariance.
//! - [`bandwidth`]: the window chosen per channel and row from the data, its bias bound, the noise estimate.

// Numeric kernels index several arrays by one loop variable, and `!(x > y)`
// comparisons are deliberate: they are true for NaN.
#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::manual_is_multiple_of
)]

pub mod bandwidth;
pub mod eval;
pub mod input;
pub(crate) mod lift_phase;
pub mod outcome;
pub mod output;
pub mod pipeline;
pub mod sanity;
pub mod savgol;
pub mod streaming;
pub mod weigh;
pub mod weigh_body;

use std::fmt;
use std::fs::File;
use std::io::{BufReader, BufWriter, IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use csv::ByteRecord;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::runtime::{Linkage, Variant};

pub use eval::{Conditioning, InputCovariance, Status, Strokes};
pub use input::Areas;
pub use outcome::{FailureTally, Shortfall};
pub use output::rejects_path;
pub use pipeline::{Bandwidth, NoiseSd};
pub use streaming::{Output, Sample, StreamingConfig, StreamingEstimator};
pub use weigh::{run_weigh, Cycle, WeighArgs, WeighSummary};
pub use weigh_body::{BodyFit, Method, PayloadModel};

use input::{CellError, Layout, RowDefaults, Travel};
use output::{with_outputs, Dest};
use pipeline::{Engine, FilterConfig, FilterStats, Item, Sink};
use sanity::{Evidence, Limits};

/// Why `estimate` or `weigh` failed. Every message names the file and, for bad
/// input, the line (1-based, the header is line 1) and the column.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    #[error(transparent)]
    Spec(#[from] linkgen_spec::SpecError),
    #[error("no compiled linkage is named `{stem}` (the spec file's stem, from `{}`); compiled: {available}", path.display())]
    LinkageNotCompiled {
        stem: String,
        path: PathBuf,
        available: String,
    },
    #[error("linkage `{linkage}` has no variant `{name}`; variants: {available}")]
    UnknownVariant {
        linkage: String,
        name: String,
        available: String,
    },
    #[error("{0}")]
    Args(String),
    #[error("{action} `{}`: {source}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("`{}`: {source}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("`{}` is empty: expected a header line naming the columns (t, s_v or v_vehicle, l_lift, l_tilt, f_lift and f_tilt or the four pressures; see docs/estimate.md)", path.display())]
    Empty { path: PathBuf },
    #[error("`{}` has a header but no data rows", path.display())]
    NoRows { path: PathBuf },
    #[error("`{}`: missing column(s): {}{}; columns present: {}", path.display(), missing.join(", "), detail.as_deref().map(|d| format!(" ({d})")).unwrap_or_default(), present.join(", "))]
    MissingColumns {
        path: PathBuf,
        missing: Vec<String>,
        present: Vec<String>,
        detail: Option<String>,
    },
    #[error("`{}` line {line}, column `{column}`: `{value}` is not a finite number", path.display())]
    BadCell {
        path: PathBuf,
        line: u64,
        column: String,
        value: String,
    },
    #[error("`{}` line {line}: time goes backwards or repeats: t = {t} after t = {prev_t} on line {prev_line}", path.display())]
    TimeBackwards {
        path: PathBuf,
        line: u64,
        t: f64,
        prev_t: f64,
        prev_line: u64,
    },
    #[error("`{}` line {line}: {found} fields, but the header has {expected}", path.display())]
    FieldCount {
        path: PathBuf,
        line: u64,
        found: usize,
        expected: usize,
    },
    #[error("`{}` line {line}: the last line has {found} of {expected} fields and no newline at its end: the file looks cut short (still being written, or truncated)", path.display())]
    Truncated {
        path: PathBuf,
        line: u64,
        found: usize,
        expected: usize,
    },
    #[error("`{}` line 1: column `{column}` appears twice (columns {first} and {second}); rename or drop one", path.display())]
    DuplicateColumn {
        path: PathBuf,
        column: String,
        first: usize,
        second: usize,
    },
    #[error("`{}`: {hint}", path.display())]
    Units { path: PathBuf, hint: String },
    #[error(transparent)]
    Output(#[from] crate::safe_output::OutputError),
}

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

/// The log-reading flags shared by `estimate` and `weigh`.
#[derive(Debug, Clone, clap::Args)]
pub struct LogArgs {
    /// Linkage spec file; its file stem names the compiled linkage. Default:
    /// model/<model/DEFAULT>.toml.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,

    /// Model variant whose Phi_d2 is evaluated: one of the spec's [[variant]] names.
    #[arg(long, value_name = "NAME", default_value = "model_f", long_help = variant_help())]
    pub variant: String,

    /// The sensor log (CSV with a header; columns in docs/estimate.md); `-` reads stdin.
    #[arg(long, value_name = "LOG.csv")]
    pub input: PathBuf,

    /// Pressure columns (and --sigma-pressure) are in bar instead of Pa.
    #[arg(long)]
    pub bar: bool,

    /// Ground pitch φ0, rad (e.g. 0.05, 3deg), for a log without a `phi0` column. Default 0.
    #[arg(long, value_name = "RAD", value_parser = parse_angle, allow_hyphen_values = true)]
    pub phi0: Option<f64>,

    /// φ_R for `estimate` (its `--phi-r` flag); `weigh` takes the load along gravity.
    #[arg(skip)]
    pub phi_r: Option<f64>,

    /// A fixed Savitzky–Golay window, samples (odd; ≥ 3 for order 2, ≥ 5 for order 3),
    /// instead of the window chosen per channel and row from the data. With --order
    /// alone: 21.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub window: Option<usize>,

    /// Polynomial order of the fixed window, 2 or 3 (default 3; implies --window 21 if alone).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub order: Option<usize>,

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
}

fn parse_max_pressure(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a pressure > 0 bar")),
    }
}

/// `--variant`'s help: the variants of every compiled linkage.
fn variant_help() -> String {
    let per_linkage: Vec<String> = crate::generated::LINKAGES
        .iter()
        .map(|l| {
            let v: Vec<&str> = l.variants().iter().map(|v| v.name()).collect();
            format!("  {}: {}", l.name(), v.join(", "))
        })
        .collect();
    format!(
        "Model variant whose Phi_d2 is evaluated: one of the spec's [[variant]] names. Compiled:\n{}",
        per_linkage.join("\n")
    )
}

/// `linkgen estimate`: loads from a sensor log.
#[derive(Debug, Clone, clap::Args)]
pub struct EstimateArgs {
    #[command(flatten)]
    pub log: LogArgs,

    /// Output CSV: t, f_vehicle, f_buck_x0, f_buck_y0, m_buck3, status [, sd_*]; `-`
    /// streams it to stdout (the summary then goes to stderr).
    #[arg(long, value_name = "LOADS.csv")]
    pub output: PathBuf,

    /// Load direction φ_R in O0, rad (e.g. 4pi/3), for a log without a `phi_r` column.
    /// Default: the spec's [load].phi_r.
    #[arg(long = "phi-r", value_name = "RAD", value_parser = parse_angle, allow_hyphen_values = true)]
    pub phi_r: Option<f64>,
}

/// What was resolved from the spec and the flags.
pub(crate) struct Session {
    pub variant: &'static dyn Variant,
    pub linkage: &'static dyn Linkage,
    pub spec_path: PathBuf,
    pub strokes: Strokes,
    pub areas: Areas,
    pub phi_r_default: Option<f64>,
    pub gravity: f64,
    /// The spec's `[payload]` and the body that carries it (that of `markers.tip`).
    pub payload: Option<linkgen_spec::PayloadSpec>,
    pub payload_body: Option<String>,
    pub bandwidth: pipeline::Bandwidth,
}

pub(crate) fn default_spec_path() -> PathBuf {
    let rel = PathBuf::from(format!("model/{}.toml", crate::generated::DEFAULT_LINKAGE));
    if rel.is_file() {
        rel
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

impl Session {
    pub fn new(args: &LogArgs) -> Result<Self, EstimateError> {
        let spec_path = args.spec.clone().unwrap_or_else(default_spec_path);
        let spec = linkgen_spec::Spec::from_path(&spec_path)?;
        let stem = spec_path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let linkage = crate::generated::linkage(&stem).ok_or_else(|| EstimateError::LinkageNotCompiled {
            stem: stem.clone(),
            path: spec_path.clone(),
            available: crate::generated::LINKAGES
                .iter()
                .map(|l| l.name())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
        if spec.source_hash != linkage.spec_hash() {
            return Err(EstimateError::Args(format!(
                "`{}` differs from the spec the compiled linkage `{}` was generated from; put it in model/ and \
                 run `cargo build` to regenerate",
                spec_path.display(),
                linkage.name()
            )));
        }
        let variant = linkage
            .variants()
            .iter()
            .copied()
            .find(|v| v.name() == args.variant)
            .ok_or_else(|| EstimateError::UnknownVariant {
                linkage: linkage.name().into(),
                name: args.variant.clone(),
                available: linkage
                    .variants()
                    .iter()
                    .map(|v| v.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        // A calibrated parameter set lives as long as the command: leaked once, not per row.
        let variant: &'static dyn Variant = match &args.params {
            None => variant,
            Some(p) => Box::leak(
                crate::identify::params_file::variant_with_file(p, linkage, variant.name())
                    .map_err(EstimateError::Args)?,
            ),
        };
        let bad_spec = || {
            EstimateError::Args(format!(
                "`{}`: the drive needs exactly two cylinders",
                spec_path.display()
            ))
        };
        let strokes = Strokes::from_spec(&spec).ok_or_else(bad_spec)?;
        let areas = Areas::from_spec(&spec).ok_or_else(bad_spec)?;
        let bandwidth = match (args.window, args.order) {
            (None, None) => pipeline::Bandwidth::Auto,
            (w, o) => {
                let (window, order) = (w.unwrap_or(21), o.unwrap_or(3));
                if order != 2 && order != 3 {
                    return Err(EstimateError::Args(format!("--order must be 2 or 3, got {order}")));
                }
                if window % 2 == 0 || window < order + 1 || window > 2001 {
                    return Err(EstimateError::Args(format!(
                        "--window must be odd, at least {} for order {} and at most 2001; got {}",
                        if order == 2 { 3 } else { 5 },
                        order,
                        window
                    )));
                }
                pipeline::Bandwidth::Fixed { window, order }
            }
        };
        Ok(Session {
            variant,
            linkage,
            spec_path,
            strokes,
            areas,
            phi_r_default: spec.load.as_ref().map(|l| l.phi_r),
            gravity: spec.gravity(),
            payload: spec.payload.clone(),
            payload_body: spec.bodies_of_point(&spec.markers.tip).first().map(|b| b.to_string()),
            bandwidth,
        })
    }
}

/// Rejected lines, streamed to `<output>.rejects.csv` (its temporary file).
pub(crate) struct Rejects {
    wtr: csv::Writer<BufWriter<File>>,
    pub count: u64,
}

impl Rejects {
    fn create(tmp: &Path) -> Result<Self, EstimateError> {
        let f = File::create(tmp).map_err(|source| EstimateError::Io {
            action: "creating",
            path: tmp.into(),
            source,
        })?;
        let mut wtr = csv::Writer::from_writer(BufWriter::new(f));
        wtr.write_record(["line", "reason"])
            .map_err(|source| EstimateError::Csv {
                path: tmp.into(),
                source,
            })?;
        Ok(Rejects { wtr, count: 0 })
    }
    fn push(&mut self, line: u64, reason: &str) -> Result<(), csv::Error> {
        self.count += 1;
        self.wtr.write_record([line.to_string().as_str(), reason])
    }
    fn finish(self, tmp: &Path) -> Result<(), EstimateError> {
        let mut w = self.wtr.into_inner().map_err(|e| EstimateError::Io {
            action: "writing",
            path: tmp.into(),
            source: std::io::Error::other(e.to_string()),
        })?;
        w.flush().map_err(|source| EstimateError::Io {
            action: "writing",
            path: tmp.into(),
            source,
        })
    }
}

/// What reading a log found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadStats {
    /// Data lines read (excluding the header).
    pub lines: u64,
    /// Lines rejected (only with --keep-going).
    pub rejected: u64,
    /// Rows whose fit window was unevenly sampled (fit in actual times).
    pub uneven_windows: u64,
    /// Segments, the windows chosen and the noise used.
    pub filter: FilterStats,
    /// Derivative channels estimated by the filter (names), and the rest given.
    pub filtered: Vec<&'static str>,
    pub notes: Vec<String>,
    pub bytes: u64,
}

/// Reads a log row by row into `sink`. The one reader for both commands.
pub(crate) fn process(
    s: &Session,
    args: &LogArgs,
    weigh_mode: bool,
    sink: &mut dyn Sink,
    mut rejects: Option<&mut Rejects>,
) -> Result<ReadStats, EstimateError> {
    let path = &args.input;
    // `-` is stdin, of unknown size (no progress bar).
    let (source, size): (Box<dyn Read + Send>, Option<u64>) = if crate::safe_output::is_stdio(path) {
        (Box::new(std::io::stdin()), None)
    } else {
        let file = File::open(path).map_err(|source| EstimateError::Io {
            action: "opening",
            path: path.clone(),
            source,
        })?;
        let size = file.metadata().map(|m| m.len()).unwrap_or(0);
        if size == 0 {
            return Err(EstimateError::Empty { path: path.clone() });
        }
        (Box::new(file), Some(size))
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .buffer_capacity(1 << 16)
        .from_reader(Tail::new(BufReader::with_capacity(1 << 16, source)));
    let csv_err = |source| EstimateError::Csv {
        path: path.clone(),
        source,
    };
    let headers = rdr.headers().map_err(csv_err)?.clone();
    if headers.iter().all(|h| h.trim().is_empty()) {
        return Err(EstimateError::Empty { path: path.clone() });
    }
    if let Some((column, first, second)) = input::duplicate_column(&headers) {
        return Err(EstimateError::DuplicateColumn {
            path: path.clone(),
            column,
            first,
            second,
        });
    }
    let layout = Layout::from_headers(&headers).map_err(|e| EstimateError::MissingColumns {
        path: path.clone(),
        missing: e.missing,
        present: e.present,
        detail: e.detail,
    })?;
    let mut notes = layout.notes.clone();
    let pressures = matches!(layout.forces, input::Forces::Pressures(_));
    let pressure_scale = if args.bar { 1e5 } else { 1.0 };
    if args.sigma_force.is_some() && pressures {
        return Err(EstimateError::Args(
            "--sigma-force applies to force columns; this log has pressures: use --sigma-pressure".into(),
        ));
    }
    if args.sigma_pressure.is_some() && !pressures {
        return Err(EstimateError::Args(
            "--sigma-pressure applies to pressure columns; this log has forces: use --sigma-force".into(),
        ));
    }
    let phi_r = match (layout.phi_r, args.phi_r, s.phi_r_default) {
        _ if weigh_mode => 0.0, // replaced per row by the direction of gravity
        (Some(_), Some(_), _) => {
            notes.push("--phi-r ignored: the log has a `phi_r` column".into());
            0.0
        }
        (Some(_), None, _) => 0.0,
        (None, Some(v), _) | (None, None, Some(v)) => v,
        (None, None, None) => {
            return Err(EstimateError::Args(format!(
                "no load direction: the log has no `phi_r` column, --phi-r is not given and `{}` has no [load].phi_r",
                s.spec_path.display()
            )))
        }
    };
    if weigh_mode && (layout.phi_r.is_some() || args.phi_r.is_some()) {
        notes.push("phi_r ignored: `weigh` takes the load along gravity".into());
    }
    if layout.phi0.is_some() && args.phi0.is_some() {
        notes.push("--phi0 ignored: the log has a `phi0` column".into());
    }
    let defaults = RowDefaults {
        phi0: args.phi0.unwrap_or(0.0),
        phi_r,
        pressure_scale,
    };
    let any_noise = [
        args.sigma_length,
        args.sigma_pressure,
        args.sigma_force,
        args.sigma_sv,
        args.sigma_phi0,
    ]
    .iter()
    .any(|x| x.is_some())
        || args.sd;
    let force_sd = match args.sigma_pressure {
        Some(sp) => [
            Some(s.areas.force_sd(0, sp * pressure_scale)),
            Some(s.areas.force_sd(1, sp * pressure_scale)),
        ],
        None => [args.sigma_force; 2],
    };
    let stated = [
        args.sigma_sv,
        args.sigma_length,
        args.sigma_length,
        force_sd[0],
        force_sd[1],
    ];
    let noise = any_noise.then(|| NoiseSd {
        channel: [0.0; 3],
        force: [0.0; 2],
        phi0: args.sigma_phi0.unwrap_or(0.0),
        phi0_constant: layout.phi0.is_none(),
    });
    let cfg = FilterConfig {
        bandwidth: s.bandwidth,
        stated,
        conditioning: eval::Conditioning {
            max_cond: args.max_cond,
            max_sd_buck: args.max_sd_buck,
            max_sd_share: args
                .max_sd_share
                .or((!weigh_mode).then_some(eval::DEFAULT_MAX_SD_SHARE))
                .filter(|s| s.is_finite()),
            scale: [0.0; 2],
        },
        given: [
            layout.given[0].is_some(),
            layout.given[1].is_some(),
            layout.given[2].is_some(),
        ],
        travel_velocity: matches!(layout.travel, Travel::Velocity(_)),
        noise,
    };
    let filtered: Vec<&'static str> = ["s_v", "l_lift", "l_tilt"]
        .iter()
        .zip(cfg.given)
        .filter(|(_, g)| !g)
        .map(|(n, _)| *n)
        .collect();
    let mut engine = Engine::new(s.variant, s.strokes.clone(), cfg)?;

    let limits = Limits::new(&s.areas, &s.strokes, args.max_pressure, pressure_scale);
    let mut rdr = rdr;
    let pb = if let (true, Some(size)) = (std::io::stderr().is_terminal(), size) {
        let pb = ProgressBar::with_draw_target(Some(size), ProgressDrawTarget::stderr());
        pb.set_style(
            ProgressStyle::with_template("{spinner} {bytes}/{total_bytes} [{bar:40}] {bytes_per_sec} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Some(pb)
    } else {
        None
    };

    // The reader thread parses and checks lines into batches; this thread runs
    // the filter, Phi_d2 and the sink. Memory: a few batches in flight.
    let keep_going = rejects.is_some();
    let ctx = ReadCtx {
        path,
        layout: &layout,
        areas: &s.areas,
        defaults,
        keep_going,
        weigh_mode,
        limits: &limits,
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<Parsed>, EstimateError>>(4);
    let pb_ref = pb.as_ref();
    let (lines, evidence) = std::thread::scope(|scope| -> Result<(u64, Evidence), EstimateError> {
        let reader = scope.spawn(move || read_lines(&mut rdr, &ctx, pb_ref, &tx));
        let consumed = (|| -> Result<(), EstimateError> {
            for batch in rx.iter() {
                for p in batch? {
                    match p {
                        Parsed::Good(row) => engine.push_good(row, sink)?,
                        Parsed::Reject { line, reason } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &reason).map_err(csv_err)?;
                            }
                        }
                        Parsed::BadCell { line, t, column, value } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &format!("column `{column}`: `{value}` is not a finite number"))
                                    .map_err(csv_err)?;
                            }
                            engine.push_bad(line, t, Status::BadInput(column), sink)?;
                        }
                        Parsed::OutOfRange {
                            line,
                            t,
                            column,
                            reason,
                        } => {
                            if let Some(r) = rejects.as_deref_mut() {
                                r.push(line, &format!("column `{column}`: {reason}")).map_err(csv_err)?;
                            }
                            engine.push_bad(line, t, Status::BadInput(column), sink)?;
                        }
                    }
                }
            }
            Ok(())
        })();
        // On an early stop the receiver is dropped here, so the reader stops too.
        drop(rx);
        let lines = reader
            .join()
            .map_err(|_| EstimateError::Args("the reader thread panicked".into()))?;
        consumed?;
        Ok(lines)
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    engine.finish(sink)?;
    if lines == 0 {
        return Err(EstimateError::NoRows { path: path.clone() });
    }
    if let Some(hint) = evidence.diagnose(&limits, &s.areas, args.bar) {
        return Err(EstimateError::Units {
            path: path.clone(),
            hint,
        });
    }
    Ok(ReadStats {
        lines,
        rejected: rejects.map_or(0, |r| r.count),
        uneven_windows: engine.stats.uneven_windows,
        filter: engine.stats.clone(),
        filtered,
        notes,
        bytes: size.unwrap_or(0),
    })
}

/// Remembers the last byte read, so that a last line without a newline is known.
struct Tail<R> {
    inner: R,
    last: Option<u8>,
}

impl<R> Tail<R> {
    fn new(inner: R) -> Self {
        Tail { inner, last: None }
    }
}

impl<R: Read> Read for Tail<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        if n > 0 {
            self.last = Some(buf[n - 1]);
        }
        Ok(n)
    }
}

/// One checked line from the reader thread.
enum Parsed {
    Good(input::Row),
    /// A usable time but an unusable cell (--keep-going): a `bad_input` row.
    BadCell {
        line: u64,
        t: f64,
        column: &'static str,
        value: String,
    },
    /// A line without a usable time (--keep-going): only in the rejects file.
    Reject {
        line: u64,
        reason: String,
    },
    /// A value beyond its plausibility limit (sanity.rs): a `bad_input` row, in
    /// every mode (a sensor glitch, not a broken file).
    OutOfRange {
        line: u64,
        t: f64,
        column: &'static str,
        reason: String,
    },
}

struct ReadCtx<'a> {
    path: &'a Path,
    layout: &'a Layout,
    areas: &'a Areas,
    defaults: RowDefaults,
    keep_going: bool,
    weigh_mode: bool,
    limits: &'a Limits,
}

const BATCH: usize = 4096;

/// Reads every line, checks fields, numbers and time order, and sends batches.
/// Returns the number of data lines read (0 after a fatal error, which is sent)
/// and the log-wide unit evidence.
fn read_lines<R: std::io::Read>(
    rdr: &mut csv::Reader<Tail<R>>,
    c: &ReadCtx<'_>,
    pb: Option<&ProgressBar>,
    tx: &std::sync::mpsc::SyncSender<Result<Vec<Parsed>, EstimateError>>,
) -> (u64, Evidence) {
    let path = c.path;
    let n_fields = c.layout.headers.len();
    let mut rec = ByteRecord::new();
    let mut lines = 0u64;
    let mut last_t: Option<(f64, u64)> = None;
    let mut batch = Vec::with_capacity(BATCH);
    let mut evidence = Evidence::default();
    // The last record, if it had too few fields: (line, fields).
    let mut short_last: Option<(u64, usize)> = None;
    let fail = |e: EstimateError| {
        let _ = tx.send(Err(e));
        (0, Evidence::default())
    };
    // A short last record without a newline after it: a file cut short.
    let truncated = |rdr: &csv::Reader<Tail<R>>, short: Option<(u64, usize)>| match short {
        Some((line, found)) if rdr.get_ref().last.is_some_and(|b| b != b'\n' && b != b'\r') => {
            Some(EstimateError::Truncated {
                path: path.into(),
                line,
                found,
                expected: n_fields,
            })
        }
        _ => None,
    };
    loop {
        match rdr.read_byte_record(&mut rec) {
            Ok(false) => {
                if let Some(e) = truncated(rdr, short_last) {
                    return fail(e);
                }
                break;
            }
            Ok(true) => {}
            Err(e) => {
                // An I/O or quoting problem: reject the record or stop.
                match e.position() {
                    Some(p) if c.keep_going => {
                        lines += 1;
                        batch.push(Parsed::Reject {
                            line: p.line(),
                            reason: format!("unreadable record: {e}"),
                        });
                        continue;
                    }
                    _ => {
                        return fail(EstimateError::Csv {
                            path: path.into(),
                            source: e,
                        })
                    }
                }
            }
        }
        lines += 1;
        let line = rec.position().map(|p| p.line()).unwrap_or(lines + 1);
        short_last = (rec.len() < n_fields).then_some((line, rec.len()));
        if rec.len() != n_fields {
            if !c.keep_going && short_last.is_some() {
                // Look ahead: is this the file's cut-short end?
                let mut next = ByteRecord::new();
                if let Ok(false) = rdr.read_byte_record(&mut next) {
                    if let Some(e) = truncated(rdr, short_last) {
                        return fail(e);
                    }
                }
            }
            if c.keep_going {
                batch.push(Parsed::Reject {
                    line,
                    reason: format!("{} fields, the header has {n_fields}", rec.len()),
                });
            } else {
                return fail(EstimateError::FieldCount {
                    path: path.into(),
                    line,
                    found: rec.len(),
                    expected: n_fields,
                });
            }
        } else {
            match c.layout.time(&rec) {
                Err(e) => {
                    if c.keep_going {
                        batch.push(Parsed::Reject {
                            line,
                            reason: format!("column `t`: `{}` is not a finite number", e.value),
                        });
                    } else {
                        return fail(bad_cell(path, line, &e));
                    }
                }
                Ok(t) => {
                    match last_t {
                        Some((prev_t, prev_line)) if !(t > prev_t) => {
                            if c.keep_going {
                                batch.push(Parsed::Reject {
                                line,
                                reason: format!("time goes backwards or repeats: t = {t} after t = {prev_t} on line {prev_line}"),
                            });
                            } else {
                                return fail(EstimateError::TimeBackwards {
                                    path: path.into(),
                                    line,
                                    t,
                                    prev_t,
                                    prev_line,
                                });
                            }
                        }
                        _ => {
                            last_t = Some((t, line));
                            match c.layout.values(&rec, t, line, c.areas, &c.defaults) {
                                Ok(mut row) => {
                                    if c.weigh_mode {
                                        row.phi_r = weigh::gravity_direction(row.phi0);
                                    }
                                    match c.limits.check(c.layout, &rec, &row, &mut evidence) {
                                        None => batch.push(Parsed::Good(row)),
                                        Some(o) => batch.push(Parsed::OutOfRange {
                                            line,
                                            t,
                                            column: o.column,
                                            reason: o.reason,
                                        }),
                                    }
                                }
                                Err(e) if c.keep_going => batch.push(Parsed::BadCell {
                                    line,
                                    t,
                                    column: e.column,
                                    value: e.value,
                                }),
                                Err(e) => return fail(bad_cell(path, line, &e)),
                            }
                        }
                    }
                }
            }
        }
        if batch.len() == BATCH {
            if let Some(pb) = pb {
                pb.set_position(rdr.position().byte());
            }
            if tx
                .send(Ok(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))))
                .is_err()
            {
                return (lines, evidence); // the consumer stopped
            }
        }
    }
    if !batch.is_empty() {
        let _ = tx.send(Ok(batch));
    }
    (lines, evidence)
}

fn bad_cell(path: &Path, line: u64, e: &CellError) -> EstimateError {
    EstimateError::BadCell {
        path: path.into(),
        line,
        column: e.column.to_string(),
        value: e.value.clone(),
    }
}

/// Counts of output statuses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatusCounts {
    pub ok: u64,
    pub out_of_stroke: u64,
    pub no_assembly: u64,
    pub singular: u64,
    pub ill_conditioned: u64,
    pub bad_input: u64,
}

impl StatusCounts {
    pub fn add(&mut self, s: &Status) {
        match s {
            Status::Ok => self.ok += 1,
            Status::OutOfStroke(_) => self.out_of_stroke += 1,
            Status::NoAssembly(_) => self.no_assembly += 1,
            Status::Singular => self.singular += 1,
            Status::IllConditioned => self.ill_conditioned += 1,
            Status::BadInput(_) => self.bad_input += 1,
        }
    }
    pub fn total(&self) -> u64 {
        self.ok + self.out_of_stroke + self.no_assembly + self.singular + self.ill_conditioned + self.bad_input
    }
}

/// The time spans of consecutive `ill_conditioned` rows, (first t, last t).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spans {
    pub spans: Vec<(f64, f64)>,
    open: bool,
}

impl Spans {
    pub fn add(&mut self, t: f64, flagged: bool) {
        match (flagged, self.open) {
            (true, true) => {
                if let Some(s) = self.spans.last_mut() {
                    s.1 = t;
                }
            }
            (true, false) => self.spans.push((t, t)),
            _ => {}
        }
        self.open = flagged;
    }
}

impl fmt::Display for Spans {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 8;
        let list: Vec<String> = self
            .spans
            .iter()
            .take(SHOWN)
            .map(|(a, b)| format!("{a}–{b} s"))
            .collect();
        write!(f, "{}", list.join(", "))?;
        if self.spans.len() > SHOWN {
            write!(f, " and {} more", self.spans.len() - SHOWN)?;
        }
        Ok(())
    }
}

/// The summary line of the derivative filter.
pub(crate) fn describe_filter(f: &mut fmt::Formatter<'_>, read: &ReadStats, bandwidth: &Bandwidth) -> fmt::Result {
    if read.filtered.is_empty() {
        return writeln!(f, "  derivatives: all logged");
    }
    let st = &read.filter;
    match bandwidth {
        Bandwidth::Fixed { window, order } => writeln!(
            f,
            "  derivatives of {}: Savitzky–Golay, fixed window {window}, order {order} (central; one-sided in the first/last {} rows of a segment)",
            read.filtered.join(", "),
            window / 2
        )?,
        Bandwidth::Auto => {
            writeln!(
                f,
                "  derivatives of {}: Savitzky–Golay, window and order chosen per channel and row (window/order {})",
                read.filtered.join(", "),
                bandwidth::LADDER.map(|(n, p)| format!("{n}/{p}")).join(", ")
            )?;
            for (c, name) in ["s_v", "l_lift", "l_tilt"].iter().enumerate() {
                let n: u64 = st.window_counts[c].iter().sum();
                if n > 0 {
                    let share: Vec<String> = st.window_counts[c]
                        .iter()
                        .zip(bandwidth::LADDER)
                        .filter(|(k, _)| **k > 0)
                        .map(|(k, (w, p))| format!("{w}/{p}: {:.1} %", 100.0 * *k as f64 / n as f64))
                        .collect();
                    writeln!(f, "    {name}: {}", share.join(", "))?;
                }
            }
        }
    }
    if let Some(n) = st.noise {
        let names = ["s_v", "l_lift", "l_tilt", "f_lift", "f_tilt"];
        let list: Vec<String> = names
            .iter()
            .zip(n)
            .zip(st.estimated)
            .map(|((name, v), e)| format!("{name} {v:.3e}{}", if e { " (estimated)" } else { "" }))
            .collect();
        writeln!(f, "  noise 1σ: {}", list.join(", "))?;
    }
    if st.uneven_windows > 0 {
        writeln!(
            f,
            "  {} fits in actual times (uneven sampling, gaps or a short log)",
            st.uneven_windows
        )?;
    }
    if st.segments > 1 {
        writeln!(
            f,
            "  {} segments: gaps longer than half the widest window split the log",
            st.segments
        )?;
    }
    Ok(())
}

/// The outcome of `linkgen estimate` (printable).
#[derive(Debug, Clone)]
pub struct Summary {
    pub input: PathBuf,
    pub output: PathBuf,
    pub rejects: Option<PathBuf>,
    pub linkage: String,
    pub variant: String,
    pub read: ReadStats,
    pub rows_written: u64,
    pub status: StatusCounts,
    pub with_sd: bool,
    pub bandwidth: Bandwidth,
    /// Time spans of the `ill_conditioned` rows.
    pub ill_conditioned: Spans,
    pub seconds: f64,
    /// Rows without an estimate, by reason.
    pub failures: FailureTally,
    pub max_failed_share: f64,
}

impl Summary {
    /// Why the run should exit non-zero (outcome.rs), if it should.
    pub fn shortfall(&self) -> Option<Shortfall> {
        outcome::judge(&self.failures, self.max_failed_share)
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "estimate: {} / {} on `{}`",
            self.linkage,
            self.variant,
            self.input.display()
        )?;
        writeln!(
            f,
            "  {} lines read, {} rows written to `{}`{}",
            self.read.lines,
            self.rows_written,
            self.output.display(),
            if self.with_sd { " (with 1σ columns)" } else { "" }
        )?;
        let s = &self.status;
        writeln!(
            f,
            "  status: ok {}, ill_conditioned {}, out_of_stroke {}, no_assembly {}, singular {}, bad_input {}",
            s.ok, s.ill_conditioned, s.out_of_stroke, s.no_assembly, s.singular, s.bad_input
        )?;
        writeln!(f, "  {}", self.failures)?;
        if s.ill_conditioned > 0 {
            writeln!(
                f,
                "  ill_conditioned (values written, not to be trusted): {} rows over {}",
                s.ill_conditioned, self.ill_conditioned
            )?;
        }
        describe_filter(f, &self.read, &self.bandwidth)?;
        if let Some(r) = &self.rejects {
            writeln!(
                f,
                "  {} lines rejected, listed in `{}`",
                self.read.rejected,
                r.display()
            )?;
        }
        for n in &self.read.notes {
            writeln!(f, "  note: {n}")?;
        }
        let rate = if self.seconds > 0.0 {
            self.read.lines as f64 / self.seconds
        } else {
            0.0
        };
        write!(f, "  {:.2} s ({:.0} rows/s)", self.seconds, rate)
    }
}

/// Shortest round-trip decimal of a finite f64.
fn push_f64(rec: &mut ByteRecord, buf: &mut ryu::Buffer, x: f64) {
    rec.push_field(buf.format_finite(x).as_bytes());
}

/// The `estimate` sink: one CSV row per input row.
struct CsvSink<W: Write> {
    wtr: csv::Writer<W>,
    rec: ByteRecord,
    buf: ryu::Buffer,
    with_sd: bool,
    counts: StatusCounts,
    spans: Spans,
    rows: u64,
    status_buf: String,
}

impl<W: Write> CsvSink<W> {
    fn new(w: W, with_sd: bool) -> Result<Self, csv::Error> {
        let mut wtr = csv::WriterBuilder::new().buffer_capacity(1 << 16).from_writer(w);
        let mut h = vec!["t", "f_vehicle", "f_buck_x0", "f_buck_y0", "m_buck3", "status"];
        if with_sd {
            h.extend(["sd_f_vehicle", "sd_f_buck_x0", "sd_f_buck_y0", "sd_m_buck3"]);
        }
        h.push("cond");
        wtr.write_record(&h)?;
        Ok(CsvSink {
            wtr,
            rec: ByteRecord::new(),
            buf: ryu::Buffer::new(),
            with_sd,
            counts: StatusCounts::default(),
            spans: Spans::default(),
            rows: 0,
            status_buf: String::new(),
        })
    }

    fn write(
        &mut self,
        t: f64,
        status: &Status,
        est: Option<[f64; 4]>,
        sd: Option<[f64; 4]>,
        cond: f64,
    ) -> Result<(), csv::Error> {
        use std::fmt::Write as _;
        self.rec.clear();
        push_f64(&mut self.rec, &mut self.buf, t);
        match est {
            Some(v) => v.iter().for_each(|x| push_f64(&mut self.rec, &mut self.buf, *x)),
            None => (0..4).for_each(|_| self.rec.push_field(b"")),
        }
        if status.is_ok() {
            self.rec.push_field(b"ok");
        } else {
            self.status_buf.clear();
            let _ = write!(self.status_buf, "{status}");
            self.rec.push_field(self.status_buf.as_bytes());
        }
        if self.with_sd {
            match sd {
                Some(v) => v.iter().for_each(|x| push_f64(&mut self.rec, &mut self.buf, *x)),
                None => (0..4).for_each(|_| self.rec.push_field(b"")),
            }
        }
        if cond.is_finite() {
            push_f64(&mut self.rec, &mut self.buf, cond);
        } else {
            self.rec.push_field(if cond.is_nan() { b"" } else { b"inf" });
        }
        self.counts.add(status);
        self.spans.add(t, *status == Status::IllConditioned);
        self.rows += 1;
        self.wtr.write_byte_record(&self.rec)
    }
}

/// One output row, handed to the writer thread.
#[derive(Debug, Clone, Copy)]
struct OutRec {
    t: f64,
    status: Status,
    est: Option<[f64; 4]>,
    sd: Option<[f64; 4]>,
    cond: f64,
}

/// The engine's sink for `estimate`: batches rows for the writer thread.
struct ChannelSink {
    batch: Vec<OutRec>,
    tx: std::sync::mpsc::SyncSender<Vec<OutRec>>,
}

impl ChannelSink {
    fn send(&mut self) -> Result<(), EstimateError> {
        let b = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        // A closed channel means the writer failed; its error is reported instead.
        self.tx
            .send(b)
            .map_err(|_| EstimateError::Args("the output writer stopped".into()))
    }
}

impl Sink for ChannelSink {
    fn item(&mut self, item: Item<'_>) -> Result<(), EstimateError> {
        let r = match item {
            Item::Good(e) => OutRec {
                t: e.row.t,
                status: e.eval.status,
                est: e
                    .eval
                    .estimate
                    .map(|x| [x.f_vehicle, x.f_buck_x0, x.f_buck_y0, x.m_buck3]),
                sd: e.eval.sd,
                cond: e.eval.cond,
            },
            Item::Bad { t, status, .. } => OutRec {
                t,
                status,
                est: None,
                sd: None,
                cond: f64::NAN,
            },
        };
        self.batch.push(r);
        if self.batch.len() == BATCH {
            self.send()?;
        }
        Ok(())
    }
}

/// The writer thread: formats and writes every row, then flushes and syncs.
fn write_output(
    dest: &Dest,
    with_sd: bool,
    rx: std::sync::mpsc::Receiver<Vec<OutRec>>,
) -> Result<(u64, StatusCounts, Spans), EstimateError> {
    let tmp = dest.label();
    let f = dest.open()?;
    let csv_err = |source| EstimateError::Csv {
        path: tmp.into(),
        source,
    };
    let mut sink = CsvSink::new(BufWriter::with_capacity(1 << 16, f), with_sd).map_err(csv_err)?;
    for batch in rx {
        for r in batch {
            sink.write(r.t, &r.status, r.est, r.sd, r.cond).map_err(csv_err)?;
        }
    }
    let CsvSink {
        wtr,
        rows,
        counts,
        spans,
        ..
    } = sink;
    let w = wtr.into_inner().map_err(|e| EstimateError::Io {
        action: "writing",
        path: tmp.into(),
        source: std::io::Error::other(e.to_string()),
    })?;
    // The commit syncs a file before its rename.
    w.into_inner().map_err(|e| EstimateError::Io {
        action: "writing",
        path: tmp.into(),
        source: e.into_error(),
    })?;
    Ok((rows, counts, spans))
}

/// `linkgen estimate`: reads `--input` row by row, writes `--output` (via a
/// temporary file renamed on success), and with `--keep-going` the rejects file.
/// Three threads: reading and parsing, filter and Phi_d2, formatting and writing.
pub fn run_estimate(args: &EstimateArgs) -> Result<Summary, EstimateError> {
    let start = Instant::now();
    let mut log = args.log.clone();
    log.phi_r = args.phi_r;
    let log = &log;
    let s = Session::new(log)?;
    let with_sd = [
        log.sigma_length,
        log.sigma_pressure,
        log.sigma_force,
        log.sigma_sv,
        log.sigma_phi0,
    ]
    .iter()
    .any(|x| x.is_some())
        || log.sd;
    let inputs = [log.input.as_path(), s.spec_path.as_path()];
    let ((mut read, rows, status, failures, spans), stale) =
        with_outputs(&args.output, &inputs, log.keep_going, |dest, rejects| {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<OutRec>>(4);
            std::thread::scope(|scope| {
                let writer = scope.spawn(move || write_output(dest, with_sd, rx));
                let mut sink = ChannelSink {
                    batch: Vec::with_capacity(BATCH),
                    tx,
                };
                let mut tally = outcome::TallySink {
                    inner: &mut sink,
                    tally: FailureTally::default(),
                };
                let read = process(&s, log, false, &mut tally, rejects).and_then(|r| {
                    let failures = std::mem::take(&mut tally.tally);
                    sink.send()?;
                    Ok((r, failures))
                });
                drop(sink);
                let written = writer
                    .join()
                    .map_err(|_| EstimateError::Args("the writer thread panicked".into()))?;
                match (read, written) {
                    (_, Err(e)) => Err(e),
                    (Err(e), _) => Err(e),
                    (Ok((read, failures)), Ok((rows, counts, spans))) => Ok((read, rows, counts, failures, spans)),
                }
            })
        })?;
    read.notes.extend(stale);
    Ok(Summary {
        input: log.input.clone(),
        output: args.output.clone(),
        rejects: log.keep_going.then(|| rejects_path(&args.output)),
        linkage: s.linkage.name().into(),
        variant: s.variant.name().into(),
        read,
        rows_written: rows,
        status,
        with_sd,
        bandwidth: s.bandwidth,
        ill_conditioned: spans,
        seconds: start.elapsed().as_secs_f64(),
        failures,
        max_failed_share: log.max_failed_share,
    })
}
