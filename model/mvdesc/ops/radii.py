"""Point radii (how large each point is drawn) and the units check on point spacing."""

from __future__ import annotations

import math

import numpy as np

from .. import _native
from ..errors import InputError

RADIUS_NEIGHBOURHOOD = 0.075  # metres, for per-point radii (published preprocessing)
SCALE_LIMIT = 1.0  # metres: a median point spacing above it gets the units warning


def scale_warning(points: np.ndarray, sample: int = 2000, seed: int = 0, compiled: bool | None = None) -> str | None:
    """A warning when the point spacing suggests the cloud is not in metres (e.g. millimetres).

    The spacing is the median distance from ``sample`` random points of ``points`` (N, 3) (finite)
    to their nearest other point (:func:`nearest_other_distance`, ``compiled`` as there),
    measured only when the sample itself does not already show it is at most
    :data:`SCALE_LIMIT` (:func:`_median_surely_within`)."""
    n = points.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(sample, n), replace=False)
    if _median_surely_within(points, idx, SCALE_LIMIT):
        return None
    spacing = float(np.median(nearest_other_distance(points, idx, compiled)))
    if spacing > SCALE_LIMIT:
        return (
            f"median point spacing is {spacing:.3g} units: mvdesc expects metres (indoor RGB-D "
            "fragments have ~0.005 m spacing); if the cloud is in millimetres, divide it by 1000"
        )
    return None


def _median_surely_within(points: np.ndarray, queries: np.ndarray, limit: float) -> bool:
    """Whether the median distance from the distinct ``points[queries]`` ((N, 3) metres) to
    their nearest other point is certainly at most ``limit`` metres, decided from the queries
    alone: in a grid of cubes of side ``limit / 2`` (diagonal below ``limit``), a query sharing
    its cube with another query has its nearest within ``limit``; when more than half do, so
    does the median. False means undecided (measure), never "above"."""
    q = np.floor(np.asarray(points[queries], dtype=np.float64) * (2.0 / limit))
    if len(q) < 2 or np.abs(q).max() >= 2.0**20:
        return False
    _, of_query, counts = np.unique(q, axis=0, return_inverse=True, return_counts=True)
    shared = counts[of_query.ravel()] >= 2
    return int(shared.sum()) >= len(q) // 2 + 1


def nearest_other_distance(points: np.ndarray, queries: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """Distance (Q,) float64 from each point ``points[queries]`` to its nearest other point of
    ``points`` (N, 3), N >= 2, finite (a duplicate is at distance 0).

    Exact. Every call of the units check pays it on a whole cloud for a few thousand queries, so
    building a KD-tree (and importing scipy for it: 0.35 s per process) costs more than the
    queries: the compiled path sorts the points by their projection on a fixed oblique direction
    and scans outward from each query while the projected gap (never more than the distance)
    can still beat the best distance so far. The direction is oblique so that no axis-aligned
    plane (walls, floors of synthetic rooms) projects onto one value. ``compiled`` False: the
    same distances in numpy (:func:`_nearest_other_numpy`: no numba set-up in a process that has
    not paid it); None: compiled where compiled kernels run (:mod:`mvdesc._native`'s, else numba's)."""
    pts = np.asarray(points)
    q = np.asarray(queries, dtype=np.int64)
    if pts.dtype not in (np.float32, np.float64):  # pragma: no cover - other dtypes
        return nearest_other_distance_reference(pts, q)
    pts = np.ascontiguousarray(pts)
    if compiled is False or not _native.any_compiled():
        return _nearest_other_numpy(pts, q)
    kernels = _native.twins(_numba_kernels)
    key = kernels.project(pts, _OBLIQUE)
    order = np.argsort(key)  # the order of equal keys does not change the distances
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return kernels.nearest_other(pts, key, order, rank[q])


def _numba_kernels():
    from . import radii_kernels

    return radii_kernels


# a unit vector with no simple relation to the axes
_OBLIQUE = np.array([0.6177, 0.5031, 0.6044]) / np.linalg.norm([0.6177, 0.5031, 0.6044])


def _nearest_other_numpy(pts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """:func:`nearest_other_distance`'s distances in numpy, bit for bit (the minimum of the same
    float64 squared distances, summed in the kernel's order). The points are bucketed in a grid
    of cell ``h`` (:class:`~mvdesc.ops.neighbours.CellGrid`; first about twice the spacing of a
    surface that fills the cloud's box); a query whose nearest other point in the 27 cells
    around its own lies within ``h`` has found it (anything nearer lies in those cells). The
    others search with ``2h``, ``4h``, ... likewise, and the last few queries (or any still open)
    measure every point."""
    from .neighbours import CELL_MARGIN, CellGrid

    p = pts.astype(np.float64)
    n = len(p)
    cols = np.ascontiguousarray(p.T)
    ext = float((cols.max(axis=1) - cols.min(axis=1)).max())
    h = max(2.0 * ext / math.sqrt(n), 1e-12) if ext > 0 else 1.0
    best = np.full(len(q), np.inf)
    todo = np.arange(len(q))
    for _ in range(6):
        if len(todo) <= 16 or ext / h > 2.0 ** 20:  # a few left: measuring every point is cheaper than a grid
            break
        for r, idx, d in CellGrid(p, h).candidates(p, q[todo]):
            rows = todo[r]
            d = np.where(idx == q[rows][:, None], np.inf, d)  # the query itself (a duplicate still counts)
            best[rows] = np.minimum(best[rows], d.min(axis=1) if d.shape[1] else np.inf)
        todo = todo[best[todo] > (CELL_MARGIN * h) ** 2]
        h *= 2.0
    for j in todo:  # no nearer point within the largest grid: measure them all
        dx, dy, dz = (cols[i] - p[q[j], i] for i in range(3))
        d = (dx * dx + dy * dy) + dz * dz
        d[q[j]] = np.inf
        best[j] = d.min() if n > 1 else np.inf
    return np.sqrt(best)


def nearest_other_distance_reference(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """:func:`nearest_other_distance` with scipy's KD-tree (the nearest two; the first is the query)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    dist, _ = cKDTree(pts).query(pts[np.asarray(queries, dtype=np.int64)], k=2)
    return dist[:, 1]


def point_radii(
    points: np.ndarray, radius: float | str = 0.025, neighbourhood: float = RADIUS_NEIGHBOURHOOD, chunk: int = 8192
) -> np.ndarray:
    """World point radii (N,) in metres, before the renderer's radius ratio.

    ``radius`` a number: that constant. ``"per-point"``: half the mean distance from each point
    to its other neighbours within ``neighbourhood`` metres (0 with fewer than one such
    neighbour; such points are not drawn), as in the published preprocessing.
    """
    n = points.shape[0]
    if not isinstance(radius, str):
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise InputError("bad_parameter", f"radius must be a positive number of metres, got {radius!r}")
        return np.full(n, r, dtype=np.float32)
    if radius != "per-point":
        raise InputError("bad_parameter", f"radius must be a number or 'per-point', got {radius!r}")
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    out = np.zeros(n, dtype=np.float32)
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        sub = cKDTree(points[a:b])
        coo = sub.sparse_distance_matrix(tree, neighbourhood, output_type="coo_matrix")
        rows, cols, dist = coo.row, coo.col, coo.data
        other = cols != rows + a  # a point is not its own neighbour (duplicates still count)
        sums = np.bincount(rows[other], weights=dist[other], minlength=b - a)
        counts = np.bincount(rows[other], minlength=b - a)
        ok = counts > 0
        out[a:b][ok] = (0.5 * sums[ok] / counts[ok]).astype(np.float32)
    return out
