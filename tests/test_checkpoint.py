"""Checkpoint format: round trip, integrity checks, published-weight import."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from conftest import WEIGHTS, need
from mvdesc.checkpoint import (
    CheckpointError,
    import_published,
    load_checkpoint,
    load_model,
    save_checkpoint,
    state_sha256,
)
from mvdesc.config import ModelConfig, NetConfig, RenderConfig
from mvdesc.network import MVDescModel


def test_round_trip_preserves_config_weights_and_outputs(tmp_path, scene):
    torch.manual_seed(0)
    cfg = ModelConfig(render=RenderConfig(viewpoints="orbit"), net=NetConfig(fusion="max", desc_dim=16), default_radius=0.03)
    model = MVDescModel(cfg).eval()
    path = tmp_path / "m.safetensors"
    digest = save_checkpoint(model, path, {"trained_on": "unit test", "metrics": {"fmr": 0.5}})
    loaded = load_checkpoint(path)
    assert loaded.sha256 == digest == state_sha256(model.state_dict())
    assert loaded.model.cfg == cfg
    assert loaded.meta["trained_on"] == "unit test" and loaded.meta["metrics"] == {"fmr": 0.5}
    assert "created" in loaded.meta and "mvdesc_version" in loaded.meta
    for (k1, v1), (k2, v2) in zip(model.state_dict().items(), loaded.model.state_dict().items()):
        assert k1 == k2 and torch.equal(v1, v2)
    pts = torch.from_numpy(scene[::6])
    idx = torch.tensor([3, 300])
    n = torch.tensor([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
    with torch.no_grad():
        assert torch.equal(model(pts, torch.full((len(pts),), 0.03), pts[idx], n),
                           loaded.model(pts, torch.full((len(pts),), 0.03), pts[idx], n))
    with safe_open(str(path), framework="pt") as f:
        header = f.metadata()
    assert header["format"] == "mvdesc-checkpoint" and json.loads(header["config"])["net"]["fusion"] == "max"


def test_tampered_tensors_fail_the_checksum(tmp_path):
    model = MVDescModel(ModelConfig())
    path = tmp_path / "m.safetensors"
    save_checkpoint(model, path)
    with safe_open(str(path), framework="pt") as f:
        header = f.metadata()
        state = {k: f.get_tensor(k) for k in f.keys()}
    state["embed.0.bias"] = state["embed.0.bias"] + 1e-3
    save_file(state, str(tmp_path / "bad.safetensors"), metadata=header)
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(tmp_path / "bad.safetensors")


def test_rejects_non_checkpoints(tmp_path):
    (tmp_path / "junk.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_model(tmp_path / "junk.safetensors")
    save_file({"x": torch.zeros(2)}, str(tmp_path / "other.safetensors"))
    with pytest.raises(CheckpointError, match="not an mvdesc checkpoint"):
        load_model(tmp_path / "other.safetensors")
    with pytest.raises(CheckpointError, match="no such"):
        load_model(tmp_path / "missing.safetensors")
    with pytest.raises(CheckpointError, match="expected one net_renderer"):
        load_model(tmp_path)  # a folder without the published files


def test_published_weights_import_bit_for_bit_with_every_key_used(tmp_path):
    need(WEIGHTS)
    model, meta = import_published(WEIGHTS)
    ours = model.state_dict()
    used = set()
    prefix = {"renderer": "renderer.", "cnn": "cnn.", "pool": "fusion.", "embed": "embed."}
    for part, pre in prefix.items():
        sd = torch.load(WEIGHTS / f"net_{part}_16.pth", map_location="cpu", weights_only=True)
        for k, v in sd.items():
            assert torch.equal(ours[pre + k], v), k
            assert ours[pre + k].dtype == v.dtype
            used.add(pre + k)
    assert used == set(ours)  # every file key used, every model tensor filled
    assert meta["epochs"] == {p: "16" for p in prefix}
    # the renderer's learned viewpoints are parameters (trainable), proj_mat a buffer
    names = {n for n, _ in model.named_parameters()}
    assert {"renderer.rho", "renderer.phi", "renderer.theta", "renderer.up"} <= names
    assert "renderer.proj_mat" not in names
    # and survive conversion into our format bit for bit
    path = tmp_path / "published.safetensors"
    save_checkpoint(model, path, meta)
    again = load_checkpoint(path)
    for k, v in again.model.state_dict().items():
        assert torch.equal(v, ours[k])
    assert again.sha256 == load_model(WEIGHTS).sha256


def test_published_folder_missing_a_part(tmp_path):
    need(WEIGHTS)
    for part in ("renderer", "cnn", "pool"):
        (tmp_path / f"net_{part}_16.pth").write_bytes((WEIGHTS / f"net_{part}_16.pth").read_bytes())
    with pytest.raises(CheckpointError, match="net_embed"):
        import_published(tmp_path)
