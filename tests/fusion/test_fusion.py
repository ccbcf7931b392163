"""RGB-D fusion (mvdesc.fusion, ``mvdesc fuse``): geometry on an analytic scene, the kernels against
each other, the raw layout, resuming, bad input, and the official redkitchen fragments 0 and 1 (slow)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from conftest import FRAGMENTS, SHARED, need
from mvdesc.cli import app
from mvdesc.errors import InputError
from mvdesc.fusion import FusionParams, fuse_fragment, voxel_centres
from mvdesc.fusion.kernels import fuse_torch
from mvdesc.io import read_cloud
from mvdesc.io.rgbd import plan_fragments
from mvdesc.ops.poses import relative_poses
from mvdesc.threedmatch import read_info

runner = CliRunner()
RGBD = SHARED / "data" / "3dmatch" / "rgbd" / "7-scenes-redkitchen"
OFFICIAL = SHARED / "data" / "3dmatch" / "official" / "7-scenes-redkitchen"

# a small analytic scene (metres, world frame): a wall at z = 1.6 and a box in front of it
K = np.array([[60.0, 0, 40.0], [0, 60.0, 30.0], [0, 0, 1]])
W, H = 80, 60
WALL_Z = 1.6
BOX_LO, BOX_HI = np.array([-0.15, -0.1, 1.1]), np.array([0.15, 0.2, 1.35])
SMALL = FusionParams(voxel_size=0.02, truncation=0.1, grid=(60, 50, 60), origin=(-0.6, -0.5, 0.5))


def rot(ax: float, ay: float) -> np.ndarray:
    cx, sx, cy, sy = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay)
    return np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]]) @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])


def render(cam2world: np.ndarray) -> np.ndarray:
    """Depth (H, W) float32 metres of the wall + box seen by a camera (z along the optical axis)."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, dtype=float)], -1)
    d = d_cam @ cam2world[:3, :3].T  # world direction per pixel, camera-z component 1
    o = cam2world[:3, 3]
    depth = np.where(d[..., 2] > 0, (WALL_Z - o[2]) / d[..., 2], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (BOX_LO - o) / d, (BOX_HI - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (near <= far) & (near > 0)
    depth = np.where(hit & (near < depth), near, depth)
    return np.where(np.isfinite(depth), depth, 0).astype(np.float32)


def surface_distance(p: np.ndarray) -> np.ndarray:
    """Distance of world points to the scene's surfaces (wall plane, box surface)."""
    wall = np.abs(p[:, 2] - WALL_Z)
    q = np.maximum(BOX_LO - p, p - BOX_HI)
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return np.minimum(wall, np.abs(outside + inside))


def camera_poses(n: int = 6) -> np.ndarray:
    poses = []
    for k in range(n):
        T = np.eye(4)
        T[:3, :3] = rot(0.05 * np.sin(k), 0.12 * (k - n / 2) / n)
        T[:3, 3] = [0.08 * (k - n / 2) / n, 0.03 * np.cos(k), 0.02 * k]
        poses.append(T)
    return np.stack(poses)


@pytest.fixture(scope="module")
def analytic():
    world = camera_poses()
    depths = [render(T) for T in world]
    cam2base = np.linalg.inv(world[0]) @ world
    return depths, cam2base, world


def test_fused_points_lie_on_the_surfaces_and_cover_them(analytic):
    depths, cam2base, world = analytic
    pts = fuse_fragment(depths, cam2base, K, SMALL)
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 1500
    in_world = pts.astype(np.float64) @ world[0][:3, :3].T + world[0][:3, 3]
    dist = surface_distance(in_world)
    assert np.percentile(dist, 99) < SMALL.voxel_size and dist.max() < 2 * SMALL.voxel_size
    # coverage: the wall and the box front as seen by the base camera, inside the grid
    z = depths[0]
    v, u = np.nonzero(z > 0)
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * z[v, u], (v - K[1, 2]) / K[1, 1] * z[v, u], z[v, u]], 1)
    lo = np.asarray(SMALL.origin) + SMALL.voxel_size
    hi = np.asarray(SMALL.origin) + (np.asarray(SMALL.grid) - 2) * SMALL.voxel_size
    cam = cam[((cam > lo) & (cam < hi)).all(1)]
    gap, _ = cKDTree(pts).query(cam)
    assert len(cam) > 1000 and np.mean(gap < 1.5 * SMALL.voxel_size) > 0.98


def test_voxel_order_and_centres(analytic):
    depths, cam2base, _ = analytic
    pts = fuse_fragment(depths, cam2base, K, SMALL)
    idx = np.rint((pts - np.asarray(SMALL.origin, np.float32)) / np.float32(SMALL.voxel_size)).astype(np.int64)
    nx, ny, _ = SMALL.grid
    linear = (idx[:, 2] * ny + idx[:, 1]) * nx + idx[:, 0]
    assert np.all(np.diff(linear) > 0)  # x fastest, then y, then z; no duplicates
    mask = np.zeros(SMALL.grid[::-1], np.uint8)
    mask.reshape(-1)[linear] = 1
    np.testing.assert_array_equal(voxel_centres(mask, SMALL), pts)


def torch_points(depths, cam2base: np.ndarray, params: FusionParams) -> np.ndarray:
    """The torch kernel (no frustum culling) on the CPU, in ``fuse_fragment``'s output form."""
    c2b = np.ascontiguousarray(cam2base[:, :3, :4].reshape(len(depths), 12), dtype=np.float32)
    intr = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], np.float32)
    return voxel_centres(fuse_torch(np.stack(depths), c2b, intr, params, "cpu", slab_voxels=20_000), params)


def test_cpu_kernel_matches_the_torch_kernel(analytic):
    """Two independent implementations of the recipe (numba loop vs torch tensors) agree voxel for voxel."""
    depths, cam2base, _ = analytic
    np.testing.assert_array_equal(torch_points(depths, cam2base, SMALL), fuse_fragment(depths, cam2base, K, SMALL))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_frustum_span_never_drops_a_voxel(seed):
    """The CPU kernel integrates each row only over the span that can project into the frame. With a
    constant far depth, weight > 0 marks exactly the voxels a frame projects into: cameras inside
    and outside the grid, looking every way (rows cross the image bounds and the camera plane),
    must give the torch kernel's (unculled) mask voxel for voxel."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    grid = FusionParams(voxel_size=0.02, truncation=0.05, grid=(48, 40, 44), origin=(-0.47, -0.39, -0.43),
                        max_depth=20.0, tsdf_threshold=2.0, min_weight=0)
    for pose in range(6):
        c2b = np.eye(4)
        c2b[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        if pose % 2 == 0:  # inside the grid, looking any way
            c2b[:3, 3] = rng.uniform(-0.3, 0.3, 3)
        else:  # outside, the optical axis (camera z) within ~25 degrees of the grid's centre
            out = rng.normal(size=3)
            c2b[:3, 3] = 1.2 * out / np.linalg.norm(out)  # 1.2 m from the grid's centre
            axis = -out / np.linalg.norm(out) + rng.uniform(-0.2, 0.2, 3)
            z = axis / np.linalg.norm(axis)
            x = np.cross(rng.normal(size=3), z)
            x /= np.linalg.norm(x)
            c2b[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
        depth = np.full((H, W), 10.0, np.float32) if pose < 4 else rng.uniform(0.05, 1.5, (H, W)).astype(np.float32)
        pts = fuse_fragment([depth], c2b[None], K, grid)
        assert len(pts) > 100, (seed, pose)
        np.testing.assert_array_equal(torch_points([depth], c2b[None], grid), pts, err_msg=f"seed {seed}, pose {pose}")


def test_frames_beyond_max_depth_are_ignored(analytic):
    depths, cam2base, _ = analytic
    far = FusionParams(**{**SMALL.to_dict(), "grid": tuple(SMALL.grid), "origin": tuple(SMALL.origin), "max_depth": 1.45})
    pts = fuse_fragment(depths, cam2base, K, far)
    assert len(pts) > 300 and pts[:, 2].max() < 1.5  # the wall (>= 1.54 m deep) is gone, the box stays


@pytest.mark.parametrize("change, code", [
    (lambda d, p: ([], p[:0]), "no_frames"),
    (lambda d, p: (d, p[:-1]), "pose_bad_shape"),
    (lambda d, p: (d, np.where(np.arange(16).reshape(4, 4) == 5, np.nan, p)), "pose_nonfinite"),
    (lambda d, p: (d, p * 1.1), "pose_not_rigid"),
    (lambda d, p: ([d[0][:10]] + d[1:], p), "depth_bad_size"),
    (lambda d, p: ([np.where(d[0] > 1.5, np.inf, d[0])] + d[1:], p), "depth_nonfinite"),
    (lambda d, p: ([(d[0] * 1000).astype(np.uint16)] + d[1:], p), "depth_bad_type"),
])
def test_in_memory_bad_input(analytic, change, code):
    depths, cam2base, _ = analytic
    d, p = change(list(depths), cam2base.copy())
    with pytest.raises(InputError) as err:
        fuse_fragment(d, p, K, SMALL)
    assert err.value.code == code


def test_bad_parameters_and_device():
    with pytest.raises(InputError, match="voxel_size"):
        FusionParams(voxel_size=0).check()
    with pytest.raises(InputError, match="grid"):
        FusionParams(grid=(10, 10)).check()
    import torch

    if not torch.cuda.is_available():
        with pytest.raises(InputError) as err:
            fuse_fragment([np.zeros((4, 4), np.float32)], np.eye(4)[None], K, SMALL, device="cuda")
        assert err.value.code == "device_unavailable"


def test_relative_poses_are_the_float32_inverse_product():
    world = camera_poses(4)
    rel = relative_poses(world)
    np.testing.assert_allclose(rel, np.linalg.inv(world[0]) @ world, atol=1e-6)
    assert np.array_equal(rel, rel.astype(np.float32).astype(np.float64))  # float32 values
    np.testing.assert_allclose(rel[0], np.eye(4), atol=1e-6)


# --------------------------------------------------------------------------- raw layout and CLI


def write_scene(root: Path, n_frames: int = 7, sequences: int = 1) -> Path:
    """A raw-layout scene of the analytic world: camera-intrinsics.txt, seq-XX/frame-*.depth.png (mm) + pose.txt."""
    root.mkdir(parents=True, exist_ok=True)
    np.savetxt(root / "camera-intrinsics.txt", K)
    for s in range(sequences):
        seq = root / f"seq-{s + 1:02d}"
        seq.mkdir()
        for f, T in enumerate(camera_poses(n_frames)):
            mm = np.round(render(T) * 1000).astype(np.uint16)
            Image.fromarray(mm).save(seq / f"frame-{f:06d}.depth.png")
            np.savetxt(seq / f"frame-{f:06d}.pose.txt", T)
    return root


def fuse_args(scene: Path, out: Path, *extra: str) -> list[str]:
    return ["fuse", str(scene), str(out), "--frames-per-fragment", "3", "--voxel-size", "0.02", "--truncation", "0.1",
            "--grid", "60,50,60", "--origin=-0.6,-0.5,0.5", "--no-progress", *extra]


def test_fragment_numbering_follows_the_recipe(tmp_path):
    scene = write_scene(tmp_path / "scene", n_frames=7, sequences=2)
    plans = plan_fragments(scene, 3)
    # per sequence f0 = 0, 3 (f0 <= 7 - 1 - 3); numbering continues across sequences
    assert [(p.index, p.sequence.name, p.first, p.last) for p in plans] == [
        (0, "seq-01", 0, 2), (1, "seq-01", 3, 5), (2, "seq-02", 0, 2), (3, "seq-02", 3, 5)]


def test_fuse_cli_writes_resumes_and_refuses_a_changed_setting(tmp_path):
    scene = write_scene(tmp_path / "scene")
    out = tmp_path / "out"
    res = runner.invoke(app, fuse_args(scene, out))
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    assert [f["status"] for f in report["fragments"]] == ["fused", "fused"]
    cloud = read_cloud(out / "cloud_bin_1.ply")
    assert len(cloud) == report["fragments"][1]["points"] > 1000
    info = read_info(out / "cloud_bin_1.info.txt")
    assert (info["scene"], info["sequence"], info["first_frame"], info["last_frame"]) == ("scene", "seq-01", 3, 5)
    np.testing.assert_allclose(info["base_pose"], camera_poses(7)[3], atol=1e-7)
    first = (out / "cloud_bin_1.info.txt").read_text().splitlines()[0]
    assert first == "scene\t seq-01\t 3\t 5\t"
    # the fragment equals fuse_fragment on the same frames (PNG millimetres -> metres)
    world = camera_poses(7)[3:6]
    depths = [np.round(render(T) * 1000).astype(np.uint16).astype(np.float32) / np.float32(1000) for T in world]
    direct = fuse_fragment(depths, relative_poses(world), K, SMALL)
    np.testing.assert_array_equal(cloud.points, direct)
    assert not list(out.glob(".*tmp"))
    # resume: nothing is redone
    stamp = (out / "cloud_bin_0.ply").stat().st_mtime_ns
    res = runner.invoke(app, fuse_args(scene, out))
    assert res.exit_code == 0, res.output
    assert [f["status"] for f in json.loads(res.stdout)["fragments"]] == ["skipped", "skipped"]
    assert (out / "cloud_bin_0.ply").stat().st_mtime_ns == stamp
    # a different setting refuses the old files and fuses again; --fragments limits the work
    res = runner.invoke(app, fuse_args(scene, out, "--max-depth", "1.45", "--fragments", "0"))
    assert res.exit_code == 0, res.output
    assert [(f["index"], f["status"]) for f in json.loads(res.stdout)["fragments"]] == [(0, "fused")]
    assert read_cloud(out / "cloud_bin_0.ply").points[:, 2].max() < 1.5


def test_an_unfinished_fragment_is_redone(tmp_path):
    scene = write_scene(tmp_path / "scene")
    out = tmp_path / "out"
    assert runner.invoke(app, fuse_args(scene, out, "--fragments", "0")).exit_code == 0
    (out / "cloud_bin_0.fusion.json").unlink()  # as if interrupted before the sidecar landed
    res = runner.invoke(app, fuse_args(scene, out, "--fragments", "0"))
    assert res.exit_code == 0 and json.loads(res.stdout)["fragments"][0]["status"] == "fused"


def _break(kind: str, scene: Path) -> str:
    seq = scene / "seq-01"
    if kind == "missing_frame":
        (seq / "frame-000004.depth.png").unlink()
        return "frame-000004.depth.png"
    if kind == "missing_pose":
        (seq / "frame-000001.pose.txt").unlink()
        return "frame-000001.pose.txt"
    if kind == "unreadable":
        (seq / "frame-000002.depth.png").write_bytes(b"not a png at all")
        return "frame-000002.depth.png"
    if kind == "bad_type":
        Image.fromarray(np.zeros((H, W), np.uint8)).save(seq / "frame-000002.depth.png")
        return "frame-000002.depth.png"
    if kind == "bad_size":
        Image.fromarray(np.zeros((H, W - 1), np.uint16)).save(seq / "frame-000002.depth.png")
        return "frame-000002.depth.png"
    if kind == "nan_pose":
        (seq / "frame-000001.pose.txt").write_text("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        return "frame-000001.pose.txt"
    if kind == "nonrigid_pose":
        (seq / "frame-000001.pose.txt").write_text("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        return "frame-000001.pose.txt"
    if kind == "garbled_pose":
        (seq / "frame-000001.pose.txt").write_text("1 0 0\nhello\n")
        return "frame-000001.pose.txt"
    if kind == "no_intrinsics":
        (scene / "camera-intrinsics.txt").unlink()
        return "camera-intrinsics.txt"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, code", [
    ("missing_frame", "frame_missing"), ("missing_pose", "frame_missing"), ("unreadable", "depth_unreadable"),
    ("bad_type", "depth_bad_type"), ("bad_size", "depth_bad_size"), ("nan_pose", "pose_nonfinite"),
    ("nonrigid_pose", "pose_not_rigid"), ("garbled_pose", "pose_unreadable"), ("no_intrinsics", "intrinsics_missing"),
])
def test_fuse_cli_bad_input_exits_2_naming_the_file(tmp_path, kind, code):
    scene = write_scene(tmp_path / "scene")
    name = _break(kind, scene)
    out = tmp_path / "out"
    res = runner.invoke(app, fuse_args(scene, out))
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {code}: ") and name in lines[0], res.stderr
    assert not list(out.glob("*.ply")) or kind in ("bad_type", "bad_size", "unreadable")  # checked when read
    assert not list(out.glob(".*tmp"))


def test_fuse_cli_bad_options(tmp_path):
    scene = write_scene(tmp_path / "scene")
    for extra, text in ((["--fragments", "9"], "fragment_out_of_range"), (["--fragments", "x"], "--fragments"),
                        (["--grid", "1,2"], "--grid"), (["--voxel-size", "-1"], "voxel_size")):
        res = runner.invoke(app, fuse_args(scene, tmp_path / "out", *extra))
        assert res.exit_code == 2 and text in res.stderr, (extra, res.output)
    res = runner.invoke(app, ["fuse", str(tmp_path / "nowhere"), str(tmp_path / "out")])
    assert res.exit_code == 2 and "scene_missing" in res.stderr, res.output


# --------------------------------------------------------------------------- the official fragment (slow)


@pytest.mark.slow
@pytest.mark.shared
def test_redkitchen_fragment_0_is_the_official_one(tmp_path):
    """The recipe rebuilds the benchmark's fragment 0: same points, same order (acceptance: within 1e-5 m)."""
    need(RGBD / "camera-intrinsics.txt", OFFICIAL / "cloud_bin_0.ply")
    res = runner.invoke(app, ["fuse", str(RGBD), str(tmp_path), "--fragments", "0", "--no-progress"])
    assert res.exit_code == 0, res.output
    ours = read_cloud(tmp_path / "cloud_bin_0.ply").points
    official = read_cloud(OFFICIAL / "cloud_bin_0.ply").points
    assert ours.shape == official.shape == (258342, 3)
    assert np.abs(ours - official).max() <= 1e-5
    info = read_info(tmp_path / "cloud_bin_0.info.txt")
    assert (info["scene"], info["sequence"], info["first_frame"], info["last_frame"]) == (
        "7-scenes-redkitchen", "seq-01", 0, 49)


def rigid_fit(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation R (3, 3) and translation t (3,) with b ≈ a @ R.T + t, for (N, 3) rows paired by index."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ d @ u.T
    return r, cb - r @ ca


@pytest.mark.slow
@pytest.mark.shared
def test_redkitchen_fragment_1_matches_the_published_copy(tmp_path):
    """Fragment 1 against the benchmark's fragment 1 in the demo copy (``data/3dmatch/fragments``), which may
    have been moved rigidly: same count, same order, and every point within 1e-5 m after one rigid fit."""
    copy = FRAGMENTS / "cloud_bin_1.ply"
    need(RGBD / "camera-intrinsics.txt", copy)
    res = runner.invoke(app, ["fuse", str(RGBD), str(tmp_path), "--fragments", "1", "--no-progress"])
    assert res.exit_code == 0, res.output
    ours = read_cloud(tmp_path / "cloud_bin_1.ply").points.astype(np.float64)
    theirs = read_cloud(copy).points.astype(np.float64)
    assert ours.shape == theirs.shape == (268977, 3)
    r, t = rigid_fit(ours, theirs)
    assert np.linalg.norm(ours @ r.T + t - theirs, axis=1).max() <= 1e-5


def test_params_for_voxel_keep_the_recipes_cube():
    assert FusionParams.for_voxel(0.006) == FusionParams()
    coarse = FusionParams.for_voxel(0.012)
    assert coarse.grid == (250, 250, 250) and coarse.truncation == pytest.approx(0.06) and coarse.origin == FusionParams().origin
    assert FusionParams.for_voxel(0.012, 0.03).truncation == 0.03
    for voxel, trunc in ((0.001, None), (0.2, None), (0.01, 0.015), (0.01, 0.6)):
        with pytest.raises(InputError) as err:
            FusionParams.for_voxel(voxel, trunc)
        assert err.value.code == "bad_parameter"


def test_fragment_ranges():
    from mvdesc.threedmatch import parse_fragments

    assert parse_fragments("4,5") == [4, 5] and parse_fragments("0-3,7") == [0, 1, 2, 3, 7]
    assert parse_fragments(" 2 - 3 ,2") == [2, 3, 2]
    for bad in ("", "a", "1-x", "1,,2"):
        with pytest.raises(ValueError):
            parse_fragments(bad)
