"""The derivation's shared state: one tape holding a validated spec's inputs
and kinematic stages.

Owns the symbols of drive space (Eq. 1), joint space (Section 3.1), the
parameters, phi0, phi_R and the cylinder forces; runs the kinematic stages
for Phi_k2 and the joint-space kinematics in its constructor, with every check
that can reject a spec (loop closure, stroke box), so `derive.py --check`
stops there; and the helpers the catalogue builds its functions with
(bindings of inputs to arguments, time derivatives, the body, tip and
joint-space values). The functions themselves are in catalogue.py and
regressor.py.
"""

import random

import sympy as sp

import dynamics
import ir
import kinematics
import topology
from tape import Direction, Tape


def pose_value(kin, body):
    p = kin.poses[body]
    return ["struct", "Pose", [["c", ["f64", p.c]], ["s", ["f64", p.s]], ["t", ["vec", [p.tx + kin.s_v, p.ty]]]]]


class Derivation:
    def __init__(self, spec):
        self.spec = spec
        t = self.tape = Tape()
        t.reserve(["motion", "joint", "params", "forces", "q_joint", "drive_q"])
        # Drive space (Eq. 1) inputs and their time derivatives.
        self.s_v = t.input("s_v")
        cyl = spec.drive[1:]
        self.l = [t.input(f"l_{c}") for c in cyl]
        self.drive = [self.s_v] + self.l
        self.drive_d = [t.input(f"{s.name}_d") for s in self.drive]
        self.drive_dd = [t.input(f"{s.name}_dd") for s in self.drive]
        # Joint space (Section 3.1): s_v shared, then the two angles.
        self.th = [t.input(c.name) for c in spec.joint_coords[1:]]
        self.q = [self.s_v] + self.th
        self.qd = [self.drive_d[0]] + [t.input(f"{s.name}_d") for s in self.th]
        self.qdd = [self.drive_dd[0]] + [t.input(f"{s.name}_dd") for s in self.th]
        seed = {}
        for x, xd, xdd in zip(self.drive + self.th, self.drive_d + self.qd[1:], self.drive_dd + self.qdd[1:]):
            seed[x], seed[xd] = xd, xdd
        self.dt = Direction("dt", seed)
        # Parameters (overridable at run time): mass properties and gravity.
        self.params = {}
        self.param_list = []
        for b in spec.bodies:
            for key, val, doc in ((f"m_{b.name}", b.mass, f"mass of {b.name}, kg"),
                                  (f"izz_{b.name}", b.izz, f"moment of inertia of {b.name} about its centre of mass, kg m^2"),
                                  (f"com_{b.name}_x", b.com[0], f"centre of mass of {b.name}, x0 at the reference configuration, m"),
                                  (f"com_{b.name}_y", b.com[1], f"centre of mass of {b.name}, y0 at the reference configuration, m")):
                self.params[key] = t.input(f"p_{key.lower()}")
                self.param_list.append((key.lower(), val, doc))
        self.params["g"] = t.input("p_g")
        self.param_list.append(("g", spec.gravity, "gravity, m/s^2"))
        self.phi0 = t.input("phi0")
        self.phi_r = t.input("phi_r")
        self.forces = [t.input(f"f_{c}") for c in cyl]
        # Drive-space kinematics first (Phi_k2), then joint-space.
        before = set(t.checks)
        self.k2 = kinematics.Kinematics(t, spec, topology.plan(spec, "drive"), self.s_v, dict(zip(cyl, self.l)))
        self.k2_checks = [c for c in t.order if c in t.checks and c not in before]
        self.k2_angles = self.k2.joint_angles()
        # rename: drive-space angles are outputs, joint-space angles are inputs
        self.kj = kinematics.Kinematics(t, spec, topology.plan(spec, "joint"), self.s_v,
                                        {c.name: s for c, s in zip(spec.joint_coords[1:], self.th)})
        self.check_closures()
        self.warnings = kinematics.stroke_box(spec, t, self.k2_checks, self.s_v, dict(zip(cyl, self.l)))

    # ------------------------------------------------------------ checks
    def check_closures(self):
        spec = self.spec
        rnd = random.Random(1)
        subs = []
        for _ in range(6):
            s = {self.s_v: 0.0}
            for sym, cn in zip(self.l, spec.drive[1:]):
                c = spec.cylinder(cn)
                s[sym] = rnd.uniform(*c.stroke)
            subs.append(s)
        kinematics.require_closed(spec, self.k2, subs)
        ref = {self.s_v: 0.0}
        for c, sym in zip(spec.joint_coords[1:], self.th):
            ref[sym] = kinematics.line_angle(spec, c.base, c.end) - (
                kinematics.line_angle(spec, next(x for x in spec.joint_coords if x.name == c.relative_to).base,
                                      next(x for x in spec.joint_coords if x.name == c.relative_to).end)
                if c.relative_to else 0.0)
        jsubs = [{k: v + (0.02 * rnd.uniform(-1, 1) if k is not self.s_v else 0.0) for k, v in ref.items()}
                 for _ in range(6)]
        kinematics.require_closed(spec, self.kj, jsubs)

    # ------------------------------------------------------------ helpers
    def d(self, e):
        return self.tape.d(e, self.dt)

    def bind_drive(self, f, arg):
        for i, (x, xd, xdd) in enumerate(zip(self.drive, self.drive_d, self.drive_dd)):
            f.bind(x, arg, "q", i)
            f.bind(xd, arg, "qd", i)
            f.bind(xdd, arg, "qdd", i)

    def bind_drive_pos(self, f, arg):
        for i, x in enumerate(self.drive):
            f.bind(x, arg, i)

    def bind_joint(self, f, arg):
        for i, (x, xd, xdd) in enumerate(zip(self.q, self.qd, self.qdd)):
            f.bind(x, arg, "q", i)
            f.bind(xd, arg, "qd", i)
            f.bind(xdd, arg, "qdd", i)

    def bind_params(self, f):
        for key, sym in self.params.items():
            f.bind(sym, "params", key.lower())

    def alias_joint_from_drive(self, f, with_rates=True):
        """Composes the joint-space dynamics with Phi_k2 on (cos, sin) pairs.

        Every staged pose (c, s, t) and point of the joint-plan kinematics,
        and its time derivatives, stands for the drive-plan value of the same
        body or point; the joint rates are the bodies' rotation rates
        omega = c s' - s c' (Eqs. 4-5; c^2 + s^2 = 1 holds by construction),
        and a cylinder's length is its input. So no joint angle is computed,
        no sin/cos of one is taken, and the drive chain is solved once."""
        for x, y in self.composition_pairs():
            f.alias(x, y)
        if with_rates:
            for k, _ in enumerate(self.th):
                w = self.joint_rate(k, self.dt)
                f.alias(self.qd[k + 1], w)
                f.alias(self.qdd[k + 1], self.d(w))

    def composition_pairs(self):
        """(joint-plan symbol, drive-plan value) for every staged pose part,
        point and cylinder length, and their first two time derivatives."""
        t, kj, k2 = self.tape, self.kj, self.k2
        prim = []
        for b in self.spec.bodies:
            pj, p2 = kj.poses[b.name], k2.poses[b.name]
            prim += [(pj.c, p2.c), (pj.s, p2.s), (pj.tx, p2.tx), (pj.ty, p2.ty)]
        prim += [(kj.pos[p][i], k2.pos[p][i]) for p in self.spec.points for i in range(2)]
        prim += list(zip(self.joint_space().cylinder_lengths(), self.l))
        pairs = []
        for x, y in prim:
            for _ in range(3):  # the value, its rate and its acceleration
                if x == y or x not in t.defs:
                    break
                pairs.append((x, y))
                x, y = t._memo.get((x, self.dt.key)), self.d(y)
                if x is None:
                    break
        return pairs

    def joint_rate(self, k, direction):
        """The rate of joint angle k along `direction` from the drive-plan
        rotations: c ds - s dc of its body (minus its reference body's for a
        relative angle). No atan2 and no division by c^2 + s^2."""
        jc = self.spec.joint_coords[k + 1]

        def rot_rate(body):
            c, s = self.k2.body_rotation(body)
            e = c * self.tape.d(s, direction) - s * self.tape.d(c, direction)
            return self.tape.let(f"omega_{body.lower()}" if direction is self.dt else
                                 f"{direction.key}_rot_{body.lower()}", e)

        w = rot_rate(jc.body)
        if jc.relative_to:
            base = next(x for x in self.spec.joint_coords if x.name == jc.relative_to)
            w = w - rot_rate(base.body)
        return w

    def drive_acceleration(self, kind, name):
        """Ground-frame accelerations from Phi_k2's second time derivatives
        (Eqs. 5, 7): a body's centre of mass ("com"), a point ("point"), or a
        body's angular acceleration ("alpha", d/dt of omega = c s' - s c')."""
        if kind == "alpha":
            return self.d(self.drive_omega(name))
        x, y = self.drive_position(kind, name)
        return self.d(self.d(x)), self.d(self.d(y))

    def drive_omega(self, body):
        """A body's angular velocity from Phi_k2's rotation, c s' - s c'."""
        c, s = self.k2.body_rotation(body)
        return self.tape.let(f"omega_{body.lower()}", c * self.d(s) - s * self.d(c))

    def drive_position(self, kind, name):
        """Ground-frame position of a body's centre of mass ("com") or of a point, from Phi_k2."""
        if kind == "com":
            pose = self.k2.poses[name]
            cx, cy = self.params[f"com_{name}_x"], self.params[f"com_{name}_y"]
            return (pose.c * cx - pose.s * cy + pose.tx + self.s_v,
                    pose.s * cx + pose.c * cy + pose.ty)
        return self.k2.ground(name)

    def acceleration_partial(self, kind, name, position_direction, wrt):
        """The partial derivative of `drive_acceleration(kind, name)` with
        respect to one drive rate (wrt "rate") or acceleration ("acc"), by the
        identities of a function x(q) of the drive positions: with x' = J q'
        and x'' = J q'' + q'^T H q',
          dx''/dq''_k = dx/dq_k   and   dx''/dq'_k = 2 dx'/dq_k,
        and for a rotation (whose rate is the gradient of its angle) the same
        with omega = c s' - s c' for x'. `position_direction` is the drive
        position q_k's direction. So a rate or acceleration column of the
        Jacobian costs a product with first derivatives the position columns
        share, instead of a forward pass through the second-order kinematics."""
        t = self.tape
        if kind == "alpha":
            if wrt == "acc":
                c, s = self.k2.body_rotation(name)
                return c * t.d(s, position_direction) - s * t.d(c, position_direction)
            return 2 * t.d(self.drive_omega(name), position_direction)
        xs = self.drive_position(kind, name)
        if wrt == "acc":
            return tuple(t.d(x, position_direction) for x in xs)
        return tuple(2 * t.d(self.d(x), position_direction) for x in xs)

    def input_directions(self):
        """One direction per measured input of Phi_d2, through Phi_k2: the
        joint inputs are seeded with the derivatives of their drive-space
        definitions (rotation rates of the (c, s) pairs), so the chain rule
        runs through the composition."""
        if hasattr(self, "_dirs"):
            return self._dirs
        t = self.tape
        inputs = self.drive + self.drive_d + self.drive_dd + self.forces + [self.phi0]
        drive_side = set(self.drive + self.drive_d + self.drive_dd)
        dirs = []
        for x in inputs:
            seed = {x: 1}
            if x in drive_side:
                base = Direction(f"b_{x.name}", {x: 1})
                for k, th in enumerate(self.th):
                    w = self.joint_rate(k, self.dt)
                    seed[th] = self.joint_rate(k, base)
                    seed[self.qd[k + 1]] = t.d(w, base)
                    seed[self.qdd[k + 1]] = t.d(self.d(w), base)
            dirs.append(Direction(f"j_{x.name}", seed))
            if x in drive_side:
                self.seed_composition(dirs[-1])
        self._dirs = dirs
        return dirs

    def seed_composition(self, direction):
        """On the drive path every staged joint-plan pose part, point and
        length (and their rates and accelerations) stands for its drive-plan
        value (`composition_pairs`), so its derivative along a drive input is
        the drive-plan value's: memoised as such, the chain rule does not run a
        second time through the joint plan's triangles."""
        t = self.tape
        for x, y in self.composition_pairs():
            key = (x, direction.key)
            if key not in t._memo:
                dy = t.d(y, direction)
                t._memo[key] = t.let(f"{direction.key}_{x.name}", dy) if dy != 0 else sp.Integer(0)

    def body_state(self, kin, body):
        c, s = kin.body_rotation(body)
        t = self.tape
        angle = sp.atan2(s, c) if not (c == 1 and s == 0) else sp.Integer(0)
        omega = c * self.d(s) - s * self.d(c)
        omega = t.let(f"omega_{body.lower()}", omega) if omega != 0 else sp.Integer(0)
        alpha = self.d(omega)
        return ["struct", "BodyState", [["pose", pose_value(kin, body)], ["angle", ["f64", angle]],
                                        ["omega", ["f64", omega]], ["alpha", ["f64", alpha]]]]

    def tip_value(self):
        spec, t, kin = self.spec, self.tape, self.kj
        x, y = kin.ground(spec.tip)
        bx, by = kin.ground(spec.bottom)
        psi0 = kinematics.line_angle(spec, spec.bottom, spec.tip)
        c, s = kin.body_rotation(dynamics.bucket_body(spec))
        att = t.let("attitude", sp.Float(psi0) + sp.atan2(s, c))
        pose = [x, y, att]
        vel = [self.d(e) for e in pose]
        acc = [self.d(e) for e in vel]
        js = self.joint_space()
        jac = [js.jac(e) for e in pose]
        bias = [acc[i] - sum(jac[i][k] * self.qdd[k] for k in range(3)) for i in range(3)]
        flat = [jac[i][k] for i in range(3) for k in range(3)]
        return ["struct", "TipState", [["pose", ["vec", pose]], ["vel", ["vec", vel]], ["acc", ["vec", acc]],
                                       ["jacobian", ["mat", 3, 3, flat]], ["bias", ["vec", bias]]]]

    def joint_space(self):
        if not hasattr(self, "_js"):
            self._js = dynamics.JointSpace(self.tape, self.spec, self.kj, self.q, self.qd, self.qdd,
                                           self.params, self.phi0, self.dt)
        return self._js

    # ------------------------------------------------------------ names for docs
    def joint_names(self):
        """The joint coordinates as the spec names them, e.g. "s_v, theta2, theta3"."""
        return ", ".join(c.name for c in self.spec.joint_coords)

    def drive_names(self):
        """The drive coordinates as the generated code names them, e.g. "s_v, l_lift, l_tilt"."""
        return ", ".join(s.name for s in self.drive)

    def force_names(self):
        """The cylinder forces, e.g. "F_lift, F_tilt"."""
        return ", ".join(f"F_{c}" for c in self.spec.drive[1:])

    def estimator_function(self, name, doc, ret, implements):
        """A function of Phi_d2's arguments: params, drive motion, cylinder forces, phi_R, phi0."""
        dm = ir.ref(ir.named("DriveMotion"))
        f = ir.Function(self.tape, name, doc, [["params", ir.ref(ir.named("Params"))], ["motion", dm],
                                               ["forces", ir.ref(ir.vec(2))], ["phi_r", ir.F64], ["phi0", ir.F64]],
                        ir.named(ret), implements)
        self.bind_params(f)
        self.bind_drive(f, "motion")
        for i, s in enumerate(self.forces):
            f.bind(s, "forces", i)
        f.bind(self.phi0, "phi0")
        f.bind(self.phi_r, "phi_r")
        self.alias_joint_from_drive(f)
        return f
