"""benchmarks.studies.sc2_oracle: what the ground truth says of SC2's candidates and hypotheses."""

from __future__ import annotations

import numpy as np

from benchmarks.lowoverlap import parse_setting
from benchmarks.studies.sc2_oracle import pair_figures, ratio_matches, true_inliers


def _brute_ratio(ds, dt, ratio):
    rows = set()
    for a, b, flip in ((ds, dt, False), (dt, ds, True)):
        d = np.linalg.norm(a[:, None] - b[None], axis=2)
        for r, row in enumerate(d):
            o = np.argsort(row)
            if row[o[0]] < ratio * row[o[1]]:
                rows.add((int(o[0]), r) if flip else (r, int(o[0])))
    return np.array(sorted(rows), dtype=np.int64).reshape(-1, 2)


def test_ratio_matches_are_lowes_test_from_both_sides():
    rng = np.random.default_rng(3)
    ds, dt = rng.normal(size=(60, 8)), rng.normal(size=(45, 8))
    dt[:20] = ds[:20] + rng.normal(scale=0.05, size=(20, 8))  # 20 distinctive pairs
    for ratio in (0.5, 0.9):
        got = ratio_matches(ds, dt, ratio)
        assert np.array_equal(got, _brute_ratio(ds, dt, ratio))
    assert {(k, k) for k in range(20)} <= set(map(tuple, ratio_matches(ds, dt, 0.9).tolist()))


def _planted_pair(rng, truth, n=300, right=60):
    """Target keypoints, the source keypoints the inverse of ``truth`` takes them to (the first
    ``right`` with the same descriptors, the rest unrelated)."""
    tgt = rng.uniform(-2, 2, size=(n, 3))
    inv = np.linalg.inv(truth)
    src = tgt @ inv[:3, :3].T + inv[:3, 3]
    src[right:] = rng.uniform(-2, 2, size=(n - right, 3))
    dt = rng.normal(size=(n, 32)).astype(np.float32)
    ds = rng.normal(size=(n, 32)).astype(np.float32)
    ds[:right] = dt[:right] + rng.normal(scale=0.01, size=(right, 32))
    return src, tgt, ds, dt


def test_pair_figures_count_the_planted_inliers_and_find_the_right_pose_first():
    rng = np.random.default_rng(0)
    c, s = np.cos(0.7), np.sin(0.7)
    truth = np.array([[c, -s, 0, 0.4], [s, c, 0, -0.2], [0, 0, 1, 0.1], [0, 0, 0, 1.0]])
    src, tgt, ds, dt = _planted_pair(rng, truth)
    fi, fj = {"coords": tgt, "descriptors": dt}, {"coords": src, "descriptors": ds}
    got = pair_figures(fi, fj, truth, 300, parse_setting("sc2/both").options, alternatives=8, tolerance=0.1)
    assert got["mutual"]["true"] >= 60 and got["both"]["true"] >= 60
    assert got["right_rank"] == 0 and got["best_support"] >= 60 and got["distinct"] >= 1
    assert got["reachable"] >= 60
    # under a wrong "truth" the planted set is no longer inliers, and no hypothesis is right
    wrong = truth.copy()
    wrong[:3, 3] += 1.0
    off = pair_figures(fi, fj, wrong, 300, parse_setting("sc2/both").options, alternatives=8, tolerance=0.1)
    assert off["both"]["true"] < 10 and off["right_rank"] is None


def test_true_inliers_use_the_tolerance_strictly():
    src = np.zeros((3, 3))
    tgt = np.array([[0.05, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    corr = np.array([[0, 0], [1, 1], [2, 2]])
    assert true_inliers(src, tgt, corr, np.eye(4), 0.1).tolist() == [True, False, False]
