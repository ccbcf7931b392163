"""Exact neighbour queries that return Open3D's KD-tree answers, bit for bit, without Open3D
where a direct search is cheaper (a few keypoints: importing Open3D alone costs a second).

The normals and keypoint frames must be the ones Open3D's tree gives: on gridded scans many
neighbours are tied in distance, and which tied point a search keeps (and in which order the
neighbours come, which changes the last bits of their sums) is the tree's choice. So a direct
search answers only where there is nothing to choose: it computes the squared distances as
Open3D does (float64, ``(dx*dx + dy*dy) + dz*dz``), keeps the ``k`` nearest (or those strictly
within the radius) in distance order, and hands a query to the tree whenever two of the
distances it looked at are equal (``tests/ops/test_neighbours.py``). Positions in metres.
"""

from __future__ import annotations

import numpy as np

from .._open3d import open3d

DIRECT_PAIRS = 20_000_000  # query x point distances above which the tree is cheaper than a direct search
CHUNK_PAIRS = 4_000_000  # distances held at once by the direct search


def _squared_distances(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """(Q, N) float64 squared distances, summed in Open3D's order."""
    dx = points[None, :, 0] - queries[:, None, 0]
    dy = points[None, :, 1] - queries[:, None, 1]
    dz = points[None, :, 2] - queries[:, None, 2]
    return (dx * dx + dy * dy) + dz * dz


class NeighbourSearch:
    """Nearest-neighbour and radius queries over ``points`` (N, 3) metres; the KD-tree (Open3D's
    ``KDTreeFlann``, float64) is built on first need, or given as ``tree``."""

    def __init__(self, points: np.ndarray, tree=None):
        self.points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self._tree = tree

    @property
    def tree(self):
        if self._tree is None:
            o3d = open3d()
            self._tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points)))
        return self._tree

    def _direct(self, count: int) -> bool:
        return self._tree is None and count * len(self.points) <= DIRECT_PAIRS

    def knn(self, queries: np.ndarray, k: int) -> np.ndarray:
        """Indices (Q, k) of the ``k`` points nearest to each of ``queries`` (Q, 3), nearest first
        (``k`` <= N)."""
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        n = len(self.points)
        out = np.empty((len(q), k), dtype=np.int64)
        todo = np.arange(len(q))
        if self._direct(len(q)):
            take = min(k + 1, n)  # one more than kept: a tie at the boundary is a choice too
            step = max(1, CHUNK_PAIRS // max(n, 1))
            tied = []
            for a in range(0, len(q), step):
                d = _squared_distances(self.points, q[a:a + step])
                near = np.argpartition(d, take - 1, axis=1)[:, :take] if take < n else np.tile(np.arange(n), (len(d), 1))
                dn = np.take_along_axis(d, near, axis=1)
                order = np.argsort(dn, axis=1, kind="stable")
                near = np.take_along_axis(near, order, axis=1)
                dn = np.take_along_axis(dn, order, axis=1)
                tie = (np.diff(dn, axis=1) == 0).any(axis=1)  # among the k, or the k-th with the next
                out[a:a + len(d)] = near[:, :k]
                tied.append(a + np.flatnonzero(tie))
            todo = np.concatenate(tied) if tied else todo[:0]
        for i in todo:
            out[i] = np.asarray(self.tree.search_knn_vector_3d(q[i], k)[1], dtype=np.int64)
        return out

    def radius(self, queries: np.ndarray, radius: float) -> list[np.ndarray]:
        """For each of ``queries`` (Q, 3), the indices of the points strictly within ``radius``
        metres of it, nearest first."""
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        direct = self._direct(len(q))
        out = []
        for x in q:
            if direct:
                d = _squared_distances(self.points, x[None])[0]
                inside = np.flatnonzero(d < radius * radius)
                di = d[inside]
                order = np.argsort(di, kind="stable")
                if not (np.diff(di[order]) == 0).any():
                    out.append(inside[order])
                    continue
            out.append(np.asarray(self.tree.search_radius_vector_3d(x, radius)[1], dtype=np.int64))
        return out
