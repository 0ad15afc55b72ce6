#!/usr/bin/env python3
"""Builds the meshes of two end-of-life products from a recycling line (tests/fixtures/products/laptop.dsm,
tests/fixtures/products/drill.dsm): tests/fixtures/products/meshes/<product>/<part>.stl, binary STL, millimetres, the
products in their assembled pose as the cell clamps them.

Python 3 standard library only (no manifold3d): every part is either
- a *block* solid: a union of axis-aligned boxes minus boxes, on a grid made of every box
  face, with round holes (24-gons) along an axis through whole grid cells, a counterbore
  being two holes of different radii one after the other; or
- a *lathe* solid: a 24-gon profile of revolution (screws, the drill's motor and gearbox).
Holes and lathes share the same 24 corner angles (45 + 15 k degrees), so a screw and its
hole are the same prism - zero-clearance fits as CAD exports them (psi needs only the
contact tolerance), as in tools/make_example_meshes.py.
Every mesh is checked closed and consistently wound (each edge used once in each direction)
with a positive volume before it is written.

Run:  python3 tools/make_product_meshes.py [OUT_DIR]   (default tests/fixtures/products/meshes)
"""
import math
import os
import struct
import sys

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures", "products", "meshes")
N = 24  # corners of every round hole and lathe
ANGLES = [math.radians(45.0 + 360.0 * k / N) for k in range(N)]

# (u, v, w) axes of a frame whose w is the named axis.
FRAMES = {"x": (1, 2, 0), "y": (0, 2, 1), "z": (0, 1, 2)}


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def point(frame, u, v, w):
    p = [0.0, 0.0, 0.0]
    p[frame[0]], p[frame[1]], p[frame[2]] = u, v, w
    return tuple(p)


class Mesh:
    def __init__(self):
        self.tris = []

    def tri(self, a, b, c, want):
        """A triangle, wound so that its normal points along `want`."""
        n = cross(sub(b, a), sub(c, a))
        if dot(n, want) < 0:
            b, c = c, b
        self.tris.append((a, b, c))

    def quad(self, a, b, c, d, want):
        self.tri(a, b, c, want)
        self.tri(a, c, d, want)

    def volume(self):
        return sum(dot(a, cross(b, c)) for a, b, c in self.tris) / 6.0

    def check(self, name):
        key = lambda p: tuple(round(x, 6) for x in p)
        edges = {}
        for t in self.tris:
            for i in range(3):
                e = (key(t[i]), key(t[(i + 1) % 3]))
                edges[e] = edges.get(e, 0) + 1
        for (a, b), k in edges.items():
            assert k == 1 and edges.get((b, a), 0) == 1, f"{name}: edge {a}-{b} not manifold"
        assert self.volume() > 0, f"{name}: volume {self.volume()}"

    def write(self, path):
        with open(path, "wb") as f:
            f.write(b"dsm product mesh (tools/make_product_meshes.py)".ljust(80, b" "))
            f.write(struct.pack("<I", len(self.tris)))
            for a, b, c in self.tris:
                n = cross(sub(b, a), sub(c, a))
                l = math.sqrt(dot(n, n)) or 1.0
                f.write(struct.pack("<12fH", *(x / l for x in n), *a, *b, *c, 0))


def polygon(frame, cu, cv, r, w):
    return [point(frame, cu + r * math.cos(t), cv + r * math.sin(t), w) for t in ANGLES]


def block(boxes, cuts=(), holes=()):
    """Union of `boxes` minus `cuts` (boxes as ((x0, y0, z0), (x1, y1, z1))), with `holes`:
    dicts axis ('x'|'y'|'z'), at ((u, v) centre across the axis, in the frame's order: for z
    (x, y), for y (x, z), for x (y, z)), r, half (half the side of the square cell the hole
    runs through), lo, hi (its extent along the axis). A hole's square must lie in solid
    material and no face of another feature may cut across it."""
    holes = [dict(h) for h in holes]
    coords = [set(), set(), set()]
    for lo, hi in list(boxes) + list(cuts):
        for i in range(3):
            coords[i].update((lo[i], hi[i]))
    for h in holes:
        f = FRAMES[h["axis"]]
        (cu, cv), s = h["at"], h["half"]
        coords[f[0]].update((cu - s, cu + s))
        coords[f[1]].update((cv - s, cv + s))
        coords[f[2]].update((h["lo"], h["hi"]))
    g = [sorted(c) for c in coords]
    for h in holes:
        f = FRAMES[h["axis"]]
        (cu, cv), s = h["at"], h["half"]
        for ax, c in ((f[0], cu), (f[1], cv)):
            inside = [x for x in g[ax] if c - s < x < c + s]
            assert not inside, f"hole at {h['at']}: grid planes {inside} cross its square on axis {'xyz'[ax]}"
    dims = [len(c) - 1 for c in g]

    def inbox(p, b):
        return all(b[0][i] < p[i] < b[1][i] for i in range(3))

    cell = {}  # (i, j, k) -> None (solid) or hole index; missing = empty
    for i in range(dims[0]):
        for j in range(dims[1]):
            for k in range(dims[2]):
                c = ((g[0][i] + g[0][i + 1]) / 2, (g[1][j] + g[1][j + 1]) / 2, (g[2][k] + g[2][k + 1]) / 2)
                if any(inbox(c, b) for b in boxes) and not any(inbox(c, b) for b in cuts):
                    cell[(i, j, k)] = None
    for hi_, h in enumerate(holes):
        f = FRAMES[h["axis"]]
        (cu, cv), s = h["at"], h["half"]
        for (i, j, k) in list(cell):
            c = ((g[0][i] + g[0][i + 1]) / 2, (g[1][j] + g[1][j + 1]) / 2, (g[2][k] + g[2][k + 1]) / 2)
            if abs(c[f[0]] - cu) < s and abs(c[f[1]] - cv) < s and h["lo"] < c[f[2]] < h["hi"]:
                assert cell[(i, j, k)] is None, f"holes overlap at {c}"
                cell[(i, j, k)] = hi_
        n_cells = sum(1 for v in cell.values() if v == hi_)
        assert n_cells > 0, f"hole at {h['at']} lies in no solid cell"

    def corner(idx):
        return (g[0][idx[0]], g[1][idx[1]], g[2][idx[2]])

    m = Mesh()
    for idx, kind in cell.items():
        for ax in range(3):
            for sgn in (-1, 1):
                nb = list(idx)
                nb[ax] += sgn
                nb = tuple(nb)
                nkind = cell.get(nb, "empty")
                e = [0.0, 0.0, 0.0]
                e[ax] = float(sgn)
                e = tuple(e)
                neg = tuple(-x for x in e)
                # the face of this cell towards nb
                a1, a2 = [a for a in range(3) if a != ax]
                base = list(idx)
                if sgn > 0:
                    base[ax] += 1
                q = []
                for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    c = list(base)
                    c[a1] += d1
                    c[a2] += d2
                    q.append(corner(c))
                w = q[0][ax]
                if kind is None:
                    if nkind == "empty":
                        m.quad(*q, e)
                    continue
                h = holes[kind]
                f = FRAMES[h["axis"]]
                if f[2] != ax:  # a side of the hole's square
                    if nkind == "empty":
                        m.quad(*q, e)
                    continue
                (cu, cv) = h["at"]
                poly = polygon(f, cu, cv, h["r"], w)
                if nkind == "empty":
                    annulus(m, f, h, w, poly, e)
                elif nkind is None:
                    centre = point(f, cu, cv, w)
                    for t in range(N):
                        m.tri(centre, poly[t], poly[(t + 1) % N], neg)
                else:
                    o = holes[nkind]
                    assert o["axis"] == h["axis"] and o["at"] == h["at"], "holes of two axes meet"
                    if o["r"] < h["r"]:
                        small = polygon(f, cu, cv, o["r"], w)
                        for t in range(N):
                            m.quad(poly[t], poly[(t + 1) % N], small[(t + 1) % N], small[t], neg)
        if kind is not None:
            h = holes[kind]
            f = FRAMES[h["axis"]]
            (cu, cv) = h["at"]
            w0, w1 = g[f[2]][idx[f[2]]], g[f[2]][idx[f[2]] + 1]
            p0, p1 = polygon(f, cu, cv, h["r"], w0), polygon(f, cu, cv, h["r"], w1)
            for t in range(N):
                u = (t + 1) % N
                mid = ANGLES[t] + math.pi / N
                want = point(f, -math.cos(mid), -math.sin(mid), 0.0)  # into the hole
                m.quad(p0[t], p0[u], p1[u], p1[t], want)
    return m


def annulus(m, f, h, w, poly, want):
    """The face of a hole's square cell minus the hole: 4 corners fanned to the 24-gon."""
    (cu, cv), s = h["at"], h["half"]
    corners = [point(f, cu + s * dx, cv + s * dy, w) for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    per = N // 4
    for j in range(4):
        cj, cn = corners[j], corners[(j + 1) % 4]
        arc = [poly[(per * j + t) % N] for t in range(per + 1)]
        mid = per // 2
        m.tri(cj, cn, arc[mid], want)
        for t in range(mid):
            m.tri(cj, arc[t], arc[t + 1], want)
        for t in range(mid, per):
            m.tri(cn, arc[t], arc[t + 1], want)


def lathe(axis, at, profile):
    """A solid of revolution about `axis` through `at` (u, v): profile [(w, r), ...] with w
    non-decreasing; a step (two points at one w) is a flat shoulder."""
    f = FRAMES[axis]
    cu, cv = at
    m = Mesh()
    up = point(f, 0.0, 0.0, 1.0)
    down = point(f, 0.0, 0.0, -1.0)
    rings = [polygon(f, cu, cv, r, w) for w, r in profile]
    for (w0, r0), (w1, r1), a, b in zip(profile, profile[1:], rings, rings[1:]):
        for t in range(N):
            u = (t + 1) % N
            if w1 > w0:
                assert r0 == r1, "tapers are not needed here"
                mid = ANGLES[t] + math.pi / N
                m.quad(a[t], a[u], b[u], b[t], point(f, math.cos(mid), math.sin(mid), 0.0))
            else:
                m.quad(a[t], a[u], b[u], b[t], down if r1 > r0 else up)
    for (w, r), ring, want in ((profile[0], rings[0], down), (profile[-1], rings[-1], up)):
        centre = point(f, cu, cv, w)
        for t in range(N):
            m.tri(centre, ring[t], ring[(t + 1) % N], want)
    return m


def box(lo, hi):
    return block([(lo, hi)])


def save(out, product, parts):
    folder = os.path.join(out, product)
    os.makedirs(folder, exist_ok=True)
    for name, mesh in parts.items():
        mesh.check(f"{product}/{name}")
        mesh.write(os.path.join(folder, f"{name}.stl"))
    print(f"{product}: {len(parts)} parts -> {folder}")


# ---------------------------------------------------------------------------------------
# Laptop, 320 x 220 mm, lying upside down in the fixture: the base tray (the top case with
# the keyboard deck, clamped) opens upwards (+z); the bottom cover lies on its walls and
# bosses and is held by 12 screws into the bosses (8 x M2.5 x 3 mm at the front and sides,
# 4 x M2.5 x 6 mm at the hinge, y = 213) and by 3 snap latches at the front edge. Each latch
# is modelled as the slider of the snap: it sits in a window of the front wall and in a
# window of a hook (tab) hanging down from the cover, so the cover cannot lift while it is
# in; it comes out outwards (-y). Inside: the battery on a strip of adhesive on the floor,
# and an M.2 SSD on two standoffs, held by one M2 screw.

LAP_FLOOR = 2.0
LAP_TOP = 16.0  # top of walls and bosses = underside of the cover
LAP_COVER = 1.5
SHORT, LONG = 3.0, 6.0  # screw shank lengths
LAP_SCREWS = (
    # (x, y, length): front row, left and right sides, hinge row
    [(x, 7.0, SHORT) for x in (40.0, 120.0, 200.0, 280.0)]
    + [(7.0, 80.0, SHORT), (313.0, 80.0, SHORT), (7.0, 140.0, SHORT), (313.0, 140.0, SHORT)]
    + [(x, 213.0, LONG) for x in (40.0, 120.0, 200.0, 280.0)]
)
LAP_LATCHES = (80.0, 160.0, 240.0)  # x centres, front wall


def laptop(out):
    W, D = 320.0, 220.0
    t = 3.0  # wall
    z0, z1 = LAP_FLOOR, LAP_TOP
    boxes = [
        ((0, 0, 0), (W, D, z0)),  # floor
        ((0, 0, z0), (t, D, z1)),
        ((W - t, 0, z0), (W, D, z1)),
        ((t, 0, z0), (W - t, t, z1)),
        ((t, D - t, z0), (W - t, D, z1)),
    ]
    holes = []
    for x, y, length in LAP_SCREWS:
        boxes.append(((x - 4, y - 4, z0), (x + 4, y + 4, z1)))  # boss
        holes.append(dict(axis="z", at=(x, y), r=1.25, half=4.0, lo=z1 - (length - LAP_COVER), hi=z1))
    cuts = [((x - 5, 0, 10), (x + 5, t, 13)) for x in LAP_LATCHES]  # latch windows
    # SSD: connector block at one end, a standoff with the screw's threaded hole at the other
    ssd_lo, ssd_hi = (150.0, 40.0, 6.0), (230.0, 62.0, 7.5)
    boxes.append(((150, 40, z0), (158, 62, 6.0)))
    boxes.append(((222, 47, z0), (230, 55, 6.0)))
    holes.append(dict(axis="z", at=(226.0, 51.0), r=1.0, half=4.0, lo=3.0, hi=6.0))
    parts = {"base": block(boxes, cuts, holes)}

    cz0, cz1 = z1, z1 + LAP_COVER
    cover_boxes = [((0, 0, cz0), (W, D, cz1))]
    cover_cuts = []
    for x in LAP_LATCHES:
        cover_boxes.append(((x - 7, t, 8.0), (x + 7, 11.0, cz0)))  # hook
        cover_cuts.append(((x - 5, t, 10.0), (x + 5, 11.0, 13.0)))  # its window
    cover_holes = [dict(axis="z", at=(x, y), r=1.25, half=4.0, lo=cz0, hi=cz1) for x, y, _ in LAP_SCREWS]
    parts["cover"] = block(cover_boxes, cover_cuts, cover_holes)

    for k, x in enumerate(LAP_LATCHES, 1):
        parts[f"latch{k}"] = box((x - 5, -2.0, 10.0), (x + 5, 11.0, 13.0))
    for k, (x, y, length) in enumerate(LAP_SCREWS, 1):
        bottom = cz1 - length
        parts[f"screw{k}"] = lathe("z", (x, y), [(bottom, 1.25), (cz1, 1.25), (cz1, 2.5), (cz1 + 1.2, 2.5)])
    parts["tape"] = box((60.0, 160.0, z0), (260.0, 195.0, 3.0))
    parts["battery"] = box((30.0, 150.0, 3.0), (290.0, 205.0, 10.0))
    parts["ssd"] = block([(ssd_lo, ssd_hi)], [], [dict(axis="z", at=(226.0, 51.0), r=1.0, half=4.0, lo=6.0, hi=7.5)])
    parts["ssd_screw"] = lathe("z", (226.0, 51.0), [(3.0, 1.0), (7.5, 1.0), (7.5, 2.0), (8.5, 2.0)])
    save(out, "laptop", parts)


# ---------------------------------------------------------------------------------------
# Cordless drill, side view in x-z (chuck towards +x, handle down), split at y = 0 into a
# left half-shell (y < 0, clamped) and a right half-shell (y > 0). Ten screws go in from the
# right along -y: through the right shell (counterbored, heads 2 mm below its outer face)
# into blind holes of the left shell. Screw 3 lies under the rating label stuck on the right
# shell. The motor (rear of the barrel) and the gearbox in front of it lie in the barrel,
# half in each shell; a steel strap over the motor hooks into slots of the left shell. The
# trigger switch fills the handle. The battery pack slides onto the foot from behind: its
# lips run in grooves of both shells' feet (so it holds the shells together) up to a stop;
# it comes off backwards (-x).

DR_HALF = 30.0
DR_SCREWS = [(14.0, 195.0), (75.0, 195.0), (110.0, 195.0), (160.0, 195.0), (160.0, 160.0),
             (5.0, 170.0), (25.0, 145.0), (55.0, 120.0), (95.0, 80.0), (120.0, 35.0)]
DR_LABELLED = 3  # screw3 is under the label
DR_AXIS = (0.0, 170.0)  # motor/gearbox axis (y, z), along x


def shell(side):
    """The left (side = -1) or right (side = +1) half-shell."""
    H = DR_HALF

    def yr(a, b):  # a y-range given for the right shell, mirrored for the left
        return (a, b) if side > 0 else (-b, -a)

    def bx(x0, x1, y0, y1, z0, z1):
        a, b = yr(y0, y1)
        return ((x0, a, z0), (x1, b, z1))

    boxes = [
        bx(0, 170, 0, H, 140, 200),  # barrel
        bx(50, 100, 0, H, 40, 140),  # handle
        bx(30, 133, 0, H, 25, 40),  # foot
        bx(130, 133, 0, H, 15, 25),  # the pack's stop
    ]
    cuts = [
        bx(10, 150, 0, 20, 150, 190),  # motor and gearbox
        bx(60, 90, 0, 15, 100, 150),  # switch
        bx(30, 130, H - 2, H, 27, 30),  # groove for the pack's lip
    ]
    if side > 0:
        cuts.append(bx(35, 45, 0, 21, 149, 191))  # room for the strap
    else:
        cuts += [bx(35, 45, 0, 10, 149, 150), bx(35, 45, 0, 10, 190, 191)]  # the strap's slots
    holes = []
    for x, z in DR_SCREWS:
        if side > 0:
            holes.append(dict(axis="y", at=(x, z), r=1.5, half=4.0, lo=0.0, hi=25.0))
            holes.append(dict(axis="y", at=(x, z), r=3.0, half=4.0, lo=25.0, hi=H))  # counterbore
        else:
            holes.append(dict(axis="y", at=(x, z), r=1.5, half=4.0, lo=-12.0, hi=0.0))
    return block(boxes, cuts, holes)


def drill(out):
    parts = {"left_shell": shell(-1), "right_shell": shell(+1)}
    for k, (x, z) in enumerate(DR_SCREWS, 1):
        parts[f"screw{k}"] = lathe("y", (x, z), [(-12.0, 1.5), (25.0, 1.5), (25.0, 3.0), (28.0, 3.0)])
    x, z = DR_SCREWS[DR_LABELLED - 1]
    parts["label"] = box((x - 12, DR_HALF, z - 11), (x + 12, DR_HALF + 0.3, z + 4.5))
    parts["strap"] = block([
        ((35, 20, 149), (45, 21, 191)),  # over the motor
        ((35, -10, 149), (45, 20, 150)),  # lower hook, into the left shell's slot
        ((35, -10, 190), (45, 20, 191)),  # upper hook
    ])
    parts["motor"] = lathe("x", DR_AXIS, [(10.0, 20.0), (70.0, 20.0)])
    parts["gearbox"] = lathe("x", DR_AXIS, [(70.0, 20.0), (150.0, 20.0)])
    parts["switch"] = box((60.0, -15.0, 100.0), (90.0, 15.0, 150.0))
    parts["battery_pack"] = block([
        ((30, -35, 0), (130, 35, 25)),  # cells
        ((30, -35, 25), (130, -30, 30)),  # side walls up the foot
        ((30, 30, 25), (130, 35, 30)),
        ((30, -30, 27), (130, -28, 30)),  # lips in the grooves
        ((30, 28, 27), (130, 30, 30)),
    ])
    save(out, "drill", parts)


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else OUT
    laptop(out)
    drill(out)
