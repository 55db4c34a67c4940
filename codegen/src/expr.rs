//! IR expression trees to Rust tokens, with operator counts.
//!
//! Owns the printing rules: precedence-aware parentheses, small integer powers
//! written as products, square roots and trigonometry as method calls, and
//! literals parsed as f64 (never copied as text). SymPy's printers are not used.

use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::quote;
use serde_json::Value;

use crate::EmitError;

/// Floating-point operations in a generated function.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct OpCounts {
    pub add: u32,
    pub mul: u32,
    pub div: u32,
    pub sqrt: u32,
    pub trig: u32,
    pub inv_trig: u32,
}

impl OpCounts {
    pub fn total(&self) -> u32 {
        self.add + self.mul + self.div + self.sqrt + self.trig + self.inv_trig
    }
    pub fn add_assign(&mut self, o: &OpCounts) {
        self.add += o.add;
        self.mul += o.mul;
        self.div += o.div;
        self.sqrt += o.sqrt;
        self.trig += o.trig;
        self.inv_trig += o.inv_trig;
    }
}

/// Binding strength of an emitted expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Prec {
    Add = 1,
    Mul = 2,
    Unary = 3,
    Atom = 4,
}

/// A validated Rust identifier from an IR name.
pub fn ident(name: &str) -> Result<Ident, EmitError> {
    let ok = !name.is_empty()
        && name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ok {
        return Err(EmitError::Ir(format!("'{name}' is not an identifier")));
    }
    syn::parse_str::<Ident>(name).map_err(|_| EmitError::Ir(format!("'{name}' is a Rust keyword")))
}

/// A finite f64 literal from the IR's decimal text.
pub fn literal(text: &str) -> Result<Literal, EmitError> {
    let v: f64 = text
        .parse()
        .map_err(|_| EmitError::Ir(format!("bad number '{text}'")))?;
    if !v.is_finite() || v < 0.0 {
        return Err(EmitError::Ir(format!(
            "number '{text}' must be finite and non-negative"
        )));
    }
    // Shortest round-trip text (`{:?}`: 0.1, 12000.0, 2e-12): always a valid
    // float literal, and the same on every machine.
    format!("{v:?}")
        .parse::<Literal>()
        .map_err(|_| EmitError::Ir(format!("bad number '{text}'")))
}

fn wrap(e: (TokenStream, Prec), need: Prec) -> TokenStream {
    let (t, p) = e;
    if p >= need {
        t
    } else {
        quote!((#t))
    }
}

fn items(v: &Value) -> Result<(&str, &[Value]), EmitError> {
    let a = v
        .as_array()
        .ok_or_else(|| EmitError::Ir(format!("expression is not a list: {v}")))?;
    let op = a
        .first()
        .and_then(Value::as_str)
        .ok_or_else(|| EmitError::Ir(format!("expression has no operator: {v}")))?;
    Ok((op, &a[1..]))
}

/// Emits one expression tree, counting its operations into `ops`.
pub fn emit(v: &Value, ops: &mut OpCounts) -> Result<TokenStream, EmitError> {
    Ok(node(v, ops)?.0)
}

fn node(v: &Value, ops: &mut OpCounts) -> Result<(TokenStream, Prec), EmitError> {
    let (op, args) = items(v)?;
    let arg = |i: usize| {
        args.get(i)
            .ok_or_else(|| EmitError::Ir(format!("'{op}' lacks operand {i}")))
    };
    Ok(match op {
        "num" => {
            let s = arg(0)?.as_str().ok_or_else(|| EmitError::Ir("num needs text".into()))?;
            let l = literal(s)?;
            (quote!(#l), Prec::Atom)
        }
        "var" => {
            let s = arg(0)?
                .as_str()
                .ok_or_else(|| EmitError::Ir("var needs a name".into()))?;
            let id = ident(s)?;
            (quote!(#id), Prec::Atom)
        }
        "add" => {
            if args.is_empty() {
                return Err(EmitError::Ir("empty add".into()));
            }
            let mut out = wrap(node(&args[0], ops)?, Prec::Add);
            for t in &args[1..] {
                ops.add += 1;
                let (top, targs) = items(t)?;
                if top == "neg" {
                    let inner = wrap(node(&targs[0], ops)?, Prec::Mul);
                    out = quote!(#out - #inner);
                } else {
                    let inner = wrap(node(t, ops)?, Prec::Mul);
                    out = quote!(#out + #inner);
                }
            }
            (out, Prec::Add)
        }
        "mul" => {
            if args.is_empty() {
                return Err(EmitError::Ir("empty mul".into()));
            }
            let mut out = wrap(node(&args[0], ops)?, Prec::Unary);
            for f in &args[1..] {
                ops.mul += 1;
                let inner = wrap(node(f, ops)?, Prec::Unary);
                out = quote!(#out * #inner);
            }
            (out, Prec::Mul)
        }
        "div" => {
            ops.div += 1;
            let n = wrap(node(arg(0)?, ops)?, Prec::Mul);
            let d = wrap(node(arg(1)?, ops)?, Prec::Unary);
            (quote!(#n / #d), Prec::Mul)
        }
        "neg" => {
            let inner = node(arg(0)?, ops)?;
            match inner.1 {
                // -(a * b) and (-a) * b are the same IEEE value: no parentheses needed.
                Prec::Mul => {
                    let t = inner.0;
                    (quote!(-#t), Prec::Mul)
                }
                Prec::Add => {
                    let t = inner.0;
                    (quote!(-(#t)), Prec::Unary)
                }
                _ => {
                    let t = inner.0;
                    (quote!(-#t), Prec::Unary)
                }
            }
        }
        "powi" => {
            let n = arg(1)?
                .as_u64()
                .filter(|n| (2..=16).contains(n))
                .ok_or_else(|| EmitError::Ir("powi needs 2..=16".into()))?;
            let base = node(arg(0)?, ops)?;
            ops.mul += n as u32 - 1;
            if base.1 == Prec::Atom {
                // Small integer powers as products (x*x*x), not powi/powf.
                let b = base.0;
                let mut out = quote!(#b);
                for _ in 1..n {
                    out = quote!(#out * #b);
                }
                (out, Prec::Mul)
            } else {
                let b = wrap(base, Prec::Atom);
                let n = n as i32;
                (quote!(#b.powi(#n)), Prec::Atom)
            }
        }
        "sqrt" | "sin" | "cos" | "acos" | "asin" | "abs" => {
            match op {
                "sqrt" => ops.sqrt += 1,
                "sin" | "cos" => ops.trig += 1,
                "acos" | "asin" => ops.inv_trig += 1,
                _ => {}
            }
            let x = wrap(node(arg(0)?, ops)?, Prec::Atom);
            let m = Ident::new(op, Span::call_site());
            (quote!(#x.#m()), Prec::Atom)
        }
        "atan2" => {
            ops.inv_trig += 1;
            let y = wrap(node(arg(0)?, ops)?, Prec::Atom);
            let x = node(arg(1)?, ops)?.0;
            (quote!(#y.atan2(#x)), Prec::Atom)
        }
        other => return Err(EmitError::Ir(format!("unknown operator '{other}'"))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn show(v: Value) -> (String, OpCounts) {
        let mut ops = OpCounts::default();
        let t = emit(&v, &mut ops).unwrap();
        (t.to_string(), ops)
    }

    #[test]
    fn subtraction_keeps_the_tree_shape() {
        // a - (b + c) must keep its parentheses; a + b*c needs none.
        let (s, ops) = show(json!([
            "add",
            ["var", "a"],
            ["neg", ["add", ["var", "b"], ["var", "c"]]]
        ]));
        assert_eq!(s, "a - (b + c)");
        assert_eq!(ops.add, 2);
        let (s, _) = show(json!(["add", ["var", "a"], ["mul", ["var", "b"], ["var", "c"]]]));
        assert_eq!(s, "a + b * c");
    }

    #[test]
    fn division_parenthesises_a_product_denominator() {
        let (s, ops) = show(json!(["div", ["var", "a"], ["mul", ["var", "b"], ["var", "c"]]]));
        assert_eq!(s, "a / (b * c)");
        assert_eq!((ops.div, ops.mul), (1, 1));
    }

    #[test]
    fn small_powers_are_products_and_roots_are_methods() {
        let (s, ops) = show(json!(["sqrt", ["add", ["powi", ["var", "x"], 3], ["num", "1.5"]]]));
        assert_eq!(s, "(x * x * x + 1.5) . sqrt ()");
        assert_eq!((ops.mul, ops.add, ops.sqrt), (2, 1, 1));
    }

    #[test]
    fn bad_names_and_numbers_are_rejected() {
        let mut ops = OpCounts::default();
        assert!(emit(&json!(["var", "fn"]), &mut ops).is_err());
        assert!(emit(&json!(["var", "a b"]), &mut ops).is_err());
        assert!(emit(&json!(["num", "nan"]), &mut ops).is_err());
        assert!(emit(&json!(["num", "1; drop"]), &mut ops).is_err());
    }
}
