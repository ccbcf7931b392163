"""The fusion kernels: one TSDF integration, two implementations with the same float32
arithmetic (module :mod:`mvdesc.fusion` says what is computed and in which order).

:func:`fuse_numba`: the CPU kernel, a parallel numba loop over z-slices that never stores the
grids. :func:`fuse_torch`: the same arithmetic as a torch kernel, slab by slab (CUDA; on the CPU
it checks the numba kernel). Both return the (Z, Y, X) uint8 mask of surface voxels.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numba import njit, prange
from numba.core import types
from numba.extending import intrinsic

from .params import FusionParams

# Exactness notes (checked against the official fragment 0: every point identical). The tool runs
# its integration on CUDA, whose compiler contracts ``a * b + c`` into one fused multiply-add
# (rounded once); the kernel below uses ``llvm.fma.f32`` at exactly those places, with LLVM's
# contraction pattern for ``a*b + c*d + e*f`` = ``fma(e, f, fma(a, b, c * d))``. Without the FMAs a
# handful of voxels at |tsdf| ~ 0.2 flip (258 338 instead of 258 342 points on fragment 0).


def _llvm_call(builder, name: str, args):
    from llvmlite import ir
    from numba.core import cgutils

    fnty = ir.FunctionType(ir.FloatType(), [ir.FloatType()] * len(args))
    return builder.call(cgutils.get_or_insert_function(builder.module, fnty, name), args)


@intrinsic
def _fma(typingctx, a, b, c):
    """float32 ``a * b + c`` rounded once (``llvm.fma.f32``)."""
    return types.float32(types.float32, types.float32, types.float32), \
        lambda context, builder, sig, args: _llvm_call(builder, "llvm.fma.f32", args)


@intrinsic
def _sqrt(typingctx, a):
    """float32 square root (``llvm.sqrt.f32``, correctly rounded)."""
    return types.float32(types.float32), lambda context, builder, sig, args: _llvm_call(builder, "llvm.sqrt.f32", args)


@intrinsic
def _trunc(typingctx, a):
    """float32 rounded toward zero, as float32 (``llvm.trunc.f32``)."""
    return types.float32(types.float32), lambda context, builder, sig, args: _llvm_call(builder, "llvm.trunc.f32", args)


@njit(inline="always")
def _round_half_away(v):  # pragma: no cover - compiled
    """float32 -> float32 rounded half away from zero (C ``roundf``); NaN stays NaN."""
    t = _trunc(v)
    frac = v - t  # exact
    return t + np.float32(frac >= np.float32(0.5)) - np.float32(frac <= np.float32(-0.5))


@njit(inline="always")
def _clip_half_line(a, b, lo, hi):  # pragma: no cover - compiled
    """Intersect the real interval [lo, hi] with {x : a + b x >= 0} (float64)."""
    if b > 0.0:
        lo = max(lo, -a / b)
    elif b < 0.0:
        hi = min(hi, -a / b)
    elif a < 0.0:
        hi = lo - 1.0
    return lo, hi


@njit(inline="always")
def _row_span(ax, bx, ay, by, az, bz, fx, fy, cx, cy, width, height, nx):  # pragma: no cover - compiled
    """The voxels x0 <= x < x1 of a row whose centre can project into the image, for a camera point
    linear in the voxel index, ``p(x) = (ax + bx x, ay + by x, az + bz x)`` (float64, metres).

    A superset, never a subset, of the voxels the kernel's float32 test accepts: the image bounds
    are widened by one pixel (the kernel rounds to the nearest pixel, with float32 errors far below
    a pixel), the voxels within 2 mm of the camera plane are always kept (there the bounds cannot
    be multiplied through by the depth), and the span is padded by one voxel on each side."""
    eps = 1e-3
    lo, hi = -1.0, float(nx)
    lo, hi = _clip_half_line(az - eps, bz, lo, hi)               # z >= 1 mm
    lo, hi = _clip_half_line(fx * ax + (cx + 1.0) * az, fx * bx + (cx + 1.0) * bz, lo, hi)  # u >= -1
    lo, hi = _clip_half_line((width - cx) * az - fx * ax, (width - cx) * bz - fx * bx, lo, hi)  # u <= W
    lo, hi = _clip_half_line(fy * ay + (cy + 1.0) * az, fy * by + (cy + 1.0) * bz, lo, hi)  # v >= -1
    lo, hi = _clip_half_line((height - cy) * az - fy * ay, (height - cy) * bz - fy * by, lo, hi)  # v <= H
    # the voxels with |z| <= 2 mm (a camera plane crossing the row), kept whatever their pixel
    if bz != 0.0:
        r0 = (-2 * eps - az) / bz
        r1 = (2 * eps - az) / bz
        if r0 > r1:
            r0, r1 = r1, r0
        if r1 >= 0.0 and r0 <= nx:
            if lo > hi:
                lo, hi = r0, r1
            else:
                lo, hi = min(lo, r0), max(hi, r1)
    elif abs(az) <= 2 * eps:
        lo, hi = 0.0, float(nx)
    if lo > hi:
        return 0, 0
    x0 = max(0, int(np.floor(lo)) - 1)
    x1 = min(nx, int(np.ceil(hi)) + 2)
    return x0, max(x0, x1)


@njit(parallel=True, cache=True)
def fuse_numba(depths, width, c2b, intr, origin, voxel, trunc, max_depth, tsdf_thr, min_w, mask):  # pragma: no cover - compiled
    """depths (F, H*W) f32 metres (rows of ``width`` pixels); c2b (F, 12) f32 rows of [R | t];
    intr (4,) f32 fx, fy, cx, cy; origin (3,) f32; scalars f32; mask (Z, Y, X) uint8 out: 1 where
    the voxel is a surface voxel.

    Parallel over z-slices, near and far ones alternating so that the threads' shares cost about
    the same (far slices have more voxels inside the frusta). Per row of voxels (fixed y, z) the
    frames are integrated in order, each in two passes over x: a branch-free one (projection,
    rounding, pixel index; LLVM vectorises it) and a scalar one (depth lookup and the running
    mean). Both run only over the row's voxels that can project into the frame (:func:`_row_span`,
    a superset of those the test accepts). Two exact shortcuts: ``dist`` is 1 without dividing
    when ``diff >= trunc``, and a voxel with tsdf 1 stays 1 when ``dist`` is 1."""
    n_frames = depths.shape[0]
    nz, ny, nx = mask.shape
    height = depths.shape[1] // width
    one = np.float32(1.0)
    zero = np.float32(0.0)
    fwidth = np.float32(width)
    fheight = np.float32(height)
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    vx = np.float64(voxel)
    base_x = np.empty(nx, np.float32)
    for x in range(nx):
        base_x[x] = _fma(np.float32(x), voxel, origin[0])
    for zi in prange(nz):
        z = zi // 2 if zi % 2 == 0 else nz - 1 - zi // 2  # near and far slices alternate (their work differs)
        bz = _fma(np.float32(z), voxel, origin[2])
        tsdf = np.empty(nx, np.float32)
        weight = np.empty(nx, np.float32)
        pix = np.empty(nx, np.int32)
        depth_z = np.empty(nx, np.float32)
        ray = np.empty(nx, np.float32)
        for y in range(ny):
            by = _fma(np.float32(y), voxel, origin[1])
            tsdf[:] = one
            weight[:] = zero
            for f in range(n_frames):
                m = c2b[f]
                t1 = by - m[7]
                t2 = bz - m[11]
                kx, ky, kz = m[4] * t1, m[5] * t1, m[6] * t1
                s0 = np.float64(origin[0]) - np.float64(m[3])
                x0, x1 = _row_span(
                    np.float64(m[0]) * s0 + np.float64(kx) + np.float64(m[8]) * np.float64(t2), np.float64(m[0]) * vx,
                    np.float64(m[1]) * s0 + np.float64(ky) + np.float64(m[9]) * np.float64(t2), np.float64(m[1]) * vx,
                    np.float64(m[2]) * s0 + np.float64(kz) + np.float64(m[10]) * np.float64(t2), np.float64(m[2]) * vx,
                    np.float64(fx), np.float64(fy), np.float64(cx), np.float64(cy),
                    np.float64(width), np.float64(height), nx)
                n = x1 - x0  # views of the span, indexed from 0 (keeps the first loop vectorised)
                bx_s, pix_s, dz_s, ray_s = base_x[x0:x1], pix[x0:x1], depth_z[x0:x1], ray[x0:x1]
                tsdf_s, weight_s = tsdf[x0:x1], weight[x0:x1]
                for i in range(n):  # vectorised: voxel -> camera -> pixel
                    t0 = bx_s[i] - m[3]
                    px = _fma(m[8], t2, _fma(m[0], t0, kx))
                    py = _fma(m[9], t2, _fma(m[1], t0, ky))
                    pz = _fma(m[10], t2, _fma(m[2], t0, kz))
                    qx = px / pz
                    qy = py / pz
                    u = _round_half_away(_fma(fx, qx, cx))
                    v = _round_half_away(_fma(fy, qy, cy))
                    ok = (pz > zero) & (u >= zero) & (u < fwidth) & (v >= zero) & (v < fheight)
                    pix_s[i] = np.int32(v * fwidth + u if ok else np.float32(-1.0))
                    dz_s[i] = pz
                    ray_s[i] = _sqrt(_fma(qy, qy, _fma(qx, qx, one)))
                dep = depths[f]
                for i in range(n):  # scalar: depth lookup, running mean
                    p = pix_s[i]
                    if p < 0:
                        continue
                    d = dep[p]
                    if d <= zero or d > max_depth:
                        continue
                    diff = (d - dz_s[i]) * ray_s[i]
                    if diff <= -trunc:
                        continue
                    w_old = weight_s[i]
                    w_new = w_old + one
                    weight_s[i] = w_new
                    if diff >= trunc:  # dist = min(1, diff / trunc) = 1
                        if tsdf_s[i] != one:
                            tsdf_s[i] = _fma(tsdf_s[i], w_old, one) / w_new
                    else:
                        tsdf_s[i] = _fma(tsdf_s[i], w_old, diff / trunc) / w_new
            for x in range(nx):
                mask[z, y, x] = 1 if (abs(tsdf[x]) < tsdf_thr and weight[x] > min_w) else 0


# --------------------------------------------------------------------------- torch kernel (cuda)


def _round_half_away_torch(v):
    t = v.trunc()
    frac = v - t
    return t + (frac >= 0.5).float() - (frac <= -0.5).float()


def _fma_torch(a, b, c):
    """float32 ``a * b + c`` rounded once, via float64 (the product of two float32 is exact there)."""
    return (a.double() * b.double() + c.double()).float()


def fuse_torch(depths: np.ndarray, c2b: np.ndarray, intr: np.ndarray, params: FusionParams, device: str,
                slab_voxels: int = 1 << 24, z_slices: Sequence[int] | None = None) -> np.ndarray:
    """The arithmetic of :func:`fuse_numba` (FMAs at the same places), in torch, a slab of
    z-slices at a time, frames in order. depths (F, H, W) f32; returns the (Z, Y, X) uint8 mask
    (only the slices in ``z_slices`` are computed when given: a spot check of the CPU kernel)."""
    import torch

    dev = torch.device(device)
    f32 = torch.float32
    nx, ny, nz = (int(g) for g in params.grid)
    dep = torch.from_numpy(depths).to(dev)
    n_frames, height, width = dep.shape
    flat = dep.reshape(n_frames, -1)
    m = torch.from_numpy(c2b).to(dev)

    def scalar(v):
        return torch.tensor(np.float32(v), device=dev)

    fx, fy, cx, cy = (scalar(v) for v in intr)
    o = [scalar(v) for v in params.origin]
    vs, trunc, max_depth = scalar(params.voxel_size), scalar(params.truncation), scalar(params.max_depth)
    one = scalar(1.0)
    ax = _fma_torch(torch.arange(nx, device=dev).to(f32), vs, o[0])
    ay = _fma_torch(torch.arange(ny, device=dev).to(f32), vs, o[1])
    az_all = _fma_torch(torch.arange(nz, device=dev).to(f32), vs, o[2])
    step = max(1, slab_voxels // (nx * ny))
    out = np.zeros((nz, ny, nx), np.uint8)
    wanted = np.arange(nz) if z_slices is None else np.asarray(sorted(set(z_slices)), dtype=np.int64)
    for s0 in range(0, len(wanted), step):
        zs = wanted[s0:s0 + step]
        az = az_all[torch.from_numpy(zs).to(dev)]
        bz, by, bx = az[:, None, None], ay[None, :, None], ax[None, None, :]
        shape = (len(az), ny, nx)
        tsdf = torch.ones(shape, dtype=f32, device=dev)
        w = torch.zeros(shape, dtype=f32, device=dev)
        for f in range(n_frames):
            r = m[f]
            t0, t1, t2 = bx - r[3], by - r[7], bz - r[11]
            px = _fma_torch(r[8], t2, _fma_torch(r[0], t0, r[4] * t1))
            py = _fma_torch(r[9], t2, _fma_torch(r[1], t0, r[5] * t1))
            pz = _fma_torch(r[10], t2, _fma_torch(r[2], t0, r[6] * t1))
            qx, qy = px / pz, py / pz
            u = _round_half_away_torch(_fma_torch(fx, qx, cx))
            v = _round_half_away_torch(_fma_torch(fy, qy, cy))
            ok = (pz > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
            pix = torch.where(ok, v * width + u, torch.zeros_like(u)).long()
            d = flat[f][pix]
            ok &= (d > 0) & (d <= max_depth)
            diff = (d - pz) * torch.sqrt(_fma_torch(qy, qy, _fma_torch(qx, qx, one)))
            ok &= diff > -trunc
            dist = torch.clamp(diff / trunc, max=1.0)
            w_new = w + 1
            tsdf = torch.where(ok, _fma_torch(tsdf, w, dist) / w_new, tsdf)
            w = torch.where(ok, w_new, w)
        keep = (tsdf.abs() < scalar(params.tsdf_threshold)) & (w > scalar(params.min_weight))
        out[zs] = keep.to(torch.uint8).cpu().numpy()
    return out
