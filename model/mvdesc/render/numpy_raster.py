"""The z-buffer renderer in numpy: the compiled renderer's images, bit for bit, without numba.

Where the ahead-of-time kernels (:mod:`mvdesc._native`) are not built, a process pays numba's
one-time set-up on its first compiled call (even with every kernel in the disk cache), more than
drawing a few keypoints' views in numpy costs. So :func:`mvdesc.inference.describe` draws a few keypoints with :func:`render_points_np` in a
process that has not loaded the compiled kernels yet (:func:`~mvdesc.render.culling.kernels_loaded`),
and uses the compiled renderer otherwise.

The operations are :func:`~mvdesc.render.rasterize.render_numba`'s, in its order and dtype:
the projection of every point into every image, the skip tests, each disc's candidate window
(the same bounds), the coverage test ``dx*dx + dy*dy <= r*r`` and the strict z test. A pixel
keeps the smallest NDC z of the discs covering it, so the order of the candidates cannot change
it (``tests/render/test_numpy_raster.py``). Conventions: :mod:`mvdesc.render.cameras`.
Shapes: ``N`` points, ``M`` images, ``S`` pixels per side.
"""

from __future__ import annotations

import numpy as np

from .zbuffer import pixel_centres_np, render_consts, zbuffer_to_depth

CANDIDATES = 2_000_000  # (disc, pixel) candidates held at once


def project_np(points: np.ndarray, radii: np.ndarray, mvp: np.ndarray, consts: np.ndarray):
    """Project ``points`` (N, 3) with world disc radii ``radii`` (N,) into ``mvp`` (M, 4, 4)
    (one dtype, :func:`~mvdesc.render.zbuffer.render_consts`' ``consts``): the drawn (image,
    point) pairs' image index, NDC x, y, z and disc radius, 1-D arrays."""
    zero, one, half, two, eps_w, eps_r, c1, c2, c3, tanh = consts
    x, y, z = (points[None, :, i] for i in range(3))

    def row(r: int) -> np.ndarray:
        a = mvp[:, r, :, None]
        return ((a[:, 0] * x + a[:, 1] * y) + a[:, 2] * z) + a[:, 3]

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cw = row(3)
        xn = (row(0) / cw + one) * half
        yn = (row(1) / cw + one) * half
        zn = (row(2) / cw + one) * half
        ok = ((radii[None, :] >= eps_r) & (np.abs(cw) >= eps_w) & (xn >= zero) & (xn <= one) & (yn >= zero)
              & (yn <= one) & (zn >= zero) & (zn <= one))
        m, n = np.nonzero(ok)
        xn, yn, zn = xn[m, n], yn[m, n], zn[m, n]
        depth = c1 / (c2 - (two * zn - one) * c3)
        rn = radii[n] / (tanh * depth)
    return m, xn, yn, zn, rn


def render_points_np(points: np.ndarray, radii: np.ndarray, mvp: np.ndarray, image_size: int, znear: float,
                     zfar: float, tan_half_fov: float) -> np.ndarray:
    """Depth images (M, S, S) metres (0 = empty) of ``points`` (N, 3) with world disc radii
    ``radii`` (N,) metres seen through ``mvp`` (M, 4, 4); all three in one dtype (float32 or
    float64), the images in it too."""
    dtype = np.asarray(mvp).dtype
    pts = np.ascontiguousarray(points, dtype=dtype)
    rad = np.ascontiguousarray(radii, dtype=dtype)
    mats = np.ascontiguousarray(mvp, dtype=dtype)
    s = image_size
    consts = render_consts(znear, zfar, tan_half_fov, dtype)
    centres = pixel_centres_np(s, dtype)
    zbuf = np.ones(mats.shape[0] * s * s, dtype=dtype)
    m, xn, yn, zn, rn = project_np(pts, rad, mats, consts)
    # the compiled splat's window: float32 differences, scaled in float64 (numba's promotion)
    lo_x = (xn - rn).astype(np.float64) * s
    hi_x = (xn + rn).astype(np.float64) * s
    lo_y = (yn - rn).astype(np.float64) * s
    hi_y = (yn + rn).astype(np.float64) * s
    px0 = np.maximum(np.floor(lo_x), 0).astype(np.int64)
    px1 = np.minimum(np.ceil(hi_x), s - 1).astype(np.int64)
    py0 = np.maximum(np.floor(lo_y), 0).astype(np.int64)
    py1 = np.minimum(np.ceil(hi_y), s - 1).astype(np.int64)
    wx = np.maximum(px1 - px0 + 1, 0)
    wy = np.maximum(py1 - py0 + 1, 0)
    count = wx * wy
    ends = np.cumsum(count)
    a = 0
    while a < len(count):  # pieces of about CANDIDATES (disc, pixel) pairs
        b = int(np.searchsorted(ends, (ends[a - 1] if a else 0) + CANDIDATES, side="right"))
        b = max(b, a + 1)
        c = count[a:b]
        entry = np.repeat(np.arange(a, b), c)
        local = np.arange(len(entry)) - np.repeat(np.cumsum(c) - c, c)
        px = px0[entry] + local % wx[entry]
        py = py0[entry] + local // wx[entry]
        dx = xn[entry] - centres[px]
        dy = yn[entry] - centres[py]
        rr = rn[entry] * rn[entry]
        keep = dx * dx + dy * dy <= rr
        e = entry[keep]
        np.minimum.at(zbuf, (m[e] * s + py[keep]) * s + px[keep], zn[e])
        a = b
    return zbuffer_to_depth(zbuf.reshape(-1, s, s), znear, zfar)
