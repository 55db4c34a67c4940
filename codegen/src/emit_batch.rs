//! The batch form of a variant's Phi_d2 (Eq. 42): the same IR body as the
//! scalar function, emitted as a branch-free lane loop over structure-of-arrays
//! slices, with runtime CPU dispatch (multiversion: AVX-512, AVX2, baseline).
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

use crate::expr::{emit, ident, OpCounts};
use crate::ir::{Adapter, CheckKind, Expr, Function, Seg, Stmt, Trait, Ty, Value};
use crate::EmitError;

/// Lanes per chunk: the size of the per-chunk trig buffers on the stack.
pub const CHUNK: usize = 64;

/// The dispatch targets, best first (the runtime's `batch_isa` names the same).
const TARGETS: [&str; 2] = [
    "x86_64+avx512f+avx512dq+avx512vl+avx2+avx+fma",
    "x86_64+avx2+avx+fma",
];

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

fn path_tokens(p: &crate::ir::Path) -> TokenStream {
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

fn batch(f: &Function) -> Result<VariantBatch, EmitError> {
    let name = Ident::new(&format!("{}_batch", f.name.as_str()), Span::call_site());
    let errors_name = ident(&format!("{}_BATCH_ERRORS", f.name.as_str().to_uppercase()))?;
    let mut ops = OpCounts::default();
    let mut args = Vec::new();
    let mut method_params = Vec::new();
    let mut call = Vec::new();
    for (n, t) in &f.args {
        let id = n.ident();
        if n.as_str() == "params" {
            args.push(quote!(params: &Params));
            call.push(quote!(&self.params));
        } else {
            let bt = batch_ty(t)?;
            args.push(quote!(#id: #bt));
            method_params.push(quote!(#id: #bt));
            call.push(quote!(#id));
        }
    }
    let mut errors = Vec::new();
    let mut setup = Vec::new();
    let mut chunk_slices = Vec::new();
    let mut lane = Vec::new();
    let mut inputs: Vec<&str> = Vec::new();
    for b in &f.binds {
        let id = b.var.ident();
        let p = path_tokens(&b.path);
        if b.path.root() == "params" {
            setup.push(quote!(let #id = #p;));
            continue;
        }
        let (src, chunk) = (input(b.var.as_str()), chunk_input(b.var.as_str()));
        setup.push(checked_slice(&src, p, &path_text(&b.path)));
        chunk_slices.push(quote!(let #chunk = &#src[base..base + m];));
        inputs.push(b.var.as_str());
        lane.push(quote!(let #id = #chunk[j];));
        if f.fallible {
            let label = b.var.as_str();
            errors.push(quote!(EvalError::NonFinite { input: #label }));
            lane.push(status_update(&quote!(#id.is_finite()), errors.len() as u32));
            lane.push(quote!(let #id = if #id.is_finite() { #id } else { 0.0 };));
        }
    }
    // sin/cos of an input: once per sample, before the lane loop.
    let mut trig = Vec::new();
    for s in &f.body {
        match s {
            Stmt::Let(v, e) => {
                let id = v.ident();
                let hoisted = match e {
                    Expr::Sin(a) | Expr::Cos(a) => match a.as_ref() {
                        Expr::Var(x) if inputs.contains(&x.as_str()) => Some((x, matches!(e, Expr::Sin(_)))),
                        _ => None,
                    },
                    _ => None,
                };
                if let Some((x, sin)) = hoisted {
                    ops.trig += 1;
                    let k = Literal::usize_unsuffixed(trig.len());
                    let chunk = chunk_input(x.as_str());
                    let call = if sin { quote!(#chunk[j].sin()) } else { quote!(#chunk[j].cos()) };
                    trig.push(quote!(batch_trig[#k][j] = #call;));
                    lane.push(quote!(let #id = batch_trig[#k][j];));
                } else {
                    let e = emit(e, &mut ops)?;
                    lane.push(quote!(let #id = #e;));
                }
            }
            Stmt::Check(c) => {
                let id = c.var.ident();
                let label = &c.label;
                errors.push(match c.kind {
                    CheckKind::Triangle => quote!(EvalError::NoAssembly { triangle: #label }),
                    CheckKind::Singular => quote!(EvalError::Singular { condition: #label }),
                });
                // The scalar check fails on !(x > 0) (so on NaN too): the same test as a mask.
                let ok = if c.strict { quote!(#id > 0.0) } else { quote!(#id >= 0.0) };
                lane.push(status_update(&ok, errors.len() as u32));
                lane.push(quote!(let #id = if #ok { #id } else { 1.0 };));
            }
        }
    }
    let Value::Struct(_, fields) = &f.value else {
        return Err(EmitError::Ir("the batch form needs a struct value".into()));
    };
    let mut out_setup = Vec::new();
    let mut out_chunk = Vec::new();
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
        out_setup.push(quote! {
            let #src = &mut *out.#fid;
            if #src.len() != n {
                return Err(BatchLenError { field: #text, expected: n, found: #src.len() });
            }
            let #src = &mut #src[..n];
        });
        out_chunk.push(quote!(let #chunk = &mut #src[base..base + m];));
        let e = emit(e, &mut ops)?;
        lane.push(quote!(#chunk[j] = if batch_status == 0 { #e } else { 0.0 };));
    }
    let nt = Literal::usize_unsuffixed(trig.len());
    let ne = Literal::usize_unsuffixed(errors.len());
    let chunk_len = Literal::usize_unsuffixed(CHUNK);
    let targets = TARGETS.iter().map(|t| Literal::string(t));
    let doc = format!(
        " The batch form of [`{}`]: lane i of every slice is one sample, lane i of `out` its value and status (0, or k for entry k − 1 of [`{}`]). Branch-free lanes, no allocation, runtime CPU dispatch.",
        f.name.as_str(),
        errors_name
    );
    let errors_doc = format!(" The error of each nonzero lane status of [`{name}`] (status k is entry k − 1).");
    let items = quote! {
        use crate::runtime::{BatchLenError, DriveBatch, EstimateBatch};
        #[doc = #errors_doc]
        pub const #errors_name: [EvalError; #ne] = [#(#errors),*];
        #[doc = #doc]
        #[doc = ""]
        #[doc = " # Errors"]
        #[doc = " [`BatchLenError`] when a slice is not as long as `out.status`."]
        #[multiversion::multiversion(targets(#(#targets),*))]
        pub fn #name(#(#args,)* out: &mut EstimateBatch<'_>) -> Result<(), BatchLenError> {
            let n = out.status.len();
            #(#setup)*
            #(#out_setup)*
            let batch_out_status = &mut *out.status;
            let mut base = 0;
            while base < n {
                let m = (n - base).min(#chunk_len);
                #(#chunk_slices)*
                #(#out_chunk)*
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
    };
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
        ops: (name.to_string(), ops),
    })
}
