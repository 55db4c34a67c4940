//! The batch form of a variant's Phi_d2 (Eq. 42): the same IR body as the
//! scalar function, emitted as a branch-free lane loop over structure-of-arrays
//! slices, with runtime CPU dispatch: an AVX-512 (F, DQ, VL) clone of its own,
//! then multiversion's AVX2 and baseline clones.
//!
//! Owns the lane body's rules. Every check of the scalar body (a non-finite
//! input, a triangle that cannot close, a singular load) becomes a per-lane mask:
//! the lane's status takes the first failing check's code, as the scalar path
//! returns the first failing check's error, and the checked value is replaced by
//! a safe one under the mask (a select), so a failed lane computes on harmless
//! numbers and writes 0, never a NaN. The sin/cos of an input angle (φ0, φ_R) are
//! computed once per sample in a pass before the lane loop, so that the loop
//! itself holds no libm call where the body has none of its own. Lanes are
//! evaluated in chunks of [`CHUNK`]; ok lanes are bit for bit the scalar values
//! (the same operations in the same order, no contraction into FMA).

use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::quote;

use crate::expr::{emit, ident, sin_cos, OpCounts};
use crate::ir::{Adapter, Expr, Function, Seg, Stmt, Trait, Ty, Value};
use crate::EmitError;

/// Lanes per chunk: the size of the per-chunk trig buffers on the stack.
pub const CHUNK: usize = 64;

/// multiversion's dispatch targets after the AVX-512 clone (the runtime's
/// `batch_isa` names the same). multiversion's own AVX-512 target also wants
/// Ice Lake's extensions (VBMI2, GFNI, …), which a Skylake-SP Xeon lacks, so the
/// AVX-512 clone is emitted here with exactly the features its code needs.
const TARGETS: [&str; 1] = ["x86_64+avx2+avx+fma"];

/// The AVX-512 clone's features; `runtime::batch_has_avx512` checks the same.
const AVX512_FEATURES: &str = "avx512f,avx512dq,avx512vl,avx2,avx,fma";

/// The runtime trait method whose batch form the runtime declares (`<method>_batch`).
const BATCHED_METHOD: &str = "phi_d2";

/// A variant's batch function, its error table and the two trait methods.
pub struct VariantBatch {
    pub items: TokenStream,
    pub methods: Vec<TokenStream>,
    pub ops: (String, OpCounts),
}

/// The batch form of the variant function that implements the batched method.
pub fn variant_batch(functions: &[Function]) -> Result<VariantBatch, EmitError> {
    let f = functions
        .iter()
        .find(|f| {
            f.implements.iter().any(|i| {
                i.trait_ == Trait::Variant && i.method.as_str() == BATCHED_METHOD && i.adapter == Adapter::Call
            })
        })
        .ok_or_else(|| EmitError::Ir(format!("no function implements Variant::{BATCHED_METHOD} for its batch form")))?;
    let ctx = |e: EmitError| EmitError::Ir(format!("function {} (batch): {e}", f.name.as_str()));
    batch(f).map_err(ctx)
}

/// A slice argument's name for the bind `var` (prefixed so it cannot meet an IR name).
fn input(var: &str) -> Ident {
    Ident::new(&format!("batch_in_{var}"), Span::call_site())
}

fn chunk_input(var: &str) -> Ident {
    Ident::new(&format!("chunk_in_{var}"), Span::call_site())
}

/// The batch argument type for a scalar argument type.
fn batch_ty(t: &Ty) -> Result<TokenStream, EmitError> {
    Ok(match t {
        Ty::F64 => quote!(&[f64]),
        Ty::Ref(inner) => match inner.as_ref() {
            Ty::Named(n) if n.as_str() == "DriveMotion" => quote!(&DriveBatch<'_>),
            Ty::Vec(d) => {
                let d = Literal::usize_unsuffixed(d.0);
                quote!([&[f64]; #d])
            }
            other => return Err(EmitError::Ir(format!("no batch form of argument type {other:?}"))),
        },
        other => return Err(EmitError::Ir(format!("no batch form of argument type {other:?}"))),
    })
}

/// The bind's path as text, for a length error.
fn path_text(p: &crate::ir::Path) -> String {
    let mut s = String::new();
    for (i, seg) in p.0.iter().enumerate() {
        match seg {
            Seg::Field(n) if i == 0 => s.push_str(n.as_str()),
            Seg::Field(n) => {
                s.push('.');
                s.push_str(n.as_str());
            }
            Seg::Index(k) => s.push_str(&format!("[{k}]")),
        }
    }
    s
}

/// A slice checked against the batch length `n` and cut to it.
fn checked_slice(id: &Ident, src: TokenStream, field: &str) -> TokenStream {
    quote! {
        let #id = #src;
        if #id.len() != n {
            return Err(BatchLenError { field: #field, expected: n, found: #id.len() });
        }
        let #id = &#id[..n];
    }
}

/// The lane status update of one check: the first failing check's code wins.
fn status_update(ok: &TokenStream, code: u32) -> TokenStream {
    let code = Literal::u32_unsuffixed(code);
    quote!(batch_status = if batch_status == 0 && !(#ok) { #code } else { batch_status };)
}

/// The pieces of a batch function, filled in by the passes over the scalar
/// function's arguments, binds, body and value.
#[derive(Default)]
struct Lanes<'a> {
    ops: OpCounts,
    /// The batch function's parameters, the trait method's, and the call between them.
    args: Vec<TokenStream>,
    method_params: Vec<TokenStream>,
    call: Vec<TokenStream>,
    /// The error of each nonzero lane status, in status order.
    errors: Vec<TokenStream>,
    /// Before the chunk loop: slices checked and cut to the batch length.
    setup: Vec<TokenStream>,
    /// Per chunk: the input and output sub-slices.
    chunk_slices: Vec<TokenStream>,
    /// The per-chunk pre-pass (sin/cos of the inputs) and the lane body.
    trig: Vec<TokenStream>,
    n_trig: usize,
    lane: Vec<TokenStream>,
    /// The bound inputs' names (a trig call of one is hoisted to the pre-pass).
    inputs: Vec<&'a str>,
}

impl<'a> Lanes<'a> {
    fn signature(&mut self, f: &Function) -> Result<(), EmitError> {
        for (n, t) in &f.args {
            let id = n.ident();
            if n.as_str() == "params" {
                self.args.push(quote!(params: &Params));
                self.call.push(quote!(&self.params));
            } else {
                let bt = batch_ty(t)?;
                self.args.push(quote!(#id: #bt));
                self.method_params.push(quote!(#id: #bt));
                self.call.push(quote!(#id));
            }
        }
        Ok(())
    }

    /// Parameters are shared by every lane; a measured input is a slice, and
    /// a non-finite lane value is the first check (as in the scalar function).
    fn binds(&mut self, f: &'a Function) {
        for b in &f.binds {
            let id = b.var.ident();
            let p = crate::emit::path(&b.path);
            if b.path.root() == "params" {
                self.setup.push(quote!(let #id = #p;));
                continue;
            }
            let (src, chunk) = (input(b.var.as_str()), chunk_input(b.var.as_str()));
            self.setup.push(checked_slice(&src, p, &path_text(&b.path)));
            self.chunk_slices.push(quote!(let #chunk = &#src[base..base + m];));
            self.inputs.push(b.var.as_str());
            self.lane.push(quote!(let #id = #chunk[j];));
            if f.fallible {
                let label = b.var.as_str();
                self.errors.push(quote!(EvalError::NonFinite { input: #label }));
                self.lane.push(status_update(&quote!(#id.is_finite()), self.errors.len() as u32));
                self.lane.push(quote!(let #id = if #id.is_finite() { #id } else { 0.0 };));
            }
        }
    }

    /// The input `x` of a trig call `x.sin()`, `x.cos()` or `x.sin_cos()`, if it is one.
    fn trig_of_input(&self, e: &'a Expr) -> Option<&'a str> {
        match e {
            Expr::Var(x) if self.inputs.contains(&x.as_str()) => Some(x.as_str()),
            _ => None,
        }
    }

    /// A pre-pass buffer slot for each value, filled per lane by `call`; the
    /// lane reads the slots back under `names`.
    fn hoist(&mut self, names: &[Ident], call: TokenStream) {
        let k: Vec<Literal> = (self.n_trig..self.n_trig + names.len()).map(Literal::usize_unsuffixed).collect();
        self.n_trig += names.len();
        let pattern = match names {
            [one] => quote!(#one),
            _ => quote!((#(#names),*)),
        };
        self.trig.push(quote! {
            let #pattern = #call;
            #(batch_trig[#k][j] = #names;)*
        });
        self.lane.extend(names.iter().zip(&k).map(|(id, k)| quote!(let #id = batch_trig[#k][j];)));
    }

    fn stmt(&mut self, s: &'a Stmt) -> Result<(), EmitError> {
        match s {
            Stmt::Let(v, e @ (Expr::Sin(a) | Expr::Cos(a))) if self.trig_of_input(a).is_some() => {
                let chunk = chunk_input(self.trig_of_input(a).unwrap_or_default());
                let m = Ident::new(if matches!(e, Expr::Sin(_)) { "sin" } else { "cos" }, Span::call_site());
                self.ops.trig += 1;
                self.hoist(&[v.ident()], quote!(#chunk[j].#m()));
            }
            Stmt::SinCos(sn, cn, a) if self.trig_of_input(a).is_some() => {
                let chunk = chunk_input(self.trig_of_input(a).unwrap_or_default());
                self.ops.trig += 1;
                self.hoist(&[sn.ident(), cn.ident()], quote!(#chunk[j].sin_cos()));
            }
            Stmt::Let(v, e) => {
                let (id, e) = (v.ident(), emit(e, &mut self.ops)?);
                self.lane.push(quote!(let #id = #e;));
            }
            Stmt::SinCos(sn, cn, e) => {
                let (sn, cn, e) = (sn.ident(), cn.ident(), sin_cos(e, &mut self.ops)?);
                self.lane.push(quote!(let (#sn, #cn) = #e;));
            }
            Stmt::Check(c) => self.check(c),
        }
        Ok(())
    }

    /// A check as a mask: the scalar check fails on !(x > 0) (so on NaN too),
    /// and a failed lane goes on with a harmless 1.0.
    fn check(&mut self, c: &crate::ir::Check) {
        let id = c.var.ident();
        self.errors.push(crate::emit::check_error(c));
        let ok = if c.strict { quote!(#id > 0.0) } else { quote!(#id >= 0.0) };
        self.lane.push(status_update(&ok, self.errors.len() as u32));
        self.lane.push(quote!(let #id = if #ok { #id } else { 1.0 };));
    }

    /// Each f64 field of the value is an output slice; a failed lane writes 0.
    fn outputs(&mut self, f: &Function) -> Result<(), EmitError> {
        let Value::Struct(_, fields) = &f.value else {
            return Err(EmitError::Ir("the batch form needs a struct value".into()));
        };
        for (field, v) in fields {
            let Value::F64(e) = v else {
                return Err(EmitError::Ir(format!("field {} of the batch value is not an f64", field.as_str())));
            };
            let fid = field.ident();
            let (src, chunk) = (
                Ident::new(&format!("batch_out_{}", field.as_str()), Span::call_site()),
                Ident::new(&format!("chunk_out_{}", field.as_str()), Span::call_site()),
            );
            let text = format!("out.{}", field.as_str());
            self.setup.push(quote! {
                let #src = &mut *out.#fid;
                if #src.len() != n {
                    return Err(BatchLenError { field: #text, expected: n, found: #src.len() });
                }
                let #src = &mut #src[..n];
            });
            self.chunk_slices.push(quote!(let #chunk = &mut #src[base..base + m];));
            let e = emit(e, &mut self.ops)?;
            self.lane.push(quote!(#chunk[j] = if batch_status == 0 { #e } else { 0.0 };));
        }
        Ok(())
    }
}

fn batch(f: &Function) -> Result<VariantBatch, EmitError> {
    let name = Ident::new(&format!("{}_batch", f.name.as_str()), Span::call_site());
    let errors_name = ident(&format!("{}_BATCH_ERRORS", f.name.as_str().to_uppercase()))?;
    let mut l = Lanes::default();
    l.signature(f)?;
    l.binds(f);
    for s in &f.body {
        l.stmt(s)?;
    }
    l.outputs(f)?;
    let items = batch_items(f, &name, &errors_name, &l);
    let (method_params, call) = (&l.method_params, &l.call);
    let method = Ident::new(&format!("{BATCHED_METHOD}_batch"), Span::call_site());
    let errors_method = Ident::new(&format!("{BATCHED_METHOD}_batch_errors"), Span::call_site());
    let methods = vec![
        quote! {
            fn #method(&self, #(#method_params,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
                #name(#(#call,)* out)
            }
        },
        quote! {
            fn #errors_method(&self) -> &'static [EvalError] { &#errors_name }
        },
    ];
    Ok(VariantBatch {
        items,
        methods,
        ops: (name.to_string(), l.ops),
    })
}

/// The error table and the dispatched batch function: chunks of [`CHUNK`]
/// lanes, the trig pre-pass, then the branch-free lane loop.
fn batch_items(f: &Function, name: &Ident, errors_name: &Ident, l: &Lanes<'_>) -> TokenStream {
    let (args, errors, setup, chunk_slices, trig, lane) =
        (&l.args, &l.errors, &l.setup, &l.chunk_slices, &l.trig, &l.lane);
    let nt = Literal::usize_unsuffixed(l.n_trig);
    let ne = Literal::usize_unsuffixed(errors.len());
    let chunk_len = Literal::usize_unsuffixed(CHUNK);
    let targets = TARGETS.iter().map(|t| Literal::string(t));
    let doc = format!(
        " The batch form of [`{}`]: lane i of every slice is one sample, lane i of `out` its value and status (0, or k for entry k − 1 of [`{}`]). Branch-free lanes, no allocation, runtime CPU dispatch.",
        f.name.as_str(),
        errors_name
    );
    let errors_doc = format!(" The error of each nonzero lane status of [`{name}`] (status k is entry k − 1).");
    let inner_args: Vec<Ident> = f.args.iter().map(|(n, _)| n.ident()).collect();
    let (lanes, portable, avx512) = (
        Ident::new(&format!("{name}_lanes"), Span::call_site()),
        Ident::new(&format!("{name}_portable"), Span::call_site()),
        Ident::new(&format!("{name}_avx512"), Span::call_site()),
    );
    quote! {
        use crate::runtime::{BatchLenError, DriveBatch, EstimateBatch};
        #[doc = #errors_doc]
        pub const #errors_name: [EvalError; #ne] = [#(#errors),*];
        #[doc = #doc]
        #[doc = ""]
        #[doc = " # Errors"]
        #[doc = " [`BatchLenError`] when a slice is not as long as `out.status`."]
        pub fn #name(#(#args,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            if crate::runtime::batch_has_avx512() {
                // SAFETY: the CPU has every feature the clone is compiled for (checked just above).
                return unsafe { #avx512(#(#inner_args,)* out) };
            }
            #portable(#(#inner_args,)* out)
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        #[target_feature(enable = #AVX512_FEATURES)]
        fn #avx512(#(#args,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
            #lanes(#(#inner_args,)* out)
        }
        #[multiversion::multiversion(targets(#(#targets),*))]
        fn #portable(#(#args,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
            #lanes(#(#inner_args,)* out)
        }
        /// The lane loop, inlined into each clone so that each compiles it for its own features.
        #[inline(always)]
        fn #lanes(#(#args,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
            let n = out.status.len();
            #(#setup)*
            let batch_out_status = &mut *out.status;
            let mut base = 0;
            while base < n {
                let m = (n - base).min(#chunk_len);
                #(#chunk_slices)*
                let chunk_status = &mut batch_out_status[base..base + m];
                let mut batch_trig = [[0.0f64; #chunk_len]; #nt];
                for j in 0..m {
                    #(#trig)*
                }
                for j in 0..m {
                    let mut batch_status: u32 = 0;
                    #(#lane)*
                    chunk_status[j] = batch_status;
                }
                base += m;
            }
            Ok(())
        }
    }
}
