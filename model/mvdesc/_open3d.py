"""Open3D, imported on first use (it is slow to import) and made quiet; the lock over its
process-wide state; point clouds from arrays."""

from __future__ import annotations

import threading

import numpy as np

# Open3D's random generator and thread limit are process-wide: seeding, limiting and running a
# seeded Open3D RANSAC must not interleave between threads, or a concurrent request could change
# another's hypotheses. Every such call holds this lock.
RNG_LOCK = threading.Lock()


def open3d():
    """The ``open3d`` module with its console output limited to errors."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def point_cloud(points: np.ndarray, normals: np.ndarray | None = None):
    """An Open3D ``PointCloud`` of ``points`` (N, 3), with ``normals`` (N, 3) when given; float64."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd
