"""The bundled default checkpoint: ours (trained by `mvdesc train` on simulated scans), the
default of the CLI and the library, usable from a folder with no ../shared next to it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import WEIGHTS, synthetic_scene

ROOT = Path(__file__).resolve().parents[2]


BUNDLED = ("default", "local-frame", "upright")  # the package's checkpoints (mvdesc.checkpoint.BUNDLED)


def bundled(name: str = "default") -> Path:
    from mvdesc.checkpoint import BUNDLED

    if not BUNDLED[name].is_file():
        pytest.fail(f"the bundled checkpoint {BUNDLED[name].name} is missing from the package")
    return BUNDLED[name]


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_checkpoint_is_ours_and_says_how_it_was_made(name):
    from mvdesc.checkpoint import load_checkpoint
    from mvdesc.config import ModelConfig

    lm = load_checkpoint(bundled(name))
    meta = lm.meta
    chain = [meta]  # the checkpoint, then the checkpoint it was initialised from, ...
    while (chain[-1].get("init") or {}).get("meta"):
        chain.append(chain[-1]["init"]["meta"])
    for m in chain:  # every one ours: mvdesc train on simulated scans, the first from scratch
        assert m["source"] == "mvdesc train" and "redkitchen" not in json.dumps(m["data"]).lower()
    assert "mvdesc synth" in meta["trained_on"]  # the recipe of the whole lineage's data
    assert chain[-1]["init"] == {}
    assert meta["steps"] > 0 and meta["train_time_s"] > 0 and meta["hardware"]["cpus"] >= 1
    assert ModelConfig.from_dict(meta["config"]["model"]) == lm.model.cfg
    # the published architecture (8 learned views, soft-view pooling, 32-d) at 32x32 views, drawing a
    # 2.5 cm canonical sample of its input; the default on 2 in-plane rotations of each view instead of 4
    published_like = ModelConfig.from_dict(dict(lm.model.cfg.to_dict(), voxel_size=ModelConfig().voxel_size, frame="up",
                                                render=dict(lm.model.cfg.to_dict()["render"],
                                                            image_size=ModelConfig().render.image_size),
                                                net=dict(lm.model.cfg.to_dict()["net"],
                                                         num_rotations=ModelConfig().net.num_rotations)))
    assert published_like == ModelConfig() and lm.model.cfg.render.image_size == 32
    assert lm.model.cfg.voxel_size == 0.025
    # upright draws in the checkpoint's up frame (upright scans); the default and local-frame were
    # trained in the local keypoint frame (any orientation)
    assert lm.model.cfg.frame == ("up" if name == "upright" else "local")
    assert lm.model.cfg.net.num_rotations == (2 if name == "default" else 4)
    assert "/work/" not in json.dumps(meta) and "/home/" not in json.dumps(meta)  # no machine paths
    assert bundled(name).stat().st_size < 20e6


def test_bundled_checkpoints_load_by_name(tmp_path, monkeypatch):
    """``--checkpoint local-frame`` / ``load_model("local-frame")``: a bundled checkpoint by name,
    unless a file or folder of that name is there (a path always wins)."""
    from mvdesc.checkpoint import BUNDLED as FILES
    from mvdesc.checkpoint import NoCheckpoint, load_model, resolve_checkpoint

    for name in BUNDLED:
        assert resolve_checkpoint(name) == bundled(name)
    assert load_model("local-frame").model.cfg.frame == "local"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "default").mkdir()  # a folder named like a bundled checkpoint: the path is meant
    assert resolve_checkpoint("default") == Path("default")
    monkeypatch.setenv("MVDESC_CHECKPOINT", "local-frame")
    assert resolve_checkpoint() == bundled("local-frame")
    monkeypatch.setitem(FILES, "local-frame", tmp_path / "absent.safetensors")  # an installation without it
    with pytest.raises(NoCheckpoint, match="no bundled 'local-frame'"):
        resolve_checkpoint("local-frame")


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_checkpoint_is_not_the_published_weights(name):
    from mvdesc.checkpoint import import_published, load_checkpoint

    if not WEIGHTS.exists():
        pytest.skip(f"the published weights are not here ({WEIGHTS.name}): nothing to compare with")
    ours = load_checkpoint(bundled(name)).model.state_dict()
    published, _ = import_published(WEIGHTS)
    for k, v in published.state_dict().items():
        if v.numel() > 16 and v.shape == ours[k].shape:  # every learned tensor differs (not copied, not scaled)
            cos = torch.nn.functional.cosine_similarity(v.flatten().double(), ours[k].flatten().double(), dim=0)
            assert abs(float(cos)) < 0.5, k
    assert ours["embed.0.weight"].shape != published.state_dict()["embed.0.weight"].shape  # 32x32 views: 4x4 kernel


def _write_ply(path: Path, pts: np.ndarray) -> None:
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
    assert o3d.io.write_point_cloud(str(path), pc)


def _mvdesc(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MVDESC_CHECKPOINT", "MVDESC_SHARED")}
    return subprocess.run([sys.executable, "-m", "mvdesc.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def test_describe_and_register_need_no_checkpoint_and_no_shared(tmp_path):
    bundled()
    work = tmp_path / "nowhere" / "project"  # no ../shared beside it
    work.mkdir(parents=True)
    pts = synthetic_scene(seed=3, spacing=0.015)
    _write_ply(work / "a.ply", pts)
    angle = np.radians(10.0)
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    truth = np.eye(4)
    truth[:3, :3], truth[:3, 3] = rot, [0.2, -0.1, 0.05]  # b = T a
    _write_ply(work / "b.ply", pts @ rot.T + truth[:3, 3])

    res = _mvdesc(["describe", "a.ply", "--num-keypoints", "100", "--out", "a.npy"], work)
    assert res.returncode == 0, res.stderr[-2000:]
    desc = np.load(work / "a.npy")
    assert desc.shape == (100, 32) and np.allclose(np.linalg.norm(desc, axis=1), 1, atol=1e-4)

    res = _mvdesc(["register", "a.ply", "b.ply", "--num-keypoints", "300", "--json", "r.json"], work)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    out = json.loads((work / "r.json").read_text())
    from mvdesc.registration import rotation_error_deg, translation_error

    est = np.array(out["transformation"])
    assert out["success"], out["reason"]
    assert rotation_error_deg(est, truth) < 5 and translation_error(est, truth) < 0.1, est


@pytest.mark.slow  # simulates a 2-fragment room and registers it at 1000 keypoints: a few minutes on 2 cores
def test_make_demo_runs_without_shared(tmp_path):
    if not (ROOT / ".venv" / ".installed").is_file():
        pytest.skip("make demo runs in the project's .venv (make setup)")
    out = tmp_path / "out"
    proc = subprocess.run(["make", "-s", "demo", f"SHARED={tmp_path / 'no-shared'}", f"OUT={out}"], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "not found: making a simulated pair" in proc.stdout
    assert "within 5 deg / 10 cm" in proc.stdout and "NOT within" not in proc.stdout
    result = json.loads((out / "synth_1_to_0.json").read_text())
    assert result["success"] and result["num_correspondences"] > 0


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_checkpoint_beats_a_random_model_of_its_config_on_a_held_out_simulated_pair(tmp_path, name):
    """Training taught it something: on a room of a seed no checkpoint saw (generated here, small),
    a bundled checkpoint's inlier ratio on the same keypoints is well above that of a randomly
    initialised model of the same configuration (the same describe path, the same keypoints). Those
    trained in the local frame keep it with fragment 1 turned (any rotation: its frame comes from the data)."""
    from mvdesc.checkpoint import LoadedModel, load_checkpoint
    from mvdesc.fusion import FusionParams
    from mvdesc.inference import describe
    from mvdesc.io import read_cloud
    from mvdesc.network import MVDescModel
    from mvdesc.ops.keypoints import sample_keypoints
    from mvdesc.protocol import inlier_ratio, match_inliers
    from mvdesc.registration import mutual_matches
    from mvdesc.synth import DepthCamera, SynthConfig, generate
    from mvdesc.threedmatch import read_gt_log

    lm = load_checkpoint(bundled(name))
    torch.manual_seed(5)
    random_model = LoadedModel(MVDescModel(lm.model.cfg).eval(), "random")
    cfg = SynthConfig(scenes=1, seed=9002, fragments_per_scene=2, frames_per_fragment=20, kinds=("office",))
    generate(tmp_path, cfg, DepthCamera().scaled(0.5), FusionParams.for_voxel(0.01, 0.03))
    scene = tmp_path / "synth-s9002-0000"
    truth = read_gt_log(scene / "gt.log")[(0, 1)]
    c0, c1 = read_cloud(scene / "cloud_bin_0.ply"), read_cloud(scene / "cloud_bin_1.ply")
    k0, k1 = sample_keypoints(len(c0), 300, 0), sample_keypoints(len(c1), 300, 1)
    ratios, target = {}, {}
    for label, model in (("bundled", lm), ("random", random_model)):
        target[label], d1 = describe(c0, k0, model, progress=False), describe(c1, k1, model, progress=False)
        m = mutual_matches(d1, target[label])  # source = fragment 1, target = fragment 0
        ratios[label] = inlier_ratio(match_inliers(c1.points[k1], c0.points[k0], m, truth))
    assert ratios["bundled"] >= 2 * ratios["random"] and ratios["bundled"] >= ratios["random"] + 0.05, ratios
    if lm.model.cfg.frame == "local":
        from scipy.spatial.transform import Rotation

        from mvdesc.pointcloud import PointCloud

        turn = Rotation.from_euler("zyx", [70, -40, 120], degrees=True).as_matrix()
        turned = PointCloud((c1.points.astype(np.float64) @ turn.T).astype(np.float32))
        m = mutual_matches(describe(turned, k1, lm, progress=False), target["bundled"])
        ratios["turned"] = inlier_ratio(match_inliers(c1.points[k1], c0.points[k0], m, truth))  # same points, unturned
        assert ratios["turned"] >= 0.8 * ratios["bundled"], ratios
