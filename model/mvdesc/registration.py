"""The one registration path: mutual matching in descriptor space, Open3D RANSAC, optional ICP.

Direction: every transform maps **source into target's frame** (``p_target = T p_source``).
For a 3DMatch pair ``(i, j)`` with ``gt.log`` ``p_i = T p_j``, source = j and target = i.
All transforms are rigid (no scaling). Distances in metres.
"""

from __future__ import annotations

import threading
from dataclasses import asdict, dataclass, field

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class RansacOptions:
    """RANSAC on putative correspondences (Open3D). ``distance``: inlier threshold (m).

    ``min_inliers``: the consensus a transform needs to count as a registration (a minimal
    sample of ``ransac_n`` always agrees with itself, so the default asks for one more).

    ``threads``: Open3D threads for the hypothesis loop. 1 (default) makes the result a
    function of the inputs and ``seed`` alone. With more (0: Open3D's own limit, all cores by
    default) the threads draw samples from one shared generator in whatever order they reach it,
    so two runs on the same input may return different transforms (measured: 2 distinct results
    in 300 identical 2-thread calls).
    """

    distance: float = 0.05
    ransac_n: int = 3
    max_iterations: int = 50_000
    confidence: float = 0.999
    seed: int = 0
    edge_length_check: float = 0.9
    min_inliers: int = 4
    threads: int = 1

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


@dataclass(frozen=True)
class IcpOptions:
    """Point-to-plane ICP refinement on the clouds' canonical samples
    (:func:`~mvdesc.ops.sampling.voxel_centroids` at ``voxel`` metres; the pipeline passes the
    model's own voxel), coarse to fine: ``max_iterations`` at each correspondence distance
    ``distance * s`` for ``s`` in ``scales``. ``distance`` (m) is also the threshold of the
    keep-or-reject test (:func:`icp_verdict`)."""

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
# 30 cm; benchmarks/success_rule.py). On held-out simulated pairs it stops the most wrong
# successes for at most half a point more of correct ones lost (docs/evaluation.md).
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
      minimal sample (``chance``: :func:`chance_inliers`; 0: not asked). Without the clouds this
      is all the evidence there is; with them it is weak either way: at 100-250 keypoints a right
      pose after ICP often keeps only 0-2 keypoint matches within 5 cm (its RANSAC "inliers" were
      near-misses of a slightly wrong pose), so the default asks for one;
    * where the clouds are given, an overlap (share of the source's canonical sample with a
      target point within the RANSAC distance) of at least ``min_overlap``, and at most
      ``max_free_space`` of either cloud put where the other's sensor saw empty space
      (:func:`free_space_violation`; None: not asked). A wrong pose that slides one room's floor
      or wall along the other's can overlap as much as a right one, but it puts the rest of the
      cloud in front of surfaces the other sensor saw through; each cloud is taken to be in its
      sensor's frame, with the sensor at :func:`register`'s ``sensor_origin`` (the normals'
      assumption too; 3DMatch fragments are in their first camera's frame);
    * for a pose returned unrefined (RANSAC alone, ``icp`` None) where the clouds are given: ICP
      on them is run from it as a check, and where it finds a better fit (:func:`icp_verdict`),
      it may move the pose by at most ``max_refinement_deg`` degrees and ``max_refinement_m``
      metres (:func:`rotation_error_deg` / :func:`translation_error` of the two; None: not asked,
      and both None skip the check and its cost), and the pose it reaches must keep
      ``min_inliers`` keypoint matches. RANSAC's near-misses (10 degrees / 35 cm off) have the
      support, overlap and free space of a right pose; ICP from them lands near the truth, so how
      far it moves them is about how far off they are. A refined pose (the default) is judged as
      it is returned.

    Set on held-out simulated pairs (never the benchmark's): ``benchmarks/success_rule.py`` and
    ``docs/evaluation.md`` give the wrong poses it stops and the correct ones it costs. Right
    poses put at most a few per cent of a cloud in free space (Kitchen's ground-truth poses: at
    most 2.0 % on 3DMatch pairs, 6.4 % on 3DLoMatch ones), so ``max_free_space`` stays above that."""

    min_inliers: int = 1
    min_excess: float = 0.0
    min_overlap: float = 0.1
    max_free_space: float | None = 0.08
    max_refinement_deg: float | None = REFINEMENT_DEG
    max_refinement_m: float | None = REFINEMENT_M

    def __post_init__(self) -> None:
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
    "too_few_correspondences": "fewer mutual descriptor matches than RANSAC's sample size (ransac_n)",
    "ransac_no_consensus": "RANSAC found no transform supported by at least min_inliers correspondences",
    "insufficient_evidence": "the best transform's support is within what random matches give, its overlap is too "
                             "small, it puts one cloud in space the other's sensor saw empty, or (returned "
                             "unrefined) ICP on the clouds would move it far",
    "icp_diverged": "ICP returned a non-finite transform or lost every point pair (RANSAC's transform kept)",
    "icp_worse": "ICP lowered the fit on the clouds (RANSAC's transform kept)",
}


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
    """Result of :func:`register`.

    ``success``: whether ``transformation`` is a registration at all; when False, ``reason``
    is one of :data:`REASONS` (``too_few_correspondences`` or ``ransac_no_consensus``),
    ``message`` says why in words and ``transformation`` is the identity.
    ``transformation``: (4, 4) float64, source -> target, the one returned;
    ``transform_source``: where it comes from, ``"ransac"``, ``"icp"`` or ``"none"`` (failed).
    ``correspondences``: (C, 2) int64 rows ``(source keypoint row, target keypoint row)``.
    ``inliers``: indices into ``correspondences`` whose residual under ``transformation`` is
    below the RANSAC distance. ``fitness`` = num_inliers / num_correspondences,
    ``inlier_rmse`` = RMSE of those residuals (m): always measured on the keypoint
    correspondences at the RANSAC distance, whichever stage produced the transform.
    ``ransac_fit``: the same measures for RANSAC's transform (None when RANSAC did not run).
    ``evidence``: what the success verdict (:class:`SuccessRule`) weighed, for the transform RANSAC
    or ICP produced (also when it was rejected): ``inliers``, ``correspondences``,
    ``chance_inliers`` (:func:`chance_inliers`), ``overlap`` and ``free_space`` (None without the
    clouds), ``refinement``: how far ICP moved RANSAC's pose (``rotation_deg``, ``translation_m``),
    the keypoint ``inliers`` of the pose it reached and whether that pose is the one ``returned``
    (None without ICP or its check, or when ICP found no better fit);
    ``confidence`` in [0, 1]: :func:`support_confidence` of that transform (0 for a failure
    before RANSAC). ``icp``: None without ICP, else the ICP stage: ``accepted`` (its transform was returned),
    ``reason`` (None, ``icp_diverged`` or ``icp_worse``, or the failure that skipped it), the
    keypoint measures of its transform, and ``cloud`` = fitness / inlier_rmse on the
    voxel-downsampled clouds at the ICP distance ``before`` (RANSAC's transform) and ``after``.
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
    transform_source: str = "ransac"
    ransac_fit: StageFit | None = None
    icp: dict | None = None
    extra: dict = field(default_factory=dict)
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
        """``{"ransac": StageFit dict or None, "icp": the ICP stage or None}``."""
        return {"ransac": self.ransac_fit.to_dict() if self.ransac_fit is not None else None, "icp": self.icp}


def mutual_matches(desc_source: np.ndarray, desc_target: np.ndarray) -> np.ndarray:
    """Mutual nearest neighbours in descriptor space (Euclidean).

    ``desc_source``: (Ks, D), ``desc_target``: (Kt, D) -> (C, 2) int64 rows ``(s, t)`` with
    t = NN(s) in target and s = NN(t) in source, sorted by ``s``.
    """
    from scipy.spatial import cKDTree

    ds = np.asarray(desc_source, dtype=np.float32)
    dt = np.asarray(desc_target, dtype=np.float32)
    if len(ds) == 0 or len(dt) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    _, s2t = cKDTree(dt).query(ds, k=1)
    _, t2s = cKDTree(ds).query(dt, k=1)
    s = np.arange(len(ds))
    ok = t2s[s2t] == s
    return np.stack((s[ok], s2t[ok]), axis=1).astype(np.int64)


def residuals(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray) -> np.ndarray:
    """|T s - t| for every correspondence row, metres."""
    if len(corr) == 0:
        return np.zeros(0)
    s = src[corr[:, 0]].astype(np.float64)
    t = tgt[corr[:, 1]].astype(np.float64)
    moved = s @ transformation[:3, :3].T + transformation[:3, 3]
    return np.linalg.norm(moved - t, axis=1)


def _pcd(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


# Open3D's random generator and thread limit are process-wide: seeding, limiting and running
# RANSAC must not interleave between threads, or a concurrent request could change another's
# hypotheses.
_OPEN3D_RNG_LOCK = threading.Lock()


def ransac(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: RansacOptions) -> np.ndarray:
    """Open3D correspondence RANSAC, hypotheses scored on the keypoints only. -> (4, 4)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    if len(corr) < opts.ransac_n:
        raise InputError("bad_parameter", f"RANSAC needs at least ransac_n={opts.ransac_n} correspondences")
    checkers = [reg.CorrespondenceCheckerBasedOnDistance(opts.distance)]
    if opts.edge_length_check > 0:
        checkers.insert(0, reg.CorrespondenceCheckerBasedOnEdgeLength(opts.edge_length_check))
    source, target = _pcd(src_kp), _pcd(tgt_kp)
    pairs = o3d.utility.Vector2iVector(np.ascontiguousarray(corr, dtype=np.int32))
    with _OPEN3D_RNG_LOCK:
        previous = o3d.utility.get_max_threads()
        if opts.threads:
            o3d.utility.set_max_threads(opts.threads)
        try:
            o3d.utility.random.seed(int(opts.seed))
            result = reg.registration_ransac_based_on_correspondence(
                source, target, pairs, opts.distance,
                reg.TransformationEstimationPointToPoint(False),  # rigid: never with_scaling
                opts.ransac_n, checkers,
                reg.RANSACConvergenceCriteria(opts.max_iterations, opts.confidence),
            )
        finally:
            o3d.utility.set_max_threads(previous)
    return np.asarray(result.transformation, dtype=np.float64).copy()


def icp_refine(
    source: np.ndarray, target: np.ndarray, target_normals: np.ndarray | None, init: np.ndarray, opts: IcpOptions
) -> tuple[np.ndarray, dict]:
    """Point-to-plane ICP of the clouds' canonical samples (``opts.voxel``), from ``init``,
    coarse to fine (``opts.scales`` of ``opts.distance``). Target normals: the given ones
    averaged per voxel, else estimated on the sample (30 neighbours).

    Returns the ICP transform and ``{"before": {fitness, inlier_rmse}, "after": {...}, voxel,
    distance, scales, "fine": {distance, before, after}}``: Open3D's fitness (share of sampled
    source points with a target point within ``distance``) and inlier RMSE (m) of ``init`` and of
    the result, on the same clouds at the same distance, so the two can be compared; ``fine``:
    the same at the last (smallest) ICP scale's distance, where the refinement converged.
    """
    import open3d as o3d

    from .ops.sampling import voxel_means

    reg = o3d.pipelines.registration
    src = _pcd(voxel_means(source, opts.voxel)[0])
    tgt_pts, tgt_nrm = voxel_means(target, opts.voxel, target_normals)
    tgt = _pcd(tgt_pts, tgt_nrm)
    if not tgt.has_normals():
        tgt.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=30))
    else:
        tgt.normalize_normals()
    init = np.asarray(init, dtype=np.float64)

    def fit(distance: float, transform: np.ndarray | None) -> dict:
        if transform is None:  # ICP diverged: no fit to speak of
            return {"fitness": 0.0, "inlier_rmse": 0.0}
        r = reg.evaluate_registration(src, tgt, distance, transform)
        return {"fitness": float(r.fitness), "inlier_rmse": float(r.inlier_rmse)}

    current = init
    for scale in opts.scales:
        res = reg.registration_icp(src, tgt, opts.distance * scale, current, reg.TransformationEstimationPointToPlane(),
                                   reg.ICPConvergenceCriteria(max_iteration=opts.max_iterations))
        current = np.asarray(res.transformation, dtype=np.float64)
        if not np.isfinite(current).all():
            break
    after = current if np.isfinite(current).all() else None
    fine = opts.distance * min(opts.scales)
    info = {
        "before": fit(opts.distance, init), "after": fit(opts.distance, after),
        "voxel": opts.voxel, "distance": opts.distance, "scales": list(opts.scales),
        "fine": {"distance": fine, "before": fit(fine, init), "after": fit(fine, after)},
    }
    return current.copy(), info


# Largest drop of the fitness at the RANSAC distance (share of the source's canonical sample with
# a target point within it) an ICP result may have and still be kept (icp_verdict). Set on the
# validation rooms (benchmarks/success_rule.py, icp_verdict_table; docs/evaluation.md).
ICP_COARSE_SLACK = 0.02


def icp_verdict(transform: np.ndarray, cloud: dict, coarse_slack: float = ICP_COARSE_SLACK) -> str | None:
    """Keep-or-reject rule for an ICP result: None (keep), ``icp_diverged`` or ``icp_worse``.

    ``cloud`` is :func:`icp_refine`'s info. Diverged: a non-finite or non-rigid transform, or no
    point pair left within the distance. Worse, against RANSAC's transform on the same clouds:
    at the last ICP scale's distance (``cloud["fine"]``, where the refinement converged) a lower
    fitness, or the same fitness with a larger inlier RMSE; or at the RANSAC distance a fitness
    lower by more than ``coarse_slack`` (:data:`ICP_COARSE_SLACK`). The fine distance decides because a right
    refinement pulls the surfaces together within it while a pose a degree or a few cm off can
    hold a few more points within the coarse one (the redkitchen demo pair: fitness at 5 cm
    0.8188 -> 0.8166 for 1.34° -> 0.02°; on the validation rooms the rule before, a 0.005 slack
    at 5 cm alone, kept 38 right RANSAC poses at a median 1.2° / 4.5 cm whose refinements reached
    0.04° / 0.16 cm, 37 of them closer in both measures).
    """
    rot = transform[:3, :3]
    rigid = np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.allclose(transform[3], [0, 0, 0, 1])
    after, before = cloud["after"], cloud["before"]
    if not np.isfinite(transform).all() or not rigid or after["fitness"] <= 0:
        return "icp_diverged"
    tol = 1e-9
    if before["fitness"] - after["fitness"] > coarse_slack + tol:
        return "icp_worse"
    fb, fa = cloud["fine"]["before"], cloud["fine"]["after"]
    if fa["fitness"] < fb["fitness"] - tol:
        return "icp_worse"
    if abs(fa["fitness"] - fb["fitness"]) <= tol and fa["inlier_rmse"] > fb["inlier_rmse"] + tol:
        return "icp_worse"
    return None


def chance_inliers(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray,
                   distance: float) -> float:
    """How many of the correspondences would be inliers of ``transformation`` (within
    ``distance``) if each one's target were a target keypoint drawn at random: the sum over the
    correspondences of the share of target keypoints (K_t, 3) within ``distance`` of the moved
    source keypoint. Keypoints (K, 3) metres, ``corr`` (C, 2) rows (source row, target row)."""
    from scipy.spatial import cKDTree

    if len(corr) == 0 or len(tgt) == 0:
        return 0.0
    s = src[corr[:, 0]].astype(np.float64)
    moved = s @ transformation[:3, :3].T + transformation[:3, 3]
    near = cKDTree(np.asarray(tgt, dtype=np.float64)).query_ball_point(moved, distance, return_length=True)
    return float(np.sum(near) / len(tgt))


def support_confidence(inliers: int, chance: float, sample: int, hypotheses: int) -> float:
    """1 - the chance that random matches support some hypothesis this well: a hypothesis fits
    its own ``sample`` (RANSAC's ransac_n) exactly, and beyond it random matches add a
    Poisson(``chance``) number of inliers; over ``hypotheses`` tries (RANSAC's iterations) the
    probability that one reaches ``inliers`` is at most ``hypotheses * P(X >= inliers - sample)``."""
    # P(X >= extra) = P(X > extra - 1): scipy.special's complemented Poisson CDF, the function
    # scipy.stats.poisson.sf calls (importing scipy.stats costs about 0.6 s per process)
    from scipy.special import pdtrc

    extra = inliers - sample
    if extra <= 0:
        return 0.0
    tail = float(pdtrc(extra - 1, max(chance, 1e-12)))
    return float(max(0.0, 1.0 - min(1.0, hypotheses * tail)))


def cloud_overlap(source: np.ndarray, target_tree, transformation: np.ndarray, distance: float) -> float:
    """Share of ``source`` (N, 3) points with a point of the target (a cKDTree) within
    ``distance`` (m) once moved by ``transformation``."""
    if len(source) == 0:
        return 0.0
    moved = np.asarray(source, dtype=np.float64) @ transformation[:3, :3].T + transformation[:3, 3]
    d, _ = target_tree.query(moved, k=1, distance_upper_bound=distance)
    return float(np.mean(d < distance))


# Free-space test: angular bins of the range images (degrees) and how far in front of the
# other cloud's first surface a point must lie to count (metres). A 1-degree bin spans 3.5 cm at
# 2 m, and a surface seen obliquely changes range across a bin by a few cm: 10 cm stays above
# both, and well below the 30 cm a wrong pose is off by.
FREE_SPACE_BIN_DEG = 1.0
FREE_SPACE_MARGIN = 0.10


def _range_bins(points: np.ndarray, origin: np.ndarray, bin_deg: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Range (N,) from ``origin`` and spherical bin index (N,) of ``points`` (N, 3) metres, and
    the number of bins: azimuth about the y axis and elevation, ``bin_deg`` each."""
    d = np.asarray(points, dtype=np.float64) - origin
    r = np.linalg.norm(d, axis=1)
    w, h = int(round(360.0 / bin_deg)), int(round(180.0 / bin_deg))
    az = np.arctan2(d[:, 0], d[:, 2])
    el = np.arcsin(np.clip(d[:, 1] / np.maximum(r, 1e-12), -1.0, 1.0))
    i = np.clip(((el + np.pi / 2) / np.pi * h).astype(np.int64), 0, h - 1)
    j = np.clip(((az + np.pi) / (2 * np.pi) * w).astype(np.int64), 0, w - 1)
    return r, i * w + j, w * h


def _in_free_space(moved: np.ndarray, seen: np.ndarray, origin: np.ndarray, bin_deg: float, margin: float,
                   seen_tree=None) -> float:
    """Share of ``moved`` (N, 3), among those in a direction where the sensor at ``origin`` saw
    a point of ``seen`` (M, 3), that lie more than ``margin`` in front of the nearest such point
    and more than ``margin`` from every point of ``seen`` (a surface seen at a grazing angle
    moves far along the sensor's rays when a pose is a few cm off; it stays near itself).
    ``seen_tree``: a cKDTree of ``seen`` when the caller has one (built here when needed)."""
    from scipy.spatial import cKDTree

    r_seen, b_seen, bins = _range_bins(seen, origin, bin_deg)
    first = np.full(bins, np.inf)
    np.minimum.at(first, b_seen, r_seen)
    r, b, _ = _range_bins(moved, origin, bin_deg)
    wall = first[b]
    hit = np.isfinite(wall) & (r > 1e-9)
    n = int(hit.sum())
    if n == 0:
        return 0.0
    front = np.flatnonzero(hit & (r < wall - margin))
    if len(front) == 0:
        return 0.0
    tree = seen_tree if seen_tree is not None else cKDTree(seen)
    d, _ = tree.query(moved[front], k=1, distance_upper_bound=margin)
    return float(np.sum(~(d <= margin)) / n)


def free_space_violation(source: np.ndarray, target: np.ndarray, transformation: np.ndarray,
                         sensor_origin=(0.0, 0.0, 0.0), bin_deg: float = FREE_SPACE_BIN_DEG,
                         margin: float = FREE_SPACE_MARGIN, target_tree=None) -> float:
    """How much of one cloud ``transformation`` (source -> target, (4, 4)) puts in space the
    other's sensor saw empty: the larger, over the two directions, of the share of one cloud's
    points (moved into the other's frame) lying more than ``margin`` metres in front of the first
    surface the other's sensor saw in their direction (bins of ``bin_deg`` degrees around the
    sensor at ``sensor_origin``, each cloud in its own sensor's frame) and more than ``margin``
    from any point of it. ``source`` (N, 3) and ``target`` (M, 3) metres, canonical samples. A
    right pose leaves a few per cent (noise, and points a moving sensor saw from elsewhere); a
    wrong one puts walls and furniture in front of surfaces the other sensor saw through.
    ``target_tree``: a cKDTree of ``target`` the caller already built (register's overlap test)."""
    t = np.asarray(transformation, dtype=np.float64)
    o = np.asarray(sensor_origin, dtype=np.float64).reshape(3)
    src = np.asarray(source, dtype=np.float64)
    tgt = np.asarray(target, dtype=np.float64)
    if len(src) == 0 or len(tgt) == 0:
        return 0.0
    inv = np.linalg.inv(t)
    into_target = src @ t[:3, :3].T + t[:3, 3]
    into_source = tgt @ inv[:3, :3].T + inv[:3, 3]
    return max(_in_free_space(into_target, tgt, o, bin_deg, margin, target_tree),
               _in_free_space(into_source, src, o, bin_deg, margin))


def _fit(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray, distance: float) -> tuple[StageFit, np.ndarray]:
    res = residuals(src, tgt, corr, transformation)
    inl = np.nonzero(res < distance)[0].astype(np.int64)
    fitness = float(len(inl) / len(corr)) if len(corr) else 0.0
    rmse = float(np.sqrt(np.mean(res[inl] ** 2))) if len(inl) else 0.0
    return StageFit(np.asarray(transformation, dtype=np.float64), int(len(inl)), fitness, rmse), inl


def register(
    source_keypoints: np.ndarray,
    target_keypoints: np.ndarray,
    source_descriptors: np.ndarray,
    target_descriptors: np.ndarray,
    ransac_options: RansacOptions | None = None,
    icp: IcpOptions | None = None,
    source_cloud: np.ndarray | None = None,
    target_cloud: np.ndarray | None = None,
    target_normals: np.ndarray | None = None,
    rule: SuccessRule | None = SuccessRule(),
    voxel: float = 0.025,
    sensor_origin=(0.0, 0.0, 0.0),
) -> Registration:
    """Register source onto target from keypoint coordinates (Ks, 3), (Kt, 3) and their
    descriptors (Ks, D), (Kt, D). ICP (when ``icp`` is given) needs the full clouds (N, 3); with
    the clouds, the success verdict also weighs the overlap of their canonical samples
    (``voxel`` metres, or ``icp.voxel``) and the free space each one's sensor saw
    (:func:`free_space_violation`; each cloud in its own sensor's frame, the sensor at
    ``sensor_origin``, metres).

    Never fails silently: fewer than ``ransac_n`` mutual matches or a RANSAC consensus below
    ``min_inliers`` give ``success=False`` with the identity and a reason (ICP is then skipped);
    an ICP result is returned only when :func:`icp_verdict` keeps it, else RANSAC's stays; the
    transform then found must pass ``rule`` (:class:`SuccessRule`; None: RANSAC's consensus
    alone decides), else ``success=False``, reason ``insufficient_evidence``, the identity, and
    the candidate in ``stages``.
    """
    from scipy.spatial import cKDTree

    from .ops.sampling import voxel_centroids

    opts = ransac_options or RansacOptions()
    src = np.asarray(source_keypoints, dtype=np.float64)
    tgt = np.asarray(target_keypoints, dtype=np.float64)
    if len(src) != len(source_descriptors) or len(tgt) != len(target_descriptors):
        raise InputError("bad_parameter", "each keypoint needs exactly one descriptor")
    have_clouds = source_cloud is not None and target_cloud is not None
    if icp is not None and not have_clouds:
        raise InputError("bad_parameter", "ICP refinement needs the full source and target clouds")
    corr = mutual_matches(source_descriptors, target_descriptors)
    extra = {"ransac": asdict(opts)}
    if len(corr) < opts.ransac_n:
        return _failed(corr, opts, icp, extra, "too_few_correspondences",
                       f"{len(corr)} mutual descriptor matches; RANSAC needs at least ransac_n={opts.ransac_n}")
    ransac_fit, inl = _fit(src, tgt, corr, ransac(src, tgt, corr, opts), opts.distance)
    if ransac_fit.num_inliers < opts.min_inliers:
        return _failed(corr, opts, icp, extra, "ransac_no_consensus",
                       f"the best RANSAC transform is supported by {ransac_fit.num_inliers} of {len(corr)} matches "
                       f"within {opts.distance} m; at least min_inliers={opts.min_inliers} are needed",
                       ransac_fit=ransac_fit)
    chosen, source_name, icp_stage, refinement = ransac_fit, "ransac", None, None
    refine = icp
    if icp is None and have_clouds and (rule is None or rule.checks_refinement):
        # RANSAC alone: the same refinement, run only to see whether RANSAC's pose sits where the
        # clouds' fit converges (a near-miss 10 degrees / 35 cm off has the support of a right pose)
        refine = IcpOptions(distance=opts.distance, voxel=voxel if voxel > 0 else IcpOptions().voxel)
    if refine is not None:
        icp_t, cloud = icp_refine(source_cloud, target_cloud, target_normals, ransac_fit.transformation, refine)
        verdict = icp_verdict(icp_t, cloud)
        icp_fit, icp_inl = _fit(src, tgt, corr, icp_t, opts.distance) if np.isfinite(icp_t).all() else (None, None)
        refinement = _refinement(ransac_fit.transformation, icp_t, verdict, icp_fit, returned=icp is not None)
        if icp is not None:
            icp_stage = {"accepted": verdict is None, "reason": verdict, "cloud": cloud,
                         "keypoints": icp_fit.to_dict() if icp_fit is not None else None}
            if verdict is None:
                chosen, source_name, inl = icp_fit, "icp", icp_inl
    overlap = free_space = None
    if have_clouds:
        v = icp.voxel if icp is not None else voxel
        tgt_v = voxel_centroids(target_cloud, v).astype(np.float64)
        src_v = voxel_centroids(source_cloud, v)
        target_tree = cKDTree(tgt_v)  # one tree for both cloud tests
        overlap = cloud_overlap(src_v, target_tree, chosen.transformation, opts.distance)
        free_space = free_space_violation(src_v, tgt_v, chosen.transformation, sensor_origin, target_tree=target_tree)
    chance = chance_inliers(src, tgt, corr, chosen.transformation, opts.distance)
    evidence = {"inliers": chosen.num_inliers, "correspondences": int(len(corr)), "sample": opts.ransac_n,
                "chance_inliers": chance, "overlap": overlap, "free_space": free_space, "refinement": refinement}
    confidence = support_confidence(chosen.num_inliers, chance, opts.ransac_n, opts.max_iterations)
    why = rule_failure(rule, evidence) if rule is not None else None
    if why is not None:
        failed = _failed(corr, opts, None, extra, "insufficient_evidence", why, ransac_fit=ransac_fit)
        failed.icp, failed.evidence, failed.confidence = icp_stage, evidence, confidence
        return failed
    return Registration(
        transformation=chosen.transformation, correspondences=corr, inliers=inl, fitness=chosen.fitness,
        inlier_rmse=chosen.inlier_rmse, seed=opts.seed, transform_source=source_name, ransac_fit=ransac_fit,
        icp=icp_stage, extra=extra, evidence=evidence, confidence=confidence,
    )


def _refinement(start: np.ndarray, refined: np.ndarray, verdict: str | None, fit: StageFit | None,
                returned: bool) -> dict | None:
    """How far ICP moved RANSAC's pose (the measures of :func:`rotation_error_deg` and
    :func:`translation_error`) and the keypoint inliers of the pose it reached; None when
    :func:`icp_verdict` rejected the refinement (it found no better fit, so there is no
    distance to speak of). ``returned``: whether the refined pose is the one returned."""
    if verdict is not None or fit is None:
        return None
    return {"rotation_deg": rotation_error_deg(refined, start), "translation_m": translation_error(refined, start),
            "inliers": fit.num_inliers, "returned": returned}


def rule_failure(rule: SuccessRule, evidence: dict) -> str | None:
    """Why ``evidence`` (:attr:`Registration.evidence`) fails ``rule``, or None when it passes."""
    n, chance, overlap = evidence["inliers"], evidence["chance_inliers"], evidence["overlap"]
    if n < rule.min_inliers:
        return f"the transform is supported by {n} keypoint matches; at least {rule.min_inliers} are needed"
    sample = evidence["sample"]
    if rule.min_excess > 0 and n - sample < rule.min_excess * chance:
        return (f"{n} supporting matches of {evidence['correspondences']}: random matches would give about "
                f"{chance:.1f} beyond RANSAC's sample of {sample}, and {rule.min_excess:g}x that is needed")
    if overlap is not None and overlap < rule.min_overlap:
        return (f"the clouds overlap by {100 * overlap:.1f} % under the transform; at least "
                f"{100 * rule.min_overlap:.0f} % is needed")
    free = evidence.get("free_space")
    if rule.max_free_space is not None and free is not None and free > rule.max_free_space:
        return (f"the transform puts {100 * free:.1f} % of one cloud in space the other's sensor saw empty "
                f"(in front of its surfaces); at most {100 * rule.max_free_space:.0f} % is allowed")
    ref = evidence.get("refinement")
    if rule.checks_refinement and ref is not None and not ref["returned"]:
        if ref["inliers"] < rule.min_inliers:
            return (f"ICP on the clouds moves the transform to a pose {ref['inliers']} keypoint matches support; "
                    f"at least {rule.min_inliers} are needed")
        far_deg = rule.max_refinement_deg is not None and ref["rotation_deg"] > rule.max_refinement_deg
        far_m = rule.max_refinement_m is not None and ref["translation_m"] > rule.max_refinement_m
        if far_deg or far_m:
            return (f"the transform is {ref['rotation_deg']:.1f} degrees / {100 * ref['translation_m']:.0f} cm from "
                    f"where ICP on the clouds converges; an unrefined pose may be at most "
                    f"{_bound(rule.max_refinement_deg, 'degrees')} / {_bound(rule.max_refinement_m, 'cm', 100)} off "
                    "(refine it with ICP: the default)")
    return None


def _bound(v: float | None, unit: str, scale: float = 1.0) -> str:
    return "any" if v is None else f"{v * scale:g} {unit}"


def _failed(corr, opts: RansacOptions, icp: IcpOptions | None, extra: dict, reason: str, message: str,
            ransac_fit: StageFit | None = None) -> Registration:
    icp_stage = {"accepted": False, "reason": reason, "cloud": None, "keypoints": None} if icp is not None else None
    return Registration(
        transformation=np.eye(4), correspondences=corr, inliers=np.zeros(0, dtype=np.int64), fitness=0.0,
        inlier_rmse=0.0, seed=opts.seed, success=False, reason=reason, message=message, transform_source="none",
        ransac_fit=ransac_fit, icp=icp_stage, extra=extra,
    )


def rotation_error_deg(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Angle of ``R_truth^T R_estimate`` in degrees."""
    r = truth[:3, :3].T @ estimate[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def translation_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """|t_estimate - t_truth| in metres."""
    return float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))
