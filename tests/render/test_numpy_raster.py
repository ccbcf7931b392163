"""The numpy renderer draws the compiled renderer's images, bit for bit (mvdesc.render.numpy_raster)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvdesc.config import RenderConfig
from mvdesc.render import MultiViewRenderer
from mvdesc.render.culling import build_index, render_culled_np
from mvdesc.render.numpy_raster import render_points_np
from mvdesc.render.rasterize import render_numba

ZN, ZF = 0.1, 6.0


def _views(seed: int, dtype=torch.float32):
    """A wavy surface with a close bump (large discs), cameras around a few of its points."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-1, 1, 90)
    u, v = np.meshgrid(g, g)
    pts = np.stack([u.ravel(), v.ravel(), 1.5 + 0.1 * np.sin(3 * u.ravel()) * np.cos(2 * v.ravel())], 1)
    pts = np.concatenate([pts, rng.normal([0, 0, 1.3], 0.02, (300, 3))])
    radii = rng.uniform(0.004, 0.03, len(pts))
    radii[:50] = 0.0  # not drawn
    r = MultiViewRenderer(RenderConfig(init_seed=seed)).to(dtype)
    kp = rng.choice(len(pts), 6, replace=False)
    normals = torch.nn.functional.normalize(torch.tensor(rng.normal(size=(6, 3)) * [0.2, 0.2, 1.0] - [0, 0, 1.0]), dim=1)
    with torch.no_grad():
        mvp = r.camera_matrices(torch.tensor(pts[kp], dtype=dtype), normals.to(dtype), 1.0).reshape(-1, 4, 4)
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    return pts.astype(np_dtype), (radii * r.cfg.radius_ratio).astype(np_dtype), mvp, r


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("seed", [0, 1])
def test_numpy_images_equal_the_compiled_ones(seed, dtype):
    pts, radii, mvp, r = _views(seed, dtype)
    s = r.cfg.image_size
    got = render_points_np(pts, radii, mvp.numpy(), s, ZN, ZF, r.tan_half_fov)
    whole = render_numba(torch.from_numpy(pts), torch.from_numpy(radii), mvp, s, ZN, ZF, r.tan_half_fov).numpy()
    culled = render_culled_np(build_index(pts, radii, dtype=pts.dtype), mvp.numpy(), s, ZN, ZF, r.tan_half_fov)
    assert got.dtype == pts.dtype and (got > 0).mean() > 0.2
    np.testing.assert_array_equal(got, whole)
    np.testing.assert_array_equal(got, culled)


def test_small_pieces_give_the_same_images(monkeypatch):
    from mvdesc.render import numpy_raster

    pts, radii, mvp, r = _views(2)
    ref = render_points_np(pts, radii, mvp.numpy(), 32, ZN, ZF, r.tan_half_fov)
    monkeypatch.setattr(numpy_raster, "CANDIDATES", 500)
    np.testing.assert_array_equal(render_points_np(pts, radii, mvp.numpy(), 32, ZN, ZF, r.tan_half_fov), ref)
    empty = render_points_np(pts[:0], radii[:0], mvp.numpy(), 32, ZN, ZF, r.tan_half_fov)
    assert empty.shape == (len(mvp), 32, 32) and not empty.any()
