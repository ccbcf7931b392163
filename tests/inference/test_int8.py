"""Precision int8 (:mod:`mvdesc.engines.int8`): refused off the OpenVINO engine and without the
network's int8 model; once :func:`~mvdesc.engines.int8.quantise` has made it, describe() runs it,
the torch-free path gives the same bits, and the descriptors stay within the fidelity bar of
fp32 (median cosine >= 0.99, min >= 0.95) on a scene the calibration did not see."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import synthetic_scene
from mvdesc import engines
from mvdesc.checkpoint import load_model
from mvdesc.errors import InputError
from mvdesc.inference import DescribeStats, describe
from mvdesc.model_file import read_model_file
from mvdesc.ops.normals import estimate_normals
from mvdesc.pointcloud import PointCloud

needs_openvino = pytest.mark.skipif(not engines.openvino_available(), reason="openvino is not installed")


def test_int8_runs_on_the_openvino_engine_on_the_cpu_only():
    for engine, device in (("torch", "cpu"), ("auto", "cuda"), ("openvino", "cuda")):
        with pytest.raises(InputError) as e:
            engines.resolve_engine(engine, "int8", device)
        assert e.value.code == "bad_parameter" and "int8" in e.value.message
    if engines.openvino_available():
        assert engines.resolve_engine("auto", "int8", "cpu") == ("openvino", "int8")


@needs_openvino
def test_int8_without_its_model_is_refused_with_how_to_make_it(tiny_checkpoint):
    pts = synthetic_scene(seed=3)[::4]
    with pytest.raises(InputError) as e:
        describe(pts, [0, 10], load_model(tiny_checkpoint), precision="int8")
    assert e.value.code == "engine_unavailable" and "int8_fidelity" in e.value.message


def _cloud(seed: int) -> PointCloud:
    pts = synthetic_scene(seed=seed)[::2]
    return PointCloud(pts, estimate_normals(pts), "estimated")


@pytest.mark.slow  # a quantisation: about half a minute on 2 cores
@needs_openvino
def test_quantised_model_is_read_back_and_keeps_the_descriptors(tmp_path):
    pytest.importorskip("nncf", reason="making an int8 model needs nncf (pip install nncf)")
    from mvdesc.inference import frame_radius, view_input

    loaded = load_model(None)  # the bundled default: a trained network (a random one has no fidelity to keep)
    net = loaded.model
    calib_cloud = _cloud(seed=11)
    rng = np.random.default_rng(0)
    vi = view_input(calib_cloud, rng.choice(len(calib_cloud), 64, replace=False), voxel_size=net.cfg.voxel_size,
                    radius=net.cfg.default_radius, frame_radius=frame_radius(net.cfg))
    import torch

    pts, rad = torch.from_numpy(vi.points), torch.from_numpy(vi.radii)
    with torch.no_grad():
        stacks = net.render(pts, rad, torch.from_numpy(vi.centres), torch.from_numpy(vi.normals),
                            ups=None if vi.ups is None else torch.from_numpy(vi.ups), index=net.renderer.cloud_index(pts, rad))
    engines.int8.quantise(net, stacks.numpy(), source="tests: synthetic scene 11")

    test_cloud = _cloud(seed=12)
    kp = rng.choice(len(test_cloud), 48, replace=False)
    stats = DescribeStats()
    q = describe(test_cloud, kp, loaded, precision="int8", stats=stats)
    assert stats.extra["engine"] == "openvino" and stats.extra["precision"] == "int8"
    ref = describe(test_cloud, kp, loaded, engine="torch", precision="fp32")
    cos = (q * ref).sum(1)
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-5)
    assert np.median(cos) >= 0.99 and cos.min() >= 0.95, (np.median(cos), cos.min())
    assert not np.array_equal(q, describe(test_cloud, kp, loaded, precision="fp32"))  # int8 did run
    light = describe(test_cloud, kp, read_model_file(None), precision="int8")  # the torch-free path
    assert np.array_equal(light, q)
