"""``mvdesc eval``: descriptors evaluated on the 3DMatch protocol (feature-match recall, inlier
ratio, registration recall, timing), as tables, JSON and plots."""

from __future__ import annotations

from enum import Enum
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
    Candidates,
    Device,
    Engine,
    Estimator,
    Frame,
    Precision,
    _fail,
    _load,
    _numbers,
    _options,
)


class Benchmark(str, Enum):
    threedmatch = "3DMatch"
    threedlomatch = "3DLoMatch"
    eth = "ETH"
    custom = "custom"


class Baseline(str, Enum):
    fpfh = "fpfh"
    lmvcnn = "lmvcnn"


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
    estimator: Estimator = typer.Option(Estimator.ransac, "--estimator", help="Registration estimator (the protocol's: ransac; sc2 as in mvdesc register)."),
    candidates: Candidates = typer.Option(Candidates.mutual, "--candidates", help="The estimator's correspondences (the protocol's: mutual)."),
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
    from ..evaluation import PROFILES, EvalConfig, evaluate
    from ..evaluation.methods import make_describers, needs_model
    from ..evaluation.plots import make_plots
    from ..evaluation.report import markdown

    variant = _variant(rotated, sparse, downsampled, moved_keypoints, seed)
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
                     estimator=estimator.value, candidates=candidates.value,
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


def _variant(rotated: bool, sparse: Optional[float], downsampled: Optional[float], moved_keypoints: bool, seed: int):
    """The :class:`~mvdesc.evaluation.Variant` the variant flags name (at most one of them), else exit 2."""
    from ..evaluation import Variant

    if sum((rotated, sparse is not None, downsampled is not None)) > 1:
        _fail("choose one variant: --rotated, --sparse or --downsampled")
    if sparse is not None and not 0 < sparse < 1:
        _fail("--sparse takes a share in (0, 1), e.g. 0.5 or 0.25")
    if downsampled is not None and not 0 < downsampled <= 1:
        _fail("--downsampled takes a voxel size in metres, e.g. 0.025")
    if moved_keypoints and downsampled is None:
        _fail("--moved-keypoints goes with --downsampled")
    if rotated:
        return Variant("rotated", seed=seed)
    if sparse is not None:
        return Variant("sparse", keep=sparse, seed=seed)
    if downsampled is not None:
        return Variant("voxel", voxel=downsampled, seed=seed, keypoints="moved" if moved_keypoints else "drawn")
    return Variant()
