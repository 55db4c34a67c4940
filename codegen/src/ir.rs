//! The IR that `derive.py` writes, as serde types (IR version 2, docs/ir.md).
//!
//! Expression trees stay `serde_json::Value` here and are checked while the
//! emitter walks them, so a malformed IR fails with the function it was in.

use serde::Deserialize;
use serde_json::Value;

/// The IR version this emitter reads.
pub const IR_VERSION: u32 = 2;

#[derive(Debug, Deserialize)]
pub struct Ir {
    pub ir_version: u32,
    pub generator_version: String,
    pub spec_hash: String,
    pub linkage: String,
    pub title: String,
    pub bodies: Vec<String>,
    pub points: Vec<String>,
    pub joint_coordinates: Vec<String>,
    pub drive_coordinates: Vec<String>,
    pub params: Vec<Param>,
    pub structs: Vec<StructDef>,
    pub inertial: Inertial,
    pub functions: Vec<Function>,
    pub variants: Vec<VariantIr>,
}

#[derive(Debug, Deserialize)]
pub struct Param {
    pub name: String,
    pub value: Value,
    pub doc: String,
}

#[derive(Debug, Deserialize)]
pub struct StructDef {
    pub name: String,
    pub doc: String,
    pub fields: Vec<Field>,
}

#[derive(Debug, Deserialize)]
pub struct Field {
    pub name: String,
    pub ty: Value,
    pub doc: String,
}

#[derive(Debug, Deserialize)]
pub struct VariantIr {
    pub name: String,
    pub title: String,
    pub functions: Vec<Function>,
}

#[derive(Debug, Deserialize)]
pub struct Function {
    pub name: String,
    pub doc: String,
    /// `[name, type]` pairs.
    pub args: Vec<(String, Value)>,
    pub ret: Value,
    pub fallible: bool,
    pub binds: Vec<Bind>,
    pub body: Vec<Stmt>,
    pub value: Value,
}

#[derive(Debug, Deserialize)]
pub struct Bind {
    pub var: String,
    pub path: Vec<Value>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum Stmt {
    Let {
        #[serde(rename = "let")]
        name: String,
        expr: Value,
    },
    Check {
        check: String,
        strict: bool,
        kind: String,
        label: String,
    },
}

/// The regressor's parameters: the standard inertial parameters and the base
/// parameters found at build time.
#[derive(Debug, Deserialize)]
pub struct Inertial {
    pub standard: Vec<StandardParam>,
    /// How many random samples of the stroke box were stacked.
    pub samples: u32,
    pub base: Vec<BaseParam>,
    /// Standard parameters that no cylinder force depends on.
    pub unidentifiable: Vec<String>,
}

#[derive(Debug, Deserialize)]
pub struct StandardParam {
    pub name: String,
    pub body: String,
    /// `m`, `mx`, `my` or `izz_o`.
    pub kind: String,
}

#[derive(Debug, Deserialize)]
pub struct BaseParam {
    /// Named after its kept standard parameter.
    pub name: String,
    /// `[standard name, coefficient]`: pi_b = sum coefficient * pi_standard.
    pub combination: Vec<(String, Value)>,
}
