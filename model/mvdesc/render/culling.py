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
margin (:func:`disc_span`; the coverage test alone decides, as everywhere), and the coarse
tiles a cell may have lowered are marked once per cell from the union of its discs' windows.

Kept points (doc section 2): ``|clip_w| >= 1e-5`` and all of ``ndc_x, ndc_y, ndc_z`` in
``[0, 1]``, i.e. inside the six clip planes ``w +- x >= 0``, ``w +- y >= 0``, ``w +- z >= 0``;
``ndc_z`` in ``[0, 1]`` is the depth range ``[near, far]`` (0.1 to 6 m for the published model).
A cell is skipped when, for either sign of ``w``, one plane excludes its whole box.

Shapes: ``N`` points, ``C`` non-empty cells, ``M`` images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .cameras import RADIUS_EPS, W_EPS
from .rasterize import _zbuf_to_image, numba, pixel_centres

# Safety margins of the conservative cell tests (the point tests run in float32).
PLANE_MARGIN = 1e-4  # relative to the magnitude of the clip coordinate
Z_MARGIN = 1e-5  # NDC z
SCREEN_MARGIN = 1e-4  # NDC x, y
TILE = 8  # pixels per side of the coarse z-maximum tiles
TARGET_POINTS_PER_CELL = 256
SPAN_MARGIN = 1e-3  # pixels: disc_span's margin, far above float32 rounding of the coverage test
CHUNK = 256  # points projected at a time (bounded buffers whatever a cell holds)
SMALL_DISC = 2.0  # pixels: discs up to this screen radius test their span; larger ones their rows' chords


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


def build_index(points: torch.Tensor | np.ndarray, radii: torch.Tensor | np.ndarray, dtype=np.float32,
                cell_size: float | None = None) -> CloudIndex:
    """Grid index of ``points`` (N, 3) metres with world disc radii ``radii`` (N,) metres.

    ``cell_size`` (metres) defaults to a size giving about 256 points per non-empty cell of a
    surface-like cloud (at least 1/64 of the largest extent).
    """
    pts = np.ascontiguousarray(points.detach().cpu().numpy() if isinstance(points, torch.Tensor) else points, dtype=dtype)
    rad = np.ascontiguousarray(radii.detach().cpu().numpy() if isinstance(radii, torch.Tensor) else radii, dtype=dtype)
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


if numba is not None:
    from .rasterize import _splat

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

    @numba.njit(parallel=True, cache=True, nogil=True, error_model="numpy")
    def _render_culled_kernel(xs, ys, zs, radii, start, clo, chi, crmax, mvp, consts, centres, zbuf,
                              visited):  # pragma: no cover - compiled
        zero, eps_r, c1, c2, c3, tanh = consts[0], consts[5], consts[6], consts[7], consts[8], consts[9]
        m_count = mvp.shape[0]
        n_cells = clo.shape[0]
        s = centres.shape[0]
        nt = (s + TILE - 1) // TILE
        f_near = np.float64(c1) / np.float64(c2 + c3)  # depth at ndc z = 0 (the near plane)
        sm1 = zero + (s - 1)
        small = zero + SMALL_DISC
        margin = zero + SPAN_MARGIN
        for m in numba.prange(m_count):
            zb = zbuf[m]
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
                    for i in range(b1 - b0):
                        rn = ro[i]
                        if not rn >= zero:
                            continue
                        xn = xo[i]
                        yn = yo[i]
                        zn = zo[i]
                        if rn * sm1 <= small:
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
            visited[m, 0] = count
            visited[m, 1] = drawn


def render_culled(index: CloudIndex, mvp: torch.Tensor, image_size: int, znear: float, zfar: float,
                  tan_half_fov: float, stats: dict | None = None) -> torch.Tensor:
    """:func:`~mvdesc.render.rasterize.render_numba` over a :class:`CloudIndex`: the same
    depth images (M, S, S), bit for bit, visiting only the cells that can show.
    ``stats`` (optional dict) receives ``cells_in_frustum`` and ``cells_drawn`` (M,) and
    ``cells`` (C)."""
    if numba is None:  # pragma: no cover
        raise RuntimeError("numba is not importable here; use the whole-cloud renderer (backend='torch')")
    dtype = mvp.dtype
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    if index.points.dtype != np_dtype:
        raise ValueError(f"index built for {index.points.dtype}, renderer runs in {np_dtype}")
    mats = mvp.detach().cpu().contiguous().numpy()
    consts = np.array([0.0, 1.0, 0.5, 2.0, W_EPS, RADIUS_EPS, 2.0 * znear * zfar, zfar + znear, zfar - znear,
                       tan_half_fov], dtype=np.float64).astype(np_dtype)
    centres = pixel_centres(image_size, dtype).numpy()
    zbuf = np.ones((mats.shape[0], image_size, image_size), dtype=np_dtype)
    visited = np.zeros((mats.shape[0], 2), dtype=np.int64)
    if index.num_cells:
        xs, ys, zs = index.xyz
        _render_culled_kernel(xs, ys, zs, index.radii, index.start, index.lo, index.hi, index.rmax, mats, consts,
                              centres, zbuf, visited)
    if stats is not None:
        stats["cells_in_frustum"] = visited[:, 0]
        stats["cells_drawn"] = visited[:, 1]
        stats["cells"] = index.num_cells
    return _zbuf_to_image(torch.from_numpy(zbuf), znear, zfar).to(mvp.device)
