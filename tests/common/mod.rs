//! Helpers shared by the test crates: where the specs are, the default spec and its
//! points, the command lines of the log-reading commands, and ([`loading`]) the
//! loading cycles and payloads of the weighing and calibration tests.
//!
//! Each test crate compiles this module on its own and uses part of it.
#![allow(dead_code)]

pub mod loading;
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

/// The default linkage's spec, read from `model/`.
pub fn spec() -> Spec {
    Spec::from_path(&spec_path()).expect("spec parses")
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
