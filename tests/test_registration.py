"""Registration: mutual matching, RANSAC on keypoints, direction, repeatability, ICP."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mvdesc.cloud import InputError
from mvdesc.registration import (
    IcpOptions,
    RansacOptions,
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


def test_too_few_matches_gives_identity():
    src, tgt, dsrc, dtgt, _ = synthetic_problem(n=2, outliers=0.0)
    r = register(src, tgt, dsrc, dtgt)
    assert np.array_equal(r.transformation, np.eye(4))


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
    assert info["fitness"] > 0.9


def test_bad_options_rejected():
    for kwargs in ({"distance": 0}, {"ransac_n": 2}, {"max_iterations": 0}, {"confidence": 1.5}, {"seed": -1}):
        with pytest.raises(InputError):
            RansacOptions(**kwargs)
