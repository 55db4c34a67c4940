//! The linkgen command line.
//!
//! `linkgen` with no arguments runs the paper's validation (Section 5) on the default
//! linkage (`model/DEFAULT`, the reverse six-bar) and writes `out/`; `linkgen validate`
//! does the same with options. Later subcommands (`estimate`, `weigh`) go beside it.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use linkgen::paper::{self, PRINTED_PHI_R};
use linkgen::report::table1_text;
use linkgen::trajectory::LoadProfile;
use linkgen::validation::{
    self, default_spec_path, OutputOptions, Progress, Setup, Validation, ValidationConfig,
};

#[derive(Debug, Parser)]
#[command(
    name = "linkgen",
    version,
    about = "Generated dynamics of wheel-loader working mechanisms (Liang et al., Machines 2023, 11, 9)",
    long_about = "Generated dynamics of wheel-loader working mechanisms (Liang et al., Machines 2023, 11, 9).\n\n\
                  With no subcommand, runs `validate` (its flags may be given without the subcommand \
                  name): the paper's Section 5 validation on the default linkage, written to out/.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,

    /// The `validate` flags, for running without a subcommand.
    #[command(flatten)]
    validate: ValidateArgs,

    /// Replace existing output files that linkgen did not write (another log, a
    /// result edited by hand). Without it such a file is refused and left as it is.
    #[arg(long, global = true)]
    overwrite: bool,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the paper's validation (Section 5): inverse kinematics of the planned tip path,
    /// kinematic check against the reference simulator (Figs. 10-11), dynamic check of
    /// every variant (Table 1, Figs. 13-16) and the paper's accuracy claim; writes
    /// report.md, CSV files, summary.json and figures.
    Validate(ValidateArgs),
    /// Estimate loads from a logged CSV (streaming): F_vehicle, F_buck, 3M_buck per row with
    /// a status and optional 1-sigma columns (docs/estimate.md).
    #[command(after_help = EXIT_CODES)]
    Estimate(linkgen::estimate::EstimateArgs),
    /// Weigh the payload of every lift phase in a logged CSV, with its 1-sigma (docs/estimate.md).
    #[command(after_help = EXIT_CODES)]
    Weigh(linkgen::estimate::WeighArgs),
    /// Calibrate the masses, centres of mass and inertias from logs without a load: base
    /// parameters by robust least squares, written as a params file for --params (README).
    Identify(linkgen::identify::IdentifyArgs),
}

/// The exit codes of `estimate` and `weigh` (src/estimate/outcome.rs).
const EXIT_CODES: &str = "Exit codes: 0 success; 1 error (bad input or arguments, refused output, unit mistake, I/O); \
2 usage error; 3 no row has an estimate (weigh: no cycle weighed); 4 more than --max-failed-share of the rows \
failed; 128+n stopped by signal n (temporary files removed).";

#[derive(Debug, Clone, Default, Args)]
struct ValidateArgs {
    /// Linkage spec file. Its file stem names the compiled linkage (model/<stem>.toml is
    /// compiled in at build time). Default: the linkage named in model/DEFAULT.
    #[arg(long, value_name = "PATH")]
    spec: Option<PathBuf>,

    /// Variants to evaluate, comma-separated (e.g. model_1,model_n). Default: all the
    /// spec's variants. A claim of the spec's [comparison] is checked only when every
    /// variant it names is evaluated.
    #[arg(long, value_name = "A,B,...", value_delimiter = ',')]
    variants: Vec<String>,

    /// Output folder (created if missing; linkgen's own earlier outputs in it are replaced, any other file at an output's name is refused unless --overwrite).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,

    /// ζ, the cardioid's characteristic coefficient (Eq. 43), m. Default: the spec's
    /// [trajectory].zeta, else the paper's 1 m.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    zeta: Option<f64>,

    /// t_max, the duration of the cycle, s. Default: [trajectory].t_max, else 10 s.
    #[arg(long = "t-max", value_name = "S", allow_negative_numbers = true)]
    t_max: Option<f64>,

    /// θ_tip1, the bucket attitude at t_max/2 (Eq. 44), rad (accepts e.g. 0.6, pi/5,
    /// 30deg). Default: [trajectory].attitude_peak, else 0.6 rad.
    #[arg(long, value_name = "RAD", value_parser = linkgen::trajectory::parse_angle, allow_hyphen_values = true)]
    attitude_peak: Option<f64>,

    /// ξ, the added bucket force's characteristic coefficient, N. Default: [load].xi,
    /// else 50000 N.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    xi: Option<f64>,

    /// The added force's time law: sin_pi_t (ξ sin(πt), as printed), sin_pi_t_over_tmax
    /// (ξ sin(πt/t_max), the "from 0 to 50 kN" reading) or constant (ξ). Default:
    /// [load].profile, else sin_pi_t.
    #[arg(long, value_name = "NAME")]
    profile: Option<LoadProfile>,

    /// Load direction(s) φ_R from +x0, rad, comma-separated (accepts 4.18879, 4pi/3,
    /// 4*pi/3, 240deg); one dynamic run each, the first is the main run. The printed
    /// 3π/2 is always run as well. Default: [load].phi_r, else 4π/3.
    #[arg(long = "phi-r", value_name = "RAD,...", value_delimiter = ',', value_parser = linkgen::trajectory::parse_angle,
          allow_hyphen_values = true)]
    phi_r: Vec<f64>,

    /// Ground pitch φ0, rad (> 0: travel in +x is uphill; accepts e.g. 0.05, -2deg).
    /// Default: 0.
    #[arg(long, value_name = "RAD", value_parser = linkgen::trajectory::parse_angle, allow_hyphen_values = true)]
    phi0: Option<f64>,

    /// Samples over [0, t_max], both ends included (at least 2). Default: 1001.
    #[arg(long, value_name = "N")]
    samples: Option<usize>,

    /// Skip the figures (report.md, CSV and summary.json are still written).
    #[arg(long)]
    no_plots: bool,

    /// Parameter file (e.g. from `linkgen identify`) applied on top of the spec's
    /// masses, centres of mass and inertias, in the reference simulator and in every
    /// variant: the validation of a calibrated machine.
    #[arg(long, value_name = "PARAMS.toml")]
    params: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C / SIGTERM remove the temporary outputs (exit 128 + signal).
    linkgen::safe_output::install_signal_cleanup();
    linkgen::safe_output::allow_overwrite(cli.overwrite);
    let result = match cli.command {
        None => validate(&cli.validate).map(|()| None),
        Some(Command::Validate(args)) => validate(&args).map(|()| None),
        Some(Command::Estimate(args)) => linkgen::estimate::run_estimate(&args)
            .map(|summary| {
                report(&summary, &args.output);
                summary.shortfall()
            })
            .map_err(AnyError::from),
        Some(Command::Weigh(args)) => linkgen::estimate::run_weigh(&args)
            .map(|summary| {
                report(&summary, &args.output);
                summary.shortfall()
            })
            .map_err(AnyError::from),
        Some(Command::Identify(args)) => linkgen::identify::run_identify(&args)
            .map(|summary| {
                println!("{summary}");
                None
            })
            .map_err(AnyError::from),
    };
    match result {
        Ok(None) => ExitCode::SUCCESS,
        Ok(Some(shortfall)) => {
            eprintln!("error: {shortfall}");
            ExitCode::from(shortfall.exit_code())
        }
        Err(e) => {
            eprintln!("error: {e}");
            let mut src = std::error::Error::source(e.as_ref());
            while let Some(s) = src {
                // thiserror's #[error("{source}")] already prints the first cause.
                if !e.to_string().contains(&s.to_string()) {
                    eprintln!("  caused by: {s}");
                }
                src = s.source();
            }
            ExitCode::FAILURE
        }
    }
}

type AnyError = Box<dyn std::error::Error + Send + Sync>;

/// Prints a summary: to stdout, or to stderr when the output itself streams to stdout.
fn report(summary: &dyn std::fmt::Display, output: &std::path::Path) {
    if linkgen::safe_output::is_stdio(output) {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
}

fn config_from(args: &ValidateArgs, setup: &Setup) -> Result<ValidationConfig, AnyError> {
    let mut c = ValidationConfig::from_spec(&setup.spec)?;
    c.variants = args
        .variants
        .iter()
        .map(|v| v.trim().to_string())
        .filter(|v| !v.is_empty())
        .collect();
    let cli = "command line".to_string();
    if args.zeta.is_some() || args.t_max.is_some() || args.attitude_peak.is_some() {
        c.sources.trajectory = format!("{cli} over {}", c.sources.trajectory);
    }
    if args.xi.is_some() || args.profile.is_some() || !args.phi_r.is_empty() {
        c.sources.load = format!("{cli} over {}", c.sources.load);
    }
    c.zeta = args.zeta.unwrap_or(c.zeta);
    c.t_max = args.t_max.unwrap_or(c.t_max);
    c.attitude_peak = args.attitude_peak.unwrap_or(c.attitude_peak);
    c.xi = args.xi.unwrap_or(c.xi);
    c.profile = args.profile.unwrap_or(c.profile);
    if !args.phi_r.is_empty() {
        let mut dirs = args.phi_r.clone();
        if !dirs.iter().any(|p| (p - PRINTED_PHI_R).abs() <= 1e-12) {
            dirs.push(PRINTED_PHI_R);
        }
        c.phi_r = dirs;
    }
    c.phi0 = args.phi0.unwrap_or(c.phi0);
    c.samples = args.samples.unwrap_or(c.samples);
    c.validate()?;
    Ok(c)
}

fn progress_bar() -> ProgressBar {
    let pb = ProgressBar::new(0);
    if std::io::stderr().is_terminal() {
        pb.set_draw_target(ProgressDrawTarget::stderr());
        let style = ProgressStyle::with_template("{spinner} {msg:<38} [{bar:40}] {pos}/{len} {elapsed}")
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        pb.set_style(style);
    } else {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    pb
}

fn validate(args: &ValidateArgs) -> Result<(), AnyError> {
    let start = Instant::now();
    let spec_path = args.spec.clone().unwrap_or_else(default_spec_path);
    let setup = match &args.params {
        None => Setup::load(&spec_path)?,
        Some(p) => Setup::load(&spec_path)?.with_params(p)?,
    };
    let config = config_from(args, &setup)?;
    let pb = progress_bar();
    let mut on_progress = |p: Progress<'_>| match p {
        Progress::Stage { name, steps } => {
            pb.set_message(name.to_string());
            pb.set_length(steps);
            pb.set_position(0);
        }
        Progress::Step => pb.inc(1),
    };
    let result = validation::compute(&setup, &config, &mut on_progress);
    let v = match result {
        Ok(v) => v,
        Err(e) => {
            pb.finish_and_clear();
            return Err(e.into());
        }
    };
    let computed = start.elapsed();
    let files = validation::write_outputs(&v, &args.out, OutputOptions { plots: !args.no_plots }, &mut on_progress);
    pb.finish_and_clear();
    let files = files?;
    print_summary(&v);
    println!(
        "\nWrote {} files to {} (report: {}). Computation {:.2} s, total {:.2} s.",
        files.len(),
        args.out.display(),
        args.out.join("report.md").display(),
        computed.as_secs_f64(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn print_summary(v: &Validation) {
    let c = &v.config;
    println!(
        "linkgen validate: {} ({}), ζ = {} m, t_max = {} s, θ_tip1 = {} rad, ξ = {} N, {} ({}), φ0 = {} rad, {} samples",
        v.linkage,
        v.spec_path.display(),
        c.zeta,
        c.t_max,
        c.attitude_peak,
        c.xi,
        c.profile.name(),
        c.profile.formula(),
        c.phi0,
        c.samples
    );
    let k = &v.kinematics;
    println!(
        "\nKinematic validation (Section 5.1): tip path error x0 avg {:.3e} m, max {:.3e} m; y0 avg {:.3e} m, max {:.3e} m",
        k.stats_x.avg, k.stats_x.max, k.stats_y.avg, k.stats_y.max
    );
    for (s, (lo, hi)) in v.strokes.iter().zip(v.stroke_use()) {
        println!(
            "  l_{} used [{lo:.4}, {hi:.4}] m of stroke [{}, {}] m",
            s.cylinder, s.min, s.max
        );
    }
    for (i, run) in v.runs.iter().enumerate() {
        println!(
            "\nTable 1, φ_R = {:.6} rad ({:.1}°){}: absolute errors (N), ours beside the paper's (for the paper's own loader and path)",
            run.phi_r,
            run.phi_r.to_degrees(),
            if i == 0 { ", main run" } else { "" }
        );
        print!("{}", table1_text(&run.table1(), Some(&paper::TABLE1)));
        if let Some(f) = v.exact.as_deref().and_then(|e| run.variant(e)) {
            let worst = f.stats.iter().map(|s| s.max).fold(0.0, f64::max);
            println!(
                "{} (exact) max error {:.3e} N = {:.2e} × peak force {:.1} N",
                f.label,
                worst,
                worst / run.peak_force,
                run.peak_force
            );
        }
        print_claims(run);
    }
}

/// The spec's claims on one run: a line per comparison, then a verdict per claim.
fn print_claims(run: &validation::DynamicRun) {
    let cc = match run.claim_check() {
        Err(why) => return println!("Claim check skipped: it {why}"),
        Ok(cc) => cc,
    };
    println!("Claim check (error ratio, avg and max):");
    for r in &cc.rows {
        let verdict = if !r.meaningful {
            "n/a (component identically zero)"
        } else if r.met() {
            "met"
        } else {
            "NOT MET"
        };
        println!(
            "  {:<10} {:<8} vs {:<8} avg {:>8.2} %  max {:>8.2} %  (claim ≤ {:.0} %) {verdict}",
            r.force,
            r.variant,
            r.against,
            100.0 * r.ratio_avg,
            100.0 * r.ratio_max,
            100.0 * r.limit
        );
    }
    for vd in &cc.verdicts {
        println!("  => {}: {}", vd.statement, if vd.met { "met" } else { "NOT MET" });
    }
}
