"""The triangle-mesh builder every part of a room is drawn with, and its placing helpers:
boxes, cylinders and Open3D primitives moved into the world frame (metres, z up)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_STAND = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # turns a z-axis mesh onto its side


def _o3d():
    from ..._open3d import open3d

    return open3d()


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
