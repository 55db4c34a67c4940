//! The estimator path is trig-free: no variant's generated `phi_d2` (nor the
//! shared pass `drive_kinematics` and its `phi_d2_kin`) takes an inverse
//! trigonometric function, or a sine or cosine, of a linkage angle.
//!
//! Phi_d2 is composed with Phi_k2 on (cos, sin) pairs, so the only trig calls
//! left are cos/sin of the inputs phi0 (ground pitch) and phi_R (load
//! direction), once each. This reads every committed generated module
//! (`generated/*.rs` and `generated/fixtures/*.rs`) as text.

use std::path::{Path, PathBuf};

/// Receivers whose `.sin()` / `.cos()` may appear in `phi_d2`: the inputs.
const ALLOWED_TRIG_OF: [&str; 2] = ["phi0", "phi_r"];

fn generated_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["generated", "generated/fixtures"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().and_then(|x| x.to_str()) == Some("rs") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

/// The bodies of every `pub fn phi_d2(`, `phi_d2_kin(` and `drive_kinematics(`
/// in `text`, with the module it is in:
/// from the signature to the closing brace at the signature's indentation.
fn phi_d2_bodies(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut module = String::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        if let Some(m) = line.strip_prefix("pub mod ") {
            module = m.trim_end_matches(" {").to_string();
        }
        let indent = line.len() - line.trim_start().len();
        // The single call, and the shared pass with its `_kin` half.
        let t = line.trim_start();
        if ["pub fn phi_d2(", "pub fn phi_d2_kin(", "pub fn drive_kinematics("].iter().any(|s| t.starts_with(s)) {
            let close = format!("{}}}", " ".repeat(indent));
            let body: Vec<&str> = lines.by_ref().take_while(|l| *l != close).collect();
            out.push((module.clone(), body.join("\n")));
        }
    }
    out
}

/// The identifier (or `)`-closed expression) a method is called on, just
/// before the `.` at byte `dot`.
fn receiver(body: &str, dot: usize) -> &str {
    let head = &body[..dot];
    let start = head
        .rfind(|c: char| !(c.is_alphanumeric() || c == '_'))
        .map_or(0, |i| i + 1);
    &head[start..]
}

/// Every forbidden call in one `phi_d2` body, as "call on receiver".
fn forbidden_calls(body: &str) -> Vec<String> {
    let mut found = Vec::new();
    for call in [".atan2(", ".acos()", ".asin()", ".atan()"] {
        for (i, _) in body.match_indices(call) {
            found.push(format!("{call} on `{}`", receiver(body, i)));
        }
    }
    for call in [".sin()", ".cos()", ".sin_cos()", ".tan()"] {
        for (i, _) in body.match_indices(call) {
            let r = receiver(body, i);
            if !ALLOWED_TRIG_OF.contains(&r) {
                found.push(format!("{call} on `{r}`"));
            }
        }
    }
    found
}

#[test]
fn no_variant_phi_d2_takes_trig_of_a_linkage_angle() {
    let mut checked = 0;
    let mut bad = Vec::new();
    for file in generated_files() {
        let text = std::fs::read_to_string(&file).unwrap();
        for (module, body) in phi_d2_bodies(&text) {
            checked += 1;
            let calls = forbidden_calls(&body);
            if !calls.is_empty() {
                bad.push(format!("{}: {module}::phi_d2: {}", file.display(), calls.join(", ")));
            }
            // The inputs' own trig: each at most once.
            for x in ALLOWED_TRIG_OF {
                for f in ["sin", "cos"] {
                    let n = body.matches(&format!("{x}.{f}()")).count();
                    if n > 1 {
                        bad.push(format!("{}: {module}::phi_d2: {x}.{f}() {n} times", file.display()));
                    }
                }
            }
        }
    }
    assert!(checked >= 10, "found only {checked} phi_d2 functions in generated/");
    assert!(bad.is_empty(), "trig of a linkage angle on the estimator path:\n{}", bad.join("\n"));
}

#[test]
fn the_scan_finds_what_it_forbids() {
    // The check itself can fail: a body with an angle round trip is caught,
    // the inputs' trig is not.
    let body = "let rot = s_boom.atan2(c_boom);\nlet c = cse10.cos();\nlet c0 = phi0.cos();\nlet u = phi_r.sin();";
    let calls = forbidden_calls(body);
    assert_eq!(calls, vec![".atan2( on `s_boom`".to_string(), ".cos() on `cse10`".to_string()]);
    let text = "pub mod model_x {\n    pub fn phi_d2(\n        a: f64,\n    ) -> f64 {\n        a.sin()\n    }\n    pub fn other() {}\n}\n";
    let bodies = phi_d2_bodies(text);
    assert_eq!(bodies.len(), 1);
    assert_eq!(bodies[0].0, "model_x");
    assert_eq!(forbidden_calls(&bodies[0].1), vec![".sin() on `a`".to_string()]);
}
