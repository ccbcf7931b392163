"""The model set-up: a run started from published weights or a checkpoint (with the input
settings the config may change) and the refusal of model settings the checkpoint fixes."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from mvdesc.checkpoint import load_checkpoint, save_checkpoint
from mvdesc.errors import InputError
from mvdesc.training import TrainConfig, load_config
from mvdesc.training.setup import build_model


def test_init_from_the_published_weights_folder():
    from conftest import WEIGHTS, need

    need(WEIGHTS)
    from mvdesc.checkpoint import import_published

    model, cfg, info = build_model(TrainConfig(), WEIGHTS)
    published, _ = import_published(WEIGHTS)
    assert model.training and cfg.model == published.cfg and info["path"] == str(WEIGHTS)
    assert all(torch.equal(v, published.state_dict()[k]) for k, v in model.state_dict().items())
    with pytest.raises(InputError):
        build_model(load_config(None, ["model.net.fusion=max"]), WEIGHTS)


def test_init_can_move_a_model_to_the_local_frame():
    """Fine-tuning into another keypoint frame: with --init, ``model.frame`` / ``frame_radius`` are
    the input's settings (like ``voxel_size``), so the config names the frame and the weights stay."""
    from mvdesc.checkpoint import BUNDLED, load_checkpoint

    upright = BUNDLED["upright"]  # trained in the checkpoint's up frame, 4 in-plane rotations
    start = load_checkpoint(upright).model
    model, cfg, _ = build_model(load_config(None, ["model.frame=local", "model.frame_radius=0.25"]), upright)
    assert (cfg.model.frame, cfg.model.frame_radius) == ("local", 0.25) and model.cfg == cfg.model
    assert cfg.model.voxel_size == start.cfg.voxel_size  # the rest of the input is the checkpoint's
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in model.state_dict().items())
    _, kept, _ = build_model(TrainConfig(), upright)
    assert kept.model.frame == start.cfg.frame == "up"


def test_init_can_change_the_number_of_in_plane_rotations():
    """``model.net.num_rotations`` with --init: the same CNN on fewer rotated copies of each view
    (half the network's work at 2), the weights kept; other model.net settings are refused."""
    from mvdesc.checkpoint import BUNDLED, load_checkpoint

    upright = BUNDLED["upright"]  # 4 in-plane rotations
    start = load_checkpoint(upright).model
    assert start.cfg.net.num_rotations == 4
    model, cfg, _ = build_model(load_config(None, ["model.net.num_rotations=2"]), upright)
    assert cfg.model.net.num_rotations == model.cfg.net.num_rotations == 2 and model.cfg == cfg.model
    assert cfg.model.total_views == start.cfg.total_views // 2
    assert replace(cfg.model, net=start.cfg.net) == start.cfg  # nothing else moved
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in model.state_dict().items())
    with pytest.raises(InputError):
        build_model(load_config(None, ["model.net.num_rotations=2", "model.net.fusion=max"]), upright)


def test_init_applies_what_the_user_wrote_even_at_the_default_value(tmp_path):
    """``model.frame=up`` on a local-frame checkpoint, ``model.net.num_rotations=4`` on a 2-rotation
    one: values that equal the defaults, written by the user, so they apply (the CLI passes the keys
    it was given); settings not written stay the checkpoint's."""
    from mvdesc.checkpoint import BUNDLED
    from mvdesc.training.config import given_keys

    local = BUNDLED["local-frame"]
    assert load_checkpoint(local).model.cfg.frame == "local"
    written = ["model.frame=up"]
    _, moved, _ = build_model(load_config(None, written), local, given_keys(None, written))
    assert moved.model.frame == "up"
    _, kept, _ = build_model(load_config(None, []), local, given_keys(None, []))
    assert kept.model.frame == "local"
    two, _, _ = build_model(load_config(None, ["model.net.num_rotations=2"]), local)
    save_checkpoint(two, tmp_path / "two.safetensors")
    written = ["model.net.num_rotations=4"]
    back, cfg, _ = build_model(load_config(None, written), tmp_path / "two.safetensors", given_keys(None, written))
    assert back.cfg.net.num_rotations == cfg.model.net.num_rotations == 4 and cfg.model.frame == "local"
    conf = tmp_path / "c.toml"  # a config file's settings count as written too
    conf.write_text('lr = 1e-4\n[model]\nframe = "up"\n[model.render]\nimage_size = 32\n')
    assert given_keys(conf, ["epochs=2"]) == {"lr", "model.frame", "model.render.image_size", "epochs"}
    _, moved, _ = build_model(load_config(conf, []), local, given_keys(conf, []))
    assert moved.model.frame == "up"
    # a written render setting the checkpoint does not have is refused, even at the default's value
    written = ["model.render.image_size=64"]  # the default; the checkpoint draws 32x32 views
    with pytest.raises(InputError, match="image_size"):
        build_model(load_config(None, written), local, given_keys(None, written))
