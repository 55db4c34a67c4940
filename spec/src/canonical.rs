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
