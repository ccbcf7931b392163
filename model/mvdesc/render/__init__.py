"""Differentiable multi-view point renderer: cameras, rasterisers, soft backward."""

from .cameras import ProjectedPoints, camera_matrices, perspective_matrix, project_points
from .rasterize import rasterize, rasterize_numba, rasterize_reference, rasterize_torch
from .renderer import HardSoftRasterize, MultiViewRenderer
from .soft import SoftSettings, soft_rasterize, soft_vjp

__all__ = [
    "HardSoftRasterize", "MultiViewRenderer", "ProjectedPoints", "SoftSettings", "camera_matrices",
    "perspective_matrix", "project_points", "rasterize", "rasterize_numba", "rasterize_reference",
    "rasterize_torch", "soft_rasterize", "soft_vjp",
]
