"""``mvdesc distill``: train a narrower student network to give a teacher checkpoint's descriptors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from .common import _fail, _fail_input

EXIT_INTERRUPTED = 130


def distill_cmd(
    data: Path = typer.Argument(..., help="Scenes in the 3DMatch layout: the training scenes' fragments are drawn, the validation scenes' pairs validate."),
    overrides: Optional[list[str]] = typer.Argument(None, help="Settings as key=value (DistillConfig: widths=[16,16,32,32,64,64], steps=3000, ...)."),
    teacher: Optional[Path] = typer.Option(None, "--teacher", help="The teacher: a checkpoint or a published weights folder (default: the bundled default)."),
    out: Path = typer.Option(..., "--out", help="Run folder: checkpoints/ (best.safetensors), metrics.jsonl, curves.png, cache/."),
) -> None:
    """Distil a teacher into a narrower student (its renderer and input, fewer CNN channels)."""
    from ..checkpoint import CheckpointError
    from ..errors import InputError
    from ..training.distill import DistillConfig, distill

    try:
        cfg = DistillConfig.from_overrides(overrides or [])
        summary = distill(data, out, cfg, teacher, say=lambda m: typer.echo(m, err=True))
    except InputError as exc:
        _fail_input(exc)
    except CheckpointError as exc:
        _fail(f"bad_checkpoint: {exc}")
    typer.echo(json.dumps(summary, indent=2))
    if summary["interrupted"]:
        raise typer.Exit(EXIT_INTERRUPTED)
