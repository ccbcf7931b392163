"""Point operations (mvdesc.ops): normals, point radii, the units warning, the one keypoint rule and sampling."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.errors import InputError
from mvdesc.ops.keypoints import check_keypoints, sample_warning, unique_keypoints
from mvdesc.ops.normals import estimate_normals
from mvdesc.ops.radii import SCALE_LIMIT, _median_surely_within, nearest_other_distance, nearest_other_distance_reference, point_radii, scale_warning


def test_estimated_normals_face_the_sensor(scene):
    nrm = estimate_normals(scene, knn=30)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
    assert ((-scene * nrm).sum(1) > 0).all()  # toward the origin
    floor = np.isclose(scene[:, 1], 0.5, atol=0.005) & (np.abs(scene[:, 0]) < 0.4) & (scene[:, 2] < 1.25)
    assert np.abs(nrm[floor, 1]).min() > 0.99  # PCA normal of the plane
    origin = np.array([0.0, 5.0, 1.5])  # a sensor below the floor: floor normals flip
    flipped = estimate_normals(scene, knn=30, sensor_origin=origin)
    assert (((origin - scene) * flipped).sum(1) >= 0).all()
    assert (flipped[floor, 1] > 0.99).all()


def test_per_point_radius_matches_brute_force():
    g = np.random.default_rng(0)
    pts = g.uniform(0, 0.3, (700, 3)).astype(np.float32)
    pts[10] = pts[11]  # a duplicate counts as a neighbour at distance 0
    pts[699] = [5.0, 5.0, 5.0]  # isolated: radius 0
    r = point_radii(pts, "per-point", chunk=128)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    for i in (0, 10, 11, 345, 699):
        nb = d[i][(d[i] <= 0.075) & (np.arange(700) != i)]
        expect = 0.5 * nb.mean() if len(nb) else 0.0
        assert r[i] == pytest.approx(expect, rel=1e-5, abs=1e-7), i
    assert r[699] == 0
    assert (point_radii(pts, 0.025) == 0.025).all()
    with pytest.raises(InputError):
        point_radii(pts, -1.0)
    with pytest.raises(InputError):
        point_radii(pts, "auto")


def test_scale_warning_for_millimetres(scene):
    assert scale_warning(scene) is None
    assert "millimetres" in scale_warning(scene * 1000.0)


def test_nearest_other_distance_is_the_kd_tree_s(scene):
    """The units check's compiled nearest-neighbour scan and its numpy path give scipy's KD-tree
    distances, bit for bit, also where the sort axis is degenerate (a plane across it, a line,
    duplicates) and on clouds far from uniform (a dense cluster and a few far points)."""
    g = np.random.default_rng(3)
    pts = g.uniform(-1, 1, (3000, 3)).astype(np.float32)
    pts[5] = pts[6]  # a duplicate: distance 0 for both
    plane = np.c_[np.zeros(2000), g.uniform(0, 1, (2000, 2))].astype(np.float32)
    line = np.c_[g.uniform(0, 1, 2000), np.zeros((2000, 2))].astype(np.float32)
    same = np.zeros((500, 3), np.float32)
    clustered = np.r_[g.uniform(0, 0.01, (1000, 3)), g.uniform(50, 150, (10, 3))].astype(np.float32)
    for cloud in (scene, pts, pts.astype(np.float64), plane, line, same, pts[:2], clustered, scene * 1000.0):
        q = g.choice(len(cloud), size=min(300, len(cloud)), replace=False)
        q[0] = 5 if cloud is pts else q[0]
        q[-1] = len(cloud) - 1  # one of the far points of the clustered cloud
        want = nearest_other_distance_reference(cloud, q)
        for compiled in (None, False):
            got = nearest_other_distance(cloud, q, compiled=compiled)
            assert got.dtype == np.float64 and got.shape == (len(q),)
            np.testing.assert_array_equal(got, want)
    assert nearest_other_distance(pts, [5, 6]).tolist() == [0.0, 0.0]
    assert nearest_other_distance(pts, [5, 6], compiled=False).tolist() == [0.0, 0.0]


def test_one_keypoint_rule():
    """Issue 10.6: empty lists and repeated indices are refused by the library itself (before, only
    the service refused them and describe() returned 0 rows or repeated rows)."""
    for bad, code in (([], "keypoints_empty"), (np.zeros(0, np.int64), "keypoints_empty"), ([3, 1, 3], "keypoint_duplicate"),
                      ([1, 10**30], "keypoint_out_of_range"), ([[1, 2]], "keypoints_bad_shape"), ([0.5], "keypoints_bad_dtype"),
                      ([True], "keypoints_bad_dtype")):
        with pytest.raises(InputError) as e:
            check_keypoints(bad, 10, what="source_keypoints")
        assert e.value.code == code and e.value.message.startswith("source_keypoints: "), (bad, e.value.message)
    with pytest.raises(InputError, match=r"index 3 appears 2 times \(keypoints\[0\] and \[2\]\)"):
        check_keypoints([3, 1, 3], 10)
    np.testing.assert_array_equal(check_keypoints([2.0, 0.0], 10), [2, 0])
    np.testing.assert_array_equal(unique_keypoints([5, 2, 5, 7, 2]), [5, 2, 7])


def test_describe_refuses_empty_and_repeated_keypoints(scene, tiny_checkpoint):
    from mvdesc.checkpoint import load_checkpoint
    from mvdesc.inference import describe

    model = load_checkpoint(tiny_checkpoint)
    for kp, code in (([], "keypoints_empty"), ([4, 4], "keypoint_duplicate")):
        with pytest.raises(InputError) as e:
            describe(scene[::8], kp, model)
        assert e.value.code == code


def test_sampling_more_keypoints_than_points_warns(scene):
    """Issue 10.7: the library returns the warning (a list on the prepared cloud), it does not print."""
    from mvdesc.pipeline import prepare

    prep = prepare(scene[:50], num_keypoints=200)
    assert len(prep.keypoints) == 50
    assert prep.warnings == [sample_warning(50, 200)] and "200 keypoints were requested" in prep.warnings[0]
    assert prepare(scene[:50]).warnings == []  # the default count is documented as "or all points"
    assert prepare(scene[:50], num_keypoints=50).warnings == []


def test_units_check_shortcut_agrees_with_the_measured_median(scene):
    """The units check's shortcut (a median spacing shown to be within the limit by the sample
    alone) never decides where the measured median is above it, across scales around the limit."""
    g = np.random.default_rng(4)
    for factor in (1.0, 30.0, 100.0, 160.0, 170.0, 200.0, 1000.0):
        cloud = scene * factor
        idx = g.choice(len(cloud), size=min(500, len(cloud)), replace=False)
        measured = float(np.median(nearest_other_distance(cloud, idx)))
        if _median_surely_within(cloud, idx, SCALE_LIMIT):
            assert measured <= SCALE_LIMIT, factor
        assert (scale_warning(cloud) is None) == (float(np.median(nearest_other_distance(
            cloud, np.random.default_rng(0).choice(len(cloud), size=min(2000, len(cloud)), replace=False)))) <= SCALE_LIMIT)
