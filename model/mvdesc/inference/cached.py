"""A cloud kept for many :func:`~mvdesc.inference.describe` calls (:class:`CachedCloud`): what
the renderer draws of it whatever the keypoints (the canonical sample, its radii, the neighbour
search over it: :func:`~mvdesc.inference.views.drawn_cloud`) is built on the first call that
needs it and reused by the later ones, so describing many keypoint subsets of one cloud (a
service's cache of uploads) prepares it once. The descriptors are the same bits as describing
the plain cloud."""

from __future__ import annotations

import threading

import numpy as np

from ..io import as_cloud
from ..pointcloud import CloudLike, PointCloud
from .views import DrawnCloud, drawn_cloud


class CachedCloud:
    """A validated cloud (``cloud``, a :class:`~mvdesc.pointcloud.PointCloud`) and its drawn
    cloud per ``(voxel size, radius)`` asked for; safe to share between threads (each drawn cloud
    is built once, under a lock). Its arrays are shared by every call: nothing may change them
    (describe never does)."""

    def __init__(self, cloud: CloudLike):
        self.cloud: PointCloud = as_cloud(cloud)
        self._drawn: dict[tuple[float, float | str], DrawnCloud] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self.cloud)

    def drawn(self, voxel_size: float, radius: float | str, compiled: bool = True) -> DrawnCloud:
        """:func:`~mvdesc.inference.views.drawn_cloud` of the cloud, built on first request."""
        key = (float(voxel_size), radius if isinstance(radius, str) else float(radius))
        with self._lock:
            entry = self._drawn.get(key)
            if entry is None:
                entry = self._drawn[key] = drawn_cloud(self.cloud, voxel_size=voxel_size, radius=radius, compiled=compiled)
            return entry

    def sample(self, voxel_size: float) -> np.ndarray | None:
        """The canonical sample (M, 3) float32 of a drawn cloud built at ``voxel_size`` (> 0) for
        any radius (:func:`~mvdesc.ops.sampling.voxel_centroids` of the points, the same bits),
        or None when none was built."""
        with self._lock:
            for (voxel, _), d in self._drawn.items():
                if voxel == float(voxel_size) and voxel > 0:
                    return d.points
        return None

    @property
    def nbytes(self) -> int:
        """Approximate memory held, bytes: the cloud's arrays, each drawn cloud's and its search
        (:attr:`~mvdesc.ops.neighbours.NeighbourSearch.nbytes`)."""
        pc = self.cloud
        total = pc.points.nbytes + (0 if pc.normals is None else pc.normals.nbytes)
        with self._lock:
            drawn = list(self._drawn.values())
        for d in drawn:
            total += (0 if d.points is pc.points else d.points.nbytes) + d.radii.nbytes + d.search.nbytes
        return int(total)


def cloud_of(cloud: CloudLike | CachedCloud) -> PointCloud:
    """The validated :class:`~mvdesc.pointcloud.PointCloud` of any cloud argument of describe."""
    return cloud.cloud if isinstance(cloud, CachedCloud) else as_cloud(cloud)

