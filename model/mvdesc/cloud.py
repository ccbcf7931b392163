"""Point clouds in: reading, validation, normals, point radii, keypoints.

Units: metres. Normals are unit vectors facing the sensor (the renderer puts every camera on
the normal's side). Keypoints are 0-based indices into the cloud's points.
"""

from __future__ import annotations

import os
import struct
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Union

import numpy as np

DEFAULT_KNN = 30
RADIUS_NEIGHBOURHOOD = 0.075  # metres, for per-point radii (published preprocessing)
READABLE_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")


class InputError(ValueError):
    """Bad user input. ``code`` is a stable machine-readable reason."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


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


CloudLike = Union[str, Path, np.ndarray, PointCloud]


def _o3d():
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def check_points(points: np.ndarray, what: str = "cloud") -> np.ndarray:
    """Validate an (N, 3) array: finite, non-empty. Returns it as contiguous float32."""
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError("cloud_bad_shape", f"{what}: points must have shape (N, 3), got {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError("cloud_empty", f"{what}: the cloud has no points")
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError("cloud_bad_dtype", f"{what}: points must be numeric, got {arr.dtype}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InputError(
            "cloud_nonfinite",
            f"{what}: {int(bad.sum())} of {arr.shape[0]} points have NaN or infinite coordinates "
            f"(first at index {int(np.argmax(bad))})",
        )
    return np.ascontiguousarray(arr, dtype=np.float32)


def _unit_normals(normals: np.ndarray, n_points: int, what: str) -> np.ndarray:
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


# ---------------------------------------------------------------------------------------------
# Reading files. One reader for every entry point (CLI, library, evaluation, service uploads):
# the file is checked against its own header first, because Open3D's readers return
# uninitialised values for truncated bodies, skip lines they cannot parse and ignore data beyond
# the declared counts, so a truncated or lying file would otherwise be read as a valid cloud.
# ---------------------------------------------------------------------------------------------

MAX_HEADER_BYTES = 64 * 1024
# PLY scalar types -> numpy type codes (little-endian decoding adds "<"); their sizes follow
_PLY_DTYPES = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "char": "i1", "int8": "i1",
               "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
               "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4"}
PLY_TYPES = {name: np.dtype(code).itemsize for name, code in _PLY_DTYPES.items()}
PLY_USED = ("x", "y", "z", "nx", "ny", "nz")
PCD_USED = ("x", "y", "z", "normal_x", "normal_y", "normal_z")
# text formats: suffix -> allowed column counts per point line (Open3D's readers)
TEXT_COLUMNS = {".xyz": None, ".xyzn": (6,), ".xyzrgb": (6,), ".pts": (3, 4, 6, 7)}
MALFORMED = {".ply": "ply_malformed", ".pcd": "pcd_malformed", ".xyz": "xyz_malformed", ".xyzn": "xyz_malformed",
             ".xyzrgb": "xyz_malformed", ".pts": "pts_malformed"}


def _suffix(name: str | None) -> str | None:
    s = Path(name).suffix.lower() if name else ""
    return s if s in READABLE_SUFFIXES else None


def _header_lines(data: bytes, end: int, what: str, code: str) -> list[str]:
    try:
        return data[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise InputError(code, f"{what}: the header is not ASCII text") from None


def _check_count(count: int, what: str, max_points: int | None) -> None:
    if max_points is not None and count > max_points:
        raise InputError("too_many_points", f"{what}: the cloud declares {count} points; at most {max_points} are accepted")
    if count == 0:
        raise InputError("cloud_empty", f"{what}: the cloud has no points (the header declares 0)")


def _numeric_rows(rows: list[bytes], numbers, what: str, code: str, widths, label: str) -> np.ndarray:
    """Every row holds whitespace-separated numbers, as many as the first row, a count in
    ``widths`` (None: at least 3); ``numbers[i]`` names row i in messages. Returns the values,
    (rows, width) float64."""
    width = len(rows[0].split())
    for i, r in enumerate(rows):
        c = len(r.split())
        if widths is None and c < 3:
            raise InputError(code, f"{what}: {label} {numbers[i]} has {c} values, expected at least 3 (x y z)")
        if widths is not None and c not in widths:
            raise InputError(code, f"{what}: {label} {numbers[i]} has {c} values, expected {' or '.join(map(str, widths))}")
        if c != width:
            raise InputError(code, f"{what}: {label} {numbers[i]} has {c} values, the first has {width}")
    try:
        return np.array(b" ".join(rows).split()).astype(np.float64).reshape(len(rows), width)
    except ValueError:
        for i, r in enumerate(rows):
            try:
                np.array(r.split()).astype(np.float64)
            except ValueError:
                text = r.decode("latin-1").strip()[:60]
                raise InputError(code, f"{what}: {label} {numbers[i]} ({text!r}) is not a row of numbers") from None
        raise


def _check_ply(data: bytes, what: str, max_points: int | None) -> tuple[int, list[str], tuple]:
    """Check a PLY file's header against its body. Returns the vertex count, warnings and the
    parsed layout ``(format, elements, body offset)`` with elements ``[name, count, [(property,
    type or "list")]]``, for :func:`_ply_binary_arrays`."""
    code = "ply_malformed"
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise InputError("cloud_not_ply", f"{what}: not a PLY file (it must start with 'ply')")
    end = data.find(b"end_header", 0, MAX_HEADER_BYTES)
    if end < 0:
        raise InputError(code, f"{what}: no 'end_header' in the first {MAX_HEADER_BYTES} bytes")
    nl = data.find(b"\n", end)
    if nl < 0:
        raise InputError(code, f"{what}: the header is not terminated by a newline")
    fmt = None
    elements: list[list] = []  # [name, count, [(property, type or "list")]]
    for raw in _header_lines(data, end, what, code)[1:]:
        parts = raw.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        key = parts[0]
        if key == "format":
            if len(parts) != 3 or parts[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise InputError(code, f"{what}: bad format line {raw!r}")
            fmt = parts[1]
        elif key == "element":
            if len(parts) != 3 or not parts[2].isdigit():
                raise InputError(code, f"{what}: bad element line {raw!r} (the count must be a non-negative integer)")
            elements.append([parts[1], int(parts[2]), []])
        elif key == "property":
            if not elements:
                raise InputError(code, f"{what}: a property comes before any element")
            if len(parts) == 5 and parts[1] == "list" and parts[2] in PLY_TYPES and parts[3] in PLY_TYPES:
                elements[-1][2].append((parts[4], "list"))
            elif len(parts) == 3 and parts[1] in PLY_TYPES:
                elements[-1][2].append((parts[2], parts[1]))
            else:
                raise InputError(code, f"{what}: bad or unsupported property line {raw!r} "
                                       f"(types: {', '.join(sorted(PLY_TYPES))})")
        else:
            raise InputError(code, f"{what}: unexpected header line {raw!r}")
    if fmt is None:
        raise InputError(code, f"{what}: the header has no format line")
    unsupported = "ply_unsupported_properties"
    if not elements or elements[0][0] != "vertex":
        raise InputError(unsupported, f"{what}: the first element must be 'vertex'")
    _, count, props = elements[0]
    types = dict(props)
    for axis in ("x", "y", "z"):
        if axis not in types:
            raise InputError(unsupported, f"{what}: vertex property {axis!r} is missing")
    if any(t == "list" for _, t in props):
        raise InputError(unsupported, f"{what}: list properties on vertices are not supported")
    if len(types) != len(props):
        raise InputError(code, f"{what}: a vertex property is declared twice")
    if 0 < len([n for n in ("nx", "ny", "nz") if n in types]) < 3:
        raise InputError(unsupported, f"{what}: normals need all of nx, ny, nz")
    _check_count(count, what, max_points)

    body = memoryview(data)[nl + 1:]
    if fmt != "ascii":
        row = sum(PLY_TYPES[t] for _, t in props)
        need = count * row
        if len(body) < need:
            raise InputError(code, f"{what}: the header declares {count} vertices ({need} bytes) but the body holds "
                                   f"{len(body)} bytes (truncated file or wrong header)")
        sizes = [None if any(t == "list" for _, t in e[2]) else e[1] * sum(PLY_TYPES[t] for _, t in e[2])
                 for e in elements[1:]]
        if all(s is not None for s in sizes) and len(body) != need + sum(sizes):
            raise InputError(code, f"{what}: the body holds {len(body)} bytes but the header declares "
                                   f"{need + sum(sizes)} (wrong header or data appended)")
    else:
        lines = [ln for ln in bytes(body).split(b"\n") if ln.strip()]
        total = sum(e[1] for e in elements)
        if len(lines) != total:
            raise InputError(code, f"{what}: the header declares {total} data lines ({count} vertices) but the body "
                                   f"has {len(lines)}")
        values = _numeric_rows(lines[:count], range(count), what, code, (len(props),), "vertex")
        # Open3D's PLY reader fails on values beyond float64 (1e400) and leaves zeros: refuse them here
        names = [n for n, _ in props]
        check_points(values[:, [names.index(a) for a in ("x", "y", "z")]], what)
    warnings = []
    ignored = [n for n, _ in props if n not in PLY_USED]
    if ignored:
        warnings.append(f"{what}: vertex properties not used by mvdesc: {', '.join(ignored)}")
    others = [f"{e[0]} ({e[1]})" for e in elements[1:]]
    if others:
        warnings.append(f"{what}: PLY elements not used by mvdesc: {', '.join(others)}")
    return count, warnings, (fmt, elements, nl + 1)


def _check_pcd(data: bytes, what: str, max_points: int | None) -> tuple[int, list[str]]:
    code = "pcd_malformed"
    head: dict[str, list[str]] = {}
    pos = 0
    while "DATA" not in head:
        nl = data.find(b"\n", pos, MAX_HEADER_BYTES)
        if nl < 0:
            raise InputError(code, f"{what}: not a PCD file (no 'DATA' line in the first {MAX_HEADER_BYTES} bytes)")
        try:
            line = data[pos:nl].decode("ascii").splitlines()
        except UnicodeDecodeError:
            raise InputError(code, f"{what}: not a PCD file (the header is not ASCII text)") from None
        pos = nl + 1
        parts = line[0].split() if line else []
        if not parts or parts[0].startswith("#"):
            continue
        if parts[0] not in ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA"):
            raise InputError(code, f"{what}: not a PCD file (unexpected header line {line[0][:60]!r})")
        head[parts[0]] = parts[1:]
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH"):
        if key not in head:
            raise InputError(code, f"{what}: the header has no {key} line")
    fields = head["FIELDS"]
    n = len(fields)
    counts = head.get("COUNT", ["1"] * n)
    if not (len(head["SIZE"]) == len(head["TYPE"]) == len(counts) == n):
        raise InputError(code, f"{what}: FIELDS, SIZE, TYPE and COUNT must list the same number of entries")
    if not all(s in ("1", "2", "4", "8") for s in head["SIZE"]) or not all(c.isdigit() and int(c) > 0 for c in counts):
        raise InputError(code, f"{what}: SIZE must be 1, 2, 4 or 8 and COUNT a positive integer per field")
    for t, s in zip(head["TYPE"], head["SIZE"]):
        if t not in ("F", "I", "U") or (t == "F" and s not in ("4", "8")):
            raise InputError(code, f"{what}: bad field type {t!r} of size {s} (TYPE is F (4 or 8 bytes), I or U)")
    cnt = dict(zip(fields, (int(c) for c in counts)))
    for axis in ("x", "y", "z"):
        if cnt.get(axis) != 1:
            raise InputError(code, f"{what}: field {axis!r} is missing (or has COUNT other than 1)")
    if 0 < sum(f in cnt for f in ("normal_x", "normal_y", "normal_z")) < 3:
        raise InputError(code, f"{what}: normals need all of normal_x, normal_y, normal_z")
    ints = [head["WIDTH"], head.get("HEIGHT", ["1"])]
    if not all(len(v) == 1 and v[0].isdigit() for v in ints):
        raise InputError(code, f"{what}: WIDTH and HEIGHT must be non-negative integers")
    count = int(head["WIDTH"][0]) * int(head["HEIGHT"][0] if "HEIGHT" in head else 1)
    if "POINTS" in head:
        if len(head["POINTS"]) != 1 or not head["POINTS"][0].isdigit() or int(head["POINTS"][0]) != count:
            raise InputError(code, f"{what}: POINTS {' '.join(head['POINTS'])} does not equal WIDTH x HEIGHT = {count}")
    kind = head["DATA"][0] if len(head["DATA"]) == 1 else None
    if kind not in ("ascii", "binary", "binary_compressed"):
        raise InputError(code, f"{what}: DATA must be ascii, binary or binary_compressed")
    _check_count(count, what, max_points)
    row = sum(int(s) * int(c) for s, c in zip(head["SIZE"], counts))
    body = memoryview(data)[pos:]
    if kind == "binary":
        if len(body) != count * row:
            raise InputError(code, f"{what}: the header declares {count} points ({count * row} bytes) but the body holds "
                                   f"{len(body)} bytes (truncated file or wrong header)")
    elif kind == "binary_compressed":
        if len(body) < 8:
            raise InputError(code, f"{what}: the compressed body is truncated")
        packed, unpacked = struct.unpack("<II", bytes(body[:8]))
        if unpacked != count * row:
            raise InputError(code, f"{what}: the header declares {count} points ({count * row} bytes) but the compressed "
                                   f"body unpacks to {unpacked} bytes")
        if len(body) != 8 + packed:
            raise InputError(code, f"{what}: the compressed body holds {len(body) - 8} bytes, its size field says {packed} "
                                   "(truncated file)")
    else:
        lines = [ln for ln in bytes(body).split(b"\n") if ln.strip()]
        if len(lines) != count:
            raise InputError(code, f"{what}: the header declares {count} points but the body has {len(lines)} lines")
        _numeric_rows(lines, range(count), what, code, (sum(cnt.values()),), "point")
    ignored = [f for f in fields if f not in PCD_USED]
    return count, [f"{what}: PCD fields not used by mvdesc: {', '.join(ignored)}"] if ignored else []


def _check_text(data: bytes, what: str, suffix: str) -> tuple[int, list[str]]:
    code = MALFORMED[suffix]
    if b"\x00" in data:
        raise InputError(code, f"{what}: binary data in a {suffix} text file")
    lines = data.split(b"\n")
    if suffix == ".pts":
        while lines and not lines[-1].strip():
            lines.pop()
        first = lines[0].strip() if lines else b""
        if not first.isdigit():
            raise InputError(code, f"{what}: the first line of a .pts file must be the point count, got "
                                   f"{first.decode('latin-1')[:40]!r}")
        rows = lines[1:]
        blank = next((i for i, r in enumerate(rows) if not r.strip()), None)
        if blank is not None:
            raise InputError(code, f"{what}: line {blank + 2} is blank (a .pts file holds one point per line)")
        if len(rows) != int(first):
            raise InputError(code, f"{what}: the first line declares {int(first)} points but {len(rows)} lines follow")
        if not rows:
            raise InputError("cloud_empty", f"{what}: the cloud has no points")
        width = _numeric_rows(rows, range(2, len(rows) + 2), what, code, TEXT_COLUMNS[suffix], "line").shape[1]
    else:  # Open3D skips blank lines and '#' comments
        numbered = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith(b"#")]
        if not numbered:
            raise InputError("cloud_empty", f"{what}: the cloud has no points")
        rows = [ln for _, ln in numbered]
        width = _numeric_rows(rows, [i for i, _ in numbered], what, code, TEXT_COLUMNS[suffix], "line").shape[1]
    warnings = []
    if suffix == ".xyz" and width > 3:
        warnings.append(f"{what}: columns 4-{width} are ignored (.xyz is read as x y z; name the file .xyzn for "
                        "normals)")
    return len(rows), warnings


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
        expected, warnings, layout = _check_ply(data, what, max_points)
    elif suffix == ".pcd":
        expected, warnings = _check_pcd(data, what, max_points)
    else:
        expected, warnings = _check_text(data, what, suffix)
        _check_count(expected, what, max_points)
    fast = _ply_binary_arrays(data, layout) if layout is not None else None
    if fast is not None:  # checked above: decode the bytes directly (no Open3D, no temporary file)
        points = check_points(fast[0], what)
        normals = None if fast[1] is None else _unit_normals(fast[1], len(points), what)
        return PointCloud(points, normals, "file" if normals is not None else None, tuple(warnings))
    o3d = _o3d()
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
        normals = _unit_normals(np.asarray(pcd.normals), len(points), what)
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
            pc = replace(pc, normals=_unit_normals(pc.normals, len(pc), "cloud"))
    elif isinstance(cloud, (str, Path)):
        pc = read_cloud(cloud)
    else:
        pc = PointCloud(check_points(cloud))
    if normals is not None:
        pc = replace(pc, normals=_unit_normals(normals, len(pc), "cloud"), normals_source="given")
    return pc


def estimate_normals(
    points: np.ndarray, knn: int = DEFAULT_KNN, sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Open3D PCA normals from ``knn`` nearest neighbours, oriented toward ``sensor_origin``.
    (N, 3) -> (N, 3) float32 unit vectors."""
    if knn < 3:
        raise InputError("bad_parameter", "knn must be at least 3")
    o3d = _o3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=knn))
    pcd.orient_normals_towards_camera_location(np.asarray(sensor_origin, dtype=np.float64).reshape(3))
    nrm = np.asarray(pcd.normals, dtype=np.float64)
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    return (nrm / np.maximum(length, 1e-12)).astype(np.float32)


def with_normals(
    cloud: PointCloud, knn: int = DEFAULT_KNN, sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
) -> PointCloud:
    """The cloud with normals: its own if it has them, else estimated and oriented."""
    if cloud.normals is not None:
        return cloud
    return replace(cloud, normals=estimate_normals(cloud.points, knn, sensor_origin), normals_source="estimated")


def scale_warning(points: np.ndarray, sample: int = 2000, seed: int = 0) -> str | None:
    """A warning when the point spacing suggests the cloud is not in metres (e.g. millimetres)."""
    from scipy.spatial import cKDTree

    n = points.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(sample, n), replace=False)
    dist, _ = cKDTree(points).query(points[idx], k=2)
    spacing = float(np.median(dist[:, 1]))
    if spacing > 1.0:
        return (
            f"median point spacing is {spacing:.3g} units: mvdesc expects metres (indoor RGB-D "
            "fragments have ~0.005 m spacing); if the cloud is in millimetres, divide it by 1000"
        )
    return None


def point_radii(
    points: np.ndarray, radius: float | str = 0.025, neighbourhood: float = RADIUS_NEIGHBOURHOOD, chunk: int = 8192
) -> np.ndarray:
    """World point radii (N,) in metres, before the renderer's radius ratio.

    ``radius`` a number: that constant. ``"per-point"``: half the mean distance from each point
    to its other neighbours within ``neighbourhood`` metres (0 with fewer than one such
    neighbour; such points are not drawn), as in the published preprocessing.
    """
    n = points.shape[0]
    if not isinstance(radius, str):
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise InputError("bad_parameter", f"radius must be a positive number of metres, got {radius!r}")
        return np.full(n, r, dtype=np.float32)
    if radius != "per-point":
        raise InputError("bad_parameter", f"radius must be a number or 'per-point', got {radius!r}")
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    out = np.zeros(n, dtype=np.float32)
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        sub = cKDTree(points[a:b])
        coo = sub.sparse_distance_matrix(tree, neighbourhood, output_type="coo_matrix")
        rows, cols, dist = coo.row, coo.col, coo.data
        other = cols != rows + a  # a point is not its own neighbour (duplicates still count)
        sums = np.bincount(rows[other], weights=dist[other], minlength=b - a)
        counts = np.bincount(rows[other], minlength=b - a)
        ok = counts > 0
        out[a:b][ok] = (0.5 * sums[ok] / counts[ok]).astype(np.float32)
    return out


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


def check_keypoints(indices, n_points: int, what: str = "keypoints") -> np.ndarray:
    """The one keypoint rule (CLI, library, evaluation, service): a non-empty 1-D list of
    distinct 0-based integer indices into a cloud of ``n_points``. Whole-valued floats are
    accepted; Python ints beyond int64 are range errors. Returns int64 (K,).

    Codes: ``keypoints_bad_shape``, ``keypoints_empty``, ``keypoints_bad_dtype``,
    ``keypoint_out_of_range``, ``keypoint_duplicate``; messages start with ``what``."""
    arr = np.asarray(indices)
    if arr.dtype == object and arr.ndim == 1:  # Python ints too large for int64 (e.g. from JSON)
        if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in arr):
            i = next((i for i, v in enumerate(arr) if not 0 <= v < n_points), None)
            if i is not None:
                bad = sum(1 for v in arr if not 0 <= v < n_points)
                raise InputError("keypoint_out_of_range", f"{what}: {bad} indices are outside [0, {n_points - 1}] "
                                                          f"(first: {what}[{i}] = {arr[i]})")
            arr = arr.astype(np.int64)
    if arr.ndim != 1:
        raise InputError("keypoints_bad_shape", f"{what}: keypoints must be a 1-D list of indices, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError("keypoints_empty", f"{what}: the keypoint list is empty (give at least one point index)")
    if not np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_:
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise InputError("keypoints_bad_dtype", f"{what}: keypoints must be integers, got {arr.dtype}")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= n_points)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(
            "keypoint_out_of_range",
            f"{what}: {int(bad.sum())} indices are outside [0, {n_points - 1}] (first: {what}[{i}] = {int(arr[i])})",
        )
    uniq, counts = np.unique(arr, return_counts=True)
    if (counts > 1).any():
        value = int(uniq[counts > 1][0])
        where = np.flatnonzero(arr == value)[:2]
        raise InputError("keypoint_duplicate", f"{what}: index {value} appears {int(counts[counts > 1][0])} times "
                                               f"({what}[{where[0]}] and [{where[1]}]); "
                                               f"{int((counts - 1).sum())} repeats in all: give each index once")
    return arr


def unique_keypoints(indices) -> np.ndarray:
    """``indices`` without repeats, first occurrences in their order (e.g. for keypoint files
    that list a point twice, as some 3DMatch keypoint files do). (K',) int64."""
    arr = np.asarray(indices, dtype=np.int64).reshape(-1)
    return arr[np.sort(np.unique(arr, return_index=True)[1])]


def sample_keypoints(n_points: int, count: int, seed: int = 0) -> np.ndarray:
    """``min(count, n_points)`` distinct random indices (seeded), sorted. (K,) int64.
    See :func:`sample_warning` for the message when fewer than ``count`` are possible."""
    if count < 1:
        raise InputError("bad_parameter", "the number of keypoints must be at least 1")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n_points, size=min(count, n_points), replace=False)).astype(np.int64)


def sample_warning(n_points: int, count: int, what: str = "cloud") -> str | None:
    """The warning for asking :func:`sample_keypoints` for more keypoints than the cloud has."""
    if count <= n_points:
        return None
    return f"{what}: {count} keypoints were requested but the cloud has only {n_points} points; all {n_points} are used"


# --- normals at given points only (the describer needs them at its keypoints alone) -------------

def normals_at(
    points: np.ndarray, indices: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Normals of ``points[indices]`` alone, the way :func:`estimate_normals` makes them for
    every point (:func:`normals_near` at those points' own positions).
    ``points`` (N, 3) metres, ``indices`` (K,) -> (K, 3) float32 unit vectors."""
    idx = np.asarray(indices, dtype=np.int64)
    return normals_near(points, points[idx], knn, sensor_origin)


def normals_near(
    points: np.ndarray, positions: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Surface normals of the cloud ``points`` at ``positions``: PCA of the ``knn`` points
    nearest to each position (float64), the eigenvector of the smallest eigenvalue, turned to
    face ``sensor_origin``. A position that is a point of the cloud gets exactly
    :func:`estimate_normals`'s normal of that point. The neighbours come from Open3D's own
    KD-tree: on gridded scans many neighbours are tied in distance, and another tree would
    break the ties differently (and tilt some normals).
    ``points`` (N, 3) metres, ``positions`` (K, 3) metres -> (K, 3) float32 unit vectors."""
    if knn < 3:
        raise InputError("bad_parameter", "knn must be at least 3")
    query = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if query.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.float32)
    o3d = _o3d()
    k = min(knn, points.shape[0])
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    tree = o3d.geometry.KDTreeFlann(pcd)
    nb = np.stack([np.asarray(tree.search_knn_vector_3d(q, k)[1], dtype=np.int64) for q in query])
    nbr = points[nb].astype(np.float64)  # (K, k, 3)
    centred = nbr - nbr.mean(axis=1, keepdims=True)
    cov = np.einsum("kni,knj->kij", centred, centred) / k
    _, vecs = np.linalg.eigh(cov)
    nrm = vecs[:, :, 0]  # eigenvalues ascending: the smallest first
    to_sensor = np.asarray(sensor_origin, dtype=np.float64).reshape(1, 3) - query
    flip = (nrm * to_sensor).sum(axis=1) < 0
    nrm[flip] *= -1.0
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    return (nrm / np.maximum(length, 1e-12)).astype(np.float32)


def keypoint_normals(
    cloud: PointCloud, indices: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """(K, 3) normals at ``cloud.points[indices]``: the cloud's own, else :func:`normals_at`."""
    if cloud.normals is not None:
        return cloud.normals[np.asarray(indices, dtype=np.int64)]
    return normals_at(cloud.points, indices, knn, sensor_origin)


# --- decoding the common PLY layout without Open3D (one view of the bytes, no float64 copy) ------

def _ply_binary_arrays(data: bytes, layout: tuple) -> tuple[np.ndarray, np.ndarray | None] | None:
    """``(points (N, 3) float32, normals (N, 3) or None)`` decoded straight from the bytes of a
    binary little-endian PLY that :func:`_check_ply` accepted (``layout`` is what it returned),
    whose only element is ``vertex`` with scalar properties; None for any other layout (Open3D
    reads those)."""
    fmt, elements, offset = layout
    if fmt != "binary_little_endian" or len(elements) != 1:
        return None
    _, count, props = elements[0]  # scalar properties only: _check_ply refuses vertex lists
    fields = [(name, "<" + _PLY_DTYPES[t]) for name, t in props]
    rows = np.frombuffer(data, dtype=np.dtype(fields), count=count, offset=offset)
    points = np.empty((count, 3), dtype=np.float32)
    for i, axis in enumerate("xyz"):
        points[:, i] = rows[axis]
    names = {n for n, _ in fields}
    normals = np.stack([rows[n] for n in ("nx", "ny", "nz")], axis=1) if {"nx", "ny", "nz"} <= names else None
    return points, normals
