"""The published weights on real 3DMatch data (needs ../shared)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from conftest import FRAGMENTS, GOLDEN, assert_registered, need, redkitchen_counterparts
from mvdesc.inference import describe
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.ops.normals import with_normals
from mvdesc.pointcloud import PointCloud
from mvdesc.registration import RansacOptions, mutual_matches, register, residuals
from mvdesc.threedmatch import read_gt_log

TAU1 = 0.10  # metres: a match is correct when |p - T q| < tau1


@pytest.fixture(scope="module")
def fragments():
    need(FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply", FRAGMENTS / "gt.log")
    clouds = [with_normals(read_cloud(FRAGMENTS / f"cloud_bin_{i}.ply")) for i in (0, 1)]
    keypoints = [read_keypoints(FRAGMENTS / f"cloud_bin_{i}.keypoints.txt") for i in (0, 1)]
    return clouds, keypoints, read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]


@pytest.fixture(scope="module")
def golden():
    need(GOLDEN)
    return dict(np.load(GOLDEN))


def golden_cloud(golden) -> PointCloud:
    """cloud_bin_0 with the golden file's normals at its keypoints (others are unused)."""
    need(FRAGMENTS / "cloud_bin_0.ply")
    pc = read_cloud(FRAGMENTS / "cloud_bin_0.ply")
    normals = np.tile(np.array([[0.0, 0.0, 1.0]], dtype=np.float32), (len(pc), 1))
    normals[golden["keypoints"]] = golden["normals"]
    return PointCloud(pc.points, normals, "given")


def test_views_match_golden(published_model, golden):
    pc = golden_cloud(golden)
    kp = torch.from_numpy(golden["keypoints"])
    pts = torch.from_numpy(pc.points)
    with torch.no_grad():
        views = published_model.model.render(
            pts, torch.full((len(pts),), 0.025), pts[kp], torch.from_numpy(pc.normals)[kp]
        ).numpy()
    ref = golden["views"]
    assert views.shape == ref.shape == (8, 8, 64, 64)
    differ = ~np.isclose(views, ref, rtol=0, atol=1e-5)
    # ../shared/README.md: a faithful renderer agrees except for a few boundary pixels (<1%)
    assert differ.mean() < 0.001, f"{differ.sum()} of {differ.size} pixels differ"
    assert (ref > 0).mean() > 0.5


def test_descriptors_match_golden(published_model, golden):
    d = describe(golden_cloud(golden), golden["keypoints"], published_model, exact=True)
    cos = (d * golden["descriptors"]).sum(1)
    assert cos.min() > 0.999, cos
    fast = describe(golden_cloud(golden), golden["keypoints"], published_model)  # the default engine
    assert (fast * golden["descriptors"]).sum(1).min() > 0.98


def test_estimated_normals_match_golden(golden, fragments):
    clouds, _, _ = fragments
    cos = (clouds[0].normals[golden["keypoints"]] * golden["normals"]).sum(1)
    assert cos.min() > 0.999, cos


def test_reduced_real_pair_matches_and_registers(published_model, fragments):
    """CI version: 64 keypoints of fragment 0 and their counterparts in fragment 1 (nearest
    point to T^-1 p within 1 cm). Measured: 32 mutual matches, 21 correct (IR 0.66),
    registration 0.4 deg / 1.1 cm. Thresholds leave room for float noise, not for a bug."""
    clouds, _, truth = fragments
    kp0, kp1, _ = redkitchen_counterparts(64)
    d0 = describe(clouds[0], kp0, published_model)
    d1 = describe(clouds[1], kp1, published_model)
    corr = mutual_matches(d1, d0)  # source = fragment 1, target = fragment 0
    res = residuals(clouds[1].points[kp1], clouds[0].points[kp0], corr, truth)
    correct = int((res < TAU1).sum())
    assert len(corr) >= 24 and correct >= 15 and correct / len(corr) >= 0.45, (len(corr), correct)
    reg = register(clouds[1].points[kp1], clouds[0].points[kp0], d1, d0, RansacOptions(seed=0, estimator="ransac", candidates="mutual"))
    assert_registered(reg.success, reg.transformation, truth, 1.0, 0.025)  # RANSAC alone: 0.42 deg / 1.06 cm


@pytest.mark.slow
def test_full_acceptance_500_keypoints(published_model, fragments, tmp_path):
    """Issue acceptance: first 500 keypoints of each fragment, the exact path (fp32, whole-cloud
    rendering, estimated normals). Measured: 143 mutual matches, 38 correct, inlier ratio 0.266."""
    clouds, keypoints, truth = fragments
    kp0, kp1 = unique_keypoints(keypoints[0][:500]), unique_keypoints(keypoints[1][:500])  # the files repeat a few
    d0 = describe(clouds[0], kp0, published_model, exact=True)
    d1 = describe(clouds[1], kp1, published_model, exact=True)
    corr = mutual_matches(d1, d0)
    res = residuals(clouds[1].points[kp1], clouds[0].points[kp0], corr, truth)
    ratio = float((res < TAU1).mean())
    print(json.dumps({"mutual": len(corr), "correct": int((res < TAU1).sum()), "inlier_ratio": ratio}))
    assert ratio >= 0.24
    reg = register(clouds[1].points[kp1], clouds[0].points[kp0], d1, d0, RansacOptions(seed=0, estimator="ransac", candidates="mutual"))
    assert_registered(reg.success, reg.transformation, truth, 2.5, 0.08)  # RANSAC alone: measured 1.64 deg / 5.7 cm


@pytest.mark.slow
@pytest.mark.timeout(3600)  # 2 x 500 keypoints through the exact path: minutes on 2 loaded cores
def test_default_path_fidelity_to_exact(published_model):
    """Issue 9 acceptance: on the shared pair's first 500 keypoints, the default path (culled
    rendering, OpenVINO bf16 where installed, normals at the keypoints of the raw files) against
    ``exact=True``: median cosine >= 0.99, minimum >= 0.95; inlier ratio within 0.01."""
    need(FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply", FRAGMENTS / "gt.log")
    truth = read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]
    raw = [read_cloud(FRAGMENTS / f"cloud_bin_{i}.ply") for i in (0, 1)]  # no normals in the files
    kps = [unique_keypoints(read_keypoints(FRAGMENTS / f"cloud_bin_{i}.keypoints.txt")[:500]) for i in (0, 1)]
    ratios, cos = {}, []
    for label, kw in (("exact", {"exact": True}), ("default", {})):
        d = [describe(c, k, published_model, **kw) for c, k in zip(raw, kps)]
        if label == "exact":
            ref = d
        else:
            cos = np.concatenate([(a * b).sum(1) for a, b in zip(d, ref)])
        corr = mutual_matches(d[1], d[0])
        res = residuals(raw[1].points[kps[1]], raw[0].points[kps[0]], corr, truth)
        ratios[label] = float((res < TAU1).mean())
    print(json.dumps({"cos_median": float(np.median(cos)), "cos_min": float(cos.min()), "inlier_ratio": ratios}))
    assert np.median(cos) >= 0.99 and cos.min() >= 0.95
    assert abs(ratios["default"] - ratios["exact"]) <= 0.01
