"""The intermediate representation (IR) that crosses from Python to Rust.

Owns the IR's shape (documented in docs/ir.md, version IR_VERSION): per
function, its catalogue entry (name, doc, arguments, return type, the runtime
trait methods it implements), the bindings of input symbols to argument
fields, a straight-line list of assignments after SymPy CSE (stable names,
tape order), run-time checks, and a typed return value. Every node is written
in serde's external tagging ({"add": [...]}, "f64"), which the Rust side reads
into typed enums. Expressions are trees of plain operators; the Rust emitter
walks them (SymPy's own printers are not used).
"""

import json
import sys

import sympy as sp

sys.setrecursionlimit(100000)

IR_VERSION = 4

# ---------------------------------------------------------------- types
F64 = "f64"


def vec(n):
    return {"vec": n}


def mat(r, c):
    return {"mat": [r, c]}


def named(n):
    return {"named": n}


def ref(t):
    return {"ref": t}


# ---------------------------------------------------------------- catalogue
# How a runtime trait method is made from a generated function (docs/ir.md).
CALL = "call"


def field(name, ty):
    """The method returns one field of the function's value."""
    return {"field": [name, ty]}


def lookup(key, ty, path=()):
    """The method takes `key: &str` and returns the value's (or its field
    path's) entry for that spec name, Option<ty>."""
    return {"lookup": {"key": key, "path": list(path), "ty": ty}}


def row_major_into(out):
    """The method copies the function's matrix row-major into `out: &mut [f64]`."""
    return {"row_major_into": out}


def linkage_method(method, adapter=CALL):
    return {"trait": "Linkage", "method": method, "adapter": adapter}


def variant_method(method, adapter=CALL):
    return {"trait": "Variant", "method": method, "adapter": adapter}


def num(v):
    v = float(v)
    if v != v or v in (float("inf"), float("-inf")):
        raise ValueError(f"non-finite constant {v}")
    return {"num": repr(abs(v))} if v >= 0 else {"neg": {"num": repr(-v)}}


def tree(e):
    """A SymPy expression as an IR expression tree."""
    if e.is_Symbol:
        return {"var": e.name}
    if e.is_Number:
        return num(e)
    if isinstance(e, sp.Add):
        return {"add": [tree(a) for a in ordered_args(e)]}
    if isinstance(e, sp.Mul):
        return mul_tree(e)
    if isinstance(e, sp.Pow):
        return pow_tree(e.base, e.exp)
    if isinstance(e, sp.atan2):
        return {"atan2": [tree(a) for a in e.args]}
    for cls, name in ((sp.sin, "sin"), (sp.cos, "cos"), (sp.acos, "acos"), (sp.asin, "asin"), (sp.Abs, "abs")):
        if isinstance(e, cls):
            return {name: tree(e.args[0])}
    raise ValueError(f"unsupported expression node {type(e).__name__}: {e}")


def ordered_args(e):
    # SymPy's canonical argument order is deterministic; keep it, but put
    # positive terms first so that sums read as a + b - c.
    args = list(e.args)
    pos = [a for a in args if not a.could_extract_minus_sign()]
    neg = [a for a in args if a.could_extract_minus_sign()]
    return pos + neg


def mul_tree(e):
    coeff, factors = e.as_coeff_mul()
    sign = coeff < 0
    coeff = abs(coeff)
    numer, denom = [], []
    if coeff.is_Rational and not coeff.is_Integer and coeff.q & (coeff.q - 1) == 0:
        numer.append(num(coeff))  # p / 2^k is exact in binary: a product, not a division
    elif coeff.is_Rational and not coeff.is_Integer:
        if coeff.p != 1:
            numer.append(num(coeff.p))
        denom.append(num(coeff.q))
    elif coeff != 1:
        numer.append(num(coeff))
    for f in factors:
        if isinstance(f, sp.Pow) and f.exp.is_number and f.exp < 0:
            denom.append(pow_tree(f.base, -f.exp))
        else:
            numer.append(tree(f))
    if not numer:
        numer = [num(1)]
    top = numer[0] if len(numer) == 1 else {"mul": numer}
    if denom:
        top = {"div": [top, denom[0] if len(denom) == 1 else {"mul": denom}]}
    return {"neg": top} if sign else top


def pow_tree(base, exp):
    b = tree(base)
    if exp.is_Integer:
        n = int(exp)
        if n > 0:
            return b if n == 1 else {"powi": [b, n]}
        return {"div": [num(1), pow_tree(base, -exp)]}
    if exp == sp.Rational(1, 2):
        return {"sqrt": b}
    if exp == sp.Rational(-1, 2):
        return {"div": [num(1), {"sqrt": b}]}
    if exp.is_Rational and exp.q == 2 and exp > 0:
        return {"mul": [pow_tree(base, sp.Integer(exp.p // 2)), {"sqrt": b}]}
    raise ValueError(f"unsupported power {base}**{exp}")


class Function:
    """One generated function: its catalogue entry (name, doc, arguments,
    return type, the trait methods it implements) and straight-line code from
    the tape."""

    def __init__(self, tape, name, doc, args, ret, implements=(), fallible=True):
        self.tape, self.name, self.doc = tape, name, doc
        self.args, self.ret, self.fallible = args, ret, fallible
        self.implements = list(implements)
        self.binds = []  # (Symbol, path)
        self.aliases = []  # (Symbol, expr)
        self.value = None
        self._resolved = {}  # extra roots -> `resolved()`; shared with a `_kin` twin
        self._built = {}  # use_cse -> (IR, substitution, CSE moves), for `KinCut`

    def bind(self, sym, *path):
        self.binds.append((sym, list(path)))

    def alias(self, sym, expr):
        self.aliases.append((sym, sp.sympify(expr)))

    def resolved(self, extra=()):
        """The outputs, the definitions they need with aliases substituted
        (`resolve`), the substitution and the tape-order key; computed once
        (the tape only grows, and a symbol's definition never changes)."""
        key = tuple(extra)
        if key not in self._resolved:
            self._resolved[key] = self._resolve(extra)
        return self._resolved[key]

    def _resolve(self, extra):
        tape = self.tape
        outs = []
        collect(self.value, outs)
        defs = dict(tape.defs)
        defs.update({s: e for s, e in self.aliases})
        rank = {s: i for i, s in enumerate(tape.order)}
        hint = lambda s: (rank.get(s, len(rank)), s.name)
        body, sub = resolve(defs, outs + list(extra), tape, hint)
        return outs, body, sub, hint

    def motion_only(self, body):
        return motion_only(self.binds, body)

    def frontier(self):
        """The motion-only values this function's other statements and
        outputs read (its part of `DriveKinematics`), and the motion-only
        checks it runs; both as tape symbols."""
        outs, body, sub, hint = self.resolved()
        only = self.motion_only(body)
        read = set()
        for s, e in body.items():
            if s not in only:
                read |= e.free_symbols & only
        for e in outs:
            e = e.xreplace(sub)
            read |= e.free_symbols & only
        checks = {s for s in body if s in only and s in self.tape.checks}
        return read, checks

    def on_kinematics(self, name, doc, kin, kin_checks, motion_arg=False):
        """This function with the shared pass `kin` (tape symbols, the fields
        of `DriveKinematics`) read from its argument `kin`: the same value,
        with the motion-only statements left to `drive_kinematics`. With
        `motion_arg` the motion stays an argument, for motion-only values the
        pass does not hold."""
        args = []
        for a in self.args:
            if a[0] == "motion":
                args.append(["kin", ref(named("DriveKinematics"))])
                if motion_arg:
                    args.append(a)
            else:
                args.append(a)
        f = Function(self.tape, name, doc, args, self.ret, [], self.fallible)
        f.binds = [(s, p) for s, p in self.binds if motion_arg or not (p and p[0] == "motion")]
        f.aliases = list(self.aliases)
        f.value = self.value
        f.kin = (list(kin), set(kin_checks), list(self.binds))
        f._resolved = self._resolved  # same tape, aliases and value: the same resolution
        return f

    def build(self, use_cse=True):
        tape = self.tape
        outs, body, sub, hint = self.resolved(getattr(self, "extra_roots", ()))
        kin_binds = []
        if getattr(self, "kin", None):
            body, kin_binds = self.cut_at_kinematics(outs, body, sub)
        rhs = [body[s] for s in body]
        out_exprs = [e.xreplace(sub) for e in outs]
        out_exprs = [e for e in dict.fromkeys(out_exprs) if not (e.is_Symbol or e.is_Number)]
        if use_cse and rhs:
            repl, reduced = sp.cse(rhs + out_exprs, symbols=sp.numbered_symbols("cse"), order="none")
        else:
            repl, reduced = [], rhs + out_exprs
        final = dict(zip(body, reduced[:len(body)]))
        out_map = dict(zip(out_exprs, reduced[len(body):]))
        final.update(repl)
        emitted = emission_order(final, list(body), out_map.values(), tape, hint)
        final, moved = drop_moves(final, emitted, tape)
        emitted = [s for s in emitted if s not in moved]
        out_map = {k: v.xreplace(moved) for k, v in out_map.items()}
        stmts = []
        for s in emitted:
            stmts.append({"let": [s.name, tree(final[s])]})
            if s in tape.checks:
                stmts.append(check(s, tape))
        stmts = pair_sin_cos(stmts)
        used = set()
        for s in emitted:
            used |= final[s].free_symbols
        for e in out_map.values():
            used |= e.free_symbols
        used |= {e.xreplace(sub).xreplace(moved) for e in outs if e.is_Symbol}
        binds = [{"var": s.name, "path": p} for s, p in self.binds if s in used]
        # Checks on inputs themselves (e.g. a cylinder length > 0) come first.
        for s, _ in self.binds:
            if s in used and s in tape.checks:
                stmts.insert(0, check(s, tape))
        binds += [{"var": s.name, "path": p} for s, p in kin_binds if s in used]
        built = {
            "name": self.name,
            "doc": self.doc,
            "args": self.args,
            "ret": self.ret,
            "fallible": self.fallible,
            "implements": self.implements,
            "binds": binds,
            "body": stmts,
            "value": value_ir(self.value, lambda e: final_output(e, sub, out_map, moved)),
        }
        self._built[use_cse] = (built, sub, moved)
        return built

    def built(self, use_cse=True):
        """`build`'s IR with its alias substitution and CSE moves, built once."""
        if use_cse not in self._built:
            self.build(use_cse)
        return self._built[use_cse]

    def on_kinematics_built(self, name, doc, kin, kin_checks):
        """This function on the shared pass `kin` (tape symbols, the fields of
        `DriveKinematics`) with the motion kept as an argument, cut from this
        function's own built body instead of a second CSE (`KinCut`)."""
        return KinCut(self, name, doc, list(kin), set(kin_checks))


    def cut_at_kinematics(self, outs, body, sub):
        """The statements left when the values of the shared pass are read
        from `kin`: walking down from the outputs, a motion-only symbol the
        pass holds (under its own or, after alias merging, another tape name)
        is a bind of its `kin` field; a motion-only check the pass runs is
        dropped. Returns (body, kin binds)."""
        kin, kin_checks, full_binds = self.kin
        only = motion_only(full_binds, body)
        provided = {}
        for k in kin:
            provided.setdefault(sub.get(k, k), k)
        done_checks = {sub.get(c, c) for c in kin_checks}
        # (symbol, reached through a guard only): a motion-only check the
        # pass ran is not repeated, but a value that is read is computed.
        need, stack = set(), [(x, False) for e in outs for x in e.xreplace(sub).free_symbols]
        reads = set()
        motion_args = any(a[0] == "motion" for a in self.args)
        inputs = {x for x, p in full_binds if p and p[0] == "motion"}
        while stack:
            s, guard = stack.pop()
            if s in provided and not (motion_args and s in inputs):
                reads.add(s)
                continue
            if s in need or s not in body or (guard and s in only and s in done_checks):
                continue
            need.add(s)
            stack.extend((x, False) for x in body[s].free_symbols)
            stack.extend((g, True) for g in self.tape.guards.get(s, ()))
        for s in need:
            if s in only and not motion_args:
                raise ValueError(f"{self.name}: motion-only {s} is not in the shared kinematics pass")
        body = {s: e for s, e in body.items() if s in need}
        kin_binds = [(s, ["kin", provided[s].name]) for s in sorted(reads, key=lambda x: x.name)]
        return body, kin_binds


class KinCut:
    """A function's `_kin` twin cut from its built IR: every assignment of a
    value the shared pass holds becomes a bind of its `kin` field, a
    motion-only check the pass runs is dropped, and what no output reads any
    more is removed; the rest, motion-only values the pass does not hold
    included, stays as built (so its CSE is the function's own, and the
    derivation runs no second CSE over a large body)."""

    def __init__(self, parent, name, doc, kin, kin_checks):
        self.parent, self.name, self.doc = parent, name, doc
        self.kin, self.kin_checks = kin, kin_checks

    def build(self, use_cse=True):
        f = self.parent
        built, sub, moved = f.built(use_cse)
        inputs = {s.name for s, p in f.binds if p and p[0] == "motion"}
        field_of = {}  # the built body's name of a pass value -> its field
        for k in self.kin:
            e = sub.get(k, k)
            e = moved.get(e, e)
            if e.is_Symbol and e.name not in inputs:
                field_of.setdefault(e.name, k.name)
        done = {sub.get(c, c).name for c in self.kin_checks}
        need = set()
        collect_vars(built["value"], need)
        kept, reads = [], set()
        for st in reversed(built["body"]):
            if "check" in st:
                v = st["check"]["var"]
                if v in field_of or v in done:
                    continue  # `drive_kinematics` ran it
                need.add(v)
                kept.append(st)
            elif "let" in st:
                v, e = st["let"]
                if v not in need:
                    continue
                if v in field_of:
                    reads.add(v)
                    continue
                collect_vars(e, need)
                kept.append(st)
            else:
                sn, cn, e = st["sin_cos"]
                if sn in need or cn in need:
                    collect_vars(e, need)
                    kept.append(st)
        kept.reverse()
        args = []
        for a in built["args"]:
            if a[0] == "motion":
                args.append(["kin", ref(named("DriveKinematics"))])
            args.append(a)
        binds = [b for b in built["binds"] if b["var"] in need]
        binds += [{"var": v, "path": ["kin", field_of[v]]} for v in sorted(reads)]
        return dict(built, name=self.name, doc=self.doc, args=args, implements=[], binds=binds, body=kept)


def collect_vars(node, acc):
    """Every `var` an IR expression or value reads."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "var":
                acc.add(v)
            else:
                collect_vars(v, acc)
    elif isinstance(node, list):
        for x in node:
            collect_vars(x, acc)


def motion_only(binds, body):
    """The staged symbols (and drive inputs) of `body` that depend on the drive
    motion alone: no parameter, force, phi_R or phi0 reaches them. This is the
    cut between the shared kinematics pass (`drive_kinematics`) and a
    variant's dynamics, found on the tape, not in the text."""
    only = {s for s, p in binds if p and p[0] == "motion"}
    grown = True
    while grown:  # aliases can put an operand after its reader in tape order
        grown = False
        for s, e in body.items():
            if s not in only and all(x in only for x in e.free_symbols):
                only.add(s)
                grown = True
    return only


def resolve(defs, outs, tape, hint):
    """The definitions `outs` need, each after its operands, with aliases
    substituted through: a symbol defined as a bare symbol or number is
    replaced by it (no `let a = b;`), and one whose substituted definition
    repeats an earlier one is replaced by that (a pose the composition maps
    onto the drive-plan pose is computed once). A checked symbol is always
    kept under its own name. Returns ({symbol: definition}, substitution)."""
    body, sub, seen, state = {}, {}, {}, set()

    def visit(s):
        if s in state or s not in defs:
            return
        state.add(s)
        e = defs[s]
        for d in sorted(e.free_symbols, key=hint):
            visit(d)
        for g in tape.guards.get(s, ()):
            visit(g)
        e = e.xreplace(sub) if sub else e
        if s not in tape.checks:
            if e.is_Symbol or e.is_Number:
                sub[s] = e
                return
            if e in seen:
                sub[s] = seen[e]
                return
        seen.setdefault(e, s)
        body[s] = e

    for s in sorted({x for e in outs for x in e.free_symbols}, key=hint):
        visit(s)
    return dict(sorted(body.items(), key=lambda kv: hint(kv[0]))), sub


def emission_order(final, body, outs, tape, hint):
    """Tape order, each assignment after the ones it reads (post-order walk):
    deterministic, and valid whatever the tape order."""
    emitted, done = [], set()

    def visit(s):
        if s in done or s not in final:
            return
        done.add(s)
        for d in sorted(final[s].free_symbols, key=hint):
            visit(d)
        for g in tape.guards.get(s, ()):
            visit(g)  # the guarding check comes first
        emitted.append(s)

    for s in body:
        visit(s)
    for e in outs:
        for d in sorted(e.free_symbols, key=hint):
            visit(d)
    return emitted


def drop_moves(final, emitted, tape):
    """Removes the assignments that CSE left as a bare symbol or number
    (`let x = cse145;`), substituting them into their readers."""
    moved = {}
    out = {}
    for s in emitted:
        e = final[s].xreplace(moved) if moved else final[s]
        if (e.is_Symbol or e.is_Number) and s not in tape.checks:
            moved[s] = e
        else:
            out[s] = e
    return out, moved


def pair_sin_cos(stmts):
    """Merges `let s = sin(x)` and `let c = cos(x)` of the same argument into
    one `sin_cos` statement at the first one's place (one libm call for both;
    std's f64::sin_cos returns exactly (sin, cos)). Both names are defined
    there, before any reader of either."""
    key = lambda e: json.dumps(e, sort_keys=True)
    trig = {}
    for i, st in enumerate(stmts):
        if "let" in st and len(st["let"][1]) == 1:
            (kind, arg), = st["let"][1].items()
            if kind in ("sin", "cos"):
                trig.setdefault(key(arg), {}).setdefault(kind, i)
    merged, drop = {}, set()
    for pair in trig.values():
        if len(pair) == 2:
            first, other = sorted(pair.values())
            sin, cos = stmts[pair["sin"]]["let"], stmts[pair["cos"]]["let"]
            merged[first] = {"sin_cos": [sin[0], cos[0], sin[1]["sin"]]}
            drop.add(other)
    return [merged.get(i, st) for i, st in enumerate(stmts) if i not in drop]


def check(s, tape):
    label, strict, kind = tape.checks[s]
    return {"check": {"var": s.name, "strict": strict, "kind": kind, "label": label}}


def collect(v, acc):
    kind = v[0]
    if kind == "struct":
        for _, fv in v[2]:
            collect(fv, acc)
    elif kind in ("vec", "mat"):
        acc.extend(sp.sympify(e) for e in v[-1])
    elif kind == "f64":
        acc.append(sp.sympify(v[1]))
    else:
        raise ValueError(kind)


def final_output(e, sub, out_map, moved):
    """An output expression as emitted: aliases substituted, then its CSE form."""
    k = sp.sympify(e).xreplace(sub)
    return out_map[k] if k in out_map else k.xreplace(moved)


def value_ir(v, final):
    def ex(e):
        return tree(final(e))

    kind = v[0]
    if kind == "struct":
        return {"struct": [v[1], [[f, value_ir(fv, final)] for f, fv in v[2]]]}
    if kind == "vec":
        return {"vec": [ex(e) for e in v[1]]}
    if kind == "mat":
        return {"mat": [v[1], v[2], [ex(e) for e in v[3]]]}
    if kind == "f64":
        return {"f64": ex(v[1])}
    raise ValueError(kind)
