"""The compiled kernels of :mod:`mvdesc.ops.radii` (numba, imported on first need: see
:mod:`mvdesc._numba`)."""

from __future__ import annotations

import math

import numpy as np

from .. import _numba

numba = _numba.get()


@numba.njit(cache=True, nogil=True)
def project(pts, direction):  # pragma: no cover - compiled
    """float64 projections (N,) of the points (N, 3) on the unit vector ``direction``."""
    out = np.empty(pts.shape[0], np.float64)
    for i in range(pts.shape[0]):
        out[i] = (np.float64(pts[i, 0]) * direction[0] + np.float64(pts[i, 1]) * direction[1]
                  + np.float64(pts[i, 2]) * direction[2])
    return out

@numba.njit(cache=True, nogil=True)
def nearest_other(pts, key, order, start):  # pragma: no cover - compiled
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
