"""Pose estimators: Open3D's correspondence RANSAC and its options."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc.errors import InputError
from mvdesc.registration import ESTIMATORS, RansacOptions, ransac, rotation_error_deg, translation_error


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
    for name, estimate in ESTIMATORS.items():
        t = estimate(src, apply(truth, src), corr, RansacOptions())
        assert t.shape == (4, 4) and t.dtype == np.float64, name
        assert rotation_error_deg(t, truth) < 0.1 and translation_error(t, truth) < 1e-3, name
        with pytest.raises(InputError):
            estimate(src, src, corr[:2], RansacOptions())


def test_bad_options_rejected():
    for kwargs in ({"distance": 0}, {"ransac_n": 2}, {"max_iterations": 0}, {"confidence": 1.5}, {"seed": -1},
                   {"min_inliers": 0}, {"threads": -1}):
        with pytest.raises(InputError):
            RansacOptions(**kwargs)
