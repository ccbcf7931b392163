"""What a registration returns: the fit of one stage's transform and the whole result."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class NoEstimate(Exception):
    """An estimator found no pose: ``reason`` is a :data:`~mvdesc.registration.options.REASONS`
    code, ``message`` says why in words."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason
        self.message = message


@dataclass(frozen=True)
class StageFit:
    """How well one transform fits the keypoint correspondences at the RANSAC distance.

    ``transformation``: (4, 4) float64, source -> target. ``num_inliers``: correspondences whose
    residual is below the RANSAC distance; ``fitness`` = num_inliers / num_correspondences;
    ``inlier_rmse``: RMSE of those residuals (m), 0 without inliers.
    """

    transformation: np.ndarray
    num_inliers: int
    fitness: float
    inlier_rmse: float

    def to_dict(self) -> dict:
        return {"transformation": self.transformation.tolist(), "num_inliers": self.num_inliers,
                "fitness": self.fitness, "inlier_rmse": self.inlier_rmse}


@dataclass
class Registration:
    """Result of :func:`~mvdesc.registration.register`.

    ``success``: whether ``transformation`` is a registration at all; when False, ``reason``
    is one of :data:`~mvdesc.registration.options.REASONS` (``too_few_correspondences``,
    ``degenerate_correspondences``, ``ransac_no_consensus`` or ``insufficient_evidence``),
    ``message`` says why in words and ``transformation`` is the identity.
    ``transformation``: (4, 4) float64, source -> target, the one returned;
    ``transform_source``: where it comes from, the estimator (``"sc2"`` or ``"ransac"``),
    ``"icp"`` or ``"none"`` (failed).
    ``correspondences``: (C, 2) int64 rows ``(source keypoint row, target keypoint row)``, the
    candidates the estimator saw.
    ``inliers``: indices into ``correspondences`` whose residual under ``transformation`` is
    below the registration's ``distance``. ``fitness`` = num_inliers / num_correspondences,
    ``inlier_rmse`` = RMSE of those residuals (m): always measured on the keypoint
    correspondences at that distance, whichever stage produced the transform.
    ``estimate_fit``: the same measures for the estimator's transform (None when it found none).
    ``evidence``: what the success verdict (:class:`~mvdesc.registration.options.SuccessRule`)
    weighed, for the transform the estimator or ICP produced (also when it was rejected):
    ``inliers``, ``correspondences``, ``sample`` (correspondences one hypothesis is fitted to),
    ``chance_inliers`` (:func:`~mvdesc.registration.evidence.chance_inliers`), ``overlap`` and
    ``free_space`` (None without the clouds), ``refinement``: how far ICP moved the estimator's
    pose (``rotation_deg``, ``translation_m``), the keypoint ``inliers`` of the pose it reached
    and whether that pose is the one ``returned`` (None without ICP or its check, or when ICP
    found no better fit); ``confidence`` in [0, 1]:
    :func:`~mvdesc.registration.evidence.support_confidence` of that transform (0 for a failure
    before the estimate). ``icp``: None without ICP, else the ICP stage: ``accepted`` (its
    transform was returned), ``reason`` (None, ``icp_diverged`` or ``icp_worse``, or the failure
    that skipped it), the keypoint measures of its transform, and ``cloud`` = fitness /
    inlier_rmse on the voxel-downsampled clouds at the ICP distance ``before`` (the estimator's
    transform) and ``after``. ``timing_s``: seconds of each stage run (``estimator``, ``icp``,
    ``evidence``; candidates are counted in the estimator's), not part of :meth:`summary`.
    """

    transformation: np.ndarray
    correspondences: np.ndarray
    inliers: np.ndarray
    fitness: float
    inlier_rmse: float
    seed: int
    success: bool = True
    reason: str | None = None
    message: str = ""
    transform_source: str = "sc2"
    estimate_fit: StageFit | None = None
    icp: dict | None = None
    extra: dict = field(default_factory=dict)
    timing_s: dict = field(default_factory=dict)
    evidence: dict | None = None
    confidence: float = 0.0

    @property
    def num_correspondences(self) -> int:
        return int(len(self.correspondences))

    @property
    def num_inliers(self) -> int:
        return int(len(self.inliers))

    def summary(self) -> dict:
        """JSON-friendly summary (the CLI's output)."""
        out = {
            "success": self.success,
            "reason": self.reason,
            "message": self.message,
            "transformation": self.transformation.tolist(),
            "transform_source": self.transform_source,
            "fitness": self.fitness,
            "inlier_rmse": self.inlier_rmse,
            "num_correspondences": self.num_correspondences,
            "num_inliers": self.num_inliers,
            "seed": self.seed,
            "confidence": self.confidence,
            "evidence": self.evidence,
            "stages": self.stages(),
        }
        out.update(self.extra)
        return out

    def stages(self) -> dict:
        """``{"estimator": StageFit dict or None, "icp": the ICP stage or None}``."""
        return {"estimator": self.estimate_fit.to_dict() if self.estimate_fit is not None else None, "icp": self.icp}
