//! `include/linkgen.h` must be what cbindgen makes of `capi/src/lib.rs`, the
//! per-linkage entry points that `capi/build.rs` writes from `model/`, and the
//! streaming estimator's `Sample` (`src/estimate/streaming.rs`, `LinkgenSample` in C) now.
//!
//! Like the freshness test of `generated/`: a stale header is rewritten (never
//! on CI) and the test fails, so the change shows as a diff to commit.

use std::path::PathBuf;

#[test]
fn the_committed_header_is_what_cbindgen_generates() {
    let capi = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(capi.join("cbindgen.toml")).unwrap();
    let mut fresh = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(capi.join("src/lib.rs"))
        .with_src(PathBuf::from(env!("OUT_DIR")).join("per_linkage.rs"))
        .with_src(capi.join("../src/estimate/streaming.rs"))
        .generate()
        .expect("cbindgen reads capi/src/lib.rs")
        .write(&mut fresh);
    let fresh = String::from_utf8(fresh).unwrap();
    let path = capi.parent().unwrap().join("include/linkgen.h");
    if std::fs::read_to_string(&path).ok().as_deref() == Some(fresh.as_str()) {
        return;
    }
    let on_ci = std::env::var_os("CI").is_some();
    if !on_ci {
        std::fs::write(&path, &fresh).unwrap();
    }
    panic!(
        "{} was stale{}; review `git diff include/` and commit it",
        path.display(),
        if on_ci { " (CI: not rewritten)" } else { " and has been rewritten" }
    );
}
