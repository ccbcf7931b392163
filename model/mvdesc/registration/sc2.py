"""Second-order spatial compatibility (SC2-PCR, Chen et al., CVPR 2022), written from the paper.

A rigid motion keeps lengths, so two right correspondences ``(p_i, q_i)``, ``(p_j, q_j)`` satisfy
``| |p_i - p_j| - |q_i - q_j| | ~ 0``. First-order compatibility ``C`` is that test as a 0/1
matrix; second-order compatibility ``SC2 = C * (C @ C)`` counts the correspondences compatible
with both i and j, which separates right matches from wrong ones far better than ``C``, since
wrong matches rarely share many partners. Seeds (the spectrally strongest correspondences, one
per neighbourhood) each grow a consensus set in two stages; each set gives one weighted
least-squares pose, and the pose most correspondences agree with wins and is refitted on them.

The N x N stages (C, SC2, its leading eigenvector) and the per-seed selections run as compiled
kernels (C as bit-packed rows, SC2 by popcount where C is 1, the power iteration streaming SC2
as uint16): the ahead-of-time ones (:mod:`mvdesc._native`) where built, else numba's
(:mod:`~mvdesc.registration.sc2_kernels`); the numpy definitions here give the same bits
(``compiled=False``). Lengths are float32 as an FMA BLAS computes them,
SC2's counts exact integers, and the power iteration sums in float64 in a fixed order.
Deterministic: no random draws, ties broken by index. Points (N, 3) metres, ``src[i] <->
tgt[i]``; poses (4, 4) source -> target.
"""

from __future__ import annotations

import numpy as np

from .. import _native
from ..errors import InputError
from .options import Sc2Options
from .result import NoEstimate

SPECTRAL_ITERATIONS = 20  # power iterations for the candidates' spectral scores


def pairwise_lengths(points: np.ndarray, rows: slice = slice(None)) -> np.ndarray:
    """Rows ``rows`` of the (N, N) float32 Euclidean distances of (N, 3) points by the Gram
    expansion ``sqrt(max(|p_i|^2 + |p_j|^2 - 2 p_i.p_j, 0))`` in float32: ``|p|^2`` as
    ``(x*x + y*y) + z*z``, ``p_i.p_j`` as ``fma(z, z', fma(y, y', x*x'))`` (what an FMA BLAS
    kernel computes for ``P @ P.T``; the compiled kernel's arithmetic)."""
    p = np.asarray(points, dtype=np.float32)
    sq = (p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1]) + p[:, 2] * p[:, 2]
    a, b = p[rows, None, :], p[None, :, :]
    g = _fma32(a[..., 2], b[..., 2], _fma32(a[..., 1], b[..., 1], a[..., 0] * b[..., 0]))
    d2 = (sq[rows, None] + sq[None, :]) - (g + g)
    return np.sqrt(np.maximum(d2, np.float32(0.0)))


def _fma32(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """float32 ``a * b + c`` rounded once, as a fused multiply-add: the product is exact in
    float64, the sum's rounding error is recovered exactly (TwoSum), and where the float64 sum
    lands on a float32 rounding midpoint the error decides the side."""
    x = a.astype(np.float64) * b
    c = np.broadcast_to(c, x.shape).astype(np.float64)
    s = x + c
    v = s - x
    e = (x - (s - v)) + (c - v)  # s + e == x + c exactly
    r = s.astype(np.float32)
    r64 = r.astype(np.float64)
    other = np.nextafter(r, np.where(s > r64, np.float32(np.inf), np.float32(-np.inf))).astype(np.float64)
    tie = (s != r64) & (s + s == r64 + other) & (e != 0)
    if tie.any():
        r[tie] = np.nextafter(s[tie], np.copysign(np.inf, e[tie])).astype(np.float32)
    return r


def compatibility(src: np.ndarray, tgt: np.ndarray, compat: float) -> np.ndarray:
    """First-order 0/1 compatibility (N, N) float32: 1 where the two correspondences' lengths
    (:func:`pairwise_lengths`) differ by less than ``compat`` metres (as float32), the diagonal 0."""
    n = len(src)
    c = np.empty((n, n), dtype=np.float32)
    step = max(1, 2**20 // max(n, 1))  # rows at a time: bounded temporaries
    for lo in range(0, n, step):
        d = pairwise_lengths(src, slice(lo, lo + step))
        d -= pairwise_lengths(tgt, slice(lo, lo + step))
        c[lo:lo + step] = np.abs(d) < np.float32(compat)
    np.fill_diagonal(c, 0.0)
    return c


def compatibility_bits(src: np.ndarray, tgt: np.ndarray, compat: float, compiled: bool | None = None) -> np.ndarray:
    """:func:`compatibility` as bit-packed rows: (N, ceil(N / 64)) uint64, bit ``j % 64`` of
    word ``j // 64`` of row i set where i and j are compatible. ``compiled``: the kernel
    (None: where compiled kernels run, :func:`mvdesc._native.any_compiled`) or the numpy
    definition; the same bits."""
    s, t = (np.ascontiguousarray(a, dtype=np.float32) for a in (src, tgt))
    if _compiled(compiled):
        kernel = _kernels().compatibility_bits
        return kernel(s, t, np.float32(compat))
    n = len(s)
    packed = np.packbits(compatibility(s, t, compat) > 0, axis=1, bitorder="little")
    words = np.zeros((n, 8 * ((n + 63) // 64)), dtype=np.uint8)
    words[:, :packed.shape[1]] = packed
    return words.view("<u8").astype(np.uint64)


def unpack_bits(bits: np.ndarray, n: int) -> np.ndarray:
    """Bit-packed rows (N, W) -> the (N, N) float32 0/1 matrix."""
    as_bytes = np.ascontiguousarray(bits.astype("<u8")).view(np.uint8)
    return np.unpackbits(as_bytes, axis=1, count=n, bitorder="little").astype(np.float32)


def compatible(bits: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """C[a, b] (broadcast index arrays) as float32 0/1, read from the bit-packed rows."""
    b = np.asarray(b, dtype=np.int64)
    return ((bits[a, b >> 6] >> (b & 63).astype(np.uint64)) & np.uint64(1)).astype(np.float32)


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


def second_order_counts(bits: np.ndarray, n: int, compiled: bool | None = None) -> np.ndarray:
    """:func:`second_order` of the bit-packed C (N, W): (N, N) uint16 counts (uint32 from
    65536 rows), exact integers. ``compiled`` as :func:`compatibility_bits`."""
    dtype = np.uint16 if n < 2**16 else np.uint32
    if _compiled(compiled):
        kernel = _kernels().second_order_counts
        out = np.zeros((n, n), dtype=dtype)
        kernel(bits, n, out)
        return out
    return second_order(unpack_bits(bits, n)).astype(dtype)


def spectral_scores(counts: np.ndarray, iterations: int = SPECTRAL_ITERATIONS, compiled: bool | None = None) -> np.ndarray:
    """The leading eigenvector of symmetric non-negative (N, N) ``counts`` by power iteration
    from ones: (N,) float32, non-negative, unit length (zeros where ``counts`` is zero). Each
    step ``w_i = sum_j counts[j, i] * v_j`` summed in increasing j in float64, then normalised
    and rounded to float32. The compiled path stops where the iterates repeat (a fixed point or
    a two-cycle: the float32 rounding can flip a few entries back and forth for ever) and picks
    the iterate the remaining steps would end on: the same bits as all ``iterations`` steps."""
    n = len(counts)
    v = np.ones(n, dtype=np.float32)
    if not _compiled(compiled):
        for _ in range(iterations):
            w = np.zeros(n)
            for j in range(n):
                w += counts[j] * np.float64(v[j])
            v = _unit32(w)
        return v
    symmetric_matvec = _kernels().symmetric_matvec

    before = None
    for k in range(1, iterations + 1):
        nxt = _unit32(symmetric_matvec(counts, n, v.astype(np.float64)))
        if np.array_equal(nxt, v):
            return nxt
        if before is not None and np.array_equal(nxt, before):  # period 2 from step k - 2
            return nxt if (iterations - k) % 2 == 0 else v
        before, v = v, nxt
    return v


def _unit32(w: np.ndarray) -> np.ndarray:
    """float64 (N,) -> w / |w| as float32 (|w| by numpy's pairwise sum: no BLAS threads)."""
    return (w / max(float(np.sqrt(np.sum(w * w))), 1e-30)).astype(np.float32)


def _compiled(compiled: bool | None) -> bool:
    return _native.any_compiled() if compiled is None else bool(compiled)


def _numba_kernels():
    from . import sc2_kernels

    return sc2_kernels


def _kernels():
    """The compiled twins (:func:`mvdesc._native.twins`)."""
    return _native.twins(_numba_kernels)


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
    from ..ops.neighbours import RadiusIndex

    idx = np.arange(len(score))
    near = RadiusIndex(src).pairs(radius)
    i, j = np.concatenate([near[:, 0], near[:, 1]]), np.concatenate([near[:, 1], near[:, 0]])
    beaten = (score[j] > score[i]) | ((score[j] == score[i]) & (j < i))  # j beats its neighbour i
    local_max = np.ones(len(score), dtype=bool)
    local_max[i[beaten]] = False
    order = np.lexsort((idx, -score))  # descending score, ties by index
    return order[local_max[order]][:count].astype(np.int64)


def top_rows(rows: np.ndarray, first: np.ndarray, k: int, compiled: bool | None = None) -> np.ndarray:
    """Per row of (S, N) float32 ``rows``, the column ``first[s]`` then the k - 1 largest others,
    ties to the lower column: (S, k) int64. ``compiled`` as :func:`compatibility_bits`."""
    if _compiled(compiled):
        kernel = _kernels().top_rows
        return kernel(np.ascontiguousarray(rows, dtype=np.float32), np.asarray(first, dtype=np.int64), int(k))
    r = rows.copy()
    r[np.arange(len(r)), first] = np.inf
    return np.argsort(-r, axis=1, kind="stable")[:, :k]


def hypothesis_support(hyps: np.ndarray, src: np.ndarray, tgt: np.ndarray, distance: float,
                       compiled: bool | None = None) -> np.ndarray:
    """(H, N) bool: whether pose h (H, 4, 4) takes ``src[n]`` within ``distance`` metres of
    ``tgt[n]`` (both (N, 3) float32), in float32: ``((r0 x + r1 y) + r2 z) + t`` per coordinate,
    ``sqrt((dx*dx + dy*dy) + dz*dz)``. ``compiled`` as :func:`compatibility_bits`."""
    rot = np.ascontiguousarray(hyps[:, :3, :3], dtype=np.float32)
    trans = np.ascontiguousarray(hyps[:, :3, 3], dtype=np.float32)
    if _compiled(compiled):
        kernel = _kernels().hypothesis_support
        return kernel(rot, trans, src, tgt, np.float32(distance))
    d = [((rot[:, i, 0, None] * src[:, 0] + rot[:, i, 1, None] * src[:, 1]) + rot[:, i, 2, None] * src[:, 2]) + trans[:, i, None]
         - tgt[:, i] for i in range(3)]
    return np.sqrt((d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]) < np.float32(distance)


def sc2_estimate(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: Sc2Options,
                 compiled: bool | None = None, alternatives: int = 1) -> tuple[np.ndarray, dict]:
    """The pose of the correspondence rows ``corr`` (C, 2) (source row, target row) between
    keypoints (Ks, 3) and (Kt, 3): (4, 4) float64 and ``{"hypotheses", "seeds", "support"}``
    (``support``: rows within ``opts.distance`` of the pose). ``compiled``: the N x N stages as
    compiled kernels (None: where they run here) or in numpy; the same bits.

    :class:`~mvdesc.registration.result.NoEstimate` ``too_few_correspondences`` for fewer than 3
    rows and ``degenerate_correspondences`` when the best pose's supporters lie on one line (a
    pose with fewer than 3 supporters is returned: the caller's consensus test refuses it);
    ``InputError`` for more than ``opts.max_candidates`` rows (the caller keeps the best).
    ``alternatives`` > 1: ``info["alternatives"]`` also holds up to that many distinct poses, the
    returned one first (:func:`distinct_alternatives`), for scoring on the clouds."""
    n = len(corr)
    if n < 3:
        raise NoEstimate("too_few_correspondences", f"{n} candidate correspondences; SC2 needs at least 3")
    if n > opts.max_candidates:
        raise InputError("bad_parameter", f"SC2 takes at most max_candidates={opts.max_candidates} correspondences, got {n}")
    src = np.ascontiguousarray(np.asarray(src_kp)[corr[:, 0]], dtype=np.float32)
    tgt = np.ascontiguousarray(np.asarray(tgt_kp)[corr[:, 1]], dtype=np.float32)
    bits = compatibility_bits(src, tgt, opts.compat, compiled)
    counts = second_order_counts(bits, n, compiled)
    seeds = select_seeds(spectral_scores(counts, compiled=compiled), src, max(1, int(round(opts.seed_ratio * n))), opts.nms_radius)
    k1 = min(opts.k1, n)
    k2 = min(opts.k2, k1)
    # stage 1: each seed with its k1 - 1 most SC2-compatible partners; stage 2: within that set,
    # the k2 most compatible with the seed by the set's own second-order counts
    first = top_rows(counts[seeds].astype(np.float32), seeds, k1, compiled)
    local = second_order(compatible(bits, first[:, :, None], first[:, None, :]))
    second = np.take_along_axis(first, top_rows(local[:, 0, :], np.zeros(len(seeds), dtype=np.int64), k2, compiled), axis=1)
    # local spectral matching weighs each set's members; the identity keeps an isolated member's weight finite
    weights = leading_vector(second_order(compatible(bits, second[:, :, None], second[:, None, :])) + np.eye(k2, dtype=np.float32))
    hyps = weighted_kabsch(src[second].astype(np.float64), tgt[second].astype(np.float64), weights)
    within = hypothesis_support(hyps, src, tgt, opts.distance, compiled)
    support = within.sum(1)
    best = int(np.lexsort((np.arange(len(support)), -support))[0])
    src64, tgt64 = src.astype(np.float64), tgt.astype(np.float64)
    pose, inliers = _refit(hyps[best], within[best], src64, tgt64, opts)
    if inliers.sum() >= 3 and collinear(src64[inliers]):  # a pose about their line is not determined
        raise NoEstimate("degenerate_correspondences",
                         f"the {int(inliers.sum())} correspondences that support the best pose lie on one line")
    info = {"hypotheses": int(len(hyps)), "seeds": int(len(seeds)), "support": int(inliers.sum())}
    if alternatives > 1:
        info["alternatives"] = distinct_alternatives(hyps, within, support, pose, inliers, src64, tgt64, opts, alternatives)
    return pose, info


def _refit(pose: np.ndarray, inliers: np.ndarray, src64: np.ndarray, tgt64: np.ndarray,
           opts: Sc2Options) -> tuple[np.ndarray, np.ndarray]:
    """Least squares on the supporters (``opts.refits`` times), while that keeps at least as many."""
    for _ in range(opts.refits):
        if inliers.sum() < 3:
            break
        refit = weighted_kabsch(src64[inliers], tgt64[inliers], np.ones(int(inliers.sum())))
        now = np.linalg.norm(src64 @ refit[:3, :3].T + refit[:3, 3] - tgt64, axis=1) < opts.distance
        if now.sum() < inliers.sum():
            break
        pose, inliers = refit, now
    return pose, inliers


def distinct_alternatives(hyps: np.ndarray, within: np.ndarray, support: np.ndarray, pose: np.ndarray,
                          inliers: np.ndarray, src64: np.ndarray, tgt64: np.ndarray, opts: Sc2Options,
                          count: int) -> list[dict]:
    """Up to ``count`` distinct poses, the chosen ``pose`` first: the hypotheses (H, 4, 4) in
    decreasing ``support`` (ties by index), each refitted as the best one is, kept when it is more
    than ``DISTINCT_DEG`` degrees or ``DISTINCT_M`` metres from every pose kept before and has 3
    non-collinear supporters. -> ``[{"transformation": (4, 4), "support": int}, ...]``."""
    from .options import DISTINCT_DEG, DISTINCT_M

    kept = [{"transformation": pose, "support": int(inliers.sum())}]
    cos_far = np.cos(np.radians(DISTINCT_DEG))

    def near(t: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(P,) whether each of ``poses`` (P, 4, 4) is within both bounds of ``t``."""
        cos = (np.einsum("ij,pij->p", t[:3, :3], poses[:, :3, :3]) - 1.0) / 2.0  # trace(R_t^T R_p)
        return (cos >= cos_far) & (np.linalg.norm(poses[:, :3, 3] - t[:3, 3], axis=1) <= DISTINCT_M)

    covered = near(pose, hyps)
    for h in np.lexsort((np.arange(len(support)), -support)):
        if len(kept) >= count or support[h] < 3:
            break
        if covered[h]:
            continue
        t, inl = _refit(hyps[h], within[h], src64, tgt64, opts)
        covered |= near(hyps[h], hyps)
        if inl.sum() < 3 or collinear(src64[inl]) or near(t, np.stack([k["transformation"] for k in kept])).any():
            continue
        kept.append({"transformation": t, "support": int(inl.sum())})
        covered |= near(t, hyps)
    return kept


def collinear(points: np.ndarray, tol: float = 1e-3) -> bool:
    """Whether (K, 3) points lie within about ``tol`` metres (RMS) of one line."""
    if len(points) < 3:
        return True
    s = np.linalg.svd(points - points.mean(0), compute_uv=False)
    return bool(s[1] / np.sqrt(len(points)) < tol)
