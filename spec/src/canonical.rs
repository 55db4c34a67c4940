//! The canonical JSON form of a checked spec: what the symbolic derivation reads.
//!
//! As protoc hands a code generator a descriptor rather than `.proto` text, the
//! build hands `derive.py` this form rather than the TOML: the same keys as the
//! schema, in the serde types' declaration order (maps sorted by key), every
//! default filled in, every absent optional entry `null`, and numbers written
//! by serde_json as the shortest text that parses back to the same f64. Its
//! first key, `canonical_version`, changes whenever this layout does.
//! Documented in docs/canonical-spec.md.

use serde::Serialize;

use crate::Spec;

/// The layout version written as `canonical_version`.
pub const CANONICAL_VERSION: u32 = 1;

#[derive(Serialize)]
struct Canonical<'a> {
    canonical_version: u32,
    #[serde(flatten)]
    spec: &'a Spec,
}

/// Pretty-printed (two-space indent) with a final newline, so that two
/// canonical forms diff line by line.
pub(crate) fn to_json(spec: &Spec) -> Result<String, serde_json::Error> {
    let c = Canonical {
        canonical_version: CANONICAL_VERSION,
        spec,
    };
    let mut s = serde_json::to_string_pretty(&c)?;
    s.push('\n');
    Ok(s)
}

/// Reads a canonical JSON form back (the inverse of [`Spec::canonical_json`]):
/// for tools and round-trip tests. The layout version must be
/// [`CANONICAL_VERSION`].
pub(crate) fn from_json(text: &str) -> Result<Spec, String> {
    let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let obj = v.as_object_mut().ok_or("the canonical spec is not a JSON object")?;
    match obj.remove("canonical_version") {
        Some(serde_json::Value::Number(n)) if n.as_u64() == Some(u64::from(CANONICAL_VERSION)) => {}
        other => return Err(format!("canonical_version {other:?} is not {CANONICAL_VERSION}")),
    }
    serde_json::from_value(v).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::Spec;

    fn specs() -> Vec<std::path::PathBuf> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut v = Vec::new();
        for dir in ["model", "tests/fixtures"] {
            for e in std::fs::read_dir(root.join(dir)).unwrap() {
                let p = e.unwrap().path();
                if p.extension().is_some_and(|x| x == "toml") {
                    v.push(p);
                }
            }
        }
        v.sort();
        v
    }

    #[test]
    fn every_shipped_spec_round_trips_through_its_canonical_json() {
        // TOML -> Spec -> JSON -> Spec -> JSON: the same text, so the JSON holds
        // everything the typed spec does, and its key order and numbers are fixed.
        let all = specs();
        assert!(all.len() >= 4, "{all:?}");
        for p in all {
            let spec = Spec::from_path(&p).unwrap();
            let json = spec.canonical_json().unwrap();
            assert!(json.starts_with("{\n  \"canonical_version\": 1,\n  \"schema\": 1,\n"), "{}", p.display());
            let back = Spec::from_canonical_json(&json).unwrap();
            assert_eq!(back.canonical_json().unwrap(), json, "{}", p.display());
            // Numbers are the parsed f64s, bit for bit.
            for (a, b) in spec.bodies.iter().zip(&back.bodies) {
                assert_eq!(a.mass.to_bits(), b.mass.to_bits());
                assert_eq!(a.com.map(f64::to_bits), b.com.map(f64::to_bits));
            }
        }
    }

    #[test]
    fn defaults_are_filled_in() {
        // A spec that leaves out every optional key that has a default.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/four_bar_bucket.toml");
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("axis = [1.0, 0.0]\n", "")
            .replace("load = \"R\"\n", "");
        assert!(!text.contains("gravity") && !text.contains("potential") && !text.contains("axis"));
        let spec = Spec::parse(&text, &path).unwrap();
        assert_eq!(spec.load_marker(), "tip");
        let v: serde_json::Value = serde_json::from_str(&spec.canonical_json().unwrap()).unwrap();
        assert_eq!(v["gravity"], 9.81);
        assert_eq!(v["markers"]["load"], v["markers"]["tip"]);
        let travel = v["joint"].as_array().unwrap().iter().find(|j| j["kind"] == "prismatic").unwrap();
        assert_eq!(travel["axis"], serde_json::json!([1.0, 0.0]));
        let bodies: Vec<&serde_json::Value> = v["body"].as_array().unwrap().iter().map(|b| &b["name"]).collect();
        for var in v["variant"].as_array().unwrap() {
            assert_eq!(var["potential"].as_array().unwrap().iter().collect::<Vec<_>>(), bodies);
            assert!(var["title"].as_str().is_some_and(|t| !t.is_empty()));
        }
    }
}
