//! Build script of linkgen-capi: the drive cylinders' names and strokes of every
//! spec in `model/` (what the streaming estimator's stroke check needs), as a
//! table in OUT_DIR, read with the one spec reader.

use std::fmt::Write;
use std::path::PathBuf;

fn main() {
    let here = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let model = here.parent().expect("capi/ lives in the workspace").join("model");
    println!("cargo:rerun-if-changed={}", model.display());
    let mut specs: Vec<PathBuf> = std::fs::read_dir(&model)
        .expect("model/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    specs.sort();
    let mut rows = String::new();
    for p in &specs {
        println!("cargo:rerun-if-changed={}", p.display());
        let spec = linkgen_spec::Spec::from_path(p).unwrap_or_else(|e| panic!("{e}"));
        let c = spec.drive_cylinders();
        if c.len() != 2 {
            continue; // no streaming estimator for this linkage (the CLI has none either)
        }
        writeln!(
            rows,
            "    ({:?}, [{:?}, {:?}], [[{:?}, {:?}], [{:?}, {:?}]]),",
            spec.name, c[0].name, c[1].name, c[0].stroke[0], c[0].stroke[1], c[1].stroke[0], c[1].stroke[1]
        )
        .unwrap();
    }
    let text = format!(
        "/// (linkage, drive cylinder names, their pin-to-pin strokes in m) from `model/*.toml`.\n\
         pub(crate) static STROKES: &[(&str, [&str; 2], [[f64; 2]; 2])] = &[\n{rows}];\n"
    );
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("strokes.rs"), text).expect("OUT_DIR is writable");
    // The C test compiles its C client with the cc crate for this target.
    let target = std::env::var("TARGET").expect("cargo sets TARGET");
    println!("cargo:rustc-env=LINKGEN_CAPI_TARGET={target}");
}
