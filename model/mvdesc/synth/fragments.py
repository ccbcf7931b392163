"""``mvdesc synth``: simulated scans of generated rooms, fused into 3DMatch-layout fragments.

For each scene: a random room (:mod:`.scenes`), one continuous hand-held sweep of
``fragments_per_scene * frames_per_fragment`` frames at 30 Hz (:mod:`.trajectories`), each frame
ray cast by the simulated Kinect (:mod:`.sensor`), and every run of ``frames_per_fragment`` (50)
frames fused by :func:`mvdesc.fusion.fuse_fragment` (the code of ``mvdesc fuse``) in the base frame
of the run's first frame, exactly as the 3DMatch recipe does. Output::

    OUT/<scene>/cloud_bin_k.ply, .info.txt, .fusion.json  (mvdesc.threedmatch.write_fragment; the info's
                                                           base pose = fragment -> world, exact)
    OUT/<scene>/gt.log          pairs (i, j) with overlap >= min_overlap, T = inv(P_i) P_j (p_i = T p_j)
    OUT/<scene>/gt_overlap.log  the same pairs' overlap, "i,j,overlap"
    OUT/<scene>/synth.json      seed, room, camera, fusion settings, counts and timings

Overlap of a pair: the smaller of the two shares of points (a seeded subsample of at most
20 000 per fragment) that have a point of the other fragment within 3 cm under the true
transform.

``bounds="tight"`` fuses only the parts of the recipe grid that can hold surface voxels: blocks of
25^3 voxels within 3 cm of a back-projected depth sample, grouped per z-slab of blocks into
boxes of consecutive occupied rows, each fused by ``fuse_fragment`` on the recipe's own voxel
lattice; the result is the full-grid cloud (same voxels, voxel order), at a fraction of the cost.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ..fusion import RECIPE, FusionParams, fuse_fragment, settings_hash
from ..ops.poses import relative_poses
from ..threedmatch import write_fragment, write_gt_log
from .scenes import ROOM_KINDS, Room, generate_room
from .sensor import DepthCamera, render_depth
from .trajectories import FPS, hand_held

BLOCK = 16  # voxels per side of an occupancy block for tight bounds
MERGE_BLOCKS = 40  # empty blocks worth one more fuse_fragment call (its fixed overhead)
OVERLAP_TOLERANCE = 0.03  # metres
OVERLAP_SAMPLES = 20_000
MIN_POINTS = 1000  # fragments with fewer points are not written (their number is skipped)


@dataclass(frozen=True)
class SynthConfig:
    """What ``mvdesc synth`` makes. ``bounds``: "tight" (skip empty blocks) or "full" (the whole
    recipe grid)."""

    scenes: int = 1
    seed: int = 0
    fragments_per_scene: int = 20
    frames_per_fragment: int = 50
    min_overlap: float = 0.3
    bounds: str = "tight"
    first_scene: int = 0
    device: str = "cpu"  # fusion device ("cuda": mvdesc.fusion's torch kernel)
    kinds: tuple[str, ...] = ()  # room kinds, taken in turn by scene index (default: every kind of ROOM_KINDS)

    def kind_of(self, index: int) -> str:
        """The room kind of scene ``index``: the kinds in turn, so any run of scenes covers them evenly."""
        kinds = self.kinds or tuple(sorted(ROOM_KINDS))
        return kinds[index % len(kinds)]

    def check(self) -> "SynthConfig":
        if self.scenes < 1 or self.fragments_per_scene < 1 or self.frames_per_fragment < 2:
            raise InputError("bad_parameter", "need scenes >= 1, fragments per scene >= 1 and frames per fragment >= 2")
        if not 0.0 <= self.min_overlap <= 1.0:
            raise InputError("bad_parameter", f"min_overlap must be in [0, 1], got {self.min_overlap}")
        if self.bounds not in ("tight", "full"):
            raise InputError("bad_parameter", f"bounds must be 'tight' or 'full', got {self.bounds!r}")
        if self.seed < 0 or self.first_scene < 0:
            raise InputError("bad_parameter", "seed and first scene must be >= 0")
        unknown = sorted(set(self.kinds) - set(ROOM_KINDS))
        if unknown:
            raise InputError("bad_parameter", f"unknown room kinds {unknown}; known: {', '.join(sorted(ROOM_KINDS))}")
        return self


def scene_name(seed: int, index: int) -> str:
    return f"synth-s{seed}-{index:04d}"


# --- tight bounds ---------------------------------------------------------------------------------

def occupied_blocks(depths: np.ndarray, cam2base: np.ndarray, camera: DepthCamera, params: FusionParams,
                    margin: float = 0.03, stride: int = 4) -> np.ndarray:
    """(Bz, By, Bx) bool: blocks of ``BLOCK``^3 recipe-grid voxels within ``margin`` (metres) of a
    back-projected depth sample (every ``stride``-th pixel of every frame). ``depths``: (F, H, W)
    metres; ``cam2base``: (F, 4, 4). Surface voxels (|tsdf| < 0.2 truncation) lie within a few mm
    of some frame's measured surface, so every one of them is in an occupied block."""
    grid = np.array(params.grid)
    nb = -(-grid // BLOCK)
    occ = np.zeros(nb[::-1], dtype=bool)
    dirs = camera.ray_directions()[::stride, ::stride]
    vs, origin = params.voxel_size, np.asarray(params.origin)
    offsets = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * margin
    for depth, pose in zip(depths, cam2base):
        z = depth[::stride, ::stride]
        ok = (z > 0) & (z <= params.max_depth)
        if not ok.any():
            continue
        p = (dirs[ok] * z[ok, None]) @ pose[:3, :3].T + pose[:3, 3]
        for off in offsets:  # the +-margin cube's corners reach every block within margin
            idx = np.floor((p + off - origin + vs / 2) / vs)
            inside = ((idx >= 0) & (idx < grid)).all(1)
            b = idx[inside].astype(np.int64) // BLOCK
            occ[b[:, 2], b[:, 1], b[:, 0]] = True
    return occ


def _tight(occ: np.ndarray, lo: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box (lo, hi) in blocks of the occupied cells of the sub-array ``occ`` at ``lo``."""
    idx = [np.flatnonzero(occ.any(axis=tuple(a for a in range(3) if a != k))) for k in range(3)]
    if any(len(i) == 0 for i in idx):
        return None
    return lo + np.array([i[0] for i in idx]), lo + np.array([i[-1] + 1 for i in idx])


def _split(occ: np.ndarray, lo: np.ndarray, hi: np.ndarray, overhead: float, out: list) -> None:
    sub = occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    vol = float(np.prod(hi - lo))
    best = None
    for axis in range(3):
        for k in range(1, hi[axis] - lo[axis]):
            a, b = np.split(sub, [k], axis=axis)
            ta = _tight(a, lo)
            off = lo.copy()
            off[axis] += k
            tb = _tight(b, off)
            if ta is None or tb is None:
                continue
            cost = np.prod(ta[1] - ta[0]) + np.prod(tb[1] - tb[0]) + overhead
            if cost < vol and (best is None or cost < best[0]):
                best = (cost, ta, tb)
    if best is None:
        out.append((lo, hi))
        return
    for t in best[1:]:
        _split(occ, t[0], t[1], overhead, out)


def fusion_boxes(occ: np.ndarray, grid, merge_blocks: float = MERGE_BLOCKS) -> list[tuple[tuple[int, int, int], tuple[int, int, int]]]:
    """Disjoint boxes ``((x0, y0, z0), (nx, ny, nz))`` in voxels covering the occupied blocks of
    ``occ`` (Bz, By, Bx): the blocks' bounding box, split recursively (best plane first) while
    a split saves more than ``merge_blocks`` blocks of volume (one more ``fuse_fragment`` call
    costs about as much as fusing that many blocks)."""
    occ_xyz = np.ascontiguousarray(np.transpose(occ, (2, 1, 0)))
    root = _tight(occ_xyz, np.zeros(3, dtype=np.int64))
    if root is None:
        return []
    found: list = []
    _split(occ_xyz, root[0], root[1], merge_blocks, found)
    grid = np.asarray(grid)
    boxes = []
    for lo, hi in found:
        v0 = lo * BLOCK
        v1 = np.minimum(hi * BLOCK, grid)
        boxes.append((tuple(int(v) for v in v0), tuple(int(v) for v in v1 - v0)))
    return sorted(boxes, key=lambda bx: bx[0][::-1])


def fuse_tight(depths: np.ndarray, cam2base: np.ndarray, camera: DepthCamera, params: FusionParams,
               device: str = "cpu") -> np.ndarray:
    """:func:`fuse_fragment` over the boxes of :func:`fusion_boxes` only, merged back into the
    full grid's voxel order. Returns (P, 3) float32 base-frame points."""
    parts, keys = [], []
    vs = np.float32(params.voxel_size)
    origin = np.asarray(params.origin, dtype=np.float32)
    gx, gy, _ = params.grid
    for lo, size in fusion_boxes(occupied_blocks(depths, cam2base, camera, params), params.grid):
        sub = replace(params, grid=size, origin=tuple(float(v) for v in origin + np.asarray(lo, np.float32) * vs))
        pts = fuse_fragment(depths, cam2base, camera.intrinsics, sub, device)
        idx = np.rint((pts - origin) / vs).astype(np.int64)
        parts.append(pts)
        keys.append(idx[:, 0] + gx * (idx[:, 1] + gy * idx[:, 2]))
    if not parts:
        return np.zeros((0, 3), np.float32)
    keys = np.concatenate(keys)
    order = np.argsort(keys, kind="stable")
    # the same centres as the full grid computes them: origin + index * voxel, float32
    k = keys[order]
    out = np.empty((len(k), 3), np.float32)
    out[:, 0] = origin[0] + (k % gx).astype(np.float32) * vs
    out[:, 1] = origin[1] + ((k // gx) % gy).astype(np.float32) * vs
    out[:, 2] = origin[2] + (k // (gx * gy)).astype(np.float32) * vs
    return out


# --- overlap --------------------------------------------------------------------------------------

def pair_overlaps(clouds: dict[int, np.ndarray], poses: dict[int, np.ndarray], seed: int = 0,
                  tolerance: float = OVERLAP_TOLERANCE, samples: int = OVERLAP_SAMPLES) -> dict[tuple[int, int], float]:
    """``{(i, j): overlap}`` for i < j: min of the two shares of (subsampled) points with a
    neighbour of the other fragment within ``tolerance`` metres, in the world frame given by
    ``poses`` (fragment -> world). Pairs whose world bounding boxes are apart get no entry."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    world, sub, trees, boxes = {}, {}, {}, {}
    for k, pts in clouds.items():
        if len(pts) == 0:
            continue
        w = pts.astype(np.float64) @ poses[k][:3, :3].T + poses[k][:3, 3]
        world[k] = w
        sub[k] = w[rng.choice(len(w), min(samples, len(w)), replace=False)]
        trees[k] = cKDTree(w)
        boxes[k] = (w.min(0) - tolerance, w.max(0) + tolerance)
    keys = sorted(world)
    out = {}
    for a, i in enumerate(keys):
        for j in keys[a + 1:]:
            if (boxes[i][1] < boxes[j][0]).any() or (boxes[j][1] < boxes[i][0]).any():
                continue
            di, _ = trees[j].query(sub[i], distance_upper_bound=tolerance)
            dj, _ = trees[i].query(sub[j], distance_upper_bound=tolerance)
            out[(i, j)] = float(min(np.mean(di < tolerance), np.mean(dj < tolerance)))
    return out


# --- generation -----------------------------------------------------------------------------------

def synth_scene(out: Path, index: int, cfg: SynthConfig, camera: DepthCamera = DepthCamera(),
                params: FusionParams = FusionParams(), log: Callable[[str], None] | None = None) -> dict:
    """Generate, scan and fuse scene ``index`` of ``cfg.seed`` into ``out/<scene>/``. Returns its
    summary (also written to ``synth.json``)."""
    t_start = time.perf_counter()
    ss = np.random.SeedSequence([cfg.seed, index])
    s_scene, s_traj, s_sensor, s_overlap = ss.spawn(4)
    name = scene_name(cfg.seed, index)
    room: Room = generate_room(s_scene, name, cfg.kind_of(index))
    rs = room.raycasting_scene()
    n_frames = cfg.fragments_per_scene * cfg.frames_per_fragment
    poses = hand_held(room, n_frames, np.random.default_rng(s_traj))
    sensor_rng = np.random.default_rng(s_sensor)
    folder = Path(out) / name
    folder.mkdir(parents=True, exist_ok=True)
    clouds, bases, frags = {}, {}, []
    t_render = t_fuse = 0.0
    for k in range(cfg.fragments_per_scene):
        f0 = k * cfg.frames_per_fragment
        frames = range(f0, f0 + cfg.frames_per_fragment)
        t0 = time.perf_counter()
        depths = np.stack([render_depth(rs, poses[f], camera, sensor_rng) for f in frames])
        t1 = time.perf_counter()
        base = poses[f0]
        cam2base = relative_poses(poses[f0:f0 + cfg.frames_per_fragment], 0)  # as `mvdesc fuse` computes them
        if cfg.bounds == "tight":
            pts = fuse_tight(depths, cam2base, camera, params, cfg.device)
        else:
            pts = fuse_fragment(depths, cam2base, camera.intrinsics, params, cfg.device)
        t2 = time.perf_counter()
        t_render += t1 - t0
        t_fuse += t2 - t1
        frags.append({"fragment": k, "points": int(len(pts)), "valid_pixels": float(np.mean(depths > 0)),
                      "render_s": round(t1 - t0, 3), "fuse_s": round(t2 - t1, 3), "written": len(pts) >= MIN_POINTS})
        if len(pts) < MIN_POINTS:  # e.g. a sweep facing a window: not a usable fragment
            if log:
                log(f"{name} fragment {k}: only {len(pts)} points, not written")
            continue
        write_fragment(folder, k, pts, scene=name, sequence="seq-01", first_frame=f0,
                       last_frame=f0 + cfg.frames_per_fragment - 1, base_pose=base,
                       sidecar={"settings_hash": settings_hash(params, cfg.frames_per_fragment), "recipe": RECIPE,
                                "params": params.to_dict(), "frames_per_fragment": cfg.frames_per_fragment,
                                "scene": name, "sequence": "seq-01", "first_frame": f0,
                                "last_frame": f0 + cfg.frames_per_fragment - 1, "source": "mvdesc synth",
                                "seed": cfg.seed, "bounds": cfg.bounds,
                                "render_s": round(t1 - t0, 3), "fuse_s": round(t2 - t1, 3)})
        clouds[k], bases[k] = pts, base
        if log:
            log(f"{name} fragment {k}: {len(pts)} points (render {t1 - t0:.1f} s, fuse {t2 - t1:.1f} s)")
    t3 = time.perf_counter()
    overlaps = pair_overlaps(clouds, bases, seed=int(s_overlap.generate_state(1)[0]))
    pairs = {p: v for p, v in overlaps.items() if v >= cfg.min_overlap}
    transforms = {(i, j): np.linalg.inv(bases[i]) @ bases[j] for i, j in pairs}
    write_gt_log(folder / "gt.log", transforms, cfg.fragments_per_scene)
    with open(folder / "gt_overlap.log", "w") as f:
        for (i, j), v in sorted(pairs.items()):
            f.write(f"{i},{j},{v:.4f}\n")
    summary = {
        "scene": name, "seed": cfg.seed, "index": index, "kind": room.kind, "room_size_m": [round(v, 3) for v in room.size],
        "contents": room.counts, "frames": n_frames, "fps": FPS, "fragments": frags,
        "pairs": len(pairs), "pairs_with_any_overlap": len(overlaps), "min_overlap": cfg.min_overlap,
        "camera": asdict(camera), "fusion": params.to_dict(), "bounds": cfg.bounds,
        "timing_s": {"render": round(t_render, 2), "fuse": round(t_fuse, 2), "overlap": round(time.perf_counter() - t3, 2),
                     "total": round(time.perf_counter() - t_start, 2)},
    }
    (folder / "synth.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def generate(out: str | Path, cfg: SynthConfig, camera: DepthCamera = DepthCamera(), params: FusionParams = FusionParams(),
             log: Callable[[str], None] | None = None) -> list[dict]:
    """Make ``cfg.scenes`` simulated scenes (indices ``first_scene ...``) under ``out``; the same
    config (seed) gives the same files. Returns the scenes' summaries."""
    cfg.check()
    params.check()
    # fail before any rendering when the fusion device is unusable (InputError from mvdesc.fusion)
    fuse_fragment([np.zeros((1, 1), np.float32)], np.eye(4)[None], camera.intrinsics, replace(params, grid=(1, 1, 1)), cfg.device)
    return [synth_scene(Path(out), cfg.first_scene + i, cfg, camera, params, log) for i in range(cfg.scenes)]
