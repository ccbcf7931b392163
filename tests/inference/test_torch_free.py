"""The default path without torch: a checkpoint read as a ModelFile gives the torch model's bits,
and a process whose caches are warm imports neither torch nor Open3D (mvdesc.inference)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mvdesc import engines
from mvdesc.checkpoint import load_checkpoint
from mvdesc.inference import DescribeStats, describe
from mvdesc.model_file import CheckpointError, read_model_file

needs_openvino = pytest.mark.skipif(not engines.openvino_available(), reason="openvino is not installed")


def _run(cloud, kp, model, **kw):
    st = DescribeStats()
    return describe(cloud, kp, model, stats=st, progress=False, **kw), st.extra


def test_model_file_reads_what_load_checkpoint_loads(tiny_checkpoint, tmp_path):
    mf = read_model_file(tiny_checkpoint)
    lm = load_checkpoint(tiny_checkpoint)
    assert mf.sha256 == lm.sha256 and mf.model_id == lm.model_id and mf.cfg == lm.model.cfg and mf.meta == lm.meta
    state = lm.model.state_dict()
    assert sorted(mf.tensors) == sorted(state)
    assert all(np.array_equal(mf.tensors[k], state[k].numpy()) for k in state)
    bad = tmp_path / "bad.safetensors"
    data = bytearray(tiny_checkpoint.read_bytes())
    data[-5] ^= 0xFF  # a flipped bit in the last tensor
    bad.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        read_model_file(bad)
    with pytest.raises(CheckpointError, match="published weights"):
        read_model_file(tmp_path)


@needs_openvino
def test_model_file_gives_the_torch_models_bits(tiny_checkpoint, scene, tmp_path, monkeypatch):
    """Cold caches: the first ModelFile call falls back to torch (and warms the caches); the
    next runs without torch, with the same bits, in both keypoint frames; options that need
    torch take it."""
    monkeypatch.setenv("MVDESC_CACHE_DIR", str(tmp_path / "cache"))
    pts = scene[::3]
    kp = np.array([0, 50, 400, 1200, 2500, 3000, 10])
    lm = load_checkpoint(tiny_checkpoint)
    cold, extra = _run(pts, kp, read_model_file(tiny_checkpoint))
    assert not extra["torch_free"]
    for opts in (dict(), dict(frame="local"), dict(dist_factor=3.0, batch_size=3), dict(voxel_size=0.02)):
        ref, _ = _run(pts, kp, lm, **opts)
        got, extra = _run(pts, kp, read_model_file(tiny_checkpoint), **opts)
        assert extra["torch_free"], opts
        np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(cold, _run(pts, kp, lm)[0])
    mf = read_model_file(tiny_checkpoint)
    for opts in (dict(exact=True), dict(engine="torch"), dict(backend="torch")):
        got, extra = _run(pts, kp, mf, **opts)
        assert not extra["torch_free"], opts
        np.testing.assert_array_equal(got, _run(pts, kp, lm, **opts)[0])


PROCESS = textwrap.dedent("""
    import json, sys
    import numpy as np
    from mvdesc.inference import DescribeStats, describe
    from mvdesc.model_file import read_model_file
    st = DescribeStats()
    d = describe(sys.argv[1], [0, 7, 300], read_model_file(sys.argv[2]), stats=st, frame=sys.argv[4])
    np.save(sys.argv[3], d)
    print(json.dumps({"torch_free": st.extra["torch_free"], "torch": "torch" in sys.modules,
                      "open3d": "open3d" in sys.modules}))
""")
CLI = textwrap.dedent("""
    import sys
    from mvdesc.cli import app
    try:
        app(sys.argv[1:])
    except SystemExit as exc:
        print("exit", exc.code, "torch" in sys.modules, "open3d" in sys.modules)
""")


@needs_openvino
def test_a_warm_process_needs_neither_torch_nor_open3d(tiny_checkpoint, scene, tmp_path):
    from plyfiles import binary_ply

    env = {**os.environ, "MVDESC_CACHE_DIR": str(tmp_path / "cache")}
    cloud = tmp_path / "scene.ply"
    cloud.write_bytes(binary_ply(scene[::3].astype(np.float32)))
    lm = load_checkpoint(tiny_checkpoint)
    for frame, first in (("up", True), ("local", False)):
        out = tmp_path / f"d-{frame}.npy"
        args = [sys.executable, "-c", PROCESS, str(cloud), str(tiny_checkpoint), str(out), frame]
        if first:  # the machine's first run exports the network with torch
            assert json.loads(subprocess.run(args, env=env, check=True, capture_output=True, text=True).stdout)[
                "torch_free"] is False
        flags = json.loads(subprocess.run(args, env=env, check=True, capture_output=True, text=True).stdout)
        assert flags == {"torch_free": True, "torch": False, "open3d": False}
        np.testing.assert_array_equal(np.load(out), describe(cloud, [0, 7, 300], lm, frame=frame))
    (tmp_path / "kp.txt").write_text("0\n7\n300\n")
    res = subprocess.run([sys.executable, "-c", CLI, "describe", str(cloud), "--keypoints", str(tmp_path / "kp.txt"),
                          "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "cli.npy")],
                         env=env, check=True, capture_output=True, text=True)
    assert res.stdout.split() == ["exit", "0", "False", "False"], res.stdout + res.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "cli.npy"), describe(cloud, [0, 7, 300], lm))
