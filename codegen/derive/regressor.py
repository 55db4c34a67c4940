"""The regressor functions of the catalogue and the base parameters' record.

Owns the generated functions linear in the standard inertial parameters pi:
the joint-space regressor Y_q (Q = Y_q pi, Eq. 28), the drive-space regressor
Y and the base regressor Y_b of the cylinder forces, with the trait methods
they implement, and the IR's `inertial` record (standard parameters, the base
combinations found by base.py, the unidentifiable ones).
"""

import base
import dynamics
import ir
from ir import F64, linkage_method, named, ref, row_major_into


def regressor_functions(d):
    """The three regressor functions and the IR's `inertial` record."""
    spec, t = d.spec, d.tape
    js = d.joint_space()
    reg = dynamics.Regressor(js, spec.gravity)
    p = len(reg.names)
    forces = d.force_names()
    dm, jm = ref(named("DriveMotion")), ref(named("JointMotion"))
    fns = []
    f = ir.Function(t, "regressor_joint", "The joint-space regressor Y_q (3 x 4 bodies): Q = (F1, tau2, tau3) of "
                    "Eq. 28 with every body's full energies is Y_q pi, pi the standard parameters (STANDARD_NAMES), "
                    "at the spec's gravity, from the joint-space motion on pitch phi0.",
                    [["joint", jm], ["phi0", F64]], ir.mat(3, p))
    d.bind_joint(f, "joint")
    f.bind(d.phi0, "phi0")
    f.value = ["mat", 3, p, reg.joint_matrix()]
    fns.append(f)
    rows = reg.drive(js.cylinder_lengths())
    f = ir.Function(t, "regressor", f"The regressor Y (3 x 4 bodies): (F_vehicle, {forces}) = Y pi with no "
                    "external load, pi the standard parameters (STANDARD_NAMES), at the spec's gravity, from the "
                    "drive-space motion on pitch phi0. An external load adds terms that do not depend on pi.",
                    [["motion", dm], ["phi0", F64]], ir.mat(3, p),
                    [linkage_method("regressor_into", row_major_into("out"))])
    d.bind_drive(f, "motion")
    f.bind(d.phi0, "phi0")
    d.alias_joint_from_drive(f)
    f.value = ["mat", 3, p, [e for r in rows for e in r]]
    fns.append(f)
    weights = [max(b.mass, 1e-9) for b in spec.bodies for _ in dynamics.STANDARD]
    kept, combos, unident = base.base_parameters(reg.names, base.sample_rows(d, reg), weights)
    order = sorted(range(len(kept)), key=lambda i: kept[i])
    kept = [kept[i] for i in order]
    combos = [combos[i][:1] + sorted(combos[i][1:]) for i in order]  # the kept one first
    f = ir.Function(t, "base_regressor", f"The base regressor of the cylinder forces (2 x BASE_NAMES): ({forces}) "
                    "= Y_b pi_b with no external load, pi_b = BASE_MAP pi the base parameters, at the "
                    "spec's gravity, from the drive-space motion on pitch phi0.",
                    [["motion", dm], ["phi0", F64]], ir.mat(2, len(kept)),
                    [linkage_method("base_regressor_into", row_major_into("out"))])
    d.bind_drive(f, "motion")
    f.bind(d.phi0, "phi0")
    d.alias_joint_from_drive(f)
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
