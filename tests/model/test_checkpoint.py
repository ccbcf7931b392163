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


def test_checkpoints_are_written_0644_whatever_the_umask(tmp_path):
    """Issue 10 item 10: a checkpoint written as 0600 cannot be read by the image's uid 10001."""
    import os
    import stat

    old = os.umask(0o077)
    try:
        save_checkpoint(MVDescModel(ModelConfig()), tmp_path / "sub" / "m.safetensors")
    finally:
        os.umask(old)
    path = tmp_path / "sub" / "m.safetensors"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["m.safetensors"]  # no temporary file left
    load_checkpoint(path)


def test_import_weights_writes_a_world_readable_file(tmp_path):
    import os
    import stat

    from typer.testing import CliRunner

    from mvdesc.cli import app

    need(WEIGHTS)
    old = os.umask(0o077)
    try:
        res = CliRunner().invoke(app, ["import-weights", str(WEIGHTS), str(tmp_path / "p.safetensors")])
    finally:
        os.umask(old)
    assert res.exit_code == 0, res.output
    assert stat.S_IMODE((tmp_path / "p.safetensors").stat().st_mode) == 0o644


@pytest.fixture
def bundled(tmp_path, monkeypatch):
    """Point the bundled-default location at a temporary path (absent until a test writes it)."""
    import mvdesc.model_file as C

    path = tmp_path / "weights" / "default.safetensors"
    monkeypatch.setattr(C, "DEFAULT_CHECKPOINT", path)
    monkeypatch.delenv("MVDESC_CHECKPOINT", raising=False)
    return path


def test_default_checkpoint_absent_gives_no_checkpoint(bundled, tmp_path):
    from typer.testing import CliRunner

    from mvdesc.checkpoint import NoCheckpoint, default_checkpoint
    from mvdesc.cli import app

    assert default_checkpoint() is None
    with pytest.raises(NoCheckpoint) as e:
        load_model()
    assert e.value.code == "no_checkpoint" and "--checkpoint" in str(e.value) and "MVDESC_CHECKPOINT" in str(e.value)
    res = CliRunner().invoke(app, ["info"])
    assert res.exit_code == 2 and res.output.startswith("error: no_checkpoint: "), res.output
    res = CliRunner().invoke(app, ["serve"])
    assert res.exit_code == 2 and "no_checkpoint" in res.output, res.output


def test_default_checkpoint_present_is_the_default_everywhere(bundled, tiny_checkpoint):
    import json as _json
    import shutil

    from fastapi.testclient import TestClient
    from typer.testing import CliRunner

    from mvdesc.checkpoint import default_checkpoint
    from mvdesc.cli import app
    from mvdesc_service import Settings, create_app

    bundled.parent.mkdir()
    shutil.copy(tiny_checkpoint, bundled)
    assert default_checkpoint() == bundled
    lm = load_model()
    assert lm.path == str(bundled)
    res = CliRunner().invoke(app, ["info"])
    assert res.exit_code == 0 and _json.loads(res.stdout)["sha256"] == lm.sha256
    with TestClient(create_app(Settings(checkpoint=""))) as c:
        assert c.get("/v1/model").json()["model"]["sha256"] == lm.sha256


def test_bundled_default_is_package_data():
    from pathlib import Path

    import tomllib

    from mvdesc.checkpoint import DEFAULT_CHECKPOINT

    root = Path(__file__).resolve().parents[2]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())
    patterns = cfg["tool"]["setuptools"]["package-data"]["mvdesc"]
    rel = DEFAULT_CHECKPOINT.relative_to(root / "model" / "mvdesc")
    assert any(rel.match(p) for p in patterns), patterns


def test_cuda_on_a_cpu_machine_is_device_unavailable(tiny_checkpoint):
    from mvdesc.errors import InputError

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(InputError) as e:
        load_model(tiny_checkpoint, device="cuda")
    assert e.value.code == "device_unavailable"
