"""The torch-free cameras give torch's matrices bit for bit (mvdesc.render.numpy_cameras)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvdesc.checkpoint import BUNDLED, load_model
from mvdesc.config import RenderConfig
from mvdesc.render import MultiViewRenderer
from mvdesc.render import numpy_cameras as npc


def _numpy_mvp(renderer: MultiViewRenderer, centers, normals, dist_factor=1.0, ups=None) -> np.ndarray:
    t = renderer.viewpoint_trig()
    eye = npc.eye_positions(t["rho"], t["sin_phi"], t["cos_phi"], t["sin_theta"], t["cos_theta"], dist_factor)
    up = t["up"] if ups is None else ups
    return npc.camera_matrices(centers, normals, eye, up, t["proj_mat"])


def _torch_mvp(renderer: MultiViewRenderer, centers, normals, dist_factor=1.0, ups=None) -> np.ndarray:
    with torch.no_grad():
        return renderer.camera_matrices(torch.from_numpy(centers), torch.from_numpy(normals), dist_factor,
                                        None if ups is None else torch.from_numpy(ups)).numpy()


def _keypoints(n: int, seed: int):
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-3, 3, (n, 3)).astype(np.float32)
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return centers, normals


def _renderers():
    out = [MultiViewRenderer(RenderConfig(init_seed=s, num_views=v)) for s, v in ((1, 8), (2, 12), (3, 32))]
    for name in ("default", "upright"):
        if BUNDLED[name].is_file():
            out.append(load_model(name).model.renderer)
    return out


@pytest.mark.parametrize("dist_factor", [1.0, 3.0])
def test_camera_matrices_equal_torch_bit_for_bit(dist_factor):
    centers, normals = _keypoints(2000, 0)
    for r in _renderers():
        np.testing.assert_array_equal(_numpy_mvp(r, centers, normals, dist_factor),
                                      _torch_mvp(r, centers, normals, dist_factor))


def test_per_keypoint_ups_and_degenerate_frames_equal_torch():
    """Normals along the up vector (either sign, exactly and within the parallel threshold) take
    the tilted up in both; per-keypoint ups (the local frame) too."""
    r = _renderers()[-1]
    centers, normals = _keypoints(300, 1)
    up = r.viewpoint_trig()["up"]
    u = up / np.linalg.norm(up)
    tilt = np.cross(u, [0.3, 0.1, 0.9]).astype(np.float32)
    normals[:4] = [u, -u, u + 2e-4 * tilt, -u + 5e-4 * tilt]
    normals[:4] /= np.linalg.norm(normals[:4], axis=1, keepdims=True)
    np.testing.assert_array_equal(_numpy_mvp(r, centers, normals), _torch_mvp(r, centers, normals))
    rng = np.random.default_rng(2)
    ups = rng.normal(size=(300, 3)).astype(np.float32)
    ups[:2] = normals[:2]  # a keypoint's up along its own normal
    ups[2] = -normals[2]
    np.testing.assert_array_equal(_numpy_mvp(r, centers, normals, ups=ups), _torch_mvp(r, centers, normals, ups=ups))


def test_helpers_equal_torch_on_random_vectors():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(100_000, 3)).astype(np.float32)
    b = rng.normal(size=(100_000, 3)).astype(np.float32)
    ta, tb = torch.from_numpy(a), torch.from_numpy(b)
    np.testing.assert_array_equal(npc.vector_norm(a), torch.linalg.vector_norm(ta, dim=-1).numpy())
    np.testing.assert_array_equal(npc.normalize(a), torch.nn.functional.normalize(ta, dim=-1).numpy())
    np.testing.assert_array_equal(npc.cross(a, b), torch.cross(ta, tb, dim=-1).numpy())
