"""Hard z-buffer rasterisation of point discs (the forward pass; doc section 2).

Input: :class:`~mvdesc.render.cameras.ProjectedPoints` with fields of shape (M, N).
Output: depth images (M, S, S), same dtype as the input, holding for every pixel the linear
depth (metres) of the covering disc with the smallest NDC z, and 0 where no disc covers it.

A pixel is covered by a point when ``dx*dx + dy*dy <= r*r`` (NDC units, evaluated in the
input dtype) with ``dx, dy`` the offsets from the point to the pixel centre. As in the
published renderer, the z-buffer starts at 1 and a point wins only with a strictly smaller
z, so a point exactly on the far plane draws nothing. The depth is a function of the
winning z alone, so ties cannot change the image.

Three implementations produce the same pixels:

* :func:`rasterize_reference` -- per point, tests every pixel of the image. Slow and
  obviously correct; the tests hold the others to it.
* :func:`rasterize_torch` -- vectorised candidate windows + ``scatter_reduce``; any device.
* :func:`rasterize_numba` -- compiled CPU kernel, parallel over images.

:func:`render_numba` fuses the projection (the same operations as
:func:`~mvdesc.render.cameras.project_points`, in the same order and dtype) with the numba
z-buffer, so the (M, N) arrays of the whole cloud are never built; the tests hold it to
``rasterize_reference(project_points(...))`` pixel for pixel.
"""

from __future__ import annotations

import numpy as np
import torch

from .. import _numba
from .cameras import ProjectedPoints, ndc_to_depth
from .zbuffer import BACKENDS, pixel_centres_np, render_consts, resolve_backend, zbuffer_to_depth  # noqa: F401

try:  # numba is a dependency; keep a clear fallback if its import breaks on a platform
    numba = _numba.get()
    _NUMBA_ERROR: str | None = None
except ImportError as exc:  # pragma: no cover - exercised only where numba is broken
    numba = None
    _NUMBA_ERROR = str(exc)


def pixel_centres(image_size: int, dtype: torch.dtype, device: torch.device | str = "cpu") -> torch.Tensor:
    """Pixel centre coordinates ``px / (S - 1)`` in NDC units, (S,) (:func:`~mvdesc.render.zbuffer.pixel_centres_np`)."""
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    return torch.from_numpy(pixel_centres_np(image_size, np_dtype)).to(device=device)


def rasterize_reference(proj: ProjectedPoints, image_size: int, znear: float, zfar: float) -> torch.Tensor:
    """Slow reference: every valid point is tested against every pixel of its image."""
    m_count, n_count = proj.shape
    s = image_size
    dtype = proj.x.dtype
    centres = pixel_centres(s, dtype).numpy()
    cx = np.broadcast_to(centres[None, :], (s, s))  # [py, px] -> px centre
    cy = np.broadcast_to(centres[:, None], (s, s))  # [py, px] -> py centre
    x, y, z = (t.detach().cpu().numpy() for t in (proj.x, proj.y, proj.z))
    r = proj.radius.detach().cpu().numpy()
    valid = proj.valid.cpu().numpy()
    zbuf = np.ones((m_count, s, s), dtype=x.dtype)
    for m in range(m_count):
        for n in range(n_count):
            if not valid[m, n]:
                continue
            dx = x[m, n] - cx
            dy = y[m, n] - cy
            covered = dx * dx + dy * dy <= r[m, n] * r[m, n]
            wins = covered & (z[m, n] < zbuf[m])
            zbuf[m][wins] = z[m, n]
    return torch.from_numpy(zbuffer_to_depth(zbuf, znear, zfar)).to(proj.x.device)


def _zbuf_to_image(zbuf_bottom_up: torch.Tensor, znear: float, zfar: float) -> torch.Tensor:
    """(M, S[py], S[px]) z-buffer tensor on any device, 1 = empty -> (M, S, S) depth image, row
    S-1-py (:func:`~mvdesc.render.zbuffer.zbuffer_to_depth` for a host array)."""
    hit = zbuf_bottom_up < 1
    depth = torch.where(hit, ndc_to_depth(zbuf_bottom_up, znear, zfar), torch.zeros_like(zbuf_bottom_up))
    return torch.flip(depth, dims=(1,))


def window_candidates(
    x: torch.Tensor, y: torch.Tensor, reach: torch.Tensor, image_size: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Expand 1-D point arrays into the pixels of their candidate windows.

    Window of a point at ``(x, y)`` reaching ``reach`` (NDC): ``px`` from
    ``max(floor((x - reach) S), 0)`` to ``min(ceil((x + reach) S), S - 1)``, same for ``py``
    (a superset of the pixels within ``reach``). Returns ``(entry, px, py)``, int64 tensors of
    one length: the index of the point in the inputs and a pixel of its window.
    """
    s = image_size
    px0 = torch.floor((x - reach) * s).clamp(min=0).long()
    px1 = torch.ceil((x + reach) * s).clamp(max=s - 1).long()
    py0 = torch.floor((y - reach) * s).clamp(min=0).long()
    py1 = torch.ceil((y + reach) * s).clamp(max=s - 1).long()
    wx = (px1 - px0 + 1).clamp(min=0)
    wy = (py1 - py0 + 1).clamp(min=0)
    count = wx * wy
    entry = torch.repeat_interleave(torch.arange(x.numel(), device=x.device), count)
    start = torch.cumsum(count, 0) - count
    local = torch.arange(entry.numel(), device=x.device) - start[entry]
    wy_e = wy[entry]
    px = px0[entry] + torch.div(local, wy_e, rounding_mode="floor")
    py = py0[entry] + local % wy_e
    return entry, px, py


def window_size_estimate(reach: torch.Tensor, image_size: int) -> torch.Tensor:
    """Upper bound on the number of pixels in a point's candidate window."""
    return (2 * reach * image_size + 2).clamp(max=image_size) ** 2


def _chunks_by_budget(weights: torch.Tensor, budget: int) -> list[tuple[int, int]]:
    """Split ``range(len(weights))`` into contiguous pieces whose weight sums stay near ``budget``."""
    n = weights.numel()
    if n == 0:
        return []
    csum = torch.cumsum(weights.double(), 0)
    total = float(csum[-1])
    if total <= budget:
        return [(0, n)]
    bounds = torch.searchsorted(csum, torch.arange(budget, total, budget, dtype=torch.float64, device=csum.device))
    edges = [0] + sorted({int(b) + 1 for b in bounds.tolist() if 0 < int(b) + 1 < n}) + [n]
    return list(zip(edges[:-1], edges[1:]))


def rasterize_torch(
    proj: ProjectedPoints, image_size: int, znear: float, zfar: float, max_candidates: int = 8_000_000
) -> torch.Tensor:
    """Vectorised rasteriser (CPU or CUDA); ``max_candidates`` bounds the memory per step."""
    m_count, _ = proj.shape
    s = image_size
    dtype = proj.x.dtype
    dev = proj.x.device
    centres = pixel_centres(s, dtype, dev)
    m_idx, n_idx = proj.valid.nonzero(as_tuple=True)
    x = proj.x[m_idx, n_idx]
    y = proj.y[m_idx, n_idx]
    z = proj.z[m_idx, n_idx]
    r = proj.radius[m_idx, n_idx]
    zbuf = torch.ones(m_count * s * s, dtype=dtype, device=dev)
    for a, b in _chunks_by_budget(window_size_estimate(r, s), max_candidates):
        entry, px, py = window_candidates(x[a:b], y[a:b], r[a:b], s)
        entry = entry + a
        dx = x[entry] - centres[px]
        dy = y[entry] - centres[py]
        rr = r[entry]
        keep = dx * dx + dy * dy <= rr * rr
        entry, px, py = entry[keep], px[keep], py[keep]
        key = (m_idx[entry] * s + py) * s + px
        zbuf.scatter_reduce_(0, key, z[entry], reduce="amin", include_self=True)
    return _zbuf_to_image(zbuf.view(m_count, s, s), znear, zfar)


if numba is not None:
    from .compiled import _splat

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _zbuffer_kernel(x, y, z, r, valid, centres, zbuf):  # pragma: no cover - compiled
        m_count, n_count = x.shape
        for m in numba.prange(m_count):
            zb = zbuf[m]
            for n in range(n_count):
                if valid[m, n]:
                    _splat(zb, x[m, n], y[m, n], z[m, n], r[m, n], centres)


if numba is not None:

    @numba.njit(inline="always", cache=True, nogil=True)
    def _project_splat(zb, a, pts, radii, n, consts, centres):  # pragma: no cover - compiled
        """Project point ``n`` with MVP ``a`` and z-test its disc into ``zb``, exactly as
        :func:`~mvdesc.render.cameras.project_points` + the rasterisers do. Returns the disc's
        NDC radius (-1 when the point is not drawn) and its NDC centre."""
        zero, one, half, two, eps_w, eps_r, c1, c2, c3, tanh = (
            consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7], consts[8], consts[9])
        rw = radii[n]
        if not rw >= eps_r:
            return -one, zero, zero
        px_ = pts[n, 0]
        py_ = pts[n, 1]
        pz_ = pts[n, 2]
        cw = ((a[3, 0] * px_ + a[3, 1] * py_) + a[3, 2] * pz_) + a[3, 3]
        if not abs(cw) >= eps_w:
            return -one, zero, zero
        cx = ((a[0, 0] * px_ + a[0, 1] * py_) + a[0, 2] * pz_) + a[0, 3]
        xn = (cx / cw + one) * half
        if not (xn >= zero and xn <= one):
            return -one, zero, zero
        cy = ((a[1, 0] * px_ + a[1, 1] * py_) + a[1, 2] * pz_) + a[1, 3]
        yn = (cy / cw + one) * half
        if not (yn >= zero and yn <= one):
            return -one, zero, zero
        cz = ((a[2, 0] * px_ + a[2, 1] * py_) + a[2, 2] * pz_) + a[2, 3]
        zn = (cz / cw + one) * half
        if not (zn >= zero and zn <= one):
            return -one, zero, zero
        depth = c1 / (c2 - (two * zn - one) * c3)
        rn = rw / (tanh * depth)
        _splat(zb, xn, yn, zn, rn, centres)
        return rn, xn, yn

    @numba.njit(parallel=True, cache=True, nogil=True)
    def _render_kernel(pts, radii, mvp, consts, centres, zbuf):  # pragma: no cover - compiled
        m_count = mvp.shape[0]
        n_count = pts.shape[0]
        for m in numba.prange(m_count):
            zb = zbuf[m]
            a = mvp[m]
            for n in range(n_count):
                _project_splat(zb, a, pts, radii, n, consts, centres)


def render_numba(
    points: torch.Tensor, radii: torch.Tensor, mvp: torch.Tensor, image_size: int, znear: float, zfar: float,
    tan_half_fov: float,
) -> torch.Tensor:
    """Project and rasterise in one compiled CPU pass. ``points`` (N, 3), ``radii`` (N,) world
    disc radii, ``mvp`` (M, 4, 4) -> depth images (M, S, S) in ``mvp``'s dtype."""
    if numba is None:  # pragma: no cover
        raise RuntimeError(f"numba is not importable here ({_NUMBA_ERROR}); use backend='torch'")
    dtype = mvp.dtype
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    pts = points.detach().to(dtype).cpu().contiguous().numpy()
    rad = radii.detach().to(dtype).cpu().contiguous().numpy()
    mats = mvp.detach().cpu().contiguous().numpy()
    consts = render_consts(znear, zfar, tan_half_fov, np_dtype)
    centres = pixel_centres(image_size, dtype).numpy()
    zbuf = np.ones((mats.shape[0], image_size, image_size), dtype=np_dtype)
    _render_kernel(pts, rad, mats, consts, centres, zbuf)
    return torch.from_numpy(zbuffer_to_depth(zbuf, znear, zfar)).to(mvp.device)


def rasterize_numba(proj: ProjectedPoints, image_size: int, znear: float, zfar: float) -> torch.Tensor:
    """Compiled CPU rasteriser (parallel over images)."""
    if numba is None:  # pragma: no cover
        raise RuntimeError(f"numba is not importable here ({_NUMBA_ERROR}); use backend='torch'")
    m_count, _ = proj.shape
    dtype = proj.x.dtype
    arrays = [t.detach().cpu().contiguous().numpy() for t in (proj.x, proj.y, proj.z, proj.radius)]
    valid = proj.valid.cpu().contiguous().numpy()
    centres = pixel_centres(image_size, dtype).numpy()
    zbuf = np.ones((m_count, image_size, image_size), dtype=arrays[0].dtype)
    _zbuffer_kernel(*arrays, valid, centres, zbuf)
    return torch.from_numpy(zbuffer_to_depth(zbuf, znear, zfar)).to(proj.x.device)


def rasterize(
    proj: ProjectedPoints, image_size: int, znear: float, zfar: float, backend: str = "auto"
) -> torch.Tensor:
    """Dispatch to one of the rasterisers (see :func:`resolve_backend`)."""
    backend = resolve_backend(backend, proj.x.device)
    if backend == "numba":
        return rasterize_numba(proj, image_size, znear, zfar)
    if backend == "torch":
        return rasterize_torch(proj, image_size, znear, zfar)
    return rasterize_reference(proj, image_size, znear, zfar)
