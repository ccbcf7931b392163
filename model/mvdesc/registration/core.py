"""The one registration path: mutual matching in descriptor space, an estimator (Open3D RANSAC)
on the keypoints, optional ICP on the clouds, and the success verdict on the evidence."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from ..errors import InputError
from .estimators import ransac
from .evidence import chance_inliers, cloud_overlap, free_space_violation, rule_failure, support_confidence
from .matching import keypoint_fit, mutual_matches
from .options import IcpOptions, RansacOptions, SuccessRule
from .refinement import icp_refine, icp_verdict, refinement_summary
from .result import Registration, StageFit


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
    (:func:`~mvdesc.registration.evidence.free_space_violation`; each cloud in its own sensor's
    frame, the sensor at ``sensor_origin``, metres).

    Never fails silently: fewer than ``ransac_n`` mutual matches or a RANSAC consensus below
    ``min_inliers`` give ``success=False`` with the identity and a reason (ICP is then skipped);
    an ICP result is returned only when :func:`~mvdesc.registration.refinement.icp_verdict`
    keeps it, else RANSAC's stays; the transform then found must pass ``rule``
    (:class:`~mvdesc.registration.options.SuccessRule`; None: RANSAC's consensus alone decides),
    else ``success=False``, reason ``insufficient_evidence``, the identity, and the candidate in
    ``stages``.
    """
    from scipy.spatial import cKDTree

    from ..ops.sampling import voxel_centroids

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
    ransac_fit, inl = keypoint_fit(src, tgt, corr, ransac(src, tgt, corr, opts), opts.distance)
    if ransac_fit.num_inliers < opts.min_inliers:
        return _failed(corr, opts, icp, extra, "ransac_no_consensus",
                       f"the best RANSAC transform is supported by {ransac_fit.num_inliers} of {len(corr)} matches "
                       f"within {opts.distance} m; at least min_inliers={opts.min_inliers} are needed",
                       ransac_fit=ransac_fit)
    chosen, source_name, icp_stage, refinement = ransac_fit, "ransac", None, None
    refine = icp
    if icp is None and have_clouds and (rule is None or rule.checks_refinement):
        # RANSAC alone: the same refinement, run only to see whether RANSAC's pose sits where the
        # clouds' fit converges (a near-miss has the support of a right pose)
        refine = IcpOptions(distance=opts.distance, voxel=voxel if voxel > 0 else IcpOptions().voxel)
    if refine is not None:
        icp_t, cloud = icp_refine(source_cloud, target_cloud, target_normals, ransac_fit.transformation, refine)
        verdict = icp_verdict(icp_t, cloud)
        icp_fit, icp_inl = keypoint_fit(src, tgt, corr, icp_t, opts.distance) if np.isfinite(icp_t).all() else (None, None)
        refinement = refinement_summary(ransac_fit.transformation, icp_t, verdict, icp_fit, returned=icp is not None)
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


def _failed(corr, opts: RansacOptions, icp: IcpOptions | None, extra: dict, reason: str, message: str,
            ransac_fit: StageFit | None = None) -> Registration:
    """A failed registration: the identity, no inliers, ``reason`` (a REASONS code) and ``message``;
    an ICP stage marked skipped when ``icp`` was asked."""
    icp_stage = {"accepted": False, "reason": reason, "cloud": None, "keypoints": None} if icp is not None else None
    return Registration(
        transformation=np.eye(4), correspondences=corr, inliers=np.zeros(0, dtype=np.int64), fitness=0.0,
        inlier_rmse=0.0, seed=opts.seed, success=False, reason=reason, message=message, transform_source="none",
        ransac_fit=ransac_fit, icp=icp_stage, extra=extra,
    )
