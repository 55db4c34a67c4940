//! Embeds the specs of `model/` (the linkages compiled into the module), so
//! that `linkgen.estimate` reads its strokes, areas and load direction without
//! a source checkout at run time.

use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let model = manifest.join("../model").canonicalize().expect("python/ sits in the linkgen repository, beside model/");
    println!("cargo:rerun-if-changed={}", model.display());
    let mut specs: Vec<(String, PathBuf)> = std::fs::read_dir(&model)
        .expect("model/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter_map(|p| Some((p.file_stem()?.to_str()?.to_string(), p)))
        .collect();
    specs.sort();
    let entries: String = specs
        .iter()
        .map(|(name, path)| format!("    ({name:?}, include_str!({:?})),\n", path.display().to_string()))
        .collect();
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("specs.rs");
    std::fs::write(out, format!("/// (linkage name, spec TOML) of every spec in model/.\nstatic SPECS: &[(&str, &str)] = &[\n{entries}];\n"))
        .expect("OUT_DIR is writable");
}
