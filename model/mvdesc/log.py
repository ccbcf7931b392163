"""Progress messages of long library runs (data preparation, evaluation): one line each on
stderr, flushed at once so that a watched or supervised run shows where it is."""

from __future__ import annotations

import sys


def log(message: str) -> None:
    """Print ``message`` as one line on stderr, flushed."""
    print(message, file=sys.stderr, flush=True)
