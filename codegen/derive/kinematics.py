"""Executes a solution order on the tape: poses of every body, positions of every point.

Owns the kinematics of Sections 3.1-3.2. Each body carries a pose
X = R(c, s) X0 + t (X0: the point at the reference configuration, R the
Rodrigues rotation of Eq. 2 about e = z, written with its cosine and sine so
that no inverse trigonometry is needed). Positions are in the vehicle frame
O1; ground-frame positions add the travel s_v along x0 (Eq. 6, i = 1).
Velocities and accelerations (Eqs. 4-7) come from the tape's chain rule along
the time direction: the recursion over the kinematic chain is exactly the
staging of each body's pose on its parent's.
"""

import math
from collections import Counter

import sympy as sp

from spec import SpecError
from topology import Dyad, PlaceByAngle, PlaceByPoints

F = sp.Float


def rodrigues_z(c, s):
    """Eq. 2 for e = (0, 0, 1): R = I + (1 - cos) e~^2 + sin e~, its planar block."""
    e = sp.Matrix([[0, -1, 0], [1, 0, 0], [0, 0, 0]])
    R = sp.eye(3) + (1 - c) * e * e + s * e
    return R[:2, :2]


class Pose:
    def __init__(self, c, s, tx, ty):
        self.c, self.s, self.tx, self.ty = c, s, tx, ty

    def apply(self, x0, y0):
        R = rodrigues_z(self.c, self.s)
        return (R[0, 0] * F(x0) + R[0, 1] * F(y0) + self.tx, R[1, 0] * F(x0) + R[1, 1] * F(y0) + self.ty)


def lower(name):
    return name.lower()


class Kinematics:
    """Symbolic poses and point positions from one solution order."""

    def __init__(self, tape, spec, steps, s_v, inputs):
        self.tape, self.spec = tape, spec
        self.s_v = s_v
        self.pos = {}  # point -> (x, y) in the vehicle frame
        self.poses = {}
        self.closures = []  # (point, body, (x, y) as carried by that body)
        self.dyads = []
        veh = spec.vehicle
        self.poses[veh] = Pose(sp.Integer(1), sp.Integer(0), sp.Integer(0), sp.Integer(0))
        for p in spec.body(veh).points:
            self.pos[p] = (F(spec.points[p][0]), F(spec.points[p][1]))
        for step in steps:
            if isinstance(step, Dyad):
                self._dyad(step, inputs)
            elif isinstance(step, PlaceByPoints):
                self._place_points(step)
            elif isinstance(step, PlaceByAngle):
                self._place_angle(step, inputs)

    # --------------------------------------------------------------- steps
    def _side_length2(self, side, known, joint):
        kind, name = side
        if kind == "cylinder":
            l = self.inputs_cyl[name]
            # Only l^2 enters the triangle: a negative length must not assemble.
            self.tape.check(l, self._label, strict=True)
            return l * l
        P, J = self.spec.points[known], self.spec.points[joint]
        return F((J[0] - P[0]) ** 2 + (J[1] - P[1]) ** 2)

    def _dyad(self, d, inputs):
        """Law of cosines on triangle P-J-K (Eqs. 9-13 in general form):
        J = P + alpha e + sigma beta R90 e, e = K - P,
        alpha = (a^2 + |e|^2 - b^2) / (2 |e|^2), beta = sqrt(a^2/|e|^2 - alpha^2).
        One division and one square root, no inverse trigonometry."""
        t = self.tape
        self.inputs_cyl = inputs
        self._label = d.label
        a2 = self._side_length2(d.side_a, d.p, d.joint)
        b2 = self._side_length2(d.side_b, d.k, d.joint)
        (px, py), (kx, ky) = self.pos[d.p], self.pos[d.k]
        h = f"{lower(d.joint)}"
        ex = t.let(f"ex_{h}", kx - px)
        ey = t.let(f"ey_{h}", ky - py)
        e2 = t.let(f"e2_{h}", ex * ex + ey * ey)
        inv_e2 = t.let(f"inv_e2_{h}", 1 / e2)
        alpha = t.let(f"alpha_{h}", (a2 + e2 - b2) * inv_e2 / 2)
        disc = t.let(f"disc_{h}", a2 * inv_e2 - alpha * alpha)
        t.check(disc, d.label, strict=True)
        beta = t.let(f"beta_{h}", sp.sqrt(disc))
        sb = beta if d.sigma > 0 else -beta
        jx = t.let(f"{h}_x", px + alpha * ex - sb * ey)
        jy = t.let(f"{h}_y", py + alpha * ey + sb * ex)
        self.pos[d.joint] = (jx, jy)
        # The transfer angle at P (Eqs. 9-13's gamma): from P->K to P->J, signed.
        self.dyads.append((d, sp.atan2(sb, alpha)))

    def _finish_body(self, body, pose, closures):
        t = self.tape
        self.poses[body] = pose
        for q in self.spec.body(body).points:
            x0, y0 = self.spec.points[q]
            x, y = pose.apply(x0, y0)
            if q in self.pos:
                if q in closures:
                    px, py = self.pos[q]
                    self.closures.append((q, body, [x - px, y - py]))
                continue
            self.pos[q] = (t.let(f"{lower(q)}_x", x), t.let(f"{lower(q)}_y", y))

    def _place_points(self, st):
        """A body from two known points P, J: cos and sin of its rotation from
        r = J - P against r0 at the reference (|r| = |r0|)."""
        t = self.tape
        P0, J0 = self.spec.points[st.p], self.spec.points[st.j]
        r0x, r0y = J0[0] - P0[0], J0[1] - P0[1]
        L2 = r0x * r0x + r0y * r0y
        (px, py), (jx, jy) = self.pos[st.p], self.pos[st.j]
        h = lower(st.body)
        rx = t.let(f"rx_{h}", jx - px)
        ry = t.let(f"ry_{h}", jy - py)
        if st.check_distance:
            # Both points came from elsewhere: the body's length |PJ| is a loop closure.
            self.closures.append((st.j, st.body, [sp.sqrt(rx * rx + ry * ry) - F(math.sqrt(L2))]))
        c = t.let(f"c_{h}", (rx * F(r0x) + ry * F(r0y)) / F(L2))
        s = t.let(f"s_{h}", (F(r0x) * ry - F(r0y) * rx) / F(L2))
        tx = t.let(f"tx_{h}", px - (c * F(P0[0]) - s * F(P0[1])))
        ty = t.let(f"ty_{h}", py - (s * F(P0[0]) + c * F(P0[1])))
        self._finish_body(st.body, Pose(c, s, tx, ty), st.closures)

    def _place_angle(self, st, inputs):
        """A body from a joint-space angle: the absolute angle of its line from->to."""
        t = self.tape
        jc = next(c for c in self.spec.joint_coords if c.name == st.coord)
        theta = inputs[jc.name]
        if jc.relative_to:
            theta = theta + inputs[jc.relative_to]
        psi0 = line_angle(self.spec, jc.base, jc.end)
        h = lower(st.body)
        c, s = t.sincos(h, theta - F(psi0))
        P0 = self.spec.points[jc.base]
        px, py = self.pos[jc.base]
        tx = t.let(f"tx_{h}", px - (c * F(P0[0]) - s * F(P0[1])))
        ty = t.let(f"ty_{h}", py - (s * F(P0[0]) + c * F(P0[1])))
        self._finish_body(st.body, Pose(c, s, tx, ty), st.closures)

    # --------------------------------------------------------------- outputs
    def ground(self, point):
        """Ground-frame position of a point (Eq. 6: the travel adds along x0)."""
        x, y = self.pos[point]
        return (x + self.s_v, y)

    def body_rotation(self, body):
        p = self.poses[body]
        return p.c, p.s

    def joint_angles(self):
        """theta_i of the joint space from the body rotations: the reference
        angle of each coordinate's line plus the rotation since the reference,
        atan2(s, c), continuous about the dig pose."""
        t = self.tape
        out = {}
        for jc in self.spec.joint_coords:
            if jc.kind != "angle":
                continue
            c, s = self.body_rotation(jc.body)
            psi0 = line_angle(self.spec, jc.base, jc.end)
            if jc.relative_to:
                base = next(x for x in self.spec.joint_coords if x.name == jc.relative_to)
                cb, sb = self.body_rotation(base.body)
                psib = line_angle(self.spec, base.base, base.end)
                rel = t.let(f"rot_{lower(jc.name)}", sp.atan2(s * cb - c * sb, c * cb + s * sb))
                out[jc.name] = t.let(lower(jc.name), F(snap(psi0 - psib)) + rel)
            else:
                out[jc.name] = t.let(lower(jc.name), F(psi0) + t.let(f"rot_{lower(jc.name)}", sp.atan2(s, c)))
        return out


def snap(x, eps=1e-14):
    """A constant angle that is zero but for rounding (the difference of two
    equal reference angles) is written as 0, not as 5.55e-17."""
    return 0.0 if abs(x) < eps else x


def line_angle(spec, a, b):
    (x0, y0), (x1, y1) = spec.points[a], spec.points[b]
    return math.atan2(y1 - y0, x1 - x0)


def evaluate(tape, exprs, subs):
    """Numeric values of `exprs` for numeric input values `subs` (Symbol -> float)."""
    vals = dict(subs)
    for s in tape.closure(exprs):
        vals[s] = float(tape.defs[s].xreplace({k: sp.Float(v) for k, v in vals.items() if k in tape.defs[s].free_symbols}))
    return [float(sp.sympify(e).xreplace({k: sp.Float(v) for k, v in vals.items()})) for e in exprs]


def closure_residuals(kin, subs_list):
    """Largest mismatch (m) over the unenforced loop closures, per point."""
    worst = {}
    for q, body, residual in kin.closures:
        for subs in subs_list:
            try:
                v = evaluate(kin.tape, residual, subs)
            except (TypeError, ValueError):
                continue  # does not assemble there: not a closure question
            r = math.sqrt(sum(x * x for x in v))
            worst[(q, body)] = max(worst.get((q, body), 0.0), r)
    return worst


def require_closed(spec, kin, subs_list):
    for (q, body), r in sorted(closure_residuals(kin, subs_list).items()):
        if not r <= 1e-9:
            raise SpecError(spec.path, f"point.{q}",
                            f"loop cannot close: the point as carried by body '{body}' misses its solved "
                            f"position by {r:.3g} m when the drives move (over-constrained loop)")


# Grid points per cylinder for the stroke-box check (the ends included), and the
# finer grid over the other cylinders before a stroke end is declared unreachable.
STROKE_GRID = 7
STROKE_GRID_FINE = 61


def grid(lo, hi, n):
    """n points from lo to hi, both ends exact."""
    return [lo] + [lo + (hi - lo) * k / (n - 1) for k in range(1, n - 1)] + [hi]


def product(grids):
    points = [[]]
    for g in grids:
        points = [p + [x] for p in points for x in g]
    return points


def first_failing_triangle(tape, cones, subs):
    """The label of the first triangle of Phi_k2 that does not assemble at the drive
    lengths `subs`, or None. `cones` pairs each check with the staged symbols it
    needs (tape.closure), in solution order, so a triangle that depends on an
    unassembled one is never evaluated."""
    vals = dict(subs)
    for c, cone in cones:
        try:
            for s in cone:
                if s not in vals:
                    e = tape.defs[s]
                    vals[s] = float(e.xreplace({k: sp.Float(v) for k, v in vals.items() if k in e.free_symbols}))
            v = vals[c] if c in vals else float(c.xreplace({k: sp.Float(x) for k, x in vals.items()}))
        except (TypeError, ValueError, ZeroDivisionError):
            return tape.checks[c][0]
        label, strict, _ = tape.checks[c]
        if not (v > 0 if strict else v >= 0):
            return label
    return None


def stroke_box(spec, tape, checks, s_v, cyl_syms):
    """Does Phi_k2 assemble over the whole box of cylinder strokes?

    A STROKE_GRID^n grid over the drive cylinders' strokes is solved numerically
    (s_v does not enter the loop). A stroke end at which the linkage assembles for
    no length of the other cylinders (on the finer STROKE_GRID_FINE grid) is a spec
    error: the cylinder can never get there. Other failures (corners of the box
    that no real machine reaches either) are returned as warnings ("ENTRY: REASON",
    the caller adds the file); at run time those states return NoAssembly."""
    names = list(cyl_syms)
    strokes = [spec.cylinder(n).stroke for n in names]
    cones = [(c, tape.closure([c])) for c in checks]

    def failing(p):
        subs = {s_v: 0.0, **{cyl_syms[n]: x for n, x in zip(names, p)}}
        return first_failing_triangle(tape, cones, subs)

    points = product([grid(lo, hi, STROKE_GRID) for lo, hi in strokes])
    fails = [(p, lab) for p, lab in ((p, failing(p)) for p in points) if lab is not None]
    failed = {tuple(p) for p, _ in fails}
    for i, n in enumerate(names):
        for end, which in ((strokes[i][0], "min"), (strokes[i][1], "max")):
            if not all(tuple(p) in failed for p in points if p[i] == end):
                continue
            fine = [grid(lo, hi, STROKE_GRID_FINE) if k != i else [end] for k, (lo, hi) in enumerate(strokes)]
            labels = [failing(p) for p in product(fine)]
            if any(lab is None for lab in labels):
                continue  # assembles between the coarse grid's points
            counts = Counter(labels)
            tri = ", ".join(f"{lab} at {k}" for lab, k in sorted(counts.items(), key=lambda x: (-x[1], x[0])))
            others = ", ".join(f"{m} {list(strokes[k])}" for k, m in enumerate(names) if k != i)
            raise SpecError(spec.path, f"cylinder.{n}",
                            f"the stroke's {which} end {end:.6g} m never assembles: at none of {len(labels)} "
                            f"lengths of {others} (failing triangles: {tri}); shorten the stroke or fix the "
                            f"geometry")
    if not fails:
        return []
    p, label = fails[0]
    at = ", ".join(f"l_{n} = {x:.6g} m" for n, x in zip(names, p))
    return [f"cylinder strokes: the linkage does not assemble over the whole stroke box: "
            f"{len(fails)} of {len(points)} grid points fail, first triangle {label} at {at}; "
            f"there the generated code returns NoAssembly"]
