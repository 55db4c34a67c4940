"""The catalogue of generated functions: the single list of what is emitted.

Owns every generated function's name, doc, arguments, return type and the
runtime trait method it implements (`runtime::Linkage` for the linkage's
kinematics, `runtime::Variant` for each variant's dynamics), with the value it
computes on the derivation's tape. The Rust emitter writes the trait impls
from these entries, so adding a generated function is one entry here plus its
trait method in src/runtime.rs. Docs name the spec's own coordinates and
cylinders.
"""

import dynamics
import ir
from derivation import pose_value
from ir import F64, linkage_method, lookup, named, ref, variant_method, vec

V2, V3 = vec(2), vec(3)


def transfer_name(d):
    return "gamma_" + d.label.replace("-", "_").lower()


def linkage_functions(d):
    """The linkage's kinematic functions (Sections 3.1-3.2), in emission order."""
    joint, drive = d.joint_names(), d.drive_names()
    dm, jm = ref(named("DriveMotion")), ref(named("JointMotion"))
    return [
        phi_k2(d, joint, drive, dm),
        phi_k2_bodies(d, dm),
        transfer_angles(d, dm),
        points(d, drive),
        poses(d, drive),
        joint_kinematics(d, joint, jm),
        tip(d, joint, jm),
        drive_from_joint(d, drive, jm),
    ]


def phi_k2(d, joint, drive, dm):
    """Phi_k2 (Eq. 14): joint motion from drive motion, chain rule over the stages."""
    f = ir.Function(d.tape, "phi_k2", f"Phi_k2 (Eqs. 9-14): joint-space motion ({joint}) with first and second "
                    f"time derivatives from the drive-space motion ({drive}).",
                    [["motion", dm]], named("JointMotion"), [linkage_method("phi_k2")])
    d.bind_drive(f, "motion")
    ang = [d.k2_angles[c.name] for c in d.spec.joint_coords[1:]]
    angd = [d.d(a) for a in ang]
    angdd = [d.d(a) for a in angd]
    f.value = ["struct", "JointMotion", [["q", ["vec", [d.s_v] + ang]],
                                         ["qd", ["vec", [d.drive_d[0]] + angd]],
                                         ["qdd", ["vec", [d.drive_dd[0]] + angdd]]]]
    return f


def phi_k2_bodies(d, dm):
    """Body states from the drive motion: every body's rotation, rate, acceleration."""
    f = ir.Function(d.tape, "phi_k2_bodies", "Every body's pose, absolute rotation from the reference "
                    "configuration, angular velocity and acceleration (Eqs. 4-5), from the drive-space motion.",
                    [["motion", dm]], named("BodyStates"),
                    [linkage_method("body_state", lookup("body", named("BodyState")))])
    d.bind_drive(f, "motion")
    f.value = ["struct", "BodyStates", [[b.name.lower(), d.body_state(d.k2, b.name)] for b in d.spec.bodies]]
    return f


def transfer_angles(d, dm):
    """Transfer angles (Eqs. 9-13): every triangle's angle at its known pivot."""
    f = ir.Function(d.tape, "transfer_angles", "The transfer angle of every triangle of Phi_k2 (Eqs. 9-13): the "
                    "signed angle at its pivot P from P->K to P->J, as (angle, rate, acceleration), from the drive "
                    "motion.", [["motion", dm]], named("TransferAngles"))
    d.bind_drive(f, "motion")
    vals = []
    for dy, g in d.k2.dyads:
        gd = d.d(g)
        vals.append([transfer_name(dy), ["vec", [g, gd, d.d(gd)]]])
    f.value = ["struct", "TransferAngles", vals]
    return f


def points(d, drive):
    """Point positions from drive positions (loop closure, plots)."""
    f = ir.Function(d.tape, "points", f"Every named point in the ground frame O0 at drive position ({drive}).",
                    [["drive_q", ref(V3)]], named("Points"), [linkage_method("point", lookup("name", V2))])
    d.bind_drive_pos(f, "drive_q")
    f.value = ["struct", "Points", [[p.lower(), ["vec", list(d.k2.ground(p))]] for p in d.spec.points]]
    return f


def poses(d, drive):
    f = ir.Function(d.tape, "poses", f"Every body's pose X = R X0 + t at drive position ({drive}); X0 are the "
                    "spec's reference coordinates.", [["drive_q", ref(V3)]], named("Poses"),
                    [linkage_method("pose", lookup("body", named("Pose")))])
    d.bind_drive_pos(f, "drive_q")
    f.value = ["struct", "Poses", [[b.name.lower(), pose_value(d.k2, b.name)] for b in d.spec.bodies]]
    return f


def joint_kinematics(d, joint, jm):
    """Joint-space kinematics (Eqs. 4-7): every point's position, velocity, acceleration."""
    spec = d.spec
    f = ir.Function(d.tape, "joint_kinematics", "Joint-space kinematics (Eqs. 4-7, Phi_k1): every body's state "
                    f"and every named point's position, velocity and acceleration from ({joint}) and rates.",
                    [["joint", jm]], named("Kinematics"),
                    [linkage_method("point_state", lookup("name", named("PointState"), ["points"]))])
    d.bind_joint(f, "joint")
    pts = []
    for p in spec.points:
        x, y = d.kj.ground(p)
        vx, vy = d.d(x), d.d(y)
        pts.append([p.lower(), ["struct", "PointState", [["pos", ["vec", [x, y]]], ["vel", ["vec", [vx, vy]]],
                                                         ["acc", ["vec", [d.d(vx), d.d(vy)]]]]]])
    f.value = ["struct", "Kinematics", [
        ["bodies", ["struct", "BodyStates", [[b.name.lower(), d.body_state(d.kj, b.name)] for b in spec.bodies]]],
        ["points", ["struct", "PointStates", pts]]]]
    return f


def tip(d, joint, jm):
    """Bucket tip pose with its Jacobian, for inverse kinematics (Section 5.1)."""
    f = ir.Function(d.tape, "tip", "Bucket-tip pose (x, y, attitude) in O0 with rates, accelerations, the "
                    f"Jacobian d(x, y, attitude)/d({joint}) and the bias J' q' (so acc = J q'' + bias).",
                    [["joint", jm]], named("TipState"), [linkage_method("tip")])
    d.bind_joint(f, "joint")
    f.value = d.tip_value()
    return f


def drive_from_joint(d, drive, jm):
    """Drive motion from joint motion (the inverse map, for planning)."""
    f = ir.Function(d.tape, "drive_from_joint", f"Drive-space motion ({drive}) and rates from the joint motion: "
                    "the cylinder pin-to-pin lengths and their exact derivatives.",
                    [["joint", jm]], named("DriveMotion"), [linkage_method("drive_from_joint")])
    d.bind_joint(f, "joint")
    lens = d.joint_space().cylinder_lengths()
    ld = [d.d(x) for x in lens]
    f.value = ["struct", "DriveMotion", [["q", ["vec", [d.s_v] + lens]], ["qd", ["vec", [d.qd[0]] + ld]],
                                         ["qdd", ["vec", [d.qdd[0]] + [d.d(x) for x in ld]]]]]
    return f


def variant_functions(d, v):
    """One variant's dynamics (Eqs. 17-42), in emission order."""
    var = dynamics.Variant(d.joint_space(), v)
    t, nb = d.tape, len(d.spec.bodies)
    joint, drive, forces = d.joint_names(), d.drive_names(), d.force_names()
    jm, dm = ref(named("JointMotion")), ref(named("DriveMotion"))
    p = ["params", ref(named("Params"))]
    out = []

    f = ir.Function(t, "d_matrices", f"The matrices 1D, 2D, 3D (3x3) and 4D (3 x bodies) of Eq. 28 at joint "
                    f"position q = ({joint}) on ground pitch phi0.",
                    [p, ["q_joint", ref(V3)], ["phi0", F64]], named("DMatrices"),
                    [variant_method("d1", ir.field("d1", ir.mat(3, 3)))])
    d.bind_params(f)
    for i, x in enumerate(d.q):
        f.bind(x, "q_joint", i)
    f.bind(d.phi0, "phi0")
    flat = lambda m: [m[i][j] for i in range(len(m)) for j in range(len(m[0]))]
    f.value = ["struct", "DMatrices", [["d1", ["mat", 3, 3, flat(var.d1)]], ["d2", ["mat", 3, 3, flat(var.d2)]],
                                       ["d3", ["mat", 3, 3, flat(var.d3)]],
                                       ["d4", ["mat", 3, nb, flat(var.d4_matrix())]]]]
    out.append(f)

    qf = var.q_expr()
    # On the drive-space path, a variant that keeps every inertia coordinate
    # takes Q from Phi_k2's accelerations (same Q, no dM/dq); the others keep
    # 1D..3D, whose dropped columns are their modelling assumption.
    qf_drive = var.q_newton_euler(d.drive_acceleration) if var.keeps_every_coordinate() else qf
    f = ir.Function(t, "phi_d1_joint", "Q = (F1, tau2, tau3) of Eq. 28 from the joint-space motion.",
                    [p, ["joint", jm], ["phi0", F64]], V3, [variant_method("phi_d1_joint")])
    d.bind_params(f)
    d.bind_joint(f, "joint")
    f.bind(d.phi0, "phi0")
    f.value = ["vec", qf]
    out.append(f)

    f = ir.Function(t, "phi_d1", "Phi_d1 (Eq. 33): Q = (F1, tau2, tau3) from the drive-space motion.",
                    [p, ["motion", dm], ["phi0", F64]], V3, [variant_method("phi_d1")])
    d.bind_params(f)
    d.bind_drive(f, "motion")
    f.bind(d.phi0, "phi0")
    d.alias_joint_from_drive(f)
    f.value = ["vec", qf_drive]
    out.append(f)

    est = var.estimate(qf_drive, d.joint_space().cylinder_lengths(), d.forces, d.phi_r)
    estimate = ["struct", "Estimate", [["f_vehicle", ["f64", est[0]]], ["f_buck_x0", ["f64", est[1]]],
                                       ["f_buck_y0", ["f64", est[2]]], ["m_buck3", ["f64", est[3]]]]]
    f = d.estimator_function(
        "phi_d2", "Phi_d2 (Eq. 42): F_vehicle, F_buck (x0, y0) and the bucket moment 3M_buck about the bucket "
        f"pin, from the drive-space motion, the cylinder forces ({forces}; positive extends), the load "
        "direction phi_R and the ground pitch phi0.", "Estimate", [variant_method("phi_d2")])
    f.value = estimate
    out.append(f)

    # The estimate's Jacobian w.r.t. its measured inputs (for uncertainty propagation).
    f = d.estimator_function(
        "phi_d2_jacobian", "Phi_d2 (Eq. 42) and its Jacobian d(F_vehicle, F_buck,x0, F_buck,y0, 3M_buck)/"
        f"d({drive}, their rates, their accelerations, {forces}, phi0), 4 x 12, derived symbolically "
        "by the chain rule.", "EstimateJacobian", [variant_method("phi_d2_jacobian")])
    dirs = d.input_directions()
    cols = [jacobian_column(d, var, est, dirs, k) for k in range(len(dirs))]
    jac = [cols[k][i] for i in range(len(est)) for k in range(len(dirs))]
    f.value = ["struct", "EstimateJacobian", [["estimate", estimate], ["jacobian", ["mat", 4, len(dirs), jac]]]]
    out.append(f)

    f = ir.Function(t, "energy", "The variant's kinetic energy (Eq. 23) and potential energy (Eq. 24) at the "
                    "joint-space motion.", [p, ["joint", jm], ["phi0", F64]], named("Energy"),
                    [variant_method("energy")])
    d.bind_params(f)
    d.bind_joint(f, "joint")
    f.bind(d.phi0, "phi0")
    f.value = ["struct", "Energy", [["kinetic", ["f64", var.ek_expr]], ["potential", ["f64", var.ep_expr]]]]
    out.append(f)
    return out


def jacobian_column(d, var, est, dirs, k):
    """Column k of Phi_d2's Jacobian (direction `dirs[k]`). A variant whose Q
    is Newton-Euler's (linear in the bodies' accelerations, which are linear
    in the drive accelerations and quadratic in the rates) gets its rate and
    acceleration columns from the identities of `acceleration_partial` through
    the linear load solution (Eqs. 40-42): Q's partial, then the 2x2 solve.
    Every other column is the forward-mode chain rule over the same stages."""
    n = len(d.drive)
    if var.keeps_every_coordinate() and n <= k < 3 * n:
        wrt, i = ("rate", k - n) if k < 2 * n else ("acc", k - 2 * n)
        dq = var.q_newton_euler(lambda kind, name: d.acceleration_partial(kind, name, dirs[i], wrt),
                                gravity=False, tag=f"jq_{wrt}{i}_")
        return var.load_solution(dq, f"{dirs[k].key}_{var.v.name}")
    return [d.tape.d(e, dirs[k]) for e in est]
