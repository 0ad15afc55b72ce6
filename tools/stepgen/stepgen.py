#!/usr/bin/env python3
"""Writes `lidbox`, a small STEP AP214 (ISO 10303-21) assembly owned by the dsm project.

A tray-shaped base with a cavity, a battery lying in the cavity, a lid on the base's rim and
four M3 screws through the lid's holes into blind holes of the base. Every part is a
MANIFOLD_SOLID_BREP of PLANE and CYLINDRICAL_SURFACE faces bounded by LINE and CIRCLE edges;
the parts are placed AP214 style: NEXT_ASSEMBLY_USAGE_OCCURRENCE, each with its
ITEM_DEFINED_TRANSFORMATION through a CONTEXT_DEPENDENT_SHAPE_REPRESENTATION. The screw is
one product used four times; the screw (modelled along its local x axis) and the battery
(rotated 90 degrees about z) are placed with non-identity rotations. Units: mm.

    python3 tools/stepgen/stepgen.py -o tests/fixtures/step/lidbox.step
    python3 tools/stepgen/stepgen.py --copies 8 -o tests/fixtures/step/lidbox_x8.step

`--copies K` writes K complete lidboxes side by side (100 mm apart along x), each its own
sub-assembly with its own part definitions, under one root assembly: the geometry is written
K times, so the file grows like a real CAD export does.

Python 3.11 standard library only; the output is deterministic (same arguments, same bytes).
Licence: the dsm project's (MIT OR Apache-2.0).
"""

from __future__ import annotations

import argparse
import math
import sys

# ---------------------------------------------------------------------------------------
# Dimensions (mm). The base's origin is its bottom centre; z is up.

BASE = (80.0, 60.0, 30.0)  # outer size x, y, z
WALL = 10.0  # side wall thickness (x and y)
FLOOR = 5.0  # cavity floor thickness
LID_T = 4.0  # lid thickness
HOLE_XY = (35.0, 25.0)  # screw hole centres at (+-35, +-25)
SHANK_R = 1.5  # M3 shank
HOLE_R = SHANK_R + 0.2  # 0.2 mm radial clearance in lid and base holes
HOLE_DEPTH = 12.0  # blind holes in the base rim
HEAD_R = 2.75  # screw head (5.5 mm across)
HEAD_H = 3.0
SHANK_L = 14.0  # through the 4 mm lid and 10 mm into the base (the hole is 12 mm deep)
BATTERY = (26.0, 50.0, 17.0)  # in its own frame; placed rotated 90 deg about z
PITCH = 100.0  # spacing of the copies along x

# ---------------------------------------------------------------------------------------
# Writing entities


def real(v: float) -> str:
    """A STEP REAL: always with a decimal point, no negative zero, short."""
    if abs(v) < 1e-12:
        return "0."
    return f"{v:.10f}".rstrip("0")


def vec(v) -> str:
    return "(" + ",".join(real(x) for x in v) + ")"


def ref(i: int) -> str:
    return f"#{i}"


def refs(ids) -> str:
    return "(" + ",".join(ref(i) for i in ids) + ")"


class Writer:
    def __init__(self) -> None:
        self.lines: list[str] = []
        self.n = 0
        self._points: dict = {}
        self._dirs: dict = {}

    def add(self, text: str) -> int:
        self.n += 1
        self.lines.append(f"#{self.n} = {text};")
        return self.n

    def reset_cache(self) -> None:
        """Points and directions are shared within one part definition only."""
        self._points = {}
        self._dirs = {}

    def point(self, p) -> int:
        key = tuple(round(x, 9) + 0.0 for x in p)
        if key not in self._points:
            self._points[key] = self.add(f"CARTESIAN_POINT('',{vec(p)})")
        return self._points[key]

    def direction(self, d) -> int:
        n = math.sqrt(sum(x * x for x in d))
        d = tuple(x / n for x in d)
        key = tuple(round(x, 9) + 0.0 for x in d)
        if key not in self._dirs:
            self._dirs[key] = self.add(f"DIRECTION('',{vec(d)})")
        return self._dirs[key]

    def axis2(self, origin, z, x) -> int:
        return self.add(
            f"AXIS2_PLACEMENT_3D('',{ref(self.point(origin))},"
            f"{ref(self.direction(z))},{ref(self.direction(x))})"
        )


# ---------------------------------------------------------------------------------------
# Vector helpers


def add(a, b):
    return tuple(x + y for x, y in zip(a, b))


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def mul(a, s):
    return tuple(x * s for x in a)


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def cross(a, b):
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def newell(pts):
    """The normal of a planar polygon, by its winding (right-hand rule)."""
    n = [0.0, 0.0, 0.0]
    for i, a in enumerate(pts):
        b = pts[(i + 1) % len(pts)]
        n[0] += (a[1] - b[1]) * (a[2] + b[2])
        n[1] += (a[2] - b[2]) * (a[0] + b[0])
        n[2] += (a[0] - b[0]) * (a[1] + b[1])
    return tuple(n)


def key(p):
    return tuple(round(x, 9) + 0.0 for x in p)


# ---------------------------------------------------------------------------------------
# B-rep of one solid: vertices and edges shared between its faces, each edge used exactly
# once in each direction (checked), faces oriented outwards (outer loops counter-clockwise
# seen from outside, inner loops clockwise).


class Circle:
    """A circle split into two half-circle edges (no edge starts where it ends)."""

    def __init__(self, brep: "Brep", centre, axis, xdir, r: float) -> None:
        self.centre, self.axis, self.r = centre, axis, r
        self.p0 = add(centre, mul(xdir, r))
        self.p1 = add(centre, mul(xdir, -r))
        circle = brep.w.add(f"CIRCLE('',{ref(brep.w.axis2(centre, axis, xdir))},{real(r)})")
        # Both halves counter-clockwise about `axis`: p0 -> p1, then p1 -> p0.
        self.e0 = brep.edge(self.p0, self.p1, circle, ("arc", key(centre), key(self.p0), key(self.p1)))
        self.e1 = brep.edge(self.p1, self.p0, circle, ("arc", key(centre), key(self.p1), key(self.p0)))

    def loop(self, counter_clockwise: bool):
        """The circle as a loop, counter-clockwise about its axis or clockwise."""
        if counter_clockwise:
            return [(self.e0, True), (self.e1, True)]
        return [(self.e1, False), (self.e0, False)]

    def loop_about(self, normal, outer: bool):
        """The loop as a bound of a planar face with `normal`: outer bounds run
        counter-clockwise about the normal, inner bounds clockwise."""
        same = dot(self.axis, normal) > 0
        return self.loop(same == outer)


class Brep:
    def __init__(self, w: Writer, name: str) -> None:
        self.w = w
        self.name = name
        self.vertices: dict = {}
        self.edges: dict = {}  # key -> (id, start key, end key)
        self.uses: dict = {}  # (edge id, forward) -> count
        self.ends: dict = {}  # edge id -> (start key, end key)
        self.faces: list[int] = []

    def vertex(self, p) -> int:
        k = key(p)
        if k not in self.vertices:
            self.vertices[k] = self.w.add(f"VERTEX_POINT('',{ref(self.w.point(p))})")
        return self.vertices[k]

    def edge(self, a, b, curve: int, k) -> int:
        if k in self.edges:
            return self.edges[k]
        e = self.w.add(
            f"EDGE_CURVE('',{ref(self.vertex(a))},{ref(self.vertex(b))},{ref(curve)},.T.)"
        )
        self.edges[k] = e
        self.ends[e] = (key(a), key(b))
        return e

    def line(self, a, b):
        """The straight edge between a and b, as a use running from a to b."""
        k = ("line",) + tuple(sorted([key(a), key(b)]))
        if k not in self.edges:
            d = sub(b, a)
            length = math.sqrt(dot(d, d))
            v = self.w.add(f"VECTOR('',{ref(self.w.direction(d))},{real(length)})")
            line = self.w.add(f"LINE('',{ref(self.w.point(a))},{ref(v)})")
            self.edge(a, b, line, k)
        e = self.edges[k]
        return (e, self.ends[e][0] == key(a))

    def polygon(self, pts):
        return [self.line(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]

    def face(self, surface: int, same_sense: bool, loops) -> None:
        """loops: the outer bound first, then the inner ones, each [(edge, forward), ...]."""
        bounds = []
        for i, loop in enumerate(loops):
            # The loop must close: each use ends where the next begins.
            for j, (e, fwd) in enumerate(loop):
                s, t = self.ends[e] if fwd else self.ends[e][::-1]
                e2, fwd2 = loop[(j + 1) % len(loop)]
                s2 = self.ends[e2][0] if fwd2 else self.ends[e2][1]
                assert t == s2, f"{self.name}: loop {i} is open at {t} / {s2}"
                self.uses[(e, fwd)] = self.uses.get((e, fwd), 0) + 1
            oes = [
                self.w.add(f"ORIENTED_EDGE('',*,*,{ref(e)},{'.T.' if fwd else '.F.'})")
                for e, fwd in loop
            ]
            el = self.w.add(f"EDGE_LOOP('',{refs(oes)})")
            kind = "FACE_OUTER_BOUND" if i == 0 else "FACE_BOUND"
            bounds.append(self.w.add(f"{kind}('',{ref(el)},.T.)"))
        self.faces.append(
            self.w.add(
                f"ADVANCED_FACE('',{refs(bounds)},{ref(surface)},{'.T.' if same_sense else '.F.'})"
            )
        )

    def plane(self, outer_pts=None, normal=None, rect_holes=(), circles_outer=None, circle_holes=()):
        """A planar face: an outer polygon (any winding; oriented to `normal`) or an outer
        circle, with polygonal and circular holes."""
        if outer_pts is not None:
            if dot(newell(outer_pts), normal) < 0:
                outer_pts = outer_pts[::-1]
            origin = outer_pts[0]
            xdir = sub(outer_pts[1], outer_pts[0])
            loops = [self.polygon(outer_pts)]
        else:
            origin = circles_outer.centre
            xdir = sub(circles_outer.p0, circles_outer.centre)
            loops = [circles_outer.loop_about(normal, outer=True)]
        for pts in rect_holes:
            if dot(newell(pts), normal) > 0:
                pts = pts[::-1]
            loops.append(self.polygon(pts))
        for c in circle_holes:
            loops.append(c.loop_about(normal, outer=False))
        surface = self.w.add(f"PLANE('',{ref(self.w.axis2(origin, normal, xdir))})")
        self.face(surface, True, loops)

    def cylinder_wall(self, lo: Circle, hi: Circle, outward: bool) -> None:
        """The round face between two coaxial circles of one radius (`hi` further along the
        axis), as two half-cylinder faces. outward: the face of a solid cylinder (normal
        away from the axis); else the wall of a hole (normal towards the axis)."""
        xdir = sub(lo.p0, lo.centre)
        xdir = mul(xdir, 1.0 / lo.r)
        surface = self.w.add(
            f"CYLINDRICAL_SURFACE('',{ref(self.w.axis2(lo.centre, lo.axis, xdir))},{real(lo.r)})"
        )
        s0 = self.line(lo.p0, hi.p0)
        s1 = self.line(lo.p1, hi.p1)
        rev = lambda u: (u[0], not u[1])
        # Counter-clockwise in (angle, height) seen from outside the cylinder.
        half0 = [(lo.e0, True), s1, (hi.e0, False), rev(s0)]
        half1 = [(lo.e1, True), s0, (hi.e1, False), rev(s1)]
        for half in (half0, half1):
            if not outward:
                half = [rev(u) for u in reversed(half)]
            self.face(surface, outward, [half])

    def solid(self) -> int:
        for (e, fwd), n in self.uses.items():
            assert n == 1, f"{self.name}: edge #{e} used {n} times one way"
            assert self.uses.get((e, not fwd)) == 1, f"{self.name}: edge #{e} used once"
        shell = self.w.add(f"CLOSED_SHELL('',{refs(self.faces)})")
        return self.w.add(f"MANIFOLD_SOLID_BREP('{self.name}',{ref(shell)})")


# ---------------------------------------------------------------------------------------
# The parts, each in its own frame

Z = (0.0, 0.0, 1.0)
X = (1.0, 0.0, 0.0)
Y = (0.0, 1.0, 0.0)


def rect(x0, x1, y0, y1, z):
    return [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]


def box_faces(b: Brep, lo, hi, top_holes=(), bottom_holes=()):
    """The six faces of an axis-aligned box (optionally with holes in top and bottom)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    b.plane(rect(x0, x1, y0, y1, z0), (0, 0, -1), circle_holes=bottom_holes)
    b.plane(rect(x0, x1, y0, y1, z1), Z, circle_holes=top_holes)
    b.plane([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)], (0, -1, 0))
    b.plane([(x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1)], Y)
    b.plane([(x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1)], (-1, 0, 0))
    b.plane([(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)], X)


def hole_centres():
    hx, hy = HOLE_XY
    return [(sx * hx, sy * hy) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]


def base(w: Writer) -> int:
    """A tray: the outer block, an open cavity, four blind screw holes in the rim."""
    b = Brep(w, "base")
    sx, sy, sz = BASE
    x0, x1, y0, y1 = -sx / 2, sx / 2, -sy / 2, sy / 2
    cx0, cx1, cy0, cy1 = x0 + WALL, x1 - WALL, y0 + WALL, y1 - WALL
    holes = []
    for hx, hy in hole_centres():
        top = Circle(b, (hx, hy, sz), Z, X, HOLE_R)
        bottom = Circle(b, (hx, hy, sz - HOLE_DEPTH), Z, X, HOLE_R)
        holes.append((top, bottom))
    b.plane(rect(x0, x1, y0, y1, 0.0), (0, 0, -1))
    b.plane([(x0, y0, 0), (x1, y0, 0), (x1, y0, sz), (x0, y0, sz)], (0, -1, 0))
    b.plane([(x0, y1, 0), (x1, y1, 0), (x1, y1, sz), (x0, y1, sz)], Y)
    b.plane([(x0, y0, 0), (x0, y1, 0), (x0, y1, sz), (x0, y0, sz)], (-1, 0, 0))
    b.plane([(x1, y0, 0), (x1, y1, 0), (x1, y1, sz), (x1, y0, sz)], X)
    # The rim: the top face around the cavity, with the screw holes.
    b.plane(
        rect(x0, x1, y0, y1, sz),
        Z,
        rect_holes=[rect(cx0, cx1, cy0, cy1, sz)],
        circle_holes=[t for t, _ in holes],
    )
    # The cavity: four walls facing inwards and its floor.
    f = FLOOR
    b.plane([(cx0, cy0, f), (cx1, cy0, f), (cx1, cy0, sz), (cx0, cy0, sz)], Y)
    b.plane([(cx0, cy1, f), (cx1, cy1, f), (cx1, cy1, sz), (cx0, cy1, sz)], (0, -1, 0))
    b.plane([(cx0, cy0, f), (cx0, cy1, f), (cx0, cy1, sz), (cx0, cy0, sz)], X)
    b.plane([(cx1, cy0, f), (cx1, cy1, f), (cx1, cy1, sz), (cx1, cy0, sz)], (-1, 0, 0))
    b.plane(rect(cx0, cx1, cy0, cy1, f), Z)
    for top, bottom in holes:
        b.cylinder_wall(bottom, top, outward=False)
        b.plane(circles_outer=bottom, normal=Z)  # the hole's floor, facing up
    return b.solid()


def lid(w: Writer) -> int:
    """A plate the size of the base with four through holes; its origin is its bottom centre."""
    b = Brep(w, "lid")
    sx, sy, _ = BASE
    tops, bottoms = [], []
    for hx, hy in hole_centres():
        tops.append(Circle(b, (hx, hy, LID_T), Z, X, HOLE_R))
        bottoms.append(Circle(b, (hx, hy, 0.0), Z, X, HOLE_R))
    box_faces(b, (-sx / 2, -sy / 2, 0.0), (sx / 2, sy / 2, LID_T), tops, bottoms)
    for top, bottom in zip(tops, bottoms):
        b.cylinder_wall(bottom, top, outward=False)
    return b.solid()


def screw(w: Writer) -> int:
    """A cheese-head screw along its local +x axis: the tip at x = 0, the head's top at
    x = SHANK_L + HEAD_H."""
    b = Brep(w, "screw")
    ref_dir = Z  # where each circle starts (a direction across the axis)
    tip = Circle(b, (0.0, 0.0, 0.0), X, ref_dir, SHANK_R)
    neck = Circle(b, (SHANK_L, 0.0, 0.0), X, ref_dir, SHANK_R)
    under = Circle(b, (SHANK_L, 0.0, 0.0), X, ref_dir, HEAD_R)
    crown = Circle(b, (SHANK_L + HEAD_H, 0.0, 0.0), X, ref_dir, HEAD_R)
    b.plane(circles_outer=tip, normal=(-1, 0, 0))
    b.cylinder_wall(tip, neck, outward=True)
    b.plane(circles_outer=under, normal=(-1, 0, 0), circle_holes=[neck])
    b.cylinder_wall(under, crown, outward=True)
    b.plane(circles_outer=crown, normal=X)
    return b.solid()


def battery(w: Writer) -> int:
    """A battery pack, long along its local y axis; its origin is its bottom centre."""
    b = Brep(w, "battery")
    bx, by, bz = BATTERY
    box_faces(b, (-bx / 2, -by / 2, 0.0), (bx / 2, by / 2, bz))
    return b.solid()


# ---------------------------------------------------------------------------------------
# Products and the assembly structure


class Assembly:
    def __init__(self, w: Writer) -> None:
        self.w = w
        self.app = w.add("APPLICATION_CONTEXT('core data for automotive mechanical design processes')")
        w.add(f"APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',2000,{ref(self.app)})")
        self.pctx = w.add(f"PRODUCT_CONTEXT('',{ref(self.app)},'mechanical')")
        self.pdctx = w.add(f"PRODUCT_DEFINITION_CONTEXT('part definition',{ref(self.app)},'design')")
        mm = w.add("( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT(.MILLI.,.METRE.) )")
        rad = w.add("( NAMED_UNIT(*) PLANE_ANGLE_UNIT() SI_UNIT($,.RADIAN.) )")
        sr = w.add("( NAMED_UNIT(*) SI_UNIT($,.STERADIAN.) SOLID_ANGLE_UNIT() )")
        unc = w.add(
            f"UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-06),{ref(mm)},"
            "'distance_accuracy_value','confusion accuracy')"
        )
        self.ctx = w.add(
            "( GEOMETRIC_REPRESENTATION_CONTEXT(3) "
            f"GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT(({ref(unc)})) "
            f"GLOBAL_UNIT_ASSIGNED_CONTEXT(({ref(mm)},{ref(rad)},{ref(sr)})) "
            "REPRESENTATION_CONTEXT('lidbox','3D context, mm') )"
        )

    def product(self, name: str, description: str):
        """A PRODUCT with its formation and definition; returns the PRODUCT_DEFINITION."""
        w = self.w
        p = w.add(f"PRODUCT('{name}','{name}','{description}',({ref(self.pctx)}))")
        w.add(f"PRODUCT_RELATED_PRODUCT_CATEGORY('part',$,({ref(p)}))")
        pdf = w.add(f"PRODUCT_DEFINITION_FORMATION('','',{ref(p)})")
        pd = w.add(f"PRODUCT_DEFINITION('design','',{ref(pdf)},{ref(self.pdctx)})")
        return pd

    def part(self, name: str, description: str, build):
        """A part: SHAPE_REPRESENTATION (its frame) related to the ADVANCED_BREP_SHAPE_REPRESENTATION
        holding its solid. Returns (product definition, shape representation, frame)."""
        w = self.w
        w.reset_cache()
        pd = self.product(name, description)
        pds = w.add(f"PRODUCT_DEFINITION_SHAPE('','',{ref(pd)})")
        origin = w.axis2((0, 0, 0), Z, X)
        sr = w.add(f"SHAPE_REPRESENTATION('{name}',({ref(origin)}),{ref(self.ctx)})")
        w.add(f"SHAPE_DEFINITION_REPRESENTATION({ref(pds)},{ref(sr)})")
        msb = build(w)
        brep_origin = w.axis2((0, 0, 0), Z, X)
        absr = w.add(
            f"ADVANCED_BREP_SHAPE_REPRESENTATION('{name}',({ref(brep_origin)},{ref(msb)}),{ref(self.ctx)})"
        )
        w.add(f"SHAPE_REPRESENTATION_RELATIONSHIP('','',{ref(sr)},{ref(absr)})")
        return pd, sr, origin

    def assembly(self, name: str, description: str, placements):
        """An assembly product whose SHAPE_REPRESENTATION holds its frame and one placement per
        child. placements: [(origin, z axis, x axis)]. Returns (pd, sr, frame, [placement])."""
        w = self.w
        w.reset_cache()
        pd = self.product(name, description)
        pds = w.add(f"PRODUCT_DEFINITION_SHAPE('','',{ref(pd)})")
        origin = w.axis2((0, 0, 0), Z, X)
        items = [w.axis2(o, z, x) for o, z, x in placements]
        sr = w.add(f"SHAPE_REPRESENTATION('{name}',{refs([origin] + items)},{ref(self.ctx)})")
        w.add(f"SHAPE_DEFINITION_REPRESENTATION({ref(pds)},{ref(sr)})")
        return pd, sr, origin, items

    def occurrence(self, k: int, name: str, parent, child, placement: int) -> None:
        """Places `child` (pd, sr, frame) in `parent` (pd, sr) at the parent's `placement`."""
        w = self.w
        ppd, psr = parent
        cpd, csr, cframe = child
        nauo = w.add(f"NEXT_ASSEMBLY_USAGE_OCCURRENCE('{k}','{name}','',{ref(ppd)},{ref(cpd)},$)")
        pds = w.add(f"PRODUCT_DEFINITION_SHAPE('Placement','Placement of an item',{ref(nauo)})")
        idt = w.add(f"ITEM_DEFINED_TRANSFORMATION('','',{ref(cframe)},{ref(placement)})")
        rr = w.add(
            f"( REPRESENTATION_RELATIONSHIP('','',{ref(csr)},{ref(psr)}) "
            f"REPRESENTATION_RELATIONSHIP_WITH_TRANSFORMATION({ref(idt)}) "
            "SHAPE_REPRESENTATION_RELATIONSHIP() )"
        )
        w.add(f"CONTEXT_DEPENDENT_SHAPE_REPRESENTATION({ref(rr)},{ref(pds)})")


def lidbox(a: Assembly):
    """One lidbox sub-assembly; returns (pd, sr, frame) for placing it."""
    sz = BASE[2]
    parts = {
        "base": a.part("base", "housing base with cavity and 4 blind M3 holes", base),
        "battery": a.part("battery", "battery pack 50 x 26 x 17 mm", battery),
        "lid": a.part("lid", "lid with 4 M3 clearance holes", lid),
        "screw": a.part("screw", "M3 x 14 cheese-head screw", screw),
    }
    # (occurrence name, part, origin, z axis, x axis) in the assembly frame.
    screw_z = sz + LID_T - SHANK_L  # the tip's height
    occurrences = [
        ("base", "base", (0, 0, 0), Z, X),
        # Long along its local y; turned 90 degrees about z to lie along the cavity's x.
        ("battery", "battery", (0, 0, FLOOR), Z, Y),
        ("lid", "lid", (0, 0, sz), Z, X),
    ]
    for i, (hx, hy) in enumerate(hole_centres()):
        # The screw's local x (its axis) becomes +z: axis (local z) = +x, ref (local x) = +z.
        occurrences.append((f"screw:{i + 1}", "screw", (hx, hy, screw_z), X, Z))
    pd, sr, frame, items = a.assembly(
        "lidbox", "box housing, lid, 4 screws, battery", [(o, z, x) for _, _, o, z, x in occurrences]
    )
    for k, ((occ, part, *_), item) in enumerate(zip(occurrences, items), start=1):
        a.occurrence(k, occ, (pd, sr), parts[part], item)
    return pd, sr, frame


def write(copies: int) -> str:
    w = Writer()
    a = Assembly(w)
    if copies == 1:
        lidbox(a)
    else:
        boxes = [lidbox(a) for _ in range(copies)]
        pd, sr, _, items = a.assembly(
            f"lidbox_x{copies}",
            f"{copies} lidboxes side by side",
            [((k * PITCH, 0, 0), Z, X) for k in range(copies)],
        )
        for k, (box, item) in enumerate(zip(boxes, items), start=1):
            a.occurrence(k, f"lidbox:{k}", (pd, sr), box, item)
    name = "lidbox.step" if copies == 1 else f"lidbox_x{copies}.step"
    header = [
        "ISO-10303-21;",
        "HEADER;",
        "FILE_DESCRIPTION(('dsm test fixture: lidbox assembly'),'2;1');",
        f"FILE_NAME('{name}','2025-01-01T00:00:00',('dsm'),('dsm project'),"
        "'tools/stepgen/stepgen.py','tools/stepgen/stepgen.py','');",
        "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));",
        "ENDSEC;",
        "DATA;",
    ]
    return "\n".join(header + w.lines + ["ENDSEC;", "END-ISO-10303-21;", ""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", help="the STEP file to write (default: stdout)")
    ap.add_argument(
        "--copies", type=int, default=1, metavar="K",
        help="K lidboxes side by side, each with its own geometry (default 1)",
    )
    args = ap.parse_args(argv)
    if args.copies < 1:
        ap.error("--copies must be at least 1")
    text = write(args.copies)
    if args.output:
        with open(args.output, "w", encoding="ascii", newline="\n") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
