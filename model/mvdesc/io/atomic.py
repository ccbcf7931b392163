"""The one way files are written where a reader or a rerun must never see half a file: to a
temporary name beside the target, flushed to disk, then renamed into place (``os.replace`` is
atomic on one file system). An interrupted write leaves the previous file, or none.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Callable

import numpy as np


def temporary_name(path: Path) -> Path:
    """A hidden name beside ``path``, unique to this process and call, ending in ``path``'s
    suffix (``np.save`` / ``np.savez`` append theirs to names that lack it)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")


def atomic_write(path: str | Path, write: Callable[[Path], object], *, mode: int | None = None) -> Path:
    """Call ``write(tmp)`` to write a temporary file beside ``path``, sync it, set its
    permission bits to ``mode`` (default: what the umask gives a new file), and rename it to
    ``path``. The temporary file is removed when anything fails. Returns ``path``."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:  # whatever wrote it, its bytes are on disk before the rename
            os.fsync(f.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_bytes(path: str | Path, data: bytes, *, mode: int | None = None) -> Path:
    """``data`` written to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data), mode=mode)


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """``text`` written to ``path`` atomically."""
    return write_bytes(path, text.encode(encoding))


def save_npy(path: str | Path, array: np.ndarray) -> Path:
    """``np.save(path, array)`` atomically (no pickle needed to read it back)."""
    return atomic_write(path, lambda tmp: np.save(tmp, array))


def save_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    """``np.savez(path, **arrays)`` atomically."""
    return atomic_write(path, lambda tmp: np.savez(tmp, **arrays))
