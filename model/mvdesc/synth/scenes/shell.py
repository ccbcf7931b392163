"""The room shell: floor, ceiling, four walls with doors, windows and alcoves cut out of them,
what lies behind the openings (door niches with open leaves, alcove boxes, window frames and
radiators), skirting boards and ceiling lights. Wall coordinates: along the wall ``s``, height
``z``, outward ``n`` (metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Footprint
from .mesh import MeshBuilder

WALL_THICKNESS = 0.12  # metres


@dataclass
class Opening:
    kind: str  # "door", "window", "alcove"
    wall: int
    s0: float
    s1: float
    z0: float
    z1: float


def _wall_frame(wall: int, w: float, d: float):
    """(origin xy, along-wall unit s, outward unit n, length) of wall 0..3 (south, east, north, west)."""
    if wall == 0:
        return np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), w
    if wall == 1:
        return np.array([w, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 0.0]), d
    if wall == 2:
        return np.array([w, d]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]), w
    return np.array([0.0, d]), np.array([0.0, -1.0]), np.array([-1.0, 0.0]), d


def _wall_box(b: MeshBuilder, frame, s0, s1, z0, z1, n0, n1) -> None:
    """Box given in a wall's coordinates: along-wall [s0, s1], height [z0, z1], outward [n0, n1]."""
    o, s, n, _ = frame
    pts = [o + s * a + n * c for a in (s0, s1) for c in (n0, n1)]
    xy = np.array(pts)
    b.box([*xy.min(0), z0], [*xy.max(0), z1])


def _build_wall(b: MeshBuilder, frame, height: float, openings: list[Opening]) -> None:
    t = WALL_THICKNESS
    length = frame[3]
    cuts = sorted({0.0 - t, length + t, *(o.s0 for o in openings), *(o.s1 for o in openings)})
    for a, c in zip(cuts[:-1], cuts[1:]):
        mid = (a + c) / 2
        holes = sorted((o.z0, o.z1) for o in openings if o.s0 < mid < o.s1)
        z = 0.0
        for z0, z1 in holes:
            if z0 > z:
                _wall_box(b, frame, a, c, z, z0, 0.0, t)
            z = max(z, z1)
        if z < height:
            _wall_box(b, frame, a, c, z, height, 0.0, t)


def _niche(b: MeshBuilder, frame, s0, s1, z0, z1, depth: float, widen: float = 0.0) -> None:
    """A box-shaped space behind a wall opening: back, sides, top and bottom (wall coordinates)."""
    t = WALL_THICKNESS
    a0, a1 = s0 - widen, s1 + widen
    _wall_box(b, frame, a0 - t, a1 + t, z0 - t, z1 + t, depth, depth + t)  # back
    _wall_box(b, frame, a0 - t, a0, z0, z1, 0.0, depth)
    _wall_box(b, frame, a1, a1 + t, z0, z1, 0.0, depth)
    _wall_box(b, frame, a0 - t, a1 + t, z1, z1 + t, 0.0, depth)
    _wall_box(b, frame, a0 - t, a1 + t, z0 - t, z0, 0.0, depth)


def _openings(rng: np.random.Generator, w: float, d: float, h: float, doors: tuple[int, int] = (1, 2),
              windows: tuple[int, int] = (0, 3)) -> list[Opening]:
    out: list[Opening] = []
    n_doors = int(rng.integers(doors[0], doors[1] + 1))
    n_windows = int(rng.integers(windows[0], windows[1] + 1))
    n_alcoves = int(rng.integers(0, 3))
    for kind, n in (("door", n_doors), ("window", n_windows), ("alcove", n_alcoves)):
        for _ in range(n):
            for _try in range(30):
                wall = int(rng.integers(0, 4))
                length = _wall_frame(wall, w, d)[3]
                if kind == "door":
                    width, z0 = rng.uniform(0.8, 1.0), 0.0
                    z1 = rng.uniform(2.0, min(2.2, h - 0.15))
                elif kind == "window":
                    if length - 0.8 < 0.7:  # a short wall (a corridor's end) takes no window: try another
                        continue
                    width = rng.uniform(0.7, min(2.0, length - 0.8))
                    z0 = rng.uniform(0.75, 1.0)
                    z1 = min(h - 0.2, z0 + rng.uniform(0.9, 1.5))
                else:
                    if length - 0.8 < 0.6:
                        continue
                    width = rng.uniform(0.6, min(1.8, length - 0.8))
                    z0 = float(rng.choice([0.0, rng.uniform(0.4, 1.0)]))
                    z1 = min(h - 0.1, z0 + rng.uniform(1.0, 2.2))
                if length - width - 0.25 < 0.25:  # no room for it between the corners: try another wall
                    continue
                s0 = rng.uniform(0.25, length - width - 0.25)
                cand = Opening(kind, wall, s0, s0 + width, z0, z1)
                if all(o.wall != wall or cand.s1 + 0.3 < o.s0 or o.s1 + 0.3 < cand.s0 for o in out):
                    out.append(cand)
                    break
    return out


def _room_shell(b: MeshBuilder, rng, w, d, h, openings: list[Opening]) -> list[Footprint]:
    """Floor, ceiling, walls with openings, what lies behind them, skirting boards and ceiling
    lights. Returns the keep-out footprints (door swing areas, alcove mouths)."""
    t = WALL_THICKNESS
    b.box([-t - 2, -t - 2, -t], [w + t + 2, d + t + 2, 0.0])  # floor (runs under the corridors)
    b.box([-t, -t, h], [w + t, d + t, h + t])
    keep_out = []
    for wall in range(4):
        frame = _wall_frame(wall, w, d)
        mine = [o for o in openings if o.wall == wall]
        _build_wall(b, frame, h, mine)
        o, s, n, length = frame
        # skirting board between the openings that reach the floor
        cuts = [0.0] + [v for op in sorted(mine, key=lambda q: q.s0) if op.z0 <= 0.0 for v in (op.s0, op.s1)] + [length]
        for a, c in zip(cuts[0::2], cuts[1::2]):
            if c - a > 0.05:
                _wall_box(b, frame, a, c, 0.0, 0.08, -0.015, 0.0)
        for op in mine:
            mid = o + s * (op.s0 + op.s1) / 2
            inward = -n
            half = (op.s1 - op.s0) / 2
            yaw = float(np.arctan2(s[1], s[0]))
            if op.kind == "door":
                depth = rng.uniform(1.0, 2.5)
                _niche(b, frame, op.s0, op.s1, 0.0, op.z1 + rng.uniform(0.05, 0.4), depth, widen=rng.uniform(0.0, 0.8))
                # the door leaf, hinged at s0, opened outward by a random angle
                ang = rng.uniform(0.2, 1.5)
                hinge = o + s * op.s0 + n * (t + 0.02)
                width = op.s1 - op.s0 - 0.02
                leaf_dir = s * np.cos(ang) + n * np.sin(ang)
                ctr = hinge + leaf_dir * width / 2
                b.obox([*ctr, (op.z1 - 0.01) / 2], [width, 0.04, op.z1 - 0.01], float(np.arctan2(leaf_dir[1], leaf_dir[0])))
                b.cylinder([*(ctr + leaf_dir * width * 0.4 - (np.array([-leaf_dir[1], leaf_dir[0]]) * 0.05)), 1.0], 0.015, 0.12,
                           tilt=np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]))
                c = mid + inward * 0.55
                keep_out.append(Footprint(c[0], c[1], half + 0.15, 0.55, yaw))
            elif op.kind == "window":
                # glass reads as no return: nothing behind the opening but a frame and a sill
                _wall_box(b, frame, op.s0 - 0.05, op.s1 + 0.05, op.z0 - 0.04, op.z0, -rng.uniform(0.03, 0.2), t)
                _wall_box(b, frame, (op.s0 + op.s1) / 2 - 0.025, (op.s0 + op.s1) / 2 + 0.025, op.z0, op.z1, t * 0.5, t * 0.7)
                if rng.random() < 0.5:  # a radiator below
                    rh = min(op.z0 - 0.25, 0.6)
                    if rh > 0.25:
                        for k in range(int((op.s1 - op.s0) / 0.08)):
                            a = op.s0 + 0.04 + k * 0.08
                            _wall_box(b, frame, a, a + 0.04, 0.15, 0.15 + rh, -0.1, -0.02)
            else:
                depth = rng.uniform(0.3, 0.9)
                _niche(b, frame, op.s0, op.s1, op.z0, op.z1, depth)
                c = mid + inward * 0.25
                keep_out.append(Footprint(c[0], c[1], half, 0.25, yaw))
    # ceiling lights
    for _ in range(int(rng.integers(1, 4))):
        x, y = rng.uniform(0.6, w - 0.6), rng.uniform(0.6, d - 0.6)
        if rng.random() < 0.5:
            b.cylinder([x, y, h - 0.03], rng.uniform(0.12, 0.3), 0.06)
        else:
            b.obox([x, y, h - 0.03], [rng.uniform(0.3, 1.2), rng.uniform(0.15, 0.6), 0.06])
    return keep_out
