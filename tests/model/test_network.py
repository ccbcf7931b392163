"""Network: rotations, fusion modules, unit descriptors, viewpoint rules, triplet loss."""

from __future__ import annotations

import math

import pytest
import torch

from mvdesc.config import ModelConfig, NetConfig, RenderConfig
from mvdesc.losses import batch_hard_triplet_loss, pairwise_distances
from mvdesc.network import MVDescModel, augment_rotations
from mvdesc.render.viewpoints import hemisphere_directions, initial_viewpoints, k_medoids


def images(b=2, v=8, s=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(b, v, s, s, generator=g) * 2.0
    x[x < 0.6] = 0  # background
    return x


def test_rotation_augmentation_layout():
    x = images(1, 8)
    y = augment_rotations(x, 4)
    assert y.shape == (1, 32, 1, 64, 64)
    for r in range(4):
        for k in (0, 5):
            assert torch.equal(y[0, r * 8 + k, 0], torch.rot90(x[0, k], r, dims=(0, 1)))


def test_soft_pooling_is_invariant_to_view_permutation():
    torch.manual_seed(0)
    model = MVDescModel(ModelConfig()).eval()
    feats = torch.relu(torch.randn(2, 32, 128, 8, 8))
    perm = torch.randperm(32)
    with torch.no_grad():
        a = model.embed(model.fusion(feats)).flatten(1)
        b = model.embed(model.fusion(feats[:, perm])).flatten(1)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(a[0], a[1])  # not a constant function


@pytest.mark.parametrize("fusion", ["soft", "max", "mean", "fuseption", "netvlad"])
def test_every_fusion_gives_unit_descriptors_and_trains(fusion):
    torch.manual_seed(0)
    cfg = ModelConfig(net=NetConfig(fusion=fusion, desc_dim=16))
    model = MVDescModel(cfg)
    x = images(3, 8)
    d = model.embed_views(x)
    assert d.shape == (3, 16)
    torch.testing.assert_close(d.norm(dim=1), torch.ones(3), rtol=1e-5, atol=1e-5)
    d.sum().backward()
    assert all(p.grad is not None for n, p in model.named_parameters() if not n.startswith("renderer."))


@pytest.mark.parametrize("fusion", ["max", "mean", "netvlad"])
def test_symmetric_fusions_are_permutation_invariant(fusion):
    torch.manual_seed(1)
    model = MVDescModel(ModelConfig(net=NetConfig(fusion=fusion))).eval()
    feats = torch.relu(torch.randn(2, 32, 128, 8, 8))
    perm = torch.randperm(32)
    with torch.no_grad():
        torch.testing.assert_close(model.fusion(feats), model.fusion(feats[:, perm]), rtol=1e-5, atol=1e-5)


def test_descriptors_of_full_model_are_unit_length(scene):
    torch.manual_seed(0)
    model = MVDescModel(ModelConfig()).eval()
    pts = torch.from_numpy(scene[::4])
    idx = torch.tensor([5, 500, 1500])
    normals = torch.tensor([[0.0, 0.0, -1.0]]).repeat(3, 1)
    with torch.no_grad():
        d = model(pts, torch.full((len(pts),), 0.025), pts[idx], normals)
    assert d.shape == (3, 32) and d.dtype == torch.float32
    torch.testing.assert_close(d.norm(dim=1), torch.ones(3))


def test_viewpoint_rules():
    rho, phi, theta = initial_viewpoints(RenderConfig(viewpoints="orbit"))
    assert torch.allclose(rho, torch.full((8,), 0.3)) and torch.allclose(phi, torch.full((8,), math.pi / 6))
    torch.testing.assert_close(theta, torch.arange(8) * (math.pi / 4))
    # learned and random: same seeded draw inside the ranges
    a = initial_viewpoints(RenderConfig(viewpoints="learned", init_seed=3))
    b = initial_viewpoints(RenderConfig(viewpoints="random", init_seed=3))
    for x, y in zip(a, b):
        assert torch.equal(x, y)
    assert ((a[0] >= 0.3) & (a[0] <= 1.0)).all() and ((a[1] >= 0) & (a[1] <= math.pi / 2)).all()
    # clustered (LMVCNN): 3 medoid directions x distances 0.3/0.6/0.9
    rho, phi, theta = initial_viewpoints(RenderConfig(viewpoints="clustered", num_views=9))
    torch.testing.assert_close(rho, torch.tensor([0.3, 0.6, 0.9] * 3))
    dirs = torch.stack([torch.sin(phi) * torch.cos(theta), torch.sin(phi) * torch.sin(theta), torch.cos(phi)], 1)[::3]
    assert (dirs[:, 2] > 0).all()
    assert (dirs @ dirs.T - torch.eye(3)).max() < 0.95  # three distinct directions
    with pytest.raises(ValueError, match="multiple of 3"):
        RenderConfig(viewpoints="clustered", num_views=8)


def test_k_medoids_returns_cluster_centres():
    dirs = hemisphere_directions(150)
    assert dirs.shape == (150, 3) and (dirs[:, 2] > 0).all()
    torch.testing.assert_close(dirs.norm(dim=1), torch.ones(150, dtype=torch.float64))
    med = k_medoids(dirs, 3)
    assert len(set(med.tolist())) == 3
    # each medoid minimises the total distance to its own cluster
    dist = 1 - dirs @ dirs.T
    assign = dist[:, med].argmin(1)
    for c in range(3):
        members = (assign == c).nonzero().flatten()
        costs = dist[members][:, members].sum(1)
        assert costs.min() == pytest.approx(float(dist[med[c]][members].sum()))


def test_batch_hard_loss_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    a = torch.nn.functional.normalize(torch.randn(6, 8, generator=g), dim=1)
    b = torch.nn.functional.normalize(a + 0.3 * torch.randn(6, 8, generator=g), dim=1)
    loss = batch_hard_triplet_loss(a, b)
    expect = 0.0
    for i in range(6):
        pos = (a[i] - b[i]).norm()
        neg = min(float((a[i] - b[j]).norm()) for j in range(6) if j != i)
        expect += max(0.0, float(1.0 + pos - neg))
    assert loss.item() == pytest.approx(expect / 6, rel=1e-5)
    torch.testing.assert_close(pairwise_distances(a, b), torch.cdist(a, b), rtol=1e-3, atol=1e-3)
    # identical rows: distances clamp at sqrt(1e-6), never NaN gradients
    x = a.clone().requires_grad_(True)
    batch_hard_triplet_loss(x, x.detach().clone()).backward()
    assert torch.isfinite(x.grad).all()
