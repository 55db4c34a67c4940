//! Build script of linkgen-capi, from every spec in `model/` (read with the one
//! spec reader), into OUT_DIR:
//! - `strokes.rs`: the drive cylinders' names and strokes (what the streaming
//!   estimator's stroke check needs);
//! - `per_linkage.rs`: the C entry points of each linkage and variant by name
//!   (`linkgen_<linkage>_phi_k2`, `linkgen_<linkage>_<variant>_phi_d2`, …), thin
//!   wrappers bound to the generated items `linkgen_core::generated::<linkage>::…`,
//!   so they cannot drift from the registry (a missing item fails to compile).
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
    let mut rows = String::new();
    let mut entries = String::new();
    for p in &specs {
        println!("cargo:rerun-if-changed={}", p.display());
        let spec = linkgen_spec::Spec::from_path(p).unwrap_or_else(|e| panic!("{e}"));
        let c = spec.drive_cylinders();
        let variants: Vec<&str> = spec.variants.iter().map(|v| v.name.as_str()).collect();
        entries += &entry_points(&spec.name, &variants, c.len() == 2);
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
fn entry_points(l: &str, variants: &[&str], streaming: bool) -> String {
    let lk = format!("linkgen_core::generated::{l}::LINKAGE_IMPL");
    let mut s = format!(
        r#"
/// Phi_k2 (Eq. 14) of `{l}`: [`linkgen_phi_k2`] without the id.
///
/// # Safety
/// As [`linkgen_phi_k2`].
#[no_mangle]
pub unsafe extern "C" fn linkgen_{l}_phi_k2(
    motion: *const LinkgenDriveMotion,
    out: *mut LinkgenJointMotion,
    detail: *mut u32,
) -> i32 {{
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
pub unsafe extern "C" fn linkgen_{l}_{v}_phi_d2(
    motion: *const LinkgenDriveMotion,
    f_lift: f64,
    f_tilt: f64,
    phi_r: f64,
    phi0: f64,
    out: *mut LinkgenEstimate,
    detail: *mut u32,
) -> i32 {{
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
pub extern "C" fn linkgen_{l}_{v}_streaming_new(delay: u32) -> *mut LinkgenStreaming {{
    streaming_new_of(&{lk}, &{var}, delay)
}}

/// [`linkgen_streaming_push`] for a handle of `linkgen_{l}_{v}_streaming_new`;
/// a handle of another variant is [`LINKGEN_INVALID_ARGUMENT`].
///
/// # Safety
/// As [`linkgen_streaming_push`].
#[no_mangle]
pub unsafe extern "C" fn linkgen_{l}_{v}_streaming_push(
    handle: *mut LinkgenStreaming,
    sample: *const Sample,
    out: *mut LinkgenOutput,
    detail: *mut u32,
) -> i32 {{
    streaming_push_of(Some(({l:?}, {v:?})), handle, sample, out, detail)
}}
"#
        );
    }
    s
}
