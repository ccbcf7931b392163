"""register_clouds(): both clouds described in one pipeline give the registration of the two
clouds described one after the other."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.checkpoint import load_checkpoint
from mvdesc.inference import describe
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
    # ICP: Open3D adds its partial sums in thread order, which moves the last digits run to run
    np.testing.assert_allclose(result.transformation, ref.transformation, rtol=0, atol=1e-9)
    assert (result.success, result.reason, result.transform_source) == (ref.success, ref.reason, ref.transform_source)
