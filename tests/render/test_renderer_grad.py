"""Hard forward, soft backward: the renderer's gradient is the soft image's gradient."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from mvdesc.config import RenderConfig
from mvdesc.losses import viewpoint_range_loss
from mvdesc.render import MultiViewRenderer
from mvdesc.render.soft import soft_vjp
from mvdesc.render.soft_kernel import soft_vjp_numba

PARAMS = ("rho", "phi", "theta", "up")
# Central differences with h = 1e-6 in float64 agree with the analytic gradient to ~1e-8
# (relative to the largest component); we require 1e-5.
FD_STEP = 1e-6
FD_RTOL = 1e-5


def bumpy_patch(n: int, seed: int = 0) -> torch.Tensor:
    """Points on a smooth bumpy patch around the origin (normal +z), metres, float64."""
    g = np.random.default_rng(seed)
    xy = g.uniform(-0.12, 0.12, (n, 2))
    z = 0.03 * np.sin(10 * xy[:, 0]) * np.cos(8 * xy[:, 1])
    return torch.tensor(np.c_[xy, z], dtype=torch.float64)


def fd_renderer() -> MultiViewRenderer:
    r = MultiViewRenderer(RenderConfig(num_views=3)).double()
    with torch.no_grad():
        r.rho.copy_(torch.tensor([0.6, 0.7, 0.8]))
        r.phi.copy_(torch.tensor([0.3, 0.6, 0.9]))
        r.theta.copy_(torch.tensor([0.5, 2.5, 4.5]))
        r.up.copy_(torch.tensor([0.1, -1.0, 0.2]))
    return r


def test_gradients_match_finite_differences_of_soft_image():
    r = fd_renderer()
    pts = bumpy_patch(400)
    radii = torch.full((len(pts),), 0.05, dtype=torch.float64)
    c = torch.zeros(1, 3, dtype=torch.float64)
    n = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    w = torch.randn(1, 3, 64, 64, dtype=torch.float64, generator=torch.Generator().manual_seed(0))

    hard = r(pts, radii, c, n)
    assert 0.05 < (hard > 0).double().mean() < 0.95
    (hard * w).sum().backward()
    analytic = {k: getattr(r, k).grad.clone() for k in PARAMS}

    def soft_loss() -> float:
        with torch.no_grad():
            return float((r.render_soft(pts, radii, c, n) * w).sum())

    for k in PARAMS:
        p = getattr(r, k)
        fd = torch.zeros_like(p)
        for i in range(p.numel()):
            with torch.no_grad():
                p[i] += FD_STEP
                plus = soft_loss()
                p[i] -= 2 * FD_STEP
                minus = soft_loss()
                p[i] += FD_STEP
            fd[i] = (plus - minus) / (2 * FD_STEP)
        assert fd.abs().max() > 1.0, k  # a real signal, not a flat function
        err = (analytic[k] - fd).abs().max() / fd.abs().max()
        assert err < FD_RTOL, f"{k}: analytic {analytic[k].tolist()} vs fd {fd.tolist()} (rel {err:.2e})"


@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_chunked_backward_equals_plain_autograd(backend):
    """Both soft backwards (torch point chunks; the compiled kernel) equal plain autograd
    through the soft image."""
    r = fd_renderer()
    pts = bumpy_patch(300, seed=1)
    radii = torch.full((len(pts),), 0.04, dtype=torch.float64)
    c = torch.zeros(2, 3, dtype=torch.float64)
    n = torch.nn.functional.normalize(torch.tensor([[0.0, 0.0, 1.0], [0.2, 0.1, 1.0]], dtype=torch.float64), dim=1)
    w = torch.randn(2, 3, 64, 64, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    (r.render_soft(pts, radii, c, n) * w).sum().backward()
    plain = {k: getattr(r, k).grad.clone() for k in PARAMS}
    r.zero_grad()
    r.soft_max_candidates = 20_000  # forces many point chunks and candidate sub-chunks
    (r(pts, radii, c, n, backend=backend) * w).sum().backward()
    for k in PARAMS:
        torch.testing.assert_close(getattr(r, k).grad, plain[k], rtol=1e-9, atol=1e-9)


def mixed_scene(dtype: torch.dtype, n: int = 600):
    """A patch with small and large discs (the large ones take the kernel's per-pixel exp path),
    two keypoints, a random incoming gradient."""
    pts = bumpy_patch(n, seed=2).to(dtype)
    g = torch.Generator().manual_seed(3)
    radii = torch.where(torch.rand(n, generator=g) < 0.1, 0.3, 0.03).to(dtype)  # world radii
    c = torch.tensor([[0.0, 0.0, 0.0], [0.05, -0.03, 0.01]], dtype=dtype)
    nrm = torch.nn.functional.normalize(torch.tensor([[0.0, 0.0, 1.0], [0.3, -0.2, 1.0]], dtype=dtype), dim=1)
    r = fd_renderer().to(dtype)
    with torch.no_grad():
        mvp = r.camera_matrices(c, nrm).reshape(-1, 4, 4)
    w = torch.randn(mvp.shape[0], 64, 64, dtype=dtype, generator=g)
    return r, pts, radii * r.cfg.radius_ratio, c, mvp, w


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-11), (torch.float32, 1e-4)])
def test_compiled_soft_backward_matches_torch_reference(dtype, tol):
    """Same VJP w.r.t. the MVP matrices, large discs included; float32: the reference's own
    float32 rounding (the kernel's soft arithmetic is float64) bounds the agreement."""
    r, pts, world_r, _, mvp, w = mixed_scene(dtype)
    cfg = r.soft_settings()
    big = world_r / (r.tan_half_fov * 0.5)  # screen radius at 0.5 m
    assert (big * cfg.dist_ratio / cfg.sigma).max() ** 2 > 600, "the per-pixel exp path must be exercised"
    ref = soft_vjp(mvp, pts, world_r, w, cfg)
    fast = soft_vjp_numba(mvp, pts, world_r, w, cfg)
    assert fast.dtype == dtype and ref.abs().max() > 1.0
    assert ((fast - ref).abs().max() / ref.abs().max()) < tol
    if dtype == torch.float32:  # the kernel is closer to the float64 truth than the float32 reference
        truth = soft_vjp(mvp.double(), pts.double(), world_r.double(), w.double(), cfg)
        assert (fast.double() - truth).abs().max() <= (ref.double() - truth).abs().max()


def test_compiled_soft_backward_without_visible_points_is_zero():
    r, pts, world_r, _, mvp, w = mixed_scene(torch.float64)
    cfg = r.soft_settings()
    far = pts + torch.tensor([0.0, 0.0, -50.0], dtype=torch.float64)  # behind the far plane
    assert soft_vjp_numba(mvp, far, world_r, w, cfg).abs().max() == 0
    assert soft_vjp_numba(mvp[:0], pts, world_r, w[:0], cfg).shape == (0, 4, 4)


def test_backward_crop_matches_reference_and_is_exact_when_everything_is_inside():
    r, pts, world_r, c, mvp, w = mixed_scene(torch.float64)
    cfg = r.soft_settings()
    whole = soft_vjp_numba(mvp, pts, world_r, w, cfg)
    wide = dataclasses.replace(cfg, crop_radius=10.0)
    assert torch.equal(soft_vjp_numba(mvp, pts, world_r, w, wide, c), whole)
    tight = dataclasses.replace(cfg, crop_radius=0.06)
    fast = soft_vjp_numba(mvp, pts, world_r, w, tight, c)
    ref = soft_vjp(mvp, pts, world_r, w, tight, c)
    assert (fast - ref).abs().max() / ref.abs().max() < 1e-11
    assert (fast - whole).abs().max() > 1e-3 * whole.abs().max()  # the crop does change it
    with pytest.raises(ValueError, match="crop_centers"):
        soft_vjp_numba(mvp, pts, world_r, w, tight)


def test_truncated_backward_matches_truncated_reference():
    r, pts, world_r, _, mvp, w = mixed_scene(torch.float64)
    cfg = r.soft_settings()
    whole = soft_vjp_numba(mvp, pts, world_r, w, cfg)
    assert torch.equal(soft_vjp_numba(mvp, pts, world_r, w, dataclasses.replace(cfg, truncate=1e4)), whole)
    cut = dataclasses.replace(cfg, truncate=2.0)
    fast = soft_vjp_numba(mvp, pts, world_r, w, cut)
    ref = soft_vjp(mvp, pts, world_r, w, cut)
    assert (fast - ref).abs().max() / ref.abs().max() < 1e-11
    assert (fast - whole).abs().max() > 1e-3 * whole.abs().max()


def test_gradients_reach_every_viewpoint_parameter():
    """Default renderer (8 learned views), float32, compiled backward: every rho, phi, theta and
    up component gets a finite non-zero gradient."""
    r = MultiViewRenderer(RenderConfig())
    pts = bumpy_patch(3000, seed=4).float() * 3
    radii = torch.full((len(pts),), 0.025)
    c = pts[:2].clone()
    n = torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]])
    img = r(pts, radii, c, n)
    assert (img > 0).any(dim=(2, 3)).all()  # every view sees the patch
    w = torch.randn(img.shape, generator=torch.Generator().manual_seed(5))
    (img * w).sum().backward()
    for k in PARAMS:
        grad = getattr(r, k).grad
        assert grad is not None and torch.isfinite(grad).all() and (grad != 0).all(), (k, grad)


def test_optimisation_moves_viewpoints_toward_target():
    """A few Adam steps on the hard image's MSE to a target view bring the view back."""
    g = np.random.default_rng(0)
    xy = g.uniform(-0.3, 0.3, (1000, 2))
    z = 0.3 * xy[:, 0] + 0.12 * np.exp(-((xy[:, 0] - 0.1) ** 2 + (xy[:, 1] + 0.05) ** 2) / 0.005)
    pts = torch.tensor(np.c_[xy, z], dtype=torch.float32)
    radii = torch.full((len(pts),), 0.04)
    c, n = torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 1.0]])
    goal = torch.tensor([0.6, 0.6, 2.0])
    start = goal + torch.tensor([-0.1, 0.2, 0.3])
    target_r, r = MultiViewRenderer(RenderConfig(num_views=1)), MultiViewRenderer(RenderConfig(num_views=1))
    with torch.no_grad():
        for i, k in enumerate(("rho", "phi", "theta")):
            getattr(target_r, k).fill_(goal[i])
            getattr(r, k).fill_(start[i])
        r.up.copy_(target_r.up)
        target = target_r(pts, radii, c, n)
    params = [r.rho, r.phi, r.theta]
    opt = torch.optim.Adam(params, lr=0.02)
    losses = []
    for _ in range(25):
        opt.zero_grad()
        loss = ((r(pts, radii, c, n) - target) ** 2).mean() + viewpoint_range_loss(r)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    now = torch.cat([p.detach() for p in params])
    assert (now - goal).norm() < 0.3 * (start - goal).norm(), now
    assert losses[-1] < 0.25 * losses[0], losses


def test_range_loss_zero_inside_positive_outside():
    r = MultiViewRenderer(RenderConfig())
    assert viewpoint_range_loss(r).item() == 0.0
    with torch.no_grad():
        r.rho[0] = 1.5  # 0.5 above the range; mean over 8 views
        r.phi[1] = -0.8
    loss = viewpoint_range_loss(r)
    assert loss.item() == pytest.approx(0.5 / 8 + 0.8 / 8, rel=1e-5)
    loss.backward()
    assert r.rho.grad[0] > 0 and r.phi.grad[1] < 0 and r.theta.grad.abs().sum() == 0


def test_fixed_viewpoint_rules_have_no_parameters():
    for rule in ("random", "orbit"):
        r = MultiViewRenderer(RenderConfig(viewpoints=rule))
        assert list(r.parameters()) == []
    r = MultiViewRenderer(RenderConfig(viewpoints="clustered", num_views=9))
    assert list(r.parameters()) == [] and r.rho.shape == (9,)
