"""A tape of staged symbolic assignments and chain-rule derivatives over it.

Owns the "staged by the chain rule over intermediate variables" rule of the
derivation: every intermediate (a dyad's cosine, a body's rotation, a point's
coordinate) is a named symbol with a small defining expression, and a total
derivative along a direction (d/dt, or d/dq_i) is built as
  d(v)/dx = sum_s  d(expr_v)/d(s) * d(s)/dx
over the symbols s of v's definition, each derivative itself a new staged
symbol. Nothing is expanded into one large expression.
"""

import sympy as sp


def by_name(symbols):
    return sorted(symbols, key=lambda s: s.name)


class Direction:
    """A direction of differentiation: the derivative of each input symbol."""

    def __init__(self, key, seed):
        self.key = key  # short tag used in derived symbol names
        self.seed = seed  # input Symbol -> expression


class NameClash(ValueError):
    """Two spec-derived inputs would get the same name in generated code."""


class Tape:
    def __init__(self):
        self.order = []  # [Symbol] in definition order
        self.defs = {}  # Symbol -> expr
        self.inputs = set()
        self.names = set()
        self._memo = {}  # (Symbol, key) -> expr
        self._hashcons = {}  # expr -> Symbol
        self._functions = {}  # sin(u)/cos(u)/atan2 expr -> Symbol
        self.checks = {}  # Symbol -> (label, strict, kind)
        self.guards = {}  # Symbol -> [check Symbols that must pass before it is used]

    # ------------------------------------------------------------ definitions
    def input(self, name):
        s = sp.Symbol(name, real=True)
        if name in self.names:
            raise NameClash(name)
        self.names.add(name)
        self.inputs.add(s)
        return s

    def reserve(self, names):
        """Names the generated code uses otherwise (function arguments)."""
        self.names.update(names)

    def fresh(self, hint):
        name, k = hint, 1
        while name in self.names:
            k += 1
            name = f"{hint}_{k}"
        self.names.add(name)
        return sp.Symbol(name, real=True)

    def let(self, hint, expr):
        """Stages `expr` under a name; numbers and bare symbols are not staged."""
        expr = sp.sympify(expr)
        if self._functions:
            expr = expr.xreplace(self._functions)
        if expr.is_Number or expr.is_Symbol:
            return expr
        hit = self._hashcons.get(expr)
        if hit is not None:
            return hit
        s = self.fresh(hint)
        self.defs[s] = expr
        self.order.append(s)
        self._hashcons[expr] = s
        if isinstance(expr, (sp.sin, sp.cos, sp.atan2)):
            self._functions[expr] = s
        return s

    def guard(self, sym, check_sym):
        """`sym` may only be used after `check_sym`'s check passed (e.g. a
        division by a determinant that the check keeps away from zero)."""
        self.guards.setdefault(sym, []).append(check_sym)

    def check(self, sym, label, strict, kind="triangle"):
        """Marks `sym` as a discriminant that must be >= 0 (or > 0 if strict) at
        run time; `kind` is "triangle" (cannot assemble) or "singular"."""
        if sym.is_Number:
            if (sym < 0) or (strict and sym == 0):
                raise ValueError(f"{label}: never assembles")
            return
        old = self.checks.get(sym)
        self.checks[sym] = (label, strict or (old is not None and old[1]), kind)

    def sincos(self, hint, angle):
        """cos and sin of `angle`, both staged, so derivatives reuse them."""
        c = self.let(f"c_{hint}", sp.cos(angle))
        s = self.let(f"s_{hint}", sp.sin(angle))
        return c, s

    # ------------------------------------------------------------ derivatives
    def d(self, expr, direction):
        """Total derivative of `expr` along `direction`, staged."""
        expr = sp.sympify(expr)
        out = sp.Integer(0)
        for s in by_name(expr.free_symbols):
            ds = self.dsym(s, direction)
            if ds != 0:
                out += sp.diff(expr, s) * ds
        if self._functions:
            out = out.xreplace(self._functions)
        return out

    def dsym(self, s, direction):
        if s in self.inputs:
            return sp.sympify(direction.seed.get(s, 0))
        if s not in self.defs:
            return sp.Integer(0)  # a parameter, constant along every direction
        key = (s, direction.key)
        if key in self._memo:
            return self._memo[key]
        e = self.defs[s]
        if isinstance(e, sp.Pow) and e.exp == sp.Rational(1, 2):
            # d sqrt(u) = du / (2 sqrt(u)): reuse the staged root, no new sqrt,
            # and one staged reciprocal of it, so that higher derivatives need
            # no further division (see the next rule).
            val = self.d(e.base, direction) * self.let(f"rinv_{s.name}", 1 / s) / 2
        elif isinstance(e, sp.Pow) and e.exp == -1:
            # d(1/u) = -(1/u)^2 du: products of the staged reciprocal instead of
            # divisions by u^2, u^3.
            val = -s * s * self.d(e.base, direction)
        elif isinstance(e, sp.sin):
            val = self.let(f"cos_{s.name}", sp.cos(e.args[0])) * self.d(e.args[0], direction)
        elif isinstance(e, sp.cos):
            val = -self.let(f"sin_{s.name}", sp.sin(e.args[0])) * self.d(e.args[0], direction)
        else:
            val = self.d(e, direction)
        val = self.let(f"{direction.key}_{s.name}", val) if val != 0 else sp.Integer(0)
        self._memo[key] = val
        return val

    # ------------------------------------------------------------ extraction
    def closure(self, outputs):
        """The staged symbols that `outputs` need, in definition order."""
        need = set()
        stack = [s for e in outputs for s in sp.sympify(e).free_symbols]
        while stack:
            s = stack.pop()
            if s in need or s not in self.defs:
                continue
            need.add(s)
            stack.extend(self.defs[s].free_symbols)
        return [s for s in self.order if s in need]
