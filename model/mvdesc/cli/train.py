"""``mvdesc train``: train or fine-tune a model; an interrupted run saves a state it resumes from."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Optional

import typer

from .common import _fail, _fail_input

EXIT_INTERRUPTED = 130


def train_cmd(
    data: Path = typer.Argument(..., help="Training data: scenes in the 3DMatch layout (cloud_bin_<k>.ply + gt.log or cloud_bin_<k>.info.txt)."),
    overrides: Optional[list[str]] = typer.Argument(None, help="Settings as key=value (dotted for the model: model.net.fusion=max)."),
    out: Path = typer.Option(..., "--out", help="Run folder: checkpoints/, state.safetensors, metrics.jsonl, plots, cache/."),
    config: Optional[Path] = typer.Option(None, "--config", help="Config file (.toml, .json, .yaml); configs/ holds the paper's ablations."),
    init: Optional[Path] = typer.Option(None, "--init", help="Start from this checkpoint (ours, or a published weights folder): fine-tuning."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run saved in --out (exactly where it stopped)."),
) -> None:
    """Train (or fine-tune) a model; interrupting it (Ctrl-C, SIGTERM) saves a resumable state."""
    from ..checkpoint import CheckpointError
    from ..errors import InputError
    from ..training.config import given_keys
    from ..training.loop import run_config, train

    if resume and init is not None:
        _fail("--resume continues the saved run: drop --init")
    try:
        cfg = run_config(out, config, overrides or [], resume=resume)
        # with --init, what the user wrote applies even where it is the default (model.frame=up on a
        # local-frame checkpoint); the rest of the model is the checkpoint's
        summary = train(data, out, cfg, init=init, resume=resume, given=given_keys(config, overrides))
    except InputError as exc:
        _fail_input(exc)
    except CheckpointError as exc:
        _fail(f"bad_checkpoint: {exc}")
    typer.echo(json.dumps({k: summary[k] for k in ("step", "total_steps", "interrupted", "elapsed_s", "train_loss_recent",
                                                   "validation", "checkpoint")}, indent=2))
    code = 0
    if summary["interrupted"]:
        typer.echo(f"interrupted at step {summary['step']}: state saved; continue with "
                   f"mvdesc train {data} --out {out} --resume", err=True)
        code = EXIT_INTERRUPTED
    if summary["processes"] > 1:
        # Several processes: leave without the interpreter's finalization. torch keeps references
        # to the gloo process group past destroy_process_group, so its worker threads outlive it,
        # and one of them freeing a tensor while the interpreter shuts down can abort the process
        # (SIGABRT, "terminate called without an active exception") after a finished run.
        # Everything is written by now (atomic writes, logs closed).
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code:
        raise typer.Exit(code)
