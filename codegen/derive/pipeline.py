"""The derivation pipeline: a validated spec to the IR.

Owns the order of the stages and the IR's top level: a `Derivation` (the tape,
the kinematic stages and every spec check, derivation.py), then the catalogue
of generated functions (catalogue.py: the linkage's kinematics and each
variant's dynamics; regressor.py: the regressors and base parameters), the
parameters and the generated structs. derive.py calls `Derivation` alone for
`--check`, and `derive` for the IR.
"""

import catalogue
import ir
from catalogue import transfer_name
from derivation import Derivation  # noqa: F401  (derive.py --check builds it alone)
from regressor import regressor_functions

GENERATOR_VERSION = "0.1.0"

V2 = ir.vec(2)


def field(name, ty, doc, key=None):
    f = {"name": name, "ty": ty, "doc": doc}
    if key is not None:
        f["key"] = key  # the spec name, for the struct's by-name `get`
    return f


def structs(spec, k2):
    # Spec notes are free text and stay in the spec: docs name identifiers only.
    pts = [field(p.lower(), V2, f"point {p}", p) for p in spec.points]
    bodies_state = [field(b.name.lower(), ir.named("BodyState"), f"body {b.name}", b.name) for b in spec.bodies]
    bodies_pose = [field(b.name.lower(), ir.named("Pose"), f"body {b.name}", b.name) for b in spec.bodies]
    pstates = [field(p.lower(), ir.named("PointState"), f"point {p}", p) for p in spec.points]
    return [
        {"name": "Points", "doc": "Every named point in the ground frame O0, m.", "fields": pts},
        {"name": "Poses", "doc": "Every body's pose.", "fields": bodies_pose},
        {"name": "BodyStates", "doc": "Every body's state.", "fields": bodies_state},
        {"name": "PointStates", "doc": "Every named point's position, velocity, acceleration.", "fields": pstates},
        {"name": "TransferAngles", "doc": "Transfer angles of Phi_k2's triangles (angle rad, rate rad/s, "
                                          "acceleration rad/s^2); the name lists the triangle P_J_K.",
         "fields": [field(transfer_name(d), ir.vec(3), f"triangle {d.label}, angle at {d.p}") for d, _ in k2.dyads]},
        {"name": "Kinematics", "doc": "Joint-space kinematics of every body and point (Eqs. 4-7).",
         "fields": [field("bodies", ir.named("BodyStates"), "bodies"),
                    field("points", ir.named("PointStates"), "points")]},
    ]


def derive(spec, spec_hash, use_cse=True):
    d = Derivation(spec)
    linkage_fns = catalogue.linkage_functions(d)
    variants = []
    for v in spec.variants:
        variants.append({"name": v.name, "title": v.title, "functions": catalogue.variant_functions(d, v)})
    reg_fns, inertial = regressor_functions(d)
    linkage_fns += reg_fns
    kin_struct, kin_fn = shared_kinematics(d, variants)
    linkage_fns.append(kin_fn)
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
        "structs": structs(spec, d.k2) + [kin_struct],
        "inertial": inertial,
        "functions": [f.build(use_cse) for f in linkage_fns],
        "variants": [{"name": v["name"], "title": v["title"], "functions": [f.build(use_cse) for f in v["functions"]]}
                     for v in variants],
    }
    return out, d.warnings




# Every variant's drive-space estimators that get a `_kin` form on the shared pass.
ON_KINEMATICS = ("phi_d1", "phi_d2")
# Functions that get a `_kin` form reading the pass for what it holds and
# keeping the motion as an argument for the rest, without growing the pass.
# The Jacobian's own motion-only values (the drive-position partials of the
# kinematics up to third order) would take `DriveKinematics` from 77 fields
# and 773 operations to 278 fields and 3081 operations for the default
# loader, which every `phi_d2_kin` caller would pay; pass + Model F's Jacobian
# on it would still be 4287 operations against 3898 for the fused body.
ON_KINEMATICS_WITH_MOTION = ("phi_d2_jacobian",)


def shared_kinematics(d, variants):
    """The one kinematics pass per sample that every variant shares (the role
    of Pinocchio's `Data`): the fields of `DriveKinematics` are the union, over
    the variants' Phi_d1 and Phi_d2, of the motion-only values their dynamics
    read (poses as (c, s), points, Phi_k2's rates and accelerations, the
    kinematic Jacobians and their rates), in tape order. Each of those
    functions gets a `_kin` twin reading them from the struct, and so does
    Phi_d2's Jacobian, which also keeps the motion (ON_KINEMATICS_WITH_MOTION). Returns the
    struct's IR and `drive_kinematics`."""
    fields, checks = set(), set()
    for v in variants:
        for f in v["functions"]:
            if f.name in ON_KINEMATICS:
                read, chk = f.frontier()
                fields |= read
                checks |= chk
    rank = {s: i for i, s in enumerate(d.tape.order)}
    order = lambda s: (rank.get(s, -1), s.name)  # the drive inputs first
    fields = sorted(fields, key=order)
    for v in variants:
        extra = []
        for f in v["functions"]:
            if f.name in ON_KINEMATICS:
                doc = (f"{f.name} on the shared kinematics pass: the same value as `{f.name}` (to rounding), with "
                       "the drive chain's values (Eqs. 2-14, Phi_k2) read from `kin` = `drive_kinematics(motion)`.")
                extra.append(f.on_kinematics(f"{f.name}_kin", doc, fields, checks))
            elif f.name in ON_KINEMATICS_WITH_MOTION:
                doc = (f"{f.name} on the shared kinematics pass: the same value as `{f.name}` (to rounding), with "
                       "the drive chain's values (Eqs. 2-14, Phi_k2) that the pass holds read from `kin` = "
                       "`drive_kinematics(motion)`, and the Jacobian's own kinematic partials (the drive-position "
                       "derivatives of the poses, points and their rates and accelerations, through Eqs. 33-42) "
                       "from `motion`, which must be the pass's motion.")
                extra.append(f.on_kinematics_built(f"{f.name}_kin", doc, fields, checks))
        v["functions"] += extra
    struct = {"name": "DriveKinematics",
              "doc": "One kinematics pass over the drive motion, shared by every variant's `phi_d1_kin` and "
                     "`phi_d2_kin`: what their dynamics read from Phi_k2 (Eqs. 2-14) on (cos, sin) pairs. Field "
                     "names are the derivation's staged names (spec body and point names; `dt_` a time "
                     "derivative, `c_`/`s_` a rotation's cosine/sine).",
              # Keyed by its own name: `get(name)` for by-name checks and tools.
              "fields": [pipeline_field(s.name, ir.F64, kin_field_doc(s.name), s.name) for s in fields]}
    f = ir.Function(d.tape, "drive_kinematics", "The shared kinematics pass (Eqs. 2-14, Phi_k2 on (cos, sin) "
                    "pairs): every value of the drive chain that a variant's `phi_d1_kin` or `phi_d2_kin` reads, "
                    "from the drive motion; fails with the triangle that cannot close.",
                    [["motion", ir.ref(ir.named("DriveMotion"))]], ir.named("DriveKinematics"))
    d.bind_drive(f, "motion")
    d.alias_joint_from_drive(f)
    f.value = ["struct", "DriveKinematics", [[s.name, ["f64", s]] for s in fields]]
    f.extra_roots = sorted(checks, key=order)
    return struct, f


pipeline_field = field


def kin_field_doc(name):
    """A field's doc from its staged name (tape.py and kinematics.py name
    every stage): derivative prefixes outside in, then the quantity."""
    import re
    words, rest = [], name
    while True:
        m = re.match(r"(dt|dq(\d+)|jw(\d+))_(.+)", rest)
        if not m:
            break
        if m.group(1) == "dt":
            words.append("d/dt of")
        elif m.group(2):
            words.append(f"d/dq{m.group(2)} of")
        else:
            words.append(f"d(rotation angle)/dq{m.group(3)} of")
        rest = m.group(4)
    rest = re.sub(r"_\d+$", "", rest)  # a second staging of the same quantity
    kinds = [(r"(\w+)_dd", "the acceleration of coordinate {} (Phi_k2, Eq. 14)"),
             (r"(\w+)_d", "the rate of coordinate {} (Phi_k2, Eq. 14)"),
             (r"c_(\w+)", "the cosine of body {}'s rotation (Rodrigues, Eq. 2)"),
             (r"s_(\w+)", "the sine of body {}'s rotation (Rodrigues, Eq. 2)"),
             (r"tx_(\w+)", "body {}'s translation, x0 (Eq. 2)"),
             (r"ty_(\w+)", "body {}'s translation, y0 (Eq. 2)"),
             (r"omega_(\w+)", "body {}'s angular velocity, c s' - s c' (Eq. 4)"),
             (r"len_(\w+)", "cylinder {}'s pin-to-pin length"),
             (r"(\w+)_x", "point {}'s x0 coordinate (Eqs. 6-7)"),
             (r"(\w+)_y", "point {}'s y0 coordinate (Eqs. 6-7)")]
    what = f"body {rest}" if words and words[-1].startswith("d(rotation") else f"the staged value {rest}"
    for pat, text in kinds:
        m = re.fullmatch(pat, rest)
        if m:
            what = text.format(m.group(1).upper() if "point" in text else m.group(1))
            break
    qs = " (q0, q1, q2: the joint coordinates in spec order)" if "/dq" in " ".join(words) else ""
    return f"`{name}`: {' '.join(words + [what])}{qs}."
