"""Clutter: small objects of many shapes (boxes, cylinders, spheres, cones, tori, polyhedra,
bottles, mugs, books, bowls, plates, cables, flasks, towels, sprays, irregular lumps) scattered on
the furniture's surfaces and the floor, and the wall items (pictures, a TV, wall shelves with
clutter on them, clocks). The registry's order is part of every room's random draws: keep it."""

from __future__ import annotations

import numpy as np

from .geometry import Surface
from .mesh import _STAND, MeshBuilder, _blob_mesh, _o3d, _place, _segment
from .shell import Opening, _wall_box, _wall_frame

# Each clutter builder puts one small object standing at (x, y, z) with at most ``max_h`` of
# height, scaled by ``s``, turned by ``yaw``; it returns the object's footprint radius (0: none made).


def _c_box(b, rng, x, y, z, max_h, s, yaw):
    size = rng.uniform(0.04, 0.3, 3) * s
    size[2] = min(size[2], max_h)
    b.obox([x, y, z + size[2] / 2], size, yaw)
    return float(np.hypot(*size[:2]) / 2)


def _c_cylinder(b, rng, x, y, z, max_h, s, yaw):  # can, tin, vase
    r, hh = rng.uniform(0.025, 0.12) * s, min(rng.uniform(0.05, 0.35) * s, max_h)
    b.cylinder([x, y, z + hh / 2], r, hh, resolution=14)
    return r


def _c_sphere(b, rng, x, y, z, max_h, s, yaw):  # ball
    r = min(rng.uniform(0.03, 0.13) * s, max_h / 2)
    b.add(_o3d().geometry.TriangleMesh.create_sphere(r, 10), _place([x, y, z + r]))
    return r


def _c_cone(b, rng, x, y, z, max_h, s, yaw):
    r, hh = rng.uniform(0.03, 0.12) * s, min(rng.uniform(0.06, 0.3) * s, max_h)
    b.add(_o3d().geometry.TriangleMesh.create_cone(r, hh, 14, 1), _place([x, y, z]))
    return r


def _c_torus(b, rng, x, y, z, max_h, s, yaw):  # lying flat or standing
    R, r = rng.uniform(0.04, 0.12) * s, rng.uniform(0.012, 0.04) * s
    torus = _o3d().geometry.TriangleMesh.create_torus(R, r, 20, 8)
    if rng.random() < 0.5 or 2 * (R + r) > max_h:
        b.add(torus, _place([x, y, z + r], yaw))
    else:
        b.add(torus, _place([x, y, z + R + r], yaw, _STAND))
    return R + r


def _c_bottle(b, rng, x, y, z, max_h, s, yaw):
    r, hh = rng.uniform(0.03, 0.05) * s, min(rng.uniform(0.15, 0.3) * s, max_h - 0.08)
    if hh < 0.05:
        return 0.0
    b.cylinder([x, y, z + hh / 2], r, hh, resolution=14)
    b.add(_o3d().geometry.TriangleMesh.create_cone(r, 0.06, 14, 1), _place([x, y, z + hh]))
    b.cylinder([x, y, z + hh + 0.06], r * 0.35, 0.04, resolution=10)
    return r


def _c_mug(b, rng, x, y, z, max_h, s, yaw):
    r, hh = rng.uniform(0.035, 0.05), rng.uniform(0.08, 0.11)
    b.cylinder([x, y, z + hh / 2], r, hh, resolution=16)
    c, sn = np.cos(yaw), np.sin(yaw)
    b.add(_o3d().geometry.TriangleMesh.create_torus(hh * 0.3, 0.008, 14, 6), _place([x + c * r, y + sn * r, z + hh / 2], yaw, _STAND))
    return r + hh * 0.3


def _c_book_stack(b, rng, x, y, z, max_h, s, yaw):
    zz = z
    for _ in range(int(rng.integers(2, 7))):
        t = rng.uniform(0.015, 0.05)
        if zz + t - z > max_h:
            break
        b.obox([x, y, zz + t / 2], [rng.uniform(0.14, 0.3), rng.uniform(0.1, 0.22), t], yaw + rng.normal(0, 0.15))
        zz += t
    return 0.18


def _c_polyhedron(b, rng, x, y, z, max_h, s, yaw):
    r = min(rng.uniform(0.04, 0.12) * s, max_h / 2)
    tm = _o3d().geometry.TriangleMesh
    m = [tm.create_icosahedron, tm.create_octahedron, tm.create_tetrahedron][int(rng.integers(0, 3))](r)
    lo = np.asarray(m.vertices)[:, 2].min()
    b.add(m, _place([x, y, z - lo], yaw))
    return r


def _c_book_row(b, rng, x, y, z, max_h, s, yaw):  # upright books in a row
    hh = min(rng.uniform(0.18, 0.3), max_h)
    c, sn = np.cos(yaw), np.sin(yaw)
    off = 0.0
    for _ in range(int(rng.integers(3, 10))):
        t = rng.uniform(0.015, 0.045)
        bh = hh * rng.uniform(0.8, 1.0)
        b.obox([x + c * off, y + sn * off, z + bh / 2], [t, rng.uniform(0.12, 0.2), bh], yaw)
        off += t + 0.002
    return off / 2 + 0.1


def _c_capsule(b, rng, x, y, z, max_h, s, yaw):  # a cylinder with sphere caps, lying
    r, L = rng.uniform(0.02, 0.05) * s, rng.uniform(0.08, 0.25) * s
    b.cylinder([x, y, z + r], r, L, yaw, np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]]), resolution=12)
    c, sn = np.cos(yaw), np.sin(yaw)
    for e in (-1, 1):
        b.add(_o3d().geometry.TriangleMesh.create_sphere(r, 8), _place([x + e * c * L / 2, y + e * sn * L / 2, z + r]))
    return L / 2 + r


def _c_blob(b, rng, x, y, z, max_h, s, yaw):  # a bag, a cushion, a stone: irregular and curved
    half = rng.uniform(0.04, 0.16, 3) * s
    half[2] = min(half[2], max_h / 2.5)
    _blob_mesh(b, rng, [x, y, z + half[2]], half, bottom=z)
    return float(max(half[0], half[1]) * 1.2)


def _c_bowl(b, rng, x, y, z, max_h, s, yaw):  # an open curved shell: bowl or pot
    r = rng.uniform(0.06, 0.16) * s
    m = _o3d().geometry.TriangleMesh.create_sphere(1.0, 16)
    v = np.asarray(m.vertices)
    keep = v[:, 2] <= rng.uniform(0.0, 0.4)
    tri = np.asarray(m.triangles)
    tri = tri[keep[tri].all(1)]
    m.triangles = _o3d().utility.Vector3iVector(tri)
    depth = min(r * rng.uniform(0.5, 1.0), max_h)
    b.add(m, _place([x, y, z + depth]) @ np.diag([r, r, depth, 1.0]))
    return r


def _c_plate(b, rng, x, y, z, max_h, s, yaw):  # plates, a stack of them, or a tray
    r = rng.uniform(0.08, 0.14)
    n = int(rng.integers(1, 6))
    for k in range(n):
        b.cylinder([x, y, z + 0.006 + k * 0.012], r, 0.01, resolution=24)
    return r


def _c_cable(b, rng, x, y, z, max_h, s, yaw):  # a thin cable or hose lying in loose curves
    p = np.array([x, y, z + 0.006])
    heading = yaw
    r = rng.uniform(0.003, 0.008)
    for _ in range(int(rng.integers(6, 16))):
        heading += rng.normal(0, 0.6)
        q = p + rng.uniform(0.03, 0.08) * np.array([np.cos(heading), np.sin(heading), 0.0])
        _segment(b, p, q, r, resolution=6)
        p = q
    return 0.15


def _c_flask(b, rng, x, y, z, max_h, s, yaw):  # a conical flask with a neck, or a beaker
    r = rng.uniform(0.03, 0.07)
    hh = min(rng.uniform(0.08, 0.18), max_h - 0.05)
    if hh < 0.04:
        return 0.0
    if rng.random() < 0.5:
        b.add(_o3d().geometry.TriangleMesh.create_cone(r, hh, 16, 1), _place([x, y, z]))
        b.cylinder([x, y, z + hh * 0.8 + 0.03], r * 0.25, 0.08, resolution=10)
    else:
        b.cylinder([x, y, z + hh / 2], r, hh, resolution=16)
    return r


def _c_tube_rack(b, rng, x, y, z, max_h, s, yaw):  # a rack of thin upright tubes
    n = int(rng.integers(3, 9))
    c, sn = np.cos(yaw), np.sin(yaw)
    b.obox([x, y, z + 0.03], [0.03 * n + 0.02, 0.05, 0.012], yaw)
    for k in range(n):
        off = (k - (n - 1) / 2) * 0.03
        _segment(b, [x + c * off, y + sn * off, z], [x + c * off, y + sn * off, z + min(0.12, max_h)], 0.007)
    return 0.03 * n / 2 + 0.05


def _c_towel(b, rng, x, y, z, max_h, s, yaw):  # a folded cloth: a thin, slightly rumpled slab
    a, bb = rng.uniform(0.1, 0.25), rng.uniform(0.08, 0.2)
    t = rng.uniform(0.01, 0.04)
    b.obox([x, y, z + t / 2], [2 * a, 2 * bb, t], yaw)
    _blob_mesh(b, rng, [x, y, z + t], np.array([a * 0.6, bb * 0.6, t * 0.8]), bottom=z)
    return float(np.hypot(a, bb))


def _c_spray(b, rng, x, y, z, max_h, s, yaw):  # a bottle with a trigger head
    r = rng.uniform(0.03, 0.045)
    hh = min(rng.uniform(0.15, 0.22), max_h - 0.08)
    if hh < 0.06:
        return 0.0
    b.cylinder([x, y, z + hh / 2], r, hh, resolution=14)
    b.obox([x, y, z + hh + 0.04], [0.035, 0.05, 0.08], yaw)
    _segment(b, [x, y, z + hh + 0.07], [x + 0.07 * np.cos(yaw), y + 0.07 * np.sin(yaw), z + hh + 0.07], 0.008)
    return r + 0.05


CLUTTER = {
    "box": _c_box, "cylinder": _c_cylinder, "sphere": _c_sphere, "cone": _c_cone, "torus": _c_torus,
    "bottle": _c_bottle, "mug": _c_mug, "book_stack": _c_book_stack, "polyhedron": _c_polyhedron,
    "book_row": _c_book_row, "capsule": _c_capsule, "blob": _c_blob, "bowl": _c_bowl, "plate": _c_plate,
    "cable": _c_cable, "flask": _c_flask, "tube_rack": _c_tube_rack, "towel": _c_towel, "spray": _c_spray,
}


def _clutter_item(b: MeshBuilder, rng, x, y, z, max_h: float, scale: float = 1.0,
                  weights: dict[str, float] | None = None) -> float:
    """One small object of a kind drawn from ``weights`` (default: every kind alike) standing at
    (x, y, z); returns its footprint radius."""
    kinds = list(weights) if weights else list(CLUTTER)
    p = np.array([weights[k] for k in kinds], float) if weights else np.ones(len(kinds))
    kind = kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
    yaw = float(rng.uniform(0, 2 * np.pi))
    return CLUTTER[kind](b, rng, x, y, z, max_h, scale, yaw)


def _scatter(b: MeshBuilder, rng, surf: Surface, density: float, weights: dict[str, float] | None = None) -> int:
    area = 4 * surf.a * surf.b
    n = int(rng.poisson(density * area))
    taken: list[tuple[float, float, float]] = []
    made = 0
    for _ in range(n):
        u, v = rng.uniform(-surf.a, surf.a), rng.uniform(-surf.b, surf.b)
        c, s = np.cos(surf.yaw), np.sin(surf.yaw)
        x, y = surf.cx + c * u - s * v, surf.cy + s * u + c * v
        if any(np.hypot(x - px, y - py) < pr + 0.08 for px, py, pr in taken):
            continue
        r = _clutter_item(b, rng, x, y, surf.z, surf.clearance, scale=min(1.0, 2 * min(surf.a, surf.b) / 0.3 + 0.3),
                          weights=weights)
        if r > 0:
            taken.append((x, y, r))
            made += 1
    return made


def _wall_items(b: MeshBuilder, rng, w, d, h, openings: list[Opening]) -> int:
    made = 0
    for wall in range(4):
        frame = _wall_frame(wall, w, d)
        o, s, n, length = frame
        for _ in range(int(rng.integers(2, 7))):
            kind = int(rng.integers(0, 4))
            if kind == 0:  # picture / poster
                ww, hh = rng.uniform(0.2, 1.2), rng.uniform(0.2, 0.9)
                depth = rng.uniform(0.01, 0.04)
            elif kind == 1:  # TV
                ww = rng.uniform(0.8, 1.4)
                hh, depth = ww * 0.58, 0.05
            elif kind == 2:  # wall shelf
                ww, hh, depth = rng.uniform(0.5, 1.2), 0.025, rng.uniform(0.18, 0.28)
            else:  # clock
                ww = hh = 2 * rng.uniform(0.12, 0.2)
                depth = 0.04
            sc = rng.uniform(ww / 2 + 0.1, length - ww / 2 - 0.1) if length > ww + 0.2 else None
            zc = rng.uniform(1.0, min(2.0, h - hh / 2 - 0.2))
            if sc is None or any(op.wall == wall and op.s0 - 0.1 < sc + ww / 2 and sc - ww / 2 < op.s1 + 0.1 for op in openings):
                continue
            if kind == 3:
                c = o + s * sc - n * depth / 2
                tilt = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]) if abs(s[0]) > 0.5 else \
                    np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])
                b.cylinder([*c, zc], ww / 2, depth, tilt=tilt, resolution=24)
            else:
                _wall_box(b, frame, sc - ww / 2, sc + ww / 2, zc - hh / 2, zc + hh / 2, -depth, 0.0)
                if kind == 2:
                    c = o + s * sc - n * depth / 2
                    surf = Surface(c[0], c[1], zc + hh / 2, ww / 2 - 0.03, depth / 2 - 0.02,
                                   float(np.arctan2(s[1], s[0])), 0.3)
                    _scatter(b, rng, surf, 12.0)
            made += 1
    return made
