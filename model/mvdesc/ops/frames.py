"""Keypoint frames from the data: a tangent direction per keypoint that turns with the cloud.

The renderer's frame at a keypoint is its normal plus a reference direction; by default that
is the checkpoint's ``up`` vector in the cloud's own frame (consistent across upright scans,
arbitrary across rotated ones). :func:`tangent_axes` gives one from the surface around the
keypoint instead, so a rotated cloud gets the same frame, rotated (``DescribeOptions.frame``).
Positions in metres.
"""

from __future__ import annotations

import numpy as np

from .neighbours import NeighbourSearch


def tangent_axes(points: np.ndarray, positions: np.ndarray, normals: np.ndarray, radius: float,
                 search: NeighbourSearch | None = None) -> np.ndarray:
    """Unit tangent axes (K, 3) float32 at ``positions`` (K, 3) with unit ``normals`` (K, 3): the
    major axis (PCA, float64) of the offsets to the ``points`` (N, 3) within ``radius`` metres,
    projected on the tangent plane, signed toward the side with the larger sum of projections
    (as SHOT's frame is). Fewer than 3 neighbours: the tangent direction nearest the world axis
    least aligned with the normal (a fixed choice). The neighbours come nearest first, ties by the
    lower index (:class:`~mvdesc.ops.neighbours.NeighbourSearch`; ``search``: one of ``points``
    when the caller has one)."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    out = np.zeros_like(pos)
    if len(pos) == 0:
        return out.astype(np.float32)
    pts = np.asarray(points, dtype=np.float64)
    search = search if search is not None else NeighbourSearch(pts)
    for k, near in enumerate(search.radius(pos, radius)):
        q = pts[near] - pos[k]
        q -= np.outer(q @ nrm[k], nrm[k])
        if len(q) >= 3:
            axis = np.linalg.eigh(q.T @ q)[1][:, 2]
            out[k] = axis if (q @ axis).sum() >= 0 else -axis
        else:
            e = np.zeros(3)
            e[int(np.argmin(np.abs(nrm[k])))] = 1.0
            out[k] = e - (e @ nrm[k]) * nrm[k]
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)
    return out.astype(np.float32)
