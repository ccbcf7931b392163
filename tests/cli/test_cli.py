"""The ``mvdesc`` command-line contract: describe, register, import-weights, info, the help texts,
and bad input as exit 2 with one ``error: <code>: <message>`` line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import open3d as o3d
import pytest
from typer.testing import CliRunner

from conftest import FRAGMENTS, WEIGHTS, assert_registered, need, redkitchen_counterparts, synthetic_scene
from mvdesc.cli import app
from mvdesc.threedmatch import read_gt_log
from plyfiles import binary_ply, representative_corpus

runner = CliRunner()


@pytest.fixture(scope="module")
def scene_ply(tmp_path_factory, scene):
    path = tmp_path_factory.mktemp("cli") / "scene.ply"
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene[::3].astype(np.float64)))
    o3d.io.write_point_cloud(str(path), pcd)
    return path


def test_describe_with_keypoint_files(tmp_path, scene_ply, tiny_checkpoint):
    (tmp_path / "k.txt").write_text("5\n0\n17\n")
    np.save(tmp_path / "k.npy", np.array([5, 0, 17]))
    outs = []
    for kfile in ("k.txt", "k.npy"):
        out = tmp_path / f"{kfile}.out.npy"
        res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / kfile),
                                  "--checkpoint", str(tiny_checkpoint), "--out", str(out)])
        assert res.exit_code == 0, res.output
        d = np.load(out)
        assert d.dtype == np.float32 and d.shape == (3, 32)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-5)
        outs.append(d)
    np.testing.assert_array_equal(outs[0], outs[1])
    # rows follow keypoint order
    (tmp_path / "rev.txt").write_text("17\n0\n5\n")
    out = tmp_path / "rev.npy"
    res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / "rev.txt"),
                              "--checkpoint", str(tiny_checkpoint), "--out", str(out)])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(np.load(out), outs[0][::-1], atol=1e-6)
    # the keypoint frame: each keypoint's own (for scans that are not upright) is another descriptor
    out = tmp_path / "local.npy"
    res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / "k.txt"),
                              "--checkpoint", str(tiny_checkpoint), "--out", str(out), "--frame", "local"])
    assert res.exit_code == 0, res.output
    assert np.load(out).shape == (3, 32) and not np.allclose(np.load(out), outs[0], atol=1e-3)
    res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / "k.txt"),
                              "--checkpoint", str(tiny_checkpoint), "--frame", "sideways"])
    assert res.exit_code == 2 and "--frame" in res.output


def test_describe_sampled_keypoints_are_saved(tmp_path, scene_ply, tiny_checkpoint):
    out = tmp_path / "d.npy"
    res = runner.invoke(app, ["describe", str(scene_ply), "--num-keypoints", "4", "--checkpoint",
                              str(tiny_checkpoint), "--out", str(out), "--precision", "bf16"])
    assert res.exit_code == 0, res.output
    kp = np.load(tmp_path / "d.keypoints.npy")
    assert np.load(out).shape == (4, 32) and len(set(kp.tolist())) == 4


def test_describe_errors_are_clear(tmp_path, scene_ply, tiny_checkpoint, monkeypatch):
    import mvdesc.model_file as C

    monkeypatch.setattr(C, "DEFAULT_CHECKPOINT", tmp_path / "no-bundled-default.safetensors")
    (tmp_path / "oob.txt").write_text("0\n99999999\n")
    res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / "oob.txt"),
                              "--checkpoint", str(tiny_checkpoint)])
    assert res.exit_code == 2 and "keypoint_out_of_range" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["describe", str(scene_ply), "--num-keypoints", "3"], env={"MVDESC_CHECKPOINT": ""})
    assert res.exit_code == 2 and "no checkpoint" in res.output
    res = runner.invoke(app, ["describe", str(tmp_path / "none.ply"), "--num-keypoints", "3",
                              "--checkpoint", str(tiny_checkpoint)])
    assert res.exit_code == 2 and "cloud_not_found" in res.output


def test_register_json_contract(tmp_path, scene_ply, tiny_checkpoint):
    (tmp_path / "k.txt").write_text("\n".join(str(i) for i in range(0, 400, 20)) + "\n")  # 20 keypoints
    out = tmp_path / "r.json"
    res = runner.invoke(app, ["register", str(scene_ply), str(scene_ply), "--source-keypoints", str(tmp_path / "k.txt"),
                              "--target-keypoints", str(tmp_path / "k.txt"), "--checkpoint", str(tiny_checkpoint),
                              "--seed", "7", "--json", str(out)])
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    written = json.loads(out.read_text())
    assert printed == written
    for key in ("transformation", "fitness", "inlier_rmse", "num_correspondences", "num_inliers", "stages"):
        assert key in printed
    t = np.array(printed["transformation"])
    assert t.shape == (4, 4) and np.allclose(t[3], [0, 0, 0, 1])
    assert printed["seed"] == 7 and printed["num_source_keypoints"] == 20
    # ICP refines by default and is kept: it does not lower the fit
    assert printed["success"] is True and printed["reason"] is None and printed["transform_source"] == "icp"
    assert np.allclose(t, np.eye(4), atol=1e-6)  # the same cloud and keypoints: the identity
    assert printed["stages"]["estimator"]["num_inliers"] == printed["num_inliers"] == 20
    assert printed["stages"]["icp"]["accepted"] is True and printed["evidence"]["overlap"] > 0.99
    assert 0 <= printed["confidence"] <= 1 and printed["evidence"]["inliers"] == 20
    res = runner.invoke(app, ["register", str(scene_ply), str(scene_ply), "--source-keypoints", str(tmp_path / "k.txt"),
                              "--target-keypoints", str(tmp_path / "k.txt"), "--checkpoint", str(tiny_checkpoint),
                              "--seed", "7", "--no-icp"])
    plain = json.loads(res.stdout)
    assert res.exit_code == 0 and plain["transform_source"] == "sc2" and plain["stages"]["icp"] is None
    # RANSAC's pose, checked by an ICP whose pose is not returned: it barely moves the identity
    check = plain["evidence"]["refinement"]
    assert plain["success"] is True and check["returned"] is False and check["translation_m"] < 0.005, plain["evidence"]
    assert printed["evidence"]["refinement"]["returned"] is True
    assert printed["evidence"]["free_space"] == 0.0  # the same cloud: nothing in front of what the sensor saw
    args = ["register", str(scene_ply), str(scene_ply), "--source-keypoints", str(tmp_path / "k.txt"),
            "--target-keypoints", str(tmp_path / "k.txt"), "--checkpoint", str(tiny_checkpoint), "--seed", "7"]
    res = runner.invoke(app, [*args, "--no-free-space-check", "--sensor-origin", "0.1,0,0"])
    assert res.exit_code == 0 and json.loads(res.stdout)["success"] is True, res.output
    res = runner.invoke(app, [*args, "--sensor-origin", "0,0"])
    assert res.exit_code == 2 and "--sensor-origin" in res.output
    # the estimator and its candidates are one flag each, reported with the estimator's stage time
    assert printed["estimator"]["name"] == "sc2" and printed["ransac"]["candidates"] == "both"
    assert {"estimator", "icp", "evidence"} <= set(printed["timing_s"])
    # what the network ran in, after auto (a network not listed for int8 or bf16: fp32)
    assert printed["network"]["precision"] == "fp32" and printed["network"]["engine"] in ("openvino", "torch")
    res = runner.invoke(app, [*args, "--estimator", "ransac", "--candidates", "mutual"])
    chosen = json.loads(res.stdout)
    assert res.exit_code == 0 and chosen["estimator"] == {**chosen["estimator"], "name": "ransac", "candidates": "mutual"}
    assert chosen["ransac"]["estimator"] == "ransac" and chosen["success"] is True
    res = runner.invoke(app, [*args, "--estimator", "teaser"])
    assert res.exit_code == 2 and "--estimator" in res.output


def test_register_failure_exits_3_with_one_line(tmp_path, scene_ply, tiny_checkpoint):
    """With 2 keypoints per cloud no registration exists: exit 3, one error line, the JSON still written."""
    (tmp_path / "k.txt").write_text("0\n5\n")
    out = tmp_path / "r.json"
    res = runner.invoke(app, ["register", str(scene_ply), str(scene_ply), "--source-keypoints", str(tmp_path / "k.txt"),
                              "--target-keypoints", str(tmp_path / "k.txt"), "--checkpoint", str(tiny_checkpoint),
                              "--json", str(out)])
    assert res.exit_code == 3, res.output
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert errors == [errors[0]] and errors[0].startswith("error: too_few_correspondences: ")
    written = json.loads(out.read_text())
    assert written["success"] is False and written["reason"] == "too_few_correspondences"
    assert written["transformation"] == np.eye(4).tolist()


def test_register_saves_aligned_source_and_plot(tmp_path, tiny_checkpoint, scene):
    """--save-aligned writes the source moved into the target's frame; --plot a PNG."""
    from scipy.spatial.transform import Rotation

    pts = scene[::3].astype(np.float64)
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("z", 20, degrees=True).as_matrix()
    truth[:3, 3] = [0.05, -0.02, 0.03]
    for name, p in (("src.ply", pts), ("tgt.ply", pts @ truth[:3, :3].T + truth[:3, 3])):
        o3d.io.write_point_cloud(str(tmp_path / name), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)))
    (tmp_path / "k.txt").write_text("\n".join(str(i) for i in range(0, 600, 25)) + "\n")
    res = runner.invoke(app, ["register", str(tmp_path / "src.ply"), str(tmp_path / "tgt.ply"),
                              "--source-keypoints", str(tmp_path / "k.txt"), "--target-keypoints", str(tmp_path / "k.txt"),
                              "--checkpoint", str(tiny_checkpoint), "--save-aligned", str(tmp_path / "out" / "aligned.ply"),
                              "--plot", str(tmp_path / "out" / "pair.png")])
    assert res.exit_code in (0, 3), res.output
    t = np.array(json.loads(res.stdout)["transformation"])
    aligned = np.asarray(o3d.io.read_point_cloud(str(tmp_path / "out" / "aligned.ply")).points)
    assert aligned.shape == pts.shape
    np.testing.assert_allclose(aligned, pts @ t[:3, :3].T + t[:3, 3], atol=1e-5)  # the returned transform, applied
    png = (tmp_path / "out" / "pair.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 5000


def test_device_cuda_without_cuda_is_one_line(tmp_path, scene_ply, tiny_checkpoint):
    """--device cuda on a CPU-only torch is one error line and exit 2, not a traceback."""
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    res = runner.invoke(app, ["describe", str(scene_ply), "--num-keypoints", "2", "--checkpoint", str(tiny_checkpoint),
                              "--device", "cuda"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: device_unavailable: "), res.output


def test_help_texts(monkeypatch):
    """The sampling default is in --help; '[service]' survives the help renderer (rich markup)."""
    from mvdesc.pipeline import DEFAULT_NUM_KEYPOINTS

    monkeypatch.setenv("COLUMNS", "200")
    res = runner.invoke(app, ["describe", "--help"])
    assert res.exit_code == 0 and f"{DEFAULT_NUM_KEYPOINTS} keypoints are sampled" in " ".join(res.output.split())
    res = runner.invoke(app, ["--help"])
    assert "pip install 'mvdesc[service]'" in res.output, res.output


COMMANDS = ("describe", "register", "import-weights", "info", "eval", "train", "synth", "fuse", "serve")


def test_every_command_is_listed_and_has_help(monkeypatch):
    """`mvdesc --help` lists the nine commands in order, each with its own --help; `mvdesc` alone
    prints the help and exits 2 (no command given)."""
    monkeypatch.setenv("COLUMNS", "200")
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    listed = [ln.split()[1] for ln in res.output.splitlines() if ln.startswith("│ ") and len(ln.split()) > 2
              and ln.split()[1] in COMMANDS]
    assert listed == list(COMMANDS), res.output
    for command in COMMANDS:
        res = runner.invoke(app, [command, "--help"])
        assert res.exit_code == 0 and f" {command} [OPTIONS]" in res.output, (command, res.output)
    assert runner.invoke(app, []).exit_code == 2


def real_pair_keypoints(tmp_path, count=64):
    """Keypoint files for the redkitchen pair: fragment-0 keypoints and their counterparts."""
    kp0, kp1, truth = redkitchen_counterparts(count)
    np.savetxt(tmp_path / "k0.txt", kp0, fmt="%d")
    np.save(tmp_path / "k1.npy", kp1)
    return truth


def test_register_real_pair_through_console_script(tmp_path):
    """The installed ``mvdesc`` entry point on real fragments (source = 1, target = 0)."""
    need(WEIGHTS, FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply")
    truth = real_pair_keypoints(tmp_path)
    exe = shutil.which("mvdesc") or f"{sys.executable} -m mvdesc.cli"
    cmd = exe.split() + [
        "register", str(FRAGMENTS / "cloud_bin_1.ply"), str(FRAGMENTS / "cloud_bin_0.ply"),
        "--source-keypoints", str(tmp_path / "k1.npy"), "--target-keypoints", str(tmp_path / "k0.txt"),
        "--checkpoint", str(WEIGHTS), "--seed", "0", "--json", str(tmp_path / "r.json"),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    # RANSAC + ICP (the default)
    assert out["transform_source"] == "icp"
    assert_registered(out["success"], out["transformation"], truth, 0.1, 0.01)


@pytest.mark.slow
def test_register_acceptance_500_keypoints(tmp_path):
    """``mvdesc register`` on the first 500 keypoints of each fragment of the shared pair."""
    need(WEIGHTS, FRAGMENTS / "cloud_bin_0.ply")
    for i in (0, 1):
        lines = list(dict.fromkeys((FRAGMENTS / f"cloud_bin_{i}.keypoints.txt").read_text().split()[:500]))
        (tmp_path / f"k{i}.txt").write_text("\n".join(lines) + "\n")  # each index once: mvdesc refuses repeats
    res = runner.invoke(app, [
        "register", str(FRAGMENTS / "cloud_bin_1.ply"), str(FRAGMENTS / "cloud_bin_0.ply"),
        "--source-keypoints", str(tmp_path / "k1.txt"), "--target-keypoints", str(tmp_path / "k0.txt"),
        "--checkpoint", str(WEIGHTS),
    ])
    assert res.exit_code == 0, res.output
    truth = read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]
    out = json.loads(res.stdout)
    assert_registered(out["success"], out["transformation"], truth, 0.1, 0.01)


def test_import_weights_and_info(tmp_path):
    need(WEIGHTS)
    out = tmp_path / "published.safetensors"
    res = runner.invoke(app, ["import-weights", str(WEIGHTS), str(out)])
    assert res.exit_code == 0, res.output
    digest = json.loads(res.stdout)["sha256"]
    res = runner.invoke(app, ["info", "--checkpoint", str(out)])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["sha256"] == digest and info["config"]["net"]["fusion"] == "soft"
    assert len(info["viewpoints"]["rho"]) == 8 and "3DMatch" in info["meta"]["trained_on"]


# --- bad input is exit 2 with one line; warnings on stderr ---------------------------------------

# one broken file per kind of refusal (tests/io runs the whole corpus through the reader the CLI calls)
CORPUS = representative_corpus(synthetic_scene()[::4])
SUBPROCESS_CASES = ("truncated_binary", "pcd_points_lie", "random_bytes")


def _corpus_file(tmp_path, case):
    m = CORPUS[case]
    path = tmp_path / m.filename
    path.write_bytes(m.data)
    (tmp_path / "k.txt").write_text("0\n")
    return m, path


def _one_error_line(text: str, m, path) -> None:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {m.library_code}: {path}: "), text
    assert m.says.lower() in lines[0].lower() and "Traceback" not in text


@pytest.mark.parametrize("case", list(CORPUS))
def test_malformed_corpus_through_the_cli(tmp_path, tiny_checkpoint, case):
    """A broken file is exit 2 with one `error: code: message` line and no output file."""
    m, path = _corpus_file(tmp_path, case)
    res = runner.invoke(app, ["describe", str(path), "--keypoints", str(tmp_path / "k.txt"),
                              "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "d.npy")])
    assert res.exit_code == 2, res.output
    _one_error_line(res.stderr, m, path)
    assert not (tmp_path / "d.npy").exists()


@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_malformed_files_through_the_console_script(tmp_path, tiny_checkpoint, case):
    m, path = _corpus_file(tmp_path, case)
    for args in (["describe", str(path), "--keypoints", str(tmp_path / "k.txt")],
                 ["register", str(path), str(path), "--num-keypoints", "4"]):
        proc = subprocess.run([sys.executable, "-m", "mvdesc.cli", *args, "--checkpoint", str(tiny_checkpoint)],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2 and proc.stdout == "", (args, proc.stdout, proc.stderr)
        _one_error_line(proc.stderr, m, path)


def test_truncated_real_fragment_is_refused(tmp_path):
    """A real fragment cut short (`head -c 1500000 cloud_bin_0.ply > t.ply`) is refused, naming its size."""
    need(FRAGMENTS / "cloud_bin_0.ply")
    (tmp_path / "t.ply").write_bytes((FRAGMENTS / "cloud_bin_0.ply").read_bytes()[:1_500_000])
    (tmp_path / "k.txt").write_text("0\n")
    res = runner.invoke(app, ["describe", str(tmp_path / "t.ply"), "--keypoints", str(tmp_path / "k.txt"),
                              "--checkpoint", "unused.safetensors"])
    assert res.exit_code == 2 and res.stderr.startswith("error: ply_malformed: ") and "258342 vertices" in res.stderr


def test_keypoint_rule_is_the_services(tmp_path, scene_ply, tiny_checkpoint):
    """An empty keypoint file and repeated indices are refused, with the codes the service uses."""
    (tmp_path / "empty.txt").write_text("\n")
    (tmp_path / "dup.txt").write_text("3\n0\n3\n")
    for kfile, code in (("empty.txt", "keypoints_empty"), ("dup.txt", "keypoint_duplicate")):
        res = runner.invoke(app, ["describe", str(scene_ply), "--keypoints", str(tmp_path / kfile),
                                  "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "d.npy")])
        assert res.exit_code == 2 and res.stderr.startswith(f"error: {code}: keypoints: "), res.output
    res = runner.invoke(app, ["register", str(scene_ply), str(scene_ply), "--source-keypoints", str(tmp_path / "dup.txt"),
                              "--checkpoint", str(tiny_checkpoint)])
    assert res.exit_code == 2 and res.stderr.startswith("error: keypoint_duplicate: source_keypoints: "), res.output


def test_more_keypoints_than_points_warns(tmp_path, scene, tiny_checkpoint):
    """`--num-keypoints 200` on an 8-point cloud describes its 8 points and says so on stderr."""
    path = tmp_path / "small.ply"
    path.write_bytes(binary_ply(scene[::500][:8]))
    res = runner.invoke(app, ["describe", str(path), "--num-keypoints", "200", "--checkpoint", str(tiny_checkpoint),
                              "--out", str(tmp_path / "d.npy")])
    assert res.exit_code == 0, res.output
    assert np.load(tmp_path / "d.npy").shape == (8, 32)
    assert "warning: cloud: 200 keypoints were requested but the cloud has only 8 points" in res.stderr
    assert res.stdout == ""


@pytest.mark.parametrize("seed", [0, 1])
def test_register_100_keypoints_reports_no_wrong_pose_as_success(tmp_path, seed):
    """100 sampled keypoints per cloud of the shared pair with the bundled default: few inliers can
    make a wrong pose look found. Whatever the model finds, success agrees with the pose being right."""
    need(FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply")
    truth = read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]
    res = runner.invoke(app, ["register", str(FRAGMENTS / "cloud_bin_1.ply"), str(FRAGMENTS / "cloud_bin_0.ply"),
                              "--num-keypoints", "100", "--seed", str(seed), "--json", str(tmp_path / "r.json")],
                        env={"MVDESC_CHECKPOINT": ""})
    out = json.loads((tmp_path / "r.json").read_text())
    assert res.exit_code == (0 if out["success"] else 3), res.output
    if out["success"]:
        assert_registered(True, out["transformation"], truth, 2.0, 0.05)
    else:  # the identity, and a reason
        assert out["reason"] in ("too_few_correspondences", "ransac_no_consensus", "insufficient_evidence")
        assert out["transformation"] == np.eye(4).tolist()


def test_a_register_process_imports_only_what_the_default_path_needs(tmp_path, scene_ply, tiny_checkpoint):
    """``mvdesc register`` as a user runs it, in a fresh process (after the checkpoint's first run,
    which exports its network with torch): none of the modules the default path has no use for,
    each a tenth of a second or more to import: Open3D (the neighbour lists of the normals and
    frames, and ICP, are mvdesc's own), scipy (the cloud tests' grid search stands in for its k-d
    trees), numba (the C kernels), torch, pydantic (Typer's validation layer from 0.29 on:
    pyproject keeps Typer below it) and multiprocessing's locks (tqdm's default lock)."""
    keys = tmp_path / "k.txt"
    keys.write_text("\n".join(str(i) for i in range(0, 3000, 15)) + "\n")
    cmd = [sys.executable, "-X", "importtime", "-m", "mvdesc.cli", "register", str(scene_ply), str(scene_ply),
           "--source-keypoints", str(keys), "--target-keypoints", str(keys), "--checkpoint", str(tiny_checkpoint),
           "--json", str(tmp_path / "r.json")]
    for _ in range(2):  # the first run exports the network (torch); the second is a user's every run
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, res.stderr[-3000:]
    imported = {ln.split("|")[-1].strip() for ln in res.stderr.splitlines() if ln.startswith("import time:")}
    assert "mvdesc.registration.core" in imported and "openvino" in imported  # the log is the real one
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["success"] and result["evidence"]["overlap"] > 0.9  # the cloud tests ran
    assert result["stages"]["icp"]["accepted"]  # and ICP
    for top in ("open3d", "scipy", "numba", "torch", "pydantic", "multiprocessing.synchronize"):
        assert not any(m == top or m.startswith(top + ".") for m in imported), top
