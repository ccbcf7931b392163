"""Fused compiled soft backward: the vector-Jacobian product of the soft images w.r.t. ``mvp``.

Same function as :func:`mvdesc.render.soft.soft_vjp` (the torch reference; see
:mod:`mvdesc.render.soft` for the soft image ``I = num / wsum``), computed analytically in one
numba kernel, parallel over images, without building any (image, point) or (point, pixel)
array and without autograd:

1. *Projection*, per image and point, with the same operations, order and dtype as
   :func:`~mvdesc.render.cameras.project_points` (and the forward kernel), so the set of
   valid points, their NDC ``x, y, z``, depth ``d`` and screen radius ``r`` are the reference's
   bits. Culling is exact: a point contributes to an image iff it is valid there (inside the
   frustum, usable disc), and then exactly to the pixels with ``dist^2 <= (dist_ratio r)^2``,
   the reference's own window test, evaluated in the input dtype. Nothing else is truncated
   unless ``SoftSettings.truncate`` asks for it (both backwards then drop the pairs with
   ``(r^2 - dist^2) / sigma^2 < -truncate``; T = 35 moved the redkitchen viewpoint gradient by
   2e-7 relative). Weights are not truncated by default because a pixel's weight sum can sit at
   its 1e-8 floor, where ``g / wsum`` amplifies even tiny tails.
2. *Pass 1*, per image: ``wsum`` and ``num`` over every (point, pixel) pair of the window.
3. *Pass 2*, per image: with ``A = g / wsum`` and ``B = A I`` per pixel (``g`` the incoming
   gradient), ``dL/dwtop_ij = A_i d_j - B_i`` and ``dL/dd_j = sum_i A_i wtop_ij``; the sums
   over a point's pixels give ``dL/dx, dL/dy, dL/dr, dL/dz, dL/dd`` of that point, chained
   (in closed form) through ``r(d)``, ``d(z)``, the perspective divide and ``clip = mvp [q, 1]``
   into the image's (4, 4) gradient.

The soft arithmetic is float64 whatever the input dtype (so a float32 renderer gets a
gradient at least as accurate as the float32 reference's). The sigmoid's
``exp((dist^2 - r^2) / sigma^2)`` factors as ``exp(dx^2 / sigma^2) exp((dy^2 - r^2) / sigma^2)``;
per point each factor is built along its axis by the Gaussian recurrence (two exps, then two
products per entry; relative drift below 1e-13 over a window), so a pair costs one product and
one division. Discs so large that a factor could overflow (``dist_ratio^2 r^2 / sigma^2 > 600``)
evaluate ``exp`` per pixel instead. Radii and points get no gradient (data, not parameters).

Cost: the per-point work (projection, window set-up) plus the (point, pixel) pairs in the soft
windows; ``benchmarks/soft_backward.py`` times it against the torch reference.
Memory: per image two (S, S) float64 buffers and an index list of its valid points.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .rasterize import _NUMBA_ERROR, numba, pixel_centres
from .soft import WEIGHT_EPS, crop_lists
from .zbuffer import render_consts

_EXP_LIMIT = 600.0  # largest exponent the column recurrence may reach (float64 exp overflows at ~709)
_FASTMATH = {"reassoc", "nsz"}  # reorder float64 sums (vectorise); no contraction, no inf/NaN assumptions
_EXP_CAP = 690.0  # per-pixel exponents are capped here: sigmoid < 1e-299, a weight of zero in effect

if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _project(a, px_, py_, pz_, rw, consts):  # pragma: no cover - compiled
        """Return ``(ok, x, y, z, d, r, reach^2, cx, cy, cz, cw)`` in the input dtype (project_points'
        ops; ``reach = dist_ratio r`` as the reference computes it). Never inlined into the fastmath
        passes, so its arithmetic keeps the reference's rounding."""
        zero, one, half, two, eps_w, eps_r, c1, c2, c3, tanh = (
            consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7], consts[8], consts[9])
        cw = ((a[3, 0] * px_ + a[3, 1] * py_) + a[3, 2] * pz_) + a[3, 3]
        cx = ((a[0, 0] * px_ + a[0, 1] * py_) + a[0, 2] * pz_) + a[0, 3]
        cy = ((a[1, 0] * px_ + a[1, 1] * py_) + a[1, 2] * pz_) + a[1, 3]
        cz = ((a[2, 0] * px_ + a[2, 1] * py_) + a[2, 2] * pz_) + a[2, 3]
        ok = rw >= eps_r and abs(cw) >= eps_w
        xn = zero
        yn = zero
        zn = zero
        depth = one
        if ok:
            xn = (cx / cw + one) * half
            yn = (cy / cw + one) * half
            zn = (cz / cw + one) * half
            ok = xn >= zero and xn <= one and yn >= zero and yn <= one and zn >= zero and zn <= one
            if ok:
                depth = c1 / (c2 - (two * zn - one) * c3)
        rs = rw / (tanh * depth)
        reach = consts[10] * rs
        return ok, xn, yn, zn, depth, rs, reach * reach, cx, cy, cz, cw

    @numba.njit(cache=True, nogil=True, inline="always")
    def _point_setup(xn, yn, zn, rs, reach2, consts, soft, centres, centres64, ex, dxv, dxf2, ey, dyv, dyf2):  # pragma: no cover
        """Per valid point: its window box and the per-axis factors over it.

        ``dxf2[px] = (x - c_px)^2`` and ``dyf2[py]`` in the input dtype (single roundings, as
        the reference's window test ``dxf2 + dyf2 <= reach2`` computes them); ``dxv, dyv`` the
        float64 offsets; unless ``direct``, ``ex[px] = exp(dx^2 / sigma^2)`` and
        ``ey[py] = exp((dy^2 - r^2) / sigma^2)`` (so ``exp((dist^2 - r^2) / sigma^2) = ex ey``),
        by the Gaussian recurrence.
        """
        s = centres.shape[0]
        sf = consts[11]
        reach = consts[10] * rs
        px0 = max(int(math.floor((xn - reach) * sf)), 0)
        px1 = min(int(math.ceil((xn + reach) * sf)), s - 1)
        py0 = max(int(math.floor((yn - reach) * sf)), 0)
        py1 = min(int(math.ceil((yn + reach) * sf)), s - 1)
        inv_s2 = soft[0]
        r2 = np.float64(rs) * np.float64(rs)
        direct = soft[2] * soft[2] * r2 * inv_s2 > _EXP_LIMIT
        ez = math.exp(-soft[1] * np.float64(zn))
        _axis(xn, centres, centres64, px0, px1, 0.0, soft, direct, ex, dxv, dxf2)
        _axis(yn, centres, centres64, py0, py1, r2, soft, direct, ey, dyv, dyf2)
        return px0, px1, py0, py1, r2, direct, ez

    @numba.njit(cache=True, nogil=True, inline="always")
    def _axis(v, centres, centres64, i0, i1, shift, soft, direct, e_out, d_out, d2f_out):  # pragma: no cover
        v64 = np.float64(v)
        inv_s2 = soft[0]
        h = soft[8]
        d0 = v64 - centres64[i0]
        e = 0.0
        q = 0.0
        if not direct:
            e = math.exp((d0 * d0 - shift) * inv_s2)
            q = math.exp((h * h - 2.0 * h * d0) * inv_s2)
        step_r = soft[9]
        for i in range(i0, i1 + 1):
            df = v - centres[i]
            d2f_out[i] = df * df
            d_out[i] = v64 - centres64[i]
            e_out[i] = e
            e *= q
            q *= step_r

    @numba.njit(inline="always", cache=True, nogil=True)
    def _rows(dxf2, reach2, y64, sm1, py0, py1):  # pragma: no cover - compiled
        """A superset ``[lo, hi]`` of the column's rows inside the window (one pixel of margin
        around the float64 circle; empty, ``lo > hi``, when the column misses it); the exact
        test is applied per pixel as a mask."""
        if dxf2 > reach2:
            return 1, 0
        half = math.sqrt(max(np.float64(reach2) - np.float64(dxf2), 0.0))
        lo = max(int(math.floor((y64 - half) * sm1)) - 1, py0)
        hi = min(int(math.ceil((y64 + half) * sm1)) + 1, py1)
        return lo, hi

    @numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
    def _soft_pass1(a, pts, radii, sel, consts, centres, centres64, soft, wsum, num, valid, work, dxf2, dyf2):  # pragma: no cover
        """Accumulate ``wsum``, ``num`` ([px, py]) of one image over the points ``sel``; list the
        valid ones in ``valid``, return their count."""
        inv_s2 = soft[0]
        e_cut = soft[10]
        sm1 = centres.shape[0] - 1
        ex, dxv, ey, dyv = work[0], work[1], work[2], work[3]
        n_valid = 0
        for k in range(sel.shape[0]):
            n = sel[k]
            ok, xn, yn, zn, depth, rs, reach2, cx, cy, cz, cw = _project(a, pts[n, 0], pts[n, 1], pts[n, 2], radii[n], consts)
            if not ok:
                continue
            valid[n_valid] = n
            n_valid += 1
            px0, px1, py0, py1, r2, direct, ez = _point_setup(
                xn, yn, zn, rs, reach2, consts, soft, centres, centres64, ex, dxv, dxf2, ey, dyv, dyf2)
            d64 = np.float64(depth)
            y64 = np.float64(yn)
            for px in range(px0, px1 + 1):
                cxf2 = dxf2[px]
                lo, hi = _rows(cxf2, reach2, y64, sm1, py0, py1)
                if lo > hi:
                    continue
                # slices indexed from 0: no negative-index wraparound, so LLVM vectorises
                wc = wsum[px, lo:hi + 1]
                nc = num[px, lo:hi + 1]
                fc = dyf2[lo:hi + 1]
                if direct:
                    base = dxv[px] * dxv[px] - r2
                    dc = dyv[lo:hi + 1]
                    for i in range(wc.shape[0]):
                        e = math.exp(min((base + dc[i] * dc[i]) * inv_s2, _EXP_CAP))
                        if cxf2 + fc[i] <= reach2 and e < e_cut:
                            wt = ez / (1.0 + e)
                            wc[i] += wt
                            nc[i] += wt * d64
                else:
                    exc = ex[px]
                    ec = ey[lo:hi + 1]
                    for i in range(wc.shape[0]):
                        e = exc * ec[i]
                        wt = ez / (1.0 + e)
                        wt = wt if cxf2 + fc[i] <= reach2 and e < e_cut else 0.0
                        wc[i] += wt
                        nc[i] += wt * d64
        return n_valid

    @numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
    def _soft_pass2(a, pts, radii, consts, centres, centres64, soft, coef_a, coef_b, valid, n_valid, out, work, dxf2, dyf2):  # pragma: no cover
        """With ``coef_a = g / wsum`` and ``coef_b = coef_a * I`` ([px, py]), write the image's
        (4, 4) gradient into ``out``."""
        inv_s2, gamma, c1_64, c3_64, e_cut = soft[0], soft[1], soft[3], soft[5], soft[10]
        sm1 = centres.shape[0] - 1
        ex, dxv, ey, dyv = work[0], work[1], work[2], work[3]
        gm = np.zeros((4, 4))
        for k in range(n_valid):
            n = valid[k]
            ok, xn, yn, zn, depth, rs, reach2, cx, cy, cz, cw = _project(a, pts[n, 0], pts[n, 1], pts[n, 2], radii[n], consts)
            px0, px1, py0, py1, r2, direct, ez = _point_setup(
                xn, yn, zn, rs, reach2, consts, soft, centres, centres64, ex, dxv, dxf2, ey, dyv, dyf2)
            d64 = np.float64(depth)
            y64 = np.float64(yn)
            r64 = np.float64(rs)
            gx = gy = gr = gz = gd = 0.0
            for px in range(px0, px1 + 1):
                cxf2 = dxf2[px]
                lo, hi = _rows(cxf2, reach2, y64, sm1, py0, py1)
                if lo > hi:
                    continue
                ac = coef_a[px, lo:hi + 1]
                bc = coef_b[px, lo:hi + 1]
                fc = dyf2[lo:hi + 1]
                dc = dyv[lo:hi + 1]
                su = sud = sz = sd = 0.0
                if direct:
                    base = dxv[px] * dxv[px] - r2
                    for i in range(ac.shape[0]):
                        e = math.exp(min((base + dc[i] * dc[i]) * inv_s2, _EXP_CAP))
                        if cxf2 + fc[i] <= reach2 and e < e_cut:
                            prob = 1.0 / (1.0 + e)
                            wt = prob * ez
                            aa = ac[i]
                            t = (aa * d64 - bc[i]) * wt
                            sz += t
                            sd += aa * wt
                            u = t * (e * prob)  # t (1 - prob) without cancellation
                            su += u
                            sud += u * dc[i]
                else:
                    exc = ex[px]
                    ec = ey[lo:hi + 1]
                    for i in range(ac.shape[0]):
                        e = exc * ec[i]
                        inside = cxf2 + fc[i] <= reach2 and e < e_cut
                        prob = 1.0 / (1.0 + e)
                        wt = prob * ez if inside else 0.0
                        aa = ac[i]
                        t = (aa * d64 - bc[i]) * wt
                        sz += t
                        sd += aa * wt
                        u = t * (e * prob) if inside else 0.0  # e may be inf outside the window
                        su += u
                        sud += u * dc[i]
                gx += su * dxv[px]
                gy += sud
                gr += su
                gz += sz
                gd += sd
            # chain: (x, y, r, z, d) -> clip -> mvp
            gx_t = -2.0 * inv_s2 * gx
            gy_t = -2.0 * inv_s2 * gy
            gr_t = 2.0 * r64 * inv_s2 * gr
            gd_t = gd - gr_t * r64 / d64
            gz_t = -gamma * gz + gd_t * 2.0 * c3_64 * d64 * d64 / c1_64
            w64 = np.float64(cw)
            inv2w = 0.5 / w64
            g0 = gx_t * inv2w
            g1 = gy_t * inv2w
            g2 = gz_t * inv2w
            g3 = -(gx_t * np.float64(cx) + gy_t * np.float64(cy) + gz_t * np.float64(cz)) * inv2w / w64
            q4 = (np.float64(pts[n, 0]), np.float64(pts[n, 1]), np.float64(pts[n, 2]), 1.0)
            for c_ in range(4):
                gm[0, c_] += g0 * q4[c_]
                gm[1, c_] += g1 * q4[c_]
                gm[2, c_] += g2 * q4[c_]
                gm[3, c_] += g3 * q4[c_]
        out[:, :] = gm

    @numba.njit(cache=True, nogil=True)
    def _soft_image_vjp(a, pts, radii, sel, consts, centres, centres64, g, soft, out):  # pragma: no cover - compiled
        """One image: ``a`` (4, 4) mvp; ``g`` (S[px], S[py]) float64 incoming gradient; writes
        ``out`` (4, 4) float64. ``soft`` = [1/sigma^2, gamma, dist_ratio, c1, c2, c3, eps, S, pitch h, exp(2 h^2 / sigma^2),
        exp(truncate) or inf]."""
        s = centres.shape[0]
        wsum = np.full((s, s), soft[6])  # [px, py]
        num = np.zeros((s, s))
        valid = np.empty(sel.shape[0], np.int64)
        work = np.empty((4, s))  # per point: ex, dx, ey, dy (float64)
        dxf2 = np.empty_like(centres)  # per point: dx^2, dy^2 in the input dtype
        dyf2 = np.empty_like(centres)
        n_valid = _soft_pass1(a, pts, radii, sel, consts, centres, centres64, soft, wsum, num, valid, work, dxf2, dyf2)
        for i in range(s):  # wsum -> A = g / wsum, num -> B = A * I
            for j in range(s):
                aa = g[i, j] / wsum[i, j]
                num[i, j] = aa * (num[i, j] / wsum[i, j])
                wsum[i, j] = aa
        _soft_pass2(a, pts, radii, consts, centres, centres64, soft, wsum, num, valid, n_valid, out, work, dxf2, dyf2)

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _soft_vjp_kernel(pts, radii, sel, starts, group, mvp, consts, centres, centres64, grad, soft, out):  # pragma: no cover
        """Image ``m`` uses the points ``sel[starts[group[m]]:starts[group[m] + 1]]``."""
        for m in numba.prange(mvp.shape[0]):
            gi = group[m]
            _soft_image_vjp(mvp[m], pts, radii, sel[starts[gi]:starts[gi + 1]], consts, centres, centres64, grad[m],
                            soft, out[m])


def soft_vjp_numba(
    mvp: torch.Tensor,
    points: torch.Tensor,
    radii: torch.Tensor,
    grad_image: torch.Tensor,
    cfg,
    crop_centers: torch.Tensor | None = None,
) -> torch.Tensor:
    """``d/d mvp`` of ``sum(grad_image * soft_image(mvp))`` by the compiled kernel (CPU).

    ``mvp``: (M, 4, 4); ``points``: (N, 3) metres; ``radii``: (N,) world disc radii (radius
    ratio applied); ``grad_image``: (M, S, S) in image layout (row ``S-1-py``);
    ``cfg``: :class:`~mvdesc.render.soft.SoftSettings` -> (M, 4, 4) in ``mvp``'s dtype and device.
    With ``cfg.crop_radius`` set, image ``m`` uses only the points within that distance
    (metres) of ``crop_centers[m // (M / B)]`` (``crop_centers``: (B, 3)); see
    :func:`~mvdesc.render.soft.crop_lists`.
    """
    if numba is None:  # pragma: no cover
        raise RuntimeError(f"numba is not importable here ({_NUMBA_ERROR}); use the torch soft backward")
    dtype = mvp.dtype
    if dtype not in (torch.float32, torch.float64):
        raise TypeError(f"soft_vjp_numba needs float32 or float64 matrices, got {dtype}")
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    s = cfg.image_size
    m_count = mvp.shape[0]
    if grad_image.shape != (m_count, s, s):
        raise ValueError(f"grad_image must be {(m_count, s, s)}, got {tuple(grad_image.shape)}")
    pts = points.detach().to(dtype).cpu().contiguous().numpy()
    rad = radii.detach().to(dtype).cpu().contiguous().numpy()
    mats = mvp.detach().cpu().contiguous().numpy()
    zn, zf = cfg.znear, cfg.zfar
    consts = np.r_[render_consts(zn, zf, cfg.tan_half_fov, np_dtype),
                   np.array([cfg.dist_ratio, float(s)], dtype=np.float64).astype(np_dtype)]
    c = consts.astype(np.float64)  # the constants as the input dtype rounds them, in float64
    centres = pixel_centres(s, dtype).numpy()
    centres64 = pixel_centres(s, torch.float64).numpy()
    inv_s2 = 1.0 / (cfg.sigma * cfg.sigma)
    h = float(centres64[1] - centres64[0])  # pixel pitch, NDC
    soft = np.array([inv_s2, cfg.gamma, cfg.dist_ratio, c[6], c[7], c[8], WEIGHT_EPS, s, h, math.exp(2.0 * h * h * inv_s2),
                     math.inf if cfg.truncate is None or cfg.truncate > _EXP_CAP else math.exp(cfg.truncate)],
                    dtype=np.float64)
    # (M, S[px], S[py]) bottom-up, float64: the kernel walks pixel columns
    g = grad_image.detach().to(torch.float64).cpu().flip(1).transpose(1, 2).contiguous().numpy()
    sel, starts, group = crop_lists(points, m_count, cfg.crop_radius, crop_centers)
    out = np.zeros((m_count, 4, 4), dtype=np.float64)
    if m_count:
        _soft_vjp_kernel(pts, rad, sel, starts, group, mats, consts, centres, centres64, g, soft, out)
    return torch.from_numpy(out).to(dtype=dtype, device=mvp.device)
