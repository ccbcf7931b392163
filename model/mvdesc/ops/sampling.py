"""Canonical input sampling: the surface the renderer draws, at one density whatever the scan's.

A checkpoint carries a voxel size (``ModelConfig.voxel_size``, metres; 0 = the cloud as given).
Before normals and rendering the cloud is replaced by the centroids of its points in each
occupied cell of an axis-aligned grid of that size, anchored at the cloud frame's origin. The
keypoints stay indices into the user's cloud: each is rendered at its own position, with its
own normal (the cloud's, or estimated on the sampled cloud), so sampling never changes which
points are described or their order. Training draws its views through the same function
(:func:`mvdesc.inference.view_input`), so what a model sees when trained is what it sees when used.

Speed: every request and every registration samples its clouds (in numpy the cost is mostly
the float64 cell arithmetic and the sort of the cell keys). The compiled path computes the
keys in one pass and, when the grid's bounding box has at most :data:`DENSE_CELLS_PER_POINT`
cells per point, numbers the occupied cells by walking the box in key order instead of
sorting; the cells, their order and every sum are the numpy path's
(``tests/ops/test_sampling.py`` checks the bits), so a model trained on one is used on the other.
"""

from __future__ import annotations

import numpy as np

from .. import _native
from ..errors import InputError
from .sampling_constants import MAX_CELL, MAX_KEY

DENSE_CELLS_PER_POINT = 4  # grid boxes up to this many cells per point (plus DENSE_MIN_CELLS) skip the sort
DENSE_MIN_CELLS = 1 << 22


def _span_error(voxel: float) -> InputError:
    """Bad input, not a failure: a cloud whose box holds too many cells (a point very far from
    the others, or coordinates not in metres)."""
    return InputError("cloud_extent", f"the cloud spans too many {voxel} m cells to index (a point very far from "
                                      "the others, or coordinates not in metres?)")


def voxel_keys_reference(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 key per point naming its grid cell: ``floor(p / voxel)`` per axis, packed so
    that key order is (x, y, z) lexicographic order of the cells. (N, 3) metres -> (N,).
    The numpy definition; :func:`voxel_keys` computes the same keys."""
    scaled = np.floor(np.asarray(points, dtype=np.float64) / voxel)
    if len(scaled) and np.abs(scaled).max() >= MAX_CELL:
        raise _span_error(voxel)
    cell = scaled.astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) >= MAX_KEY:
        raise _span_error(voxel)
    return (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]


def _numba_kernels():
    from . import sampling_kernels

    return sampling_kernels


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """:func:`voxel_keys_reference`'s keys (N,) int64, compiled: one pass over (N, 3) metres."""
    return _keys_and_cells(points, voxel)[0]


def _keys_and_cells(points: np.ndarray, voxel: float, compiled: bool = True) -> tuple[np.ndarray, int]:
    """The cell keys (N,) and the number of cells in the grid's bounding box."""
    pts = np.asarray(points)
    if not compiled or not _native.any_compiled() or len(pts) == 0 or pts.dtype not in (np.float32, np.float64):
        keys = voxel_keys_reference(pts, voxel)
        return keys, (int(keys.max()) + 1 if len(keys) else 0)
    keys, span = _native.twins(_numba_kernels).voxel_keys(np.ascontiguousarray(pts), float(voxel))
    if span[0] < 0:
        raise _span_error(voxel)
    return keys, int(span[0] * span[1] * span[2])


def voxel_centroids(points: np.ndarray, voxel: float, compiled: bool = True) -> np.ndarray:
    """The mean of the points in each occupied ``voxel``-metre cell (cells in (x, y, z) order,
    sums in float64). (N, 3) -> (M, 3) float32, M <= N. ``voxel`` <= 0 returns the points as
    float32 (no sampling). ``compiled`` False: the numpy path (the same bits; no numba set-up
    in a process that has not paid it)."""
    return voxel_means(points, voxel, compiled=compiled)[0]


def voxel_means(points: np.ndarray, voxel: float, values: np.ndarray | None = None,
                dense: bool | None = None, compiled: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`voxel_centroids` and, per cell, the mean of ``values`` (N, C) given with the points
    (e.g. normals, to be renormalised by the caller): ((M, 3) float32, (M, C) float32 or None).
    ``dense`` forces (True) or forbids (False) numbering the cells without a sort (default:
    when the grid's box is small enough, see the module docstring); the result is the same.
    ``compiled`` as :func:`voxel_centroids`'."""
    pts = np.asarray(points)
    if voxel <= 0 or len(pts) == 0:
        vals = None if values is None else np.ascontiguousarray(values, dtype=np.float32)
        return np.ascontiguousarray(pts, dtype=np.float32), vals
    inverse, counts = _cells(pts, voxel, dense, compiled)
    return _cell_means(pts, inverse, counts), None if values is None else _cell_means(values, inverse, counts)


def voxel_cells(points: np.ndarray, voxel: float) -> np.ndarray:
    """Which row of :func:`voxel_means` (at the same ``voxel`` > 0) each point (N, 3) falls in:
    (N,) int64 indices."""
    pts = np.asarray(points)
    if not voxel > 0:
        raise ValueError("voxel_cells needs a voxel size > 0 (metres)")
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.asarray(_cells(pts, voxel, None)[0], dtype=np.int64)


def _cells(pts: np.ndarray, voxel: float, dense: bool | None, compiled: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Each point's cell number (N,) and the points per cell (M,), cells in key order."""
    keys, cells = _keys_and_cells(pts, voxel, compiled)
    if dense is None:
        dense = cells <= DENSE_CELLS_PER_POINT * len(pts) + DENSE_MIN_CELLS
    if dense and compiled and _native.any_compiled():
        return _native.twins(_numba_kernels).dense_cells(keys, cells)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return inverse, counts


def _cell_means(a: np.ndarray, inverse: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per-cell means of the rows of ``a`` (N, C): float64 sums in point order, as float32."""
    a64 = np.asarray(a, dtype=np.float64)
    out = np.empty((len(counts), a64.shape[1]), dtype=np.float64)
    for c in range(a64.shape[1]):
        out[:, c] = np.bincount(inverse, weights=a64[:, c], minlength=len(counts))
    return (out / counts[:, None]).astype(np.float32)


def voxel_centroids_reference(points: np.ndarray, voxel: float) -> np.ndarray:
    """Slow, obvious version of :func:`voxel_centroids` (a dict of cells), for tests."""
    cells: dict[tuple[int, int, int], list[np.ndarray]] = {}
    for p in np.asarray(points, dtype=np.float64):
        cells.setdefault(tuple(int(v) for v in np.floor(p / voxel)), []).append(p)
    return np.array([np.mean(cells[c], axis=0) for c in sorted(cells)], dtype=np.float32).reshape(-1, 3)
