"""3DMatch-protocol metrics of one pair (see shared/docs/3dmatch-protocol.md). Pure functions,
metres. Evaluation (:mod:`mvdesc.evaluation.metrics` aggregates them) and training's validation
both use them.

Conventions: for a pair ``(i, j)`` of ``gt.log``, ``T`` maps fragment j into fragment i's
frame (``p_i = T p_j``); matches are rows ``(row in j's keypoints, row in i's keypoints)``,
i.e. source = j, target = i, as in :mod:`mvdesc.registration`. The rotation and translation
errors come from :mod:`mvdesc.registration.pose_errors`.
"""

from __future__ import annotations

import numpy as np

from .registration.matching import residuals
from .registration.pose_errors import rotation_error_deg, translation_error

__all__ = [
    "CURVE_TAU2", "TAU1", "TAU2", "feature_match_recall", "inlier_ratio", "is_registration_pair", "match_inliers",
    "recall_curve", "registration_success", "rotation_to_quaternion", "transformation_error",
]

TAU1 = 0.10  # metres: a match is an inlier when |p_i - T p_j| < tau1
TAU2 = (0.05, 0.2)
CURVE_TAU2 = tuple(float(t) for t in np.linspace(0.0, 0.2, 21))
RR_THRESHOLD = 0.2 ** 2  # transformation error eps <= 0.04 (about an RMSE of 0.2 m)
RRE_MAX_DEG = 15.0  # simple success rule: rotation error < 15 deg ...
RTE_MAX_M = 0.30  # ... and translation error < 0.3 m


def match_inliers(src: np.ndarray, tgt: np.ndarray, matches: np.ndarray, transform: np.ndarray,
                  tau1: float = TAU1) -> np.ndarray:
    """Boolean (C,): ``|T src[s] - tgt[t]| < tau1`` for every match row ``(s, t)``."""
    return residuals(src, tgt, matches, transform) < tau1


def inlier_ratio(inliers: np.ndarray) -> float:
    """Inliers / matches (0 for no matches)."""
    return float(np.mean(inliers)) if len(inliers) else 0.0


def feature_match_recall(ratios, tau2: float, strict: bool = True) -> float:
    """Share of pairs whose inlier ratio exceeds ``tau2`` (MVDesc: strict ``>``; FCGF: ``>=``)."""
    r = np.asarray(ratios, dtype=np.float64)
    if r.size == 0:
        return float("nan")
    return float(np.mean(r > tau2) if strict else np.mean(r >= tau2))


def recall_curve(ratios, taus=CURVE_TAU2, strict: bool = True) -> list[float]:
    """Feature-match recall for each ``tau2`` (default 0..0.2 in 21 steps)."""
    return [feature_match_recall(ratios, t, strict) for t in taus]


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a 3x3 rotation."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(r).as_quat()
    q = np.array([w, x, y, z])
    return -q if q[0] < 0 else q


def transformation_error(estimate: np.ndarray, truth: np.ndarray, info: np.ndarray) -> float:
    """The benchmark's error ``eps = e^T Sigma e / Sigma_00`` with ``dT = T_gt^-1 T_est`` and
    ``e = [t(dT); q_xyz(dT)]`` (quaternion with w >= 0)."""
    delta = np.linalg.inv(truth) @ estimate
    e = np.concatenate([delta[:3, 3], rotation_to_quaternion(delta[:3, :3])[1:]])
    return float(e @ info @ e / info[0, 0])


def registration_success(estimate: np.ndarray, truth: np.ndarray, info: np.ndarray | None) -> tuple[bool, str, float]:
    """(success, rule, value). With an information matrix: the benchmark rule ``eps <= 0.04``;
    without one: rotation error < 15 deg and translation error < 0.3 m (value: rotation error)."""
    if info is not None:
        eps = transformation_error(estimate, truth, info)
        return eps <= RR_THRESHOLD, "gt.info", eps
    rre = rotation_error_deg(estimate, truth)
    ok = rre < RRE_MAX_DEG and translation_error(estimate, truth) < RTE_MAX_M
    return ok, "rre_rte", rre


def is_registration_pair(i: int, j: int) -> bool:
    """Registration recall counts only non-consecutive fragments (``j > i + 1``)."""
    return j > i + 1
