//! The build-script side: bring every spec of a folder to Rust in OUT_DIR.
//!
//! Shared by linkgen-core's `core/build.rs` (specs in `model/`) and the fixture
//! crate's (specs in `tests/fixtures/`). A committed `generated/…/<name>.rs`
//! whose header hash matches is reused without Python; otherwise the
//! derivation runs. Nothing outside OUT_DIR is ever written.

use std::path::{Path, PathBuf};

use crate::{generate, generator_files, header_hash, header_warnings, input_hash, EmitError};

/// The `*.toml` specs in `dir`, sorted.
pub fn specs_in(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let mut specs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    specs.sort();
    Ok(specs)
}

/// Brings every spec in `spec_dir` into `out_dir` and writes `out_dir/linkages.rs`,
/// which declares one module per linkage and `LINKAGES`. Prints cargo directives.
pub fn bring_all(root: &Path, spec_dir: &Path, generated_dir: &Path, out_dir: &Path) -> Result<Vec<String>, String> {
    println!("cargo:rerun-if-changed={}", spec_dir.display());
    println!("cargo:rerun-if-changed={}", generated_dir.display());
    println!("cargo:rerun-if-env-changed=LINKGEN_PYTHON");
    for f in generator_files(root).map_err(|e| e.to_string())? {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    let mut names = Vec::new();
    for spec in specs_in(spec_dir)? {
        println!("cargo:rerun-if-changed={}", spec.display());
        names.push(bring(root, &spec, generated_dir, out_dir)?);
    }
    let reg = crate::emit::registry(&names).map_err(|e| e.to_string())?;
    std::fs::write(out_dir.join("linkages.rs"), reg).map_err(|e| e.to_string())?;
    Ok(names)
}

fn bring(root: &Path, spec: &Path, generated_dir: &Path, out_dir: &Path) -> Result<String, String> {
    let name = spec
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();
    let hash = input_hash(root, spec).map_err(|e| e.to_string())?;
    let committed = generated_dir.join(format!("{name}.rs"));
    let target = out_dir.join(format!("{name}.rs"));
    if let Ok(text) = std::fs::read_to_string(&committed) {
        if header_hash(&text) == Some(hash.as_str()) {
            for w in header_warnings(&text) {
                println!("cargo:warning={w}");
            }
            std::fs::write(&target, text).map_err(|e| e.to_string())?;
            return Ok(name);
        }
    }
    match generate(root, spec, &out_dir.join("ir")) {
        Ok(g) => {
            let state = if committed.exists() {
                "is stale"
            } else {
                "does not exist yet"
            };
            println!(
                "cargo:warning={} {state} for {}: building from fresh output; review and accept it with `cargo insta test --accept`",
                committed.display(),
                spec.display()
            );
            for w in &g.warnings {
                println!("cargo:warning={w}");
            }
            std::fs::write(&target, g.code).map_err(|e| e.to_string())?;
            Ok(name)
        }
        Err(EmitError::NoPython(msg)) => Err(format!(
            "{} does not match {} and the generator cannot run: {msg}",
            committed.display(),
            spec.display()
        )),
        Err(e) => Err(format!("generation failed: {e}")),
    }
}
