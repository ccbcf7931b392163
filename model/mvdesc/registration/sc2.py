"""Second-order spatial compatibility (SC2-PCR, Chen et al., CVPR 2022), written from the paper.

A rigid motion keeps lengths, so two right correspondences ``(p_i, q_i)``, ``(p_j, q_j)`` satisfy
``| |p_i - p_j| - |q_i - q_j| | ~ 0``. First-order compatibility ``C`` is that test as a 0/1
matrix; second-order compatibility ``SC2 = C * (C @ C)`` counts the correspondences compatible
with both i and j, which separates right matches from wrong ones far better than ``C``, since
wrong matches rarely share many partners. Seeds (the spectrally strongest correspondences, one
per neighbourhood) each grow a consensus set in two stages; each set gives one weighted
least-squares pose, and the pose most correspondences agree with wins and is refitted on them.

Float32 numpy throughout (BLAS for the N x N products) and deterministic: no random draws, ties
broken by index. Points (N, 3) metres, ``src[i] <-> tgt[i]``; poses (4, 4) source -> target.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .options import Sc2Options
from .result import NoEstimate


def pairwise_lengths(points: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, N) float32 Euclidean distances (two N x N buffers at the peak)."""
    p = np.ascontiguousarray(points, dtype=np.float32)
    sq = np.einsum("ij,ij->i", p, p)
    d2 = np.add(sq[:, None], sq[None, :])
    g = p @ p.T
    g *= 2.0  # exact: a power of two
    d2 -= g
    del g
    np.maximum(d2, 0.0, out=d2)
    return np.sqrt(d2, out=d2)


def compatibility(src: np.ndarray, tgt: np.ndarray, compat: float) -> np.ndarray:
    """First-order 0/1 compatibility (N, N) float32: 1 where the two correspondences' lengths
    differ by less than ``compat`` metres; the diagonal 0."""
    d = pairwise_lengths(src)
    d -= pairwise_lengths(tgt)
    np.abs(d, out=d)
    c = (d < compat).astype(np.float32)
    np.fill_diagonal(c, 0.0)
    return c


def second_order(c: np.ndarray) -> np.ndarray:
    """``C * (C @ C)`` of a (..., N, N) symmetric 0/1 matrix: float32 counts of shared compatible
    partners (exact: counts stay far below float32's 2^24)."""
    if c.ndim == 2 and len(c) > 256:
        from scipy.linalg.blas import ssyrk

        upper = ssyrk(1.0, c)  # C C^T = C C for symmetric C, the upper triangle: half the products
        cc = np.triu(upper)
        cc += np.triu(upper, 1).T
        cc *= c
        return cc
    return c * (c @ c)


def leading_vector(m: np.ndarray, iterations: int = 20) -> np.ndarray:
    """The leading eigenvector of symmetric non-negative (..., N, N) ``m`` by power iteration
    from ones: (..., N) float32, non-negative, unit length (zeros where ``m`` is zero)."""
    v = np.ones(m.shape[:-1], dtype=np.float32)
    for _ in range(iterations):
        w = np.einsum("...ij,...j->...i", m, v)
        n = np.linalg.norm(w, axis=-1, keepdims=True)
        v = (w / np.maximum(n, 1e-30)).astype(np.float32)
    return v


def weighted_kabsch(src: np.ndarray, tgt: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Least-squares rigid poses mapping ``src`` onto ``tgt``: (..., K, 3) twice with weights
    (..., K) -> (..., 4, 4) float64, proper rotations (no reflection)."""
    w = np.asarray(w, dtype=np.float64)
    wn = w / np.maximum(w.sum(-1, keepdims=True), 1e-12)
    cs = np.einsum("...k,...kd->...d", wn, src)
    ct = np.einsum("...k,...kd->...d", wn, tgt)
    h = np.einsum("...k,...ki,...kj->...ij", wn, src - cs[..., None, :], tgt - ct[..., None, :])
    u, _, vt = np.linalg.svd(h)
    v, ut = np.swapaxes(vt, -1, -2), np.swapaxes(u, -1, -2)
    fix = np.ones(h.shape[:-1])
    fix[..., 2] = np.sign(np.linalg.det(v @ ut))
    r = v @ (fix[..., :, None] * ut)
    out = np.zeros(h.shape[:-2] + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = ct - np.einsum("...ij,...j->...i", r, cs)
    out[..., 3, 3] = 1.0
    return out


def select_seeds(score: np.ndarray, src: np.ndarray, count: int, radius: float) -> np.ndarray:
    """Up to ``count`` indices of correspondences whose ``score`` (N,) is the highest within
    ``radius`` metres of their source point (non-maximum suppression; ties go to the lower
    index), best first."""
    from scipy.spatial import cKDTree

    idx = np.arange(len(score))
    near = cKDTree(np.asarray(src, dtype=np.float64)).query_pairs(radius, output_type="ndarray")
    i, j = np.concatenate([near[:, 0], near[:, 1]]), np.concatenate([near[:, 1], near[:, 0]])
    beaten = (score[j] > score[i]) | ((score[j] == score[i]) & (j < i))  # j beats its neighbour i
    local_max = np.ones(len(score), dtype=bool)
    local_max[i[beaten]] = False
    order = np.lexsort((idx, -score))  # descending score, ties by index
    return order[local_max[order]][:count].astype(np.int64)


def _top(rows: np.ndarray, first: np.ndarray, k: int) -> np.ndarray:
    """Per row of (S, N) ``rows``, the column ``first[s]`` then the k - 1 largest others (stable)."""
    r = rows.copy()
    r[np.arange(len(r)), first] = np.inf
    return np.argsort(-r, axis=1, kind="stable")[:, :k]


def sc2_estimate(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: Sc2Options) -> tuple[np.ndarray, dict]:
    """The pose of the correspondence rows ``corr`` (C, 2) (source row, target row) between
    keypoints (Ks, 3) and (Kt, 3): (4, 4) float64 and ``{"hypotheses", "seeds", "support"}``
    (``support``: rows within ``opts.distance`` of the pose).

    :class:`~mvdesc.registration.result.NoEstimate` ``too_few_correspondences`` for fewer than 3
    rows and ``degenerate_correspondences`` when the best pose's supporters lie on one line (a
    pose with fewer than 3 supporters is returned: the caller's consensus test refuses it);
    ``InputError`` for more than ``opts.max_candidates`` rows (the caller keeps the best)."""
    n = len(corr)
    if n < 3:
        raise NoEstimate("too_few_correspondences", f"{n} candidate correspondences; SC2 needs at least 3")
    if n > opts.max_candidates:
        raise InputError("bad_parameter", f"SC2 takes at most max_candidates={opts.max_candidates} correspondences, got {n}")
    src = np.ascontiguousarray(np.asarray(src_kp)[corr[:, 0]], dtype=np.float32)
    tgt = np.ascontiguousarray(np.asarray(tgt_kp)[corr[:, 1]], dtype=np.float32)
    c = compatibility(src, tgt, opts.compat)
    sc2 = second_order(c)
    seeds = select_seeds(leading_vector(sc2), src, max(1, int(round(opts.seed_ratio * n))), opts.nms_radius)
    k1 = min(opts.k1, n)
    k2 = min(opts.k2, k1)
    # stage 1: each seed with its k1 - 1 most SC2-compatible partners; stage 2: within that set,
    # the k2 most compatible with the seed by the set's own second-order counts
    first = _top(sc2[seeds], seeds, k1)
    local = second_order(c[first[:, :, None], first[:, None, :]])
    second = np.take_along_axis(first, _top(local[:, 0, :], np.zeros(len(seeds), dtype=np.int64), k2), axis=1)
    # local spectral matching weighs each set's members; the identity keeps an isolated member's weight finite
    weights = leading_vector(second_order(c[second[:, :, None], second[:, None, :]]) + np.eye(k2, dtype=np.float32))
    hyps = weighted_kabsch(src[second].astype(np.float64), tgt[second].astype(np.float64), weights)
    moved = np.einsum("hij,nj->hni", hyps[:, :3, :3].astype(np.float32), src) + hyps[:, None, :3, 3].astype(np.float32)
    within = np.linalg.norm(moved - tgt[None], axis=-1) < opts.distance
    support = within.sum(1)
    best = int(np.lexsort((np.arange(len(support)), -support))[0])
    pose, inliers = hyps[best], within[best]
    src64, tgt64 = src.astype(np.float64), tgt.astype(np.float64)
    for _ in range(opts.refits):  # least squares on the supporters, while that keeps at least as many
        if inliers.sum() < 3:
            break
        refit = weighted_kabsch(src64[inliers], tgt64[inliers], np.ones(int(inliers.sum())))
        now = np.linalg.norm(src64 @ refit[:3, :3].T + refit[:3, 3] - tgt64, axis=1) < opts.distance
        if now.sum() < inliers.sum():
            break
        pose, inliers = refit, now
    if inliers.sum() >= 3 and collinear(src64[inliers]):  # a pose about their line is not determined
        raise NoEstimate("degenerate_correspondences",
                         f"the {int(inliers.sum())} correspondences that support the best pose lie on one line")
    return pose, {"hypotheses": int(len(hyps)), "seeds": int(len(seeds)), "support": int(inliers.sum())}


def collinear(points: np.ndarray, tol: float = 1e-3) -> bool:
    """Whether (K, 3) points lie within about ``tol`` metres (RMS) of one line."""
    if len(points) < 3:
        return True
    s = np.linalg.svd(points - points.mean(0), compute_uv=False)
    return bool(s[1] / np.sqrt(len(points)) < tol)
