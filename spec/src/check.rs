//! Every check of a spec that needs no geometry: names, numbers, references, units.
//!
//! The checks walk the parsed TOML in file order and stop at the first problem,
//! which names the entry (`body.boom`, `markers.tip`), the reason and, through
//! [`Locator`], the line and column. A spec that passes has its defaults filled
//! in and becomes the typed [`Spec`]. What needs the linkage's geometry beyond a
//! pin-to-pin length (topology, loop closure, the stroke box) is the symbolic
//! derivation's, which reads the canonical JSON of a spec that passed here.

use std::collections::HashMap;

use toml::{Table, Value};

use crate::locate::{location, Locator, Seg};
use crate::Spec;

/// g in m/s² when the spec gives none.
pub(crate) const DEFAULT_GRAVITY: f64 = 9.81;

/// Every table's allowed keys (schema 1, docs/spec-schema.md): a typo such as
/// `relativ_to` must fail, not silently change the model. New keys go here and
/// into the serde types of the crate root.
pub const KEYS: &[(&str, &[&str])] = &[
    (
        "top",
        &[
            "schema", "name", "title", "gravity", "body", "point", "joint", "cylinder", "markers", "coordinates",
            "trajectory", "load", "payload", "variant", "comparison",
        ],
    ),
    ("body", &["name", "paper_body", "mass", "com", "izz", "inertia", "note"]),
    ("point", &["name", "at", "on", "note"]),
    ("joint", &["name", "kind", "at", "bodies", "body", "axis", "note"]),
    ("cylinder", &["name", "from", "to", "stroke", "bore", "rod", "count", "note"]),
    ("markers", &["tip", "bottom", "load"]),
    ("coordinates", &["drive", "joint"]),
    ("coordinates.joint", &["name", "joint", "body", "from", "to", "relative_to"]),
    ("trajectory", &["zeta", "t_max", "attitude_peak"]),
    ("load", &["xi", "profile", "phi_r", "note"]),
    ("payload", &["com", "com_sd", "gyration", "note"]),
    ("variant", &["name", "title", "kinetic", "potential", "inertia_coordinates", "cylinders"]),
    ("comparison", &["exact", "claim"]),
    ("comparison.claim", &["variant", "against", "forces", "limit", "note"]),
];

/// Names the generated functions use for their own arguments and inputs: a
/// joint coordinate may not take them (it becomes an input of the same name).
pub const RESERVED: &[&str] = &["motion", "joint", "params", "forces", "q_joint", "drive_q", "phi0", "phi_r", "g"];

/// The load profiles of `[load].profile` (Section 5.2).
const PROFILES: &[&str] = &["sin_pi_t", "sin_pi_t_over_tmax", "constant"];

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in",
    "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self", "Self", "static", "struct",
    "super", "trait", "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn", "abstract",
    "become", "box", "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try",
    "gen", "union",
];

/// The first problem found: where, which entry, why.
#[derive(Debug)]
pub(crate) struct Problem {
    pub at: Option<crate::Location>,
    pub entry: String,
    pub reason: String,
}

type R<T> = Result<T, Problem>;

/// A key path into the spec, for the error's line and column.
#[derive(Clone, Default)]
struct P(Vec<Seg>);

impl P {
    fn k(&self, key: &str) -> P {
        let mut v = self.0.clone();
        v.push(Seg::Key(key.into()));
        P(v)
    }
    fn kn(&self, key: &str) -> P {
        let mut v = self.0.clone();
        v.push(Seg::KeyName(key.into()));
        P(v)
    }
    fn i(&self, index: usize) -> P {
        let mut v = self.0.clone();
        v.push(Seg::Index(index));
        P(v)
    }
}

fn top(key: &str) -> P {
    P::default().k(key)
}

/// Parses, checks and completes spec text.
pub(crate) fn read(text: &str) -> R<Spec> {
    let mut raw: Table = toml::from_str(text).map_err(|e| Problem {
        at: e.span().map(|s| location(text, s.start)),
        entry: "file".into(),
        reason: format!("invalid TOML: {}", one_line(e.message())),
    })?;
    let locator = Locator::new(text);
    let ck = Ck { loc: &locator };
    let defaults = ck.spec(&raw)?;
    defaults.fill(&mut raw);
    // Every shape was checked above; a failure here is a gap in the checks,
    // reported like any other problem rather than a panic.
    Value::Table(raw).try_into::<Spec>().map_err(|e| Problem {
        at: None,
        entry: "file".into(),
        reason: one_line(&e.to_string()),
    })
}

fn one_line(s: &str) -> String {
    s.trim().lines().map(str::trim).collect::<Vec<_>>().join("; ")
}

/// A value as TOML writes it, for "got …".
fn shown(v: &Value) -> String {
    match v {
        Value::Float(x) => num(*x),
        other => other.to_string(),
    }
}

/// A number as TOML writes it: `2100.0`, `nan`, `-inf`.
fn num(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:?}")
    }
}

/// `x` to 6 significant digits, trailing zeros dropped (C's `%.6g` for lengths).
fn sig6(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return num(x);
    }
    let decimals = (5 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Sign {
    Any,
    Positive,
    NonNegative,
}

/// The defaults to fill in once the spec has passed.
struct Defaults {
    title: String,
    travel_index: usize,
    tip: String,
    bodies: Vec<String>,
}

impl Defaults {
    /// Title, gravity, the prismatic axis, `markers.load` and each variant's
    /// title and `potential`, exactly as the schema documents them.
    fn fill(self, raw: &mut Table) {
        let text = |s: &str| Value::String(s.to_string());
        raw.entry("title").or_insert_with(|| text(&self.title));
        raw.entry("gravity").or_insert(Value::Float(DEFAULT_GRAVITY));
        if let Some(Value::Table(j)) = raw.get_mut("joint").and_then(|v| v.get_mut(self.travel_index)) {
            j.entry("axis").or_insert_with(|| Value::Array(vec![Value::Float(1.0), Value::Float(0.0)]));
        }
        if let Some(Value::Table(m)) = raw.get_mut("markers") {
            m.entry("load").or_insert_with(|| text(&self.tip));
        }
        let all: Vec<Value> = self.bodies.iter().map(|b| text(b)).collect();
        if let Some(Value::Array(vs)) = raw.get_mut("variant") {
            for v in vs.iter_mut() {
                if let Value::Table(v) = v {
                    let name = v.get("name").and_then(Value::as_str).unwrap_or_default().to_string();
                    v.entry("title").or_insert_with(|| text(&name));
                    v.entry("potential").or_insert_with(|| Value::Array(all.clone()));
                }
            }
        }
    }
}

/// A revolute joint as the checks need it: the pin's point and its two bodies.
struct Revolute {
    at: String,
    bodies: [String; 2],
}

struct Ck<'a> {
    loc: &'a Locator<'a>,
}

impl Ck<'_> {
    fn fail<T>(&self, path: &P, entry: &str, reason: impl Into<String>) -> R<T> {
        Err(Problem {
            at: self.loc.find(&path.0),
            entry: entry.to_string(),
            reason: reason.into(),
        })
    }

    fn table<'v>(&self, v: &'v Value, path: &P, entry: &str) -> R<&'v Table> {
        match v {
            Value::Table(t) => Ok(t),
            other => self.fail(path, entry, format!("expected a table, got {}", shown(other))),
        }
    }

    /// The entries of an array of tables (`[[body]]`), or none when absent.
    fn tables<'v>(&self, raw: &'v Table, key: &str) -> R<Vec<&'v Table>> {
        match raw.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| self.table(v, &top(key).i(i), &format!("{key}[{i}]")))
                .collect(),
            Some(other) => self.fail(
                &top(key),
                key,
                format!("expected an array of tables ([[{key}]]), got {}", shown(other)),
            ),
        }
    }

    fn known_keys(&self, t: &Table, path: &P, entry: &str, kind: &str) -> R<()> {
        let allowed = KEYS.iter().find(|(k, _)| *k == kind).map_or(&[][..], |(_, v)| *v);
        let mut unknown: Vec<&str> = t.keys().map(String::as_str).filter(|k| !allowed.contains(k)).collect();
        if unknown.is_empty() {
            return Ok(());
        }
        unknown.sort_unstable();
        let mut sorted = allowed.to_vec();
        sorted.sort_unstable();
        self.fail(
            &path.kn(unknown[0]),
            entry,
            format!(
                "unknown key{} {} (allowed: {})",
                if unknown.len() > 1 { "s" } else { "" },
                unknown.join(", "),
                sorted.join(", ")
            ),
        )
    }

    fn require<'v>(&self, t: &'v Table, path: &P, entry: &str, key: &str) -> R<&'v Value> {
        match t.get(key) {
            Some(v) => Ok(v),
            None => self.fail(path, entry, format!("missing '{key}'")),
        }
    }

    /// A spec name that becomes (part of) a Rust identifier.
    fn ident(&self, v: &Value, path: &P, entry: &str, what: &str) -> R<String> {
        let name = match v {
            Value::String(s) => s.as_str(),
            other => {
                return self.fail(
                    path,
                    entry,
                    format!("{what} {} is not a valid identifier (a string of letters, digits and '_', starting with a letter)", shown(other)),
                )
            }
        };
        let mut chars = name.chars();
        let ok = chars.next().is_some_and(|c| c.is_ascii_alphabetic())
            && chars.all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return self.fail(
                path,
                entry,
                format!("{what} '{name}' is not a valid identifier (letters, digits and '_', starting with a letter)"),
            );
        }
        if RUST_KEYWORDS.contains(&name) || RUST_KEYWORDS.contains(&name.to_lowercase().as_str()) {
            return self.fail(path, entry, format!("{what} '{name}' is a Rust keyword"));
        }
        Ok(name.to_string())
    }

    /// An entry's `name`: an identifier, required.
    fn name_of(&self, t: &Table, path: &P, entry: &str) -> R<String> {
        let v = self.require(t, path, entry, "name")?;
        self.ident(v, &path.k("name"), entry, "name")
    }

    fn number(&self, v: &Value, path: &P, entry: &str, what: &str, sign: Sign) -> R<f64> {
        let x = match v {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            other => return self.fail(path, entry, format!("{what} must be a number (got {})", shown(other))),
        };
        if !x.is_finite() {
            return self.fail(path, entry, format!("{what} must be finite (got {})", num(x)));
        }
        if sign == Sign::Positive && x <= 0.0 {
            return self.fail(path, entry, format!("{what} must be > 0 (got {})", num(x)));
        }
        if sign == Sign::NonNegative && x < 0.0 {
            return self.fail(path, entry, format!("{what} must be >= 0 (got {})", num(x)));
        }
        Ok(x)
    }

    /// `table.key` as a number, required.
    fn number_at(&self, t: &Table, path: &P, entry: &str, key: &str, sign: Sign) -> R<f64> {
        let v = self.require(t, path, entry, key)?;
        self.number(v, &path.k(key), entry, key, sign)
    }

    fn vec2(&self, v: &Value, path: &P, entry: &str, what: &str) -> R<[f64; 2]> {
        match v {
            Value::Array(a) if a.len() == 2 => Ok([
                self.number(&a[0], &path.i(0), entry, what, Sign::Any)?,
                self.number(&a[1], &path.i(1), entry, what, Sign::Any)?,
            ]),
            other => self.fail(path, entry, format!("{what} must be [x, y] (got {})", shown(other))),
        }
    }

    fn vec2_at(&self, t: &Table, path: &P, entry: &str, key: &str) -> R<[f64; 2]> {
        let v = self.require(t, path, entry, key)?;
        self.vec2(v, &path.k(key), entry, key)
    }

    /// An optional free-text key (`title`, `note`, `profile`): a string when given.
    fn text(&self, t: &Table, path: &P, entry: &str, key: &str) -> R<Option<String>> {
        match t.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.clone())),
            Some(other) => self.fail(&path.k(key), entry, format!("{key} must be a string (got {})", shown(other))),
        }
    }

    /// A reference to another entry by name: a string.
    fn reference(&self, v: &Value, path: &P, entry: &str, what: &str) -> R<String> {
        match v {
            Value::String(s) => Ok(s.clone()),
            other => self.fail(path, entry, format!("{what} must be a name (got {})", shown(other))),
        }
    }

    /// A list of names (`potential`, `cylinders`, `drive`).
    fn names(&self, v: &Value, path: &P, entry: &str, what: &str) -> R<Vec<(String, P)>> {
        match v {
            Value::Array(a) => a
                .iter()
                .enumerate()
                .map(|(i, x)| self.reference(x, &path.i(i), entry, what).map(|n| (n, path.i(i))))
                .collect(),
            other => self.fail(path, entry, format!("{what} must be a list of names (got {})", shown(other))),
        }
    }

    /// Names must stay distinct once lower-cased (they become Rust identifiers).
    fn unique(&self, kind: &str, names: &[(String, P)]) -> R<()> {
        let mut seen: HashMap<String, &str> = HashMap::new();
        for (n, path) in names {
            if let Some(first) = seen.get(&n.to_lowercase()) {
                return self.fail(
                    path,
                    &format!("{kind}.{n}"),
                    format!("duplicate {kind} name (clashes with '{first}' once lower-cased for Rust)"),
                );
            }
            seen.insert(n.to_lowercase(), n);
        }
        Ok(())
    }

    /// The whole spec, in file order; the defaults to fill in when it passes.
    fn spec(&self, raw: &Table) -> R<Defaults> {
        self.known_keys(raw, &P::default(), "file", "top")?;
        match raw.get("schema") {
            Some(Value::Integer(1)) => {}
            other => {
                let got = other.map_or("none".to_string(), shown);
                return self.fail(&top("schema"), "schema", format!("unsupported schema {got} (expected 1)"));
            }
        }
        for key in ["trajectory", "load", "payload", "markers", "coordinates", "comparison"] {
            if let Some(v) = raw.get(key) {
                let t = self.table(v, &top(key), key)?;
                self.known_keys(t, &top(key), key, key)?;
            }
        }
        if let Some(Value::Table(c)) = raw.get("comparison") {
            if let Some(Value::Array(claims)) = c.get("claim") {
                for (i, claim) in claims.iter().enumerate() {
                    let p = top("comparison").k("claim").i(i);
                    let entry = format!("comparison.claim[{i}]");
                    let t = self.table(claim, &p, &entry)?;
                    self.known_keys(t, &p, &entry, "comparison.claim")?;
                }
            }
        }
        self.run_tables(raw)?;
        let name = self.name_of(raw, &P::default(), "name")?;
        let title = self.text(raw, &P::default(), "title", "title")?.unwrap_or_else(|| name.clone());
        if let Some(g) = raw.get("gravity") {
            self.number(g, &top("gravity"), "gravity", "gravity", Sign::Positive)?;
        }
        let bodies = self.bodies(raw)?;
        let points = self.points(raw, &bodies)?;
        let (revolutes, travel, travel_index) = self.joints(raw, &bodies, &points)?;
        let carried = self.carriers(&bodies, &points, &revolutes)?;
        let cylinders = self.cylinders(raw, &points)?;
        let tip = self.markers(raw, &points)?;
        let drive = self.drive(raw, &travel, &cylinders)?;
        let coords = self.joint_coordinates(raw, &travel, &bodies, &points, &carried)?;
        self.variants(raw, &bodies, &points, &coords, &drive)?;
        Ok(Defaults {
            title,
            travel_index,
            tip,
            bodies,
        })
    }

    /// `[payload]`, `[trajectory]` and `[load]`: read by the runtime only, checked
    /// here so that a bad entry fails the build too.
    fn run_tables(&self, raw: &Table) -> R<()> {
        if let Some(Value::Table(pl)) = raw.get("payload") {
            let p = top("payload");
            self.vec2_at(pl, &p, "payload", "com")?;
            self.number_at(pl, &p, "payload", "com_sd", Sign::NonNegative)?;
            self.number_at(pl, &p, "payload", "gyration", Sign::NonNegative)?;
            self.text(pl, &p, "payload", "note")?;
        }
        if let Some(Value::Table(t)) = raw.get("trajectory") {
            let p = top("trajectory");
            self.number_at(t, &p, "trajectory", "zeta", Sign::Positive)?;
            self.number_at(t, &p, "trajectory", "t_max", Sign::Positive)?;
            self.number_at(t, &p, "trajectory", "attitude_peak", Sign::Any)?;
        }
        if let Some(Value::Table(l)) = raw.get("load") {
            let p = top("load");
            self.number_at(l, &p, "load", "xi", Sign::Any)?;
            let profile = self.require(l, &p, "load", "profile")?;
            if !profile.as_str().is_some_and(|s| PROFILES.contains(&s)) {
                return self.fail(
                    &p.k("profile"),
                    "load",
                    format!("profile must be one of {} (got {})", PROFILES.join(", "), shown(profile)),
                );
            }
            self.number_at(l, &p, "load", "phi_r", Sign::Any)?;
            self.text(l, &p, "load", "note")?;
        }
        Ok(())
    }

    /// `[[body]]`: names, mass > 0, izz >= 0, com, the optional inertia tensor.
    fn bodies(&self, raw: &Table) -> R<Vec<String>> {
        let mut names = Vec::new();
        for (i, b) in self.tables(raw, "body")?.into_iter().enumerate() {
            let p = top("body").i(i);
            let name = self.name_of(b, &p, &format!("body[{i}]"))?;
            let entry = format!("body.{name}");
            self.known_keys(b, &p, &entry, "body")?;
            if let Some(v) = b.get("paper_body") {
                if !matches!(v, Value::Integer(n) if (0..=i64::from(u32::MAX)).contains(n)) {
                    return self.fail(
                        &p.k("paper_body"),
                        &entry,
                        format!("paper_body must be a non-negative integer (got {})", shown(v)),
                    );
                }
            }
            self.number_at(b, &p, &entry, "mass", Sign::Positive)?;
            let izz = self.number_at(b, &p, &entry, "izz", Sign::NonNegative)?;
            self.vec2_at(b, &p, &entry, "com")?;
            if let Some(t) = b.get("inertia") {
                self.inertia(t, &p.k("inertia"), &entry, izz)?;
            }
            self.text(b, &p, &entry, "note")?;
            names.push((name, p.k("name")));
        }
        if names.len() < 2 {
            return self.fail(&top("body"), "body", "need at least the vehicle and one more body");
        }
        self.unique("body", &names)?;
        Ok(names.into_iter().map(|(n, _)| n).collect())
    }

    /// The full tensor about the com (Eq. 21): 3×3, symmetric, [2][2] = izz.
    fn inertia(&self, t: &Value, p: &P, entry: &str, izz: f64) -> R<()> {
        let rows = match t {
            Value::Array(r) if r.len() == 3 && r.iter().all(|x| x.as_array().is_some_and(|c| c.len() == 3)) => r,
            _ => return self.fail(p, entry, "inertia must be a 3x3 array"),
        };
        let mut m = [[0.0; 3]; 3];
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.as_array().into_iter().flatten().enumerate() {
                m[r][c] = self.number(v, &p.i(r).i(c), entry, "inertia", Sign::Any)?;
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                if (m[r][c] - m[c][r]).abs() > 1e-9 * (1.0 + m[r][c].abs()) {
                    return self.fail(&p.i(r).i(c), entry, "inertia tensor must be symmetric");
                }
            }
        }
        if (m[2][2] - izz).abs() > 1e-9 * (1.0 + izz) {
            return self.fail(
                &p.i(2).i(2),
                entry,
                format!("inertia[2][2] = {} differs from izz = {}", num(m[2][2]), num(izz)),
            );
        }
        Ok(())
    }

    fn known_body(&self, bodies: &[String], name: &str, path: &P, entry: &str) -> R<()> {
        if bodies.iter().any(|b| b == name) {
            Ok(())
        } else {
            self.fail(path, entry, format!("unknown body '{name}' (bodies: {})", bodies.join(", ")))
        }
    }

    fn known_point(&self, points: &Points, name: &str, path: &P, entry: &str) -> R<()> {
        if points.iter().any(|(n, ..)| n == name) {
            Ok(())
        } else {
            self.fail(path, entry, format!("unknown point '{name}'"))
        }
    }

    /// `[[point]]`: names, positions, the `on` body.
    fn points(&self, raw: &Table, bodies: &[String]) -> R<Points> {
        let mut points = Vec::new();
        for (i, t) in self.tables(raw, "point")?.into_iter().enumerate() {
            let p = top("point").i(i);
            let name = self.name_of(t, &p, &format!("point[{i}]"))?;
            let entry = format!("point.{name}");
            self.known_keys(t, &p, &entry, "point")?;
            let at = self.vec2_at(t, &p, &entry, "at")?;
            self.text(t, &p, &entry, "note")?;
            let on = match t.get("on") {
                Some(v) => {
                    let b = self.reference(v, &p.k("on"), &entry, "on")?;
                    self.known_body(bodies, &b, &p.k("on"), &entry)?;
                    Some(b)
                }
                None => None,
            };
            points.push((name, at, on, p));
        }
        let names: Vec<(String, P)> = points.iter().map(|(n, _, _, p)| (n.clone(), p.k("name"))).collect();
        self.unique("point", &names)?;
        Ok(points)
    }

    /// `[[joint]]`: revolutes between two different bodies, exactly one prismatic
    /// along x0. Returns the revolutes, the travel joint's name and its index.
    fn joints(&self, raw: &Table, bodies: &[String], points: &Points) -> R<(Vec<Revolute>, String, usize)> {
        let mut revolutes = Vec::new();
        let mut prismatic = Vec::new();
        let mut names = Vec::new();
        for (i, j) in self.tables(raw, "joint")?.into_iter().enumerate() {
            let p = top("joint").i(i);
            let name = self.name_of(j, &p, &format!("joint[{i}]"))?;
            names.push((name.clone(), p.k("name")));
            let entry = format!("joint.{name}");
            self.known_keys(j, &p, &entry, "joint")?;
            let kind = self.require(j, &p, &entry, "kind")?;
            match kind.as_str() {
                Some("revolute") => revolutes.push(self.revolute(j, &p, &entry, bodies, points)?),
                Some("prismatic") => {
                    self.prismatic(j, &p, &entry, bodies)?;
                    prismatic.push((name.clone(), i));
                }
                _ => {
                    return self.fail(
                        &p.k("kind"),
                        &entry,
                        format!("unknown joint kind {} (revolute or prismatic)", shown(kind)),
                    )
                }
            }
            self.text(j, &p, &entry, "note")?;
        }
        self.unique("joint", &names)?;
        if prismatic.len() != 1 {
            return self.fail(
                &top("joint"),
                "joint",
                format!(
                    "need exactly one prismatic joint (the vehicle's travel), found {}",
                    prismatic.len()
                ),
            );
        }
        let (travel, index) = prismatic.remove(0);
        Ok((revolutes, travel, index))
    }

    /// None of `keys` in `t`: they belong to another kind of entry (`applies_to`).
    fn only_elsewhere(&self, t: &Table, path: &P, entry: &str, keys: &[&str], applies_to: &str) -> R<()> {
        match keys.iter().find(|k| t.contains_key(**k)) {
            Some(k) => self.fail(&path.kn(k), entry, format!("'{k}' applies to {applies_to} only")),
            None => Ok(()),
        }
    }

    /// A revolute joint: a known pin point between two different known bodies.
    fn revolute(&self, j: &Table, p: &P, entry: &str, bodies: &[String], points: &Points) -> R<Revolute> {
        self.only_elsewhere(j, p, entry, &["body", "axis"], "prismatic joints")?;
        let at = self.reference(self.require(j, p, entry, "at")?, &p.k("at"), entry, "at")?;
        self.known_point(points, &at, &p.k("at"), entry)?;
        let bs = self.require(j, p, entry, "bodies")?;
        let pair = self.names(bs, &p.k("bodies"), entry, "bodies")?;
        if pair.len() != 2 {
            return self.fail(&p.k("bodies"), entry, "bodies must list exactly two bodies");
        }
        for (b, bp) in &pair {
            self.known_body(bodies, b, bp, entry)?;
        }
        if pair[0].0 == pair[1].0 {
            return self.fail(
                &p.k("bodies"),
                entry,
                format!("joint references itself: both ends are body '{}'", pair[0].0),
            );
        }
        Ok(Revolute {
            at,
            bodies: [pair[0].0.clone(), pair[1].0.clone()],
        })
    }

    /// The prismatic (travel) joint: a known body, along x0 if an axis is given.
    fn prismatic(&self, j: &Table, p: &P, entry: &str, bodies: &[String]) -> R<()> {
        self.only_elsewhere(j, p, entry, &["at", "bodies"], "revolute joints")?;
        let b = self.reference(self.require(j, p, entry, "body")?, &p.k("body"), entry, "body")?;
        self.known_body(bodies, &b, &p.k("body"), entry)?;
        if let Some(a) = j.get("axis") {
            let axis = self.vec2(a, &p.k("axis"), entry, "axis")?;
            if (axis[0] - 1.0).abs() > 1e-12 || axis[1].abs() > 1e-12 {
                return self.fail(
                    &p.k("axis"),
                    entry,
                    "axis must be [1, 0]: the ground frame's x0 is the travel direction",
                );
            }
        }
        Ok(())
    }

    /// Every point is carried by a body: its `on` body, or both bodies of the
    /// revolute at it (and an `on` there must be one of them). Returns each
    /// body's points.
    fn carriers(&self, bodies: &[String], points: &Points, revolutes: &[Revolute]) -> R<HashMap<String, Vec<String>>> {
        let mut carried: HashMap<String, Vec<String>> = bodies.iter().map(|b| (b.clone(), Vec::new())).collect();
        for (name, _, on, p) in points {
            let pin = revolutes.iter().find(|r| &r.at == name);
            if let (Some(b), Some(r)) = (on, pin) {
                if !r.bodies.contains(b) {
                    return self.fail(
                        &p.k("on"),
                        &format!("point.{name}"),
                        format!("'on = {b}' but the revolute at it joins {} and {}", r.bodies[0], r.bodies[1]),
                    );
                }
            }
            let mut owners: Vec<&String> = on.iter().collect();
            for r in revolutes.iter().filter(|r| &r.at == name) {
                owners.extend(r.bodies.iter());
            }
            if owners.is_empty() {
                return self.fail(
                    p,
                    &format!("point.{name}"),
                    "point is attached to no body (give 'on' or put a revolute joint at it)",
                );
            }
            for b in owners {
                let list = carried.entry(b.clone()).or_default();
                if !list.contains(name) {
                    list.push(name.clone());
                }
            }
        }
        Ok(carried)
    }

    /// `[[cylinder]]`: two different known pins, a stroke that contains the
    /// reference length, bore > rod > 0, count >= 1. Returns the names.
    fn cylinders(&self, raw: &Table, points: &Points) -> R<Vec<String>> {
        let mut names = Vec::new();
        for (i, c) in self.tables(raw, "cylinder")?.into_iter().enumerate() {
            let p = top("cylinder").i(i);
            let name = self.name_of(c, &p, &format!("cylinder[{i}]"))?;
            let entry = format!("cylinder.{name}");
            self.known_keys(c, &p, &entry, "cylinder")?;
            let pin = |key: &str| -> R<[f64; 2]> {
                let n = self.reference(self.require(c, &p, &entry, key)?, &p.k(key), &entry, key)?;
                self.known_point(points, &n, &p.k(key), &entry)?;
                Ok(points.iter().find(|(x, ..)| *x == n).map(|(_, at, ..)| *at).unwrap_or_default())
            };
            let base = pin("from")?;
            let end = pin("to")?;
            if c.get("from") == c.get("to") {
                return self.fail(&p.k("to"), &entry, "cylinder references itself: from and to are the same point");
            }
            let stroke = self.vec2_at(c, &p, &entry, "stroke")?;
            if !(0.0 < stroke[0] && stroke[0] < stroke[1]) {
                return self.fail(
                    &p.k("stroke"),
                    &entry,
                    format!(
                        "stroke must be [min, max] with 0 < min < max (got [{}, {}])",
                        num(stroke[0]),
                        num(stroke[1])
                    ),
                );
            }
            let bore = self.number_at(c, &p, &entry, "bore", Sign::Positive)?;
            let rod = self.number_at(c, &p, &entry, "rod", Sign::Positive)?;
            if rod >= bore {
                return self.fail(
                    &p.k("rod"),
                    &entry,
                    format!("rod ({}) must be thinner than bore ({})", num(rod), num(bore)),
                );
            }
            let count = self.require(c, &p, &entry, "count")?;
            if !matches!(count, Value::Integer(n) if (1..=i64::from(u32::MAX)).contains(n)) {
                return self.fail(
                    &p.k("count"),
                    &entry,
                    format!("count must be a positive integer (got {})", shown(count)),
                );
            }
            let reference = (end[0] - base[0]).hypot(end[1] - base[1]);
            if !(stroke[0] <= reference && reference <= stroke[1]) {
                return self.fail(
                    &p.k("stroke"),
                    &entry,
                    format!(
                        "the stroke cannot assemble at the reference configuration: pin-to-pin length there is {} m, \
                         outside the stroke [{}, {}]",
                        sig6(reference),
                        num(stroke[0]),
                        num(stroke[1])
                    ),
                );
            }
            self.text(c, &p, &entry, "note")?;
            names.push((name, p.k("name")));
        }
        self.unique("cylinder", &names)?;
        Ok(names.into_iter().map(|(n, _)| n).collect())
    }

    /// `[markers]`: tip and bottom required, load optional; all known points.
    /// Returns the tip (the default load point).
    fn markers(&self, raw: &Table, points: &Points) -> R<String> {
        let v = self.require(raw, &P::default(), "markers", "markers")?;
        let m = self.table(v, &top("markers"), "markers")?;
        let p = top("markers");
        let marker = |key: &str, required: bool| -> R<Option<String>> {
            let entry = format!("markers.{key}");
            let v = match (m.get(key), required) {
                (Some(v), _) => v,
                (None, true) => return self.fail(&p, "markers", format!("missing '{key}'")),
                (None, false) => return Ok(None),
            };
            let n = self.reference(v, &p.k(key), &entry, key)?;
            self.known_point(points, &n, &p.k(key), &entry)?;
            Ok(Some(n))
        };
        let tip = marker("tip", true)?.unwrap_or_default();
        marker("bottom", true)?;
        marker("load", false)?;
        Ok(tip)
    }

    /// `coordinates.drive` (Eq. 1): the prismatic joint, then two different cylinders.
    fn drive(&self, raw: &Table, travel: &str, cylinders: &[String]) -> R<Vec<String>> {
        let v = self.require(raw, &P::default(), "coordinates", "coordinates")?;
        let c = self.table(v, &top("coordinates"), "coordinates")?;
        let p = top("coordinates").k("drive");
        let entry = "coordinates.drive";
        let drive = self.names(self.require(c, &top("coordinates"), "coordinates", "drive")?, &p, entry, "drive")?;
        if drive.len() != 3 {
            return self.fail(&p, entry, "drive space must list 3 entries: the prismatic joint and two cylinders");
        }
        if drive[0].0 != travel {
            return self.fail(
                &drive[0].1,
                entry,
                format!("first drive coordinate must be the prismatic joint '{travel}'"),
            );
        }
        for (d, dp) in &drive[1..] {
            if !cylinders.contains(d) {
                return self.fail(dp, entry, format!("unknown cylinder '{d}'"));
            }
        }
        if drive[1].0 == drive[2].0 {
            return self.fail(&drive[2].1, entry, "the two drive cylinders must differ");
        }
        Ok(drive.into_iter().map(|(n, _)| n).collect())
    }

    /// `[[coordinates.joint]]` (Section 3.1): s_v on the travel joint, then two
    /// body-line angles. Returns the coordinates' names.
    fn joint_coordinates(
        &self,
        raw: &Table,
        travel: &str,
        bodies: &[String],
        points: &Points,
        carried: &HashMap<String, Vec<String>>,
    ) -> R<Vec<String>> {
        let coords = match raw.get("coordinates").and_then(Value::as_table) {
            Some(c) => c,
            None => return self.fail(&P::default(), "coordinates", "missing 'coordinates'"),
        };
        let base = top("coordinates");
        let list = self.require(coords, &base, "coordinates", "joint")?;
        let entries = match list {
            Value::Array(a) if a.len() == 3 => a,
            _ => {
                return self.fail(
                    &base.k("joint"),
                    "coordinates.joint",
                    "joint space must list 3 coordinates: s_v and two angles",
                )
            }
        };
        let mut names: Vec<(String, P)> = Vec::new();
        for (i, v) in entries.iter().enumerate() {
            let p = base.k("joint").i(i);
            let jc = self.table(v, &p, &format!("coordinates.joint[{i}]"))?;
            let name = self.name_of(jc, &p, &format!("coordinates.joint[{i}]"))?;
            let entry = format!("coordinates.joint.{name}");
            self.known_keys(jc, &p, &entry, "coordinates.joint")?;
            self.unreserved_coordinate(&name, i, &p, &entry)?;
            if i == 0 {
                self.travel_coordinate(jc, &p, &entry, travel)?;
            } else {
                let earlier = names.get(1..).unwrap_or(&[]);
                self.angle_coordinate(jc, &p, &entry, bodies, points, carried, earlier)?;
            }
            names.push((name, p.k("name")));
        }
        self.unique("coordinates.joint", &names)?;
        Ok(names.into_iter().map(|(n, _)| n).collect())
    }

    /// A coordinate's name may not be one the generated code uses: an argument
    /// name, or (for the angles) s_v and the l_, f_, p_ prefixes.
    fn unreserved_coordinate(&self, name: &str, i: usize, p: &P, entry: &str) -> R<()> {
        let prefixed = ["l_", "f_", "p_"].iter().any(|x| name.starts_with(x));
        if !(RESERVED.contains(&name) || (i > 0 && (name == "s_v" || prefixed))) {
            return Ok(());
        }
        let mut r = RESERVED.to_vec();
        r.sort_unstable();
        self.fail(
            &p.k("name"),
            entry,
            format!(
                "the name '{name}' is reserved in generated code (arguments {}, s_v, and the prefixes l_, f_, p_)",
                r.join(", ")
            ),
        )
    }

    /// The first joint coordinate: s_v on the travel joint.
    fn travel_coordinate(&self, jc: &Table, p: &P, entry: &str, travel: &str) -> R<()> {
        self.only_elsewhere(jc, p, entry, &["body", "from", "to", "relative_to"], "the angle coordinates")?;
        if jc.get("joint").and_then(Value::as_str) != Some(travel) {
            return self.fail(
                &p.k("joint"),
                entry,
                format!("the first joint coordinate must be the travel joint '{travel}'"),
            );
        }
        Ok(())
    }

    /// An angle coordinate: the line `from` → `to` of a known body, both points
    /// on it, optionally relative to an `earlier` angle coordinate.
    #[allow(clippy::too_many_arguments)]
    fn angle_coordinate(
        &self,
        jc: &Table,
        p: &P,
        entry: &str,
        bodies: &[String],
        points: &Points,
        carried: &HashMap<String, Vec<String>>,
        earlier: &[(String, P)],
    ) -> R<()> {
        self.only_elsewhere(jc, p, entry, &["joint"], "the first coordinate (the travel)")?;
        let b = self.reference(self.require(jc, p, entry, "body")?, &p.k("body"), entry, "body")?;
        self.known_body(bodies, &b, &p.k("body"), entry)?;
        for key in ["from", "to"] {
            let n = self.reference(self.require(jc, p, entry, key)?, &p.k(key), entry, key)?;
            self.known_point(points, &n, &p.k(key), entry)?;
            if !carried.get(&b).is_some_and(|ps| ps.contains(&n)) {
                return self.fail(&p.k(key), entry, format!("point '{n}' is not on body '{b}'"));
            }
        }
        let Some(rel) = jc.get("relative_to") else {
            return Ok(());
        };
        if !rel.as_str().is_some_and(|r| earlier.iter().any(|(n, _)| n == r)) {
            let shown_rel = rel.as_str().map_or_else(|| shown(rel), str::to_string);
            return self.fail(
                &p.k("relative_to"),
                entry,
                format!("relative_to '{shown_rel}' must name an earlier angle coordinate"),
            );
        }
        Ok(())
    }

    /// `[[variant]]` (Section 5.2): kinetic bodies, potential bodies, inertia
    /// coordinates, the cylinders in τ; at least one variant.
    fn variants(&self, raw: &Table, bodies: &[String], points: &Points, coords: &[String], drive: &[String]) -> R<()> {
        let mut names = Vec::new();
        for (i, v) in self.tables(raw, "variant")?.into_iter().enumerate() {
            let p = top("variant").i(i);
            let name = self.name_of(v, &p, &format!("variant[{i}]"))?;
            let entry = format!("variant.{name}");
            self.known_keys(v, &p, &entry, "variant")?;
            self.text(v, &p, &entry, "title")?;
            let kin_v = self.require(v, &p, &entry, "kinetic")?;
            let kin = self.table(kin_v, &p.k("kinetic"), &format!("{entry}.kinetic"))?;
            let mut keys: Vec<&String> = kin.keys().collect();
            keys.sort();
            for b in keys {
                let kp = p.k("kinetic").k(b);
                self.known_body(bodies, b, &p.k("kinetic").kn(b), &format!("{entry}.kinetic"))?;
                let how = &kin[b.as_str()];
                let bad = || {
                    self.fail(
                        &kp,
                        &format!("{entry}.kinetic.{b}"),
                        format!("expected \"full\" or {{ point_mass = \"P\" }}, got {}", shown(how)),
                    )
                };
                match how {
                    Value::String(s) if s == "full" => {}
                    Value::Table(t) if t.len() == 1 && t.contains_key("point_mass") => {
                        let pm = self.reference(&t["point_mass"], &kp.k("point_mass"), &format!("{entry}.kinetic.{b}"), "point_mass")?;
                        self.known_point(points, &pm, &kp.k("point_mass"), &format!("{entry}.kinetic.{b}"))?;
                    }
                    _ => return bad(),
                }
            }
            if let Some(pot) = v.get("potential") {
                let e = format!("{entry}.potential");
                for (b, bp) in self.names(pot, &p.k("potential"), &e, "potential")? {
                    self.known_body(bodies, &b, &bp, &e)?;
                }
            }
            let e = format!("{entry}.inertia_coordinates");
            let ic = self.require(v, &p, &entry, "inertia_coordinates")?;
            for (c, cp) in self.names(ic, &p.k("inertia_coordinates"), &e, "inertia_coordinates")? {
                if !coords.contains(&c) {
                    return self.fail(&cp, &e, format!("unknown joint coordinate '{c}' (have {})", coords.join(", ")));
                }
            }
            let e = format!("{entry}.cylinders");
            let cyl = self.require(v, &p, &entry, "cylinders")?;
            for (c, cp) in self.names(cyl, &p.k("cylinders"), &e, "cylinders")? {
                if !drive[1..].contains(&c) {
                    return self.fail(&cp, &e, format!("'{c}' is not a drive cylinder ({})", drive[1..].join(", ")));
                }
            }
            names.push((name, p.k("name")));
        }
        self.unique("variant", &names)?;
        if names.is_empty() {
            return self.fail(&P::default(), "variant", "no [[variant]] entries");
        }
        Ok(())
    }
}

/// The points in spec order: name, position, `on` body, key path.
type Points = Vec<(String, [f64; 2], Option<String>, P)>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn six_significant_digits_as_printf_g() {
        assert_eq!(sig6(1.991_040_3), "1.99104");
        assert_eq!(sig6(12.5), "12.5");
        assert_eq!(sig6(0.000_123_456_78), "0.000123457");
        assert_eq!(sig6(2.0), "2");
    }
}
