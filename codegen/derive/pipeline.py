"""The derivation pipeline: a validated spec to the IR's functions.

Owns the catalogue of generated functions (Phi_k2, point and body kinematics,
tip pose, drive-from-joint, and per variant 1D..4D, Phi_d1, Phi_d2 with its
Jacobian, energies), built stage by stage on one tape.
"""

import random

import sympy as sp

import base
import dynamics
import ir
import kinematics
import spec as specmod
import topology
from tape import Direction, Tape

GENERATOR_VERSION = "0.1.0"

V2, V3, M3 = ["vec", 2], ["vec", 3], ["mat", 3, 3]


def named(n):
    return ["named", n]


def ref(t):
    return ["ref", t]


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

    # ------------------------------------------------------------ functions
    def functions(self):
        spec, t = self.spec, self.tape
        fns = []
        th_names = [c.name for c in spec.joint_coords]
        dm = ref(named("DriveMotion"))
        jm = ref(named("JointMotion"))

        # Phi_k2 (Eq. 14): joint motion from drive motion, chain rule over the stages.
        f = ir.Function(t, "phi_k2", "Phi_k2 (Eqs. 9-14): joint-space motion (s_v, theta2, theta3) with first "
                        "and second time derivatives from the drive-space motion (s_v, l_lift, l_tilt).",
                        [["motion", dm]], named("JointMotion"))
        self.bind_drive(f, "motion")
        ang = [self.k2_angles[n] for n in th_names[1:]]
        angd = [self.d(a) for a in ang]
        angdd = [self.d(a) for a in angd]
        f.value = ["struct", "JointMotion", [["q", ["vec", [self.s_v] + ang]],
                                             ["qd", ["vec", [self.drive_d[0]] + angd]],
                                             ["qdd", ["vec", [self.drive_dd[0]] + angdd]]]]
        fns.append(f)

        # Body states from the drive motion: every body's rotation, rate, acceleration.
        f = ir.Function(t, "phi_k2_bodies", "Every body's pose, absolute rotation from the reference "
                        "configuration, angular velocity and acceleration (Eqs. 4-5), from the drive-space motion.",
                        [["motion", dm]], named("BodyStates"))
        self.bind_drive(f, "motion")
        f.value = ["struct", "BodyStates", [[b.name.lower(), self.body_state(self.k2, b.name)] for b in spec.bodies]]
        fns.append(f)

        # Transfer angles (Eqs. 9-13): every triangle's angle at its known pivot.
        f = ir.Function(t, "transfer_angles", "The transfer angle of every triangle of Phi_k2 (Eqs. 9-13): the signed "
                        "angle at its pivot P from P->K to P->J, as (angle, rate, acceleration), from the drive motion.",
                        [["motion", dm]], named("TransferAngles"))
        self.bind_drive(f, "motion")
        vals = []
        for d, g in self.k2.dyads:
            gd = self.d(g)
            vals.append([transfer_name(d), ["vec", [g, gd, self.d(gd)]]])
        f.value = ["struct", "TransferAngles", vals]
        fns.append(f)

        # Point positions from drive positions (loop closure, plots).
        f = ir.Function(t, "points", "Every named point in the ground frame O0 at drive position (s_v, l_lift, l_tilt).",
                        [["drive_q", ref(V3)]], named("Points"))
        self.bind_drive_pos(f, "drive_q")
        f.value = ["struct", "Points", [[p.lower(), ["vec", list(self.k2.ground(p))]] for p in spec.points]]
        fns.append(f)

        f = ir.Function(t, "poses", "Every body's pose X = R X0 + t at drive position (s_v, l_lift, l_tilt); "
                        "X0 are the spec's reference coordinates.", [["drive_q", ref(V3)]], named("Poses"))
        self.bind_drive_pos(f, "drive_q")
        f.value = ["struct", "Poses", [[b.name.lower(), pose_value(self.k2, b.name)] for b in spec.bodies]]
        fns.append(f)

        # Joint-space kinematics (Eqs. 4-7): every point's position, velocity, acceleration.
        f = ir.Function(t, "joint_kinematics", "Joint-space kinematics (Eqs. 4-7, Phi_k1): every body's state and "
                        "every named point's position, velocity and acceleration from (s_v, theta2, theta3) and rates.",
                        [["joint", jm]], named("Kinematics"))
        self.bind_joint(f, "joint")
        pts = []
        for p in spec.points:
            x, y = self.kj.ground(p)
            vx, vy = self.d(x), self.d(y)
            pts.append([p.lower(), ["struct", "PointState", [["pos", ["vec", [x, y]]], ["vel", ["vec", [vx, vy]]],
                                                             ["acc", ["vec", [self.d(vx), self.d(vy)]]]]]])
        f.value = ["struct", "Kinematics", [
            ["bodies", ["struct", "BodyStates", [[b.name.lower(), self.body_state(self.kj, b.name)] for b in spec.bodies]]],
            ["points", ["struct", "PointStates", pts]]]]
        fns.append(f)

        # Bucket tip pose with its Jacobian, for inverse kinematics (Section 5.1).
        f = ir.Function(t, "tip", "Bucket-tip pose (x, y, attitude) in O0 with rates, accelerations, the Jacobian "
                        "d(x, y, attitude)/d(s_v, theta2, theta3) and the bias J' q' (so acc = J q'' + bias).",
                        [["joint", jm]], named("TipState"))
        self.bind_joint(f, "joint")
        f.value = self.tip_value()
        fns.append(f)

        # Drive motion from joint motion (the inverse map, for planning).
        f = ir.Function(t, "drive_from_joint", "Drive-space motion (s_v, l_lift, l_tilt) and rates from the joint "
                        "motion: the cylinder pin-to-pin lengths and their exact derivatives.",
                        [["joint", jm]], named("DriveMotion"))
        self.bind_joint(f, "joint")
        js = self.joint_space()
        lens = js.cylinder_lengths()
        ld = [self.d(x) for x in lens]
        f.value = ["struct", "DriveMotion", [["q", ["vec", [self.s_v] + lens]], ["qd", ["vec", [self.qd[0]] + ld]],
                                             ["qdd", ["vec", [self.qdd[0]] + [self.d(x) for x in ld]]]]]
        fns.append(f)
        return fns

    def estimator_function(self, name, doc, ret):
        """A function of Phi_d2's arguments: params, drive motion, cylinder forces, phi_R, phi0."""
        dm = ref(named("DriveMotion"))
        f = ir.Function(self.tape, name, doc, [["params", ref(named("Params"))], ["motion", dm], ["forces", ref(V2)],
                                               ["phi_r", ["f64"]], ["phi0", ["f64"]]], named(ret))
        self.bind_params(f)
        self.bind_drive(f, "motion")
        for i, s in enumerate(self.forces):
            f.bind(s, "forces", i)
        f.bind(self.phi0, "phi0")
        f.bind(self.phi_r, "phi_r")
        self.alias_joint_from_drive(f)
        return f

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

    def variant_functions(self, v):
        spec, t = self.spec, self.tape
        js = self.joint_space()
        var = dynamics.Variant(js, v)
        nb = len(spec.bodies)
        jm, dm = ref(named("JointMotion")), ref(named("DriveMotion"))
        p = ["params", ref(named("Params"))]
        out = []

        f = ir.Function(t, "d_matrices", "The matrices 1D, 2D, 3D (3x3) and 4D (3 x bodies) of Eq. 28 at joint "
                        "position q = (s_v, theta2, theta3) on ground pitch phi0.",
                        [p, ["q_joint", ref(V3)], ["phi0", ["f64"]]], named("DMatrices"))
        self.bind_params(f)
        for i, x in enumerate(self.q):
            f.bind(x, "q_joint", i)
        f.bind(self.phi0, "phi0")
        flat = lambda m: [m[i][j] for i in range(len(m)) for j in range(len(m[0]))]
        f.value = ["struct", "DMatrices", [["d1", ["mat", 3, 3, flat(var.d1)]], ["d2", ["mat", 3, 3, flat(var.d2)]],
                                           ["d3", ["mat", 3, 3, flat(var.d3)]],
                                           ["d4", ["mat", 3, nb, flat(var.d4_matrix())]]]]
        out.append(f)

        qf = var.q_expr()
        f = ir.Function(t, "phi_d1_joint", "Q = (F1, tau2, tau3) of Eq. 28 from the joint-space motion.",
                        [p, ["joint", jm], ["phi0", ["f64"]]], V3)
        self.bind_params(f)
        self.bind_joint(f, "joint")
        f.bind(self.phi0, "phi0")
        f.value = ["vec", qf]
        out.append(f)

        f = ir.Function(t, "phi_d1", "Phi_d1 (Eq. 33): Q = (F1, tau2, tau3) from the drive-space motion.",
                        [p, ["motion", dm], ["phi0", ["f64"]]], V3)
        self.bind_params(f)
        self.bind_drive(f, "motion")
        f.bind(self.phi0, "phi0")
        self.alias_joint_from_drive(f)
        f.value = ["vec", qf]
        out.append(f)

        lens = js.cylinder_lengths()
        est = var.estimate(qf, lens, self.forces, self.phi_r)
        estimate = ["struct", "Estimate", [["f_vehicle", ["f64", est[0]]], ["f_buck_x0", ["f64", est[1]]],
                                           ["f_buck_y0", ["f64", est[2]]], ["m_buck3", ["f64", est[3]]]]]
        f = self.estimator_function(
            "phi_d2", "Phi_d2 (Eq. 42): F_vehicle, F_buck (x0, y0) and the bucket moment 3M_buck about the bucket "
            "pin, from the drive-space motion, the cylinder forces (F_lift, F_tilt; positive extends), the load "
            "direction phi_R and the ground pitch phi0.", "Estimate")
        f.value = estimate
        out.append(f)

        # The estimate's Jacobian w.r.t. its measured inputs, by forward-mode
        # chain rule over the same stages (for uncertainty propagation).
        f = self.estimator_function(
            "phi_d2_jacobian", "Phi_d2 (Eq. 42) and its Jacobian d(F_vehicle, F_buck,x0, F_buck,y0, 3M_buck)/d(s_v, "
            "l_lift, l_tilt, their rates, their accelerations, F_lift, F_tilt, phi0), 4 x 12, derived symbolically "
            "by the chain rule.", "EstimateJacobian")
        dirs = self.input_directions()
        jac = [t.d(e, dx) for e in est for dx in dirs]
        f.value = ["struct", "EstimateJacobian", [["estimate", estimate], ["jacobian", ["mat", 4, len(dirs), jac]]]]
        out.append(f)

        f = ir.Function(t, "energy", "The variant's kinetic energy (Eq. 23) and potential energy (Eq. 24) at the "
                        "joint-space motion.", [p, ["joint", jm], ["phi0", ["f64"]]], named("Energy"))
        self.bind_params(f)
        self.bind_joint(f, "joint")
        f.bind(self.phi0, "phi0")
        f.value = ["struct", "Energy", [["kinetic", ["f64", var.ek_expr]], ["potential", ["f64", var.ep_expr]]]]
        out.append(f)
        return out


    def regressor_functions(self):
        """The regressor Y (F_drive = Y pi without external load), its joint-space
        form Y_q (Q = Y_q pi, Eq. 28) and the base regressor of the cylinder
        forces, with the base parameters' record for the IR."""
        spec, t = self.spec, self.tape
        js = self.joint_space()
        reg = dynamics.Regressor(js, spec.gravity)
        p = len(reg.names)
        dm, jm = ref(named("DriveMotion")), ref(named("JointMotion"))
        fns = []
        f = ir.Function(t, "regressor_joint", "The joint-space regressor Y_q (3 x 4 bodies): Q = (F1, tau2, tau3) of "
                        "Eq. 28 with every body's full energies is Y_q pi, pi the standard parameters (STANDARD_NAMES), "
                        "at the spec's gravity, from the joint-space motion on pitch phi0.",
                        [["joint", jm], ["phi0", ["f64"]]], ["mat", 3, p])
        self.bind_joint(f, "joint")
        f.bind(self.phi0, "phi0")
        f.value = ["mat", 3, p, reg.joint_matrix()]
        fns.append(f)
        rows = reg.drive(js.cylinder_lengths())
        f = ir.Function(t, "regressor", "The regressor Y (3 x 4 bodies): (F_vehicle, F_lift, F_tilt) = Y pi with no "
                        "external load, pi the standard parameters (STANDARD_NAMES), at the spec's gravity, from the "
                        "drive-space motion on pitch phi0. An external load adds terms that do not depend on pi.",
                        [["motion", dm], ["phi0", ["f64"]]], ["mat", 3, p])
        self.bind_drive(f, "motion")
        f.bind(self.phi0, "phi0")
        self.alias_joint_from_drive(f)
        f.value = ["mat", 3, p, [e for r in rows for e in r]]
        fns.append(f)
        weights = [max(b.mass, 1e-9) for b in spec.bodies for _ in dynamics.STANDARD]
        kept, combos, unident = base.base_parameters(reg.names, base.sample_rows(self, reg), weights)
        order = sorted(range(len(kept)), key=lambda i: kept[i])
        kept = [kept[i] for i in order]
        combos = [combos[i][:1] + sorted(combos[i][1:]) for i in order]  # the kept one first
        f = ir.Function(t, "base_regressor", "The base regressor of the cylinder forces (2 x BASE_NAMES): (F_lift, "
                        "F_tilt) = Y_b pi_b with no external load, pi_b = BASE_MAP pi the base parameters, at the "
                        "spec's gravity, from the drive-space motion on pitch phi0.",
                        [["motion", dm], ["phi0", ["f64"]]], ["mat", 2, len(kept)])
        self.bind_drive(f, "motion")
        f.bind(self.phi0, "phi0")
        self.alias_joint_from_drive(f)
        f.value = ["mat", 2, len(kept), [rows[r][k] for r in (1, 2) for k in kept]]
        fns.append(f)
        record = {
            "standard": [{"name": n, "body": b.name, "kind": k} for (b, k), n in
                         zip([(b, k) for b in spec.bodies for k in dynamics.STANDARD], reg.names)],
            "samples": base.SAMPLES,
            "base": [{"name": reg.names[j], "combination": [[reg.names[c], ir.num(v)] for c, v in combo]}
                     for j, combo in zip(kept, combos)],
            "unidentifiable": [reg.names[c] for c in sorted(unident)],
        }
        return fns, record


def transfer_name(d):
    return "gamma_" + d.label.replace("-", "_").lower()


def structs(spec, k2):
    # Spec notes are free text and stay in the spec: docs name identifiers only.
    pts = [{"name": p.lower(), "ty": V2, "doc": f"point {p}"} for p in spec.points]
    bodies_state = [{"name": b.name.lower(), "ty": named("BodyState"), "doc": f"body {b.name}"} for b in spec.bodies]
    bodies_pose = [{"name": b.name.lower(), "ty": named("Pose"), "doc": f"body {b.name}"} for b in spec.bodies]
    pstates = [{"name": p.lower(), "ty": named("PointState"), "doc": f"point {p}"} for p in spec.points]
    return [
        {"name": "Points", "doc": "Every named point in the ground frame O0, m.", "fields": pts},
        {"name": "Poses", "doc": "Every body's pose.", "fields": bodies_pose},
        {"name": "BodyStates", "doc": "Every body's state.", "fields": bodies_state},
        {"name": "PointStates", "doc": "Every named point's position, velocity, acceleration.", "fields": pstates},
        {"name": "TransferAngles", "doc": "Transfer angles of Phi_k2's triangles (angle rad, rate rad/s, "
                                          "acceleration rad/s^2); the name lists the triangle P_J_K.",
         "fields": [{"name": transfer_name(d), "ty": V3, "doc": f"triangle {d.label}, angle at {d.p}"} for d, _ in k2.dyads]},
        {"name": "Kinematics", "doc": "Joint-space kinematics of every body and point (Eqs. 4-7).",
         "fields": [{"name": "bodies", "ty": named("BodyStates"), "doc": "bodies"},
                    {"name": "points", "ty": named("PointStates"), "doc": "points"}]},
    ]


def derive(spec, spec_hash, use_cse=True):
    d = Derivation(spec)
    linkage_fns = d.functions()
    variants = []
    for v in spec.variants:
        variants.append({"name": v.name, "title": v.title, "functions": d.variant_functions(v)})
    reg_fns, inertial = d.regressor_functions()
    linkage_fns += reg_fns
    out = {
        "ir_version": ir.IR_VERSION,
        "generator_version": GENERATOR_VERSION,
        "spec_hash": spec_hash,
        "linkage": spec.name,
        "title": spec.title,
        "bodies": [b.name for b in spec.bodies],
        "points": list(spec.points),
        "joint_coordinates": [c.name for c in spec.joint_coords],
        "drive_coordinates": spec.drive,
        "params": [{"name": n, "value": ir.num(v), "doc": doc} for n, v, doc in d.param_list],
        "structs": structs(spec, d.k2),
        "inertial": inertial,
        "functions": [f.build(use_cse) for f in linkage_fns],
        "variants": [{"name": v["name"], "title": v["title"], "functions": [f.build(use_cse) for f in v["functions"]]}
                     for v in variants],
    }
    return out, d.warnings


