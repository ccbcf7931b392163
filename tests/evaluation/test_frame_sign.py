"""benchmarks.studies.frame_sign: how often the local frame's tangent axis disagrees between two scans."""

from __future__ import annotations

import numpy as np

from benchmarks.studies.frame_sign import RULES, pair_frames, shares, signed_axes
from mvdesc.inference.views import view_input
from mvdesc.ops.frames import tangent_axes
from mvdesc.pointcloud import PointCloud


def _room(seed: int = 0) -> PointCloud:
    """A floor and two walls with bumps: surfaces whose tangent axes are well defined."""
    rng = np.random.default_rng(seed)
    floor = np.c_[rng.uniform(0, 2, 6000), rng.uniform(0, 2, 6000), 0.05 * np.sin(4 * rng.uniform(0, 2, 6000))]
    wall = np.c_[rng.uniform(0, 2, 3000), np.zeros(3000), rng.uniform(0, 1, 3000)]
    side = np.c_[np.zeros(2000), rng.uniform(0, 1.2, 2000), rng.uniform(0, 1, 2000)]
    return PointCloud((np.r_[floor, wall, side] - [1.0, 1.0, -0.5]).astype(np.float32))


def test_the_sum_rule_is_the_products_own_frame():
    cloud = _room()
    vi = view_input(cloud, np.arange(0, 11000, 97), voxel_size=0.025, radius=0.025, frame_radius=0.3)
    got = signed_axes(vi.points, vi.centres.astype(np.float64), vi.normals.astype(np.float64), 0.3)
    assert set(got) == set(RULES)
    assert np.allclose(got["sum"], vi.ups, atol=1e-5)  # tangent_axes, as describe draws the views
    assert np.allclose(got["sum"], tangent_axes(vi.points, vi.centres, vi.normals, 0.3), atol=1e-5)


def test_a_scan_against_itself_or_a_turned_copy_never_flips():
    cloud = _room(1)
    same = pair_frames(cloud, cloud, np.eye(4), np.random.default_rng(0), points=80, match=0.01, radius=0.3, voxel=0.025)
    assert same["points"] == 80 and same["judged"] == 80 - same["axis off"] - same["normal flipped"]
    assert same["axis off"] == same["normal flipped"] == 0 and all(same[r] == 0 for r in RULES)
    # fragment j is the same points turned and moved; the truth maps them back
    a = np.radians(40)
    turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    moved = PointCloud((cloud.points.astype(np.float64) @ turn.T + [0.3, -0.2, 0.1]).astype(np.float32))
    back = np.eye(4)
    back[:3, :3], back[:3, 3] = turn.T, -turn.T @ [0.3, -0.2, 0.1]
    got = pair_frames(cloud, moved, back, np.random.default_rng(0), points=80, match=0.01, radius=0.3, voxel=0.025)
    # normals face the sensor at the origin, which the move shifts; the canonical sample's cells differ once the
    # points are turned: so the frames move a little, and rarely flip
    assert got["points"] == 80 and got["normal flipped"] <= 4
    assert got["sum"] <= 0.1 * got["judged"] and got["axis off"] <= 0.2 * got["points"]


def test_a_half_scan_flips_signs_and_the_shares_pool_points():
    cloud = _room(2)
    half = PointCloud(cloud.points[cloud.points[:, 0] < 0.0])  # a neighbourhood cut at the boundary
    got = pair_frames(cloud, half, np.eye(4), np.random.default_rng(1), points=200, match=0.01, radius=0.3, voxel=0.025)
    assert got["points"] == 200 and got["sum"] > 0  # near the cut the larger side changes
    rows = [got, {"points": 100, "normal flipped": 10, "axis off": 20, "judged": 70, **{r: 7 for r in RULES}}]
    s = shares(rows)
    assert s["points"] == 300 and s["normal flipped"] == (got["normal flipped"] + 10) / 300
    assert s["sign flipped (sum)"] == (got["sum"] + 7) / (got["judged"] + 70)
