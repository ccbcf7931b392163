"""Differentiable multi-view point renderer: cameras, rasterisers, soft backward.

The names below are imported on first use, so that the torch-free modules of this package
(:mod:`~mvdesc.render.zbuffer`, :mod:`~mvdesc.render.culling`, :mod:`~mvdesc.render.numpy_raster`,
:mod:`~mvdesc.render.numpy_cameras`) can be imported without torch.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "ProjectedPoints": "cameras", "camera_matrices": "cameras", "perspective_matrix": "cameras",
    "project_points": "cameras", "rasterize_numba": "rasterize",
    "rasterize_reference": "rasterize", "rasterize_torch": "rasterize", "HardSoftRasterize": "renderer",
    "MultiViewRenderer": "renderer", "SoftSettings": "soft", "soft_rasterize": "soft", "soft_vjp": "soft",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
