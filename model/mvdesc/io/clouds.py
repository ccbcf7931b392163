"""Reading point clouds: one reader for every entry point (CLI, library, evaluation, service
uploads), dispatching on the format.

The file is checked against its own header first (:mod:`.ply`, :mod:`.pcd`, :mod:`.text`),
because Open3D's readers return uninitialised values for truncated bodies, skip lines they
cannot parse and ignore data beyond the declared counts, so a truncated or lying file would
otherwise be read as a valid cloud.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._open3d import open3d
from ..errors import InputError
from ..pointcloud import CloudLike, PointCloud, check_normals, check_points
from .common import MALFORMED, READABLE_SUFFIXES, check_count
from .pcd import check_pcd
from .ply import check_ply, decode_ply_binary
from .text import check_text


def _suffix(name: str | None) -> str | None:
    s = Path(name).suffix.lower() if name else ""
    return s if s in READABLE_SUFFIXES else None


def sniff_format(data: bytes) -> str | None:
    """The cloud format of file contents (``".ply"``, ``".pcd"``, ``".pts"``, ``".xyz"``), or None."""
    if data.startswith(b"ply\n") or data.startswith(b"ply\r\n"):
        return ".ply"
    head = data[:4096]
    if head.startswith(b"# .PCD") or head.lstrip().startswith((b"VERSION", b"FIELDS")):
        return ".pcd"
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError:
        return None
    lines = [ln.split() for ln in text.splitlines()[:-1 if len(data) > len(head) else None]
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        return None
    try:
        [float(v) for ln in lines[:5] for v in ln]
    except ValueError:
        return None
    if len(lines[0]) == 1 and lines[0][0].isdigit() and len(lines) > 1 and len(lines[1]) >= 3:
        return ".pts"
    return ".xyz" if len(lines[0]) >= 3 else None


def _read(data: bytes, suffix: str, what: str, max_points: int | None, path: Path | None) -> PointCloud:
    """Check ``data`` (the file's bytes) against its format, then read it with Open3D (from
    ``path``, or from a temporary file). Every message names the cloud as ``what``."""
    if not data:
        raise InputError("cloud_empty", f"{what}: the file is empty")
    layout = None
    if suffix == ".ply":
        expected, warnings, layout = check_ply(data, what, max_points)
    elif suffix == ".pcd":
        expected, warnings = check_pcd(data, what, max_points)
    else:
        expected, warnings = check_text(data, what, suffix)
        check_count(expected, what, max_points)
    fast = decode_ply_binary(data, layout) if layout is not None else None
    if fast is not None:  # checked above: decode the bytes directly (no Open3D, no temporary file)
        points = check_points(fast[0], what)
        normals = None if fast[1] is None else check_normals(fast[1], len(points), what)
        return PointCloud(points, normals, "file" if normals is not None else None, tuple(warnings))
    o3d = open3d()
    tmp = None
    if path is None:
        fd, tmp = tempfile.mkstemp(suffix=suffix)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        path = Path(tmp)
    try:
        pcd = o3d.io.read_point_cloud(str(path), format=suffix[1:], remove_nan_points=False,
                                      remove_infinite_points=False)
    finally:
        if tmp is not None:
            os.unlink(tmp)
    if not pcd.has_points():
        raise InputError("cloud_unreadable", f"{what}: no points could be read (malformed file)")
    if len(pcd.points) != expected:
        raise InputError(MALFORMED[suffix], f"{what}: read {len(pcd.points)} points, the file declares {expected}")
    points = check_points(np.asarray(pcd.points), what)
    normals = None
    if pcd.has_normals():
        normals = check_normals(np.asarray(pcd.normals), len(points), what)
    return PointCloud(points, normals, "file" if normals is not None else None, tuple(warnings))


def read_cloud(path: str | Path, *, name: str | None = None, max_points: int | None = None) -> PointCloud:
    """Read a PLY (binary or ascii), PCD (ascii, binary, binary_compressed), XYZ/XYZN/XYZRGB or
    PTS file, chosen by suffix. The file is checked against its own header and format first
    (truncated bodies, counts that lie, non-numeric values, missing x/y/z: a ``*_malformed`` or
    ``ply_unsupported_properties`` error), then read with Open3D. Normals in the file are kept
    (normalised); NaN/inf coordinates and empty clouds are rejected. Warnings (ignored
    properties) are in ``.warnings``. ``name`` replaces the path in messages; ``max_points``
    rejects larger clouds (``too_many_points``) before they are read."""
    p = Path(path)
    what = name or str(p)
    if not p.is_file():
        raise InputError("cloud_not_found", f"{what}: no such file")
    suffix = _suffix(p.name)
    if suffix is None:
        raise InputError("cloud_bad_format", f"{what}: unsupported point cloud format {p.suffix!r} "
                                             f"(use {', '.join(READABLE_SUFFIXES)})")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError("cloud_unreadable", f"{what}: cannot read the file ({exc.strerror})") from None
    return _read(data, suffix, what, max_points, p)


def read_cloud_bytes(data: bytes, *, name: str = "cloud", filename: str | None = None,
                     max_points: int | None = None) -> PointCloud:
    """:func:`read_cloud` for a file's contents (an upload). The format comes from
    ``filename``'s suffix when it is a readable one, else from the contents (:func:`sniff_format`).
    Messages name the cloud ``name`` (e.g. the upload field), never a temporary path."""
    suffix = _suffix(filename)
    if suffix is None and data:
        suffix = sniff_format(data)
        if suffix is None:
            raise InputError("cloud_bad_format", f"{name}: unknown point cloud format (the contents are not PLY, PCD, "
                                                 f"XYZ or PTS); name the file with one of {', '.join(READABLE_SUFFIXES)}")
    return _read(data, suffix or ".ply", name, max_points, None)


def as_cloud(cloud: CloudLike, normals: np.ndarray | None = None) -> PointCloud:
    """A path, an (N, 3) array or a :class:`PointCloud` -> validated :class:`PointCloud`."""
    if isinstance(cloud, PointCloud):
        pc = replace(cloud, points=check_points(cloud.points))
        if pc.normals is not None:
            pc = replace(pc, normals=check_normals(pc.normals, len(pc), "cloud"))
    elif isinstance(cloud, (str, Path)):
        pc = read_cloud(cloud)
    else:
        pc = PointCloud(check_points(cloud))
    if normals is not None:
        pc = replace(pc, normals=check_normals(normals, len(pc), "cloud"), normals_source="given")
    return pc
