"""register_clouds(): both clouds described in one pipeline, their canonical samples drawn once
and shared with the registration, give the registration of the two clouds described one after
the other, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.checkpoint import load_checkpoint
from mvdesc.inference import CachedCloud, DescribeOptions, describe
from mvdesc.ops.sampling import voxel_centroids
from mvdesc.pipeline import canonical_voxel, register_clouds
from mvdesc.registration import IcpOptions, RansacOptions, register
from tests.conftest import synthetic_scene


@pytest.fixture(scope="module")
def model(tiny_checkpoint):
    return load_checkpoint(tiny_checkpoint)


def test_register_clouds_is_register_of_each_clouds_descriptors(model):
    src_pts = synthetic_scene(seed=1)
    c, s = np.cos(0.2), np.sin(0.2)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    tgt_pts = (synthetic_scene(seed=2).astype(np.float64) @ rot.T + [0.05, 0.0, 0.02]).astype(np.float32)
    opts = RansacOptions(seed=3)
    result, src, tgt = register_clouds(src_pts, tgt_pts, model, num_keypoints=48, ransac=opts, progress=False)
    d_src = describe(src.cloud, src.keypoints, model, progress=False)
    d_tgt = describe(tgt.cloud, tgt.keypoints, model, progress=False)
    voxel = canonical_voxel(model)
    ref = register(src.cloud.points[src.keypoints], tgt.cloud.points[tgt.keypoints], d_src, d_tgt, opts,
                   IcpOptions(distance=opts.distance, voxel=voxel), source_cloud=src.cloud.points,
                   target_cloud=tgt.cloud.points, target_normals=tgt.cloud.normals, voxel=voxel)
    assert len(src.keypoints) == len(tgt.keypoints) == 48
    assert not np.array_equal(src.keypoints, tgt.keypoints)  # seeded apart: seed and seed + 1
    np.testing.assert_array_equal(result.correspondences, ref.correspondences)  # the same descriptors
    np.testing.assert_array_equal(result.estimate_fit.transformation, ref.estimate_fit.transformation)
    np.testing.assert_array_equal(result.transformation, ref.transformation)  # ICP on the shared samples: the same
    assert (result.success, result.reason, result.transform_source) == (ref.success, ref.reason, ref.transform_source)
    assert result.evidence == ref.evidence and result.icp == ref.icp


def test_the_drawn_samples_are_the_registrations(model):
    """Describing at the registration's voxel draws the canonical samples the cloud tests and ICP
    use: shared (kept by a CachedCloud), the registration is the one that makes its own."""
    src_pts = synthetic_scene(seed=1)
    tgt_pts = (synthetic_scene(seed=2).astype(np.float64) + [0.05, 0.0, 0.02]).astype(np.float32)
    opts, options = RansacOptions(seed=3), DescribeOptions(voxel_size=0.03)
    kept = CachedCloud(src_pts), CachedCloud(tgt_pts)
    result, src, tgt = register_clouds(*kept, model, options, num_keypoints=48, ransac=opts, progress=False)
    voxel = canonical_voxel(model, options)
    assert voxel == 0.03 and kept[0].sample(voxel) is not None and kept[0].sample(0.025) is None
    np.testing.assert_array_equal(kept[1].sample(voxel), voxel_centroids(tgt_pts, voxel))
    d_src = describe(src.cloud, src.keypoints, model, options, progress=False)
    d_tgt = describe(tgt.cloud, tgt.keypoints, model, options, progress=False)
    ref = register(src.cloud.points[src.keypoints], tgt.cloud.points[tgt.keypoints], d_src, d_tgt, opts,
                   IcpOptions(distance=opts.distance, voxel=voxel), source_cloud=src.cloud.points,
                   target_cloud=tgt.cloud.points, target_normals=tgt.cloud.normals, voxel=voxel)
    np.testing.assert_array_equal(result.transformation, ref.transformation)
    assert result.evidence == ref.evidence and result.icp == ref.icp and result.success == ref.success
