"""RGB-D fusion into 3DMatch fragments, following the benchmark's own recipe.

The recipe (``shared/docs/3dmatch-fragments.md``; the 3DMatch toolbox's ``depth-fusion`` tool and
the script that fused the test scenes): 50 depth frames per fragment, all in the *base frame* (the
camera frame of the fragment's first frame), a projective TSDF on a 500^3 grid of 6 mm voxels with
origin (-1.5, -1.5, 0.5) m, truncation 0.03 m, every operation in float32. The surface cloud is the
voxel centres with ``|tsdf| < 0.2`` and ``weight > 1``, in voxel order (x fastest, then y, then z).

Per voxel (centre ``p_base = origin + (x, y, z) * voxel_size``) and frame, in this order:

* ``p_cam = R(cam2base)^T (p_base - t(cam2base))``, skipped when ``z <= 0``;
* pixel ``u = round(fx * (x / z) + cx)``, ``v = round(fy * (y / z) + cy)``, rounding half away from
  zero; skipped outside the image or when the depth ``d`` there is ``<= 0`` or ``> max_depth``;
* ``diff = (d - z) * sqrt(1 + (x/z)^2 + (y/z)^2)``, skipped when ``diff <= -truncation``;
* ``dist = min(1, diff / truncation)``; ``tsdf <- (tsdf * w + dist) / (w + 1)``, ``w <- w + 1``
  (tsdf starts at 1, w at 0).

Each voxel's frames are integrated in frame order, so the CPU kernel loops over frames *inside* the
voxel loop and never stores the grids: one pass, a parallel numba loop over z-slices.
``device="cuda"`` runs the same arithmetic as a torch kernel, slab by slab.

Raw input layout (the 3DMatch / 7-Scenes layout), read by :func:`fuse_scene`::

    SCENE/camera-intrinsics.txt            3x3 K
    SCENE/seq-XX/frame-NNNNNN.depth.png    16-bit depth, millimetres (depth_scale 1000; 65535 = none)
    SCENE/seq-XX/frame-NNNNNN.pose.txt     4x4 camera-to-world, row-major text

Fragment ``k`` of a sequence fuses frames ``f0 ... f0 + n - 1`` with ``f0 = n * k`` while
``f0 <= n_frames - 1 - n`` (n = 50); numbering continues over the scene's first 3 sequences, in
name order.

Output per fragment (:func:`write_fragment`), each file written to a temporary name and renamed:

* ``cloud_bin_k.ply``: binary little-endian PLY, float x, y, z only (metres, base frame);
* ``cloud_bin_k.info.txt``: what the benchmark's fusion script writes: a line
  ``<scene>\\t <sequence>\\t <first frame>\\t <last frame>\\t`` and the 4x4 base pose (camera-to-world
  of the first frame, so ``fragment -> world``) as 4 rows ``%15.8e\\t`` ...;
* ``cloud_bin_k.fusion.json`` (written last: a fragment is finished only when it is there): the
  settings and their hash, point count, frames and timing. :func:`fuse_scene` skips a fragment whose
  sidecar holds the same settings hash.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from numba import njit, prange
from numba.core import types
from numba.extending import intrinsic

from .cloud import InputError

RECIPE = "3dmatch-depth-fusion/1"
MAX_SEQUENCES = 3
FRAME_RE = re.compile(r"^frame-(\d+)\.(?:depth\.png|pose\.txt)$")


@dataclass(frozen=True)
class FusionParams:
    """The recipe's settings. Lengths in metres; ``grid`` voxels (x, y, z); ``origin`` the centre
    of voxel (0, 0, 0) in the base frame; depth image values are divided by ``depth_scale`` and
    values above ``max_depth`` are invalid; surface voxels have ``|tsdf| < tsdf_threshold`` and
    weight strictly greater than ``min_weight``."""

    voxel_size: float = 0.006
    truncation: float = 0.03
    grid: tuple[int, int, int] = (500, 500, 500)
    origin: tuple[float, float, float] = (-1.5, -1.5, 0.5)
    max_depth: float = 6.0
    depth_scale: float = 1000.0
    tsdf_threshold: float = 0.2
    min_weight: float = 1

    def check(self) -> "FusionParams":
        """Raise ``InputError("bad_parameter")`` for non-physical settings; return self."""
        grid = tuple(int(g) for g in self.grid)
        if len(grid) != 3 or any(g < 1 or g > 4096 for g in grid) or tuple(self.grid) != grid:
            raise InputError("bad_parameter", f"grid must be 3 integers in [1, 4096], got {self.grid!r}")
        if len(tuple(self.origin)) != 3 or not np.all(np.isfinite(np.asarray(self.origin, dtype=np.float64))):
            raise InputError("bad_parameter", f"origin must be 3 finite numbers (metres), got {self.origin!r}")
        for name in ("voxel_size", "truncation", "max_depth", "depth_scale", "tsdf_threshold"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise InputError("bad_parameter", f"{name} must be a positive number, got {getattr(self, name)!r}")
        if not np.isfinite(float(self.min_weight)) or float(self.min_weight) < 0:
            raise InputError("bad_parameter", f"min_weight must be >= 0, got {self.min_weight!r}")
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["grid"] = [int(g) for g in self.grid]
        d["origin"] = [float(o) for o in self.origin]
        return d


# --------------------------------------------------------------------------- CPU kernel
#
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
def _fuse_kernel(depths, width, c2b, intr, origin, voxel, trunc, max_depth, tsdf_thr, min_w, mask):  # pragma: no cover - compiled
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


def _fuse_torch(depths: np.ndarray, c2b: np.ndarray, intr: np.ndarray, params: FusionParams, device: str,
                slab_voxels: int = 1 << 24, z_slices: Sequence[int] | None = None) -> np.ndarray:
    """The arithmetic of :func:`_fuse_kernel` (FMAs at the same places), in torch, a slab of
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


def _check_device(device: str) -> str:
    if device == "cpu":
        return device
    if device != "cuda" and not device.startswith("cuda:"):
        raise InputError("bad_parameter", f"device must be 'cpu' or 'cuda', got {device!r}")
    import torch

    if not torch.cuda.is_available():
        raise InputError("device_unavailable", "--device cuda: this torch build has no usable CUDA device "
                         f"(torch {torch.__version__}); use --device cpu")
    return device


# --------------------------------------------------------------------------- library entry point


def check_pose(pose, what: str) -> np.ndarray:
    """A finite rigid 4x4 (orthonormal rotation with det +1, last row 0 0 0 1, to 1e-3) or
    ``InputError``. Returns it as float64."""
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape != (4, 4):
        raise InputError("pose_bad_shape", f"{what}: a pose must be a 4x4 matrix, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError("pose_nonfinite", f"{what}: the pose has NaN or infinite entries")
    rot = arr[:3, :3]
    if (np.abs(arr[3] - [0, 0, 0, 1]).max() > 1e-6 or np.abs(rot.T @ rot - np.eye(3)).max() > 1e-3
            or abs(np.linalg.det(rot) - 1) > 1e-3):
        raise InputError("pose_not_rigid", f"{what}: the pose is not a rigid transform (rotation not orthonormal "
                         "with det +1, or last row not 0 0 0 1)")
    return arr


# The tool's float32 4x4 inverse (cofactor expansion): for each entry of the inverse, six signed
# triple products summed left to right. Entry order and term order follow the tool so the rounding
# is the same; ``(sign, a, b, c)`` means ``sign * m[a] * m[b] * m[c]`` (row-major indices).
_COFACTOR_TERMS = {
    0: "+5,10,15 -5,11,14 -9,6,15 +9,7,14 +13,6,11 -13,7,10",
    4: "-4,10,15 +4,11,14 +8,6,15 -8,7,14 -12,6,11 +12,7,10",
    8: "+4,9,15 -4,11,13 -8,5,15 +8,7,13 +12,5,11 -12,7,9",
    12: "-4,9,14 +4,10,13 +8,5,14 -8,6,13 -12,5,10 +12,6,9",
    1: "-1,10,15 +1,11,14 +9,2,15 -9,3,14 -13,2,11 +13,3,10",
    5: "+0,10,15 -0,11,14 -8,2,15 +8,3,14 +12,2,11 -12,3,10",
    9: "-0,9,15 +0,11,13 +8,1,15 -8,3,13 -12,1,11 +12,3,9",
    13: "+0,9,14 -0,10,13 -8,1,14 +8,2,13 +12,1,10 -12,2,9",
    2: "+1,6,15 -1,7,14 -5,2,15 +5,3,14 +13,2,7 -13,3,6",
    6: "-0,6,15 +0,7,14 +4,2,15 -4,3,14 -12,2,7 +12,3,6",
    10: "+0,5,15 -0,7,13 -4,1,15 +4,3,13 +12,1,7 -12,3,5",
    14: "-0,5,14 +0,6,13 +4,1,14 -4,2,13 -12,1,6 +12,2,5",
    3: "-1,6,11 +1,7,10 +5,2,11 -5,3,10 -9,2,7 +9,3,6",
    7: "+0,6,11 -0,7,10 -4,2,11 +4,3,10 +8,2,7 -8,3,6",
    11: "-0,5,11 +0,7,9 +4,1,11 -4,3,9 -8,1,7 +8,3,5",
    15: "+0,5,10 -0,6,9 -4,1,10 +4,2,9 +8,1,6 -8,2,5",
}


def _inverse_f32(m: np.ndarray) -> np.ndarray:
    """(..., 16) float32 row-major 4x4 -> its inverse, in the tool's float32 arithmetic."""
    inv = np.empty_like(m)
    for entry, terms in _COFACTOR_TERMS.items():
        acc = None
        for term in terms.split():
            a, b, c = (int(t) for t in term[1:].split(","))
            prod = (m[..., a] * m[..., b]) * m[..., c]
            if acc is None:
                acc = prod if term[0] == "+" else -prod
            else:
                acc = acc + prod if term[0] == "+" else acc - prod
        inv[..., entry] = acc
    det = ((m[..., 0] * inv[..., 0] + m[..., 1] * inv[..., 4]) + m[..., 2] * inv[..., 8]) + m[..., 3] * inv[..., 12]
    scale = (1.0 / det.astype(np.float64)).astype(np.float32)
    return inv * scale[..., None]


def relative_poses(cam2world, base: int = 0) -> np.ndarray:
    """``cam2base = inv(cam2world[base]) @ cam2world[f]`` for (F, 4, 4) camera-to-world poses, as
    the benchmark's tool computes it: float32 throughout (its cofactor inverse, products summed
    left to right). Returns (F, 4, 4) float64 holding those float32 values."""
    w = np.asarray(cam2world, dtype=np.float64).astype(np.float32).reshape(-1, 4, 4)
    b = _inverse_f32(w[base].reshape(16)).reshape(4, 4)
    out = np.empty_like(w)
    for i in range(4):
        for j in range(4):
            acc = b[i, 0] * w[:, 0, j]
            for k in range(1, 4):
                acc = acc + b[i, k] * w[:, k, j]
            out[:, i, j] = acc
    return out.astype(np.float64)


def _check_intrinsics(intrinsics) -> np.ndarray:
    k = np.asarray(intrinsics, dtype=np.float64)
    if k.shape != (3, 3) or not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise InputError("intrinsics_invalid", f"intrinsics must be a finite 3x3 K with fx, fy > 0, got {k.tolist()}")
    return k


def fuse_fragment(depths: Sequence[np.ndarray], cam2base, intrinsics, params: FusionParams = FusionParams(),
                  device: str = "cpu") -> np.ndarray:
    """Fuse depth frames into a fragment's surface cloud.

    ``depths``: F images (H, W) in metres, 0 = invalid (values above ``params.max_depth`` are
    invalid too); ``cam2base``: (F, 4, 4) camera-to-base-frame poses; ``intrinsics``: (3, 3) K
    (fx, fy, cx, cy used, pixels). Returns (P, 3) float32 voxel centres (metres, base frame) in
    voxel order, x fastest. Bad input -> ``InputError``.
    """
    params.check()
    device = _check_device(device)
    frames = list(depths)
    if not frames:
        raise InputError("no_frames", "fuse_fragment needs at least one depth frame")
    poses = np.asarray(cam2base, dtype=np.float64)
    if poses.shape != (len(frames), 4, 4):
        raise InputError("pose_bad_shape", f"cam2base must have shape ({len(frames)}, 4, 4), got {poses.shape}")
    for f in range(len(frames)):
        check_pose(poses[f], f"cam2base[{f}]")
    k = _check_intrinsics(intrinsics)
    shape = np.shape(frames[0])
    if len(shape) != 2 or min(shape) < 1:
        raise InputError("depth_bad_size", f"depth frame 0: expected an (H, W) image, got shape {shape}")
    stack = np.empty((len(frames),) + tuple(shape), np.float32)
    for f, d in enumerate(frames):
        a = np.asarray(d)
        if a.shape != shape:
            raise InputError("depth_bad_size", f"depth frame {f}: shape {a.shape} differs from frame 0's {shape}")
        if not np.issubdtype(a.dtype, np.floating):
            raise InputError("depth_bad_type", f"depth frame {f}: expected float metres, got {a.dtype}")
        if not np.isfinite(a).all():
            raise InputError("depth_nonfinite", f"depth frame {f}: NaN or infinite depth (use 0 for no reading)")
        stack[f] = a
    c2b = np.ascontiguousarray(poses[:, :3, :4].reshape(len(frames), 12), dtype=np.float32)
    intr = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], dtype=np.float32)
    nx, ny, nz = (int(g) for g in params.grid)
    if device == "cpu":
        mask = np.zeros((nz, ny, nx), np.uint8)
        _fuse_kernel(stack.reshape(len(frames), -1), shape[1], c2b, intr, np.asarray(params.origin, dtype=np.float32),
                     np.float32(params.voxel_size), np.float32(params.truncation), np.float32(params.max_depth),
                     np.float32(params.tsdf_threshold), np.float32(params.min_weight), mask)
    else:
        mask = _fuse_torch(stack, c2b, intr, params, device)
    return voxel_centres(mask, params)


def voxel_centres(mask: np.ndarray, params: FusionParams) -> np.ndarray:
    """Centres (P, 3) float32 of the voxels set in a (Z, Y, X) mask, in voxel order (x fastest),
    computed as the recipe does: ``origin + index * voxel_size`` in float32."""
    idx = np.flatnonzero(mask)
    nz, ny, nx = mask.shape
    vs = np.float32(params.voxel_size)
    o = np.asarray(params.origin, dtype=np.float32)
    pts = np.empty((len(idx), 3), np.float32)
    pts[:, 0] = o[0] + (idx % nx).astype(np.float32) * vs
    pts[:, 1] = o[1] + ((idx // nx) % ny).astype(np.float32) * vs
    pts[:, 2] = o[2] + (idx // (nx * ny)).astype(np.float32) * vs
    return pts


# --------------------------------------------------------------------------- files


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to a hidden temporary file beside ``path``, then rename it into place."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def ply_bytes(points: np.ndarray) -> bytes:
    """A binary little-endian PLY with float x, y, z only (the benchmark's fragment format)."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    return header.encode("ascii") + pts.tobytes()


def info_text(scene: str, sequence: str, first_frame: int, last_frame: int, base_pose) -> str:
    """``cloud_bin_k.info.txt`` as the benchmark's fusion script writes it: a line
    ``scene\\t sequence\\t first\\t last\\t`` and the 4x4 base pose (camera-to-world of the first
    frame) as 4 rows of ``%15.8e\\t``."""
    pose = np.asarray(base_pose, dtype=np.float64).reshape(4, 4)
    lines = [f"{scene}\t {sequence}\t {int(first_frame)}\t {int(last_frame)}\t"]
    lines += ["\t ".join(f"{v:15.8e}" for v in row) + "\t" for row in pose]
    return "\n".join(lines) + "\n"


def read_info(path: str | Path) -> dict:
    """Parse a ``cloud_bin_k.info.txt``: ``scene``, ``sequence``, ``first_frame``, ``last_frame``
    and ``base_pose`` (4x4 fragment-to-world)."""
    lines = [ln.split() for ln in Path(path).read_text().splitlines() if ln.strip()]
    if len(lines) < 5 or len(lines[0]) < 4:
        raise InputError("info_unreadable", f"{path}: expected a header 'scene sequence first last' and 4 pose rows")
    try:
        pose = np.array([[float(v) for v in row[:4]] for row in lines[1:5]], dtype=np.float64)
        info = {"scene": lines[0][0], "sequence": lines[0][1], "first_frame": int(lines[0][2]),
                "last_frame": int(lines[0][3]), "base_pose": pose}
    except ValueError as exc:
        raise InputError("info_unreadable", f"{path}: {exc}") from None
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)) or not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError("info_unreadable", f"{path}: the base pose must be 4 finite rows of 4 numbers ending in 0 0 0 1")
    return info


def write_fragment(out_dir: str | Path, index: int, points: np.ndarray, *, scene: str, sequence: str,
                   first_frame: int, last_frame: int, base_pose, sidecar: dict | None = None) -> Path:
    """Write ``cloud_bin_<index>.ply`` (points (P, 3) metres, base frame) and
    ``cloud_bin_<index>.info.txt``, each atomically, then the ``cloud_bin_<index>.fusion.json``
    sidecar (``sidecar`` plus the point count) that marks the fragment finished. Returns the PLY path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ply = out / f"cloud_bin_{index}.ply"
    meta_path = out / f"cloud_bin_{index}.fusion.json"
    if meta_path.exists():
        meta_path.unlink()  # rewriting: the fragment is unfinished until the new sidecar lands
    _atomic_write(ply, ply_bytes(points))
    _atomic_write(out / f"cloud_bin_{index}.info.txt",
                  info_text(scene, sequence, first_frame, last_frame, base_pose).encode("ascii"))
    meta = dict(sidecar or {})
    meta["points"] = int(len(points))
    _atomic_write(meta_path, (json.dumps(meta, indent=2) + "\n").encode("utf-8"))
    return ply


# --------------------------------------------------------------------------- raw RGB-D layout


@dataclass(frozen=True)
class FragmentPlan:
    """One fragment of a scene: its number, sequence folder and frame range ``first ... last``."""

    index: int
    sequence: Path
    first: int
    last: int

    def frames(self) -> range:
        return range(self.first, self.last + 1)


def _read_matrix(path: Path, missing: str, bad: str, rows: int) -> np.ndarray:
    """A ``rows x rows`` matrix of numbers from a text file, or ``InputError`` (codes ``missing`` / ``bad``)."""
    if not path.is_file():
        raise InputError(missing, f"{path}: no such file")
    try:
        arr = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise InputError(bad, f"{path}: not a {rows}x{rows} matrix of numbers ({exc})") from None
    return arr


def read_intrinsics(scene_dir: str | Path) -> np.ndarray:
    """``SCENE/camera-intrinsics.txt`` -> (3, 3) float64 K, or ``InputError``."""
    path = Path(scene_dir) / "camera-intrinsics.txt"
    k = _read_matrix(path, "intrinsics_missing", "intrinsics_invalid", 3)
    try:
        return _check_intrinsics(k)
    except InputError as exc:
        raise InputError(exc.code, f"{path}: {exc.message}") from None


def read_pose(path: Path) -> np.ndarray:
    """``frame-NNNNNN.pose.txt`` -> (4, 4) float64 camera-to-world, or ``InputError``."""
    return check_pose(_read_matrix(path, "frame_missing", "pose_unreadable", 4), str(path))


def read_depth(path: Path, params: FusionParams, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A 16-bit depth PNG -> (H, W) float32 metres (``value / depth_scale``; above ``max_depth``
    -> 0), as the tool converts it. ``shape`` (H, W), when given, must match."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise InputError("frame_missing", f"{path}: no such file")
    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            raw = np.array(im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError("depth_unreadable", f"{path}: not a readable image ({exc})") from None
    if mode not in ("I;16", "I;16B", "I;16L") or raw.ndim != 2 or raw.dtype.kind != "u" or raw.dtype.itemsize != 2:
        raise InputError("depth_bad_type", f"{path}: expected a single-channel 16-bit depth PNG, got mode {mode} "
                         f"({raw.dtype}, shape {raw.shape})")
    if shape is not None and raw.shape != tuple(shape):
        raise InputError("depth_bad_size", f"{path}: depth image is {raw.shape[1]}x{raw.shape[0]}, "
                         f"expected {shape[1]}x{shape[0]} like the fragment's first frame")
    depth = raw.astype(np.float32) / np.float32(params.depth_scale)
    depth[depth > np.float32(params.max_depth)] = 0
    return depth


def plan_fragments(scene_dir: str | Path, frames_per_fragment: int = 50) -> list[FragmentPlan]:
    """The recipe's fragments of a scene: per sequence (the first 3 ``seq-*`` folders in name
    order) ``f0 = 0, n, 2n, ...`` while ``f0 <= n_frames - 1 - n``; numbers continue across sequences.
    ``n_frames`` is one more than the highest frame number among the sequence's depth and pose files."""
    scene = Path(scene_dir)
    if not scene.is_dir():
        raise InputError("scene_missing", f"{scene}: no such folder")
    if frames_per_fragment < 1:
        raise InputError("bad_parameter", f"frames per fragment must be >= 1, got {frames_per_fragment}")
    seqs = sorted(p for p in scene.iterdir() if p.is_dir() and p.name.startswith("seq-"))[:MAX_SEQUENCES]
    if not seqs:
        raise InputError("sequence_missing", f"{scene}: no seq-* folder with depth frames")
    plans, k = [], 0
    n = frames_per_fragment
    for seq in seqs:
        # frames 0 ... highest number (= the tool's file count when none is missing; a gap is then
        # reported as a missing frame instead of silently shifting the fragments)
        numbers = [int(m.group(1)) for p in seq.iterdir() if (m := FRAME_RE.match(p.name))]
        count = max(numbers) + 1 if numbers else 0
        for f0 in range(0, count - n, n):  # f0 <= count - 1 - n
            plans.append(FragmentPlan(k, seq, f0, f0 + n - 1))
            k += 1
    return plans


def settings_hash(params: FusionParams, frames_per_fragment: int) -> str:
    """A short hash of everything that decides a fragment's points besides its input frames."""
    blob = json.dumps({"recipe": RECIPE, "params": params.to_dict(), "frames_per_fragment": frames_per_fragment},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def is_done(out_dir: Path, plan: FragmentPlan, digest: str) -> bool:
    """Whether fragment ``plan`` is already written with these settings (its sidecar says so)."""
    meta = out_dir / f"cloud_bin_{plan.index}.fusion.json"
    if not (meta.is_file() and (out_dir / f"cloud_bin_{plan.index}.ply").is_file()
            and (out_dir / f"cloud_bin_{plan.index}.info.txt").is_file()):
        return False
    try:
        m = json.loads(meta.read_text())
    except ValueError:
        return False
    return (m.get("settings_hash") == digest and m.get("sequence") == plan.sequence.name
            and m.get("first_frame") == plan.first and m.get("last_frame") == plan.last)


def load_fragment_frames(plan: FragmentPlan, params: FusionParams) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The fragment's depth frames (metres), cam2base poses (the tool's float32 arithmetic) and the
    base pose (camera-to-world of its first frame, float64 as in the file)."""
    depths, poses, shape = [], [], None
    for f in plan.frames():
        stem = plan.sequence / f"frame-{f:06d}"
        d = read_depth(stem.with_name(stem.name + ".depth.png"), params, shape)
        shape = d.shape
        depths.append(d)
        poses.append(read_pose(stem.with_name(stem.name + ".pose.txt")))
    world = np.stack(poses)
    return depths, relative_poses(world, 0), world[0]


def fuse_scene(scene_dir: str | Path, out_dir: str | Path, params: FusionParams = FusionParams(),
               frames_per_fragment: int = 50, fragments: Sequence[int] | None = None, device: str = "cpu",
               progress: Callable[[str], None] | None = None) -> list[dict]:
    """Fuse a raw RGB-D scene into ``out_dir/cloud_bin_k.{ply,info.txt,fusion.json}``.

    ``fragments``: only these numbers (default all). A fragment already written with the same
    settings is skipped. Returns one dict per requested fragment (``index``, ``status``
    ``fused``/``skipped``, ``points``, ``seconds``). Bad input -> ``InputError`` naming the file."""
    params.check()
    _check_device(device)
    scene = Path(scene_dir)
    out = Path(out_dir)
    plans = plan_fragments(scene, frames_per_fragment)
    intrinsics = read_intrinsics(scene)
    if fragments is not None:
        by_index = {p.index: p for p in plans}
        missing = sorted(set(fragments) - set(by_index))
        if missing:
            raise InputError("fragment_out_of_range", f"{scene}: fragments {missing} do not exist "
                             f"(the scene has fragments 0-{len(plans) - 1} at {frames_per_fragment} frames each)")
        plans = [by_index[k] for k in sorted(set(fragments))]
    digest = settings_hash(params, frames_per_fragment)
    todo = [p for p in plans if not is_done(out, p, digest)]
    for plan in todo:  # cheap checks first: a missing frame or bad pose fails before any fusing
        for f in plan.frames():
            stem = plan.sequence / f"frame-{f:06d}"
            depth = stem.with_name(stem.name + ".depth.png")
            if not depth.is_file():
                raise InputError("frame_missing", f"{depth}: no such file")
            read_pose(stem.with_name(stem.name + ".pose.txt"))
    report = []
    for plan in plans:
        if is_done(out, plan, digest):
            meta = json.loads((out / f"cloud_bin_{plan.index}.fusion.json").read_text())
            report.append({"index": plan.index, "status": "skipped", "points": meta.get("points"), "seconds": 0.0})
            if progress:
                progress(f"cloud_bin_{plan.index}: already fused with these settings, skipped")
            continue
        t0 = time.perf_counter()
        depths, cam2base, base_pose = load_fragment_frames(plan, params)
        t_read = time.perf_counter() - t0
        points = fuse_fragment(depths, cam2base, intrinsics, params, device)
        secs = time.perf_counter() - t0
        write_fragment(out, plan.index, points, scene=scene.name, sequence=plan.sequence.name,
                       first_frame=plan.first, last_frame=plan.last, base_pose=base_pose,
                       sidecar={"settings_hash": digest, "recipe": RECIPE, "params": params.to_dict(),
                                "frames_per_fragment": frames_per_fragment, "scene": scene.name,
                                "sequence": plan.sequence.name, "first_frame": plan.first, "last_frame": plan.last,
                                "device": device, "read_s": round(t_read, 3), "total_s": round(secs, 3)})
        report.append({"index": plan.index, "status": "fused", "points": int(len(points)), "seconds": secs})
        if progress:
            progress(f"cloud_bin_{plan.index}: {len(points)} points in {secs:.1f} s")
    return report
