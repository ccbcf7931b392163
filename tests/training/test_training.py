"""The trainer: data pairs, config, one step, gradients, exact resume, two processes, CLI."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree
from trainingdata import tiny_overrides, write_scene
from typer.testing import CliRunner

from mvdesc.checkpoint import load_checkpoint, save_checkpoint
from mvdesc.cli import app
from mvdesc.errors import InputError
from mvdesc.io import read_cloud
from mvdesc.threedmatch import discover_scenes
from mvdesc.training import TrainConfig, load_config, train
from mvdesc.training import loop as L
from mvdesc.training.pairs import (
    FragmentStore,
    load_training_data,
    pair_overlap,
    sample_point_pairs,
    transform_points,
)

ROOT = Path(__file__).resolve().parents[2]
SPACING = 0.03


def test_init_from_the_published_weights_folder():
    from conftest import WEIGHTS, need

    need(WEIGHTS)
    from mvdesc.checkpoint import import_published

    model, cfg, info = L.build_model(TrainConfig(), WEIGHTS)
    published, _ = import_published(WEIGHTS)
    assert model.training and cfg.model == published.cfg and info["path"] == str(WEIGHTS)
    assert all(torch.equal(v, published.state_dict()[k]) for k, v in model.state_dict().items())
    with pytest.raises(InputError):
        L.build_model(load_config(None, ["model.net.fusion=max"]), WEIGHTS)


def test_init_can_move_a_model_to_the_local_frame():
    """Fine-tuning into another keypoint frame: with --init, ``model.frame`` / ``frame_radius`` are
    the input's settings (like ``voxel_size``), so the config names the frame and the weights stay."""
    from mvdesc.checkpoint import BUNDLED, load_checkpoint

    upright = BUNDLED["upright"]  # trained in the checkpoint's up frame, 4 in-plane rotations
    start = load_checkpoint(upright).model
    model, cfg, _ = L.build_model(load_config(None, ["model.frame=local", "model.frame_radius=0.25"]), upright)
    assert (cfg.model.frame, cfg.model.frame_radius) == ("local", 0.25) and model.cfg == cfg.model
    assert cfg.model.voxel_size == start.cfg.voxel_size  # the rest of the input is the checkpoint's
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in model.state_dict().items())
    _, kept, _ = L.build_model(TrainConfig(), upright)
    assert kept.model.frame == start.cfg.frame == "up"


def test_init_can_change_the_number_of_in_plane_rotations():
    """``model.net.num_rotations`` with --init: the same CNN on fewer rotated copies of each view
    (half the network's work at 2), the weights kept; other model.net settings are refused."""
    from mvdesc.checkpoint import BUNDLED, load_checkpoint

    upright = BUNDLED["upright"]  # 4 in-plane rotations
    start = load_checkpoint(upright).model
    assert start.cfg.net.num_rotations == 4
    model, cfg, _ = L.build_model(load_config(None, ["model.net.num_rotations=2"]), upright)
    assert cfg.model.net.num_rotations == model.cfg.net.num_rotations == 2 and model.cfg == cfg.model
    assert cfg.model.total_views == start.cfg.total_views // 2
    assert replace(cfg.model, net=start.cfg.net) == start.cfg  # nothing else moved
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in model.state_dict().items())
    with pytest.raises(InputError):
        L.build_model(load_config(None, ["model.net.num_rotations=2", "model.net.fusion=max"]), upright)


def test_init_applies_what_the_user_wrote_even_at_the_default_value(tmp_path):
    """``model.frame=up`` on a local-frame checkpoint, ``model.net.num_rotations=4`` on a 2-rotation
    one: values that equal the defaults, written by the user, so they apply (the CLI passes the keys
    it was given); settings not written stay the checkpoint's."""
    from mvdesc.checkpoint import BUNDLED
    from mvdesc.training.config import given_keys

    local = BUNDLED["local-frame"]
    assert load_checkpoint(local).model.cfg.frame == "local"
    written = ["model.frame=up"]
    _, moved, _ = L.build_model(load_config(None, written), local, given_keys(None, written))
    assert moved.model.frame == "up"
    _, kept, _ = L.build_model(load_config(None, []), local, given_keys(None, []))
    assert kept.model.frame == "local"
    two, _, _ = L.build_model(load_config(None, ["model.net.num_rotations=2"]), local)
    save_checkpoint(two, tmp_path / "two.safetensors")
    written = ["model.net.num_rotations=4"]
    back, cfg, _ = L.build_model(load_config(None, written), tmp_path / "two.safetensors", given_keys(None, written))
    assert back.cfg.net.num_rotations == cfg.model.net.num_rotations == 4 and cfg.model.frame == "local"
    conf = tmp_path / "c.toml"  # a config file's settings count as written too
    conf.write_text('lr = 1e-4\n[model]\nframe = "up"\n[model.render]\nimage_size = 32\n')
    assert given_keys(conf, ["epochs=2"]) == {"lr", "model.frame", "model.render.image_size", "epochs"}
    _, moved, _ = L.build_model(load_config(conf, []), local, given_keys(conf, []))
    assert moved.model.frame == "up"
    # a written render setting the checkpoint does not have is refused, even at the default's value
    written = ["model.render.image_size=64"]  # the default; the checkpoint draws 32x32 views
    with pytest.raises(InputError, match="image_size"):
        L.build_model(load_config(None, written), local, given_keys(None, written))


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("train-data")
    write_scene(root, "scene-a", 3, seed=0, truth="info", spacing=SPACING)
    write_scene(root, "scene-b", 3, seed=1, truth="gt", spacing=SPACING)
    write_scene(root, "scene-c", 3, seed=2, truth="both", spacing=SPACING)
    return root


@contextlib.contextmanager
def raises_code(code: str):
    with pytest.raises(InputError) as err:
        yield
    assert err.value.code == code, (err.value.code, err.value.message)


def tiny(**extra) -> TrainConfig:
    return load_config(None, tiny_overrides(val_scenes=["scene-c"], **extra))


# ---------------------------------------------------------------------------- config

def test_config_defaults_are_the_published_schedule():
    c = TrainConfig()
    assert (c.lr, c.renderer_lr, c.renderer_every, c.renderer_clip) == (1e-3, 1e-3, 10, 1e-3)
    assert (c.lr_decay, c.lr_decay_epochs, c.epochs, c.point_pairs, c.min_overlap) == (0.1, 4, 16, 24, 0.3)
    assert [L.lr_at(s, 1e-3, 100) for s in (0, 399, 400, 800, 1599)] == pytest.approx([1e-3, 1e-3, 1e-4, 1e-5, 1e-6])
    assert [L.renderer_due(s, 10) for s in (0, 8, 9, 19)] == [False, False, True, True]


def test_config_file_and_overrides(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('lr = 0.01\nval_scenes = ["x"]\n[model.net]\nfusion = "max"\n[model.render]\nviewpoints = "orbit"\n')
    cfg = load_config(toml, ["model.net.fusion=mean", "epochs=3", "precision=bf16", "val_fraction=0.2"])
    assert (cfg.lr, cfg.epochs, cfg.precision, cfg.val_scenes, cfg.val_fraction) == (0.01, 3, "bf16", ("x",), 0.2)
    assert (cfg.model.net.fusion, cfg.model.render.viewpoints) == ("mean", "orbit")
    js = tmp_path / "c.json"
    js.write_text(json.dumps({"margin": 0.5, "model": {"render": {"num_views": 9, "viewpoints": "clustered"}}}))
    assert load_config(js).model.render.num_views == 9
    yml = tmp_path / "c.yaml"
    yml.write_text("seed: 5\nmodel:\n  net:\n    desc_dim: 16\n")
    assert load_config(yml).model.net.desc_dim == 16
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    for bad, code in ((["nope=1"], "bad_config"), (["lr=fast"], "bad_config"), (["epochs"], "bad_override"),
                      (["model.net.fusion=sum"], "bad_config"), (["progress=1"], "bad_config"),
                      (["device=tpu"], "bad_config")):
        with pytest.raises(InputError) as err:
            load_config(None, bad)
        assert err.value.code == code, bad
    with raises_code("config_not_found"):
        load_config(tmp_path / "missing.toml")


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
    assert [L.loss_at(s, cfg) for s in (0, 4, 5, 100)] == ["info_nce"] * 2 + ["batch_hard"] * 2
    assert L.loss_at(0, TrainConfig()) == "batch_hard"
    for bad in (["loss=arcface"], ["temperature=0"], ["warmup_steps=-1"]):
        with raises_code("bad_config"):
            load_config(None, bad)


# ---------------------------------------------------------------------------- data

def test_ground_truth_aligns_fragments_and_pairs_are_within_tolerance(data_root, tmp_path):
    scenes = {s.name: s for s in discover_scenes(data_root)}
    assert scenes["scene-a"].gt_source == "info.txt" and scenes["scene-b"].gt_source == "gt.log"
    for s in scenes.values():
        assert sorted(s.gt) == [(0, 1), (0, 2), (1, 2)]
        pi = read_cloud(s.fragments[0]).points
        pj = read_cloud(s.fragments[1]).points
        d, _ = cKDTree(pi).query(transform_points(pj, s.gt[(0, 1)]))
        assert np.mean(d < 0.02) > 0.4  # the windows overlap by ~65 %: aligned points are close
        wrong = s.gt[(0, 1)].copy()
        wrong[:3, 3] += 0.1
        assert pair_overlap(pi, pj, s.gt[(0, 1)], 0.02) > pair_overlap(pi, pj, wrong, 0.02) + 0.3
    cfg = tiny()
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    assert data.val_scenes == ["scene-c"] and {r.scene for r in data.train} == {"scene-a", "scene-b"}
    store = FragmentStore(tmp_path / "cache")
    for rec in data.train:
        fi = store.get(rec.scene, data.fragment_path(rec.scene, rec.i))
        fj = store.get(rec.scene, data.fragment_path(rec.scene, rec.j))
        rows = sample_point_pairs(rec.candidates, fi.points, 8, 0.1, np.random.default_rng(0))
        gap = np.linalg.norm(fi.points[rows[:, 0]] - transform_points(fj.points[rows[:, 1]], rec.transform), axis=1)
        assert np.all(gap < cfg.match_tolerance)
        sep = np.linalg.norm(fi.points[rows[:, 0], None] - fi.points[None, rows[:, 0]], axis=2)
        assert np.all(sep[~np.eye(8, dtype=bool)] >= 0.1)
        again = sample_point_pairs(rec.candidates, fi.points, 8, 0.1, np.random.default_rng(0))
        assert np.array_equal(rows, again)
    cached = load_training_data(data_root, cfg, tmp_path / "cache")  # from the cache: the same pairs
    assert cached.digest() == data.digest()
    assert len(list((tmp_path / "cache" / "scene-a").glob("pairs-*.npz"))) == 1


def test_bad_data_is_a_clear_error(tmp_path):
    with raises_code("data_not_found"):
        discover_scenes(tmp_path / "nothing")
    write_scene(tmp_path, "s", 2, truth="info", spacing=0.05)
    (tmp_path / "s" / "cloud_bin_1.info.txt").unlink()
    with raises_code("no_ground_truth"):
        discover_scenes(tmp_path)


# ---------------------------------------------------------------------------- one step

def _setup(data_root, tmp_path, **extra):
    cfg = tiny(**extra)
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    store = FragmentStore(tmp_path / "cache")
    torch.manual_seed(0)
    model = L.MVDescModel(cfg.model).train()
    batch = L.make_batch(data, store, data.train[0], cfg, np.random.default_rng(0))
    return cfg, model, batch


def test_gradients_reach_every_viewpoint_parameter(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path, range_weight=0.0)
    loss, _ = L.batch_loss(model, batch, cfg, "cpu")
    loss.backward()
    r = model.renderer
    for name in ("rho", "phi", "theta"):
        g = getattr(r, name).grad
        assert g is not None and torch.all(torch.isfinite(g)) and torch.all(g != 0), (name, g)
    assert torch.linalg.norm(r.up.grad) > 0
    assert all(p.grad is not None and torch.any(p.grad != 0) for n, p in model.named_parameters() if "renderer" not in n)


def test_bf16_autocast_step_is_close_to_fp32(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    fp32, _ = L.batch_loss(model, batch, cfg, "cpu")
    bf16, _ = L.batch_loss(model, batch, load_config(None, tiny_overrides(precision="bf16")), "cpu")
    bf16.backward()
    assert abs(float(bf16.detach()) - float(fp32.detach())) < 0.05
    assert all(torch.all(torch.isfinite(p.grad)) for p in model.parameters() if p.grad is not None)
    assert model.renderer.theta.grad is not None


def test_only_renderer_steps_differentiate_the_views(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    loss, stats = L.batch_loss(model, batch, cfg, "cpu", renderer_grad=False)
    loss.backward()
    assert all(p.grad is None for p in model.renderer.parameters()) and stats["range"] == 0.0
    assert model.cnn.layer1.conv.weight.grad is not None


@pytest.mark.parametrize("loss_name", ["batch_hard", "info_nce"])
def test_one_step_lowers_the_loss_on_a_fixed_batch(loss_name, data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    opts = L.make_optimizers(model, cfg)
    before, _ = L.batch_loss(model, batch, cfg, "cpu", loss_name=loss_name)
    before.backward()
    for opt in opts.values():
        opt.step()
    with torch.no_grad():
        after, _ = L.batch_loss(model, batch, cfg, "cpu", loss_name=loss_name)
    assert float(after) < float(before.detach()) - 1e-3


def test_crop_setting_reaches_the_renderers_backward_only(data_root, tmp_path):
    cfg, model, batch = _setup(data_root, tmp_path)
    grads, images = {}, {}
    for radius in (0.0, 50.0, 0.2):
        model.zero_grad(set_to_none=True)
        c = load_config(None, tiny_overrides(val_scenes=["scene-c"], crop_radius=radius))
        img = L.render_views(model, batch.frag_i, batch.rows[:, 0], c, "cpu")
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
    model = L.MVDescModel(cfg.model).train()
    opts = L.make_optimizers(model, cfg)
    assert ("renderer" in opts) == (cfg.model.render.viewpoints == "learned")
    before = {k: v.clone() for k, v in model.state_dict().items()}
    loss, _ = L.batch_loss(model, L.make_batch(data, store, data.train[0], cfg, np.random.default_rng(0)), cfg, "cpu")
    loss.backward()
    for opt in opts.values():
        opt.step()
    assert torch.isfinite(loss)
    changed = [k for k, v in model.state_dict().items() if not torch.equal(v, before[k])]
    assert any(k.startswith("fusion.") for k in changed) or cfg.model.net.fusion in ("max", "mean")
    assert any(k.startswith("cnn.") for k in changed)


# ---------------------------------------------------------------------------- runs

def _final_state(run: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return {k: v for k, v in load_file(str(run / "state.safetensors")).items() if not k.startswith("rng.")}


def _assert_same_final_state(run_a: Path, run_b: Path) -> None:
    """The two runs' saved training states (weights, optimisers, step, pair order) are bit-identical."""
    a, b = _final_state(run_a), _final_state(run_b)
    assert sorted(a) == sorted(b)
    diff = [k for k in a if not torch.equal(a[k], b[k])]
    assert not diff, diff


def _sigterm_after_first_step(cmd: list[str], env: dict, run: Path) -> tuple[int, str]:
    """Start the training command ``cmd`` (writing to ``run``), send SIGTERM once its first step is
    logged, wait for it; returns (exit code, stderr)."""
    import signal
    import time

    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not ((run / "metrics.jsonl").is_file() and (run / "metrics.jsonl").read_text().strip()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() is not None else "timeout"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


def test_resume_reproduces_the_uninterrupted_run_bit_for_bit(data_root, tmp_path):
    cfg = tiny(max_steps=3, renderer_every=3, val_pairs=0)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 3 and not whole["interrupted"]
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 2)
    assert part["interrupted"] and part["step"] == 2
    with raises_code("run_exists"):
        train(data_root, tmp_path / "part", cfg)
    rest = train(data_root, tmp_path / "part", cfg, resume=True)  # step 3 is a renderer step
    assert rest["step"] == 3
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    rows = [json.loads(x) for x in (tmp_path / "part" / "metrics.jsonl").read_text().splitlines()]
    ref = [json.loads(x) for x in (tmp_path / "whole" / "metrics.jsonl").read_text().splitlines()]
    assert [r["loss"] for r in rows] == [r["loss"] for r in ref]
    ckpt = load_checkpoint(tmp_path / "part" / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == 3 and ckpt.meta["config"]["renderer_every"] == 3 and ckpt.meta["hardware"]["cpus"]


def _comparable_rows(run: Path) -> list[dict]:
    """metrics.jsonl without its timings (wall clock differs between runs, nothing else may)."""
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not (k.endswith("_s") or k.endswith("per_s"))} for r in rows]


def test_resume_across_an_epoch_boundary_a_decay_and_validation_is_bit_for_bit(data_root, tmp_path):
    # 2-step epochs, the learning rate x0.1 after the first, validation every 2 steps, augmentations on:
    # stopped at step 3 (after the boundary, the decay and a validation), resumed to step 6
    cfg = tiny(steps_per_epoch=2, epochs=3, lr_decay_epochs=1, renderer_every=2, val_pairs=1, val_every=2,
               aug_so3=0.5, aug_voxel=0.5, aug_keep=0.5, aug_noise_max=0.002)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 6 and not whole["interrupted"]
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 3)
    assert part["interrupted"] and part["step"] == 3
    rest = train(data_root, tmp_path / "part", cfg, resume=True)
    assert rest["step"] == 6
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    ref, rows = _comparable_rows(tmp_path / "whole"), _comparable_rows(tmp_path / "part")
    assert rows == ref
    lrs = [r["lr"] for r in ref if r["kind"] == "train"]
    assert lrs[0] == pytest.approx(10 * lrs[2]) and lrs[2] == pytest.approx(10 * lrs[4])  # two decays crossed
    assert [r["step"] for r in ref if r["kind"] == "val"] == [2, 4, 6]


def test_sigterm_then_resume_is_bit_for_bit(data_root, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "model"))
    overrides = tiny_overrides(max_steps=8, steps_per_epoch=3, lr_decay_epochs=1, renderer_every=2, val_pairs=0,
                               val_scenes=["scene-c"], threads=1)

    def cmd(run: Path, *extra: str) -> list[str]:
        return [sys.executable, "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run), *overrides, *extra]

    whole = subprocess.run(cmd(tmp_path / "whole"), env=env, capture_output=True, text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr[-2000:]
    run = tmp_path / "sig"
    returncode, err = _sigterm_after_first_step(cmd(run), env, run)
    assert returncode == 130, err[-2000:]  # stopped after its first step or few, before step 8
    stopped = json.loads((run / "state.json").read_text())["step"]
    assert 1 <= stopped < 8
    rest = subprocess.run(cmd(run, "--resume"), env=env, capture_output=True, text=True, timeout=600)
    assert rest.returncode == 0, rest.stderr[-2000:]
    _assert_same_final_state(tmp_path / "whole", run)
    assert _comparable_rows(run) == _comparable_rows(tmp_path / "whole")


def test_two_processes_keep_identical_replicas(data_root, tmp_path):
    run = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT / "model"))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run),
           *tiny_overrides(max_steps=2, renderer_every=1, val_pairs=0, threads=1, val_scenes=["scene-c"])]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["processes"] == 2 and summary["step"] == 2
    digests = summary["replica_digests"]
    assert len(digests) == 2 and digests[0] == digests[1]
    from mvdesc.training.distributed import state_digest

    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert state_digest(ckpt.model).hex() == digests[0]
    init = L.MVDescModel(load_config(None, tiny_overrides()).model)
    moved = [k for k, v in ckpt.model.state_dict().items() if k.startswith("renderer.") and v.dtype.is_floating_point
             and not torch.equal(v, init.state_dict()[k])]
    assert "renderer.theta" in moved  # the renderer's averaged gradients were applied on both


def test_sigterm_saves_a_checkpoint_and_a_resumable_state(data_root, tmp_path):
    run = tmp_path / "sig"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "model"))
    cmd = [sys.executable, "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run),
           *tiny_overrides(max_steps=10_000, val_pairs=0, val_scenes=["scene-c"])]
    returncode, err = _sigterm_after_first_step(cmd, env, run)
    assert returncode == 130, err[-2000:]
    info = json.loads((run / "state.json").read_text())
    assert 1 <= info["step"] < 10_000 and "--resume" in err
    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == info["step"]


def test_cli_train_writes_checkpoint_curves_and_fine_tunes(data_root, tmp_path):
    runner = CliRunner()
    run = tmp_path / "run"
    args = ["train", str(data_root), "--out", str(run), *tiny_overrides(max_steps=1, plots=True, val_scenes=["scene-c"])]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == 1 and ckpt.meta["source"] == "mvdesc train"
    assert "val_inlier_ratio" in ckpt.meta["metrics"] and ckpt.meta["data"]["val_scenes"] == ["scene-c"]
    assert (run / "curves.png").stat().st_size > 1000 and (run / "viewpoints.png").stat().st_size > 1000
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert {r["kind"] for r in rows} == {"train", "val"}
    for r in rows:  # the metric-loss part is logged under the loss's own name
        if r["kind"] == "train":
            assert r["loss_name"] == ckpt.meta["config"]["loss"] and r["metric"] <= r["loss"] + 1e-6
    assert runner.invoke(app, args).exit_code == 2  # the run exists: --resume or another --out
    res = runner.invoke(app, ["train", str(data_root), "--out", str(run), "--resume", "max_steps=2", "progress=false",
                              "model.net.fusion=max"])
    assert res.exit_code == 2 and "model settings" in res.output
    bad = runner.invoke(app, ["train", str(data_root), "--out", str(tmp_path / "bad"), "lr=abc"])
    assert bad.exit_code == 2 and "bad_config" in bad.output
    # fine-tuning starts from the given weights and keeps their model config
    torch.manual_seed(3)
    start = L.MVDescModel(load_config(None, tiny_overrides()).model)
    init = tmp_path / "start.safetensors"
    save_checkpoint(start, init, {"trained_on": "nothing"})
    ft = tmp_path / "ft"
    res = runner.invoke(app, ["train", str(data_root), "--out", str(ft), "--init", str(init),
                              *[o for o in tiny_overrides(max_steps=1, lr=1e-6, renderer_lr=0.0, val_pairs=0)
                                if not o.startswith("model.")]])
    assert res.exit_code == 0, res.output
    tuned = load_checkpoint(ft / "checkpoints" / "last.safetensors")
    assert tuned.meta["init"]["path"] == str(init) and tuned.model.cfg == start.cfg
    w0, w1 = start.state_dict()["cnn.layer1.conv.weight"], tuned.model.state_dict()["cnn.layer1.conv.weight"]
    assert 0 < float((w1 - w0).abs().max()) < 1e-5  # one tiny step away from the initial weights
    res = runner.invoke(app, ["train", str(data_root), "--out", str(tmp_path / "ft2"), "--init", str(init),
                              "model.net.fusion=max"])
    assert res.exit_code == 2 and "--init" in res.output


def test_schedulers_give_lr_at_of_every_step_from_any_start():
    """LambdaLR on lr_at, positioned from the step (fresh or resumed), equals lr_at to the bit."""
    cfg = replace(TrainConfig(), lr=1e-3, renderer_lr=3e-2, lr_decay=0.1, lr_decay_epochs=2)
    spe = 3
    for start in (0, 4, 7):
        model = L.MVDescModel(cfg.model)
        opts = L.make_optimizers(model, cfg)
        scheds = L.make_schedulers(opts, cfg, spe, start)
        for step in range(start, start + 8):
            assert opts["net"].param_groups[0]["lr"] == L.lr_at(step, cfg.lr, spe, cfg.lr_decay, cfg.lr_decay_epochs)
            assert opts["renderer"].param_groups[0]["lr"] == L.lr_at(step, cfg.renderer_lr, spe, cfg.lr_decay,
                                                                     cfg.lr_decay_epochs)
            L.advance(scheds)


def test_data_stream_zero_keeps_the_old_draws_and_another_draws_new_batches():
    """Stream 0 is the generator key runs always used (their recipes replay unchanged); another
    stream gives a continuation run other pair orders and step draws at the same step numbers."""
    assert np.array_equal(L.epoch_order(50, 3, 0), np.random.default_rng([0, 1, 3]).permutation(50))
    assert np.array_equal(L.step_rng(0, 7, 0).random(4), np.random.default_rng([0, 2, 7, 0]).random(4))
    assert np.array_equal(L.epoch_order(50, 3, 0, stream=0), L.epoch_order(50, 3, 0))
    assert not np.array_equal(L.epoch_order(50, 3, 0, stream=1), L.epoch_order(50, 3, 0))
    assert not np.array_equal(L.step_rng(0, 7, 0, stream=1).random(4), L.step_rng(0, 7, 0).random(4))
    assert np.array_equal(L.step_rng(0, 7, 0, stream=1).random(4), L.step_rng(0, 7, 0, stream=1).random(4))
    assert load_config(None, ["data_stream=2"]).data_stream == 2


def test_weighted_epoch_order_favours_low_overlap_pairs():
    """A weighted order is a permutation, seeded, and its first steps visit a pair of weight w
    about w times as often; weight 1 everywhere keeps the plain permutation (recipes replay)."""
    overlaps = np.r_[np.full(20, 0.15), np.full(80, 0.6)]
    assert L.pair_weights(overlaps, 0.3, 1.0) is None
    weights = L.pair_weights(overlaps, 0.3, 4.0)
    assert np.array_equal(weights, np.r_[np.full(20, 4.0), np.ones(80)])
    order = L.epoch_order(100, 2, 0, weights=weights)
    assert sorted(order.tolist()) == list(range(100))
    assert np.array_equal(order, L.epoch_order(100, 2, 0, weights=weights))
    assert not np.array_equal(order, L.epoch_order(100, 3, 0, weights=weights))
    # share of the low-overlap pairs among an epoch's first 10 steps over many epochs: 20 x 4 / (20 x 4 + 80) = 0.5
    # for a with-replacement draw, a little less without replacement; 0.2 unweighted
    first = np.concatenate([L.epoch_order(100, e, 0, weights=weights)[:10] for e in range(400)])
    plain = np.concatenate([L.epoch_order(100, e, 0)[:10] for e in range(400)])
    assert 0.42 < np.mean(first < 20) < 0.52 and 0.17 < np.mean(plain < 20) < 0.23
    for bad in (np.ones(99), np.r_[np.zeros(1), np.ones(99)]):
        with pytest.raises(ValueError):
            L.epoch_order(100, 0, 0, weights=bad)
    with raises_code("bad_config"):
        tiny(low_overlap_weight=0)
    with raises_code("bad_config"):
        tiny(low_overlap=0)


def test_low_overlap_weighting_and_validation_resume_bit_for_bit(data_root, tmp_path):
    # every toy pair counts as low-overlap (low_overlap 1): weighted orders, a second validation
    # set of its own pairs, a validation before the first step; stopped at step 3, resumed to 4
    cfg = tiny(steps_per_epoch=2, epochs=2, renderer_every=2, val_pairs=1, val_every=2, low_overlap=1.0,
               low_overlap_weight=3.0, val_low_pairs=1, val_at_start=True)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 4
    val = [r for r in _comparable_rows(tmp_path / "whole") if r["kind"] == "val"]
    assert [r["step"] for r in val] == [0, 2, 4]
    assert all(r["val_pairs"] == 1 and r["val_low_pairs"] == 1 and 0 <= r["val_low_inlier_ratio"] <= 1 for r in val)
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    weights = L.train_weights(cfg, data)
    assert weights is not None and np.all(weights == 3.0)
    orders = [L.epoch_order(len(data.train), e, cfg.seed, cfg.data_stream, weights) for e in range(2)]
    visited = [r["pair"] for r in _comparable_rows(tmp_path / "whole") if r["kind"] == "train"]
    assert visited == [data.train[L.pair_index(s, 0, 1, 2, orders[s // 2])].name for s in range(4)]
    low = L.low_val_pairs(data.val, L.choose_val_pairs(data.val, 1, cfg.seed), cfg)
    assert len(low) == 1 and low[0].name != L.choose_val_pairs(data.val, 1, cfg.seed)[0].name
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 3)
    assert part["interrupted"] and part["step"] == 3
    train(data_root, tmp_path / "part", cfg, resume=True)
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    assert _comparable_rows(tmp_path / "part") == _comparable_rows(tmp_path / "whole")


def test_run_config_keeps_a_resumed_runs_model(tmp_path):
    with pytest.raises(InputError) as err:
        L.run_config(tmp_path, None, [], resume=True)
    assert err.value.code == "state_not_found"
    assert L.run_config(tmp_path, None, ["lr=0.5"]).lr == 0.5
