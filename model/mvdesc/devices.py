"""Which torch device a request may use (the one device check, made before any model or tensor
is moved), and what the host is."""

from __future__ import annotations

import os
import platform

import torch

from .errors import InputError

DEVICES = ("cpu", "cuda")


def resolve_device(device: str | torch.device) -> torch.device:
    """``"cpu"``/``"cuda"``/``torch.device`` -> torch.device; InputError ``bad_parameter`` for
    another kind, ``device_unavailable`` for CUDA on a machine (or torch build) without it."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        dev = None
    if dev is None or dev.type not in DEVICES:
        raise InputError("bad_parameter", f"device must be one of {DEVICES}, got {device!r}")
    if dev.type == "cuda" and not torch.cuda.is_available():
        why = "this torch build has no CUDA support" if torch.version.cuda is None else "no CUDA GPU is visible"
        raise InputError("device_unavailable", f"device 'cuda' was requested but {why}; use the cpu device")
    return dev


def host_info() -> dict:
    """The host a run or measurement used: platform, machine type, CPU count, torch's threads
    and version (training checkpoints and the benchmark scripts record it)."""
    return {"platform": platform.platform(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(), "torch": torch.__version__}
