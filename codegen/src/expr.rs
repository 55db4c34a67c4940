//! IR expression trees to Rust tokens, with operator counts.
//!
//! Owns the printing rules: precedence-aware parentheses, small integer powers
//! written as products, square roots and trigonometry as method calls, and
//! literals parsed as f64 (never copied as text). SymPy's printers are not used.

use crate::ir::{Exponent, Expr, Name, Operands};
use crate::EmitError;
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::quote;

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

/// A validated Rust identifier from a name the emitter makes itself (the IR's
/// own names are [`Name`]s, checked when they were read).
pub fn ident(name: &str) -> Result<Ident, EmitError> {
    Name::try_from(name.to_string())
        .map(|n| n.ident())
        .map_err(EmitError::Ir)
}

/// The f64 literal of a finite, non-negative value.
pub fn literal(v: f64) -> Result<Literal, EmitError> {
    if !v.is_finite() || v < 0.0 {
        return Err(EmitError::Ir(format!("number {v} must be finite and non-negative")));
    }
    // Shortest round-trip text (`{:?}`: 0.1, 12000.0, 2e-12): always a valid
    // float literal, and the same on every machine.
    format!("{v:?}")
        .parse::<Literal>()
        .map_err(|_| EmitError::Ir(format!("bad number {v}")))
}

/// A constant as tokens: a literal, negated when below zero.
pub fn constant(v: f64) -> Result<TokenStream, EmitError> {
    let l = literal(v.abs())?;
    Ok(if v < 0.0 { quote!(-#l) } else { quote!(#l) })
}

fn wrap(e: (TokenStream, Prec), need: Prec) -> TokenStream {
    let (t, p) = e;
    if p >= need {
        t
    } else {
        quote!((#t))
    }
}

/// Emits one expression tree, counting its operations into `ops`.
pub fn emit(e: &Expr, ops: &mut OpCounts) -> Result<TokenStream, EmitError> {
    Ok(node(e, ops)?.0)
}

/// `x.sin_cos()`: the sine and cosine of `x` from one call, counted as one trig call.
pub fn sin_cos(x: &Expr, ops: &mut OpCounts) -> Result<TokenStream, EmitError> {
    ops.trig += 1;
    Ok(method(x, "sin_cos", ops)?.0)
}

fn method(x: &Expr, name: &str, ops: &mut OpCounts) -> Result<(TokenStream, Prec), EmitError> {
    let x = wrap(node(x, ops)?, Prec::Atom);
    let m = Ident::new(name, Span::call_site());
    Ok((quote!(#x.#m()), Prec::Atom))
}

fn node(e: &Expr, ops: &mut OpCounts) -> Result<(TokenStream, Prec), EmitError> {
    Ok(match e {
        Expr::Num(n) => {
            let l = literal(n.0)?;
            (quote!(#l), Prec::Atom)
        }
        Expr::Var(v) => {
            let id = v.ident();
            (quote!(#id), Prec::Atom)
        }
        Expr::Add(Operands(terms)) => {
            let mut out = wrap(node(&terms[0], ops)?, Prec::Add);
            for t in &terms[1..] {
                ops.add += 1;
                if let Expr::Neg(inner) = t {
                    let inner = wrap(node(inner, ops)?, Prec::Mul);
                    out = quote!(#out - #inner);
                } else {
                    let inner = wrap(node(t, ops)?, Prec::Mul);
                    out = quote!(#out + #inner);
                }
            }
            (out, Prec::Add)
        }
        Expr::Mul(Operands(factors)) => {
            let mut out = wrap(node(&factors[0], ops)?, Prec::Unary);
            for f in &factors[1..] {
                ops.mul += 1;
                let inner = wrap(node(f, ops)?, Prec::Unary);
                out = quote!(#out * #inner);
            }
            (out, Prec::Mul)
        }
        Expr::Div(n, d) => {
            ops.div += 1;
            let n = wrap(node(n, ops)?, Prec::Mul);
            let d = wrap(node(d, ops)?, Prec::Unary);
            (quote!(#n / #d), Prec::Mul)
        }
        Expr::Neg(a) => {
            let (t, p) = node(a, ops)?;
            match p {
                // -(a * b) and (-a) * b are the same IEEE value: no parentheses needed.
                Prec::Mul => (quote!(-#t), Prec::Mul),
                Prec::Add => (quote!(-(#t)), Prec::Unary),
                _ => (quote!(-#t), Prec::Unary),
            }
        }
        Expr::Powi(a, Exponent(n)) => powi(a, *n, ops)?,
        Expr::Sqrt(_) | Expr::Sin(_) | Expr::Cos(_) | Expr::Acos(_) | Expr::Asin(_) | Expr::Abs(_) => {
            function(e, ops)?
        }
        Expr::Atan2(y, x) => {
            ops.inv_trig += 1;
            let y = wrap(node(y, ops)?, Prec::Atom);
            let x = node(x, ops)?.0;
            (quote!(#y.atan2(#x)), Prec::Atom)
        }
    })
}

/// `a^n` for a small integer n: a product of an atom (x*x*x), else `powi`.
fn powi(a: &Expr, n: u32, ops: &mut OpCounts) -> Result<(TokenStream, Prec), EmitError> {
    let base = node(a, ops)?;
    ops.mul += n - 1;
    Ok(if base.1 == Prec::Atom {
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
    })
}

/// A one-argument function as a method call (`x.sqrt()`), counted by kind.
fn function(e: &Expr, ops: &mut OpCounts) -> Result<(TokenStream, Prec), EmitError> {
    let (x, name) = match e {
        Expr::Sqrt(x) => {
            ops.sqrt += 1;
            (x, "sqrt")
        }
        Expr::Sin(x) | Expr::Cos(x) => {
            ops.trig += 1;
            (x, if matches!(e, Expr::Sin(_)) { "sin" } else { "cos" })
        }
        Expr::Acos(x) | Expr::Asin(x) => {
            ops.inv_trig += 1;
            (x, if matches!(e, Expr::Acos(_)) { "acos" } else { "asin" })
        }
        Expr::Abs(x) => (x, "abs"),
        other => return Err(EmitError::Ir(format!("{other:?} is not a one-argument function"))),
    };
    method(x, name, ops)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn expr(v: serde_json::Value) -> Result<Expr, String> {
        serde_json::from_value(v).map_err(|e| e.to_string())
    }

    fn show(v: serde_json::Value) -> (String, OpCounts) {
        let mut ops = OpCounts::default();
        let t = emit(&expr(v).unwrap(), &mut ops).unwrap();
        (t.to_string(), ops)
    }

    #[test]
    fn subtraction_keeps_the_tree_shape() {
        // a - (b + c) must keep its parentheses; a + b*c needs none.
        let (s, ops) = show(json!({"add": [{"var": "a"}, {"neg": {"add": [{"var": "b"}, {"var": "c"}]}}]}));
        assert_eq!(s, "a - (b + c)");
        assert_eq!(ops.add, 2);
        let (s, _) = show(json!({"add": [{"var": "a"}, {"mul": [{"var": "b"}, {"var": "c"}]}]}));
        assert_eq!(s, "a + b * c");
    }

    #[test]
    fn division_parenthesises_a_product_denominator() {
        let (s, ops) = show(json!({"div": [{"var": "a"}, {"mul": [{"var": "b"}, {"var": "c"}]}]}));
        assert_eq!(s, "a / (b * c)");
        assert_eq!((ops.div, ops.mul), (1, 1));
    }

    #[test]
    fn small_powers_are_products_and_roots_are_methods() {
        let (s, ops) = show(json!({"sqrt": {"add": [{"powi": [{"var": "x"}, 3]}, {"num": "1.5"}]}}));
        assert_eq!(s, "(x * x * x + 1.5) . sqrt ()");
        assert_eq!((ops.mul, ops.add, ops.sqrt), (2, 1, 1));
        let (s, ops) = show(json!({"atan2": [{"neg": {"var": "y"}}, {"cos": {"var": "x"}}]}));
        assert_eq!(s, "(- y) . atan2 (x . cos ())");
        assert_eq!((ops.inv_trig, ops.trig), (1, 1));
    }

    #[test]
    fn bad_names_and_numbers_are_rejected_where_they_are_read() {
        for (bad, why) in [
            (json!({"var": "fn"}), "'fn' is a Rust keyword"),
            (json!({"var": "a b"}), "'a b' is not an identifier"),
            (json!({"num": "nan"}), "number 'nan' must be finite"),
            (json!({"num": "1; drop"}), "bad number '1; drop'"),
            (json!({"num": "-1.0"}), "must be finite and non-negative"),
            (json!({"powi": [{"var": "x"}, 40]}), "powi exponent 40 is not in 2..=16"),
            (json!({"add": []}), "at least one operand"),
            (json!({"div": [{"var": "x"}]}), "invalid length 1"),
            (json!({"exp": {"var": "x"}}), "unknown variant `exp`"),
        ] {
            let e = expr(bad.clone()).expect_err(&bad.to_string());
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
