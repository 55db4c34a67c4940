"""Loads the canonical JSON of a checked linkage spec (canonical_version 1).

The spec's TOML is read and checked by the Rust crate linkgen-spec, which
writes this JSON (docs/canonical-spec.md): every name, number, reference and
unit is already valid and every default is filled in. This module only turns
it into the derivation's data classes; keys it does not use are ignored. The
checks that need geometry (topology, loop closure, stroke box) raise SpecError
in topology.py and kinematics.py, naming the spec's TOML file, the entry and
the reason.
"""

import json
from dataclasses import dataclass, field

CANONICAL_VERSION = 1


class SpecError(Exception):
    """A spec that cannot be generated: file, entry and reason."""

    def __init__(self, path, entry, reason):
        super().__init__(f"{path}: {entry}: {reason}")
        self.path, self.entry, self.reason = path, entry, reason


@dataclass
class Body:
    name: str
    mass: float
    com: tuple
    izz: float
    points: list = field(default_factory=list)  # point names, spec order


@dataclass
class Cylinder:
    name: str
    base: str
    end: str
    stroke: tuple
    bore: float
    rod: float
    count: int


@dataclass
class JointCoord:
    name: str
    kind: str  # "travel" or "angle"
    body: str = None
    base: str = None
    end: str = None
    relative_to: str = None


@dataclass
class Variant:
    name: str
    title: str
    kinetic: dict  # body -> "full" | ("point_mass", point), sorted by body
    potential: list
    inertia_coordinates: list
    cylinders: list


@dataclass
class Spec:
    path: str  # the TOML file, for error messages
    name: str
    title: str
    gravity: float
    bodies: list
    points: dict  # name -> (x, y), spec order
    revolutes: list  # (name, point, body_a, body_b)
    vehicle: str
    axis: tuple
    cylinders: list
    tip: str
    bottom: str
    load_point: str
    drive: list  # ["travel joint name", cyl, cyl]
    joint_coords: list
    variants: list

    def body(self, name):
        return next(b for b in self.bodies if b.name == name)

    def cylinder(self, name):
        return next(c for c in self.cylinders if c.name == name)

    def bodies_of(self, point):
        return [b.name for b in self.bodies if point in b.points]


def load(json_path, source):
    """Reads the canonical JSON at `json_path` ("-": stdin); `source` is the
    TOML file it came from, named in every error."""
    try:
        if json_path == "-":
            import sys
            raw = json.load(sys.stdin)
        else:
            with open(json_path, encoding="utf-8") as f:
                raw = json.load(f)
    except (OSError, ValueError) as e:
        raise SpecError(source, "file", f"cannot read the canonical spec {json_path}: {e}") from None
    if raw.get("canonical_version") != CANONICAL_VERSION:
        raise SpecError(source, "file", f"canonical_version {raw.get('canonical_version')!r} is not "
                                        f"{CANONICAL_VERSION}: the derivation and linkgen-spec disagree")
    return from_canonical(source, raw)


def from_canonical(source, raw):
    bodies = [Body(b["name"], b["mass"], tuple(b["com"]), b["izz"]) for b in raw["body"]]
    points = {p["name"]: tuple(p["at"]) for p in raw["point"]}
    on = {p["name"]: p["on"] for p in raw["point"] if p.get("on") is not None}
    revolutes = [(j["name"], j["at"], j["bodies"][0], j["bodies"][1]) for j in raw["joint"] if j["kind"] == "revolute"]
    travel = next(j for j in raw["joint"] if j["kind"] == "prismatic")
    # A body carries its `on` points and the pins of its revolutes, in spec order.
    for b in bodies:
        b.points = [p for p in points if on.get(p) == b.name or any(r[1] == p and b.name in r[2:] for r in revolutes)]
    cylinders = [Cylinder(c["name"], c["from"], c["to"], tuple(c["stroke"]), c["bore"], c["rod"], c["count"])
                 for c in raw["cylinder"]]
    jcs = []
    for i, jc in enumerate(raw["coordinates"]["joint"]):
        if i == 0:
            jcs.append(JointCoord(jc["name"], "travel"))
        else:
            jcs.append(JointCoord(jc["name"], "angle", jc["body"], jc["from"], jc["to"], jc.get("relative_to")))
    variants = []
    for v in raw["variant"]:
        kin = {}
        for bn, how in sorted(v["kinetic"].items()):
            kin[bn] = "full" if how == "full" else ("point_mass", how["point_mass"])
        variants.append(Variant(v["name"], v["title"], kin, list(v["potential"]),
                                list(v["inertia_coordinates"]), list(v["cylinders"])))
    m = raw["markers"]
    return Spec(source, raw["name"], raw["title"], raw["gravity"], bodies, points, revolutes, travel["body"],
                tuple(travel["axis"]), cylinders, m["tip"], m["bottom"], m["load"], list(raw["coordinates"]["drive"]),
                jcs, variants)
