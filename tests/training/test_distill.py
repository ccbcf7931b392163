"""Distillation (``mvdesc distill``): a narrower student's config round-trips its checkpoint, the
sliced student of the teacher's own widths is the teacher, the stacks are describe's own, and a
few steps on tiny generated rooms lower the loss and write the chosen checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from trainingdata import raises_code, write_scene
from typer.testing import CliRunner

from mvdesc.checkpoint import load_checkpoint, save_checkpoint
from mvdesc.cli import app
from mvdesc.config import ModelConfig, NetConfig, RenderConfig
from mvdesc.engines import network_engine
from mvdesc.inference import describe
from mvdesc.io import read_cloud
from mvdesc.network import MVDescModel
from mvdesc.training.distill import DistillConfig, distill_loss, make_student, teacher_stacks, turned_stacks

HALF = (16, 16, 32, 32, 64, 64)


def tiny_teacher() -> MVDescModel:
    torch.manual_seed(0)
    cfg = ModelConfig(render=RenderConfig(image_size=16, num_views=4), net=NetConfig(num_rotations=2),
                      voxel_size=0.025, frame="local")
    return MVDescModel(cfg).eval()


@pytest.fixture(scope="module")
def rooms(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("distill-data")
    write_scene(root, "room-a", 3, seed=0, truth="info", spacing=0.03)
    write_scene(root, "room-v", 3, seed=2, truth="both", spacing=0.03)
    return root


def test_widths_round_trip_and_old_configs_load(tmp_path):
    teacher = tiny_teacher()
    student = make_student(teacher, DistillConfig(widths=HALF)).eval()
    assert student.cnn.layer6.conv.out_channels == 64 and student.embed[0].in_channels == 64
    assert sum(p.numel() for p in student.parameters()) < sum(p.numel() for p in teacher.parameters()) / 2
    save_checkpoint(student, tmp_path / "s.safetensors")
    loaded = load_checkpoint(tmp_path / "s.safetensors").model
    assert loaded.cfg == student.cfg and loaded.cfg.net.widths == HALF
    images = torch.rand(3, 4, 16, 16)
    with torch.inference_mode():
        assert torch.equal(loaded.embed_views(images), student.embed_views(images))
    old = teacher.cfg.to_dict()
    del old["net"]["widths"]  # a checkpoint written before the setting existed
    assert ModelConfig.from_dict(old).net.widths == (32, 32, 64, 64, 128, 128)
    with pytest.raises(ValueError, match="widths"):
        NetConfig(widths=(16, 16, 32))


def test_sliced_student_of_the_teachers_widths_is_the_teacher():
    teacher = tiny_teacher()
    same = make_student(teacher, DistillConfig(widths=teacher.cfg.net.widths)).eval()
    images = torch.rand(2, 4, 16, 16)
    with torch.inference_mode():
        assert torch.equal(same.embed_views(images), teacher.embed_views(images))
    assert not any(p.requires_grad for p in make_student(teacher, DistillConfig()).renderer.parameters())


def test_one_rotation_student_starts_as_the_teachers_tensors_on_unrotated_views():
    teacher = tiny_teacher()
    student = make_student(teacher, DistillConfig(widths=teacher.cfg.net.widths, rotations=1)).eval()
    assert student.cfg.net.num_rotations == 1 and student.cfg.total_views == 4
    assert make_student(teacher, DistillConfig()).cfg.net.num_rotations == 2  # 0: the teacher's
    t_state = teacher.state_dict()
    assert all(torch.equal(t, t_state[k]) for k, t in student.state_dict().items())
    images = torch.rand(2, 4, 16, 16)
    with torch.inference_mode():
        # the teacher pools [x, rot180(x)]; the student x alone: the same tensors, another descriptor
        assert not torch.allclose(student.embed_views(images), teacher.embed_views(images))
        feats = teacher.cnn(images.reshape(8, 1, 16, 16)).reshape(2, 4, *student.cnn(images[:1, :1]).shape[1:])
        own = torch.nn.functional.normalize(teacher.embed(teacher.fusion(feats)).flatten(1), dim=1)
        assert torch.allclose(student.embed_views(images), own, atol=1e-6)
    with raises_code("bad_config"):
        DistillConfig(rotations=3)


def test_turned_stacks_keep_the_teachers_descriptor():
    teacher = tiny_teacher()  # pools each view and its 180-degree turn
    images = torch.rand(64, 4, 16, 16)
    turned = turned_stacks(images, 2, torch.Generator().manual_seed(0))
    half = images.flip(-2).flip(-1)
    kept = (turned == images).flatten(1).all(1)
    assert torch.equal(turned[~kept], half[~kept]) and 10 < int(kept.sum()) < 54  # each stack as it is or turned
    with torch.inference_mode():
        assert torch.allclose(teacher.embed_views(turned), teacher.embed_views(images), atol=1e-5)
        one = make_student(teacher, DistillConfig(widths=teacher.cfg.net.widths, rotations=1)).eval()
        assert not torch.allclose(one.embed_views(turned), one.embed_views(images), atol=1e-3)
    quarter = turned_stacks(images, 4, torch.Generator().manual_seed(1))
    kinds = {next(q for q in range(4) if torch.equal(quarter[i], torch.rot90(images[i], q, dims=(-2, -1)))) for i in range(64)}
    assert kinds == {0, 1, 2, 3}


def test_stacks_give_describes_descriptors(rooms):
    teacher = tiny_teacher()
    cloud = read_cloud(rooms / "room-a" / "cloud_bin_0.ply")
    kp = np.arange(0, len(cloud), 97)[:40]
    images, descs = teacher_stacks(cloud, kp, teacher, network_engine(teacher, "auto", "fp32", "cpu"))
    assert images.shape == (len(kp), 4, 16, 16)
    np.testing.assert_array_equal(descs, describe(cloud, kp, teacher, progress=False))


def test_narrow_network_exports_to_openvino():
    student = make_student(tiny_teacher(), DistillConfig(widths=HALF)).eval()
    images = torch.rand(5, 4, 16, 16)
    with torch.inference_mode():
        ref = student.embed_views(images).numpy()
    out = network_engine(student, "openvino", "fp32", "cpu").embed(images.numpy())
    np.testing.assert_allclose(out, ref, atol=2e-5)


def test_loss_parts():
    t = torch.nn.functional.normalize(torch.randn(8, 4), dim=1)
    loss, stats = distill_loss(t, t, 0.1, 1.0)
    assert abs(stats["cos"] - 1) < 1e-6 and abs(stats["relational"]) < 1e-6 and stats["top1"] == 1.0
    _, worse = distill_loss(torch.roll(t, 1, 0), t, 0.1, 1.0)
    assert worse["loss"] > stats["loss"] + 0.1


def test_a_few_steps_lower_the_loss_and_write_the_chosen_checkpoint(rooms, tmp_path):
    teacher_path = tmp_path / "teacher.safetensors"
    save_checkpoint(tiny_teacher(), teacher_path, {"trained_on": "nothing (random init, tests)"})
    out = tmp_path / "run"
    args = ["distill", str(rooms), "--teacher", str(teacher_path), "--out", str(out), "steps=16", "batch=32",
            "keypoints_per_fragment=48", "warmup_steps=2", "log_every=1", "val_scenes=[\"room-v\"]", "val_pairs=1",
            "val_keypoints=30", "val_every=0", "val_at_start=false", "teacher_val=false", "plots=false", "threads=1"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    losses = [r["loss"] for r in rows if r["kind"] == "train"]
    assert len(losses) == 16 and np.mean(losses[-4:]) < np.mean(losses[:4])
    assert [r["step"] for r in rows if r["kind"] == "val"] == [16]
    best = load_checkpoint(out / "checkpoints" / "best.safetensors")
    assert best.model.cfg.net.widths == HALF and best.meta["source"] == "mvdesc distill"
    assert "room-a" in best.meta["trained_on"] and best.meta["steps"] == 16


def test_bad_settings_are_input_errors():
    with raises_code("bad_config"):
        DistillConfig.from_overrides(["no_such=1"])
    with raises_code("bad_config"):
        make_student(tiny_teacher(), DistillConfig(widths=(16, 16)))
    res = CliRunner().invoke(app, ["distill", "x", "--out", "y", "batch=1"])
    assert res.exit_code == 2 and "bad_config" in res.output
