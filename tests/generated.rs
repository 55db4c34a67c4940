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

/// One derivation of every spec per test run, shared by every test here: the
/// derivation is the slow part (seconds of SymPy per spec), so no test derives a
/// spec a second time except the determinism test's one deliberate re-run.
struct Derived {
    spec: PathBuf,
    dir: PathBuf,
    generated: Result<linkgen_codegen::Generated, String>,
}

fn derived() -> &'static [Derived] {
    static DERIVED: std::sync::OnceLock<(tempfile::TempDir, Vec<Derived>)> = std::sync::OnceLock::new();
    &DERIVED
        .get_or_init(|| {
            let scratch = tempfile::tempdir().unwrap();
            let specs = specs();
            // Derive every spec concurrently (one Python process each).
            let all = std::thread::scope(|s| {
                let handles: Vec<_> = specs
                    .iter()
                    .map(|(spec, _)| {
                        let dir = scratch.path().to_path_buf();
                        s.spawn(move || linkgen_codegen::generate(&root(), spec, &dir).map_err(|e| e.to_string()))
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect::<Vec<_>>()
            });
            let v = specs
                .into_iter()
                .zip(all)
                .map(|((spec, dir), generated)| Derived { spec, dir, generated })
                .collect();
            (scratch, v)
        })
        .1
}

fn derived_default() -> &'static linkgen_codegen::Generated {
    let d = derived()
        .iter()
        .find(|d| d.spec.ends_with("model/reverse_six_bar.toml"))
        .expect("the default spec is in model/");
    d.generated
        .as_ref()
        .unwrap_or_else(|e| panic!("{}: {e}", d.spec.display()))
}

#[test]
fn generated_code_matches_the_specs() {
    let mut stale = Vec::new();
    for d in derived() {
        let g = d
            .generated
            .as_ref()
            .unwrap_or_else(|e| panic!("generation failed for {}: {e}", d.spec.display()));
        std::fs::create_dir_all(&d.dir).unwrap();
        let ok_rs = ensure_file_contents(&d.dir.join(format!("{}.rs", g.name)), &g.code);
        let ok_ir = ensure_file_contents(&d.dir.join(format!("{}.ir.json", g.name)), &g.ir);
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
    for (spec, dir) in specs() {
        let file = dir.join(format!("{}.rs", spec.file_stem().unwrap().to_string_lossy()));
        let path = file.display();
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.starts_with("// @generated"), "{path} is not a generated module");
        let w = linkgen_codegen::header_warnings(&text);
        assert!(w.is_empty(), "{path}: {w:?}");
    }
}

#[test]
fn generation_is_deterministic() {
    // A second derivation of the default spec, in another scratch folder and
    // with another Python hash seed than the shared one (generate() pins the
    // seed to 0), gives a byte-identical IR; emitting that IR again gives
    // byte-identical Rust.
    let ga = derived_default();
    let spec = root().join("model/reverse_six_bar.toml");
    let b = tempfile::tempdir().unwrap();
    let out = b.path().join("seed4242.ir.json");
    let canonical = b.path().join("reverse_six_bar.spec.json");
    std::fs::write(&canonical, linkgen_codegen::canonical_spec(&spec).unwrap()).unwrap();
    let status = std::process::Command::new(linkgen_codegen::python())
        .arg(root().join("codegen/derive.py"))
        .arg(&canonical)
        .args(["--out", out.to_str().unwrap(), "--hash", &ga.hash])
        .env("PYTHONHASHSEED", "4242")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .status()
        .unwrap();
    assert!(status.success());
    let ir_b = std::fs::read_to_string(&out).unwrap();
    assert!(ir_b == ga.ir, "IR differs between two runs (PYTHONHASHSEED 0 and 4242)");
    let ir: linkgen_codegen::ir::Ir = serde_json::from_str(&ir_b).unwrap();
    let spec_text = std::fs::read_to_string(&spec).unwrap();
    let em = linkgen_codegen::emit::module(
        &ir,
        "model/reverse_six_bar.toml",
        &ga.hash,
        &linkgen_spec::spec_hash(&spec_text),
        &ga.warnings,
    )
    .unwrap();
    assert!(
        em.code == ga.code,
        "emitted Rust differs between two emissions of the same IR"
    );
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
