"""Candidate correspondences and how a transform fits them: mutual nearest neighbours in
descriptor space, keypoint residuals, and a transform's inliers among the correspondences.

Keypoints (K, 3) metres; correspondences (C, 2) int64 rows ``(source row, target row)``;
transforms (4, 4), source -> target.
"""

from __future__ import annotations

import numpy as np

from .result import StageFit

# Squared-distance gap (per unit of the rows' squared norms) above which the Gram product's order
# is the exact order: float64 rounding there is below 1e-13.
_GRAM_GAP = 1e-9


def nearest_both_ways(desc_source: np.ndarray, desc_target: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Each source row's nearest target row (Ks,) and each target row's nearest source row (Kt,)
    in descriptor space (Euclidean), or None when either side is empty: the k-d tree's answer
    (:func:`nearest_both_ways_tree`, the reference) wherever the nearest is unique. A float64
    Gram product in row blocks decides every row whose best and second-best distances are apart
    by more than its rounding; the few near-ties are decided on exact float64 distances (summed
    dimension by dimension), the lowest row among equal ones (where the tree's pick follows its
    own traversal). Faster than the tree from a few hundred rows on (1000 x 1000: 8 against
    27 ms), and no scipy to import."""
    ds = np.asarray(desc_source, dtype=np.float32)
    dt = np.asarray(desc_target, dtype=np.float32)
    if len(ds) == 0 or len(dt) == 0:
        return None
    if len(ds) < 2 or len(dt) < 2:
        return _nearest_exact(ds, dt, np.arange(len(ds))), _nearest_exact(dt, ds, np.arange(len(dt)))
    s2t, s_tie, t2s, t_tie = _nearest_gram(ds.astype(np.float64), dt.astype(np.float64))
    if s_tie.any():
        s2t[s_tie] = _nearest_exact(ds, dt, np.flatnonzero(s_tie))
    if t_tie.any():
        t2s[t_tie] = _nearest_exact(dt, ds, np.flatnonzero(t_tie))
    return s2t, t2s


def _nearest_exact(a: np.ndarray, b: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """For rows ``rows`` of ``a`` (R,), the nearest row of ``b`` (Kb, D) on float64 squared
    distances summed one dimension after another, the lowest among equal ones: (R,) int64."""
    bb = b.astype(np.float64)
    out = np.empty(len(rows), np.int64)
    for k, i in enumerate(rows):
        diff = bb - a[i].astype(np.float64)
        d = np.zeros(len(bb))
        for col in diff.T:  # one fixed order: near-ties apart by more than the last bit are told apart alike
            d += col * col
        out[k] = int(np.argmin(d))
    return out


def nearest_both_ways_tree(ds: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference of :func:`nearest_both_ways`: two k-d tree queries, (Ks,) and (Kt,) int64."""
    from scipy.spatial import cKDTree

    return cKDTree(dt).query(ds, k=1)[1].astype(np.int64), cKDTree(ds).query(dt, k=1)[1].astype(np.int64)


def _nearest_gram(a: np.ndarray, b: np.ndarray, block: int = 1024):
    """Nearest rows both ways from squared distances ``|a|^2 + |b|^2 - 2 a b^T`` (float64 (Ks, D),
    (Kt, D)), ``block`` source rows at a time (memory: block x Kt floats): (Ks,) int64 and a
    (Ks,) mask of rows too close to call, then the same for the target rows."""
    na = np.einsum("ij,ij->i", a, a)
    nb = np.einsum("ij,ij->i", b, b)
    gap = _GRAM_GAP * max(1.0, float(na.max() + nb.max()))
    ks, kt = len(a), len(b)
    s2t = np.empty(ks, np.int64)
    s_tie = np.zeros(ks, bool)
    c_best = np.full(kt, np.inf)
    c_second = np.full(kt, np.inf)
    c_arg = np.zeros(kt, np.int64)
    cols = np.arange(kt)
    for lo in range(0, ks, block):
        d = a[lo:lo + block] @ b.T
        d *= -2.0
        d += na[lo:lo + block, None]
        d += nb[None, :]
        rows = np.arange(len(d))
        arg = d.argmin(1)
        best = d[rows, arg]
        d[rows, arg] = np.inf
        s2t[lo:lo + len(d)] = arg
        s_tie[lo:lo + len(d)] = d.min(1) - best <= gap
        d[rows, arg] = best
        carg = d.argmin(0)
        cbest = d[carg, cols]
        d[carg, cols] = np.inf
        csecond = d.min(0) if len(d) > 1 else np.full(kt, np.inf)
        better = cbest < c_best
        c_second = np.where(better, np.minimum(c_best, csecond), np.minimum(c_second, cbest))
        c_arg = np.where(better, carg + lo, c_arg)
        c_best = np.where(better, cbest, c_best)
    return s2t, s_tie, c_arg, c_second - c_best <= gap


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
    return _unique_pairs(rows, len(t2s))


def two_nearest_matches(desc_source: np.ndarray, desc_target: np.ndarray) -> np.ndarray:
    """Each keypoint's two nearest neighbours in the other cloud's descriptors, from both sides
    (k-d tree): (C, 2) int64 rows ``(s, t)``, ``2 (Ks + Kt)`` at most (each pair once), sorted by
    ``(s, t)``; one neighbour where the other cloud has a single keypoint."""
    from scipy.spatial import cKDTree

    ds = np.asarray(desc_source, dtype=np.float32)
    dt = np.asarray(desc_target, dtype=np.float32)
    if len(ds) == 0 or len(dt) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    ks, kt = min(2, len(dt)), min(2, len(ds))
    s2t = cKDTree(dt).query(ds, k=ks)[1].reshape(len(ds), ks)
    t2s = cKDTree(ds).query(dt, k=kt)[1].reshape(len(dt), kt)
    rows = np.concatenate([np.stack((np.repeat(np.arange(len(ds)), ks), s2t.ravel()), 1),
                           np.stack((t2s.ravel(), np.repeat(np.arange(len(dt)), kt)), 1)])
    return _unique_pairs(rows, len(dt))


def _unique_pairs(rows: np.ndarray, kt: int) -> np.ndarray:
    """``np.unique(rows, axis=0)`` of (C, 2) rows ``(s, t)`` with ``0 <= t < kt``, from one int64
    key per row (``np.unique`` along an axis imports numpy.ma: 15 ms a process)."""
    key = np.sort(rows[:, 0].astype(np.int64) * kt + rows[:, 1].astype(np.int64))
    key = key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key
    return np.stack((key // kt, key % kt), 1)


def candidate_matches(desc_source: np.ndarray, desc_target: np.ndarray, kind: str, limit: int | None = None) -> tuple[np.ndarray, int]:
    """The candidate correspondences of ``kind`` (``"mutual"``: :func:`mutual_matches`,
    ``"both"``: :func:`nearest_matches`, ``"top2"``: :func:`two_nearest_matches`) and how many were
    left out: beyond ``limit`` rows only the ``limit`` nearest in descriptor space are kept (ties by
    row order), still sorted by ``(s, t)``."""
    find = {"mutual": mutual_matches, "both": nearest_matches, "top2": two_nearest_matches}[kind]
    corr = find(desc_source, desc_target)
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
