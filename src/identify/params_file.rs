//! The params file: parameter values that `estimate`, `weigh` and `validate`
//! apply on top of the spec's defaults with `--params`, and that `identify`
//! writes.
//!
//! ```toml
//! linkage = "reverse_six_bar"
//! [params]
//! m_bucket = 1792.0
//! com_bucket_x = 3.18
//! ```
//!
//! Names are the generated `Params` fields (`m_<body>`, `com_<body>_x`,
//! `com_<body>_y`, `izz_<body>` about the centre of mass, `g`). A file for
//! another linkage, an unknown name or a non-finite value is an error with the
//! file and, from the TOML parser, the line and column.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::runtime::{Linkage, Variant};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    linkage: String,
    params: BTreeMap<String, f64>,
}

/// The spec's parameter values with the file's on top, in `param_names` order.
pub fn load(path: &Path, linkage: &dyn Linkage) -> Result<Vec<f64>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("reading `{}`: {e}", path.display()))?;
    let file: File = toml::from_str(&text).map_err(|e| format!("`{}`: {e}", path.display()))?;
    if file.linkage != linkage.name() {
        return Err(format!(
            "`{}` holds parameters of linkage `{}`, not `{}`",
            path.display(),
            file.linkage,
            linkage.name()
        ));
    }
    let names = linkage.param_names();
    let mut values = linkage.default_param_values();
    for (k, v) in &file.params {
        let i = names.iter().position(|n| n == k).ok_or_else(|| {
            format!(
                "`{}`: [params] has no parameter `{k}`; the parameters are {}",
                path.display(),
                names.join(", ")
            )
        })?;
        if !v.is_finite() {
            return Err(format!("`{}`: [params].{k} = {v} is not finite", path.display()));
        }
        values[i] = *v;
    }
    Ok(values)
}

/// The variant `name` with the file's parameters on top of the spec's.
pub fn variant_with_file(path: &Path, linkage: &dyn Linkage, name: &str) -> Result<Box<dyn Variant>, String> {
    let values = load(path, linkage)?;
    linkage
        .variant_with_params(name, &values)
        .ok_or_else(|| format!("linkage `{}` has no variant `{name}`", linkage.name()))
}

/// The file's text: a comment header, the linkage, and every value.
pub fn render(linkage: &str, comments: &[String], values: &[(&str, f64)]) -> String {
    let mut s = String::new();
    for c in comments {
        for line in c.lines() {
            s.push_str(&format!("# {line}\n"));
        }
    }
    s.push_str(&format!("linkage = \"{linkage}\"\n\n[params]\n"));
    for (n, v) in values {
        // {:?} is the shortest text that reads back to the same f64.
        s.push_str(&format!("{n} = {v:?}\n"));
    }
    s
}

/// Writes `text` through the one safe output path ([`crate::safe_output`]): a
/// recognisable temporary file next to `path`, synced and renamed into place only
/// when complete. `path` is refused if it is one of `inputs` or not a regular file;
/// on any error it is left as it was.
pub fn write_atomic(path: &Path, text: &str, inputs: &[&Path]) -> Result<(), String> {
    crate::safe_output::check_target(path, inputs).map_err(|e| e.to_string())?;
    let pending = crate::safe_output::PendingFile::create(path).map_err(|e| e.to_string())?;
    std::fs::write(pending.path(), text.as_bytes())
        .map_err(|e| format!("writing `{}`: {e}", pending.path().display()))?;
    pending.commit().map_err(|e| e.to_string())
}
