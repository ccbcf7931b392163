"""Exact culling for the compiled renderer: a uniform grid over the cloud.

Each view visits only the grid cells whose bounding box can reach its frustum, nearest cells
first, and skips a cell whose every disc is hidden behind what is already drawn (a cell-level
z test against a coarse tile maximum of the z-buffer). Both tests are conservative (float64,
with a margin far above float32 rounding), and the per-point arithmetic is
:func:`~mvdesc.render.rasterize.render_numba`'s, operation for operation: since a pixel holds
the minimum NDC z of the discs covering it, the visiting order cannot change it, and the
images are bit-identical to the whole-cloud renderer (``tests/render/test_culling.py``).

Speed (the cells' points are what costs): a visited cell's points are projected in one
branch-free loop over coordinate columns (``CloudIndex.xyz``), which the compiler turns into
SIMD lanes (IEEE division and comparisons, no fused multiply-add: the same values as the
scalar code); each small disc then tests only the pixel centres within its radius plus a
margin (:func:`disc_span`; the coverage test alone decides, as everywhere), a disc under
:data:`~mvdesc.render.constants.QUAD_DISC` pixels (nearly every disc of a 32-pixel view) only the
2 x 2 pixel centres around it, the only ones within its radius (:func:`~mvdesc.render.compiled._splat_quad`),
and the coarse tiles a cell may have lowered are marked once per cell from the union of its
discs' windows. Each z-buffer becomes its depth image inside the kernel (the operations of
:func:`~mvdesc.render.zbuffer.zbuffer_to_depth`).

Kept points (doc section 2): ``|clip_w| >= 1e-5`` and all of ``ndc_x, ndc_y, ndc_z`` in
``[0, 1]``, i.e. inside the six clip planes ``w +- x >= 0``, ``w +- y >= 0``, ``w +- z >= 0``;
``ndc_z`` in ``[0, 1]`` is the depth range ``[near, far]`` (0.1 to 6 m for the published model).
A cell is skipped when, for either sign of ``w``, one plane excludes its whole box.

Shapes: ``N`` points, ``C`` non-empty cells, ``M`` images.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from .. import _native, _numba
from .zbuffer import pixel_centres_np, render_consts, zbuffer_to_depth

TARGET_POINTS_PER_CELL = 256


@dataclass(frozen=True)
class CloudIndex:
    """Points sorted by grid cell. ``points`` (N, 3) and ``radii`` (N,) in cell order, in the
    renderer's dtype; cell ``c`` holds ``points[start[c]:start[c + 1]]``, its tight bounding
    box is ``lo[c]``..``hi[c]`` (C, 3) float64 and its largest radius ``rmax[c]`` (C,) float64
    (metres, the world disc radius the renderer draws). ``order`` (N,) maps back to the input.
    ``xyz`` (3, N): the same points as coordinate columns (C-contiguous, for the renderer's SIMD
    projection; ``points`` is a view of it)."""

    points: np.ndarray
    radii: np.ndarray
    start: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    rmax: np.ndarray
    order: np.ndarray
    xyz: np.ndarray

    @property
    def num_cells(self) -> int:
        return int(self.lo.shape[0])


def _numpy(x) -> np.ndarray:
    """A torch tensor's values (on the host) or the array itself; torch is never imported here."""
    return x.detach().cpu().numpy() if hasattr(x, "detach") else x


def build_index(points, radii, dtype=np.float32,
                cell_size: float | None = None) -> CloudIndex:
    """Grid index of ``points`` (N, 3) metres with world disc radii ``radii`` (N,) metres
    (numpy arrays or torch tensors).

    ``cell_size`` (metres) defaults to a size giving about :data:`TARGET_POINTS_PER_CELL` points
    per non-empty cell of a surface-like cloud (at least 1/64 of the largest extent).
    """
    pts = np.ascontiguousarray(_numpy(points), dtype=dtype)
    rad = np.ascontiguousarray(_numpy(radii), dtype=dtype)
    n = pts.shape[0]
    if n == 0:
        z = np.zeros((0, 3))
        return CloudIndex(pts, rad, np.zeros(1, np.int64), z, z, np.zeros(0), np.zeros(0, np.int64), pts.T)
    lo = pts.min(axis=0).astype(np.float64)
    ext = pts.max(axis=0).astype(np.float64) - lo
    if cell_size is None:
        # surface-like clouds: area ~ extent^2, so ~sqrt(n / target) cells along the largest side
        per_side = max(1.0, min(64.0, math.sqrt(n / TARGET_POINTS_PER_CELL)))
        cell_size = max(float(ext.max()) / per_side, 1e-6)
    dims = np.maximum(np.floor(ext / cell_size).astype(np.int64) + 1, 1)
    ijk = np.minimum(((pts - lo) / cell_size).astype(np.int64), dims - 1)
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    order = np.argsort(key, kind="stable")
    key_sorted = key[order]
    first = np.flatnonzero(np.r_[True, key_sorted[1:] != key_sorted[:-1]])
    sp = pts[order]
    sr = rad[order]
    start = np.r_[first, n].astype(np.int64)
    cell_lo = np.minimum.reduceat(sp, first, axis=0).astype(np.float64)
    cell_hi = np.maximum.reduceat(sp, first, axis=0).astype(np.float64)
    rmax = np.maximum.reduceat(sr, first).astype(np.float64)
    xyz = np.ascontiguousarray(sp.T)  # one copy of the points: ``points`` is its (N, 3) view
    return CloudIndex(xyz.T, np.ascontiguousarray(sr), start, cell_lo, cell_hi, rmax, order, xyz)


def kernels_loaded() -> bool:
    """Whether the compiled renderer is ready in this process without a one-time set-up: the
    ahead-of-time kernels (:mod:`mvdesc._native`, loaded in about a millisecond), or numba's
    once it has loaded its kernel. Answered without importing numba."""
    if _native.available():
        return True
    compiled = sys.modules.get("mvdesc.render.compiled")
    return compiled is not None and bool(compiled._render_culled_kernel.signatures)


def render_culled_np(index: CloudIndex, mvp: np.ndarray, image_size: int, znear: float, zfar: float,
                     tan_half_fov: float, stats: dict | None = None) -> np.ndarray:
    """The culled compiled renderer on numpy arrays: ``mvp`` (M, 4, 4) in the index's dtype ->
    depth images (M, S, S) metres, 0 = empty: :func:`~mvdesc.render.rasterize.render_numba`'s
    images, bit for bit, visiting only the cells that can show. ``stats`` (optional dict)
    receives ``cells_in_frustum`` and ``cells_drawn`` (M,) and ``cells`` (C). Every image is drawn
    by one thread, so the images do not depend on their number. The kernel: :mod:`mvdesc._native`'s
    for float32 where built, else numba's."""
    mats = np.ascontiguousarray(mvp)
    np_dtype = mats.dtype
    if index.points.dtype != np_dtype:
        raise ValueError(f"index built for {index.points.dtype}, renderer runs in {np_dtype}")
    consts = render_consts(znear, zfar, tan_half_fov, np_dtype)
    centres = pixel_centres_np(image_size, np_dtype)
    visited = np.zeros((mats.shape[0], 2), dtype=np.int64)
    if index.num_cells:
        # the kernel converts each z-buffer to its depth image (zbuffer_to_depth's operations)
        zbuf = np.ones((mats.shape[0], image_size, image_size), dtype=np_dtype)
        images = np.empty_like(zbuf)
        xs, ys, zs = index.xyz
        _render_kernel(np_dtype)(xs, ys, zs, index.radii, index.start, index.lo, index.hi, index.rmax, mats, consts,
                                 centres, zbuf, images, visited)
    else:
        images = zbuffer_to_depth(np.ones((mats.shape[0], image_size, image_size), dtype=np_dtype), znear, zfar)
    if stats is not None:
        stats["cells_in_frustum"] = visited[:, 0]
        stats["cells_drawn"] = visited[:, 1]
        stats["cells"] = index.num_cells
    return images


def _render_kernel(dtype):
    """The culled renderer's kernel for ``dtype``: the ahead-of-time one (float32) where built, else numba's."""
    if dtype == np.float32 and _native.available():
        return _native.render_culled
    if not _numba.available():  # pragma: no cover
        raise RuntimeError(f"numba is not importable here ({_numba.error()}); use backend='torch'")
    from .compiled import _render_culled_kernel

    return _render_culled_kernel


def render_culled(index: CloudIndex, mvp, image_size: int, znear: float, zfar: float,
                  tan_half_fov: float, stats: dict | None = None):
    """:func:`render_culled_np` for a torch ``mvp`` (M, 4, 4): the depth images (M, S, S) as a
    tensor on ``mvp``'s device."""
    import torch

    images = render_culled_np(index, mvp.detach().cpu().contiguous().numpy(), image_size, znear, zfar,
                              tan_half_fov, stats)
    return torch.from_numpy(images).to(mvp.device)
