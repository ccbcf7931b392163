"""Keypoint frames from the data (mvdesc.ops.frames)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mvdesc.ops.frames import tangent_axes
from mvdesc.ops.normals import normals_near


def test_tangent_axes_are_unit_tangents_that_turn_with_the_cloud(scene):
    pts = scene[::3].astype(np.float64)
    kp = np.random.default_rng(1).choice(len(pts), 40, replace=False)
    nrm = normals_near(pts, pts[kp]).astype(np.float64)
    axes = tangent_axes(pts, pts[kp], nrm, 0.3).astype(np.float64)
    assert axes.shape == (40, 3)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-6)
    assert np.abs((axes * nrm).sum(1)).max() < 1e-5  # in the tangent plane
    rot = Rotation.from_euler("zyx", [30, 50, -20], degrees=True).as_matrix()
    turned = tangent_axes(pts @ rot.T, pts[kp] @ rot.T, nrm @ rot.T, 0.3).astype(np.float64)
    # the same axis, turned (sign included); a few keypoints on near-isotropic patches may flip
    agree = (turned * (axes @ rot.T)).sum(1)
    assert np.median(agree) > 0.9999 and np.mean(agree > 0.999) > 0.9


def test_tangent_axes_without_neighbours_fall_back_to_a_fixed_tangent():
    pts = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    axes = tangent_axes(pts, pts[:1], np.array([[0.0, 0.0, 1.0]]), 0.1)
    np.testing.assert_allclose(axes, [[1.0, 0.0, 0.0]], atol=1e-7)
    assert tangent_axes(pts, np.zeros((0, 3)), np.zeros((0, 3)), 0.1).shape == (0, 3)
