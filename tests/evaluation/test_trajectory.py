"""Trajectory and edge errors against a reference (mvdesc.evaluation.trajectory)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mvdesc.evaluation.trajectory import (
    compute_edge_counts,
    compute_edge_verdicts,
    compute_poses_from_world,
    compute_relative_pose,
    compute_trajectory_errors,
)


def pose(rotvec_deg=(0, 0, 0), t=(0, 0, 0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(np.radians(rotvec_deg)).as_matrix()
    m[:3, 3] = t
    return m


def test_errors_of_a_perturbed_trajectory_and_a_missing_fragment():
    ref = {0: np.eye(4), 1: pose((0, 0, 30), (1, 0, 0)), 2: pose((10, 0, 0), (0, 2, 0))}
    est = {0: np.eye(4), 1: ref[1] @ pose((0, 2, 0)), 2: ref[2].copy()}
    est[2][:3, 3] += [0.03, 0.0, 0.04]  # 5 cm off
    err = compute_trajectory_errors(est, ref)
    assert err.position_m[2] == pytest.approx(0.05) and err.position_m[1] == pytest.approx(0.0, abs=1e-12)
    assert err.rotation_deg[1] == pytest.approx(2.0) and err.rotation_deg[2] == pytest.approx(0.0, abs=1e-5)
    assert err.position_rmse_m == pytest.approx(0.05 / np.sqrt(3)) and err.position_max_m == pytest.approx(0.05)
    assert err.rotation_max_deg == pytest.approx(2.0) and err.missing == []
    del est[1]
    assert compute_trajectory_errors(est, ref).missing == [1]


def test_relative_pose_and_world_anchoring_follow_the_gt_log_convention():
    world = {0: pose((0, 40, 0), (1, 2, 3)), 1: pose((20, 0, 5), (0, -1, 2))}
    poses = compute_poses_from_world(world)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    p1 = np.array([0.3, -0.2, 1.0, 1.0])
    # T_01 maps a point of fragment 1 into fragment 0's frame: the same world point
    np.testing.assert_allclose(world[0] @ compute_relative_pose(poses, 0, 1) @ p1, world[1] @ p1, atol=1e-12)


def test_edge_verdicts_flag_rotation_and_translation_outliers_and_count_kept():
    ref = {0: np.eye(4), 1: pose((0, 0, 5), (0.5, 0, 0)), 2: pose((0, 0, 10), (1.0, 0, 0))}
    good = compute_relative_pose(ref, 0, 1)
    edges = [
        {"i": 0, "j": 1, "success": True, "pose": good.tolist(), "kept": True},
        {"i": 0, "j": 2, "success": True, "pose": (compute_relative_pose(ref, 0, 2) @ pose((0, 20, 0))).tolist(), "kept": False},
        {"i": 1, "j": 2, "success": True, "pose": (pose(t=(0, 0.31, 0)) @ compute_relative_pose(ref, 1, 2)).tolist(), "kept": True},
        {"i": 0, "j": 2, "success": False, "pose": np.eye(4).tolist(), "kept": False},
        {"i": 0, "j": 7, "success": True, "pose": np.eye(4).tolist(), "kept": True},  # not in the reference: skipped
    ]
    verdicts = compute_edge_verdicts(edges, ref)
    assert [v.wrong for v in verdicts] == [False, True, True, True]  # the failed edge's identity is 1 m off
    assert verdicts[1].rotation_error_deg == pytest.approx(20.0)
    counts = compute_edge_counts(verdicts)
    assert counts == {"tried": 4, "wrong_tried": 3, "succeeded": 3, "wrong_succeeded": 2, "kept": 2, "wrong_kept": 1,
                      "wrong_kept_edges": [[1, 2]]}
    # a looser bar passes the 31 cm edge
    assert sum(v.wrong for v in compute_edge_verdicts(edges, ref, max_translation_m=0.4)) == 2
