"""``mvdesc`` command line: describe, register, import-weights, info, eval, fuse, synth, train, serve.

Results go to stdout (JSON) or files; progress and messages go to stderr.
"""

from __future__ import annotations

import json
import os
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from . import CHECKPOINT_ENV

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Learned multi-view descriptors for 3D point clouds.")

CHECKPOINT_HELP = (f"Checkpoint: an mvdesc .safetensors file, the published weights folder, or a bundled checkpoint's "
                   f"name (default: fast, any orientation; local-frame: 4 in-plane rotations, a little more accurate, "
                   f"twice the network's work; upright: for upright scans only) "
                   f"(default ${CHECKPOINT_ENV}, else the bundled default checkpoint when the package has one).")
EXIT_REGISTRATION_FAILED = 3


class Device(str, Enum):
    cpu = "cpu"
    cuda = "cuda"


class Precision(str, Enum):
    auto = "auto"
    fp32 = "fp32"
    bf16 = "bf16"


class Engine(str, Enum):
    auto = "auto"
    torch = "torch"
    openvino = "openvino"


class Frame(str, Enum):
    up = "up"
    local = "local"


FRAME_HELP = ("Keypoint frame (default: the one the model was trained in): up (the checkpoint's up vector, the cloud's "
              "-y axis: for upright scans) or local (each keypoint's own tangent axis within 0.3 m: the same descriptor "
              "however the cloud is turned, for scans that are not upright).")
PRECISION_HELP = "Network precision (auto: fp32; bf16 is about 3x faster on the OpenVINO engine, slightly less faithful)."
ENGINE_HELP = "Network engine (auto: OpenVINO on CPU when installed, else torch; torch on CUDA)."
EXACT_HELP = "Reference path: the cloud as given (no sampling), whole-cloud normals and rendering, torch fp32 (slower; for checking)."
VOXEL_HELP = ("Canonical input sampling in metres: the cloud is drawn as the centroids of its points per voxel "
              "(default: the model's, from its checkpoint; 0: the cloud as given). Keypoints stay indices into CLOUD.")


def _fail(message: str, code: int = 2) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def _warn(warnings: list[str]) -> None:
    for w in warnings:
        typer.echo(f"warning: {w}", err=True)


def _load(checkpoint: Optional[Path], device: str):
    """Load the model (--checkpoint, else $MVDESC_CHECKPOINT, else the bundled default) onto
    ``device``; every failure is one ``error: <code>: <message>`` line and exit 2."""
    from .checkpoint import CheckpointError, load_model
    from .errors import InputError

    try:
        return load_model(checkpoint, device=device)
    except CheckpointError as exc:
        _fail(f"{exc.code}: {exc}")
    except InputError as exc:  # device_unavailable: CUDA asked of a CPU-only torch or machine
        _fail(f"{exc.code}: {exc.message}")


def _load_file(checkpoint: Optional[Path]):
    """The checkpoint read without torch (:func:`~mvdesc.model_file.read_model_file`: describe
    then imports torch only if it must), or, for what that reader does not take (the published
    weights' folder), the torch model (:func:`_load`); failures as :func:`_load`'s."""
    from .model_file import CheckpointError, read_model_file, resolve_checkpoint

    try:
        path = resolve_checkpoint(checkpoint)
        if path.is_dir():
            return _load(checkpoint, "cpu")
        return read_model_file(path)
    except CheckpointError as exc:
        _fail(f"{exc.code}: {exc}")


def _options(**kwargs):
    """A checked :class:`~mvdesc.inference.DescribeOptions`; a bad value is one error line and exit 2."""
    from .errors import InputError
    from .inference import DescribeOptions

    try:
        return DescribeOptions(**kwargs)
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")


def _radius(value: Optional[str]):
    from .errors import InputError
    from .inference import parse_radius

    try:
        return parse_radius(value, "--radius")
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")


def _origin(value: str) -> tuple[float, float, float]:
    from .errors import InputError
    from .inference import parse_origin

    try:
        return parse_origin(value, "--sensor-origin")
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")


@app.command()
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

    from .errors import InputError
    from .io import read_cloud, read_keypoints
    from .ops.radii import scale_warning

    if keypoints is not None and num_keypoints is not None:
        _fail("give --keypoints or --num-keypoints, not both")
    try:  # the inputs are checked before torch and the model load: a bad file fails fast
        pc = read_cloud(cloud)
        kp = read_keypoints(keypoints) if keypoints is not None else None
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    from .inference import DescribeStats
    from .pipeline import describe_cloud

    options = _options(radius=_radius(radius), dist_factor=dist_factor, voxel_size=voxel_size, knn=knn,
                       sensor_origin=_origin(sensor_origin), batch_size=batch_size, device=device.value,
                       precision=precision.value, engine=engine.value, exact=exact, frame=frame and frame.value)
    # on the CPU the checkpoint is read without torch: the default path then needs none
    lm = _load_file(checkpoint) if device.value == "cpu" else _load(checkpoint, device.value)
    try:
        stats = DescribeStats()
        t0 = time.perf_counter()
        desc, prep = describe_cloud(pc, lm, options, keypoints=kp, num_keypoints=num_keypoints, seed=seed, stats=stats)
        # numpy where describe drew in numpy: the same check without numba's set-up
        scale = scale_warning(prep.cloud.points, compiled=stats.extra.get("renderer") != "numpy")
        _warn(prep.warnings + ([f"{cloud}: {scale}"] if scale else []))
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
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


@app.command()
def register(
    source: Path = typer.Argument(..., help="Source cloud: moved into the target's frame."),
    target: Path = typer.Argument(..., help="Target cloud."),
    source_keypoints: Optional[Path] = typer.Option(None, "--source-keypoints"),
    target_keypoints: Optional[Path] = typer.Option(None, "--target-keypoints"),
    num_keypoints: Optional[int] = typer.Option(None, "--num-keypoints", min=1, help="Keypoints sampled per cloud without a keypoint file (default 1000)."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    seed: int = typer.Option(0, "--seed", min=0, help="RANSAC (and keypoint sampling) seed."),
    icp: bool = typer.Option(True, "--icp/--no-icp", help=(
        "Refine RANSAC's transform with point-to-plane ICP on the clouds' canonical samples (default; kept only when "
        "it does not lower the fit); --no-icp: RANSAC's transform, reported as found only if ICP would move it by at "
        "most 15 degrees / 30 cm.")),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the JSON result here."),
    save_aligned: Optional[Path] = typer.Option(None, "--save-aligned", help="Write SOURCE moved into TARGET's frame (PLY, with normals)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a top-down picture of the registered pair (PNG)."),
    distance: float = typer.Option(0.05, "--distance", help="RANSAC inlier distance, metres."),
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

    Exit code 3 when no registration was found (too few matches, no RANSAC consensus): one
    line on stderr says why, and the JSON (with "success": false) is still written."""
    from .errors import InputError
    from .io import read_cloud, read_keypoints

    try:  # the inputs are checked before torch and the model load: a bad file fails fast
        clouds = read_cloud(source), read_cloud(target)
        skp = read_keypoints(source_keypoints) if source_keypoints else None
        tkp = read_keypoints(target_keypoints) if target_keypoints else None
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    from .inference import DescribeStats
    from .pipeline import register_clouds
    from .registration import RansacOptions, SuccessRule

    options = _options(radius=_radius(radius), dist_factor=dist_factor, voxel_size=voxel_size, device=device.value,
                       sensor_origin=_origin(sensor_origin), precision=precision.value, engine=engine.value, exact=exact,
                       frame=frame and frame.value)
    rule = SuccessRule() if free_space else SuccessRule(max_free_space=None)
    lm = _load_file(checkpoint) if device.value == "cpu" else _load(checkpoint, device.value)  # as describe
    t0 = time.perf_counter()
    try:
        opts = RansacOptions(distance=distance, max_iterations=max_iterations, confidence=confidence, seed=seed)
        stats = DescribeStats()
        result, src, tgt = register_clouds(
            *clouds, lm, options, source_keypoints=skp, target_keypoints=tkp, num_keypoints=num_keypoints,
            ransac=opts, icp=icp, rule=rule, stats=stats,
        )
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    _warn(src.warnings + tgt.warnings)
    summary = result.summary()
    summary.update(
        {
            "source": str(source),
            "target": str(target),
            "num_source_keypoints": int(len(src.keypoints)),
            "num_target_keypoints": int(len(tgt.keypoints)),
            "model": lm.model_id,
            "timing_s": {"total": round(time.perf_counter() - t0, 3), "render": round(stats.render_s, 3),
                         "network": round(stats.network_s, 3)},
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
        from .evaluation.report import plot_registration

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
    import open3d as o3d

    rot, t = transformation[:3, :3], transformation[:3, 3]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points.astype(np.float64) @ rot.T + t))
    if cloud.normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(cloud.normals.astype(np.float64) @ rot.T)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_point_cloud(str(path), pcd):
        _fail(f"write_failed: could not write {path}")


@app.command("import-weights")
def import_weights(
    folder: Path = typer.Argument(..., help="Folder with net_{renderer,cnn,pool,embed}_<epoch>.pth (published MVDesc)."),
    out: Path = typer.Argument(..., help="Output checkpoint (.safetensors)."),
) -> None:
    """Convert the published MVDesc weights into one mvdesc checkpoint file."""
    from .checkpoint import CheckpointError, import_published, save_checkpoint

    try:
        model, meta = import_published(folder)
    except CheckpointError as exc:
        _fail(str(exc))
    digest = save_checkpoint(model, out, meta)
    typer.echo(json.dumps({"checkpoint": str(out), "sha256": digest}))


@app.command()
def info(checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP)) -> None:
    """Print a checkpoint's id, config, viewpoints and metadata as JSON."""
    lm = _load(checkpoint, "cpu")
    rho, phi, theta = (t.detach().tolist() for t in lm.model.renderer.clamped_viewpoints())
    typer.echo(json.dumps({
        "model": lm.model_id, "sha256": lm.sha256, "path": lm.path, "config": lm.model.cfg.to_dict(),
        "viewpoints": {"rho": rho, "phi": phi, "theta": theta, "up": lm.model.renderer.up.detach().tolist()},
        "meta": lm.meta,
    }, indent=2))


class Benchmark(str, Enum):
    threedmatch = "3DMatch"
    threedlomatch = "3DLoMatch"
    eth = "ETH"
    custom = "custom"


class Baseline(str, Enum):
    fpfh = "fpfh"
    lmvcnn = "lmvcnn"


@app.command("eval")
def evaluate_cmd(
    root: Path = typer.Argument(..., help="Folder of scenes (or one scene) with cloud_bin_<k>.ply and gt.log."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    no_model: bool = typer.Option(False, "--no-model", help="Evaluate only the --baseline methods, not a checkpoint of ours."),
    benchmark: Benchmark = typer.Option(Benchmark.custom, "--benchmark", help="Sets radius / distance factor (ETH: 0.1 m, x3)."),
    keypoints: Optional[int] = typer.Option(None, "--keypoints", min=1, help="First N of each keypoint file, or N sampled (default 5000)."),
    rotated: bool = typer.Option(False, "--rotated", help="Rotated variant: every fragment gets its own random rotation."),
    sparse: Optional[float] = typer.Option(None, "--sparse", help="Sparse variant: keep this share (0.5 or 0.25) of the non-keypoints."),
    downsampled: Optional[float] = typer.Option(None, "--downsampled", help=(
        "Voxel variant: fragments downsampled on this grid (metres; 0.025 is the input FCGF, Predator and "
        "GeoTransformer are evaluated on), keypoints drawn from the downsampled clouds.")),
    frame: Optional[Frame] = typer.Option(None, "--frame", help=FRAME_HELP),
    moved_keypoints: bool = typer.Option(False, "--moved-keypoints", help=(
        "With --downsampled: describe the full-resolution run's keypoints, each moved to the downsampled point "
        "of its cell (a cell asked for twice once), so the two runs compare at the same places.")),
    baseline: list[Baseline] = typer.Option([], "--baseline", help="Also evaluate fpfh and/or lmvcnn on the same keypoints."),
    out: Path = typer.Option(Path("out/eval"), "--out", help="Results, tables, plots and the descriptor cache."),
    ransac_iterations: int = typer.Option(50_000, "--ransac-iterations", min=1, help="Paper: 55000 (tau2=0.05) / 860 (0.2)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of RANSAC, keypoint sampling and the variants."),
    gt_root: Optional[Path] = typer.Option(None, "--gt-root", help="Where gt.log/gt.info live when not beside the fragments."),
    scenes: Optional[str] = typer.Option(None, "--scenes", help="Comma-separated scene names (default: all)."),
    precision: Precision = typer.Option(Precision.auto, "--precision", help=PRECISION_HELP),
    engine: Engine = typer.Option(Engine.auto, "--engine", help=ENGINE_HELP),
    exact: bool = typer.Option(False, "--exact", help=EXACT_HELP),
    voxel_size: Optional[float] = typer.Option(None, "--voxel-size", help=VOXEL_HELP),
    device: Device = typer.Option(Device.cpu, "--device"),
    no_plots: bool = typer.Option(False, "--no-plots"),
    sample_sizes: Optional[str] = typer.Option(
        None, "--sample-sizes", help="Also evaluate the first n keypoints for each n, e.g. 250,500,1000,2500 (descriptors computed once)."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Descriptor cache root (default --out); share it between benchmarks."),
    jobs: int = typer.Option(1, "--jobs", min=1, help="Worker processes for matching and RANSAC (results do not depend on it)."),
) -> None:
    """Evaluate descriptors on the 3DMatch protocol: FMR, inlier ratio, registration recall, timing.

    The model evaluated is --checkpoint, else $MVDESC_CHECKPOINT, else the bundled default, beside
    any --baseline; --no-model evaluates the baselines alone."""
    from .evaluation import PROFILES, EvalConfig, Variant, evaluate
    from .evaluation.methods import make_describers, needs_model
    from .evaluation.plots import make_plots
    from .evaluation.report import markdown

    if sum((rotated, sparse is not None, downsampled is not None)) > 1:
        _fail("choose one variant: --rotated, --sparse or --downsampled")
    if sparse is not None and not 0 < sparse < 1:
        _fail("--sparse takes a share in (0, 1), e.g. 0.5 or 0.25")
    if downsampled is not None and not 0 < downsampled <= 1:
        _fail("--downsampled takes a voxel size in metres, e.g. 0.025")
    if moved_keypoints and downsampled is None:
        _fail("--moved-keypoints goes with --downsampled")
    if rotated:
        variant = Variant("rotated", seed=seed)
    elif sparse is not None:
        variant = Variant("sparse", keep=sparse, seed=seed)
    elif downsampled is not None:
        variant = Variant("voxel", voxel=downsampled, seed=seed, keypoints="moved" if moved_keypoints else "drawn")
    else:
        variant = Variant()
    profile = PROFILES[benchmark.value]
    options = _options(radius=profile.radius, dist_factor=profile.dist_factor, voxel_size=voxel_size,
                       precision=precision.value, device=device.value, engine=engine.value, exact=exact,
                       frame=frame and frame.value)
    baselines = [b.value for b in baseline]
    if no_model and checkpoint is not None:
        _fail("give --checkpoint or --no-model, not both")
    if no_model and not baselines:
        _fail("nothing to evaluate: --no-model needs --baseline fpfh and/or --baseline lmvcnn")
    lm = _load(checkpoint, device.value) if needs_model(baselines, with_model=not no_model) else None
    describers = make_describers(lm, baselines, options, profile, with_model=not no_model)
    if no_model:
        typer.echo("model: none (--no-model)" + (f"; the LMVCNN rule uses the CNN of {lm.model_id} ({lm.path})" if lm else ""),
                   err=True)
    else:
        typer.echo(f"model: {lm.model_id} ({lm.path})", err=True)
    cfg = EvalConfig(benchmark=benchmark.value, keypoints=keypoints, variant=variant, ransac_iterations=ransac_iterations,
                     ransac_seed=seed, keypoint_seed=seed, gt_root=str(gt_root) if gt_root else None,
                     scenes=scenes.split(",") if scenes else None,
                     sample_sizes=[int(n) for n in _numbers(sample_sizes, len(sample_sizes.split(",")), "--sample-sizes", int)]
                     if sample_sizes else None, cache_dir=str(cache_dir) if cache_dir else None, jobs=jobs)
    if cfg.sample_sizes and (min(cfg.sample_sizes) < 1 or (keypoints and max(cfg.sample_sizes) > keypoints)):
        _fail("--sample-sizes must be between 1 and --keypoints")
    try:
        results = evaluate(root, describers, cfg, out)
    except FileNotFoundError as exc:
        _fail(str(exc))
    table = markdown(results)
    (out / "results.md").write_text(table)
    if not no_plots:
        for p in make_plots(results, root, describers, cfg, out):
            typer.echo(f"wrote {p}", err=True)
    typer.echo(table)
    typer.echo(f"wrote {out / 'results.json'} and {out / 'results.md'}", err=True)


@app.command("train")
def train_cmd(
    data: Path = typer.Argument(..., help="Training data: scenes in the 3DMatch layout (cloud_bin_<k>.ply + gt.log or cloud_bin_<k>.info.txt)."),
    overrides: Optional[list[str]] = typer.Argument(None, help="Settings as key=value (dotted for the model: model.net.fusion=max)."),
    out: Path = typer.Option(..., "--out", help="Run folder: checkpoints/, state.safetensors, metrics.jsonl, plots, cache/."),
    config: Optional[Path] = typer.Option(None, "--config", help="Config file (.toml, .json, .yaml); configs/ holds the paper's ablations."),
    init: Optional[Path] = typer.Option(None, "--init", help="Start from this checkpoint (ours, or a published weights folder): fine-tuning."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run saved in --out (exactly where it stopped)."),
) -> None:
    """Train (or fine-tune) a model; interrupting it (Ctrl-C, SIGTERM) saves a resumable state."""
    from .checkpoint import CheckpointError
    from .errors import InputError
    from .training.config import given_keys
    from .training.loop import run_config, train

    if resume and init is not None:
        _fail("--resume continues the saved run: drop --init")
    try:
        cfg = run_config(out, config, overrides or [], resume=resume)
        # with --init, what the user wrote applies even where it is the default (model.frame=up on a
        # local-frame checkpoint); the rest of the model is the checkpoint's
        summary = train(data, out, cfg, init=init, resume=resume, given=given_keys(config, overrides))
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    except CheckpointError as exc:
        _fail(f"bad_checkpoint: {exc}")
    typer.echo(json.dumps({k: summary[k] for k in ("step", "total_steps", "interrupted", "elapsed_s", "train_loss_recent",
                                                   "validation", "checkpoint")}, indent=2))
    code = 0
    if summary["interrupted"]:
        typer.echo(f"interrupted at step {summary['step']}: state saved; continue with "
                   f"mvdesc train {data} --out {out} --resume", err=True)
        code = 130
    if summary["processes"] > 1:
        # Several processes: leave without the interpreter's finalization. torch keeps references
        # to the gloo process group past destroy_process_group, so its worker threads outlive it,
        # and one of them freeing a tensor while the interpreter shuts down aborts the process
        # (SIGABRT, "terminate called without an active exception") after a finished run: 4 of
        # about 87 two-process runs. Everything is written by now (atomic writes, logs closed).
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code:
        raise typer.Exit(code)


class Bounds(str, Enum):
    tight = "tight"
    full = "full"


@app.command()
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

    from .errors import InputError
    from .fusion import FusionParams
    from .synth import DepthCamera, SynthConfig, generate

    if not 0.05 <= scale <= 2.0:
        _fail("bad_parameter: --image-scale must be in [0.05, 2]")
    try:
        params = FusionParams.for_voxel(voxel_size, truncation)
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    cfg = SynthConfig(scenes=scenes, seed=seed, fragments_per_scene=fragments_per_scene, frames_per_fragment=frames_per_fragment,
                      min_overlap=min_overlap, bounds=bounds.value, first_scene=first_scene, device=device.value,
                      kinds=tuple(k.strip() for k in kinds.split(",") if k.strip()) if kinds else ())
    t0 = time.perf_counter()
    try:
        summaries = generate(out, cfg, DepthCamera().scaled(scale), params, log=lambda m: typer.echo(m, err=True))
    except InputError as exc:
        _fail(f"{exc.code}: {exc.message}")
    secs = time.perf_counter() - t0
    n_frag = sum(f["written"] for s in summaries for f in s["fragments"])
    typer.echo(json.dumps({
        "out": str(out), "scenes": [s["scene"] for s in summaries], "fragments": n_frag,
        "pairs": sum(s["pairs"] for s in summaries),
        "mean_points": round(float(np.mean([f["points"] for s in summaries for f in s["fragments"]])), 1),
        "seconds": round(secs, 1), "fragments_per_hour": round(3600 * n_frag / secs, 1),
    }, indent=2))


def _numbers(value: str, count: int, what: str, cast=float) -> tuple:
    try:
        vals = tuple(cast(v) for v in value.split(","))
    except ValueError:
        vals = ()
    if len(vals) != count:
        _fail(f"{what} must be {count} comma-separated numbers, got {value!r}")
    return vals


def _fragment_list(value: Optional[str]) -> Optional[list[int]]:
    """'4,5' or '0-5' or '0-3,7' -> [indices] (:func:`mvdesc.threedmatch.parse_fragments`)."""
    from .threedmatch import parse_fragments

    if value is None:
        return None
    try:
        out = parse_fragments(value)
    except ValueError:
        _fail(f"--fragments takes numbers and ranges like '4,5' or '0-18', got {value!r}")
    if not out or min(out) < 0:
        _fail(f"--fragments takes non-negative numbers, got {value!r}")
    return out


@app.command()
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

    from .errors import InputError
    from .fusion import FusionParams, fuse_scene
    from .io.rgbd import plan_fragments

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
        _fail(f"{exc.code}: {exc.message}")
    summary = {"out": str(out_dir), "fragments": report, "total_s": round(time.perf_counter() - t0, 1)}
    typer.echo(json.dumps(summary, indent=2))


@app.command()
def serve(
    host: Optional[str] = typer.Option(None, "--host", help="Bind address (default $MVDESC_HOST or 127.0.0.1)."),
    port: Optional[int] = typer.Option(None, "--port", help="Port (default $MVDESC_PORT or 8000)."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Inference threads (default $MVDESC_WORKERS or 1)."),
    log_level: str = typer.Option("info", "--log-level"),
) -> None:
    """Run the HTTP service (needs the 'service' extra: pip install 'mvdesc\\[service]')."""
    try:
        import uvicorn

        from mvdesc_service import Settings, create_app
    except ImportError as exc:
        _fail(f"the service needs its extra dependencies (pip install 'mvdesc[service]'): {exc}")
    overrides = {k: v for k, v in {"host": host, "port": port, "workers": workers,
                                   "checkpoint": str(checkpoint) if checkpoint else None}.items() if v is not None}
    from .checkpoint import NoCheckpoint, resolve_checkpoint

    settings = Settings(**overrides)
    try:
        settings.checkpoint = str(resolve_checkpoint(settings.checkpoint or None))
    except NoCheckpoint as exc:
        _fail(f"{exc.code}: {exc}")
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level=log_level)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
