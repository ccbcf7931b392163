"""Neighbour queries return Open3D's KD-tree answers, with or without the tree (mvdesc.ops.neighbours)."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc._open3d import open3d
from mvdesc.ops import neighbours
from mvdesc.ops.neighbours import NeighbourSearch


@pytest.fixture(autouse=True)
def _direct_search(monkeypatch):
    """These tests import Open3D for the reference answers; the direct search is what they test."""
    monkeypatch.setattr(neighbours, "open3d_loaded", lambda: False)


def _tree(points):
    o3d = open3d()
    return o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))


def _clouds():
    rng = np.random.default_rng(0)
    scattered = rng.random((6000, 3)) * [2.0, 1.5, 1.0]
    g = np.arange(0, 0.4, 0.01)
    u, v = np.meshgrid(g, g)
    gridded = np.concatenate([np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1),
                              np.stack([u.ravel(), np.zeros(u.size), v.ravel() + 0.01], 1)])  # ties everywhere
    return rng, scattered, gridded


def test_knn_equals_open3d_and_asks_the_tree_only_on_ties():
    rng, scattered, gridded = _clouds()
    for pts, ties in ((scattered, False), (gridded, True)):
        q = np.concatenate([pts[rng.choice(len(pts), 40, replace=False)], pts[:5] + 0.003])
        search = NeighbourSearch(pts)
        got = search.knn(q, 30)
        tree = _tree(pts)
        ref = np.stack([np.asarray(tree.search_knn_vector_3d(x, 30)[1]) for x in q])
        np.testing.assert_array_equal(got, ref)
        assert (search._tree is not None) == ties  # direct answers where nothing was tied
    few = scattered[:7]
    np.testing.assert_array_equal(NeighbourSearch(few).knn(few[:3], 7),
                                  np.stack([np.asarray(_tree(few).search_knn_vector_3d(x, 7)[1]) for x in few[:3]]))


def test_radius_equals_open3d_strictly_within_nearest_first():
    rng, scattered, gridded = _clouds()
    for pts in (scattered, gridded):
        q = pts[rng.choice(len(pts), 20, replace=False)]
        got = NeighbourSearch(pts).radius(q, 0.12)
        tree = _tree(pts)
        for x, g in zip(q, got):
            np.testing.assert_array_equal(g, np.asarray(tree.search_radius_vector_3d(x, 0.12)[1]))
    edge = np.array([[0.0, 0, 0], [0.5, 0, 0], [0, 0.25, 0], [1, 1, 1]])
    assert NeighbourSearch(edge).radius(edge[:1], 0.5)[0].tolist() == [0, 2]  # at exactly the radius: out
    assert np.asarray(_tree(edge).search_radius_vector_3d(edge[0], 0.5)[1]).tolist() == [0, 2]


def test_pieces_far_queries_and_a_given_tree_give_the_same_answers(monkeypatch):
    rng, scattered, gridded = _clouds()
    q = np.concatenate([scattered[:50], [[40.0, -3.0, 9.0]]])  # the last far outside the cloud
    tree = _tree(scattered)
    ref = np.stack([np.asarray(tree.search_knn_vector_3d(x, 10)[1]) for x in q])
    ref_r = [np.asarray(tree.search_radius_vector_3d(x, 0.2)[1]) for x in q]
    monkeypatch.setattr(neighbours, "CANDIDATES", 3000)  # many small pieces
    np.testing.assert_array_equal(NeighbourSearch(scattered).knn(q, 10), ref)
    got_r = NeighbourSearch(scattered).radius(q, 0.2)
    assert len(got_r[-1]) == 0 and all(np.array_equal(g, r) for g, r in zip(got_r, ref_r))
    given = NeighbourSearch(scattered, tree)  # an existing tree answers everything
    np.testing.assert_array_equal(given.knn(q, 10), ref)
    assert all(np.array_equal(g, r) for g, r in zip(given.radius(q, 0.2), ref_r))
    monkeypatch.setattr(neighbours, "DIRECT_QUERIES", 10)  # many queries: the tree, built here
    search = NeighbourSearch(scattered)
    np.testing.assert_array_equal(search.knn(q, 10), ref)
    assert search._tree is not None
    monkeypatch.setattr(neighbours, "open3d_loaded", lambda: True)  # Open3D loaded: the tree
    search = NeighbourSearch(scattered)
    assert all(np.array_equal(g, r) for g, r in zip(search.radius(q[:5], 0.2), ref_r[:5])) and search._tree is not None
