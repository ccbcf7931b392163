"""Registration: mutual matching, RANSAC on keypoints, direction, repeatability, ICP."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mvdesc.errors import InputError
from mvdesc.registration import (
    IcpOptions,
    RansacOptions,
    SuccessRule,
    mutual_matches,
    register,
    residuals,
    rotation_error_deg,
    translation_error,
)


def rigid(seed: int) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = np.random.default_rng(seed).uniform(-1, 1, 3)
    return t


def apply(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ t[:3, :3].T + t[:3, 3]


def test_mutual_matches():
    a = np.eye(4, dtype=np.float32)
    b = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0.9, 0.1], [0, 0, 0.8, 0.2]], dtype=np.float32)
    m = mutual_matches(a, b)
    # 0<->1, 1<->0, 2<->2 mutual; 3 -> 3 but 3's NN in a is 2 (not mutual)
    np.testing.assert_array_equal(m, [[0, 1], [1, 0], [2, 2]])
    assert mutual_matches(a[:0], b).shape == (0, 2)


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


def test_recovers_a_known_transform_source_to_target():
    src, tgt, dsrc, dtgt, truth = synthetic_problem()
    r = register(src, tgt, dsrc, dtgt, RansacOptions(seed=3))
    assert rotation_error_deg(r.transformation, truth) < 0.5
    assert translation_error(r.transformation, truth) < 0.01
    assert np.allclose(r.transformation[3], [0, 0, 0, 1])
    det = np.linalg.det(r.transformation[:3, :3])
    assert det == pytest.approx(1.0, abs=1e-6)  # rigid: no scaling, no reflection
    assert r.num_correspondences == len(mutual_matches(dsrc, dtgt))
    res = residuals(src, tgt, r.correspondences, r.transformation)
    np.testing.assert_array_equal(r.inliers, np.nonzero(res < 0.05)[0])
    assert r.fitness == pytest.approx(r.num_inliers / r.num_correspondences)
    assert 0 < r.inlier_rmse < 0.01
    # swapping roles gives the inverse
    back = register(tgt, src, dtgt, dsrc, RansacOptions(seed=3))
    assert rotation_error_deg(back.transformation, np.linalg.inv(truth)) < 0.5


def test_same_seed_same_answer_and_seed_reported():
    src, tgt, dsrc, dtgt, _ = synthetic_problem(seed=1, outliers=0.8)
    a = register(src, tgt, dsrc, dtgt, RansacOptions(seed=11))
    b = register(src, tgt, dsrc, dtgt, RansacOptions(seed=11))
    assert np.array_equal(a.transformation, b.transformation)
    assert np.array_equal(a.inliers, b.inliers) and a.seed == 11
    assert a.summary()["seed"] == 11 and a.summary()["ransac"]["max_iterations"] == 50_000


def test_ransac_is_reproducible_call_after_call():
    """Exact correspondences make every minimal sample a near-tie, where Open3D's multi-threaded
    loop picks a winner by thread timing (2 distinct answers in 300 calls were measured with 2
    threads). The default (one thread) gives one answer, and Open3D's thread limit is restored."""
    import open3d as o3d

    from mvdesc.registration import ransac

    g = np.random.default_rng(0)
    src = g.uniform(-1, 1, (150, 3))
    tgt = apply(rigid(4), src)
    corr = np.stack([np.arange(150), np.arange(150)], 1)
    limit = o3d.utility.get_max_threads()
    answers = {ransac(src, tgt, corr, RansacOptions()).tobytes() for _ in range(200)}
    assert len(answers) == 1
    assert o3d.utility.get_max_threads() == limit


def test_too_few_matches_is_a_reported_failure():
    """Issue 10 item 2: fewer than 3 mutual matches used to give the identity with no flag."""
    src, tgt, dsrc, dtgt, _ = synthetic_problem(n=2, outliers=0.0)
    r = register(src, tgt, dsrc, dtgt)
    assert r.success is False and r.reason == "too_few_correspondences" and "2 mutual" in r.message
    assert np.array_equal(r.transformation, np.eye(4)) and r.transform_source == "none"
    s = r.summary()
    assert s["success"] is False and s["reason"] == "too_few_correspondences"
    assert s["stages"] == {"ransac": None, "icp": None} and s["num_inliers"] == 0


def test_no_consensus_is_a_reported_failure():
    """Descriptors that match nothing real: RANSAC's best transform is the minimal sample only."""
    src, tgt, dsrc, dtgt, _ = synthetic_problem(seed=2, outliers=1.0)
    r = register(src, tgt, dsrc, dtgt)
    assert r.num_correspondences >= 3
    assert r.success is False and r.reason == "ransac_no_consensus", (r.ransac_fit, r.message)
    assert r.ransac_fit is not None and r.ransac_fit.num_inliers < RansacOptions().min_inliers
    assert np.array_equal(r.transformation, np.eye(4)) and r.num_inliers == 0
    good = register(*synthetic_problem(seed=2, outliers=0.6)[:4])
    assert good.success and good.reason is None and good.transform_source == "ransac"


def test_icp_refines_on_full_clouds(scene):
    truth = rigid(5)
    truth[:3, 3] *= 0.2
    src_cloud = scene[::2].astype(np.float64)
    tgt_cloud = apply(truth, src_cloud)
    rough = truth.copy()
    rough[:3, 3] += [0.01, -0.008, 0.006]  # a RANSAC-grade estimate, 1.4 cm off
    from mvdesc.registration import icp_refine

    refined, info = icp_refine(src_cloud, tgt_cloud, None, rough, IcpOptions(voxel=0.01))
    assert translation_error(refined, truth) < 0.002 < translation_error(rough, truth)
    assert info["after"]["fitness"] > 0.9
    assert info["after"]["inlier_rmse"] < info["before"]["inlier_rmse"]
    # the fits at the last scale's distance (1.25 cm), where the verdict looks: the 1.4 cm start
    # holds far fewer points within it than the refined pose
    fine = info["fine"]
    assert fine["distance"] == pytest.approx(0.05 * 0.25)
    assert fine["after"]["fitness"] > fine["before"]["fitness"] + 0.2
    assert fine["after"]["inlier_rmse"] <= fine["distance"] and fine["before"]["inlier_rmse"] <= fine["distance"]
    from mvdesc.registration import icp_verdict

    assert icp_verdict(refined, info) is None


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
    assert st["ransac"]["num_inliers"] == 200 and st["icp"]["keypoints"]["num_inliers"] == 200
    assert st["icp"]["cloud"]["after"]["fitness"] >= st["icp"]["cloud"]["before"]["fitness"]
    # the top-level numbers are the returned transform's, on the keypoint correspondences
    assert np.array_equal(r.transformation, np.array(st["icp"]["keypoints"]["transformation"]))
    assert r.fitness == st["icp"]["keypoints"]["fitness"] and r.num_inliers == 200
    assert translation_error(r.transformation, truth) < 0.002


def test_icp_that_makes_the_fit_worse_is_rejected(scene, monkeypatch):
    """Issue 10 item 2: ICP's transform used to replace RANSAC's unchecked. An ICP that lands
    10 cm off (here: Open3D's ICP stopped after a wrong start) must not be returned."""
    import mvdesc.registration as R

    cloud, moved, kp, codes, truth = keypoint_problem(scene)
    real_icp = R.icp_refine

    def icp_from_a_wrong_start(source, target, normals, init, opts):
        off = init.copy()
        off[:3, 3] += [0.1, 0.0, 0.0]
        t, info = real_icp(source, target, normals, off, IcpOptions(distance=opts.distance, voxel=opts.voxel,
                                                                  max_iterations=1))
        start = real_icp(source, target, normals, init, IcpOptions(opts.distance, opts.voxel, 0))[1]
        info["before"], info["fine"]["before"] = start["before"], start["fine"]["before"]  # RANSAC's own fits
        return t, info

    monkeypatch.setattr(R, "icp_refine", icp_from_a_wrong_start)
    r = register(cloud[kp], moved[kp], codes, codes, RansacOptions(seed=0), IcpOptions(voxel=0.01),
                 source_cloud=cloud, target_cloud=moved)
    assert r.success and r.transform_source == "ransac"
    assert r.icp["accepted"] is False and r.icp["reason"] == "icp_worse"
    assert np.array_equal(r.transformation, r.ransac_fit.transformation)
    assert translation_error(r.transformation, truth) < 0.01


def test_icp_verdict_rules():
    from mvdesc.registration import ICP_COARSE_SLACK, icp_verdict

    def info(coarse, fine):  # (fitness, rmse) before and after, at the RANSAC distance and at the finest scale's
        fit = lambda f, r: {"fitness": f, "inlier_rmse": r}  # noqa: E731
        return {"before": fit(*coarse[0]), "after": fit(*coarse[1]),
                "fine": {"distance": 0.0125, "before": fit(*fine[0]), "after": fit(*fine[1])}}

    good = info(((0.5, 0.02), (0.6, 0.03)), ((0.2, 0.008), (0.4, 0.006)))
    assert icp_verdict(np.eye(4), good) is None
    worse = info(((0.6, 0.02), (0.5, 0.01)), ((0.3, 0.008), (0.35, 0.006)))  # fell by 0.1 at the RANSAC distance
    assert icp_verdict(np.eye(4), worse) == "icp_worse"
    # the redkitchen demo pair: a few fewer points within 5 cm, many more within 1.25 cm (1.34 -> 0.02 deg)
    tighter = info(((0.8188, 0.0198), (0.8166, 0.0163)), ((0.30, 0.008), (0.55, 0.006)))
    assert icp_verdict(np.eye(4), tighter) is None
    looser = info(((0.8188, 0.0198), (0.8188, 0.0190)), ((0.55, 0.006), (0.50, 0.006)))  # fewer within 1.25 cm
    assert icp_verdict(np.eye(4), looser) == "icp_worse"
    beyond = info(((0.8188, 0.0198), (0.8188 - ICP_COARSE_SLACK - 0.001, 0.0100)), ((0.30, 0.008), (0.60, 0.005)))
    assert icp_verdict(np.eye(4), beyond) == "icp_worse"
    within = info(((0.8188, 0.0198), (0.8188 - ICP_COARSE_SLACK + 0.001, 0.0100)), ((0.30, 0.008), (0.60, 0.005)))
    assert icp_verdict(np.eye(4), within) is None
    tie = info(((0.5, 0.02), (0.5, 0.02)), ((0.3, 0.006), (0.3, 0.007)))  # same share within 1.25 cm, looser
    assert icp_verdict(np.eye(4), tie) == "icp_worse"
    lost = info(((0.5, 0.02), (0.0, 0.0)), ((0.3, 0.006), (0.0, 0.0)))
    assert icp_verdict(np.eye(4), lost) == "icp_diverged"
    assert icp_verdict(np.full((4, 4), np.nan), good) == "icp_diverged"
    assert icp_verdict(2 * np.eye(4), good) == "icp_diverged"


def test_bad_options_rejected():
    for kwargs in ({"distance": 0}, {"ransac_n": 2}, {"max_iterations": 0}, {"confidence": 1.5}, {"seed": -1},
                   {"min_inliers": 0}, {"threads": -1}):
        with pytest.raises(InputError):
            RansacOptions(**kwargs)


def planted_wrong_consensus(scene, planted: int, seed: int = 3):
    """A source cloud, its target copy moved by ``truth``, 60 keypoints each (about the issue's
    44 matches) whose descriptors match at random, except ``planted`` matches that agree with one
    wrong transform (their target points added to the target cloud where that transform puts
    their source points)."""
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
    registration must say it found nothing (the issue's case: 4 inliers of 44, 54 degrees off)."""
    cloud, target, skp, tkp, ds, dt, truth, wrong = planted_wrong_consensus(scene, planted)
    r = register(cloud[skp], target[tkp], ds, dt, RansacOptions(seed=0), IcpOptions(), source_cloud=cloud,
                 target_cloud=target)
    assert r.ransac_fit is not None and r.ransac_fit.num_inliers >= planted  # RANSAC found the planted transform
    assert rotation_error_deg(r.ransac_fit.transformation, wrong) < 2.0
    assert r.success is False and r.reason == "insufficient_evidence", (r.evidence, r.message)
    assert np.array_equal(r.transformation, np.eye(4)) and r.transform_source == "none"
    assert r.evidence["overlap"] < SuccessRule().min_overlap and r.summary()["stages"]["ransac"] is not None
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


def test_the_rule_weighs_each_piece_of_evidence():
    from mvdesc.registration import rule_failure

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


def shifted(t: np.ndarray, dx=0.0, dy=0.0, dz=0.0, deg=0.0) -> np.ndarray:
    """``t`` followed by a turn of ``deg`` about the y axis through (0, 0, 1.5) and a shift (metres)."""
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("y", deg, degrees=True).as_matrix()
    turn[:3, 3] = np.array([0.0, 0.0, 1.5]) - turn[:3, :3] @ np.array([0.0, 0.0, 1.5]) + [dx, dy, dz]
    return turn @ t


def two_scans(scene: np.ndarray, g: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene as two scans, each in its sensor's frame: ``target`` (the scene, float64), the
    source sensor's pose ``sensor`` (30 cm to the right, turned 10 degrees: the true
    source -> target transform) and ``source`` (the same surfaces in that sensor's frame, with
    2 mm of noise drawn from ``g`` when given)."""
    target = scene.astype(np.float64)
    sensor = np.eye(4)
    sensor[:3, :3] = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    sensor[:3, 3] = [0.3, 0.0, 0.0]
    source = apply(np.linalg.inv(sensor), target)
    if g is not None:
        source = source + g.normal(scale=0.002, size=target.shape)
    return target, sensor, source


def test_free_space_tells_a_wrong_pose_from_the_right_one(scene):
    """Two scans of the scene from sensors 30 cm apart, each in its own sensor's frame: under the
    true pose neither puts points in front of what the other saw; a pose sliding the scene
    sideways, toward or away from the sensor, or turning it, puts much of one cloud in space the
    other's sensor saw through, in both directions of the test."""
    from mvdesc.registration import free_space_violation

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
    assert free_space_violation(source + moved, target + moved, shifted(sensor, dz=0.4) @ _shift(-moved),
                                sensor_origin=moved) > 0.2


def _shift(v) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = v
    return t


def test_chance_inliers_and_confidence():
    from mvdesc.registration import chance_inliers, support_confidence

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
    # RANSAC found the slide (its matches are nearest points, up to 1 cm off): measured 1.1 deg / 6.9 cm from it
    assert rotation_error_deg(r.ransac_fit.transformation, wrong) < 3 and translation_error(r.ransac_fit.transformation, wrong) < 0.1
    assert r.evidence["overlap"] > 0.2 and r.evidence["inliers"] >= 12  # overlap and support let it through...
    assert r.evidence["free_space"] > 2 * SuccessRule().max_free_space  # ...the free space does not (measured 0.21)
    assert r.success is False and r.reason == "insufficient_evidence" and "saw empty" in r.message
    unchecked = register(*args, source_cloud=source, target_cloud=target,
                         rule=SuccessRule(max_free_space=None, max_refinement_deg=None, max_refinement_m=None))
    assert unchecked.success is True  # what the rule said before the checks


def test_an_unrefined_near_miss_is_not_a_success(scene):
    """RANSAC's pose can be a near-miss with the evidence of a right one (Kitchen's: 8-14 degrees,
    32-45 cm off): here matches on real surfaces agree with the scene turned 14 degrees about a
    point 1.5 m ahead, the clouds overlap under it and it puts little in free space. Returned
    unrefined (no ICP asked), it is not reported as found, since ICP on the clouds moves it by about
    as much as it is off; the default path returns the refined pose, near the truth."""
    from scipy.spatial import cKDTree

    g = np.random.default_rng(7)
    target, sensor, source = two_scans(scene[::2], g)
    near = shifted(sensor, deg=14.0)
    skp = g.choice(len(source), 60, replace=False)
    tkp = cKDTree(target).query(apply(near, source[skp]))[1]  # each match agrees with the near-miss
    codes = g.normal(size=(60, 16)).astype(np.float32)
    args = (source[skp], target[tkp], codes, codes, RansacOptions(seed=0))
    clouds = dict(source_cloud=source, target_cloud=target, voxel=0.02)
    rule = SuccessRule()
    alone = register(*args, None, **clouds)
    found = alone.ransac_fit.transformation
    # a wrong pose by the success table's measure, with a right pose's evidence (measured: 43 of 60 matches
    # agree, overlap 0.74, free space 1.4 %; ICP moves it 12.5 degrees / 32 cm)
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
