#!/usr/bin/env python3
"""linkgen's symbolic derivation: linkage spec (TOML) -> IR (JSON).

Stages, in the paper's order (one module each under codegen/derive/):
  spec.py        read and validate the spec (before SymPy is imported)
  pipeline.py    stage order; derivation.py the tape, catalogue.py + regressor.py the generated functions
  topology.py    closed-loop solution order from the topology (Section 3.2)
  kinematics.py  poses and points, Rodrigues rotation (Eqs. 2-14)
  tape.py        staged chain-rule derivatives (velocities, accelerations, Jacobians)
  dynamics.py    energies, Lagrange matrices, Newton-Euler mapping (Eqs. 17-42)
  ir.py          CSE and the IR the Rust emitter reads
Usage: derive.py SPEC --out IR.json --hash HEX
       derive.py SPEC --check   (the spec, topology, loop-closure and stroke-box
                                 checks only: no dynamics, no IR; for fast tests)
Exit status 2 with "error: FILE: ENTRY: REASON" on a bad spec.
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "derive"))

import spec as specmod  # noqa: E402  (tomllib only: bad specs fail fast, before SymPy loads)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec")
    ap.add_argument("--out")
    ap.add_argument("--check", action="store_true",
                    help="run every check that can reject the spec (names, numbers, topology, loop closure, "
                         "stroke box) and stop before the dynamics; writes no IR")
    ap.add_argument("--hash", default="")
    ap.add_argument("--name", default=None, help="expected linkage name (the spec file's stem)")
    ap.add_argument("--no-cse", action="store_true")
    a = ap.parse_args(argv)
    if not a.check and not a.out:
        ap.error("--out is required unless --check is given")
    try:
        spec = specmod.load(a.spec)
        if a.name is not None and spec.name != a.name:
            raise specmod.SpecError(a.spec, "name", f"the linkage name '{spec.name}' must equal the file name "
                                                    f"'{a.name}' (it names the generated module)")
        import pipeline  # SymPy is imported only for a valid spec
        from tape import NameClash

        try:
            if a.check:
                # The kinematic stages run in Derivation's constructor; every spec
                # error is raised there or before.
                warnings = pipeline.Derivation(spec).warnings
            else:
                out, warnings = pipeline.derive(spec, a.hash, use_cse=not a.no_cse)
        except NameClash as clash:
            raise specmod.SpecError(a.spec, "names", f"two spec names give the same generated name '{clash}' "
                                                     "(e.g. a cylinder 'lift' and one 'lift_d'); rename one") from None
    except specmod.SpecError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for w in warnings:
        print(f"warning: {a.spec}: {w}", file=sys.stderr)
    if a.check:
        return 0
    tmp = a.out + ".tmp"
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(dump(out))
    os.replace(tmp, a.out)
    return 0


def dump(out):
    """Line-oriented JSON: one statement per line, so IR diffs read in review."""
    j = lambda v: json.dumps(v, separators=(",", ":"), ensure_ascii=True)

    def fn(f, ind):
        head = {k: v for k, v in f.items() if k != "body"}
        body = (",\n" + ind + "  ").join(j(s) for s in f["body"])
        return ind + j(head)[:-1] + ',"body":[\n' + ind + "  " + body + "\n" + ind + "]}"

    lines = ["{"]
    keys = [k for k in out if k not in ("functions", "variants")]
    for k in keys:
        lines.append(f"{j(k)}:{j(out[k])},")
    lines.append('"functions":[')
    lines.append(",\n".join(fn(f, "  ") for f in out["functions"]))
    lines.append('],"variants":[')
    vs = []
    for v in out["variants"]:
        vs.append("  " + j({"name": v["name"], "title": v["title"]})[:-1] + ',"functions":[\n'
                  + ",\n".join(fn(f, "    ") for f in v["functions"]) + "\n  ]}")
    lines.append(",\n".join(vs))
    lines.append("]}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
