"""A generated room (:class:`Room`) and :func:`generate_room`, which draws one: its kind and size,
openings, shell, furniture, clutter on the surfaces and the floor, and wall items, in that
order from one seeded generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clutter import _clutter_item, _scatter, _wall_items
from .furniture import _place_furniture
from .geometry import Footprint
from .kinds import ROOM_KINDS
from .mesh import MeshBuilder, _o3d
from .shell import Opening, _openings, _room_shell


@dataclass
class Room:
    """A generated room. ``mesh``: legacy Open3D TriangleMesh (metres, world frame, z up);
    ``size``: (width, depth, height) of the room's inside; ``footprints``: furniture floor
    footprints (obstacles for walking); ``openings``: doors, windows, alcoves; ``kind``: which
    of :data:`ROOM_KINDS` it is."""

    name: str
    mesh: object
    size: tuple[float, float, float]
    footprints: list[Footprint]
    openings: list[Opening]
    counts: dict
    kind: str = "room"

    def is_free(self, xy: np.ndarray, margin: float = 0.35) -> np.ndarray:
        """(N,) bool: whether a person holding the camera can stand at the (N, 2) positions:
        inside the room at least ``margin`` from the walls and from every footprint."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        w, d, _ = self.size
        ok = (xy[:, 0] >= margin) & (xy[:, 0] <= w - margin) & (xy[:, 1] >= margin) & (xy[:, 1] <= d - margin)
        for fp in self.footprints:
            ok &= ~fp.grown(margin).contains(xy)
        return ok

    def raycasting_scene(self):
        """An ``open3d.t.geometry.RaycastingScene`` holding the mesh."""
        o3d = _o3d()
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(self.mesh))
        return rs


def generate_room(seed: int | np.random.SeedSequence, name: str = "scene", kind: str | None = None) -> Room:
    """One random room of ``kind`` (one of :data:`ROOM_KINDS`; None: drawn from the seed),
    reproducible from ``seed``. Room sizes, furniture, clutter and openings follow the kind
    (e.g. a bathroom is 1.8-3.2 m square with a tub, a toilet and basins; a corridor 1.4-2.2 m
    wide and 4-9 m long with 2-4 doors)."""
    rng = np.random.default_rng(seed)
    names = sorted(ROOM_KINDS)
    kind = names[int(rng.integers(len(names)))] if kind is None else kind
    if kind not in ROOM_KINDS:
        raise ValueError(f"room kind must be one of {names}, got {kind!r}")
    room = ROOM_KINDS[kind]
    w, d, h = rng.uniform(*room.width), rng.uniform(*room.depth), rng.uniform(*room.height)
    b = MeshBuilder()
    openings = _openings(rng, w, d, h, room.doors, room.windows)
    keep_out = _room_shell(b, rng, w, d, h, openings)
    footprints, surfaces, counts = _place_furniture(b, rng, w, d, h, openings, keep_out, room)
    clutter = sum(_scatter(b, rng, s, rng.uniform(*room.density), room.clutter) for s in surfaces)
    floor_items = 0
    for _ in range(int(rng.integers(room.floor_items[0], room.floor_items[1] + 1))):  # floor clutter
        r = rng.uniform(0.12, 0.35)
        fp = Footprint(rng.uniform(r, w - r), rng.uniform(r, d - r), r, r, 0.0)
        if any(fp.overlaps(q) for q in footprints + keep_out):
            continue
        _clutter_item(b, rng, fp.cx, fp.cy, 0.0, 0.7, scale=2.0 * r / 0.25, weights=room.clutter)
        footprints.append(fp)
        floor_items += 1
    wall_items = _wall_items(b, rng, w, d, h, openings)
    mesh = b.mesh()
    counts.update({"clutter": clutter, "floor_items": floor_items, "wall_items": wall_items,
                   "doors": sum(o.kind == "door" for o in openings), "windows": sum(o.kind == "window" for o in openings),
                   "alcoves": sum(o.kind == "alcove" for o in openings), "triangles": int(len(mesh.triangles))})
    return Room(name, mesh, (float(w), float(d), float(h)), footprints, openings, counts, kind)
