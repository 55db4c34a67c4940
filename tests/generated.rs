//! Snapshot review of the generator: `generated/` must be what the current specs produce.
//!
//! In the style of rust-analyzer's `ensure_file_contents`: each spec in
//! `model/` is derived afresh (Python + SymPy) and compared with the committed
//! `generated/<name>.rs` and `generated/<name>.ir.json`. A stale file is
//! rewritten (never on CI) and the test fails, so the change shows as a diff;
//! `cargo insta test --accept` accepts it in one step (cargo-insta sets
//! INSTA_FORCE_PASS while it runs). An insta snapshot of each module's review
//! summary (header with op counts, parameters, signatures) sits beside it.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every spec with the folder its generated code is committed to:
/// `model/` -> `generated/`, `tests/fixtures/` -> `generated/fixtures/`.
fn specs() -> Vec<(PathBuf, PathBuf)> {
    let mut v = Vec::new();
    for (specs, out) in [("model", "generated"), ("tests/fixtures", "generated/fixtures")] {
        for s in linkgen_codegen::build::specs_in(&root().join(specs)).unwrap() {
            v.push((s, root().join(out)));
        }
    }
    v
}

/// Compares `fresh` with the file on disk; rewrites it when stale (not on CI).
fn ensure_file_contents(path: &Path, fresh: &str) -> bool {
    if std::fs::read_to_string(path).ok().as_deref() == Some(fresh) {
        return true;
    }
    let on_ci = std::env::var_os("CI").is_some();
    if !on_ci {
        std::fs::write(path, fresh).unwrap();
    }
    eprintln!(
        "\n{} was stale{}. Review `git diff generated/` and accept with `cargo insta test --accept`.\n",
        path.display(),
        if on_ci {
            " (CI: not rewritten)"
        } else {
            " and has been rewritten"
        }
    );
    false
}

#[test]
fn generated_code_matches_the_specs() {
    let scratch = tempfile::tempdir().unwrap();
    let mut stale = Vec::new();
    let specs = specs();
    // Derive every spec concurrently (one Python process each).
    let generated: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = specs
            .iter()
            .map(|(spec, _)| s.spawn(|| linkgen_codegen::generate(&root(), spec, scratch.path())))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for ((spec, dir), g) in specs.iter().zip(generated) {
        let g = g.unwrap_or_else(|e| panic!("generation failed for {}: {e}", spec.display()));
        std::fs::create_dir_all(dir).unwrap();
        let ok_rs = ensure_file_contents(&dir.join(format!("{}.rs", g.name)), &g.code);
        let ok_ir = ensure_file_contents(&dir.join(format!("{}.ir.json", g.name)), &g.ir);
        if !(ok_rs && ok_ir) {
            stale.push(g.name.clone());
        }
        insta::assert_snapshot!(format!("{}_review", g.name), linkgen_codegen::review_summary(&g.code));
    }
    let forced = std::env::var_os("INSTA_FORCE_PASS").is_some();
    assert!(stale.is_empty() || forced, "generated/ was stale for {stale:?}");
}

#[test]
fn shipped_linkages_assemble_over_their_whole_stroke_box() {
    // The derivation records a partly assembling stroke box as a header warning
    // (a user's spec may have one and is still accepted); the linkages shipped
    // here must have none.
    for path in [
        "generated/reverse_six_bar.rs",
        "generated/tp_linkage.rs",
        "generated/fixtures/boom_mounted_tilt.rs",
        "generated/fixtures/four_bar_bucket.rs",
    ] {
        let text = std::fs::read_to_string(root().join(path)).unwrap();
        assert!(text.starts_with("// @generated"), "{path} is not a generated module");
        let w = linkgen_codegen::header_warnings(&text);
        assert!(w.is_empty(), "{path}: {w:?}");
    }
}

#[test]
fn generation_is_deterministic() {
    // Two runs in separate scratch folders give byte-identical output.
    let spec = root().join("model/reverse_six_bar.toml");
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let ga = linkgen_codegen::generate(&root(), &spec, a.path()).unwrap();
    let gb = linkgen_codegen::generate(&root(), &spec, b.path()).unwrap();
    assert!(ga.code == gb.code, "emitted Rust differs between two runs");
    assert!(ga.ir == gb.ir, "IR differs between two runs");
    // Python's hash seed must not matter either (generate() pins it to 0).
    for seed in ["1", "4242"] {
        let out = a.path().join(format!("seed{seed}.ir.json"));
        let status = std::process::Command::new(linkgen_codegen::python())
            .arg(root().join("codegen/derive.py"))
            .arg(&spec)
            .args([
                "--out",
                out.to_str().unwrap(),
                "--hash",
                &ga.hash,
                "--name",
                "reverse_six_bar",
            ])
            .env("PYTHONHASHSEED", seed)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .status()
            .unwrap();
        assert!(status.success());
        assert!(
            std::fs::read_to_string(&out).unwrap() == ga.ir,
            "IR depends on PYTHONHASHSEED={seed}"
        );
    }
}

#[test]
fn compiled_code_is_the_committed_code() {
    // build.rs reuses generated/ when its hash matches; the compiled module's
    // hash must then be the committed header's. Under `cargo insta test` (which
    // sets INSTA_FORCE_PASS, with or without --accept) the freshness test may be
    // rewriting generated/ at this moment, so only the comparison with the
    // current inputs below is made.
    let accepting = std::env::var_os("INSTA_FORCE_PASS").is_some();
    for l in linkgen::generated::LINKAGES.iter() {
        if !accepting {
            let text = std::fs::read_to_string(root().join(format!("generated/{}.rs", l.name()))).unwrap();
            assert_eq!(
                linkgen_codegen::header_hash(&text),
                Some(l.input_hash()),
                "{}",
                l.name()
            );
        }
        let fresh = linkgen_codegen::input_hash(&root(), &root().join(format!("model/{}.toml", l.name()))).unwrap();
        assert_eq!(
            fresh,
            l.input_hash(),
            "{}: the compiled module is not from the current spec",
            l.name()
        );
    }
}

#[test]
fn a_missing_python_is_reported_with_what_to_install() {
    let spec = root().join("model/reverse_six_bar.toml");
    let scratch = tempfile::tempdir().unwrap();
    match linkgen_codegen::generate_with("/nonexistent/python3", &root(), &spec, scratch.path()) {
        Err(linkgen_codegen::EmitError::NoPython(msg)) => {
            assert!(msg.contains("pip install -r codegen/requirements.txt"), "{msg}");
        }
        Err(e) => panic!("expected NoPython, got {e}"),
        Ok(_) => panic!("a missing interpreter cannot generate"),
    }
}
