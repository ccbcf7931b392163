"""Furniture builders of living spaces: tables, chairs, dining groups, desks, shelves, cabinets,
counters, sofas, beds, lamps, plants, wardrobes, armchairs, coffee tables and stools.

Each builder draws one item into a :class:`~.mesh.MeshBuilder` inside its floor footprint
``fp`` (the local axes u = first, v = second; items against a wall have their back at +v) and
returns the surfaces clutter may stand on."""

from __future__ import annotations

import numpy as np

from .geometry import Footprint, Surface, _local
from .mesh import MeshBuilder, _o3d, _place, _segment


def _legs(b: MeshBuilder, fp: Footprint, height: float, inset: float, rng, round_legs: bool, r: float = 0.025) -> None:
    for su in (-1, 1):
        for sv in (-1, 1):
            xy = _local(fp, su * (fp.a - inset), sv * (fp.b - inset))
            if round_legs:
                b.cylinder([*xy, height / 2], r, height, resolution=10)
            else:
                b.obox([*xy, height / 2], [2 * r, 2 * r, height], fp.yaw)


def _table(b, rng, fp: Footprint, height: float | None = None) -> list[Surface]:
    h = height or rng.uniform(0.70, 0.78)
    top = rng.uniform(0.025, 0.05)
    round_top = rng.random() < 0.25 and abs(fp.a - fp.b) < 0.15
    if round_top:
        r = min(fp.a, fp.b)
        b.cylinder([fp.cx, fp.cy, h - top / 2], r, top, resolution=32)
        b.cylinder([fp.cx, fp.cy, (h - top) / 2], rng.uniform(0.03, 0.06), h - top)
        b.cylinder([fp.cx, fp.cy, 0.015], r * 0.5, 0.03, resolution=24)
        return [Surface(fp.cx, fp.cy, h, r * 0.65, r * 0.65, fp.yaw, 0.6)]
    b.obox([fp.cx, fp.cy, h - top / 2], [2 * fp.a, 2 * fp.b, top], fp.yaw)
    _legs(b, fp, h - top, rng.uniform(0.04, 0.1), rng, rng.random() < 0.4, rng.uniform(0.018, 0.035))
    if rng.random() < 0.5:  # apron
        b.obox([fp.cx, fp.cy, h - top - 0.05], [2 * fp.a - 0.12, 2 * fp.b - 0.12, 0.1], fp.yaw)
    return [Surface(fp.cx, fp.cy, h, fp.a - 0.05, fp.b - 0.05, fp.yaw, 0.6)]


def _chair(b, rng, x, y, yaw) -> Footprint:
    """A chair facing +u (its own first axis) from (x, y)."""
    s = rng.uniform(0.2, 0.25)
    fp = Footprint(x, y, s, s, yaw)
    seat_h = rng.uniform(0.42, 0.48)
    b.obox([x, y, seat_h - 0.02], [2 * s, 2 * s, 0.04], yaw)
    _legs(b, fp, seat_h - 0.04, 0.03, rng, rng.random() < 0.5, 0.015)
    back_h = rng.uniform(0.35, 0.55)
    bc = _local(fp, -s + 0.02, 0.0)
    if rng.random() < 0.5:
        b.obox([*bc, seat_h + back_h / 2], [0.03, 2 * s, back_h], yaw)
    else:  # slats
        for k in range(3):
            pc = _local(fp, -s + 0.02, (k - 1) * s * 0.6)
            b.obox([*pc, seat_h + back_h / 2], [0.025, 0.04, back_h], yaw)
        b.obox([*bc, seat_h + back_h - 0.03], [0.03, 2 * s, 0.06], yaw)
    return fp


def _dining(b, rng, fp: Footprint) -> list[Surface]:
    """A table with chairs around it: fp is the whole group's footprint."""
    table = Footprint(fp.cx, fp.cy, fp.a - 0.45, fp.b - 0.45, fp.yaw)
    surfaces = _table(b, rng, table)
    for side in range(4):
        along = table.b if side % 2 == 0 else table.a
        n = int(max(1, min(3, (2 * along) // 0.6)))
        for k in range(n):
            if rng.random() < 0.3:
                continue
            off = (k - (n - 1) / 2) * (2 * along / n)
            pull = rng.uniform(0.15, 0.35)
            if side == 0:
                u, v, yaw = table.a + pull, off, np.pi
            elif side == 1:
                u, v, yaw = off, table.b + pull, -np.pi / 2
            elif side == 2:
                u, v, yaw = -table.a - pull, off, 0.0
            else:
                u, v, yaw = off, -table.b - pull, np.pi / 2
            xy = _local(fp, u, v)
            _chair(b, rng, xy[0], xy[1], fp.yaw + yaw + rng.normal(0, 0.15))
    return surfaces


def _desk(b, rng, fp: Footprint) -> list[Surface]:
    h = rng.uniform(0.72, 0.76)
    b.obox([fp.cx, fp.cy, h - 0.015], [2 * fp.a, 2 * fp.b, 0.03], fp.yaw)
    side_w = rng.uniform(0.35, 0.45)
    for su in (-1, 1):
        if su == 1 and rng.random() < 0.5:  # drawer unit on one side
            c = _local(fp, fp.a - side_w / 2, 0.0)
            b.obox([*c, (h - 0.03) / 2], [side_w, 2 * fp.b - 0.04, h - 0.03], fp.yaw)
            for k in range(3):
                hc = _local(fp, fp.a - side_w / 2, -fp.b + 0.01)
                b.obox([*hc, 0.15 + k * (h - 0.2) / 3 + 0.1], [0.1, 0.02, 0.015], fp.yaw)
        else:
            c = _local(fp, su * (fp.a - 0.015), 0.0)
            b.obox([*c, (h - 0.03) / 2], [0.03, 2 * fp.b - 0.04, h - 0.03], fp.yaw)
    # a chair in front (the desk's front is -v)
    cxy = _local(fp, rng.uniform(-0.3, 0.3) * fp.a, -fp.b - rng.uniform(0.1, 0.3))
    _chair(b, rng, cxy[0], cxy[1], fp.yaw + np.pi / 2 + rng.normal(0, 0.3))
    if rng.random() < 0.6:  # monitor
        mc = _local(fp, 0.0, fp.b * 0.4)
        mw = rng.uniform(0.45, 0.7)
        b.obox([*mc, h + 0.01], [0.2, 0.15, 0.02], fp.yaw)
        b.obox([*mc, h + 0.15], [0.04, 0.03, 0.28], fp.yaw)
        b.obox([*_local(fp, 0.0, fp.b * 0.4 - 0.03), h + 0.33], [mw, 0.03, mw * 0.58], fp.yaw)
        b.obox([*_local(fp, 0.0, -fp.b * 0.3), h + 0.012], [0.44, 0.14, 0.024], fp.yaw)  # keyboard
    return [Surface(*_local(fp, -fp.a * 0.5, 0.0), h, fp.a * 0.4, fp.b * 0.8, fp.yaw, 0.5)]


def _shelf(b, rng, fp: Footprint) -> list[Surface]:
    """Against a wall; its back is at +v (toward the wall)."""
    h = rng.uniform(0.8, 2.1)
    t = 0.02
    for su in (-1, 1):
        c = _local(fp, su * (fp.a - t / 2), 0.0)
        b.obox([*c, h / 2], [t, 2 * fp.b, h], fp.yaw)
    b.obox([*_local(fp, 0.0, fp.b - 0.005), h / 2], [2 * fp.a, 0.01, h], fp.yaw)
    n = max(2, int(h / rng.uniform(0.3, 0.42)))
    surfaces = []
    for k in range(n + 1):
        z = 0.05 + k * (h - 0.07) / n
        b.obox([fp.cx, fp.cy, z], [2 * fp.a - 2 * t, 2 * fp.b, t], fp.yaw)
        if k < n:
            surfaces.append(Surface(fp.cx, fp.cy, z + t / 2, fp.a - 0.04, fp.b - 0.03, fp.yaw, (h - 0.07) / n - 0.03))
    return surfaces


def _cabinet(b, rng, fp: Footprint) -> list[Surface]:
    h = rng.uniform(0.5, 1.9)
    b.obox([fp.cx, fp.cy, h / 2 + 0.03], [2 * fp.a, 2 * fp.b, h - 0.06], fp.yaw)
    b.obox([fp.cx, fp.cy, 0.015], [2 * fp.a - 0.06, 2 * fp.b - 0.06, 0.03], fp.yaw)  # plinth
    doors = max(1, int(round(2 * fp.a / rng.uniform(0.35, 0.6))))
    dw = 2 * fp.a / doors
    drawers = rng.random() < 0.4
    for k in range(doors):
        u = -fp.a + dw * (k + 0.5)
        c = _local(fp, u, -fp.b - 0.01)
        if drawers:
            rows = max(2, int(h / 0.25))
            for r in range(rows):
                z = 0.06 + (h - 0.06) * (r + 0.5) / rows
                b.obox([*c, z], [dw - 0.01, 0.02, (h - 0.06) / rows - 0.01], fp.yaw)
                b.obox([*_local(fp, u, -fp.b - 0.03), z], [0.12, 0.02, 0.015], fp.yaw)
        else:
            b.obox([*c, h / 2 + 0.03], [dw - 0.01, 0.02, h - 0.07], fp.yaw)
            hx = u + (dw / 2 - 0.05) * (1 if k % 2 else -1)
            b.obox([*_local(fp, hx, -fp.b - 0.03), h * 0.55], [0.015, 0.02, 0.14], fp.yaw)
    return [Surface(fp.cx, fp.cy, h, fp.a - 0.03, fp.b - 0.03, fp.yaw, 0.8)] if h < 1.5 else []


def _counter(b, rng, fp: Footprint) -> list[Surface]:
    h = rng.uniform(0.86, 0.92)
    b.obox([*_local(fp, 0.0, 0.03), (h - 0.04) / 2 + 0.05], [2 * fp.a, 2 * fp.b - 0.06, h - 0.09], fp.yaw)
    b.obox([*_local(fp, 0.0, 0.05), 0.05], [2 * fp.a, 2 * fp.b - 0.1, 0.1], fp.yaw)  # toe kick
    b.obox([fp.cx, fp.cy, h - 0.02], [2 * fp.a, 2 * fp.b, 0.04], fp.yaw)
    n = max(1, int(2 * fp.a / 0.6))
    for k in range(n):
        u = -fp.a + 2 * fp.a * (k + 0.5) / n
        b.obox([*_local(fp, u, -fp.b + 0.04), 0.5], [2 * fp.a / n - 0.01, 0.02, h - 0.25], fp.yaw)
        b.obox([*_local(fp, u, -fp.b + 0.02), h - 0.15], [0.2, 0.02, 0.015], fp.yaw)
    if rng.random() < 0.6:  # a sink: a box basin sticking up a little, a tap
        sc = _local(fp, rng.uniform(-0.5, 0.5) * fp.a, 0.0)
        b.obox([*sc, h + 0.01], [0.5, 0.38, 0.02], fp.yaw)
        b.cylinder([*_local(fp, sc[0] - fp.cx, fp.b - 0.08), h + 0.15], 0.015, 0.3)
    if rng.random() < 0.6:  # wall cupboards above
        zc = h + rng.uniform(0.5, 0.65)
        top = min(zc + 0.75, 2.3)
        b.obox([*_local(fp, 0.0, fp.b - 0.17), (zc + top) / 2], [2 * fp.a, 0.34, top - zc], fp.yaw)
        for k in range(n):
            u = -fp.a + 2 * fp.a * (k + 0.5) / n
            b.obox([*_local(fp, u, fp.b - 0.35), (zc + top) / 2], [2 * fp.a / n - 0.01, 0.02, top - zc - 0.01], fp.yaw)
    return [Surface(*_local(fp, 0.0, 0.05), h, fp.a - 0.1, fp.b - 0.12, fp.yaw, 0.45)]


def _sofa(b, rng, fp: Footprint) -> list[Surface]:
    """Back at +v."""
    seat = rng.uniform(0.38, 0.45)
    arm_w = rng.uniform(0.1, 0.2)
    back_d = rng.uniform(0.15, 0.25)
    b.obox([fp.cx, fp.cy, 0.12], [2 * fp.a - 0.04, 2 * fp.b - 0.04, 0.2], fp.yaw)
    for k in range(4):
        for su in (-1, 1):
            b.cylinder([*_local(fp, su * (fp.a - 0.06), (k - 1.5) / 1.5 * (fp.b - 0.06)), 0.01], 0.02, 0.02)
    n = int(max(1, min(4, round((2 * fp.a - 2 * arm_w) / 0.6))))
    cw = (2 * fp.a - 2 * arm_w) / n
    for k in range(n):
        u = -fp.a + arm_w + cw * (k + 0.5)
        b.obox([*_local(fp, u, -back_d / 2), (seat + 0.22) / 2], [cw - 0.01, 2 * fp.b - back_d, seat - 0.22], fp.yaw)
        b.obox([*_local(fp, u, fp.b - back_d - 0.06), seat + 0.22], [cw - 0.04, 0.14, 0.42], fp.yaw)
    b.obox([*_local(fp, 0.0, fp.b - back_d / 2), 0.5], [2 * fp.a, back_d, rng.uniform(0.75, 0.95) - 0.02], fp.yaw)
    arm_h = rng.uniform(0.55, 0.68)
    for su in (-1, 1):
        b.obox([*_local(fp, su * (fp.a - arm_w / 2), 0.0), (arm_h + 0.02) / 2], [arm_w, 2 * fp.b, arm_h - 0.02], fp.yaw)
    return [Surface(*_local(fp, 0.0, -back_d / 2), seat, fp.a - arm_w - 0.1, fp.b - back_d - 0.1, fp.yaw, 0.3)]


def _bed(b, rng, fp: Footprint) -> list[Surface]:
    """Headboard at +v."""
    frame_h = rng.uniform(0.25, 0.4)
    b.obox([fp.cx, fp.cy, frame_h / 2], [2 * fp.a, 2 * fp.b, frame_h], fp.yaw)
    mh = rng.uniform(0.15, 0.25)
    b.obox([fp.cx, fp.cy, frame_h + mh / 2], [2 * fp.a - 0.06, 2 * fp.b - 0.06, mh], fp.yaw)
    b.obox([*_local(fp, 0.0, fp.b + 0.03), rng.uniform(0.45, 0.6)], [2 * fp.a + 0.04, 0.06, rng.uniform(0.9, 1.2)], fp.yaw)
    top = frame_h + mh
    npil = 1 if fp.a < 0.6 else 2
    for k in range(npil):
        u = (k - (npil - 1) / 2) * fp.a
        b.obox([*_local(fp, u, fp.b - 0.25), top + 0.06], [min(0.65, 2 * fp.a / npil - 0.1), 0.35, 0.12], fp.yaw)
    if rng.random() < 0.6:  # a duvet lump over two thirds
        b.obox([*_local(fp, 0.0, -fp.b / 3), top + 0.04], [2 * fp.a + 0.02, 4 * fp.b / 3, 0.08], fp.yaw)
    return [Surface(*_local(fp, 0.0, -fp.b / 2), top + 0.08, fp.a - 0.2, fp.b / 3, fp.yaw, 0.3)]


def _lamp(b, rng, fp: Footprint) -> list[Surface]:
    h = rng.uniform(1.3, 1.8)
    b.cylinder([fp.cx, fp.cy, 0.015], fp.a * 0.8, 0.03, resolution=20)
    b.cylinder([fp.cx, fp.cy, h / 2], 0.012, h, resolution=8)
    shade = _o3d().geometry.TriangleMesh.create_cone(rng.uniform(0.15, 0.25), rng.uniform(0.2, 0.3), 20, 1)
    t = _place([fp.cx, fp.cy, h + 0.15], 0.0, np.diag([1.0, -1.0, -1.0]))
    b.add(shade, t)
    return []


def _plant(b, rng, fp: Footprint) -> list[Surface]:
    r = fp.a * 0.7
    ph = rng.uniform(0.25, 0.5)
    b.cylinder([fp.cx, fp.cy, ph / 2], r, ph, resolution=20)
    o3d = _o3d()
    for _ in range(int(rng.integers(3, 8))):
        s = o3d.geometry.TriangleMesh.create_sphere(rng.uniform(0.08, 0.2) * fp.a / 0.25, 8)
        off = rng.normal(0, 0.1, 2)
        b.add(s, _place([fp.cx + off[0], fp.cy + off[1], ph + rng.uniform(0.1, 0.6)]))
    return []


def _wardrobe(b, rng, fp: Footprint) -> list[Surface]:
    """A tall two- or three-door wardrobe, back at +v; a cornice and feet."""
    h = rng.uniform(1.8, 2.2)
    b.obox([fp.cx, fp.cy, h / 2 + 0.05], [2 * fp.a, 2 * fp.b, h - 0.1], fp.yaw)
    b.obox([fp.cx, fp.cy, h + 0.02], [2 * fp.a + 0.04, 2 * fp.b + 0.03, 0.04], fp.yaw)
    _legs(b, fp, 0.05, 0.05, rng, True, 0.02)
    doors = int(rng.integers(2, 4))
    dw = 2 * fp.a / doors
    for k in range(doors):
        u = -fp.a + dw * (k + 0.5)
        b.obox([*_local(fp, u, -fp.b - 0.01), h / 2 + 0.05], [dw - 0.008, 0.02, h - 0.12], fp.yaw)
        b.cylinder([*_local(fp, u + (dw / 2 - 0.06) * (1 if k % 2 == 0 else -1), -fp.b - 0.04), h * 0.5], 0.01, 0.25)
    return [Surface(fp.cx, fp.cy, h + 0.04, fp.a - 0.05, fp.b - 0.05, fp.yaw, 0.35)]


def _armchair(b, rng, fp: Footprint) -> list[Surface]:
    """An upholstered armchair, back at +v, with round-ish arms."""
    seat = rng.uniform(0.38, 0.45)
    b.obox([fp.cx, fp.cy, seat / 2], [2 * fp.a - 0.1, 2 * fp.b - 0.1, seat], fp.yaw)
    b.obox([*_local(fp, 0.0, fp.b - 0.09), 0.45], [2 * fp.a - 0.1, 0.18, 0.85], fp.yaw)
    for su in (-1, 1):
        c = _local(fp, su * (fp.a - 0.07), 0.0)
        b.obox([*c, 0.28], [0.14, 2 * fp.b, 0.56], fp.yaw)
        b.cylinder([*c, 0.58], 0.07, 2 * fp.b, fp.yaw + np.pi / 2, tilt=np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]))
    b.obox([*_local(fp, 0.0, -0.05), seat + 0.06], [2 * fp.a - 0.3, 2 * fp.b - 0.3, 0.12], fp.yaw)  # cushion
    return []


def _coffee_table(b, rng, fp: Footprint) -> list[Surface]:
    return _table(b, rng, fp, height=rng.uniform(0.38, 0.48))


def _stool(b, rng, fp: Footprint) -> list[Surface]:
    """A round stool on three splayed thin legs with a ring."""
    h = rng.uniform(0.45, 0.75)
    r = fp.a
    b.cylinder([fp.cx, fp.cy, h - 0.02], r, 0.04, resolution=24)
    for k in range(3):
        ang = fp.yaw + 2 * np.pi * k / 3
        top = np.array([fp.cx + 0.6 * r * np.cos(ang), fp.cy + 0.6 * r * np.sin(ang), h - 0.04])
        foot = np.array([fp.cx + 0.95 * r * np.cos(ang), fp.cy + 0.95 * r * np.sin(ang), 0.0])
        _segment(b, foot, top, 0.012)
    b.add(_o3d().geometry.TriangleMesh.create_torus(0.8 * r, 0.008, 24, 6), _place([fp.cx, fp.cy, h * 0.35]))
    return []
