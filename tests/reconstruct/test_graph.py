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
