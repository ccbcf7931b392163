"""Exact neighbour queries that return Open3D's KD-tree answers, bit for bit, without Open3D
where there is nothing to choose (importing Open3D alone costs about a second).

The normals and keypoint frames must be the ones Open3D's tree gives: on gridded scans many
neighbours are tied in distance, and which tied point a search keeps (and in which order the
neighbours come, which changes the last bits of their sums) is the tree's choice. So the direct
search answers only where the answer is unique: it computes the squared distances as Open3D
does (float64, ``(dx*dx + dy*dy) + dz*dz``), keeps the ``k`` nearest (or those strictly within
the radius) in distance order, and hands a query to the tree whenever two of the distances it
kept (and, for ``k`` nearest, the next one) are equal (``tests/ops/test_neighbours.py``).

The direct search buckets the points in a grid of cell ``h`` (:class:`CellGrid`): every point
within ``h`` of a query lies in the 27 cells around the query's own, so a query whose ``k + 1``
nearest candidates there lie within ``h`` has its exact answer, and the others try again with
``2h``, then the tree; a radius query looks at the 125 cells of ``r / 2`` around its own, which
hold every point within ``r``. Once Open3D is imported (or for more than
:data:`DIRECT_QUERIES` queries) the tree answers everything: it is then the faster way (16
keypoints' normals and frames: 20 against 34 ms). Positions in metres.

:class:`RadiusIndex` answers the registration's fixed-radius questions (the nearest point within a
bound, how many lie within a radius, the close pairs) as scipy's cKDTree does, from the same
grid searched by the compiled kernels (``mvdesc/csrc/kernels.c``): a register process then never
imports scipy's spatial module (0.2-0.3 s). Without the kernels the tree answers.
"""

from __future__ import annotations

import sys

import numpy as np

from .._open3d import open3d

CANDIDATES = 4_000_000  # (query, point) distances held at once by the direct search
# queries above which importing Open3D and building its tree costs less than the direct search
# (about 1 s against 0.6 ms per query on cloud_bin_0 at 2.5 cm, 2-vCPU Xeon without AMX)
DIRECT_QUERIES = 2000
GRID_ROUNDS = 4  # cell sizes tried (each twice the last) before a k-nearest query goes to the tree
CELL_MARGIN = 0.999  # of the cell size: against the rounding of the cell indices
_PAD = 4  # cells of room around the grid in the key packing: neighbours up to 2 x 2 cells outside stay distinct


class CellGrid:
    """The points (N, 3) float64 bucketed in cells of ``h`` metres, for candidate lists of the
    cells around queries (also the units check's, :func:`mvdesc.ops.radii.nearest_other_distance`)."""

    def __init__(self, points: np.ndarray, h: float):
        self.points, self.h = points, h
        cols = np.ascontiguousarray(points.T)  # column reductions are much faster than axis-0 ones
        self.lo = cols.min(axis=1)
        cell = np.floor((points - self.lo) / h).astype(np.int64)
        self.top = np.floor((cols.max(axis=1) - self.lo) / h).astype(np.int64)  # the last cell along each axis
        self.span = self.top + 1 + 2 * _PAD
        self.pad = _PAD
        self.key = self._pack(cell)
        self.order = np.argsort(self.key)  # the order within a cell never matters: ties go to the tree
        self.sorted = self.key[self.order]
        self.xyz = [np.ascontiguousarray(points[self.order, i]) for i in range(3)]  # in cell order

    def _pack(self, cell: np.ndarray) -> np.ndarray:
        """One int64 key per cell (R, 3) with indices in ``-_PAD .. top + _PAD``, distinct for distinct cells."""
        return ((cell[:, 0] + _PAD) * self.span[1] + cell[:, 1] + _PAD) * self.span[2] + cell[:, 2] + _PAD

    def candidates(self, queries: np.ndarray, rows: np.ndarray, within: float = np.inf, reach: int = 1):
        """For queries ``rows`` (of ``queries`` (Q, 3)), the points of the cells within ``reach``
        cells of each one's own (27 for 1: every point within ``h``; ``reach * h`` in general),
        squared distance below ``within`` (metres squared), in pieces of about :data:`CANDIDATES`:
        ``(r, idx, d)`` with ``r`` (R,) positions in ``rows`` and per row the candidates' point
        indices ``idx`` (R, C) and float64 squared distances ``d`` (R, C), sorted by distance
        (rows padded with -1 / inf)."""
        if not 1 <= reach <= _PAD // 2:
            raise ValueError(f"reach must be 1 to {_PAD // 2} cells")
        cell = np.floor((queries[rows] - self.lo) / self.h).astype(np.int64)
        # a query more than ``reach`` cells outside the grid has no point within reach * h
        inside = np.all((cell >= -reach) & (cell <= self.top + reach), axis=1)
        cell = np.clip(cell, -reach, self.top + reach)
        steps = range(-reach, reach + 1)
        offsets = np.array([(dx * self.span[1] + dy) * self.span[2] + dz for dx in steps for dy in steps for dz in steps])
        keys = self._pack(cell)[:, None] + offsets[None, :]  # (R, (2 reach + 1)^3)
        lo = np.searchsorted(self.sorted, keys, side="left")
        hi = np.searchsorted(self.sorted, keys, side="right")
        lo[~inside], hi[~inside] = 0, 0
        counts = (hi - lo).sum(axis=1)
        ends = np.cumsum(counts)
        a = 0
        while a < len(rows):
            b = max(int(np.searchsorted(ends, (ends[a - 1] if a else 0) + CANDIDATES, side="right")), a + 1)
            seg = (hi[a:b] - lo[a:b]).ravel()
            pos = np.repeat(lo[a:b].ravel() - np.cumsum(seg) + seg, seg) + np.arange(int(seg.sum()))
            row = np.repeat(np.arange(b - a), counts[a:b])
            qx, qy, qz = (queries[rows[a:b], i][row] for i in range(3))
            dx, dy, dz = self.xyz[0][pos] - qx, self.xyz[1][pos] - qy, self.xyz[2][pos] - qz
            d = (dx * dx + dy * dy) + dz * dz  # Open3D's sum, in its order
            keep = d < within
            row, pos, d = row[keep], pos[keep], d[keep]
            per = np.bincount(row, minlength=b - a)
            col = np.arange(len(row)) - np.repeat(np.cumsum(per) - per, per)
            width = int(per.max()) if len(per) and len(row) else 0
            dd = np.full((b - a, width), np.inf)
            ii = np.full((b - a, width), -1, dtype=np.int64)
            dd[row, col] = d
            ii[row, col] = self.order[pos]
            o = np.argsort(dd, axis=1, kind="stable")
            yield np.arange(a, b), np.take_along_axis(ii, o, axis=1), np.take_along_axis(dd, o, axis=1)
            a = b


def _tied(d: np.ndarray, upto: np.ndarray) -> np.ndarray:
    """(R,) whether a row of sorted distances ``d`` (R, C) has two equal ones among its first ``upto`` (R,)."""
    if not d.shape[1]:
        return np.zeros(len(d), bool)
    eq = np.c_[np.zeros(len(d), np.int64), np.cumsum(d[:, 1:] == d[:, :-1], axis=1)]  # equal pairs before each
    last = np.maximum(upto, 1) - 1
    return eq[np.arange(len(d)), last] > 0


def open3d_loaded() -> bool:
    """Whether this process has imported Open3D (then its tree is cheaper than the direct search)."""
    return "open3d" in sys.modules


def _cell_guess(points: np.ndarray, count: int) -> float:
    """A cell size holding about ``count`` points of a surface that fills the points' box."""
    ext = float((points.max(axis=0) - points.min(axis=0)).max()) if len(points) else 0.0
    return max(ext * np.sqrt(max(count, 1) / max(len(points), 1)), 1e-9) if ext > 0 else 1.0


class NeighbourSearch:
    """Nearest-neighbour and radius queries over ``points`` (N, 3) metres; Open3D's KD-tree
    (``KDTreeFlann``, float64) is built on first need, or given as ``tree``."""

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
        return self._tree is None and count <= DIRECT_QUERIES and not open3d_loaded()

    def knn(self, queries: np.ndarray, k: int) -> np.ndarray:
        """Indices (Q, k) of the ``k`` points nearest to each of ``queries`` (Q, 3), nearest first
        (``k`` <= N)."""
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        n = len(self.points)
        out = np.empty((len(q), k), dtype=np.int64)
        todo = np.arange(len(q))
        take = min(k + 1, n)  # one more than kept: a tie at the boundary is a choice too
        if self._direct(len(q)) and n:
            # cells of about take / 2 surface points: the take nearest then mostly lie within one
            # cell (measured fastest on cloud_bin_0 at 2.5 cm); a query that needs more tries 2 h
            h = _cell_guess(self.points, max(take // 2, 1))
            for _ in range(GRID_ROUNDS):
                if not len(todo):
                    break
                done = np.zeros(len(todo), bool)
                for r, idx, d in CellGrid(self.points, h).candidates(q, todo):
                    if d.shape[1] < take:
                        continue  # too few candidates in every row of this piece: a larger cell
                    complete = (d[:, take - 1] <= (CELL_MARGIN * h) ** 2) | (take == n)
                    tied = _tied(d, np.full(len(d), take))
                    good = complete & ~tied
                    out[todo[r[good]]] = idx[good, :k]
                    for i in todo[r[complete & tied]]:  # tied: the tree decides
                        out[i] = self._tree_knn(q[i], k)
                    done[r[complete]] = True
                todo = todo[~done]
                h *= 2.0
        for i in todo:
            out[i] = self._tree_knn(q[i], k)
        return out

    def _tree_knn(self, x: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(self.tree.search_knn_vector_3d(x, k)[1], dtype=np.int64)

    def radius(self, queries: np.ndarray, radius: float) -> list[np.ndarray]:
        """For each of ``queries`` (Q, 3), the indices of the points strictly within ``radius``
        metres of it, nearest first."""
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        if not self._direct(len(q)) or not len(q) or not len(self.points):
            return [self._tree_radius(x, radius) for x in q]
        out: list[np.ndarray] = [np.zeros(0, np.int64)] * len(q)  # nothing within the radius
        r2 = radius * radius
        # one round: cells of r / 2, two around each query's own, hold every point within r
        grid = CellGrid(self.points, max(radius / (2 * CELL_MARGIN), 1e-9))
        for r, idx, d in grid.candidates(q, np.arange(len(q)), within=r2, reach=2):
            count = np.isfinite(d).sum(axis=1)
            tied = _tied(d, count)
            for j, c, t in zip(r, count, tied):
                out[j] = self._tree_radius(q[j], radius) if t else idx[j - r[0], :c].copy()
        return out

    def _tree_radius(self, x: np.ndarray, radius: float) -> np.ndarray:
        return np.asarray(self.tree.search_radius_vector_3d(x, radius)[1], dtype=np.int64)


# grid spans (cells) from which the packed keys could overflow int64: the tree answers instead
_MAX_CELLS = 2.0 ** 62


class RadiusIndex:
    """Fixed-radius queries over ``points`` (N, 3) metres with scipy's cKDTree's answers, bit for
    bit (``tests/ops/test_radius_index.py``): squared distances summed as the tree sums them,
    ``(dx*dx + dy*dy) + dz*dz`` in float64, and its boundaries (the nearest point *below* a
    bound; counts and pairs *at most* a radius away). Where the compiled kernels are built, a
    :class:`CellGrid` of cells just over each radius asked is searched in C (one grid per radius,
    made on first use); else, or for points the grid cannot pack (not finite, or spans beyond
    int64 keys), the tree. A query that is not finite has no neighbour. Each query looks at the
    27 cells around its own, which hold every point within the radius."""

    def __init__(self, points: np.ndarray):
        self.points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self._grids: dict[float, object] = {}
        self._tree = None

    @property
    def tree(self):
        """scipy's cKDTree of the points (made on first need)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        return self._tree

    def _grid(self, radius: float):
        """The compiled search's handle for ``radius``, or None where the tree must answer."""
        from .. import _native

        if radius in self._grids:
            return self._grids[radius]
        handle = None
        if (_native.available() and len(self.points) and np.isfinite(radius) and radius > 0
                and np.isfinite(self.points).all()):
            ext = self.points.max(axis=0) - self.points.min(axis=0)
            h = radius / CELL_MARGIN
            # CellGrid's span, in float before it casts cell indices to int64 (where they could wrap)
            if float(np.prod(np.floor(ext / h) + 1 + 2 * _PAD)) < _MAX_CELLS:
                handle = _native.GridHandle(CellGrid(self.points, h))
        self._grids[radius] = handle
        return handle

    def _ask(self, queries: np.ndarray, radius: float, none, grid, tree) -> np.ndarray:
        """One answer per query (Q, 3): ``none`` where there are no points (or the query is not
        finite, which the tree refuses and the grid finds nothing near), else ``grid(handle, q)``
        or, without a grid, ``tree(finite queries)``."""
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        out = np.full(len(q), none)
        if not len(q) or not len(self.points):
            return out
        handle = self._grid(radius)
        if handle is not None:
            return grid(handle, q)
        ok = np.isfinite(q).all(axis=1)
        out[ok] = np.asarray(tree(q[ok])).reshape(-1)
        return out

    def nearest(self, queries: np.ndarray, bound: float) -> np.ndarray:
        """Distance (Q,) float64 from each of ``queries`` (Q, 3) to its nearest point closer than
        ``bound`` metres, inf where none is (``cKDTree.query(q, k=1, distance_upper_bound=bound)``)."""
        from .. import _native

        return self._ask(queries, bound, np.inf, lambda h, q: _native.grid_nearest(h, q, 1, bound * bound),
                         lambda q: self.tree.query(q, k=1, distance_upper_bound=bound)[0])

    def count(self, queries: np.ndarray, radius: float) -> np.ndarray:
        """How many points (Q,) int64 lie at most ``radius`` metres from each of ``queries`` (Q, 3)
        (``cKDTree.query_ball_point(q, radius, return_length=True)``)."""
        from .. import _native

        return self._ask(queries, radius, np.int64(0), lambda h, q: _native.grid_count(h, q, 1, radius * radius),
                         lambda q: self.tree.query_ball_point(q, radius, return_length=True))

    def pairs(self, radius: float) -> np.ndarray:
        """The pairs (P, 2) int64 ``(i, j)``, i < j, of points at most ``radius`` metres apart,
        sorted (``cKDTree.query_pairs(radius)``)."""
        from .. import _native

        if len(self.points) < 2:
            return np.zeros((0, 2), np.int64)
        handle = self._grid(radius)
        if handle is None:
            p = np.asarray(self.tree.query_pairs(radius, output_type="ndarray"), dtype=np.int64).reshape(-1, 2)
        else:
            p = _native.grid_pairs(handle, 1, radius * radius)
        return p[np.lexsort((p[:, 1], p[:, 0]))]
