"""`mvdesc reconstruct` on the command line: bad input is exit 2 with its code and nothing
written; a run killed by SIGTERM mid-way resumes to the trajectory of an uninterrupted run."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mvdesc.cli import app

KEYPOINTS = 200  # the baseline fixture's count (conftest.py)


def _copy(scene: Path, dest: Path, fragments=(0, 1, 2, 3)) -> Path:
    dest.mkdir()
    for k in fragments:
        shutil.copy(scene / f"cloud_bin_{k}.ply", dest / f"cloud_bin_{k}.ply")
    return dest


def _bad_folders(scene: Path, tmp: Path):
    from mvdesc.io import read_cloud
    from mvdesc.io.ply import ply_bytes

    (tmp / "empty").mkdir()
    yield "empty", tmp / "empty", "no_fragments"
    yield "one", _copy(scene, tmp / "one", (0,)), "too_few_fragments"
    broken = _copy(scene, tmp / "broken")
    data = (broken / "cloud_bin_2.ply").read_bytes()
    (broken / "cloud_bin_2.ply").write_bytes(data[: len(data) // 2])  # truncated body
    yield "unreadable", broken, "ply_malformed"
    mixed = _copy(scene, tmp / "mixed")
    pts = read_cloud(mixed / "cloud_bin_1.ply").points
    (mixed / "cloud_bin_1.ply").write_bytes(ply_bytes(pts * 1000.0))  # one fragment in millimetres
    yield "mixed", mixed, "mixed_units"


def test_bad_input_exit_2_and_nothing_written(scene, tmp_path):
    runner = CliRunner()
    for name, folder, code in _bad_folders(scene, tmp_path):
        out = tmp_path / f"out-{name}"
        res = runner.invoke(app, ["reconstruct", str(folder), "--out", str(out), "--workers", "1"])
        assert res.exit_code == 2, (name, res.output)
        assert f"error: {code}:" in res.output, (name, res.output)
        assert not out.exists(), name


def test_sigterm_then_resume_equals_uninterrupted(baseline, scene, tmp_path):
    _, out1, cache = baseline
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "mvdesc.cli", "reconstruct", str(scene), "--out", str(out), "--num-keypoints",
           str(KEYPOINTS), "--workers", "1", "--cache-dir", str(cache), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list((out / "pairs").glob("*/[0-9]*.json")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    done = list((out / "pairs").glob("*/[0-9]*.json"))
    assert proc.returncode == 130, err
    assert "interrupted" in err and 1 <= len(done) < 6 and not (out / "trajectory.log").exists(), (len(done), err)
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert res.returncode == 0, res.stderr
    assert f"registering {6 - len(done)} of 6 pairs ({len(done)} done before)" in res.stderr
    assert (out / "trajectory.log").read_bytes() == (out1 / "trajectory.log").read_bytes()


@pytest.mark.parametrize("flag", [["--executor", "slurm"], ["--workers", "0"]])
def test_bad_flags(scene, tmp_path, flag):
    res = CliRunner().invoke(app, ["reconstruct", str(scene), "--out", str(tmp_path / "o"), *flag])
    assert res.exit_code == 2 and not (tmp_path / "o").exists()
