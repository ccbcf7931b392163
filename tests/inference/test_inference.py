"""describe(): the one inference path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvdesc.checkpoint import load_checkpoint
from mvdesc.errors import InputError
from mvdesc.inference import DescribeOptions, DescribeStats, describe, describe_clouds
from mvdesc.ops.normals import estimate_normals
from mvdesc.pointcloud import PointCloud


@pytest.fixture(scope="module")
def model(tiny_checkpoint):
    return load_checkpoint(tiny_checkpoint)


@pytest.fixture(scope="module")
def cloud(scene):
    pts = scene[::3]
    return PointCloud(pts, estimate_normals(pts), "estimated")


def test_batching_backend_and_order_do_not_change_results(model, cloud):
    kp = np.array([0, 50, 400, 1200, 2500, 3000, 10])
    ref = describe(cloud, kp, model, batch_size=32)
    assert ref.shape == (7, 32) and ref.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(ref, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(describe(cloud, kp, model, batch_size=2), ref, atol=1e-5)
    np.testing.assert_allclose(describe(cloud, kp, model, backend="torch"), ref, atol=1e-6)
    np.testing.assert_allclose(describe(cloud, kp[::-1], model), ref[::-1], atol=1e-5)
    assert not np.allclose(ref[0], ref[1])


def test_several_clouds_in_one_pipeline_give_each_its_own_bits(model, cloud):
    """describe_clouds(): one loop over both clouds' batches, the second cloud prepared on the
    rendering thread; each result is describe()'s for that cloud alone, and every cloud's
    keypoints are checked before any work."""
    other = PointCloud(cloud.points[::2].copy())  # no normals: estimated
    kp_a, kp_b = np.array([0, 50, 400, 1200, 2500, 10]), np.array([7, 70, 700])
    st = DescribeStats()
    a, b = describe_clouds([(cloud, kp_a), (other, kp_b)], model, DescribeOptions(batch_size=4), stats=st)
    np.testing.assert_array_equal(a, describe(cloud, kp_a, model, batch_size=4))
    np.testing.assert_array_equal(b, describe(other, kp_b, model, batch_size=4))
    assert st.keypoints == 9 and a.shape == (6, 32) and b.shape == (3, 32)
    bad = DescribeStats()
    with pytest.raises(InputError) as e:
        describe_clouds([(cloud, kp_a), (other, [len(other)])], model, stats=bad)
    assert e.value.code == "keypoint_out_of_range" and bad.render_s == 0 and bad.network_s == 0


def test_inputs_paths_arrays_and_stats(model, cloud, tmp_path):
    st = DescribeStats()
    from_array = describe(cloud.points, [3, 30], model, stats=st)  # normals estimated
    np.testing.assert_allclose(from_array, describe(cloud, [3, 30], model), atol=1e-5)
    assert st.keypoints == 2 and st.render_s > 0 and st.network_s > 0
    with pytest.raises(InputError) as e:  # one keypoint rule (issue 10): an empty list is refused everywhere
        describe(cloud, [], model)
    assert e.value.code == "keypoints_empty"
    pp = describe(cloud, [3, 30], model, radius="per-point")
    assert pp.shape == (2, 32) and not np.allclose(pp, from_array)
    far = describe(cloud, [3, 30], model, dist_factor=3.0)
    assert not np.allclose(far, from_array)


def test_the_local_frame_turns_with_the_cloud(model, cloud):
    """``frame="local"``: each keypoint's frame comes from its surface, so a rotated cloud gets the
    same descriptors (the tiny model draws the cloud as given: only rounding differs); the
    default frame follows the cloud's y axis and changes with the rotation."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("xyz", [40, -70, 25], degrees=True).as_matrix()
    turned = PointCloud((cloud.points.astype(np.float64) @ rot.T).astype(np.float32),
                        (cloud.normals.astype(np.float64) @ rot.T).astype(np.float32), "estimated")
    kp = np.random.default_rng(0).choice(len(cloud), 24, replace=False)
    up = (describe(cloud, kp, model) * describe(turned, kp, model)).sum(1)
    local = (describe(cloud, kp, model, frame="local") * describe(turned, kp, model, frame="local")).sum(1)
    assert np.median(local) > 0.9999 and np.median(local) > np.median(up) + 0.01, (np.median(local), np.median(up))
    np.testing.assert_array_equal(describe(cloud, kp, model, frame="up"), describe(cloud, kp, model))  # the default
    with pytest.raises(InputError, match="frame"):
        describe(cloud, [1], model, frame="sideways")
    with pytest.raises(InputError, match="frame_radius"):
        describe(cloud, [1], model, frame="local", frame_radius=0.0)


def test_a_model_trained_in_the_local_frame_describes_in_it(model, cloud):
    """``ModelConfig.frame`` is the frame the weights were trained in: describe() uses it unless
    the options name one; checkpoints from before the field load as the up frame."""
    from dataclasses import replace

    from mvdesc.checkpoint import LoadedModel
    from mvdesc.config import ModelConfig
    from mvdesc.network import MVDescModel

    net = MVDescModel(replace(model.model.cfg, frame="local", frame_radius=0.2)).eval()
    net.load_state_dict(model.model.state_dict())
    local_model = LoadedModel(net, "local-test")
    kp = [3, 300, 2000]
    np.testing.assert_array_equal(describe(cloud, kp, local_model),
                                  describe(cloud, kp, model, frame="local", frame_radius=0.2))
    np.testing.assert_array_equal(describe(cloud, kp, local_model, frame="up"), describe(cloud, kp, model))
    np.testing.assert_array_equal(describe(cloud, kp, local_model, frame_radius=0.3),
                                  describe(cloud, kp, model, frame="local"))
    assert not np.allclose(describe(cloud, kp, local_model), describe(cloud, kp, model), atol=1e-3)
    old = model.model.cfg.to_dict()
    del old["frame"], old["frame_radius"]
    assert ModelConfig.from_dict(old).frame == "up"
    assert ModelConfig.from_dict(local_model.model.cfg.to_dict()) == local_model.model.cfg
    for bad in (dict(frame="sideways"), dict(frame_radius=0.0), dict(frame_radius=float("nan"))):
        with pytest.raises(ValueError):
            replace(model.model.cfg, **bad)


def test_bf16_is_close_to_fp32(model, cloud):
    kp = [5, 500, 1500]
    a = describe(cloud, kp, model)
    b = describe(cloud, kp, model, precision="bf16")
    assert ((a * b).sum(1) > 0.98).all()


def test_bad_arguments(model, cloud):
    with pytest.raises(InputError, match="precision"):
        describe(cloud, [1], model, precision="fp8")
    with pytest.raises(InputError, match="device"):
        describe(cloud, [1], model, device="tpu")
    if not torch.cuda.is_available():
        with pytest.raises(InputError) as e:
            describe(cloud, [1], model, device="cuda")
        assert e.value.code == "device_unavailable"
    with pytest.raises(InputError) as e:
        describe(cloud, [len(cloud)], model)
    assert e.value.code == "keypoint_out_of_range"
    with pytest.raises(InputError):
        describe(cloud, [1], model, dist_factor=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_matches_cpu(model, cloud):
    kp = [5, 500, 1500]
    cpu = describe(cloud, kp, model)
    model.model.cuda()
    try:
        gpu = describe(cloud, kp, model, device="cuda")
    finally:
        model.model.cpu()
    assert ((cpu * gpu).sum(1) > 0.999).all()


def test_warm_up_compiles_the_upload_unit_check_too(tiny_checkpoint):
    """The first request of a warmed-up service pays no kernel compile: warm_up() loads the
    compiled renderer (not the numpy one a cold process uses for a few keypoints), and runs the
    units check every uploaded cloud gets (``scale_warning``, its own compiled kernels, about 1 s
    to compile or load), for float32 clouds as the readers give them. A fresh interpreter, so no
    other test has called those kernels first. With the ahead-of-time kernels there is nothing
    to load (tests/test_native.py)."""
    import os
    import subprocess
    import sys

    code = ("import sys; from mvdesc.ops import radii_kernels as k; from mvdesc.checkpoint import load_checkpoint; "
            "from mvdesc.inference import warm_up; from mvdesc.render.culling import kernels_loaded; "
            "assert not k.nearest_other.signatures and not kernels_loaded(); "
            "warm_up(load_checkpoint(sys.argv[1])); assert kernels_loaded(); "
            "sigs = k.nearest_other.signatures + k.project.signatures; "
            "print(sorted({str(s[0].dtype) for s in sigs}))")
    # numba's kernels: where the ahead-of-time ones (mvdesc._native) are not built
    res = subprocess.run([sys.executable, "-c", code, str(tiny_checkpoint)], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MVDESC_NATIVE": "0"})
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "['float32']"
