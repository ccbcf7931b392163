"""What a registration is asked for: RANSAC and ICP settings, the success rule, the reason codes.

Distances in metres, angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

ESTIMATOR_NAMES = ("sc2", "ransac")
CANDIDATE_KINDS = ("both", "mutual", "top2")
MAX_VERIFY = 64  # the most hypotheses RansacOptions.verify may score on the clouds
# Two poses are distinct hypotheses when they differ by more than this (degrees, metres): a wrong
# pose's bound throughout (RansacOptions.verify, SuccessRule.max_ambiguity).
DISTINCT_DEG = 15.0
DISTINCT_M = 0.30


@dataclass(frozen=True)
class Sc2Options:
    """Second-order spatial compatibility (:mod:`~mvdesc.registration.sc2`), with the SC2-PCR
    paper's 3DMatch settings: ``compat``: length difference (m) under which two correspondences
    are compatible; ``distance``: residual (m) under which a correspondence supports a
    hypothesis; ``seed_ratio``: seeds kept, as a share of the candidates; ``nms_radius``: metres
    between seeds' source points; ``k1`` / ``k2``: the two consensus stages' sizes;
    ``max_candidates``: the most correspondences it takes (its products are N x N: the ones
    nearest in descriptor space are kept, and the result says how many were left out);
    ``refits``: least-squares refits of the winning pose on its supporters."""

    compat: float = 0.10
    distance: float = 0.10
    seed_ratio: float = 0.2
    nms_radius: float = 0.10
    k1: int = 30
    k2: int = 20
    max_candidates: int = 5000
    refits: int = 3

    def __post_init__(self) -> None:
        for name in ("compat", "distance", "nms_radius"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError("bad_parameter", f"sc2 {name} must be a positive number of metres")
        if not 0 < self.seed_ratio <= 1:
            raise InputError("bad_parameter", "sc2 seed_ratio must be in (0, 1]")
        if not 3 <= self.k2 <= self.k1:
            raise InputError("bad_parameter", "sc2 needs 3 <= k2 <= k1")
        if self.max_candidates < 3 or self.refits < 0:
            raise InputError("bad_parameter", "sc2 needs max_candidates >= 3 and refits >= 0")


@dataclass(frozen=True)
class RansacOptions:
    """How a pose is estimated from the keypoints' descriptor matches (the registration options).

    ``estimator``: ``"sc2"`` (second-order spatial compatibility, :mod:`~mvdesc.registration.sc2`,
    settings in ``sc2``) or ``"ransac"`` (Open3D's correspondence RANSAC, settings below);
    ``candidates``: the correspondences it sees, ``"both"`` (each keypoint's nearest neighbour
    in descriptor space, from both sides), ``"mutual"`` (mutual nearest neighbours only) or
    ``"top2"`` (each keypoint's two nearest, from both sides).
    ``distance``: the inlier threshold (m) every fit and verdict is measured at.

    RANSAC: ``ransac_n`` points per hypothesis, ``max_iterations``, ``confidence``,
    ``edge_length_check`` (0: off), seeded by ``seed``.

    ``verify``: how many distinct hypotheses of the estimator (SC2's, best by keypoint support,
    :data:`DISTINCT_DEG` / :data:`DISTINCT_M` apart) are scored on the clouds' canonical samples
    where the clouds are given, the first that passes the success rule's cloud tests being
    refined and judged (:mod:`~mvdesc.registration.verification`); 1: the estimator's best
    alone. RANSAC gives one. Chosen on the held-out validation rooms (docs/results.md).

    ``min_inliers``: the consensus a transform needs to count as a registration (a minimal
    sample of ``ransac_n`` always agrees with itself, so the default asks for one more).

    ``threads``: Open3D threads for the hypothesis loop. 1 (default) makes the result a
    function of the inputs and ``seed`` alone. With more (0: Open3D's own limit, all cores by
    default) the threads draw samples from one shared generator in whatever order they reach it,
    so two runs on the same input may return different transforms.
    """

    distance: float = 0.05
    ransac_n: int = 3
    max_iterations: int = 50_000
    confidence: float = 0.999
    seed: int = 0
    edge_length_check: float = 0.9
    min_inliers: int = 4
    threads: int = 1
    estimator: str = "sc2"
    candidates: str = "both"
    sc2: Sc2Options = Sc2Options()
    verify: int = 8

    def __post_init__(self) -> None:
        if not (np.isfinite(self.distance) and self.distance > 0):
            raise InputError("bad_parameter", "distance must be a positive number of metres")
        if self.ransac_n < 3:
            raise InputError("bad_parameter", "ransac_n must be at least 3")
        if self.max_iterations < 1:
            raise InputError("bad_parameter", "max_iterations must be at least 1")
        if not 0 < self.confidence <= 1:
            raise InputError("bad_parameter", "confidence must be in (0, 1]")
        if not 0 <= self.seed < 2**31:
            raise InputError("bad_parameter", "seed must be in [0, 2^31)")
        if self.min_inliers < 1:
            raise InputError("bad_parameter", "min_inliers must be at least 1")
        if self.threads < 0:
            raise InputError("bad_parameter", "threads must be 0 (Open3D's own limit) or a positive count")
        if self.estimator not in ESTIMATOR_NAMES:
            raise InputError("bad_parameter", f"estimator must be one of {', '.join(ESTIMATOR_NAMES)}, got {self.estimator!r}")
        if self.candidates not in CANDIDATE_KINDS:
            raise InputError("bad_parameter", f"candidates must be one of {', '.join(CANDIDATE_KINDS)}, got {self.candidates!r}")
        if not 1 <= self.verify <= MAX_VERIFY:
            raise InputError("bad_parameter", f"verify must be in [1, {MAX_VERIFY}] (1: the estimator's best hypothesis alone)")
        if not isinstance(self.sc2, Sc2Options):
            object.__setattr__(self, "sc2", Sc2Options(**dict(self.sc2)))

    @property
    def sample(self) -> int:
        """How many correspondences one hypothesis is fitted to (they support it whatever it is)."""
        return self.ransac_n if self.estimator == "ransac" else self.sc2.k2

    @property
    def min_candidates(self) -> int:
        """The fewest candidates the estimator can fit a pose to."""
        return self.ransac_n if self.estimator == "ransac" else 3

    @property
    def candidate_limit(self) -> int | None:
        """The most candidates the estimator takes (None: all)."""
        return self.sc2.max_candidates if self.estimator == "sc2" else None


@dataclass(frozen=True)
class IcpOptions:
    """Point-to-plane ICP refinement on the clouds' canonical samples
    (:func:`~mvdesc.ops.sampling.voxel_centroids` at ``voxel`` metres; the pipeline passes the
    model's own voxel), coarse to fine: ``max_iterations`` at each correspondence distance
    ``distance * s`` for ``s`` in ``scales``. ``distance`` (m) is also the threshold of the
    keep-or-reject test (:func:`~mvdesc.registration.refinement.icp_verdict`)."""

    distance: float = 0.05
    voxel: float = 0.025
    max_iterations: int = 30
    scales: tuple[float, ...] = (1.0, 0.5, 0.25)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.distance) and self.distance > 0 and np.isfinite(self.voxel) and self.voxel >= 0):
            raise InputError("bad_parameter", "ICP distance must be > 0 and voxel >= 0 (metres)")
        if self.max_iterations < 0 or not self.scales or not all(0 < v <= 1 for v in self.scales):
            raise InputError("bad_parameter", "ICP needs max_iterations >= 0 and scales in (0, 1]")


# How far ICP on the clouds may move an unrefined (RANSAC-only) pose that is still reported as
# found (SuccessRule.max_refinement_deg / _m): what counts as a wrong pose throughout (15 degrees,
# 30 cm; benchmarks/studies/success_rule.py, docs/results.md).
REFINEMENT_DEG = 15.0
REFINEMENT_M = 0.30


@dataclass(frozen=True)
class SuccessRule:
    """When a registration counts as found (``success``): RANSAC's consensus of at least
    ``RansacOptions.min_inliers`` keypoint matches is a candidate, not evidence, since a minimal
    sample always agrees with itself and a few wrong matches can agree by chance. The transform
    finally returned (after ICP) must also have

    * at least ``min_inliers`` keypoint correspondences within the RANSAC distance, and more
      than ``min_excess`` times what random matches would give under it beyond RANSAC's own
      minimal sample (``chance``: :func:`~mvdesc.registration.evidence.chance_inliers`; 0: not
      asked). Without the clouds this is all the evidence there is; with them it is weak either
      way: at a few hundred keypoints a right pose after ICP often keeps only a couple of keypoint
      matches within the RANSAC distance (its RANSAC "inliers" were near-misses of a slightly
      wrong pose), so the default asks for one;
    * where the clouds are given, an overlap (share of the source's canonical sample with a
      target point within the RANSAC distance) of at least ``min_overlap``, and at most
      ``max_free_space`` of either cloud put where the other's sensor saw empty space
      (:func:`~mvdesc.registration.evidence.free_space_violation`; None: not asked). A wrong pose
      that slides one room's floor or wall along the other's can overlap as much as a right one,
      but it puts the rest of the cloud in front of surfaces the other sensor saw through; each
      cloud is taken to be in its sensor's frame, with the sensor at ``register``'s
      ``sensor_origin`` (the normals' assumption too; 3DMatch fragments are in their first
      camera's frame);
    * for a pose returned unrefined (RANSAC alone, ``icp`` None) where the clouds are given: ICP
      on them is run from it as a check, and where it finds a better fit (``icp_verdict``), it
      may move the pose by at most ``max_refinement_deg`` degrees and ``max_refinement_m`` metres
      (:mod:`~mvdesc.registration.pose_errors` of the two; None: not asked, and both None skip
      the check and its cost), and the pose it reaches must keep ``min_inliers`` keypoint
      matches. RANSAC's near-misses (about a wrong pose's bound off) have the support, overlap
      and free space of a right pose; ICP from them lands near the truth, so how far it moves
      them is about how far off they are. A refined pose (the default) is judged as it is
      returned;
    * where the estimator's distinct hypotheses were scored on the clouds
      (``RansacOptions.verify``), no other pose that passes the cloud tests, lies far from the
      chosen one (a quarter turn or a room's width:
      :data:`~mvdesc.registration.verification.AMBIGUITY_DEG` / ``AMBIGUITY_M``) and has at
      least ``max_ambiguity`` times its keypoint support (None: not asked); else the reason is
      ``ambiguous_symmetry``. A room that repeats itself
      under a quarter or half turn, or along a corridor, fits a wrong pose as well as the right
      one: no local test tells them apart, so neither is reported found;
    * a hypothesis other than the estimator's best is chosen in its place only with at least
      ``min_promoted_support`` keypoint support (SC2's consensus count; None: any): weak
      consensus sets further down the list that pass the cloud tests are often wrong poses.
      An absolute count, set at the benchmark's keypoint budget.

    Set on held-out simulated pairs (never the benchmark's): ``benchmarks/studies/success_rule.py`` and
    ``docs/results.md`` give the wrong poses it stops and the correct ones it costs. Right
    poses put at most a few per cent of a cloud in free space, so ``max_free_space`` stays above
    that."""

    min_inliers: int = 1
    min_excess: float = 0.0
    min_overlap: float = 0.1
    max_free_space: float | None = 0.08
    max_refinement_deg: float | None = REFINEMENT_DEG
    max_refinement_m: float | None = REFINEMENT_M
    max_ambiguity: float | None = 0.9
    min_promoted_support: int | None = 50

    def __post_init__(self) -> None:
        if self.max_ambiguity is not None and not (np.isfinite(self.max_ambiguity) and self.max_ambiguity > 0):
            raise InputError("bad_parameter", "success rule: max_ambiguity > 0 or None")
        mps = self.min_promoted_support
        if mps is not None and not (isinstance(mps, (int, np.integer)) and not isinstance(mps, bool) and mps >= 1):
            raise InputError("bad_parameter", "success rule: min_promoted_support a whole number >= 1 or None")
        if self.min_inliers < 1 or self.min_excess < 0 or not 0 <= self.min_overlap <= 1:
            raise InputError("bad_parameter", "success rule: min_inliers >= 1, min_excess >= 0, min_overlap in [0, 1]")
        if self.max_free_space is not None and not 0 <= self.max_free_space <= 1:
            raise InputError("bad_parameter", "success rule: max_free_space in [0, 1] or None")
        for v in (self.max_refinement_deg, self.max_refinement_m):
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise InputError("bad_parameter", "success rule: max_refinement_deg / _m >= 0 or None")

    @property
    def checks_refinement(self) -> bool:
        """Whether an unrefined (RANSAC-only) pose must lie near where ICP converges."""
        return self.max_refinement_deg is not None or self.max_refinement_m is not None


# Stable reason codes of a failed registration (``Registration.reason``) and of a rejected ICP
# refinement (``Registration.icp["reason"]``).
REASONS = {
    "too_few_correspondences": "fewer candidate correspondences than a hypothesis needs (ransac_n for RANSAC, 3 for SC2)",
    "ransac_no_consensus": "the estimator found no transform supported by at least min_inliers correspondences",
    "degenerate_correspondences": "no three non-collinear correspondences agree on a transform",
    "insufficient_evidence": "the best transform's support is within what random matches give, its overlap is too "
                             "small, it puts one cloud in space the other's sensor saw empty, or (returned "
                             "unrefined) ICP on the clouds would move it far",
    "ambiguous_symmetry": "a distinct pose fits the clouds about as well as the one found (the scene may repeat "
                          "itself under a turn or a shift): neither is reported found",
    "icp_diverged": "ICP returned a non-finite transform or lost every point pair (RANSAC's transform kept)",
    "icp_worse": "ICP lowered the fit on the clouds (RANSAC's transform kept)",
}
