"""Text clouds: ``.xyz`` / ``.xyzn`` / ``.xyzrgb`` (a point per line) and ``.pts`` (a count line,
then a point per line), checked line by line the way Open3D's readers parse them."""

from __future__ import annotations

from ..errors import InputError
from .common import MALFORMED, numeric_rows

# suffix -> allowed column counts per point line (Open3D's readers)
TEXT_COLUMNS = {".xyz": None, ".xyzn": (6,), ".xyzrgb": (6,), ".pts": (3, 4, 6, 7)}


def check_text(data: bytes, what: str, suffix: str) -> tuple[int, list[str]]:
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
        width = numeric_rows(rows, range(2, len(rows) + 2), what, code, TEXT_COLUMNS[suffix], "line").shape[1]
    else:  # Open3D skips blank lines and '#' comments
        numbered = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith(b"#")]
        if not numbered:
            raise InputError("cloud_empty", f"{what}: the cloud has no points")
        rows = [ln for _, ln in numbered]
        width = numeric_rows(rows, [i for i, _ in numbered], what, code, TEXT_COLUMNS[suffix], "line").shape[1]
    warnings = []
    if suffix == ".xyz" and width > 3:
        warnings.append(f"{what}: columns 4-{width} are ignored (.xyz is read as x y z; name the file .xyzn for "
                        "normals)")
    return len(rows), warnings
