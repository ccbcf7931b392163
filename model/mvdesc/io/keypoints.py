"""Keypoint files: ``.txt`` (one 0-based index per line) or ``.npy`` (an integer array)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError


def read_keypoints(path: str | Path) -> np.ndarray:
    """Keypoint indices from ``.txt`` (one 0-based index per line) or ``.npy`` (int array)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("keypoints_not_found", f"{p}: no such file")
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as exc:
            raise InputError("keypoints_unreadable", f"{p}: not a readable .npy array ({exc})") from exc
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.reshape(-1)
        if arr.ndim != 1:
            raise InputError("keypoints_bad_shape", f"{p}: keypoints must be a 1-D index array, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise InputError("keypoints_bad_dtype", f"{p}: keypoints must be integers, got {arr.dtype}")
        return arr.astype(np.int64)
    values = []
    for lineno, line in enumerate(p.read_text().splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        try:
            values.append(int(s))
        except ValueError:
            raise InputError("keypoints_unreadable", f"{p}:{lineno}: {s!r} is not an integer index") from None
    return np.asarray(values, dtype=np.int64)
