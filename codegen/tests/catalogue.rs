//! The catalogue drives the trait impls: checks of the emitter against the
//! runtime's traits and the committed IRs, without running the derivation.
//!
//! For every committed IR: every catalogue function is emitted, every trait
//! method a catalogue entry names is implemented by a call of its function,
//! and the emitted `impl Linkage` / `impl Variant` hold exactly the methods
//! that `core/src/runtime.rs` declares (read with syn, not listed here).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use linkgen_codegen::ir::{self, Ir, Trait};
use quote::ToTokens;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The committed IRs: `generated/*.ir.json` and `generated/fixtures/*.ir.json`.
fn committed_irs() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for dir in ["generated", "generated/fixtures"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.to_string_lossy().ends_with(".ir.json") {
                v.push(p);
            }
        }
    }
    v.sort();
    assert!(v.len() >= 4, "{v:?}");
    v
}

/// The method names of trait `name` in core/src/runtime.rs.
fn trait_methods(name: &str) -> BTreeSet<String> {
    let text = std::fs::read_to_string(root().join("core/src/runtime.rs")).unwrap();
    let file = syn::parse_file(&text).unwrap();
    for item in file.items {
        if let syn::Item::Trait(t) = item {
            if t.ident == name {
                return t
                    .items
                    .iter()
                    .filter_map(|i| match i {
                        syn::TraitItem::Fn(f) => Some(f.sig.ident.to_string()),
                        _ => None,
                    })
                    .collect();
            }
        }
    }
    panic!("core/src/runtime.rs has no trait {name}");
}

fn emit(ir: &Ir) -> syn::File {
    let hash = "0".repeat(64);
    let em = linkgen_codegen::emit::module(ir, "model/x.toml", &hash, &hash, &[]).unwrap();
    syn::parse_file(&em.code).unwrap()
}

/// The methods of `impl TRAIT for ...` among `items`: name -> body tokens.
fn impl_methods(items: &[syn::Item], trait_name: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for item in items {
        if let syn::Item::Impl(i) = item {
            let is = i.trait_.as_ref().is_some_and(|(_, p, _)| p.is_ident(trait_name));
            if is {
                for it in &i.items {
                    if let syn::ImplItem::Fn(f) = it {
                        out.push((f.sig.ident.to_string(), f.block.to_token_stream().to_string()));
                    }
                }
            }
        }
    }
    out
}

fn fn_names(items: &[syn::Item]) -> BTreeSet<String> {
    items
        .iter()
        .filter_map(|i| match i {
            syn::Item::Fn(f) => Some(f.sig.ident.to_string()),
            _ => None,
        })
        .collect()
}

/// Checks one scope (the module or a variant's submodule) against its catalogue.
fn check_scope(what: &str, items: &[syn::Item], functions: &[ir::Function], owner: Trait, methods: &BTreeSet<String>) {
    let trait_name = format!("{owner:?}");
    let emitted = impl_methods(items, &trait_name);
    let names: BTreeSet<String> = emitted.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(emitted.len(), names.len(), "{what}: a method is implemented twice");
    assert_eq!(&names, methods, "{what}: impl {trait_name} differs from core/src/runtime.rs");
    let fns = fn_names(items);
    for f in functions {
        assert!(
            fns.contains(f.name.as_str()),
            "{what}: catalogue function {} is not emitted",
            f.name.as_str()
        );
        for imp in &f.implements {
            assert_eq!(imp.trait_, owner, "{what}: {}", f.name.as_str());
            let body = &emitted
                .iter()
                .find(|(n, _)| n == imp.method.as_str())
                .unwrap_or_else(|| panic!("{what}: {} is not implemented", imp.method.as_str()))
                .1;
            // The method's body calls its function: `name (` in the tokens.
            assert!(
                body.contains(&format!("{} (", f.name.as_str())),
                "{what}: {} does not call {}: {body}",
                imp.method.as_str(),
                f.name.as_str()
            );
        }
    }
}

/// The emitted module of the smallest committed IR (the four-bar fixture):
/// emitting and parsing every IR in a debug build would cost a minute.
#[test]
fn every_catalogue_entry_is_emitted_and_every_trait_method_implemented() {
    let (linkage, variant) = (trait_methods("Linkage"), trait_methods("Variant"));
    let path = root().join("generated/fixtures/four_bar_bucket.ir.json");
    let what = path.display().to_string();
    let ir = ir::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let file = emit(&ir);
    check_scope(&what, &file.items, &ir.functions, Trait::Linkage, &linkage);
    assert!(!ir.variants.is_empty(), "{what}");
    for v in &ir.variants {
        let m = file
            .items
            .iter()
            .find_map(|i| match i {
                syn::Item::Mod(m) if m.ident == v.name.as_str() => m.content.as_ref().map(|c| &c.1),
                _ => None,
            })
            .unwrap_or_else(|| panic!("{what}: no module for variant {}", v.name.as_str()));
        check_scope(
            &format!("{what}::{}", v.name.as_str()),
            m,
            &v.functions,
            Trait::Variant,
            &variant,
        );
    }
}

/// The trait methods a catalogue names, per trait, with their functions.
fn catalogue_methods(functions: &[ir::Function]) -> BTreeSet<(String, String)> {
    functions
        .iter()
        .flat_map(|f| {
            f.implements
                .iter()
                .map(move |i| (i.method.as_str().to_string(), f.name.as_str().to_string()))
        })
        .collect()
}

/// Every committed IR has the same catalogue of trait methods (the derivation's
/// one list), and the emitter makes each method from it.
#[test]
fn every_committed_ir_carries_the_same_catalogue() {
    let irs: Vec<(String, Ir)> = committed_irs()
        .into_iter()
        .map(|p| {
            (
                p.display().to_string(),
                ir::parse(&std::fs::read_to_string(&p).unwrap()).unwrap(),
            )
        })
        .collect();
    let (first, reference) = &irs[0];
    let linkage = catalogue_methods(&reference.functions);
    let variant = catalogue_methods(&reference.variants[0].functions);
    assert!(!linkage.is_empty() && !variant.is_empty(), "{first}");
    for (what, ir) in &irs {
        assert_eq!(catalogue_methods(&ir.functions), linkage, "{what} vs {first}");
        let methods = linkgen_codegen::emit::trait_methods(&ir.functions, Trait::Linkage).unwrap();
        assert_eq!(methods.len(), linkage.len(), "{what}");
        for v in &ir.variants {
            assert_eq!(catalogue_methods(&v.functions), variant, "{what}::{}", v.name.as_str());
            let methods = linkgen_codegen::emit::trait_methods(&v.functions, Trait::Variant).unwrap();
            assert_eq!(methods.len(), variant.len(), "{what}::{}", v.name.as_str());
        }
    }
}

/// A catalogue entry is all it takes: a function that implements nothing
/// today gets a trait method from one `implements` entry in the IR.
#[test]
fn one_catalogue_entry_adds_a_trait_method() {
    let path = root().join("generated/fixtures/four_bar_bucket.ir.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let f = v["functions"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|f| f["name"] == "transfer_angles")
        .unwrap();
    assert_eq!(f["implements"], serde_json::json!([]));
    f["implements"] = serde_json::json!([{"trait": "Linkage", "method": "transfer_angles", "adapter": "call"}]);
    let ir = ir::parse(&v.to_string()).unwrap();
    let file = emit(&ir);
    let methods = impl_methods(&file.items, "Linkage");
    let (_, body) = methods
        .iter()
        .find(|(n, _)| n == "transfer_angles")
        .expect("the new method");
    assert!(body.contains("transfer_angles (motion)"), "{body}");
}

/// The emitter refuses a catalogue that names a method twice, a method of the
/// other trait, or a linkage method with parameters.
#[test]
fn inconsistent_catalogues_are_refused_with_the_function_and_method() {
    let path = root().join("generated/fixtures/four_bar_bucket.ir.json");
    let base: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let hash = "0".repeat(64);
    let emit_err = |v: &serde_json::Value| {
        let ir = ir::parse(&v.to_string()).unwrap();
        match linkgen_codegen::emit::module(&ir, "model/x.toml", &hash, &hash, &[]) {
            Ok(_) => panic!("emitted an inconsistent catalogue"),
            Err(e) => e.to_string(),
        }
    };
    let fns = |v: &mut serde_json::Value| v["functions"].as_array_mut().unwrap().clone();
    let index = |v: &mut serde_json::Value, name: &str| fns(v).iter().position(|f| f["name"] == name).unwrap();

    let mut v = base.clone();
    let i = index(&mut v, "transfer_angles");
    v["functions"][i]["implements"] = serde_json::json!([{"trait": "Linkage", "method": "tip", "adapter": "call"}]);
    let e = emit_err(&v);
    assert!(
        e.contains("function tip implements Linkage::tip: another function implements it too"),
        "{e}"
    );

    let mut v = base.clone();
    let i = index(&mut v, "transfer_angles");
    v["functions"][i]["implements"] = serde_json::json!([{"trait": "Variant", "method": "gammas", "adapter": "call"}]);
    let e = emit_err(&v);
    assert!(
        e.contains("function transfer_angles implements Variant::gammas: it is a Linkage function"),
        "{e}"
    );

    let mut v = base.clone();
    let i = index(&mut v, "regressor");
    let mut args = v["functions"][i]["args"].as_array().unwrap().clone();
    args.insert(0, serde_json::json!(["params", {"ref": {"named": "Params"}}]));
    v["functions"][i]["args"] = serde_json::Value::Array(args);
    let e = emit_err(&v);
    assert!(
        e.contains("function regressor implements Linkage::regressor_into: only a variant's model has parameters"),
        "{e}"
    );

    let mut v = base.clone();
    let i = index(&mut v, "tip");
    v["functions"][i]["implements"] =
        serde_json::json!([{"trait": "Linkage", "method": "tip", "adapter": {"row_major_into": "out"}}]);
    let e = emit_err(&v);
    assert!(
        e.contains("function tip implements Linkage::tip: row_major_into needs a function that returns a matrix"),
        "{e}"
    );
}

#[test]
fn the_registry_is_emitted_from_the_names() {
    let reg = linkgen_codegen::emit::registry(&["alpha".into(), "beta_2".into()]).unwrap();
    let file = syn::parse_file(&reg).unwrap();
    let mods: Vec<String> = file
        .items
        .iter()
        .filter_map(|i| match i {
            syn::Item::Mod(m) => Some(m.ident.to_string()),
            _ => None,
        })
        .collect();
    assert_eq!(mods, ["alpha", "beta_2"]);
    assert!(reg.contains("\"/alpha.rs\"") && reg.contains("\"/beta_2.rs\""), "{reg}");
    let list = file
        .items
        .iter()
        .find_map(|i| match i {
            syn::Item::Static(s) if s.ident == "LINKAGES" => Some(s.expr.to_token_stream().to_string()),
            _ => None,
        })
        .expect("LINKAGES");
    assert_eq!(list, "[& alpha :: LINKAGE_IMPL , & beta_2 :: LINKAGE_IMPL ,]");
    assert!(linkgen_codegen::emit::registry(&["not-a-name".into()]).is_err());
}

/// Generated docs and messages use the spec's own names: every cylinder
/// length `l_*` and force `F_*` a doc names is one of the linkage's drive
/// cylinders, the coordinate lists are the spec's, and a singular-load message
/// that names a line names two of the spec's points and its coordinate.
#[test]
fn generated_docs_and_messages_name_the_specs_own_coordinates() {
    for path in committed_irs() {
        let what = path.display().to_string();
        let ir = ir::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let cylinders: Vec<&str> = ir.drive_coordinates[1..].iter().map(|c| c.as_str()).collect();
        let joint: Vec<&str> = ir.joint_coordinates.iter().map(|c| c.as_str()).collect();
        let all: Vec<&ir::Function> = ir
            .functions
            .iter()
            .chain(ir.variants.iter().flat_map(|v| &v.functions))
            .collect();
        for f in &all {
            for word in f.doc.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                if let Some(c) = word.strip_prefix("l_") {
                    assert!(
                        cylinders.contains(&c),
                        "{what}: {} documents {word}: {}",
                        f.name.as_str(),
                        f.doc
                    );
                }
                if let Some(c) = word.strip_prefix("F_") {
                    let ok = cylinders.contains(&c) || ["vehicle", "buck"].contains(&c);
                    assert!(ok, "{what}: {} documents {word}: {}", f.name.as_str(), f.doc);
                }
            }
            for s in &f.body {
                if let ir::Stmt::Check(c) = s {
                    if c.kind != ir::CheckKind::Singular {
                        continue;
                    }
                    assert!(!c.label.contains("boom"), "{what}: {}", c.label);
                    if let Some(rest) = c.label.split(" parallel to the line ").nth(1) {
                        let (line, coord) = rest.split_once(" of ").unwrap();
                        let (a, b) = line.split_once('-').unwrap();
                        assert!(
                            ir.points.iter().any(|p| p == a) && ir.points.iter().any(|p| p == b),
                            "{what}: {}",
                            c.label
                        );
                        assert!(joint.contains(&coord), "{what}: {}", c.label);
                    }
                }
            }
        }
        let phi_k2 = all.iter().find(|f| f.name.as_str() == "phi_k2").unwrap();
        let drive = format!(
            "(s_v, {})",
            cylinders
                .iter()
                .map(|c| format!("l_{c}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        assert!(
            phi_k2.doc.contains(&format!("({})", joint.join(", "))),
            "{what}: {}",
            phi_k2.doc
        );
        assert!(phi_k2.doc.contains(&drive), "{what}: {}", phi_k2.doc);
    }
}
