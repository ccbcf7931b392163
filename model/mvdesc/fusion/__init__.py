"""RGB-D fusion into 3DMatch fragments, following the benchmark's own recipe.

The recipe (``shared/docs/3dmatch-fragments.md``; the 3DMatch toolbox's ``depth-fusion`` tool and
the script that fused the test scenes): 50 depth frames per fragment, all in the *base frame* (the
camera frame of the fragment's first frame), a projective TSDF on a 500^3 grid of 6 mm voxels with
origin (-1.5, -1.5, 0.5) m, truncation 0.03 m, every operation in float32. The surface cloud is the
voxel centres with ``|tsdf| < 0.2`` and ``weight > 1``, in voxel order (x fastest, then y, then z).

Per voxel (centre ``p_base = origin + (x, y, z) * voxel_size``) and frame, in this order:

* ``p_cam = R(cam2base)^T (p_base - t(cam2base))``, skipped when ``z <= 0``;
* pixel ``u = round(fx * (x / z) + cx)``, ``v = round(fy * (y / z) + cy)``, rounding half away from
  zero; skipped outside the image or when the depth ``d`` there is ``<= 0`` or ``> max_depth``;
* ``diff = (d - z) * sqrt(1 + (x/z)^2 + (y/z)^2)``, skipped when ``diff <= -truncation``;
* ``dist = min(1, diff / truncation)``; ``tsdf <- (tsdf * w + dist) / (w + 1)``, ``w <- w + 1``
  (tsdf starts at 1, w at 0).

Each voxel's frames are integrated in frame order, so the CPU kernel loops over frames *inside* the
voxel loop and never stores the grids: one pass, a parallel numba loop over z-slices.
``device="cuda"`` runs the same arithmetic as a torch kernel, slab by slab (both in
:mod:`mvdesc.fusion.kernels`; the settings in :mod:`mvdesc.fusion.params`; the tool's float32 pose
arithmetic in :mod:`mvdesc.ops.poses`).

Raw input: the 3DMatch / 7-Scenes RGB-D layout (:mod:`mvdesc.io.rgbd`), read by :func:`fuse_scene`.

Output per fragment (:func:`mvdesc.threedmatch.write_fragment`), each file written to a temporary
name and renamed:

* ``cloud_bin_k.ply``: binary little-endian PLY, float x, y, z only (metres, base frame);
* ``cloud_bin_k.info.txt``: what the benchmark's fusion script writes: a line
  ``<scene>\\t <sequence>\\t <first frame>\\t <last frame>\\t`` and the 4x4 base pose (camera-to-world
  of the first frame, so ``fragment -> world``) as 4 rows ``%15.8e\\t`` ...;
* ``cloud_bin_k.fusion.json`` (written last: a fragment is finished only when it is there): the
  settings and their hash, point count, frames and timing. :func:`fuse_scene` skips a fragment whose
  sidecar holds the same settings hash.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..errors import InputError
from ..io.rgbd import FragmentPlan, plan_fragments, read_depth, read_intrinsics, read_pose
from ..ops.poses import check_intrinsics, check_pose, relative_poses
from ..threedmatch import write_fragment
from .kernels import fuse_numba, fuse_torch
from .params import RECIPE, FusionParams

__all__ = ["RECIPE", "FusionParams", "check_device", "fuse_fragment", "fuse_scene", "is_done", "load_fragment_frames",
           "settings_hash", "voxel_centres"]


def check_device(device: str) -> str:
    """``device`` when fusion can run there (``"cpu"``, or CUDA where torch has it), else
    ``InputError`` (:func:`mvdesc.devices.resolve_device`, imported only off the CPU path so
    that CPU fusion never loads torch)."""
    if device == "cpu":
        return device
    from ..devices import resolve_device

    resolve_device(device)
    return device


def fuse_fragment(depths: Sequence[np.ndarray], cam2base, intrinsics, params: FusionParams = FusionParams(),
                  device: str = "cpu") -> np.ndarray:
    """Fuse depth frames into a fragment's surface cloud.

    ``depths``: F images (H, W) in metres, 0 = invalid (values above ``params.max_depth`` are
    invalid too); ``cam2base``: (F, 4, 4) camera-to-base-frame poses; ``intrinsics``: (3, 3) K
    (fx, fy, cx, cy used, pixels). Returns (P, 3) float32 voxel centres (metres, base frame) in
    voxel order, x fastest. Bad input -> ``InputError``.
    """
    params.check()
    device = check_device(device)
    frames = list(depths)
    if not frames:
        raise InputError("no_frames", "fuse_fragment needs at least one depth frame")
    poses = np.asarray(cam2base, dtype=np.float64)
    if poses.shape != (len(frames), 4, 4):
        raise InputError("pose_bad_shape", f"cam2base must have shape ({len(frames)}, 4, 4), got {poses.shape}")
    for f in range(len(frames)):
        check_pose(poses[f], f"cam2base[{f}]")
    k = check_intrinsics(intrinsics)
    shape = np.shape(frames[0])
    if len(shape) != 2 or min(shape) < 1:
        raise InputError("depth_bad_size", f"depth frame 0: expected an (H, W) image, got shape {shape}")
    stack = np.empty((len(frames),) + tuple(shape), np.float32)
    for f, d in enumerate(frames):
        a = np.asarray(d)
        if a.shape != shape:
            raise InputError("depth_bad_size", f"depth frame {f}: shape {a.shape} differs from frame 0's {shape}")
        if not np.issubdtype(a.dtype, np.floating):
            raise InputError("depth_bad_type", f"depth frame {f}: expected float metres, got {a.dtype}")
        if not np.isfinite(a).all():
            raise InputError("depth_nonfinite", f"depth frame {f}: NaN or infinite depth (use 0 for no reading)")
        stack[f] = a
    c2b = np.ascontiguousarray(poses[:, :3, :4].reshape(len(frames), 12), dtype=np.float32)
    intr = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], dtype=np.float32)
    nx, ny, nz = (int(g) for g in params.grid)
    if device == "cpu":
        mask = np.zeros((nz, ny, nx), np.uint8)
        fuse_numba(stack.reshape(len(frames), -1), shape[1], c2b, intr, np.asarray(params.origin, dtype=np.float32),
                   np.float32(params.voxel_size), np.float32(params.truncation), np.float32(params.max_depth),
                   np.float32(params.tsdf_threshold), np.float32(params.min_weight), mask)
    else:
        mask = fuse_torch(stack, c2b, intr, params, device)
    return voxel_centres(mask, params)


def voxel_centres(mask: np.ndarray, params: FusionParams) -> np.ndarray:
    """Centres (P, 3) float32 of the voxels set in a (Z, Y, X) mask, in voxel order (x fastest),
    computed as the recipe does: ``origin + index * voxel_size`` in float32."""
    idx = np.flatnonzero(mask)
    nz, ny, nx = mask.shape
    vs = np.float32(params.voxel_size)
    o = np.asarray(params.origin, dtype=np.float32)
    pts = np.empty((len(idx), 3), np.float32)
    pts[:, 0] = o[0] + (idx % nx).astype(np.float32) * vs
    pts[:, 1] = o[1] + ((idx // nx) % ny).astype(np.float32) * vs
    pts[:, 2] = o[2] + (idx // (nx * ny)).astype(np.float32) * vs
    return pts


def settings_hash(params: FusionParams, frames_per_fragment: int) -> str:
    """A short hash of everything that decides a fragment's points besides its input frames."""
    blob = json.dumps({"recipe": RECIPE, "params": params.to_dict(), "frames_per_fragment": frames_per_fragment},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def is_done(out_dir: Path, plan: FragmentPlan, digest: str) -> bool:
    """Whether fragment ``plan`` is already written with these settings (its sidecar says so)."""
    meta = out_dir / f"cloud_bin_{plan.index}.fusion.json"
    if not (meta.is_file() and (out_dir / f"cloud_bin_{plan.index}.ply").is_file()
            and (out_dir / f"cloud_bin_{plan.index}.info.txt").is_file()):
        return False
    try:
        m = json.loads(meta.read_text())
    except ValueError:
        return False
    return (m.get("settings_hash") == digest and m.get("sequence") == plan.sequence.name
            and m.get("first_frame") == plan.first and m.get("last_frame") == plan.last)


def load_fragment_frames(plan: FragmentPlan, params: FusionParams) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The fragment's depth frames (metres), cam2base poses (the tool's float32 arithmetic) and the
    base pose (camera-to-world of its first frame, float64 as in the file)."""
    depths, poses, shape = [], [], None
    for f in plan.frames():
        stem = plan.sequence / f"frame-{f:06d}"
        d = read_depth(stem.with_name(stem.name + ".depth.png"), params.depth_scale, params.max_depth, shape)
        shape = d.shape
        depths.append(d)
        poses.append(read_pose(stem.with_name(stem.name + ".pose.txt")))
    world = np.stack(poses)
    return depths, relative_poses(world, 0), world[0]


def fuse_scene(scene_dir: str | Path, out_dir: str | Path, params: FusionParams = FusionParams(),
               frames_per_fragment: int = 50, fragments: Sequence[int] | None = None, device: str = "cpu",
               progress: Callable[[str], None] | None = None) -> list[dict]:
    """Fuse a raw RGB-D scene into ``out_dir/cloud_bin_k.{ply,info.txt,fusion.json}``.

    ``fragments``: only these numbers (default all). A fragment already written with the same
    settings is skipped. Returns one dict per requested fragment (``index``, ``status``
    ``fused``/``skipped``, ``points``, ``seconds``). Bad input -> ``InputError`` naming the file."""
    params.check()
    check_device(device)
    scene = Path(scene_dir)
    out = Path(out_dir)
    plans = plan_fragments(scene, frames_per_fragment)
    intrinsics = read_intrinsics(scene)
    if fragments is not None:
        by_index = {p.index: p for p in plans}
        missing = sorted(set(fragments) - set(by_index))
        if missing:
            raise InputError("fragment_out_of_range", f"{scene}: fragments {missing} do not exist "
                             f"(the scene has fragments 0-{len(plans) - 1} at {frames_per_fragment} frames each)")
        plans = [by_index[k] for k in sorted(set(fragments))]
    digest = settings_hash(params, frames_per_fragment)
    todo = [p for p in plans if not is_done(out, p, digest)]
    for plan in todo:  # cheap checks first: a missing frame or bad pose fails before any fusing
        for f in plan.frames():
            stem = plan.sequence / f"frame-{f:06d}"
            depth = stem.with_name(stem.name + ".depth.png")
            if not depth.is_file():
                raise InputError("frame_missing", f"{depth}: no such file")
            read_pose(stem.with_name(stem.name + ".pose.txt"))
    report = []
    for plan in plans:
        if is_done(out, plan, digest):
            meta = json.loads((out / f"cloud_bin_{plan.index}.fusion.json").read_text())
            report.append({"index": plan.index, "status": "skipped", "points": meta.get("points"), "seconds": 0.0})
            if progress:
                progress(f"cloud_bin_{plan.index}: already fused with these settings, skipped")
            continue
        t0 = time.perf_counter()
        depths, cam2base, base_pose = load_fragment_frames(plan, params)
        t_read = time.perf_counter() - t0
        points = fuse_fragment(depths, cam2base, intrinsics, params, device)
        secs = time.perf_counter() - t0
        write_fragment(out, plan.index, points, scene=scene.name, sequence=plan.sequence.name,
                       first_frame=plan.first, last_frame=plan.last, base_pose=base_pose,
                       sidecar={"settings_hash": digest, "recipe": RECIPE, "params": params.to_dict(),
                                "frames_per_fragment": frames_per_fragment, "scene": scene.name,
                                "sequence": plan.sequence.name, "first_frame": plan.first, "last_frame": plan.last,
                                "device": device, "read_s": round(t_read, 3), "total_s": round(secs, 3)})
        report.append({"index": plan.index, "status": "fused", "points": int(len(points)), "seconds": secs})
        if progress:
            progress(f"cloud_bin_{plan.index}: {len(points)} points in {secs:.1f} s")
    return report
