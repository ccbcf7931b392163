"""Registration of two point clouds from their keypoints' descriptors: candidate matches, a pose
estimator (SC2 or Open3D RANSAC), optional ICP, and a success verdict on the evidence.

Direction: every transform maps **source into target's frame** (``p_target = T p_source``).
For a 3DMatch pair ``(i, j)`` with ``gt.log`` ``p_i = T p_j``, source = j and target = i.
All transforms are rigid (no scaling). Distances in metres.

Modules: :mod:`.options` (what is asked), :mod:`.result` (what is returned), :mod:`.matching`
(correspondences and their fit), :mod:`.estimators` (poses from correspondences),
:mod:`.sc2` (second-order spatial compatibility), :mod:`.refinement` (ICP and its verdict), :mod:`.evidence` (the success rule's measures and
verdict), :mod:`.pose_errors` (how far one pose is from another), :mod:`.verification` (hypotheses scored on the clouds), :mod:`.core` (:func:`register`).
"""

from .._open3d import RNG_LOCK as _OPEN3D_RNG_LOCK  # noqa: F401  (mvdesc.baselines' import path)
from .core import register
from .estimators import ESTIMATORS, Estimator, ransac
from .evidence import (
    FREE_SPACE_BIN_DEG,
    FREE_SPACE_MARGIN,
    chance_inliers,
    cloud_overlap,
    free_space_violation,
    range_image,
    rule_check,
    rule_failure,
    support_confidence,
)
from .matching import candidate_matches, keypoint_fit, mutual_matches, nearest_matches, residuals
from .options import (
    CANDIDATE_KINDS,
    DISTINCT_DEG,
    DISTINCT_M,
    ESTIMATOR_NAMES,
    REASONS,
    REFINEMENT_DEG,
    REFINEMENT_M,
    IcpOptions,
    RansacOptions,
    Sc2Options,
    SuccessRule,
)
from .pose_errors import rotation_error_deg, translation_error
from .refinement import ICP_COARSE_SLACK, icp_refine, icp_verdict, refinement_summary
from .result import NoEstimate, Registration, StageFit
from .verification import CloudScorer

__all__ = [
    "CANDIDATE_KINDS", "ESTIMATOR_NAMES", "NoEstimate", "Sc2Options", "candidate_matches", "nearest_matches",
    "ESTIMATORS", "Estimator", "FREE_SPACE_BIN_DEG", "FREE_SPACE_MARGIN", "ICP_COARSE_SLACK", "IcpOptions", "REASONS",
    "REFINEMENT_DEG", "REFINEMENT_M", "RansacOptions", "Registration", "StageFit", "SuccessRule", "chance_inliers",
    "cloud_overlap", "free_space_violation", "icp_refine", "icp_verdict", "keypoint_fit", "mutual_matches", "ransac",
    "refinement_summary", "register", "residuals", "rotation_error_deg", "rule_failure", "support_confidence",
    "translation_error", "CloudScorer", "DISTINCT_DEG", "DISTINCT_M", "range_image", "rule_check",
]
