"""Candidate correspondences and how a transform fits them: mutual nearest neighbours in
descriptor space, keypoint residuals, and a transform's inliers among the correspondences.

Keypoints (K, 3) metres; correspondences (C, 2) int64 rows ``(source row, target row)``;
transforms (4, 4), source -> target.
"""

from __future__ import annotations

import numpy as np

from .result import StageFit


def nearest_both_ways(desc_source: np.ndarray, desc_target: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Each source row's nearest target row (Ks,) and each target row's nearest source row (Kt,)
    in descriptor space (Euclidean), or None when either side is empty."""
    from scipy.spatial import cKDTree

    ds = np.asarray(desc_source, dtype=np.float32)
    dt = np.asarray(desc_target, dtype=np.float32)
    if len(ds) == 0 or len(dt) == 0:
        return None
    return cKDTree(dt).query(ds, k=1)[1], cKDTree(ds).query(dt, k=1)[1]


def mutual_matches(desc_source: np.ndarray, desc_target: np.ndarray) -> np.ndarray:
    """Mutual nearest neighbours in descriptor space (Euclidean).

    ``desc_source``: (Ks, D), ``desc_target``: (Kt, D) -> (C, 2) int64 rows ``(s, t)`` with
    t = NN(s) in target and s = NN(t) in source, sorted by ``s``.
    """
    nn = nearest_both_ways(desc_source, desc_target)
    if nn is None:
        return np.zeros((0, 2), dtype=np.int64)
    s2t, t2s = nn
    s = np.arange(len(s2t))
    ok = t2s[s2t] == s
    return np.stack((s[ok], s2t[ok]), axis=1).astype(np.int64)


def nearest_matches(desc_source: np.ndarray, desc_target: np.ndarray) -> np.ndarray:
    """Each keypoint's nearest neighbour in the other cloud's descriptors, from both sides:
    (C, 2) int64 rows ``(s, t)``, ``Ks + Kt`` at most (a mutual pair once), sorted by ``(s, t)``.
    At low overlap most of a keypoint's right partners are not mutual nearest neighbours."""
    nn = nearest_both_ways(desc_source, desc_target)
    if nn is None:
        return np.zeros((0, 2), dtype=np.int64)
    s2t, t2s = nn
    rows = np.concatenate([np.stack((np.arange(len(s2t)), s2t), 1), np.stack((t2s, np.arange(len(t2s))), 1)])
    return np.unique(rows.astype(np.int64), axis=0)


def candidate_matches(desc_source: np.ndarray, desc_target: np.ndarray, kind: str, limit: int | None = None) -> tuple[np.ndarray, int]:
    """The candidate correspondences of ``kind`` (``"mutual"``: :func:`mutual_matches`,
    ``"both"``: :func:`nearest_matches`) and how many were left out: beyond ``limit`` rows only
    the ``limit`` nearest in descriptor space are kept (ties by row order), still sorted by ``(s, t)``."""
    corr = mutual_matches(desc_source, desc_target) if kind == "mutual" else nearest_matches(desc_source, desc_target)
    if limit is None or len(corr) <= limit:
        return corr, 0
    d = np.linalg.norm(np.asarray(desc_source, dtype=np.float32)[corr[:, 0]]
                       - np.asarray(desc_target, dtype=np.float32)[corr[:, 1]], axis=1)
    keep = np.sort(np.argsort(d, kind="stable")[:limit])
    return corr[keep], int(len(corr) - limit)


def residuals(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray) -> np.ndarray:
    """|T s - t| for every correspondence row, metres."""
    if len(corr) == 0:
        return np.zeros(0)
    s = src[corr[:, 0]].astype(np.float64)
    t = tgt[corr[:, 1]].astype(np.float64)
    moved = s @ transformation[:3, :3].T + transformation[:3, 3]
    return np.linalg.norm(moved - t, axis=1)


def keypoint_fit(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray,
                 distance: float) -> tuple[StageFit, np.ndarray]:
    """The :class:`StageFit` of ``transformation`` on the correspondences at ``distance`` (m)
    and its inliers: (I,) int64 indices into ``corr`` whose residual is below ``distance``."""
    res = residuals(src, tgt, corr, transformation)
    inl = np.nonzero(res < distance)[0].astype(np.int64)
    fitness = float(len(inl) / len(corr)) if len(corr) else 0.0
    rmse = float(np.sqrt(np.mean(res[inl] ** 2))) if len(inl) else 0.0
    return StageFit(np.asarray(transformation, dtype=np.float64), int(len(inl)), fitness, rmse), inl
