//! The IR that `derive.py` writes, as typed serde values (IR version 3, docs/ir.md).
//!
//! Every node is a serde enum in serde's own external tagging (`{"add": [...]}`,
//! `{"let": [name, expr]}`, `"f64"`), and every leaf that the emitter turns into
//! Rust is checked while it is read: identifiers are Rust identifiers, numbers
//! are finite and non-negative, vectors have 2 or 3 entries, a matrix has
//! rows x cols entries. [`parse`] reports a malformed node with its path in the
//! IR (`functions[3].body[10].let[1].add[0]`) and its line and column, so the
//! emitter itself never meets a malformed node.
//!
//! The IR also carries the catalogue of generated functions: each function's
//! name, arguments, return type, doc, and the runtime trait methods it
//! implements ([`Implements`]), from which the emitter writes the trait impls.

use proc_macro2::{Ident, Span};
use serde::Deserialize;

use crate::EmitError;

/// The IR version this emitter reads.
pub const IR_VERSION: u32 = 4;

/// Reads an IR file's text; a malformed node is named by its path, line and column.
pub fn parse(text: &str) -> Result<Ir, EmitError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let ir: Ir = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        EmitError::Ir(format!("at {path}: {}", e.into_inner()))
    })?;
    if ir.ir_version != IR_VERSION {
        return Err(EmitError::Ir(format!(
            "IR version {} (this emitter reads {IR_VERSION})",
            ir.ir_version
        )));
    }
    Ok(ir)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ir {
    pub ir_version: u32,
    pub generator_version: String,
    pub spec_hash: String,
    pub linkage: Name,
    pub title: String,
    pub bodies: Vec<String>,
    pub points: Vec<String>,
    pub joint_coordinates: Vec<Name>,
    pub drive_coordinates: Vec<Name>,
    pub params: Vec<Param>,
    pub structs: Vec<StructDef>,
    pub inertial: Inertial,
    /// The linkage's functions, which implement `Linkage` methods.
    pub functions: Vec<Function>,
    pub variants: Vec<VariantIr>,
}

/// A validated Rust identifier: ASCII letters, digits and `_`, not starting
/// with a digit, and not a keyword.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub struct Name(String);

impl TryFrom<String> for Name {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        let ok = s.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(format!("'{s}' is not an identifier"));
        }
        if syn::parse_str::<Ident>(&s).is_err() {
            return Err(format!("'{s}' is a Rust keyword"));
        }
        Ok(Name(s))
    }
}

impl Name {
    pub fn as_str(&self) -> &str {
        &self.0
    }
    /// The identifier's token (validated when it was read).
    pub fn ident(&self) -> Ident {
        Ident::new(&self.0, Span::call_site())
    }
}

/// A finite, non-negative f64 literal, read from the IR's decimal text (never
/// copied into Rust as text). Signs are [`Expr::Neg`] nodes.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "String")]
pub struct Number(pub f64);

impl TryFrom<String> for Number {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        let v: f64 = s.parse().map_err(|_| format!("bad number '{s}'"))?;
        if !v.is_finite() || v < 0.0 {
            return Err(format!("number '{s}' must be finite and non-negative"));
        }
        Ok(Number(v))
    }
}

/// The exponent of [`Expr::Powi`]: 2..=16 (written as products).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "u64")]
pub struct Exponent(pub u32);

impl TryFrom<u64> for Exponent {
    type Error = String;
    fn try_from(n: u64) -> Result<Self, String> {
        if (2..=16).contains(&n) {
            Ok(Exponent(n as u32))
        } else {
            Err(format!("powi exponent {n} is not in 2..=16"))
        }
    }
}

/// The operands of a sum or product: at least one.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "Vec<Expr>")]
pub struct Operands(pub Vec<Expr>);

impl TryFrom<Vec<Expr>> for Operands {
    type Error = String;
    fn try_from(v: Vec<Expr>) -> Result<Self, String> {
        if v.is_empty() {
            Err("a sum or product needs at least one operand".into())
        } else {
            Ok(Operands(v))
        }
    }
}

/// An expression tree of plain floating-point operators.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Expr {
    /// `{"num": "1.25"}`
    Num(Number),
    /// `{"var": "x"}`
    Var(Name),
    /// `{"add": [a, b, …]}`; a term `{"neg": t}` prints as `- t`.
    Add(Operands),
    /// `{"mul": [a, b, …]}`
    Mul(Operands),
    /// `{"div": [n, d]}`
    Div(Box<Expr>, Box<Expr>),
    /// `{"neg": a}`
    Neg(Box<Expr>),
    /// `{"powi": [a, n]}`, n in 2..=16.
    Powi(Box<Expr>, Exponent),
    Sqrt(Box<Expr>),
    Sin(Box<Expr>),
    Cos(Box<Expr>),
    Acos(Box<Expr>),
    Asin(Box<Expr>),
    Abs(Box<Expr>),
    /// `{"atan2": [y, x]}`
    Atan2(Box<Expr>, Box<Expr>),
}

impl Expr {
    /// The value of a constant (a number or a negated one), if it is one.
    pub fn constant(&self) -> Option<f64> {
        match self {
            Expr::Num(n) => Some(n.0),
            Expr::Neg(e) => e.constant().map(|v| -v),
            _ => None,
        }
    }
}

/// A constant expression (a parameter's value, a base-map coefficient).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "Expr")]
pub struct Constant(pub f64);

impl TryFrom<Expr> for Constant {
    type Error = String;
    fn try_from(e: Expr) -> Result<Self, String> {
        e.constant()
            .map(Constant)
            .ok_or_else(|| "a constant must be {\"num\": …} or {\"neg\": {\"num\": …}}".into())
    }
}

/// A vector length: 2 or 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "u64")]
pub struct Dim(pub usize);

impl TryFrom<u64> for Dim {
    type Error = String;
    fn try_from(n: u64) -> Result<Self, String> {
        if n == 2 || n == 3 {
            Ok(Dim(n as usize))
        } else {
            Err(format!("a vector has 2 or 3 entries, not {n}"))
        }
    }
}

/// A type of an argument, a return value or a struct field.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ty {
    /// `"f64"`
    F64,
    /// `{"vec": 3}`
    Vec(Dim),
    /// `{"mat": [rows, cols]}`
    Mat(usize, usize),
    /// `{"named": "DriveMotion"}`: a runtime or generated struct.
    Named(Name),
    /// `{"ref": T}`: `&T`.
    Ref(Box<Ty>),
}

/// A vector value's entries: 2 or 3.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "Vec<Expr>")]
pub struct VecEntries(pub Vec<Expr>);

impl TryFrom<Vec<Expr>> for VecEntries {
    type Error = String;
    fn try_from(v: Vec<Expr>) -> Result<Self, String> {
        if v.len() == 2 || v.len() == 3 {
            Ok(VecEntries(v))
        } else {
            Err(format!("a vector has 2 or 3 entries, not {}", v.len()))
        }
    }
}

/// A matrix value: rows, cols and rows x cols entries in row-major order.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "(usize, usize, Vec<Expr>)")]
pub struct MatEntries {
    pub rows: usize,
    pub cols: usize,
    pub entries: Vec<Expr>,
}

impl TryFrom<(usize, usize, Vec<Expr>)> for MatEntries {
    type Error = String;
    fn try_from((rows, cols, entries): (usize, usize, Vec<Expr>)) -> Result<Self, String> {
        if rows == 0 || cols == 0 || entries.len() != rows * cols {
            return Err(format!("a {rows} x {cols} matrix with {} entries", entries.len()));
        }
        Ok(MatEntries { rows, cols, entries })
    }
}

/// A function's return value, built from expressions.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Value {
    /// `{"f64": EXPR}`
    F64(Expr),
    /// `{"vec": [EXPR, …]}` (2 or 3)
    Vec(VecEntries),
    /// `{"mat": [rows, cols, [EXPR, …]]}`
    Mat(MatEntries),
    /// `{"struct": [Name, [[field, VALUE], …]]}`
    Struct(Name, Vec<(Name, Value)>),
}

/// One statement of a function body.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stmt {
    /// `{"let": [name, EXPR]}`
    Let(Name, Expr),
    /// `{"sin_cos": [sin_name, cos_name, EXPR]}`: both from one call (`EXPR.sin_cos()`).
    #[serde(rename = "sin_cos")]
    SinCos(Name, Name, Expr),
    /// `{"check": {...}}`: the symbol must be > 0 (strict) or >= 0.
    Check(Check),
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    pub var: Name,
    pub strict: bool,
    pub kind: CheckKind,
    /// The triangle or condition the error names.
    pub label: String,
}

/// What a failing check returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckKind {
    /// `EvalError::NoAssembly { triangle: label }`
    Triangle,
    /// `EvalError::Singular { condition: label }`
    Singular,
}

/// One segment of a bind path: a field name or an index.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged, expecting = "a path segment: a field name or an index")]
pub enum Seg {
    Index(usize),
    Field(Name),
}

/// An argument path (`m.q[0]`): an argument name, then fields and indices.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "Vec<Seg>")]
pub struct Path(pub Vec<Seg>);

impl TryFrom<Vec<Seg>> for Path {
    type Error = String;
    fn try_from(v: Vec<Seg>) -> Result<Self, String> {
        match v.first() {
            Some(Seg::Field(_)) => Ok(Path(v)),
            _ => Err("a bind path starts with an argument name".into()),
        }
    }
}

impl Path {
    /// The argument the path starts in.
    pub fn root(&self) -> &str {
        match self.0.first() {
            Some(Seg::Field(n)) => n.as_str(),
            _ => "",
        }
    }
}

/// An input symbol read from an argument field.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bind {
    pub var: Name,
    pub path: Path,
}

/// Which runtime trait a method belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Trait {
    /// `runtime::Linkage`, implemented by the module's `Kinematic`.
    Linkage,
    /// `runtime::Variant`, implemented by each variant's `Model`.
    Variant,
}

/// How a trait method is made from its generated function. The method takes
/// the function's arguments (an argument named `params` is the model's own
/// parameter set, `&self.params`) plus what the adapter adds, and returns
/// `Result<_, EvalError>`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Adapter {
    /// `"call"`: the function's value.
    Call,
    /// `{"field": [name, TY]}`: one field of the function's value, of type TY.
    Field(Name, Ty),
    /// `{"lookup": {"key": …, "path": […], "ty": TY}}`: the entry of the value
    /// (or of its field `path`) for a spec name, `Option<TY>`; the method
    /// takes `key: &str` after the function's arguments.
    Lookup { key: Name, path: Vec<Name>, ty: Ty },
    /// `{"row_major_into": out}`: the function's matrix, row-major, into
    /// `out: &mut [f64]` (as much of it as `out` holds); returns `()`.
    RowMajorInto(Name),
}

/// One trait method a generated function implements.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Implements {
    #[serde(rename = "trait")]
    pub trait_: Trait,
    pub method: Name,
    pub adapter: Adapter,
}

/// One generated function: the catalogue entry (name, doc, arguments, return
/// type, trait methods) and its straight-line body.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Function {
    pub name: Name,
    pub doc: String,
    /// `[name, type]` pairs.
    pub args: Vec<(Name, Ty)>,
    pub ret: Ty,
    pub fallible: bool,
    pub implements: Vec<Implements>,
    pub binds: Vec<Bind>,
    pub body: Vec<Stmt>,
    pub value: Value,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Param {
    pub name: Name,
    pub value: Constant,
    pub doc: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructDef {
    pub name: Name,
    pub doc: String,
    pub fields: Vec<Field>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Field {
    pub name: Name,
    pub ty: Ty,
    pub doc: String,
    /// The spec name this field holds (a point or body), for by-name lookup:
    /// a struct whose fields all have one gets `get(name)`.
    #[serde(default)]
    pub key: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantIr {
    pub name: Name,
    pub title: String,
    /// The variant's functions, which implement `Variant` methods.
    pub functions: Vec<Function>,
}

/// The regressor's parameters: the standard inertial parameters and the base
/// parameters found at build time.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertial {
    pub standard: Vec<StandardParam>,
    /// How many random samples of the stroke box were stacked.
    pub samples: u32,
    pub base: Vec<BaseParam>,
    /// Standard parameters that no cylinder force depends on.
    pub unidentifiable: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StandardParam {
    pub name: String,
    pub body: String,
    pub kind: StandardKind,
}

/// The kind of a standard inertial parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StandardKind {
    M,
    Mx,
    My,
    IzzO,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseParam {
    /// Named after its kept standard parameter.
    pub name: String,
    /// `[standard name, coefficient]`: pi_b = sum coefficient * pi_standard.
    pub combination: Vec<(String, Constant)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value as Json};

    /// A small IR that is valid in every node: one linkage function with a
    /// bind, a let, a check, a struct value and a catalogue entry.
    fn minimal() -> Json {
        json!({
            "ir_version": 4, "generator_version": "0.1.0", "spec_hash": "", "linkage": "toy", "title": "Toy",
            "bodies": ["vehicle"], "points": ["A"], "joint_coordinates": ["s_v"], "drive_coordinates": ["travel"],
            "params": [{"name": "m_vehicle", "value": {"neg": {"num": "1.5"}}, "doc": "mass"}],
            "structs": [{"name": "Points", "doc": "points", "fields": [{"name": "a", "ty": {"vec": 2}, "doc": "point A", "key": "A"}]}],
            "inertial": {"standard": [{"name": "m_vehicle", "body": "vehicle", "kind": "izz_o"}], "samples": 1,
                         "base": [{"name": "m_vehicle", "combination": [["m_vehicle", {"num": "1.0"}]]}], "unidentifiable": []},
            "functions": [{
                "name": "points", "doc": "Points.", "args": [["drive_q", {"ref": {"vec": 3}}]],
                "ret": {"named": "Points"}, "fallible": true,
                "implements": [{"trait": "Linkage", "method": "point",
                                "adapter": {"lookup": {"key": "name", "path": [], "ty": {"vec": 2}}}}],
                "binds": [{"var": "s_v", "path": ["drive_q", 0]}],
                "body": [{"let": ["x", {"add": [{"var": "s_v"}, {"powi": [{"var": "s_v"}, 2]}]}]},
                         {"check": {"var": "x", "strict": true, "kind": "triangle", "label": "A-B-C"}}],
                "value": {"struct": ["Points", [["a", {"vec": [{"var": "x"}, {"num": "0.0"}]}]]]}
            }],
            "variants": []
        })
    }

    fn parse_json(v: &Json) -> Result<Ir, String> {
        parse(&v.to_string()).map_err(|e| e.to_string())
    }

    #[test]
    fn the_minimal_ir_is_valid() {
        let ir = parse_json(&minimal()).unwrap();
        let f = &ir.functions[0];
        assert_eq!(f.implements[0].method.as_str(), "point");
        assert_eq!(ir.params[0].value.0, -1.5);
        assert!(matches!(&f.body[0], Stmt::Let(n, Expr::Add(_)) if n.as_str() == "x"));
    }

    /// Every malformed node is refused where it is read, with its path in
    /// the IR and the reason.
    #[test]
    fn malformed_nodes_are_named_by_path_and_reason() {
        let cases: &[(&str, Json, &str, &str)] = &[
            (
                "/functions/0/body/0/let/1",
                json!({"exp": {"var": "x"}}),
                "functions[0].body[0].let[1]",
                "unknown variant `exp`",
            ),
            (
                "/functions/0/body/0/let/1/add/0/var",
                json!("fn"),
                "functions[0].body[0].let[1].add[0].var",
                "'fn' is a Rust keyword",
            ),
            (
                "/functions/0/body/0/let/0",
                json!("a b"),
                "functions[0].body[0].let[0]",
                "'a b' is not an identifier",
            ),
            (
                "/functions/0/body/0/let/1/add/1/powi/1",
                json!(40),
                "functions[0].body[0].let[1].add[1].powi[1]",
                "not in 2..=16",
            ),
            (
                "/functions/0/body/0/let/1/add",
                json!([]),
                "functions[0].body[0].let[1].add",
                "at least one operand",
            ),
            (
                "/functions/0/body/1/check/kind",
                json!("polygon"),
                "functions[0].body[1].check.kind",
                "unknown variant `polygon`",
            ),
            (
                "/functions/0/body/1",
                json!({"assert": "x"}),
                "functions[0].body[1]",
                "unknown variant `assert`",
            ),
            (
                "/functions/0/value/struct/1/0/1/vec",
                json!([{"num": "1.0"}]),
                "functions[0].value.struct[1][0][1].vec",
                "2 or 3 entries, not 1",
            ),
            (
                "/functions/0/value/struct/1/0/1",
                json!({"mat": [2, 2, [{"num": "1.0"}]]}),
                "functions[0].value.struct[1][0][1].mat",
                "a 2 x 2 matrix with 1 entries",
            ),
            (
                "/functions/0/value/struct/1/0/1/vec/1/num",
                json!("nan"),
                "functions[0].value.struct[1][0][1].vec[1].num",
                "number 'nan' must be finite",
            ),
            (
                "/functions/0/value/struct/1/0/1/vec/1/num",
                json!("-2"),
                "functions[0].value.struct[1][0][1].vec[1].num",
                "non-negative",
            ),
            (
                "/functions/0/ret",
                json!({"vec": 4}),
                "functions[0].ret.vec",
                "2 or 3 entries, not 4",
            ),
            (
                "/functions/0/args/0/1",
                json!({"tensor": 3}),
                "functions[0].args[0][1]",
                "unknown variant `tensor`",
            ),
            (
                "/functions/0/binds/0/path",
                json!([0, "q"]),
                "functions[0].binds[0].path",
                "starts with an argument name",
            ),
            (
                "/functions/0/binds/0/path/1",
                json!(-1),
                "functions[0].binds[0].path[1]",
                "a path segment: a field name or an index",
            ),
            (
                "/functions/0/implements/0/trait",
                json!("Vehicle"),
                "functions[0].implements[0].trait",
                "unknown variant `Vehicle`",
            ),
            (
                "/functions/0/implements/0/adapter",
                json!("teleport"),
                "functions[0].implements[0].adapter",
                "unknown variant `teleport`",
            ),
            (
                "/functions/0/implements/0/adapter/lookup/ty",
                json!("f32"),
                "functions[0].implements[0].adapter.lookup.ty",
                "unknown variant `f32`",
            ),
            (
                "/functions/0/fallible",
                json!("yes"),
                "functions[0].fallible",
                "expected a boolean",
            ),
            (
                "/params/0/value",
                json!({"var": "x"}),
                "params[0].value",
                "a constant must be",
            ),
            (
                "/structs/0/fields/0/ty",
                json!({"ref": "str"}),
                "structs[0].fields[0].ty.ref",
                "unknown variant `str`",
            ),
            (
                "/inertial/standard/0/kind",
                json!("mz"),
                "inertial.standard[0].kind",
                "unknown variant `mz`",
            ),
            ("/linkage", json!("toy-linkage"), "linkage", "not an identifier"),
        ];
        for (at, bad, path, why) in cases {
            let mut v = minimal();
            *v.pointer_mut(at)
                .unwrap_or_else(|| panic!("{at} is not in the minimal IR")) = bad.clone();
            let e = parse_json(&v).expect_err(at);
            assert!(
                e.contains(&format!("at {path}:")) && e.contains(why),
                "{at} = {bad}: {e}"
            );
        }
    }

    #[test]
    fn missing_and_unknown_fields_are_named() {
        let mut v = minimal();
        v["functions"][0].as_object_mut().unwrap().remove("implements");
        let e = parse_json(&v).unwrap_err();
        assert!(
            e.contains("at functions[0]:") && e.contains("missing field `implements`"),
            "{e}"
        );
        let mut v = minimal();
        v["functions"][0]["inline"] = json!(true);
        let e = parse_json(&v).unwrap_err();
        assert!(
            e.contains("at functions[0]") && e.contains("unknown field `inline`"),
            "{e}"
        );
    }

    #[test]
    fn another_ir_version_is_refused() {
        let mut v = minimal();
        v["ir_version"] = json!(2);
        let e = parse_json(&v).unwrap_err();
        assert!(e.contains(&format!("IR version 2 (this emitter reads {IR_VERSION})")), "{e}");
    }
}
