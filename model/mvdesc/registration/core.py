"""The one registration path: candidate matches in descriptor space, an estimator (SC2 or Open3D
RANSAC) on the keypoints, optional ICP on the clouds, and the success verdict on the evidence."""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np

from ..errors import InputError
from .estimators import ESTIMATORS
from .evidence import chance_inliers, cloud_overlap, free_space_violation, rule_check, support_confidence
from .matching import candidate_matches, keypoint_fit
from .options import IcpOptions, RansacOptions, SuccessRule
from .refinement import icp_refine, icp_verdict, refinement_summary
from .result import NoEstimate, Registration, StageFit
from .verification import CloudScorer, choose
from .verification import ambiguity as hypothesis_ambiguity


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
    samples: tuple[np.ndarray | None, np.ndarray | None] | None = None,
) -> Registration:
    """Register source onto target from keypoint coordinates (Ks, 3), (Kt, 3) and their
    descriptors (Ks, D), (Kt, D). ICP (when ``icp`` is given) needs the full clouds (N, 3); with
    the clouds, the success verdict also weighs the overlap of their canonical samples
    (``voxel`` metres, or ``icp.voxel``) and the free space each one's sensor saw
    (:func:`~mvdesc.registration.evidence.free_space_violation`; each cloud in its own sensor's
    frame, the sensor at ``sensor_origin``, metres). ``samples``: the clouds' canonical samples
    at that voxel (:func:`~mvdesc.ops.sampling.voxel_centroids`, (Ms, 3), (Mt, 3)) where the
    caller has them (describing drew them); either may be None (then made here).

    Candidates (``RansacOptions.candidates``) go to the estimator (``RansacOptions.estimator``);
    ``result.timing_s`` has each stage's seconds. Never fails silently: fewer candidates than a
    hypothesis needs, an estimator that finds no pose, or a consensus below ``min_inliers`` give
    ``success=False`` with the identity and a reason (ICP is then skipped); an ICP result is
    returned only when :func:`~mvdesc.registration.refinement.icp_verdict` keeps it, else the
    estimator's stays; the transform then found must pass ``rule``
    (:class:`~mvdesc.registration.options.SuccessRule`; None: the consensus alone decides),
    else ``success=False``, reason ``insufficient_evidence`` (``ambiguous_symmetry`` when only the
    ambiguity test fails), the identity, and the candidate in ``stages``. With the clouds and
    ``RansacOptions.verify`` > 1, the estimator's distinct hypotheses are scored on the canonical
    samples first and the first that passes ``rule``'s cloud tests (or the default rule's) is refined (:mod:`~mvdesc.registration.verification`;
    ``extra["estimator"]["verification"]``, ``evidence["ambiguity"]``).
    """
    from ..ops.neighbours import RadiusIndex
    from ..ops.sampling import voxel_centroids

    opts = ransac_options or RansacOptions()
    src = np.asarray(source_keypoints, dtype=np.float64)
    tgt = np.asarray(target_keypoints, dtype=np.float64)
    if len(src) != len(source_descriptors) or len(tgt) != len(target_descriptors):
        raise InputError("bad_parameter", "each keypoint needs exactly one descriptor")
    have_clouds = source_cloud is not None and target_cloud is not None
    if icp is not None and not have_clouds:
        raise InputError("bad_parameter", "ICP refinement needs the full source and target clouds")
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    corr, left_out = candidate_matches(source_descriptors, target_descriptors, opts.candidates, opts.candidate_limit)
    extra = {"ransac": asdict(opts),
             "estimator": {"name": opts.estimator, "candidates": opts.candidates, "candidates_left_out": left_out}}
    if len(corr) < opts.min_candidates:
        return _failed(corr, opts, icp, extra, "too_few_correspondences",
                       f"{len(corr)} candidate correspondences ({opts.candidates} nearest neighbours); "
                       f"{opts.estimator} needs at least {opts.min_candidates}", timing=timing)
    try:
        pose, info = ESTIMATORS[opts.estimator](src, tgt, corr, opts)
    except NoEstimate as exc:
        timing["estimator"] = time.perf_counter() - t0
        return _failed(corr, opts, icp, extra, exc.reason, exc.message, timing=timing)
    alternatives = info.pop("alternatives", None)
    extra["estimator"].update(info)
    timing["estimator"] = time.perf_counter() - t0
    sampled = None  # (source sample, target sample, the target's index) for the cloud tests and ICP
    if have_clouds:
        v = icp.voxel if icp is not None else voxel
        given = samples if samples is not None else (None, None)
        src_v, tgt_v = (g if g is not None else voxel_centroids(c, v) for g, c in zip(given, (source_cloud, target_cloud)))
        tgt_v = np.asarray(tgt_v, dtype=np.float64)
        sampled = (src_v, tgt_v, RadiusIndex(tgt_v))  # one index for every cloud test, and ICP's
    ambiguity = scorer = None
    if alternatives is not None and sampled is not None:
        t0 = time.perf_counter()
        scorer = CloudScorer(sampled[0], sampled[1], sampled[2], opts.distance, sensor_origin)
        chosen_k, scored = choose(alternatives, scorer, rule if rule is not None else SuccessRule())
        pose, ambiguity = alternatives[chosen_k]["transformation"], hypothesis_ambiguity(scored, chosen_k)
        extra["estimator"]["verification"] = {"chosen": chosen_k, "hypotheses": scored}
        timing["verification"] = time.perf_counter() - t0
    estimate_fit, inl = keypoint_fit(src, tgt, corr, pose, opts.distance)
    if estimate_fit.num_inliers < opts.min_inliers:
        return _failed(corr, opts, icp, extra, "ransac_no_consensus",
                       f"the best {opts.estimator} transform is supported by {estimate_fit.num_inliers} of {len(corr)} "
                       f"candidates within {opts.distance} m; at least min_inliers={opts.min_inliers} are needed",
                       estimate_fit=estimate_fit, timing=timing)
    chosen, source_name, icp_stage, refinement = estimate_fit, opts.estimator, None, None
    t0 = time.perf_counter()
    refine = icp
    if icp is None and have_clouds and (rule is None or rule.checks_refinement):
        # the estimator alone: the same refinement, run only to see whether its pose sits where the
        # clouds' fit converges (a near-miss has the support of a right pose)
        refine = IcpOptions(distance=opts.distance, voxel=voxel if voxel > 0 else IcpOptions().voxel)
    if refine is not None:
        shared = sampled if sampled is not None and refine.voxel == v else None  # the cloud tests' samples and index
        icp_t, cloud = icp_refine(source_cloud, target_cloud, target_normals, estimate_fit.transformation, refine,
                                  samples=shared)
        verdict = icp_verdict(icp_t, cloud)
        icp_fit, icp_inl = keypoint_fit(src, tgt, corr, icp_t, opts.distance) if np.isfinite(icp_t).all() else (None, None)
        refinement = refinement_summary(estimate_fit.transformation, icp_t, verdict, icp_fit, returned=icp is not None)
        if icp is not None:
            icp_stage = {"accepted": verdict is None, "reason": verdict, "cloud": cloud,
                         "keypoints": icp_fit.to_dict() if icp_fit is not None else None}
            if verdict is None:
                chosen, source_name, inl = icp_fit, "icp", icp_inl
    timing["icp"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    overlap = free_space = None
    if sampled is not None:
        src_v, tgt_v, target_tree = sampled
        overlap = cloud_overlap(src_v, target_tree, chosen.transformation, opts.distance)
        # the scorer's source tree and range images, where verification made them, are the same here
        free_space = free_space_violation(src_v, tgt_v, chosen.transformation, sensor_origin, target_tree=target_tree,
                                          source_tree=scorer.source_tree if scorer else None,
                                          images=scorer.images if scorer else None)
    chance = chance_inliers(src, tgt, corr, chosen.transformation, opts.distance)
    evidence = {"inliers": chosen.num_inliers, "correspondences": int(len(corr)), "sample": opts.sample,
                "chance_inliers": chance, "overlap": overlap, "free_space": free_space, "refinement": refinement,
                "ambiguity": ambiguity}
    confidence = support_confidence(chosen.num_inliers, chance, opts.sample, extra["estimator"]["hypotheses"])
    why = rule_check(rule, evidence) if rule is not None else None
    timing["evidence"] = time.perf_counter() - t0
    if why is not None:
        failed = _failed(corr, opts, None, extra, why[0], why[1], estimate_fit=estimate_fit, timing=timing)
        failed.icp, failed.evidence, failed.confidence = icp_stage, evidence, confidence
        return failed
    return Registration(
        transformation=chosen.transformation, correspondences=corr, inliers=inl, fitness=chosen.fitness,
        inlier_rmse=chosen.inlier_rmse, seed=opts.seed, transform_source=source_name, estimate_fit=estimate_fit,
        icp=icp_stage, extra=extra, evidence=evidence, confidence=confidence, timing_s=timing,
    )


def _failed(corr, opts: RansacOptions, icp: IcpOptions | None, extra: dict, reason: str, message: str,
            estimate_fit: StageFit | None = None, timing: dict | None = None) -> Registration:
    """A failed registration: the identity, no inliers, ``reason`` (a REASONS code) and ``message``;
    an ICP stage marked skipped when ``icp`` was asked."""
    icp_stage = {"accepted": False, "reason": reason, "cloud": None, "keypoints": None} if icp is not None else None
    return Registration(
        transformation=np.eye(4), correspondences=corr, inliers=np.zeros(0, dtype=np.int64), fitness=0.0,
        inlier_rmse=0.0, seed=opts.seed, success=False, reason=reason, message=message, transform_source="none",
        estimate_fit=estimate_fit, icp=icp_stage, extra=extra, timing_s=dict(timing or {}),
    )
