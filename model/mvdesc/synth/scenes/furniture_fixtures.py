"""Furniture builders of kitchens, bathrooms, labs, store rooms and halls: fridges, stoves,
bathtubs, toilets, washbasins, lab benches, metal racks, hall benches, coat stands and box
stacks. The same contract as :mod:`.furniture_home`: draw inside ``fp``, return the surfaces."""

from __future__ import annotations

import numpy as np

from .furniture_home import _legs
from .geometry import Footprint, Surface, _local
from .mesh import _blob_mesh, _o3d, _place, _segment


def _fridge(b, rng, fp: Footprint) -> list[Surface]:
    h = rng.uniform(1.5, 1.95)
    b.obox([fp.cx, fp.cy, h / 2], [2 * fp.a, 2 * fp.b, h], fp.yaw)
    split = h * rng.uniform(0.3, 0.45)
    b.obox([*_local(fp, 0.0, -fp.b - 0.005), split + 0.005], [2 * fp.a - 0.01, 0.012, 0.01], fp.yaw)  # door gap
    for z0, z1 in ((split * 0.3, split * 0.8), (split + 0.15, split + 0.55)):
        _segment(b, [*_local(fp, fp.a - 0.06, -fp.b - 0.04), z0], [*_local(fp, fp.a - 0.06, -fp.b - 0.04), z1], 0.012)
    return [Surface(fp.cx, fp.cy, h, fp.a - 0.03, fp.b - 0.03, fp.yaw, 0.35)]


def _stove(b, rng, fp: Footprint) -> list[Surface]:
    h = 0.9
    b.obox([fp.cx, fp.cy, h / 2], [2 * fp.a, 2 * fp.b, h], fp.yaw)
    b.obox([*_local(fp, 0.0, -fp.b - 0.01), 0.45], [2 * fp.a - 0.08, 0.02, 0.45], fp.yaw)  # oven door
    _segment(b, [*_local(fp, -fp.a + 0.08, -fp.b - 0.05), 0.72], [*_local(fp, fp.a - 0.08, -fp.b - 0.05), 0.72], 0.01)
    for su in (-1, 1):
        for sv in (-1, 1):
            b.cylinder([*_local(fp, su * fp.a * 0.45, sv * fp.b * 0.45), h + 0.01], rng.uniform(0.07, 0.1), 0.02, resolution=20)
    if rng.random() < 0.6:  # a pot on a burner
        b.cylinder([*_local(fp, -fp.a * 0.45, -fp.b * 0.45), h + 0.1], 0.1, 0.16, resolution=20)
    b.obox([*_local(fp, 0.0, fp.b - 0.04), h + 0.1], [2 * fp.a, 0.06, 0.2], fp.yaw)  # back panel
    return []


def _bathtub(b, rng, fp: Footprint) -> list[Surface]:
    """A tub against the wall: a box shell with a rounded rim, a tap."""
    h = rng.uniform(0.5, 0.6)
    w = 0.07
    for su in (-1, 1):
        b.obox([*_local(fp, su * (fp.a - w / 2), 0.0), h / 2], [w, 2 * fp.b, h], fp.yaw)
    for sv in (-1, 1):
        b.obox([*_local(fp, 0.0, sv * (fp.b - w / 2)), h / 2], [2 * fp.a - 2 * w, w, h], fp.yaw)
    b.obox([fp.cx, fp.cy, 0.05], [2 * fp.a - 2 * w, 2 * fp.b - 2 * w, 0.1], fp.yaw)
    b.cylinder([*_local(fp, fp.a - 0.05, 0.0), h + 0.08], 0.015, 0.16)
    b.add(_o3d().geometry.TriangleMesh.create_torus(0.05, 0.012, 16, 6),
          _place([*_local(fp, fp.a - 0.1, 0.0), h + 0.16], fp.yaw, np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])))
    return [Surface(*_local(fp, fp.a - 0.035, 0.0), h, 0.02, fp.b - 0.1, fp.yaw, 0.3)]


def _toilet(b, rng, fp: Footprint) -> list[Surface]:
    """A toilet: bowl (a squashed cylinder), seat ring, cistern against the wall at +v."""
    o3d = _o3d()
    bowl = o3d.geometry.TriangleMesh.create_cylinder(0.19, 0.38, 24, 1)
    t = _place([*_local(fp, 0.0, -0.05), 0.19], fp.yaw) @ np.diag([1.0, 1.35, 1.0, 1.0])
    b.add(bowl, t)
    ring = o3d.geometry.TriangleMesh.create_torus(0.16, 0.03, 24, 8)
    b.add(ring, _place([*_local(fp, 0.0, -0.08), 0.41], fp.yaw) @ np.diag([1.0, 1.3, 1.0, 1.0]))
    b.obox([*_local(fp, 0.0, fp.b - 0.09), 0.6], [0.42, 0.18, 0.4], fp.yaw)
    return [Surface(*_local(fp, 0.0, fp.b - 0.09), 0.8, 0.15, 0.05, fp.yaw, 0.3)]


def _washbasin(b, rng, fp: Footprint) -> list[Surface]:
    """A basin on a pedestal or a vanity unit, a mirror and a tap."""
    h = rng.uniform(0.8, 0.88)
    if rng.random() < 0.5:
        b.cylinder([*_local(fp, 0.0, 0.05), h / 2], 0.08, h, resolution=16)
    else:
        b.obox([fp.cx, fp.cy, h / 2 - 0.05], [2 * fp.a, 2 * fp.b, h - 0.1], fp.yaw)
    bowl = _o3d().geometry.TriangleMesh.create_sphere(1.0, 14)
    b.add(bowl, _place([fp.cx, fp.cy, h - 0.04], fp.yaw) @ np.diag([fp.a * 0.9, fp.b * 0.9, 0.1, 1.0]))
    b.obox([fp.cx, fp.cy, h], [2 * fp.a, 2 * fp.b, 0.03], fp.yaw)
    _segment(b, [*_local(fp, 0.0, fp.b - 0.06), h], [*_local(fp, 0.0, fp.b - 0.06), h + 0.18], 0.014)
    _segment(b, [*_local(fp, 0.0, fp.b - 0.06), h + 0.18], [*_local(fp, 0.0, fp.b - 0.2), h + 0.16], 0.012)
    b.obox([*_local(fp, 0.0, fp.b + 0.005), h + 0.55], [2 * fp.a, 0.012, rng.uniform(0.5, 0.8)], fp.yaw)
    return [Surface(*_local(fp, 0.0, -fp.b * 0.6), h + 0.015, fp.a - 0.05, fp.b * 0.3, fp.yaw, 0.3)]


def _lab_bench(b, rng, fp: Footprint) -> list[Surface]:
    """A long bench on a steel frame (thin tubes), a reagent shelf above on posts."""
    h = rng.uniform(0.88, 0.95)
    b.obox([fp.cx, fp.cy, h - 0.02], [2 * fp.a, 2 * fp.b, 0.04], fp.yaw)
    for su in (-1, 1):
        for sv in (-1, 1):
            xy = _local(fp, su * (fp.a - 0.04), sv * (fp.b - 0.04))
            _segment(b, [*xy, 0.0], [*xy, h - 0.04], 0.018)
        a0, a1 = _local(fp, su * (fp.a - 0.04), -fp.b + 0.04), _local(fp, su * (fp.a - 0.04), fp.b - 0.04)
        _segment(b, [*a0, 0.15], [*a1, 0.15], 0.012)
    if rng.random() < 0.6:
        c = _local(fp, -fp.a * 0.5, 0.0)
        b.obox([*c, (h - 0.04) / 2], [0.5, 2 * fp.b - 0.06, h - 0.1], fp.yaw)
    surfaces = [Surface(fp.cx, fp.cy, h, fp.a - 0.05, fp.b - 0.05, fp.yaw, 0.45)]
    if rng.random() < 0.7:
        zs = h + rng.uniform(0.45, 0.6)
        for su in (-1, 0, 1):
            xy = _local(fp, su * (fp.a - 0.05), fp.b - 0.1)
            _segment(b, [*xy, h], [*xy, zs + 0.4], 0.01)
        for z in (zs, zs + 0.35):
            b.obox([*_local(fp, 0.0, fp.b - 0.12), z], [2 * fp.a - 0.04, 0.22, 0.02], fp.yaw)
        surfaces.append(Surface(*_local(fp, 0.0, fp.b - 0.12), zs + 0.01, fp.a - 0.08, 0.08, fp.yaw, 0.3))
    return surfaces


def _rack(b, rng, fp: Footprint) -> list[Surface]:
    """Open metal shelving: four thin posts, wire-like shelves (a deck and two rails each)."""
    h = rng.uniform(1.5, 2.2)
    for su in (-1, 1):
        for sv in (-1, 1):
            xy = _local(fp, su * (fp.a - 0.015), sv * (fp.b - 0.015))
            _segment(b, [*xy, 0.0], [*xy, h], 0.012)
    levels = int(rng.integers(3, 6))
    surfaces = []
    for k in range(levels):
        z = 0.12 + k * (h - 0.2) / (levels - 1)
        b.obox([fp.cx, fp.cy, z], [2 * fp.a - 0.02, 2 * fp.b - 0.02, 0.012], fp.yaw)
        for sv in (-1, 1):
            _segment(b, [*_local(fp, -fp.a, sv * fp.b), z + 0.02], [*_local(fp, fp.a, sv * fp.b), z + 0.02], 0.006)
        if k < levels - 1:
            surfaces.append(Surface(fp.cx, fp.cy, z + 0.006, fp.a - 0.04, fp.b - 0.03, fp.yaw, (h - 0.2) / (levels - 1) - 0.04))
    return surfaces


def _bench(b, rng, fp: Footprint) -> list[Surface]:
    """A hall bench: slatted seat on legs, a shoe shelf below."""
    h = rng.uniform(0.42, 0.48)
    slats = int(rng.integers(3, 6))
    for k in range(slats):
        v = -fp.b + (k + 0.5) * 2 * fp.b / slats
        b.obox([*_local(fp, 0.0, v), h - 0.015], [2 * fp.a, 2 * fp.b / slats - 0.01, 0.03], fp.yaw)
    _legs(b, fp, h - 0.03, 0.04, rng, False, 0.02)
    b.obox([fp.cx, fp.cy, 0.12], [2 * fp.a - 0.08, 2 * fp.b - 0.04, 0.02], fp.yaw)
    return [Surface(fp.cx, fp.cy, 0.13, fp.a - 0.06, fp.b - 0.04, fp.yaw, h - 0.18)]


def _coat_rack(b, rng, fp: Footprint) -> list[Surface]:
    """A coat stand: a thin pole on a tripod with hooks, a coat or bag hung on some."""
    h = rng.uniform(1.6, 1.85)
    _segment(b, [fp.cx, fp.cy, 0.02], [fp.cx, fp.cy, h], 0.016)
    for k in range(3):
        ang = 2 * np.pi * k / 3 + fp.yaw
        _segment(b, [fp.cx, fp.cy, 0.12], [fp.cx + 0.25 * np.cos(ang), fp.cy + 0.25 * np.sin(ang), 0.0], 0.012)
    for k in range(int(rng.integers(3, 7))):
        ang = rng.uniform(0, 2 * np.pi)
        top = np.array([fp.cx, fp.cy, h - 0.08])
        tip = top + [0.12 * np.cos(ang), 0.12 * np.sin(ang), 0.08]
        _segment(b, top, tip, 0.007)
        if rng.random() < 0.4:  # something hanging: an irregular lump
            _blob_mesh(b, rng, tip - [0.0, 0.0, 0.35], np.array([0.18, 0.12, 0.35]))
    return []


def _box_stack(b, rng, fp: Footprint) -> list[Surface]:
    """Cardboard boxes stacked on the floor (store rooms), slightly misaligned."""
    z = 0.0
    a, bb = fp.a, fp.b
    for _ in range(int(rng.integers(1, 5))):
        hh = rng.uniform(0.2, 0.5)
        aa, bbb = a * rng.uniform(0.7, 1.0), bb * rng.uniform(0.7, 1.0)
        b.obox([fp.cx + rng.normal(0, 0.02), fp.cy + rng.normal(0, 0.02), z + hh / 2], [2 * aa, 2 * bbb, hh],
               fp.yaw + rng.normal(0, 0.1))
        z += hh
        a, bb = aa, bbb
        if z > 1.6:
            break
    return [Surface(fp.cx, fp.cy, z, a * 0.8, bb * 0.8, fp.yaw, 0.3)]
