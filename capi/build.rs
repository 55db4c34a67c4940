//! Build script of linkgen-capi, from every spec in `model/` (read with the one
//! spec reader), into OUT_DIR:
//! - `strokes.rs`: the drive cylinders' names and strokes (what the streaming
//!   estimator's stroke check needs);
//! - `per_linkage.rs`: the C entry points of each linkage and variant by name
//!   (`linkgen_<linkage>_phi_k2`, `linkgen_<linkage>_<variant>_phi_d2`, …), thin
//!   wrappers bound to the generated items `linkgen_core::generated::<linkage>::…`,
//!   so they cannot drift from the registry (a missing item fails to compile);
//!   their C parameters are read from the id entry points in `src/lib.rs`
//!   (`linkgen_phi_k2`, …) less the id, so the two C signatures cannot drift either.
//!   `capi/tests/header.rs` hands this file to cbindgen beside `src/lib.rs`.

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
    let lib_rs = here.join("src/lib.rs");
    println!("cargo:rerun-if-changed={}", lib_rs.display());
    let lib = std::fs::read_to_string(&lib_rs).expect("src/lib.rs is readable");
    let params = Params::from_lib(&lib);
    let mut rows = String::new();
    let mut entries = String::new();
    for p in &specs {
        println!("cargo:rerun-if-changed={}", p.display());
        let spec = linkgen_spec::Spec::from_path(p).unwrap_or_else(|e| panic!("{e}"));
        let c = spec.drive_cylinders();
        let variants: Vec<&str> = spec.variants.iter().map(|v| v.name.as_str()).collect();
        entries += &entry_points(&params, &spec.name, &variants, c.len() == 2);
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
    std::fs::write(out.join("per_linkage.rs"), entries).expect("OUT_DIR is writable");
    // The C test compiles its C client with the cc crate for this target.
    let target = std::env::var("TARGET").expect("cargo sets TARGET");
    println!("cargo:rustc-env=LINKGEN_CAPI_TARGET={target}");
}

/// The C entry points of linkage `l` and its `variants`: phi_k2 per linkage;
/// phi_d2 and (with two drive cylinders) streaming new and push per variant.
fn entry_points(p: &Params, l: &str, variants: &[&str], streaming: bool) -> String {
    let Params {
        phi_k2,
        phi_d2,
        streaming_new,
        streaming_push,
    } = p;
    let lk = format!("linkgen_core::generated::{l}::LINKAGE_IMPL");
    let mut s = format!(
        r#"
/// Phi_k2 (Eq. 14) of `{l}`: [`linkgen_phi_k2`] without the id.
///
/// # Safety
/// As [`linkgen_phi_k2`].
#[no_mangle]
pub unsafe extern "C" fn linkgen_{l}_phi_k2({phi_k2}) -> i32 {{
    phi_k2_of(&{lk}, motion, out, detail)
}}
"#
    );
    for v in variants {
        let var = format!("linkgen_core::generated::{l}::{v}::MODEL");
        s += &format!(
            r#"
/// Phi_d2 (Eq. 42) of variant `{v}` of `{l}`: [`linkgen_phi_d2`] without the id.
///
/// # Safety
/// As [`linkgen_phi_d2`].
#[no_mangle]
pub unsafe extern "C" fn linkgen_{l}_{v}_phi_d2({phi_d2}) -> i32 {{
    phi_d2_of(&{lk}, &{var}, motion, [f_lift, f_tilt, phi_r, phi0], out, detail)
}}
"#
        );
        if !streaming {
            continue;
        }
        s += &format!(
            r#"
/// A streaming estimator of variant `{v}` of `{l}`: [`linkgen_streaming_new`] without the id.
#[no_mangle]
pub extern "C" fn linkgen_{l}_{v}_streaming_new({streaming_new}) -> *mut LinkgenStreaming {{
    streaming_new_of(&{lk}, &{var}, delay)
}}

/// [`linkgen_streaming_push`] for a handle of `linkgen_{l}_{v}_streaming_new`;
/// a handle of another variant is [`LINKGEN_INVALID_ARGUMENT`].
///
/// # Safety
/// As [`linkgen_streaming_push`].
#[no_mangle]
pub unsafe extern "C" fn linkgen_{l}_{v}_streaming_push({streaming_push}) -> i32 {{
    streaming_push_of(Some(({l:?}, {v:?})), handle, sample, out, detail)
}}
"#
        );
    }
    s
}

/// The C parameter lists of the per-linkage entry points: those of the id entry
/// points in `src/lib.rs`, less the leading linkage or variant id.
struct Params {
    phi_k2: String,
    phi_d2: String,
    streaming_new: String,
    streaming_push: String,
}

impl Params {
    fn from_lib(lib: &str) -> Self {
        Params {
            phi_k2: params_of(lib, "linkgen_phi_k2", 1),
            phi_d2: params_of(lib, "linkgen_phi_d2", 1),
            streaming_new: params_of(lib, "linkgen_streaming_new", 1),
            // A handle, not an id: the per-variant push takes every parameter.
            streaming_push: params_of(lib, "linkgen_streaming_push", 0),
        }
    }
}

/// The parameters of `fn name(...)` in `lib` without the first `skip`, as Rust
/// source (`a: T, b: U`). No parameter type of the C ABI holds a parenthesis.
fn params_of(lib: &str, name: &str, skip: usize) -> String {
    let head = format!("fn {name}(");
    let start = lib.find(&head).unwrap_or_else(|| panic!("src/lib.rs has no fn {name}")) + head.len();
    let len = lib[start..]
        .find(')')
        .unwrap_or_else(|| panic!("fn {name}'s parameters do not close"));
    let all: Vec<&str> = lib[start..start + len]
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .collect();
    assert!(all.len() > skip, "fn {name} has no parameter after its id");
    all[skip..].join(", ")
}
