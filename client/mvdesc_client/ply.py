"""Encoding clouds for upload: a path, PLY bytes, or an (N, 3) array (written as binary PLY)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Union

import numpy as np

CloudInput = Union[str, os.PathLike, bytes, np.ndarray]


def array_to_ply(points: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    """(N, 3) points (and optional (N, 3) normals) -> binary little-endian float32 PLY bytes."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    cols = [pts.astype("<f4")]
    props = ["x", "y", "z"]
    if normals is not None:
        nrm = np.asarray(normals)
        if nrm.shape != pts.shape:
            raise ValueError(f"normals must have shape {pts.shape}, got {nrm.shape}")
        cols.append(nrm.astype("<f4"))
        props += ["nx", "ny", "nz"]
    header = "ply\nformat binary_little_endian 1.0\ncomment written by mvdesc_client\n"
    header += f"element vertex {len(pts)}\n" + "".join(f"property float {p}\n" for p in props) + "end_header\n"
    return header.encode("ascii") + np.ascontiguousarray(np.hstack(cols), dtype="<f4").tobytes()


def encode_cloud(cloud: CloudInput, normals: np.ndarray | None = None) -> tuple[str, bytes]:
    """-> (file name, PLY bytes) for a multipart upload."""
    if isinstance(cloud, np.ndarray):
        return "cloud.ply", array_to_ply(cloud, normals)
    if normals is not None:
        raise ValueError("normals can only be given with an array cloud")
    if isinstance(cloud, (bytes, bytearray, memoryview)):
        return "cloud.ply", bytes(cloud)
    path = Path(cloud)
    return path.name, path.read_bytes()
