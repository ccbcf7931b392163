"""Training augmentations (mvdesc.training.augment) keep the ground truth right."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from trainingdata import small_pose

from mvdesc.training.augment import (
    Augmentation,
    AugmentSettings,
    augment_fragment,
    axis_rotation,
    draw_augmentation,
    uniform_rotation,
)


def _pair(scene):
    """Fragment i = the scene, fragment j = the same points in another frame: p_i = T p_j, point k <-> k."""
    t = small_pose(np.random.default_rng(4), degrees=30, shift=0.5)
    pts_i = scene[::2].astype(np.float64)
    inv = np.linalg.inv(t)
    pts_j = pts_i @ inv[:3, :3].T + inv[:3, 3]
    return pts_i.astype(np.float32), pts_j.astype(np.float32), t


def _lift(rot):
    a = np.eye(4)
    a[:3, :3] = rot
    return a


@pytest.mark.parametrize("how", ["so3", "gravity", "voxel", "keep", "noise", "all"])
def test_a_rotated_and_downsampled_pair_still_aligns_under_its_moved_transform(scene, how):
    pts_i, pts_j, t = _pair(scene)
    kp = np.random.default_rng(1).choice(len(pts_i), 40, replace=False)
    s = {"so3": AugmentSettings(so3=1.0), "gravity": AugmentSettings(gravity=1.0), "voxel": AugmentSettings(voxel=1.0),
         "keep": AugmentSettings(keep=1.0), "noise": AugmentSettings(noise_max=0.003),
         "all": AugmentSettings(so3=0.5, gravity=1.0, voxel=0.5, keep=1.0, noise_max=0.003)}[how]
    rng = np.random.default_rng(7)
    for _ in range(4):
        aug_i, aug_j = draw_augmentation(rng, s), draw_augmentation(rng, s)
        ci, ki = augment_fragment(pts_i, None, kp, aug_i)
        cj, kj = augment_fragment(pts_j, None, kp, aug_j)
        moved = _lift(aug_i.rotation) @ t @ np.linalg.inv(_lift(aug_j.rotation))
        q_j = cj.points[kj].astype(np.float64) @ moved[:3, :3].T + moved[:3, 3]
        gap = np.linalg.norm(ci.points[ki] - q_j, axis=1)
        noise = max(aug_i.noise, aug_j.noise)
        assert gap.max() < 1e-5 + 8 * noise, (how, gap.max(), noise)
        for aug, cloud, src in ((aug_i, ci, pts_i), (aug_j, cj, pts_j)):
            # every augmented point lies on the rotated surface (within the noise and the voxel)
            turned = src @ aug.rotation.T.astype(np.float32)
            d, _ = cKDTree(turned).query(cloud.points)
            assert d.max() < 1e-5 + 8 * aug.noise + np.sqrt(3) * aug.voxel
            if aug.keep < 1 or aug.voxel > 0:
                assert len(cloud) < len(src)
            assert abs(np.linalg.det(aug.rotation) - 1) < 1e-9
    if how == "gravity":  # turned about the gravity axis only: the axis stays put
        axis = np.array(s.gravity_axis) / np.linalg.norm(s.gravity_axis)
        np.testing.assert_allclose(aug_i.rotation @ axis, axis, atol=1e-12)


def test_normals_turn_with_the_points_and_subsampling_keeps_keypoints(scene):
    pts = scene[::2]
    nrm = np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (len(pts), 1))
    kp = np.array([3, 400, 1000])
    rot = axis_rotation([1.0, 0.0, 0.0], np.pi / 2)
    cloud, k = augment_fragment(pts, nrm, kp, Augmentation(rot, keep=0.2, seed=3))
    np.testing.assert_allclose(cloud.normals[0], rot @ [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(cloud.points[k], pts[kp] @ rot.T.astype(np.float32), atol=1e-6)
    assert len(cloud) < 0.3 * len(pts)
    voxelled, kv = augment_fragment(pts, nrm, kp, Augmentation(np.eye(3), voxel=0.03))
    assert voxelled.normals is None  # re-estimated, as for a user's downsampled scan
    np.testing.assert_array_equal(voxelled.points[kv], pts[kp])


def test_draws_are_seeded_and_uniform_rotations_cover_so3():
    s = AugmentSettings(so3=1.0, voxel=0.5, keep=0.5, noise_max=0.002)
    a = [draw_augmentation(np.random.default_rng([5, k]), s) for k in range(3)]
    b = [draw_augmentation(np.random.default_rng([5, k]), s) for k in range(3)]
    assert all(np.array_equal(x.rotation, y.rotation) and x.voxel == y.voxel and x.seed == y.seed for x, y in zip(a, b))
    rng = np.random.default_rng(0)
    z = np.array([uniform_rotation(rng)[:, 2] for _ in range(4000)])
    assert np.abs(z.mean(0)).max() < 0.05 and abs((z[:, 2] > 0).mean() - 0.5) < 0.05  # the image of an axis is uniform
    off = draw_augmentation(np.random.default_rng(0), AugmentSettings())
    assert np.array_equal(off.rotation, np.eye(3)) and off.voxel == 0 and off.keep == 1 and off.noise == 0
