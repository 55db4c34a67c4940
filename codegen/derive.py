#!/usr/bin/env python3
"""linkgen's symbolic derivation: canonical spec (JSON) -> IR (JSON).

The spec's TOML is read and checked by the Rust crate linkgen-spec, which
writes the canonical JSON this script reads (docs/canonical-spec.md).
Stages, in the paper's order (one module each under codegen/derive/):
  spec.py        load the canonical JSON (before SymPy is imported)
  pipeline.py    stage order; derivation.py the tape, catalogue.py + regressor.py the generated functions
  topology.py    closed-loop solution order from the topology (Section 3.2)
  kinematics.py  poses and points, Rodrigues rotation (Eqs. 2-14)
  tape.py        staged chain-rule derivatives (velocities, accelerations, Jacobians)
  dynamics.py    energies, Lagrange matrices, Newton-Euler mapping (Eqs. 17-42)
  ir.py          CSE and the IR the Rust emitter reads
Usage: derive.py SPEC.json --source SPEC.toml --out IR.json --hash HEX
       derive.py SPEC.json --source SPEC.toml --check   (the topology, loop-closure
                   and stroke-box checks only: no dynamics, no IR; for fast tests)
SPEC.json may be "-" (stdin). Exit status 2 with "error: FILE: ENTRY: REASON"
(FILE the --source TOML) on a spec the geometry rejects.
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "derive"))

import spec as specmod  # noqa: E402  (json only: loads before SymPy does)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", help="the canonical JSON written by linkgen-spec, or - for stdin")
    ap.add_argument("--source", default=None, help="the spec's TOML file, named in errors (default: SPEC)")
    ap.add_argument("--out")
    ap.add_argument("--check", action="store_true",
                    help="run every geometric check that can reject the spec (topology, loop closure, "
                         "stroke box) and stop before the dynamics; writes no IR")
    ap.add_argument("--hash", default="")
    ap.add_argument("--no-cse", action="store_true")
    a = ap.parse_args(argv)
    if not a.check and not a.out:
        ap.error("--out is required unless --check is given")
    try:
        source = a.source or a.spec
        spec = specmod.load(a.spec, source)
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
            raise specmod.SpecError(source, "names", f"two spec names give the same generated name '{clash}' "
                                                     "(e.g. a cylinder 'lift' and one 'lift_d'); rename one") from None
    except specmod.SpecError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for w in warnings:
        print(f"warning: {source}: {w}", file=sys.stderr)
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
