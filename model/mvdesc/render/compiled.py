"""The compiled z-buffer kernels (numba): the disc splat every compiled renderer shares and the
culled renderer's (:mod:`mvdesc.render.culling` explains it, and calls these). Importing this
module imports numba (:mod:`mvdesc._numba`); the modules that use it import it on first need.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _numba
from .constants import CHUNK, PLANE_MARGIN, QUAD_DISC, SCREEN_MARGIN, SMALL_DISC, SPAN_MARGIN, TILE, Z_MARGIN

numba = _numba.get()


@numba.njit(inline="always", cache=True, nogil=True)
def _splat(zb, xn, yn, zn, rn, centres):  # pragma: no cover - compiled
    """Z-test one disc (NDC centre, z and radius) into a bottom-up z-buffer ``zb[py, px]``.
    Rows outer, columns inner (contiguous in memory); ``dx*dx + dy*dy`` is the same sum in
    either order (IEEE addition commutes)."""
    s = centres.shape[0]
    rr = rn * rn
    px0 = max(int(math.floor((xn - rn) * s)), 0)
    px1 = min(int(math.ceil((xn + rn) * s)), s - 1)
    py0 = max(int(math.floor((yn - rn) * s)), 0)
    py1 = min(int(math.ceil((yn + rn) * s)), s - 1)
    inv = s - 1.0
    for py in range(py0, py1 + 1):
        dy = yn - centres[py]
        dy2 = dy * dy
        if dy2 > rr:
            continue
        # columns that can pass the exact test below: the disc's chord on this row, widened
        # by a pixel on each side against rounding (the test alone decides coverage)
        half = math.sqrt(max(rr - dy2, 0.0))
        a = max(px0, int(math.floor((xn - half) * inv)) - 1)
        b = min(px1, int(math.ceil((xn + half) * inv)) + 1)
        row = zb[py]
        for px in range(a, b + 1):
            dx = xn - centres[px]
            if dx * dx + dy2 <= rr and zn < row[px]:
                row[px] = zn


@numba.njit(inline="always", cache=True, nogil=True)
def _linear_range(a, lo, hi):  # pragma: no cover - compiled
    """min and max of ``a . (x, 1)`` over the box ``lo..hi`` (float64)."""
    mid = a[3]
    rad = 0.0
    mag = abs(a[3])
    for i in range(3):
        c = 0.5 * (lo[i] + hi[i])
        h = 0.5 * (hi[i] - lo[i])
        mid += a[i] * c
        rad += abs(a[i]) * h
        mag += abs(a[i]) * max(abs(lo[i]), abs(hi[i]))
    return mid - rad, mid + rad, mag

@numba.njit(inline="always", cache=True, nogil=True)
def disc_span(c, r, sm1, margin):  # pragma: no cover - compiled
    """The pixel indices ``lo..hi`` (unclipped) whose centres ``p / (S - 1)`` lie within
    ``r`` of ``c`` (NDC units), widened by ``margin`` pixels; ``sm1`` = S - 1. Every pixel a
    disc at ``c`` of radius ``r`` covers (the float coverage test) lies in it."""
    return int(math.ceil((c - r) * sm1 - margin)), int(math.floor((c + r) * sm1 + margin))

@numba.njit(cache=True, nogil=True, error_model="numpy")
def _project_cell(a, xs, ys, zs, radii, b0, b1, consts, xo, yo, zo, ro):  # pragma: no cover - compiled
    """Project points ``b0..b1`` (at most :data:`CHUNK`) with MVP ``a``: :func:`~mvdesc.render.rasterize._project_splat`'s
    operations in its order and dtype, into ``xo, yo, zo`` (NDC centre and z) and ``ro``
    (NDC disc radius; -1 where its tests reject the point). No branches, so the loop
    vectorises; ``error_model="numpy"`` lets a division by zero give inf or nan (rejected by
    the same tests) instead of raising, which the vectorised loop needs."""
    zero, one, half, two, eps_w, eps_r, c1, c2, c3, tanh = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7], consts[8], consts[9])
    a00, a01, a02, a03 = a[0, 0], a[0, 1], a[0, 2], a[0, 3]
    a10, a11, a12, a13 = a[1, 0], a[1, 1], a[1, 2], a[1, 3]
    a20, a21, a22, a23 = a[2, 0], a[2, 1], a[2, 2], a[2, 3]
    a30, a31, a32, a33 = a[3, 0], a[3, 1], a[3, 2], a[3, 3]
    for i in range(b1 - b0):
        n = b0 + i
        x = xs[n]
        y = ys[n]
        z = zs[n]
        rw = radii[n]
        cw = ((a30 * x + a31 * y) + a32 * z) + a33
        xn = ((((a00 * x + a01 * y) + a02 * z) + a03) / cw + one) * half
        yn = ((((a10 * x + a11 * y) + a12 * z) + a13) / cw + one) * half
        zn = ((((a20 * x + a21 * y) + a22 * z) + a23) / cw + one) * half
        depth = c1 / (c2 - (two * zn - one) * c3)
        rn = rw / (tanh * depth)
        ok = ((rw >= eps_r) & (abs(cw) >= eps_w) & (xn >= zero) & (xn <= one) & (yn >= zero) & (yn <= one)
              & (zn >= zero) & (zn <= one))
        xo[i] = xn
        yo[i] = yn
        zo[i] = zn
        ro[i] = rn if ok else -one

@numba.njit(inline="always", cache=True, nogil=True)
def _splat_quad(zb, xn, yn, zn, rn, centres, s1, top):  # pragma: no cover - compiled
    """Z-test a disc of screen radius under :data:`~mvdesc.render.constants.QUAD_DISC` pixels
    into the bottom-up z-buffer ``zb[py, px]``: only the 2 x 2 pixels around its centre can pass
    the coverage test (``s1`` = S - 1 in float64, ``top`` = S - 1 unsigned). The test and the z test are the other paths' (``dx*dx + dy*dy <= r*r``, strict
    ``<``), written as selects. Returns the pixel window ``x0, x1, y0, y1``."""
    x0 = np.uint64(np.float64(xn) * s1)  # xn in [0, 1]: floor
    y0 = np.uint64(np.float64(yn) * s1)
    x1 = min(x0 + np.uint64(1), top)
    y1 = min(y0 + np.uint64(1), top)
    rr = rn * rn
    dxa = xn - centres[x0]
    dxb = xn - centres[x1]
    dxa2 = dxa * dxa
    dxb2 = dxb * dxb
    for y in (y0, y1):  # unrolled by numba (a tuple): four branch-free pixel updates
        dy = yn - centres[y]
        dy2 = dy * dy
        _keep_nearer(zb, y, x0, zn, dxa2 + dy2 <= rr)
        _keep_nearer(zb, y, x1, zn, dxb2 + dy2 <= rr)
    return np.int64(x0), np.int64(x1), np.int64(y0), np.int64(y1)


@numba.njit(inline="always", cache=True, nogil=True)
def _keep_nearer(zb, y, x, zn, covered):  # pragma: no cover - compiled
    """``zb[y, x]`` becomes ``zn`` where the disc covers the pixel and is nearer, as a select."""
    z = zb[y, x]
    zb[y, x] = zn if (covered & (zn < z)) else z


@numba.njit(inline="always", cache=True, nogil=True)
def _splat_small(zb, xn, yn, zn, rn, centres, sm1, margin):  # pragma: no cover - compiled
    """Z-test a disc of screen radius up to :data:`~mvdesc.render.constants.SMALL_DISC` pixels
    into ``zb[py, px]``, testing only the pixels of its :func:`disc_span` on each axis. Returns
    the clipped window ``x0, x1, y0, y1``."""
    s = centres.shape[0]
    x0, x1 = disc_span(xn, rn, sm1, margin)
    y0, y1 = disc_span(yn, rn, sm1, margin)
    x0, x1, y0, y1 = max(x0, 0), min(x1, s - 1), max(y0, 0), min(y1, s - 1)
    rr = rn * rn
    for py in range(y0, y1 + 1):
        dy = yn - centres[py]
        dy2 = dy * dy
        if dy2 > rr:
            continue
        row = zb[py]
        for px in range(x0, x1 + 1):
            dx = xn - centres[px]
            if dx * dx + dy2 <= rr and zn < row[px]:
                row[px] = zn
    return x0, x1, y0, y1


@numba.njit(inline="always", cache=True, nogil=True)
def _depth_image(zb, consts, image):  # pragma: no cover - compiled
    """:func:`~mvdesc.render.zbuffer.zbuffer_to_depth` of one bottom-up z-buffer ``zb[py, px]``
    into ``image`` (S, S), row ``S-1-py``: the same operations in the same dtype."""
    zero, one, two, c1, c2, c3 = consts[0], consts[1], consts[3], consts[6], consts[7], consts[8]
    s = zb.shape[0]
    for py in range(s):
        src = zb[py]
        dst = image[s - 1 - py]
        for px in range(s):
            z = src[px]
            dst[px] = c1 / (c2 - (two * z - one) * c3) if z < one else zero


@numba.njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def _render_culled_kernel(xs, ys, zs, radii, start, clo, chi, crmax, mvp, consts, centres, zbuf, images,
                          visited):  # pragma: no cover - compiled
    """The culled renderer (:mod:`mvdesc.render.culling`) of every image ``m`` of ``mvp``
    (M, 4, 4), parallel over images: the z-buffers into ``zbuf`` (M, S, S) (all 1 on entry: empty),
    their depth images into ``images`` (M, S, S), the counts of cells in the frustum and drawn
    into ``visited`` (M, 2)."""
    zero, eps_r, c1, c2, c3, tanh = consts[0], consts[5], consts[6], consts[7], consts[8], consts[9]
    m_count = mvp.shape[0]
    n_cells = clo.shape[0]
    s = centres.shape[0]
    nt = (s + TILE - 1) // TILE
    f_near = np.float64(c1) / np.float64(c2 + c3)  # depth at ndc z = 0 (the near plane)
    sm1 = zero + (s - 1)
    small = zero + SMALL_DISC
    margin = zero + SPAN_MARGIN
    quad = zero + QUAD_DISC
    s1 = np.float64(s - 1)
    top = np.uint64(s - 1)
    for m in numba.prange(m_count):
        zb = zbuf[m]
        rest = np.empty(CHUNK, dtype=np.int64)
        a32 = mvp[m]
        xo = np.empty(CHUNK, dtype=xs.dtype)
        yo = np.empty(CHUNK, dtype=xs.dtype)
        zo = np.empty(CHUNK, dtype=xs.dtype)
        ro = np.empty(CHUNK, dtype=xs.dtype)
        a = np.empty((4, 4), dtype=np.float64)
        for i in range(4):
            for j in range(4):
                a[i, j] = np.float64(a32[i, j])
        planes = np.empty((6, 4), dtype=np.float64)
        for j in range(4):
            planes[0, j] = a[3, j] + a[0, j]
            planes[1, j] = a[3, j] - a[0, j]
            planes[2, j] = a[3, j] + a[1, j]
            planes[3, j] = a[3, j] - a[1, j]
            planes[4, j] = a[3, j] + a[2, j]
            planes[5, j] = a[3, j] - a[2, j]
        keys = np.empty(n_cells, dtype=np.float64)
        cells = np.empty(n_cells, dtype=np.int64)
        count = 0
        for c in range(n_cells):
            if not crmax[c] >= eps_r:
                continue
            lo = clo[c]
            hi = chi[c]
            # Culled when no point of the box can pass the point tests, whatever the sign
            # of its clip w: with w > 0 some plane w +- (x, y, z) must be negative over the
            # box, with w < 0 some plane must be positive over it (the inequalities flip).
            wmin, wmax, wmag = _linear_range(a[3], lo, hi)
            tol_w = PLANE_MARGIN * (1.0 + wmag)
            front_out = wmax < -tol_w
            back_out = wmin > tol_w
            for q in range(6):
                if front_out and back_out:
                    break
                vmin, vmax, mag = _linear_range(planes[q], lo, hi)
                tol = PLANE_MARGIN * (1.0 + mag)
                if vmax < -tol:
                    front_out = True
                if vmin > tol:
                    back_out = True
            if not (front_out and back_out):
                keys[count] = wmin
                cells[count] = c
                count += 1
        order = np.argsort(keys[:count])
        tmax = np.ones((nt, nt), dtype=np.float64)  # max of zb per 8x8 tile, valid where not dirty
        dirty = np.zeros((nt, nt), dtype=np.bool_)
        drawn = 0
        for oi in range(count):
            c = cells[order[oi]]
            lo = clo[c]
            hi = chi[c]
            # cell-level z test: only when the whole box lies in front of the camera
            wmin, wmax, mag = _linear_range(a[3], lo, hi)
            if wmin > 1e-3:
                xmin = 1e30
                xmax = -1e30
                ymin = 1e30
                ymax = -1e30
                zmin = 1e30
                for corner in range(8):
                    px_ = lo[0] if (corner & 1) == 0 else hi[0]
                    py_ = lo[1] if (corner & 2) == 0 else hi[1]
                    pz_ = lo[2] if (corner & 4) == 0 else hi[2]
                    cw = a[3, 0] * px_ + a[3, 1] * py_ + a[3, 2] * pz_ + a[3, 3]
                    xn = (((a[0, 0] * px_ + a[0, 1] * py_ + a[0, 2] * pz_ + a[0, 3]) / cw) + 1.0) * 0.5
                    yn = (((a[1, 0] * px_ + a[1, 1] * py_ + a[1, 2] * pz_ + a[1, 3]) / cw) + 1.0) * 0.5
                    zn = (((a[2, 0] * px_ + a[2, 1] * py_ + a[2, 2] * pz_ + a[2, 3]) / cw) + 1.0) * 0.5
                    xmin = min(xmin, xn)
                    xmax = max(xmax, xn)
                    ymin = min(ymin, yn)
                    ymax = max(ymax, yn)
                    zmin = min(zmin, zn)
                zlow = zmin - Z_MARGIN
                # largest screen radius: the smallest depth any drawn point can have
                dmin = max(np.float64(c1) / (np.float64(c2) - (2.0 * max(zlow, 0.0) - 1.0) * np.float64(c3)), f_near)
                rs = crmax[c] / (np.float64(tanh) * dmin) * (1.0 + 1e-4) + SCREEN_MARGIN
                px0 = max(int(math.floor((max(xmin, 0.0) - rs) * s)), 0)
                px1 = min(int(math.ceil((min(xmax, 1.0) + rs) * s)), s - 1)
                py0 = max(int(math.floor((max(ymin, 0.0) - rs) * s)), 0)
                py1 = min(int(math.ceil((min(ymax, 1.0) + rs) * s)), s - 1)
                if px0 > px1 or py0 > py1:
                    continue
                hidden = True
                for ty in range(py0 // TILE, py1 // TILE + 1):
                    for tx in range(px0 // TILE, px1 // TILE + 1):
                        # tmax stays an upper bound as the z-buffer only decreases:
                        # recompute a tile's maximum only when a stale one is too high
                        if tmax[ty, tx] > zlow and dirty[ty, tx]:
                            mx = 0.0
                            for yy in range(ty * TILE, min(ty * TILE + TILE, s)):
                                for xx in range(tx * TILE, min(tx * TILE + TILE, s)):
                                    v = np.float64(zb[yy, xx])
                                    if v > mx:
                                        mx = v
                            tmax[ty, tx] = mx
                            dirty[ty, tx] = False
                        if tmax[ty, tx] > zlow:
                            hidden = False
                            break
                    if not hidden:
                        break
                if hidden:
                    continue
            drawn += 1
            bx0, bx1, by0, by1 = s, -1, s, -1  # the union of the drawn discs' pixel windows
            for b0 in range(start[c], start[c + 1], CHUNK):
                b1 = min(b0 + CHUNK, start[c + 1])
                _project_cell(a32, xs, ys, zs, radii, b0, b1, consts, xo, yo, zo, ro)
                # discs under QUAD_DISC pixels (nearly all at 32 pixels) in one tight loop; the
                # larger ones after it (the order of the z tests cannot change a pixel)
                nrest = 0
                for i in range(b1 - b0):
                    rn = ro[i]
                    if not rn >= zero:
                        continue
                    if not rn * sm1 < quad:
                        rest[nrest] = i
                        nrest += 1
                        continue
                    x0, x1, y0, y1 = _splat_quad(zb, xo[i], yo[i], zo[i], rn, centres, s1, top)
                    bx0, bx1, by0, by1 = min(bx0, x0), max(bx1, x1), min(by0, y0), max(by1, y1)
                for j in range(nrest):
                    i = rest[j]
                    rn = ro[i]
                    xn = xo[i]
                    yn = yo[i]
                    zn = zo[i]
                    if rn * sm1 <= small:
                        x0, x1, y0, y1 = _splat_small(zb, xn, yn, zn, rn, centres, sm1, margin)
                    else:
                        _splat(zb, xn, yn, zn, rn, centres)
                        x0 = max(int(math.floor((xn - rn) * s)), 0)
                        x1 = min(int(math.ceil((xn + rn) * s)), s - 1)
                        y0 = max(int(math.floor((yn - rn) * s)), 0)
                        y1 = min(int(math.ceil((yn + rn) * s)), s - 1)
                    bx0, bx1, by0, by1 = min(bx0, x0), max(bx1, x1), min(by0, y0), max(by1, y1)
            if by1 >= by0 and bx1 >= bx0:  # those tiles may have lost their maximum
                for ty in range(by0 // TILE, by1 // TILE + 1):
                    for tx in range(bx0 // TILE, bx1 // TILE + 1):
                        dirty[ty, tx] = True
        _depth_image(zb, consts, images[m])
        visited[m, 0] = count
        visited[m, 1] = drawn
