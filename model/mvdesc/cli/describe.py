"""``mvdesc describe``: descriptors for keypoints of one cloud, written as a ``.npy``."""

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


def describe(
    cloud: Path = typer.Argument(..., help="Point cloud file (PLY binary/ascii, PCD, XYZ/XYZN/XYZRGB, PTS), metres."),
    keypoints: Optional[Path] = typer.Option(None, "--keypoints", help=".txt (one 0-based index per line) or .npy int array."),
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
) -> None:
    """Compute descriptors for keypoints of one cloud (given by --keypoints, else sampled:
    --num-keypoints N, default 1000)."""
    import numpy as np

    from ..errors import InputError
    from ..io import read_cloud, read_keypoints
    from ..ops.radii import scale_warning

    if keypoints is not None and num_keypoints is not None:
        _fail("give --keypoints or --num-keypoints, not both")
    try:  # the inputs are checked before torch and the model load: a bad file fails fast
        pc = read_cloud(cloud)
        kp = read_keypoints(keypoints) if keypoints is not None else None
    except InputError as exc:
        _fail_input(exc)
    from ..inference import DescribeStats
    from ..pipeline import describe_cloud

    options = _options(radius=_radius(radius), dist_factor=dist_factor, voxel_size=voxel_size, knn=knn,
                       sensor_origin=_origin(sensor_origin), batch_size=batch_size, device=device.value,
                       precision=precision.value, engine=engine.value, exact=exact, frame=frame and frame.value)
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
        f"(render {stats.render_s:.1f} s, network {stats.network_s:.1f} s; model {lm.model_id})",
        err=True,
    )
