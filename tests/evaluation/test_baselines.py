"""The FPFH baseline: Open3D's histogram, described at query points against the support surface."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from conftest import synthetic_scene
from mvdesc.baselines import fpfh, fpfh_at, support_surface
from mvdesc.io import as_cloud
from mvdesc.ops.normals import with_normals
from mvdesc.pointcloud import PointCloud


@pytest.fixture(scope="module")
def cloud() -> PointCloud:
    return with_normals(as_cloud(synthetic_scene(seed=3, spacing=0.01)))


def test_fpfh_at_surface_points_is_open3ds_fpfh(cloud):
    """Queried at the support surface's own points, the histogram is Open3D's compute_fpfh_feature
    of that surface: same pair features, bins, 1/d^2 weights and hybrid search."""
    pts, nrm = support_surface(cloud, 0.025)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.normals = o3d.utility.Vector3dVector(nrm)
    ref = np.asarray(o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=0.125, max_nn=100)).data).T
    ours = fpfh_at(pts, nrm, pts, nrm, radius=0.125, max_nn=100)
    assert ours.shape == ref.shape == (len(pts), 33)
    assert np.abs(ref).sum(1).min() > 0
    np.testing.assert_allclose(ours, ref, atol=1e-4)


def test_fpfh_descriptors_do_not_depend_on_the_other_keypoints(cloud):
    """Keypoints a few cm apart lie in each other's 0.125 m support; each row must still be what
    that keypoint alone gives (the old keypoints-plus-surface computation failed this)."""
    rng = np.random.default_rng(0)
    centre = np.argmin(np.linalg.norm(cloud.points - cloud.points.mean(0), axis=1))
    near = np.argsort(np.linalg.norm(cloud.points - cloud.points[centre], axis=1))[:400]
    kp = rng.permutation(near)[:200]
    together = fpfh(cloud, kp)
    alone = np.concatenate([fpfh(cloud, [k]) for k in kp[:20]])
    assert together.shape == (200, 33) and together.dtype == np.float32
    np.testing.assert_array_equal(together[:20], alone)
    np.testing.assert_array_equal(fpfh(cloud, kp[::-1])[::-1], together)
    # each third is a histogram: SPFH (sums to 100) plus the normalised neighbour part (100)
    np.testing.assert_allclose(together.reshape(200, 3, 11).sum(2), 200.0, rtol=1e-4)


def test_fpfh_of_an_isolated_keypoint_is_zero_and_no_normals_is_an_error(cloud):
    far = np.concatenate([cloud.points, [[50.0, 50.0, 50.0]]]).astype(np.float32)
    nrm = np.concatenate([cloud.normals, [[0.0, 0.0, -1.0]]]).astype(np.float32)
    out = fpfh(as_cloud(far, nrm), [len(far) - 1, 0])
    assert not out[0].any() and out[1].any()
    with pytest.raises(ValueError, match="normals"):
        fpfh(as_cloud(cloud.points), [0])
