"""ICP refinement on the full clouds and its keep-or-reject verdict."""

from __future__ import annotations

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc._open3d import open3d
from mvdesc.errors import InputError
from mvdesc.ops.neighbours import RadiusIndex
from mvdesc.ops.normals import estimate_normals
from mvdesc.registration import (
    ICP_COARSE_SLACK,
    IcpOptions,
    icp_refine,
    icp_verdict,
    rotation_error_deg,
    translation_error,
)
from mvdesc.registration.refinement import euler_transform, point_to_plane_icp, point_to_plane_step


def test_icp_refines_on_full_clouds(scene):
    truth = rigid(5)
    truth[:3, 3] *= 0.2
    src_cloud = scene[::2].astype(np.float64)
    tgt_cloud = apply(truth, src_cloud)
    rough = truth.copy()
    rough[:3, 3] += [0.01, -0.008, 0.006]  # a RANSAC-grade estimate, 1.4 cm off

    refined, info = icp_refine(src_cloud, tgt_cloud, None, rough, IcpOptions(voxel=0.01))
    assert translation_error(refined, truth) < 0.002 < translation_error(rough, truth)
    assert info["after"]["fitness"] > 0.9
    assert info["after"]["inlier_rmse"] < info["before"]["inlier_rmse"]
    # the fits at the last scale's distance (1.25 cm), where the verdict looks: the 1.4 cm start
    # holds far fewer points within it than the refined pose
    fine = info["fine"]
    assert fine["distance"] == pytest.approx(0.05 * 0.25)
    assert fine["after"]["fitness"] > fine["before"]["fitness"] + 0.2
    assert fine["after"]["inlier_rmse"] <= fine["distance"] and fine["before"]["inlier_rmse"] <= fine["distance"]

    assert icp_verdict(refined, info) is None


def test_bad_icp_options_rejected():
    for kwargs in ({"distance": 0}, {"voxel": -0.01}, {"max_iterations": -1}, {"scales": ()}, {"scales": (1.0, 0.0)}):
        with pytest.raises(InputError, match="ICP"):
            IcpOptions(**kwargs)


def test_icp_verdict_rules():
    def info(coarse, fine):  # (fitness, rmse) before and after, at the RANSAC distance and at the finest scale's
        fit = lambda f, r: {"fitness": f, "inlier_rmse": r}  # noqa: E731
        return {"before": fit(*coarse[0]), "after": fit(*coarse[1]),
                "fine": {"distance": 0.0125, "before": fit(*fine[0]), "after": fit(*fine[1])}}

    good = info(((0.5, 0.02), (0.6, 0.03)), ((0.2, 0.008), (0.4, 0.006)))
    assert icp_verdict(np.eye(4), good) is None
    worse = info(((0.6, 0.02), (0.5, 0.01)), ((0.3, 0.008), (0.35, 0.006)))  # fell by 0.1 at the RANSAC distance
    assert icp_verdict(np.eye(4), worse) == "icp_worse"
    # a right refinement of a slightly wrong pose: a few fewer points within 5 cm, many more within 1.25 cm
    tighter = info(((0.8188, 0.0198), (0.8166, 0.0163)), ((0.30, 0.008), (0.55, 0.006)))
    assert icp_verdict(np.eye(4), tighter) is None
    looser = info(((0.8188, 0.0198), (0.8188, 0.0190)), ((0.55, 0.006), (0.50, 0.006)))  # fewer within 1.25 cm
    assert icp_verdict(np.eye(4), looser) == "icp_worse"
    beyond = info(((0.8188, 0.0198), (0.8188 - ICP_COARSE_SLACK - 0.001, 0.0100)), ((0.30, 0.008), (0.60, 0.005)))
    assert icp_verdict(np.eye(4), beyond) == "icp_worse"
    within = info(((0.8188, 0.0198), (0.8188 - ICP_COARSE_SLACK + 0.001, 0.0100)), ((0.30, 0.008), (0.60, 0.005)))
    assert icp_verdict(np.eye(4), within) is None
    tie = info(((0.5, 0.02), (0.5, 0.02)), ((0.3, 0.006), (0.3, 0.007)))  # same share within 1.25 cm, looser
    assert icp_verdict(np.eye(4), tie) == "icp_worse"
    lost = info(((0.5, 0.02), (0.0, 0.0)), ((0.3, 0.006), (0.0, 0.0)))
    assert icp_verdict(np.eye(4), lost) == "icp_diverged"
    assert icp_verdict(np.full((4, 4), np.nan), good) == "icp_diverged"
    assert icp_verdict(2 * np.eye(4), good) == "icp_diverged"


def _open3d_icp(src, tgt, nrm, distance, init, iterations):
    o3d = open3d()
    reg = o3d.pipelines.registration
    a = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
    b = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt))
    b.normals = o3d.utility.Vector3dVector(nrm)
    res = reg.registration_icp(a, b, distance, init, reg.TransformationEstimationPointToPlane(),
                               reg.ICPConvergenceCriteria(max_iteration=iterations))
    fit = reg.evaluate_registration(a, b, distance, init)
    return np.asarray(res.transformation), (res.fitness, res.inlier_rmse), (fit.fitness, fit.inlier_rmse)


@pytest.mark.parametrize("iterations", [0, 1, 3, 30])
def test_point_to_plane_icp_is_open3ds(scene, iterations):
    """The same loop as Open3D's registration_icp: after any number of iterations the same pose
    (to float64 rounding), and the same fitness and inlier RMSE at the start."""
    truth = rigid(3)
    truth[:3, 3] *= 0.2
    # float32 values, as icp_refine's canonical samples are: other points of the same surfaces
    src = scene[::2].astype(np.float32).astype(np.float64)
    tgt = apply(truth, scene[1::2].astype(np.float64)).astype(np.float32).astype(np.float64)
    nrm = estimate_normals(tgt).astype(np.float64)
    start = truth.copy()
    start[:3, :3] = euler_transform(np.array([0.01, -0.02, 0.015, 0, 0, 0]))[:3, :3] @ truth[:3, :3]
    start[:3, 3] += [0.012, -0.01, 0.008]
    for distance in (0.05, 0.02):
        ours = point_to_plane_icp(src, RadiusIndex(tgt), nrm, distance, start, iterations)
        ref, _, (fitness, rmse) = _open3d_icp(src, tgt, nrm, distance, start, iterations)
        assert rotation_error_deg(ours, ref) < 1e-6 and translation_error(ours, ref) < 1e-8
        _, info = icp_refine(src, tgt, nrm, start, IcpOptions(voxel=0.0, distance=distance, scales=(1.0,),
                                                              max_iterations=iterations))
        assert info["before"]["fitness"] == pytest.approx(fitness, abs=1e-12)
        assert info["before"]["inlier_rmse"] == pytest.approx(rmse, rel=1e-9)
    if iterations:
        assert translation_error(ours, truth) < translation_error(start, truth)


def test_point_to_plane_step_solves_a_planted_motion_and_refuses_nothing_to_solve():
    rng = np.random.default_rng(4)
    tgt = rng.normal(size=(500, 3))
    nrm = rng.normal(size=(500, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    motion = euler_transform(np.array([1e-4, -2e-4, 1.5e-4, 1e-4, 2e-4, -1e-4]))
    src = apply(np.linalg.inv(motion), tgt)  # the step that brings src onto tgt is the motion
    step = point_to_plane_step(src, tgt, nrm)
    assert rotation_error_deg(step, motion) < 1e-6 and translation_error(step, motion) < 1e-7
    np.testing.assert_array_equal(point_to_plane_step(src[:0], tgt[:0], nrm[:0]), np.eye(4))
    flat = np.zeros_like(nrm)
    flat[:, 2] = 1.0  # one plane: rotations about z and in-plane shifts are unconstrained
    np.testing.assert_array_equal(point_to_plane_step(src, tgt, flat), np.eye(4))


def test_sample_normals_are_those_of_the_whole_sample_where_icp_reads_them(scene):
    """Normals computed on first use are the bits of computing every one of them, and ICP with
    them is ICP with the full array, bit for bit, having computed only the normals it matched."""
    from mvdesc.ops.normals import normals_near
    from mvdesc.registration.refinement import ICP_NORMALS_KNN, SampleNormals

    truth = rigid(3)
    truth[:3, 3] *= 0.2
    src = scene[::2].astype(np.float32).astype(np.float64)
    # a third of the target overlaps the source: a low-overlap pair
    near = apply(truth, scene[1::2].astype(np.float64)).astype(np.float32).astype(np.float64)
    tgt = np.concatenate([near, near + [5.0, 0.0, 0.0], near + [0.0, 5.0, 0.0]])
    full = normals_near(tgt, tgt, ICP_NORMALS_KNN).astype(np.float64)
    full /= np.linalg.norm(full, axis=1, keepdims=True)
    lazy = SampleNormals(tgt)
    rows = np.random.default_rng(0).integers(0, len(tgt), 700)  # repeats too
    np.testing.assert_array_equal(lazy[rows], full[rows])
    assert lazy.computed == len(np.unique(rows))
    more = np.arange(len(tgt) - 50, len(tgt))
    np.testing.assert_array_equal(lazy[more], full[more])
    assert len(lazy[np.zeros(0, np.int64)]) == 0

    start = truth.copy()
    start[:3, 3] += [0.012, -0.01, 0.008]
    index = RadiusIndex(tgt)
    fresh = SampleNormals(tgt)
    ours = point_to_plane_icp(src, index, fresh, 0.05, start, 30)
    np.testing.assert_array_equal(ours, point_to_plane_icp(src, index, full, 0.05, start, 30))
    assert 0 < fresh.computed <= len(near)  # the far copies are never matched
    most = SampleNormals(tgt)
    np.testing.assert_array_equal(most[np.arange(len(tgt) * 2 // 3)], full[:len(tgt) * 2 // 3])
    assert most.computed == len(tgt)  # past SAMPLE_NORMALS_ALL of the sample: the rest in the same call
    np.testing.assert_array_equal(most[np.arange(len(tgt))], full)
