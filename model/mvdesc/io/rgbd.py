"""The raw RGB-D scene layout (3DMatch / 7-Scenes), read for fusion::

    SCENE/camera-intrinsics.txt            3x3 K
    SCENE/seq-XX/frame-NNNNNN.depth.png    16-bit depth, millimetres (depth_scale 1000; 65535 = none)
    SCENE/seq-XX/frame-NNNNNN.pose.txt     4x4 camera-to-world, row-major text

Fragment ``k`` of a sequence fuses frames ``f0 ... f0 + n - 1`` with ``f0 = n * k`` while
``f0 <= n_frames - 1 - n`` (n = 50); numbering continues over the scene's first 3 sequences, in
name order (:func:`plan_fragments`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..ops.poses import check_intrinsics, check_pose

MAX_SEQUENCES = 3
FRAME_RE = re.compile(r"^frame-(\d+)\.(?:depth\.png|pose\.txt)$")


@dataclass(frozen=True)
class FragmentPlan:
    """One fragment of a scene: its number, sequence folder and frame range ``first ... last``."""

    index: int
    sequence: Path
    first: int
    last: int

    def frames(self) -> range:
        return range(self.first, self.last + 1)


def _read_matrix(path: Path, missing: str, bad: str, rows: int) -> np.ndarray:
    """A ``rows x rows`` matrix of numbers from a text file, or ``InputError`` (codes ``missing`` / ``bad``)."""
    if not path.is_file():
        raise InputError(missing, f"{path}: no such file")
    try:
        arr = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise InputError(bad, f"{path}: not a {rows}x{rows} matrix of numbers ({exc})") from None
    return arr


def read_intrinsics(scene_dir: str | Path) -> np.ndarray:
    """``SCENE/camera-intrinsics.txt`` -> (3, 3) float64 K, or ``InputError``."""
    path = Path(scene_dir) / "camera-intrinsics.txt"
    k = _read_matrix(path, "intrinsics_missing", "intrinsics_invalid", 3)
    try:
        return check_intrinsics(k)
    except InputError as exc:
        raise InputError(exc.code, f"{path}: {exc.message}") from None


def read_pose(path: Path) -> np.ndarray:
    """``frame-NNNNNN.pose.txt`` -> (4, 4) float64 camera-to-world, or ``InputError``."""
    return check_pose(_read_matrix(path, "frame_missing", "pose_unreadable", 4), str(path))


def read_depth(path: Path, depth_scale: float, max_depth: float, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A 16-bit depth PNG -> (H, W) float32 metres (``value / depth_scale``; above ``max_depth``
    metres -> 0), as the tool converts it. ``shape`` (H, W), when given, must match."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise InputError("frame_missing", f"{path}: no such file")
    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            raw = np.array(im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError("depth_unreadable", f"{path}: not a readable image ({exc})") from None
    if mode not in ("I;16", "I;16B", "I;16L") or raw.ndim != 2 or raw.dtype.kind != "u" or raw.dtype.itemsize != 2:
        raise InputError("depth_bad_type", f"{path}: expected a single-channel 16-bit depth PNG, got mode {mode} "
                         f"({raw.dtype}, shape {raw.shape})")
    if shape is not None and raw.shape != tuple(shape):
        raise InputError("depth_bad_size", f"{path}: depth image is {raw.shape[1]}x{raw.shape[0]}, "
                         f"expected {shape[1]}x{shape[0]} like the fragment's first frame")
    depth = raw.astype(np.float32) / np.float32(depth_scale)
    depth[depth > np.float32(max_depth)] = 0
    return depth


def plan_fragments(scene_dir: str | Path, frames_per_fragment: int = 50) -> list[FragmentPlan]:
    """The recipe's fragments of a scene: per sequence (the first 3 ``seq-*`` folders in name
    order) ``f0 = 0, n, 2n, ...`` while ``f0 <= n_frames - 1 - n``; numbers continue across sequences.
    ``n_frames`` is one more than the highest frame number among the sequence's depth and pose files."""
    scene = Path(scene_dir)
    if not scene.is_dir():
        raise InputError("scene_missing", f"{scene}: no such folder")
    if frames_per_fragment < 1:
        raise InputError("bad_parameter", f"frames per fragment must be >= 1, got {frames_per_fragment}")
    seqs = sorted(p for p in scene.iterdir() if p.is_dir() and p.name.startswith("seq-"))[:MAX_SEQUENCES]
    if not seqs:
        raise InputError("sequence_missing", f"{scene}: no seq-* folder with depth frames")
    plans, k = [], 0
    n = frames_per_fragment
    for seq in seqs:
        # frames 0 ... highest number (= the tool's file count when none is missing; a gap is then
        # reported as a missing frame instead of silently shifting the fragments)
        numbers = [int(m.group(1)) for p in seq.iterdir() if (m := FRAME_RE.match(p.name))]
        count = max(numbers) + 1 if numbers else 0
        for f0 in range(0, count - n, n):  # f0 <= count - 1 - n
            plans.append(FragmentPlan(k, seq, f0, f0 + n - 1))
            k += 1
    return plans
