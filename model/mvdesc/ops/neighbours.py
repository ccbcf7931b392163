"""Exact neighbour queries over a cloud, without Open3D or scipy on the default path.

:class:`NeighbourSearch` answers the k-nearest and fixed-radius lists the normals and keypoint
frames need. Its answers are defined by one rule, not by a tree's traversal: squared distances
summed as ``(dx*dx + dy*dy) + dz*dz`` in float64, the points ordered by that distance and then by
their index (so on gridded scans, where many neighbours are tied in distance, which tied point is
kept at the k-th place, and in which order tied points come, is fixed), and "within a radius"
strictly below it. The compiled kernels (``mvdesc/csrc/kernels.c``) search a :class:`CellGrid`;
without them scipy's cKDTree gives the candidates and the same rule orders them
(``tests/ops/test_neighbours.py`` holds both to a brute-force sort).

:class:`RadiusIndex` answers the registration's fixed-radius questions (the nearest point within a
bound, how many lie within a radius, the close pairs) as scipy's cKDTree does, from the same
grid searched by the compiled kernels: a register process then never imports scipy's spatial
module (0.2-0.3 s). Without the kernels the tree answers.

Importing Open3D costs 0.3-0.5 s a process; nothing here needs it.
"""

from __future__ import annotations

import threading

import numpy as np

CANDIDATES = 4_000_000  # (query, point) distances held at once by CellGrid.candidates
CELL_MARGIN = 0.999  # of the cell size: against the rounding of the cell indices
# grid spans (cells) from which the packed keys could overflow int64: the tree answers instead
_MAX_CELLS = 2.0 ** 62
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
        self.order = np.argsort(self.key)  # the order within a cell never matters: lists come by (distance, index)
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
        indices ``idx`` (R, C) and float64 squared distances ``d`` (R, C), sorted by distance, then
        index (rows padded with -1 / inf)."""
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
            d = (dx * dx + dy * dy) + dz * dz  # the kernels' sum, in their order
            keep = d < within
            row, pos, d = row[keep], pos[keep], d[keep]
            per = np.bincount(row, minlength=b - a)
            col = np.arange(len(row)) - np.repeat(np.cumsum(per) - per, per)
            width = int(per.max()) if len(per) and len(row) else 0
            dd = np.full((b - a, width), np.inf)
            ii = np.full((b - a, width), -1, dtype=np.int64)
            dd[row, col] = d
            ii[row, col] = self.order[pos]
            o = np.lexsort((ii, dd), axis=1)
            yield np.arange(a, b), np.take_along_axis(ii, o, axis=1), np.take_along_axis(dd, o, axis=1)
            a = b


def _cell_guess(points: np.ndarray, count: int) -> float:
    """A cell size holding about ``count`` points of a surface that fills the points' box."""
    ext = float((points.max(axis=0) - points.min(axis=0)).max()) if len(points) else 0.0
    return max(ext * np.sqrt(max(count, 1) / max(len(points), 1)), 1e-9) if ext > 0 else 1.0


def _compiled_grid(points: np.ndarray, h: float):
    """The compiled search's handle of a :class:`CellGrid` of ``points`` (N, 3) float64 with
    cells of ``h`` metres, or None where it cannot answer (no kernels, no points, points not
    finite, or a span beyond int64 keys): then the tree does."""
    from .. import _native

    if not (_native.available() and len(points) and np.isfinite(h) and h > 0 and np.isfinite(points).all()):
        return None
    ext = points.max(axis=0) - points.min(axis=0)
    # CellGrid's span, in float before it casts cell indices to int64 (where they could wrap)
    if float(np.prod(np.floor(ext / h) + 1 + 2 * _PAD)) >= _MAX_CELLS:
        return None
    return _native.GridHandle(CellGrid(points, h))


def _finite_queries(queries: np.ndarray) -> np.ndarray:
    q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(q).all():
        raise ValueError("neighbour queries must be finite")
    return q


def _squared(points: np.ndarray, idx: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Squared distances (..., C) from ``q`` (..., 3) to ``points[idx]`` (..., C), summed as the grid sums them."""
    d = points[idx] - q[..., None, :]
    return (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]


class NeighbourSearch:
    """k-nearest and radius queries over ``points`` (N, 3) metres, by the module's rule: nearest
    first, ties by the lower index, "within" strictly below the radius. Searches are built on
    first need and kept (thread-safe): a :class:`CellGrid` per cell size searched in C, or
    scipy's cKDTree where the kernels are not built."""

    def __init__(self, points: np.ndarray):
        self.points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self._grids: dict[float, object] = {}
        self._tree = None
        self._lock = threading.Lock()

    def _grid(self, h: float):
        with self._lock:
            if h not in self._grids:
                self._grids[h] = _compiled_grid(self.points, h)
            return self._grids[h]

    @property
    def tree(self):
        """scipy's cKDTree of the points (made on first need, without the compiled kernels)."""
        with self._lock:
            if self._tree is None:
                from scipy.spatial import cKDTree

                self._tree = cKDTree(self.points)
            return self._tree

    @property
    def nbytes(self) -> int:
        """Approximate memory held, bytes: the points and every search built over them (a grid
        or a tree holds about twice the float64 points)."""
        with self._lock:
            built = sum(g is not None for g in self._grids.values()) + (self._tree is not None)
        return int(self.points.nbytes * (1 + 2 * built))

    def knn(self, queries: np.ndarray, k: int) -> np.ndarray:
        """Indices (Q, k) int64 of the ``k`` points nearest to each of ``queries`` (Q, 3), nearest
        first, ties by the lower index (``1 <= k <= N``; finite queries)."""
        q = _finite_queries(queries)
        n = len(self.points)
        if not 1 <= k <= n:
            raise ValueError(f"k must be 1 to {n} (the points), got {k}")
        if not len(q):
            return np.zeros((0, k), np.int64)
        # cells of about k / 2 surface points: the k nearest then mostly lie within the 27 cells
        # around a query's own (measured fastest on cloud_bin_0 at 2.5 cm)
        handle = self._grid(_cell_guess(self.points, max(k // 2, 1)))
        if handle is not None:
            from .. import _native

            return _native.grid_knn(handle, q, k, CELL_MARGIN)[0]
        return self._tree_knn(q, k)

    def _tree_knn(self, q: np.ndarray, k: int) -> np.ndarray:
        """:meth:`knn` from the tree's candidates: asked for more until the last one asked lies
        beyond the k-th (then every point tied with the k-th is among them), then ordered by the rule."""
        out = np.empty((len(q), k), np.int64)
        n = len(self.points)
        todo, take = np.arange(len(q)), min(k + 1, n)
        while len(todo):
            idx = np.asarray(self.tree.query(q[todo], k=take)[1], dtype=np.int64).reshape(len(todo), take)
            d = _squared(self.points, idx, q[todo])
            o = np.lexsort((idx, d), axis=1)
            idx, d = np.take_along_axis(idx, o, axis=1), np.take_along_axis(d, o, axis=1)
            done = (d[:, -1] > d[:, k - 1]) | (take == n)
            out[todo[done]] = idx[done, :k]
            todo, take = todo[~done], min(2 * take, n)
        return out

    def radius(self, queries: np.ndarray, radius: float) -> list[np.ndarray]:
        """For each of ``queries`` (Q, 3), the indices (int64) of the points strictly within
        ``radius`` metres of it, nearest first, ties by the lower index (finite queries)."""
        q = _finite_queries(queries)
        if not len(q) or not len(self.points) or not radius > 0:
            return [np.zeros(0, np.int64) for _ in range(len(q))]
        r2 = float(radius) * float(radius)
        handle = self._grid(max(float(radius) / CELL_MARGIN, 1e-9))  # the 27 cells around a query's own hold the radius
        if handle is not None:
            from .. import _native

            counts, idx, _ = _native.grid_within(handle, q, 1, r2)
            return np.split(idx, np.cumsum(counts)[:-1])
        out = []
        for x, near in zip(q, self.tree.query_ball_point(q, float(radius))):  # at most r: filtered below
            idx = np.asarray(near, dtype=np.int64)
            d = _squared(self.points, idx, x)
            keep = d < r2
            idx, d = idx[keep], d[keep]
            out.append(idx[np.lexsort((idx, d))])
        return out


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
        if radius not in self._grids:
            self._grids[radius] = _compiled_grid(self.points, radius / CELL_MARGIN) if radius > 0 else None
        return self._grids[radius]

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

    def nearest_index(self, queries: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray]:
        """Each of ``queries``' (Q, 3) nearest point closer than ``bound`` metres (strictly), ties
        by the lower index: its index (Q,) int64, -1 where none is, and squared distance (Q,)
        float64, inf where none is (the correspondences of ICP)."""
        from .. import _native

        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        idx, d2 = np.full(len(q), -1, np.int64), np.full(len(q), np.inf)
        if not len(q) or not len(self.points) or not bound > 0:
            return idx, d2
        handle = self._grid(bound)
        if handle is not None:
            return _native.grid_nearest_index(handle, q, 1, bound * bound)
        ok = np.flatnonzero(np.isfinite(q).all(axis=1))
        for i, near in zip(ok, self.tree.query_ball_point(q[ok], bound)):  # at most the bound: filtered below
            near = np.asarray(near, dtype=np.int64)
            d = _squared(self.points, near, q[i])
            keep = d < bound * bound
            if keep.any():
                j = np.lexsort((near[keep], d[keep]))[0]
                idx[i], d2[i] = near[keep][j], d[keep][j]
        return idx, d2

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
