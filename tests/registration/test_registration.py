"""register(), the one registration path end to end: direction, repeatability, reported
failures, ICP kept or rejected, and the success verdict on real and planted wrong consensuses."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid, shifted, two_scans

import mvdesc.registration.core as core
from mvdesc.registration import (
    IcpOptions,
    RansacOptions,
    SuccessRule,
    candidate_matches,
    icp_refine,
    register,
    residuals,
    rotation_error_deg,
    translation_error,
)


def synthetic_problem(seed=0, n=300, outliers=0.6, noise=0.003):
    g = np.random.default_rng(seed)
    src = g.uniform(-1, 1, (n, 3))
    truth = rigid(seed)
    tgt = apply(truth, src) + g.normal(scale=noise, size=src.shape)
    # descriptors: random codes; a share of source rows get a wrong partner's code
    codes = g.normal(size=(n, 16)).astype(np.float32)
    perm = np.arange(n)
    bad = g.random(n) < outliers
    perm[bad] = g.permutation(np.nonzero(bad)[0])
    return src, tgt, codes[perm], codes, truth


@pytest.mark.parametrize("estimator", ["sc2", "ransac"])
def test_recovers_a_known_transform_source_to_target(estimator):
    src, tgt, dsrc, dtgt, truth = synthetic_problem()
    r = register(src, tgt, dsrc, dtgt, RansacOptions(seed=3, estimator=estimator))
    assert r.transform_source == estimator and r.summary()["estimator"]["name"] == estimator
    assert set(r.timing_s) == {"estimator", "icp", "evidence"} and "timing_s" not in r.summary()
    assert rotation_error_deg(r.transformation, truth) < 0.5
    assert translation_error(r.transformation, truth) < 0.01
    assert np.allclose(r.transformation[3], [0, 0, 0, 1])
    det = np.linalg.det(r.transformation[:3, :3])
    assert det == pytest.approx(1.0, abs=1e-6)  # rigid: no scaling, no reflection
    assert r.num_correspondences == len(candidate_matches(dsrc, dtgt, RansacOptions().candidates)[0])
    res = residuals(src, tgt, r.correspondences, r.transformation)
    np.testing.assert_array_equal(r.inliers, np.nonzero(res < 0.05)[0])
    assert r.fitness == pytest.approx(r.num_inliers / r.num_correspondences)
    assert 0 < r.inlier_rmse < 0.01
    # swapping roles gives the inverse
    back = register(tgt, src, dtgt, dsrc, RansacOptions(seed=3, estimator=estimator))
    assert rotation_error_deg(back.transformation, np.linalg.inv(truth)) < 0.5


def test_same_seed_same_answer_and_seed_reported():
    src, tgt, dsrc, dtgt, _ = synthetic_problem(seed=1, outliers=0.8)
    a = register(src, tgt, dsrc, dtgt, RansacOptions(seed=11))
    b = register(src, tgt, dsrc, dtgt, RansacOptions(seed=11))
    assert np.array_equal(a.transformation, b.transformation)
    assert np.array_equal(a.inliers, b.inliers) and a.seed == 11
    assert a.summary()["seed"] == 11 and a.summary()["ransac"]["max_iterations"] == 50_000


def test_too_few_matches_is_a_reported_failure():
    """Fewer than 3 mutual matches: a failure with its reason, never the identity unflagged."""
    src, tgt, dsrc, dtgt, _ = synthetic_problem(n=2, outliers=0.0)
    r = register(src, tgt, dsrc, dtgt)
    assert r.success is False and r.reason == "too_few_correspondences" and "2 candidate" in r.message
    assert np.array_equal(r.transformation, np.eye(4)) and r.transform_source == "none"
    s = r.summary()
    assert s["success"] is False and s["reason"] == "too_few_correspondences"
    assert s["stages"] == {"estimator": None, "icp": None} and s["num_inliers"] == 0


def test_no_consensus_is_a_reported_failure():
    """Descriptors that match nothing real: RANSAC's best transform is the minimal sample only."""
    src, tgt, dsrc, dtgt, _ = synthetic_problem(seed=2, outliers=1.0)
    r = register(src, tgt, dsrc, dtgt)
    assert r.num_correspondences >= 3
    assert r.success is False and r.reason == "ransac_no_consensus", (r.estimate_fit, r.message)
    assert r.estimate_fit is not None and r.estimate_fit.num_inliers < RansacOptions().min_inliers
    assert np.array_equal(r.transformation, np.eye(4)) and r.num_inliers == 0
    good = register(*synthetic_problem(seed=2, outliers=0.6)[:4])
    assert good.success and good.reason is None and good.transform_source == RansacOptions().estimator


def keypoint_problem(scene, seed=5, n=200):
    """The synthetic scene moved by a known transform, ``n`` keypoints with true descriptors."""
    truth = rigid(seed)
    truth[:3, 3] *= 0.2
    cloud = scene[::2].astype(np.float64)
    moved = apply(truth, cloud)
    kp = np.random.default_rng(seed).choice(len(cloud), n, replace=False)
    codes = np.random.default_rng(seed + 1).normal(size=(n, 16)).astype(np.float32)
    return cloud, moved, kp, codes, truth


def test_icp_kept_and_both_stages_reported(scene):
    cloud, moved, kp, codes, truth = keypoint_problem(scene)
    r = register(cloud[kp], moved[kp], codes, codes, RansacOptions(seed=0), IcpOptions(voxel=0.01),
                 source_cloud=cloud, target_cloud=moved)
    assert r.success and r.transform_source == "icp" and r.icp["accepted"] and r.icp["reason"] is None
    st = r.summary()["stages"]
    assert st["estimator"]["num_inliers"] == 200 and st["icp"]["keypoints"]["num_inliers"] == 200
    assert st["icp"]["cloud"]["after"]["fitness"] >= st["icp"]["cloud"]["before"]["fitness"]
    # the top-level numbers are the returned transform's, on the keypoint correspondences
    assert np.array_equal(r.transformation, np.array(st["icp"]["keypoints"]["transformation"]))
    assert r.fitness == st["icp"]["keypoints"]["fitness"] and r.num_inliers == 200
    assert translation_error(r.transformation, truth) < 0.002


def test_icp_that_makes_the_fit_worse_is_rejected(scene, monkeypatch):
    """ICP's transform must not replace RANSAC's unchecked: an ICP that lands 10 cm off (here:
    ICP stopped after a wrong start) is not returned."""
    cloud, moved, kp, codes, truth = keypoint_problem(scene)
    real_icp = icp_refine

    def icp_from_a_wrong_start(source, target, normals, init, opts, samples=None):
        off = init.copy()
        off[:3, 3] += [0.1, 0.0, 0.0]
        t, info = real_icp(source, target, normals, off, IcpOptions(distance=opts.distance, voxel=opts.voxel,
                                                                  max_iterations=1))
        start = real_icp(source, target, normals, init, IcpOptions(opts.distance, opts.voxel, 0))[1]
        info["before"], info["fine"]["before"] = start["before"], start["fine"]["before"]  # RANSAC's own fits
        return t, info

    monkeypatch.setattr(core, "icp_refine", icp_from_a_wrong_start)
    r = register(cloud[kp], moved[kp], codes, codes, RansacOptions(seed=0), IcpOptions(voxel=0.01),
                 source_cloud=cloud, target_cloud=moved)
    assert r.success and r.transform_source == RansacOptions().estimator
    assert r.icp["accepted"] is False and r.icp["reason"] == "icp_worse"
    assert np.array_equal(r.transformation, r.estimate_fit.transformation)
    assert translation_error(r.transformation, truth) < 0.01


def planted_wrong_consensus(scene, planted: int, seed: int = 3):
    """A source cloud, its target copy moved by ``truth``, 60 keypoints each whose descriptors
    match at random, except ``planted`` matches that agree with one wrong transform (their target
    points added to the target cloud where that transform puts their source points)."""
    g = np.random.default_rng(seed)
    truth = rigid(seed)
    truth[:3, 3] *= 0.2
    cloud = scene[::2].astype(np.float64)
    target = apply(truth, cloud)
    wrong = truth @ rigid(seed + 1)  # far from the truth: another rotation and a shift
    src_kp = g.choice(len(cloud), 60, replace=False)
    tgt_kp = g.choice(len(target), 60 - planted, replace=False)
    planted_src = src_kp[:planted]
    target = np.concatenate([target, apply(wrong, cloud[planted_src]) + g.normal(scale=0.003, size=(planted, 3))])
    tgt_kp = np.concatenate([np.arange(len(target) - planted, len(target)), tgt_kp])
    codes = g.normal(size=(60, 16)).astype(np.float32)
    return cloud, target, src_kp, tgt_kp, codes, codes, truth, wrong


@pytest.mark.parametrize("planted", [5, 8, 12])
def test_a_planted_wrong_consensus_is_not_a_success(scene, planted):
    """A minimal sample plus a few agreeing points is not evidence: a handful of mutually
    consistent wrong matches among many random ones make RANSAC's best transform, and the
    registration must say it found nothing."""
    cloud, target, skp, tkp, ds, dt, truth, wrong = planted_wrong_consensus(scene, planted)
    r = register(cloud[skp], target[tkp], ds, dt, RansacOptions(seed=0), IcpOptions(), source_cloud=cloud,
                 target_cloud=target)
    assert r.estimate_fit is not None and r.estimate_fit.num_inliers >= planted  # RANSAC found the planted transform
    assert rotation_error_deg(r.estimate_fit.transformation, wrong) < 2.0
    assert r.success is False and r.reason == "insufficient_evidence", (r.evidence, r.message)
    assert np.array_equal(r.transformation, np.eye(4)) and r.transform_source == "none"
    assert r.evidence["overlap"] < SuccessRule().min_overlap and r.summary()["stages"]["estimator"] is not None
    strict = SuccessRule(min_inliers=planted + 1, min_overlap=0.0)  # without the clouds only the keypoint evidence
    alone = register(cloud[skp], target[tkp], ds, dt, RansacOptions(seed=0), rule=strict)
    assert alone.success is False and alone.reason == "insufficient_evidence" and alone.evidence["overlap"] is None


def test_evidence_of_a_real_registration(scene):
    cloud, moved, kp, codes, truth = keypoint_problem(scene)
    r = register(cloud[kp], moved[kp], codes, codes, RansacOptions(seed=0), IcpOptions(), source_cloud=cloud,
                 target_cloud=moved)
    assert r.success and r.confidence > 0.999 and r.evidence["overlap"] > 0.99
    assert r.evidence["inliers"] == 200 and r.evidence["chance_inliers"] < 20
    assert translation_error(r.transformation, truth) < 0.002


def test_a_sliding_wrong_consensus_is_stopped_by_the_free_space_check(scene):
    """The wrong pose a real scan pair offers: one scan slid 40 cm along the other's floor and back
    wall. Matches that agree with it lie on real surfaces, the clouds overlap under it (the floor
    and the wall), and only the free space tells it apart: the slid box and side wall stand where
    the other sensor saw the floor and the walls behind them."""
    from scipy.spatial import cKDTree

    g = np.random.default_rng(4)
    target, sensor, source = two_scans(scene[::2], g)
    wrong = shifted(sensor, dx=0.4)
    d, nearest = cKDTree(target).query(apply(wrong, source))
    on_surface = np.flatnonzero(d < 0.01)  # floor and back wall slide onto themselves
    planted = g.choice(on_surface, 12, replace=False)
    skp = np.concatenate([planted, g.choice(len(source), 48, replace=False)])
    tkp = np.concatenate([nearest[planted], g.choice(len(target), 48, replace=False)])
    codes = g.normal(size=(60, 16)).astype(np.float32)
    args = (source[skp], target[tkp], codes, codes, RansacOptions(seed=0), None)
    r = register(*args, source_cloud=source, target_cloud=target)
    # RANSAC found the slide (its matches are nearest points, up to 1 cm off)
    assert rotation_error_deg(r.estimate_fit.transformation, wrong) < 3 and translation_error(r.estimate_fit.transformation, wrong) < 0.1
    assert r.evidence["overlap"] > 0.2 and r.evidence["inliers"] >= 12  # overlap and support let it through...
    assert r.evidence["free_space"] > 2 * SuccessRule().max_free_space  # ...the free space does not
    assert r.success is False and r.reason == "insufficient_evidence" and "saw empty" in r.message
    unchecked = register(*args, source_cloud=source, target_cloud=target,
                         rule=SuccessRule(max_free_space=None, max_refinement_deg=None, max_refinement_m=None))
    assert unchecked.success is True  # what the rule says without the cloud checks


def test_an_unrefined_near_miss_is_not_a_success(scene):
    """RANSAC's pose can be a near-miss with the evidence of a right one: here matches on real
    surfaces agree with the scene turned 14 degrees about a point 1.5 m ahead, the clouds overlap
    under it and it puts little in free space. Returned unrefined (no ICP asked), it is not
    reported as found, since ICP on the clouds moves it by about as much as it is off; the
    default path returns the refined pose, near the truth."""
    from scipy.spatial import cKDTree

    g = np.random.default_rng(7)
    target, sensor, source = two_scans(scene[::2], g)
    near = shifted(sensor, deg=14.0)
    skp = g.choice(len(source), 60, replace=False)
    tkp = cKDTree(target).query(apply(near, source[skp]))[1]  # each match agrees with the near-miss
    codes = g.normal(size=(60, 16)).astype(np.float32)
    args = (source[skp], target[tkp], codes, codes, RansacOptions(seed=0, estimator="ransac"))
    clouds = dict(source_cloud=source, target_cloud=target, voxel=0.02)
    rule = SuccessRule()
    alone = register(*args, None, **clouds)
    found = alone.estimate_fit.transformation
    # a wrong pose by the success table's measure, with a right pose's evidence
    assert rotation_error_deg(found, near) < 3 and translation_error(found, sensor) > 0.3
    assert alone.evidence["overlap"] > 0.5 and alone.evidence["free_space"] < rule.max_free_space
    ref = alone.evidence["refinement"]
    assert ref is not None and ref["returned"] is False and ref["inliers"] >= rule.min_inliers
    # ICP converges near the truth, so it moves the pose about as far as the pose is off
    assert ref["rotation_deg"] == pytest.approx(rotation_error_deg(found, sensor), abs=1.0)
    assert ref["translation_m"] == pytest.approx(translation_error(found, sensor), abs=0.03)
    assert alone.success is False and alone.reason == "insufficient_evidence" and "where ICP" in alone.message
    unchecked = register(*args, None, **clouds, rule=SuccessRule(max_refinement_deg=None, max_refinement_m=None))
    assert unchecked.success is True and unchecked.evidence["refinement"] is None  # not asked: not run
    refined = register(*args, IcpOptions(voxel=0.02), **clouds)
    assert refined.success and refined.transform_source == "icp" and refined.evidence["refinement"]["returned"]
    assert rotation_error_deg(refined.transformation, sensor) < 1 and translation_error(refined.transformation, sensor) < 0.02
    # a pose RANSAC got right is barely moved and stays a success on its own
    right = register(source[skp], target[cKDTree(target).query(apply(sensor, source[skp]))[1]], codes, codes,
                     RansacOptions(seed=0), None, **clouds)
    assert right.success and right.evidence["refinement"]["translation_m"] < 0.02
