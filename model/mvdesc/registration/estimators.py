"""Pose estimators: a rigid transform from putative keypoint correspondences.

Every estimator has the :data:`Estimator` signature ``(src_kp (Ks, 3), tgt_kp (Kt, 3), corr
(C, 2) int64 rows (source row, target row), opts) -> ((4, 4) float64, info)``: the pose source
-> target, rigid, metres, a function of its inputs and ``opts.seed`` alone, and a dict with at
least ``hypotheses`` (how many poses it weighed). It only proposes: the caller measures the
transform's fit and weighs the evidence; where it finds none it raises
:class:`~mvdesc.registration.result.NoEstimate`. :data:`ESTIMATORS` names them, as
``RansacOptions.estimator`` does: ``sc2`` (:func:`~mvdesc.registration.sc2.sc2_estimate`, the
default) and ``ransac`` (Open3D's correspondence RANSAC).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .._open3d import RNG_LOCK, open3d, point_cloud
from ..errors import InputError
from .options import RansacOptions
from .sc2 import sc2_estimate

Estimator = Callable[[np.ndarray, np.ndarray, np.ndarray, RansacOptions], tuple[np.ndarray, dict]]


def ransac(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: RansacOptions) -> np.ndarray:
    """Open3D correspondence RANSAC, hypotheses scored on the keypoints only. -> (4, 4).

    Seeded with ``opts.seed`` on ``opts.threads`` threads under :data:`~mvdesc._open3d.RNG_LOCK`;
    Open3D's thread limit is restored afterwards."""
    o3d = open3d()

    reg = o3d.pipelines.registration
    if len(corr) < opts.ransac_n:
        raise InputError("bad_parameter", f"RANSAC needs at least ransac_n={opts.ransac_n} correspondences")
    checkers = [reg.CorrespondenceCheckerBasedOnDistance(opts.distance)]
    if opts.edge_length_check > 0:
        checkers.insert(0, reg.CorrespondenceCheckerBasedOnEdgeLength(opts.edge_length_check))
    source, target = point_cloud(src_kp), point_cloud(tgt_kp)
    pairs = o3d.utility.Vector2iVector(np.ascontiguousarray(corr, dtype=np.int32))
    with RNG_LOCK:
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


def ransac_estimate(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: RansacOptions) -> tuple[np.ndarray, dict]:
    """:func:`ransac` with the :data:`Estimator` signature (``hypotheses``: its iteration budget)."""
    return ransac(src_kp, tgt_kp, corr, opts), {"hypotheses": int(opts.max_iterations)}


def sc2(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: RansacOptions) -> tuple[np.ndarray, dict]:
    """:func:`~mvdesc.registration.sc2.sc2_estimate` with ``opts.sc2``, and ``opts.verify`` distinct
    alternatives."""
    return sc2_estimate(src_kp, tgt_kp, corr, opts.sc2, alternatives=opts.verify)


ESTIMATORS: dict[str, Estimator] = {"sc2": sc2, "ransac": ransac_estimate}
