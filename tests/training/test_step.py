"""One training step: the losses, gradients reaching every viewpoint parameter, bf16 autocast,
renderer-only differentiation of the views, a step that lowers the loss, the renderer's
backward-only crop, and every ablation config taking a step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from trainingdata import ROOT, raises_code, tiny, tiny_overrides, write_training_scenes

from mvdesc.network import MVDescModel
from mvdesc.training import TrainConfig, load_config
from mvdesc.training.pairs import FragmentStore, load_training_data
from mvdesc.training.schedule import loss_at
from mvdesc.training.setup import make_optimizers
from mvdesc.training.step import batch_loss, make_batch, render_views


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    return write_training_scenes(tmp_path_factory.mktemp("train-data"))


def test_info_nce_has_no_collapsed_minimum_and_warmup_switches_losses():
    from mvdesc.losses import batch_hard_triplet_loss, descriptor_loss, info_nce_loss

    g = torch.Generator().manual_seed(0)
    a = torch.nn.functional.normalize(torch.randn(16, 32, generator=g), dim=1)
    collapsed = a[:1].expand(16, 32)
    # batch-hard: the collapsed embedding sits at loss = margin, below a random embedding's loss
    assert float(batch_hard_triplet_loss(collapsed, collapsed)) == pytest.approx(1.0, abs=1e-3)
    # info_nce: collapse gives log(n), and a perfect embedding (p = a) is far lower
    assert float(info_nce_loss(collapsed, collapsed)) == pytest.approx(np.log(16), abs=1e-5)
    assert float(info_nce_loss(a, a, 0.1)) < 0.1 * np.log(16)
    # the value by hand: row-wise and column-wise cross-entropy of cos / t
    p = torch.nn.functional.normalize(a + 0.3 * torch.randn(16, 32, generator=g), dim=1)
    logits = (a @ p.T) / 0.2
    by_hand = -0.5 * (logits.log_softmax(1).diagonal().mean() + logits.log_softmax(0).diagonal().mean())
    assert float(info_nce_loss(a, p, 0.2)) == pytest.approx(float(by_hand), rel=1e-5)
    assert float(descriptor_loss("info_nce", a, p, 1.0, 0.2)) == pytest.approx(float(by_hand), rel=1e-5)
    with pytest.raises(ValueError):
        descriptor_loss("arcface", a, p, 1.0, 0.2)
    cfg = load_config(None, ["warmup_loss=info_nce", "warmup_steps=5"])
    assert [loss_at(s, cfg) for s in (0, 4, 5, 100)] == ["info_nce"] * 2 + ["batch_hard"] * 2
    assert loss_at(0, TrainConfig()) == "batch_hard"
    for bad in (["loss=arcface"], ["temperature=0"], ["warmup_steps=-1"]):
        with raises_code("bad_config"):
            load_config(None, bad)


def _setup(data_root, tmp_path, **extra):
    cfg = tiny(**extra)
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    store = FragmentStore(tmp_path / "cache")
    torch.manual_seed(0)
    model = MVDescModel(cfg.model).train()
    batch = make_batch(data, store, data.train[0], cfg, np.random.default_rng(0))
    return cfg, model, batch


def test_gradients_reach_every_viewpoint_parameter(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path, range_weight=0.0)
    loss, _ = batch_loss(model, batch, cfg, "cpu")
    loss.backward()
    r = model.renderer
    for name in ("rho", "phi", "theta"):
        g = getattr(r, name).grad
        assert g is not None and torch.all(torch.isfinite(g)) and torch.all(g != 0), (name, g)
    assert torch.linalg.norm(r.up.grad) > 0
    assert all(p.grad is not None and torch.any(p.grad != 0) for n, p in model.named_parameters() if "renderer" not in n)


def test_bf16_autocast_step_is_close_to_fp32(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    fp32, _ = batch_loss(model, batch, cfg, "cpu")
    bf16, _ = batch_loss(model, batch, load_config(None, tiny_overrides(precision="bf16")), "cpu")
    bf16.backward()
    assert abs(float(bf16.detach()) - float(fp32.detach())) < 0.05
    assert all(torch.all(torch.isfinite(p.grad)) for p in model.parameters() if p.grad is not None)
    assert model.renderer.theta.grad is not None


def test_only_renderer_steps_differentiate_the_views(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    loss, stats = batch_loss(model, batch, cfg, "cpu", renderer_grad=False)
    loss.backward()
    assert all(p.grad is None for p in model.renderer.parameters()) and stats["range"] == 0.0
    assert model.cnn.layer1.conv.weight.grad is not None


@pytest.mark.parametrize("loss_name", ["batch_hard", "info_nce"])
def test_one_step_lowers_the_loss_on_a_fixed_batch(loss_name, data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    opts = make_optimizers(model, cfg)
    before, _ = batch_loss(model, batch, cfg, "cpu", loss_name=loss_name)
    before.backward()
    for opt in opts.values():
        opt.step()
    with torch.no_grad():
        after, _ = batch_loss(model, batch, cfg, "cpu", loss_name=loss_name)
    assert float(after) < float(before.detach()) - 1e-3


def test_crop_setting_reaches_the_renderers_backward_only(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    grads, images = {}, {}
    for radius in (0.0, 50.0, 0.2):
        model.zero_grad(set_to_none=True)
        c = load_config(None, tiny_overrides(val_scenes=["scene-c"], crop_radius=radius))
        img = render_views(model, batch.frag_i, batch.rows[:, 0], c, "cpu")
        (img * torch.linspace(0, 1, img.numel()).view_as(img)).sum().backward()
        grads[radius] = model.renderer.theta.grad.clone()
        images[radius] = img.detach()
    assert torch.equal(images[0.0], images[0.2]) and torch.equal(images[0.0], images[50.0])  # forward unchanged
    assert torch.allclose(grads[0.0], grads[50.0], rtol=1e-5, atol=1e-9)  # a crop holding everything: the same gradient
    assert not torch.allclose(grads[0.0], grads[0.2], rtol=1e-3)


@pytest.mark.parametrize("name", ["random", "orbit", "clustered", "max", "mean", "fuseption", "netvlad"])
def test_ablation_configs_build_and_take_a_step(name, data_root, tmp_path):
    path = ROOT / "configs" / f"ablation-{name}.toml"
    cfg = load_config(path, ["model.render.image_size=16", "point_pairs=4", "min_separation=0.05", "val_scenes=[\"scene-c\"]"])
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    store = FragmentStore(tmp_path / "cache")
    model = MVDescModel(cfg.model).train()
    opts = make_optimizers(model, cfg)
    assert ("renderer" in opts) == (cfg.model.render.viewpoints == "learned")
    before = {k: v.clone() for k, v in model.state_dict().items()}
    loss, _ = batch_loss(model, make_batch(data, store, data.train[0], cfg, np.random.default_rng(0)), cfg, "cpu")
    loss.backward()
    for opt in opts.values():
        opt.step()
    assert torch.isfinite(loss)
    changed = [k for k, v in model.state_dict().items() if not torch.equal(v, before[k])]
    assert any(k.startswith("fusion.") for k in changed) or cfg.model.net.fusion in ("max", "mean")
    assert any(k.startswith("cnn.") for k in changed)


def _teacher_of(cfg, seed: int, **net) -> MVDescModel:
    from dataclasses import replace

    torch.manual_seed(seed)
    return MVDescModel(replace(cfg.model, net=replace(cfg.model.net, **net))).eval()


def test_a_teacher_adds_its_distillation_term_and_reaches_only_the_student(data_root, tmp_path):
    from mvdesc.losses import distill_loss
    from mvdesc.training.step import embed, teacher_descriptors

    cfg, model, batch = _setup(data_root, tmp_path, teacher_weight=0.5)
    plain, plain_stats = batch_loss(model, batch, cfg, "cpu", renderer_grad=False)
    # a teacher equal to the student: cos 1 and the same similarities, so the term is zero
    twin = _teacher_of(cfg, 0)
    twin.load_state_dict(model.state_dict())
    same, same_stats = batch_loss(model, batch, cfg, "cpu", renderer_grad=False, teacher=twin)
    assert same_stats["teacher_cos"] == pytest.approx(1.0, abs=1e-5) and same_stats["distill"] == pytest.approx(0.0, abs=1e-5)
    assert float(same.detach()) == pytest.approx(float(plain.detach()), abs=1e-5)
    # another teacher, with one in-plane rotation fewer than the student: the term by hand
    other = _teacher_of(cfg, 7, num_rotations=1)
    loss, stats = batch_loss(model, batch, cfg, "cpu", renderer_grad=False, teacher=other)
    images = torch.cat([render_views(model, f, batch.rows[:, k], cfg, "cpu", a)
                        for k, (f, a) in enumerate(((batch.frag_i, batch.aug_i), (batch.frag_j, batch.aug_j)))])
    with torch.no_grad():
        target = torch.nn.functional.normalize(other.embed_views(images), dim=1)
        by_hand, _ = distill_loss(embed(model, images, cfg, "cpu"), target, cfg.teacher_temperature, cfg.teacher_relational)
    assert torch.allclose(teacher_descriptors(other, model, batch, images, cfg, "cpu"), target)
    assert stats["distill"] == pytest.approx(float(by_hand), rel=1e-5) and stats["distill"] > 0.01
    assert float(loss.detach()) == pytest.approx(float(plain.detach()) + 0.5 * float(by_hand), rel=1e-5)
    assert stats["metric"] == pytest.approx(plain_stats["metric"], rel=1e-6)
    loss.backward()
    assert model.cnn.layer1.conv.weight.grad is not None
    assert all(p.grad is None for p in other.parameters())


def test_a_teacher_with_other_viewpoints_draws_its_own_views(data_root, tmp_path):
    from mvdesc.training.step import same_viewpoints, teacher_descriptors

    cfg, model, batch = _setup(data_root, tmp_path)
    teacher = _teacher_of(cfg, 5)
    with torch.no_grad():
        teacher.renderer.theta.add_(0.3)
    assert not same_viewpoints(model, teacher)
    images = torch.cat((render_views(model, batch.frag_i, batch.rows[:, 0], cfg, "cpu", batch.aug_i),
                        render_views(model, batch.frag_j, batch.rows[:, 1], cfg, "cpu", batch.aug_j)))
    own = torch.cat((render_views(teacher, batch.frag_i, batch.rows[:, 0], cfg, "cpu", batch.aug_i),
                     render_views(teacher, batch.frag_j, batch.rows[:, 1], cfg, "cpu", batch.aug_j)))
    assert not torch.equal(images, own)
    with torch.no_grad():
        want = torch.nn.functional.normalize(teacher.embed_views(own), dim=1)
    assert torch.equal(teacher_descriptors(teacher, model, batch, images, cfg, "cpu"), want)


def test_teacher_settings_are_checked():
    for bad in (["teacher_weight=-1"], ["teacher_relational=-0.5"], ["teacher_temperature=0"]):
        with raises_code("bad_config"):
            load_config(None, bad)
