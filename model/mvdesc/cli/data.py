"""The commands that make data in the 3DMatch layout: ``mvdesc synth`` (simulated scans of
generated rooms) and ``mvdesc fuse`` (RGB-D frames fused into fragments)."""

from __future__ import annotations

import json
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .common import Device, _fail, _fail_input, _numbers


class Bounds(str, Enum):
    tight = "tight"
    full = "full"


def synth(
    out: Path = typer.Argument(..., help="Output folder: OUT/<scene>/cloud_bin_k.ply, .info.txt, gt.log, gt_overlap.log."),
    scenes: int = typer.Option(1, "--scenes", min=1, help="Number of generated rooms."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed: the same seed gives the same files."),
    fragments_per_scene: int = typer.Option(20, "--fragments-per-scene", min=1),
    frames_per_fragment: int = typer.Option(50, "--frames-per-fragment", min=2, help="Frames fused per fragment (3DMatch: 50)."),
    first_scene: int = typer.Option(0, "--first-scene", min=0, help="Index of the first scene (to extend a set, or split it over machines)."),
    min_overlap: float = typer.Option(0.3, "--min-overlap", help="Pairs written to gt.log need at least this overlap (3DMatch: 0.3)."),
    bounds: Bounds = typer.Option(Bounds.tight, "--bounds", help="tight: fuse only the grid blocks near measured surfaces; full: the whole grid."),
    scale: float = typer.Option(1.0, "--image-scale", help="Camera resolution factor (1 = 640x480, fx = fy = 585)."),
    voxel_size: float = typer.Option(0.006, "--voxel-size", help="Fusion voxel (m); the grid keeps the recipe's 3 m cube."),
    truncation: Optional[float] = typer.Option(None, "--truncation", help=(
        "TSDF truncation (m; default 5 voxels, the recipe's 0.03 m at 6 mm). A coarser voxel with the recipe's "
        "0.03 m keeps thin surfaces apart.")),
    device: Device = typer.Option(Device.cpu, "--device", help="Fusion device (ray casting runs on the CPU)."),
    kinds: Optional[str] = typer.Option(None, "--kinds", help=(
        "Comma-separated room kinds, taken in turn by scene index (default: all of bathroom, bedroom, corridor, "
        "kitchen, lab, living_room, office, store_room).")),
) -> None:
    """Simulated scans: generated rooms scanned by a simulated Kinect, fused like `mvdesc fuse` into 3DMatch-layout fragments."""
    import numpy as np

    from ..errors import InputError
    from ..fusion import FusionParams
    from ..synth import DepthCamera, SynthConfig, generate

    if not 0.05 <= scale <= 2.0:
        _fail("bad_parameter: --image-scale must be in [0.05, 2]")
    try:
        params = FusionParams.for_voxel(voxel_size, truncation)
    except InputError as exc:
        _fail_input(exc)
    cfg = SynthConfig(scenes=scenes, seed=seed, fragments_per_scene=fragments_per_scene, frames_per_fragment=frames_per_fragment,
                      min_overlap=min_overlap, bounds=bounds.value, first_scene=first_scene, device=device.value,
                      kinds=tuple(k.strip() for k in kinds.split(",") if k.strip()) if kinds else ())
    t0 = time.perf_counter()
    try:
        summaries = generate(out, cfg, DepthCamera().scaled(scale), params, log=lambda m: typer.echo(m, err=True))
    except InputError as exc:
        _fail_input(exc)
    secs = time.perf_counter() - t0
    n_frag = sum(f["written"] for s in summaries for f in s["fragments"])
    typer.echo(json.dumps({
        "out": str(out), "scenes": [s["scene"] for s in summaries], "fragments": n_frag,
        "pairs": sum(s["pairs"] for s in summaries),
        "mean_points": round(float(np.mean([f["points"] for s in summaries for f in s["fragments"]])), 1),
        "seconds": round(secs, 1), "fragments_per_hour": round(3600 * n_frag / secs, 1),
    }, indent=2))


def _fragment_list(value: Optional[str]) -> Optional[list[int]]:
    """'4,5' or '0-5' or '0-3,7' -> [indices] (:func:`mvdesc.threedmatch.parse_fragments`)."""
    from ..threedmatch import parse_fragments

    if value is None:
        return None
    try:
        out = parse_fragments(value)
    except ValueError:
        _fail(f"--fragments takes numbers and ranges like '4,5' or '0-18', got {value!r}")
    if not out or min(out) < 0:
        _fail(f"--fragments takes non-negative numbers, got {value!r}")
    return out


def fuse(
    scene_dir: Path = typer.Argument(..., help="Raw RGB-D scene: camera-intrinsics.txt, seq-XX/frame-NNNNNN.depth.png + .pose.txt."),
    out_dir: Path = typer.Argument(..., help="Output folder for cloud_bin_k.ply + cloud_bin_k.info.txt (+ .fusion.json)."),
    fragments: Optional[str] = typer.Option(None, "--fragments", help="Only these fragments, e.g. '4,5' or '0-18' (default all)."),
    frames_per_fragment: int = typer.Option(50, "--frames-per-fragment", min=1),
    voxel_size: float = typer.Option(0.006, "--voxel-size", help="Metres."),
    truncation: float = typer.Option(0.03, "--truncation", help="TSDF truncation, metres."),
    grid: str = typer.Option("500,500,500", "--grid", help="Voxels 'x,y,z'."),
    origin: str = typer.Option("-1.5,-1.5,0.5", "--origin", help="Centre of voxel (0,0,0) in the base frame, metres: --origin=-1.5,-1.5,0.5"),
    max_depth: float = typer.Option(6.0, "--max-depth", help="Depths above this (metres) are invalid."),
    depth_scale: float = typer.Option(1000.0, "--depth-scale", help="PNG value per metre (1000: millimetres)."),
    device: Device = typer.Option(Device.cpu, "--device"),
    progress_bar: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar on stderr."),
) -> None:
    """Fuse RGB-D frames into 3DMatch fragments with the benchmark's recipe (resumable)."""
    from tqdm import tqdm

    from ..errors import InputError
    from ..fusion import FusionParams, fuse_scene
    from ..io.rgbd import plan_fragments

    params = FusionParams(voxel_size=voxel_size, truncation=truncation, grid=_numbers(grid, 3, "--grid", int),
                          origin=_numbers(origin, 3, "--origin"), max_depth=max_depth, depth_scale=depth_scale)
    wanted = _fragment_list(fragments)
    t0 = time.perf_counter()
    try:
        params.check()
        total = len(wanted) if wanted is not None else len(plan_fragments(scene_dir, frames_per_fragment))
        with tqdm(total=total, unit="fragment", disable=not progress_bar, file=sys.stderr) as bar:
            def step(msg: str) -> None:
                bar.update(1)
                bar.set_postfix_str(msg.split(":")[0])
                if not progress_bar:
                    typer.echo(msg, err=True)

            report = fuse_scene(scene_dir, out_dir, params, frames_per_fragment, wanted, device.value, progress=step)
    except InputError as exc:
        _fail_input(exc)
    summary = {"out": str(out_dir), "fragments": report, "total_s": round(time.perf_counter() - t0, 1)}
    typer.echo(json.dumps(summary, indent=2))
