"""Lagrange matrices in joint space and the Newton-Euler mapping to drive space.

Owns Section 4: the energies of each body (Eqs. 20-27) as a variant's
assumptions select them, the Lagrange equations (Eqs. 17-19) collected into
Q = 1D q'' + 2D (q'^2) + 3D (s'th2', s'th3', th2'th3') + 4D (m_i g) (Eq. 28),
and the mapping of the cylinder forces and the bucket force to Q (Eqs. 33-41),
solved for F_vehicle, F_buck and the bucket moment (Eq. 42).
"""

import sympy as sp

from kinematics import F, lower

PAIRS = [(0, 1), (0, 2), (1, 2)]  # the paper's order of 3D's columns (Eq. 28)


class JointSpace:
    """Joint-space derivatives shared by every variant of one linkage."""

    def __init__(self, tape, spec, kin, q, qd, qdd, params, phi0, dt):
        self.tape, self.spec, self.kin = tape, spec, kin
        self.q, self.qd, self.qdd = q, qd, qdd
        self.params, self.phi0, self.dt = params, phi0, dt
        self.dirs = [tape_direction(tape, f"dq{i}", {q[i]: 1}) for i in range(3)]
        self.c0, self.s0 = tape.sincos("phi0", phi0)
        self._com = {}

    def com(self, body):
        """Ground-frame centre of mass of `body` (Eq. 21: l~_O0Mj in the O0 frame)."""
        if body not in self._com:
            t, pose = self.tape, self.kin.poses[body]
            cx, cy = self.params[f"com_{body}_x"], self.params[f"com_{body}_y"]
            x = t.let(f"comx_{lower(body)}", pose.c * cx - pose.s * cy + pose.tx + self.q[0])
            y = t.let(f"comy_{lower(body)}", pose.s * cx + pose.c * cy + pose.ty)
            self._com[body] = (x, y)
        return self._com[body]

    def jac(self, expr):
        return [self.tape.d(expr, d) for d in self.dirs]

    def rot_jac(self, body):
        """d(phi_body)/dq_i = c ds/dq_i - s dc/dq_i for the rotation (c, s)."""
        pose = self.kin.poses[body]
        return [pose.c * self.tape.d(pose.s, d) - pose.s * self.tape.d(pose.c, d) for d in self.dirs]

    def point_jac(self, point):
        x, y = self.kin.ground(point)
        return self.jac(x), self.jac(y)

    def height(self, body):
        """Height of the centre of mass in the Earth frame (Eq. 22, rotation by phi0)."""
        x, y = self.com(body)
        return self.tape.let(f"h_{lower(body)}", x * self.s0 + y * self.c0)

    def cylinder_lengths(self):
        t = self.tape
        out = []
        for cn in self.spec.drive[1:]:
            c = self.spec.cylinder(cn)
            (x0, y0), (x1, y1) = self.kin.pos[c.base], self.kin.pos[c.end]
            dx, dy = t.let(f"dx_{cn}", x1 - x0), t.let(f"dy_{cn}", y1 - y0)
            out.append(t.let(f"len_{cn}", sp.sqrt(dx * dx + dy * dy)))
        return out


def tape_direction(tape, key, seed):
    from tape import Direction
    return Direction(key, seed)


class Variant:
    """One variant's Lagrangian: its energies and the matrices 1D..4D."""

    def __init__(self, js, variant):
        self.js, self.v = js, variant
        t, spec = js.tape, js.spec
        vn = variant.name
        coord_names = [c.name for c in spec.joint_coords]
        self.keep = [c in variant.inertia_coordinates for c in coord_names]
        qd = js.qd
        # Kinetic energy, Eq. 20: 1/2 v^T m v + 1/2 w^T I w per body; a body
        # "as a plane translation" moves with one point and has no rotation (Eqs. 26-27).
        ek = sp.Integer(0)
        for b in spec.bodies:
            how = variant.kinetic.get(b.name)
            if how is None:
                continue
            m = js.params[f"m_{b.name}"]
            if how == "full":
                x, y = js.com(b.name)
                jx, jy = js.jac(x), js.jac(y)
                jw = [t.let(f"jw{i}_{lower(b.name)}", e) for i, e in enumerate(js.rot_jac(b.name))]
                izz = js.params[f"izz_{b.name}"]
            else:
                jx, jy = js.point_jac(how[1])
                jw, izz = [0, 0, 0], 0
            vx = sum(jx[i] * qd[i] for i in range(3))
            vy = sum(jy[i] * qd[i] for i in range(3))
            w = sum(jw[i] * qd[i] for i in range(3))
            ek += m * (vx * vx + vy * vy) / 2 + izz * w * w / 2
        ek = sp.expand(ek)
        # Eq. 23: E_k is a quadratic form in q'; its Hessian is the inertia matrix.
        self.M = [[None] * 3 for _ in range(3)]
        for i in range(3):
            for j in range(i, 3):
                mij = t.let(f"mass_{vn}_{i}{j}", sp.diff(ek, qd[i], qd[j]))
                self.M[i][j] = self.M[j][i] = mij
        self.ek_expr = sum(self.M[i][j] * qd[i] * qd[j] for i in range(3) for j in range(3)) / 2
        # dM_ij/dq_k, staged once each.
        dM = {}
        for i in range(3):
            for j in range(i, 3):
                for k in range(3):
                    v = t.d(self.M[i][j], js.dirs[k])
                    dM[(i, j, k)] = dM[(j, i, k)] = t.let(f"dmass_{vn}_{i}{j}_{k}", v) if v != 0 else 0
        # Eqs. 17-19 -> Eq. 28: Q_i = sum_j M_ij q''_j + sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) q'_j q'_k + dE_p/dq_i.
        self.d1 = [[self.M[i][j] if self.keep[j] else 0 for j in range(3)] for i in range(3)]
        self.d2 = [[(t.let(f"d2_{vn}_{i}{j}", dM[(i, j, j)] - dM[(j, j, i)] / 2) if self.keep[j] else 0)
                    for j in range(3)] for i in range(3)]
        self.d3 = [[(t.let(f"d3_{vn}_{i}{a}{b}", dM[(i, a, b)] + dM[(i, b, a)] - dM[(a, b, i)])
                     if self.keep[a] and self.keep[b] else 0) for (a, b) in PAIRS] for i in range(3)]
        # Gravity stays complete (paper-notes §6): 4D_ib = d h_b / dq_i, times m_b g.
        self.d4 = []
        self.ep_expr = sp.Integer(0)
        g = js.params["g"]
        for b in spec.bodies:
            if b.name in variant.potential:
                h = js.height(b.name)
                self.d4.append([t.let(f"d4_{i}_{lower(b.name)}", e) for i, e in enumerate(js.jac(h))])
                self.ep_expr += js.params[f"m_{b.name}"] * g * h
            else:
                self.d4.append([0, 0, 0])
        for i in range(3):
            for j in range(3):
                self.d1[i][j] = sp.sympify(self.d1[i][j])
                self.d2[i][j] = sp.sympify(self.d2[i][j])
                self.d3[i][j] = sp.sympify(self.d3[i][j])

    def d4_matrix(self):
        return [[sp.sympify(self.d4[b][i]) for b in range(len(self.d4))] for i in range(3)]

    def q_expr(self):
        """Eq. 28 evaluated: the non-conservative generalized force Q = Phi_d1."""
        js, t = self.js, self.js.tape
        qd, qdd = js.qd, js.qdd
        prods = [qd[a] * qd[b] for (a, b) in PAIRS]
        g = js.params["g"]
        out = []
        for i in range(3):
            e = sum(self.d1[i][j] * qdd[j] for j in range(3))
            e += sum(self.d2[i][j] * qd[j] * qd[j] for j in range(3))
            e += sum(self.d3[i][j] * prods[j] for j in range(3))
            e += sum(self.d4[b][i] * js.params[f"m_{body.name}"] * g for b, body in enumerate(js.spec.bodies))
            out.append(t.let(f"q{i}_{self.v.name}", e))
        return out

    def keeps_every_coordinate(self):
        return all(self.keep)

    def q_newton_euler(self, accel, gravity=True, tag="qne"):
        """Eq. 28's Q from the bodies' accelerations instead of 1D..3D, for a
        variant that keeps every inertia coordinate. The Lagrange equations
        (Eqs. 17-19) of E_k = sum 1/2 m |v|^2 + 1/2 izz w^2 with v = J q' and
        w = J_w q' are, term by term, Q_i = sum m a . J_i + izz alpha J_w,i
        (d/dt J_i = dv/dq_i), plus 4D's gravity. `accel(kind, name)` gives the
        ground-frame acceleration (ax, ay) of a body's centre of mass
        ("com"), of a point ("point"), or a body's angular acceleration
        ("alpha"), from whatever kinematics the caller composes with (Phi_k2's
        second time derivatives in drive space): no dM/dq is formed."""
        js, t, vn = self.js, self.js.tape, self.v.name
        g = js.params["g"]
        out = []
        for i in range(3):
            e = sp.Integer(0)
            for b in js.spec.bodies:
                how = self.v.kinetic.get(b.name)
                if how is None:
                    continue
                m = js.params[f"m_{b.name}"]
                if how == "full":
                    x, y = js.com(b.name)
                    ax, ay = accel("com", b.name)
                    jw = js.rot_jac(b.name)[i]
                    e += js.params[f"izz_{b.name}"] * accel("alpha", b.name) * t.let(f"jw{i}_{lower(b.name)}", jw)
                else:
                    x, y = js.kin.ground(how[1])
                    ax, ay = accel("point", how[1])
                e += m * (ax * t.d(x, js.dirs[i]) + ay * t.d(y, js.dirs[i]))
            if gravity:
                e += sum(self.d4[k][i] * js.params[f"m_{body.name}"] * g for k, body in enumerate(js.spec.bodies))
            out.append(t.let(f"{tag}{i}_{vn}", e))
        return out

    def estimate(self, q_force, lengths, forces, phi_r):
        """Eqs. 33-41 in general form. Virtual work maps each kept cylinder's
        force to joint space, tau = (dl/dq)^T F_cyl (paper-notes §7). The
        bucket force F (direction phi_R known) at an unknown point R adds
        Q_buck,i = F u.dr_O/dq_i + M_O dphi/dq_i, with O the bucket's pin and
        M_O = 3M_buck the moment about it; rows 2-3 give a 2x2 system in F and
        M_O (for the Z-bar its determinant is l_O2O3 sin(phi_R - theta2), Eq. 40),
        and row 1 gives F_vehicle = Q1 - F_buck,x0 (Eq. 41)."""
        js, t, spec, vn = self.js, self.js.tape, self.js.spec, self.v.name
        tau = [sp.Integer(0)] * 3
        for ci, cn in enumerate(spec.drive[1:]):
            if cn in self.v.cylinders:
                dl = js.jac(lengths[ci])
                tau = [tau[i] + forces[ci] * dl[i] for i in range(3)]
        resid = [t.let(f"qr{i}_{vn}", q_force[i] - tau[i]) for i in range(3)]
        bucket, origin = bucket_body(spec), bucket_origin(spec)
        ux, uy = t.sincos("phi_r", phi_r)
        jox, joy = js.point_jac(origin)
        jphi = js.rot_jac(bucket)
        a = [[t.let(f"a{i}0_est", ux * jox[i] + uy * joy[i]), t.let(f"a{i}1_est", jphi[i])] for i in range(3)]
        det = t.let("load_det", a[1][0] * a[2][1] - a[1][1] * a[2][0])
        # Scale of det without the direction u: |dr_O/dq2| |dphi/dq3| and
        # |dphi/dq2| |dr_O/dq3|. For the Z-bar det / scale = sin(phi_R - theta2),
        # so the check below is |sin(phi_R - theta2)| > 1e-6 (Eq. 40's premise).
        r2 = jox[1] * jox[1] + joy[1] * joy[1]
        r3 = jox[2] * jox[2] + joy[2] * joy[2]
        scale2 = r2 * a[2][1] * a[2][1] + a[1][1] * a[1][1] * r3
        sing = t.let("load_singular", det * det - F(1e-12) * scale2)
        t.check(sing, singular_label(spec), strict=True, kind="singular")
        inv = t.let("inv_load_det", 1 / det)
        t.guard(inv, sing)
        self._load = (a, inv, ux, uy)
        return self.load_solution(resid, vn)

    def load_solution(self, resid, tag):
        """Eqs. 40-42 given the residual Q - tau: (F_vehicle, F_buck,x0,
        F_buck,y0, 3M_buck), linear in `resid` (the 2x2 system's matrix
        depends on the positions and phi_R only), so the same map takes a
        derivative of the residual to the derivative of the estimate."""
        t = self.js.tape
        a, inv, ux, uy = self._load
        f_mag = t.let(f"f_buck_{tag}", (resid[1] * a[2][1] - resid[2] * a[1][1]) * inv)
        m_o = t.let(f"m_buck3_{tag}", (a[1][0] * resid[2] - a[2][0] * resid[1]) * inv)
        fx = t.let(f"f_buck_x0_{tag}", f_mag * ux)
        fy = t.let(f"f_buck_y0_{tag}", f_mag * uy)
        f_vehicle = t.let(f"f_vehicle_{tag}", resid[0] - (f_mag * a[0][0] + m_o * a[0][1]))
        return f_vehicle, fx, fy, m_o


def singular_label(spec):
    """Eq. 40's singular load direction in the spec's own names. When the first
    angle coordinate is a body's absolute angle about its pin on the vehicle,
    measured along a line that ends at the bucket's pin O, then O moves only
    with that coordinate, square to the line, and the determinant vanishes
    exactly when the load is parallel to the line. Otherwise the label says
    what fails without naming a line."""
    o, c = bucket_origin(spec), spec.joint_coords[1]
    pinned = any(at == c.base and {x, y} == {spec.vehicle, c.body} for (_, at, x, y) in spec.revolutes)
    if c.kind == "angle" and not c.relative_to and pinned and c.end == o and c.body in spec.bodies_of(o):
        return f"bucket force direction phi_R parallel to the line {c.base}-{o} of {c.name}"
    return "bucket force direction phi_R leaves the load equations singular (Eq. 40)"


def bucket_body(spec):
    return spec.bodies_of(spec.tip)[0]


def bucket_origin(spec):
    """The bucket's pin O: the `from` point of its angle coordinate, else its first revolute."""
    b = bucket_body(spec)
    for jc in spec.joint_coords:
        if jc.kind == "angle" and jc.body == b:
            return jc.base
    for (_, at, x, y) in spec.revolutes:
        if b in (x, y):
            return at
    return spec.tip


# ---------------------------------------------------------------- regressor
# The standard inertial parameters of one body, in its body frame: the ground
# frame O0 at the reference configuration, carried by the body (a body point
# X0 is at R X0 + t, so the frame's origin is the body point that sits at O0 at
# the reference configuration; for the vehicle it moves with s_v). m c_x and
# m c_y are the first moments, izz_o = Izz + m (c_x^2 + c_y^2) the moment of
# inertia about that origin (parallel-axis theorem).
STANDARD = ("m", "mx", "my", "izz_o")


def standard_names(spec):
    return [f"{k}_{lower(b.name)}" for b in spec.bodies for k in STANDARD]


class Regressor:
    """Eq. 28 with every body's full energies (Model F's assumptions), written
    linear in the standard parameters pi: Q = Y_q(q, q', q'', phi0) pi.

    Per body, with o the frame origin, w its angular velocity and R' = dR/dphi,
      E_k = 1/2 m |o'|^2 + w o'.(R' (m c)) + 1/2 izz_o w^2   (Eq. 20 about o),
      E_p = g (m h(o) + h(R (m c)))                            (Eq. 22),
    both linear in (m, m c_x, m c_y, izz_o). Each parameter's column is the
    Lagrange operator (Eqs. 17-19) of its coefficient energies,
      Y_q[i, k] = d/dt dE_k,k/dq'_i - dE_k,k/dq_i + dE_p,k/dq_i,
    taken symbolically on the tape (never by finite differences)."""

    def __init__(self, js, g):
        t, spec, qd = js.tape, js.spec, js.qd
        self.js = js
        self.names = standard_names(spec)
        self.joint = []  # per standard parameter: [Q_s_v, Q_theta2, Q_theta3]
        for b in spec.bodies:
            bn = lower(b.name)
            pose = js.kin.poses[b.name]
            ox, oy = pose.tx + js.q[0], pose.ty
            jx, jy = js.jac(ox), js.jac(oy)
            jw = [t.let(f"jw{i}_{bn}", e) for i, e in enumerate(js.rot_jac(b.name))]
            vx = sum(jx[i] * qd[i] for i in range(3))
            vy = sum(jy[i] * qd[i] for i in range(3))
            w = sum(jw[i] * qd[i] for i in range(3))
            m, mx, my, io = sp.symbols("pi_m pi_mx pi_my pi_io", real=True)  # never reach generated code
            rx, ry = -pose.s * mx - pose.c * my, pose.c * mx - pose.s * my
            ek = m * (vx * vx + vy * vy) / 2 + w * (vx * rx + vy * ry) + io * w * w / 2
            hx, hy = pose.c * mx - pose.s * my, pose.s * mx + pose.c * my
            ep = F(g) * (m * (ox * js.s0 + oy * js.c0) + hx * js.s0 + hy * js.c0)
            for k, p in zip(STANDARD, (m, mx, my, io)):
                tk = sp.expand(sp.diff(ek, p))
                vk = sp.expand(sp.diff(ep, p))
                col = []
                for i in range(3):
                    e = t.d(sp.diff(tk, qd[i]), js.dt) - t.d(tk, js.dirs[i]) + t.d(vk, js.dirs[i])
                    col.append(t.let(f"yq{i}_{k}_{bn}", e) if e != 0 else sp.Integer(0))
                self.joint.append(col)

    def joint_matrix(self):
        """Y_q, 3 x 4 n_bodies, row-major."""
        return [self.joint[k][i] for i in range(3) for k in range(len(self.joint))]

    def drive(self, lengths):
        """Y in drive space: (F_vehicle, F_cyl1, F_cyl2) = Y pi with no external
        load. Virtual work gives Q = (dl/dq)^T F_drive (s_v is both a drive and
        a joint coordinate), so the cylinder forces solve the 2x2 system of
        rows 2-3 and F_vehicle = Q_1 - sum_c dl_c/ds_v F_c."""
        js, t = self.js, self.js.tape
        a = [js.jac(l) for l in lengths]  # a[c][i] = d l_c / d q_i
        det = t.let("cyl_det", a[0][1] * a[1][2] - a[1][1] * a[0][2])
        scale = (a[0][1] ** 2 + a[0][2] ** 2) * (a[1][1] ** 2 + a[1][2] ** 2)
        sing = t.let("cyl_singular", det * det - F(1e-12) * scale)
        t.check(sing, "cylinder lengths do not determine the joint angles (singular dl/dq)", strict=True,
                kind="singular")
        inv = t.let("inv_cyl_det", 1 / det)
        t.guard(inv, sing)
        rows = [[], [], []]
        for k, (q0, q1, q2) in enumerate(self.joint):
            n = self.names[k]
            f1 = t.let(f"y1_{n}", (q1 * a[1][2] - q2 * a[1][1]) * inv) if (q1, q2) != (0, 0) else sp.Integer(0)
            f2 = t.let(f"y2_{n}", (a[0][1] * q2 - a[0][2] * q1) * inv) if (q1, q2) != (0, 0) else sp.Integer(0)
            f0 = q0 - a[0][0] * f1 - a[1][0] * f2
            rows[0].append(t.let(f"y0_{n}", f0) if f0 != 0 else sp.Integer(0))
            rows[1].append(f1)
            rows[2].append(f2)
        return rows
