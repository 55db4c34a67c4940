//! Build script of linkgen-core: every linkage spec in `model/` to Rust in OUT_DIR.
//!
//! A committed `generated/<name>.rs` whose header hash matches the spec and the
//! generator is reused and no Python runs; otherwise the derivation runs
//! (Python + SymPy). `generated/` is only ever written by the freshness test
//! (`cargo insta test --accept`), never here. `model/DEFAULT` names the
//! linkage the CLI runs when given no spec.

use std::path::PathBuf;

fn main() {
    let here = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let root = here.parent().expect("core/ lives in the workspace").to_path_buf();
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let names = match linkgen_codegen::build::bring_all(&root, &root.join("model"), &root.join("generated"), &out) {
        Ok(n) => n,
        Err(e) => fail(&e.to_string()),
    };
    let default = std::fs::read_to_string(root.join("model/DEFAULT"))
        .unwrap_or_default()
        .trim()
        .to_string();
    if !names.contains(&default) {
        fail(&format!(
            "model/DEFAULT names '{default}', which is not a spec in model/ ({names:?})"
        ));
    }
    let text = format!(
        "/// The linkage the CLI runs by default (`model/DEFAULT`).\npub const DEFAULT_LINKAGE: &str = {default:?};\n"
    );
    if let Err(e) = std::fs::write(out.join("default_linkage.rs"), text) {
        fail(&e.to_string());
    }
}

/// Stops the build with `message` where it is seen: as cargo warnings, which cargo
/// prints above the script's output, and last on stderr in a banner, after the
/// many `cargo:rerun-if-changed` lines.
fn fail(message: &str) -> ! {
    for line in message.lines() {
        println!("cargo:warning={line}");
    }
    let rule = "=".repeat(72);
    eprintln!("\n{rule}\nlinkgen build failed:\n{message}\n{rule}");
    std::process::exit(1);
}
