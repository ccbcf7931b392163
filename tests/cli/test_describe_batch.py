"""``mvdesc describe --out-dir``: many clouds, one set of files each, the same descriptors as the
single-cloud command; a rerun resumes, other settings are refused, bad input is exit 2 with a
code and never a half-written file."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
from typer.testing import CliRunner

from mvdesc.cli import app

runner = CliRunner()


def _write(path, points):
    path.parent.mkdir(parents=True, exist_ok=True)
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64))))
    return path


@pytest.fixture
def corpus(tmp_path, scene):
    """Two clouds in a folder (with a non-cloud file beside them) and one more elsewhere."""
    folder = tmp_path / "scans"
    _write(folder / "a.ply", scene[::3])
    _write(folder / "b.pcd", scene[1::3])
    (folder / "notes.txt.bak").write_text("not a cloud")
    return folder, _write(tmp_path / "other" / "c.ply", scene[2::3])


def _run(*args):
    return runner.invoke(app, ["describe", *map(str, args)])


def test_batch_equals_single_cloud_and_resumes(tmp_path, corpus, tiny_checkpoint):
    folder, extra = corpus
    out = tmp_path / "out"
    ck = ("--checkpoint", tiny_checkpoint)
    res = _run(folder, extra, "--out-dir", out, "--num-keypoints", 6, "--seed", 3, *ck)
    assert res.exit_code == 0, res.output
    assert "3 clouds described, 0 already finished, 0 failed" in res.output
    single = _run(folder / "b.pcd", "--num-keypoints", 6, "--seed", 3, "--out", tmp_path / "b.npy", *ck)
    assert single.exit_code == 0, single.output
    np.testing.assert_array_equal(np.load(out / "b.mvdesc.npy"), np.load(tmp_path / "b.npy"))
    np.testing.assert_array_equal(np.load(out / "b.mvdesc.keypoints.npy"), np.load(tmp_path / "b.keypoints.npy"))
    rec = json.loads((out / "c.mvdesc.json").read_text())
    assert rec["cloud"] == str(extra) and rec["keypoints"] == 6 and rec["descriptor_dim"] == 32
    assert np.load(out / "a.mvdesc.npy").shape == (6, 32) and np.load(out / "a.mvdesc.keypoints.npy").dtype == np.int64
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left

    again = _run(folder, extra, "--out-dir", out, "--num-keypoints", 6, "--seed", 3, *ck)
    assert again.exit_code == 0 and "0 clouds described, 3 already finished" in again.output
    points = np.asarray(o3d.io.read_point_cloud(str(folder / "a.ply")).points)
    _write(folder / "a.ply", points[:-50])  # a cloud that changed is described again
    changed = _run(folder, extra, "--out-dir", out, "--num-keypoints", 6, "--seed", 3, *ck)
    assert changed.exit_code == 0 and "1 clouds described, 2 already finished" in changed.output

    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = _run(folder, "--out-dir", out, "--num-keypoints", 7, *ck)
    assert other.exit_code == 2 and "error: out_settings_differ:" in other.output and "keypoints" in other.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_batch_with_keypoint_files(tmp_path, corpus, tiny_checkpoint):
    folder, _ = corpus
    kdir = tmp_path / "kp"
    kdir.mkdir()
    (kdir / "a.txt").write_text("4\n0\n9\n")
    np.save(kdir / "b.npy", np.array([2, 7]))
    out = tmp_path / "out"
    res = _run(folder, "--out-dir", out, "--keypoints", kdir, "--checkpoint", tiny_checkpoint)
    assert res.exit_code == 0, res.output
    np.testing.assert_array_equal(np.load(out / "a.mvdesc.keypoints.npy"), [4, 0, 9])
    single = _run(folder / "a.ply", "--keypoints", kdir / "a.txt", "--out", tmp_path / "a.npy", "--checkpoint", tiny_checkpoint)
    assert single.exit_code == 0, single.output
    np.testing.assert_array_equal(np.load(out / "a.mvdesc.npy"), np.load(tmp_path / "a.npy"))
    (kdir / "b.npy").unlink()  # a cloud without its keypoint file: refused before anything is written
    res = _run(folder, "--out-dir", tmp_path / "out2", "--keypoints", kdir, "--checkpoint", tiny_checkpoint)
    assert res.exit_code == 2 and "error: keypoints_not_found:" in res.output and not (tmp_path / "out2").exists()


def _one_error(res, code):
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {code}:"), res.output
    assert "Traceback" not in res.output


def test_batch_bad_input(tmp_path, corpus, tiny_checkpoint):
    folder, extra = corpus
    ck = ("--checkpoint", tiny_checkpoint)
    (tmp_path / "empty").mkdir()
    _one_error(_run(tmp_path / "empty", "--out-dir", tmp_path / "o1", *ck), "no_clouds")
    _one_error(_run(tmp_path / "missing.ply", "--out-dir", tmp_path / "o1", *ck), "cloud_not_found")
    _write(tmp_path / "dup" / "a.pcd", np.random.default_rng(0).random((50, 3)))
    _one_error(_run(folder, tmp_path / "dup", "--out-dir", tmp_path / "o1", *ck), "duplicate_output_name")
    assert not (tmp_path / "o1").exists()
    _one_error(_run(folder, "--out", tmp_path / "x.npy", "--out-dir", tmp_path / "o1", *ck), "bad_parameter")
    _one_error(_run(folder, *ck), "bad_parameter")  # a folder needs --out-dir
    _one_error(_run(extra, "--workers", 2, *ck), "bad_parameter")  # a batch flag without a batch
    import importlib.util

    no_cluster = "ray_connect_failed" if importlib.util.find_spec("ray") else "missing_extra"
    _one_error(_run(extra, "--out-dir", tmp_path / "o1", "--executor", "ray", "--ray-address", "127.0.0.1:1", *ck), no_cluster)
    assert not (tmp_path / "o1").exists()
    # one malformed cloud among good ones: the others are written, exit 2 with the bad file's code
    (folder / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                                       "property float z\nend_header\n1 2 3\n")
    out = tmp_path / "o2"
    res = _run(folder, "--out-dir", out, "--num-keypoints", 4, *ck)
    _one_error(res, "ply_malformed")
    assert "failed: broken: ply_malformed:" in res.output and "1 of 3 clouds not described" in res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["mvdesc-describe.json"] + [f"{n}.mvdesc{s}" for n in "ab" for s in (".npy", ".keypoints.npy", ".json")])
