"""Point radii (how large each point is drawn) and the units check on point spacing."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

try:  # numba is a dependency; scipy does the same work where its import breaks
    import numba
except Exception:  # pragma: no cover - exercised only where numba is broken
    numba = None

RADIUS_NEIGHBOURHOOD = 0.075  # metres, for per-point radii (published preprocessing)


def scale_warning(points: np.ndarray, sample: int = 2000, seed: int = 0) -> str | None:
    """A warning when the point spacing suggests the cloud is not in metres (e.g. millimetres).

    The spacing is the median distance from ``sample`` random points of ``points`` (N, 3) (finite)
    to their nearest other point."""
    n = points.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(sample, n), replace=False)
    spacing = float(np.median(nearest_other_distance(points, idx)))
    if spacing > 1.0:
        return (
            f"median point spacing is {spacing:.3g} units: mvdesc expects metres (indoor RGB-D "
            "fragments have ~0.005 m spacing); if the cloud is in millimetres, divide it by 1000"
        )
    return None


def nearest_other_distance(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Distance (Q,) float64 from each point ``points[queries]`` to its nearest other point of
    ``points`` (N, 3), N >= 2, finite (a duplicate is at distance 0).

    Exact. Every call of the units check pays it on a whole cloud for a few thousand queries, so
    building a KD-tree (and importing scipy for it: 0.35 s per process) costs more than the
    queries: the compiled path sorts the points by their projection on a fixed oblique direction
    and scans outward from each query while the projected gap (never more than the distance)
    can still beat the best distance so far. The direction is oblique so that no axis-aligned
    plane (walls, floors of synthetic rooms) projects onto one value."""
    pts = np.asarray(points)
    q = np.asarray(queries, dtype=np.int64)
    if numba is None or pts.dtype not in (np.float32, np.float64):  # pragma: no cover - numba broken
        return nearest_other_distance_reference(pts, q)
    pts = np.ascontiguousarray(pts)
    key = _project_kernel(pts, _OBLIQUE)
    order = np.argsort(key)  # the order of equal keys does not change the distances
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return _nearest_other_kernel(pts, key, order, rank[q])


# a unit vector with no simple relation to the axes
_OBLIQUE = np.array([0.6177, 0.5031, 0.6044]) / np.linalg.norm([0.6177, 0.5031, 0.6044])


def nearest_other_distance_reference(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """:func:`nearest_other_distance` with scipy's KD-tree (the nearest two; the first is the query)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    dist, _ = cKDTree(pts).query(pts[np.asarray(queries, dtype=np.int64)], k=2)
    return dist[:, 1]


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _project_kernel(pts, direction):  # pragma: no cover - compiled
        """float64 projections (N,) of the points (N, 3) on the unit vector ``direction``."""
        out = np.empty(pts.shape[0], np.float64)
        for i in range(pts.shape[0]):
            out[i] = (np.float64(pts[i, 0]) * direction[0] + np.float64(pts[i, 1]) * direction[1]
                      + np.float64(pts[i, 2]) * direction[2])
        return out

    @numba.njit(cache=True, nogil=True)
    def _nearest_other_kernel(pts, key, order, start):  # pragma: no cover - compiled
        """For each position ``start[j]`` of ``order`` (the points (N, 3) sorted by ``key``), the
        distance to the nearest other point: scan both ways while the key gap can still beat the
        best so far (with a margin for the keys' rounding). float64 arithmetic, as scipy's KD-tree."""
        n = order.shape[0]
        out = np.empty(start.shape[0], np.float64)
        slack = 0.0  # rounding of the keys: a few ulps of the largest
        for i in range(n):
            slack = max(slack, abs(key[i]))
        slack *= 1e-12
        for j in range(start.shape[0]):
            s = start[j]
            p = order[s]
            x0, y0, z0 = np.float64(pts[p, 0]), np.float64(pts[p, 1]), np.float64(pts[p, 2])
            k0 = key[p]
            best = np.inf
            for step in (-1, 1):
                i = s + step
                while 0 <= i < n and best > 0.0:
                    k = order[i]
                    g = abs(key[k] - k0) - slack
                    if g > 0.0 and g * g > best:
                        break
                    dx = np.float64(pts[k, 0]) - x0
                    dy = np.float64(pts[k, 1]) - y0
                    dz = np.float64(pts[k, 2]) - z0
                    d = dx * dx + dy * dy + dz * dz
                    if d < best:
                        best = d
                    i += step
            out[j] = math.sqrt(best)
        return out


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
