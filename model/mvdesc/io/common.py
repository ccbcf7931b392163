"""What the format readers share: header limits, per-format error codes, numeric text rows."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import InputError

MAX_HEADER_BYTES = 64 * 1024
READABLE_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
# suffix -> the error code of a file that breaks its format's rules
MALFORMED = {".ply": "ply_malformed", ".pcd": "pcd_malformed", ".xyz": "xyz_malformed", ".xyzn": "xyz_malformed",
             ".xyzrgb": "xyz_malformed", ".pts": "pts_malformed"}


def header_lines(data: bytes, end: int, what: str, code: str) -> list[str]:
    """``data[:end]`` as ASCII lines, or ``InputError(code)`` when it is not ASCII."""
    try:
        return data[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise InputError(code, f"{what}: the header is not ASCII text") from None


def check_count(count: int, what: str, max_points: int | None) -> None:
    """Refuse a declared point count of 0 or above ``max_points``."""
    if max_points is not None and count > max_points:
        raise InputError("too_many_points", f"{what}: the cloud declares {count} points; at most {max_points} are accepted")
    if count == 0:
        raise InputError("cloud_empty", f"{what}: the cloud has no points (the header declares 0)")


def numeric_rows(rows: list[bytes], numbers: Sequence[int], what: str, code: str, widths: Sequence[int] | None,
                 label: str) -> np.ndarray:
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
