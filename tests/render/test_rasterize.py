"""The fast rasterisers must equal the slow per-point reference pixel for pixel."""

from __future__ import annotations

import math

import pytest
import torch

from mvdesc.config import RenderConfig
from mvdesc.render import MultiViewRenderer, project_points
from mvdesc.render.cameras import ProjectedPoints, ndc_to_depth
from mvdesc.render.rasterize import rasterize, rasterize_numba, rasterize_reference, rasterize_torch, render_numba

ZN, ZF, S = 0.1, 6.0, 64


def random_projection(seed: int, m: int, n: int, dtype=torch.float32) -> ProjectedPoints:
    """Projected points with many overlaps, discs from sub-pixel to a quarter image, points on
    the image border and a share of invalid entries."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(m, n, generator=g, dtype=torch.float64)
    y = torch.rand(m, n, generator=g, dtype=torch.float64)
    x[:, :5] = torch.tensor([0.0, 1.0, 0.5, 1 / 63, 62 / 63], dtype=torch.float64)
    y[:, :5] = torch.tensor([0.0, 1.0, 10 / 63, 0.5, 1.0], dtype=torch.float64)
    z = torch.rand(m, n, generator=g, dtype=torch.float64) * 0.999
    z[:, 5:15] = z[:, 5:6]  # equal z: ties cannot change the image
    r = torch.exp(torch.empty(m, n, dtype=torch.float64).uniform_(math.log(0.002), math.log(0.25), generator=g))
    valid = torch.rand(m, n, generator=g) > 0.2
    cast = lambda t: t.to(dtype)  # noqa: E731
    z = cast(z)
    return ProjectedPoints(cast(x), cast(y), z, ndc_to_depth(z, ZN, ZF), cast(r), valid)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fast_rasterisers_equal_reference(seed, dtype):
    proj = random_projection(seed, m=3, n=300, dtype=dtype)
    ref = rasterize_reference(proj, S, ZN, ZF)
    assert ref.dtype == dtype and ref.shape == (3, S, S)
    assert (ref > 0).float().mean() > 0.3  # the test draws something
    assert torch.equal(rasterize_numba(proj, S, ZN, ZF), ref)
    assert torch.equal(rasterize_torch(proj, S, ZN, ZF), ref)
    # a small candidate budget forces many chunks through the same path
    assert torch.equal(rasterize_torch(proj, S, ZN, ZF, max_candidates=5000), ref)


def test_reference_semantics():
    """One disc: pixels within the radius of its centre hold its depth; nearer z wins;
    py = 0 is the bottom image row; z = 1 (far plane) draws nothing."""
    c = 20 / 63
    x = torch.tensor([[c, c, 0.9]])
    y = torch.tensor([[0.0, 0.0, 0.9]])
    z = torch.tensor([[0.6, 0.3, 1.0]])
    r = torch.tensor([[1.5 / 63, 0.5 / 63, 0.2]])
    proj = ProjectedPoints(x, y, z, ndc_to_depth(z, ZN, ZF), r, torch.ones(1, 3, dtype=torch.bool))
    img = rasterize_reference(proj, S, ZN, ZF)[0]
    d_far, d_near = ndc_to_depth(torch.tensor([0.6, 0.3]), ZN, ZF)
    assert img[S - 1, 20] == d_near  # centre pixel: nearer disc
    assert img[S - 1, 21] == d_far  # one pixel right: only the big disc reaches it
    assert img[S - 2, 20] == d_far
    assert img[S - 1, 22] == 0  # 2 px > 1.5 px radius
    assert img[S - 3, 20] == 0
    assert (img > 0).sum() == 6  # 1.5 px disc at the bottom border: 2 rows (5 + 1 pixels)
    assert torch.equal(rasterize_numba(proj, S, ZN, ZF)[0], img)


@pytest.mark.parametrize("seed", [0, 1])
def test_rendered_views_equal_reference(seed, scene):
    """End to end through the cameras: a real scene seen from 8 learned-rule viewpoints."""
    torch.manual_seed(seed)
    renderer = MultiViewRenderer(RenderConfig(init_seed=seed))
    pts = torch.from_numpy(scene[:: 7])
    idx = torch.tensor([100, 2000])
    normals = torch.nn.functional.normalize(torch.randn(2, 3) * 0.2 + torch.tensor([0.0, 0.0, -1.0]), dim=1)
    radii = torch.full((pts.shape[0],), 0.025 * renderer.cfg.radius_ratio)
    mvp = renderer.camera_matrices(pts[idx], normals).reshape(-1, 4, 4).detach()
    proj = project_points(pts, radii, mvp, ZN, ZF, math.tan(math.radians(30)))
    ref = rasterize_reference(proj, S, ZN, ZF)
    assert (ref > 0).any()
    for backend in ("numba", "torch"):
        assert torch.equal(rasterize(proj, S, ZN, ZF, backend=backend), ref), backend


def test_empty_inputs():
    proj = random_projection(0, m=2, n=10)
    proj.valid[:] = False
    for backend in ("numba", "torch", "reference"):
        assert torch.count_nonzero(rasterize(proj, S, ZN, ZF, backend=backend)) == 0


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        rasterize(random_projection(0, 1, 20), S, ZN, ZF, backend="opengl")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_torch_rasteriser_on_cuda():
    proj = random_projection(3, m=3, n=500)
    ref = rasterize_reference(proj, S, ZN, ZF)
    cuda = ProjectedPoints(*(getattr(proj, f).cuda() for f in ("x", "y", "z", "depth", "radius", "valid")))
    assert torch.equal(rasterize(cuda, S, ZN, ZF).cpu(), ref)


def test_renderer_output_is_finite_depth(scene):
    renderer = MultiViewRenderer(RenderConfig())
    pts = torch.from_numpy(scene[::5])
    img = renderer(pts, torch.full((len(pts),), 0.025), pts[[10]], torch.tensor([[0.0, 0.0, -1.0]]))
    assert img.shape == (1, 8, S, S)
    assert torch.isfinite(img).all() and (img >= 0).all()
    hit = img[img > 0]
    assert hit.numel() > 0 and hit.min() >= ZN and hit.max() <= ZF


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fused_numba_renderer_equals_reference(seed, dtype, scene):
    """The fused projection + z-buffer kernel produces the bits of project_points followed by
    the slow reference rasteriser, on a real scene from random keypoints and viewpoints."""
    g = torch.Generator().manual_seed(seed)
    renderer = MultiViewRenderer(RenderConfig(init_seed=seed)).to(dtype)
    pts = torch.from_numpy(scene[seed::9]).to(dtype)
    idx = torch.randint(0, len(pts), (2,), generator=g)
    normals = torch.nn.functional.normalize(torch.randn(2, 3, generator=g, dtype=dtype) * 0.3
                                            + torch.tensor([0.0, 0.0, -1.0], dtype=dtype), dim=1)
    radii = torch.exp(torch.empty(len(pts), dtype=dtype).uniform_(math.log(0.004), math.log(0.03), generator=g))
    radii[::50] = 0.0  # radius-0 points (per-point radii with no neighbours) draw nothing
    mvp = renderer.camera_matrices(pts[idx], normals).reshape(-1, 4, 4).detach()
    tan = math.tan(math.radians(30))
    ref = rasterize_reference(project_points(pts, radii, mvp, ZN, ZF, tan), S, ZN, ZF)
    fused = render_numba(pts, radii, mvp, S, ZN, ZF, tan)
    assert (ref > 0).float().mean() > 0.05
    assert fused.dtype == dtype and torch.equal(fused, ref)
