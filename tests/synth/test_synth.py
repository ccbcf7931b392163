"""Simulated scans (mvdesc.synth): scenes, the Kinect-like sensor, trajectories, and fragments
whose ground truth aligns them. Small images, few frames and coarse grids keep this fast."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from mvdesc.fusion import FusionParams, fuse_fragment
from mvdesc.ops.poses import relative_poses
from mvdesc.synth import DepthCamera, SynthConfig, generate, generate_room, hand_held, render_depth
from mvdesc.synth.fragments import fuse_tight
from mvdesc.synth.scenes import FURNITURE, ROOM_KINDS
from mvdesc.synth.sensor import projector_shadow
from mvdesc.synth.trajectories import FPS
from mvdesc.threedmatch import find_scenes, read_gt_log, read_gt_overlap, read_info

SMALL = DepthCamera().scaled(0.25)  # 160 x 120, fx = fy = 146.25
COARSE = FusionParams(voxel_size=0.02, truncation=0.1, grid=(150, 150, 150))


def _wall_scene(z: float, tilt_deg: float = 0.0, extra: list | None = None):
    """A 20 m x 20 m plate facing the camera (looking along world +z) at distance z,
    tilted about the y axis by ``tilt_deg``."""
    plate = o3d.geometry.TriangleMesh.create_box(20.0, 20.0, 0.05).translate((-10.0, -10.0, 0.0))
    r = o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.deg2rad(tilt_deg), 0.0))
    plate.rotate(r, center=(0, 0, 0)).translate((0.0, 0.0, z))
    rs = o3d.t.geometry.RaycastingScene()
    for m in [plate] + (extra or []):
        rs.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    return rs


def _clean(cam: DepthCamera) -> DepthCamera:
    return replace(cam, shadows=False, edge_drop=0.0, speckle_drop=0.0)


def _fragment(folder: Path, k: int) -> np.ndarray:
    return np.asarray(o3d.io.read_point_cloud(str(folder / f"cloud_bin_{k}.ply")).points)


def _base_pose(folder: Path, k: int) -> np.ndarray:
    return read_info(folder / f"cloud_bin_{k}.info.txt")["base_pose"]


# --- sensor ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("z", [1.0, 2.0, 3.0])
def test_axial_noise_matches_documented_sigma(z):
    cam = replace(_clean(SMALL), quantise=False)
    depth = render_depth(_wall_scene(z), np.eye(4), cam, np.random.default_rng(1))
    centre = depth[20:-20, 30:-30]  # near-frontal part: theta small
    assert (centre > 0).all()
    err = centre - z
    expected = float(cam.sigma(z))
    assert abs(err.std() / expected - 1.0) < 0.1, (err.std(), expected)
    assert abs(err.mean()) < 3 * expected / np.sqrt(err.size) + 5e-4


def test_disparity_quantisation_steps():
    cam = _clean(SMALL)
    z = 3.0
    depth = render_depth(_wall_scene(z, tilt_deg=30.0), np.eye(4), cam, np.random.default_rng(2))
    values = np.unique(depth[depth > 0])
    fb = cam.fx * cam.baseline
    # every reading is a whole number of 1/8 px disparity steps (to the mm rounding)
    disp = fb / values / cam.disparity_step
    assert (np.abs(disp - np.round(disp)) <= fb / values ** 2 * 0.0005 / cam.disparity_step + 1e-6).all()
    near = values[(values > 2.9) & (values < 3.1)]
    step = np.median(np.diff(near))
    assert abs(step / (z ** 2 * cam.disparity_step / fb) - 1) < 0.1


def test_range_limit_and_grazing_dropout():
    cam = _clean(SMALL)
    assert not render_depth(_wall_scene(cam.max_depth + 0.3), np.eye(4), cam).any()
    assert not render_depth(_wall_scene(cam.min_depth - 0.1), np.eye(4), cam).any()
    frontal = render_depth(_wall_scene(2.0, 0.0), np.eye(4), cam, np.random.default_rng(3))
    grazing = render_depth(_wall_scene(2.0, 84.0), np.eye(4), cam, np.random.default_rng(3))
    assert (frontal > 0).mean() > 0.99
    ideal = render_depth(_wall_scene(2.0, 84.0), np.eye(4), cam.ideal())
    # the plate's normal and each ray's incidence angle give the documented drop probability
    normal = o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.deg2rad(84.0), 0.0)) @ [0.0, 0.0, 1.0]
    dirs = cam.ray_directions()
    theta = np.arccos(np.abs(dirs @ normal) / np.linalg.norm(dirs, axis=-1))
    p_drop = np.clip((theta - np.deg2rad(70.0)) / np.deg2rad(18.0), 0.0, 1.0)[ideal > 0]
    expected = np.sum(1.0 - p_drop)
    sd = np.sqrt(np.sum(p_drop * (1.0 - p_drop)))
    assert p_drop.mean() > 0.3
    assert abs((grazing > 0).sum() - expected) < 5 * sd + 0.01 * (ideal > 0).sum()


def test_projector_shadow_left_of_a_foreground_box():
    box = o3d.geometry.TriangleMesh.create_box(0.3, 0.3, 0.3).translate((-0.15, -0.15, 1.0))
    rs = _wall_scene(3.0, extra=[box])
    cam = SMALL.ideal()
    depth = render_depth(rs, np.eye(4), cam)
    valid = depth > 0
    shadow = projector_shadow(depth, valid, replace(cam, shadows=True))
    cols = np.flatnonzero(shadow.any(0))
    box_cols = np.flatnonzero((np.abs(depth - 1.0) < 0.05).any(0))
    assert len(cols) > 0 and len(box_cols) > 0
    # shadow band on the background, just left of the box, about fx b (1/z_box - 1/z_wall) px wide
    assert cols.max() < box_cols.min() + 1
    width = cam.fx * cam.baseline * (1 / 1.0 - 1 / 3.0)
    assert abs(len(cols) - width) <= 2.5
    assert np.allclose(depth[shadow], 3.0, atol=0.01)


# --- scenes and trajectories ----------------------------------------------------------------------

def test_scenes_are_deterministic_and_varied():
    a = generate_room(np.random.SeedSequence([5, 0]))
    b = generate_room(np.random.SeedSequence([5, 0]))
    assert np.array_equal(np.asarray(a.mesh.vertices), np.asarray(b.mesh.vertices))
    furniture, clutter = set(), 0
    for i in range(8):
        s = generate_room(np.random.SeedSequence([5, i]))
        room = ROOM_KINDS[s.kind]
        w, d, h = s.size
        assert room.width[0] <= w <= room.width[1] and room.depth[0] <= d <= room.depth[1]
        assert room.height[0] <= h <= room.height[1]
        furniture |= {k for k in s.counts if k in FURNITURE and s.counts[k]}
        clutter += s.counts["clutter"]
        assert s.counts["doors"] >= 1
        for fp in s.footprints:  # furniture stays inside the room (not through walls)
            c = fp.corners()
            assert (c[:, 0] > 0).all() and (c[:, 0] < w).all() and (c[:, 1] > 0).all() and (c[:, 1] < d).all()
    assert len(furniture) >= 8 and clutter > 40


@pytest.mark.parametrize("kind", sorted(ROOM_KINDS))
def test_the_generator_makes_every_room_kind(kind):
    """Each kind has its own furniture (a bathroom its tub/toilet/basins, a lab its benches...) and
    a scan path through it; synth takes the kinds in turn, so a run of 8 scenes has them all."""
    counts: dict[str, int] = {}
    for seed in range(3):
        s = generate_room(np.random.SeedSequence([11, seed]), kind, kind)
        assert s.kind == kind and len(s.mesh.triangles) > 1000
        for k, v in s.counts.items():
            counts[k] = counts.get(k, 0) + v
        poses = hand_held(s, 60, np.random.default_rng(seed))
        assert s.is_free(poses[:, :2, 3], 0.1).all()
    own = set(ROOM_KINDS[kind].furniture)
    assert sum(counts.get(k, 0) for k in own) >= 3 and not {k for k in FURNITURE if counts.get(k)} - own
    assert counts["clutter"] + counts["floor_items"] > 0
    assert [SynthConfig().kind_of(i) for i in range(8)] == sorted(ROOM_KINDS)
    with pytest.raises(ValueError):
        generate_room(0, "x", "garage")


@pytest.mark.parametrize("kind", ["corridor", "bathroom"])
def test_narrow_rooms_always_build(kind):
    """Short walls (a corridor's ends, a small bathroom) take no opening that does not fit; they
    used to fail the draw of its position."""
    from mvdesc.synth.scenes import _openings

    room = ROOM_KINDS[kind]
    for seed in range(300):
        rng = np.random.default_rng(seed)
        w, d, h = rng.uniform(*room.width), rng.uniform(*room.depth), rng.uniform(*room.height)
        for o in _openings(rng, w, d, h, room.doors, room.windows):
            length = w if o.wall % 2 == 0 else d
            assert 0.25 <= o.s0 < o.s1 <= length - 0.25 + 1e-9


def test_clutter_kinds_all_build():
    from mvdesc.synth.scenes import CLUTTER, MeshBuilder

    for name, build in CLUTTER.items():
        b = MeshBuilder()
        r = build(b, np.random.default_rng(0), 0.0, 0.0, 0.0, 0.5, 1.0, 0.3)
        assert r > 0 and b.count > 0, name
        v = np.concatenate(b.vertices)
        assert np.isfinite(v).all() and v[:, 2].min() > -0.01 and v[:, 2].max() < 0.6, name  # stands on z = 0


def test_trajectories_smooth_inside_and_deterministic():
    room = generate_room(np.random.SeedSequence([1, 2]))
    poses = hand_held(room, 300, np.random.default_rng(4))
    again = hand_held(room, 300, np.random.default_rng(4))
    assert np.array_equal(poses, again)
    rot = poses[:, :3, :3]
    assert np.allclose(rot @ rot.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    pos = poses[:, :3, 3]
    assert room.is_free(pos[:, :2], 0.17).all()
    assert (pos[:, 2] >= 1.05).all() and (pos[:, 2] <= 1.85).all()
    vel = np.diff(pos, axis=0) * FPS
    acc = np.diff(vel, axis=0) * FPS
    assert np.linalg.norm(vel, axis=1).max() < 1.0  # walking pace, m/s
    assert np.linalg.norm(acc, axis=1).max() < 4.0  # no jumps, m/s^2
    trace = np.einsum("fij,fij->f", rot[1:], rot[:-1])  # trace(R_prev^T R)
    ang = np.arccos(np.clip((trace - 1) / 2, -1, 1))  # rotation between consecutive frames
    assert np.rad2deg(ang).max() * FPS < 120.0  # deg/s
    assert np.linalg.norm(pos[-1] - pos[0]) > 0.3  # it moves


# --- fusion -----------------------------------------------------------------------------------------

def test_tight_bounds_give_the_full_grid_cloud():
    room = generate_room(np.random.SeedSequence([2, 0]))
    rs = room.raycasting_scene()
    poses = hand_held(room, 8, np.random.default_rng(0))
    depths = np.stack([render_depth(rs, p, SMALL, np.random.default_rng(i)) for i, p in enumerate(poses)])
    cam2base = relative_poses(poses, 0)
    full = fuse_fragment(depths, cam2base, SMALL.intrinsics, COARSE)
    tight = fuse_tight(depths, cam2base, SMALL, COARSE)
    assert len(full) > 1000
    key = lambda p: set(map(tuple, np.rint((p - np.float32(COARSE.origin)) / COARSE.voxel_size).astype(int)))
    diff = key(full) ^ key(tight)
    assert len(diff) <= 1e-3 * len(full)  # only float rounding of voxel centres may differ
    order = np.rint((tight - np.float32(COARSE.origin)) / COARSE.voxel_size).astype(np.int64)
    flat = order[:, 0] + 150 * (order[:, 1] + 150 * order[:, 2])
    assert (np.diff(flat) > 0).all()  # voxel order, x fastest


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    cfg = SynthConfig(scenes=1, seed=11, fragments_per_scene=3, frames_per_fragment=12, min_overlap=0.1)
    generate(out / "noisy", cfg, SMALL, COARSE)
    generate(out / "ideal", cfg, SMALL.ideal(), COARSE)
    return out, cfg


def test_layout_and_gt_consistent_with_poses(small_set):
    out, cfg = small_set
    scenes = find_scenes(out / "noisy")
    assert len(scenes) == 1
    scene = scenes[0]
    assert sorted(scene.fragments) == [0, 1, 2]
    assert scene.gt, "consecutive fragments of one sweep overlap"
    overlap = read_gt_overlap(scene.folder / "gt_overlap.log")
    assert set(overlap) == set(scene.gt) and all(v >= cfg.min_overlap for v in overlap.values())
    for (i, j), t in scene.gt.items():
        assert np.allclose(t, np.linalg.inv(_base_pose(scene.folder, i)) @ _base_pose(scene.folder, j), atol=1e-7)


@pytest.mark.parametrize("kind, tol", [("ideal", 0.6), ("noisy", 0.8)])
def test_ground_truth_aligns_fragments(small_set, kind, tol):
    out, _ = small_set
    folder = next((out / kind).iterdir())
    gt = read_gt_log(folder / "gt.log")
    assert gt
    vs = COARSE.voxel_size
    for (i, j), t in gt.items():
        pi, pj = _fragment(folder, i), _fragment(folder, j)
        tree = cKDTree(pi)

        def overlap_dist(transform):
            d, _ = tree.query(pj @ transform[:3, :3].T + transform[:3, 3])
            return d

        d = overlap_dist(t)
        sel = d < 2 * vs
        assert sel.mean() > 0.2
        # the overlapping region lies within a voxel: median distance well under the voxel size
        assert np.median(d[sel]) < tol * vs
        # a transform off by 4.5 cm and 3 degrees does not (the same points, 1.5x farther at least)
        wrong = t.copy()
        wrong[:3, :3] = o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.deg2rad(3.0), 0.0)) @ t[:3, :3]
        wrong[:3, 3] += [0.04, 0.02, 0.0]
        assert np.median(overlap_dist(wrong)[sel]) > max(tol * vs, 1.5 * np.median(d[sel]))


def test_same_seed_same_files(small_set, tmp_path):
    out, cfg = small_set
    generate(tmp_path, cfg, SMALL, COARSE)
    a, b = next((out / "noisy").iterdir()), next(tmp_path.iterdir())
    for name in ["cloud_bin_0.ply", "cloud_bin_2.ply", "cloud_bin_1.info.txt", "gt.log", "gt_overlap.log"]:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    other = tmp_path / "other"
    generate(other, replace(cfg, seed=12), SMALL, COARSE)
    assert (next(other.iterdir()) / "cloud_bin_0.ply").read_bytes() != (a / "cloud_bin_0.ply").read_bytes()


def test_cli_synth(tmp_path):
    from typer.testing import CliRunner

    from mvdesc.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["synth", str(tmp_path), "--scenes", "1", "--seed", "3", "--fragments-per-scene", "2",
                              "--frames-per-fragment", "6", "--image-scale", "0.2", "--voxel-size", "0.03"])
    assert res.exit_code == 0, res.output
    folder = tmp_path / "synth-s3-0000"
    assert (folder / "cloud_bin_1.ply").is_file() and (folder / "gt.log").is_file() and (folder / "synth.json").is_file()
    bad = runner.invoke(app, ["synth", str(tmp_path), "--image-scale", "0"])
    assert bad.exit_code == 2 and "bad_parameter" in bad.output
    bad = runner.invoke(app, ["synth", str(tmp_path), "--min-overlap", "1.5"])
    assert bad.exit_code == 2 and "bad_parameter" in bad.output
    import torch

    if not torch.cuda.is_available():  # refused before any rendering
        bad = runner.invoke(app, ["synth", str(tmp_path / "gpu"), "--device", "cuda"])
        assert bad.exit_code == 2 and "device_unavailable" in bad.output and not (tmp_path / "gpu").exists()


@pytest.mark.slow
def test_full_size_fragments_align(tmp_path):
    """Full size: 640 x 480, 50 frames, the 500^3 recipe grid of 6 mm voxels."""
    generate(tmp_path, SynthConfig(scenes=1, seed=7, fragments_per_scene=2))
    folder = tmp_path / "synth-s7-0000"
    p0, p1 = _fragment(folder, 0), _fragment(folder, 1)
    assert 100_000 < len(p0) < 600_000 and 100_000 < len(p1) < 600_000  # real 3DMatch fragments: ~250k
    t = read_gt_log(folder / "gt.log")[(0, 1)]
    d, _ = cKDTree(p0).query(p1 @ t[:3, :3].T + t[:3, 3])
    sel = d < 0.012
    assert sel.mean() > 0.3 and np.median(d[sel]) < 0.8 * 0.006
