"""Base inertial parameters: the identifiable combinations of the standard ones.

Owns Gautier's numeric base-parameter method on the generated regressor. The
cylinder rows of Y (F_cyl = A^-1 (Q_theta2, Q_theta3), A invertible wherever
the linkage assembles) have the null space of the joint-space rows 2-3 of Y_q,
so Y_q is evaluated at seeded random samples of the stroke box (positions
through Phi_k2, random rates, accelerations and ground pitch) and stacked. A
QR with column pivoting of the stacked matrix keeps, one at a time, the
column with the largest residual among those still independent of the kept
ones (each column weighted by its body's spec mass, so a heavy body's
parameter is kept and a light body's folded into it). Every other column is
a fixed combination of the kept ones: W_2 = W_1 beta, so the base parameters
are pi_b = pi_1 + beta pi_2 and Y_cyl pi = Y_1 pi_b. Standard library and
SymPy only (no numpy).
"""

import math
import random

import sympy as sp

# A column is independent if its residual after projection on the kept columns
# exceeds REL_TOL of its own norm; between GAP_TOL and REL_TOL the numeric rank
# would be ambiguous and the derivation refuses to guess.
REL_TOL = 1e-7
GAP_TOL = 1e-11
SAMPLES = 40
SIG_DIGITS = 10


def compile_numeric(tape, outputs, inputs):
    """A Python function of the `inputs` values (list) returning the `outputs`
    values, from the tape's staged definitions (one line per staged symbol)."""
    need = tape.closure(outputs)
    names = {s: f"a{i}" for i, s in enumerate(inputs)}
    names.update({s: f"v{i}" for i, s in enumerate(need)})
    ren = {s: sp.Symbol(n) for s, n in names.items()}
    lines = ["def f(x):", "    " + ", ".join(names[s] for s in inputs) + (", = x" if len(inputs) == 1 else " = x")]
    for s in need:
        lines.append(f"    {names[s]} = {sp.pycode(tape.defs[s].xreplace(ren))}")
    lines.append("    return [" + ", ".join(sp.pycode(sp.sympify(e).xreplace(ren)) for e in outputs) + "]")
    env = {"math": math}
    exec("\n".join(lines), env)  # noqa: S102  (our own printed tape, no spec text)
    return env["f"]


def sample_rows(d, reg, n=SAMPLES, seed=2023):
    """The stacked joint-space cylinder rows (Q_theta2, Q_theta3) of Y_q at n
    seeded samples; a sample whose linkage does not assemble is redrawn."""
    spec = d.spec
    angles = [d.k2_angles[c.name] for c in spec.joint_coords[1:]]
    k2 = compile_numeric(d.tape, angles, d.l)
    ymat = reg.joint_matrix()
    p = len(reg.names)
    rows_y = ymat[p:]  # rows 2 and 3
    inputs = d.q + d.qd + d.qdd + [d.phi0]
    yf = compile_numeric(d.tape, rows_y, inputs)
    rnd = random.Random(seed)
    strokes = [spec.cylinder(c).stroke for c in spec.drive[1:]]
    out, tries = [], 0
    while len(out) < 2 * n:
        tries += 1
        if tries > 50 * n:
            raise ValueError("base parameters: the linkage assembles at too few random points of the stroke box")
        ls = [rnd.uniform(lo, hi) for lo, hi in strokes]
        try:
            th = k2(ls)
            vals = [rnd.uniform(-1, 1)] + th + [rnd.uniform(-1, 1) for _ in range(6)] + [rnd.uniform(-0.2, 0.2)]
            y = yf(vals)
        except (ValueError, ZeroDivisionError):
            continue
        if not all(math.isfinite(v) for v in y):
            continue
        out.append(y[:p])
        out.append(y[p:])
    return out


def base_parameters(names, rows, weights):
    """QR with column pivoting of the stacked rows (Householder, modified so
    that only still-independent columns compete). Returns (kept, combos, zero):
    kept standard-parameter indices in pivot order, combos[i] the list of
    (index, coefficient) with pi_b,i = pi_kept[i] + sum coefficient * pi_index,
    and the indices of parameters that no force depends on."""
    m, p = len(rows), len(names)
    a = [[rows[r][c] * weights[c] for c in range(p)] for r in range(m)]
    norm0 = [math.sqrt(sum(a[r][c] ** 2 for r in range(m))) for c in range(p)]
    zero = [c for c in range(p) if norm0[c] == 0.0]
    free = [c for c in range(p) if norm0[c] > 0.0]
    kept, k = [], 0
    while True:
        res = {c: math.sqrt(sum(a[r][c] ** 2 for r in range(k, m))) / norm0[c] for c in free}
        ambiguous = [names[c] for c, v in res.items() if GAP_TOL < v <= REL_TOL]
        if ambiguous:
            raise ValueError(f"base parameters: numeric rank ambiguous for {', '.join(ambiguous)} "
                             f"(residual between {GAP_TOL:g} and {REL_TOL:g} of the column)")
        cand = [c for c, v in res.items() if v > REL_TOL]
        if not cand or k == m:
            break
        j = max(cand, key=lambda c: (res[c] * norm0[c], -c))
        kept.append(j)
        free.remove(j)
        # Householder reflection zeroing column j below row k.
        x = [a[r][j] for r in range(k, m)]
        alpha = -math.copysign(math.sqrt(sum(v * v for v in x)), x[0])
        v = x[:]
        v[0] -= alpha
        vn = sum(t * t for t in v)
        for c in range(p):
            dot = sum(v[r - k] * a[r][c] for r in range(k, m))
            f = 2 * dot / vn
            for r in range(k, m):
                a[r][c] -= f * v[r - k]
        k += 1
    # beta: R11 beta = R12 (upper triangular in pivot order), in weighted units.
    rk = len(kept)
    combos = []
    betas = [[0.0] * len(free) for _ in range(rk)]
    for jf, c in enumerate(free):
        for i in reversed(range(rk)):
            s = a[i][c] - sum(a[i][kept[l]] * betas[l][jf] for l in range(i + 1, rk))
            betas[i][jf] = s / a[i][kept[i]]
    for i, j in enumerate(kept):
        combo = [(j, 1.0)]
        for jf, c in enumerate(free):
            b = betas[i][jf]
            if abs(b) < 1e-9:
                continue  # dimensionless in weighted units: a structural zero
            # a = W diag(w): a_c = sum a_j beta_w gives W_c = sum W_j beta_w w_j / w_c.
            combo.append((c, round_sig(b * weights[j] / weights[c])))
        combos.append(combo)
    return kept, combos, zero + free_unused(free, combos)


def free_unused(free, combos):
    used = {c for combo in combos for c, _ in combo}
    return [c for c in free if c not in used]


def round_sig(x, digits=SIG_DIGITS):
    if x == 0:
        return 0.0
    return float(f"{x:.{digits - 1}e}")
