"""The compiled kernels of :mod:`mvdesc.ops.sampling` (numba, imported on first need: see
:mod:`mvdesc._numba`). The numpy definitions and the tests that hold these to them are there."""

from __future__ import annotations

import math

import numpy as np

from .. import _numba
from .sampling_constants import MAX_CELL, MAX_KEY

numba = _numba.get()


@numba.njit(cache=True, nogil=True)
def voxel_keys(pts, voxel):  # pragma: no cover - compiled
    """:func:`voxel_keys_reference` in one pass: the same float64 ``floor(p / voxel)``.
    Returns (keys (N,), span (3,)); span[0] = -1 when a cell index or the packed key would be
    out of range."""
    n = pts.shape[0]
    cell = np.empty((n, 3), np.int64)
    lo = np.full(3, np.iinfo(np.int64).max, np.int64)
    hi = np.full(3, np.iinfo(np.int64).min, np.int64)
    span = np.zeros(3, np.int64)
    keys = np.empty(n, np.int64)
    for i in range(n):
        for a in range(3):
            f = math.floor(np.float64(pts[i, a]) / voxel)
            if not abs(f) < MAX_CELL:  # also NaN
                span[0] = -1
                return keys, span
            c = np.int64(f)
            cell[i, a] = c
            lo[a] = min(lo[a], c)
            hi[a] = max(hi[a], c)
    for a in range(3):
        span[a] = hi[a] - lo[a] + 1
    if float(span[0]) * float(span[1]) * float(span[2]) >= MAX_KEY:
        span[0] = -1
        return keys, span
    for i in range(n):
        keys[i] = ((cell[i, 0] - lo[0]) * span[1] + (cell[i, 1] - lo[1])) * span[2] + (cell[i, 2] - lo[2])
    return keys, span

@numba.njit(cache=True, nogil=True)
def dense_cells(keys, cells):  # pragma: no cover - compiled
    """``np.unique(keys, return_inverse=True, return_counts=True)[1:]`` for keys in
    ``[0, cells)``: mark the occupied keys, number them in key order, look each point up."""
    slot = np.full(cells, -1, np.int32)
    for k in keys:
        slot[k] = 0
    m = 0
    for k in range(cells):
        if slot[k] == 0:
            slot[k] = m
            m += 1
    inverse = np.empty(keys.shape[0], np.int64)
    counts = np.zeros(m, np.int64)
    for i in range(keys.shape[0]):
        j = slot[keys[i]]
        inverse[i] = j
        counts[j] += 1
    return inverse, counts
