"""Canonical input sampling: the surface the renderer draws, at one density whatever the scan's.

A checkpoint carries a voxel size (``ModelConfig.voxel_size``, metres; 0 = the cloud as given).
Before normals and rendering the cloud is replaced by the centroids of its points in each
occupied cell of an axis-aligned grid of that size, anchored at the cloud frame's origin. The
keypoints stay indices into the user's cloud: each is rendered at its own position, with its
own normal (the cloud's, or estimated on the sampled cloud), so sampling never changes which
points are described or their order. Training draws its views through the same function
(:func:`mvdesc.inference.view_input`), so what a model sees when trained is what it sees when used.
"""

from __future__ import annotations

import numpy as np


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 key per point naming its grid cell: ``floor(p / voxel)`` per axis, packed so
    that key order is (x, y, z) lexicographic order of the cells. (N, 3) metres -> (N,)."""
    cell = np.floor(np.asarray(points, dtype=np.float64) / voxel).astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) >= 2.0 ** 62:
        raise ValueError(f"the cloud spans too many {voxel} m cells to index")
    return (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]


def voxel_centroids(points: np.ndarray, voxel: float) -> np.ndarray:
    """The mean of the points in each occupied ``voxel``-metre cell (cells in (x, y, z) order,
    sums in float64). (N, 3) -> (M, 3) float32, M <= N. ``voxel`` <= 0 returns the points as
    float32 (no sampling)."""
    return voxel_means(points, voxel)[0]


def voxel_means(points: np.ndarray, voxel: float, values: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`voxel_centroids` and, per cell, the mean of ``values`` (N, C) given with the points
    (e.g. normals, to be renormalised by the caller): ((M, 3) float32, (M, C) float32 or None)."""
    pts = np.asarray(points)
    if voxel <= 0 or len(pts) == 0:
        vals = None if values is None else np.ascontiguousarray(values, dtype=np.float32)
        return np.ascontiguousarray(pts, dtype=np.float32), vals
    _, inverse, counts = np.unique(voxel_keys(pts, voxel), return_inverse=True, return_counts=True)

    def mean(a: np.ndarray) -> np.ndarray:
        a64 = np.asarray(a, dtype=np.float64)
        out = np.empty((len(counts), a64.shape[1]), dtype=np.float64)
        for c in range(a64.shape[1]):
            out[:, c] = np.bincount(inverse, weights=a64[:, c], minlength=len(counts))
        return (out / counts[:, None]).astype(np.float32)

    return mean(pts), None if values is None else mean(values)


def voxel_centroids_reference(points: np.ndarray, voxel: float) -> np.ndarray:
    """Slow, obvious version of :func:`voxel_centroids` (a dict of cells), for tests."""
    cells: dict[tuple[int, int, int], list[np.ndarray]] = {}
    for p in np.asarray(points, dtype=np.float64):
        cells.setdefault(tuple(int(v) for v in np.floor(p / voxel)), []).append(p)
    return np.array([np.mean(cells[c], axis=0) for c in sorted(cells)], dtype=np.float32).reshape(-1, 3)
