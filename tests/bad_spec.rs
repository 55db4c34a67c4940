//! Spec errors fail generation with the spec file, the entry and the reason.
//!
//! Each case edits the text of `model/reverse_six_bar.toml`, writes it to a
//! temporary directory (as `reverse_six_bar.toml`, so the name check passes,
//! unless the name is what is tested) and runs `linkgen_codegen::generate`,
//! which must fail with `EmitError::Spec("FILE: ENTRY: REASON")`: one line,
//! no Python traceback. The test harness runs the cases in parallel; most fail
//! in validation within a second.

use std::path::{Path, PathBuf};

use linkgen_codegen::EmitError;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn default_spec() -> String {
    std::fs::read_to_string(root().join("model/reverse_six_bar.toml")).unwrap()
}

/// `text` with `from` replaced by `to`; `from` must occur exactly `n` times.
fn edit_n(text: &str, from: &str, to: &str, n: usize) -> String {
    let found = text.matches(from).count();
    assert_eq!(
        found, n,
        "the default spec should contain {from:?} {n} time(s), found {found}"
    );
    text.replace(from, to)
}

fn edit(text: &str, from: &str, to: &str) -> String {
    edit_n(text, from, to, 1)
}

/// Every quoted occurrence of a name renamed (bodies, points, cylinders).
fn rename(text: &str, old: &str, new: &str) -> String {
    let q = format!("\"{old}\"");
    assert!(text.contains(&q), "no {q} in the default spec");
    let out = text.replace(&q, &format!("\"{new}\""));
    // inline-table keys such as `kinetic = { boom = "full" }`, quoted so that
    // any new name stays valid TOML
    out.replace(&format!("{{ {old} ="), &format!("{{ \"{new}\" ="))
        .replace(&format!(", {old} ="), &format!(", \"{new}\" ="))
}

/// Extra entries placed before the cylinders section.
fn insert(text: &str, extra: &str) -> String {
    edit(
        text,
        "# ---------------------------------------------------------------- cylinders",
        &format!("{extra}\n# ---------------------------------------------------------------- cylinders"),
    )
}

fn body(name: &str, com: [f64; 2]) -> String {
    format!(
        "\n[[body]]\nname = \"{name}\"\nmass = 50.0\ncom = [{}, {}]\nizz = 2.0\n",
        com[0], com[1]
    )
}

fn point(name: &str, at: [f64; 2]) -> String {
    format!("\n[[point]]\nname = \"{name}\"\nat = [{}, {}]\n", at[0], at[1])
}

fn pin(name: &str, a: &str, b: &str) -> String {
    format!("\n[[joint]]\nname = \"{name}\"\nkind = \"revolute\"\nat = \"{name}\"\nbodies = [\"{a}\", \"{b}\"]\n")
}

/// Writes `text` as `dir/file_name` and runs the derivation's checks on it
/// (`linkgen_codegen::check`: everything that can reject a spec, without the
/// dynamics). Only a spec that passes them is derived in full, so that an error
/// raised later would still be found; the full derivation of a good spec is
/// tests/generated.rs's, once per run.
fn generate(text: &str, file_name: &str) -> (tempfile::TempDir, PathBuf, Result<Vec<String>, EmitError>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(file_name);
    std::fs::write(&path, text).unwrap();
    let r = linkgen_codegen::check(&root(), &path);
    (dir, path, r)
}

/// Generation fails with "PATH: ENTRY: REASON", ENTRY one of `entries`, and
/// REASON containing every one of `reasons`. Returns the message.
fn expect_error_in(text: &str, file_name: &str, entries: &[&str], reasons: &[&str]) -> String {
    let (dir, path, r) = generate(text, file_name);
    let r = r.and_then(|_| linkgen_codegen::generate(&root(), &path, &dir.path().join("scratch")).map(|_| ()));
    let msg = match r {
        Err(EmitError::Spec(msg)) => msg,
        Err(e) => panic!("expected EmitError::Spec naming {entries:?}, got another error: {e:?}"),
        Ok(_) => panic!("expected EmitError::Spec naming {entries:?} ({reasons:?}), but generation succeeded"),
    };
    assert!(
        !msg.contains("Traceback") && !msg.contains('\n'),
        "not a clean one-line spec error:\n{msg}"
    );
    let prefix = format!("{}: ", path.display());
    let rest = msg
        .strip_prefix(&prefix)
        .unwrap_or_else(|| panic!("the message does not start with the spec file {prefix:?}:\n{msg}"));
    let entry = entries
        .iter()
        .find(|e| rest.starts_with(&format!("{e}: ")))
        .unwrap_or_else(|| panic!("the message does not name the entry {entries:?}:\n{msg}"));
    let reason = &rest[entry.len() + 2..];
    for r in reasons {
        assert!(reason.contains(r), "the reason does not say {r:?}:\n{msg}");
    }
    eprintln!("{msg}");
    msg
}

fn expect_error(text: &str, entry: &str, reasons: &[&str]) -> String {
    expect_error_in(text, "reverse_six_bar.toml", &[entry], reasons)
}

// ------------------------------------------------------------------ control

#[test]
fn control_an_unmodified_copy_generates() {
    // The edits below are the only reason the cases fail.
    // (Its full derivation is tests/generated.rs's; here it passes every check.)
    let (_dir, _path, r) = generate(&default_spec(), "reverse_six_bar.toml");
    let warnings = r.unwrap_or_else(|e| panic!("the default spec, copied, must pass the checks: {e}"));
    assert!(warnings.is_empty(), "{warnings:?}");
}

// ------------------------------------------------------------------ names that do not resolve

#[test]
fn unknown_body_in_a_point() {
    let t = edit(&default_spec(), "on = \"rocker\"", "on = \"rockr\"");
    expect_error(&t, "point.B1", &["unknown body 'rockr'"]);
}

#[test]
fn unknown_body_in_a_joint() {
    let t = edit(
        &default_spec(),
        "bodies = [\"boom\", \"bucket\"]",
        "bodies = [\"boom\", \"buckt\"]",
    );
    expect_error(&t, "joint.O3", &["unknown body 'buckt'"]);
}

#[test]
fn unknown_body_in_a_variant() {
    let t = edit(
        &default_spec(),
        "kinetic = { boom = \"full\", bucket = \"full\" }",
        "kinetic = { boom = \"full\", bukket = \"full\" }",
    );
    expect_error(&t, "variant.model_1.kinetic", &["unknown body 'bukket'"]);
}

#[test]
fn unknown_point_in_a_cylinder() {
    let t = edit(&default_spec(), "to = \"B1\"", "to = \"B9\"");
    expect_error(&t, "cylinder.tilt", &["unknown point 'B9'"]);
}

#[test]
fn unknown_point_in_a_joint() {
    let t = edit(&default_spec(), "at = \"O3\"", "at = \"O33\"");
    expect_error(&t, "joint.O3", &["unknown point 'O33'"]);
}

#[test]
fn unknown_point_as_a_marker() {
    let t = edit(&default_spec(), "tip = \"tip\"", "tip = \"tipp\"");
    expect_error(&t, "markers.tip", &["unknown point 'tipp'"]);
}

// ------------------------------------------------------------------ mass

#[test]
fn missing_mass() {
    let t = edit(&default_spec(), "mass = 2100.0\n", "");
    expect_error(&t, "body.boom", &["missing 'mass'"]);
}

#[test]
fn negative_or_zero_mass() {
    for m in ["-2100.0", "0.0"] {
        let t = edit(&default_spec(), "mass = 2100.0", &format!("mass = {m}"));
        expect_error(&t, "body.boom", &["mass must be > 0"]);
    }
}

#[test]
fn non_numeric_mass() {
    for (m, why) in [
        ("\"heavy\"", "mass must be a number"),
        ("true", "mass must be a number"),
        ("nan", "mass must be finite"),
    ] {
        let t = edit(&default_spec(), "mass = 2100.0", &format!("mass = {m}"));
        expect_error(&t, "body.boom", &[why]);
    }
}

// ------------------------------------------------------------------ joints and loops

#[test]
fn joint_that_references_itself() {
    let t = edit(
        &default_spec(),
        "bodies = [\"boom\", \"bucket\"]",
        "bodies = [\"boom\", \"boom\"]",
    );
    expect_error(&t, "joint.O3", &["references itself", "boom"]);
}

#[test]
fn over_constrained_loop_caught_at_a_closure_point() {
    // A plate pinned to the vehicle (S3) and twice to the boom (S1, S2) welds
    // the boom to the vehicle: once the boom is placed, the plate has three
    // known pins and S3 cannot close when the lift moves.
    let extra = [
        body("plate", [0.8, 1.6]),
        point("S1", [0.9, 1.8]),
        point("S2", [1.2, 1.5]),
        point("S3", [0.5, 1.7]),
        pin("S1", "boom", "plate"),
        pin("S2", "boom", "plate"),
        pin("S3", "vehicle", "plate"),
    ]
    .concat();
    let t = insert(&default_spec(), &extra);
    expect_error(&t, "point.S3", &["loop cannot close", "plate", "over-constrained"]);
}

#[test]
fn over_constrained_loop_caught_as_an_idle_cylinder() {
    // A second pin S between boom and bucket welds the bucket to the boom: the
    // rocker follows from the link, and the tilt cylinder has nothing to move.
    let t = insert(
        &default_spec(),
        &[point("S", [2.6, 0.9]), pin("S", "boom", "bucket")].concat(),
    );
    expect_error(&t, "cylinder.tilt", &["over-constrained", "loop cannot close"]);
}

/// The entries an over-constrained extra strut S1-S2 may be reported at.
const STRUT_ENTRIES: [&str; 6] = ["point.S1", "point.S2", "joint.S1", "joint.S2", "body.strut", "topology"];

#[test]
fn over_constrained_loop_second_link_between_rocker_and_bucket() {
    // A second link (strut) between rocker and bucket: with both cylinders
    // driving, the rocker-strut-bucket-boom loop cannot close.
    let extra = [
        body("strut", [2.6, 1.4]),
        point("S1", [2.3, 1.7]),
        point("S2", [2.9, 1.0]),
        pin("S1", "rocker", "strut"),
        pin("S2", "strut", "bucket"),
    ]
    .concat();
    let t = insert(&default_spec(), &extra);
    expect_error_in(&t, "reverse_six_bar.toml", &STRUT_ENTRIES, &["loop cannot close"]);
}

#[test]
fn over_constrained_loop_strut_between_vehicle_and_boom() {
    let extra = [
        body("strut", [0.8, 1.6]),
        point("S1", [0.9, 1.8]),
        point("S2", [0.5, 1.3]),
        pin("S1", "boom", "strut"),
        pin("S2", "vehicle", "strut"),
    ]
    .concat();
    let t = insert(&default_spec(), &extra);
    expect_error_in(&t, "reverse_six_bar.toml", &STRUT_ENTRIES, &["loop cannot close"]);
}

#[test]
fn over_constrained_loop_pin_between_rocker_and_bucket() {
    // The pin makes rocker, link and bucket one rigid triangle: any pin of that
    // loop (S, O5, O6) is a correct place to report it; the solution order
    // meets the contradiction at O6.
    let t = insert(
        &default_spec(),
        &[point("S", [2.5, 1.2]), pin("S", "rocker", "bucket")].concat(),
    );
    expect_error_in(
        &t,
        "reverse_six_bar.toml",
        &["point.S", "joint.S", "point.O5", "point.O6", "topology"],
        &["loop cannot close"],
    );
}

#[test]
fn floating_bodies_do_not_decompose() {
    // Without the pin O6 (O6 now only on the bucket) the link hangs from the
    // rocker alone and the bucket from the boom alone.
    let t = edit(
        &default_spec(),
        "[[joint]]\nname = \"O6\"\nkind = \"revolute\"\nat = \"O6\"\nbodies = [\"link\", \"bucket\"]\n",
        "",
    );
    let t = edit(
        &t,
        "name = \"O6\"\nat = [2.65, 1.079]",
        "name = \"O6\"\nat = [2.65, 1.079]\non = \"bucket\"",
    );
    expect_error(
        &t,
        "topology",
        &[
            "does not decompose into solvable triangles",
            "bodies bucket, link remain unsolved",
            "bucket (known points: O3)",
            "link (known points: O5)",
        ],
    );
}

#[test]
fn triad_without_an_applicable_dyad_does_not_decompose() {
    // The tilt cylinder on the link instead of the rocker: rocker, link and
    // bucket form a triad (one loop, three unknown angles, the cylinder length
    // the third equation); no triangle has two known sides.
    let t = edit(&default_spec(), "on = \"rocker\"", "on = \"link\"");
    expect_error(
        &t,
        "topology",
        &[
            "does not decompose into solvable triangles",
            "bodies bucket, rocker, link remain unsolved",
        ],
    );
}

#[test]
fn flat_triangle_at_the_reference() {
    // A1 on the line O2-A0: the lift triangle's assembly branch is ambiguous.
    let t = edit(&default_spec(), "at = [1.238, 1.024]", "at = [-0.105, 2.73]");
    expect_error(&t, "point.A1", &["triangle O2-A1-A0 is flat"]);
}

// ------------------------------------------------------------------ cylinders

#[test]
fn stroke_that_cannot_assemble_at_the_reference() {
    // |B0 B1| = 1.99104 m at the reference configuration.
    let t = edit(&default_spec(), "stroke = [1.80, 2.25]", "stroke = [2.30, 2.60]");
    expect_error(
        &t,
        "cylinder.tilt",
        &[
            "cannot assemble at the reference configuration",
            "1.99104",
            "[2.3, 2.6]",
        ],
    );
    let t = edit(&default_spec(), "stroke = [1.225, 1.994]", "stroke = [0.9, 1.2]");
    expect_error(&t, "cylinder.lift", &["cannot assemble at the reference configuration"]);
}

#[test]
fn stroke_end_that_never_assembles() {
    // At l_tilt = 2.8 m the linkage assembles for no lift length: with the boom
    // low the tilt triangle O4-B1-B0 cannot close, higher up the link triangle
    // O3-O6-O5 cannot. The cylinder can never reach that end.
    let t = edit(&default_spec(), "stroke = [1.80, 2.25]", "stroke = [1.80, 2.8]");
    expect_error(
        &t,
        "cylinder.tilt",
        &[
            "max end 2.8 m never assembles",
            "at none of 61 lengths of lift [1.225, 1.994]",
            "O3-O6-O5 at 56, O4-B1-B0 at 5",
        ],
    );
}

#[test]
fn stroke_box_that_assembles_only_in_part_warns() {
    // l_tilt up to 2.4 m: reachable with the boom raised, but with the boom low the
    // link triangle O3-O6-O5 opens. Generation succeeds and says where it fails.
    let t = edit(&default_spec(), "stroke = [1.80, 2.25]", "stroke = [1.80, 2.4]");
    let (_dir, path, r) = generate(&t, "reverse_six_bar.toml");
    let warnings = r.unwrap_or_else(|e| panic!("a partly assembling stroke box is not an error: {e}"));
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let w = &warnings[0];
    assert!(w.starts_with(&format!("{}: cylinder strokes: ", path.display())), "{w}");
    assert!(
        w.contains("4 of 49 grid points fail") && w.contains("triangle O3-O6-O5"),
        "{w}"
    );
    assert!(
        w.contains("l_lift = 1.225 m, l_tilt = 2.3 m") && w.contains("NoAssembly"),
        "{w}"
    );
    // Recorded in the header, where review sees it and build.rs finds it again:
    // emitted here from the committed IR (the emitter is pure), with the warning.
    let ir_text = std::fs::read_to_string(root().join("generated/reverse_six_bar.ir.json")).unwrap();
    let ir: linkgen_codegen::ir::Ir = serde_json::from_str(&ir_text).unwrap();
    let hash = "0".repeat(64);
    let em = linkgen_codegen::emit::module(&ir, "model/reverse_six_bar.toml", &hash, &hash, &[w.clone()]).unwrap();
    assert_eq!(linkgen_codegen::header_warnings(&em.code), vec![w.as_str()]);
}

// ------------------------------------------------------------------ identifiers

#[test]
fn name_that_is_not_a_rust_identifier() {
    for bad in ["my-boom", "2boom", "böom"] {
        let t = rename(&default_spec(), "boom", bad);
        expect_error(&t, "body[1]", &["is not a valid identifier", bad]);
    }
    let t = rename(&default_spec(), "B1", "B-1");
    expect_error(&t, "point[8]", &["is not a valid identifier", "B-1"]);
}

#[test]
fn name_that_is_a_rust_keyword() {
    for (old, kw, entry) in [
        ("boom", "fn", "body[1]"),
        ("bucket", "type", "body[2]"),
        ("R", "self", "point[11]"),
        ("tilt", "move", "cylinder[1]"),
    ] {
        let t = rename(&default_spec(), old, kw);
        expect_error(&t, entry, &["is a Rust keyword", kw]);
    }
}

#[test]
fn linkage_name_that_is_not_an_identifier() {
    let t = edit(
        &default_spec(),
        "name = \"reverse_six_bar\"",
        "name = \"reverse-six-bar\"",
    );
    expect_error_in(&t, "reverse-six-bar.toml", &["name"], &["is not a valid identifier"]);
}

#[test]
fn linkage_name_that_differs_from_the_file_name() {
    expect_error_in(
        &default_spec(),
        "zbar.toml",
        &["name"],
        &["must equal the file name", "zbar", "reverse_six_bar"],
    );
}

// ------------------------------------------------------------------ TOML

#[test]
fn invalid_toml() {
    let t = edit(&default_spec(), "mass = 2100.0", "mass = 2100.0.0");
    expect_error(&t, "file", &["invalid TOML", "line 33"]);
    let t = edit(&default_spec(), "[[body]]\nname = \"boom\"", "[[body\nname = \"boom\"");
    expect_error(&t, "file", &["invalid TOML", "line 30"]);
}

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let path: &Path = &dir.path().join("reverse_six_bar.toml");
    match linkgen_codegen::generate(&root(), path, &dir.path().join("scratch")) {
        Err(EmitError::Io { path: p, .. }) => assert_eq!(p, path),
        Err(EmitError::Spec(msg)) => assert!(
            msg.starts_with(&format!("{}: file: cannot read", path.display())),
            "{msg}"
        ),
        other => panic!(
            "expected an error naming the missing file, got {:?}",
            other.map(|g| g.name)
        ),
    }
}

#[test]
fn a_misspelt_key_is_rejected_not_ignored() {
    // `relativ_to` would silently make theta3 an absolute angle if ignored.
    let t = edit(&default_spec(), "relative_to = \"theta2\"", "relativ_to = \"theta2\"");
    expect_error(&t, "coordinates.joint.theta3", &["unknown key relativ_to", "allowed:"]);
    let t = edit(&default_spec(), "mass = 2100.0", "mass = 2100.0\nmasss = 3.0");
    expect_error(&t, "body.boom", &["unknown key masss"]);
}

#[test]
fn a_coordinate_may_not_take_a_name_the_generated_code_uses() {
    let t = default_spec()
        .replace("\"theta2\"", "\"motion\"")
        .replace("name = \"theta2\"", "name = \"motion\"");
    expect_error(&t, "coordinates.joint.motion", &["reserved in generated code"]);
}

#[test]
fn two_names_that_generate_the_same_identifier_are_rejected() {
    // Cylinders `lift` and `lift_d`: the rate of l_lift and the length of lift_d
    // would both be `l_lift_d` in generated code.
    let t = default_spec()
        .replace("name = \"tilt\"", "name = \"lift_d\"")
        .replace(
            "drive = [\"travel\", \"lift\", \"tilt\"]",
            "drive = [\"travel\", \"lift\", \"lift_d\"]",
        )
        .replace("cylinders = [\"lift\", \"tilt\"]", "cylinders = [\"lift\", \"lift_d\"]");
    expect_error(&t, "names", &["same generated name 'l_lift_d'"]);
}

// ------------------------------------------------------------------ the payload

#[test]
fn payload_with_an_unknown_key_or_a_negative_sd() {
    let t = edit(&default_spec(), "com_sd = 0.03", "com_sd = 0.03\ncom_sigma = 0.03");
    expect_error(&t, "payload", &["unknown key com_sigma"]);
    let t = edit(&default_spec(), "com_sd = 0.03", "com_sd = -0.03");
    expect_error(&t, "payload", &["com_sd must be >= 0"]);
    let t = edit(&default_spec(), "gyration = 0.45\n", "");
    expect_error(&t, "payload", &["missing 'gyration'"]);
}

#[test]
fn payload_is_read_by_the_runtime_reader_too() {
    let text = default_spec();
    let s: linkgen_spec::Spec = toml::from_str(&text).unwrap();
    let p = s.payload.expect("the shipped spec has a [payload]");
    assert_eq!((p.com, p.com_sd, p.gyration), ([3.30, 0.50], 0.03, 0.45));
    let bad = edit(&text, "com_sd = 0.03", "com_sd = 0.03\ncom_sigma = 0.03");
    let e = toml::from_str::<linkgen_spec::Spec>(&bad).unwrap_err().to_string();
    assert!(e.contains("com_sigma"), "{e}");
}
