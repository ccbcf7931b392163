"""Paired comparison of two evaluation runs (``compute_paired_difference``); the pose errors the
metrics report come from their one home."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc import protocol
from mvdesc.evaluation import metrics
from mvdesc.evaluation.metrics import compute_paired_difference
from mvdesc.registration import pose_errors


def rows(values, key="inlier_ratio", scene="s"):
    return [{"scene": scene, "i": k, "j": k + 1, key: v} for k, v in enumerate(values)]


def test_known_answers_of_the_sign_test_and_the_means():
    a = rows([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    b = rows([0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    r = compute_paired_difference(a, b)
    assert r["pairs"] == 6 and (r["b_higher"], r["b_lower"], r["equal"]) == (6, 0, 0)
    assert r["sign_test_p"] == pytest.approx(2 / 64)  # both tails of 6 of 6
    assert r["mean_difference"] == pytest.approx(0.1)
    assert r["mean_a"] == pytest.approx(0.35) and r["mean_b"] == pytest.approx(0.45)
    # every pair moved by the same amount: the interval is that amount
    assert r["interval"] == pytest.approx([0.1, 0.1])


def test_two_of_five_unequal_pairs_and_ties():
    a = rows([0.3, 0.3, 0.3, 0.3, 0.3])
    b = rows([0.3, 0.3, 0.3, 0.4, 0.2])
    r = compute_paired_difference(a, b)
    assert (r["b_higher"], r["b_lower"], r["equal"]) == (1, 1, 3)
    assert r["sign_test_p"] == 1.0
    assert r["interval"][0] < 0 < r["interval"][1]
    same = compute_paired_difference(a, a)
    assert same["sign_test_p"] == 1.0 and same["interval"] == [0.0, 0.0]


def test_a_noisy_shift_is_found_and_noise_alone_is_not():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.05, 0.5, size=40)  # the pairs' own difficulty, far larger than the shift
    noise = rng.normal(0, 0.01, size=40)
    shifted = compute_paired_difference(rows(base), rows(base + 0.02 + noise))
    assert shifted["interval"][0] > 0 and shifted["sign_test_p"] < 0.01
    unshifted = compute_paired_difference(rows(base), rows(base + noise))
    assert unshifted["interval"][0] < 0 < unshifted["interval"][1] and unshifted["sign_test_p"] > 0.05


def test_rows_are_matched_by_pair_not_by_order_and_booleans_count():
    a = rows([True, False, False], key="success")
    b = list(reversed(rows([True, True, False], key="success")))
    r = compute_paired_difference(a, b, key="success")
    assert (r["b_higher"], r["b_lower"], r["equal"]) == (1, 0, 2)
    assert r["mean_a"] == pytest.approx(1 / 3) and r["mean_b"] == pytest.approx(2 / 3)


def test_the_bootstrap_is_seeded():
    a, b = rows([0.1, 0.4, 0.2, 0.3]), rows([0.2, 0.3, 0.25, 0.5])
    assert compute_paired_difference(a, b, seed=1) == compute_paired_difference(a, b, seed=1)
    assert compute_paired_difference(a, b, seed=1)["interval"] != compute_paired_difference(a, b, seed=2)["interval"]


@pytest.mark.parametrize("b, message", [
    (rows([0.1, 0.2]), "different pairs"),
    (rows([0.1, 0.2, 0.3], scene="other"), "different pairs"),
    (rows([0.1, float("nan"), 0.3]), "no finite"),
    (rows([0.1, 0.2, 0.3]) + rows([0.4]), "twice"),
])
def test_unpaired_or_missing_values_are_refused(b, message):
    with pytest.raises(ValueError, match=message):
        compute_paired_difference(rows([0.1, 0.2, 0.3]), b)


def test_empty_runs_and_bad_settings_are_refused():
    with pytest.raises(ValueError, match="no pairs"):
        compute_paired_difference([], [])
    with pytest.raises(ValueError, match="confidence"):
        compute_paired_difference(rows([0.1]), rows([0.2]), confidence=1.0)
    with pytest.raises(ValueError, match="resamples"):
        compute_paired_difference(rows([0.1]), rows([0.2]), resamples=0)


def test_pose_errors_have_one_home():
    """The per-pair rotation / translation errors and the protocol's simple success rule use the
    registration's measures, not copies."""
    for name in ("rotation_error_deg", "translation_error"):
        assert getattr(metrics, name) is getattr(pose_errors, name)
        assert getattr(protocol, name) is getattr(pose_errors, name)
    t = np.eye(4)
    t[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 degrees about z
    t[:3, 3] = [0.3, 0.4, 0.0]
    assert pose_errors.rotation_error_deg(t, np.eye(4)) == pytest.approx(90.0)
    assert pose_errors.translation_error(t, np.eye(4)) == pytest.approx(0.5)
