"""Pose estimators: SC2 (second-order spatial compatibility), Open3D's correspondence RANSAC, their options."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc.errors import InputError
from mvdesc.registration import ESTIMATORS, NoEstimate, RansacOptions, Sc2Options, ransac, rotation_error_deg, translation_error
from mvdesc.registration.sc2 import compatibility, leading_vector, sc2_estimate, second_order, weighted_kabsch


def test_ransac_is_reproducible_call_after_call():
    """Exact correspondences make every minimal sample a near-tie, where Open3D's multi-threaded
    loop picks a winner by thread timing. The default (one thread) gives one answer, and
    Open3D's thread limit is restored."""
    import open3d as o3d

    g = np.random.default_rng(0)
    src = g.uniform(-1, 1, (150, 3))
    tgt = apply(rigid(4), src)
    corr = np.stack([np.arange(150), np.arange(150)], 1)
    limit = o3d.utility.get_max_threads()
    answers = {ransac(src, tgt, corr, RansacOptions()).tobytes() for _ in range(200)}
    assert len(answers) == 1
    assert o3d.utility.get_max_threads() == limit


def test_every_estimator_recovers_exact_correspondences():
    g = np.random.default_rng(1)
    src = g.uniform(-1, 1, (100, 3))
    truth = rigid(1)
    corr = np.stack([np.arange(100), np.arange(100)], 1)
    assert set(ESTIMATORS) == {"sc2", "ransac"}
    for name, estimate in ESTIMATORS.items():
        t, info = estimate(src, apply(truth, src), corr, RansacOptions(estimator=name))
        assert t.shape == (4, 4) and t.dtype == np.float64 and info["hypotheses"] >= 1, name
        assert rotation_error_deg(t, truth) < 0.1 and translation_error(t, truth) < 1e-3, name


def test_too_few_correspondences():
    src = np.random.default_rng(2).uniform(-1, 1, (10, 3))
    corr = np.stack([np.arange(10), np.arange(10)], 1)
    with pytest.raises(InputError):
        ESTIMATORS["ransac"](src, src, corr[:2], RansacOptions())
    with pytest.raises(NoEstimate) as e:
        ESTIMATORS["sc2"](src, src, corr[:2], RansacOptions())
    assert e.value.reason == "too_few_correspondences"


def planted(n=600, right=30, seed=3, noise=0.005):
    """``n`` correspondences of which ``right`` follow a known pose (5 mm noise) and the rest
    pair random points of a 4 m room: a low-overlap problem (5 % right)."""
    g = np.random.default_rng(seed)
    truth = rigid(seed)
    src = g.uniform(-2, 2, (n, 3))
    tgt = g.uniform(-2, 2, (n, 3)) + truth[:3, 3]
    tgt[:right] = apply(truth, src[:right]) + g.normal(scale=noise, size=(right, 3))
    return src, tgt, np.stack([np.arange(n), np.arange(n)], 1), truth


def test_sc2_finds_a_pose_that_five_percent_of_the_matches_support():
    src, tgt, corr, truth = planted()
    t, info = sc2_estimate(src, tgt, corr, Sc2Options())
    assert rotation_error_deg(t, truth) < 1.0 and translation_error(t, truth) < 0.02
    assert info["support"] >= 30 and info["seeds"] == info["hypotheses"] <= 120
    shuffled = np.random.default_rng(0).permutation(len(corr))
    again, _ = sc2_estimate(src[shuffled], tgt[shuffled], corr, Sc2Options())
    assert rotation_error_deg(again, truth) < 1.0  # the answer does not hang on the order


@pytest.mark.parametrize("n,right", [(1000, 20), (2000, 20)])  # 98 % and 99 % wrong
def test_sc2_finds_a_consensus_among_98_to_99_percent_outliers(n, right):
    src, tgt, corr, truth = planted(n=n, right=right, seed=5)
    t, info = sc2_estimate(src, tgt, corr, Sc2Options())
    assert rotation_error_deg(t, truth) < 1.0 and translation_error(t, truth) < 0.02 and info["support"] >= right


def test_sc2_is_deterministic():
    src, tgt, corr, _ = planted(seed=4)
    a = sc2_estimate(src, tgt, corr, Sc2Options())
    b = sc2_estimate(src.copy(), tgt.copy(), corr.copy(), Sc2Options())
    assert a[0].tobytes() == b[0].tobytes() and a[1] == b[1]


def test_sc2_refuses_collinear_support():
    t = np.linspace(0, 2, 40)[:, None]
    line = np.hstack([t, 0 * t, 0 * t])
    corr = np.stack([np.arange(40), np.arange(40)], 1)
    with pytest.raises(NoEstimate) as e:
        sc2_estimate(line, line + [0.1, 0.2, 0.3], corr, Sc2Options())
    assert e.value.reason == "degenerate_correspondences"


def test_sc2_caps_its_input():
    src, tgt, corr, _ = planted(n=50)
    with pytest.raises(InputError):
        sc2_estimate(src, tgt, corr, Sc2Options(max_candidates=40))


def test_sc2_building_blocks():
    g = np.random.default_rng(5)
    p = g.uniform(-1, 1, (30, 3))
    truth = rigid(5)
    c = compatibility(p, apply(truth, p), 0.01)
    assert c.dtype == np.float32 and np.all(c == c.T) and np.all(np.diag(c) == 0) and c.sum() == 30 * 29
    two = second_order(c)
    assert np.all(two[c > 0] == 28)  # every other pair is a shared partner
    v = leading_vector(np.ones((4, 4), dtype=np.float32))
    assert v == pytest.approx(np.full(4, 0.5))
    w = np.ones(30)
    w[:3] = 0  # zero weight: those rows do not count
    q = apply(truth, p)
    q[:3] += 1.0
    assert rotation_error_deg(weighted_kabsch(p, q, w), truth) < 1e-6
    mirror = p * [1, 1, -1]
    assert np.linalg.det(weighted_kabsch(p, mirror, np.ones(30))[:3, :3]) == pytest.approx(1.0)


def test_bad_options_rejected():
    for kwargs in ({"distance": 0}, {"ransac_n": 2}, {"max_iterations": 0}, {"confidence": 1.5}, {"seed": -1},
                   {"min_inliers": 0}, {"threads": -1}, {"estimator": "teaser"}, {"candidates": "all"}):
        with pytest.raises(InputError):
            RansacOptions(**kwargs)
    for kwargs in ({"compat": 0}, {"distance": -1}, {"seed_ratio": 0}, {"k1": 10, "k2": 20}, {"k2": 2},
                   {"max_candidates": 2}, {"nms_radius": float("nan")}):
        with pytest.raises(InputError):
            Sc2Options(**kwargs)
    assert RansacOptions(sc2={"k1": 40}).sc2 == Sc2Options(k1=40)
