"""PLY: checking a file against its own header, decoding the common binary layout without
Open3D, and writing the fragments' float x, y, z layout."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..pointcloud import check_points
from .common import MAX_HEADER_BYTES, check_count, header_lines, numeric_rows

# PLY scalar types -> numpy type codes (little-endian decoding adds "<"); their sizes follow
_PLY_DTYPES = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "char": "i1", "int8": "i1",
               "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
               "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4"}
PLY_TYPES = {name: np.dtype(code).itemsize for name, code in _PLY_DTYPES.items()}
PLY_USED = ("x", "y", "z", "nx", "ny", "nz")


def check_ply(data: bytes, what: str, max_points: int | None) -> tuple[int, list[str], tuple]:
    """Check a PLY file's header against its body. Returns the vertex count, warnings and the
    parsed layout ``(format, elements, body offset)`` with elements ``[name, count, [(property,
    type or "list")]]``, for :func:`decode_ply_binary`."""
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
    for raw in header_lines(data, end, what, code)[1:]:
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
    check_count(count, what, max_points)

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
        values = numeric_rows(lines[:count], range(count), what, code, (len(props),), "vertex")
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




def decode_ply_binary(data: bytes, layout: tuple) -> tuple[np.ndarray, np.ndarray | None] | None:
    """``(points (N, 3) float32, normals (N, 3) or None)`` decoded straight from the bytes of a
    binary little-endian PLY that :func:`check_ply` accepted (``layout`` is what it returned),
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


def ply_bytes(points: np.ndarray) -> bytes:
    """A binary little-endian PLY with float x, y, z only (the benchmark's fragment format)."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n")
    return header.encode("ascii") + pts.tobytes()
