"""A training run's bookkeeping beside the loop: its metrics log (``metrics.jsonl``, and
TensorBoard when installed) and its stop request (SIGINT/SIGTERM)."""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path

from .plots import read_metrics

METRICS_FILE = "metrics.jsonl"


class StopRequest:
    """Set by SIGINT/SIGTERM (installed only in the main thread); restored on close."""

    def __init__(self):
        self.requested = False
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):  # noqa: ARG002
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = True

    def close(self):
        for sig, old in self._old.items():
            signal.signal(sig, old)


class RunLog:
    """Metrics as JSON lines (``metrics.jsonl``) and TensorBoard scalars when it is installed."""

    def __init__(self, out: Path, enabled: bool, tensorboard: bool, resume_step: int | None):
        self.path = out / METRICS_FILE
        self.enabled = enabled
        self.writer = None
        if not enabled:
            return
        if resume_step is not None and self.path.is_file():  # drop rows written after the saved state
            rows = [r for r in read_metrics(self.path) if r.get("step", 0) <= resume_step]
            self.path.write_text("".join(json.dumps(r) + "\n" for r in rows))
        elif resume_step is None and self.path.exists():
            self.path.unlink()
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(out / "tensorboard"))
            except ImportError:
                self.writer = None

    def write(self, row: dict) -> None:
        if not self.enabled:
            return
        with open(self.path, "a") as f:
            f.write(json.dumps(row) + "\n")
        if self.writer is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("step", "epoch"):
                    self.writer.add_scalar(f"{row.get('kind', 'train')}/{k}", v, row["step"])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
