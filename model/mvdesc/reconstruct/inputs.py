"""The fragments of a reconstruction: found in a folder (or given as a list), each read and
checked before anything is written, with what the cache keys and the units check need."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import READABLE_SUFFIXES, read_cloud
from .store import file_sha256

CLOUD_BIN_RE = re.compile(r"^cloud_bin_(\d+)\.(ply|pcd)$")
SPACING_SAMPLE = 2000
# a fragment whose point spacing or extent is this many times another's is in other units
MIXED_SPACING_RATIO = 100.0
MIXED_EXTENT_RATIO = 100.0


@dataclass(frozen=True)
class Fragment:
    """One input cloud: its position ``index`` in the job, file ``path``, the sha256 of the file's
    bytes, point count, extent (bounding-box diagonal, m) and median nearest-point spacing (m)."""

    index: int
    path: str
    sha256: str
    num_points: int
    extent: float
    spacing: float

    @property
    def name(self) -> str:
        return Path(self.path).name


def find_fragments(source: str | Path | list) -> list[Path]:
    """The cloud files of a job in order. A list is taken as given. In a folder:
    ``cloud_bin_<k>.ply`` / ``.pcd`` files sorted by ``k`` when there are any (the 3DMatch
    layout; the ground truth and sidecars beside them are not clouds), else every file with a
    readable suffix (:data:`~mvdesc.io.READABLE_SUFFIXES`) sorted by name. InputError
    ``fragments_not_found`` for a missing folder, ``no_fragments`` for one with no clouds."""
    if isinstance(source, (list, tuple)):
        return [Path(p) for p in source]
    folder = Path(source)
    if not folder.is_dir():
        raise InputError("fragments_not_found", f"{folder}: no such folder of fragments")
    files = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]
    binned = sorted(((int(m.group(1)), p) for p in files if (m := CLOUD_BIN_RE.match(p.name))), key=lambda t: t[0])
    if binned:
        return [p for _, p in binned]
    clouds = sorted((p for p in files if p.suffix.lower() in READABLE_SUFFIXES), key=lambda p: p.name)
    if not clouds:
        raise InputError("no_fragments", f"{folder}: no point clouds ({', '.join(READABLE_SUFFIXES)}) in the folder")
    return clouds


def _spacing(points: np.ndarray) -> float:
    from ..ops.radii import nearest_other_distance

    if len(points) < 2:
        return 0.0
    rng = np.random.default_rng(0)
    idx = rng.choice(len(points), size=min(SPACING_SAMPLE, len(points)), replace=False)
    return float(np.median(nearest_other_distance(points, idx)))


def read_fragments(paths: list[Path]) -> tuple[list[Fragment], list[str]]:
    """Read and check every fragment (:func:`~mvdesc.io.read_cloud`: a file that does not read
    is its reader's InputError, naming the file), then the set: at least two
    (``too_few_fragments``), every one with at least 3 points (``fragment_too_small``), and
    one unit for all (``mixed_units``: a median spacing or an extent
    :data:`MIXED_SPACING_RATIO` / :data:`MIXED_EXTENT_RATIO` times another fragment's).
    Returns the fragments and the readers' warnings."""
    if len(paths) < 2:
        raise InputError("too_few_fragments", f"a reconstruction needs at least 2 fragments, got {len(paths)}"
                                              + (f" ({paths[0]})" if paths else ""))
    frags: list[Fragment] = []
    warnings: list[str] = []
    for k, p in enumerate(paths):
        pc = read_cloud(p)
        warnings += [w if str(p) in w else f"{p}: {w}" for w in pc.warnings]
        pts = pc.points
        if len(pts) < 3:
            raise InputError("fragment_too_small", f"{p}: {len(pts)} points; a fragment needs at least 3")
        extent = float(np.linalg.norm(pts.max(0).astype(np.float64) - pts.min(0)))
        frags.append(Fragment(k, str(p), file_sha256(p), len(pts), extent, _spacing(pts)))
    check_units(frags)
    return frags, warnings


def check_units(frags: list[Fragment]) -> None:
    """InputError ``mixed_units`` when one fragment's spacing or extent is far from another's
    (the ratios above): one fragment in millimetres among fragments in metres."""
    for what, ratio, words in (("spacing", MIXED_SPACING_RATIO, "a median point spacing"),
                               ("extent", MIXED_EXTENT_RATIO, "an extent")):
        vals = np.array([getattr(f, what) for f in frags], dtype=np.float64)
        if (vals <= 0).any():
            continue
        lo, hi = int(np.argmin(vals)), int(np.argmax(vals))
        if vals[hi] >= ratio * vals[lo]:
            raise InputError("mixed_units", (
                f"fragments in different units: {frags[hi].path} has {words} of {vals[hi]:.4g} and "
                f"{frags[lo].path} {vals[lo]:.4g} ({vals[hi] / vals[lo]:.0f}x); give every fragment in metres"))
