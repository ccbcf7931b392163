"""Point radii (how large each point is drawn) and the units check on point spacing."""

from __future__ import annotations

import math

import numpy as np

from .. import _numba
from ..errors import InputError

RADIUS_NEIGHBOURHOOD = 0.075  # metres, for per-point radii (published preprocessing)


def scale_warning(points: np.ndarray, sample: int = 2000, seed: int = 0, compiled: bool | None = None) -> str | None:
    """A warning when the point spacing suggests the cloud is not in metres (e.g. millimetres).

    The spacing is the median distance from ``sample`` random points of ``points`` (N, 3) (finite)
    to their nearest other point (:func:`nearest_other_distance`, ``compiled`` as there)."""
    n = points.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(sample, n), replace=False)
    spacing = float(np.median(nearest_other_distance(points, idx, compiled)))
    if spacing > 1.0:
        return (
            f"median point spacing is {spacing:.3g} units: mvdesc expects metres (indoor RGB-D "
            "fragments have ~0.005 m spacing); if the cloud is in millimetres, divide it by 1000"
        )
    return None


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
    not paid it); None: compiled where numba imports."""
    pts = np.asarray(points)
    q = np.asarray(queries, dtype=np.int64)
    if pts.dtype not in (np.float32, np.float64):  # pragma: no cover - other dtypes
        return nearest_other_distance_reference(pts, q)
    pts = np.ascontiguousarray(pts)
    if compiled is False or not _numba.available():
        return _nearest_other_numpy(pts, q)
    from .radii_kernels import _nearest_other_kernel, _project_kernel

    key = _project_kernel(pts, _OBLIQUE)
    order = np.argsort(key)  # the order of equal keys does not change the distances
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return _nearest_other_kernel(pts, key, order, rank[q])


# a unit vector with no simple relation to the axes
_OBLIQUE = np.array([0.6177, 0.5031, 0.6044]) / np.linalg.norm([0.6177, 0.5031, 0.6044])
NEAREST_PAIRS = 4_000_000  # candidate distances held at once by the numpy path


def _squared(p: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """float64 squared distances between points ``rows`` and ``cols`` of ``p``, summed as the kernel does."""
    d = [p[cols, i] - p[rows, i] for i in range(3)]
    return (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]


def _ranges_min(p: np.ndarray, q: np.ndarray, order: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                best: np.ndarray, skip: np.ndarray) -> None:
    """Lower ``best[j]`` (squared) to the nearest of points ``order[lo[j]:hi[j]]`` to point
    ``q[j]``, position ``skip[j]`` of ``order`` excluded (the query itself); in pieces of about
    :data:`NEAREST_PAIRS` distances."""
    counts = np.maximum(hi - lo, 0)
    ends = np.cumsum(counts)
    a = 0
    while a < len(q):
        b = max(int(np.searchsorted(ends, (ends[a - 1] if a else 0) + NEAREST_PAIRS, side="right")), a + 1)
        c = counts[a:b]
        entry = np.repeat(np.arange(a, b), c)
        at = lo[entry] + (np.arange(len(entry)) - np.repeat(np.cumsum(c) - c, c))
        d = _squared(p, q[entry], order[at])
        d[at == skip[entry]] = np.inf
        np.minimum.at(best, entry, d)
        a = b


def _nearest_other_numpy(pts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """:func:`nearest_other_distance`'s distances in numpy, bit for bit (the minimum of the same
    float64 squared distances). The points are bucketed in a grid of cell ``h`` (first about
    twice the spacing of a surface that fills the cloud's box); a query whose nearest point in
    the 27 cells around its own lies within ``h`` has found it (anything nearer lies in those
    cells). The others search the cells within ``2h``, ``4h``, ... likewise, and a query still
    open after that measures every point."""
    p = pts.astype(np.float64)
    n = len(p)
    lo_box = p.min(axis=0)
    ext = float((p.max(axis=0) - lo_box).max())
    h = max(2.0 * ext / math.sqrt(n), 1e-12) if ext > 0 else 1.0
    best = np.full(len(q), np.inf)
    todo = np.arange(len(q))
    for _ in range(6):
        if not len(todo) or not np.isfinite(h) or ext / h > 2.0 ** 20:
            break
        cell = np.floor((p - lo_box) / h).astype(np.int64)
        span = cell.max(axis=0) + 3  # room for the -1 / +1 neighbours
        key = ((cell[:, 0] + 1) * span[1] + cell[:, 1] + 1) * span[2] + cell[:, 2] + 1
        order = np.argsort(key, kind="stable")
        skey = key[order]
        rank = np.empty(n, np.int64)
        rank[order] = np.arange(n)
        qq = q[todo]
        qkey = key[qq]
        b = best[todo]
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    k = qkey + (dx * span[1] + dy) * span[2] + dz
                    _ranges_min(p, qq, order, np.searchsorted(skey, k, "left"), np.searchsorted(skey, k, "right"),
                                b, rank[qq])
        best[todo] = b
        found = b <= (0.999 * h) ** 2  # a margin against the rounding of the cell indices
        todo = todo[~found]
        h *= 2.0
    if len(todo):  # no nearer point within the largest grid: measure them all
        every = np.arange(n)
        sub = best[todo]
        _ranges_min(p, q[todo], every, np.zeros(len(todo), np.int64), np.full(len(todo), n), sub, q[todo])
        best[todo] = sub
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
