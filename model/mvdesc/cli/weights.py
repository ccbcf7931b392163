"""``mvdesc import-weights`` (the published weights as one checkpoint file) and ``mvdesc info``
(what a checkpoint holds)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from .common import CHECKPOINT_HELP, _fail, _load


def import_weights(
    folder: Path = typer.Argument(..., help="Folder with net_{renderer,cnn,pool,embed}_<epoch>.pth (published MVDesc)."),
    out: Path = typer.Argument(..., help="Output checkpoint (.safetensors)."),
) -> None:
    """Convert the published MVDesc weights into one mvdesc checkpoint file."""
    from ..checkpoint import CheckpointError, import_published, save_checkpoint

    try:
        model, meta = import_published(folder)
    except CheckpointError as exc:
        _fail(str(exc))
    digest = save_checkpoint(model, out, meta)
    typer.echo(json.dumps({"checkpoint": str(out), "sha256": digest}))


def info(checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help=CHECKPOINT_HELP)) -> None:
    """Print a checkpoint's id, config, viewpoints and metadata as JSON."""
    lm = _load(checkpoint, "cpu")
    rho, phi, theta = (t.detach().tolist() for t in lm.model.renderer.clamped_viewpoints())
    typer.echo(json.dumps({
        "model": lm.model_id, "sha256": lm.sha256, "path": lm.path, "config": lm.model.cfg.to_dict(),
        "viewpoints": {"rho": rho, "phi": phi, "theta": theta, "up": lm.model.renderer.up.detach().tolist()},
        "meta": lm.meta,
    }, indent=2))
