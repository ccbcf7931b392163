"""``mvdesc register``: the rigid transform of one cloud onto another, printed as JSON; exit 3
when no registration was found."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import typer

from .common import (
    CANDIDATES_HELP,
    CHECKPOINT_HELP,
    ENGINE_HELP,
    ESTIMATOR_HELP,
    EXACT_HELP,
    EXIT_REGISTRATION_FAILED,
    FRAME_HELP,
    PRECISION_HELP,
    VOXEL_HELP,
    Candidates,
    Device,
    Engine,
    Estimator,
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


def register(
    source: Path = typer.Argument(..., help="Source cloud: moved into the target's frame."),
    target: Path = typer.Argument(..., help="Target cloud."),
    source_keypoints: Optional[Path] = typer.Option(None, "--source-keypoints"),
    target_keypoints: Optional[Path] = typer.Option(None, "--target-keypoints"),
    num_keypoints: Optional[int] = typer.Option(None, "--num-keypoints", min=1, help="Keypoints sampled per cloud without a keypoint file (default 1000)."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    seed: int = typer.Option(0, "--seed", min=0, help="RANSAC (and keypoint sampling) seed."),
    estimator: Estimator = typer.Option(Estimator.sc2, "--estimator", help=ESTIMATOR_HELP),
    candidates: Candidates = typer.Option(Candidates.both, "--candidates", help=CANDIDATES_HELP),
    verify: Optional[int] = typer.Option(None, "--verify", min=1, help=(
        "How many distinct estimator hypotheses are scored on the clouds (overlap, free space) before the best is "
        "refined (default: the library's); 1: the estimator's best alone.")),
    icp: bool = typer.Option(True, "--icp/--no-icp", help=(
        "Refine the estimator's transform with point-to-plane ICP on the clouds' canonical samples (default; kept only "
        "when it does not lower the fit); --no-icp: the estimator's transform, reported as found only if ICP would "
        "move it by at most 15 degrees / 30 cm.")),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the JSON result here."),
    save_aligned: Optional[Path] = typer.Option(None, "--save-aligned", help="Write SOURCE moved into TARGET's frame (PLY, with normals)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a top-down picture of the registered pair (PNG)."),
    distance: float = typer.Option(0.05, "--distance", help="Inlier distance of every fit and verdict, metres."),
    max_iterations: int = typer.Option(50_000, "--max-iterations", min=1),
    confidence: float = typer.Option(0.999, "--confidence"),
    device: Device = typer.Option(Device.cpu, "--device"),
    precision: Precision = typer.Option(Precision.auto, "--precision", help=PRECISION_HELP),
    engine: Engine = typer.Option(Engine.auto, "--engine", help=ENGINE_HELP),
    exact: bool = typer.Option(False, "--exact", help=EXACT_HELP),
    radius: Optional[str] = typer.Option(None, "--radius"),
    dist_factor: Optional[float] = typer.Option(None, "--dist-factor"),
    voxel_size: Optional[float] = typer.Option(None, "--voxel-size", help=VOXEL_HELP),
    sensor_origin: str = typer.Option("0,0,0", "--sensor-origin", help=(
        "Where each cloud's sensor was, in that cloud's frame, 'x,y,z' metres: normals face it, and the free-space "
        "check looks from it.")),
    free_space: bool = typer.Option(True, "--free-space-check/--no-free-space-check", help=(
        "Count a pose as found only if it puts at most 8 % of either cloud in space the other's sensor saw empty "
        "(default). Turn it off for clouds that are not in their sensor's frame (e.g. already in a world frame).")),
    frame: Optional[Frame] = typer.Option(None, "--frame", help=FRAME_HELP),
) -> None:
    """Register SOURCE onto TARGET; prints the rigid transform (source -> target) as JSON.

    Exit code 3 when no registration was found (too few matches, no consensus, too little evidence): one
    line on stderr says why, and the JSON (with "success": false) is still written."""
    from ..errors import InputError
    from ..io import read_cloud, read_keypoints

    try:  # the inputs are checked before torch and the model load: a bad file fails fast
        clouds = read_cloud(source), read_cloud(target)
        skp = read_keypoints(source_keypoints) if source_keypoints else None
        tkp = read_keypoints(target_keypoints) if target_keypoints else None
    except InputError as exc:
        _fail_input(exc)
    from ..inference import DescribeStats
    from ..pipeline import register_clouds
    from ..registration import RansacOptions, SuccessRule

    options = _options(radius=_radius(radius), dist_factor=dist_factor, voxel_size=voxel_size, device=device.value,
                       sensor_origin=_origin(sensor_origin), precision=precision.value, engine=engine.value, exact=exact,
                       frame=frame and frame.value)
    rule = SuccessRule() if free_space else SuccessRule(max_free_space=None)
    lm = _load_for(checkpoint, device.value)
    t0 = time.perf_counter()
    try:
        opts = RansacOptions(distance=distance, max_iterations=max_iterations, confidence=confidence, seed=seed,
                             estimator=estimator.value, candidates=candidates.value,
                             **({} if verify is None else {"verify": verify}))
        stats = DescribeStats()
        result, src, tgt = register_clouds(
            *clouds, lm, options, source_keypoints=skp, target_keypoints=tkp, num_keypoints=num_keypoints,
            ransac=opts, icp=icp, rule=rule, stats=stats,
        )
    except InputError as exc:
        _fail_input(exc)
    _warn(src.warnings + tgt.warnings)
    summary = result.summary()
    summary.update(
        {
            "source": str(source),
            "target": str(target),
            "num_source_keypoints": int(len(src.keypoints)),
            "num_target_keypoints": int(len(tgt.keypoints)),
            "model": lm.model_id,
            # what auto resolved to on this machine (int8 for the bundled default on AVX2 and up): results depend on it
            "network": {"engine": stats.extra.get("engine"), "precision": stats.extra.get("precision")},
            "timing_s": {"total": round(time.perf_counter() - t0, 3), "render": round(stats.render_s, 3),
                         "network": round(stats.network_s, 3),
                         **{stage: round(v, 3) for stage, v in result.timing_s.items()}},
        }
    )
    text = json.dumps(summary, indent=2)
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(text + "\n")
    typer.echo(text)
    if save_aligned is not None:
        _write_aligned(save_aligned, src.cloud, result.transformation)
        typer.echo(f"aligned source written to {save_aligned}", err=True)
    if plot is not None:
        from ..evaluation.report import plot_registration

        plot.parent.mkdir(parents=True, exist_ok=True)
        status = "registered" if result.success else f"NOT registered ({result.reason})"
        plot_registration(src.cloud.points, tgt.cloud.points, result.transformation, plot,
                          f"{source.name} -> {target.name}: {status}, {result.num_inliers} inliers")
        typer.echo(f"picture written to {plot}", err=True)
    if not result.success:
        _fail(f"{result.reason}: {result.message}", EXIT_REGISTRATION_FAILED)


def _write_aligned(path: Path, cloud, transformation) -> None:
    """``cloud`` (a PointCloud, metres) moved by the 4x4 ``transformation``, written as PLY."""
    import numpy as np

    from .._open3d import open3d

    o3d = open3d()

    rot, t = transformation[:3, :3], transformation[:3, 3]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points.astype(np.float64) @ rot.T + t))
    if cloud.normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(cloud.normals.astype(np.float64) @ rot.T)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_point_cloud(str(path), pcd):
        _fail(f"write_failed: could not write {path}")
