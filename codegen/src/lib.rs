//! linkgen-codegen: runs the SymPy derivation and emits Rust from its IR.
//!
//! The pipeline is spec TOML -> linkgen-spec (checks, canonical JSON) ->
//! `derive.py` (Python, SymPy) -> IR (JSON) -> [`emit::module`] (syn, quote,
//! prettyplease) -> one Rust module per linkage.
//! [`generate`] does the pure work and writes nothing but its scratch files;
//! `build.rs` and the freshness test decide where the text goes.

pub mod build;
pub mod emit;
pub mod emit_batch;
pub mod expr;
pub mod ir;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use sha2::{Digest, Sha256};

pub use expr::OpCounts;

/// The generator's version, written into every generated header.
pub const GENERATOR_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Generation failed.
#[derive(Debug, thiserror::Error)]
pub enum EmitError {
    /// The spec is bad: linkgen-spec's or derive.py's message names the file, the entry and the reason.
    #[error("{0}")]
    Spec(String),
    /// Python or SymPy is missing and the committed output is stale.
    #[error("{0}")]
    NoPython(String),
    /// The IR is malformed (a generator bug).
    #[error("bad IR: {0}")]
    Ir(String),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> EmitError + '_ {
    move |source| EmitError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Everything the generator is made of, relative to the workspace root:
/// a change to any of them changes the input hash.
pub fn generator_files(root: &Path) -> Result<Vec<PathBuf>, EmitError> {
    let mut out = vec![
        root.join("codegen/derive.py"),
        root.join("codegen/requirements.txt"),
        root.join("codegen/Cargo.toml"),
        root.join("spec/Cargo.toml"),
    ];
    // spec/src: the reader that checks the spec and writes the canonical JSON
    // the derivation reads is part of the generator.
    for dir in ["codegen/derive", "codegen/src", "spec/src"] {
        let d = root.join(dir);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&d)
            .map_err(io(&d))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("py" | "rs")))
            .collect();
        files.sort();
        out.extend(files);
    }
    Ok(out)
}

/// The input hash: SHA-256 over the spec and every generator file, each with
/// its workspace-relative name and length, in sorted order. Line endings are
/// normalised so a checkout with CRLF hashes the same.
pub fn input_hash(root: &Path, spec: &Path) -> Result<String, EmitError> {
    let mut h = Sha256::new();
    h.update(b"linkgen-input-v1\n");
    let mut files = vec![spec.to_owned()];
    files.extend(generator_files(root)?);
    for f in files {
        let bytes = std::fs::read(&f).map_err(io(&f))?;
        let bytes: Vec<u8> = String::from_utf8_lossy(&bytes).replace("\r\n", "\n").into_bytes();
        let name = f.strip_prefix(root).unwrap_or(&f).to_string_lossy().replace('\\', "/");
        let name = if f == spec { "spec".to_string() } else { name };
        h.update(format!("{name}\n{}\n", bytes.len()).as_bytes());
        h.update(&bytes);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The input hash recorded in a generated file's header, if any.
pub fn header_hash(text: &str) -> Option<&str> {
    text.lines()
        .take(8)
        .find_map(|l| l.strip_prefix("// linkgen-input-hash: "))
        .map(str::trim)
}

/// The derivation warnings recorded in a generated module's header.
pub fn header_warnings(text: &str) -> Vec<&str> {
    text.lines()
        .take_while(|l| l.starts_with("//"))
        .filter_map(|l| l.strip_prefix(emit::WARNING_PREFIX))
        .collect()
}

/// The output of one linkage's generation.
pub struct Generated {
    pub name: String,
    pub code: String,
    pub ir: String,
    pub hash: String,
    pub ops: Vec<(String, OpCounts)>,
    /// The derivation's warnings (e.g. a stroke box that does not assemble
    /// everywhere), one line each, for build.rs to pass on as cargo warnings.
    pub warnings: Vec<String>,
}

/// The Python interpreter: `LINKGEN_PYTHON`, else `python3`.
pub fn python() -> String {
    std::env::var("LINKGEN_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

const INSTALL: &str = "install Python 3.11+ and SymPy: `pip install -r codegen/requirements.txt` \
(or set LINKGEN_PYTHON to an interpreter that has it)";

/// Reads and checks a spec with linkgen-spec, the one reader of spec TOML (the
/// runtime reads specs the same way; the build also requires the linkage name
/// to be the file's stem): its canonical JSON, or the located error
/// `FILE[:LINE:COL]: ENTRY: REASON` as [`EmitError::Spec`].
pub fn canonical_spec(spec: &Path) -> Result<String, EmitError> {
    let s = linkgen_spec::Spec::from_module_path(spec).map_err(|e| EmitError::Spec(e.to_string()))?;
    s.canonical_json()
        .map_err(|e| EmitError::Spec(format!("{}: file: cannot write the canonical JSON: {e}", spec.display())))
}

/// Runs `derive.py` with the interpreter `python` on the canonical JSON at
/// `canonical` (of the spec file `spec`, which errors name), writing the IR to `ir_path`.
pub fn run_derive(
    python: &str,
    root: &Path,
    spec: &Path,
    canonical: &Path,
    hash: &str,
    ir_path: &Path,
) -> Result<Vec<String>, EmitError> {
    let os = std::ffi::OsStr::new;
    let args = [os("--out"), ir_path.as_os_str(), os("--hash"), os(hash)];
    derive_py(python, root, spec, canonical.as_os_str(), None, &args)
}

/// Every check that can reject a spec: linkgen-spec's (names, numbers,
/// references, units), then the derivation's geometric ones (topology, loop
/// closure, the stroke box), without the dynamics and without writing a file
/// (the canonical JSON goes to derive.py's stdin). The spec's warnings, or the
/// same located error [`generate`] gives. Seconds instead of the full
/// derivation's tens of seconds, for tests of bad specs.
pub fn check(root: &Path, spec: &Path) -> Result<Vec<String>, EmitError> {
    let json = canonical_spec(spec)?;
    derive_py(&python(), root, spec, std::ffi::OsStr::new("-"), Some(&json), &[std::ffi::OsStr::new("--check")])
}

/// Runs `derive.py CANONICAL --source SPEC ARGS…` (`stdin` fed to it when
/// given); its warnings, or its located spec error.
fn derive_py(
    python: &str,
    root: &Path,
    spec: &Path,
    canonical: &std::ffi::OsStr,
    stdin: Option<&str>,
    args: &[&std::ffi::OsStr],
) -> Result<Vec<String>, EmitError> {
    use std::io::Write;
    let script = root.join("codegen/derive.py");
    let mut child = Command::new(python)
        .arg(&script)
        .arg(canonical)
        .arg("--source")
        .arg(spec)
        .args(args)
        // Deterministic hashing in Python, and no __pycache__ in the source tree.
        .env("PYTHONHASHSEED", "0")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdin(if stdin.is_some() { Stdio::piped() } else { Stdio::null() })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| EmitError::NoPython(format!("cannot run `{python}` ({e}): {INSTALL}")))?;
    if let (Some(text), Some(mut pipe)) = (stdin, child.stdin.take()) {
        // A Python that exits early (no SymPy) closes the pipe: its stderr says why.
        let _ = pipe.write_all(text.as_bytes());
    }
    let out = child.wait_with_output().map_err(io(spec))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.success() {
        let warnings = stderr
            .lines()
            .filter_map(|l| l.strip_prefix("warning: "))
            .map(str::to_string);
        return Ok(warnings.collect());
    }
    if stderr.contains("No module named 'sympy'") {
        return Err(EmitError::NoPython(format!("`{python}` lacks SymPy: {INSTALL}")));
    }
    if out.status.code() == Some(2) {
        let msg: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error: ")).collect();
        if !msg.is_empty() {
            return Err(EmitError::Spec(
                msg.join("\n").trim_start_matches("error: ").to_string(),
            ));
        }
    }
    Err(EmitError::Spec(format!(
        "derive.py failed on {}:\n{stderr}",
        spec.display()
    )))
}

/// Generates one linkage: derivation, IR, emitted module. `scratch` receives
/// the canonical spec JSON and the IR file.
pub fn generate(root: &Path, spec: &Path, scratch: &Path) -> Result<Generated, EmitError> {
    generate_with(&python(), root, spec, scratch)
}

/// [`generate`] with a given Python interpreter.
pub fn generate_with(python: &str, root: &Path, spec: &Path, scratch: &Path) -> Result<Generated, EmitError> {
    let name = spec.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string();
    let hash = input_hash(root, spec)?;
    let json = canonical_spec(spec)?;
    std::fs::create_dir_all(scratch).map_err(io(scratch))?;
    let json_path = scratch.join(format!("{name}.spec.json"));
    std::fs::write(&json_path, json).map_err(io(&json_path))?;
    let ir_path = scratch.join(format!("{name}.ir.json"));
    let warnings = run_derive(python, root, spec, &json_path, &hash, &ir_path)?;
    let ir_text = std::fs::read_to_string(&ir_path).map_err(io(&ir_path))?;
    let ir = ir::parse(&ir_text).map_err(|e| match e {
        EmitError::Ir(m) => EmitError::Ir(format!("{}: {m}", ir_path.display())),
        e => e,
    })?;
    let rel = spec
        .strip_prefix(root)
        .unwrap_or(spec)
        .to_string_lossy()
        .replace('\\', "/");
    let spec_text = std::fs::read_to_string(spec).map_err(io(spec))?;
    // The warnings as "SPEC: ENTRY: REASON" with the spec path relative to the
    // workspace, so that the header that records them is the same on any machine.
    let from = format!("{}: ", spec.display());
    let warnings: Vec<String> = warnings
        .iter()
        .map(|w| {
            w.strip_prefix(&from)
                .map_or_else(|| w.clone(), |rest| format!("{rel}: {rest}"))
        })
        .collect();
    let em = emit::module(&ir, &rel, &hash, &linkgen_spec::spec_hash(&spec_text), &warnings)?;
    Ok(Generated {
        name,
        code: em.code,
        ir: ir_text,
        hash,
        ops: em.ops,
        warnings,
    })
}

/// The review summary snapshotted by insta: the header (operation counts),
/// the parameter defaults and every function signature.
pub fn review_summary(code: &str) -> String {
    let mut out = String::new();
    let mut in_params = false;
    for line in code.lines() {
        let t = line.trim_start();
        if t.starts_with("pub const DEFAULT: Params") {
            in_params = true;
        } else if in_params && t.starts_with('}') {
            in_params = false;
        }
        let header = line.starts_with("//") && !line.starts_with("// linkgen-input-hash");
        let signature = t.starts_with("pub fn ") || t.starts_with("pub mod ");
        if header || signature || in_params {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}
