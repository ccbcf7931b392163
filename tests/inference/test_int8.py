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


DEFAULT_NETWORK = "2ffe8482ac1672cda1fb8f147906529eb20dbd890a1263194f3212cdb72c49a7"  # the bundled default's network digest


def test_the_bundled_default_ships_its_int8_model_and_only_it_is_listed():
    from mvdesc.engines import selection
    from mvdesc.engines.cache import network_sha256

    assert network_sha256(load_model(None).model) == DEFAULT_NETWORK
    assert selection.INT8_NETWORKS == {DEFAULT_NETWORK}
    assert engines.int8.ships_int8(DEFAULT_NETWORK)
    assert not engines.int8.ships_int8("0" * 64)
    cal = (engines.int8.shipped_entry(DEFAULT_NETWORK) / "calibration.json").read_text()
    assert "/" not in cal.split('"source"')[1].split(",")[0]  # scene names, no paths of the machine that made it


@pytest.mark.parametrize("native", [False, True])
def test_auto_precision_is_int8_for_a_shipped_listed_network_where_int8_kernels_beat_fp32(monkeypatch, native):
    """``precision="auto"`` on the OpenVINO engine: int8 for a network of ``INT8_NETWORKS`` whose int8
    model ships, where the CPU's int8 kernels beat fp32 (VNNI, AMX int8 or AVX2); fp32 on a CPU
    without them, for a listed network that ships nothing, for any other network, on torch and on
    CUDA; explicit precisions kept."""
    from mvdesc.engines import selection

    feats = {**engines.cpu_features(), "fast_int8": native, "native_bf16": False}
    monkeypatch.setattr(selection, "cpu_features", lambda: feats)
    monkeypatch.setattr(selection, "openvino_available", lambda: True)
    want = "int8" if native else "fp32"
    assert engines.resolve_engine("auto", "auto", "cpu", DEFAULT_NETWORK) == ("openvino", want)
    assert engines.resolve_engine("auto", "fp32", "cpu", DEFAULT_NETWORK) == ("openvino", "fp32")
    assert engines.resolve_engine("torch", "auto", "cpu", DEFAULT_NETWORK) == ("torch", "fp32")
    assert engines.resolve_engine("auto", "auto", "cuda", DEFAULT_NETWORK) == ("torch", "fp32")
    assert engines.resolve_engine("auto", "auto", "cpu", "0" * 64) == ("openvino", "fp32")
    monkeypatch.setattr(selection, "INT8_NETWORKS", frozenset({DEFAULT_NETWORK, "1" * 64}))
    assert engines.resolve_engine("auto", "auto", "cpu", "1" * 64) == ("openvino", "fp32")  # listed, nothing ships


@needs_openvino
def test_shipped_int8_model_runs_without_nncf_or_a_first_run_and_holds_the_descriptors(tmp_path, monkeypatch):
    """On an empty engine cache, precision int8 of the bundled default reads the shipped model: the
    same bits from the torch model and from a checkpoint read without torch, unit descriptors within
    the fidelity bar of torch fp32 (median cosine >= 0.99, min >= 0.95), and ``auto`` gives those bits
    where it chooses int8."""
    monkeypatch.setenv(engines.CACHE_ENV, str(tmp_path / "cache"))
    cloud = _cloud(seed=12)
    kp = np.random.default_rng(5).choice(len(cloud), 48, replace=False)
    loaded, mf = load_model(None), read_model_file(None)
    st = DescribeStats()
    q = describe(cloud, kp, loaded, precision="int8", stats=st)
    assert st.extra["precision"] == "int8"
    assert np.array_equal(describe(cloud, kp, mf, precision="int8"), q)
    ref = describe(cloud, kp, loaded, engine="torch", precision="fp32")
    cos = (q * ref).sum(1)
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-5)
    assert np.median(cos) >= 0.99 and cos.min() >= 0.95, (np.median(cos), cos.min())
    assert not np.array_equal(q, ref)
    st = DescribeStats()
    auto = describe(cloud, kp, loaded, stats=st)
    assert np.array_equal(auto, q if st.extra["precision"] == "int8" else describe(cloud, kp, loaded, precision="fp32"))
    assert st.extra["precision"] == ("int8" if engines.cpu_features()["fast_int8"] else "fp32")


@needs_openvino
def test_a_broken_or_foreign_shipped_copy_is_as_if_none_shipped(tmp_path):
    key = {"format": 1, "network_sha256": DEFAULT_NETWORK, "input": [8, 32, 32], "rotations": 2, "fusion": "soft",
           "int8": engines.int8.RECIPE}
    entry = engines.int8.shipped_entry(DEFAULT_NETWORK, tmp_path)
    entry.mkdir(parents=True)
    assert engines.int8.shipped_int8(key, tmp_path) is None and not engines.int8.ships_int8(DEFAULT_NETWORK, tmp_path)
    (entry / "key.json").write_text('{"network_sha256": "%s", "int8": {"preset": "other"}}' % DEFAULT_NETWORK)
    assert not engines.int8.ships_int8(DEFAULT_NETWORK, tmp_path)  # another recipe
    assert engines.int8.shipped_int8({**key, "input": [4, 32, 32]}) is None  # the real one, for another input shape
    assert engines.int8.shipped_int8(key) is not None


@needs_openvino
def test_auto_falls_back_to_fp32_where_no_int8_model_fits_the_input(monkeypatch):
    """The default's network with 4 of its 8 viewpoints has the listed network digest but another
    input shape, for which nothing ships: ``auto`` runs it in fp32 (an explicit int8 is refused)."""
    import dataclasses

    from mvdesc.checkpoint import MVDescModel
    from mvdesc.engines import selection

    monkeypatch.setattr(selection, "cpu_features", lambda: {**engines.cpu_features(), "fast_int8": True})
    base = load_model(None).model
    cfg = dataclasses.replace(base.cfg, render=dataclasses.replace(base.cfg.render, num_views=4))
    net = MVDescModel(cfg)
    sd = base.state_dict()
    for k in ("renderer.rho", "renderer.phi", "renderer.theta"):
        sd[k] = sd[k][:4].clone()
    net.load_state_dict(sd)
    net.eval()
    assert engines.network_engine(net, "auto", "auto").precision == "fp32"
    with pytest.raises(InputError) as e:
        engines.network_engine(net, "openvino", "int8")
    assert e.value.code == "engine_unavailable"


@needs_openvino
def test_ship_copies_a_cache_entry_with_scene_names_instead_of_paths(tmp_path):
    """``ship`` copies the int8 cache entry for a key to the shipped layout (the calibration's
    scene names, not the machine's paths), where ``shipped_int8`` reads it; no entry: refused."""
    import json
    import shutil

    from mvdesc.engines.cache import entry_path

    key = {"format": 1, "network_sha256": DEFAULT_NETWORK, "input": [8, 32, 32], "rotations": 2, "fusion": "soft",
           "mvdesc": "0", "torch": "0", "openvino": "0", "int8": engines.int8.RECIPE}
    cache, root = tmp_path / "cache", tmp_path / "shipped"
    with pytest.raises(InputError) as e:
        engines.int8.ship(key, cache, root)
    assert e.value.code == "engine_unavailable"
    entry = entry_path(cache, engines.int8.KIND, key)
    entry.mkdir(parents=True)
    for name in ("network.xml", "network.bin"):
        shutil.copyfile(engines.int8.shipped_entry(DEFAULT_NETWORK) / name, entry / name)
    (entry / "key.json").write_text(json.dumps(key, sort_keys=True))
    (entry / "calibration.json").write_text(json.dumps({"source": "/home/x/rooms/synth-a /home/x/rooms/synth-b", "stacks": 2}))
    dest = engines.int8.ship(key, cache, root)
    assert dest == engines.int8.shipped_entry(DEFAULT_NETWORK, root)
    assert json.loads((dest / "calibration.json").read_text())["source"] == "synth-a synth-b"
    assert engines.int8.ships_int8(DEFAULT_NETWORK, root)
    assert engines.int8.shipped_int8({**key, "openvino": "another"}, root) is not None  # tool versions do not matter
