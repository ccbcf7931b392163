"""Multi-view renderer with learnable viewpoints: hard z-buffer forward, soft backward."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ..config import RenderConfig
from .cameras import camera_matrices, perspective_matrix, project_points, spherical_to_local
from .culling import CloudIndex, build_index, render_culled
from .rasterize import rasterize, render_numba, resolve_backend
from .soft import SoftSettings, soft_rasterize, soft_vjp
from .soft_kernel import soft_vjp_numba
from .viewpoints import initial_viewpoints

FORWARD_ELEMENTS = 4_000_000  # images x points projected per step of the forward pass


@dataclass(frozen=True)
class _RasterArgs:
    soft: SoftSettings
    backend: str
    crop_centers: torch.Tensor | None = None  # (B, 3) keypoints, for SoftSettings.crop_radius
    index: CloudIndex | None = None


class HardSoftRasterize(torch.autograd.Function):
    """Forward: hard z-buffer depth images. Backward: the gradient of the soft images.

    ``mvp``: (M, 4, 4); ``points``: (N, 3); ``radii``: (N,) world radii -> (M, S, S).
    Only ``mvp`` receives a gradient (points and radii are data, not parameters). The backward
    is the compiled kernel (:func:`~mvdesc.render.soft_kernel.soft_vjp_numba`) where the
    forward backend resolves to ``numba``, else the torch reference
    (:func:`~mvdesc.render.soft.soft_vjp`); both compute the same function.
    """

    @staticmethod
    def forward(ctx, mvp, points, radii, args: _RasterArgs):  # type: ignore[override]
        cfg = args.soft
        s = cfg.image_size
        backend = resolve_backend(args.backend, mvp.device)
        if args.index is not None and backend == "numba":
            image = render_culled(args.index, mvp, s, cfg.znear, cfg.zfar, cfg.tan_half_fov)
        elif backend == "numba":
            image = render_numba(points, radii, mvp, s, cfg.znear, cfg.zfar, cfg.tan_half_fov)
        else:
            # Project a few images at a time: (M, N) temporaries of the whole cloud stay small.
            step = max(1, FORWARD_ELEMENTS // max(points.shape[0], 1))
            parts = []
            for a in range(0, mvp.shape[0], step):
                proj = project_points(points, radii, mvp[a:a + step], cfg.znear, cfg.zfar, cfg.tan_half_fov)
                parts.append(rasterize(proj, s, cfg.znear, cfg.zfar, backend=backend))
            image = torch.cat(parts, 0) if parts else mvp.new_zeros((0, s, s))
        ctx.save_for_backward(mvp, points, radii)
        ctx.args = args
        return image

    @staticmethod
    def backward(ctx, grad_image):  # type: ignore[override]
        mvp, points, radii = ctx.saved_tensors
        grad_mvp = None
        if ctx.needs_input_grad[0]:
            backend = resolve_backend(ctx.args.backend, mvp.device)
            vjp = soft_vjp_numba if backend == "numba" else soft_vjp
            grad_mvp = vjp(mvp, points, radii, grad_image, ctx.args.soft, ctx.args.crop_centers)
        return grad_mvp, None, None, None


class MultiViewRenderer(nn.Module):
    """Renders ``V`` depth images of a cloud around each keypoint.

    Parameters (``nn.Parameter`` for the ``learned`` rule, buffers otherwise): ``rho``,
    ``phi``, ``theta`` (V,) and ``up`` (3,); buffer ``proj_mat`` (4, 4). See
    :mod:`mvdesc.render.cameras` for every convention.
    """

    def __init__(self, cfg: RenderConfig):
        super().__init__()
        self.cfg = cfg
        rho, phi, theta = initial_viewpoints(cfg)
        up = torch.tensor(cfg.up, dtype=torch.float32)
        for name, value in (("rho", rho), ("phi", phi), ("theta", theta), ("up", up)):
            if cfg.viewpoints == "learned":
                self.register_parameter(name, nn.Parameter(value))
            else:
                self.register_buffer(name, value)
        self.register_buffer("proj_mat", perspective_matrix(cfg.fov_deg, cfg.znear, cfg.zfar))
        self.tan_half_fov = math.tan(math.radians(cfg.fov_deg) / 2.0)
        # (point, pixel) pairs held at once by the torch soft backward: bounds its memory
        self.soft_max_candidates = 4_000_000
        # Training-time crop of the soft backward (metres, None = whole cloud): the gradient then
        # comes from the points within this distance of each keypoint only; the forward images
        # (what the network sees) are unchanged. See benchmarks/soft_backward.py for its error.
        self.soft_crop_radius: float | None = None
        # Optional truncation of the soft weights (SoftSettings.truncate; None = exact)
        self.soft_truncate: float | None = None

    @property
    def num_views(self) -> int:
        return self.cfg.num_views

    def clamped_viewpoints(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(rho, phi, theta)`` clamped to their ranges, (V,) each."""
        c = self.cfg
        return (
            self.rho.clamp(*c.rho_range),
            self.phi.clamp(*c.phi_range),
            self.theta.clamp(*c.theta_range),
        )

    def viewpoint_trig(self) -> dict[str, np.ndarray]:
        """What the torch-free cameras (:mod:`mvdesc.render.numpy_cameras`) need of the
        viewpoints, as :meth:`camera_matrices` computes it: the clamped ``rho`` and the sines and
        cosines of the clamped ``phi`` and ``theta``, (V,) float32 each (torch's ``sin`` and
        ``cos`` are not numpy's, bit for bit), plus ``up`` (3,) and ``proj_mat`` (4, 4)."""
        with torch.no_grad():
            rho, phi, theta = self.clamped_viewpoints()
            out = {"rho": rho, "sin_phi": torch.sin(phi), "cos_phi": torch.cos(phi), "sin_theta": torch.sin(theta),
                   "cos_theta": torch.cos(theta), "up": self.up, "proj_mat": self.proj_mat}
            return {k: v.detach().to(torch.float32).cpu().numpy().copy() for k, v in out.items()}

    def camera_matrices(self, centers: torch.Tensor, normals: torch.Tensor, dist_factor: float = 1.0,
                        ups: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 3) keypoints and unit normals -> (B, V, 4, 4) MVP matrices. The frame's reference
        direction is the checkpoint's ``up``, or ``ups`` (B, 3), one per keypoint."""
        rho, phi, theta = self.clamped_viewpoints()
        eye_local = spherical_to_local(rho * dist_factor, phi, theta)
        dtype = centers.dtype
        up = self.up.to(dtype) if ups is None else ups.to(dtype)
        return camera_matrices(centers, normals.to(dtype), eye_local.to(dtype), up, self.proj_mat)

    def soft_settings(self) -> SoftSettings:
        c = self.cfg
        return SoftSettings(
            image_size=c.image_size, znear=c.znear, zfar=c.zfar, tan_half_fov=self.tan_half_fov,
            sigma=c.sigma, gamma=c.gamma, dist_ratio=c.dist_ratio, max_candidates=self.soft_max_candidates,
            crop_radius=self.soft_crop_radius, truncate=self.soft_truncate,
        )

    def forward(
        self,
        points: torch.Tensor,
        radii: torch.Tensor,
        centers: torch.Tensor,
        normals: torch.Tensor,
        dist_factor: float = 1.0,
        backend: str = "auto",
        index: CloudIndex | None = None,
        ups: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Depth images (B, V, S, S), metres, 0 = empty.

        ``points``: (N, 3) the whole cloud; ``radii``: (N,) world point radii in metres
        before the radius ratio; ``centers``, ``normals``: (B, 3) keypoints and their normals
        (facing the sensor); ``dist_factor`` scales every viewpoint distance. ``index``: a
        :class:`~mvdesc.render.culling.CloudIndex` of the same points and world disc radii
        (``radii * radius_ratio``) from :meth:`cloud_index`: the compiled CPU renderer then
        visits only the cells each view can show (the same images, bit for bit). ``ups``: (B, 3)
        each keypoint's own frame reference (:func:`~mvdesc.ops.frames.tangent_axes`) instead of
        the checkpoint's ``up``.
        """
        b = centers.shape[0]
        mvp = self.camera_matrices(centers, normals, dist_factor, ups).reshape(-1, 4, 4)
        world_r = radii.to(mvp.dtype) * self.cfg.radius_ratio
        crop = centers.detach() if self.soft_crop_radius is not None else None
        args = _RasterArgs(self.soft_settings(), backend, crop, index)
        images = HardSoftRasterize.apply(mvp, points.to(mvp.dtype), world_r, args)
        s = self.cfg.image_size
        return images.view(b, -1, s, s)

    def cloud_index(self, points: torch.Tensor, radii: torch.Tensor) -> CloudIndex:
        """The culling index of ``points`` (N, 3) with point radii ``radii`` (N,) metres (before
        the radius ratio), for :meth:`forward`'s ``index``."""
        world_r = radii.to(torch.float32) * self.cfg.radius_ratio
        return build_index(points, world_r, dtype=np.float32)

    def render_soft(
        self, points: torch.Tensor, radii: torch.Tensor, centers: torch.Tensor, normals: torch.Tensor,
        dist_factor: float = 1.0,
    ) -> torch.Tensor:
        """The soft images (B, V, S, S) the backward pass differentiates (plain autograd)."""
        b = centers.shape[0]
        mvp = self.camera_matrices(centers, normals, dist_factor).reshape(-1, 4, 4)
        c = self.cfg
        proj = project_points(points.to(mvp.dtype), radii.to(mvp.dtype) * c.radius_ratio, mvp,
                              c.znear, c.zfar, self.tan_half_fov)
        return soft_rasterize(proj, self.soft_settings()).view(b, -1, c.image_size, c.image_size)
