"""Evaluation: metric code on synthetic pairs with known answers, variants, caching, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from conftest import synthetic_scene
from mvdesc.cli import app
from mvdesc.evaluation import EvalConfig, Variant, evaluate, find_scenes, lmvcnn_describer
from mvdesc.evaluation import metrics as M
from mvdesc.evaluation.layout import resolve_keypoints
from mvdesc.threedmatch import read_gt_info, read_gt_log, write_gt_info, write_gt_log


class ToyDescriber:
    """Rotation- and translation-invariant: sorted distances to the 12 nearest neighbours."""

    name = "toy"
    key = "toy-v1"

    def __init__(self):
        self.calls = 0
        self.described = []  # keypoint count of every call

    def describe(self, cloud, keypoints, stats):
        self.calls += 1
        self.described.append(len(keypoints))
        d, _ = cKDTree(cloud.points).query(cloud.points[keypoints], k=13)
        stats.keypoints = len(keypoints)
        return d[:, 1:].astype(np.float32) * 10


def rigid(seed, scale=0.3):
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = np.random.default_rng(seed).uniform(-scale, scale, 3)
    return t


def write_ply(path, pts):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
    assert o3d.io.write_point_cloud(str(path), pcd)


def make_benchmark(root, n_fragments=3, with_info=True, seed=0):
    """A scene whose fragment k is the same points moved by M_k (so p_i = M_i M_j^-1 p_j)."""
    scene = root / "toy-scene"
    scene.mkdir(parents=True)
    g = np.random.default_rng(seed)
    pts = synthetic_scene(seed=seed, spacing=0.02) + g.normal(scale=0.002, size=(1, 3)).astype(np.float32)
    moves = [np.eye(4)] + [rigid(seed + k) for k in range(1, n_fragments)]
    for k, m in enumerate(moves):
        write_ply(scene / f"cloud_bin_{k}.ply", pts @ m[:3, :3].T + m[:3, 3])
    kp = np.sort(g.choice(len(pts), 150, replace=False))
    for k in range(n_fragments):
        np.savetxt(scene / f"cloud_bin_{k}.keypoints.txt", kp, fmt="%d")
    gt, info = {}, {}
    for i in range(n_fragments):
        for j in range(i + 1, n_fragments):
            gt[(i, j)] = moves[i] @ np.linalg.inv(moves[j])
            a = g.normal(size=(6, 6))
            info[(i, j)] = a @ a.T + 6 * np.eye(6)
    write_gt_log(scene / "gt.log", gt, n_fragments)
    if with_info:
        write_gt_info(scene / "gt.info", info, n_fragments)
    return scene, gt, info


def test_metric_functions_known_answers():
    assert M.feature_match_recall([0.05, 0.06, 0.2], 0.05) == pytest.approx(2 / 3)  # strict >
    assert M.feature_match_recall([0.05, 0.06, 0.2], 0.05, strict=False) == 1.0
    curve = M.recall_curve([0.0, 0.1, 0.3])
    assert len(curve) == 21 and curve[0] == pytest.approx(2 / 3) and curve[-1] == pytest.approx(1 / 3)
    info = np.diag([5000.0, 5000, 5000, 1, 1, 1])
    t = rigid(3)
    assert M.transformation_error(t, t, info) == pytest.approx(0.0, abs=1e-12)
    shifted = t.copy()
    shifted[:3, 3] += t[:3, :3] @ np.array([0.1, 0.0, 0.0])  # dT = pure translation (0.1, 0, 0)
    assert M.transformation_error(shifted, t, info) == pytest.approx(0.01)
    assert M.registration_success(shifted, t, info)[:2] == (True, "gt.info")
    shifted[:3, 3] += t[:3, :3] @ np.array([0.15, 0.0, 0.0])  # now 0.25 m off
    assert M.registration_success(shifted, t, info)[0] is False  # eps = 0.0625 > 0.04
    assert M.registration_success(shifted, t, None)[:2] == (True, "rre_rte")  # 0.25 m < 0.3 m, no rotation error
    shifted[:3, 3] += t[:3, :3] @ np.array([0.1, 0.0, 0.0])
    assert M.registration_success(shifted, t, None)[0] is False  # 0.35 m
    q = M.rotation_to_quaternion(Rotation.from_euler("z", 350, degrees=True).as_matrix())
    assert q[0] >= 0 and np.isclose(np.linalg.norm(q), 1)
    assert M.is_registration_pair(0, 2) and not M.is_registration_pair(0, 1)


def test_gt_files_round_trip(tmp_path):
    gt = {(0, 1): rigid(1), (2, 7): rigid(2)}
    info = {(0, 1): np.arange(36.0).reshape(6, 6), (2, 7): np.eye(6)}
    write_gt_log(tmp_path / "gt.log", gt, 8)
    write_gt_info(tmp_path / "gt.info", info, 8)
    back, iback = read_gt_log(tmp_path / "gt.log"), read_gt_info(tmp_path / "gt.info")
    assert set(back) == set(gt) and set(iback) == set(info)
    for k in gt:
        np.testing.assert_allclose(back[k], gt[k], rtol=1e-9)
        np.testing.assert_allclose(iback[k], info[k], rtol=1e-9)


def test_exact_copies_give_inlier_ratio_one_and_recover_the_transform(tmp_path):
    _, gt, _ = make_benchmark(tmp_path / "data")
    res = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(), tmp_path / "out")
    m = res["methods"]["toy"]
    assert len(m["pairs"]) == 3
    for p in m["pairs"]:
        assert p["inlier_ratio"] == 1.0 and p["matches"] > 100, p
        assert p["success"] and p["rotation_error_deg"] < 0.1 and p["translation_error_m"] < 1e-3
        assert p["success_rule"] == "gt.info"
        assert p["registration_ok"] is True and p["registration_reason"] is None
    avg = m["average"]
    assert avg["fmr_0.05"] == avg["fmr_0.2"] == 1.0 and avg["registration_recall"] == 1.0
    assert avg["registration_pairs"] == 1  # only (0, 2) is non-consecutive
    assert (tmp_path / "out" / "results.json").is_file()


def test_rotated_variant_keeps_metrics_for_a_rotation_invariant_descriptor(tmp_path):
    make_benchmark(tmp_path / "data")
    plain = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(), tmp_path / "out")
    rot = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(variant=Variant("rotated", seed=4)), tmp_path / "out")
    for a, b in zip(plain["methods"]["toy"]["pairs"], rot["methods"]["toy"]["pairs"]):
        assert (a["i"], a["j"]) == (b["i"], b["j"])
        assert a["matches"] == b["matches"] and a["inlier_ratio"] == b["inlier_ratio"]
        assert b["success"] and b["rotation_error_deg"] < 0.1
    v = Variant("rotated", seed=4)
    r0, r1 = v.rotation("toy-scene", 0), v.rotation("toy-scene", 1)
    assert not np.allclose(r0, r1) and np.allclose(r0[:3, :3] @ r0[:3, :3].T, np.eye(3))


def test_sparse_variant_keeps_keypoints(tmp_path):
    from mvdesc.pointcloud import PointCloud

    pts = np.random.default_rng(0).normal(size=(1000, 3)).astype(np.float32)
    kp = np.array([5, 17, 900])
    cloud, new_kp, rot = Variant("sparse", keep=0.25, seed=1).apply("s", 0, PointCloud(pts), kp)
    assert len(cloud) == 3 + round(0.25 * 997)
    np.testing.assert_array_equal(cloud.points[new_kp], pts[kp])
    assert np.array_equal(rot, np.eye(4))
    make_benchmark(tmp_path / "data")
    res = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(variant=Variant("sparse", keep=0.5)), tmp_path / "out")
    assert res["config"]["variant"] == "sparse0.5-s0" and len(res["methods"]["toy"]["pairs"]) == 3


def test_voxel_variant_downsamples_and_draws_its_keypoints_from_the_sample(tmp_path):
    from mvdesc.ops.sampling import voxel_centroids
    from mvdesc.pointcloud import PointCloud

    pts = np.random.default_rng(0).uniform(0, 1, size=(20000, 3)).astype(np.float32)
    v = Variant("voxel", voxel=0.1, seed=2)
    cloud, vkp, rot = v.apply("s", 0, PointCloud(pts), np.arange(50))
    np.testing.assert_array_equal(cloud.points, voxel_centroids(pts, 0.1))  # the one canonical sampling
    assert len(cloud) < 1100 and len(vkp) == 50 == len(set(vkp.tolist())) and np.array_equal(rot, np.eye(4))
    more = v.apply("s", 0, PointCloud(pts), np.arange(80))[1]
    np.testing.assert_array_equal(more[:50], vkp)  # prefixes: a larger request extends the same draw
    assert not np.array_equal(v.apply("s", 1, PointCloud(pts), np.arange(50))[1], vkp)  # each fragment its own
    assert v.key == "voxel0.1-s2" and not v.keypoint_independent
    make_benchmark(tmp_path / "data")
    res = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(keypoints=300, variant=Variant("voxel", voxel=0.02)),
                   tmp_path / "out")
    assert res["config"]["variant"] == "voxel0.02-s0" and len(res["methods"]["toy"]["pairs"]) == 3


def test_voxel_variant_with_moved_keypoints_describes_the_same_places():
    """``keypoints="moved"``: each requested keypoint becomes the downsampled point of its cell,
    in request order, a cell asked for twice described once."""
    from mvdesc.ops.sampling import voxel_cells, voxel_centroids
    from mvdesc.pointcloud import PointCloud

    pts = np.random.default_rng(1).uniform(0, 1, size=(20000, 3)).astype(np.float32)
    v = Variant("voxel", voxel=0.1, keypoints="moved")
    request = np.random.default_rng(2).choice(len(pts), 400, replace=False)
    cloud, vkp, _ = v.apply("s", 0, PointCloud(pts), request)
    np.testing.assert_array_equal(cloud.points, voxel_centroids(pts, 0.1))
    cells = np.floor(pts.astype(np.float64) / 0.1).astype(np.int64)
    for k, i in zip(request[:50], voxel_cells(pts, 0.1)[request[:50]]):
        assert np.array_equal(np.floor(cloud.points[i] / 0.1).astype(np.int64), cells[k])  # the keypoint's own cell
    assert len(vkp) == len(set(vkp.tolist())) < len(request)  # 400 keypoints in 1000 cells share some
    first = {}
    for c in voxel_cells(pts, 0.1)[request]:
        first.setdefault(int(c), len(first))
    assert vkp.tolist() == list(first)  # request order, first occurrences
    assert v.key == "voxel0.1-moved" and not v.keypoint_independent
    with pytest.raises(ValueError):
        Variant("rotated", keypoints="moved")


def test_missing_fragments_are_skipped_and_reported(tmp_path):
    scene, _, _ = make_benchmark(tmp_path / "data", n_fragments=4)
    (scene / "cloud_bin_3.ply").unlink()
    res = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(), tmp_path / "out")
    assert sorted(map(tuple, res["skipped_pairs"]["toy-scene"])) == [(0, 3), (1, 3), (2, 3)]
    assert len(res["methods"]["toy"]["pairs"]) == 3


def test_descriptor_cache_makes_runs_resumable(tmp_path):
    make_benchmark(tmp_path / "data")
    toy = ToyDescriber()
    first = evaluate(tmp_path / "data", [toy], EvalConfig(), tmp_path / "out")
    assert toy.calls == 3
    again = evaluate(tmp_path / "data", [toy], EvalConfig(), tmp_path / "out")
    assert toy.calls == 3  # every fragment came from the cache
    assert first["methods"]["toy"]["average"] == again["methods"]["toy"]["average"]
    evaluate(tmp_path / "data", [toy], EvalConfig(keypoints=50), tmp_path / "out")
    assert toy.calls == 3  # the first 50 keypoints are a prefix of the cached 150: sliced, not described
    evaluate(tmp_path / "data", [toy], EvalConfig(variant=Variant("sparse", keep=0.5)), tmp_path / "out")
    assert toy.calls == 6  # another variant is another computation


def test_cache_grows_a_smaller_run_into_a_larger_one(tmp_path):
    """A 50-keypoint run, then the 150-keypoint one: only the 100 new keypoints are described and
    the grown entry equals describing all 150 at once (plain and rotated); a sparse variant's cloud
    depends on the keypoint set, so it is described again in full."""
    make_benchmark(tmp_path / "data")
    for variant in (Variant(), Variant("rotated")):
        toy, fresh = ToyDescriber(), ToyDescriber()
        evaluate(tmp_path / "data", [toy], EvalConfig(keypoints=50, variant=variant), tmp_path / "grow")
        grown = evaluate(tmp_path / "data", [toy], EvalConfig(variant=variant), tmp_path / "grow")
        assert toy.described == [50] * 3 + [100] * 3
        whole = evaluate(tmp_path / "data", [fresh], EvalConfig(variant=variant), tmp_path / f"whole-{variant.key}")
        assert fresh.described == [150] * 3
        for k in range(3):
            a = np.load(tmp_path / "grow" / "cache" / "toy-v1" / variant.key / "toy-scene" / f"cloud_bin_{k}.npz")
            b = np.load(tmp_path / f"whole-{variant.key}" / "cache" / "toy-v1" / variant.key / "toy-scene" / f"cloud_bin_{k}.npz")
            for name in ("keypoints", "coords", "descriptors", "rotation"):
                np.testing.assert_array_equal(a[name], b[name])
            assert json.loads(str(a["meta"]))["extended_from"] == [50]
        assert [p["correct"] for p in grown["methods"]["toy"]["pairs"]] == [p["correct"] for p in whole["methods"]["toy"]["pairs"]]
        again = evaluate(tmp_path / "data", [toy], EvalConfig(keypoints=50, variant=variant), tmp_path / "grow")
        assert toy.calls == 6 and again["methods"]["toy"]["keypoints_described"] == 150
    sparse, toy = Variant("sparse", keep=0.5), ToyDescriber()
    evaluate(tmp_path / "data", [toy], EvalConfig(keypoints=50, variant=sparse), tmp_path / "grow")
    evaluate(tmp_path / "data", [toy], EvalConfig(variant=sparse), tmp_path / "grow")
    assert toy.described == [50] * 3 + [150] * 3


def test_sample_sizes_reuse_one_description_and_equal_separate_runs(tmp_path):
    """The curve's n-keypoint entry is the evaluation of the first n keypoints, from descriptors
    computed once for all of them; a shared cache serves a second output folder."""
    make_benchmark(tmp_path / "data", n_fragments=4)
    toy = ToyDescriber()
    cfg = EvalConfig(sample_sizes=[40, 150], cache_dir=str(tmp_path / "cache"), fragments=[0, 1, 2])
    res = evaluate(tmp_path / "data", [toy], cfg, tmp_path / "out")
    assert toy.calls == 3  # fragment 3 is filtered out, the curve adds no description
    m = res["methods"]["toy"]
    assert sorted({(p["i"], p["j"]) for p in m["pairs"]}) == [(0, 1), (0, 2), (1, 2)]
    assert set(m["sample_sizes"]) == {"40", "150"}
    assert m["sample_sizes"]["150"]["average"] == m["average"]
    alone = evaluate(tmp_path / "data", [ToyDescriber()], EvalConfig(keypoints=40, fragments=[0, 1, 2]), tmp_path / "o40")
    curve40, alone40 = m["sample_sizes"]["40"]["average"], alone["methods"]["toy"]["average"]
    # RANSAC's transform differs between two runs by float noise (~1e-8 m, Open3D's threads):
    # the error fields are compared to 1e-6, everything else exactly
    errors = ("rre_deg_successful", "rte_m_successful", "rre_deg_median", "rte_m_median")
    assert {k: v for k, v in curve40.items() if k not in errors} == {k: v for k, v in alone40.items() if k not in errors}
    for k in errors:
        assert curve40[k] == pytest.approx(alone40[k], abs=1e-6)
    assert [p["correct"] for p in m["sample_sizes"]["40"]["pairs"]] == [p["correct"] for p in alone["methods"]["toy"]["pairs"]]
    evaluate(tmp_path / "data", [toy], cfg, tmp_path / "elsewhere")
    assert toy.calls == 3 and (tmp_path / "elsewhere" / "results.json").is_file()
    assert m["average"]["rre_deg_successful"] is not None and m["average"]["rte_m_median"] is not None


def test_worker_processes_give_the_same_results(tmp_path):
    """jobs=2 evaluates the pairs (and the curve's prefixes) in spawned workers: the same rows in
    the same order as one process; only RANSAC's float noise (see above) may differ."""
    make_benchmark(tmp_path / "data", n_fragments=4)
    toy = ToyDescriber()
    runs = [evaluate(tmp_path / "data", [toy], EvalConfig(sample_sizes=[40], cache_dir=str(tmp_path / "cache"), jobs=jobs),
                     tmp_path / f"out{jobs}")["methods"]["toy"] for jobs in (1, 2)]
    assert toy.calls == 4  # the second run describes nothing
    noisy = ("estimate", "rotation_error_deg", "translation_error_m")
    for a, b in [(runs[0]["pairs"], runs[1]["pairs"]), (runs[0]["sample_sizes"]["40"]["pairs"], runs[1]["sample_sizes"]["40"]["pairs"])]:
        assert len(a) == len(b) == 6
        assert [{k: v for k, v in r.items() if k not in noisy} for r in a] == [{k: v for k, v in r.items() if k not in noisy} for r in b]
        for ra, rb in zip(a, b):
            assert ra["rotation_error_deg"] == pytest.approx(rb["rotation_error_deg"], abs=1e-6)
            assert ra["translation_error_m"] == pytest.approx(rb["translation_error_m"], abs=1e-6)
    assert any(r["success"] for r in runs[1]["pairs"]) and runs[1]["sample_sizes"]["40"]["pairs"][0]["matches"] <= 40
    with pytest.raises(ValueError, match="jobs"):
        EvalConfig(jobs=0)


def test_keypoints_from_file_or_sampled_and_saved(tmp_path):
    frag = tmp_path / "cloud_bin_4.ply"
    write_ply(frag, np.random.default_rng(0).normal(size=(300, 3)))
    kp, src = resolve_keypoints(frag, 300, 20, seed=1, save_to=tmp_path / "kp" / "cloud_bin_4.keypts.npy")
    assert len(kp) == 20 and "sampled" in src and (tmp_path / "kp" / "cloud_bin_4.keypts.npy").is_file()
    again, src2 = resolve_keypoints(frag, 300, 20, seed=1, save_to=tmp_path / "kp" / "cloud_bin_4.keypts.npy")
    np.testing.assert_array_equal(kp, again)
    np.save(tmp_path / "cloud_bin_4.keypts.npy", np.array([3, 1, 2]))
    kp, src = resolve_keypoints(frag, 300, None, seed=1, save_to=tmp_path / "unused.npy")
    assert kp.tolist() == [3, 1, 2] and src.endswith("cloud_bin_4.keypts.npy")


def test_scene_discovery_needs_ground_truth(tmp_path):
    scene, _, _ = make_benchmark(tmp_path / "data", with_info=False)
    (scene / "gt.log").rename(tmp_path / "gt.log")
    with pytest.raises(FileNotFoundError, match="gt.log"):
        find_scenes(tmp_path / "data")
    (tmp_path / "gts" / "toy-scene").mkdir(parents=True)
    (tmp_path / "gt.log").rename(tmp_path / "gts" / "toy-scene" / "gt.log")
    scenes = find_scenes(tmp_path / "data", gt_root=tmp_path / "gts")
    assert scenes[0].info == {} and len(scenes[0].gt) == 3
    assert find_scenes(scene, gt_root=tmp_path / "gts")[0].name == "toy-scene"  # a scene folder as root


def test_lmvcnn_rule_uses_nine_clustered_views_and_max_pooling(tiny_checkpoint):
    import torch

    from mvdesc.checkpoint import load_checkpoint

    src = load_checkpoint(tiny_checkpoint)
    d = lmvcnn_describer(src)
    cfg = d.model.model.cfg
    assert cfg.render.viewpoints == "clustered" and cfg.render.num_views == 9 and cfg.net.fusion == "max"
    assert torch.equal(d.model.model.cnn.layer3.conv.weight, src.model.cnn.layer3.conv.weight)
    assert d.key != src.model_id


def test_eval_cli_writes_results_tables_and_plots(tmp_path, tiny_checkpoint):
    make_benchmark(tmp_path / "data")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "data"), "--checkpoint", str(tiny_checkpoint),
                                   "--keypoints", "12", "--baseline", "fpfh", "--out", str(out), "--jobs", "2"])
    assert res.exit_code == 0, res.output
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["jobs"] == 2
    assert set(results["methods"]) == {next(iter(results["methods"])), "FPFH (Open3D)"}
    table = (out / "results.md").read_text()
    assert "Feature-match recall, tau2 = 0.05" in table and "| **average** |" in table
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "recall_curve.png" in pngs and any(p.startswith("views_") for p in pngs)
    assert any(p.startswith("registered_") for p in pngs)
    for m in results["methods"].values():
        assert m["keypoints_described"] == 36 and m["ms_per_keypoint"]["total"] > 0
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "data"), "--rotated", "--sparse", "0.5", "--baseline", "fpfh"])
    assert res.exit_code == 2 and "one variant" in res.output
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "data"), "--baseline", "fpfh", "--jobs", "0"])
    assert res.exit_code == 2 and "--jobs" in res.output
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "data"), "--no-model", "--baseline", "fpfh", "--moved-keypoints"])
    assert res.exit_code == 2 and "--downsampled" in res.output
    moved = tmp_path / "moved"
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "data"), "--no-model", "--baseline", "fpfh", "--keypoints", "12",
                                   "--downsampled", "0.02", "--moved-keypoints", "--no-plots", "--out", str(moved)])
    assert res.exit_code == 0, res.output
    assert json.loads((moved / "results.json").read_text())["config"]["variant"] == "voxel0.02-moved"
    # the two runs hold the same pairs: benchmarks/tools/paired_compare.py compares them pair by pair
    root = Path(__file__).parents[2]
    cmd = [sys.executable, "-m", "benchmarks.tools.paired_compare", str(out / "results.json"), str(moved / "results.json"), "--runs", "-",
           "--method", "FPFH", "--out", str(tmp_path / "paired.json")]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=root)
    assert done.returncode == 0, done.stderr
    paired = json.loads((tmp_path / "paired.json").read_text())["comparisons"]
    ratios = [p["inlier_ratio"] for p in results["methods"]["FPFH (Open3D)"]["pairs"]]
    assert [c["key"] for c in paired] == ["inlier_ratio", "success"] and paired[0]["pairs"] == len(ratios)
    assert paired[0]["mean_a"] == pytest.approx(np.mean(ratios))
    for bad in (["--runs", "3DMatch/plain"], ["--runs", "-", "--method", "nothing"], ["--runs", "-", "--keys", "rmse"]):
        done = subprocess.run(cmd[:5] + bad, capture_output=True, text=True, cwd=root)
        assert done.returncode == 2 and "error:" in done.stderr, done.stderr


def test_official_ground_truth_files_parse():
    from conftest import SHARED, need
    from mvdesc.threedmatch import read_gt_overlap

    bench = SHARED / "data" / "3dmatch" / "benchmarks"
    need(bench / "3DMatch", bench / "3DLoMatch")
    counts = {}
    for name in ("3DMatch", "3DLoMatch"):
        total = 0
        scenes = sorted(p for p in (bench / name).iterdir() if p.is_dir())
        assert len(scenes) == 8
        for scene in scenes:
            gt = read_gt_log(scene / "gt.log")
            info = read_gt_info(scene / "gt.info")
            assert set(gt) == set(info)
            for t in gt.values():
                # rotations as printed in the files: orthonormal to about 1e-4
                np.testing.assert_allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-3)
            overlap = read_gt_overlap(scene / "gt_overlap.log")
            assert overlap and all(0 <= v <= 1 for v in overlap.values())
            total += len(gt)
        counts[name] = total
    assert counts["3DMatch"] == 1623  # the benchmark's pair count
    assert counts["3DLoMatch"] > 1000


def test_eval_cli_model_choice(tmp_path, tiny_checkpoint, monkeypatch):
    """Without --checkpoint, eval evaluates $MVDESC_CHECKPOINT (else the bundled default) beside
    any --baseline and says which model; --no-model asks for the baselines alone."""
    from mvdesc import model_file as C

    make_benchmark(tmp_path / "data", n_fragments=2)
    args = ["eval", str(tmp_path / "data"), "--keypoints", "8", "--baseline", "fpfh", "--no-plots"]
    runner = CliRunner()
    res = runner.invoke(app, args + ["--out", str(tmp_path / "a")], env={"MVDESC_CHECKPOINT": str(tiny_checkpoint)})
    assert res.exit_code == 0, res.output
    methods = json.loads((tmp_path / "a" / "results.json").read_text())["methods"]
    model = next(m for m in methods if m.startswith("mvdesc ("))
    assert set(methods) == {model, "FPFH (Open3D)"}
    assert f"model: {model[len('mvdesc ('):-1]} ({tiny_checkpoint})" in res.output
    res = runner.invoke(app, args + ["--no-model", "--out", str(tmp_path / "b")], env={"MVDESC_CHECKPOINT": str(tiny_checkpoint)})
    assert res.exit_code == 0, res.output
    assert set(json.loads((tmp_path / "b" / "results.json").read_text())["methods"]) == {"FPFH (Open3D)"}
    assert "model: none (--no-model)" in res.output
    res = runner.invoke(app, args[:2] + ["--no-model"])
    assert res.exit_code == 2 and "--no-model needs --baseline" in res.output
    res = runner.invoke(app, args + ["--no-model", "--checkpoint", str(tiny_checkpoint)])
    assert res.exit_code == 2 and "not both" in res.output
    monkeypatch.setattr(C, "DEFAULT_CHECKPOINT", tmp_path / "no-bundled-default.safetensors")
    res = runner.invoke(app, args + ["--out", str(tmp_path / "c")], env={"MVDESC_CHECKPOINT": ""})
    assert res.exit_code == 2 and "no_checkpoint" in res.output  # never a silent baseline-only run


@pytest.mark.parametrize("fast_int8", [True, False])
def test_describer_cache_key_names_the_precision_auto_resolves_to(monkeypatch, fast_int8):
    """A descriptor cache made with ``precision="auto"`` is keyed by what auto ran on that machine
    (int8 for the bundled default where the CPU's int8 kernels beat fp32, else fp32), so fp32 and
    int8 descriptors never share a cache entry; explicit precisions keep their own name."""
    from mvdesc import engines
    from mvdesc.checkpoint import load_model
    from mvdesc.engines import selection
    from mvdesc.evaluation.methods import MVDescDescriber
    from mvdesc.inference import DescribeOptions

    if not engines.openvino_available():
        pytest.skip("openvino not installed: auto is torch fp32 everywhere")
    monkeypatch.setattr(selection, "cpu_features", lambda: {**engines.cpu_features(), "fast_int8": fast_int8})
    model = load_model(None)
    auto = MVDescDescriber(model, DescribeOptions()).key
    assert auto == MVDescDescriber(model, DescribeOptions(precision="int8" if fast_int8 else "fp32")).key
    assert "-auto-int8-" in auto if fast_int8 else "-auto-fp32-" in auto
    assert "-auto-fp32-" in MVDescDescriber(model, DescribeOptions(precision="fp32")).key
