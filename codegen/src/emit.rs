//! IR to one Rust module per linkage: syn/quote tokens, printed by prettyplease.
//!
//! Owns the generated module's shape: Params with the spec's defaults, the
//! per-linkage structs, straight-line functions with their run-time checks,
//! one submodule per variant, the trait impls that let the runtime iterate
//! over every variant, and the header (generator version, input hash, op counts);
//! and the registry of a spec folder's modules ([`registry`]). The trait methods
//! that generated functions implement come from the IR's catalogue (each
//! function's `implements`), so no generated function is named here.

use std::collections::BTreeSet;

use proc_macro2::{Literal, TokenStream};
use quote::quote;

use crate::expr::{constant, emit, ident, sin_cos, OpCounts};
use crate::ir::{Adapter, CheckKind, Function, Implements, Ir, Path, Seg, Stmt, Trait, Ty, Value, IR_VERSION};
use crate::EmitError;

/// The emitted module text and its per-function operation counts.
pub struct Emitted {
    pub code: String,
    pub ops: Vec<(String, OpCounts)>,
}

/// A type's tokens: nalgebra's fixed-size vectors and matrices, runtime and generated structs.
pub fn ty(t: &Ty) -> TokenStream {
    match t {
        Ty::F64 => quote!(f64),
        Ty::Vec(d) if d.0 == 2 => quote!(Vector2<f64>),
        Ty::Vec(_) => quote!(Vector3<f64>),
        Ty::Mat(3, 3) => quote!(Matrix3<f64>),
        Ty::Mat(r, c) => {
            let (r, c) = (Literal::usize_unsuffixed(*r), Literal::usize_unsuffixed(*c));
            quote!(SMatrix<f64, #r, #c>)
        }
        Ty::Named(n) => {
            let n = n.ident();
            quote!(#n)
        }
        Ty::Ref(inner) => {
            let inner = ty(inner);
            quote!(&#inner)
        }
    }
}

fn exprs<'a>(
    es: impl IntoIterator<Item = &'a crate::ir::Expr>,
    ops: &mut OpCounts,
) -> Result<Vec<TokenStream>, EmitError> {
    es.into_iter().map(|e| emit(e, ops)).collect()
}

fn value(v: &Value, ops: &mut OpCounts) -> Result<TokenStream, EmitError> {
    Ok(match v {
        Value::F64(e) => emit(e, ops)?,
        Value::Vec(es) => {
            let es = exprs(&es.0, ops)?;
            if es.len() == 2 {
                quote!(Vector2::new(#(#es),*))
            } else {
                quote!(Vector3::new(#(#es),*))
            }
        }
        Value::Mat(m) => {
            let es = exprs(&m.entries, ops)?;
            if (m.rows, m.cols) == (3, 3) {
                quote!(Matrix3::new(#(#es),*))
            } else {
                // Row-major entries; a fixed-size array, so nothing allocates.
                let (r, c) = (Literal::usize_unsuffixed(m.rows), Literal::usize_unsuffixed(m.cols));
                quote!(SMatrix::<f64, #r, #c>::from_row_slice(&[#(#es),*]))
            }
        }
        Value::Struct(name, fields) => {
            let name = name.ident();
            let mut out = Vec::new();
            for (f, fv) in fields {
                let f = f.ident();
                let fv = value(fv, ops)?;
                out.push(quote!(#f: #fv));
            }
            quote!(#name { #(#out),* })
        }
    })
}

/// A bind path as an access expression (`motion.q[1]`, `params.m_boom`).
pub(crate) fn path(p: &Path) -> TokenStream {
    let mut out = TokenStream::new();
    for (i, seg) in p.0.iter().enumerate() {
        match seg {
            Seg::Field(n) => {
                let id = n.ident();
                out = if i == 0 { quote!(#id) } else { quote!(#out.#id) };
            }
            Seg::Index(k) => {
                let k = Literal::usize_unsuffixed(*k);
                out = quote!(#out[#k]);
            }
        }
    }
    out
}

/// The error a failing check returns: the triangle or the condition it names.
pub(crate) fn check_error(c: &crate::ir::Check) -> TokenStream {
    let label = &c.label;
    match c.kind {
        CheckKind::Triangle => quote!(EvalError::NoAssembly { triangle: #label }),
        CheckKind::Singular => quote!(EvalError::Singular { condition: #label }),
    }
}

/// The binds (each measured input checked finite) and the body's statements,
/// each check an early return of its error.
fn statements(f: &Function, ops: &mut OpCounts) -> Result<Vec<TokenStream>, EmitError> {
    let mut stmts = Vec::new();
    for b in &f.binds {
        let id = b.var.ident();
        // An input bound to a whole argument of its own name needs no copy.
        if !(b.path.0.len() == 1 && b.path.root() == b.var.as_str()) {
            let p = path(&b.path);
            stmts.push(quote!(let #id = #p;));
        }
        // Measured inputs must be finite (parameters are the caller's own, and
        // the shared pass's fields come from inputs `drive_kinematics` checked).
        if f.fallible && b.path.root() != "params" && b.path.root() != "kin" {
            let name = b.var.as_str();
            stmts.push(quote!(if !#id.is_finite() { return Err(EvalError::NonFinite { input: #name }); }));
        }
    }
    for s in &f.body {
        match s {
            Stmt::Let(name, e) => {
                let id = name.ident();
                let e = emit(e, ops)?;
                stmts.push(quote!(let #id = #e;));
            }
            Stmt::SinCos(s, c, e) => {
                let (s, c) = (s.ident(), c.ident());
                let e = sin_cos(e, ops)?;
                stmts.push(quote!(let (#s, #c) = #e;));
            }
            Stmt::Check(c) => {
                let id = c.var.ident();
                let err = check_error(c);
                // Written as !(x > 0) so that a NaN input fails the check too.
                let cond = if c.strict {
                    quote!(!(#id > 0.0))
                } else {
                    quote!(!(#id >= 0.0))
                };
                stmts.push(quote!(if #cond { return Err(#err); }));
            }
        }
    }
    Ok(stmts)
}

/// One generated function.
pub fn function(f: &Function) -> Result<(TokenStream, OpCounts), EmitError> {
    let ctx = |e: EmitError| EmitError::Ir(format!("function {}: {e}", f.name.as_str()));
    let name = f.name.ident();
    let mut ops = OpCounts::default();
    let args = f.args.iter().map(|(n, t)| {
        let (id, t) = (n.ident(), ty(t));
        quote!(#id: #t)
    });
    let stmts = statements(f, &mut ops).map_err(ctx)?;
    let ret = ty(&f.ret);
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

/// The trait methods that `functions` implement, from their catalogue entries
/// (`implements`): each method calls its generated function, an argument named
/// `params` taking the model's own `self.params`. `owner` is the trait these
/// functions may implement (the linkage's or a variant's); a method named twice
/// is an error, so is a method of the other trait.
pub fn trait_methods(functions: &[Function], owner: Trait) -> Result<Vec<TokenStream>, EmitError> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for f in functions {
        for imp in &f.implements {
            let err = |why: String| {
                EmitError::Ir(format!(
                    "function {} implements {:?}::{}: {why}",
                    f.name.as_str(),
                    imp.trait_,
                    imp.method.as_str()
                ))
            };
            if imp.trait_ != owner {
                return Err(err(format!("it is a {owner:?} function")));
            }
            if !seen.insert(imp.method.as_str().to_string()) {
                return Err(err("another function implements it too".into()));
            }
            out.push(trait_method(f, imp, owner).map_err(err)?);
        }
    }
    Ok(out)
}

/// One trait method, or why its catalogue entry cannot make one.
fn trait_method(f: &Function, imp: &Implements, owner: Trait) -> Result<TokenStream, String> {
    let (fname, method) = (f.name.ident(), imp.method.ident());
    let mut params = Vec::new();
    let mut call = Vec::new();
    for (n, t) in &f.args {
        if n.as_str() == "params" {
            if owner != Trait::Variant {
                return Err("only a variant's model has parameters".into());
            }
            call.push(quote!(&self.params));
        } else {
            let (id, t) = (n.ident(), ty(t));
            params.push(quote!(#id: #t));
            call.push(quote!(#id));
        }
    }
    // Every trait method is fallible; an infallible function's value is wrapped.
    let result = if f.fallible {
        quote!(#fname(#(#call),*))
    } else {
        quote!(Ok::<_, EvalError>(#fname(#(#call),*)))
    };
    let (ret, body) = match &imp.adapter {
        Adapter::Call => (ty(&f.ret), result),
        Adapter::Field(field, t) => {
            let field = field.ident();
            (ty(t), quote!(#result.map(|v| v.#field)))
        }
        Adapter::Lookup { key, path, ty: t } => {
            let key = key.ident();
            params.push(quote!(#key: &str));
            let path = path.iter().map(|p| p.ident());
            let t = ty(t);
            (quote!(Option<#t>), quote!(#result.map(|v| v #(.#path)* .get(#key))))
        }
        Adapter::RowMajorInto(out) => {
            if !matches!(f.ret, Ty::Mat(..)) {
                return Err("row_major_into needs a function that returns a matrix".into());
            }
            let out = out.ident();
            params.push(quote!(#out: &mut [f64]));
            // nalgebra stores column-major: the transpose's storage is row-major.
            let body = quote! {
                let y = #result?.transpose();
                #out.iter_mut().zip(y.iter()).for_each(|(o, v)| *o = *v);
                Ok(())
            };
            (quote!(()), body)
        }
    };
    Ok(quote! {
        fn #method(&self, #(#params),*) -> Result<#ret, EvalError> { #body }
    })
}

fn structs(ir: &Ir) -> Result<TokenStream, EmitError> {
    let mut out = TokenStream::new();
    for s in &ir.structs {
        let name = s.name.ident();
        let doc = format!(" {}", s.doc);
        let fields = s.fields.iter().map(|f| {
            let (id, t, d) = (f.name.ident(), ty(&f.ty), format!(" {}", f.doc));
            quote!(#[doc = #d] pub #id: #t)
        });
        out.extend(quote! {
            #[doc = #doc]
            #[derive(Debug, Clone, Copy, PartialEq)]
            pub struct #name { #(#fields),* }
        });
        // By-name access for the runtime, which knows names only from the spec:
        // for a struct whose fields hold spec names (`key`), all of one type.
        let keys: Vec<&str> = s.fields.iter().filter_map(|f| f.key.as_deref()).collect();
        if keys.is_empty() {
            continue;
        }
        let first = &s.fields[0].ty;
        if keys.len() != s.fields.len() || s.fields.iter().any(|f| &f.ty != first) {
            return Err(EmitError::Ir(format!(
                "struct {}: a keyed struct needs a key on every field and one field type",
                s.name.as_str()
            )));
        }
        let t = ty(first);
        let pairs = s.fields.iter().zip(&keys).map(|(f, k)| {
            let id = f.name.ident();
            quote!(#k => Some(self.#id))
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
    Ok(out)
}

fn params(ir: &Ir) -> Result<TokenStream, EmitError> {
    let mut fields = Vec::new();
    let mut inits = Vec::new();
    let mut names = Vec::new();
    let mut ids = Vec::new();
    for p in &ir.params {
        let id = p.name.ident();
        let d = format!(" {}", p.doc);
        fields.push(quote!(#[doc = #d] pub #id: f64));
        let v = constant(p.value.0)?;
        inits.push(quote!(#id: #v));
        names.push(p.name.as_str());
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
    let (map, header) = base_map(ir, &std_names)?;
    let r = inr.base.len();
    let base_names: Vec<&str> = inr.base.iter().map(|b| b.name.as_str()).collect();
    let unident: Vec<&str> = inr.unidentifiable.iter().map(String::as_str).collect();
    let (pl, rl, ul) = (
        Literal::usize_unsuffixed(p),
        Literal::usize_unsuffixed(r),
        Literal::usize_unsuffixed(unident.len()),
    );
    let rp = Literal::usize_unsuffixed(r * p);
    let map_lits: Vec<TokenStream> = map.iter().map(|v| constant(*v)).collect::<Result<_, EmitError>>()?;
    let (to_pi, from_pi) = pi_conversions(ir)?;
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

/// The base map pi_b = BASE_MAP pi (row-major, base x standard) and the header
/// lines that write each base parameter as its combination.
fn base_map(ir: &Ir, std_names: &[&str]) -> Result<(Vec<f64>, Vec<String>), EmitError> {
    let inr = &ir.inertial;
    let p = std_names.len();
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
            let c = v.0;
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
    Ok((map, header))
}

/// Per body, the standard parameters (m, m c, izz_o) from the mass
/// properties, and back (the parallel-axis theorem), as tokens.
fn pi_conversions(ir: &Ir) -> Result<(Vec<TokenStream>, Vec<TokenStream>), EmitError> {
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
    Ok((to_pi, from_pi))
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
    check_versions(ir, spec_hash)?;
    let mut all_ops = Vec::new();
    let mut fns = TokenStream::new();
    for f in &ir.functions {
        let (t, o) = function(f)?;
        fns.extend(t);
        all_ops.push((f.name.as_str().to_string(), o));
    }
    let variant_mods = variant_modules(ir, &mut all_ops)?;
    let prelude = prelude(ir, input_hash, spec_hash);
    let p = params(ir)?;
    let s = structs(ir)?;
    let (inr, inertial_header) = inertial(ir)?;
    let registry = linkage_impl(ir)?;
    let tokens = quote! {
        #prelude
        #p
        #inr
        #s
        #fns
        #variant_mods
        #registry
    };
    let file: syn::File =
        syn::parse2(tokens).map_err(|e| EmitError::Ir(format!("emitted tokens do not parse: {e}")))?;
    let body = prettyplease::unparse(&file);
    let header = header(ir, spec_rel, input_hash, warnings, &inertial_header, &all_ops);
    Ok(Emitted {
        code: format!("{header}\n{body}"),
        ops: all_ops,
    })
}

/// The spec hash's form and the IR version this emitter reads.
fn check_versions(ir: &Ir, spec_hash: &str) -> Result<(), EmitError> {
    if !(spec_hash.len() == 64 && spec_hash.chars().all(|c| c.is_ascii_hexdigit())) {
        return Err(EmitError::Ir(format!("bad spec hash '{spec_hash}'")));
    }
    if ir.ir_version != IR_VERSION {
        return Err(EmitError::Ir(format!(
            "IR version {} (this emitter reads {IR_VERSION})",
            ir.ir_version
        )));
    }
    Ok(())
}

/// Every triangle a `NoAssembly` error of this module can name, in order of
/// first appearance: a stable index for callers that carry a code, not a string
/// (the C interface).
fn triangles(ir: &Ir) -> Vec<&str> {
    let all = ir.functions.iter().chain(ir.variants.iter().flat_map(|v| &v.functions));
    let mut out: Vec<&str> = Vec::new();
    for f in all {
        for s in &f.body {
            if let Stmt::Check(c) = s {
                if c.kind == CheckKind::Triangle && !out.contains(&c.label.as_str()) {
                    out.push(&c.label);
                }
            }
        }
    }
    out
}

/// The module's imports and identity: names, hashes, body and point lists.
fn prelude(ir: &Ir, input_hash: &str, spec_hash: &str) -> TokenStream {
    let nb = Literal::usize_unsuffixed(ir.bodies.len());
    let np = Literal::usize_unsuffixed(ir.points.len());
    let (bodies, points, linkage) = (&ir.bodies, &ir.points, ir.linkage.as_str());
    let tri = triangles(ir);
    let nt = Literal::usize_unsuffixed(tri.len());
    quote! {
        use crate::runtime::{BodyState, DriveMotion, Energy, Estimate, EstimateJacobian, EvalError, JointMotion, Linkage, PointState, Pose, TipState, Variant};
        // Without std, f64 has no sqrt/trig methods: this trait supplies them (libm).
        use crate::math::Real;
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
        /// Every triangle an [`EvalError::NoAssembly`] of this module names (P-J-K).
        pub const TRIANGLES: [&str; #nt] = [#(#tri),*];
        /// 1D, 2D, 3D and 4D of Eq. 28 for this linkage's body count.
        pub type DMatrices = crate::runtime::DMatrices<#nb>;
    }
}

/// One submodule per variant: its functions, its `Model` and the `Variant` impl.
fn variant_modules(ir: &Ir, all_ops: &mut Vec<(String, OpCounts)>) -> Result<TokenStream, EmitError> {
    let mut variant_mods = TokenStream::new();
    for v in &ir.variants {
        let m = v.name.ident();
        let mut vf = TokenStream::new();
        for f in &v.functions {
            let (t, o) = function(f)?;
            vf.extend(t);
            all_ops.push((format!("{}::{}", v.name.as_str(), f.name.as_str()), o));
        }
        let mut methods = trait_methods(&v.functions, Trait::Variant)
            .map_err(|e| EmitError::Ir(format!("variant {}: {e}", v.name.as_str())))?;
        let batch = crate::emit_batch::variant_batch(&v.functions)
            .map_err(|e| EmitError::Ir(format!("variant {}: {e}", v.name.as_str())))?;
        vf.extend(batch.items);
        all_ops.push((format!("{}::{}", v.name.as_str(), batch.ops.0), batch.ops.1));
        methods.extend(batch.methods);
        methods.extend(shared_pass_methods(&v.functions));
        let vname = v.name.as_str();
        // Titles are spec free text: they stay in the spec, not in generated code.
        let doc = format!(" Variant `{vname}` of the spec.");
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
                    #(#methods)*
                }
            }
        });
    }
    Ok(variant_mods)
}

/// The `Variant` methods on the shared kinematics pass (`phi_d1_shared`,
/// `phi_d2_shared`, `phi_d2_jacobian_shared`) for a variant whose catalogue has the `_kin` functions:
/// `kin` is the linkage's `DriveKinematics` for the same motion, or the
/// single-call function runs on the motion (a `kin` of another linkage).
fn shared_pass_methods(functions: &[Function]) -> Vec<TokenStream> {
    let has = |n: &str| functions.iter().any(|f| f.name.as_str() == n);
    let mut out = Vec::new();
    if has("phi_d1_kin") && has("phi_d1") {
        out.push(quote! {
            fn phi_d1_shared(&self, kin: &dyn core::any::Any, m: &DriveMotion, phi0: f64) -> Result<Vector3<f64>, EvalError> {
                match kin.downcast_ref::<DriveKinematics>() {
                    Some(k) => phi_d1_kin(&self.params, k, phi0),
                    None => phi_d1(&self.params, m, phi0),
                }
            }
        });
    }
    if has("phi_d2_jacobian_kin") && has("phi_d2_jacobian") {
        out.push(quote! {
            fn phi_d2_jacobian_shared(&self, kin: &dyn core::any::Any, m: &DriveMotion, f: &Vector2<f64>, phi_r: f64, phi0: f64) -> Result<EstimateJacobian, EvalError> {
                match kin.downcast_ref::<DriveKinematics>() {
                    Some(k) => phi_d2_jacobian_kin(&self.params, k, m, f, phi_r, phi0),
                    None => phi_d2_jacobian(&self.params, m, f, phi_r, phi0),
                }
            }
        });
    }
    if has("phi_d2_kin") && has("phi_d2") {
        out.push(quote! {
            fn phi_d2_shared(&self, kin: &dyn core::any::Any, m: &DriveMotion, f: &Vector2<f64>, phi_r: f64, phi0: f64) -> Result<Estimate, EvalError> {
                match kin.downcast_ref::<DriveKinematics>() {
                    Some(k) => phi_d2_kin(&self.params, k, f, phi_r, phi0),
                    None => phi_d2(&self.params, m, f, phi_r, phi0),
                }
            }
        });
    }
    out
}

/// `VARIANTS`, the `Kinematic` linkage and its `Linkage` impl. The two methods
/// that return owned values (a `Vec`, a `Box`) exist only with the including
/// crate's `std` feature, so the module also compiles without an allocator.
fn linkage_impl(ir: &Ir) -> Result<TokenStream, EmitError> {
    let linkage_methods = trait_methods(&ir.functions, Trait::Linkage)?;
    let statics: Vec<TokenStream> = ir
        .variants
        .iter()
        .map(|v| {
            let m = v.name.ident();
            quote!(&#m::MODEL)
        })
        .collect();
    let nv = Literal::usize_unsuffixed(statics.len());
    // The shared kinematics pass, handed to the caller's visitor by reference
    // (no allocation; the variants' `*_shared` methods downcast it).
    let shared = if ir.functions.iter().any(|f| f.name.as_str() == "drive_kinematics") {
        quote! {
            fn with_drive_kinematics(&self, m: &DriveMotion, visit: &mut dyn FnMut(Result<&dyn core::any::Any, EvalError>)) {
                match drive_kinematics(m) {
                    Ok(k) => visit(Ok(&k)),
                    Err(e) => visit(Err(e)),
                }
            }
        }
    } else {
        quote!()
    };
    let with_params = ir.variants.iter().map(|v| {
        let (m, vname) = (v.name.ident(), v.name.as_str());
        quote!(#vname => Some(std::boxed::Box::new(#m::Model { params })))
    });
    Ok(quote! {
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
            fn triangles(&self) -> &'static [&'static str] { &TRIANGLES }
            fn variants(&self) -> &'static [&'static dyn Variant] { &VARIANTS }
            #(#linkage_methods)*
            #shared
            fn param_names(&self) -> &'static [&'static str] { &Params::NAMES }
            #[cfg(feature = "std")]
            fn default_param_values(&self) -> std::vec::Vec<f64> { Params::DEFAULT.values().to_vec() }
            #[cfg(feature = "std")]
            fn variant_with_params(&self, variant: &str, values: &[f64]) -> Option<std::boxed::Box<dyn Variant>> {
                let params = Params::from_values(values)?;
                match variant { #(#with_params,)* _ => None }
            }
            fn standard_names(&self) -> &'static [&'static str] { &STANDARD_NAMES }
            fn base_names(&self) -> &'static [&'static str] { &BASE_NAMES }
            fn base_map(&self) -> &'static [f64] { &BASE_MAP }
            fn unidentifiable(&self) -> &'static [&'static str] { &UNIDENTIFIABLE }
        }
    })
}

/// The header: generator version, input hash, IR version, the derivation's
/// warnings, the base parameters and every function's operation counts.
fn header(
    ir: &Ir,
    spec_rel: &str,
    input_hash: &str,
    warnings: &[String],
    inertial_header: &[String],
    all_ops: &[(String, OpCounts)],
) -> String {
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
    for line in inertial_header {
        header.push_str(line);
        header.push('\n');
    }
    header.push_str("// Operation counts per function: add mul div sqrt trig inverse-trig (total)\n");
    for (n, o) in all_ops {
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
    header
}

/// The registry of a spec folder's linkages (`OUT_DIR/linkages.rs`): one module
/// per linkage, including its generated file from OUT_DIR, and `LINKAGES`, in
/// the order given (file-name order).
pub fn registry(names: &[String]) -> Result<String, EmitError> {
    let mut mods = Vec::new();
    let mut impls = Vec::new();
    for n in names {
        let m = ident(n)?;
        let doc = format!("The linkage generated from `{n}.toml`.");
        let file = format!("/{n}.rs");
        mods.push(quote! {
            #[doc = #doc]
            #[allow(clippy::all, clippy::pedantic, unused_variables, unused_imports, non_snake_case)]
            pub mod #m { include!(concat!(env!("OUT_DIR"), #file)); }
        });
        impls.push(quote!(&#m::LINKAGE_IMPL));
    }
    let n = Literal::usize_unsuffixed(names.len());
    let tokens = quote! {
        #(#mods)*
        /// Every generated linkage, in file-name order.
        pub static LINKAGES: [&dyn crate::runtime::Linkage; #n] = [#(#impls),*];
    };
    let file: syn::File =
        syn::parse2(tokens).map_err(|e| EmitError::Ir(format!("emitted registry does not parse: {e}")))?;
    Ok(format!(
        "// Every linkage of the spec folder, written by build.rs.\n{}",
        prettyplease::unparse(&file)
    ))
}
