//! Helpers shared by the test crates: where the specs are, the default spec and its
//! points, the command lines of the log-reading commands, and ([`loading`]) the
//! loading cycles and payloads of the weighing and calibration tests, and
//! ([`reference_log`]) machine logs made by the reference simulator, and
//! ([`parquet_csv`]) a Parquet output as CSV text.
//!
//! Each test crate compiles this module on its own and uses part of it.
#![allow(dead_code)]

pub mod loading;
#[cfg(feature = "parquet")]
pub mod parquet_csv;
pub mod reference_log;
pub mod stroke_grid;

use std::path::{Path, PathBuf};

use linkgen::spec::Spec;
use nalgebra::Vector2;

/// The repository's root (the root crate's folder).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `model/<name>.toml`.
pub fn model_spec_path(name: &str) -> PathBuf {
    root().join(format!("model/{name}.toml"))
}

/// The default linkage's spec file.
pub fn spec_path() -> PathBuf {
    model_spec_path("reverse_six_bar")
}

/// The compiled `variant` (e.g. `model_f`) of the compiled `linkage`.
pub fn variant(linkage: &str, variant: &str) -> &'static dyn linkgen::runtime::Variant {
    linkgen::generated::linkage(linkage)
        .unwrap_or_else(|| panic!("{linkage} is compiled in"))
        .variants()
        .iter()
        .copied()
        .find(|v| v.name() == variant)
        .unwrap_or_else(|| panic!("{linkage} has {variant}"))
}

/// The default linkage's spec, read from `model/`.
pub fn spec() -> Spec {
    Spec::from_path(&spec_path()).expect("spec parses")
}

/// The default spec with its first `from` replaced by `to`, written to
/// `dir/<default stem>.toml` (the stem names the compiled linkage): a spec file that
/// differs from the one the code was generated from.
pub fn edited_spec_copy(dir: &Path, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(spec_path()).unwrap();
    assert!(text.contains(from), "`{from}` is not in the default spec");
    let path = dir.join(spec_path().file_name().unwrap());
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

/// A named point's reference position (m, ground frame).
pub fn pt(spec: &Spec, name: &str) -> Vector2<f64> {
    let p = spec.point(name).unwrap_or_else(|| panic!("point {name} in spec"));
    Vector2::new(p.at[0], p.at[1])
}

/// `first --spec <default spec> --input <input> --output <output> extra…`: the
/// command line of `estimate` and `weigh` (`first` is the subcommand, or the program
/// name when the arguments are parsed with clap directly).
pub fn io_argv(first: &str, input: &Path, output: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = vec![first.into(), "--spec".into(), spec_path().display().to_string()];
    v.extend([
        "--input".into(),
        input.display().to_string(),
        "--output".into(),
        output.display().to_string(),
    ]);
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// (header, rows) of a CSV file, every cell as text.
pub fn read_csv_cells(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (h, rows)
}

/// `estimate`'s command line, parsed by the CLI's own clap definition.
#[derive(clap::Parser)]
pub struct EstCli {
    #[command(flatten)]
    pub a: linkgen::estimate::EstimateArgs,
}

/// `weigh`'s command line, parsed by the CLI's own clap definition.
#[derive(clap::Parser)]
pub struct WeighCli {
    #[command(flatten)]
    pub a: linkgen::estimate::WeighArgs,
}

/// `identify`'s command line, parsed by the CLI's own clap definition.
#[derive(clap::Parser)]
pub struct IdCli {
    #[command(flatten)]
    pub a: linkgen::identify::IdentifyArgs,
}
