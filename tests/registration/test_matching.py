"""Candidate correspondences: mutual nearest neighbours in descriptor space, residuals, fits."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc.registration import keypoint_fit, mutual_matches, residuals


def test_mutual_matches():
    a = np.eye(4, dtype=np.float32)
    b = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0.9, 0.1], [0, 0, 0.8, 0.2]], dtype=np.float32)
    m = mutual_matches(a, b)
    # 0<->1, 1<->0, 2<->2 mutual; 3 -> 3 but 3's NN in a is 2 (not mutual)
    np.testing.assert_array_equal(m, [[0, 1], [1, 0], [2, 2]])
    assert mutual_matches(a[:0], b).shape == (0, 2)


def test_residuals_and_keypoint_fit():
    t = rigid(2)
    src = np.random.default_rng(2).uniform(-1, 1, (20, 3))
    tgt = apply(t, src)
    tgt[:5] += [0.2, 0.0, 0.0]  # five correspondences 20 cm off
    corr = np.stack([np.arange(20), np.arange(20)], 1)
    res = residuals(src, tgt, corr, t)
    assert res[:5] == pytest.approx(0.2) and res[5:] == pytest.approx(0.0, abs=1e-12)
    assert residuals(src, tgt, corr[:0], t).shape == (0,)
    fit, inl = keypoint_fit(src, tgt, corr, t, 0.05)
    np.testing.assert_array_equal(inl, np.arange(5, 20))
    assert fit.num_inliers == 15 and fit.fitness == pytest.approx(0.75) and fit.inlier_rmse < 1e-9
    empty, none = keypoint_fit(src, tgt, corr[:0], t, 0.05)
    assert (empty.num_inliers, empty.fitness, empty.inlier_rmse, len(none)) == (0, 0.0, 0.0, 0)
