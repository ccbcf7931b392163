"""The success rule's evidence (support against chance, free space) and its verdict."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import shift, shifted, two_scans

from mvdesc.errors import InputError
from mvdesc.registration import SuccessRule, chance_inliers, free_space_violation, rule_failure, support_confidence


def test_the_rule_weighs_each_piece_of_evidence():
    good = {"inliers": 12, "correspondences": 80, "sample": 3, "chance_inliers": 0.4, "overlap": 0.6}
    assert rule_failure(SuccessRule(), good) is None
    assert rule_failure(SuccessRule(), {**good, "inliers": 1}) is None  # the clouds carry the evidence
    assert "keypoint matches" in rule_failure(SuccessRule(min_inliers=3), {**good, "inliers": 2})
    assert "overlap" in rule_failure(SuccessRule(), {**good, "overlap": 0.05})
    assert rule_failure(SuccessRule(), {**good, "overlap": None}) is None  # no clouds: keypoints alone
    assert "random matches" in rule_failure(SuccessRule(min_excess=30.0), good)
    assert rule_failure(SuccessRule(max_free_space=0.2), {**good, "free_space": 0.05}) is None
    assert "saw empty" in rule_failure(SuccessRule(max_free_space=0.2), {**good, "free_space": 0.35})
    assert rule_failure(SuccessRule(max_free_space=None), {**good, "free_space": 0.9}) is None  # not asked
    assert rule_failure(SuccessRule(max_free_space=0.2), {**good, "free_space": None}) is None  # no clouds
    with pytest.raises(InputError):
        SuccessRule(max_free_space=1.5)
    # an unrefined pose: how far ICP on the clouds moves it, and what the pose it reaches keeps
    bounded = SuccessRule(max_refinement_deg=5.0, max_refinement_m=0.15)
    moved = {"rotation_deg": 2.0, "translation_m": 0.05, "inliers": 9, "returned": False}
    assert rule_failure(bounded, {**good, "refinement": moved}) is None
    assert "where ICP" in rule_failure(bounded, {**good, "refinement": {**moved, "rotation_deg": 9.0}})
    assert "where ICP" in rule_failure(bounded, {**good, "refinement": {**moved, "translation_m": 0.3}})
    assert "0 keypoint matches support" in rule_failure(bounded, {**good, "refinement": {**moved, "inliers": 0}})
    far = {**moved, "rotation_deg": 9.0, "translation_m": 0.3}
    assert rule_failure(bounded, {**good, "refinement": {**far, "returned": True}}) is None  # the refined pose is returned
    assert rule_failure(bounded, {**good, "refinement": None}) is None  # ICP found no better fit, or no clouds
    assert rule_failure(SuccessRule(max_refinement_deg=None, max_refinement_m=None), {**good, "refinement": far}) is None
    assert "where ICP" in rule_failure(SuccessRule(max_refinement_deg=None, max_refinement_m=0.15), {**good, "refinement": far})
    with pytest.raises(InputError):
        SuccessRule(max_refinement_m=-0.1)


def test_free_space_tells_a_wrong_pose_from_the_right_one(scene):
    """Two scans of the scene from sensors 30 cm apart, each in its own sensor's frame: under the
    true pose neither puts points in front of what the other saw; a pose sliding the scene
    sideways, toward or away from the sensor, or turning it, puts much of one cloud in space the
    other's sensor saw through, in both directions of the test."""
    target, sensor, source = two_scans(scene)
    assert free_space_violation(source, target, sensor) == 0.0
    # a few cm or degrees off: what a RANSAC pose counted right can be; grazing walls move far along
    # the rays but stay near themselves
    for near in (shifted(sensor, dx=0.05), shifted(sensor, dz=0.05), shifted(sensor, deg=3.0)):
        assert free_space_violation(source, target, near) < 0.01
    for wrong in (shifted(sensor, dx=0.2), shifted(sensor, dx=0.4), shifted(sensor, dz=-0.4), shifted(sensor, dz=0.4),
                  shifted(sensor, dy=-0.35)):
        assert free_space_violation(source, target, wrong) > 0.2, wrong
    assert free_space_violation(source, target, shifted(sensor, deg=30.0)) > 0.1
    # the measure is symmetric: the same pose seen from the target's side
    w = shifted(sensor, dz=0.4)
    assert free_space_violation(target, source, np.linalg.inv(w)) == pytest.approx(free_space_violation(source, target, w))
    # a sensor elsewhere than the origin is given
    moved = np.array([0.5, -0.2, 0.3])
    assert free_space_violation(source + moved, target + moved, shifted(sensor, dz=0.4) @ shift(-moved),
                                sensor_origin=moved) > 0.2


def test_chance_inliers_and_confidence():
    g = np.random.default_rng(0)
    pts = g.uniform(0, 1, (1000, 3))
    corr = np.stack([np.arange(1000), g.permutation(1000)], 1)
    # random matches under the identity: as many inliers as chance_inliers says, on average
    lam = chance_inliers(pts, pts, corr, np.eye(4), 0.1)
    actual = np.mean([np.sum(np.linalg.norm(pts - pts[g.permutation(1000)], axis=1) < 0.1) for _ in range(200)])
    assert lam == pytest.approx(actual, rel=0.15)
    assert support_confidence(3, 0.5, 3, 50_000) == 0.0  # the minimal sample alone
    assert support_confidence(6, 0.5, 3, 50_000) < 0.5 < support_confidence(14, 0.5, 3, 50_000)
    assert support_confidence(30, 0.5, 3, 50_000) == pytest.approx(1.0)


def test_poisson_tail_is_scipys():
    """poisson_tail(k, m) = P(X >= k) is scipy.special.pdtrc(k - 1, m): within 1e-12 relative for
    means up to 100 (the confidence's range) and 1e-10 up to 5000, tails down to 1e-290."""
    from scipy.special import pdtrc

    from mvdesc.registration.evidence import poisson_tail

    for top, tol in ((100.0, 1e-12), (5000.0, 1e-10)):
        for m in np.geomspace(1e-12, top, 60):
            for k in sorted({0, 1, 2, 3, *range(0, int(3 * m) + 60, max(1, int(m) // 20))}):
                want = float(pdtrc(k - 1, m)) if k > 0 else 1.0
                if want > 1e-290:
                    assert poisson_tail(k, m) == pytest.approx(want, rel=tol, abs=0), (k, m)
    assert poisson_tail(-3, 2.0) == 1.0 and poisson_tail(2000, 0.5) == 0.0


def test_the_cloud_tests_are_the_same_with_the_grid_and_the_tree(scene, monkeypatch):
    """The evidence on the compiled grid search and on scipy's k-d tree (no compiled kernels):
    the same numbers, bit for bit."""
    from mvdesc import _native
    from mvdesc.ops.neighbours import RadiusIndex
    from mvdesc.registration import cloud_overlap

    if not _native.available():
        pytest.skip(f"compiled kernels unavailable: {_native.error()}")
    target, sensor, source = two_scans(scene)
    g = np.random.default_rng(3)
    corr = np.stack([np.arange(0, len(source), 7), g.integers(0, len(target), len(range(0, len(source), 7)))], 1)

    def evidence(pose):
        return (chance_inliers(source, target, corr, pose, 0.05), cloud_overlap(source, RadiusIndex(target), pose, 0.05),
                free_space_violation(source, target, pose), free_space_violation(source, target, pose, stride=3))

    poses = [sensor, shifted(sensor, deg=5.0), shifted(sensor, dz=0.3), np.eye(4)]
    grid = [evidence(p) for p in poses]
    monkeypatch.setattr(_native, "available", lambda: False)
    tree = [evidence(p) for p in poses]
    assert grid == tree
    assert grid[0][1] > 0.3 and grid[0][2] < 0.01  # the right pose overlaps, and leaves the free space alone
