"""How far one rigid transform is from another: the rotation and translation errors.

The one home of these measures: the success rule's refinement check, the 3DMatch protocol's
simple success rule (:mod:`mvdesc.protocol`) and the evaluation's per-pair errors all use them.
Transforms are (4, 4) rigid matrices; degrees and metres.
"""

from __future__ import annotations

import numpy as np


def rotation_error_deg(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Angle of ``R_truth^T R_estimate`` in degrees."""
    r = truth[:3, :3].T @ estimate[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def translation_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """|t_estimate - t_truth| in metres."""
    return float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))
