"""NeighbourSearch (mvdesc.ops.neighbours): k nearest and radius lists by one rule (squared
distance summed as (dx dx + dy dy) + dz dz in float64, ties by the lower index, "within" strictly
below the radius), the same from the compiled grid and from the tree it falls back on, and
Open3D's KD-tree's lists wherever nothing is tied."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from mvdesc import _native
from mvdesc._open3d import open3d
from mvdesc.ops import neighbours
from mvdesc.ops.neighbours import NeighbourSearch

compiled = pytest.mark.skipif(not _native.available(), reason=f"compiled kernels unavailable: {_native.error()}")


@pytest.fixture(params=["grid", "tree"])
def path(request, monkeypatch):
    """Each test runs on the compiled grid and on the tree (the kernels turned off)."""
    if request.param == "grid" and not _native.available():
        pytest.skip(f"compiled kernels unavailable: {_native.error()}")
    if request.param == "tree":
        monkeypatch.setattr(neighbours, "_compiled_grid", lambda points, h: None)
    return request.param


def _squared(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    d = points[None, :, :] - queries[:, None, :]
    return (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]


def _rule_knn(points: np.ndarray, queries: np.ndarray, k: int) -> np.ndarray:
    idx = np.arange(len(points))
    return np.stack([np.lexsort((idx, row))[:k] for row in _squared(points, queries)])


def _rule_radius(points: np.ndarray, queries: np.ndarray, r: float) -> list[np.ndarray]:
    out = []
    for row in _squared(points, queries):
        near = np.flatnonzero(row < r * r)
        out.append(near[np.lexsort((near, row[near]))])
    return out


def _clouds():
    rng = np.random.default_rng(0)
    scattered = rng.random((6000, 3)) * [2.0, 1.5, 1.0]
    g = np.arange(0, 0.4, 0.01)
    u, v = np.meshgrid(g, g)
    gridded = np.concatenate([np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1),
                              np.stack([u.ravel(), np.zeros(u.size), v.ravel() + 0.01], 1)])  # ties everywhere
    return rng, scattered, gridded


def _queries(rng, pts):
    """On the points, just off them, far outside the cloud and above it."""
    return np.concatenate([pts[rng.choice(len(pts), 60, replace=False)], pts[:10] + 0.003,
                           [[40.0, -3.0, 9.0], [0.2, 0.2, 0.5]]])


@pytest.mark.parametrize("k", [1, 7, 30])
def test_knn_is_the_rule_ties_by_index(path, k):
    rng, scattered, gridded = _clouds()
    for pts in (scattered, gridded):
        q = _queries(rng, pts)
        np.testing.assert_array_equal(NeighbourSearch(pts).knn(q, k), _rule_knn(pts, q, k))
    few = scattered[:7]
    np.testing.assert_array_equal(NeighbourSearch(few).knn(few[:3], 7), _rule_knn(few, few[:3], 7))  # k = N


@pytest.mark.parametrize("radius", [0.05, 0.12])
def test_radius_is_strictly_within_nearest_first_ties_by_index(path, radius):
    rng, scattered, gridded = _clouds()
    for pts in (scattered, gridded):
        q = _queries(rng, pts)
        got = NeighbourSearch(pts).radius(q, radius)
        assert all(np.array_equal(g, r) for g, r in zip(got, _rule_radius(pts, q, radius), strict=True))
    edge = np.array([[0.0, 0, 0], [0.5, 0, 0], [0, 0.25, 0], [1, 1, 1]])
    assert NeighbourSearch(edge).radius(edge[:1], 0.5)[0].tolist() == [0, 2]  # at exactly the radius: out
    assert [len(x) for x in NeighbourSearch(edge).radius(edge, 0.0)] == [0] * 4


def test_the_lists_are_open3ds_where_nothing_is_tied():
    rng, scattered, _ = _clouds()
    q = scattered[rng.choice(len(scattered), 40, replace=False)] + 0.001
    o3d = open3d()
    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scattered)))
    search = NeighbourSearch(scattered)
    np.testing.assert_array_equal(search.knn(q, 30), np.stack([np.asarray(tree.search_knn_vector_3d(x, 30)[1]) for x in q]))
    for x, got in zip(q, search.radius(q, 0.1), strict=True):
        np.testing.assert_array_equal(got, np.asarray(tree.search_radius_vector_3d(x, 0.1)[1]))


def test_bad_queries_and_sizes_are_refused(path):
    _, scattered, _ = _clouds()
    search = NeighbourSearch(scattered[:50])
    with pytest.raises(ValueError, match="k must be 1 to 50"):
        search.knn(scattered[:2], 51)
    with pytest.raises(ValueError, match="k must be"):
        search.knn(scattered[:2], 0)
    with pytest.raises(ValueError, match="finite"):
        search.knn(np.array([[np.nan, 0.0, 0.0]]), 3)
    with pytest.raises(ValueError, match="finite"):
        search.radius(np.array([[0.0, np.inf, 0.0]]), 0.1)
    assert search.knn(np.zeros((0, 3)), 3).shape == (0, 3)
    assert search.radius(np.zeros((0, 3)), 0.1) == []
    assert [len(x) for x in NeighbourSearch(np.zeros((0, 3))).radius(scattered[:2], 0.1)] == [0, 0]


@compiled
def test_split_queries_and_threads_give_the_same_lists(monkeypatch):
    rng, scattered, gridded = _clouds()
    q = np.concatenate([gridded, scattered[:3000]])
    search = NeighbourSearch(gridded)
    whole = search.knn(q, 30)
    monkeypatch.setattr(_native, "SPLIT_QUERIES", 64)  # many blocks over the helper threads
    np.testing.assert_array_equal(NeighbourSearch(gridded).knn(q, 30), whole)
    shared, out = NeighbourSearch(gridded), [None] * 4  # one search, its grid built by racing callers

    def ask(i):
        out[i] = shared.knn(q, 30)

    workers = [threading.Thread(target=ask, args=(i,)) for i in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert all(np.array_equal(o, whole) for o in out)
    assert shared.nbytes > shared.points.nbytes  # the grid it built is counted


@compiled
def test_radius_lists_split_over_threads_are_the_same_lists(monkeypatch):
    """Lists of hundreds of tied points (the sort's long runs), asked in one block and in many."""
    rng, scattered, gridded = _clouds()
    q = np.concatenate([gridded[::7], scattered[:200]])
    before = _native.set_num_threads(1)
    try:
        one = NeighbourSearch(gridded).radius(q, 0.12)
        _native.set_num_threads(4)
        monkeypatch.setattr(_native, "SPLIT_WITHIN", 8)
        many = NeighbourSearch(gridded).radius(q, 0.12)
    finally:
        _native.set_num_threads(before)
    assert max(len(x) for x in one) > 400
    assert all(np.array_equal(a, b) for a, b in zip(one, many, strict=True))
    want = _rule_radius(gridded, q[:40], 0.12)
    assert all(np.array_equal(a, b) for a, b in zip(many[:40], want, strict=True))
