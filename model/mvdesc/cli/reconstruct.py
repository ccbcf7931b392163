"""``mvdesc reconstruct``: every fragment of a folder placed in fragment 0's frame
(:func:`mvdesc.reconstruct.reconstruct`); resumable, on local processes or Ray."""

from __future__ import annotations

import json
import os
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from .common import (
    CANDIDATES_HELP,
    CHECKPOINT_HELP,
    ENGINE_HELP,
    ESTIMATOR_HELP,
    FRAME_HELP,
    PRECISION_HELP,
    Candidates,
    Engine,
    Estimator,
    Frame,
    Precision,
    _fail,
    _fail_input,
    _options,
    _origin,
)

EXIT_INTERRUPTED = 130


class ExecutorKind(str, Enum):
    local = "local"
    ray = "ray"


def reconstruct(
    fragments_dir: Path = typer.Argument(..., help=(
        "Folder of fragments: cloud_bin_<k>.ply/.pcd in order of k, else every PLY/PCD/XYZ/PTS file by name (metres).")),
    out: Path = typer.Option(..., "--out", help="Output folder (a rerun with the same settings resumes there)."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    num_keypoints: int = typer.Option(1000, "--num-keypoints", min=1, help="Keypoints per fragment (seeded per fragment from --seed)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the keypoints and the estimator."),
    sequential: bool = typer.Option(False, "--sequential", help=(
        "Fragments are a sequence: (i, i+1) are odometry edges the pose graph trusts, the other pairs loop closures it may "
        "prune (default: every pair a loop closure).")),
    max_pairs: Optional[int] = typer.Option(None, "--max-pairs", min=1, help=(
        "Register at most N pairs: neighbours first with --sequential, then the pairs with the most mutual descriptor "
        "matches (default: all pairs).")),
    voxel: float = typer.Option(0.02, "--voxel", min=0.0, help="Grid of the merged cloud, metres (0: every point)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Descriptor cache (default OUT/cache)."),
    executor: ExecutorKind = typer.Option(ExecutorKind.local, "--executor", help=(
        "local: processes on this machine; ray: an actor pool on a Ray cluster (pip install 'mvdesc[ray]'). "
        "The results are the same.")),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Workers (default: the CPU count)."),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", envvar="RAY_ADDRESS", help=(
        "Ray cluster to join (default $RAY_ADDRESS, else a local one).")),
    estimator: Estimator = typer.Option(Estimator.sc2, "--estimator", help=ESTIMATOR_HELP),
    candidates: Candidates = typer.Option(Candidates.both, "--candidates", help=CANDIDATES_HELP),
    distance: float = typer.Option(0.05, "--distance", help="Inlier distance of every registration fit and verdict, metres."),
    icp: bool = typer.Option(True, "--icp/--no-icp", help="Refine each pair's pose with ICP (as mvdesc register)."),
    free_space: bool = typer.Option(True, "--free-space-check/--no-free-space-check", help=(
        "The success rule's free-space test (off for fragments not in their sensor's frame).")),
    graph_distance: Optional[float] = typer.Option(None, "--graph-distance", help=(
        "Correspondence distance of the edges' information matrices and the optimisation, metres (default 1.4 x the "
        "model's voxel, Open3D's recipe).")),
    prune: float = typer.Option(0.25, "--edge-prune-threshold", help="Loop closures whose line-process weight ends below this are pruned."),
    sensor_origin: str = typer.Option("0,0,0", "--sensor-origin", help="Each fragment's sensor position in its own frame, 'x,y,z' metres."),
    frame: Optional[Frame] = typer.Option(None, "--frame", help=FRAME_HELP),
    precision: Precision = typer.Option(Precision.auto, "--precision", help=PRECISION_HELP),
    engine: Engine = typer.Option(Engine.auto, "--engine", help=ENGINE_HELP),
    progress: Optional[bool] = typer.Option(None, "--progress/--no-progress", help="A bar over the pairs on stderr (default: on a terminal)."),
) -> None:
    """Place every fragment of FRAGMENTS_DIR in fragment 0's frame: describe each once, register the pairs,
    optimise a pose graph; write OUT/trajectory.log, edges.json, reconstruction.json, merged.ply, topdown.png.

    Every input is checked before anything is written (exit 2). Ctrl-C or SIGTERM stops it after the task in
    hand (a second signal at once): exit 130, and the same command resumes."""
    import signal

    from ..errors import InputError
    from ..reconstruct import ReconstructOptions
    from ..reconstruct import reconstruct as run
    from ..registration import RansacOptions, SuccessRule

    requested: list[int] = []

    def _stop(signum, frame_):  # the first signal stops the job after the task in hand, a second at once
        requested.append(signum)
        if len(requested) > 1:
            raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    describe = _options(sensor_origin=_origin(sensor_origin), precision=precision.value, engine=engine.value,
                        frame=frame and frame.value)
    try:
        opts = ReconstructOptions(
            num_keypoints=num_keypoints, seed=seed, describe=describe, sequential=sequential, max_pairs=max_pairs,
            ransac=RansacOptions(distance=distance, seed=seed, estimator=estimator.value, candidates=candidates.value),
            icp=icp, rule=SuccessRule() if free_space else SuccessRule(max_free_space=None), graph_distance=graph_distance,
            edge_prune_threshold=prune, voxel=voxel)
        result = run(fragments_dir, out, opts, checkpoint=None if checkpoint is None else str(checkpoint),
                     executor=executor.value, workers=workers or os.cpu_count() or 1, ray_address=ray_address,
                     cache_dir=cache_dir, progress=progress, log=lambda m: typer.echo(m, err=True),
                     stop=lambda: bool(requested))
    except InputError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        _fail(f"interrupted: the finished pairs are kept in {out}; run the same command again to resume", EXIT_INTERRUPTED)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    s = result.summary
    typer.echo(json.dumps({"out": str(out), "placed": s["placed"], "unplaced": s["unplaced"], "counts": s["counts"],
                           "timing_s": {k: round(v, 2) for k, v in s["timing_s"].items()}}, indent=1))
