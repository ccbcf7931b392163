"""What evaluation adds to the 3DMatch layout (:mod:`mvdesc.threedmatch`): the per-benchmark
input scale and which keypoints a fragment is evaluated at.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.atomic import save_npy
from ..io.keypoints import read_keypoints
from ..ops.keypoints import sample_keypoints, unique_keypoints
from ..threedmatch import keypoint_file


@dataclass(frozen=True)
class Profile:
    """Per-benchmark input scale: mvdesc's point radius and viewpoint distance factor, and the
    FPFH baseline's voxel and feature radius (metres)."""

    radius: float
    dist_factor: float
    fpfh_voxel: float
    fpfh_radius: float


PROFILES = {
    "3DMatch": Profile(0.025, 1.0, 0.025, 0.125),
    "3DLoMatch": Profile(0.025, 1.0, 0.025, 0.125),
    "ETH": Profile(0.1, 3.0, 0.1, 0.5),
    "custom": Profile(0.025, 1.0, 0.025, 0.125),
}


def resolve_keypoints(fragment: Path, n_points: int, count: int | None, seed: int, save_to: Path) -> tuple[np.ndarray, str]:
    """The fragment's keypoints: the first ``count`` of its keypoint file (repeats dropped), or ``count``
    (default 5000) sampled with ``seed`` and saved to ``save_to`` (reused when present)."""
    found = keypoint_file(fragment)
    if found is not None:
        kp = read_keypoints(found)  # first N of the file, each index once (3DMatch's files repeat a few)
        return unique_keypoints(kp[:count] if count else kp), str(found)
    if save_to.is_file():
        kp = np.load(save_to)
        if count is None or len(kp) == min(count, n_points):
            return kp, str(save_to)
    kp = sample_keypoints(n_points, count or 5000, seed)
    save_to.parent.mkdir(parents=True, exist_ok=True)
    save_npy(save_to, kp)
    return kp, f"sampled (seed {seed}) -> {save_to}"
