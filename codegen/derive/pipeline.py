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


