"""``mvdesc serve``: the HTTP service (:mod:`mvdesc_service`, the 'service' extra) under uvicorn."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import CHECKPOINT_HELP, _fail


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
    from ..checkpoint import NoCheckpoint, resolve_checkpoint

    settings = Settings(**overrides)
    try:
        settings.checkpoint = str(resolve_checkpoint(settings.checkpoint or None))
    except NoCheckpoint as exc:
        _fail(f"{exc.code}: {exc}")
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level=log_level)
