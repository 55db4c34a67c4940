"""Reads a linkage spec (TOML schema 1) with tomllib and validates it.

Owns every spec check that gates generation. A failure raises SpecError
naming the file, the entry and the reason; nothing of the spec's text
reaches generated code except validated identifiers and parsed numbers.
"""

import math
import re
import tomllib
from dataclasses import dataclass, field

RUST_KEYWORDS = {
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "union",
}
IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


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
    kinetic: dict  # body -> "full" | ("point_mass", point)
    potential: list
    inertia_coordinates: list
    cylinders: list


@dataclass
class Spec:
    path: str
    name: str
    title: str
    gravity: float
    bodies: list
    points: dict  # name -> (x, y), spec order
    point_notes: dict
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
    raw: dict

    def body(self, name):
        return next(b for b in self.bodies if b.name == name)

    def cylinder(self, name):
        return next(c for c in self.cylinders if c.name == name)

    def bodies_of(self, point):
        return [b.name for b in self.bodies if point in b.points]


def rust_ident(path, entry, name, what="name"):
    """A spec name that becomes (part of) a Rust identifier: validated here."""
    if not isinstance(name, str) or not IDENT.match(name):
        raise SpecError(path, entry, f"{what} {name!r} is not a valid identifier "
                                     "(letters, digits and '_', starting with a letter)")
    if name in RUST_KEYWORDS or name.lower() in RUST_KEYWORDS:
        raise SpecError(path, entry, f"{what} {name!r} is a Rust keyword")
    return name


def number(path, entry, value, what, positive=False, nonneg=False):
    if isinstance(value, bool):
        raise SpecError(path, entry, f"{what} must be a number (got {str(value).lower()})")
    if not isinstance(value, (int, float)):
        raise SpecError(path, entry, f"{what} must be a number (got {value!r})")
    value = float(value)
    if not math.isfinite(value):
        raise SpecError(path, entry, f"{what} must be finite (got {value!r})")
    if positive and not value > 0:
        raise SpecError(path, entry, f"{what} must be > 0 (got {value!r})")
    if nonneg and value < 0:
        raise SpecError(path, entry, f"{what} must be >= 0 (got {value!r})")
    return value


def vec2(path, entry, value, what):
    if not isinstance(value, list) or len(value) != 2:
        raise SpecError(path, entry, f"{what} must be [x, y] (got {value!r})")
    return (number(path, entry, value[0], what), number(path, entry, value[1], what))


def require(path, entry, table, key):
    if key not in table:
        raise SpecError(path, entry, f"missing '{key}'")
    return table[key]


def unique(path, kind, names):
    seen = {}
    for n in names:
        low = n.lower()
        if low in seen:
            raise SpecError(path, f"{kind}.{n}", f"duplicate {kind} name (clashes with '{seen[low]}' "
                                                 "once lower-cased for Rust)")
        seen[low] = n


# Every table's allowed keys (schema 1, docs/spec-schema.md): a typo such as
# `relativ_to` must fail, not silently change the model.
KEYS = {
    "top": {"schema", "name", "title", "gravity", "body", "point", "joint", "cylinder", "markers",
            "coordinates", "trajectory", "load", "payload", "variant",
            "comparison"},  # [comparison] is runtime data (variant roles): accepted, not derived
    "body": {"name", "paper_body", "mass", "com", "izz", "inertia", "note"},
    "point": {"name", "at", "on", "note"},
    "joint": {"name", "kind", "at", "bodies", "body", "axis", "note"},
    "cylinder": {"name", "from", "to", "stroke", "bore", "rod", "count", "note"},
    "markers": {"tip", "bottom", "load"},
    "coordinates": {"drive", "joint"},
    "coordinates.joint": {"name", "joint", "body", "from", "to", "relative_to"},
    "trajectory": {"zeta", "t_max", "attitude_peak"},
    "load": {"xi", "profile", "phi_r", "note"},
    "payload": {"com", "com_sd", "gyration", "note"},
    "variant": {"name", "title", "kinetic", "potential", "inertia_coordinates", "cylinders"},
}

# Names the generated functions use for their own arguments and inputs: a
# joint coordinate may not take them (it becomes an input of the same name).
RESERVED = {"motion", "joint", "params", "forces", "q_joint", "drive_q", "phi0", "phi_r", "g"}


def known_keys(path, entry, table, kind):
    if not isinstance(table, dict):
        raise SpecError(path, entry, f"expected a table, got {table!r}")
    unknown = sorted(set(table) - KEYS[kind])
    if unknown:
        raise SpecError(path, entry, f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                                     f"(allowed: {', '.join(sorted(KEYS[kind]))})")


def load(path):
    """Parses and validates the spec at `path`; raises SpecError."""
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except OSError as e:
        raise SpecError(path, "file", f"cannot read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(path, "file", f"invalid TOML: {e}") from None
    return validate(path, raw)


def validate(path, raw):
    known_keys(path, "file", raw, "top")
    if raw.get("schema") != 1:
        raise SpecError(path, "schema", f"unsupported schema {raw.get('schema')!r} (expected 1)")
    for key, kind in (("trajectory", "trajectory"), ("load", "load"), ("payload", "payload"),
                      ("markers", "markers"), ("coordinates", "coordinates")):
        if key in raw:
            known_keys(path, key, raw[key], kind)
    if "payload" in raw:
        # Read by the runtime's `weigh` only; checked here so a bad entry fails the build.
        pl = raw["payload"]
        vec2(path, "payload", require(path, "payload", pl, "com"), "com")
        number(path, "payload", require(path, "payload", pl, "com_sd"), "com_sd", nonneg=True)
        number(path, "payload", require(path, "payload", pl, "gyration"), "gyration", nonneg=True)
    name = rust_ident(path, "name", require(path, "name", raw, "name"))
    g = number(path, "gravity", raw.get("gravity", 9.81), "gravity", positive=True)

    bodies = []
    for i, b in enumerate(raw.get("body", [])):
        entry = f"body[{i}]"
        bname = rust_ident(path, entry, require(path, entry, b, "name"))
        entry = f"body.{bname}"
        known_keys(path, entry, b, "body")
        if "mass" not in b:
            raise SpecError(path, entry, "missing 'mass'")
        mass = number(path, entry, b["mass"], "mass", positive=True)
        izz = number(path, entry, require(path, entry, b, "izz"), "izz", nonneg=True)
        com = vec2(path, entry, require(path, entry, b, "com"), "com")
        if "inertia" in b:
            t = b["inertia"]
            if not (isinstance(t, list) and len(t) == 3 and all(isinstance(r, list) and len(r) == 3 for r in t)):
                raise SpecError(path, entry, "inertia must be a 3x3 array")
            vals = [[number(path, entry, v, "inertia") for v in r] for r in t]
            if any(abs(vals[r][c] - vals[c][r]) > 1e-9 * (1 + abs(vals[r][c])) for r in range(3) for c in range(3)):
                raise SpecError(path, entry, "inertia tensor must be symmetric")
            if abs(vals[2][2] - izz) > 1e-9 * (1 + izz):
                raise SpecError(path, entry, f"inertia[2][2] = {vals[2][2]} differs from izz = {izz}")
        bodies.append(Body(bname, mass, com, izz))
    if len(bodies) < 2:
        raise SpecError(path, "body", "need at least the vehicle and one more body")
    unique(path, "body", [b.name for b in bodies])
    body_names = [b.name for b in bodies]

    def known_body(entry, n):
        if n not in body_names:
            raise SpecError(path, entry, f"unknown body '{n}' (bodies: {', '.join(body_names)})")
        return n

    points, notes = {}, {}
    on = {}
    for i, p in enumerate(raw.get("point", [])):
        entry = f"point[{i}]"
        pname = rust_ident(path, entry, require(path, entry, p, "name"))
        entry = f"point.{pname}"
        known_keys(path, entry, p, "point")
        points[pname] = vec2(path, entry, require(path, entry, p, "at"), "at")
        notes[pname] = p.get("note", "")
        if "on" in p:
            on[pname] = known_body(entry, p["on"])
    unique(path, "point", list(points))

    def known_point(entry, n):
        if n not in points:
            raise SpecError(path, entry, f"unknown point '{n}'")
        return n

    revolutes, prismatic = [], []
    jnames = []
    for i, j in enumerate(raw.get("joint", [])):
        entry = f"joint[{i}]"
        jname = rust_ident(path, entry, require(path, entry, j, "name"))
        jnames.append(jname)
        entry = f"joint.{jname}"
        known_keys(path, entry, j, "joint")
        kind = require(path, entry, j, "kind")
        if kind == "revolute":
            at = known_point(entry, require(path, entry, j, "at"))
            bs = require(path, entry, j, "bodies")
            if not isinstance(bs, list) or len(bs) != 2:
                raise SpecError(path, entry, "bodies must list exactly two bodies")
            a, b = known_body(entry, bs[0]), known_body(entry, bs[1])
            if a == b:
                raise SpecError(path, entry, f"joint references itself: both ends are body '{a}'")
            revolutes.append((jname, at, a, b))
        elif kind == "prismatic":
            vb = known_body(entry, require(path, entry, j, "body"))
            axis = vec2(path, entry, j.get("axis", [1.0, 0.0]), "axis")
            if abs(axis[0] - 1.0) > 1e-12 or abs(axis[1]) > 1e-12:
                raise SpecError(path, entry, "axis must be [1, 0]: the ground frame's x0 is the travel direction")
            prismatic.append((jname, vb, axis))
        else:
            raise SpecError(path, entry, f"unknown joint kind {kind!r} (revolute or prismatic)")
    unique(path, "joint", jnames)
    if len(prismatic) != 1:
        raise SpecError(path, "joint", f"need exactly one prismatic joint (the vehicle's travel), found {len(prismatic)}")
    travel, vehicle, axis = prismatic[0]

    for b in bodies:
        b.points = [p for p in points if on.get(p) == b.name or any(r[1] == p and b.name in r[2:] for r in revolutes)]
    for p in points:
        if not any(p in b.points for b in bodies):
            raise SpecError(path, f"point.{p}", "point is attached to no body (give 'on' or put a revolute joint at it)")
        if p in on and any(r[1] == p for r in revolutes):
            rb = [r for r in revolutes if r[1] == p][0]
            if on[p] not in rb[2:]:
                raise SpecError(path, f"point.{p}", f"'on = {on[p]}' but the revolute at it joins {rb[2]} and {rb[3]}")

    cylinders = []
    for i, c in enumerate(raw.get("cylinder", [])):
        entry = f"cylinder[{i}]"
        cname = rust_ident(path, entry, require(path, entry, c, "name"))
        entry = f"cylinder.{cname}"
        known_keys(path, entry, c, "cylinder")
        base = known_point(entry, require(path, entry, c, "from"))
        end = known_point(entry, require(path, entry, c, "to"))
        if base == end:
            raise SpecError(path, entry, "cylinder references itself: from and to are the same point")
        stroke = vec2(path, entry, require(path, entry, c, "stroke"), "stroke")
        if not 0 < stroke[0] < stroke[1]:
            raise SpecError(path, entry, f"stroke must be [min, max] with 0 < min < max (got {list(stroke)})")
        bore = number(path, entry, require(path, entry, c, "bore"), "bore", positive=True)
        rod = number(path, entry, require(path, entry, c, "rod"), "rod", positive=True)
        if rod >= bore:
            raise SpecError(path, entry, f"rod ({rod}) must be thinner than bore ({bore})")
        count = require(path, entry, c, "count")
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise SpecError(path, entry, f"count must be a positive integer (got {count!r})")
        (x0, y0), (x1, y1) = points[base], points[end]
        ref = math.hypot(x1 - x0, y1 - y0)
        if not stroke[0] <= ref <= stroke[1]:
            raise SpecError(path, entry, f"the stroke cannot assemble at the reference configuration: "
                                         f"pin-to-pin length there is {ref:.6g} m, outside the stroke "
                                         f"[{stroke[0]}, {stroke[1]}]")
        cylinders.append(Cylinder(cname, base, end, stroke, bore, rod, count))
    unique(path, "cylinder", [c.name for c in cylinders])

    markers = require(path, "markers", raw, "markers")
    tip = known_point("markers.tip", require(path, "markers", markers, "tip"))
    bottom = known_point("markers.bottom", require(path, "markers", markers, "bottom"))
    load_point = known_point("markers.load", markers.get("load", tip))

    coords = require(path, "coordinates", raw, "coordinates")
    drive = require(path, "coordinates", coords, "drive")
    if not isinstance(drive, list) or len(drive) != 3:
        raise SpecError(path, "coordinates.drive", "drive space must list 3 entries: the prismatic joint and two cylinders")
    if drive[0] != travel:
        raise SpecError(path, "coordinates.drive", f"first drive coordinate must be the prismatic joint '{travel}'")
    for d in drive[1:]:
        if d not in [c.name for c in cylinders]:
            raise SpecError(path, "coordinates.drive", f"unknown cylinder '{d}'")
    if drive[1] == drive[2]:
        raise SpecError(path, "coordinates.drive", "the two drive cylinders must differ")

    jcs = []
    jc_raw = require(path, "coordinates", coords, "joint")
    if len(jc_raw) != 3:
        raise SpecError(path, "coordinates.joint", "joint space must list 3 coordinates: s_v and two angles")
    for i, jc in enumerate(jc_raw):
        entry = f"coordinates.joint[{i}]"
        jn = rust_ident(path, entry, require(path, entry, jc, "name"))
        entry = f"coordinates.joint.{jn}"
        known_keys(path, entry, jc, "coordinates.joint")
        if jn in RESERVED or (i > 0 and (jn == "s_v" or jn.startswith(("l_", "f_", "p_")))):
            raise SpecError(path, entry, f"the name '{jn}' is reserved in generated code (arguments "
                                         f"{', '.join(sorted(RESERVED))}, s_v, and the prefixes l_, f_, p_)")
        if i == 0:
            if jc.get("joint") != travel:
                raise SpecError(path, entry, f"the first joint coordinate must be the travel joint '{travel}'")
            jcs.append(JointCoord(jn, "travel"))
            continue
        b = known_body(entry, require(path, entry, jc, "body"))
        base = known_point(entry, require(path, entry, jc, "from"))
        end = known_point(entry, require(path, entry, jc, "to"))
        for p in (base, end):
            if p not in next(x for x in bodies if x.name == b).points:
                raise SpecError(path, entry, f"point '{p}' is not on body '{b}'")
        rel = jc.get("relative_to")
        if rel is not None and rel not in [c.name for c in jcs[1:]]:
            raise SpecError(path, entry, f"relative_to '{rel}' must name an earlier angle coordinate")
        jcs.append(JointCoord(jn, "angle", b, base, end, rel))
    unique(path, "coordinates.joint", [c.name for c in jcs])

    variants = []
    coord_names = [c.name for c in jcs]
    for i, v in enumerate(raw.get("variant", [])):
        entry = f"variant[{i}]"
        vn = rust_ident(path, entry, require(path, entry, v, "name"))
        entry = f"variant.{vn}"
        known_keys(path, entry, v, "variant")
        kin = {}
        for bn, how in sorted(require(path, entry, v, "kinetic").items()):
            known_body(f"{entry}.kinetic", bn)
            if how == "full":
                kin[bn] = "full"
            elif isinstance(how, dict) and set(how) == {"point_mass"}:
                kin[bn] = ("point_mass", known_point(f"{entry}.kinetic.{bn}", how["point_mass"]))
            else:
                raise SpecError(path, f"{entry}.kinetic.{bn}", f"expected \"full\" or {{ point_mass = \"P\" }}, got {how!r}")
        pot = v.get("potential", body_names)
        for bn in pot:
            known_body(f"{entry}.potential", bn)
        ic = require(path, entry, v, "inertia_coordinates")
        for c in ic:
            if c not in coord_names:
                raise SpecError(path, f"{entry}.inertia_coordinates", f"unknown joint coordinate '{c}' (have {coord_names})")
        cyl = require(path, entry, v, "cylinders")
        for c in cyl:
            if c not in drive[1:]:
                raise SpecError(path, f"{entry}.cylinders", f"'{c}' is not a drive cylinder ({drive[1:]})")
        variants.append(Variant(vn, v.get("title", vn), kin, list(pot), list(ic), list(cyl)))
    unique(path, "variant", [v.name for v in variants])
    if not variants:
        raise SpecError(path, "variant", "no [[variant]] entries")

    return Spec(path, name, raw.get("title", name), g, bodies, points, notes, revolutes, vehicle, axis,
                cylinders, tip, bottom, load_point, list(drive), jcs, variants, raw)
