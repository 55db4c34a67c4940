//! IR to one Rust module per linkage: syn/quote tokens, printed by prettyplease.
//!
//! Owns the generated module's shape: Params with the spec's defaults, the
//! per-linkage structs, straight-line functions with their run-time checks,
//! one submodule per variant, the trait impls that let the runtime iterate
//! over every variant, and the header (generator version, input hash, op counts).

use proc_macro2::{Literal, TokenStream};
use quote::quote;
use serde_json::Value;

use crate::expr::{emit, ident, literal, OpCounts};
use crate::ir::{Function, Ir, Stmt, IR_VERSION};
use crate::EmitError;

/// The emitted module text and its per-function operation counts.
pub struct Emitted {
    pub code: String,
    pub ops: Vec<(String, OpCounts)>,
}

fn ty(v: &Value) -> Result<TokenStream, EmitError> {
    let a = v.as_array().ok_or_else(|| EmitError::Ir(format!("bad type {v}")))?;
    let kind = a.first().and_then(Value::as_str).unwrap_or("");
    let int = |i: usize| a.get(i).and_then(Value::as_u64).map(|n| n as usize);
    Ok(match (kind, int(1), int(2)) {
        ("f64", _, _) => quote!(f64),
        ("vec", Some(2), _) => quote!(Vector2<f64>),
        ("vec", Some(3), _) => quote!(Vector3<f64>),
        ("mat", Some(3), Some(3)) => quote!(Matrix3<f64>),
        ("mat", Some(r), Some(c)) => {
            let (r, c) = (Literal::usize_unsuffixed(r), Literal::usize_unsuffixed(c));
            quote!(SMatrix<f64, #r, #c>)
        }
        ("named", _, _) => {
            let n = ident(a.get(1).and_then(Value::as_str).unwrap_or(""))?;
            quote!(#n)
        }
        ("ref", _, _) => {
            let inner = ty(a.get(1).ok_or_else(|| EmitError::Ir("ref of nothing".into()))?)?;
            quote!(&#inner)
        }
        _ => return Err(EmitError::Ir(format!("unknown type {v}"))),
    })
}

fn value(v: &Value, ops: &mut OpCounts) -> Result<TokenStream, EmitError> {
    let a = v.as_array().ok_or_else(|| EmitError::Ir(format!("bad value {v}")))?;
    let kind = a.first().and_then(Value::as_str).unwrap_or("");
    let list = |i: usize| {
        a.get(i)
            .and_then(Value::as_array)
            .ok_or_else(|| EmitError::Ir(format!("bad value {v}")))
    };
    Ok(match kind {
        "f64" => emit(a.get(1).ok_or_else(|| EmitError::Ir("f64 of nothing".into()))?, ops)?,
        "vec" => {
            let es = list(1)?.iter().map(|e| emit(e, ops)).collect::<Result<Vec<_>, _>>()?;
            match es.len() {
                2 => quote!(Vector2::new(#(#es),*)),
                3 => quote!(Vector3::new(#(#es),*)),
                n => return Err(EmitError::Ir(format!("vector of {n}"))),
            }
        }
        "mat" => {
            let r = a.get(1).and_then(Value::as_u64).unwrap_or(0) as usize;
            let c = a.get(2).and_then(Value::as_u64).unwrap_or(0) as usize;
            let es = list(3)?.iter().map(|e| emit(e, ops)).collect::<Result<Vec<_>, _>>()?;
            if es.len() != r * c {
                return Err(EmitError::Ir(format!("matrix {r}x{c} with {} entries", es.len())));
            }
            if r == 3 && c == 3 {
                quote!(Matrix3::new(#(#es),*))
            } else {
                // Row-major entries; a fixed-size array, so nothing allocates.
                let (r, c) = (Literal::usize_unsuffixed(r), Literal::usize_unsuffixed(c));
                quote!(SMatrix::<f64, #r, #c>::from_row_slice(&[#(#es),*]))
            }
        }
        "struct" => {
            let name = ident(a.get(1).and_then(Value::as_str).unwrap_or(""))?;
            let mut fields = Vec::new();
            for f in list(2)? {
                let fa = f.as_array().ok_or_else(|| EmitError::Ir("bad field".into()))?;
                let fname = ident(fa.first().and_then(Value::as_str).unwrap_or(""))?;
                let fv = value(
                    fa.get(1).ok_or_else(|| EmitError::Ir("field without value".into()))?,
                    ops,
                )?;
                fields.push(quote!(#fname: #fv));
            }
            quote!(#name { #(#fields),* })
        }
        other => return Err(EmitError::Ir(format!("unknown value kind '{other}'"))),
    })
}

fn path(p: &[Value]) -> Result<TokenStream, EmitError> {
    let mut out = TokenStream::new();
    for (i, seg) in p.iter().enumerate() {
        match seg {
            Value::String(s) => {
                let id = ident(s)?;
                out = if i == 0 { quote!(#id) } else { quote!(#out.#id) };
            }
            Value::Number(n) => {
                let k = n.as_u64().ok_or_else(|| EmitError::Ir("bad index".into()))? as usize;
                let k = Literal::usize_unsuffixed(k);
                out = quote!(#out[#k]);
            }
            _ => return Err(EmitError::Ir("bad path".into())),
        }
    }
    Ok(out)
}

/// One generated function.
pub fn function(f: &Function) -> Result<(TokenStream, OpCounts), EmitError> {
    let ctx = |e: EmitError| EmitError::Ir(format!("function {}: {e}", f.name));
    let name = ident(&f.name).map_err(ctx)?;
    let mut ops = OpCounts::default();
    let mut args = Vec::new();
    for (n, t) in &f.args {
        let id = ident(n).map_err(ctx)?;
        let t = ty(t).map_err(ctx)?;
        args.push(quote!(#id: #t));
    }
    let mut stmts = Vec::new();
    for b in &f.binds {
        let id = ident(&b.var).map_err(ctx)?;
        let p = path(&b.path).map_err(ctx)?;
        stmts.push(quote!(let #id = #p;));
        // Measured inputs must be finite (parameters are the caller's own).
        if f.fallible && b.path.first().and_then(Value::as_str) != Some("params") {
            let name = b.var.as_str();
            stmts.push(quote!(if !#id.is_finite() { return Err(EvalError::NonFinite { input: #name }); }));
        }
    }
    for s in &f.body {
        match s {
            Stmt::Let { name, expr } => {
                let id = ident(name).map_err(ctx)?;
                let e = emit(expr, &mut ops).map_err(ctx)?;
                stmts.push(quote!(let #id = #e;));
            }
            Stmt::Check {
                check,
                strict,
                kind,
                label,
            } => {
                let id = ident(check).map_err(ctx)?;
                let err = match kind.as_str() {
                    "triangle" => quote!(EvalError::NoAssembly { triangle: #label }),
                    "singular" => quote!(EvalError::Singular { condition: #label }),
                    k => return Err(ctx(EmitError::Ir(format!("unknown check kind '{k}'")))),
                };
                // Written as !(x > 0) so that a NaN input fails the check too.
                let cond = if *strict {
                    quote!(!(#id > 0.0))
                } else {
                    quote!(!(#id >= 0.0))
                };
                stmts.push(quote!(if #cond { return Err(#err); }));
            }
        }
    }
    let ret = ty(&f.ret).map_err(ctx)?;
    let v = value(&f.value, &mut ops).map_err(ctx)?;
    let doc = format!(" {}", f.doc);
    let counts = format!(
        " Operations: {} add, {} mul, {} div, {} sqrt, {} trig, {} inverse trig.",
        ops.add, ops.mul, ops.div, ops.sqrt, ops.trig, ops.inv_trig
    );
    let (ret, v) = if f.fallible {
        (quote!(Result<#ret, EvalError>), quote!(Ok(#v)))
    } else {
        (ret, v)
    };
    let errors = if f.fallible {
        quote!(
            #[doc = ""]
            #[doc = " # Errors"]
            #[doc = " [`EvalError::NoAssembly`] names the triangle that cannot close; [`EvalError::Singular`] names the condition."]
        )
    } else {
        quote!()
    };
    Ok((
        quote! {
            #[doc = #doc]
            #[doc = ""]
            #[doc = #counts]
            #errors
            #[inline]
            pub fn #name(#(#args),*) -> #ret {
                #(#stmts)*
                #v
            }
        },
        ops,
    ))
}

fn structs(ir: &Ir) -> Result<TokenStream, EmitError> {
    let mut out = TokenStream::new();
    for s in &ir.structs {
        let name = ident(&s.name)?;
        let doc = format!(" {}", s.doc);
        let mut fields = Vec::new();
        let mut arms = Vec::new();
        let mut fty = None;
        for f in &s.fields {
            let id = ident(&f.name)?;
            let t = ty(&f.ty)?;
            let d = format!(" {}", f.doc);
            fields.push(quote!(#[doc = #d] pub #id: #t));
            fty = Some(t);
            arms.push(id);
        }
        out.extend(quote! {
            #[doc = #doc]
            #[derive(Debug, Clone, Copy, PartialEq)]
            pub struct #name { #(#fields),* }
        });
        // By-name access for the runtime, which knows names only from the spec.
        let lookup = ["Points", "Poses", "BodyStates", "PointStates"];
        if lookup.contains(&s.name.as_str()) {
            let t = fty.unwrap_or(quote!(f64));
            let spec_names: Vec<&String> = if s.name == "Points" || s.name == "PointStates" {
                ir.points.iter().collect()
            } else {
                ir.bodies.iter().collect()
            };
            let pairs = spec_names.iter().zip(arms.iter()).map(|(n, id)| {
                let n = n.as_str();
                quote!(#n => Some(self.#id))
            });
            out.extend(quote! {
                impl #name {
                    /// The entry for a spec name (as written in the spec), if there is one.
                    pub fn get(&self, name: &str) -> Option<#t> {
                        match name { #(#pairs,)* _ => None }
                    }
                }
            });
        }
    }
    Ok(out)
}

fn params(ir: &Ir) -> Result<TokenStream, EmitError> {
    let mut fields = Vec::new();
    let mut inits = Vec::new();
    let mut names = Vec::new();
    let mut ids = Vec::new();
    for p in &ir.params {
        let id = ident(&p.name)?;
        let d = format!(" {}", p.doc);
        fields.push(quote!(#[doc = #d] pub #id: f64));
        let v = number_value(&p.value)?;
        inits.push(quote!(#id: #v));
        names.push(p.name.clone());
        ids.push(id);
    }
    let n = Literal::usize_unsuffixed(names.len());
    let idx: Vec<Literal> = (0..names.len()).map(Literal::usize_unsuffixed).collect();
    Ok(quote! {
        /// Mass properties and gravity, from the spec; override them at run time (e.g. after a calibration).
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct Params { #(#fields),* }
        impl Params {
            /// The spec's values.
            pub const DEFAULT: Params = Params { #(#inits),* };
        }
        impl Default for Params {
            fn default() -> Self { Self::DEFAULT }
        }
        impl Params {
            /// The field names, in order (the names a params file uses).
            pub const NAMES: [&'static str; #n] = [#(#names),*];
            /// The values in [`Params::NAMES`] order.
            pub fn values(&self) -> [f64; #n] { [#(self.#ids),*] }
            /// Parameters from values in [`Params::NAMES`] order; None for a wrong count.
            pub fn from_values(v: &[f64]) -> Option<Params> {
                if v.len() != #n { return None; }
                Some(Params { #(#ids: v[#idx]),* })
            }
            /// A field by name, None for an unknown name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name { #(#names => Some(self.#ids),)* _ => None }
            }
        }
    })
}

/// The standard and base inertial parameters: names, the base map, the
/// conversions between [`Params`] and pi, and the header lines recording them.
fn inertial(ir: &Ir) -> Result<(TokenStream, Vec<String>), EmitError> {
    let inr = &ir.inertial;
    let std_names: Vec<&str> = inr.standard.iter().map(|p| p.name.as_str()).collect();
    let p = std_names.len();
    if p != 4 * ir.bodies.len() {
        return Err(EmitError::Ir(format!(
            "{p} standard parameters for {} bodies",
            ir.bodies.len()
        )));
    }
    let mut map = vec![0.0f64; inr.base.len() * p];
    let mut header = vec![format!(
        "// Base parameters of the cylinder forces ({} of {p}; pivoted QR of the regressor over {} seeded samples):",
        inr.base.len(),
        inr.samples
    )];
    for (i, b) in inr.base.iter().enumerate() {
        let mut terms = Vec::new();
        for (name, v) in &b.combination {
            let k = std_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| EmitError::Ir(format!("base parameter {} names unknown {name}", b.name)))?;
            let c = number_f64(v)?;
            map[i * p + k] = c;
            terms.push(if c == 1.0 {
                name.clone()
            } else {
                format!("{c:+} {name}")
            });
        }
        header.push(format!(
            "//   {} = {}",
            b.name,
            terms.join(" ").replace(" +", " + ").replace(" -", " - ")
        ));
    }
    header.push(format!(
        "//   not identifiable from the cylinder forces: {}",
        if inr.unidentifiable.is_empty() {
            "none".to_string()
        } else {
            inr.unidentifiable.join(", ")
        }
    ));
    let r = inr.base.len();
    let base_names: Vec<&str> = inr.base.iter().map(|b| b.name.as_str()).collect();
    let unident: Vec<&str> = inr.unidentifiable.iter().map(String::as_str).collect();
    let (pl, rl, ul) = (
        Literal::usize_unsuffixed(p),
        Literal::usize_unsuffixed(r),
        Literal::usize_unsuffixed(unident.len()),
    );
    let rp = Literal::usize_unsuffixed(r * p);
    let map_lits: Vec<TokenStream> = map
        .iter()
        .map(|v| {
            let l = literal(&format!("{:?}", v.abs()))?;
            Ok(if *v < 0.0 { quote!(-#l) } else { quote!(#l) })
        })
        .collect::<Result<_, EmitError>>()?;
    let mut to_pi = Vec::new();
    let mut from_pi = Vec::new();
    for (bi, body) in ir.bodies.iter().enumerate() {
        let b = body.to_lowercase();
        let m = ident(&format!("m_{b}"))?;
        let cx = ident(&format!("com_{b}_x"))?;
        let cy = ident(&format!("com_{b}_y"))?;
        let izz = ident(&format!("izz_{b}"))?;
        to_pi.push(quote!(params.#m));
        to_pi.push(quote!(params.#m * params.#cx));
        to_pi.push(quote!(params.#m * params.#cy));
        to_pi.push(quote!(params.#izz + params.#m * (params.#cx * params.#cx + params.#cy * params.#cy)));
        let k: Vec<Literal> = (0..4).map(|j| Literal::usize_unsuffixed(4 * bi + j)).collect();
        let (k0, k1, k2, k3) = (&k[0], &k[1], &k[2], &k[3]);
        from_pi.push(quote! {
            p.#m = pi[#k0];
            if pi[#k0] > 0.0 {
                p.#cx = pi[#k1] / pi[#k0];
                p.#cy = pi[#k2] / pi[#k0];
                p.#izz = pi[#k3] - pi[#k0] * (p.#cx * p.#cx + p.#cy * p.#cy);
            }
        });
    }
    let tokens = quote! {
        /// The standard inertial parameters pi, the regressor's columns: per body
        /// (spec order) m, m c_x, m c_y and izz_o, in the body frame, which is the
        /// ground frame O0 at the reference configuration carried by the body;
        /// izz_o is the moment of inertia about that frame's origin (the body
        /// point at O0 at the reference configuration), Izz + m |c|^2.
        pub const STANDARD_NAMES: [&str; #pl] = [#(#std_names),*];
        /// The base parameters of the cylinder forces, each named after the
        /// standard parameter it keeps: pi_b = BASE_MAP pi.
        pub const BASE_NAMES: [&str; #rl] = [#(#base_names),*];
        /// pi_b = BASE_MAP pi, row-major (base parameters x standard parameters).
        pub const BASE_MAP: [f64; #rp] = [#(#map_lits),*];
        /// Standard parameters that no cylinder force depends on.
        pub const UNIDENTIFIABLE: [&str; #ul] = [#(#unident),*];
        /// The standard parameters pi of a parameter set (see [`STANDARD_NAMES`]).
        pub fn standard_parameters(params: &Params) -> SMatrix<f64, #pl, 1> {
            SMatrix::<f64, #pl, 1>::from_column_slice(&[#(#to_pi),*])
        }
        /// The parameter set with the standard parameters pi, other fields from
        /// `base`. A body whose mass is not positive keeps `base`'s centre of
        /// mass and Izz (they are undefined for it).
        pub fn params_from_standard(pi: &SMatrix<f64, #pl, 1>, base: &Params) -> Params {
            let mut p = *base;
            #(#from_pi)*
            p
        }
    };
    Ok((tokens, header))
}

fn number_f64(v: &Value) -> Result<f64, EmitError> {
    let a = v.as_array().ok_or_else(|| EmitError::Ir("bad number".into()))?;
    match a.first().and_then(Value::as_str) {
        Some("num") => a
            .get(1)
            .and_then(Value::as_str)
            .and_then(|t| t.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(|| EmitError::Ir("bad number".into())),
        Some("neg") => Ok(-number_f64(
            a.get(1).ok_or_else(|| EmitError::Ir("bad number".into()))?,
        )?),
        _ => Err(EmitError::Ir("bad number".into())),
    }
}

fn number_value(v: &Value) -> Result<TokenStream, EmitError> {
    let a = v.as_array().ok_or_else(|| EmitError::Ir("bad number".into()))?;
    match a.first().and_then(Value::as_str) {
        Some("num") => {
            let l = literal(a.get(1).and_then(Value::as_str).unwrap_or(""))?;
            Ok(quote!(#l))
        }
        Some("neg") => {
            let inner = number_value(a.get(1).ok_or_else(|| EmitError::Ir("bad number".into()))?)?;
            Ok(quote!(-#inner))
        }
        _ => Err(EmitError::Ir("bad number".into())),
    }
}

fn find<'a>(fs: &'a [Function], name: &str) -> Result<&'a Function, EmitError> {
    fs.iter()
        .find(|f| f.name == name)
        .ok_or_else(|| EmitError::Ir(format!("IR lacks function {name}")))
}

/// Header line prefix of a derivation warning recorded in a generated module.
pub const WARNING_PREFIX: &str = "// warning: ";

/// The whole module text for one linkage; `warnings` are recorded in its header.
pub fn module(
    ir: &Ir,
    spec_rel: &str,
    input_hash: &str,
    spec_hash: &str,
    warnings: &[String],
) -> Result<Emitted, EmitError> {
    if !(spec_hash.len() == 64 && spec_hash.chars().all(|c| c.is_ascii_hexdigit())) {
        return Err(EmitError::Ir(format!("bad spec hash '{spec_hash}'")));
    }
    if ir.ir_version != IR_VERSION {
        return Err(EmitError::Ir(format!(
            "IR version {} (this emitter reads {IR_VERSION})",
            ir.ir_version
        )));
    }
    for name in [
        "phi_k2",
        "tip",
        "drive_from_joint",
        "points",
        "poses",
        "joint_kinematics",
        "phi_k2_bodies",
        "regressor",
        "regressor_joint",
        "base_regressor",
    ] {
        find(&ir.functions, name)?;
    }
    let mut all_ops = Vec::new();
    let mut fns = TokenStream::new();
    for f in &ir.functions {
        let (t, o) = function(f)?;
        fns.extend(t);
        all_ops.push((f.name.clone(), o));
    }
    let nb = Literal::usize_unsuffixed(ir.bodies.len());
    let np = Literal::usize_unsuffixed(ir.points.len());
    let bodies = &ir.bodies;
    let points = &ir.points;
    let linkage = &ir.linkage;
    let mut variant_mods = TokenStream::new();
    let mut statics = Vec::new();
    for v in &ir.variants {
        for name in [
            "d_matrices",
            "phi_d1",
            "phi_d1_joint",
            "phi_d2",
            "phi_d2_jacobian",
            "energy",
        ] {
            find(&v.functions, name)?;
        }
        let m = ident(&v.name)?;
        let mut vf = TokenStream::new();
        for f in &v.functions {
            let (t, o) = function(f)?;
            vf.extend(t);
            all_ops.push((format!("{}::{}", v.name, f.name), o));
        }
        let vname = &v.name;
        // Titles are spec free text: they stay in the spec, not in generated code.
        let doc = format!(" Variant `{}` of the spec.", v.name);
        variant_mods.extend(quote! {
            #[doc = #doc]
            pub mod #m {
                use super::*;
                #vf
                /// This variant with a set of parameters; implements [`Variant`].
                #[derive(Debug, Clone, Copy, PartialEq)]
                pub struct Model { pub params: Params }
                /// This variant with the spec's parameters.
                pub static MODEL: Model = Model { params: Params::DEFAULT };
                impl Variant for Model {
                    fn linkage(&self) -> &'static str { LINKAGE }
                    fn name(&self) -> &'static str { #vname }
                    fn phi_d1(&self, m: &DriveMotion, phi0: f64) -> Result<Vector3<f64>, EvalError> { phi_d1(&self.params, m, phi0) }
                    fn phi_d1_joint(&self, j: &JointMotion, phi0: f64) -> Result<Vector3<f64>, EvalError> { phi_d1_joint(&self.params, j, phi0) }
                    fn phi_d2(&self, m: &DriveMotion, f: &Vector2<f64>, phi_r: f64, phi0: f64) -> Result<Estimate, EvalError> { phi_d2(&self.params, m, f, phi_r, phi0) }
                    fn phi_d2_jacobian(&self, m: &DriveMotion, f: &Vector2<f64>, phi_r: f64, phi0: f64) -> Result<EstimateJacobian, EvalError> { phi_d2_jacobian(&self.params, m, f, phi_r, phi0) }
                    fn energy(&self, j: &JointMotion, phi0: f64) -> Result<Energy, EvalError> { energy(&self.params, j, phi0) }
                    fn d1(&self, q: &Vector3<f64>, phi0: f64) -> Result<Matrix3<f64>, EvalError> { d_matrices(&self.params, q, phi0).map(|d| d.d1) }
                }
            }
        });
        statics.push(quote!(&#m::MODEL));
    }
    let nv = Literal::usize_unsuffixed(statics.len());
    let mut with_params = Vec::new();
    for v in &ir.variants {
        let (m, vname) = (ident(&v.name)?, &v.name);
        with_params.push(quote!(#vname => Some(Box::new(#m::Model { params }))));
    }
    let tokens = quote! {
        use crate::runtime::{BodyState, DriveMotion, Energy, Estimate, EstimateJacobian, EvalError, JointMotion, Linkage, PointState, Pose, TipState, Variant};
        use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

        /// The linkage's name in its spec.
        pub const LINKAGE: &str = #linkage;
        /// The input hash this module was generated from (spec and generator).
        pub const INPUT_HASH: &str = #input_hash;
        /// The hash of the spec file alone (`linkgen_spec::spec_hash`).
        pub const SPEC_HASH: &str = #spec_hash;
        /// Body names, in spec order (the columns of 4D).
        pub const BODY_NAMES: [&str; #nb] = [#(#bodies),*];
        /// Point names, in spec order.
        pub const POINT_NAMES: [&str; #np] = [#(#points),*];
        /// 1D, 2D, 3D and 4D of Eq. 28 for this linkage's body count.
        pub type DMatrices = crate::runtime::DMatrices<#nb>;
    };
    let p = params(ir)?;
    let s = structs(ir)?;
    let (inr, inertial_header) = inertial(ir)?;
    let tokens = quote! {
        #tokens
        #p
        #inr
        #s
        #fns
        #variant_mods
        /// Every variant of this linkage, in spec order.
        pub static VARIANTS: [&dyn Variant; #nv] = [#(#statics),*];
        /// This linkage's shared kinematics; implements [`Linkage`].
        pub struct Kinematic;
        /// The linkage, for iteration by the runtime.
        pub static LINKAGE_IMPL: Kinematic = Kinematic;
        impl Linkage for Kinematic {
            fn name(&self) -> &'static str { LINKAGE }
            fn input_hash(&self) -> &'static str { INPUT_HASH }
            fn spec_hash(&self) -> &'static str { SPEC_HASH }
            fn body_names(&self) -> &'static [&'static str] { &BODY_NAMES }
            fn point_names(&self) -> &'static [&'static str] { &POINT_NAMES }
            fn variants(&self) -> &'static [&'static dyn Variant] { &VARIANTS }
            fn phi_k2(&self, m: &DriveMotion) -> Result<JointMotion, EvalError> { phi_k2(m) }
            fn tip(&self, j: &JointMotion) -> Result<TipState, EvalError> { tip(j) }
            fn drive_from_joint(&self, j: &JointMotion) -> Result<DriveMotion, EvalError> { drive_from_joint(j) }
            fn point(&self, drive: &Vector3<f64>, name: &str) -> Result<Option<Vector2<f64>>, EvalError> { points(drive).map(|p| p.get(name)) }
            fn pose(&self, drive: &Vector3<f64>, body: &str) -> Result<Option<Pose>, EvalError> { poses(drive).map(|p| p.get(body)) }
            fn body_state(&self, m: &DriveMotion, body: &str) -> Result<Option<BodyState>, EvalError> { phi_k2_bodies(m).map(|b| b.get(body)) }
            fn point_state(&self, j: &JointMotion, name: &str) -> Result<Option<PointState>, EvalError> { joint_kinematics(j).map(|k| k.points.get(name)) }
            fn param_names(&self) -> &'static [&'static str] { &Params::NAMES }
            fn default_param_values(&self) -> Vec<f64> { Params::DEFAULT.values().to_vec() }
            fn variant_with_params(&self, variant: &str, values: &[f64]) -> Option<Box<dyn Variant>> {
                let params = Params::from_values(values)?;
                match variant { #(#with_params,)* _ => None }
            }
            fn standard_names(&self) -> &'static [&'static str] { &STANDARD_NAMES }
            fn base_names(&self) -> &'static [&'static str] { &BASE_NAMES }
            fn base_map(&self) -> &'static [f64] { &BASE_MAP }
            fn unidentifiable(&self) -> &'static [&'static str] { &UNIDENTIFIABLE }
            fn regressor_into(&self, m: &DriveMotion, phi0: f64, out: &mut [f64]) -> Result<(), EvalError> {
                let y = regressor(m, phi0)?.transpose();
                out.iter_mut().zip(y.iter()).for_each(|(o, v)| *o = *v);
                Ok(())
            }
            fn base_regressor_into(&self, m: &DriveMotion, phi0: f64, out: &mut [f64]) -> Result<(), EvalError> {
                let y = base_regressor(m, phi0)?.transpose();
                out.iter_mut().zip(y.iter()).for_each(|(o, v)| *o = *v);
                Ok(())
            }
        }
    };
    let file: syn::File =
        syn::parse2(tokens).map_err(|e| EmitError::Ir(format!("emitted tokens do not parse: {e}")))?;
    let body = prettyplease::unparse(&file);
    let mut header = String::new();
    header.push_str(&format!(
        "// @generated by linkgen-codegen {} from {spec_rel}. Do not edit by hand.\n",
        ir.generator_version
    ));
    header.push_str(
        "// Regenerate with `cargo build`; accept into generated/ with `cargo insta test --accept` (README).\n",
    );
    header.push_str(&format!("// linkgen-input-hash: {input_hash}\n"));
    header.push_str(&format!("// ir-version: {}\n", ir.ir_version));
    // The derivation's warnings stay visible in review and on every build that
    // reuses this file (build.rs prints them as cargo warnings).
    for w in warnings {
        header.push_str(&format!("{WARNING_PREFIX}{}\n", w.replace('\n', " ")));
    }
    for line in &inertial_header {
        header.push_str(line);
        header.push('\n');
    }
    header.push_str("// Operation counts per function: add mul div sqrt trig inverse-trig (total)\n");
    for (n, o) in &all_ops {
        header.push_str(&format!(
            "//   {n:<28} {:>5} {:>5} {:>4} {:>3} {:>3} {:>3} ({})\n",
            o.add,
            o.mul,
            o.div,
            o.sqrt,
            o.trig,
            o.inv_trig,
            o.total()
        ));
    }
    Ok(Emitted {
        code: format!("{header}\n{body}"),
        ops: all_ops,
    })
}
