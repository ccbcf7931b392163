"""Small synthetic training scenes in the 3DMatch layout, with known ground truth.

Each scene is a floor, two walls and a few boxes (metres, on a jittered grid); fragment k
is the part of it inside a window that slides along x, moved into its own frame by a random
pose ``P_k`` (fragment -> world, a few degrees and centimetres from the identity, so the
fragment's origin stays where the sensor is). Ground truth: ``cloud_bin_k.info.txt`` (header
+ ``P_k``) and/or ``gt.log`` (``p_i = P_i^-1 P_j p_j``).

Also what the training tests share: their three scenes (:func:`write_training_scenes`), the
tiny config (:func:`tiny`, :func:`tiny_overrides`) and :func:`raises_code`.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SPACING = 0.03  # metres between the points of the training tests' scenes


def world_points(seed: int, spacing: float = 0.02) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = np.arange(0.0, 1.6, spacing)
    u, v = np.meshgrid(g, g, indexing="ij")
    u, v = u.ravel(), v.ravel()
    parts = [
        np.stack([u - 0.8, np.full_like(u, 0.6), v + 0.6], 1),  # floor (y down, as a camera frame)
        np.stack([u - 0.8, 0.6 - v * 0.6, np.full_like(u, 2.2)], 1),  # back wall
        np.stack([np.full_like(u, -0.8), 0.6 - v * 0.6, u + 0.6], 1),  # side wall
    ]
    for _ in range(3):  # boxes standing on the floor
        size = rng.uniform(0.15, 0.35, 3)
        corner = np.array([rng.uniform(-0.6, 0.5), 0.6 - size[1], rng.uniform(0.9, 1.8)])
        b = np.arange(0.0, 1.0, spacing / size.min())
        bu, bv = np.meshgrid(b, b, indexing="ij")
        bu, bv = bu.ravel(), bv.ravel()
        parts += [
            corner + np.stack([bu * size[0], np.zeros_like(bu), bv * size[2]], 1),  # top
            corner + np.stack([bu * size[0], bv * size[1], np.zeros_like(bu)], 1),  # front
            corner + np.stack([np.full_like(bu, size[0]), bv * size[1], bu * size[2]], 1),  # side
        ]
    pts = np.concatenate(parts)
    return pts + rng.normal(scale=spacing * 0.1, size=pts.shape)


def small_pose(rng: np.random.Generator, degrees: float = 8.0, shift: float = 0.1) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = math.radians(rng.uniform(-degrees, degrees))
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    pose = np.eye(4)
    pose[:3, :3] = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * (k @ k)
    pose[:3, 3] = rng.uniform(-shift, shift, 3)
    return pose


def write_scene(root: Path, name: str, fragments: int = 3, seed: int = 0, truth: str = "info",
                spacing: float = 0.02) -> dict[int, np.ndarray]:
    """Write one scene; returns the poses ``{k: P_k}``. ``truth``: "info", "gt" or "both"."""
    import open3d as o3d

    from mvdesc.threedmatch import write_gt_log

    rng = np.random.default_rng(seed)
    world = world_points(seed, spacing)
    folder = Path(root) / name
    folder.mkdir(parents=True, exist_ok=True)
    poses = {}
    for k in range(fragments):
        lo = -0.8 + 0.35 * k
        keep = (world[:, 0] >= lo) & (world[:, 0] <= lo + 1.0)
        pose = small_pose(rng)
        inv = np.linalg.inv(pose)
        local = world[keep] @ inv[:3, :3].T + inv[:3, 3]
        local = local + rng.normal(scale=spacing * 0.05, size=local.shape)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(local))
        o3d.io.write_point_cloud(str(folder / f"cloud_bin_{k}.ply"), pcd, write_ascii=False)
        if truth in ("info", "both"):
            rows = "\n".join(" ".join(f"{v:.12e}" for v in row) for row in pose)
            (folder / f"cloud_bin_{k}.info.txt").write_text(f"{name}\t{k}\t{50 * k}\t{50 * k + 49}\n{rows}\n")
        poses[k] = pose
    if truth in ("gt", "both"):
        gt = {(i, j): np.linalg.inv(poses[i]) @ poses[j] for i in range(fragments) for j in range(i + 1, fragments)}
        write_gt_log(folder / "gt.log", gt, fragments)
    return poses


def tiny_overrides(**extra) -> list[str]:
    """Settings that make a training step small: tiny views, few views, rotations and point pairs."""
    base = {"model.render.image_size": 16, "model.render.num_views": 4, "model.net.num_rotations": 2,
            "point_pairs": 4, "min_separation": 0.05, "progress": False, "val_keypoints": 40, "val_pairs": 1,
            "plots": False, "tensorboard": False}
    base.update(extra)
    import json

    return [f"{k}={json.dumps(v)}" for k, v in base.items()]


def write_training_scenes(root: Path) -> Path:
    """The training tests' data under ``root``: scene-a (info.txt truth), scene-b (gt.log) and
    scene-c (both; the validation scene of :func:`tiny`), three fragments each."""
    write_scene(root, "scene-a", 3, seed=0, truth="info", spacing=SPACING)
    write_scene(root, "scene-b", 3, seed=1, truth="gt", spacing=SPACING)
    write_scene(root, "scene-c", 3, seed=2, truth="both", spacing=SPACING)
    return root


def tiny(**extra):
    """A :class:`~mvdesc.training.TrainConfig` of :func:`tiny_overrides` validating on scene-c."""
    from mvdesc.training import load_config

    return load_config(None, tiny_overrides(val_scenes=["scene-c"], **extra))


@contextlib.contextmanager
def raises_code(code: str):
    """Expects an :class:`~mvdesc.errors.InputError` with ``code``."""
    from mvdesc.errors import InputError

    with pytest.raises(InputError) as err:
        yield
    assert err.value.code == code, (err.value.code, err.value.message)
