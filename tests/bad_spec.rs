//! Spec errors fail generation and the runtime alike, with the spec file (and
//! line and column where known), the entry and the reason.
//!
//! Each case edits the text of `model/reverse_six_bar.toml`, writes it to a
//! temporary directory (as `reverse_six_bar.toml`, so the name check passes,
//! unless the name is what is tested) and runs `linkgen_codegen::check`, which
//! must fail with `EmitError::Spec("FILE[:LINE:COL]: ENTRY: REASON")`: one line,
//! no Python traceback. linkgen-spec is the one reader of spec TOML: the table
//! of malformed specs below must get the same message from the build and from
//! `linkgen validate`, `estimate` and `weigh`. The geometric checks (topology,
//! loop closure, stroke box) are the derivation's and have no line. The test
//! harness runs the cases in parallel; most fail within a second.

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
    let rest = after_file(&msg, &path);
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

/// The message after `FILE: ` or `FILE:LINE:COL: `.
fn after_file<'m>(msg: &'m str, path: &Path) -> &'m str {
    let rest = msg
        .strip_prefix(&path.display().to_string())
        .unwrap_or_else(|| panic!("the message does not start with the spec file {}:\n{msg}", path.display()));
    if let Some(r) = rest.strip_prefix(": ") {
        return r;
    }
    let (loc, r) = rest
        .split_once(": ")
        .unwrap_or_else(|| panic!("no ': ' after the file in {msg}"));
    let parts: Vec<&str> = loc.split(':').collect();
    assert!(
        parts.len() == 3 && parts[0].is_empty() && parts[1..].iter().all(|p| p.parse::<usize>().is_ok_and(|n| n > 0)),
        "FILE must be followed by ': ' or ':LINE:COL: ' in {msg}"
    );
    r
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
    let msg = expect_error(&t, "file", &["invalid TOML"]);
    assert!(msg.contains(".toml:33:"), "{msg}");
    let t = edit(&default_spec(), "[[body]]\nname = \"boom\"", "[[body\nname = \"boom\"");
    let msg = expect_error(&t, "file", &["invalid TOML"]);
    assert!(msg.contains(".toml:30:"), "{msg}");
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
    let here = Path::new("reverse_six_bar.toml");
    let s = linkgen_spec::Spec::parse(&text, here).unwrap();
    let p = s.payload.expect("the shipped spec has a [payload]");
    assert_eq!((p.com, p.com_sd, p.gyration), ([3.30, 0.50], 0.03, 0.45));
    let bad = edit(&text, "com_sd = 0.03", "com_sd = 0.03\ncom_sigma = 0.03");
    let e = linkgen_spec::Spec::parse(&bad, here).unwrap_err().to_string();
    assert!(e.contains("payload: unknown key com_sigma"), "{e}");
}

// ------------------------------------------------------------------ one reader: build and runtime agree

/// A malformed spec: an edit of the default spec, the entry and reason it must
/// be rejected with, and a text of the edited spec on whose line the error sits.
struct Malformed {
    from: &'static str,
    to: &'static str,
    entry: &'static str,
    reason: &'static str,
    line_of: &'static str,
}

const fn bad(from: &'static str, to: &'static str, entry: &'static str, reason: &'static str, line_of: &'static str) -> Malformed {
    Malformed {
        from,
        to,
        entry,
        reason,
        line_of,
    }
}

/// Names, numbers, references and units: everything linkgen-spec checks.
const MALFORMED: &[Malformed] = &[
    bad("schema = 1", "schema = 2", "schema", "unsupported schema 2 (expected 1)", "schema = 2"),
    bad("title = \"Reverse", "titel = \"Reverse", "file", "unknown key titel", "titel ="),
    bad("mass = 2100.0", "mass = 2100.0.0", "file", "invalid TOML", "mass = 2100.0.0"),
    bad("mass = 2100.0", "mass = -2100.0", "body.boom", "mass must be > 0 (got -2100.0)", "-2100.0"),
    bad("mass = 2100.0", "mass = \"heavy\"", "body.boom", "mass must be a number (got \"heavy\")", "\"heavy\""),
    bad("mass = 2100.0", "mass = nan", "body.boom", "mass must be finite (got nan)", "mass = nan"),
    bad("mass = 2100.0\n", "", "body.boom", "missing 'mass'", "[[body]]\nname = \"boom\""),
    bad("izz = 1900.0", "izz = -1.0", "body.boom", "izz must be >= 0", "izz = -1.0"),
    bad("com = [1.345, 1.537]", "com = [1.345]", "body.boom", "com must be [x, y]", "com = [1.345]"),
    bad("paper_body = 2", "paper_body = \"two\"", "body.boom", "paper_body must be a non-negative integer", "\"two\""),
    bad("izz = 1900.0", "izz = 1900.0\ninertia = [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1900.0]]", "body.boom", "inertia tensor must be symmetric", "inertia ="),
    bad("name = \"boom\"", "name = \"my-boom\"", "body[1]", "name 'my-boom' is not a valid identifier", "\"my-boom\""),
    bad("name = \"link\"", "name = \"Boom\"", "body.Boom", "duplicate body name (clashes with 'boom'", "name = \"Boom\""),
    bad("on = \"rocker\"", "on = \"rockr\"", "point.B1", "unknown body 'rockr'", "on = \"rockr\""),
    bad("bodies = [\"boom\", \"bucket\"]", "bodies = [\"boom\", \"boom\"]", "joint.O3", "joint references itself", "bodies = [\"boom\", \"boom\"]"),
    bad("at = \"O3\"", "at = \"O33\"", "joint.O3", "unknown point 'O33'", "at = \"O33\""),
    bad("kind = \"prismatic\"", "kind = \"slider\"", "joint.travel", "unknown joint kind \"slider\"", "\"slider\""),
    bad("to = \"B1\"", "to = \"B9\"", "cylinder.tilt", "unknown point 'B9'", "to = \"B9\""),
    bad("rod = 0.100", "rod = 0.300", "cylinder.tilt", "rod (0.3) must be thinner than bore (0.2)", "rod = 0.300"),
    bad("count = 1", "count = 1.5", "cylinder.tilt", "count must be a positive integer (got 1.5)", "count = 1.5"),
    bad("stroke = [1.80, 2.25]", "stroke = [2.25, 1.80]", "cylinder.tilt", "0 < min < max", "stroke = [2.25"),
    bad("stroke = [1.80, 2.25]", "stroke = [2.30, 2.60]", "cylinder.tilt", "cannot assemble at the reference configuration: pin-to-pin length there is 1.99104 m", "stroke = [2.30"),
    bad("tip = \"tip\"", "tip = \"tipp\"", "markers.tip", "unknown point 'tipp'", "tip = \"tipp\""),
    bad("drive = [\"travel\", \"lift\", \"tilt\"]", "drive = [\"travel\", \"lift\", \"tlit\"]", "coordinates.drive", "unknown cylinder 'tlit'", "drive ="),
    bad("relative_to = \"theta2\"", "relativ_to = \"theta2\"", "coordinates.joint.theta3", "unknown key relativ_to (allowed:", "relativ_to"),
    bad("to = \"tip\"\nrelative_to", "to = \"B1\"\nrelative_to", "coordinates.joint.theta3", "point 'B1' is not on body 'bucket'", "to = \"B1\"\nrelative_to"),
    bad("xi = 50000.0", "xi = 50000.0\nphi = 1.0", "load", "unknown key phi", "phi = 1.0"),
    bad("profile = \"sin_pi_t\"", "profile = \"sine\"", "load", "profile must be one of sin_pi_t, sin_pi_t_over_tmax, constant", "\"sine\""),
    bad("t_max = 10.0", "t_max = 0.0", "trajectory", "t_max must be > 0", "t_max = 0.0"),
    bad("com_sd = 0.03", "com_sd = -0.03", "payload", "com_sd must be >= 0", "com_sd = -0.03"),
    bad("inertia_coordinates = [\"theta2\", \"theta3\"]", "inertia_coordinates = [\"theta2\", \"theta4\"]", "variant.model_1.inertia_coordinates", "unknown joint coordinate 'theta4'", "\"theta4\""),
    bad("cylinders = [\"lift\"]", "cylinders = [\"lift\", \"bucket\"]", "variant.model_1.cylinders", "'bucket' is not a drive cylinder", "cylinders = [\"lift\", \"bucket\"]"),
    bad("kinetic = { boom = \"full\", bucket = \"full\" }", "kinetic = { boom = \"fullx\", bucket = \"full\" }", "variant.model_1.kinetic.boom", "expected \"full\" or { point_mass = \"P\" }, got \"fullx\"", "\"fullx\""),
    bad("cylinders = [\"lift\"]\n", "cylinders = [\"lift\"]\npotential = [\"boom\", \"bukket\"]\n", "variant.model_1.potential", "unknown body 'bukket'", "\"bukket\""),
    bad("axis = [1.0, 0.0]", "axis = [0.0, 1.0]", "joint.travel", "axis must be [1, 0]", "axis = [0.0"),
];

fn linkgen_bin(args: &[&std::ffi::OsStr]) -> (Option<i32>, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_linkgen")).args(args).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let at = text.find(needle).unwrap_or_else(|| panic!("{needle:?} is not in the edited spec"));
    text[..at].matches('\n').count() + 1 + needle.chars().take_while(|&c| c == '\n').count()
}

#[test]
fn malformed_specs_get_the_same_located_error_from_the_build_and_every_command() {
    assert!(MALFORMED.len() >= 25);
    for case in MALFORMED {
        let text = edit(&default_spec(), case.from, case.to);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("reverse_six_bar.toml");
        std::fs::write(&path, &text).unwrap();
        // The build's reader.
        let msg = match linkgen_codegen::check(&root(), &path) {
            Err(EmitError::Spec(m)) => m,
            other => panic!("{:?} -> {:?}: expected a spec error, got {other:?}", case.from, case.to),
        };
        let located = format!("{}:{}:", path.display(), line_of(&text, case.line_of));
        assert!(msg.starts_with(&located), "expected the error at {located}, got:\n{msg}");
        let rest = after_file(&msg, &path);
        assert!(rest.starts_with(&format!("{}: ", case.entry)), "expected entry {}:\n{msg}", case.entry);
        assert!(rest.contains(case.reason), "expected {:?} in:\n{msg}", case.reason);
        assert!(!msg.contains('\n'), "{msg}");
        // The runtime's: the same first line from every command that reads a spec.
        let p = path.as_os_str();
        let os = std::ffi::OsStr::new;
        let (log, out) = (dir.path().join("log.csv"), dir.path().join("out"));
        for (cmd, args) in [
            ("validate", vec![os("validate"), os("--spec"), p, os("--out"), out.as_os_str()]),
            ("estimate", vec![os("estimate"), os("--spec"), p, os("--input"), log.as_os_str(), os("--output"), out.as_os_str()]),
            ("weigh", vec![os("weigh"), os("--spec"), p, os("--input"), log.as_os_str(), os("--output"), out.as_os_str()]),
        ] {
            let (code, err) = linkgen_bin(&args);
            assert_eq!(code, Some(1), "{cmd}: {err}");
            assert_eq!(err.lines().next(), Some(format!("error: {msg}").as_str()), "{cmd} differs from the build");
        }
    }
}

// ------------------------------------------------------------------ the four former divergences

#[test]
fn a_variant_potential_key_is_accepted_by_build_and_runtime() {
    // Documented and used by the derivation; the runtime reader used to refuse it.
    let t = edit(
        &default_spec(),
        "cylinders = [\"lift\"]\n",
        "cylinders = [\"lift\"]\npotential = [\"boom\", \"bucket\"]\n",
    );
    let (_dir, path, r) = generate(&t, "reverse_six_bar.toml");
    r.unwrap_or_else(|e| panic!("the build must accept `potential`: {e}"));
    let s = linkgen_spec::Spec::from_path(&path).unwrap();
    assert_eq!(s.variants[0].potential.as_deref(), Some(&["boom".to_string(), "bucket".to_string()][..]));
    // Absent, it is every body, in spec order.
    let all: Vec<String> = s.bodies.iter().map(|b| b.name.clone()).collect();
    assert_eq!(s.variants[1].potential.as_ref(), Some(&all));
}

#[test]
fn markers_load_defaults_to_the_tip_for_build_and_runtime() {
    let t = edit(&default_spec(), "load = \"R\"\n", "");
    let (_dir, path, r) = generate(&t, "reverse_six_bar.toml");
    r.unwrap_or_else(|e| panic!("markers.load is optional: {e}"));
    let s = linkgen_spec::Spec::from_path(&path).unwrap();
    assert_eq!(s.markers.load.as_deref(), Some("tip"));
    assert_eq!(s.load_marker(), "tip");
    let json: serde_json::Value = serde_json::from_str(&s.canonical_json().unwrap()).unwrap();
    assert_eq!(json["markers"]["load"], "tip", "the derivation reads the same default");
    // The reference simulator (validate's) takes the load at that point.
    let rm = linkgen::reference::ReferenceModel::new(&s).unwrap();
    assert!(rm.load_at(s.load_marker(), nalgebra::Vector2::new(0.0, -1.0)).is_some());
}

#[test]
fn kinetic_fullx_is_rejected_by_both_readers() {
    let t = edit(
        &default_spec(),
        "kinetic = { boom = \"full\", bucket = \"full\" }",
        "kinetic = { boom = \"fullx\", bucket = \"full\" }",
    );
    expect_error(&t, "variant.model_1.kinetic.boom", &["expected \"full\" or { point_mass = \"P\" }", "fullx"]);
    let e = linkgen_spec::Spec::parse(&t, Path::new("x.toml")).unwrap_err();
    assert_eq!(e.entry(), "variant.model_1.kinetic.boom");
    // Even serde alone (no checks) cannot represent it any more.
    assert!(toml::from_str::<linkgen_spec::Spec>(&t).is_err());
}

#[test]
fn the_travel_axis_must_be_x0_for_both_readers() {
    for axis in ["[0.0, 1.0]", "[0.7071, 0.7071]", "[2.0, 0.0]"] {
        let t = edit(&default_spec(), "axis = [1.0, 0.0]", &format!("axis = {axis}"));
        expect_error(&t, "joint.travel", &["axis must be [1, 0]"]);
        let e = linkgen_spec::Spec::parse(&t, Path::new("x.toml")).unwrap_err();
        assert_eq!(e.entry(), "joint.travel");
    }
    // Absent, it is [1, 0] (the reference simulator needs it explicit).
    let t = edit(&default_spec(), "axis = [1.0, 0.0]\n", "");
    let s = linkgen_spec::Spec::parse(&t, Path::new("x.toml")).unwrap();
    assert_eq!(s.prismatic().and_then(|j| j.axis), Some([1.0, 0.0]));
    linkgen::reference::ReferenceModel::new(&s).unwrap();
}

// ------------------------------------------------------------------ a spec with every documented key

/// Every key the reader allows, as `table.key`, from linkgen-spec's own list.
fn allowed_keys() -> Vec<String> {
    linkgen_spec::KEYS
        .iter()
        .flat_map(|(table, keys)| keys.iter().map(move |k| format!("{table}.{k}")))
        .collect()
}

/// Every key used in a spec's TOML, as `table.key` with the same table names.
fn used_keys(text: &str) -> std::collections::BTreeSet<String> {
    use toml::Value;
    let mut out = std::collections::BTreeSet::new();
    let raw: toml::Table = toml::from_str(text).unwrap();
    let mut add = |table: &str, t: &toml::Table| {
        for k in t.keys() {
            out.insert(format!("{table}.{k}"));
        }
    };
    add("top", &raw);
    for (key, v) in &raw {
        match v {
            Value::Table(t) if key == "comparison" => {
                add("comparison", t);
                for c in t.get("claim").and_then(Value::as_array).into_iter().flatten() {
                    add("comparison.claim", c.as_table().unwrap());
                }
            }
            Value::Table(t) if key == "coordinates" => {
                add("coordinates", t);
                for jc in t.get("joint").and_then(Value::as_array).into_iter().flatten() {
                    add("coordinates.joint", jc.as_table().unwrap());
                }
            }
            Value::Table(t) => add(key, t),
            Value::Array(a) => {
                for e in a.iter().filter_map(Value::as_table) {
                    add(key, e);
                }
            }
            _ => {}
        }
    }
    out
}

#[test]
fn a_spec_with_every_documented_key_builds_and_every_command_accepts_it() {
    // The TP-linkage spec in model/ uses every key (the ones that have defaults
    // with their default values, so its model is unchanged). It is a shipped
    // linkage: the build generated and compiled it from this very file (the
    // runtime refuses any other text), and the real commands run on it.
    let spec = root().join("model/tp_linkage.toml");
    let text = std::fs::read_to_string(&spec).unwrap();
    let used = used_keys(&text);
    let schema_doc = std::fs::read_to_string(root().join("docs/spec-schema.md")).unwrap();
    for k in allowed_keys() {
        assert!(used.contains(&k), "model/tp_linkage.toml does not use the key {k}");
        // A key in a table's field column, or a table as a section (`[[point]]`).
        let key = k.rsplit('.').next().unwrap();
        let documented = [format!("`{key}`"), format!("`{k}`"), format!("`[{key}]`"), format!("`[[{key}]]`")]
            .iter()
            .any(|d| schema_doc.contains(d.as_str()));
        assert!(documented, "docs/spec-schema.md does not document {k}");
    }
    // The build's checks (the committed module is what generated.rs keeps fresh).
    let warnings = linkgen_codegen::check(&root(), &spec).unwrap_or_else(|e| panic!("{e}"));
    assert!(warnings.is_empty(), "{warnings:?}");
    let l = linkgen::generated::linkage("tp_linkage").expect("compiled");
    assert_eq!(l.spec_hash(), linkgen_spec::spec_hash(&text), "compiled from this text");

    let dir = tempfile::tempdir().unwrap();
    let os = std::ffi::OsStr::new;
    let out = dir.path().join("validate");
    let (code, err) = linkgen_bin(&[os("validate"), os("--samples"), os("201"), os("--spec"), spec.as_os_str(), os("--out"), out.as_os_str()]);
    assert_eq!(code, Some(0), "validate: {err}");
    // validate's motion log (positions, rates, cylinder forces) is an estimate input.
    let log = out.join("motion.csv");
    let loads = dir.path().join("loads.csv");
    let (code, err) = linkgen_bin(&[os("estimate"), os("--spec"), spec.as_os_str(), os("--input"), log.as_os_str(), os("--output"), loads.as_os_str()]);
    assert_eq!(code, Some(0), "estimate: {err}");
    assert!(std::fs::read_to_string(&loads).unwrap().lines().count() > 100);
    // weigh reads the spec's [payload] too. It weighs the lift phase it finds in
    // this log (the validation run's bucket force reads as a payload); only the
    // acceptance of the spec and a complete output are checked here, the
    // weighing itself is tests/weigh_body.rs's.
    let cycles = dir.path().join("cycles.csv");
    let (code, err) = linkgen_bin(&[os("weigh"), os("--spec"), spec.as_os_str(), os("--input"), log.as_os_str(), os("--output"), cycles.as_os_str()]);
    assert_eq!(code, Some(0), "weigh: {err}");
    let rows = std::fs::read_to_string(&cycles).unwrap();
    assert!(rows.lines().count() >= 2, "weigh wrote no cycle:\n{rows}");
}
