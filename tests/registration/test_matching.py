"""Candidate correspondences: nearest neighbours in descriptor space (mutual, both sides, capped), residuals, fits."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc.registration import candidate_matches, keypoint_fit, mutual_matches, nearest_matches, residuals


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


def test_nearest_matches_from_both_sides():
    a = np.eye(4, dtype=np.float32)
    b = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0.9, 0.1], [0, 0, 0.8, 0.2]], dtype=np.float32)
    # a -> b: 0->1, 1->0, 2->2, 3->3; b -> a: 0->1, 1->0, 2->2, 3->2 (the one row mutual_matches leaves out)
    np.testing.assert_array_equal(nearest_matches(a, b), [[0, 1], [1, 0], [2, 2], [2, 3], [3, 3]])
    g = np.random.default_rng(0)
    da, db = g.normal(size=(300, 8)).astype(np.float32), g.normal(size=(200, 8)).astype(np.float32)
    both, mutual = nearest_matches(da, db), mutual_matches(da, db)
    assert {tuple(r) for r in mutual} <= {tuple(r) for r in both} and len(both) <= 500
    assert len(np.unique(both[:, 0])) == 300 and len(np.unique(both[:, 1])) == 200  # every keypoint has a partner
    assert nearest_matches(da[:0], db).shape == (0, 2)


def test_candidate_cap_keeps_the_nearest_and_says_how_many_went():
    g = np.random.default_rng(1)
    da, db = g.normal(size=(100, 8)).astype(np.float32), g.normal(size=(100, 8)).astype(np.float32)
    full, none_out = candidate_matches(da, db, "both")
    assert none_out == 0 and np.array_equal(full, nearest_matches(da, db))
    capped, out = candidate_matches(da, db, "both", limit=50)
    assert len(capped) == 50 and out == len(full) - 50
    d = np.linalg.norm(da[full[:, 0]] - db[full[:, 1]], axis=1)
    kept = {tuple(r) for r in capped}
    assert max(d[i] for i, r in enumerate(full) if tuple(r) in kept) <= min(d[i] for i, r in enumerate(full) if tuple(r) not in kept)
    assert np.array_equal(capped, np.unique(capped, axis=0))  # still sorted
    assert np.array_equal(candidate_matches(da, db, "mutual")[0], mutual_matches(da, db))


@pytest.mark.parametrize("shape", [(300, 200), (257, 700)])
def test_gram_nearest_neighbours_are_the_k_d_trees(shape):
    """nearest_both_ways (the Gram path, several row blocks) gives the k-d tree's neighbours both
    ways wherever the nearest is unique, also with exact matches and a near-tie planted; among
    exactly equal rows it takes the lowest (the tree takes one of them by its traversal)."""
    from mvdesc.registration.matching import _nearest_gram, nearest_both_ways, nearest_both_ways_tree

    rng = np.random.default_rng(shape[0])
    a = rng.normal(size=(shape[0], 32)).astype(np.float32)
    b = rng.normal(size=(shape[1], 32)).astype(np.float32)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[:20] = a[:20]  # exact matches
    a[30:40] = a[29]  # repeated source rows: exact ties for the target row that matches them
    b[25] = a[29]
    b[50] = np.nextafter(b[51], np.float32(2))  # a near-tie: b[50] and b[51] differ in one last bit
    a[60] = b[51]
    ref = nearest_both_ways_tree(a, b)
    got = nearest_both_ways(a, b)
    np.testing.assert_array_equal(got[0], ref[0])
    assert got[0][60] == 51  # the near-tie told apart
    tied = np.zeros(len(b), bool)
    tied[25] = True
    np.testing.assert_array_equal(got[1][~tied], ref[1][~tied])
    assert got[1][25] == 29 and ref[1][25] in range(29, 40)
    s2t, s_tie, t2s, t_tie = _nearest_gram(a.astype(np.float64), b.astype(np.float64), block=64)
    assert t_tie[25] and s_tie[60]  # the product cannot tell these apart: exact distances decide
    np.testing.assert_array_equal(s2t[~s_tie], ref[0][~s_tie])
    np.testing.assert_array_equal(t2s[~t_tie], ref[1][~t_tie])
    # one row on a side: exact distances throughout
    one = nearest_both_ways(a[:1], b)
    assert one[0].tolist() == ref[0][:1].tolist() and one[1].tolist() == [0] * len(b)


def test_two_nearest_matches_hold_both_sides_nearest_and_runners_up():
    """top2: every keypoint's nearest and second-nearest partner from both sides, each pair once;
    a superset of "both"; one neighbour where the other side has one keypoint."""
    from mvdesc.registration.matching import two_nearest_matches

    rng = np.random.default_rng(4)
    a = rng.normal(size=(40, 8)).astype(np.float32)
    b = rng.normal(size=(30, 8)).astype(np.float32)
    top2 = two_nearest_matches(a, b)
    d = ((a[:, None] - b[None]) ** 2).sum(-1)
    want = {(s, int(t)) for s in range(40) for t in np.argsort(d[s])[:2]}
    want |= {(int(s), t) for t in range(30) for s in np.argsort(d[:, t])[:2]}
    assert {tuple(r) for r in top2.tolist()} == want and len(top2) == len(want)
    assert {tuple(r) for r in nearest_matches(a, b).tolist()} <= want
    assert candidate_matches(a, b, "top2")[0].tolist() == top2.tolist()
    assert two_nearest_matches(a, b[:1]).tolist() == [[s, 0] for s in range(40)]
    assert two_nearest_matches(a[:0], b).shape == (0, 2)
