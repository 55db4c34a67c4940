#!/usr/bin/env python3
"""Bench-only peer: one variant's Phi_d2 printed as C by SymPy (`sympy.ccode`).

Reads the committed IR of a linkage (the output of the same derivation, after
the derivation's own `sympy.cse`), turns every assignment back into a SymPy
expression and prints it with SymPy's C printer, as a generic SymPy -> C tool
would. The result is one C function

    int linkgen_peer_phi_d2(const double *params, const double *in, double *out)

with `params` in the IR's parameter order, `in` = the function's non-parameter
inputs in the IR's bind order (printed by --layout), `out` = the Estimate's
fields, and a non-zero return code at the first failing check (its index + 1).
Usage: sympy_c.py IR.json VARIANT OUT.c   |   sympy_c.py IR.json VARIANT --layout
"""

import json
import sys

import sympy as sp


def expr(node, sym):
    """An IR expression ({"op": operands}, docs/ir.md) as a SymPy expression."""
    (op, arg), = node.items()
    if op == "num":
        return sp.Float(arg, 17)
    if op == "var":
        return sym(arg)
    if op == "powi":
        return sp.Pow(expr(arg[0], sym), arg[1], evaluate=False)
    args = [expr(a, sym) for a in (arg if isinstance(arg, list) else [arg])]
    if op == "add":
        return sp.Add(*args, evaluate=False)
    if op == "mul":
        return sp.Mul(*args, evaluate=False)
    if op == "div":
        return sp.Mul(args[0], sp.Pow(args[1], -1, evaluate=False), evaluate=False)
    if op == "neg":
        return sp.Mul(-1, args[0], evaluate=False)
    if op == "sqrt":
        return sp.sqrt(args[0], evaluate=False)
    if op == "atan2":
        return sp.atan2(*args, evaluate=False)
    fn = {"sin": sp.sin, "cos": sp.cos, "acos": sp.acos, "asin": sp.asin, "abs": sp.Abs}[op]
    return fn(args[0], evaluate=False)


def function(ir, variant):
    v = next(v for v in ir["variants"] if v["name"] == variant)
    return next(f for f in v["functions"] if f["name"] == "phi_d2")


def layout(f):
    params = [b for b in f["binds"] if b["path"][0] == "params"]
    inputs = [b for b in f["binds"] if b["path"][0] != "params"]
    return params, inputs


def main(argv):
    ir = json.load(open(argv[1], encoding="utf-8"))
    f = function(ir, argv[2])
    params, inputs = layout(f)
    _, fields = f["value"]["struct"]
    if argv[3] == "--layout":
        print(json.dumps({"params": [b["path"][1] for b in params], "inputs": [b["path"] for b in inputs],
                          "outputs": [fld for fld, _ in fields]}))
        return 0
    cache = {}
    sym = lambda n: cache.setdefault(n, sp.Symbol(n, real=True))
    lines = ["#include <math.h>", "",
             "int linkgen_peer_phi_d2(const double *params, const double *in, double *out) {"]
    for i, b in enumerate(params):
        lines.append(f"    const double {b['var']} = params[{i}];")
    for i, b in enumerate(inputs):
        lines.append(f"    const double {b['var']} = in[{i}];")
    checks = 0
    for s in f["body"]:
        if "let" in s:
            name, e = s["let"]
            lines.append(f"    const double {name} = {sp.ccode(expr(e, sym), standard='C99')};")
        elif "sin_cos" in s:
            sn, cn, e = s["sin_cos"]
            x = sp.ccode(expr(e, sym), standard='C99')
            lines += [f"    const double {sn} = sin({x});", f"    const double {cn} = cos({x});"]
        else:
            checks += 1
            c = s["check"]
            cmp = ">" if c["strict"] else ">="
            lines.append(f"    if (!({c['var']} {cmp} 0.0)) return {checks};")
    for i, (_, val) in enumerate(fields):
        lines.append(f"    out[{i}] = {sp.ccode(expr(val['f64'], sym), standard='C99')};")
    lines += ["    return 0;", "}", ""]
    with open(argv[3], "w", encoding="utf-8") as out:
        out.write("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
