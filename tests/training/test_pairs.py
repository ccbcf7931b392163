"""The training data: ground truth from info.txt and gt.log aligns the fragments, point pairs
lie within the match tolerance and apart, the pair cache, and clear errors on bad data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from trainingdata import raises_code, tiny, write_scene, write_training_scenes

from mvdesc.io import read_cloud
from mvdesc.threedmatch import discover_scenes
from mvdesc.training.pairs import FragmentStore, load_training_data, pair_overlap, sample_point_pairs, transform_points


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    return write_training_scenes(tmp_path_factory.mktemp("train-data"))


def test_ground_truth_aligns_fragments_and_pairs_are_within_tolerance(data_root, tmp_path):
    scenes = {s.name: s for s in discover_scenes(data_root)}
    assert scenes["scene-a"].gt_source == "info.txt" and scenes["scene-b"].gt_source == "gt.log"
    for s in scenes.values():
        assert sorted(s.gt) == [(0, 1), (0, 2), (1, 2)]
        pi = read_cloud(s.fragments[0]).points
        pj = read_cloud(s.fragments[1]).points
        d, _ = cKDTree(pi).query(transform_points(pj, s.gt[(0, 1)]))
        assert np.mean(d < 0.02) > 0.4  # the windows overlap by ~65 %: aligned points are close
        wrong = s.gt[(0, 1)].copy()
        wrong[:3, 3] += 0.1
        assert pair_overlap(pi, pj, s.gt[(0, 1)], 0.02) > pair_overlap(pi, pj, wrong, 0.02) + 0.3
    cfg = tiny()
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    assert data.val_scenes == ["scene-c"] and {r.scene for r in data.train} == {"scene-a", "scene-b"}
    store = FragmentStore(tmp_path / "cache")
    for rec in data.train:
        fi = store.get(rec.scene, data.fragment_path(rec.scene, rec.i))
        fj = store.get(rec.scene, data.fragment_path(rec.scene, rec.j))
        rows = sample_point_pairs(rec.candidates, fi.points, 8, 0.1, np.random.default_rng(0))
        gap = np.linalg.norm(fi.points[rows[:, 0]] - transform_points(fj.points[rows[:, 1]], rec.transform), axis=1)
        assert np.all(gap < cfg.match_tolerance)
        sep = np.linalg.norm(fi.points[rows[:, 0], None] - fi.points[None, rows[:, 0]], axis=2)
        assert np.all(sep[~np.eye(8, dtype=bool)] >= 0.1)
        again = sample_point_pairs(rec.candidates, fi.points, 8, 0.1, np.random.default_rng(0))
        assert np.array_equal(rows, again)
    cached = load_training_data(data_root, cfg, tmp_path / "cache")  # from the cache: the same pairs
    assert cached.digest() == data.digest()
    assert len(list((tmp_path / "cache" / "scene-a").glob("pairs-*.npz"))) == 1


def test_bad_data_is_a_clear_error(tmp_path):
    with raises_code("data_not_found"):
        discover_scenes(tmp_path / "nothing")
    write_scene(tmp_path, "s", 2, truth="info", spacing=0.05)
    (tmp_path / "s" / "cloud_bin_1.info.txt").unlink()
    with raises_code("no_ground_truth"):
        discover_scenes(tmp_path)
