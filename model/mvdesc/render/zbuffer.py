"""The z-buffer renderers' shared pieces, in numpy (neither torch nor numba): the rasteriser
backends, pixel centres, the projection's constants and the z-buffer -> depth image conversion.

:mod:`mvdesc.render.rasterize` (torch tensors in and out), :mod:`mvdesc.render.culling` and
:mod:`mvdesc.render.numpy_raster` (numpy, used by the torch-free inference path) build on them;
the compiled kernels are in :mod:`mvdesc.render.compiled`. Conventions: doc section 2 and
:mod:`mvdesc.render.cameras`.
"""

from __future__ import annotations

import warnings

import numpy as np

from .. import _numba

BACKENDS = ("auto", "numba", "torch", "reference")


def resolve_backend(backend: str, device=None) -> str:
    """``auto`` -> ``numba`` on the CPU (``device`` None, ``"cpu"`` or a CPU ``torch.device``)
    when numba imports, the torch kernel elsewhere."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend != "auto":
        return backend
    on_cpu = device is None or getattr(device, "type", device) == "cpu"
    if on_cpu and _numba.available():
        return "numba"
    if on_cpu:
        warnings.warn(f"numba unavailable ({_numba.error()}); using the slower torch rasteriser", stacklevel=3)
    return "torch"


def pixel_centres_np(image_size: int, dtype=np.float32) -> np.ndarray:
    """Pixel centre coordinates ``px / (S - 1)`` in NDC units, (S,): computed in float64, then rounded."""
    return (np.arange(image_size, dtype=np.float64) / (image_size - 1)).astype(dtype)


def render_consts(znear: float, zfar: float, tan_half_fov: float, dtype=np.float32) -> np.ndarray:
    """The constants the compiled projection uses, rounded to ``dtype`` first (as
    :func:`~mvdesc.render.cameras.project_points` rounds them): 0, 1, 1/2, 2, the two skip
    thresholds, ``2 n f``, ``f + n``, ``f - n`` and ``tan(fov / 2)``."""
    from .constants import RADIUS_EPS, W_EPS

    return np.array([0.0, 1.0, 0.5, 2.0, W_EPS, RADIUS_EPS, 2.0 * znear * zfar, zfar + znear, zfar - znear,
                     tan_half_fov], dtype=np.float64).astype(dtype)


def zbuffer_to_depth(zbuf: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """(M, S[py], S[px]) bottom-up z-buffer (1 = empty) -> (M, S, S) depth images in metres (0 =
    empty), row ``S-1-py``: :func:`~mvdesc.render.cameras.ndc_to_depth`'s operations in the
    z-buffer's dtype."""
    dt = zbuf.dtype.type
    one = dt(1.0)
    depth = dt(2.0 * znear * zfar) / (dt(zfar + znear) - (dt(2.0) * zbuf - one) * dt(zfar - znear))
    return np.ascontiguousarray(np.where(zbuf < one, depth, dt(0.0))[:, ::-1, :])
