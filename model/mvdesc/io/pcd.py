"""PCD (ascii, binary, binary_compressed): checking a file against its own header."""

from __future__ import annotations

import struct

from ..errors import InputError
from .common import MAX_HEADER_BYTES, check_count, numeric_rows

PCD_USED = ("x", "y", "z", "normal_x", "normal_y", "normal_z")


def check_pcd(data: bytes, what: str, max_points: int | None) -> tuple[int, list[str]]:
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
    check_count(count, what, max_points)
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
        numeric_rows(lines, range(count), what, code, (sum(cnt.values()),), "point")
    ignored = [f for f in fields if f not in PCD_USED]
    return count, [f"{what}: PCD fields not used by mvdesc: {', '.join(ignored)}"] if ignored else []
