"""Turning uploaded bytes and form fields into validated inputs.

PLY uploads are checked against their own header before Open3D sees them: Open3D's reader
returns uninitialised values for truncated bodies and ignores data beyond the declared counts,
so a file whose header lies would otherwise be read as garbage or silently shortened.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from mvdesc.cloud import InputError, PointCloud, check_keypoints, read_cloud

from .errors import ApiError

MAX_HEADER_BYTES = 64 * 1024
PLY_TYPES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1,
    "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4,
    "float": 4, "float32": 4, "double": 8, "float64": 8,
}
USED_PROPERTIES = ("x", "y", "z", "nx", "ny", "nz")


@dataclass
class PlyElement:
    name: str
    count: int
    properties: list[tuple[str, str]] = field(default_factory=list)  # (name, type); type "list" for lists

    @property
    def fixed_size(self) -> int | None:
        if any(t == "list" for _, t in self.properties):
            return None
        return sum(PLY_TYPES[t] for _, t in self.properties)


@dataclass
class PlyHeader:
    fmt: str
    elements: list[PlyElement]
    header_bytes: int

    @property
    def vertex(self) -> PlyElement:
        return self.elements[0]


def parse_ply_header(data: bytes, max_points: int) -> PlyHeader:
    """Parse and check a PLY header. Raises :class:`ApiError` with a stable code."""
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise ApiError("cloud_not_ply", "the uploaded cloud is not a PLY file (it must start with 'ply')")
    end = data.find(b"end_header", 0, MAX_HEADER_BYTES)
    if end < 0:
        raise ApiError("ply_malformed", f"no 'end_header' in the first {MAX_HEADER_BYTES} bytes")
    nl = data.find(b"\n", end)
    if nl < 0:
        raise ApiError("ply_malformed", "the header is not terminated by a newline")
    try:
        lines = data[:end].decode("ascii").splitlines()[1:]
    except UnicodeDecodeError:
        raise ApiError("ply_malformed", "the PLY header is not ASCII text") from None
    fmt = None
    elements: list[PlyElement] = []
    for raw in lines:
        parts = raw.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        key = parts[0]
        if key == "format":
            if len(parts) != 3 or parts[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise ApiError("ply_malformed", f"bad format line {raw!r}")
            fmt = parts[1]
        elif key == "element":
            if len(parts) != 3 or not parts[2].isdigit():
                raise ApiError("ply_malformed", f"bad element line {raw!r}")
            elements.append(PlyElement(parts[1], int(parts[2])))
        elif key == "property":
            if not elements:
                raise ApiError("ply_malformed", "a property comes before any element")
            if len(parts) == 5 and parts[1] == "list" and parts[2] in PLY_TYPES and parts[3] in PLY_TYPES:
                elements[-1].properties.append((parts[4], "list"))
            elif len(parts) == 3 and parts[1] in PLY_TYPES:
                elements[-1].properties.append((parts[2], parts[1]))
            else:
                raise ApiError("ply_malformed", f"bad or unsupported property line {raw!r}")
        else:
            raise ApiError("ply_malformed", f"unexpected header line {raw!r}")
    if fmt is None:
        raise ApiError("ply_malformed", "the header has no format line")
    if not elements or elements[0].name != "vertex":
        raise ApiError("ply_unsupported_properties", "the first element must be 'vertex'")
    vertex = elements[0]
    types = dict(vertex.properties)
    for axis in ("x", "y", "z"):
        if axis not in types:
            raise ApiError("ply_unsupported_properties", f"vertex property {axis!r} is missing")
        if types[axis] == "list":
            raise ApiError("ply_unsupported_properties", f"vertex property {axis!r} must be a number, not a list")
    if any(t == "list" for _, t in vertex.properties):
        raise ApiError("ply_unsupported_properties", "list properties on vertices are not supported")
    if len({n for n, _ in vertex.properties}) != len(vertex.properties):
        raise ApiError("ply_malformed", "a vertex property is declared twice")
    normals = [n for n in ("nx", "ny", "nz") if n in types]
    if normals and len(normals) != 3:
        raise ApiError("ply_unsupported_properties", "normals need all of nx, ny, nz")
    if vertex.count > max_points:
        raise ApiError("too_many_points", f"the cloud declares {vertex.count} points; this server accepts at most {max_points}")
    if vertex.count == 0:
        raise ApiError("cloud_empty", "the cloud has no points")
    return PlyHeader(fmt, elements, nl + 1)


def check_ply_body(data: bytes, header: PlyHeader) -> None:
    """The body must hold exactly what the header declares (nothing missing, nothing extra)."""
    body = memoryview(data)[header.header_bytes:]
    vertex = header.vertex
    if header.fmt != "ascii":
        need = vertex.count * vertex.fixed_size
        sizes = [e.fixed_size for e in header.elements[1:]]
        if len(body) < need:
            raise ApiError("ply_malformed", f"the header declares {vertex.count} vertices ({need} bytes) but the body "
                                            f"holds {len(body)} bytes (truncated file or wrong header)")
        if all(s is not None for s in sizes):
            total = need + sum(e.count * e.fixed_size for e in header.elements[1:])
            if len(body) != total:
                raise ApiError("ply_malformed", f"the body holds {len(body)} bytes but the header declares {total}")
        return
    lines = [ln for ln in bytes(body).split(b"\n") if ln.strip()]
    total = sum(e.count for e in header.elements)
    if len(lines) != total:
        raise ApiError("ply_malformed", f"the header declares {total} data lines ({vertex.count} vertices) but the body "
                                        f"has {len(lines)}")
    width = len(vertex.properties)
    rows = lines[: vertex.count]
    bad = next((i for i, ln in enumerate(rows) if len(ln.split()) != width), None)
    if bad is not None:
        raise ApiError("ply_malformed", f"vertex {bad} has {len(rows[bad].split())} values; the header declares {width}")
    try:
        np.array(b" ".join(rows).split()).astype(np.float64)
    except ValueError:
        raise ApiError("ply_malformed", "a vertex value is not a number") from None


def read_ply_upload(data: bytes, max_points: int) -> tuple[PointCloud, list[str]]:
    """Validate a PLY upload and read it with Open3D. Returns the cloud and warnings."""
    header = parse_ply_header(data, max_points)
    check_ply_body(data, header)
    warnings = []
    ignored = [n for n, _ in header.vertex.properties if n not in USED_PROPERTIES]
    if ignored:
        warnings.append(f"vertex properties not used by mvdesc: {', '.join(ignored)}")
    others = [f"{e.name} ({e.count})" for e in header.elements[1:]]
    if others:
        warnings.append(f"PLY elements not used by mvdesc: {', '.join(others)}")
    fd, path = tempfile.mkstemp(suffix=".ply")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        cloud = read_cloud(path)
    finally:
        os.unlink(path)
    if len(cloud) != header.vertex.count:
        raise ApiError("ply_malformed", f"read {len(cloud)} points, the header declares {header.vertex.count}")
    return cloud, warnings


def parse_json_field(name: str, value: str | None):
    if value is None:
        return None
    try:
        return json.loads(value)
    except (ValueError, RecursionError):
        raise ApiError("invalid_json", f"{name} must be JSON (e.g. [0, 5, 17])") from None


def parse_keypoints(name: str, value: str | None, n_points: int, max_keypoints: int) -> np.ndarray | None:
    """A JSON array of distinct 0-based point indices, or None when the field is absent."""
    raw = parse_json_field(name, value)
    if raw is None:
        return None
    if not isinstance(raw, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in raw):
        raise ApiError("keypoints_invalid", f"{name} must be a JSON array of integer point indices")
    if len(raw) == 0:
        raise ApiError("keypoints_invalid", f"{name} is empty")
    if len(raw) > max_keypoints:
        raise ApiError("too_many_keypoints", f"{name} has {len(raw)} indices; this server accepts at most {max_keypoints}")
    # checked on the Python ints, before numpy: a JSON integer beyond int64 must be a 422, not an OverflowError
    if any(v < 0 or v >= n_points for v in raw):
        bad = next(i for i, v in enumerate(raw) if v < 0 or v >= n_points)
        raise ApiError("keypoint_out_of_range", f"{name}[{bad}] = {raw[bad]} is outside [0, {n_points - 1}]")
    try:
        return check_keypoints(np.asarray(raw, dtype=np.int64), n_points, allow_duplicates=False)
    except InputError as exc:
        raise ApiError(exc.code, f"{name}: {exc.message}") from None


def parse_origin(value: str | None) -> tuple[float, float, float]:
    raw = parse_json_field("sensor_origin", value)
    if raw is None:
        return (0.0, 0.0, 0.0)
    if (not isinstance(raw, list) or len(raw) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in raw)):
        raise ApiError("bad_parameter", "sensor_origin must be a JSON array of 3 finite numbers (metres)")
    return tuple(float(v) for v in raw)  # type: ignore[return-value]


def parse_radius(value: str | None) -> float | str | None:
    if value is None or value == "per-point":
        return value
    try:
        r = float(value)
    except ValueError:
        r = float("nan")
    if not (math.isfinite(r) and r > 0):
        raise ApiError("bad_parameter", "radius must be a positive number of metres or 'per-point'")
    return r
