"""The compiled kernels of :mod:`mvdesc.registration.sc2` (numba, imported on first need: see
:mod:`mvdesc._numba`). Each reproduces a numpy definition there bit for bit
(``tests/registration/test_sc2.py`` holds them to it).

The compatibility matrix C is kept as bit-packed rows, (N, W) uint64 with W = ceil(N / 64)
(bit ``j % 64`` of word ``j // 64`` of row ``i``: correspondences i and j are compatible), so a
second-order count is the popcount of two rows ANDed: integer arithmetic, computed only where C
is 1. The kernels run on the calling thread: a thread pool would fight a server's workers (or
a busy machine's other processes) at each of the estimate's short stages. Each value is summed in one fixed
order; no fused multiply-add but where a definition names one (numba does not contract), so
float values are the numpy definitions'.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir

from .. import _numba

numba = _numba.get()
from numba import types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402


@intrinsic
def _popcount(typingctx, x):  # pragma: no cover - compiled
    """LLVM's ctpop on a uint64: one instruction (vectorised) where the CPU has it, a
    bit-twiddling sequence where it does not; the same count either way."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return types.uint64(types.uint64), codegen


@intrinsic
def _trailing_zeros(typingctx, x):  # pragma: no cover - compiled
    """LLVM's cttz on a non-zero uint64: the index of its lowest set bit."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return types.uint64(types.uint64), codegen


@intrinsic
def _fma32(typingctx, a, b, c):  # pragma: no cover - compiled
    """LLVM's fma on float32: ``a * b + c`` rounded once."""
    def codegen(context, builder, signature, args):
        f = ir.FloatType()
        return builder.call(builder.module.declare_intrinsic("llvm.fma", [f], ir.FunctionType(f, [f, f, f])), args)

    return types.float32(types.float32, types.float32, types.float32), codegen


@numba.njit(cache=True, nogil=True)
def compatibility_bits(src, tgt, compat):  # pragma: no cover - compiled
    """Bit-packed C of (N, 3) float32 ``src`` / ``tgt``: (N, W) uint64, ``compat`` float32.
    :func:`~mvdesc.registration.sc2.pairwise_lengths`' float32 arithmetic, the diagonal 0."""
    n = src.shape[0]
    w = (n + 63) // 64
    out = np.zeros((n, w), np.uint64)
    sx, sy, sz = src[:, 0].copy(), src[:, 1].copy(), src[:, 2].copy()
    tx, ty, tz = tgt[:, 0].copy(), tgt[:, 1].copy(), tgt[:, 2].copy()
    ss = (sx * sx + sy * sy) + sz * sz
    ts = (tx * tx + ty * ty) + tz * tz
    zero = np.float32(0.0)
    for i in range(n):
        flag = np.zeros(64 * w, np.uint64)
        for j in range(n):  # vectorised: no bit work in this loop
            g = _fma32(sz[i], sz[j], _fma32(sy[i], sy[j], sx[i] * sx[j]))
            h = _fma32(tz[i], tz[j], _fma32(ty[i], ty[j], tx[i] * tx[j]))
            ds = (ss[i] + ss[j]) - (g + g)
            dt = (ts[i] + ts[j]) - (h + h)
            ds = np.sqrt(ds if ds > zero else zero)
            dt = np.sqrt(dt if dt > zero else zero)
            flag[j] = np.uint64(abs(ds - dt) < compat)
        flag[i] = 0
        for k in range(w):
            word = np.uint64(0)
            for b in range(64):
                word |= flag[64 * k + b] << np.uint64(b)
            out[i, k] = word
    return out


@numba.njit(cache=True, nogil=True)
def second_order_counts(bits, n, out):  # pragma: no cover - compiled
    """Fill ``out`` (N, >= N) unsigned, zeros on entry, with ``C * (C @ C)``: where C is 1,
    ``popcount(C_i & C_j)``, else 0. The upper triangle is counted, then mirrored: C is symmetric."""
    w = bits.shape[1]
    for i in range(n):
        k0 = (i + 1) >> 6
        for k in range(k0, w):
            word = bits[i, k]
            if k == k0:  # only the columns j > i
                word &= ~((np.uint64(1) << np.uint64((i + 1) & 63)) - np.uint64(1))
            while word != 0:
                j = 64 * k + np.int64(_trailing_zeros(word))
                c = np.uint64(0)
                for q in range(w):
                    c += _popcount(bits[i, q] & bits[j, q])
                out[i, j] = c
                word &= word - np.uint64(1)  # clear the lowest set bit
    for i in range(n):
        for j in range(i):
            out[i, j] = out[j, i]


@numba.njit(cache=True, nogil=True)
def symmetric_matvec(m, n, v):  # pragma: no cover - compiled
    """``w_i = sum_j m[j, i] * v[j]`` for symmetric (N, >= N) ``m`` and (N,) float64 ``v``:
    (N,) float64, each sum taken in increasing j, in float64 (the products are exact). The
    inner loop runs along a row of ``m``: vectorised, streaming the matrix once."""
    out = np.zeros(n, np.float64)
    for j in range(n):
        vj = v[j]
        row = m[j, :n]
        for i in range(n):  # a view from 0: no negative-index checks, so it vectorises
            out[i] += np.float64(row[i]) * vj
    return out


@numba.njit(cache=True, nogil=True)
def top_rows(rows, first, k):  # pragma: no cover - compiled
    """Per row of (S, N) float32 ``rows``: column ``first[s]``, then the k - 1 other columns of
    the largest values, ties to the lower column: (S, k) int64 (a stable descending argsort's
    first k, with ``first[s]`` put in front)."""
    s_count, n = rows.shape
    out = np.empty((s_count, k), np.int64)
    for s in range(s_count):
        idx = np.empty(k, np.int64)
        val = np.empty(k, np.float32)
        idx[0] = first[s]
        val[0] = np.inf
        size = 1
        for j in range(n):
            if j == first[s]:
                continue
            x = rows[s, j]
            if size == k and not x > val[k - 1]:  # not above the last kept: a later column loses ties
                continue
            pos = size if size < k else k - 1
            while pos > 1 and x > val[pos - 1]:
                idx[pos] = idx[pos - 1]
                val[pos] = val[pos - 1]
                pos -= 1
            idx[pos] = j
            val[pos] = x
            if size < k:
                size += 1
        out[s, :] = idx
    return out


@numba.njit(cache=True, nogil=True)
def hypothesis_support(rot, trans, src, tgt, distance):  # pragma: no cover - compiled
    """(H, N) bool: correspondence n within ``distance`` of hypothesis h, float32 as
    :func:`~mvdesc.registration.sc2.hypothesis_support` defines it."""
    h_count = rot.shape[0]
    n = src.shape[0]
    out = np.empty((h_count, n), np.bool_)
    x, y, z = src[:, 0].copy(), src[:, 1].copy(), src[:, 2].copy()
    u, v, w = tgt[:, 0].copy(), tgt[:, 1].copy(), tgt[:, 2].copy()
    for h in range(h_count):
        r = rot[h]
        t = trans[h]
        for i in range(n):
            dx = ((r[0, 0] * x[i] + r[0, 1] * y[i]) + r[0, 2] * z[i]) + t[0] - u[i]
            dy = ((r[1, 0] * x[i] + r[1, 1] * y[i]) + r[1, 2] * z[i]) + t[1] - v[i]
            dz = ((r[2, 0] * x[i] + r[2, 1] * y[i]) + r[2, 2] * z[i]) + t[2] - w[i]
            out[h, i] = np.sqrt((dx * dx + dy * dy) + dz * dz) < distance
    return out
