"""Canonical input sampling (mvdesc.ops.sampling) and the renderer's input (inference.view_input):
the same function in describe() and in training, keypoints never changed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from mvdesc.checkpoint import LoadedModel, load_checkpoint
from mvdesc.errors import InputError
from mvdesc.inference import DescribeOptions, DescribeStats, describe, view_input
from mvdesc.network import MVDescModel
from mvdesc.ops.normals import estimate_normals
from mvdesc.ops.sampling import (
    _cell_means,
    voxel_centroids,
    voxel_centroids_reference,
    voxel_keys,
    voxel_keys_reference,
    voxel_means,
)
from mvdesc.pointcloud import PointCloud


@pytest.fixture(scope="module")
def sampled_model(tiny_checkpoint):
    """The tiny random model with a 2.5 cm canonical sampling in its config."""
    lm = load_checkpoint(tiny_checkpoint)
    net = MVDescModel(replace(lm.model.cfg, voxel_size=0.025)).eval()
    net.load_state_dict(lm.model.state_dict())
    return LoadedModel(net, "sampled-test")


def test_voxel_centroids_match_the_reference(scene):
    pts = scene[::7] + np.float32(0.013)  # off the grid lines
    for voxel in (0.01, 0.025, 0.1):
        fast = voxel_centroids(pts, voxel)
        ref = voxel_centroids_reference(pts, voxel)
        assert fast.shape == ref.shape and fast.dtype == np.float32
        np.testing.assert_allclose(fast, ref, atol=1e-6)
        cells = np.floor(fast.astype(np.float64) / voxel)
        assert len(np.unique(cells, axis=0)) == len(fast)  # one point per occupied cell, inside it
    np.testing.assert_array_equal(voxel_centroids(pts, 0.0), pts)
    # order-free: a permuted cloud gives the same cells and (to rounding) the same centroids
    perm = np.random.default_rng(0).permutation(len(pts))
    np.testing.assert_allclose(voxel_centroids(pts[perm], 0.025), voxel_centroids(pts, 0.025), atol=1e-6)
    # voxel_cells: the row of voxel_means each point went into
    from mvdesc.ops.sampling import voxel_cells

    for dense in (True, False):
        means, _ = voxel_means(pts, 0.025, dense=dense)
        cell = voxel_cells(pts, 0.025)
        assert cell.shape == (len(pts),) and cell.min() == 0 and cell.max() == len(means) - 1
        np.testing.assert_array_equal(np.floor(means[cell].astype(np.float64) / 0.025), np.floor(pts.astype(np.float64) / 0.025))


def _numpy_voxel_means(points, voxel, values):
    """The sort-based definition: np.unique of the reference keys, then the module's per-cell sums."""
    _, inverse, counts = np.unique(voxel_keys_reference(points, voxel), return_inverse=True, return_counts=True)
    return _cell_means(points, inverse, counts), _cell_means(values, inverse, counts)


@pytest.mark.parametrize("dense", [None, True, False])
def test_compiled_sampling_gives_the_numpy_bits(scene, dense):
    rng = np.random.default_rng(3)
    clouds = [scene, scene.astype(np.float64) - 7.3, -scene[::5], scene[:1], np.zeros((9, 3), np.float32),
              rng.normal(size=(3000, 3)).astype(np.float32)]
    for pts in clouds:
        values = np.asarray(pts, dtype=np.float32)[:, ::-1] * 3 + 1
        for voxel in (0.01, 0.025, 0.2):
            np.testing.assert_array_equal(voxel_keys(pts, voxel), voxel_keys_reference(pts, voxel))
            got = voxel_means(pts, voxel, values, dense=dense)
            want = _numpy_voxel_means(pts, voxel, values)
            assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
            uncompiled = voxel_means(pts, voxel, values, dense=dense, compiled=False)  # describe's few-keypoint path
            assert uncompiled[0].tobytes() == want[0].tobytes() and uncompiled[1].tobytes() == want[1].tobytes()


def test_sampling_refuses_a_grid_it_cannot_index():
    far = np.array([[0.0, 0.0, 0.0], [1e15, 1e15, 1e15]])
    for fn in (voxel_keys, voxel_keys_reference, voxel_centroids):
        with pytest.raises(ValueError, match="too many"):
            fn(far, 0.01)


def test_unsampled_view_input_is_the_old_path(scene):
    pts = scene[::3]
    kp = np.array([5, 100, 2000])
    vi = view_input(PointCloud(pts), kp, voxel_size=0.0, radius=0.025)
    np.testing.assert_array_equal(vi.points, pts)
    np.testing.assert_array_equal(vi.centres, pts[kp])
    np.testing.assert_array_equal(vi.normals, estimate_normals(pts)[kp])
    assert (vi.radii == np.float32(0.025)).all()


def test_sampled_view_input_keeps_keypoints_and_their_own_normals(scene):
    pts = scene[::3]
    kp = np.array([5, 100, 2000])
    vi = view_input(PointCloud(pts), kp, voxel_size=0.05, radius=0.025)
    assert len(vi.points) < len(pts) / 4
    np.testing.assert_array_equal(vi.centres, pts[kp])  # each keypoint at its own position
    # normals estimated on the sampled cloud at the keypoints: close to the dense estimate, away from edges
    many = np.random.default_rng(0).choice(len(pts), 60, replace=False)
    cos = (view_input(PointCloud(pts), many, voxel_size=0.025, radius=0.025).normals * estimate_normals(pts)[many]).sum(1)
    assert np.median(cos) > 0.98 and (cos > 0).all()  # same side: both face the sensor
    given = PointCloud(pts, np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (len(pts), 1)))
    np.testing.assert_array_equal(view_input(given, kp, voxel_size=0.05, radius=0.025).normals, given.normals[kp])


def test_sampling_never_changes_which_keypoints_or_their_order(sampled_model, scene):
    pts = scene
    kp = np.array([0, 50, 400, 1200, 2500, 10])
    stats = DescribeStats()
    d = describe(pts, kp, sampled_model, stats=stats)
    st = stats.extra
    assert d.shape == (len(kp), 32) and st["voxel_size"] == 0.025 and st["drawn_points"] < len(pts) / 3
    np.testing.assert_allclose(describe(pts, kp[::-1], sampled_model), d[::-1], atol=1e-5)
    np.testing.assert_allclose(describe(pts, kp[:2], sampled_model), d[:2], atol=1e-5)
    # the option overrides the checkpoint's value; 0 draws the cloud as given
    unsampled = describe(pts, kp, sampled_model, voxel_size=0.0)
    assert not np.allclose(unsampled, d, atol=1e-3)
    with pytest.raises(InputError) as info:
        describe(pts, kp, sampled_model, exact=True, voxel_size=0.025)
    assert info.value.code == "bad_parameter"


@pytest.mark.parametrize("frame", ["up", "local"])
def test_training_draws_what_describe_draws(sampled_model, scene, monkeypatch, frame):
    """render_views (training: torch cameras) and describe() (numpy cameras) render the same
    images for the same keypoints, bit for bit, in the keypoint frame the model's config names
    (``ModelConfig.frame``)."""
    from mvdesc.inference import stages
    from mvdesc.training import loop as L
    from mvdesc.training.config import TrainConfig
    from mvdesc.training.pairs import Fragment

    pts = scene[::2]
    kp = np.array([10, 700, 3000, 5000])
    net = MVDescModel(replace(sampled_model.model.cfg, frame=frame)).eval()
    net.load_state_dict(sampled_model.model.state_dict())
    sampled_model = LoadedModel(net, f"sampled-{frame}-test")
    with torch.no_grad():
        train_images = L.render_views(net, Fragment(pts, None), kp, TrainConfig(model=net.cfg), "cpu")
    captured = []
    original = stages.render_culled_np

    def spy(*args, **kwargs):
        out = original(*args, **kwargs)
        captured.append(out.copy())
        return out

    monkeypatch.setattr(stages, "render_culled_np", spy)
    describe(pts, kp, sampled_model)  # the default path: culled rendering, OpenVINO or torch network
    np.testing.assert_array_equal(np.concatenate(captured).reshape(train_images.shape), train_images.numpy())


def test_describe_options_are_checked_once():
    for bad in (dict(radius=-1.0), dict(radius="big"), dict(dist_factor=0), dict(voxel_size=-0.01), dict(knn=2),
                dict(sensor_origin=(0, 0)), dict(batch_size=0), dict(engine="tpu"), dict(precision="fp8"),
                dict(exact=True, engine="openvino"), dict(backend="gl")):
        with pytest.raises(InputError) as info:
            DescribeOptions(**bad)
        assert info.value.code == "bad_parameter", bad
    assert DescribeOptions(sensor_origin=[1, 2, 3]).sensor_origin == (1.0, 2.0, 3.0)
