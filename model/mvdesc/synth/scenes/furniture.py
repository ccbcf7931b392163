"""The furniture registry (kind -> builder, footprint size ranges, whether it stands against a
wall) and the placement of a room's furniture: footprints inside the room, clear of each other,
of the door swing areas and of the alcoves. The registry's order is part of every room's random
draws: keep it."""

from __future__ import annotations

import numpy as np

from .furniture_fixtures import (
    _bathtub,
    _bench,
    _box_stack,
    _coat_rack,
    _fridge,
    _lab_bench,
    _rack,
    _stove,
    _toilet,
    _washbasin,
)
from .furniture_home import (
    _armchair,
    _bed,
    _cabinet,
    _coffee_table,
    _counter,
    _desk,
    _dining,
    _lamp,
    _plant,
    _shelf,
    _sofa,
    _stool,
    _table,
    _wardrobe,
)
from .geometry import Footprint, Surface
from .kinds import RoomKind
from .shell import Opening, _wall_frame

FURNITURE = {
    # kind: (builder, half size a range, half size b range, against wall)
    "dining": (_dining, (0.75, 1.2), (0.8, 1.0), False),
    "table": (_table, (0.3, 0.8), (0.3, 0.5), False),
    "desk": (_desk, (0.5, 0.8), (0.3, 0.4), True),
    "shelf": (_shelf, (0.3, 0.6), (0.15, 0.22), True),
    "cabinet": (_cabinet, (0.25, 0.8), (0.2, 0.3), True),
    "counter": (_counter, (0.6, 1.6), (0.3, 0.32), True),
    "sofa": (_sofa, (0.7, 1.2), (0.4, 0.48), True),
    "bed": (_bed, (0.45, 0.9), (0.95, 1.05), True),
    "lamp": (_lamp, (0.15, 0.2), (0.15, 0.2), False),
    "plant": (_plant, (0.15, 0.3), (0.15, 0.3), False),
    "wardrobe": (_wardrobe, (0.45, 1.0), (0.28, 0.32), True),
    "armchair": (_armchair, (0.38, 0.45), (0.38, 0.45), False),
    "coffee_table": (_coffee_table, (0.35, 0.6), (0.25, 0.4), False),
    "stool": (_stool, (0.15, 0.2), (0.15, 0.2), False),
    "fridge": (_fridge, (0.3, 0.45), (0.3, 0.35), True),
    "stove": (_stove, (0.3, 0.45), (0.3, 0.32), True),
    "bathtub": (_bathtub, (0.7, 0.85), (0.35, 0.4), True),
    "toilet": (_toilet, (0.22, 0.25), (0.33, 0.36), True),
    "washbasin": (_washbasin, (0.25, 0.4), (0.2, 0.25), True),
    "lab_bench": (_lab_bench, (0.7, 1.5), (0.35, 0.45), True),
    "rack": (_rack, (0.4, 0.9), (0.2, 0.3), True),
    "bench": (_bench, (0.4, 0.8), (0.17, 0.22), True),
    "coat_rack": (_coat_rack, (0.25, 0.25), (0.25, 0.25), False),
    "box_stack": (_box_stack, (0.15, 0.35), (0.15, 0.3), False),
}


def _place_furniture(b, rng, w, d, h, openings: list[Opening], taken: list[Footprint],
                     room: RoomKind) -> tuple[list[Footprint], list[Surface], dict]:
    kinds = list(room.furniture)
    p = np.array([room.furniture[k][0] for k in kinds], float)
    p /= p.sum()
    n_items = int(rng.integers(*room.items)) + int(w * d / room.area_per_item)
    counts: dict[str, int] = {}
    placed: list[Footprint] = []
    surfaces: list[Surface] = []
    for _ in range(4 * n_items):
        if len(placed) >= n_items:
            break
        kind = kinds[int(rng.choice(len(kinds), p=p))]
        if counts.get(kind, 0) >= room.furniture[kind][1]:
            continue
        build, ar, br, wall_side = FURNITURE[kind]
        for _try in range(30):
            a, bb = rng.uniform(*ar), rng.uniform(*br)
            if wall_side:
                wall = int(rng.integers(0, 4))
                o, s, n, length = _wall_frame(wall, w, d)
                if length < 2 * a + 0.1:
                    continue
                sc = rng.uniform(a + 0.02, length - a - 0.02)
                # low furniture may stand under a window; nothing blocks doors or alcoves
                blocked = any(op.wall == wall and op.s0 - 0.1 < sc + a and sc - a < op.s1 + 0.1
                              and (op.kind != "window" or op.z0 < 1.0 or kind in ("shelf", "counter"))
                              for op in openings)
                if blocked:
                    continue
                c = o + s * sc - n * (bb + 0.01)
                yaw = float(np.arctan2(-s[1], -s[0]))  # u = -s, so the local +v axis is the outward normal: backs face the wall
                fp = Footprint(c[0], c[1], a, bb, yaw)
            else:
                yaw = float(rng.uniform(0, np.pi)) if rng.random() < 0.5 else float(rng.integers(0, 2)) * np.pi / 2
                fp = Footprint(rng.uniform(0, w), rng.uniform(0, d), a, bb, yaw)
            corners = fp.corners()
            inside = (corners[:, 0] > 0.01).all() and (corners[:, 0] < w - 0.01).all() and (corners[:, 1] > 0.01).all() \
                and (corners[:, 1] < d - 0.01).all()
            if not inside or any(fp.overlaps(q.grown(0.05)) for q in placed + taken):
                continue
            if kind == "bed" and h < 2.3:
                continue
            surfaces += build(b, rng, fp)
            placed.append(fp)
            counts[kind] = counts.get(kind, 0) + 1
            break
    return placed, surfaces, counts
