"""Finds the closed-loop solution order from the spec's topology alone.

Owns the plan of Section 3.2 (Eqs. 9-13) in general form: starting from the
vehicle body, repeatedly (a) place a body from two of its known points,
(b) place a body from a joint-space angle coordinate, or (c) solve an RRR
dyad, the law-of-cosines triangle P-J-K that locates an unknown pin J from
two known points P, K at known distances (a rigid body or a cylinder of given
length on each side). The assembly branch of every triangle is read off the
reference configuration. No linkage is named here: a new linkage works from
its spec alone, and one that does not decompose into triangles fails with the
bodies that remain unsolved.
"""

import math
from dataclasses import dataclass

from spec import SpecError


@dataclass
class Dyad:
    joint: str  # the unknown point J
    p: str  # known point on side a
    side_a: tuple  # ("body", name) or ("cylinder", name)
    k: str  # known point on side b
    side_b: tuple
    sigma: int  # +1 / -1: J lies left / right of P->K at the reference
    label: str  # "P-J-K", names the triangle in run-time errors


@dataclass
class PlaceByPoints:
    body: str
    p: str
    j: str
    closures: list  # points of the body known before it was placed: loops to check
    check_distance: bool = False  # p, j known from elsewhere: |pj| must stay rigid


@dataclass
class PlaceByAngle:
    body: str
    coord: str  # joint coordinate name
    closures: list


def dist(a, b):
    return math.hypot(b[0] - a[0], b[1] - a[1])


def plan(spec, mode):
    """Solution order. mode "drive": inputs s_v and the cylinder lengths
    (Phi_k2). mode "joint": inputs s_v and the joint-space angles."""
    pl = Planner(spec, mode)
    while len(pl.placed) < len(spec.bodies):
        if not (pl.place_ready() or pl.angle_ready() or pl.dyad_ready()):
            pl.unsolvable()
    for cn in pl.drive_cyls:
        if cn not in pl.used_cyl:
            raise SpecError(spec.path, f"cylinder.{cn}",
                            "the drive cylinder determines no body: the mechanism is over-constrained "
                            "(its loop cannot close when the cylinder moves)")
    return pl.steps


class Planner:
    """The state of `plan`: known points, placed bodies and the steps so far.
    Each `*_ready` method adds the first step it can and says whether it did."""

    def __init__(self, spec, mode):
        self.spec, self.mode, self.pts = spec, mode, spec.points
        self.known = set(spec.body(spec.vehicle).points)
        self.placed = {spec.vehicle}
        self.steps = []
        self.used_cyl = set()
        self.dyad_pairs = set()  # (body, known point, solved pin): distances a dyad enforces
        self.drive_cyls = spec.drive[1:] if mode == "drive" else []
        self.angle_coords = [c for c in spec.joint_coords if c.kind == "angle"] if mode == "joint" else []
        self.coord_body = {c.name: c.body for c in self.angle_coords}

    def place_ready(self):
        pts, known, dyad_pairs = self.pts, self.known, self.dyad_pairs
        for b in self.spec.bodies:
            if b.name in self.placed:
                continue
            kp = [p for p in b.points if p in known]
            pairs = [(p, j) for i, p in enumerate(kp) for j in kp[i + 1:] if dist(pts[p], pts[j]) > 1e-9]
            # Prefer the pair a dyad solved with this body as a side: its
            # distance holds by construction. Any other pair's distance is a
            # loop closure the solution order does not enforce.
            pairs.sort(key=lambda pj: (b.name, pj[0], pj[1]) not in dyad_pairs and (b.name, pj[1], pj[0]) not in dyad_pairs)
            if pairs:
                p, j = pairs[0]
                enforced = (b.name, p, j) in dyad_pairs or (b.name, j, p) in dyad_pairs
                extra = [q for q in kp if q not in (p, j)]
                self.steps.append(PlaceByPoints(b.name, p, j, extra, check_distance=not enforced))
                self.placed.add(b.name)
                known.update(b.points)
                return True
        return False

    def angle_ready(self):
        spec, known = self.spec, self.known
        for c in self.angle_coords:
            if c.body in self.placed or c.base not in known:
                continue
            if c.relative_to and self.coord_body[c.relative_to] not in self.placed:
                continue
            extra = [q for q in spec.body(c.body).points if q in known and q != c.base]
            self.steps.append(PlaceByAngle(c.body, c.name, extra))
            self.placed.add(c.body)
            known.update(spec.body(c.body).points)
            return True
        return False

    def sides(self, j):
        """The known points at a known distance from the unknown pin j: through
        an unplaced body that holds both, or an unused drive cylinder."""
        spec, known = self.spec, self.known
        sides = []
        for b in spec.bodies:
            if b.name in self.placed or j not in b.points:
                continue
            for p in b.points:
                if p in known:
                    sides.append((p, ("body", b.name)))
        for cn in self.drive_cyls:
            c = spec.cylinder(cn)
            if cn in self.used_cyl:
                continue
            if c.end == j and c.base in known:
                sides.append((c.base, ("cylinder", cn)))
            elif c.base == j and c.end in known:
                sides.append((c.end, ("cylinder", cn)))
        return sides

    def dyad_ready(self):
        pts = self.pts
        for j in pts:
            if j in self.known:
                continue
            sides = self.sides(j)
            for i, (p, sa) in enumerate(sides):
                for k, sb in sides[i + 1:]:
                    if sa == sb or p == k or dist(pts[p], pts[k]) < 1e-9:
                        continue
                    self.steps.append(make_dyad(self.spec, j, p, sa, k, sb))
                    for s, known_pt in ((sa, p), (sb, k)):
                        if s[0] == "cylinder":
                            self.used_cyl.add(s[1])
                        else:
                            self.dyad_pairs.add((s[1], known_pt, j))
                    self.known.add(j)
                    return True
        return False

    def unsolvable(self):
        spec = self.spec
        left = [b.name for b in spec.bodies if b.name not in self.placed]
        why = []
        for b in left:
            kp = [p for p in spec.body(b).points if p in self.known]
            why.append(f"{b} (known points: {', '.join(kp) if kp else 'none'})")
        raise SpecError(spec.path, "topology",
                        f"the linkage does not decompose into solvable triangles ({self.mode} space): "
                        f"bodies {', '.join(left)} remain unsolved; no body has two known points and no "
                        f"unknown pin has two known neighbours at known distances. Unsolved: {'; '.join(why)}")


def make_dyad(spec, j, p, sa, k, sb):
    pts = spec.points
    P, J, K = pts[p], pts[j], pts[k]
    ex, ey = K[0] - P[0], K[1] - P[1]
    cross = ex * (J[1] - P[1]) - ey * (J[0] - P[0])
    label = f"{p}-{j}-{k}"
    a, b, d = dist(P, J), dist(J, K), dist(P, K)
    if abs(cross) <= 1e-9 * max(1.0, d * d):
        raise SpecError(spec.path, f"point.{j}",
                        f"triangle {label} is flat at the reference configuration "
                        f"(|{p}{j}| = {a:.6g}, |{j}{k}| = {b:.6g}, |{p}{k}| = {d:.6g}): the assembly branch is ambiguous")
    return Dyad(j, p, sa, k, sb, 1 if cross > 0 else -1, label)
