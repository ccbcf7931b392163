"""``mvdesc describe``: descriptors for keypoints of one cloud, written as a ``.npy``; or, with
``--out-dir``, of many clouds (files, folders) on local processes or Ray (:mod:`mvdesc.batch`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from .common import (
    CHECKPOINT_HELP,
    ENGINE_HELP,
    EXACT_HELP,
    FRAME_HELP,
    PRECISION_HELP,
    VOXEL_HELP,
    Device,
    Engine,
    Frame,
    Precision,
    _fail,
    _fail_input,
    _load_for,
    _options,
    _origin,
    _radius,
    _warn,
)
from .reconstruct import ExecutorKind


def describe(
    clouds: list[Path] = typer.Argument(..., help=(
        "Point cloud file (PLY binary/ascii, PCD, XYZ/XYZN/XYZRGB, PTS), metres; with --out-dir, any number of files "
        "and folders (a folder: its cloud files, by name).")),
    keypoints: Optional[Path] = typer.Option(None, "--keypoints", help=(
        ".txt (one 0-based index per line) or .npy int array; with --out-dir a folder of NAME.npy / NAME.txt, one per cloud.")),
    num_keypoints: Optional[int] = typer.Option(None, "--num-keypoints", min=1, help=(
        "Sample N keypoints (seeded by --seed) instead; with neither option, 1000 keypoints are sampled "
        "(all points if the cloud has fewer). Sampled keypoints are saved beside --out.")),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .npy (float32, K x D, keypoint order). Default: CLOUD.mvdesc.npy"),
    device: Device = typer.Option(Device.cpu, "--device"),
    precision: Precision = typer.Option(Precision.auto, "--precision", help=PRECISION_HELP),
    engine: Engine = typer.Option(Engine.auto, "--engine", help=ENGINE_HELP),
    exact: bool = typer.Option(False, "--exact", help=EXACT_HELP),
    radius: Optional[str] = typer.Option(None, "--radius", help="Point radius in metres or 'per-point' (default: the model's, 0.025)."),
    dist_factor: Optional[float] = typer.Option(None, "--dist-factor", help="Viewpoint distance multiplier (3 for outdoor scans)."),
    voxel_size: Optional[float] = typer.Option(None, "--voxel-size", help=VOXEL_HELP),
    knn: int = typer.Option(30, "--knn", min=3, help="Neighbours for normal estimation (when the file has none)."),
    sensor_origin: str = typer.Option("0,0,0", "--sensor-origin", help="Normals are oriented toward this point, 'x,y,z' metres."),
    frame: Optional[Frame] = typer.Option(None, "--frame", help=FRAME_HELP),
    batch_size: int = typer.Option(32, "--batch-size", min=1),
    seed: int = typer.Option(0, "--seed", help="Seed for --num-keypoints sampling."),
    out_dir: Optional[Path] = typer.Option(None, "--out-dir", help=(
        "Batch: describe every cloud given into this folder (NAME.mvdesc.npy, NAME.mvdesc.keypoints.npy, NAME.mvdesc.json "
        "per cloud); a rerun with the same settings skips the finished clouds.")),
    executor: Optional[ExecutorKind] = typer.Option(None, "--executor", help=(
        "Batch: local (processes on this machine, default) or ray (an actor pool on a Ray cluster: the optional ray extra of mvdesc). "
        "The outputs are the same.")),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Batch: workers (default 1)."),
    threads: Optional[int] = typer.Option(None, "--threads", min=1, help=(
        "Batch: threads per worker (default: local, the CPU count / workers; ray, 1: each Ray worker reserves this many CPUs).")),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="Batch: Ray cluster to join (default $RAY_ADDRESS, else a local one)."),
) -> None:
    """Compute descriptors for keypoints of one cloud (given by --keypoints, else sampled:
    --num-keypoints N, default 1000); with --out-dir, of every cloud given."""
    import numpy as np

    from ..errors import InputError
    from ..io import read_cloud, read_keypoints
    from ..ops.radii import scale_warning

    if keypoints is not None and num_keypoints is not None:
        _fail("give --keypoints or --num-keypoints, not both")
    options = dict(radius=_radius(radius), dist_factor=dist_factor, voxel_size=voxel_size, knn=knn,
                   sensor_origin=_origin(sensor_origin), batch_size=batch_size, device=device.value,
                   precision=precision.value, engine=engine.value, exact=exact, frame=frame and frame.value)
    batch_flags = [f for f, v in (("--executor", executor), ("--workers", workers), ("--threads", threads),
                                  ("--ray-address", ray_address)) if v is not None]
    if out_dir is not None:
        if out is not None:
            _fail("bad_parameter: give --out (one cloud) or --out-dir (a batch), not both")
        _batch(clouds, out_dir, _options(**options), checkpoint, keypoints, num_keypoints, seed,
               (executor or ExecutorKind.local).value, workers, threads, ray_address)
        return
    if len(clouds) != 1 or clouds[0].is_dir():
        _fail("bad_parameter: several clouds or a folder are described with --out-dir DIR (one set of files per cloud)")
    if batch_flags:
        _fail(f"bad_parameter: {', '.join(batch_flags)} apply to a batch: give --out-dir")
    cloud = clouds[0]
    try:  # the inputs are checked before torch and the model load: a bad file fails fast
        pc = read_cloud(cloud)
        kp = read_keypoints(keypoints) if keypoints is not None else None
    except InputError as exc:
        _fail_input(exc)
    from ..inference import DescribeStats
    from ..pipeline import describe_cloud

    options = _options(**options)
    lm = _load_for(checkpoint, device.value)
    try:
        stats = DescribeStats()
        t0 = time.perf_counter()
        desc, prep = describe_cloud(pc, lm, options, keypoints=kp, num_keypoints=num_keypoints, seed=seed, stats=stats)
        # numpy where describe drew in numpy: the same check without numba's set-up
        scale = scale_warning(prep.cloud.points, compiled=stats.extra.get("renderer") != "numpy")
        _warn(prep.warnings + ([f"{cloud}: {scale}"] if scale else []))
    except InputError as exc:
        _fail_input(exc)
    out = out or cloud.with_suffix(".mvdesc.npy")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, desc.astype(np.float32))
    if keypoints is None:
        kp_out = out.with_name(out.name.removesuffix(".npy") + ".keypoints.npy")
        np.save(kp_out, prep.keypoints)
        typer.echo(f"sampled keypoints written to {kp_out}", err=True)
    secs = time.perf_counter() - t0
    typer.echo(
        f"{len(desc)} descriptors ({desc.shape[1]}-d) written to {out} in {secs:.1f} s "
        f"(render {stats.render_s:.1f} s, network {stats.network_s:.1f} s; model {lm.model_id}, "
        f"{stats.extra.get('engine')} {stats.extra.get('precision')})",
        err=True,
    )


def _batch(clouds, out_dir, options, checkpoint, keypoints, num_keypoints, seed, executor, workers, threads, ray_address) -> None:
    """The batch: :func:`mvdesc.batch.describe_batch`, one summary line; exit 2 (the first failed
    cloud's code) when any cloud failed, after the others are written; 130 when interrupted."""
    import os
    import signal

    from ..batch import describe_batch
    from ..errors import InputError

    workers = workers or 1
    threads = threads or (1 if executor == "ray" else max(1, (os.cpu_count() or 1) // workers))

    def _stop(signum, frame_):  # SIGTERM as Ctrl-C: the finished clouds stay
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        res = describe_batch(clouds, out_dir, options, checkpoint=None if checkpoint is None else str(checkpoint),
                             keypoints_dir=keypoints, num_keypoints=num_keypoints, seed=seed, executor=executor, workers=workers,
                             threads=threads, ray_address=ray_address, log=lambda m: typer.echo(m, err=True))
    except InputError as exc:
        _fail_input(exc)
    except KeyboardInterrupt:
        _fail(f"interrupted: the finished clouds are kept in {out_dir}; run the same command again to resume", 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
    typer.echo(f"{len(res.described)} clouds described, {len(res.skipped)} already finished, {len(res.failed)} failed; "
               f"written to {out_dir}", err=True)
    if res.failed:
        for name, (code, message) in res.failed.items():
            typer.echo(f"failed: {name}: {code}: {message}", err=True)
        code, message = next(iter(res.failed.values()))
        _fail(f"{code}: {len(res.failed)} of {len(res.failed) + len(res.described) + len(res.skipped)} clouds not described "
              f"(first: {message}); the others are written, a rerun resumes")
