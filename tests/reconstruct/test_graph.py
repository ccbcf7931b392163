"""Candidate pairs and the pose graph on small hand-made cases: the pre-selection's order, the
spanning tree's choices, fragments not connected to fragment 0 left unplaced."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.errors import InputError
from mvdesc.reconstruct.pairs import candidate_pairs
from mvdesc.reconstruct.posegraph import Edge, optimise, spanning_tree


def _shift(x: float, y: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [x, y, 0.0]
    return t


def test_all_pairs_and_sequential_order():
    assert [(c.i, c.j, c.odometry) for c in candidate_pairs(3)] == [(0, 1, False), (0, 2, False), (1, 2, False)]
    seq = candidate_pairs(4, sequential=True)
    assert [(c.i, c.j) for c in seq[:3]] == [(0, 1), (1, 2), (2, 3)] and all(c.odometry for c in seq[:3])
    assert sorted((c.i, c.j) for c in seq[3:]) == [(0, 2), (0, 3), (1, 3)] and not any(c.odometry for c in seq[3:])


def test_max_pairs_keeps_neighbours_then_most_mutual_matches():
    counts = {(0, 2): 5, (0, 3): 40, (1, 3): 12}
    seq = candidate_pairs(4, sequential=True, max_pairs=5, mutual_count=lambda i, j: counts[(i, j)])
    assert [(c.i, c.j) for c in seq] == [(0, 1), (1, 2), (2, 3), (0, 3), (1, 3)]
    assert [c.mutual for c in seq[3:]] == [40, 12]
    flat = candidate_pairs(3, max_pairs=1, mutual_count=lambda i, j: {(0, 1): 3, (0, 2): 9, (1, 2): 9}[(i, j)])
    assert [(c.i, c.j) for c in flat] == [(0, 2)]  # ties by index
    with pytest.raises(InputError):
        candidate_pairs(3, max_pairs=0)


def test_spanning_tree_prefers_odometry_then_confidence():
    """Grown from fragment 0: the most confident edge out of 0 first, then the odometry edge
    reached from there before the less confident one out of 0; planted edges never."""
    info = np.eye(6) * 100
    edges = [Edge(0, 1, _shift(-1.0), info, confidence=0.9), Edge(1, 2, _shift(-1.0), info, odometry=True),
             Edge(0, 2, _shift(-2.5), info, confidence=0.99), Edge(0, 1, _shift(-9.0), info, planted=True)]
    poses, in_tree = spanning_tree(3, edges)
    assert in_tree == [False, True, True, False]
    np.testing.assert_allclose(poses[2][:3, 3], [-2.5, 0.0, 0.0])  # P_j = P_i T (T moves j into i)
    np.testing.assert_allclose(poses[1][:3, 3], [-1.5, 0.0, 0.0])  # P_i = P_j T^-1


def test_unconnected_fragment_is_unplaced_not_guessed():
    info = np.eye(6) * 100
    edges = [Edge(0, 1, np.linalg.inv(_shift(1.0)), info, confidence=0.5), Edge(2, 3, _shift(0.5), info)]
    result = optimise(4, edges, 0.05)
    assert sorted(result.poses) == [0, 1] and result.unplaced == {2: "not_connected", 3: "not_connected"}
    np.testing.assert_allclose(result.poses[1][:3, 3], [-1.0, 0.0, 0.0], atol=1e-9)
    assert result.kept == [True, None]


def _turn(deg: float, x: float, y: float = 0.0) -> np.ndarray:
    t = _shift(x, y)
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def test_symmetric_wrong_edges_that_win_the_tree_are_undone_by_the_evidence():
    """Fragments 0..4 a metre apart; fragment 4's one right edge (3, 4) is weaker than three
    wrong ones (0, 4), (1, 4), (2, 4) that agree with each other (a symmetry: 4 turned 180
    degrees and 0.8 m off), so the greedy tree reaches 4 through (0, 4) and the optimisation
    keeps the wrong three. An evidence that prefers 4 at its true pose (as the free space the
    others saw would) makes the search start 4 through (3, 4) and keep it, after trying (and
    refusing) fragment 3 moved to 4's wrong frame: 3 rests on one kept edge, 4 on three."""
    info = np.eye(6) * 100
    truth = {k: _shift(float(k)) for k in range(5)}
    wrong4 = truth[4] @ _turn(180.0, 0.8)

    def edge(i: int, j: int, p_j: np.ndarray, inliers: int) -> Edge:
        return Edge(i, j, np.linalg.inv(truth[i]) @ p_j, info, confidence=1.0, inliers=inliers)

    edges = [edge(0, 1, truth[1], 80), edge(1, 2, truth[2], 80), edge(2, 3, truth[3], 80), edge(3, 4, truth[4], 61),
             edge(0, 4, wrong4, 95), edge(1, 4, wrong4, 92), edge(2, 4, wrong4, 90)]

    def evidence(k: int, poses: dict[int, np.ndarray]) -> float:
        return float(np.linalg.norm(poses[k][:3, 3] - truth[k][:3, 3]) + np.linalg.norm(poses[k][:3, :3] - truth[k][:3, :3]))

    trapped = optimise(5, edges, 0.05, evidence=evidence, max_alternatives=0)
    assert trapped.in_tree[4] and trapped.kept[3] is False  # the trap: wrong start, right edge pruned
    np.testing.assert_allclose(trapped.poses[4], wrong4, atol=1e-6)
    assert optimise(5, edges, 0.05).kept == trapped.kept  # no evidence: no search
    result = optimise(5, edges, 0.05, evidence=evidence)
    for k in range(5):
        np.testing.assert_allclose(result.poses[k], truth[k], atol=1e-6)
    assert result.kept == [True, True, True, True, False, False, False] and result.in_tree[3]
    assert [(a["fragment"], a["edge"], a["chosen"]) for a in result.alternatives] == [(3, [3, 4], False), (4, [3, 4], True)]
