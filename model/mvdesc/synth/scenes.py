"""Procedurally generated indoor scenes at real scale, as Open3D triangle meshes.

World frame: metres, z up, the floor at z = 0, the room's inside is the box
``[0, width] x [0, depth] x [0, height]``. A scene is a room shell (floor, ceiling, four walls
with doors, windows and alcoves cut out of them, skirting boards), furniture assembled from
parts (tables with chairs, desks, chairs, shelves, cabinets, sofas, beds, counters, lamps,
plants), wall items (pictures, a TV, wall shelves, clocks) and clutter of many shapes (boxes,
cylinders, spheres, cones, tori, polyhedra, bottles, mugs, book stacks) standing on the
furniture's surfaces and on the floor.

Every furniture item has a floor footprint (an oriented rectangle) kept inside the room and
clear of the other footprints, of the door swing areas and of the alcoves; the footprints also
tell the trajectory generator where a person can walk (``Room.is_free``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WALL_THICKNESS = 0.12  # metres


def _o3d():
    import open3d as o3d

    return o3d


@dataclass(frozen=True)
class Footprint:
    """A furniture item's floor footprint: centre (x, y), half sizes (a, b) along its own
    axes, and yaw (radians) of its first axis from world x. Metres."""

    cx: float
    cy: float
    a: float
    b: float
    yaw: float

    def corners(self) -> np.ndarray:
        """(4, 2) corner coordinates."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        ax = np.array([c, s]) * self.a
        bx = np.array([-s, c]) * self.b
        ctr = np.array([self.cx, self.cy])
        return np.stack([ctr + ax + bx, ctr - ax + bx, ctr - ax - bx, ctr + ax - bx])

    def grown(self, margin: float) -> "Footprint":
        return Footprint(self.cx, self.cy, self.a + margin, self.b + margin, self.yaw)

    def overlaps(self, other: "Footprint") -> bool:
        """Separating-axis test of the two oriented rectangles."""
        p, q = self.corners(), other.corners()
        for fp in (self, other):
            c, s = np.cos(fp.yaw), np.sin(fp.yaw)
            for axis in (np.array([c, s]), np.array([-s, c])):
                pp, qq = p @ axis, q @ axis
                if pp.max() < qq.min() or qq.max() < pp.min():
                    return False
        return True

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 2) points lie inside."""
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - [self.cx, self.cy]
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        u = d @ np.array([c, s])
        v = d @ np.array([-s, c])
        return (np.abs(u) <= self.a) & (np.abs(v) <= self.b)


@dataclass(frozen=True)
class Surface:
    """A horizontal support surface for clutter: centre (x, y, z top), half sizes (a, b), yaw,
    and the free height above it (metres)."""

    cx: float
    cy: float
    z: float
    a: float
    b: float
    yaw: float
    clearance: float


@dataclass
class MeshBuilder:
    """Collects triangle-mesh parts (vertices (n, 3) float64, triangles (m, 3) int)."""

    vertices: list = field(default_factory=list)
    triangles: list = field(default_factory=list)
    count: int = 0

    def add(self, mesh, transform: np.ndarray | None = None) -> None:
        v = np.asarray(mesh.vertices, dtype=np.float64)
        if transform is not None:
            v = v @ transform[:3, :3].T + transform[:3, 3]
        self.vertices.append(v)
        self.triangles.append(np.asarray(mesh.triangles, dtype=np.int64) + self.count)
        self.count += len(v)

    def box(self, lo, hi) -> None:
        """Axis-aligned box from corner ``lo`` to ``hi`` (world)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        size = np.maximum(hi - lo, 1e-4)
        t = np.eye(4)
        t[:3, 3] = lo
        self.add(_o3d().geometry.TriangleMesh.create_box(*size), t)

    def obox(self, centre, size, yaw: float = 0.0, tilt: np.ndarray | None = None) -> None:
        """Box of ``size`` centred at ``centre``, rotated by ``yaw`` about z (then ``tilt``)."""
        size = np.maximum(np.asarray(size, float), 1e-4)
        t = np.eye(4)
        t[:3, 3] = -size / 2
        self.add(_o3d().geometry.TriangleMesh.create_box(*size), _place(centre, yaw, tilt) @ t)

    def cylinder(self, centre, radius: float, height: float, yaw: float = 0.0, tilt=None, resolution: int = 16) -> None:
        """Cylinder along z (before ``tilt``) centred at ``centre``."""
        self.add(_o3d().geometry.TriangleMesh.create_cylinder(radius, height, resolution, 1), _place(centre, yaw, tilt))

    def mesh(self):
        """All parts as one legacy ``open3d.geometry.TriangleMesh``."""
        o3d = _o3d()
        m = o3d.geometry.TriangleMesh()
        m.vertices = o3d.utility.Vector3dVector(np.concatenate(self.vertices))
        m.triangles = o3d.utility.Vector3iVector(np.concatenate(self.triangles).astype(np.int32))
        return m


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _place(centre, yaw: float = 0.0, tilt: np.ndarray | None = None) -> np.ndarray:
    t = np.eye(4)
    r = _rot_z(yaw)
    t[:3, :3] = r @ tilt if tilt is not None else r
    t[:3, 3] = centre
    return t


def _local(fp: Footprint, u: float, v: float) -> np.ndarray:
    """World (x, y) of the point (u, v) in a footprint's own axes."""
    c, s = np.cos(fp.yaw), np.sin(fp.yaw)
    return np.array([fp.cx + c * u - s * v, fp.cy + s * u + c * v])


@dataclass
class Opening:
    kind: str  # "door", "window", "alcove"
    wall: int
    s0: float
    s1: float
    z0: float
    z1: float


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


# --- walls ----------------------------------------------------------------------------------------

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


# --- furniture ------------------------------------------------------------------------------------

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


def _segment(b: MeshBuilder, p0, p1, radius: float, resolution: int = 8) -> None:
    """A thin cylinder (rod, tube, cable piece) from ``p0`` to ``p1`` (world, metres)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    if length < 1e-4:
        return
    b.cylinder((p0 + p1) / 2, radius, length, tilt=_z_to(d / length), resolution=resolution)


def _z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) taking +z to the unit ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, direction)
    c = float(np.dot(z, direction))
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * (1.0 / (1.0 + c))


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
                     room: "RoomKind") -> tuple[list[Footprint], list[Surface], dict]:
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


# --- clutter --------------------------------------------------------------------------------------

# Each clutter builder puts one small object standing at (x, y, z) with at most ``max_h`` of
# height, scaled by ``s``, turned by ``yaw``; it returns the object's footprint radius (0: none made).

_STAND = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # turns a z-axis mesh onto its side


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


def _blob_mesh(b: MeshBuilder, rng, centre, half: np.ndarray, bottom: float | None = None) -> None:
    """An irregular smooth lump (a sphere with low-frequency radial bumps) of half sizes ``half``
    about ``centre``; with ``bottom``, moved up or down so that its lowest point rests there."""
    m = _o3d().geometry.TriangleMesh.create_sphere(1.0, 12)
    v = np.asarray(m.vertices)
    bump = np.ones(len(v))
    for _ in range(4):
        k = rng.normal(size=3) * rng.uniform(1.0, 3.0)
        bump += rng.uniform(0.05, 0.2) * np.sin(v @ k + rng.uniform(0, 2 * np.pi))
    t = _place(centre, float(rng.uniform(0, 2 * np.pi)))
    v = v * bump[:, None] * half
    if bottom is not None:
        t[2, 3] += bottom - (v @ t[:3, :3].T + t[:3, 3])[:, 2].min()
    m.vertices = _o3d().utility.Vector3dVector(v)
    b.add(m, t)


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


# --- room kinds -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class RoomKind:
    """What a kind of room holds. Sizes (min, max) in metres; ``furniture``: kind -> (weight,
    most per room); ``items``: furniture count range before ``area_per_item`` adds one per so
    many square metres; ``clutter``: clutter kind -> weight; ``density``: clutter items per
    square metre of support surface; ``floor_items``: loose floor clutter count range."""

    width: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    furniture: dict
    clutter: dict
    items: tuple[int, int] = (6, 12)
    area_per_item: float = 4.0
    density: tuple[float, float] = (15.0, 40.0)
    floor_items: tuple[int, int] = (4, 14)
    doors: tuple[int, int] = (1, 2)
    windows: tuple[int, int] = (0, 3)


_EVERYDAY = {"box": 3, "cylinder": 2, "sphere": 1, "cone": 1, "torus": 1, "bottle": 2, "mug": 2, "book_stack": 2,
             "polyhedron": 1, "book_row": 2, "capsule": 1, "blob": 2, "bowl": 2, "plate": 1, "cable": 1}
ROOM_KINDS: dict[str, RoomKind] = {
    "kitchen": RoomKind((3.0, 6.0), (2.6, 5.0), (2.4, 3.0),
                        {"counter": (4, 3), "cabinet": (2, 3), "fridge": (2, 1), "stove": (2, 1), "dining": (1, 1),
                         "table": (1, 1), "shelf": (1, 2), "stool": (2, 4), "plant": (0.5, 1)},
                        {**_EVERYDAY, "bottle": 4, "mug": 4, "bowl": 4, "plate": 4, "spray": 2, "book_stack": 0.5,
                         "book_row": 0.5}, density=(25.0, 50.0)),
    "office": RoomKind((3.0, 7.5), (3.0, 6.5), (2.5, 3.1),
                       {"desk": (5, 6), "shelf": (2, 3), "cabinet": (2, 3), "table": (1, 2), "rack": (1, 2),
                        "plant": (1, 3), "armchair": (0.5, 1), "lamp": (0.5, 1)},
                       {**_EVERYDAY, "book_row": 4, "book_stack": 4, "box": 4, "cable": 3, "mug": 3}),
    "bedroom": RoomKind((2.8, 5.5), (2.8, 5.0), (2.4, 2.9),
                        {"bed": (4, 2), "wardrobe": (3, 2), "cabinet": (2, 3), "desk": (1, 1), "shelf": (1, 2),
                         "lamp": (1, 2), "armchair": (1, 1), "plant": (0.5, 1)},
                        {**_EVERYDAY, "blob": 4, "book_stack": 3, "towel": 2}, items=(4, 9)),
    "bathroom": RoomKind((1.8, 3.2), (1.8, 3.2), (2.3, 2.7),
                         {"bathtub": (3, 1), "toilet": (3, 1), "washbasin": (3, 2), "cabinet": (1, 2), "shelf": (1, 1),
                          "rack": (0.5, 1), "plant": (0.3, 1)},
                         {"bottle": 4, "spray": 3, "towel": 4, "blob": 2, "cylinder": 2, "box": 1, "bowl": 1, "mug": 1},
                         items=(3, 6), area_per_item=3.0, density=(20.0, 45.0), floor_items=(0, 4), windows=(0, 1)),
    "corridor": RoomKind((1.4, 2.2), (4.0, 9.0), (2.4, 3.0),
                         {"bench": (3, 2), "coat_rack": (2, 2), "cabinet": (2, 2), "shelf": (1, 2), "plant": (2, 3),
                          "box_stack": (1, 2)},
                         {**_EVERYDAY, "blob": 3, "box": 3}, items=(2, 6), area_per_item=6.0, floor_items=(1, 6),
                         doors=(2, 4), windows=(0, 1)),
    "lab": RoomKind((3.5, 7.5), (3.0, 6.5), (2.6, 3.2),
                    {"lab_bench": (5, 5), "rack": (2, 3), "shelf": (1, 2), "cabinet": (2, 3), "stool": (2, 5),
                     "fridge": (0.5, 1), "desk": (0.5, 1)},
                    {"flask": 5, "tube_rack": 3, "bottle": 4, "box": 3, "cable": 2, "cylinder": 2, "spray": 1,
                     "polyhedron": 1, "capsule": 1, "bowl": 1}, density=(25.0, 55.0)),
    "living_room": RoomKind((3.5, 7.5), (3.5, 6.5), (2.4, 3.1),
                            {"sofa": (4, 2), "armchair": (3, 2), "coffee_table": (3, 2), "shelf": (2, 3),
                             "cabinet": (2, 2), "lamp": (2, 2), "plant": (2, 3), "table": (1, 1), "dining": (0.5, 1)},
                            {**_EVERYDAY, "blob": 3, "book_row": 3, "bowl": 2}),
    "store_room": RoomKind((2.2, 5.0), (2.2, 5.0), (2.3, 3.0),
                           {"rack": (5, 6), "box_stack": (4, 8), "shelf": (2, 3), "cabinet": (1, 2)},
                           {"box": 6, "blob": 3, "cylinder": 2, "bottle": 2, "capsule": 1, "polyhedron": 1, "cable": 1,
                            "spray": 1, "towel": 1},
                           items=(5, 10), area_per_item=2.0, density=(30.0, 60.0), floor_items=(4, 12), windows=(0, 1)),
}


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
