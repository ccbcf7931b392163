"""The point-cloud structure and its validation (no file I/O: see :mod:`mvdesc.io`).

Units: metres. Normals are unit vectors facing the sensor (the renderer puts every camera on
the normal's side).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class PointCloud:
    """``points``: (N, 3) float32 metres; ``normals``: (N, 3) float32 unit or None.

    ``normals_source``: ``"file"``, ``"given"`` (array passed in) or ``"estimated"``.
    ``warnings``: what reading the file noticed but did not refuse (e.g. ignored properties).
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    normals_source: str | None = None
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.points.shape[0])


# what every entry point accepts as a cloud: a file path, an (N, 3) array or a PointCloud
CloudLike = Union[str, Path, np.ndarray, PointCloud]


def check_points(points: np.ndarray, what: str = "cloud") -> np.ndarray:
    """Validate an (N, 3) array: finite, non-empty. Returns it as contiguous float32."""
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError("cloud_bad_shape", f"{what}: points must have shape (N, 3), got {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError("cloud_empty", f"{what}: the cloud has no points")
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError("cloud_bad_dtype", f"{what}: points must be numeric, got {arr.dtype}")
    finite = np.isfinite(arr)
    if not finite.all():  # the whole-array test first: a per-row reduction over 3 columns is slow
        bad = ~finite.all(axis=1)
        raise InputError(
            "cloud_nonfinite",
            f"{what}: {int(bad.sum())} of {arr.shape[0]} points have NaN or infinite coordinates "
            f"(first at index {int(np.argmax(bad))})",
        )
    return np.ascontiguousarray(arr, dtype=np.float32)


def check_normals(normals: np.ndarray, n_points: int, what: str) -> np.ndarray:
    """Validate (n_points, 3) normals (none zero or non-finite) and scale them to unit length.
    Returns (n_points, 3) float32."""
    nrm = np.asarray(normals, dtype=np.float64)
    if nrm.shape != (n_points, 3):
        raise InputError("normals_bad_shape", f"{what}: normals must have shape ({n_points}, 3), got {nrm.shape}")
    length = np.linalg.norm(nrm, axis=1)
    bad = ~np.isfinite(length) | (length < 1e-12)
    if bad.any():
        raise InputError(
            "normals_invalid",
            f"{what}: {int(bad.sum())} normals are zero or non-finite (first at index {int(np.argmax(bad))}); "
            "fix them or drop the normals so they are estimated",
        )
    return (nrm / length[:, None]).astype(np.float32)
