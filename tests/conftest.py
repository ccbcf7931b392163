"""Shared fixtures. Tests that need ../shared skip with a reason when it is missing."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("MVDESC_SHARED", ROOT.parent / "shared"))
WEIGHTS = SHARED / "weights" / "mvdesc-3dmatch"
FRAGMENTS = SHARED / "data" / "3dmatch" / "fragments" / "7-scenes-redkitchen"
GOLDEN = SHARED / "data" / "golden" / "redkitchen0_published.npz"


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow real-data check: run with --runslow (make test-slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def need(*paths: Path) -> None:
    """Skip the calling test unless every path exists."""
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        pytest.skip(f"needs ../shared (missing: {', '.join(missing)}); set MVDESC_SHARED to its location")


@pytest.fixture(scope="session")
def published_model():
    need(WEIGHTS)
    from mvdesc.checkpoint import load_model

    return load_model(WEIGHTS)


def synthetic_scene(seed: int = 0, spacing: float = 0.01) -> np.ndarray:
    """A small indoor-like scene (metres): a floor, two walls and a box, about 1 m across,
    on a jittered grid. Points are in a camera-like frame in front of the origin."""
    rng = np.random.default_rng(seed)
    g = np.arange(0.0, 1.0, spacing)
    u, v = np.meshgrid(g, g, indexing="ij")
    u, v = u.ravel(), v.ravel()
    floor = np.stack([u - 0.5, np.full_like(u, 0.5), v + 1.0], 1)
    back = np.stack([u - 0.5, v * 0.8 - 0.3, np.full_like(u, 2.0)], 1)
    side = np.stack([np.full_like(u, -0.5), v * 0.8 - 0.3, u + 1.0], 1)
    b = np.arange(0.0, 0.3, spacing)
    bu, bv = np.meshgrid(b, b, indexing="ij")
    bu, bv = bu.ravel(), bv.ravel()
    box_top = np.stack([bu - 0.1, np.full_like(bu, 0.2), bv + 1.3], 1)
    box_front = np.stack([bu - 0.1, bv + 0.2, np.full_like(bu, 1.3)], 1)
    box_side = np.stack([np.full_like(bu, 0.2), bv + 0.2, bu + 1.3], 1)
    pts = np.concatenate([floor, back, side, box_top, box_front, box_side])
    pts += rng.normal(scale=spacing * 0.1, size=pts.shape)
    return pts.astype(np.float32)


def assert_registered(success: bool, transformation, truth, max_deg: float, max_m: float) -> None:
    """A real-data registration test's verdict: ``success`` agrees with the pose being right
    (within 15 degrees and 30 cm of the truth), and the pose is within ``max_deg`` / ``max_m`` of
    it, thresholds set near the error measured for that test."""
    from mvdesc.registration import rotation_error_deg, translation_error

    deg, m = rotation_error_deg(np.asarray(transformation), truth), translation_error(np.asarray(transformation), truth)
    assert success == (deg < 15.0 and m < 0.30), (success, deg, m)
    assert deg < max_deg and m < max_m, (deg, m)


def redkitchen_counterparts(count: int, max_dist: float = 0.01):
    """The first ``count`` keypoints of redkitchen fragment 0 that have a point of fragment 1
    within ``max_dist`` of their true position, and those points: (kp0, kp1, T) with gt.log's
    ``p_0 = T p_1``."""
    from scipy.spatial import cKDTree

    from mvdesc.io import read_cloud, read_keypoints
    from mvdesc.threedmatch import read_gt_log

    need(FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply", FRAGMENTS / "gt.log")
    truth = read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]
    p0 = read_cloud(FRAGMENTS / "cloud_bin_0.ply").points
    p1 = read_cloud(FRAGMENTS / "cloud_bin_1.ply").points
    kp0 = read_keypoints(FRAGMENTS / "cloud_bin_0.keypoints.txt")
    inv = np.linalg.inv(truth)
    dist, nn = cKDTree(p1).query(p0[kp0] @ inv[:3, :3].T + inv[:3, 3])
    ok = dist < max_dist
    return kp0[ok][:count], nn[ok][:count], truth


@pytest.fixture(scope="session", autouse=True)
def _private_export_cache(tmp_path_factory):
    """The exported-network cache of this test session (and of the CLIs it starts): never the
    user's ~/.cache."""
    old = os.environ.get("MVDESC_CACHE_DIR")
    os.environ["MVDESC_CACHE_DIR"] = str(tmp_path_factory.mktemp("mvdesc-cache"))
    yield
    if old is None:
        os.environ.pop("MVDESC_CACHE_DIR", None)
    else:
        os.environ["MVDESC_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def scene() -> np.ndarray:
    return synthetic_scene()


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A randomly initialised default-config model saved as a checkpoint."""
    import torch

    from mvdesc.checkpoint import save_checkpoint
    from mvdesc.config import ModelConfig
    from mvdesc.network import MVDescModel

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "random.safetensors"
    save_checkpoint(MVDescModel(ModelConfig()), path, {"trained_on": "nothing (random init, tests)"})
    return path
