#!/usr/bin/env python3
"""Builds the example products' meshes (examples/meshes/<product>/<part>.stl) with manifold3d.

Dimensions in mm, assembled pose, motor axis +z. Fits are zero-clearance as CAD exports them:
a screw and its hole are the same cylinder, so psi needs only the contact tolerance.
Rerun after changing a dimension:  pip install manifold3d numpy && python3 tools/make_example_meshes.py
"""
import math
import os
import struct

import numpy as np
from manifold3d import Manifold

OUT = os.path.join(os.path.dirname(__file__), "..", "examples", "meshes")


def cyl(r, z0, z1, n=64, x=0.0, y=0.0):
    return Manifold.cylinder(z1 - z0, r, r, n).translate((x, y, z0))


def ring(count, radius, phase=0.0):
    return [(radius * math.cos(phase + 2 * math.pi * k / count), radius * math.sin(phase + 2 * math.pi * k / count)) for k in range(count)]


def screw(x, y, z0, z_head, r, head_r, head_h):
    return cyl(r, z0, z_head, 24, x, y) + cyl(head_r, z_head, z_head + head_h, 24, x, y)


def write_stl(path, solid):
    mesh = solid.to_mesh()
    v = np.asarray(mesh.vert_properties)[:, :3]
    t = np.asarray(mesh.tri_verts)
    with open(path, "wb") as f:
        f.write(b"dsm example mesh".ljust(80, b" "))
        f.write(struct.pack("<I", len(t)))
        for a, b, c in t:
            pa, pb, pc = v[a], v[b], v[c]
            n = np.cross(pb - pa, pc - pa)
            n = n / (np.linalg.norm(n) or 1.0)
            f.write(struct.pack("<12fH", *n, *pa, *pb, *pc, 0))


def save(product, parts):
    folder = os.path.join(OUT, product)
    os.makedirs(folder, exist_ok=True)
    for name, solid in parts.items():
        assert solid.volume() > 0, name
        write_stl(os.path.join(folder, f"{name}.stl"), solid)


def motor_one_lid():
    holes = ring(4, 50.0)
    housing = cyl(55, 0, 120) - cyl(45, 6, 121) - cyl(8, 2, 7)
    for x, y in holes:
        housing -= cyl(2.5, 105, 121, 24, x, y)
    lid = cyl(55, 120, 126) + (cyl(45, 112, 120) - cyl(35, 111, 121)) - cyl(8, 100, 130)
    for x, y in holes:
        lid -= cyl(2.5, 100, 130, 24, x, y)
    parts = {
        "housing": housing,
        "stator": cyl(45, 6, 86) - cyl(30, 5, 87),
        "rotor": cyl(28, 10, 108) + cyl(8, 2, 126),
        "lid": lid,
    }
    for k, (x, y) in enumerate(holes, 1):
        parts[f"screw{k}"] = screw(x, y, 108, 126, 2.5, 4.5, 3.5)
    save("motor_one_lid", parts)


def motor_two_lids():
    large = ring(2, 50.0)
    small = ring(3, 33.0, math.pi / 2)
    housing = cyl(55, 0, 120) - cyl(45, 6, 121) - cyl(30, -1, 7)
    for x, y in large:
        housing -= cyl(3, 105, 121, 24, x, y)
    for x, y in small:
        housing -= cyl(2, -1, 10, 24, x, y)
    large_lid = cyl(55, 120, 126) + (cyl(45, 112, 120) - cyl(35, 111, 121)) - cyl(6, 100, 130)
    for x, y in large:
        large_lid -= cyl(3, 100, 130, 24, x, y)
    small_lid = cyl(38, -5, 0) - cyl(6, -10, 5)
    for x, y in small:
        small_lid -= cyl(2, -10, 5, 24, x, y)
    parts = {
        "housing": housing,
        "stator": cyl(45, 20, 100) - cyl(30, 19, 101),
        "rotor": cyl(28, 12, 108) + cyl(6, -5, 126),
        "large_lid": large_lid,
        "small_lid": small_lid,
    }
    for k, (x, y) in enumerate(large, 1):
        parts[f"screw{k}"] = screw(x, y, 108, 126, 3, 5.5, 4)
    for k, (x, y) in enumerate(small, 3):
        # Screws 3-5 come from below: head under the small lid, shank up into the end wall.
        parts[f"screw{k}"] = cyl(2, -5, 8, 24, x, y) + cyl(3.5, -8, -5, 24, x, y)
    save("motor_two_lids", parts)


def angle_grinder():
    holes = ring(4, 28.0, math.pi / 4)
    body = cyl(30, 0, 150) - cyl(25, 6, 151)
    head = cyl(34, 150, 190) - cyl(22, 155, 191) - cyl(6, 149, 156)
    # The handle's threaded hole runs through the wall into the bore.
    head -= Manifold.cylinder(16, 5, 5, 24).rotate((0, 90, 0)).translate((20, 0, 172))
    for x, y in holes:
        head -= cyl(2, 178, 191, 24, x, y)
    cover = cyl(34, 190, 195) + (cyl(22, 187, 190) - cyl(16, 186, 191))
    for x, y in holes:
        cover -= cyl(2, 180, 200, 24, x, y)
    handle = Manifold.cylinder(90, 12, 12, 32).rotate((0, 90, 0)).translate((34, 0, 172))
    handle += Manifold.cylinder(12, 5, 5, 24).rotate((0, 90, 0)).translate((22, 0, 172))
    # The gear head is cast with the body (one housing, held by the cell's fixture): the
    # gearbox leaves upwards, through the cover, once its four screws are out.
    parts = {
        "body": body + head,
        "motor": cyl(24, 6, 100),
        "gearbox": cyl(21, 156, 186) + cyl(6, 150, 156, 24),
        "cover": cover,
        "handle": handle,
    }
    for k, (x, y) in enumerate(holes, 1):
        parts[f"screw{k}"] = screw(x, y, 180, 195, 2, 3.5, 3)
    save("angle_grinder", parts)


def lid_family():
    """One lid held by up to 20 identical screws (the N-screw planner benchmark): a cup, a
    core inside it (the target), a lid on the cup's rim with 20 holes, screws 1-20."""
    holes = ring(20, 55.0)
    housing = cyl(60, 0, 60) - cyl(50, 10, 61)
    lid = cyl(60, 60, 65)
    for x, y in holes:
        housing -= cyl(2, 50, 61, 24, x, y)
        lid -= cyl(2, 59, 66, 24, x, y)
    parts = {"housing": housing, "core": cyl(50, 10, 60), "lid": lid}
    for k, (x, y) in enumerate(holes, 1):
        parts[f"screw{k}"] = screw(x, y, 50, 65, 2, 3.5, 3)
    save("lid_family", parts)


if __name__ == "__main__":
    lid_family()
    motor_one_lid()
    motor_two_lids()
    angle_grinder()
