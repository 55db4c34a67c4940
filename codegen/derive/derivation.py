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
        """Joint inputs defined by Phi_k2 of the drive inputs (composition)."""
        for c, th in zip(self.spec.joint_coords[1:], self.th):
            a = self.k2_angles[c.name]
            f.alias(th, a)
            if with_rates:
                ad = self.d(a)
                f.alias(self.qd[self.th.index(th) + 1], ad)
                f.alias(self.qdd[self.th.index(th) + 1], self.d(ad))

    def input_directions(self):
        """One direction per measured input of Phi_d2, through Phi_k2: the
        joint inputs are seeded with the derivatives of their drive-space
        definitions, so the chain rule runs through the composition."""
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
                for k, (c, th) in enumerate(zip(self.spec.joint_coords[1:], self.th)):
                    a = self.k2_angles[c.name]
                    ad = self.d(a)
                    seed[th] = t.d(a, base)
                    seed[self.qd[k + 1]] = t.d(ad, base)
                    seed[self.qdd[k + 1]] = t.d(self.d(ad), base)
            dirs.append(Direction(f"j_{x.name}", seed))
        self._dirs = dirs
        return dirs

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
