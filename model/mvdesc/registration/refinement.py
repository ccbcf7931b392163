"""ICP refinement of a pose on the full clouds, its keep-or-reject verdict, and how far it moved
the pose.

Clouds (N, 3) metres, transforms (4, 4) source -> target.
"""

from __future__ import annotations

import numpy as np

from .._open3d import open3d, point_cloud
from .options import IcpOptions
from .pose_errors import rotation_error_deg, translation_error
from .result import StageFit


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
    o3d = open3d()

    from ..ops.sampling import voxel_means

    reg = o3d.pipelines.registration
    src = point_cloud(voxel_means(source, opts.voxel)[0])
    tgt_pts, tgt_nrm = voxel_means(target, opts.voxel, target_normals)
    tgt = point_cloud(tgt_pts, tgt_nrm)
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
# validation rooms (benchmarks/studies/success_rule.py, icp_verdict_table; docs/results.md, "Keeping ICP's pose").
ICP_COARSE_SLACK = 0.02


def icp_verdict(transform: np.ndarray, cloud: dict, coarse_slack: float = ICP_COARSE_SLACK) -> str | None:
    """Keep-or-reject rule for an ICP result: None (keep), ``icp_diverged`` or ``icp_worse``.

    ``cloud`` is :func:`icp_refine`'s info. Diverged: a non-finite or non-rigid transform, or no
    point pair left within the distance. Worse, against RANSAC's transform on the same clouds:
    at the last ICP scale's distance (``cloud["fine"]``, where the refinement converged) a lower
    fitness, or the same fitness with a larger inlier RMSE; or at the RANSAC distance a fitness
    lower by more than ``coarse_slack`` (:data:`ICP_COARSE_SLACK`). The fine distance decides
    because a right refinement pulls the surfaces together within it while a pose a degree or a
    few cm off can hold a few more points within the coarse one, so a fitness at the RANSAC
    distance alone would reject right refinements of slightly wrong poses.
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


def refinement_summary(start: np.ndarray, refined: np.ndarray, verdict: str | None, fit: StageFit | None,
                       returned: bool) -> dict | None:
    """How far ICP moved RANSAC's pose (``rotation_deg``, ``translation_m``: the measures of
    :mod:`~mvdesc.registration.pose_errors`) and the keypoint ``inliers`` of the pose it reached;
    None when :func:`icp_verdict` rejected the refinement (it found no better fit, so there is
    no distance to speak of). ``returned``: whether the refined pose is the one returned."""
    if verdict is not None or fit is None:
        return None
    return {"rotation_deg": rotation_error_deg(refined, start), "translation_m": translation_error(refined, start),
            "inliers": fit.num_inliers, "returned": returned}
