"""RadiusIndex (ops/neighbours.py): the compiled grid search gives scipy's cKDTree's answers bit
for bit (nearest below a bound, counts and pairs at most a radius away), boundaries included, and
the tree answers where the grid cannot (no compiled kernels, points not finite)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mvdesc import _native
from mvdesc.ops.neighbours import RadiusIndex

compiled = pytest.mark.skipif(not _native.available(), reason=f"compiled kernels unavailable: {_native.error()}")


def _scan(n: int, seed: int) -> np.ndarray:
    """A gridded, noisy room-scale surface (ties in distance) plus scattered points, metres."""
    g = np.random.default_rng(seed)
    u = np.round(g.uniform(-1.5, 1.5, (n, 2)) / 0.025) * 0.025
    z = 0.3 * np.sin(2.0 * u[:, 0]) + g.normal(scale=0.003, size=n)
    pts = np.column_stack([u, z + 2.0])
    pts[: n // 10] = g.uniform(-2, 2, (n // 10, 3))
    return pts


def _tree_pairs(pts: np.ndarray, r: float) -> np.ndarray:
    p = cKDTree(pts).query_pairs(r, output_type="ndarray").reshape(-1, 2).astype(np.int64)
    return p[np.lexsort((p[:, 1], p[:, 0]))]


@compiled
@pytest.mark.parametrize("radius", [0.01, 0.05, 0.1, 0.7])
def test_grid_answers_are_the_trees(radius):
    pts = _scan(5000, 1)
    g = np.random.default_rng(2)
    queries = np.concatenate([_scan(3000, 3), pts[:200] + g.normal(scale=radius / 2, size=(200, 3)),
                              pts[200:300], g.uniform(-30, 30, (50, 3))])  # on the points, and far outside
    index, tree = RadiusIndex(pts), cKDTree(pts)
    assert np.array_equal(index.nearest(queries, radius), tree.query(queries, k=1, distance_upper_bound=radius)[0])
    assert np.array_equal(index.count(queries, radius), tree.query_ball_point(queries, radius, return_length=True))
    assert np.array_equal(index.pairs(radius), _tree_pairs(pts, radius))
    assert index._grid(radius) is not None  # the grid answered


@compiled
def test_boundaries_are_the_trees():
    """A point exactly ``r`` away: not below the bound (nearest), but at most ``r`` (counts, pairs);
    one rounding step inside or outside changes the answer both ways alike."""
    r = 0.1
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, np.nextafter(0.1, 1.0)],
                    [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])  # a duplicate: distance 0
    queries = np.array([[0.2, 0.0, 0.0], [0.0, 0.0, 0.2], [np.nextafter(0.2, 0.0), 0.0, 0.0], [1.0, 1.0, 1.1],
                        [-0.1, 0.0, 0.0]])
    index, tree = RadiusIndex(pts), cKDTree(pts)
    for rr in (r, np.nextafter(r, 0.0), np.nextafter(r, 1.0)):
        assert np.array_equal(index.nearest(queries, rr), tree.query(queries, k=1, distance_upper_bound=rr)[0]), rr
        assert np.array_equal(index.count(queries, rr), tree.query_ball_point(queries, rr, return_length=True)), rr
        assert np.array_equal(index.pairs(rr), _tree_pairs(pts, rr)), rr
    assert np.isinf(index.nearest(queries[4:], r)[0])  # exactly r: the tree's strict bound
    assert index.count(queries[4:], r)[0] == 1  # exactly r: within


@pytest.mark.parametrize("native", [True, False])
def test_edge_cases(monkeypatch, native):
    if not native:
        monkeypatch.setattr(_native, "available", lambda: False)
    elif not _native.available():
        pytest.skip(f"compiled kernels unavailable: {_native.error()}")
    pts = _scan(500, 4)
    index = RadiusIndex(pts)
    assert index.nearest(np.zeros((0, 3)), 0.1).shape == (0,)
    assert index.count(np.zeros((0, 3)), 0.1).shape == (0,)
    assert RadiusIndex(np.zeros((0, 3))).nearest(pts[:3], 0.1).tolist() == [np.inf] * 3
    assert RadiusIndex(np.zeros((0, 3))).count(pts[:3], 0.1).tolist() == [0] * 3
    assert RadiusIndex(pts[:1]).pairs(0.1).shape == (0, 2)
    # a radius of zero: only exact duplicates (the tree answers)
    dup = np.concatenate([pts[:5], pts[:2]])
    assert RadiusIndex(dup).pairs(0.0).tolist() == [[0, 5], [1, 6]]
    assert RadiusIndex(dup).count(pts[:1], 0.0).tolist() == [2]
    # queries that are not finite have no neighbour, as in the tree
    q = np.array([[np.nan, 0.0, 2.0], [np.inf, 0.0, 0.0]])
    assert np.isinf(index.nearest(q, 0.5)).all() and index.count(q, 0.5).tolist() == [0, 0]
    assert np.array_equal(index.nearest(pts[:50], 0.05), cKDTree(pts).query(pts[:50], k=1, distance_upper_bound=0.05)[0])


def test_points_the_grid_cannot_hold_go_to_the_tree():
    pts = _scan(300, 5)
    pts[7] = np.nan
    index = RadiusIndex(pts)
    assert index._grid(0.1) is None
    wide = np.array([[0.0, 0.0, 0.0], [1e9, 1e9, 1e9], [0.05, 0.0, 0.0]])  # too many cells for int64 keys
    assert RadiusIndex(wide)._grid(1e-6) is None
    assert RadiusIndex(wide).pairs(0.06).tolist() == [[0, 2]]


@pytest.mark.parametrize("grid", [True, False])
def test_nearest_index_is_the_nearest_below_the_bound_ties_by_index(grid):
    if grid and not _native.available():
        pytest.skip(f"compiled kernels unavailable: {_native.error()}")
    pts = _scan(3000, 5)
    g = np.random.default_rng(6)
    queries = np.concatenate([pts[:300] + g.normal(scale=0.01, size=(300, 3)), pts[300:400],  # on points: d = 0
                              pts[:50] + [0.0125, 0.0, 0.0], g.uniform(-30, 30, (20, 3)), [[np.nan, 0, 0]]])
    for bound in (0.0125, 0.05):
        index = RadiusIndex(pts)
        if not grid:
            index._grids[bound] = None  # the tree answers
        idx, d2 = index.nearest_index(queries, bound)
        diff = pts[None] - queries[:, None]
        full = (diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]) + diff[..., 2] * diff[..., 2]
        for i, row in enumerate(full):
            near = np.flatnonzero(row < bound * bound)
            if not len(near):
                assert idx[i] == -1 and d2[i] == np.inf
            else:
                j = near[np.lexsort((near, row[near]))[0]]
                assert idx[i] == j and d2[i] == row[j]
    assert RadiusIndex(pts[:0]).nearest_index(queries[:3], 0.1)[0].tolist() == [-1, -1, -1]
