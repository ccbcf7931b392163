"""The two stages of :func:`~mvdesc.inference.describe`, as a pair of functions over batches of
keypoints: ``render(a)`` draws the depth images of keypoints ``a .. a + batch_size`` and
``embed(images)`` turns them into descriptors. The default path's stages need no torch
(numpy cameras, the compiled culled renderer or its numpy twin, an engine's numpy entry); the
other paths' run the torch renderer module."""

from __future__ import annotations

import math
import time

import numpy as np

from ..config import ModelConfig
from ..render.culling import build_index, render_culled_np
from ..render.numpy_cameras import camera_matrices, eye_positions
from ..render.numpy_raster import render_points_np
from .options import DescribeStats
from .views import ViewInput


def compiled_stages(vi: ViewInput, cfg: ModelConfig, net, trig, df: float, batch_size: int, run_net,
                    st: DescribeStats, in_numpy: bool = False):
    """The default path's two stages, torch-free: ``render(a)`` -> (B, V, S, S) float32 depth
    images of keypoints ``a .. a + batch_size`` (numpy cameras, culled compiled renderer on every
    core, or with ``in_numpy`` the numpy renderer: the same images) and ``embed(images)`` -> (B, D)
    float32. ``trig``: the viewpoints' trigonometry (None: ``net``'s renderer computes it, as
    its own cameras do)."""
    rc = cfg.render
    t = net.renderer.viewpoint_trig() if trig is None else trig
    eye = eye_positions(t["rho"], t["sin_phi"], t["cos_phi"], t["sin_theta"], t["cos_theta"], df)
    tan_half_fov = math.tan(math.radians(rc.fov_deg) / 2.0)
    # the world disc radii as the torch renderer scales them (float32 times the float32 ratio)
    world_r = vi.radii.astype(np.float32) * np.float32(rc.radius_ratio)
    t1 = time.perf_counter()
    index = None if in_numpy else build_index(vi.points, world_r, dtype=np.float32)
    st.index_s += time.perf_counter() - t1

    def render(a: int) -> np.ndarray:
        b = min(a + batch_size, len(vi.centres))
        up = t["up"] if vi.ups is None else vi.ups[a:b]
        mvp = camera_matrices(vi.centres[a:b], vi.normals[a:b], eye, up, t["proj_mat"]).reshape(-1, 4, 4)
        if index is None:
            images = render_points_np(vi.points, world_r, mvp, rc.image_size, rc.znear, rc.zfar, tan_half_fov)
        else:
            images = render_culled_np(index, mvp, rc.image_size, rc.znear, rc.zfar, tan_half_fov)
        return images.reshape(b - a, rc.num_views, rc.image_size, rc.image_size)

    return render, run_net.embed


def torch_stages(vi: ViewInput, net, dev, df: float, batch_size: int, backend: str, run_net):
    """The other paths' stages (the reference path, the torch rasteriser, CUDA): the torch
    renderer module (whole cloud), then the engine."""
    import torch

    from ..engines import TorchEngine, inference_model

    renderer_net = run_net.net if isinstance(run_net, TorchEngine) else inference_model(net, torch.device("cpu"))
    render_dev = dev if isinstance(run_net, TorchEngine) else torch.device("cpu")
    points, radii_t, centres, normals = (torch.from_numpy(x).to(render_dev)
                                         for x in (vi.points, vi.radii, vi.centres, vi.normals))
    ups = None if vi.ups is None else torch.from_numpy(vi.ups).to(render_dev)

    def render(a: int):
        with torch.inference_mode():
            return renderer_net.render(points, radii_t, centres[a:a + batch_size], normals[a:a + batch_size],
                                       dist_factor=df, backend=backend,
                                       ups=None if ups is None else ups[a:a + batch_size])

    def embed(images) -> np.ndarray:
        return run_net(images).cpu().numpy()

    return render, embed
